//! Registration accuracy: synthetic pairs with a known homography, and the scores of
//! `irfuse eval-register` (correct@1/3/5 px, median corner error, false-success rate).
pub mod bench;
pub mod crossmodal;
pub mod nmi;
pub mod xmodal;

use crate::geometry::{Homography, Point};
use crate::image::{Gray8, Rgb8};
use crate::rng::SplitMix64;
use crate::{Error, Result};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// TRUTH.json: image pairs with the homography mapping `src` pixels to `dst` pixels. Paths are
/// relative to the JSON file's folder.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct TruthSet {
    pub pairs: Vec<TruthPair>,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct TruthPair {
    pub src: String,
    pub dst: String,
    pub homography: [[f64; 3]; 3],
    /// The camera pair's known scale ratio (RGB px per thermal px), when the set records it:
    /// `eval-register` gives it to the dense registration as `--scale-hint` would.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub scale_hint: Option<f64>,
    /// The subset the pair belongs to (scene type: `tno`, `lowlight`, `wrong-scene`...), for
    /// per-subset tables (`eval-register --modes`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub subset: Option<String>,
    /// `tuning` or `heldout` (`docs/xmodal_split.txt`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub part: Option<String>,
    /// A camera prior near the truth (for `--modes prior`): the truth off by a few percent.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub prior: Option<[[f64; 3]; 3]>,
    /// No true alignment exists (thermal of one scene, visible of another): any claimed success
    /// is a false one; `homography` is meaningless.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub no_truth: bool,
    /// Where the pair came from (scene, derivation and draw, e.g. `tno/03~lowtexture#0`), for
    /// reading a log: `eval-register --modes` prints it beside the file name.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub origin: Option<String>,
}

impl TruthSet {
    pub fn load(path: &Path) -> Result<TruthSet> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let set: TruthSet = serde_json::from_str(&text)
            .map_err(|e| Error::InvalidInput(format!("{}: {e}", path.display())))?;
        if set.pairs.is_empty() {
            return Err(Error::InvalidInput(format!("{}: no pairs", path.display())));
        }
        Ok(set)
    }

    /// Writes the set as `dir/TRUTH.json` (atomically).
    pub fn write(&self, dir: &Path) -> Result<()> {
        let json =
            serde_json::to_string_pretty(self).map_err(|e| Error::Processing(e.to_string()))?;
        crate::io::write::write_bytes_atomic(&dir.join("TRUTH.json"), json.as_bytes())
    }
}

pub use crate::geometry::ErrorUnit;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct PairScore {
    pub src: String,
    pub dst: String,
    /// "features", "prior", "features+prior" or "failed".
    pub registration: String,
    /// Mean corner error of the returned H (also for failures that returned one; else null).
    pub error_px: Option<f64>,
    pub inliers: usize,
    pub ms: f64,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EvalSummary {
    pub pairs: usize,
    pub unit: ErrorUnit,
    pub registered: usize,
    /// Shares of all pairs whose registration succeeded with an error within 1, 3, 5 px.
    pub correct_at_1: f64,
    pub correct_at_3: f64,
    pub correct_at_5: f64,
    /// Median error over the successful registrations (null when none succeeded).
    pub median_error_px: Option<f64>,
    /// Share of all pairs reported as a success with an error above `false_success_px`.
    pub false_success_rate: f64,
    pub false_success_px: f64,
    pub median_ms: f64,
    pub scores: Vec<PairScore>,
}

pub fn summarise(scores: Vec<PairScore>, unit: ErrorUnit, false_success_px: f64) -> EvalSummary {
    let n = scores.len().max(1) as f64;
    let ok: Vec<f64> = scores
        .iter()
        .filter(|s| s.registration != "failed")
        .map(|s| s.error_px.unwrap_or(f64::INFINITY))
        .collect();
    let within = |t: f64| ok.iter().filter(|&&e| e <= t).count() as f64 / n;
    let mut sorted = ok.clone();
    sorted.sort_by(|a, b| a.total_cmp(b));
    let mut ms: Vec<f64> = scores.iter().map(|s| s.ms).collect();
    ms.sort_by(|a, b| a.total_cmp(b));
    EvalSummary {
        pairs: scores.len(),
        unit,
        registered: ok.len(),
        correct_at_1: within(1.0),
        correct_at_3: within(3.0),
        correct_at_5: within(5.0),
        median_error_px: (!sorted.is_empty()).then(|| sorted[sorted.len() / 2]),
        false_success_rate: ok.iter().filter(|&&e| e > false_success_px).count() as f64 / n,
        false_success_px,
        median_ms: if ms.is_empty() { 0.0 } else { ms[ms.len() / 2] },
        scores,
    }
}

/// How synthetic pairs are drawn (`irfuse synth-pairs`).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct SynthOptions {
    /// Each corner moves by up to this fraction of the image size in x and in y.
    pub corner_jitter: f64,
    /// Rotation about the image centre, up to ± this many degrees.
    pub max_rotation_deg: f64,
    /// Gain drawn from [1 − g, 1 + g].
    pub gain: f64,
    /// Gamma drawn from [1/(1 + g), 1 + g].
    pub gamma: f64,
    /// Gaussian noise σ in gray levels, drawn from [0, noise].
    pub noise: f64,
    pub seed: u64,
}

impl Default for SynthOptions {
    fn default() -> Self {
        SynthOptions {
            corner_jitter: 0.2,
            max_rotation_deg: 20.0,
            gain: 0.25,
            gamma: 0.4,
            noise: 6.0,
            seed: 2024,
        }
    }
}

/// A random homography for an image of `size`: a rotation about the centre followed by moving the
/// four corners independently.
pub fn random_homography(
    size: (usize, usize),
    opts: &SynthOptions,
    rng: &mut SplitMix64,
) -> Homography {
    let (w, h) = (size.0 as f64 - 1.0, size.1 as f64 - 1.0);
    let mut uni = |a: f64| (rng.next_f64() * 2.0 - 1.0) * a;
    let theta = uni(opts.max_rotation_deg).to_radians();
    let (cx, cy) = (w / 2.0, h / 2.0);
    let (s, c) = theta.sin_cos();
    let rot = Homography::new(
        c,
        -s,
        cx - c * cx + s * cy,
        s,
        c,
        cy - s * cx - c * cy,
        0.0,
        0.0,
        1.0,
    );
    let src = [
        Point::new(0.0, 0.0),
        Point::new(w, 0.0),
        Point::new(w, h),
        Point::new(0.0, h),
    ];
    let dst: Vec<Point> = src
        .iter()
        .map(|p| {
            Point::new(
                p.x + uni(opts.corner_jitter * w),
                p.y + uni(opts.corner_jitter * h),
            )
        })
        .collect();
    let jitter = crate::geometry::dlt(&src, &dst).unwrap_or_else(Homography::identity);
    let hm = jitter * rot;
    hm / hm[(2, 2)]
}

/// Warps `img` by `h` into a frame of the same size, then applies gain, gamma and noise.
pub fn synth_pair(
    img: &Rgb8,
    h: &Homography,
    opts: &SynthOptions,
    rng: &mut SplitMix64,
) -> Result<Rgb8> {
    let inv = h
        .inverse_f32()
        .ok_or_else(|| Error::Processing("singular synthetic homography".into()))?;
    let (w, hh) = (img.width, img.height);
    let mut out = Rgb8::new(w, hh);
    let gain = 1.0 + (rng.next_f64() * 2.0 - 1.0) * opts.gain;
    let g = 1.0 + opts.gamma;
    let gamma = (1.0 / g).powf(1.0 - 2.0 * rng.next_f64());
    let sigma = rng.next_f64() * opts.noise;
    let lut: Vec<f64> = (0..256)
        .map(|v| 255.0 * (v as f64 / 255.0).powf(gamma) * gain)
        .collect();
    for ch in 0..3 {
        let plane = Gray8::from_vec(
            w,
            hh,
            img.data.iter().skip(ch).step_by(3).copied().collect(),
        );
        let (warped, _) = crate::cpu::warp::warp_bilinear(&plane, &inv, w, hh);
        for (i, &v) in warped.data.iter().enumerate() {
            out.data[i * 3 + ch] = v;
        }
    }
    for px in out.data.chunks_exact_mut(3) {
        let n = rng.gaussian() * sigma;
        for v in px.iter_mut() {
            *v = (lut[*v as usize] + n).round().clamp(0.0, 255.0) as u8;
        }
    }
    Ok(out)
}

/// Writes `count` synthetic pairs drawn from `images` into `out_dir` with their TRUTH.json.
pub fn write_synth_set(
    images: &[std::path::PathBuf],
    out_dir: &Path,
    count: usize,
    opts: &SynthOptions,
) -> Result<TruthSet> {
    if images.is_empty() {
        return Err(Error::InvalidInput("no source images given".into()));
    }
    std::fs::create_dir_all(out_dir).map_err(|e| Error::io(out_dir, e))?;
    let mut rng = SplitMix64::new(opts.seed);
    let mut pairs = Vec::with_capacity(count);
    let loaded: Vec<Rgb8> = images
        .iter()
        .map(|p| crate::io::read::load_rgb(p))
        .collect::<Result<_>>()?;
    for i in 0..count {
        let k = i % images.len();
        let img = &loaded[k];
        let h = random_homography((img.width, img.height), opts, &mut rng);
        let warped = synth_pair(img, &h, opts, &mut rng)?;
        let (src_name, dst_name) = (format!("{i:03}_src.png"), format!("{i:03}_dst.png"));
        crate::io::write::write_image_atomic(&out_dir.join(&src_name), img)?;
        crate::io::write::write_image_atomic(&out_dir.join(&dst_name), &warped)?;
        pairs.push(TruthPair {
            src: src_name,
            dst: dst_name,
            homography: h.rows(),
            ..TruthPair::default()
        });
    }
    let set = TruthSet { pairs };
    set.write(out_dir)?;
    Ok(set)
}
