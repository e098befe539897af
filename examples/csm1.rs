//! csm-1 (Turek & Hron; seed §6.6.1, Table 6.1): the elastic bar bending under gravity in the
//! Fully Eulerian formulation, fluid at rest, stationary state.
//!
//! Run: `cargo run --release --example csm1 -- --gravity 2 --levels 3,4 --cut-depth 3`
//! (writes `docs/results/csm1.json` and `docs/results/csm1.md`).
//!
//! Step 1: for every gravity and target level, build the interface-adapted mesh.
//! Step 2: solve by gravity continuation and the geometric fixed point (`problems::csm`).
//! Step 3: evaluate `u(A)` at the current tip and print / write the table.
use clap::Parser;
use eulerfsi::problems::csm::{self, CsmParams, CsmResult};
use std::io::Write;

#[derive(Parser, Debug)]
struct Args {
    /// Gravities, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "2")]
    gravity: Vec<f64>,
    /// Target levels of the cells around the bar, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "3,4")]
    levels: Vec<u8>,
    /// Depth of the cut-patch quadrature.
    #[arg(long, default_value_t = 3)]
    cut_depth: u32,
    /// Number of initial gravity steps.
    #[arg(long, default_value_t = 2)]
    gravity_steps: usize,
    /// Output directory.
    #[arg(long, default_value = "docs/results")]
    out: String,
    /// Print Newton and fixed-point iterations.
    #[arg(long)]
    verbose: bool,
}

/// One row of the table; `error` is set when the run failed.
#[derive(serde::Serialize)]
struct Row {
    gravity: f64,
    level: u8,
    result: Option<CsmResult>,
    error: Option<String>,
}

/// Runs one configuration.
fn run(g: f64, level: u8, cut_depth: u32, steps: usize, verbose: bool) -> Row {
    let mut p = CsmParams {
        gravity: g,
        target_level: level,
        gravity_steps: steps,
        ..Default::default()
    };
    p.fsi.cut_depth = cut_depth;
    p.newton.verbose = verbose;
    match csm::solve(&p) {
        Ok((r, _)) => Row {
            gravity: g,
            level,
            result: Some(r),
            error: None,
        },
        Err(e) => Row {
            gravity: g,
            level,
            result: None,
            error: Some(e.to_string().chars().take(300).collect()),
        },
    }
}

fn main() {
    let args = Args::parse();
    let mut rows = Vec::new();
    let mut md = String::from(
        "| g | level | h_min | unknowns | u_x(A) [1e-3] | u_y(A) [1e-3] | ref u_x | ref u_y | solves | time [s] |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for &g in &args.gravity {
        for &l in &args.levels {
            let row = run(g, l, args.cut_depth, args.gravity_steps, args.verbose);
            let (rx, ry) = csm::reference(g).unwrap_or((f64::NAN, f64::NAN));
            let line = match (&row.result, &row.error) {
                (Some(r), _) => format!(
                    "| {g} | {l} | {:.4} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {} | {:.1} |",
                    r.h_min,
                    r.n_dofs,
                    1e3 * r.ux_a,
                    1e3 * r.uy_a,
                    1e3 * rx,
                    1e3 * ry,
                    r.solves.len(),
                    r.t_total
                ),
                (None, Some(e)) => format!("| {g} | {l} | – | – | failed | failed | {:.3} | {:.3} | – | – |\n\n  error: {e}\n", 1e3 * rx, 1e3 * ry),
                _ => unreachable!(),
            };
            println!("{line}");
            md.push_str(&line);
            md.push('\n');
            rows.push(row);
        }
    }
    let _ = std::fs::create_dir_all(&args.out);
    let json = serde_json::to_string_pretty(&rows).expect("serializable");
    let write = |name: &str, text: &str| {
        let path = format!("{}/{name}", args.out);
        match std::fs::File::create(&path).and_then(|mut f| f.write_all(text.as_bytes())) {
            Ok(()) => eprintln!("wrote {path}"),
            Err(e) => eprintln!("cannot write {path}: {e}"),
        }
    };
    write("csm1.json", &json);
    write("csm1_table.md", &md);
}
