//! Reading input frames: PNG, JPEG and TIFF, 8- or 16-bit, gray, gray+alpha, RGB or RGBA.
//!
//! The format is sniffed from the file's first bytes (a thermal export named `.jpg` that is really
//! a TIFF still loads); the extension is only the fallback. Alpha is dropped: the frames are
//! camera images, and a transparent pixel carries no meaning for registration.
//!
//! Error mapping (the CLI turns each into exit code 2, DESIGN §3):
//! * the file cannot be opened or read → [`Error::Io`] with the path;
//! * the bytes are not a decodable image (unknown format, corrupt, truncated) → [`Error::Decode`]
//!   with the decoder's reason;
//! * the image is empty or larger than [`MAX_SIDE`] per side or [`MAX_PIXELS`] in total →
//!   [`Error::InvalidInput`] naming the file. The size is checked from the header, before any
//!   pixel buffer is allocated; a file larger than the decoder's allocation cap is refused before
//!   it is read (files are read whole, then decoded from memory).

use crate::cpu::gray::gray_of;
use crate::error::{Error, Result};
use crate::image::{Gray16, Gray8, Rgb8};
use image::{DynamicImage, ImageDecoder, ImageError, ImageFormat, ImageReader, Limits};
use std::io::Cursor;
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

/// Largest accepted width or height.
pub const MAX_SIDE: u32 = 20_000;
/// Largest accepted pixel count (200 MP).
pub const MAX_PIXELS: u64 = 200_000_000;
/// Decoder allocation cap: the largest accepted image as 16-bit RGBA (8 bytes per pixel) plus room
/// for the decoder's own buffers.
const MAX_ALLOC: u64 = MAX_PIXELS * 8 + (256 << 20);

/// A decoded frame in its native depth.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Loaded {
    Gray8(Gray8),
    Gray16(Gray16),
    Rgb8(Rgb8),
}

impl Loaded {
    pub fn dimensions(&self) -> (usize, usize) {
        match self {
            Loaded::Gray8(g) => (g.width, g.height),
            Loaded::Gray16(g) => (g.width, g.height),
            Loaded::Rgb8(g) => (g.width, g.height),
        }
    }
}

/// Decodes `path` into its native depth: 8-bit gray, 16-bit gray, or 8-bit RGB (16-bit colour is
/// reduced by `>> 8`; float colour is converted by the `image` crate).
pub fn load(path: &Path) -> Result<Loaded> {
    // One read of the whole file, then decoding from memory: fewer system calls than a buffered
    // file reader, and the bytes serve the JPEG truncation check without a second read.
    let bytes = read_image_file(path)?;
    load_bytes(path, &bytes)
}

/// [`load`] of a file already in memory (`path` names it in errors and, when the bytes are not
/// recognised, gives the format by its extension).
pub fn load_bytes(path: &Path, bytes: &[u8]) -> Result<Loaded> {
    // 8-bit gray and RGB PNGs (a flight folder's frames) take the fast path; it gives the
    // general decoder's bytes or declines, and then the general decoder runs as before (so
    // does a panic in it, which a batch must not die of).
    let fast = catch_unwind(AssertUnwindSafe(|| fast_png(bytes)));
    if let Ok(Some(d)) = fast {
        return Ok(match d {
            crate::io::png_read::Decoded::Gray8(g) => Loaded::Gray8(g),
            crate::io::png_read::Decoded::Rgb8(c) => Loaded::Rgb8(c),
        });
    }
    let mut reader = ImageReader::new(Cursor::new(bytes));
    if let Ok(f) = ImageFormat::from_path(path) {
        reader.set_format(f);
    }
    let reader = reader
        .with_guessed_format()
        .map_err(|e| Error::io(path, e))?;
    // The decoders are fuzzed, but a panic on hostile bytes would still abort a batch run; treat
    // one as what it is, an undecodable file.
    let decoded = catch_unwind(AssertUnwindSafe(|| {
        // The JPEG decoder fills a cut-off scan with gray and reports success, which would
        // fuse a half-copied frame without a word; the bytes are checked for that.
        if reader.format() == Some(ImageFormat::Jpeg) && jpeg_is_truncated(bytes) {
            return Err(Error::Decode {
                path: path.into(),
                reason: "file is truncated (the JPEG ends before its end-of-image marker)".into(),
            });
        }
        decode(path, reader)
    }));
    let img = match decoded {
        Ok(r) => r?,
        Err(_) => {
            return Err(Error::Decode {
                path: path.into(),
                reason: "the decoder failed on malformed data".into(),
            })
        }
    };
    Ok(match img {
        DynamicImage::ImageLuma8(b) => {
            let (w, h) = dims(b.width(), b.height());
            Loaded::Gray8(Gray8::from_vec(w, h, b.into_raw()))
        }
        DynamicImage::ImageLumaA8(b) => {
            let (w, h) = dims(b.width(), b.height());
            let data = b.into_raw().chunks_exact(2).map(|p| p[0]).collect();
            Loaded::Gray8(Gray8::from_vec(w, h, data))
        }
        DynamicImage::ImageLuma16(b) => {
            let (w, h) = dims(b.width(), b.height());
            Loaded::Gray16(Gray16::from_vec(w, h, b.into_raw()))
        }
        DynamicImage::ImageLumaA16(b) => {
            let (w, h) = dims(b.width(), b.height());
            let data = b.into_raw().chunks_exact(2).map(|p| p[0]).collect();
            Loaded::Gray16(Gray16::from_vec(w, h, data))
        }
        DynamicImage::ImageRgb8(b) => {
            let (w, h) = dims(b.width(), b.height());
            Loaded::Rgb8(Rgb8::from_vec(w, h, b.into_raw()))
        }
        DynamicImage::ImageRgba8(b) => {
            let (w, h) = dims(b.width(), b.height());
            let mut data = Vec::with_capacity(w * h * 3);
            for p in b.into_raw().chunks_exact(4) {
                data.extend_from_slice(&p[..3]);
            }
            Loaded::Rgb8(Rgb8::from_vec(w, h, data))
        }
        DynamicImage::ImageRgb16(b) => {
            let (w, h) = dims(b.width(), b.height());
            let data = b.into_raw().iter().map(|&v| (v >> 8) as u8).collect();
            Loaded::Rgb8(Rgb8::from_vec(w, h, data))
        }
        DynamicImage::ImageRgba16(b) => {
            let (w, h) = dims(b.width(), b.height());
            let mut data = Vec::with_capacity(w * h * 3);
            for p in b.into_raw().chunks_exact(4) {
                data.extend(p[..3].iter().map(|&v| (v >> 8) as u8));
            }
            Loaded::Rgb8(Rgb8::from_vec(w, h, data))
        }
        other => {
            let b = other.to_rgb8();
            let (w, h) = dims(b.width(), b.height());
            Loaded::Rgb8(Rgb8::from_vec(w, h, b.into_raw()))
        }
    })
}

/// [`crate::io::png_read::decode`] within the loader's limits (larger images go to the general
/// decoder, which reports them).
fn fast_png(bytes: &[u8]) -> Option<crate::io::png_read::Decoded> {
    crate::io::png_read::decode(bytes, MAX_SIDE as usize, MAX_PIXELS)
}

fn dims(w: u32, h: u32) -> (usize, usize) {
    (w as usize, h as usize)
}

fn decode<R: std::io::BufRead + std::io::Seek>(
    path: &Path,
    mut reader: ImageReader<R>,
) -> Result<DynamicImage> {
    let mut limits = Limits::default();
    limits.max_image_width = Some(MAX_SIDE);
    limits.max_image_height = Some(MAX_SIDE);
    limits.max_alloc = Some(MAX_ALLOC);
    reader.limits(limits);
    if reader.format().is_none() {
        return Err(Error::Decode {
            path: path.into(),
            reason: "unrecognised image format (expected PNG, JPEG or TIFF)".into(),
        });
    }
    let decoder = reader.into_decoder().map_err(|e| image_error(path, e))?;
    let (w, h) = decoder.dimensions();
    check_size(path, w, h)?;
    DynamicImage::from_decoder(decoder).map_err(|e| image_error(path, e))
}

fn check_size(path: &Path, w: u32, h: u32) -> Result<()> {
    if w == 0 || h == 0 {
        return Err(Error::InvalidInput(format!(
            "{}: image has zero size ({w}×{h})",
            path.display()
        )));
    }
    if w > MAX_SIDE || h > MAX_SIDE || w as u64 * h as u64 > MAX_PIXELS {
        return Err(Error::InvalidInput(format!(
            "{}: image is {w}×{h}; the limit is {MAX_SIDE} pixels per side and {} MP in total",
            path.display(),
            MAX_PIXELS / 1_000_000
        )));
    }
    Ok(())
}

fn image_error(path: &Path, e: ImageError) -> Error {
    match e {
        ImageError::Limits(l) => Error::InvalidInput(format!(
            "{}: image exceeds the size limits ({l}); at most {MAX_SIDE} pixels per side and {} MP",
            path.display(),
            MAX_PIXELS / 1_000_000
        )),
        // A read error after a successful open is almost always a truncated file.
        ImageError::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof => {
            Error::Decode {
                path: path.into(),
                reason: format!("file is truncated ({io})"),
            }
        }
        ImageError::IoError(io) => Error::Decode {
            path: path.into(),
            reason: io.to_string(),
        },
        other => Error::Decode {
            path: path.into(),
            reason: other.to_string(),
        },
    }
}

/// Whether a JPEG that decoded runs out of bytes before its end-of-image marker. Walks the marker
/// segments by their lengths (so an EXIF thumbnail's own EOI is skipped) and the entropy-coded
/// data after each SOS (where 0xFF is followed only by a stuffed 0x00 or a restart marker).
/// Structure it does not understand counts as complete: the decoder has already accepted the
/// file, and the only question here is whether it ended early.
fn jpeg_is_truncated(b: &[u8]) -> bool {
    if !b.starts_with(&[0xFF, 0xD8]) {
        return false;
    }
    let n = b.len();
    let mut i = 2;
    loop {
        if i >= n {
            return true;
        }
        if b[i] != 0xFF {
            return false;
        }
        while i < n && b[i] == 0xFF {
            i += 1;
        }
        if i >= n {
            return true;
        }
        let marker = b[i];
        i += 1;
        match marker {
            0xD9 => return false,
            0x01 | 0xD0..=0xD7 => continue,
            _ => {}
        }
        if i + 2 > n {
            return true;
        }
        let len = u16::from_be_bytes([b[i], b[i + 1]]) as usize;
        if len < 2 {
            return false;
        }
        i += len;
        if i > n {
            return true;
        }
        if marker == 0xDA {
            loop {
                match b[i..].iter().position(|&v| v == 0xFF) {
                    None => return true,
                    Some(k) => {
                        let j = i + k;
                        match b.get(j + 1) {
                            None => return true,
                            Some(0x00 | 0xD0..=0xD7) => i = j + 2,
                            Some(_) => {
                                i = j;
                                break;
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Loads any supported image as RGB: gray is replicated into the three channels; 16-bit gray is
/// first reduced to 8 bits with [`stretch16`] at the 1st and 99th percentiles.
pub fn load_rgb(path: &Path) -> Result<Rgb8> {
    Ok(loaded_to_rgb(load(path)?))
}

fn loaded_to_rgb(l: Loaded) -> Rgb8 {
    match l {
        Loaded::Rgb8(c) => c,
        Loaded::Gray8(g) => Rgb8::from_gray(&g),
        Loaded::Gray16(g) => Rgb8::from_gray(&stretch16(&g, 0.01, 0.99).0),
    }
}

/// The bytes of an image file for [`load_bytes`] / [`load_rgb_bytes`]; a file larger than the
/// decoder may allocate cannot hold an accepted image, so it is refused unread.
pub fn read_image_file(path: &Path) -> Result<Vec<u8>> {
    let len = std::fs::metadata(path)
        .map_err(|e| Error::io(path, e))?
        .len();
    if len > MAX_ALLOC {
        return Err(Error::InvalidInput(format!(
            "{}: the file holds {len} bytes, more than any accepted image ({MAX_SIDE} pixels per \
             side, {} MP)",
            path.display(),
            MAX_PIXELS / 1_000_000
        )));
    }
    std::fs::read(path).map_err(|e| Error::io(path, e))
}

/// [`load_rgb`] of a file already in memory.
pub fn load_rgb_bytes(path: &Path, bytes: &[u8]) -> Result<Rgb8> {
    Ok(loaded_to_rgb(load_bytes(path, bytes)?))
}

/// A thermal frame ready for registration: `gray` is what the detectors see; `raw16` keeps the
/// radiometric counts when the file had them, with the `(lo, hi)` counts that `stretch16` mapped
/// to 0 and 255.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ThermalFrame {
    pub gray: Gray8,
    pub raw16: Option<Gray16>,
    pub stretch: Option<(u16, u16)>,
}

/// Loads a thermal frame: RGB (a palette-rendered export) → integer luma; 8-bit gray as is;
/// 16-bit gray → [`stretch16`] at the 1st and 99th percentiles, so a few hot or dead pixels do not
/// flatten the rest of the scene.
pub fn load_thermal(path: &Path) -> Result<ThermalFrame> {
    thermal_frame(load(path)?)
}

/// [`load_thermal`] of a file already in memory.
pub fn load_thermal_bytes(path: &Path, bytes: &[u8]) -> Result<ThermalFrame> {
    thermal_frame(load_bytes(path, bytes)?)
}

fn thermal_frame(loaded: Loaded) -> Result<ThermalFrame> {
    Ok(match loaded {
        Loaded::Rgb8(c) => ThermalFrame {
            gray: gray_of(&c),
            raw16: None,
            stretch: None,
        },
        Loaded::Gray8(g) => ThermalFrame {
            gray: g,
            raw16: None,
            stretch: None,
        },
        Loaded::Gray16(g) => {
            let (gray, range) = stretch16(&g, 0.01, 0.99);
            ThermalFrame {
                gray,
                raw16: Some(g),
                stretch: Some(range),
            }
        }
    })
}

/// Robust 16 → 8-bit stretch between two percentiles, exact and integer-only.
///
/// * Percentiles come from an exact 65536-bin histogram. The value at fraction p is the 0-based
///   order statistic of rank k = floor(p·(n − 1) + 0.5) (nearest rank; p = 0 is the minimum,
///   p = 1 the maximum). `lo` and `hi` are clamped to 0..=1 (NaN counts as 0 for `lo`, 1 for
///   `hi`) and swapped if `lo > hi`.
/// * With lo_v < hi_v: v ≤ lo_v → 0, v ≥ hi_v → 255, otherwise
///   ((v − lo_v)·255 + (hi_v − lo_v)/2) / (hi_v − lo_v) in integers (round half up).
/// * With lo_v == hi_v (a flat frame, or one whose spread lies entirely outside the percentiles):
///   v < lo_v → 0, v == lo_v → 128, v > lo_v → 255, so the flat scene reads as mid-gray and the
///   few pixels that differ stay visible.
///
/// Returns the 8-bit image and (lo_v, hi_v); an empty image gives (0, 0).
pub fn stretch16(g: &Gray16, lo: f64, hi: f64) -> (Gray8, (u16, u16)) {
    let mut out = Gray8::new(g.width, g.height);
    let n = g.data.len();
    if n == 0 {
        return (out, (0, 0));
    }
    let mut hist = vec![0u64; 65536];
    for &v in &g.data {
        hist[v as usize] += 1;
    }
    let clamp = |p: f64, nan: f64| if p.is_nan() { nan } else { p.clamp(0.0, 1.0) };
    let (mut plo, mut phi) = (clamp(lo, 0.0), clamp(hi, 1.0));
    if plo > phi {
        std::mem::swap(&mut plo, &mut phi);
    }
    let rank = |p: f64| (p * (n - 1) as f64 + 0.5).floor() as u64;
    let lo_v = value_at_rank(&hist, rank(plo));
    let hi_v = value_at_rank(&hist, rank(phi));

    let (l, h) = (lo_v as u32, hi_v as u32);
    let map: Vec<u8> = (0..=u16::MAX as u32)
        .map(|v| {
            if l == h {
                match v.cmp(&l) {
                    std::cmp::Ordering::Less => 0,
                    std::cmp::Ordering::Equal => 128,
                    std::cmp::Ordering::Greater => 255,
                }
            } else if v <= l {
                0
            } else if v >= h {
                255
            } else {
                (((v - l) * 255 + (h - l) / 2) / (h - l)) as u8
            }
        })
        .collect();
    for (o, &v) in out.data.iter_mut().zip(&g.data) {
        *o = map[v as usize];
    }
    (out, (lo_v, hi_v))
}

/// Smallest value whose cumulative count exceeds rank `k` (0-based); `k` below the total.
fn value_at_rank(hist: &[u64], k: u64) -> u16 {
    let mut cum = 0u64;
    for (v, &c) in hist.iter().enumerate() {
        cum += c;
        if cum > k {
            return v as u16;
        }
    }
    u16::MAX
}

#[cfg(test)]
mod tests {
    use super::*;
    use image::{ImageBuffer, ImageFormat, Luma, LumaA, Rgb, Rgba};
    use std::path::PathBuf;

    fn tmp() -> tempfile::TempDir {
        tempfile::tempdir().unwrap()
    }

    fn rgb_pattern(w: u32, h: u32) -> ImageBuffer<Rgb<u8>, Vec<u8>> {
        ImageBuffer::from_fn(w, h, |x, y| {
            Rgb([(x * 9) as u8, (y * 7) as u8, (x + y) as u8])
        })
    }

    fn save(dir: &Path, name: &str, img: &DynamicImage, fmt: ImageFormat) -> PathBuf {
        let p = dir.join(name);
        img.save_with_format(&p, fmt).unwrap();
        p
    }

    #[test]
    fn loads_each_depth_and_layout() {
        let d = tmp();
        let rgb = rgb_pattern(7, 5);
        let p = save(
            d.path(),
            "a.png",
            &DynamicImage::ImageRgb8(rgb.clone()),
            ImageFormat::Png,
        );
        assert_eq!(
            load(&p).unwrap(),
            Loaded::Rgb8(Rgb8::from_vec(7, 5, rgb.clone().into_raw()))
        );

        let rgba = ImageBuffer::from_fn(3, 2, |x, y| Rgba([x as u8, y as u8, 9, 17]));
        let p = save(
            d.path(),
            "b.png",
            &DynamicImage::ImageRgba8(rgba),
            ImageFormat::Png,
        );
        let Loaded::Rgb8(c) = load(&p).unwrap() else {
            panic!("rgb")
        };
        assert_eq!(c.get(2, 1), [2, 1, 9]);

        let g16 = ImageBuffer::from_fn(4, 3, |x, y| Luma([(x * 1000 + y * 7) as u16]));
        let p = save(
            d.path(),
            "c.png",
            &DynamicImage::ImageLuma16(g16.clone()),
            ImageFormat::Png,
        );
        assert_eq!(
            load(&p).unwrap(),
            Loaded::Gray16(Gray16::from_vec(4, 3, g16.clone().into_raw()))
        );
        let p = save(
            d.path(),
            "c.tif",
            &DynamicImage::ImageLuma16(g16.clone()),
            ImageFormat::Tiff,
        );
        assert_eq!(
            load(&p).unwrap(),
            Loaded::Gray16(Gray16::from_vec(4, 3, g16.into_raw()))
        );

        let ga = ImageBuffer::from_fn(2, 2, |x, _| LumaA([x as u8 * 50, 3]));
        let p = save(
            d.path(),
            "d.png",
            &DynamicImage::ImageLumaA8(ga),
            ImageFormat::Png,
        );
        assert_eq!(
            load(&p).unwrap(),
            Loaded::Gray8(Gray8::from_vec(2, 2, vec![0, 50, 0, 50]))
        );

        let c16 = ImageBuffer::from_fn(2, 1, |x, _| Rgb([0x1234u16, 0xff00, x as u16 * 0x8000]));
        let p = save(
            d.path(),
            "e.png",
            &DynamicImage::ImageRgb16(c16),
            ImageFormat::Png,
        );
        assert_eq!(
            load(&p).unwrap(),
            Loaded::Rgb8(Rgb8::from_vec(2, 1, vec![0x12, 0xff, 0, 0x12, 0xff, 0x80]))
        );

        let p = save(
            d.path(),
            "f.tif",
            &DynamicImage::ImageRgb8(rgb.clone()),
            ImageFormat::Tiff,
        );
        assert_eq!(load(&p).unwrap().dimensions(), (7, 5));
        let p = save(
            d.path(),
            "g.jpg",
            &DynamicImage::ImageRgb8(rgb),
            ImageFormat::Jpeg,
        );
        let Loaded::Rgb8(j) = load(&p).unwrap() else {
            panic!("jpeg")
        };
        assert_eq!((j.width, j.height), (7, 5));
    }

    #[test]
    fn format_is_sniffed_from_content() {
        let d = tmp();
        let img = DynamicImage::ImageRgb8(rgb_pattern(4, 4));
        let p = save(d.path(), "really-a-png.jpg", &img, ImageFormat::Png);
        assert_eq!(load(&p).unwrap().dimensions(), (4, 4));
        let p = save(d.path(), "no_extension", &img, ImageFormat::Tiff);
        assert_eq!(load(&p).unwrap().dimensions(), (4, 4));
    }

    #[test]
    fn missing_file_is_io_with_path() {
        let p = tmp().path().join("nope.png");
        let e = load(&p).unwrap_err();
        assert!(matches!(e, Error::Io { .. }), "{e:?}");
        assert!(e.to_string().contains("nope.png"), "{e}");
    }

    #[test]
    fn corrupt_and_truncated_files_are_decode_errors() {
        let d = tmp();
        let img = DynamicImage::ImageRgb8(rgb_pattern(64, 48));
        for (fmt, ext) in [
            (ImageFormat::Png, "png"),
            (ImageFormat::Jpeg, "jpg"),
            (ImageFormat::Tiff, "tif"),
        ] {
            let full = save(d.path(), &format!("full.{ext}"), &img, fmt);
            let bytes = std::fs::read(&full).unwrap();
            // Every truncation point is a decode error, except that a PNG missing only (part
            // of) its 12-byte IEND trailer still holds all its pixels.
            let n = bytes.len();
            let cuts = (0..n).step_by(13).chain(n - 13..n);
            for cut in cuts {
                let p = d.path().join(format!("cut.{ext}"));
                std::fs::write(&p, &bytes[..cut]).unwrap();
                match load(&p) {
                    Ok(l) if ext == "png" && cut >= n - 12 => assert_eq!(l.dimensions(), (64, 48)),
                    Err(Error::Decode { path, .. }) => assert_eq!(path, p),
                    other => panic!("{ext} cut at {cut} of {n}: {other:?}"),
                }
            }
            // A cut inside the header is always an error.
            let p = d.path().join(format!("head.{ext}"));
            std::fs::write(&p, &bytes[..bytes.len().min(12)]).unwrap();
            assert!(matches!(load(&p), Err(Error::Decode { .. })), "{ext}");
        }
        // Random bytes, with and without a misleading extension.
        let mut x = 0x2545_f491_u32;
        let junk: Vec<u8> = (0..4096)
            .map(|_| {
                x ^= x << 13;
                x ^= x >> 17;
                x ^= x << 5;
                x as u8
            })
            .collect();
        for name in ["junk.png", "junk.jpg", "junk.tif", "junk"] {
            let p = d.path().join(name);
            std::fs::write(&p, &junk).unwrap();
            let e = load(&p).unwrap_err();
            assert!(matches!(e, Error::Decode { .. }), "{name}: {e:?}");
            assert!(e.to_string().contains(name), "{e}");
        }
        let p = d.path().join("empty.png");
        std::fs::write(&p, b"").unwrap();
        assert!(matches!(load(&p), Err(Error::Decode { .. })));
    }

    #[test]
    fn jpeg_end_marker_walk() {
        // SOI, an APP1 segment holding a fake thumbnail EOI, SOS, entropy data with a stuffed
        // 0xFF00 and a restart marker, then EOI.
        let mut j = vec![0xFF, 0xD8, 0xFF, 0xE1, 0x00, 0x06, 0xFF, 0xD9, 0xAB, 0xCD];
        j.extend_from_slice(&[0xFF, 0xDA, 0x00, 0x04, 0x01, 0x02]);
        j.extend_from_slice(&[0x11, 0xFF, 0x00, 0x22, 0xFF, 0xD3, 0x33]);
        j.extend_from_slice(&[0xFF, 0xD9]);
        assert!(!jpeg_is_truncated(&j));
        for cut in 2..j.len() {
            assert!(jpeg_is_truncated(&j[..cut]), "cut at {cut}");
        }
        // Trailing data after EOI (some cameras append it) is fine.
        j.extend_from_slice(b"trailer");
        assert!(!jpeg_is_truncated(&j));
    }

    #[test]
    fn oversized_images_are_invalid_input() {
        let d = tmp();
        // 20001 x 1 gray: tiny file, one pixel too wide.
        let wide: ImageBuffer<Luma<u8>, Vec<u8>> = ImageBuffer::new(MAX_SIDE + 1, 1);
        let p = save(
            d.path(),
            "wide.png",
            &DynamicImage::ImageLuma8(wide),
            ImageFormat::Png,
        );
        let e = load(&p).unwrap_err();
        assert!(matches!(e, Error::InvalidInput(_)), "{e:?}");
        assert!(e.to_string().contains("wide.png"), "{e}");
        assert!(check_size(&p, 15_000, 15_000).is_err());
        assert!(check_size(&p, 0, 5).is_err());
        assert!(check_size(&p, 20_000, 10_000).is_ok());
    }

    #[test]
    fn rgb_and_thermal_views() {
        let d = tmp();
        let g = ImageBuffer::from_fn(3, 1, |x, _| Luma([x as u8 * 100]));
        let p = save(
            d.path(),
            "g.png",
            &DynamicImage::ImageLuma8(g),
            ImageFormat::Png,
        );
        assert_eq!(load_rgb(&p).unwrap().get(2, 0), [200; 3]);
        let t = load_thermal(&p).unwrap();
        assert_eq!(
            (t.gray.data.clone(), t.raw16, t.stretch),
            (vec![0, 100, 200], None, None)
        );

        let c = ImageBuffer::from_fn(1, 1, |_, _| Rgb([255u8, 0, 0]));
        let p = save(
            d.path(),
            "c.png",
            &DynamicImage::ImageRgb8(c),
            ImageFormat::Png,
        );
        assert_eq!(load_thermal(&p).unwrap().gray.data, vec![77]);

        let g16 = ImageBuffer::from_fn(101, 1, |x, _| Luma([1000 + x as u16 * 10]));
        let p = save(
            d.path(),
            "t.tif",
            &DynamicImage::ImageLuma16(g16),
            ImageFormat::Tiff,
        );
        let t = load_thermal(&p).unwrap();
        // n = 101: ranks 1 and 99 are 1010 and 1990.
        assert_eq!(t.stretch, Some((1010, 1990)));
        assert_eq!(t.raw16.map(|r| r.data[100]), Some(2000));
        assert_eq!(
            (
                t.gray.data[0],
                t.gray.data[1],
                t.gray.data[50],
                t.gray.data[100]
            ),
            (0, 0, 128, 255)
        );
        assert_eq!(load_rgb(&p).unwrap().get(50, 0), [128; 3]);
    }

    #[test]
    fn stretch16_rules() {
        // Ramp 0..=1000 step 10 (n = 101): p = 0.1 -> rank 10 -> 100; p = 0.9 -> rank 90 -> 900.
        let g = Gray16::from_vec(101, 1, (0..=100).map(|i| i * 10).collect());
        let (o, r) = stretch16(&g, 0.1, 0.9);
        assert_eq!(r, (100, 900));
        // v = 500: (400 * 255 + 400) / 800 = 128 (127.5 rounds up); v = 110: (2550 + 400) / 800 = 3.
        assert_eq!(
            (o.data[10], o.data[11], o.data[50], o.data[90], o.data[100]),
            (0, 3, 128, 255, 255)
        );
        // Swapped and out-of-range fractions.
        assert_eq!(stretch16(&g, 0.9, 0.1).1, (100, 900));
        assert_eq!(stretch16(&g, -3.0, f64::NAN).1, (0, 1000));
        // Full range maps exactly to the 8-bit ends.
        let (o, r) = stretch16(&Gray16::from_vec(2, 1, vec![0, 65535]), 0.0, 1.0);
        assert_eq!((o.data, r), (vec![0, 255], (0, 65535)));
    }

    #[test]
    fn stretch16_flat_frames() {
        let (o, r) = stretch16(&Gray16::from_vec(2, 2, vec![4000; 4]), 0.01, 0.99);
        assert_eq!((o.data, r), (vec![128; 4], (4000, 4000)));
        // 1 hot and 1 cold pixel in 1000 lie outside the 1-99% percentiles.
        let mut v = vec![500u16; 1000];
        v[3] = 9000;
        v[7] = 10;
        let (o, r) = stretch16(&Gray16::from_vec(1000, 1, v), 0.01, 0.99);
        assert_eq!(r, (500, 500));
        assert_eq!((o.data[0], o.data[3], o.data[7]), (128, 255, 0));
        let (o, r) = stretch16(&Gray16::new(0, 7), 0.01, 0.99);
        assert_eq!((o.data.len(), o.height, r), (0, 7, (0, 0)));
    }
}
