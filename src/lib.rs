//! irfuse: registration and fusion of thermal (LWIR) and RGB frames for wind-turbine-blade
//! inspection, after Svystun et al., "Thermal and RGB Images Work Better Together in Wind Turbine
//! Damage Detection". See `README.md` for the method and the command line.

pub mod compose;
pub mod cpu;
pub mod error;
pub mod features;
pub mod geometry;
pub mod image;
pub mod io;
pub mod marks;
pub mod matching;
pub mod metrics;
pub mod radiometry;
pub mod radiometry_cli;

pub use error::{Error, Result};
pub mod backend;
pub mod pipeline;
pub mod report;

pub use backend::{BackendChoice, BackendKind};
pub use pipeline::{ComposeOptions, Pipeline, RegisterOptions};
pub mod bench;
pub mod eval;
pub mod rng;
