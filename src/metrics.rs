//! Fusion-quality metrics for a fused image F against its sources A (thermal) and B
//! (visible), all 8-bit gray of one size. Definitions (docs/RADIOMETRY.md has them in full):
//!
//! - EN: Shannon entropy of F's 256-bin histogram, log2 (bits).
//! - SD: population standard deviation of F.
//! - SF: `sqrt(RF² + CF²)`, RF² the mean squared horizontal neighbour difference (over the
//!   H·(W−1) pairs), CF² the vertical one (over (H−1)·W pairs). Some papers divide both sums by
//!   H·W instead; that differs by a factor W/(W−1) or H/(H−1) under the root.
//! - MI: MI(F, A) + MI(F, B), each from a 256×256 joint histogram, log2.
//! - SCD (Aslantas & Bendes): corr(F − B, A) + corr(F − A, B), Pearson correlation.
//! - Qabf (Xydeas & Petrović): Sobel edge strength g and orientation α = atan(gy/gx);
//!   relative strength G = min(gA, gF)/max(gA, gF) (1 when both are 0), relative orientation
//!   A = | |αA − αF| − π/2 | / (π/2) (edges are undirected, so α and α ± π match: the form of
//!   the widely used reference code); Q = Γg/(1+e^{κg(G−σg)}) · Γα/(1+e^{κα(A−σα)}) with
//!   Γg=0.9994, κg=−15, σg=0.5, Γα=0.9879, κα=−22, σα=0.8; Qabf = Σ(Q_AF·gA + Q_BF·gB) /
//!   Σ(gA + gB) (L = 1). Sobel at the border uses replicated edge pixels. F = A = B gives the
//!   unnormalised maximum ≈ 0.9748, not 1.
//! - SSIM (Wang et al. 2004): Gaussian 11×11 window, σ = 1.5 (normalised), K1 = 0.01,
//!   K2 = 0.03, L = 255, population (co)variances, mean over windows that lie wholly inside
//!   the image; reported as SSIM(F, A) + SSIM(F, B). Needs images of at least 11×11.
//!
//! The masked variant counts only pixels where the mask is non-zero (pairs and windows only
//! when all their pixels are valid), so warped images with empty corners can be scored.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::image::Gray8;
use rayon::prelude::*;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct FusionMetrics {
    pub en: f64,
    pub sd: f64,
    pub sf: f64,
    pub mi: f64,
    pub scd: f64,
    pub qabf: f64,
    pub ssim: f64,
}

/// All metrics over the whole image.
pub fn fusion_metrics(fused: &Gray8, thermal: &Gray8, visible: &Gray8) -> Result<FusionMetrics> {
    fusion_metrics_masked(fused, thermal, visible, None)
}

/// All metrics over the pixels where `mask` (same size) is non-zero.
pub fn fusion_metrics_masked(
    fused: &Gray8,
    thermal: &Gray8,
    visible: &Gray8,
    mask: Option<&Gray8>,
) -> Result<FusionMetrics> {
    let (w, h) = (fused.width, fused.height);
    for (name, p) in [("thermal", thermal), ("visible", visible)]
        .into_iter()
        .chain(mask.map(|m| ("mask", m)))
    {
        if (p.width, p.height) != (w, h) {
            return Err(Error::InvalidInput(format!(
                "metrics: {name} image is {}x{}, the fused image {w}x{h}",
                p.width, p.height
            )));
        }
    }
    if w < 11 || h < 11 {
        return Err(Error::InvalidInput(format!(
            "metrics: images are {w}x{h}; SSIM's 11x11 window needs at least 11x11"
        )));
    }
    let valid: Vec<bool> = match mask {
        Some(m) => m.data.iter().map(|&v| v != 0).collect(),
        None => vec![true; w * h],
    };
    if !valid.iter().any(|&v| v) {
        return Err(Error::InvalidInput(
            "metrics: the mask selects no pixel".into(),
        ));
    }
    let (ssim_fa, ssim_fb) = ssim_pair_masked(fused, thermal, visible, &valid)?;
    Ok(FusionMetrics {
        en: entropy_masked(fused, &valid),
        sd: std_dev_masked(fused, &valid),
        sf: spatial_frequency_masked(fused, &valid),
        mi: mutual_information_masked(fused, thermal, &valid)
            + mutual_information_masked(fused, visible, &valid),
        scd: scd_masked(fused, thermal, visible, &valid),
        qabf: qabf_masked(thermal, visible, fused, &valid),
        ssim: ssim_fa + ssim_fb,
    })
}

fn all(img: &Gray8) -> Vec<bool> {
    vec![true; img.data.len()]
}

/// Shannon entropy (bits) of the 256-bin histogram.
pub fn entropy(img: &Gray8) -> f64 {
    entropy_masked(img, &all(img))
}

fn entropy_masked(img: &Gray8, valid: &[bool]) -> f64 {
    let mut hist = [0u64; 256];
    let mut n = 0u64;
    for (&v, &ok) in img.data.iter().zip(valid) {
        if ok {
            hist[v as usize] += 1;
            n += 1;
        }
    }
    h_of(&hist, n)
}

fn h_of(counts: &[u64], n: u64) -> f64 {
    let n = n as f64;
    counts
        .iter()
        .filter(|&&c| c > 0)
        .map(|&c| {
            let p = c as f64 / n;
            -p * p.log2()
        })
        .sum()
}

/// Population standard deviation.
pub fn std_dev(img: &Gray8) -> f64 {
    std_dev_masked(img, &all(img))
}

fn std_dev_masked(img: &Gray8, valid: &[bool]) -> f64 {
    let (m, v) = mean_var(
        img.data
            .iter()
            .zip(valid)
            .filter(|p| *p.1)
            .map(|p| *p.0 as f64),
    );
    let _ = m;
    v.sqrt()
}

fn mean_var(it: impl Iterator<Item = f64> + Clone) -> (f64, f64) {
    let (mut s, mut n) = (0.0, 0usize);
    for v in it.clone() {
        s += v;
        n += 1;
    }
    let m = s / n as f64;
    let var = it.map(|v| (v - m) * (v - m)).sum::<f64>() / n as f64;
    (m, var)
}

/// Spatial frequency, sqrt(RF² + CF²) with per-pair means.
pub fn spatial_frequency(img: &Gray8) -> f64 {
    spatial_frequency_masked(img, &all(img))
}

fn spatial_frequency_masked(img: &Gray8, valid: &[bool]) -> f64 {
    let (w, h) = (img.width, img.height);
    let d = |a: u8, b: u8| {
        let x = a as f64 - b as f64;
        x * x
    };
    let (mut rs, mut rn, mut cs, mut cn) = (0.0, 0usize, 0.0, 0usize);
    for y in 0..h {
        for x in 0..w {
            let i = y * w + x;
            if !valid[i] {
                continue;
            }
            if x > 0 && valid[i - 1] {
                rs += d(img.data[i], img.data[i - 1]);
                rn += 1;
            }
            if y > 0 && valid[i - w] {
                cs += d(img.data[i], img.data[i - w]);
                cn += 1;
            }
        }
    }
    let rf2 = if rn > 0 { rs / rn as f64 } else { 0.0 };
    let cf2 = if cn > 0 { cs / cn as f64 } else { 0.0 };
    (rf2 + cf2).sqrt()
}

/// Mutual information (bits) from the 256×256 joint histogram.
pub fn mutual_information(a: &Gray8, b: &Gray8) -> f64 {
    mutual_information_masked(a, b, &all(a))
}

fn mutual_information_masked(a: &Gray8, b: &Gray8, valid: &[bool]) -> f64 {
    let mut joint = vec![0u64; 256 * 256];
    let (mut ha, mut hb) = ([0u64; 256], [0u64; 256]);
    let mut n = 0u64;
    for ((&x, &y), &ok) in a.data.iter().zip(&b.data).zip(valid) {
        if ok {
            joint[x as usize * 256 + y as usize] += 1;
            ha[x as usize] += 1;
            hb[y as usize] += 1;
            n += 1;
        }
    }
    // MI = H(A) + H(B) − H(A, B): exact in the same histogram, and never negative beyond
    // rounding.
    (h_of(&ha, n) + h_of(&hb, n) - h_of(&joint, n)).max(0.0)
}

/// Sum of the correlations of differences (Aslantas & Bendes 2015).
pub fn scd(fused: &Gray8, a: &Gray8, b: &Gray8) -> f64 {
    scd_masked(fused, a, b, &all(fused))
}

fn scd_masked(f: &Gray8, a: &Gray8, b: &Gray8, valid: &[bool]) -> f64 {
    // corr(F − B, A) + corr(F − A, B), two passes (means, then centred sums) over the valid
    // pixels without materialising the differences.
    let px = || {
        f.data
            .iter()
            .zip(&a.data)
            .zip(&b.data)
            .zip(valid)
            .filter(|p| *p.1)
            .map(|(((&f, &a), &b), _)| (f as f64, a as f64, b as f64))
    };
    let (mut n, mut sfb, mut sfa, mut sa, mut sb) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for (f, a, b) in px() {
        n += 1.0;
        sfb += f - b;
        sfa += f - a;
        sa += a;
        sb += b;
    }
    let (mfb, mfa, ma, mb) = (sfb / n, sfa / n, sa / n, sb / n);
    let mut c1 = [0.0f64; 3];
    let mut c2 = [0.0f64; 3];
    for (f, a, b) in px() {
        let (x1, y1) = (f - b - mfb, a - ma);
        let (x2, y2) = (f - a - mfa, b - mb);
        c1[0] += x1 * y1;
        c1[1] += x1 * x1;
        c1[2] += y1 * y1;
        c2[0] += x2 * y2;
        c2[1] += x2 * x2;
        c2[2] += y2 * y2;
    }
    let r = |c: [f64; 3]| {
        let d = (c[1] * c[2]).sqrt();
        // A constant signal carries no correlation; 0 rather than NaN keeps the JSON numeric.
        if d > 0.0 {
            c[0] / d
        } else {
            0.0
        }
    };
    r(c1) + r(c2)
}

/// An image with one replicated pixel on every side, so 3×3 taps index without clamping.
struct Padded {
    w: usize,
    data: Vec<u8>,
}

impl Padded {
    fn new(img: &Gray8) -> Self {
        let (w, h) = (img.width, img.height);
        let pw = w + 2;
        let mut data = vec![0u8; pw * (h + 2)];
        if w > 0 && h > 0 {
            for (py, prow) in data.chunks_exact_mut(pw).enumerate() {
                let sy = py.saturating_sub(1).min(h - 1);
                for (px, v) in prow.iter_mut().enumerate() {
                    *v = img.data[sy * w + px.saturating_sub(1).min(w - 1)];
                }
            }
        }
        Padded { w: pw, data }
    }

    /// Sobel magnitude and orientation atan(gy/gx) of image row `y` into `g`, `a`.
    fn sobel_row(&self, y: usize, g: &mut [f64], a: &mut [f64]) {
        let pw = self.w;
        let (up, mid, dn) = (
            &self.data[y * pw..(y + 1) * pw],
            &self.data[(y + 1) * pw..(y + 2) * pw],
            &self.data[(y + 2) * pw..(y + 3) * pw],
        );
        for x in 0..pw - 2 {
            // Padded column x + 1 is image column x.
            let p = |r: &[u8], dx: usize| r[x + dx] as f64;
            let gx =
                (p(up, 2) + 2.0 * p(mid, 2) + p(dn, 2)) - (p(up, 0) + 2.0 * p(mid, 0) + p(dn, 0));
            let gy =
                (p(dn, 0) + 2.0 * p(dn, 1) + p(dn, 2)) - (p(up, 0) + 2.0 * p(up, 1) + p(up, 2));
            g[x] = (gx * gx + gy * gy).sqrt();
            a[x] = if gx == 0.0 {
                // atan(±∞); a flat pixel has weight 0, its angle is irrelevant
                std::f64::consts::FRAC_PI_2 * gy.signum()
            } else {
                (gy / gx).atan()
            };
        }
    }
}

/// Xydeas–Petrović edge-preservation score of `fused` from sources `a`, `b`.
pub fn qabf(a: &Gray8, b: &Gray8, fused: &Gray8) -> f64 {
    qabf_masked(a, b, fused, &all(fused))
}

fn qabf_masked(a: &Gray8, b: &Gray8, f: &Gray8, valid: &[bool]) -> f64 {
    const GG: f64 = 0.9994;
    const KG: f64 = -15.0;
    const SG: f64 = 0.5;
    const GA: f64 = 0.9879;
    const KA: f64 = -22.0;
    const SA: f64 = 0.8;
    let half_pi = std::f64::consts::FRAC_PI_2;
    let q = |gs: f64, as_: f64, gf: f64, af: f64| {
        let g = if gs == gf {
            1.0
        } else {
            gs.min(gf) / gs.max(gf)
        };
        let o = ((as_ - af).abs() - half_pi).abs() / half_pi;
        GG / (1.0 + (KG * (g - SG)).exp()) * GA / (1.0 + (KA * (o - SA)).exp())
    };
    let w = f.width;
    let (pa, pb, pf) = (Padded::new(a), Padded::new(b), Padded::new(f));
    // Edge maps are made a row at a time and consumed at once (no frame-sized buffers); sums
    // per row in parallel, then over rows in order: the same for any thread count.
    let rows: Vec<(f64, f64)> = (0..f.height)
        .into_par_iter()
        .map_init(
            || vec![0.0f64; 6 * w],
            |buf, y| {
                let (ga, rest) = buf.split_at_mut(w);
                let (aa, rest) = rest.split_at_mut(w);
                let (gb, rest) = rest.split_at_mut(w);
                let (ab, rest) = rest.split_at_mut(w);
                let (gf, af) = rest.split_at_mut(w);
                pa.sobel_row(y, ga, aa);
                pb.sobel_row(y, gb, ab);
                pf.sobel_row(y, gf, af);
                let (mut num, mut den) = (0.0, 0.0);
                for x in 0..w {
                    if !valid[y * w + x] {
                        continue;
                    }
                    num += q(ga[x], aa[x], gf[x], af[x]) * ga[x]
                        + q(gb[x], ab[x], gf[x], af[x]) * gb[x];
                    den += ga[x] + gb[x];
                }
                (num, den)
            },
        )
        .collect();
    let (num, den) = rows
        .iter()
        .fold((0.0, 0.0), |(n, d), &(a, b)| (n + a, d + b));
    // No edge anywhere in either source: nothing to preserve, nothing lost.
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// Normalised 11-tap Gaussian, σ = 1.5.
fn gauss11() -> [f64; 11] {
    let mut k = [0.0; 11];
    for (i, v) in k.iter_mut().enumerate() {
        let d = i as f64 - 5.0;
        *v = (-d * d / (2.0 * 1.5 * 1.5)).exp();
    }
    let s: f64 = k.iter().sum();
    k.map(|v| v / s)
}

/// Mean SSIM (Wang et al.) over all 11×11 windows inside the image.
pub fn ssim(a: &Gray8, b: &Gray8) -> Result<f64> {
    if (a.width, a.height) != (b.width, b.height) {
        return Err(Error::InvalidInput(format!(
            "ssim: sizes differ ({}x{} vs {}x{})",
            a.width, a.height, b.width, b.height
        )));
    }
    ssim_masked(a, b, &all(a))
}

fn ssim_masked(a: &Gray8, b: &Gray8, valid: &[bool]) -> Result<f64> {
    Ok(ssim_against(a, &[b], valid)?[0])
}

/// SSIM(F, A) and SSIM(F, B), sharing F's moments.
fn ssim_pair_masked(f: &Gray8, a: &Gray8, b: &Gray8, valid: &[bool]) -> Result<(f64, f64)> {
    let r = ssim_against(f, &[a, b], valid)?;
    Ok((r[0], r[1]))
}

#[inline]
fn sq(v: u8) -> f64 {
    let v = v as f64;
    v * v
}

/// Output rows per band: bands are filtered independently (each re-filters its 10 extra input
/// rows), so no frame-sized buffer is ever allocated.
const BAND: usize = 32;

/// Separable 'valid' Gaussian filtering of the moment `v(i)` for output rows y0..y0+n: each
/// output adds its 11 horizontal taps in order, then its 11 vertical taps in order.
fn filt11_band(
    w: usize,
    y0: usize,
    n: usize,
    k: &[f64; 11],
    v: impl Fn(usize) -> f64,
    tmp: &mut Vec<f64>,
    out: &mut Vec<f64>,
) {
    let ow = w - 10;
    tmp.clear();
    tmp.resize(ow * (n + 10), 0.0);
    let mut src = vec![0.0f64; w];
    for (r, row) in tmp.chunks_exact_mut(ow).enumerate() {
        let base = (y0 + r) * w;
        for (x, sv) in src.iter_mut().enumerate() {
            *sv = v(base + x);
        }
        // Tap-major: each output still adds its taps in order, the inner loop runs in lanes.
        for (t, kv) in k.iter().enumerate() {
            for (o, &sv) in row.iter_mut().zip(&src[t..]) {
                *o += kv * sv;
            }
        }
    }
    out.clear();
    out.resize(ow * n, 0.0);
    for (y, row) in out.chunks_exact_mut(ow).enumerate() {
        for (t, kv) in k.iter().enumerate() {
            let r = &tmp[(y + t) * ow..(y + t + 1) * ow];
            for (o, &tv) in row.iter_mut().zip(r) {
                *o += kv * tv;
            }
        }
    }
}

/// Mean SSIM of `x` against each of `ys` over the 11×11 windows whose pixels are all valid.
/// Bands run in parallel; their sums are added in band order, so the result does not depend
/// on the thread count.
fn ssim_against(x: &Gray8, ys: &[&Gray8], valid: &[bool]) -> Result<Vec<f64>> {
    let (w, h) = (x.width, x.height);
    if w < 11 || h < 11 {
        return Err(Error::InvalidInput(format!(
            "ssim: {w}x{h} is smaller than the 11x11 window"
        )));
    }
    let k = gauss11();
    let (ow, oh) = (w - 10, h - 10);
    // Invalid pixels per window from a summed-area table (skipped when all are valid).
    let all_valid = valid.iter().all(|&v| v);
    let sw = w + 1;
    let mut bad = Vec::new();
    if !all_valid {
        bad = vec![0u32; sw * (h + 1)];
        for yy in 0..h {
            let mut row = 0u32;
            for xx in 0..w {
                row += !valid[yy * w + xx] as u32;
                bad[(yy + 1) * sw + xx + 1] = bad[yy * sw + xx + 1] + row;
            }
        }
    }
    let window_ok = |wx: usize, wy: usize| {
        all_valid || {
            let (x1, y1) = (wx + 11, wy + 11);
            bad[y1 * sw + x1] + bad[wy * sw + wx] - bad[wy * sw + x1] - bad[y1 * sw + wx] == 0
        }
    };
    let c1 = (0.01f64 * 255.0).powi(2);
    let c2 = (0.03f64 * 255.0).powi(2);
    let bands: Vec<Vec<(f64, usize)>> = (0..oh.div_ceil(BAND))
        .into_par_iter()
        .map(|bi| {
            let y0 = bi * BAND;
            let n = BAND.min(oh - y0);
            let mut tmp = Vec::new();
            let (mut mu_x, mut xx, mut mu_y, mut yy, mut xy) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
            filt11_band(w, y0, n, &k, |i| x.data[i] as f64, &mut tmp, &mut mu_x);
            filt11_band(w, y0, n, &k, |i| sq(x.data[i]), &mut tmp, &mut xx);
            ys.iter()
                .map(|y| {
                    filt11_band(w, y0, n, &k, |i| y.data[i] as f64, &mut tmp, &mut mu_y);
                    filt11_band(w, y0, n, &k, |i| sq(y.data[i]), &mut tmp, &mut yy);
                    let xyf = |i: usize| x.data[i] as f64 * y.data[i] as f64;
                    filt11_band(w, y0, n, &k, xyf, &mut tmp, &mut xy);
                    let (mut s, mut cnt) = (0.0, 0usize);
                    for r in 0..n {
                        for wx in 0..ow {
                            if !window_ok(wx, y0 + r) {
                                continue;
                            }
                            let i = r * ow + wx;
                            let (ma, mb) = (mu_x[i], mu_y[i]);
                            let va = xx[i] - ma * ma;
                            let vb = yy[i] - mb * mb;
                            let cov = xy[i] - ma * mb;
                            s += ((2.0 * ma * mb + c1) * (2.0 * cov + c2))
                                / ((ma * ma + mb * mb + c1) * (va + vb + c2));
                            cnt += 1;
                        }
                    }
                    (s, cnt)
                })
                .collect()
        })
        .collect();
    (0..ys.len())
        .map(|j| {
            let (s, n) = bands
                .iter()
                .fold((0.0, 0usize), |(s, n), b| (s + b[j].0, n + b[j].1));
            if n == 0 {
                Err(Error::InvalidInput(
                    "ssim: no 11x11 window lies wholly inside the mask".into(),
                ))
            } else {
                Ok(s / n as f64)
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn img(w: usize, h: usize, mut f: impl FnMut(usize, usize) -> u8) -> Gray8 {
        let mut p = Gray8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                p.set(x, y, f(x, y));
            }
        }
        p
    }

    /// Deterministic pseudo-random bytes.
    fn noise(w: usize, h: usize, seed: u64) -> Gray8 {
        let mut s = seed;
        img(w, h, |_, _| {
            s ^= s << 13;
            s ^= s >> 7;
            s ^= s << 17;
            (s >> 24) as u8
        })
    }

    #[test]
    fn entropy_two_level_half_half_is_one_bit() {
        let a = img(16, 16, |x, _| if x < 8 { 10 } else { 200 });
        assert!((entropy(&a) - 1.0).abs() < 1e-12);
        assert_eq!(entropy(&img(16, 16, |_, _| 7)), 0.0);
        // four equally likely levels: 2 bits
        let q = img(16, 16, |x, y| ((x / 8) * 2 + y / 8) as u8 * 50);
        assert!((entropy(&q) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn sd_and_sf_hand_computed() {
        // columns alternate 0, 10: mean 5, every pixel 5 away -> SD 5
        let a = img(4, 3, |x, _| if x % 2 == 0 { 0 } else { 10 });
        assert!((std_dev(&a) - 5.0).abs() < 1e-12);
        // every horizontal pair differs by 10 (RF² = 100), vertical pairs by 0 -> SF 10
        assert!((spatial_frequency(&a) - 10.0).abs() < 1e-12);
        // rows 0, 3, 6: vertical diffs 3 -> CF² = 9; SF = 3
        let b = img(5, 3, |_, y| (3 * y) as u8);
        assert!((spatial_frequency(&b) - 3.0).abs() < 1e-12);
    }

    #[test]
    fn mi_of_identical_is_entropy_and_of_independent_is_near_zero() {
        let a = noise(128, 128, 1);
        assert!((mutual_information(&a, &a) - entropy(&a)).abs() < 1e-9);
        // checker vs stripes, exactly independent: MI = 0
        let c = img(16, 16, |x, _| if x % 2 == 0 { 0 } else { 255 });
        let d = img(16, 16, |_, y| if y % 2 == 0 { 0 } else { 255 });
        assert!(mutual_information(&c, &d).abs() < 1e-12);
        // two independent noise images: only the small-sample bias of a 256x256 histogram
        // over 16 384 pixels remains, far below the 8 bits they share with themselves
        let mi = mutual_information(&a, &noise(128, 128, 7));
        assert!(mi < entropy(&a) / 2.0, "{mi}");
    }

    #[test]
    fn ssim_identical_is_one_and_drops_with_noise() {
        let a = noise(32, 24, 3);
        assert!((ssim(&a, &a).unwrap() - 1.0).abs() < 1e-12);
        let b = noise(32, 24, 4);
        assert!(ssim(&a, &b).unwrap() < 0.2);
        assert!(ssim(&Gray8::new(10, 40), &Gray8::new(10, 40)).is_err());
    }

    #[test]
    fn qabf_of_image_with_itself_is_the_unnormalised_maximum() {
        let a = img(32, 32, |x, y| {
            ((x * 7 + y * 3) % 256) as u8 ^ ((x * y) as u8)
        });
        let q = qabf(&a, &a, &a);
        let max = 0.9994 / (1.0 + (-15.0f64 * 0.5).exp()) * 0.9879 / (1.0 + (-22.0f64 * 0.2).exp());
        assert!((q - max).abs() < 1e-12, "{q} vs {max}");
        // a flat fused image loses every edge
        assert!(qabf(&a, &a, &Gray8::new(32, 32)) < 0.01);
    }

    #[test]
    fn scd_signs() {
        let a = noise(20, 20, 5);
        let b = noise(20, 20, 6);
        let f = img(20, 20, |x, y| {
            ((a.get(x, y) as u16 + b.get(x, y) as u16) / 2) as u8
        });
        let s = scd(&f, &a, &b);
        // the average keeps half of each source's independent part: both correlations ≈ 0.7
        assert!(s > 1.2 && s < 1.6, "{s}");
    }

    #[test]
    fn size_mismatch_and_mask() {
        let a = noise(20, 20, 1);
        let b = noise(21, 20, 2);
        let e = fusion_metrics(&a, &a, &b).unwrap_err();
        assert!(
            matches!(&e, Error::InvalidInput(m) if m.contains("visible")),
            "{e}"
        );
        let full = fusion_metrics(&a, &a, &a).unwrap();
        let ones = img(20, 20, |_, _| 1);
        let m = fusion_metrics_masked(&a, &a, &a, Some(&ones)).unwrap();
        assert_eq!(full, m);
        // masking out the right half changes EN/SD, still scores SSIM 2 for identical inputs
        let half = img(20, 20, |x, _| (x < 14) as u8);
        let h = fusion_metrics_masked(&a, &a, &a, Some(&half)).unwrap();
        assert!((h.ssim - 2.0).abs() < 1e-12 && h.en != full.en);
        assert!(fusion_metrics_masked(&a, &a, &a, Some(&Gray8::new(20, 20))).is_err());
    }
}
