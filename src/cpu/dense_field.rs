//! Contrast-sign-invariant structure fields: the inputs of the dense similarity, and the
//! `structure_image` that the feature path can use instead of raw intensities.
//!
//! Thermal and visible images share edges but not intensities: a blade edge can be bright-on-dark
//! in one and dark-on-bright in the other, and the gradient magnitudes differ by unrelated factors.
//! The orientation of an edge survives both, so each pixel carries its gradient in the
//! doubled-angle representation
//!
//! ```text
//! v = (gx² − gy², 2·gx·gy) / (gx² + gy² + ε²)
//! ```
//!
//! which is the same for g and −g (a contrast flip), has length |g|² / (|g|² + ε²) (≈ 1 on real
//! edges, ≈ 0 in flat or noisy areas, so neither image's gain matters) and whose dot product with
//! another such vector is ∝ cos(2Δθ): +1 for parallel edges whatever their polarity, −1 for
//! perpendicular ones. ε is the RMS gradient of the image itself, so the soft normalisation adapts
//! to each modality's contrast.
//!
//! Arithmetic, f32 throughout (what a shader must reproduce):
//! 1. `I = pixel as f32`.
//! 2. Separable Gaussian, σ = `sigma`, radius r = ceil(3σ), weights `exp(-k²/(2σ²))` normalised
//!    to sum 1 (computed in f64, stored f32), clamp-to-edge; horizontal pass first, each output
//!    `Σ_{k=-r..r} w[k]·I[clamp(x+k)]` summed in increasing k.
//! 3. `gx = 0.5·(B[x+1] − B[x−1])`, `gy = 0.5·(B[y+1] − B[y−1])`, clamp-to-edge.
//! 4. `ε² = eps_factor² · mean(gx² + gy²)` (mean accumulated in f64 row by row, rows in order).
//! 5. `v` as above; where the denominator is 0 (flat image, ε = 0) v = 0.
//! 6. For the destination field only, the spatial derivatives of v by the same central
//!    differences, for the Gauss–Newton Jacobian.
use crate::image::Gray8;

/// A 2-channel doubled-angle field, interleaved (v0, v1) per pixel, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct Field {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

/// A destination field with its derivatives: 6 floats per pixel,
/// (v0, v1, ∂v0/∂x, ∂v1/∂x, ∂v0/∂y, ∂v1/∂y), row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct DstField {
    pub width: usize,
    pub height: usize,
    pub data: Vec<f32>,
}

/// Pixels this close to a border carry the clamp-to-edge artefacts of the blur and the
/// derivatives: a cropped source sees a different field there than the scene around it has,
/// which measurably biases the optimum (a same-image shift came out 1 px off with them). The
/// similarity is therefore taken over the interior only (`Field::interior`).
pub fn border_margin(sigma: f32) -> usize {
    let s = if sigma.is_finite() && sigma > 0.0 {
        sigma
    } else {
        0.0
    };
    (2.0 * s).ceil() as usize + 1
}

/// The rows and columns `m..len-m` of a `channels`-interleaved buffer; the whole of it when that
/// would leave fewer than `MIN_INTERIOR` pixels per side.
fn crop(
    data: &[f32],
    w: usize,
    h: usize,
    channels: usize,
    m: usize,
) -> (usize, usize, usize, Vec<f32>) {
    const MIN_INTERIOR: usize = 4;
    if w < 2 * m + MIN_INTERIOR || h < 2 * m + MIN_INTERIOR || data.len() != w * h * channels {
        return (0, w, h, data.to_vec());
    }
    let (cw, ch) = (w - 2 * m, h - 2 * m);
    let mut out = Vec::with_capacity(cw * ch * channels);
    for y in m..h - m {
        let row = (y * w + m) * channels;
        out.extend_from_slice(&data[row..row + cw * channels]);
    }
    (m, cw, ch, out)
}

impl Field {
    /// The interior without a border of `m` pixels, and the margin actually removed.
    pub fn interior(&self, m: usize) -> (usize, Field) {
        let (m, width, height, data) = crop(&self.data, self.width, self.height, 2, m);
        (
            m,
            Field {
                width,
                height,
                data,
            },
        )
    }
}

impl DstField {
    /// See [`Field::interior`].
    pub fn interior(&self, m: usize) -> (usize, DstField) {
        let (m, width, height, data) = crop(&self.data, self.width, self.height, 6, m);
        (
            m,
            DstField {
                width,
                height,
                data,
            },
        )
    }
}

/// Gaussian weights for σ (σ <= 0 gives the identity kernel).
fn gaussian_kernel(sigma: f32) -> Vec<f32> {
    if sigma.partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
        return vec![1.0];
    }
    let r = (3.0 * sigma as f64).ceil() as i64;
    let s2 = 2.0 * (sigma as f64) * (sigma as f64);
    let raw: Vec<f64> = (-r..=r).map(|k| (-(k * k) as f64 / s2).exp()).collect();
    let sum: f64 = raw.iter().sum();
    raw.iter().map(|w| (w / sum) as f32).collect()
}

/// Separable Gaussian blur of an 8-bit image into f32, clamp-to-edge (module doc step 2).
pub fn blur(img: &Gray8, sigma: f32) -> Vec<f32> {
    separable(img.width, img.height, sigma, |i| img.data[i] as f32)
}

/// The separable Gaussian of `blur` and `blur_f32`: horizontal pass first, taps in increasing
/// order, pixel `i` read through `at` (so the u8 and f32 forms do the same arithmetic).
fn separable(w: usize, h: usize, sigma: f32, at: impl Fn(usize) -> f32) -> Vec<f32> {
    if w == 0 || h == 0 {
        return Vec::new();
    }
    let k = gaussian_kernel(sigma);
    let r = (k.len() / 2) as isize;
    let clampi = |v: isize, n: usize| v.clamp(0, n as isize - 1) as usize;
    let mut tmp = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0f32;
            for (i, &wk) in k.iter().enumerate() {
                acc += wk * at(y * w + clampi(x as isize + i as isize - r, w));
            }
            tmp[y * w + x] = acc;
        }
    }
    let mut out = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let mut acc = 0f32;
            for (i, &wk) in k.iter().enumerate() {
                acc += wk * tmp[clampi(y as isize + i as isize - r, h) * w + x];
            }
            out[y * w + x] = acc;
        }
    }
    out
}

/// Central differences with clamp-to-edge (module doc step 3) of a `channels`-interleaved buffer:
/// returns (∂/∂x, ∂/∂y), each with the same layout.
fn central_diff(buf: &[f32], w: usize, h: usize, channels: usize) -> (Vec<f32>, Vec<f32>) {
    let mut dx = vec![0f32; buf.len()];
    let mut dy = vec![0f32; buf.len()];
    for y in 0..h {
        let (ym, yp) = (y.saturating_sub(1), (y + 1).min(h - 1));
        for x in 0..w {
            let (xm, xp) = (x.saturating_sub(1), (x + 1).min(w - 1));
            for c in 0..channels {
                let i = (y * w + x) * channels + c;
                dx[i] = 0.5 * (buf[(y * w + xp) * channels + c] - buf[(y * w + xm) * channels + c]);
                dy[i] = 0.5 * (buf[(yp * w + x) * channels + c] - buf[(ym * w + x) * channels + c]);
            }
        }
    }
    (dx, dy)
}

/// Local contrast normalisation of the field's ε (module doc step 4'): off when `sigma` is 0.
///
/// With one ε for the whole frame, a night visible frame's lamps and headlights set it, and
/// every dimmer edge (kerbs, facades under a street light) gets a field length near 0, so
/// only the lamps' halos, which LWIR does not see, are left to correlate. With the local form
/// each edge is measured against the gradient energy around it, floored at `floor` times the
/// frame's RMS gradient so that flat noise is not raised to full length.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct LocalNorm {
    /// Gaussian σ of the neighbourhood, level px (0 = off: one ε for the frame).
    pub sigma: f32,
    /// Floor of the local RMS gradient as a share of the frame's.
    pub floor: f32,
}

impl LocalNorm {
    pub const OFF: LocalNorm = LocalNorm {
        sigma: 0.0,
        floor: 1.0,
    };
}

/// Separable Gaussian of an f32 image, clamp-to-edge (the arithmetic of [`blur`]).
fn blur_f32(buf: &[f32], w: usize, h: usize, sigma: f32) -> Vec<f32> {
    separable(w, h, sigma, |i| buf[i])
}

/// The doubled-angle field of `img` (module doc steps 1–5).
pub fn orientation_field(img: &Gray8, sigma: f32, eps_factor: f32) -> Field {
    orientation_field_with(img, sigma, eps_factor, LocalNorm::OFF)
}

/// [`orientation_field`] with ε normalised locally ([`LocalNorm`]): step 4 becomes
/// `ε²(x) = eps_factor² · max(G_σL * (gx² + gy²) (x), floor² · mean(gx² + gy²))`.
pub fn orientation_field_with(img: &Gray8, sigma: f32, eps_factor: f32, local: LocalNorm) -> Field {
    let (w, h) = (img.width, img.height);
    if w == 0 || h == 0 {
        return Field {
            width: w,
            height: h,
            data: Vec::new(),
        };
    }
    let b = blur(img, sigma);
    let (gx, gy) = central_diff(&b, w, h, 1);
    let mut energy = 0f64;
    for y in 0..h {
        let mut row = 0f64;
        for x in 0..w {
            let i = y * w + x;
            row += (gx[i] * gx[i] + gy[i] * gy[i]) as f64;
        }
        energy += row;
    }
    let eps2 = eps_factor * eps_factor * (energy / (w * h) as f64) as f32;
    let local_eps2 = (local.sigma > 0.0).then(|| {
        let e: Vec<f32> = gx.iter().zip(&gy).map(|(a, c)| a * a + c * c).collect();
        let floor2 = local.floor * local.floor * eps2;
        blur_f32(&e, w, h, local.sigma)
            .into_iter()
            .map(|v| (eps_factor * eps_factor * v).max(floor2))
            .collect::<Vec<f32>>()
    });
    let mut data = vec![0f32; 2 * w * h];
    for i in 0..w * h {
        let (a, c) = (gx[i], gy[i]);
        let e2 = local_eps2.as_ref().map_or(eps2, |l| l[i]);
        let den = a * a + c * c + e2;
        if den > 0.0 && den.is_finite() {
            data[2 * i] = (a * a - c * c) / den;
            data[2 * i + 1] = (2.0 * a * c) / den;
        }
    }
    Field {
        width: w,
        height: h,
        data,
    }
}

/// The field plus its derivatives, for the image being sampled (module doc step 6).
pub fn dst_field(img: &Gray8, sigma: f32, eps_factor: f32) -> DstField {
    dst_field_with(img, sigma, eps_factor, LocalNorm::OFF)
}

/// [`dst_field`] with ε normalised locally ([`LocalNorm`]).
pub fn dst_field_with(img: &Gray8, sigma: f32, eps_factor: f32, local: LocalNorm) -> DstField {
    let f = orientation_field_with(img, sigma, eps_factor, local);
    let (w, h) = (f.width, f.height);
    if w == 0 || h == 0 {
        return DstField {
            width: w,
            height: h,
            data: Vec::new(),
        };
    }
    let (dx, dy) = central_diff(&f.data, w, h, 2);
    let mut data = vec![0f32; 6 * w * h];
    for i in 0..w * h {
        data[6 * i] = f.data[2 * i];
        data[6 * i + 1] = f.data[2 * i + 1];
        data[6 * i + 2] = dx[2 * i];
        data[6 * i + 3] = dx[2 * i + 1];
        data[6 * i + 4] = dy[2 * i];
        data[6 * i + 5] = dy[2 * i + 1];
    }
    DstField {
        width: w,
        height: h,
        data,
    }
}

/// Integer square root (floor) of a u32, exact.
fn isqrt(n: u32) -> u32 {
    let mut r = (n as f64).sqrt() as u32;
    // f64 sqrt of a u32 is within one of the exact floor; fix it up so the result is exact.
    while r > 0 && r * r > n {
        r -= 1;
    }
    while (r + 1) * (r + 1) <= n {
        r += 1;
    }
    r
}

/// Gradient-magnitude image for the feature detector, exact integer arithmetic:
///
/// 1. Sobel on the 8-bit image with clamp-to-edge: `gx = (p[x+1,y−1] + 2p[x+1,y] + p[x+1,y+1])
///    − (same at x−1)`, gy likewise (|gx|, |gy| ≤ 1020).
/// 2. `m = isqrt(gx² + gy²)` (≤ 1442, exact floor).
/// 3. `hi` = the 99th-percentile of m (nearest rank `floor(0.99·(n−1))` over a 1443-bin histogram),
///    at least 1.
/// 4. `out = min(255, (m·255 + hi/2) / hi)`.
///
/// The percentile scaling is why it helps across modalities: a low-contrast thermal frame and a
/// high-contrast visible frame both get their strong edges near 255. The sign of the edge is gone,
/// so a contrast flip between the modalities no longer changes the binary descriptors.
pub fn structure_image(gray: &Gray8) -> Gray8 {
    let (w, h) = (gray.width, gray.height);
    let mut out = Gray8::new(w, h);
    if w == 0 || h == 0 {
        return out;
    }
    let p = |x: isize, y: isize| -> i32 {
        let xc = x.clamp(0, w as isize - 1) as usize;
        let yc = y.clamp(0, h as isize - 1) as usize;
        gray.data[yc * w + xc] as i32
    };
    let mut mag = vec![0u32; w * h];
    let mut hist = vec![0u32; 1443];
    for y in 0..h as isize {
        for x in 0..w as isize {
            let gx = (p(x + 1, y - 1) + 2 * p(x + 1, y) + p(x + 1, y + 1))
                - (p(x - 1, y - 1) + 2 * p(x - 1, y) + p(x - 1, y + 1));
            let gy = (p(x - 1, y + 1) + 2 * p(x, y + 1) + p(x + 1, y + 1))
                - (p(x - 1, y - 1) + 2 * p(x, y - 1) + p(x + 1, y - 1));
            let m = isqrt((gx * gx + gy * gy) as u32);
            mag[y as usize * w + x as usize] = m;
            hist[m as usize] += 1;
        }
    }
    let rank = (99 * (w * h - 1) / 100) as u32;
    let (mut seen, mut hi) = (0u32, 0u32);
    for (v, &c) in hist.iter().enumerate() {
        seen += c;
        if seen > rank {
            hi = v as u32;
            break;
        }
    }
    let hi = hi.max(1);
    for (o, &m) in out.data.iter_mut().zip(&mag) {
        *o = ((m * 255 + hi / 2) / hi).min(255) as u8;
    }
    out
}

/// The dense kernels index by the declared size too: 2 floats per source pixel, 6 per
/// destination pixel, or an error.
pub fn check_dense_fields(src: &Field, dst: &DstField) -> crate::Result<()> {
    let check = |what: &str, w: usize, h: usize, channels: usize, len: usize| {
        let want = w.checked_mul(h).and_then(|n| n.checked_mul(channels));
        if want != Some(len) {
            return Err(crate::Error::InvalidInput(format!(
                "dense {what} field buffer holds {len} floats for {w}x{h} with {channels} channels"
            )));
        }
        Ok(())
    };
    check("source", src.width, src.height, 2, src.data.len())?;
    check("destination", dst.width, dst.height, 6, dst.data.len())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contrast_flip_gives_the_same_field() {
        let img = Gray8::from_vec(16, 12, (0..192).map(|i| ((i * 37) % 251) as u8).collect());
        let neg = Gray8::from_vec(16, 12, img.data.iter().map(|&v| 255 - v).collect());
        let (a, b) = (
            orientation_field(&img, 1.0, 1.0),
            orientation_field(&neg, 1.0, 1.0),
        );
        for (x, y) in a.data.iter().zip(&b.data) {
            assert!((x - y).abs() < 1e-5, "{x} vs {y}");
        }
    }

    /// Length of the field at a pixel.
    fn len_at(f: &Field, x: usize, y: usize) -> f32 {
        let i = 2 * (y * f.width + x);
        f.data[i].hypot(f.data[i + 1])
    }

    #[test]
    fn local_norm_lifts_a_dim_edge_next_to_a_bright_one_and_caps_flat_noise() {
        // Left half: a dim vertical edge (4 levels); right half: a bright one (200 levels),
        // as a kerb beside a street lamp. Flat elsewhere but for ±1 level of noise.
        let (w, h) = (96, 48);
        let mut rng = crate::rng::SplitMix64::new(3);
        let mut img = Gray8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let base = if (20..48).contains(&x) { 14.0 } else { 10.0 };
                let base = if x >= 72 { 220.0 } else { base };
                let noise = (rng.next_f64() * 3.0).floor() - 1.0;
                img.data[y * w + x] = (base + noise) as u8;
            }
        }
        let global = orientation_field(&img, 1.0, 1.0);
        let local = orientation_field_with(
            &img,
            1.0,
            1.0,
            LocalNorm {
                sigma: 8.0,
                floor: 0.1,
            },
        );
        // The bright edge sets the frame's ε: the dim edge almost vanishes with it ...
        assert!(len_at(&global, 72, 24) > 0.9);
        assert!(
            len_at(&global, 20, 24) < 0.05,
            "{}",
            len_at(&global, 20, 24)
        );
        // ... and stands out with the local ε, while the bright one stays.
        assert!(len_at(&local, 20, 24) > 0.4, "{}", len_at(&local, 20, 24));
        assert!(len_at(&local, 72, 24) > 0.4);
        // Far from any edge the floor keeps the noise short.
        let flat_mean: f32 =
            (4..h - 4).map(|y| len_at(&local, 60, y)).sum::<f32>() / (h - 8) as f32;
        assert!(flat_mean < len_at(&local, 20, 24) / 2.0, "{flat_mean}");
        // Off is the frame's ε exactly.
        assert_eq!(
            orientation_field_with(&img, 1.0, 1.0, LocalNorm::OFF),
            global
        );
    }

    #[test]
    fn flat_and_tiny_images_give_zero_fields() {
        let flat = Gray8::from_vec(5, 3, vec![77; 15]);
        assert!(orientation_field(&flat, 1.0, 1.0)
            .data
            .iter()
            .all(|&v| v == 0.0));
        let one = Gray8::from_vec(1, 1, vec![3]);
        assert_eq!(dst_field(&one, 1.0, 1.0).data, vec![0.0; 6]);
        assert!(orientation_field(&Gray8::new(0, 4), 1.0, 1.0)
            .data
            .is_empty());
        assert_eq!(structure_image(&flat).data, vec![0; 15]);
        assert!(structure_image(&Gray8::new(0, 0)).data.is_empty());
    }

    #[test]
    fn vertical_edge_points_along_plus_v0() {
        // gx only: v = (1, 0)·|g|²/(|g|²+ε²), positive first channel, zero second.
        let img = Gray8::from_vec(
            8,
            4,
            (0..32).map(|i| if i % 8 < 4 { 10 } else { 200 }).collect(),
        );
        let f = orientation_field(&img, 0.0, 1.0);
        let i = 2 * (8 + 3);
        assert!(f.data[i] > 0.5 && f.data[i + 1].abs() < 1e-6);
    }

    #[test]
    fn structure_image_is_polarity_free_and_scaled() {
        let img = Gray8::from_vec(
            8,
            4,
            (0..32).map(|i| if i % 8 < 4 { 10 } else { 60 }).collect(),
        );
        let neg = Gray8::from_vec(8, 4, img.data.iter().map(|&v| 255 - v).collect());
        let (a, b) = (structure_image(&img), structure_image(&neg));
        assert_eq!(a, b);
        assert_eq!(*a.data.iter().max().unwrap(), 255);
        assert_eq!(isqrt(1442 * 1442 + 3), 1442);
        assert_eq!(isqrt(15), 3);
    }
}
