//! `irfuse dataset`: a YOLO-layout dataset from a batch run —
//! `images/{train,val,test}/`, `labels/{train,val,test}/`, `data.yaml` and `dataset.json` (what
//! went where and what was left out, and why).
//!
//! Images: `fused` (the composite, RGB geometry), `rgb` (the RGB frame file, copied), `thermal`
//! (the thermal frame as the engine sees it: 8-bit, percentile-stretched, undistorted when the
//! run used a rig calibration; PNG). Labels given on one frame are carried to whichever frame each
//! image is in ([`super::map`]). Pairs that are not `done` are left out and listed.
//!
//! Splits are by flight segment, never by frame: the finished pairs, in time order, are cut into
//! segments wherever the time to the previous pair exceeds the gap (default 3 × the median
//! interval between consecutive pairs) and after every `segment_frames` pairs. Segments are
//! shuffled with a seeded SplitMix64 and each goes to the split furthest below its share of
//! frames. Where two segments that touch in time (cut by length, not by a gap) land in different
//! splits, the first `guard` pairs of the later one are left out, so neighbouring frames never
//! straddle two splits.
use super::context::{Frame, PairContext};
use super::labels::{self, Label, Shape};
use super::map::{self, MapOptions};
use crate::io::write;
use crate::rundb::{PairEntry, RunDb};
use crate::{Error, Result};
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

crate::named_enum! {
    /// Which images a dataset holds.
    #[derive(PartialOrd, Ord)]
    pub enum ImageKind: clap {
        Fused = "fused",
        Rgb = "rgb",
        Thermal = "thermal",
    }
}

impl ImageKind {
    fn frame(self) -> Frame {
        match self {
            ImageKind::Thermal => Frame::Thermal,
            _ => Frame::Rgb,
        }
    }
}

pub const SPLITS: [&str; 3] = ["train", "val", "test"];

#[derive(Clone, Debug)]
pub struct DatasetOptions {
    pub out: PathBuf,
    /// The folder the run's relative paths (composites) are relative to.
    pub run_dir: PathBuf,
    pub labels: Option<PathBuf>,
    pub labels_on: Frame,
    pub images: Vec<ImageKind>,
    pub split: [f64; 3],
    pub seed: u64,
    pub segment_gap_s: Option<f64>,
    pub segment_frames: usize,
    pub guard: usize,
    pub names: Option<PathBuf>,
    pub force: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct LeftOut {
    pub pair: String,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub image: Option<String>,
    pub reason: String,
}

#[derive(Clone, Debug, Serialize)]
pub struct ImageEntry {
    pub image: String,
    pub label: String,
    pub split: String,
    pub pair: String,
    pub segment: usize,
    pub kind: ImageKind,
    pub boxes: usize,
    /// Labels dropped on the way to this image's frame (outside its valid area).
    pub dropped: usize,
}

#[derive(Clone, Debug, Serialize)]
pub struct SegmentEntry {
    pub index: usize,
    pub split: String,
    pub first_pair: String,
    pub last_pair: String,
    pub pairs: usize,
    /// Starts after a time gap (true) or after a length cut (false).
    pub after_gap: bool,
}

#[derive(Clone, Debug, Serialize)]
pub struct DatasetSummary {
    pub out: PathBuf,
    pub images: Vec<ImageEntry>,
    pub segments: Vec<SegmentEntry>,
    pub left_out: Vec<LeftOut>,
    /// Pairs without a label file (their images get empty label files).
    pub unlabelled: Vec<String>,
    pub counts: BTreeMap<String, usize>,
    pub names: Vec<String>,
    pub segment_gap_s: f64,
}

fn median(mut v: Vec<f64>) -> Option<f64> {
    if v.is_empty() {
        return None;
    }
    v.sort_by(f64::total_cmp);
    Some(v[v.len() / 2])
}

/// Segments of time-ordered pair times: (start index, end index exclusive, after_gap).
pub fn segments(t: &[f64], gap_s: f64, max_len: usize) -> Vec<(usize, usize, bool)> {
    let mut out = Vec::new();
    let mut start = 0;
    let mut after_gap = true;
    for i in 1..=t.len() {
        let gap = i < t.len() && t[i] - t[i - 1] > gap_s;
        if i == t.len() || gap || i - start >= max_len.max(1) {
            out.push((start, i, after_gap));
            after_gap = gap;
            start = i;
        }
    }
    out.retain(|s| s.1 > s.0);
    out
}

/// Split index (0 train, 1 val, 2 test) of each segment, given its frame count.
pub fn assign_splits(sizes: &[usize], split: [f64; 3], seed: u64) -> Vec<usize> {
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    let mut rng = crate::rng::SplitMix64::new(seed);
    for i in (1..order.len()).rev() {
        let j = rng.below(i + 1);
        order.swap(i, j);
    }
    let total: usize = sizes.iter().sum();
    let sum: f64 = split.iter().sum();
    let target: Vec<f64> = split.iter().map(|f| f / sum * total as f64).collect();
    let mut count = [0usize; 3];
    let mut out = vec![0; sizes.len()];
    for &s in &order {
        let k = (0..3)
            .filter(|&k| split[k] > 0.0)
            .max_by(|&a, &b| {
                let da = target[a] - count[a] as f64;
                let db = target[b] - count[b] as f64;
                da.total_cmp(&db).then(b.cmp(&a))
            })
            .unwrap_or(0);
        out[s] = k;
        count[k] += sizes[s];
    }
    out
}

fn file_location(loc: &str) -> Option<PathBuf> {
    let p = PathBuf::from(loc);
    p.is_file().then_some(p)
}

fn stem_of(loc: &str) -> Option<String> {
    Path::new(loc.split('#').next().unwrap_or(loc))
        .file_stem()
        .and_then(|s| s.to_str())
        .map(str::to_string)
}

fn read_names(path: &Path) -> Result<Vec<String>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Ok(text
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty())
        .map(str::to_string)
        .collect())
}

fn yaml_str(s: &str) -> String {
    format!("'{}'", s.replace('\'', "''"))
}

pub fn build(db: &RunDb, o: &DatasetOptions) -> Result<DatasetSummary> {
    if o.images.is_empty() {
        return Err(Error::bad_option(
            "images",
            "`images`: name at least one of fused, rgb, thermal",
        ));
    }
    if o.split.iter().any(|f| !(f.is_finite() && *f >= 0.0)) || o.split[0] <= 0.0 {
        return Err(Error::bad_option(
            "split",
            "`split`: three non-negative fractions, the first (train) above 0",
        ));
    }
    if let Some(l) = &o.labels {
        if !l.is_dir() {
            return Err(Error::bad_option(
                "labels",
                format!("`labels` {}: no such folder", l.display()),
            ));
        }
    }
    for sub in ["images", "labels"] {
        let p = o.out.join(sub);
        if p.exists() {
            if !o.force {
                return Err(Error::bad_option(
                    "out",
                    format!(
                        "{}: already exists; use another `out` or `force` to replace the dataset",
                        p.display()
                    ),
                ));
            }
            std::fs::remove_dir_all(&p).map_err(|e| Error::io(&p, e))?;
        }
    }
    let calib = db
        .meta("options")?
        .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
        .and_then(|v| v.get("calib")?.as_str().map(PathBuf::from));
    let rig = match &calib {
        Some(p) => Some(crate::calib::read_rig(p)?),
        None => None,
    };
    let entries = db.pair_entries()?;
    let mut left_out = Vec::new();
    let mut kept: Vec<(PairEntry, PairContext)> = Vec::new();
    for e in entries {
        if e.status != crate::rundb::PairStatus::Done {
            left_out.push(LeftOut {
                pair: e.pair.id.clone(),
                image: None,
                reason: format!(
                    "{}{}",
                    e.status,
                    e.reason
                        .as_deref()
                        .map_or(String::new(), |r| format!(": {r}"))
                ),
            });
            continue;
        }
        let ctx = e
            .pair
            .report
            .as_ref()
            .ok_or_else(|| Error::InvalidInput("no stored report".into()))
            .and_then(|r| PairContext::from_value(r, &format!("pair {}", e.pair.id)));
        match ctx {
            Ok(c) => kept.push((e, c)),
            Err(err) => left_out.push(LeftOut {
                pair: e.pair.id.clone(),
                image: None,
                reason: err.to_string(),
            }),
        }
    }
    let times: Vec<f64> = kept.iter().map(|k| k.0.pair.t).collect();
    let gap = o.segment_gap_s.unwrap_or_else(|| {
        3.0 * median(times.windows(2).map(|w| w[1] - w[0]).collect()).unwrap_or(1.0)
    });
    let segs = segments(&times, gap, o.segment_frames);
    let sizes: Vec<usize> = segs.iter().map(|s| s.1 - s.0).collect();
    let splits = assign_splits(&sizes, o.split, o.seed);

    let mut names = match (&o.names, &o.labels) {
        (Some(p), _) => read_names(p)?,
        (None, Some(l)) if l.join("classes.txt").is_file() => read_names(&l.join("classes.txt"))?,
        _ => Vec::new(),
    };
    let mut summary = DatasetSummary {
        out: o.out.clone(),
        images: Vec::new(),
        segments: Vec::new(),
        left_out,
        unlabelled: Vec::new(),
        counts: BTreeMap::new(),
        names: Vec::new(),
        segment_gap_s: gap,
    };
    let mut max_class: Option<usize> = None;
    for (si, &(a, b, after_gap)) in segs.iter().enumerate() {
        let split = SPLITS[splits[si]];
        summary.segments.push(SegmentEntry {
            index: si,
            split: split.into(),
            first_pair: kept[a].0.pair.id.clone(),
            last_pair: kept[b - 1].0.pair.id.clone(),
            pairs: b - a,
            after_gap,
        });
        let guarded = if si > 0 && !after_gap && splits[si - 1] != splits[si] {
            o.guard
        } else {
            0
        };
        for (i, (entry, ctx)) in kept[a..b].iter().enumerate() {
            let p = &entry.pair;
            if i < guarded {
                summary.left_out.push(LeftOut {
                    pair: p.id.clone(),
                    image: None,
                    reason: format!(
                        "guard: next to segment {} in the {} split",
                        si - 1,
                        SPLITS[splits[si - 1]]
                    ),
                });
                continue;
            }
            let src_labels = match &o.labels {
                Some(dir) => {
                    let loc = match o.labels_on {
                        Frame::Rgb => &p.rgb_location,
                        Frame::Thermal => &p.thermal_location,
                    };
                    let cands = [stem_of(loc), Some(p.id.clone())];
                    let file = cands
                        .iter()
                        .flatten()
                        .map(|s| dir.join(format!("{s}.txt")))
                        .find(|f| f.is_file());
                    match file {
                        Some(f) => labels::read(&f, ctx.size(o.labels_on))?.labels,
                        None => {
                            summary.unlabelled.push(p.id.clone());
                            Vec::new()
                        }
                    }
                }
                None => Vec::new(),
            };
            for l in &src_labels {
                max_class = Some(max_class.map_or(l.class, |m| m.max(l.class)));
            }
            for &kind in &o.images {
                match write_image(o, rig.as_ref(), kind, p, split) {
                    Ok(image) => {
                        let (text, n, dropped) = carry(ctx, o.labels_on, kind.frame(), &src_labels);
                        let label = format!(
                            "labels/{split}/{}.txt",
                            Path::new(&image)
                                .file_stem()
                                .and_then(|s| s.to_str())
                                .unwrap_or("")
                        );
                        write::write_bytes_atomic(&o.out.join(&label), text.as_bytes())?;
                        *summary.counts.entry(split.to_string()).or_default() += 1;
                        summary.images.push(ImageEntry {
                            image,
                            label,
                            split: split.into(),
                            pair: p.id.clone(),
                            segment: si,
                            kind,
                            boxes: n,
                            dropped,
                        });
                    }
                    Err(e) => summary.left_out.push(LeftOut {
                        pair: p.id.clone(),
                        image: Some(kind.name().into()),
                        reason: e.to_string(),
                    }),
                }
            }
        }
    }
    let nc = names.len().max(max_class.map_or(0, |m| m + 1));
    for k in names.len()..nc {
        names.push(format!("class{k}"));
    }
    summary.names = names;
    let abs = std::path::absolute(&o.out).unwrap_or_else(|_| o.out.clone());
    let mut y = String::new();
    let _ = writeln!(
        y,
        "# YOLO dataset written by irfuse dataset (dataset.json lists every image)"
    );
    let _ = writeln!(y, "path: {}", yaml_str(&abs.display().to_string()));
    for s in SPLITS {
        let _ = writeln!(y, "{s}: images/{s}");
    }
    let _ = writeln!(y, "nc: {nc}");
    let _ = writeln!(y, "names:");
    for (i, n) in summary.names.iter().enumerate() {
        let _ = writeln!(y, "  {i}: {}", yaml_str(n));
    }
    for s in SPLITS {
        for sub in ["images", "labels"] {
            let d = o.out.join(sub).join(s);
            std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
        }
    }
    write::write_bytes_atomic(&o.out.join("data.yaml"), y.as_bytes())?;
    let manifest = serde_json::to_string_pretty(&summary).unwrap_or_default() + "\n";
    write::write_bytes_atomic(&o.out.join("dataset.json"), manifest.as_bytes())?;
    Ok(summary)
}

/// YOLO text of `src` (in `from`) carried to `to`; the number written and dropped.
fn carry(ctx: &PairContext, from: Frame, to: Frame, src: &[Label]) -> (String, usize, usize) {
    let size = ctx.size(to);
    if from == to {
        let l: Vec<(usize, Shape)> = src.iter().map(|l| (l.class, l.shape.clone())).collect();
        return (labels::yolo_text(&l, size), l.len(), 0);
    }
    let m = map::map_labels(
        ctx,
        from,
        to,
        src,
        &MapOptions {
            uncertainty_px: 0.0,
            min_iou_margin: 0.0,
            min_visible: 0.0,
        },
    );
    let l: Vec<(usize, Shape)> = m
        .iter()
        .filter_map(|m| m.target.clone().map(|t| (m.class, t)))
        .collect();
    (labels::yolo_text(&l, size), l.len(), m.len() - l.len())
}

/// Writes one image of a pair into `images/<split>/`, returning its path relative to the
/// dataset.
fn write_image(
    o: &DatasetOptions,
    rig: Option<&crate::calib::Rig>,
    kind: ImageKind,
    p: &crate::rundb::DonePair,
    split: &str,
) -> Result<String> {
    let copy = |src: &Path| -> Result<String> {
        let ext = src
            .extension()
            .and_then(|e| e.to_str())
            .unwrap_or("png")
            .to_ascii_lowercase();
        let rel = format!("images/{split}/{}_{}.{ext}", p.id, kind.name());
        let bytes = std::fs::read(src).map_err(|e| Error::io(src, e))?;
        write::write_bytes_atomic(&o.out.join(&rel), &bytes)?;
        Ok(rel)
    };
    match kind {
        ImageKind::Fused => {
            let rel = p
                .output
                .as_ref()
                .ok_or_else(|| Error::InvalidInput("no composite recorded".into()))?;
            copy(&o.run_dir.join(rel))
        }
        ImageKind::Rgb => {
            let f = file_location(&p.rgb_location).ok_or_else(|| {
                Error::InvalidInput(format!(
                    "RGB frame {} is not a file (video streams: use the fused images)",
                    p.rgb_location
                ))
            })?;
            copy(&f)
        }
        ImageKind::Thermal => {
            let f = file_location(&p.thermal_location).ok_or_else(|| {
                Error::InvalidInput(format!(
                    "thermal frame {} is not a file (video streams: use the fused images)",
                    p.thermal_location
                ))
            })?;
            let t = crate::io::thermal::load_thermal_input(&f)?;
            let gray = match rig {
                Some(r) => crate::calib::undistort_thermal(r, &t.gray),
                None => t.gray,
            };
            let rel = format!("images/{split}/{}_thermal.png", p.id);
            write::write_gray_atomic(&o.out.join(&rel), &gray)?;
            Ok(rel)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn segments_cut_at_gaps_and_lengths() {
        let t = [0.0, 1.0, 2.0, 3.0, 10.0, 11.0, 12.0];
        let s = segments(&t, 3.0, 3);
        assert_eq!(s, vec![(0, 3, true), (3, 4, false), (4, 7, true)]);
        assert_eq!(segments(&[], 1.0, 5), vec![]);
    }

    #[test]
    fn splits_are_seeded_and_follow_the_fractions() {
        let sizes = vec![10; 20];
        let a = assign_splits(&sizes, [0.8, 0.1, 0.1], 1);
        assert_eq!(a, assign_splits(&sizes, [0.8, 0.1, 0.1], 1));
        let count = |k| a.iter().filter(|&&s| s == k).count();
        assert_eq!((count(0), count(1), count(2)), (16, 2, 2));
        assert_ne!(a, assign_splits(&sizes, [0.8, 0.1, 0.1], 2));
        let b = assign_splits(&sizes, [1.0, 0.0, 0.0], 1);
        assert!(b.iter().all(|&s| s == 0));
    }
}
