//! One pyramid level of the dense refinement: Levenberg–Marquardt on the 8 homography entries
//! plus the correlation's gain and bias, in normalised coordinates, the step restricted to the
//! motion model's directions (`basis`: all of them, an affine map's or a similarity's).
//!
//! Why not `geometry::lm::solve`: its `Problem` trait wants a residual vector and a Jacobian
//! matrix, i.e. 2 × (level pixels) rows materialised per iteration; here the per-pixel pass
//! (`terms.rs`) reduces straight into JᵀJ and Jᵀr, which is also the shape a GPU pass produces.
//! The damping rule is the same (λ down on success, up on failure).
use super::field::border_margin;
use super::terms::{Eval, Frame, Photometric, Sums, NP};
use super::{dst_level, local_scale, map_matrix, src_level, DenseOptions, DstLevel, SrcLevel};
use super::{DenseFailure, FailureKind};
use crate::backend::Backend;
use crate::geometry::Homography;
use crate::image::Gray8;
use nalgebra::{DMatrix, DVector};

/// Result of refining at one level (H in original pixels).
#[derive(Clone, Debug)]
pub struct Refined {
    pub homography: Homography,
    pub similarity: f64,
    pub initial_similarity: f64,
    pub iterations: usize,
    pub converged: bool,
    /// Share of source level pixels that land inside the destination.
    pub overlap: f64,
}

/// A source/destination level pair and the coordinate changes between original pixels, level
/// pixels and the normalised coordinates the parameters live in.
pub(crate) struct LevelPair {
    pub src: SrcLevel,
    pub dst: DstLevel,
    pub frame: Frame,
    /// src level px → src px, dst level px → dst px.
    ds: Homography,
    dd: Homography,
    /// src level px → normalised, dst level px → normalised.
    ns: Homography,
    nd: Homography,
    /// Level pixels cropped from each side of the destination field.
    pub dst_margin: usize,
}

fn normaliser(w: usize, h: usize) -> ([f32; 2], f32, Homography) {
    let c = [(w as f64 - 1.0) / 2.0, (h as f64 - 1.0) / 2.0];
    let r = 0.5 * w.max(h) as f64;
    let n = Homography::new(
        1.0 / r,
        0.0,
        -c[0] / r,
        0.0,
        1.0 / r,
        -c[1] / r,
        0.0,
        0.0,
        1.0,
    );
    ([c[0] as f32, c[1] as f32], r as f32, n)
}

impl LevelPair {
    /// Levels for refining `h` at source long side `side`: the destination is resampled to the
    /// source level's density at the scale of `h` at the source centre.
    pub fn new(src: &Gray8, dst: &Gray8, h: &Homography, side: usize, opts: &DenseOptions) -> Self {
        let centre = ((src.width - 1) as f64 / 2.0, (src.height - 1) as f64 / 2.0);
        let fallback = dst.width.max(dst.height) as f64 / src.width.max(src.height) as f64;
        let s = local_scale(h, centre).unwrap_or(fallback);
        let sl = src_level(src, side, opts);
        Self::with_src(sl, dst, s, opts)
    }

    /// The normalisation is that of the whole levels; the fields are cropped to their interiors
    /// (`field::border_margin`) and the frame's centres moved to match, so the per-pixel pass sees
    /// only pixels free of border artefacts without knowing about margins.
    pub fn with_src(sl: SrcLevel, dst: &Gray8, s: f64, opts: &DenseOptions) -> Self {
        let mut dl = dst_level(dst, &sl.map, s, opts);
        let (mut cs, rs, ns) = normaliser(sl.field.width, sl.field.height);
        let (mut cd, rd, nd) = normaliser(dl.field.width, dl.field.height);
        let margin = border_margin(opts.sigma);
        let (ms, src_field) = sl.field.interior(margin);
        let (md, dst_field) = dl.field.interior(margin);
        for c in cs.iter_mut() {
            *c -= ms as f32;
        }
        for c in cd.iter_mut() {
            *c -= md as f32;
        }
        dl.field = dst_field;
        LevelPair {
            ds: map_matrix(&sl.map),
            dd: map_matrix(&dl.map),
            frame: Frame {
                src_c: cs,
                src_r: rs,
                dst_c: cd,
                dst_r: rd,
            },
            src: SrcLevel {
                map: sl.map,
                field: src_field,
            },
            dst: dl,
            ns,
            nd,
            dst_margin: md,
        }
    }

    /// H (original px) → normalised parameters, m8 = 1; None if not representable.
    pub fn to_params(&self, h: &Homography) -> Option<[f64; 9]> {
        let dd_inv = self.dd.inverse()?;
        let ns_inv = self.ns.inverse()?;
        let m = (self.nd * dd_inv * h * self.ds * ns_inv).normalized()?;
        if m[(2, 2)] <= 0.0 || (m[(2, 2)] - 1.0).abs() > 1e-9 {
            return None;
        }
        let mut out = [0.0; 9];
        for (i, v) in out.iter_mut().enumerate() {
            *v = m[(i / 3, i % 3)];
        }
        Some(out)
    }

    pub fn to_homography(&self, p: &[f64; 9]) -> Option<Homography> {
        let m = Homography::from_row_slice(p);
        let nd_inv = self.nd.inverse()?;
        let ds_inv = self.ds.inverse()?;
        (self.dd * nd_inv * m * self.ns * ds_inv).normalized()
    }

    pub fn sums(
        &self,
        engine: &dyn Backend,
        p: &[f64; 9],
        photo: &Photometric,
        jacobian: bool,
    ) -> Result<Sums, DenseFailure> {
        let m: [f32; 9] = std::array::from_fn(|i| p[i] as f32);
        let evals = [Eval {
            m,
            photo: *photo,
            jacobian,
        }];
        self.sums_many(engine, &evals)?
            .pop()
            .ok_or_else(|| backend_failure("the backend returned no sums"))
    }

    /// Several evaluations in one backend call (one submission on the GPU).
    pub fn sums_many(
        &self,
        engine: &dyn Backend,
        evals: &[Eval],
    ) -> Result<Vec<Sums>, DenseFailure> {
        let out = engine
            .dense_terms(&self.src.field, &self.dst.field, &self.frame, evals)
            .map_err(|e| backend_failure(&e.to_string()))?;
        if out.len() != evals.len() {
            return Err(backend_failure(
                "the backend returned the wrong number of sums",
            ));
        }
        Ok(out)
    }

    pub fn src_pixels(&self) -> f64 {
        (self.src.field.width * self.src.field.height) as f64
    }

    /// Largest displacement, in dst level pixels, of the source level's corners between two
    /// parameter vectors (∞ when either maps a corner to infinity).
    fn corner_shift(&self, a: &[f64; 9], b: &[f64; 9]) -> f64 {
        let (w, h) = (self.src.field.width as f64, self.src.field.height as f64);
        let r = self.frame.src_r as f64;
        let c = (self.frame.src_c[0] as f64, self.frame.src_c[1] as f64);
        let mut worst: f64 = 0.0;
        for (x, y) in [
            (0.0, 0.0),
            (w - 1.0, 0.0),
            (w - 1.0, h - 1.0),
            (0.0, h - 1.0),
        ] {
            let (px, py) = ((x - c.0) / r, (y - c.1) / r);
            let map = |m: &[f64; 9]| {
                let wz = m[6] * px + m[7] * py + m[8];
                (
                    (m[0] * px + m[1] * py + m[2]) / wz,
                    (m[3] * px + m[4] * py + m[5]) / wz,
                )
            };
            let (qa, qb) = (map(a), map(b));
            let d = ((qa.0 - qb.0).powi(2) + (qa.1 - qb.1).powi(2)).sqrt();
            worst = worst.max(if d.is_finite() { d } else { f64::INFINITY });
        }
        worst * self.frame.dst_r as f64
    }
}

pub(crate) fn backend_failure(why: &str) -> DenseFailure {
    DenseFailure {
        kind: FailureKind::Backend,
        reason: format!("dense similarity pass failed on the backend: {why}"),
        partial: None,
    }
}

/// The directions a motion model may step along in the 11 parameters (8 entries of the
/// normalised map, gain, two biases), one per column. A similarity moves m0 = m4 and m1 = −m3
/// together: in the normalised coordinates (isotropic on both sides) that is a similarity in
/// pixels too.
fn basis(model: super::Motion) -> DMatrix<f64> {
    let unit = |i: usize| {
        let mut v = DVector::<f64>::zeros(NP);
        v[i] = 1.0;
        v
    };
    let cols: Vec<DVector<f64>> = match model {
        super::Motion::Homography => (0..NP).map(unit).collect(),
        super::Motion::Affine => (0..NP).filter(|i| *i != 6 && *i != 7).map(unit).collect(),
        super::Motion::Similarity => {
            let mut v = vec![unit(0) + unit(4), unit(3) - unit(1), unit(2), unit(5)];
            v.extend((8..NP).map(unit));
            v
        }
    };
    DMatrix::from_columns(&cols)
}

const UNIT: Photometric = Photometric {
    gain: 1.0,
    bias: [0.0; 2],
};

/// ρ of `h` at source long side `side` (0 when `h` cannot be evaluated).
pub fn similarity_at(
    engine: &dyn Backend,
    src: &Gray8,
    dst: &Gray8,
    h: &Homography,
    side: usize,
    opts: &DenseOptions,
) -> Result<f64, DenseFailure> {
    let lp = LevelPair::new(src, dst, h, side, opts);
    match lp.to_params(h) {
        Some(p) => Ok(lp.sums(engine, &p, &UNIT, false)?.similarity()),
        None => Ok(0.0),
    }
}

/// Stop when no corner moves by more than this many level pixels.
const STEP_TOL_PX: f64 = 0.01;

/// The maps a refinement may reach: those a rigid rig can produce (`plausible.rs`), judged
/// against the same reference and bounds as the result will be.
pub struct Region {
    pub reference: super::plausible::Reference,
    pub bounds: super::plausible::Bounds,
    pub src: (usize, usize),
}

impl Region {
    pub(crate) fn holds(&self, h: &Homography) -> bool {
        super::plausible::implausible(h, self.src, &self.reference, &self.bounds).is_none()
    }
}

/// Refines `h` at one level. Never returns a worse ρ than the start's (steps are only kept when
/// they raise it). From a start inside `region` it never steps out of it: a result outside
/// would be refused anyway, and an optimiser free to run there can leave a plausible basin for
/// a better-scoring implausible optimum that is then refused (on the evaluation set's tuning
/// part, bounding raised the share within 3 px from a hint from 78% to 83%).
pub fn refine_level(
    engine: &dyn Backend,
    src: &Gray8,
    dst: &Gray8,
    h: &Homography,
    side: usize,
    opts: &DenseOptions,
    region: Option<&Region>,
) -> Result<Refined, DenseFailure> {
    let lp = LevelPair::new(src, dst, h, side, opts);
    // Bounded only from a start inside: a start outside may step anywhere that raises ρ.
    let region = region.filter(|r| r.holds(h));
    let total = lp.src_pixels().max(1.0);
    let Some(mut p) = lp.to_params(h) else {
        return Ok(Refined {
            homography: *h,
            similarity: 0.0,
            initial_similarity: 0.0,
            iterations: 0,
            converged: false,
            overlap: 0.0,
        });
    };
    let probe = lp.sums(engine, &p, &UNIT, false)?;
    let initial = probe.similarity();
    let mut photo = probe.best_photometric();
    // ρ does not depend on the photometric parameters, and the per-pixel pass accumulates it the
    // same way with or without the Jacobian: trial steps are judged by the cheap pass, and JᵀJ is
    // formed only where a step was accepted (near an optimum most trials are rejected).
    let mut rho = initial;
    let mut n = probe.n;
    let mut lambda = 1e-3;
    let (mut iterations, mut converged) = (0, false);
    // The model's parameters as directions in the 11 (`basis`): the step is solved in their
    // span, so a similarity or affine refinement keeps the start's other entries.
    let b = basis(opts.model);
    while iterations < opts.max_iterations && n >= 16.0 {
        let cur = lp.sums(engine, &p, &photo, true)?;
        iterations += 1;
        let mut a = DMatrix::<f64>::zeros(NP, NP);
        let mut g = DVector::<f64>::zeros(NP);
        for i in 0..NP {
            for j in 0..NP {
                a[(i, j)] = cur.jtj_at(i, j);
            }
            g[i] = cur.jtr[i];
        }
        let ar = b.transpose() * &a * &b;
        let gr = b.transpose() * &g;
        let k = ar.nrows();
        let mut accepted = false;
        while lambda < 1e8 {
            let mut damped = ar.clone();
            for i in 0..k {
                damped[(i, i)] += lambda * ar[(i, i)].max(1e-9);
            }
            let Some(chol) = damped.cholesky() else {
                lambda *= 10.0;
                continue;
            };
            let delta = &b * chol.solve(&(-&gr));
            if !delta.iter().all(|v| v.is_finite()) {
                lambda *= 10.0;
                continue;
            }
            let mut trial = p;
            for k in 0..8 {
                trial[k] += delta[k];
            }
            let tphoto = Photometric {
                gain: photo.gain + delta[8] as f32,
                bias: [
                    photo.bias[0] + delta[9] as f32,
                    photo.bias[1] + delta[10] as f32,
                ],
            };
            let step = lp.corner_shift(&p, &trial);
            if let Some(r) = region {
                if !lp.to_homography(&trial).is_some_and(|t| r.holds(&t)) {
                    // Outside the rig's maps: as if ρ had not risen (a shorter step may stay in).
                    if step < STEP_TOL_PX {
                        converged = true;
                        break;
                    }
                    lambda *= 4.0;
                    continue;
                }
            }
            let ts = lp.sums(engine, &trial, &tphoto, false)?;
            let trho = ts.similarity();
            if step.is_finite() && trho > rho && ts.n >= opts.min_overlap * total {
                p = trial;
                photo = tphoto;
                n = ts.n;
                rho = trho;
                lambda = (lambda / 4.0).max(1e-7);
                accepted = true;
                if step < STEP_TOL_PX {
                    converged = true;
                }
                break;
            }
            if step < STEP_TOL_PX {
                // The model's step is already negligible and still does not help: an optimum.
                converged = true;
                break;
            }
            lambda *= 4.0;
        }
        if converged || !accepted {
            converged = converged || lambda >= 1e8;
            break;
        }
    }
    Ok(Refined {
        homography: lp.to_homography(&p).unwrap_or(*h),
        similarity: rho,
        initial_similarity: initial,
        iterations,
        converged,
        overlap: n / total,
    })
}
