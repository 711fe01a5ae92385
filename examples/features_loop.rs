//! Runs detect + describe in a loop (a profiling aid).
fn main() {
    let photo =
        irfuse::io::read::load_rgb(std::path::Path::new("assets/photos/tno_vi_14.png")).unwrap();
    let p = irfuse::bench::generated_pair(&photo, (640, 512), (1920, 1080), 1000).unwrap();
    let g = irfuse::cpu::gray::gray_of(&p.rgb);
    for _ in 0..30 {
        std::hint::black_box(irfuse::features::detect_and_describe(
            &g,
            &Default::default(),
        ));
    }
}
