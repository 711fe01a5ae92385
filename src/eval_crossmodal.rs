//! Cross-modal test pairs with an exact truth: registered infrared/visible pairs (TNO), the
//! infrared image shrunk by 1.5–3× (a thermal camera's lower resolution), cropped to 90% of the
//! field of view and moved by a random homography (corners ±4%, rotation ±3°).
//!
//! The thermal pixel p shows infrared pixel `H·p`, with H = A · C · G: G the random homography
//! (thermal frame → itself), C the centring offset of the crop, A the scaling from the shrunk to
//! the full frame (`x_full = f·(x + 0.5) − 0.5`, pixel centres at integers). Since the infrared
//! and visible images are registered, H is also the truth thermal px → visible px. Each thermal
//! pixel is sampled from the infrared image blurred by σ = 0.5·f (so shrinking does not alias),
//! bilinearly, clamped to the edge where the moved frame leaves the image.
use crate::eval::{random_homography, PairScore, SynthOptions, TruthPair, TruthSet};
use crate::geometry::Homography;
use crate::image::Gray8;
use crate::rng::SplitMix64;
use crate::{Error, Result};
use std::path::Path;

/// The TNO pairs are registered only to a few pixels: at full resolution the best integer shift
/// of the visible image against the infrared one is (2, 7) px on pair 01, (0, −8) on 22, and so
/// on — as much as 5 thermal pixels after shrinking, more than the 3 px target. Two independent
/// criteria were searched over ±15 px at full resolution (`docs/CROSSMODAL.md`, "Truth"):
/// normalised mutual information of the intensities (32 bins, σ = 1 blur) and the correlation of
/// the orientation fields (σ = 2). Where they agree within 2 px in x and y the MI shift (listed
/// here) corrects the truth: infrared pixel x shows what visible pixel x + (dx, dy) shows; the
/// pair is `verified`. Elsewhere the published registration is kept (shift 0) and the pair is not
/// verified: its truth may be off by several pixels, so its errors are reported but the accuracy
/// target is asserted on verified pairs only.
pub const TNO_SHIFTS: [(&str, f64, f64, bool); 25] = [
    ("01", 2.0, 7.0, true),
    ("02", 11.0, 1.0, false),
    ("03", -1.0, -8.0, false),
    ("04", 0.0, -4.0, false),
    ("05", -1.0, 0.0, true),
    ("06", 9.0, -11.0, false),
    ("07", 0.0, 0.0, true),
    ("08", -3.0, 1.0, true),
    ("09", 1.0, 15.0, false),
    ("10", 0.0, 2.0, true),
    ("11", -3.0, -2.0, true),
    ("12", -2.0, -4.0, true),
    ("13", -2.0, -9.0, false),
    ("14", -1.0, 0.0, true),
    ("15", -3.0, -3.0, true),
    ("16", 0.0, 1.0, false),
    ("17", -3.0, 2.0, true),
    ("18", -4.0, 1.0, true),
    ("19", 5.0, 3.0, true),
    ("20", -11.0, -15.0, false),
    ("21", -1.0, 0.0, true),
    ("22", 0.0, -8.0, true),
    ("23", 2.0, 4.0, true),
    ("24", 6.0, -4.0, true),
    ("25", 1.0, -1.0, true),
];

/// The truth correction of a TNO pair: (dx, dy, verified); (0, 0, false) for unknown names.
pub fn tno_correction(name: &str) -> (f64, f64, bool) {
    TNO_SHIFTS
        .iter()
        .find(|(n, ..)| *n == name)
        .map_or((0.0, 0.0, false), |&(_, dx, dy, ok)| {
            if ok {
                (dx, dy, true)
            } else {
                (0.0, 0.0, false)
            }
        })
}

#[derive(Clone, Debug, PartialEq)]
pub struct CrossModalOptions {
    pub seed: u64,
    /// Shrink factor drawn uniformly from this range (also the truth's scale, dst px per src px).
    pub shrink: (f64, f64),
    pub corner_jitter: f64,
    pub max_rotation_deg: f64,
    /// Share of the shrunk frame the thermal image keeps (a narrower field of view).
    pub crop: f64,
    /// Random draws per image pair.
    pub draws: usize,
}

impl Default for CrossModalOptions {
    fn default() -> Self {
        CrossModalOptions {
            seed: 7,
            shrink: (1.5, 3.0),
            corner_jitter: 0.04,
            max_rotation_deg: 3.0,
            crop: 0.9,
            draws: 1,
        }
    }
}

/// One generated pair: `thermal` (src) onto `visible` (dst), `truth` thermal px → visible px.
#[derive(Clone, Debug)]
pub struct CrossModalPair {
    pub name: String,
    pub thermal: Gray8,
    pub visible: Gray8,
    pub truth: Homography,
    pub shrink: f64,
    /// Whether the truth was verified (see [`TNO_SHIFTS`]).
    pub verified: bool,
}

/// Loads the registered pairs `dir/ir/NN.png`, `dir/vi/NN.png` as gray, sorted by name.
pub fn load_registered(dir: &Path) -> Result<Vec<(String, Gray8, Gray8)>> {
    let ir_dir = dir.join("ir");
    let mut names: Vec<String> = std::fs::read_dir(&ir_dir)
        .map_err(|e| Error::io(&ir_dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    names.sort();
    let mut out = Vec::with_capacity(names.len());
    for n in names {
        let ir = crate::io::read::load_rgb(&ir_dir.join(&n))?;
        let vi = crate::io::read::load_rgb(&dir.join("vi").join(&n))?;
        if (ir.width, ir.height) != (vi.width, vi.height) {
            return Err(Error::InvalidInput(format!("{n}: ir and vi sizes differ")));
        }
        out.push((
            n.trim_end_matches(".png").to_string(),
            crate::cpu::gray::gray_of(&ir),
            crate::cpu::gray::gray_of(&vi),
        ));
    }
    if out.is_empty() {
        return Err(Error::InvalidInput(format!("{}: no pairs", dir.display())));
    }
    Ok(out)
}

/// Bilinear sample of an f32 image at (u, v), clamped to the edge.
fn sample(img: &[f32], w: usize, h: usize, u: f64, v: f64) -> f64 {
    let u = u.clamp(0.0, (w - 1) as f64);
    let v = v.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (u.floor() as usize, v.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (u - x0 as f64, v - y0 as f64);
    let p = |x: usize, y: usize| img[y * w + x] as f64;
    let top = p(x0, y0) + fx * (p(x1, y0) - p(x0, y0));
    let bot = p(x0, y1) + fx * (p(x1, y1) - p(x0, y1));
    top + fy * (bot - top)
}

/// Generates one pair from a registered (ir, vi) pair (module doc).
pub fn make_pair(
    name: &str,
    ir: &Gray8,
    vi: &Gray8,
    opts: &CrossModalOptions,
    rng: &mut SplitMix64,
) -> CrossModalPair {
    let f = opts.shrink.0 + rng.next_f64() * (opts.shrink.1 - opts.shrink.0);
    let (sw, sh) = (ir.width as f64 / f, ir.height as f64 / f);
    let tw = ((opts.crop * sw).round() as usize).max(8);
    let th = ((opts.crop * sh).round() as usize).max(8);
    let synth = SynthOptions {
        corner_jitter: opts.corner_jitter,
        max_rotation_deg: opts.max_rotation_deg,
        ..SynthOptions::default()
    };
    let g = random_homography((tw, th), &synth, rng);
    let (ox, oy) = ((sw - tw as f64) / 2.0, (sh - th as f64) / 2.0);
    let c = Homography::new(1.0, 0.0, ox, 0.0, 1.0, oy, 0.0, 0.0, 1.0);
    let a = Homography::new(f, 0.0, 0.5 * f - 0.5, 0.0, f, 0.5 * f - 0.5, 0.0, 0.0, 1.0);
    let ir_truth = a * c * g;
    let ir_truth = ir_truth / ir_truth[(2, 2)];
    let (dx, dy, verified) = tno_correction(name.split('#').next().unwrap_or(name));
    let shift = Homography::new(1.0, 0.0, dx, 0.0, 1.0, dy, 0.0, 0.0, 1.0);
    let truth = shift * ir_truth;
    let blurred = crate::dense::field::blur(ir, (0.5 * f) as f32);
    let mut thermal = Gray8::new(tw, th);
    for y in 0..th {
        for x in 0..tw {
            let (xf, yf) = (x as f64, y as f64);
            let t = &ir_truth;
            let w = t[(2, 0)] * xf + t[(2, 1)] * yf + t[(2, 2)];
            let u = (t[(0, 0)] * xf + t[(0, 1)] * yf + t[(0, 2)]) / w;
            let v = (t[(1, 0)] * xf + t[(1, 1)] * yf + t[(1, 2)]) / w;
            let val = sample(&blurred, ir.width, ir.height, u, v);
            thermal.data[y * tw + x] = (val + 0.5).floor().clamp(0.0, 255.0) as u8;
        }
    }
    CrossModalPair {
        name: name.to_string(),
        thermal,
        visible: vi.clone(),
        truth,
        shrink: f,
        verified,
    }
}

/// The whole set: `opts.draws` pairs per registered pair, one seeded stream for all.
pub fn make_set(
    registered: &[(String, Gray8, Gray8)],
    opts: &CrossModalOptions,
) -> Vec<CrossModalPair> {
    let mut rng = SplitMix64::new(opts.seed);
    let mut out = Vec::new();
    for d in 0..opts.draws.max(1) {
        for (name, ir, vi) in registered {
            let label = if opts.draws > 1 {
                format!("{name}#{d}")
            } else {
                name.clone()
            };
            out.push(make_pair(&label, ir, vi, opts, &mut rng));
        }
    }
    out
}

/// Writes the set as `NNN_thermal.png`, `NNN_visible.png` and `TRUTH.json` (the format of
/// `irfuse eval-register`, src = thermal), for the OpenCV comparison script.
pub fn write_set(pairs: &[CrossModalPair], dir: &Path) -> Result<TruthSet> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Vec::with_capacity(pairs.len());
    for (i, p) in pairs.iter().enumerate() {
        let (s, d) = (format!("{i:03}_thermal.png"), format!("{i:03}_visible.png"));
        crate::io::write::write_gray_atomic(&dir.join(&s), &p.thermal)?;
        crate::io::write::write_gray_atomic(&dir.join(&d), &p.visible)?;
        out.push(TruthPair {
            src: s,
            dst: d,
            homography: crate::report::matrix_rows(&p.truth),
            scale_hint: Some(p.shrink),
        });
    }
    let set = TruthSet { pairs: out };
    let json = serde_json::to_string_pretty(&set).map_err(|e| Error::Processing(e.to_string()))?;
    crate::io::write::write_bytes_atomic(&dir.join("TRUTH.json"), json.as_bytes())?;
    Ok(set)
}

/// A score in thermal pixels; `success` is what the method reported, `est` what it returned.
pub fn score(
    pair: &CrossModalPair,
    method: &str,
    est: Option<&Homography>,
    success: bool,
    inliers: usize,
    ms: f64,
) -> PairScore {
    let error_px = est.map(|h| {
        crate::eval::corner_error(
            h,
            &pair.truth,
            (pair.thermal.width, pair.thermal.height),
            crate::eval::ErrorUnit::Src,
        )
    });
    PairScore {
        src: pair.name.clone(),
        dst: method.to_string(),
        registration: if success {
            method.to_string()
        } else {
            "failed".into()
        },
        error_px,
        inliers,
        ms,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn truth_maps_thermal_pixels_onto_the_infrared_content() {
        // A horizontal ramp: the thermal value at p must be the ramp at the x of H·p.
        let (w, h) = (120, 90);
        let ir = Gray8::from_vec(w, h, (0..w * h).map(|i| (i % w) as u8 * 2).collect());
        let mut rng = SplitMix64::new(3);
        let p = make_pair("t", &ir, &ir, &CrossModalOptions::default(), &mut rng);
        assert!(p.shrink >= 1.5 && p.shrink <= 3.0);
        let (x, y) = (p.thermal.width / 2, p.thermal.height / 2);
        let q =
            crate::geometry::transfer(&p.truth, &crate::geometry::Point::new(x as f64, y as f64))
                .unwrap();
        let got = p.thermal.get(x, y) as f64;
        assert!((got - 2.0 * q.x).abs() <= 1.5, "{got} vs {}", 2.0 * q.x);
    }
}
