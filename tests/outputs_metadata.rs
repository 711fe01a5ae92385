//! Metadata survives into the outputs (`irfuse::io::keep_metadata`): the temperature TIFF of
//! `temps` carries the source's GPS and camera tags and GDAL's no-data and unit tags; `fuse`
//! composites (PNG, JPEG) keep the RGB frame's EXIF, GPS and XMP; the report has both frames'
//! metadata and the ground sample distance. Read back with exiftool when it is installed, and
//! always with kamadak-exif and the tiff decoder (readers separate from the writers).

use crate::common;

use common::{bin, shared_data};
use std::path::Path;
use std::process::Command;

fn exiftool(path: &Path) -> Option<serde_json::Value> {
    let out = Command::new("exiftool")
        .args(["-j", "-n"])
        .arg(path)
        .output()
        .ok()?;
    if !out.status.success() {
        return None;
    }
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).ok()?;
    v.get(0).cloned()
}

fn exif_of(path: &Path) -> exif::Exif {
    let f = std::fs::File::open(path).unwrap();
    exif::Reader::new()
        .read_from_container(&mut std::io::BufReader::new(f))
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn gps_lat(x: &exif::Exif) -> f64 {
    let f = x
        .get_field(exif::Tag::GPSLatitude, exif::In::PRIMARY)
        .unwrap();
    let exif::Value::Rational(v) = &f.value else {
        panic!("latitude not rational")
    };
    let d = v[0].to_f64() + v[1].to_f64() / 60.0 + v[2].to_f64() / 3600.0;
    let r = x
        .get_field(exif::Tag::GPSLatitudeRef, exif::In::PRIMARY)
        .unwrap();
    if r.display_value().to_string().contains('S') {
        -d
    } else {
        d
    }
}

#[test]
fn temperature_tiff_keeps_gps_and_has_gdal_tags() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("h20t.tiff");
    // DJI_H20T.jpg kept its XMP (GPS 40.5637811, -79.7649628); --raw needs no SDK.
    let src = shared_data("dji/DJI_H20T.jpg");
    let r = Command::new(bin())
        .args([
            "temps",
            src.to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--raw",
        ])
        .env_remove("IRFUSE_DJI_SDK")
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let x = exif_of(&out);
    assert!((gps_lat(&x) - 40.5637811).abs() < 1e-6, "{}", gps_lat(&x));
    let model = x.get_field(exif::Tag::Model, exif::In::PRIMARY).unwrap();
    assert!(model.display_value().to_string().contains("ZH20T"));
    let mut d = tiff::decoder::Decoder::new(std::fs::File::open(&out).unwrap()).unwrap();
    let gdal = d
        .get_tag_ascii_string(tiff::tags::Tag::Unknown(42112))
        .unwrap();
    assert!(gdal.contains("role=\"unittype\">counts<"), "{gdal}");
    assert_eq!(
        d.get_tag_ascii_string(tiff::tags::Tag::Unknown(42113))
            .unwrap(),
        "nan"
    );
    let xmp = d.get_tag_u8_vec(tiff::tags::Tag::Unknown(700)).unwrap();
    assert!(String::from_utf8_lossy(&xmp).contains("drone-dji:GimbalYawDegree=\"+32.50\""));
    // The pixels are still the raw counts.
    assert!(matches!(
        d.read_image().unwrap(),
        tiff::decoder::DecodingResult::F32(_)
    ));
    if let Some(e) = exiftool(&out) {
        assert!(
            (e["GPSLatitude"].as_f64().unwrap() - 40.5637811).abs() < 1e-6,
            "{e}"
        );
        assert!(
            (e["GPSLongitude"].as_f64().unwrap() + 79.7649628).abs() < 1e-6,
            "{e}"
        );
        // XMP values are text ("+32.50"), also with -n.
        let yaw = &e["GimbalYawDegree"];
        let yaw = yaw
            .as_f64()
            .or_else(|| yaw.as_str().and_then(|s| s.parse().ok()));
        assert_eq!(yaw, Some(32.5), "{e}");
        println!("exiftool read the TIFF back");
    }
}

const XMP_THERMAL: &str = r#"<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">
<rdf:Description xmlns:tiff="http://ns.adobe.com/tiff/1.0/" xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/"
 tiff:Make="DJI" tiff:Model="M3T" drone-dji:GpsLatitude="+53.4321987" drone-dji:GpsLongitude="-2.1234567"
 drone-dji:GimbalYawDegree="-78.10" drone-dji:LRFStatus="Normal" drone-dji:LRFTargetDistance="21.375"
 drone-dji:UTCAtExposure="2022:07:23 07:12:22.872778"/></rdf:RDF></x:xmpmeta>"#;

const XMP_RGB: &str = r#"<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">
<rdf:Description xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/"
 drone-dji:GimbalYawDegree="-77.50" drone-dji:RelativeAltitude="+45.600"/></rdf:RDF></x:xmpmeta>"#;

/// A JPEG of a textured scene with the given EXIF fields and XMP packet.
fn jpeg(path: &Path, exif_fields: &[exif::Field], xmp: &str, seed: u32) {
    use image::ImageEncoder;
    let (w, h) = (96u32, 80u32);
    let px: Vec<u8> = (0..w * h)
        .flat_map(|i| {
            let (x, y) = (i % w, i / w);
            let v = ((x * 13 + y * 7 + seed) % 97 * 2 + ((x / 8 + y / 8) % 2) * 50) as u8;
            [v, v / 2 + 40, 255 - v]
        })
        .collect();
    let mut enc = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut enc, 92)
        .write_image(&px, w, h, image::ExtendedColorType::Rgb8)
        .unwrap();
    let mut tiff = std::io::Cursor::new(Vec::new());
    if !exif_fields.is_empty() {
        let mut wr = exif::experimental::Writer::new();
        for f in exif_fields {
            wr.push_field(f);
        }
        wr.write(&mut tiff, false).unwrap();
    }
    let tiff = tiff.into_inner();
    let mut out = enc[..2].to_vec();
    for (prefix, body) in [
        (&b"Exif\0\0"[..], &tiff[..]),
        (&b"http://ns.adobe.com/xap/1.0/\0"[..], xmp.as_bytes()),
    ] {
        if exif_fields.is_empty() && prefix.starts_with(b"Exif") {
            continue;
        }
        out.extend_from_slice(&[0xFF, 0xE1]);
        out.extend_from_slice(&((2 + prefix.len() + body.len()) as u16).to_be_bytes());
        out.extend_from_slice(prefix);
        out.extend_from_slice(body);
    }
    out.extend_from_slice(&enc[2..]);
    std::fs::write(path, out).unwrap();
}

fn rgb_exif() -> Vec<exif::Field> {
    use exif::{Field, In, Rational, Tag, Value};
    let a = |tag, s: &str| Field {
        tag,
        ifd_num: In::PRIMARY,
        value: Value::Ascii(vec![s.as_bytes().to_vec()]),
    };
    let r = |tag, v: &[(u32, u32)]| Field {
        tag,
        ifd_num: In::PRIMARY,
        value: Value::Rational(
            v.iter()
                .map(|&(num, denom)| Rational { num, denom })
                .collect(),
        ),
    };
    vec![
        a(Tag::Make, "DJI"),
        a(Tag::Model, "M3E-W"),
        a(Tag::DateTimeOriginal, "2022:07:23 15:12:19"),
        r(Tag::FocalLength, &[(88, 10)]),
        r(Tag::FocalPlaneXResolution, &[(10_000, 24)]),
        Field {
            tag: Tag::FocalPlaneResolutionUnit,
            ifd_num: In::PRIMARY,
            value: Value::Short(vec![4]),
        },
        a(Tag::GPSLatitudeRef, "N"),
        r(Tag::GPSLatitude, &[(53, 1), (25, 1), (559_915, 10_000)]),
        a(Tag::GPSLongitudeRef, "W"),
        r(Tag::GPSLongitude, &[(2, 1), (7, 1), (244_440, 10_000)]),
    ]
}

#[test]
fn composites_keep_the_rgb_frames_exif_gps_and_xmp_and_the_report_has_both() {
    let dir = tempfile::tempdir().unwrap();
    let (th, rgb) = (dir.path().join("t.jpg"), dir.path().join("v.jpg"));
    jpeg(&th, &[], XMP_THERMAL, 3);
    jpeg(&rgb, &rgb_exif(), XMP_RGB, 3);
    let prior = dir.path().join("prior.json");
    std::fs::write(&prior, r#"{"homography": [[1,0,0],[0,1,0],[0,0,1]]}"#).unwrap();
    for ext in ["png", "jpg", "tif"] {
        let out = dir.path().join(format!("c.{ext}"));
        let rep = dir.path().join(format!("r_{ext}.json"));
        let r = Command::new(bin())
            .args([
                "fuse",
                "--thermal",
                th.to_str().unwrap(),
                "--rgb",
                rgb.to_str().unwrap(),
            ])
            .args([
                "-o",
                out.to_str().unwrap(),
                "--report",
                rep.to_str().unwrap(),
            ])
            .args(["--prior", prior.to_str().unwrap(), "--fallback", "prior"])
            .args(["--register", "features", "--backend", "cpu"])
            .output()
            .unwrap();
        assert!(
            r.status.success(),
            "{ext}: {}",
            String::from_utf8_lossy(&r.stderr)
        );
        let x = exif_of(&out);
        let lat = gps_lat(&x);
        assert!(
            (lat - (53.0 + 25.0 / 60.0 + 55.9915 / 3600.0)).abs() < 1e-6,
            "{ext}: {lat}"
        );
        let m = irfuse::io::metadata::read_metadata(&out).unwrap();
        assert_eq!(m.model.as_deref(), Some("M3E-W"), "{ext}");
        assert_eq!(
            m.gimbal.as_ref().and_then(|g| g.yaw),
            Some(-77.5),
            "{ext}: XMP lost"
        );
        if let Some(e) = exiftool(&out) {
            assert!(
                (e["GPSLatitude"].as_f64().unwrap() - lat).abs() < 1e-6,
                "{ext}: {e}"
            );
            assert!(e["GPSLongitude"].as_f64().unwrap() < -2.1, "{ext}: {e}");
            let yaw = &e["GimbalYawDegree"];
            let yaw = yaw
                .as_f64()
                .or_else(|| yaw.as_str().and_then(|s| s.parse().ok()));
            assert_eq!(yaw, Some(-77.5), "{ext}: {e}");
        }
        let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&rep).unwrap()).unwrap();
        let md = &v["inputs"]["metadata"];
        assert_eq!(md["thermal"]["model"], "M3T");
        assert_eq!(md["thermal"]["rangefinder"]["distance_m"], 21.375);
        assert_eq!(md["thermal"]["capture_time"], "2022-07-23T07:12:22.872778Z");
        assert_eq!(md["rgb"]["gimbal"]["yaw"], -77.5);
        assert!(md["rgb"]["gps"]["longitude"].as_f64().unwrap() < -2.1);
        // GSD at the rangefinder's 21.375 m. Thermal: the M3T's 640-px sensor (12 µm, 9.1 mm)
        // stored as this 96-px test frame has 12·640/96 = 80 µm pixels → 187.9 mm; RGB:
        // 8.8 mm / 2.4 µm = 3666.7 px → 5.83 mm.
        let g = &v["ground_sample_distance_mm"];
        assert_eq!(g["distance_source"], "rangefinder");
        assert!(
            (g["thermal"].as_f64().unwrap() - 21_375.0 * (0.012 * 640.0 / 96.0) / 9.1).abs() < 1e-6,
            "{g}"
        );
        assert!(
            (g["rgb"].as_f64().unwrap() - 21_375.0 * 0.0024 / 8.8).abs() < 1e-6,
            "{g}"
        );
    }
}

/// `gdalinfo -json` of `path`, or None (with a visible message) when GDAL is not installed
/// (`scripts/test.sh` installs gdal-bin, so CI runs this).
fn gdalinfo(path: &Path) -> Option<serde_json::Value> {
    let out = match Command::new("gdalinfo")
        .args(["-json", "-mdd", "all"])
        .arg(path)
        .output()
    {
        Ok(o) => o,
        Err(_) => {
            eprintln!(
                "SKIPPED: gdalinfo not installed (apt-get install gdal-bin); GDAL check not run"
            );
            return None;
        }
    };
    assert!(
        out.status.success(),
        "gdalinfo {}: {}",
        path.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    Some(serde_json::from_slice(&out.stdout).unwrap())
}

/// GDAL itself reads what the temperature TIFF claims: the no-data value (NaN), the unit of the
/// band (counts with --raw, Celsius through the SDK), one float32 band of the frame's size; and
/// the TIFF composite's EXIF GPS.
#[test]
fn gdal_reads_nodata_and_units_of_the_temperature_tiff() {
    let dir = tempfile::tempdir().unwrap();
    let sdk = shared_data("dji-sdk/linux-x64");
    let cases: Vec<(&str, Vec<&str>, &str)> = vec![
        ("dji/DJI_H20T.jpg", vec!["--raw"], "counts"),
        (
            "dji/M3T_0001_R.JPG",
            vec!["--dji-sdk", sdk.to_str().unwrap()],
            "Celsius",
        ),
    ];
    for (src, extra, unit) in cases {
        if unit == "Celsius" && !cfg!(all(target_os = "linux", target_arch = "x86_64")) {
            continue;
        }
        let out = dir.path().join(format!("{unit}.tiff"));
        let r = Command::new(bin())
            .arg("temps")
            .arg(shared_data(src))
            .arg("-o")
            .arg(&out)
            .args(&extra)
            .env_remove("IRFUSE_DJI_SDK")
            .output()
            .unwrap();
        assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
        let Some(g) = gdalinfo(&out) else { return };
        assert_eq!(g["size"], serde_json::json!([640, 512]), "{src}");
        let bands = g["bands"].as_array().unwrap();
        assert_eq!(bands.len(), 1, "{src}");
        let b = &bands[0];
        assert_eq!(b["type"], "Float32", "{src}: {b}");
        // GDAL's JSON spells a NaN no-data value as the string "NaN".
        assert_eq!(b["noDataValue"], "NaN", "{src}: {b}");
        assert_eq!(b["unit"], unit, "{src}: {b}");
        assert!(
            b["description"].as_str().is_some_and(|d| !d.is_empty()),
            "{src}: {b}"
        );
        println!(
            "gdalinfo {src}: noData {} unit {}",
            b["noDataValue"], b["unit"]
        );
    }
    // A TIFF composite: GDAL reads the RGB frame's EXIF GPS from it.
    let (th, rgb) = (dir.path().join("t.jpg"), dir.path().join("v.jpg"));
    jpeg(&th, &[], XMP_THERMAL, 3);
    jpeg(&rgb, &rgb_exif(), XMP_RGB, 3);
    let prior = dir.path().join("prior.json");
    std::fs::write(&prior, r#"{"homography": [[1,0,0],[0,1,0],[0,0,1]]}"#).unwrap();
    let out = dir.path().join("c.tif");
    let r = Command::new(bin())
        .args(["fuse", "--thermal", th.to_str().unwrap(), "--rgb"])
        .arg(&rgb)
        .arg("-o")
        .arg(&out)
        .args(["--prior", prior.to_str().unwrap(), "--fallback", "prior"])
        .args(["--register", "features", "--backend", "cpu"])
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let Some(g) = gdalinfo(&out) else { return };
    assert_eq!(g["bands"].as_array().unwrap().len(), 3);
    // GDAL's GTiff driver puts the EXIF and GPS IFDs in its "EXIF" metadata domain.
    let md = g["metadata"]["EXIF"].clone();
    let lat = md["EXIF_GPSLatitude"]
        .as_str()
        .unwrap_or_default()
        .to_string();
    assert!(lat.contains("(53)") && lat.contains("(25)"), "{g}");
    assert_eq!(md["EXIF_GPSLatitudeRef"], "N", "{g}");
    assert_eq!(md["EXIF_GPSLongitudeRef"], "W", "{g}");
}
