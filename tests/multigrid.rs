//! GMRES with the geometric multigrid preconditioner on small DFG 2D-1 Newton systems: agreement
//! with the direct LU, mesh-independent iteration counts, errors that name the solver,
//! independence of the thread count, and the prolongation's interpolation property. Then the
//! same behind the `LinearSolver` trait ([`GmresMultigrid`]): plain and transposed solves against
//! the LU, its errors, and DFG 2D-1 solved by Newton with it against Newton with the LU.

use std::sync::Arc;

use eulerfsi::assembly::Assembler;
use eulerfsi::fe::FeQ;
use eulerfsi::physics::navier_stokes::{FluidParams, NavierStokes};
use eulerfsi::problems::dfg::{self, DfgParams};
use eulerfsi::solver::direct::{DirectSolver, LinearSolver};
use eulerfsi::solver::gmres::{gmres, norm, GmresSettings};
use eulerfsi::solver::mg_solver::{GmresMultigrid, GmresMultigridSettings, LinearSolverKind};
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

fn rel_diff(x: &[f64], y: &[f64]) -> f64 {
    let d: Vec<f64> = x.iter().zip(y).map(|(p, q)| p - q).collect();
    norm(&d) / norm(y)
}

#[test]
fn gmres_multigrid_solver_agrees_with_the_lu_plain_and_transposed() {
    let (h, a, b, x) = system(3);
    let k = kernel();
    let mut settings = GmresMultigridSettings::default();
    settings.gmres.rel_tol = 1e-10;
    let mut mg = GmresMultigrid::new(&h, &k, settings);
    assert!(mg.name().contains("GMRES(50)") && mg.name().contains("3 levels"));
    mg.set_linearization_point(&x);
    mg.factorize(&a).unwrap();
    let mut lu = DirectSolver::new();
    lu.factorize(&a).unwrap();
    // A right-hand side with a part in every field, and the Newton residual.
    let c: Vec<f64> = (0..b.len())
        .map(|i| {
            if h.homogeneous[2].is_constrained(i) {
                0.0
            } else {
                ((i * 7919) % 113) as f64 / 113.0 - 0.5
            }
        })
        .collect();
    for rhs in [&b, &c] {
        let (mut xm, mut xd) = (rhs.clone(), rhs.clone());
        mg.solve_in_place(&mut xm).unwrap();
        lu.solve_in_place(&mut xd).unwrap();
        let its = mg.last_iterations().unwrap();
        assert!(its > 1 && its <= 60, "{its} iterations");
        assert!(
            rel_diff(&xm, &xd) < 1e-7,
            "plain: {:.2e}",
            rel_diff(&xm, &xd)
        );
        let (mut ym, mut yd) = (rhs.clone(), rhs.clone());
        mg.solve_transpose_in_place(&mut ym).unwrap();
        lu.solve_transpose_in_place(&mut yd).unwrap();
        let its_t = mg.last_iterations().unwrap();
        assert!(its_t > 1 && its_t <= 60, "{its_t} iterations (transposed)");
        assert!(
            rel_diff(&ym, &yd) < 1e-7,
            "transposed: {:.2e}",
            rel_diff(&ym, &yd)
        );
        // The matrix is not symmetric: the two solutions differ.
        assert!(rel_diff(&ym, &xm) > 1e-3);
    }
}

#[test]
fn gmres_multigrid_solver_errors_name_the_solver() {
    let (h, a, b, x) = system(2);
    let k = kernel();
    // Rediscretization without the iterate.
    let mut mg = GmresMultigrid::new(&h, &k, GmresMultigridSettings::default());
    let e = mg.factorize(&a).unwrap_err().to_string();
    assert!(
        e.contains("GMRES(50) + multigrid") && e.contains("linearization point"),
        "{e}"
    );
    // Solving before any setup.
    let mut y = b.clone();
    let e = mg.solve_in_place(&mut y).unwrap_err().to_string();
    assert!(
        e.contains("GMRES(50) + multigrid") && e.contains("factorize"),
        "{e}"
    );
    // A matrix of another mesh.
    let (h3, a3, _, _) = system(3);
    mg.set_linearization_point(&x);
    let e = mg.factorize(&a3).unwrap_err().to_string();
    assert!(e.contains("not on the finest level's pattern"), "{e}");
    // No convergence: the iteration count and the residual are named.
    let mut settings = GmresMultigridSettings::default();
    settings.gmres.max_iter = 2;
    settings.gmres.rel_tol = 1e-14;
    let mut mg = GmresMultigrid::new(&h, &k, settings);
    mg.set_linearization_point(&x);
    mg.factorize(&a).unwrap();
    let mut y = b.clone();
    let e = mg.solve_in_place(&mut y).unwrap_err().to_string();
    assert!(
        e.contains("GMRES(50)")
            && e.contains("multigrid")
            && e.contains("after 2 iterations")
            && e.contains("relative residual"),
        "{e}"
    );
    let mut y = b.clone();
    let e = mg.solve_transpose_in_place(&mut y).unwrap_err().to_string();
    assert!(e.contains("after 2 iterations"), "{e}");
    // A right-hand side of the wrong length.
    let mut y = vec![1.0; 3];
    let e = mg.solve_in_place(&mut y).unwrap_err().to_string();
    assert!(e.contains("length 3"), "{e}");
    // Galerkin coarse operators drop the LPS pressure stabilization: the setup reports the
    // singular Vanka block of the middle level (of three) under this solver's name
    // (docs/PERFORMANCE.md).
    let settings = GmresMultigridSettings {
        coarse_operator: CoarseOperator::Galerkin,
        ..Default::default()
    };
    let mut mg = GmresMultigrid::new(&h3, &k, settings);
    let e = mg.factorize(&a3).unwrap_err().to_string();
    assert!(
        e.contains("GMRES(50) + multigrid") && e.contains("Vanka") && e.contains("singular"),
        "{e}"
    );
    let mut y = vec![0.0; a3.n_rows()];
    assert!(mg.solve_in_place(&mut y).is_err());
}

#[test]
fn dfg_newton_with_the_multifrontal_lu_gives_the_drag_of_the_lu() {
    let mesh = eulerfsi::mesh::QuadMesh::new(dfg::coarse_mesh(), 3).unwrap();
    let direct = DfgParams::default();
    let mf = DfgParams {
        linear_solver: LinearSolverKind::Multifrontal,
        ..Default::default()
    };
    let (rd, _) = dfg::solve(&mesh, &direct, None).unwrap();
    let (rm, _) = dfg::solve(&mesh, &mf, None).unwrap();
    assert!(
        rm.newton.linear_solver.contains("multifrontal"),
        "{}",
        rm.newton.linear_solver
    );
    assert_eq!(rm.newton.iterations(), rd.newton.iterations());
    assert!(
        (rm.drag - rd.drag).abs() <= 1e-10 * rd.drag.abs(),
        "drag {} vs {}",
        rm.drag,
        rd.drag
    );
    assert!((rm.lift - rd.lift).abs() <= 1e-9 * rd.lift.abs().max(1e-3));
}

#[test]
fn dfg_newton_with_gmres_multigrid_gives_the_drag_of_the_lu() {
    let mesh = eulerfsi::mesh::QuadMesh::new(dfg::coarse_mesh(), 3).unwrap();
    let direct = DfgParams::default();
    let iterative = DfgParams {
        linear_solver: LinearSolverKind::GmresMg,
        ..Default::default()
    };
    let (rd, _) = dfg::solve(&mesh, &direct, None).unwrap();
    let (rm, _) = dfg::solve(&mesh, &iterative, None).unwrap();
    let name = &rm.newton.linear_solver;
    assert!(
        name.contains("GMRES") && name.contains("3 levels"),
        "{name}"
    );
    assert!(rd.newton.linear_solver.contains("LU"));
    // Both stop at Newton's tolerance; the iterative solve may need one step more.
    let tol = direct.newton.abs_tol;
    assert!(rm.newton.final_residual <= tol && rd.newton.final_residual <= tol);
    let (nm, nd) = (rm.newton.iterations(), rd.newton.iterations());
    assert!(
        nm >= nd && nm <= nd + 1,
        "Newton iterations {nm} (GMRES) vs {nd} (LU)"
    );
    let its = rm.newton.linear_iterations();
    assert_eq!(its.len(), nm);
    assert!(
        its.iter().all(|&i| (1..=60).contains(&i)),
        "GMRES iterations {its:?}"
    );
    assert!(rd.newton.linear_iterations().is_empty());
    // Same discrete solution to Newton's tolerance: the functionals agree far below the
    // discretization error (drag 5.55 on this mesh against 5.5795).
    for (m, d, what) in [
        (rm.drag, rd.drag, "drag"),
        (rm.drag_boundary, rd.drag_boundary, "boundary drag"),
        (rm.lift, rd.lift, "lift"),
        (rm.dp, rd.dp, "dp"),
    ] {
        assert!(
            (m - d).abs() <= 1e-8 * d.abs().max(1e-2),
            "{what}: {m} vs {d}"
        );
    }
}

#[test]
fn gmres_multigrid_refuses_locally_refined_meshes() {
    let mesh = dfg::graded_mesh(2, &[0.1]).unwrap();
    let params = DfgParams {
        linear_solver: LinearSolverKind::GmresMg,
        ..Default::default()
    };
    let e = dfg::solve(&mesh, &params, None).err().unwrap().to_string();
    assert!(
        e.contains("solver") && e.contains("uniformly refined") && e.contains("2..=3"),
        "{e}"
    );
}

#[test]
fn dfg_newton_with_gmres_multigrid_does_not_depend_on_the_thread_count() {
    let mesh = eulerfsi::mesh::QuadMesh::new(dfg::coarse_mesh(), 2).unwrap();
    let params = DfgParams {
        linear_solver: LinearSolverKind::GmresMg,
        ..Default::default()
    };
    let run = |t: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .unwrap()
            .install(|| dfg::solve(&mesh, &params, None).unwrap().0)
    };
    let (r1, r3) = (run(1), run(3));
    assert_eq!(r1.newton.linear_iterations(), r3.newton.linear_iterations());
    assert_eq!(r1.newton.history(), r3.newton.history());
    assert_eq!(r1.drag.to_bits(), r3.drag.to_bits());
}
