//! The similarity through the best optimum: one more start at the finest level.
//!
//! The finest level refines all 8 parameters of a homography from the coarse levels'
//! similarity. On small frames with little shared structure that refinement can settle in a
//! bent basin (perspective or shear fitted to chance edges) while the similarity through it,
//! refined on its own at the same level, scores higher: on the 160×120 thermal frames of the
//! flights of docs/BATCH.md it did so on 52 of 331 claims, two of them 9.3 thermal px off the
//! truth where the similarity lay 0.6–0.7 px from it (TNO 10 in daylight). The
//! homography refined from that similarity then joins the finest level's candidates, so the
//! registration keeps whichever scores best; nothing new is judged and nothing is thresholded.
use super::refine::{self, Region};
use super::{DenseFailure, DenseOptions, Motion};
use crate::backend::Backend;
use crate::geometry::{ErrorUnit, Homography};
use crate::image::Gray8;

/// The similarity refined through a homography's optimum.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SimilarityRival {
    pub homography: Homography,
    /// ρ of the refined similarity at the level it was refined at.
    pub similarity: f64,
    /// Mean corner distance from the homography, source px.
    pub gap_px: f64,
}

/// The least-squares similarity (u, v) = (a x − b y + tx, b x + a y + ty) through `h` over a
/// 5×5 grid of the `src` frame; None when `h` does not map the grid.
pub fn fit_similarity(h: &Homography, src: (usize, usize)) -> Option<Homography> {
    let (w, ht) = (src.0 as f64 - 1.0, src.1 as f64 - 1.0);
    // Normal equations of the 4 unknowns (a, b, tx, ty), centred on the frame for conditioning.
    let (cx, cy) = (w / 2.0, ht / 2.0);
    let mut pts = Vec::with_capacity(25);
    for i in 0..5 {
        for j in 0..5 {
            let p = (w * i as f64 / 4.0, ht * j as f64 / 4.0);
            let q = h.apply(p)?;
            pts.push((p.0 - cx, p.1 - cy, q.0, q.1));
        }
    }
    let n = pts.len() as f64;
    let (mu, mv) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.2 / n, a.1 + p.3 / n));
    // With centred x, y (their grid means are 0) the normal equations decouple.
    let (mut sxx, mut sa, mut sb) = (0.0, 0.0, 0.0);
    for &(x, y, u, v) in &pts {
        let (du, dv) = (u - mu, v - mv);
        sxx += x * x + y * y;
        sa += x * du + y * dv;
        sb += x * dv - y * du;
    }
    if sxx <= 0.0 {
        return None;
    }
    let (a, b) = (sa / sxx, sb / sxx);
    // u = a x' − b y' + mu with x' = x − cx, y' = y − cy: back to uncentred coordinates.
    let tx = mu - a * cx + b * cy;
    let ty = mv - b * cx - a * cy;
    Some(Homography::new(a, -b, tx, b, a, ty, 0.0, 0.0, 1.0))
}

/// Refines the similarity through `h` at source long side `side` (inside `region` when it
/// holds there), with `opts` but a similarity model.
pub(crate) fn similarity_rival(
    engine: &dyn Backend,
    src: &Gray8,
    dst: &Gray8,
    h: &Homography,
    side: usize,
    opts: &DenseOptions,
    region: Option<&Region>,
) -> Result<Option<SimilarityRival>, DenseFailure> {
    let size = (src.width, src.height);
    let Some(start) = fit_similarity(h, size) else {
        return Ok(None);
    };
    let sim_opts = DenseOptions {
        model: Motion::Similarity,
        ..opts.clone()
    };
    let r = refine::refine_level(engine, src, dst, &start, side, &sim_opts, region)?;
    Ok(Some(SimilarityRival {
        homography: r.homography,
        similarity: r.similarity,
        gap_px: r.homography.corner_error(h, size, ErrorUnit::Src),
    }))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_similarity_fits_itself() {
        let s = Homography::new(1.8, -0.1, 12.0, 0.1, 1.8, -7.0, 0.0, 0.0, 1.0);
        let f = fit_similarity(&s, (160, 120)).unwrap();
        assert!(f.corner_error(&s, (160, 120), ErrorUnit::Src) < 1e-9);
    }

    #[test]
    fn a_tilted_map_fits_a_similarity_between_its_corners() {
        let h = Homography::new(1.8, 0.0, 10.0, 0.0, 1.8, 5.0, 0.001, 0.0, 1.0);
        let f = fit_similarity(&h, (160, 120)).unwrap();
        let gap = f.corner_error(&h, (160, 120), ErrorUnit::Src);
        // The perspective bends the right edge by about 16% of the scale: several px at the
        // corners, none of it a similarity can take up.
        assert!(gap > 3.0 && gap < 20.0, "gap {gap}");
        assert!(f[(2, 0)] == 0.0 && (f[(0, 0)] - f[(1, 1)]).abs() < 1e-12);
    }
}
