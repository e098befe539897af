//! GMRES with the geometric multigrid preconditioner on small DFG 2D-1 Newton systems: agreement
//! with the direct LU, mesh-independent iteration counts, errors that name the solver,
//! independence of the thread count, and the prolongation's interpolation property.

use std::sync::Arc;

use eulerfsi::assembly::Assembler;
use eulerfsi::fe::FeQ;
use eulerfsi::physics::navier_stokes::{FluidParams, NavierStokes};
use eulerfsi::problems::dfg::{self, DfgParams};
use eulerfsi::solver::direct::{DirectSolver, LinearSolver};
use eulerfsi::solver::gmres::{gmres, norm, GmresSettings};
use eulerfsi::solver::multigrid::{CoarseOperator, MeshHierarchy, Multigrid, MultigridSettings};
use eulerfsi::solver::sparse::SparseMatrix;

fn kernel() -> NavierStokes {
    let p = DfgParams::default();
    NavierStokes {
        fe: FeQ::Q1,
        params: FluidParams {
            rho: p.rho,
            nu: p.nu,
            alpha0: p.alpha0,
            delta0: p.delta0,
            outflow_ids: vec![dfg::ids::OUTFLOW],
        },
    }
}

/// Hierarchy `1..=finest`, the Newton Jacobian at the Stokes-like initial state and its
/// right-hand side (minus the residual), the iterate.
fn system(finest: u8) -> (MeshHierarchy, Arc<SparseMatrix>, Vec<f64>, Vec<f64>) {
    let inflow = DfgParams::default().inflow;
    let h = MeshHierarchy::uniform(dfg::coarse_mesh(), 1, finest, FeQ::Q1, 3, |d| {
        dfg::constraints(d, inflow)
    })
    .unwrap();
    let l = h.finest();
    let assembler = Assembler::with_pattern(&h.dofs[l], h.patterns[l].clone());
    let mut x = vec![0.0; h.dofs[l].n_dofs()];
    h.constraints[l].distribute(&mut x);
    let mut a = assembler.new_matrix();
    let mut b = vec![0.0; x.len()];
    assembler.assemble_system(
        &kernel(),
        &h.homogeneous[l],
        Some(&x),
        &mut a,
        &mut b,
        false,
    );
    b.iter_mut().for_each(|v| *v = -*v);
    (h, Arc::new(a), b, x)
}

fn mg_solve(finest: u8, settings: &GmresSettings) -> (eulerfsi::Result<usize>, Vec<f64>) {
    let (h, a, b, x) = system(finest);
    let ops = h.operators(CoarseOperator::Rediscretized, &kernel(), &x, a.clone());
    let mg = Multigrid::new(&h, ops, MultigridSettings::default()).unwrap();
    let mut xs = vec![0.0; b.len()];
    let r = gmres(&mg.fine_operator(), &mg, &b, &mut xs, settings).map(|r| r.iterations);
    (r, xs)
}

#[test]
fn gmres_multigrid_agrees_with_the_direct_solver() {
    let (_, a, b, _) = system(3);
    let settings = GmresSettings {
        rel_tol: 1e-10,
        ..Default::default()
    };
    let (its, x) = mg_solve(3, &settings);
    let its = its.unwrap();
    let mut lu = DirectSolver::new();
    lu.factorize(&a).unwrap();
    let mut xd = b.clone();
    lu.solve_in_place(&mut xd).unwrap();
    let d: Vec<f64> = x.iter().zip(&xd).map(|(p, q)| p - q).collect();
    let rel = norm(&d) / norm(&xd);
    assert!(
        rel < 1e-7,
        "‖x − x_LU‖/‖x_LU‖ = {rel:.2e} after {its} iterations"
    );
}

#[test]
fn iterations_do_not_grow_with_the_level() {
    let s = GmresSettings::default();
    let i2 = mg_solve(2, &s).0.unwrap();
    let i3 = mg_solve(3, &s).0.unwrap();
    assert!(
        i3 as f64 <= 1.5 * i2 as f64 + 2.0,
        "iterations {i2} (level 2) → {i3} (level 3)"
    );
    assert!(i3 <= 40, "{i3} iterations");
}

#[test]
fn non_convergence_is_an_error_naming_the_solver() {
    let s = GmresSettings {
        rel_tol: 1e-14,
        max_iter: 1,
        ..Default::default()
    };
    let e = mg_solve(2, &s).0.unwrap_err().to_string();
    assert!(
        e.contains("GMRES(50)") && e.contains("multigrid") && e.contains("after 1 iterations"),
        "{e}"
    );
}

#[test]
fn results_do_not_depend_on_the_thread_count() {
    let s = GmresSettings::default();
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| mg_solve(2, &s))
    };
    let (i1, x1) = run(1);
    let (i3, x3) = run(3);
    assert_eq!(i1.unwrap(), i3.unwrap());
    assert!(x1.iter().zip(&x3).all(|(p, q)| p.to_bits() == q.to_bits()));
}

#[test]
fn prolongation_interpolates_bilinear_functions_at_free_dofs() {
    let h = MeshHierarchy::uniform(dfg::coarse_mesh(), 1, 2, FeQ::Q1, 3, |d| {
        dfg::constraints(d, 0.2)
    })
    .unwrap();
    // A field that is linear in the reference coordinates is not linear in x on curved cells;
    // a constant is reproduced exactly wherever no Dirichlet dof interferes.
    let (c, f) = (&h.dofs[0], &h.dofs[1]);
    let mut xc = vec![0.0; c.n_dofs()];
    for n in 0..c.n_nodes() {
        for k in 0..3 {
            if !h.homogeneous[0].is_constrained(3 * n + k) {
                xc[3 * n + k] = 1.0 + k as f64;
            }
        }
    }
    let mut xf = vec![0.0; f.n_dofs()];
    h.prolongations[0].matvec_into(&xc, &mut xf);
    // The pressure has no Dirichlet data: the constant pressure is reproduced everywhere.
    for n in 0..f.n_nodes() {
        assert!((xf[3 * n + 2] - 3.0).abs() < 1e-12);
    }
    // Constrained fine rows are zero.
    for l in h.homogeneous[1].lines() {
        assert_eq!(xf[l.dof], 0.0);
    }
}
