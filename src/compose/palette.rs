//! Thermal palettes as 256-entry lookup tables, generated from documented control points.

#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Palette {
    Iron,
    WhiteHot,
    BlackHot,
    Rainbow,
    Gray,
}
