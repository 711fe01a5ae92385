//! Metrics against independent numbers (scikit-image SSIM and entropy, numpy SF/SD/MI) on TNO
//! infrared/visible pairs; the fixture script is tests/fixtures/metrics/make_fixtures.py.

use irfuse::image::Gray8;
use irfuse::metrics::{fusion_metrics, ssim};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/ivf/tno/");

fn gray(path: &str) -> Gray8 {
    let img = image::open(path)
        .unwrap_or_else(|e| panic!("{path}: {e}"))
        .into_rgb8();
    let (w, h) = (img.width() as usize, img.height() as usize);
    let raw = img.into_raw();
    // The TNO PNGs are gray stored as RGB; taking R is exact only if R = G = B, so check it.
    assert!(
        raw.chunks_exact(3).all(|p| p[0] == p[1] && p[1] == p[2]),
        "{path} is not gray"
    );
    Gray8::from_vec(w, h, raw.chunks_exact(3).map(|p| p[0]).collect())
}

#[test]
fn metrics_match_independent_implementations() {
    let fx: serde_json::Value =
        serde_json::from_str(include_str!("fixtures/metrics/metrics.json")).unwrap();
    let map = fx.as_object().unwrap();
    assert_eq!(map.len(), 3);
    for (n, want) in map {
        let ir = gray(&format!("{DATA}ir/{n}.png"));
        let vi = gray(&format!("{DATA}vi/{n}.png"));
        let fused = Gray8::from_vec(
            ir.width,
            ir.height,
            ir.data
                .iter()
                .zip(&vi.data)
                .map(|(&a, &b)| ((a as u16 + b as u16) / 2) as u8)
                .collect(),
        );
        let m = fusion_metrics(&fused, &ir, &vi).unwrap();
        let g = |k: &str| want[k].as_f64().unwrap();
        assert_eq!(
            (ir.width as f64, ir.height as f64),
            (g("width"), g("height"))
        );
        for (k, v, tol) in [
            ("en", m.en, 1e-9),
            ("sd", m.sd, 1e-9),
            ("sf", m.sf, 1e-9),
            ("mi", m.mi, 1e-9),
            ("ssim", m.ssim, 1e-6),
        ] {
            assert!(
                (v - g(k)).abs() < tol,
                "pair {n}: {k} = {v}, reference {}",
                g(k)
            );
        }
        let s = ssim(&ir, &vi).unwrap();
        assert!((s - g("ssim_ir_vi")).abs() < 1e-6, "pair {n}: {s}");
        // plausibility of the metrics without an external reference
        assert!(m.qabf > 0.0 && m.qabf < 1.0 && m.scd > 0.0, "{m:?}");
    }
}
