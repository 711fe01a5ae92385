//! The pipeline of METHOD Block 2: key points on both frames, matching, robust homography, then
//! warp, palette and weighted overlay. The per-pixel stages run on a [`Backend`].
use crate::backend::{self, Backend, BackendChoice, DeviceFrame};
use crate::features::matching::{match_descriptors, match_guided, Guide, Match, MatchOptions};
use crate::features::{DetectorOptions, Features, Keypoint};
use crate::geometry::ErrorUnit;
use crate::geometry::{self, Homography, Point, RansacConfig};
use crate::image::{Gray8, Rgb8};
use crate::register::dense::{self, DenseOptions};
use crate::report::{
    self, DenseReport, DenseStart, ErrorStats, OverlayReport, Report, SrcDst, Timings,
};
use crate::{Error, Result};
use std::time::Instant;

pub use crate::report::RegistrationPath;

/// A known thermal -> RGB mapping (calibration, camera metadata, a previous frame).
#[derive(Clone, Debug, PartialEq)]
pub struct Prior {
    pub homography: Homography,
    pub source: String,
}

crate::named_enum! {
    /// What the feature path detects and describes on (`--features-on`).
    pub enum FeatureInput {
        /// The gray images (the paper's pipeline).
        Gray = "gray",
        /// Their percentile-scaled gradient magnitudes ([`crate::register::dense::structure_image`]): the edge's
        /// sign is gone, so a contrast flip (hot as dark in one modality, bright in the other) no
        /// longer changes the descriptor bits.
        Structure = "structure",
    }
}

impl std::str::FromStr for FeatureInput {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        FeatureInput::from_name(s).ok_or_else(|| {
            format!(
                "unknown feature input {s:?} ({})",
                FeatureInput::names_joined(", ")
            )
        })
    }
}

crate::named_enum! {
    /// Which registration paths run (`--register`).
    pub enum RegisterMethod {
        /// The paper's feature pipeline; when it fails, the dense registration (cross-modal pairs).
        Auto = "auto",
        /// The feature pipeline only.
        Features = "features",
        /// The dense registration only (from the prior, the scale hint, or a global search).
        Dense = "dense",
    }
}

impl std::str::FromStr for RegisterMethod {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        RegisterMethod::from_name(s).ok_or_else(|| {
            format!(
                "unknown registration method {s:?} ({})",
                RegisterMethod::names_joined(", ")
            )
        })
    }
}

#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct RegisterOptions {
    pub method: RegisterMethod,
    /// What the feature path works on.
    pub features_on: FeatureInput,
    /// The dense registration's options (its scale hint, its confidence threshold...).
    pub dense: DenseOptions,
    /// After a feature success, refine densely; the refinement is kept only when it is confident.
    pub dense_refine: bool,
    pub detector: DetectorOptions,
    pub matching: MatchOptions,
    pub ransac: RansacConfig,
    /// RANSAC threshold in working-resolution pixels of the destination.
    pub ransac_threshold_px: f64,
    /// Fewer inliers than this is a failure: chance consensus among wrong matches stays below it.
    pub min_inliers: usize,
    /// Inliers / matches below this is a failure.
    pub min_inlier_ratio: f64,
    #[serde(skip)]
    pub prior: Option<Prior>,
    /// Use the prior when features fail (instead of failing).
    pub fallback_prior: bool,
    /// With a prior, match only within this many working-resolution pixels of the predicted
    /// position (guided matching).
    pub guide_radius_px: f64,
    /// With a prior, a feature estimate farther than this (mean corner distance, working px) from
    /// the prior is rejected as a wrong consensus.
    pub prior_tolerance_px: f64,
}

impl Default for RegisterOptions {
    fn default() -> Self {
        RegisterOptions {
            method: RegisterMethod::Auto,
            features_on: FeatureInput::Gray,
            dense: DenseOptions::default(),
            dense_refine: false,
            detector: DetectorOptions::default(),
            matching: MatchOptions::default(),
            ransac: RansacConfig::default(),
            ransac_threshold_px: 2.5,
            min_inliers: 15,
            min_inlier_ratio: 0.1,
            prior: None,
            fallback_prior: false,
            guide_radius_px: 40.0,
            prior_tolerance_px: 60.0,
        }
    }
}

pub use crate::compose::ComposeOptions;

/// Everything known about one registration, for the report and the match drawing.
#[derive(Clone, Debug)]
pub struct Registration {
    pub homography: Homography,
    pub path: RegistrationPath,
    pub note: Option<String>,
    pub src: Features,
    pub dst: Features,
    pub matches: Vec<Match>,
    pub inliers: Vec<bool>,
    pub inlier_count: usize,
    pub errors: ErrorStats,
    pub timings: Timings,
    pub dense: Option<DenseReport>,
}

/// A failed registration still carries what was measured, so the report can say why.
#[derive(Clone, Debug)]
pub struct FailedRegistration {
    pub reason: String,
    pub partial: Box<Registration>,
}

pub struct Pipeline {
    backend: Box<dyn Backend>,
}

impl Pipeline {
    pub fn new(choice: BackendChoice) -> Result<Pipeline> {
        Ok(Pipeline {
            backend: select_backend(choice)?,
        })
    }

    pub fn with_backend(backend: Box<dyn Backend>) -> Pipeline {
        Pipeline { backend }
    }

    pub fn backend(&self) -> &dyn Backend {
        self.backend.as_ref()
    }

    /// Key points and descriptors of several images (e.g. the frames of many pairs), overlapped
    /// on the backend; each result equals that of its own [`Backend::features`] call.
    pub fn features_many(&self, imgs: &[&Gray8], opts: &DetectorOptions) -> Vec<Result<Features>> {
        self.backend.features_many(imgs, opts)
    }

    /// Estimates H mapping `src` pixels to `dst` pixels (METHOD 2.2–2.6).
    pub fn register(
        &self,
        src: &Gray8,
        dst: &Gray8,
        opts: &RegisterOptions,
    ) -> std::result::Result<Registration, FailedRegistration> {
        self.register_on(src, dst, None, opts)
    }

    /// [`Pipeline::register`] where `dst` is the [`Backend::gray_frame`] of `dst_frame`: the
    /// feature path detects and describes it where the backend kept it (the GPU reads the gray
    /// frame on the device instead of uploading it again). The same registration.
    pub fn register_on(
        &self,
        src: &Gray8,
        dst: &Gray8,
        dst_frame: Option<&DeviceFrame>,
        opts: &RegisterOptions,
    ) -> std::result::Result<Registration, FailedRegistration> {
        let mut timings = Timings::default();
        let empty = |reason: String, timings: Timings| FailedRegistration {
            reason,
            partial: Box::new(Registration {
                homography: Homography::identity(),
                path: RegistrationPath::Features,
                note: None,
                src: Features::default(),
                dst: Features::default(),
                matches: Vec::new(),
                inliers: Vec::new(),
                inlier_count: 0,
                errors: ErrorStats::default(),
                timings,
                dense: None,
            }),
        };
        if opts.method == RegisterMethod::Dense {
            let partial = empty(String::new(), timings).partial;
            return self.register_dense_path(src, dst, opts, *partial, String::new());
        }
        // Both images at once: side by side on the CPU, both frames in flight on the GPU.
        let structure;
        let (fsrc, fdst, fdst_frame) = match opts.features_on {
            FeatureInput::Gray => (src, dst, dst_frame),
            FeatureInput::Structure => {
                structure = (
                    crate::register::dense::structure_image(src),
                    crate::register::dense::structure_image(dst),
                );
                (&structure.0, &structure.1, None)
            }
        };
        let mut both = self
            .backend
            .features_many_on(&[(fsrc, None), (fdst, fdst_frame)], &opts.detector);
        let (b, a) = (both.pop(), both.pop());
        let (fs, fd) = match (a, b) {
            (Some(Ok(a)), Some(Ok(b))) => (a, b),
            (Some(Err(e)), _) | (_, Some(Err(e))) => return Err(empty(e.to_string(), timings)),
            _ => return Err(empty("the backend lost an image".into(), timings)),
        };
        timings.detect = fs.detect_ms + fd.detect_ms;
        timings.describe = fs.describe_ms + fd.describe_ms;

        let t = Instant::now();
        let dst_scale =
            (dst.width.max(dst.height) as f64 / opts.detector.max_side.max(1) as f64).max(1.0);
        let matches = match &opts.prior {
            Some(prior) => {
                let predicted: Vec<Option<(f64, f64)>> = fs
                    .keypoints
                    .iter()
                    .map(|k| {
                        geometry::transfer(&prior.homography, &Point::new(k.x, k.y))
                            .map(|p| (p.x, p.y))
                    })
                    .collect();
                let dst_points: Vec<(f64, f64)> = fd.keypoints.iter().map(|k| (k.x, k.y)).collect();
                let guide = Guide {
                    predicted: &predicted,
                    dst_points: &dst_points,
                    radius: opts.guide_radius_px * dst_scale,
                };
                match_guided(
                    &fs.descriptors,
                    &fd.descriptors,
                    &opts.matching,
                    Some(&guide),
                )
            }
            None => match_descriptors(&fs.descriptors, &fd.descriptors, &opts.matching),
        };
        timings.matching = ms(t);

        let t = Instant::now();
        let mut outcome = estimate(
            &fs.keypoints,
            &fd.keypoints,
            &matches,
            src,
            dst,
            opts,
            dst_scale,
        );
        if let (Ok(est), Some(prior)) = (&outcome, &opts.prior) {
            let gap =
                est.h
                    .corner_error(&prior.homography, (src.width, src.height), ErrorUnit::Dst);
            if gap > opts.prior_tolerance_px * dst_scale {
                outcome = Err((
                    format!(
                        "the feature estimate is {gap:.1} px from the {} prior",
                        prior.source
                    ),
                    est.inliers.clone(),
                    est.inlier_count,
                ));
            }
        }
        timings.homography = ms(t);

        let mut reg = Registration {
            homography: Homography::identity(),
            path: RegistrationPath::Features,
            note: None,
            src: fs,
            dst: fd,
            matches,
            inliers: Vec::new(),
            inlier_count: 0,
            errors: ErrorStats::default(),
            timings,
            dense: None,
        };
        match outcome {
            Ok(est) => {
                reg.homography = est.h;
                reg.inliers = est.inliers;
                reg.inlier_count = est.inlier_count;
                reg.errors = est.errors;
                if let Some(prior) = &opts.prior {
                    reg.path = RegistrationPath::FeaturesAndPrior;
                    reg.note = Some(format!(
                        "features agree with the {} prior to {:.1} px",
                        prior.source,
                        reg.homography.corner_error(
                            &prior.homography,
                            (src.width, src.height),
                            ErrorUnit::Dst
                        )
                    ));
                }
                if opts.method == RegisterMethod::Auto
                    && (opts.prior.is_some() || opts.dense.scale_hint.is_some())
                {
                    // Auto with a rig (a scale hint or a prior: a thermal/RGB pair): the feature
                    // estimate must be confirmed by the dense registration started from it (the
                    // same gates as any dense optimum, the rig's bounds included), else the
                    // dense path runs from its own start. Across modalities a feature consensus
                    // is rare and poor (on the evaluation set's tuning part 4 claims, 1.6–41 px
                    // off where the dense path got 0.3–1.8 px; on flight frames 8 of 53 more
                    // than 6 px off). Without a rig (two photos) the features stand as they are.
                    return match self.confirm_features(src, dst, opts, &mut reg) {
                        Ok(()) => Ok(reg),
                        Err(why) => self.register_dense_path(src, dst, opts, reg, why),
                    };
                }
                if opts.dense_refine {
                    self.refine_features_densely(src, dst, opts, &mut reg);
                }
                Ok(reg)
            }
            Err((reason, inliers, count)) => {
                reg.inliers = inliers;
                reg.inlier_count = count;
                if opts.method == RegisterMethod::Auto {
                    return self.register_dense_path(src, dst, opts, reg, reason);
                }
                match (&opts.prior, opts.fallback_prior) {
                    (Some(prior), true) => {
                        reg.homography = prior.homography;
                        reg.path = RegistrationPath::Prior;
                        reg.note = Some(format!(
                            "features failed ({reason}); using the {} prior",
                            prior.source
                        ));
                        Ok(reg)
                    }
                    _ => Err(FailedRegistration {
                        reason,
                        partial: Box::new(reg),
                    }),
                }
            }
        }
    }

    /// The dense registration (`crate::register::dense`) after the features failed for `why` (or were not
    /// run): started from the prior when there is one, else from the scale hint, else from a
    /// global search. A confident result is a success; otherwise `--fallback prior` uses the
    /// prior and says so, and without it the registration fails with both reasons.
    fn register_dense_path(
        &self,
        src: &Gray8,
        dst: &Gray8,
        opts: &RegisterOptions,
        mut reg: Registration,
        why: String,
    ) -> std::result::Result<Registration, FailedRegistration> {
        let t = Instant::now();
        let (init, start) = match (&opts.prior, opts.dense.scale_hint) {
            (Some(p), _) => (Some(p.homography), DenseStart::Prior(p.source.clone())),
            (None, Some(s)) => (None, DenseStart::ScaleHint(s)),
            (None, None) => (None, DenseStart::Search),
        };
        let mut dopts = opts.dense.clone();
        if init.is_none() && dopts.scale_hint.is_none() {
            dopts.search = true;
        }
        let outcome = dense::register_dense_on(self.backend(), src, dst, init.as_ref(), &dopts);
        reg.timings.dense = ms(t);
        let features_note = if why.is_empty() {
            String::new()
        } else {
            format!("features failed ({why}); ")
        };
        match outcome {
            Ok(r) => {
                reg.dense = Some(dense_report(&start, true, &r, &dopts));
                reg.homography = r.homography;
                reg.path = if init.is_some() {
                    RegistrationPath::DenseFromPrior
                } else {
                    RegistrationPath::Dense
                };
                reg.inliers.clear();
                reg.inlier_count = 0;
                reg.errors = ErrorStats::default();
                reg.note = Some(format!("{features_note}{}", r.note));
                Ok(reg)
            }
            Err(f) => {
                if let Some(p) = &f.partial {
                    reg.dense = Some(dense_report(&start, false, p, &dopts));
                }
                let reason = format!("{features_note}dense registration failed: {}", f.reason);
                match (&opts.prior, opts.fallback_prior) {
                    (Some(prior), true) => {
                        reg.homography = prior.homography;
                        reg.path = RegistrationPath::Prior;
                        reg.note = Some(format!("{reason}; using the {} prior", prior.source));
                        Ok(reg)
                    }
                    _ => Err(FailedRegistration {
                        reason,
                        partial: Box::new(reg),
                    }),
                }
            }
        }
    }

    /// Auto mode's check of a feature estimate: the dense registration started from it alone,
    /// judged by the dense gates. Confirmed, `reg` becomes its optimum (`features+dense`);
    /// refused, the reason (`reg` keeps the features' matches for the report).
    fn confirm_features(
        &self,
        src: &Gray8,
        dst: &Gray8,
        opts: &RegisterOptions,
        reg: &mut Registration,
    ) -> std::result::Result<(), String> {
        match self.dense_from_features(src, dst, opts, reg) {
            Ok(r) => {
                // Guided by a prior it stays `features+prior` (the temporal rule's re-registration
                // asks for that path); the dense confirmation is in the note and the report.
                if opts.prior.is_none() {
                    reg.path = RegistrationPath::FeaturesDense;
                }
                append_note(reg, format!("features confirmed densely: {}", r.note));
                Ok(())
            }
            Err(reason) => Err(format!(
                "the feature estimate ({} inliers) is not confirmed by the dense registration \
                 started from it: {reason}",
                reg.inlier_count
            )),
        }
    }

    /// `--dense-refine`: the dense optimum from the feature estimate replaces it when confident;
    /// otherwise the features stand and the note says why.
    fn refine_features_densely(
        &self,
        src: &Gray8,
        dst: &Gray8,
        opts: &RegisterOptions,
        reg: &mut Registration,
    ) {
        match self.dense_from_features(src, dst, opts, reg) {
            Ok(_) => reg.path = RegistrationPath::FeaturesDense,
            Err(reason) => append_note(reg, format!("dense refinement not kept: {reason}")),
        }
    }

    /// The dense registration started from the feature estimate alone (no spread of starts), its
    /// report in `reg` either way; on success `reg` takes its homography.
    fn dense_from_features(
        &self,
        src: &Gray8,
        dst: &Gray8,
        opts: &RegisterOptions,
        reg: &mut Registration,
    ) -> std::result::Result<dense::DenseResult, String> {
        let t = Instant::now();
        // One start, the features' estimate; no backward check: the features are the
        // independent method here, and a backward registration from the same single start
        // would add little to them for twice the time of every confirmed pair.
        let dopts = DenseOptions {
            start_spread: 0.0,
            backward: dense::backward::Backward::OFF,
            ..opts.dense.clone()
        };
        let outcome =
            dense::register_dense_on(self.backend(), src, dst, Some(&reg.homography), &dopts);
        reg.timings.dense = ms(t);
        match outcome {
            Ok(r) => {
                reg.dense = Some(dense_report(&DenseStart::Features, true, &r, &dopts));
                reg.homography = r.homography;
                Ok(r)
            }
            Err(f) => {
                if let Some(p) = &f.partial {
                    reg.dense = Some(dense_report(&DenseStart::Features, false, p, &dopts));
                }
                Err(f.reason)
            }
        }
    }

    /// Warps `thermal` into the `rgb` frame with `h` (thermal px -> RGB px) and blends (2.7–2.10).
    pub fn compose(
        &self,
        thermal: &Gray8,
        rgb: &Rgb8,
        h: &Homography,
        opts: &ComposeOptions,
    ) -> Result<(crate::backend::Composite, OverlayReport)> {
        let h_inv = h
            .inverse_f32()
            .ok_or_else(|| Error::Processing("the homography is not invertible".into()))?;
        crate::compose::overlay::weighted(
            self.backend(),
            thermal,
            rgb,
            &h_inv,
            &opts.palette.lut(),
            opts,
        )
    }

    /// The report skeleton for a registration (success or failure).
    pub fn report(
        &self,
        reg: &Registration,
        failed: Option<&str>,
        opts: serde_json::Value,
    ) -> Report {
        Report {
            homography: reg.homography.rows(),
            registration: match failed {
                Some(_) => RegistrationPath::Failed,
                None => reg.path,
            },
            registration_note: failed.map(str::to_string).or_else(|| reg.note.clone()),
            keypoints: SrcDst {
                src: reg.src.keypoints.len(),
                dst: reg.dst.keypoints.len(),
            },
            matches: reg.matches.len(),
            inliers: reg.inlier_count,
            reprojection_error_px: reg.errors.clone(),
            dense: reg.dense.clone(),
            overlay: None,
            backend: report::BackendReport {
                kind: self.backend.kind(),
                adapter: self.backend.adapter(),
            },
            timings_ms: reg.timings.clone(),
            inputs: Default::default(),
            ground_sample_distance_mm: None,
            temperature: None,
            fusion: None,
            span: None,
            isotherm: None,
            legend: None,
            metrics: None,
            options: opts,
        }
    }
}

fn dense_report(
    start: &DenseStart,
    accepted: bool,
    r: &dense::DenseResult,
    o: &DenseOptions,
) -> DenseReport {
    DenseReport {
        start: start.clone(),
        accepted,
        homography: r.homography.rows(),
        similarity: r.similarity,
        initial_similarity: r.initial_similarity,
        confidence: r.confidence,
        threshold: o.min_confidence,
        margin: r.margin,
        margin_threshold: o.min_margin,
        ms: r.ms,
        note: r.note.clone(),
    }
}

struct Estimate {
    h: Homography,
    inliers: Vec<bool>,
    inlier_count: usize,
    errors: ErrorStats,
}

type EstimateError = (String, Vec<bool>, usize);

/// Adds `note` after the registration's note (if any), `; `-separated.
fn append_note(reg: &mut Registration, note: String) {
    reg.note = Some(match reg.note.take() {
        Some(n) => format!("{n}; {note}"),
        None => note,
    });
}

fn estimate(
    ks: &[Keypoint],
    kd: &[Keypoint],
    matches: &[Match],
    src: &Gray8,
    dst: &Gray8,
    opts: &RegisterOptions,
    dst_scale: f64,
) -> std::result::Result<Estimate, EstimateError> {
    if matches.len() < 4 {
        return Err((
            format!(
                "only {} matches between the images (need at least 4)",
                matches.len()
            ),
            vec![false; matches.len()],
            0,
        ));
    }
    let ps: Vec<Point> = matches
        .iter()
        .map(|m| Point::new(ks[m.src].x, ks[m.src].y))
        .collect();
    let pd: Vec<Point> = matches
        .iter()
        .map(|m| Point::new(kd[m.dst].x, kd[m.dst].y))
        .collect();
    // The threshold is set at the working resolution, where key points are located.
    let cfg = RansacConfig {
        threshold_px: opts.ransac_threshold_px * dst_scale,
        ..opts.ransac.clone()
    };
    let Some(r) = geometry::ransac_homography(&ps, &pd, &cfg) else {
        return Err((
            format!("no consistent homography among {} matches", matches.len()),
            vec![false; matches.len()],
            0,
        ));
    };
    let h = geometry::refine_homography(&r.homography, &ps, &pd, &r.inliers);
    // Re-label inliers under the refined H with the same threshold.
    let errs = geometry::homography::reprojection_errors(&h, &ps, &pd);
    let inliers: Vec<bool> = errs.iter().map(|&e| e <= cfg.threshold_px).collect();
    let count = inliers.iter().filter(|&&b| b).count();
    let ratio = count as f64 / matches.len() as f64;
    if count < opts.min_inliers {
        return Err((
            format!(
                "only {count} inliers of {} matches (need {})",
                matches.len(),
                opts.min_inliers
            ),
            inliers,
            count,
        ));
    }
    if ratio < opts.min_inlier_ratio {
        return Err((
            format!("inlier ratio {ratio:.3} below {:.3}", opts.min_inlier_ratio),
            inliers,
            count,
        ));
    }
    if let Err(why) =
        geometry::check_plausible(&h, (src.width, src.height), (dst.width, dst.height))
    {
        return Err((format!("implausible homography: {why}"), inliers, count));
    }
    let mut inl: Vec<f64> = errs
        .iter()
        .zip(&inliers)
        .filter_map(|(&e, &i)| i.then_some(e))
        .collect();
    inl.sort_by(|a, b| a.total_cmp(b));
    let rms = (inl.iter().map(|e| e * e).sum::<f64>() / inl.len().max(1) as f64).sqrt();
    let median = if inl.is_empty() {
        0.0
    } else {
        inl[inl.len() / 2]
    };
    Ok(Estimate {
        h,
        inliers,
        inlier_count: count,
        errors: ErrorStats { rms, median },
    })
}

/// The backend factory: resolves the user's choice (and `IRFUSE_BACKEND` when the choice is `auto`).
pub fn select_backend(choice: BackendChoice) -> Result<Box<dyn Backend>> {
    let choice = match (choice, std::env::var("IRFUSE_BACKEND")) {
        (BackendChoice::Auto, Ok(v)) if !v.is_empty() => {
            v.parse().map_err(crate::Error::InvalidInput)?
        }
        (c, _) => c,
    };
    match choice {
        BackendChoice::Cpu => Ok(Box::new(backend::CpuBackend)),
        // `auto` takes a hardware GPU only: on a machine with just a software rasteriser
        // (llvmpipe) the CPU reference is faster, and it gives the same results.
        #[cfg(not(feature = "gpu"))]
        BackendChoice::Auto => Ok(Box::new(backend::CpuBackend)),
        #[cfg(not(feature = "gpu"))]
        BackendChoice::Gpu => Err(crate::Error::GpuUnavailable(
            "this build has no GPU backend (cargo feature \"gpu\")".into(),
        )),
        #[cfg(feature = "gpu")]
        BackendChoice::Auto => {
            match crate::gpu::GpuBackend::new(crate::gpu::context::AdapterPolicy::HardwareOnly) {
                Ok(g) => Ok(Box::new(g)),
                Err(_) => Ok(Box::new(backend::CpuBackend)),
            }
        }
        #[cfg(feature = "gpu")]
        BackendChoice::Gpu => Ok(Box::new(crate::gpu::GpuBackend::any()?)),
    }
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}
