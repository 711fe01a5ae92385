use clap::{Args, Parser, Subcommand, ValueEnum};
use irfuse::compose::{Color, FusionMode, GammaMode, Isotherm, Palette, Span};
use irfuse::cpu::fast::CircleRule;
use irfuse::BackendChoice;
use std::path::PathBuf;

#[derive(Parser, Debug)]
#[command(
    name = "irfuse",
    version,
    about = "Register and fuse thermal (LWIR) and RGB frames for wind-turbine-blade inspection"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Register a thermal frame onto an RGB frame and write the composite R = α·I_w + β·I_2 + γ.
    Fuse(Box<FuseArgs>),
    /// Estimate the homography mapping SRC pixels to DST pixels (any two images).
    Register(RegisterArgs),
    /// Run `fuse` on the bundled sample pairs into out/demo/.
    Demo(DemoArgs),
    /// Score registration on a set of pairs with known homographies (TRUTH.json).
    EvalRegister(EvalArgs),
    /// Calibrate one camera or the thermal–RGB rig from chessboard views (METHOD Block 1).
    Calibrate(crate::cli::calibrate::CalibrateArgs),
    /// Export the temperature map of a radiometric file (°C) as TIFF or CSV.
    Temps(crate::cli::radiometry::TempsArgs),
    /// Score a fused image against its thermal and RGB sources (EN, SD, SF, MI, SCD, Qabf, SSIM).
    Metrics(crate::cli::radiometry::MetricsArgs),
    /// Time the pipeline per stage over N frame pairs on one or more backends.
    Bench(BenchArgs),
    /// Write synthetic pairs (real photos moved by random homographies) and their TRUTH.json.
    SynthPairs(SynthArgs),
    /// Fuse a whole flight: synchronise two streams (folders or videos), fuse every pair into a
    /// run database, composites, an HTML report and optionally a video; resumable.
    #[cfg(feature = "batch")]
    Batch(Box<BatchArgs>),
    /// Inspect or merge run databases.
    #[cfg(feature = "batch")]
    #[command(subcommand)]
    Db(DbCommand),
    /// Carry labels (YOLO boxes or polygons, COCO JSON) from one frame of a fused pair to the
    /// other, with per-box temperatures (docs/DETECTION.md).
    Boxes(super::boxes::BoxesArgs),
    /// List hot spots (absolute or relative to their surroundings) of a fused pair or a batch
    /// run, with boxes in both frames, temperatures and GPS: CSV, JSON, GeoJSON.
    Hotspots(super::hotspots::HotspotsArgs),
    /// Write a YOLO dataset (images/, labels/, data.yaml) from a batch run, split by segment.
    #[cfg(feature = "batch")]
    Dataset(super::dataset::DatasetArgs),
    /// Print a file's drone and camera metadata (GPS, gimbal, rangefinder, capture time, camera)
    /// from its EXIF and XMP as JSON.
    Info { file: PathBuf },
}

#[derive(Args, Debug, Clone)]
pub struct MethodArgs {
    /// Circle test rule: count7 (the paper: at least 7 of 16 differ by more than τ) or fast9
    /// (9 contiguous); countN / fastN for other N.
    #[arg(long, default_value = "count7", value_parser = parse_rule)]
    pub rule: CircleRule,
    /// Threshold τ of the circle test, in gray levels.
    #[arg(long, default_value_t = 12)]
    pub threshold: u8,
    /// Key points kept per image (K).
    #[arg(long, default_value_t = 1000)]
    pub keypoints: usize,
    /// Pyramid levels.
    #[arg(long, default_value_t = 8)]
    pub levels: usize,
    /// Pyramid scale factor between levels.
    #[arg(long, default_value_t = 1.2)]
    pub scale_factor: f64,
    /// Working resolution: each image's longer side is first reduced to at most this.
    #[arg(long, default_value_t = 1024)]
    pub max_side: usize,
    /// Ratio test on Hamming distances (best < ratio · second best).
    #[arg(long, default_value_t = 0.85)]
    pub ratio: f32,
    /// Disable the mutual nearest-neighbour check.
    #[arg(long)]
    pub no_mutual: bool,
    /// Largest accepted Hamming distance (of 256 bits).
    #[arg(long, default_value_t = 80)]
    pub max_distance: u32,
    /// RANSAC inlier threshold in working-resolution pixels.
    #[arg(long, default_value_t = 2.5)]
    pub ransac_threshold: f64,
    /// Fewest inliers accepted as a registration.
    #[arg(long, default_value_t = 15)]
    pub min_inliers: usize,
    /// Seed of the RANSAC sampler.
    #[arg(long, default_value_t = 0x1f05e)]
    pub seed: u64,
    /// A prior homography (JSON with a "homography" 3×3 field, thermal px -> RGB px).
    #[arg(long)]
    pub prior: Option<PathBuf>,
    /// Rig calibration (rig.json from `irfuse calibrate`): with --distance, gives the prior
    /// H(d) = K_rgb (R + t nᵀ/d) K_th⁻¹ for a scene plane d metres from the thermal camera, and
    /// the thermal frame is undistorted first.
    #[arg(long, requires = "distance")]
    pub calib: Option<PathBuf>,
    /// Distance in metres from the thermal camera to the scene plane (the blade), with --calib;
    /// `auto`: each frame's laser rangefinder distance (DJI XMP LRFTargetDistance), which is
    /// then also the object distance of the temperatures unless --object-distance is given.
    #[arg(long, requires = "calib", value_parser = parse_distance)]
    pub distance: Option<irfuse::calib::ground_sample::SceneDistance>,
    /// What to do when features fail: `none` (exit 1) or `prior` (use the prior and say so).
    /// Default: `prior` whenever a prior exists (--prior, --calib, or a FLIR camera alignment).
    #[arg(long, value_enum)]
    pub fallback: Option<Fallback>,
    /// Registration paths: `auto` (features; when they fail, the dense cross-modal registration
    /// from the prior, the scale hint, or a global search), `features` (the paper's pipeline
    /// only) or `dense` (the dense registration only). See docs/CROSSMODAL.md.
    #[arg(long, default_value = "auto")]
    pub register: irfuse::pipeline::RegisterMethod,
    /// What the feature path works on: `gray` (the paper's pipeline) or `structure` (gradient
    /// magnitudes: contrast-sign invariant, for pairs whose edges flip between the modalities).
    #[arg(long, default_value = "gray")]
    pub features_on: irfuse::pipeline::FeatureInput,
    /// Known scale ratio, RGB px per thermal px (from the focal lengths and pixel pitches): the
    /// dense registration starts from the centred scaling by it instead of a global search.
    #[arg(long)]
    pub scale_hint: Option<f64>,
    /// Confidence below which a dense registration is a failure (docs/CROSSMODAL.md).
    #[arg(long, default_value_t = irfuse::register::dense::confidence::DEFAULT_MIN_CONFIDENCE)]
    pub min_confidence: f64,
    /// Margin over the best moved alignment below which it is a failure too (docs/CROSSMODAL.md).
    #[arg(long, default_value_t = irfuse::register::dense::confidence::DEFAULT_MIN_MARGIN)]
    pub min_margin: f64,
    /// A thermal frame smaller than the dense finest level (256 px long side) must reach a
    /// confidence higher by this much per unit of 256 / side − 1, or a margin 256 / side times
    /// --min-margin (0 = off, the default; 5/3 makes a 160×120 frame need a confidence of 6 or a
    /// margin of 0.24: measured, not kept, docs/CROSSMODAL.md "Small frames").
    #[arg(long, default_value_t = irfuse::register::dense::confidence::DEFAULT_SMALL_FRAME_CONFIDENCE)]
    pub small_frame_confidence: f64,
    /// A dense claim on a thermal frame larger than the finest level (256 px long side) is
    /// refined further at doubling sides up to the frame's own, capped at this (0 = off); every
    /// gate stays at the finest level (docs/CROSSMODAL.md, "Polish at the frame's resolution").
    #[arg(long, default_value_t = irfuse::register::dense::DenseOptions::default().polish_side)]
    pub dense_polish_side: usize,
    /// Motion model of the dense registration at the finest level: `homography` (8 parameters),
    /// `affine` (6; for a scene with one object and little around it, where perspective is not
    /// pinned down) or `similarity` (4).
    #[arg(long, default_value = "homography")]
    pub dense_model: irfuse::register::dense::Motion,
    /// Motion model at the coarse pyramid levels, --dense-model at the finest: the default
    /// `similarity` refines 4 parameters where the levels have few pixels (docs/CROSSMODAL.md);
    /// `homography` refines all 8 at every level (the behaviour before 2026-12-22).
    #[arg(long, default_value = "similarity")]
    pub dense_coarse_model: irfuse::register::dense::Motion,
    /// Plausibility of a dense result for a rigid rig: largest relative scale change from the
    /// scale hint or the prior (docs/CROSSMODAL.md, "Never lie").
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_BOUNDS.scale)]
    pub max_scale_change: f64,
    /// ... largest anisotropy (ratio of the map's two axis scales, minus 1).
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_BOUNDS.anisotropy)]
    pub max_anisotropy: f64,
    /// ... largest variation of the local scale over the frame (perspective).
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_BOUNDS.perspective)]
    pub max_perspective: f64,
    /// ... largest move from the prior (mean corner distance, share of the footprint).
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_BOUNDS.prior_move)]
    pub max_prior_move: f64,
    /// ... without a prior, largest move of the frame centre from the scale hint's centred start
    /// (share of the footprint; 1 or more turns it off for a rig whose frames are not centred).
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_BOUNDS.hint_move)]
    pub max_hint_move: f64,
    /// Coarse starts that must reach the dense optimum (0 = off).
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_MIN_AGREE)]
    pub min_agree: usize,
    /// z-score the second criterion (NMI of gradient magnitudes) must reach at the optimum (0 = off).
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_MIN_NMI_Z, allow_hyphen_values = true)]
    pub min_nmi_z: f64,
    /// ... the same after a global search (no scale hint, no prior; 0 = off).
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_MIN_NMI_Z_SEARCH, allow_hyphen_values = true)]
    pub min_nmi_z_search: f64,
    /// Local contrast normalisation of the dense fields: Gaussian σ of the neighbourhood whose
    /// RMS gradient sets each pixel's ε, in level px (0 = one ε for the frame; docs/CROSSMODAL.md).
    #[arg(long, default_value_t = irfuse::register::dense::DenseOptions::default().local_norm.sigma)]
    pub local_norm_sigma: f32,
    /// ... floor of that local RMS gradient, as a share of the frame's.
    #[arg(long, default_value_t = irfuse::register::dense::DenseOptions::default().local_norm.floor)]
    pub local_norm_floor: f32,
    /// Dense refinements stay inside the plausibility bounds instead of only being judged by
    /// them at the end (docs/CROSSMODAL.md, "Never lie").
    #[arg(long, default_value_t = irfuse::register::dense::DenseOptions::default().bounded, action = clap::ArgAction::Set)]
    pub bounded_refine: bool,
    /// The second criterion's own peak near the dense optimum must lie within this many
    /// finest-level thermal px of it (0 = off; docs/CROSSMODAL.md, "Never lie").
    #[arg(long, default_value_t = irfuse::register::dense::plausible::DEFAULT_MAX_NMI_PEAK_LEVEL_PX)]
    pub max_nmi_peak_level_px: f64,
    /// The backward registration (visible onto thermal) as a check: a dense claim is refused
    /// when the backward one claims a map more than this many thermal px from it (0 = off;
    /// docs/CROSSMODAL.md, "Forward and backward").
    #[arg(long, default_value_t = irfuse::register::dense::backward::Backward::DEFAULT.guard_px)]
    pub backward_guard_px: f64,
    /// ... and a dense optimum refused only for not standing out enough is claimed when the
    /// backward optimum lies within this many thermal px of it (0 = off) ...
    #[arg(long, default_value_t = irfuse::register::dense::backward::Backward::DEFAULT.backing_px)]
    pub backward_backing_px: f64,
    /// ... if its confidence reaches this ...
    #[arg(long, default_value_t = irfuse::register::dense::backward::Backward::DEFAULT.backing_min_confidence)]
    pub backward_backing_confidence: f64,
    /// ... and its margin this.
    #[arg(long, default_value_t = irfuse::register::dense::backward::Backward::DEFAULT.backing_min_margin)]
    pub backward_backing_margin: f64,
    /// After a feature success, refine the homography densely (kept only when confident).
    #[arg(long)]
    pub dense_refine: bool,
}

#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum Fallback {
    None,
    Prior,
}

#[derive(Args, Debug, Clone)]
pub struct ComposeArgs {
    /// Fixed weight α of the warped thermal image (β = 1 − α); default: equal contributed
    /// variance. Weighted mode only.
    #[arg(long)]
    pub alpha: Option<f64>,
    /// Offset γ: `balanced` (both images balanced to the common mean), `paper` (formula 16 as
    /// printed, saturates), or a number (plain weighted sum plus that offset). Weighted mode only.
    #[arg(long, default_value = "balanced", value_parser = parse_gamma)]
    pub gamma: GammaMode,
    /// Thermal palette: iron, white-hot, black-hot, rainbow, gray, arctic, lava.
    #[arg(long, default_value = "iron", value_parser = parse_palette)]
    pub palette: Palette,
    /// Fusion mode: `weighted` (the paper's overlay), `edges` (RGB detail added onto the
    /// colourised thermal image, MSX-like) or `saliency` (per-pixel weights from local contrast).
    #[arg(long, default_value = "weighted", value_parser = parse_mode)]
    pub mode: FusionMode,
    /// Gain of the RGB detail in `--mode edges` (0..=16; 0 = plain colourised thermal).
    #[arg(long)]
    pub edge_strength: Option<f64>,
    /// Palette span: `auto` (= p1:99), `pLO:HI` (percentiles of the frame) or `MIN:MAX` fixed, in
    /// °C for radiometric files (raw counts or gray levels for frames without temperatures).
    /// A fixed span gives every frame of a flight the same colours for the same temperature.
    #[arg(long, default_value = "auto", value_parser = parse_span, allow_hyphen_values = true)]
    pub span: Span,
    /// Highlight pixels in a temperature range: `45` or `above:45` (≥ 45 °C), `below:5`
    /// (≤ 5 °C) or `40:60` (between, inclusive). Units as for --span.
    #[arg(long, value_parser = parse_isotherm, allow_hyphen_values = true)]
    pub isotherm: Option<Isotherm>,
    /// Colour of the isotherm: #RRGGBB or green, cyan, magenta, red, blue, yellow, white, black.
    #[arg(long, default_value = "#00ff00", value_parser = parse_color)]
    pub isotherm_color: Color,
    /// Draw a colour-bar legend (the span's scale with tick labels) on the composite.
    #[arg(long)]
    pub legend: bool,
    /// Leave the fusion metrics (EN, SD, SF, MI, SCD, Qabf, SSIM) out of the report.
    #[arg(long)]
    pub no_metrics: bool,
    /// Compute the report's metrics with the longer side reduced to at most this by 2×2 box
    /// halvings (0 = full resolution, as `irfuse metrics` scores a file). Default: 1024 for
    /// `fuse`, 512 for `batch` (a flight's throughput; the metrics cost more than the fusion).
    #[arg(long)]
    pub metrics_max_side: Option<usize>,
}

/// How thermal files are read: DJI's Thermal SDK and measurement parameters (`fuse`, `batch`).
#[derive(Args, Debug, Clone, Default)]
pub struct ThermalArgs {
    /// Folder of DJI's Thermal SDK libraries (libdirp and its libv_* companions): DJI R-JPEGs
    /// then give °C (spans, isotherms, the report's temperatures); default: IRFUSE_DJI_SDK.
    /// Without one, DJI frames are fused on their raw counts.
    #[arg(long, value_name = "DIR")]
    pub dji_sdk: Option<PathBuf>,
    /// Emissivity for the temperatures instead of the file's (DJI: 0.1..1).
    #[arg(long)]
    pub emissivity: Option<f64>,
    /// Object distance in metres for the temperatures instead of the file's (DJI: 1..25).
    #[arg(long)]
    pub object_distance: Option<f64>,
    /// Relative humidity as a fraction instead of the file's (DJI: 0.2..1).
    #[arg(long)]
    pub humidity: Option<f64>,
    /// Reflected apparent temperature in °C instead of the file's.
    #[arg(long, allow_negative_numbers = true)]
    pub reflected_temp: Option<f64>,
}

#[derive(Args, Debug)]
pub struct FuseArgs {
    /// The RGB (visible) frame: the composite is in its geometry. Optional when THERMAL is a FLIR
    /// file with an embedded visible photo: that photo is used, with the camera's alignment as
    /// the prior.
    #[arg(long)]
    pub rgb: Option<PathBuf>,
    /// The thermal frame: FLIR radiometric JPEG/FFF, DJI R-JPEG, 8- or 16-bit PNG/TIFF, or JPEG.
    #[arg(long)]
    pub thermal: PathBuf,
    /// Output composite (.png, .jpg or .tif).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Write the report JSON here.
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// Draw both frames with key points and matches here.
    #[arg(long)]
    pub matches: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    #[command(flatten)]
    pub method: MethodArgs,
    #[command(flatten)]
    pub compose: ComposeArgs,
    #[command(flatten)]
    pub thermal_args: ThermalArgs,
}

#[derive(Args, Debug)]
pub struct RegisterArgs {
    pub src: PathBuf,
    pub dst: PathBuf,
    /// Write the report JSON here.
    #[arg(long)]
    pub report: PathBuf,
    /// Draw both images with key points and matches here.
    #[arg(long)]
    pub matches: Option<PathBuf>,
    /// Also write SRC warped into DST's frame here.
    #[arg(long)]
    pub warped: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    #[command(flatten)]
    pub method: MethodArgs,
}

#[derive(Args, Debug)]
pub struct DemoArgs {
    /// Where to write the results.
    #[arg(long, default_value = "out/demo")]
    pub out: PathBuf,
    /// Folder of sample pairs (one sub-folder per pair with thermal.*, rgb.*, optional prior.json).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/pairs"))]
    pub assets: PathBuf,
    /// Folder of cross-modal pairs (thermal.*, rgb.*, pair.json with the cameras' scale ratio,
    /// truth.json with the true homography, which is only compared with, never used).
    #[arg(long, default_value = concat!(env!("CARGO_MANIFEST_DIR"), "/assets/crossmodal"))]
    pub crossmodal: PathBuf,
    /// Skip the cross-modal pairs.
    #[arg(long)]
    pub no_crossmodal: bool,
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
}

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// TRUTH.json listing pairs (paths relative to it) and their true homographies.
    pub truth: PathBuf,
    /// Measure errors in destination (`dst`) or source (`src`) pixels.
    #[arg(long, value_enum, default_value_t = irfuse::eval::ErrorUnit::Dst)]
    pub unit: irfuse::eval::ErrorUnit,
    /// A reported success with an error above this is a false success.
    #[arg(long, default_value_t = 6.0)]
    pub false_success_px: f64,
    /// Write the full per-pair results here as JSON.
    #[arg(long)]
    pub json: Option<PathBuf>,
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Start modes to run, comma-separated (`hint`: the pair's scale hint; `prior`: its prior
    /// off by a few percent, no fallback; `search`: nothing): prints a table per mode, part and
    /// subset (docs/CROSSMODAL.md). Without it, one summary as before.
    #[arg(long)]
    pub modes: Option<String>,
    #[command(flatten)]
    pub method: MethodArgs,
}

#[derive(Args, Debug)]
pub struct SynthArgs {
    /// Source photos.
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// Output folder (pairs and TRUTH.json).
    #[arg(long)]
    pub out: PathBuf,
    /// Number of pairs (source photos are reused in turn).
    #[arg(long, default_value_t = 20)]
    pub count: usize,
    #[arg(long, default_value_t = 2024)]
    pub seed: u64,
    /// Corner displacement, as a fraction of the image size.
    #[arg(long, default_value_t = 0.2)]
    pub corner_jitter: f64,
    /// Largest rotation in degrees.
    #[arg(long, default_value_t = 20.0)]
    pub rotation: f64,
}

fn parse_distance(s: &str) -> Result<irfuse::calib::ground_sample::SceneDistance, String> {
    s.parse()
}

fn parse_rule(s: &str) -> Result<CircleRule, String> {
    s.parse()
}

fn parse_gamma(s: &str) -> Result<GammaMode, String> {
    s.parse::<GammaMode>().map_err(|e| e.to_string())
}

fn parse_palette(s: &str) -> Result<Palette, String> {
    s.parse::<Palette>().map_err(|e| e.to_string())
}

fn parse_mode(s: &str) -> Result<FusionMode, String> {
    s.parse::<FusionMode>().map_err(|e| e.to_string())
}

fn parse_span(s: &str) -> Result<Span, String> {
    s.parse::<Span>().map_err(|e| e.to_string())
}

fn parse_isotherm(s: &str) -> Result<Isotherm, String> {
    s.parse::<Isotherm>().map_err(|e| e.to_string())
}

fn parse_color(s: &str) -> Result<Color, String> {
    s.parse::<Color>().map_err(|e| e.to_string())
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Backends to compare (repeat the flag); default: cpu, plus gpu when one is available.
    #[arg(long, value_enum)]
    pub backend: Vec<BackendChoice>,
    /// Frame sizes THERMALxH:RGBxH of generated pairs (from the bundled photos).
    #[arg(long, default_value = "640x512:1920x1080")]
    pub size: String,
    /// Number of distinct pairs.
    #[arg(long, default_value_t = 4)]
    pub pairs: usize,
    /// Timed runs per pair (after one warm-up run).
    #[arg(long, default_value_t = 5)]
    pub repeats: usize,
    /// Write the results as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Also write the generated pairs here (NNN_thermal.png, NNN_rgb.png), e.g. for the OpenCV
    /// comparison script.
    #[arg(long)]
    pub dump: Option<PathBuf>,
    #[command(flatten)]
    pub method: MethodArgs,
}

#[cfg(feature = "batch")]
#[derive(Args, Debug)]
pub struct BatchArgs {
    /// Thermal stream: a folder of frames or a video file.
    #[arg(long)]
    pub thermal: PathBuf,
    /// RGB stream: a folder of frames or a video file.
    #[arg(long)]
    pub rgb: PathBuf,
    /// Output folder: composites/, thumbs/, report.html, run.sqlite.
    #[arg(long)]
    pub out: PathBuf,
    /// Run database (default: OUT/run.sqlite).
    #[arg(long)]
    pub db: Option<PathBuf>,
    /// Frame times of the thermal stream (CSV `path,timestamp`, seconds).
    #[arg(long)]
    pub thermal_times: Option<PathBuf>,
    /// Frame times of the RGB stream (CSV `path,timestamp`, seconds).
    #[arg(long)]
    pub rgb_times: Option<PathBuf>,
    /// Clock offset added to the thermal times, in milliseconds; default: estimated.
    #[arg(long, allow_negative_numbers = true)]
    pub offset_ms: Option<f64>,
    /// Pairing tolerance in milliseconds; default: half the finer frame interval.
    #[arg(long)]
    pub tolerance_ms: Option<f64>,
    /// Largest clock offset the estimate considers, in seconds.
    #[arg(long, default_value_t = irfuse::flight::sync::DEFAULT_MAX_OFFSET_S)]
    pub max_offset_s: f64,
    #[arg(long, value_enum, default_value_t = BackendChoice::Auto)]
    pub backend: BackendChoice,
    /// Pairs processed in parallel (decode, fuse and encode overlap); default: the CPU count.
    #[arg(long)]
    pub jobs: Option<usize>,
    /// Composite format.
    #[arg(long, value_enum, default_value_t = BatchFormat::Png)]
    pub format: BatchFormat,
    /// Thumbnail width for the HTML report (0: no thumbnails).
    #[arg(long, default_value_t = 320)]
    pub thumb_width: usize,
    /// Do not write report.html.
    #[arg(long)]
    pub no_html: bool,
    /// Also encode the composites, in time order, into this video (FFmpeg).
    #[arg(long)]
    pub video: Option<PathBuf>,
    /// Process the K-th of N contiguous blocks of pairs (0 <= K < N); `auto/N` reads
    /// JOB_COMPLETION_INDEX (Kubernetes) or SLURM_ARRAY_TASK_ID (Slurm).
    #[arg(long)]
    pub shard: Option<irfuse::batch::Shard>,
    /// Flag a pair whose homography moved more than this from the previous pair's (RGB px, mean
    /// corner distance); default: 5% of the RGB diagonal.
    #[arg(long)]
    pub max_jump: Option<f64>,
    /// Do not use the previous pair's homography for failed pairs and jumps.
    #[arg(long)]
    pub no_temporal: bool,
    /// Start over: delete the run database and redo every pair.
    #[arg(long)]
    pub force: bool,
    /// Decode and encode only, no fusion (the baseline for measuring what fusion costs).
    #[arg(long)]
    pub io_only: bool,
    /// Write the run summary as JSON here.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Search every finished pair for hot spots into the database and the HTML report:
    /// `above=C`, `delta=C`, `min-area=N`, `radius=R`, `ring=N`, comma-separated
    /// (docs/DETECTION.md).
    #[arg(long)]
    pub hotspots: Option<irfuse::detect::hotspots::HotspotOptions>,
    /// Combine the flight's confident pairs into one rig model (H, or H(d) with rangefinder
    /// distances), re-register every pair inside a window around it, and use the model for
    /// pairs that find no confident alignment there (registration "rig"). docs/BATCH.md.
    #[arg(long)]
    pub rig_consensus: bool,
    /// Rig model file (implies --rig-consensus): read when it exists (the consensus is then
    /// skipped), else the consensus model is written to it at the end.
    #[arg(long)]
    pub rig: Option<PathBuf>,
    /// Half-width of the window around the rig model, thermal px.
    #[arg(long, default_value_t = irfuse::batch::rig::DEFAULT_WINDOW_PX)]
    pub rig_window: f64,
    /// A confident pair within this many thermal px of the rig model agrees with it.
    #[arg(long, default_value_t = irfuse::register::rig::ConsensusOptions::default().inlier_px)]
    pub rig_inlier: f64,
    /// When too few confident pairs agree: the pooled confidence over the flight's frames a
    /// candidate homography needs to become the model (0: consensus only). docs/BATCH.md.
    #[arg(long, default_value_t = irfuse::batch::rig_flight::FlightOptions::default().min_confidence)]
    pub rig_flight_confidence: f64,
    #[command(flatten)]
    pub method: MethodArgs,
    #[command(flatten)]
    pub compose: ComposeArgs,
    #[command(flatten)]
    pub thermal_args: ThermalArgs,
}

#[cfg(feature = "batch")]
#[derive(Copy, Clone, Debug, PartialEq, Eq, ValueEnum)]
pub enum BatchFormat {
    Png,
    Jpg,
}

#[cfg(feature = "batch")]
#[derive(Subcommand, Debug)]
pub enum DbCommand {
    /// Print what a run database holds.
    Summary {
        db: PathBuf,
        /// Print JSON instead of text.
        #[arg(long)]
        json: bool,
    },
    /// Write report.html (and optionally the video) of a run database, e.g. after `db merge`.
    Report {
        db: PathBuf,
        /// The batch output folder the database's paths are relative to (default: the
        /// database's folder).
        #[arg(long)]
        dir: Option<PathBuf>,
        /// Also encode the finished composites into this video (FFmpeg).
        #[arg(long)]
        video: Option<PathBuf>,
    },
    /// Join the databases of the shards of one flight into OUT (a new file).
    Merge {
        out: PathBuf,
        #[arg(required = true)]
        inputs: Vec<PathBuf>,
    },
}
