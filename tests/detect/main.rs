//! The detection hand-off through the command line: labels carried between the frames of
//! registered warp pairs (against the true homography), round trips, borders and bad label
//! files; per-box temperatures on a FLIR radiometric file against `irfuse temps`; hot spots;
//! and a YOLO dataset from a batch run, read back by a reader written here.
use crate::common;

use common::synth::{write_flight, FlightSpec, SynthTimes};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn irfuse(args: &[&str]) -> Output {
    let o = Command::new(common::bin())
        .args(args)
        .output()
        .expect("run irfuse");
    eprintln!(
        "irfuse {}\n{}{}",
        args.join(" "),
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

type Mat = [[f64; 3]; 3];

/// A point in edge px (0 at the left edge) through H given on pixel centres.
fn map(h: &Mat, (u, v): (f64, f64)) -> (f64, f64) {
    let (x, y) = (u - 0.5, v - 0.5);
    let w = h[2][0] * x + h[2][1] * y + h[2][2];
    (
        (h[0][0] * x + h[0][1] * y + h[0][2]) / w + 0.5,
        (h[1][0] * x + h[1][1] * y + h[1][2]) / w + 0.5,
    )
}

fn inverse(h: &Mat) -> Mat {
    let m = nalgebra::Matrix3::from_row_slice(&h.concat());
    let i = m.try_inverse().unwrap();
    let mut o = [[0.0; 3]; 3];
    for (r, row) in o.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            *v = i[(r, c)];
        }
    }
    o
}

/// The truth box: a dense sample of the source box's points whose images fall inside the target
/// frame, and their bounding box (independent of the polygon clipping under test).
fn truth_box(h: &Mat, b: [f64; 4], target: (usize, usize)) -> Option<[f64; 4]> {
    let n = 200;
    let mut o = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    let mut any = false;
    for i in 0..=n {
        for j in 0..=n {
            let u = b[0] + (b[2] - b[0]) * i as f64 / n as f64;
            let v = b[1] + (b[3] - b[1]) * j as f64 / n as f64;
            let (x, y) = map(h, (u, v));
            if x >= 0.0 && y >= 0.0 && x <= target.0 as f64 && y <= target.1 as f64 {
                o = [o[0].min(x), o[1].min(y), o[2].max(x), o[3].max(y)];
                any = true;
            }
        }
    }
    any.then_some(o)
}

fn iou(a: [f64; 4], b: [f64; 4]) -> f64 {
    let iw = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let ih = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let i = iw * ih;
    i / ((a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - i)
}

/// An independent YOLO reader: (class, numbers) per line, every value checked.
fn read_yolo(path: &Path) -> Vec<(usize, Vec<f64>)> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .map(|l| {
            let mut it = l.split(' ');
            let c: usize = it.next().unwrap().parse().unwrap();
            let v: Vec<f64> = it.map(|x| x.parse().unwrap()).collect();
            assert!(
                v.len() == 4 || (v.len() >= 6 && v.len() % 2 == 0),
                "{path:?}: {l}"
            );
            assert!(v.iter().all(|x| (0.0..=1.0).contains(x)), "{path:?}: {l}");
            (c, v)
        })
        .collect()
}

fn yolo_box(v: &[f64], size: (usize, usize)) -> [f64; 4] {
    let (w, h) = (size.0 as f64, size.1 as f64);
    [
        (v[0] - v[2] / 2.0) * w,
        (v[1] - v[3] / 2.0) * h,
        (v[0] + v[2] / 2.0) * w,
        (v[1] + v[3] / 2.0) * h,
    ]
}

fn size_of(p: &Path) -> (usize, usize) {
    let i = image::image_dimensions(p).unwrap();
    (i.0 as usize, i.1 as usize)
}

/// Boxes on a grid over the middle of a frame, as YOLO lines.
fn grid_labels(n: usize) -> String {
    let mut t = String::new();
    for i in 0..n {
        for j in 0..n {
            let cx = 0.25 + 0.5 * (i as f64 + 0.5) / n as f64;
            let cy = 0.25 + 0.5 * (j as f64 + 0.5) / n as f64;
            t.push_str(&format!("{} {cx:.4} {cy:.4} 0.08 0.06\n", (i + j) % 3));
        }
    }
    t
}

fn write_report(path: &Path, h: Mat, th: (usize, usize), rgb: (usize, usize), reg: &str) {
    let v = serde_json::json!({
        "homography": h, "registration": reg,
        "reprojection_error_px": {"rms": 0.5, "median": 0.4},
        "inputs": {"src": "none.png", "dst": "none.png", "src_size": [th.0, th.1],
                   "dst_size": [rgb.0, rgb.1]},
    });
    std::fs::write(path, serde_json::to_string_pretty(&v).unwrap()).unwrap();
}

fn mug() -> PathBuf {
    PathBuf::from(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/assets/pairs/flir_mug/thermal.jpg"
    ))
}

/// `irfuse temps` of a file as rows of °C.
fn temps_csv(file: &Path, dir: &Path) -> Vec<Vec<f64>> {
    let csv = dir.join("temps.csv");
    assert_eq!(
        irfuse(&["temps", s(file), "-o", s(&csv)]).status.code(),
        Some(0)
    );
    std::fs::read_to_string(&csv)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(|v| v.trim().parse().unwrap()).collect())
        .collect()
}

fn read_data_yaml(p: &Path) -> (BTreeMap<String, String>, BTreeMap<usize, String>) {
    let mut keys = BTreeMap::new();
    let mut names = BTreeMap::new();
    let mut in_names = false;
    for l in std::fs::read_to_string(p).unwrap().lines() {
        if l.starts_with('#') || l.trim().is_empty() {
            continue;
        }
        if let Some(rest) = l.strip_prefix("  ") {
            assert!(in_names, "{l}");
            let (k, v) = rest.split_once(": ").unwrap();
            names.insert(k.parse().unwrap(), v.trim_matches('\'').to_string());
            continue;
        }
        let (k, v) = l.split_once(':').unwrap();
        in_names = k == "names";
        keys.insert(k.to_string(), v.trim().trim_matches('\'').to_string());
    }
    (keys, names)
}

mod boxes;
mod runs;
