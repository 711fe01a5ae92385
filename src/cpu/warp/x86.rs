//! AVX2 kernel of the bilinear warp ([`crate::cpu::warp`]), eight destination pixels per step.
//!
//! Bit-identical to the scalar reference: the same f32 operations in the same order (IEEE add,
//! multiply and divide are correctly rounded in every lane, and no multiply-add is fused), the
//! same validity comparisons (ordered, so NaN fails them), truncation of non-negative values for
//! floor. Three differences in how it reads the source, none of which changes a value:
//!
//! * the two bytes of a row of the 2×2 neighbourhood come from one 4-byte gather at (x0, y0), so
//!   at x0 = W−1 the right neighbour is the next byte instead of the clamped x1 = W−1; there
//!   u = W−1 exactly, fx = 0, and `p00 + 0·(p10 − p00)` is `p00` whatever `p10` is;
//! * the lower row is read at y0 + 1 without clamping (the padding row at y0 = H−1), where fy = 0
//!   for the same reason;
//! * when the eight neighbourhoods of a step lie within 16 bytes of a row, the words come from
//!   one load per row and a byte shuffle instead of the gathers: the same bytes.
//!
//! Invalid lanes sample index 0 and are masked out.
use crate::cpu::warp::RowStats;
use std::arch::x86_64::*;

/// Warps `out.len()` pixels of destination row `y` from column `x_begin` on, writing values and
/// mask bytes, and adds their statistics to `stats` when given.
///
/// # Safety
/// The CPU must support AVX2. `src` must hold the `sw × sh` source followed by at least
/// `sw + 4` more bytes, with `(sh + 1) · sw + 4 < 2³¹`; `mask.len() == out.len()`; `stats.rgb`
/// must hold at least `3 · out.len()` bytes.
#[target_feature(enable = "avx2")]
#[allow(clippy::too_many_arguments)]
pub(crate) unsafe fn warp_span(
    src: &[u8],
    sw: usize,
    sh: usize,
    h: &[f32; 9],
    y: usize,
    x_begin: usize,
    out: &mut [u8],
    mask: &mut [u8],
    mut stats: Option<RowStats>,
) {
    let n = out.len();
    debug_assert!(mask.len() == n && src.len() >= (sh + 1) * sw + 4);
    let yf = y as f32;
    let (hy0, hy1, hy2) = (h[1] * yf, h[4] * yf, h[7] * yf);
    let h0 = _mm256_set1_ps(h[0]);
    let h2 = _mm256_set1_ps(h[2]);
    let h3 = _mm256_set1_ps(h[3]);
    let h5 = _mm256_set1_ps(h[5]);
    let h6 = _mm256_set1_ps(h[6]);
    let h8 = _mm256_set1_ps(h[8]);
    let (hy0, hy1, hy2) = (
        _mm256_set1_ps(hy0),
        _mm256_set1_ps(hy1),
        _mm256_set1_ps(hy2),
    );
    let umax = _mm256_set1_ps((sw - 1) as f32);
    let vmax = _mm256_set1_ps((sh - 1) as f32);
    let zero = _mm256_setzero_ps();
    let half = _mm256_set1_ps(0.5);
    let iota = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
    let stride = _mm256_set1_epi32(sw as i32);
    let byte = _mm256_set1_epi32(0xff);
    let max_level = _mm256_set1_epi32(255);
    let one = _mm256_set1_epi32(1);
    let take_low = _mm256_setr_epi32(0, 4, 1, 5, 0, 0, 0, 0);
    let bytes4 = _mm256_set1_epi32(0x0101_0101);
    let byte_order = _mm256_set1_epi32(0x0302_0100);
    let row0 = src.as_ptr() as *const i32;
    let row1 = src.as_ptr().add(sw) as *const i32;
    let mut acc = SumLanes::new();
    let mut i = 0;
    while i < n {
        let lanes = (n - i).min(8);
        let xf = _mm256_cvtepi32_ps(_mm256_add_epi32(
            _mm256_set1_epi32((x_begin + i) as i32),
            iota,
        ));
        let xs = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(h0, xf), hy0), h2);
        let ys = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(h3, xf), hy1), h5);
        let w = _mm256_add_ps(_mm256_add_ps(_mm256_mul_ps(h6, xf), hy2), h8);
        let u = _mm256_div_ps(xs, w);
        let v = _mm256_div_ps(ys, w);
        let mut ok = _mm256_and_ps(
            _mm256_cmp_ps::<_CMP_GT_OQ>(w, zero),
            _mm256_cmp_ps::<_CMP_GE_OQ>(u, zero),
        );
        ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_LE_OQ>(u, umax));
        ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_GE_OQ>(v, zero));
        ok = _mm256_and_ps(ok, _mm256_cmp_ps::<_CMP_LE_OQ>(v, vmax));
        if lanes < 8 {
            let inside = _mm256_cmpgt_epi32(_mm256_set1_epi32(lanes as i32), iota);
            ok = _mm256_and_ps(ok, _mm256_castsi256_ps(inside));
        }
        let oki = _mm256_castps_si256(ok);
        let (u, v) = (_mm256_and_ps(u, ok), _mm256_and_ps(v, ok));
        let (xi, yi) = (_mm256_cvttps_epi32(u), _mm256_cvttps_epi32(v));
        let fx = _mm256_sub_ps(u, _mm256_cvtepi32_ps(xi));
        let fy = _mm256_sub_ps(v, _mm256_cvtepi32_ps(yi));
        let idx = _mm256_add_epi32(_mm256_mullo_epi32(yi, stride), xi);
        let (g0, g1) = match window_start(idx, ok, lanes, src.len(), sw) {
            // All eight lanes read within 16 bytes of one source row (the usual case when the
            // thermal frame is magnified into the RGB frame): one load per row and a byte
            // shuffle give the same words as the gathers, which are slow on some CPUs.
            Some(lo) => {
                let w0 = _mm256_broadcastsi128_si256(_mm_loadu_si128(
                    src.as_ptr().add(lo) as *const __m128i
                ));
                let w1 = _mm256_broadcastsi128_si256(_mm_loadu_si128(
                    src.as_ptr().add(sw + lo) as *const __m128i
                ));
                let off = _mm256_sub_epi32(idx, _mm256_set1_epi32(lo as i32));
                let ctrl = _mm256_add_epi32(_mm256_mullo_epi32(off, bytes4), byte_order);
                (_mm256_shuffle_epi8(w0, ctrl), _mm256_shuffle_epi8(w1, ctrl))
            }
            None => (
                _mm256_i32gather_epi32::<1>(row0, idx),
                _mm256_i32gather_epi32::<1>(row1, idx),
            ),
        };
        let p00 = _mm256_cvtepi32_ps(_mm256_and_si256(g0, byte));
        let p10 = _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32::<8>(g0), byte));
        let p01 = _mm256_cvtepi32_ps(_mm256_and_si256(g1, byte));
        let p11 = _mm256_cvtepi32_ps(_mm256_and_si256(_mm256_srli_epi32::<8>(g1), byte));
        let top = _mm256_add_ps(p00, _mm256_mul_ps(fx, _mm256_sub_ps(p10, p00)));
        let bot = _mm256_add_ps(p01, _mm256_mul_ps(fx, _mm256_sub_ps(p11, p01)));
        let val = _mm256_add_ps(top, _mm256_mul_ps(fy, _mm256_sub_ps(bot, top)));
        let level = _mm256_min_epi32(_mm256_cvttps_epi32(_mm256_add_ps(val, half)), max_level);
        let level = _mm256_and_si256(level, oki);
        let valid = _mm256_and_si256(oki, one);
        // Words 0..4 of each lane: levels then mask bytes; gather the low halves of both lanes.
        let words = _mm256_packus_epi32(level, valid);
        let bytes = _mm256_packus_epi16(words, words);
        let packed = _mm256_castsi256_si128(_mm256_permutevar8x32_epi32(bytes, take_low));
        if lanes == 8 {
            _mm_storel_epi64(out.as_mut_ptr().add(i) as *mut __m128i, packed);
            _mm_storel_epi64(
                mask.as_mut_ptr().add(i) as *mut __m128i,
                _mm_unpackhi_epi64(packed, packed),
            );
        } else {
            let mut tmp = [0u8; 16];
            _mm_storeu_si128(tmp.as_mut_ptr() as *mut __m128i, packed);
            out[i..].copy_from_slice(&tmp[..lanes]);
            mask[i..].copy_from_slice(&tmp[8..8 + lanes]);
        }
        if let Some(st) = &mut stats {
            let a = _mm256_i32gather_epi32::<4>(st.palette_luma.as_ptr(), level);
            let a = _mm256_and_si256(a, oki);
            let b = _mm256_and_si256(crate::cpu::gray::luma_x8(&st.rgb[3 * i..]), oki);
            acc.add(valid, a, b);
            if acc.steps == SumLanes::MAX_STEPS {
                acc.flush(st.sums);
            }
        }
        i += 8;
    }
    if let Some(st) = stats {
        acc.flush(st.sums);
    }
}

/// The first byte of a 16-byte window of the source that holds the 4-byte words at `idx` of
/// all eight lanes, in the upper row and (at `sw` further) the lower one; None when a lane is
/// invalid, the step is partial, the words are further apart or the window would end past `src`.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn window_start(
    idx: __m256i,
    ok: __m256,
    lanes: usize,
    src_len: usize,
    sw: usize,
) -> Option<usize> {
    if lanes < 8 || _mm256_movemask_ps(ok) != 0xff {
        return None;
    }
    let m = _mm_min_epi32(
        _mm256_castsi256_si128(idx),
        _mm256_extracti128_si256::<1>(idx),
    );
    let m = _mm_min_epi32(m, _mm_shuffle_epi32::<0b01_00_11_10>(m));
    let m = _mm_min_epi32(m, _mm_shuffle_epi32::<0b10_11_00_01>(m));
    let lo = _mm_cvtsi128_si32(m);
    // Every word must end within the window: idx − lo + 3 ≤ 15.
    let far = _mm256_cmpgt_epi32(
        _mm256_sub_epi32(idx, _mm256_set1_epi32(lo)),
        _mm256_set1_epi32(12),
    );
    let lo = lo as usize;
    (_mm256_movemask_epi8(far) == 0 && sw + lo + 16 <= src_len).then_some(lo)
}

/// Per-lane i32 partial sums of the overlay statistics, flushed into u64 before they can
/// overflow (each step adds at most 255² per lane).
struct SumLanes {
    count: __m256i,
    a: __m256i,
    aa: __m256i,
    b: __m256i,
    bb: __m256i,
    steps: usize,
}

impl SumLanes {
    const MAX_STEPS: usize = 16384;

    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn new() -> Self {
        let z = _mm256_setzero_si256();
        SumLanes {
            count: z,
            a: z,
            aa: z,
            b: z,
            bb: z,
            steps: 0,
        }
    }

    /// Values are 0..=255 in i32 lanes, so a 16-bit multiply-add of a value with itself is its
    /// square.
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn add(&mut self, valid: __m256i, a: __m256i, b: __m256i) {
        self.count = _mm256_add_epi32(self.count, valid);
        self.a = _mm256_add_epi32(self.a, a);
        self.aa = _mm256_add_epi32(self.aa, _mm256_madd_epi16(a, a));
        self.b = _mm256_add_epi32(self.b, b);
        self.bb = _mm256_add_epi32(self.bb, _mm256_madd_epi16(b, b));
        self.steps += 1;
    }

    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn flush(&mut self, s: &mut crate::cpu::stats::OverlaySums) {
        s.count += lane_total(self.count);
        s.sum_warped += lane_total(self.a);
        s.sum_sq_warped += lane_total(self.aa);
        s.sum_rgb += lane_total(self.b);
        s.sum_sq_rgb += lane_total(self.bb);
        *self = Self::new();
    }
}

/// The sum of eight non-negative i32 lanes.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn lane_total(v: __m256i) -> u64 {
    let mut l = [0u32; 8];
    _mm256_storeu_si256(l.as_mut_ptr() as *mut __m256i, v);
    l.iter().map(|&x| x as u64).sum()
}
