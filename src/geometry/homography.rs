//! Normalised DLT (formulas 12–15) and plausibility checks.
use super::{Homography, Point};

/// Maps `p` by `h` (formula 13). Returns None when the point maps to infinity.
pub fn transfer(h: &Homography, p: &Point) -> Option<Point> {
    unimplemented!()
}

/// Hartley-normalised DLT from n >= 4 correspondences (src -> dst). None when degenerate.
pub fn dlt(src: &[Point], dst: &[Point]) -> Option<Homography> {
    unimplemented!()
}

/// Rejects implausible maps from a `src_size` image into a `dst_size` frame: orientation flips,
/// near-singular maps, extreme scale or perspective. Err carries a human-readable reason.
pub fn check_plausible(
    h: &Homography,
    src_size: (usize, usize),
    dst_size: (usize, usize),
) -> Result<(), String> {
    unimplemented!()
}
