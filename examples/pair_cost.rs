//! Where one batch pair's time goes, stage by stage, on the CPU backend (development aid for
//! issue 6): `pair_cost THERMAL RGB [REPS=15] [METRICS_MAX_SIDE=512]`, e.g. on a frame pair of
//! `synth_flight`. Each line is the median and minimum wall time over REPS runs of that stage
//! alone, and its CPU time per run.
use irfuse::compose::render::{score, score_from, WarpedThermal};
use irfuse::cpu::gray::gray_of;
use irfuse::cpu::warp::warp_bilinear;
use irfuse::pipeline::ComposeOptions;
use std::path::Path;
use std::time::Instant;

/// CPU time of the whole process (all threads) in ms, from /proc (10 ms ticks; Linux only).
fn cpu_ms() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let after = s.rsplit_once(')').map_or("", |p| p.1);
    let f: Vec<f64> = after
        .split_whitespace()
        .map(|v| v.parse().unwrap_or(0.0))
        .collect();
    // utime and stime (fields 14 and 15) are the 12th and 13th after the command name.
    (f.get(11).unwrap_or(&0.0) + f.get(12).unwrap_or(&0.0)) * 10.0
}

/// Median and minimum wall time, and the CPU time per run (all threads: on a shared machine
/// it says more about what a saturated batch pays than the wall time does).
fn time<T>(name: &str, reps: usize, mut f: impl FnMut() -> T) -> T {
    let mut v = Vec::new();
    let mut out = None;
    let c0 = cpu_ms();
    for _ in 0..reps.max(1) {
        let t = Instant::now();
        out = Some(f());
        v.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let cpu = (cpu_ms() - c0) / v.len() as f64;
    v.sort_by(|a, b| a.total_cmp(b));
    println!(
        "{name:<38} {:>8.2} ms (min {:>6.2}, cpu {:>6.1})",
        v[v.len() / 2],
        v[0],
        cpu
    );
    out.expect("at least one run")
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    if args.len() < 3 {
        eprintln!("usage: pair_cost THERMAL RGB [REPS] [METRICS_MAX_SIDE]");
        std::process::exit(2);
    }
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(15);
    let max_side: usize = args.get(4).and_then(|s| s.parse().ok()).unwrap_or(512);
    let (tp, rp) = (Path::new(&args[1]), Path::new(&args[2]));
    let thermal = time("decode thermal", reps, || {
        irfuse::io::thermal::load_thermal_input(tp).expect("thermal")
    });
    let rgb = time("decode rgb", reps, || {
        irfuse::io::read::load_rgb(rp).expect("rgb")
    });
    let pipeline = irfuse::Pipeline::new(irfuse::BackendChoice::Cpu).expect("cpu backend");
    let g = time("gray rgb", reps, || gray_of(&rgb));
    let opts = irfuse::pipeline::RegisterOptions::default();
    time("features thermal + rgb", reps, || {
        pipeline.features_many(&[&thermal.gray, &g], &opts.detector)
    });
    let reg = time("register (all)", reps, || {
        pipeline.register(&thermal.gray, &g, &opts).ok()
    })
    .expect("the pair registers");
    let t = &reg.timings;
    println!(
        "  (detect {:.2}, describe {:.2}, match {:.2}, homography {:.2})",
        t.detect, t.describe, t.matching, t.homography
    );
    let span = time("span: resolve (percentiles)", reps, || {
        irfuse::compose::span::resolve(&Default::default(), &thermal.values).expect("span")
    });
    let display = time("span: render (palette indices)", reps, || {
        irfuse::compose::span::render(&thermal.values, &span)
    });
    let copts = ComposeOptions {
        metrics: false,
        ..Default::default()
    };
    let (c, _) = time("compose (warp + blend)", reps, || {
        pipeline
            .compose(&display, &rgb, &reg.homography, &copts)
            .expect("compose")
    });
    let h_inv = reg.homography.inverse_f32().expect("invertible");
    let (wd, valid) = time("  metrics: warp display", reps, || {
        warp_bilinear(&display, &h_inv, rgb.width, rgb.height)
    });
    time("  metrics: gray composite", reps, || gray_of(&c.image));
    let m = time("metrics (score, warped frame given)", reps, || {
        score(&c.image, &wd, &valid, &rgb, max_side).expect("score")
    });
    let m2 = time("metrics (score, warping, gray given)", reps, || {
        score_from(
            &c.image,
            WarpedThermal::Warp(&display, &h_inv),
            &rgb,
            Some(&g),
            max_side,
        )
        .expect("score")
    });
    assert_eq!(m, m2, "the two warp sources score alike");
    println!("  scored at {:?}, {} px", m.size, m.pixels);
    metric_parts(&c.image, &wd, &valid, &rgb, max_side, reps);
    let full = ComposeOptions {
        metrics_max_side: max_side,
        ..Default::default()
    };
    time("render (compose + metrics)", reps, || {
        irfuse::compose::render::render(
            pipeline.backend(),
            &thermal.values,
            &rgb,
            &reg.homography,
            &full,
        )
        .expect("render")
    });
    let dir = std::env::temp_dir().join(format!("pair_cost-{}", std::process::id()));
    let path = dir.join("c.jpg");
    let bytes = time("encode jpeg", reps, || {
        irfuse::io::write::encode_image(&path, &c.image).expect("encode")
    });
    time("write + fsync", reps, || {
        irfuse::io::write::write_bytes_atomic(&path, &bytes).expect("write")
    });
    time("thumbnail 320", reps, || {
        irfuse::batch::worker::thumbnail(&c.image, 320)
    });
    let _ = std::fs::remove_dir_all(&dir);
}

/// The reduction of `score` and each metric alone, unmasked, on its output.
fn metric_parts(
    fused: &irfuse::image::Rgb8,
    warped: &irfuse::image::Gray8,
    valid: &[u8],
    rgb: &irfuse::image::Rgb8,
    max_side: usize,
    reps: usize,
) {
    use irfuse::cpu::resize::halve;
    use irfuse::image::Gray8;
    use irfuse::metrics as m;
    let (f, a, b, mk) = time("  reduce whole frames (reference)", reps, || {
        let (mut f, mut a, mut b) = (gray_of(fused), warped.clone(), gray_of(rgb));
        let mut mk = Gray8::from_vec(warped.width, warped.height, valid.to_vec());
        while max_side > 0 && f.width.max(f.height) > max_side {
            f = halve(&f);
            a = halve(&a);
            b = halve(&b);
            mk = halve(&mk);
        }
        (f, a, b, mk)
    });
    let _ = mk;
    time("  EN", reps, || m::entropy(&f));
    time("  SD", reps, || m::std_dev(&f));
    time("  SF", reps, || m::spatial_frequency(&f));
    time("  MI x2", reps, || {
        m::mutual_information(&f, &a) + m::mutual_information(&f, &b)
    });
    time("  SCD", reps, || m::scd(&f, &a, &b));
    time("  Qabf", reps, || m::qabf(&a, &b, &f));
    time("  SSIM x2", reps, || {
        m::ssim(&f, &a).expect("ssim") + m::ssim(&f, &b).expect("ssim")
    });
    time("  all, unmasked", reps, || {
        m::fusion_metrics(&f, &a, &b).expect("metrics")
    });
}
