//! Normalised DLT (formulas 12–15) and plausibility checks.
//!
//! Convention: H maps SRC pixels to DST pixels, q ≃ H·p with p = (x, y, 1)ᵀ, and is scaled so
//! that h33 = 1 whenever h33 is not negligibly small (then it has unit Frobenius norm instead).
use super::Point;
use nalgebra::{Matrix3, SMatrix, SymmetricEigen};

/// Maps `p` by `h` (formula 13). Returns None when the point maps to (or numerically near)
/// infinity, i.e. its homogeneous w is ~0 relative to the terms that make it up, or when
/// anything is non-finite.
pub fn transfer(h: &Homography, p: &Point) -> Option<Point> {
    let (x, y) = (p.x, p.y);
    let w_terms = (h[(2, 0)] * x).abs() + (h[(2, 1)] * y).abs() + h[(2, 2)].abs();
    let w = h[(2, 0)] * x + h[(2, 1)] * y + h[(2, 2)];
    // Relative test: an absolute epsilon would depend on how H happens to be scaled.
    if !w.is_finite() || w.abs() <= 1e-12 * w_terms || w == 0.0 {
        return None;
    }
    let u = (h[(0, 0)] * x + h[(0, 1)] * y + h[(0, 2)]) / w;
    let v = (h[(1, 0)] * x + h[(1, 1)] * y + h[(1, 2)]) / w;
    if u.is_finite() && v.is_finite() {
        Some(Point::new(u, v))
    } else {
        None
    }
}

/// Transfer error ‖dstᵢ − H·srcᵢ‖ in DST pixels per correspondence; ∞ where the point maps to
/// infinity or is non-finite (so RMS/median over them make the failure visible rather than
/// hiding it). Extra elements of the longer slice are ignored.
pub fn reprojection_errors(h: &Homography, src: &[Point], dst: &[Point]) -> Vec<f64> {
    src.iter()
        .zip(dst)
        .map(|(p, q)| match transfer(h, p) {
            Some(m) => {
                let d = ((m.x - q.x).powi(2) + (m.y - q.y).powi(2)).sqrt();
                if d.is_finite() {
                    d
                } else {
                    f64::INFINITY
                }
            }
            None => f64::INFINITY,
        })
        .collect()
}

/// Hartley normalisation: p' = s·(p − c) with c the centroid and s chosen so the mean distance
/// from c is √2. A similarity, so distances in the normalised frame are distances in pixels
/// times `s`.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Normalizer {
    pub cx: f64,
    pub cy: f64,
    pub s: f64,
}

impl Normalizer {
    /// None when no point is selected or all selected points coincide.
    pub fn from_selected(pts: &[Point], select: impl Fn(usize) -> bool) -> Option<Self> {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0usize);
        for (i, p) in pts.iter().enumerate() {
            if select(i) {
                sx += p.x;
                sy += p.y;
                n += 1;
            }
        }
        if n == 0 {
            return None;
        }
        let (cx, cy) = (sx / n as f64, sy / n as f64);
        let mut dist = 0.0;
        for (i, p) in pts.iter().enumerate() {
            if select(i) {
                dist += ((p.x - cx).powi(2) + (p.y - cy).powi(2)).sqrt();
            }
        }
        let mean = dist / n as f64;
        let s = std::f64::consts::SQRT_2 / mean;
        (cx.is_finite() && cy.is_finite() && s.is_finite() && mean > 0.0).then_some(Normalizer {
            cx,
            cy,
            s,
        })
    }

    #[inline]
    pub fn apply(&self, p: &Point) -> (f64, f64) {
        (self.s * (p.x - self.cx), self.s * (p.y - self.cy))
    }

    #[inline]
    pub fn apply_point(&self, p: &Point) -> Point {
        let (x, y) = self.apply(p);
        Point::new(x, y)
    }

    pub fn matrix(&self) -> Matrix3<f64> {
        Matrix3::new(
            self.s,
            0.0,
            -self.s * self.cx,
            0.0,
            self.s,
            -self.s * self.cy,
            0.0,
            0.0,
            1.0,
        )
    }

    pub fn inverse_matrix(&self) -> Matrix3<f64> {
        let inv = 1.0 / self.s;
        Matrix3::new(inv, 0.0, self.cx, 0.0, inv, self.cy, 0.0, 0.0, 1.0)
    }
}

/// Hartley-normalised DLT from n >= 4 correspondences (src -> dst). None when degenerate.
///
/// Degenerate means: fewer than 4 points, mismatched lengths, any non-finite coordinate, a
/// null space of the DLT system that is not one-dimensional (e.g. all points, or 3 of 4,
/// collinear), or a solution that is itself (numerically) singular.
pub fn dlt(src: &[Point], dst: &[Point]) -> Option<Homography> {
    if src.len() != dst.len() || src.len() < 4 {
        return None;
    }
    let finite = |p: &Point| p.x.is_finite() && p.y.is_finite();
    if !src.iter().all(finite) || !dst.iter().all(finite) {
        return None;
    }
    dlt_selected(src, dst, |_| true)
}

/// DLT over the correspondences for which `select(i)` holds (RANSAC's local optimisation uses
/// this on an inlier mask without gathering the points into new vectors).
pub(crate) fn dlt_selected(
    src: &[Point],
    dst: &[Point],
    select: impl Fn(usize) -> bool + Copy,
) -> Option<Homography> {
    let n = src.len().min(dst.len());
    let in_range = move |i: usize| i < n && select(i);
    let ts = Normalizer::from_selected(src, in_range)?;
    let td = Normalizer::from_selected(dst, in_range)?;

    // Accumulate AᵀA (9×9) directly instead of forming the 2n×9 matrix A: the smallest
    // eigenvector of AᵀA is the smallest right singular vector of A, and after Hartley
    // normalisation squaring the condition number still leaves ~1e-12 accuracy.
    let mut ata = SMatrix::<f64, 9, 9>::zeros();
    let mut count = 0usize;
    for i in 0..n {
        if !select(i) {
            continue;
        }
        let (x, y) = ts.apply(&src[i]);
        let (u, v) = td.apply(&dst[i]);
        let r1 = [-x, -y, -1.0, 0.0, 0.0, 0.0, u * x, u * y, u];
        let r2 = [0.0, 0.0, 0.0, -x, -y, -1.0, v * x, v * y, v];
        for a in 0..9 {
            for b in a..9 {
                ata[(a, b)] += r1[a] * r1[b] + r2[a] * r2[b];
            }
        }
        count += 1;
    }
    if count < 4 {
        return None;
    }
    for a in 0..9 {
        for b in 0..a {
            ata[(a, b)] = ata[(b, a)];
        }
    }
    if !ata.iter().all(|v| v.is_finite()) {
        return None;
    }

    let eig = SymmetricEigen::try_new(ata, 1e-15, 1000)?;
    let mut order: [usize; 9] = std::array::from_fn(|i| i);
    order.sort_by(|&a, &b| eig.eigenvalues[a].total_cmp(&eig.eigenvalues[b]));
    let lmax = eig.eigenvalues[order[8]];
    let second = eig.eigenvalues[order[1]];
    // A second (near-)zero eigenvalue means a family of solutions: collinear configurations.
    if !lmax.is_finite() || lmax <= 0.0 || second <= 1e-12 * lmax {
        return None;
    }
    let hv = eig.eigenvectors.column(order[0]);
    let hn = Matrix3::new(
        hv[0], hv[1], hv[2], hv[3], hv[4], hv[5], hv[6], hv[7], hv[8],
    );
    // ‖hn‖ = 1 here; a rank-deficient solution maps the plane onto a line or a point.
    if hn.determinant().abs() < 1e-9 {
        return None;
    }
    Homography::from_matrix(td.inverse_matrix() * hn * ts.matrix()).normalized()
}

/// Thresholds for [`check_plausible_with`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlausibilityLimits {
    /// The source image's area may grow or shrink by at most this factor (default 400, i.e.
    /// 20× linear: a 640×512 thermal frame may cover anything from 32×26 to 12800×10240 RGB
    /// pixels, which spans every lens pairing we expect, while maps that squash the frame
    /// to a sliver or blow it up are rejected).
    pub max_area_scale: f64,
    /// Largest ratio of the homogeneous w between corners (default 10). w sets the local scale
    /// (area ∝ 1/w³), so 10 means a 1000× area change across the frame: far beyond the mild
    /// perspective between two co-mounted cameras or a UAV's oblique views.
    pub max_perspective: f64,
    /// Largest condition number of H with both images scaled to about [−1, 1]² (default 1e4).
    pub max_condition: f64,
    /// Smallest overlap between the mapped source and the destination frame, as a fraction of
    /// the smaller of the two areas (default 0.01).
    pub min_overlap: f64,
}

impl Default for PlausibilityLimits {
    fn default() -> Self {
        PlausibilityLimits {
            max_area_scale: 400.0,
            max_perspective: 10.0,
            max_condition: 1e4,
            min_overlap: 0.01,
        }
    }
}

/// Why a homography was judged implausible.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum Implausible {
    #[error("empty image size")]
    EmptyImage,
    #[error("homography has non-finite entries or maps a corner to a non-finite point")]
    NonFinite,
    #[error(
        "the horizon of the homography crosses the source image (corner {corner} maps behind it)"
    )]
    BehindHorizon { corner: usize },
    #[error("mapped source quadrilateral is mirrored or not convex")]
    Flipped,
    #[error("area scale {scale:.3e} outside [1/{limit}, {limit}]")]
    AreaScale { scale: f64, limit: f64 },
    #[error("perspective too strong: corner scale ratio {ratio:.1} exceeds {limit}")]
    Perspective { ratio: f64, limit: f64 },
    #[error(
        "homography is ill-conditioned (condition number {condition:.3e} exceeds {limit:.1e})"
    )]
    IllConditioned { condition: f64, limit: f64 },
    #[error(
        "mapped source overlaps the destination frame by only {fraction:.4} (minimum {limit})"
    )]
    NoOverlap { fraction: f64, limit: f64 },
}

/// Rejects implausible maps from a `src_size` image into a `dst_size` frame: orientation flips,
/// near-singular maps, extreme scale or perspective. Err carries a human-readable reason
/// (`Display`). Sizes are (width, height). Uses [`PlausibilityLimits::default`].
pub fn check_plausible(
    h: &Homography,
    src_size: (usize, usize),
    dst_size: (usize, usize),
) -> Result<(), Implausible> {
    check_plausible_with(h, src_size, dst_size, &PlausibilityLimits::default())
}

/// [`check_plausible`] with explicit limits.
pub fn check_plausible_with(
    h: &Homography,
    src_size: (usize, usize),
    dst_size: (usize, usize),
    limits: &PlausibilityLimits,
) -> Result<(), Implausible> {
    if src_size.0 == 0 || src_size.1 == 0 || dst_size.0 == 0 || dst_size.1 == 0 {
        return Err(Implausible::EmptyImage);
    }
    if !h.matrix().iter().all(|v| v.is_finite()) {
        return Err(Implausible::NonFinite);
    }
    let (sw, sh) = (src_size.0 as f64, src_size.1 as f64);
    let (dw, dh) = (dst_size.0 as f64, dst_size.1 as f64);
    // Outer edges of the pixel grid (pixel centres are integers), in clockwise order on screen
    // (y down): TL, TR, BR, BL.
    let corners = [
        (-0.5, -0.5),
        (sw - 0.5, -0.5),
        (sw - 0.5, sh - 0.5),
        (-0.5, sh - 0.5),
    ];

    // w is affine in (x, y), so equal signs at the four corners mean the horizon line does not
    // cross the image. The overall sign of H is arbitrary; the first corner fixes it.
    let ws: Vec<f64> = corners
        .iter()
        .map(|&(x, y)| h[(2, 0)] * x + h[(2, 1)] * y + h[(2, 2)])
        .collect();
    let sign = ws[0].signum();
    for (k, &w) in ws.iter().enumerate() {
        if !w.is_finite() || w == 0.0 || w.signum() != sign {
            return Err(Implausible::BehindHorizon { corner: k });
        }
    }
    let wmax = ws.iter().fold(0.0f64, |m, w| m.max(w.abs()));
    let wmin = ws.iter().fold(f64::INFINITY, |m, w| m.min(w.abs()));
    let ratio = wmax / wmin;
    if ratio.is_nan() || ratio > limits.max_perspective {
        return Err(Implausible::Perspective {
            ratio,
            limit: limits.max_perspective,
        });
    }

    let mut quad = [(0.0, 0.0); 4];
    for (k, &(x, y)) in corners.iter().enumerate() {
        let m = transfer(h, &Point::new(x, y)).ok_or(Implausible::NonFinite)?;
        quad[k] = (m.x, m.y);
    }
    // Same winding as the source corners at every vertex ⇔ convex and not mirrored.
    for k in 0..4 {
        let (a, b, c) = (quad[k], quad[(k + 1) % 4], quad[(k + 2) % 4]);
        let cross = (b.0 - a.0) * (c.1 - b.1) - (b.1 - a.1) * (c.0 - b.0);
        if cross.is_nan() || cross <= 0.0 {
            return Err(Implausible::Flipped);
        }
    }

    let mapped_area = polygon_area(&quad);
    let scale = mapped_area / (sw * sh);
    let limit = limits.max_area_scale;
    if !(scale >= 1.0 / limit && scale <= limit) {
        return Err(Implausible::AreaScale { scale, limit });
    }

    // Condition number in size-normalised coordinates, so that it measures the shape of the
    // map rather than the pixel units.
    let norm = |w: f64, hgt: f64| {
        let s = 2.0 / w.max(hgt);
        Matrix3::new(s, 0.0, -s * w / 2.0, 0.0, s, -s * hgt / 2.0, 0.0, 0.0, 1.0)
    };
    let s_src_inv = norm(sw, sh).try_inverse().ok_or(Implausible::NonFinite)?;
    let hn = norm(dw, dh) * h.matrix() * s_src_inv;
    let sv = hn.singular_values();
    let (smax, smin) = (sv.max(), sv.min());
    let condition = smax / smin;
    if condition.is_nan() || condition > limits.max_condition {
        return Err(Implausible::IllConditioned {
            condition,
            limit: limits.max_condition,
        });
    }

    let frame = [
        (-0.5, -0.5),
        (dw - 0.5, -0.5),
        (dw - 0.5, dh - 0.5),
        (-0.5, dh - 0.5),
    ];
    let overlap = polygon_area(&clip_to_rect(&quad, frame[0], frame[2]));
    let fraction = overlap / mapped_area.min(dw * dh);
    if fraction.is_nan() || fraction < limits.min_overlap {
        return Err(Implausible::NoOverlap {
            fraction,
            limit: limits.min_overlap,
        });
    }
    Ok(())
}

/// Absolute area by the shoelace formula.
fn polygon_area(poly: &[(f64, f64)]) -> f64 {
    let n = poly.len();
    let mut twice = 0.0;
    for k in 0..n {
        let (a, b) = (poly[k], poly[(k + 1) % n]);
        twice += a.0 * b.1 - b.0 * a.1;
    }
    0.5 * twice.abs()
}

/// Sutherland–Hodgman clip of a convex polygon against the axis-aligned box [lo, hi].
fn clip_to_rect(poly: &[(f64, f64)], lo: (f64, f64), hi: (f64, f64)) -> Vec<(f64, f64)> {
    // Each edge of the box as (axis, bound, keep-if-greater).
    let planes = [
        (0, lo.0, true),
        (0, hi.0, false),
        (1, lo.1, true),
        (1, hi.1, false),
    ];
    let mut out: Vec<(f64, f64)> = poly.to_vec();
    for &(axis, bound, greater) in &planes {
        let coord = |p: (f64, f64)| if axis == 0 { p.0 } else { p.1 };
        let inside = |p: (f64, f64)| {
            if greater {
                coord(p) >= bound
            } else {
                coord(p) <= bound
            }
        };
        let input = std::mem::take(&mut out);
        let n = input.len();
        for k in 0..n {
            let (a, b) = (input[k], input[(k + 1) % n]);
            let (ia, ib) = (inside(a), inside(b));
            if ia {
                out.push(a);
            }
            if ia != ib {
                let t = (bound - coord(a)) / (coord(b) - coord(a));
                out.push((a.0 + t * (b.0 - a.0), a.1 + t * (b.1 - a.1)));
            }
        }
        if out.is_empty() {
            break;
        }
    }
    out
}

/// A projective map of the plane, q ≃ H·p, normalised so that h33 = 1 where possible. It owns
/// the forms the stages and reports take (f32 for the warp, rows for JSON), inversion,
/// composition and the corner error that measures one map against another.
///
/// Entries read as `h[(row, col)]`; other matrix algebra goes through [`Homography::matrix`]
/// and [`Homography::from_matrix`]. `*` composes, `/ s` and unary `-` rescale the matrix (the
/// map stays the same); serde uses the reports' row form.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Homography(Matrix3<f64>);

impl Homography {
    /// The map with these entries, row by row (the argument order of `Matrix3::new`).
    #[allow(clippy::too_many_arguments)]
    #[inline]
    pub fn new(
        h11: f64,
        h12: f64,
        h13: f64,
        h21: f64,
        h22: f64,
        h23: f64,
        h31: f64,
        h32: f64,
        h33: f64,
    ) -> Self {
        Homography(Matrix3::new(h11, h12, h13, h21, h22, h23, h31, h32, h33))
    }

    #[inline]
    pub fn identity() -> Self {
        Homography(Matrix3::identity())
    }

    #[inline]
    pub fn from_matrix(m: Matrix3<f64>) -> Self {
        Homography(m)
    }

    #[inline]
    pub fn matrix(&self) -> Matrix3<f64> {
        self.0
    }

    /// The homography of row-major rows (the reports' and truth files' form).
    pub fn from_rows(rows: &[[f64; 3]; 3]) -> Self {
        Homography::new(
            rows[0][0], rows[0][1], rows[0][2], rows[1][0], rows[1][1], rows[1][2], rows[2][0],
            rows[2][1], rows[2][2],
        )
    }

    /// The homography of nine row-major entries. Panics unless `v` holds exactly nine.
    pub fn from_row_slice(v: &[f64]) -> Self {
        Homography(Matrix3::from_row_slice(v))
    }

    /// The rows (the reports' form of a homography).
    pub fn rows(&self) -> [[f64; 3]; 3] {
        let mut out = [[0.0; 3]; 3];
        for (r, row) in out.iter_mut().enumerate() {
            for (c, v) in row.iter_mut().enumerate() {
                *v = self.0[(r, c)];
            }
        }
        out
    }

    /// Row-major f32, scaled so the last element is 1 where possible; None if not finite.
    pub fn to_f32(&self) -> Option<[f32; 9]> {
        let h = &self.0;
        let s = if h[(2, 2)].abs() > 1e-12 {
            h[(2, 2)]
        } else {
            h.norm()
        };
        let mut out = [0f32; 9];
        for (i, v) in out.iter_mut().enumerate() {
            *v = (h[(i / 3, i % 3)] / s) as f32;
        }
        out.iter().all(|v| v.is_finite()).then_some(out)
    }

    /// H⁻¹ (not rescaled); None when singular.
    #[inline]
    pub fn inverse(&self) -> Option<Homography> {
        self.0.try_inverse().map(Homography)
    }

    /// H⁻¹ in f32, scaled so its last element is 1 where possible (the warp stage's input).
    pub fn inverse_f32(&self) -> Option<[f32; 9]> {
        self.inverse()?.to_f32()
    }

    /// Scaled so that h33 = 1, or to unit Frobenius norm when h33 is negligible (the source
    /// origin then maps to infinity and dividing by h33 would blow up).
    pub fn normalized(&self) -> Option<Homography> {
        let h = &self.0;
        let norm = h.norm();
        if !norm.is_finite() || norm == 0.0 {
            return None;
        }
        let h33 = h[(2, 2)];
        let out = if h33.abs() > 1e-10 * norm {
            h / h33
        } else {
            h / norm
        };
        out.iter().all(|v| v.is_finite()).then_some(Homography(out))
    }

    /// Maps `p` (see [`transfer`]).
    pub fn apply(&self, p: (f64, f64)) -> Option<(f64, f64)> {
        transfer(self, &Point::new(p.0, p.1)).map(|q| (q.x, q.y))
    }

    /// Mean corner error of `self` against `truth` for a `src_size` source image. In `Dst`
    /// units: the distance between the corners' images. In `Src` units: the corners' images
    /// under `self`, mapped back by `truth⁻¹`, against the corners themselves.
    pub fn corner_error(
        &self,
        truth: &Homography,
        src_size: (usize, usize),
        unit: ErrorUnit,
    ) -> f64 {
        let (w, h) = (src_size.0 as f64 - 1.0, src_size.1 as f64 - 1.0);
        let corners = [
            Point::new(0.0, 0.0),
            Point::new(w, 0.0),
            Point::new(w, h),
            Point::new(0.0, h),
        ];
        let inv = truth.inverse();
        let mut sum = 0.0;
        for c in &corners {
            let (Some(pe), Some(pt)) = (transfer(self, c), transfer(truth, c)) else {
                return f64::INFINITY;
            };
            sum += match unit {
                ErrorUnit::Dst => (pe - pt).norm(),
                ErrorUnit::Src => match inv.as_ref().and_then(|i| transfer(i, &pe)) {
                    Some(back) => (back - c).norm(),
                    None => return f64::INFINITY,
                },
            };
        }
        sum / 4.0
    }
}

impl std::ops::Index<(usize, usize)> for Homography {
    type Output = f64;
    #[inline]
    fn index(&self, rc: (usize, usize)) -> &f64 {
        &self.0[rc]
    }
}

impl std::ops::Mul for Homography {
    type Output = Homography;
    #[inline]
    fn mul(self, rhs: Homography) -> Homography {
        Homography(self.0 * rhs.0)
    }
}

impl std::ops::Mul<&Homography> for Homography {
    type Output = Homography;
    #[inline]
    fn mul(self, rhs: &Homography) -> Homography {
        Homography(self.0 * rhs.0)
    }
}

impl std::ops::Mul<Homography> for &Homography {
    type Output = Homography;
    #[inline]
    fn mul(self, rhs: Homography) -> Homography {
        Homography(self.0 * rhs.0)
    }
}

impl std::ops::Mul<&Homography> for &Homography {
    type Output = Homography;
    #[inline]
    fn mul(self, rhs: &Homography) -> Homography {
        Homography(self.0 * rhs.0)
    }
}

/// The same map with the matrix scaled by 1/`s` (e.g. `h / h[(2, 2)]` to make h33 = 1).
impl std::ops::Div<f64> for Homography {
    type Output = Homography;
    #[inline]
    fn div(self, s: f64) -> Homography {
        Homography(self.0 / s)
    }
}

/// The same map with the matrix's sign flipped.
impl std::ops::Neg for Homography {
    type Output = Homography;
    #[inline]
    fn neg(self) -> Homography {
        Homography(-self.0)
    }
}

impl std::fmt::Display for Homography {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        std::fmt::Display::fmt(&self.0, f)
    }
}

/// The reports' form: rows, `[[h11, h12, h13], [h21, h22, h23], [h31, h32, h33]]`.
impl serde::Serialize for Homography {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        self.rows().serialize(s)
    }
}

impl<'de> serde::Deserialize<'de> for Homography {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        <[[f64; 3]; 3]>::deserialize(d).map(|r| Homography::from_rows(&r))
    }
}

/// In which image's pixels errors are measured.
#[derive(
    Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize, clap::ValueEnum,
)]
#[serde(rename_all = "lowercase")]
pub enum ErrorUnit {
    /// Destination (RGB) pixels.
    Dst,
    /// Source (thermal) pixels.
    Src,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample_h() -> Homography {
        // A mild perspective map of a 640×512 frame into a 1920×1080 frame.
        Homography::new(2.1, 0.08, 250.0, -0.05, 1.95, 60.0, 2.0e-5, -3.0e-5, 1.0)
    }

    fn grid_points(n: usize) -> Vec<Point> {
        (0..n)
            .map(|i| {
                // Deterministic spread over the source frame, no three trivially collinear.
                let a = i as f64 * 0.618_033_988_75;
                let b = i as f64 * 0.414_213_562_37;
                Point::new(640.0 * a.fract(), 512.0 * b.fract())
            })
            .collect()
    }

    fn map_all(h: &Homography, pts: &[Point]) -> Vec<Point> {
        pts.iter().map(|p| transfer(h, p).unwrap()).collect()
    }

    fn rel_diff(a: &Homography, b: &Homography) -> f64 {
        (a.matrix() - b.matrix()).norm() / b.matrix().norm()
    }

    #[test]
    fn dlt_from_four_exact_points() {
        let h = sample_h();
        let src = vec![
            Point::new(10.0, 20.0),
            Point::new(600.0, 30.0),
            Point::new(620.0, 500.0),
            Point::new(15.0, 480.0),
        ];
        let dst = map_all(&h, &src);
        let est = dlt(&src, &dst).unwrap();
        assert!(rel_diff(&est, &h) < 1e-8, "{est} vs {h}");
        assert!((est[(2, 2)] - 1.0).abs() < 1e-15);
    }

    #[test]
    fn dlt_from_fifty_exact_points() {
        let h = sample_h();
        let src = grid_points(50);
        let dst = map_all(&h, &src);
        let est = dlt(&src, &dst).unwrap();
        assert!(rel_diff(&est, &h) < 1e-8, "{}", rel_diff(&est, &h));
        let errs = reprojection_errors(&est, &src, &dst);
        assert!(errs.iter().all(|&e| e < 1e-8));
    }

    #[test]
    fn dlt_rejects_degenerate_input() {
        let line: Vec<Point> = (0..10)
            .map(|i| Point::new(i as f64, 2.0 * i as f64 + 1.0))
            .collect();
        let h = sample_h();
        let dst = map_all(&h, &line);
        assert!(dlt(&line, &dst).is_none());
        // Three of four collinear.
        let src = vec![
            Point::new(0.0, 0.0),
            Point::new(100.0, 0.0),
            Point::new(200.0, 0.0),
            Point::new(50.0, 80.0),
        ];
        assert!(dlt(&src, &map_all(&h, &src)).is_none());
        // Too few, mismatched, non-finite, coincident.
        assert!(dlt(&src[..3], &map_all(&h, &src[..3])).is_none());
        assert!(dlt(&src, &map_all(&h, &src)[..3]).is_none());
        let mut bad = grid_points(10);
        let good_dst = map_all(&h, &bad);
        bad[3] = Point::new(f64::NAN, 1.0);
        assert!(dlt(&bad, &good_dst).is_none());
        let same = vec![Point::new(1.0, 1.0); 6];
        assert!(dlt(&same, &same).is_none());
        // All destination points collinear: no invertible H exists.
        let src = grid_points(12);
        let dst: Vec<Point> = src.iter().map(|p| Point::new(p.x, 0.5 * p.x)).collect();
        assert!(dlt(&src, &dst).is_none());
    }

    #[test]
    fn transfer_at_infinity_is_none() {
        let h = Homography::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, -5.0);
        assert!(transfer(&h, &Point::new(5.0, 3.0)).is_none());
        assert!(transfer(&h, &Point::new(f64::NAN, 3.0)).is_none());
        assert!(transfer(&h, &Point::new(6.0, 3.0)).is_some());
        let e = reprojection_errors(&h, &[Point::new(5.0, 0.0)], &[Point::new(0.0, 0.0)]);
        assert_eq!(e, vec![f64::INFINITY]);
    }

    #[test]
    fn plausibility_accepts_sane_maps() {
        assert_eq!(
            check_plausible(&sample_h(), (640, 512), (1920, 1080)),
            Ok(())
        );
        assert_eq!(
            check_plausible(&Homography::identity(), (640, 512), (640, 512)),
            Ok(())
        );
        // Overall sign of H does not matter.
        assert_eq!(
            check_plausible(&(-sample_h()), (640, 512), (1920, 1080)),
            Ok(())
        );
    }

    #[test]
    fn plausibility_rejects_flips() {
        // Mirror in x, shifted back into the frame.
        let h = Homography::new(-1.0, 0.0, 639.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert_eq!(
            check_plausible(&h, (640, 512), (640, 512)),
            Err(Implausible::Flipped)
        );
    }

    #[test]
    fn plausibility_rejects_singular_and_non_finite() {
        // Rank 2: everything lands on the line y = x.
        let h = Homography::new(1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0);
        let r = check_plausible(&h, (640, 512), (640, 512));
        assert!(r.is_err(), "{r:?}");
        let h = Homography::new(1.0, f64::NAN, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert_eq!(
            check_plausible(&h, (640, 512), (640, 512)),
            Err(Implausible::NonFinite)
        );
        assert_eq!(
            check_plausible(&Homography::identity(), (0, 512), (640, 512)),
            Err(Implausible::EmptyImage)
        );
    }

    #[test]
    fn plausibility_rejects_huge_perspective() {
        // Horizon x = 320 runs through the middle of the source image.
        let h = Homography::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0 / 320.0, 0.0, 1.0);
        assert!(matches!(
            check_plausible(&h, (640, 512), (640, 512)),
            Err(Implausible::BehindHorizon { .. })
        ));
        // Horizon just outside the image: no crossing, but w varies by ~60×.
        let h = Homography::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, -1.0 / 650.0, 0.0, 1.0);
        assert!(matches!(
            check_plausible(&h, (640, 512), (640, 512)),
            Err(Implausible::Perspective { .. })
        ));
    }

    #[test]
    fn plausibility_rejects_extreme_scale_and_no_overlap() {
        let tiny = Homography::new(0.01, 0.0, 10.0, 0.0, 0.01, 10.0, 0.0, 0.0, 1.0);
        assert!(matches!(
            check_plausible(&tiny, (640, 512), (1920, 1080)),
            Err(Implausible::AreaScale { .. })
        ));
        let away = Homography::new(1.0, 0.0, 5000.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0);
        assert!(matches!(
            check_plausible(&away, (640, 512), (1920, 1080)),
            Err(Implausible::NoOverlap { .. })
        ));
        // A strongly anisotropic squash to a sliver is ill-conditioned even if the area is ok.
        let squash = Homography::new(40.0, 0.0, 0.0, 0.0, 0.002, 100.0, 0.0, 0.0, 1.0);
        assert!(check_plausible(&squash, (640, 512), (1920, 1080)).is_err());
    }

    #[test]
    fn normalize_handles_zero_h33() {
        let h = Homography::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 1.0, 0.0, 0.0);
        let n = h.normalized().unwrap();
        assert!((n.matrix().norm() - 1.0).abs() < 1e-12);
        assert!(Homography::from_matrix(Matrix3::zeros())
            .normalized()
            .is_none());
    }
}
