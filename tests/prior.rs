//! The registration prior: where features fail across modalities, the camera's own alignment
//! (FLIR metadata) or a rig calibration still registers the frames, and the report says so.
use crate::common;

use std::process::Command;

fn fuse(args: &[&str]) -> (Option<i32>, String) {
    let o = Command::new(common::bin())
        .arg("fuse")
        .args(args)
        .output()
        .unwrap();
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

fn report(path: &std::path::Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap()
}

#[test]
fn flir_metadata_registers_where_features_fail() {
    let dir = tempfile::tempdir().unwrap();
    let flir = common::shared_data("flir/nda_flir_example.jpg");
    let (out, rep) = (dir.path().join("c.png"), dir.path().join("r.json"));
    let (code, err) = fuse(&[
        "--thermal",
        flir.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "--fallback",
        "none",
    ]);
    assert_eq!(
        code,
        Some(1),
        "features alone must fail on this pair: {err}"
    );
    assert_eq!(report(&rep)["registration"], "failed");
    assert!(!out.exists());
    let (code, err) = fuse(&[
        "--thermal",
        flir.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
    ]);
    assert_eq!(code, Some(0), "{err}");
    let r = report(&rep);
    assert_eq!(r["registration"], "prior");
    assert!(r["registration_note"]
        .as_str()
        .unwrap()
        .contains("camera alignment"));
    // The camera's rule for the mug: scale 480 / (1.404 · 240), offsets +14, −14.
    let s = 480.0 / (1.404 * 240.0);
    assert!(
        (r["homography"][0][0].as_f64().unwrap() - s).abs() < 1e-3,
        "{}",
        r["homography"]
    );
    assert_eq!(r["inputs"]["src_kind"], "flir");
    let t = &r["temperature"];
    assert!(
        t["max_c"].as_f64().unwrap() > 50.0 && t["min_c"].as_f64().unwrap() < 30.0,
        "{t}"
    );
    let composite = image::open(&out).unwrap();
    assert_eq!((composite.width(), composite.height()), (480, 640));
}

#[test]
fn rig_calibration_prior_registers_an_inverted_contrast_pair() {
    let dir = tempfile::tempdir().unwrap();
    let (left, right) = (dir.path().join("rgb"), dir.path().join("thermal"));
    std::fs::create_dir_all(&left).unwrap();
    std::fs::create_dir_all(&right).unwrap();
    for i in ["01", "02", "03", "04", "05", "06", "07", "08", "09"] {
        std::fs::copy(
            common::shared_data(&format!("opencv/left{i}.jpg")),
            left.join(format!("{i}.jpg")),
        )
        .unwrap();
        std::fs::copy(
            common::shared_data(&format!("opencv/right{i}.jpg")),
            right.join(format!("{i}.jpg")),
        )
        .unwrap();
    }
    let rig = dir.path().join("rig.json");
    let o = Command::new(common::bin())
        .args([
            "calibrate",
            "--rgb",
            left.to_str().unwrap(),
            "--thermal",
            right.to_str().unwrap(),
            "--board",
            "9x6",
            "--square",
            "0.025",
            "-o",
            rig.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // A "thermal" view with inverted contrast: descriptors no longer match, the geometry is the same.
    let mut th = image::open(right.join("01.jpg")).unwrap().to_luma8();
    image::imageops::invert(&mut th);
    let th_path = dir.path().join("thermal_inverted.png");
    th.save(&th_path).unwrap();
    let rgb = left.join("01.jpg");
    let (out, rep) = (dir.path().join("c.png"), dir.path().join("r.json"));
    let base = [
        "--rgb",
        rgb.to_str().unwrap(),
        "--thermal",
        th_path.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
    ];
    let (code, err) = fuse(&base);
    assert_eq!(
        code,
        Some(1),
        "features alone must fail on inverted contrast: {err}"
    );
    let mut with_rig = base.to_vec();
    with_rig.extend(["--calib", rig.to_str().unwrap(), "--distance", "0.5"]);
    let (code, err) = fuse(&with_rig);
    assert_eq!(code, Some(0), "{err}");
    let r = report(&rep);
    // Guided matching near the predicted positions recovers enough matches; if it did not, the
    // prior itself would be used. Either way the report names the path.
    let path = r["registration"].as_str().unwrap().to_string();
    assert!(path == "features+prior" || path == "prior", "{path}");
    assert!(r["registration_note"]
        .as_str()
        .unwrap()
        .contains("calibration"));
    let h = &r["homography"];
    // Left and right views of the rig differ mostly by a horizontal shift.
    assert!((h[0][0].as_f64().unwrap() - 1.0).abs() < 0.2, "{h}");
}
