//! The distance to the scene and the ground sample distance (GSD): millimetres of the blade per
//! thermal and per RGB pixel, GSD = D / f_px with D the distance and f_px the focal length in
//! pixels. f_px comes from, in this order:
//!
//! 1. the rig calibration (`--calib`: fx of each camera, scaled to the frame's width when the
//!    calibration images had another size);
//! 2. EXIF FocalLength and FocalPlaneXResolution (f / pixel pitch);
//! 3. for a DJI thermal camera, its published pixel pitch ([`DJI_THERMAL`]) with the file's
//!    EXIF FocalLength (or the published one);
//! 4. EXIF FocalLengthIn35mmFormat: f_px = f35 · diag_px / 43.27 mm (the 35 mm frame's
//!    diagonal), which needs no pixel pitch; f35 is a whole number of mm, so this is good to
//!    about 1–3% (2.4% below the table on the H20T sample).
//!
//! The distance is `--distance D`, else the frame's laser rangefinder (`LRFTargetDistance`),
//! else `--object-distance`.

use crate::io::metadata::Metadata;
use serde::{Deserialize, Serialize};
use std::str::FromStr;

/// `--distance`: metres, or `auto` (each frame's laser rangefinder distance).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SceneDistance {
    Metres(f64),
    Auto,
}

impl FromStr for SceneDistance {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        if s.eq_ignore_ascii_case("auto") {
            return Ok(SceneDistance::Auto);
        }
        match s.parse::<f64>() {
            Ok(d) if d.is_finite() && d > 0.0 => Ok(SceneDistance::Metres(d)),
            _ => Err(format!(
                "`{s}`: expected a positive number of metres or `auto` (the frame's laser \
                 rangefinder distance)"
            )),
        }
    }
}

/// A DJI thermal camera: native frame width and height, focal length, pixel pitch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DjiThermalCamera {
    /// EXIF Model values the camera writes.
    pub models: &'static [&'static str],
    pub width: usize,
    pub height: usize,
    pub focal_mm: f64,
    pub pitch_um: f64,
    /// Where the numbers come from.
    pub source: &'static str,
}

/// DJI's thermal cameras with their published focal length and pixel pitch. The focal lengths
/// are also what the sample files' EXIF FocalLength says, and each pitch agrees with the
/// sample's FocalLengthIn35mmFormat (40, 58, 40 and 52 mm) to within 3%.
pub const DJI_THERMAL: &[DjiThermalCamera] = &[
    DjiThermalCamera {
        models: &["ZH20T", "H20T"],
        width: 640,
        height: 512,
        focal_mm: 13.5,
        pitch_um: 12.0,
        source: "DJI Zenmuse H20 series specs (enterprise.dji.com/zenmuse-h20-series/specs): \
                 640×512, 12 µm, 13.5 mm",
    },
    DjiThermalCamera {
        models: &["M30T"],
        width: 640,
        height: 512,
        focal_mm: 9.1,
        pitch_um: 12.0,
        source: "DJI Matrice 30 series specs (enterprise.dji.com/matrice-30/specs): 640×512, \
                 12 µm, 9.1 mm",
    },
    DjiThermalCamera {
        models: &["M3T"],
        width: 640,
        height: 512,
        focal_mm: 9.1,
        pitch_um: 12.0,
        source: "DJI Mavic 3 Enterprise specs (enterprise.dji.com/mavic-3-enterprise/specs): \
                 640×512, 12 µm, 40 mm equivalent; 9.1 mm from the sample's EXIF",
    },
    DjiThermalCamera {
        models: &["H30T"],
        width: 1280,
        height: 1024,
        focal_mm: 24.0,
        pitch_um: 12.0,
        source: "DJI Zenmuse H30 series specs (enterprise.dji.com/zenmuse-h30-series/specs): \
                 1280×1024, 12 µm, 24 mm",
    },
];

pub fn dji_thermal_camera(model: &str) -> Option<&'static DjiThermalCamera> {
    let m = model.trim();
    DJI_THERMAL
        .iter()
        .find(|c| c.models.iter().any(|n| n.eq_ignore_ascii_case(m)))
}

/// The focal length in pixels of a frame `width`×`height` from its metadata, and where it
/// came from (steps 2–4 of the module notes).
pub fn focal_px_from_metadata(
    m: &Metadata,
    width: usize,
    height: usize,
    thermal: bool,
) -> Option<(f64, String)> {
    if let (Some(f), Some(p)) = (m.focal_length_mm, m.pixel_pitch_um) {
        return Some((
            f * 1000.0 / p,
            "EXIF FocalLength / FocalPlaneXResolution".into(),
        ));
    }
    // A known DJI thermal camera before the 35 mm equivalent: its pitch is exact, the
    // equivalent focal length a rounded whole number.
    if let Some(cam) = m
        .model
        .as_deref()
        .and_then(dji_thermal_camera)
        .filter(|_| thermal)
    {
        let f = m.focal_length_mm.unwrap_or(cam.focal_mm);
        // A frame stored at another size than the sensor's (e.g. upsampled) scales the pitch.
        let pitch = cam.pitch_um * cam.width as f64 / width.max(1) as f64;
        return Some((f * 1000.0 / pitch, cam.source.to_string()));
    }
    let f35 = m.focal_length_35mm?;
    let diag = ((width * width + height * height) as f64).sqrt();
    Some((
        f35 * diag / 43.266_615,
        "EXIF FocalLengthIn35mmFormat and the frame's diagonal".into(),
    ))
}

/// `ground_sample_distance_mm` of the report.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct GroundSample {
    /// mm of the scene per thermal pixel.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub thermal: Option<f64>,
    /// mm of the scene per RGB pixel.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub rgb: Option<f64>,
    pub distance_m: f64,
    /// Where `distance_m` comes from: "distance" (the scene distance given, the CLI's
    /// `--distance`), "rangefinder" (the frame's laser rangefinder) or "object_distance" (the
    /// object distance of the temperatures, `ThermalOptions::measurement`; the CLI's
    /// `--object-distance`).
    pub distance_source: String,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub thermal_focal_source: Option<String>,
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub rgb_focal_source: Option<String>,
}

/// GSD = D / f_px for each camera whose f_px is known; None when the distance is unknown or
/// neither focal length is.
pub fn ground_sample(
    distance: Option<(f64, &str)>,
    thermal_px: Option<(f64, String)>,
    rgb_px: Option<(f64, String)>,
) -> Option<GroundSample> {
    let (d, src) = distance.filter(|(d, _)| d.is_finite() && *d > 0.0)?;
    if thermal_px.is_none() && rgb_px.is_none() {
        return None;
    }
    let gsd = |f: &Option<(f64, String)>| {
        f.as_ref()
            .filter(|(f, _)| f.is_finite() && *f > 0.0)
            .map(|(f, _)| d * 1000.0 / f)
    };
    Some(GroundSample {
        thermal: gsd(&thermal_px),
        rgb: gsd(&rgb_px),
        distance_m: d,
        distance_source: src.to_string(),
        thermal_focal_source: thermal_px.map(|x| x.1),
        rgb_focal_source: rgb_px.map(|x| x.1),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn distances_parse() {
        assert_eq!("auto".parse(), Ok(SceneDistance::Auto));
        assert_eq!("12.5".parse(), Ok(SceneDistance::Metres(12.5)));
        assert!("0".parse::<SceneDistance>().is_err());
        assert!("-3".parse::<SceneDistance>().is_err());
        assert!("far".parse::<SceneDistance>().unwrap_err().contains("auto"));
    }

    #[test]
    fn gsd_from_each_source() {
        // H20T at 20 m: 20 000 mm · 12 µm / 13.5 mm = 17.78 mm per pixel.
        let m = Metadata {
            model: Some("ZH20T".into()),
            ..Default::default()
        };
        let th = focal_px_from_metadata(&m, 640, 512, true).unwrap();
        assert!((th.0 - 1125.0).abs() < 1e-9, "{th:?}");
        let g = ground_sample(Some((20.0, "rangefinder")), Some(th), None).unwrap();
        assert!((g.thermal.unwrap() - 17.777_777).abs() < 1e-4);
        assert!(g.rgb.is_none());
        // EXIF focal-plane resolution: 8.8 mm over 2.4 µm pixels = 3666.7 px.
        let rgb = Metadata {
            focal_length_mm: Some(8.8),
            pixel_pitch_um: Some(2.4),
            ..Default::default()
        };
        let f = focal_px_from_metadata(&rgb, 5472, 3648, false).unwrap();
        assert!((f.0 - 3_666.666_666).abs() < 1e-3);
        // 35 mm equivalent: a 4000×3000 frame at 24 mm equivalent.
        let e35 = Metadata {
            focal_length_35mm: Some(24.0),
            ..Default::default()
        };
        let f = focal_px_from_metadata(&e35, 4000, 3000, false).unwrap();
        assert!((f.0 - 24.0 * 5000.0 / 43.266_615).abs() < 1e-6);
        // An unknown RGB camera gets no table entry; no distance, no GSD.
        assert!(focal_px_from_metadata(&Metadata::default(), 100, 100, false).is_none());
        assert!(ground_sample(None, Some((1000.0, "x".into())), None).is_none());
        // The upsampled H30T-like case: a 640-px sensor stored at 1280 halves the pitch.
        let m = Metadata {
            model: Some("M30T".into()),
            ..Default::default()
        };
        let f = focal_px_from_metadata(&m, 1280, 1024, true).unwrap();
        assert!((f.0 - 9.1 * 1000.0 / 6.0).abs() < 1e-9);
    }
}
