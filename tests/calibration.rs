//! Calibration side by side with OpenCV on the same observations (fixtures written by
//! tests/fixtures/calib/make_fixtures.py), and on the real chessboard photos.

use irfuse::calib::{calibrate_camera, calibrate_rig, CalibOptions, Observations};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fixtures/calib").join(name)
}

fn json(name: &str) -> Value {
    serde_json::from_str(&std::fs::read_to_string(fixture(name)).unwrap()).unwrap()
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap()
}

/// Our camera against OpenCV's: RMS within 1 %, parameters within 3 of OpenCV's σ (or a small
/// absolute floor for parameters OpenCV pins down better than our numeric noise).
fn compare_camera(ours: &irfuse::calib::CameraCalibration, cv: &Value, what: &str) {
    let rms_cv = f(&cv["rms_px"]);
    assert!(
        (ours.rms_px - rms_cv).abs() <= 0.01 * rms_cv,
        "{what}: rms {} vs OpenCV {}",
        ours.rms_px,
        rms_cv
    );
    let c = &ours.camera;
    let std = &cv["std"];
    for (name, a, b, s) in [
        ("fx", c.fx, f(&cv["fx"]), f(&std["fx"])),
        ("fy", c.fy, f(&cv["fy"]), f(&std["fy"])),
        ("cx", c.cx, f(&cv["cx"]), f(&std["cx"])),
        ("cy", c.cy, f(&cv["cy"]), f(&std["cy"])),
        ("k1", c.k1, f(&cv["dist"][0]), f(&std["dist"][0])),
        ("k2", c.k2, f(&cv["dist"][1]), f(&std["dist"][1])),
    ] {
        assert!((a - b).abs() <= 3.0 * s + 1e-6, "{what}: {name} {a} vs OpenCV {b} (σ {s})");
    }
}

#[test]
fn synthetic_single_cameras_match_opencv() {
    let obs = Observations::load(&fixture("synthetic_obs.json")).unwrap();
    let cv = json("synthetic_opencv.json");
    for cam in 0..2 {
        let (views, skipped) = obs.mono_views(cam);
        assert!(skipped.is_empty());
        let ours = calibrate_camera("c", &views, obs.image_size(cam), &CalibOptions::default()).unwrap();
        compare_camera(&ours, &cv[format!("cam{cam}")], &format!("synthetic cam{cam}"));
    }
}

#[test]
fn synthetic_rig_matches_opencv_and_truth() {
    let obs = Observations::load(&fixture("synthetic_obs.json")).unwrap();
    let cv = json("synthetic_opencv.json");
    let truth = json("synthetic_truth.json");
    let (views, _) = obs.rig_views(0, 1);
    let rig = calibrate_rig(&views, [obs.image_size(0), obs.image_size(1)], &CalibOptions::default()).unwrap();
    let st = &cv["stereo"];
    let rms_cv = f(&st["rms_px"]);
    assert!((rig.rms_px - rms_cv).abs() <= 0.01 * rms_cv, "rig rms {} vs OpenCV {}", rig.rms_px, rms_cv);
    for i in 0..3 {
        let t_cv = f(&st["T"][i]);
        let t_true = f(&truth["T"][i]);
        assert!((rig.t[i] - t_cv).abs() < 1e-4, "T[{i}] {} vs OpenCV {t_cv}", rig.t[i]);
        assert!((rig.t[i] - t_true).abs() < 5.0 * rig.t_std[i] + 1e-4, "T[{i}] {} vs truth {t_true}", rig.t[i]);
        for j in 0..3 {
            assert!((rig.r[i][j] - f(&st["R"][i][j])).abs() < 1e-4, "R[{i}][{j}]");
        }
    }
    // Gaussian noise σ per coordinate gives a per-point RMS of σ√2 (less a little for the
    // degrees of freedom the fit absorbs).
    let expect = f(&truth["noise_px"]) * std::f64::consts::SQRT_2;
    assert!((rig.rms_px - expect).abs() < 0.1 * expect, "rms {} vs σ√2 = {expect}", rig.rms_px);
    for (cam, ours) in [(0, &rig.rgb), (1, &rig.thermal)] {
        let t = &truth["cameras"][cam];
        assert!((ours.camera.fx - f(&t["fx"])).abs() < 5.0 * ours.std.fx, "cam{cam} fx");
        assert!((ours.camera.cx - f(&t["cx"])).abs() < 5.0 * ours.std.cx, "cam{cam} cx");
        let c_cv = &st[format!("cam{cam}")];
        assert!((ours.camera.fx - f(&c_cv["fx"])).abs() < 0.05, "cam{cam} fx vs OpenCV stereo");
    }
}

#[test]
fn real_photo_corners_match_opencv() {
    // OpenCV's own corners on the left/right photos: the same data gives the same calibration.
    let obs = Observations::load(&fixture("real_obs.json")).unwrap();
    let cv = json("real_opencv.json");
    for (cam, side) in [(0, "left"), (1, "right")] {
        let (views, _) = obs.mono_views(cam);
        let ours = calibrate_camera(side, &views, obs.image_size(cam), &CalibOptions::default()).unwrap();
        compare_camera(&ours, &cv[side], side);
    }
}
