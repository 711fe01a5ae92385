//! Unit tests of the dense registration's entry points (kept apart so that `mod.rs` stays the
//! method).
use super::*;

fn scene(w: usize, h: usize, seed: u64) -> Gray8 {
    rectangles(w, h, seed, 25, 3)
}

/// A pure translation by (`tx`, `ty`).
fn shift(tx: f64, ty: f64) -> Homography {
    Homography::new(1.0, 0.0, tx, 0.0, 1.0, ty, 0.0, 0.0, 1.0)
}

/// The defaults with the confidence and margin gates off: these tests measure accuracy (the
/// gates are exercised by the cross-modal tests).
fn ungated(model: Motion) -> DenseOptions {
    DenseOptions {
        model,
        min_confidence: 0.0,
        min_margin: 0.0,
        ..DenseOptions::default()
    }
}

/// Mean corner distance of `h` from `truth` over a `w`×`h` source, source px.
fn corner_err(m: &Homography, truth: &Homography, size: (usize, usize)) -> f64 {
    m.corner_error(truth, size, crate::geometry::ErrorUnit::Src)
}

#[test]
fn bad_inputs_are_errors_not_panics() {
    let ok = scene(64, 48, 1);
    let tiny = Gray8::new(3, 5);
    let o = DenseOptions::default();
    assert_eq!(
        register_dense(&tiny, &ok, None, &o).unwrap_err().kind,
        FailureKind::InvalidInput
    );
    assert_eq!(
        register_dense(&ok, &Gray8::new(0, 0), None, &o)
            .unwrap_err()
            .kind,
        FailureKind::InvalidInput
    );
    let nan = Homography::from_matrix(nalgebra::Matrix3::from_element(f64::NAN));
    assert_eq!(
        register_dense(&ok, &ok, Some(&nan), &o).unwrap_err().kind,
        FailureKind::InvalidInput
    );
    let zero = Homography::from_matrix(nalgebra::Matrix3::zeros());
    assert!(register_dense(&ok, &ok, Some(&zero), &o).is_err());
    let bad_hint = DenseOptions {
        scale_hint: Some(f64::NAN),
        ..o.clone()
    };
    assert!(register_dense(&ok, &ok, None, &bad_hint).is_err());
}

#[test]
fn flat_images_fail_without_panicking() {
    let flat = Gray8::from_vec(64, 48, vec![100; 64 * 48]);
    let r = register_dense(&flat, &flat, None, &DenseOptions::default());
    assert!(r.is_err());
    let r = register_dense(
        &flat,
        &flat,
        Some(&Homography::identity()),
        &DenseOptions::default(),
    );
    assert!(r.is_err());
}

#[test]
fn recovers_a_small_shift_from_identity() {
    let big = scene(120, 90, 7);
    // src = big moved by (3, -2): src(p) = big(p + t), so H maps src p to p + t.
    let (w, h) = (100, 70);
    let src = big.crop(13, 8, w, h);
    let init = shift(10.0, 10.0);
    let opts = ungated(Motion::Homography);
    let r = register_dense(&src, &big, Some(&init), &opts).unwrap();
    let truth = shift(13.0, 8.0);
    let e = corner_err(&r.homography, &truth, (w, h));
    assert!(e < 0.5, "error {e}: {}", r.note);
    assert!(r.similarity > r.initial_similarity);
}

#[test]
fn a_bounded_refinement_never_leaves_the_rigs_maps() {
    // The truth is 3.6 px from the prior; a prior bound of 1.5% of the footprint (1.5 px)
    // puts it outside. Free, the refinement walks to it; bounded, it stays inside.
    let big = scene(120, 90, 7);
    let (w, h) = (100, 70);
    let src = big.crop(13, 8, w, h);
    let prior = shift(10.0, 5.0);
    let opts = DenseOptions::default();
    let bounds = plausible::Bounds {
        prior_move: 0.015,
        ..opts.bounds
    };
    let region = refine::Region {
        reference: plausible::Reference {
            scale: None,
            prior: Some(prior),
            hint_start: None,
        },
        bounds,
        src: (w, h),
    };
    let engine = crate::backend::CpuBackend;
    let side = 64;
    let free = refine::refine_level(&engine, &src, &big, &prior, side, &opts, None).unwrap();
    let kept =
        refine::refine_level(&engine, &src, &big, &prior, side, &opts, Some(&region)).unwrap();
    let truth = shift(13.0, 8.0);
    let err = |m: &Homography| corner_err(m, &truth, (w, h));
    assert!(
        err(&free.homography) < 1.0,
        "free {} {}",
        err(&free.homography),
        free.iterations
    );
    assert!(region.holds(&kept.homography), "{:?}", kept.homography);
    assert!(err(&kept.homography) > 1.5);
    // It still climbed as far as the region lets it.
    assert!(
        kept.similarity > refine::similarity_at(&engine, &src, &big, &prior, side, &opts).unwrap()
    );
}

#[test]
fn the_affine_model_keeps_the_perspective_entries() {
    let big = scene(120, 90, 3);
    let (w, h) = (100, 70);
    let src = big.crop(12, 9, w, h);
    let init = shift(10.0, 10.0);
    let opts = ungated(Motion::Affine);
    let r = register_dense(&src, &big, Some(&init), &opts).unwrap();
    assert_eq!((r.homography[(2, 0)], r.homography[(2, 1)]), (0.0, 0.0));
    let truth = shift(12.0, 9.0);
    let e = corner_err(&r.homography, &truth, (w, h));
    assert!(e < 0.5, "error {e}: {}", r.note);
}

#[test]
fn an_optimum_whose_second_criterion_peaks_elsewhere_is_refused() {
    let at = |level_px: f64| crosscheck::CrossCheck {
        nmi: 1.03,
        null_mean: 1.0,
        null_max: 1.02,
        z: 4.0,
        peak_offset_px: 1.2 * level_px,
        peak_offset_level_px: level_px,
    };
    let bound = plausible::DEFAULT_MAX_NMI_PEAK_LEVEL_PX;
    // At the optimum or one grid step away (diagonals too) it stands.
    for ok in [0.0, 1.0, std::f64::consts::SQRT_2] {
        assert_eq!(crosscheck::peak_refusal(&at(ok), bound), None, "{ok}");
    }
    // Two steps, or the √5 of the tuning part's low-texture false claims, is refused.
    for far in [2.0, 5f64.sqrt(), f64::NAN] {
        let why = crosscheck::peak_refusal(&at(far), bound).expect("refused");
        assert!(why.contains("second criterion"), "{why}");
    }
    // 0 turns the gate off.
    assert_eq!(crosscheck::peak_refusal(&at(5.0), 0.0), None);
}

#[test]
fn the_ladder_still_recovers_a_perspective_map() {
    // Similarity at the coarse levels (the default), homography at the finest: the perspective
    // and anisotropy the coarse levels leave out are found at the finest.
    let big = scene(140, 110, 11);
    let (w, h) = (100, 70);
    let truth = Homography::new(1.03, 0.02, 14.0, -0.015, 0.99, 11.0, 2e-4, -1.5e-4, 1.0);
    // src(p) = big(truth(p)): the warp's map goes from output pixels to input pixels.
    let (src, _) = crate::cpu::warp::warp_bilinear(&big, &truth.to_f32().unwrap(), w, h);
    let init = shift(12.0, 12.0);
    let opts = ungated(Motion::Homography);
    assert_eq!(opts.coarse_model, Motion::Similarity);
    let r = register_dense(&src, &big, Some(&init), &opts).unwrap();
    let e = corner_err(&r.homography, &truth, (w, h));
    assert!(e < 0.5, "error {e}: {}", r.note);
}

#[test]
fn the_similarity_model_steps_only_along_a_similarity() {
    let big = scene(120, 90, 3);
    let (w, h) = (100, 70);
    let src = big.crop(12, 9, w, h);
    let init = Homography::new(1.01, 0.0, 10.0, 0.0, 1.01, 10.0, 0.0, 0.0, 1.0);
    let opts = ungated(Motion::Similarity);
    let r = register_dense(&src, &big, Some(&init), &opts).unwrap();
    let m = r.homography;
    assert_eq!((m[(2, 0)], m[(2, 1)]), (0.0, 0.0));
    // Equal axis scales, opposite shears (up to the levels' rounding of their sizes).
    assert!((m[(0, 0)] - m[(1, 1)]).abs() < 2e-3, "{m:?}");
    assert!((m[(0, 1)] + m[(1, 0)]).abs() < 2e-3, "{m:?}");
    let truth = shift(12.0, 9.0);
    let e = corner_err(&m, &truth, (w, h));
    assert!(e < 0.5, "error {e}: {}", r.note);
}

#[test]
fn a_frame_smaller_than_the_finest_level_must_stand_out_more() {
    // Off by default: every size gets the same gates.
    assert_eq!(confidence::small_frame(&DenseOptions::default(), 100), None);
    // The value measured in docs/CROSSMODAL.md ("Small frames").
    let o = DenseOptions {
        small_frame_confidence: 5.0 / 3.0,
        ..DenseOptions::default()
    };
    assert_eq!(o.finest_side, 256);
    // The designed finest level or larger: no further gate.
    for side in [256, 257, 640] {
        assert_eq!(confidence::small_frame(&o, side), None, "{side}");
    }
    // A 160×120 flight frame: a confidence of 6, or a margin of 0.24.
    let g = confidence::small_frame(&o, 160).expect("a small frame");
    assert!(
        (g.confidence - 6.0).abs() < 1e-9 && (g.margin - 0.24).abs() < 1e-9,
        "{g:?}"
    );
    assert!(g.passes(6.0, 0.15));
    assert!(g.passes(5.1, 0.24));
    assert!(!g.passes(5.9, 0.23));
    // Smaller never needs less.
    let (mut c, mut m) = (0.0, 0.0);
    for side in (8..=255).rev() {
        let g = confidence::small_frame(&o, side).unwrap();
        assert!(g.confidence >= c && g.margin >= m, "{side}: {g:?}");
        (c, m) = (g.confidence, g.margin);
    }
    // Switched off, or the confidence gate itself off: none.
    let flat = DenseOptions {
        small_frame_confidence: 0.0,
        ..o.clone()
    };
    assert_eq!(confidence::small_frame(&flat, 100), None);
    let off = DenseOptions {
        min_confidence: 0.0,
        ..o.clone()
    };
    assert_eq!(confidence::small_frame(&off, 100), None);

    // A 100×70 frame of blocks registered exactly: the far alignments still overlap blocks, so
    // its confidence is modest, but its margin clears the raised one; the note says so.
    let big = scene(120, 90, 7);
    let src = big.crop(13, 8, 100, 70);
    let init = shift(10.0, 10.0);
    let g = confidence::small_frame(&o, 100).unwrap();
    let r = register_dense(&src, &big, Some(&init), &o).unwrap();
    assert!(corner_err(&r.homography, &shift(13.0, 8.0), (100, 70)) < 0.5);
    assert!(r.margin >= g.margin, "{}", r.note);
    assert!(
        r.note
            .contains("a 100 px frame: confidence 7.60 or margin 0.384"),
        "{}",
        r.note
    );
    // Asked for a margin it does not reach (and a confidence above its own), it is refused, saying why.
    let strict = DenseOptions {
        min_margin: r.margin / g.margin * o.min_margin * 1.01,
        small_frame_confidence: (r.confidence + 1.0 - o.min_confidence) / (256.0 / 100.0 - 1.0),
        ..o.clone()
    };
    let e = register_dense(&src, &big, Some(&init), &strict).unwrap_err();
    assert_eq!(e.kind, FailureKind::LowConfidence);
    assert!(
        e.reason
            .contains("does not stand out enough for a 100 px frame"),
        "{}",
        e.reason
    );
}

#[test]
fn the_backward_check_refuses_contradicted_claims_and_backs_near_refusals() {
    use super::backward::{verdict, Backward, Verdict};
    let b = Backward {
        guard_px: 3.0,
        backing_px: 1.0,
        backing_min_confidence: 4.5,
        backing_min_margin: 0.12,
    };
    // A claim stands where the backward registration agrees or claims nothing; two confident
    // answers farther apart than the guard (or a backward map with no inverse) cannot both hold.
    assert_eq!(verdict(&b, true, true, 2.9), Verdict::Stands);
    assert_eq!(verdict(&b, true, false, 50.0), Verdict::Stands);
    assert_eq!(verdict(&b, true, true, 3.1), Verdict::Contradicted);
    assert_eq!(
        verdict(&b, true, true, f64::INFINITY),
        Verdict::Contradicted
    );
    assert_eq!(verdict(&b, true, true, f64::NAN), Verdict::Contradicted);
    assert_eq!(verdict(&Backward::OFF, true, true, 50.0), Verdict::Stands);
    // A near refusal is backed by a backward optimum within the bound, claimed or not.
    assert_eq!(verdict(&b, false, false, 0.9), Verdict::Backed);
    assert_eq!(verdict(&b, false, true, 1.1), Verdict::StaysRefused);
    assert_eq!(verdict(&b, false, true, f64::NAN), Verdict::StaysRefused);
    let no_backing = Backward {
        backing_px: 0.0,
        ..b
    };
    assert_eq!(
        verdict(&no_backing, false, true, 0.0),
        Verdict::StaysRefused
    );

    // End to end, on a crop of blocks registered exactly: asked for a confidence no optimum
    // reaches, the optimum is refused ...
    let big = scene(160, 120, 11);
    let src = big.crop(20, 14, 120, 90);
    let (init, truth) = (shift(17.0, 12.0), shift(20.0, 14.0));
    assert!(DenseOptions::default().backward.is_on());
    let strict = DenseOptions {
        min_confidence: 1e3,
        backward: Backward::OFF,
        ..DenseOptions::default()
    };
    let e = register_dense(&src, &big, Some(&init), &strict).unwrap_err();
    assert_eq!(e.kind, FailureKind::LowConfidence);
    let refused = e.partial.expect("the refused optimum");
    assert!(corner_err(&refused.homography, &truth, (120, 90)) < 0.5);
    assert!(!refused.note.contains("backward"), "{}", refused.note);
    // ... backed where the backward registration (which refuses too) lands on it ...
    let backed = DenseOptions {
        backward: Backward {
            backing_min_confidence: 0.0,
            backing_min_margin: 0.0,
            ..b
        },
        ..strict.clone()
    };
    let r = register_dense(&src, &big, Some(&init), &backed).expect("backed");
    assert!(corner_err(&r.homography, &truth, (120, 90)) < 0.5);
    assert!(
        r.note
            .contains("backward registration (visible onto thermal) refuses")
            && r.note.contains("backed by the backward optimum"),
        "{}",
        r.note
    );
    // ... not where its confidence is under the backing's floor (the backward registration, run
    // beside it, is left unused and unsaid) ...
    let floor = DenseOptions {
        backward: Backward {
            backing_min_confidence: refused.confidence + 1.0,
            ..backed.backward
        },
        ..strict.clone()
    };
    let e = register_dense(&src, &big, Some(&init), &floor).unwrap_err();
    assert!(!e.partial.unwrap().note.contains("backward"));
    // ... and never after a global search, where nothing of the rig places either optimum.
    let searched = DenseOptions {
        search: true,
        ..backed.clone()
    };
    let e = register_dense(&src, &big, None, &searched).unwrap_err();
    assert!(e.partial.map_or(true, |p| !p.note.contains("backward")));
    // With the usual gates a claim stands when the backward registration claims the same map.
    let guarded = DenseOptions {
        backward: b,
        ..DenseOptions::default()
    };
    let r = register_dense(&src, &big, Some(&init), &guarded).expect("claimed");
    assert!(corner_err(&r.homography, &truth, (120, 90)) < 0.5);
    assert!(
        r.note
            .contains("backward registration (visible onto thermal) claims"),
        "{}",
        r.note
    );
}

#[test]
fn a_backward_run_stops_once_its_answer_is_not_wanted() {
    use std::sync::atomic::AtomicBool;
    let big = scene(160, 120, 11);
    let src = big.crop(20, 14, 120, 90);
    let init = shift(17.0, 12.0);
    let opts = DenseOptions::default();
    // Told to stop, a run ends at its first start with no optimum to judge.
    let stop = AtomicBool::new(true);
    let e = super::register_one(
        &crate::backend::CpuBackend,
        &src,
        &big,
        Some(&init),
        &opts,
        Some(&stop),
    )
    .err()
    .expect("stopped");
    assert!(
        e.partial.is_none() && e.reason.contains("stopped"),
        "{}",
        e.reason
    );
    // A refusal the backing cannot lift (its confidence under the floor) and a claim: the same
    // outcome, bit for bit, whether the backward run went beside the forward one (two threads:
    // stopped or dropped) or after it (one thread: not run at all).
    let refusing = DenseOptions {
        min_confidence: 1e3,
        backward: super::backward::Backward {
            backing_min_confidence: 1e3,
            ..super::backward::Backward::DEFAULT
        },
        ..DenseOptions::default()
    };
    let on = |threads: usize, o: &DenseOptions| {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        pool.install(|| register_dense(&src, &big, Some(&init), o))
    };
    for _ in 0..3 {
        let (a, b) = (on(2, &refusing).unwrap_err(), on(1, &refusing).unwrap_err());
        let (a, b) = (a.partial.unwrap(), b.partial.unwrap());
        assert_eq!(a.homography, b.homography);
        assert!(!a.note.contains("backward") && !b.note.contains("backward"));
        let (a, b) = (on(2, &opts).unwrap(), on(1, &opts).unwrap());
        assert_eq!(a.homography, b.homography);
        assert!(a
            .note
            .contains("backward registration (visible onto thermal) claims"));
        assert_eq!(a.note, b.note);
    }
}

#[test]
fn a_claim_on_a_large_frame_is_polished_and_the_verdict_stays() {
    // A 600×450 source: its finest level is 256 px (2.3 source px per level px), its polish
    // 512 (1.2).
    // Small rectangles: detail that the 256 px level blurs.
    let big = rectangles(680, 520, 11, 600, 30);
    let (w, h) = (600, 450);
    let src = big.crop(37, 29, w, h);
    let truth = shift(37.0, 29.0);
    let init = shift(33.0, 33.0);
    let off = DenseOptions {
        polish_side: 0,
        ..DenseOptions::default()
    };
    let on = DenseOptions::default();
    let a = register_dense(&src, &big, Some(&init), &off).unwrap();
    let b = register_dense(&src, &big, Some(&init), &on).unwrap();
    assert!(!a.note.contains("polished"), "{}", a.note);
    assert!(b.note.contains("polished at 512 px"), "{}", b.note);
    // Every measure of the verdict is the finest level's.
    assert_eq!(
        (a.similarity, a.confidence, a.margin, a.nmi_z, a.agree),
        (b.similarity, b.confidence, b.margin, b.nmi_z, b.agree)
    );
    let (ea, eb) = (
        corner_err(&a.homography, &truth, (w, h)),
        corner_err(&b.homography, &truth, (w, h)),
    );
    // Measured 0.049 px at the finest level, 0.018 polished (same-modality rectangles are an
    // easy scene; on the cross-modal set's large frames the polish takes 0.2 px off the median).
    assert!(eb < 0.6 * ea && eb < 0.05, "finest {ea}, polished {eb}");

    // A refusal is not polished: the same frame onto another scene.
    let other = scene(680, 520, 12);
    let f = register_dense(&src, &other, Some(&init), &on).unwrap_err();
    let p = f.partial.expect("an optimum was judged");
    assert!(!p.note.contains("polished"), "{}", p.note);
}
