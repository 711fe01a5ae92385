use super::*;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ExtendedColorType, ImageEncoder};

/// Deterministic bytes: smooth gradients with noise, so every filter has work to do.
fn pixels(w: usize, h: usize, bpp: usize, seed: u64) -> Vec<u8> {
    let mut s = seed | 1;
    (0..w * h * bpp)
        .map(|i| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            let (x, y) = ((i / bpp) % w, (i / bpp) / w);
            ((x * 3 + y * 5 + (i % bpp) * 40) as u64 + (s >> 61)) as u8
        })
        .collect()
}

fn encode(w: usize, h: usize, bpp: usize, data: &[u8], filter: FilterType) -> Vec<u8> {
    let mut out = Vec::new();
    let colour = if bpp == 1 {
        ExtendedColorType::L8
    } else {
        ExtendedColorType::Rgb8
    };
    PngEncoder::new_with_quality(&mut out, CompressionType::Default, filter)
        .write_image(data, w as u32, h as u32, colour)
        .expect("encode");
    out
}

/// What the general decoder (the `image` crate) gives.
fn reference(bytes: &[u8]) -> (usize, usize, usize, Vec<u8>) {
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png).expect("png");
    let (w, h) = (img.width() as usize, img.height() as usize);
    match img {
        image::DynamicImage::ImageLuma8(b) => (w, h, 1, b.into_raw()),
        image::DynamicImage::ImageRgb8(b) => (w, h, 3, b.into_raw()),
        other => panic!("unexpected {:?}", other.color()),
    }
}

fn fast(bytes: &[u8]) -> Option<(usize, usize, usize, Vec<u8>)> {
    decode(
        bytes,
        crate::io::read::MAX_SIDE as usize,
        crate::io::read::MAX_PIXELS,
    )
    .map(|d| match d {
        Decoded::Gray8(g) => (g.width, g.height, 1, g.data),
        Decoded::Rgb8(c) => (c.width, c.height, 3, c.data),
    })
}

/// A PNG's chunks rebuilt: `(type, data)` each with a fresh CRC.
fn build(chunks: &[([u8; 4], Vec<u8>)]) -> Vec<u8> {
    let mut out = SIGNATURE.to_vec();
    for (kind, data) in chunks {
        out.extend_from_slice(&(data.len() as u32).to_be_bytes());
        let mut body = kind.to_vec();
        body.extend_from_slice(data);
        out.extend_from_slice(&body);
        out.extend_from_slice(&crc32fast::hash(&body).to_be_bytes());
    }
    out
}

fn parsed(bytes: &[u8]) -> Vec<([u8; 4], Vec<u8>)> {
    chunks(bytes)
        .expect("chunks")
        .into_iter()
        .map(|(k, d)| (k, d.to_vec()))
        .collect()
}

#[test]
fn every_filter_size_and_layout_equals_the_general_decoder() {
    let sizes = [
        (1, 1),
        (2, 3),
        (3, 1),
        (4, 4),
        (5, 7),
        (4, 9),
        (17, 9),
        (64, 2),
        (641, 13),
    ];
    let filters = [
        FilterType::NoFilter,
        FilterType::Sub,
        FilterType::Up,
        FilterType::Avg,
        FilterType::Paeth,
        FilterType::Adaptive,
    ];
    let mut n = 0;
    for (i, &(w, h)) in sizes.iter().enumerate() {
        for bpp in [1, 3] {
            let data = pixels(w, h, bpp, 11 + i as u64);
            for f in filters {
                let png = encode(w, h, bpp, &data, f);
                let want = reference(&png);
                assert_eq!(
                    want.3, data,
                    "{w}x{h}x{bpp} {f:?}: the reference round trip"
                );
                assert_eq!(fast(&png), Some(want), "{w}x{h}x{bpp} {f:?}");
                n += 1;
            }
        }
    }
    assert_eq!(n, 108);
}

#[test]
fn mixed_filters_row_by_row_equal_the_general_decoder() {
    // Rows filtered with types chosen per row (Paeth runs of 1 to 7 rows broken up by every
    // other type), so the four-row and two-row Paeth paths meet each neighbour.
    for bpp in [1, 3] {
        mixed_filters(bpp);
    }
}

fn mixed_filters(bpp: usize) {
    let (w, h) = (37, 61);
    let data = pixels(w, h, bpp, 5);
    let row = w * bpp;
    let mut filtered = Vec::new();
    for y in 0..h {
        let ft = [
            4u8, 4, 1, 4, 2, 4, 4, 4, 3, 0, 4, 4, 4, 4, 4, 1, 4, 4, 4, 4, 4, 4, 4, 2, 4, 4, 4, 4,
        ][y % 28];
        filtered.push(ft);
        let cur = &data[y * row..(y + 1) * row];
        let zeros = vec![0; row];
        let above = if y == 0 {
            &zeros[..]
        } else {
            &data[(y - 1) * row..y * row]
        };
        for i in 0..row {
            let a = if i >= bpp { cur[i - bpp] } else { 0 };
            let c = if i >= bpp { above[i - bpp] } else { 0 };
            let p = match ft {
                0 => 0,
                1 => a,
                2 => above[i],
                3 => ((a as u16 + above[i] as u16) / 2) as u8,
                _ => unfilter::paeth_spec(a, above[i], c),
            };
            filtered.push(cur[i].wrapping_sub(p));
        }
    }
    let z = libdeflater::Compressor::new(libdeflater::CompressionLvl::default())
        .zlib_compress_vec(&filtered);
    let png = encode(w, h, bpp, &data, FilterType::NoFilter);
    let mut c = parsed(&png);
    c.retain(|(k, _)| k != b"IDAT");
    let iend = c.pop().expect("IEND");
    // The stream split over three IDAT chunks.
    let third = z.len() / 3;
    c.push((*b"IDAT", z[..third].to_vec()));
    c.push((*b"IDAT", z[third..2 * third].to_vec()));
    c.push((*b"IDAT", z[2 * third..].to_vec()));
    c.push(iend);
    let png = build(&c);
    assert_eq!(fast(&png).expect("fast path").3, data);
    assert_eq!(fast(&png), Some(reference(&png)));
}

trait ZlibVec {
    fn zlib_compress_vec(&mut self, data: &[u8]) -> Vec<u8>;
}

impl ZlibVec for libdeflater::Compressor {
    fn zlib_compress_vec(&mut self, data: &[u8]) -> Vec<u8> {
        let mut out = vec![0; self.zlib_compress_bound(data.len())];
        let n = self.zlib_compress(data, &mut out).expect("compress");
        out.truncate(n);
        out
    }
}

#[test]
fn anything_irregular_goes_to_the_general_decoder() {
    let (w, h) = (9, 6);
    let data = pixels(w, h, 3, 3);
    let png = encode(w, h, 3, &data, FilterType::Paeth);
    assert!(fast(&png).is_some());
    // A flipped byte in the image data: the CRC no longer matches.
    let mut bad = png.clone();
    let idat = bad.windows(4).position(|s| s == b"IDAT").expect("IDAT");
    bad[idat + 6] ^= 1;
    assert!(fast(&bad).is_none(), "CRC mismatch");
    // Cut short.
    assert!(fast(&png[..png.len() - 20]).is_none(), "truncated");
    assert!(fast(&png[..8]).is_none(), "signature only");
    assert!(fast(b"not a png").is_none());
    // Interlaced, 16-bit and palette headers (valid CRCs).
    for (at, v, what) in [
        (12, 1u8, "interlaced"),
        (8, 16, "16-bit"),
        (9, 3, "palette"),
    ] {
        let mut c = parsed(&png);
        c[0].1[at] = v;
        assert!(fast(&build(&c)).is_none(), "{what}");
    }
    // A filter type of 5 in a valid stream.
    let mut raw = vec![5u8];
    raw.extend(std::iter::repeat_n(0, 3 * w));
    for _ in 1..h {
        raw.push(0);
        raw.extend(std::iter::repeat_n(7, 3 * w));
    }
    let mut comp = libdeflater::Compressor::new(libdeflater::CompressionLvl::default());
    let mut c = parsed(&png);
    c.retain(|(k, _)| k != b"IDAT");
    let iend = c.pop().expect("IEND");
    c.push((*b"IDAT", comp.zlib_compress_vec(&raw)));
    c.push(iend.clone());
    assert!(fast(&build(&c)).is_none(), "filter type 5");
    // A stream one row short, and one with a row too many.
    for rows in [h - 1, h + 1] {
        let mut c2 = c.clone();
        let mut r = Vec::new();
        for _ in 0..rows {
            r.push(0);
            r.extend(std::iter::repeat_n(9, 3 * w));
        }
        let at = c2.iter().position(|(k, _)| k == b"IDAT").expect("IDAT");
        c2[at].1 = comp.zlib_compress_vec(&r);
        assert!(fast(&build(&c2)).is_none(), "{rows} rows");
    }
    // An unknown critical chunk, and an animation control chunk.
    for kind in [*b"ZZZZ", *b"acTL"] {
        let mut c = parsed(&png);
        c.insert(1, (kind, vec![0; 8]));
        assert!(fast(&build(&c)).is_none(), "{kind:?}");
    }
    // Larger than the caller's pixel limit.
    assert!(decode(&png, usize::MAX, (w * h - 1) as u64).is_none());
    assert!(decode(&png, w - 1, u64::MAX).is_none());
    // A header claiming far more pixels than the stream can hold.
    let mut c = parsed(&png);
    c[0].1[0..4].copy_from_slice(&4000u32.to_be_bytes());
    c[0].1[4..8].copy_from_slice(&4000u32.to_be_bytes());
    assert!(
        fast(&build(&c)).is_none(),
        "a 4000x4000 header on a tiny stream"
    );
}

#[test]
fn ancillary_chunks_are_skipped_and_the_bytes_still_equal() {
    let (w, h) = (12, 5);
    for bpp in [1, 3] {
        let data = pixels(w, h, bpp, 8);
        let png = encode(w, h, bpp, &data, FilterType::Adaptive);
        let mut c = parsed(&png);
        let trns = if bpp == 1 {
            vec![0, 7]
        } else {
            vec![0, 7, 0, 8, 0, 9]
        };
        c.insert(1, (*b"gAMA", 45455u32.to_be_bytes().to_vec()));
        c.insert(1, (*b"tRNS", trns));
        let end = c.len() - 1;
        c.insert(end, (*b"tEXt", b"Comment\0after the data".to_vec()));
        let png = build(&c);
        assert_eq!(fast(&png).expect("fast path").3, data, "bpp {bpp}");
    }
}

#[test]
fn the_bundled_photos_equal_the_general_decoder() {
    let dir = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    let mut files = Vec::new();
    let mut stack = vec![dir];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).expect("assets").flatten() {
            let p = e.path();
            if p.is_dir() {
                stack.push(p);
            } else if p.extension().is_some_and(|x| x == "png") {
                files.push(p);
            }
        }
    }
    let mut fast_ones = 0;
    for p in &files {
        let bytes = std::fs::read(p).expect("read");
        if let Some(got) = fast(&bytes) {
            let img = image::load_from_memory(&bytes).expect("decode");
            let want = match got.2 {
                1 => img.to_luma8().into_raw(),
                _ => img.to_rgb8().into_raw(),
            };
            assert_eq!(got.3, want, "{}", p.display());
            fast_ones += 1;
        }
    }
    assert!(
        fast_ones >= 4,
        "{fast_ones} of {} PNGs took the fast path",
        files.len()
    );
}

#[test]
fn the_threshold_form_of_paeth_is_the_standard_predictor_everywhere() {
    let mut differ = 0u32;
    for a in 0..=255u8 {
        for b in 0..=255u8 {
            for c in 0..=255u8 {
                differ += (unfilter::paeth(a, b, c) != unfilter::paeth_spec(a, b, c)) as u32;
            }
        }
    }
    assert_eq!(differ, 0);
}

/// Mutated files (bytes flipped inside a chunk, then its CRC fixed so the damage reaches the
/// header, the inflater and the filters; or cut anywhere): the fast path never panics, and
/// whatever it accepts is what the general decoder gives.
#[test]
fn damaged_files_are_declined_or_decoded_as_the_general_decoder_does() {
    let mut s = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        s
    };
    let (mut accepted, mut declined) = (0, 0);
    for (w, h, bpp) in [(23, 17, 3), (31, 9, 1), (8, 8, 3)] {
        let data = pixels(w, h, bpp, 21);
        let png = encode(w, h, bpp, &data, FilterType::Adaptive);
        let base = parsed(&png);
        for _ in 0..700 {
            let mut c = base.clone();
            let k = (next() % c.len() as u64) as usize;
            if !c[k].1.is_empty() {
                for _ in 0..1 + next() % 3 {
                    let at = (next() % c[k].1.len() as u64) as usize;
                    c[k].1[at] ^= 1 << (next() % 8);
                }
            }
            let mut bytes = build(&c);
            if next() % 4 == 0 {
                bytes.truncate((next() % bytes.len() as u64) as usize);
            }
            match fast(&bytes) {
                Some(got) => {
                    accepted += 1;
                    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
                        .expect("the general decoder reads what the fast path accepted");
                    let want = if got.2 == 1 {
                        img.to_luma8().into_raw()
                    } else {
                        img.to_rgb8().into_raw()
                    };
                    assert_eq!(got.3, want);
                }
                None => declined += 1,
            }
        }
    }
    assert!(
        accepted > 50 && declined > 500,
        "{accepted} accepted, {declined} declined"
    );
}
