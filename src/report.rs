//! The report JSON of DESIGN §3. Field names are a contract: tests and users rely on them.
use serde::{Deserialize, Serialize};

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct Report {
    /// Thermal (SRC) px -> RGB (DST) px, h33 = 1.
    pub homography: [[f64; 3]; 3],
    /// How the homography was obtained ("features", "prior", "features+prior", "dense",
    /// "dense+prior", "features+dense"), or "failed".
    pub registration: RegistrationPath,
    /// Why registration failed or fell back; absent on a clean success.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub registration_note: Option<String>,
    pub keypoints: SrcDst,
    pub matches: usize,
    pub inliers: usize,
    pub reprojection_error_px: ErrorStats,
    /// The dense (cross-modal) registration, when it ran: its similarity and confidence.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub dense: Option<DenseReport>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub overlay: Option<OverlayReport>,
    pub backend: BackendReport,
    pub timings_ms: Timings,
    pub inputs: Inputs,
    /// mm of the scene per thermal and per RGB pixel (`crate::calib::ground_sample`), when the
    /// distance and a focal length are known.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ground_sample_distance_mm: Option<crate::calib::ground_sample::GroundSample>,
    /// Temperatures of the thermal frame, when the input is radiometric.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub temperature: Option<crate::io::thermal::TemperatureSummary>,
    /// The fusion mode and its parameters.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub fusion: Option<crate::compose::render::FusionReport>,
    /// The span the palette was mapped with.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub span: Option<crate::compose::span::ResolvedSpan>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub isotherm: Option<crate::compose::isotherm::IsothermReport>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub legend: Option<crate::compose::legend::LegendReport>,
    /// Fusion-quality metrics of the composite over the valid area.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub metrics: Option<crate::compose::render::MetricsReport>,
    pub options: serde_json::Value,
}

/// What the dense registration measured (`crate::register::dense`), also when it failed.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct DenseReport {
    /// How it was started: "features", "prior (SOURCE)", "scale hint S", "search".
    pub start: DenseStart,
    /// Whether its result was used (confident, not ambiguous).
    pub accepted: bool,
    /// Its optimum, thermal px -> RGB px (when not accepted: for diagnosis only, never used).
    pub homography: [[f64; 3]; 3],
    /// ρ at the optimum and at the start (correlation of orientation fields, −1..1).
    pub similarity: f64,
    pub initial_similarity: f64,
    /// z-score of ρ against moved alignments; compared with `threshold`.
    pub confidence: f64,
    pub threshold: f64,
    /// ρ minus the best moved alignment's ρ; compared with `margin_threshold`.
    #[serde(default)]
    pub margin: f64,
    #[serde(default)]
    pub margin_threshold: f64,
    pub ms: f64,
    pub note: String,
}

crate::named_enum! {
    /// How a registration was obtained (the report's `registration`), or that it failed. A new
    /// path is one line here.
    pub enum RegistrationPath {
        Features = "features",
        Prior = "prior",
        FeaturesAndPrior = "features+prior",
        /// Dense registration from a scale hint or a global search.
        Dense = "dense",
        /// Dense registration started from the prior.
        DenseFromPrior = "dense+prior",
        /// Features, refined densely.
        FeaturesDense = "features+dense",
        /// No trustworthy homography (the report says why).
        Failed = "failed",
    }
}

impl RegistrationPath {
    /// Whether the dense registration gave the homography.
    pub fn is_dense(self) -> bool {
        matches!(
            self,
            RegistrationPath::Dense
                | RegistrationPath::DenseFromPrior
                | RegistrationPath::FeaturesDense
        )
    }
}

/// Where the dense registration started (`dense.start`).
#[derive(Clone, Debug, PartialEq)]
pub enum DenseStart {
    /// The feature estimate (`--dense-refine`): "features".
    Features,
    /// The prior, named by its source: "prior (SOURCE)".
    Prior(String),
    /// The centred scaling by the scale hint: "scale hint S".
    ScaleHint(f64),
    /// A global search: "search".
    Search,
}

impl std::fmt::Display for DenseStart {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            DenseStart::Features => f.write_str("features"),
            DenseStart::Prior(source) => write!(f, "prior ({source})"),
            DenseStart::ScaleHint(s) => write!(f, "scale hint {s}"),
            DenseStart::Search => f.write_str("search"),
        }
    }
}

impl std::str::FromStr for DenseStart {
    type Err = crate::Error;
    fn from_str(s: &str) -> crate::Result<Self> {
        let bad = || crate::Error::InvalidInput(format!("unknown dense start {s:?}"));
        Ok(match s {
            "features" => DenseStart::Features,
            "search" => DenseStart::Search,
            _ => {
                if let Some(v) = s.strip_prefix("scale hint ") {
                    DenseStart::ScaleHint(v.parse().map_err(|_| bad())?)
                } else if let Some(src) =
                    s.strip_prefix("prior (").and_then(|r| r.strip_suffix(')'))
                {
                    DenseStart::Prior(src.to_string())
                } else {
                    return Err(bad());
                }
            }
        })
    }
}

crate::serde_via_str!(DenseStart);

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct SrcDst {
    pub src: usize,
    pub dst: usize,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct ErrorStats {
    pub rms: f64,
    pub median: f64,
}

pub use crate::compose::OverlayReport;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct BackendReport {
    pub kind: crate::backend::BackendKind,
    pub adapter: String,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Timings {
    pub decode: f64,
    pub detect: f64,
    pub describe: f64,
    #[serde(rename = "match")]
    pub matching: f64,
    pub homography: f64,
    /// Dense registration (0 when it did not run).
    #[serde(default)]
    pub dense: f64,
    pub warp_blend: f64,
    /// Fusion metrics of the composite (0 when not computed).
    #[serde(default)]
    pub metrics: f64,
    pub total: f64,
    /// Device time per GPU stage from timestamp queries (GPU backend on adapters that have them).
    #[serde(skip_serializing_if = "std::collections::BTreeMap::is_empty", default)]
    pub gpu: std::collections::BTreeMap<String, f64>,
}

#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct Inputs {
    pub src: String,
    pub dst: String,
    /// Which thermal reader was used (flir, dji, image16, image8); empty for `register`.
    #[serde(skip_serializing_if = "String::is_empty", default)]
    pub src_kind: String,
    #[serde(skip_serializing_if = "Vec::is_empty", default)]
    pub notes: Vec<String>,
    pub src_size: [usize; 2],
    pub dst_size: [usize; 2],
    /// Drone and camera metadata of both frames (EXIF, XMP), when they carry any.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub metadata: Option<InputMetadata>,
}

/// `inputs.metadata`: what each frame's EXIF and XMP say (`crate::io::metadata`).
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct InputMetadata {
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub thermal: Option<crate::io::metadata::Metadata>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub rgb: Option<crate::io::metadata::Metadata>,
}

impl InputMetadata {
    /// None when neither frame has any.
    pub fn of(
        thermal: Option<&crate::io::metadata::Metadata>,
        rgb: Option<&crate::io::metadata::Metadata>,
    ) -> Option<Self> {
        let keep = |m: Option<&crate::io::metadata::Metadata>| {
            m.filter(|m| !m.is_empty() || !m.notes.is_empty()).cloned()
        };
        let v = InputMetadata {
            thermal: keep(thermal),
            rgb: keep(rgb),
        };
        (v.thermal.is_some() || v.rgb.is_some()).then_some(v)
    }
}

impl Report {
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).expect("report serialises") + "\n"
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::compose::render::Warp;
    use crate::compose::{AlphaRule, FusionMode, GammaMode, GammaRule, Palette};

    fn json<T: Serialize>(v: &T) -> String {
        serde_json::to_string(v).unwrap()
    }

    fn back<T: serde::de::DeserializeOwned>(s: &str) -> T {
        serde_json::from_str(s).unwrap()
    }

    /// The names the report has always written, value by value.
    #[test]
    fn report_enums_keep_their_json_names() {
        let paths = [
            (RegistrationPath::Features, "features"),
            (RegistrationPath::Prior, "prior"),
            (RegistrationPath::FeaturesAndPrior, "features+prior"),
            (RegistrationPath::Dense, "dense"),
            (RegistrationPath::DenseFromPrior, "dense+prior"),
            (RegistrationPath::FeaturesDense, "features+dense"),
            (RegistrationPath::Failed, "failed"),
        ];
        assert_eq!(paths.len(), RegistrationPath::ALL.len());
        for (p, name) in paths {
            assert_eq!(json(&p), format!("\"{name}\""));
            assert_eq!(back::<RegistrationPath>(&json(&p)), p);
        }
        assert!(serde_json::from_str::<RegistrationPath>("\"sideways\"").is_err());
        let starts = [
            (DenseStart::Features, "features"),
            (
                DenseStart::Prior("rig at 12 m".into()),
                "prior (rig at 12 m)",
            ),
            (DenseStart::ScaleHint(1.5), "scale hint 1.5"),
            (DenseStart::ScaleHint(0.3333), "scale hint 0.3333"),
            (DenseStart::Search, "search"),
        ];
        for (s, name) in starts {
            assert_eq!(json(&s), format!("\"{name}\""));
            assert_eq!(back::<DenseStart>(&json(&s)), s);
        }
        let gammas = [
            (GammaRule::Mode(GammaMode::Balanced), "balanced"),
            (GammaRule::Mode(GammaMode::Paper), "paper"),
            (GammaRule::Mode(GammaMode::Value(0.0)), "value(0.0)"),
            (GammaRule::Mode(GammaMode::Value(-12.5)), "value(-12.5)"),
            (GammaRule::None, "none"),
        ];
        for (g, name) in gammas {
            // The form the report wrote before: the lowercased Debug form of the mode.
            if let GammaRule::Mode(m) = g {
                assert_eq!(format!("{m:?}").to_lowercase(), name);
            }
            assert_eq!(json(&g), format!("\"{name}\""));
            assert_eq!(back::<GammaRule>(&json(&g)), g);
        }
        for (a, name) in [
            (AlphaRule::Fixed, "fixed"),
            (AlphaRule::EqualVariance, "equal-variance"),
            (AlphaRule::EqualSplit, "equal-split (a source is flat)"),
        ] {
            assert_eq!(json(&a), format!("\"{name}\""));
        }
        assert_eq!(json(&FusionMode::Saliency), "\"saliency\"");
        assert_eq!(json(&Warp::Backend), "\"backend\"");
        assert_eq!(json(&Palette::WhiteHot), "\"white-hot\"");
        assert_eq!(back::<Palette>("\"black-hot\""), Palette::BlackHot);
        assert_eq!(json(&crate::BackendKind::Cpu), "\"cpu\"");
    }
}
