//! csm-1 (Turek & Hron; seed §6.6.1, Table 6.1): the elastic bar bending under gravity in the
//! Fully Eulerian formulation, fluid at rest, stationary state.
//!
//! Run: `cargo run --release --example csm1 -- --gravity 2,4,8 --levels 3,4,5`
//! (writes `csm1.json`, `csm1_table.md` and one `csm1_g{g}_l{level}_steps.jsonl` per run into
//! `--out`, default `docs/results`; the JSON and the table are rewritten after every run, the
//! step log after every time step, so an interrupted study keeps what it had).
//!
//! Step 1: for every gravity and target level, build the interface-adapted mesh.
//! Step 2: march to the stationary limit by backward-Euler pseudo-time stepping with the mesh
//!         following the interface (`problems::csm::solve_pseudo_time`; `--method continuation`
//!         runs the older gravity continuation with the geometric fixed point instead).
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
    /// `pseudo-time` (default) or `continuation`.
    #[arg(long, default_value = "pseudo-time")]
    method: String,
    /// Gravity ramp time (s) of the pseudo-time path (0: at once).
    #[arg(long, default_value_t = 1.0)]
    ramp: f64,
    /// Initial time step (s).
    #[arg(long, default_value_t = 0.05)]
    k0: f64,
    /// Largest time step (s).
    #[arg(long, default_value_t = 2.0)]
    k_max: f64,
    /// Geometric iterations per time step (1: domain frozen at the old step).
    #[arg(long, default_value_t = 1)]
    geometry_iterations: usize,
    /// Remesh every this many steps.
    #[arg(long, default_value_t = 2)]
    remesh_every: usize,
    /// Largest solid motion per time step in smallest cell diameters.
    #[arg(long, default_value_t = 1.0)]
    max_move: f64,
    /// Reject (and retry smaller) a step whose Newton solve needs more iterations than this.
    #[arg(long, default_value_t = 15)]
    max_step_iterations: usize,
    /// Fluid viscosity ν_f (diagnostics; default of `CsmParams`).
    #[arg(long)]
    nu_f: Option<f64>,
    /// Harmonic extension weight α_u (default of `CsmParams`).
    #[arg(long)]
    alpha_u: Option<f64>,
    /// Element: q1 (cells) or q2 (patches).
    #[arg(long, default_value = "q1")]
    element: String,
    /// Width of the refined band around the interface (target cell diameters).
    #[arg(long, default_value_t = 2.0)]
    band: f64,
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
fn run(g: f64, level: u8, args: &Args) -> Row {
    let mut p = CsmParams {
        gravity: g,
        target_level: level,
        gravity_steps: args.gravity_steps,
        band: args.band,
        ..Default::default()
    };
    p.fsi.cut_depth = args.cut_depth;
    p.element = match args.element.as_str() {
        "q2" => eulerfsi::fe::FeQ::Q2,
        _ => eulerfsi::fe::FeQ::Q1,
    };
    if let Some(nu) = args.nu_f {
        p.fsi.nu_f = nu;
    }
    if let Some(a) = args.alpha_u {
        p.fsi.alpha_u = a;
    }
    p.newton.verbose = args.verbose;
    let pt = &mut p.pseudo_time;
    pt.ramp_time = args.ramp;
    pt.settings.k0 = args.k0;
    pt.settings.k_max = args.k_max;
    pt.geometry_iterations = args.geometry_iterations;
    pt.remesh_every = args.remesh_every;
    pt.max_move_cells = args.max_move;
    pt.settings.max_accepted_iterations = args.max_step_iterations;
    let log_path = format!("{}/csm1_g{g}_l{level}_steps.jsonl", args.out);
    let mut log = std::fs::File::create(&log_path).ok();
    let mut on_step = |s: &eulerfsi::solver::time::StepRecord| {
        let line = serde_json::to_string(s).expect("serializable");
        if args.verbose {
            eprintln!("step {line}");
        }
        if let Some(f) = log.as_mut() {
            let _ = writeln!(f, "{line}");
        }
    };
    let res = if args.method == "continuation" {
        csm::solve(&p)
    } else {
        csm::solve_pseudo_time(&p, &mut on_step)
    };
    match res {
        Ok((r, sol)) => {
            let tag = format!("csm1_g{g}_l{level}");
            if let Err(e) = csm::write_pictures(std::path::Path::new(&args.out), &tag, &sol) {
                eprintln!("cannot write the pictures of {tag}: {e}");
            }
            Row {
                gravity: g,
                level,
                result: Some(r),
                error: None,
            }
        }
        Err(e) => Row {
            gravity: g,
            level,
            result: None,
            error: Some(e.to_string().chars().take(3000).collect()),
        },
    }
}

fn main() {
    let args = Args::parse();
    let _ = std::fs::create_dir_all(&args.out);
    let mut rows = Vec::new();
    let mut md = String::from(
        "| g | level | h_min | unknowns | u_x(A) [1e-3] | u_y(A) [1e-3] | ref u_x | ref u_y | err u_x | err u_y | steps / solves | stationary | tip osc. u_y [1e-3] | max abs v | lowest solid y | time [s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for &g in &args.gravity {
        for &l in &args.levels {
            let row = run(g, l, &args);
            let (rx, ry) = csm::reference(g).unwrap_or((f64::NAN, f64::NAN));
            let line = match (&row.result, &row.error) {
                (Some(r), _) => format!(
                    "| {g} | {l} | {:.4} | {} | {:.3} | {:.3} | {:.3} | {:.3} | {:.2} % | {:.2} % | {} | {} | {:.3} | {:.1e} | {:.4} | {:.1} |",
                    r.h_min,
                    r.n_dofs,
                    1e3 * r.ux_a,
                    1e3 * r.uy_a,
                    1e3 * rx,
                    1e3 * ry,
                    100.0 * (r.ux_a - rx) / rx.abs(),
                    100.0 * (r.uy_a - ry) / ry.abs(),
                    r.steps.len().max(r.solves.len()),
                    r.stationary,
                    1e3 * r.tip_oscillation[1],
                    r.max_velocity,
                    r.lowest_solid_y,
                    r.t_total
                ),
                (None, Some(e)) => format!("| {g} | {l} | – | – | failed | failed | {:.3} | {:.3} | – | – |\n\n  error: {e}\n", 1e3 * rx, 1e3 * ry),
                _ => unreachable!(),
            };
            println!("{line}");
            md.push_str(&line);
            md.push('\n');
            rows.push(row);
            let json = serde_json::to_string_pretty(&rows).expect("serializable");
            write(&args.out, "csm1.json", &json);
            write(&args.out, "csm1_table.md", &md);
        }
    }
}

fn write(dir: &str, name: &str, text: &str) {
    let path = format!("{dir}/{name}");
    match std::fs::File::create(&path).and_then(|mut f| f.write_all(text.as_bytes())) {
        Ok(()) => eprintln!("wrote {path}"),
        Err(e) => eprintln!("cannot write {path}: {e}"),
    }
}
