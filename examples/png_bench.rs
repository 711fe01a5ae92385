//! The PNG fast path (`irfuse::io::png_read`) against the `image` crate's decoder on the same
//! files: median decode time of each, and whether the bytes are equal.
//! Usage: png_bench IMAGE.png... [--rounds N]
use std::time::Instant;

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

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
    println!("| file | size | image crate ms | fast path ms | ratio | equal |");
    println!("|---|---|---:|---:|---:|---|");
    for p in &paths {
        let bytes = std::fs::read(p).expect("read");
        let (mut general, mut fast) = (Vec::new(), Vec::new());
        let (mut want, mut got) = (Vec::new(), None);
        let mut size = String::new();
        for _ in 0..rounds {
            let s = Instant::now();
            let img = image::load_from_memory(&bytes).expect("decode");
            general.push(s.elapsed().as_secs_f64() * 1e3);
            size = format!("{}x{} {:?}", img.width(), img.height(), img.color());
            want = img.into_bytes();
            let s = Instant::now();
            let d = irfuse::io::png_read::decode(&bytes, usize::MAX, u64::MAX);
            fast.push(s.elapsed().as_secs_f64() * 1e3);
            got = d.map(|d| match d {
                irfuse::io::png_read::Decoded::Gray8(g) => g.data,
                irfuse::io::png_read::Decoded::Rgb8(c) => c.data,
            });
        }
        let (g, f) = (median(general), median(fast));
        match got {
            Some(got) => println!(
                "| {p} | {size} | {g:.2} | {f:.2} | {:.2} | {} |",
                f / g,
                got == want
            ),
            None => println!("| {p} | {size} | {g:.2} | declined | | |"),
        }
    }
}
