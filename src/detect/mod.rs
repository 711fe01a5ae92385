//! Hand-off to damage detection: labels carried between the thermal and RGB frames of a fused
//! pair (`irfuse boxes`), temperatures of labelled boxes, hot-spot lists (`irfuse hotspots`,
//! `batch --hotspots`) and YOLO datasets from a batch run (`irfuse dataset`).
//! Coordinates of labels are YOLO's: normalised to the frame, 0 at the left/top edge and 1 at the
//! right/bottom edge; internally "edge pixels" u = x·W. The report's homography uses pixel
//! centres (the centre of the top-left pixel is 0, 0), so u = x_centre + 0.5. docs/DETECTION.md.
pub mod context;
#[cfg(feature = "batch")]
pub mod dataset;
pub mod hotspots;
pub mod labels;
pub mod map;
pub mod poly;
pub mod stats;

pub use context::{Frame, PairContext};
