//! Dense, descriptor-free registration across modalities (thermal onto visible).
//!
//! Binary descriptors compare intensities, and thermal and visible intensities are unrelated, so
//! the feature path finds no consensus on cross-modal pairs. This module instead maximises the
//! correlation ρ of two contrast-sign-invariant orientation fields (`field.rs`, `terms.rs`) over
//! the 8 parameters of the homography:
//!
//! 1. **Start**: the caller's initial H (feature estimate, calibration prior), or — with nothing
//!    to go on — a brute-force search over scale (optionally around a known ratio), a few small
//!    rotations and every translation at a coarse level (`search.rs`); the best few distinct
//!    peaks are refined and the best refined one wins.
//! 2. **Refine**, coarse to fine (`refine.rs`): at each pyramid level, Levenberg–Marquardt on the
//!    residual `a·d(Hp) + b − s(p)` (gain a, bias b: the correlation's free parameters), a step
//!    being kept only when it raises ρ. The destination image is resampled to the source's pixel
//!    density at the current scale so both fields see edges at the same scale. Starts around
//!    the initial H and hops around the winner (`starts.rs`) find the best of nearby optima.
//! 3. **Judge** (`confidence.rs`): ρ at the optimum against ρ at alignments moved away from it by
//!    a fraction of the footprint. A true alignment stands out of that null; a wrong local
//!    optimum of generic structure does not. Below [`DenseOptions::min_confidence`], or with a
//!    margin over the best null alignment below [`DenseOptions::min_margin`], the result is a
//!    failure, returned as [`DenseFailure`] with the partial result.
//! 4. **Never lie** (`plausible.rs`, `crosscheck.rs`): an optimum that passed is still refused
//!    when it is not a map a rigid rig makes (scale far from the hint or the prior, stretched,
//!    tilted, far from the prior), when too few independent starts reached it, or when a second
//!    criterion that was not maximised (NMI of gradient magnitudes) does not stand out of its
//!    null at it. Every gate, in the order it refuses, is in `gates.rs`; the backward
//!    registration then checks their verdict (`backward.rs`). Thresholds and their origin:
//!    `docs/CROSSMODAL.md`, "Never lie".
//! 5. **Polish** (`polish.rs`): a claim on a frame larger than the finest level is refined once
//!    more at up to [`DenseOptions::polish_side`]; it sharpens the map and decides nothing.
//!
//! Conventions: `src` is the thermal image, `dst` the visible one; H maps src pixels to dst
//! pixels, pixel centres at integer coordinates, top-left centre (0, 0).
pub mod backward;
pub mod confidence;
pub mod crosscheck;
mod gates;
pub mod plausible;
mod polish;
pub mod refine;
pub mod search;
pub mod starts;
pub mod through;
// The per-pixel halves (gradient fields, similarity terms) are the CPU reference of the dense
// shader and live in `crate::cpu`; these names keep their dense paths.
pub use crate::cpu::{dense_field as field, dense_terms as terms};

pub use field::structure_image;

use crate::features::pyramid::{working_image, LevelMap};
use crate::geometry::Homography;
use crate::image::Gray8;
use std::time::Instant;

/// The motion refined: a full homography, an affine map (perspective entries held), for
/// scenes whose structure is too local to pin 8 parameters (one object near the lens), or a
/// similarity (the coarse levels' default, [`DenseOptions::coarse_model`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Motion {
    Homography,
    Affine,
    /// Scale, rotation and shift (4 parameters).
    Similarity,
}

impl std::str::FromStr for Motion {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "homography" => Ok(Motion::Homography),
            "affine" => Ok(Motion::Affine),
            "similarity" => Ok(Motion::Similarity),
            _ => Err(format!(
                "unknown motion model {s:?} (homography, affine, similarity)"
            )),
        }
    }
}

/// Options of [`register_dense`]. The defaults are what `docs/CROSSMODAL.md` measured.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct DenseOptions {
    /// The motion model refined.
    pub model: Motion,
    /// The model refined at the coarse levels: a ladder, the 4 parameters of a similarity where
    /// few pixels cannot pin 8, `model` at the finest level only (on the evaluation set's tuning
    /// part this raised the share within 3 px from a hint from 83% to 85%, from a prior from
    /// 81% to 85%, no false success either way; `docs/CROSSMODAL.md`).
    pub coarse_model: Motion,
    /// Pyramid levels refined, coarse to fine (each twice the size of the previous).
    pub levels: usize,
    /// Long side of the source at the finest level (capped at the source's own size).
    pub finest_side: usize,
    /// A claim is refined further at doubling sides up to the source's own long side, capped at
    /// this (`polish.rs`; 0 or at most `finest_side`: off). Every gate stays at the finest level.
    pub polish_side: usize,
    /// Iteration cap per level.
    pub max_iterations: usize,
    /// Known scale ratio, dst px per src px (e.g. from focal lengths and pixel pitches).
    pub scale_hint: Option<f64>,
    /// Without an initial H: search globally (true), or start from the centred scaling by
    /// `scale_hint` (or by the ratio of the images' long sides) (false).
    pub search: bool,
    /// Long side of the source at the search level.
    pub search_side: usize,
    /// Scale range searched without a hint, as factors of dst_long / src_long.
    pub search_scale_range: (f64, f64),
    /// Relative half-width of the scale band searched around `scale_hint`.
    pub hint_tolerance: f64,
    /// Rotations tried by the search, degrees.
    pub search_rotations_deg: Vec<f64>,
    /// Distinct search peaks that are refined.
    pub search_candidates: usize,
    /// Gaussian σ of the fields, in level pixels.
    pub sigma: f32,
    /// ε of the soft normalisation as a multiple of the image's RMS gradient.
    pub eps_factor: f32,
    /// ε measured around each pixel instead of over the frame (`field::LocalNorm`).
    pub local_norm: field::LocalNorm,
    /// Minimum share of source pixels that must land inside the destination.
    pub min_overlap: f64,
    /// Below this confidence the registration is a failure (see `confidence.rs`).
    pub min_confidence: f64,
    /// Below this margin over the best null alignment, too (see `confidence.rs`).
    pub min_margin: f64,
    /// Starts around an initial H or hint: moved by this share of the footprint, scaled by 1 ± it
    /// (`starts.rs`); 0 = the initial H alone.
    pub start_spread: f64,
    /// … and rotated by ± this many degrees.
    pub start_rotation_deg: f64,
    /// Optima farther apart than this (mean corner distance, source px) are distinct.
    pub distinct_px: f64,
    /// Distinct coarse optima refined at the finest level.
    pub fine_candidates: usize,
    /// A distinct optimum within this ρ of the best makes the registration ambiguous.
    pub ambiguity_margin: f64,
    /// Hops around the finest optimum, source px (0 = none): see [`starts::hops`].
    pub hop_px: f64,
    /// What a rigid rig's map may look like (`plausible.rs`).
    pub bounds: plausible::Bounds,
    /// Coarse starts that must end within `distinct_px` of the optimum (capped by the number of
    /// starts, so a single start is not refused for being alone). 0 = off.
    pub min_agree: usize,
    /// The second criterion's z-score over its null (`crosscheck.rs`) must reach this (0 = off:
    /// measured and reported only).
    pub min_nmi_z: f64,
    /// The same, after a global search (no hint, no prior: nothing of the rig is known, so no
    /// plausibility bound places the optimum and the second criterion must back it). 0 = off.
    pub min_nmi_z_search: f64,
    /// Refinements stay inside the plausibility bounds (`refine::Region`) instead of only
    /// being judged by them at the end.
    pub bounded: bool,
    /// The second criterion's own peak near the optimum (`crosscheck::nmi_peak_offset`) must
    /// lie within this many finest-level source px of it (0 = off: measured and reported only).
    pub max_nmi_peak_level_px: f64,
    /// A frame whose finest level is smaller than `finest_side` must reach a confidence higher
    /// by this much per unit of `finest_side / finest − 1`, or a margin `finest_side / finest`
    /// times `min_margin` ([`confidence::small_frame`]; 0 = the same gates for every size).
    pub small_frame_confidence: f64,
    /// The backward registration (visible onto thermal) as a check of the forward one
    /// (`backward.rs`): it refuses a claim it contradicts and may back a near refusal.
    pub backward: backward::Backward,
}

impl Default for DenseOptions {
    fn default() -> Self {
        DenseOptions {
            model: Motion::Homography,
            coarse_model: Motion::Similarity,
            levels: 3,
            finest_side: 256,
            polish_side: polish::DEFAULT_POLISH_SIDE,
            max_iterations: 20,
            scale_hint: None,
            search: true,
            search_side: 32,
            search_scale_range: (0.45, 1.2),
            hint_tolerance: 0.1,
            search_rotations_deg: vec![-3.0, 0.0, 3.0],
            search_candidates: 4,
            sigma: 1.0,
            eps_factor: 1.0,
            local_norm: field::LocalNorm::OFF,
            min_overlap: 0.5,
            min_confidence: confidence::DEFAULT_MIN_CONFIDENCE,
            min_margin: confidence::DEFAULT_MIN_MARGIN,
            start_spread: 0.03,
            start_rotation_deg: 2.0,
            distinct_px: 3.0,
            fine_candidates: 3,
            ambiguity_margin: 0.01,
            hop_px: 5.0,
            bounds: plausible::DEFAULT_BOUNDS,
            min_agree: plausible::DEFAULT_MIN_AGREE,
            min_nmi_z: plausible::DEFAULT_MIN_NMI_Z,
            min_nmi_z_search: plausible::DEFAULT_MIN_NMI_Z_SEARCH,
            bounded: true,
            max_nmi_peak_level_px: plausible::DEFAULT_MAX_NMI_PEAK_LEVEL_PX,
            small_frame_confidence: confidence::DEFAULT_SMALL_FRAME_CONFIDENCE,
            backward: backward::Backward::DEFAULT,
        }
    }
}

/// A dense registration.
#[derive(Clone, Debug, PartialEq)]
pub struct DenseResult {
    /// src px → dst px, h33 = 1.
    pub homography: Homography,
    /// ρ at the optimum, finest level.
    pub similarity: f64,
    /// ρ of the starting H (the initial H, or the best search peak), finest level.
    pub initial_similarity: f64,
    /// See `confidence.rs`; compared with [`DenseOptions::min_confidence`] (and, for a frame
    /// smaller than the finest level, [`confidence::small_frame`]).
    pub confidence: f64,
    /// ρ* minus the best null alignment's ρ; compared with [`DenseOptions::min_margin`].
    pub margin: f64,
    /// Coarse starts that ended within `distinct_px` of the optimum, and how many there were.
    pub agree: (usize, usize),
    /// The second criterion at the optimum (`crosscheck.rs`).
    pub nmi_z: f64,
    /// Iterations summed over levels (of the winning candidate).
    pub iterations: usize,
    /// The finest level stopped on a small step rather than the iteration cap.
    pub converged: bool,
    /// How it was started and what was measured, for the report.
    pub note: String,
    pub ms: f64,
}

/// Why a dense registration is not a success.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum FailureKind {
    /// Bad arguments (empty or tiny images, non-finite or singular initial H, bad options).
    InvalidInput,
    /// Nothing usable: no structure, no overlap.
    NoAlignment,
    /// An optimum was found, but it does not stand out of the null: it must not be trusted.
    LowConfidence,
    /// Starts around the prior reach different optima that score alike.
    Ambiguous,
    /// The optimum is not a map a rigid rig produces (scale far from the hint or the prior,
    /// stretched, tilted, or far from the prior): `plausible.rs`.
    Implausible,
    /// The optimum passed ρ's tests but the independent evidence does not back it: too few
    /// starts reached it, or the second criterion does not stand out (`crosscheck.rs`).
    Unconfirmed,
    /// The backend could not run a similarity pass (a device error).
    Backend,
}

#[derive(Clone, Debug, PartialEq)]
pub struct DenseFailure {
    pub kind: FailureKind,
    pub reason: String,
    /// What was found, when something was (for the report; never to be used as a registration).
    pub partial: Option<Box<DenseResult>>,
}

impl std::fmt::Display for DenseFailure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.reason)
    }
}

impl From<DenseFailure> for crate::Error {
    fn from(e: DenseFailure) -> Self {
        match e.kind {
            FailureKind::InvalidInput => crate::Error::InvalidInput(e.reason),
            FailureKind::Backend => crate::Error::Processing(e.reason),
            _ => crate::Error::RegistrationFailed(e.reason),
        }
    }
}

fn fail(kind: FailureKind, reason: impl Into<String>) -> DenseFailure {
    DenseFailure {
        kind,
        reason: reason.into(),
        partial: None,
    }
}

/// Smallest source or destination side the method accepts: below it no level has room for a
/// smoothed gradient.
pub const MIN_SIDE: usize = 8;

/// Level pixels → original pixels as a matrix.
pub(crate) fn map_matrix(m: &LevelMap) -> Homography {
    Homography::new(m.sx, 0.0, m.ox, 0.0, m.sy, m.oy, 0.0, 0.0, 1.0)
}

/// The local scale of H at `p` (dst px per src px): sqrt |det| of its Jacobian there.
pub(crate) fn local_scale(h: &Homography, p: (f64, f64)) -> Option<f64> {
    let (x, y) = p;
    let w = h[(2, 0)] * x + h[(2, 1)] * y + h[(2, 2)];
    if w.is_nan() || w.abs() <= 1e-12 {
        return None;
    }
    let u = (h[(0, 0)] * x + h[(0, 1)] * y + h[(0, 2)]) / w;
    let v = (h[(1, 0)] * x + h[(1, 1)] * y + h[(1, 2)]) / w;
    let a = (h[(0, 0)] - u * h[(2, 0)]) / w;
    let b = (h[(0, 1)] - u * h[(2, 1)]) / w;
    let c = (h[(1, 0)] - v * h[(2, 0)]) / w;
    let d = (h[(1, 1)] - v * h[(2, 1)]) / w;
    let s = (a * d - b * c).abs().sqrt();
    (s.is_finite() && s > 0.0).then_some(s)
}

/// [`local_scale`] for callers outside the module (evaluation, plausibility reports).
pub fn local_scale_at(h: &Homography, p: (f64, f64)) -> Option<f64> {
    local_scale(h, p)
}

/// A source level of the given long side with its field.
pub(crate) struct SrcLevel {
    pub map: LevelMap,
    pub field: field::Field,
}

pub(crate) fn src_level(src: &Gray8, side: usize, opts: &DenseOptions) -> SrcLevel {
    let (img, map) = working_image(src, side);
    SrcLevel {
        map,
        field: field::orientation_field_with(&img, opts.sigma, opts.eps_factor, opts.local_norm),
    }
}

/// A destination level at the source level's pixel density for scale `s` (dst px per src px).
pub(crate) struct DstLevel {
    pub map: LevelMap,
    pub field: field::DstField,
}

pub(crate) fn dst_level(dst: &Gray8, src_map: &LevelMap, s: f64, opts: &DenseOptions) -> DstLevel {
    let long = dst.width.max(dst.height);
    // One src level px spans src_map.sx src px = src_map.sx·s dst px; make it one dst level px.
    let side = (long as f64 / (src_map.sx * s)).round();
    let side = if side.is_finite() {
        (side as usize).clamp(MIN_SIDE.min(long), long)
    } else {
        long
    };
    let (img, map) = working_image(dst, side);
    DstLevel {
        map,
        field: field::dst_field_with(&img, opts.sigma, opts.eps_factor, opts.local_norm),
    }
}

fn validate(
    src: &Gray8,
    dst: &Gray8,
    init: Option<&Homography>,
    opts: &DenseOptions,
) -> Result<Option<Homography>, DenseFailure> {
    for (name, img) in [("source", src), ("destination", dst)] {
        if img.width < MIN_SIDE || img.height < MIN_SIDE || img.data.len() != img.width * img.height
        {
            return Err(fail(
                FailureKind::InvalidInput,
                format!(
                    "{name} image is {}×{}; dense registration needs at least {MIN_SIDE}×{MIN_SIDE}",
                    img.width, img.height
                ),
            ));
        }
    }
    if opts.levels == 0 || opts.finest_side < MIN_SIDE || opts.search_side < MIN_SIDE {
        return Err(fail(
            FailureKind::InvalidInput,
            "dense options: levels must be >= 1 and sides >= 8",
        ));
    }
    if let Some(s) = opts.scale_hint {
        if !(s.is_finite() && s > 0.0) {
            return Err(fail(
                FailureKind::InvalidInput,
                format!("scale hint {s} is not a positive number"),
            ));
        }
    }
    let (lo, hi) = opts.search_scale_range;
    if !(lo.is_finite() && hi.is_finite() && lo > 0.0 && hi >= lo) {
        return Err(fail(FailureKind::InvalidInput, "bad search scale range"));
    }
    match init {
        None => Ok(None),
        Some(h) => {
            let n = h
                .normalized()
                .filter(|n| n.matrix().determinant().abs() > 1e-12)
                .ok_or_else(|| {
                    fail(
                        FailureKind::InvalidInput,
                        "initial homography is non-finite or singular",
                    )
                })?;
            let c = ((src.width - 1) as f64 / 2.0, (src.height - 1) as f64 / 2.0);
            if local_scale(&n, c).is_none() {
                return Err(fail(
                    FailureKind::InvalidInput,
                    "initial homography maps the source centre to infinity",
                ));
            }
            Ok(Some(n))
        }
    }
}

/// The centred scaling by `s`: source centre onto destination centre.
pub fn centred_scaling(src: (usize, usize), dst: (usize, usize), s: f64) -> Homography {
    let (cs, cd) = (
        ((src.0 as f64 - 1.0) / 2.0, (src.1 as f64 - 1.0) / 2.0),
        ((dst.0 as f64 - 1.0) / 2.0, (dst.1 as f64 - 1.0) / 2.0),
    );
    Homography::new(
        s,
        0.0,
        cd.0 - s * cs.0,
        0.0,
        s,
        cd.1 - s * cs.1,
        0.0,
        0.0,
        1.0,
    )
}

/// The rig's plausible maps for this pair (`plausible.rs`), which refinements stay inside and
/// the optimum is judged against: the hint's scale, the prior (`init`, validated), and without a
/// prior the centred scaling by an explicit hint, within `opts.bounds`.
pub(crate) fn region(
    src: &Gray8,
    dst: &Gray8,
    init: Option<Homography>,
    opts: &DenseOptions,
) -> refine::Region {
    let reference = plausible::Reference {
        scale: opts.scale_hint,
        prior: init,
        // Only an explicit hint says where the rig puts the frame (the centred start without
        // one is a guess from the frame sizes).
        hint_start: match (init, opts.search, opts.scale_hint) {
            (None, false, Some(s)) => Some(centred_scaling(
                (src.width, src.height),
                (dst.width, dst.height),
                s,
            )),
            _ => None,
        },
    };
    refine::Region {
        reference,
        bounds: opts.bounds,
        src: (src.width, src.height),
    }
}

/// Source long side at each refinement level, coarse to fine, without repeats.
fn level_sides(src: &Gray8, opts: &DenseOptions) -> Vec<usize> {
    let finest = opts.finest_side.min(src.width.max(src.height));
    let mut sides: Vec<usize> = (0..opts.levels)
        .rev()
        .map(|l| (finest >> l).max(MIN_SIDE * 2).min(finest))
        .collect();
    sides.dedup();
    sides
}

/// [`register_dense_on`] on the CPU reference.
pub fn register_dense(
    src: &Gray8,
    dst: &Gray8,
    init: Option<&Homography>,
    opts: &DenseOptions,
) -> Result<DenseResult, DenseFailure> {
    register_dense_on(&crate::backend::CpuBackend, src, dst, init, opts)
}

/// Registers `src` (thermal) onto `dst` (visible), the per-pixel passes (`terms.rs`) on
/// `engine`. See the module documentation.
///
/// `init`: a starting H (src px → dst px). Without it, `opts.search` picks a global search or
/// the centred scaling by the scale hint. Errors: [`FailureKind::InvalidInput`] for bad
/// arguments; [`FailureKind::NoAlignment`] or [`FailureKind::LowConfidence`] when no trustworthy
/// H was found (the partial result says what was).
pub fn register_dense_on(
    engine: &dyn crate::backend::Backend,
    src: &Gray8,
    dst: &Gray8,
    init: Option<&Homography>,
    opts: &DenseOptions,
) -> Result<DenseResult, DenseFailure> {
    let t0 = Instant::now();
    let mut outcome = if backward::applies(init, opts) {
        let (forward, back) = backward::both_directions(engine, src, dst, init, opts);
        backward::decide(src, opts, forward?, back)
    } else {
        register_one(engine, src, dst, init, opts, None)?.into_outcome()
    };
    // Only a claim is polished: the verdict was made at the finest level, and a refused
    // optimum is reported, never used.
    if let Ok(r) = &mut outcome {
        polish::polish(engine, src, dst, init, opts, r)?;
    }
    let ms = t0.elapsed().as_secs_f64() * 1e3;
    match &mut outcome {
        Ok(r) => r.ms = ms,
        Err(f) => {
            if let Some(p) = f.partial.as_mut() {
                p.ms = ms;
            }
        }
    }
    outcome
}

/// Where a speculative run stops, between starts and levels, once `stop` is set: its answer is
/// no longer wanted (the backward run of a pair whose forward verdict does not call for it).
fn go_on(stop: Option<&std::sync::atomic::AtomicBool>) -> Result<(), DenseFailure> {
    if stop.is_some_and(|s| s.load(std::sync::atomic::Ordering::Acquire)) {
        return Err(fail(
            FailureKind::NoAlignment,
            "stopped: its answer is not wanted",
        ));
    }
    Ok(())
}

/// One direction of [`register_dense_on`]: the optimum with every gate's verdict, before the
/// backward check (`backward.rs`) has its say. `Err` only where there is no optimum to judge.
pub(crate) fn register_one(
    engine: &dyn crate::backend::Backend,
    src: &Gray8,
    dst: &Gray8,
    init: Option<&Homography>,
    opts: &DenseOptions,
    stop: Option<&std::sync::atomic::AtomicBool>,
) -> Result<backward::Judged, DenseFailure> {
    let t0 = Instant::now();
    let init = validate(src, dst, init, opts)?;
    let sides = level_sides(src, opts);
    let (starts, how) = match init {
        Some(h) => (
            starts::around(
                (src.width, src.height),
                &h,
                opts.start_spread,
                opts.start_rotation_deg,
            ),
            "initial H".to_string(),
        ),
        None if opts.search => {
            let peaks = search::global_search(engine, src, dst, opts)?;
            if peaks.is_empty() {
                return Err(fail(
                    FailureKind::NoAlignment,
                    "global search found no alignment with enough overlap and structure",
                ));
            }
            let n = peaks.len();
            (
                peaks.into_iter().map(|p| p.homography).collect(),
                format!("global search ({n} peaks)"),
            )
        }
        None => {
            let s = opts
                .scale_hint
                .unwrap_or(dst.width.max(dst.height) as f64 / src.width.max(src.height) as f64);
            let h = centred_scaling((src.width, src.height), (dst.width, dst.height), s);
            (
                starts::around(
                    (src.width, src.height),
                    &h,
                    opts.start_spread,
                    opts.start_rotation_deg,
                ),
                format!("centred scaling by {s:.3}"),
            )
        }
    };

    let rig = region(src, dst, init, opts);
    let region = opts.bounded.then_some(&rig);
    let refine_level =
        |h: &Homography, side: usize| refine::refine_level(engine, src, dst, h, side, opts, region);
    let coarse_opts = DenseOptions {
        model: opts.coarse_model,
        ..opts.clone()
    };
    let refine_coarse = |h: &Homography, side: usize| {
        refine::refine_level(engine, src, dst, h, side, &coarse_opts, region)
    };
    // Every start goes through the coarse levels; the best few distinct ones reach the finest
    // level, which is where most of the time would go.
    let (coarse, finest) = sides.split_at(sides.len() - 1);
    let finest = finest[0];
    let mut coarse_done: Vec<(refine::Refined, Homography, usize)> = Vec::new();
    for start in &starts {
        let mut h = *start;
        let mut iters = 0;
        let mut last = None;
        for &side in coarse {
            go_on(stop)?;
            let r = refine_coarse(&h, side)?;
            iters += r.iterations;
            h = r.homography;
            last = Some(r);
        }
        let r = match last {
            Some(r) => r,
            None => refine::Refined {
                homography: h,
                similarity: refine::similarity_at(engine, src, dst, &h, finest, opts)?,
                initial_similarity: f64::NEG_INFINITY,
                iterations: 0,
                converged: false,
                overlap: 0.0,
            },
        };
        coarse_done.push((r, *start, iters));
    }
    // Stable: equal scores keep the order of the starts (the prior first).
    coarse_done.sort_by(|a, b| b.0.similarity.total_cmp(&a.0.similarity));
    let size = (src.width, src.height);
    let apart =
        |a: &Homography, b: &Homography| a.corner_error(b, size, crate::geometry::ErrorUnit::Src);
    let mut picked: Vec<&(refine::Refined, Homography, usize)> = Vec::new();
    for c in &coarse_done {
        if picked.len() >= opts.fine_candidates.max(1) {
            break;
        }
        if c.0.similarity.is_finite()
            && picked
                .iter()
                .all(|p| apart(&p.0.homography, &c.0.homography) > opts.distinct_px)
        {
            picked.push(c);
        }
    }
    if picked.is_empty() {
        return Err(fail(FailureKind::NoAlignment, "no start could be refined"));
    }
    let mut fines: Vec<(refine::Refined, Homography, usize)> = Vec::new();
    for (c, start, iters) in &picked {
        go_on(stop)?;
        let f = refine_level(&c.homography, finest)?;
        let it = iters + f.iterations;
        fines.push((f, *start, it));
    }
    fines.sort_by(|a, b| b.0.similarity.total_cmp(&a.0.similarity));
    // Hops tried, and how many of them reached the finest level (reported in the note).
    let (mut hops_tried, mut hops_fine) = (0usize, 0usize);
    if opts.hop_px > 0.0 {
        let best = fines[0].0.homography;
        let middle = coarse.last().copied();
        // The middle-level optima of the basins already refined at the finest level. A hop is
        // compared with these, level with level: an optimum at the middle level can sit a few
        // source px from its own finest-level optimum (5–6 px on some TNO pairs, more than
        // `distinct_px`), so comparing it with finest-level results sent many hops through the
        // finest level again, most of a registration's time, only to land where they started.
        let mut refined_mid: Vec<Homography> = picked.iter().map(|c| c.0.homography).collect();
        for h in starts::hops((src.width, src.height), &best, opts.hop_px) {
            go_on(stop)?;
            hops_tried += 1;
            let mut h = h;
            let mut it = 0;
            if let Some(side) = middle {
                let r = refine_coarse(&h, side)?;
                it += r.iterations;
                h = r.homography;
                // Back in a basin already refined at the finest level: nothing new to find.
                if refined_mid.iter().any(|m| apart(m, &h) <= opts.distinct_px) {
                    continue;
                }
                refined_mid.push(h);
            }
            hops_fine += 1;
            let f = refine_level(&h, finest)?;
            it += f.iterations;
            fines.push((f, fines[0].1, fines[0].2 + it));
        }
        fines.sort_by(|a, b| b.0.similarity.total_cmp(&a.0.similarity));
    }
    // The similarity through the best optimum, refined at the finest level: where it scores
    // higher, the homography refined from it joins the candidates (`through.rs`). Only where a
    // rig is known (a hint or a prior), whose map is close to a similarity: after a global
    // search it changed no result of the evaluation set and cost 12% of the time.
    let searched = init.is_none() && opts.search;
    go_on(stop)?;
    let through = if searched {
        None
    } else {
        through::similarity_rival(
            engine,
            src,
            dst,
            &fines[0].0.homography,
            finest,
            opts,
            region,
        )?
    };
    let mut rebased = false;
    if let Some(t) = through.filter(|t| t.similarity > fines[0].0.similarity) {
        let f = refine_level(&t.homography, finest)?;
        let it = fines[0].2 + f.iterations;
        fines.push((f, fines[0].1, it));
        fines.sort_by(|a, b| b.0.similarity.total_cmp(&a.0.similarity));
        rebased = true;
    }
    let (fine, start, iterations) = fines.remove(0);
    // A different optimum that scores nearly as well: the data cannot tell them apart.
    let rival = fines
        .iter()
        .filter(|f| apart(&f.0.homography, &fine.homography) > opts.distinct_px)
        .map(|f| f.0.similarity)
        .fold(f64::NEG_INFINITY, f64::max);
    let agree = coarse_done
        .iter()
        .filter(|c| apart(&c.0.homography, &fine.homography) <= opts.distinct_px)
        .count();
    go_on(stop)?;
    let initial_similarity = refine::similarity_at(engine, src, dst, &start, finest, opts)?;
    let null = confidence::judge(engine, src, dst, &fine.homography, finest, opts)?;
    let evidence = gates::Evidence {
        opts,
        similarity: fine.similarity,
        overlap: fine.overlap,
        rival,
        small: confidence::small_frame(opts, finest),
        implausible: plausible::implausible(&fine.homography, size, &rig.reference, &opts.bounds),
        agree,
        starts: coarse_done.len(),
        need_agree: opts.min_agree.min(coarse_done.len()),
        cross: crosscheck::cross_check(src, dst, &fine.homography, finest),
        min_nmi_z: if searched {
            opts.min_nmi_z.max(opts.min_nmi_z_search)
        } else {
            opts.min_nmi_z
        },
        null,
    };
    let path = gates::Route {
        how: &how,
        initial_similarity,
        hops: (hops_fine, hops_tried),
        through,
        rebased,
    };
    let result = DenseResult {
        homography: fine.homography,
        similarity: fine.similarity,
        initial_similarity,
        confidence: evidence.null.confidence,
        margin: evidence.null.margin,
        agree: (agree, coarse_done.len()),
        nmi_z: evidence.cross.z,
        iterations,
        converged: fine.converged,
        note: evidence.note(&path),
        ms: t0.elapsed().as_secs_f64() * 1e3,
    };
    let refusal = evidence.refusal(opts.min_confidence, opts.min_margin, true);
    // Refused only by the standing-out gates, above the backing's floors: the backward check
    // may back it (never after a global search, where nothing of the rig is known).
    let backable = refusal.is_some()
        && !searched
        && opts.backward.backing_px > 0.0
        && evidence
            .refusal(
                opts.backward.backing_min_confidence,
                opts.backward.backing_min_margin,
                false,
            )
            .is_none();
    Ok(backward::Judged {
        result,
        refusal,
        backable,
    })
}

/// A test scene: `count` random rectangles (sides up to 1/`div` of the frame) on gray 90, edges
/// at several orientations after warping.
#[cfg(test)]
pub(crate) fn rectangles(w: usize, h: usize, seed: u64, count: usize, div: usize) -> Gray8 {
    let mut rng = crate::rng::SplitMix64::new(seed);
    let mut img = Gray8::from_vec(w, h, vec![90; w * h]);
    for _ in 0..count {
        let (x0, y0) = (rng.below(w), rng.below(h));
        let (rw, rh) = (4 + rng.below(w / div), 4 + rng.below(h / div));
        let val = rng.below(256) as u8;
        for y in y0..(y0 + rh).min(h) {
            for x in x0..(x0 + rw).min(w) {
                img.data[y * w + x] = val;
            }
        }
    }
    img
}

#[cfg(test)]
mod tests;
