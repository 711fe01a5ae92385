//! irfuse: registration and fusion of thermal (LWIR) and RGB frames for wind-turbine-blade
//! inspection, after Svystun et al., "Thermal and RGB Images Work Better Together in Wind Turbine
//! Damage Detection". See `README.md` for the method and the command line.

pub mod calib;
pub mod compose;
pub mod cpu;
pub mod error;
pub mod features;
pub mod geometry;
pub mod image;
pub mod io;
pub mod marks;
pub mod matching;

pub use error::{Error, Result};
