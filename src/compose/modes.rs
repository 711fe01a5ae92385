//! Fusion modes besides the paper's weighted overlay (`--mode`). Both run on the CPU on the
//! warped thermal frame (palette indices), its validity mask and the RGB frame; outside the
//! thermal field the RGB pixel is kept, as in the weighted mode. Every output pixel depends only
//! on exact integer window sums and a fixed sequence of f32 operations, so results do not depend
//! on the thread count.
//!
//! * `edges` (after FLIR MSX): the visible image's high-frequency detail added onto the
//!   colourised thermal image. D = Y − box_r(Y), Y the RGB luma, box_r the mean over the
//!   (2r+1)² window clipped to the image, r = [`detail_radius`]; out_c = clamp(round(C_c + k·D))
//!   with C = palette(warped), k = `--edge-strength` (0 gives the plain colourised thermal).
//! * `saliency`: per-pixel weights from local contrast. L = |4p − p_N − p_S − p_E − p_W| (a
//!   neighbour outside the image or the thermal field counts as p itself); the saliency S is
//!   the mean of L² over the valid pixels under a triangular window (a (2r+1)² box applied
//!   twice, r = [`saliency_radius`]; exact integer sums), for the thermal frame (palette index)
//!   and the RGB luma; w_t = (S_t + ε)/(S_t + S_v + 2ε) with ε = 64 (a Laplacian of 8 levels),
//!   so flat areas, where sensor noise and quantisation steps would otherwise decide, weigh
//!   about ½ each; out_c = clamp(round(w_t·C_c + (1 − w_t)·I_c)).
use crate::cpu::blend::round_clamp;
use crate::cpu::gray::gray_of;
use crate::image::{Gray8, Rgb8};
use crate::{Error, Result};
use rayon::prelude::*;
use std::str::FromStr;

crate::named_enum! {
    /// How the composite blends the two frames (`mode`).
    #[derive(Default)]
    pub enum FusionMode {
        /// The paper's overlay R = α·I_w + β·I_2 + γ (METHOD 2.7–2.10), on the backend.
        #[default]
        Weighted = "weighted",
        /// RGB detail added onto the colourised thermal image (MSX-like).
        Edges = "edges",
        /// Per-pixel weights from local Laplacian energy.
        Saliency = "saliency",
    }
}

impl FromStr for FusionMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        FusionMode::from_name_loose(s).ok_or_else(|| {
            Error::InvalidInput(format!(
                "unknown fusion mode {s:?}: use weighted, edges or saliency"
            ))
        })
    }
}

/// Detail radius of the edge mode: max(2, max(W, H)/640) px of the RGB frame (3 at 1920×1080),
/// so the detail is about the same share of the scene at every resolution.
pub fn detail_radius(w: usize, h: usize) -> usize {
    (w.max(h) / 640).max(2)
}

/// Window radius of the saliency mode: max(3, max(W, H)/160) px (12 at 1920×1080).
pub fn saliency_radius(w: usize, h: usize) -> usize {
    (w.max(h) / 160).max(3)
}

/// Sums of `v` (a w×h grid) over the (2r+1)² window around every pixel, clipped to the grid:
/// running sums along rows, then along columns, in exact integers.
fn box_sums<T>(v: &[T], w: usize, h: usize, r: usize) -> Vec<T>
where
    T: Copy + Default + Send + Sync + std::iter::Sum + std::ops::AddAssign + std::ops::SubAssign,
{
    let mut rows = vec![T::default(); w * h];
    rows.par_chunks_mut(w)
        .zip(v.par_chunks(w))
        .for_each(|(out, src)| {
            let mut s: T = src[..(r + 1).min(w)].iter().copied().sum();
            for x in 0..w {
                out[x] = s;
                if x + r + 1 < w {
                    s += src[x + r + 1];
                }
                if x >= r {
                    s -= src[x - r];
                }
            }
        });
    let mut out = vec![T::default(); w * h];
    let mut acc = vec![T::default(); w];
    for row in rows.chunks_exact(w).take(r + 1) {
        acc.iter_mut().zip(row).for_each(|(a, &v)| *a += v);
    }
    for y in 0..h {
        out[y * w..(y + 1) * w].copy_from_slice(&acc);
        if y + r + 1 < h {
            let add = &rows[(y + r + 1) * w..(y + r + 2) * w];
            acc.iter_mut().zip(add).for_each(|(a, &v)| *a += v);
        }
        if y >= r {
            let sub = &rows[(y - r) * w..(y - r + 1) * w];
            acc.iter_mut().zip(sub).for_each(|(a, &v)| *a -= v);
        }
    }
    out
}

/// Pixels of the (2r+1)² window around (x, y) that lie inside a w×h grid.
#[inline]
fn window_count(w: usize, h: usize, x: usize, y: usize, r: usize) -> usize {
    ((x + r + 1).min(w) - x.saturating_sub(r)) * ((y + r + 1).min(h) - y.saturating_sub(r))
}

fn check(warped: &Gray8, valid: &[u8], rgb: &Rgb8) {
    // One warp into the RGB frame produced all three: a mismatch is a caller bug.
    assert_eq!(
        (warped.width, warped.height),
        (rgb.width, rgb.height),
        "fusion mode: warped and RGB frames differ in size"
    );
    assert_eq!(warped.data.len(), valid.len(), "fusion mode: mask size");
}

/// The `edges` mode (see the module documentation).
pub fn fuse_edges(
    warped: &Gray8,
    valid: &[u8],
    rgb: &Rgb8,
    lut: &[[u8; 3]; 256],
    strength: f32,
) -> Rgb8 {
    check(warped, valid, rgb);
    let (w, h) = (rgb.width, rgb.height);
    let mut out = rgb.clone();
    if rgb.is_empty() {
        return out;
    }
    let y = gray_of(rgb);
    let r = detail_radius(w, h);
    // Luma sums fit u32 for any radius this rule gives (255·(2r+1)² < 2³²).
    let sums = box_sums(
        &y.data.iter().map(|&v| v as u32).collect::<Vec<_>>(),
        w,
        h,
        r,
    );
    out.data
        .par_chunks_mut(w * 3)
        .enumerate()
        .for_each(|(row, orow)| {
            let i0 = row * w;
            let (srow, yrow) = (&sums[i0..i0 + w], &y.data[i0..i0 + w]);
            let (vrow, wrow) = (&valid[i0..i0 + w], &warped.data[i0..i0 + w]);
            for (x, px) in orow.chunks_exact_mut(3).enumerate() {
                if vrow[x] == 0 {
                    continue;
                }
                let mean = srow[x] as f64 / window_count(w, h, x, row, r) as f64;
                let d = (yrow[x] as f64 - mean) as f32;
                let c = lut[wrow[x] as usize];
                for (o, &cv) in px.iter_mut().zip(&c) {
                    *o = round_clamp(cv as f32 + strength * d);
                }
            }
        });
    out
}

/// Flat-area floor of the saliency weights, in squared gray levels.
const EPS: f64 = 64.0;

/// Window sums of window sums (radius r, clipped to the grid): a triangular weighting in
/// exact integers.
fn box_twice(v: &[u64], w: usize, h: usize, r: usize) -> Vec<u64> {
    let once = box_sums(v, w, h, r);
    box_sums(&once, w, h, r)
}

/// |4p − p_N − p_S − p_E − p_W|², neighbours outside the image or the mask counted as p.
fn laplacian_energy(img: &Gray8, valid: &[u8]) -> Vec<u64> {
    let (w, h) = (img.width, img.height);
    let mut e = vec![0u64; w * h];
    e.par_chunks_mut(w).enumerate().for_each(|(y, erow)| {
        for (x, o) in erow.iter_mut().enumerate() {
            let i = y * w + x;
            if valid[i] == 0 {
                continue;
            }
            let p = img.data[i] as i64;
            let at = |j: usize| {
                if valid[j] != 0 {
                    img.data[j] as i64
                } else {
                    p
                }
            };
            let n = if y > 0 { at(i - w) } else { p };
            let s = if y + 1 < h { at(i + w) } else { p };
            let wv = if x > 0 { at(i - 1) } else { p };
            let ev = if x + 1 < w { at(i + 1) } else { p };
            let l = 4 * p - n - s - wv - ev;
            *o = (l * l) as u64;
        }
    });
    e
}

/// The `saliency` mode (see the module documentation); also returns the mean thermal weight
/// over the valid pixels (0.5 when there are none).
pub fn fuse_saliency(
    warped: &Gray8,
    valid: &[u8],
    rgb: &Rgb8,
    lut: &[[u8; 3]; 256],
) -> (Rgb8, f64) {
    check(warped, valid, rgb);
    let (w, h) = (rgb.width, rgb.height);
    let mut out = rgb.clone();
    if rgb.is_empty() {
        return (out, 0.5);
    }
    let r = saliency_radius(w, h);
    let luma = gray_of(rgb);
    let (et, ev) = (
        laplacian_energy(warped, valid),
        laplacian_energy(&luma, valid),
    );
    let (bt, bv) = (box_twice(&et, w, h, r), box_twice(&ev, w, h, r));
    let bn = box_twice(
        &valid.iter().map(|&v| (v != 0) as u64).collect::<Vec<_>>(),
        w,
        h,
        r,
    );
    let weights: Vec<(f64, usize)> = out
        .data
        .par_chunks_mut(w * 3)
        .enumerate()
        .map(|(y, orow)| {
            let (mut sum_w, mut n_w) = (0.0f64, 0usize);
            for x in 0..w {
                let i = y * w + x;
                if valid[i] == 0 {
                    continue;
                }
                // The centre is valid, so the window holds at least one valid pixel.
                let n = bn[i] as f64;
                let st = bt[i] as f64 / n;
                let sv = bv[i] as f64 / n;
                let wt = ((st + EPS) / (st + sv + 2.0 * EPS)) as f32;
                let c = lut[warped.data[i] as usize];
                for ch in 0..3 {
                    let v = orow[x * 3 + ch] as f32;
                    orow[x * 3 + ch] = round_clamp(wt * c[ch] as f32 + (1.0 - wt) * v);
                }
                sum_w += wt as f64;
                n_w += 1;
            }
            (sum_w, n_w)
        })
        .collect();
    // Row sums added in row order: the mean is the same for any thread count.
    let (s, n) = weights
        .iter()
        .fold((0.0, 0usize), |(s, n), &(a, b)| (s + a, n + b));
    (out, if n > 0 { s / n as f64 } else { 0.5 })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compose::Palette;

    /// A 48×40 scene: RGB with a bright square and texture, thermal a warm disc on a textured
    /// background; the left 10 columns lie outside the thermal field. `tex` scales both
    /// textures.
    fn scene_with(tex: u8) -> (Gray8, Vec<u8>, Rgb8) {
        let (w, h) = (48, 40);
        let mut warped = Gray8::new(w, h);
        let mut valid = vec![0u8; w * h];
        let mut rgb = Rgb8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let d2 = (x as i32 - 30).pow(2) + (y as i32 - 20).pow(2);
                let t = if d2 < 100 {
                    220
                } else {
                    60 + (x as u8 % 7) * tex
                };
                let inside = (14..34).contains(&x) && (12..30).contains(&y);
                let v = if inside { 200 } else { 40 } + ((x * 13 + y * 7) % 11) as u8 * tex;
                if x >= 10 {
                    warped.set(x, y, t);
                    valid[y * w + x] = 1;
                }
                rgb.set(x, y, [v, v / 2, 255 - v]);
            }
        }
        (warped, valid, rgb)
    }

    fn scene() -> (Gray8, Vec<u8>, Rgb8) {
        scene_with(1)
    }

    #[test]
    fn edges_with_strength_zero_is_the_colourised_thermal_and_rgb_outside() {
        let (warped, valid, rgb) = scene();
        let lut = Palette::Iron.lut();
        let out = fuse_edges(&warped, &valid, &rgb, &lut, 0.0);
        for y in 0..rgb.height {
            for x in 0..rgb.width {
                let want = if x >= 10 {
                    lut[warped.get(x, y) as usize]
                } else {
                    rgb.get(x, y)
                };
                assert_eq!(out.get(x, y), want, "({x},{y})");
            }
        }
    }

    #[test]
    fn edges_add_visible_detail_only_inside_the_field() {
        let (warped, valid, rgb) = scene();
        let lut = Palette::Gray.lut();
        let plain = fuse_edges(&warped, &valid, &rgb, &lut, 0.0);
        let out = fuse_edges(&warped, &valid, &rgb, &lut, 1.5);
        // Outside the field: the RGB pixels, untouched.
        for y in 0..rgb.height {
            for x in 0..10 {
                assert_eq!(out.get(x, y), rgb.get(x, y));
            }
        }
        // The RGB square's edge (x = 14, inside the field) shows up as a step where the
        // thermal frame is flat.
        let diff = |x: usize, y: usize| out.get(x, y)[0] as i32 - plain.get(x, y)[0] as i32;
        assert!(
            diff(14, 20) > 20,
            "bright side of the edge: {}",
            diff(14, 20)
        );
        assert!(
            diff(13, 20) < -20,
            "dark side of the edge: {}",
            diff(13, 20)
        );
        // Far from any RGB edge the change is small (texture only).
        assert!(diff(44, 5).abs() < 12, "{}", diff(44, 5));
        // Deterministic.
        assert_eq!(out, fuse_edges(&warped, &valid, &rgb, &lut, 1.5));
    }

    #[test]
    fn saliency_follows_local_contrast_and_keeps_rgb_outside() {
        let (warped, valid, rgb) = scene_with(4);
        let lut = Palette::Iron.lut();
        let (out, mean_wt) = fuse_saliency(&warped, &valid, &rgb, &lut);
        for y in 0..rgb.height {
            for x in 0..10 {
                assert_eq!(out.get(x, y), rgb.get(x, y));
            }
        }
        assert!(mean_wt > 0.0 && mean_wt < 1.0, "{mean_wt}");
        // A flat thermal frame against a textured RGB frame: the RGB side wins everywhere.
        let flat = Gray8::from_vec(48, 40, vec![128; 48 * 40]);
        let (o2, wt2) = fuse_saliency(&flat, &valid, &rgb, &lut);
        assert!(wt2 < 0.2, "{wt2}");
        let c = lut[128];
        for y in 0..40 {
            for x in 10..48 {
                let (a, b) = (o2.get(x, y), rgb.get(x, y));
                let to_rgb: i32 = (0..3).map(|k| (a[k] as i32 - b[k] as i32).abs()).sum();
                let to_th: i32 = (0..3).map(|k| (a[k] as i32 - c[k] as i32).abs()).sum();
                assert!(to_rgb <= to_th, "({x},{y}): {a:?} rgb {b:?} thermal {c:?}");
            }
        }
        // A textured thermal frame against a flat RGB frame: the thermal side wins.
        let grey = Rgb8::from_vec(48, 40, vec![100; 48 * 40 * 3]);
        let (_, wt_t) = fuse_saliency(&warped, &valid, &grey, &lut);
        assert!(wt_t > 0.8, "{wt_t}");
        // Two flat sources weigh one half each.
        let (o3, wt3) = fuse_saliency(&flat, &valid, &grey, &lut);
        assert!((wt3 - 0.5).abs() < 1e-9);
        let want = [0, 1, 2].map(|k| ((c[k] as f32 + 100.0) / 2.0).round() as u8);
        assert_eq!(o3.get(20, 20), want);
        // Deterministic, also when run again.
        assert_eq!(fuse_saliency(&warped, &valid, &rgb, &lut).0, out);
    }

    #[test]
    fn box_sums_match_brute_force() {
        for (w, h, r) in [(1, 1, 3), (7, 5, 1), (13, 9, 2), (5, 17, 6), (30, 4, 3)] {
            let v: Vec<u64> = (0..w * h).map(|i| (i as u64 * 2654435761) % 1000).collect();
            let got = box_sums(&v, w, h, r);
            for y in 0..h {
                for x in 0..w {
                    let mut want = 0;
                    for yy in y.saturating_sub(r)..(y + r + 1).min(h) {
                        for xx in x.saturating_sub(r)..(x + r + 1).min(w) {
                            want += v[yy * w + xx];
                        }
                    }
                    assert_eq!(got[y * w + x], want, "{w}x{h} r{r} ({x},{y})");
                }
            }
        }
    }

    #[test]
    fn modes_parse_and_radii() {
        assert_eq!("Edges".parse::<FusionMode>().unwrap(), FusionMode::Edges);
        assert!("msx2".parse::<FusionMode>().is_err());
        assert_eq!(detail_radius(1920, 1080), 3);
        assert_eq!(detail_radius(320, 240), 2);
        assert_eq!(saliency_radius(1920, 1080), 12);
        assert_eq!(saliency_radius(100, 80), 3);
        // Empty frames do not panic.
        let e = Gray8::new(0, 0);
        let r = Rgb8::new(0, 0);
        let lut = Palette::Iron.lut();
        assert!(fuse_edges(&e, &[], &r, &lut, 1.0).is_empty());
        assert_eq!(fuse_saliency(&e, &[], &r, &lut).1, 0.5);
    }
}
