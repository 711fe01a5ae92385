//! A fast path for the PNGs a flight folder holds: 8-bit gray or RGB, not interlaced. The
//! zlib stream is inflated in one call by libdeflate (about twice the speed of the `png`
//! crate's inflater on zlib level-6 photos, 5.5 against 10.5 ms for a 1920×1536 frame) and the
//! rows are unfiltered straight into the frame's buffer ([`unfilter`]: Paeth rows four at a
//! time with AVX2, two with SSE2), so a 1920×1536 RGB frame decodes in about 11 ms instead of
//! 23 (`examples/png_bench.rs`; docs/BENCHMARKS.md).
//!
//! It gives exactly the bytes of the `image` crate's decoder, or nothing: anything outside the
//! subset, or any irregularity (a CRC or Adler-32 mismatch, a short or long stream, an unknown
//! filter type, an animated PNG) returns `None`, and the caller decodes with `image` as before,
//! which then gives its own answer or its own error. Ancillary chunks that decoder does not
//! apply to 8-bit pixels (tRNS, whose alpha the loader drops; gAMA, sRGB, iCCP, text, EXIF)
//! are skipped unchanged.
mod unfilter;

use crate::image::{Gray8, Rgb8};

/// What the fast path decodes to.
pub enum Decoded {
    Gray8(Gray8),
    Rgb8(Rgb8),
}

const SIGNATURE: [u8; 8] = [0x89, b'P', b'N', b'G', b'\r', b'\n', 0x1a, b'\n'];

/// Whether `bytes` start like a PNG file.
pub fn is_png(bytes: &[u8]) -> bool {
    bytes.starts_with(&SIGNATURE)
}

struct Header {
    width: usize,
    height: usize,
    /// Bytes per pixel: 1 (gray) or 3 (RGB).
    bpp: usize,
}

/// The chunks of a PNG, each `(type, data)`, with its CRC checked; `None` on a chunk that runs
/// past the end of the file or fails its CRC.
fn chunks(bytes: &[u8]) -> Option<Vec<([u8; 4], &[u8])>> {
    let mut out = Vec::new();
    let mut p = SIGNATURE.len();
    loop {
        let head = bytes.get(p..p + 8)?;
        let len = u32::from_be_bytes(head[..4].try_into().ok()?) as usize;
        let kind: [u8; 4] = head[4..8].try_into().ok()?;
        let end = p.checked_add(12)?.checked_add(len)?;
        let body = bytes.get(p + 4..end - 4)?;
        let crc = u32::from_be_bytes(bytes.get(end - 4..end)?.try_into().ok()?);
        if crc32fast::hash(body) != crc {
            return None;
        }
        out.push((kind, &body[4..]));
        p = end;
        if &kind == b"IEND" {
            return Some(out);
        }
    }
}

fn header(data: &[u8]) -> Option<Header> {
    if data.len() != 13 {
        return None;
    }
    let width = u32::from_be_bytes(data[0..4].try_into().ok()?) as usize;
    let height = u32::from_be_bytes(data[4..8].try_into().ok()?) as usize;
    let (depth, colour, compression, filter, interlace) =
        (data[8], data[9], data[10], data[11], data[12]);
    let bpp = match (depth, colour) {
        (8, 0) => 1,
        (8, 2) => 3,
        _ => return None,
    };
    if (compression, filter, interlace) != (0, 0, 0) || width == 0 || height == 0 {
        return None;
    }
    Some(Header { width, height, bpp })
}

/// The frame, when `bytes` is a PNG of the fast path's subset of at most `max_side` pixels a
/// side and `max_pixels` in all (larger ones, like everything else, go to the general decoder,
/// which reports the limit).
pub fn decode(bytes: &[u8], max_side: usize, max_pixels: u64) -> Option<Decoded> {
    if !is_png(bytes) {
        return None;
    }
    let chunks = chunks(bytes)?;
    let (first, rest) = chunks.split_first()?;
    if &first.0 != b"IHDR" {
        return None;
    }
    let h = header(first.1)?;
    if h.width > max_side
        || h.height > max_side
        || (h.width as u64).checked_mul(h.height as u64)? > max_pixels
    {
        return None;
    }
    // The image data: the IDAT chunks, which must be consecutive. An animation's frames and
    // anything this path does not know to be harmless send the file to the general decoder.
    let mut stream: Vec<u8> = Vec::new();
    let (mut seen_idat, mut idat_done) = (false, false);
    for (kind, data) in rest {
        match kind {
            b"IDAT" if !idat_done => {
                seen_idat = true;
                stream.extend_from_slice(data);
            }
            b"IDAT" | b"acTL" | b"fcTL" | b"fdAT" | b"PLTE" => return None,
            b"IEND" => {}
            // Critical chunks this path does not know (upper-case first letter).
            k if k[0].is_ascii_uppercase() => return None,
            _ => idat_done |= seen_idat,
        }
    }
    if !seen_idat {
        return None;
    }
    let row = h.width.checked_mul(h.bpp)?;
    let filtered_len = row.checked_add(1)?.checked_mul(h.height)?;
    // Deflate expands at most 1032:1 (258 bytes per 2-bit code), so a stream too short for the
    // header's size cannot fill it: declined before the frame-sized buffers are allocated.
    if (stream.len() as u64).saturating_mul(1032) < filtered_len as u64 {
        return None;
    }
    // Plain allocations: the `irfuse` binary keeps freed frame-sized blocks in the heap
    // (`src/main.rs`), so a batch reuses their pages; a buffer kept per thread measured no
    // faster (0.72 against 0.73 s for the 16-pair batch) and held 19 MiB more.
    let mut filtered = vec![0u8; filtered_len];
    let mut inflater = libdeflater::Decompressor::new();
    match inflater.zlib_decompress(&stream, &mut filtered) {
        Ok(n) if n == filtered_len => {}
        _ => return None,
    }
    drop(stream);
    let mut pixels = vec![0u8; row * h.height];
    unfilter::unfilter_image(&filtered, &mut pixels, row, h.bpp)?;
    Some(match h.bpp {
        1 => Decoded::Gray8(Gray8::from_vec(h.width, h.height, pixels)),
        _ => Decoded::Rgb8(Rgb8::from_vec(h.width, h.height, pixels)),
    })
}

#[cfg(test)]
mod tests;
