//! `irfuse batch`: a flight or a folder of pairs, with its run database.
use super::args::*;
use super::commands::*;
use irfuse::io::write;
use irfuse::pipeline::Pipeline;
use irfuse::{Error, Result};

pub(super) fn batch(a: &BatchArgs) -> Result<i32> {
    use irfuse::batch::{BatchOptions, OutFormat, Outputs};
    use std::io::IsTerminal;
    for src in [&a.thermal, &a.rgb] {
        if irfuse::io::write::same_file(&a.out, src) {
            return Err(Error::InvalidInput(format!(
                "--out {} is an input stream",
                a.out.display()
            )));
        }
    }
    let mut compose = a.compose.clone();
    compose.metrics_max_side = compose.metrics_max_side.or(Some(BATCH_METRICS_MAX_SIDE));
    let mut template = fuse_job(&a.thermal, None, &a.method, &compose)?;
    super::commands::set_thermal_options(&mut template, &a.thermal_args);
    let pipeline = Pipeline::new(a.backend)?;
    let jobs = a.jobs.unwrap_or_else(|| {
        std::thread::available_parallelism()
            .map(|n| n.get())
            .unwrap_or(1)
    });
    if jobs == 0 {
        return Err(Error::InvalidInput("--jobs must be at least 1".into()));
    }
    let opts = BatchOptions {
        thermal: a.thermal.clone(),
        rgb: a.rgb.clone(),
        thermal_times: a.thermal_times.clone(),
        rgb_times: a.rgb_times.clone(),
        sync: irfuse::flight::SyncOptions {
            offset: match a.offset_ms {
                Some(ms) => irfuse::flight::Offset::Given(ms / 1e3),
                None => irfuse::flight::Offset::Estimate,
            },
            tolerance_s: a.tolerance_ms.map(|ms| ms / 1e3),
            max_offset_s: a.max_offset_s,
        },
        outputs: Outputs {
            dir: a.out.clone(),
            format: match a.format {
                BatchFormat::Png => OutFormat::Png,
                BatchFormat::Jpg => OutFormat::Jpeg,
            },
            thumb_width: a.thumb_width,
            io_only: a.io_only,
        },
        db: a.db.clone(),
        jobs,
        shard: a.shard,
        max_jump_px: a.max_jump,
        temporal: !a.no_temporal,
        force: a.force,
        video: a.video.clone(),
        html: !a.no_html,
        progress_bar: std::io::stderr().is_terminal(),
        command_line: std::env::args().collect::<Vec<_>>().join(" "),
        hotspots: a.hotspots.clone(),
        rig: rig_options(a)?,
    };
    let s = irfuse::batch::run(&pipeline, &template, &opts)?;
    if let Some(j) = &a.json {
        let text = serde_json::to_string_pretty(&s).unwrap_or_default();
        write::write_bytes_atomic(j, text.as_bytes())?;
    }
    println!(
        "batch: {} pairs ({} done, {} failed, {} flagged; {} processed now, {} already done); \
         unpaired frames: {} thermal, {} rgb; offset {:.3} s ({}); {:.1} s",
        s.pairs,
        s.done,
        s.failed,
        s.flagged,
        s.processed,
        s.skipped,
        s.unpaired_thermal,
        s.unpaired_rgb,
        s.offset_s,
        if s.offset_estimated {
            "estimated"
        } else {
            "given"
        },
        s.wall_s
    );
    println!("batch: database {}", s.db.display());
    if let Some(n) = s.hotspots {
        println!(
            "batch: {n} hot spots in the database ({} finished pairs could not be searched)",
            s.hotspot_pairs_skipped
        );
    }
    if let Some(r) = &s.rig {
        match &r.model {
            Some(m) => println!(
                "batch: rig model ({}) from {} of {} confident pairs, spread median {:.2} / max \
                 {:.2} thermal px; pairs: {} agree, {} re-registered in the window, {} given the \
                 model, {} disagreed",
                r.source,
                m.inliers,
                m.samples,
                m.spread.median_px,
                m.spread.max_px,
                r.agrees,
                r.window,
                r.rig,
                r.disagreed
            ),
            None => eprintln!(
                "batch: no rig model: {}{}{}",
                r.reason.as_deref().unwrap_or("?"),
                match r.withdrawn {
                    0 => String::new(),
                    n => format!(
                        "; {n} pairs done with a carried-forward homography withdrawn (failed)"
                    ),
                },
                match r.contradicted {
                    0 => String::new(),
                    n => format!(
                        "; {n} pairs whose own registration the flight's other confident pairs \
                         contradict withdrawn (failed)"
                    ),
                }
            ),
        }
    }
    if let Some(h) = &s.html {
        println!("batch: report {}", h.display());
    }
    Ok(if s.failed > 0 { 1 } else { 0 })
}

/// `--rig-consensus`, `--rig FILE`, `--rig-window`, `--rig-inlier`, `--rig-flight-confidence`.
fn rig_options(a: &BatchArgs) -> Result<Option<irfuse::batch::rig::RigOptions>> {
    if !a.rig_consensus && a.rig.is_none() {
        return Ok(None);
    }
    for (name, v) in [
        ("--rig-window", a.rig_window),
        ("--rig-inlier", a.rig_inlier),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(Error::InvalidInput(format!(
                "{name} must be a positive number"
            )));
        }
    }
    if !(a.rig_flight_confidence.is_finite() && a.rig_flight_confidence >= 0.0) {
        return Err(Error::InvalidInput(
            "--rig-flight-confidence must be a number ≥ 0 (0: consensus only)".into(),
        ));
    }
    let mut o = irfuse::batch::rig::RigOptions {
        file: a.rig.clone(),
        window_px: a.rig_window,
        ..Default::default()
    };
    o.consensus.inlier_px = a.rig_inlier;
    o.flight.min_confidence = a.rig_flight_confidence;
    Ok(Some(o))
}
