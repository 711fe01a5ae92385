//! Quick per-stage timings of the CPU reference on a 640×512 + 1920×1080 pair (development aid;
//! the reported numbers come from `cargo bench` and `irfuse bench`).
use irfuse::cpu;
use std::time::Instant;

fn time<T>(name: &str, f: impl Fn() -> T) -> T {
    let mut v = Vec::new();
    let mut out = None;
    for _ in 0..15 {
        let t = Instant::now();
        out = Some(f());
        v.push(t.elapsed().as_secs_f64() * 1e3);
    }
    v.sort_by(|a, b| a.total_cmp(b));
    println!("{name:<28} {:>8.2} ms (min {:.2})", v[7], v[0]);
    out.unwrap()
}

fn main() {
    let photo =
        irfuse::io::read::load_rgb(std::path::Path::new("assets/photos/tno_vi_14.png")).unwrap();
    let p = irfuse::eval::bench::generated_pair(&photo, (640, 512), (1920, 1080), 1000).unwrap();
    let g = time("gray 1920x1080", || cpu::gray::gray_of(&p.rgb));
    let (work, _) = time("working image", || {
        irfuse::features::pyramid::working_image(&g, 1024)
    });
    let lv = time("pyramid 8 levels", || {
        irfuse::features::pyramid::build(&g, 8, 1.2, 1024, 33)
    });
    println!(
        "level pixels: {}",
        lv.iter()
            .map(|l| l.image.width * l.image.height)
            .sum::<usize>()
    );
    let s = time("score_map 1024x576", || {
        cpu::fast::score_map(&work, 20, cpu::fast::CircleRule::Count(7), 16)
    });
    let c = time("nms 1024x576", || {
        cpu::nms::nms(&s, work.width, work.height)
    });
    println!("candidates: {}", c.len());
    time("smooth 1024x576", || cpu::smooth::smooth(&work));
    time("features rgb", || {
        irfuse::features::detect_and_describe(&g, &Default::default())
    });
    time("features thermal", || {
        irfuse::features::detect_and_describe(&p.thermal, &Default::default())
    });
    let pl = irfuse::Pipeline::new(irfuse::BackendChoice::Cpu).unwrap();
    let reg = pl.register(&p.thermal, &g, &Default::default()).unwrap();
    let inv = reg.homography.inverse_f32().unwrap();
    let (w, v) = time("warp 1920x1080", || {
        cpu::warp::warp_bilinear(&p.thermal, &inv, 1920, 1080)
    });
    let lut = irfuse::compose::Palette::Iron.lut();
    let st = time("stats", || {
        irfuse::compose::overlay_stats(&w, &v, &p.rgb, &lut)
    });
    let bp = irfuse::compose::choose_weights(&st, None, Default::default())
        .unwrap()
        .blend_params();
    time("blend", || cpu::blend::blend(&w, &v, &p.rgb, &lut, &bp));
    let weights = |s: &irfuse::compose::OverlayStats| {
        Ok(irfuse::compose::choose_weights(s, None, Default::default())?.blend_params())
    };
    time("compose (warp+stats+blend)", || {
        cpu::overlay::compose(&p.thermal, &p.rgb, &inv, &lut, &weights).unwrap()
    });
}
