//! Separable 9-tap binomial smoothing (σ = √2) before the descriptor tests, in exact integers.
//!
//! Kernel [1 8 28 56 70 56 28 8 1] / 256 per axis, edges clamped. The horizontal pass keeps the
//! unnormalised sum (at most 255·256, a u16); the vertical pass rounds once at the end, so the
//! result is the exactly rounded 2-D convolution and any backend can reproduce it.
use crate::image::Gray8;

pub const KERNEL: [u32; 9] = [1, 8, 28, 56, 70, 56, 28, 8, 1];

/// The smoothed image (see the module documentation).
pub fn smooth(src: &Gray8) -> Gray8 {
    #[cfg(target_arch = "x86_64")]
    if crate::cpu::simd::has_avx2() && src.data.len() == src.width * src.height && !src.is_empty() {
        // SAFETY: AVX2 is present and the buffer matches the size.
        return unsafe { smooth_avx2(src) };
    }
    smooth_reference(src)
}

crate::dispatch!(fn smooth_reference => smooth_body(src: &Gray8) -> Gray8);

/// The same double sum with the axes the other way round, which does not change the integers
/// (the clamped indices are separable): per output row, the vertical sum of each column
/// (≤ 255·256, u16 lanes), then the horizontal sum of those (u32) and the rounding.
///
/// The horizontal pass uses 16-bit multiply-adds on pairs of columns. They are signed, so the
/// column sums are stored biased by −32768 (at most 32512 then); the kernel sums to 256, so the
/// bias contributes exactly −32768·256 to every output, added back before the rounding.
/// Even and odd outputs come from loads one column apart and are interleaved at the end.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn smooth_avx2(src: &Gray8) -> Gray8 {
    use std::arch::x86_64::*;
    let (w, h) = (src.width, src.height);
    let mut out = Gray8::new(w, h);
    // Biased column sums with 4 clamped columns on each side, and slack for the last loads.
    let mut pad = vec![0i16; w + 32];
    let c16 = KERNEL.map(|c| _mm256_set1_epi16(c as i16));
    let bias = _mm256_set1_epi16(i16::MIN);
    // Pair weights (c_k, c_k+1) for the multiply-adds: taps 0–1, 2–3, 4–5, 6–7 and 8 alone.
    let pair = |a: u32, b: u32| _mm256_set1_epi32((a | b << 16) as i32);
    let k = &KERNEL;
    let pairs = [
        pair(k[0], k[1]),
        pair(k[2], k[3]),
        pair(k[4], k[5]),
        pair(k[6], k[7]),
        pair(k[8], 0),
    ];
    let offset = _mm256_set1_epi32(32768 * 256 + 32768);
    for y in 0..h {
        let rows: [&[u8]; 9] = std::array::from_fn(|t| {
            let yi = (y as isize + t as isize - 4).clamp(0, h as isize - 1) as usize;
            &src.data[yi * w..(yi + 1) * w]
        });
        let cols = &mut pad[4..4 + w];
        let mut x = 0;
        while x + 16 <= w {
            let mut acc = _mm256_setzero_si256();
            for (r, c) in rows.iter().zip(&c16) {
                let v = _mm256_cvtepu8_epi16(_mm_loadu_si128(r.as_ptr().add(x) as *const __m128i));
                acc = _mm256_add_epi16(acc, _mm256_mullo_epi16(v, *c));
            }
            let biased = _mm256_xor_si256(acc, bias);
            _mm256_storeu_si256(cols.as_mut_ptr().add(x) as *mut __m256i, biased);
            x += 16;
        }
        for (i, col) in cols.iter_mut().enumerate().skip(x) {
            let s: u32 = rows.iter().zip(k).map(|(r, &c)| c * r[i] as u32).sum();
            *col = (s as u16 ^ 0x8000) as i16;
        }
        let (first, last) = (pad[4], pad[3 + w]);
        pad[..4].fill(first);
        pad[4 + w..8 + w].fill(last);
        let orow = &mut out.data[y * w..(y + 1) * w];
        let base = pad.as_ptr();
        let mut x = 0;
        while x + 16 <= w {
            let (mut even, mut odd) = (offset, offset);
            for (t, p) in pairs.iter().enumerate() {
                let e = _mm256_loadu_si256(base.add(x + 2 * t) as *const __m256i);
                let o = _mm256_loadu_si256(base.add(x + 2 * t + 1) as *const __m256i);
                even = _mm256_add_epi32(even, _mm256_madd_epi16(e, *p));
                odd = _mm256_add_epi32(odd, _mm256_madd_epi16(o, *p));
            }
            // Lane i: output x + 2i in the low half, x + 2i + 1 in the high half.
            let both = _mm256_or_si256(
                _mm256_srli_epi32::<16>(even),
                _mm256_slli_epi32::<16>(_mm256_srli_epi32::<16>(odd)),
            );
            let bytes = _mm256_packus_epi16(both, both);
            let bytes = _mm256_permute4x64_epi64::<0b1000>(bytes);
            _mm_storeu_si128(
                orow.as_mut_ptr().add(x) as *mut __m128i,
                _mm256_castsi256_si128(bytes),
            );
            x += 16;
        }
        for (i, o) in orow.iter_mut().enumerate().skip(x) {
            let s: i32 = (0..9).map(|t| k[t] as i32 * pad[i + t] as i32).sum();
            *o = ((s + 32768 * 256 + 32768) >> 16) as u8;
        }
    }
    out
}

#[inline(always)]
fn smooth_body(src: &Gray8) -> Gray8 {
    let (w, h) = (src.width, src.height);
    let mut out = Gray8::new(w, h);
    if w == 0 || h == 0 {
        return out;
    }
    let mut tmp = vec![0u16; w * h];
    for y in 0..h {
        let row = &src.data[y * w..(y + 1) * w];
        let trow = &mut tmp[y * w..(y + 1) * w];
        let edge = |x: usize| {
            let mut s = 0u32;
            for (k, &c) in KERNEL.iter().enumerate() {
                let xi = (x as isize + k as isize - 4).clamp(0, w as isize - 1) as usize;
                s += c * row[xi] as u32;
            }
            s as u16
        };
        if w > 8 {
            for x in (0..4).chain(w - 4..w) {
                trow[x] = edge(x);
            }
            // Interior: nine shifted slices, so the loop runs over contiguous lanes.
            let n = w - 8;
            let out = &mut trow[4..4 + n];
            out.iter_mut().for_each(|v| *v = 0);
            for (k, &c) in KERNEL.iter().enumerate() {
                let c = c as u16;
                for (o, &p) in out.iter_mut().zip(&row[k..k + n]) {
                    *o += c * p as u16;
                }
            }
        } else {
            for (x, t) in trow.iter_mut().enumerate() {
                *t = edge(x);
            }
        }
    }
    let mut acc = vec![0u32; w];
    for y in 0..h {
        acc.iter_mut().for_each(|a| *a = 0);
        for (k, &c) in KERNEL.iter().enumerate() {
            let yi = (y as isize + k as isize - 4).clamp(0, h as isize - 1) as usize;
            let trow = &tmp[yi * w..(yi + 1) * w];
            for (a, &t) in acc.iter_mut().zip(trow) {
                *a += c * t as u32;
            }
        }
        for (o, &a) in out.data[y * w..(y + 1) * w].iter_mut().zip(&acc) {
            *o = ((a + 32768) >> 16) as u8;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kernel_sums_to_256() {
        assert_eq!(KERNEL.iter().sum::<u32>(), 256);
    }

    #[test]
    fn impulse_response_is_the_kernel_product() {
        let mut img = Gray8::new(9, 9);
        img.set(4, 4, 255);
        let s = smooth(&img);
        // Centre: 255 * 70 * 70 / 65536 = 19.07 -> 19.
        assert_eq!(s.get(4, 4), 19);
        assert_eq!(s.get(0, 0), 0);
        assert_eq!(s.get(4, 3), ((255 * 70 * 56 + 32768) >> 16) as u8);
    }

    #[test]
    fn both_kernels_equal_the_direct_double_sum() {
        let mut r = crate::rng::SplitMix64::new(3);
        for &(w, h) in &[
            (1, 1),
            (3, 5),
            (15, 4),
            (16, 9),
            (17, 2),
            (33, 31),
            (100, 20),
        ] {
            let img = Gray8::from_vec(w, h, (0..w * h).map(|_| r.next_u64() as u8).collect());
            let got = smooth(&img);
            assert_eq!(got, smooth_reference(&img), "{w}x{h}");
            let at = |x: isize, y: isize| {
                let x = x.clamp(0, w as isize - 1) as usize;
                let y = y.clamp(0, h as isize - 1) as usize;
                img.get(x, y) as u32
            };
            for y in 0..h as isize {
                for x in 0..w as isize {
                    let mut s = 0u32;
                    for (j, &cj) in KERNEL.iter().enumerate() {
                        for (i, &ci) in KERNEL.iter().enumerate() {
                            s += cj * ci * at(x + i as isize - 4, y + j as isize - 4);
                        }
                    }
                    assert_eq!(got.get(x as usize, y as usize), ((s + 32768) >> 16) as u8);
                }
            }
        }
        let white = Gray8::from_vec(40, 3, vec![255; 120]);
        assert!(smooth(&white).data.iter().all(|&v| v == 255));
    }

    #[test]
    fn constant_is_preserved_at_edges() {
        let img = Gray8::from_vec(3, 5, vec![77; 15]);
        assert!(smooth(&img).data.iter().all(|&v| v == 77));
    }
}
