//! One entry point for thermal inputs of every supported kind: FLIR radiometric JPEG / FFF (raw
//! counts, temperatures, embedded visible photo, the camera's own alignment), DJI R-JPEG (raw
//! counts; °C through DJI's Thermal SDK when one is given), 16-bit and 8-bit PNG/TIFF/JPEG frames.
use crate::geometry::Homography;
use crate::image::{Gray8, Plane, Rgb8, ThermalValues};
use crate::io::{dji, dji_sdk, flir, read};
use crate::radiometry::{raw_to_celsius, RadiometricParams};
use crate::{Error, Result};
use std::path::{Path, PathBuf};

#[derive(Clone)]
pub struct ThermalInput {
    /// The frame the engine registers and colours (8-bit, percentile-stretched when 16-bit).
    pub gray: Gray8,
    /// Which reader was used: "flir", "dji", "image16" or "image8".
    pub kind: &'static str,
    /// Temperatures in °C where the file carries what is needed to compute them.
    pub celsius: Option<Plane<f32>>,
    /// What spans and isotherms are stated in: °C when known, else raw counts (16-bit frames),
    /// else gray levels. Same geometry as `gray`.
    pub values: ThermalValues,
    /// The embedded visible photo (FLIR cameras with a visible sensor).
    pub visible: Option<Rgb8>,
    /// The camera's own thermal→visible mapping for [`ThermalInput::visible`]-sized images.
    pub alignment: Option<Homography>,
    /// Why temperatures or the alignment are missing, when they are.
    pub notes: Vec<String>,
}

/// How thermal files are read: where DJI's Thermal SDK is, and measurement parameters that
/// replace a file's own (DJI through the SDK, FLIR in the Planck chain).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ThermalOptions {
    /// The DJI Thermal SDK folder (`--dji-sdk` or `IRFUSE_DJI_SDK`); None: DJI files give raw
    /// counts only.
    pub dji_sdk: Option<PathBuf>,
    /// Emissivity, object distance, humidity (fraction) and reflected temperature to use
    /// instead of the file's.
    pub measurement: dji_sdk::Overrides,
    /// `measurement.distance_m` is the frame's laser rangefinder distance, not the user's: a
    /// DJI SDK that cannot take it keeps the file's own distance, with a note.
    pub distance_from_rangefinder: bool,
}

impl ThermalOptions {
    /// The defaults of the environment: the SDK folder of `IRFUSE_DJI_SDK`, if set.
    pub fn from_env() -> Self {
        ThermalOptions {
            dji_sdk: dji_sdk::resolve_dir(None),
            ..Default::default()
        }
    }
}

fn is_flir(bytes: &[u8]) -> bool {
    bytes.starts_with(b"FFF\0")
        || (bytes.starts_with(&[0xFF, 0xD8]) && flir::extract_fff(bytes).is_ok())
}

/// [`load_thermal_input_with`] with [`ThermalOptions::from_env`].
pub fn load_thermal_input(path: &Path) -> Result<ThermalInput> {
    load_thermal_input_with(path, &ThermalOptions::from_env())
}

/// Reads a thermal file of any supported kind. A DJI R-JPEG gets °C when `opts` names an SDK
/// (an SDK that does not load, or that rejects the file, is an error); without one it gives raw
/// counts and a note.
pub fn load_thermal_input_with(path: &Path, opts: &ThermalOptions) -> Result<ThermalInput> {
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    load_thermal_bytes_with(path, &bytes, opts)
}

/// [`load_thermal_input_with`] of a file already in memory (`path` names it in errors).
pub fn load_thermal_bytes_with(
    path: &Path,
    bytes: &[u8],
    opts: &ThermalOptions,
) -> Result<ThermalInput> {
    let named = |e: Error| match e {
        Error::InvalidInput(m) => Error::InvalidInput(format!("{}: {m}", path.display())),
        other => other,
    };
    if is_flir(bytes) {
        let (f, frames) = flir::parse_flir_frame(bytes, 0).map_err(named)?;
        let (gray, _) = read::stretch16(&f.raw, 0.01, 0.99);
        let mut notes = f.warnings.clone();
        if frames > 1 {
            notes.push(format!(
                "FLIR sequence of {frames} frames: frame 0 is fused (the temperatures of any \
                 frame can be exported by its index)"
            ));
        }
        let mut params = RadiometricParams::from_camera(&f.camera);
        let m = &opts.measurement;
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut params.emissivity, m.emissivity);
        set(&mut params.object_distance_m, m.distance_m);
        set(&mut params.relative_humidity, m.humidity);
        set(&mut params.reflected_temp_c, m.reflected_temp_c);
        let celsius = match params
            .validate()
            .and_then(|_| raw_to_celsius(&f.raw, &params))
        {
            Ok(t) => Some(t),
            // Values the user gave must be usable: an error, not a frame without temperatures.
            Err(e) if *m != dji_sdk::Overrides::default() => return Err(named(e)),
            Err(e) => {
                notes.push(format!("no temperatures: {e}"));
                None
            }
        };
        let alignment = f
            .visible
            .as_ref()
            .map(|v| f.alignment_homography((f.raw.width, f.raw.height), (v.width, v.height)));
        if f.visible.is_some() && f.pip.is_none() {
            notes.push(
                "no picture-in-picture record: the alignment assumes equal fields of view".into(),
            );
        }
        let values = match &celsius {
            Some(t) => ThermalValues::celsius(t.clone()),
            None => ThermalValues::counts(&f.raw),
        };
        return Ok(ThermalInput {
            gray,
            kind: "flir",
            celsius,
            values,
            visible: f.visible,
            alignment,
            notes,
        });
    }
    if bytes.starts_with(&[0xFF, 0xD8]) && dji::looks_like_dji(bytes) {
        let d = dji::parse_dji_rjpeg(bytes).map_err(named)?;
        let (gray, _) = read::stretch16(&d.raw, 0.01, 0.99);
        let (celsius, notes) =
            dji_sdk::dji_celsius(path, bytes, (d.raw.width, d.raw.height), opts)?;
        let values = match &celsius {
            Some(t) => ThermalValues::celsius(t.clone()),
            None => ThermalValues::counts(&d.raw),
        };
        return Ok(ThermalInput {
            gray,
            kind: "dji",
            celsius,
            values,
            visible: None,
            alignment: None,
            notes,
        });
    }
    // Decoded from the bytes read above: the file is read once.
    let t = read::load_thermal_bytes(path, bytes)?;
    let values = match &t.raw16 {
        Some(raw) => ThermalValues::counts(raw),
        None => ThermalValues::gray(&t.gray),
    };
    Ok(ThermalInput {
        gray: t.gray,
        values,
        kind: if t.raw16.is_some() {
            "image16"
        } else {
            "image8"
        },
        celsius: None,
        visible: None,
        alignment: None,
        notes: Vec::new(),
    })
}

/// Temperatures of a frame for the report: extremes, mean, and the hottest `win`×`win` window
/// (the spot an inspector looks at first).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TemperatureSummary {
    pub min_c: f64,
    pub max_c: f64,
    pub mean_c: f64,
    pub hottest_region: HotRegion,
}

#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HotRegion {
    /// Top-left corner and size in thermal pixels.
    pub x: usize,
    pub y: usize,
    pub size: usize,
    pub mean_c: f64,
    pub max_c: f64,
}

pub fn summarise_temperatures(t: &Plane<f32>, win: usize) -> Option<TemperatureSummary> {
    let (w, h) = (t.width, t.height);
    let finite: Vec<f64> = t
        .data
        .iter()
        .filter(|v| v.is_finite())
        .map(|&v| v as f64)
        .collect();
    if finite.is_empty() || w == 0 || h == 0 {
        return None;
    }
    let min_c = finite.iter().copied().fold(f64::INFINITY, f64::min);
    let max_c = finite.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mean_c = finite.iter().sum::<f64>() / finite.len() as f64;
    // Summed-area table over finite values (non-finite count as the frame minimum).
    let win = win.clamp(1, w.min(h));
    let mut sat = vec![0f64; (w + 1) * (h + 1)];
    for y in 0..h {
        let mut row = 0.0;
        for x in 0..w {
            let v = t.data[y * w + x];
            row += if v.is_finite() { v as f64 } else { min_c };
            sat[(y + 1) * (w + 1) + x + 1] = sat[y * (w + 1) + x + 1] + row;
        }
    }
    let mut best = (0, 0, f64::NEG_INFINITY);
    for y in 0..=h - win {
        for x in 0..=w - win {
            let s = sat[(y + win) * (w + 1) + x + win]
                - sat[y * (w + 1) + x + win]
                - sat[(y + win) * (w + 1) + x]
                + sat[y * (w + 1) + x];
            if s > best.2 {
                best = (x, y, s);
            }
        }
    }
    let (bx, by) = (best.0, best.1);
    let mut region_max = f64::NEG_INFINITY;
    for y in by..by + win {
        for x in bx..bx + win {
            let v = t.data[y * w + x];
            if v.is_finite() {
                region_max = region_max.max(v as f64);
            }
        }
    }
    Some(TemperatureSummary {
        min_c,
        max_c,
        mean_c,
        hottest_region: HotRegion {
            x: bx,
            y: by,
            size: win,
            mean_c: best.2 / (win * win) as f64,
            max_c: region_max,
        },
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn hottest_window_is_found() {
        let mut t = Plane::<f32>::from_vec(20, 10, vec![20.0; 200]);
        for y in 6..9 {
            for x in 14..17 {
                t.set(x, y, 80.0);
            }
        }
        t.set(0, 0, f32::NAN);
        let s = summarise_temperatures(&t, 3).unwrap();
        assert_eq!((s.hottest_region.x, s.hottest_region.y), (14, 6));
        assert_eq!(s.hottest_region.mean_c, 80.0);
        assert_eq!(s.max_c, 80.0);
        assert_eq!(s.min_c, 20.0);
    }
}
