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
    dst.data
        .par_chunks_mut(dst_w)
        .enumerate()
        .for_each(|(y, row)| resize_row(src, &tx, &ty, y, row));
    dst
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
    fn constant_image_stays_constant() {
        let img = Gray8::from_vec(17, 33, vec![200; 17 * 33]);
        let r = resize_bilinear(&img, 7, 11);
        assert!(r.data.iter().all(|&v| v == 200));
    }
}
