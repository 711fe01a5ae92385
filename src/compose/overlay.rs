//! The weighted overlay of METHOD 2.7–2.10 on a backend: warp with `h_inv`, colour with the
//! palette, weights chosen from the overlap statistics ([`super::choose_weights`]), blend; and
//! the report of what was chosen (the report's `overlay` block).
use super::weights::{AlphaRule, GammaRule};
use super::{choose_weights, ComposeOptions, OverlayStats, OverlayWeights, Palette};
use crate::backend::{Backend, Composite};
use crate::image::{Gray8, Rgb8};
use crate::Result;

#[derive(Clone, Debug, serde::Serialize, serde::Deserialize, PartialEq)]
pub struct OverlayReport {
    pub alpha: f64,
    pub beta: f64,
    pub gamma: f64,
    pub mean_warped: f64,
    pub mean_rgb: f64,
    pub std_warped: f64,
    pub std_rgb: f64,
    pub valid_fraction: f64,
    pub gamma_mode: GammaRule,
    pub alpha_rule: AlphaRule,
    pub palette: Palette,
}

/// The weighted composite of `thermal` warped into `rgb` by `h_inv` (RGB px -> thermal px, the
/// warp's f32 form) and coloured by `lut`, with the weights `opts` asks for, and its report.
pub fn weighted(
    backend: &dyn Backend,
    thermal: &Gray8,
    rgb: &Rgb8,
    h_inv: &[f32; 9],
    lut: &[[u8; 3]; 256],
    opts: &ComposeOptions,
) -> Result<(Composite, OverlayReport)> {
    let frame = crate::backend::DeviceFrame::host(rgb);
    weighted_on(backend, thermal, &frame, h_inv, lut, opts)
}

/// [`weighted`] onto a frame the backend already holds ([`Backend::upload_frame`]).
pub fn weighted_on(
    backend: &dyn Backend,
    thermal: &Gray8,
    frame: &crate::backend::DeviceFrame,
    h_inv: &[f32; 9],
    lut: &[[u8; 3]; 256],
    opts: &ComposeOptions,
) -> Result<(Composite, OverlayReport)> {
    let rgb = frame.rgb();
    // The backend asks for the weights once its statistics are in; keep them for the report.
    let chosen: std::cell::Cell<Option<OverlayWeights>> = std::cell::Cell::new(None);
    let weights = |s: &OverlayStats| {
        let w = choose_weights(s, opts.alpha, opts.gamma)?;
        let p = w.blend_params();
        chosen.set(Some(w));
        Ok(p)
    };
    let c = backend.compose_frame(thermal, frame, h_inv, lut, &weights)?;
    let w = match chosen.into_inner() {
        Some(w) => w,
        None => choose_weights(&c.stats, opts.alpha, opts.gamma)?,
    };
    let rep = OverlayReport {
        alpha: w.alpha,
        beta: w.beta,
        gamma: w.gamma,
        mean_warped: c.stats.mean_warped,
        mean_rgb: c.stats.mean_rgb,
        std_warped: c.stats.std_warped,
        std_rgb: c.stats.std_rgb,
        valid_fraction: c.stats.valid_pixels as f64 / (rgb.width * rgb.height).max(1) as f64,
        gamma_mode: GammaRule::Mode(opts.gamma),
        alpha_rule: w.alpha_rule,
        palette: opts.palette,
    };
    Ok((c, rep))
}
