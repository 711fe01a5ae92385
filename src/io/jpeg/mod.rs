//! A baseline JPEG encoder for composites: 4:4:4 (no chroma subsampling, so the palette's
//! colour edges keep their colour), the quantisation and Huffman tables of T.81 Annex K, IJG
//! quality scaling.
//!
//! Why the project has its own: the JPEG write was the largest stage of a batch (a third of a
//! pair's time with the `jpeg-encoder` crate, about three times libjpeg-turbo's time for the same
//! 4:4:4 image), and the linkable fast encoders need a C toolchain with CMake and NASM. This one
//! works a strip of 8 rows at a time (colour conversion, float AAN DCT, quantisation by
//! reciprocals, Huffman coding with a bit mask of the non-zero coefficients), written once and
//! compiled for AVX2 when the CPU has it. Both builds give the same bytes (tests compare them),
//! so a composite does not depend on the machine that wrote it.

mod block;
mod entropy;
mod tables;

use block::{fill_strip, quantise_block, reciprocals};
use entropy::{code_block, BitWriter};
use tables::{quant_table, HuffCodes, HuffSpec, CHROMA_AC, CHROMA_DC, LUMA_AC, LUMA_DC, ZIGZAG};

/// Encodes `data` (`w × h`, `channels` 1 = gray or 3 = RGB, rows packed) as a baseline JFIF at
/// `quality` (1–100). None when the image cannot be a baseline JPEG: an empty image, a side
/// beyond 65535, another channel count, or a buffer of the wrong length.
pub fn encode(data: &[u8], w: usize, h: usize, channels: usize, quality: u8) -> Option<Vec<u8>> {
    if w == 0 || h == 0 || w > 65535 || h > 65535 || !(channels == 1 || channels == 3) {
        return None;
    }
    if data.len() != w.checked_mul(h)?.checked_mul(channels)? {
        return None;
    }
    let mut out = Vec::with_capacity(w * h * channels / 4 + 1024);
    write_headers(&mut out, w, h, channels, quality);
    let out = encode_scan(data, w, h, channels, quality, out);
    let mut out = out;
    out.extend_from_slice(&[0xff, 0xd9]);
    Some(out)
}

fn segment(out: &mut Vec<u8>, marker: u8, body: &[u8]) {
    out.extend_from_slice(&[0xff, marker]);
    out.extend_from_slice(&((body.len() + 2) as u16).to_be_bytes());
    out.extend_from_slice(body);
}

fn write_headers(out: &mut Vec<u8>, w: usize, h: usize, channels: usize, quality: u8) {
    out.extend_from_slice(&[0xff, 0xd8]);
    // APP0 JFIF 1.01, no density unit (aspect 1:1), no thumbnail.
    segment(out, 0xe0, b"JFIF\0\x01\x01\x00\x00\x01\x00\x01\x00\x00");
    let mut dqt = Vec::new();
    for (id, chroma) in [(0u8, false), (1, true)].into_iter().take(channels.min(2)) {
        let q = quant_table(chroma, quality);
        dqt.push(id);
        dqt.extend(ZIGZAG.iter().map(|&n| q[n]));
    }
    segment(out, 0xdb, &dqt);
    let mut sof = vec![8];
    sof.extend_from_slice(&(h as u16).to_be_bytes());
    sof.extend_from_slice(&(w as u16).to_be_bytes());
    sof.push(channels as u8);
    for c in 0..channels as u8 {
        // Component ids 1, 2, 3 (Y, Cb, Cr), sampling 1×1, table 0 for Y and 1 for chroma.
        sof.extend_from_slice(&[c + 1, 0x11, u8::from(c > 0)]);
    }
    segment(out, 0xc0, &sof);
    let mut dht = Vec::new();
    let specs: [(u8, &HuffSpec); 4] = [
        (0x00, &LUMA_DC),
        (0x10, &LUMA_AC),
        (0x01, &CHROMA_DC),
        (0x11, &CHROMA_AC),
    ];
    for (class_id, spec) in specs.iter().take(if channels == 1 { 2 } else { 4 }) {
        dht.push(*class_id);
        dht.extend_from_slice(&spec.counts);
        dht.extend_from_slice(spec.symbols);
    }
    segment(out, 0xc4, &dht);
    let mut sos = vec![channels as u8];
    for c in 0..channels as u8 {
        let t = u8::from(c > 0);
        sos.extend_from_slice(&[c + 1, (t << 4) | t]);
    }
    sos.extend_from_slice(&[0, 63, 0]);
    segment(out, 0xda, &sos);
}

/// [`encode_scan_body`] compiled for AVX2 with the bit-manipulation instructions (LZCNT and
/// TZCNT find a coefficient's size and the next non-zero coefficient in one instruction each)
/// where the CPU has them, else for the baseline: integer and float results, hence the bytes,
/// are the same.
fn encode_scan(
    data: &[u8],
    w: usize,
    h: usize,
    channels: usize,
    quality: u8,
    out: Vec<u8>,
) -> Vec<u8> {
    #[cfg(target_arch = "x86_64")]
    {
        #[target_feature(enable = "avx2,bmi1,bmi2,lzcnt,popcnt")]
        unsafe fn fast(
            data: &[u8],
            w: usize,
            h: usize,
            channels: usize,
            quality: u8,
            out: Vec<u8>,
        ) -> Vec<u8> {
            encode_scan_body(data, w, h, channels, quality, out)
        }
        static FAST: std::sync::OnceLock<bool> = std::sync::OnceLock::new();
        let ok = *FAST.get_or_init(|| {
            crate::cpu::simd::has_avx2()
                && std::arch::is_x86_feature_detected!("bmi1")
                && std::arch::is_x86_feature_detected!("bmi2")
                && std::arch::is_x86_feature_detected!("lzcnt")
        });
        if ok {
            // SAFETY: the CPU has every feature `fast` is compiled for (checked above).
            return unsafe { fast(data, w, h, channels, quality, out) };
        }
    }
    encode_scan_body(data, w, h, channels, quality, out)
}

/// The entropy-coded segment: MCUs of one 8×8 block per component, left to right, strips of 8
/// rows top to bottom.
#[inline(always)]
fn encode_scan_body(
    data: &[u8],
    w: usize,
    h: usize,
    channels: usize,
    quality: u8,
    mut out: Vec<u8>,
) -> Vec<u8> {
    let recip = [
        reciprocals(&quant_table(false, quality)),
        reciprocals(&quant_table(true, quality)),
    ];
    let dc = [HuffCodes::new(&LUMA_DC), HuffCodes::new(&CHROMA_DC)];
    let ac = [HuffCodes::new(&LUMA_AC), HuffCodes::new(&CHROMA_AC)];
    let pw = w.div_ceil(8) * 8;
    let mut planes = vec![vec![0f32; 8 * pw]; channels];
    let mut prev_dc = [0i32; 3];
    let mut bw = BitWriter::default();
    for y0 in (0..h).step_by(8) {
        fill_strip(data, w, h, channels, y0, pw, &mut planes);
        for bx in 0..pw / 8 {
            for (c, plane) in planes.iter().enumerate() {
                let t = usize::from(c > 0);
                let q = quantise_block(plane, pw, bx, &recip[t]);
                code_block(&mut out, &mut bw, &q, &mut prev_dc[c], &dc[t], &ac[t]);
            }
        }
    }
    bw.finish(&mut out);
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_image(w: usize, h: usize, channels: usize, seed: u32) -> Vec<u8> {
        // Smooth gradients, edges and some noise: what a composite holds.
        let mut s = seed;
        (0..w * h * channels)
            .map(|i| {
                s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                let p = i / channels;
                let (x, y) = (p % w, p / w);
                let base = (x * 255 / w.max(1) + (i % channels) * 60) as u32;
                let edge = if (x / 5 + y / 7) % 2 == 0 { 40 } else { 0 };
                ((base + edge + (s >> 28)) % 256) as u8
            })
            .collect()
    }

    fn decode(bytes: &[u8]) -> image::DynamicImage {
        image::load_from_memory_with_format(bytes, image::ImageFormat::Jpeg).expect("decodes")
    }

    fn psnr(a: &[u8], b: &[u8]) -> f64 {
        let mse = a
            .iter()
            .zip(b)
            .map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2))
            .sum::<f64>()
            / a.len() as f64;
        10.0 * (255.0 * 255.0 / mse.max(1e-9)).log10()
    }

    #[test]
    fn decodes_to_the_image_at_every_size_and_both_channel_counts() {
        for (w, h) in [(1, 1), (7, 9), (8, 8), (17, 33), (64, 3), (123, 77)] {
            for channels in [1, 3] {
                let img = test_image(w, h, channels, 5);
                let bytes = encode(&img, w, h, channels, 92).expect("encodes");
                let d = decode(&bytes);
                assert_eq!((d.width() as usize, d.height() as usize), (w, h));
                let px = if channels == 1 {
                    d.to_luma8().into_raw()
                } else {
                    d.to_rgb8().into_raw()
                };
                let p = psnr(&img, &px);
                assert!(p > 30.0, "{w}×{h}×{channels}: PSNR {p:.1} dB");
            }
        }
    }

    #[test]
    fn quality_orders_size_and_error() {
        let (w, h) = (96, 80);
        let img = test_image(w, h, 3, 9);
        let mut last: Option<(usize, f64)> = None;
        for q in [30, 60, 92, 100] {
            let bytes = encode(&img, w, h, 3, q).unwrap();
            let p = psnr(&img, &decode(&bytes).to_rgb8().into_raw());
            if let Some((n, lp)) = last {
                assert!(
                    bytes.len() > n && p > lp,
                    "q{q}: {} bytes, {p:.1} dB",
                    bytes.len()
                );
            }
            last = Some((bytes.len(), p));
        }
        // Quality 100 (all divisors 1) is near-lossless in 4:4:4 even on a noisy image.
        assert!(last.unwrap().1 > 40.0);
    }

    #[test]
    fn loses_no_more_than_the_image_crate_encoder_at_the_same_quality() {
        use image::ImageEncoder;
        let (w, h) = (160, 120);
        let img = test_image(w, h, 3, 3);
        let ours = encode(&img, w, h, 3, 92).unwrap();
        let mut theirs = Vec::new();
        image::codecs::jpeg::JpegEncoder::new_with_quality(&mut theirs, 92)
            .write_image(&img, w as u32, h as u32, image::ExtendedColorType::Rgb8)
            .unwrap();
        let p_ours = psnr(&img, &decode(&ours).to_rgb8().into_raw());
        let p_theirs = psnr(&img, &decode(&theirs).to_rgb8().into_raw());
        assert!(
            p_ours >= p_theirs - 0.3,
            "ours {p_ours:.2} dB, image crate {p_theirs:.2} dB"
        );
    }

    #[test]
    fn the_avx2_build_writes_the_same_bytes_as_the_baseline() {
        for (w, h, c) in [(123, 77, 3), (640, 48, 3), (33, 17, 1)] {
            let img = test_image(w, h, c, 21);
            let mut base = Vec::new();
            write_headers(&mut base, w, h, c, 92);
            let base = encode_scan_body(&img, w, h, c, 92, base);
            let mut disp = Vec::new();
            write_headers(&mut disp, w, h, c, 92);
            let disp = encode_scan(&img, w, h, c, 92, disp);
            assert!(base == disp, "{w}×{h}×{c}");
        }
    }

    #[test]
    fn refuses_what_baseline_jpeg_cannot_hold() {
        assert!(encode(&[], 0, 0, 3, 92).is_none());
        assert!(encode(&[0; 6], 2, 1, 2, 92).is_none());
        assert!(encode(&[0; 5], 2, 1, 3, 92).is_none());
        assert!(encode(&vec![0; 65536], 65536, 1, 1, 92).is_none());
    }

    #[test]
    fn stuffed_bytes_and_markers_are_well_formed() {
        // After SOS, every 0xFF in the scan is followed by 0x00, up to the final EOI.
        let img = test_image(200, 120, 3, 77);
        let bytes = encode(&img, 200, 120, 3, 92).unwrap();
        let sos = bytes.windows(2).position(|p| p == [0xff, 0xda]).unwrap();
        let len = usize::from(u16::from_be_bytes([bytes[sos + 2], bytes[sos + 3]]));
        let scan = &bytes[sos + 2 + len..bytes.len() - 2];
        for (i, &b) in scan.iter().enumerate() {
            if b == 0xff {
                assert_eq!(scan[i + 1], 0, "marker inside the scan at {i}");
            }
        }
        assert_eq!(&bytes[bytes.len() - 2..], &[0xff, 0xd9]);
    }
}
