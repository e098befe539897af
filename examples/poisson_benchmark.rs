//! # Performance of the foundation: Q1 Poisson at about 1e5 and 1e6 unknowns
//!
//! Times every phase — mesh build, dof numbering, constraints, sparsity pattern, colouring,
//! assembly, symbolic and numeric LU factorization, solve — with 1 and with 2 threads, and
//! reports the peak memory. "setup" is mesh + dofs + constraints + pattern + colouring
//! (everything before the first assembly). The table goes to `docs/PERFORMANCE.md`.
//!
//! Run: `cargo run --release --example poisson_benchmark [-- --small] [--setup-only]
//! [--repeat N]`. `--setup-only` skips the LU factorization and solve; `--repeat N` runs every
//! configuration `N` times (one row each).

use eulerfsi::assembly::Assembler;
use eulerfsi::fe::{AffineConstraints, DofHandler, FeQ};
use eulerfsi::mesh::{coarse, QuadMesh};
use eulerfsi::physics::poisson::Poisson;
use eulerfsi::problems::poisson::{exact, rhs};
use eulerfsi::solver::direct::{DirectSolver, LinearSolver};
use std::sync::Arc;
use std::time::Instant;

fn run(nx: usize, ny: usize, level: u8, threads: usize, lu: bool) -> eulerfsi::Result<()> {
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap();
    pool.install(|| {
        let t = Instant::now();
        let cm = Arc::new(coarse::rectangle([0.0, 0.0], [nx as f64, ny as f64], nx, ny)?);
        let mesh = QuadMesh::new(cm, level)?;
        let t_mesh = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, 1);
        let t_dofs = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut c = AffineConstraints::hanging_nodes(&dofs);
        c.add_dirichlet(&dofs, &[0, 1, 2, 3], 0, |x| exact(x).0);
        c.close();
        let t_constraints = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let pattern = Arc::new(dofs.sparsity_pattern());
        let t_pattern = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let asm = Assembler::with_pattern(&dofs, pattern);
        let t_colour = t.elapsed().as_secs_f64();
        let t_setup = t_mesh + t_dofs + t_constraints + t_pattern + t_colour;
        let mut a = asm.new_matrix();
        let mut b = vec![0.0; dofs.n_dofs()];
        let kernel = Poisson { fe: FeQ::Q1, f: rhs };
        // Warm-up, then the timed assembly.
        asm.assemble_system(&kernel, &c, None, &mut a, &mut b, true);
        let t = Instant::now();
        asm.assemble_system(&kernel, &c, None, &mut a, &mut b, true);
        let t_asm = t.elapsed().as_secs_f64();
        let lu_cols = if lu {
            let mut s = DirectSolver::new();
            s.factorize(&a)?;
            let (t_sym, t_num) = (s.last_symbolic_seconds(), s.last_numeric_seconds());
            let t = Instant::now();
            s.solve_in_place(&mut b)?;
            let t_solve = t.elapsed().as_secs_f64();
            format!("{t_sym:.2} | {t_num:.2} | {t_solve:.3}")
        } else {
            "— | — | —".to_string()
        };
        let cells = mesh.n_active_cells() as f64;
        println!(
            "| {:>9} | {:>9} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} | **{:.3}** | {:.3} ({:.2} Mcells/s) | {:.2} | {} | {:.0} |",
            dofs.n_dofs(),
            mesh.n_active_cells(),
            threads,
            t_mesh,
            t_dofs,
            t_constraints,
            t_pattern,
            t_colour,
            t_setup,
            t_asm,
            cells / t_asm / 1e6,
            t_setup / t_asm,
            lu_cols,
            eulerfsi::perf::peak_memory_mib().unwrap_or(f64::NAN)
        );
        Ok(())
    })
}

fn main() -> eulerfsi::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let small = args.iter().any(|a| a == "--small");
    let lu = !args.iter().any(|a| a == "--setup-only");
    let repeat: usize = args
        .iter()
        .position(|a| a == "--repeat")
        .and_then(|i| args.get(i + 1))
        .map_or(1, |s| s.parse().expect("--repeat N"));
    println!("| unknowns | cells | threads | mesh (s) | dofs (s) | constraints (s) | pattern (s) | colouring (s) | setup (s) | assembly (s) | setup / assembly | symbolic LU (s) | numeric LU (s) | solve (s) | peak memory (MiB) |");
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|");
    let sizes: &[(usize, usize, u8)] = if small {
        &[(3, 2, 5)]
    } else {
        &[(3, 2, 7), (4, 4, 8)]
    };
    for &(nx, ny, level) in sizes {
        for threads in [1, 2] {
            for _ in 0..repeat {
                eulerfsi::perf::reset_peak_memory();
                run(nx, ny, level, threads, lu)?;
            }
        }
    }
    Ok(())
}
