//! Starts around a known alignment, and the stability of what they converge to.
//!
//! A prior (calibration, camera metadata, a scale hint) is only approximately right: a few
//! percent of the footprint in position, a few percent in scale, a degree or two in rotation. One
//! start from it lands in whichever basin it happens to sit in, and on cross-modal pairs nearby
//! basins are common (an edge in the thermal frame lines up with a parallel edge in the visible
//! one). Starting also from the prior moved by its own uncertainty, and refining each, finds the
//! best of those basins, and tells whether the winner is unique: when another optimum far from it
//! scores nearly as well, the registration is ambiguous and must not be reported as a success.
use super::local_scale;
use crate::geometry::Homography;

/// Where `h` puts the source frame: its centre in dst px and its long side's length there.
pub(crate) struct Footprint {
    pub centre: (f64, f64),
    pub long_side: f64,
}

pub(crate) fn footprint(src: (usize, usize), h: &Homography) -> Footprint {
    let c = ((src.0 as f64 - 1.0) / 2.0, (src.1 as f64 - 1.0) / 2.0);
    let s = local_scale(h, c).unwrap_or(1.0);
    let w = h[(2, 0)] * c.0 + h[(2, 1)] * c.1 + h[(2, 2)];
    Footprint {
        centre: (
            (h[(0, 0)] * c.0 + h[(0, 1)] * c.1 + h[(0, 2)]) / w,
            (h[(1, 0)] * c.0 + h[(1, 1)] * c.1 + h[(1, 2)]) / w,
        ),
        long_side: s * src.0.max(src.1) as f64,
    }
}

/// `h` followed by a move of `d` dst px in each of 8 directions, k·45° from +x.
pub(crate) fn ring(h: &Homography, d: f64) -> impl Iterator<Item = Homography> + '_ {
    (0..8).map(move |k| {
        let a = k as f64 * std::f64::consts::FRAC_PI_4;
        Homography::new(1.0, 0.0, d * a.cos(), 0.0, 1.0, d * a.sin(), 0.0, 0.0, 1.0) * h
    })
}

/// `h` and, for `spread` > 0, `h` moved by ±`spread` of the footprint's long side in x and in y,
/// scaled by 1 ± `spread` and rotated by ±`rot_deg` about the footprint's centre: 9 starts.
pub fn around(src: (usize, usize), h: &Homography, spread: f64, rot_deg: f64) -> Vec<Homography> {
    let mut out = vec![*h];
    if spread.is_nan() || spread <= 0.0 {
        return out;
    }
    let fp = footprint(src, h);
    let hc = fp.centre;
    let d = spread * fp.long_side;
    for (tx, ty) in [(d, 0.0), (-d, 0.0), (0.0, d), (0.0, -d)] {
        out.push(Homography::new(1.0, 0.0, tx, 0.0, 1.0, ty, 0.0, 0.0, 1.0) * h);
    }
    let about = |a: f64, b: f64, cc: f64, dd: f64| {
        Homography::new(
            a,
            b,
            hc.0 - (a * hc.0 + b * hc.1),
            cc,
            dd,
            hc.1 - (cc * hc.0 + dd * hc.1),
            0.0,
            0.0,
            1.0,
        )
    };
    for k in [1.0 + spread, 1.0 - spread] {
        out.push(about(k, 0.0, 0.0, k) * h);
    }
    for deg in [rot_deg, -rot_deg] {
        let (sn, cs) = deg.to_radians().sin_cos();
        out.push(about(cs, -sn, sn, cs) * h);
    }
    out
}

/// `h` moved by `px` source px (at the footprint's centre scale) in 8 directions. The optimum the
/// starts reach can sit next to a better one that the coarse levels cannot tell from it: an
/// edge of the thermal frame one edge off in the visible one. Refining from these moves finds it.
pub fn hops(src: (usize, usize), h: &Homography, px: f64) -> Vec<Homography> {
    let c = ((src.0 as f64 - 1.0) / 2.0, (src.1 as f64 - 1.0) / 2.0);
    ring(h, px * local_scale(h, c).unwrap_or(1.0)).collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::eval::ErrorUnit;

    #[test]
    fn starts_are_the_prior_and_eight_moves_of_the_stated_size() {
        let h = Homography::new(2.0, 0.0, 30.0, 0.0, 2.0, 20.0, 0.0, 0.0, 1.0);
        let s = around((100, 80), &h, 0.03, 2.0);
        assert_eq!(s.len(), 9);
        assert_eq!(s[0], h);
        // A 3% translation of a 200-px footprint: 6 dst px at every corner.
        let e = s[1].corner_error(&h, (100, 80), ErrorUnit::Dst);
        assert!((e - 6.0).abs() < 1e-9, "{e}");
        for o in &s[1..] {
            let e = o.corner_error(&h, (100, 80), ErrorUnit::Dst);
            assert!(e > 1.0 && e < 10.0, "{e}");
        }
        assert_eq!(around((100, 80), &h, 0.0, 2.0).len(), 1);
    }
}
