//! Direct-solver orderings on the DFG 2D-1 Newton Jacobian.
//!
//! The problem: the Q1/Q1 (LPS-stabilized) Navier–Stokes Jacobian of the DFG 2D-1 benchmark
//! (Schäfer & Turek 1996), 3 fields per node, assembled at the Stokes-like initial state (fluid
//! at rest with the parabolic inflow distributed), right-hand side the Newton residual. For one
//! fill-reducing ordering of [`DirectSolver`] it measures the symbolic analysis, the numeric LU,
//! a solve, and the peak resident memory of the process, and checks the residual
//! `‖Ax − b‖/‖b‖`. Each run stores its solution; a run with another ordering on the same level
//! reports the relative difference to the stored COLAMD solution.
//!
//! `--ordering mf` runs the multifrontal LU ([`MultifrontalSolver`], nested dissection) instead
//! (`mf-fund`: fundamental supernodes only; suffix `-refine`: iterative refinement of every
//! solve); it prints the predicted factor size after the symbolic analysis, and
//! `--max-factor-mib M` stops there if the factors would need more. `--problem fsi` takes the
//! fsi-1 Fully Eulerian Jacobian (5 fields, Turek–Hron mesh, at rest) instead of DFG 2D-1.
//! `--threads N` sets the dense kernels' parallelism of faer's LU (default 1 = `Par::Seq`), and
//! the threads of the multifrontal LU (`MultifrontalParams::threads`: concurrent subtrees,
//! parallel dense kernels at the top of the tree); both factorizations run in a rayon pool of
//! that size (`--top-seq`: sequential dense kernels at the top of the tree too; `--nd-bfs-only`:
//! nested dissection without the median-index split). `--refactor N`
//! refactorizes N times and reports the fastest.
//!
//! Run one ordering per process (clean memory peaks):
//!
//! ```text
//! cargo run --release --example solver_benchmark -- --ordering colamd --level 5
//! cargo run --release --example solver_benchmark -- --ordering nd --level 5
//! ```
//!
//! or all orderings of one level, each in its own child process, with a summary table:
//!
//! ```text
//! cargo run --release --example solver_benchmark -- --all --level 5
//! ```
//!
//! Level 5 has 285,504 unknowns, level 6 1,136,256 (needs ~20 GB with COLAMD, 7.8 GB with
//! `mf`); fsi-1 level 4 135,760, level 5 537,760 (more than 23 GB with COLAMD). Results
//! (JSON lines and solutions) go to `output/solver_benchmark/`.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use eulerfsi::assembly::Assembler;
use eulerfsi::fe::dofs::DofHandler;
use eulerfsi::fe::FeQ;
use eulerfsi::ips::reference_solid::turek_hron_bar;
use eulerfsi::mesh::QuadMesh;
use eulerfsi::perf::{peak_memory_mib, reset_peak_memory};
use eulerfsi::physics::fully_eulerian::{FullyEulerian, N_FIELDS};
use eulerfsi::physics::navier_stokes::{FluidParams, NavierStokes};
use eulerfsi::problems::dfg::{self, DfgParams};
use eulerfsi::problems::{csm, fsi1};
use eulerfsi::solver::direct::{DirectSolver, LinearSolver, Ordering};
use eulerfsi::solver::multifrontal::{MultifrontalParams, MultifrontalSolver};
use eulerfsi::solver::ordering::{nested_dissection, NestedDissectionParams};
use eulerfsi::solver::sparse::SparseMatrix;

/// What to run.
#[derive(Clone, Debug)]
pub struct Config {
    /// `dfg` (DFG 2D-1 Navier–Stokes Jacobian) or `fsi` (fsi-1 Fully Eulerian Jacobian).
    pub problem: String,
    /// Global refinement level of the coarse mesh.
    pub level: u8,
    /// Ordering name: `colamd`, `amd`, `nd` (nested dissection, width 1) or `nd2` (width 2)
    /// for faer's LU; `mf` for the multifrontal LU (nested dissection, relaxed supernodes),
    /// `mf-fund` for it with fundamental supernodes only; a suffix `-refine` refines every
    /// solve (`MultifrontalParams::always_refine`).
    pub ordering: String,
    /// Leaf size of nested dissection (nodes).
    pub leaf_size: usize,
    /// Directory for solutions and records.
    pub out_dir: PathBuf,
    /// Multifrontal: `MultifrontalParams::relax_factor`.
    pub relax_factor: usize,
    /// Multifrontal: `MultifrontalParams::block_size` (panel width of the dense LU).
    pub panel: usize,
    /// Threads of the dense kernels (faer `Par`); 1 is `Par::Seq`, the solvers' default.
    pub threads: usize,
    /// Multifrontal runs: stop after the symbolic analysis if the factors would need more.
    pub max_factor_mib: Option<f64>,
    /// Number of refactorizations (`--refactor N`, default 1); the fastest is reported.
    pub refactorizations: usize,
    /// Multifrontal: sequential dense kernels at the top of the tree too (`--top-seq`).
    pub top_seq: bool,
    /// Nested dissection with BFS level-set separators only (`--nd-bfs-only`; default: also
    /// the median-index split, `NestedDissectionParams::index_split`).
    pub nd_bfs_only: bool,
}

/// One measurement.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Record {
    pub problem: String,
    pub level: u8,
    pub ordering: String,
    pub threads: usize,
    pub n_dofs: usize,
    pub nnz: usize,
    pub assembly_seconds: f64,
    pub symbolic_seconds: f64,
    pub numeric_seconds: f64,
    pub refactor_seconds: f64,
    /// CPU seconds (all threads) of the first factorization including the symbolic analysis,
    /// and of the refactorization.
    pub factorize_cpu_seconds: f64,
    pub refactor_cpu_seconds: f64,
    pub solve_seconds: f64,
    /// Resident memory before the factorization (mesh, dofs, matrix), MiB.
    pub base_mib: f64,
    /// Peak resident memory of the process, MiB.
    pub peak_mib: f64,
    /// `‖Ax − b‖ / ‖b‖`.
    pub residual: f64,
    /// `‖x − x_colamd‖ / ‖x_colamd‖` if a COLAMD solution of this level was stored.
    pub diff_to_colamd: Option<f64>,
    /// Entries of the Cholesky factor of `A + Aᵀ` under the nested-dissection ordering (the
    /// fill of an LU without off-structure pivoting is about twice this), ND runs only.
    pub cholesky_nnz_nd: Option<usize>,
    /// Multifrontal runs: stored factor entries, fronts, static pivots, largest live
    /// contribution-block entries.
    pub mf_factor_entries: Option<usize>,
    pub mf_fronts: Option<usize>,
    pub mf_static_pivots: Option<usize>,
    pub mf_max_live_contribution: Option<usize>,
}

/// The solver under test.
enum Solver {
    Faer(DirectSolver),
    Multifrontal(MultifrontalSolver),
}

impl Solver {
    fn get(&mut self) -> &mut dyn LinearSolver {
        match self {
            Solver::Faer(s) => s,
            Solver::Multifrontal(s) => s,
        }
    }

    fn seconds(&self) -> (f64, f64) {
        match self {
            Solver::Faer(s) => (s.last_symbolic_seconds(), s.last_numeric_seconds()),
            Solver::Multifrontal(s) => (s.last_symbolic_seconds(), s.last_numeric_seconds()),
        }
    }
}

fn ordering_of(name: &str, leaf_size: usize) -> Option<Ordering> {
    match name {
        "mf" | "mf-fund" | "mf-refine" | "mf-fund-refine" => Some(Ordering::nested_dissection()),
        "colamd" => Some(Ordering::Colamd),
        "amd" => Some(Ordering::Amd),
        "nd" | "nd2" => Some(Ordering::NestedDissection {
            leaf_size,
            separator_width: if name == "nd2" { 2 } else { 1 },
        }),
        _ => None,
    }
}

fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

fn solution_path(dir: &Path, problem: &str, level: u8, ordering: &str) -> PathBuf {
    let prefix = if problem == "dfg" {
        String::new()
    } else {
        format!("{problem}_")
    };
    dir.join(format!("x_{prefix}level{level}_{ordering}.bin"))
}

/// DFG 2D-1: the Jacobian at the Stokes-like initial state and the residual there.
fn dfg_system(level: u8) -> (SparseMatrix, Vec<f64>) {
    let params = DfgParams::default();
    let mesh = QuadMesh::new(dfg::coarse_mesh(), level).expect("mesh");
    let dofs = DofHandler::new(&mesh, FeQ::Q1, 3);
    let constraints = dfg::constraints(&dofs, params.inflow);
    let mut x0 = vec![0.0; dofs.n_dofs()];
    constraints.distribute(&mut x0);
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
    let assembler = Assembler::new(&dofs);
    let mut a = assembler.new_matrix();
    let mut b = vec![0.0; dofs.n_dofs()];
    assembler.assemble_system(
        &kernel,
        &constraints.homogenized(),
        Some(&x0),
        &mut a,
        &mut b,
        false,
    );
    (a, b)
}

/// fsi-1: the Fully Eulerian Jacobian (5 fields `v, p, u`, Q1) on the uniformly refined
/// Turek–Hron mesh at rest with the inflow distributed (the first Newton matrix), and the
/// residual there (as `examples/mg_benchmark.rs --problem fsi --state rest`).
fn fsi_system(level: u8) -> (SparseMatrix, Vec<f64>) {
    let p = fsi1::Fsi1Params::default();
    let kernel = FullyEulerian::new(FeQ::Q1, p.fsi.clone(), Arc::new(turek_hron_bar()));
    let mesh = QuadMesh::new(csm::coarse_mesh(), level).expect("mesh");
    let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
    let constraints = fsi1::constraints(&dofs, p.inflow);
    let mut x0 = vec![0.0; dofs.n_dofs()];
    constraints.distribute(&mut x0);
    let assembler = Assembler::new(&dofs);
    let mut a = assembler.new_matrix();
    let mut b = vec![0.0; dofs.n_dofs()];
    assembler.assemble_system(
        &kernel,
        &constraints.homogenized(),
        Some(&x0),
        &mut a,
        &mut b,
        false,
    );
    (a, b)
}

/// CPU seconds (user + system, all threads) of this process so far, from `/proc/self/stat`
/// (clock ticks of 1/100 s); NaN where unavailable. On the shared machine the wall times
/// depend on the load; the CPU time much less.
fn cpu_seconds() -> f64 {
    let Ok(s) = std::fs::read_to_string("/proc/self/stat") else {
        return f64::NAN;
    };
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let tick = |i: usize| {
        f.get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(f64::NAN)
    };
    (tick(11) + tick(12)) / 100.0
}

/// Runs one ordering on one level.
///
/// # Panics
/// On an unknown ordering name, mesh or solver failure (this is a benchmark).
pub fn run(config: &Config) -> Record {
    let ordering = ordering_of(&config.ordering, config.leaf_size).expect("unknown ordering");

    // Steps 1-2: mesh, dofs, constraints, state; the Newton Jacobian and residual there.
    let t = Instant::now();
    let (a, b) = if config.problem == "fsi" {
        fsi_system(config.level)
    } else {
        dfg_system(config.level)
    };
    let assembly_seconds = t.elapsed().as_secs_f64();
    let n_dofs = a.n_rows();

    // Step 3: factorize (twice: analysis + first numeric, then a refactorization) and solve.
    reset_peak_memory();
    let base_mib = peak_memory_mib().unwrap_or(f64::NAN);
    let multifrontal = config.ordering.starts_with("mf");
    // faer's LU: the dense kernels' parallelism. The multifrontal LU: its own threads
    // (concurrent subtrees, parallel dense kernels at the top of the tree) on a pool of that
    // size, in which both factorizations run.
    let par = if config.threads > 1 && !multifrontal {
        faer::Par::rayon(config.threads)
    } else {
        faer::Par::Seq
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.threads.max(1))
        .build()
        .expect("thread pool");
    let c0 = cpu_seconds();
    let mut solver = if multifrontal {
        let mut s = MultifrontalSolver::with_params(MultifrontalParams {
            leaf_size: config.leaf_size,
            relaxed_supernodes: !config.ordering.starts_with("mf-fund"),
            relax_factor: config.relax_factor,
            block_size: config.panel,
            always_refine: config.ordering.ends_with("-refine"),
            threads: config.threads.max(1),
            parallel_top_kernels: !config.top_seq,
            index_split: !config.nd_bfs_only,
            ..Default::default()
        });
        s.analyze(&a).expect("symbolic analysis");
        let (entries, max_front) = s.predicted_factor_entries();
        eprintln!(
            "multifrontal: {} fronts, {entries} factor entries ({:.0} MiB), largest front \
             {max_front}, {:.3e} flops",
            s.n_fronts(),
            entries as f64 * 8.0 / 1048576.0,
            s.predicted_flops()
        );
        if let Some(limit) = config.max_factor_mib {
            if entries as f64 * 8.0 / 1048576.0 > limit {
                // The prediction was what was asked for: stop before the numeric phase.
                eprintln!("solver_benchmark: the factors would exceed --max-factor-mib {limit}; stopping after the analysis");
                std::process::exit(3);
            }
        }
        Solver::Multifrontal(s.with_parallelism(par))
    } else {
        Solver::Faer(
            DirectSolver::new()
                .with_ordering(ordering)
                .with_parallelism(par),
        )
    };
    pool.install(|| solver.get().factorize(&a).expect("factorization"));
    let c1 = cpu_seconds();
    let (symbolic_seconds, numeric_seconds) = solver.seconds();
    // `--refactor N` refactorizations: the fastest one's wall and CPU time (the machine is
    // shared; all of them go to stderr).
    let mut refactor_seconds = f64::INFINITY;
    let mut refactor_cpu_seconds = f64::INFINITY;
    for k in 0..config.refactorizations.max(1) {
        let c = cpu_seconds();
        pool.install(|| solver.get().factorize(&a).expect("refactorization"));
        let (wall, cpu) = (solver.seconds().1, cpu_seconds() - c);
        eprintln!(
            "refactorization {}: {wall:.2} s wall, {cpu:.2} s CPU",
            k + 1
        );
        refactor_seconds = refactor_seconds.min(wall);
        refactor_cpu_seconds = refactor_cpu_seconds.min(cpu);
    }
    let factorize_cpu_seconds = c1 - c0;
    let mut x = b.clone();
    let ts = Instant::now();
    solver.get().solve_in_place(&mut x).expect("solve");
    let solve_seconds = ts.elapsed().as_secs_f64();
    let peak_mib = peak_memory_mib().unwrap_or(f64::NAN);
    let mf_stats = match &solver {
        Solver::Multifrontal(s) => Some((
            s.factor_entries(),
            s.n_fronts(),
            s.n_static_pivots(),
            s.max_live_contribution(),
        )),
        Solver::Faer(_) => None,
    };
    drop(solver);
    let cholesky_nnz_nd = match ordering {
        Ordering::NestedDissection {
            leaf_size,
            separator_width,
        } => {
            use faer::sparse::linalg::cholesky::{factorize_symbolic_cholesky, SymmetricOrdering};
            let p = a.pattern();
            let params = NestedDissectionParams {
                leaf_size,
                separator_width,
                index_split: !config.nd_bfs_only,
            };
            let (_, perm) = nested_dissection(p.n_rows(), p.row_ptr(), p.col_idx(), params);
            let view = faer::sparse::SymbolicSparseColMatRef::new_checked(
                p.n_rows(),
                p.n_rows(),
                p.row_ptr(),
                None,
                p.col_idx(),
            );
            let perm = faer::perm::PermRef::new_checked(&perm.fwd, &perm.inv, p.n_rows());
            factorize_symbolic_cholesky(
                view,
                faer::Side::Upper,
                SymmetricOrdering::Custom(perm),
                Default::default(),
            )
            .ok()
            .map(|s| s.len_val())
        }
        _ => None,
    };

    // Step 4: residual, comparison with the stored COLAMD solution.
    let mut ax = vec![0.0; b.len()];
    a.matvec_into(&x, &mut ax);
    let res: Vec<f64> = ax.iter().zip(&b).map(|(p, q)| p - q).collect();
    let residual = norm(&res) / norm(&b);
    std::fs::create_dir_all(&config.out_dir).expect("output directory");
    let bytes: Vec<u8> = x.iter().flat_map(|v| v.to_le_bytes()).collect();
    std::fs::write(
        solution_path(
            &config.out_dir,
            &config.problem,
            config.level,
            &config.ordering,
        ),
        bytes,
    )
    .expect("write solution");
    let diff_to_colamd = std::fs::read(solution_path(
        &config.out_dir,
        &config.problem,
        config.level,
        "colamd",
    ))
    .ok()
    .filter(|r| r.len() == 8 * x.len())
    .map(|r| {
        let xr: Vec<f64> = r
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().unwrap()))
            .collect();
        let d: Vec<f64> = x.iter().zip(&xr).map(|(p, q)| p - q).collect();
        norm(&d) / norm(&xr)
    });
    Record {
        problem: config.problem.clone(),
        level: config.level,
        ordering: config.ordering.clone(),
        threads: config.threads,
        n_dofs,
        nnz: a.pattern().n_nonzeros(),
        assembly_seconds,
        symbolic_seconds,
        numeric_seconds,
        refactor_seconds,
        factorize_cpu_seconds,
        refactor_cpu_seconds,
        solve_seconds,
        base_mib,
        peak_mib,
        residual,
        diff_to_colamd,
        cholesky_nnz_nd,
        mf_factor_entries: mf_stats.map(|m| m.0),
        mf_fronts: mf_stats.map(|m| m.1),
        mf_static_pivots: mf_stats.map(|m| m.2),
        mf_max_live_contribution: mf_stats.map(|m| m.3),
    }
}

fn print_header() {
    println!(
        "| level | unknowns | ordering | symbolic (s) | numeric (s) | refactor (s) | solve (s) \
         | CPU analysis + numeric / refactor (s) | base (MiB) | peak (MiB) | ‖Ax−b‖/‖b‖ \
         | ‖x−x_colamd‖/‖x_colamd‖ |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
}

fn print_row(r: &Record) {
    println!(
        "| {} {} | {} | {} | {:.2} | {:.2} | {:.2} | {:.3} | {:.1} / {:.1} | {:.0} | {:.0} | {:.1e} \
         | {} |",
        r.problem,
        r.level,
        r.n_dofs,
        r.ordering,
        r.symbolic_seconds,
        r.numeric_seconds,
        r.refactor_seconds,
        r.solve_seconds,
        r.factorize_cpu_seconds,
        r.refactor_cpu_seconds,
        r.base_mib,
        r.peak_mib,
        r.residual,
        r.diff_to_colamd
            .map_or("—".to_string(), |d| format!("{d:.1e}")),
    );
}

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let value = |flag: &str| {
        args.iter()
            .position(|a| a == flag)
            .and_then(|i| args.get(i + 1).cloned())
    };
    let config = Config {
        problem: value("--problem").unwrap_or_else(|| "dfg".into()),
        level: value("--level").and_then(|v| v.parse().ok()).unwrap_or(5),
        ordering: value("--ordering").unwrap_or_else(|| "nd".into()),
        leaf_size: value("--leaf-size")
            .and_then(|v| v.parse().ok())
            .unwrap_or(64),
        out_dir: value("--out")
            .map(PathBuf::from)
            .unwrap_or_else(|| PathBuf::from("output/solver_benchmark")),
        relax_factor: value("--relax").and_then(|v| v.parse().ok()).unwrap_or(1),
        panel: value("--panel").and_then(|v| v.parse().ok()).unwrap_or(8),
        threads: value("--threads").and_then(|v| v.parse().ok()).unwrap_or(1),
        max_factor_mib: value("--max-factor-mib").and_then(|v| v.parse().ok()),
        refactorizations: value("--refactor")
            .and_then(|v| v.parse().ok())
            .unwrap_or(1),
        top_seq: args.iter().any(|a| a == "--top-seq"),
        nd_bfs_only: args.iter().any(|a| a == "--nd-bfs-only"),
    };
    if args.iter().any(|a| a == "--all") {
        // COLAMD first: the others compare with its stored solution.
        let exe = std::env::current_exe().expect("current executable");
        let orderings = value("--orderings").unwrap_or_else(|| "colamd,nd".into());
        let mut records = Vec::new();
        for o in orderings.split(',') {
            let out = std::process::Command::new(&exe)
                .args(["--ordering", o, "--level", &config.level.to_string()])
                .args(["--leaf-size", &config.leaf_size.to_string()])
                .args(["--threads", &config.threads.to_string()])
                .args(["--refactor", &config.refactorizations.to_string()])
                .args(["--problem", &config.problem])
                .args(["--out", config.out_dir.to_str().expect("utf-8 path")])
                .output()
                .expect("child run");
            let text = String::from_utf8_lossy(&out.stdout);
            eprint!("{}", String::from_utf8_lossy(&out.stderr));
            match text.lines().find(|l| l.starts_with('{')) {
                Some(line) => records.push(line.to_string()),
                None => eprintln!("{o}: run failed ({})", out.status),
            }
        }
        print_header();
        for line in records {
            let v: serde_json::Value = serde_json::from_str(&line).expect("record");
            let f = |k: &str| v[k].as_f64().unwrap_or(f64::NAN);
            print_row(&Record {
                problem: v["problem"].as_str().unwrap_or("dfg").into(),
                level: v["level"].as_u64().unwrap_or(0) as u8,
                ordering: v["ordering"].as_str().unwrap_or("?").into(),
                threads: v["threads"].as_u64().unwrap_or(1) as usize,
                n_dofs: v["n_dofs"].as_u64().unwrap_or(0) as usize,
                nnz: v["nnz"].as_u64().unwrap_or(0) as usize,
                assembly_seconds: f("assembly_seconds"),
                symbolic_seconds: f("symbolic_seconds"),
                numeric_seconds: f("numeric_seconds"),
                refactor_seconds: f("refactor_seconds"),
                factorize_cpu_seconds: f("factorize_cpu_seconds"),
                refactor_cpu_seconds: f("refactor_cpu_seconds"),
                solve_seconds: f("solve_seconds"),
                base_mib: f("base_mib"),
                peak_mib: f("peak_mib"),
                residual: f("residual"),
                diff_to_colamd: v["diff_to_colamd"].as_f64(),
                cholesky_nnz_nd: v["cholesky_nnz_nd"].as_u64().map(|c| c as usize),
                mf_factor_entries: v["mf_factor_entries"].as_u64().map(|c| c as usize),
                mf_fronts: v["mf_fronts"].as_u64().map(|c| c as usize),
                mf_static_pivots: v["mf_static_pivots"].as_u64().map(|c| c as usize),
                mf_max_live_contribution: v["mf_max_live_contribution"]
                    .as_u64()
                    .map(|c| c as usize),
            });
        }
        return;
    }
    let record = run(&config);
    let line = serde_json::to_string(&record).expect("json");
    println!("{line}");
    std::fs::create_dir_all(&config.out_dir).expect("output directory");
    let log = config.out_dir.join("records.jsonl");
    let mut old = std::fs::read_to_string(&log).unwrap_or_default();
    old.push_str(&line);
    old.push('\n');
    std::fs::write(&log, old).expect("write records");
    print_header();
    print_row(&record);
}
