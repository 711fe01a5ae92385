//! From a synchronised flight to the database rows and the list of pairs this run must process.
use crate::flight::{Frame, FrameLoc, Pair, Stream, Sync};
use crate::rundb::{fingerprint, FlightRecord, FrameRow, PairRow};
use crate::{Error, Result};
use std::collections::HashMap;

/// `--shard K/N`: this process takes the K-th of N contiguous blocks of the flight's pairs
/// (contiguous, so consecutive frames, and their temporal priors, stay together).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// The pair positions `0..total` of this shard.
    pub fn range(&self, total: usize) -> std::ops::Range<usize> {
        (self.index * total / self.count)..((self.index + 1) * total / self.count)
    }
}

impl std::fmt::Display for Shard {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}/{}", self.index, self.count)
    }
}

/// The job-array variables that a shard of `auto/N` reads, in order.
pub const SHARD_ENV: &[&str] = &["JOB_COMPLETION_INDEX", "SLURM_ARRAY_TASK_ID"];

impl std::str::FromStr for Shard {
    type Err = String;

    /// `K/N` with 0 ≤ K < N, or `auto/N`: K from `JOB_COMPLETION_INDEX` (Kubernetes Indexed
    /// Job) or `SLURM_ARRAY_TASK_ID` (minus `SLURM_ARRAY_TASK_MIN` when set). Err says what is
    /// wrong, not the value or the option (a front end names them, as clap does).
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (k, n) = s
            .split_once('/')
            .ok_or_else(|| "expected K/N, e.g. 0/4 or auto/4".to_string())?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| "N is not a number".to_string())?;
        let index = if k.trim() == "auto" {
            shard_from_env(&|v| std::env::var(v).ok())?
        } else {
            k.trim()
                .parse()
                .map_err(|_| "K is not a number".to_string())?
        };
        if count == 0 || index >= count {
            return Err("need 0 <= K < N".to_string());
        }
        Ok(Shard { index, count })
    }
}

/// The shard index a job array gives this task.
pub fn shard_from_env(var: &dyn Fn(&str) -> Option<String>) -> std::result::Result<usize, String> {
    if let Some(v) = var("JOB_COMPLETION_INDEX") {
        return v
            .trim()
            .parse()
            .map_err(|_| format!("JOB_COMPLETION_INDEX={v} is not a number"));
    }
    if let Some(v) = var("SLURM_ARRAY_TASK_ID") {
        let id: usize = v
            .trim()
            .parse()
            .map_err(|_| format!("SLURM_ARRAY_TASK_ID={v} is not a number"))?;
        let min: usize = var("SLURM_ARRAY_TASK_MIN")
            .and_then(|m| m.trim().parse().ok())
            .unwrap_or(0);
        return id
            .checked_sub(min)
            .ok_or_else(|| format!("SLURM_ARRAY_TASK_ID={v} is below SLURM_ARRAY_TASK_MIN"));
    }
    Err(format!("auto/N: none of {} is set", SHARD_ENV.join(", ")))
}

pub fn location(f: &Frame) -> String {
    match &f.loc {
        FrameLoc::File(p) => p.display().to_string(),
        FrameLoc::Video { path, index } => format!("{}#{index}", path.display()),
    }
}

/// The database rows of a flight, and its fingerprint: the pairs (ids, frames, offset) and the
/// options that shape the outputs. A shard's fingerprint is the flight's, so shards merge.
pub fn flight_record(
    thermal: &Stream,
    rgb: &Stream,
    sync: &Sync,
    options: &serde_json::Value,
    shard: Option<Shard>,
) -> FlightRecord {
    let mut canon = format!("options {options}\noffset {:.9}\n", sync.offset_s);
    for p in &sync.pairs {
        canon.push_str(&format!(
            "{} {} {} {:.9}\n",
            p.id,
            location(&p.thermal),
            location(&p.rgb),
            p.t
        ));
    }
    let thermal_pair: HashMap<usize, &str> = sync
        .pairs
        .iter()
        .map(|p| (p.thermal.index, p.id.as_str()))
        .collect();
    let rgb_pair: HashMap<usize, &str> = sync
        .pairs
        .iter()
        .map(|p| (p.rgb.index, p.id.as_str()))
        .collect();
    let mut frames = Vec::new();
    for (stream, s, map) in [("thermal", thermal, &thermal_pair), ("rgb", rgb, &rgb_pair)] {
        for f in &s.frames {
            frames.push(FrameRow {
                stream,
                idx: f.index,
                name: f.name.clone(),
                location: location(f),
                t: f.t,
                pair_id: map.get(&f.index).map(|s| s.to_string()),
            });
        }
    }
    let range = shard.map_or(0..sync.pairs.len(), |s| s.range(sync.pairs.len()));
    let pairs = sync.pairs[range.clone()]
        .iter()
        .zip(range)
        .map(|(p, seq)| pair_row(p, seq, sync.offset_s))
        .collect();
    let meta = vec![
        (
            "thermal_source".into(),
            thermal.source.display().to_string(),
        ),
        ("rgb_source".into(), rgb.source.display().to_string()),
        ("thermal_times".into(), thermal.time_source.to_string()),
        ("rgb_times".into(), rgb.time_source.to_string()),
        ("offset_s".into(), format!("{:.6}", sync.offset_s)),
        ("offset_estimated".into(), sync.offset_estimated.to_string()),
        ("tolerance_s".into(), format!("{:.6}", sync.tolerance_s)),
        ("options".into(), options.to_string()),
        (
            "shard".into(),
            shard.map_or_else(|| "all".into(), |s| s.to_string()),
        ),
    ];
    FlightRecord {
        fingerprint: fingerprint(&canon),
        meta,
        frames,
        pairs,
    }
}

fn pair_row(p: &Pair, seq: usize, offset_s: f64) -> PairRow {
    PairRow {
        id: p.id.clone(),
        seq,
        t: p.t,
        thermal: p.thermal.name.clone(),
        rgb: p.rgb.name.clone(),
        thermal_idx: p.thermal.index,
        rgb_idx: p.rgb.index,
        dt: p.dt,
        offset_s,
    }
}

/// Checks that pair ids are unique (the flight module promises it; the database relies on it).
pub fn check_ids(sync: &Sync) -> Result<()> {
    let mut seen = std::collections::HashSet::new();
    for p in &sync.pairs {
        if !seen.insert(p.id.as_str()) {
            return Err(Error::Processing(format!("duplicate pair id {}", p.id)));
        }
    }
    Ok(())
}
