//! A general Levenberg–Marquardt solver (formula 5) over a problem trait.
//!
//! The paper's update is θ ← θ − (JᵀJ + λI)⁻¹ Jᵀe. By default this solver uses Marquardt's
//! scaling instead, θ ← θ − (JᵀJ + λ·diag(JᵀJ))⁻¹ Jᵀe ([`Damping::Marquardt`]): the damping
//! then acts on every parameter in its own units, so a focal length in pixels and a distortion
//! coefficient of order 0.1 are damped alike and the result does not depend on how parameters
//! are scaled. The literal form stays available as [`Damping::Identity`].
//!
//! Cost convention: every cost in this module is **½·Σ eᵢ²**, so that its gradient is exactly
//! Jᵀe (the quantity `gradient_tol` is compared against).
//!
//! Bookkeeping: one *iteration* is one trial step (one linear solve and, if it is finite, one
//! residual evaluation). The Jacobian is only recomputed after an accepted step, so a rejected
//! step is cheap. `evaluations` counts every call of [`Problem::residuals`], including those
//! spent on forward differences.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

/// A nonlinear least-squares problem: minimise ½‖e(θ)‖² over θ.
pub trait Problem {
    fn num_params(&self) -> usize;
    fn num_residuals(&self) -> usize;
    /// Writes e(θ) into `out` (length [`num_residuals`](Problem::num_residuals)). Non-finite
    /// values are allowed: the solver treats them as "this θ is unusable" and never panics.
    fn residuals(&self, theta: &[f64], out: &mut [f64]);
    /// Analytic Jacobian ∂eᵢ/∂θⱼ into `out` (already sized residuals × params). Returns false
    /// when the problem has none, in which case forward differences (formula 4) are used.
    fn jacobian(&self, _theta: &[f64], _out: &mut DMatrix<f64>) -> bool {
        false
    }
    /// Forward-difference step per parameter. The default, [`default_step`], is relative to the
    /// parameter's magnitude so that pixels and dimensionless coefficients both get a step well
    /// above rounding noise and well below curvature; override it when a parameter's natural
    /// scale is known (e.g. angles in radians near zero).
    fn param_steps(&self, theta: &[f64]) -> Vec<f64> {
        theta.iter().map(|&t| default_step(t)).collect()
    }
}

/// Default forward-difference step: h = 1e-6 · max(|θ|, 1e-3).
///
/// 1e-6 relative sits between √ε ≈ 1.5e-8 (the rounding-optimal step for well-scaled
/// functions) and the curvature scale of typical camera models; the 1e-3 floor keeps a
/// parameter that starts at zero from getting a step lost in rounding.
pub fn default_step(theta: f64) -> f64 {
    1e-6 * theta.abs().max(1e-3)
}

/// How λ enters the normal equations.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Damping {
    /// JᵀJ + λ·diag(JᵀJ) (scale invariant; default).
    Marquardt,
    /// JᵀJ + λ·I, formula 5 as printed.
    Identity,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LmConfig {
    /// Maximum number of trial steps (accepted plus rejected).
    pub max_iterations: usize,
    pub initial_lambda: f64,
    /// λ ← λ · lambda_up after a rejected step (> 1).
    pub lambda_up: f64,
    /// λ ← λ / lambda_down after an accepted step (> 1).
    pub lambda_down: f64,
    /// Stop when ‖Δθ‖ ≤ param_tol · (‖θ‖ + param_tol).
    pub param_tol: f64,
    /// Stop when ‖Jᵀe‖∞ ≤ gradient_tol (absolute, in cost units per parameter unit).
    pub gradient_tol: f64,
    /// Stop when an accepted step lowers the cost by at most cost_tol · cost.
    pub cost_tol: f64,
    pub damping: Damping,
    /// λ never drops below this (keeps the system from becoming plain Gauss–Newton on a
    /// rank-deficient JᵀJ).
    pub min_lambda: f64,
    /// Once λ exceeds this the steps are negligible: stop with [`Termination::SmallStep`].
    pub max_lambda: f64,
}

impl Default for LmConfig {
    fn default() -> Self {
        LmConfig {
            max_iterations: 200,
            initial_lambda: 1e-3,
            lambda_up: 10.0,
            lambda_down: 10.0,
            param_tol: 1e-10,
            gradient_tol: 1e-12,
            cost_tol: 1e-12,
            damping: Damping::Marquardt,
            min_lambda: 1e-12,
            max_lambda: 1e16,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Termination {
    SmallStep,
    SmallGradient,
    SmallCostChange,
    MaxIterations,
    /// The start point, its residuals or a Jacobian held NaN/∞.
    NonFinite,
    /// `theta0.len()` differs from [`Problem::num_params`], or the config is unusable
    /// (e.g. lambda factors ≤ 1); nothing was evaluated.
    InvalidInput,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LmReport {
    /// Best parameters found (θ₀ itself if no step was accepted).
    pub theta: Vec<f64>,
    /// Trial steps taken.
    pub iterations: usize,
    pub termination: Termination,
    /// ½·Σe² at θ₀ (NaN/∞ if the start was unusable).
    pub initial_cost: f64,
    /// ½·Σe² at `theta`.
    pub final_cost: f64,
    /// Calls of [`Problem::residuals`], forward differences included.
    pub evaluations: usize,
}

impl LmReport {
    /// True for the terminations that mean "converged" rather than "gave up".
    pub fn converged(&self) -> bool {
        matches!(
            self.termination,
            Termination::SmallStep | Termination::SmallGradient | Termination::SmallCostChange
        )
    }
}

fn half_sum_sq(e: &[f64]) -> f64 {
    0.5 * e.iter().map(|v| v * v).sum::<f64>()
}

fn all_finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

/// Fills `jac` by forward differences around `theta`, given e(θ) in `base`. Returns the number
/// of residual evaluations. `theta_work`/`res_work` are scratch buffers (reused to avoid
/// allocating per column).
fn forward_differences<P: Problem + ?Sized>(
    problem: &P,
    theta: &[f64],
    base: &[f64],
    jac: &mut DMatrix<f64>,
    theta_work: &mut [f64],
    res_work: &mut [f64],
) -> usize {
    let steps = problem.param_steps(theta);
    theta_work.copy_from_slice(theta);
    for j in 0..theta.len() {
        let requested = steps.get(j).copied().unwrap_or(f64::NAN);
        let h0 = if requested.is_finite() && requested != 0.0 {
            requested
        } else {
            default_step(theta[j])
        };
        // Divide by the step actually representable in floating point, not the one asked for;
        // this removes a rounding error of order ε·|θ|/h from every column.
        theta_work[j] = theta[j] + h0;
        let h = theta_work[j] - theta[j];
        problem.residuals(theta_work, res_work);
        for i in 0..base.len() {
            jac[(i, j)] = if h != 0.0 {
                (res_work[i] - base[i]) / h
            } else {
                f64::NAN
            };
        }
        theta_work[j] = theta[j];
    }
    theta.len()
}

/// Forward-difference Jacobian (formula 4): J[i, j] ≈ (eᵢ(θ + hⱼ·uⱼ) − eᵢ(θ)) / hⱼ, with hⱼ from
/// [`Problem::param_steps`]. Costs num_params + 1 residual evaluations.
pub fn numeric_jacobian<P: Problem + ?Sized>(problem: &P, theta: &[f64]) -> DMatrix<f64> {
    let m = problem.num_residuals();
    let mut base = vec![0.0; m];
    problem.residuals(theta, &mut base);
    let mut jac = DMatrix::zeros(m, theta.len());
    let mut theta_work = theta.to_vec();
    let mut res_work = vec![0.0; m];
    forward_differences(
        problem,
        theta,
        &base,
        &mut jac,
        &mut theta_work,
        &mut res_work,
    );
    jac
}

/// Largest relative difference between the analytic and the numeric Jacobian at `theta`:
/// maxᵢⱼ |Aᵢⱼ − Nᵢⱼ| / max(|Aᵢⱼ|, |Nᵢⱼ|, 1e-3·maxₖ|Aₖⱼ|).
///
/// The column-scaled floor keeps entries that are analytically zero (where forward differences
/// can only return noise) from reporting a relative error of 1. Returns ∞ when the problem has
/// no analytic Jacobian or either Jacobian is non-finite, so a test can never pass by accident.
/// Forward differences are first-order accurate: expect values around 1e-6..1e-5 for a correct
/// Jacobian and O(1) for a wrong one.
pub fn check_jacobian<P: Problem + ?Sized>(problem: &P, theta: &[f64]) -> f64 {
    let (m, n) = (problem.num_residuals(), problem.num_params());
    if theta.len() != n {
        return f64::INFINITY;
    }
    let mut analytic = DMatrix::zeros(m, n);
    if !problem.jacobian(theta, &mut analytic) {
        return f64::INFINITY;
    }
    let numeric = numeric_jacobian(problem, theta);
    let mut worst: f64 = 0.0;
    for j in 0..n {
        let col_max = analytic.column(j).amax();
        let floor = (1e-3 * col_max).max(f64::MIN_POSITIVE);
        for i in 0..m {
            let (a, b) = (analytic[(i, j)], numeric[(i, j)]);
            if !a.is_finite() || !b.is_finite() {
                return f64::INFINITY;
            }
            let rel = (a - b).abs() / a.abs().max(b.abs()).max(floor);
            worst = worst.max(rel);
        }
    }
    worst
}

/// Minimises ½‖e(θ)‖² from `theta0` by Levenberg–Marquardt.
///
/// A step is accepted when it lowers the cost (λ ← λ/lambda_down), otherwise rejected
/// (λ ← λ·lambda_up). The damped normal equations are solved by Cholesky; if the matrix is not
/// numerically positive definite λ is raised and the solve retried, which always succeeds
/// eventually because the damping term dominates. A trial point with non-finite residuals is
/// treated as a rejected step (the model may be undefined there, e.g. a point behind a camera);
/// a non-finite start or Jacobian ends the solve with [`Termination::NonFinite`]. Never panics.
pub fn solve<P: Problem + ?Sized>(problem: &P, theta0: &[f64], cfg: &LmConfig) -> LmReport {
    let n = problem.num_params();
    let m = problem.num_residuals();
    let mut report = LmReport {
        theta: theta0.to_vec(),
        iterations: 0,
        termination: Termination::InvalidInput,
        initial_cost: f64::NAN,
        final_cost: f64::NAN,
        evaluations: 0,
    };
    let cfg_ok = cfg.lambda_up > 1.0
        && cfg.lambda_down > 1.0
        && cfg.initial_lambda.is_finite()
        && cfg.initial_lambda >= 0.0
        && !cfg.max_lambda.is_nan();
    if theta0.len() != n || !cfg_ok {
        return report;
    }
    if !all_finite(theta0) {
        report.termination = Termination::NonFinite;
        return report;
    }

    let mut theta = theta0.to_vec();
    let mut e = vec![0.0; m];
    problem.residuals(&theta, &mut e);
    report.evaluations = 1;
    let mut cost = half_sum_sq(&e);
    report.initial_cost = cost;
    report.final_cost = cost;
    if !cost.is_finite() {
        report.termination = Termination::NonFinite;
        return report;
    }
    if n == 0 || m == 0 {
        report.termination = Termination::SmallGradient;
        return report;
    }

    let mut lambda = cfg.initial_lambda.max(cfg.min_lambda);
    let mut jac = DMatrix::<f64>::zeros(m, n);
    let mut jtj = DMatrix::<f64>::zeros(n, n);
    let mut grad = DVector::<f64>::zeros(n);
    let mut damp = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut e_trial = vec![0.0; m];
    let mut need_jacobian = true;

    let termination = loop {
        if need_jacobian {
            need_jacobian = false;
            if !problem.jacobian(&theta, &mut jac) {
                report.evaluations +=
                    forward_differences(problem, &theta, &e, &mut jac, &mut trial, &mut e_trial);
            }
            if !all_finite(jac.as_slice()) {
                break Termination::NonFinite;
            }
            jtj = jac.tr_mul(&jac);
            grad = jac.tr_mul(&DVector::from_column_slice(&e));
            if grad.amax() <= cfg.gradient_tol {
                break Termination::SmallGradient;
            }
            match cfg.damping {
                Damping::Identity => damp.iter_mut().for_each(|d| *d = 1.0),
                Damping::Marquardt => {
                    // A parameter the residuals do not depend on has a zero diagonal; flooring
                    // it keeps the damped matrix definite without disturbing the others.
                    let max_diag = (0..n).map(|j| jtj[(j, j)]).fold(0.0, f64::max);
                    let floor = if max_diag > 0.0 { 1e-9 * max_diag } else { 1.0 };
                    for (j, d) in damp.iter_mut().enumerate() {
                        *d = jtj[(j, j)].max(floor);
                    }
                }
            }
        }

        if report.iterations >= cfg.max_iterations {
            break Termination::MaxIterations;
        }
        report.iterations += 1;

        let mut a = jtj.clone();
        for j in 0..n {
            a[(j, j)] += lambda * damp[j];
        }
        let delta = match a.cholesky() {
            Some(chol) => chol.solve(&grad),
            None => {
                lambda *= cfg.lambda_up;
                if lambda > cfg.max_lambda {
                    break Termination::SmallStep;
                }
                continue;
            }
        };
        if !all_finite(delta.as_slice()) {
            lambda *= cfg.lambda_up;
            if lambda > cfg.max_lambda {
                break Termination::SmallStep;
            }
            continue;
        }

        let theta_norm = theta.iter().map(|t| t * t).sum::<f64>().sqrt();
        if delta.norm() <= cfg.param_tol * (theta_norm + cfg.param_tol) {
            break Termination::SmallStep;
        }

        for j in 0..n {
            trial[j] = theta[j] - delta[j];
        }
        problem.residuals(&trial, &mut e_trial);
        report.evaluations += 1;
        let new_cost = half_sum_sq(&e_trial);

        if new_cost.is_finite() && new_cost < cost {
            let decrease = cost - new_cost;
            std::mem::swap(&mut theta, &mut trial);
            std::mem::swap(&mut e, &mut e_trial);
            let old_cost = cost;
            cost = new_cost;
            lambda = (lambda / cfg.lambda_down).max(cfg.min_lambda);
            need_jacobian = true;
            if decrease <= cfg.cost_tol * old_cost {
                break Termination::SmallCostChange;
            }
        } else {
            lambda *= cfg.lambda_up;
            if lambda > cfg.max_lambda {
                break Termination::SmallStep;
            }
        }
    };

    report.theta = theta;
    report.final_cost = cost;
    report.termination = termination;
    report
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Rosenbrock;
    impl Problem for Rosenbrock {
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

    /// y = a·exp(−b·t) + c sampled at fixed times.
    struct ExpDecay {
        t: Vec<f64>,
        y: Vec<f64>,
        analytic: bool,
    }
    impl ExpDecay {
        fn new(params: [f64; 3], noise: f64, analytic: bool) -> Self {
            let t: Vec<f64> = (0..60).map(|i| i as f64 * 0.1).collect();
            // Deterministic pseudo-noise in [-noise, noise]; zero mean over the samples is not
            // needed, only that the fit stays close.
            let y = t
                .iter()
                .enumerate()
                .map(|(i, &ti)| {
                    let n = ((i as f64 * 12.9898).sin() * 43758.5453).fract();
                    params[0] * (-params[1] * ti).exp() + params[2] + noise * n
                })
                .collect();
            ExpDecay { t, y, analytic }
        }
    }
    impl Problem for ExpDecay {
        fn num_params(&self) -> usize {
            3
        }
        fn num_residuals(&self) -> usize {
            self.t.len()
        }
        fn residuals(&self, p: &[f64], out: &mut [f64]) {
            for ((o, &t), &y) in out.iter_mut().zip(&self.t).zip(&self.y) {
                *o = p[0] * (-p[1] * t).exp() + p[2] - y;
            }
        }
        fn jacobian(&self, p: &[f64], out: &mut DMatrix<f64>) -> bool {
            if !self.analytic {
                return false;
            }
            for i in 0..self.t.len() {
                let ex = (-p[1] * self.t[i]).exp();
                out[(i, 0)] = ex;
                out[(i, 1)] = -p[0] * self.t[i] * ex;
                out[(i, 2)] = 1.0;
            }
            true
        }
    }

    #[test]
    fn rosenbrock_reaches_minimum() {
        let r = solve(&Rosenbrock, &[-1.2, 1.0], &LmConfig::default());
        assert!(r.converged(), "{:?}", r);
        assert!((r.theta[0] - 1.0).abs() < 1e-8, "{:?}", r);
        assert!((r.theta[1] - 1.0).abs() < 1e-8, "{:?}", r);
        assert!(r.final_cost < 1e-20);
        assert!(r.initial_cost > r.final_cost);
    }

    #[test]
    fn rosenbrock_identity_damping_also_converges() {
        let cfg = LmConfig {
            damping: Damping::Identity,
            ..LmConfig::default()
        };
        let r = solve(&Rosenbrock, &[-1.2, 1.0], &cfg);
        assert!(r.converged(), "{:?}", r);
        assert!((r.theta[0] - 1.0).abs() < 1e-8 && (r.theta[1] - 1.0).abs() < 1e-8);
    }

    #[test]
    fn exp_decay_exact_data_recovers_parameters() {
        let truth = [5.0, 0.7, 1.5];
        for analytic in [false, true] {
            let p = ExpDecay::new(truth, 0.0, analytic);
            let r = solve(&p, &[1.0, 0.1, 0.0], &LmConfig::default());
            assert!(r.converged(), "{:?}", r);
            for (got, want) in r.theta.iter().zip(truth) {
                assert!((got - want).abs() < 1e-8, "{analytic} {:?}", r);
            }
        }
    }

    #[test]
    fn exp_decay_noisy_data_fits_close() {
        let truth = [5.0, 0.7, 1.5];
        let p = ExpDecay::new(truth, 0.01, true);
        let r = solve(&p, &[1.0, 0.1, 0.0], &LmConfig::default());
        assert!(r.converged(), "{:?}", r);
        for (got, want) in r.theta.iter().zip(truth) {
            assert!((got - want).abs() < 0.02, "{:?}", r);
        }
        // Noise of amplitude 0.01 on 60 samples bounds the optimal cost.
        assert!(r.final_cost < 0.5 * 60.0 * 1e-4);
    }

    #[test]
    fn analytic_jacobian_matches_numeric() {
        let p = ExpDecay::new([5.0, 0.7, 1.5], 0.01, true);
        let err = check_jacobian(&p, &[4.0, 0.5, 1.0]);
        assert!(err < 1e-5, "{err}");
        // A deliberately wrong Jacobian must be caught.
        struct Wrong(ExpDecay);
        impl Problem for Wrong {
            fn num_params(&self) -> usize {
                3
            }
            fn num_residuals(&self) -> usize {
                self.0.num_residuals()
            }
            fn residuals(&self, p: &[f64], out: &mut [f64]) {
                self.0.residuals(p, out)
            }
            fn jacobian(&self, p: &[f64], out: &mut DMatrix<f64>) -> bool {
                self.0.jacobian(p, out);
                out[(3, 1)] *= 1.1;
                true
            }
        }
        let wrong = Wrong(ExpDecay::new([5.0, 0.7, 1.5], 0.0, true));
        assert!(check_jacobian(&wrong, &[4.0, 0.5, 1.0]) > 0.05);
        // No analytic Jacobian: never reported as a match.
        assert_eq!(check_jacobian(&Rosenbrock, &[0.0, 0.0]), f64::INFINITY);
    }

    #[test]
    fn nan_start_returns_non_finite() {
        let r = solve(&Rosenbrock, &[f64::NAN, 1.0], &LmConfig::default());
        assert_eq!(r.termination, Termination::NonFinite);
        assert_eq!(r.evaluations, 0);

        struct NanResiduals;
        impl Problem for NanResiduals {
            fn num_params(&self) -> usize {
                1
            }
            fn num_residuals(&self) -> usize {
                1
            }
            fn residuals(&self, _t: &[f64], out: &mut [f64]) {
                out[0] = f64::NAN;
            }
        }
        let r = solve(&NanResiduals, &[0.0], &LmConfig::default());
        assert_eq!(r.termination, Termination::NonFinite);
    }

    #[test]
    fn non_finite_trial_points_are_rejected_not_fatal() {
        // sqrt is undefined for negative θ; a full Gauss–Newton step from θ=4 toward the
        // minimum of (√θ − 1)² can overshoot into that region.
        struct Sqrt;
        impl Problem for Sqrt {
            fn num_params(&self) -> usize {
                1
            }
            fn num_residuals(&self) -> usize {
                1
            }
            fn residuals(&self, t: &[f64], out: &mut [f64]) {
                out[0] = t[0].sqrt() - 1.0;
            }
        }
        let r = solve(&Sqrt, &[4.0], &LmConfig::default());
        assert!(r.converged(), "{:?}", r);
        assert!((r.theta[0] - 1.0).abs() < 1e-6, "{:?}", r);
    }

    #[test]
    fn wrong_dimensions_and_max_iterations() {
        let r = solve(&Rosenbrock, &[1.0], &LmConfig::default());
        assert_eq!(r.termination, Termination::InvalidInput);
        let cfg = LmConfig {
            max_iterations: 2,
            ..LmConfig::default()
        };
        let r = solve(&Rosenbrock, &[-1.2, 1.0], &cfg);
        assert_eq!(r.termination, Termination::MaxIterations);
        assert_eq!(r.iterations, 2);
        assert!(r.final_cost <= r.initial_cost);
    }

    #[test]
    fn termination_serialises_snake_case() {
        let s = serde_json::to_string(&Termination::SmallCostChange).unwrap();
        assert_eq!(s, "\"small_cost_change\"");
    }
}
