//! `irfuse hotspots`: hot spots of a fused pair (report + thermal file) or of every finished
//! pair of a batch run ([`irfuse::detect::hotspots`]), as CSV, JSON and GeoJSON.
use clap::Args;
use irfuse::detect::context::PairContext;
use irfuse::detect::hotspots::{self, HotspotOptions};
use irfuse::io::write;
use irfuse::{Error, Result};
use std::path::PathBuf;

#[derive(Args, Debug)]
pub struct HotspotsArgs {
    /// The fusion report of one pair.
    #[arg(long, required_unless_present = "run", conflicts_with = "run")]
    pub report: Option<PathBuf>,
    /// Radiometric thermal file of the pair (default: the report's inputs.src).
    #[arg(long, requires = "report")]
    pub thermal: Option<PathBuf>,
    /// Rig calibration the pair was fused with (undistorts the temperature map like the frame).
    #[arg(long, requires = "report")]
    pub calib: Option<PathBuf>,
    /// A batch run database: every finished pair.
    #[arg(long)]
    pub run: Option<PathBuf>,
    /// Pixels at or above this temperature, °C.
    #[arg(long, allow_negative_numbers = true)]
    pub above: Option<f64>,
    /// Pixels at least this many °C above the mean of their surroundings.
    #[arg(long)]
    pub delta: Option<f64>,
    /// Smallest component, thermal px.
    #[arg(long, default_value_t = hotspots::DEFAULT_MIN_AREA)]
    pub min_area: usize,
    /// Half-size R of the (2R+1)² window whose mean is the surroundings of --delta, thermal px.
    #[arg(long, default_value_t = hotspots::DEFAULT_BACKGROUND_RADIUS)]
    pub radius: usize,
    /// Ring width for the ΔT of each box, thermal px.
    #[arg(long, default_value_t = irfuse::detect::stats::DEFAULT_RING_PX)]
    pub ring_px: usize,
    /// Write the spots as CSV here (default, with no output named: CSV on stdout).
    #[arg(long)]
    pub csv: Option<PathBuf>,
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// GeoJSON FeatureCollection: a Point at each spot's frame position (null when unknown).
    #[arg(long)]
    pub geojson: Option<PathBuf>,
}

pub fn run(a: &HotspotsArgs) -> Result<i32> {
    let o = HotspotOptions {
        above: a.above,
        delta: a.delta,
        min_area: a.min_area,
        background_radius: a.radius,
        ring_px: a.ring_px,
    };
    o.validate()?;
    let mut inputs: Vec<&std::path::Path> = Vec::new();
    inputs.extend(a.report.as_deref());
    inputs.extend(a.thermal.as_deref());
    inputs.extend(a.run.as_deref());
    for out in [a.csv.as_ref(), a.json.as_ref(), a.geojson.as_ref()]
        .into_iter()
        .flatten()
    {
        write::ensure_distinct(out, &inputs)?;
    }
    let (spots, skipped) = match (&a.report, &a.run) {
        (Some(r), _) => {
            let ctx = PairContext::load(r)?;
            let (t, note) =
                super::boxes::temperature_map(&ctx, r, a.thermal.as_deref(), a.calib.as_deref())?;
            let Some(t) = t else {
                return Err(Error::InvalidInput(format!(
                    "{}: {}",
                    r.display(),
                    note.unwrap_or_else(|| "no temperatures".into())
                )));
            };
            (
                hotspots::of_pair(&ctx, &t, &o, None)?,
                Vec::<(String, String)>::new(),
            )
        }
        #[cfg(not(feature = "batch"))]
        (None, Some(_)) => {
            return Err(Error::InvalidInput(
                "this build has no run database (cargo feature \"batch\")".into(),
            ))
        }
        #[cfg(feature = "batch")]
        (None, Some(db)) => {
            let mut d = irfuse::rundb::RunDb::open(db)?;
            let r = hotspots::from_run(&mut d, &o, false)?;
            for (p, why) in &r.skipped {
                eprintln!("irfuse hotspots: pair {p} not searched: {why}");
            }
            (r.spots, r.skipped)
        }
        _ => {
            return Err(Error::InvalidInput(
                "give --report R.json or --run DB".into(),
            ))
        }
    };
    let csv = hotspots::to_csv(&spots);
    if let Some(p) = &a.csv {
        write::write_bytes_atomic(p, csv.as_bytes())?;
    }
    if let Some(p) = &a.json {
        let doc = serde_json::json!({
            "options": o,
            "hotspots": spots,
            "skipped": skipped.iter().map(|(p, w)| serde_json::json!({"pair": p, "reason": w}))
                .collect::<Vec<_>>(),
        });
        let text = serde_json::to_string_pretty(&doc).unwrap_or_default() + "\n";
        write::write_bytes_atomic(p, text.as_bytes())?;
    }
    if let Some(p) = &a.geojson {
        write::write_bytes_atomic(p, hotspots::to_geojson(&spots).as_bytes())?;
    }
    if a.csv.is_none() && a.json.is_none() && a.geojson.is_none() {
        print!("{csv}");
    }
    eprintln!("irfuse hotspots: {} hot spots", spots.len());
    Ok(0)
}
