//! stage: smooth
