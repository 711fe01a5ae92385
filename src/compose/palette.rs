//! Thermal palettes as 256-entry lookup tables, generated from documented control points.
//!
//! Each palette is a list of control points `(index, [r, g, b])` with strictly increasing indices
//! from 0 to 255. Between two neighbouring points `(i0, c0)` and `(i1, c1)` every channel is
//! interpolated linearly in integers:
//!
//! ```text
//! c(i) = c0 + round((c1 - c0) * (i - i0) / (i1 - i0))      rounding half away from zero
//! ```
//!
//! so the tables are exact, identical on every platform, and can be uploaded to the GPU as they
//! are. Index 0 is the coldest value of the stretched thermal frame, 255 the hottest.

use std::str::FromStr;

crate::named_enum! {
    /// A thermal colour map, named the same in the CLI, the report and messages.
    pub enum Palette {
        /// "Ironbow": black, deep blue-violet, magenta, red, orange, yellow, white.
        Iron = "iron",
        /// Hot is white: the plain gray ramp, named the way thermal cameras name it.
        WhiteHot = "white-hot",
        /// Hot is black: the inverted gray ramp.
        BlackHot = "black-hot",
        /// Blue, cyan, green, yellow, red in equal steps.
        Rainbow = "rainbow",
        /// The plain gray ramp (same table as `WhiteHot`).
        Gray = "gray",
        /// Cold end in navy and sky blues, hot end in gold to near white: cold detail stands out.
        Arctic = "arctic",
        /// Black, dark teal, crimson, orange, pale yellow: a darker, higher-contrast cousin of iron.
        Lava = "lava",
    }
}

type Points = &'static [(u8, [u8; 3])];

const GRAY: Points = &[(0, [0, 0, 0]), (255, [255, 255, 255])];
const BLACK_HOT: Points = &[(0, [255, 255, 255]), (255, [0, 0, 0])];
const IRON: Points = &[
    (0, [0, 0, 0]),
    (40, [30, 0, 110]),
    (90, [140, 0, 150]),
    (140, [215, 30, 30]),
    (180, [250, 110, 0]),
    (220, [255, 200, 20]),
    (255, [255, 255, 255]),
];
const RAINBOW: Points = &[
    (0, [0, 0, 255]),
    (64, [0, 255, 255]),
    (128, [0, 255, 0]),
    (192, [255, 255, 0]),
    (255, [255, 0, 0]),
];
const ARCTIC: Points = &[
    (0, [0, 0, 32]),
    (96, [20, 70, 200]),
    (160, [120, 190, 240]),
    (200, [250, 180, 60]),
    (255, [255, 250, 220]),
];
const LAVA: Points = &[
    (0, [0, 0, 0]),
    (60, [0, 50, 70]),
    (120, [160, 20, 30]),
    (180, [240, 100, 10]),
    (225, [255, 200, 60]),
    (255, [255, 255, 200]),
];

impl Palette {
    /// Every palette, in the order the CLI help lists them.
    pub fn all() -> &'static [Palette] {
        Palette::ALL
    }

    fn points(self) -> Points {
        match self {
            Palette::Iron => IRON,
            Palette::WhiteHot | Palette::Gray => GRAY,
            Palette::BlackHot => BLACK_HOT,
            Palette::Rainbow => RAINBOW,
            Palette::Arctic => ARCTIC,
            Palette::Lava => LAVA,
        }
    }

    /// The 256-entry table: `lut()[v]` is the colour of thermal value `v`.
    pub fn lut(self) -> [[u8; 3]; 256] {
        let pts = self.points();
        let mut lut = [[0u8; 3]; 256];
        for seg in pts.windows(2) {
            let (i0, c0) = (seg[0].0 as i32, seg[0].1);
            let (i1, c1) = (seg[1].0 as i32, seg[1].1);
            let span = i1 - i0;
            for i in i0..=i1 {
                let t = i - i0;
                for ch in 0..3 {
                    let a = c0[ch] as i32;
                    let d = c1[ch] as i32 - a;
                    lut[i as usize][ch] = (a + div_round(d * t, span)) as u8;
                }
            }
        }
        lut
    }
}

/// `n / d` rounded half away from zero, for `d > 0`.
fn div_round(n: i32, d: i32) -> i32 {
    if n >= 0 {
        (n + d / 2) / d
    } else {
        -((-n + d / 2) / d)
    }
}

impl FromStr for Palette {
    type Err = crate::Error;

    /// Accepts the names of [`Palette::name`], ignoring ASCII case and surrounding spaces.
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Palette::from_name_loose(s).ok_or_else(|| {
            crate::Error::InvalidInput(format!(
                "unknown palette {:?}; valid palettes: {}",
                s.trim(),
                Palette::names_joined(", ")
            ))
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::cpu::gray::luma;

    #[test]
    fn control_points_are_well_formed_and_hit_exactly() {
        for &p in Palette::all() {
            let pts = p.points();
            assert_eq!(pts.first().map(|q| q.0), Some(0), "{p}");
            assert_eq!(pts.last().map(|q| q.0), Some(255), "{p}");
            assert!(pts.windows(2).all(|w| w[0].0 < w[1].0), "{p}");
            let lut = p.lut();
            for &(i, c) in pts {
                assert_eq!(lut[i as usize], c, "{p} at {i}");
            }
        }
    }

    #[test]
    fn gray_ramps() {
        let g = Palette::Gray.lut();
        let bh = Palette::BlackHot.lut();
        for i in 0..256 {
            assert_eq!(g[i], [i as u8; 3]);
            assert_eq!(bh[i], [255 - i as u8; 3]);
        }
        assert_eq!(Palette::WhiteHot.lut(), g);
    }

    #[test]
    fn interpolation_rounds_half_away_from_zero() {
        // Iron, first segment 0..40, red 0 -> 30: index 1 gives 0.75 -> 1, index 2 gives 1.5 -> 2.
        let l = Palette::Iron.lut();
        assert_eq!(l[1][0], 1);
        assert_eq!(l[2][0], 2);
        // Rainbow, 192..255, green 255 -> 0 over 63 steps: index 193 gives 255 - 4.05 -> 251.
        assert_eq!(Palette::Rainbow.lut()[193], [255, 251, 0]);
        assert_eq!(div_round(-3, 2), -2);
        assert_eq!(div_round(3, 2), 2);
        assert_eq!(div_round(-1, 3), 0);
    }

    #[test]
    fn brightness_palettes_get_brighter() {
        // Iron, lava, gray: luma never drops by more than the one level that per-channel rounding
        // can cost, and rises overall from black to (near) white.
        for p in [Palette::Iron, Palette::Lava, Palette::Gray] {
            let l: Vec<i32> = p
                .lut()
                .iter()
                .map(|c| luma(c[0], c[1], c[2]) as i32)
                .collect();
            assert!(l.windows(2).all(|w| w[1] >= w[0] - 1), "{p}: {l:?}");
            assert!(l[255] - l[0] > 240, "{p}");
        }
    }

    #[test]
    fn names_round_trip() {
        for &p in Palette::all() {
            assert_eq!(p.to_string().parse::<Palette>().ok(), Some(p));
            assert_eq!(serde_json::to_string(&p).unwrap(), format!("\"{p}\""));
        }
        assert_eq!(
            " White-Hot ".parse::<Palette>().ok(),
            Some(Palette::WhiteHot)
        );
        let msg = "jet".parse::<Palette>().unwrap_err().to_string();
        for &p in Palette::all() {
            assert!(msg.contains(p.name()), "{msg}");
        }
        assert!(msg.contains("jet"));
    }
}
