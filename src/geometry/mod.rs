//! Host-side geometry: homographies (DLT, RANSAC, refinement) and the Levenberg–Marquardt solver.

pub mod homography;
pub mod lm;
pub mod ransac;
pub mod refine;

/// A 2-D point in pixel coordinates (centre of the top-left pixel is (0, 0)).
pub type Point = nalgebra::Point2<f64>;

pub use homography::{
    check_plausible, check_plausible_with, dlt, reprojection_errors, transfer, ErrorUnit,
    Homography, Implausible, PlausibilityLimits,
};
pub use lm::{Damping, LmConfig, LmReport, Problem, Termination};
pub use ransac::{ransac_homography, RansacConfig, RansacResult, SplitMix64};
pub use refine::{refine_homography, refine_homography_with};
