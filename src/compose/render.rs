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
use crate::cpu::gray::gray_of;
use crate::cpu::resize::halve;
use crate::cpu::warp::{warp_bilinear, warp_values};
use crate::geometry::Homography;
use crate::image::{Gray8, Rgb8};
use crate::metrics::FusionMetrics;
use crate::pipeline::{inverse_f32, ComposeOptions, Pipeline};
use crate::report::OverlayReport;
use crate::{Error, Result};
use std::time::Instant;

/// How the composite was made, beyond the overlay weights (the report's `fusion` block).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FusionReport {
    pub mode: String,
    /// Which warp produced the colourised thermal frame: "backend" or "cpu".
    pub warp: String,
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
    let (mut f, mut a, mut b) = (gray_of(fused), warped.clone(), gray_of(rgb));
    let mut m = Gray8::from_vec(warped.width, warped.height, valid.to_vec());
    while max_side > 0 && f.width.max(f.height) > max_side && f.width.min(f.height) >= 22 {
        f = halve(&f);
        a = halve(&a);
        b = halve(&b);
        m = halve_mask(&m);
    }
    let values = crate::metrics::fusion_metrics_masked(&f, &a, &b, Some(&m))?;
    Ok(MetricsReport {
        values,
        pixels: m.data.iter().filter(|&&v| v != 0).count(),
        size: [f.width, f.height],
    })
}

fn halve_mask(m: &Gray8) -> Gray8 {
    let (w, h) = (m.width / 2, m.height / 2);
    let mut out = Gray8::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let all = [(0, 0), (1, 0), (0, 1), (1, 1)]
                .iter()
                .all(|&(dx, dy)| m.get(2 * x + dx, 2 * y + dy) != 0);
            out.set(x, y, all as u8);
        }
    }
    out
}

/// Checks what the command line cannot: option combinations and ranges.
pub fn validate(opts: &ComposeOptions) -> Result<()> {
    if let Some(a) = opts.alpha {
        if !(0.0..=1.0).contains(&a) {
            return Err(Error::InvalidInput(format!(
                "--alpha {a} must be within 0..=1"
            )));
        }
        if opts.mode != FusionMode::Weighted {
            return Err(Error::InvalidInput(format!(
                "--alpha applies to --mode weighted only (the mode is {})",
                opts.mode
            )));
        }
    }
    if !(opts.edge_strength.is_finite() && (0.0..=16.0).contains(&opts.edge_strength)) {
        return Err(Error::InvalidInput(format!(
            "--edge-strength {} must be a number within 0..=16",
            opts.edge_strength
        )));
    }
    Ok(())
}

/// Composes `values` (the thermal frame) onto `rgb` with `h` (thermal px → RGB px).
pub fn render(
    pipeline: &Pipeline,
    values: &ThermalValues,
    rgb: &Rgb8,
    h: &Homography,
    opts: &ComposeOptions,
) -> Result<Rendered> {
    validate(opts)?;
    let span = span::resolve(&opts.span, values)?;
    let display = span::render(values, &span);
    let h_inv = inverse_f32(h)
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
        mode: opts.mode.to_string(),
        warp: "cpu".into(),
        edge_strength: None,
        detail_radius_px: None,
        saliency_radius_px: None,
        mean_thermal_weight: None,
        notes: Vec::new(),
    };
    // The CPU warp of the display frame, when a step needs it.
    let mut warped: Option<(Gray8, Vec<u8>)> = None;
    let (mut image, overlay) = match opts.mode {
        FusionMode::Weighted => {
            let (c, overlay) = pipeline.compose(&display, rgb, h, opts)?;
            fusion.warp = "backend".into();
            (c.image, overlay)
        }
        FusionMode::Edges | FusionMode::Saliency => {
            let (wd, valid) = warp_bilinear(&display, &h_inv, w, hh);
            let stats = super::overlay_stats(&wd, &valid, rgb, &lut);
            let (img, alpha, rule) = if opts.mode == FusionMode::Edges {
                fusion.edge_strength = Some(opts.edge_strength);
                fusion.detail_radius_px = Some(modes::detail_radius(w, hh));
                let img = modes::fuse_edges(&wd, &valid, rgb, &lut, opts.edge_strength as f32);
                (
                    img,
                    1.0,
                    "edges mode: colourised thermal plus strength x RGB detail",
                )
            } else {
                fusion.saliency_radius_px = Some(modes::saliency_radius(w, hh));
                let (img, mean_wt) = modes::fuse_saliency(&wd, &valid, rgb, &lut);
                fusion.mean_thermal_weight = Some(mean_wt);
                (
                    img,
                    mean_wt,
                    "saliency mode: mean of the per-pixel thermal weights",
                )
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
                gamma_mode: "none".into(),
                alpha_rule: rule.into(),
                palette: opts.palette.to_string(),
            };
            warped = Some((wd, valid));
            (img, overlay)
        }
    };
    let t = Instant::now();
    let metrics = if opts.metrics {
        let (wd, valid) = warped.get_or_insert_with(|| warp_bilinear(&display, &h_inv, w, hh));
        match score(&image, wd, valid, rgb, opts.metrics_max_side) {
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
