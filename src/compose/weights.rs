//! Mean intensities (formulas 17, 18), the offset gamma (2.9) and the weights alpha, beta (2.10).
//!
//! The statistics are taken over the valid (overlapping) pixels only, on the luma
//! ([`crate::cpu::gray::luma`]) of the palette colour C = `lut[warped]` and of the RGB pixel. They
//! are accumulated as exact integer sums ([`OverlaySums`]) so that a GPU reduction, which adds in
//! a different order, produces the same numbers to the bit; the conversion to means and standard
//! deviations happens once, on the host, in [`OverlaySums::stats`].
//!
//! Weight rules, as implemented by [`choose_weights`]:
//!
//! * β = 1 − α (the paper's α + β = 1; it prints "−α + β = 1").
//! * α, by default, equalises the contributed variance: α·σ_w = β·σ_2, hence
//!   α = σ_2 / (σ_w + σ_2), and α = 0.5 when both σ are 0. A user α in 0..=1 overrides it.
//! * γ and the offsets, by [`GammaMode`]:
//!   - `Balanced` (default): R = α·(C − m_w) + β·(I2 − m_2) + γ with γ = (m_w + m_2)/2, i.e. both
//!     images are centred on their own mean and the blend is placed at the common mean
//!     (offsets = the means).
//!   - `Paper`: the literal formula 16 with the γ of 2.9: R = α·C + β·I2 + γ, γ = (m_w + m_2)/2,
//!     offsets 0. This roughly doubles the brightness and saturates; kept for comparison.
//!   - `Value(g)`: R = α·C + β·I2 + g, offsets 0 (g = 0 is OpenCV's `addWeighted`).
//!
//! σ is the population standard deviation (divide by n), m the mean, both over valid pixels.

use crate::cpu::blend::BlendParams;
use crate::{Error, Result};
use std::fmt;
use std::str::FromStr;

pub use crate::cpu::stats::{overlay_stats, overlay_sums, OverlayStats, OverlaySums};

/// How γ and the offsets are chosen (METHOD 2.9); see the module documentation.
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub enum GammaMode {
    /// Centre both images on their means, place the blend at the common mean.
    #[default]
    Balanced,
    /// The literal formula 16 with γ = (m_w + m_2)/2 and no offsets (saturates).
    Paper,
    /// No offsets, γ = the given value.
    Value(f64),
}

impl FromStr for GammaMode {
    type Err = Error;

    /// "balanced", "paper" (ASCII case ignored) or a finite number.
    fn from_str(s: &str) -> Result<Self> {
        let t = s.trim();
        if t.eq_ignore_ascii_case("balanced") {
            return Ok(GammaMode::Balanced);
        }
        if t.eq_ignore_ascii_case("paper") {
            return Ok(GammaMode::Paper);
        }
        match t.parse::<f64>() {
            Ok(g) if g.is_finite() => Ok(GammaMode::Value(g)),
            _ => Err(Error::InvalidInput(format!(
                "invalid gamma {s:?}: expected \"balanced\", \"paper\" or a finite number"
            ))),
        }
    }
}

impl fmt::Display for GammaMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GammaMode::Balanced => f.write_str("balanced"),
            GammaMode::Paper => f.write_str("paper"),
            GammaMode::Value(g) => write!(f, "{g}"),
        }
    }
}

crate::named_enum! {
    /// How α was chosen (the report's `overlay.alpha_rule`); the modes other than `weighted`
    /// say what their α means.
    pub enum AlphaRule {
        /// Given by the user (`alpha`).
        Fixed = "fixed",
        /// α = σ_2 / (σ_w + σ_2).
        EqualVariance = "equal-variance",
        /// α = 0.5: a source is flat, equal variance would erase the other.
        EqualSplit = "equal-split (a source is flat)",
        /// The edges mode: α = 1, the colourised thermal frame plus the RGB detail.
        EdgesMode = "edges mode: colourised thermal plus strength x RGB detail",
        /// The saliency mode: α = the mean per-pixel thermal weight.
        SaliencyMode = "saliency mode: mean of the per-pixel thermal weights",
    }
}

/// The γ rule of a composite (the report's `overlay.gamma_mode`): the [`GammaMode`] of a
/// weighted overlay ("balanced", "paper", "value(G)"), "none" for the other modes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum GammaRule {
    Mode(GammaMode),
    None,
}

impl fmt::Display for GammaRule {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            GammaRule::None => f.write_str("none"),
            GammaRule::Mode(GammaMode::Value(g)) => write!(f, "value({g:?})"),
            GammaRule::Mode(m) => write!(f, "{m}"),
        }
    }
}

impl FromStr for GammaRule {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        if s == "none" {
            return Ok(GammaRule::None);
        }
        if let Some(g) = s.strip_prefix("value(").and_then(|r| r.strip_suffix(')')) {
            if let Ok(g) = g.parse::<f64>() {
                return Ok(GammaRule::Mode(GammaMode::Value(g)));
            }
        }
        match s {
            "balanced" => Ok(GammaRule::Mode(GammaMode::Balanced)),
            "paper" => Ok(GammaRule::Mode(GammaMode::Paper)),
            _ => Err(Error::InvalidInput(format!("unknown gamma mode {s:?}"))),
        }
    }
}

crate::serde_via_str!(GammaRule);

/// The chosen blend, in f64 for the report; [`OverlayWeights::blend_params`] gives the f32
/// parameters both backends use.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct OverlayWeights {
    pub alpha: f64,
    pub beta: f64,
    pub gamma: f64,
    /// Subtracted from the palette colour before weighting (m_w in `Balanced`, else 0).
    pub offset_w: f64,
    /// Subtracted from the RGB pixel before weighting (m_2 in `Balanced`, else 0).
    pub offset_rgb: f64,
    /// How α was chosen.
    pub alpha_rule: AlphaRule,
    /// "balanced", "paper" or "value".
    pub gamma_rule: &'static str,
}

impl OverlayWeights {
    pub fn blend_params(&self) -> BlendParams {
        BlendParams {
            alpha: self.alpha as f32,
            beta: self.beta as f32,
            offset_w: self.offset_w as f32,
            offset_2: self.offset_rgb as f32,
            gamma: self.gamma as f32,
        }
    }
}

/// Chooses α, β, γ and the offsets from the overlap statistics:
///
/// * β = 1 − α.
/// * α = `alpha` when given (must lie in 0..=1, rule "fixed"); otherwise equal contributed
///   variance, α·σ_w = β·σ_2 ⇒ α = σ_2 / (σ_w + σ_2), and 0.5 when both σ are 0
///   (rule "equal-variance").
/// * `Balanced`: offsets (m_w, m_2), γ = (m_w + m_2)/2, so R = α·(C − m_w) + β·(I2 − m_2) + γ.
/// * `Paper`: offsets 0, γ = (m_w + m_2)/2, so R = α·C + β·I2 + γ (formula 16 literally).
/// * `Value(g)`: offsets 0, γ = g, so R = α·C + β·I2 + g.
///
/// Errors: `InvalidInput` for a user α outside 0..=1 (or NaN) or a non-finite `Value(g)`;
/// `Processing` when there are no valid pixels, i.e. the warped thermal frame does not overlap
/// the RGB frame, so there is nothing to fuse.
pub fn choose_weights(
    stats: &OverlayStats,
    alpha: Option<f64>,
    gamma: GammaMode,
) -> Result<OverlayWeights> {
    if let Some(a) = alpha {
        if !(0.0..=1.0).contains(&a) {
            return Err(Error::InvalidInput(format!(
                "alpha must lie in 0..=1, got {a}"
            )));
        }
    }
    if let GammaMode::Value(g) = gamma {
        if !g.is_finite() {
            return Err(Error::InvalidInput(format!(
                "gamma must be finite, got {g}"
            )));
        }
    }
    if stats.valid_pixels == 0 {
        return Err(Error::Processing(
            "the warped thermal frame does not overlap the RGB frame (no valid pixels)".into(),
        ));
    }
    let (alpha, alpha_rule) = match alpha {
        Some(a) => (a, AlphaRule::Fixed),
        None => {
            // A flat image carries no detail to balance against: equal variance would hand it
            // all the weight (σ = 0 on one side gives α = 0 or 1) and erase the other image.
            if stats.std_warped > 0.0 && stats.std_rgb > 0.0 {
                (
                    stats.std_rgb / (stats.std_warped + stats.std_rgb),
                    AlphaRule::EqualVariance,
                )
            } else {
                (0.5, AlphaRule::EqualSplit)
            }
        }
    };
    let common = (stats.mean_warped + stats.mean_rgb) / 2.0;
    let (gamma, offset_w, offset_rgb, gamma_rule) = match gamma {
        GammaMode::Balanced => (common, stats.mean_warped, stats.mean_rgb, "balanced"),
        GammaMode::Paper => (common, 0.0, 0.0, "paper"),
        GammaMode::Value(g) => (g, 0.0, 0.0, "value"),
    };
    Ok(OverlayWeights {
        alpha,
        beta: 1.0 - alpha,
        gamma,
        offset_w,
        offset_rgb,
        alpha_rule,
        gamma_rule,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compose::Palette;
    use crate::cpu::gray::luma;
    use crate::image::{Gray8, Rgb8};

    fn stats(mw: f64, m2: f64, sw: f64, s2: f64) -> OverlayStats {
        OverlayStats {
            valid_pixels: 10,
            mean_warped: mw,
            mean_rgb: m2,
            std_warped: sw,
            std_rgb: s2,
        }
    }

    #[test]
    fn stats_over_valid_pixels_only() {
        // Gray palette, so luma(C) is the warped value itself.
        let lut = Palette::Gray.lut();
        let warped = Gray8::from_vec(2, 2, vec![10, 30, 200, 77]);
        let valid = [1, 1, 0, 0];
        // luma(100,100,100) = 100, luma(255,0,0) = 77; the invalid pixels must not count.
        let rgb = Rgb8::from_vec(2, 2, vec![100, 100, 100, 255, 0, 0, 9, 9, 9, 9, 9, 9]);
        let sums = overlay_sums(&warped, &valid, &rgb, &lut);
        assert_eq!(
            sums,
            OverlaySums {
                count: 2,
                sum_warped: 40,
                sum_sq_warped: 100 + 900,
                sum_rgb: 177,
                sum_sq_rgb: 10000 + 5929,
            }
        );
        let s = sums.stats();
        assert_eq!(s.valid_pixels, 2);
        assert_eq!(s.mean_warped, 20.0);
        assert_eq!(s.std_warped, 10.0);
        assert_eq!(s.mean_rgb, 88.5);
        assert_eq!(s.std_rgb, 11.5);
    }

    #[test]
    fn stats_use_the_palette_luma() {
        let lut = Palette::BlackHot.lut();
        let warped = Gray8::from_vec(1, 1, vec![0]);
        let rgb = Rgb8::from_vec(1, 1, vec![0, 0, 0]);
        let s = overlay_stats(&warped, &[1], &rgb, &lut);
        assert_eq!((s.mean_warped, s.std_warped), (255.0, 0.0));
    }

    #[test]
    fn constant_images_have_exactly_zero_spread() {
        let lut = Palette::Iron.lut();
        let warped = Gray8::from_vec(7, 3, vec![123; 21]);
        let rgb = Rgb8::from_vec(7, 3, vec![201; 63]);
        let s = overlay_stats(&warped, &[1; 21], &rgb, &lut);
        assert_eq!((s.std_warped, s.std_rgb), (0.0, 0.0));
        assert_eq!(s.mean_rgb, 201.0);
        let w = choose_weights(&s, None, GammaMode::Balanced).ok();
        assert_eq!(w.map(|w| (w.alpha, w.beta)), Some((0.5, 0.5)));
    }

    #[test]
    fn equal_variance_alpha() {
        // σ_w = 30, σ_2 = 10: α = 10/40 = 0.25, β = 0.75, and α·σ_w = β·σ_2 = 7.5.
        let w = choose_weights(&stats(100.0, 60.0, 30.0, 10.0), None, GammaMode::Balanced).unwrap();
        assert_eq!((w.alpha, w.beta), (0.25, 0.75));
        assert_eq!(w.alpha * 30.0, w.beta * 10.0);
        assert_eq!(w.alpha_rule, AlphaRule::EqualVariance);
        assert_eq!((w.gamma, w.offset_w, w.offset_rgb), (80.0, 100.0, 60.0));
        assert_eq!(w.gamma_rule, "balanced");
    }

    #[test]
    fn user_alpha_and_gamma_modes() {
        let s = stats(100.0, 60.0, 30.0, 10.0);
        let w = choose_weights(&s, Some(0.7), GammaMode::Paper).unwrap();
        assert_eq!(w.alpha, 0.7);
        assert!((w.beta - 0.3).abs() < 1e-15);
        assert_eq!(w.alpha_rule, AlphaRule::Fixed);
        assert_eq!((w.gamma, w.offset_w, w.offset_rgb), (80.0, 0.0, 0.0));
        let w = choose_weights(&s, Some(1.0), GammaMode::Value(0.0)).unwrap();
        assert_eq!((w.alpha, w.beta, w.gamma, w.offset_w), (1.0, 0.0, 0.0, 0.0));
        let p = w.blend_params();
        assert_eq!((p.alpha, p.beta, p.gamma, p.offset_2), (1.0, 0.0, 0.0, 0.0));
    }

    #[test]
    fn balanced_blend_lands_on_the_common_mean() {
        // A mid-gray pixel of each image at its own mean blends to exactly γ.
        let s = stats(100.0, 60.0, 30.0, 10.0);
        let p = choose_weights(&s, None, GammaMode::Balanced)
            .unwrap()
            .blend_params();
        let lut = Palette::Gray.lut();
        let out = crate::cpu::blend::blend(
            &Gray8::from_vec(1, 1, vec![100]),
            &[1],
            &Rgb8::from_vec(1, 1, vec![60; 3]),
            &lut,
            &p,
        );
        assert_eq!(out.get(0, 0), [80; 3]);
    }

    #[test]
    fn errors() {
        let s = stats(1.0, 2.0, 3.0, 4.0);
        for a in [-0.1, 1.5, f64::NAN] {
            assert!(matches!(
                choose_weights(&s, Some(a), GammaMode::Balanced),
                Err(Error::InvalidInput(_))
            ));
        }
        assert!(matches!(
            choose_weights(&s, None, GammaMode::Value(f64::INFINITY)),
            Err(Error::InvalidInput(_))
        ));
        let empty = OverlaySums::default().stats();
        assert!(matches!(
            choose_weights(&empty, None, GammaMode::Balanced),
            Err(Error::Processing(_))
        ));
    }

    #[test]
    fn gamma_mode_parsing() {
        assert_eq!(
            "balanced".parse::<GammaMode>().ok(),
            Some(GammaMode::Balanced)
        );
        assert_eq!("Paper".parse::<GammaMode>().ok(), Some(GammaMode::Paper));
        assert_eq!(
            "-12.5".parse::<GammaMode>().ok(),
            Some(GammaMode::Value(-12.5))
        );
        assert_eq!("0".parse::<GammaMode>().ok(), Some(GammaMode::Value(0.0)));
        for bad in ["", "nan", "inf", "loud"] {
            assert!(bad.parse::<GammaMode>().is_err(), "{bad}");
        }
        assert_eq!(GammaMode::Value(3.5).to_string(), "3.5");
    }

    #[test]
    fn parallel_sums_are_exact() {
        let (w, h) = (333, 217);
        let warped = Gray8::from_vec(w, h, (0..w * h).map(|i| (i * 7 % 256) as u8).collect());
        let valid: Vec<u8> = (0..w * h).map(|i| (i % 5 != 0) as u8).collect();
        let rgb = Rgb8::from_vec(w, h, (0..w * h * 3).map(|i| (i * 13 % 256) as u8).collect());
        let lut = Palette::Iron.lut();
        let mut serial = OverlaySums::default();
        for i in 0..w * h {
            if valid[i] == 0 {
                continue;
            }
            let c = lut[warped.data[i] as usize];
            let a = luma(c[0], c[1], c[2]) as u64;
            let p = &rgb.data[i * 3..i * 3 + 3];
            let b = luma(p[0], p[1], p[2]) as u64;
            serial = serial.add(OverlaySums {
                count: 1,
                sum_warped: a,
                sum_sq_warped: a * a,
                sum_rgb: b,
                sum_sq_rgb: b * b,
            });
        }
        assert_eq!(overlay_sums(&warped, &valid, &rgb, &lut), serial);
    }
}
