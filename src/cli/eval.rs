//! `irfuse eval-register`: registration accuracy over a TRUTH.json set.
use super::args::*;
use super::commands::*;
use irfuse::eval::{self, PairScore, TruthSet};
use irfuse::fuse::split;
use irfuse::geometry::Homography;
use irfuse::image::Gray8;
use irfuse::io::{read, write};
use irfuse::pipeline::Pipeline;
use irfuse::{Error, Result};
use std::path::Path;
use std::time::Instant;

/// A TRUTH.json image (path relative to the set's folder `base`) as the gray frame registration
/// works on.
pub(super) fn load_gray(base: &Path, rel: &str) -> Result<Gray8> {
    Ok(irfuse::cpu::gray::gray_of(&read::load_rgb(
        &base.join(rel),
    )?))
}

pub(super) fn eval_register(a: &EvalArgs) -> Result<i32> {
    if let Some(modes) = &a.modes {
        return super::eval_modes::run(a, modes);
    }
    let set = TruthSet::load(&a.truth)?;
    let base = a.truth.parent().unwrap_or(Path::new("."));
    let opts = register_options(&a.method)?;
    let pipeline = Pipeline::new(a.backend)?;
    let mut scores = Vec::with_capacity(set.pairs.len());
    for p in &set.pairs {
        let t = Instant::now();
        let (src, dst) = (load_gray(base, &p.src)?, load_gray(base, &p.dst)?);
        let truth = Homography::from_rows(&p.homography);
        let pair_opts = match (p.scale_hint, a.method.scale_hint) {
            (Some(s), None) if s.is_finite() && s > 0.0 => {
                let mut o = opts.clone();
                o.dense.scale_hint = Some(s);
                o.dense.search = false;
                std::borrow::Cow::Owned(o)
            }
            _ => std::borrow::Cow::Borrowed(&opts),
        };
        let (reg, failed) = split(pipeline.register(&src, &dst, &pair_opts));
        let ms = t.elapsed().as_secs_f64() * 1e3;
        let error = (!reg.matches.is_empty() || failed.is_none()).then(|| {
            reg.homography
                .corner_error(&truth, (src.width, src.height), a.unit)
        });
        scores.push(PairScore {
            src: p.src.clone(),
            dst: p.dst.clone(),
            registration: if failed.is_some() {
                "failed".into()
            } else {
                reg.path.name().into()
            },
            error_px: error.filter(|e| e.is_finite()),
            inliers: reg.inlier_count,
            ms,
        });
    }
    let s = eval::summarise(scores, a.unit, a.false_success_px);
    println!("pairs            {}", s.pairs);
    println!("registered       {}", s.registered);
    println!("correct@1px      {:.1}%", 100.0 * s.correct_at_1);
    println!("correct@3px      {:.1}%", 100.0 * s.correct_at_3);
    println!("correct@5px      {:.1}%", 100.0 * s.correct_at_5);
    match s.median_error_px {
        Some(m) => println!("median error     {m:.3} px ({:?})", s.unit),
        None => println!("median error     n/a (nothing registered)"),
    }
    println!(
        "false success    {:.1}% (error > {} px)",
        100.0 * s.false_success_rate,
        s.false_success_px
    );
    println!("median time      {:.1} ms/pair", s.median_ms);
    if let Some(j) = &a.json {
        let text =
            serde_json::to_string_pretty(&s).map_err(|e| Error::Processing(e.to_string()))?;
        write::write_bytes_atomic(j, text.as_bytes())?;
    }
    Ok(0)
}
