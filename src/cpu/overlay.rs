//! The CPU compose stage (METHOD 2.7–2.10) in two passes over the frame: warp with the overlap
//! statistics, then the blend.
//!
//! The result is exactly that of [`crate::cpu::warp::warp_bilinear`],
//! [`crate::compose::overlay_sums`] and [`crate::cpu::blend::blend`] run one after the other
//! (the GPU reference); the passes are only arranged so each large buffer is read as few times as
//! possible:
//!
//! 1. per row: the span of columns that can be valid (`cpu::warp::row_span`), the warp of
//!    that span, and its exact integer sums, taken while the warped values and the RGB row are in
//!    registers or L1; integer sums do not depend on the order rows are added in;
//! 2. per row: the blend of the span is written into the (uninitialised) output straight from the
//!    RGB row, and the columns outside it are copied, so the output is written once and never
//!    zero-filled.
use crate::cpu::blend::{BlendParams, Blender};
use crate::cpu::gray::luma;
use crate::cpu::stats::{OverlayStats, OverlaySums};
use crate::cpu::warp::{RowStats, RowWarper, ROWS_PER_TASK};
use crate::image::{Gray8, Rgb8};
use crate::Result;
use rayon::prelude::*;
use std::ops::Range;

/// What [`compose`] makes: the composite, the statistics and the parameters, and the warped
/// thermal frame with its mask (exactly `cpu::warp::warp_bilinear`'s), which the fusion metrics
/// score so they need not warp the frame a second time.
pub struct Composed {
    pub image: Rgb8,
    pub stats: OverlayStats,
    pub params: BlendParams,
    pub warped: Gray8,
    pub mask: Vec<u8>,
}

/// Warps `thermal` into the `rgb` frame with `h_inv` (RGB px -> thermal px), colours it with
/// `lut`, measures the overlap, asks `weights` for the blend parameters and blends; errors are
/// those of `weights`.
pub fn compose(
    thermal: &Gray8,
    rgb: &Rgb8,
    h_inv: &[f32; 9],
    lut: &[[u8; 3]; 256],
    weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
) -> Result<Composed> {
    compose_with(thermal, rgb, h_inv, lut, weights, true)
}

/// [`compose`] with the warp kernel chosen by the caller (`simd`: the AVX2 kernel where the CPU
/// has it), so tests can compare the two.
pub(crate) fn compose_with(
    thermal: &Gray8,
    rgb: &Rgb8,
    h_inv: &[f32; 9],
    lut: &[[u8; 3]; 256],
    weights: &dyn Fn(&OverlayStats) -> Result<BlendParams>,
    simd: bool,
) -> Result<Composed> {
    let w = rgb.width;
    assert_eq!(
        rgb.data.len(),
        w * rgb.height * 3,
        "compose: RGB buffer size"
    );
    if rgb.is_empty() {
        let stats = OverlaySums::default().stats();
        let params = weights(&stats)?;
        return Ok(Composed {
            image: rgb.clone(),
            stats,
            params,
            warped: Gray8::new(rgb.width, rgb.height),
            mask: Vec::new(),
        });
    }
    let warper = RowWarper::with_kernel(thermal, h_inv, w, simd);
    let mut palette_luma = [0i32; 256];
    for (l, c) in palette_luma.iter_mut().zip(lut) {
        *l = luma(c[0], c[1], c[2]) as i32;
    }
    let n = w * rgb.height;
    let mut warped = vec![0u8; n];
    let mut mask = vec![0u8; n];
    let mut spans: Vec<Range<usize>> = vec![0..0; rgb.height];
    let band = w * ROWS_PER_TASK;
    let sums = warped
        .par_chunks_mut(band)
        .zip(mask.par_chunks_mut(band))
        .zip(spans.par_chunks_mut(ROWS_PER_TASK))
        .enumerate()
        .map(|(b, ((wrows, mrows), sp))| {
            let mut s = OverlaySums::default();
            let rows = wrows.chunks_mut(w).zip(mrows.chunks_mut(w)).zip(sp);
            for (i, ((wrow, mrow), span)) in rows.enumerate() {
                let y = b * ROWS_PER_TASK + i;
                let st = RowStats {
                    rgb: &rgb.data[y * w * 3..],
                    palette_luma: &palette_luma,
                    sums: &mut s,
                };
                *span = warper.row(y, wrow, mrow, Some(st));
            }
            s
        })
        .reduce(OverlaySums::default, OverlaySums::add);
    let stats = sums.stats();
    let params = weights(&stats)?;
    let blender = Blender::with_kernel(lut, &params, simd);
    let mut out: Vec<u8> = Vec::with_capacity(3 * n);
    out.spare_capacity_mut()
        .par_chunks_mut(3 * band)
        .zip(rgb.data.par_chunks(3 * band))
        .zip(warped.par_chunks(band).zip(mask.par_chunks(band)))
        .zip(spans.par_chunks(ROWS_PER_TASK))
        .for_each(|(((dst, src), (wrows, mrows)), sp)| {
            let rows = dst.chunks_mut(3 * w).zip(src.chunks(3 * w));
            for ((orow, irow), ((wrow, mrow), span)) in
                rows.zip(wrows.chunks(w).zip(mrows.chunks(w)).zip(sp))
            {
                let (a, b) = (3 * span.start, 3 * span.end);
                // SAFETY: `orow` and `irow` are rows of two distinct buffers, 3·w bytes each.
                unsafe {
                    let (to, from) = (orow.as_mut_ptr() as *mut u8, irow.as_ptr());
                    std::ptr::copy_nonoverlapping(from, to, a);
                    std::ptr::copy_nonoverlapping(from.add(b), to.add(b), 3 * w - b);
                }
                blender.row_uninit(
                    &mut orow[a..b],
                    &irow[a..b],
                    &wrow[span.clone()],
                    &mrow[span.clone()],
                );
            }
        });
    // SAFETY: the chunks above cover the 3·n bytes of spare capacity and each was written.
    unsafe { out.set_len(3 * n) };
    Ok(Composed {
        image: Rgb8::from_vec(w, rgb.height, out),
        stats,
        params,
        // Outside a row's span nothing was written: value and mask 0, as the warp gives there.
        warped: Gray8::from_vec(w, rgb.height, warped),
        mask,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compose::{choose_weights, overlay_sums, GammaMode, Palette};
    use crate::cpu::blend::blend;
    use crate::cpu::warp::warp_bilinear;
    use crate::rng::SplitMix64;

    fn noise(w: usize, h: usize, r: &mut SplitMix64) -> Vec<u8> {
        (0..w * h).map(|_| r.next_u64() as u8).collect()
    }

    /// The three reference stages one after the other.
    fn reference(
        thermal: &Gray8,
        rgb: &Rgb8,
        h: &[f32; 9],
        lut: &[[u8; 3]; 256],
    ) -> Option<(Rgb8, OverlayStats, BlendParams, Gray8, Vec<u8>)> {
        let (warped, valid) = warp_bilinear(thermal, h, rgb.width, rgb.height);
        let stats = overlay_sums(&warped, &valid, rgb, lut).stats();
        let params = choose_weights(&stats, None, GammaMode::Balanced)
            .ok()?
            .blend_params();
        let image = blend(&warped, &valid, rgb, lut, &params);
        Some((image, stats, params, warped, valid))
    }

    #[test]
    fn fused_passes_equal_the_reference_stages() {
        let mut r = SplitMix64::new(21);
        let lut = Palette::Iron.lut();
        let weights =
            |s: &OverlayStats| Ok(choose_weights(s, None, GammaMode::Balanced)?.blend_params());
        let mut overlapping = 0;
        for &(sw, sh, dw, dh) in &[(64, 48, 190, 107), (13, 9, 41, 23), (3, 200, 77, 5)] {
            let thermal = Gray8::from_vec(sw, sh, noise(sw, sh, &mut r));
            let rgb = Rgb8::from_vec(dw, dh, noise(dw * 3, dh, &mut r));
            for k in 0..12 {
                let s = sw as f64 / dw as f64 * (0.5 + r.next_f64());
                let a = r.next_f64() - 0.5;
                let p = [0.0, 1e-3, 2e-2][k % 3];
                let h = [
                    (a.cos() * s) as f32,
                    (-a.sin() * s) as f32,
                    ((r.next_f64() - 0.5) * sw as f64) as f32,
                    (a.sin() * s) as f32,
                    (a.cos() * s) as f32,
                    ((r.next_f64() - 0.5) * sh as f64) as f32,
                    ((r.next_f64() - 0.5) * p) as f32,
                    ((r.next_f64() - 0.5) * p) as f32,
                    1.0,
                ];
                let want = reference(&thermal, &rgb, &h, &lut);
                for simd in [false, true] {
                    let got = compose_with(&thermal, &rgb, &h, &lut, &weights, simd)
                        .ok()
                        .map(|c| (c.image, c.stats, c.params, c.warped, c.mask));
                    assert_eq!(got, want, "{sw}x{sh} -> {dw}x{dh}, case {k}, simd {simd}");
                }
                overlapping += want.is_some() as usize;
            }
        }
        assert!(
            overlapping >= 20,
            "too few overlapping cases: {overlapping}"
        );
    }

    #[test]
    fn no_overlap_is_the_weights_error() {
        let thermal = Gray8::from_vec(4, 4, vec![9; 16]);
        let rgb = Rgb8::from_vec(5, 3, vec![1; 45]);
        let far = [1.0, 0.0, 100.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
        let weights =
            |s: &OverlayStats| Ok(choose_weights(s, None, GammaMode::Balanced)?.blend_params());
        let lut = Palette::Gray.lut();
        assert!(matches!(
            compose(&thermal, &rgb, &far, &lut, &weights),
            Err(crate::Error::Processing(_))
        ));
        assert!(compose(&thermal, &Rgb8::new(0, 3), &far, &lut, &weights).is_err());
    }
}
