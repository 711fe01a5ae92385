//! The rig pass of `irfuse batch` (`--rig-consensus`, `--rig FILE`; docs/BATCH.md, "Rig
//! model"). After every pair registered on its own, the pairs that registered confidently are
//! combined into the flight's rig model ([`crate::register::rig`]), or the model is read from
//! `--rig FILE`. Then each pair is checked against it: a confident registration within the
//! window stays as it is; every other pair is registered again with the model as its prior,
//! inside a tight window around it; a pair that finds no confident alignment there gets the
//! model itself, recorded as registration "rig" (never as a confident registration). A pair
//! whose own confident registration disagrees with the model is flagged. The model, its spread
//! and each pair's verdict go into the run database (`rundb::rig`), the HTML report and the
//! run summary; with `--rig FILE` a model built here is written there at the end.
use super::worker;
use super::BatchOptions;
use crate::flight::{FrameLoc, Pair};
use crate::fuse::{FuseJob, LoadedPair};
use crate::geometry::Homography;
use crate::pipeline::{Pipeline, Prior, RegisterOptions};
use crate::register::flight_evidence::FlightEvidence;
use crate::register::rig::{consensus, ConsensusOptions, RigModel, RigSample};
use crate::rundb::rig::{OwnRegistration, RigModelRow, RigPairRow};
use crate::rundb::{PairResult, RunDb};
use crate::{Error, Result};
use rayon::prelude::*;
use std::collections::HashSet;
use std::path::{Path, PathBuf};

/// The strings the rig pass writes (registration, verdicts, model sources), in one place.
pub mod names {
    /// `pairs.registration` of a pair that got the rig model itself.
    pub const REGISTRATION_RIG: &str = "rig";
    /// `pairs.prior_from` of a pair re-registered inside the rig window.
    pub const PRIOR_FROM_RIG: &str = "rig";
    /// `rig_pairs.verdict`: its own confident registration lies within the window.
    pub const VERDICT_AGREES: &str = "agrees";
    /// … re-registered confidently inside the window around the model.
    pub const VERDICT_WINDOW: &str = "window";
    /// … no confident alignment inside the window: the model itself.
    pub const VERDICT_RIG: &str = "rig";
    /// … the pair could not be processed again (decode or encode failure).
    pub const VERDICT_FAILED: &str = "failed";
    /// … no model, and the pair had only another pair's homography, carried forward by the
    /// temporal rule: withdrawn (failed, its outputs removed).
    pub const VERDICT_WITHDRAWN: &str = "withdrawn";
    /// … no model, and its own confident registration agrees with none of the flight's other
    /// confident pairs (`register::rig::contradicted`): withdrawn (failed, its outputs removed).
    pub const VERDICT_CONTRADICTED: &str = "contradicted";
    /// `rig_model.source`.
    pub const SOURCE_CONSENSUS: &str = "consensus";
    /// Chosen by the flight's pooled evidence after the consensus found too few agreeing pairs.
    pub const SOURCE_FLIGHT: &str = "flight";
    pub const SOURCE_FILE: &str = "file";
    pub const SOURCE_NONE: &str = "none";
    /// Registrations that count as confident (the pipeline's own paths; not "prior", not
    /// "rig", not "io-only").
    pub const CONFIDENT: &[&str] = &[
        "features",
        "features+prior",
        "dense",
        "dense+prior",
        "features+dense",
    ];
}
use names::*;

/// The rig pass's options.
#[derive(Clone, Debug)]
pub struct RigOptions {
    /// `--rig FILE`: read the model from it when it exists (no consensus), else write the
    /// consensus model to it.
    pub file: Option<PathBuf>,
    pub consensus: ConsensusOptions,
    /// Half-width of the window around the model, thermal px (`--rig-window`).
    pub window_px: f64,
    /// The flight evidence tried when the consensus fails (`super::rig_flight`).
    pub flight: super::rig_flight::FlightOptions,
}

impl Default for RigOptions {
    fn default() -> Self {
        RigOptions {
            file: None,
            consensus: ConsensusOptions::default(),
            window_px: DEFAULT_WINDOW_PX,
            flight: Default::default(),
        }
    }
}

/// Default window, thermal px. A pair kept inside the window is off the truth by up to the
/// model's own error plus the window, so the window is the 3 px accuracy target less a budget
/// for the model: 1 px, above the model errors measured on the tuning flights (0.26–1.20 px;
/// docs/BATCH.md). With the whole target as the window (3 px, before 2026-12-22) a pair could
/// stay up to 3 px from a model 1.2 px off.
pub const DEFAULT_WINDOW_PX: f64 = 2.0;

/// The `--rig FILE` format.
#[derive(serde::Serialize, serde::Deserialize)]
struct RigFile {
    format: String,
    version: u32,
    model: RigModel,
}

const FORMAT: &str = "irfuse-rig-model";

/// Reads `--rig FILE` when it exists. A file that is not a rig model is bad input (exit 2).
pub fn load(o: &RigOptions) -> Result<Option<RigModel>> {
    let Some(path) = &o.file else {
        return Ok(None);
    };
    if !path.exists() {
        return Ok(None);
    }
    let bad = |m: String| Error::bad_option("rig", format!("`rig` {}: {m}", path.display()));
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let f: RigFile =
        serde_json::from_str(&text).map_err(|e| bad(format!("not a rig model ({e})")))?;
    if f.format != FORMAT || f.version != 1 {
        return Err(bad(format!(
            "format {:?} version {}, expected {FORMAT:?} version 1",
            f.format, f.version
        )));
    }
    f.model.validate().map_err(|e| bad(e.to_string()))?;
    Ok(Some(f.model))
}

/// Writes the model to `path` atomically.
pub fn save(path: &Path, m: &RigModel) -> Result<()> {
    let f = RigFile {
        format: FORMAT.into(),
        version: 1,
        model: m.clone(),
    };
    let text = serde_json::to_string_pretty(&f).map_err(|e| Error::Processing(e.to_string()))?;
    crate::io::write::write_bytes_atomic(path, text.as_bytes())
}

/// What the rig pass did (in the run summary and `batch --json`).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct RigSummary {
    /// "consensus", "file" or "none".
    pub source: String,
    pub file: Option<PathBuf>,
    pub model: Option<RigModel>,
    /// Why there is no model.
    pub reason: Option<String>,
    pub window_px: f64,
    /// Pairs by verdict.
    pub agrees: usize,
    pub window: usize,
    pub rig: usize,
    pub failed: usize,
    /// Pairs whose own confident registration disagreed with the model.
    pub disagreed: usize,
    /// Pairs withdrawn because no model confirms the homography carried forward to them.
    pub withdrawn: usize,
    /// Pairs withdrawn because, without a model, the flight's other confident pairs contradict
    /// their own registration and none backs it.
    pub contradicted: usize,
}

/// An error's own words, without the kind's prefix (to join two reasons in one).
fn message(e: &Error) -> String {
    match e {
        Error::Processing(m) => m.clone(),
        e => e.to_string(),
    }
}

fn confident(o: &OwnRegistration) -> bool {
    o.status == crate::rundb::PairStatus::Done
        && o.prior_from.is_none()
        && o.h.is_some()
        && o.registration
            .as_deref()
            .is_some_and(|r| CONFIDENT.contains(&r))
}

/// The registration options of the window around `h` (thermal px `window_px`, the rig's
/// `scale` RGB px per thermal px): guided matching and the prior tolerance at the window,
/// dense starts close to the model, the model itself as the fallback.
fn windowed(
    base: &RegisterOptions,
    h: Homography,
    window_px: f64,
    scale: f64,
    rgb: (usize, usize),
) -> RegisterOptions {
    let mut r = base.clone();
    let dst_scale = (rgb.0.max(rgb.1) as f64 / r.detector.max_side.max(1) as f64).max(1.0);
    let tol = window_px * scale / dst_scale;
    r.prior = Some(Prior {
        homography: h,
        source: "rig model".into(),
    });
    r.fallback_prior = true;
    r.prior_tolerance_px = tol;
    r.guide_radius_px = (2.0 * tol).max(4.0);
    r.dense.start_spread = 0.01;
    r.dense.start_rotation_deg = 0.5;
    r
}

/// Options that render with `h` as it is (the features cannot succeed; the prior is used).
fn forced(base: &RegisterOptions, h: Homography) -> RegisterOptions {
    let mut r = base.clone();
    r.method = crate::pipeline::RegisterMethod::Features;
    r.min_inliers = usize::MAX;
    r.dense_refine = false;
    r.prior = Some(Prior {
        homography: h,
        source: "rig model".into(),
    });
    r.fallback_prior = true;
    r
}

/// Whether any pair of the flight reads from a video (then frames are read in order, one
/// reader per stream, not in parallel).
pub(super) fn is_video(pairs: &[Pair]) -> bool {
    pairs.iter().any(|p| {
        matches!(p.thermal.loc, FrameLoc::Video { .. })
            || matches!(p.rgb.loc, FrameLoc::Video { .. })
    })
}

pub(super) fn load_frames(
    pair: &Pair,
    template: &FuseJob,
    readers: Option<&mut super::StreamReaders>,
) -> Result<LoadedPair> {
    let video = matches!(pair.thermal.loc, FrameLoc::Video { .. })
        || matches!(pair.rgb.loc, FrameLoc::Video { .. });
    match (video, readers) {
        (true, Some(r)) => r.load(pair, template),
        _ => worker::load_files(pair, template),
    }
}

/// One pair through the window: what to record and the verdict.
#[allow(clippy::too_many_arguments)]
fn check_pair(
    pipeline: &Pipeline,
    template: &FuseJob,
    o: &BatchOptions,
    ro: &RigOptions,
    model: &RigModel,
    pair: &Pair,
    own: &OwnRegistration,
    frames: Result<LoadedPair>,
) -> (Option<PairResult>, RigPairRow) {
    let d = own.distance_m;
    let h_rig = model.at(d);
    let own_gap = own
        .h
        .map(|h| model.distance_px(&Homography::from_rows(&h), d));
    // Disagreeing is the consensus's own test (beyond its inlier distance), not the window's:
    // a pair a little outside a tight window is re-registered, not flagged.
    let disagreed = confident(own) && own_gap.is_some_and(|g| g > ro.consensus.inlier_px);
    let mut row = RigPairRow {
        own: own.clone(),
        own_gap_px: own_gap,
        verdict: VERDICT_FAILED.into(),
        gap_px: None,
    };
    let frames = match frames {
        Ok(f) => f,
        Err(_) => return (None, row),
    };
    let rgb = (frames.rgb.width, frames.rgb.height);
    let opts = windowed(&frames.register, h_rig, ro.window_px, model.scale(d), rgb);
    let (mut r, h) =
        worker::fuse_and_write_with(pipeline, template, &o.outputs, pair, &frames, &opts);
    let gap = h.map(|h| model.distance_px(&h, d));
    let inside = r.status == crate::rundb::PairStatus::Done
        && r.registration.as_deref() != Some("prior")
        && gap.is_some_and(|g| g <= ro.window_px);
    if !inside
        && r.status == crate::rundb::PairStatus::Done
        && r.registration.as_deref() != Some("prior")
    {
        // A result that left the window is not the rig's: render with the model itself.
        let (r2, _) = worker::fuse_and_write_with(
            pipeline,
            template,
            &o.outputs,
            pair,
            &frames,
            &forced(&frames.register, h_rig),
        );
        r = r2;
    }
    if r.status != crate::rundb::PairStatus::Done {
        return (Some(r), row);
    }
    let own_note = match (disagreed, own_gap) {
        (true, Some(g)) => Some(format!(
            "its own {} registration is {g:.1} thermal px from the rig model",
            own.registration.as_deref().unwrap_or("?")
        )),
        _ => None,
    };
    if inside {
        row.verdict = VERDICT_WINDOW.into();
        row.gap_px = gap;
        r.prior_from = Some(PRIOR_FROM_RIG.into());
        r.flag = own_note.map(|n| format!("{n}; re-registered inside the rig window"));
    } else {
        row.verdict = VERDICT_RIG.into();
        row.gap_px = Some(0.0);
        r.registration = Some(REGISTRATION_RIG.into());
        r.prior_from = Some(PRIOR_FROM_RIG.into());
        r.flag = own_note.map(|n| format!("{n}; the rig model used"));
    }
    (Some(r), row)
}

/// Whether a pair was done with another pair's homography as it is: its own registration
/// failed and the temporal rule's fallback gave it the previous pair's H (registration "prior",
/// `prior_from` that pair). Nothing of its own stands behind that H.
fn carried(o: &OwnRegistration) -> bool {
    o.status == crate::rundb::PairStatus::Done
        && o.registration.as_deref() == Some("prior")
        && o.prior_from.as_deref().is_some_and(|f| f != PRIOR_FROM_RIG)
}

/// Without a rig model, the pairs done with a carried-forward homography are withdrawn: with
/// `--rig-consensus` the flight was asked to confirm its pairs, and it confirmed none. One
/// wrong claim would otherwise be copied to every failed pair after it (on the low-light
/// flights measured, most wrong frames marked done were such copies). Each becomes failed at
/// stage `rig`, its composite and thumbnail removed after the database says so (a crash in
/// between leaves an orphan file, never a done pair without its file).
fn withdraw_carried(
    db: &mut RunDb,
    o: &BatchOptions,
    owns: &[OwnRegistration],
    run_id: i64,
) -> Result<usize> {
    let mut n = 0;
    for own in owns.iter().filter(|r| carried(r)) {
        let from = own.prior_from.as_deref().unwrap_or("?");
        let reason = format!(
            "withdrawn by the rig pass: its own registration failed and pair {from}'s \
             homography, carried forward by the temporal rule, is confirmed by no rig model"
        );
        withdraw(db, o, own, &reason, VERDICT_WITHDRAWN, None, run_id)?;
        n += 1;
    }
    Ok(n)
}

/// Withdraws one done pair: failed at stage `rig` with `reason`, its row in `rig_pairs` with
/// `verdict` (and `own_gap_px`), then its composite and thumbnail removed once the database no
/// longer lists them.
fn withdraw(
    db: &mut RunDb,
    o: &BatchOptions,
    own: &OwnRegistration,
    reason: &str,
    verdict: &str,
    own_gap_px: Option<f64>,
    run_id: i64,
) -> Result<()> {
    let (output, thumb) = db.withdraw_pair(&own.id, reason, run_id)?;
    db.record_rig_pair(
        &RigPairRow {
            own: own.clone(),
            own_gap_px,
            verdict: verdict.into(),
            gap_px: None,
        },
        run_id,
    )?;
    remove_outputs(o, [output, thumb].into_iter().flatten());
    Ok(())
}

/// Whether a pair was done with a registration of its own that started from another pair's
/// homography (the temporal rule's retry: registration `dense+prior` etc., `prior_from` that
/// pair): not independent of it, so never a consensus sample, but its own result.
fn seeded(o: &OwnRegistration) -> bool {
    o.status == crate::rundb::PairStatus::Done
        && o.h.is_some()
        && o.prior_from.as_deref().is_some_and(|f| f != PRIOR_FROM_RIG)
        && o.registration
            .as_deref()
            .is_some_and(|r| CONFIDENT.contains(&r))
}

/// Without a rig model, the pairs that the flight's confident pairs contradict are withdrawn like
/// the carried ones: a fixed rig gives every pair one homography, so of two registrations more
/// than the consensus's inlier distance apart at least one is wrong, and a pair that no other
/// pair backs cannot be told from a wrong one (on a 3-D trench, every confident pair of a flight
/// lay 3+ px from every other). The confident pairs are judged against each other
/// (`register::rig::contradicted`); a temporal retry ([`seeded`]) against the confident pairs
/// other than the one it started from (agreeing with its own start is no evidence).
fn withdraw_contradicted(
    db: &mut RunDb,
    o: &BatchOptions,
    owns: &[OwnRegistration],
    samples: &[RigSample],
    size: (usize, usize),
    inlier_px: f64,
    run_id: i64,
) -> Result<usize> {
    // (pair, gap to the nearest other confident pair, how many were compared, its start)
    let mut out: Vec<(&OwnRegistration, f64, usize, Option<&str>)> = Vec::new();
    let others = samples.len().saturating_sub(1);
    for (i, nearest) in crate::register::rig::contradicted(samples, size, inlier_px) {
        if let Some(own) = owns.iter().find(|r| r.id == samples[i].id) {
            out.push((own, nearest, others, None));
        }
    }
    for own in owns.iter().filter(|r| seeded(r)) {
        let Some(h) = own.h else { continue };
        let subject = RigSample {
            id: own.id.clone(),
            h: Homography::from_rows(&h),
            distance_m: own.distance_m,
        };
        let witnesses: Vec<&RigSample> = samples
            .iter()
            .filter(|s| s.id != own.id && Some(s.id.as_str()) != own.prior_from.as_deref())
            .collect();
        if let Some(g) = crate::register::rig::nearest_comparable(&subject, &witnesses, size)
            .filter(|g| *g > inlier_px)
        {
            out.push((own, g, witnesses.len(), own.prior_from.as_deref()));
        }
    }
    let n = out.len();
    for (own, nearest, others, start) in out {
        let start = start.map_or(String::new(), |f| {
            format!(", started from pair {f}'s homography,")
        });
        let reason = format!(
            "withdrawn by the rig pass: no rig model, and its own {} registration{start} lies \
             {nearest:.1} thermal px from the nearest of the flight's {others} other confident \
             pairs (more than {inlier_px} px: a fixed rig cannot give both), none of which \
             backs it",
            own.registration.as_deref().unwrap_or("?")
        );
        withdraw(
            db,
            o,
            own,
            &reason,
            VERDICT_CONTRADICTED,
            Some(nearest),
            run_id,
        )?;
    }
    Ok(n)
}

/// Removes a pair's outputs (paths relative to the output folder) once the database no longer
/// lists them: a failed pair must not leave a composite behind as if it had succeeded. A file
/// that cannot be removed is reported on stderr and the pass goes on (the database already
/// says the pair failed; a rerun redoes it).
fn remove_outputs(o: &BatchOptions, rels: impl IntoIterator<Item = String>) {
    for rel in rels {
        let path = o.outputs.dir.join(rel);
        match std::fs::remove_file(&path) {
            Err(e) if e.kind() != std::io::ErrorKind::NotFound => eprintln!(
                "irfuse: warning: {} belongs to a failed pair and could not be removed: {e}",
                path.display()
            ),
            _ => {}
        }
    }
}

/// The rig pass over `pairs` (the shard's pairs; `redone`: those registered on their own in
/// this run). `loaded`: the model of `--rig FILE`.
#[allow(clippy::too_many_arguments)]
pub(super) fn apply(
    pipeline: &Pipeline,
    template: &FuseJob,
    o: &BatchOptions,
    ro: &RigOptions,
    db: &mut RunDb,
    run_id: i64,
    pairs: &[Pair],
    redone: &HashSet<&str>,
    loaded: Option<RigModel>,
    streams: (&crate::flight::Stream, &crate::flight::Stream),
) -> Result<RigSummary> {
    db.ensure_rig_tables()?;
    let ids: HashSet<&str> = pairs.iter().map(|p| p.id.as_str()).collect();
    let owns: Vec<OwnRegistration> = db
        .own_registrations(redone)?
        .into_iter()
        .filter(|r| ids.contains(r.id.as_str()))
        .collect();
    let size = owns.iter().find_map(|r| r.thermal_size);
    let mut summary = RigSummary {
        file: ro.file.clone(),
        window_px: ro.window_px,
        ..Default::default()
    };
    let from_file = loaded.is_some();
    let samples: Vec<RigSample> = owns
        .iter()
        .filter(|r| confident(r))
        .filter_map(|r| {
            Some(RigSample {
                id: r.id.clone(),
                h: Homography::from_rows(&r.h?),
                distance_m: r.distance_m,
            })
        })
        .collect();
    let model = match loaded {
        Some(m) => {
            if let Some(s) = size.filter(|s| [s.0, s.1] != m.thermal_size) {
                return Err(Error::bad_option(
                    "rig",
                    format!(
                        "`rig`: the model is for {}×{} thermal frames, this flight's are {}×{}",
                        m.thermal_size[0], m.thermal_size[1], s.0, s.1
                    ),
                ));
            }
            summary.source = SOURCE_FILE.into();
            Ok(m)
        }
        None => {
            summary.source = SOURCE_CONSENSUS.into();
            match size {
                Some(s) => consensus(&samples, s, &ro.consensus).or_else(|e| {
                    if ro.flight.min_confidence <= 0.0 {
                        return Err(e);
                    }
                    super::rig_flight::flight_model(
                        pipeline, template, &owns, confident, pairs, s, ro, streams,
                    )
                    .inspect(|_| summary.source = SOURCE_FLIGHT.into())
                    .map_err(|f| Error::Processing(format!("{}; {}", message(&e), message(&f))))
                }),
                None => Err(Error::Processing(
                    "rig consensus: no pair has a report with the thermal frame size".into(),
                )),
            }
        }
    };
    let model = match model {
        Ok(m) => m,
        Err(e) => {
            summary.source = SOURCE_NONE.into();
            summary.reason = Some(e.to_string());
            summary.withdrawn = withdraw_carried(db, o, &owns, run_id)?;
            if let Some(s) = size {
                summary.contradicted = withdraw_contradicted(
                    db,
                    o,
                    &owns,
                    &samples,
                    s,
                    ro.consensus.inlier_px,
                    run_id,
                )?;
            }
            db.record_rig_model(&RigModelRow {
                run: run_id,
                source: SOURCE_NONE.into(),
                file: ro.file.as_ref().map(|p| p.display().to_string()),
                window_px: Some(ro.window_px),
                reason: summary.reason.clone(),
                ..Default::default()
            })?;
            return Ok(summary);
        }
    };
    let mut model = model;
    if summary.source == SOURCE_CONSENSUS && ro.flight.min_confidence > 0.0 {
        model.flight_check =
            super::rig_flight::flight_check(pipeline, template, pairs, &model, ro, streams);
    }
    let todo: Vec<(&Pair, &OwnRegistration)> = pairs
        .iter()
        .filter_map(|p| owns.iter().find(|r| r.id == p.id).map(|r| (p, r)))
        .collect();
    let mut agree_rows = Vec::new();
    let mut work = Vec::new();
    for (p, own) in todo {
        let gap = own
            .h
            .map(|h| model.distance_px(&Homography::from_rows(&h), own.distance_m));
        let agrees = confident(own) && gap.is_some_and(|g| g <= ro.window_px);
        // A pair a previous rig pass replaced is processed again unless it agreed then too.
        let untouched = redone.contains(p.id.as_str())
            || own.verdict.is_none()
            || own.verdict.as_deref() == Some(VERDICT_AGREES);
        if agrees && untouched {
            agree_rows.push(RigPairRow {
                own: own.clone(),
                own_gap_px: gap,
                verdict: VERDICT_AGREES.into(),
                gap_px: gap,
            });
        } else {
            work.push((p, own));
        }
    }
    let results: Vec<(Option<PairResult>, RigPairRow)> = if is_video(pairs) {
        let mut readers = super::StreamReaders::new(streams.0, streams.1);
        work.iter()
            .map(|(p, own)| {
                let f = load_frames(p, template, Some(&mut readers));
                check_pair(pipeline, template, o, ro, &model, p, own, f)
            })
            .collect()
    } else {
        work.par_iter()
            .map(|(p, own)| {
                let f = load_frames(p, template, None);
                check_pair(pipeline, template, o, ro, &model, p, own, f)
            })
            .collect()
    };
    for row in &agree_rows {
        db.record_rig_pair(row, run_id)?;
        summary.agrees += 1;
    }
    for (r, row) in &results {
        if let Some(r) = r {
            db.record(r, run_id)?;
            // Processed again and failed (decode, compose or encode): its first composite goes.
            if r.status == crate::rundb::PairStatus::Failed {
                remove_outputs(
                    o,
                    [o.outputs.composite_rel(&r.id), o.outputs.thumb_rel(&r.id)],
                );
            }
        }
        db.record_rig_pair(row, run_id)?;
        match row.verdict.as_str() {
            VERDICT_WINDOW => summary.window += 1,
            VERDICT_RIG => summary.rig += 1,
            _ => summary.failed += 1,
        }
        if confident(&row.own) && row.own_gap_px.is_some_and(|g| g > ro.consensus.inlier_px) {
            summary.disagreed += 1;
        }
    }
    db.record_rig_model(&RigModelRow {
        run: run_id,
        source: summary.source.clone(),
        file: ro.file.as_ref().map(|p| p.display().to_string()),
        homography: Some(model.homography),
        model: serde_json::to_value(&model).ok(),
        inliers: Some(model.inliers as i64),
        samples: Some(model.samples as i64),
        spread_median_px: Some(model.spread.median_px),
        spread_rms_px: Some(model.spread.rms_px),
        spread_max_px: Some(model.spread.max_px),
        window_px: Some(ro.window_px),
        reason: None,
    })?;
    if let (Some(path), false) = (&ro.file, from_file) {
        save(path, &model)?;
    }
    summary.model = Some(model);
    Ok(summary)
}

/// The report's rig section (empty without a rig pass).
pub fn html_section(db: &RunDb) -> Result<String> {
    let Some(m) = db.latest_rig_model()? else {
        return Ok(String::new());
    };
    let verdicts = db.rig_verdicts()?;
    let mut s = String::from("<h2 id=\"rig\">Rig model</h2>\n<table class=\"rig\">");
    let mut row = |k: &str, v: String| {
        s.push_str(&format!(
            "<tr><td>{}</td><td>{}</td></tr>",
            super::html::esc(k),
            super::html::esc(&v)
        ))
    };
    row("source", m.source.clone());
    if let Some(f) = &m.file {
        row("file", f.clone());
    }
    if let Some(r) = &m.reason {
        row("no model", r.clone());
    }
    if let Some(h) = &m.homography {
        let rows: Vec<String> = h
            .iter()
            .map(|r| format!("[{:.5}, {:.5}, {:.3}]", r[0], r[1], r[2]))
            .collect();
        row("H (thermal → RGB)", rows.join(" "));
    }
    if let Some(d) = m
        .model
        .as_ref()
        .and_then(|v| v.get("distance_range_m"))
        .filter(|v| !v.is_null())
    {
        row("H(d) over distances (m)", d.to_string());
    }
    // The pooled measures the model carries, by field ("flight" or "flight_check").
    let evidence = |field: &str| {
        m.model
            .as_ref()
            .and_then(|v| v.get(field))
            .and_then(|v| serde_json::from_value::<FlightEvidence>(v.clone()).ok())
    };
    match (evidence("flight"), m.inliers, m.samples) {
        (Some(f), _, _) => row(
            "flight evidence",
            format!("best of {} candidates: {}", f.candidates, f.describe()),
        ),
        (None, Some(i), Some(n)) => row("inliers / confident pairs", format!("{i} / {n}")),
        _ => {}
    }
    if let Some(f) = evidence("flight_check") {
        row("flight check (reported, not a gate)", f.describe());
    }
    if let (Some(a), Some(b), Some(c)) = (m.spread_median_px, m.spread_rms_px, m.spread_max_px) {
        row(
            "spread (thermal px)",
            format!("median {a:.2}, rms {b:.2}, max {c:.2}"),
        );
    }
    if let Some(w) = m.window_px {
        row("window (thermal px)", format!("{w:.1}"));
    }
    for (v, n) in verdicts {
        row(&format!("pairs: {v}"), n.to_string());
    }
    s.push_str("</table>\n");
    Ok(s)
}
