//! Intensity-based registration of two images of the same scene by normalised mutual
//! information, NMI = (H(A) + H(B)) / H(A, B), over an affine map or a full homography. It
//! re-registers the TNO infrared/visible pairs offline (`examples/tno_truth.rs`) to build the
//! cross-modal truth, and, at a reduced size, lets a test check the stored table. It shares
//! nothing with `src/register/dense` on purpose: a truth found with the orientation-field similarity
//! would agree with the dense method by construction and could not measure it.
//!
//! The homography (fixed px → moving px, both at full resolution) is parameterised by the
//! displacements of the fixed frame's four corners, in 8 modes of unit corner motion (x/y
//! translation, scale, rotation, aspect, shear, two keystones), so every parameter is in pixels
//! and a step of s moves each corner by s px: one step size fits all of them, and a bound on
//! the mean corner displacement ([`mean_move`]) needs no mapping of points.
use crate::geometry::Homography;
use crate::image::{Gray8, Plane};
use nalgebra::{SMatrix, SVector};
use rayon::prelude::*;

pub type PlaneF = Plane<f32>;

/// What the intensities of a level are, and how they are binned.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NmiOptions {
    pub bins: usize,
    /// Gaussian blur, in level pixels, applied after downsampling: it smooths the criterion
    /// (fewer local maxima at integer shifts, where interpolation blurs least).
    pub sigma: f32,
    /// Share of the width and of the height left out on each side of the fixed image. The
    /// criterion is summed over this fixed domain whatever the homography, and a homography
    /// that maps any of it outside the moving image scores 0: NMI over a varying overlap
    /// favours shrinking the overlap onto its best-matching part, and sampling clamped to the
    /// edge rewards the flat streaks the clamp makes; both made the search drift by tens of px.
    /// So the margin also bounds the correction the search can find.
    pub margin: f64,
}

impl Default for NmiOptions {
    fn default() -> Self {
        NmiOptions {
            bins: 32,
            sigma: 1.0,
            margin: 0.08,
        }
    }
}

pub fn to_f32(g: &Gray8) -> PlaneF {
    PlaneF::from_vec(
        g.width,
        g.height,
        g.data.iter().map(|&v| f32::from(v)).collect(),
    )
}

/// Separable Gaussian blur, clamp-to-edge.
pub fn blur(img: &PlaneF, sigma: f32) -> PlaneF {
    if sigma <= 0.0 || img.is_empty() {
        return img.clone();
    }
    let r = (3.0 * sigma).ceil() as isize;
    let k: Vec<f32> = (-r..=r)
        .map(|i| (-(i * i) as f32 / (2.0 * sigma * sigma)).exp())
        .collect();
    let sum: f32 = k.iter().sum();
    let k: Vec<f32> = k.iter().map(|v| v / sum).collect();
    let (w, h) = (img.width, img.height);
    let pass = |src: &[f32], horizontal: bool| -> Vec<f32> {
        let mut out = vec![0f32; w * h];
        out.par_chunks_mut(w).enumerate().for_each(|(y, row)| {
            for (x, o) in row.iter_mut().enumerate() {
                let mut acc = 0f32;
                for (i, &wk) in k.iter().enumerate() {
                    let d = i as isize - r;
                    let (sx, sy) = if horizontal {
                        ((x as isize + d).clamp(0, w as isize - 1) as usize, y)
                    } else {
                        (x, (y as isize + d).clamp(0, h as isize - 1) as usize)
                    };
                    acc += wk * src[sy * w + sx];
                }
                *o = acc;
            }
        });
        out
    };
    let tmp = pass(&img.data, true);
    PlaneF::from_vec(w, h, pass(&tmp, false))
}

/// Mean of each k×k block (the level's pixel centre is the block's centre, see [`to_level`]).
pub fn downsample(img: &PlaneF, k: usize) -> PlaneF {
    if k <= 1 {
        return img.clone();
    }
    let (w, h) = (img.width / k, img.height / k);
    let mut out = PlaneF::new(w, h);
    let norm = 1.0 / (k * k) as f32;
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0f32;
            for dy in 0..k {
                let row = &img.data[(y * k + dy) * img.width + x * k..][..k];
                acc += row.iter().sum::<f32>();
            }
            out.data[y * w + x] = acc * norm;
        }
    }
    out
}

/// Square root of the gradient magnitude after a Gaussian blur σ: the second, structural
/// criterion. The root spreads its heavy-tailed distribution (most pixels flat) over the bins.
pub fn gradient_magnitude(img: &PlaneF, sigma: f32) -> PlaneF {
    let b = blur(img, sigma);
    let (w, h) = (b.width, b.height);
    let mut out = PlaneF::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
            let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
            let gx = b.data[y * w + xp] - b.data[y * w + xm];
            let gy = b.data[yp * w + x] - b.data[ym * w + x];
            out.data[y * w + x] = (gx * gx + gy * gy).sqrt().sqrt();
        }
    }
    out
}

/// The image minus its Gaussian blur σ: removes vignetting and slow illumination gradients,
/// which belong to the camera or the weather rather than to the scene's geometry.
pub fn detrend(img: &PlaneF, sigma: f32) -> PlaneF {
    let b = blur(img, sigma);
    PlaneF::from_vec(
        img.width,
        img.height,
        img.data.iter().zip(&b.data).map(|(a, b)| a - b).collect(),
    )
}

/// Full-resolution px → level px for a level downsampled by k.
pub fn to_level(k: usize) -> Homography {
    let s = 1.0 / k as f64;
    Homography::new(s, 0.0, 0.5 * s - 0.5, 0.0, s, 0.5 * s - 0.5, 0.0, 0.0, 1.0)
}

/// The (lo, hi) intensities the bins span: the 0.5% and 99.5% quantiles, so a few saturated
/// pixels do not squeeze the rest into a few bins.
fn range(img: &PlaneF) -> (f32, f32) {
    let mut v = img.data.clone();
    v.sort_by(f32::total_cmp);
    let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
    let (lo, hi) = (q(0.005), q(0.995));
    (lo, if hi > lo { hi } else { lo + 1.0 })
}

/// One pyramid level of a fixed/moving pair, ready for [`Level::nmi`].
pub struct Level {
    pub factor: usize,
    /// The fixed image's bin coordinate per pixel (fixed pixels never move, so binned once).
    fixed_t: Vec<f32>,
    fixed_size: (usize, usize),
    moving: PlaneF,
    moving_range: (f32, f32),
    opts: NmiOptions,
}

impl Level {
    /// `fixed`, `moving` at full resolution; the level is downsampled by `factor`, then blurred.
    pub fn new(fixed: &PlaneF, moving: &PlaneF, factor: usize, opts: &NmiOptions) -> Level {
        let f = blur(&downsample(fixed, factor), opts.sigma);
        let moving = blur(&downsample(moving, factor), opts.sigma);
        let (lo, hi) = range(&f);
        let top = (opts.bins - 1) as f32;
        let fixed_t = f
            .data
            .iter()
            .map(|&v| ((v - lo) / (hi - lo) * top).clamp(0.0, top))
            .collect();
        Level {
            factor,
            fixed_t,
            fixed_size: (f.width, f.height),
            moving_range: range(&moving),
            moving,
            opts: *opts,
        }
    }

    /// NMI with `h` (full-resolution fixed px → moving px) over the fixed domain (see
    /// [`NmiOptions::margin`]); 0, below any real value (≥ 1), for a degenerate `h`.
    pub fn nmi(&self, h: &Homography) -> f64 {
        let m = self.opts.margin;
        self.nmi_in(h, [m, m, 1.0 - m, 1.0 - m])
    }

    /// NMI over the part `[x0, y0, x1, y1]` (shares of the width and height) of the fixed
    /// frame: a block's own optimum shows how far the scene departs from one homography there.
    pub fn nmi_in(&self, h: &Homography, region: [f64; 4]) -> f64 {
        let s = to_level(self.factor);
        let Some(si) = s.inverse() else {
            return 0.0;
        };
        let hl = s * h * si;
        let (fw, fh) = self.fixed_size;
        let (mw, mh) = (self.moving.width, self.moving.height);
        let bins = self.opts.bins;
        let at = |f: f64, n: usize| ((f.clamp(0.0, 1.0) * n as f64).round() as usize).min(n);
        let (x0, y0, x1, y1) = (
            at(region[0], fw),
            at(region[1], fh),
            at(region[2], fw),
            at(region[3], fh),
        );
        if x1 <= x0 + 1 || y1 <= y0 + 1 || mw < 2 || mh < 2 {
            return 0.0;
        }
        // The domain is a rectangle: its image lies inside the moving frame when its corners
        // do, with w > 0 at all of them (no horizon crosses it).
        let (umax, vmax) = ((mw - 1) as f64, (mh - 1) as f64);
        for (cx, cy) in [(x0, y0), (x1 - 1, y0), (x1 - 1, y1 - 1), (x0, y1 - 1)] {
            let (xf, yf) = (cx as f64, cy as f64);
            let w = hl[(2, 0)] * xf + hl[(2, 1)] * yf + hl[(2, 2)];
            let u = (hl[(0, 0)] * xf + hl[(0, 1)] * yf + hl[(0, 2)]) / w;
            let v = (hl[(1, 0)] * xf + hl[(1, 1)] * yf + hl[(1, 2)]) / w;
            if !(w > 0.0 && u >= 0.0 && v >= 0.0 && u < umax && v < vmax) {
                return 0.0;
            }
        }
        let (lo, hi) = self.moving_range;
        let top = (bins - 1) as f32;
        let scale = top / (hi - lo);
        // Clamped only against rounding: the bilinear neighbours (+1 in x and y) must exist.
        let (umax, vmax) = (umax - 1e-9, vmax - 1e-9);
        let rows: Vec<usize> = (y0..y1).collect();
        // Fixed row bands summed in band order: the total does not depend on the thread count,
        // so the optimiser's accept/reject decisions are reproducible.
        let parts: Vec<Vec<f64>> = rows
            .par_chunks(8)
            .map(|band| {
                let mut hist = vec![0f64; bins * bins];
                for &y in band {
                    let yf = y as f64;
                    for x in x0..x1 {
                        let xf = x as f64;
                        let w = hl[(2, 0)] * xf + hl[(2, 1)] * yf + hl[(2, 2)];
                        let u = (hl[(0, 0)] * xf + hl[(0, 1)] * yf + hl[(0, 2)]) / w;
                        let v = (hl[(1, 0)] * xf + hl[(1, 1)] * yf + hl[(1, 2)]) / w;
                        if !(u.is_finite() && v.is_finite()) {
                            continue;
                        }
                        let (u, v) = (u.clamp(0.0, umax), v.clamp(0.0, vmax));
                        let (iu, iv) = (u as usize, v as usize);
                        let (fx, fy) = ((u - iu as f64) as f32, (v - iv as f64) as f32);
                        let i = iv * mw + iu;
                        let d = &self.moving.data;
                        let top_row = d[i] + fx * (d[i + 1] - d[i]);
                        let bot_row = d[i + mw] + fx * (d[i + mw + 1] - d[i + mw]);
                        let val = top_row + fy * (bot_row - top_row);
                        let tb = ((val - lo) * scale).clamp(0.0, top);
                        let ta = self.fixed_t[y * fw + x];
                        // Linear Parzen window in both axes: the histogram, hence NMI, is
                        // continuous in the parameters.
                        let (ia, ib) = ((ta as usize).min(bins - 2), (tb as usize).min(bins - 2));
                        let (wa, wb) = ((ta - ia as f32) as f64, (tb - ib as f32) as f64);
                        let c = ia * bins + ib;
                        hist[c] += (1.0 - wa) * (1.0 - wb);
                        hist[c + 1] += (1.0 - wa) * wb;
                        hist[c + bins] += wa * (1.0 - wb);
                        hist[c + bins + 1] += wa * wb;
                    }
                }
                hist
            })
            .collect();
        let mut hist = vec![0f64; bins * bins];
        for p in &parts {
            for (a, b) in hist.iter_mut().zip(p) {
                *a += b;
            }
        }
        let n: f64 = hist.iter().sum();
        if n <= 0.0 {
            return 0.0;
        }
        let ent = |it: &mut dyn Iterator<Item = f64>| -> f64 {
            it.filter(|&c| c > 0.0)
                .map(|c| {
                    let p = c / n;
                    -p * p.ln()
                })
                .sum()
        };
        let ha = ent(&mut (0..bins).map(|a| hist[a * bins..(a + 1) * bins].iter().sum()));
        let hb = ent(&mut (0..bins).map(|b| (0..bins).map(|a| hist[a * bins + b]).sum()));
        let hab = ent(&mut hist.iter().copied());
        if hab > 0.0 {
            (ha + hb) / hab
        } else {
            0.0
        }
    }
}

/// The 8-mode corner parameterisation of homographies on a `width`×`height` frame (module doc).
#[derive(Clone, Copy, Debug)]
pub struct CornerModel {
    pub width: usize,
    pub height: usize,
}

impl CornerModel {
    /// Frame corners, clockwise from top-left, full-resolution px.
    pub fn corners(&self) -> [(f64, f64); 4] {
        let (w, h) = (self.width as f64 - 1.0, self.height as f64 - 1.0);
        [(0.0, 0.0), (w, 0.0), (w, h), (0.0, h)]
    }

    /// Corner displacements for parameters q (each mode moves every corner by |q_j| px).
    pub fn displacements(&self, q: &[f64; 8]) -> [(f64, f64); 4] {
        let (a, b) = (
            (self.width as f64 - 1.0) / 2.0,
            (self.height as f64 - 1.0) / 2.0,
        );
        let r = a.hypot(b);
        let signs = [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)];
        signs.map(|(sx, sy): (f64, f64)| {
            let (x, y) = (sx * a / r, sy * b / r);
            let modes = [
                (1.0, 0.0),
                (0.0, 1.0),
                (x, y),
                (-y, x),
                (x, -y),
                (y, x),
                (sx * sy, 0.0),
                (0.0, sx * sy),
            ];
            modes
                .iter()
                .zip(q)
                .fold((0.0, 0.0), |(dx, dy), (&(mx, my), &c)| {
                    (dx + c * mx, dy + c * my)
                })
        })
    }

    /// The homography moving each corner by its displacement (an exact 4-point solve in
    /// coordinates centred on the frame and scaled by its half-width, for conditioning).
    pub fn homography(&self, q: &[f64; 8]) -> Homography {
        let (cx, cy) = (
            (self.width as f64 - 1.0) / 2.0,
            (self.height as f64 - 1.0) / 2.0,
        );
        let s = cx.max(cy);
        let t = Homography::new(1.0 / s, 0.0, -cx / s, 0.0, 1.0 / s, -cy / s, 0.0, 0.0, 1.0);
        let mut m = SMatrix::<f64, 8, 8>::zeros();
        let mut rhs = SVector::<f64, 8>::zeros();
        for (i, ((x, y), (dx, dy))) in self.corners().iter().zip(self.displacements(q)).enumerate()
        {
            let (xs, ys) = ((x - cx) / s, (y - cy) / s);
            let (u, v) = ((x + dx - cx) / s, (y + dy - cy) / s);
            let r0 = [xs, ys, 1.0, 0.0, 0.0, 0.0, -xs * u, -ys * u];
            let r1 = [0.0, 0.0, 0.0, xs, ys, 1.0, -xs * v, -ys * v];
            for j in 0..8 {
                m[(2 * i, j)] = r0[j];
                m[(2 * i + 1, j)] = r1[j];
            }
            rhs[2 * i] = u;
            rhs[2 * i + 1] = v;
        }
        let p = m.lu().solve(&rhs).unwrap_or_else(|| {
            let mut id = SVector::<f64, 8>::zeros();
            id[0] = 1.0;
            id[4] = 1.0;
            id
        });
        let hn = Homography::new(p[0], p[1], p[2], p[3], p[4], p[5], p[6], p[7], 1.0);
        let ti = t.inverse().unwrap_or_else(Homography::identity);
        let h = ti * hn * t;
        h / h[(2, 2)]
    }
}

/// Mean distance of the frame's corners under `a` and under `b` (full-resolution px).
pub fn corner_distance(a: &Homography, b: &Homography, size: (usize, usize)) -> f64 {
    let model = CornerModel {
        width: size.0,
        height: size.1,
    };
    let map = |h: &Homography, (x, y): (f64, f64)| {
        let w = h[(2, 0)] * x + h[(2, 1)] * y + h[(2, 2)];
        (
            (h[(0, 0)] * x + h[(0, 1)] * y + h[(0, 2)]) / w,
            (h[(1, 0)] * x + h[(1, 1)] * y + h[(1, 2)]) / w,
        )
    };
    model
        .corners()
        .iter()
        .map(|&c| {
            let (p, q) = (map(a, c), map(b, c));
            (p.0 - q.0).hypot(p.1 - q.1)
        })
        .sum::<f64>()
        / 4.0
}

/// Hooke–Jeeves pattern search (maximises `f`): probe ±step along each mode, keep what
/// improves, extrapolate along a successful sweep, halve the step when a sweep finds nothing.
/// Only the first `dims` modes move (4: similarity, 6: affine, 8: homography). Derivative-free
/// and deterministic; `max_evals` bounds the cost.
pub fn pattern_search(
    f: &dyn Fn(&[f64; 8]) -> f64,
    start: [f64; 8],
    dims: usize,
    step: f64,
    min_step: f64,
    max_evals: usize,
) -> ([f64; 8], f64, usize) {
    let mut evals = 1usize;
    let mut base = start;
    let mut fb = f(&base);
    let mut s = step;
    let explore = |from: [f64; 8], f_from: f64, s: f64, evals: &mut usize| {
        let (mut x, mut fx) = (from, f_from);
        for j in 0..dims.min(8) {
            for dir in [1.0, -1.0] {
                let mut c = x;
                c[j] += dir * s;
                let fc = f(&c);
                *evals += 1;
                if fc > fx {
                    (x, fx) = (c, fc);
                    break;
                }
            }
        }
        (x, fx)
    };
    while s >= min_step && evals < max_evals {
        let (mut x, mut fx) = explore(base, fb, s, &mut evals);
        if fx > fb {
            while evals < max_evals {
                let p: [f64; 8] = std::array::from_fn(|j| 2.0 * x[j] - base[j]);
                (base, fb) = (x, fx);
                let fp = f(&p);
                evals += 1;
                let (xp, fxp) = explore(p, fp, s, &mut evals);
                if fxp > fb {
                    (x, fx) = (xp, fxp);
                } else {
                    break;
                }
            }
        } else {
            s *= 0.5;
        }
    }
    (base, fb, evals)
}

/// One coarse-to-fine registration run.
#[derive(Clone, Debug)]
pub struct MiResult {
    pub params: [f64; 8],
    pub homography: Homography,
    /// NMI at the finest level.
    pub nmi: f64,
    pub evals: usize,
}

/// The levels of a pyramid (factor, first step px, last step px): coarse steps search, the
/// full-resolution level polishes to 0.05 px.
pub const SCHEDULE: [(usize, f64, f64); 3] = [(4, 4.0, 0.5), (2, 1.0, 0.12), (1, 0.25, 0.05)];

/// What the search may move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SearchOptions {
    /// Active modes: 4 similarity, 6 affine, 8 homography. Affine by default: on the TNO pairs
    /// the two keystone modes are weakly determined and soak up parallax, so the two criteria
    /// disagreed far more often with them (see `docs/CROSSMODAL.md`, "Truth").
    pub dims: usize,
    /// Largest mean corner displacement from the published registration (q = 0), px: beyond
    /// it the criterion scores 0. The TNO pairs are registered to a few px; where NMI keeps
    /// rising far beyond that, it is following something else (vignetting, smoke, parallax),
    /// and a result at this bound says so.
    pub max_move: f64,
}

impl Default for SearchOptions {
    fn default() -> Self {
        SearchOptions {
            dims: 6,
            max_move: 20.0,
        }
    }
}

/// Mean corner displacement of parameters `q` (px).
pub fn mean_move(model: &CornerModel, q: &[f64; 8]) -> f64 {
    model
        .displacements(q)
        .iter()
        .map(|(dx, dy)| dx.hypot(*dy))
        .sum::<f64>()
        / 4.0
}

/// Coarse-to-fine NMI maximisation from `start` over prebuilt `levels` (one per [`SCHEDULE`]
/// entry, same order).
pub fn register(
    levels: &[Level],
    model: &CornerModel,
    start: [f64; 8],
    opts: &SearchOptions,
) -> MiResult {
    let mut q = start;
    let (mut best, mut evals) = (0.0, 0);
    for (level, &(_, step, min_step)) in levels.iter().zip(SCHEDULE.iter()) {
        let f = |p: &[f64; 8]| {
            if mean_move(model, p) > opts.max_move {
                0.0
            } else {
                level.nmi(&model.homography(p))
            }
        };
        let (qn, v, e) = pattern_search(&f, q, opts.dims, step, min_step, 4000);
        (q, best, evals) = (qn, v, evals + e);
    }
    MiResult {
        params: q,
        homography: model.homography(&q),
        nmi: best,
        evals,
    }
}

/// The pyramid of [`SCHEDULE`] for a fixed/moving pair.
pub fn pyramid(fixed: &PlaneF, moving: &PlaneF, opts: &NmiOptions) -> Vec<Level> {
    SCHEDULE
        .iter()
        .map(|&(k, ..)| Level::new(fixed, moving, k, opts))
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn corner_modes_move_each_corner_by_the_parameter() {
        let model = CornerModel {
            width: 768,
            height: 576,
        };
        for j in 0..8 {
            let mut q = [0.0; 8];
            q[j] = 2.5;
            let h = model.homography(&q);
            let d = corner_distance(&h, &Homography::identity(), (768, 576));
            assert!((d - 2.5).abs() < 1e-9, "mode {j}: {d}");
        }
        let h = model.homography(&[3.0, -2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert!((h[(0, 2)] - 3.0).abs() < 1e-9 && (h[(1, 2)] + 2.0).abs() < 1e-9);
    }

    #[test]
    fn nmi_recovers_a_known_shift_and_scale() {
        // A smooth random texture and a contrast-inverted, moved copy of it: the optimum must
        // be the motion used to make the copy.
        let (w, h) = (192, 144);
        let mut rng = crate::rng::SplitMix64::new(5);
        let noise = PlaneF::from_vec(
            w,
            h,
            (0..w * h).map(|_| rng.next_f64() as f32 * 255.0).collect(),
        );
        let fixed = blur(&noise, 2.0);
        let model = CornerModel {
            width: w,
            height: h,
        };
        let q_true = [1.3, -0.7, 0.8, 0.0, 0.0, 0.0, 0.0, 0.0];
        let ht = model.homography(&q_true);
        let hi = ht.inverse().unwrap();
        // moving(H·p) = 255 − fixed(p).
        let mut moving = PlaneF::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f64, y as f64);
                let ww = hi[(2, 0)] * xf + hi[(2, 1)] * yf + hi[(2, 2)];
                let u = ((hi[(0, 0)] * xf + hi[(0, 1)] * yf + hi[(0, 2)]) / ww).clamp(0.0, 190.9);
                let v = ((hi[(1, 0)] * xf + hi[(1, 1)] * yf + hi[(1, 2)]) / ww).clamp(0.0, 142.9);
                let (x0, y0) = (u as usize, v as usize);
                let (fx, fy) = ((u - x0 as f64) as f32, (v - y0 as f64) as f32);
                let p = |xx: usize, yy: usize| fixed.data[yy * w + xx];
                let t = p(x0, y0) + fx * (p(x0 + 1, y0) - p(x0, y0));
                let b = p(x0, y0 + 1) + fx * (p(x0 + 1, y0 + 1) - p(x0, y0 + 1));
                moving.data[y * w + x] = 255.0 - (t + fy * (b - t));
            }
        }
        let opts = NmiOptions {
            sigma: 0.5,
            ..NmiOptions::default()
        };
        let levels: Vec<Level> = [(1usize, 0.5, 0.02)]
            .iter()
            .map(|&(k, ..)| Level::new(&fixed, &moving, k, &opts))
            .collect();
        let f = |p: &[f64; 8]| levels[0].nmi(&model.homography(p));
        let (q, v, _) = pattern_search(&f, [0.0; 8], 8, 0.5, 0.02, 4000);
        let d = corner_distance(&model.homography(&q), &ht, (w, h));
        assert!(d < 0.1, "corner distance {d}, nmi {v}, q {q:?}");
    }
}
