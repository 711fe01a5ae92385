//! Separable 9-tap binomial smoothing (σ = √2) before the descriptor tests, in exact integers.
//!
//! Kernel [1 8 28 56 70 56 28 8 1] / 256 per axis, edges clamped. The horizontal pass keeps the
//! unnormalised sum (at most 255·256, a u16); the vertical pass rounds once at the end, so the
//! result is the exactly rounded 2-D convolution and any backend can reproduce it.
use crate::image::Gray8;

pub const KERNEL: [u32; 9] = [1, 8, 28, 56, 70, 56, 28, 8, 1];

crate::dispatch!(pub fn smooth => smooth_body(src: &Gray8) -> Gray8);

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
    fn constant_is_preserved_at_edges() {
        let img = Gray8::from_vec(3, 5, vec![77; 15]);
        assert!(smooth(&img).data.iter().all(|&v| v == 77));
    }
}
