//! The pyramid's shape, computed on the host without touching pixels: the same sizes, maps and
//! scales as `features::pyramid::build`, so the GPU can resample the levels itself. The f64
//! arithmetic repeats pyramid.rs operation for operation (a test checks the maps are identical).
use crate::cpu::resize::axis_table;
use crate::features::pyramid::{level_size, LevelMap};

/// One resampling step of the working-image reduction.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Reduce {
    /// 2×2 box halving to the given size.
    Halve(usize, usize),
    /// Fixed-point bilinear to the given size.
    Bilinear(usize, usize),
}

#[derive(Clone, Debug, PartialEq)]
pub struct LevelPlan {
    pub width: usize,
    pub height: usize,
    pub map: LevelMap,
    pub scale: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct PyramidPlan {
    /// Steps from the input image to level 0.
    pub reduce: Vec<Reduce>,
    pub levels: Vec<LevelPlan>,
}

fn then_resample(m: &LevelMap, src: (usize, usize), dst: (usize, usize)) -> LevelMap {
    let kx = src.0 as f64 / dst.0 as f64;
    let ky = src.1 as f64 / dst.1 as f64;
    LevelMap {
        sx: m.sx * kx,
        ox: m.sx * (0.5 * kx - 0.5) + m.ox,
        sy: m.sy * ky,
        oy: m.sy * (0.5 * ky - 0.5) + m.oy,
    }
}

/// The plan `pyramid::build(img, levels, scale_factor, max_side, min_side)` follows for a
/// `width`×`height` image.
pub fn plan(
    width: usize,
    height: usize,
    levels: usize,
    scale_factor: f64,
    max_side: usize,
    min_side: usize,
) -> PyramidPlan {
    let (mut w, mut h) = (width, height);
    let mut map = LevelMap::IDENTITY;
    let mut reduce = Vec::new();
    if max_side > 0 {
        while w.max(h) >= 2 * max_side && w >= 2 && h >= 2 {
            map = LevelMap {
                sx: map.sx * 2.0,
                ox: map.sx * 0.5 + map.ox,
                sy: map.sy * 2.0,
                oy: map.sy * 0.5 + map.oy,
            };
            w /= 2;
            h /= 2;
            reduce.push(Reduce::Halve(w, h));
        }
        let long = w.max(h);
        if long > max_side {
            let k = max_side as f64 / long as f64;
            let nw = ((w as f64 * k).round() as usize).max(1);
            let nh = ((h as f64 * k).round() as usize).max(1);
            map = then_resample(&map, (w, h), (nw, nh));
            w = nw;
            h = nh;
            reduce.push(Reduce::Bilinear(w, h));
        }
    }
    let mut out = vec![LevelPlan {
        width: w,
        height: h,
        map,
        scale: 1.0,
    }];
    for l in 1..levels.max(1) {
        let (lw, lh) = level_size(w, h, scale_factor, l);
        if lw < min_side || lh < min_side {
            break;
        }
        let prev = &out[l - 1];
        let map = then_resample(&prev.map, (prev.width, prev.height), (lw, lh));
        out.push(LevelPlan {
            width: lw,
            height: lh,
            map,
            scale: scale_factor.powi(-(l as i32)),
        });
    }
    PyramidPlan {
        reduce,
        levels: out,
    }
}

/// The two axis tables of a bilinear step, packed (index << 8) | frac as shaders/resize.wgsl reads.
pub fn packed_tables(src: (usize, usize), dst: (usize, usize)) -> (Vec<u32>, Vec<u32>) {
    let pack = |t: crate::cpu::resize::AxisTable| -> Vec<u32> {
        t.index
            .iter()
            .zip(&t.frac)
            .map(|(&i, &f)| (i << 8) | f)
            .collect()
    };
    (
        pack(axis_table(src.0, dst.0)),
        pack(axis_table(src.1, dst.1)),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::features::pyramid::build;
    use crate::image::Gray8;

    #[test]
    fn plan_matches_the_cpu_pyramid() {
        for &(w, h, max_side) in &[
            (640, 512, 1024),
            (1920, 1080, 1024),
            (4000, 3000, 1024),
            (2048, 3, 1024),
            (3, 5, 1024),
            (1, 1, 1024),
            (641, 513, 300),
            (700, 700, 0),
        ] {
            let p = plan(w, h, 8, 1.2, max_side, 33);
            let cpu = build(&Gray8::new(w, h), 8, 1.2, max_side, 33);
            assert_eq!(p.levels.len(), cpu.len(), "{w}x{h}");
            for (a, b) in p.levels.iter().zip(&cpu) {
                assert_eq!((a.width, a.height), (b.image.width, b.image.height));
                assert_eq!(a.map, b.map);
                assert_eq!(a.scale, b.scale);
            }
        }
    }

    #[test]
    fn tables_pack_index_and_fraction() {
        let (tx, _) = packed_tables((4, 4), (2, 2));
        assert_eq!(tx, vec![128, (2 << 8) | 128]);
    }
}
