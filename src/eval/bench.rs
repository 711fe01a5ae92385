//! `irfuse bench`: the whole pipeline over N frame pairs, per-stage medians and pairs/s.
//! Decoding is outside the timed region so backends are compared on the engine's own work.
use crate::eval::{random_homography, SynthOptions};
use crate::image::{Gray8, Rgb8};
use crate::pipeline::{ComposeOptions, Pipeline, RegisterOptions};
use crate::rng::SplitMix64;
use crate::{Error, Result};
use std::time::Instant;

/// A frame pair ready for the engine.
pub struct BenchPair {
    pub thermal: Gray8,
    pub rgb: Rgb8,
}

/// Builds a pair of the requested sizes from a real photo: the RGB frame is the photo resampled to
/// `rgb_size`, the thermal frame a moved, shrunk copy at `thermal_size` (a real registration task).
pub fn generated_pair(
    photo: &Rgb8,
    thermal_size: (usize, usize),
    rgb_size: (usize, usize),
    seed: u64,
) -> Result<BenchPair> {
    let rgb = resize_rgb(photo, rgb_size.0, rgb_size.1);
    let gray = crate::cpu::gray::gray_of(&rgb);
    let mut rng = SplitMix64::new(seed);
    let opts = SynthOptions {
        corner_jitter: 0.05,
        max_rotation_deg: 3.0,
        ..Default::default()
    };
    // Thermal px -> RGB px: a scale-up to the RGB frame, then a small random motion.
    let s = crate::geometry::Homography::new(
        rgb_size.0 as f64 / thermal_size.0 as f64,
        0.0,
        0.0,
        0.0,
        rgb_size.1 as f64 / thermal_size.1 as f64,
        0.0,
        0.0,
        0.0,
        1.0,
    );
    let h = random_homography(rgb_size, &opts, &mut rng) * s;
    // Sample the RGB frame at the thermal pixels: H maps thermal -> RGB, so warp with H itself.
    let fwd = h
        .to_f32()
        .ok_or_else(|| Error::Processing("non-finite bench homography".into()))?;
    let (thermal, _) = crate::cpu::warp::warp_bilinear(&gray, &fwd, thermal_size.0, thermal_size.1);
    Ok(BenchPair { thermal, rgb })
}

fn resize_rgb(img: &Rgb8, w: usize, h: usize) -> Rgb8 {
    let mut out = Rgb8::new(w, h);
    for ch in 0..3 {
        let plane = Gray8::from_vec(
            img.width,
            img.height,
            img.data.iter().skip(ch).step_by(3).copied().collect(),
        );
        let r = crate::cpu::resize::resize_bilinear(&plane, w, h);
        for (i, &v) in r.data.iter().enumerate() {
            out.data[i * 3 + ch] = v;
        }
    }
    out
}

#[derive(Clone, Debug, serde::Serialize)]
pub struct BenchResult {
    pub backend: String,
    pub adapter: String,
    pub pairs: usize,
    pub registered: usize,
    /// Median milliseconds per stage over all runs. Keys `gpu_<stage>` hold device time from GPU
    /// timestamp queries (pyramid, fast, nms, smooth, orient, describe, warp, …) where available.
    pub median_ms: std::collections::BTreeMap<String, f64>,
    pub pairs_per_s: f64,
}

/// Runs every pair `repeats` times (after one warm-up run) and reports medians.
pub fn run(
    pipeline: &Pipeline,
    pairs: &[BenchPair],
    repeats: usize,
    ropts: &RegisterOptions,
    copts: &ComposeOptions,
) -> Result<BenchResult> {
    if pairs.is_empty() {
        return Err(Error::InvalidInput("no pairs to benchmark".into()));
    }
    let mut samples: std::collections::BTreeMap<String, Vec<f64>> = Default::default();
    let mut registered = 0;
    for p in pairs {
        for r in 0..repeats + 1 {
            let t = Instant::now();
            // The RGB frame's gray conversion runs on the backend, as in `fuse::fuse_frames`.
            let rgb_gray = pipeline.backend().gray(&p.rgb)?;
            let reg = pipeline.register(&p.thermal, &rgb_gray, ropts);
            let (reg, ok) = match reg {
                Ok(reg) => (reg, true),
                Err(f) => (*f.partial, false),
            };
            let t_reg = t.elapsed().as_secs_f64() * 1e3;
            let t2 = Instant::now();
            pipeline.compose(&p.thermal, &p.rgb, &reg.homography, copts)?;
            let t_comp = t2.elapsed().as_secs_f64() * 1e3;
            // Device time per GPU stage over this run (register + compose); empty on the CPU.
            let gpu_stages = pipeline.backend().stage_timings();
            if r == 0 {
                registered += ok as usize;
                continue;
            }
            let tm = &reg.timings;
            for (k, v) in [
                ("detect", tm.detect),
                ("describe", tm.describe),
                ("match", tm.matching),
                ("homography", tm.homography),
                ("register", t_reg),
                ("warp_blend", t_comp),
                ("total", t_reg + t_comp),
            ] {
                samples.entry(k.to_string()).or_default().push(v);
            }
            for (stage, v) in gpu_stages {
                samples.entry(format!("gpu_{stage}")).or_default().push(v);
            }
        }
    }
    let median_ms: std::collections::BTreeMap<String, f64> = samples
        .into_iter()
        .map(|(k, mut v)| {
            v.sort_by(|a, b| a.total_cmp(b));
            (k, v[v.len() / 2])
        })
        .collect();
    let total = median_ms.get("total").copied().unwrap_or(f64::NAN);
    Ok(BenchResult {
        backend: format!("{:?}", pipeline.backend().kind()).to_lowercase(),
        adapter: pipeline.backend().adapter(),
        pairs: pairs.len(),
        registered,
        median_ms,
        pairs_per_s: 1000.0 / total,
    })
}
