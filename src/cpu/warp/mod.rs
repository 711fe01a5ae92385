//! Bilinear inverse warp of the thermal frame into the RGB frame (METHOD 2.7).
//!
//! This is the reference the WGSL warp shader must reproduce within 1 intensity level on at most
//! 0.1% of pixels (DESIGN §2), so every step is spelled out in f32 and in a fixed order. A shader
//! that follows the same order can still differ where the compiler contracts `a * b + c` into a
//! fused multiply-add, or where a source coordinate lands within an ulp of a pixel or image edge;
//! those cases are what the tolerance is for.
//!
//! Per destination pixel (x, y), with x and y converted exactly to f32 (pixel centres at integer
//! coordinates, DESIGN §3) and `h = h_inv` row-major:
//!
//! ```text
//! xs = (h[0]*x + h[1]*y) + h[2]
//! ys = (h[3]*x + h[4]*y) + h[5]
//! w  = (h[6]*x + h[7]*y) + h[8]
//! valid  iff  w > 0  and  0 <= u <= W-1  and  0 <= v <= H-1,   u = xs / w,  v = ys / w
//! x0 = floor(u), fx = u - x0, x1 = min(x0 + 1, W-1)     (same for y0, fy, y1 with H)
//! top = p(x0,y0) + fx * (p(x1,y0) - p(x0,y0))
//! bot = p(x0,y1) + fx * (p(x1,y1) - p(x0,y1))
//! val = top + fy * (bot - top)
//! out = min(floor(val + 0.5), 255)
//! ```
//!
//! Edge rule: the valid region is the closed rectangle spanned by the outermost pixel centres, so a
//! sample never needs a neighbour outside the image; at u = W-1 exactly, fx = 0 and the clamped
//! neighbour gets zero weight. Anything that makes the comparison false (w <= 0, a point behind
//! the camera; NaN or infinite coordinates) is invalid: value 0, mask 0.
//!
//! The `a + t * (b - a)` form reproduces `a` exactly when `t == 0`, which is why the identity and
//! integer translations are bit-exact copies.
//!
//! Speed without changing a bit: each row is evaluated only over the columns that can be valid
//! (`row_span`, a conservative interval from the linear bounds of the test; the rest of the row
//! is invalid by proof, not by sampling), by an AVX2 kernel (`x86`, the same operations in
//! eight lanes) where the CPU has it and by the scalar loop below otherwise. Tests compare both
//! kernels, with and without spans, against the whole-row scalar loop.
#[cfg(target_arch = "x86_64")]
mod x86;
use crate::cpu::gray::luma;
use crate::cpu::stats::OverlaySums;
use crate::image::{Gray8, Plane};
use rayon::prelude::*;

/// Rows handed to one rayon task: enough work to amortise the task, small enough to balance two
/// cores when the valid region covers only part of the frame.
pub(crate) const ROWS_PER_TASK: usize = 8;

/// For each destination pixel (x, y), maps (x, y, 1) by `h_inv` (destination -> source, row-major,
/// f32 so that the GPU computes the same thing) and samples `src` bilinearly. Returns the warped
/// values and a validity mask (1 where the sample lies inside the source image, else 0).
///
/// See the module documentation for the exact arithmetic and the edge rule. The result does not
/// depend on how rows are distributed over threads, nor on which kernel (AVX2 or scalar) runs.
pub fn warp_bilinear(
    src: &Gray8,
    h_inv: &[f32; 9],
    dst_w: usize,
    dst_h: usize,
) -> (Gray8, Vec<u8>) {
    let mut out = Gray8::new(dst_w, dst_h);
    let mut mask = vec![0u8; dst_w * dst_h];
    if dst_w == 0 || dst_h == 0 || src.is_empty() {
        check_source(src);
        return (out, mask);
    }
    let warper = RowWarper::new(src, h_inv, dst_w);
    out.data
        .par_chunks_mut(dst_w * ROWS_PER_TASK)
        .zip(mask.par_chunks_mut(dst_w * ROWS_PER_TASK))
        .enumerate()
        .for_each(|(band, (rows, mrows))| {
            for (i, (row, mrow)) in rows
                .chunks_mut(dst_w)
                .zip(mrows.chunks_mut(dst_w))
                .enumerate()
            {
                warper.row(band * ROWS_PER_TASK + i, row, mrow, None);
            }
        });
    (out, mask)
}

/// The gather passes index without bounds checks; this is what makes that sound. Sides are
/// below 2²⁴, so the f32 bounds `w − 1`, `h − 1` are exact.
fn check_source(src: &Gray8) {
    assert_eq!(
        src.data.len(),
        src.width * src.height,
        "warp: source buffer size mismatch"
    );
    assert!(
        src.width < 1 << 24 && src.height < 1 << 24,
        "warp: source too large"
    );
}

/// What the statistics of a warped row need besides the row itself: the RGB bytes of the row (3 per
/// destination pixel; more may follow), the luma of each palette colour, and the sums to add to.
pub(crate) struct RowStats<'a> {
    pub rgb: &'a [u8],
    pub palette_luma: &'a [i32; 256],
    pub sums: &'a mut OverlaySums,
}

/// Warps single rows; holds what every row shares (the padded source of the AVX2 kernel).
pub(crate) struct RowWarper<'a> {
    src: &'a Gray8,
    h: [f32; 9],
    dst_w: usize,
    /// The source followed by one zero row and 4 zero bytes, so the AVX2 kernel can load 4 bytes
    /// at any valid index of either row of the 2×2 neighbourhood. `None`: the scalar kernel runs.
    padded: Option<Vec<u8>>,
}

impl<'a> RowWarper<'a> {
    /// # Panics
    /// If the source buffer does not match its size, or a side is 2²⁴ or more.
    pub(crate) fn new(src: &'a Gray8, h: &[f32; 9], dst_w: usize) -> Self {
        Self::with_kernel(src, h, dst_w, true)
    }

    /// `simd`: use the AVX2 kernel if the CPU has it (tests compare both kernels).
    pub(crate) fn with_kernel(src: &'a Gray8, h: &[f32; 9], dst_w: usize, simd: bool) -> Self {
        check_source(src);
        let simd = simd && crate::cpu::simd::has_avx2();
        // The AVX2 kernel forms indices in i32 lanes.
        let fits = (src.height + 1) * src.width + 4 < i32::MAX as usize;
        let padded = (simd && fits && !src.is_empty()).then(|| {
            let mut p = Vec::with_capacity(src.data.len() + src.width + 4);
            p.extend_from_slice(&src.data);
            p.resize(src.data.len() + src.width + 4, 0);
            p
        });
        RowWarper {
            src,
            h: *h,
            dst_w,
            padded,
        }
    }

    /// Warps destination row `y` into `row` and `mask` (both `dst_w` long and zero on entry) and
    /// adds the row's statistics when asked. Writes only inside the returned column range; every
    /// pixel outside it is invalid (see [`row_span`]).
    pub(crate) fn row(
        &self,
        y: usize,
        row: &mut [u8],
        mask: &mut [u8],
        stats: Option<RowStats>,
    ) -> std::ops::Range<usize> {
        assert!(row.len() == self.dst_w && mask.len() == self.dst_w);
        if self.src.is_empty() {
            return 0..0;
        }
        let span = row_span(&self.h, y, self.dst_w, self.src.width, self.src.height);
        let (out, m) = (&mut row[span.clone()], &mut mask[span.clone()]);
        let stats = stats.map(|st| {
            assert!(st.rgb.len() >= 3 * self.dst_w, "warp: RGB row too short");
            RowStats {
                rgb: &st.rgb[3 * span.start..],
                ..st
            }
        });
        #[cfg(target_arch = "x86_64")]
        if let Some(p) = &self.padded {
            // SAFETY: `padded` exists only when the CPU has AVX2; it holds the source, one more
            // row and 4 bytes, and (h + 1)·w + 4 < 2³¹ (checked in `with_kernel`).
            unsafe {
                crate::cpu::warp::x86::warp_span(
                    p,
                    self.src.width,
                    self.src.height,
                    &self.h,
                    y,
                    span.start,
                    out,
                    m,
                    stats,
                )
            };
            return span;
        }
        warp_span_scalar(self.src, &self.h, y, span.start, out, m);
        if let Some(st) = stats {
            add_row_sums(out, m, st);
        }
        span
    }
}

/// Columns of destination row `y` outside which no pixel can be valid, found from the linear
/// bounds of the validity test. For a homography the conditions w > 0, 0 ≤ xs/w ≤ W−1 and
/// 0 ≤ ys/w ≤ H−1 become, for w > 0, five linear inequalities in x, so the valid set of a row lies
/// in one interval. Each inequality is relaxed by a bound on the f32 rounding of the per-pixel
/// formula (three roundings of terms no larger than |h_0|·x_max + |h_1·y| + |h_2|, the division's
/// rounding, and quotients small enough to round to zero), then solved in f64 and widened by one
/// column, so the interval contains every pixel the f32 test accepts; the test itself still runs
/// on every pixel inside it, so the result is exactly that of testing the whole row.
pub(crate) fn row_span(
    h: &[f32; 9],
    y: usize,
    dst_w: usize,
    sw: usize,
    sh: usize,
) -> std::ops::Range<usize> {
    if dst_w == 0 || sw == 0 || sh == 0 {
        return 0..0;
    }
    let full = 0..dst_w;
    let h = h.map(f64::from);
    let (xm, yf) = ((dst_w - 1) as f64, y as f64);
    let mag = |a: f64, b: f64, c: f64| a.abs() * xm + (b * yf).abs() + c.abs();
    let (ms, mt, mw) = (
        mag(h[0], h[1], h[2]),
        mag(h[3], h[4], h[5]),
        mag(h[6], h[7], h[8]),
    );
    // NaN never narrows a bound below, but say so plainly; huge terms may overflow f32, where
    // the bounds below do not hold.
    if [ms, mt, mw].iter().any(|&m| m.is_nan() || m >= 1e30) {
        return full;
    }
    // f32 unit roundoff is 2⁻²⁴; 6 of it covers the three roundings of each coordinate, the
    // division and the f64 rounding of the bounds themselves. `TINY` covers quotients that
    // underflow to zero and so pass `u >= 0` or `u <= 0`.
    const U: f64 = 6.0 / 16_777_216.0;
    const TINY: f64 = 1e-42;
    let (es, et, ew) = (U * ms + TINY, U * mt + TINY, U * mw + TINY);
    let umax = (sw - 1) as f64 * (1.0 + U) + TINY;
    let vmax = (sh - 1) as f64 * (1.0 + U) + TINY;
    // Row terms: xs = h0·x + bs, ys = h3·x + bt, w = h6·x + bw.
    let (bs, bt, bw) = (h[1] * yf + h[2], h[4] * yf + h[5], h[7] * yf + h[8]);
    // Each entry (a, b, e): a valid pixel satisfies a·x + b + e ≥ 0.
    let conditions = [
        (h[6], bw, ew),                                       // w > 0
        (h[0], bs, es + TINY * 2.0 * mw),                     // xs / w ≥ 0
        (umax * h[6] - h[0], umax * bw - bs, es + umax * ew), // xs / w ≤ W − 1
        (h[3], bt, et + TINY * 2.0 * mw),                     // ys / w ≥ 0
        (vmax * h[6] - h[3], vmax * bw - bt, et + vmax * ew), // ys / w ≤ H − 1
    ];
    let (mut lo, mut hi) = (0.0f64, xm);
    for (a, b, e) in conditions {
        let c = b + e;
        if a > 0.0 {
            lo = lo.max(-c / a);
        } else if a < 0.0 {
            hi = hi.min(-c / a);
        } else if c < 0.0 {
            return 0..0;
        }
    }
    let first = (lo - 1.0).floor().max(0.0);
    let last = (hi + 1.0).ceil().min(xm);
    if first > last {
        return 0..0;
    }
    first as usize..last as usize + 1
}

/// The statistics of one warped span in scalar code; the AVX2 kernel forms the same integers.
fn add_row_sums(out: &[u8], mask: &[u8], st: RowStats) {
    let s = st.sums;
    for ((&t, &m), p) in out.iter().zip(mask).zip(st.rgb.chunks_exact(3)) {
        if m == 0 {
            continue;
        }
        let a = st.palette_luma[t as usize] as u64;
        let b = luma(p[0], p[1], p[2]) as u64;
        s.count += 1;
        s.sum_warped += a;
        s.sum_sq_warped += a * a;
        s.sum_rgb += b;
        s.sum_sq_rgb += b * b;
    }
}

crate::dispatch!(fn warp_span_scalar => warp_span_body(src: &Gray8, h: &[f32; 9], y: usize, x_begin: usize, row: &mut [u8], mrow: &mut [u8]));

/// The reference kernel: pixels `x_begin ..` of row `y`, written in the order of the module
/// documentation.
#[inline(always)]
fn warp_span_body(
    src: &Gray8,
    h: &[f32; 9],
    y: usize,
    x_begin: usize,
    row: &mut [u8],
    mrow: &mut [u8],
) {
    let sw = src.width;
    let sh = src.height;
    let umax = (sw - 1) as f32;
    let vmax = (sh - 1) as f32;
    let yf = y as f32;
    let data = &src.data;
    // Terms that depend on y only; the same products the per-pixel formula forms.
    let (hy0, hy1, hy2) = (h[1] * yf, h[4] * yf, h[7] * yf);
    // Blocks of 64: the coordinate pass has no gathers, so it runs in vector lanes.
    const B: usize = 64;
    let mut us = [0f32; B];
    let mut vs = [0f32; B];
    let mut q = [[0f32; 4]; B];
    let mut fxs = [0f32; B];
    let mut fys = [0f32; B];
    for (bi, (orow, mblk)) in row.chunks_mut(B).zip(mrow.chunks_mut(B)).enumerate() {
        let n = orow.len();
        let x0 = x_begin + bi * B;
        for i in 0..n {
            let xf = (x0 + i) as f32;
            let xs = h[0] * xf + hy0 + h[2];
            let ys = h[3] * xf + hy1 + h[5];
            let w = h[6] * xf + hy2 + h[8];
            let u = xs / w;
            let v = ys / w;
            let ok = w > 0.0 && u >= 0.0 && u <= umax && v >= 0.0 && v <= vmax;
            us[i] = if ok { u } else { -1.0 };
            vs[i] = if ok { v } else { 0.0 };
        }
        // Gather pass: indices, weights and the four neighbours (scalar loads only).
        for i in 0..n {
            let (u, v) = (us[i], vs[i]);
            if u < 0.0 {
                q[i] = [0.0; 4];
                fxs[i] = 0.0;
                fys[i] = 0.0;
                mblk[i] = 0;
                continue;
            }
            // u, v ≥ 0 here, so the i32 cast truncates like floor.
            let x0 = u as i32 as usize;
            let y0 = v as i32 as usize;
            fxs[i] = u - x0 as f32;
            fys[i] = v - y0 as f32;
            let x1 = (x0 + 1).min(sw - 1);
            let y1 = (y0 + 1).min(sh - 1);
            let (r0, r1) = (y0 * sw, y1 * sw);
            // SAFETY: 0 ≤ u ≤ sw − 1 and 0 ≤ v ≤ sh − 1 (the validity test above), so
            // x0, x1 < sw and y0, y1 < sh, and every index is inside `data` (sw · sh bytes).
            q[i] = unsafe {
                [
                    *data.get_unchecked(r0 + x0) as f32,
                    *data.get_unchecked(r0 + x1) as f32,
                    *data.get_unchecked(r1 + x0) as f32,
                    *data.get_unchecked(r1 + x1) as f32,
                ]
            };
            mblk[i] = 1;
        }
        // Arithmetic pass: no loads, so it runs in vector lanes.
        for i in 0..n {
            let [p00, p10, p01, p11] = q[i];
            let (fx, fy) = (fxs[i], fys[i]);
            let top = p00 + fx * (p10 - p00);
            let bot = p01 + fx * (p11 - p01);
            let val = top + fy * (bot - top);
            let o = ((val + 0.5) as i32).min(255) as u8;
            orow[i] = o * mblk[i];
        }
    }
}

/// [`warp_bilinear`] for a plane of values (°C, counts) kept in f32: the same coordinates, the
/// same validity rule and the same interpolation, without the rounding to 8 bits. Invalid
/// pixels are NaN; a NaN source pixel makes every sample that touches it NaN. Used for
/// isotherms, which must test temperatures in the RGB frame exactly where the composite shows
/// the thermal colour.
pub fn warp_values(
    src: &Plane<f32>,
    h_inv: &[f32; 9],
    dst_w: usize,
    dst_h: usize,
) -> (Plane<f32>, Vec<u8>) {
    let mut out = Plane::from_vec(dst_w, dst_h, vec![f32::NAN; dst_w * dst_h]);
    let mut mask = vec![0u8; dst_w * dst_h];
    if dst_w == 0 || dst_h == 0 || src.is_empty() || src.data.len() != src.width * src.height {
        return (out, mask);
    }
    let (sw, sh) = (src.width, src.height);
    let (umax, vmax) = ((sw - 1) as f32, (sh - 1) as f32);
    let h = h_inv;
    out.data
        .par_chunks_mut(dst_w)
        .zip(mask.par_chunks_mut(dst_w))
        .enumerate()
        .for_each(|(y, (row, mrow))| {
            let yf = y as f32;
            let (hy0, hy1, hy2) = (h[1] * yf, h[4] * yf, h[7] * yf);
            for (x, (o, m)) in row.iter_mut().zip(mrow.iter_mut()).enumerate() {
                let xf = x as f32;
                let xs = h[0] * xf + hy0 + h[2];
                let ys = h[3] * xf + hy1 + h[5];
                let w = h[6] * xf + hy2 + h[8];
                let (u, v) = (xs / w, ys / w);
                if !(w > 0.0 && u >= 0.0 && u <= umax && v >= 0.0 && v <= vmax) {
                    continue;
                }
                let (x0, y0) = (u as usize, v as usize);
                let (fx, fy) = (u - x0 as f32, v - y0 as f32);
                let (x1, y1) = ((x0 + 1).min(sw - 1), (y0 + 1).min(sh - 1));
                let p = |xx: usize, yy: usize| src.data[yy * sw + xx];
                let (p00, p10, p01, p11) = (p(x0, y0), p(x1, y0), p(x0, y1), p(x1, y1));
                let top = p00 + fx * (p10 - p00);
                let bot = p01 + fx * (p11 - p01);
                *o = top + fy * (bot - top);
                *m = 1;
            }
        });
    (out, mask)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    const IDENTITY: [f32; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];

    fn pattern(w: usize, h: usize) -> Gray8 {
        let data = (0..w * h)
            .map(|i| ((i * 37 + (i / w) * 11) % 256) as u8)
            .collect();
        Gray8::from_vec(w, h, data)
    }

    #[test]
    fn identity_reproduces_the_image_exactly() {
        for &(w, h) in &[(1, 1), (3, 5), (17, 33), (64, 48)] {
            let src = pattern(w, h);
            let (out, mask) = warp_bilinear(&src, &IDENTITY, w, h);
            assert_eq!(out, src, "{w}x{h}");
            assert!(mask.iter().all(|&m| m == 1), "{w}x{h}");
        }
    }

    #[test]
    fn integer_translation_shifts_and_marks_the_uncovered_band() {
        let src = pattern(10, 8);
        // Destination (x, y) samples source (x - 3, y + 2): the image moves right by 3, up by 2.
        let h = [1.0, 0.0, -3.0, 0.0, 1.0, 2.0, 0.0, 0.0, 1.0];
        let (out, mask) = warp_bilinear(&src, &h, 10, 8);
        for y in 0..8 {
            for x in 0..10 {
                let inside = x >= 3 && y + 2 < 8;
                assert_eq!(mask[y * 10 + x], inside as u8, "({x},{y})");
                let expect = if inside { src.get(x - 3, y + 2) } else { 0 };
                assert_eq!(out.get(x, y), expect, "({x},{y})");
            }
        }
    }

    #[test]
    fn scale_two_interpolates_midpoints_rounding_half_up() {
        // Source 3x2; destination 6x4 samples at half-pixel steps.
        let src = Gray8::from_vec(3, 2, vec![10, 21, 100, 30, 40, 200]);
        let h = [0.5, 0.0, 0.0, 0.0, 0.5, 0.0, 0.0, 0.0, 1.0];
        let (out, mask) = warp_bilinear(&src, &h, 6, 4);
        // Row 0 (v = 0): 10, (10+21)/2 = 15.5 -> 16, 21, (21+100)/2 = 60.5 -> 61, 100, u = 2.5 out.
        assert_eq!(&out.data[0..6], &[10, 16, 21, 61, 100, 0]);
        assert_eq!(&mask[0..6], &[1, 1, 1, 1, 1, 0]);
        // Row 1 (v = 0.5): column 1 is the centre of 10, 21, 30, 40: 25.25 -> 25.
        assert_eq!(out.get(0, 1), 20);
        assert_eq!(out.get(1, 1), 25);
        // Row 2 (v = 1) is the last source row; row 3 (v = 1.5) lies outside.
        assert_eq!(&out.data[12..17], &[30, 35, 40, 120, 200]);
        assert!(mask[18..24].iter().all(|&m| m == 0));
        assert!(out.data[18..24].iter().all(|&v| v == 0));
    }

    #[test]
    fn out_of_field_and_behind_the_camera_are_invalid() {
        let src = pattern(4, 4);
        // Far outside.
        let far = [1.0, 0.0, 100.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let (out, mask) = warp_bilinear(&src, &far, 5, 5);
        assert!(mask.iter().all(|&m| m == 0));
        assert!(out.data.iter().all(|&v| v == 0));
        // w = -1 everywhere: the projected coordinates would be in range, but w <= 0.
        let behind = [-1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0];
        let (_, mask) = warp_bilinear(&src, &behind, 4, 4);
        assert!(mask.iter().all(|&m| m == 0));
        // NaN in the matrix must not panic and must not mark anything valid.
        let nan = [f32::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let (_, mask) = warp_bilinear(&src, &nan, 4, 4);
        assert!(mask.iter().all(|&m| m == 0));
    }

    #[test]
    fn edges_are_inclusive() {
        let src = pattern(3, 5);
        // Sub-pixel shift of +0.25: the last column maps to u = 2.25 > W-1 and is invalid, the
        // first to 0.25.
        let h = [1.0, 0.0, 0.25, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let (_, mask) = warp_bilinear(&src, &h, 3, 5);
        for y in 0..5 {
            assert_eq!(&mask[y * 3..y * 3 + 3], &[1, 1, 0]);
        }
    }

    #[test]
    fn tiny_and_odd_sizes() {
        let one = Gray8::from_vec(1, 1, vec![77]);
        let (out, mask) = warp_bilinear(&one, &IDENTITY, 3, 5);
        assert_eq!(out.get(0, 0), 77);
        assert_eq!(mask.iter().filter(|&&m| m == 1).count(), 1);
        let (out, mask) = warp_bilinear(&pattern(3, 5), &IDENTITY, 1, 1);
        assert_eq!(
            (out.width, out.height, out.data.len(), mask.len()),
            (1, 1, 1, 1)
        );
        let (out, mask) = warp_bilinear(&pattern(3, 5), &IDENTITY, 0, 4);
        assert!(out.data.is_empty() && mask.is_empty());
        let (_, mask) = warp_bilinear(&Gray8::new(0, 0), &IDENTITY, 2, 2);
        assert_eq!(mask, vec![0; 4]);
    }

    /// Every row through the reference kernel over the whole row (no span), serially.
    fn full_rows(src: &Gray8, h: &[f32; 9], dw: usize, dh: usize) -> (Vec<u8>, Vec<u8>) {
        let mut out = vec![0u8; dw * dh];
        let mut mask = vec![0u8; dw * dh];
        if dw > 0 && !src.is_empty() {
            for y in 0..dh {
                let r = y * dw..(y + 1) * dw;
                warp_span_body(src, h, y, 0, &mut out[r.clone()], &mut mask[r]);
            }
        }
        (out, mask)
    }

    /// Destination -> source homographies of every kind the spans and kernels must handle:
    /// similarity, strong perspective with the horizon inside the frame (w ≤ 0 on part of it),
    /// mirrored, tiny and huge scales, integer shifts (samples exactly on edges).
    fn random_h(
        r: &mut SplitMix64,
        src: (usize, usize),
        dst: (usize, usize),
        k: usize,
    ) -> [f32; 9] {
        let c = |r: &mut SplitMix64| r.next_f64() - 0.5;
        let s = src.0 as f64 / dst.0 as f64 * [1.0, 0.3, 3.0, 1e-3, 40.0][k % 5];
        let a = c(r) * 2.0;
        let persp = [0.0, 1e-4, 3e-3, 0.05, 1.0][(k / 5) % 5];
        let mut h = [
            a.cos() * s,
            -a.sin() * s,
            c(r) * 1.5 * src.0 as f64,
            a.sin() * s,
            a.cos() * s,
            c(r) * 1.5 * src.1 as f64,
            c(r) * persp,
            c(r) * persp,
            1.0 + c(r) * persp * dst.0 as f64,
        ];
        if k % 7 == 3 {
            h[0] = -h[0];
        }
        if k % 11 == 5 {
            h = [
                1.0,
                0.0,
                (k % 3) as f64,
                0.0,
                1.0,
                -((k % 4) as f64),
                0.0,
                0.0,
                1.0,
            ];
        }
        h.map(|v| v as f32)
    }

    #[test]
    fn spans_and_kernels_match_the_full_row_reference() {
        let mut r = SplitMix64::new(404);
        let sizes = [
            ((64, 48), (190, 107)),
            ((13, 9), (41, 23)),
            ((1, 7), (9, 5)),
            ((7, 1), (3, 8)),
            ((2, 2), (17, 3)),
            ((300, 5), (8, 301)),
        ];
        let (mut partial, mut empty, mut full) = (0, 0, 0);
        for &((sw, sh), (dw, dh)) in &sizes {
            let src = Gray8::from_vec(sw, sh, (0..sw * sh).map(|_| r.next_u64() as u8).collect());
            for k in 0..60 {
                let h = random_h(&mut r, (sw, sh), (dw, dh), k);
                let (want, want_mask) = full_rows(&src, &h, dw, dh);
                for simd in [false, true] {
                    let warper = RowWarper::with_kernel(&src, &h, dw, simd);
                    let mut out = vec![0u8; dw * dh];
                    let mut mask = vec![0u8; dw * dh];
                    for y in 0..dh {
                        let rows = y * dw..(y + 1) * dw;
                        let span =
                            warper.row(y, &mut out[rows.clone()], &mut mask[rows.clone()], None);
                        let inside = |x: usize| span.contains(&x);
                        assert!(
                            (0..dw).all(|x| inside(x) || want_mask[y * dw + x] == 0),
                            "row {y} span {span:?} misses a valid pixel, h = {h:?}"
                        );
                    }
                    assert_eq!(
                        mask, want_mask,
                        "{sw}x{sh} -> {dw}x{dh}, h = {h:?}, simd {simd}"
                    );
                    assert_eq!(out, want, "{sw}x{sh} -> {dw}x{dh}, h = {h:?}, simd {simd}");
                }
                match want_mask.iter().filter(|&&m| m != 0).count() {
                    0 => empty += 1,
                    n if n == dw * dh => full += 1,
                    _ => partial += 1,
                }
            }
        }
        assert!(
            partial > 100 && empty > 10 && full > 5,
            "{partial} {empty} {full}"
        );
    }

    #[test]
    fn magnified_and_reduced_warps_match_the_reference() {
        // 3× magnification with a slight rotation: nearly every step's eight neighbourhoods lie
        // within 16 bytes of a row (the AVX2 kernel's load-and-shuffle path); the reduction
        // spreads them over the row (its gathers).
        let mut r = SplitMix64::new(406);
        let (sw, sh) = (64, 48);
        let src = Gray8::from_vec(sw, sh, (0..sw * sh).map(|_| r.next_u64() as u8).collect());
        let (c, s) = (0.02f32.cos(), 0.02f32.sin());
        for (scale, (dw, dh)) in [(1.0 / 3.0, (200, 150)), (2.5, (30, 20))] {
            let h = [
                c * scale,
                -s * scale,
                0.7,
                s * scale,
                c * scale,
                0.4,
                1e-5,
                -2e-5,
                1.0,
            ];
            let (want, want_mask) = full_rows(&src, &h, dw, dh);
            for simd in [false, true] {
                let warper = RowWarper::with_kernel(&src, &h, dw, simd);
                let (mut out, mut mask) = (vec![0u8; dw * dh], vec![0u8; dw * dh]);
                for y in 0..dh {
                    let rows = y * dw..(y + 1) * dw;
                    warper.row(y, &mut out[rows.clone()], &mut mask[rows], None);
                }
                assert!(want_mask.iter().filter(|&&m| m != 0).count() > dw * dh / 2);
                assert_eq!(mask, want_mask, "scale {scale}, simd {simd}");
                assert_eq!(out, want, "scale {scale}, simd {simd}");
            }
        }
    }

    #[test]
    fn statistics_of_both_kernels_equal_the_reference_sums() {
        let mut r = SplitMix64::new(405);
        let lut = crate::compose::Palette::Rainbow.lut();
        let mut palette_luma = [0i32; 256];
        for (l, c) in palette_luma.iter_mut().zip(&lut) {
            *l = luma(c[0], c[1], c[2]) as i32;
        }
        for &((sw, sh), (dw, dh)) in &[((50, 40), (123, 77)), ((9, 5), (7, 13))] {
            let src = Gray8::from_vec(sw, sh, (0..sw * sh).map(|_| r.next_u64() as u8).collect());
            let rgb = crate::image::Rgb8::from_vec(
                dw,
                dh,
                (0..dw * dh * 3).map(|_| r.next_u64() as u8).collect(),
            );
            for k in 0..25 {
                let h = random_h(&mut r, (sw, sh), (dw, dh), k);
                let (warped, valid) = warp_bilinear(&src, &h, dw, dh);
                let want = crate::compose::overlay_sums(
                    &Gray8::from_vec(dw, dh, warped.data),
                    &valid,
                    &rgb,
                    &lut,
                );
                for simd in [false, true] {
                    let warper = RowWarper::with_kernel(&src, &h, dw, simd);
                    let mut sums = OverlaySums::default();
                    let (mut out, mut mask) = (vec![0u8; dw], vec![0u8; dw]);
                    for y in 0..dh {
                        out.fill(0);
                        mask.fill(0);
                        let st = RowStats {
                            rgb: &rgb.data[y * dw * 3..],
                            palette_luma: &palette_luma,
                            sums: &mut sums,
                        };
                        warper.row(y, &mut out, &mut mask, Some(st));
                    }
                    assert_eq!(sums, want, "h = {h:?}, simd {simd}");
                }
            }
        }
    }

    #[test]
    fn spans_of_rows_far_outside_are_empty() {
        // The source lies 1000 px to the right of every destination pixel.
        let h = [1.0, 0.0, -1000.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(row_span(&h, 3, 50, 20, 20), 0..0);
        // Rows below the source (y − 0 > H − 1) are empty, rows inside are the source's width.
        let shift = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(row_span(&shift, 25, 50, 20, 20), 0..0);
        let s = row_span(&shift, 5, 50, 20, 20);
        assert!(s.start == 0 && (20..23).contains(&s.end), "{s:?}");
        // Non-finite matrices are left to the per-pixel test.
        let nan = [f32::NAN, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        assert_eq!(row_span(&nan, 0, 50, 20, 20), 0..50);
    }

    #[test]
    fn parallel_rows_match_a_serial_run() {
        let src = pattern(31, 23);
        let h = [0.9, 0.05, 1.3, -0.04, 1.1, -0.7, 0.0005, -0.0003, 1.0];
        let (out, mask) = warp_bilinear(&src, &h, 40, 37);
        let (sout, smask) = full_rows(&src, &h, 40, 37);
        assert_eq!(out.data, sout);
        assert_eq!(mask, smask);
    }

    #[test]
    fn value_warp_has_the_mask_and_values_of_the_byte_warp() {
        let src = pattern(31, 23);
        let vals = Plane::from_vec(31, 23, src.data.iter().map(|&v| v as f32).collect());
        let h = [0.9, 0.05, 1.3, -0.04, 1.1, -0.7, 0.0005, -0.0003, 1.0];
        let (bytes, bmask) = warp_bilinear(&src, &h, 40, 37);
        let (fl, fmask) = warp_values(&vals, &h, 40, 37);
        assert_eq!(bmask, fmask);
        assert!(fmask.contains(&0) && fmask.contains(&1));
        for ((&v, &m), &b) in fl.data.iter().zip(&fmask).zip(&bytes.data) {
            if m == 1 {
                assert_eq!(((v + 0.5) as i32).min(255) as u8, b);
            } else {
                assert!(v.is_nan());
            }
        }
    }
}
