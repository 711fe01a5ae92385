//! Exact integer downscaling for the pyramid: 2×2 box halving and fixed-point bilinear resampling.
//!
//! Sample positions come from per-row and per-column tables built on the host so the GPU needs no
//! 64-bit arithmetic: destination pixel `x` samples source position
//! `(x + 0.5) * sw / dw - 0.5`, clamped to `[0, sw - 1]`, as an integer index and an 8-bit fraction.
use crate::image::Gray8;

/// One axis of a resampling table: the left/top source index and the 8-bit weight of the next one.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct AxisTable {
    pub index: Vec<u32>,
    pub frac: Vec<u32>,
}

/// Builds the sampling table for resampling `src_len` pixels to `dst_len` pixels.
pub fn axis_table(src_len: usize, dst_len: usize) -> AxisTable {
    let mut index = Vec::with_capacity(dst_len);
    let mut frac = Vec::with_capacity(dst_len);
    let (s, d) = (src_len as i64, dst_len as i64);
    for x in 0..d {
        // Position in 1/256 source pixels: ((2x + 1) * s - d) * 128 / d.
        let num = ((2 * x + 1) * s - d) * 128;
        let p = num.div_euclid(d).clamp(0, (s - 1) * 256);
        let i = p >> 8;
        let f = if i >= s - 1 { 0 } else { p & 255 };
        index.push(i as u32);
        frac.push(f as u32);
    }
    AxisTable { index, frac }
}

/// Fixed-point bilinear resample of `src` to `dst_w` × `dst_h` using the tables of [`axis_table`].
pub fn resize_bilinear(src: &Gray8, dst_w: usize, dst_h: usize) -> Gray8 {
    let tx = axis_table(src.width, dst_w);
    let ty = axis_table(src.height, dst_h);
    let mut dst = Gray8::new(dst_w, dst_h);
    if dst_w == 0 || dst_h == 0 || src.is_empty() {
        return dst;
    }
    use rayon::prelude::*;
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::simd::has_avx2() && src.width < 1 << 30 {
        // One padding column: the kernel reads column x0 + 1 where x0 = w − 1 (with weight 0).
        let fresh = || vec![0u16; src.width + 1];
        dst.data
            .par_chunks_mut(dst_w)
            .enumerate()
            .for_each_init(fresh, |col, (y, row)| {
                // SAFETY: AVX2 is present; `col` holds w + 1 entries; the tables hold in-range
                // indices (at most w − 1, h − 1) and fractions ≤ 255, zero at the last index.
                unsafe { resize_row_avx2(src, &tx, &ty, y, row, col) }
            });
        return dst;
    }
    dst.data
        .par_chunks_mut(dst_w)
        .enumerate()
        .for_each(|(y, row)| resize_row(src, &tx, &ty, y, row));
    dst
}

/// [`resize_row_body`] with the two axes taken one after the other: first the two source rows
/// blended over every column, `col[i] = r0[i]·(256 − fy) + r1[i]·fy` (at most 255·256, so u16),
/// then `(col[x0]·(256 − fx) + col[x0 + 1]·fx + 32768) >> 16` per output pixel. Expanding both
/// forms gives the same four products, so the integers equal [`bilinear_fixed`]'s.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn resize_row_avx2(
    src: &Gray8,
    tx: &AxisTable,
    ty: &AxisTable,
    y: usize,
    row: &mut [u8],
    col: &mut [u16],
) {
    use std::arch::x86_64::*;
    let sw = src.width;
    let y0 = ty.index[y] as usize;
    let y1 = (y0 + 1).min(src.height - 1);
    let fy = ty.frac[y] as u16;
    let r0 = &src.data[y0 * sw..(y0 + 1) * sw];
    let r1 = &src.data[y1 * sw..(y1 + 1) * sw];
    let (wa, wb) = (
        _mm256_set1_epi16((256 - fy) as i16),
        _mm256_set1_epi16(fy as i16),
    );
    let mut i = 0;
    while i + 16 <= sw {
        let a = _mm256_cvtepu8_epi16(_mm_loadu_si128(r0.as_ptr().add(i) as *const __m128i));
        let b = _mm256_cvtepu8_epi16(_mm_loadu_si128(r1.as_ptr().add(i) as *const __m128i));
        let v = _mm256_add_epi16(_mm256_mullo_epi16(a, wa), _mm256_mullo_epi16(b, wb));
        _mm256_storeu_si256(col.as_mut_ptr().add(i) as *mut __m256i, v);
        i += 16;
    }
    for j in i..sw {
        col[j] = r0[j] as u16 * (256 - fy) + r1[j] as u16 * fy;
    }
    let n = row.len();
    let base = col.as_ptr() as *const i32;
    let low = _mm256_set1_epi32(0xffff);
    let full = _mm256_set1_epi32(256);
    let round = _mm256_set1_epi32(32768);
    let take = _mm256_setr_epi32(0, 4, 0, 0, 0, 0, 0, 0);
    let mut x = 0;
    while x + 8 <= n {
        let idx = _mm256_loadu_si256(tx.index.as_ptr().add(x) as *const __m256i);
        let f = _mm256_loadu_si256(tx.frac.as_ptr().add(x) as *const __m256i);
        // Entries x0 and x0 + 1 in one 4-byte load (2-byte scale).
        let g = _mm256_i32gather_epi32::<2>(base, idx);
        let left = _mm256_mullo_epi32(_mm256_and_si256(g, low), _mm256_sub_epi32(full, f));
        let right = _mm256_mullo_epi32(_mm256_srli_epi32::<16>(g), f);
        let v = _mm256_srli_epi32::<16>(_mm256_add_epi32(_mm256_add_epi32(left, right), round));
        let words = _mm256_packus_epi32(v, v);
        let bytes = _mm256_packus_epi16(words, words);
        let out = _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(bytes, take));
        _mm_storel_epi64(row.as_mut_ptr().add(x) as *mut __m128i, out);
        x += 8;
    }
    for (o, (&x0, &fx)) in row[x..]
        .iter_mut()
        .zip(tx.index[x..n].iter().zip(&tx.frac[x..n]))
    {
        let (a, b) = (col[x0 as usize] as u32, col[x0 as usize + 1] as u32);
        *o = ((a * (256 - fx) + b * fx + 32768) >> 16) as u8;
    }
}

crate::dispatch!(fn resize_row => resize_row_body(src: &Gray8, tx: &AxisTable, ty: &AxisTable, y: usize, row: &mut [u8]));

#[inline(always)]
fn resize_row_body(src: &Gray8, tx: &AxisTable, ty: &AxisTable, y: usize, row: &mut [u8]) {
    let sw = src.width;
    let y0 = ty.index[y] as usize;
    let y1 = (y0 + 1).min(src.height - 1);
    let fy = ty.frac[y];
    let r0 = &src.data[y0 * sw..(y0 + 1) * sw];
    let r1 = &src.data[y1 * sw..(y1 + 1) * sw];
    let n = row.len();
    for ((out, &x0), &fx) in row.iter_mut().zip(&tx.index[..n]).zip(&tx.frac[..n]) {
        let x0 = x0 as usize;
        let x1 = (x0 + 1).min(sw - 1);
        *out = bilinear_fixed(r0[x0], r0[x1], r1[x0], r1[x1], fx, fy);
    }
}

/// The rounding rule every backend uses: weights out of 256 per axis, +0.5 before the shift.
#[inline(always)]
pub fn bilinear_fixed(p00: u8, p01: u8, p10: u8, p11: u8, fx: u32, fy: u32) -> u8 {
    let top = p00 as u32 * (256 - fx) + p01 as u32 * fx;
    let bot = p10 as u32 * (256 - fx) + p11 as u32 * fx;
    ((top * (256 - fy) + bot * fy + 32768) >> 16) as u8
}

/// 2×2 box average, rounding half up; an odd last row or column is dropped.
pub fn halve(src: &Gray8) -> Gray8 {
    let (w, h) = (src.width / 2, src.height / 2);
    let mut dst = Gray8::new(w, h);
    for y in 0..h {
        let r0 = &src.data[2 * y * src.width..];
        let r1 = &src.data[(2 * y + 1) * src.width..];
        for x in 0..w {
            let s =
                r0[2 * x] as u32 + r0[2 * x + 1] as u32 + r1[2 * x] as u32 + r1[2 * x + 1] as u32;
            dst.data[y * w + x] = ((s + 2) >> 2) as u8;
        }
    }
    dst
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn same_size_is_identity() {
        let img = Gray8::from_vec(5, 3, (0..15).map(|v| v as u8 * 17).collect());
        assert_eq!(resize_bilinear(&img, 5, 3), img);
    }

    #[test]
    fn table_centres_map_exactly() {
        // 4 -> 2: destination centres sit between source pixels 0,1 and 2,3.
        let t = axis_table(4, 2);
        assert_eq!(t.index, vec![0, 2]);
        assert_eq!(t.frac, vec![128, 128]);
    }

    #[test]
    fn halve_rounds_half_up() {
        let img = Gray8::from_vec(3, 2, vec![0, 1, 9, 1, 1, 9]);
        let h = halve(&img);
        assert_eq!((h.width, h.height), (1, 1));
        assert_eq!(h.data, vec![1]);
    }

    #[test]
    fn resampling_equals_the_fixed_point_definition() {
        let mut r = crate::rng::SplitMix64::new(12);
        for &((sw, sh), (dw, dh)) in &[
            ((1024, 576), (853, 480)),
            ((37, 19), (30, 16)),
            ((16, 16), (17, 15)),
            ((5, 3), (40, 7)),
            ((1, 1), (9, 2)),
            ((100, 2), (3, 1)),
        ] {
            let src = Gray8::from_vec(sw, sh, (0..sw * sh).map(|_| r.next_u64() as u8).collect());
            let out = resize_bilinear(&src, dw, dh);
            let (tx, ty) = (axis_table(sw, dw), axis_table(sh, dh));
            for y in 0..dh {
                let (y0, fy) = (ty.index[y] as usize, ty.frac[y]);
                let y1 = (y0 + 1).min(sh - 1);
                for x in 0..dw {
                    let (x0, fx) = (tx.index[x] as usize, tx.frac[x]);
                    let x1 = (x0 + 1).min(sw - 1);
                    let want = bilinear_fixed(
                        src.get(x0, y0),
                        src.get(x1, y0),
                        src.get(x0, y1),
                        src.get(x1, y1),
                        fx,
                        fy,
                    );
                    assert_eq!(out.get(x, y), want, "{sw}x{sh} -> {dw}x{dh} at ({x},{y})");
                }
            }
        }
    }

    #[test]
    fn constant_image_stays_constant() {
        let img = Gray8::from_vec(17, 33, vec![200; 17 * 33]);
        let r = resize_bilinear(&img, 7, 11);
        assert!(r.data.iter().all(|&v| v == 200));
    }
}
