//! Pinhole camera with Brown–Conrady distortion (METHOD 1.2, formula 1), in OpenCV's conventions:
//! distortion coefficients ordered k1 k2 p1 p2 k3, no skew, pixel centre of the top-left pixel at (0, 0).

use crate::image::{Gray8, Plane};
use nalgebra::{Matrix3, Point2, Point3, Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// Intrinsics and lens distortion of one camera.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Camera {
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub k1: f64,
    pub k2: f64,
    pub k3: f64,
    pub p1: f64,
    pub p2: f64,
}

/// A rigid transform X_cam = R X_world + t, the rotation stored as a Rodrigues vector
/// (axis × angle) because that is the minimal 3-parameter form LM optimises.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    pub rvec: [f64; 3],
    pub tvec: [f64; 3],
}

impl Pose {
    pub fn identity() -> Self {
        Pose {
            rvec: [0.0; 3],
            tvec: [0.0; 3],
        }
    }

    pub fn from_rt(r: &Matrix3<f64>, t: &Vector3<f64>) -> Self {
        let rot = Rotation3::from_matrix(r);
        let a = rot.scaled_axis();
        Pose {
            rvec: [a.x, a.y, a.z],
            tvec: [t.x, t.y, t.z],
        }
    }

    pub fn rotation(&self) -> Matrix3<f64> {
        Rotation3::from_scaled_axis(Vector3::from(self.rvec)).into_inner()
    }

    pub fn translation(&self) -> Vector3<f64> {
        Vector3::from(self.tvec)
    }

    #[inline]
    pub fn apply(&self, x: &Point3<f64>) -> Point3<f64> {
        Point3::from(self.rotation() * x.coords + self.translation())
    }

    /// `self ∘ first`: applies `first`, then `self`.
    pub fn compose(&self, first: &Pose) -> Pose {
        let r = self.rotation() * first.rotation();
        let t = self.rotation() * first.translation() + self.translation();
        Pose::from_rt(&r, &t)
    }
}

impl Camera {
    /// A distortion-free camera.
    pub fn pinhole(fx: f64, fy: f64, cx: f64, cy: f64) -> Self {
        Camera {
            fx,
            fy,
            cx,
            cy,
            k1: 0.0,
            k2: 0.0,
            k3: 0.0,
            p1: 0.0,
            p2: 0.0,
        }
    }

    pub fn k(&self) -> Matrix3<f64> {
        Matrix3::new(self.fx, 0.0, self.cx, 0.0, self.fy, self.cy, 0.0, 0.0, 1.0)
    }

    /// OpenCV's `distCoeffs` order: k1 k2 p1 p2 k3.
    pub fn dist_opencv(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    pub fn is_finite(&self) -> bool {
        [
            self.fx, self.fy, self.cx, self.cy, self.k1, self.k2, self.k3, self.p1, self.p2,
        ]
        .iter()
        .all(|v| v.is_finite())
    }

    /// Applies the lens distortion to normalised image coordinates (x = X/Z, y = Y/Z).
    #[inline]
    pub fn distort_normalized(&self, x: f64, y: f64) -> (f64, f64) {
        let r2 = x * x + y * y;
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let xd = x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
        let yd = y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
        (xd, yd)
    }

    /// Formula 1 with distortion: a point in camera coordinates to pixels. None behind the camera.
    #[inline]
    pub fn project_camera(&self, xc: &Point3<f64>) -> Option<Point2<f64>> {
        if xc.z <= f64::EPSILON {
            return None;
        }
        let (xd, yd) = self.distort_normalized(xc.x / xc.z, xc.y / xc.z);
        Some(Point2::new(self.fx * xd + self.cx, self.fy * yd + self.cy))
    }

    /// Projects a world point seen from `pose`.
    pub fn project(&self, pose: &Pose, xw: &Point3<f64>) -> Option<Point2<f64>> {
        self.project_camera(&pose.apply(xw))
    }

    /// Inverse of the distortion on normalised coordinates, by the same fixed-point iteration as
    /// OpenCV's undistortPoints (the forward model has no closed-form inverse), finished with a
    /// few Newton steps so strong distortion still converges to machine precision.
    pub fn undistort_normalized(&self, xd: f64, yd: f64) -> (f64, f64) {
        let (mut x, mut y) = (xd, yd);
        for _ in 0..20 {
            let r2 = x * x + y * y;
            let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
            let dx = 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x);
            let dy = self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y;
            if radial.abs() < 1e-12 {
                break;
            }
            let nx = (xd - dx) / radial;
            let ny = (yd - dy) / radial;
            let done = (nx - x).abs() + (ny - y).abs() < 1e-15;
            x = nx;
            y = ny;
            if done {
                break;
            }
        }
        // Newton on F(x, y) = distort(x, y) - (xd, yd), with a numeric Jacobian.
        for _ in 0..5 {
            let (fx0, fy0) = self.distort_normalized(x, y);
            let (ex, ey) = (fx0 - xd, fy0 - yd);
            if ex.abs() + ey.abs() < 1e-15 || !ex.is_finite() {
                break;
            }
            let h = 1e-7;
            let (ax, ay) = self.distort_normalized(x + h, y);
            let (bx, by) = self.distort_normalized(x, y + h);
            let (j11, j21, j12, j22) = (
                (ax - fx0) / h,
                (ay - fy0) / h,
                (bx - fx0) / h,
                (by - fy0) / h,
            );
            let det = j11 * j22 - j12 * j21;
            if det.abs() < 1e-12 {
                break;
            }
            x -= (j22 * ex - j12 * ey) / det;
            y -= (-j21 * ex + j11 * ey) / det;
        }
        (x, y)
    }

    /// Removes the distortion from a pixel: returns the pixel the same ray would hit in the
    /// distortion-free camera with the same K.
    pub fn undistort_point(&self, p: &Point2<f64>) -> Point2<f64> {
        let (x, y) =
            self.undistort_normalized((p.x - self.cx) / self.fx, (p.y - self.cy) / self.fy);
        Point2::new(self.fx * x + self.cx, self.fy * y + self.cy)
    }

    pub fn undistort_points(&self, pts: &[Point2<f64>]) -> Vec<Point2<f64>> {
        pts.iter().map(|p| self.undistort_point(p)).collect()
    }
}

/// Bilinear sample at (x, y); None outside the image.
#[inline]
pub(crate) fn bilinear(img: &Gray8, x: f64, y: f64) -> Option<f64> {
    if !(x >= 0.0 && y >= 0.0) || x > (img.width - 1) as f64 || y > (img.height - 1) as f64 {
        return None;
    }
    let x0 = (x.floor() as usize).min(img.width.saturating_sub(2));
    let y0 = (y.floor() as usize).min(img.height.saturating_sub(2));
    let x1 = (x0 + 1).min(img.width - 1);
    let y1 = (y0 + 1).min(img.height - 1);
    let (ax, ay) = (x - x0 as f64, y - y0 as f64);
    let g = |xx: usize, yy: usize| img.data[yy * img.width + xx] as f64;
    let top = g(x0, y0) * (1.0 - ax) + g(x1, y0) * ax;
    let bot = g(x0, y1) * (1.0 - ax) + g(x1, y1) * ax;
    Some(top * (1.0 - ay) + bot * ay)
}

/// Undistorts an image: output pixel p shows what the distortion-free camera with the same K
/// would see (bilinear sampling, 0 where the ray leaves the source image). The registration
/// prior (`prior_homography`) is defined on such undistorted pixels.
pub fn undistort_gray(img: &Gray8, cam: &Camera) -> Gray8 {
    let mut out = Gray8::new(img.width, img.height);
    if img.is_empty() {
        return out;
    }
    for v in 0..img.height {
        let y = (v as f64 - cam.cy) / cam.fy;
        for u in 0..img.width {
            let x = (u as f64 - cam.cx) / cam.fx;
            let (xd, yd) = cam.distort_normalized(x, y);
            let (su, sv) = (cam.fx * xd + cam.cx, cam.fy * yd + cam.cy);
            if let Some(s) = bilinear(img, su, sv) {
                out.data[v * img.width + u] = (s + 0.5).clamp(0.0, 255.0) as u8;
            }
        }
    }
    out
}

/// [`undistort_gray`] for a plane of values (°C, counts): the same sampling, kept in f32, NaN
/// where the ray leaves the source image, so temperatures stay aligned with the undistorted
/// gray frame the prior maps.
pub fn undistort_values(img: &Plane<f32>, cam: &Camera) -> Plane<f32> {
    let mut out = Plane::from_vec(img.width, img.height, vec![f32::NAN; img.data.len()]);
    if img.is_empty() {
        return out;
    }
    let (w, h) = (img.width, img.height);
    for v in 0..h {
        let y = (v as f64 - cam.cy) / cam.fy;
        for u in 0..w {
            let x = (u as f64 - cam.cx) / cam.fx;
            let (xd, yd) = cam.distort_normalized(x, y);
            let (su, sv) = (cam.fx * xd + cam.cx, cam.fy * yd + cam.cy);
            if !(su >= 0.0 && sv >= 0.0) || su > (w - 1) as f64 || sv > (h - 1) as f64 {
                continue;
            }
            let x0 = (su.floor() as usize).min(w.saturating_sub(2));
            let y0 = (sv.floor() as usize).min(h.saturating_sub(2));
            let (x1, y1) = ((x0 + 1).min(w - 1), (y0 + 1).min(h - 1));
            let (ax, ay) = (su - x0 as f64, sv - y0 as f64);
            let g = |xx: usize, yy: usize| img.data[yy * w + xx] as f64;
            let top = g(x0, y0) * (1.0 - ax) + g(x1, y0) * ax;
            let bot = g(x0, y1) * (1.0 - ax) + g(x1, y1) * ax;
            out.data[v * w + u] = (top * (1.0 - ay) + bot * ay) as f32;
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cam() -> Camera {
        Camera {
            fx: 800.0,
            fy: 790.0,
            cx: 320.0,
            cy: 240.0,
            k1: -0.28,
            k2: 0.09,
            k3: -0.01,
            p1: 1e-3,
            p2: -5e-4,
        }
    }

    #[test]
    fn undistort_inverts_distort() {
        let c = cam();
        for &(u, v) in &[(0.0, 0.0), (639.0, 479.0), (320.0, 240.0), (100.0, 400.0)] {
            let p = Point2::new(u, v);
            let q = c.undistort_point(&p);
            let (x, y) = ((q.x - c.cx) / c.fx, (q.y - c.cy) / c.fy);
            let (xd, yd) = c.distort_normalized(x, y);
            let back = Point2::new(c.fx * xd + c.cx, c.fy * yd + c.cy);
            assert!((back - p).norm() < 1e-9, "{p} -> {q} -> {back}");
        }
    }

    #[test]
    fn projection_matches_formula_1_without_distortion() {
        let c = Camera::pinhole(500.0, 510.0, 300.0, 200.0);
        let p = c.project_camera(&Point3::new(0.2, -0.1, 2.0)).unwrap();
        assert!((p.x - (500.0 * 0.1 + 300.0)).abs() < 1e-12);
        assert!((p.y - (510.0 * -0.05 + 200.0)).abs() < 1e-12);
        assert!(c.project_camera(&Point3::new(0.0, 0.0, -1.0)).is_none());
    }

    #[test]
    fn undistort_gray_moves_content_like_the_point_map() {
        // A single bright pixel in a distorted image must land where undistort_point sends it.
        let c = cam();
        let mut img = Gray8::new(640, 480);
        let (px, py) = (80usize, 60usize);
        for dy in 0..3 {
            for dx in 0..3 {
                img.set(px + dx, py + dy, 255);
            }
        }
        let out = undistort_gray(&img, &c);
        let (mut sx, mut sy, mut sw) = (0.0, 0.0, 0.0);
        for y in 0..out.height {
            for x in 0..out.width {
                let w = out.get(x, y) as f64;
                sx += w * x as f64;
                sy += w * y as f64;
                sw += w;
            }
        }
        assert!(sw > 0.0);
        let expect = c.undistort_point(&Point2::new(px as f64 + 1.0, py as f64 + 1.0));
        let got = Point2::new(sx / sw, sy / sw);
        assert!((got - expect).norm() < 1.0, "got {got}, expected {expect}");
    }

    #[test]
    fn pose_compose_and_rodrigues_roundtrip() {
        let a = Pose {
            rvec: [0.1, -0.2, 0.3],
            tvec: [1.0, 2.0, 3.0],
        };
        let b = Pose::from_rt(&a.rotation(), &a.translation());
        for i in 0..3 {
            assert!((a.rvec[i] - b.rvec[i]).abs() < 1e-12);
        }
        let x = Point3::new(0.3, 0.4, 0.5);
        let c = a.compose(&b);
        let lhs = c.apply(&x);
        let rhs = a.apply(&b.apply(&x));
        assert!((lhs - rhs).norm() < 1e-12);
    }
}
