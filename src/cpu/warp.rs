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
use crate::image::{Gray8, Plane};
use rayon::prelude::*;

/// For each destination pixel (x, y), maps (x, y, 1) by `h_inv` (destination -> source, row-major,
/// f32 so that the GPU computes the same thing) and samples `src` bilinearly. Returns the warped
/// values and a validity mask (1 where the sample lies inside the source image, else 0).
///
/// See the module documentation for the exact arithmetic and the edge rule. The result does not
/// depend on how rows are distributed over threads.
pub fn warp_bilinear(
    src: &Gray8,
    h_inv: &[f32; 9],
    dst_w: usize,
    dst_h: usize,
) -> (Gray8, Vec<u8>) {
    let mut out = Gray8::new(dst_w, dst_h);
    let mut mask = vec![0u8; dst_w * dst_h];
    // The gather pass indexes without bounds checks; this is what makes that sound. Sides are
    // below 2²⁴, so the f32 bounds `w − 1`, `h − 1` are exact.
    assert_eq!(
        src.data.len(),
        src.width * src.height,
        "warp: source buffer size mismatch"
    );
    assert!(
        src.width < 1 << 24 && src.height < 1 << 24,
        "warp: source too large"
    );
    if dst_w == 0 || dst_h == 0 || src.is_empty() {
        return (out, mask);
    }
    out.data
        .par_chunks_mut(dst_w)
        .zip(mask.par_chunks_mut(dst_w))
        .enumerate()
        .for_each(|(y, (row, mrow))| warp_row(src, h_inv, y, row, mrow));
    (out, mask)
}

crate::dispatch!(fn warp_row => warp_row_body(src: &Gray8, h: &[f32; 9], y: usize, row: &mut [u8], mrow: &mut [u8]));

#[inline(always)]
fn warp_row_body(src: &Gray8, h: &[f32; 9], y: usize, row: &mut [u8], mrow: &mut [u8]) {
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
        let x0 = bi * B;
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

    #[test]
    fn parallel_rows_match_a_serial_run() {
        let src = pattern(31, 23);
        let h = [0.9, 0.05, 1.3, -0.04, 1.1, -0.7, 0.0005, -0.0003, 1.0];
        let (out, mask) = warp_bilinear(&src, &h, 40, 37);
        let mut sout = vec![0u8; 40];
        let mut smask = vec![0u8; 40];
        for y in 0..37 {
            sout.iter_mut().for_each(|v| *v = 0);
            smask.iter_mut().for_each(|v| *v = 0);
            warp_row(&src, &h, y, &mut sout, &mut smask);
            assert_eq!(&out.data[y * 40..y * 40 + 40], &sout[..]);
            assert_eq!(&mask[y * 40..y * 40 + 40], &smask[..]);
        }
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
