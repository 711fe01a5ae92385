//! The dense registration must not claim a wrong alignment: on the evaluation set's wrong-scene
//! pairs (every fourth one, both parts, one draw) and its low-light and low-texture pairs (every
//! second one; `src/eval/xmodal.rs`), from the scale hint and from the prior off by 3% (and the
//! wrong-scene pairs from a global search too), with the default
//! options, false successes (claimed, > 6 thermal px) stay within 1%, i.e. none on these few
//! dozen registrations; and the pipeline's `auto` path keeps a feature estimate only when the
//! dense registration started from it confirms it.
use irfuse::eval::crossmodal::CrossModalOptions;
use irfuse::eval::xmodal::{load_scenes, make_xmodal_set, XPair, FALSE_SUCCESS_PX};
use irfuse::eval::ErrorUnit;
use irfuse::geometry::Homography;
use irfuse::register::dense::{register_dense, DenseOptions};
use std::path::Path;

use crate::common;

const IVF: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/ivf");

fn set(subsets: &[&str]) -> Vec<XPair> {
    let scenes = load_scenes(
        Path::new(IVF),
        &irfuse::eval::xmodal::extra_corrections().expect("docs/xmodal_truth.txt"),
    )
    .expect("ivf data missing");
    make_xmodal_set(&scenes, &CrossModalOptions::default())
        .into_iter()
        .filter(|p| subsets.contains(&p.subset.as_str()))
        .collect()
}

/// Runs the given start modes; returns (pairs × modes, false successes, claimed, lines).
fn run(pairs: &[XPair], modes: &[&str]) -> (usize, usize, usize, Vec<String>) {
    let (mut n, mut false_success, mut claimed) = (0, 0, 0);
    let mut lines = Vec::new();
    for p in pairs {
        let x = &p.pair;
        for &mode in modes {
            let (init, opts) = match mode {
                "hint" => (
                    None,
                    DenseOptions {
                        search: false,
                        scale_hint: Some(x.shrink),
                        ..DenseOptions::default()
                    },
                ),
                "prior" => (
                    Some(p.prior),
                    DenseOptions {
                        search: false,
                        ..DenseOptions::default()
                    },
                ),
                // Nothing known of the rig: the global search.
                _ => (
                    None,
                    DenseOptions {
                        search: true,
                        ..DenseOptions::default()
                    },
                ),
            };
            n += 1;
            if let Ok(r) = register_dense(&x.thermal, &x.visible, init.as_ref(), &opts) {
                claimed += 1;
                let e = if p.no_truth {
                    f64::INFINITY
                } else {
                    r.homography.corner_error(
                        &x.truth,
                        (x.thermal.width, x.thermal.height),
                        ErrorUnit::Src,
                    )
                };
                if e > FALSE_SUCCESS_PX {
                    false_success += 1;
                    lines.push(format!(
                        "{} {mode}: claimed at {e:.1} px: {}",
                        x.name, r.note
                    ));
                }
            }
        }
    }
    (n, false_success, claimed, lines)
}

#[test]
fn wrong_scene_pairs_are_never_claimed() {
    // Every fourth one (a spread over both parts): the bound is the same and CI time is not.
    let pairs: Vec<XPair> = set(&["wrong-scene"]).into_iter().step_by(4).collect();
    assert!(
        pairs.len() >= 8,
        "too few wrong-scene pairs: {}",
        pairs.len()
    );
    let (n, fs, _, lines) = run(&pairs, &["hint", "prior", "search"]);
    assert!(
        fs as f64 <= 0.01 * n as f64,
        "{fs} of {n} wrong-scene registrations claimed:\n{}",
        lines.join("\n")
    );
}

#[test]
fn night_and_low_light_pairs_claim_no_wrong_alignment() {
    // Every second one of each subset (CI time).
    let pairs: Vec<XPair> = set(&["lowlight", "low-texture"])
        .into_iter()
        .step_by(2)
        .collect();
    assert!(pairs.len() >= 6, "too few night pairs: {}", pairs.len());
    let (n, fs, claimed, lines) = run(&pairs, &["hint", "prior"]);
    assert!(
        fs as f64 <= 0.01 * n as f64,
        "{fs} of {n} night / low-light / low-texture registrations are false successes \
         ({claimed} claimed):\n{}",
        lines.join("\n")
    );
}

/// The pipeline's `auto` path with a scale hint: a feature estimate is kept only when the dense
/// registration started from it passes the dense gates. On the low-texture pair of TNO 10 the
/// features alone claim a homography 41 thermal px off (a false success of the feature path);
/// through `auto` that estimate is refused and nothing wrong is claimed. On the low-texture pair
/// of TNO 07 the features' 1.6 px is confirmed and refined (`features+dense`). Without a rig
/// (no hint, no prior: two photos) the feature estimate stands as it is.
#[test]
fn auto_keeps_a_feature_estimate_only_when_the_dense_registration_confirms_it() {
    use irfuse::pipeline::{RegisterMethod, RegisterOptions};
    use irfuse::report::RegistrationPath;
    let pairs = set(&["low-texture"]);
    let pipeline = irfuse::Pipeline::new(irfuse::BackendChoice::Cpu).unwrap();
    let pair = |name: &str| {
        &pairs
            .iter()
            .find(|p| p.pair.name == name)
            .unwrap_or_else(|| panic!("no pair {name}"))
            .pair
    };
    let err = |x: &irfuse::eval::crossmodal::CrossModalPair, h: &irfuse::geometry::Homography| {
        h.corner_error(
            &x.truth,
            (x.thermal.width, x.thermal.height),
            ErrorUnit::Src,
        )
    };
    let with_hint = |x: &irfuse::eval::crossmodal::CrossModalPair, method| {
        let mut o = RegisterOptions {
            method,
            ..RegisterOptions::default()
        };
        o.dense.scale_hint = Some(x.shrink);
        o
    };

    let wrong = pair("tno/10~lowtexture#0");
    let features = pipeline
        .register(
            &wrong.thermal,
            &wrong.visible,
            &with_hint(wrong, RegisterMethod::Features),
        )
        .expect("the features claim this pair");
    assert!(err(wrong, &features.homography) > FALSE_SUCCESS_PX);
    match pipeline.register(
        &wrong.thermal,
        &wrong.visible,
        &with_hint(wrong, RegisterMethod::Auto),
    ) {
        Ok(r) => assert!(
            err(wrong, &r.homography) <= 3.0,
            "auto claimed {:.1} px ({:?})",
            err(wrong, &r.homography),
            r.path
        ),
        Err(f) => assert!(f.reason.contains("not confirmed"), "{}", f.reason),
    }

    let right = pair("tno/07~lowtexture#0");
    let r = pipeline
        .register(
            &right.thermal,
            &right.visible,
            &with_hint(right, RegisterMethod::Auto),
        )
        .expect("confirmed");
    assert_eq!(r.path, RegistrationPath::FeaturesDense);
    assert!(
        err(right, &r.homography) <= 1.0,
        "{:.2} px",
        err(right, &r.homography)
    );
    let bare = pipeline
        .register(&right.thermal, &right.visible, &RegisterOptions::default())
        .expect("the features alone");
    assert_eq!(bare.path, RegistrationPath::Features);

    // `--register features --dense-refine`: the same dense run refines a feature success and
    // keeps it only when confident; a refused refinement leaves the features as they were.
    let refine = |x: &irfuse::eval::crossmodal::CrossModalPair| RegisterOptions {
        dense_refine: true,
        ..with_hint(x, RegisterMethod::Features)
    };
    let r = pipeline
        .register(&right.thermal, &right.visible, &refine(right))
        .expect("refined");
    assert_eq!(r.path, RegistrationPath::FeaturesDense);
    assert!(err(right, &r.homography) <= 1.0);
    let r = pipeline
        .register(&wrong.thermal, &wrong.visible, &refine(wrong))
        .expect("the features stand");
    assert_eq!(r.path, RegistrationPath::Features);
    assert_eq!(r.homography, features.homography);
    assert!(
        r.note
            .as_deref()
            .is_some_and(|n| n.contains("dense refinement not kept")),
        "{:?}",
        r.note
    );
}

/// On small frames the finest level's 8 parameters can settle in a bent basin while the
/// similarity through it scores higher; the homography refined from that similarity then
/// competes (`register/dense/through.rs`). Frames 2 and 8 of the tests' rig over TNO 10 in
/// daylight (160×120 thermal) were claimed 9.3 thermal px off the truth (perspective 22–24%)
/// before; the similarity through those optima lay 0.6–0.7 px from it. Since the scale bound is
/// 8% (15% before) frame 8's backward registration claims a map 9.4 px from the forward one, so
/// the pair is refused at the default: frame 8 is checked at the old bound too, and at the
/// default nothing wrong may be claimed.
#[test]
fn the_similarity_through_a_bent_optimum_competes_with_it() {
    let row = irfuse::eval::crossmodal::TNO_TRUTH
        .iter()
        .find(|r| r.0 == "10")
        .expect("TNO pair 10");
    let tmp = tempfile::tempdir().unwrap();
    let f = common::rig_flight::write_rig_flight(
        tmp.path(),
        &common::rig_flight::RigFlightSpec::standard(
            Path::new(IVF).join("tno/ir/10.png"),
            Path::new(IVF).join("tno/vi/10.png"),
            20,
            false,
            row.1,
        ),
    );
    let truth = Homography::from_rows(&f.truth);
    for (k, scale_bound) in [(2, None), (8, Some("0.15")), (8, None)] {
        let (rgb, thermal) = (
            f.rgb.join(format!("V_{k:05}.png")),
            f.thermal.join(format!("T_{k:05}.png")),
        );
        let composite = tmp
            .path()
            .join(format!("c{k}_{}.png", scale_bound.unwrap_or("default")));
        let mut args = vec![
            "fuse",
            "--register",
            "dense",
            "--scale-hint",
            "1.8",
            "--max-hint-move",
            "0.15",
            "--rgb",
            rgb.to_str().unwrap(),
            "--thermal",
            thermal.to_str().unwrap(),
            "-o",
            composite.to_str().unwrap(),
        ];
        if let Some(b) = scale_bound {
            args.extend(["--max-scale-change", b]);
        }
        let (code, r, err) = common::fuse(&args);
        if k == 8 && scale_bound.is_none() {
            assert_ne!(code, 0, "frame 8 at the default: {r}");
            assert!(
                err.contains("backward registration") && !composite.exists(),
                "{err}"
            );
            continue;
        }
        assert_eq!(code, 0, "{err}");
        let note = r["registration_note"].as_str().unwrap_or("");
        assert_eq!(r["registration"], "dense", "frame {k}: {note}");
        let rows: [[f64; 3]; 3] = serde_json::from_value(r["homography"].clone()).unwrap();
        let e = Homography::from_rows(&rows).corner_error(&truth, f.thermal_size, ErrorUnit::Src);
        assert!(e <= 3.0, "frame {k}: {e:.2} thermal px off; {note}");
        assert!(note.contains("refined from"), "frame {k}: {note}");
    }
}

/// On a low-texture crop of TNO 14 the coarse levels drift from the hint's scale to one 8.5%
/// below it, and the finest level keeps that basin, 13 thermal px from the truth (refused, for
/// too small a margin). Inside the rig's scale bound (8% since 2026-12-25, 15% before) the
/// refinement cannot follow the drift and the truth's basin wins.
#[test]
fn the_scale_bound_keeps_a_low_texture_crop_out_of_a_drifted_basin() {
    let pairs = set(&["low-texture"]);
    let x = &pairs
        .iter()
        .find(|p| p.pair.name == "tno/14~lowtexture#0")
        .expect("the TNO 14 low-texture pair")
        .pair;
    let hint = |scale_bound: f64| {
        let mut o = DenseOptions {
            search: false,
            scale_hint: Some(x.shrink),
            ..DenseOptions::default()
        };
        o.bounds.scale = scale_bound;
        register_dense(&x.thermal, &x.visible, None, &o)
    };
    let err = |h: &Homography| {
        h.corner_error(
            &x.truth,
            (x.thermal.width, x.thermal.height),
            ErrorUnit::Src,
        )
    };
    let r = hint(irfuse::register::dense::plausible::DEFAULT_BOUNDS.scale).expect("claimed");
    assert!(
        err(&r.homography) <= 3.0,
        "{:.2} px: {}",
        err(&r.homography),
        r.note
    );
    match hint(0.15) {
        Ok(r) => panic!("claimed at the old bound, {:.2} px", err(&r.homography)),
        Err(f) => {
            let p = f.partial.expect("an optimum was judged");
            assert!(err(&p.homography) > 6.0, "{:.2} px", err(&p.homography));
        }
    }
}
