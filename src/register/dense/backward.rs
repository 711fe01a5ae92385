//! The backward registration as a check of the forward one.
//!
//! The forward registration maps thermal onto visible; the backward one maps visible onto
//! thermal from the inverse start (the inverse prior, or the reciprocal scale hint), with its own
//! pyramid, fields, starts and null alignments. Where both optima are right, the backward one's
//! inverse lies on the forward one; a chance optimum of one direction's sampling has no reason to
//! be the other's. So:
//!
//! - **Guard**: a forward claim is refused when the backward registration *claims* a map whose
//!   inverse lies more than [`Backward::guard_px`] thermal px (mean corner distance) from it:
//!   two confident answers that disagree cannot both be right.
//! - **Backing**: a forward optimum refused only by the standing-out gates (confidence, margin,
//!   ambiguity), with a confidence and a margin above the backing's floors and every other gate
//!   passed, is claimed when the backward optimum, claimed or not, lies within
//!   [`Backward::backing_px`] of it.
//!
//! Never after a global search: there no hint or prior places either optimum. The thresholds and
//! their origin: `docs/CROSSMODAL.md`, "Never lie", "Forward and backward".
use super::{register_one, DenseFailure, DenseOptions, DenseResult, FailureKind};
use crate::geometry::{ErrorUnit, Homography};
use crate::image::Gray8;

/// Options of the backward check (all 0: off).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Backward {
    /// A claim is refused when the backward registration claims a map whose inverse lies more
    /// than this many thermal px from it (0 = no guard).
    pub guard_px: f64,
    /// A near refusal is claimed when the backward optimum lies within this many thermal px of
    /// it (0 = no backing).
    pub backing_px: f64,
    /// … if its confidence reaches this,
    pub backing_min_confidence: f64,
    /// … and its margin this.
    pub backing_min_margin: f64,
}

impl Backward {
    /// No backward registration is run.
    pub const OFF: Backward = Backward {
        guard_px: 0.0,
        backing_px: 0.0,
        backing_min_confidence: 0.0,
        backing_min_margin: 0.0,
    };

    /// What `docs/CROSSMODAL.md` measured ("Forward and backward"), all four chosen on the
    /// tuning parts (the evaluation set's and the first rig's flight frames).
    pub const DEFAULT: Backward = Backward {
        guard_px: 3.0,
        backing_px: 1.0,
        backing_min_confidence: 4.5,
        backing_min_margin: 0.12,
    };

    /// Whether any part of the check is on.
    pub fn is_on(&self) -> bool {
        self.guard_px > 0.0 || self.backing_px > 0.0
    }
}

/// One direction's optimum with its gates' verdict (`super::register_one`).
pub(crate) struct Judged {
    pub result: DenseResult,
    /// The first gate failed, with its reason; `None`: claimed.
    pub refusal: Option<(FailureKind, String)>,
    /// Refused only by the standing-out gates, above the backing's floors (never after a
    /// global search).
    pub backable: bool,
}

impl Judged {
    pub(crate) fn into_outcome(self) -> Result<DenseResult, DenseFailure> {
        match self.refusal {
            None => Ok(self.result),
            Some((kind, reason)) => Err(DenseFailure {
                kind,
                reason,
                partial: Some(Box::new(self.result)),
            }),
        }
    }
}

/// Whether the check runs at all: switched on, and a hint or a prior places the optima.
pub(crate) fn applies(init: Option<&Homography>, opts: &DenseOptions) -> bool {
    opts.backward.is_on() && !(init.is_none() && opts.search)
}

/// Whether the forward verdict calls for the backward registration: a claim with the guard on,
/// or a refusal the backing may lift. Asked only where the check [`applies`] (never after a
/// global search).
pub(crate) fn wanted(opts: &DenseOptions, forward: &Judged) -> bool {
    match forward.refusal {
        None => opts.backward.guard_px > 0.0,
        Some(_) => forward.backable,
    }
}

/// Both directions of one pair: the forward registration's verdict, and the backward one's
/// (`None`: not run, or no inverse start; a stopped run is an `Err` that `decide` leaves unused).
///
/// Both run at once where a core is idle: on a claim (most pairs of a flight) the backward one
/// is needed anyway, and each is deterministic however its rows are spread over threads. Where
/// no core took it up before the forward verdict is in (a busy batch), it runs after, and only
/// if that verdict calls for it; where it is under way when a verdict that does not call for it
/// comes in (a refusal the backing cannot lift), it stops at its next start or level. So the
/// outcome is the same either way, and a refused pair costs about its forward run alone
/// (`docs/BENCHMARKS.md`, "The backward check").
pub(crate) fn both_directions(
    engine: &dyn crate::backend::Backend,
    src: &Gray8,
    dst: &Gray8,
    init: Option<&Homography>,
    opts: &DenseOptions,
) -> (
    Result<Judged, DenseFailure>,
    Option<Result<Judged, DenseFailure>>,
) {
    use std::sync::atomic::{AtomicBool, Ordering};
    let not_needed = AtomicBool::new(false);
    rayon::join(
        || {
            let f = register_one(engine, src, dst, init, opts, None);
            let needed = f.as_ref().is_ok_and(|j| wanted(opts, j));
            not_needed.store(!needed, Ordering::Release);
            f
        },
        // An answer the forward verdict does not call for, finished or stopped, is left unused
        // by `decide`.
        || {
            if not_needed.load(Ordering::Acquire) {
                return None;
            }
            register_backward(engine, src, dst, init, opts, Some(&not_needed))
        },
    )
}

/// The backward registration: visible onto thermal from the inverse start (`None`: the prior
/// has no inverse). `stop`: see [`both_directions`].
fn register_backward(
    engine: &dyn crate::backend::Backend,
    src: &Gray8,
    dst: &Gray8,
    init: Option<&Homography>,
    opts: &DenseOptions,
    stop: Option<&std::sync::atomic::AtomicBool>,
) -> Option<Result<Judged, DenseFailure>> {
    let back_init = match init {
        Some(h) => Some(h.inverse()?),
        None => None,
    };
    let back_opts = DenseOptions {
        scale_hint: opts.scale_hint.map(|s| 1.0 / s),
        backward: Backward::OFF,
        ..opts.clone()
    };
    Some(register_one(
        engine,
        dst,
        src,
        back_init.as_ref(),
        &back_opts,
        stop,
    ))
}

/// The forward outcome after the backward check (see the module documentation). Where the
/// forward verdict does not call for the backward registration (a refusal the backing cannot
/// lift, or the guard off for a claim), it is left unused and unsaid if it ran at all, so the
/// outcome is the forward one's as if the check were off.
pub(crate) fn decide(
    src: &Gray8,
    opts: &DenseOptions,
    forward: Judged,
    back: Option<Result<Judged, DenseFailure>>,
) -> Result<DenseResult, DenseFailure> {
    let b = opts.backward;
    let Some(back) = back.filter(|_| wanted(opts, &forward)) else {
        return forward.into_outcome();
    };
    let mut forward = forward;
    let back = match back {
        Ok(j) => j,
        // A device error is the caller's to see; any other failure means there is no backward
        // optimum: a claim stands on its own, a refusal stays one.
        Err(e) if e.kind == FailureKind::Backend => return Err(e),
        Err(e) => {
            forward.result.note.push_str(&format!(
                "; backward registration (visible onto thermal) found no optimum: {}",
                e.reason
            ));
            return forward.into_outcome();
        }
    };
    let gap = back
        .result
        .homography
        .inverse()
        .map_or(f64::INFINITY, |bi| {
            forward
                .result
                .homography
                .corner_error(&bi, (src.width, src.height), ErrorUnit::Src)
        });
    let gap = if gap.is_nan() { f64::INFINITY } else { gap };
    let back_claims = back.refusal.is_none();
    forward.result.note.push_str(&format!(
        "; backward registration (visible onto thermal) {}: its optimum {gap:.2} thermal px \
         away, confidence {:.2}, margin {:.3}",
        match &back.refusal {
            None => "claims".to_string(),
            Some((kind, _)) => format!("refuses ({kind:?})"),
        },
        back.result.confidence,
        back.result.margin
    ));
    match (
        verdict(&b, forward.refusal.is_none(), back_claims, gap),
        forward.refusal.take(),
    ) {
        (Verdict::Contradicted, _) => Err(DenseFailure {
            kind: FailureKind::Unconfirmed,
            reason: format!(
                "the backward registration (visible onto thermal) claims a map {gap:.1} thermal \
                 px from the dense optimum (bound {:.1})",
                b.guard_px
            ),
            partial: Some(Box::new(forward.result)),
        }),
        (Verdict::Backed, Some((_, reason))) => {
            forward.result.note.push_str(&format!(
                "; backed by the backward optimum (within {:.1} px), though {reason}",
                b.backing_px
            ));
            Ok(forward.result)
        }
        (_, refusal) => {
            forward.refusal = refusal;
            forward.into_outcome()
        }
    }
}

/// What the backward check makes of the forward verdict.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Verdict {
    /// The forward claim stands (the backward one agrees, refuses, or the guard is off).
    Stands,
    /// The backward registration claims a map more than `guard_px` away: refused.
    Contradicted,
    /// A near refusal whose backward optimum lies within `backing_px`: claimed.
    Backed,
    /// The forward refusal stands.
    StaysRefused,
}

/// The rule of the module documentation. `gap`: thermal px between the forward optimum and the
/// backward one's inverse (NaN or infinite when there is none).
pub(crate) fn verdict(b: &Backward, forward_claims: bool, back_claims: bool, gap: f64) -> Verdict {
    let within = |bound: f64| bound > 0.0 && gap <= bound;
    match forward_claims {
        true if b.guard_px > 0.0 && back_claims && !within(b.guard_px) => Verdict::Contradicted,
        true => Verdict::Stands,
        false if within(b.backing_px) => Verdict::Backed,
        false => Verdict::StaysRefused,
    }
}
