//! Time synchronisation of a thermal and an RGB stream (METHOD step 2.1; the rules are in
//! `docs/FLIGHTS.md`, "Synchronisation").
//!
//! Pairing at an offset `o`: thermal frame i is at `s_i = t_i + o`, RGB frame j at `u_j`,
//! `dt = u_j − s_i`. Candidates are the (i, j) with |dt| ≤ tolerance. They are taken greedily in
//! the order (|dt|, i, j), i and j being positions in time order, each frame at most once: the
//! closer of two thermal frames that want one RGB frame gets it (a tie goes to the earlier thermal
//! frame) and the other falls back to its next-nearest candidate, or stays unpaired. Implemented
//! with a priority queue that holds, for every unpaired thermal frame, its nearest free RGB frame
//! on each side, so the cost is O((n + m) log(n + m)) whatever the tolerance.
use super::{frame_ids, Frame, Stream};
use crate::{Error, Result};
use serde::Serialize;
use std::cmp::{Ordering, Reverse};
use std::collections::BinaryHeap;

/// The clock offset added to the thermal times.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Offset {
    /// Seconds.
    Given(f64),
    /// Searched within ±`max_offset_s` (see [`synchronise`]).
    Estimate,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SyncOptions {
    pub offset: Offset,
    /// Largest |dt| of a pair, seconds. None: half the finer of the two streams' frame intervals
    /// (each the median of its positive gaps between consecutive frame times).
    pub tolerance_s: Option<f64>,
    /// The offset search range, seconds either side of its centre (0, or the difference of the
    /// first frame times when no offset in range can make the two streams overlap).
    pub max_offset_s: f64,
}

impl Default for SyncOptions {
    fn default() -> Self {
        SyncOptions {
            offset: Offset::Estimate,
            tolerance_s: None,
            max_offset_s: DEFAULT_MAX_OFFSET_S,
        }
    }
}

pub const DEFAULT_MAX_OFFSET_S: f64 = 30.0;

/// A thermal frame and the RGB frame taken at (nearly) the same time.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Pair {
    /// Stable: derived from the thermal frame's name only (`ids::frame_ids`).
    pub id: String,
    /// The thermal frame's time plus the offset: the pair's time on the RGB clock.
    pub t: f64,
    pub thermal: Frame,
    pub rgb: Frame,
    /// `rgb.t − t`.
    pub dt: f64,
}

/// One offset the search evaluated, after refinement.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OffsetCandidate {
    pub offset_s: f64,
    pub pairs: usize,
    pub mean_abs_dt_s: f64,
    /// Σ (1 − |dt| / tolerance) over the pairs.
    pub score: f64,
}

/// How the offset was estimated.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct OffsetSearch {
    pub centre_s: f64,
    /// Thermal–RGB time differences within the search range that were binned.
    pub differences: u64,
    /// Offsets refined and evaluated by exact pairing.
    pub evaluated: usize,
    pub best: OffsetCandidate,
    /// The best candidate more than one tolerance away from the chosen offset.
    pub runner_up: Option<OffsetCandidate>,
    /// The runner-up scores at least [`AMBIGUOUS_RATIO`] of the best: the times alone hardly
    /// tell the two apart (typically two regular streams at the same rate, where any whole
    /// number of frame periods fits as well). Give the offset, or check it on the images.
    pub ambiguous: bool,
}

pub const AMBIGUOUS_RATIO: f64 = 0.9;

#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Sync {
    /// In thermal time order.
    pub pairs: Vec<Pair>,
    /// Frames without a partner, in time order.
    pub unpaired_thermal: Vec<Frame>,
    pub unpaired_rgb: Vec<Frame>,
    pub offset_s: f64,
    pub offset_estimated: bool,
    pub tolerance_s: f64,
    pub search: Option<OffsetSearch>,
}

/// Pairs the frames of `thermal` with those of `rgb`; see the module documentation for the rule
/// and `docs/FLIGHTS.md` for the offset estimate.
pub fn synchronise(thermal: &Stream, rgb: &Stream, opts: &SyncOptions) -> Result<Sync> {
    for s in [thermal, rgb] {
        if s.frames.is_empty() {
            return Err(Error::InvalidInput(format!(
                "{}: the stream has no frames",
                s.source.display()
            )));
        }
        if let Some(f) = s.frames.iter().find(|f| !f.t.is_finite()) {
            return Err(Error::InvalidInput(format!(
                "{}: frame {} has no finite time",
                s.source.display(),
                f.name
            )));
        }
    }
    let t_order = time_order(&thermal.frames);
    let u_order = time_order(&rgb.frames);
    let t: Vec<f64> = t_order.iter().map(|&k| thermal.frames[k].t).collect();
    let u: Vec<f64> = u_order.iter().map(|&k| rgb.frames[k].t).collect();
    let tol = match opts.tolerance_s {
        Some(x) if x.is_finite() && x > 0.0 => x,
        Some(x) => {
            return Err(Error::InvalidInput(format!(
                "pairing tolerance {x} s: must be a positive number of seconds"
            )))
        }
        None => default_tolerance(&t, &u).ok_or_else(|| {
            Error::InvalidInput(
                "cannot derive a pairing tolerance: neither stream has two frames at different \
                 times; give one"
                    .into(),
            )
        })?,
    };
    let (offset, search) = match opts.offset {
        Offset::Given(o) if o.is_finite() => (o, None),
        Offset::Given(o) => {
            return Err(Error::InvalidInput(format!(
                "clock offset {o} s is not a number"
            )))
        }
        Offset::Estimate => {
            let s = estimate_offset(&t, &u, tol, opts.max_offset_s)?;
            (s.best.offset_s, Some(s))
        }
    };
    let matched = match_at(&t, &u, offset, tol);
    let ids = frame_ids(&thermal.frames);
    let mut rgb_used = vec![false; u.len()];
    let mut pairs = Vec::new();
    let mut unpaired_thermal = Vec::new();
    for (i, m) in matched.iter().enumerate() {
        let k = t_order[i];
        let tf = &thermal.frames[k];
        match *m {
            Some(j) => {
                rgb_used[j] = true;
                let s = tf.t + offset;
                let rf = &rgb.frames[u_order[j]];
                pairs.push(Pair {
                    id: ids[k].clone(),
                    t: s,
                    thermal: tf.clone(),
                    rgb: rf.clone(),
                    dt: rf.t - s,
                });
            }
            None => unpaired_thermal.push(tf.clone()),
        }
    }
    let unpaired_rgb = u_order
        .iter()
        .enumerate()
        .filter(|(j, _)| !rgb_used[*j])
        .map(|(_, &k)| rgb.frames[k].clone())
        .collect();
    Ok(Sync {
        pairs,
        unpaired_thermal,
        unpaired_rgb,
        offset_s: offset,
        offset_estimated: search.is_some(),
        tolerance_s: tol,
        search,
    })
}

/// Positions of `frames` sorted by (time, name, index): the order ties are broken in.
fn time_order(frames: &[Frame]) -> Vec<usize> {
    let mut o: Vec<usize> = (0..frames.len()).collect();
    o.sort_by(|&a, &b| {
        let (x, y) = (&frames[a], &frames[b]);
        x.t.total_cmp(&y.t)
            .then_with(|| x.name.cmp(&y.name))
            .then_with(|| x.index.cmp(&y.index))
    });
    o
}

/// Median of the positive gaps between consecutive sorted times.
pub fn frame_interval(sorted: &[f64]) -> Option<f64> {
    let mut gaps: Vec<f64> = sorted
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|g| *g > 0.0)
        .collect();
    if gaps.is_empty() {
        return None;
    }
    gaps.sort_by(f64::total_cmp);
    let n = gaps.len();
    Some(if n % 2 == 1 {
        gaps[n / 2]
    } else {
        (gaps[n / 2 - 1] + gaps[n / 2]) / 2.0
    })
}

/// Half the finer frame interval: then at most about one frame of the finer stream lies within
/// tolerance of any instant, so the nearest frame is the only candidate in a regular stream.
fn default_tolerance(t: &[f64], u: &[f64]) -> Option<f64> {
    match (frame_interval(t), frame_interval(u)) {
        (Some(a), Some(b)) => Some(a.min(b) / 2.0),
        (Some(a), None) | (None, Some(a)) => Some(a / 2.0),
        (None, None) => None,
    }
}

/// f64 ordered by `total_cmp`, for the heap.
#[derive(Clone, Copy, PartialEq)]
struct Key(f64);
impl Eq for Key {}
impl PartialOrd for Key {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for Key {
    fn cmp(&self, o: &Self) -> Ordering {
        self.0.total_cmp(&o.0)
    }
}

/// "Next free index at or after k" over 0..=n (n is a sentinel that is always free), with path
/// halving.
struct NextFree(Vec<usize>);
impl NextFree {
    fn new(n: usize) -> Self {
        NextFree((0..=n).collect())
    }
    fn find(&mut self, mut k: usize) -> usize {
        while self.0[k] != k {
            self.0[k] = self.0[self.0[k]];
            k = self.0[k];
        }
        k
    }
    fn take(&mut self, k: usize) {
        self.0[k] = k + 1;
    }
}

/// The greedy pairing at `offset`: for each thermal position (in `t`, sorted) the RGB position
/// (in `u`, sorted) it is paired with.
pub(crate) fn match_at(t: &[f64], u: &[f64], offset: f64, tol: f64) -> Vec<Option<usize>> {
    let (n, m) = (t.len(), u.len());
    let mut out = vec![None; n];
    if n == 0 || m == 0 {
        return out;
    }
    // Right: next free j ≥ k. Left, over reversed positions: next free j ≤ k as m − 1 − r.
    let mut right = NextFree::new(m);
    let mut left = NextFree::new(m);
    // First position of each run of equal times: among equal times the earliest free frame is
    // the candidate, as in the (|dt|, i, j) order.
    let mut run_start = vec![0usize; m];
    for j in 1..m {
        run_start[j] = if u[j] == u[j - 1] {
            run_start[j - 1]
        } else {
            j
        };
    }
    let s: Vec<f64> = t.iter().map(|&x| x + offset).collect();
    let p: Vec<usize> = s.iter().map(|&x| u.partition_point(|&y| y < x)).collect();
    // Side 0: at or after p (later RGB); side 1: before p.
    let candidate = |i: usize, side: u8, right: &mut NextFree, left: &mut NextFree| {
        let j = if side == 0 {
            let j = right.find(p[i]);
            (j < m).then_some(j)
        } else if p[i] == 0 {
            None
        } else {
            let r = left.find(m - p[i]);
            (r < m).then(|| right.find(run_start[m - 1 - r]))
        }?;
        let d = (u[j] - s[i]).abs();
        (d <= tol).then_some((Key(d), i, j, side))
    };
    // The first candidates, sorted once, form a queue; the few re-drawn after losing their RGB
    // frame go to a heap; each step takes the smaller head. Same order as one heap, less work.
    let mut queue = Vec::with_capacity(2 * n);
    for i in 0..n {
        for side in [0u8, 1] {
            if let Some(e) = candidate(i, side, &mut right, &mut left) {
                queue.push(e);
            }
        }
    }
    queue.sort_unstable();
    let mut queue = queue.into_iter().peekable();
    let mut heap = BinaryHeap::new();
    let mut taken = vec![false; m];
    loop {
        let from_heap = match (queue.peek(), heap.peek()) {
            (None, None) => break,
            (Some(_), None) => false,
            (None, Some(_)) => true,
            (Some(a), Some(Reverse(b))) => b < a,
        };
        let (_, i, j, side) = if from_heap {
            heap.pop().expect("peeked").0
        } else {
            queue.next().expect("peeked")
        };
        if out[i].is_some() {
            continue;
        }
        if taken[j] {
            if let Some(e) = candidate(i, side, &mut right, &mut left) {
                heap.push(Reverse(e));
            }
            continue;
        }
        out[i] = Some(j);
        taken[j] = true;
        right.take(j);
        left.take(m - 1 - j);
    }
    out
}

/// Pairs, mean |dt| and score of a pairing at `offset`, and the mean dt of its pairs.
fn evaluate(
    t: &[f64],
    u: &[f64],
    m: &[Option<usize>],
    offset: f64,
    tol: f64,
) -> (OffsetCandidate, f64) {
    let (mut n, mut sum, mut sum_abs) = (0usize, 0.0, 0.0);
    for (i, j) in m.iter().enumerate() {
        if let Some(j) = *j {
            let dt = u[j] - (t[i] + offset);
            n += 1;
            sum += dt;
            sum_abs += dt.abs();
        }
    }
    let mean = if n > 0 { sum / n as f64 } else { 0.0 };
    (
        OffsetCandidate {
            offset_s: offset,
            pairs: n,
            mean_abs_dt_s: if n > 0 { sum_abs / n as f64 } else { 0.0 },
            score: n as f64 - sum_abs / tol,
        },
        mean,
    )
}

/// Better first: higher score, more pairs, smaller mean |dt|, smaller |offset|.
fn rank(a: &OffsetCandidate, b: &OffsetCandidate) -> Ordering {
    b.score
        .total_cmp(&a.score)
        .then(b.pairs.cmp(&a.pairs))
        .then(a.mean_abs_dt_s.total_cmp(&b.mean_abs_dt_s))
        .then(a.offset_s.abs().total_cmp(&b.offset_s.abs()))
        .then(a.offset_s.total_cmp(&b.offset_s))
}

/// Above this many binned differences the search would take seconds; the caller should narrow it.
const MAX_DIFFERENCES: u64 = 200_000_000;
const MAX_BINS: usize = 1 << 21;
/// Histogram bins per tolerance.
const BINS_PER_TOL: f64 = 8.0;
/// Histogram peaks refined by exact pairing.
const SEEDS: usize = 24;
const MAX_REFINE: usize = 10;

/// The offset search (docs/FLIGHTS.md, "Offset estimate"): bin every thermal–RGB difference
/// within range, score each bin's window as the exact search would (Σ (1 − |d − o|/tol)), then
/// refine the best local maxima by exact pairing, moving the offset to the mean dt of its pairs
/// until the pairing no longer changes, and keep the best by `rank`.
pub(crate) fn estimate_offset(
    t: &[f64],
    u: &[f64],
    tol: f64,
    max_off: f64,
) -> Result<OffsetSearch> {
    if !(max_off.is_finite() && max_off >= 0.0) {
        return Err(Error::InvalidInput(format!(
            "offset search range {max_off} s: must be a non-negative number of seconds"
        )));
    }
    let (t0, t1) = (t[0], t[t.len() - 1]);
    let (u0, u1) = (u[0], u[u.len() - 1]);
    // Offsets that make the time spans overlap: [u0 − t1, u1 − t0]. When none lies within ±range
    // the clocks plainly differ in origin (a video's timestamps from 0 against calendar times),
    // and the search is centred on the difference of the starts instead.
    let centre = if u0 - t1 <= max_off && u1 - t0 >= -max_off {
        0.0
    } else {
        u0 - t0
    };
    let (lo, hi) = (centre - max_off, centre + max_off);
    let mut differences: u64 = 0;
    {
        let (mut a, mut b) = (0usize, 0usize);
        for &x in t {
            while a < u.len() && u[a] - x < lo {
                a += 1;
            }
            b = b.max(a);
            while b < u.len() && u[b] - x <= hi {
                b += 1;
            }
            differences += (b - a) as u64;
        }
    }
    if differences == 0 {
        return Err(Error::InvalidInput(format!(
            "no thermal and RGB frames are within {max_off} s of each other (around an offset of \
             {centre} s): give the clock offset, or a wider search range"
        )));
    }
    if differences > MAX_DIFFERENCES {
        return Err(Error::InvalidInput(format!(
            "the offset search over ±{max_off} s would compare {differences} frame pairs; give \
             the clock offset, or a narrower search range"
        )));
    }
    // Bins of tol/8 over [lo − tol, hi + tol], so every window of ±tol around an in-range offset
    // is inside; coarser bins when that would be too many.
    let span = hi - lo + 2.0 * tol;
    let mut w = tol / BINS_PER_TOL;
    if span / w > MAX_BINS as f64 {
        w = span / MAX_BINS as f64;
        if w > tol / 2.0 {
            return Err(Error::InvalidInput(format!(
                "an offset search over ±{max_off} s is too wide for a tolerance of {tol} s; give \
                 the clock offset, or a narrower search range"
            )));
        }
    }
    let nb = (span / w).ceil() as usize + 1;
    let origin = lo - tol;
    let mut cnt = vec![0u32; nb];
    let mut sum = vec![0f64; nb];
    {
        let (mut a, mut b) = (0usize, 0usize);
        for &x in t {
            while a < u.len() && u[a] - x < lo {
                a += 1;
            }
            b = b.max(a);
            while b < u.len() && u[b] - x <= hi {
                b += 1;
            }
            for &y in &u[a..b] {
                let d = y - x;
                let k = (((d - origin) / w) as usize).min(nb - 1);
                cnt[k] += 1;
                sum[k] += d - origin;
            }
        }
    }
    let mut p0 = vec![0u64; nb + 1];
    let mut p1 = vec![0f64; nb + 1];
    for k in 0..nb {
        p0[k + 1] = p0[k] + cnt[k] as u64;
        p1[k + 1] = p1[k] + sum[k];
    }
    let half = (tol / w).floor() as usize;
    // Σ_window (1 − |d − c|/tol), from the bins' counts and sums: exact for the bins wholly on
    // one side of c, the centre bin counted by its mean.
    let coarse = |k: usize| -> f64 {
        let c = (k as f64 + 0.5) * w;
        let (a, b) = (k.saturating_sub(half), (k + half + 1).min(nb));
        let nl = (p0[k] - p0[a]) as f64;
        let sl = p1[k] - p1[a];
        let nr = (p0[b] - p0[k + 1]) as f64;
        let sr = p1[b] - p1[k + 1];
        let centre_abs = (sum[k] - c * cnt[k] as f64).abs();
        let n = nl + nr + cnt[k] as f64;
        n - ((c * nl - sl) + (sr - c * nr) + centre_abs) / tol
    };
    let scores: Vec<f64> = (0..nb).map(coarse).collect();
    let mut peaks: Vec<usize> = (0..nb)
        .filter(|&k| {
            scores[k] > 0.0
                && (k == 0 || scores[k] > scores[k - 1])
                && (k + 1 == nb || scores[k] >= scores[k + 1])
        })
        .collect();
    peaks.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    peaks.truncate(SEEDS);
    // Seeds are independent; the ranking below makes the result independent of their order.
    use rayon::prelude::*;
    let mut found: Vec<OffsetCandidate> = peaks
        .par_iter()
        .filter_map(|&k| {
            let mut o = origin + (k as f64 + 0.5) * w;
            let mut m = match_at(t, u, o, tol);
            for _ in 0..MAX_REFINE {
                let (_, mean) = evaluate(t, u, &m, o, tol);
                let o2 = o + mean;
                let m2 = match_at(t, u, o2, tol);
                let same = m2 == m;
                o = o2;
                m = m2;
                if same {
                    break;
                }
            }
            let (c, _) = evaluate(t, u, &m, o, tol);
            (c.pairs > 0).then_some(c)
        })
        .collect();
    found.sort_by(rank);
    found.dedup_by(|a, b| (a.offset_s - b.offset_s).abs() <= 1e-9 * (1.0 + b.offset_s.abs()));
    let evaluated = peaks.len();
    let mut it = found.into_iter();
    let best = it.next().ok_or_else(|| {
        Error::InvalidInput(format!(
            "no offset within ±{max_off} s pairs any frames within {tol} s"
        ))
    })?;
    let runner_up = it.find(|c| (c.offset_s - best.offset_s).abs() > tol);
    let ambiguous = runner_up
        .as_ref()
        .is_some_and(|r| r.score >= AMBIGUOUS_RATIO * best.score);
    Ok(OffsetSearch {
        centre_s: centre,
        differences,
        evaluated,
        best,
        runner_up,
        ambiguous,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::SplitMix64;

    /// The rule as written: all candidate edges sorted by (|dt|, i, j), taken when both are free.
    fn brute(t: &[f64], u: &[f64], offset: f64, tol: f64) -> Vec<Option<usize>> {
        let mut edges = Vec::new();
        for (i, &x) in t.iter().enumerate() {
            for (j, &y) in u.iter().enumerate() {
                let d = (y - (x + offset)).abs();
                if d <= tol {
                    edges.push((d, i, j));
                }
            }
        }
        edges.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut out = vec![None; t.len()];
        let mut used = vec![false; u.len()];
        for (_, i, j) in edges {
            if out[i].is_none() && !used[j] {
                out[i] = Some(j);
                used[j] = true;
            }
        }
        out
    }

    fn sorted_times(rng: &mut SplitMix64, n: usize, step: f64, quant: f64) -> Vec<f64> {
        let mut v: Vec<f64> = (0..n)
            .map(|_| ((rng.next_f64() * n as f64 * step) / quant).round() * quant)
            .collect();
        v.sort_by(f64::total_cmp);
        v
    }

    #[test]
    fn heap_pairing_equals_the_sorted_edge_rule() {
        let mut rng = SplitMix64::new(11);
        for case in 0..400 {
            let n = 1 + rng.below(40);
            let m = 1 + rng.below(40);
            // Coarse quantisation makes equal times and equal distances common: the tie rules
            // are what this exercises.
            let q = [0.25, 0.5, 1.0][case % 3];
            let t = sorted_times(&mut rng, n, 1.0, q);
            let u = sorted_times(&mut rng, m, 1.0, q);
            let offset = [0.0, 0.25, -0.5, 1.0][case % 4];
            let tol = [0.25, 0.5, 1.0, 3.0, 100.0][case % 5];
            assert_eq!(
                match_at(&t, &u, offset, tol),
                brute(&t, &u, offset, tol),
                "case {case}: t={t:?} u={u:?} offset={offset} tol={tol}"
            );
        }
    }

    #[test]
    fn closer_thermal_frame_wins_and_the_other_falls_back() {
        // Thermal 0.9 and 1.05 both want RGB 1.0; 1.05 is closer and gets it, 0.9 takes 0.8.
        let t = [0.9, 1.05];
        let u = [0.8, 1.0];
        assert_eq!(match_at(&t, &u, 0.0, 0.15), vec![Some(0), Some(1)]);
        // Without the fallback within tolerance, 0.9 stays unpaired.
        assert_eq!(match_at(&t, &u, 0.0, 0.099), vec![None, Some(1)]);
        // A tie goes to the earlier thermal frame.
        assert_eq!(match_at(&[0.9, 1.1], &[1.0], 0.0, 0.2), vec![Some(0), None]);
        // A thermal frame halfway between two RGB frames takes the earlier one.
        assert_eq!(match_at(&[1.0], &[0.5, 1.5], 0.0, 1.0), vec![Some(0)]);
    }

    #[test]
    fn intervals_and_default_tolerance() {
        // Equal times (gap 0) do not count; the median is robust to one long gap.
        assert_eq!(frame_interval(&[0.0, 0.25, 0.25, 0.75, 1.0]), Some(0.25));
        assert_eq!(frame_interval(&[0.0, 0.25, 0.5, 0.75]), Some(0.25));
        assert_eq!(frame_interval(&[1.0, 1.0]), None);
        assert_eq!(
            default_tolerance(&[0.0, 1.0, 2.0], &[0.0, 0.25, 0.5]),
            Some(0.125)
        );
        assert_eq!(default_tolerance(&[0.0], &[0.0, 0.25]), Some(0.125));
        assert_eq!(default_tolerance(&[0.0], &[5.0]), None);
    }

    #[test]
    fn estimate_finds_a_jittered_offset_and_flags_a_regular_one() {
        let mut rng = SplitMix64::new(5);
        let mut t = vec![0.0];
        for _ in 1..300 {
            let last = *t.last().unwrap();
            t.push(last + 0.1 * (0.6 + 0.8 * rng.next_f64()));
        }
        let truth = 3.217;
        let u: Vec<f64> = t
            .iter()
            .map(|x| x + truth + 0.0005 * rng.gaussian())
            .collect();
        let s = estimate_offset(&t, &u, 0.05, 30.0).unwrap();
        assert!((s.best.offset_s - truth).abs() < 1e-3, "{s:?}");
        assert_eq!(s.best.pairs, 300);
        assert!(!s.ambiguous, "{s:?}");
        // Regular 10 Hz streams: every whole number of frame periods fits as well.
        let t: Vec<f64> = (0..300).map(|k| k as f64 * 0.1).collect();
        let u: Vec<f64> = t.iter().map(|x| x + 1.0).collect();
        let s = estimate_offset(&t, &u, 0.05, 30.0).unwrap();
        assert!(s.ambiguous, "{s:?}");
        // Clocks 1000 s apart: no offset within ±5 s overlaps the streams, so the search is
        // centred on the difference of their starts.
        let far: Vec<f64> = t.iter().map(|x| x + 1000.0).collect();
        let s = estimate_offset(&t, &far, 0.05, 5.0).unwrap();
        assert_eq!(s.centre_s, 1000.0);
        assert!((s.best.offset_s - 1000.0).abs() < 5.0 + 1e-9, "{s:?}");
        // Overlapping spans, but no two frames within range of each other.
        let e = estimate_offset(&[0.0, 100.0], &[50.0], 0.05, 5.0).unwrap_err();
        assert!(e.to_string().contains("within 5 s"), "{e}");
    }
}
