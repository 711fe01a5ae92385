//! The rig consensus (`irfuse::register::rig`): outliers rejected, spread computed, H(d) fitted
//! when distances vary; and the flight evidence a model can be chosen by
//! (`irfuse::register::flight_evidence`).
use crate::common;

use irfuse::geometry::Homography;
use irfuse::register::rig::*;
use irfuse::rng::SplitMix64;

const SIZE: (usize, usize) = (160, 120);

/// A rig of scale 2 at distance `d`: the RGB camera 0.1 m beside the thermal one, 1000 px
/// focal length, so the parallax shift is 100/d RGB px.
fn rig_at(d: Option<f64>) -> Homography {
    let tx = 20.0 + d.map_or(0.0, |d| 100.0 / d);
    Homography::new(2.0, 0.0, tx, 0.0, 2.0, 10.0, 0.0, 0.0, 1.0)
}

/// `h` with its corners moved by up to `px` RGB px (seeded).
fn jitter(h: &Homography, px: f64, r: &mut SplitMix64) -> Homography {
    let mut c = corners_of(h, SIZE).unwrap();
    for p in c.iter_mut() {
        p[0] += px * (2.0 * r.next_f64() - 1.0);
        p[1] += px * (2.0 * r.next_f64() - 1.0);
    }
    homography_of(&c, SIZE).unwrap()
}

fn sample(i: usize, h: Homography, d: Option<f64>) -> RigSample {
    RigSample {
        id: format!("p{i}"),
        h,
        distance_m: d,
    }
}

#[test]
fn outliers_are_rejected_and_the_spread_is_the_inliers() {
    let mut r = SplitMix64::new(3);
    let truth = rig_at(None);
    let mut s: Vec<RigSample> = (0..10)
        .map(|i| sample(i, jitter(&truth, 1.0, &mut r), None))
        .collect();
    // Seven wrong claims, scattered (a third of them more than the inliers' share would allow
    // a mean to survive): 20-80 px away.
    for k in 0..7 {
        let mut h = rig_at(None).matrix();
        h[(0, 2)] += 40.0 + 20.0 * k as f64 * if k % 2 == 0 { 1.0 } else { -1.0 };
        h[(1, 1)] *= 1.0 + 0.05 * k as f64;
        s.push(sample(10 + k, Homography::from_matrix(h), None));
    }
    let m = consensus(&s, SIZE, &ConsensusOptions::default()).unwrap();
    assert_eq!((m.inliers, m.samples), (10, 17));
    assert!(m.corners_c1.is_none());
    let err = m.distance_px(&truth, None);
    assert!(err < 0.5, "model {err} thermal px from the rig");
    // Corner jitter of ±1 RGB px is at most 0.5 thermal px per corner at scale 2.
    assert!(m.spread.max_px <= 0.5 + 1e-9 && m.spread.max_px > 0.0);
    assert!(m.spread.median_px <= m.spread.max_px && m.spread.rms_px <= m.spread.max_px);
    assert!(m.distance_px(&s[12].h, None) > m.inlier_px);
    m.validate().unwrap();
}

#[test]
fn too_few_agreeing_pairs_make_no_model() {
    let mut s = vec![sample(0, rig_at(None), None), sample(1, rig_at(None), None)];
    assert!(consensus(&s, SIZE, &ConsensusOptions::default()).is_err());
    // Three that agree among twelve scattered: below the share of 30%.
    s.push(sample(2, rig_at(None), None));
    for k in 0..9 {
        let mut h = rig_at(None).matrix();
        h[(1, 2)] += 15.0 * (k + 1) as f64;
        s.push(sample(3 + k, Homography::from_matrix(h), None));
    }
    let e = consensus(&s, SIZE, &ConsensusOptions::default()).unwrap_err();
    assert!(e.to_string().contains("fewer than"), "{e}");
}

#[test]
fn h_of_d_is_fitted_when_the_distance_varies() {
    let mut r = SplitMix64::new(5);
    let mut s = Vec::new();
    for i in 0..12 {
        let d = 5.0 + 2.0 * i as f64;
        s.push(sample(i, jitter(&rig_at(Some(d)), 0.5, &mut r), Some(d)));
    }
    // Two wrong claims.
    let mut h = rig_at(Some(8.0)).matrix();
    h[(1, 2)] += 30.0;
    s.push(sample(20, Homography::from_matrix(h), Some(8.0)));
    s.push(sample(21, rig_at(Some(30.0)), Some(9.0)));
    let m = consensus(&s, SIZE, &ConsensusOptions::default()).unwrap();
    assert!(m.corners_c1.is_some());
    assert_eq!(m.inliers, 12);
    for d in [5.0, 10.0, 27.0] {
        let e = m.distance_px(&rig_at(Some(d)), Some(d));
        assert!(e < 0.5, "H({d}) is {e} thermal px off");
        let e2 =
            m.at(Some(d))
                .corner_error(&rig_at(Some(d)), SIZE, irfuse::geometry::ErrorUnit::Src);
        assert!(e2 < 0.5, "at({d}) is {e2} thermal px off");
    }
    // One H cannot fit these: 20 px of parallax (10 thermal px) between 5 and 27 m.
    let one = consensus(
        &s.iter()
            .cloned()
            .map(|mut x| {
                x.distance_m = None;
                x
            })
            .collect::<Vec<_>>(),
        SIZE,
        &ConsensusOptions::default(),
    );
    assert!(one.is_err() || one.is_ok_and(|m| m.inliers < 12));
    let d = m.reference_distance_m.unwrap();
    assert!((5.0..=27.0).contains(&d));
    m.validate().unwrap();
}

#[test]
fn a_bad_model_is_refused() {
    let s: Vec<RigSample> = (0..4).map(|i| sample(i, rig_at(None), None)).collect();
    let mut m = consensus(&s, SIZE, &ConsensusOptions::default()).unwrap();
    assert_eq!(m.spread.max_px, 0.0);
    m.homography[0][0] = f64::NAN;
    assert!(m.validate().is_err());
    m.homography = [[0.0; 3]; 3];
    assert!(m.validate().is_err());
}

/// Over a low-light flight's frames the true rig homography stands out of the pooled null and
/// most frames back it; the same map moved by 12 RGB px does not; no frames give no evidence;
/// polishing on the flight brings a map a few px off back towards the rig.
#[test]
fn the_flight_backs_the_true_rig_and_not_a_moved_one() {
    use common::rig_flight::{write_rig_flight, RigFlightSpec};
    use irfuse::register::flight_evidence::{pooled, refine_pooled, FlightEvidence};
    let tmp = tempfile::tempdir().unwrap();
    let row = irfuse::eval::crossmodal::TNO_TRUTH
        .iter()
        .find(|r| r.0 == "17")
        .unwrap();
    let f = write_rig_flight(
        tmp.path(),
        &RigFlightSpec::standard(
            common::shared_data("ivf/tno/ir/17.png"),
            common::shared_data("ivf/tno/vi/17.png"),
            8,
            true,
            row.1,
        ),
    );
    let gray = |dir: &std::path::Path| -> Vec<irfuse::image::Gray8> {
        let mut names: Vec<_> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .collect();
        names.sort();
        names
            .iter()
            .map(|p| irfuse::cpu::gray::gray_of(&irfuse::io::read::load_rgb(p).unwrap()))
            .collect()
    };
    let (th, rgb) = (gray(&f.thermal), gray(&f.rgb));
    assert_eq!((th.len(), rgb.len()), (8, 8));
    let frames: Vec<_> = th.iter().zip(&rgb).collect();
    let opts = irfuse::register::dense::DenseOptions::default();
    let truth = Homography::from_rows(&f.truth);
    let moved = Homography::new(1.0, 0.0, 12.0, 0.0, 1.0, -8.0, 0.0, 0.0, 1.0) * truth;
    let cpu = irfuse::backend::CpuBackend;
    let at_truth = pooled(&cpu, &frames, &truth, &opts);
    let at_moved = pooled(&cpu, &frames, &moved, &opts);
    eprintln!("truth {at_truth:?}\nmoved {at_moved:?}");
    assert_eq!(at_truth.frames, 8);
    assert!(
        at_truth.confidence >= 5.0 && at_truth.margin > 0.0,
        "{at_truth:?}"
    );
    assert!(2 * at_truth.backing >= at_truth.frames, "{at_truth:?}");
    assert!(
        at_moved.similarity < at_truth.similarity - 0.05,
        "{at_moved:?}"
    );
    assert!(
        at_moved.confidence < at_truth.confidence - 2.0,
        "{at_moved:?}"
    );
    assert_eq!(pooled(&cpu, &[], &truth, &opts), FlightEvidence::default());

    // Polished on the flight, a map 3 RGB px off comes back towards the rig and scores higher;
    // the corners stay within the bound.
    let near = Homography::new(1.0, 0.0, 2.4, 0.0, 1.0, -1.8, 0.0, 0.0, 1.0) * truth;
    let polished = refine_pooled(&cpu, &frames, &near, &opts, 5.4);
    let err = |h: &Homography| h.corner_error(&truth, SIZE, irfuse::eval::ErrorUnit::Src);
    eprintln!(
        "near {:.2} px, polished {:.2} px",
        err(&near),
        err(&polished)
    );
    assert!(err(&polished) < 0.7 * err(&near), "{:.2}", err(&polished));
    assert!(
        pooled(&cpu, &frames, &polished, &opts).similarity
            > pooled(&cpu, &frames, &near, &opts).similarity
    );
    let moved_by = |h: &Homography| {
        let (a, b) = (
            corners_of(h, SIZE).unwrap(),
            corners_of(&near, SIZE).unwrap(),
        );
        a.iter()
            .zip(&b)
            .map(|(p, q)| (p[0] - q[0]).abs().max((p[1] - q[1]).abs()))
            .fold(0.0, f64::max)
    };
    assert!(moved_by(&polished) <= 5.4 + 1e-9);
    assert_eq!(refine_pooled(&cpu, &[], &near, &opts, 5.4), near);
}

/// Without a model, a confident pair that agrees with none of the flight's other comparable
/// pairs is contradicted; one that agrees with another is not, nor is one with nothing to
/// compare with (alone, or at a distance no other pair shares).
#[test]
fn a_pair_that_no_other_pair_backs_is_contradicted() {
    let mut r = SplitMix64::new(11);
    let truth = rig_at(None);
    let off = |dx: f64| Homography::new(1.0, 0.0, dx, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0) * truth;
    // Five pairs, each 10+ RGB px (5+ thermal px) from every other: all contradicted.
    let scattered: Vec<RigSample> = (0..5)
        .map(|i| sample(i, off(12.0 * i as f64), None))
        .collect();
    let c = contradicted(&scattered, SIZE, 3.0);
    assert_eq!(
        c.iter().map(|x| x.0).collect::<Vec<_>>(),
        vec![0, 1, 2, 3, 4]
    );
    for (_, g) in &c {
        assert!(
            (*g - 6.0).abs() < 0.01,
            "nearest other 12 RGB px = 6 thermal px: {g}"
        );
    }
    // Two that agree (within 1 RGB px) and one 20 RGB px off: only the odd one.
    let mixed = vec![
        sample(0, jitter(&truth, 1.0, &mut r), None),
        sample(1, off(20.0), None),
        sample(2, jitter(&truth, 1.0, &mut r), None),
    ];
    let c = contradicted(&mixed, SIZE, 3.0);
    assert_eq!(c.len(), 1, "{c:?}");
    assert_eq!(c[0].0, 1);
    assert!(c[0].1 > 9.0 && c[0].1 < 11.0, "{c:?}");
    // Alone: nothing contradicts it.
    assert!(contradicted(&[sample(0, off(30.0), None)], SIZE, 3.0).is_empty());
    // At distances 10 m and 20 m H(d) differs by 5 RGB px: not comparable, nothing returned;
    // at 10 m and 10.1 m (1%) they are, and 30 RGB px apart they contradict each other.
    let far = vec![
        sample(0, rig_at(Some(10.0)), Some(10.0)),
        sample(1, off(30.0), Some(20.0)),
    ];
    assert!(contradicted(&far, SIZE, 3.0).is_empty());
    let near = vec![
        sample(0, rig_at(Some(10.0)), Some(10.0)),
        sample(1, off(30.0), Some(10.1)),
    ];
    assert_eq!(contradicted(&near, SIZE, 3.0).len(), 2);
    // A sample without a distance is not compared with one that has one.
    let mixed_d = vec![sample(0, truth, None), sample(1, off(30.0), Some(10.0))];
    assert!(contradicted(&mixed_d, SIZE, 3.0).is_empty());
}
