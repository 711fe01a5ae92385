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
use crate::image::{Gray8, Rgb8};
use rayon::prelude::*;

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
    let table = BlendTable::new(lut, p);
    out.data
        .par_chunks_mut(w * 3)
        .zip(warped.data.par_chunks(w))
        .zip(valid.par_chunks(w))
        .for_each(|((orow, wrow), vrow)| blend_row(orow, wrow, vrow, &table));
    out
}

/// Every output value the formula can produce: for each thermal level t and channel c, the row
/// `round_clamp((α·(C_c(t) − o_w) + β·(v − o_2)) + γ)` over the 256 RGB values v. Built with the
/// same f32 operations as the per-pixel formula, so a lookup equals evaluating it.
struct BlendTable {
    rows: Vec<[[u8; 256]; 3]>,
}

impl BlendTable {
    fn new(lut: &[[u8; 3]; 256], p: &BlendParams) -> Self {
        let b: Vec<f32> = (0..256).map(|v| p.beta * (v as f32 - p.offset_2)).collect();
        let rows = lut
            .iter()
            .map(|c| {
                let mut row = [[0u8; 256]; 3];
                for (ch, out) in row.iter_mut().enumerate() {
                    let a = p.alpha * (c[ch] as f32 - p.offset_w);
                    for (o, &bv) in out.iter_mut().zip(&b) {
                        *o = round_clamp((a + bv) + p.gamma);
                    }
                }
                row
            })
            .collect();
        BlendTable { rows }
    }
}

fn blend_row(orow: &mut [u8], wrow: &[u8], vrow: &[u8], t: &BlendTable) {
    for ((px, &tv), &m) in orow.chunks_exact_mut(3).zip(wrow).zip(vrow) {
        if m != 0 {
            let r = &t.rows[tv as usize];
            px[0] = r[0][px[0] as usize];
            px[1] = r[1][px[1] as usize];
            px[2] = r[2][px[2] as usize];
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
