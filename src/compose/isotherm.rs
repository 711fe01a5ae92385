//! Isotherms: the pixels of the composite whose temperature lies above, below or between given
//! values, painted in one colour — the hot spots an inspector looks for.
//!
//! The test runs on the thermal values warped into the RGB frame with the registration's H
//! ([`crate::cpu::warp::warp_values`]), so it marks exactly the pixels where the composite shows
//! thermal colour. Bounds are inclusive (`above:45` is v ≥ 45). Values are in the unit of the
//! frame's [`crate::compose::span::ThermalValues`]: °C for radiometric files; for frames without
//! temperatures they are raw counts (16-bit frames) or gray levels 0–255 (8-bit frames), and the
//! report says which. Pixels outside the thermal field or without a finite value are never in
//! the isotherm and are left out of the valid area.
use crate::image::{Plane, Rgb8};
use crate::{Error, Result};
use std::fmt;
use std::str::FromStr;

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Isotherm {
    /// v ≥ t.
    Above(f64),
    /// v ≤ t.
    Below(f64),
    /// lo ≤ v ≤ hi, lo < hi.
    Between(f64, f64),
}

const FORMS: &str =
    "expected T or above:T (v >= T), below:T (v <= T), or LO:HI (LO <= v <= HI), e.g. 45, below:5, 40:60";

impl FromStr for Isotherm {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let bad = |why: &str| Error::InvalidInput(format!("invalid isotherm {s:?}: {why}"));
        let num = |x: &str| match x.trim().parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(v),
            _ => Err(bad(FORMS)),
        };
        let t = s.trim();
        let lower = t.to_ascii_lowercase();
        if let Some(v) = lower.strip_prefix("above:") {
            return Ok(Isotherm::Above(num(v)?));
        }
        if let Some(v) = lower.strip_prefix("below:") {
            return Ok(Isotherm::Below(num(v)?));
        }
        let body = lower.strip_prefix("between:").unwrap_or(&lower);
        // A leading '-' is a sign, not a separator: split at the first ':' only.
        match body.split_once(':') {
            Some((a, b)) => {
                let (a, b) = (num(a)?, num(b)?);
                if a >= b {
                    return Err(bad("LO must be below HI"));
                }
                Ok(Isotherm::Between(a, b))
            }
            None => Ok(Isotherm::Above(num(body)?)),
        }
    }
}

impl fmt::Display for Isotherm {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            Isotherm::Above(t) => write!(f, "above:{t}"),
            Isotherm::Below(t) => write!(f, "below:{t}"),
            Isotherm::Between(a, b) => write!(f, "{a}:{b}"),
        }
    }
}

impl serde::Serialize for Isotherm {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

impl Isotherm {
    #[inline]
    pub fn contains(&self, v: f64) -> bool {
        match *self {
            Isotherm::Above(t) => v >= t,
            Isotherm::Below(t) => v <= t,
            Isotherm::Between(a, b) => v >= a && v <= b,
        }
    }

    /// (lower bound, upper bound); None where open.
    pub fn bounds(&self) -> (Option<f64>, Option<f64>) {
        match *self {
            Isotherm::Above(t) => (Some(t), None),
            Isotherm::Below(t) => (None, Some(t)),
            Isotherm::Between(a, b) => (Some(a), Some(b)),
        }
    }
}

/// An sRGB colour given as `#RRGGBB`, `RRGGBB` or a name (green, lime, cyan, magenta, red,
/// blue, yellow, white, black).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Color(pub [u8; 3]);

impl Default for Color {
    /// Lime green: absent from every built-in palette but rainbow, so it reads as "marked".
    fn default() -> Self {
        Color([0, 255, 0])
    }
}

impl FromStr for Color {
    type Err = Error;

    fn from_str(s: &str) -> Result<Self> {
        let t = s.trim().to_ascii_lowercase();
        let named = match t.as_str() {
            "green" | "lime" => Some([0, 255, 0]),
            "cyan" => Some([0, 255, 255]),
            "magenta" => Some([255, 0, 255]),
            "red" => Some([255, 0, 0]),
            "blue" => Some([0, 0, 255]),
            "yellow" => Some([255, 255, 0]),
            "white" => Some([255, 255, 255]),
            "black" => Some([0, 0, 0]),
            _ => None,
        };
        if let Some(c) = named {
            return Ok(Color(c));
        }
        let hex = t.strip_prefix('#').unwrap_or(&t);
        if hex.len() == 6 && hex.bytes().all(|b| b.is_ascii_hexdigit()) {
            let b = |i: usize| u8::from_str_radix(&hex[i..i + 2], 16).unwrap_or(0);
            return Ok(Color([b(0), b(2), b(4)]));
        }
        Err(Error::InvalidInput(format!(
            "invalid colour {s:?}: expected #RRGGBB or one of green, cyan, magenta, red, blue, \
             yellow, white, black"
        )))
    }
}

impl fmt::Display for Color {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let [r, g, b] = self.0;
        write!(f, "#{r:02x}{g:02x}{b:02x}")
    }
}

impl serde::Serialize for Color {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.serialize_str(&self.to_string())
    }
}

/// The isotherm of one composite, for the report.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct IsothermReport {
    /// `--isotherm` normalised: "above:45", "below:5", "40:60".
    pub rule: String,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub lo: Option<f64>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub hi: Option<f64>,
    /// "celsius", "counts" or "gray": the unit of `lo` and `hi`.
    pub unit: String,
    pub color: String,
    /// Composite pixels in the isotherm.
    pub pixels: usize,
    /// Composite pixels with a finite warped thermal value (the valid area).
    pub valid_pixels: usize,
    /// pixels / valid_pixels (0 when nothing is valid).
    pub fraction_of_valid: f64,
}

/// Mask (1 = in the isotherm) over the warped values; `valid` is the warp's mask.
pub fn isotherm_mask(warped: &Plane<f32>, valid: &[u8], iso: &Isotherm) -> (Vec<u8>, usize) {
    let mut n_valid = 0;
    let mask = warped
        .data
        .iter()
        .zip(valid)
        .map(|(&v, &m)| {
            let ok = m != 0 && v.is_finite();
            n_valid += ok as usize;
            (ok && iso.contains(v as f64)) as u8
        })
        .collect();
    (mask, n_valid)
}

/// Paints the masked pixels of `img` in `color`.
pub fn paint(img: &mut Rgb8, mask: &[u8], color: Color) {
    for (px, &m) in img.data.chunks_exact_mut(3).zip(mask) {
        if m != 0 {
            px.copy_from_slice(&color.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 4×3 hand-made temperature map (°C), one NaN, and a warp mask with one invalid pixel.
    fn map() -> (Plane<f32>, Vec<u8>) {
        #[rustfmt::skip]
        let t = vec![
            10.0, 20.0, 30.0, 40.0,
            45.0, 50.0, 60.0, 70.0,
            f32::NAN, 5.0, 4.9, 100.0,
        ];
        let mut valid = vec![1u8; 12];
        valid[11] = 0; // 100 °C, but outside the thermal field
        (Plane::from_vec(4, 3, t), valid)
    }

    #[test]
    fn above_below_between_on_a_hand_made_map() {
        let (t, valid) = map();
        let (m, n) = isotherm_mask(&t, &valid, &"45".parse().unwrap());
        assert_eq!(n, 10, "NaN and out-of-field pixels are not valid");
        assert_eq!(m, vec![0, 0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0]);
        let (m, _) = isotherm_mask(&t, &valid, &"below:5".parse().unwrap());
        assert_eq!(m, vec![0, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 0]);
        let (m, _) = isotherm_mask(&t, &valid, &"40:60".parse().unwrap());
        assert_eq!(m, vec![0, 0, 0, 1, 1, 1, 1, 0, 0, 0, 0, 0]);
        let (m, _) = isotherm_mask(&t, &valid, &"between:-20:15".parse().unwrap());
        assert_eq!(m, vec![1, 0, 0, 0, 0, 0, 0, 0, 0, 1, 1, 0]);
    }

    #[test]
    fn parse_forms_and_errors() {
        assert_eq!("45".parse::<Isotherm>().unwrap(), Isotherm::Above(45.0));
        assert_eq!(
            "ABOVE:-3.5".parse::<Isotherm>().unwrap(),
            Isotherm::Above(-3.5)
        );
        assert_eq!(
            "-10:0".parse::<Isotherm>().unwrap(),
            Isotherm::Between(-10.0, 0.0)
        );
        for bad in [
            "abc", "60:40", "5:5", "above:", "below:x", "1:2:3", "", "inf",
        ] {
            let e = bad.parse::<Isotherm>().unwrap_err().to_string();
            assert!(e.contains("invalid isotherm"), "{bad}: {e}");
        }
        for s in ["above:45", "below:5", "40:60"] {
            assert_eq!(s.parse::<Isotherm>().unwrap().to_string(), s);
        }
    }

    #[test]
    fn colours_parse_and_paint() {
        assert_eq!("#FF8000".parse::<Color>().unwrap(), Color([255, 128, 0]));
        assert_eq!("00ff00".parse::<Color>().unwrap(), Color::default());
        assert_eq!("Magenta".parse::<Color>().unwrap(), Color([255, 0, 255]));
        assert!("#12345".parse::<Color>().is_err());
        assert!("purple-ish".parse::<Color>().is_err());
        assert_eq!(Color([1, 2, 255]).to_string(), "#0102ff");
        let mut img = Rgb8::from_vec(2, 1, vec![9; 6]);
        paint(&mut img, &[0, 1], Color([1, 2, 3]));
        assert_eq!(img.data, vec![9, 9, 9, 1, 2, 3]);
    }
}
