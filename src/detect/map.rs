//! Carrying labels from one frame of a fused pair to the other: every vertex goes through the
//! report's homography (thermal → RGB) or its inverse, the mapped shape is clipped to the valid
//! area of the target frame (the target frame ∩ the image of the source frame: where both
//! frames see the scene), and a box becomes the bounding box of its clipped quad. Labels with
//! nothing left are dropped, with the reason.
//!
//! Uncertainty: the mapping is redone with the thermal side moved by the registration's stated
//! uncertainty σ (thermal px) in eight ways — shifted by σ left, right, up and down, scaled and
//! rotated about the frame centre so that the corners move by σ — and each label's IoU margin is
//! the smallest IoU between its nominal target box and a moved one. Below `min_iou_margin` the
//! label is flagged uncertain.
use super::context::{Frame, PairContext};
use super::labels::{Label, Shape};
use super::poly;
use crate::geometry::Homography;
use serde::Serialize;

#[derive(Clone, Debug)]
pub struct MapOptions {
    /// σ in thermal px.
    pub uncertainty_px: f64,
    /// Flag a label whose IoU margin is below this (0 flags none).
    pub min_iou_margin: f64,
    /// Drop a label when less than this fraction of its mapped area is in the valid area.
    pub min_visible: f64,
}

#[derive(Clone, Debug, Serialize)]
pub struct Mapped {
    /// Position in the input (0-based) and its line (YOLO) or annotation (COCO), 1-based.
    pub index: usize,
    pub line: usize,
    pub class: usize,
    /// Source bounding box, px of the source frame (edge coordinates).
    pub source_box_px: [f64; 4],
    /// Target bounding box, px of the target frame; absent when dropped.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub target_box_px: Option<[f64; 4]>,
    /// Fraction of the mapped shape's area inside the valid area.
    pub visible_fraction: f64,
    /// Smallest IoU against the moved mappings (1 = insensitive).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub iou_margin: Option<f64>,
    pub uncertain: bool,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dropped: Option<String>,
    #[serde(skip)]
    pub target: Option<Shape>,
}

/// Thermal-side moves of σ px: the perturbations of the uncertainty test.
pub fn perturbations(thermal_size: (usize, usize), sigma: f64) -> Vec<Homography> {
    let (w, h) = (thermal_size.0 as f64, thermal_size.1 as f64);
    let (cx, cy) = ((w - 1.0) / 2.0, (h - 1.0) / 2.0);
    let r = 0.5 * (w * w + h * h).sqrt();
    let t = |dx: f64, dy: f64| Homography::new(1.0, 0.0, dx, 0.0, 1.0, dy, 0.0, 0.0, 1.0);
    let about_centre = |m: Homography| t(cx, cy) * m * t(-cx, -cy);
    let scale = |s: f64| Homography::new(s, 0.0, 0.0, 0.0, s, 0.0, 0.0, 0.0, 1.0);
    let rot =
        |a: f64| Homography::new(a.cos(), -a.sin(), 0.0, a.sin(), a.cos(), 0.0, 0.0, 0.0, 1.0);
    vec![
        t(sigma, 0.0),
        t(-sigma, 0.0),
        t(0.0, sigma),
        t(0.0, -sigma),
        about_centre(scale(1.0 + sigma / r)),
        about_centre(scale(1.0 - sigma / r)),
        about_centre(rot(sigma / r)),
        about_centre(rot(-sigma / r)),
    ]
}

/// The valid area of `to`: its frame ∩ the image of `from`'s frame.
pub fn valid_area(
    m: &Homography,
    from_size: (usize, usize),
    to_size: (usize, usize),
) -> Vec<poly::Pt> {
    let src = poly::rect(0.0, 0.0, from_size.0 as f64, from_size.1 as f64);
    let dst = poly::rect(0.0, 0.0, to_size.0 as f64, to_size.1 as f64);
    poly::clip_convex(&poly::map_polygon(m, &src), &dst)
}

fn arr(b: (f64, f64, f64, f64)) -> [f64; 4] {
    [b.0, b.1, b.2, b.3]
}

/// The clipped image of `shape` under `m`, and the fraction of its mapped area that is left.
fn map_clip(m: &Homography, shape: &Shape, valid: &[poly::Pt]) -> (Vec<poly::Pt>, f64) {
    let mapped = poly::map_polygon(m, &shape.polygon());
    let full = poly::area(&mapped);
    let clipped = poly::clip_convex(&mapped, valid);
    let frac = if full > 0.0 {
        (poly::area(&clipped) / full).min(1.0)
    } else {
        0.0
    };
    (clipped, frac)
}

pub fn map_labels(
    ctx: &PairContext,
    from: Frame,
    to: Frame,
    labels: &[Label],
    o: &MapOptions,
) -> Vec<Mapped> {
    let m = ctx.mapping(from, to);
    let (fs, ts) = (ctx.size(from), ctx.size(to));
    let valid = valid_area(&m, fs, ts);
    let moved: Vec<Homography> = if o.uncertainty_px > 0.0 {
        perturbations(ctx.thermal_size, o.uncertainty_px)
            .iter()
            .map(|t| ctx.mapping_with(from, to, t))
            .collect()
    } else {
        Vec::new()
    };
    labels
        .iter()
        .enumerate()
        .map(|(index, l)| {
            let (clipped, frac) = map_clip(&m, &l.shape, &valid);
            let mut r = Mapped {
                index,
                line: l.line,
                class: l.class,
                source_box_px: arr(l.shape.bbox()),
                target_box_px: None,
                visible_fraction: frac,
                iou_margin: None,
                uncertain: false,
                dropped: None,
                target: None,
            };
            let b = poly::bbox(&clipped);
            let Some(b) = b.filter(|b| b.2 - b.0 >= 0.5 && b.3 - b.1 >= 0.5) else {
                r.dropped = Some(format!(
                    "outside the {} frame's valid area (no part of it is seen by both frames)",
                    to.name()
                ));
                return r;
            };
            if frac < o.min_visible {
                r.dropped = Some(format!(
                    "only {:.0}% of the mapped shape is in the valid area (below the minimum \
                     visible fraction {})",
                    100.0 * frac,
                    o.min_visible
                ));
                return r;
            }
            r.target_box_px = Some(arr(b));
            r.target = Some(match &l.shape {
                Shape::Box(..) => Shape::Box(b.0, b.1, b.2, b.3),
                Shape::Polygon(_) => Shape::Polygon(clipped),
            });
            if !moved.is_empty() {
                let margin = moved
                    .iter()
                    .map(|mk| {
                        let (c, _) = map_clip(mk, &l.shape, &valid);
                        poly::bbox(&c).map_or(0.0, |bk| poly::iou(b, bk))
                    })
                    .fold(1.0_f64, f64::min);
                r.iou_margin = Some(margin);
                r.uncertain = margin < o.min_iou_margin;
            }
            r
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ctx(h: Homography) -> PairContext {
        PairContext {
            h,
            registration: "features".into(),
            thermal_size: (100, 80),
            rgb_size: (300, 240),
            rms_px: None,
            gsd_mm: (None, None),
            gps: None,
            capture_time: None,
            thermal_source: None,
        }
    }

    fn opts(s: f64) -> MapOptions {
        MapOptions {
            uncertainty_px: s,
            min_iou_margin: 0.5,
            min_visible: 0.0,
        }
    }

    #[test]
    fn a_scaling_maps_boxes_and_clips_at_the_border() {
        // x_rgb = 3 x_th + 1 in centre coordinates: edge u_rgb = 3 u_th.
        let c = ctx(Homography::new(3.0, 0.0, 1.0, 0.0, 3.0, 1.0, 0.0, 0.0, 1.0));
        let l = vec![
            Label {
                class: 1,
                shape: Shape::Box(10.0, 10.0, 20.0, 30.0),
                line: 1,
            },
            Label {
                class: 2,
                shape: Shape::Box(90.0, 70.0, 110.0, 90.0),
                line: 2,
            },
        ];
        let m = map_labels(&c, Frame::Thermal, Frame::Rgb, &l, &opts(1.0));
        let b = m[0].target_box_px.unwrap();
        for (g, w) in b.iter().zip([30.0, 30.0, 60.0, 90.0]) {
            assert!((g - w).abs() < 1e-9, "{b:?}");
        }
        // Half of the second box (in x and in y) lies outside the thermal frame.
        let b2 = m[1].target_box_px.unwrap();
        assert!((b2[2] - 300.0).abs() < 1e-9 && (b2[3] - 240.0).abs() < 1e-9);
        assert!((m[1].visible_fraction - 0.25).abs() < 1e-9);
        // Back: rgb -> thermal.
        let back = vec![Label {
            class: 1,
            shape: Shape::Box(30.0, 30.0, 60.0, 90.0),
            line: 1,
        }];
        let m = map_labels(&c, Frame::Rgb, Frame::Thermal, &back, &opts(1.0));
        let b = m[0].target_box_px.unwrap();
        for (g, w) in b.iter().zip([10.0, 10.0, 20.0, 30.0]) {
            assert!((g - w).abs() < 1e-9, "{b:?}");
        }
        // A 1-px shift of a 10-px-wide box: IoU 9/11.
        assert!(
            (m[0].iou_margin.unwrap() - 9.0 / 11.0).abs() < 0.02,
            "{:?}",
            m[0].iou_margin
        );
    }

    #[test]
    fn boxes_outside_the_overlap_are_dropped() {
        // The thermal frame covers only the left third of the RGB frame.
        let c = ctx(Homography::identity());
        let l = vec![Label {
            class: 0,
            shape: Shape::Box(200.0, 10.0, 250.0, 50.0),
            line: 4,
        }];
        let m = map_labels(&c, Frame::Rgb, Frame::Thermal, &l, &opts(0.0));
        assert!(m[0].dropped.is_some() && m[0].target.is_none());
        assert_eq!(m[0].line, 4);
    }
}
