//! Criterion benches: each CPU stage and the whole pipeline on a 640×512 thermal + 1920×1080 RGB
//! pair built from a bundled photo (`irfuse::eval::bench::generated_pair`).
use criterion::{criterion_group, criterion_main, Criterion};
use irfuse::cpu;
use irfuse::features::{detect_and_describe, DetectorOptions};
use irfuse::pipeline::{ComposeOptions, Pipeline, RegisterOptions};
use irfuse::BackendChoice;
use std::hint::black_box;

fn pair() -> irfuse::eval::bench::BenchPair {
    let photo = irfuse::io::read::load_rgb(std::path::Path::new(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/photos/tno_vi_14.png"
    )))
    .unwrap();
    irfuse::eval::bench::generated_pair(&photo, (640, 512), (1920, 1080), 1000).unwrap()
}

fn stages(c: &mut Criterion) {
    let p = pair();
    let rgb_gray = cpu::gray::gray_of(&p.rgb);
    let opts = DetectorOptions::default();
    let (work, _) = irfuse::features::pyramid::working_image(&rgb_gray, opts.max_side);
    let mut g = c.benchmark_group("stage");
    g.sample_size(20);
    g.bench_function("gray_1920x1080", |b| {
        b.iter(|| cpu::gray::gray_of(black_box(&p.rgb)))
    });
    g.bench_function("pyramid_1920x1080", |b| {
        b.iter(|| irfuse::features::pyramid::build(black_box(&rgb_gray), 8, 1.2, 1024, 33))
    });
    g.bench_function("circle_test_1024x576", |b| {
        b.iter(|| cpu::fast::score_map(black_box(&work), 20, cpu::fast::CircleRule::Count(7), 16))
    });
    let scores = cpu::fast::score_map(&work, 20, cpu::fast::CircleRule::Count(7), 16);
    g.bench_function("nms_1024x576", |b| {
        b.iter(|| cpu::nms::nms(black_box(&scores), work.width, work.height))
    });
    g.bench_function("smooth_1024x576", |b| {
        b.iter(|| cpu::smooth::smooth(black_box(&work)))
    });
    g.bench_function("features_thermal_640x512", |b| {
        b.iter(|| detect_and_describe(black_box(&p.thermal), &opts))
    });
    g.bench_function("features_rgb_1920x1080", |b| {
        b.iter(|| detect_and_describe(black_box(&rgb_gray), &opts))
    });
    let ft = detect_and_describe(&p.thermal, &opts);
    let fr = detect_and_describe(&rgb_gray, &opts);
    g.bench_function("match_1000x1000", |b| {
        b.iter(|| {
            irfuse::features::matching::match_descriptors(
                black_box(&ft.descriptors),
                &fr.descriptors,
                &Default::default(),
            )
        })
    });
    let pipeline = Pipeline::new(BackendChoice::Cpu).unwrap();
    let reg = pipeline
        .register(&p.thermal, &rgb_gray, &RegisterOptions::default())
        .unwrap();
    g.bench_function("warp_blend_1920x1080", |b| {
        b.iter(|| {
            pipeline
                .compose(
                    black_box(&p.thermal),
                    &p.rgb,
                    &reg.homography,
                    &ComposeOptions::default(),
                )
                .unwrap()
        })
    });
    let composite = pipeline
        .compose(
            &p.thermal,
            &p.rgb,
            &reg.homography,
            &ComposeOptions::default(),
        )
        .unwrap()
        .0
        .image;
    g.bench_function("jpeg_q92_1920x1080", |b| {
        b.iter(|| {
            irfuse::io::jpeg::encode(
                black_box(&composite.data),
                composite.width,
                composite.height,
                3,
                irfuse::io::write::JPEG_QUALITY,
            )
            .unwrap()
        })
    });
    g.finish();

    let mut g = c.benchmark_group("end_to_end");
    g.sample_size(10);
    g.bench_function("register_and_fuse_640x512_1920x1080", |b| {
        b.iter(|| {
            let reg = pipeline
                .register(
                    black_box(&p.thermal),
                    &cpu::gray::gray_of(&p.rgb),
                    &RegisterOptions::default(),
                )
                .unwrap();
            pipeline
                .compose(
                    &p.thermal,
                    &p.rgb,
                    &reg.homography,
                    &ComposeOptions::default(),
                )
                .unwrap()
        })
    });
    g.finish();
}

criterion_group!(benches, stages);
criterion_main!(benches);
