//! Calibration side by side with OpenCV on the same observations (fixtures written by
//! tests/fixtures/calib/make_fixtures.py), and on the real chessboard photos.

use irfuse::calib::{calibrate_camera, calibrate_rig, CalibOptions, Observations};
use serde_json::Value;
use std::path::{Path, PathBuf};

fn fixture(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/calib")
        .join(name)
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
    eprintln!(
        "{what}: ours rms {:.5} fx {:.3} fy {:.3} cx {:.3} cy {:.3} k1 {:.5} ({:?}, {} it, {:.1} ms) | OpenCV rms {:.5} fx {:.3} fy {:.3} cx {:.3} cy {:.3} k1 {:.5}",
        ours.rms_px, ours.camera.fx, ours.camera.fy, ours.camera.cx, ours.camera.cy, ours.camera.k1,
        ours.solver.termination, ours.solver.iterations, ours.solver.time_ms,
        rms_cv, f(&cv["fx"]), f(&cv["fy"]), f(&cv["cx"]), f(&cv["cy"]), f(&cv["dist"][0])
    );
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
        assert!(
            (a - b).abs() <= 3.0 * s + 1e-6,
            "{what}: {name} {a} vs OpenCV {b} (σ {s})"
        );
    }
}

#[test]
fn synthetic_single_cameras_match_opencv() {
    let obs = Observations::load(&fixture("synthetic_obs.json")).unwrap();
    let cv = json("synthetic_opencv.json");
    for cam in 0..2 {
        let (views, skipped) = obs.mono_views(cam);
        assert!(skipped.is_empty());
        let ours =
            calibrate_camera("c", &views, obs.image_size(cam), &CalibOptions::default()).unwrap();
        compare_camera(
            &ours,
            &cv[format!("cam{cam}")],
            &format!("synthetic cam{cam}"),
        );
    }
}

#[test]
fn synthetic_rig_matches_opencv_and_truth() {
    let obs = Observations::load(&fixture("synthetic_obs.json")).unwrap();
    let cv = json("synthetic_opencv.json");
    let truth = json("synthetic_truth.json");
    let (views, _) = obs.rig_views(0, 1);
    let rig = calibrate_rig(
        &views,
        [obs.image_size(0), obs.image_size(1)],
        &CalibOptions::default(),
    )
    .unwrap();
    let st = &cv["stereo"];
    let rms_cv = f(&st["rms_px"]);
    eprintln!(
        "synthetic rig: ours rms {:.5} T {:?} ({:.1} ms) | OpenCV rms {:.5} T {} | truth T {}",
        rig.rms_px, rig.t, rig.solver.time_ms, rms_cv, st["T"], truth["T"]
    );
    assert!(
        (rig.rms_px - rms_cv).abs() <= 0.01 * rms_cv,
        "rig rms {} vs OpenCV {}",
        rig.rms_px,
        rms_cv
    );
    for i in 0..3 {
        let t_cv = f(&st["T"][i]);
        let t_true = f(&truth["T"][i]);
        assert!(
            (rig.t[i] - t_cv).abs() < 1e-4,
            "T[{i}] {} vs OpenCV {t_cv}",
            rig.t[i]
        );
        assert!(
            (rig.t[i] - t_true).abs() < 5.0 * rig.t_std[i] + 1e-4,
            "T[{i}] {} vs truth {t_true}",
            rig.t[i]
        );
        for j in 0..3 {
            assert!(
                (rig.r[i][j] - f(&st["R"][i][j])).abs() < 1e-4,
                "R[{i}][{j}]"
            );
        }
    }
    // Gaussian noise σ per coordinate gives a per-point RMS of σ√2 (less a little for the
    // degrees of freedom the fit absorbs).
    let expect = f(&truth["noise_px"]) * std::f64::consts::SQRT_2;
    assert!(
        (rig.rms_px - expect).abs() < 0.1 * expect,
        "rms {} vs σ√2 = {expect}",
        rig.rms_px
    );
    for (cam, ours) in [(0, &rig.rgb), (1, &rig.thermal)] {
        let t = &truth["cameras"][cam];
        assert!(
            (ours.camera.fx - f(&t["fx"])).abs() < 5.0 * ours.std.fx,
            "cam{cam} fx"
        );
        assert!(
            (ours.camera.cx - f(&t["cx"])).abs() < 5.0 * ours.std.cx,
            "cam{cam} cx"
        );
        let c_cv = &st[format!("cam{cam}")];
        assert!(
            (ours.camera.fx - f(&c_cv["fx"])).abs() < 0.05,
            "cam{cam} fx vs OpenCV stereo"
        );
    }
}

#[test]
fn real_photo_corners_match_opencv() {
    // OpenCV's own corners on the left/right photos: the same data gives the same calibration.
    let obs = Observations::load(&fixture("real_obs.json")).unwrap();
    let cv = json("real_opencv.json");
    for (cam, side) in [(0, "left"), (1, "right")] {
        let (views, _) = obs.mono_views(cam);
        let ours =
            calibrate_camera(side, &views, obs.image_size(cam), &CalibOptions::default()).unwrap();
        compare_camera(&ours, &cv[side], side);
    }
}

fn shared(rel: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../shared/data")
        .join(rel)
}

use irfuse::calib::chessboard::{detect_chessboard, load_gray, BoardSize, DetectOptions};

const BOARD: BoardSize = BoardSize { cols: 9, rows: 6 };

/// Our detector on the real photos against OpenCV's corners (findChessboardCorners +
/// cornerSubPix with a 7-pixel half-window, in the fixture): found in the same views, each
/// corner within a fraction of a pixel of OpenCV's nearest one. (Against OpenCV's usual
/// 11-pixel window the outer rows of left02/right02 differ by up to 6 px: that window reaches
/// the board's edge; see docs/CALIBRATION.md.)
#[test]
fn detector_matches_opencv_corners_on_real_photos() {
    let obs = Observations::load(&fixture("real_obs_win7.json")).unwrap();
    let mut worst: f64 = 0.0;
    let mut sum = 0.0;
    let mut n = 0;
    for (cam, side) in [(0, "left"), (1, "right")] {
        for v in &obs.views {
            let img = load_gray(&shared(&format!("opencv/{side}{}.jpg", v.name))).unwrap();
            let ours = detect_chessboard(&img, BOARD, &DetectOptions::default());
            let cv = v.image_points[cam].as_ref();
            assert_eq!(
                ours.is_some(),
                cv.is_some(),
                "{side}{}: found by us {} / by OpenCV {}",
                v.name,
                ours.is_some(),
                cv.is_some()
            );
            let (Some(ours), Some(cv)) = (ours, cv) else {
                continue;
            };
            assert_eq!(ours.len(), 54);
            for p in &ours {
                let d = cv
                    .iter()
                    .map(|q| ((p.x - q[0]).powi(2) + (p.y - q[1]).powi(2)).sqrt())
                    .fold(f64::MAX, f64::min);
                if d > 0.5 {
                    eprintln!("{side}{} corner at {p} is {d:.3} px from OpenCV", v.name);
                }
                worst = worst.max(d);
                sum += d;
                n += 1;
            }
        }
    }
    let mean = sum / n as f64;
    eprintln!("corner distance to OpenCV: mean {mean:.4} px, worst {worst:.4} px over {n} corners");
    assert!(mean < 0.1 && worst < 0.5, "mean {mean}, worst {worst}");
}

/// Our detector + our calibration on the real left photos against OpenCV's detector + OpenCV's
/// calibration (the fixture): same views found, RMS within a few per cent, fx within 1 %.
#[test]
fn real_photos_detect_and_calibrate_like_opencv() {
    let cv = json("real_opencv.json");
    let square = f(&cv["square"]);
    let mut views = Vec::new();
    let mut names = std::fs::read_dir(shared("opencv"))
        .unwrap()
        .map(|e| e.unwrap().file_name().into_string().unwrap())
        .filter(|n| n.starts_with("left") && n.len() == "left01.jpg".len())
        .collect::<Vec<_>>();
    names.sort();
    let t0 = std::time::Instant::now();
    for n in &names {
        let img = load_gray(&shared(&format!("opencv/{n}"))).unwrap();
        if let Some(pts) = detect_chessboard(&img, BOARD, &DetectOptions::default()) {
            views.push(irfuse::calib::View {
                name: n.clone(),
                object_points: BOARD.object_points(square),
                image_points: pts,
            });
        }
    }
    let t_detect = t0.elapsed();
    let ours = calibrate_camera("left", &views, (640, 480), &CalibOptions::default()).unwrap();
    let left = &cv["left"];
    eprintln!(
        "ours: {} views, rms {:.4} fx {:.2} fy {:.2} cx {:.2} cy {:.2} k1 {:.4} (detect {:?}, calibrate {:.1} ms); OpenCV rms {:.4} fx {:.2} fy {:.2} cx {:.2} cy {:.2} k1 {:.4}",
        views.len(), ours.rms_px, ours.camera.fx, ours.camera.fy, ours.camera.cx, ours.camera.cy, ours.camera.k1, t_detect, ours.solver.time_ms,
        f(&left["rms_px"]), f(&left["fx"]), f(&left["fy"]), f(&left["cx"]), f(&left["cy"]), f(&left["dist"][0])
    );
    assert_eq!(views.len(), left["views"].as_array().unwrap().len());
    // Same corner window as ours (7 px): RMS within 5 %, fx, fy within 0.3 %.
    let w7 = &cv["left_win7"];
    let rms7 = f(&w7["rms_px"]);
    assert!(
        (ours.rms_px - rms7).abs() < 0.05 * rms7,
        "rms {} vs OpenCV (window 7) {rms7}",
        ours.rms_px
    );
    assert!(
        (ours.camera.fx - f(&w7["fx"])).abs() < 0.003 * f(&w7["fx"]),
        "fx vs window 7"
    );
    assert!(
        (ours.camera.fy - f(&w7["fy"])).abs() < 0.003 * f(&w7["fy"]),
        "fy vs window 7"
    );
    // OpenCV's usual window 11 (the quoted 0.409 px): fx within 1 %, and our corners fit better.
    assert!(
        ours.rms_px < f(&left["rms_px"]),
        "rms {} not below OpenCV window-11 {}",
        ours.rms_px,
        f(&left["rms_px"])
    );
    assert!(
        (ours.camera.fx - f(&left["fx"])).abs() < 0.01 * f(&left["fx"]),
        "fx vs window 11"
    );
    assert!(
        (ours.camera.fy - f(&left["fy"])).abs() < 0.01 * f(&left["fy"]),
        "fy vs window 11"
    );
}

/// Rig calibration on OpenCV's own corners of the stereo photos against cv2.stereoCalibrate.
#[test]
fn real_stereo_on_opencv_corners_matches_stereo_calibrate() {
    let obs = Observations::load(&fixture("real_obs.json")).unwrap();
    let cv = json("real_opencv.json");
    let st = &cv["stereo"];
    let (views, skipped) = obs.rig_views(0, 1);
    assert!(skipped.is_empty());
    let rig = calibrate_rig(
        &views,
        [obs.image_size(0), obs.image_size(1)],
        &CalibOptions::default(),
    )
    .unwrap();
    let rms_cv = f(&st["rms_px"]);
    eprintln!(
        "real stereo (OpenCV corners): ours rms {:.5} T {:?} ({:.1} ms) | OpenCV rms {:.5} T {}",
        rig.rms_px, rig.t, rig.solver.time_ms, rms_cv, st["T"]
    );
    assert!(
        (rig.rms_px - rms_cv).abs() < 0.01 * rms_cv,
        "rig rms {} vs OpenCV {rms_cv}",
        rig.rms_px
    );
    for i in 0..3 {
        let d = (rig.t[i] - f(&st["T"][i])).abs();
        assert!(
            d < 3.0 * rig.t_std[i] + 1e-5,
            "T[{i}] {} vs OpenCV {} (σ {})",
            rig.t[i],
            f(&st["T"][i]),
            rig.t_std[i]
        );
    }
}

/// The `irfuse calibrate` command, compiled from the binary's source.
#[path = "../src/cli/calibrate.rs"]
#[allow(dead_code)]
mod calibrate_cli;

mod cli {
    use super::calibrate_cli::CalibrateArgs;
    use super::*;
    use clap::Parser;
    use irfuse::calib::Rig;

    #[derive(Parser)]
    struct Cmd {
        #[command(flatten)]
        args: CalibrateArgs,
    }

    fn args(v: &[&str]) -> CalibrateArgs {
        let mut all = vec!["calibrate"];
        all.extend_from_slice(v);
        Cmd::try_parse_from(all).unwrap().args
    }

    /// The stereo photos as a stand-in rig (left = "rgb", right = "thermal"), from images to
    /// rig.json and YAML, against cv2.stereoCalibrate on corners with the same window size.
    #[test]
    fn rig_from_images_writes_rig_json_and_yaml() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("rig.json");
        let yml = dir.path().join("rig.yml");
        let base = shared("opencv");
        let pick = |side: &str| {
            let mut v: Vec<String> = std::fs::read_dir(&base)
                .unwrap()
                .map(|e| e.unwrap().path())
                .filter(|p| {
                    let n = p.file_name().unwrap().to_string_lossy().into_owned();
                    n.starts_with(side) && n.len() == side.len() + 6
                })
                .map(|p| p.to_string_lossy().into_owned())
                .collect();
            v.sort();
            v
        };
        let (l, r) = (pick("left"), pick("right"));
        let mut v = vec!["--rgb"];
        v.extend(l.iter().map(|s| s.as_str()));
        v.push("--thermal");
        v.extend(r.iter().map(|s| s.as_str()));
        let (o, y) = (
            out.to_string_lossy().into_owned(),
            yml.to_string_lossy().into_owned(),
        );
        v.extend([
            "--board", "9x6", "--square", "0.025", "-o", &o, "--yaml", &y,
        ]);
        super::calibrate_cli::run(&args(&v)).unwrap();
        let rig: Rig = serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        assert_eq!(rig.schema, "irfuse.rig/1");
        assert_eq!(rig.views_used.len(), 13);
        let st = &json("real_opencv.json")["stereo_win7"];
        let rms7 = f(&st["rms_px"]);
        eprintln!(
            "rig from images: ours rms {:.5} T {:?} | OpenCV (window 7) rms {rms7:.5} T {}",
            rig.rms_px, rig.t, st["T"]
        );
        assert!(
            (rig.rms_px - rms7).abs() < 0.05 * rms7,
            "rig rms {} vs OpenCV {rms7}",
            rig.rms_px
        );
        for i in 0..3 {
            assert!(
                (rig.t[i] - f(&st["T"][i])).abs() < 0.002,
                "T {:?} vs OpenCV {}",
                rig.t,
                st["T"]
            );
        }
        let text = std::fs::read_to_string(&yml).unwrap();
        assert!(text.starts_with("%YAML:1.0"));
        for key in [
            "camera_matrix_1: !!opencv-matrix",
            "distortion_coefficients_2: !!opencv-matrix",
            "R: !!opencv-matrix",
            "T: !!opencv-matrix",
        ] {
            assert!(text.contains(key), "YAML lacks {key}");
        }
    }

    /// One camera from an observations file: a view without points is skipped and listed.
    #[test]
    fn camera_from_observations_lists_skipped_views() {
        let dir = tempfile::tempdir().unwrap();
        let mut obs = Observations::load(&fixture("real_obs.json")).unwrap();
        obs.cameras.truncate(1);
        for v in &mut obs.views {
            v.image_points.truncate(1);
        }
        obs.views[3].image_points[0] = None;
        let p = dir.path().join("obs.json");
        obs.save(&p).unwrap();
        let out = dir.path().join("camera.json");
        let yml = dir.path().join("camera.yml");
        let (ps, o, y) = (
            p.to_string_lossy().into_owned(),
            out.to_string_lossy().into_owned(),
            yml.to_string_lossy().into_owned(),
        );
        super::calibrate_cli::run(&args(&["--observations", &ps, "-o", &o, "--yaml", &y])).unwrap();
        let cal: irfuse::calib::CameraCalibration =
            serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
        assert_eq!(cal.views_used.len(), 12);
        assert_eq!(cal.views_skipped.len(), 1);
        assert_eq!(cal.views_skipped[0].name, obs.views[3].name);
        assert_eq!(cal.per_view.len(), 12);
        assert!(cal.rms_px > 0.1 && cal.rms_px < 1.0);
        assert!(std::fs::read_to_string(&yml)
            .unwrap()
            .contains("camera_matrix: !!opencv-matrix"));
    }

    #[test]
    fn bad_cli_input_gives_clear_errors() {
        let dir = tempfile::tempdir().unwrap();
        let o = dir.path().join("x.json").to_string_lossy().into_owned();
        let l1 = shared("opencv/left01.jpg").to_string_lossy().into_owned();
        let l2 = shared("opencv/left02.jpg").to_string_lossy().into_owned();
        let r1 = shared("opencv/right01.jpg").to_string_lossy().into_owned();
        let e = super::calibrate_cli::run(&args(&["--rgb", &l1, &l2, "--thermal", &r1, "-o", &o]))
            .unwrap_err();
        assert!(
            matches!(e, irfuse::Error::InvalidInput(ref m) if m.contains("paired")),
            "{e}"
        );
        let e = super::calibrate_cli::run(&args(&["-o", &o])).unwrap_err();
        assert!(matches!(e, irfuse::Error::InvalidInput(_)), "{e}");
        let e = super::calibrate_cli::run(&args(&["--images", "/nonexistent/dir", "-o", &o]))
            .unwrap_err();
        assert!(e.to_string().contains("/nonexistent/dir"), "{e}");
        let e = super::calibrate_cli::run(&args(&["--images", &l1, "--board", "9by6", "-o", &o]))
            .unwrap_err();
        assert!(matches!(e, irfuse::Error::InvalidInput(_)), "{e}");
        // One image: the board is found, but one view is too few.
        let e = super::calibrate_cli::run(&args(&["--images", &l1, "--square", "0.025", "-o", &o]))
            .unwrap_err();
        assert!(
            matches!(e, irfuse::Error::InvalidInput(ref m) if m.contains("at least 2")),
            "{e}"
        );
        // An observations file that is not one.
        let bad = dir.path().join("bad.json");
        std::fs::write(&bad, "{\"cameras\": 3}").unwrap();
        let e =
            super::calibrate_cli::run(&args(&["--observations", &bad.to_string_lossy(), "-o", &o]))
                .unwrap_err();
        assert!(
            matches!(e, irfuse::Error::InvalidInput(ref m) if m.contains("bad.json")),
            "{e}"
        );
    }
}

/// The corner order is physical: rotating a real photo by a quarter turn (a camera mounted
/// sideways) or a half turn gives the same corners in the same order, rotated.
#[test]
fn corner_order_survives_rotating_the_photo() {
    let g = load_gray(&shared("opencv/left03.jpg")).unwrap();
    let base = detect_chessboard(&g, BOARD, &DetectOptions::default()).unwrap();
    let (w, h) = (g.width, g.height);
    // Quarter turn clockwise: (x, y) -> (h - 1 - y, x).
    let mut q = irfuse::image::Gray8::new(h, w);
    // Half turn: (x, y) -> (w - 1 - x, h - 1 - y).
    let mut hf = irfuse::image::Gray8::new(w, h);
    for y in 0..h {
        for x in 0..w {
            q.set(h - 1 - y, x, g.get(x, y));
            hf.set(w - 1 - x, h - 1 - y, g.get(x, y));
        }
    }
    let got_q = detect_chessboard(&q, BOARD, &DetectOptions::default()).unwrap();
    let got_h = detect_chessboard(&hf, BOARD, &DetectOptions::default()).unwrap();
    for (k, p) in base.iter().enumerate() {
        let eq =
            ((got_q[k].x - (h as f64 - 1.0 - p.y)).powi(2) + (got_q[k].y - p.x).powi(2)).sqrt();
        let eh = ((got_h[k].x - (w as f64 - 1.0 - p.x)).powi(2)
            + (got_h[k].y - (h as f64 - 1.0 - p.y)).powi(2))
        .sqrt();
        assert!(
            eq < 0.05 && eh < 0.05,
            "corner {k}: {eq} / {eh} px from the rotated original"
        );
    }
}

#[test]
fn no_board_in_other_real_images() {
    for rel in [
        "opencv/left.jpg",
        "opencv/right.jpg",
        "flir/tp_FLIR_T640.jpg",
        "dji/H30T_0001_R.JPG",
        "ivf/m3fd/vi_M3FD_00471.png",
    ] {
        let g = load_gray(&shared(rel)).unwrap();
        assert!(
            detect_chessboard(&g, BOARD, &DetectOptions::default()).is_none(),
            "{rel}: found a board"
        );
    }
}

/// A high-resolution frame (the photo upscaled 4×, as from a 2560-px RGB camera): detection on
/// the downscaled copy, refinement at full resolution, same corners as on the original.
#[test]
fn high_resolution_frame_gives_the_same_corners() {
    let img = image::open(shared("opencv/left01.jpg")).unwrap().to_luma8();
    let big = image::imageops::resize(&img, 2560, 1920, image::imageops::FilterType::Triangle);
    let g = irfuse::image::Gray8::from_vec(2560, 1920, big.into_raw());
    let small = load_gray(&shared("opencv/left01.jpg")).unwrap();
    let base = detect_chessboard(&small, BOARD, &DetectOptions::default()).unwrap();
    let got =
        detect_chessboard(&g, BOARD, &DetectOptions::default()).expect("not found at 2560 px");
    // Pixel centres: small x = (big x + 0.5) / 4 − 0.5.
    let worst = got
        .iter()
        .zip(&base)
        .map(|(a, b)| ((a.x + 0.5) / 4.0 - 0.5 - b.x).hypot((a.y + 0.5) / 4.0 - 0.5 - b.y))
        .fold(0.0, f64::max);
    assert!(
        worst < 0.25,
        "worst corner differs by {worst} original pixels"
    );
}

/// A contrast-inverted photo (what a heated board looks like in LWIR): found at the same corners;
/// with `invert` in the same order, without it from the other end.
#[test]
fn inverted_real_photo_with_and_without_invert() {
    let g = load_gray(&shared("opencv/right05.jpg")).unwrap();
    let base = detect_chessboard(&g, BOARD, &DetectOptions::default()).unwrap();
    let mut inv = g.clone();
    inv.data.iter_mut().for_each(|v| *v = 255 - *v);
    let opts = DetectOptions {
        invert: true,
        ..Default::default()
    };
    let same = detect_chessboard(&inv, BOARD, &opts).unwrap();
    let flipped = detect_chessboard(&inv, BOARD, &DetectOptions::default()).unwrap();
    let n = base.len();
    for k in 0..n {
        assert!((same[k] - base[k]).norm() < 0.05, "corner {k} with invert");
        assert!(
            (flipped[n - 1 - k] - base[k]).norm() < 0.05,
            "corner {k} without invert"
        );
    }
}
