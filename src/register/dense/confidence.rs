//! How much to trust a dense optimum.
//!
//! ρ alone is no measure: its level depends on how much structure the two modalities share, which
//! varies from scene to scene (0.15 can be a perfect fit on a foggy thermal frame, 0.3 a wrong
//! fit on a scene of parallel lines). What a true alignment has and a wrong one lacks is a peak:
//! move the alignment away by a good fraction of the footprint and ρ falls to the level chance
//! overlap of edges produces, while a wrong optimum usually sits on that level already.
//!
//! The null: ρ at the optimum moved by 8 directions × {10%, 20%} of the footprint's long side
//! (dst px), plus scalings by 0.85 and 1.15 about the footprint's centre: 18 alignments, all at
//! the finest level. The confidence is
//!
//! ```text
//! confidence = (ρ* − mean(null)) / max(std(null), 0.02)
//! ```
//!
//! a z-score with a floor on the spread (a handful of samples can have an accidentally tiny one).
//!
//! A z-score alone is fooled both ways by the null's shape. On a scene with repetitive structure
//! in one direction (windows, fence posts) a third of the null lands one period over and scores
//! high: the spread inflates and a true optimum reads 5.3 (TNO pair 21). On a wrong scene the
//! optimum can sit on a small patch of chance agreement while the null is uniformly flat, and
//! read 6.3. The second test is the **margin** `ρ* − max(null)`: by how much the optimum beats
//! every far alignment. On the cross-modal set true optima beat it by 0.16 or more and wrong
//! scenes by at most 0.14 (docs/CROSSMODAL.md), whatever the spread. Both must pass.
use super::refine::LevelPair;
use super::starts::{footprint, ring};
use super::DenseOptions;
use crate::geometry::Homography;
use crate::image::Gray8;

/// The documented threshold (see `docs/CROSSMODAL.md` for how it was chosen).
pub const DEFAULT_MIN_CONFIDENCE: f64 = 5.0;

/// The documented minimum margin `ρ* − max(null)`.
pub const DEFAULT_MIN_MARGIN: f64 = 0.15;

/// How much the confidence threshold rises for a frame whose finest level is smaller than the
/// designed one ([`DenseOptions::small_frame_confidence`], [`small_frame`]): **0, off**. 5/3
/// (a 160 px frame then needs a confidence of 6 or a margin of 0.24) was measured: it removed
/// 6 of the 7 false successes on the first rig's flight frames (tuning) and none of the 7 on the
/// second rig's (held out), where it only withdrew claims within 4.2 px (docs/CROSSMODAL.md,
/// "Small frames"), so it is not a default.
pub const DEFAULT_SMALL_FRAME_CONFIDENCE: f64 = 0.0;

pub(crate) const STD_FLOOR: f64 = 0.02;

/// What a frame smaller than the designed finest level must show besides the usual gates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SmallFrame {
    /// The finest level's long side, px.
    pub side: usize,
    /// A confidence of at least this …
    pub confidence: f64,
    /// … or a margin of at least this.
    pub margin: f64,
}

/// The raised gate for a frame whose finest level's long side is `finest` px (`None`: the frame
/// is at least [`DenseOptions::finest_side`], the rise is off, or the confidence gate is).
///
/// Both of the gate's statistics measure the optimum against chance structure, and chance
/// structure is what a small frame has more of: the spread of a correlation over N pixels
/// grows as 1/√N, i.e. as the inverse of the side, and the optimum is *fitted* over 8
/// parameters while its null alignments are only evaluated, a gain that grows as the pixels
/// per parameter fall. So a small frame must stand out by more in one of them, with r =
/// `finest_side / finest`: a confidence of `min_confidence + small_frame_confidence · (r − 1)`,
/// or a margin of `min_margin · r` (the spread's own scaling). The usual thresholds still hold.
pub fn small_frame(opts: &DenseOptions, finest: usize) -> Option<SmallFrame> {
    let ratio = opts.finest_side as f64 / finest.max(1) as f64;
    let on = opts.min_confidence > 0.0 && opts.small_frame_confidence > 0.0;
    (on && finest > 0 && ratio > 1.0).then(|| SmallFrame {
        side: finest,
        confidence: opts.min_confidence + opts.small_frame_confidence * (ratio - 1.0),
        margin: opts.min_margin.max(0.0) * ratio,
    })
}

impl SmallFrame {
    /// Whether a judged optimum stands out enough for this frame.
    pub fn passes(&self, confidence: f64, margin: f64) -> bool {
        confidence >= self.confidence || margin >= self.margin
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Judged {
    pub confidence: f64,
    pub similarity: f64,
    pub null_mean: f64,
    pub null_std: f64,
    pub null_max: f64,
    /// ρ* − `null_max` (0 without enough null alignments).
    pub margin: f64,
    /// ρ at each null alignment that was evaluated, in [`null_alignments`]' order.
    pub null: Vec<f64>,
    /// ρ at every null alignment by its index in [`null_alignments`] (None: not evaluated or
    /// too little overlap), so that the nulls of several frames can be pooled index by index.
    pub null_at: Vec<Option<f64>>,
}

/// The null alignments around `h` (see the module doc).
pub fn null_alignments(src: &Gray8, h: &Homography) -> Vec<Homography> {
    let fp = footprint((src.width, src.height), h);
    let hc = fp.centre;
    let mut out = Vec::with_capacity(18);
    for frac in [0.1, 0.2] {
        out.extend(ring(h, frac * fp.long_side));
    }
    for k in [0.85, 1.15] {
        let sc = Homography::new(
            k,
            0.0,
            hc.0 * (1.0 - k),
            0.0,
            k,
            hc.1 * (1.0 - k),
            0.0,
            0.0,
            1.0,
        );
        out.push(sc * h);
    }
    out
}

/// Judges `h` at source long side `side`. Null alignments that cannot be evaluated or leave too
/// little overlap are skipped; with fewer than 4 left the confidence is 0 (not enough evidence).
pub fn judge(
    engine: &dyn crate::backend::Backend,
    src: &Gray8,
    dst: &Gray8,
    h: &Homography,
    side: usize,
    opts: &DenseOptions,
) -> Result<Judged, super::DenseFailure> {
    let lp = LevelPair::new(src, dst, h, side, opts);
    let unit = super::terms::Photometric {
        gain: 1.0,
        bias: [0.0; 2],
    };
    // The optimum and its null alignments in one backend call.
    let mut hs = vec![*h];
    hs.extend(null_alignments(src, h));
    let params: Vec<Option<[f64; 9]>> = hs.iter().map(|a| lp.to_params(a)).collect();
    let evals: Vec<super::terms::Eval> = params
        .iter()
        .flatten()
        .map(|p| super::terms::Eval {
            m: std::array::from_fn(|i| p[i] as f32),
            photo: unit,
            jacobian: false,
        })
        .collect();
    let mut sums = lp.sums_many(engine, &evals)?.into_iter();
    let rhos: Vec<Option<(f64, f64)>> = params
        .iter()
        .map(|p| p.and_then(|_| sums.next()).map(|s| (s.n, s.similarity())))
        .collect();
    let similarity = rhos[0].map_or(0.0, |(_, r)| r);
    // Shifted alignments overlap less; a quarter of the source is still a fair sample.
    let need = 0.25 * lp.src_pixels();
    let null_at: Vec<Option<f64>> = rhos[1..]
        .iter()
        .map(|v| v.filter(|(n, _)| *n >= need && *n > 0.0).map(|(_, r)| r))
        .collect();
    let null: Vec<f64> = null_at.iter().flatten().copied().collect();
    if null.len() < 4 {
        return Ok(Judged {
            confidence: 0.0,
            similarity,
            null_mean: 0.0,
            null_std: 0.0,
            null_max: 0.0,
            margin: 0.0,
            null,
            null_at,
        });
    }
    let n = null.len() as f64;
    let mean = null.iter().sum::<f64>() / n;
    let std = (null.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n).sqrt();
    let max = null.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let confidence = (similarity - mean) / std.max(STD_FLOOR);
    Ok(Judged {
        confidence: if confidence.is_finite() {
            confidence
        } else {
            0.0
        },
        similarity,
        null_mean: mean,
        null_std: std,
        null_max: max,
        margin: if (similarity - max).is_finite() {
            similarity - max
        } else {
            0.0
        },
        null,
        null_at,
    })
}
