//! RANSAC for homographies: seeded sampler, MSAC scoring, adaptive iteration count, and
//! LO-RANSAC local optimisation.
//!
//! The three roles (after kornia-rs) are kept as small plain pieces rather than traits, since
//! there is one model here:
//! - sampler: [`SplitMix64`] drawing 4 distinct indices, plus `sample_is_good` checks
//!   that throw away degenerate or mirrored samples before any model is fitted;
//! - estimator: the exact 4-point solve (projective bases, 3×3 algebra only) for hypotheses,
//!   and the normalised DLT over all inliers for local optimisation;
//! - consensus: the MSAC cost Σ min(eᵢ², t²) with eᵢ = ‖dstᵢ − H·srcᵢ‖, the one-way transfer
//!   error in DST pixels (the same quantity the refinement minimises and the report states).
//!
//! Everything runs in Hartley-normalised coordinates computed once: the 4-point solve is then
//! well conditioned, and since the normalisation is a similarity the pixel threshold maps to a
//! normalised one exactly. Determinism: a fixed-seed integer RNG, no threads, no hashing, and
//! plain IEEE arithmetic, so the same input gives the same output on every machine.
use super::homography::{dlt_selected, Normalizer};
use super::{Homography, Point};
use nalgebra::Matrix3;

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RansacConfig {
    /// Inlier threshold on the transfer error in destination pixels.
    pub threshold_px: f64,
    /// Probability of drawing at least one all-inlier sample, used for the adaptive stop.
    pub confidence: f64,
    /// Cap on the number of hypotheses evaluated (non-degenerate samples). At most
    /// 10 × this many samples are drawn in all, so input that only yields degenerate
    /// samples still terminates.
    pub max_iterations: usize,
    pub seed: u64,
    /// Fewer inliers than this (and never fewer than 4) is reported as no consensus. Eight
    /// leaves the 8-parameter refinement some redundancy.
    pub min_inliers: usize,
    /// Maximum number of DLT re-fits per local optimisation (LO-RANSAC).
    pub lo_iterations: usize,
}

impl Default for RansacConfig {
    fn default() -> Self {
        RansacConfig {
            threshold_px: 3.0,
            confidence: 0.999,
            max_iterations: 5000,
            seed: 0x1f05e,
            min_inliers: 8,
            lo_iterations: 4,
        }
    }
}

#[derive(Clone, Debug)]
pub struct RansacResult {
    /// SRC px → DST px, h33 = 1 where possible.
    pub homography: Homography,
    /// One flag per correspondence (non-finite correspondences are never inliers).
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
    /// Hypotheses evaluated (non-degenerate samples).
    pub iterations: usize,
    /// MSAC cost Σ min(e², t²) of `homography` over all finite correspondences, in px².
    pub score: f64,
}

pub use crate::rng::SplitMix64;

/// Twice the signed area of triangle abc (positive for clockwise-on-screen, y down, order
/// does not matter here; only sign agreement between SRC and DST is used).
#[inline]
fn cross(a: &Point, b: &Point, c: &Point) -> f64 {
    (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x)
}

/// Smallest |cross| accepted for a sample triangle, in Hartley-normalised units (mean distance
/// √2 from the centroid, so a typical triangle has |cross| ≈ 1): in pixels this scales with
/// the square of the point spread, as a collinearity tolerance should.
const MIN_CROSS: f64 = 1e-3;

const TRIPLES: [[usize; 3]; 4] = [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]];

/// Rejects samples where any three points are (nearly) collinear in SRC or DST, and samples
/// whose SRC and DST triangles disagree in orientation. For a homography that keeps all four
/// points on the same side of its horizon, orientation(dst) = sign(det H) · orientation(src)
/// for every triple, so a disagreement means a mirrored map or points straddling the horizon,
/// neither of which a camera pair can produce.
fn sample_is_good(s: &[Point; 4], d: &[Point; 4]) -> bool {
    TRIPLES.iter().all(|t| {
        let cs = cross(&s[t[0]], &s[t[1]], &s[t[2]]);
        let cd = cross(&d[t[0]], &d[t[1]], &d[t[2]]);
        cs.abs() > MIN_CROSS && cd.abs() > MIN_CROSS && (cs > 0.0) == (cd > 0.0)
    })
}

/// The projective basis map sending e₁, e₂, e₃, (1,1,1) to the four points.
fn basis(p: &[Point; 4]) -> Option<Matrix3<f64>> {
    let m = Matrix3::new(
        p[0].x, p[1].x, p[2].x, p[0].y, p[1].y, p[2].y, 1.0, 1.0, 1.0,
    );
    let l = m.try_inverse()? * nalgebra::Vector3::new(p[3].x, p[3].y, 1.0);
    Some(Matrix3::from_columns(&[
        m.column(0) * l[0],
        m.column(1) * l[1],
        m.column(2) * l[2],
    ]))
}

/// Exact homography through 4 correspondences, H = B_dst · B_src⁻¹: two 3×3 solves instead of
/// an 8×8 system. Sign chosen so that w > 0 at the sample points.
fn four_point(s: &[Point; 4], d: &[Point; 4]) -> Option<Homography> {
    let bs = basis(s)?;
    let bd = basis(d)?;
    let mut h = bd * bs.try_inverse()?;
    let w0 = h[(2, 0)] * s[0].x + h[(2, 1)] * s[0].y + h[(2, 2)];
    if w0 < 0.0 {
        h = -h;
    }
    h.iter()
        .all(|v| v.is_finite())
        .then_some(Homography::from_matrix(h))
}

/// Squared transfer error, capped at `t2`. Points on the far side of the horizon (w ≤ 0, given
/// that H is signed so its support has w > 0) and non-finite results count as outliers.
/// Branch-free (selects, not jumps) so the caller's loop can be vectorised.
#[inline(always)]
fn capped_err2(h: &[f64; 9], s: &Point, d: &Point, t2: f64) -> f64 {
    let w = h[2] * s.x + h[5] * s.y + h[8];
    let inv = 1.0 / w;
    let du = (h[0] * s.x + h[3] * s.y + h[6]) * inv - d.x;
    let dv = (h[1] * s.x + h[4] * s.y + h[7]) * inv - d.y;
    let e2 = du * du + dv * dv;
    // Both comparisons are false for NaN, so NaN falls to the cap too.
    if w > 0.0 && e2 < t2 {
        e2
    } else {
        t2
    }
}

/// MSAC cost and inlier count; stops early (returning a partial, already-worse cost) once the
/// running cost exceeds `bail`, since the hypothesis can then no longer win.
fn msac(h: &Homography, s: &[Point], d: &[Point], t2: f64, bail: f64) -> (f64, usize) {
    // Column-major copy so the inner loop indexes a plain array.
    let hv: [f64; 9] = h.matrix().as_slice().try_into().unwrap_or([f64::NAN; 9]);
    const LANES: usize = 4;
    // Independent accumulators per lane: a single running sum would serialise the loop on
    // floating-point addition order and block vectorisation.
    let mut cost = [0.0f64; LANES];
    let mut count = [0usize; LANES];
    let mut done = 0;
    for (block_s, block_d) in s.chunks(64).zip(d.chunks(64)) {
        let mut ls = block_s.chunks_exact(LANES);
        let mut ld = block_d.chunks_exact(LANES);
        for (cs, cd) in (&mut ls).zip(&mut ld) {
            for k in 0..LANES {
                let e2 = capped_err2(&hv, &cs[k], &cd[k], t2);
                cost[k] += e2;
                count[k] += (e2 < t2) as usize;
            }
        }
        for (p, q) in ls.remainder().iter().zip(ld.remainder()) {
            let e2 = capped_err2(&hv, p, q, t2);
            cost[0] += e2;
            count[0] += (e2 < t2) as usize;
        }
        done += block_s.len();
        if cost.iter().sum::<f64>() > bail && done < s.len() {
            break;
        }
    }
    (cost.iter().sum(), count.iter().sum())
}

fn inlier_mask(h: &Homography, s: &[Point], d: &[Point], t2: f64, mask: &mut [bool]) -> usize {
    let hv: [f64; 9] = h.matrix().as_slice().try_into().unwrap_or([f64::NAN; 9]);
    let mut count = 0;
    for ((p, q), m) in s.iter().zip(d).zip(mask.iter_mut()) {
        *m = capped_err2(&hv, p, q, t2) < t2;
        count += *m as usize;
    }
    count
}

/// N = log(1 − confidence) / log(1 − w⁴), clamped to [1, cap].
fn needed_iterations(confidence: f64, inlier_ratio: f64, cap: usize) -> usize {
    let p = inlier_ratio.clamp(0.0, 1.0).powi(4);
    if !(confidence > 0.0 && confidence < 1.0) || p <= 0.0 {
        return cap;
    }
    if p >= 1.0 {
        return 1.min(cap);
    }
    let n = (1.0 - confidence).ln() / (1.0 - p).ln();
    if n.is_finite() && n >= 0.0 {
        (n.ceil() as usize).clamp(1, cap.max(1))
    } else {
        cap
    }
}

#[derive(Clone, Copy)]
struct Model {
    h: Homography,
    cost: f64,
    count: usize,
}

/// LO-RANSAC: re-fit by DLT on the current inliers while that lowers the MSAC cost and the
/// inlier set keeps growing.
fn local_optimise(
    start: Model,
    s: &[Point],
    d: &[Point],
    t2: f64,
    rounds: usize,
    mask: &mut [bool],
) -> Model {
    let mut best = start;
    for _ in 0..rounds {
        if inlier_mask(&best.h, s, d, t2, mask) < 4 {
            break;
        }
        let mask_ref: &[bool] = mask;
        let Some(mut h) = dlt_selected(s, d, |i| mask_ref[i]) else {
            break;
        };
        // Keep the w > 0 convention on the support.
        let wsum: f64 = s
            .iter()
            .zip(mask_ref)
            .filter(|(_, &m)| m)
            .map(|(p, _)| h[(2, 0)] * p.x + h[(2, 1)] * p.y + h[(2, 2)])
            .sum();
        if wsum < 0.0 {
            h = -h;
        }
        let (cost, count) = msac(&h, s, d, t2, f64::INFINITY);
        if cost.is_nan() || cost >= best.cost {
            break;
        }
        let grew = count > best.count;
        best = Model { h, cost, count };
        if !grew {
            break;
        }
    }
    best
}

/// Robust H from correspondences (src[i] -> dst[i]). None when fewer than 4 usable (finite)
/// correspondences, a bad threshold, or no consensus of at least `cfg.min_inliers` (min 4).
/// Non-finite correspondences are skipped and flagged as outliers.
pub fn ransac_homography(src: &[Point], dst: &[Point], cfg: &RansacConfig) -> Option<RansacResult> {
    let n_all = src.len().min(dst.len());
    if !(cfg.threshold_px.is_finite() && cfg.threshold_px > 0.0) {
        return None;
    }
    let finite = |p: &Point| p.x.is_finite() && p.y.is_finite();
    let valid: Vec<usize> = (0..n_all)
        .filter(|&i| finite(&src[i]) && finite(&dst[i]))
        .collect();
    let m = valid.len();
    if m < 4 {
        return None;
    }
    let ts = Normalizer::from_selected(src, |i| i < n_all && finite(&src[i]) && finite(&dst[i]))?;
    let td = Normalizer::from_selected(dst, |i| i < n_all && finite(&src[i]) && finite(&dst[i]))?;
    let s: Vec<Point> = valid.iter().map(|&i| ts.apply_point(&src[i])).collect();
    let d: Vec<Point> = valid.iter().map(|&i| td.apply_point(&dst[i])).collect();
    let t = cfg.threshold_px * td.s;
    let t2 = t * t;

    let mut rng = SplitMix64::new(cfg.seed);
    let mut mask = vec![false; m];
    let mut best: Option<Model> = None;
    let mut needed = cfg.max_iterations;
    let max_attempts = cfg.max_iterations.saturating_mul(10);
    let (mut iterations, mut attempts) = (0usize, 0usize);

    while iterations < needed && attempts < max_attempts {
        attempts += 1;
        let mut idx = [0usize; 4];
        for k in 0..4 {
            // Rejection keeps the four indices distinct; m ≥ 4 so this ends quickly.
            loop {
                let c = rng.below(m);
                if !idx[..k].contains(&c) {
                    idx[k] = c;
                    break;
                }
            }
        }
        let ss = idx.map(|i| s[i]);
        let dd = idx.map(|i| d[i]);
        if !sample_is_good(&ss, &dd) {
            continue;
        }
        let Some(h) = four_point(&ss, &dd) else {
            continue;
        };
        iterations += 1;
        let bail = best.map_or(f64::INFINITY, |b| b.cost);
        let (cost, count) = msac(&h, &s, &d, t2, bail);
        if cost < bail {
            let model = local_optimise(
                Model { h, cost, count },
                &s,
                &d,
                t2,
                cfg.lo_iterations,
                &mut mask,
            );
            needed = needed_iterations(
                cfg.confidence,
                model.count as f64 / m as f64,
                cfg.max_iterations,
            );
            best = Some(model);
        }
    }

    let best = best?;
    let count = inlier_mask(&best.h, &s, &d, t2, &mut mask);
    if count < cfg.min_inliers.max(4) {
        return None;
    }
    let homography = Homography::from_matrix(td.inverse_matrix() * best.h.matrix() * ts.matrix())
        .normalized()?;
    let mut inliers = vec![false; src.len()];
    for (k, &i) in valid.iter().enumerate() {
        inliers[i] = mask[k];
    }
    Some(RansacResult {
        homography,
        inliers,
        inlier_count: count,
        iterations,
        // Back to px²: normalised distances are pixel distances times td.s.
        score: best.cost / (td.s * td.s),
    })
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::geometry::homography::transfer;

    pub(crate) fn true_h() -> Homography {
        Homography::new(2.1, 0.08, 250.0, -0.05, 1.95, 60.0, 2.0e-5, -3.0e-5, 1.0)
    }

    pub(crate) fn gaussian(rng: &mut SplitMix64) -> f64 {
        // Box–Muller; 1 − u keeps the log argument in (0, 1].
        let u = 1.0 - rng.next_f64();
        let v = rng.next_f64();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }

    /// `n` correspondences from a 640×512 source into a 1920×1080 destination, with Gaussian
    /// noise of `sigma` px on inliers and a fraction `outliers` replaced by uniform points.
    pub(crate) fn synthetic(
        n: usize,
        sigma: f64,
        outliers: f64,
        seed: u64,
    ) -> (Vec<Point>, Vec<Point>, Vec<bool>) {
        let h = true_h();
        let mut rng = SplitMix64::new(seed);
        let (mut src, mut dst, mut truth) = (vec![], vec![], vec![]);
        for _ in 0..n {
            let p = Point::new(rng.next_f64() * 640.0, rng.next_f64() * 512.0);
            if rng.next_f64() < outliers {
                src.push(p);
                dst.push(Point::new(rng.next_f64() * 1920.0, rng.next_f64() * 1080.0));
                truth.push(false);
            } else {
                let q = transfer(&h, &p).unwrap();
                src.push(p);
                dst.push(Point::new(
                    q.x + sigma * gaussian(&mut rng),
                    q.y + sigma * gaussian(&mut rng),
                ));
                truth.push(true);
            }
        }
        (src, dst, truth)
    }

    pub(crate) fn corner_error(a: &Homography, b: &Homography) -> f64 {
        [(0.0, 0.0), (639.0, 0.0), (639.0, 511.0), (0.0, 511.0)]
            .iter()
            .map(|&(x, y)| {
                let p = Point::new(x, y);
                let (qa, qb) = (transfer(a, &p).unwrap(), transfer(b, &p).unwrap());
                ((qa.x - qb.x).powi(2) + (qa.y - qb.y).powi(2)).sqrt()
            })
            .fold(0.0, f64::max)
    }

    #[test]
    fn exact_data_recovers_h() {
        let (src, dst, _) = synthetic(50, 0.0, 0.0, 1);
        let r = ransac_homography(&src, &dst, &RansacConfig::default()).unwrap();
        assert_eq!(r.inlier_count, 50);
        let h = true_h();
        assert!((r.homography.matrix() - h.matrix()).norm() / h.matrix().norm() < 1e-8);
    }

    #[test]
    fn finds_inliers_among_outliers() {
        let (src, dst, truth) = synthetic(1000, 0.5, 0.4, 7);
        let r = ransac_homography(&src, &dst, &RansacConfig::default()).unwrap();
        let true_in = truth.iter().filter(|&&t| t).count();
        let found = r
            .inliers
            .iter()
            .zip(&truth)
            .filter(|(&a, &b)| a && b)
            .count();
        let false_pos = r
            .inliers
            .iter()
            .zip(&truth)
            .filter(|(&a, &b)| a && !b)
            .count();
        // 3 px covers 0.5 px noise up to 6σ; chance outliers inside 3 px are ~1e-5 each.
        assert!(found as f64 >= 0.99 * true_in as f64, "{found}/{true_in}");
        assert!(false_pos <= 2, "{false_pos}");
        assert!(corner_error(&r.homography, &true_h()) < 1.5);
    }

    #[test]
    fn same_seed_same_result() {
        let (src, dst, _) = synthetic(800, 0.5, 0.5, 3);
        let cfg = RansacConfig::default();
        let a = ransac_homography(&src, &dst, &cfg).unwrap();
        let b = ransac_homography(&src, &dst, &cfg).unwrap();
        assert_eq!(a.homography, b.homography);
        assert_eq!(a.inliers, b.inliers);
        assert_eq!(a.iterations, b.iterations);
    }

    #[test]
    fn degenerate_and_bad_input_gives_none() {
        let cfg = RansacConfig::default();
        let line: Vec<Point> = (0..40)
            .map(|i| Point::new(i as f64 * 10.0, 5.0 + i as f64))
            .collect();
        let mapped: Vec<Point> = line
            .iter()
            .map(|p| transfer(&true_h(), p).unwrap())
            .collect();
        assert!(ransac_homography(&line, &mapped, &cfg).is_none());
        assert!(ransac_homography(&line[..3], &mapped[..3], &cfg).is_none());
        assert!(ransac_homography(&[], &[], &cfg).is_none());
        let nan = vec![Point::new(f64::NAN, f64::NAN); 20];
        assert!(ransac_homography(&nan, &nan, &cfg).is_none());
        let same = vec![Point::new(3.0, 4.0); 20];
        assert!(ransac_homography(&same, &same, &cfg).is_none());
        let (src, dst, _) = synthetic(100, 0.0, 0.0, 5);
        let bad_t = RansacConfig {
            threshold_px: f64::NAN,
            ..cfg.clone()
        };
        assert!(ransac_homography(&src, &dst, &bad_t).is_none());
    }

    #[test]
    fn nan_points_are_skipped() {
        let (mut src, mut dst, _) = synthetic(200, 0.3, 0.2, 11);
        src[5] = Point::new(f64::NAN, 1.0);
        dst[9] = Point::new(2.0, f64::INFINITY);
        let r = ransac_homography(&src, &dst, &RansacConfig::default()).unwrap();
        assert!(!r.inliers[5] && !r.inliers[9]);
        assert!(corner_error(&r.homography, &true_h()) < 2.0);
    }

    #[test]
    fn pure_outliers_give_no_consensus() {
        // Every correspondence random: at 3 px no H gathers 8 chance inliers, and the search
        // runs to max_iterations without panicking.
        let (src, dst, _) = synthetic(500, 0.0, 1.0, 17);
        assert!(ransac_homography(&src, &dst, &RansacConfig::default()).is_none());
    }

    #[test]
    fn mirrored_data_is_not_fitted() {
        // Every correspondence mirrored in x: no orientation-preserving H explains them.
        let (src, dst, _) = synthetic(200, 0.0, 0.0, 13);
        let dst: Vec<Point> = dst.iter().map(|q| Point::new(1920.0 - q.x, q.y)).collect();
        assert!(ransac_homography(&src, &dst, &RansacConfig::default()).is_none());
    }

    #[test]
    fn adaptive_iterations_formula() {
        assert_eq!(needed_iterations(0.999, 1.0, 5000), 1);
        assert_eq!(needed_iterations(0.999, 0.0, 5000), 5000);
        // log(0.001)/log(1 − 0.5⁴) = 107.2
        assert_eq!(needed_iterations(0.999, 0.5, 5000), 108);
        assert_eq!(needed_iterations(0.999, 0.05, 5000), 5000);
    }

    #[test]
    #[ignore = "timing, run with --ignored --nocapture"]
    fn timing_2000_half_outliers() {
        let (src, dst, _) = synthetic(2000, 0.5, 0.5, 21);
        let cfg = RansacConfig::default();
        let reps = 200;
        let mut times = Vec::with_capacity(reps);
        let mut iters = 0;
        for k in 0..reps as u64 {
            let c = RansacConfig {
                seed: k,
                ..cfg.clone()
            };
            let t0 = std::time::Instant::now();
            iters += ransac_homography(&src, &dst, &c).unwrap().iterations;
            times.push(t0.elapsed().as_secs_f64());
        }
        // Median and minimum: the machine is shared, so the mean mostly measures neighbours.
        times.sort_by(f64::total_cmp);
        let (dt, dt_min) = (times[reps / 2], times[0]);
        let h = ransac_homography(&src, &dst, &cfg).unwrap();
        let t1 = std::time::Instant::now();
        let refined =
            crate::geometry::refine::refine_homography(&h.homography, &src, &dst, &h.inliers);
        let dt_ref = t1.elapsed().as_secs_f64();
        println!(
            "ransac_homography 2000 pts, 50% outliers: median {:.3} ms/call (min {:.3}), \
             {:.1} hypotheses/call; refine {:.3} ms; corner err {:.3} px",
            dt * 1e3,
            dt_min * 1e3,
            iters as f64 / reps as f64,
            dt_ref * 1e3,
            corner_error(&refined, &true_h())
        );
    }
}
