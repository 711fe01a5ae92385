//! Palette lookup and weighted blend (formula 16 with the offsets of 2.9).
//!
//! Reference for the WGSL blend shader (DESIGN §2: at most 1 level apart on at most 0.1% of
//! pixels). Per valid pixel and channel c, with C = `lut[warped]` and I2 the RGB pixel, in f32:
//!
//! ```text
//! a = alpha * (C_c - offset_w)
//! b = beta  * (I2_c - offset_2)
//! v = (a + b) + gamma
//! out_c = clamp(round_half_away_from_zero(v), 0, 255)      (NaN -> 0)
//! ```
//!
//! The offsets and gamma come from [`crate::compose::weights`]; this stage only applies them.
#[cfg(target_arch = "x86_64")]
mod x86;
use crate::image::{Gray8, Rgb8};
use rayon::prelude::*;
use std::mem::MaybeUninit;

/// Per-pixel parameters of R = alpha * (C_w - offset_w) + beta * (I_2 - offset_2) + gamma.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BlendParams {
    pub alpha: f32,
    pub beta: f32,
    pub offset_w: f32,
    pub offset_2: f32,
    pub gamma: f32,
}

/// Colourises `warped` through `lut` and blends it with `rgb` where `valid` is non-zero; invalid
/// pixels keep the RGB value. Rounds half away from zero, clamps to 0..=255.
///
/// # Panics
/// If `warped`, `valid` and `rgb` do not describe the same width × height: they come from one
/// warp into the RGB frame, so a mismatch is a bug in the caller, not bad user input.
pub fn blend(
    warped: &Gray8,
    valid: &[u8],
    rgb: &Rgb8,
    lut: &[[u8; 3]; 256],
    p: &BlendParams,
) -> Rgb8 {
    assert_eq!(
        (warped.width, warped.height),
        (rgb.width, rgb.height),
        "blend: warped and RGB frames differ in size"
    );
    assert_eq!(warped.data.len(), valid.len(), "blend: mask size mismatch");
    let w = rgb.width;
    let mut out = rgb.clone();
    if rgb.is_empty() {
        return out;
    }
    let blender = Blender::new(lut, p);
    out.data
        .par_chunks_mut(w * 3)
        .zip(rgb.data.par_chunks(w * 3))
        .zip(warped.data.par_chunks(w).zip(valid.par_chunks(w)))
        .for_each(|((orow, irow), (wrow, vrow))| blender.row(orow, irow, wrow, vrow));
    out
}

/// Blends rows with the AVX2 kernel where the CPU has it, else through [`BlendTable`]; both give
/// the formula's bytes.
pub(crate) struct Blender<'a> {
    lut: &'a [[u8; 3]; 256],
    kernel: Kernel,
}

enum Kernel {
    /// The palette packed as R | G << 8 | B << 16 and the parameters, for the AVX2 kernel.
    #[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
    Simd(Box<[i32; 256]>, BlendParams),
    Table(BlendTable),
}

impl<'a> Blender<'a> {
    pub(crate) fn new(lut: &'a [[u8; 3]; 256], p: &BlendParams) -> Self {
        Self::with_kernel(lut, p, crate::cpu::simd::has_avx2())
    }

    pub(crate) fn with_kernel(lut: &'a [[u8; 3]; 256], p: &BlendParams, simd: bool) -> Self {
        let kernel = if simd && cfg!(target_arch = "x86_64") && crate::cpu::simd::has_avx2() {
            let mut packed = Box::new([0i32; 256]);
            for (w, c) in packed.iter_mut().zip(lut) {
                *w = c[0] as i32 | (c[1] as i32) << 8 | (c[2] as i32) << 16;
            }
            Kernel::Simd(packed, *p)
        } else {
            Kernel::Table(BlendTable::new(p))
        };
        Blender { lut, kernel }
    }

    /// Writes into `dst` the interleaved RGB pixels of `src`, blended where `vrow` is non-zero
    /// with the palette colours of `wrow`.
    ///
    /// # Panics
    /// If `dst` and `src` do not both hold 3 bytes per entry of `wrow` and `vrow`.
    pub(crate) fn row(&self, dst: &mut [u8], src: &[u8], wrow: &[u8], vrow: &[u8]) {
        // SAFETY: `u8` and `MaybeUninit<u8>` share their layout, and only initialised bytes are
        // written through the view.
        let dst = unsafe { &mut *(dst as *mut [u8] as *mut [MaybeUninit<u8>]) };
        self.row_uninit(dst, src, wrow, vrow);
    }

    /// [`Blender::row`] into memory that need not be initialised; every byte of `dst` is written.
    pub(crate) fn row_uninit(
        &self,
        dst: &mut [MaybeUninit<u8>],
        src: &[u8],
        wrow: &[u8],
        vrow: &[u8],
    ) {
        assert!(
            dst.len() == 3 * vrow.len() && src.len() == dst.len() && wrow.len() == vrow.len(),
            "blend: row lengths differ"
        );
        match &self.kernel {
            #[cfg(target_arch = "x86_64")]
            // SAFETY: `Simd` is only chosen when the CPU has AVX2; the lengths are checked above.
            Kernel::Simd(packed, p) => unsafe {
                crate::cpu::blend::x86::blend_span(dst, src, wrow, vrow, packed, p)
            },
            #[cfg(not(target_arch = "x86_64"))]
            Kernel::Simd(..) => unreachable!("the AVX2 kernel exists on x86_64 only"),
            Kernel::Table(t) => {
                for (d, &s) in dst.iter_mut().zip(src) {
                    d.write(s);
                }
                // SAFETY: every byte of `dst` was written just above.
                let dst = unsafe { &mut *(dst as *mut [MaybeUninit<u8>] as *mut [u8]) };
                t.blend_row(dst, wrow, vrow, self.lut);
            }
        }
    }
}

/// Every output value the formula can produce (the scalar kernel). The warped term depends on the palette colour
/// only through its channel value C, so entry (C, v) is
/// `round_clamp((α·(C − o_w) + β·(v − o_2)) + γ)` for C and v over 0..=255 (64 KiB, one L2-resident
/// table for all three channels). Built with the same f32 operations as the per-pixel formula, so a
/// lookup equals evaluating it.
struct BlendTable {
    values: Box<[[u8; 256]; 256]>,
}

impl BlendTable {
    fn new(p: &BlendParams) -> Self {
        let b: Vec<f32> = (0..256).map(|v| p.beta * (v as f32 - p.offset_2)).collect();
        let values: Vec<[u8; 256]> = (0..256)
            .map(|c| {
                let a = p.alpha * (c as f32 - p.offset_w);
                let mut row = [0u8; 256];
                for (o, &bv) in row.iter_mut().zip(&b) {
                    *o = round_clamp((a + bv) + p.gamma);
                }
                row
            })
            .collect();
        BlendTable {
            values: values.into_boxed_slice().try_into().expect("256 rows"),
        }
    }

    /// Blends the pixels of one row (interleaved RGB in `orow`, in place) where `vrow` is
    /// non-zero.
    #[inline]
    fn blend_row(&self, orow: &mut [u8], wrow: &[u8], vrow: &[u8], lut: &[[u8; 3]; 256]) {
        let t = &self.values;
        for ((px, &tv), &m) in orow.chunks_exact_mut(3).zip(wrow).zip(vrow) {
            if m != 0 {
                let c = &lut[tv as usize];
                px[0] = t[c[0] as usize][px[0] as usize];
                px[1] = t[c[1] as usize][px[1] as usize];
                px[2] = t[c[2] as usize][px[2] as usize];
            }
        }
    }
}

#[inline]
pub(crate) fn round_clamp(v: f32) -> u8 {
    let c = v.clamp(0.0, 255.0);
    // NaN survives the clamp; `as` maps it to 0 and the comparison below is false.
    let t = c as u32;
    (t + (c - t as f32 >= 0.5) as u32) as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gray_lut() -> [[u8; 3]; 256] {
        let mut l = [[0u8; 3]; 256];
        for (i, e) in l.iter_mut().enumerate() {
            *e = [i as u8; 3];
        }
        l
    }

    fn one(warped: u8, valid: u8, rgb: [u8; 3], lut: &[[u8; 3]; 256], p: &BlendParams) -> [u8; 3] {
        let w = Gray8::from_vec(1, 1, vec![warped]);
        let r = Rgb8::from_vec(1, 1, rgb.to_vec());
        blend(&w, &[valid], &r, lut, p).get(0, 0)
    }

    #[test]
    fn plain_weighted_sum() {
        // 0.25 * 100 + 0.75 * 200 = 175 on every channel.
        let p = BlendParams {
            alpha: 0.25,
            beta: 0.75,
            offset_w: 0.0,
            offset_2: 0.0,
            gamma: 0.0,
        };
        assert_eq!(one(100, 1, [200, 200, 200], &gray_lut(), &p), [175; 3]);
    }

    #[test]
    fn balanced_offsets_per_channel_with_palette() {
        let mut lut = gray_lut();
        lut[50] = [10, 120, 250];
        let p = BlendParams {
            alpha: 0.5,
            beta: 0.5,
            offset_w: 100.0,
            offset_2: 80.0,
            gamma: 90.0,
        };
        // R: 0.5*(10-100) + 0.5*(40-80) + 90 = -45 - 20 + 90 = 25
        // G: 0.5*(120-100) + 0.5*(60-80) + 90 = 10 - 10 + 90 = 90
        // B: 0.5*(250-100) + 0.5*(255-80) + 90 = 75 + 87.5 + 90 = 252.5 -> 253 (half away)
        assert_eq!(one(50, 1, [40, 60, 255], &lut, &p), [25, 90, 253]);
    }

    #[test]
    fn rounds_half_away_from_zero_and_clamps() {
        let p = BlendParams {
            alpha: 0.5,
            beta: 0.5,
            offset_w: 0.0,
            offset_2: 0.0,
            gamma: 0.0,
        };
        // (1 + 2) / 2 = 1.5 -> 2; (1 + 1) / 2 = 1; (1 + 0) / 2 = 0.5 -> 1.
        let lut = gray_lut();
        assert_eq!(one(1, 1, [2, 1, 0], &lut, &p), [2, 1, 1]);
        let hot = BlendParams { gamma: 300.0, ..p };
        assert_eq!(one(255, 1, [255; 3], &lut, &hot), [255; 3]);
        let cold = BlendParams { gamma: -300.0, ..p };
        assert_eq!(one(255, 1, [255; 3], &lut, &cold), [0; 3]);
        let nan = BlendParams {
            gamma: f32::NAN,
            ..p
        };
        assert_eq!(one(255, 1, [255; 3], &lut, &nan), [0; 3]);
    }

    #[test]
    fn round_clamp_matches_std_round() {
        let mut v = -3.0f32;
        while v < 260.0 {
            for x in [
                v,
                f32::from_bits(v.to_bits().wrapping_add(1)),
                f32::from_bits(v.to_bits().wrapping_sub(1)),
            ] {
                assert_eq!(round_clamp(x), x.round().clamp(0.0, 255.0) as u8, "{x}");
            }
            v += 0.125;
        }
        assert_eq!(round_clamp(0.49999997), 0);
        assert_eq!(round_clamp(f32::NAN), 0);
        assert_eq!(round_clamp(f32::INFINITY), 255);
        assert_eq!(round_clamp(f32::NEG_INFINITY), 0);
    }

    #[test]
    fn memoised_terms_match_the_direct_formula() {
        let (w, h) = (37, 11);
        let warped = Gray8::from_vec(w, h, (0..w * h).map(|i| (i * 29 % 256) as u8).collect());
        let valid: Vec<u8> = (0..w * h).map(|i| (i % 7 != 3) as u8).collect();
        let rgb = Rgb8::from_vec(w, h, (0..w * h * 3).map(|i| (i * 53 % 256) as u8).collect());
        let lut = crate::compose::Palette::Iron.lut();
        for p in [
            BlendParams {
                alpha: 0.37,
                beta: 0.63,
                offset_w: 101.3,
                offset_2: 77.9,
                gamma: 89.6,
            },
            BlendParams {
                alpha: 0.5,
                beta: 0.5,
                offset_w: 0.0,
                offset_2: 0.0,
                gamma: 120.0,
            },
        ] {
            let out = blend(&warped, &valid, &rgb, &lut, &p);
            let pixels = out.data.chunks_exact(3).zip(rgb.data.chunks_exact(3));
            for (i, (opx, ipx)) in pixels.enumerate() {
                let colour = lut[warped.data[i] as usize];
                for ((&o, &i2), &cw) in opx.iter().zip(ipx).zip(&colour) {
                    let expect = if valid[i] == 0 {
                        i2
                    } else {
                        let a = p.alpha * (cw as f32 - p.offset_w);
                        let b = p.beta * (i2 as f32 - p.offset_2);
                        ((a + b) + p.gamma).round().clamp(0.0, 255.0) as u8
                    };
                    assert_eq!(o, expect, "pixel {i}");
                }
            }
        }
    }

    #[test]
    fn both_kernels_give_the_formula_on_odd_rows_and_extreme_parameters() {
        let mut r = crate::rng::SplitMix64::new(8);
        let lut = crate::compose::Palette::Lava.lut();
        let mut params = vec![
            BlendParams {
                alpha: 0.5,
                beta: 0.5,
                offset_w: 0.0,
                offset_2: 0.0,
                gamma: f32::NAN,
            },
            BlendParams {
                alpha: 1.0,
                beta: 0.0,
                offset_w: 0.0,
                offset_2: 0.0,
                gamma: f32::INFINITY,
            },
            BlendParams {
                alpha: 0.5,
                beta: 0.5,
                offset_w: 0.0,
                offset_2: 0.0,
                gamma: -0.0,
            },
            BlendParams {
                alpha: 3.0,
                beta: -2.0,
                offset_w: 7.25,
                offset_2: -3.5,
                gamma: 0.5,
            },
        ];
        for _ in 0..20 {
            let a = r.next_f64() as f32;
            params.push(BlendParams {
                alpha: a,
                beta: 1.0 - a,
                offset_w: (r.next_f64() * 255.0) as f32,
                offset_2: (r.next_f64() * 255.0) as f32,
                gamma: (r.next_f64() * 300.0 - 20.0) as f32,
            });
        }
        for n in [0, 1, 7, 8, 9, 10, 11, 16, 17, 31, 64, 101] {
            let wrow: Vec<u8> = (0..n).map(|_| r.next_u64() as u8).collect();
            let vrow: Vec<u8> = (0..n).map(|_| (r.next_u64() % 4 != 0) as u8).collect();
            let rgb: Vec<u8> = (0..3 * n).map(|_| r.next_u64() as u8).collect();
            for p in &params {
                let mut want = rgb.clone();
                for (i, px) in want.chunks_exact_mut(3).enumerate() {
                    if vrow[i] != 0 {
                        for (c, v) in px.iter_mut().enumerate() {
                            let a = p.alpha * (lut[wrow[i] as usize][c] as f32 - p.offset_w);
                            let b = p.beta * (*v as f32 - p.offset_2);
                            *v = round_clamp((a + b) + p.gamma);
                        }
                    }
                }
                for simd in [false, true] {
                    let mut got = vec![0u8; 3 * n];
                    Blender::with_kernel(&lut, p, simd).row(&mut got, &rgb, &wrow, &vrow);
                    assert_eq!(got, want, "n = {n}, {p:?}, simd {simd}");
                }
            }
        }
    }

    #[test]
    fn invalid_pixels_keep_rgb() {
        let p = BlendParams {
            alpha: 1.0,
            beta: 0.0,
            offset_w: 0.0,
            offset_2: 0.0,
            gamma: 0.0,
        };
        let warped = Gray8::from_vec(3, 2, vec![9, 9, 9, 9, 9, 9]);
        let valid = [1, 0, 1, 0, 0, 1];
        let rgb = Rgb8::from_vec(3, 2, (0..18).map(|i| i as u8 * 10).collect());
        let out = blend(&warped, &valid, &rgb, &gray_lut(), &p);
        for (i, &m) in valid.iter().enumerate() {
            let (x, y) = (i % 3, i / 3);
            let expect = if m == 1 { [9; 3] } else { rgb.get(x, y) };
            assert_eq!(out.get(x, y), expect, "({x},{y})");
        }
    }

    #[test]
    fn empty_frames() {
        let p = BlendParams {
            alpha: 0.5,
            beta: 0.5,
            offset_w: 0.0,
            offset_2: 0.0,
            gamma: 0.0,
        };
        let out = blend(&Gray8::new(0, 3), &[], &Rgb8::new(0, 3), &gray_lut(), &p);
        assert!(out.data.is_empty());
    }
}
