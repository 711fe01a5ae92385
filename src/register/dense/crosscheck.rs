//! A second, independent criterion for a dense optimum: normalised mutual information (NMI) of
//! the two images' gradient *magnitudes*, against the same null alignments as `confidence.rs`.
//!
//! ρ (`terms.rs`) scores how well gradient *orientations* line up. A wrong optimum found by
//! maximising ρ has, by construction, a high ρ; whether it also stands out in a statistic that
//! was not maximised is fair evidence. NMI of gradient magnitudes ignores orientation and
//! scores co-occurrence of strong and weak edges: chance alignment of a few edge directions
//! (street lines on a night frame, a facade's rows) rarely makes the whole frame's magnitudes
//! agree. Magnitudes are binned by each image's own quantiles, so gain, offset and the noise
//! floor of a dark visible frame do not move the bins. The score is a z-score over the null
//! like [`super::confidence::judge`]'s, with its own floor on the spread.
use super::confidence::null_alignments;
use crate::features::pyramid::{working_image, LevelMap};
use crate::geometry::Homography;
use crate::image::Gray8;

/// Histogram bins per image.
const BINS: usize = 16;
/// Floor on the null's spread (NMI units): a handful of samples can have a tiny one.
const STD_FLOOR: f64 = 0.002;
/// Gaussian σ of the gradient, level px: wide enough that read noise of a dark frame does not
/// dominate the magnitudes.
const SIGMA: f32 = 1.5;

/// The second criterion's verdict.
#[derive(Clone, Debug, PartialEq)]
pub struct CrossCheck {
    /// NMI at the optimum (1 = independent, 2 = identical).
    pub nmi: f64,
    pub null_mean: f64,
    pub null_max: f64,
    /// (nmi − null mean) / max(null std, floor); 0 without enough null alignments.
    pub z: f64,
    /// How far (source px) the second criterion's own best translation of the optimum lies
    /// from it, searched over ±[`PEAK_RADIUS`] source level px ([`nmi_peak_offset`]).
    pub peak_offset_px: f64,
    /// The same in source level px (the search's grid unit).
    pub peak_offset_level_px: f64,
}

/// Half-width of the second criterion's translation search, source level px.
pub const PEAK_RADIUS: i32 = 6;

/// Where the second criterion peaks near `h`: NMI at `h` composed with every source
/// translation on a grid of ±[`PEAK_RADIUS`] source level px, one level px apart; returns the
/// best one's distance from `h` in source px and in level px (0 when nothing can be
/// evaluated). ρ and this
/// NMI are independent criteria; on a correct optimum both peak at the truth, while an
/// optimum that ρ found on chance structure of a low-texture frame has the NMI peak several
/// px away, at the truth (TNO 03's low-texture crop: 7.8 px, where B and MIND both confirm
/// the truth within 1.4 px).
fn nmi_peak_offset(s: &Mag, d: &Mag, h: &Homography, need: f64) -> (f64, f64) {
    let (mut best, mut at, mut at_level) = (f64::NEG_INFINITY, (0.0f64, 0.0f64), 0.0f64);
    for j in -PEAK_RADIUS..=PEAK_RADIUS {
        for i in -PEAK_RADIUS..=PEAK_RADIUS {
            let (dx, dy) = (i as f64 * s.map.sx, j as f64 * s.map.sy);
            let t = Homography::new(1.0, 0.0, dx, 0.0, 1.0, dy, 0.0, 0.0, 1.0);
            let (v, n) = nmi_at(s, d, &(*h * t));
            // Ties keep the smaller move (the scan order is fixed, so this is deterministic).
            let closer = dx.hypot(dy) < at.0.hypot(at.1);
            if n >= need && (v > best || (v == best && closer)) {
                best = v;
                at = (dx, dy);
                at_level = (i as f64).hypot(j as f64);
            }
        }
    }
    if best.is_finite() {
        (at.0.hypot(at.1), at_level)
    } else {
        (0.0, 0.0)
    }
}

struct Mag {
    w: usize,
    h: usize,
    map: LevelMap,
    /// Quantised magnitude per pixel (0..BINS).
    bin: Vec<u8>,
}

fn magnitudes(img: &Gray8, side: usize) -> Mag {
    let (lvl, map) = working_image(img, side);
    let b = crate::cpu::dense_field::blur(&lvl, SIGMA);
    let (w, h) = (lvl.width, lvl.height);
    let mut m = vec![0f32; w * h];
    for y in 1..h.saturating_sub(1) {
        for x in 1..w.saturating_sub(1) {
            let gx = b[y * w + x + 1] - b[y * w + x - 1];
            let gy = b[(y + 1) * w + x] - b[(y - 1) * w + x];
            m[y * w + x] = (gx * gx + gy * gy).sqrt();
        }
    }
    let mut sorted = m.clone();
    sorted.sort_by(f32::total_cmp);
    let edges: Vec<f32> = (1..BINS)
        .map(|k| sorted[(k * sorted.len() / BINS).min(sorted.len() - 1)])
        .collect();
    let bin = m
        .iter()
        .map(|v| edges.iter().take_while(|e| v > e).count() as u8)
        .collect();
    Mag { w, h, map, bin }
}

fn entropy(p: &[f64], n: f64) -> f64 {
    p.iter()
        .filter(|&&c| c > 0.0)
        .map(|&c| {
            let q = c / n;
            -q * q.ln()
        })
        .sum()
}

/// NMI of the two magnitude images under `h` (src px → dst px) and the number of samples.
fn nmi_at(s: &Mag, d: &Mag, h: &Homography) -> (f64, f64) {
    let mut joint = vec![0f64; BINS * BINS];
    let mut n = 0.0;
    for y in 1..s.h.saturating_sub(1) {
        for x in 1..s.w.saturating_sub(1) {
            let (px, py) = (
                s.map.sx * x as f64 + s.map.ox,
                s.map.sy * y as f64 + s.map.oy,
            );
            let wq = h[(2, 0)] * px + h[(2, 1)] * py + h[(2, 2)];
            if wq.is_nan() || wq.abs() <= 1e-12 {
                continue;
            }
            let u = (h[(0, 0)] * px + h[(0, 1)] * py + h[(0, 2)]) / wq;
            let v = (h[(1, 0)] * px + h[(1, 1)] * py + h[(1, 2)]) / wq;
            let (lx, ly) = ((u - d.map.ox) / d.map.sx, (v - d.map.oy) / d.map.sy);
            let (ix, iy) = (lx.round(), ly.round());
            if !(ix >= 1.0 && iy >= 1.0 && ix < (d.w - 1) as f64 && iy < (d.h - 1) as f64) {
                continue;
            }
            let db = d.bin[iy as usize * d.w + ix as usize] as usize;
            let sb = s.bin[y * s.w + x] as usize;
            joint[sb * BINS + db] += 1.0;
            n += 1.0;
        }
    }
    if n < 1.0 {
        return (0.0, 0.0);
    }
    let mut ps = [0f64; BINS];
    let mut pd = [0f64; BINS];
    for (k, &c) in joint.iter().enumerate() {
        ps[k / BINS] += c;
        pd[k % BINS] += c;
    }
    let hj = entropy(&joint, n);
    let v = if hj > 0.0 {
        (entropy(&ps, n) + entropy(&pd, n)) / hj
    } else {
        0.0
    };
    (v, n)
}

/// The second criterion at `h`, the source at long side `side` (the finest level) and the
/// destination at the same pixel density.
pub fn cross_check(src: &Gray8, dst: &Gray8, h: &Homography, side: usize) -> CrossCheck {
    let s = magnitudes(src, side);
    let scale = super::local_scale(
        h,
        (
            (src.width as f64 - 1.0) / 2.0,
            (src.height as f64 - 1.0) / 2.0,
        ),
    )
    .unwrap_or(1.0);
    let long = dst.width.max(dst.height);
    let dside = ((long as f64 / (s.map.sx * scale)).round() as usize)
        .clamp(super::MIN_SIDE.min(long), long);
    let d = magnitudes(dst, dside);
    let (nmi, _) = nmi_at(&s, &d, h);
    let need = 0.25 * (s.w * s.h) as f64;
    let (peak_offset_px, peak_offset_level_px) = nmi_peak_offset(&s, &d, h, need);
    let null: Vec<f64> = null_alignments(src, h)
        .iter()
        .map(|a| nmi_at(&s, &d, a))
        .filter(|(_, n)| *n >= need)
        .map(|(v, _)| v)
        .collect();
    if null.len() < 4 {
        return CrossCheck {
            nmi,
            null_mean: 0.0,
            null_max: 0.0,
            z: 0.0,
            peak_offset_px,
            peak_offset_level_px,
        };
    }
    let k = null.len() as f64;
    let mean = null.iter().sum::<f64>() / k;
    let std = (null.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / k).sqrt();
    let max = null.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let z = (nmi - mean) / std.max(STD_FLOOR);
    CrossCheck {
        nmi,
        null_mean: mean,
        null_max: max,
        z: if z.is_finite() { z } else { 0.0 },
        peak_offset_px,
        peak_offset_level_px,
    }
}

/// Why an optimum is refused when the second criterion peaks more than `bound` finest-level px
/// from it (`None`: it stands, or the gate is off with `bound` ≤ 0).
pub(crate) fn peak_refusal(cross: &CrossCheck, bound: f64) -> Option<String> {
    let off = cross.peak_offset_level_px;
    (bound > 0.0 && (off > bound || off.is_nan())).then(|| {
        format!(
            "the second criterion (NMI of gradient magnitudes) peaks {:.1} px ({off:.1} level \
             px) from the dense optimum (bound {bound:.1} level px)",
            cross.peak_offset_px
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scene(w: usize, h: usize, seed: u64) -> Gray8 {
        super::super::rectangles(w, h, seed, 30, 4)
    }

    #[test]
    fn the_true_alignment_stands_out_and_a_wrong_scene_does_not() {
        let a = scene(160, 120, 1);
        let b = scene(160, 120, 2);
        let id = Homography::identity();
        let right = cross_check(&a, &a, &id, 128);
        let wrong = cross_check(&a, &b, &id, 128);
        // The same image at the identity: every bin pair on the diagonal, NMI 2.
        assert!((right.nmi - 2.0).abs() < 1e-9, "{right:?}");
        assert!(right.nmi > right.null_max && right.z > 3.0, "{right:?}");
        assert!(wrong.nmi < right.nmi - 0.3, "{wrong:?} vs {right:?}");
        assert!(wrong.z < right.z / 2.0, "{wrong:?} vs {right:?}");
        // At the truth the second criterion peaks there too; moved by 3 level px (2.5 source
        // px each at this size), it peaks back at the truth.
        assert_eq!(right.peak_offset_px, 0.0, "{right:?}");
        let step = 160.0 / 128.0;
        let moved = Homography::new(1.0, 0.0, 3.0 * step, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        let off = cross_check(&a, &a, &moved, 128);
        assert!(
            (off.peak_offset_px - 3.0 * step).abs() < 0.6 * step,
            "{off:?}"
        );
        assert_eq!(off.peak_offset_level_px, 3.0, "{off:?}");
    }
}
