//! The rig pass's second way to a model (docs/BATCH.md, "Flight evidence"): when too few
//! confident pairs agree for a consensus, the flight as a whole is asked which of its candidate
//! homographies holds. The candidates are the pairs' own confident registrations and the dense
//! optima their gates refused (from independent starts only: a pair started from another pair's
//! homography says nothing of its own). Each is scored on up to `max_frames` frames of the flight
//! at once (`register::flight_evidence::pooled`); the best must stand out of the pooled null
//! (confidence ≥ `min_confidence`, [`DEFAULT_FLIGHT_CONFIDENCE`]), be backed by most frames, and
//! beat every candidate more than twice `inlier_px` away (candidates between one and two
//! `inlier_px` away are poorer samples of the same peak: they were not refined on the flight).
//! The winner is then polished on the flight (`refine_pooled`). A refused optimum is never used
//! as a pair's registration: it only proposes a model, which then goes through the same window
//! and checks as a consensus model.
use super::rig::RigOptions;
use crate::flight::Pair;
use crate::fuse::FuseJob;
use crate::geometry::Homography;
use crate::image::Gray8;
use crate::pipeline::Pipeline;
use crate::register::flight_evidence::{pooled, refine_pooled, FlightEvidence};
use crate::register::rig::{RigModel, Spread};
use crate::rundb::rig::OwnRegistration;
use crate::{Error, Result};

/// The default pooled confidence a flight-evidence model needs. The pooled null does not
/// narrow with more frames (its spread is the scene's structure, not noise), so a flight reads
/// the levels a single frame does: a flight of one place and frames of another best 0.36–1.20,
/// a right flight's best candidate 4.14–6.56 on the tuning flights (docs/BATCH.md). 3 sits
/// midway, rounded; the single frame's threshold (5, the default before 2026-12-22) refused
/// three right flights of four there. Wrong candidates of a right flight are the rival test's.
pub const DEFAULT_FLIGHT_CONFIDENCE: f64 = 3.0;

/// The flight-evidence options (`--rig-flight-confidence`; the rest are fixed, documented).
#[derive(Clone, Debug)]
pub struct FlightOptions {
    /// Pooled confidence the best candidate needs (0: no flight evidence, consensus only).
    pub min_confidence: f64,
    /// Share of the evaluated frames whose own ρ at the candidate must beat all their far
    /// alignments.
    pub min_backing: f64,
    /// Frames evaluated (evenly spaced over the flight's pairs).
    pub max_frames: usize,
    /// Candidates scored (confident ones first, then refused optima by their confidence).
    pub max_candidates: usize,
    /// A candidate more than twice `inlier_px` from the best (a wrong map by the evaluation's
    /// rule, not a poorer sample of the same peak) must score at least this much less.
    pub rival_margin: f64,
}

impl Default for FlightOptions {
    fn default() -> Self {
        FlightOptions {
            min_confidence: DEFAULT_FLIGHT_CONFIDENCE,
            min_backing: 0.6,
            max_frames: 24,
            max_candidates: 16,
            rival_margin: 0.01,
        }
    }
}

/// A candidate homography and where it came from.
struct Candidate {
    h: Homography,
    /// Sorting key: confident registrations first, then by the refused optimum's confidence.
    rank: f64,
}

fn candidates(
    owns: &[OwnRegistration],
    confident: impl Fn(&OwnRegistration) -> bool,
    size: (usize, usize),
    o: &FlightOptions,
    inlier_px: f64,
) -> Vec<Candidate> {
    let mut all: Vec<Candidate> = owns
        .iter()
        .filter_map(|r| {
            if confident(r) {
                r.h.map(|h| Candidate {
                    h: Homography::from_rows(&h),
                    rank: f64::INFINITY,
                })
            } else {
                Some(Candidate {
                    h: Homography::from_rows(&r.weak_h?),
                    rank: r.weak_confidence.unwrap_or(0.0),
                })
            }
        })
        .filter(|c| c.h.inverse().is_some())
        .collect();
    // Stable: equal ranks keep the flight's order.
    all.sort_by(|a, b| b.rank.total_cmp(&a.rank));
    let mut kept: Vec<(Candidate, RigModel)> = Vec::new();
    for c in all {
        if kept.len() == o.max_candidates {
            break;
        }
        // One of two candidates within a pixel of each other is enough.
        if kept.iter().any(|(_, m)| m.distance_px(&c.h, None) <= 1.0) {
            continue;
        }
        if let Some(m) = RigModel::single(&c.h, size, inlier_px) {
            kept.push((c, m));
        }
    }
    kept.into_iter().map(|(c, _)| c).collect()
}

/// The thermal and RGB gray frames of up to `max` of `pairs` (evenly spaced) as the registration
/// sees them, and the dense options of the first one read. Frames that cannot be read or have
/// another thermal size are left out (their pairs report the error themselves).
fn load_frames(
    template: &FuseJob,
    pairs: &[Pair],
    size: (usize, usize),
    max: usize,
    streams: (&crate::flight::Stream, &crate::flight::Stream),
) -> (
    Vec<(Gray8, Gray8)>,
    Option<crate::register::dense::DenseOptions>,
) {
    let mut readers =
        super::rig::is_video(pairs).then(|| super::StreamReaders::new(streams.0, streams.1));
    let mut frames: Vec<(Gray8, Gray8)> = Vec::new();
    let mut dense = None;
    for p in spaced(pairs, max) {
        let Ok(f) = super::rig::load_frames(p, template, readers.as_mut()) else {
            continue;
        };
        if (f.thermal.gray.width, f.thermal.gray.height) != size {
            continue;
        }
        dense.get_or_insert_with(|| f.register.dense.clone());
        frames.push((f.thermal.gray, crate::cpu::gray::gray_of(&f.rgb)));
    }
    (frames, dense)
}

/// What the flight says about a consensus model (one H; None for an H(d) model or when no frame
/// can be read): the same pooled measures, reported, not a gate (the consensus already agreed).
pub(super) fn flight_check(
    pipeline: &Pipeline,
    template: &FuseJob,
    pairs: &[Pair],
    model: &RigModel,
    ro: &RigOptions,
    streams: (&crate::flight::Stream, &crate::flight::Stream),
) -> Option<FlightEvidence> {
    if model.corners_c1.is_some() {
        return None;
    }
    let size = (model.thermal_size[0], model.thermal_size[1]);
    let (frames, dense) = load_frames(template, pairs, size, ro.flight.max_frames, streams);
    let refs: Vec<(&Gray8, &Gray8)> = frames.iter().map(|(a, b)| (a, b)).collect();
    let h = Homography::from_rows(&model.homography);
    Some(pooled(pipeline.backend(), &refs, &h, &dense?)).filter(|e| e.frames > 0)
}

/// Up to `n` of `pairs`, evenly spaced, in the flight's order.
fn spaced(pairs: &[Pair], n: usize) -> Vec<&Pair> {
    if pairs.len() <= n {
        return pairs.iter().collect();
    }
    (0..n).map(|i| &pairs[i * pairs.len() / n]).collect()
}

/// The model the flight's evidence backs, or why there is none (`reason` of the consensus that
/// failed first is the caller's).
#[allow(clippy::too_many_arguments)]
pub(super) fn flight_model(
    pipeline: &Pipeline,
    template: &FuseJob,
    owns: &[OwnRegistration],
    confident: impl Fn(&OwnRegistration) -> bool,
    pairs: &[Pair],
    size: (usize, usize),
    ro: &RigOptions,
    streams: (&crate::flight::Stream, &crate::flight::Stream),
) -> Result<RigModel> {
    let o = &ro.flight;
    let fail = |m: String| Err(Error::Processing(format!("flight evidence: {m}")));
    // One H for the whole flight: frames at distances that differ need H(d).
    let ds: Vec<f64> = owns.iter().filter_map(|r| r.distance_m).collect();
    let (dmin, dmax) = ds
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &d| (a.min(d), b.max(d)));
    if !ds.is_empty() && dmax >= ro.consensus.min_distance_ratio * dmin {
        return fail(format!(
            "the frames' distances span {dmin:.1}–{dmax:.1} m, which needs H(d); the flight \
             evidence fits one H"
        ));
    }
    let inlier_px = ro.consensus.inlier_px;
    let cands = candidates(owns, &confident, size, o, inlier_px);
    if cands.is_empty() {
        return fail("no pair has a confident registration or a refused dense optimum".into());
    }
    let (frames, dense) = load_frames(template, pairs, size, o.max_frames, streams);
    let Some(dense) = dense else {
        return fail("no frame of the flight could be read".into());
    };
    if frames.len() < ro.consensus.min_support.max(1) {
        return fail(format!(
            "{} readable frames, fewer than the {} needed",
            frames.len(),
            ro.consensus.min_support
        ));
    }
    let refs: Vec<(&Gray8, &Gray8)> = frames.iter().map(|(a, b)| (a, b)).collect();
    let scored: Vec<(Candidate, FlightEvidence)> = cands
        .into_iter()
        .map(|c| {
            let e = pooled(pipeline.backend(), &refs, &c.h, &dense);
            (c, e)
        })
        .collect();
    // The best by pooled ρ (ties: the earlier candidate).
    let best = scored.iter().enumerate().fold(0, |b, (i, s)| {
        if s.1.similarity > scored[b].1.similarity {
            i
        } else {
            b
        }
    });
    let (bc, be) = &scored[best];
    let Some(model) = RigModel::single(&bc.h, size, inlier_px) else {
        return fail("the best candidate maps a frame corner to infinity".into());
    };
    let rival = scored
        .iter()
        .filter(|s| model.distance_px(&s.0.h, None) > 2.0 * inlier_px)
        .map(|s| s.1.similarity)
        .fold(f64::NEG_INFINITY, f64::max);
    let need_backing = (o.min_backing * be.frames as f64).ceil() as usize;
    let measured = format!(
        "best of {} candidates over {} frames: mean ρ {:.3}, pooled confidence {:.2} \
         (threshold {:.2}), margin {:.3}, backed by {} of {} frames (need {need_backing})",
        scored.len(),
        be.frames,
        be.similarity,
        be.confidence,
        o.min_confidence,
        be.margin,
        be.backing,
        be.frames
    );
    if be.confidence < o.min_confidence || be.margin <= 0.0 {
        return fail(format!(
            "the flight does not back any candidate ({measured})"
        ));
    }
    if be.backing < need_backing {
        return fail(format!(
            "too few frames back the best candidate ({measured})"
        ));
    }
    if rival.is_finite() && rival >= be.similarity - o.rival_margin {
        return fail(format!(
            "a candidate more than {} thermal px away scores alike (ρ {rival:.3}; {measured})",
            2.0 * inlier_px
        ));
    }
    // Polished on the flight, within the consensus's inlier distance of the candidate.
    let bound = inlier_px * model.scale(None);
    let h = refine_pooled(pipeline.backend(), &refs, &bc.h, &dense, bound);
    let refined_px = model.distance_px(&h, None);
    let Some(mut model) = RigModel::single(&h, size, inlier_px) else {
        return fail("the polished model maps a frame corner to infinity".into());
    };
    let ev = pooled(pipeline.backend(), &refs, &h, &dense);
    // The spread: the candidates that agree with the model.
    let mut gaps: Vec<f64> = scored
        .iter()
        .map(|s| model.distance_px(&s.0.h, None))
        .filter(|g| *g <= inlier_px)
        .collect();
    if gaps.is_empty() {
        gaps.push(refined_px);
    }
    model.spread = Spread::of(&gaps);
    model.inliers = ev.backing;
    model.samples = ev.frames;
    model.flight = Some(FlightEvidence {
        candidates: scored.len(),
        refined_px,
        ..ev
    });
    Ok(model)
}
