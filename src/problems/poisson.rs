//! Poisson with a manufactured solution: the verification problem of the mesh, elements,
//! constraints, assembly and solver.

use crate::assembly::{norms, Assembler};
use crate::error::Result;
use crate::fe::{AffineConstraints, DofHandler, FeQ};
use crate::mesh::QuadMesh;
use crate::physics::poisson::Poisson;
use crate::solver::direct::{DirectSolver, LinearSolver};
use std::time::Instant;

/// The manufactured solution `u = sin(πx) cos(πy) + x² y` and its gradient.
pub fn exact(x: [f64; 2]) -> (f64, [f64; 2]) {
    use std::f64::consts::PI;
    let (s, c) = ((PI * x[0]).sin(), (PI * x[1]).cos());
    let u = s * c + x[0] * x[0] * x[1];
    let g = [
        PI * (PI * x[0]).cos() * c + 2.0 * x[0] * x[1],
        -PI * s * (PI * x[1]).sin() + x[0] * x[0],
    ];
    (u, g)
}

/// `f = -Δu` for [`exact`].
pub fn rhs(x: [f64; 2]) -> f64 {
    use std::f64::consts::PI;
    2.0 * PI * PI * (PI * x[0]).sin() * (PI * x[1]).cos() - 2.0 * x[1]
}

/// Timings (seconds) and results of one Poisson solve.
#[derive(Clone, Debug, Default)]
pub struct PoissonRun {
    /// Number of dofs.
    pub n_dofs: usize,
    /// Number of active cells.
    pub n_cells: usize,
    /// Number of hanging nodes.
    pub n_hanging: usize,
    /// Largest cell diameter.
    pub h_max: f64,
    /// `‖u - u_h‖_{L2}`.
    pub l2: f64,
    /// `‖∇(u - u_h)‖_{L2}`.
    pub h1: f64,
    /// Area of the discrete domain.
    pub area: f64,
    /// Dof numbering, constraints and sparsity pattern.
    pub t_setup: f64,
    /// Matrix and right-hand side assembly.
    pub t_assembly: f64,
    /// Symbolic factorization.
    pub t_symbolic: f64,
    /// Numeric factorization.
    pub t_numeric: f64,
    /// Triangular solves.
    pub t_solve: f64,
    /// Number of matrix nonzeros.
    pub n_nonzeros: usize,
}

/// Solves `-Δu = f` with `u = exact` on the whole boundary and measures the errors.
///
/// # Errors
/// If the linear solver fails.
pub fn solve(mesh: &QuadMesh, fe: FeQ) -> Result<(PoissonRun, DofHandler, Vec<f64>)> {
    let t0 = Instant::now();
    let dofs = DofHandler::new(mesh, fe, 1);
    let mut constraints = AffineConstraints::hanging_nodes(&dofs);
    let ids: Vec<u8> = (0..=254).collect();
    constraints.add_dirichlet(&dofs, &ids, 0, |x| exact(x).0);
    constraints.close();
    let assembler = Assembler::new(&dofs);
    let t_setup = t0.elapsed().as_secs_f64();
    let t1 = Instant::now();
    let kernel = Poisson { fe, f: rhs };
    let mut a = assembler.new_matrix();
    let mut b = vec![0.0; dofs.n_dofs()];
    assembler.assemble_system(&kernel, &constraints, None, &mut a, &mut b, true);
    let t_assembly = t1.elapsed().as_secs_f64();
    let mut solver = DirectSolver::new();
    solver.factorize(&a)?;
    let t2 = Instant::now();
    solver.solve_in_place(&mut b)?;
    let t_solve = t2.elapsed().as_secs_f64();
    constraints.distribute(&mut b);
    let e = norms::errors(&dofs, &b, 0, exact, fe.degree() + 3);
    let area = norms::integrate(&dofs, |_| 1.0, 2);
    let run = PoissonRun {
        n_dofs: dofs.n_dofs(),
        n_cells: mesh.n_active_cells(),
        n_hanging: dofs.hanging_nodes().len(),
        h_max: mesh.h_max(),
        l2: e.l2,
        h1: e.h1_semi,
        area,
        t_setup,
        t_assembly,
        t_symbolic: solver.last_symbolic_seconds(),
        t_numeric: solver.last_numeric_seconds(),
        t_solve,
        n_nonzeros: a.pattern().n_nonzeros(),
    };
    Ok((run, dofs, b))
}

/// `(x_k, |y_k − y_{k+1}|)` for neighbouring points `(x_k, y_k)` of a mesh sequence (`x` the
/// coarser mesh's size): the differences of a self-convergence study.
pub fn consecutive_differences(points: &[(f64, f64)]) -> Vec<(f64, f64)> {
    points
        .windows(2)
        .map(|w| (w[0].0, (w[0].1 - w[1].1).abs()))
        .collect()
}

/// The slope between neighbouring points in log-log, `log(y_k / y_{k+1}) / log(x_k / x_{k+1})`:
/// the observed order of errors (or differences) `y` against mesh sizes `x`.
pub fn neighbour_rates(points: &[(f64, f64)]) -> Vec<f64> {
    points
        .windows(2)
        .map(|w| (w[0].1 / w[1].1).ln() / (w[0].0 / w[1].0).ln())
        .collect()
}

/// Least-squares slope of `log y` against `log x` over the given points.
pub fn fitted_rate(points: &[(f64, f64)]) -> f64 {
    let n = points.len() as f64;
    let (lx, ly): (Vec<f64>, Vec<f64>) = points.iter().map(|&(x, y)| (x.ln(), y.ln())).unzip();
    let mx = lx.iter().sum::<f64>() / n;
    let my = ly.iter().sum::<f64>() / n;
    let sxy: f64 = lx.iter().zip(&ly).map(|(x, y)| (x - mx) * (y - my)).sum();
    let sxx: f64 = lx.iter().map(|x| (x - mx).powi(2)).sum();
    sxy / sxx
}

#[cfg(test)]
mod tests {
    use super::{consecutive_differences, fitted_rate, neighbour_rates};

    #[test]
    fn rates_of_a_power_law_are_its_exponent() {
        // c_k = 1 + h_k², h halved each time: differences 3/4 h², rates 2.
        let pts: Vec<(f64, f64)> = (0..5)
            .map(|k| {
                let h = 0.5f64.powi(k);
                (h, 1.0 + h * h)
            })
            .collect();
        let d = consecutive_differences(&pts);
        assert_eq!(d.len(), 4);
        assert!((d[0].1 - 0.75).abs() < 1e-15 && d[0].0 == 1.0);
        for r in neighbour_rates(&d) {
            assert!((r - 2.0).abs() < 1e-12, "{r}");
        }
        assert!((fitted_rate(&d) - 2.0).abs() < 1e-12);
    }
}
