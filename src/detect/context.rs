//! What the detection hand-off needs from a fusion report (or a batch pair's stored report):
//! the homography, both frame sizes, how the homography was obtained, and — when the report has
//! them — the ground sample distance and the frames' GPS positions. Everything beyond
//! `homography`, `registration` and `inputs.{src,dst}_size` is optional and read through
//! `serde_json::Value` lookups, so reports without drone metadata work unchanged.
use crate::geometry::Homography;
pub use crate::io::metadata::Gps;
use crate::report::RegistrationPath;
use crate::{Error, Result};

use std::path::Path;

crate::named_enum! {
    /// Which frame of a pair a label or an image is in.
    pub enum Frame: clap {
        Thermal = "thermal",
        Rgb = "rgb",
    }
}

#[derive(Clone, Debug)]
pub struct PairContext {
    /// Thermal pixel centres -> RGB pixel centres.
    pub h: Homography,
    /// The report's `registration` as written (empty when absent); [`PairContext::path`] reads it.
    pub registration: String,
    pub thermal_size: (usize, usize),
    pub rgb_size: (usize, usize),
    /// RMS reprojection error of the inliers, RGB px (feature paths).
    pub rms_px: Option<f64>,
    /// mm per thermal px and per RGB px.
    pub gsd_mm: (Option<f64>, Option<f64>),
    /// A frame's position (`inputs.metadata.{thermal,rgb}.gps`); only one with both latitude
    /// and longitude.
    pub gps: Option<Gps>,
    pub capture_time: Option<String>,
    /// `inputs.src`: the thermal file as the report names it.
    pub thermal_source: Option<String>,
}

fn num(v: &serde_json::Value, path: &[&str]) -> Option<f64> {
    let mut cur = v;
    for k in path {
        cur = cur.get(k)?;
    }
    cur.as_f64().filter(|x| x.is_finite())
}

fn size(v: &serde_json::Value, key: &str) -> Option<(usize, usize)> {
    let a = v.get("inputs")?.get(key)?.as_array()?;
    let w = a.first()?.as_u64()? as usize;
    let h = a.get(1)?.as_u64()? as usize;
    (w > 0 && h > 0).then_some((w, h))
}

fn gps_of(m: &serde_json::Value) -> Option<Gps> {
    let g = m.get("gps")?;
    Some(Gps {
        latitude: Some(num(g, &["latitude"])?),
        longitude: Some(num(g, &["longitude"])?),
        altitude_m: num(g, &["altitude_m"]),
        relative_altitude_m: num(g, &["relative_altitude_m"]),
    })
}

impl PairContext {
    /// `what` names the report in error messages (a file, or a batch pair).
    pub fn from_value(v: &serde_json::Value, what: &str) -> Result<PairContext> {
        let bad = |m: &str| Error::InvalidInput(format!("{what}: {m}"));
        let rows: [[f64; 3]; 3] = v
            .get("homography")
            .and_then(|h| serde_json::from_value(h.clone()).ok())
            .ok_or_else(|| bad("no 3×3 \"homography\" (not an irfuse report?)"))?;
        let h = Homography::from_rows(&rows);
        if !h.matrix().iter().all(|x| x.is_finite()) || h.matrix().determinant().abs() < 1e-15 {
            return Err(bad("the homography is singular or not finite"));
        }
        let registration = v
            .get("registration")
            .and_then(|r| r.as_str())
            .unwrap_or("")
            .to_string();
        if RegistrationPath::from_name(&registration) == Some(RegistrationPath::Failed) {
            return Err(Error::RegistrationFailed(format!(
                "{what}: the registration failed; its homography is not trustworthy"
            )));
        }
        let thermal_size = size(v, "src_size").ok_or_else(|| bad("no inputs.src_size"))?;
        let rgb_size = size(v, "dst_size").ok_or_else(|| bad("no inputs.dst_size"))?;
        let meta = v.get("inputs").and_then(|i| i.get("metadata"));
        let (mt, mr) = (
            meta.and_then(|m| m.get("thermal")),
            meta.and_then(|m| m.get("rgb")),
        );
        let gps = mt.and_then(gps_of).or_else(|| mr.and_then(gps_of));
        let capture_time = [mt, mr]
            .into_iter()
            .flatten()
            .find_map(|m| m.get("capture_time")?.as_str().map(str::to_string));
        Ok(PairContext {
            h: h / h[(2, 2)],
            registration,
            thermal_size,
            rgb_size,
            rms_px: num(v, &["reprojection_error_px", "rms"]).filter(|r| *r > 0.0),
            gsd_mm: (
                num(v, &["ground_sample_distance_mm", "thermal"]).filter(|g| *g > 0.0),
                num(v, &["ground_sample_distance_mm", "rgb"]).filter(|g| *g > 0.0),
            ),
            gps,
            capture_time,
            thermal_source: v
                .get("inputs")
                .and_then(|i| i.get("src"))
                .and_then(|s| s.as_str())
                .map(str::to_string),
        })
    }

    pub fn load(path: &Path) -> Result<PairContext> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let v: serde_json::Value = serde_json::from_str(&text).map_err(|e| {
            Error::InvalidInput(format!("{}: not a JSON report: {e}", path.display()))
        })?;
        Self::from_value(&v, &path.display().to_string())
    }

    pub fn size(&self, f: Frame) -> (usize, usize) {
        match f {
            Frame::Thermal => self.thermal_size,
            Frame::Rgb => self.rgb_size,
        }
    }

    pub fn gsd(&self, f: Frame) -> Option<f64> {
        match f {
            Frame::Thermal => self.gsd_mm.0,
            Frame::Rgb => self.gsd_mm.1,
        }
    }

    /// The homography from `from`'s pixel centres to `to`'s, with the thermal side moved by
    /// `t` first (the perturbations of the uncertainty test; identity for the nominal mapping).
    pub fn mapping_with(&self, from: Frame, to: Frame, t: &Homography) -> Homography {
        let ht = self.h * t;
        match (from, to) {
            (Frame::Thermal, Frame::Rgb) => ht,
            (Frame::Rgb, Frame::Thermal) => ht.inverse().unwrap_or(Homography::identity()),
            _ => Homography::identity(),
        }
    }

    pub fn mapping(&self, from: Frame, to: Frame) -> Homography {
        self.mapping_with(from, to, &Homography::identity())
    }

    /// RGB px per thermal px at the thermal frame's centre (the local scale of H).
    pub fn scale(&self) -> f64 {
        let (w, h) = self.thermal_size;
        let c = ((w as f64) / 2.0, (h as f64) / 2.0);
        let m = |q| super::poly::map_point(&self.h, q);
        let (o, dx, dy) = (m(c), m((c.0 + 1.0, c.1)), m((c.0, c.1 + 1.0)));
        let det = (dx.0 - o.0) * (dy.1 - o.1) - (dx.1 - o.1) * (dy.0 - o.0);
        det.abs().sqrt().max(1e-9)
    }

    /// How the report's homography was obtained; None when the report does not say (or names a
    /// path this version does not know).
    pub fn path(&self) -> Option<RegistrationPath> {
        RegistrationPath::from_name(&self.registration)
    }

    /// The stated uncertainty of the mapping in thermal px (docs/DETECTION.md): from the
    /// inliers' RMS error on the feature paths (at least 1 px), 3 px on the dense paths (their
    /// documented accuracy bound), `prior_px` when only the prior was used.
    pub fn uncertainty_px(&self, prior_px: f64) -> f64 {
        match self.path() {
            None | Some(RegistrationPath::Prior) => return prior_px,
            Some(p) if p.is_dense() => return DENSE_UNCERTAINTY_PX,
            Some(_) => {}
        }
        match self.rms_px {
            Some(r) => (r / self.scale()).max(1.0),
            None => 1.0,
        }
    }
}

/// The dense path's accuracy bound (README: ≤ 3 thermal px on the verified pairs).
pub const DENSE_UNCERTAINTY_PX: f64 = 3.0;
/// A prior alone (camera alignment, rig at a stated distance, previous pair) corrects no
/// parallax: 10 thermal px unless `--prior-uncertainty-px` says otherwise.
pub const PRIOR_UNCERTAINTY_PX: f64 = 10.0;

/// The temperature map (°C) of a thermal file, in the geometry the report's homography uses
/// (undistorted when the pair was fused with a rig calibration). An error when the file carries
/// no temperatures.
pub fn temperatures(
    path: &Path,
    rig: Option<&crate::calib::Rig>,
) -> Result<crate::image::Plane<f32>> {
    temperatures_with(path, rig, &crate::io::thermal::ThermalOptions::from_env())
}

/// [`temperatures`] read with `opts` (a run's DJI SDK and measurement parameters,
/// [`run_thermal_options`]).
pub fn temperatures_with(
    path: &Path,
    rig: Option<&crate::calib::Rig>,
    opts: &crate::io::thermal::ThermalOptions,
) -> Result<crate::image::Plane<f32>> {
    let t = crate::io::thermal::load_thermal_input_with(path, opts)?;
    let Some(c) = t.celsius else {
        let why = if t.notes.is_empty() {
            format!("a {} frame carries no temperatures", t.kind)
        } else {
            t.notes.join("; ")
        };
        return Err(Error::InvalidInput(format!(
            "{}: no temperatures ({why})",
            path.display()
        )));
    };
    Ok(match rig {
        Some(r) => crate::calib::undistort_thermal_values(r, &c),
        None => c,
    })
}

/// The rig calibration a run or report was fused with (`options.calib`), when there is one.
pub fn calib_of(options: &serde_json::Value) -> Option<std::path::PathBuf> {
    options
        .get("calib")
        .and_then(|c| c.as_str())
        .map(std::path::PathBuf::from)
}

/// How a batch run read a pair's thermal file (`options.fuse.thermal` of the run: the DJI SDK
/// and measurement parameters; with `--distance auto`, the pair's rangefinder distance from its
/// stored report as the object distance), so that its temperatures are the fusion's. Without
/// recorded options (an older run), or where they name no SDK, the environment's
/// (`IRFUSE_DJI_SDK`).
pub fn run_thermal_options(
    options: &serde_json::Value,
    report: &serde_json::Value,
) -> crate::io::thermal::ThermalOptions {
    let mut o = crate::io::thermal::ThermalOptions::from_env();
    if let Some(t) = options.pointer("/fuse/thermal") {
        if let Some(d) = t.get("dji_sdk").and_then(|d| d.as_str()) {
            o.dji_sdk = Some(d.into());
        }
        if let Some(m) = t
            .get("measurement")
            .and_then(|m| serde_json::from_value(m.clone()).ok())
        {
            o.measurement = m;
        }
    }
    if options.get("distance").and_then(|d| d.as_str()) == Some("auto")
        && o.measurement.distance_m.is_none()
    {
        if let Some(d) = num(
            report,
            &["inputs", "metadata", "thermal", "rangefinder", "distance_m"],
        )
        .filter(|d| *d > 0.0)
        {
            o.measurement.distance_m = Some(d);
            o.distance_from_rangefinder = true;
        }
    }
    o
}
