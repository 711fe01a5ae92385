//! Registration accuracy on real photos moved by known random homographies (4 corners moved up
//! to ±20% of the size, rotation up to ±20°, gain, gamma and noise).
use crate::common;

use irfuse::eval::{random_homography, synth_pair, ErrorUnit, SynthOptions};
use irfuse::pipeline::{Pipeline, RegisterOptions};
use irfuse::rng::SplitMix64;
use irfuse::BackendChoice;

#[test]
fn same_modality_registration_is_within_3px_on_90_percent() {
    let photos = common::photos();
    assert!(photos.len() >= 10, "test photos missing");
    let opts = SynthOptions::default();
    let mut rng = SplitMix64::new(opts.seed);
    let pipeline = Pipeline::new(BackendChoice::Cpu).unwrap();
    let ropts = RegisterOptions::default();
    let (mut total, mut good, mut false_success) = (0, 0, 0);
    let mut lines = Vec::new();
    for path in &photos {
        let img = irfuse::io::read::load_rgb(path).unwrap();
        for _ in 0..2 {
            let h = random_homography((img.width, img.height), &opts, &mut rng);
            let warped = synth_pair(&img, &h, &opts, &mut rng).unwrap();
            let (s, d) = (
                irfuse::cpu::gray::gray_of(&img),
                irfuse::cpu::gray::gray_of(&warped),
            );
            total += 1;
            match pipeline.register(&s, &d, &ropts) {
                Ok(reg) => {
                    let e = reg
                        .homography
                        .corner_error(&h, (s.width, s.height), ErrorUnit::Dst);
                    if e <= 3.0 {
                        good += 1;
                    } else if e > 6.0 {
                        false_success += 1;
                    }
                    lines.push(format!(
                        "{}: {} inliers, error {e:.2} px",
                        path.display(),
                        reg.inlier_count
                    ));
                }
                Err(f) => lines.push(format!("{}: failed: {}", path.display(), f.reason)),
            }
        }
    }
    let report = lines.join("\n");
    eprintln!("{report}");
    assert!(
        good * 10 >= total * 9,
        "only {good}/{total} within 3 px:\n{report}"
    );
    // Rare: matches confined to one band of a low-texture photo extrapolate badly to the corners.
    assert!(
        false_success * 20 <= total,
        "{false_success} false successes (> 6 px) of {total}:\n{report}"
    );
}

#[test]
fn registration_is_deterministic() {
    let img = irfuse::io::read::load_rgb(&common::photos()[0]).unwrap();
    let opts = SynthOptions::default();
    let mut rng = SplitMix64::new(7);
    let h = random_homography((img.width, img.height), &opts, &mut rng);
    let warped = synth_pair(&img, &h, &opts, &mut rng).unwrap();
    let (s, d) = (
        irfuse::cpu::gray::gray_of(&img),
        irfuse::cpu::gray::gray_of(&warped),
    );
    let p = Pipeline::new(BackendChoice::Cpu).unwrap();
    let a = p.register(&s, &d, &RegisterOptions::default()).unwrap();
    let b = p.register(&s, &d, &RegisterOptions::default()).unwrap();
    assert_eq!(a.src.keypoints, b.src.keypoints);
    assert_eq!(a.src.descriptors, b.src.descriptors);
    assert_eq!(a.matches, b.matches);
    assert_eq!(a.homography, b.homography);
}

#[test]
fn unrelated_images_fail_honestly() {
    let photos = common::photos();
    let p = Pipeline::new(BackendChoice::Cpu).unwrap();
    let mut wrong = 0;
    for pair in photos.windows(2) {
        let a = irfuse::cpu::gray::gray_of(&irfuse::io::read::load_rgb(&pair[0]).unwrap());
        let b = irfuse::cpu::gray::gray_of(&irfuse::io::read::load_rgb(&pair[1]).unwrap());
        if p.register(&a, &b, &RegisterOptions::default()).is_ok() {
            wrong += 1;
        }
    }
    assert_eq!(wrong, 0, "{wrong} unrelated pairs reported as registered");
}

#[test]
fn uniform_image_has_no_keypoints_and_fails() {
    let flat = irfuse::image::Gray8::from_vec(320, 240, vec![128; 320 * 240]);
    let f = irfuse::features::detect_and_describe(&flat, &Default::default());
    assert!(f.keypoints.is_empty());
    let p = Pipeline::new(BackendChoice::Cpu).unwrap();
    let err = p
        .register(&flat, &flat, &RegisterOptions::default())
        .unwrap_err();
    assert!(err.reason.contains("matches"), "{}", err.reason);
}

/// A contrast flip (the destination's intensities inverted, as when a hot object is dark in one
/// modality and bright in the other): the gray descriptors flip with it and find no consensus,
/// while features on structure images (gradient magnitudes) register as before.
#[test]
fn structure_features_survive_a_contrast_flip() {
    let photos = common::photos();
    assert!(photos.len() >= 10, "test photos missing");
    let opts = SynthOptions::default();
    let mut rng = SplitMix64::new(opts.seed ^ 0x5EED);
    let pipeline = Pipeline::new(BackendChoice::Cpu).unwrap();
    let structure = RegisterOptions {
        features_on: irfuse::pipeline::FeatureInput::Structure,
        method: irfuse::pipeline::RegisterMethod::Features,
        ..RegisterOptions::default()
    };
    let gray = RegisterOptions {
        method: irfuse::pipeline::RegisterMethod::Features,
        ..RegisterOptions::default()
    };
    let (mut total, mut good_structure, mut good_gray) = (0, 0, 0);
    let mut lines = Vec::new();
    for path in &photos {
        let img = irfuse::io::read::load_rgb(path).unwrap();
        let h = random_homography((img.width, img.height), &opts, &mut rng);
        let warped = synth_pair(&img, &h, &opts, &mut rng).unwrap();
        let s = irfuse::cpu::gray::gray_of(&img);
        let mut d = irfuse::cpu::gray::gray_of(&warped);
        d.data.iter_mut().for_each(|v| *v = 255 - *v);
        total += 1;
        let within = |o: &RegisterOptions| match pipeline.register(&s, &d, o) {
            Ok(r) => {
                r.homography
                    .corner_error(&h, (s.width, s.height), ErrorUnit::Dst)
                    <= 3.0
            }
            Err(_) => false,
        };
        let (a, b) = (within(&structure), within(&gray));
        good_structure += usize::from(a);
        good_gray += usize::from(b);
        lines.push(format!("{}: structure {a}, gray {b}", path.display()));
    }
    let report = lines.join("\n");
    eprintln!("{report}\nstructure {good_structure}/{total}, gray {good_gray}/{total}");
    assert!(
        good_structure * 10 >= total * 8,
        "structure features: only {good_structure}/{total} within 3 px:\n{report}"
    );
    assert!(
        good_gray * 2 < total,
        "gray features registered {good_gray}/{total} inverted pairs: the test does not flip:\n{report}"
    );
}
