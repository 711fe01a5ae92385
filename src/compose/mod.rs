//! Composition of the registered pair: palettes, the alpha/beta/gamma weights of METHOD
//! 2.7–2.10, the span, the fusion modes, isotherms and the legend.

pub mod font;
pub mod isotherm;
pub mod legend;
pub mod modes;
pub mod options;
pub mod overlay;
pub mod palette;
pub mod render;
pub mod span;
pub mod weights;

pub use isotherm::{Color, Isotherm};
pub use modes::FusionMode;
pub use options::ComposeOptions;
pub use overlay::OverlayReport;
pub use palette::Palette;
pub use span::{Span, ThermalValues, ValueUnit};
pub use weights::{
    choose_weights, overlay_stats, overlay_sums, AlphaRule, GammaMode, GammaRule, OverlayStats,
    OverlaySums, OverlayWeights,
};
