//! Reading inputs and writing outputs (atomically, never over an input).

pub mod calendar;
pub mod dji;
pub mod dji_sdk;
pub mod flir;
pub mod jpeg;
pub mod keep_metadata;
pub mod metadata;
pub mod names;
pub mod png_read;
pub mod read;
pub mod stagelog;
pub mod thermal;
pub mod write;
