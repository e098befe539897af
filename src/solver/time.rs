//! Implicit time stepping for monolithic systems: backward Euler with adaptive step size and a
//! test for the stationary limit (DESIGN §2.9).
//!
//! The driver [`run`] knows nothing about the discretization: a [`TimeProblem`] solves one
//! step `t → t + k` from the old state (the time-discrete system, e.g. the Fully Eulerian kernel
//! with its [`crate::physics::fully_eulerian::TimeTerms`], solved by Newton's method), measures
//! the change of the state, evaluates monitored functionals, and may replace the
//! discretization after an accepted step (interface-following remeshing with a transfer of the
//! state), so the vector length may change between steps.
//!
//! # Step size control
//! A failed step (any error of [`TimeProblem::solve_step`], typically a Newton failure) is
//! repeated with `k ← shrink · k`; below [`TimeSettings::k_min`] the error is returned. A step
//! that needed at most [`TimeSettings::easy_iterations`] Newton iterations lets the next step
//! grow, `k ← min(grow · k, k_max)`; the problem may cap the next step
//! ([`TimeProblem::max_next_step`], e.g. by the interface motion per step). This is a robustness control (pseudo-time), not an
//! error-based one: for transient accuracy add an error estimator.
//!
//! # Stationary limit
//! After step `n` the rate `‖U^n − U^{n−1}‖ / k` ([`TimeProblem::change`]) and the relative
//! change of every monitored value `|m^n − m^{n−1}| / max(|m^n|, monitor_floor)` are computed.
//! The run is *stationary* when, for [`TimeSettings::settled_steps`] consecutive steps, the
//! data no longer change ([`TimeProblem::data_changing`]), the rate is at most
//! [`TimeSettings::stationary_tol`], every monitor changed by at most
//! [`TimeSettings::monitor_tol`], the step was at least [`TimeSettings::settle_min_k`] long,
//! and the discretization was not replaced.
//!
//! Why the step length: near the limit a backward-Euler step of length `k` moves an
//! undamped mode of frequency `ω` with error `δ` by about `k²ω²δ` (for `kω ≪ 1`), so both
//! the rate (`≈ kω²δ`) and the monitors' change vanish with `k` and short steps look settled
//! however far the state is from its limit. Measured (csm-1, g = 2, level 4, started from the
//! level-3 limit with `k0` = 0.05 s): "stationary" after 3 steps at u_y(A) = −65.780e-3, while
//! the limit reached with 2 s steps is −65.999e-3. Pseudo-time paths therefore settle only at
//! their largest step.
//!
//! Only backward Euler is implemented: for pseudo-time stepping to a steady state its strong
//! damping of oscillations (amplification `|1/(1 + iωk)|` for an undamped mode `ω`) is what is
//! wanted; a θ-scheme needs the old spatial residual on the old domain and is left for the
//! transient problems.

use crate::error::{Error, Result};

/// What one step's solve reports.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StepSolve {
    /// Newton iterations (summed over inner iterations, if any).
    pub newton_iterations: usize,
    /// Final residual norm.
    pub final_residual: f64,
}

/// A time-dependent problem for [`run`].
pub trait TimeProblem {
    /// Solves the step from `t` to `t + k`: `x_old = U^{n-1}`; `x` enters as the initial guess
    /// (a copy of `x_old`) and leaves as `U^n`.
    ///
    /// # Errors
    /// Any failure; the driver retries with a smaller step.
    fn solve_step(&mut self, t: f64, k: f64, x_old: &[f64], x: &mut Vec<f64>) -> Result<StepSolve>;
    /// The change `‖U^n − U^{n−1}‖` in the problem's norm (both on the current discretization).
    fn change(&self, x_old: &[f64], x: &[f64]) -> f64;
    /// Monitored values (e.g. a point deformation); NaN if not available.
    fn monitor(&self, x: &[f64]) -> Vec<f64>;
    /// Called after accepted step `n` at time `t`; may replace the discretization and transfer
    /// `x` to it. Returns whether it did.
    ///
    /// # Errors
    /// If the new discretization cannot be built.
    fn after_step(&mut self, n: usize, t: f64, x: &mut Vec<f64>) -> Result<bool>;
    /// Whether the data (loads, boundary values) still change after time `t`.
    fn data_changing(&self, t: f64) -> bool;
    /// Number of unknowns of the current discretization.
    fn n_dofs(&self) -> usize;
    /// An upper bound for the next step size after the accepted step `x_old → x` of size `k`
    /// (e.g. a limit on the interface motion per step); default: none.
    fn max_next_step(&self, _k: f64, _x_old: &[f64], _x: &[f64]) -> f64 {
        f64::INFINITY
    }
}

/// Settings of [`run`].
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct TimeSettings {
    /// Initial step size.
    pub k0: f64,
    /// Smallest step size before giving up.
    pub k_min: f64,
    /// Largest step size.
    pub k_max: f64,
    /// Growth factor after an easy step.
    pub grow: f64,
    /// Reduction factor after a failed step.
    pub shrink: f64,
    /// A step with at most this many Newton iterations is easy.
    pub easy_iterations: usize,
    /// A step whose Newton solve needed more iterations than this is rejected and retried with
    /// a smaller step, like a failed one. Why: a solve that converges only after many damped
    /// iterations may have found another solution of the step's nonlinear system (measured,
    /// csm-1 g = 4: a 22-iteration step moved the bar's tip *up* by 2.3 mm during the load
    /// ramp, and the next step could not be solved at any step size).
    pub max_accepted_iterations: usize,
    /// Final time (the run stops there even if not stationary).
    pub t_end: f64,
    /// Maximum number of accepted steps.
    pub max_steps: usize,
    /// Stationary when `‖U^n − U^{n−1}‖ / k` is at most this (units of the state per second).
    pub stationary_tol: f64,
    /// ... and every monitor changed by at most this, relative.
    pub monitor_tol: f64,
    /// Floor of the monitors' magnitude in the relative change.
    pub monitor_floor: f64,
    /// ... for this many consecutive steps.
    pub settled_steps: usize,
    /// ... each at least this long (a shorter step never counts as settled; see the module
    /// documentation). 0: any step.
    #[serde(default)]
    pub settle_min_k: f64,
}

impl Default for TimeSettings {
    fn default() -> Self {
        Self {
            k0: 0.05,
            k_min: 1e-4,
            k_max: 1.0,
            grow: 1.5,
            shrink: 0.5,
            easy_iterations: 5,
            max_accepted_iterations: usize::MAX,
            t_end: 100.0,
            max_steps: 400,
            stationary_tol: 1e-4,
            monitor_tol: 1e-4,
            monitor_floor: 1e-6,
            settled_steps: 3,
            settle_min_k: 0.0,
        }
    }
}

/// One accepted step.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct StepRecord {
    /// Step number (1-based).
    pub step: usize,
    /// Time at the end of the step.
    pub t: f64,
    /// Step size.
    pub k: f64,
    /// Failed attempts before this step was accepted.
    pub rejected: usize,
    /// Their errors (shortened).
    pub failures: Vec<String>,
    /// Newton iterations.
    pub newton_iterations: usize,
    /// Final residual norm.
    pub final_residual: f64,
    /// `‖U^n − U^{n−1}‖ / k`.
    pub rate: f64,
    /// Monitored values after the step.
    pub monitor: Vec<f64>,
    /// Whether the discretization was replaced after the step.
    pub remeshed: bool,
    /// Unknowns during the step.
    pub n_dofs: usize,
    /// Seconds for the step (including failed attempts and remeshing).
    pub seconds: f64,
}

/// What [`run`] did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct TimeReport {
    /// The accepted steps.
    pub steps: Vec<StepRecord>,
    /// Total failed attempts.
    pub rejected: usize,
    /// Whether the stationary test was met.
    pub stationary: bool,
    /// Final time.
    pub t: f64,
}

/// Backward-Euler time stepping of `problem` from `x` (`U^0`, replaced by the final state)
/// at time 0; `on_step` sees every accepted step as it is computed.
///
/// # Errors
/// The last step's error when the step size falls below `k_min`; errors of
/// [`TimeProblem::after_step`].
pub fn run(
    problem: &mut dyn TimeProblem,
    x: &mut Vec<f64>,
    settings: &TimeSettings,
    on_step: &mut dyn FnMut(&StepRecord),
) -> Result<TimeReport> {
    let mut report = TimeReport::default();
    let mut t = 0.0f64;
    let mut k = settings.k0;
    let mut settled = 0usize;
    let mut rejected_here = 0usize;
    let mut failures = Vec::new();
    let mut t_step = std::time::Instant::now();
    while report.steps.len() < settings.max_steps && t < settings.t_end * (1.0 - 1e-12) {
        let k_step = k.min(settings.t_end - t);
        let m_old = problem.monitor(x);
        let mut xn = x.clone();
        let attempt = problem.solve_step(t, k_step, x, &mut xn).and_then(|s| {
            if s.newton_iterations > settings.max_accepted_iterations {
                Err(Error::NewtonFailed {
                    iterations: s.newton_iterations,
                    reason: format!(
                        "needed more than the {} iterations a step may take (step rejected)",
                        settings.max_accepted_iterations
                    ),
                    history: vec![s.final_residual],
                })
            } else {
                Ok(s)
            }
        });
        let solved = match attempt {
            Ok(s) => s,
            Err(e) => {
                report.rejected += 1;
                rejected_here += 1;
                failures.push(format!("k = {k_step:.3e}: {e}").chars().take(400).collect());
                k = settings.shrink * k_step;
                if k < settings.k_min {
                    return Err(Error::NewtonFailed {
                        iterations: 0,
                        reason: format!(
                            "time step {} at t = {t:.4}: step size below k_min = {:e} ({e})",
                            report.steps.len() + 1,
                            settings.k_min
                        ),
                        history: report.steps.iter().map(|s| s.rate).collect(),
                    });
                }
                continue;
            }
        };
        let rate = problem.change(x, &xn) / k_step;
        let k_limit = problem.max_next_step(k_step, x, &xn);
        let m_new = problem.monitor(&xn);
        let monitor_ok = m_new.iter().zip(&m_old).all(|(a, b)| {
            (a - b).abs() <= settings.monitor_tol * a.abs().max(settings.monitor_floor)
        });
        let n_dofs = problem.n_dofs();
        t += k_step;
        *x = xn;
        let n = report.steps.len() + 1;
        let remeshed = problem.after_step(n, t, x)?;
        let rec = StepRecord {
            step: n,
            t,
            k: k_step,
            rejected: rejected_here,
            failures: std::mem::take(&mut failures),
            newton_iterations: solved.newton_iterations,
            final_residual: solved.final_residual,
            rate,
            monitor: m_new,
            remeshed,
            n_dofs,
            seconds: t_step.elapsed().as_secs_f64(),
        };
        on_step(&rec);
        report.steps.push(rec);
        t_step = std::time::Instant::now();
        rejected_here = 0;
        report.t = t;
        let long_enough = k_step >= settings.settle_min_k * (1.0 - 1e-9);
        if !problem.data_changing(t)
            && rate <= settings.stationary_tol
            && monitor_ok
            && long_enough
            && !remeshed
        {
            settled += 1;
        } else {
            settled = 0;
        }
        if settled >= settings.settled_steps {
            report.stationary = true;
            return Ok(report);
        }
        if solved.newton_iterations <= settings.easy_iterations {
            k = (settings.grow * k_step).min(settings.k_max);
        } else {
            k = k_step;
        }
        k = k.min(k_limit).max(settings.k_min);
    }
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A damped oscillator `x'' + c x' + ω² x = f` as a first-order system `(x, y = x')`,
    /// backward Euler solved exactly: the stationary limit is `x = f/ω²`.
    struct Oscillator {
        omega: f64,
        c: f64,
        f: f64,
        fail_above: f64,
        /// Steps larger than this report 20 Newton iterations (else 1).
        slow_above: f64,
    }

    impl TimeProblem for Oscillator {
        fn solve_step(
            &mut self,
            _t: f64,
            k: f64,
            old: &[f64],
            x: &mut Vec<f64>,
        ) -> Result<StepSolve> {
            if k > self.fail_above {
                return Err(Error::NewtonFailed {
                    iterations: 1,
                    reason: "too large".into(),
                    history: vec![],
                });
            }
            // x = x0 + k y, y = y0 + k (f - c y - ω² x).
            let w2 = self.omega * self.omega;
            let y = (old[1] + k * (self.f - w2 * old[0])) / (1.0 + k * self.c + k * k * w2);
            x[0] = old[0] + k * y;
            x[1] = y;
            Ok(StepSolve {
                newton_iterations: if k > self.slow_above { 20 } else { 1 },
                final_residual: 0.0,
            })
        }
        fn change(&self, a: &[f64], b: &[f64]) -> f64 {
            (a[0] - b[0]).abs()
        }
        fn monitor(&self, x: &[f64]) -> Vec<f64> {
            vec![x[0]]
        }
        fn after_step(&mut self, _n: usize, _t: f64, _x: &mut Vec<f64>) -> Result<bool> {
            Ok(false)
        }
        fn data_changing(&self, _t: f64) -> bool {
            false
        }
        fn n_dofs(&self) -> usize {
            2
        }
    }

    #[test]
    fn reaches_the_stationary_limit_of_an_undamped_oscillator() {
        let mut p = Oscillator {
            omega: 2.0 * std::f64::consts::PI,
            c: 0.0,
            f: 3.0,
            fail_above: 0.3,
            slow_above: f64::INFINITY,
        };
        let mut x = vec![0.0, 0.0];
        let s = TimeSettings {
            k0: 0.05,
            k_max: 2.0,
            stationary_tol: 1e-8,
            monitor_tol: 1e-8,
            ..Default::default()
        };
        let rep = run(&mut p, &mut x, &s, &mut |_| {}).unwrap();
        assert!(rep.stationary);
        assert!(rep.rejected > 0, "steps above 0.3 fail and are retried");
        let exact = 3.0 / (p.omega * p.omega);
        assert!((x[0] - exact).abs() < 1e-7 * exact, "{} vs {exact}", x[0]);
        assert!(rep.steps.iter().all(|s| s.k <= 0.3));
    }

    /// Started next to its limit with short steps, the rate and monitor test alone stops at
    /// the start; with `settle_min_k = k_max` the run goes on to the limit.
    #[test]
    fn short_steps_do_not_count_as_settled_with_a_minimum_step() {
        let run_with = |settle_min_k: f64| {
            let mut p = Oscillator {
                omega: 2.0 * std::f64::consts::PI,
                c: 0.0,
                f: 3.0,
                fail_above: f64::INFINITY,
                slow_above: f64::INFINITY,
            };
            let exact = 3.0 / (p.omega * p.omega);
            let mut x = vec![exact * (1.0 - 1e-3), 0.0];
            let s = TimeSettings {
                k0: 1e-4,
                k_max: 2.0,
                grow: 1.5,
                stationary_tol: 1e-5,
                monitor_tol: 1e-5,
                settle_min_k,
                ..Default::default()
            };
            let rep = run(&mut p, &mut x, &s, &mut |_| {}).unwrap();
            assert!(rep.stationary);
            ((x[0] - exact).abs() / exact, rep.steps.len())
        };
        let (early, n_early) = run_with(0.0);
        let (limit, n_limit) = run_with(2.0);
        assert!(
            early > 5e-4,
            "stops near the start: error {early:e} after {n_early} steps"
        );
        assert!(
            limit < 1e-6,
            "reaches the limit: error {limit:e} after {n_limit} steps"
        );
    }

    #[test]
    fn steps_needing_too_many_newton_iterations_are_retried_smaller() {
        let run_with = |max_accepted_iterations: usize| {
            let mut p = Oscillator {
                omega: 2.0 * std::f64::consts::PI,
                c: 1.0,
                f: 3.0,
                fail_above: f64::INFINITY,
                slow_above: 0.2,
            };
            let mut x = vec![0.0, 0.0];
            let s = TimeSettings {
                k0: 0.05,
                k_max: 2.0,
                easy_iterations: 5,
                max_accepted_iterations,
                stationary_tol: 1e-8,
                monitor_tol: 1e-8,
                ..Default::default()
            };
            run(&mut p, &mut x, &s, &mut |_| {}).unwrap()
        };
        let free = run_with(usize::MAX);
        assert!(
            free.steps.iter().any(|s| s.k > 0.2),
            "without the limit large steps are taken"
        );
        let limited = run_with(10);
        assert!(limited.stationary);
        assert!(limited.rejected > 0);
        assert!(limited
            .steps
            .iter()
            .all(|s| s.k <= 0.2 && s.newton_iterations <= 10));
    }
}
