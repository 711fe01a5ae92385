//! One pair through the engine: decode (unless a video reader already did), fuse, encode and
//! write the composite and its thumbnail. Never panics on bad input: every failure becomes a
//! `failed` result with its stage and reason.
use crate::flight::{FrameLoc, Pair};
use crate::fuse::{self, FuseJob, LoadedPair};
use crate::geometry::Homography;
use crate::image::Rgb8;
use crate::io::write;
use crate::pipeline::Pipeline;
use crate::rundb::{PairResult, PairStatus};
use crate::{Error, Result};
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Composite file format of a batch.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum OutFormat {
    Png,
    Jpeg,
}

impl OutFormat {
    pub fn extension(self) -> &'static str {
        match self {
            OutFormat::Png => "png",
            OutFormat::Jpeg => "jpg",
        }
    }
}

/// Where and how a batch writes its images.
#[derive(Clone, Debug)]
pub struct Outputs {
    pub dir: PathBuf,
    pub format: OutFormat,
    /// Thumbnail width for the HTML report; 0 writes none.
    pub thumb_width: usize,
    /// Decode and encode only (the RGB frame is written as the "composite"): the baseline that
    /// the cost of fusion is measured against.
    pub io_only: bool,
}

impl Outputs {
    pub fn composite_rel(&self, id: &str) -> String {
        format!("composites/{id}.{}", self.format.extension())
    }

    pub fn thumb_rel(&self, id: &str) -> String {
        format!("thumbs/{id}.jpg")
    }
}

/// A pair on its way to a worker; `frames` is set when a stream reader decoded them already.
pub struct Work {
    pub pos: usize,
    pub pair: Pair,
    pub frames: Option<Result<LoadedPair>>,
}

/// A processed pair on its way to the finaliser, with its frames kept for a temporal retry.
pub struct Outcome {
    pub pos: usize,
    /// The worker's stage times for this pair ([`crate::io::stagelog`]).
    pub stages: Vec<(&'static str, f64)>,
    pub pair: Pair,
    pub result: PairResult,
    pub h: Option<Homography>,
    pub thermal_size: (usize, usize),
    pub frames: Option<LoadedPair>,
}

fn failed(id: &str, stage: &str, reason: String) -> PairResult {
    PairResult {
        id: id.to_string(),
        status: PairStatus::Failed,
        stage: Some(stage.into()),
        reason: Some(reason),
        ..Default::default()
    }
}

fn file_of(loc: &FrameLoc) -> Option<&Path> {
    match loc {
        FrameLoc::File(p) => Some(p),
        FrameLoc::Video { .. } => None,
    }
}

/// Decodes the two files of `pair` (both streams must be image folders).
pub fn load_files(pair: &Pair, template: &FuseJob) -> Result<LoadedPair> {
    let (Some(t), Some(r)) = (file_of(&pair.thermal.loc), file_of(&pair.rgb.loc)) else {
        return Err(Error::Processing(format!(
            "pair {}: a video frame reached the file loader",
            pair.id
        )));
    };
    let mut job = template.clone();
    job.thermal = t.to_path_buf();
    job.rgb = Some(r.to_path_buf());
    fuse::load_pair(&job)
}

pub fn process(pipeline: &Pipeline, template: &FuseJob, out: &Outputs, w: Work) -> Outcome {
    crate::io::stagelog::begin();
    let t_pair = Instant::now();
    let mut oc = process_pair(pipeline, template, out, w);
    crate::io::stagelog::record("pair (worker)", t_pair.elapsed().as_secs_f64() * 1e3);
    oc.stages = crate::io::stagelog::take();
    oc
}

fn process_pair(pipeline: &Pipeline, template: &FuseJob, out: &Outputs, w: Work) -> Outcome {
    let id = w.pair.id.clone();
    let t = Instant::now();
    let loaded = match w.frames {
        Some(f) => f,
        None => load_files(&w.pair, template),
    };
    let decode_ms = t.elapsed().as_secs_f64() * 1e3;
    let frames = match loaded {
        Ok(mut f) => {
            f.decode_ms = f.decode_ms.max(decode_ms);
            f
        }
        Err(e) => {
            return Outcome {
                pos: w.pos,
                pair: w.pair,
                result: failed(&id, "decode", e.to_string()),
                h: None,
                thermal_size: (0, 0),
                frames: None,
                stages: Vec::new(),
            }
        }
    };
    let (result, h) = fuse_and_write(pipeline, template, out, &w.pair, &frames, None);
    Outcome {
        pos: w.pos,
        thermal_size: (frames.thermal.gray.width, frames.thermal.gray.height),
        pair: w.pair,
        result,
        h,
        frames: Some(frames),
        stages: Vec::new(),
    }
}

/// Fuses `frames` (with `prior` replacing the job's own when given) and writes the outputs.
pub fn fuse_and_write(
    pipeline: &Pipeline,
    template: &FuseJob,
    out: &Outputs,
    pair: &Pair,
    frames: &LoadedPair,
    prior: Option<(&crate::pipeline::Prior, bool)>,
) -> (PairResult, Option<Homography>) {
    let mut register = std::borrow::Cow::Borrowed(&frames.register);
    if let Some((p, fallback)) = prior {
        let r = register.to_mut();
        r.prior = Some(p.clone());
        r.fallback_prior = fallback;
    }
    fuse_and_write_with(pipeline, template, out, pair, frames, &register)
}

/// [`fuse_and_write`] with the registration options given whole (the rig pass's window).
pub fn fuse_and_write_with(
    pipeline: &Pipeline,
    template: &FuseJob,
    out: &Outputs,
    pair: &Pair,
    frames: &LoadedPair,
    register: &crate::pipeline::RegisterOptions,
) -> (PairResult, Option<Homography>) {
    let id = pair.id.as_str();
    let decode_ms = frames.decode_ms;
    if out.io_only {
        let t = Instant::now();
        return match write_outputs(out, id, &frames.rgb, frames.metadata.rgb_keep.as_ref()) {
            Ok(()) => (
                PairResult {
                    id: id.into(),
                    status: PairStatus::Done,
                    registration: Some("io-only".into()),
                    output: Some(out.composite_rel(id)),
                    thumbnail: (out.thumb_width > 0).then(|| out.thumb_rel(id)),
                    decode_ms,
                    encode_ms: t.elapsed().as_secs_f64() * 1e3,
                    ..Default::default()
                },
                None,
            ),
            Err(e) => (failed(id, "encode", e.to_string()), None),
        };
    }
    let t = Instant::now();
    let fused = match fuse::fuse_frames(pipeline, frames, register, &pair.thermal.name, template) {
        Ok(f) => f,
        Err(e) => return (failed(id, "compose", e.to_string()), None),
    };
    let compute_ms = t.elapsed().as_secs_f64() * 1e3;
    let rep = &fused.report;
    // The options are the run's (meta.options), not repeated in every pair's row.
    let mut report_json = serde_json::to_value(rep).ok();
    if let Some(o) = report_json.as_mut().and_then(|v| v.as_object_mut()) {
        o.remove("options");
    }
    let mut r = PairResult {
        id: id.into(),
        registration: Some(rep.registration.name().to_string()),
        keypoints: Some((rep.keypoints.src, rep.keypoints.dst)),
        matches: Some(rep.matches),
        inliers: Some(rep.inliers),
        rms_px: Some(rep.reprojection_error_px.rms).filter(|v| v.is_finite()),
        median_px: Some(rep.reprojection_error_px.median).filter(|v| v.is_finite()),
        weights: rep.overlay.as_ref().map(|o| (o.alpha, o.beta, o.gamma)),
        valid_fraction: rep.overlay.as_ref().map(|o| o.valid_fraction),
        metrics: report_json.as_ref().and_then(|v| v.get("metrics").cloned()),
        decode_ms,
        compute_ms,
        report: report_json,
        ..Default::default()
    };
    let Some(img) = &fused.composite else {
        r.status = PairStatus::Failed;
        r.stage = Some("registration".into());
        r.reason = fused.failed.clone();
        return (r, None);
    };
    r.h = Some(rep.homography);
    let t = Instant::now();
    if let Err(e) = write_outputs(out, id, img, frames.metadata.rgb_keep.as_ref()) {
        let mut f = failed(id, "encode", e.to_string());
        f.decode_ms = decode_ms;
        f.compute_ms = compute_ms;
        return (f, None);
    }
    r.encode_ms = t.elapsed().as_secs_f64() * 1e3;
    r.status = PairStatus::Done;
    r.output = Some(out.composite_rel(id));
    r.thumbnail = (out.thumb_width > 0).then(|| out.thumb_rel(id));
    (r, Some(fused.registration.homography))
}

fn write_outputs(
    out: &Outputs,
    id: &str,
    img: &Rgb8,
    rgb_source: Option<&crate::io::keep_metadata::SourceMetadata>,
) -> Result<()> {
    use crate::io::stagelog::timed;
    let path = out.dir.join(out.composite_rel(id));
    // The composite keeps the RGB frame's EXIF, GPS and XMP.
    let bytes = timed("encode", || {
        crate::io::keep_metadata::encode_composite(&path, img, rgb_source)
    })?;
    timed("write", || write::write_bytes_atomic(&path, &bytes))?;
    if out.thumb_width > 0 {
        timed("thumbnail", || {
            let thumb = thumbnail(img, out.thumb_width);
            write::write_image_atomic(&out.dir.join(out.thumb_rel(id)), &thumb)
        })?;
    }
    Ok(())
}

/// A box-filtered reduction to `width` (aspect kept): thumbnails need no better. Output pixel
/// (x, y) is the rounded mean of source columns x·W/w .. (x+1)·W/w and rows y·H/h ..
/// (y+1)·H/h (at least one of each); per output row the source rows are first summed per
/// column, so each source byte is read once.
pub fn thumbnail(img: &Rgb8, width: usize) -> Rgb8 {
    if img.width <= width || img.width == 0 || img.data.len() != 3 * img.width * img.height {
        return img.clone();
    }
    let (sw, sh) = (img.width, img.height);
    let height = (sh * width / sw).max(1);
    let span = |i: usize, n: usize, src: usize| {
        let lo = i * src / n;
        (lo, ((i + 1) * src / n).max(lo + 1))
    };
    let cols: Vec<(usize, usize)> = (0..width).map(|x| span(x, width, sw)).collect();
    let mut out = Rgb8::new(width, height);
    let mut sums = vec![0u32; 3 * sw];
    for (y, orow) in out.data.chunks_exact_mut(3 * width).enumerate() {
        let (y0, y1) = span(y, height, sh);
        sums.fill(0);
        for row in img.data.chunks_exact(3 * sw).take(y1).skip(y0) {
            for (s, &v) in sums.iter_mut().zip(row) {
                *s += v as u32;
            }
        }
        for (o, &(x0, x1)) in orow.chunks_exact_mut(3).zip(&cols) {
            let n = ((y1 - y0) * (x1 - x0)) as u32;
            let mut acc = [0u32; 3];
            for px in sums[3 * x0..3 * x1].chunks_exact(3) {
                acc[0] += px[0];
                acc[1] += px[1];
                acc[2] += px[2];
            }
            for (dst, a) in o.iter_mut().zip(acc) {
                *dst = ((a + n / 2) / n) as u8;
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The thumbnail's definition, pixel by pixel.
    fn thumbnail_reference(img: &Rgb8, width: usize) -> Rgb8 {
        let height = (img.height * width / img.width).max(1);
        let mut out = Rgb8::new(width, height);
        for y in 0..height {
            let y0 = y * img.height / height;
            let y1 = ((y + 1) * img.height / height).max(y0 + 1);
            for x in 0..width {
                let x0 = x * img.width / width;
                let x1 = ((x + 1) * img.width / width).max(x0 + 1);
                let mut acc = [0u32; 3];
                for yy in y0..y1 {
                    for xx in x0..x1 {
                        for (a, v) in acc.iter_mut().zip(img.get(xx, yy)) {
                            *a += v as u32;
                        }
                    }
                }
                let n = ((y1 - y0) * (x1 - x0)) as u32;
                out.set(x, y, acc.map(|a| ((a + n / 2) / n) as u8));
            }
        }
        out
    }

    #[test]
    fn thumbnail_is_the_box_mean() {
        let mut r = crate::rng::SplitMix64::new(4);
        for &(w, h, tw) in &[
            (1920, 1080, 320),
            (641, 513, 320),
            (333, 7, 100),
            (50, 900, 49),
        ] {
            let img = Rgb8::from_vec(w, h, (0..3 * w * h).map(|_| r.next_u64() as u8).collect());
            assert_eq!(
                thumbnail(&img, tw),
                thumbnail_reference(&img, tw),
                "{w}x{h} -> {tw}"
            );
        }
        let small = Rgb8::new(10, 4);
        assert_eq!(thumbnail(&small, 20), small);
    }
}
