//! stage: resize
