//! The command line as a user meets it: exit codes, error messages, outputs, help.
use crate::common;

use std::path::Path;
use std::process::{Command, Output};

fn run(args: &[&str]) -> Output {
    Command::new(common::bin())
        .args(args)
        .output()
        .expect("run irfuse")
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// A synthetic pair (a real photo and a moved copy) written into `dir`.
fn make_pair(dir: &Path) -> (String, String) {
    let set = irfuse::eval::write_synth_set(
        &common::photos()[..1],
        dir,
        1,
        &irfuse::eval::SynthOptions::default(),
    )
    .unwrap();
    let p = &set.pairs[0];
    (
        dir.join(&p.src).display().to_string(),
        dir.join(&p.dst).display().to_string(),
    )
}

#[test]
fn help_for_every_command() {
    for cmd in ["fuse", "register", "demo", "eval-register", "synth-pairs"] {
        let o = run(&[cmd, "--help"]);
        assert!(o.status.success(), "{cmd} --help");
        assert!(
            String::from_utf8_lossy(&o.stdout).contains("Usage"),
            "{cmd}"
        );
    }
    assert!(run(&["--help"]).status.success());
}

#[test]
fn fuse_writes_composite_and_report() {
    let dir = tempfile::tempdir().unwrap();
    let (thermal, rgb) = make_pair(dir.path());
    let out = dir.path().join("c.png");
    let rep = dir.path().join("r.json");
    let marks = dir.path().join("m.png");
    let o = run(&[
        "fuse",
        "--rgb",
        &rgb,
        "--thermal",
        &thermal,
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "--matches",
        marks.to_str().unwrap(),
        "--backend",
        "cpu",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let composite = image::open(&out).unwrap();
    let rgb_img = image::open(&rgb).unwrap();
    assert_eq!(
        (composite.width(), composite.height()),
        (rgb_img.width(), rgb_img.height())
    );
    assert!(image::open(&marks).unwrap().width() > rgb_img.width());
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
    assert_eq!(r["registration"], "features");
    for key in [
        "homography",
        "keypoints",
        "matches",
        "inliers",
        "reprojection_error_px",
        "overlay",
        "backend",
        "timings_ms",
    ] {
        assert!(!r[key].is_null(), "report lacks {key}");
    }
    assert_eq!(r["homography"][2][2], 1.0);
    assert_eq!(r["backend"]["kind"], "cpu");
    let a = r["overlay"]["alpha"].as_f64().unwrap();
    let b = r["overlay"]["beta"].as_f64().unwrap();
    assert!((a + b - 1.0).abs() < 1e-9 && a > 0.0 && b > 0.0);
    assert!(
        r["timings_ms"]["gpu"].is_null(),
        "the CPU backend has no device timers"
    );
    for t in [
        "decode",
        "detect",
        "describe",
        "match",
        "homography",
        "warp_blend",
        "total",
    ] {
        assert!(r["timings_ms"][t].as_f64().unwrap() >= 0.0, "timing {t}");
    }
    // No temporary files are left next to the outputs.
    let names: Vec<String> = std::fs::read_dir(dir.path())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
}

#[test]
fn register_writes_report_and_fails_on_unrelated_images() {
    let dir = tempfile::tempdir().unwrap();
    let (src, dst) = make_pair(dir.path());
    let rep = dir.path().join("r.json");
    let o = run(&["register", &src, &dst, "--report", rep.to_str().unwrap()]);
    assert!(o.status.success(), "{}", stderr(&o));
    let photos = common::photos();
    let (a, b) = (photos[1].to_str().unwrap(), photos[4].to_str().unwrap());
    let o = run(&["register", a, b, "--report", rep.to_str().unwrap()]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(stderr(&o).contains("registration failed"));
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
    assert_eq!(r["registration"], "failed");
    assert!(r["registration_note"].as_str().unwrap().len() > 5);
}

#[test]
fn missing_file_is_a_usage_error_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("c.png");
    let o = run(&[
        "fuse",
        "--rgb",
        "/nonexistent/rgb.png",
        "--thermal",
        "/nonexistent/t.png",
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2));
    assert!(stderr(&o).contains("/nonexistent/"), "{}", stderr(&o));
    assert!(!out.exists());
}

#[test]
fn corrupt_truncated_and_zero_size_images_are_rejected() {
    let dir = tempfile::tempdir().unwrap();
    let (thermal, rgb) = make_pair(dir.path());
    let bytes = std::fs::read(&rgb).unwrap();
    let truncated = dir.path().join("trunc.png");
    std::fs::write(&truncated, &bytes[..bytes.len() / 3]).unwrap();
    let garbage = dir.path().join("garbage.jpg");
    std::fs::write(&garbage, b"this is not an image at all").unwrap();
    // A PNG signature and an IHDR chunk that declares a 0×0 image.
    let mut zero = b"\x89PNG\r\n\x1a\n\x00\x00\x00\x0dIHDR\x00\x00\x00\x00\x00\x00\x00\x00\x08\x02\x00\x00\x00".to_vec();
    zero.extend_from_slice(&[0, 0, 0, 0]);
    let zero_path = dir.path().join("zero.png");
    std::fs::write(&zero_path, &zero).unwrap();
    let empty = dir.path().join("empty.png");
    std::fs::write(&empty, b"").unwrap();
    for bad in [&truncated, &garbage, &zero_path, &empty] {
        let out = dir.path().join("c.png");
        let o = run(&[
            "fuse",
            "--rgb",
            bad.to_str().unwrap(),
            "--thermal",
            &thermal,
            "-o",
            out.to_str().unwrap(),
        ]);
        assert_eq!(
            o.status.code(),
            Some(2),
            "{}: {}",
            bad.display(),
            stderr(&o)
        );
        assert!(
            stderr(&o).contains(bad.file_name().unwrap().to_str().unwrap()),
            "{}",
            stderr(&o)
        );
        assert!(!stderr(&o).contains("panicked"));
        assert!(!out.exists());
    }
}

#[test]
fn uniform_image_fails_with_exit_1() {
    let dir = tempfile::tempdir().unwrap();
    let (_, rgb) = make_pair(dir.path());
    let flat = dir.path().join("flat.png");
    image::GrayImage::from_pixel(320, 256, image::Luma([90]))
        .save(&flat)
        .unwrap();
    let out = dir.path().join("c.png");
    let o = run(&[
        "fuse",
        "--rgb",
        &rgb,
        "--thermal",
        flat.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(1), "{}", stderr(&o));
    assert!(
        !out.exists(),
        "no composite may be written for a failed registration"
    );
}

#[test]
fn outputs_never_overwrite_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let (thermal, rgb) = make_pair(dir.path());
    let before = std::fs::read(&rgb).unwrap();
    let o = run(&["fuse", "--rgb", &rgb, "--thermal", &thermal, "-o", &rgb]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
    assert_eq!(std::fs::read(&rgb).unwrap(), before);
}

#[test]
fn bad_options_are_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let (thermal, rgb) = make_pair(dir.path());
    let out = dir.path().join("c.png");
    let o = run(&[
        "fuse",
        "--rgb",
        &rgb,
        "--thermal",
        &thermal,
        "-o",
        out.to_str().unwrap(),
        "--alpha",
        "1.5",
    ]);
    assert_eq!(o.status.code(), Some(2));
    // The library names the option `alpha`; the CLI spells it as its flag.
    assert!(
        stderr(&o).contains("invalid input: --alpha 1.5 must be within 0..=1"),
        "{}",
        stderr(&o)
    );
    let o = run(&[
        "fuse",
        "--rgb",
        &rgb,
        "--thermal",
        &thermal,
        "-o",
        out.to_str().unwrap(),
        "--rule",
        "fast99",
    ]);
    assert_eq!(o.status.code(), Some(2));
    let o = run(&[
        "fuse",
        "--rgb",
        &rgb,
        "--thermal",
        &thermal,
        "-o",
        dir.path().join("c.bmpx").to_str().unwrap(),
    ]);
    assert_eq!(o.status.code(), Some(2), "{}", stderr(&o));
}

#[test]
fn eval_register_scores_a_truth_set() {
    let dir = tempfile::tempdir().unwrap();
    let photos = common::photos();
    let args: Vec<String> = photos[..2]
        .iter()
        .map(|p| p.display().to_string())
        .collect();
    let o = run(&[
        "synth-pairs",
        &args[0],
        &args[1],
        "--out",
        dir.path().to_str().unwrap(),
        "--count",
        "3",
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let json = dir.path().join("scores.json");
    let o = run(&[
        "eval-register",
        dir.path().join("TRUTH.json").to_str().unwrap(),
        "--json",
        json.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", stderr(&o));
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(stdout.contains("correct@3px"), "{stdout}");
    let s: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(s["pairs"], 3);
    assert!(s["correct_at_3"].as_f64().unwrap() >= 2.0 / 3.0, "{s}");
    let o = run(&[
        "eval-register",
        dir.path().join("TRUTH.json").to_str().unwrap(),
        "--unit",
        "src",
    ]);
    assert!(o.status.success());
    assert!(String::from_utf8_lossy(&o.stdout).contains("Src"));
}

/// The README's first command: every bundled pair fuses, and the two cross-modal ones are
/// registered by the dense path near their truth (under the false-success bound of 6 thermal px:
/// tno_street, built from TNO pair 12 at a 1.5× shrink, sits 3.9 thermal px = 5.8 visible px from
/// it, which is where the dense optimum of pair 12 sits from its NMI truth on every draw of the
/// test set too, 3.8–5.3 visible px; docs/CROSSMODAL.md).
#[test]
fn demo_fuses_every_bundled_pair() {
    let dir = tempfile::tempdir().unwrap();
    let o = run(&[
        "demo",
        "--out",
        dir.path().to_str().unwrap(),
        "--backend",
        "cpu",
    ]);
    let out = String::from_utf8_lossy(&o.stdout).to_string();
    assert!(o.status.success(), "{out}\n{}", stderr(&o));
    assert!(out.contains("demo: 4 of 4 pairs fused"), "{out}");
    for name in ["tno_house", "tno_street"] {
        let line = out
            .lines()
            .find(|l| l.starts_with(&format!("{name}: wrote")))
            .unwrap_or_else(|| panic!("no line for {name}:\n{out}"));
        let px: f64 = line
            .split('(')
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no distance in {line:?}"));
        assert!(px < 6.0, "{line}");
        let report: serde_json::Value = serde_json::from_slice(
            &std::fs::read(dir.path().join(name).join("report.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(report["registration"], "dense", "{name}: {report}");
        assert!(dir.path().join(name).join("composite.png").exists());
    }
}

/// The metrics are computed for the report only: without `--report` they are skipped, and the
/// composite is byte for byte the one written with a report (whose metrics are there).
#[test]
fn fuse_without_a_report_writes_the_same_composite() {
    let dir = tempfile::tempdir().unwrap();
    let (thermal, rgb) = make_pair(dir.path());
    let (a, b) = (dir.path().join("a.jpg"), dir.path().join("b.jpg"));
    let rep = dir.path().join("r.json");
    let base = [
        "fuse",
        "--rgb",
        &rgb,
        "--thermal",
        &thermal,
        "--backend",
        "cpu",
    ];
    let o = run(&[&base[..], &["-o", a.to_str().unwrap()]].concat());
    assert!(o.status.success(), "{}", stderr(&o));
    let with_report = [
        &base[..],
        &["-o", b.to_str().unwrap(), "--report", rep.to_str().unwrap()],
    ]
    .concat();
    let o = run(&with_report);
    assert!(o.status.success(), "{}", stderr(&o));
    assert_eq!(std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    let r: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&rep).unwrap()).unwrap();
    assert!(r["metrics"]["ssim"].as_f64().is_some(), "{}", r["metrics"]);
}
