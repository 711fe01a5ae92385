//! stage: fast
