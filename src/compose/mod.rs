//! Overlay composition: palettes, the alpha/beta/gamma weights of METHOD 2.7–2.10.

pub mod palette;
pub mod weights;

pub use palette::Palette;
pub use weights::{
    choose_weights, overlay_stats, overlay_sums, GammaMode, OverlayStats, OverlaySums,
    OverlayWeights,
};
