//! stage: describe
