//! Scale handling: a working resolution, then a pyramid with a constant scale factor, so the circle
//! test runs at comparable scales on a 640×512 thermal frame and a 4000×3000 RGB frame.
use crate::cpu::resize::{halve, resize_bilinear};
use crate::image::Gray8;

/// Affine map from a level's pixel coordinates to the original image's: `orig = s * level + o`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LevelMap {
    pub sx: f64,
    pub ox: f64,
    pub sy: f64,
    pub oy: f64,
}

impl LevelMap {
    pub const IDENTITY: LevelMap = LevelMap {
        sx: 1.0,
        ox: 0.0,
        sy: 1.0,
        oy: 0.0,
    };

    pub fn to_original(&self, x: f64, y: f64) -> (f64, f64) {
        (self.sx * x + self.ox, self.sy * y + self.oy)
    }

    /// This map followed by `inner` (inner maps a finer image's coordinates to this level's input).
    fn then_resample(&self, src: (usize, usize), dst: (usize, usize)) -> LevelMap {
        let kx = src.0 as f64 / dst.0 as f64;
        let ky = src.1 as f64 / dst.1 as f64;
        LevelMap {
            sx: self.sx * kx,
            ox: self.sx * (0.5 * kx - 0.5) + self.ox,
            sy: self.sy * ky,
            oy: self.sy * (0.5 * ky - 0.5) + self.oy,
        }
    }
}

#[derive(Clone, Debug)]
pub struct Level {
    pub image: Gray8,
    pub map: LevelMap,
    /// Size of this level relative to level 0 (1, 1/f, 1/f², …).
    pub scale: f64,
}

/// Reduces `img` so its longer side is at most `max_side`: 2×2 box halving while at least twice
/// too large (anti-aliased and exact), then one bilinear step.
pub fn working_image(img: &Gray8, max_side: usize) -> (Gray8, LevelMap) {
    let mut cur = img.clone();
    let mut map = LevelMap::IDENTITY;
    if max_side == 0 {
        return (cur, map);
    }
    while cur.width.max(cur.height) >= 2 * max_side && cur.width >= 2 && cur.height >= 2 {
        let next = halve(&cur);
        map = LevelMap {
            sx: map.sx * 2.0,
            ox: map.sx * 0.5 + map.ox,
            sy: map.sy * 2.0,
            oy: map.sy * 0.5 + map.oy,
        };
        cur = next;
    }
    let long = cur.width.max(cur.height);
    if long > max_side {
        let k = max_side as f64 / long as f64;
        let w = ((cur.width as f64 * k).round() as usize).max(1);
        let h = ((cur.height as f64 * k).round() as usize).max(1);
        map = map.then_resample((cur.width, cur.height), (w, h));
        cur = resize_bilinear(&cur, w, h);
    }
    (cur, map)
}

/// Level sizes: round(size / f^l); levels smaller than `min_side` are dropped.
pub fn level_size(w: usize, h: usize, scale_factor: f64, level: usize) -> (usize, usize) {
    let k = scale_factor.powi(level as i32);
    (
        ((w as f64) / k).round() as usize,
        ((h as f64) / k).round() as usize,
    )
}

/// The pyramid over the working image; each level is resampled from the previous one.
pub fn build(
    img: &Gray8,
    levels: usize,
    scale_factor: f64,
    max_side: usize,
    min_side: usize,
) -> Vec<Level> {
    let (work, map0) = working_image(img, max_side);
    let mut out = vec![Level {
        image: work,
        map: map0,
        scale: 1.0,
    }];
    for l in 1..levels.max(1) {
        let (w0, h0) = (out[0].image.width, out[0].image.height);
        let (w, h) = level_size(w0, h0, scale_factor, l);
        if w < min_side || h < min_side {
            break;
        }
        let prev = &out[l - 1];
        let map = prev
            .map
            .then_resample((prev.image.width, prev.image.height), (w, h));
        let image = resize_bilinear(&prev.image, w, h);
        out.push(Level {
            image,
            map,
            scale: scale_factor.powi(-(l as i32)),
        });
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn working_image_respects_max_side() {
        let img = Gray8::new(1920, 1080);
        let (w, m) = working_image(&img, 1024);
        assert_eq!((w.width, w.height), (1024, 576));
        // The centre maps to the centre.
        let (x, y) = m.to_original(511.5, 287.5);
        assert!((x - 959.5).abs() < 1e-9 && (y - 539.5).abs() < 1e-9);
        let img = Gray8::new(4000, 3000);
        let (w, m) = working_image(&img, 1024);
        assert_eq!(w.width.max(w.height), 1024);
        let (x, _) = m.to_original((w.width as f64 - 1.0) / 2.0, 0.0);
        assert!((x - 1999.5).abs() < 1e-6);
    }

    #[test]
    fn pyramid_levels_shrink_by_the_factor() {
        let img = Gray8::new(640, 512);
        let p = build(&img, 8, 1.2, 1024, 40);
        assert_eq!(p.len(), 8);
        assert_eq!((p[1].image.width, p[1].image.height), (533, 427));
        let (x, y) = p[3].map.to_original(0.0, 0.0);
        assert!(x > 0.0 && y > 0.0 && x < 2.0);
    }

    #[test]
    fn tiny_images_keep_one_level() {
        let p = build(&Gray8::new(3, 5), 8, 1.2, 1024, 40);
        assert_eq!(p.len(), 1);
    }
}
