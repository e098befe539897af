//! Damped Newton's method with a backtracking line search on the residual norm.
//!
//! The iterate satisfies the real constraints (Dirichlet data, hanging nodes); updates satisfy
//! the homogeneous ones. Each iteration assembles the Jacobian and residual, refactorizes the
//! matrix (reusing the symbolic analysis of the pattern), solves, and backtracks the step until
//! the residual norm decreases. Every iteration is reported; a failure returns the residual
//! history.

use super::direct::LinearSolver;
use super::sparse::SparseMatrix;
use crate::error::{Error, Result};
use crate::fe::AffineConstraints;
use std::cell::RefCell;
use std::time::Instant;

thread_local! {
    static OBSERVER: RefCell<Option<Box<dyn Fn(usize, f64)>>> = const { RefCell::new(None) };
}

/// Installs (or with `None` removes) an observer of the Newton iterations run on this thread:
/// after every accepted iteration of [`solve`] and [`solve_natural`] it is called with the
/// iteration number (from 1) and the new residual norm. For progress displays (the CLI's
/// bars); it cannot change the iteration. Thread-local, so concurrent solves on other threads
/// (e.g. tests) do not report to it.
pub fn set_iteration_observer(observer: Option<Box<dyn Fn(usize, f64)>>) {
    OBSERVER.with(|o| *o.borrow_mut() = observer);
}

fn notify(iteration: usize, residual: f64) {
    OBSERVER.with(|o| {
        if let Some(f) = o.borrow().as_ref() {
            f(iteration, residual);
        }
    });
}

/// A nonlinear system `R(x) = 0` on a fixed dof set.
pub trait NonlinearSystem {
    /// Residual at `x`; constrained entries zero.
    ///
    /// # Errors
    /// If the residual cannot be evaluated (e.g. an inverted solid deformation).
    fn residual(&self, x: &[f64], r: &mut [f64]) -> Result<()>;
    /// Jacobian and residual at `x`; constrained rows and columns decoupled.
    ///
    /// # Errors
    /// As [`Self::residual`].
    fn jacobian(&self, x: &[f64], a: &mut SparseMatrix, r: &mut [f64]) -> Result<()>;
    /// Homogeneous constraints of the updates.
    fn update_constraints(&self) -> &AffineConstraints;
    /// A zero matrix on the system's pattern.
    fn new_matrix(&self) -> SparseMatrix;
}

/// Settings of Newton's method.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NewtonSettings {
    /// Stop when `‖R‖ <= abs_tol`.
    pub abs_tol: f64,
    /// Stop when `‖R‖ <= rel_tol ‖R_0‖`.
    pub rel_tol: f64,
    /// Maximum number of iterations.
    pub max_iterations: usize,
    /// Maximum number of step halvings per iteration.
    pub max_backtracks: usize,
    /// Print one line per iteration to stderr.
    pub verbose: bool,
}

impl Default for NewtonSettings {
    fn default() -> Self {
        Self {
            abs_tol: 1e-10,
            rel_tol: 1e-12,
            max_iterations: 30,
            max_backtracks: 8,
            verbose: false,
        }
    }
}

/// One Newton iteration.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct NewtonStep {
    /// Residual norm before the step.
    pub residual: f64,
    /// Accepted step length.
    pub step_length: f64,
    /// Seconds spent assembling.
    pub t_assembly: f64,
    /// Seconds spent factorizing.
    pub t_factorization: f64,
    /// Seconds spent in triangular solves (or iterative solves).
    pub t_solve: f64,
    /// Iterations of an iterative linear solver for this step's Newton direction (e.g.
    /// GMRES), `None` for a direct solver.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub linear_iterations: Option<usize>,
}

/// What Newton's method did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct NewtonReport {
    /// The iterations.
    pub steps: Vec<NewtonStep>,
    /// Final residual norm.
    pub final_residual: f64,
    /// The linear solver's name ([`LinearSolver::name`]).
    pub linear_solver: String,
}

impl NewtonReport {
    /// Number of iterations (linear solves).
    pub fn iterations(&self) -> usize {
        self.steps.len()
    }
    /// Residual norms, first to last.
    pub fn history(&self) -> Vec<f64> {
        let mut h: Vec<f64> = self.steps.iter().map(|s| s.residual).collect();
        h.push(self.final_residual);
        h
    }
    /// Iterations of the iterative linear solver per Newton step (empty for a direct solver).
    pub fn linear_iterations(&self) -> Vec<usize> {
        self.steps
            .iter()
            .filter_map(|s| s.linear_iterations)
            .collect()
    }
    /// Total seconds in assembly, factorization and solves.
    pub fn times(&self) -> (f64, f64, f64) {
        self.steps.iter().fold((0.0, 0.0, 0.0), |t, s| {
            (t.0 + s.t_assembly, t.1 + s.t_factorization, t.2 + s.t_solve)
        })
    }
}

/// A Newton direction and what it cost.
struct Direction {
    dx: Vec<f64>,
    t_assembly: f64,
    t_factorization: f64,
    t_solve: f64,
    /// Iterations of an iterative linear solver.
    linear_iterations: Option<usize>,
}

/// One Newton direction: assembles the Jacobian and residual at `x`, refactorizes (for an
/// iterative solver: sets up its preconditioner at `x`) and solves `J dx = -R`, distributes
/// the homogeneous constraints.
fn newton_direction(
    system: &dyn NonlinearSystem,
    x: &[f64],
    a: &mut SparseMatrix,
    r: &mut [f64],
    solver: &mut dyn LinearSolver,
) -> Result<Direction> {
    let t0 = Instant::now();
    system.jacobian(x, a, r)?;
    let t_assembly = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    solver.set_linearization_point(x);
    solver.factorize(a)?;
    let t_factorization = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let mut dx: Vec<f64> = r.iter().map(|v| -v).collect();
    solver.solve_in_place(&mut dx)?;
    let linear_iterations = solver.last_iterations();
    system.update_constraints().distribute(&mut dx);
    Ok(Direction {
        dx,
        t_assembly,
        t_factorization,
        t_solve: t2.elapsed().as_secs_f64(),
        linear_iterations,
    })
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// Solves `R(x) = 0` starting from `x` (which must satisfy the constraints).
///
/// # Errors
/// [`Error::NewtonFailed`] with the residual history if the iteration limit is reached, the
/// line search finds no decrease, or the residual is not finite; linear solver errors as they
/// come.
pub fn solve(
    system: &dyn NonlinearSystem,
    x: &mut [f64],
    solver: &mut dyn LinearSolver,
    settings: &NewtonSettings,
) -> Result<NewtonReport> {
    let n = x.len();
    let mut a = system.new_matrix();
    let mut r = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut r_trial = vec![0.0; n];
    let mut report = NewtonReport {
        linear_solver: solver.name().to_string(),
        ..Default::default()
    };
    system.residual(x, &mut r)?;
    let mut res = norm(&r);
    let res0 = res;
    let fail = |report: &NewtonReport, res: f64, reason: String| Error::NewtonFailed {
        iterations: report.steps.len(),
        reason,
        history: {
            let mut h = report.history();
            h.pop();
            h.push(res);
            h
        },
    };
    loop {
        if !res.is_finite() {
            return Err(fail(&report, res, "residual is not finite".into()));
        }
        if res <= settings.abs_tol || res <= settings.rel_tol * res0 {
            report.final_residual = res;
            return Ok(report);
        }
        if report.steps.len() >= settings.max_iterations {
            return Err(fail(
                &report,
                res,
                format!(
                    "no convergence within {} iterations",
                    settings.max_iterations
                ),
            ));
        }
        let Direction {
            dx,
            t_assembly,
            t_factorization,
            t_solve,
            linear_iterations,
        } = newton_direction(system, x, &mut a, &mut r, solver)?;
        // Backtracking.
        let mut lambda = 1.0;
        let mut accepted = None;
        for _ in 0..=settings.max_backtracks {
            for i in 0..n {
                trial[i] = x[i] + lambda * dx[i];
            }
            let ok = system.residual(&trial, &mut r_trial).is_ok();
            let rt = if ok { norm(&r_trial) } else { f64::INFINITY };
            if rt.is_finite() && rt < (1.0 - 1e-4 * lambda) * res {
                accepted = Some(rt);
                break;
            }
            lambda *= 0.5;
        }
        let Some(rt) = accepted else {
            return Err(fail(
                &report,
                res,
                "line search found no decrease of the residual".into(),
            ));
        };
        if settings.verbose {
            eprintln!(
                "  newton {:2}: |R| = {:.3e} -> {:.3e} (step {:.3})",
                report.steps.len(),
                res,
                rt,
                lambda
            );
        }
        notify(report.steps.len() + 1, rt);
        report.steps.push(NewtonStep {
            residual: res,
            step_length: lambda,
            t_assembly,
            t_factorization,
            t_solve,
            linear_iterations,
        });
        x.copy_from_slice(&trial);
        std::mem::swap(&mut r, &mut r_trial);
        res = rt;
    }
}

/// A nonlinear system given by a patch kernel on an assembler.
pub struct AssembledSystem<'a, K: crate::assembly::PatchKernel> {
    /// The assembler (mesh, dofs, pattern, colouring).
    pub assembler: &'a crate::assembly::Assembler<'a>,
    /// The kernel computing local residuals and Jacobians.
    pub kernel: &'a K,
    /// Homogeneous constraints of the updates.
    pub constraints: AffineConstraints,
}

impl<'a, K: crate::assembly::PatchKernel> AssembledSystem<'a, K> {
    /// The system of `kernel` with the homogeneous version of `constraints` for the updates.
    pub fn new(
        assembler: &'a crate::assembly::Assembler<'a>,
        kernel: &'a K,
        constraints: &AffineConstraints,
    ) -> Self {
        Self {
            assembler,
            kernel,
            constraints: constraints.homogenized(),
        }
    }
}

impl<K: crate::assembly::PatchKernel> NonlinearSystem for AssembledSystem<'_, K> {
    fn residual(&self, x: &[f64], r: &mut [f64]) -> Result<()> {
        self.assembler
            .assemble_vector(self.kernel, &self.constraints, Some(x), r, false);
        Ok(())
    }
    fn jacobian(&self, x: &[f64], a: &mut SparseMatrix, r: &mut [f64]) -> Result<()> {
        self.assembler
            .assemble_system(self.kernel, &self.constraints, Some(x), a, r, false);
        Ok(())
    }
    fn update_constraints(&self) -> &AffineConstraints {
        &self.constraints
    }
    fn new_matrix(&self) -> SparseMatrix {
        self.assembler.new_matrix()
    }
}

/// Per-field scaled Euclidean norm `sqrt(Σ_{f in mask} (|d_f| / s_f)^2)`, fields interleaved.
fn masked_scaled_norm(d: &[f64], scale: &[f64], mask: &[bool]) -> f64 {
    let nf = mask.len();
    let mut s = vec![0.0; nf];
    for (i, v) in d.iter().enumerate() {
        s[i % nf] += v * v;
    }
    (0..nf)
        .filter(|&f| mask[f])
        .map(|f| s[f] / (scale[f] * scale[f]))
        .sum::<f64>()
        .sqrt()
}

/// Damped Newton's method with Deuflhard's *natural monotonicity test* (affine covariant):
/// a step `x + λ Δx` is accepted when the simplified correction `Δx̄ = -A(x)^{-1} R(x + λΔx)`
/// (same factors) satisfies `‖Δx̄‖ ≤ (1 - λ/4) ‖Δx‖`; otherwise `λ` is halved. The damping
/// of the next iteration starts at `min(1, 2λ)`.
///
/// The norm is the per-field scaled Euclidean norm over the fields with `field_mask[f]`
/// (dofs interleaved, `field_mask.len()` fields), `s_f = max(‖x_f‖_∞, ‖Δx_f‖_∞, 1e-12)` fixed
/// per iteration. Convergence: `‖R‖ ≤ max(abs_tol, rel_tol ‖R_0‖)`.
///
/// Where it beats [`solve`]: when a good Newton step leaves a residual that is large in the
/// Euclidean norm but has a small correction `A^{-1}R` (stiff, badly scaled rows, e.g. the
/// geometric nonlinearity of a thin elastic bar), see `problems::csm`.
///
/// # Errors
/// [`Error::NewtonFailed`] when the iteration limit is hit, `λ` falls below
/// `2^{-max_backtracks}`, or the residual is not finite; linear solver errors.
pub fn solve_natural(
    system: &dyn NonlinearSystem,
    x: &mut [f64],
    solver: &mut dyn LinearSolver,
    settings: &NewtonSettings,
    field_mask: &[bool],
) -> Result<NewtonReport> {
    let n = x.len();
    let nf = field_mask.len().max(1);
    let mut a = system.new_matrix();
    let mut r = vec![0.0; n];
    let mut trial = vec![0.0; n];
    let mut r_trial = vec![0.0; n];
    let mut report = NewtonReport {
        linear_solver: solver.name().to_string(),
        ..Default::default()
    };
    system.residual(x, &mut r)?;
    let mut res = norm(&r);
    let res0 = res;
    let fail = |report: &NewtonReport, res: f64, reason: String| {
        let mut history = report.history();
        history.pop();
        history.push(res);
        Error::NewtonFailed {
            iterations: report.steps.len(),
            reason,
            history,
        }
    };
    let lambda_min = 0.5f64.powi(settings.max_backtracks as i32);
    let mut lambda = 1.0f64;
    loop {
        if !res.is_finite() {
            return Err(fail(&report, res, "residual is not finite".into()));
        }
        if res <= settings.abs_tol.max(settings.rel_tol * res0) {
            report.final_residual = res;
            return Ok(report);
        }
        if report.steps.len() >= settings.max_iterations {
            return Err(fail(
                &report,
                res,
                format!(
                    "no convergence within {} iterations",
                    settings.max_iterations
                ),
            ));
        }
        let Direction {
            dx,
            t_assembly,
            t_factorization,
            mut t_solve,
            linear_iterations,
        } = newton_direction(system, x, &mut a, &mut r, solver)?;
        let mut scale = vec![1e-12f64; nf];
        for i in 0..n {
            let f = i % nf;
            scale[f] = scale[f].max(x[i].abs()).max(dx[i].abs());
        }
        let dx_norm = masked_scaled_norm(&dx, &scale, field_mask);
        lambda = (2.0 * lambda).min(1.0);
        let accepted = loop {
            for i in 0..n {
                trial[i] = x[i] + lambda * dx[i];
            }
            let ok = system.residual(&trial, &mut r_trial).is_ok();
            let rt = if ok { norm(&r_trial) } else { f64::INFINITY };
            if rt.is_finite() {
                let t3 = Instant::now();
                let mut dbar: Vec<f64> = r_trial.iter().map(|v| -v).collect();
                solver.solve_in_place(&mut dbar)?;
                system.update_constraints().distribute(&mut dbar);
                t_solve += t3.elapsed().as_secs_f64();
                let theta = masked_scaled_norm(&dbar, &scale, field_mask) / dx_norm.max(1e-300);
                if theta <= 1.0 - 0.25 * lambda {
                    break Some(rt);
                }
            }
            lambda *= 0.5;
            if lambda < lambda_min {
                break None;
            }
        };
        let Some(rt) = accepted else {
            return Err(fail(
                &report,
                res,
                "natural monotonicity test failed at the smallest damping".into(),
            ));
        };
        if settings.verbose {
            eprintln!(
                "  newton {:2}: |R| = {:.3e} -> {:.3e} (step {:.3}, |dx|_s = {:.2e})",
                report.steps.len(),
                res,
                rt,
                lambda,
                dx_norm
            );
        }
        notify(report.steps.len() + 1, rt);
        report.steps.push(NewtonStep {
            residual: res,
            step_length: lambda,
            t_assembly,
            t_factorization,
            t_solve,
            linear_iterations,
        });
        x.copy_from_slice(&trial);
        std::mem::swap(&mut r, &mut r_trial);
        res = rt;
    }
}
