//! FLIR radiometric files in pure Rust: radiometric JPEGs (the FFF payload split over APP1
//! "FLIR\0" segments) and bare FFF frames (`.fff`).
//!
//! Layout, as published in ExifTool's FLIR tag tables (learnt from, not copied):
//! - APP1 payload: `"FLIR\0"`, a byte (1), the chunk index, the last chunk index, then up to
//!   65 526 bytes of the FFF stream. Chunks are concatenated in index order.
//! - FFF header (0x40 bytes): magic `"FFF\0"` (or `"AFF\0"`), creator `[16]`, version u32 at
//!   0x14 (100..199: that is how the header's byte order is detected; JPEGs are usually
//!   big-endian, DJI Zenmuse payloads little-endian), directory offset u32 at 0x18, entry count
//!   u32 at 0x1c.
//! - Directory entry (0x20 bytes): type u16, subtype u16, version u32, id u32, offset u32 (from
//!   the start of the FFF stream), length u32, ...
//! - Each record carries its own byte order: its first u16 is a small marker (2 or 3), so a
//!   value ≥ 0x100 means the record is in the other order. Real files mix orders (a big-endian
//!   header with little-endian records), which is why this is checked per record.
//!
//! - FLIR SEQ (and CSQ) videos are FFF frames one after another, each with offsets from its
//!   own start; a frame ends where its directory and its last record end
//!   ([`fff_frames`]). CSQ frames hold JPEG-LS compressed raw data, which is detected and
//!   refused with a clear error: there is no JPEG-LS decoder here.
//!
//! Record types used here: 1 raw thermal frame, 14 embedded visible image, 32 camera info
//! (Planck and atmosphere constants), 42 picture-in-picture alignment. Others (33 measurement
//! tools, 34 palette, 43 GPS, 46 parameter text, ...) are listed in [`FlirFile::records`] only.

use std::io::Cursor;
use std::path::Path;

use crate::geometry::Homography;
use serde::Serialize;

use crate::error::{Error, Result};
use crate::image::{Gray16, Rgb8};

/// Record type numbers in the FFF directory.
pub mod record_type {
    pub const RAW_DATA: u16 = 1;
    pub const EMBEDDED_IMAGE: u16 = 14;
    pub const CAMERA_INFO: u16 = 32;
    pub const MEASUREMENT_INFO: u16 = 33;
    pub const PALETTE_INFO: u16 = 34;
    pub const PIP: u16 = 42;
    pub const GPS_INFO: u16 = 43;
}

/// Largest raw/visible frame side accepted; far above any FLIR sensor, small enough that a
/// corrupted header cannot make the decoder allocate gigabytes.
const MAX_SIDE: usize = 16_384;

/// Camera constants from the camera-info record (type 32). Temperatures are in °C (the file
/// stores kelvin), humidity as a fraction 0..1 (files store either a fraction or a percent).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct CameraInfo {
    pub emissivity: f64,
    pub object_distance_m: f64,
    pub reflected_temp_c: f64,
    pub atmospheric_temp_c: f64,
    pub ir_window_temp_c: f64,
    pub ir_window_transmission: f64,
    pub relative_humidity: f64,
    pub planck_r1: f64,
    pub planck_r2: f64,
    pub planck_b: f64,
    pub planck_f: f64,
    pub planck_o: f64,
    pub atm_alpha1: f64,
    pub atm_alpha2: f64,
    pub atm_beta1: f64,
    pub atm_beta2: f64,
    pub atm_x: f64,
    pub camera_model: String,
    pub lens_model: String,
}

/// Picture-in-picture record (type 42): the camera's own thermal↔visible alignment.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct PipInfo {
    /// Visible field of view relative to the thermal one (> 1: the visible sees more).
    pub real2ir: f64,
    /// Shift of the thermal field's centre from the visible image centre, in visible pixels.
    pub offset_x: i32,
    pub offset_y: i32,
    /// Crop of the radiometric image shown in PiP mode, in thermal pixels (inclusive).
    pub pip_x1: i32,
    pub pip_x2: i32,
    pub pip_y1: i32,
    pub pip_y2: i32,
}

/// One directory entry, kept so that callers can see what a file holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct RecordEntry {
    pub kind: u16,
    pub subtype: u16,
    pub offset: u32,
    pub length: u32,
}

/// Everything irfuse uses from one FLIR file.
#[derive(Clone, Debug)]
pub struct FlirFile {
    /// Raw sensor counts (before the Planck chain), row-major.
    pub raw: Gray16,
    pub camera: CameraInfo,
    /// The embedded visible photo, when the camera stored one.
    pub visible: Option<Rgb8>,
    pub pip: Option<PipInfo>,
    /// The FFF creator string (e.g. "ATAU_RBFO" for DJI Zenmuse cores), trimmed.
    pub creator: String,
    pub records: Vec<RecordEntry>,
    /// Problems with optional parts (visible image, PiP) that did not stop the parse.
    pub warnings: Vec<String>,
}

/// Bounds-checked reader over one record in one byte order. Every read names the field, so a
/// truncated file says what it lacks.
#[derive(Clone, Copy)]
struct Rec<'a> {
    b: &'a [u8],
    le: bool,
    what: &'static str,
}

impl<'a> Rec<'a> {
    /// Picks the record's byte order from its leading marker.
    fn with_marker(b: &'a [u8], what: &'static str) -> Result<Self> {
        if b.len() < 2 {
            return Err(trunc(what, "byte-order marker", 0, b.len()));
        }
        let be = u16::from_be_bytes([b[0], b[1]]);
        Ok(Rec {
            b,
            le: be >= 0x100,
            what,
        })
    }

    fn bytes<const N: usize>(&self, off: usize, field: &str) -> Result<[u8; N]> {
        match self.b.get(off..off + N) {
            Some(s) => {
                let mut a = [0u8; N];
                a.copy_from_slice(s);
                Ok(a)
            }
            None => Err(trunc(self.what, field, off, self.b.len())),
        }
    }

    fn u16(&self, off: usize, field: &str) -> Result<u16> {
        let a = self.bytes::<2>(off, field)?;
        Ok(if self.le {
            u16::from_le_bytes(a)
        } else {
            u16::from_be_bytes(a)
        })
    }

    fn i16(&self, off: usize, field: &str) -> Result<i16> {
        Ok(self.u16(off, field)? as i16)
    }

    fn u32(&self, off: usize, field: &str) -> Result<u32> {
        let a = self.bytes::<4>(off, field)?;
        Ok(if self.le {
            u32::from_le_bytes(a)
        } else {
            u32::from_be_bytes(a)
        })
    }

    fn i32(&self, off: usize, field: &str) -> Result<i32> {
        Ok(self.u32(off, field)? as i32)
    }

    fn f32(&self, off: usize, field: &str) -> Result<f64> {
        Ok(f32::from_bits(self.u32(off, field)?) as f64)
    }

    fn string(&self, off: usize, len: usize) -> String {
        let s = self
            .b
            .get(off..(off + len).min(self.b.len()))
            .unwrap_or(&[]);
        let end = s.iter().position(|&c| c == 0).unwrap_or(s.len());
        String::from_utf8_lossy(&s[..end]).trim().to_string()
    }
}

fn trunc(what: &str, field: &str, off: usize, have: usize) -> Error {
    Error::InvalidInput(format!(
        "FLIR {what} truncated: {field} at byte {off} but the record has {have} bytes"
    ))
}

fn bad(msg: impl Into<String>) -> Error {
    Error::InvalidInput(format!("FLIR: {}", msg.into()))
}

/// Reassembles the FFF stream from the APP1 "FLIR\0" segments of a JPEG.
pub fn extract_fff(jpeg: &[u8]) -> Result<Vec<u8>> {
    if jpeg.len() < 4 || jpeg[0] != 0xFF || jpeg[1] != 0xD8 {
        return Err(bad("not a JPEG (no SOI marker) and not an FFF file"));
    }
    let mut chunks: Vec<Option<&[u8]>> = Vec::new();
    let mut last_index: Option<u8> = None;
    for seg in jpeg_segments(jpeg)? {
        if seg.marker != 0xE1 || seg.payload.len() < 8 || &seg.payload[..5] != b"FLIR\0" {
            continue;
        }
        let (idx, last) = (seg.payload[6], seg.payload[7]);
        match last_index {
            None => {
                last_index = Some(last);
                chunks = vec![None; last as usize + 1];
            }
            Some(l) if l != last => {
                return Err(bad(format!(
                    "APP1 chunk {idx} says there are {} chunks, an earlier one said {}",
                    last as usize + 1,
                    l as usize + 1
                )))
            }
            _ => {}
        }
        let slot = chunks.get_mut(idx as usize).ok_or_else(|| {
            bad(format!(
                "APP1 chunk index {idx} beyond the last index {last}"
            ))
        })?;
        // A repeated index is kept at its first occurrence: later copies are usually edits by
        // tools that appended rather than replaced.
        if slot.is_none() {
            *slot = Some(&seg.payload[8..]);
        }
    }
    if chunks.is_empty() {
        return Err(bad(
            "no APP1 \"FLIR\" segments: this JPEG carries no FLIR thermal data",
        ));
    }
    let n = chunks.len();
    let mut out = Vec::new();
    for (i, c) in chunks.into_iter().enumerate() {
        match c {
            Some(c) => out.extend_from_slice(c),
            None => return Err(bad(format!("APP1 chunk {i} of {n} is missing"))),
        }
    }
    Ok(out)
}

/// One JPEG marker segment before the scan data.
pub(crate) struct Segment<'a> {
    pub marker: u8,
    pub payload: &'a [u8],
}

/// Walks the marker segments up to the first SOS. A segment running past the end of the file
/// is an error (the file was cut), not silently shortened.
pub(crate) fn jpeg_segments(b: &[u8]) -> Result<Vec<Segment<'_>>> {
    let mut out = Vec::new();
    let mut i = 2;
    loop {
        if i >= b.len() {
            return Ok(out);
        }
        if b[i] != 0xFF {
            return Err(bad(format!("JPEG marker expected at byte {i}")));
        }
        // Fill bytes (0xFF 0xFF ...) may precede a marker.
        let mut j = i + 1;
        while j < b.len() && b[j] == 0xFF {
            j += 1;
        }
        let Some(&m) = b.get(j) else {
            return Ok(out);
        };
        if m == 0xD8 || m == 0x01 || (0xD0..=0xD7).contains(&m) {
            i = j + 1;
            continue;
        }
        if m == 0xD9 {
            return Ok(out);
        }
        let len = match b.get(j + 1..j + 3) {
            Some(s) => u16::from_be_bytes([s[0], s[1]]) as usize,
            None => {
                return Err(bad(format!(
                    "JPEG segment 0x{m:02X} header cut at byte {j}"
                )))
            }
        };
        if len < 2 {
            return Err(bad(format!("JPEG segment 0x{m:02X} has length {len}")));
        }
        let Some(payload) = b.get(j + 3..j + 1 + len) else {
            return Err(bad(format!(
                "JPEG segment 0x{m:02X} at byte {j} needs {len} bytes, the file ends first"
            )));
        };
        out.push(Segment { marker: m, payload });
        if m == 0xDA {
            return Ok(out);
        }
        i = j + 1 + len;
    }
}

/// Parses a FLIR radiometric JPEG, or a bare FFF stream (recognised by its magic).
pub fn parse_flir_jpeg(bytes: &[u8]) -> Result<FlirFile> {
    if bytes.starts_with(b"FFF\0") || bytes.starts_with(b"AFF\0") {
        return parse_fff(bytes);
    }
    let fff = extract_fff(bytes)?;
    parse_fff(&fff)
}

/// Most frames [`fff_frames`] will walk: far beyond any real recording, a bound for hostile input.
const MAX_FRAMES: usize = 1 << 20;

/// Byte length of the FFF frame starting at `f[0]`, from its header and directory: where the
/// directory and the last record end. None if the header is not a valid FFF header.
fn fff_frame_len(f: &[u8]) -> Option<usize> {
    if f.len() < 0x40 || (&f[..4] != b"FFF\0" && &f[..4] != b"AFF\0") {
        return None;
    }
    let rd = |off: usize, le: bool| {
        let b = [f[off], f[off + 1], f[off + 2], f[off + 3]];
        if le {
            u32::from_le_bytes(b)
        } else {
            u32::from_be_bytes(b)
        }
    };
    let le = !(100..200).contains(&rd(0x14, false));
    if !(100..200).contains(&rd(0x14, le)) {
        return None;
    }
    let (dir_off, n) = (rd(0x18, le) as usize, rd(0x1c, le) as usize);
    let dir_end = dir_off.checked_add(n.checked_mul(0x20)?)?;
    let dir = f.get(dir_off..dir_end)?;
    let mut end = dir_end.max(0x40);
    for e in dir.chunks_exact(0x20) {
        let r16 = if le {
            u16::from_le_bytes([e[0], e[1]])
        } else {
            u16::from_be_bytes([e[0], e[1]])
        };
        if r16 == 0 {
            continue;
        }
        let r32 = |o: usize| {
            let b = [e[o], e[o + 1], e[o + 2], e[o + 3]];
            if le {
                u32::from_le_bytes(b)
            } else {
                u32::from_be_bytes(b)
            }
        };
        end = end.max((r32(0x0c) as usize).checked_add(r32(0x10) as usize)?);
    }
    Some(end)
}

/// The byte ranges of the FFF frames in a stream: one for a `.fff` file or a JPEG payload,
/// one per frame for a FLIR SEQ/CSQ video. Frames follow each other; padding between them is
/// skipped by looking for the next valid header. A stream whose first header cannot be walked
/// is returned whole, so that [`parse_fff`] names what is wrong with it; a last frame that
/// runs past the end of the file is kept (its parse reports the truncation).
pub fn fff_frames(f: &[u8]) -> Vec<std::ops::Range<usize>> {
    let mut out = Vec::new();
    let mut o = 0usize;
    while o + 0x40 <= f.len() && out.len() < MAX_FRAMES {
        let Some(len) = fff_frame_len(&f[o..]) else {
            if out.is_empty() {
                break;
            }
            // Padding or trailing bytes: the next valid header, if any.
            match (o + 1..f.len().saturating_sub(0x40 - 1))
                .find(|&i| f[i..].starts_with(b"FFF\0") && fff_frame_len(&f[i..]).is_some())
            {
                Some(i) => {
                    o = i;
                    continue;
                }
                None => break,
            }
        };
        out.push(o..(o + len).min(f.len()));
        o += len;
    }
    if out.is_empty() {
        out.push(0..f.len());
    }
    out
}

/// Parses frame `index` of a FLIR file (JPEG, `.fff`, or a SEQ/CSQ sequence); also returns how
/// many frames the file holds (1 for a JPEG).
pub fn parse_flir_frame(bytes: &[u8], index: usize) -> Result<(FlirFile, usize)> {
    if !(bytes.starts_with(b"FFF\0") || bytes.starts_with(b"AFF\0")) {
        if index != 0 {
            return Err(bad(format!(
                "frame {index}: a radiometric JPEG holds one frame (frame 0)"
            )));
        }
        return Ok((parse_flir_jpeg(bytes)?, 1));
    }
    let frames = fff_frames(bytes);
    let Some(r) = frames.get(index) else {
        return Err(bad(format!(
            "frame {index}: the sequence has {} frame{} (0..={})",
            frames.len(),
            if frames.len() == 1 { "" } else { "s" },
            frames.len() - 1
        )));
    };
    parse_fff(&bytes[r.clone()]).map(|f| (f, frames.len()))
}

/// Reads a FLIR JPEG or FFF file; errors name the file.
pub fn read_flir(path: impl AsRef<Path>) -> Result<FlirFile> {
    let path = path.as_ref();
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    parse_flir_jpeg(&bytes).map_err(|e| match e {
        Error::InvalidInput(reason) => Error::Decode {
            path: path.to_path_buf(),
            reason,
        },
        other => other,
    })
}

/// Parses an FFF stream (the reassembled JPEG payload or a `.fff` file).
pub fn parse_fff(f: &[u8]) -> Result<FlirFile> {
    if f.len() < 0x40 {
        return Err(bad(format!(
            "FFF header needs 64 bytes, the stream has {}",
            f.len()
        )));
    }
    if &f[..4] != b"FFF\0" && &f[..4] != b"AFF\0" {
        return Err(bad(
            "FFF magic \"FFF\\0\" missing at the start of the payload",
        ));
    }
    let mut hdr = Rec {
        b: &f[..0x40],
        le: false,
        what: "FFF header",
    };
    let ver = hdr.u32(0x14, "version")?;
    if !(100..200).contains(&ver) {
        hdr.le = true;
        let v2 = hdr.u32(0x14, "version")?;
        if !(100..200).contains(&v2) {
            return Err(bad(format!(
                "unsupported FFF version (0x{ver:08x} read big-endian)"
            )));
        }
    }
    let creator = hdr.string(4, 16);
    let dir_off = hdr.u32(0x18, "directory offset")? as usize;
    let n = hdr.u32(0x1c, "directory entry count")? as usize;
    let dir = n
        .checked_mul(0x20)
        .and_then(|len| f.get(dir_off..dir_off.checked_add(len)?))
        .ok_or_else(|| {
            bad(format!(
                "FFF record directory ({n} entries at byte {dir_off}) runs past the end of the \
                 {}-byte stream",
                f.len()
            ))
        })?;
    let mut records = Vec::new();
    for e in dir.chunks_exact(0x20) {
        let r = Rec {
            b: e,
            le: hdr.le,
            what: "FFF directory entry",
        };
        let kind = r.u16(0, "type")?;
        if kind == 0 {
            continue;
        }
        records.push(RecordEntry {
            kind,
            subtype: r.u16(2, "subtype")?,
            offset: r.u32(0x0c, "offset")?,
            length: r.u32(0x10, "length")?,
        });
    }
    let body = |kind: u16| -> Option<Result<&[u8]>> {
        let e = records.iter().find(|r| r.kind == kind)?;
        let start = e.offset as usize;
        Some(
            start
                .checked_add(e.length as usize)
                .and_then(|end| f.get(start..end))
                .ok_or_else(|| {
                    bad(format!(
                        "record type {kind} ({} bytes at byte {start}) runs past the end of the \
                         {}-byte FFF stream (truncated file?)",
                        e.length,
                        f.len()
                    ))
                }),
        )
    };
    let raw_rec = body(record_type::RAW_DATA)
        .ok_or_else(|| bad("no raw thermal data record (type 1) in the FFF directory"))??;
    let raw = parse_raw(raw_rec)?;
    let cam_rec = body(record_type::CAMERA_INFO)
        .ok_or_else(|| bad("no camera info record (type 32): no Planck constants"))??;
    let camera = parse_camera_info(cam_rec)?;

    let mut warnings = Vec::new();
    let visible = match body(record_type::EMBEDDED_IMAGE) {
        None => None,
        Some(Err(e)) => {
            warnings.push(e.to_string());
            None
        }
        Some(Ok(b)) => match parse_embedded_image(b) {
            Ok(v) => Some(v),
            Err(e) => {
                warnings.push(e.to_string());
                None
            }
        },
    };
    let pip = match body(record_type::PIP) {
        None => None,
        Some(Err(e)) => {
            warnings.push(e.to_string());
            None
        }
        Some(Ok(b)) => match parse_pip(b) {
            Ok(p) => Some(p),
            Err(e) => {
                warnings.push(e.to_string());
                None
            }
        },
    };
    Ok(FlirFile {
        raw,
        camera,
        visible,
        pip,
        creator,
        records,
        warnings,
    })
}

/// Decoder limits for images embedded in untrusted files.
fn limits() -> image::Limits {
    let mut l = image::Limits::default();
    l.max_image_width = Some(MAX_SIDE as u32);
    l.max_image_height = Some(MAX_SIDE as u32);
    l.max_alloc = Some(512 << 20);
    l
}

fn decode_embedded(
    data: &[u8],
    fmt: image::ImageFormat,
    what: &str,
) -> Result<image::DynamicImage> {
    let mut r = image::ImageReader::with_format(Cursor::new(data), fmt);
    r.limits(limits());
    r.decode()
        .map_err(|e| bad(format!("{what}: cannot decode the embedded {fmt:?}: {e}")))
}

fn is_jpeg(b: &[u8]) -> bool {
    b.starts_with(&[0xFF, 0xD8, 0xFF])
}

/// Raw thermal record: marker, width u16 at 2, height u16 at 4, image from byte 0x20 as a PNG
/// (16-bit samples stored little-endian, against the PNG spec) or as bare 16-bit samples in
/// the record's byte order.
fn parse_raw(b: &[u8]) -> Result<Gray16> {
    const WHAT: &str = "raw data record (type 1)";
    let r = Rec::with_marker(b, WHAT)?;
    let w = r.u16(2, "width")? as usize;
    let h = r.u16(4, "height")? as usize;
    let data = b
        .get(0x20..)
        .ok_or_else(|| trunc(WHAT, "image data", 0x20, b.len()))?;
    if data.starts_with(&[0xFF, 0xD8, 0xFF, 0xF7]) {
        return Err(bad(format!(
            "{WHAT}: the frame is JPEG-LS compressed (as in FLIR CSQ videos); irfuse has no \
             JPEG-LS decoder, so CSQ files are not supported (FLIR SEQ files are)"
        )));
    }
    if is_jpeg(data) {
        return Err(bad(format!(
            "{WHAT}: the frame is JPEG compressed, a raw-data encoding irfuse does not read"
        )));
    }
    if crate::io::png_read::is_png(data) {
        let img = decode_embedded(data, image::ImageFormat::Png, WHAT)?;
        if img.color() != image::ColorType::L16 {
            return Err(bad(format!(
                "{WHAT}: the embedded PNG is {:?}, expected 16-bit gray",
                img.color()
            )));
        }
        let g = img.into_luma16();
        let (pw, ph) = (g.width() as usize, g.height() as usize);
        if pw == 0 || ph == 0 {
            return Err(bad(format!("{WHAT}: the embedded PNG is empty")));
        }
        let px: Vec<u16> = g.into_raw().into_iter().map(u16::swap_bytes).collect();
        return Ok(Gray16::from_vec(pw, ph, px));
    }
    if w == 0 || h == 0 || w > MAX_SIDE || h > MAX_SIDE {
        return Err(bad(format!("{WHAT}: implausible frame size {w}x{h}")));
    }
    let need = w * h * 2;
    let px = data
        .get(..need)
        .ok_or_else(|| trunc(WHAT, "16-bit samples", 0x20 + need, b.len()))?;
    let v = px
        .chunks_exact(2)
        .map(|c| {
            if r.le {
                u16::from_le_bytes([c[0], c[1]])
            } else {
                u16::from_be_bytes([c[0], c[1]])
            }
        })
        .collect();
    Ok(Gray16::from_vec(w, h, v))
}

fn parse_camera_info(b: &[u8]) -> Result<CameraInfo> {
    let r = Rec::with_marker(b, "camera info record (type 32)")?;
    let k = |off, f| -> Result<f64> { Ok(r.f32(off, f)? - 273.15) };
    let rh = r.f32(0x3c, "RelativeHumidity")?;
    Ok(CameraInfo {
        emissivity: r.f32(0x20, "Emissivity")?,
        object_distance_m: r.f32(0x24, "ObjectDistance")?,
        reflected_temp_c: k(0x28, "ReflectedApparentTemperature")?,
        atmospheric_temp_c: k(0x2c, "AtmosphericTemperature")?,
        ir_window_temp_c: k(0x30, "IRWindowTemperature")?,
        ir_window_transmission: r.f32(0x34, "IRWindowTransmission")?,
        // Some cameras write a percent, most a fraction; no real humidity fraction exceeds 2.
        relative_humidity: if rh > 2.0 { rh / 100.0 } else { rh },
        planck_r1: r.f32(0x58, "PlanckR1")?,
        planck_b: r.f32(0x5c, "PlanckB")?,
        planck_f: r.f32(0x60, "PlanckF")?,
        atm_alpha1: r.f32(0x70, "AtmosphericTransAlpha1")?,
        atm_alpha2: r.f32(0x74, "AtmosphericTransAlpha2")?,
        atm_beta1: r.f32(0x78, "AtmosphericTransBeta1")?,
        atm_beta2: r.f32(0x7c, "AtmosphericTransBeta2")?,
        atm_x: r.f32(0x80, "AtmosphericTransX")?,
        planck_o: r.i32(0x308, "PlanckO")? as f64,
        planck_r2: r.f32(0x30c, "PlanckR2")?,
        camera_model: r.string(0xd4, 32),
        lens_model: r.string(0x170, 32),
    })
}

/// Embedded visible record: marker, width, height, then a JPEG or a PNG from byte 0x20. The
/// PNG variant holds Y, Cb, Cr in its three channels.
fn parse_embedded_image(b: &[u8]) -> Result<Rgb8> {
    const WHAT: &str = "embedded image record (type 14)";
    let data = b
        .get(0x20..)
        .ok_or_else(|| trunc(WHAT, "image data", 0x20, b.len()))?;
    let (img, ycc) = if is_jpeg(data) {
        (
            decode_embedded(data, image::ImageFormat::Jpeg, WHAT)?,
            false,
        )
    } else if crate::io::png_read::is_png(data) {
        (decode_embedded(data, image::ImageFormat::Png, WHAT)?, true)
    } else {
        return Err(bad(format!("{WHAT}: neither JPEG nor PNG data")));
    };
    let rgb = img.into_rgb8();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    let mut data = rgb.into_raw();
    if ycc {
        for p in data.chunks_exact_mut(3) {
            p.copy_from_slice(&ycbcr_to_rgb(p[0], p[1], p[2]));
        }
    }
    Ok(Rgb8::from_vec(w, h, data))
}

/// Full-range (JFIF) Y'CbCr → R'G'B'.
pub fn ycbcr_to_rgb(y: u8, cb: u8, cr: u8) -> [u8; 3] {
    let (y, cb, cr) = (y as f32, cb as f32 - 128.0, cr as f32 - 128.0);
    let c = |v: f32| v.round().clamp(0.0, 255.0) as u8;
    [
        c(y + 1.402 * cr),
        c(y - 0.344_136 * cb - 0.714_136 * cr),
        c(y + 1.772 * cb),
    ]
}

/// PiP record: Real2IR f32 at 0, then i16 OffsetX, OffsetY, PiPX1, PiPX2, PiPY1, PiPY2. It has
/// no byte-order marker; the order is the one that gives a plausible Real2IR (the samples here
/// are little-endian inside big-endian FFF streams).
fn parse_pip(b: &[u8]) -> Result<PipInfo> {
    const WHAT: &str = "PiP record (type 42)";
    for le in [true, false] {
        let r = Rec { b, le, what: WHAT };
        let real2ir = r.f32(0, "Real2IR")?;
        if !(real2ir.is_finite() && real2ir > 0.05 && real2ir < 50.0) {
            continue;
        }
        return Ok(PipInfo {
            real2ir,
            offset_x: r.i16(4, "OffsetX")? as i32,
            offset_y: r.i16(6, "OffsetY")? as i32,
            pip_x1: r.i16(8, "PiPX1")? as i32,
            pip_x2: r.i16(10, "PiPX2")? as i32,
            pip_y1: r.i16(12, "PiPY1")? as i32,
            pip_y2: r.i16(14, "PiPY2")? as i32,
        });
    }
    Err(bad(format!(
        "{WHAT}: Real2IR is not a plausible scale in either byte order"
    )))
}

impl FlirFile {
    /// The camera's own thermal→visible pixel mapping (pixel centres, top-left pixel = (0, 0)).
    ///
    /// The rule (ExifTool forum overlay script, flyr): the thermal frame, scaled by
    /// `s = W_vis / (Real2IR · W_th)`, is centred on the visible image and shifted by
    /// (OffsetX, OffsetY) visible pixels. In edge coordinates (0..W) that is
    /// `u_vis = s·u_th + (W_vis − s·W_th)/2 + OffsetX`; pixel centres sit at edge + ½, so
    /// `x_vis = s·(x_th + ½) + (W_vis − s·W_th)/2 + OffsetX − ½`, and the same in y with the
    /// same `s` (the camera applies one scale to both axes). Sizes are (width, height).
    ///
    /// Without a PiP record the fields of view are assumed equal (Real2IR = 1, no offset),
    /// which is only a starting guess for registration.
    pub fn alignment_homography(
        &self,
        thermal_size: (usize, usize),
        visible_size: (usize, usize),
    ) -> Homography {
        let (r, ox, oy) = match &self.pip {
            Some(p) => (p.real2ir, p.offset_x as f64, p.offset_y as f64),
            None => (1.0, 0.0, 0.0),
        };
        pip_homography(r, ox, oy, thermal_size, visible_size)
    }
}

/// [`FlirFile::alignment_homography`] from bare numbers.
pub fn pip_homography(
    real2ir: f64,
    offset_x: f64,
    offset_y: f64,
    thermal_size: (usize, usize),
    visible_size: (usize, usize),
) -> Homography {
    let (wt, ht) = (thermal_size.0 as f64, thermal_size.1 as f64);
    let (wv, hv) = (visible_size.0 as f64, visible_size.1 as f64);
    let s = if wt > 0.0 && real2ir > 0.0 {
        wv / (real2ir * wt)
    } else {
        1.0
    };
    let tx = 0.5 * s + (wv - s * wt) / 2.0 + offset_x - 0.5;
    let ty = 0.5 * s + (hv - s * ht) / 2.0 + offset_y - 0.5;
    Homography::new(s, 0.0, tx, 0.0, s, ty, 0.0, 0.0, 1.0)
}

// The radiometric constants of a FLIR record; here rather than in `crate::radiometry` so that the
// conversion does not depend on the file format that carries its constants.
impl crate::radiometry::RadiometricParams {
    pub fn from_camera(c: &CameraInfo) -> Self {
        Self {
            emissivity: c.emissivity,
            object_distance_m: c.object_distance_m,
            reflected_temp_c: c.reflected_temp_c,
            atmospheric_temp_c: c.atmospheric_temp_c,
            ir_window_temp_c: c.ir_window_temp_c,
            ir_window_transmission: c.ir_window_transmission,
            relative_humidity: c.relative_humidity,
            planck_r1: c.planck_r1,
            planck_r2: c.planck_r2,
            planck_b: c.planck_b,
            planck_f: c.planck_f,
            planck_o: c.planck_o,
            atm_alpha1: c.atm_alpha1,
            atm_alpha2: c.atm_alpha2,
            atm_beta1: c.atm_beta1,
            atm_beta2: c.atm_beta2,
            atm_x: c.atm_x,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ycbcr_grey_and_primaries() {
        assert_eq!(ycbcr_to_rgb(128, 128, 128), [128, 128, 128]);
        // Pure red in JFIF: Y=76, Cb=85, Cr=255
        let r = ycbcr_to_rgb(76, 85, 255);
        assert!(r[0] >= 253 && r[1] <= 2 && r[2] <= 2, "{r:?}");
    }

    #[test]
    fn pip_homography_maps_centre_to_shifted_centre() {
        let h = pip_homography(1.404, 14.0, -14.0, (240, 320), (480, 640));
        let c = h.matrix() * nalgebra::Vector3::new(119.5, 159.5, 1.0);
        assert!((c.x - (239.5 + 14.0)).abs() < 1e-9 && (c.y - (319.5 - 14.0)).abs() < 1e-9);
        // Edges: the thermal frame spans W_vis / Real2IR visible pixels.
        let l = h.matrix() * nalgebra::Vector3::new(-0.5, 0.0, 1.0);
        let r = h.matrix() * nalgebra::Vector3::new(239.5, 0.0, 1.0);
        assert!(((r.x - l.x) - 480.0 / 1.404).abs() < 1e-9);
    }

    #[test]
    fn segments_reject_overlong_segment() {
        let b = [0xFF, 0xD8, 0xFF, 0xE1, 0x00, 0x40, b'F'];
        let e = jpeg_segments(&b).err().expect("must fail");
        assert!(e.to_string().contains("needs 64 bytes"), "{e}");
    }

    #[test]
    fn chunks_are_reassembled_in_index_order_and_gaps_reported() {
        let seg = |idx: u8, last: u8, body: &[u8]| {
            let mut p = b"FLIR\0\x01".to_vec();
            p.extend_from_slice(&[idx, last]);
            p.extend_from_slice(body);
            let mut s = vec![0xFF, 0xE1];
            s.extend_from_slice(&((p.len() + 2) as u16).to_be_bytes());
            s.extend_from_slice(&p);
            s
        };
        let mut j = vec![0xFF, 0xD8];
        j.extend(seg(1, 1, b"world"));
        j.extend(seg(0, 1, b"hello "));
        j.extend_from_slice(&[0xFF, 0xD9]);
        assert_eq!(extract_fff(&j).unwrap(), b"hello world");
        let mut k = vec![0xFF, 0xD8];
        k.extend(seg(0, 2, b"a"));
        k.extend(seg(2, 2, b"c"));
        let e = extract_fff(&k).unwrap_err().to_string();
        assert!(e.contains("chunk 1 of 3 is missing"), "{e}");
    }
}
