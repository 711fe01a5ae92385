//! Palette lookup and weighted blend (formula 16 with the offsets of 2.9).
use crate::image::{Gray8, Rgb8};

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
pub fn blend(
    warped: &Gray8,
    valid: &[u8],
    rgb: &Rgb8,
    lut: &[[u8; 3]; 256],
    p: &BlendParams,
) -> Rgb8 {
    unimplemented!()
}
