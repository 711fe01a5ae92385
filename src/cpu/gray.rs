//! RGB -> gray with integer BT.601 weights, so every backend agrees to the bit.

/// Luma of one pixel: (77 R + 150 G + 29 B + 128) >> 8. The weights sum to 256.
#[inline]
pub fn luma(r: u8, g: u8, b: u8) -> u8 {
    ((77 * r as u32 + 150 * g as u32 + 29 * b as u32 + 128) >> 8) as u8
}

/// Converts interleaved RGB (`rgb.len() == 3 * out.len()`) to luma.
pub fn rgb_to_gray(rgb: &[u8], out: &mut [u8]) {
    use rayon::prelude::*;
    assert_eq!(rgb.len(), out.len() * 3);
    const CHUNK: usize = 16384;
    out.par_chunks_mut(CHUNK)
        .zip(rgb.par_chunks(CHUNK * 3))
        .for_each(|(o, p)| gray_chunk(p, o));
}

/// [`rgb_to_gray`] on the calling thread, for callers that convert a row at a time.
pub(crate) fn gray_chunk(rgb: &[u8], out: &mut [u8]) {
    assert_eq!(rgb.len(), out.len() * 3);
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::simd::has_avx2() {
        // SAFETY: AVX2 is present; `rgb` holds 3 bytes per output byte (checked by the caller).
        unsafe { gray_chunk_avx2(rgb, out) };
        return;
    }
    gray_chunk_body(rgb, out)
}

/// 32 pixels per step through [`luma_x8`]; the last few pixels, whose 32-byte loads would run
/// past the buffer, go through [`luma`].
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn gray_chunk_avx2(rgb: &[u8], out: &mut [u8]) {
    use std::arch::x86_64::*;
    let n = out.len();
    let order = _mm256_setr_epi32(0, 4, 1, 5, 2, 6, 3, 7);
    let mut i = 0;
    while 3 * (i + 32) + 8 <= rgb.len() && i + 32 <= n {
        let p = &rgb[3 * i..];
        let a = luma_x8(p);
        let b = luma_x8(&p[24..]);
        let c = luma_x8(&p[48..]);
        let d = luma_x8(&p[72..]);
        // packs interleave 128-bit lanes; the final permute restores pixel order.
        let bytes = _mm256_packus_epi16(_mm256_packus_epi32(a, b), _mm256_packus_epi32(c, d));
        let bytes = _mm256_permutevar8x32_epi32(bytes, order);
        _mm256_storeu_si256(out.as_mut_ptr().add(i) as *mut __m256i, bytes);
        i += 32;
    }
    gray_chunk_body(&rgb[3 * i..], &mut out[i..]);
}

/// Luma (77 R + 150 G + 29 B + 128) >> 8 of the first 8 pixels of `rgb` in i32 lanes; pixels
/// past the end of a shorter slice read as 0. Two 16-bit multiply-adds per pixel: (R, G)·(77, 150)
/// and (B, 1)·(29, 128).
#[cfg(target_arch = "x86_64")]
#[inline]
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn luma_x8(rgb: &[u8]) -> std::arch::x86_64::__m256i {
    use std::arch::x86_64::*;
    let raw = if rgb.len() >= 32 {
        _mm256_loadu_si256(rgb.as_ptr() as *const __m256i)
    } else {
        let mut tmp = [0u8; 32];
        let k = rgb.len().min(24);
        tmp[..k].copy_from_slice(&rgb[..k]);
        _mm256_loadu_si256(tmp.as_ptr() as *const __m256i)
    };
    // Pixels 0..4 (bytes 0..12) into the low lane, pixels 4..8 (bytes 12..24) into the high one.
    let x = _mm256_permutevar8x32_epi32(raw, _mm256_setr_epi32(0, 1, 2, 2, 3, 4, 5, 5));
    let z = -1i8;
    #[rustfmt::skip]
    let rg = _mm256_setr_epi8(
        0, z, 1, z, 3, z, 4, z, 6, z, 7, z, 9, z, 10, z,
        0, z, 1, z, 3, z, 4, z, 6, z, 7, z, 9, z, 10, z,
    );
    #[rustfmt::skip]
    let bl = _mm256_setr_epi8(
        2, z, z, z, 5, z, z, z, 8, z, z, z, 11, z, z, z,
        2, z, z, z, 5, z, z, z, 8, z, z, z, 11, z, z, z,
    );
    // 16-bit pairs (R, G) and (B, 1) per pixel, so two multiply-adds form the whole sum.
    let rg = _mm256_shuffle_epi8(x, rg);
    let b1 = _mm256_or_si256(_mm256_shuffle_epi8(x, bl), _mm256_set1_epi32(1 << 16));
    let s = _mm256_add_epi32(
        _mm256_madd_epi16(rg, _mm256_set1_epi32((150 << 16) | 77)),
        _mm256_madd_epi16(b1, _mm256_set1_epi32((128 << 16) | 29)),
    );
    _mm256_srli_epi32::<8>(s)
}

fn gray_chunk_body(rgb: &[u8], out: &mut [u8]) {
    for (o, p) in out.iter_mut().zip(rgb.chunks_exact(3)) {
        *o = luma(p[0], p[1], p[2]);
    }
}

/// Convenience wrapper over [`rgb_to_gray`].
pub fn gray_of(img: &crate::image::Rgb8) -> crate::image::Gray8 {
    let mut g = crate::image::Gray8::new(img.width, img.height);
    rgb_to_gray(&img.data, &mut g.data);
    g
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vector_conversion_equals_luma() {
        let mut r = crate::rng::SplitMix64::new(2);
        for n in [0, 1, 31, 32, 33, 34, 35, 64, 100, 16385, 40000] {
            let rgb: Vec<u8> = (0..3 * n).map(|_| r.next_u64() as u8).collect();
            let mut out = vec![0u8; n];
            rgb_to_gray(&rgb, &mut out);
            for (i, p) in rgb.chunks_exact(3).enumerate() {
                assert_eq!(out[i], luma(p[0], p[1], p[2]), "n {n} pixel {i}");
            }
        }
    }

    #[test]
    fn luma_extremes_and_weights() {
        assert_eq!(luma(0, 0, 0), 0);
        assert_eq!(luma(255, 255, 255), 255);
        assert_eq!(luma(255, 0, 0), 77);
        assert_eq!(luma(0, 255, 0), 149);
        assert_eq!(luma(0, 0, 255), 29);
    }
}
