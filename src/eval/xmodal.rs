//! The cross-modal evaluation set across scene types: every registered infrared/visible source
//! in `../shared/data/ivf/` (TNO, MSRS day and night, M3FD) made into thermal-camera pairs as
//! [`crate::eval::crossmodal`] does (infrared shrunk 1.5–3×, moved, exact truth by composing the
//! warp with the source pair's verified correction), plus pairs derived from them that probe
//! the ways a registration can claim a wrong answer:
//!
//! - `lowlight`: the visible frame of a day scene darkened to a fifth and given sensor noise
//!   (a night street's dark, noisy frame with the geometry still known);
//! - `low-texture`: the thermal frame cut from the quarter of the infrared image with the least
//!   gradient energy;
//! - `wrong-scene`: the thermal frame of one scene with the visible frame of another (no truth:
//!   any claimed success is a false one);
//! - `repeated`: TNO 21 (a facade with a row of repeated elements) gets its own subset.
//!
//! Each scene belongs to the tuning part or to the held-out part, by the table in
//! `docs/xmodal_split.txt` (fixed before any result on the set was looked at). Derived pairs
//! inherit their scene's part; a wrong-scene pair uses two scenes of the same part.
//!
//! Every pair also carries a camera prior: its truth off by 3% in scale and 3% of the footprint
//! in x and y (signs drawn per pair), the `--modes prior` start.
use crate::eval::crossmodal::{
    make_pair_with, tno_correction, write_pair_files, CrossModalOptions, CrossModalPair,
};
use crate::eval::{TruthPair, TruthSet};
use crate::geometry::Homography;
use crate::image::Gray8;
use crate::rng::SplitMix64;
use crate::{Error, Result};
use std::path::Path;

/// The split table (scene → part), compiled in so the set cannot drift from the committed file.
pub const SPLIT: &str = include_str!("../../docs/xmodal_split.txt");

/// Where the verified corrections of the MSRS and M3FD pairs are kept (read at run time, so
/// that re-verifying a pair does not rebuild the crate).
pub const EXTRA_TRUTH_FILE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/docs/xmodal_truth.txt");

/// One verified correction: scene id, visible px ← infrared px, whether it is verified.
pub type Correction = (String, Homography, bool);

/// Parses the corrections file: `scene yes|no h11 h12 h13 h21 h22 h23 h31 h32 h33` a line
/// (`#` comments). The corrections come from `scripts/msrs-truth-mind.py` run on the pairs
/// (`docs/CROSSMODAL.md`, "Evaluation set"): criterion B (NMI of gradient magnitudes) and
/// criterion C (SAD of MIND descriptors) within 1.5 visible px, neither at its search bound.
pub fn parse_corrections(text: &str) -> Result<Vec<Correction>> {
    let mut out = Vec::new();
    for (i, l) in text.lines().enumerate() {
        let l = l.trim();
        if l.is_empty() || l.starts_with('#') {
            continue;
        }
        let f: Vec<&str> = l.split_whitespace().collect();
        let bad = || Error::InvalidInput(format!("corrections line {}: {l:?}", i + 1));
        if f.len() != 11 {
            return Err(bad());
        }
        let v: Vec<f64> = f[2..]
            .iter()
            .map(|x| x.parse::<f64>().map_err(|_| bad()))
            .collect::<Result<_>>()?;
        out.push((
            f[0].to_string(),
            Homography::from_row_slice(&v),
            f[1] == "yes",
        ));
    }
    Ok(out)
}

/// [`parse_corrections`] of [`EXTRA_TRUTH_FILE`].
pub fn extra_corrections() -> Result<Vec<Correction>> {
    let p = Path::new(EXTRA_TRUTH_FILE);
    parse_corrections(&std::fs::read_to_string(p).map_err(|e| Error::io(p, e))?)
}

/// A registered infrared/visible scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// `source/name`, as in the split table.
    pub id: String,
    /// Base subset: `tno`, `tno-unverified`, `repeated`, `msrs-day`, `msrs-night`, `m3fd`.
    pub subset: String,
    pub part: String,
    pub ir: Gray8,
    pub vi: Gray8,
    /// visible px ← infrared px.
    pub correction: Homography,
    pub verified: bool,
    /// A daylight scene (the low-light variant is made from these).
    pub day: bool,
}

/// The part of each scene in [`SPLIT`].
pub fn split_table() -> Vec<(String, String)> {
    SPLIT
        .lines()
        .map(str::trim)
        .filter(|l| !l.is_empty() && !l.starts_with('#'))
        .filter_map(|l| {
            let mut it = l.split_whitespace();
            Some((it.next()?.to_string(), it.next()?.to_string()))
        })
        .collect()
}

fn part_of(table: &[(String, String)], id: &str) -> Result<String> {
    table
        .iter()
        .find(|(s, _)| s == id)
        .map(|(_, p)| p.clone())
        .ok_or_else(|| Error::InvalidInput(format!("scene {id} is not in docs/xmodal_split.txt")))
}

fn load_gray(p: &Path) -> Result<Gray8> {
    Ok(crate::cpu::gray::gray_of(&crate::io::read::load_rgb(p)?))
}

fn extra_correction(extra: &[Correction], id: &str) -> (Homography, bool) {
    extra
        .iter()
        .find(|(n, ..)| n == id)
        .map_or((Homography::identity(), false), |(_, h, ok)| (*h, *ok))
}

/// Loads every scene under `ivf` (`tno/{ir,vi}/NN.png`, `msrs/{ir,vi}_NAME.png`,
/// `m3fd/{ir,vi}_NAME.png`), sorted by id. MSRS and M3FD scenes without a verified correction
/// in `extra` keep the published registration (off by several px: data/README.md) and an
/// `-unverified` subset.
pub fn load_scenes(ivf: &Path, extra: &[Correction]) -> Result<Vec<Scene>> {
    let table = split_table();
    let mut out = Vec::new();
    for (name, ir, vi) in crate::eval::crossmodal::load_registered(&ivf.join("tno"))? {
        let id = format!("tno/{name}");
        let (correction, verified) = tno_correction(&name);
        let subset = match (name.as_str(), verified) {
            ("21", _) => "repeated",
            (_, true) => "tno",
            (_, false) => "tno-unverified",
        };
        out.push(Scene {
            part: part_of(&table, &id)?,
            id,
            subset: subset.into(),
            ir,
            vi,
            correction,
            verified,
            // TNO mixes day and night scenes and does not label them: none is darkened again.
            day: false,
        });
    }
    for source in ["msrs", "m3fd"] {
        let dir = ivf.join(source);
        let mut names: Vec<String> = std::fs::read_dir(&dir)
            .map_err(|e| Error::io(&dir, e))?
            .filter_map(|e| e.ok())
            .map(|e| e.file_name().to_string_lossy().into_owned())
            .filter_map(|n| {
                n.strip_prefix("ir_")
                    .and_then(|r| r.strip_suffix(".png"))
                    .map(str::to_string)
            })
            .collect();
        names.sort();
        for name in names {
            let id = format!("{source}/{name}");
            let (correction, verified) = extra_correction(extra, &id);
            let ir = load_gray(&dir.join(format!("ir_{name}.png")))?;
            let vi = load_gray(&dir.join(format!("vi_{name}.png")))?;
            let night = source == "msrs" && name.ends_with('N');
            let base = match (source, night) {
                ("msrs", true) => "msrs-night",
                ("msrs", false) => "msrs-day",
                _ => source,
            };
            out.push(Scene {
                part: part_of(&table, &id)?,
                // Unverified: their own pairs are reported apart (truth uncertain by 10-20 px),
                // and they still serve as the other scene of wrong-scene pairs.
                subset: if verified {
                    base.to_string()
                } else {
                    format!("{base}-unverified")
                },
                id,
                ir,
                vi,
                correction,
                verified,
                day: !night,
            });
        }
    }
    Ok(out)
}

/// Loads the further TNO scenes written by `scripts/tno-more-pairs.py` (`dir/{ir,vi}/NAME.png`,
/// scene ids `tno-more/NAME`), sorted by name. Each takes its correction from `extra` (verified
/// by the TNO rule, `examples/tno_truth.rs`, or the MSRS rule, `scripts/msrs-truth-mind.py`:
/// `docs/xmodal_truth.txt`); one without a verified correction is `tno-more-unverified` and
/// serves only as the other scene of wrong-scene pairs. They are all held out
/// (`docs/xmodal_split.txt`): nothing was tuned on them.
pub fn load_more_scenes(dir: &Path, extra: &[Correction]) -> Result<Vec<Scene>> {
    let table = split_table();
    let mut out = Vec::new();
    for (name, ir, vi) in crate::eval::crossmodal::load_registered(dir)? {
        let id = format!("tno-more/{name}");
        let (correction, verified) = extra_correction(extra, &id);
        out.push(Scene {
            part: part_of(&table, &id)?,
            subset: if verified {
                "tno-more".into()
            } else {
                "tno-more-unverified".into()
            },
            id,
            ir,
            vi,
            correction,
            verified,
            // Mostly night frames of image intensifiers; TNO does not label day and night.
            day: false,
        });
    }
    Ok(out)
}

/// One pair of the set.
#[derive(Clone, Debug)]
pub struct XPair {
    pub pair: CrossModalPair,
    pub subset: String,
    pub part: String,
    /// The truth off by a few percent (the `prior` start).
    pub prior: Homography,
    /// No true alignment exists (wrong scene).
    pub no_truth: bool,
}

/// The visible frame of a night street: a fifth of the light, then read noise (σ 2.5 levels).
pub fn lowlight(vi: &Gray8, rng: &mut SplitMix64) -> Gray8 {
    let mut out = vi.clone();
    for v in out.data.iter_mut() {
        let x = 0.2 * *v as f64 + 2.5 * rng.gaussian();
        *v = x.round().clamp(0.0, 255.0) as u8;
    }
    out
}

/// The quarter-size window (half width, half height) of `img` with the least gradient energy,
/// among a 3×3 grid of positions: its top-left corner.
pub fn flattest_window(img: &Gray8) -> (usize, usize) {
    let (w, h) = (img.width, img.height);
    let (ww, wh) = (w / 2, h / 2);
    let energy = |x0: usize, y0: usize| -> f64 {
        let mut e = 0.0;
        for y in y0.max(1)..(y0 + wh).min(h - 1) {
            for x in x0.max(1)..(x0 + ww).min(w - 1) {
                let gx = img.get(x + 1, y) as f64 - img.get(x - 1, y) as f64;
                let gy = img.get(x, y + 1) as f64 - img.get(x, y - 1) as f64;
                e += gx.abs() + gy.abs();
            }
        }
        e
    };
    let mut best = (0, 0, f64::INFINITY);
    for j in 0..3 {
        for i in 0..3 {
            let (x0, y0) = (i * (w - ww) / 2, j * (h - wh) / 2);
            let e = energy(x0, y0);
            if e < best.2 {
                best = (x0, y0, e);
            }
        }
    }
    (best.0, best.1)
}

/// `truth` off by ±`frac` in scale about the footprint's centre and ±`frac` of the footprint's
/// long side in x and in y, signs from `rng`.
pub fn perturbed_prior(
    truth: &Homography,
    src: (usize, usize),
    frac: f64,
    rng: &mut SplitMix64,
) -> Homography {
    let mut sign = || if rng.next_f64() < 0.5 { -1.0 } else { 1.0 };
    let c = ((src.0 as f64 - 1.0) / 2.0, (src.1 as f64 - 1.0) / 2.0);
    let w = truth[(2, 0)] * c.0 + truth[(2, 1)] * c.1 + truth[(2, 2)];
    let hc = (
        (truth[(0, 0)] * c.0 + truth[(0, 1)] * c.1 + truth[(0, 2)]) / w,
        (truth[(1, 0)] * c.0 + truth[(1, 1)] * c.1 + truth[(1, 2)]) / w,
    );
    let s = crate::register::dense::local_scale_at(truth, c).unwrap_or(1.0);
    let long = s * src.0.max(src.1) as f64;
    let k = 1.0 + sign() * frac;
    let (tx, ty) = (sign() * frac * long, sign() * frac * long);
    let m = Homography::new(
        k,
        0.0,
        hc.0 * (1.0 - k) + tx,
        0.0,
        k,
        hc.1 * (1.0 - k) + ty,
        0.0,
        0.0,
        1.0,
    );
    let p = m * truth;
    p / p[(2, 2)]
}

/// The seed of one scene's stream in one draw: FNV-1a of the scene id mixed with the set's
/// seed and the draw, so that adding a scene (or verifying one, which adds its derived pairs)
/// leaves every other scene's pairs as they were.
fn scene_seed(seed: u64, draw: usize, id: &str) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in id.bytes() {
        h = (h ^ b as u64).wrapping_mul(0x0000_0100_0000_01b3);
    }
    h ^ seed.wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ (draw as u64).wrapping_mul(0xbf58_476d_1ce4_e5b9)
}

/// The visible window around the footprint of the infrared rectangle `(x0, y0, w, h)` under
/// `correction` (its bounding box, clipped to the frame): a rig's visible camera whose field
/// of view frames the thermal one, so the centred start of a scale hint is as good as on the
/// whole scene's pairs.
fn footprint_window(
    correction: &Homography,
    rect: (usize, usize, usize, usize),
    vi: &Gray8,
) -> (usize, usize, usize, usize) {
    let (x0, y0, w, h) = (rect.0 as f64, rect.1 as f64, rect.2 as f64, rect.3 as f64);
    let (mut lo, mut hi) = (
        (f64::INFINITY, f64::INFINITY),
        (f64::NEG_INFINITY, f64::NEG_INFINITY),
    );
    for (x, y) in [
        (x0, y0),
        (x0 + w - 1.0, y0),
        (x0, y0 + h - 1.0),
        (x0 + w - 1.0, y0 + h - 1.0),
    ] {
        // A corner the correction cannot map (behind its horizon) does not widen the window.
        let Some((u, v)) = correction.apply((x, y)) else {
            continue;
        };
        lo = (lo.0.min(u), lo.1.min(v));
        hi = (hi.0.max(u), hi.1.max(v));
    }
    let clip = |a: f64, n: usize| (a.round().max(0.0) as usize).min(n - 1);
    let (vx0, vy0) = (clip(lo.0, vi.width), clip(lo.1, vi.height));
    let (vx1, vy1) = (clip(hi.0, vi.width), clip(hi.1, vi.height));
    (vx0, vy0, (vx1 - vx0 + 1).max(8), (vy1 - vy0 + 1).max(8))
}

/// Scenes of one source that show the same place from another standpoint (looked up on the
/// frames themselves: the same trench, house or street). A wrong-scene pair made of two of
/// them is not wrong: the dominant plane really is there, and a homography can align it.
const SAME_PLACE: &[&[&str]] = &[
    &["tno/01", "tno/22"],
    &["tno/03", "tno/04"],
    &["tno/12", "tno/13", "tno/15", "tno/16"],
];

/// Whether two scene ids are one scene or show the same place ([`SAME_PLACE`]).
pub fn same_place(a: &str, b: &str) -> bool {
    a == b || SAME_PLACE.iter().any(|g| g.contains(&a) && g.contains(&b))
}

/// The whole set: `opts.draws` draws of every scene and its derived pairs, one seeded stream
/// per scene and draw ([`scene_seed`]).
pub fn make_xmodal_set(scenes: &[Scene], opts: &CrossModalOptions) -> Vec<XPair> {
    let mut out = Vec::new();
    for d in 0..opts.draws.max(1) {
        for (k, sc) in scenes.iter().enumerate() {
            let mut rng = SplitMix64::new(scene_seed(opts.seed, d, &sc.id));
            let label = |kind: &str| format!("{}{kind}#{d}", sc.id);
            let mut push = |pair: CrossModalPair, subset: &str, no_truth: bool, rng: &mut _| {
                let prior = perturbed_prior(
                    &pair.truth,
                    (pair.thermal.width, pair.thermal.height),
                    0.03,
                    rng,
                );
                out.push(XPair {
                    pair,
                    subset: subset.to_string(),
                    part: sc.part.clone(),
                    prior,
                    no_truth,
                });
            };
            // A pair of this scene's own frames (the wrong-scene pair swaps its visible frame).
            let own = |kind: &str, rng: &mut SplitMix64| {
                make_pair_with(
                    &label(kind),
                    &sc.ir,
                    &sc.vi,
                    &sc.correction,
                    sc.verified,
                    opts,
                    rng,
                )
            };
            let base = own("", &mut rng);
            push(base, &sc.subset, false, &mut rng);
            // The next scene of the same part from another source or scene (cyclically): its
            // visible frame, with no truth. Unverified scenes serve too: nothing is measured.
            let other = (1..scenes.len())
                .map(|j| &scenes[(k + j) % scenes.len()])
                .find(|o| o.part == sc.part && !same_place(&sc.id, &o.id));
            if let Some(o) = other {
                // Its own stream: whether a scene has a partner must not move its other draws.
                let mut wrng = SplitMix64::new(scene_seed(opts.seed, d, &format!("{}~w", sc.id)));
                let mut p = own("~wrongscene", &mut wrng);
                // The hint a rig would give: the same pixel-density ratio on the other frame.
                p.shrink *=
                    o.vi.width.max(o.vi.height) as f64 / sc.vi.width.max(sc.vi.height) as f64;
                p.visible = o.vi.clone();
                p.name = format!("{}~wrongscene~{}#{d}", sc.id, o.id);
                push(p, "wrong-scene", true, &mut wrng);
            }
            if !sc.verified {
                continue;
            }
            // Every verified scene, night ones too: darker and noisier is still harder.
            {
                let dark = lowlight(&sc.vi, &mut rng);
                let p = make_pair_with(
                    &label("~lowlight"),
                    &sc.ir,
                    &dark,
                    &sc.correction,
                    true,
                    opts,
                    &mut rng,
                );
                push(p, "lowlight", false, &mut rng);
            }
            let (x0, y0) = flattest_window(&sc.ir);
            let (ww, wh) = (sc.ir.width / 2, sc.ir.height / 2);
            let ir_crop = sc.ir.crop(x0, y0, ww, wh);
            let shift = Homography::new(1.0, 0.0, x0 as f64, 0.0, 1.0, y0 as f64, 0.0, 0.0, 1.0);
            // The visible frame cut around the crop's footprint: with the whole visible frame
            // the crop sat a quarter of the frame off its centre, where no rig's hint puts it,
            // so from a hint the subset measured that offset rather than the low texture.
            let (vx0, vy0, vw, vh) = footprint_window(&sc.correction, (x0, y0, ww, wh), &sc.vi);
            let vi_crop = sc.vi.crop(vx0, vy0, vw, vh);
            let unshift = Homography::new(
                1.0,
                0.0,
                -(vx0 as f64),
                0.0,
                1.0,
                -(vy0 as f64),
                0.0,
                0.0,
                1.0,
            );
            let lt_opts = CrossModalOptions {
                // The crop is half the frame: shrink less, or the thermal frame has no pixels.
                shrink: (1.0, 1.5),
                ..opts.clone()
            };
            let p = make_pair_with(
                &label("~lowtexture"),
                &ir_crop,
                &vi_crop,
                &(unshift * sc.correction * shift),
                true,
                &lt_opts,
                &mut rng,
            );
            push(p, "low-texture", false, &mut rng);
        }
    }
    out
}

/// Writes the set as `NNNN_thermal.png`, `NNNN_visible.png` and `TRUTH.json` (the format of
/// `irfuse eval-register`, with subset, part, prior and no-truth per pair).
pub fn write_xmodal_set(pairs: &[XPair], dir: &Path) -> Result<TruthSet> {
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    let mut out = Vec::with_capacity(pairs.len());
    for (i, x) in pairs.iter().enumerate() {
        out.push(TruthPair {
            subset: Some(x.subset.clone()),
            part: Some(x.part.clone()),
            prior: Some(x.prior.rows()),
            no_truth: x.no_truth,
            origin: Some(x.pair.name.clone()),
            ..write_pair_files(dir, &format!("{i:04}"), &x.pair)?
        });
    }
    let set = TruthSet { pairs: out };
    set.write(dir)?;
    Ok(set)
}

/// One row of the per-subset table: shares of all pairs of the row.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Row {
    pub mode: String,
    pub part: String,
    pub subset: String,
    pub pairs: usize,
    pub within: [f64; 4],
    pub median_px: Option<f64>,
    pub false_success: f64,
    pub claimed: f64,
}

/// A scored pair: claimed success and error (∞ for a claimed wrong-scene pair).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Scored {
    pub mode: String,
    pub part: String,
    pub subset: String,
    pub name: String,
    pub claimed: bool,
    pub error_px: Option<f64>,
    pub ms: f64,
}

/// Thresholds of the table's columns (thermal px) and of a false success.
pub const WITHIN_PX: [f64; 4] = [1.0, 2.0, 3.0, 5.0];
pub const FALSE_SUCCESS_PX: f64 = 6.0;

/// Subsets with a truth that the accuracy target counts (wrong-scene has none; the unverified
/// pairs' truth is uncertain by several px).
pub fn counts_for_accuracy(subset: &str) -> bool {
    !(subset == "wrong-scene" || subset.ends_with("-unverified"))
}

/// Rows per (mode, part, subset), then per (mode, part) over the subsets that count for
/// accuracy (`subset` = "ALL-with-truth").
pub fn table(scored: &[Scored]) -> Vec<Row> {
    let mut keys: Vec<(String, String, String)> = scored
        .iter()
        .map(|s| (s.mode.clone(), s.part.clone(), s.subset.clone()))
        .collect();
    let mut groups: Vec<(String, String)> = scored
        .iter()
        .map(|s| (s.mode.clone(), s.part.clone()))
        .collect();
    keys.sort();
    keys.dedup();
    groups.sort();
    groups.dedup();
    let row = |mode: &str, part: &str, subset: &str, set: Vec<&Scored>| {
        let n = set.len().max(1) as f64;
        let claimed: Vec<f64> = set
            .iter()
            .filter(|s| s.claimed)
            .map(|s| s.error_px.unwrap_or(f64::INFINITY))
            .collect();
        let mut sorted = claimed.clone();
        sorted.sort_by(f64::total_cmp);
        Row {
            mode: mode.into(),
            part: part.into(),
            subset: subset.into(),
            pairs: set.len(),
            within: WITHIN_PX.map(|t| claimed.iter().filter(|&&e| e <= t).count() as f64 / n),
            median_px: (!sorted.is_empty()).then(|| sorted[sorted.len() / 2]),
            false_success: claimed.iter().filter(|&&e| e > FALSE_SUCCESS_PX).count() as f64 / n,
            claimed: claimed.len() as f64 / n,
        }
    };
    let mut out = Vec::new();
    for (m, p) in &groups {
        for (km, kp, ks) in keys.iter().filter(|(a, b, _)| a == m && b == p) {
            let set = scored
                .iter()
                .filter(|s| &s.mode == km && &s.part == kp && &s.subset == ks)
                .collect();
            out.push(row(m, p, ks, set));
        }
        let set = scored
            .iter()
            .filter(|s| &s.mode == m && &s.part == p && counts_for_accuracy(&s.subset))
            .collect();
        out.push(row(m, p, "ALL-with-truth", set));
    }
    out
}

/// The table as text, one row a line.
pub fn format_table(rows: &[Row]) -> String {
    let mut s = format!(
        "{:<7} {:<8} {:<15} {:>5} {:>6} {:>6} {:>6} {:>6} {:>8} {:>8} {:>8}\n",
        "mode", "part", "subset", "pairs", "@1", "@2", "@3", "@5", "median", "false", "claimed"
    );
    for r in rows {
        s.push_str(&format!(
            "{:<7} {:<8} {:<15} {:>5} {:>5.0}% {:>5.0}% {:>5.0}% {:>5.0}% {:>8} {:>7.1}% {:>7.0}%\n",
            r.mode,
            r.part,
            r.subset,
            r.pairs,
            100.0 * r.within[0],
            100.0 * r.within[1],
            100.0 * r.within[2],
            100.0 * r.within[3],
            r.median_px.map_or("-".to_string(), |m| format!("{m:.2}")),
            100.0 * r.false_success,
            100.0 * r.claimed
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_source_scene_has_a_part_and_parts_are_tuning_or_heldout() {
        let t = split_table();
        assert!(t.len() >= 32);
        assert!(t.iter().all(|(_, p)| p == "tuning" || p == "heldout"));
        assert!(t
            .iter()
            .any(|(s, p)| s.starts_with("msrs/") && p == "heldout"));
    }

    fn scene(id: &str, ir: Gray8, vi: Gray8) -> Scene {
        Scene {
            id: id.into(),
            part: "tuning".into(),
            subset: "tno".into(),
            ir,
            vi,
            correction: Homography::identity(),
            verified: true,
            day: false,
        }
    }

    /// A textured test image (smooth, so every crop and shrink has structure).
    fn texture(w: usize, h: usize, phase: f64) -> Gray8 {
        let mut g = Gray8::new(w, h);
        for y in 0..h {
            for x in 0..w {
                let (xf, yf) = (x as f64, y as f64);
                let v = 128.0
                    + 60.0 * (xf / 7.0 + phase).sin() * (yf / 11.0).cos()
                    + 40.0 * ((xf + yf) / 17.0).sin();
                g.data[y * w + x] = v.clamp(0.0, 255.0) as u8;
            }
        }
        g
    }

    #[test]
    fn each_scene_draws_from_its_own_stream() {
        let a = scene("tno/01", texture(160, 120, 0.0), texture(160, 120, 0.0));
        let b = scene("tno/02", texture(160, 120, 1.0), texture(160, 120, 1.0));
        let opts = CrossModalOptions::default();
        let both = make_xmodal_set(&[a.clone(), b.clone()], &opts);
        let alone = make_xmodal_set(&[b], &opts);
        let of_b = |v: &[XPair]| -> Vec<(String, Vec<f64>)> {
            v.iter()
                .filter(|p| p.pair.name.starts_with("tno/02") && p.subset != "wrong-scene")
                .map(|p| (p.pair.name.clone(), p.pair.truth.rows().concat()))
                .collect()
        };
        // Adding a scene leaves the other scene's own pairs (truths, hence draws) unchanged.
        assert!(!of_b(&alone).is_empty());
        assert_eq!(of_b(&both), of_b(&alone));
        // Distinct scenes draw differently.
        let first = |v: &[XPair], id: &str| {
            v.iter()
                .find(|p| p.pair.name.starts_with(id))
                .map(|p| p.pair.shrink)
                .unwrap()
        };
        assert_ne!(first(&both, "tno/01"), first(&both, "tno/02"));
    }

    #[test]
    fn the_further_tno_scenes_are_held_out_and_take_their_verified_corrections() {
        let extra = extra_corrections().unwrap();
        let table = split_table();
        let more: Vec<&Correction> = extra
            .iter()
            .filter(|(id, ..)| id.starts_with("tno-more/"))
            .collect();
        assert_eq!(more.len(), 11);
        for (id, ..) in &more {
            assert_eq!(part_of(&table, id).unwrap(), "heldout", "{id}");
        }
        let verified: Vec<&str> = more
            .iter()
            .filter(|(.., ok)| *ok)
            .map(|(id, ..)| id.as_str())
            .collect();
        assert_eq!(
            verified,
            [
                "tno-more/tank",
                "tno-more/triclobs_Kaptein_1654",
                "tno-more/triclobs_barbed_wire_2"
            ]
        );

        let dir = std::env::temp_dir().join(format!("irfuse-xmodal-more-{}", std::process::id()));
        let save = |kind: &str, name: &str, g: &Gray8| {
            std::fs::create_dir_all(dir.join(kind)).unwrap();
            image::GrayImage::from_raw(g.width as u32, g.height as u32, g.data.clone())
                .unwrap()
                .save(dir.join(kind).join(format!("{name}.png")))
                .unwrap();
        };
        for name in ["tank", "dhv_bench"] {
            save("ir", name, &texture(64, 48, 0.0));
            save("vi", name, &texture(64, 48, 0.5));
        }
        let scenes = load_more_scenes(&dir, &extra).unwrap();
        let ids: Vec<&str> = scenes.iter().map(|s| s.id.as_str()).collect();
        assert_eq!(ids, ["tno-more/dhv_bench", "tno-more/tank"]);
        let (bench, tank) = (&scenes[0], &scenes[1]);
        assert!(!bench.verified && bench.subset == "tno-more-unverified");
        assert!(tank.verified && tank.subset == "tno-more" && tank.part == "heldout");
        assert_eq!(tank.correction.rows()[0][2], 0.5);
        // A scene the split table does not place is an error, not a silent tuning scene.
        save("ir", "unlisted", &texture(64, 48, 0.0));
        save("vi", "unlisted", &texture(64, 48, 0.5));
        let err = load_more_scenes(&dir, &extra).unwrap_err().to_string();
        std::fs::remove_dir_all(&dir).ok();
        assert!(err.contains("tno-more/unlisted"), "{err}");
    }

    #[test]
    fn the_written_set_names_each_pairs_origin() {
        let a = scene("tno/01", texture(160, 120, 0.0), texture(160, 120, 0.0));
        let b = scene("tno/02", texture(160, 120, 1.0), texture(160, 120, 1.0));
        let pairs = make_xmodal_set(&[a, b], &CrossModalOptions::default());
        let dir = std::env::temp_dir().join(format!("irfuse-xmodal-origin-{}", std::process::id()));
        let written = write_xmodal_set(&pairs, &dir).unwrap();
        let read = TruthSet::load(&dir.join("TRUTH.json")).unwrap();
        std::fs::remove_dir_all(&dir).ok();
        assert_eq!(read.pairs.len(), pairs.len());
        for ((x, w), r) in pairs.iter().zip(&written.pairs).zip(&read.pairs) {
            assert_eq!(r.origin.as_deref(), Some(x.pair.name.as_str()));
            assert_eq!(w.origin, r.origin);
        }
        assert!(read.pairs.iter().any(|r| r
            .origin
            .as_deref()
            .is_some_and(|o| o.starts_with("tno/01~wrongscene~tno/02"))));
    }

    #[test]
    fn a_wrong_scene_pair_never_shows_the_same_place() {
        // TNO 03 and 04 are one trench from two standpoints: 03's next scene is 04, but its
        // wrong-scene partner must be 05.
        let ids = ["tno/03", "tno/04", "tno/05"];
        let scenes: Vec<Scene> = ids
            .iter()
            .enumerate()
            .map(|(i, id)| {
                let t = texture(160, 120, i as f64);
                scene(id, t.clone(), t)
            })
            .collect();
        let set = make_xmodal_set(&scenes, &CrossModalOptions::default());
        let partners: Vec<&str> = set
            .iter()
            .filter(|p| p.subset == "wrong-scene")
            .map(|p| p.pair.name.as_str())
            .collect();
        assert!(partners
            .iter()
            .any(|n| n.starts_with("tno/03~wrongscene~tno/05")));
        for n in &partners {
            let (a, rest) = n.split_once("~wrongscene~").unwrap();
            let b = rest.split('#').next().unwrap();
            assert!(!same_place(a, b), "{n}");
        }
        assert!(same_place("tno/04", "tno/03") && !same_place("tno/03", "tno/05"));
    }

    #[test]
    fn a_low_texture_pair_is_centred_in_its_visible_frame() {
        // The scale hint starts from the centred scaling, as a rig's would: the low-texture
        // crop must sit where that start puts it, within the hint bound of the dense gates.
        let sc = scene("tno/01", texture(320, 240, 0.3), texture(320, 240, 0.3));
        let set = make_xmodal_set(&[sc], &CrossModalOptions::default());
        let lt: Vec<&XPair> = set.iter().filter(|p| p.subset == "low-texture").collect();
        assert!(!lt.is_empty());
        for p in lt {
            let x = &p.pair;
            let (tw, th) = (x.thermal.width as f64, x.thermal.height as f64);
            let (vw, vh) = (x.visible.width as f64, x.visible.height as f64);
            // A quarter-size crop: the visible frame is cut around it, not the whole scene.
            assert!(vw < 200.0 && vh < 150.0, "visible {vw}x{vh}");
            let t = &x.truth;
            let (cx, cy) = ((tw - 1.0) / 2.0, (th - 1.0) / 2.0);
            let (u, v) = t.apply((cx, cy)).unwrap();
            let off = (u - (vw - 1.0) / 2.0).hypot(v - (vh - 1.0) / 2.0) / vw.max(vh);
            assert!(off < 0.05, "{}: centre {off:.3} of the frame off", x.name);
            // The truth maps the thermal frame inside the cut visible frame.
            for (px, py) in [
                (0.0, 0.0),
                (tw - 1.0, 0.0),
                (0.0, th - 1.0),
                (tw - 1.0, th - 1.0),
            ] {
                let (u, v) = t.apply((px, py)).unwrap();
                assert!((-2.0..vw + 1.0).contains(&u) && (-2.0..vh + 1.0).contains(&v));
            }
        }
    }

    #[test]
    fn the_table_counts_a_claimed_wrong_scene_as_a_false_success() {
        let s = |subset: &str, claimed, e: Option<f64>| Scored {
            mode: "hint".into(),
            part: "tuning".into(),
            subset: subset.into(),
            name: "x".into(),
            claimed,
            error_px: e,
            ms: 1.0,
        };
        let rows = table(&[
            s("tno", true, Some(0.5)),
            s("tno", true, Some(2.5)),
            s("tno", false, Some(0.1)),
            s("wrong-scene", true, Some(f64::INFINITY)),
        ]);
        let tno = rows.iter().find(|r| r.subset == "tno").unwrap();
        assert_eq!(tno.pairs, 3);
        assert!((tno.within[0] - 1.0 / 3.0).abs() < 1e-12);
        assert!((tno.within[2] - 2.0 / 3.0).abs() < 1e-12);
        assert_eq!(tno.false_success, 0.0);
        let w = rows.iter().find(|r| r.subset == "wrong-scene").unwrap();
        assert_eq!(w.false_success, 1.0);
        let all = rows.iter().find(|r| r.subset == "ALL-with-truth").unwrap();
        assert_eq!(all.pairs, 3);
    }

    #[test]
    fn the_prior_is_off_by_the_stated_amount() {
        let truth = Homography::new(2.0, 0.0, 10.0, 0.0, 2.0, 5.0, 0.0, 0.0, 1.0);
        let mut rng = SplitMix64::new(1);
        let p = perturbed_prior(&truth, (101, 81), 0.03, &mut rng);
        let s = crate::register::dense::local_scale_at(&p, (50.0, 40.0)).unwrap();
        assert!((s / 2.0 - 1.0).abs() - 0.03 < 1e-9);
        // The centre moves by 3% of the 202-px footprint (2 × 101) in x and y: 6.06 px each.
        let c = crate::geometry::transfer(&p, &crate::geometry::Point::new(50.0, 40.0)).unwrap();
        assert!(((c.x - 110.0).abs() - 6.06).abs() < 1e-6, "{c:?}");
        assert!(((c.y - 85.0).abs() - 6.06).abs() < 1e-6, "{c:?}");
    }
}
