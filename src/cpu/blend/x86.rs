//! AVX2 kernel of the blend ([`crate::cpu::blend`]), eight pixels per step.
//!
//! The scalar kernel looks every byte up in the table of all outputs, entry (C, v) for palette
//! channel value C and RGB channel value v; this one evaluates the formula in the lanes instead
//! (three table gathers per step cost more than the arithmetic on CPUs with slow gathers), with
//! the same f32 operations in the same order (no fused multiply-add), clamps with `max`/`min`
//! (`max(NaN, 0)` is 0, where the scalar clamp keeps NaN and its cast then gives 0: the same
//! byte) and rounds half away from zero as truncation plus one where the fraction is ≥ 0.5,
//! exactly as `round_clamp` does: the table's bytes. Pixels whose mask byte is 0 keep their
//! bytes.
//!
//! It reads the RGB pixels from `src` and writes every byte of `dst` (blended or copied), so the
//! output needs no copy of the frame beforehand and may start uninitialised.
use crate::cpu::blend::BlendParams;
use std::arch::x86_64::*;
use std::mem::MaybeUninit;

/// Writes into `dst` the `valid.len()` interleaved RGB pixels of `src`, blended with the palette
/// colours `palette[warped[i]]` (R | G << 8 | B << 16) where `valid[i] != 0`, with the blend
/// parameters `p`.
///
/// # Safety
/// The CPU must support AVX2. `dst.len() == src.len() == 3 * valid.len()`,
/// `warped.len() == valid.len()`.
#[target_feature(enable = "avx2")]
pub(crate) unsafe fn blend_span(
    dst: &mut [MaybeUninit<u8>],
    src: &[u8],
    warped: &[u8],
    valid: &[u8],
    palette: &[i32; 256],
    p: &BlendParams,
) {
    let n = valid.len();
    debug_assert!(dst.len() == 3 * n && src.len() == 3 * n && warped.len() == n);
    let out = dst.as_mut_ptr() as *mut u8;
    let k = Consts::new(p);
    let byte = _mm256_set1_epi32(0xff);
    let spread = _mm256_setr_epi32(0, 1, 2, 2, 3, 4, 5, 5);
    let join = _mm256_setr_epi32(0, 1, 2, 4, 5, 6, 0, 0);
    let z = -1i8;
    #[rustfmt::skip]
    let unpack = _mm256_setr_epi8(
        0, 1, 2, z, 3, 4, 5, z, 6, 7, 8, z, 9, 10, 11, z,
        0, 1, 2, z, 3, 4, 5, z, 6, 7, 8, z, 9, 10, 11, z,
    );
    #[rustfmt::skip]
    let pack = _mm256_setr_epi8(
        0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, z, z, z, z,
        0, 1, 2, 4, 5, 6, 8, 9, 10, 12, 13, 14, z, z, z, z,
    );
    let mut i = 0;
    while i < n {
        let lanes = (n - i).min(8);
        let (mut vb, mut wb, mut pb) = ([0u8; 8], [0u8; 8], [0u8; 32]);
        let (vp, wp) = if lanes == 8 {
            (valid.as_ptr().add(i), warped.as_ptr().add(i))
        } else {
            vb[..lanes].copy_from_slice(&valid[i..]);
            wb[..lanes].copy_from_slice(&warped[i..]);
            (vb.as_ptr(), wb.as_ptr())
        };
        let m8 = _mm_loadl_epi64(vp as *const __m128i);
        let from = src.as_ptr().add(3 * i);
        let to = out.add(3 * i);
        if _mm_cvtsi128_si64(m8) == 0 {
            std::ptr::copy_nonoverlapping(from, to, 3 * lanes);
            i += 8;
            continue;
        }
        let keep = _mm256_cmpeq_epi32(_mm256_cvtepu8_epi32(m8), _mm256_setzero_si256());
        let t = _mm256_cvtepu8_epi32(_mm_loadl_epi64(wp as *const __m128i));
        let colour = _mm256_i32gather_epi32::<4>(palette.as_ptr(), t);
        let raw = if src.len() - 3 * i >= 32 {
            _mm256_loadu_si256(from as *const __m256i)
        } else {
            pb[..3 * lanes].copy_from_slice(&src[3 * i..3 * i + 3 * lanes]);
            _mm256_loadu_si256(pb.as_ptr() as *const __m256i)
        };
        // One i32 word R | G << 8 | B << 16 per pixel.
        let orig = _mm256_shuffle_epi8(_mm256_permutevar8x32_epi32(raw, spread), unpack);
        // The formula per channel: palette byte and RGB byte of each pixel.
        let r = formula(
            &k,
            _mm256_and_si256(colour, byte),
            _mm256_and_si256(orig, byte),
        );
        let g = formula(
            &k,
            _mm256_and_si256(_mm256_srli_epi32::<8>(colour), byte),
            _mm256_and_si256(_mm256_srli_epi32::<8>(orig), byte),
        );
        let b = formula(
            &k,
            _mm256_srli_epi32::<16>(colour),
            _mm256_srli_epi32::<16>(orig),
        );
        let word = _mm256_or_si256(
            r,
            _mm256_or_si256(_mm256_slli_epi32::<8>(g), _mm256_slli_epi32::<16>(b)),
        );
        let word = _mm256_blendv_epi8(word, orig, keep);
        let bytes = _mm256_permutevar8x32_epi32(_mm256_shuffle_epi8(word, pack), join);
        if lanes == 8 {
            _mm_storeu_si128(to as *mut __m128i, _mm256_castsi256_si128(bytes));
            _mm_storel_epi64(
                to.add(16) as *mut __m128i,
                _mm256_extracti128_si256::<1>(bytes),
            );
        } else {
            _mm256_storeu_si256(pb.as_mut_ptr() as *mut __m256i, bytes);
            std::ptr::copy_nonoverlapping(pb.as_ptr(), to, 3 * lanes);
        }
        i += 8;
    }
}

struct Consts {
    alpha: __m256,
    beta: __m256,
    offset_w: __m256,
    offset_2: __m256,
    gamma: __m256,
    zero: __m256,
    top: __m256,
    half: __m256,
}

impl Consts {
    #[inline]
    #[target_feature(enable = "avx2")]
    unsafe fn new(p: &BlendParams) -> Self {
        Consts {
            alpha: _mm256_set1_ps(p.alpha),
            beta: _mm256_set1_ps(p.beta),
            offset_w: _mm256_set1_ps(p.offset_w),
            offset_2: _mm256_set1_ps(p.offset_2),
            gamma: _mm256_set1_ps(p.gamma),
            zero: _mm256_setzero_ps(),
            top: _mm256_set1_ps(255.0),
            half: _mm256_set1_ps(0.5),
        }
    }
}

/// `round_clamp((α·(c − o_w) + β·(v − o_2)) + γ)` for one channel of eight pixels.
#[inline]
#[target_feature(enable = "avx2")]
unsafe fn formula(k: &Consts, c: __m256i, v: __m256i) -> __m256i {
    let a = _mm256_mul_ps(k.alpha, _mm256_sub_ps(_mm256_cvtepi32_ps(c), k.offset_w));
    let b = _mm256_mul_ps(k.beta, _mm256_sub_ps(_mm256_cvtepi32_ps(v), k.offset_2));
    let s = _mm256_add_ps(_mm256_add_ps(a, b), k.gamma);
    let s = _mm256_min_ps(_mm256_max_ps(s, k.zero), k.top);
    let t = _mm256_cvttps_epi32(s);
    let up = _mm256_cmp_ps::<_CMP_GE_OQ>(_mm256_sub_ps(s, _mm256_cvtepi32_ps(t)), k.half);
    // `up` is all ones (−1) where the fraction is at least one half.
    _mm256_sub_epi32(t, _mm256_castps_si256(up))
}
