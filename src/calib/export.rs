//! Writers for camera.json / rig.json (serde) and OpenCV FileStorage YAML.

use super::calibrate::{CameraCalibration, Rig};
use crate::{Error, Result};
use serde::Serialize;
use std::fmt::Write;
use std::path::Path;

pub fn write_json<T: Serialize>(value: &T, path: &Path) -> Result<()> {
    let text = serde_json::to_string_pretty(value).map_err(|e| Error::Processing(e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
}

pub fn read_rig(path: &Path) -> Result<Rig> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::InvalidInput(format!("{}: not a rig.json: {e}", path.display())))
}

pub fn read_camera(path: &Path) -> Result<CameraCalibration> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text)
        .map_err(|e| Error::InvalidInput(format!("{}: not a camera.json: {e}", path.display())))
}

fn matrix(out: &mut String, name: &str, rows: usize, cols: usize, data: &[f64]) {
    let _ = writeln!(
        out,
        "{name}: !!opencv-matrix\n   rows: {rows}\n   cols: {cols}\n   dt: d"
    );
    let vals: Vec<String> = data.iter().map(|v| format!("{v:.17e}")).collect();
    let _ = writeln!(out, "   data: [ {} ]", vals.join(", "));
}

fn camera_block(out: &mut String, suffix: &str, c: &CameraCalibration) {
    let cam = &c.camera;
    let k = [cam.fx, 0.0, cam.cx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 1.0];
    matrix(out, &format!("camera_matrix{suffix}"), 3, 3, &k);
    matrix(
        out,
        &format!("distortion_coefficients{suffix}"),
        1,
        5,
        &cam.dist_opencv(),
    );
}

/// `%YAML:1.0` FileStorage text as OpenCV's calibration sample writes it (readable with
/// cv::FileStorage): image_width, image_height, camera_matrix, distortion_coefficients (k1 k2 p1 p2 k3),
/// avg_reprojection_error.
pub fn camera_yaml(c: &CameraCalibration) -> String {
    let mut s = String::from("%YAML:1.0\n---\n");
    let _ = writeln!(
        s,
        "image_width: {}\nimage_height: {}",
        c.image_size[0], c.image_size[1]
    );
    camera_block(&mut s, "", c);
    let _ = writeln!(s, "avg_reprojection_error: {:.17e}", c.rms_px);
    s
}

/// Rig YAML: camera_matrix_1/distortion_coefficients_1 (RGB), _2 (thermal), R and T with
/// X_thermal = R X_rgb + T (stereoCalibrate's convention), rms.
pub fn rig_yaml(r: &Rig) -> String {
    let mut s = String::from("%YAML:1.0\n---\n");
    let _ = writeln!(
        s,
        "image_width_1: {}\nimage_height_1: {}",
        r.rgb.image_size[0], r.rgb.image_size[1]
    );
    let _ = writeln!(
        s,
        "image_width_2: {}\nimage_height_2: {}",
        r.thermal.image_size[0], r.thermal.image_size[1]
    );
    camera_block(&mut s, "_1", &r.rgb);
    camera_block(&mut s, "_2", &r.thermal);
    let rm: Vec<f64> = r.r.iter().flatten().copied().collect();
    matrix(&mut s, "R", 3, 3, &rm);
    matrix(&mut s, "T", 3, 1, &r.t);
    let _ = writeln!(s, "avg_reprojection_error: {:.17e}", r.rms_px);
    s
}

pub fn write_text(text: &str, path: &Path) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
