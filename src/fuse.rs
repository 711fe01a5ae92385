//! One frame pair end to end: load, register, compose, report. Shared by `irfuse fuse`, `demo`
//! and the batch runner, so a flight's pairs are fused exactly as single frames are.
use crate::image::Rgb8;
use crate::io::{read, thermal::ThermalInput};
use crate::pipeline::{FailedRegistration, Pipeline, Prior, RegisterOptions, Registration};
use crate::report::{Inputs, Report};
use crate::{ComposeOptions, Error, Result};
use std::path::PathBuf;
use std::time::Instant;

/// What to fuse and how.
#[derive(Clone, Debug)]
pub struct FuseJob {
    pub thermal: PathBuf,
    /// None: the thermal file's embedded visible image (FLIR), with the camera alignment as prior.
    pub rgb: Option<PathBuf>,
    pub register: RegisterOptions,
    pub compose: ComposeOptions,
    /// A rig calibration: the thermal frame is undistorted before registration.
    pub calib: Option<PathBuf>,
    /// `--fallback none` was given: a prior found in the file is used as a guide only.
    pub no_fallback: bool,
    /// The options as the report records them.
    pub options_json: serde_json::Value,
    /// How the thermal file is read (DJI Thermal SDK, measurement parameters).
    pub thermal_options: crate::io::thermal::ThermalOptions,
    /// `--distance`: with `calib`, the scene distance of the prior H(d) (`Auto`: each frame's
    /// laser rangefinder distance, also the temperatures' object distance unless one is given).
    pub distance: Option<crate::calib::ground_sample::SceneDistance>,
}

/// Decoded frames of a pair, ready for [`fuse_frames`].
pub struct LoadedPair {
    pub thermal: ThermalInput,
    pub rgb: Rgb8,
    pub rgb_name: String,
    pub register: RegisterOptions,
    pub decode_ms: f64,
    /// EXIF/XMP metadata of the two files (absent for video frames).
    pub metadata: PairMetadata,
}

/// The metadata of a pair's files, and what the composite keeps of the RGB file (its EXIF, GPS
/// and XMP, taken from the bytes its decoder read, so writing the composite reads nothing again).
#[derive(Clone, Debug, Default)]
pub struct PairMetadata {
    pub thermal: Option<crate::io::metadata::Metadata>,
    pub rgb: Option<crate::io::metadata::Metadata>,
    pub rgb_path: Option<PathBuf>,
    pub rgb_keep: Option<crate::io::keep_metadata::SourceMetadata>,
}

impl PairMetadata {
    /// Reads the metadata of whichever files are given (a file that cannot be read gets none;
    /// the frame's own decoder reports that).
    pub fn read(thermal: Option<&std::path::Path>, rgb: Option<&std::path::Path>) -> Self {
        let read = |p: Option<&std::path::Path>| {
            p.and_then(|p| crate::io::metadata::read_metadata(p).ok())
        };
        PairMetadata {
            thermal: read(thermal),
            rgb: read(rgb),
            rgb_path: rgb.map(std::path::Path::to_path_buf),
            rgb_keep: rgb.and_then(crate::io::keep_metadata::read_source),
        }
    }
}

/// The outcome of one pair. A failed registration is not an `Err`: it carries its report.
pub struct Fused {
    pub report: Report,
    /// None when registration failed.
    pub composite: Option<Rgb8>,
    pub failed: Option<String>,
    pub registration: Registration,
}

/// Reads both frames of `job` (and the camera prior of a FLIR file fused alone).
pub fn load_pair(job: &FuseJob) -> Result<LoadedPair> {
    use crate::io::metadata::metadata_from_bytes;
    let t = Instant::now();
    // Each file is read once: its metadata is parsed from the bytes its decoder gets.
    let (thermal, thermal_meta) = crate::io::stagelog::timed("decode thermal", || {
        let path = &job.thermal;
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        let meta = metadata_from_bytes(&bytes);
        let opts = thermal_options_for(job, Some(&meta));
        crate::io::thermal::load_thermal_bytes_with(path, &bytes, &opts).map(|t| (t, meta))
    })?;
    let (rgb, rgb_meta, rgb_keep) = match &job.rgb {
        Some(p) => {
            let (img, meta, keep) = crate::io::stagelog::timed("decode rgb", || {
                let bytes = read::read_image_file(p)?;
                let meta = metadata_from_bytes(&bytes);
                let keep = crate::io::keep_metadata::source_metadata(&bytes);
                read::load_rgb_bytes(p, &bytes).map(|img| (img, meta, keep))
            })?;
            (Some((img, p.display().to_string())), Some(meta), Some(keep))
        }
        None => (None, None, None),
    };
    let mut pair = prepare(thermal, rgb, job)?;
    pair.metadata = PairMetadata {
        thermal: Some(thermal_meta),
        rgb: rgb_meta,
        rgb_path: job.rgb.clone(),
        rgb_keep,
    };
    apply_rangefinder_prior(&mut pair, job)?;
    pair.decode_ms = t.elapsed().as_secs_f64() * 1e3;
    Ok(pair)
}

/// The frame's laser rangefinder distance, when it has one.
pub fn rangefinder_distance(m: Option<&crate::io::metadata::Metadata>) -> Option<f64> {
    m?.rangefinder
        .as_ref()?
        .distance_m
        .filter(|d| d.is_finite() && *d > 0.0)
}

/// The job's thermal options for one frame: with `--distance auto` and no object distance
/// given, the frame's rangefinder distance is the object distance (marked as such, so an SDK
/// that cannot take it keeps the file's own with a note instead of failing the frame).
pub fn thermal_options_for(
    job: &FuseJob,
    thermal_meta: Option<&crate::io::metadata::Metadata>,
) -> crate::io::thermal::ThermalOptions {
    let mut o = job.thermal_options.clone();
    if job.distance == Some(crate::calib::ground_sample::SceneDistance::Auto)
        && o.measurement.distance_m.is_none()
    {
        if let Some(d) = rangefinder_distance(thermal_meta) {
            o.measurement.distance_m = Some(d);
            o.distance_from_rangefinder = true;
        }
    }
    o
}

/// With `--calib RIG --distance auto`: the prior H(d) at the frame's rangefinder distance; a
/// frame without one gets no calibration prior, and a note says so.
pub fn apply_rangefinder_prior(pair: &mut LoadedPair, job: &FuseJob) -> Result<()> {
    let (Some(path), Some(crate::calib::ground_sample::SceneDistance::Auto)) =
        (&job.calib, job.distance)
    else {
        return Ok(());
    };
    match rangefinder_distance(pair.metadata.thermal.as_ref()) {
        Some(d) => {
            let rig = crate::calib::read_rig(path)?;
            pair.register.prior = Some(Prior {
                homography: crate::calib::prior_homography_checked(&rig, d)?,
                source: format!("calibration {} at the rangefinder's {d} m", path.display()),
            });
            pair.register.fallback_prior = !job.no_fallback;
        }
        None => pair.thermal.notes.push(
            "scene distance auto: the frame has no laser rangefinder distance \
             (XMP LRFTargetDistance), so no calibration prior"
                .into(),
        ),
    }
    Ok(())
}

/// The report's ground sample distance for a pair (`crate::calib::ground_sample`).
fn ground_sample_of(
    pair: &LoadedPair,
    job: &FuseJob,
) -> Option<crate::calib::ground_sample::GroundSample> {
    use crate::calib::ground_sample::{focal_px_from_metadata, ground_sample, SceneDistance};
    let lrf = rangefinder_distance(pair.metadata.thermal.as_ref());
    let distance = match job.distance {
        Some(SceneDistance::Metres(d)) => Some((d, "distance")),
        _ => lrf.map(|d| (d, "rangefinder")).or(job
            .thermal_options
            .measurement
            .distance_m
            .map(|d| (d, "object_distance"))),
    };
    let (tw, th) = (pair.thermal.gray.width, pair.thermal.gray.height);
    let (rw, rh) = (pair.rgb.width, pair.rgb.height);
    let rig = job
        .calib
        .as_ref()
        .and_then(|p| crate::calib::read_rig(p).ok());
    let from_rig = |c: Option<&crate::calib::CameraCalibration>, w: usize| {
        c.filter(|c| c.image_size[0] > 0).map(|c| {
            (
                c.camera.fx * w as f64 / c.image_size[0] as f64,
                "rig calibration fx".to_string(),
            )
        })
    };
    let thermal_px = from_rig(rig.as_ref().map(|r| &r.thermal), tw).or_else(|| {
        pair.metadata
            .thermal
            .as_ref()
            .and_then(|m| focal_px_from_metadata(m, tw, th, true))
    });
    let rgb_px = from_rig(rig.as_ref().map(|r| &r.rgb), rw).or_else(|| {
        pair.metadata
            .rgb
            .as_ref()
            .and_then(|m| focal_px_from_metadata(m, rw, rh, false))
    });
    ground_sample(distance, thermal_px, rgb_px)
}

/// Frames decoded elsewhere (a video stream): `rgb` None takes the thermal file's embedded
/// visible image, with the camera alignment as the prior; a calibration undistorts the thermal
/// frame.
pub fn prepare(
    mut thermal: ThermalInput,
    rgb: Option<(Rgb8, String)>,
    job: &FuseJob,
) -> Result<LoadedPair> {
    let mut register = job.register.clone();
    let (rgb, rgb_name) = match rgb {
        Some(v) => v,
        None => {
            let Some(v) = thermal.visible.clone() else {
                return Err(Error::bad_option(
                    "rgb",
                    format!(
                        "{}: no `rgb` given and the file has no embedded visible image",
                        job.thermal.display()
                    ),
                ));
            };
            if register.prior.is_none() {
                if let Some(h) = thermal.alignment {
                    register.prior = Some(Prior {
                        homography: h,
                        source: "camera alignment (FLIR Real2IR/OffsetX/OffsetY)".into(),
                    });
                    register.fallback_prior = !job.no_fallback;
                }
            }
            (
                v,
                format!("{} (embedded visible image)", job.thermal.display()),
            )
        }
    };
    if let Some(path) = &job.calib {
        // The calibration prior maps undistorted thermal pixels.
        let rig = crate::calib::read_rig(path)?;
        thermal.gray = crate::calib::undistort_thermal(&rig, &thermal.gray);
        thermal.values.plane = crate::calib::undistort_thermal_values(&rig, &thermal.values.plane);
    }
    Ok(LoadedPair {
        thermal,
        rgb,
        rgb_name,
        register,
        decode_ms: 0.0,
        metadata: PairMetadata::default(),
    })
}

/// Registers and composes a loaded pair with `register` (the pair's own options, or those with
/// another prior); `thermal_name` is how the report names the source. The frames are borrowed,
/// so a caller can fuse them again (the batch's temporal retry) without copying them.
pub fn fuse_frames(
    pipeline: &Pipeline,
    pair: &LoadedPair,
    register: &RegisterOptions,
    thermal_name: &str,
    job: &FuseJob,
) -> Result<Fused> {
    let t_total = Instant::now();
    let LoadedPair {
        thermal,
        rgb,
        rgb_name,
        decode_ms,
        ..
    } = pair;
    let pair_metadata = &pair.metadata;
    let decode_ms = *decode_ms;
    // The RGB frame goes to the backend's device once: gray conversion, the RGB frame's
    // feature detection and the blend read it there (the CPU keeps the host frame). Only the
    // composite comes back: the host makes its own gray frame (for matching, the dense
    // fallback and the metrics), the same bytes as the device's.
    let frame = pipeline.backend().upload_frame(rgb)?;
    let rgb_gray =
        crate::io::stagelog::timed("gray", || pipeline.backend().gray_frame_kept(&frame));
    let rgb_gray = match rgb_gray {
        Ok(g) => g,
        Err(e) => {
            pipeline.backend().release_frame(frame);
            return Err(e);
        }
    };
    let (reg, failed) = split(crate::io::stagelog::timed("register", || {
        pipeline.register_on(&thermal.gray, &rgb_gray, Some(&frame), register)
    }));
    let mut report = pipeline.report(&reg, failed.as_deref(), job.options_json.clone());
    report.timings_ms.decode = decode_ms;
    report.inputs = Inputs {
        src: thermal_name.to_string(),
        dst: rgb_name.clone(),
        src_kind: thermal.kind.to_string(),
        notes: thermal.notes.clone(),
        src_size: [thermal.gray.width, thermal.gray.height],
        dst_size: [rgb.width, rgb.height],
        metadata: crate::report::InputMetadata::of(
            pair_metadata.thermal.as_ref(),
            pair_metadata.rgb.as_ref(),
        ),
    };
    report.ground_sample_distance_mm = ground_sample_of(pair, job);
    report.temperature = thermal
        .celsius
        .as_ref()
        .and_then(|t| crate::io::thermal::summarise_temperatures(t, 16));
    let mut composite = None;
    if failed.is_none() {
        let t = Instant::now();
        let r = crate::compose::render::render_on_frame(
            pipeline.backend(),
            &thermal.values,
            &frame,
            Some(&rgb_gray),
            &reg.homography,
            &job.compose,
        );
        let r = match r {
            Ok(r) => r,
            Err(e) => {
                pipeline.backend().release_frame(frame);
                return Err(e);
            }
        };
        report.timings_ms.metrics = r.metrics_ms;
        report.timings_ms.warp_blend = t.elapsed().as_secs_f64() * 1e3 - r.metrics_ms;
        report.overlay = Some(r.overlay);
        report.fusion = Some(r.fusion);
        report.span = Some(r.span);
        report.isotherm = r.isotherm;
        report.legend = r.legend;
        report.metrics = r.metrics;
        composite = Some(r.image);
        for (stage, ms) in pipeline.backend().stage_timings() {
            *report.timings_ms.gpu.entry(stage).or_default() += ms;
        }
    }
    pipeline.backend().release_frame(frame);
    report.timings_ms.total = decode_ms + t_total.elapsed().as_secs_f64() * 1e3;
    Ok(Fused {
        report,
        composite,
        failed,
        registration: reg,
    })
}

/// [`load_pair`] then [`fuse_frames`]; the frames come back too (for the match drawing).
pub fn fuse_files(pipeline: &Pipeline, job: &FuseJob) -> Result<(LoadedPair, Fused)> {
    let pair = load_pair(job)?;
    let fused = fuse_frames(
        pipeline,
        &pair,
        &pair.register,
        &job.thermal.display().to_string(),
        job,
    )?;
    Ok((pair, fused))
}

pub fn split(
    r: std::result::Result<Registration, FailedRegistration>,
) -> (Registration, Option<String>) {
    match r {
        Ok(reg) => (reg, None),
        Err(f) => (*f.partial, Some(f.reason)),
    }
}
