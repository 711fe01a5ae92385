//! The composite options on the command line: fusion modes, span, isotherm, legend and the
//! metrics block of the report, on the bundled pairs (a FLIR file fused with its own visible
//! photo, a TNO pair with its construction truth as the prior).
use crate::common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

const MUG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/assets/pairs/flir_mug/thermal.jpg"
);
const HOUSE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/crossmodal/tno_house");

fn run(args: &[&str]) -> Output {
    Command::new(common::bin())
        .args(args)
        .output()
        .expect("run irfuse")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// `fuse` on the mug with `extra` options; returns (composite path, report).
fn fuse_mug(dir: &Path, name: &str, extra: &[&str]) -> (PathBuf, serde_json::Value) {
    let out = dir.join(format!("{name}.png"));
    let rep = dir.join(format!("{name}.json"));
    let mut args = vec![
        "fuse",
        "--thermal",
        MUG,
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "--backend",
        "cpu",
    ];
    args.extend_from_slice(extra);
    let o = run(&args);
    assert!(o.status.success(), "{extra:?}: {}", stderr(&o));
    let r = serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
    (out, r)
}

fn rgb_of(path: &Path) -> image::RgbImage {
    image::open(path).unwrap().into_rgb8()
}

#[test]
fn every_composite_reports_its_metrics_span_and_mode() {
    let dir = tempfile::tempdir().unwrap();
    let (_, r) = fuse_mug(dir.path(), "w", &[]);
    let m = &r["metrics"];
    for k in ["en", "sd", "sf", "mi", "scd", "qabf", "ssim"] {
        let v = m[k].as_f64().unwrap_or_else(|| panic!("metrics.{k}: {m}"));
        assert!(v.is_finite(), "{k} = {v}");
    }
    // Bounds the definitions give: EN ≤ 8 bits, SSIM a sum of two terms ≤ 1, Qabf < 1.
    assert!(m["en"].as_f64().unwrap() > 0.0 && m["en"].as_f64().unwrap() <= 8.0);
    assert!(m["ssim"].as_f64().unwrap() <= 2.0 && m["qabf"].as_f64().unwrap() < 1.0);
    // Scored over the valid area at full resolution (480×640 is under --metrics-max-side).
    assert_eq!(m["size"], serde_json::json!([480, 640]));
    let valid = r["overlay"]["valid_fraction"].as_f64().unwrap() * 480.0 * 640.0;
    let px = m["pixels"].as_f64().unwrap();
    assert!((px - valid).abs() < 1.0, "{px} scored of {valid} valid");
    assert!(r["timings_ms"]["metrics"].as_f64().unwrap() > 0.0);
    assert_eq!(r["fusion"]["mode"], "weighted");
    assert_eq!(r["fusion"]["warp"], "backend");
    assert_eq!(r["span"]["rule"], "p1:99");
    assert_eq!(r["span"]["unit"], "celsius");
    // The auto span lies within the frame's temperatures.
    let (lo, hi) = (
        r["span"]["lo"].as_f64().unwrap(),
        r["span"]["hi"].as_f64().unwrap(),
    );
    let t = &r["temperature"];
    assert!(lo > t["min_c"].as_f64().unwrap() && hi < t["max_c"].as_f64().unwrap());
    assert!(r["isotherm"].is_null() && r["legend"].is_null());

    let (_, r) = fuse_mug(dir.path(), "n", &["--no-metrics"]);
    assert!(r["metrics"].is_null());
    assert_eq!(r["timings_ms"]["metrics"], 0.0);
    // A reduced scoring resolution halves until the longer side fits.
    let (_, r) = fuse_mug(dir.path(), "h", &["--metrics-max-side", "400"]);
    assert_eq!(r["metrics"]["size"], serde_json::json!([240, 320]));
}

#[test]
fn isotherm_marks_the_hot_pixels_and_counts_them() {
    let dir = tempfile::tempdir().unwrap();
    let (out, r) = fuse_mug(
        dir.path(),
        "iso",
        &["--isotherm", "45", "--isotherm-color", "#ff00ff"],
    );
    let iso = &r["isotherm"];
    assert_eq!(iso["rule"], "above:45");
    assert_eq!(iso["unit"], "celsius");
    assert_eq!(iso["color"], "#ff00ff");
    let (n, valid) = (
        iso["pixels"].as_u64().unwrap(),
        iso["valid_pixels"].as_u64().unwrap(),
    );
    assert!(n > 1000 && n < valid, "{n} of {valid}");
    assert!((iso["fraction_of_valid"].as_f64().unwrap() - n as f64 / valid as f64).abs() < 1e-12);
    // Exactly those pixels carry the colour.
    let img = rgb_of(&out);
    let painted = img.pixels().filter(|p| p.0 == [255, 0, 255]).count() as u64;
    assert_eq!(painted, n);
    // Independent check: the share of thermal pixels at or above 45 °C. The camera alignment
    // puts the whole thermal frame inside the visible photo, so the shares agree up to the
    // resampling of the boundary.
    let th = irfuse::io::thermal::load_thermal_input(Path::new(MUG)).unwrap();
    let t = th.celsius.unwrap();
    let hot = t.data.iter().filter(|&&v| v >= 45.0).count() as f64 / t.data.len() as f64;
    let share = n as f64 / valid as f64;
    assert!((share - hot).abs() < 0.01, "{share} vs {hot}");
    // Below and between give complementary and nested sets.
    let (_, below) = fuse_mug(dir.path(), "b", &["--isotherm", "below:45"]);
    let (_, band) = fuse_mug(dir.path(), "m", &["--isotherm", "40:50"]);
    let nb = below["isotherm"]["pixels"].as_u64().unwrap();
    assert!(
        nb + n >= valid && nb + n <= valid + valid / 100,
        "{nb} + {n} vs {valid}"
    );
    assert!(band["isotherm"]["pixels"].as_u64().unwrap() < nb.max(n));
    // Negative temperatures are values, not options.
    let (_, r) = fuse_mug(dir.path(), "neg", &["--isotherm", "-10:0"]);
    assert_eq!(r["isotherm"]["pixels"], 0);
}

#[test]
fn fixed_span_and_legend() {
    let dir = tempfile::tempdir().unwrap();
    let (plain, _) = fuse_mug(dir.path(), "p", &["--span", "20:70"]);
    let (out, r) = fuse_mug(dir.path(), "l", &["--span", "20:70", "--legend"]);
    assert_eq!(r["span"]["rule"], "20:70");
    assert_eq!(
        (r["span"]["lo"].as_f64(), r["span"]["hi"].as_f64()),
        (Some(20.0), Some(70.0))
    );
    // The mug's frame spans 25.9–62.3 °C: nothing below 20, nothing above 70.
    assert_eq!(r["span"]["below_fraction"], 0.0);
    assert_eq!(r["span"]["above_fraction"], 0.0);
    let lg = &r["legend"];
    let labels: Vec<&str> = lg["labels"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(labels.first(), Some(&"20°C"));
    assert_eq!(labels.last(), Some(&"70°C"));
    // The legend changes only its box; the rest of the composite is the plain one.
    let (a, b) = (rgb_of(&plain), rgb_of(&out));
    let (x0, y0) = (
        lg["x"].as_u64().unwrap() as u32,
        lg["y"].as_u64().unwrap() as u32,
    );
    let (x1, y1) = (
        x0 + lg["width"].as_u64().unwrap() as u32,
        y0 + lg["height"].as_u64().unwrap() as u32,
    );
    let mut inside_changed = 0;
    for (x, y, p) in b.enumerate_pixels() {
        let inside = x >= x0 && x < x1 && y >= y0 && y < y1;
        if inside {
            inside_changed += (p != a.get_pixel(x, y)) as usize;
        } else {
            assert_eq!(p, a.get_pixel(x, y), "({x},{y}) outside the legend");
        }
    }
    assert!(inside_changed > (x1 - x0) as usize * (y1 - y0) as usize / 2);
    // Spans below 0 °C are values, not options.
    let (_, r) = fuse_mug(dir.path(), "neg", &["--span", "-20:80"]);
    assert_eq!(r["span"]["lo"], -20.0);
    // A fixed span changes the colours: the default percentile span is narrower.
    let (auto, _) = fuse_mug(dir.path(), "a", &[]);
    assert_ne!(rgb_of(&auto), a);
}

#[test]
fn modes_keep_rgb_outside_the_thermal_field_and_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let visible = irfuse::io::thermal::load_thermal_input(Path::new(MUG))
        .unwrap()
        .visible
        .unwrap();
    let mut metrics = Vec::new();
    for mode in ["weighted", "edges", "saliency"] {
        let (out, r) = fuse_mug(dir.path(), mode, &["--mode", mode]);
        assert_eq!(r["fusion"]["mode"], mode);
        let img = rgb_of(&out);
        // The thermal field covers the centre only: the corners are the visible photo.
        for (x, y) in [(2, 2), (477, 3), (4, 636), (470, 630)] {
            assert_eq!(
                img.get_pixel(x, y).0,
                visible.get(x as usize, y as usize),
                "{mode}"
            );
        }
        metrics.push(r["metrics"].clone());
        if mode != "weighted" {
            assert_eq!(r["fusion"]["warp"], "cpu");
            let (again, _) = fuse_mug(dir.path(), &format!("{mode}2"), &["--mode", mode]);
            assert_eq!(rgb_of(&again), img, "{mode} is deterministic");
        }
    }
    // The modes produce different composites, so different scores.
    assert_ne!(metrics[0], metrics[1]);
    assert_ne!(metrics[1], metrics[2]);
    // Edge strength 0: the colourised thermal alone inside the field; more strength, more
    // visible detail (spatial frequency).
    let (_, r0) = fuse_mug(
        dir.path(),
        "e0",
        &["--mode", "edges", "--edge-strength", "0"],
    );
    let (_, r2) = fuse_mug(
        dir.path(),
        "e2",
        &["--mode", "edges", "--edge-strength", "2"],
    );
    assert_eq!(r0["fusion"]["edge_strength"], 0.0);
    assert!(r2["metrics"]["sf"].as_f64() > r0["metrics"]["sf"].as_f64());
}

#[test]
fn frames_without_temperatures_use_gray_levels() {
    let dir = tempfile::tempdir().unwrap();
    let (out, rep) = (dir.path().join("c.png"), dir.path().join("r.json"));
    let o = run(&[
        "fuse",
        "--thermal",
        &format!("{HOUSE}/thermal.png"),
        "--rgb",
        &format!("{HOUSE}/rgb.png"),
        "--prior",
        &format!("{HOUSE}/truth.json"),
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "--backend",
        "cpu",
        "--mode",
        "saliency",
        "--isotherm",
        "200",
        "--legend",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
    assert_eq!(r["span"]["unit"], "gray");
    assert_eq!(r["isotherm"]["unit"], "gray");
    assert!(r["isotherm"]["pixels"].as_u64().unwrap() > 0);
    assert!(r["fusion"]["notes"][0]
        .as_str()
        .unwrap()
        .contains("gray levels"));
    let w = r["fusion"]["mean_thermal_weight"].as_f64().unwrap();
    assert!(w > 0.0 && w < 1.0);
    for l in r["legend"]["labels"].as_array().unwrap() {
        assert!(!l.as_str().unwrap().contains('C'), "{l}");
    }
    assert!(r["temperature"].is_null());
}

#[test]
fn bad_composite_options_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.png");
    let o = out.to_str().unwrap();
    for (args, needle) in [
        (vec!["--isotherm", "abc"], "invalid isotherm"),
        (vec!["--isotherm", "60:40"], "LO must be below HI"),
        (vec!["--span", "5:1"], "MIN must be below MAX"),
        (vec!["--span", "p10:200"], "percentiles"),
        (vec!["--mode", "blend"], "unknown fusion mode"),
        (vec!["--isotherm-color", "purple"], "invalid colour"),
        (vec!["--edge-strength", "2"], "applies to --mode edges only"),
        (
            vec!["--mode", "edges", "--edge-strength=-1"],
            "within 0..=16",
        ),
        (
            vec!["--mode", "saliency", "--alpha", "0.4"],
            "--mode weighted only",
        ),
    ] {
        let mut a = vec!["fuse", "--thermal", MUG, "-o", o, "--backend", "cpu"];
        a.extend(&args);
        let r = run(&a);
        assert_eq!(r.status.code(), Some(2), "{args:?}: {}", stderr(&r));
        assert!(stderr(&r).contains(needle), "{args:?}: {}", stderr(&r));
        assert!(!out.exists(), "{args:?} wrote a composite");
    }
}
