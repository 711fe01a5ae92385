//! Is a dense optimum a map a rigid thermal/visible rig can produce?
//!
//! The two cameras of a rig are fixed to each other: between their frames the map is close to a
//! similarity whose scale the caller usually knows (focal lengths and pixel pitches: the scale
//! hint; or a calibration prior). An 8-parameter optimum can fit chance structure by stretching
//! one axis or tilting the frame: on night frames an optimum with scales 1.47 and 1.62 on the two
//! axes was accepted where the truth was a 2.0 similarity. Such maps are judged here, before
//! any score: their scale against the hint or the prior, their anisotropy (the Jacobian's
//! singular values at the frame centre), their perspective (the local scale at the corners
//! against the centre's), and how far they moved from the prior. The bounds are
//! [`super::DenseOptions`] fields; `docs/CROSSMODAL.md` states where their defaults come from.
use super::local_scale;
use crate::geometry::Homography;

/// What a result is judged against.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Reference {
    /// The expected scale (dst px per src px at the source centre), when known.
    pub scale: Option<f64>,
    /// The prior the registration started from, when there was one.
    pub prior: Option<Homography>,
    /// Without a prior, the centred scaling by the caller's scale hint the registration started
    /// from: a rig's two optical axes are nearly parallel and close together, so the source
    /// centre lands near the destination centre.
    pub hint_start: Option<Homography>,
}

/// The measured shape of a map.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Shape {
    /// Local scale at the source centre.
    pub scale: f64,
    /// σ_max / σ_min − 1 of the Jacobian at the centre.
    pub anisotropy: f64,
    /// max over the corners of |local scale / centre scale − 1|.
    pub perspective: f64,
}

/// The Jacobian of `h` at `p`: (a, b; c, d).
fn jacobian(h: &Homography, p: (f64, f64)) -> Option<[f64; 4]> {
    let (x, y) = p;
    let w = h[(2, 0)] * x + h[(2, 1)] * y + h[(2, 2)];
    if !w.is_finite() || w.abs() <= 1e-12 {
        return None;
    }
    let u = (h[(0, 0)] * x + h[(0, 1)] * y + h[(0, 2)]) / w;
    let v = (h[(1, 0)] * x + h[(1, 1)] * y + h[(1, 2)]) / w;
    Some([
        (h[(0, 0)] - u * h[(2, 0)]) / w,
        (h[(0, 1)] - u * h[(2, 1)]) / w,
        (h[(1, 0)] - v * h[(2, 0)]) / w,
        (h[(1, 1)] - v * h[(2, 1)]) / w,
    ])
}

/// The shape of `h` over a `src` frame; None for a degenerate map.
pub fn shape(h: &Homography, src: (usize, usize)) -> Option<Shape> {
    let (w, ht) = (src.0 as f64 - 1.0, src.1 as f64 - 1.0);
    let c = (w / 2.0, ht / 2.0);
    let [a, b, cc, d] = jacobian(h, c)?;
    // Singular values of a 2×2 matrix from its Frobenius norm and determinant.
    let f = a * a + b * b + cc * cc + d * d;
    let det = (a * d - b * cc).abs();
    let disc = (f * f - 4.0 * det * det).max(0.0).sqrt();
    let (s1, s2) = (
        ((f + disc) / 2.0).sqrt(),
        ((f - disc) / 2.0).max(0.0).sqrt(),
    );
    if !(s2 > 0.0 && s1.is_finite()) {
        return None;
    }
    let scale = local_scale(h, c)?;
    let mut perspective: f64 = 0.0;
    for p in [(0.0, 0.0), (w, 0.0), (w, ht), (0.0, ht)] {
        perspective = perspective.max((local_scale(h, p)? / scale - 1.0).abs());
    }
    Some(Shape {
        scale,
        anisotropy: s1 / s2 - 1.0,
        perspective,
    })
}

/// The bounds (see the module doc).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Bounds {
    /// |scale / expected − 1| at most this.
    pub scale: f64,
    pub anisotropy: f64,
    pub perspective: f64,
    /// Mean corner distance from the prior, as a share of the footprint's long side.
    pub prior_move: f64,
    /// Without a prior, from a scale hint: distance of the mapped source centre from where the
    /// centred scaling puts it, as a share of the footprint's long side.
    pub hint_move: f64,
}

/// Default of [`super::DenseOptions::min_agree`]: off. On the evaluation set's tuning part
/// correct claims had 0 of 9 starts agreeing as often as 9 of 9 (the hops move the optimum
/// after the count), so the count does not separate them from false ones (docs/CROSSMODAL.md).
pub const DEFAULT_MIN_AGREE: usize = 0;

/// Default of [`super::DenseOptions::min_nmi_z`]: off (0). The z-score is measured and
/// reported, but it does not separate: on the evaluation set's tuning part the false claims
/// read 6.1 and 6.6 and correct claims 2.0–27, a third of them below 8
/// (docs/CROSSMODAL.md, "Never lie").
pub const DEFAULT_MIN_NMI_Z: f64 = 0.0;

/// Default of [`super::DenseOptions::min_nmi_z_search`]: after a global search the second
/// criterion must reach z 8. On the tuning part's global-search run the one false claim (the
/// trench pair) read 6.5 and 29 of the 30 correct claims 9.2–27.5 (one low-texture crop 4.2);
/// 8 is the threshold first tried for every mode, kept here where nothing else judges the
/// optimum's place (docs/CROSSMODAL.md, "Never lie").
pub const DEFAULT_MIN_NMI_Z_SEARCH: f64 = 8.0;

/// The default bounds: head-room over the worst of the true maps of the evaluation set's tuning
/// part (scale 4.0% from the hint, anisotropy 12.2%, perspective 15.3% — the evaluation's random
/// warp, corners ±4%, is harsher than a rig —, prior 4.6% of the footprint off the truth, centre
/// 3.3% of the footprint from the hint's centred scaling; `examples/xmodal_set.rs` prints them).
/// The second criterion's own peak must lie at the dense optimum or one finest-level pixel
/// from it (diagonals included). Chosen on the tuning part of the evaluation set
/// (docs/CROSSMODAL.md, "Never lie"): every correct claim had it within 1 level px, the three
/// low-texture false claims at √5 ≈ 2.2.
pub const DEFAULT_MAX_NMI_PEAK_LEVEL_PX: f64 = 1.5;

/// The night-street optimum this guards against was 23% off in scale; the similar-scene claims
/// of the tuning part (one trench's thermal frame on another trench's visible frame) moved the
/// centre 8.6% of the footprint from the hint's. The scale bound, 15% until 2026-12-25, is 8%:
/// the true maps of the tuning part of the widened set lie within 5.5% of the hint, and on its
/// low-texture crops the coarse levels drift to a scale 8.5% below the hint, a basin the finest
/// level never leaves (docs/CROSSMODAL.md, "Scale bound").
pub const DEFAULT_BOUNDS: Bounds = Bounds {
    scale: 0.08,
    anisotropy: 0.15,
    perspective: 0.25,
    prior_move: 0.10,
    hint_move: 0.07,
};

/// Why `h` is not a rig's map, or None when it is within the bounds.
pub fn implausible(
    h: &Homography,
    src: (usize, usize),
    reference: &Reference,
    bounds: &Bounds,
) -> Option<String> {
    let Some(sh) = shape(h, src) else {
        return Some("the map is degenerate".into());
    };
    let expected = reference.scale.or_else(|| {
        reference
            .prior
            .and_then(|p| local_scale(&p, ((src.0 as f64 - 1.0) / 2.0, (src.1 as f64 - 1.0) / 2.0)))
    });
    if let Some(e) = expected {
        let dev = sh.scale / e - 1.0;
        if dev.abs() > bounds.scale {
            return Some(format!(
                "scale {:.3} is {:+.1}% from the expected {e:.3} (bound ±{:.0}%)",
                sh.scale,
                100.0 * dev,
                100.0 * bounds.scale
            ));
        }
    }
    if sh.anisotropy > bounds.anisotropy {
        return Some(format!(
            "anisotropy {:.1}% (bound {:.0}%)",
            100.0 * sh.anisotropy,
            100.0 * bounds.anisotropy
        ));
    }
    if sh.perspective > bounds.perspective {
        return Some(format!(
            "perspective: local scale varies by {:.1}% over the frame (bound {:.0}%)",
            100.0 * sh.perspective,
            100.0 * bounds.perspective
        ));
    }
    if let Some(p) = &reference.prior {
        let d = h.corner_error(p, src, crate::geometry::ErrorUnit::Dst);
        let long = sh.scale * src.0.max(src.1) as f64;
        if d.is_nan() || d > bounds.prior_move * long {
            return Some(format!(
                "moved {d:.1} px from the prior ({:.1}% of the footprint; bound {:.0}%)",
                100.0 * d / long,
                100.0 * bounds.prior_move
            ));
        }
    } else if let Some(start) = &reference.hint_start {
        let c = ((src.0 as f64 - 1.0) / 2.0, (src.1 as f64 - 1.0) / 2.0);
        let d = match (h.apply(c), start.apply(c)) {
            (Some(a), Some(b)) => (a.0 - b.0).hypot(a.1 - b.1),
            _ => f64::NAN,
        };
        let long = sh.scale * src.0.max(src.1) as f64;
        if d.is_nan() || d > bounds.hint_move * long {
            return Some(format!(
                "the frame centre moved {d:.1} px from the scale hint's centred start ({:.1}% \
                 of the footprint; bound {:.0}%)",
                100.0 * d / long,
                100.0 * bounds.hint_move
            ));
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    const B: Bounds = Bounds {
        scale: 0.15,
        anisotropy: 0.12,
        perspective: 0.15,
        prior_move: 0.1,
        hint_move: 0.07,
    };

    #[test]
    fn a_similarity_has_no_anisotropy_or_perspective() {
        let (s, c) = (2.0 * 0.1f64.sin(), 2.0 * 0.1f64.cos());
        let h = Homography::new(c, -s, 30.0, s, c, 12.0, 0.0, 0.0, 1.0);
        let sh = shape(&h, (100, 80)).unwrap();
        assert!((sh.scale - 2.0).abs() < 1e-9);
        assert!(sh.anisotropy.abs() < 1e-9 && sh.perspective.abs() < 1e-9);
        let r = Reference {
            scale: Some(2.0),
            prior: None,
            hint_start: None,
        };
        assert_eq!(implausible(&h, (100, 80), &r, &B), None);
    }

    #[test]
    fn the_default_scale_bound_keeps_the_true_maps_and_refuses_the_coarse_drift() {
        let r = Reference {
            scale: Some(1.4286),
            prior: None,
            hint_start: None,
        };
        let at =
            |k: f64| Homography::new(1.4286 * k, 0.0, 20.0, 0.0, 1.4286 * k, 25.0, 0.0, 0.0, 1.0);
        // The tuning part's worst true map, 5.5% from the hint, on either side.
        for k in [0.945, 1.055] {
            assert_eq!(
                implausible(&at(k), (200, 150), &r, &DEFAULT_BOUNDS),
                None,
                "{k}"
            );
        }
        // The low-texture crop's coarse optimum, 8.5% below the hint.
        let why = implausible(&at(0.915), (200, 150), &r, &DEFAULT_BOUNDS).expect("refused");
        assert!(why.contains("scale") && why.contains("±8%"), "{why}");
    }

    #[test]
    fn the_night_street_optimum_is_rejected() {
        // Scales 1.47 and 1.62 on the axes where the hint says 2.0.
        let h = Homography::new(1.47, 0.0, 30.0, 0.0, 1.62, 12.0, 0.0, 0.0, 1.0);
        let r = Reference {
            scale: Some(2.0),
            prior: None,
            hint_start: None,
        };
        let why = implausible(&h, (100, 80), &r, &B).unwrap();
        assert!(why.contains("scale"), "{why}");
        // Without a hint the scale is free, but the stretch is still more than a rig does.
        let free = Reference {
            scale: None,
            prior: None,
            hint_start: None,
        };
        let h = Homography::new(1.4, 0.0, 30.0, 0.0, 1.62, 12.0, 0.0, 0.0, 1.0);
        assert!(implausible(&h, (100, 80), &free, &B)
            .unwrap()
            .contains("anisotropy"));
        // A strong keystone.
        let k = Homography::new(2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.004, 0.0, 1.0);
        // (Its Jacobian at the centre is anisotropic too: either bound may name it.)
        let why = implausible(&k, (100, 80), &free, &B).unwrap();
        assert!(
            why.contains("perspective") || why.contains("anisotropy"),
            "{why}"
        );
        let only_perspective = Bounds {
            anisotropy: f64::INFINITY,
            ..B
        };
        assert!(implausible(&k, (100, 80), &free, &only_perspective)
            .is_some_and(|w| w.contains("perspective")));
        // Far from the prior.
        let p = Homography::new(2.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0);
        let moved = Homography::new(2.0, 0.0, 40.0, 0.0, 2.0, 0.0, 0.0, 0.0, 1.0);
        let r = Reference {
            scale: None,
            prior: Some(p),
            hint_start: None,
        };
        assert!(implausible(&moved, (100, 80), &r, &B)
            .unwrap()
            .contains("prior"));
    }

    #[test]
    fn a_claim_far_from_the_hints_centred_start_is_rejected() {
        // A 100×80 source onto a 400×320 destination by the hint 2.0: the centred scaling puts
        // the source centre (49.5, 39.5) on the destination centre (199.5, 159.5).
        let start = crate::register::dense::centred_scaling((100, 80), (400, 320), 2.0);
        let r = Reference {
            scale: Some(2.0),
            prior: None,
            hint_start: Some(start),
        };
        // The footprint's long side is 200 px: 10 px (5%) is within the 7% bound, 20 px not.
        let near = Homography::new(
            2.0,
            0.0,
            start[(0, 2)] + 10.0,
            0.0,
            2.0,
            start[(1, 2)],
            0.0,
            0.0,
            1.0,
        );
        assert_eq!(implausible(&near, (100, 80), &r, &B), None);
        let far = Homography::new(
            2.0,
            0.0,
            start[(0, 2)],
            0.0,
            2.0,
            start[(1, 2)] + 20.0,
            0.0,
            0.0,
            1.0,
        );
        let why = implausible(&far, (100, 80), &r, &B).unwrap();
        assert!(
            why.contains("centre moved 20.0 px") && why.contains("10.0%"),
            "{why}"
        );
        // A prior takes precedence: the hint's centre is not judged then.
        let with_prior = Reference {
            prior: Some(far),
            ..r
        };
        assert_eq!(implausible(&far, (100, 80), &with_prior, &B), None);
    }
}
