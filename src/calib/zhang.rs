//! Closed-form initial guess for a planar target (Zhang 2000): a homography per view
//! (`crate::geometry::dlt`, Hartley-normalised), the
//! intrinsics from the image of the absolute conic B = K⁻ᵀK⁻¹, then each view's pose.
//! Distortion starts at zero; LM (calibrate.rs) estimates it.

use super::camera::{Camera, Pose};
use nalgebra::{DMatrix, Matrix3, Point2};

/// Smallest singular value over largest of the centred 2-D point cloud: 0 for collinear points.
pub fn spread_ratio(pts: &[Point2<f64>]) -> f64 {
    let n = pts.len() as f64;
    if pts.is_empty() {
        return 0.0;
    }
    let (mx, my) = pts
        .iter()
        .fold((0.0, 0.0), |a, p| (a.0 + p.x / n, a.1 + p.y / n));
    let (mut sxx, mut sxy, mut syy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p.x - mx, p.y - my);
        sxx += dx * dx;
        sxy += dx * dy;
        syy += dy * dy;
    }
    let tr = sxx + syy;
    let det = sxx * syy - sxy * sxy;
    let disc = (tr * tr / 4.0 - det).max(0.0).sqrt();
    let (l1, l2) = (tr / 2.0 + disc, tr / 2.0 - disc);
    if l1 <= 0.0 {
        0.0
    } else {
        (l2.max(0.0) / l1).sqrt()
    }
}

/// Right singular vector of the smallest singular value (via the eigen-decomposition of AᵀA,
/// which is well conditioned after normalisation and cheaper than a full SVD of A).
fn null_vector(a: &DMatrix<f64>) -> Option<nalgebra::DVector<f64>> {
    let ata = a.tr_mul(a);
    if !ata.iter().all(|v| v.is_finite()) {
        return None;
    }
    let eig = ata.symmetric_eigen();
    let (imin, _) = eig
        .eigenvalues
        .iter()
        .enumerate()
        .min_by(|x, y| x.1.total_cmp(y.1))?;
    Some(eig.eigenvectors.column(imin).into_owned())
}

fn v_ij(h: &Matrix3<f64>, i: usize, j: usize) -> [f64; 6] {
    let (hi, hj) = (h.column(i), h.column(j));
    [
        hi[0] * hj[0],
        hi[0] * hj[1] + hi[1] * hj[0],
        hi[1] * hj[1],
        hi[2] * hj[0] + hi[0] * hj[2],
        hi[2] * hj[1] + hi[1] * hj[2],
        hi[2] * hj[2],
    ]
}

/// Zhang's closed form with zero skew imposed (B12 = 0), so two views suffice. Falls back to
/// the principal point at the image centre (OpenCV's initIntrinsicParams2D choice) when the
/// closed form is not a valid camera, which happens with few or near-parallel views.
pub fn intrinsics_from_homographies(
    hs: &[Matrix3<f64>],
    image_size: (usize, usize),
) -> Option<Camera> {
    if let Some(c) = zhang_b(hs) {
        let (w, h) = (image_size.0 as f64, image_size.1 as f64);
        let plausible = c.cx > -0.5 * w && c.cx < 1.5 * w && c.cy > -0.5 * h && c.cy < 1.5 * h;
        if plausible {
            return Some(c);
        }
    }
    centred_focal(hs, image_size)
}

fn zhang_b(hs: &[Matrix3<f64>]) -> Option<Camera> {
    if hs.len() < 2 {
        return None;
    }
    // Unknowns b = (B11, B22, B13, B23, B33): B12 dropped (zero skew).
    let keep = [0usize, 2, 3, 4, 5];
    let mut v = DMatrix::zeros(2 * hs.len(), 5);
    for (k, h) in hs.iter().enumerate() {
        // Row-scale each H so the equations carry comparable weight.
        let h = h / h.norm();
        let v12 = v_ij(&h, 0, 1);
        let v11 = v_ij(&h, 0, 0);
        let v22 = v_ij(&h, 1, 1);
        for (c, &j) in keep.iter().enumerate() {
            v[(2 * k, c)] = v12[j];
            v[(2 * k + 1, c)] = v11[j] - v22[j];
        }
    }
    let b = null_vector(&v)?;
    let mut b = [b[0], b[1], b[2], b[3], b[4]];
    if b[0] < 0.0 {
        b.iter_mut().for_each(|x| *x = -*x);
    }
    let [b11, b22, b13, b23, b33] = b;
    if b11 <= 0.0 || b22 <= 0.0 {
        return None;
    }
    let v0 = -b23 / b22;
    let lambda = b33 - (b13 * b13 + v0 * (-b11 * b23)) / b11;
    if lambda / b11 <= 0.0 {
        return None;
    }
    let alpha = (lambda / b11).sqrt();
    let beta = (lambda / b22).sqrt();
    let u0 = -b13 * alpha * alpha / lambda;
    let c = Camera::pinhole(alpha, beta, u0, v0);
    (c.is_finite() && alpha > 0.0 && beta > 0.0).then_some(c)
}

/// Focal lengths with the principal point fixed at the image centre: with H' = T⁻¹H (T moving
/// the centre to the origin), B = diag(1/fx², 1/fy², 1) and each view gives two linear
/// equations in (1/fx², 1/fy²).
fn centred_focal(hs: &[Matrix3<f64>], image_size: (usize, usize)) -> Option<Camera> {
    let cx = (image_size.0 as f64 - 1.0) / 2.0;
    let cy = (image_size.1 as f64 - 1.0) / 2.0;
    let tinv = Matrix3::new(1.0, 0.0, -cx, 0.0, 1.0, -cy, 0.0, 0.0, 1.0);
    let mut a = DMatrix::zeros(2 * hs.len(), 2);
    let mut rhs = nalgebra::DVector::zeros(2 * hs.len());
    for (k, h) in hs.iter().enumerate() {
        let h = tinv * h;
        let h = h / h.norm();
        let (h1, h2) = (h.column(0), h.column(1));
        a[(2 * k, 0)] = h1[0] * h2[0];
        a[(2 * k, 1)] = h1[1] * h2[1];
        rhs[2 * k] = -h1[2] * h2[2];
        a[(2 * k + 1, 0)] = h1[0] * h1[0] - h2[0] * h2[0];
        a[(2 * k + 1, 1)] = h1[1] * h1[1] - h2[1] * h2[1];
        rhs[2 * k + 1] = -(h1[2] * h1[2] - h2[2] * h2[2]);
    }
    let sol = a.clone().svd(true, true).solve(&rhs, 1e-14).ok()?;
    let (ix, iy) = (sol[0], sol[1]);
    let (fx, fy) = if ix > 0.0 && iy > 0.0 {
        (1.0 / ix.sqrt(), 1.0 / iy.sqrt())
    } else {
        // One equation set is degenerate (fronto-parallel views): assume square pixels.
        let i = if ix > 0.0 {
            ix
        } else if iy > 0.0 {
            iy
        } else {
            return None;
        };
        (1.0 / i.sqrt(), 1.0 / i.sqrt())
    };
    let c = Camera::pinhole(fx, fy, cx, cy);
    c.is_finite().then_some(c)
}

/// The pose of the target plane (Z = 0) from its homography and K.
pub fn pose_from_homography(h: &Matrix3<f64>, k: &Matrix3<f64>) -> Option<Pose> {
    let kinv = k.try_inverse()?;
    let m = kinv * h;
    let (c1, c2, c3) = (m.column(0), m.column(1), m.column(2));
    let s = 2.0 / (c1.norm() + c2.norm());
    if !s.is_finite() {
        return None;
    }
    // The target must be in front of the camera.
    let s = if c3[2] < 0.0 { -s } else { s };
    let r1 = c1 * s;
    let r2 = c2 * s;
    let r3 = r1.cross(&r2);
    let t = c3 * s;
    let q = Matrix3::from_columns(&[r1, r2, r3]);
    // Nearest rotation in the Frobenius sense.
    let svd = q.svd(true, true);
    let (u, vt) = (svd.u?, svd.v_t?);
    let mut r = u * vt;
    if r.determinant() < 0.0 {
        let mut u2 = u;
        u2.column_mut(2).neg_mut();
        r = u2 * vt;
    }
    let p = Pose::from_rt(&r, &t);
    p.rvec
        .iter()
        .chain(&p.tvec)
        .all(|v| v.is_finite())
        .then_some(p)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Point3;

    #[test]
    fn zhang_recovers_a_pinhole_camera() {
        let cam = Camera::pinhole(700.0, 690.0, 330.0, 250.0);
        let poses = [
            Pose {
                rvec: [0.3, 0.1, 0.0],
                tvec: [-0.1, -0.1, 1.0],
            },
            Pose {
                rvec: [-0.2, 0.4, 0.1],
                tvec: [-0.1, -0.05, 1.2],
            },
            Pose {
                rvec: [0.1, -0.3, -0.2],
                tvec: [-0.05, -0.1, 0.9],
            },
        ];
        let obj: Vec<_> = (0..54)
            .map(|i| Point3::new((i % 9) as f64 * 0.03, (i / 9) as f64 * 0.03, 0.0))
            .collect();
        let src: Vec<_> = obj.iter().map(|p| Point2::new(p.x, p.y)).collect();
        let hs: Vec<_> = poses
            .iter()
            .map(|p| {
                let dst: Vec<_> = obj.iter().map(|x| cam.project(p, x).unwrap()).collect();
                crate::geometry::dlt(&src, &dst).unwrap().matrix()
            })
            .collect();
        let c = intrinsics_from_homographies(&hs, (640, 480)).unwrap();
        assert!(
            (c.fx - 700.0).abs() < 1e-3 && (c.fy - 690.0).abs() < 1e-3,
            "{c:?}"
        );
        assert!(
            (c.cx - 330.0).abs() < 1e-3 && (c.cy - 250.0).abs() < 1e-3,
            "{c:?}"
        );
        let p = pose_from_homography(&hs[1], &c.k()).unwrap();
        for i in 0..3 {
            assert!((p.rvec[i] - poses[1].rvec[i]).abs() < 1e-6);
            assert!((p.tvec[i] - poses[1].tvec[i]).abs() < 1e-6);
        }
    }
}
