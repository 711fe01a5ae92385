//! The calibration prior for registration (METHOD, "Use" of Block 1): the homography that a
//! calibrated rig induces between the thermal and the RGB image for a scene plane at a known
//! distance, e.g. a blade a measured distance from the UAV.

use super::calibrate::Rig;
use super::camera::{undistort_gray, Camera};
use crate::geometry::Homography;
use crate::image::Gray8;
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
    if s.abs() > 1e-300 {
        h / s
    } else {
        h
    }
}

/// [`prior_homography`] with the distance checked: Err for d ≤ 0 or non-finite.
pub fn prior_homography_checked(rig: &Rig, distance_m: f64) -> crate::Result<Homography> {
    if !(distance_m.is_finite() && distance_m > 0.0) {
        return Err(crate::Error::InvalidInput(format!("--distance must be a positive number of metres, got {distance_m}")));
    }
    let h = prior_homography(rig, distance_m);
    if h.iter().all(|v| v.is_finite()) {
        Ok(h)
    } else {
        Err(crate::Error::Processing("calibration prior is not finite".into()))
    }
}

fn inverse_k(c: &Camera) -> nalgebra::Matrix3<f64> {
    nalgebra::Matrix3::new(1.0 / c.fx, 0.0, -c.cx / c.fx, 0.0, 1.0 / c.fy, -c.cy / c.fy, 0.0, 0.0, 1.0)
}

/// Undistorts a thermal frame with the rig's thermal camera, the input `prior_homography` expects.
pub fn undistort_thermal(rig: &Rig, thermal: &Gray8) -> Gray8 {
    undistort_gray(thermal, &rig.thermal.camera)
}

/// Undistorts an RGB (gray) frame with the rig's RGB camera.
pub fn undistort_rgb(rig: &Rig, rgb: &Gray8) -> Gray8 {
    undistort_gray(rgb, &rig.rgb.camera)
}
