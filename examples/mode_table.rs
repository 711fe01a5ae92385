//! The README's table of fusion metrics per mode: every bundled pair (assets/pairs/*: FLIR files
//! fused with their own visible photo and camera alignment; assets/crossmodal/*: TNO pairs with
//! their construction truth as the prior) fused in each mode on the CPU backend, scored as the
//! fuse report scores them (over the valid area, before any annotation).
//!
//! `cargo run --release --example mode_table` prints the Markdown table.
use irfuse::compose::{FusionMode, GammaMode};
use irfuse::fuse::{fuse_files, FuseJob};
use irfuse::pipeline::{Prior, RegisterOptions};
use irfuse::{BackendChoice, ComposeOptions, Pipeline};
use std::path::{Path, PathBuf};

fn pairs(root: &Path) -> Vec<(String, PathBuf, Option<PathBuf>, Option<Prior>)> {
    let mut out = Vec::new();
    for group in ["pairs", "crossmodal"] {
        let mut dirs: Vec<PathBuf> = std::fs::read_dir(root.join(group))
            .expect("assets folder")
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| p.is_dir())
            .collect();
        dirs.sort();
        for d in dirs {
            let name = d.file_name().unwrap().to_string_lossy().into_owned();
            let thermal = ["thermal.jpg", "thermal.png"]
                .iter()
                .map(|f| d.join(f))
                .find(|p| p.exists())
                .expect("thermal.*");
            let rgb = Some(d.join("rgb.png")).filter(|p| p.exists());
            let prior = std::fs::read_to_string(d.join("truth.json")).ok().map(|t| {
                let v: serde_json::Value = serde_json::from_str(&t).expect("truth.json");
                let rows: [[f64; 3]; 3] =
                    serde_json::from_value(v["homography"].clone()).expect("homography");
                Prior {
                    homography: irfuse::geometry::Homography::from_rows(&rows),
                    source: format!("{name} truth"),
                }
            });
            out.push((name, thermal, rgb, prior));
        }
    }
    out
}

fn main() -> irfuse::Result<()> {
    let root = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/assets"));
    let modes: [(&str, FusionMode, GammaMode); 4] = [
        (
            "weighted, balanced γ",
            FusionMode::Weighted,
            GammaMode::Balanced,
        ),
        ("weighted, paper γ", FusionMode::Weighted, GammaMode::Paper),
        ("edges", FusionMode::Edges, GammaMode::Balanced),
        ("saliency", FusionMode::Saliency, GammaMode::Balanced),
    ];
    let pipeline = Pipeline::new(BackendChoice::Cpu)?;
    println!("| pair | mode | EN | SD | SF | MI | SCD | Qabf | SSIM | metrics ms |");
    println!("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|");
    for (name, thermal, rgb, prior) in pairs(&root) {
        for (label, mode, gamma) in modes {
            let mut register = RegisterOptions::default();
            if let Some(p) = &prior {
                register.prior = Some(p.clone());
                register.fallback_prior = true;
            }
            let job = FuseJob {
                thermal: thermal.clone(),
                rgb: rgb.clone(),
                register,
                compose: ComposeOptions {
                    mode,
                    gamma,
                    ..Default::default()
                },
                calib: None,
                no_fallback: false,
                options_json: serde_json::Value::Null,
                thermal_options: irfuse::io::thermal::ThermalOptions::from_env(),
                distance: None,
            };
            let (_, fused) = fuse_files(&pipeline, &job)?;
            let r = &fused.report;
            let Some(m) = &r.metrics else {
                println!(
                    "| {name} | {label} | registration {} | | | | | | | |",
                    r.registration
                );
                continue;
            };
            let v = &m.values;
            println!(
                "| {name} | {label} | {:.3} | {:.2} | {:.2} | {:.3} | {:.3} | {:.3} | {:.3} | {:.0} |",
                v.en, v.sd, v.sf, v.mi, v.scd, v.qabf, v.ssim, r.timings_ms.metrics
            );
        }
    }
    Ok(())
}
