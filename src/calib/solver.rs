//! Levenberg–Marquardt (METHOD 1.5, formula 5) for the calibration problems.
//!
//! This mirrors the interface of `crate::geometry::lm` (trait `Problem`, `LmConfig`, `LmReport`,
//! `solve`), which is being written on another branch; until it lands the calibration code uses
//! this local copy so the two can be swapped by changing one `use`.

use nalgebra::{DMatrix, DVector};

/// A least-squares problem: minimise Σ residuals(θ)².
pub trait Problem {
    fn num_params(&self) -> usize;
    fn num_residuals(&self) -> usize;
    fn residuals(&self, theta: &[f64], out: &mut [f64]);
    /// Fills `jac` (num_residuals × num_params) and returns true, or returns false to ask the
    /// solver for forward differences (formula 4).
    fn jacobian(&self, _theta: &[f64], _jac: &mut DMatrix<f64>) -> bool {
        false
    }
    /// Forward-difference step per parameter.
    fn param_steps(&self, theta: &[f64]) -> Vec<f64> {
        theta.iter().map(|t| 1e-7 * t.abs().max(1.0)).collect()
    }
}

#[derive(Clone, Debug)]
pub struct LmConfig {
    pub max_iterations: usize,
    /// Stop when the relative cost decrease of an accepted step is below this.
    pub ftol: f64,
    /// Stop when the step is below xtol · (‖θ‖ + xtol).
    pub xtol: f64,
    /// Stop when max |Jᵀe| is below this.
    pub gtol: f64,
    pub lambda0: f64,
    /// Damp with λ·diag(JᵀJ) (Marquardt) instead of the paper's λ·I: the calibration parameters
    /// span eight orders of magnitude (focal lengths vs. k3), and λ·I would barely move the large ones.
    pub diag_scaling: bool,
}

impl Default for LmConfig {
    fn default() -> Self {
        LmConfig {
            max_iterations: 200,
            ftol: 1e-12,
            xtol: 1e-12,
            gtol: 1e-12,
            lambda0: 1e-3,
            diag_scaling: true,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    CostConverged,
    StepConverged,
    GradientConverged,
    MaxIterations,
    /// λ grew without bound: no step decreases the cost.
    NoProgress,
    NonFinite,
}

#[derive(Clone, Debug)]
pub struct LmReport {
    pub theta: Vec<f64>,
    pub iterations: usize,
    pub termination: Termination,
    /// Σ e² at θ0 and at the result.
    pub initial_cost: f64,
    pub final_cost: f64,
    pub evaluations: usize,
}

/// Forward-difference Jacobian (formula 4).
pub fn numeric_jacobian<P: Problem + ?Sized>(p: &P, theta: &[f64], jac: &mut DMatrix<f64>) {
    let m = p.num_residuals();
    let mut base = vec![0.0; m];
    p.residuals(theta, &mut base);
    let steps = p.param_steps(theta);
    let mut th = theta.to_vec();
    let mut r = vec![0.0; m];
    for j in 0..theta.len() {
        th[j] = theta[j] + steps[j];
        p.residuals(&th, &mut r);
        th[j] = theta[j];
        for i in 0..m {
            jac[(i, j)] = (r[i] - base[i]) / steps[j];
        }
    }
}

fn cost(r: &[f64]) -> f64 {
    r.iter().map(|v| v * v).sum()
}

pub fn solve<P: Problem + ?Sized>(p: &P, theta0: &[f64], cfg: &LmConfig) -> LmReport {
    let n = p.num_params();
    let m = p.num_residuals();
    let mut theta = theta0.to_vec();
    let mut r = vec![0.0; m];
    p.residuals(&theta, &mut r);
    let mut evaluations = 1;
    let initial_cost = cost(&r);
    let mut c = initial_cost;
    let report = |theta: Vec<f64>, it, term, c, ev| LmReport {
        theta,
        iterations: it,
        termination: term,
        initial_cost,
        final_cost: c,
        evaluations: ev,
    };
    if !c.is_finite() {
        return report(theta, 0, Termination::NonFinite, c, evaluations);
    }
    let mut jac = DMatrix::zeros(m, n);
    let mut lambda = cfg.lambda0;
    let mut trial = vec![0.0; n];
    let mut rt = vec![0.0; m];
    let mut need_jac = true;
    let (mut jtj, mut jte) = (DMatrix::zeros(n, n), DVector::zeros(n));
    for it in 0..cfg.max_iterations {
        if need_jac {
            if !p.jacobian(&theta, &mut jac) {
                numeric_jacobian(p, &theta, &mut jac);
                evaluations += n + 1;
            }
            jtj = jac.tr_mul(&jac);
            jte = jac.tr_mul(&DVector::from_column_slice(&r));
            need_jac = false;
            if jte.amax() < cfg.gtol {
                return report(theta, it, Termination::GradientConverged, c, evaluations);
            }
        }
        let mut a = jtj.clone();
        for i in 0..n {
            let d = if cfg.diag_scaling { jtj[(i, i)].max(1e-12) } else { 1.0 };
            a[(i, i)] += lambda * d;
        }
        let step = match a.cholesky() {
            Some(ch) => ch.solve(&jte),
            None => {
                lambda *= 10.0;
                if lambda > 1e16 {
                    return report(theta, it, Termination::NoProgress, c, evaluations);
                }
                continue;
            }
        };
        for i in 0..n {
            trial[i] = theta[i] - step[i];
        }
        p.residuals(&trial, &mut rt);
        evaluations += 1;
        let ct = cost(&rt);
        if ct.is_finite() && ct < c {
            let rel = (c - ct) / c.max(f64::MIN_POSITIVE);
            let small_step =
                step.norm() < cfg.xtol * (DVector::from_column_slice(&theta).norm() + cfg.xtol);
            theta.copy_from_slice(&trial);
            std::mem::swap(&mut r, &mut rt);
            c = ct;
            lambda = (lambda / 10.0).max(1e-15);
            need_jac = true;
            if rel < cfg.ftol {
                return report(theta, it + 1, Termination::CostConverged, c, evaluations);
            }
            if small_step {
                return report(theta, it + 1, Termination::StepConverged, c, evaluations);
            }
        } else {
            lambda *= 10.0;
            if lambda > 1e16 {
                return report(theta, it + 1, Termination::NoProgress, c, evaluations);
            }
        }
    }
    report(theta, cfg.max_iterations, Termination::MaxIterations, c, evaluations)
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rosen;
    impl Problem for Rosen {
        fn num_params(&self) -> usize {
            2
        }
        fn num_residuals(&self) -> usize {
            2
        }
        fn residuals(&self, t: &[f64], out: &mut [f64]) {
            out[0] = 10.0 * (t[1] - t[0] * t[0]);
            out[1] = 1.0 - t[0];
        }
    }

    #[test]
    fn solves_rosenbrock() {
        let r = solve(&Rosen, &[-1.2, 1.0], &LmConfig::default());
        assert!((r.theta[0] - 1.0).abs() < 1e-6 && (r.theta[1] - 1.0).abs() < 1e-6, "{r:?}");
        assert!(r.final_cost < r.initial_cost);
    }
}
