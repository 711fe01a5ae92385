//! `irfuse temps` and `irfuse metrics`: thin wrappers over [`irfuse::radiometry`],
//! [`irfuse::io::flir`], [`irfuse::io::dji`] and [`irfuse::metrics`]. `main.rs` wires them in.

use std::path::{Path, PathBuf};

use irfuse::error::{Error, Result};
use irfuse::image::{Gray16, Gray8, Plane};
use irfuse::radiometry::{self, RadiometricParams};

/// What the samples of a 16-bit TIFF mean.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum TiffUnits {
    /// Raw sensor counts: °C needs the Planck constants (--planck-*).
    Counts,
    /// Hundredths of a kelvin: °C = v / 100 − 273.15.
    Centikelvin,
}

#[derive(Clone, Debug, clap::Args)]
pub struct TempsArgs {
    /// FLIR radiometric JPEG, FLIR .fff or .seq, DJI R-JPEG or 16-bit TIFF.
    pub input: PathBuf,
    /// Frame of a FLIR SEQ sequence (0 = the first).
    #[arg(long, default_value_t = 0)]
    pub frame: usize,
    /// Output: .csv (one row per image row) or .tif/.tiff (float32 °C).
    #[arg(short, long)]
    pub output: PathBuf,
    /// Meaning of a 16-bit TIFF's samples.
    #[arg(long, value_enum, default_value = "counts")]
    pub units: TiffUnits,
    /// Write the raw counts instead of °C (works for DJI R-JPEGs without DJI's SDK).
    #[arg(long)]
    pub raw: bool,
    /// Folder of DJI's Thermal SDK libraries (libdirp and its libv_* companions), for °C of
    /// DJI R-JPEGs; default: the IRFUSE_DJI_SDK environment variable.
    #[arg(long, value_name = "DIR")]
    pub dji_sdk: Option<PathBuf>,
    #[arg(long)]
    pub emissivity: Option<f64>,
    /// Object distance in metres.
    #[arg(long)]
    pub distance: Option<f64>,
    /// Reflected apparent temperature, °C.
    #[arg(long)]
    pub reflected_temp: Option<f64>,
    /// Atmospheric temperature, °C.
    #[arg(long)]
    pub atmospheric_temp: Option<f64>,
    /// Relative humidity as a fraction 0..1 (DJI: the SDK gets percent; it takes 0.2..1).
    #[arg(long)]
    pub humidity: Option<f64>,
    #[arg(long)]
    pub planck_r1: Option<f64>,
    #[arg(long)]
    pub planck_r2: Option<f64>,
    #[arg(long)]
    pub planck_b: Option<f64>,
    #[arg(long)]
    pub planck_f: Option<f64>,
    #[arg(long)]
    pub planck_o: Option<f64>,
}

impl TempsArgs {
    fn apply(&self, mut p: RadiometricParams) -> RadiometricParams {
        let set = |dst: &mut f64, v: Option<f64>| {
            if let Some(v) = v {
                *dst = v;
            }
        };
        set(&mut p.emissivity, self.emissivity);
        set(&mut p.object_distance_m, self.distance);
        set(&mut p.reflected_temp_c, self.reflected_temp);
        set(&mut p.atmospheric_temp_c, self.atmospheric_temp);
        set(&mut p.relative_humidity, self.humidity);
        set(&mut p.planck_r1, self.planck_r1);
        set(&mut p.planck_r2, self.planck_r2);
        set(&mut p.planck_b, self.planck_b);
        set(&mut p.planck_f, self.planck_f);
        set(&mut p.planck_o, self.planck_o);
        p
    }

    /// Parameters for a file without a camera record: the Planck constants must all be given;
    /// the rest default to a transparent, black-body setting (ε = 1, d = 0).
    fn standalone(&self) -> Result<RadiometricParams> {
        let need = |v: Option<f64>, flag: &str| {
            v.ok_or_else(|| {
                Error::InvalidInput(format!(
                    "{}: raw counts need the camera's Planck constants; {flag} is missing \
                     (or pass --units centikelvin, or --raw)",
                    self.input.display()
                ))
            })
        };
        let base = RadiometricParams {
            emissivity: 1.0,
            object_distance_m: 0.0,
            reflected_temp_c: 20.0,
            atmospheric_temp_c: 20.0,
            ir_window_temp_c: 20.0,
            ir_window_transmission: 1.0,
            relative_humidity: 0.5,
            planck_r1: need(self.planck_r1, "--planck-r1")?,
            planck_r2: need(self.planck_r2, "--planck-r2")?,
            planck_b: need(self.planck_b, "--planck-b")?,
            planck_f: need(self.planck_f, "--planck-f")?,
            planck_o: need(self.planck_o, "--planck-o")?,
            // Distance 0 makes the transmission 1 whatever these are; FLIR's usual values.
            atm_alpha1: 0.006569,
            atm_alpha2: 0.01262,
            atm_beta1: -0.002276,
            atm_beta2: -0.00667,
            atm_x: 1.9,
        };
        Ok(self.apply(base))
    }
}

fn counts_plane(raw: &Gray16) -> Plane<f32> {
    Plane {
        width: raw.width,
        height: raw.height,
        data: raw.data.iter().map(|&v| v as f32).collect(),
    }
}

/// `irfuse temps FILE -o OUT`: writes the temperature (or raw) plane and prints summary JSON.
pub fn run(args: &TempsArgs) -> Result<()> {
    let path = &args.input;
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    let decode = |e: Error| match e {
        Error::InvalidInput(reason) => Error::Decode {
            path: path.clone(),
            reason,
        },
        other => other,
    };
    let mut frames = 1;
    if args.frame != 0 && !(bytes.starts_with(b"FFF\0") || bytes.starts_with(b"AFF\0")) {
        return Err(Error::InvalidInput(format!(
            "{}: --frame {} applies to FLIR SEQ sequences; this file holds one frame",
            path.display(),
            args.frame
        )));
    }
    let (plane, kind, params): (Plane<f32>, &str, Option<serde_json::Value>) = if bytes
        .starts_with(b"II*\0")
        || bytes.starts_with(b"MM\0*")
    {
        let raw = read_tiff16(path)?;
        if args.raw {
            (counts_plane(&raw), "tiff", None)
        } else {
            match args.units {
                TiffUnits::Centikelvin => (radiometry::centikelvin_to_celsius(&raw), "tiff", None),
                TiffUnits::Counts => {
                    let p = args.standalone()?;
                    (
                        radiometry::raw_to_celsius(&raw, &p)?,
                        "tiff",
                        Some(to_json(&p)),
                    )
                }
            }
        }
    } else if irfuse::io::dji::looks_like_dji(&bytes) {
        let d = irfuse::io::dji::parse_dji_rjpeg(&bytes).map_err(decode)?;
        if args.raw {
            (counts_plane(&d.raw), "dji", None)
        } else {
            let (plane, params) = dji_temps(args, &bytes)?;
            (plane, "dji", Some(params))
        }
    } else {
        let (f, n) = irfuse::io::flir::parse_flir_frame(&bytes, args.frame).map_err(decode)?;
        frames = n;
        if args.raw {
            (counts_plane(&f.raw), "flir", None)
        } else {
            let p = args.apply(RadiometricParams::from_camera(&f.camera));
            (
                radiometry::raw_to_celsius(&f.raw, &p)?,
                "flir",
                Some(to_json(&p)),
            )
        }
    };
    write_plane(&plane, args, &bytes)?;
    let stats = radiometry::temp_stats(&plane)?;
    let report = serde_json::json!({
        "input": path, "output": &args.output, "kind": kind,
        "width": plane.width, "height": plane.height,
        "frame": args.frame, "frames": frames,
        "units": if args.raw { "counts" } else { "celsius" },
        "stats": stats, "params": params,
    });
    println!("{report:#}");
    Ok(())
}

/// CSV as before; a TIFF keeps the source's EXIF, GPS and XMP and gets GDAL's no-data and unit
/// tags (`io::keep_metadata`).
fn write_plane(plane: &Plane<f32>, args: &TempsArgs, source: &[u8]) -> Result<()> {
    let out = &args.output;
    let ext = out
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    if !matches!(ext.as_deref(), Some("tif" | "tiff")) {
        return radiometry::write_temps(plane, out);
    }
    irfuse::io::write::ensure_distinct(out, &[args.input.as_path()])?;
    let src = irfuse::io::keep_metadata::source_metadata(source);
    let unit = if args.raw { "counts" } else { "Celsius" };
    let bytes = irfuse::io::keep_metadata::temps_tiff(plane, unit, Some(&src))?;
    irfuse::io::write::write_bytes_atomic(out, &bytes)
}

fn to_json<T: serde::Serialize>(v: &T) -> serde_json::Value {
    serde_json::to_value(v).unwrap_or_default()
}

/// °C of a DJI R-JPEG through DJI's Thermal SDK, and the parameters for the summary.
fn dji_temps(args: &TempsArgs, bytes: &[u8]) -> Result<(Plane<f32>, serde_json::Value)> {
    let path = &args.input;
    let unused = [
        ("--atmospheric-temp", args.atmospheric_temp),
        ("--planck-r1", args.planck_r1),
        ("--planck-r2", args.planck_r2),
        ("--planck-b", args.planck_b),
        ("--planck-f", args.planck_f),
        ("--planck-o", args.planck_o),
    ];
    if let Some((flag, _)) = unused.iter().find(|(_, v)| v.is_some()) {
        return Err(Error::InvalidInput(format!(
            "{}: {flag} does not apply to DJI R-JPEGs: DJI's Thermal SDK takes --emissivity, \
             --distance, --humidity and --reflected-temp",
            path.display()
        )));
    }
    let dir = irfuse::io::dji_sdk::resolve_dir(args.dji_sdk.as_deref())
        .ok_or_else(|| irfuse::io::dji_sdk::no_sdk_error(path))?;
    let sdk = irfuse::io::dji_sdk::load(&dir)?;
    let o = irfuse::io::dji_sdk::Overrides {
        emissivity: args.emissivity,
        distance_m: args.distance,
        humidity: args.humidity,
        reflected_temp_c: args.reflected_temp,
    };
    let m = sdk.measure(path, bytes, &o, false)?;
    let params = serde_json::json!({
        "source": "DJI Thermal SDK",
        "sdk": sdk.dir, "api_version": sdk.api_version,
        "rjpeg_version": m.rjpeg_version,
        "used": m.params, "file": m.file_params, "range": m.range,
    });
    Ok((m.celsius, params))
}

fn read_tiff16(path: &Path) -> Result<Gray16> {
    let img = image::open(path).map_err(|e| Error::Decode {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    if img.color() != image::ColorType::L16 {
        return Err(Error::Decode {
            path: path.to_path_buf(),
            reason: format!(
                "expected a 16-bit single-channel TIFF, found {:?}",
                img.color()
            ),
        });
    }
    let g = img.into_luma16();
    let (w, h) = (g.width() as usize, g.height() as usize);
    Ok(Gray16::from_vec(w, h, g.into_raw()))
}

#[derive(Clone, Debug, clap::Args)]
pub struct MetricsArgs {
    /// The fused image.
    pub fused: PathBuf,
    /// The thermal source, registered to the fused image's geometry.
    pub thermal: PathBuf,
    /// The visible (RGB) source.
    pub rgb: PathBuf,
    /// Optional validity mask (non-zero = scored), same size.
    #[arg(long)]
    pub mask: Option<PathBuf>,
}

fn load_gray(path: &Path) -> Result<Gray8> {
    let img = image::open(path).map_err(|e| Error::Decode {
        path: path.to_path_buf(),
        reason: e.to_string(),
    })?;
    let rgb = img.into_rgb8();
    let (w, h) = (rgb.width() as usize, rgb.height() as usize);
    Ok(irfuse::cpu::gray::gray_of(&irfuse::image::Rgb8::from_vec(
        w,
        h,
        rgb.into_raw(),
    )))
}

/// `irfuse metrics FUSED THERMAL RGB`: prints the metrics as JSON.
pub fn run_metrics(args: &MetricsArgs) -> Result<()> {
    let f = load_gray(&args.fused)?;
    let a = load_gray(&args.thermal)?;
    let b = load_gray(&args.rgb)?;
    let m = args.mask.as_deref().map(load_gray).transpose()?;
    let r = irfuse::metrics::fusion_metrics_masked(&f, &a, &b, m.as_ref())?;
    println!(
        "{}",
        serde_json::to_string_pretty(&r).map_err(|e| Error::Processing(e.to_string()))?
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        t: TempsArgs,
    }

    const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/");

    fn args(v: &[&str]) -> TempsArgs {
        Cli::try_parse_from(std::iter::once("temps").chain(v.iter().copied()))
            .unwrap()
            .t
    }

    #[test]
    fn temps_writes_csv_and_refuses_dji_temperatures_and_bare_counts() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("t.csv");
        let o = out.to_str().unwrap();
        run(&args(&[&format!("{DATA}flir/nda_ax8.jpg"), "-o", o])).unwrap();
        let csv = std::fs::read_to_string(&out).unwrap();
        assert_eq!(csv.lines().count(), 60);
        assert_eq!(csv.lines().next().unwrap().split(',').count(), 80);
        let first: f64 = csv.split([',', '\n']).next().unwrap().parse().unwrap();
        assert!((20.0..30.0).contains(&first), "{first}");

        let e = run(&args(&[&format!("{DATA}dji/M3T_0001_R.JPG"), "-o", o])).unwrap_err();
        assert!(e.to_string().contains("Thermal SDK"), "{e}");
        let tif = dir.path().join("raw.tiff");
        run(&args(&[
            &format!("{DATA}dji/M3T_0001_R.JPG"),
            "-o",
            tif.to_str().unwrap(),
            "--raw",
        ]))
        .unwrap();

        let e = run(&args(&[
            &format!("{DATA}flirpy/example_radiometric.tiff"),
            "-o",
            o,
        ]))
        .unwrap_err();
        assert!(e.to_string().contains("--planck-r1"), "{e}");
        run(&args(&[
            &format!("{DATA}flirpy/example_radiometric.tiff"),
            "-o",
            o,
            "--units",
            "centikelvin",
        ]))
        .unwrap();
    }
}
