//! FLIR files: temperatures against an independent numpy reading, alignment metadata, and bad
//! input (truncation at every length, byte flips, wrong magic, no thermal data).

use irfuse::io::flir::{extract_fff, parse_fff, parse_flir_jpeg, read_flir};
use irfuse::radiometry::{raw_to_celsius, temp_stats, RadiometricParams};
use irfuse::Error;

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/");

fn read(name: &str) -> Vec<u8> {
    std::fs::read(format!("{DATA}{name}")).unwrap_or_else(|e| panic!("{name}: {e}"))
}

fn fixtures() -> serde_json::Value {
    let s = include_str!("fixtures/flir/temperatures.json");
    serde_json::from_str(s).expect("fixture JSON")
}

#[test]
fn temperatures_match_independent_raw2temp_within_0_1_c() {
    let fx = fixtures();
    let map = fx.as_object().expect("object");
    assert!(map.len() >= 8, "fixture lists {} files", map.len());
    for (name, want) in map {
        let f = read_flir(format!("{DATA}{name}")).unwrap_or_else(|e| panic!("{name}: {e}"));
        let g = |k: &str| want[k].as_f64().unwrap_or_else(|| panic!("{name}: {k}"));
        assert_eq!(f.raw.width as f64, g("width"), "{name}");
        assert_eq!(f.raw.height as f64, g("height"), "{name}");
        let rmin = *f.raw.data.iter().min().unwrap() as f64;
        let rmax = *f.raw.data.iter().max().unwrap() as f64;
        let rc = f.raw.get(f.raw.width / 2, f.raw.height / 2) as f64;
        assert_eq!(
            (rmin, rmax, rc),
            (g("raw_min"), g("raw_max"), g("raw_centre")),
            "{name}"
        );

        let p = RadiometricParams::from_camera(&f.camera);
        let t = raw_to_celsius(&f.raw, &p).unwrap_or_else(|e| panic!("{name}: {e}"));
        let s = temp_stats(&t).unwrap();
        assert_eq!(s.valid_pixels, f.raw.data.len(), "{name}: NaN pixels");
        for (k, v) in [
            ("min_c", s.min_c),
            ("max_c", s.max_c),
            ("mean_c", s.mean_c),
            ("centre_c", s.centre_c),
        ] {
            assert!(
                (v - g(k)).abs() < 0.1,
                "{name}: {k} = {v:.3}, independent reading {:.3}",
                g(k)
            );
        }
    }
}

#[test]
fn mug_file_has_visible_image_and_pip() {
    let f = parse_flir_jpeg(&read("flir/nda_flir_example.jpg")).unwrap();
    assert_eq!((f.raw.width, f.raw.height), (240, 320));
    let v = f.visible.as_ref().expect("embedded visible image");
    assert_eq!((v.width, v.height), (480, 640));
    let p = f.pip.expect("PiP record");
    assert!((p.real2ir - 1.404).abs() < 1e-3, "{p:?}");
    assert_eq!((p.offset_x, p.offset_y), (14, -14));
    assert_eq!((p.pip_x1, p.pip_x2, p.pip_y1, p.pip_y2), (0, 239, 0, 319));
    assert!(f.warnings.is_empty(), "{:?}", f.warnings);
    let h = f.alignment_homography((240, 320), (480, 640));
    // thermal centre pixel lands on the visible centre shifted by the offsets
    let c = h.matrix() * nalgebra::Vector3::new(119.5, 159.5, 1.0);
    assert!(
        (c.x - 253.5).abs() < 1e-9 && (c.y - 305.5).abs() < 1e-9,
        "{c:?}"
    );
}

#[test]
fn t640_and_ax8_metadata() {
    let f = parse_flir_jpeg(&read("flir/tp_FLIR_T640.jpg")).unwrap();
    let p = f.pip.expect("PiP");
    assert!((p.real2ir - 3.496).abs() < 1e-3);
    assert_eq!((p.offset_x, p.offset_y), (-144, -27));
    assert_eq!(
        (p.pip_x1, p.pip_x2, p.pip_y1, p.pip_y2),
        (160, 479, 120, 359)
    );
    let v = f.visible.expect("visible");
    assert_eq!((v.width, v.height), (2592, 1944));
    assert!(
        f.camera.camera_model.contains("T640"),
        "{}",
        f.camera.camera_model
    );

    let a = parse_flir_jpeg(&read("flir/nda_ax8.jpg")).unwrap();
    assert_eq!((a.raw.width, a.raw.height), (80, 60));
    assert!((a.pip.unwrap().real2ir - 1.162).abs() < 1e-3);
    assert_eq!(a.visible.map(|v| (v.width, v.height)), Some((640, 480)));
    assert!(
        a.camera.camera_model.contains("AX8"),
        "{}",
        a.camera.camera_model
    );
}

#[test]
fn zenmuse_and_fff_frames_have_no_visible() {
    for name in [
        "flir/nda_zenmuse_xtr.jpg",
        "flir/tp_DJI_XT2.jpg",
        "flirpy/frame_000000.fff",
    ] {
        let f = read_flir(format!("{DATA}{name}")).unwrap();
        assert_eq!((f.raw.width, f.raw.height), (640, 512), "{name}");
        assert!(f.visible.is_none() && f.pip.is_none(), "{name}");
    }
}

#[test]
fn no_thermal_data_wrong_magic_and_missing_file() {
    let e = parse_flir_jpeg(&read("flirpy/baboons.jpg"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no APP1 \"FLIR\" segments"), "{e}");
    let e = parse_flir_jpeg(b"GIF89a not a jpeg")
        .unwrap_err()
        .to_string();
    assert!(e.contains("not a JPEG"), "{e}");
    let mut fff = extract_fff(&read("flir/nda_ax8.jpg")).unwrap();
    fff[0] = b'X';
    let e = parse_fff(&fff).unwrap_err().to_string();
    assert!(e.contains("FFF magic"), "{e}");
    match read_flir(format!("{DATA}flir/does_not_exist.jpg")) {
        Err(Error::Io { path, .. }) => assert!(path.ends_with("does_not_exist.jpg")),
        other => panic!("{other:?}"),
    }
    match read_flir(format!("{DATA}flirpy/baboons.jpg")) {
        Err(Error::Decode { path, reason }) => {
            assert!(
                path.ends_with("baboons.jpg") && reason.contains("FLIR"),
                "{reason}"
            )
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn absurd_planck_constant_in_file_is_named() {
    let mut fff = extract_fff(&read("flir/nda_ax8.jpg")).unwrap();
    // camera info record of this file starts at 512 and is little-endian; PlanckR1 at +0x58
    fff[512 + 0x58..512 + 0x5c].copy_from_slice(&(-1.0f32).to_le_bytes());
    let f = parse_fff(&fff).unwrap();
    assert_eq!(f.camera.planck_r1, -1.0);
    let e = raw_to_celsius(&f.raw, &RadiometricParams::from_camera(&f.camera)).unwrap_err();
    assert!(
        matches!(&e, Error::InvalidInput(m) if m.contains("planck_r1")),
        "{e}"
    );
}

#[test]
fn missing_records_are_named() {
    let fff = extract_fff(&read("flir/nda_ax8.jpg")).unwrap();
    // Zero the type of directory entries to drop records: entries start at 0x40, 0x20 each.
    let drop = |kind: u16| {
        let mut b = fff.clone();
        let n = u32::from_be_bytes([b[0x1c], b[0x1d], b[0x1e], b[0x1f]]) as usize;
        for i in 0..n {
            let o = 0x40 + i * 0x20;
            if u16::from_be_bytes([b[o], b[o + 1]]) == kind {
                b[o] = 0;
                b[o + 1] = 0;
            }
        }
        parse_fff(&b)
    };
    let e = drop(1).unwrap_err().to_string();
    assert!(e.contains("raw thermal data record (type 1)"), "{e}");
    let e = drop(32).unwrap_err().to_string();
    assert!(e.contains("camera info record (type 32)"), "{e}");
    let ok = drop(14).unwrap();
    assert!(ok.visible.is_none() && ok.pip.is_some());
}

#[test]
fn every_truncation_of_the_fff_stream_fails_cleanly() {
    let fff = extract_fff(&read("flir/nda_ax8.jpg")).unwrap();
    let full = parse_fff(&fff).unwrap();
    for len in 0..fff.len() {
        match parse_fff(&fff[..len]) {
            Err(Error::InvalidInput(m)) => assert!(m.starts_with("FLIR"), "{len}: {m}"),
            Err(e) => panic!("{len}: unexpected error kind {e}"),
            // Only the optional trailing records may be lost; raw and camera must be whole.
            Ok(f) => {
                assert_eq!(f.raw, full.raw, "{len}");
                assert!(!f.warnings.is_empty() || f.visible.is_some(), "{len}");
                // A record may end in padding after the JPEG's EOI, so a cut there still gives
                // the whole picture; anything else must not decode.
                if let Some(v) = &f.visible {
                    assert_eq!(Some(v), full.visible.as_ref(), "{len}");
                }
            }
        }
    }
}

#[test]
fn every_truncation_of_the_jpeg_header_fails_cleanly() {
    let jpg = read("flir/nda_flir_example.jpg");
    // The two FLIR APP1 segments end at byte 87 218; every cut before that must be an error.
    for len in 0..87_218 {
        let e = parse_flir_jpeg(&jpg[..len]).expect_err("truncated FLIR segments must fail");
        assert!(matches!(e, Error::InvalidInput(_)), "{len}: {e}");
    }
}

/// xorshift64*: a fixed, dependency-free RNG so failures replay.
pub struct Rng(u64);
impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
}

/// Flips 1–8 random bytes of `base`, sometimes also truncating, and parses.
fn mutate_and_parse(base: &[u8], rng: &mut Rng, buf: &mut Vec<u8>) -> bool {
    buf.clear();
    buf.extend_from_slice(base);
    let flips = 1 + rng.next_u64() % 8;
    for _ in 0..flips {
        let i = (rng.next_u64() % buf.len() as u64) as usize;
        buf[i] = rng.next_u64() as u8;
    }
    if rng.next_u64() % 4 == 0 {
        let cut = (rng.next_u64() % buf.len() as u64) as usize;
        buf.truncate(cut);
    }
    // The sequence walker reads the same headers with its own code.
    let _ = irfuse::io::flir::parse_flir_frame(buf, 1);
    parse_flir_jpeg(buf).is_ok()
}

/// The header region (directory and small records) of the AX8 FFF stream, where flips hit
/// parser logic rather than compressed pixels.
fn fuzz_seed() -> Vec<u8> {
    let fff = extract_fff(&read("flir/nda_ax8.jpg")).unwrap();
    fff[..7792].to_vec()
}

#[test]
fn random_byte_flips_never_panic() {
    let base = fuzz_seed();
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let mut buf = Vec::new();
    let ok: usize = (0..5_000)
        .map(|_| mutate_and_parse(&base, &mut rng, &mut buf) as usize)
        .sum();
    // Some mutants hit padding and still parse; if none did, the harness would be mutating
    // nothing a parser reads.
    assert!(ok > 0 && ok < 5_000, "{ok} of 5000 parsed");
}

/// The long fuzz run (docs/RADIOMETRY.md): `IRFUSE_FUZZ_ITERS=1000000 cargo test --test suite
/// -- --ignored flir::fuzz_loop --nocapture`.
#[test]
#[ignore]
fn fuzz_loop() {
    let iters: u64 = std::env::var("IRFUSE_FUZZ_ITERS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    // Seeds without big embedded JPEGs, so the time goes into the parser, not the decoders:
    // AX8 (big-endian header, LE records, PNG raw, PiP) and E40 (bare LE raw frame, text).
    let bases = [
        fuzz_seed(),
        extract_fff(&read("flir/tp_FLIR_E40.jpg")).unwrap(),
    ];
    let mut rng = Rng(0x9e37_79b9_7f4a_7c15);
    let mut buf = Vec::new();
    let mut ok = 0u64;
    for i in 0..iters {
        ok += mutate_and_parse(&bases[(i % 2) as usize], &mut rng, &mut buf) as u64;
    }
    println!("fuzz_loop: {iters} executions, {ok} parsed, no panic");
}

#[test]
fn dji_rjpeg_raw_frames() {
    use irfuse::io::dji::{looks_like_dji, parse_dji_rjpeg};
    for (name, w, h) in [
        ("dji/H20T_0001_R.JPG", 640, 512),
        ("dji/DJI_H20T.jpg", 640, 512),
        ("dji/M30T_0001_R.JPG", 640, 512),
        ("dji/M3T_0001_R.JPG", 640, 512),
        ("dji/H30T_0001_R.JPG", 1280, 1024),
    ] {
        let b = read(name);
        assert!(looks_like_dji(&b), "{name}");
        let d = parse_dji_rjpeg(&b).unwrap_or_else(|e| panic!("{name}: {e}"));
        assert_eq!((d.raw.width, d.raw.height), (w, h), "{name}");
        // a real scene, not zeros or a constant
        let (lo, hi) = (
            d.raw.data.iter().min().unwrap(),
            d.raw.data.iter().max().unwrap(),
        );
        assert!(hi > lo, "{name}");
    }
    assert!(!looks_like_dji(&read("flir/tp_DJI_XT2.jpg")));
    let e = parse_dji_rjpeg(&read("flirpy/baboons.jpg"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("no APP3"), "{e}");
    let b = read("dji/M3T_0001_R.JPG");
    for len in (0..700_000).step_by(997) {
        let _ = parse_dji_rjpeg(&b[..len]);
    }
}

#[test]
fn seq_frames_match_the_independent_frame_walk() {
    use irfuse::io::flir::{fff_frames, parse_flir_frame};
    let fx: serde_json::Value =
        serde_json::from_str(include_str!("fixtures/flir/seq_frames.json")).unwrap();
    let want = fx["thermimage/SampleSEQ.seq"].as_array().unwrap();
    let b = read("thermimage/SampleSEQ.seq");
    // The raw data holds the bytes "FFF\0" by chance: frames are found from the directories,
    // not by searching for the magic.
    assert_eq!(fff_frames(&b).len(), want.len());
    assert_eq!(want.len(), 2);
    for (i, w) in want.iter().enumerate() {
        let (f, n) = parse_flir_frame(&b, i).unwrap_or_else(|e| panic!("frame {i}: {e}"));
        assert_eq!(n, 2);
        let g = |k: &str| w[k].as_f64().unwrap();
        assert_eq!(
            (f.raw.width as f64, f.raw.height as f64),
            (g("width"), g("height"))
        );
        let rmin = *f.raw.data.iter().min().unwrap() as f64;
        let rmax = *f.raw.data.iter().max().unwrap() as f64;
        assert_eq!((rmin, rmax), (g("raw_min"), g("raw_max")), "frame {i}");
        let t = raw_to_celsius(&f.raw, &RadiometricParams::from_camera(&f.camera)).unwrap();
        let s = temp_stats(&t).unwrap();
        for (k, v) in [("min_c", s.min_c), ("max_c", s.max_c), ("mean_c", s.mean_c)] {
            assert!((v - g(k)).abs() < 0.1, "frame {i} {k}: {v} vs {}", g(k));
        }
    }
    let e = parse_flir_frame(&b, 2).unwrap_err().to_string();
    assert!(e.contains("has 2 frames"), "{e}");
    // A radiometric JPEG is one frame.
    let jpg = read("flir/nda_ax8.jpg");
    assert_eq!(parse_flir_frame(&jpg, 0).unwrap().1, 1);
    assert!(parse_flir_frame(&jpg, 1).is_err());
}

#[test]
fn csq_is_refused_naming_jpeg_ls() {
    let b = read("thermimage/SampleCSQ.csq");
    assert!(irfuse::io::flir::fff_frames(&b).len() > 1);
    let e = parse_flir_jpeg(&b).unwrap_err().to_string();
    assert!(e.contains("JPEG-LS") && e.contains("CSQ"), "{e}");
    let e = irfuse::io::thermal::load_thermal_input(std::path::Path::new(&format!(
        "{DATA}thermimage/SampleCSQ.csq"
    )))
    .err()
    .expect("CSQ refused")
    .to_string();
    assert!(e.contains("SampleCSQ.csq") && e.contains("JPEG-LS"), "{e}");
}

#[test]
fn temps_exports_any_seq_frame() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("f1.csv");
    let seq = format!("{DATA}thermimage/SampleSEQ.seq");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_irfuse"))
        .args(["temps", &seq, "--frame", "1", "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let j: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    assert_eq!(
        (j["frame"].as_u64(), j["frames"].as_u64()),
        (Some(1), Some(2))
    );
    assert!((j["stats"]["max_c"].as_f64().unwrap() - 37.39).abs() < 0.1);
    assert_eq!(std::fs::read_to_string(&out).unwrap().lines().count(), 480);
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_irfuse"))
        .args(["temps", &seq, "--frame", "7", "-o", out.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("has 2 frames"));
}
