//! Cross-modal registration (thermal onto visible) on the TNO infrared/visible pairs, shrunk by
//! 1.5–3× and moved by a random homography (corners ±4%, rotation ±3°); see
//! `src/eval/crossmodal.rs` for the generation and the truth correction, `docs/CROSSMODAL.md` for
//! the numbers.
use irfuse::eval::crossmodal::{load_registered, make_set, CrossModalOptions, CrossModalPair};
use irfuse::eval::ErrorUnit;
use irfuse::register::dense::{register_dense, DenseOptions};
use std::path::Path;

use crate::common;

const TNO: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/ivf/tno");

fn pairs() -> Vec<CrossModalPair> {
    let reg = load_registered(Path::new(TNO)).expect("TNO pairs missing");
    assert_eq!(reg.len(), 25, "expected the 25 TNO pairs");
    make_set(&reg, &CrossModalOptions::default())
}

/// Dense registration from the calibration-style prior (centred scaling by the known ratio).
fn hint_opts(p: &CrossModalPair) -> DenseOptions {
    DenseOptions {
        search: false,
        scale_hint: Some(p.shrink),
        ..DenseOptions::default()
    }
}

/// The targets, asserted as stated: mean corner error <= 3 thermal px on >= 90% of the
/// verified pairs, and false successes (reported success, error > 6 thermal px) on <= 2%. Two
/// draws of the shrink and homography per pair (18 registrations), so that one lucky draw per
/// pair cannot carry it.
#[test]
fn dense_from_prior_meets_the_crossmodal_targets() {
    let reg = load_registered(Path::new(TNO)).expect("TNO pairs missing");
    let all = make_set(
        &reg,
        &CrossModalOptions {
            draws: 2,
            ..CrossModalOptions::default()
        },
    );
    let set: Vec<&CrossModalPair> = all.iter().filter(|p| p.verified).collect();
    // 9 pairs have a verified truth (docs/CROSSMODAL.md, "Truth"); fewer means the table lost some.
    assert!(set.len() >= 18, "too few verified pairs: {}", set.len());
    let (mut good, mut false_success) = (0usize, 0usize);
    let (mut hops_fine, mut hops_tried) = (0usize, 0usize);
    let mut lines = Vec::new();
    for p in &set {
        let size = (p.thermal.width, p.thermal.height);
        match register_dense(&p.thermal, &p.visible, None, &hint_opts(p)) {
            Ok(r) => {
                let (f, t) = hop_counts(&r.note);
                (hops_fine, hops_tried) = (hops_fine + f, hops_tried + t);
                let e = r.homography.corner_error(&p.truth, size, ErrorUnit::Src);
                good += usize::from(e <= 3.0);
                false_success += usize::from(e > 6.0);
                lines.push(format!(
                    "{}: ok, {e:.2} px, conf {:.1}, margin {:.3}",
                    p.name, r.confidence, r.margin
                ));
            }
            Err(f) => lines.push(format!("{}: failed ({})", p.name, f.reason)),
        }
    }
    let n = set.len() as f64;
    let (rate, fs) = (good as f64 / n, false_success as f64 / n);
    assert!(
        rate >= 0.9 && fs <= 0.02,
        "correct@3 {rate:.2} (need 0.90), false-success {fs:.3} (max 0.02):\n{}",
        lines.join("\n")
    );
    // A hop that falls back into a basin already refined stops at the middle level. Measured on
    // these 18 registrations: 17 of 144 hops go on to the finest level; 64 of 144 when the
    // early stop compared a middle-level optimum with finest-level ones.
    eprintln!("hops refined at the finest level: {hops_fine} of {hops_tried}");
    assert!(hops_tried >= 8 * good, "{hops_tried} hops for {good} pairs");
    assert!(
        4 * hops_fine <= hops_tried,
        "{hops_fine} of {hops_tried} hops refined at the finest level"
    );
}

/// "K of N hops refined at the finest level" from a dense note, as (K, N).
fn hop_counts(note: &str) -> (usize, usize) {
    let head = note
        .split(" hops refined at the finest level")
        .next()
        .expect("split yields a first part");
    let mut words = head.rsplit(' ');
    let n = words.next().and_then(|w| w.parse().ok());
    let of = words.next();
    let k = words.next().and_then(|w| w.parse().ok());
    match (k, of, n) {
        (Some(k), Some("of"), Some(n)) => (k, n),
        _ => panic!("no hop count in the note: {note}"),
    }
}

/// Honest failure: a thermal frame against the visible frame of another scene has no right
/// answer, so every reported success is a false one.
#[test]
fn wrong_scene_pairs_are_reported_as_failures() {
    let all = pairs();
    let mut accepted = Vec::new();
    for (i, p) in all.iter().enumerate() {
        let other = &all[(i + 12) % all.len()];
        if let Ok(r) = register_dense(&p.thermal, &other.visible, None, &hint_opts(p)) {
            accepted.push(format!(
                "{} onto {}: conf {:.1}",
                p.name, other.name, r.confidence
            ));
        }
    }
    let rate = accepted.len() as f64 / all.len() as f64;
    assert!(rate <= 0.02, "false-success rate {rate:.3}: {accepted:?}");
}

/// A generated pair written as PNGs: (thermal path, visible path, pair).
fn write_pair(dir: &Path, p: &CrossModalPair, visible: &irfuse::image::Gray8) -> (String, String) {
    let (t, v) = (dir.join("thermal.png"), dir.join("visible.png"));
    image::GrayImage::from_raw(
        p.thermal.width as u32,
        p.thermal.height as u32,
        p.thermal.data.clone(),
    )
    .unwrap()
    .save(&t)
    .unwrap();
    image::GrayImage::from_raw(
        visible.width as u32,
        visible.height as u32,
        visible.data.clone(),
    )
    .unwrap()
    .save(&v)
    .unwrap();
    (t.display().to_string(), v.display().to_string())
}

/// `fuse` on a cross-modal pair: the features fail, the dense path registers it, the report
/// says so with its confidence, and the result is where the truth is.
#[test]
fn fuse_registers_a_crossmodal_pair_densely() {
    let all = pairs();
    let p = all.iter().find(|p| p.name == "07").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (t, v) = write_pair(dir.path(), p, &p.visible);
    let out = dir.path().join("c.png");
    let hint = format!("{}", p.shrink);
    let (code, rep, err) = common::fuse(&[
        "fuse",
        "--thermal",
        &t,
        "--rgb",
        &v,
        "-o",
        out.to_str().unwrap(),
        "--scale-hint",
        &hint,
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(rep["registration"], "dense", "{rep}");
    assert!(out.exists());
    let d = &rep["dense"];
    assert_eq!(d["accepted"], true);
    assert!(d["confidence"].as_f64().unwrap() >= d["threshold"].as_f64().unwrap());
    assert!(rep["registration_note"]
        .as_str()
        .unwrap()
        .contains("features failed"));
    let h: Vec<f64> = rep["homography"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|r| r.as_array().unwrap().iter().map(|v| v.as_f64().unwrap()))
        .collect();
    let h = irfuse::geometry::Homography::from_row_slice(&h);
    let size = (p.thermal.width, p.thermal.height);
    let e = h.corner_error(&p.truth, size, ErrorUnit::Src);
    assert!(e <= 3.0, "error {e} thermal px");
}

/// A thermal frame against another scene: reported as failed, exit 1, no composite; with a prior
/// and `--fallback prior` the prior is used and the report says why.
#[test]
fn fuse_fails_honestly_on_a_wrong_scene() {
    let all = pairs();
    let p = all.iter().find(|p| p.name == "07").unwrap();
    let other = all.iter().find(|q| q.name == "19").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (t, v) = write_pair(dir.path(), p, &other.visible);
    let out = dir.path().join("c.png");
    let hint = format!("{}", p.shrink);
    let (code, rep, err) = common::fuse(&[
        "fuse",
        "--thermal",
        &t,
        "--rgb",
        &v,
        "-o",
        out.to_str().unwrap(),
        "--scale-hint",
        &hint,
    ]);
    assert_eq!(code, 1, "{err}");
    assert_eq!(rep["registration"], "failed", "{rep}");
    assert!(err.contains("dense registration failed"), "{err}");
    assert_eq!(rep["dense"]["accepted"], false);
    assert!(!out.exists());

    let prior = dir.path().join("prior.json");
    let c = irfuse::register::dense::centred_scaling(
        (p.thermal.width, p.thermal.height),
        (other.visible.width, other.visible.height),
        p.shrink,
    );
    let rows: Vec<Vec<f64>> = (0..3)
        .map(|i| (0..3).map(|j| c[(i, j)]).collect())
        .collect();
    std::fs::write(
        &prior,
        serde_json::json!({ "homography": rows }).to_string(),
    )
    .unwrap();
    let (code, rep, err) = common::fuse(&[
        "fuse",
        "--thermal",
        &t,
        "--rgb",
        &v,
        "-o",
        out.to_str().unwrap(),
        "--prior",
        prior.to_str().unwrap(),
        "--fallback",
        "prior",
    ]);
    assert_eq!(code, 0, "{err}");
    assert_eq!(rep["registration"], "prior", "{rep}");
    let note = rep["registration_note"].as_str().unwrap();
    assert!(
        note.contains("dense registration failed") && note.contains("using the"),
        "{note}"
    );
}
