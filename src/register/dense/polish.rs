//! A claim refined once more at the thermal frame's own resolution.
//!
//! Every gate judges the optimum at the finest pyramid level, a source long side of
//! [`DenseOptions::finest_side`] (256 px): the null, the second criterion, the backward check and
//! their thresholds all live there. A larger thermal frame is then registered to a fraction of its
//! own pixel only: one finest-level pixel is 2.5 thermal px of a 640×512 drone camera and 5 of a
//! 1280×1024 one, and an optimum half a level pixel off is 1–2.5 thermal px off. After the
//! verdict, a claim is refined further at doubling source sides up to the frame's own (capped at
//! [`DenseOptions::polish_side`], 512 by default), with the same criterion, motion model and
//! plausible region, at most [`POLISH_ITERATIONS`] iterations a level.
//! The verdict and every reported measure (ρ, confidence, margin) stay those of the finest level,
//! so the polish decides nothing: it cannot turn a refusal into a claim or back. A polish that
//! moves the map by more than [`MAX_MOVE_LEVEL_PX`] finest-level pixels is not a polish (the
//! finer fields found another optimum), and the claim keeps the finest level's map.
//!
//! Measured: `docs/CROSSMODAL.md`, "Polish at the frame's resolution".
use super::refine::refine_level;
use super::{plausible, DenseFailure, DenseOptions, DenseResult};
use crate::backend::Backend;
use crate::geometry::{ErrorUnit, Homography};
use crate::image::Gray8;

/// The default cap of the polish's source side: one level above the finest for every frame
/// larger than 256 px (a 640×512 or 1280×1024 frame is polished at 512). On the large-frame
/// evaluation part (tuning) polishing up to the frame's own side (up to 632 px there) gained
/// nothing over 512 and cost a second level (`docs/CROSSMODAL.md`).
pub const DEFAULT_POLISH_SIDE: usize = 512;

/// Iteration cap of a polish level: it starts at the claim, and on the large-frame tuning part
/// 10 gave the errors of 20 (the levels' cap) at half the cost.
pub const POLISH_ITERATIONS: usize = 10;

/// The most a polish may move the map, in finest-level px at the corners (mean), before it is
/// taken for another optimum rather than a sharper view of the same one.
pub const MAX_MOVE_LEVEL_PX: f64 = 2.0;

/// The source sides the polish refines at: doubling from the finest level's, the last one the
/// frame's own long side or the cap. Empty where the finest level is already the frame's size.
pub(crate) fn polish_sides(src: (usize, usize), opts: &DenseOptions) -> Vec<usize> {
    let long = src.0.max(src.1);
    let finest = opts.finest_side.min(long);
    let top = opts.polish_side.min(long);
    let mut sides = Vec::new();
    let mut side = finest;
    while side < top {
        side = (side * 2).min(top);
        sides.push(side);
    }
    sides
}

/// Refines the claim `r` at [`polish_sides`] and keeps the result when it stays near and
/// plausible; the note says what happened. Errors only on a device failure.
pub(crate) fn polish(
    engine: &dyn Backend,
    src: &Gray8,
    dst: &Gray8,
    init: Option<&Homography>,
    opts: &DenseOptions,
    r: &mut DenseResult,
) -> Result<(), DenseFailure> {
    let size = (src.width, src.height);
    let sides = polish_sides(size, opts);
    let Some(&top) = sides.last() else {
        return Ok(());
    };
    let region = super::region(src, dst, init.and_then(|h| h.normalized()), opts);
    let bounded = opts.bounded.then_some(&region);
    let polish_opts = DenseOptions {
        max_iterations: opts.max_iterations.min(POLISH_ITERATIONS),
        ..opts.clone()
    };
    let opts = &polish_opts;
    let mut h = r.homography;
    // ρ at the last side's start and end, for the note (the refinement measures both; with the
    // default cap there is one side, so the start is the claim).
    let (mut start_rho, mut end_rho) = (0.0, 0.0);
    let mut iterations = Vec::new();
    for &side in &sides {
        let step = refine_level(engine, src, dst, &h, side, opts, bounded)?;
        iterations.push(step.iterations.to_string());
        (start_rho, end_rho) = (step.initial_similarity, step.similarity);
        h = step.homography;
    }
    let finest = opts.finest_side.min(src.width.max(src.height));
    let level_px = src.width.max(src.height) as f64 / finest as f64;
    let moved = h.corner_error(&r.homography, size, ErrorUnit::Src);
    let list = sides
        .iter()
        .map(|s| s.to_string())
        .collect::<Vec<_>>()
        .join("/");
    let rho = format!(
        "{} iterations, ρ {start_rho:.3} → {end_rho:.3} at {top} px",
        iterations.join("+")
    );
    let kept = if !moved.is_finite() || moved > MAX_MOVE_LEVEL_PX * level_px {
        format!(
            "not kept: it moved {moved:.2} thermal px (more than {MAX_MOVE_LEVEL_PX} finest-level px)"
        )
    } else if plausible::implausible(&h, size, &region.reference, &opts.bounds).is_some() {
        "not kept: its map is not a rigid rig's".to_string()
    } else {
        r.homography = h;
        format!("moved {moved:.2} thermal px")
    };
    r.note
        .push_str(&format!("; polished at {list} px ({rho}): {kept}"));
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_polish_doubles_up_to_the_frame_or_the_cap() {
        let o = DenseOptions::default();
        assert_eq!(o.finest_side, 256);
        assert!(polish_sides((200, 150), &o).is_empty());
        assert!(polish_sides((256, 192), &o).is_empty());
        assert_eq!(polish_sides((320, 256), &o), vec![320]);
        assert_eq!(polish_sides((640, 512), &o), vec![512]);
        assert_eq!(polish_sides((1280, 1024), &o), vec![512]);
        let full = DenseOptions {
            polish_side: 1280,
            ..DenseOptions::default()
        };
        assert_eq!(polish_sides((640, 512), &full), vec![512, 640]);
        assert_eq!(polish_sides((1280, 1024), &full), vec![512, 1024, 1280]);
        let off = DenseOptions {
            polish_side: 0,
            ..DenseOptions::default()
        };
        assert!(polish_sides((1280, 1024), &off).is_empty());
    }
}
