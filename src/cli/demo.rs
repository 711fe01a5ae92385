//! `irfuse demo`: `fuse` on the bundled sample pairs, each measured against its truth.
use super::args::*;
use super::fuse::fuse;
use irfuse::eval::{self};
use irfuse::geometry::Homography;
use irfuse::{Error, Result};
use std::path::{Path, PathBuf};

fn find_with_stem(dir: &Path, stem: &str) -> Option<PathBuf> {
    let mut found: Vec<PathBuf> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.file_stem().and_then(|s| s.to_str()) == Some(stem))
        .collect();
    found.sort();
    found.into_iter().next()
}

fn pair_dirs(dir: &Path) -> Result<Vec<PathBuf>> {
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.is_dir())
        .collect();
    dirs.sort();
    Ok(dirs)
}

/// `pair.json` of a demo pair: what the cameras' data sheets give (the scale ratio).
#[derive(serde::Deserialize)]
struct DemoPair {
    scale_hint: Option<f64>,
}

/// The thermal-px distance of the written report's homography from `truth.json`, when the
/// pair has one.
fn demo_truth_error(dir: &Path, report: &Path) -> Option<f64> {
    let read = |p: &Path| -> Option<serde_json::Value> {
        serde_json::from_slice(&std::fs::read(p).ok()?).ok()
    };
    let get = |v: &serde_json::Value, key: &str| v.get(key).cloned();
    let truth: [[f64; 3]; 3] =
        serde_json::from_value(get(&read(&dir.join("truth.json"))?, "homography")?).ok()?;
    let r = read(report)?;
    let got: [[f64; 3]; 3] = serde_json::from_value(get(&r, "homography")?).ok()?;
    let size: (usize, usize) =
        serde_json::from_value(r.get("inputs")?.get("src_size")?.clone()).ok()?;
    Some(Homography::from_rows(&got).corner_error(
        &Homography::from_rows(&truth),
        size,
        eval::ErrorUnit::Src,
    ))
}

pub(super) fn demo(a: &DemoArgs) -> Result<i32> {
    let mut dirs = pair_dirs(&a.assets)?;
    if !a.no_crossmodal && a.crossmodal.is_dir() {
        dirs.extend(pair_dirs(&a.crossmodal)?);
    }
    if dirs.is_empty() {
        return Err(Error::InvalidInput(format!(
            "{}: no sample pairs",
            a.assets.display()
        )));
    }
    let mut failures = 0;
    for d in &dirs {
        let name = d
            .file_name()
            .and_then(|s| s.to_str())
            .unwrap_or("pair")
            .to_string();
        let Some(thermal) = find_with_stem(d, "thermal") else {
            eprintln!("irfuse demo: {}: missing thermal.*, skipped", d.display());
            failures += 1;
            continue;
        };
        let rgb = find_with_stem(d, "rgb");
        let prior = d.join("prior.json");
        let out_dir = a.out.join(&name);
        let mut method = default_method();
        if prior.exists() {
            method.prior = Some(prior);
            method.fallback = Some(Fallback::Prior);
        }
        let pair_file = d.join("pair.json");
        if pair_file.exists() {
            let bytes = std::fs::read(&pair_file).map_err(|e| Error::io(&pair_file, e))?;
            let p: DemoPair = serde_json::from_slice(&bytes)
                .map_err(|e| Error::InvalidInput(format!("{}: {e}", pair_file.display())))?;
            method.scale_hint = p.scale_hint;
        }
        let report = out_dir.join("report.json");
        let args = FuseArgs {
            rgb,
            thermal,
            output: out_dir.join("composite.png"),
            report: Some(report.clone()),
            matches: Some(out_dir.join("matches.png")),
            backend: a.backend,
            method,
            compose: default_compose(),
            thermal_args: ThermalArgs::default(),
        };
        match fuse(&args) {
            Ok(_) => match demo_truth_error(d, &report) {
                Some(e) => println!(
                    "{name}: wrote {} ({e:.2} thermal px from the true homography)",
                    out_dir.display()
                ),
                None => println!("{name}: wrote {}", out_dir.display()),
            },
            Err(e) => {
                failures += 1;
                println!("{name}: {e} (report in {})", out_dir.display());
            }
        }
    }
    println!(
        "demo: {} of {} pairs fused into {}",
        dirs.len() - failures,
        dirs.len(),
        a.out.display()
    );
    Ok(if failures == 0 { 0 } else { 1 })
}

/// The `fuse` defaults of the composite options, as the command line would give them.
fn default_compose() -> ComposeArgs {
    use clap::Parser;
    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        c: ComposeArgs,
    }
    Wrap::parse_from(["irfuse"]).c
}

fn default_method() -> MethodArgs {
    use clap::Parser;
    #[derive(Parser)]
    struct Wrap {
        #[command(flatten)]
        m: MethodArgs,
    }
    Wrap::parse_from(["irfuse"]).m
}
