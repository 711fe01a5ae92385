//! Runs every registration mode on the cross-modal TNO set and prints per-pair diagnostics and
//! the summary table of `docs/CROSSMODAL.md`.
//!
//! `cargo run --release --example crossmodal_eval -- [TNO_DIR] [--draws N] [--seed S] [--dump DIR]
//! [--modes LIST] [--verified] [--backend cpu|gpu]`
use irfuse::eval::crossmodal::{load_registered, make_set, score, write_set, CrossModalOptions};
use irfuse::eval::{summarise, ErrorUnit, PairScore};
use irfuse::pipeline::{Pipeline, RegisterOptions};
use irfuse::register::dense::{register_dense, register_dense_on, structure_image, DenseOptions};
use irfuse::BackendChoice;
use std::path::PathBuf;
use std::time::Instant;

/// `IRFUSE_DENSE_SIGMA`, `IRFUSE_DENSE_FINEST`, `IRFUSE_DENSE_LEVELS` override the defaults, to
/// try variants without rebuilding.
fn tuned() -> DenseOptions {
    let get = |k: &str| std::env::var(k).ok().and_then(|v| v.parse::<f64>().ok());
    let d = DenseOptions::default();
    DenseOptions {
        sigma: get("IRFUSE_DENSE_SIGMA").map_or(d.sigma, |v| v as f32),
        finest_side: get("IRFUSE_DENSE_FINEST").map_or(d.finest_side, |v| v as usize),
        levels: get("IRFUSE_DENSE_LEVELS").map_or(d.levels, |v| v as usize),
        hop_px: get("IRFUSE_DENSE_HOP").unwrap_or(d.hop_px),
        min_confidence: get("IRFUSE_DENSE_MINCONF").unwrap_or(d.min_confidence),
        min_margin: get("IRFUSE_DENSE_MINMARGIN").unwrap_or(d.min_margin),
        ..d
    }
}

fn main() -> irfuse::Result<()> {
    let mut args = std::env::args().skip(1);
    let mut dir = PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../shared/data/ivf/tno"
    ));
    let mut opts = CrossModalOptions::default();
    let mut dump = None;
    let mut verified_only = false;
    let mut backend = BackendChoice::Cpu;
    let mut modes = "features,structure,hint,search,searchhint,impostor".to_string();
    while let Some(a) = args.next() {
        match a.as_str() {
            "--draws" => opts.draws = args.next().and_then(|v| v.parse().ok()).unwrap_or(1),
            "--seed" => opts.seed = args.next().and_then(|v| v.parse().ok()).unwrap_or(7),
            "--dump" => dump = args.next().map(PathBuf::from),
            "--modes" => modes = args.next().unwrap_or_default(),
            "--verified" => verified_only = true,
            "--backend" => {
                backend = args
                    .next()
                    .unwrap_or_default()
                    .parse()
                    .map_err(irfuse::Error::InvalidInput)?
            }
            _ => dir = PathBuf::from(a),
        }
    }
    let reg = load_registered(&dir)?;
    let mut pairs = make_set(&reg, &opts);
    if let Some(d) = dump {
        if verified_only {
            pairs.retain(|p| p.verified);
        }
        write_set(&pairs, &d)?;
        println!("wrote {} pairs to {}", pairs.len(), d.display());
        return Ok(());
    }
    if modes == "raw" {
        for (name, ir, vi) in &reg {
            let id = irfuse::geometry::Homography::identity();
            match register_dense(
                ir,
                vi,
                Some(&id),
                &DenseOptions {
                    finest_side: 768,
                    ..Default::default()
                },
            ) {
                Ok(r) => {
                    let e = r
                        .homography
                        .corner_error(&id, (ir.width, ir.height), ErrorUnit::Src);
                    println!("raw {name} err-vs-identity {e:.2} px  {}", r.note);
                }
                Err(f) => println!("raw {name} {}", f.reason),
            }
        }
        return Ok(());
    }
    let pipeline = Pipeline::new(backend)?;
    for mode in modes.split(',') {
        let mut scores: Vec<PairScore> = Vec::new();
        for (i, p) in pairs.iter().enumerate() {
            if verified_only && !p.verified {
                continue;
            }
            let t = Instant::now();
            let mut dense_ms = None;
            let (est, ok, inl, note) = match mode {
                "features" | "structure" => {
                    let (s, d) = if mode == "structure" {
                        (structure_image(&p.thermal), structure_image(&p.visible))
                    } else {
                        (p.thermal.clone(), p.visible.clone())
                    };
                    match pipeline.register(&s, &d, &RegisterOptions::default()) {
                        Ok(r) => (Some(r.homography), true, r.inlier_count, String::new()),
                        Err(f) => (
                            (f.partial.inlier_count > 0).then_some(f.partial.homography),
                            false,
                            f.partial.inlier_count,
                            f.reason,
                        ),
                    }
                }
                _ => {
                    let (dst, o) = match mode {
                        "hint" => (
                            &p.visible,
                            DenseOptions {
                                search: false,
                                scale_hint: Some(p.shrink),
                                ..tuned()
                            },
                        ),
                        "searchhint" => (
                            &p.visible,
                            DenseOptions {
                                scale_hint: Some(p.shrink),
                                ..tuned()
                            },
                        ),
                        "self" => (
                            &reg[i % reg.len()].1,
                            DenseOptions {
                                search: false,
                                scale_hint: Some(p.shrink),
                                ..tuned()
                            },
                        ),
                        "impostor" => (
                            &pairs[(i + 12) % pairs.len()].visible,
                            DenseOptions {
                                search: false,
                                scale_hint: Some(p.shrink),
                                ..tuned()
                            },
                        ),
                        "impostorsearch" => (&pairs[(i + 12) % pairs.len()].visible, tuned()),
                        _ => (&p.visible, tuned()),
                    };
                    match register_dense_on(pipeline.backend(), &p.thermal, dst, None, &o) {
                        Ok(r) => {
                            dense_ms = Some(r.ms);
                            let cpu = irfuse::backend::CpuBackend;
                            let rt = irfuse::register::dense::refine::similarity_at(
                                &cpu, &p.thermal, dst, &p.truth, 256, &o,
                            )?;
                            let rf = irfuse::register::dense::refine::refine_level(
                                &cpu, &p.thermal, dst, &p.truth, 256, &o, None,
                            )?;
                            let ef = rf.homography.corner_error(
                                &p.truth,
                                (p.thermal.width, p.thermal.height),
                                ErrorUnit::Src,
                            );
                            (
                                Some(r.homography),
                                true,
                                0,
                                format!(
                                    "rho@truth {rt:.3} refined-from-truth {:.3} err {ef:.2} | {}",
                                    rf.similarity, r.note
                                ),
                            )
                        }
                        Err(f) => (
                            {
                                dense_ms = f.partial.as_ref().map(|r| r.ms);
                                f.partial.as_ref().map(|r| r.homography)
                            },
                            false,
                            0,
                            format!(
                                "FAILED {}: {}",
                                f.reason,
                                f.partial.map(|r| r.note.clone()).unwrap_or_default()
                            ),
                        ),
                    }
                }
            };
            // The dense modes' own time (without the diagnostics above); the others' wall time.
            let ms = dense_ms.unwrap_or_else(|| t.elapsed().as_secs_f64() * 1e3);
            let note = match (&est, mode) {
                (Some(h), "hint" | "impostor" | "search" | "searchhint") => {
                    let dst = if mode == "impostor" {
                        &pairs[(i + 12) % pairs.len()].visible
                    } else {
                        &p.visible
                    };
                    let o = tuned();
                    let side = o.finest_side.min(p.thermal.width.max(p.thermal.height));
                    let j = irfuse::register::dense::confidence::judge(
                        &irfuse::backend::CpuBackend,
                        &p.thermal,
                        dst,
                        h,
                        side,
                        &o,
                    )?;
                    let mut n = j.null.clone();
                    n.sort_by(f64::total_cmp);
                    let n: Vec<String> = n.iter().map(|v| format!("{v:.3}")).collect();
                    format!("{note} | null [{}]", n.join(" "))
                }
                _ => note,
            };
            let mut sc = score(p, mode, est.as_ref(), ok, inl, ms);
            if mode == "impostor" {
                // No truth exists: any reported success is a false one.
                sc.error_px = Some(f64::INFINITY);
            }
            sc.dst = format!("{}{}", mode, if p.verified { "" } else { "-unverified" });
            println!(
                "{mode:10} {:5}{} f={:.2} {:>4}x{:<4} err {:>8.2} ok {} inl {:3} {:6.0} ms  {note}",
                p.name,
                if p.verified { ' ' } else { '?' },
                p.shrink,
                p.thermal.width,
                p.thermal.height,
                sc.error_px.unwrap_or(f64::NAN),
                ok,
                inl,
                ms
            );
            scores.push(sc);
        }
        let verified: Vec<PairScore> = scores
            .iter()
            .filter(|s| !s.dst.ends_with("-unverified"))
            .cloned()
            .collect();
        for (label, set) in [("verified", verified), ("all", scores)] {
            let s = summarise(set, ErrorUnit::Src, 6.0);
            println!(
            "SUMMARY {mode} {label}: pairs {} registered {} correct@1 {:.2} @3 {:.2} @5 {:.2} median {:?} false-success {:.3} median ms {:.0}",
            s.pairs, s.registered, s.correct_at_1, s.correct_at_3, s.correct_at_5,
            s.median_error_px.map(|v| (v * 100.0).round() / 100.0), s.false_success_rate, s.median_ms
        );
        }
    }
    Ok(())
}
