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
use super::dense::confidence::{judge, null_alignments, STD_FLOOR};
use super::dense::DenseOptions;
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
    let k_count = null_alignments(frames[0].0, h).len();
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
    }
}
