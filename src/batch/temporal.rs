//! Temporal coherence. The thermal and RGB cameras of a rig move together, so the thermal → RGB
//! homography changes little from one pair to the next (only with the distance to the blade).
//! Pairs are first registered independently (in parallel, so the result never depends on
//! scheduling); then, in time order, each pair is compared with the previous finished pair:
//! a failed registration is retried with that pair's H as the prior (guided matching, and the
//! prior itself as the fallback unless `--fallback none`), and a sudden jump is re-registered
//! with the prior as guide and flagged.
use crate::eval::ErrorUnit;
use crate::geometry::Homography;

/// Mean distance (RGB px) between where `a` and `b` put the corners of the thermal frame.
pub fn jump_px(a: &Homography, b: &Homography, thermal_size: (usize, usize)) -> f64 {
    a.corner_error(b, thermal_size, ErrorUnit::Dst)
}

/// The default jump threshold: 5% of the RGB frame's diagonal.
pub fn default_max_jump(rgb_size: (usize, usize)) -> f64 {
    0.05 * ((rgb_size.0 * rgb_size.0 + rgb_size.1 * rgb_size.1) as f64).sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_translation_jumps_by_its_length() {
        let a = Homography::identity();
        let b = Homography::new(1.0, 0.0, 3.0, 0.0, 1.0, 4.0, 0.0, 0.0, 1.0);
        assert!((jump_px(&a, &b, (640, 512)) - 5.0).abs() < 1e-9);
        assert_eq!(jump_px(&a, &a, (640, 512)), 0.0);
    }

    #[test]
    fn threshold_scales_with_the_frame() {
        assert!((default_max_jump((300, 400)) - 25.0).abs() < 1e-9);
    }
}
