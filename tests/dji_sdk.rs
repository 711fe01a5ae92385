//! DJI R-JPEG temperatures through DJI's Thermal SDK (`../shared/data/dji-sdk/linux-x64`, SDK
//! 1.4), against the SDK's own output (`../shared/data/dji/*_R.sdk14_celsius.tiff`) and against
//! `tests/fixtures/dji/sdk_params.json` (the SDK called through Python's ctypes with other
//! measurement parameters, `tests/fixtures/dji/make_fixtures.py`).
#![cfg(all(target_os = "linux", target_arch = "x86_64"))]

use crate::common;

use common::{bin, shared_data};
use irfuse::io::dji_sdk::{self, Overrides};
use irfuse::io::thermal::{load_thermal_input_with, ThermalOptions};
use std::path::{Path, PathBuf};
use std::process::Command;

const MODELS: [&str; 3] = ["H20T", "M30T", "M3T"];

fn sdk_dir() -> PathBuf {
    shared_data("dji-sdk/linux-x64")
}

fn sample(model: &str) -> PathBuf {
    shared_data(&format!("dji/{model}_0001_R.JPG"))
}

fn read_f32_tiff(path: &Path) -> (usize, usize, Vec<f32>) {
    let f = std::fs::File::open(path).unwrap();
    let mut d = tiff::decoder::Decoder::new(std::io::BufReader::new(f)).unwrap();
    let (w, h) = d.dimensions().unwrap();
    match d.read_image().unwrap() {
        tiff::decoder::DecodingResult::F32(v) => (w as usize, h as usize, v),
        other => panic!(
            "{}: not float32 ({:?})",
            path.display(),
            std::mem::discriminant(&other)
        ),
    }
}

fn reference(model: &str) -> (usize, usize, Vec<f32>) {
    read_f32_tiff(&shared_data(&format!(
        "dji/{model}_0001_R.sdk14_celsius.tiff"
    )))
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len());
    a.iter()
        .zip(b)
        .map(|(x, y)| (*x as f64 - *y as f64).abs())
        .fold(0.0, f64::max)
}

fn with_sdk(m: Overrides) -> ThermalOptions {
    ThermalOptions {
        dji_sdk: Some(sdk_dir()),
        measurement: m,
        ..Default::default()
    }
}

/// Runs irfuse without IRFUSE_DJI_SDK in its environment (unless `env` gives one).
fn irfuse(args: &[&str], env: Option<&Path>) -> std::process::Output {
    let mut c = Command::new(bin());
    c.args(args).env_remove(dji_sdk::ENV_VAR);
    if let Some(e) = env {
        c.env(dji_sdk::ENV_VAR, e);
    }
    c.output().unwrap()
}

#[test]
fn sdk_temperatures_equal_the_references() {
    for m in MODELS {
        let t = load_thermal_input_with(&sample(m), &with_sdk(Overrides::default())).unwrap();
        let c = t.celsius.expect("°C with an SDK");
        let (w, h, r) = reference(m);
        assert_eq!((c.width, c.height), (w, h), "{m}");
        assert_eq!((t.gray.width, t.gray.height), (w, h), "{m}");
        let d = max_abs_diff(&c.data, &r);
        println!(
            "{m}: max |irfuse − reference| = {d:.6} °C over {} px",
            w * h
        );
        assert!(d <= 0.01, "{m}: {d}");
        assert_eq!(t.values.unit.to_string(), "celsius", "{m}");
        assert!(
            t.notes.iter().any(|n| n.contains("Thermal SDK")),
            "{:?}",
            t.notes
        );
    }
}

#[test]
fn parameters_give_the_sdks_answer_for_them() {
    let text = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/tests/fixtures/dji/sdk_params.json"
    ))
    .unwrap();
    let cases: Vec<serde_json::Value> = serde_json::from_str(&text).unwrap();
    assert_eq!(cases.len(), 9);
    for c in &cases {
        let file = c["file"].as_str().unwrap();
        let set = &c["set"];
        let o = Overrides {
            emissivity: set["emissivity"].as_f64(),
            distance_m: set["distance"].as_f64(),
            humidity: set["humidity"].as_f64().map(|h| h / 100.0),
            reflected_temp_c: set["reflection"].as_f64(),
        };
        let t = load_thermal_input_with(&shared_data(&format!("dji/{file}")), &with_sdk(o))
            .unwrap()
            .celsius
            .unwrap();
        let mean = t.data.iter().map(|&v| v as f64).sum::<f64>() / t.data.len() as f64;
        assert!(
            (mean - c["mean"].as_f64().unwrap()).abs() < 0.01,
            "{file} {}: mean {mean} vs {}",
            c["params"],
            c["mean"]
        );
        for g in c["grid"].as_array().unwrap() {
            let (x, y, v) = (
                g[0].as_u64().unwrap() as usize,
                g[1].as_u64().unwrap() as usize,
                g[2].as_f64().unwrap(),
            );
            let got = t.get(x, y) as f64;
            assert!(
                (got - v).abs() <= 0.01,
                "{file} {}: ({x},{y}) {got} vs {v}",
                c["params"]
            );
        }
    }
    // A different emissivity moves the temperatures (by more than 1 °C in the mean here).
    let mean = |p: &str, f: &str| {
        cases
            .iter()
            .find(|c| c["params"] == p && c["file"] == f)
            .unwrap()["mean"]
            .as_f64()
            .unwrap()
    };
    for m in MODELS {
        let f = format!("{m}_0001_R.JPG");
        let d = (mean("emissivity_0.8", &f) - mean("file", &f)).abs();
        assert!(d > 1.0, "{m}: emissivity 0.8 moved the mean by only {d}");
    }
}

#[test]
fn concurrent_callers_get_the_same_answers() {
    let threads: Vec<_> = (0..4)
        .map(|k| {
            std::thread::spawn(move || {
                let m = MODELS[k % 3];
                let t =
                    load_thermal_input_with(&sample(m), &with_sdk(Overrides::default())).unwrap();
                (m, t.celsius.unwrap().data)
            })
        })
        .collect();
    for th in threads {
        let (m, data) = th.join().unwrap();
        assert!(max_abs_diff(&data, &reference(m).2) <= 0.01, "{m}");
    }
}

#[test]
fn companions_come_from_the_sdk_folder_without_a_library_path() {
    let dir = sdk_dir();
    let lp = std::env::var("LD_LIBRARY_PATH").unwrap_or_default();
    assert!(
        !lp.contains("dji-sdk"),
        "the test must run without LD_LIBRARY_PATH: {lp}"
    );
    dji_sdk::load(&dir).unwrap();
    let maps = std::fs::read_to_string("/proc/self/maps").unwrap();
    let canon = std::fs::canonicalize(&dir).unwrap();
    for lib in ["libdirp.so", "libv_dirp.so", "libv_girp.so", "libv_iirp.so"] {
        let want = canon.join(lib);
        assert!(
            maps.contains(want.to_str().unwrap()),
            "{} is not mapped",
            want.display()
        );
    }
}

#[test]
fn temps_cli_writes_sdk_celsius_with_the_flag_or_the_environment() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("m3t.tiff");
    let (o, f, s) = (
        out.to_str().unwrap(),
        sample("M3T"),
        sdk_dir().display().to_string(),
    );
    let r = irfuse(
        &["temps", f.to_str().unwrap(), "-o", o, "--dji-sdk", &s],
        None,
    );
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(summary["units"], "celsius");
    assert_eq!(
        summary["params"]["used"]["emissivity"].as_f64().unwrap() as f32,
        0.95
    );
    let (_, _, got) = read_f32_tiff(&out);
    assert!(max_abs_diff(&got, &reference("M3T").2) <= 0.01);

    std::fs::remove_file(&out).unwrap();
    let r = irfuse(&["temps", f.to_str().unwrap(), "-o", o], Some(&sdk_dir()));
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    assert!(max_abs_diff(&read_f32_tiff(&out).2, &reference("M3T").2) <= 0.01);

    let r = irfuse(
        &[
            "temps",
            f.to_str().unwrap(),
            "-o",
            o,
            "--dji-sdk",
            &s,
            "--emissivity",
            "0.8",
        ],
        None,
    );
    assert!(r.status.success());
    let d = max_abs_diff(&read_f32_tiff(&out).2, &reference("M3T").2);
    assert!(d > 1.0, "emissivity 0.8 changed nothing: {d}");
}

#[test]
fn no_sdk_is_exit_2_with_how_to_give_one_and_raw_still_works() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.tiff");
    let f = sample("H20T");
    let r = irfuse(
        &["temps", f.to_str().unwrap(), "-o", out.to_str().unwrap()],
        None,
    );
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    for want in ["--dji-sdk", "IRFUSE_DJI_SDK", "--raw", "H20T_0001_R.JPG"] {
        assert!(e.contains(want), "{want} missing from: {e}");
    }
    assert!(!out.exists());
    let r = irfuse(
        &[
            "temps",
            f.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--raw",
        ],
        None,
    );
    assert!(r.status.success());
    let s: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(s["units"], "counts");
    // Without an SDK the library gives counts and says how to get temperatures.
    let t = load_thermal_input_with(&f, &ThermalOptions::default()).unwrap();
    assert!(t.celsius.is_none());
    assert!(t.notes[0].contains("`dji_sdk`"), "{:?}", t.notes);
}

#[test]
fn a_bad_sdk_folder_is_a_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t.tiff");
    let f = sample("M30T");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    let r = irfuse(
        &[
            "temps",
            f.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--dji-sdk",
            empty.to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(
        e.contains("libdirp.so is missing") && e.contains("empty"),
        "{e}"
    );
    // A file that is no library.
    let junk = dir.path().join("junk");
    std::fs::create_dir(&junk).unwrap();
    std::fs::write(junk.join("libdirp.so"), b"\x7fELF but not really").unwrap();
    let r = irfuse(
        &["temps", f.to_str().unwrap(), "-o", out.to_str().unwrap()],
        Some(&junk),
    );
    assert_eq!(r.status.code(), Some(2));
    let e = String::from_utf8_lossy(&r.stderr);
    assert!(e.contains("cannot load libdirp.so"), "{e}");
    assert!(!out.exists());
}

/// The sample without its APP4 segment (DJI's measurement header): irfuse's own parser still
/// finds the raw frame, the SDK refuses the file.
fn without_app4(src: &Path, dst: &Path) {
    let b = std::fs::read(src).unwrap();
    let mut out = b[..2].to_vec();
    let mut i = 2;
    while i + 4 <= b.len() && b[i] == 0xFF && b[i + 1] != 0xDA {
        let len = u16::from_be_bytes([b[i + 2], b[i + 3]]) as usize;
        if b[i + 1] != 0xE4 {
            out.extend_from_slice(&b[i..i + 2 + len]);
        }
        i += 2 + len;
    }
    out.extend_from_slice(&b[i..]);
    std::fs::write(dst, out).unwrap();
}

#[test]
fn a_file_the_sdk_rejects_names_the_file_and_the_code() {
    let dir = tempfile::tempdir().unwrap();
    let bad = dir.path().join("no_app4_R.JPG");
    without_app4(&sample("M3T"), &bad);
    let e = load_thermal_input_with(&bad, &with_sdk(Overrides::default()))
        .err()
        .expect("the SDK refuses it")
        .to_string();
    assert!(
        e.contains("no_app4_R.JPG") && e.contains("dirp_create_from_rjpeg returned -7"),
        "{e}"
    );
    // Raw counts still come out of irfuse's own parser.
    assert!(load_thermal_input_with(&bad, &ThermalOptions::default()).is_ok());
    let out = dir.path().join("t.csv");
    let r = irfuse(
        &["temps", bad.to_str().unwrap(), "-o", out.to_str().unwrap()],
        Some(&sdk_dir()),
    );
    assert_eq!(r.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&r.stderr).contains("DIRP_ERROR_RJPEG_PARSE"));
}

#[test]
fn out_of_range_parameters_are_errors_not_clamps() {
    let opts = with_sdk;
    let cases = [
        (
            "emissivity",
            Overrides {
                emissivity: Some(1.2),
                ..Default::default()
            },
        ),
        (
            "emissivity",
            Overrides {
                emissivity: Some(0.05),
                ..Default::default()
            },
        ),
        (
            "distance",
            Overrides {
                distance_m: Some(30.0),
                ..Default::default()
            },
        ),
        (
            "distance",
            Overrides {
                distance_m: Some(0.5),
                ..Default::default()
            },
        ),
        (
            "humidity",
            Overrides {
                humidity: Some(0.1),
                ..Default::default()
            },
        ),
        (
            "humidity",
            Overrides {
                humidity: Some(70.0),
                ..Default::default()
            },
        ),
        (
            "distance",
            Overrides {
                distance_m: Some(f64::NAN),
                ..Default::default()
            },
        ),
    ];
    for (what, o) in cases {
        let e = load_thermal_input_with(&sample("H20T"), &opts(o))
            .err()
            .unwrap_or_else(|| panic!("{o:?} accepted"));
        assert_eq!(e.exit_code(), 2);
        let e = e.to_string();
        assert!(e.contains("H20T_0001_R.JPG"), "{e}");
        assert!(e.contains(what) || e.contains("refuses"), "{what}: {e}");
    }
    // The M3T reports −40..500 °C for the reflected temperature but keeps only −20..60: the
    // read-back catches the silent clamp. The H20T takes 100 °C.
    let hot = Overrides {
        reflected_temp_c: Some(100.0),
        ..Default::default()
    };
    let e = load_thermal_input_with(&sample("M3T"), &opts(hot))
        .err()
        .unwrap()
        .to_string();
    assert!(
        e.contains("reflected temperature 100 was changed to 60"),
        "{e}"
    );
    assert!(load_thermal_input_with(&sample("H20T"), &opts(hot)).is_ok());
    // The edges of the ranges are accepted.
    let edges = Overrides {
        emissivity: Some(0.1),
        distance_m: Some(25.0),
        humidity: Some(0.2),
        reflected_temp_c: Some(-20.0),
    };
    assert!(load_thermal_input_with(&sample("M30T"), &opts(edges)).is_ok());
}

// ---------------------------------------------------------------------------------------------
// `--calib RIG --distance auto`: each frame's laser rangefinder distance (XMP LRFTargetDistance)
// gives the calibration prior H(d) and, unless --object-distance is given, the temperatures'
// object distance. The M3T sample had its XMP stripped: the tests put one back with a known
// distance.

/// A rig known by construction, written as `irfuse calibrate` writes rig.json: both cameras
/// f = 1000 px at the frame centre, no distortion, the RGB camera 0.1 m to the thermal camera's
/// left (X_thermal = X_rgb + (-0.1, 0, 0)). H(d) is then a shift of 1000 · 0.1 / d px in x.
fn known_rig(dir: &Path, w: usize, h: usize) -> PathBuf {
    use irfuse::calib::{Camera, CameraCalibration, Rig};
    let cam = Camera {
        fx: 1000.0,
        fy: 1000.0,
        cx: (w as f64 - 1.0) / 2.0,
        cy: (h as f64 - 1.0) / 2.0,
        k1: 0.0,
        k2: 0.0,
        k3: 0.0,
        p1: 0.0,
        p2: 0.0,
    };
    let rig = Rig::from_parts(
        CameraCalibration::from_camera("rgb", cam, (w, h)),
        CameraCalibration::from_camera("thermal", cam, (w, h)),
        &nalgebra::Matrix3::identity(),
        &nalgebra::Vector3::new(-0.1, 0.0, 0.0),
    );
    let path = dir.join("rig.json");
    std::fs::write(&path, serde_json::to_string_pretty(&rig).unwrap()).unwrap();
    // The file reads back as a rig, as `fuse --calib` reads it.
    let back = irfuse::calib::read_rig(&path).unwrap();
    assert_eq!(back.schema, "irfuse.rig/1");
    path
}

/// `src` with an XMP packet (DJI's drone-dji namespace) after its EXIF segment.
fn with_xmp(src: &Path, dst: &Path, lrf: Option<&str>) {
    let b = std::fs::read(src).unwrap();
    let lrf = lrf.map_or(String::new(), |d| {
        format!(" drone-dji:LRFStatus=\"Normal\" drone-dji:LRFTargetDistance=\"{d}\"")
    });
    let xmp = format!(
        "<x:xmpmeta xmlns:x=\"adobe:ns:meta/\"><rdf:RDF \
         xmlns:rdf=\"http://www.w3.org/1999/02/22-rdf-syntax-ns#\"><rdf:Description \
         xmlns:drone-dji=\"http://www.dji.com/drone-dji/1.0/\" \
         drone-dji:GimbalPitchDegree=\"-10.5\"{lrf}/></rdf:RDF></x:xmpmeta>"
    );
    // After SOI and the APP1 EXIF segment that follows it in DJI files.
    assert_eq!(&b[..4], &[0xFF, 0xD8, 0xFF, 0xE1]);
    let exif_end = 4 + u16::from_be_bytes([b[4], b[5]]) as usize;
    let prefix = b"http://ns.adobe.com/xap/1.0/\0";
    let mut out = b[..exif_end].to_vec();
    out.extend_from_slice(&[0xFF, 0xE1]);
    out.extend_from_slice(&((2 + prefix.len() + xmp.len()) as u16).to_be_bytes());
    out.extend_from_slice(prefix);
    out.extend_from_slice(xmp.as_bytes());
    out.extend_from_slice(&b[exif_end..]);
    std::fs::write(dst, out).unwrap();
}

/// A flat RGB frame: no features, so `--register features` fails and the prior is what the
/// report's homography shows.
fn flat_rgb(path: &Path, w: u32, h: u32) {
    image::RgbImage::from_pixel(w, h, image::Rgb([120, 120, 120]))
        .save(path)
        .unwrap();
}

fn fuse_auto(thermal: &Path, rgb: &Path, rig: &Path, dir: &Path, extra: &[&str]) -> (i32, Value) {
    let rep = dir.join("r.json");
    let _ = std::fs::remove_file(&rep);
    let sdk = sdk_dir();
    let mut args = vec![
        "fuse",
        "--thermal",
        thermal.to_str().unwrap(),
        "--rgb",
        rgb.to_str().unwrap(),
        "--calib",
        rig.to_str().unwrap(),
        "--distance",
        "auto",
        "--register",
        "features",
        "--backend",
        "cpu",
        "--dji-sdk",
        sdk.to_str().unwrap(),
        "--report",
        rep.to_str().unwrap(),
        "-o",
    ];
    let out = dir.join("c.png");
    args.push(out.to_str().unwrap());
    args.extend_from_slice(extra);
    let o = irfuse(&args, None);
    let code = o.status.code().unwrap();
    let v = serde_json::from_slice(
        &std::fs::read(&rep)
            .unwrap_or_else(|_| panic!("no report: {}", String::from_utf8_lossy(&o.stderr))),
    )
    .unwrap();
    (code, v)
}

use serde_json::Value;

fn notes(v: &Value) -> String {
    v["inputs"]["notes"].to_string()
}

fn temp_mean(o: Overrides, file: &Path) -> f64 {
    let t = load_thermal_input_with(file, &with_sdk(o)).unwrap();
    irfuse::io::thermal::summarise_temperatures(t.celsius.as_ref().unwrap(), 16)
        .unwrap()
        .mean_c
}

#[test]
fn distance_auto_takes_each_frames_rangefinder_for_prior_and_temperatures() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let (w, h) = (640, 512);
    let rig = known_rig(d, w, h);
    let rgb = d.join("rgb.png");
    flat_rgb(&rgb, w as u32, h as u32);
    let rig_value = irfuse::calib::read_rig(&rig).unwrap();
    for lrf in [12.5, 4.0] {
        let th = d.join(format!("m3t_{lrf}.jpg"));
        with_xmp(&sample("M3T"), &th, Some(&format!("{lrf:.3}")));
        let (code, v) = fuse_auto(&th, &rgb, &rig, d, &[]);
        assert_eq!(code, 0, "{v}");
        // The prior at this frame's distance: a shift of 100 / d px.
        assert_eq!(v["registration"], "prior", "{v}");
        let note = v["registration_note"].as_str().unwrap();
        assert!(
            note.contains(&format!("at the rangefinder's {lrf} m")),
            "{note}"
        );
        let want = irfuse::calib::prior_homography(&rig_value, lrf);
        let got = &v["homography"];
        for i in 0..3 {
            for j in 0..3 {
                let g = got[i][j].as_f64().unwrap();
                assert!((g - want[(i, j)]).abs() < 1e-9, "{got} vs {want}");
            }
        }
        assert!((want[(0, 2)] - 100.0 / lrf).abs() < 1e-9);
        // The temperatures at the rangefinder's distance, and the report says so.
        let n = notes(&v);
        assert!(n.contains(&format!("with distance {lrf} m")), "{n}");
        assert!(n.contains("the laser rangefinder's"), "{n}");
        let at_lrf = temp_mean(
            Overrides {
                distance_m: Some(lrf),
                ..Default::default()
            },
            &th,
        );
        let own = temp_mean(Overrides::default(), &th);
        let mean = v["temperature"]["mean_c"].as_f64().unwrap();
        println!("LRF {lrf} m: mean {mean} °C; the file's own distance gives {own} °C");
        assert_eq!(mean, at_lrf);
        assert_ne!(
            mean, own,
            "the distance must matter for this test to mean anything"
        );
        // The ground sample distance at that distance with the rig's focal length.
        let g = &v["ground_sample_distance_mm"];
        assert_eq!(g["distance_source"], "rangefinder");
        assert_eq!(g["thermal_focal_source"], "rig calibration fx");
        assert!((g["thermal"].as_f64().unwrap() - lrf).abs() < 1e-9, "{g}");
    }

    // A given --object-distance wins for the temperatures; the prior still follows the LRF.
    let th = d.join("m3t_12.5.jpg");
    let (code, v) = fuse_auto(&th, &rgb, &rig, d, &["--object-distance", "7"]);
    assert_eq!(code, 0, "{v}");
    let n = notes(&v);
    assert!(
        n.contains("with distance 7 m") && !n.contains("rangefinder's"),
        "{n}"
    );
    assert!(v["registration_note"].as_str().unwrap().contains("12.5 m"));
}

#[test]
fn distance_auto_without_a_rangefinder_or_out_of_the_sdks_range() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let rig = known_rig(d, 640, 512);
    let rgb = d.join("rgb.png");
    flat_rgb(&rgb, 640, 512);
    // No LRFTargetDistance (XMP without it; and the stripped sample itself): no calibration
    // prior, a note says why, and the flat RGB frame cannot be registered: exit 1.
    let none = d.join("m3t_none.jpg");
    with_xmp(&sample("M3T"), &none, None);
    let stripped = sample("M3T");
    for th in [none.as_path(), stripped.as_path()] {
        let (code, v) = fuse_auto(th, &rgb, &rig, d, &[]);
        assert_eq!(code, 1, "{v}");
        assert_eq!(v["registration"], "failed");
        let n = notes(&v);
        assert!(n.contains("no laser rangefinder distance"), "{n}");
        // The temperatures keep the file's own distance.
        assert!(n.contains("(the file's own)"), "{n}");
    }
    // DJI's "no target" (0) is no distance either.
    let zero = d.join("m3t_zero.jpg");
    with_xmp(&sample("M3T"), &zero, Some("0.000"));
    let (code, v) = fuse_auto(&zero, &rgb, &rig, d, &[]);
    assert_eq!(code, 1, "{v}");
    assert!(notes(&v).contains("no laser rangefinder distance"));
    // 40 m is beyond the SDK's 25 m: the prior is at 40 m, the temperatures at the file's own
    // distance, with a note (a frame is not failed for its rangefinder reading).
    let far = d.join("m3t_far.jpg");
    with_xmp(&sample("M3T"), &far, Some("40.000"));
    let (code, v) = fuse_auto(&far, &rgb, &rig, d, &[]);
    assert_eq!(code, 0, "{v}");
    assert!(v["registration_note"]
        .as_str()
        .unwrap()
        .contains("rangefinder's 40 m"));
    let n = notes(&v);
    assert!(
        n.contains("the rangefinder's 40 m is outside the DJI SDK's"),
        "{n}"
    );
    assert_eq!(
        v["temperature"]["mean_c"].as_f64().unwrap(),
        temp_mean(Overrides::default(), &far)
    );
    // A user's out-of-range --object-distance is still an error (exit 2), not a note.
    let sdk = sdk_dir();
    let o = irfuse(
        &[
            "fuse",
            "--thermal",
            far.to_str().unwrap(),
            "--rgb",
            rgb.to_str().unwrap(),
            "--calib",
            rig.to_str().unwrap(),
            "--distance",
            "auto",
            "--object-distance",
            "40",
            "--dji-sdk",
            sdk.to_str().unwrap(),
            "-o",
            d.join("x.png").to_str().unwrap(),
        ],
        None,
    );
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("refuses the measurement parameters"));
}
