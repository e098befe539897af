//! GMRES with a geometric multigrid preconditioner (Vanka smoother) on the DFG 2D-1 Newton
//! Jacobian and on the Fully Eulerian csm-1 / fsi-1 Jacobians, against the direct LU.
//!
//! The problem is that of `examples/solver_benchmark.rs`: the Q1/Q1 (LPS-stabilized)
//! Navier–Stokes Jacobian of DFG 2D-1 (Schäfer & Turek 1996, Re = 20), 3 fields per node,
//! assembled at the Stokes-like initial state (fluid at rest, parabolic inflow distributed),
//! right-hand side the Newton residual. With `--newton-steps k` the Jacobian is taken after
//! `k` full Newton steps whose linear systems are themselves solved by GMRES + multigrid
//! (an Oseen-like system with the developed flow as convection field).
//!
//! For one finest level it measures: the hierarchy (meshes, dofs, constraints, patterns and
//! prolongations of the coarser levels), the setup per matrix (coarse operators, Vanka block
//! inverses, coarsest LU), the GMRES solve to `‖b − Ax‖ ≤ 10⁻⁸ ‖b‖`, the peak resident memory
//! (`VmHWM`) and, with `--direct`, the direct LU of the same system and the difference of the
//! solutions.
//!
//! ```text
//! cargo build --release --example mg_benchmark
//! target/release/examples/mg_benchmark --level 5 --direct          # one level
//! target/release/examples/mg_benchmark --levels 3,4,5,6 --direct-max 5   # table, one process per level
//! ```
//!
//! With `--problem csm|fsi` the matrix is instead the Fully Eulerian Jacobian
//! (`physics::fully_eulerian`, 5 fields `v, p, u`, Q1, seed Problem 6.7) of csm-1 (gravity 2 on
//! the bar, fluid at rest) or fsi-1 (inflow Ū = 0.2) on the uniformly refined Turek–Hron meshes:
//! `--state rest` (default) at the undeformed state (the first Newton matrix, right-hand side
//! the load or the inflow's residual), `--state solved` at the solution of the next coarser
//! level computed by the LU (csm-1: the frozen-domain Newton solution from rest; fsi-1: the
//! converged stationary solve) interpolated to the finest level, right-hand side its residual.
//! The coarse operators are rediscretized at the injected state, so each level sees its own
//! interface (cut patches, affiliation from the injected `u`). Per-field relative residuals of
//! the final GMRES iterate go to stderr and the record.
//!
//! ```text
//! target/release/examples/mg_benchmark --problem csm --levels 2,3,4 --direct-max 3 --coarsest 1
//! target/release/examples/mg_benchmark --problem fsi --state solved --levels 2,3,4 --direct-max 3 --coarsest 1
//! ```
//!
//! Options: `--coarsest 2`, `--blocks patch|cell`, `--mode mult|add`, `--omega 1.0`,
//! `--pre 1 --post 1`, `--cycle v|w`, `--coarse-op rediscretized|galerkin`, `--restart 50`,
//! `--tol 1e-8`, `--max-iter 500`, `--newton-steps 0` (dfg), `--problem dfg|csm|fsi`,
//! `--state rest|solved` (csm, fsi), `--newton` (csm, fsi: a frozen-domain Newton solve with
//! GMRES + MG and, with `--direct`, with the LU), `--coarse-affiliation frozen|iterate` (the
//! coarse levels' affiliation in that solve). Records go to `output/mg_benchmark/records.jsonl`.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use eulerfsi::assembly::{Assembler, PatchKernel};
use eulerfsi::fe::{transfer, DofHandler, FeQ};
use eulerfsi::ips::reference_solid::turek_hron_bar;
use eulerfsi::mesh::QuadMesh;
use eulerfsi::perf::{peak_memory_mib, reset_peak_memory};
use eulerfsi::physics::fully_eulerian::{FullyEulerian, N_FIELDS};
use eulerfsi::physics::navier_stokes::{FluidParams, NavierStokes};
use eulerfsi::problems::dfg::{self, DfgParams};
use eulerfsi::problems::{csm, fsi1};
use eulerfsi::solver::direct::{DirectSolver, LinearSolver};
use eulerfsi::solver::gmres::{gmres, norm, par_residual, GmresSettings};
use eulerfsi::solver::mg_solver::{GmresMultigrid, GmresMultigridSettings};
use eulerfsi::solver::multigrid::{
    CoarseOperator, Cycle, MeshHierarchy, Multigrid, MultigridSettings,
};
use eulerfsi::solver::newton::{self, AssembledSystem};
use eulerfsi::solver::sparse::SparseMatrix;
use eulerfsi::solver::vanka::{VankaBlocks, VankaMode, VankaSettings};

/// Which Jacobian.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum Problem {
    /// DFG 2D-1 (Navier–Stokes, 3 fields).
    Dfg,
    /// csm-1 (Fully Eulerian, 5 fields, fluid at rest, gravity on the bar).
    Csm,
    /// fsi-1 (Fully Eulerian, 5 fields, inflow 0.2).
    Fsi,
}

/// The state at which the Fully Eulerian Jacobian is taken.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum State {
    /// Undeformed, fluid at rest (fsi-1: the inflow data): the first Newton matrix.
    Rest,
    /// A solution on the next coarser level, interpolated (a late Newton matrix).
    Solved,
}

/// What to run.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Config {
    /// Which Jacobian.
    pub problem: Problem,
    /// State of the csm/fsi Jacobian.
    pub state: State,
    /// Finest level.
    pub level: u8,
    /// Coarsest level (LU there).
    pub coarsest: u8,
    /// Multigrid settings.
    pub mg: MultigridSettings,
    /// Coarse operators.
    pub coarse_op: CoarseOperator,
    /// GMRES settings.
    pub restart: usize,
    /// Relative tolerance.
    pub tol: f64,
    /// GMRES iteration limit.
    pub max_iter: usize,
    /// Newton steps (solved by GMRES + MG) before the measured system.
    pub newton_steps: usize,
    /// Also solve by the direct LU.
    pub direct: bool,
    /// csm/fsi: also a frozen-domain Newton solve with each solver.
    pub newton: bool,
    /// In that solve, freeze the coarse levels' affiliation at the injected state (else take
    /// it from the injected iterate).
    pub coarse_frozen: bool,
}

/// One frozen-domain Newton solve of [`newton_compare`].
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct NewtonRun {
    pub solver: String,
    pub iterations: usize,
    /// GMRES iterations per Newton step (empty for the LU).
    pub linear_iterations: Vec<usize>,
    pub residuals: Vec<f64>,
    pub assembly_seconds: f64,
    /// Factorization (LU) or multigrid setup (GMRES + MG), s.
    pub setup_seconds: f64,
    pub solve_seconds: f64,
    pub total_seconds: f64,
    pub error: Option<String>,
    #[serde(skip)]
    pub x: Vec<f64>,
}

/// Newton with GMRES + MG against Newton with the LU.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct NewtonComparison {
    pub multigrid: NewtonRun,
    pub direct: Option<NewtonRun>,
    /// `‖x_f − x_LU,f‖ / ‖x_LU,f‖` of the two Newton solutions per field.
    pub field_diff: Vec<f64>,
}

/// One measurement.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Record {
    pub config: Config,
    pub preconditioner: String,
    pub n_dofs: usize,
    pub nnz: usize,
    pub level_sizes: Vec<usize>,
    pub level_nonzeros: Vec<usize>,
    /// Coarser meshes, dofs, constraints, patterns, prolongations (once per mesh), s.
    pub hierarchy_seconds: f64,
    /// csm/fsi: computing the state on the coarser level (LU), s.
    pub state_seconds: f64,
    /// Coarse operators (assembly or Galerkin products), s.
    pub operators_seconds: f64,
    /// Vanka blocks, inverses, colourings, s.
    pub smoother_seconds: f64,
    /// Coarsest LU, s.
    pub coarse_lu_seconds: f64,
    /// Per-matrix setup: operators + smoother + coarse LU, s.
    pub setup_seconds: f64,
    pub solve_seconds: f64,
    /// CPU seconds (all threads) of the per-matrix setup and of the solve.
    pub setup_cpu_seconds: f64,
    pub solve_cpu_seconds: f64,
    /// One product with the fine matrix, s.
    pub matvec_seconds: f64,
    /// One multigrid cycle, s.
    pub cycle_seconds: f64,
    pub iterations: usize,
    pub residual_history: Vec<f64>,
    /// `‖b − Ax‖ / ‖b‖`, recomputed.
    pub residual: f64,
    /// The same per field, `‖r_f‖ / ‖b_f‖`.
    pub field_residuals: Vec<f64>,
    /// `‖b‖`.
    pub rhs_norm: f64,
    /// Setup or GMRES failure.
    pub error: Option<String>,
    /// Iterations of the Newton steps before (each solved by GMRES + MG).
    pub newton_iterations: Vec<usize>,
    /// MiB resident before the per-matrix setup (all meshes, dofs, transfers, the matrix).
    pub base_mib: f64,
    /// Peak resident memory from the per-matrix setup to the end of the GMRES solve, MiB.
    pub peak_mib: f64,
    /// Direct LU: numeric factorization + solve seconds, peak MiB, `‖x − x_LU‖/‖x_LU‖`.
    pub lu_factor_seconds: Option<f64>,
    pub lu_solve_seconds: Option<f64>,
    pub lu_peak_mib: Option<f64>,
    /// CPU seconds of the LU factorization + solve.
    pub lu_cpu_seconds: Option<f64>,
    pub diff_to_lu: Option<f64>,
    /// The same per field, `‖x_f − x_LU,f‖ / ‖x_LU,f‖`.
    pub field_diff_to_lu: Vec<f64>,
    /// csm/fsi with `--newton`: a frozen-domain Newton solve with each solver.
    pub newton: Option<NewtonComparison>,
}

/// CPU seconds (user + system, all threads) of this process so far, from `/proc/self/stat`
/// (clock ticks of 1/100 s); NaN where unavailable. On a shared machine the wall times of a
/// run depend on the load; the CPU time does much less.
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    // Fields after the parenthesized command name; utime and stime are fields 14 and 15.
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (tick(11) + tick(12)) / 100.0
}

/// Runs one configuration.
///
/// # Panics
/// On a failure of the setup (this is a benchmark); a failing GMRES solve is recorded
/// (`error`), not a panic.
pub fn run(config: &Config) -> Record {
    match config.problem {
        Problem::Dfg => run_dfg(config),
        Problem::Csm | Problem::Fsi => run_fully_eulerian(config),
    }
}

/// DFG 2D-1: the Jacobian at the Stokes-like initial state, or after `newton_steps` Newton
/// steps solved by GMRES + multigrid.
fn run_dfg(config: &Config) -> Record {
    let params = DfgParams::default();
    let kernel = NavierStokes {
        fe: FeQ::Q1,
        params: FluidParams {
            rho: params.rho,
            nu: params.nu,
            alpha0: params.alpha0,
            delta0: params.delta0,
            outflow_ids: vec![dfg::ids::OUTFLOW],
        },
    };
    let t = Instant::now();
    let h = MeshHierarchy::uniform(
        dfg::coarse_mesh(),
        config.coarsest,
        config.level,
        FeQ::Q1,
        3,
        |d| dfg::constraints(d, params.inflow),
    )
    .expect("hierarchy");
    let hierarchy_seconds = t.elapsed().as_secs_f64();
    let fine = h.finest();
    let n = h.dofs[fine].n_dofs();
    let mut x = vec![0.0; n];
    h.constraints[fine].distribute(&mut x);
    let settings = gmres_settings(config);
    let assembler = Assembler::with_pattern(&h.dofs[fine], h.patterns[fine].clone());
    // Newton steps before the measured system.
    let mut newton_iterations = Vec::new();
    for _ in 0..config.newton_steps {
        let (a, b) = assemble(&assembler, &kernel, &h, &x);
        let ops = h.operators(config.coarse_op, &kernel, &x, a.clone());
        let mg = Multigrid::new(&h, ops, config.mg).expect("multigrid setup");
        let mut dx = vec![0.0; n];
        let rep =
            gmres(&mg.fine_operator(), &mg, &b, &mut dx, &settings).expect("GMRES (Newton step)");
        newton_iterations.push(rep.iterations);
        h.homogeneous[fine].distribute(&mut dx);
        x.iter_mut().zip(&dx).for_each(|(p, q)| *p += q);
    }
    let mut record = measure(config, &h, &kernel, &assembler, x, hierarchy_seconds);
    record.newton_iterations = newton_iterations;
    record
}

/// csm-1 or fsi-1: the Fully Eulerian Jacobian (5 fields, Q1) on the uniform Turek–Hron
/// meshes, at rest (`--state rest`: csm-1 under gravity, fsi-1 with the inflow) or at a
/// solution interpolated from one level coarser (`--state solved`: csm-1 the frozen-domain
/// Newton solution from rest, fsi-1 the converged stationary solution, both by the LU).
fn run_fully_eulerian(config: &Config) -> Record {
    let is_fsi = config.problem == Problem::Fsi;
    let (fsi, inflow) = if is_fsi {
        let p = fsi1::Fsi1Params::default();
        (p.fsi, p.inflow)
    } else {
        let mut p = csm::CsmParams::default();
        p.fsi.gravity = p.gravity;
        (p.fsi, 0.0)
    };
    let kernel = FullyEulerian::new(FeQ::Q1, fsi.clone(), Arc::new(turek_hron_bar()));
    let cons = move |d: &DofHandler| {
        if is_fsi {
            fsi1::constraints(d, inflow)
        } else {
            csm::constraints(d)
        }
    };
    let t = Instant::now();
    let h = MeshHierarchy::uniform(
        csm::coarse_mesh(),
        config.coarsest,
        config.level,
        FeQ::Q1,
        N_FIELDS,
        cons,
    )
    .expect("hierarchy");
    let hierarchy_seconds = t.elapsed().as_secs_f64();
    let fine = h.finest();
    let n = h.dofs[fine].n_dofs();
    let mut x = vec![0.0; n];
    let t = Instant::now();
    if config.state == State::Solved {
        let sl = config.level.saturating_sub(1).max(1);
        let mesh = QuadMesh::new(csm::coarse_mesh(), sl).expect("state mesh");
        let (dofs, xs) = if is_fsi {
            let (r, dofs, xs) =
                fsi1::solve(&mesh, &fsi1::Fsi1Params::default(), None).expect("fsi-1 state");
            eprintln!(
                "state: fsi-1 on level {sl} ({} unknowns), drag {:.4}, {} Newton iterations",
                dofs.n_dofs(),
                r.drag,
                r.newton_iterations
            );
            (dofs, xs)
        } else {
            let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
            let c = csm::constraints(&dofs);
            let mut xs = vec![0.0; dofs.n_dofs()];
            let mut frozen = kernel.clone();
            frozen.frozen_affiliation =
                Some(Arc::new(FullyEulerian::local_deformations(&dofs, &xs)));
            let asm = Assembler::new(&dofs);
            let system = AssembledSystem::new(&asm, &frozen, &c);
            let rep = csm::newton_natural(
                &system,
                &mut xs,
                &mut DirectSolver::new(),
                &csm::CsmParams::default().newton,
            )
            .expect("csm-1 state");
            eprintln!(
                "state: csm-1 frozen at rest on level {sl} ({} unknowns), {} Newton iterations",
                dofs.n_dofs(),
                rep.iterations()
            );
            (dofs, xs)
        };
        x = transfer::interpolate(&mesh, &dofs, &xs, &h.meshes[fine], &h.dofs[fine]);
    }
    let state_seconds = t.elapsed().as_secs_f64();
    h.constraints[fine].distribute(&mut x);
    let assembler = Assembler::with_pattern(&h.dofs[fine], h.patterns[fine].clone());
    let newton = config
        .newton
        .then(|| newton_compare(config, &h, &kernel, &assembler, &x));
    let mut record = measure(config, &h, &kernel, &assembler, x, hierarchy_seconds);
    record.state_seconds = state_seconds;
    record.newton = newton;
    record
}

/// A frozen-domain Newton solve (the inner solve of the geometric fixed point of
/// `problems::fsi1` / `problems::csm`) on the finest level from `x0`, once with
/// [`GmresMultigrid`] and (with `--direct`) once with the LU.
fn newton_compare(
    config: &Config,
    h: &MeshHierarchy,
    kernel: &FullyEulerian,
    assembler: &Assembler,
    x0: &[f64],
) -> NewtonComparison {
    let fine = h.finest();
    let mut frozen = kernel.clone();
    frozen.frozen_affiliation = Some(Arc::new(FullyEulerian::local_deformations(
        &h.dofs[fine],
        x0,
    )));
    let system = AssembledSystem::new(assembler, &frozen, &h.constraints[fine]);
    let is_fsi = config.problem == Problem::Fsi;
    let settings = if is_fsi {
        fsi1::Fsi1Params::default().newton
    } else {
        csm::CsmParams::default().newton
    };
    let solve = |solver: &mut dyn LinearSolver| {
        let mut x = x0.to_vec();
        // The accepted iterations, also of a run that fails.
        let seen = std::rc::Rc::new(std::cell::RefCell::new(Vec::<f64>::new()));
        let sink = seen.clone();
        newton::set_iteration_observer(Some(Box::new(move |_, r| sink.borrow_mut().push(r))));
        let t = Instant::now();
        let rep = if is_fsi {
            newton::solve(&system, &mut x, solver, &settings)
        } else {
            csm::newton_natural(&system, &mut x, solver, &settings)
        };
        let seconds = t.elapsed().as_secs_f64();
        newton::set_iteration_observer(None);
        match rep {
            Ok(r) => {
                let (ta, tf, ts) = r.times();
                NewtonRun {
                    solver: r.linear_solver.clone(),
                    iterations: r.iterations(),
                    linear_iterations: r.linear_iterations(),
                    residuals: r.history(),
                    assembly_seconds: ta,
                    setup_seconds: tf,
                    solve_seconds: ts,
                    total_seconds: seconds,
                    error: None,
                    x,
                }
            }
            Err(e) => NewtonRun {
                solver: solver.name().to_string(),
                iterations: seen.borrow().len(),
                residuals: seen.borrow().clone(),
                total_seconds: seconds,
                error: Some(e.to_string()),
                ..Default::default()
            },
        }
    };
    let mut gm = GmresMultigridSettings::default();
    gm.coarse_operator = config.coarse_op;
    gm.multigrid = config.mg;
    gm.gmres.abs_tol = 0.1 * settings.abs_tol;
    // The frozen affiliation is a per-patch table of one mesh: on the coarse levels either
    // frozen at the injection of the same state (`--coarse-affiliation frozen`, all levels see
    // one interface) or taken from the injected iterate (`iterate`).
    let mut mg = if config.coarse_frozen {
        let states = h.inject(x0);
        let kernels = (0..fine)
            .map(|l| {
                let mut k = kernel.clone();
                k.frozen_affiliation = Some(Arc::new(FullyEulerian::local_deformations(
                    &h.dofs[l], &states[l],
                )));
                k
            })
            .collect();
        GmresMultigrid::with_level_kernels(h, kernel, kernels, gm)
    } else {
        GmresMultigrid::new(h, kernel, gm)
    };
    let mut cmp = NewtonComparison {
        multigrid: solve(&mut mg),
        ..Default::default()
    };
    if config.direct {
        let lu = solve(&mut DirectSolver::new());
        if cmp.multigrid.error.is_none() && lu.error.is_none() {
            let d: Vec<f64> = cmp
                .multigrid
                .x
                .iter()
                .zip(&lu.x)
                .map(|(p, q)| p - q)
                .collect();
            cmp.field_diff = field_residuals(&d, &lu.x, h.dofs[fine].n_fields());
        }
        cmp.direct = Some(lu);
    }
    cmp
}

fn gmres_settings(config: &Config) -> GmresSettings {
    GmresSettings {
        restart: config.restart,
        rel_tol: config.tol,
        max_iter: config.max_iter,
        ..Default::default()
    }
}

/// The Newton matrix at `x` and its right-hand side `−R(x)`.
fn assemble<K: PatchKernel>(
    assembler: &Assembler,
    kernel: &K,
    h: &MeshHierarchy,
    x: &[f64],
) -> (Arc<SparseMatrix>, Vec<f64>) {
    let fine = h.finest();
    let mut a = assembler.new_matrix();
    let mut b = vec![0.0; x.len()];
    assembler.assemble_system(kernel, &h.homogeneous[fine], Some(x), &mut a, &mut b, false);
    b.iter_mut().for_each(|v| *v = -*v);
    (Arc::new(a), b)
}

/// `‖r_f‖ / ‖b_f‖` for every field `f` (fields interleaved).
fn field_residuals(r: &[f64], b: &[f64], nf: usize) -> Vec<f64> {
    (0..nf)
        .map(|f| {
            let (mut rr, mut bb) = (0.0, 0.0);
            for i in (f..r.len()).step_by(nf) {
                rr += r[i] * r[i];
                bb += b[i] * b[i];
            }
            if bb > 0.0 {
                (rr / bb).sqrt()
            } else {
                rr.sqrt()
            }
        })
        .collect()
}

/// The measured setup and solve of the Newton system at `x` on the finest level of `h`.
fn measure<K: PatchKernel>(
    config: &Config,
    h: &MeshHierarchy,
    kernel: &K,
    assembler: &Assembler,
    x: Vec<f64>,
    hierarchy_seconds: f64,
) -> Record {
    let fine = h.finest();
    let n = h.dofs[fine].n_dofs();
    let nf = h.dofs[fine].n_fields();
    let settings = gmres_settings(config);
    let (a, b) = assemble(assembler, kernel, h, &x);
    reset_peak_memory();
    let base_mib = peak_memory_mib().unwrap_or(f64::NAN);
    let cpu0 = cpu_seconds();
    let t = Instant::now();
    let ops = h.operators(config.coarse_op, kernel, &x, a.clone());
    let operators_seconds = t.elapsed().as_secs_f64();
    let mg = Multigrid::new(h, ops, config.mg);
    let setup_cpu_seconds = cpu_seconds() - cpu0;
    drop(x);
    let mut record = Record {
        config: config.clone(),
        preconditioner: String::new(),
        n_dofs: n,
        nnz: a.pattern().n_nonzeros(),
        level_sizes: Vec::new(),
        level_nonzeros: Vec::new(),
        hierarchy_seconds,
        state_seconds: 0.0,
        operators_seconds,
        smoother_seconds: f64::NAN,
        coarse_lu_seconds: f64::NAN,
        setup_seconds: f64::NAN,
        solve_seconds: f64::NAN,
        setup_cpu_seconds,
        solve_cpu_seconds: f64::NAN,
        matvec_seconds: f64::NAN,
        cycle_seconds: f64::NAN,
        iterations: 0,
        residual_history: Vec::new(),
        residual: f64::NAN,
        field_residuals: Vec::new(),
        rhs_norm: norm(&b),
        error: None,
        newton_iterations: Vec::new(),
        base_mib,
        peak_mib: f64::NAN,
        lu_factor_seconds: None,
        lu_solve_seconds: None,
        lu_peak_mib: None,
        lu_cpu_seconds: None,
        diff_to_lu: None,
        field_diff_to_lu: Vec::new(),
        newton: None,
    };
    let mut xs = vec![0.0; n];
    match mg {
        Err(e) => record.error = Some(format!("setup: {e}")),
        Ok(mg) => {
            let times = mg.setup_times();
            record.smoother_seconds = times.smoother;
            record.coarse_lu_seconds = times.coarse_lu;
            record.setup_seconds = operators_seconds + times.smoother + times.coarse_lu;
            record.preconditioner = eulerfsi::solver::gmres::Preconditioner::name(&mg);
            record.level_sizes = mg.level_sizes();
            record.level_nonzeros = mg.level_nonzeros();
            // Cost of one product and one cycle (minimum of repetitions: the machine is shared).
            let mut y = vec![0.0; n];
            let mut tm = f64::INFINITY;
            for _ in 0..10 {
                let t = Instant::now();
                eulerfsi::solver::gmres::par_matvec(&a, &b, &mut y);
                tm = tm.min(t.elapsed().as_secs_f64());
            }
            let mut tc = f64::INFINITY;
            for _ in 0..3 {
                let t = Instant::now();
                let _ = eulerfsi::solver::gmres::Preconditioner::apply(&mg, &b, &mut y);
                tc = tc.min(t.elapsed().as_secs_f64());
            }
            record.matvec_seconds = tm;
            record.cycle_seconds = tc;
            let t = Instant::now();
            let cpu0 = cpu_seconds();
            let out = gmres(&mg.fine_operator(), &mg, &b, &mut xs, &settings);
            record.solve_seconds = t.elapsed().as_secs_f64();
            record.solve_cpu_seconds = cpu_seconds() - cpu0;
            record.peak_mib = peak_memory_mib().unwrap_or(f64::NAN);
            match out {
                Ok(rep) => {
                    record.iterations = rep.iterations;
                    record.residual_history = rep.residual_history;
                }
                Err(e) => {
                    record.iterations = settings.max_iter;
                    record.error = Some(e.to_string());
                }
            }
            let mut r = vec![0.0; n];
            par_residual(&a, &xs, &b, &mut r);
            record.residual = norm(&r) / norm(&b);
            record.field_residuals = field_residuals(&r, &b, nf);
        }
    }
    if config.direct {
        reset_peak_memory();
        let mut lu = DirectSolver::new();
        let cpu0 = cpu_seconds();
        let t = Instant::now();
        lu.factorize(&a).expect("LU");
        record.lu_factor_seconds = Some(t.elapsed().as_secs_f64());
        let mut xd = b.clone();
        let t = Instant::now();
        lu.solve_in_place(&mut xd).expect("LU solve");
        record.lu_solve_seconds = Some(t.elapsed().as_secs_f64());
        record.lu_cpu_seconds = Some(cpu_seconds() - cpu0);
        record.lu_peak_mib = peak_memory_mib();
        let d: Vec<f64> = xs.iter().zip(&xd).map(|(p, q)| p - q).collect();
        record.diff_to_lu = Some(norm(&d) / norm(&xd));
        record.field_diff_to_lu = field_residuals(&d, &xd, nf);
    }
    record
}

fn print_header() {
    println!(
        "| problem | level | unknowns | levels | GMRES its | hierarchy (s) | setup (s) | solve (s) \
         | CPU setup + solve (s) | cycle (s) | matvec (s) | peak (MiB) | ‖b−Ax‖/‖b‖ \
         | LU factor + solve (s) | LU CPU (s) | LU peak (MiB) | ‖x−x_LU‖/‖x_LU‖ |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
}

fn print_row(v: &serde_json::Value) {
    let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
    let lu = match (
        v["lu_factor_seconds"].as_f64(),
        v["lu_solve_seconds"].as_f64(),
    ) {
        (Some(a), Some(b)) => format!("{a:.2} + {b:.3}"),
        _ => "—".into(),
    };
    let problem = match v["config"]["problem"].as_str() {
        Some("dfg") | None => "dfg".to_string(),
        Some(p) => format!("{p} ({})", v["config"]["state"].as_str().unwrap_or("")),
    };
    let its = if v["error"].is_string() {
        format!("fails ({})", v["iterations"])
    } else {
        v["iterations"].to_string()
    };
    println!(
        "| {problem} | {} | {} | {} | {its} | {:.2} | {:.2} | {:.2} | {:.1} + {:.1} | {:.3} | {:.4} | {:.0} | {:.1e} | {} | {} | {} | {} |",
        v["config"]["level"],
        v["n_dofs"],
        v["level_sizes"].as_array().map_or(0, |a| a.len()),
        f("hierarchy_seconds"),
        f("setup_seconds"),
        f("solve_seconds"),
        f("setup_cpu_seconds"),
        f("solve_cpu_seconds"),
        f("cycle_seconds"),
        f("matvec_seconds"),
        f("peak_mib"),
        f("residual"),
        lu,
        v["lu_cpu_seconds"]
            .as_f64()
            .map_or("—".to_string(), |d| format!("{d:.1}")),
        v["lu_peak_mib"]
            .as_f64()
            .map_or("—".to_string(), |d| format!("{d:.0}")),
        v["diff_to_lu"]
            .as_f64()
            .map_or("—".to_string(), |d| format!("{d:.1e}")),
    );
    let fields: Vec<String> = v["field_residuals"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|x| format!("{:.1e}", x.as_f64().unwrap_or(f64::NAN)))
                .collect()
        })
        .unwrap_or_default();
    let diffs: Vec<String> = v["field_diff_to_lu"]
        .as_array()
        .map(|a| {
            a.iter()
                .map(|x| format!("{:.1e}", x.as_f64().unwrap_or(f64::NAN)))
                .collect()
        })
        .unwrap_or_default();
    let nw = &v["newton"];
    if nw.is_object() {
        for which in ["multigrid", "direct"] {
            let r = &nw[which];
            if !r.is_object() {
                continue;
            }
            let g = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
            eprintln!(
                "level {} Newton, {}: {} iterations, GMRES {}, assembly {:.2} s, setup {:.2} s, \
                 solve {:.2} s, total {:.2} s, |R| {}{}",
                v["config"]["level"],
                r["solver"].as_str().unwrap_or(""),
                r["iterations"],
                r["linear_iterations"],
                g("assembly_seconds"),
                g("setup_seconds"),
                g("solve_seconds"),
                g("total_seconds"),
                r["residuals"]
                    .as_array()
                    .map(|a| a
                        .iter()
                        .map(|x| format!("{:.1e}", x.as_f64().unwrap_or(f64::NAN)))
                        .collect::<Vec<_>>()
                        .join(" "))
                    .unwrap_or_default(),
                r["error"]
                    .as_str()
                    .map_or(String::new(), |e| format!("; {e}")),
            );
        }
        eprintln!(
            "level {} Newton solutions, per-field ‖x_MG − x_LU‖/‖x_LU‖: {}",
            v["config"]["level"], nw["field_diff"]
        );
    }
    eprintln!(
        "level {}: per-field ‖r_f‖/‖b_f‖ = [{}], ‖x_f − x_LU,f‖/‖x_LU,f‖ = [{}]{}",
        v["config"]["level"],
        fields.join(", "),
        diffs.join(", "),
        v["error"]
            .as_str()
            .map_or(String::new(), |e| format!("; {e}"))
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let num = |flag: &str, d: f64| value(flag).and_then(|v| v.parse().ok()).unwrap_or(d);
    let smoother = VankaSettings {
        blocks: match value("--blocks").as_deref() {
            Some("cell") => VankaBlocks::Cell,
            _ => VankaBlocks::Patch,
        },
        mode: match value("--mode").as_deref() {
            Some("add") => VankaMode::Additive,
            _ => VankaMode::Multiplicative,
        },
        omega: num("--omega", 1.0),
    };
    let config = Config {
        problem: match value("--problem").as_deref() {
            None | Some("dfg") => Problem::Dfg,
            Some("csm") => Problem::Csm,
            Some("fsi") => Problem::Fsi,
            Some(other) => {
                eprintln!("--problem must be dfg, csm or fsi, got {other}");
                std::process::exit(2);
            }
        },
        state: match value("--state").as_deref() {
            Some("solved") => State::Solved,
            _ => State::Rest,
        },
        level: num("--level", 4.0) as u8,
        coarsest: num("--coarsest", 2.0) as u8,
        mg: MultigridSettings {
            pre: num("--pre", 1.0) as usize,
            post: num("--post", 1.0) as usize,
            cycle: match value("--cycle").as_deref() {
                Some("w") | Some("W") => Cycle::W,
                _ => Cycle::V,
            },
            smoother,
        },
        coarse_op: match value("--coarse-op").as_deref() {
            Some("galerkin") => CoarseOperator::Galerkin,
            _ => CoarseOperator::Rediscretized,
        },
        restart: num("--restart", 50.0) as usize,
        tol: num("--tol", 1e-8),
        max_iter: num("--max-iter", 500.0) as usize,
        newton_steps: num("--newton-steps", 0.0) as usize,
        direct: args.iter().any(|a| a == "--direct"),
        newton: args.iter().any(|a| a == "--newton"),
        coarse_frozen: value("--coarse-affiliation").as_deref() != Some("iterate"),
    };
    let out_dir = PathBuf::from(value("--out").unwrap_or_else(|| "output/mg_benchmark".into()));
    std::fs::create_dir_all(&out_dir).expect("output directory");
    if let Some(levels) = value("--levels") {
        // One child process per level (clean memory peaks).
        let exe = std::env::current_exe().expect("current executable");
        let direct_max = num("--direct-max", 5.0) as u8;
        let pass: Vec<String> = args[1..]
            .iter()
            .scan(false, |skip, a| {
                let s = *skip;
                *skip = a == "--levels" || a == "--direct-max";
                Some((s, a.clone()))
            })
            .filter(|(s, a)| !s && a != "--levels" && a != "--direct-max" && a != "--direct")
            .map(|(_, a)| a)
            .collect();
        let mut rows = Vec::new();
        for l in levels.split(',') {
            let lv: u8 = l.parse().expect("level");
            let mut cmd = std::process::Command::new(&exe);
            cmd.args(&pass).args(["--level", l]);
            if lv <= direct_max {
                cmd.arg("--direct");
            }
            let out = cmd.output().expect("child run");
            eprint!("{}", String::from_utf8_lossy(&out.stderr));
            let text = String::from_utf8_lossy(&out.stdout);
            match text.lines().find(|l| l.starts_with('{')) {
                Some(line) => rows.push(line.to_string()),
                None => eprintln!("level {l}: run failed ({})", out.status),
            }
        }
        print_header();
        for line in rows {
            print_row(&serde_json::from_str(&line).expect("record"));
        }
        return;
    }
    let record = run(&config);
    let line = serde_json::to_string(&record).expect("json");
    println!("{line}");
    let log = out_dir.join("records.jsonl");
    let mut old = std::fs::read_to_string(&log).unwrap_or_default();
    old.push_str(&line);
    old.push('\n');
    std::fs::write(&log, old).expect("write records");
    print_header();
    print_row(&serde_json::from_str(&line).expect("record"));
}
