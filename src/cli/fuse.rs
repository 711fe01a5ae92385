//! `irfuse fuse`: one pair to a composite, its report and the match image.
use super::args::*;
use super::commands::*;
use irfuse::image::Rgb8;
use irfuse::io::write;
use irfuse::pipeline::Pipeline;
use irfuse::{Error, Result};
use std::time::Instant;

pub(super) fn fuse(a: &FuseArgs) -> Result<i32> {
    let t_total = Instant::now();
    let mut inputs = vec![a.thermal.as_path()];
    inputs.extend(a.rgb.as_deref());
    for out in [Some(&a.output), a.report.as_ref(), a.matches.as_ref()]
        .into_iter()
        .flatten()
    {
        write::ensure_distinct(out, &inputs)?;
    }
    let mut job = fuse_job(&a.thermal, a.rgb.as_deref(), &a.method, &a.compose)?;
    super::commands::set_thermal_options(&mut job, &a.thermal_args);
    // The metrics go to the report only: without one nobody reads them, and they cost as much
    // as the composite (the composite does not depend on them).
    job.compose.metrics &= a.report.is_some();
    let pipeline = Pipeline::new(a.backend)?;
    let (frames, fused) = irfuse::fuse::fuse_files(&pipeline, &job)?;
    let mut report = fused.report;
    if let Some(m) = &a.matches {
        write_matches(
            m,
            &Rgb8::from_gray(&frames.thermal.gray),
            &frames.rgb,
            &fused.registration,
        )?;
    }
    if let Some(img) = &fused.composite {
        // The composite is in the RGB frame's geometry: it keeps that frame's EXIF, GPS and XMP
        // (the thermal file's for a FLIR file's own visible photo).
        let source = match &a.rgb {
            Some(_) => frames.metadata.rgb_keep.clone(),
            None => irfuse::io::keep_metadata::read_source(&a.thermal),
        };
        irfuse::io::keep_metadata::write_composite(&a.output, img, source.as_ref())?;
    }
    report.timings_ms.total = t_total.elapsed().as_secs_f64() * 1e3;
    if let Some(r) = &a.report {
        write_report(r, &report)?;
    }
    if let Some(reason) = fused.failed {
        return Err(Error::RegistrationFailed(format!(
            "{} onto {}: {reason}",
            a.thermal.display(),
            report.inputs.dst
        )));
    }
    let how = match &report.dense {
        Some(d) if d.accepted => format!(
            "dense ρ {:.3}, confidence {:.1} of {:.1}",
            d.similarity, d.confidence, d.threshold
        ),
        _ => format!(
            "{} inliers of {} matches, rms {:.2} px",
            report.inliers, report.matches, report.reprojection_error_px.rms
        ),
    };
    eprintln!(
        "irfuse: {} ({how}) -> {}",
        report.registration,
        a.output.display()
    );
    if let Some(n) = &report.registration_note {
        eprintln!("irfuse: {n}");
    }
    Ok(0)
}
