//! The LM model of formulas 2–6: parameter layout, residuals and Jacobian, initial guess, the
//! solver run and the per-camera report.
use super::result::*;
use crate::calib::camera::{Camera, Pose};
use crate::calib::zhang;
use crate::geometry::lm::{self as solver, LmReport, Problem, Termination};
use crate::{Error, Result};
use nalgebra::{DMatrix, Point2, Point3};

// Input checks: bad input is an Error::InvalidInput that names the view, never a panic.

pub(super) fn check_view(name: &str, obj: &[Point3<f64>], img: &[Point2<f64>]) -> Result<()> {
    let bad = |why: String| Err(Error::InvalidInput(format!("view {name:?}: {why}")));
    if obj.len() != img.len() {
        return bad(format!(
            "{} target points but {} image points",
            obj.len(),
            img.len()
        ));
    }
    if obj.len() < 6 {
        return bad(format!(
            "{} points; at least 6 are needed per view",
            obj.len()
        ));
    }
    if !obj.iter().all(|p| p.coords.iter().all(|v| v.is_finite())) {
        return bad("non-finite target point".into());
    }
    if !img.iter().all(|p| p.coords.iter().all(|v| v.is_finite())) {
        return bad("non-finite image point".into());
    }
    let scale = obj
        .iter()
        .map(|p| p.coords.amax())
        .fold(0.0, f64::max)
        .max(1e-300);
    if obj.iter().any(|p| p.z.abs() > 1e-9 * scale) {
        return bad("target points must lie on the plane Z = 0".into());
    }
    let o2: Vec<_> = obj.iter().map(|p| Point2::new(p.x, p.y)).collect();
    if zhang::spread_ratio(&o2) < 1e-3 {
        return bad("target points are collinear".into());
    }
    if zhang::spread_ratio(img) < 1e-3 {
        return bad("image points are collinear".into());
    }
    Ok(())
}

pub(super) fn check_size(size: (usize, usize)) -> Result<()> {
    if size.0 == 0 || size.1 == 0 {
        return Err(Error::InvalidInput(format!(
            "image size {}x{} is empty",
            size.0, size.1
        )));
    }
    Ok(())
}

// ---------------------------------------------------------------------------------------------
// The LM problem.

pub(super) const NCP: usize = 9;

pub(super) struct Model<'a> {
    pub(super) ncam: usize,
    pub(super) obj: Vec<&'a [Point3<f64>]>,
    /// img[v][c]
    pub(super) img: Vec<Vec<&'a [Point2<f64>]>>,
    pub(super) full0: Vec<f64>,
    pub(super) free: Vec<usize>,
    pub(super) same_focal: bool,
    /// Residual offset of block (v, c).
    pub(super) offsets: Vec<Vec<usize>>,
    pub(super) nres: usize,
}

pub(super) enum Slot {
    Cam(usize),
    Rel(usize),
    View(usize),
}

impl<'a> Model<'a> {
    pub(super) fn new(
        obj: Vec<&'a [Point3<f64>]>,
        img: Vec<Vec<&'a [Point2<f64>]>>,
        full0: Vec<f64>,
        opts: &CalibOptions,
    ) -> Self {
        let ncam = img.first().map_or(1, |v| v.len());
        let mut free = Vec::new();
        for c in 0..ncam {
            for k in 0..NCP {
                let fixed = (k == 1 && opts.same_focal)
                    || (k == 8 && opts.fix_k3)
                    || ((k == 6 || k == 7) && opts.fix_tangential);
                if !fixed {
                    free.push(c * NCP + k);
                }
            }
        }
        free.extend(ncam * NCP..full0.len());
        let mut offsets = Vec::new();
        let mut nres = 0;
        for (v, o) in obj.iter().enumerate() {
            let mut row = Vec::new();
            for _ in 0..img[v].len() {
                row.push(nres);
                nres += 2 * o.len();
            }
            offsets.push(row);
        }
        Model {
            ncam,
            obj,
            img,
            full0,
            free,
            same_focal: opts.same_focal,
            offsets,
            nres,
        }
    }

    pub(super) fn rel_base(&self) -> usize {
        self.ncam * NCP
    }
    pub(super) fn view_base(&self) -> usize {
        self.ncam * NCP + 6 * (self.ncam - 1)
    }

    pub(super) fn slot(&self, full_index: usize) -> Slot {
        if full_index < self.rel_base() {
            Slot::Cam(full_index / NCP)
        } else if full_index < self.view_base() {
            Slot::Rel(1 + (full_index - self.rel_base()) / 6)
        } else {
            Slot::View((full_index - self.view_base()) / 6)
        }
    }

    pub(super) fn expand(&self, theta: &[f64]) -> Vec<f64> {
        let mut full = self.full0.clone();
        for (k, &i) in self.free.iter().enumerate() {
            full[i] = theta[k];
        }
        full
    }

    pub(super) fn camera(&self, full: &[f64], c: usize) -> Camera {
        let p = &full[c * NCP..(c + 1) * NCP];
        Camera {
            fx: p[0],
            fy: if self.same_focal { p[0] } else { p[1] },
            cx: p[2],
            cy: p[3],
            k1: p[4],
            k2: p[5],
            p1: p[6],
            p2: p[7],
            k3: p[8],
        }
    }

    pub(super) fn pose_at(full: &[f64], at: usize) -> Pose {
        Pose {
            rvec: [full[at], full[at + 1], full[at + 2]],
            tvec: [full[at + 3], full[at + 4], full[at + 5]],
        }
    }

    /// Pose of the target in camera c for view v.
    pub(super) fn view_pose(&self, full: &[f64], v: usize, c: usize) -> Pose {
        let p0 = Self::pose_at(full, self.view_base() + 6 * v);
        if c == 0 {
            p0
        } else {
            Self::pose_at(full, self.rel_base() + 6 * (c - 1)).compose(&p0)
        }
    }

    pub(super) fn block(&self, full: &[f64], v: usize, c: usize, out: &mut [f64]) {
        let cam = self.camera(full, c);
        let pose = self.view_pose(full, v, c);
        let (r, t) = (pose.rotation(), pose.translation());
        for (i, (x, o)) in self.obj[v].iter().zip(self.img[v][c]).enumerate() {
            let xc = Point3::from(r * x.coords + t);
            match cam.project_camera(&xc) {
                Some(p) => {
                    out[2 * i] = p.x - o.x;
                    out[2 * i + 1] = p.y - o.y;
                }
                None => {
                    // Behind the camera: make the cost non-finite so LM rejects the step.
                    out[2 * i] = f64::NAN;
                    out[2 * i + 1] = f64::NAN;
                }
            }
        }
    }

    pub(super) fn residuals_full(&self, full: &[f64], out: &mut [f64]) {
        for v in 0..self.obj.len() {
            for c in 0..self.img[v].len() {
                let o = self.offsets[v][c];
                self.block(full, v, c, &mut out[o..o + 2 * self.obj[v].len()]);
            }
        }
    }

    pub(super) fn step(value: f64, full_index_in_cam: Option<usize>) -> f64 {
        // Distortion coefficients are O(0.1) but tiny changes matter: use an absolute step.
        match full_index_in_cam {
            Some(k) if k >= 4 => 1e-8,
            _ => 1e-7 * value.abs().max(1.0),
        }
    }
}

impl Problem for Model<'_> {
    fn num_params(&self) -> usize {
        self.free.len()
    }
    fn num_residuals(&self) -> usize {
        self.nres
    }
    fn residuals(&self, theta: &[f64], out: &mut [f64]) {
        self.residuals_full(&self.expand(theta), out);
    }
    fn param_steps(&self, theta: &[f64]) -> Vec<f64> {
        self.free
            .iter()
            .zip(theta)
            .map(|(&i, &t)| Self::step(t, (i < self.rel_base()).then_some(i % NCP)))
            .collect()
    }

    /// Forward differences (formula 4) that only re-evaluate the residual blocks a parameter
    /// touches: a view's pose moves only that view's residuals, a camera's intrinsics only that
    /// camera's. Same numbers as the dense numeric Jacobian, at a fraction of the cost.
    fn jacobian(&self, theta: &[f64], jac: &mut DMatrix<f64>) -> bool {
        jac.fill(0.0);
        let mut full = self.expand(theta);
        let mut base = vec![0.0; self.nres];
        self.residuals_full(&full, &mut base);
        let steps = self.param_steps(theta);
        let mut buf = Vec::new();
        for (j, &fi) in self.free.iter().enumerate() {
            let h = steps[j];
            let keep = full[fi];
            full[fi] = keep + h;
            let blocks: Vec<(usize, usize)> = match self.slot(fi) {
                Slot::Cam(c) | Slot::Rel(c) => (0..self.obj.len()).map(|v| (v, c)).collect(),
                Slot::View(v) => (0..self.img[v].len()).map(|c| (v, c)).collect(),
            };
            for (v, c) in blocks {
                let n = 2 * self.obj[v].len();
                buf.resize(n, 0.0);
                self.block(&full, v, c, &mut buf);
                let o = self.offsets[v][c];
                for i in 0..n {
                    jac[(o + i, j)] = (buf[i] - base[o + i]) / h;
                }
            }
            full[fi] = keep;
        }
        true
    }
}

// ---------------------------------------------------------------------------------------------

pub(super) fn pack_camera(c: &Camera) -> [f64; NCP] {
    [c.fx, c.fy, c.cx, c.cy, c.k1, c.k2, c.p1, c.p2, c.k3]
}

pub(super) fn push_pose(v: &mut Vec<f64>, p: &Pose) {
    v.extend_from_slice(&p.rvec);
    v.extend_from_slice(&p.tvec);
}

/// Zhang's initial guess for one camera: intrinsics and the per-view target poses.
pub(super) fn initial_guess(
    obj: &[&[Point3<f64>]],
    img: &[&[Point2<f64>]],
    names: &[&str],
    size: (usize, usize),
    same_focal: bool,
) -> Result<(Camera, Vec<Pose>)> {
    let mut hs = Vec::new();
    for ((o, i), n) in obj.iter().zip(img).zip(names) {
        let src: Vec<_> = o.iter().map(|p| Point2::new(p.x, p.y)).collect();
        let h = crate::geometry::dlt(&src, i).ok_or_else(|| {
            Error::InvalidInput(format!("view {n:?}: degenerate target-to-image homography"))
        })?;
        hs.push(h.matrix());
    }
    let mut cam = zhang::intrinsics_from_homographies(&hs, size).ok_or_else(|| {
        Error::Processing("closed-form intrinsics failed (views too similar?)".into())
    })?;
    if same_focal {
        let f = 0.5 * (cam.fx + cam.fy);
        cam.fx = f;
        cam.fy = f;
    }
    let k = cam.k();
    let mut poses = Vec::new();
    for (h, n) in hs.iter().zip(names) {
        poses.push(zhang::pose_from_homography(h, &k).ok_or_else(|| {
            Error::Processing(format!("view {n:?}: no pose from the homography"))
        })?);
    }
    Ok((cam, poses))
}

pub(super) struct Solved {
    pub(super) cams: Vec<Camera>,
    /// rel[c - 1]: camera c relative to camera 0.
    pub(super) rel: Vec<Pose>,
    pub(super) poses: Vec<Pose>,
    pub(super) report: LmReport,
    /// Standard deviation per full-layout parameter (0 when fixed or unavailable).
    pub(super) std: Vec<f64>,
    pub(super) time_ms: f64,
}

pub(super) fn run_lm(model: &Model, opts: &CalibOptions) -> Result<Solved> {
    let start = std::time::Instant::now();
    let theta0: Vec<f64> = model.free.iter().map(|&i| model.full0[i]).collect();
    let report = solver::solve(model, &theta0, &opts.lm);
    if report.termination == Termination::NonFinite || !report.final_cost.is_finite() {
        return Err(Error::Processing(
            "calibration diverged: non-finite reprojection error".into(),
        ));
    }
    let full = model.expand(&report.theta);
    // Covariance σ²(JᵀJ)⁻¹ with σ² the residual variance per component.
    let (m, n) = (model.nres, model.free.len());
    let mut std = vec![0.0; full.len()];
    if m > n {
        let mut jac = DMatrix::zeros(m, n);
        model.jacobian(&report.theta, &mut jac);
        // The solver's cost is ½Σe².
        let sigma2 = 2.0 * report.final_cost / (m - n) as f64;
        if let Some(inv) = jac.tr_mul(&jac).try_inverse() {
            for (k, &i) in model.free.iter().enumerate() {
                std[i] = (sigma2 * inv[(k, k)]).max(0.0).sqrt();
            }
        }
    }
    let cams = (0..model.ncam).map(|c| model.camera(&full, c)).collect();
    let rel = (1..model.ncam)
        .map(|c| Model::pose_at(&full, model.rel_base() + 6 * (c - 1)))
        .collect();
    let poses = (0..model.obj.len())
        .map(|v| Model::pose_at(&full, model.view_base() + 6 * v))
        .collect();
    Ok(Solved {
        cams,
        rel,
        poses,
        report,
        std,
        time_ms: start.elapsed().as_secs_f64() * 1e3,
    })
}

pub(super) fn median(v: &[f64]) -> f64 {
    let mut s = v.to_vec();
    s.sort_by(f64::total_cmp);
    if s.is_empty() {
        0.0
    } else if s.len() % 2 == 1 {
        s[s.len() / 2]
    } else {
        0.5 * (s[s.len() / 2 - 1] + s[s.len() / 2])
    }
}

pub(super) fn summary(s: &Solved) -> SolverSummary {
    SolverSummary {
        termination: s.report.termination,
        iterations: s.report.iterations,
        initial_cost: 2.0 * s.report.initial_cost,
        final_cost: 2.0 * s.report.final_cost,
        evaluations: s.report.evaluations,
        time_ms: s.time_ms,
    }
}

/// Per-camera report (formula 6 and RMS, per view and overall) of camera c in a solved model.
pub(super) fn camera_report(
    model: &Model,
    s: &Solved,
    c: usize,
    name: &str,
    size: (usize, usize),
    views: &[&str],
    opts: &CalibOptions,
) -> CameraCalibration {
    let full = model.expand(&s.report.theta);
    let mut per_view = Vec::new();
    let (mut sum_sq, mut sum, mut npts) = (0.0, 0.0, 0);
    for (v, name) in views.iter().enumerate() {
        let n = model.obj[v].len();
        let mut r = vec![0.0; 2 * n];
        model.block(&full, v, c, &mut r);
        let sq: f64 = r.iter().map(|x| x * x).sum();
        let e: f64 = r
            .chunks(2)
            .map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt())
            .sum();
        sum_sq += sq;
        sum += e;
        npts += n;
        per_view.push(ViewError {
            name: name.to_string(),
            points: n,
            rms_px: (sq / n as f64).sqrt(),
            error_sum_px: e,
            outlier: false,
            pose: model.view_pose(&full, v, c),
        });
    }
    let med = median(&per_view.iter().map(|v| v.rms_px).collect::<Vec<_>>());
    let mut outliers = Vec::new();
    for v in &mut per_view {
        v.outlier = v.rms_px > opts.outlier_factor * med;
        if v.outlier {
            outliers.push(v.name.clone());
        }
    }
    let sd = &s.std[c * NCP..(c + 1) * NCP];
    CameraCalibration {
        schema: CAMERA_SCHEMA.into(),
        name: name.into(),
        image_size: [size.0, size.1],
        camera: s.cams[c],
        rms_px: (sum_sq / npts.max(1) as f64).sqrt(),
        error_sum_px: sum,
        points: npts,
        std: CameraStd {
            fx: sd[0],
            fy: if model.same_focal { sd[0] } else { sd[1] },
            cx: sd[2],
            cy: sd[3],
            k1: sd[4],
            k2: sd[5],
            p1: sd[6],
            p2: sd[7],
            k3: sd[8],
        },
        per_view,
        views_used: views.iter().map(|s| s.to_string()).collect(),
        views_skipped: Vec::new(),
        outlier_views: outliers,
        solver: summary(s),
    }
}

pub(super) fn full_vector(cams: &[Camera], rel: &[Pose], poses: &[Pose]) -> Vec<f64> {
    let mut full = Vec::new();
    for c in cams {
        full.extend_from_slice(&pack_camera(c));
    }
    for p in rel.iter().chain(poses) {
        push_pose(&mut full, p);
    }
    full
}
