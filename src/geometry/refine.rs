//! Refinement of H on the inliers, minimising the transfer distance in the destination image:
//! Σᵢ ‖qᵢ − H·pᵢ‖² over the 8 free entries of H (h33 = 1), by Levenberg–Marquardt.
//!
//! The fit runs in Hartley-normalised coordinates (a similarity on each side, so the objective
//! is the pixel objective times a constant): in pixels, JᵀJ mixes entries of order x² ≈ 10⁷ with
//! entries of order 1, which would make the Cholesky solve needlessly fragile.
use super::homography::{reprojection_errors, Normalizer};
use super::lm::{self, LmConfig, LmReport, Problem};
use super::{Homography, Point};
use nalgebra::{DMatrix, Matrix3};

/// Residuals (u − X, v − Y) per correspondence for θ = (h11 h12 h13 h21 h22 h23 h31 h32).
struct TransferProblem {
    src: Vec<Point>,
    dst: Vec<Point>,
}

fn h_of(t: &[f64]) -> Matrix3<f64> {
    Matrix3::new(t[0], t[1], t[2], t[3], t[4], t[5], t[6], t[7], 1.0)
}

impl Problem for TransferProblem {
    fn num_params(&self) -> usize {
        8
    }
    fn num_residuals(&self) -> usize {
        2 * self.src.len()
    }
    fn residuals(&self, t: &[f64], out: &mut [f64]) {
        for (k, (p, q)) in self.src.iter().zip(&self.dst).enumerate() {
            let w = t[6] * p.x + t[7] * p.y + 1.0;
            // w → 0 gives ±∞/NaN, which the solver treats as a rejected step.
            out[2 * k] = (t[0] * p.x + t[1] * p.y + t[2]) / w - q.x;
            out[2 * k + 1] = (t[3] * p.x + t[4] * p.y + t[5]) / w - q.y;
        }
    }
    fn jacobian(&self, t: &[f64], jac: &mut DMatrix<f64>) -> bool {
        for (k, p) in self.src.iter().enumerate() {
            let (x, y) = (p.x, p.y);
            let iw = 1.0 / (t[6] * x + t[7] * y + 1.0);
            let u = (t[0] * x + t[1] * y + t[2]) * iw;
            let v = (t[3] * x + t[4] * y + t[5]) * iw;
            let (r0, r1) = (2 * k, 2 * k + 1);
            let row_u = [x * iw, y * iw, iw, 0.0, 0.0, 0.0, -u * x * iw, -u * y * iw];
            let row_v = [0.0, 0.0, 0.0, x * iw, y * iw, iw, -v * x * iw, -v * y * iw];
            for j in 0..8 {
                jac[(r0, j)] = row_u[j];
                jac[(r1, j)] = row_v[j];
            }
        }
        true
    }
}

fn pixel_cost(h: &Homography, src: &[Point], dst: &[Point]) -> f64 {
    reprojection_errors(h, src, dst).iter().map(|e| e * e).sum()
}

/// Levenberg–Marquardt refinement of `h` over the correspondences flagged in `inliers`.
/// Returns `h` itself (h33-normalised only if it was) when there are fewer than 4 usable
/// inliers, when the fit fails, or when it does not lower Σ‖q − H·p‖².
pub fn refine_homography(
    h: &Homography,
    src: &[Point],
    dst: &[Point],
    inliers: &[bool],
) -> Homography {
    let cfg = LmConfig {
        max_iterations: 50,
        ..LmConfig::default()
    };
    refine_homography_with(h, src, dst, inliers, &cfg).0
}

/// [`refine_homography`] with an explicit solver configuration; also returns the solver's
/// report (None when the fit was not attempted). Correspondences beyond `inliers.len()` and
/// non-finite ones are ignored.
pub fn refine_homography_with(
    h: &Homography,
    src: &[Point],
    dst: &[Point],
    inliers: &[bool],
    cfg: &LmConfig,
) -> (Homography, Option<LmReport>) {
    let finite = |p: &Point| p.x.is_finite() && p.y.is_finite();
    let n = src.len().min(dst.len()).min(inliers.len());
    let sel = |i: usize| i < n && inliers[i] && finite(&src[i]) && finite(&dst[i]);
    let (ps, qs): (Vec<Point>, Vec<Point>) =
        (0..n).filter(|&i| sel(i)).map(|i| (src[i], dst[i])).unzip();
    if ps.len() < 4 || !h.matrix().iter().all(|v| v.is_finite()) {
        return (*h, None);
    }
    let (Some(ts), Some(td)) = (
        Normalizer::from_selected(&ps, |_| true),
        Normalizer::from_selected(&qs, |_| true),
    ) else {
        return (*h, None);
    };
    let hn = td.matrix() * h.matrix() * ts.inverse_matrix();
    // h33 = 1 in the normalised frame means the inliers' centroid maps to a finite point,
    // which any usable H satisfies; otherwise do not try.
    let h33 = hn[(2, 2)].abs();
    if h33.is_nan() || h33 <= 1e-10 * hn.norm() {
        return (*h, None);
    }
    let hn = hn / hn[(2, 2)];
    let theta0 = [
        hn[(0, 0)],
        hn[(0, 1)],
        hn[(0, 2)],
        hn[(1, 0)],
        hn[(1, 1)],
        hn[(1, 2)],
        hn[(2, 0)],
        hn[(2, 1)],
    ];
    let problem = TransferProblem {
        src: ps.iter().map(|p| ts.apply_point(p)).collect(),
        dst: qs.iter().map(|q| td.apply_point(q)).collect(),
    };
    let report = lm::solve(&problem, &theta0, cfg);
    if report.theta.len() != 8 || !report.final_cost.is_finite() {
        return (*h, Some(report));
    }
    let Some(refined) =
        Homography::from_matrix(td.inverse_matrix() * h_of(&report.theta) * ts.matrix())
            .normalized()
    else {
        return (*h, Some(report));
    };
    // Judge in pixels on the original points, so normalisation round-off cannot fake a gain.
    let before = pixel_cost(h, &ps, &qs);
    let after = pixel_cost(&refined, &ps, &qs);
    if after.is_finite() && (after < before || !before.is_finite()) {
        (refined, Some(report))
    } else {
        (*h, Some(report))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::ransac::tests::{corner_error, synthetic, true_h};
    use crate::geometry::ransac::{ransac_homography, RansacConfig};

    #[test]
    fn analytic_jacobian_matches_numeric() {
        let (src, dst, _) = synthetic(30, 0.5, 0.0, 2);
        let ts = Normalizer::from_selected(&src, |_| true).unwrap();
        let td = Normalizer::from_selected(&dst, |_| true).unwrap();
        let problem = TransferProblem {
            src: src.iter().map(|p| ts.apply_point(p)).collect(),
            dst: dst.iter().map(|q| td.apply_point(q)).collect(),
        };
        let hn = td.matrix() * true_h().matrix() * ts.inverse_matrix();
        let hn = hn / hn[(2, 2)];
        let theta: Vec<f64> = [
            (0, 0),
            (0, 1),
            (0, 2),
            (1, 0),
            (1, 1),
            (1, 2),
            (2, 0),
            (2, 1),
        ]
        .iter()
        .map(|&ij| hn[ij] + 0.01)
        .collect();
        let err = lm::check_jacobian(&problem, &theta);
        assert!(err < 1e-5, "{err}");
    }

    #[test]
    fn refinement_after_ransac_is_accurate() {
        let (src, dst, _) = synthetic(1000, 0.5, 0.4, 7);
        let r = ransac_homography(&src, &dst, &RansacConfig::default()).unwrap();
        let refined = refine_homography(&r.homography, &src, &dst, &r.inliers);
        let err = corner_error(&refined, &true_h());
        assert!(err < 0.5, "corner error {err}");
        let cost = |h: &Homography| {
            let m: Vec<Point> = (0..src.len())
                .filter(|&i| r.inliers[i])
                .map(|i| src[i])
                .collect();
            let q: Vec<Point> = (0..src.len())
                .filter(|&i| r.inliers[i])
                .map(|i| dst[i])
                .collect();
            pixel_cost(h, &m, &q)
        };
        assert!(cost(&refined) <= cost(&r.homography));
    }

    #[test]
    fn refinement_recovers_from_perturbed_start() {
        let (src, dst, _) = synthetic(200, 0.0, 0.0, 4);
        let mut h0 = true_h().matrix();
        h0[(0, 2)] += 8.0;
        h0[(1, 1)] *= 1.02;
        h0[(2, 0)] += 1e-5;
        let h0 = Homography::from_matrix(h0);
        let all = vec![true; src.len()];
        let refined = refine_homography(&h0, &src, &dst, &all);
        assert!(corner_error(&refined, &true_h()) < 1e-6);
    }

    #[test]
    fn bad_input_returns_input() {
        let h = true_h();
        let (src, dst, _) = synthetic(10, 0.0, 0.0, 1);
        assert_eq!(refine_homography(&h, &src, &dst, &[true, true, true]), h);
        assert_eq!(refine_homography(&h, &src, &dst, &[]), h);
        let nan_h = Homography::from_matrix(Matrix3::from_element(f64::NAN));
        let out = refine_homography(&nan_h, &src, &dst, &[true; 10]);
        assert!(out.matrix().iter().all(|v| v.is_nan()));
        let mut bad_src = src.clone();
        for p in bad_src.iter_mut().take(8) {
            *p = Point::new(f64::NAN, 0.0);
        }
        assert_eq!(refine_homography(&h, &bad_src, &dst, &[true; 10]), h);
        // Already optimal: no change for the worse.
        let out = refine_homography(&h, &src, &dst, &[true; 10]);
        assert!(pixel_cost(&out, &src, &dst) <= pixel_cost(&h, &src, &dst));
    }
}
