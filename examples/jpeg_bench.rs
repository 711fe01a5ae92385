//! The JPEG writer against the `jpeg-encoder` crate on the same images: median encode time,
//! size and PSNR / worst channel error after decoding (the `image` crate's decoder).
//! Usage: jpeg_bench IMAGE... [--rounds N]
use std::time::Instant;

fn main() {
    let mut rounds = 9;
    let mut paths = Vec::new();
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--rounds" {
            rounds = args.next().and_then(|v| v.parse().ok()).unwrap_or(9);
        } else {
            paths.push(a);
        }
    }
    println!("| image | encoder | median ms | bytes | PSNR dB | max error |");
    println!("|---|---|---:|---:|---:|---:|");
    for p in &paths {
        let img = image::open(p).expect("image").to_rgb8();
        let (w, h) = (img.width() as usize, img.height() as usize);
        let data = img.as_raw();
        let ours = || irfuse::io::jpeg::encode(data, w, h, 3, 92).unwrap();
        let crate_enc = || {
            let mut out = Vec::new();
            jpeg_encoder::Encoder::new(&mut out, 92)
                .encode(data, w as u16, h as u16, jpeg_encoder::ColorType::Rgb)
                .unwrap();
            out
        };
        for (name, f) in [
            ("irfuse", &ours as &dyn Fn() -> Vec<u8>),
            ("jpeg-encoder", &crate_enc),
        ] {
            let mut t = Vec::new();
            let mut bytes = Vec::new();
            for _ in 0..rounds {
                let s = Instant::now();
                bytes = f();
                t.push(s.elapsed().as_secs_f64() * 1e3);
            }
            t.sort_by(f64::total_cmp);
            let dec = image::load_from_memory(&bytes).unwrap().to_rgb8();
            let (mut se, mut mx) = (0f64, 0u8);
            for (&a, &b) in data.iter().zip(dec.as_raw()) {
                se += (f64::from(a) - f64::from(b)).powi(2);
                mx = mx.max(a.abs_diff(b));
            }
            let psnr = 10.0 * (255f64.powi(2) / (se / data.len() as f64)).log10();
            let name_p = std::path::Path::new(p)
                .file_name()
                .unwrap()
                .to_string_lossy();
            println!(
                "| {name_p} {w}×{h} | {name} | {:.1} | {} | {psnr:.2} | {mx} |",
                t[t.len() / 2],
                bytes.len()
            );
        }
    }
}
