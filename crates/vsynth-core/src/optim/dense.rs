//! Dense Levenberg–Marquardt for small least-squares problems (Marquardt's
//! diagonal scaling, multiplicative damping updates).

use nalgebra::{DMatrix, DVector};

use crate::CoreError;

/// A least-squares problem `min_x ½‖r(x)‖²`.
pub trait LeastSquares {
    /// Number of residuals `m`.
    fn residual_count(&self) -> usize;
    /// Residuals at `x` into `out` (length `m`).
    fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>);
    /// The `m × n` Jacobian at `x` into `out`. Return `false` (the default) to
    /// let the solver use forward differences instead.
    fn jacobian(&self, _x: &DVector<f64>, _out: &mut DMatrix<f64>) -> bool {
        false
    }
}

/// Parameters of [`levenberg_marquardt`].
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct LmParams {
    /// Maximum number of accepted or rejected steps.
    pub max_iterations: usize,
    /// Initial damping relative to the largest diagonal entry of `JᵀJ`.
    pub initial_lambda: f64,
    /// Stop when the relative cost decrease of an accepted step is below this.
    pub cost_tolerance: f64,
    /// Stop when the step is shorter than this times `‖x‖ + tol`.
    pub step_tolerance: f64,
}

impl Default for LmParams {
    fn default() -> Self {
        Self {
            max_iterations: 100,
            initial_lambda: 1e-3,
            cost_tolerance: 1e-12,
            step_tolerance: 1e-12,
        }
    }
}

impl LmParams {
    pub(crate) fn validate(&self) -> Result<(), CoreError> {
        if self.max_iterations == 0 {
            return Err(CoreError::invalid("max_iterations", "≥ 1", 0));
        }
        for (name, v) in [
            ("initial_lambda", self.initial_lambda),
            ("cost_tolerance", self.cost_tolerance),
            ("step_tolerance", self.step_tolerance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(CoreError::invalid(name, "a finite non-negative number", v));
            }
        }
        Ok(())
    }
}

/// Result of a Levenberg–Marquardt run.
#[derive(Debug, Clone, PartialEq)]
pub struct LmReport {
    pub x: DVector<f64>,
    /// `½‖r‖²` at the start and at the end.
    pub initial_cost: f64,
    pub final_cost: f64,
    pub iterations: usize,
    /// True when a tolerance (not the iteration limit) stopped the run.
    pub converged: bool,
}

/// Minimise `½‖r(x)‖²` from `x0`.
pub fn levenberg_marquardt(
    problem: &dyn LeastSquares,
    x0: DVector<f64>,
    params: &LmParams,
) -> Result<LmReport, CoreError> {
    params.validate()?;
    let m = problem.residual_count();
    let n = x0.len();
    if n == 0 {
        return Err(CoreError::invalid("x0", "at least one parameter", 0));
    }
    if m < n {
        return Err(CoreError::invalid(
            "residual_count",
            format!("≥ {n} (the number of parameters)"),
            m,
        ));
    }
    let mut x = x0;
    let mut r = DVector::zeros(m);
    problem.residuals(&x, &mut r);
    let mut cost = 0.5 * r.norm_squared();
    if !cost.is_finite() {
        return Err(CoreError::invalid(
            "x0",
            "a point with finite residuals",
            "NaN/inf residuals",
        ));
    }
    let initial_cost = cost;
    let mut jac = DMatrix::zeros(m, n);
    let mut r_try = DVector::zeros(m);
    let mut lambda = -1.0;
    let mut nu = 2.0;
    let mut converged = false;
    let mut iterations = 0;
    let mut need_jacobian = true;
    let (mut jtj, mut g) = (DMatrix::zeros(n, n), DVector::zeros(n));
    while iterations < params.max_iterations {
        iterations += 1;
        if need_jacobian {
            if !problem.jacobian(&x, &mut jac) {
                numeric_jacobian(problem, &x, &r, &mut jac);
            }
            jtj = jac.transpose() * &jac;
            g = jac.transpose() * &r;
            need_jacobian = false;
            if g.amax() < 1e-300 {
                converged = true;
                break;
            }
        }
        if lambda < 0.0 {
            let dmax = (0..n).map(|i| jtj[(i, i)]).fold(0.0f64, f64::max);
            lambda = params.initial_lambda * dmax.max(1e-12);
        }
        let mut a = jtj.clone();
        for i in 0..n {
            // Marquardt scaling, with a floor so zero columns stay solvable.
            a[(i, i)] += lambda * jtj[(i, i)].max(1e-12);
        }
        let step = match a.cholesky() {
            Some(ch) => ch.solve(&(-&g)),
            None => {
                lambda *= nu;
                nu *= 2.0;
                continue;
            }
        };
        let x_try = &x + &step;
        problem.residuals(&x_try, &mut r_try);
        let cost_try = 0.5 * r_try.norm_squared();
        // Gain ratio: actual vs. predicted decrease.
        let predicted = -(step.dot(&g) + 0.5 * step.dot(&(&jtj * &step)));
        if cost_try.is_finite() && cost_try < cost {
            let rho = (cost - cost_try) / predicted.max(1e-300);
            let rel = (cost - cost_try) / cost.max(1e-300);
            let small_step =
                step.norm() <= params.step_tolerance * (x.norm() + params.step_tolerance);
            x = x_try;
            std::mem::swap(&mut r, &mut r_try);
            cost = cost_try;
            lambda *= (1.0f64 / 3.0).max(1.0 - (2.0 * rho - 1.0).powi(3));
            nu = 2.0;
            need_jacobian = true;
            if rel < params.cost_tolerance || small_step || cost == 0.0 {
                converged = true;
                break;
            }
        } else {
            lambda *= nu;
            nu *= 2.0;
            if !lambda.is_finite() || lambda > 1e30 {
                converged = true;
                break;
            }
        }
    }
    Ok(LmReport {
        x,
        initial_cost,
        final_cost: cost,
        iterations,
        converged,
    })
}

/// Forward differences with a step scaled to each parameter.
fn numeric_jacobian(
    problem: &dyn LeastSquares,
    x: &DVector<f64>,
    r: &DVector<f64>,
    jac: &mut DMatrix<f64>,
) {
    let mut xp = x.clone();
    let mut rp = DVector::zeros(r.len());
    for j in 0..x.len() {
        let h = 1e-7 * x[j].abs().max(1e-3);
        xp[j] = x[j] + h;
        problem.residuals(&xp, &mut rp);
        for i in 0..r.len() {
            jac[(i, j)] = (rp[i] - r[i]) / h;
        }
        xp[j] = x[j];
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Fit y = a·exp(b·t) to exact samples.
    struct ExpFit {
        t: Vec<f64>,
        y: Vec<f64>,
        analytic: bool,
    }

    impl LeastSquares for ExpFit {
        fn residual_count(&self) -> usize {
            self.t.len()
        }
        fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
            for i in 0..self.t.len() {
                out[i] = x[0] * (x[1] * self.t[i]).exp() - self.y[i];
            }
        }
        fn jacobian(&self, x: &DVector<f64>, out: &mut DMatrix<f64>) -> bool {
            if !self.analytic {
                return false;
            }
            for i in 0..self.t.len() {
                let e = (x[1] * self.t[i]).exp();
                out[(i, 0)] = e;
                out[(i, 1)] = x[0] * self.t[i] * e;
            }
            true
        }
    }

    #[test]
    fn fits_an_exponential_exactly_with_analytic_and_numeric_jacobians() {
        let t: Vec<f64> = (0..20).map(|i| i as f64 * 0.1).collect();
        let y: Vec<f64> = t.iter().map(|t| 2.5 * (-1.3 * t).exp()).collect();
        for analytic in [true, false] {
            let p = ExpFit {
                t: t.clone(),
                y: y.clone(),
                analytic,
            };
            let rep =
                levenberg_marquardt(&p, DVector::from_vec(vec![1.0, 0.0]), &LmParams::default())
                    .unwrap();
            assert!((rep.x[0] - 2.5).abs() < 1e-6, "{:?}", rep.x);
            assert!((rep.x[1] + 1.3).abs() < 1e-6, "{:?}", rep.x);
            assert!(rep.final_cost < 1e-12 && rep.final_cost < rep.initial_cost);
        }
    }

    #[test]
    fn rosenbrock_converges_to_its_minimum() {
        struct Rosen;
        impl LeastSquares for Rosen {
            fn residual_count(&self) -> usize {
                2
            }
            fn residuals(&self, x: &DVector<f64>, out: &mut DVector<f64>) {
                out[0] = 10.0 * (x[1] - x[0] * x[0]);
                out[1] = 1.0 - x[0];
            }
        }
        let params = LmParams {
            max_iterations: 500,
            ..LmParams::default()
        };
        let rep = levenberg_marquardt(&Rosen, DVector::from_vec(vec![-1.2, 1.0]), &params).unwrap();
        assert!(
            (rep.x[0] - 1.0).abs() < 1e-5 && (rep.x[1] - 1.0).abs() < 1e-5,
            "{:?}",
            rep.x
        );
    }

    #[test]
    fn underdetermined_problems_and_bad_params_are_rejected() {
        let p = ExpFit {
            t: vec![0.0],
            y: vec![1.0],
            analytic: true,
        };
        assert!(
            levenberg_marquardt(&p, DVector::from_vec(vec![1.0, 0.0]), &LmParams::default())
                .is_err()
        );
        let bad = LmParams {
            max_iterations: 0,
            ..LmParams::default()
        };
        let p2 = ExpFit {
            t: vec![0.0, 1.0],
            y: vec![1.0, 2.0],
            analytic: true,
        };
        assert!(levenberg_marquardt(&p2, DVector::from_vec(vec![1.0, 0.0]), &bad).is_err());
    }
}
