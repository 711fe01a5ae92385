//! Cross-modal test pairs with an exact truth: registered infrared/visible pairs (TNO), the
//! infrared image shrunk by 1.5–3× (a thermal camera's lower resolution), cropped to 90% of the
//! field of view and moved by a random homography (corners ±4%, rotation ±3°).
//!
//! The thermal pixel p shows infrared pixel `H·p`, with H = A · C · G: G the random homography
//! (thermal frame → itself), C the centring offset of the crop, A the scaling from the shrunk to
//! the full frame (`x_full = f·(x + 0.5) − 0.5`, pixel centres at integers). The truth thermal
//! px → visible px is R · H, R the pair's correction infrared px → visible px ([`TNO_TRUTH`]:
//! the published pairs are not exactly registered). Each thermal pixel is sampled from the
//! infrared image blurred by σ = 0.5·f (so shrinking does not alias), bilinearly, clamped to
//! the edge where the moved frame leaves the image.
use crate::eval::nmi::{detrend, to_f32, NmiOptions, PlaneF};
use crate::eval::{random_homography, PairScore, SynthOptions, TruthPair, TruthSet};
use crate::geometry::Homography;
use crate::image::Gray8;
use crate::rng::SplitMix64;
use crate::{Error, Result};
use std::path::Path;

/// The TNO pairs are registered only to several pixels (up to ~15 visible px at the corners:
/// shifts, scale differences of up to ~5% and small rotations), as much as 6 thermal pixels
/// after shrinking, more than the 3 px target. Each pair was re-registered at full resolution by
/// `examples/tno_truth.rs` (`docs/CROSSMODAL.md`, "Truth"): NMI of the intensities
/// ([`truth_planes`], [`TRUTH_NMI`]) maximised over an affine map, checked against an
/// independent second criterion (NMI of gradient magnitudes). Each row: the pair, its
/// correction `visible px ← infrared px` (row-major, h33 = 1), and whether the two criteria
/// agreed within 1.5 visible px mean corner distance. Only verified corrections are applied
/// ([`tno_correction`]); unverified pairs keep the published registration, their errors are
/// reported but the accuracy target is asserted on verified pairs only.
#[rustfmt::skip]
pub const TNO_TRUTH: [(&str, [f64; 9], bool); 25] = [
    ("01", [0.99139370, -0.01043188, 5.29968169, 0.01616941, 0.98591696, 7.53540324, 0.0, 0.0, 1.00000000], false),
    ("02", [0.99791362, 0.04016274, -1.87166156, -0.00156478, 1.01330065, 2.58865801, 0.0, 0.0, 1.00000000], false),
    ("03", [0.99817442, -0.01290945, 3.78657668, 0.00638953, 0.95383893, -2.24157649, 0.0, 0.0, 1.00000000], true),
    ("04", [0.99726163, -0.00704152, 3.76210091, -0.01199666, 0.93806071, 10.22076417, 0.0, 0.0, 1.00000000], false),
    ("05", [1.00117542, 0.00789212, -4.83277726, 0.00688461, 0.97867450, 4.07826078, 0.0, 0.0, 1.00000000], false),
    ("06", [0.97076785, -0.04774009, 14.47890735, -0.02179439, 0.95001129, 15.46558214, 0.0, 0.0, 1.00000000], false),
    ("07", [1.00173310, -0.00034662, -0.61427670, -0.00034662, 1.00242635, -0.20266504, 0.0, 0.0, 1.00000000], true),
    ("08", [0.99188862, -0.00313394, -1.51602066, -0.00055305, 1.08406339, -2.58010890, 0.0, 0.0, 1.00000000], false),
    ("09", [1.03392782, -0.05277660, 3.88706259, -0.03338928, 1.04792977, -0.19309683, 0.0, 0.0, 1.00000000], false),
    ("10", [0.99624343, 0.00203481, 0.46288816, 0.00046957, 1.00000000, 1.53747183, 0.0, 0.0, 1.00000000], true),
    ("11", [1.00833663, -0.00130771, -5.47410732, 0.00359619, 1.02827916, -5.71169407, 0.0, 0.0, 1.00000000], false),
    ("12", [1.01798097, 0.00277888, -8.25146829, -0.00114424, 1.02615414, -6.26746078, 0.0, 0.0, 1.00000000], true),
    ("13", [1.02255794, -0.00065385, -9.02239379, -0.00326927, 1.08271246, -14.49460992, 0.0, 0.0, 1.00000000], false),
    ("14", [0.99543605, 0.00704152, -1.71166284, 0.00260797, 1.00665032, -2.91212439, 0.0, 0.0, 1.00000000], true),
    ("15", [1.01961560, 0.00000000, -8.07102947, 0.00130771, 1.02615414, -7.40133946, 0.0, 0.0, 1.00000000], false),
    ("16", [0.98872103, -0.00555775, 6.61355783, 0.00850010, 0.99427878, -2.15886603, 0.0, 0.0, 1.00000000], true),
    ("17", [0.99269768, 0.00847590, -4.19888380, 0.00352076, 1.00286877, 0.51251830, 0.0, 0.0, 1.00000000], true),
    ("18", [1.01127897, 0.00245195, -6.97880484, -0.00506736, 1.01912521, -3.85026126, 0.0, 0.0, 1.00000000], true),
    ("19", [1.01978377, 0.11786668, -21.52925576, -0.01030985, 1.05099197, -7.57030155, 0.0, 0.0, 1.00000000], false),
    ("20", [0.97325011, -0.02034106, 10.16247696, -0.02591395, 1.00613018, 7.13954487, 0.0, 0.0, 1.00000000], false),
    ("21", [0.99413207, 0.00430315, -1.48680369, -0.00221677, 0.99856562, 0.63751823, 0.0, 0.0, 1.00000000], true),
    ("22", [1.00586793, -0.00821511, -1.26350929, 0.00143438, 1.03194763, -10.79753004, 0.0, 0.0, 1.00000000], false),
    ("23", [0.99295848, 0.00286877, 2.75065195, 0.00104319, 0.95540371, 9.29636944, 0.0, 0.0, 1.00000000], false),
    ("24", [0.99039987, -0.03714835, 9.69577620, -0.02796561, 1.06553136, -3.91239957, 0.0, 0.0, 1.00000000], false),
    ("25", [0.99610344, -0.00140276, 1.38904949, 0.00015586, 1.01044279, -1.69626503, 0.0, 0.0, 1.00000000], false),
];

/// The criterion the truth maximises: 32 bins, σ = 1 level px, 8% border left out.
pub const TRUTH_NMI: NmiOptions = NmiOptions {
    bins: 32,
    sigma: 1.0,
    margin: 0.08,
};

/// Both images lose their Gaussian blur of this σ (full px) before the truth's NMI: the
/// cameras' vignetting and the sky's gradient otherwise pull the optimum towards aligning
/// them (without it the two criteria agreed on 2 pairs instead of 9, and NMI ran to the search
/// bound on 9; docs "Truth").
pub const TRUTH_DETREND_SIGMA: f32 = 16.0;

/// The planes the truth's criterion compares: intensities as f32, detrended by `sigma`
/// (0: not detrended).
pub fn truth_planes(ir: &Gray8, vi: &Gray8, sigma: f32) -> (PlaneF, PlaneF) {
    let (a, b) = (to_f32(ir), to_f32(vi));
    if sigma > 0.0 {
        (detrend(&a, sigma), detrend(&b, sigma))
    } else {
        (a, b)
    }
}

/// The truth correction of a TNO pair (visible px ← infrared px) and whether it is verified;
/// the identity and false for unverified or unknown names.
pub fn tno_correction(name: &str) -> (Homography, bool) {
    TNO_TRUTH
        .iter()
        .find(|(n, ..)| *n == name)
        .filter(|(.., ok)| *ok)
        .map_or((Homography::identity(), false), |(_, h, _)| {
            (Homography::from_row_slice(h), true)
        })
}

#[derive(Clone, Debug, PartialEq)]
pub struct CrossModalOptions {
    pub seed: u64,
    /// Shrink factor drawn uniformly from this range (also the truth's scale, dst px per src px).
    pub shrink: (f64, f64),
    pub corner_jitter: f64,
    pub max_rotation_deg: f64,
    /// Share of the shrunk frame the thermal image keeps (a narrower field of view).
    pub crop: f64,
    /// Random draws per image pair.
    pub draws: usize,
}

impl Default for CrossModalOptions {
    fn default() -> Self {
        CrossModalOptions {
            seed: 7,
            shrink: (1.5, 3.0),
            corner_jitter: 0.04,
            max_rotation_deg: 3.0,
            crop: 0.9,
            draws: 1,
        }
    }
}

/// One generated pair: `thermal` (src) onto `visible` (dst), `truth` thermal px → visible px.
#[derive(Clone, Debug)]
pub struct CrossModalPair {
    pub name: String,
    pub thermal: Gray8,
    pub visible: Gray8,
    pub truth: Homography,
    pub shrink: f64,
    /// Whether the truth was verified (see [`TNO_TRUTH`]).
    pub verified: bool,
}

/// Loads the registered pairs `dir/ir/NN.png`, `dir/vi/NN.png` as gray, sorted by name.
pub fn load_registered(dir: &Path) -> Result<Vec<(String, Gray8, Gray8)>> {
    let ir_dir = dir.join("ir");
    let mut names: Vec<String> = std::fs::read_dir(&ir_dir)
        .map_err(|e| Error::io(&ir_dir, e))?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".png"))
        .collect();
    names.sort();
    let mut out = Vec::with_capacity(names.len());
    for n in names {
        let ir = crate::io::read::load_rgb(&ir_dir.join(&n))?;
        let vi = crate::io::read::load_rgb(&dir.join("vi").join(&n))?;
        if (ir.width, ir.height) != (vi.width, vi.height) {
            return Err(Error::InvalidInput(format!("{n}: ir and vi sizes differ")));
        }
        out.push((
            n.trim_end_matches(".png").to_string(),
            crate::cpu::gray::gray_of(&ir),
            crate::cpu::gray::gray_of(&vi),
        ));
    }
    if out.is_empty() {
        return Err(Error::InvalidInput(format!("{}: no pairs", dir.display())));
    }
    Ok(out)
}

/// Bilinear sample of an f32 image at (u, v), clamped to the edge.
fn sample(img: &[f32], w: usize, h: usize, u: f64, v: f64) -> f64 {
    let u = u.clamp(0.0, (w - 1) as f64);
    let v = v.clamp(0.0, (h - 1) as f64);
    let (x0, y0) = (u.floor() as usize, v.floor() as usize);
    let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
    let (fx, fy) = (u - x0 as f64, v - y0 as f64);
    let p = |x: usize, y: usize| img[y * w + x] as f64;
    let top = p(x0, y0) + fx * (p(x1, y0) - p(x0, y0));
    let bot = p(x0, y1) + fx * (p(x1, y1) - p(x0, y1));
    top + fy * (bot - top)
}

/// Generates one pair from a registered (ir, vi) pair (module doc).
pub fn make_pair(
    name: &str,
    ir: &Gray8,
    vi: &Gray8,
    opts: &CrossModalOptions,
    rng: &mut SplitMix64,
) -> CrossModalPair {
    let (correction, verified) = tno_correction(name.split('#').next().unwrap_or(name));
    make_pair_with(name, ir, vi, &correction, verified, opts, rng)
}

/// [`make_pair`] with the pair's correction (visible px ← infrared px) given by the caller.
pub fn make_pair_with(
    name: &str,
    ir: &Gray8,
    vi: &Gray8,
    correction: &Homography,
    verified: bool,
    opts: &CrossModalOptions,
    rng: &mut SplitMix64,
) -> CrossModalPair {
    let f = opts.shrink.0 + rng.next_f64() * (opts.shrink.1 - opts.shrink.0);
    let (sw, sh) = (ir.width as f64 / f, ir.height as f64 / f);
    let tw = ((opts.crop * sw).round() as usize).max(8);
    let th = ((opts.crop * sh).round() as usize).max(8);
    let synth = SynthOptions {
        corner_jitter: opts.corner_jitter,
        max_rotation_deg: opts.max_rotation_deg,
        ..SynthOptions::default()
    };
    let g = random_homography((tw, th), &synth, rng);
    let (ox, oy) = ((sw - tw as f64) / 2.0, (sh - th as f64) / 2.0);
    let c = Homography::new(1.0, 0.0, ox, 0.0, 1.0, oy, 0.0, 0.0, 1.0);
    let a = Homography::new(f, 0.0, 0.5 * f - 0.5, 0.0, f, 0.5 * f - 0.5, 0.0, 0.0, 1.0);
    let ir_truth = a * c * g;
    let ir_truth = ir_truth / ir_truth[(2, 2)];
    let truth = correction * ir_truth;
    let truth = truth / truth[(2, 2)];
    let blurred = crate::cpu::dense_field::blur(ir, (0.5 * f) as f32);
    let mut thermal = Gray8::new(tw, th);
    for y in 0..th {
        for x in 0..tw {
            let (xf, yf) = (x as f64, y as f64);
            let t = &ir_truth;
            let w = t[(2, 0)] * xf + t[(2, 1)] * yf + t[(2, 2)];
            let u = (t[(0, 0)] * xf + t[(0, 1)] * yf + t[(0, 2)]) / w;
            let v = (t[(1, 0)] * xf + t[(1, 1)] * yf + t[(1, 2)]) / w;
            let val = sample(&blurred, ir.width, ir.height, u, v);
            thermal.data[y * tw + x] = (val + 0.5).floor().clamp(0.0, 255.0) as u8;
        }
    }
    CrossModalPair {
        name: name.to_string(),
        thermal,
        visible: vi.clone(),
        truth,
        shrink: f,
        verified,
    }
}

/// The whole set: `opts.draws` pairs per registered pair, one seeded stream for all.
pub fn make_set(
    registered: &[(String, Gray8, Gray8)],
    opts: &CrossModalOptions,
) -> Vec<CrossModalPair> {
    let mut rng = SplitMix64::new(opts.seed);
    let mut out = Vec::new();
    for d in 0..opts.draws.max(1) {
        for (name, ir, vi) in registered {
            let label = if opts.draws > 1 {
                format!("{name}#{d}")
            } else {
                name.clone()
            };
            out.push(make_pair(&label, ir, vi, opts, &mut rng));
        }
    }
    out
}

/// Writes the set as `NNN_thermal.png`, `NNN_visible.png` and `TRUTH.json` (the format of
/// `irfuse eval-register`, src = thermal), for the OpenCV comparison script.
pub fn write_set(pairs: &[CrossModalPair], dir: &Path) -> Result<TruthSet> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let pairs = pairs
        .iter()
        .enumerate()
        .map(|(i, p)| write_pair_files(dir, &format!("{i:03}"), p))
        .collect::<Result<Vec<_>>>()?;
    let set = TruthSet { pairs };
    set.write(dir)?;
    Ok(set)
}

/// Writes `p`'s frames as `STEM_thermal.png` and `STEM_visible.png` in `dir`; returns the
/// TRUTH.json entry naming them (src = thermal) with the pair's truth and scale hint.
pub(crate) fn write_pair_files(dir: &Path, stem: &str, p: &CrossModalPair) -> Result<TruthPair> {
    let (s, d) = (format!("{stem}_thermal.png"), format!("{stem}_visible.png"));
    crate::io::write::write_gray_atomic(&dir.join(&s), &p.thermal)?;
    crate::io::write::write_gray_atomic(&dir.join(&d), &p.visible)?;
    Ok(TruthPair {
        src: s,
        dst: d,
        homography: p.truth.rows(),
        scale_hint: Some(p.shrink),
        ..TruthPair::default()
    })
}

/// A score in thermal pixels; `success` is what the method reported, `est` what it returned.
pub fn score(
    pair: &CrossModalPair,
    method: &str,
    est: Option<&Homography>,
    success: bool,
    inliers: usize,
    ms: f64,
) -> PairScore {
    let error_px = est.map(|h| {
        h.corner_error(
            &pair.truth,
            (pair.thermal.width, pair.thermal.height),
            crate::geometry::ErrorUnit::Src,
        )
    });
    PairScore {
        src: pair.name.clone(),
        dst: method.to_string(),
        registration: if success {
            method.to_string()
        } else {
            "failed".into()
        },
        error_px,
        inliers,
        ms,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The stored table must stay the optimum of its criterion: each applied (verified)
    /// correction scores a higher NMI than the published registration. At half resolution so
    /// that all pairs take about 2 s.
    #[test]
    fn verified_corrections_raise_nmi_over_the_published_registration() {
        let dir = Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../shared/data/ivf/tno"
        ));
        let reg = load_registered(dir).expect("TNO pairs missing");
        let mut checked = 0;
        for (name, ir, vi) in &reg {
            let (h, verified) = tno_correction(name);
            if !verified {
                continue;
            }
            let (a, b) = truth_planes(ir, vi, TRUTH_DETREND_SIGMA);
            let level = crate::eval::nmi::Level::new(&a, &b, 2, &TRUTH_NMI);
            let (stored, published) = (level.nmi(&h), level.nmi(&Homography::identity()));
            assert!(
                stored > published,
                "{name}: NMI {stored:.5} with the stored correction, {published:.5} published"
            );
            checked += 1;
        }
        let listed = TNO_TRUTH.iter().filter(|(.., ok)| *ok).count();
        assert_eq!(
            checked, listed,
            "a verified pair of the table is missing from the data"
        );
    }

    #[test]
    fn truth_maps_thermal_pixels_onto_the_infrared_content() {
        // A horizontal ramp: the thermal value at p must be the ramp at the x of H·p.
        let (w, h) = (120, 90);
        let ir = Gray8::from_vec(w, h, (0..w * h).map(|i| (i % w) as u8 * 2).collect());
        let mut rng = SplitMix64::new(3);
        let p = make_pair("t", &ir, &ir, &CrossModalOptions::default(), &mut rng);
        assert!(p.shrink >= 1.5 && p.shrink <= 3.0);
        let (x, y) = (p.thermal.width / 2, p.thermal.height / 2);
        let q =
            crate::geometry::transfer(&p.truth, &crate::geometry::Point::new(x as f64, y as f64))
                .unwrap();
        let got = p.thermal.get(x, y) as f64;
        assert!((got - 2.0 * q.x).abs() <= 1.5, "{got} vs {}", 2.0 * q.x);
    }
}
