//! The GPU backend against the CPU reference, stage by stage and end to end (DESIGN §2).
//!
//! Integer stages must be bit-exact; these tests compare whole outputs with `assert_eq!`. They
//! need a wgpu adapter: with none they fail and say how to install lavapipe, unless
//! `IRFUSE_SKIP_GPU_TESTS=1` is set explicitly (then each test says it was skipped).
use irfuse::backend::Backend;
use irfuse::cpu;
use irfuse::cpu::fast::CircleRule;
use irfuse::cpu::pattern::Pattern;
use irfuse::features::{detect_and_describe, DetectorOptions, Features};
use irfuse::gpu::GpuBackend;
use irfuse::image::{Gray8, Rgb8};
use irfuse::rng::SplitMix64;
use std::sync::OnceLock;

fn backend() -> Option<&'static GpuBackend> {
    static B: OnceLock<Result<GpuBackend, String>> = OnceLock::new();
    let b = B.get_or_init(|| GpuBackend::any().map_err(|e| e.to_string()));
    match b {
        Ok(g) => Some(g),
        Err(e) if std::env::var("IRFUSE_SKIP_GPU_TESTS").as_deref() == Ok("1") => {
            eprintln!("GPU test skipped (IRFUSE_SKIP_GPU_TESTS=1): {e}");
            None
        }
        Err(e) => panic!(
            "no GPU adapter for the GPU tests: {e}\n\
             install Mesa lavapipe (software Vulkan): apt-get install -y mesa-vulkan-drivers libvulkan1\n\
             or set IRFUSE_SKIP_GPU_TESTS=1 to skip them explicitly"
        ),
    }
}

macro_rules! gpu_or_skip {
    () => {
        match backend() {
            Some(g) => g,
            None => return,
        }
    };
}

const ODD_SIZES: &[(usize, usize)] = &[(1, 1), (3, 5), (17, 33), (641, 513)];

fn noise(w: usize, h: usize, seed: u64) -> Gray8 {
    let mut r = SplitMix64::new(seed);
    Gray8::from_vec(w, h, (0..w * h).map(|_| r.next_u64() as u8).collect())
}

/// Smooth blobs plus mild noise: realistic corners, plateaus and score ties, unlike pure noise.
fn blobs(w: usize, h: usize, seed: u64) -> Gray8 {
    let mut r = SplitMix64::new(seed);
    let centres: Vec<(f64, f64, f64, f64)> = (0..40)
        .map(|_| {
            (
                r.next_f64() * w as f64,
                r.next_f64() * h as f64,
                4.0 + r.next_f64() * 30.0,
                r.next_f64() * 200.0 - 100.0,
            )
        })
        .collect();
    let mut img = Gray8::new(w, h);
    for y in 0..h {
        for x in 0..w {
            let mut v = 120.0;
            for &(cx, cy, rad, a) in &centres {
                let d2 = (x as f64 - cx).powi(2) + (y as f64 - cy).powi(2);
                if d2 < rad * rad {
                    v += a;
                }
            }
            v += (r.next_u64() % 7) as f64 - 3.0;
            img.set(x, y, v.clamp(0.0, 255.0) as u8);
        }
    }
    img
}

fn load_gray(path: &str) -> Gray8 {
    let p = format!("{}/{path}", env!("CARGO_MANIFEST_DIR"));
    let img = image::open(&p)
        .unwrap_or_else(|e| panic!("{p}: {e}"))
        .to_luma8();
    let (w, h) = img.dimensions();
    Gray8::from_vec(w as usize, h as usize, img.into_raw())
}

fn load_rgb(path: &str) -> Rgb8 {
    let p = format!("{}/{path}", env!("CARGO_MANIFEST_DIR"));
    let img = image::open(&p)
        .unwrap_or_else(|e| panic!("{p}: {e}"))
        .to_rgb8();
    let (w, h) = img.dimensions();
    Rgb8::from_vec(w as usize, h as usize, img.into_raw())
}

const ASSETS: &[&str] = &[
    "assets/crossmodal/tno_house/thermal.png",
    "assets/crossmodal/tno_house/rgb.png",
    "assets/crossmodal/tno_street/thermal.png",
    "assets/crossmodal/tno_street/rgb.png",
];

mod compose;
mod concurrency;
mod dense;
mod device_frame;
mod plumbing;
mod stages;
