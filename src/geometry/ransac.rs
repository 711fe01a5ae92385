//! RANSAC for homographies: seeded sampler, MSAC scoring, adaptive iteration count.
use super::{Homography, Point};

#[derive(Clone, Debug)]
pub struct RansacConfig {
    /// Inlier threshold on the transfer error in destination pixels.
    pub threshold_px: f64,
    pub confidence: f64,
    pub max_iterations: usize,
    pub seed: u64,
}

impl Default for RansacConfig {
    fn default() -> Self {
        RansacConfig {
            threshold_px: 3.0,
            confidence: 0.999,
            max_iterations: 5000,
            seed: 0x1f05e,
        }
    }
}

#[derive(Clone, Debug)]
pub struct RansacResult {
    pub homography: Homography,
    /// One flag per correspondence.
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
    pub iterations: usize,
}

/// Robust H from correspondences (src[i] -> dst[i]). None when fewer than 4 or no consensus.
pub fn ransac_homography(src: &[Point], dst: &[Point], cfg: &RansacConfig) -> Option<RansacResult> {
    unimplemented!()
}
