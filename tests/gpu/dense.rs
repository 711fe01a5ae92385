//! Dense registration terms and the dense registration on the GPU against the CPU.
use super::*;

use irfuse::cpu::dense_field::{dst_field, orientation_field, DstField, Field};
use irfuse::cpu::dense_terms::{similarity_terms_many, Eval, Frame, Photometric, Sums, NP};

/// Blobs with a fine sinusoidal texture: edges at every orientation, as a real frame has.
fn textured(w: usize, h: usize, seed: u64) -> Gray8 {
    let mut img = blobs(w, h, seed);
    for y in 0..h {
        for x in 0..w {
            let (xf, yf) = (x as f64, y as f64);
            let t = 30.0 * (xf * 0.31 + yf * 0.17).sin() * (yf * 0.23 - xf * 0.05).cos();
            let v = img.data[y * w + x] as f64 * 0.7 + t + 20.0;
            img.set(x, y, v.clamp(0.0, 255.0) as u8);
        }
    }
    img
}

/// A 120×96 source cut from a 160×128 destination at (20, 16), so the true alignment in the
/// normalised frame below is the scaling by 0.75.
fn dense_pair() -> (Field, DstField, Frame) {
    let big = textured(160, 128, 77);
    let crop = Gray8::from_vec(
        120,
        96,
        (0..96)
            .flat_map(|y| (0..120).map(move |x| (x, y)))
            .map(|(x, y)| big.data[(y + 16) * 160 + x + 20])
            .collect(),
    );
    let frame = Frame {
        src_c: [59.5, 47.5],
        src_r: 60.0,
        dst_c: [79.5, 63.5],
        dst_r: 80.0,
    };
    (
        orientation_field(&crop, 1.5, 1.0),
        dst_field(&big, 1.5, 1.0),
        frame,
    )
}

const TRUE_M: [f32; 9] = [0.75, 0.0, 0.0, 0.0, 0.75, 0.0, 0.0, 0.0, 1.0];

fn dense_evals() -> Vec<Eval> {
    let (c, s) = (
        1.05 * 0.75 * 5f32.to_radians().cos(),
        0.75 * 5f32.to_radians().sin(),
    );
    let ms: [[f32; 9]; 8] = [
        TRUE_M,
        [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        [0.75, 0.0, 0.02, 0.0, 0.75, -0.01, 0.0, 0.0, 1.0],
        [c, -s, 0.01, s, c, 0.02, 0.0, 0.0, 1.0],
        [0.75, 0.02, 0.0, -0.01, 0.76, 0.0, 0.05, -0.03, 1.0],
        // Only a sliver of the source lands in the destination.
        [0.75, 0.0, 1.7, 0.0, 0.75, 0.0, 0.0, 0.0, 1.0],
        // w <= 0 over a third of the source.
        [0.75, 0.0, 0.0, 0.0, 0.75, 0.0, 1.5, 0.0, 1.0],
        [f32::NAN; 9],
    ];
    let unit = Photometric {
        gain: 1.0,
        bias: [0.0; 2],
    };
    let photo = Photometric {
        gain: 0.9,
        bias: [0.02, -0.01],
    };
    let mut evals = Vec::new();
    for m in ms {
        for jacobian in [false, true] {
            for p in [unit, photo] {
                evals.push(Eval {
                    m,
                    photo: p,
                    jacobian,
                });
            }
        }
    }
    evals
}

/// The Gauss–Newton step (JᵀJ + 1e-6·diag JᵀJ) δ = Jᵀr, in f64.
fn gn_step(s: &Sums) -> Option<nalgebra::DVector<f64>> {
    let a = nalgebra::DMatrix::from_fn(NP, NP, |i, j| {
        s.jtj_at(i, j) * if i == j { 1.0 + 1e-6 } else { 1.0 }
    });
    a.lu().solve(&nalgebra::DVector::from_column_slice(&s.jtr))
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The tolerance of the `dense::terms` module doc, with the measured errors in the message.
/// Returns the relative deviations of ρ and (with Jacobian) of the Gauss–Newton step.
fn assert_dense_close(got: &Sums, want: &Sums, what: &str) -> (f64, f64) {
    assert_eq!(got.n, want.n, "{what}: valid pixel count");
    assert_eq!(got.jtj.len(), want.jtj.len(), "{what}");
    if want.n == 0.0 {
        assert_eq!(got, want, "{what}: nothing valid");
        return (0.0, 0.0);
    }
    // Relative to |ρ|, but not below 1e-3: the f32 tile sums leave ~1e-8 absolute, which is a
    // large fraction of a ρ near 0 (and means nothing to a caller ranking alignments).
    let (rg, rc) = (got.similarity(), want.similarity());
    let dr = (rg - rc).abs() / rc.abs().max(1e-3);
    assert!(dr <= 1e-4, "{what}: ρ {rg} vs {rc}");
    if want.jtj.is_empty() {
        return (dr, 0.0);
    }
    assert!(
        rel(got.rr, want.rr) <= 1e-3,
        "{what}: rr {} vs {}",
        got.rr,
        want.rr
    );
    let djtr: Vec<f64> = got.jtr.iter().zip(&want.jtr).map(|(a, b)| a - b).collect();
    assert!(
        norm(&djtr) <= 1e-3 * norm(&want.jtr),
        "{what}: Jᵀr {:?} vs {:?}",
        got.jtr,
        want.jtr
    );
    let (dg, dc) = (
        gn_step(got).expect("gpu step"),
        gn_step(want).expect("cpu step"),
    );
    let step = (&dg - &dc).norm() / dc.norm();
    assert!(step <= 1e-3, "{what}: step {dg:?} vs {dc:?}");
    (dr, step)
}

#[test]
fn dense_terms_close_to_cpu() {
    let g = gpu_or_skip!();
    let (src, dst, frame) = dense_pair();
    let evals = dense_evals();
    let want = similarity_terms_many(&src, &dst, &frame, &evals);
    let got = Backend::dense_terms(g, &src, &dst, &frame, &evals).expect("gpu dense_terms");
    assert_eq!(got.len(), evals.len());
    let mut worst = (0f64, 0f64);
    for (i, (gs, cs)) in got.iter().zip(&want).enumerate() {
        let (r, st) = assert_dense_close(gs, cs, &format!("eval {i} {:?}", evals[i]));
        worst = (worst.0.max(r), worst.1.max(st));
    }
    // The cases mean something: the true alignment is found, a shift costs correlation, and the
    // sliver, the w <= 0 half and NaN keep few pixels or none.
    let n = (src.width * src.height) as f64;
    assert!(want[0].n == n && want[0].similarity() > 0.95);
    assert!(want[8].similarity() < want[0].similarity());
    assert!(want[5 * 4].n > 0.0 && want[5 * 4].n < 0.1 * n);
    assert!(want[6 * 4].n > 0.3 * n && want[6 * 4].n < 0.8 * n);
    assert_eq!(want[7 * 4].n, 0.0);
    // Exact borders: a field against itself in a power-of-two frame maps pixels onto pixels
    // exactly, so the last column and row sit on u = W − 1 and v = H − 1 (valid, fx = 0, the
    // clamped neighbour), and a shift by one pixel moves the last column just outside.
    let img = textured(96, 64, 5);
    let (s2, d2) = (orientation_field(&img, 1.0, 1.0), dst_field(&img, 1.0, 1.0));
    let f2 = Frame {
        src_c: [47.5, 31.5],
        src_r: 64.0,
        dst_c: [47.5, 31.5],
        dst_r: 64.0,
    };
    let step = 1.0 / 64.0;
    let edge: Vec<Eval> = [[0.0, 0.0], [step, 0.0], [-step, step], [0.5 * step, 0.0]]
        .iter()
        .flat_map(|t| {
            [false, true].map(|jacobian| Eval {
                m: [1.0, 0.0, t[0], 0.0, 1.0, t[1], 0.0, 0.0, 1.0],
                photo: Photometric {
                    gain: 0.8,
                    bias: [0.05, 0.0],
                },
                jacobian,
            })
        })
        .collect();
    let want2 = similarity_terms_many(&s2, &d2, &f2, &edge);
    let got2 = Backend::dense_terms(g, &s2, &d2, &f2, &edge).expect("gpu dense_terms");
    for (i, (gs, cs)) in got2.iter().zip(&want2).enumerate() {
        let (r, st) = assert_dense_close(gs, cs, &format!("edge eval {i} {:?}", edge[i]));
        worst = (worst.0.max(r), worst.1.max(st));
    }
    eprintln!(
        "dense_terms: worst relative ρ deviation {:.1e}, worst step deviation {:.1e}",
        worst.0, worst.1
    );
    assert_eq!(want2[0].n, (96 * 64) as f64);
    assert_eq!(want2[2].n, (95 * 64) as f64);
    // The backend trait's CPU default is the reference itself.
    assert_eq!(
        irfuse::backend::CpuBackend
            .dense_terms(&src, &dst, &frame, &evals)
            .expect("cpu dense_terms"),
        want
    );
}

#[test]
fn dense_terms_deterministic_on_gpu() {
    let g = gpu_or_skip!();
    let (src, dst, frame) = dense_pair();
    let evals = dense_evals();
    let a = Backend::dense_terms(g, &src, &dst, &frame, &evals).expect("first run");
    let b = Backend::dense_terms(g, &src, &dst, &frame, &evals).expect("second run");
    assert_eq!(a, b, "two runs differ");
    // Callers on several threads share the backend; each gets the same bits.
    std::thread::scope(|s| {
        let runs: Vec<_> = (0..3)
            .map(|_| s.spawn(|| Backend::dense_terms(g, &src, &dst, &frame, &evals)))
            .collect();
        for r in runs {
            let got = r.join().expect("thread").expect("concurrent run");
            assert_eq!(got, a, "a concurrent run differs");
        }
    });
}

/// Many shifted evaluations, a few with Jacobian, as a search and a refinement step ask.
fn many_evals(n: usize) -> Vec<Eval> {
    let mut r = SplitMix64::new(99);
    (0..n)
        .map(|i| {
            let mut m = TRUE_M;
            m[2] = (r.next_f64() as f32 - 0.5) * 0.2;
            m[5] = (r.next_f64() as f32 - 0.5) * 0.2;
            Eval {
                m,
                photo: Photometric {
                    gain: 1.0,
                    bias: [0.0; 2],
                },
                jacobian: i % 13 == 0,
            }
        })
        .collect()
}

#[test]
fn dense_terms_split_equals_unsplit_and_reuses_buffers() {
    let narrow = match GpuBackend::any() {
        Ok(b) => b,
        Err(e) => {
            if backend().is_none() {
                return;
            }
            panic!("second GPU backend: {e}");
        }
    };
    let g = backend().expect("shared backend");
    let mut narrow = narrow;
    // 12 tiles: 384 bytes per plain evaluation, 4128 per Gauss–Newton one. 8256 bytes and 5
    // workgroups a dimension cut 60 plain and 5 Gauss–Newton evaluations into 6 chunks (21, 21,
    // 18; 2, 2, 1), a submission each, of up to 3 × 5 dispatches.
    narrow.gpu_mut().dense_limits = Some(irfuse::gpu::dense::DenseLimits {
        max_groups: 5,
        max_bytes: 8256,
    });
    let (src, dst, frame) = dense_pair();
    let evals = many_evals(65);
    let whole = Backend::dense_terms(g, &src, &dst, &frame, &evals).expect("unsplit");
    let split = Backend::dense_terms(&narrow, &src, &dst, &frame, &evals).expect("split");
    assert_eq!(split, whole, "the split changed a sum");
    let want = similarity_terms_many(&src, &dst, &frame, &evals);
    for (i, (gs, cs)) in whole.iter().zip(&want).enumerate() {
        assert_dense_close(gs, cs, &format!("eval {i}"));
    }
    let created = narrow.with(|g| Ok(g.res.created())).expect("state");
    Backend::dense_terms(&narrow, &src, &dst, &frame, &evals).expect("again");
    assert_eq!(
        narrow.with(|g| Ok(g.res.created())).expect("state"),
        created,
        "a repeated call allocated"
    );
    let t = narrow.stage_timings();
    if narrow.has_timestamps() {
        assert!(
            t.iter().any(|(s, ms)| s == "dense_terms" && *ms >= 0.0),
            "{t:?}"
        );
    } else {
        assert!(t.is_empty());
    }
}

#[test]
fn dense_terms_bad_input_is_an_error_not_a_panic() {
    let g = gpu_or_skip!();
    let (src, dst, frame) = dense_pair();
    let evals = dense_evals();
    let short_src = Field {
        data: src.data[1..].to_vec(),
        ..src.clone()
    };
    let short_dst = DstField {
        data: dst.data[..dst.data.len() - 6].to_vec(),
        ..dst.clone()
    };
    let huge = Field {
        width: usize::MAX,
        height: 3,
        data: Vec::new(),
    };
    for b in [g as &dyn Backend, &irfuse::backend::CpuBackend] {
        assert!(b.dense_terms(&short_src, &dst, &frame, &evals).is_err());
        assert!(b.dense_terms(&src, &short_dst, &frame, &evals).is_err());
        assert!(b.dense_terms(&huge, &dst, &frame, &evals).is_err());
        assert!(b
            .dense_terms(&src, &dst, &frame, &[])
            .expect("no evals")
            .is_empty());
        let empty = Field {
            width: 0,
            height: 5,
            data: Vec::new(),
        };
        let z = b.dense_terms(&empty, &dst, &frame, &evals).expect("empty");
        assert!(z.iter().all(|s| s.n == 0.0));
        // A degenerate frame gives the reference's (empty) answer, not a GPU guess.
        let flat = Frame {
            src_r: 0.0,
            ..frame
        };
        assert_eq!(
            b.dense_terms(&src, &dst, &flat, &evals)
                .expect("flat frame"),
            similarity_terms_many(&src, &dst, &flat, &evals)
        );
    }
}

/// The whole dense registration on the GPU backend lands where the CPU reference does: the same
/// decisions (starts, candidates, acceptance) and the same H within a hundredth of a pixel, since
/// only the order of the float reductions differs.
#[test]
fn dense_registration_matches_cpu() {
    let g = gpu_or_skip!();
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/ivf/tno");
    let reg = irfuse::eval::crossmodal::load_registered(std::path::Path::new(dir)).unwrap();
    let set = irfuse::eval::crossmodal::make_set(
        &reg,
        &irfuse::eval::crossmodal::CrossModalOptions::default(),
    );
    let p = set.iter().find(|p| p.name == "07").unwrap();
    let opts = irfuse::register::dense::DenseOptions {
        search: false,
        scale_hint: Some(p.shrink),
        ..Default::default()
    };
    let cpu = irfuse::register::dense::register_dense(&p.thermal, &p.visible, None, &opts).unwrap();
    let gpu =
        irfuse::register::dense::register_dense_on(g, &p.thermal, &p.visible, None, &opts).unwrap();
    let size = (p.thermal.width, p.thermal.height);
    let e = gpu
        .homography
        .corner_error(&cpu.homography, size, irfuse::eval::ErrorUnit::Src);
    assert!(
        e < 0.01,
        "GPU and CPU optima {e} px apart:\n{}\n{}",
        gpu.note,
        cpu.note
    );
    assert!((gpu.similarity - cpu.similarity).abs() < 1e-4 * cpu.similarity.abs());
    assert!((gpu.confidence - cpu.confidence).abs() < 1e-2 * cpu.confidence.abs());
}

/// A claim on a frame larger than the finest level is polished (`dense/polish.rs`) on the GPU as
/// on the CPU: the same polish, the same H within a hundredth of a pixel.
#[test]
fn a_polished_claim_matches_cpu() {
    let g = gpu_or_skip!();
    let big = textured(440, 340, 91);
    let src = big.crop(24, 20, 400, 300);
    let init = irfuse::geometry::Homography::new(1.0, 0.0, 21.0, 0.0, 1.0, 23.0, 0.0, 0.0, 1.0);
    let opts = irfuse::register::dense::DenseOptions {
        search: false,
        ..Default::default()
    };
    let cpu = irfuse::register::dense::register_dense(&src, &big, Some(&init), &opts).unwrap();
    let gpu =
        irfuse::register::dense::register_dense_on(g, &src, &big, Some(&init), &opts).unwrap();
    for (who, r) in [("cpu", &cpu), ("gpu", &gpu)] {
        assert!(r.note.contains("polished at 400 px"), "{who}: {}", r.note);
    }
    let e = gpu
        .homography
        .corner_error(&cpu.homography, (400, 300), irfuse::eval::ErrorUnit::Src);
    assert!(e < 0.01, "GPU and CPU polished maps {e} px apart");
    let truth = irfuse::geometry::Homography::new(1.0, 0.0, 24.0, 0.0, 1.0, 20.0, 0.0, 0.0, 1.0);
    let t = cpu
        .homography
        .corner_error(&truth, (400, 300), irfuse::eval::ErrorUnit::Src);
    assert!(t < 0.1, "{t} px from the truth");
}
