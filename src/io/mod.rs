//! Reading inputs and writing outputs (atomically, never over an input).

pub mod read;
pub mod write;
