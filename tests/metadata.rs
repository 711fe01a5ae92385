//! Drone and camera metadata from EXIF and XMP (`irfuse::io::metadata`, `irfuse info`), on
//! files built here with known values (the bundled samples have their GPS stripped), on the
//! one DJI sample that kept its XMP, and on malformed and truncated packets.

use crate::common;

use common::{bin, shared_data};
use exif::{Field, In, Rational, Tag, Value};
use irfuse::io::metadata::{metadata_from_bytes, read_metadata};
use std::path::Path;
use std::process::Command;

fn ascii(tag: Tag, s: &str) -> Field {
    Field {
        tag,
        ifd_num: In::PRIMARY,
        value: Value::Ascii(vec![s.as_bytes().to_vec()]),
    }
}

fn rationals(tag: Tag, v: &[(u32, u32)]) -> Field {
    Field {
        tag,
        ifd_num: In::PRIMARY,
        value: Value::Rational(
            v.iter()
                .map(|&(num, denom)| Rational { num, denom })
                .collect(),
        ),
    }
}

/// EXIF of a camera at 33°51'35.9"S 151°12'40.2"E, 48.5 m, 2023-06-12 14:23:01.250 +02:00.
fn exif_block() -> Vec<u8> {
    let fields = vec![
        ascii(Tag::Make, "TestCam"),
        ascii(Tag::Model, "TC-1"),
        ascii(Tag::BodySerialNumber, "SN12345"),
        ascii(Tag::DateTimeOriginal, "2023:06:12 14:23:01"),
        ascii(Tag::SubSecTimeOriginal, "250"),
        ascii(Tag::OffsetTimeOriginal, "+02:00"),
        rationals(Tag::FocalLength, &[(88, 10)]),
        rationals(Tag::FocalPlaneXResolution, &[(10_000, 24)]),
        Field {
            tag: Tag::FocalPlaneResolutionUnit,
            ifd_num: In::PRIMARY,
            value: Value::Short(vec![4]),
        },
        Field {
            tag: Tag::FocalLengthIn35mmFilm,
            ifd_num: In::PRIMARY,
            value: Value::Short(vec![24]),
        },
        ascii(Tag::GPSLatitudeRef, "S"),
        rationals(Tag::GPSLatitude, &[(33, 1), (51, 1), (359, 10)]),
        ascii(Tag::GPSLongitudeRef, "E"),
        rationals(Tag::GPSLongitude, &[(151, 1), (12, 1), (402, 10)]),
        Field {
            tag: Tag::GPSAltitudeRef,
            ifd_num: In::PRIMARY,
            value: Value::Byte(vec![0]),
        },
        rationals(Tag::GPSAltitude, &[(485, 10)]),
    ];
    let mut w = exif::experimental::Writer::new();
    for f in &fields {
        w.push_field(f);
    }
    let mut out = std::io::Cursor::new(Vec::new());
    w.write(&mut out, false).unwrap();
    out.into_inner()
}

const DJI_XMP: &str = r#"<?xpacket begin="" id="W5M0MpCehiHzreSzNTczkc9d"?>
<x:xmpmeta xmlns:x="adobe:ns:meta/">
 <rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">
  <rdf:Description rdf:about="DJI Meta Data"
    xmlns:tiff="http://ns.adobe.com/tiff/1.0/"
    xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/"
   tiff:Make="DJI"
   tiff:Model="M3T"
   drone-dji:GpsLatitude="+53.4321987"
   drone-dji:GpsLongtitude="-2.1234567"
   drone-dji:AbsoluteAltitude="+123.456"
   drone-dji:RelativeAltitude="+45.600"
   drone-dji:GimbalRollDegree="+0.10"
   drone-dji:GimbalYawDegree="-78.10"
   drone-dji:GimbalPitchDegree="-6.90"
   drone-dji:FlightRollDegree="-8.40"
   drone-dji:FlightYawDegree="-76.80"
   drone-dji:FlightPitchDegree="+0.90"
   drone-dji:UTCAtExposure="2022:07:23 07:12:22.872778"
   drone-dji:CameraSerialNumber="5L4SK6A02AA064"
   drone-dji:DroneModel="M3T"
   drone-dji:DroneSerialNumber="1581F5FJD22740010156"
   drone-dji:LRFStatus="Normal"
   drone-dji:LRFTargetDistance="21.375"
   drone-dji:LRFTargetLon="-2.1230011"
   drone-dji:LRFTargetLat="53.4323456"
   drone-dji:LRFTargetAlt="101.200"
   drone-dji:LRFTargetAbsAlt="101.250"/>
 </rdf:RDF>
</x:xmpmeta>
<?xpacket end="w"?>"#;

/// A small JPEG with the given EXIF block and XMP packet in APP1 segments.
fn jpeg_with(exif: Option<&[u8]>, xmp: Option<&[u8]>) -> Vec<u8> {
    use image::ImageEncoder;
    let (w, h) = (64u32, 48u32);
    let px: Vec<u8> = (0..w * h * 3).map(|i| (i * 7 % 251) as u8).collect();
    let mut jpeg = Vec::new();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut jpeg, 90)
        .write_image(&px, w, h, image::ExtendedColorType::Rgb8)
        .unwrap();
    let mut out = jpeg[..2].to_vec();
    let mut seg = |prefix: &[u8], body: &[u8]| {
        let len = 2 + prefix.len() + body.len();
        out.extend_from_slice(&[0xFF, 0xE1]);
        out.extend_from_slice(&(len as u16).to_be_bytes());
        out.extend_from_slice(prefix);
        out.extend_from_slice(body);
    };
    if let Some(e) = exif {
        seg(b"Exif\0\0", e);
    }
    if let Some(x) = xmp {
        seg(b"http://ns.adobe.com/xap/1.0/\0", x);
    }
    out.extend_from_slice(&jpeg[2..]);
    out
}

fn close(a: Option<f64>, b: f64, tol: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() <= tol)
}

#[test]
fn exif_fields_with_signs_offsets_and_sub_seconds() {
    let m = metadata_from_bytes(&jpeg_with(Some(&exif_block()), None));
    assert_eq!(m.make.as_deref(), Some("TestCam"));
    assert_eq!(m.model.as_deref(), Some("TC-1"));
    assert_eq!(m.serial.as_deref(), Some("SN12345"));
    assert_eq!(
        m.capture_time.as_deref(),
        Some("2023-06-12T14:23:01.250+02:00")
    );
    // 14:23:01.25 at +02:00 is 12:23:01.25 UTC = 1686572581.25.
    let (t, res) = m.capture_s.unwrap();
    assert!(
        (t - 1_686_572_581.25).abs() < 1e-6 && (res - 1e-3).abs() < 1e-12,
        "{t}"
    );
    let g = m.gps.as_ref().unwrap();
    assert!(
        close(g.latitude, -(33.0 + 51.0 / 60.0 + 35.9 / 3600.0), 1e-9),
        "{g:?}"
    );
    assert!(close(
        g.longitude,
        151.0 + 12.0 / 60.0 + 40.2 / 3600.0,
        1e-9
    ));
    assert!(close(g.altitude_m, 48.5, 1e-9));
    assert!(g.relative_altitude_m.is_none());
    assert!(close(m.focal_length_mm, 8.8, 1e-9));
    assert!(close(m.pixel_pitch_um, 2.4, 1e-9));
    assert!(close(m.focal_length_35mm, 24.0, 0.0));
    assert!(m.gimbal.is_none() && m.rangefinder.is_none());
    assert!(m.notes.is_empty(), "{:?}", m.notes);
}

#[test]
fn dji_xmp_wins_over_exif_and_gives_attitude_rangefinder_and_utc() {
    let m = metadata_from_bytes(&jpeg_with(Some(&exif_block()), Some(DJI_XMP.as_bytes())));
    let g = m.gps.as_ref().unwrap();
    assert!(close(g.latitude, 53.4321987, 1e-12), "{g:?}");
    // DJI's "GpsLongtitude" spelling is read.
    assert!(close(g.longitude, -2.1234567, 1e-12));
    assert!(close(g.altitude_m, 123.456, 1e-12));
    assert!(close(g.relative_altitude_m, 45.6, 1e-12));
    let gim = m.gimbal.as_ref().unwrap();
    assert!(
        close(gim.yaw, -78.1, 1e-12)
            && close(gim.pitch, -6.9, 1e-12)
            && close(gim.roll, 0.1, 1e-12)
    );
    let fl = m.flight.as_ref().unwrap();
    assert!(
        close(fl.yaw, -76.8, 1e-12) && close(fl.pitch, 0.9, 1e-12) && close(fl.roll, -8.4, 1e-12)
    );
    let r = m.rangefinder.as_ref().unwrap();
    assert!(close(r.distance_m, 21.375, 1e-12));
    assert!(close(r.latitude, 53.4323456, 1e-12) && close(r.longitude, -2.1230011, 1e-12));
    assert!(close(r.altitude_m, 101.25, 1e-12));
    assert_eq!(
        m.capture_time.as_deref(),
        Some("2022-07-23T07:12:22.872778Z")
    );
    let (t, res) = m.capture_s.unwrap();
    assert!((t - 1_658_560_342.872778).abs() < 1e-5 && (res - 1e-6).abs() < 1e-15);
    assert!(m.capture_is_utc);
    // EXIF names the camera; XMP adds what EXIF lacks.
    assert_eq!(m.make.as_deref(), Some("TestCam"));
    assert_eq!(m.serial.as_deref(), Some("SN12345"));
    assert_eq!(m.drone_model.as_deref(), Some("M3T"));
    assert_eq!(m.drone_serial.as_deref(), Some("1581F5FJD22740010156"));
    // The report's JSON names (the contract in README.md).
    let v = serde_json::to_value(&m).unwrap();
    for path in [
        "/gps/latitude",
        "/gps/longitude",
        "/gps/altitude_m",
        "/gps/relative_altitude_m",
        "/gimbal/yaw",
        "/flight/roll",
        "/rangefinder/distance_m",
        "/rangefinder/latitude",
        "/rangefinder/longitude",
        "/rangefinder/altitude_m",
        "/capture_time",
        "/make",
        "/model",
        "/serial",
    ] {
        assert!(v.pointer(path).is_some(), "{path} missing in {v}");
    }
}

#[test]
fn xmp_alone_with_elements_instead_of_attributes() {
    let xmp = r#"<x:xmpmeta xmlns:x="adobe:ns:meta/"><rdf:RDF xmlns:rdf="http://www.w3.org/1999/02/22-rdf-syntax-ns#">
      <rdf:Description xmlns:drone-dji="http://www.dji.com/drone-dji/1.0/" xmlns:tiff="http://ns.adobe.com/tiff/1.0/">
        <tiff:Make>DJI</tiff:Make><tiff:Model>ZH20T</tiff:Model>
        <drone-dji:GpsLatitude>-12.5</drone-dji:GpsLatitude>
        <drone-dji:GpsLongitude>130.25</drone-dji:GpsLongitude>
        <drone-dji:GimbalPitchDegree>-90.0</drone-dji:GimbalPitchDegree>
        <drone-dji:LRFTargetDistance>0.000</drone-dji:LRFTargetDistance>
        <drone-dji:LRFTargetLat>0.0</drone-dji:LRFTargetLat>
      </rdf:Description></rdf:RDF></x:xmpmeta>"#;
    let m = metadata_from_bytes(&jpeg_with(None, Some(xmp.as_bytes())));
    assert_eq!(m.make.as_deref(), Some("DJI"));
    assert_eq!(m.model.as_deref(), Some("ZH20T"));
    let g = m.gps.unwrap();
    assert_eq!((g.latitude, g.longitude), (Some(-12.5), Some(130.25)));
    assert_eq!(m.gimbal.unwrap().pitch, Some(-90.0));
    // A zero distance is DJI's "no target".
    assert!(m.rangefinder.is_none());
    assert!(
        m.notes.iter().any(|n| n.contains("no target")),
        "{:?}",
        m.notes
    );
}

#[test]
fn malformed_truncated_and_absurd_xmp_is_skipped_with_a_note() {
    let exif = exif_block();
    let broken = DJI_XMP.replace(
        "drone-dji:GpsLatitude=\"+53.4321987\"",
        "drone-dji:GpsLatitude=\"+53.4321987",
    );
    let m = metadata_from_bytes(&jpeg_with(Some(&exif), Some(broken.as_bytes())));
    assert!(
        m.notes.iter().any(|n| n.contains("XMP unreadable")),
        "{:?}",
        m.notes
    );
    // EXIF still stands.
    assert!(close(m.gps.as_ref().unwrap().altitude_m, 48.5, 1e-9));
    assert!(m.gimbal.is_none());

    let cut = &DJI_XMP.as_bytes()[..DJI_XMP.len() / 2];
    let m = metadata_from_bytes(&jpeg_with(Some(&exif), Some(cut)));
    assert!(
        m.notes.iter().any(|n| n.contains("truncated")),
        "{:?}",
        m.notes
    );
    assert_eq!(m.serial.as_deref(), Some("SN12345"));

    let absurd = DJI_XMP
        .replace("+53.4321987", "+153.4")
        .replace("-78.10", "north");
    let m = metadata_from_bytes(&jpeg_with(None, Some(absurd.as_bytes())));
    assert!(
        m.gps.as_ref().map_or(true, |g| g.latitude.is_none()),
        "{:?}",
        m.gps
    );
    assert!(
        m.notes.iter().any(|n| n.contains("outside -90..90")),
        "{:?}",
        m.notes
    );
    assert!(
        m.notes.iter().any(|n| n.contains("GimbalYawDegree")),
        "{:?}",
        m.notes
    );
    assert_eq!(m.gimbal.unwrap().pitch, Some(-6.9));

    let not_utf8 = [DJI_XMP.as_bytes(), b"\xff\xfe"].concat();
    let bad = [b"<x:xmpmeta>\xff\xfe</x:xmpmeta>".as_slice()].concat();
    for x in [
        not_utf8.as_slice(),
        bad.as_slice(),
        b"<x:xmpmeta".as_slice(),
    ] {
        let m = metadata_from_bytes(&jpeg_with(None, Some(x)));
        let _ = m;
    }
}

#[test]
fn every_truncation_of_a_file_reads_without_panicking() {
    let file = jpeg_with(Some(&exif_block()), Some(DJI_XMP.as_bytes()));
    let mut with_gps = 0;
    for n in 0..file.len() {
        let m = metadata_from_bytes(&file[..n]);
        with_gps += m.gps.is_some() as usize;
    }
    // Once the segments are whole, the cut image data does not matter.
    assert!(with_gps > file.len() / 2, "{with_gps} of {}", file.len());
    // Random byte flips inside the metadata.
    let mut s = 0x9e37_79b9_7f4a_7c15u64;
    for _ in 0..2000 {
        let mut f = file.clone();
        for _ in 0..4 {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let i = 2 + (s as usize) % 2400.min(f.len() - 2);
            f[i] = (s >> 32) as u8;
        }
        let _ = metadata_from_bytes(&f);
    }
}

#[test]
fn the_dji_sample_that_kept_its_xmp() {
    let m = read_metadata(&shared_data("dji/DJI_H20T.jpg")).unwrap();
    assert_eq!(m.make.as_deref(), Some("DJI"));
    assert_eq!(m.model.as_deref(), Some("ZH20T"));
    let g = m.gps.unwrap();
    assert_eq!(g.latitude, Some(40.5637811));
    assert_eq!(g.longitude, Some(-79.7649628));
    assert_eq!(g.altitude_m, Some(221.404));
    assert_eq!(g.relative_altitude_m, Some(16.508));
    let gim = m.gimbal.unwrap();
    assert_eq!(
        (gim.yaw, gim.pitch, gim.roll),
        (Some(32.5), Some(-10.5), Some(0.0))
    );
    assert_eq!(m.flight.unwrap().yaw, Some(30.3));
    assert!(close(m.focal_length_mm, 13.5, 1e-9));
    // The _R samples had their XMP stripped: EXIF only, and the GPS block holds no position.
    let r = read_metadata(&shared_data("dji/M3T_0001_R.JPG")).unwrap();
    assert_eq!(r.model.as_deref(), Some("M3T"));
    // Its EXIF BodySerialNumber is "0", which means none (the serial was in the stripped XMP).
    assert_eq!(r.serial, None);
    assert_eq!(r.capture_time.as_deref(), Some("2022-07-23T15:12:19"));
    assert!(!r.capture_is_utc);
}

#[test]
fn info_prints_json() {
    let dir = tempfile::tempdir().unwrap();
    let f = dir.path().join("drone.jpg");
    std::fs::write(&f, jpeg_with(Some(&exif_block()), Some(DJI_XMP.as_bytes()))).unwrap();
    let out = Command::new(bin())
        .args(["info", f.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["kind"], "jpeg");
    assert_eq!(v["metadata"]["rangefinder"]["distance_m"], 21.375);
    assert_eq!(v["metadata"]["capture_time"], "2022-07-23T07:12:22.872778Z");
    let out = Command::new(bin())
        .args(["info", shared_data("dji/H20T_0001_R.JPG").to_str().unwrap()])
        .output()
        .unwrap();
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["kind"], "dji");
    let missing = dir.path().join("none.jpg");
    let out = Command::new(bin())
        .args(["info", missing.to_str().unwrap()])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}

/// Two frames a flight folder would hold, 0.4 s apart by UTCAtExposure, in the same EXIF second.
fn write_frame(dir: &Path, name: &str, utc: &str) {
    let x = DJI_XMP.replace("2022:07:23 07:12:22.872778", utc);
    std::fs::write(
        dir.join(name),
        jpeg_with(Some(&exif_block()), Some(x.as_bytes())),
    )
    .unwrap();
}

#[test]
fn flight_times_use_utc_at_exposure_when_every_frame_has_it() {
    let dir = tempfile::tempdir().unwrap();
    write_frame(dir.path(), "a.jpg", "2022:07:23 07:12:22.100000");
    write_frame(dir.path(), "b.jpg", "2022:07:23 07:12:22.500000");
    let s = irfuse::flight::open_stream(dir.path(), None).unwrap();
    assert_eq!(s.time_source.name(), "xmp-utc");
    let dt = s.frames[1].t - s.frames[0].t;
    assert!((dt - 0.4).abs() < 1e-6, "{dt}");
    // One frame without it: the stream falls back to EXIF (whole seconds + SubSecTimeOriginal).
    std::fs::write(
        dir.path().join("c.jpg"),
        jpeg_with(Some(&exif_block()), None),
    )
    .unwrap();
    let s = irfuse::flight::open_stream(dir.path(), None).unwrap();
    assert_eq!(s.time_source.name(), "exif");
}

/// EXIF with only a wall-clock DateTimeOriginal and SubSecTimeOriginal (no zone tag), as DJI
/// cameras write it.
fn wall_exif(seconds_of_day: f64) -> Vec<u8> {
    let s = seconds_of_day.floor() as u64;
    let ms = ((seconds_of_day - s as f64) * 1000.0).round() as u64;
    let dto = format!(
        "2022:07:23 {:02}:{:02}:{:02}",
        s / 3600,
        s / 60 % 60,
        s % 60
    );
    let mut w = exif::experimental::Writer::new();
    let f = [
        ascii(Tag::Make, "DJI"),
        ascii(Tag::DateTimeOriginal, &dto),
        ascii(Tag::SubSecTimeOriginal, &format!("{ms:03}")),
    ];
    for x in &f {
        w.push_field(x);
    }
    let mut out = std::io::Cursor::new(Vec::new());
    w.write(&mut out, false).unwrap();
    out.into_inner()
}

fn utc_text(seconds_of_day: f64) -> String {
    let s = seconds_of_day.floor() as u64;
    let us = ((seconds_of_day - s as f64) * 1e6).round() as u64;
    format!(
        "2022:07:23 {:02}:{:02}:{:02}.{us:06}",
        s / 3600,
        s / 60 % 60,
        s % 60
    )
}

/// Thermal frames timed by UTCAtExposure (their EXIF on the +02:00 wall clock); RGB frames by
/// EXIF only, on the wall clock `rgb_zone_h` hours from UTC, 50 ms after each thermal frame,
/// plus four frames 62–75 s before the first (the RGB camera started earlier). Irregular
/// intervals, so only the true offset pairs every frame.
fn mixed_flight(dir: &Path, rgb_zone_h: f64) -> (std::path::PathBuf, std::path::PathBuf) {
    let (th, rgb) = (dir.join("thermal"), dir.join("rgb"));
    std::fs::create_dir_all(&th).unwrap();
    std::fs::create_dir_all(&rgb).unwrap();
    let base = 7.0 * 3600.0 + 12.0 * 60.0 + 20.0;
    let offs = [0.0, 1.7, 4.1, 5.0, 8.3, 9.9];
    for (k, o) in offs.iter().enumerate() {
        let utc = base + o;
        let x = DJI_XMP.replace("2022:07:23 07:12:22.872778", &utc_text(utc));
        std::fs::write(
            th.join(format!("T_{k:02}.jpg")),
            jpeg_with(Some(&wall_exif(utc + 7200.0)), Some(x.as_bytes())),
        )
        .unwrap();
        std::fs::write(
            rgb.join(format!("V_{k:02}.jpg")),
            jpeg_with(Some(&wall_exif(utc + 0.05 + rgb_zone_h * 3600.0)), None),
        )
        .unwrap();
    }
    for (k, o) in [-75.0, -71.3, -66.2, -62.0].iter().enumerate() {
        std::fs::write(
            rgb.join(format!("A_{k:02}.jpg")),
            jpeg_with(Some(&wall_exif(base + o + rgb_zone_h * 3600.0)), None),
        )
        .unwrap();
    }
    (th, rgb)
}

fn pairs_right(s: &irfuse::flight::Sync) -> bool {
    s.pairs.len() == 6
        && s.pairs
            .iter()
            .all(|p| p.thermal.name.replace('T', "V") == p.rgb.name)
}

#[test]
fn a_utc_stream_and_a_wall_clock_stream_are_put_on_one_clock() {
    use irfuse::flight::{open_stream, synchronise, zone::align_time_zones, SyncOptions};
    let dir = tempfile::tempdir().unwrap();
    let (th, rgb) = mixed_flight(dir.path(), 2.0);
    let (mut t, mut r) = (
        open_stream(&th, None).unwrap(),
        open_stream(&rgb, None).unwrap(),
    );
    assert_eq!(
        (t.time_source.name(), r.time_source.name()),
        ("xmp-utc", "exif")
    );
    // As they are, the clocks are two hours apart and the search, centred on the difference of
    // the first frames (the RGB camera's early ones), misses the true offset.
    let before = synchronise(&t, &r, &SyncOptions::default());
    assert!(before.as_ref().map_or(true, |s| !pairs_right(s)));
    align_time_zones(&mut t, &mut r, SyncOptions::default().max_offset_s);
    assert!(
        r.notes
            .iter()
            .any(|n| n.contains("converted to UTC with the time zone +02:00")),
        "{:?}",
        r.notes
    );
    let s = synchronise(&t, &r, &SyncOptions::default()).unwrap();
    assert!(pairs_right(&s), "{:?}", s.pairs);
    assert!((s.offset_s - 0.05).abs() < 0.01, "{}", s.offset_s);

    // An RGB camera set to UTC: the streams overlap as they are, nothing is moved.
    let dir = tempfile::tempdir().unwrap();
    let (th, rgb) = mixed_flight(dir.path(), 0.0);
    let (mut t, mut r) = (
        open_stream(&th, None).unwrap(),
        open_stream(&rgb, None).unwrap(),
    );
    let times: Vec<f64> = r.frames.iter().map(|f| f.t).collect();
    align_time_zones(&mut t, &mut r, 30.0);
    assert_eq!(r.frames.iter().map(|f| f.t).collect::<Vec<_>>(), times);
    assert!(
        r.notes.iter().any(|n| n.contains("was not applied")),
        "{:?}",
        r.notes
    );
    assert!(pairs_right(
        &synchronise(&t, &r, &SyncOptions::default()).unwrap()
    ));
}
