//! The calibration prior for registration (METHOD, "Use" of Block 1): the homography that a
//! calibrated rig induces between the thermal and the RGB image for a scene plane at a known
//! distance, e.g. a blade a measured distance from the UAV.

use super::calibrate::Rig;
use super::camera::{undistort_gray, undistort_values, Camera};
use crate::geometry::Homography;
use crate::image::{Gray8, Plane};
use nalgebra::Vector3;

/// H(d) mapping *undistorted* thermal pixels to *undistorted* RGB pixels for the plane
/// n·X = d in the thermal camera's frame, n = (0, 0, 1) (a plane facing the thermal camera at
/// depth d, in the rig's target units, normally metres). Normalised so h33 = 1.
///
/// With X_rgb = R' X_th + t' (`Rig::thermal_to_rgb`) and nᵀX_th / d = 1 on the plane,
/// X_rgb = (R' + t' nᵀ / d) X_th, hence H = K_rgb (R' + t' nᵀ/d) K_th⁻¹. METHOD writes
/// R − t nᵀ/d: that is the same map in Hartley–Zisserman's convention where the plane is
/// nᵀX + d = 0; with a plane in front of the camera at positive distance the sign is "+" here
/// (checked in the tests by projecting points of the plane through both cameras).
///
/// The thermal frame must be undistorted first (`undistort_thermal`), and the map lands in the
/// undistorted RGB image; for lenses with small distortion the RGB side can be used as is.
/// Callers must pass d > 0: a zero or non-finite d yields a non-finite matrix
/// (`prior_homography_checked` turns that into an error).
pub fn prior_homography(rig: &Rig, distance_m: f64) -> Homography {
    let (r, t) = rig.thermal_to_rgb();
    let n = Vector3::new(0.0, 0.0, 1.0);
    let k_rgb = rig.rgb.camera.k();
    let k_th_inv = inverse_k(&rig.thermal.camera);
    let h = k_rgb * (r + t * n.transpose() / distance_m) * k_th_inv;
    let s = h[(2, 2)];
    Homography::from_matrix(if s.abs() > 1e-300 { h / s } else { h })
}

/// [`prior_homography`] with the distance checked: Err for d ≤ 0 or non-finite.
pub fn prior_homography_checked(rig: &Rig, distance_m: f64) -> crate::Result<Homography> {
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(crate::Error::bad_option(
            "distance",
            format!("`distance` must be a positive number of metres, got {distance_m}"),
        ));
    }
    let h = prior_homography(rig, distance_m);
    if h.matrix().iter().all(|v| v.is_finite()) {
        Ok(h)
    } else {
        Err(crate::Error::Processing(
            "calibration prior is not finite".into(),
        ))
    }
}

fn inverse_k(c: &Camera) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(
        1.0 / c.fx,
        0.0,
        -c.cx / c.fx,
        0.0,
        1.0 / c.fy,
        -c.cy / c.fy,
        0.0,
        0.0,
        1.0,
    )
}

/// Undistorts a thermal frame with the rig's thermal camera, the input `prior_homography` expects.
pub fn undistort_thermal(rig: &Rig, thermal: &Gray8) -> Gray8 {
    undistort_gray(thermal, &rig.thermal.camera)
}

/// Undistorts the thermal frame's values (°C, counts) like [`undistort_thermal`].
pub fn undistort_thermal_values(rig: &Rig, values: &Plane<f32>) -> Plane<f32> {
    undistort_values(values, &rig.thermal.camera)
}

/// Undistorts an RGB (gray) frame with the rig's RGB camera.
pub fn undistort_rgb(rig: &Rig, rgb: &Gray8) -> Gray8 {
    undistort_gray(rgb, &rig.rgb.camera)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calib::calibrate::CameraCalibration;
    use crate::calib::camera::Pose;
    use nalgebra::{Point2, Point3};

    fn rig(distorted: bool) -> (Rig, Camera, Camera, Pose) {
        let mut rgb = Camera::pinhole(1500.0, 1490.0, 960.0, 540.0);
        let mut th = Camera::pinhole(800.0, 805.0, 320.0, 256.0);
        if distorted {
            rgb.k1 = -0.12;
            th.k1 = -0.25;
            th.k2 = 0.08;
            th.p1 = 5e-4;
        }
        // X_thermal = R X_rgb + T: thermal 6 cm to the right of the RGB camera, slightly turned.
        let rel = Pose {
            rvec: [0.01, -0.02, 0.005],
            tvec: [-0.06, 0.01, 0.003],
        };
        let r = Rig::from_parts(
            CameraCalibration::from_camera("rgb", rgb, (1920, 1080)),
            CameraCalibration::from_camera("thermal", th, (640, 512)),
            &rel.rotation(),
            &rel.translation(),
        );
        (r, rgb, th, rel)
    }

    /// Points of the plane Z = d in the thermal frame, projected by both cameras, must be
    /// related by H(d), on undistorted pixels.
    #[test]
    fn prior_maps_plane_points_between_the_cameras() {
        for distorted in [false, true] {
            let (rig, rgb, th, rel) = rig(distorted);
            let (r_tr, t_tr) = rig.thermal_to_rgb();
            for d in [2.0, 10.0, 40.0] {
                let h = prior_homography(&rig, d);
                assert!((h[(2, 2)] - 1.0).abs() < 1e-12);
                let mut worst: f64 = 0.0;
                for &(x, y) in &[(-0.5, -0.4), (0.3, 0.2), (0.0, 0.0), (0.6, -0.3)] {
                    let xt = Point3::new(x * d, y * d, d);
                    let xr = Point3::from(r_tr * xt.coords + t_tr);
                    // Consistency of the two conventions.
                    let back = rel.apply(&xr);
                    assert!((back - xt).norm() < 1e-9);
                    let pt = th.undistort_point(&th.project_camera(&xt).unwrap());
                    let pr = rgb.undistort_point(&rgb.project_camera(&xr).unwrap());
                    let q = h.matrix() * nalgebra::Vector3::new(pt.x, pt.y, 1.0);
                    let q = Point2::new(q.x / q.z, q.y / q.z);
                    worst = worst.max((q - pr).norm());
                }
                assert!(worst < 1e-6, "d {d}: H(d) misses by {worst} px");
            }
        }
    }

    #[test]
    fn prior_rejects_bad_distances_and_tends_to_infinite_homography() {
        let (rig, ..) = rig(false);
        assert!(prior_homography_checked(&rig, 0.0).is_err());
        assert!(prior_homography_checked(&rig, -3.0).is_err());
        assert!(prior_homography_checked(&rig, f64::NAN).is_err());
        // Far away the translation stops mattering: H → K_rgb R' K_th⁻¹.
        let far = prior_homography_checked(&rig, 1e9).unwrap();
        let (r, _) = rig.thermal_to_rgb();
        let inf = rig.rgb.camera.k() * r * rig.thermal.camera.k().try_inverse().unwrap();
        let inf = inf / inf[(2, 2)];
        assert!((far.matrix() - inf).norm() < 1e-6);
    }
}
