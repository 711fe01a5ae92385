//! `irfuse batch`: a whole flight through the engine. The frames of both streams are
//! synchronised (METHOD 2.1) into a run database; the pairs still to do flow through a bounded
//! pipeline — a reader (decoding video streams in order), `jobs` workers (decode files, fuse,
//! encode) and the finaliser on the calling thread, which takes the pairs back in time order,
//! applies the temporal checks and records each pair in its own transaction. A bounded number of
//! pairs is ever in flight, so memory stays flat however long the flight.
mod html;
pub mod plan;
mod progress;
pub mod rig;
pub mod rig_flight;
pub mod temporal;
mod video;
pub mod worker;

pub use html::write_html;
pub use plan::Shard;
pub use video::write_video;
pub use worker::{OutFormat, Outputs};

use crate::flight::{self, FrameLoc, Pair, Stream, SyncOptions};
use crate::fuse::{FuseJob, LoadedPair};
use crate::pipeline::{Pipeline, Prior, RegistrationPath};
use crate::rundb::{PairResult, PairStatus, RunDb};
use crate::{Error, Result};
use std::collections::{BTreeMap, HashMap};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::sync::Mutex;
use std::time::Instant;
use worker::{Outcome, Work};

pub struct BatchOptions {
    pub thermal: PathBuf,
    pub rgb: PathBuf,
    pub thermal_times: Option<PathBuf>,
    pub rgb_times: Option<PathBuf>,
    pub sync: SyncOptions,
    pub outputs: Outputs,
    /// Default: `<out>/run.sqlite`.
    pub db: Option<PathBuf>,
    pub jobs: usize,
    pub shard: Option<Shard>,
    /// Largest accepted change of H between consecutive pairs (RGB px, mean corner distance);
    /// None: 5% of the RGB diagonal.
    pub max_jump_px: Option<f64>,
    /// Use the previous pair's H for failed pairs and jumps.
    pub temporal: bool,
    /// Start over: delete the database and redo every pair.
    pub force: bool,
    pub video: Option<PathBuf>,
    pub html: bool,
    /// Draw a progress bar (a terminal); otherwise print a plain line now and then.
    pub progress_bar: bool,
    pub command_line: String,
    /// `--hotspots`: search every finished pair for hot spots into the database and report.
    pub hotspots: Option<crate::detect::hotspots::HotspotOptions>,
    /// `--rig-consensus` / `--rig FILE`: the flight's rig model and the pass through its
    /// window ([`rig`]).
    pub rig: Option<rig::RigOptions>,
}

/// What a batch run did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct BatchSummary {
    pub pairs: usize,
    pub skipped: usize,
    pub processed: usize,
    pub done: usize,
    pub failed: usize,
    pub flagged: usize,
    pub unpaired_thermal: usize,
    pub unpaired_rgb: usize,
    pub offset_s: f64,
    pub offset_estimated: bool,
    pub wall_s: f64,
    pub decode_ms: f64,
    pub compute_ms: f64,
    pub encode_ms: f64,
    pub peak_rss_kb: Option<u64>,
    /// Per-pair wall times by stage over this run ([`crate::io::stagelog`]): decode, gray,
    /// register, span, warp + blend, metrics, encode, write, thumbnail, sqlite, temporal
    /// retries, and the worker's whole pair.
    pub stages_ms: BTreeMap<String, crate::io::stagelog::StageStat>,
    pub db: PathBuf,
    pub html: Option<PathBuf>,
    pub video: Option<PathBuf>,
    /// Hot spots found (`--hotspots`), and finished pairs that could not be searched.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub hotspots: Option<usize>,
    pub hotspot_pairs_skipped: usize,
    /// The rig model and what its pass did (`--rig-consensus`, `--rig FILE`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rig: Option<rig::RigSummary>,
}

/// Peak resident memory of this process (Linux), for the run record and the memory test.
pub fn peak_rss_kb() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    s.lines()
        .find_map(|l| l.strip_prefix("VmHWM:"))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
}

fn remove_db(path: &Path) -> Result<()> {
    for suffix in ["", "-wal", "-shm"] {
        let mut p = path.as_os_str().to_owned();
        p.push(suffix);
        let p = PathBuf::from(p);
        if p.exists() {
            std::fs::remove_file(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    Ok(())
}

pub fn run(pipeline: &Pipeline, template: &FuseJob, o: &BatchOptions) -> Result<BatchSummary> {
    let t_run = Instant::now();
    let mut thermal = flight::open_stream(&o.thermal, o.thermal_times.as_deref())?;
    let mut rgb = flight::open_stream(&o.rgb, o.rgb_times.as_deref())?;
    if o.sync.offset == flight::Offset::Estimate {
        // A given offset is on the clocks as they are; only an estimated one may move them.
        flight::zone::align_time_zones(&mut thermal, &mut rgb, o.sync.max_offset_s);
    }
    let sync = flight::synchronise(&thermal, &rgb, &o.sync)?;
    plan::check_ids(&sync)?;
    // A bad rig file stops the run before any work.
    let loaded_rig = match &o.rig {
        Some(r) => rig::load(r)?,
        None => None,
    };
    let options = serde_json::json!({
        "fuse": template.options_json,
        "format": o.outputs.format,
        "thumb_width": o.outputs.thumb_width,
        "io_only": o.outputs.io_only,
        "temporal": o.temporal,
        "max_jump_px": o.max_jump_px,
        "calib": template.calib.as_ref().map(|p| p.display().to_string()),
        // The prior shapes the outputs too: --distance (a number, or `auto`) and the prior's
        // source (a --prior file, or the calibration at a fixed distance).
        "distance": template.distance,
        "prior": template.register.prior.as_ref().map(|p| p.source.clone()),
    });
    let record = plan::flight_record(&thermal, &rgb, &sync, &options, o.shard);
    let db_path =
        o.db.clone()
            .unwrap_or_else(|| o.outputs.dir.join("run.sqlite"));
    std::fs::create_dir_all(&o.outputs.dir).map_err(|e| Error::io(&o.outputs.dir, e))?;
    if o.force {
        remove_db(&db_path)?;
    }
    let mut db = RunDb::create_or_open(&db_path, &record)?;
    if db.meta("shard")?.as_deref()
        != record
            .meta
            .iter()
            .find(|m| m.0 == "shard")
            .map(|m| m.1.as_str())
    {
        return Err(Error::bad_option(
            "db",
            format!(
                "{}: this database belongs to another shard; use another `db`",
                db_path.display()
            ),
        ));
    }
    for sub in ["composites", "thumbs"] {
        crate::io::write::remove_stale_temporaries(&o.outputs.dir.join(sub));
    }
    drop(record);

    let seq_of: HashMap<&str, usize> = sync
        .pairs
        .iter()
        .enumerate()
        .map(|(i, p)| (p.id.as_str(), i))
        .collect();
    let range = o
        .shard
        .map_or(0..sync.pairs.len(), |s| s.range(sync.pairs.len()));
    let statuses = db.statuses()?;
    let finished = |p: &Pair| -> bool {
        let Some((status, output)) = statuses.get(&p.id) else {
            return false;
        };
        let thumb_ok =
            o.outputs.thumb_width == 0 || o.outputs.dir.join(o.outputs.thumb_rel(&p.id)).is_file();
        *status == PairStatus::Done
            && output
                .as_ref()
                .is_some_and(|out| o.outputs.dir.join(out).is_file())
            && thumb_ok
    };
    let todo: Vec<Pair> = sync.pairs[range.clone()]
        .iter()
        .filter(|p| o.force || !finished(p))
        .cloned()
        .collect();
    drop(statuses);
    let todo_ids: std::collections::HashSet<&str> = todo.iter().map(|p| p.id.as_str()).collect();
    let mut refs: BTreeMap<usize, (String, crate::rundb::Rows3)> = db
        .done_homographies()?
        .into_iter()
        .filter(|(_, (id, _))| !todo_ids.contains(id.as_str()))
        .collect();

    let run_id = db.begin_run(
        &o.command_line,
        &format!("{:?}", pipeline.backend().kind()).to_lowercase(),
        &pipeline.backend().adapter(),
        o.jobs,
        o.shard.map(|s| s.to_string()).as_deref(),
    )?;
    let mut summary = BatchSummary {
        pairs: range.len(),
        skipped: range.len() - todo.len(),
        unpaired_thermal: sync.unpaired_thermal.len(),
        unpaired_rgb: sync.unpaired_rgb.len(),
        offset_s: sync.offset_s,
        offset_estimated: sync.offset_estimated,
        db: db_path.clone(),
        ..Default::default()
    };
    let mut progress = progress::Progress::new(todo.len(), o.progress_bar);
    let jobs = o.jobs.max(1);
    let in_flight = 2 * jobs + 2;
    let mut record_error: Option<Error> = None;
    let mut stages = crate::io::stagelog::StageTable::default();

    let (work_tx, work_rx) = mpsc::sync_channel::<Work>(jobs);
    let work_rx = Mutex::new(work_rx);
    let (out_tx, out_rx) = mpsc::channel::<Outcome>();
    let (tok_tx, tok_rx) = mpsc::sync_channel::<()>(in_flight);
    for _ in 0..in_flight {
        let _ = tok_tx.send(());
    }
    std::thread::scope(|scope| {
        let todo_ref = &todo;
        let (thermal_ref, rgb_ref) = (&thermal, &rgb);
        scope.spawn(move || {
            let mut readers = StreamReaders::new(thermal_ref, rgb_ref);
            for (pos, pair) in todo_ref.iter().enumerate() {
                if tok_rx.recv().is_err() {
                    return;
                }
                let frames = readers
                    .needs_reader(pair)
                    .then(|| readers.load(pair, template));
                let w = Work {
                    pos,
                    pair: pair.clone(),
                    frames,
                };
                if work_tx.send(w).is_err() {
                    return;
                }
            }
        });
        // The cores are shared out among the workers: each runs its pair's parallel stages on
        // a pool of its own, so `jobs` workers never queue behind each other's tasks in one
        // pool, and with as many workers as cores every stage runs without a thread switch.
        let threads = worker_threads(jobs);
        for _ in 0..jobs {
            let out_tx = out_tx.clone();
            let work_rx = &work_rx;
            let outputs = &o.outputs;
            scope.spawn(move || {
                let pool = rayon::ThreadPoolBuilder::new()
                    .num_threads(threads)
                    .build()
                    .ok();
                loop {
                    let next = work_rx.lock().map(|rx| rx.recv());
                    let Ok(Ok(w)) = next else {
                        return;
                    };
                    let oc = match &pool {
                        Some(p) => p.install(|| worker::process(pipeline, template, outputs, w)),
                        None => worker::process(pipeline, template, outputs, w),
                    };
                    if out_tx.send(oc).is_err() {
                        return;
                    }
                }
            });
        }
        drop(out_tx);

        let mut pending: BTreeMap<usize, Outcome> = BTreeMap::new();
        let mut next = 0;
        for outcome in out_rx {
            pending.insert(outcome.pos, outcome);
            while let Some(mut oc) = pending.remove(&next) {
                next += 1;
                let seq = seq_of.get(oc.pair.id.as_str()).copied().unwrap_or(0);
                let mut log = std::mem::take(&mut oc.stages);
                crate::io::stagelog::begin();
                let t_fin = Instant::now();
                let result = finalise(pipeline, template, o, oc, seq, &refs);
                let fin_ms = t_fin.elapsed().as_secs_f64() * 1e3;
                // A retry's own stages count as the pair's; the rest is the temporal check.
                log.extend(crate::io::stagelog::take());
                log.push(("temporal", fin_ms));
                summary.decode_ms += result.0.decode_ms;
                summary.compute_ms += result.0.compute_ms;
                summary.encode_ms += result.0.encode_ms;
                let t_db = Instant::now();
                if let Err(e) = db.record(&result.0, run_id) {
                    record_error.get_or_insert(e);
                }
                log.push(("sqlite", t_db.elapsed().as_secs_f64() * 1e3));
                stages.add_pair(&log);
                match result.0.status {
                    PairStatus::Done => summary.done += 1,
                    _ => summary.failed += 1,
                }
                if result.0.flag.is_some() {
                    summary.flagged += 1;
                }
                if let Some(h) = result.1 {
                    refs.insert(seq, (result.0.id.clone(), h));
                }
                summary.processed += 1;
                progress.tick(summary.failed);
                let _ = tok_tx.send(());
            }
            if record_error.is_some() {
                break;
            }
        }
    });
    progress.finish(summary.failed);
    summary.stages_ms = stages.summary();
    if let Some(e) = record_error {
        return Err(e);
    }
    if let Some(ro) = &o.rig {
        let s = rig::apply(
            pipeline,
            template,
            o,
            ro,
            &mut db,
            run_id,
            &sync.pairs[range.clone()],
            &todo_ids,
            loaded_rig,
            (&thermal, &rgb),
        )?;
        summary.rig = Some(s);
    }
    // Counts over the whole shard, previous runs included: the exit code speaks for the flight.
    let stored = db.pairs()?;
    summary.done = stored
        .iter()
        .filter(|p| p.status == PairStatus::Done)
        .count();
    summary.failed = stored
        .iter()
        .filter(|p| p.status == PairStatus::Failed)
        .count();
    summary.flagged = stored.iter().filter(|p| p.flagged).count();
    if let Some(h) = &o.hotspots {
        let found = crate::detect::hotspots::from_run(&mut db, h, true)?;
        summary.hotspots = Some(found.spots.len());
        summary.hotspot_pairs_skipped = found.skipped.len();
    }
    if o.html {
        summary.html = Some(write_html(&db, &o.outputs.dir)?);
    }
    if let Some(v) = &o.video {
        video::write_video(&stored, &o.outputs.dir, v)?;
        summary.video = Some(v.clone());
    }
    summary.wall_s = t_run.elapsed().as_secs_f64();
    summary.peak_rss_kb = peak_rss_kb();
    db.finish_run(
        run_id,
        summary.processed,
        summary.done,
        summary.failed,
        summary.wall_s,
        summary.peak_rss_kb,
    )?;
    Ok(summary)
}

/// Threads of each worker's pool: the global pool's threads (the cores, or `RAYON_NUM_THREADS`)
/// shared out among `jobs` workers, at least one each.
fn worker_threads(jobs: usize) -> usize {
    (rayon::current_num_threads() / jobs.max(1)).max(1)
}

/// The temporal checks of [`temporal`] on one pair, in time order. Returns what to record and
/// the homography (row-major) this pair passes on to the next.
fn finalise(
    pipeline: &Pipeline,
    template: &FuseJob,
    o: &BatchOptions,
    oc: Outcome,
    seq: usize,
    refs: &BTreeMap<usize, (String, crate::rundb::Rows3)>,
) -> (PairResult, Option<crate::rundb::Rows3>) {
    let Outcome {
        pair,
        mut result,
        h,
        thermal_size,
        frames,
        ..
    } = oc;
    let reference = refs.range(..seq).next_back().map(|(_, r)| r.clone());
    let (Some((ref_id, ref_rows)), Some(frames), true) = (reference, frames, o.temporal) else {
        let rows = result.h;
        return (result, rows);
    };
    let ref_h = crate::geometry::Homography::from_rows(&ref_rows);
    let prior = Prior {
        homography: ref_h,
        source: format!("temporal prior (pair {ref_id})"),
    };
    let max_jump = o
        .max_jump_px
        .unwrap_or_else(|| temporal::default_max_jump((frames.rgb.width, frames.rgb.height)));
    let retry = |fallback: bool| {
        worker::fuse_and_write(
            pipeline,
            template,
            &o.outputs,
            &pair,
            &frames,
            Some((&prior, fallback)),
        )
    };
    let add_time = |r: &mut PairResult, before: &PairResult| {
        r.decode_ms = before.decode_ms;
        r.compute_ms += before.compute_ms;
    };
    if result.status == PairStatus::Failed && result.stage.as_deref() == Some("registration") {
        let (mut r2, h2) = retry(!template.no_fallback);
        if r2.status == PairStatus::Done {
            add_time(&mut r2, &result);
            r2.prior_from = Some(ref_id.clone());
            r2.jump_px = h2.map(|h| temporal::jump_px(&h, &ref_h, thermal_size));
            r2.flag = Some(match r2.registration.as_deref() {
                Some("prior") => format!(
                    "registration failed ({}); pair {ref_id}'s homography used",
                    result.reason.as_deref().unwrap_or("?")
                ),
                _ => format!("registered with pair {ref_id}'s homography as prior"),
            });
            let rows = r2.h;
            return (r2, rows);
        }
        return (result, None);
    }
    let Some(hm) = h else {
        return (result, None);
    };
    let jump = temporal::jump_px(&hm, &ref_h, thermal_size);
    result.jump_px = Some(jump);
    if jump > max_jump {
        let (mut r2, h2) = retry(false);
        if r2.status == PairStatus::Done
            && r2.registration.as_deref() == Some(RegistrationPath::FeaturesAndPrior.name())
        {
            add_time(&mut r2, &result);
            r2.prior_from = Some(ref_id.clone());
            r2.jump_px = h2.map(|h| temporal::jump_px(&h, &ref_h, thermal_size));
            r2.flag = Some(format!(
                "jump of {jump:.1} px from pair {ref_id}: re-registered with its homography as prior"
            ));
            let rows = r2.h;
            return (r2, rows);
        }
        // The independent result stands (the camera may really have moved), flagged. A retry
        // that wrote other outputs is undone by writing the independent ones again.
        if r2.status == PairStatus::Done {
            let (mut r3, _) =
                worker::fuse_and_write(pipeline, template, &o.outputs, &pair, &frames, None);
            add_time(&mut r3, &result);
            result = r3;
        }
        result.jump_px = Some(jump);
        result.flag = Some(format!("jump of {jump:.1} px from pair {ref_id}"));
    }
    let rows = result.h;
    (result, rows)
}

/// Decodes the frames of video streams in order (one ffmpeg process per stream, restarted only
/// if a pair asks for an earlier frame); pairs of two image files are left to the workers.
struct StreamReaders {
    thermal: flight::FrameReader,
    rgb: flight::FrameReader,
}

impl StreamReaders {
    fn new(thermal: &Stream, rgb: &Stream) -> Self {
        StreamReaders {
            thermal: flight::FrameReader::new(thermal),
            rgb: flight::FrameReader::new(rgb),
        }
    }

    fn needs_reader(&self, pair: &Pair) -> bool {
        matches!(pair.thermal.loc, FrameLoc::Video { .. })
            || matches!(pair.rgb.loc, FrameLoc::Video { .. })
    }

    fn load(&mut self, pair: &Pair, template: &FuseJob) -> Result<LoadedPair> {
        let t = Instant::now();
        let file = |l: &FrameLoc| match l {
            FrameLoc::File(p) => Some(p.clone()),
            FrameLoc::Video { .. } => None,
        };
        let (tf, rf) = (file(&pair.thermal.loc), file(&pair.rgb.loc));
        let metadata = crate::fuse::PairMetadata::read(tf.as_deref(), rf.as_deref());
        let opts = crate::fuse::thermal_options_for(template, metadata.thermal.as_ref());
        let thermal = self.thermal.read_thermal_with(&pair.thermal, &opts)?;
        let rgb = self.rgb.read(&pair.rgb)?;
        let mut job = template.clone();
        if let FrameLoc::File(p) = &pair.thermal.loc {
            job.thermal = p.clone();
        }
        let mut loaded = crate::fuse::prepare(thermal, Some((rgb, pair.rgb.name.clone())), &job)?;
        loaded.metadata = metadata;
        crate::fuse::apply_rangefinder_prior(&mut loaded, &job)?;
        loaded.decode_ms = t.elapsed().as_secs_f64() * 1e3;
        Ok(loaded)
    }
}
