//! The integration tests, one binary: every `tests/*.rs` file and `tests/detect/` as a module
//! (the GPU tests, `tests/gpu/`, stay a binary of their own, built with the `gpu` feature).
//!
//! Why one binary: each test binary links the whole library and its dependencies again, and
//! cargo runs the binaries one after the other, so a file's longest test left a core idle while
//! it ran; in one binary the tests of all files share the test threads (docs/BENCHMARKS.md,
//! "Test suite"). Each file stays a module named as before, so `cargo test --test suite rig::`
//! runs the tests of `tests/rig.rs`; the helpers of `tests/common/` are one module they share
//! (`use crate::common;`).
mod common;

#[path = "batch.rs"]
mod batch;
#[path = "calibration.rs"]
mod calibration;
#[path = "cli.rs"]
mod cli;
#[path = "crossmodal.rs"]
mod crossmodal;
#[path = "detect/main.rs"]
mod detect;
#[path = "dji_sdk.rs"]
mod dji_sdk;
#[path = "flight.rs"]
mod flight;
#[path = "flir.rs"]
mod flir;
#[path = "layout.rs"]
mod layout;
#[path = "metadata.rs"]
mod metadata;
#[path = "metrics.rs"]
mod metrics;
#[path = "modes.rs"]
mod modes;
#[path = "outputs_metadata.rs"]
mod outputs_metadata;
#[path = "prior.rs"]
mod prior;
#[path = "registration.rs"]
mod registration;
#[path = "rig.rs"]
mod rig;
#[path = "rig_consensus.rs"]
mod rig_consensus;
#[path = "xmodal_never_lie.rs"]
mod xmodal_never_lie;
