//! Compose: warp, overlay statistics, blend, the composite and its report.
use super::*;

/// A destination -> source homography: scale, rotation, shift and a little perspective.
pub(super) fn random_h_inv(
    r: &mut SplitMix64,
    src: (usize, usize),
    dst: (usize, usize),
) -> [f32; 9] {
    let s = src.0 as f64 / dst.0 as f64 * (0.8 + 0.4 * r.next_f64());
    let a = (r.next_f64() - 0.5) * 0.3;
    let (c, sn) = (a.cos() * s, a.sin() * s);
    let tx = (r.next_f64() - 0.5) * 0.3 * src.0 as f64;
    let ty = (r.next_f64() - 0.5) * 0.3 * src.1 as f64;
    let px = (r.next_f64() - 0.5) * 2e-4;
    let py = (r.next_f64() - 0.5) * 2e-4;
    [
        c as f32, -sn as f32, tx as f32, sn as f32, c as f32, ty as f32, px as f32, py as f32, 1.0,
    ]
}

/// Pixels (of `n`) where the GPU warp differs from the reference, and the largest difference;
/// a mask mismatch counts as a difference of 255.
fn warp_diff(got: &(Gray8, Vec<u8>), want: &(Gray8, Vec<u8>)) -> (usize, u8) {
    let mut bad = 0;
    let mut worst = 0;
    for i in 0..want.1.len() {
        let d = if got.1[i] != want.1[i] {
            255
        } else {
            got.0.data[i].abs_diff(want.0.data[i])
        };
        if d > 0 {
            bad += 1;
            worst = worst.max(d);
        }
    }
    (bad, worst)
}

#[test]
fn warp_close_to_cpu() {
    let g = gpu_or_skip!();
    let mut r = SplitMix64::new(1234);
    let thermal = load_gray(ASSETS[0]);
    let mut cases: Vec<(Gray8, usize, usize)> = ODD_SIZES
        .iter()
        .enumerate()
        .map(|(i, &(w, h))| (noise(w, h, 1300 + i as u64), w + 2, h + 1))
        .collect();
    cases.push((thermal.clone(), 1920, 1080));
    cases.push((blobs(640, 512, 5), 641, 513));
    let (mut bad, mut total) = (0, 0);
    for (src, dw, dh) in &cases {
        for k in 0..3 {
            let h = if k == 0 {
                [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
            } else {
                random_h_inv(&mut r, (src.width, src.height), (*dw, *dh))
            };
            let want = cpu::warp::warp_bilinear(src, &h, *dw, *dh);
            let got = g.with(|g| g.warp(src, &h, *dw, *dh)).expect("gpu warp");
            let (b, worst) = warp_diff(&got, &want);
            assert!(
                worst <= 1 || b == 0,
                "{}x{} -> {dw}x{dh}: a pixel differs by {worst}",
                src.width,
                src.height
            );
            if k == 0 && dw * dh <= src.width * src.height {
                assert_eq!(b, 0, "identity must be exact");
            }
            bad += b;
            total += dw * dh;
        }
    }
    assert!(bad * 1000 <= total, "{bad} of {total} warped pixels differ");
}

fn test_lut(seed: u64) -> [[u8; 3]; 256] {
    let mut r = SplitMix64::new(seed);
    let mut l = [[0u8; 3]; 256];
    for e in l.iter_mut() {
        *e = [r.next_u64() as u8, r.next_u64() as u8, r.next_u64() as u8];
    }
    l
}

#[test]
fn overlay_sums_bit_exact_vs_cpu() {
    let g = gpu_or_skip!();
    let mut r = SplitMix64::new(77);
    for (i, &(w, h)) in ODD_SIZES.iter().chain(&[(1920, 1080)]).enumerate() {
        let warped = noise(w, h, 1500 + i as u64);
        let valid: Vec<u8> = (0..w * h).map(|_| (r.next_u64() % 3 != 0) as u8).collect();
        let rgb = Rgb8::from_vec(w, h, (0..3 * w * h).map(|_| r.next_u64() as u8).collect());
        let lut = test_lut(i as u64);
        let got = g
            .with(|g| g.overlay_sums(&warped, &valid, &rgb, &lut))
            .expect("gpu sums");
        let want = irfuse::compose::weights::overlay_sums(&warped, &valid, &rgb, &lut);
        assert_eq!(got, want, "{w}x{h}");
    }
}

#[test]
fn blend_bit_exact_vs_cpu() {
    use irfuse::cpu::blend::BlendParams;
    let g = gpu_or_skip!();
    let mut r = SplitMix64::new(99);
    let params = [
        BlendParams {
            alpha: 0.37,
            beta: 0.63,
            offset_w: 101.3,
            offset_2: 87.9,
            gamma: 94.6,
        },
        // The paper's literal form saturates: exercises the clamp.
        BlendParams {
            alpha: 0.5,
            beta: 0.5,
            offset_w: 0.0,
            offset_2: 0.0,
            gamma: 120.0,
        },
        BlendParams {
            alpha: 0.5,
            beta: 0.5,
            offset_w: 0.0,
            offset_2: 0.0,
            gamma: -0.5,
        },
        BlendParams {
            alpha: 1.0,
            beta: 0.0,
            offset_w: 0.0,
            offset_2: 0.0,
            gamma: f32::NAN,
        },
    ];
    for (i, &(w, h)) in ODD_SIZES.iter().chain(&[(5, 1)]).enumerate() {
        let warped = noise(w, h, 1700 + i as u64);
        let valid: Vec<u8> = (0..w * h).map(|_| (r.next_u64() % 4 != 0) as u8).collect();
        let rgb = Rgb8::from_vec(w, h, (0..3 * w * h).map(|_| r.next_u64() as u8).collect());
        let lut = irfuse::compose::Palette::Iron.lut();
        for p in &params {
            let got = g
                .with(|g| g.blend(&warped, &valid, &rgb, &lut, p))
                .expect("gpu blend");
            let want = cpu::blend::blend(&warped, &valid, &rgb, &lut, p);
            assert_eq!(got, want, "{w}x{h} {p:?}");
        }
    }
}

#[test]
fn composite_close_to_cpu() {
    let g = gpu_or_skip!();
    let thermal = load_gray("assets/crossmodal/tno_street/thermal.png");
    let rgb = load_rgb("assets/crossmodal/tno_street/rgb.png");
    let mut r = SplitMix64::new(5);
    let lut = irfuse::compose::Palette::Iron.lut();
    let weights = |s: &irfuse::compose::OverlayStats| {
        Ok(
            irfuse::compose::choose_weights(s, None, irfuse::compose::GammaMode::Balanced)?
                .blend_params(),
        )
    };
    for _ in 0..2 {
        let h = random_h_inv(
            &mut r,
            (thermal.width, thermal.height),
            (rgb.width, rgb.height),
        );
        let want = irfuse::backend::CpuBackend
            .compose(&thermal, &rgb, &h, &lut, &weights)
            .expect("cpu");
        let got = g.compose(&thermal, &rgb, &h, &lut, &weights).expect("gpu");
        let n = rgb.width * rgb.height;
        let differing = (0..n)
            .filter(|&i| got.image.data[3 * i..3 * i + 3] != want.image.data[3 * i..3 * i + 3])
            .count();
        assert!(
            differing * 1000 <= n,
            "{differing} of {n} composite pixels differ"
        );
        assert!(
            got.stats.valid_pixels.abs_diff(want.stats.valid_pixels) * 1000 <= n as u64,
            "valid pixels: gpu {} cpu {}",
            got.stats.valid_pixels,
            want.stats.valid_pixels
        );
        assert!((got.stats.mean_warped - want.stats.mean_warped).abs() < 0.05);
        assert!((got.stats.mean_rgb - want.stats.mean_rgb).abs() < 0.05);
        assert!((got.params.alpha - want.params.alpha).abs() < 1e-3);
        assert!(
            want.stats.valid_pixels > (n / 4) as u64,
            "the test warp must overlap the frame"
        );
    }
}

#[test]
fn report_close_to_cpu() {
    // End to end through the pipeline: identical features give identical matches, RANSAC and H.
    let gpu = match GpuBackend::any() {
        Ok(b) => b,
        Err(e) => {
            if backend().is_none() {
                return;
            }
            panic!("GPU backend: {e}");
        }
    };
    let gp = irfuse::Pipeline::with_backend(Box::new(gpu));
    let cp = irfuse::Pipeline::with_backend(Box::new(irfuse::backend::CpuBackend));
    let ropts = irfuse::RegisterOptions::default();
    let copts = irfuse::ComposeOptions::default();
    let mut registered = 0;
    // The bundled cross-modal pairs, and a generated same-scene pair (a photo and a moved,
    // shrunk copy, as `irfuse bench` uses) that registers on features.
    let photo = load_rgb("assets/photos/tno_vi_05.png");
    let generated =
        irfuse::eval::bench::generated_pair(&photo, (640, 512), (1280, 720), 3).expect("pair");
    let mut inputs: Vec<(String, Gray8, Rgb8)> = ["tno_house", "tno_street"]
        .iter()
        .map(|p| {
            (
                p.to_string(),
                load_gray(&format!("assets/crossmodal/{p}/thermal.png")),
                load_rgb(&format!("assets/crossmodal/{p}/rgb.png")),
            )
        })
        .collect();
    inputs.push(("generated".into(), generated.thermal, generated.rgb));
    for (pair, thermal, rgb) in &inputs {
        let (thermal, rgb) = (thermal, rgb);
        let rgb_gray = cpu::gray::gray_of(rgb);
        let (c, gr) = (
            cp.register(thermal, &rgb_gray, &ropts),
            gp.register(thermal, &rgb_gray, &ropts),
        );
        let (c, gr) = match (c, gr) {
            (Ok(c), Ok(g)) => (c, g),
            (Err(c), Err(g)) => {
                assert_eq!(c.reason, g.reason, "{pair}: both fail, for the same reason");
                continue;
            }
            (c, g) => panic!("{pair}: cpu ok = {}, gpu ok = {}", c.is_ok(), g.is_ok()),
        };
        registered += 1;
        assert_eq!(c.path, gr.path, "{pair}: registration path");
        if c.dense.is_some() {
            // The cross-modal pairs go through the dense path (a global search here, no hint):
            // float reductions in another order, so the optimum agrees to a tolerance.
            let size = (thermal.width, thermal.height);
            let e = gr
                .homography
                .corner_error(&c.homography, size, irfuse::eval::ErrorUnit::Src);
            assert!(e < 0.01, "{pair}: dense H {e} px apart");
        } else {
            assert_eq!(c.homography, gr.homography, "{pair}: H");
        }
        assert_eq!(c.matches.len(), gr.matches.len(), "{pair}: matches");
        assert_eq!(c.inlier_count, gr.inlier_count, "{pair}: inliers");
        let (cc, crep) = cp
            .compose(thermal, rgb, &c.homography, &copts)
            .expect("cpu compose");
        let (gc, grep) = gp
            .compose(thermal, rgb, &gr.homography, &copts)
            .expect("gpu compose");
        let n = rgb.width * rgb.height;
        let differing = (0..n)
            .filter(|&i| gc.image.data[3 * i..3 * i + 3] != cc.image.data[3 * i..3 * i + 3])
            .count();
        assert!(
            differing * 1000 <= n,
            "{pair}: {differing} of {n} composite pixels differ"
        );
        assert!((crep.alpha - grep.alpha).abs() < 1e-3, "{pair}: alpha");
        assert!((crep.gamma - grep.gamma).abs() < 0.05, "{pair}: gamma");
        let rep = gp.report(&gr, None, serde_json::Value::Null);
        assert_eq!(rep.backend.kind, irfuse::BackendKind::Gpu);
        assert!(!rep.backend.adapter.is_empty());
    }
    // Otherwise only the failure paths were compared.
    assert!(
        registered > 0,
        "no bundled pair registered on either backend"
    );
}
