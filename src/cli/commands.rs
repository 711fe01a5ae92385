//! Command dispatch and what the commands share: option parsing, the prior, reports.
use super::args::*;
#[cfg(feature = "batch")]
use super::{batch::batch, db::db};
use super::{
    bench::bench, demo::demo, eval::eval_register, fuse::fuse, register::register, synth::synth,
};
use irfuse::geometry::Homography;

use irfuse::image::Rgb8;
use irfuse::io::write;
use irfuse::pipeline::{Prior, RegisterOptions, Registration};
use irfuse::report::Report;
use irfuse::{ComposeOptions, Error, Result};
use std::path::Path;

pub fn dispatch(cli: Cli) -> Result<i32> {
    match cli.command {
        Command::Fuse(a) => fuse(&a),
        Command::Register(a) => register(&a),
        Command::Demo(a) => demo(&a),
        Command::EvalRegister(a) => eval_register(&a),
        Command::SynthPairs(a) => synth(&a),
        Command::Bench(a) => bench(&a),
        Command::Calibrate(a) => crate::cli::calibrate::run(&a).map(|_| 0),
        Command::Temps(a) => crate::cli::radiometry::run(&a).map(|_| 0),
        Command::Metrics(a) => crate::cli::radiometry::run_metrics(&a).map(|_| 0),
        #[cfg(feature = "batch")]
        Command::Batch(a) => batch(&a),
        #[cfg(feature = "batch")]
        Command::Db(c) => db(&c),
        Command::Boxes(a) => super::boxes::run(&a),
        Command::Hotspots(a) => super::hotspots::run(&a),
        #[cfg(feature = "batch")]
        Command::Dataset(a) => super::dataset::run(&a),
        Command::Info { file } => {
            let v = irfuse::io::metadata::info_json(&file)?;
            println!("{}", serde_json::to_string_pretty(&v).unwrap_or_default());
            Ok(0)
        }
    }
}

pub fn register_options(m: &MethodArgs) -> Result<RegisterOptions> {
    let mut o = RegisterOptions::default();
    o.detector.rule = m.rule;
    o.detector.threshold = m.threshold;
    o.detector.max_keypoints = m.keypoints;
    o.detector.levels = m.levels;
    o.detector.scale_factor = m.scale_factor;
    o.detector.max_side = m.max_side;
    o.matching.ratio = m.ratio;
    o.matching.mutual = !m.no_mutual;
    o.matching.max_distance = m.max_distance;
    o.ransac_threshold_px = m.ransac_threshold;
    o.ransac.seed = m.seed;
    o.min_inliers = m.min_inliers;
    if !(m.scale_factor > 1.0 && m.scale_factor < 4.0) {
        return Err(Error::InvalidInput(format!(
            "--scale-factor {} must be in (1, 4)",
            m.scale_factor
        )));
    }
    if m.keypoints == 0 || m.levels == 0 || m.max_side < 64 {
        return Err(Error::InvalidInput(
            "--keypoints and --levels must be positive, --max-side at least 64".into(),
        ));
    }
    if let Some(s) = m.scale_hint {
        if !(s.is_finite() && s > 0.0) {
            return Err(Error::InvalidInput(format!(
                "--scale-hint {s} must be a positive number"
            )));
        }
    }
    if !m.min_confidence.is_finite() {
        return Err(Error::InvalidInput(
            "--min-confidence must be a number".into(),
        ));
    }
    if !m.min_margin.is_finite() {
        return Err(Error::InvalidInput("--min-margin must be a number".into()));
    }
    if !(m.small_frame_confidence.is_finite() && m.small_frame_confidence >= 0.0) {
        return Err(Error::InvalidInput(
            "--small-frame-confidence must be a number >= 0".into(),
        ));
    }
    o.method = m.register;
    o.features_on = m.features_on;
    o.dense.scale_hint = m.scale_hint;
    o.dense.min_confidence = m.min_confidence;
    o.dense.min_margin = m.min_margin;
    o.dense.small_frame_confidence = m.small_frame_confidence;
    o.dense.polish_side = m.dense_polish_side;
    o.dense.search = m.scale_hint.is_none();
    o.dense_refine = m.dense_refine;
    o.dense.model = m.dense_model;
    o.dense.coarse_model = m.dense_coarse_model;
    o.dense.bounds = irfuse::register::dense::plausible::Bounds {
        scale: m.max_scale_change,
        anisotropy: m.max_anisotropy,
        perspective: m.max_perspective,
        prior_move: m.max_prior_move,
        hint_move: m.max_hint_move,
    };
    o.dense.min_agree = m.min_agree;
    o.dense.min_nmi_z = m.min_nmi_z;
    o.dense.min_nmi_z_search = m.min_nmi_z_search;
    o.dense.bounded = m.bounded_refine;
    if !(m.max_nmi_peak_level_px.is_finite() && m.max_nmi_peak_level_px >= 0.0) {
        return Err(Error::InvalidInput(
            "--max-nmi-peak-level-px must be a number >= 0".into(),
        ));
    }
    o.dense.max_nmi_peak_level_px = m.max_nmi_peak_level_px;
    let backward = [
        m.backward_guard_px,
        m.backward_backing_px,
        m.backward_backing_confidence,
        m.backward_backing_margin,
    ];
    if backward.iter().any(|v| !(v.is_finite() && *v >= 0.0)) {
        return Err(Error::InvalidInput(
            "--backward-guard-px, --backward-backing-px, --backward-backing-confidence and \
             --backward-backing-margin must be numbers >= 0"
                .into(),
        ));
    }
    o.dense.backward = irfuse::register::dense::backward::Backward {
        guard_px: m.backward_guard_px,
        backing_px: m.backward_backing_px,
        backing_min_confidence: m.backward_backing_confidence,
        backing_min_margin: m.backward_backing_margin,
    };
    if !(m.local_norm_sigma.is_finite()
        && m.local_norm_sigma >= 0.0
        && m.local_norm_floor.is_finite()
        && m.local_norm_floor >= 0.0)
    {
        return Err(Error::InvalidInput(
            "--local-norm-sigma and --local-norm-floor must be numbers >= 0".into(),
        ));
    }
    o.dense.local_norm = irfuse::register::dense::field::LocalNorm {
        sigma: m.local_norm_sigma,
        floor: m.local_norm_floor,
    };
    for (name, v) in [
        ("--max-scale-change", m.max_scale_change),
        ("--max-anisotropy", m.max_anisotropy),
        ("--max-perspective", m.max_perspective),
        ("--max-prior-move", m.max_prior_move),
        ("--max-hint-move", m.max_hint_move),
    ] {
        if v.is_nan() || v < 0.0 {
            return Err(Error::InvalidInput(format!(
                "{name} {v} must be a number >= 0"
            )));
        }
    }
    if m.min_nmi_z.is_nan() || m.min_nmi_z_search.is_nan() {
        return Err(Error::InvalidInput(
            "--min-nmi-z and --min-nmi-z-search must be numbers".into(),
        ));
    }
    if let Some(p) = &m.prior {
        o.prior = Some(load_prior(p)?);
    }
    if let (Some(path), Some(irfuse::calib::ground_sample::SceneDistance::Metres(d))) =
        (&m.calib, m.distance)
    {
        let rig = irfuse::calib::read_rig(path)?;
        o.prior = Some(Prior {
            homography: irfuse::calib::prior_homography_checked(&rig, d)?,
            source: format!("calibration {} at {d} m", path.display()),
        });
    }
    o.fallback_prior = o.prior.is_some() && m.fallback != Some(Fallback::None);
    let per_frame_prior = m.distance == Some(irfuse::calib::ground_sample::SceneDistance::Auto);
    if m.fallback == Some(Fallback::Prior) && o.prior.is_none() && !per_frame_prior {
        return Err(Error::InvalidInput(
            "--fallback prior needs a prior (--prior FILE or --calib RIG --distance D)".into(),
        ));
    }
    Ok(o)
}

/// A prior file: any JSON object with a 3×3 "homography" (a report or a TRUTH pair will do).
pub(super) fn load_prior(path: &Path) -> Result<Prior> {
    #[derive(serde::Deserialize)]
    struct P {
        homography: [[f64; 3]; 3],
        source: Option<String>,
    }
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let p: P = serde_json::from_str(&text)
        .map_err(|e| Error::InvalidInput(format!("{}: not a prior file: {e}", path.display())))?;
    let h = Homography::from_rows(&p.homography);
    if !h.matrix().iter().all(|v| v.is_finite()) || h.matrix().determinant().abs() < 1e-12 {
        return Err(Error::InvalidInput(format!(
            "{}: the prior homography is singular or not finite",
            path.display()
        )));
    }
    Ok(Prior {
        homography: h / h[(2, 2)],
        source: p
            .source
            .unwrap_or_else(|| format!("file {}", path.display())),
    })
}

/// Default working size of the report's metrics for one pair, and for the pairs of a flight.
pub(super) const FUSE_METRICS_MAX_SIDE: usize = 1024;
#[cfg(feature = "batch")]
pub(super) const BATCH_METRICS_MAX_SIDE: usize = 512;

pub(super) fn compose_options(c: &ComposeArgs) -> Result<ComposeOptions> {
    if c.edge_strength.is_some() && c.mode != irfuse::compose::FusionMode::Edges {
        return Err(Error::InvalidInput(format!(
            "--edge-strength applies to --mode edges only (the mode is {})",
            c.mode
        )));
    }
    let o = ComposeOptions {
        alpha: c.alpha,
        gamma: c.gamma,
        palette: c.palette,
        mode: c.mode,
        edge_strength: c.edge_strength.unwrap_or(1.0),
        span: c.span,
        isotherm: c.isotherm,
        isotherm_color: c.isotherm_color,
        legend: c.legend,
        metrics: !c.no_metrics,
        metrics_max_side: c.metrics_max_side.unwrap_or(FUSE_METRICS_MAX_SIDE),
    };
    irfuse::compose::render::validate(&o)?;
    Ok(o)
}

pub(super) fn options_json(
    reg: &RegisterOptions,
    comp: Option<&ComposeOptions>,
) -> serde_json::Value {
    let mut v = serde_json::json!({ "register": reg });
    if let Some(c) = comp {
        v["compose"] = serde_json::to_value(c).unwrap_or_default();
    }
    v
}

pub(super) fn write_report(path: &Path, report: &Report) -> Result<()> {
    write::write_bytes_atomic(path, report.to_json().as_bytes())
}

pub(super) fn write_matches(path: &Path, src: &Rgb8, dst: &Rgb8, reg: &Registration) -> Result<()> {
    let sp: Vec<(f32, f32)> = reg
        .src
        .keypoints
        .iter()
        .map(|k| (k.x as f32, k.y as f32))
        .collect();
    let dp: Vec<(f32, f32)> = reg
        .dst
        .keypoints
        .iter()
        .map(|k| (k.x as f32, k.y as f32))
        .collect();
    let pairs: Vec<(usize, usize)> = reg.matches.iter().map(|m| (m.src, m.dst)).collect();
    let mut inl = reg.inliers.clone();
    inl.resize(pairs.len(), false);
    let img = irfuse::features::marks::draw_matches(src, dst, &sp, &dp, &pairs, &inl);
    write::write_image_atomic(path, &img)
}

/// The library job for `fuse` arguments.
pub fn fuse_job(
    thermal: &Path,
    rgb: Option<&Path>,
    method: &MethodArgs,
    compose: &ComposeArgs,
) -> Result<irfuse::fuse::FuseJob> {
    let register = register_options(method)?;
    let comp = compose_options(compose)?;
    let options_json = options_json(&register, Some(&comp));
    Ok(irfuse::fuse::FuseJob {
        thermal: thermal.to_path_buf(),
        rgb: rgb.map(Path::to_path_buf),
        register,
        compose: comp,
        calib: method.calib.clone(),
        no_fallback: method.fallback == Some(Fallback::None),
        options_json,
        thermal_options: irfuse::io::thermal::ThermalOptions::from_env(),
        distance: method.distance,
    })
}

/// The thermal reading options of `fuse` and `batch` (`--dji-sdk` before `IRFUSE_DJI_SDK`),
/// also recorded in the report's options.
pub fn set_thermal_options(job: &mut irfuse::fuse::FuseJob, t: &ThermalArgs) {
    let o = thermal_options(t);
    job.options_json["thermal"] = serde_json::json!({
        "dji_sdk": o.dji_sdk, "measurement": o.measurement,
    });
    job.thermal_options = o;
}

fn thermal_options(t: &ThermalArgs) -> irfuse::io::thermal::ThermalOptions {
    irfuse::io::thermal::ThermalOptions {
        dji_sdk: irfuse::io::dji_sdk::resolve_dir(t.dji_sdk.as_deref()),
        measurement: irfuse::io::dji_sdk::Overrides {
            emissivity: t.emissivity,
            distance_m: t.object_distance,
            humidity: t.humidity,
            reflected_temp_c: t.reflected_temp,
        },
        distance_from_rangefinder: false,
    }
}
