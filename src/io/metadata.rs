//! Drone and camera metadata of a frame, read from its EXIF and XMP: position (GPS), gimbal and
//! flight attitude, the laser rangefinder, the capture time (sub-second where the file has it),
//! camera make, model and serial, focal length and focal-plane resolution.
//!
//! DJI drones write most of it twice: rounded in EXIF, fully in XMP (`drone-dji:` namespace:
//! `GpsLatitude`, `AbsoluteAltitude`, `GimbalYawDegree`, `LRFTargetDistance`, `UTCAtExposure`...).
//! XMP wins where both have a value. FLIR cameras and ordinary RGB cameras give EXIF only.
//! Nothing here fails a frame: an unreadable EXIF block or a malformed or truncated XMP packet
//! leaves its fields absent and adds a note saying why. Field names follow the report contract
//! (`inputs.metadata` in README.md).

use crate::io::calendar::calendar_seconds;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::collections::HashMap;
use std::path::Path;

/// Position of the camera (WGS84; degrees signed north and east; metres).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Gps {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub latitude: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub longitude: Option<f64>,
    /// Above sea level (EXIF GPSAltitude, DJI AbsoluteAltitude).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub altitude_m: Option<f64>,
    /// Above the take-off point (DJI RelativeAltitude).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub relative_altitude_m: Option<f64>,
}

/// Yaw, pitch, roll in degrees (DJI: yaw from north, clockwise; pitch negative looking down).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Attitude {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub yaw: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub pitch: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub roll: Option<f64>,
}

/// The laser rangefinder's target: its distance from the camera and its position.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Rangefinder {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub distance_m: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub latitude: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub longitude: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub altitude_m: Option<f64>,
}

/// What a frame says about where, when and with what it was taken.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Metadata {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub make: Option<String>,
    /// The camera model (EXIF Model; DJI: the payload, e.g. "ZH20T", "M3T").
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub model: Option<String>,
    /// The camera's serial number.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub serial: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub drone_model: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub drone_serial: Option<String>,
    /// ISO 8601: UTC ("Z") from DJI's UTCAtExposure; else EXIF DateTimeOriginal with its
    /// sub-seconds and its offset when the file gives one (no zone: the camera's wall clock).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub capture_time: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gps: Option<Gps>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub gimbal: Option<Attitude>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub flight: Option<Attitude>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub rangefinder: Option<Rangefinder>,
    /// EXIF FocalLength (the real one, not the 35 mm equivalent).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub focal_length_mm: Option<f64>,
    /// EXIF FocalLengthIn35mmFormat.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub focal_length_35mm: Option<f64>,
    /// Sensor pixel pitch from EXIF FocalPlaneX/YResolution and their unit (µm).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub pixel_pitch_um: Option<f64>,
    /// What could not be read, and why.
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub notes: Vec<String>,
    /// The capture time in seconds since 1970 (UTC when `capture_is_utc`, else wall clock) and
    /// the finest step it can express.
    #[serde(skip)]
    pub capture_s: Option<(f64, f64)>,
    #[serde(skip)]
    pub capture_is_utc: bool,
}

impl Metadata {
    /// True when nothing but notes was found.
    pub fn is_empty(&self) -> bool {
        Metadata {
            notes: Vec::new(),
            ..self.clone()
        } == Metadata::default()
    }
}

/// Reads the metadata of the file at `path` (an unreadable file is an error; unreadable
/// metadata is a note).
pub fn read_metadata(path: &Path) -> Result<Metadata> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok(metadata_from_bytes(&bytes))
}

/// What `irfuse info FILE` prints: the file, its kind (flir, dji, jpeg, png, tiff, other) and
/// its metadata.
pub fn info_json(path: &Path) -> Result<serde_json::Value> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    if bytes.is_empty() {
        return Err(Error::InvalidInput(format!(
            "{}: empty file",
            path.display()
        )));
    }
    let jpeg = bytes.starts_with(&[0xFF, 0xD8]);
    let kind =
        if bytes.starts_with(b"FFF\0") || (jpeg && crate::io::flir::extract_fff(&bytes).is_ok()) {
            "flir"
        } else if jpeg && crate::io::dji::looks_like_dji(&bytes) {
            "dji"
        } else if jpeg {
            "jpeg"
        } else if bytes.starts_with(b"\x89PNG") {
            "png"
        } else if bytes.starts_with(b"II*\0") || bytes.starts_with(b"MM\0*") {
            "tiff"
        } else {
            "other"
        };
    let m = metadata_from_bytes(&bytes);
    Ok(serde_json::json!({ "file": path, "kind": kind, "metadata": m }))
}

/// The metadata of a file's bytes (JPEG, TIFF, PNG; FLIR and DJI radiometric JPEGs included).
pub fn metadata_from_bytes(bytes: &[u8]) -> Metadata {
    let mut m = Metadata::default();
    read_exif(bytes, &mut m);
    match find_xmp(bytes) {
        XmpPacket::None => {}
        XmpPacket::Truncated => m
            .notes
            .push("XMP packet truncated (no </x:xmpmeta>): XMP fields skipped".into()),
        XmpPacket::Found(x) => match parse_xmp(x) {
            Ok(fields) => apply_xmp(&fields, &mut m),
            Err(e) => m
                .notes
                .push(format!("XMP unreadable ({e}): XMP fields skipped")),
        },
    }
    m
}

/// The XMP packet of a file: a JPEG's APP1 "http://ns.adobe.com/xap/1.0/" segment, or the
/// `<x:xmpmeta>` element wherever it is (PNG iTXt, TIFF tag 700, a damaged JPEG).
enum XmpPacket<'a> {
    None,
    Truncated,
    Found(&'a [u8]),
}

const XMP_APP1: &[u8] = b"http://ns.adobe.com/xap/1.0/\0";

pub(crate) fn xmp_segment(bytes: &[u8]) -> Option<&[u8]> {
    if !bytes.starts_with(&[0xFF, 0xD8]) {
        return None;
    }
    let segs = crate::io::flir::jpeg_segments(bytes).ok()?;
    segs.iter()
        .find(|s| s.marker == 0xE1 && s.payload.starts_with(XMP_APP1))
        .map(|s| &s.payload[XMP_APP1.len()..])
}

fn find_xmp(bytes: &[u8]) -> XmpPacket<'_> {
    let hay = xmp_segment(bytes).unwrap_or(bytes);
    let Some(start) = find(hay, b"<x:xmpmeta") else {
        return XmpPacket::None;
    };
    let end_tag = b"</x:xmpmeta>";
    match find(&hay[start..], end_tag) {
        Some(len) => XmpPacket::Found(&hay[start..start + len + end_tag.len()]),
        None => XmpPacket::Truncated,
    }
}

/// The first occurrence of `needle` in `hay`. A vectorised substring search: the XMP packet is
/// looked for in whole frame files (an 8 MB PNG holds none), where a byte-by-byte window
/// compare took tens of milliseconds per file.
pub(crate) fn find(hay: &[u8], needle: &[u8]) -> Option<usize> {
    memchr::memmem::find(hay, needle)
}

/// Local name → value of every attribute and every text-only element of the packet, outside
/// the RDF and XML namespaces (XMP writes a property either way). The first occurrence wins.
fn parse_xmp(x: &[u8]) -> std::result::Result<HashMap<String, String>, String> {
    let text = std::str::from_utf8(x).map_err(|e| format!("not UTF-8: {e}"))?;
    let doc = roxmltree::Document::parse(text).map_err(|e| e.to_string())?;
    const RDF: &str = "http://www.w3.org/1999/02/22-rdf-syntax-ns#";
    let mut out = HashMap::new();
    for n in doc.descendants().filter(|n| n.is_element()) {
        for a in n.attributes() {
            if a.namespace() != Some(RDF) {
                out.entry(a.name().to_string())
                    .or_insert_with(|| a.value().trim().to_string());
            }
        }
        if n.tag_name().namespace() != Some(RDF) && !n.children().any(|c| c.is_element()) {
            if let Some(t) = n.text().map(str::trim).filter(|t| !t.is_empty()) {
                out.entry(n.tag_name().name().to_string())
                    .or_insert_with(|| t.to_string());
            }
        }
    }
    Ok(out)
}

fn num(fields: &HashMap<String, String>, keys: &[&str], notes: &mut Vec<String>) -> Option<f64> {
    let (k, v) = keys.iter().find_map(|k| fields.get(*k).map(|v| (*k, v)))?;
    match v.parse::<f64>() {
        Ok(x) if x.is_finite() => Some(x),
        _ => {
            notes.push(format!("XMP {k} = {v:?} is not a number: skipped"));
            None
        }
    }
}

fn text(fields: &HashMap<String, String>, key: &str) -> Option<String> {
    fields
        .get(key)
        .map(|v| v.trim().to_string())
        .filter(|v| !v.is_empty() && v != "0")
}

fn lat_ok(v: Option<f64>, what: &str, notes: &mut Vec<String>) -> Option<f64> {
    range_ok(v, -90.0, 90.0, what, notes)
}

fn lon_ok(v: Option<f64>, what: &str, notes: &mut Vec<String>) -> Option<f64> {
    range_ok(v, -180.0, 180.0, what, notes)
}

fn range_ok(v: Option<f64>, lo: f64, hi: f64, what: &str, notes: &mut Vec<String>) -> Option<f64> {
    let v = v?;
    if (lo..=hi).contains(&v) {
        Some(v)
    } else {
        notes.push(format!("{what} {v} is outside {lo}..{hi}: skipped"));
        None
    }
}

fn attitude(y: Option<f64>, p: Option<f64>, r: Option<f64>) -> Option<Attitude> {
    (y.is_some() || p.is_some() || r.is_some()).then_some(Attitude {
        yaw: y,
        pitch: p,
        roll: r,
    })
}

fn apply_xmp(f: &HashMap<String, String>, m: &mut Metadata) {
    let mut notes = Vec::new();
    let n = &mut notes;
    if let Some(v) = text(f, "Make") {
        m.make.get_or_insert(v);
    }
    if let Some(v) = text(f, "Model") {
        m.model.get_or_insert(v);
    }
    if let Some(v) = text(f, "CameraSerialNumber") {
        m.serial.get_or_insert(v);
    }
    m.drone_model = text(f, "DroneModel").or(m.drone_model.take());
    m.drone_serial = text(f, "DroneSerialNumber").or(m.drone_serial.take());
    let lat = lat_ok(
        num(f, &["GpsLatitude", "Latitude"], n),
        "XMP GpsLatitude",
        n,
    );
    // DJI spells it "GpsLongtitude" on several firmware versions.
    let lon = lon_ok(
        num(f, &["GpsLongitude", "GpsLongtitude", "Longitude"], n),
        "XMP GpsLongitude",
        n,
    );
    let abs = num(f, &["AbsoluteAltitude"], n);
    let rel = num(f, &["RelativeAltitude"], n);
    if lat.is_some() || lon.is_some() || abs.is_some() || rel.is_some() {
        let g = m.gps.get_or_insert_with(Gps::default);
        // Both or neither: a latitude from XMP with a longitude from EXIF would be a mixture.
        if lat.is_some() && lon.is_some() {
            g.latitude = lat;
            g.longitude = lon;
        }
        g.altitude_m = abs.or(g.altitude_m);
        g.relative_altitude_m = rel.or(g.relative_altitude_m);
    }
    m.gimbal = attitude(
        num(f, &["GimbalYawDegree"], n),
        num(f, &["GimbalPitchDegree"], n),
        num(f, &["GimbalRollDegree"], n),
    )
    .or(m.gimbal.take());
    m.flight = attitude(
        num(f, &["FlightYawDegree"], n),
        num(f, &["FlightPitchDegree"], n),
        num(f, &["FlightRollDegree"], n),
    )
    .or(m.flight.take());
    let d = num(f, &["LRFTargetDistance"], n);
    let rlat = lat_ok(num(f, &["LRFTargetLat"], n), "XMP LRFTargetLat", n);
    let rlon = lon_ok(num(f, &["LRFTargetLon"], n), "XMP LRFTargetLon", n);
    let ralt = num(f, &["LRFTargetAbsAlt", "LRFTargetAlt"], n);
    if d.is_some() || rlat.is_some() {
        // DJI writes 0 for every field when the laser found no target.
        let status = f.get("LRFStatus").map(String::as_str);
        match d {
            Some(d) if d > 0.0 && status.map_or(true, |s| s.eq_ignore_ascii_case("normal")) => {
                let placed = rlat.is_some_and(|v| v != 0.0) || rlon.is_some_and(|v| v != 0.0);
                m.rangefinder = Some(Rangefinder {
                    distance_m: Some(d),
                    latitude: rlat.filter(|_| placed),
                    longitude: rlon.filter(|_| placed),
                    altitude_m: ralt.filter(|_| placed),
                });
            }
            _ => n.push(format!(
                "rangefinder: no target (LRFTargetDistance {}{})",
                d.map_or("absent".into(), |d| d.to_string()),
                status.map_or(String::new(), |s| format!(", LRFStatus {s}"))
            )),
        }
    }
    if let Some(u) = f.get("UTCAtExposure") {
        match parse_calendar(u) {
            Some((t, res, iso)) => {
                m.capture_time = Some(format!("{iso}Z"));
                m.capture_s = Some((t, res));
                m.capture_is_utc = true;
            }
            None => n.push(format!(
                "XMP UTCAtExposure {u:?} is not a date and time: skipped"
            )),
        }
    }
    m.notes.extend(notes);
}

/// `YYYY:MM:DD HH:MM:SS[.ffffff]` (also `-` in the date and `T` between): seconds since 1970
/// on that clock, the step the fraction can express, and the ISO 8601 text without a zone.
pub fn parse_calendar(s: &str) -> Option<(f64, f64, String)> {
    let s = s.trim();
    let b = s.as_bytes();
    let d = |i: usize, n: usize| -> Option<u32> {
        let t = b.get(i..i + n)?;
        t.iter()
            .all(u8::is_ascii_digit)
            .then(|| t.iter().fold(0u32, |a, &c| a * 10 + (c - b'0') as u32))
    };
    let sep = |i: usize, ok: &[u8]| b.get(i).is_some_and(|c| ok.contains(c));
    if !(sep(4, b":-") && sep(7, b":-") && sep(10, b" T") && sep(13, b":") && sep(16, b":")) {
        return None;
    }
    let (y, mo, da, h, mi, se) = (
        d(0, 4)?,
        d(5, 2)?,
        d(8, 2)?,
        d(11, 2)?,
        d(14, 2)?,
        d(17, 2)?,
    );
    let base = calendar_seconds(y as i64, mo, da, h, mi, se)?;
    let rest = &s[19..];
    let (frac, res, frac_text) = match rest.strip_prefix('.') {
        Some(f) => {
            let n = f.bytes().take_while(u8::is_ascii_digit).count();
            if n == 0 || n != f.len() {
                return None;
            }
            let n9 = n.min(9);
            let v: f64 = format!("0.{}", &f[..n9]).parse().ok()?;
            (v, 10f64.powi(-(n9 as i32)), format!(".{}", &f[..n9]))
        }
        None if rest.is_empty() => (0.0, 1.0, String::new()),
        None => return None,
    };
    Some((
        base + frac,
        res,
        format!("{y:04}-{mo:02}-{da:02}T{h:02}:{mi:02}:{se:02}{frac_text}"),
    ))
}

fn read_exif(bytes: &[u8], m: &mut Metadata) {
    let exif = match exif::Reader::new().read_from_container(&mut std::io::Cursor::new(bytes)) {
        Ok(x) => x,
        Err(exif::Error::NotFound(_)) => return,
        Err(e) => {
            m.notes
                .push(format!("EXIF unreadable ({e}): EXIF fields skipped"));
            return;
        }
    };
    use exif::{In, Tag, Value};
    let field = |t: Tag| exif.get_field(t, In::PRIMARY);
    let ascii = |t: Tag| -> Option<String> {
        match &field(t)?.value {
            Value::Ascii(v) => {
                let s = String::from_utf8_lossy(v.first()?)
                    .trim_matches(['\0', ' '])
                    .to_string();
                (!s.is_empty()).then_some(s)
            }
            _ => None,
        }
    };
    let rationals = |t: Tag| -> Option<Vec<f64>> {
        match &field(t)?.value {
            Value::Rational(v) => Some(v.iter().map(|r| r.to_f64()).collect()),
            Value::SRational(v) => Some(v.iter().map(|r| r.to_f64()).collect()),
            _ => None,
        }
    };
    let uint = |t: Tag| field(t).and_then(|f| f.value.get_uint(0));
    m.make = ascii(Tag::Make);
    m.model = ascii(Tag::Model);
    m.serial = ascii(Tag::BodySerialNumber).filter(|s| s != "0");
    let notes = &mut m.notes;
    let dms = |t: Tag, r: Tag, neg: u8| -> Option<f64> {
        let v = rationals(t)?;
        if v.len() != 3 || v.iter().any(|x| !x.is_finite()) {
            return None;
        }
        let deg = v[0] + v[1] / 60.0 + v[2] / 3600.0;
        let sign = match ascii(r) {
            Some(s) if s.as_bytes().first() == Some(&neg) => -1.0,
            _ => 1.0,
        };
        Some(sign * deg)
    };
    let lat = lat_ok(
        dms(Tag::GPSLatitude, Tag::GPSLatitudeRef, b'S'),
        "EXIF GPSLatitude",
        notes,
    );
    let lon = lon_ok(
        dms(Tag::GPSLongitude, Tag::GPSLongitudeRef, b'W'),
        "EXIF GPSLongitude",
        notes,
    );
    let alt = rationals(Tag::GPSAltitude)
        .and_then(|v| v.first().copied())
        .filter(|v| v.is_finite())
        .map(|a| {
            if uint(Tag::GPSAltitudeRef) == Some(1) {
                -a
            } else {
                a
            }
        });
    // DJI's EXIF carries the GPS refs with zero coordinates when the position was stripped.
    let placed = lat.zip(lon).filter(|(a, b)| *a != 0.0 || *b != 0.0);
    if placed.is_some() || alt.is_some() {
        m.gps = Some(Gps {
            latitude: placed.map(|p| p.0),
            longitude: placed.map(|p| p.1),
            altitude_m: alt,
            relative_altitude_m: None,
        });
    }
    m.focal_length_mm = rationals(Tag::FocalLength)
        .and_then(|v| v.first().copied())
        .filter(|v| v.is_finite() && *v > 0.0);
    m.focal_length_35mm = uint(Tag::FocalLengthIn35mmFilm)
        .map(|v| v as f64)
        .filter(|v| *v > 0.0);
    // Pixels per unit of the focal plane; unit 2 inch, 3 cm, 4 mm, 5 µm (EXIF 2.3 / DNG).
    let per_unit_um = match uint(Tag::FocalPlaneResolutionUnit).unwrap_or(2) {
        2 => Some(25_400.0),
        3 => Some(10_000.0),
        4 => Some(1_000.0),
        5 => Some(1.0),
        _ => None,
    };
    let res = rationals(Tag::FocalPlaneXResolution).and_then(|v| v.first().copied());
    m.pixel_pitch_um = per_unit_um
        .zip(res)
        .filter(|(_, r)| r.is_finite() && *r > 0.0)
        .map(|(u, r)| u / r);
    if let Some(dto) = ascii(Tag::DateTimeOriginal) {
        match parse_calendar(&dto) {
            Some((t, res, iso)) => {
                let sub = ascii(Tag::SubSecTimeOriginal)
                    .map(|s| {
                        s.chars()
                            .take_while(char::is_ascii_digit)
                            .take(9)
                            .collect::<String>()
                    })
                    .filter(|s| !s.is_empty());
                let (mut t, mut res, mut iso) = (t, res, iso);
                if let Some(s) = &sub {
                    t += format!("0.{s}").parse::<f64>().unwrap_or(0.0);
                    res = 10f64.powi(-(s.len() as i32));
                    iso.push('.');
                    iso.push_str(s);
                }
                let off = ascii(Tag::OffsetTimeOriginal)
                    .or_else(|| ascii(Tag::OffsetTime))
                    .and_then(|o| parse_offset(&o).map(|min| (o, min)));
                let utc = off.is_some();
                if let Some((o, min)) = off {
                    t -= min as f64 * 60.0;
                    iso.push_str(o.trim());
                }
                m.capture_time = Some(iso);
                m.capture_s = Some((t, res));
                m.capture_is_utc = utc;
            }
            None => m.notes.push(format!(
                "EXIF DateTimeOriginal {dto:?} is not a date and time: skipped"
            )),
        }
    }
}

/// `+HH:MM` / `-HH:MM` in minutes.
fn parse_offset(s: &str) -> Option<i32> {
    let b = s.trim().as_bytes();
    if b.len() != 6 || b[3] != b':' {
        return None;
    }
    let sign = match b[0] {
        b'+' => 1,
        b'-' => -1,
        _ => return None,
    };
    let h: i32 = std::str::from_utf8(&b[1..3]).ok()?.parse().ok()?;
    let mi: i32 = std::str::from_utf8(&b[4..6]).ok()?.parse().ok()?;
    (h <= 14 && mi < 60).then_some(sign * (h * 60 + mi))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn find_is_the_first_occurrence() {
        let naive = |h: &[u8], n: &[u8]| h.windows(n.len()).position(|w| w == n);
        let mut r = crate::rng::SplitMix64::new(17);
        let needle = b"<x:xmpmeta";
        for len in [0usize, 9, 10, 11, 100, 5000] {
            // Few symbols, so partial matches and repeats are common.
            let mut hay: Vec<u8> = (0..len)
                .map(|_| b"<x:m"[r.next_u64() as usize % 4])
                .collect();
            assert_eq!(find(&hay, needle), naive(&hay, needle), "{len}");
            for _ in 0..3 {
                if len >= needle.len() {
                    let at = r.next_u64() as usize % (len - needle.len() + 1);
                    hay[at..at + needle.len()].copy_from_slice(needle);
                    assert_eq!(find(&hay, needle), naive(&hay, needle), "{len} at {at}");
                }
            }
        }
        assert_eq!(find(b"ab", b"abc"), None);
    }

    #[test]
    fn calendar_texts() {
        let (t, r, iso) = parse_calendar("2022:07:23 07:12:22.872778").unwrap();
        assert_eq!(iso, "2022-07-23T07:12:22.872778");
        assert!((t - (1_658_560_342.0 + 0.872778)).abs() < 1e-6, "{t}");
        assert!((r - 1e-6).abs() < 1e-12);
        assert_eq!(
            parse_calendar("2021-05-28 10:33:46").unwrap().2,
            "2021-05-28T10:33:46"
        );
        assert!(parse_calendar("2021:13:28 10:33:46").is_none());
        assert!(parse_calendar("2021:05:28 10:33").is_none());
        assert!(parse_calendar("2021:05:28 10:33:46.").is_none());
        assert!(parse_calendar("2021:05:28 10:33:46.5x").is_none());
        assert!(parse_calendar("").is_none());
        assert_eq!(parse_offset("+08:00"), Some(480));
        assert_eq!(parse_offset("-03:30"), Some(-210));
        assert_eq!(parse_offset("08:00"), None);
    }
}
