//! What a whole flight says about one rig homography (docs/BATCH.md, "Flight evidence").
//!
//! A single frame's dense optimum is refused when it does not stand out of the frame's null (the
//! moved alignments of `dense::confidence`): on a dark or featureless frame the true alignment
//! beats the far ones by too little. A rig is fixed, so every frame of a flight is a fresh sample
//! of the same question: the true H lies under the structure of every frame, while what makes a
//! wrong H or a far alignment score well (a chance overlap of edges, noise) changes from frame to
//! frame. Averaged over F frames, ρ at the true H stays at its level and the far alignments'
//! scores fall towards their mean, so the flight's margin can pass where no single frame's does.
//!
//! For one H and the flight's frames (thermal, RGB gray, as the registration sees them): each
//! frame's ρ at H and at the 18 null alignments of `dense::confidence::null_alignments` (the same
//! moves for every frame, since the rig and the frame size are one), pooled index by index:
//!
//! ```text
//! similarity = mean_f ρ_f(H)       null_k = mean_f ρ_f(null_k(H))   (frames where it overlaps)
//! margin     = similarity − max_k null_k
//! confidence = (similarity − mean_k null_k) / max(std_k null_k, 0.02)
//! ```
//!
//! and `backing`, the frames whose own ρ at H beats every one of their own far alignments. The
//! tests are the single frame's, with the same thresholds: the evidence is of the same kind,
//! only more of it.
//!
//! [`refine_pooled`] then polishes the chosen H on the flight: a candidate is one frame's
//! optimum, off by that frame's error; the mean ρ over all frames peaks nearer the rig.
use super::dense::confidence::{judge, STD_FLOOR};
use super::dense::refine::LevelPair;
use super::dense::terms::{Eval, Photometric};
use super::dense::DenseOptions;
use super::rig::{corners_of, homography_of, Corners};
use crate::geometry::Homography;
use crate::image::Gray8;
use rayon::prelude::*;

/// The pooled measures of one H over a flight's frames.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlightEvidence {
    /// Frames that could be evaluated at H.
    pub frames: usize,
    /// … whose own ρ at H beats all their far alignments.
    pub backing: usize,
    /// Mean ρ at H.
    pub similarity: f64,
    /// The best pooled far alignment's ρ.
    pub null_max: f64,
    pub margin: f64,
    pub confidence: f64,
    /// Candidate homographies the flight was asked about (set by the caller that chose this one).
    #[serde(default)]
    pub candidates: usize,
    /// How far [`refine_pooled`] moved the chosen candidate, thermal px (set by the caller; the
    /// measures above are then the polished H's, while the gates judged the candidate).
    #[serde(default)]
    pub refined_px: f64,
}

impl FlightEvidence {
    /// One line for the report: mean ρ, frames, pooled confidence, margin, backing frames.
    pub fn describe(&self) -> String {
        format!(
            "mean ρ {:.3} over {} frames, pooled confidence {:.2}, margin {:.3}, backed by {} \
             frames",
            self.similarity, self.frames, self.confidence, self.margin, self.backing
        )
    }
}

/// Pools the frames' evidence for `h` (see the module doc). Frames whose judgement fails (too
/// small, no overlap) are left out; with none left the evidence is all zero.
pub fn pooled(
    engine: &dyn crate::backend::Backend,
    frames: &[(&Gray8, &Gray8)],
    h: &Homography,
    opts: &DenseOptions,
) -> FlightEvidence {
    let judged: Vec<_> = frames
        .par_iter()
        .filter_map(|(src, dst)| {
            let side = opts.finest_side.min(src.width.max(src.height));
            judge(engine, src, dst, h, side, opts).ok()
        })
        .filter(|j| !j.null.is_empty())
        .collect();
    let f = judged.len();
    if f == 0 {
        return FlightEvidence::default();
    }
    let similarity = judged.iter().map(|j| j.similarity).sum::<f64>() / f as f64;
    let backing = judged.iter().filter(|j| j.margin > 0.0).count();
    // Every judgement lists all of `null_alignments` by index (None where not evaluated).
    let k_count = judged[0].null_at.len();
    // A far alignment counts when at least half the frames overlap it enough.
    let null: Vec<f64> = (0..k_count)
        .filter_map(|k| {
            let v: Vec<f64> = judged
                .iter()
                .filter_map(|j| j.null_at.get(k).copied().flatten())
                .collect();
            (2 * v.len() >= f && !v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
        })
        .collect();
    if null.len() < 4 {
        return FlightEvidence {
            frames: f,
            backing,
            similarity,
            ..Default::default()
        };
    }
    let n = null.len() as f64;
    let mean = null.iter().sum::<f64>() / n;
    let std = (null.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let max = null.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    FlightEvidence {
        frames: f,
        backing,
        similarity,
        null_max: max,
        margin: similarity - max,
        confidence: (similarity - mean) / std.max(STD_FLOOR),
        candidates: 0,
        refined_px: 0.0,
    }
}

/// Steps of the corner search, RGB px, coarse to fine.
const REFINE_STEPS_PX: [f64; 3] = [1.0, 0.5, 0.25];
/// Sweeps per step at most (each moves one corner coordinate by one step).
const REFINE_SWEEPS: usize = 12;

/// The mean ρ over the frames of each of `hs` (a frame that cannot represent one of them gives
/// it −∞), summed in the frames' order.
fn mean_rho(
    engine: &dyn crate::backend::Backend,
    lps: &[LevelPair],
    hs: &[Homography],
) -> Vec<f64> {
    let unit = Photometric {
        gain: 1.0,
        bias: [0.0; 2],
    };
    let per_frame: Vec<Vec<f64>> = lps
        .par_iter()
        .map(|lp| {
            let params: Vec<Option<[f64; 9]>> = hs.iter().map(|h| lp.to_params(h)).collect();
            let evals: Vec<Eval> = params
                .iter()
                .flatten()
                .map(|p| Eval {
                    m: std::array::from_fn(|i| p[i] as f32),
                    photo: unit,
                    jacobian: false,
                })
                .collect();
            let Ok(sums) = lp.sums_many(engine, &evals) else {
                return vec![f64::NEG_INFINITY; hs.len()];
            };
            let mut it = sums.into_iter();
            params
                .iter()
                .map(|p| {
                    p.and_then(|_| it.next())
                        .filter(|s| s.n >= 16.0)
                        .map_or(f64::NEG_INFINITY, |s| s.similarity())
                })
                .collect()
        })
        .collect();
    (0..hs.len())
        .map(|k| per_frame.iter().map(|f| f[k]).sum::<f64>() / per_frame.len().max(1) as f64)
        .collect()
}

/// `h` polished on the flight (see the module doc): a pattern search over the images of the
/// thermal frame's four corners (RGB px), each move of one coordinate by the current step kept
/// when it raises the mean ρ over the frames, steps 1 → 0.25 RGB px, every corner kept within
/// `bound_rgb_px` of where `h` puts it. Deterministic: the best move of each sweep, ties to the
/// first. Returns `h` itself when nothing improves it.
pub fn refine_pooled(
    engine: &dyn crate::backend::Backend,
    frames: &[(&Gray8, &Gray8)],
    h: &Homography,
    opts: &DenseOptions,
    bound_rgb_px: f64,
) -> Homography {
    let Some(&(src0, _)) = frames.first() else {
        return *h;
    };
    let size = (src0.width, src0.height);
    let Some(start) = corners_of(h, size) else {
        return *h;
    };
    let lps: Vec<LevelPair> = frames
        .par_iter()
        .map(|(src, dst)| {
            let side = opts.finest_side.min(src.width.max(src.height));
            LevelPair::new(src, dst, h, side, opts)
        })
        .collect();
    let mut best: (Corners, Homography) = (start, *h);
    let mut best_rho = mean_rho(engine, &lps, &[*h])[0];
    if !best_rho.is_finite() {
        return *h;
    }
    for step in REFINE_STEPS_PX {
        for _ in 0..REFINE_SWEEPS {
            let mut trials: Vec<(Corners, Homography)> = Vec::with_capacity(16);
            for k in 0..4 {
                for a in 0..2 {
                    for sign in [-1.0, 1.0] {
                        let mut c = best.0;
                        c[k][a] += sign * step;
                        if (c[k][a] - start[k][a]).abs() > bound_rgb_px {
                            continue;
                        }
                        if let Some(t) = homography_of(&c, size) {
                            trials.push((c, t));
                        }
                    }
                }
            }
            let hs: Vec<Homography> = trials.iter().map(|t| t.1).collect();
            let rhos = mean_rho(engine, &lps, &hs);
            let Some((i, r)) =
                rhos.iter()
                    .enumerate()
                    .fold(None, |b: Option<(usize, f64)>, (i, &r)| match b {
                        Some((_, br)) if br >= r => b,
                        _ => Some((i, r)),
                    })
            else {
                break;
            };
            if r > best_rho + 1e-9 {
                best = trials[i];
                best_rho = r;
            } else {
                break;
            }
        }
    }
    best.1
}
