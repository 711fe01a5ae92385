//! The gates of one direction's optimum, in the order they refuse, and the note that reports
//! what each of them saw (`super::register_one`).
//!
//! The gates are one function of the thresholds the backward check may relax
//! ([`Evidence::refusal`]), so a backed refusal passes every other gate in the same order.
//! Thresholds and their origin: `docs/CROSSMODAL.md`, "Never lie".
use super::confidence::{Judged, SmallFrame};
use super::crosscheck::{self, CrossCheck};
use super::through::SimilarityRival;
use super::{DenseOptions, FailureKind};

/// What an optimum is judged by.
pub(crate) struct Evidence<'a> {
    pub opts: &'a DenseOptions,
    /// ρ at the optimum, and the share of the source that lands in the destination.
    pub similarity: f64,
    pub overlap: f64,
    /// ρ of the best optimum more than `distinct_px` away (−∞: none).
    pub rival: f64,
    /// The optimum against its null alignments.
    pub null: Judged,
    /// The raised gate of a frame smaller than the finest level (`None`: not raised).
    pub small: Option<SmallFrame>,
    /// Why the optimum is not a rigid rig's map (`None`: it is one).
    pub implausible: Option<String>,
    /// Starts that reached the optimum, starts in all, and how many must.
    pub agree: usize,
    pub starts: usize,
    pub need_agree: usize,
    /// The second criterion, and the z it must reach (0: reported, not a gate).
    pub cross: CrossCheck,
    pub min_nmi_z: f64,
}

/// What the note reports besides the gates' evidence.
pub(crate) struct Route<'a> {
    /// Where the starts came from.
    pub how: &'a str,
    /// ρ at the start the optimum was refined from.
    pub initial_similarity: f64,
    /// Hops refined at the finest level, and hops tried.
    pub hops: (usize, usize),
    /// The similarity through the optimum, and whether the optimum was refined from it.
    pub through: Option<SimilarityRival>,
    pub rebased: bool,
}

impl Evidence<'_> {
    /// A different optimum that scores nearly as well: the data cannot tell them apart.
    pub fn ambiguous(&self) -> bool {
        self.rival.is_finite() && self.rival >= self.similarity - self.opts.ambiguity_margin
    }

    /// The first gate the optimum fails, with its reason (`None`: claimed), at these
    /// standing-out thresholds and with or without the ambiguity gate.
    pub fn refusal(
        &self,
        min_confidence: f64,
        min_margin: f64,
        ambiguity: bool,
    ) -> Option<(FailureKind, String)> {
        let (opts, j) = (self.opts, &self.null);
        if self.overlap < opts.min_overlap {
            return Some((
                FailureKind::NoAlignment,
                format!(
                    "only {:.0}% of the source lands in the destination",
                    100.0 * self.overlap
                ),
            ));
        }
        if ambiguity && self.ambiguous() {
            return Some((
                FailureKind::Ambiguous,
                format!(
                    "two dense optima more than {:.1} px apart score alike (ρ {:.3} and {:.3})",
                    opts.distinct_px, self.similarity, self.rival
                ),
            ));
        }
        if j.margin.is_nan() || j.margin < min_margin {
            return Some((
                FailureKind::LowConfidence,
                format!(
                    "dense optimum beats the best far alignment by too little (margin {:.3} < {:.3})",
                    j.margin, min_margin
                ),
            ));
        }
        if j.confidence.is_nan() || j.confidence < min_confidence {
            return Some((
                FailureKind::LowConfidence,
                format!(
                    "dense optimum does not stand out (confidence {:.2} < {:.2})",
                    j.confidence, min_confidence
                ),
            ));
        }
        if let Some(g) = self.small.filter(|g| !g.passes(j.confidence, j.margin)) {
            return Some((
                FailureKind::LowConfidence,
                format!(
                    "dense optimum does not stand out enough for a {} px frame (confidence {:.2} < \
                     {:.2} and margin {:.3} < {:.3})",
                    g.side, j.confidence, g.confidence, j.margin, g.margin
                ),
            ));
        }
        if let Some(why) = &self.implausible {
            return Some((
                FailureKind::Implausible,
                format!("the dense optimum is not a rigid rig's map: {why}"),
            ));
        }
        if self.agree < self.need_agree {
            return Some((
                FailureKind::Unconfirmed,
                format!(
                    "only {} of {} starts reached the dense optimum (at least {} needed)",
                    self.agree, self.starts, self.need_agree
                ),
            ));
        }
        let cross = &self.cross;
        if self.min_nmi_z > 0.0 && (cross.z.is_nan() || cross.z < self.min_nmi_z) {
            return Some((
                FailureKind::Unconfirmed,
                format!(
                    "the second criterion (NMI of gradient magnitudes) does not back the dense \
                     optimum (z {:.2} < {:.2})",
                    cross.z, self.min_nmi_z
                ),
            ));
        }
        crosscheck::peak_refusal(cross, opts.max_nmi_peak_level_px)
            .map(|r| (FailureKind::Unconfirmed, r))
    }

    /// The note of the result: every gate's statistic beside its threshold.
    pub fn note(&self, path: &Route) -> String {
        let (opts, j, cross) = (self.opts, &self.null, &self.cross);
        let gate_or_report = |on: bool, gate: String| {
            if on {
                gate
            } else {
                "reported, not a gate".to_string()
            }
        };
        format!(
            "dense: from {}; {} of {} starts agree; ρ {:.3} → {:.3}; overlap {:.0}%; \
             null ρ mean {:.3} max {:.3}; confidence {:.2} (threshold {:.2}); \
             margin {:.3} (threshold {:.3}){}; gradient-magnitude NMI {:.4} null max {:.4} z {:.2} \
             ({}), its peak {:.1} px ({:.1} level px) away ({}); {} of {} hops refined at the finest level{}{}{}",
            path.how,
            self.agree,
            self.starts,
            path.initial_similarity,
            self.similarity,
            100.0 * self.overlap,
            j.null_mean,
            j.null_max,
            j.confidence,
            opts.min_confidence,
            j.margin,
            opts.min_margin,
            self.small.map_or(String::new(), |g| format!(
                "; a {} px frame: confidence {:.2} or margin {:.3}",
                g.side, g.confidence, g.margin
            )),
            cross.nmi,
            cross.null_max,
            cross.z,
            gate_or_report(
                self.min_nmi_z > 0.0,
                format!("threshold {:.2}", self.min_nmi_z)
            ),
            cross.peak_offset_px,
            cross.peak_offset_level_px,
            gate_or_report(
                opts.max_nmi_peak_level_px > 0.0,
                format!("bound {:.1} level px", opts.max_nmi_peak_level_px)
            ),
            path.hops.0,
            path.hops.1,
            if self.rival.is_finite() {
                format!("; best distinct rival ρ {:.3}", self.rival)
            } else {
                String::new()
            },
            path.through.map_or(String::new(), |r| format!(
                "; similarity through the best ρ {:.3}, {:.1} px away{}",
                r.similarity,
                r.gap_px,
                if path.rebased { ", refined from" } else { "" }
            )),
            self.implausible
                .as_ref()
                .map_or(String::new(), |w| format!("; implausible: {w}"))
        )
    }
}
