//! Reading inputs and writing outputs (atomically, never over an input).

pub mod dji;
pub mod flir;
pub mod read;
pub mod thermal;
pub mod write;
