//! Target observations as JSON (schema "irfuse.observations/1", documented in
//! docs/CALIBRATION.md):
//!
//! ```json
//! { "cameras": [ {"name": "rgb", "image_size": [1920, 1080]}, {"name": "thermal", "image_size": [640, 512]} ],
//!   "views": [ { "name": "view01",
//!                "object_points": [[0.0, 0.0, 0.0], [0.04, 0.0, 0.0], ...],
//!                "image_points": [ [[u, v], ...], null ] } ] }
//! ```
//! `image_points` holds one entry per camera, in the order of `cameras`: the pixel position of
//! each target point (same order, same count), or null when that camera did not see the target.

use super::calibrate::{RigView, Skipped, View};
use crate::{Error, Result};
use nalgebra::{Point2, Point3};
use serde::{Deserialize, Serialize};
use std::path::Path;

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CameraInfo {
    pub name: String,
    /// [width, height]
    pub image_size: [usize; 2],
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct ObservedView {
    pub name: String,
    pub object_points: Vec<[f64; 3]>,
    pub image_points: Vec<Option<Vec<[f64; 2]>>>,
}

#[derive(Clone, Debug, Serialize, Deserialize, PartialEq, Default)]
pub struct Observations {
    pub cameras: Vec<CameraInfo>,
    pub views: Vec<ObservedView>,
}

impl Observations {
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let obs: Observations = serde_json::from_str(&text).map_err(|e| {
            Error::InvalidInput(format!("{}: not an observations file: {e}", path.display()))
        })?;
        obs.validate().map_err(|e| match e {
            Error::InvalidInput(m) => Error::InvalidInput(format!("{}: {m}", path.display())),
            other => other,
        })?;
        Ok(obs)
    }

    pub fn save(&self, path: &Path) -> Result<()> {
        let text =
            serde_json::to_string_pretty(self).map_err(|e| Error::Processing(e.to_string()))?;
        std::fs::write(path, text).map_err(|e| Error::io(path, e))
    }

    /// Structural checks (the numeric ones happen in calibration).
    pub fn validate(&self) -> Result<()> {
        if self.cameras.is_empty() {
            return Err(Error::InvalidInput("no cameras listed".into()));
        }
        for v in &self.views {
            if v.image_points.len() != self.cameras.len() {
                return Err(Error::InvalidInput(format!(
                    "view {:?} has image points for {} camera(s), expected {}",
                    v.name,
                    v.image_points.len(),
                    self.cameras.len()
                )));
            }
            for pts in v.image_points.iter().flatten() {
                if pts.len() != v.object_points.len() {
                    return Err(Error::InvalidInput(format!(
                        "view {:?}: {} target points but {} image points",
                        v.name,
                        v.object_points.len(),
                        pts.len()
                    )));
                }
            }
        }
        Ok(())
    }

    pub fn image_size(&self, cam: usize) -> (usize, usize) {
        let s = self.cameras[cam].image_size;
        (s[0], s[1])
    }

    /// The views camera `cam` saw, and those it did not.
    pub fn mono_views(&self, cam: usize) -> (Vec<View>, Vec<Skipped>) {
        let (mut used, mut skipped) = (Vec::new(), Vec::new());
        for v in &self.views {
            match v.image_points.get(cam).and_then(|p| p.as_ref()) {
                Some(pts) => used.push(View {
                    name: v.name.clone(),
                    object_points: to3(&v.object_points),
                    image_points: to2(pts),
                }),
                None => skipped.push(Skipped {
                    name: v.name.clone(),
                    reason: format!("target not found in {}", self.cameras[cam].name),
                }),
            }
        }
        (used, skipped)
    }

    /// The views both cameras saw (camera `a` becomes the rig's RGB camera, `b` the thermal one).
    pub fn rig_views(&self, a: usize, b: usize) -> (Vec<RigView>, Vec<Skipped>) {
        let (mut used, mut skipped) = (Vec::new(), Vec::new());
        for v in &self.views {
            let pa = v.image_points.get(a).and_then(|p| p.as_ref());
            let pb = v.image_points.get(b).and_then(|p| p.as_ref());
            match (pa, pb) {
                (Some(pa), Some(pb)) => used.push(RigView {
                    name: v.name.clone(),
                    object_points: to3(&v.object_points),
                    image_points: [to2(pa), to2(pb)],
                }),
                _ => {
                    let missing: Vec<_> = [(a, pa.is_none()), (b, pb.is_none())]
                        .iter()
                        .filter(|x| x.1)
                        .map(|x| {
                            self.cameras
                                .get(x.0)
                                .map_or("?", |c| c.name.as_str())
                                .to_string()
                        })
                        .collect();
                    skipped.push(Skipped {
                        name: v.name.clone(),
                        reason: format!("target not found in {}", missing.join(" and ")),
                    });
                }
            }
        }
        (used, skipped)
    }
}

fn to3(p: &[[f64; 3]]) -> Vec<Point3<f64>> {
    p.iter().map(|q| Point3::new(q[0], q[1], q[2])).collect()
}

fn to2(p: &[[f64; 2]]) -> Vec<Point2<f64>> {
    p.iter().map(|q| Point2::new(q[0], q[1])).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn obs() -> Observations {
        let obj = vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]];
        let pts = Some(vec![[1.0, 2.0], [3.0, 4.0], [5.0, 7.0]]);
        Observations {
            cameras: vec![
                CameraInfo {
                    name: "rgb".into(),
                    image_size: [640, 480],
                },
                CameraInfo {
                    name: "thermal".into(),
                    image_size: [320, 256],
                },
            ],
            views: vec![
                ObservedView {
                    name: "a".into(),
                    object_points: obj.clone(),
                    image_points: vec![pts.clone(), pts.clone()],
                },
                ObservedView {
                    name: "b".into(),
                    object_points: obj.clone(),
                    image_points: vec![pts.clone(), None],
                },
                ObservedView {
                    name: "c".into(),
                    object_points: obj,
                    image_points: vec![None, None],
                },
            ],
        }
    }

    #[test]
    fn rig_and_mono_views_list_what_was_skipped() {
        let o = obs();
        o.validate().unwrap();
        let (used, skipped) = o.rig_views(0, 1);
        assert_eq!(used.len(), 1);
        assert_eq!(
            skipped[0],
            Skipped {
                name: "b".into(),
                reason: "target not found in thermal".into()
            }
        );
        assert_eq!(skipped[1].reason, "target not found in rgb and thermal");
        let (used, skipped) = o.mono_views(0);
        assert_eq!((used.len(), skipped.len()), (2, 1));
        assert_eq!(o.image_size(1), (320, 256));
    }

    #[test]
    fn structural_errors_are_invalid_input() {
        let mut o = obs();
        o.views[0].image_points.pop();
        assert!(matches!(o.validate(), Err(Error::InvalidInput(m)) if m.contains("expected 2")));
        let mut o = obs();
        o.views[1].image_points[0].as_mut().unwrap().pop();
        assert!(
            matches!(o.validate(), Err(Error::InvalidInput(m)) if m.contains("3 target points but 2"))
        );
        let o = Observations::default();
        assert!(matches!(o.validate(), Err(Error::InvalidInput(_))));
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("o.json");
        obs().save(&p).unwrap();
        assert_eq!(Observations::load(&p).unwrap(), obs());
        std::fs::write(&p, "{\"cameras\": [], \"views\": [{\"name\": 1}]}").unwrap();
        assert!(
            matches!(Observations::load(&p), Err(Error::InvalidInput(m)) if m.contains("o.json"))
        );
        assert!(matches!(
            Observations::load(&dir.path().join("none.json")),
            Err(Error::Io { .. })
        ));
    }
}
