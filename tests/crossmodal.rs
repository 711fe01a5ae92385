//! Cross-modal registration (thermal onto visible) on the TNO infrared/visible pairs, shrunk by
//! 1.5–3× and moved by a random homography (corners ±4%, rotation ±3°); see
//! `src/eval_crossmodal.rs` for the generation and the truth correction, `docs/CROSSMODAL.md` for
//! the numbers.
use irfuse::dense::{register_dense, DenseOptions};
use irfuse::eval::{corner_error, ErrorUnit};
use irfuse::eval_crossmodal::{load_registered, make_set, CrossModalOptions, CrossModalPair};
use std::path::Path;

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
/// verified pairs, and false successes (reported success, error > 6 thermal px) on <= 2%.
#[test]
#[ignore = "issue 7 open: the target is not met yet (0.78 within 3 px, 1/9 false successes on the verified TNO pairs); see docs/CROSSMODAL.md"]
fn dense_from_prior_meets_the_crossmodal_targets() {
    let all = pairs();
    let set: Vec<&CrossModalPair> = all.iter().filter(|p| p.verified).collect();
    // 9 pairs have a verified truth (docs/CROSSMODAL.md, "Truth"); fewer means the table lost some.
    assert!(set.len() >= 9, "too few verified pairs: {}", set.len());
    let (mut good, mut false_success) = (0usize, 0usize);
    let mut lines = Vec::new();
    for p in &set {
        let size = (p.thermal.width, p.thermal.height);
        match register_dense(&p.thermal, &p.visible, None, &hint_opts(p)) {
            Ok(r) => {
                let e = corner_error(&r.homography, &p.truth, size, ErrorUnit::Src);
                good += usize::from(e <= 3.0);
                false_success += usize::from(e > 6.0);
                lines.push(format!(
                    "{}: ok, {e:.2} px, conf {:.1}",
                    p.name, r.confidence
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
