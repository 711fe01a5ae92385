//! The device-frame path (`Backend::upload_frame`, `gray_frame`, `compose_frame`): the RGB
//! frame uploaded once and read in place gives the same bytes as the per-call uploads, on the
//! GPU and on the CPU, stage by stage and through `fuse::fuse_frames`.
use super::*;
use irfuse::backend::{CpuBackend, DeviceFrame};
use irfuse::cpu::blend::BlendParams;
use irfuse::cpu::stats::OverlayStats;

/// Blend parameters that depend on the statistics, so a difference there shows in the blend.
fn weights(s: &OverlayStats) -> irfuse::Result<BlendParams> {
    Ok(BlendParams {
        alpha: 0.45,
        beta: 0.55,
        offset_w: s.mean_warped as f32,
        offset_2: s.mean_rgb as f32,
        gamma: (s.mean_rgb as f32).min(120.0),
    })
}

fn compose_cases() -> Vec<(Gray8, Rgb8, [f32; 9])> {
    let mut r = SplitMix64::new(4242);
    let mut cases = Vec::new();
    for (i, &(w, h)) in ODD_SIZES.iter().chain(&[(1280, 720)]).enumerate() {
        let thermal = blobs(w.div_ceil(2).max(1), h.div_ceil(2).max(1), 60 + i as u64);
        let rgb = Rgb8::from_vec(w, h, (0..3 * w * h).map(|_| r.next_u64() as u8).collect());
        let h_inv = super::compose::random_h_inv(
            &mut r,
            (thermal.width, thermal.height),
            (rgb.width, rgb.height),
        );
        cases.push((thermal, rgb, h_inv));
    }
    let (thermal, rgb) = (load_gray(ASSETS[2]), load_rgb(ASSETS[3]));
    let h_inv = super::compose::random_h_inv(
        &mut r,
        (thermal.width, thermal.height),
        (rgb.width, rgb.height),
    );
    cases.push((thermal, rgb, h_inv));
    cases
}

#[test]
fn device_frame_equals_the_host_path_byte_for_byte() {
    let g = gpu_or_skip!();
    let lut = irfuse::compose::Palette::Iron.lut();
    let mut on_device = 0;
    for (thermal, rgb, h_inv) in compose_cases() {
        let size = format!("{}x{}", rgb.width, rgb.height);
        for b in [g as &dyn Backend, &CpuBackend] {
            let frame = b.upload_frame(&rgb).expect("upload");
            if b.kind() == irfuse::BackendKind::Gpu && rgb.width * rgb.height > 0 {
                assert!(
                    frame.device().is_some(),
                    "{size}: the GPU keeps a device copy"
                );
                on_device += 1;
            }
            assert_eq!(
                b.gray_frame(&frame).expect("gray on the frame"),
                b.gray(&rgb).expect("gray"),
                "{size} {:?}: gray",
                b.kind()
            );
            // Twice on one upload: the device copy is read, not consumed.
            for _ in 0..2 {
                let got = b
                    .compose_frame(&thermal, &frame, &h_inv, &lut, &weights)
                    .expect("compose on the frame");
                let want = b
                    .compose(&thermal, &rgb, &h_inv, &lut, &weights)
                    .expect("compose");
                assert_eq!(got.image, want.image, "{size} {:?}: composite", b.kind());
                // Debug text: an empty overlap's NaN means compare equal too.
                assert_eq!(
                    format!("{:?} {:?}", got.stats, got.params),
                    format!("{:?} {:?}", want.stats, want.params),
                    "{size} {:?}: statistics and parameters",
                    b.kind()
                );
            }
            b.release_frame(frame);
        }
    }
    assert!(on_device > 0, "no case went through a device copy");
    // A host frame on the GPU (no device copy) takes the upload path and agrees too.
    let (thermal, rgb, h_inv) = compose_cases().pop().expect("a case");
    let host = DeviceFrame::host(&rgb);
    assert_eq!(
        g.compose_frame(&thermal, &host, &h_inv, &lut, &weights)
            .expect("host frame")
            .image,
        g.compose(&thermal, &rgb, &h_inv, &lut, &weights)
            .expect("compose")
            .image
    );
}

#[test]
fn device_frame_rejects_a_short_buffer() {
    let g = gpu_or_skip!();
    let short = Rgb8 {
        width: 4,
        height: 4,
        data: vec![0; 47],
    };
    for b in [g as &dyn Backend, &CpuBackend] {
        match b.upload_frame(&short) {
            Err(irfuse::Error::InvalidInput(m)) => assert!(m.contains("47 bytes"), "{m}"),
            Err(e) => panic!("{:?}: {e}", b.kind()),
            Ok(_) => panic!("{:?}: a short buffer was accepted", b.kind()),
        }
    }
}

/// Through the pipeline: `fuse_frames` (which composes on the device frame) against
/// `render_with_gray` of the same frames and homography (per-call uploads), on the GPU.
#[test]
fn fuse_frames_on_the_device_frame_equals_the_host_path() {
    if backend().is_none() {
        return;
    }
    let gp = irfuse::Pipeline::with_backend(Box::new(GpuBackend::any().expect("GPU backend")));
    let photo = load_rgb("assets/photos/tno_vi_05.png");
    let pair =
        irfuse::eval::bench::generated_pair(&photo, (640, 512), (1280, 720), 5).expect("pair");
    let dir = tempfile::tempdir().expect("tempdir");
    let (tp, rp) = (dir.path().join("t.png"), dir.path().join("v.png"));
    irfuse::io::write::write_gray_atomic(&tp, &pair.thermal).expect("thermal");
    irfuse::io::write::write_image_atomic(&rp, &pair.rgb).expect("rgb");
    let job = irfuse::fuse::FuseJob {
        thermal: tp,
        rgb: Some(rp),
        register: irfuse::RegisterOptions::default(),
        compose: irfuse::ComposeOptions::default(),
        calib: None,
        no_fallback: false,
        options_json: serde_json::Value::Null,
        thermal_options: Default::default(),
        distance: None,
    };
    let (loaded, fused) = irfuse::fuse::fuse_files(&gp, &job).expect("fuse");
    let composite = fused.composite.expect("the generated pair registers");
    let host = irfuse::compose::render::render_with_gray(
        gp.backend(),
        &loaded.thermal.values,
        &loaded.rgb,
        None,
        &fused.registration.homography,
        &job.compose,
    )
    .expect("host path");
    assert_eq!(composite, host.image, "composite");
    assert_eq!(
        fused.report.overlay.as_ref().map(|o| o.alpha),
        Some(host.overlay.alpha)
    );
}

/// Key points and descriptors, without the timings.
fn found(f: &irfuse::features::Features) -> (String, String, usize) {
    (
        format!("{:?}", f.keypoints),
        format!("{:?}", f.descriptors),
        f.candidates,
    )
}

/// `features_many_on` with a device frame: the RGB frame's gray frame, kept on the device by
/// `gray_frame` (read back) or `gray_frame_kept` (not read back: the host converts its own
/// frame), is detected and described in place and gives exactly the features of the host copy;
/// an image that is not that gray frame (same size, other bytes) is never read from the device
/// copy; the CPU backend agrees with its own `features_many`.
#[test]
fn features_on_the_device_frame_equal_the_uploaded_gray_frame() {
    let g = gpu_or_skip!();
    let opts = irfuse::features::DetectorOptions::default();
    let photo = load_rgb("assets/photos/tno_vi_05.png");
    let big = irfuse::eval::bench::generated_pair(&photo, (640, 512), (1920, 1536), 3)
        .expect("pair")
        .rgb;
    let mut r = SplitMix64::new(77);
    let odd = Rgb8::from_vec(
        641,
        513,
        (0..3 * 641 * 513).map(|_| r.next_u64() as u8).collect(),
    );
    let thermal = load_gray(ASSETS[2]);
    let mut kept = 0;
    for rgb in [load_rgb(ASSETS[3]), big, odd] {
        let size = format!("{}x{}", rgb.width, rgb.height);
        for b in [g as &dyn Backend, &CpuBackend] {
            let frame = b.upload_frame(&rgb).expect("upload");
            let gray = b.gray_frame(&frame).expect("gray");
            if b.kind() == irfuse::BackendKind::Gpu {
                assert!(
                    g.holds_gray(&frame, &gray),
                    "{size}: the gray frame is kept"
                );
                kept += 1;
            }
            let on = b.features_many_on(&[(&thermal, None), (&gray, Some(&frame))], &opts);
            let plain = b.features_many(&[&thermal, &gray], &opts);
            for (k, (a, p)) in on.iter().zip(&plain).enumerate() {
                let (a, p) = (a.as_ref().expect("on"), p.as_ref().expect("plain"));
                assert_eq!(found(a), found(p), "{size} {:?}: image {k}", b.kind());
            }
            assert!(
                !on[1].as_ref().expect("on").keypoints.is_empty(),
                "{size}: key points found"
            );
            // Another image of the frame's size is not the kept gray frame.
            let mut other = gray.clone();
            other.data[gray.data.len() / 2] ^= 0x55;
            if b.kind() == irfuse::BackendKind::Gpu {
                assert!(!g.holds_gray(&frame, &other), "{size}: a changed copy");
            }
            let got = b.features_many_on(&[(&other, Some(&frame))], &opts);
            let want = b.features(&other, &opts).expect("features");
            assert_eq!(
                found(got[0].as_ref().expect("other")),
                found(&want),
                "{size}"
            );
            b.release_frame(frame);
            // Without a read-back: the host's gray frame, the device's kept beside it. A gray
            // frame of other bytes goes back to the pool first, so a kept buffer the kernel did
            // not write would hold those.
            let negative =
                Rgb8::from_vec(rgb.width, rgb.height, rgb.data.iter().map(|v| !v).collect());
            let decoy = b.upload_frame(&negative).expect("upload");
            b.gray_frame(&decoy).expect("gray");
            b.release_frame(decoy);
            let frame = b.upload_frame(&rgb).expect("upload");
            let host = b.gray_frame_kept(&frame).expect("gray kept");
            assert_eq!(host, gray, "{size} {:?}: gray_frame_kept", b.kind());
            if b.kind() == irfuse::BackendKind::Gpu {
                assert!(
                    g.holds_gray(&frame, &host),
                    "{size}: kept without a read-back"
                );
            }
            let on = b.features_many_on(&[(&host, Some(&frame))], &opts);
            assert_eq!(
                found(on[0].as_ref().expect("kept")),
                found(plain[1].as_ref().expect("plain")),
                "{size} {:?}: features of the gray frame kept without a read-back",
                b.kind()
            );
            b.release_frame(frame);
        }
    }
    assert_eq!(kept, 3);
}

/// `Pipeline::register_on` with the RGB frame's device frame gives the registration of
/// `register` (same homography, inliers and key points) on the GPU.
#[test]
fn register_on_the_device_frame_equals_register() {
    if backend().is_none() {
        return;
    }
    let gp = irfuse::Pipeline::with_backend(Box::new(GpuBackend::any().expect("GPU backend")));
    let photo = load_rgb("assets/photos/tno_vi_05.png");
    let pair =
        irfuse::eval::bench::generated_pair(&photo, (640, 512), (1280, 720), 9).expect("pair");
    let opts = irfuse::RegisterOptions::default();
    let frame = gp.backend().upload_frame(&pair.rgb).expect("upload");
    let gray = gp.backend().gray_frame(&frame).expect("gray");
    let on = gp
        .register_on(&pair.thermal, &gray, Some(&frame), &opts)
        .expect("registers on the frame");
    let plain = gp.register(&pair.thermal, &gray, &opts).expect("registers");
    gp.backend().release_frame(frame);
    assert_eq!(on.homography.matrix(), plain.homography.matrix());
    assert_eq!(on.inliers, plain.inliers);
    assert_eq!(found(&on.dst), found(&plain.dst));
    assert!(on.inlier_count >= 15, "{}", on.inlier_count);
}
