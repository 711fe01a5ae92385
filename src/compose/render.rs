//! The composite of one registered pair, in this order:
//!
//! 1. the span maps the thermal values to palette indices ([`super::span`]); registration never
//!    sees this frame, it keeps the robust gray normalisation;
//! 2. the fusion mode blends them with the RGB frame: `weighted` on the backend (GPU or CPU, the
//!    backend's warp), `edges` and `saliency` on the CPU with the CPU warp ([`super::modes`]);
//! 3. the fusion metrics score that blend, before any annotation, over the valid area;
//! 4. the isotherm paints its pixels; 5. the legend is drawn.
use super::isotherm::{isotherm_mask, paint, IsothermReport};
use super::legend::{draw_legend, LegendReport};
use super::modes::{self, FusionMode};
use super::span::{self, ResolvedSpan, ThermalValues, ValueUnit};
use super::weights::{AlphaRule, GammaRule};
use super::{ComposeOptions, OverlayReport};
use crate::backend::Backend;
use crate::cpu::gray::gray_chunk;
use crate::cpu::warp::{warp_bilinear, warp_values, RowWarper};
use crate::geometry::Homography;
use crate::image::{Gray8, Rgb8};
use crate::metrics::FusionMetrics;
use crate::{Error, Result};
use rayon::prelude::*;
use std::time::Instant;

/// How the composite was made, beyond the overlay weights (the report's `fusion` block).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FusionReport {
    pub mode: FusionMode,
    /// Which warp produced the colourised thermal frame: "backend" or "cpu".
    pub warp: Warp,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub edge_strength: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub detail_radius_px: Option<usize>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub saliency_radius_px: Option<usize>,
    /// Mean of the per-pixel thermal weights over the valid area (saliency mode).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub mean_thermal_weight: Option<f64>,
    /// What was skipped or how numbers are to be read (no temperatures, no room for a legend).
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub notes: Vec<String>,
}

crate::named_enum! {
    /// Which warp produced the colourised thermal frame (the report's `fusion.warp`).
    pub enum Warp {
        /// The backend's, inside its weighted overlay.
        Backend = "backend",
        /// The CPU warp of the edges and saliency modes.
        Cpu = "cpu",
    }
}

/// The metrics of a composite and what they were computed on.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MetricsReport {
    #[serde(flatten)]
    pub values: FusionMetrics,
    /// Pixels scored: the valid (overlap) area, at the scoring resolution.
    pub pixels: usize,
    /// The resolution the metrics were computed at (see [`score`]).
    pub size: [usize; 2],
}

pub struct Rendered {
    pub image: Rgb8,
    pub overlay: OverlayReport,
    pub fusion: FusionReport,
    pub span: ResolvedSpan,
    pub isotherm: Option<IsothermReport>,
    pub legend: Option<LegendReport>,
    pub metrics: Option<MetricsReport>,
    pub metrics_ms: f64,
}

/// Where [`score_from`] takes the warped thermal frame from.
#[derive(Clone, Copy)]
pub enum WarpedThermal<'a> {
    /// Already warped (the edges and saliency modes warp on the CPU): values and mask.
    Frame(&'a Gray8, &'a [u8]),
    /// Warped here a few rows at a time, exactly as `cpu::warp::warp_bilinear` would (`h_inv`:
    /// RGB px -> thermal px), so no frame-sized copy is made for the metrics alone.
    Warp(&'a Gray8, &'a [f32; 9]),
}

/// The fusion metrics of `fused` against the warped thermal frame and the RGB frame over the
/// valid area, at a working resolution: while the longer side exceeds `max_side` (0 = never),
/// all four are halved by exact 2×2 box means (`cpu::resize::halve`; a halved mask pixel is
/// valid only when its four pixels were), as registration reduces its frames.
pub fn score(
    fused: &Rgb8,
    warped: &Gray8,
    valid: &[u8],
    rgb: &Rgb8,
    max_side: usize,
) -> Result<MetricsReport> {
    score_from(
        fused,
        WarpedThermal::Frame(warped, valid),
        rgb,
        None,
        max_side,
    )
}

/// [`score`] with the warped frame from `warped`, and the RGB frame's luma (`cpu::gray`, as
/// registration made it) when the caller has it.
pub fn score_from(
    fused: &Rgb8,
    warped: WarpedThermal,
    rgb: &Rgb8,
    rgb_gray: Option<&Gray8>,
    max_side: usize,
) -> Result<MetricsReport> {
    let (w, h) = (rgb.width, rgb.height);
    let sizes_ok = (fused.width, fused.height) == (w, h)
        && fused.data.len() == 3 * w * h
        && rgb.data.len() == 3 * w * h
        && match warped {
            WarpedThermal::Frame(g, m) => {
                (g.width, g.height) == (w, h) && g.data.len() == w * h && m.len() == w * h
            }
            WarpedThermal::Warp(src, _) => src.data.len() == src.width * src.height,
        }
        && rgb_gray.map_or(true, |g| {
            (g.width, g.height) == (w, h) && g.data.len() == w * h
        });
    if !sizes_ok {
        return Err(Error::InvalidInput(format!(
            "metrics: the composite ({}x{}), RGB frame ({w}x{h}) and warped thermal frame differ \
             in size",
            fused.width, fused.height
        )));
    }
    let mut levels = 0;
    let (mut sw, mut sh) = (w, h);
    while max_side > 0 && sw.max(sh) > max_side && sw.min(sh) >= 22 {
        (sw, sh) = (sw / 2, sh / 2);
        levels += 1;
    }
    let [f, a, b, m] = reduce_planes(fused, warped, rgb, rgb_gray, levels);
    let values = crate::metrics::fusion_metrics_masked(&f, &a, &b, Some(&m))?;
    Ok(MetricsReport {
        values,
        pixels: m.data.iter().filter(|&&v| v != 0).count(),
        size: [f.width, f.height],
    })
}

/// Output rows of [`reduce_planes`] per rayon task.
const REDUCE_ROWS: usize = 2;

/// The four planes the metrics score — gray composite, warped thermal, gray RGB, mask — each
/// halved `levels` times, computed per block of 2^levels input rows: the same bytes as
/// converting and warping whole frames and halving them (the halvings round per level, so
/// they are applied level by level), without the frame-sized intermediates.
fn reduce_planes(
    fused: &Rgb8,
    warped: WarpedThermal,
    rgb: &Rgb8,
    rgb_gray: Option<&Gray8>,
    levels: usize,
) -> [Gray8; 4] {
    let w = rgb.width;
    let s = 1usize << levels;
    let (ow, oh) = (w >> levels, rgb.height >> levels);
    let (frame, warper) = match warped {
        WarpedThermal::Frame(g, m) => (Some((g, m)), None),
        WarpedThermal::Warp(src, h_inv) => (None, Some(RowWarper::new(src, h_inv, w))),
    };
    let mut out = [(); 4].map(|_| Gray8::new(ow, oh));
    let [fo, ao, bo, mo] = &mut out;
    let band = (ow * REDUCE_ROWS).max(1);
    fo.data
        .par_chunks_mut(band)
        .zip(ao.data.par_chunks_mut(band))
        .zip(bo.data.par_chunks_mut(band))
        .zip(mo.data.par_chunks_mut(band))
        .enumerate()
        .for_each(|(bi, (((fr, ar), br), mr))| {
            // Four blocks of s full-resolution rows and one to halve into.
            let mut blocks = vec![0u8; 4 * s * w];
            let mut half = vec![0u8; s.div_ceil(2) * w];
            let outs = fr
                .chunks_mut(ow)
                .zip(ar.chunks_mut(ow))
                .zip(br.chunks_mut(ow))
                .zip(mr.chunks_mut(ow));
            for (i, (((fo, ao), bo), mo)) in outs.enumerate() {
                let y0 = (bi * REDUCE_ROWS + i) * s;
                let (fb, rest) = blocks.split_at_mut(s * w);
                let (ab, rest) = rest.split_at_mut(s * w);
                let (bb, mb) = rest.split_at_mut(s * w);
                for r in 0..s {
                    let (y, row) = (y0 + r, r * w..(r + 1) * w);
                    gray_chunk(
                        &fused.data[3 * y * w..3 * (y + 1) * w],
                        &mut fb[row.clone()],
                    );
                    match rgb_gray {
                        Some(g) => bb[row.clone()].copy_from_slice(&g.data[y * w..(y + 1) * w]),
                        None => {
                            gray_chunk(&rgb.data[3 * y * w..3 * (y + 1) * w], &mut bb[row.clone()])
                        }
                    }
                    let (a, m) = (&mut ab[row.clone()], &mut mb[row]);
                    if let Some((g, valid)) = frame {
                        a.copy_from_slice(&g.data[y * w..(y + 1) * w]);
                        m.copy_from_slice(&valid[y * w..(y + 1) * w]);
                    } else if let Some(wp) = &warper {
                        a.fill(0);
                        m.fill(0);
                        wp.row(y, a, m, None);
                    }
                }
                for (blk, o, mask) in [
                    (fb, fo, false),
                    (ab, ao, false),
                    (bb, bo, false),
                    (mb, mo, true),
                ] {
                    halve_block(blk, &mut half, w, levels, mask);
                    o.copy_from_slice(&blk[..ow]);
                }
            }
        });
    out
}

/// Halves the `2^levels` rows of `w` bytes in `block` `levels` times, level by level, leaving
/// the result at the start of `block`. Values round as `cpu::resize::halve`; a mask pixel is
/// 1 only when its four pixels are non-zero (a halved pixel is valid only if its four were).
fn halve_block(block: &mut [u8], half: &mut [u8], w: usize, levels: usize, mask: bool) {
    let (mut rows, mut width) = (1usize << levels, w);
    for _ in 0..levels {
        let hw = width / 2;
        for i in 0..rows / 2 {
            let r0 = &block[2 * i * w..2 * i * w + width];
            let r1 = &block[(2 * i + 1) * w..(2 * i + 1) * w + width];
            halve_rows(r0, r1, &mut half[i * w..i * w + hw], mask);
        }
        for i in 0..rows / 2 {
            block[i * w..i * w + hw].copy_from_slice(&half[i * w..i * w + hw]);
        }
        (rows, width) = (rows / 2, hw);
    }
}

crate::dispatch!(fn halve_rows => halve_rows_body(r0: &[u8], r1: &[u8], out: &mut [u8], mask: bool));

#[inline(always)]
fn halve_rows_body(r0: &[u8], r1: &[u8], out: &mut [u8], mask: bool) {
    let pairs = out
        .iter_mut()
        .zip(r0.chunks_exact(2))
        .zip(r1.chunks_exact(2));
    if mask {
        for ((o, a), b) in pairs {
            *o = (a[0] != 0 && a[1] != 0 && b[0] != 0 && b[1] != 0) as u8;
        }
    } else {
        for ((o, a), b) in pairs {
            let s = a[0] as u16 + a[1] as u16 + b[0] as u16 + b[1] as u16;
            *o = ((s + 2) >> 2) as u8;
        }
    }
}

/// Checks what the command line cannot: option combinations and ranges.
pub fn validate(opts: &ComposeOptions) -> Result<()> {
    if let Some(a) = opts.alpha {
        if !(0.0..=1.0).contains(&a) {
            return Err(Error::bad_option(
                "alpha",
                format!("`alpha` {a} must be within 0..=1"),
            ));
        }
        if opts.mode != FusionMode::Weighted {
            return Err(Error::bad_option(
                "alpha",
                format!(
                    "`alpha` applies to `mode` weighted only (the mode is {})",
                    opts.mode
                ),
            ));
        }
    }
    if !(opts.edge_strength.is_finite() && (0.0..=16.0).contains(&opts.edge_strength)) {
        return Err(Error::bad_option(
            "edge_strength",
            format!(
                "`edge_strength` {} must be a number within 0..=16",
                opts.edge_strength
            ),
        ));
    }
    Ok(())
}

/// Composes `values` (the thermal frame) onto `rgb` with `h` (thermal px → RGB px).
pub fn render(
    backend: &dyn Backend,
    values: &ThermalValues,
    rgb: &Rgb8,
    h: &Homography,
    opts: &ComposeOptions,
) -> Result<Rendered> {
    render_with_gray(backend, values, rgb, None, h, opts)
}

/// [`render`], given the RGB frame's luma (the backend's `gray`, which registration already
/// made) so the metrics do not convert the frame again.
pub fn render_with_gray(
    backend: &dyn Backend,
    values: &ThermalValues,
    rgb: &Rgb8,
    rgb_gray: Option<&Gray8>,
    h: &Homography,
    opts: &ComposeOptions,
) -> Result<Rendered> {
    let frame = crate::backend::DeviceFrame::host(rgb);
    render_on_frame(backend, values, &frame, rgb_gray, h, opts)
}

/// [`render_with_gray`] onto a frame the backend already holds ([`Backend::upload_frame`]):
/// the weighted blend reads the backend's copy, so a GPU uploads the RGB frame once per pair.
pub fn render_on_frame(
    backend: &dyn Backend,
    values: &ThermalValues,
    frame: &crate::backend::DeviceFrame,
    rgb_gray: Option<&Gray8>,
    h: &Homography,
    opts: &ComposeOptions,
) -> Result<Rendered> {
    let rgb = frame.rgb();
    validate(opts)?;
    let t_span = Instant::now();
    let span = span::resolve(&opts.span, values)?;
    let display = span::render(values, &span);
    crate::io::stagelog::record("span", t_span.elapsed().as_secs_f64() * 1e3);
    let t_compose = Instant::now();
    let h_inv = h
        .inverse_f32()
        .ok_or_else(|| Error::Processing("the homography is not invertible".into()))?;
    let lut = opts.palette.lut();
    let (w, hh) = (rgb.width, rgb.height);
    let mut notes = Vec::new();
    if values.unit != ValueUnit::Celsius {
        notes.push(format!(
            "the thermal frame has no temperatures: span{} in {}",
            if opts.isotherm.is_some() {
                " and isotherm are"
            } else {
                " is"
            },
            if values.unit == ValueUnit::Counts {
                "raw counts"
            } else {
                "gray levels 0-255"
            }
        ));
    }
    let mut fusion = FusionReport {
        mode: opts.mode,
        warp: Warp::Cpu,
        edge_strength: None,
        detail_radius_px: None,
        saliency_radius_px: None,
        mean_thermal_weight: None,
        notes: Vec::new(),
    };
    // The warped display frame when it was made on the host (by the CPU backend or a mode's own
    // warp); the metrics warp it row by row otherwise.
    let warped: Option<(Gray8, Vec<u8>)>;
    let (mut image, overlay) = match opts.mode {
        FusionMode::Weighted => {
            // The warp and palette of this pair, made once above, go to the backend.
            let (c, overlay) =
                super::overlay::weighted_on(backend, &display, frame, &h_inv, &lut, opts)?;
            fusion.warp = Warp::Backend;
            // The CPU backend's warp, for the metrics: the same bytes they would warp again.
            warped = c.warped;
            (c.image, overlay)
        }
        FusionMode::Edges | FusionMode::Saliency => {
            let (wd, valid) = warp_bilinear(&display, &h_inv, w, hh);
            let stats = super::overlay_stats(&wd, &valid, rgb, &lut);
            let (img, alpha, rule) = if opts.mode == FusionMode::Edges {
                fusion.edge_strength = Some(opts.edge_strength);
                fusion.detail_radius_px = Some(modes::detail_radius(w, hh));
                let img = modes::fuse_edges(&wd, &valid, rgb, &lut, opts.edge_strength as f32);
                (img, 1.0, AlphaRule::EdgesMode)
            } else {
                fusion.saliency_radius_px = Some(modes::saliency_radius(w, hh));
                let (img, mean_wt) = modes::fuse_saliency(&wd, &valid, rgb, &lut);
                fusion.mean_thermal_weight = Some(mean_wt);
                (img, mean_wt, AlphaRule::SaliencyMode)
            };
            let overlay = OverlayReport {
                alpha,
                beta: 1.0 - alpha,
                gamma: 0.0,
                mean_warped: stats.mean_warped,
                mean_rgb: stats.mean_rgb,
                std_warped: stats.std_warped,
                std_rgb: stats.std_rgb,
                valid_fraction: stats.valid_pixels as f64 / (w * hh).max(1) as f64,
                gamma_mode: GammaRule::None,
                alpha_rule: rule,
                palette: opts.palette,
            };
            warped = Some((wd, valid));
            (img, overlay)
        }
    };
    crate::io::stagelog::record("warp + blend", t_compose.elapsed().as_secs_f64() * 1e3);
    let t = Instant::now();
    let metrics = if opts.metrics {
        let thermal = match &warped {
            Some((wd, valid)) => WarpedThermal::Frame(wd, valid),
            None => WarpedThermal::Warp(&display, &h_inv),
        };
        match score_from(&image, thermal, rgb, rgb_gray, opts.metrics_max_side) {
            Ok(m) => Some(m),
            Err(e) => {
                let why = match e {
                    Error::InvalidInput(m) => m,
                    other => other.to_string(),
                };
                notes.push(format!("metrics not computed: {why}"));
                None
            }
        }
    } else {
        None
    };
    let metrics_ms = if opts.metrics {
        t.elapsed().as_secs_f64() * 1e3
    } else {
        0.0
    };
    crate::io::stagelog::record("metrics", metrics_ms);
    let isotherm = opts.isotherm.map(|iso| {
        let (wv, valid) = warp_values(&values.plane, &h_inv, w, hh);
        let (mask, valid_pixels) = isotherm_mask(&wv, &valid, &iso);
        let pixels = mask.iter().filter(|&&m| m != 0).count();
        paint(&mut image, &mask, opts.isotherm_color);
        let (lo, hi) = iso.bounds();
        IsothermReport {
            rule: iso.to_string(),
            lo,
            hi,
            unit: values.unit.to_string(),
            color: opts.isotherm_color.to_string(),
            pixels,
            valid_pixels,
            fraction_of_valid: if valid_pixels > 0 {
                pixels as f64 / valid_pixels as f64
            } else {
                0.0
            },
        }
    });
    let legend = if opts.legend {
        let iso = opts.isotherm.as_ref().map(|i| (i, opts.isotherm_color));
        let r = draw_legend(&mut image, &lut, &span, iso);
        if r.is_none() {
            notes.push(format!(
                "legend not drawn: a {w}x{hh} composite has no room"
            ));
        }
        r
    } else {
        None
    };
    fusion.notes = notes;
    Ok(Rendered {
        image,
        overlay,
        fusion,
        span,
        isotherm,
        legend,
        metrics,
        metrics_ms,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::gray::gray_of;
    use crate::cpu::resize::halve;
    use crate::rng::SplitMix64;

    /// The whole-frame form of `reduce_planes`: convert, halve each frame, halve the mask.
    fn reduce_reference(
        fused: &Rgb8,
        warped: &Gray8,
        valid: &[u8],
        rgb: &Rgb8,
        levels: usize,
    ) -> [Gray8; 4] {
        let (mut f, mut a, mut b) = (gray_of(fused), warped.clone(), gray_of(rgb));
        let mut m = Gray8::from_vec(warped.width, warped.height, valid.to_vec());
        for _ in 0..levels {
            f = halve(&f);
            a = halve(&a);
            b = halve(&b);
            let mut h = Gray8::new(m.width / 2, m.height / 2);
            for y in 0..h.height {
                for x in 0..h.width {
                    let all = [(0, 0), (1, 0), (0, 1), (1, 1)]
                        .iter()
                        .all(|&(dx, dy)| m.get(2 * x + dx, 2 * y + dy) != 0);
                    h.set(x, y, all as u8);
                }
            }
            m = h;
        }
        [f, a, b, m]
    }

    #[test]
    fn reduced_planes_equal_whole_frame_conversion_and_halving() {
        let mut r = SplitMix64::new(8);
        let mut bytes = |n: usize| (0..n).map(|_| r.next_u64() as u8).collect::<Vec<u8>>();
        for &(w, h, sw, sh) in &[(101, 67, 40, 31), (64, 48, 64, 48), (250, 37, 90, 70)] {
            let src = Gray8::from_vec(sw, sh, bytes(sw * sh));
            let fused = Rgb8::from_vec(w, h, bytes(3 * w * h));
            let rgb = Rgb8::from_vec(w, h, bytes(3 * w * h));
            // Partial overlap, rotated and scaled, so masks have ragged edges.
            let h_inv = [0.35f32, 0.08, -6.0, -0.05, 0.4, 3.5, 0.0002, -0.0001, 1.0];
            let (wd, valid) = warp_bilinear(&src, &h_inv, w, h);
            assert!(valid.iter().any(|&v| v != 0) && valid.contains(&0));
            for levels in 0..4 {
                let want = reduce_reference(&fused, &wd, &valid, &rgb, levels);
                let frame = reduce_planes(
                    &fused,
                    WarpedThermal::Frame(&wd, &valid),
                    &rgb,
                    None,
                    levels,
                );
                let gray = gray_of(&rgb);
                let warp = reduce_planes(
                    &fused,
                    WarpedThermal::Warp(&src, &h_inv),
                    &rgb,
                    Some(&gray),
                    levels,
                );
                assert_eq!(frame, want, "{w}x{h}, {levels} levels, frame given");
                assert_eq!(warp, want, "{w}x{h}, {levels} levels, warped by rows");
            }
            for max_side in [0, 64, 100] {
                let a = score(&fused, &wd, &valid, &rgb, max_side);
                let b = score_from(
                    &fused,
                    WarpedThermal::Warp(&src, &h_inv),
                    &rgb,
                    None,
                    max_side,
                );
                assert_eq!(a.ok(), b.ok(), "{w}x{h}, max side {max_side}");
            }
        }
    }

    #[test]
    fn mismatched_sizes_are_an_error() {
        let (g, v) = (Gray8::new(30, 20), vec![1u8; 600]);
        let rgb = Rgb8::new(30, 20);
        assert!(score(&Rgb8::new(31, 20), &g, &v, &rgb, 0).is_err());
        assert!(score(&rgb, &Gray8::new(30, 21), &v, &rgb, 0).is_err());
        assert!(score(&rgb, &g, &v[1..], &rgb, 0).is_err());
        assert!(score(&rgb, &g, &v, &rgb, 0).is_ok());
    }
}
