//! Refinement of H on the inliers, minimising the transfer distance in the destination image.
use super::{Homography, Point};

/// Levenberg–Marquardt refinement of `h` over the correspondences flagged in `inliers`.
pub fn refine_homography(
    h: &Homography,
    src: &[Point],
    dst: &[Point],
    inliers: &[bool],
) -> Homography {
    unimplemented!()
}
