//! The rig model of a flight: the thermal and RGB cameras of a drone are bolted together, so
//! every pair of a flight shares one thermal -> RGB homography H, or H(d) when the distance d
//! to the scene plane changes (a plane-induced homography K_rgb (R + t nᵀ/d) K_th⁻¹ is affine
//! in 1/d, and so, to first order, are the images of the frame's corners). The model is a
//! robust consensus over the pairs that registered confidently: the medoid under a truncated
//! corner-displacement distance, its inliers, then a least-squares refit on them, twice; its
//! spread is the inliers' displacement from the refit. Distances are in thermal px: the mean
//! displacement of the images of the thermal frame's four corners (RGB px) divided by the
//! model's scale (RGB px per thermal px), so one threshold fits any rig. docs/BATCH.md.
use crate::geometry::{self, Homography, Point};
use crate::{Error, Result};

/// Consensus thresholds (docs/BATCH.md says where they come from).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ConsensusOptions {
    /// A pair within this many thermal px of the model is an inlier.
    pub inlier_px: f64,
    /// Fewest inliers that make a model.
    pub min_support: usize,
    /// … and the smallest share of the confident pairs they must be.
    pub min_share: f64,
    /// H(d) is fitted only when the distances span at least this ratio (farthest / nearest).
    pub min_distance_ratio: f64,
}

impl Default for ConsensusOptions {
    fn default() -> Self {
        ConsensusOptions {
            inlier_px: 3.0,
            min_support: 3,
            min_share: 0.3,
            min_distance_ratio: 1.1,
        }
    }
}

/// One confident registration of the flight.
#[derive(Clone, Debug)]
pub struct RigSample {
    pub id: String,
    pub h: Homography,
    /// Distance to the scene (m), when the frame knows it (rangefinder).
    pub distance_m: Option<f64>,
}

/// How far the inliers lie from the model, thermal px.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Spread {
    pub median_px: f64,
    pub rms_px: f64,
    pub max_px: f64,
}

impl Spread {
    /// Median, rms and max of `gaps` (thermal px; empty: all zero).
    pub fn of(gaps: &[f64]) -> Spread {
        let mut g = gaps.to_vec();
        g.sort_by(f64::total_cmp);
        if g.is_empty() {
            return Spread::default();
        }
        Spread {
            median_px: g[g.len() / 2],
            rms_px: (g.iter().map(|v| v * v).sum::<f64>() / g.len() as f64).sqrt(),
            max_px: g[g.len() - 1],
        }
    }
}

/// Images of the thermal frame's corners: `c0 + c1 / d`, RGB px (`c1` absent: one H).
pub type Corners = [[f64; 2]; 4];

/// The rig model of a flight (also the `--rig FILE` format, docs/BATCH.md).
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RigModel {
    /// Thermal frame size the corners belong to.
    pub thermal_size: [usize; 2],
    /// The homography at `reference_distance_m` (or the only one), thermal px -> RGB px.
    pub homography: [[f64; 3]; 3],
    /// Corner images at infinite distance and their change per 1/d (m), for H(d).
    pub corners_c0: Corners,
    pub corners_c1: Option<Corners>,
    /// The distances the model was fitted over, and the one `homography` is at.
    pub distance_range_m: Option<[f64; 2]>,
    pub reference_distance_m: Option<f64>,
    pub spread: Spread,
    /// Pairs that agreed with the model / confident pairs offered to the consensus.
    pub inliers: usize,
    pub samples: usize,
    pub inlier_px: f64,
    /// Set when the model was chosen by the flight's pooled evidence rather than by agreeing
    /// confident pairs (`crate::register::flight_evidence`): what the flight measured at it.
    /// `inliers` / `samples` are then the frames backing it / the frames evaluated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight: Option<crate::register::flight_evidence::FlightEvidence>,
    /// For a consensus model: the same pooled measures of the flight at it, reported (not a
    /// gate): how strongly the flight's frames back what the agreeing pairs said.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub flight_check: Option<crate::register::flight_evidence::FlightEvidence>,
}

fn frame_corners(size: (usize, usize)) -> [Point; 4] {
    let (w, h) = (size.0 as f64 - 1.0, size.1 as f64 - 1.0);
    [
        Point::new(0.0, 0.0),
        Point::new(w, 0.0),
        Point::new(w, h),
        Point::new(0.0, h),
    ]
}

/// The images of the frame's corners under `h` (None: a corner goes to infinity).
pub fn corners_of(h: &Homography, size: (usize, usize)) -> Option<Corners> {
    let mut c = [[0.0; 2]; 4];
    for (o, p) in c.iter_mut().zip(frame_corners(size)) {
        let q = geometry::transfer(h, &p)?;
        if !(q.x.is_finite() && q.y.is_finite()) {
            return None;
        }
        *o = [q.x, q.y];
    }
    Some(c)
}

/// The homography that sends the frame's corners to `c`.
pub fn homography_of(c: &Corners, size: (usize, usize)) -> Option<Homography> {
    let dst: Vec<Point> = c.iter().map(|p| Point::new(p[0], p[1])).collect();
    geometry::dlt(&frame_corners(size), &dst)
}

/// RGB px per thermal px of a corner quadrilateral: sqrt(area ratio).
fn scale_of(c: &Corners, size: (usize, usize)) -> f64 {
    let mut a = 0.0;
    for i in 0..4 {
        let (p, q) = (c[i], c[(i + 1) % 4]);
        a += p[0] * q[1] - q[0] * p[1];
    }
    let frame = ((size.0 as f64 - 1.0) * (size.1 as f64 - 1.0)).max(1.0);
    (0.5 * a.abs() / frame).sqrt().max(1e-9)
}

/// Mean corner displacement of `a` from `b`, in thermal px at the scale `scale`.
fn gap(a: &Corners, b: &Corners, scale: f64) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (p[0] - q[0]).hypot(p[1] - q[1]))
        .sum::<f64>()
        / 4.0
        / scale
}

impl RigModel {
    /// A one-H model (no distance term) of `h` for frames of `thermal_size`; None when a frame
    /// corner goes to infinity under `h`.
    pub fn single(
        h: &Homography,
        thermal_size: (usize, usize),
        inlier_px: f64,
    ) -> Option<RigModel> {
        let c0 = corners_of(h, thermal_size)?;
        Some(RigModel {
            thermal_size: [thermal_size.0, thermal_size.1],
            homography: h.rows(),
            corners_c0: c0,
            corners_c1: None,
            distance_range_m: None,
            reference_distance_m: None,
            spread: Spread::default(),
            inliers: 0,
            samples: 0,
            inlier_px,
            flight: None,
            flight_check: None,
        })
    }

    /// The model's corners at distance `d` (None, or no H(d): the reference homography's).
    fn corners_at(&self, d: Option<f64>) -> Corners {
        let d = d.or(self.reference_distance_m);
        match (self.corners_c1, d) {
            (Some(c1), Some(d)) if d > 0.0 => {
                let mut c = self.corners_c0;
                for (o, k) in c.iter_mut().zip(c1) {
                    o[0] += k[0] / d;
                    o[1] += k[1] / d;
                }
                c
            }
            _ => self.corners_c0,
        }
    }

    /// H at distance `d` (the reference H when the model has no distance term or `d` is None).
    pub fn at(&self, d: Option<f64>) -> Homography {
        let size = (self.thermal_size[0], self.thermal_size[1]);
        if self.corners_c1.is_none() || d.is_none() {
            return Homography::from_rows(&self.homography);
        }
        homography_of(&self.corners_at(d), size)
            .unwrap_or_else(|| Homography::from_rows(&self.homography))
    }

    /// RGB px per thermal px at distance `d`.
    pub fn scale(&self, d: Option<f64>) -> f64 {
        scale_of(
            &self.corners_at(d),
            (self.thermal_size[0], self.thermal_size[1]),
        )
    }

    /// How far `h` (a pair at distance `d`) lies from the model, thermal px.
    pub fn distance_px(&self, h: &Homography, d: Option<f64>) -> f64 {
        let size = (self.thermal_size[0], self.thermal_size[1]);
        let m = self.corners_at(d);
        match corners_of(h, size) {
            Some(c) => gap(&c, &m, scale_of(&m, size)),
            None => f64::INFINITY,
        }
    }

    /// Checks a model read from a file: finite, invertible, for a frame of some size.
    pub fn validate(&self) -> Result<()> {
        let bad = |m: &str| Err(Error::InvalidInput(format!("rig model: {m}")));
        if self.thermal_size[0] < 2 || self.thermal_size[1] < 2 {
            return bad("thermal_size must be at least 2×2");
        }
        let finite = |c: &Corners| c.iter().flatten().all(|v| v.is_finite());
        if !self.homography.iter().flatten().all(|v| v.is_finite())
            || !finite(&self.corners_c0)
            || self.corners_c1.as_ref().is_some_and(|c| !finite(c))
        {
            return bad("a value is not finite");
        }
        let h = Homography::from_rows(&self.homography);
        if h.inverse().is_none() {
            return bad("the homography is singular");
        }
        if self.corners_c1.is_some() && !self.reference_distance_m.is_some_and(|d| d > 0.0) {
            return bad("an H(d) model needs a positive reference_distance_m");
        }
        Ok(())
    }
}

/// Least-squares corners over `idx`: the mean (one H), or per coordinate c0 + c1/d (H(d)).
fn fit(
    samples: &[(Corners, Option<f64>)],
    idx: &[usize],
    with_d: bool,
) -> (Corners, Option<Corners>) {
    let mut c0 = [[0.0; 2]; 4];
    let n = idx.len().max(1) as f64;
    if !with_d {
        for &i in idx {
            for (o, p) in c0.iter_mut().zip(samples[i].0) {
                o[0] += p[0] / n;
                o[1] += p[1] / n;
            }
        }
        return (c0, None);
    }
    let u: Vec<f64> = idx
        .iter()
        .map(|&i| 1.0 / samples[i].1.unwrap_or(1.0))
        .collect();
    let mu = u.iter().sum::<f64>() / n;
    let suu: f64 = u.iter().map(|x| (x - mu) * (x - mu)).sum();
    let mut c1 = [[0.0; 2]; 4];
    for k in 0..4 {
        for a in 0..2 {
            let my = idx.iter().map(|&i| samples[i].0[k][a]).sum::<f64>() / n;
            let suy: f64 = idx
                .iter()
                .zip(&u)
                .map(|(&i, x)| (x - mu) * (samples[i].0[k][a] - my))
                .sum();
            let b = if suu > 0.0 { suy / suu } else { 0.0 };
            c1[k][a] = b;
            c0[k][a] = my - b * mu;
        }
    }
    (c0, Some(c1))
}

fn eval(c0: &Corners, c1: &Option<Corners>, d: Option<f64>) -> Corners {
    let mut c = *c0;
    if let (Some(c1), Some(d)) = (c1, d) {
        for (o, k) in c.iter_mut().zip(c1) {
            o[0] += k[0] / d;
            o[1] += k[1] / d;
        }
    }
    c
}

/// The rig model of `samples` (frames of `thermal_size`), or why there is none.
pub fn consensus(
    samples: &[RigSample],
    thermal_size: (usize, usize),
    o: &ConsensusOptions,
) -> Result<RigModel> {
    let pts: Vec<(Corners, Option<f64>)> = samples
        .iter()
        .filter_map(|s| {
            let d = s.distance_m.filter(|d| d.is_finite() && *d > 0.0);
            corners_of(&s.h, thermal_size).map(|c| (c, d))
        })
        .collect();
    let n = pts.len();
    let need = o
        .min_support
        .max((o.min_share * n as f64).ceil() as usize)
        .max(1);
    if n < o.min_support.max(1) {
        return Err(Error::Processing(format!(
            "rig consensus: {n} confident pairs, fewer than the {} needed",
            o.min_support
        )));
    }
    let ds: Vec<f64> = pts.iter().filter_map(|p| p.1).collect();
    let (dmin, dmax) = ds
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &d| (a.min(d), b.max(d)));
    let with_d = ds.len() == n && n >= o.min_support.max(2) && dmax >= o.min_distance_ratio * dmin;
    let scales: Vec<f64> = pts.iter().map(|p| scale_of(&p.0, thermal_size)).collect();
    let trunc = |g: f64| g.min(o.inlier_px);
    // Hypotheses: each sample (one H), or the line through two samples at distinct distances.
    let mut hyps: Vec<(Corners, Option<Corners>)> = Vec::new();
    if with_d {
        let step = n.div_ceil(40).max(1);
        let cand: Vec<usize> = (0..n).step_by(step).collect();
        for (a, &i) in cand.iter().enumerate() {
            for &j in &cand[a + 1..] {
                let (di, dj) = (pts[i].1.unwrap_or(1.0), pts[j].1.unwrap_or(1.0));
                if (di / dj - 1.0).abs() > 0.02 {
                    hyps.push(fit(&pts, &[i, j], true));
                }
            }
        }
    }
    if hyps.is_empty() {
        hyps = pts.iter().map(|p| (p.0, None)).collect();
    }
    let residuals = |m: &(Corners, Option<Corners>)| -> Vec<f64> {
        pts.iter()
            .zip(&scales)
            .map(|(p, &s)| gap(&p.0, &eval(&m.0, &m.1, p.1), s))
            .collect()
    };
    // The medoid under the truncated distance (ties: the earlier hypothesis).
    let mut best = (f64::INFINITY, 0usize);
    for (k, h) in hyps.iter().enumerate() {
        let cost: f64 = residuals(h).into_iter().map(trunc).sum();
        if cost < best.0 {
            best = (cost, k);
        }
    }
    let mut model = hyps[best.1];
    let mut inl: Vec<usize> = Vec::new();
    for _ in 0..3 {
        let r = residuals(&model);
        let next: Vec<usize> = (0..n).filter(|&i| r[i] <= o.inlier_px).collect();
        if next.len() < need {
            return Err(Error::Processing(format!(
                "rig consensus: the largest group of agreeing pairs has {} of {n} confident \
                 pairs (within {} thermal px), fewer than the {need} needed",
                next.len(),
                o.inlier_px
            )));
        }
        if next == inl {
            break;
        }
        inl = next;
        model = fit(&pts, &inl, with_d);
    }
    let r = residuals(&model);
    let ri: Vec<f64> = inl.iter().map(|&i| r[i]).collect();
    let spread = Spread::of(&ri);
    let inlier_d: Vec<f64> = inl.iter().filter_map(|&i| pts[i].1).collect();
    let reference = with_d.then(|| {
        let mut v = inlier_d.clone();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    });
    let range = with_d.then(|| {
        inlier_d
            .iter()
            .fold([f64::INFINITY, 0.0f64], |a, &d| [a[0].min(d), a[1].max(d)])
    });
    let h = homography_of(&eval(&model.0, &model.1, reference), thermal_size).ok_or_else(|| {
        Error::Processing("rig consensus: the fitted corners make no homography".into())
    })?;
    Ok(RigModel {
        thermal_size: [thermal_size.0, thermal_size.1],
        homography: h.rows(),
        corners_c0: model.0,
        corners_c1: model.1,
        distance_range_m: range,
        reference_distance_m: reference,
        spread,
        inliers: inl.len(),
        samples: n,
        inlier_px: o.inlier_px,
        flight: None,
        flight_check: None,
    })
}

// Tests: tests/rig_consensus.rs (the consensus), tests/rig.rs (the batch rig pass).

/// How far `subject`'s registration lies from the nearest comparable one of `others` (thermal
/// px at their mean scale; None: nothing comparable, or a frame corner at infinity). Two
/// registrations are comparable when neither has a distance or their distances are within 2% of
/// each other (at different distances H(d) legitimately differs).
pub fn nearest_comparable(
    subject: &RigSample,
    others: &[&RigSample],
    thermal_size: (usize, usize),
) -> Option<f64> {
    let dist = |s: &RigSample| s.distance_m.filter(|d| d.is_finite() && *d > 0.0);
    let comparable = |a: Option<f64>, b: Option<f64>| match (a, b) {
        (None, None) => true,
        (Some(a), Some(b)) => (a / b - 1.0).abs() <= 0.02,
        _ => false,
    };
    let ci = corners_of(&subject.h, thermal_size)?;
    let di = dist(subject);
    others
        .iter()
        .filter(|o| comparable(di, dist(o)))
        .filter_map(|o| corners_of(&o.h, thermal_size))
        .map(|cj| {
            let s = 0.5 * (scale_of(&ci, thermal_size) + scale_of(&cj, thermal_size));
            gap(&ci, &cj, s)
        })
        .filter(|g| !g.is_nan())
        .reduce(f64::min)
}

/// Without a model: the confident samples that the flight's other confident samples contradict,
/// each with the gap (thermal px) to the nearest of them. A fixed rig gives every pair one H, so
/// two pairs whose own registrations lie more than `inlier_px` apart cannot both be right; a
/// pair that agrees with none of the others while at least one other is comparable
/// ([`nearest_comparable`]) has nothing but itself behind it, and where the data cannot say
/// which one is right, none is kept as a success. A sample that agrees with at least one other,
/// or has none comparable, is not returned.
pub fn contradicted(
    samples: &[RigSample],
    thermal_size: (usize, usize),
    inlier_px: f64,
) -> Vec<(usize, f64)> {
    (0..samples.len())
        .filter_map(|i| {
            let others: Vec<&RigSample> = samples
                .iter()
                .enumerate()
                .filter(|(j, _)| *j != i)
                .map(|(_, s)| s)
                .collect();
            nearest_comparable(&samples[i], &others, thermal_size)
                .filter(|g| *g > inlier_px)
                .map(|g| (i, g))
        })
        .collect()
}
