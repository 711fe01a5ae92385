//! DJI R-JPEG (H20T, M30T, M3T, H30T, ...): the raw thermal frame only.
//!
//! What is supported: the 16-bit little-endian frame DJI stores across the APP3 segments
//! (ExifTool's "ThermalData"), with its size inferred from the byte count and the main image's
//! aspect ratio (the M30T stores a 640×512 frame behind a 1280×1024 preview). What is not:
//! temperatures. DJI's counts go through a proprietary calibration (APP4 parameters, APP5
//! "ThermalCalibration" tables) that only DJI's Thermal SDK applies; irfuse refuses rather
//! than guess. Zenmuse XT/XT2/XT-R files are FLIR cores and go through [`super::flir`].

use crate::error::{Error, Result};
use crate::image::Gray16;
use crate::io::flir::jpeg_segments;

#[derive(Clone, Debug)]
pub struct DjiRaw {
    /// Raw counts, not temperatures.
    pub raw: Gray16,
    /// Size of the main (preview) JPEG.
    pub preview_size: (usize, usize),
}

/// True when the JPEG has DJI APP3 thermal data and no FLIR payload.
pub fn looks_like_dji(bytes: &[u8]) -> bool {
    match jpeg_segments(bytes) {
        Ok(segs) => {
            segs.iter().any(|s| s.marker == 0xE3)
                && !segs
                    .iter()
                    .any(|s| s.marker == 0xE1 && s.payload.starts_with(b"FLIR\0"))
        }
        Err(_) => false,
    }
}

pub fn parse_dji_rjpeg(bytes: &[u8]) -> Result<DjiRaw> {
    let bad = |m: String| Error::InvalidInput(format!("DJI R-JPEG: {m}"));
    if bytes.len() < 4 || bytes[0] != 0xFF || bytes[1] != 0xD8 {
        return Err(bad("not a JPEG (no SOI marker)".into()));
    }
    let segs = jpeg_segments(bytes).map_err(|e| bad(e.to_string()))?;
    let mut data = Vec::new();
    for s in segs.iter().filter(|s| s.marker == 0xE3) {
        data.extend_from_slice(s.payload);
    }
    if data.is_empty() {
        return Err(bad(
            "no APP3 segments: this JPEG carries no DJI thermal data".into(),
        ));
    }
    let sof = segs
        .iter()
        .find(|s| matches!(s.marker, 0xC0..=0xC2))
        .ok_or_else(|| bad("no SOF marker: cannot tell the image's aspect ratio".into()))?;
    if sof.payload.len() < 5 {
        return Err(bad("SOF segment truncated".into()));
    }
    let ph = u16::from_be_bytes([sof.payload[1], sof.payload[2]]) as usize;
    let pw = u16::from_be_bytes([sof.payload[3], sof.payload[4]]) as usize;
    if pw == 0 || ph == 0 || data.len() % 2 != 0 {
        return Err(bad(format!(
            "APP3 holds {} bytes behind a {pw}x{ph} preview: not a 16-bit frame",
            data.len()
        )));
    }
    let n = data.len() / 2;
    // Same aspect as the preview: h = sqrt(n · ph / pw).
    let h = ((n as f64) * ph as f64 / pw as f64).sqrt().round() as usize;
    let w = n.checked_div(h).unwrap_or(0);
    if h == 0 || w * h != n || w * ph != h * pw {
        return Err(bad(format!(
            "APP3 holds {n} samples, which is no frame of the preview's {pw}:{ph} aspect"
        )));
    }
    let px = data
        .chunks_exact(2)
        .map(|c| u16::from_le_bytes([c[0], c[1]]))
        .collect();
    Ok(DjiRaw {
        raw: Gray16::from_vec(w, h, px),
        preview_size: (pw, ph),
    })
}
