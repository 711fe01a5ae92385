//! `irfuse register`: the homography and its report, without a composite.
use super::args::*;
use super::commands::*;
use irfuse::fuse::split;
use irfuse::io::{read, write};
use irfuse::pipeline::Pipeline;
use irfuse::report::Inputs;
use irfuse::{Error, Result};
use std::time::Instant;

pub(super) fn register(a: &RegisterArgs) -> Result<i32> {
    let t_total = Instant::now();
    let inputs = [a.src.as_path(), a.dst.as_path()];
    for out in [Some(&a.report), a.matches.as_ref(), a.warped.as_ref()]
        .into_iter()
        .flatten()
    {
        write::ensure_distinct(out, &inputs)?;
    }
    let opts = register_options(&a.method)?;
    let pipeline = Pipeline::new(a.backend)?;
    let t = Instant::now();
    let src = read::load_rgb(&a.src)?;
    let dst = read::load_rgb(&a.dst)?;
    let decode_ms = t.elapsed().as_secs_f64() * 1e3;
    let (sg, dg) = (
        irfuse::cpu::gray::gray_of(&src),
        irfuse::cpu::gray::gray_of(&dst),
    );
    let (reg, failed) = split(pipeline.register(&sg, &dg, &opts));
    let mut report = pipeline.report(&reg, failed.as_deref(), options_json(&opts, None));
    report.timings_ms.decode = decode_ms;
    report.inputs = Inputs {
        src: a.src.display().to_string(),
        dst: a.dst.display().to_string(),
        src_kind: String::new(),
        notes: Vec::new(),
        src_size: [src.width, src.height],
        dst_size: [dst.width, dst.height],
        metadata: None,
    };
    if let Some(m) = &a.matches {
        write_matches(m, &src, &dst, &reg)?;
    }
    if failed.is_none() {
        if let Some(w) = &a.warped {
            let t = Instant::now();
            let inv = reg
                .homography
                .inverse_f32()
                .ok_or_else(|| Error::Processing("singular homography".into()))?;
            let (warped, _) = irfuse::cpu::warp::warp_bilinear(&sg, &inv, dg.width, dg.height);
            write::write_gray_atomic(w, &warped)?;
            report.timings_ms.warp_blend = t.elapsed().as_secs_f64() * 1e3;
        }
    }
    report.timings_ms.total = t_total.elapsed().as_secs_f64() * 1e3;
    write_report(&a.report, &report)?;
    match failed {
        Some(reason) => Err(Error::RegistrationFailed(format!(
            "{} onto {}: {reason}",
            a.src.display(),
            a.dst.display()
        ))),
        None => Ok(0),
    }
}
