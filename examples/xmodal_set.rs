//! Writes the cross-modal evaluation set (`src/eval/xmodal.rs`) for `irfuse eval-register`.
//!
//! `cargo run --release --example xmodal_set -- OUT_DIR [--draws N] [--seed S] [--ivf DIR]
//!  [--more DIR] [--shrink MIN,MAX]` (`--more`: the further held-out TNO scenes of
//!  `scripts/tno-more-pairs.py`; `--shrink`: the infrared shrink range of the whole-frame pairs,
//!  default 1.5,3)
//! then `irfuse eval-register OUT_DIR/TRUTH.json --unit src --modes hint,prior,search`.
use irfuse::eval::crossmodal::CrossModalOptions;
use irfuse::eval::xmodal::{load_more_scenes, load_scenes, make_xmodal_set, write_xmodal_set};
use std::path::PathBuf;

fn main() -> irfuse::Result<()> {
    let mut args = std::env::args().skip(1);
    let mut ivf = PathBuf::from(concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/ivf"));
    let mut out = None;
    let mut more = None;
    let mut opts = CrossModalOptions {
        draws: 2,
        ..CrossModalOptions::default()
    };
    while let Some(a) = args.next() {
        let mut num = |d: u64| args.next().and_then(|v| v.parse().ok()).unwrap_or(d);
        match a.as_str() {
            "--draws" => opts.draws = num(2) as usize,
            "--seed" => opts.seed = num(7),
            "--ivf" => ivf = PathBuf::from(args.next().unwrap_or_default()),
            "--more" => more = Some(PathBuf::from(args.next().unwrap_or_default())),
            "--shrink" => {
                let v = args.next().unwrap_or_default();
                let r: Vec<f64> = v.split(',').filter_map(|x| x.parse().ok()).collect();
                match r[..] {
                    [a, b] if a >= 1.0 && b >= a => opts.shrink = (a, b),
                    _ => {
                        return Err(irfuse::Error::InvalidInput(format!(
                            "--shrink {v:?}: MIN,MAX with 1 <= MIN <= MAX"
                        )))
                    }
                }
            }
            _ => out = Some(PathBuf::from(a)),
        }
    }
    let out = out.ok_or_else(|| irfuse::Error::InvalidInput("usage: xmodal_set OUT_DIR".into()))?;
    let extra = irfuse::eval::xmodal::extra_corrections()?;
    let mut scenes = load_scenes(&ivf, &extra)?;
    if let Some(dir) = &more {
        scenes.extend(load_more_scenes(dir, &extra)?);
    }
    let pairs = make_xmodal_set(&scenes, &opts);
    write_xmodal_set(&pairs, &out)?;
    let mut counts: Vec<(String, String, usize)> = Vec::new();
    for p in &pairs {
        match counts
            .iter_mut()
            .find(|(s, q, _)| *s == p.subset && *q == p.part)
        {
            Some(c) => c.2 += 1,
            None => counts.push((p.subset.clone(), p.part.clone(), 1)),
        }
    }
    counts.sort();
    // The shape of the true maps (the plausibility bounds' origin, docs/CROSSMODAL.md): worst
    // scale deviation from the hint, anisotropy and perspective, per part.
    for part in ["tuning", "heldout"] {
        let (mut sc, mut an, mut pe, mut mv) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for p in pairs.iter().filter(|p| p.part == part && !p.no_truth) {
            let x = &p.pair;
            let size = (x.thermal.width, x.thermal.height);
            if let Some(s) = irfuse::register::dense::plausible::shape(&x.truth, size) {
                sc = sc.max((s.scale / x.shrink - 1.0).abs());
                an = an.max(s.anisotropy);
                pe = pe.max(s.perspective);
                let d = x
                    .truth
                    .corner_error(&p.prior, size, irfuse::eval::ErrorUnit::Dst);
                mv = mv.max(d / (s.scale * size.0.max(size.1) as f64));
            }
        }
        println!(
            "  truths ({part}): max |scale/hint - 1| {:.1}%, anisotropy {:.1}%, perspective \
             {:.1}%, prior offset {:.1}% of the footprint",
            100.0 * sc,
            100.0 * an,
            100.0 * pe,
            100.0 * mv
        );
    }
    println!(
        "wrote {} pairs from {} scenes to {}",
        pairs.len(),
        scenes.len(),
        out.display()
    );
    for (s, p, n) in counts {
        println!("  {p:<8} {s:<15} {n}");
    }
    Ok(())
}
