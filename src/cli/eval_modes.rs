//! `irfuse eval-register --modes hint,prior,search`: every pair of a TRUTH.json under each start
//! mode, tabled per mode, part (tuning / held-out) and subset (`irfuse::eval::xmodal`).
use super::args::EvalArgs;
use super::commands::register_options;
use super::eval::load_gray;
use irfuse::eval::xmodal::{format_table, table, Scored};
use irfuse::eval::TruthSet;
use irfuse::fuse::split;
use irfuse::geometry::Homography;
use irfuse::io::write;
use irfuse::pipeline::{Pipeline, Prior};
use irfuse::{Error, Result};
use std::path::Path;
use std::time::Instant;

pub(super) fn run(a: &EvalArgs, modes: &str) -> Result<i32> {
    let modes: Vec<&str> = modes
        .split(',')
        .map(str::trim)
        .filter(|m| !m.is_empty())
        .collect();
    if let Some(bad) = modes
        .iter()
        .find(|m| !matches!(**m, "hint" | "prior" | "search"))
    {
        return Err(Error::InvalidInput(format!(
            "--modes: unknown mode {bad:?} (hint, prior, search)"
        )));
    }
    let set = TruthSet::load(&a.truth)?;
    let base = a.truth.parent().unwrap_or(Path::new("."));
    let opts = register_options(&a.method)?;
    let pipeline = Pipeline::new(a.backend)?;
    let mut scored = Vec::new();
    for p in &set.pairs {
        let (src, dst) = (load_gray(base, &p.src)?, load_gray(base, &p.dst)?);
        let truth = Homography::from_rows(&p.homography);
        for &mode in &modes {
            let mut o = opts.clone();
            o.prior = None;
            o.fallback_prior = false;
            match mode {
                "hint" => {
                    let Some(s) = p.scale_hint else { continue };
                    o.dense.scale_hint = Some(s);
                    o.dense.search = false;
                }
                "prior" => {
                    let Some(h) = &p.prior else { continue };
                    o.prior = Some(Prior {
                        homography: Homography::from_rows(h),
                        source: "evaluation".into(),
                    });
                    o.dense.scale_hint = None;
                    o.dense.search = false;
                }
                _ => {
                    o.dense.scale_hint = None;
                    o.dense.search = true;
                }
            }
            let t = Instant::now();
            let (reg, failed) = split(pipeline.register(&src, &dst, &o));
            let ms = t.elapsed().as_secs_f64() * 1e3;
            let claimed = failed.is_none();
            let error = if p.no_truth {
                claimed.then_some(f64::INFINITY)
            } else {
                Some(
                    reg.homography
                        .corner_error(&truth, (src.width, src.height), a.unit),
                )
            };
            // A refused dense optimum is never used, but how far it lay says whether the gates
            // refused a near miss or a wrong place (the pipeline's own H is then the fallback).
            let refused = reg
                .dense
                .as_ref()
                .filter(|d| !d.accepted && !p.no_truth)
                .map(|d| {
                    Homography::from_rows(&d.homography).corner_error(
                        &truth,
                        (src.width, src.height),
                        a.unit,
                    )
                });
            let s = Scored {
                mode: mode.into(),
                part: p.part.clone().unwrap_or_else(|| "-".into()),
                subset: p.subset.clone().unwrap_or_else(|| "-".into()),
                name: p.src.clone(),
                claimed,
                error_px: error,
                ms,
            };
            eprintln!(
                "{mode:6} {:8} {:14} {}{} claimed {claimed} err {:.2}{} {ms:.0} ms {} | {}",
                s.part,
                s.subset,
                p.src,
                p.origin
                    .as_ref()
                    .map_or(String::new(), |o| format!(" [{o}]")),
                error.unwrap_or(f64::NAN),
                refused.map_or(String::new(), |e| format!(" (refused optimum {e:.2})")),
                failed.as_deref().unwrap_or(""),
                reg.dense.as_ref().map_or("", |d| d.note.as_str())
            );
            scored.push(s);
        }
    }
    print!("{}", format_table(&table(&scored)));
    let mut ms: Vec<f64> = scored.iter().map(|s| s.ms).collect();
    ms.sort_by(f64::total_cmp);
    if !ms.is_empty() {
        println!("median time {:.0} ms/pair", ms[ms.len() / 2]);
    }
    if let Some(j) = &a.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "rows": table(&scored),
            "pairs": scored,
        }))
        .map_err(|e| Error::Processing(e.to_string()))?;
        write::write_bytes_atomic(j, text.as_bytes())?;
    }
    Ok(0)
}
