//! # The falling elastic ball that touches the bottom and bounces (seed §6.6.3)
//!
//! An elastic disk (radius 0.4, `ρ̂_s = 1e3`, `μ_s = 1e4`, `λ_s = 4e4`) falls under gravity
//! `γ_s` (solid only) through a viscous fluid (`ρ_f = 1e3`, `ν_f = 1e-2`) in `(-1, 1)²` with a
//! no-slip bottom and open top and sides, touches the bottom, is compressed and bounces off
//! (BENCHMARKS §3; seed Tables 6.3, 6.4, Figs. 6.4–6.7). Fully Eulerian, Q1, backward Euler (or a
//! θ-scheme, `--theta`, `--shifted-cn`) with the old solution transferred along the IPS map
//! ([`eulerfsi::problems::ball`]).
//!
//! Run (every combination of `--levels` and `--dts`, one after the other):
//! ```text
//! cargo build --release --example falling_ball
//! target/release/examples/falling_ball --levels 5 --dts 0.01            # ~10-30 min
//! target/release/examples/falling_ball --levels 5,6 --dts 0.01,0.005 --resume
//! target/release/examples/falling_ball --report-only                    # tables and plots
//! ```
//! Each run writes into `--out` (default `docs/results/falling_ball`) a folder `h{L}_k{dt}`
//! (prefixed by `--tag`): `params.json`, `series.jsonl` (one row per step, written as computed),
//! `checkpoint.{json,bin}` (`--resume` continues from there), `result.json`, the snapshots
//! `snapshot_t*.png` at the seed's times and `ball.pvd` + `ball_*.vtu` (every `--vtu-every`
//! steps). The report step reads *only* these files and writes the plots and
//! `docs/results/falling_ball.md` (with `notes.md` of the output folder included verbatim).
//!
//! Step 1: parameters of each run. Step 2: time stepping with snapshots and VTU output.
//! Step 3: plots of the time series. Step 4: the tables against the seed's.

use clap::Parser;
use eulerfsi::output::record::{read_series, SERIES_FILE};
use eulerfsi::output::vtu::write_pvd;
use eulerfsi::problems::ball::{
    self, BallParams, BallResult, PlotRun, StepRow, SEED_BOUNCE_VELOCITY, SEED_FALL_VELOCITY,
    SEED_MASS_ERROR,
};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The seed's snapshot times (Fig. 6.4).
const SNAPSHOT_TIMES: [f64; 6] = [0.0, 0.71, 0.96, 1.035, 1.125, 1.38];

#[derive(Parser, Debug)]
struct Args {
    /// Mesh levels `L` (h = 2^-L), comma separated.
    #[arg(long, value_delimiter = ',', default_value = "5")]
    levels: Vec<u8>,
    /// Time steps, comma separated.
    #[arg(long, value_delimiter = ',', default_value = "0.01")]
    dts: Vec<f64>,
    /// Gravity γ_s of the solid [default: the calibrated `ball::GAMMA_S`].
    #[arg(long)]
    gravity: Option<f64>,
    /// Kinematic viscosity ν_f of the fluid [default: the benchmark's 1e-2]; other values are
    /// diagnostics only (not the benchmark).
    #[arg(long)]
    viscosity: Option<f64>,
    /// Final time.
    #[arg(long, default_value_t = 2.0)]
    t_end: f64,
    /// Stop a run once the first contact (minimum of J_v) has been passed by 0.05 s
    /// (calibration runs).
    #[arg(long)]
    stop_after_contact: bool,
    /// Prefix of the run folders (e.g. `cal_g3.0_`).
    #[arg(long, default_value = "")]
    tag: String,
    /// Output folder of the runs.
    #[arg(long, default_value = "docs/results/falling_ball")]
    out: PathBuf,
    /// The report.
    #[arg(long, default_value = "docs/results/falling_ball.md")]
    doc: PathBuf,
    /// Continue runs from their checkpoints.
    #[arg(long)]
    resume: bool,
    /// Write a VTU file every this many steps (0: none).
    #[arg(long, default_value_t = 10)]
    vtu_every: usize,
    /// The run whose snapshots the report shows (if absent: the longest run with snapshots).
    #[arg(long, default_value = "lmwfc0.5_g4.8_s11_h5_k0.01")]
    snapshot_run: String,
    /// The time-series plots show the runs that reached at least this time.
    #[arg(long, default_value_t = 1.5)]
    plot_min_t: f64,
    /// Only regenerate plots and the report from the files in `--out`.
    #[arg(long)]
    report_only: bool,
    /// Natural data for u on the bottom too (only v = 0 there; the default).
    #[arg(long)]
    free_u_bottom: bool,
    /// u = 0 on the bottom (the first choice; see `problems::ball`).
    #[arg(long)]
    fix_u_bottom: bool,
    /// Print every Newton iteration.
    #[arg(long)]
    verbose: bool,
    /// faer's LU (COLAMD) of the equilibrated matrix instead of the multifrontal LU (default).
    #[arg(long)]
    colamd_lu: bool,
    /// Locally modified finite elements on the interface patches (`FsiParams::locally_modified`):
    /// the default; the flag is accepted for the old command lines of the records.
    #[arg(long, conflicts_with = "cut_rule")]
    locally_modified: bool,
    /// The cut-cell quadrature on interface patches instead of the locally modified patches
    /// (γ_s is not calibrated for it).
    #[arg(long)]
    cut_rule: bool,
    /// Where the locally modified patches put their moved nodes: `node-value` (the node's own
    /// initial point on `∂Ŝ`, the default, `BallParams::default()`) or `interpolated` (the Q1
    /// interpolant's crossing, the default before session 23; `FsiParams::crossing_rule`).
    #[arg(long, default_value_t = BallParams::default().fsi.crossing_rule)]
    crossing_rule: eulerfsi::ips::modified::CrossingRule,
    /// Geometric iterations per step (re-freezing the domain; `BallParams::geometry_iterations`).
    #[arg(long, default_value_t = BallParams::default().geometry_iterations)]
    geometry_iterations: usize,
    /// Relaxation ω ∈ (0, 1] of the geometric iteration: the next domain frozen at
    /// `x_f + ω (x − x_f)` (`BallParams::geometry_relaxation`; 1: at the last solution)
    #[arg(long, default_value_t = BallParams::default().geometry_relaxation)]
    geometry_relaxation: f64,
    /// Fail a step whose re-frozen Newton solve fails (no `BallParams::geometry_fallback`).
    #[arg(long)]
    no_geometry_fallback: bool,
    /// Keep the bottom nodes fluid in the affiliation, at this many h outside the reference
    /// ball (`BallParams::wall_film`; 0: off).
    #[arg(long, default_value_t = BallParams::default().wall_film)]
    wall_film: f64,
    /// Refine the strip y < -1 + --wall-band this many levels more than the ball's h (uniform
    /// mesh only; the wall film then counts in the strip's cells: `BallParams::wall_refinements`).
    #[arg(long, default_value_t = BallParams::default().wall_refinements)]
    wall_refinements: u8,
    /// Height of the refined strip along the bottom (`BallParams::wall_band`).
    #[arg(long, default_value_t = BallParams::default().wall_band)]
    wall_band: f64,
    /// Subdivision depth of the solid functionals' quadrature (mass, volume, J_v; not the
    /// equations: `BallParams::functional_depth`).
    #[arg(long, default_value_t = BallParams::default().functional_depth)]
    functional_depth: u32,
    /// Evaluate the solid functionals on the resolved modified patches' solid triangles
    /// (`BallParams::functionals_on_modified`).
    #[arg(long)]
    functionals_on_modified: bool,
    /// Transfer the old solution at the modified patches' own (moved) nodes
    /// (`BallParams::moved_node_transfer`).
    #[arg(long)]
    moved_node_transfer: bool,
    /// How the transfer evaluates the old solution (`BallParams::transfer_eval`): q1, q2-velocity
    /// (the patch's biquadratic interpolant for the velocity), q2 (for every field) or
    /// q2-off-interface (every field, Q1 on the patches the old interface cuts)
    #[arg(long, default_value = "q1")]
    transfer_eval: eulerfsi::problems::ball::TransferEval,
    /// The transfer recomputed at every Newton iterate with its derivative in the Jacobian
    /// (`BallParams::newton_transfer`).
    #[arg(long)]
    newton_transfer: bool,
    /// The domain re-frozen at every Newton iterate with the moved nodes' shape derivative in
    /// the Jacobian (`BallParams::newton_geometry`).
    #[arg(long)]
    newton_geometry: bool,
    /// The transfer linearized at each geometric iterate, its derivative in the Jacobian
    /// (`BallParams::linearized_transfer`).
    #[arg(long)]
    linearized_transfer: bool,
    /// Start each step's Newton solve from the linear extrapolation `2 Uⁿ⁻¹ − Uⁿ⁻²`
    /// (`BallParams::linear_predictor`).
    #[arg(long)]
    linear_predictor: bool,
    /// Points of the IPS solid beyond the `J` guard stay solid, every solid point's stress
    /// evaluated with its principal stretches saturated smoothly inside the guard's square roots
    /// (`FsiParams::fold_clamp`), instead of switching such points to fluid.
    #[arg(long)]
    fold_clamp: bool,
    /// θ of the θ-scheme (`BallParams::theta`; 1: backward Euler).
    #[arg(long, default_value_t = 1.0)]
    theta: f64,
    /// Shifted Crank–Nicolson: θ = 1/2 + k (overrides `--theta`).
    #[arg(long)]
    shifted_cn: bool,
    /// DIAGNOSTIC, not the benchmark: free slip on the bottom (only v_y = 0;
    /// `BallParams::bottom_free_slip`). May be switched on when resuming a no-slip checkpoint.
    #[arg(long)]
    bottom_free_slip: bool,
    /// Also plot the time series of only these runs (folder names, comma separated) into
    /// `--out/COMPARE_DIR` (`--compare-dir`, default `compare`), to see two or three runs
    /// without the others.
    #[arg(long, value_delimiter = ',')]
    compare: Vec<String>,
    /// Subfolder of `--out` for the `--compare` plots.
    #[arg(long, default_value = "compare")]
    compare_dir: String,
    /// DIAGNOSTIC, not the benchmark: a neo-Hookean ball instead of St. Venant–Kirchhoff
    /// (`FsiParams::solid_model`; same Lamé parameters, no limit point under compression).
    #[arg(long)]
    neo_hooke: bool,
    /// The `J` guard `d` (`FsiParams::solid_det_min`): points of the IPS solid with
    /// `J = det(I − ∇u)` outside `[d, 1/d]` are fluid, or with `--fold-clamp` the bound of the
    /// saturated principal stretches (`√d … 1/√d`, onset at `d^{1/4}`) [default: 0.2].
    #[arg(long)]
    solid_det_min: Option<f64>,
    /// Newton iterations per frozen-domain solve.
    #[arg(long, default_value_t = BallParams::default().newton.max_iterations)]
    newton_max_iter: usize,
    /// How often a failed step may be split into two half steps (`BallParams::max_halvings`).
    #[arg(long, default_value_t = BallParams::default().max_halvings)]
    max_halvings: u32,
    /// Keep the factorized Jacobian while a Newton step reduces the residual at least by this
    /// factor (`BallParams::refactor_rate`, in (0, 1]).
    #[arg(long, default_value_t = BallParams::default().refactor_rate)]
    refactor_rate: f64,
    /// On re-freezing the domain, re-interpolate the iterate at the nodes whose position
    /// changes (`BallParams::refreeze_transfer`).
    #[arg(long)]
    refreeze_transfer: bool,
}

fn main() {
    if let Err(e) = run(Args::parse()) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run(args: Args) -> eulerfsi::Result<()> {
    std::fs::create_dir_all(&args.out).map_err(|e| eulerfsi::Error::io(&args.out, e))?;
    if !args.report_only {
        for &level in &args.levels {
            for &dt in &args.dts {
                // Step 1: the parameters of this run.
                let mut p = BallParams::default();
                p.refinements = level;
                p.dt = dt;
                p.t_end = args.t_end;
                if let Some(g) = args.gravity {
                    p.fsi.gravity = g;
                }
                if let Some(nu) = args.viscosity {
                    p.fsi.nu_f = nu;
                }
                p.newton.verbose = args.verbose;
                p.fix_u_bottom = args.fix_u_bottom && !args.free_u_bottom;
                p.multifrontal = !args.colamd_lu;
                p.fsi.locally_modified = args.locally_modified || !args.cut_rule;
                p.fsi.crossing_rule = args.crossing_rule;
                p.newton.max_iterations = args.newton_max_iter;
                p.max_halvings = args.max_halvings;
                p.refactor_rate = args.refactor_rate;
                p.refreeze_transfer = args.refreeze_transfer;
                p.geometry_fallback = !args.no_geometry_fallback;
                p.geometry_iterations = args.geometry_iterations;
                p.geometry_relaxation = args.geometry_relaxation;
                p.wall_film = args.wall_film;
                p.wall_refinements = args.wall_refinements;
                p.wall_band = args.wall_band;
                p.functional_depth = args.functional_depth;
                p.functionals_on_modified = args.functionals_on_modified;
                p.moved_node_transfer = args.moved_node_transfer;
                p.transfer_eval = args.transfer_eval;
                p.newton_transfer = args.newton_transfer;
                p.newton_geometry = args.newton_geometry;
                p.linearized_transfer = args.linearized_transfer;
                p.linear_predictor = args.linear_predictor;
                p.fsi.fold_clamp = args.fold_clamp;
                p.bottom_free_slip = args.bottom_free_slip;
                if let Some(d) = args.solid_det_min {
                    p.fsi.solid_det_min = d;
                }
                if args.neo_hooke {
                    p.fsi.solid_model = eulerfsi::physics::solid_law::SolidModel::NeoHooke;
                }
                p.theta = if args.shifted_cn {
                    0.5 + dt
                } else {
                    args.theta
                };
                let dir = args.out.join(format!("{}h{level}_k{dt}", args.tag));
                run_one(&p, &dir, &args)?;
            }
        }
    }
    report(&args)
}

/// Step 2: one run with its snapshots and VTU series.
fn run_one(p: &BallParams, dir: &Path, args: &Args) -> eulerfsi::Result<()> {
    std::fs::create_dir_all(dir).map_err(|e| eulerfsi::Error::io(dir, e))?;
    write_json(&dir.join("params.json"), p)?;
    let mut pvd: Vec<(f64, String)> = if args.resume {
        std::fs::read_to_string(dir.join("pvd.json"))
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok())
            .unwrap_or_default()
    } else {
        Vec::new()
    };
    let mut jv_min = (f64::INFINITY, 0.0);
    let label = dir
        .file_name()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_default();
    let mut observe = |v: &ball::StepView| -> eulerfsi::Result<bool> {
        let (st, row) = (v.state, v.row);
        eprintln!(
            "{label}: step {:4} t = {:.3} J_v = {:+.4} gap = {:.4} vol = {:.5} mass err {:+.3e} Newton {} ({} sub) {:.1} s",
            row.step, row.t, row.jv, row.gap, row.volume, row.mass_error / ball::exact_mass(p),
            row.newton_iterations, row.substeps, row.seconds
        );
        for ts in SNAPSHOT_TIMES {
            if (row.t - ts).abs() < 0.5 * p.dt + 1e-12 {
                let name = format!("snapshot_t{ts:.3}.png");
                ball::write_snapshot(&dir.join(&name), st, &format!("t = {:.3}", row.t), None)?;
                if ts > 0.9 && ts < 1.2 {
                    let zoom = ([-0.6, -1.0], [0.6, -0.55]);
                    let name = format!("snapshot_t{ts:.3}_zoom.png");
                    ball::write_snapshot(
                        &dir.join(&name),
                        st,
                        &format!("t = {:.3}, near the bottom", row.t),
                        Some(zoom),
                    )?;
                }
            }
        }
        if args.vtu_every > 0 && row.step.is_multiple_of(args.vtu_every) {
            let name = format!("ball_{:05}.vtu", row.step);
            ball::write_state_vtu(&dir.join(&name), st)?;
            pvd.retain(|(t, _)| *t < row.t - 1e-12);
            pvd.push((row.t, name));
            write_pvd(&dir.join("ball.pvd"), &pvd)?;
            write_json(&dir.join("pvd.json"), &pvd)?;
        }
        if row.jv < jv_min.0 {
            jv_min = (row.jv, row.t);
        }
        let passed = row.t > jv_min.1 + 0.05 && row.jv > jv_min.0 + 0.05 && jv_min.1 > 0.3;
        Ok(!(args.stop_after_contact && passed))
    };
    let (result, _) = ball::run(p, Some(dir), args.resume, &mut observe)?;
    write_json(&dir.join("result.json"), &result)?;
    if let Some(e) = &result.error {
        eprintln!("run {} stopped: {e}", dir.display());
    }
    Ok(())
}

fn write_json<T: serde::Serialize>(path: &Path, v: &T) -> eulerfsi::Result<()> {
    let s = serde_json::to_string_pretty(v)
        .map_err(|e| eulerfsi::Error::Output(format!("{}: {e}", path.display())))?;
    std::fs::write(path, s).map_err(|e| eulerfsi::Error::io(path, e))
}

/// A finished or interrupted run as read back from its folder.
struct Loaded {
    name: String,
    params: BallParams,
    rows: Vec<StepRow>,
    result: BallResult,
    stopped: Option<String>,
}

fn load_runs(out: &Path) -> eulerfsi::Result<Vec<Loaded>> {
    let mut runs = Vec::new();
    let mut dirs: Vec<PathBuf> = std::fs::read_dir(out)
        .map_err(|e| eulerfsi::Error::io(out, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.join("params.json").exists() && p.join(SERIES_FILE).exists())
        .collect();
    dirs.sort();
    for dir in dirs {
        let params: BallParams = std::fs::read_to_string(dir.join("params.json"))
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok())
            .ok_or_else(|| {
                eulerfsi::Error::Config(format!("{}: bad params.json", dir.display()))
            })?;
        let rows: Vec<StepRow> = read_series(&dir.join(SERIES_FILE))?
            .into_iter()
            .filter_map(|v| serde_json::from_value(v).ok())
            .collect();
        if rows.len() < 2 {
            continue;
        }
        let saved: Option<BallResult> = std::fs::read_to_string(dir.join("result.json"))
            .ok()
            .and_then(|s| serde_json::from_str(&s).ok());
        let mut result = BallResult::from_rows(&params, &rows);
        let stopped = match &saved {
            Some(s) => {
                result.seconds = s.seconds;
                result.finished = s.finished;
                s.error.clone()
            }
            None => Some("interrupted (no result.json): the rows written so far".into()),
        };
        result.finished = result.t >= params.t_end - 1e-9;
        runs.push(Loaded {
            name: dir.file_name().unwrap().to_string_lossy().to_string(),
            params,
            rows,
            result,
            stopped,
        });
    }
    Ok(runs)
}

fn seed_index(p: &BallParams) -> Option<(usize, usize)> {
    let i = match p.refinements {
        5 => 0,
        6 => 1,
        7 => 2,
        _ => return None,
    };
    let j = [0.01, 0.005, 0.0025]
        .iter()
        .position(|&k| (k - p.dt).abs() < 1e-12)?;
    Some((i, j))
}

fn pct(a: f64, b: f64) -> String {
    format!("{:+.1} %", 100.0 * (a - b) / b.abs())
}

/// A run's time series for the plots, labelled with its folder, h (and the wall strip's
/// cells, `BallParams::wall_refinements`) and k.
fn plot_run(r: &Loaded) -> PlotRun<'_> {
    let wall = match r.params.wall_refinements {
        0 => String::new(),
        n => format!(", wall 2^-{}", r.params.refinements + n),
    };
    PlotRun {
        label: format!(
            "{} (h = 2^-{}{wall}, k = {})",
            r.name, r.params.refinements, r.params.dt
        ),
        rows: &r.rows,
        result: &r.result,
    }
}

/// Whether a run has the benchmark's configuration (the defaults, with the calibrated γ_s;
/// any mesh level, step size and end time; the functionals' evaluation options do not change
/// the trajectory): the runs the main plots show. Diagnostics and variants are shown with
/// `--compare`.
fn is_benchmark_configuration(p: &BallParams) -> bool {
    let d = BallParams::default();
    p.fsi == d.fsi
        && p.mesh == d.mesh
        && p.wall_film == d.wall_film
        && p.wall_refinements == d.wall_refinements
        && p.theta == d.theta
        && p.fix_u_bottom == d.fix_u_bottom
        && p.bottom_free_slip == d.bottom_free_slip
        && p.moved_node_transfer == d.moved_node_transfer
        && p.transfer_eval == d.transfer_eval
        && p.newton_transfer == d.newton_transfer
        && p.newton_geometry == d.newton_geometry
        && p.linearized_transfer == d.linearized_transfer
        && p.linear_predictor == d.linear_predictor
        && p.geometry_fallback == d.geometry_fallback
}

/// Steps 3 and 4: plots and the report, from the files only.
fn report(args: &Args) -> eulerfsi::Result<()> {
    let runs = load_runs(&args.out)?;
    let table_runs: Vec<&Loaded> = runs.iter().filter(|r| !r.name.starts_with("cal")).collect();
    // Step 3: plots of the time series (the non-calibration runs past the contact, one figure
    // per functional).
    let plot_runs: Vec<PlotRun> = table_runs
        .iter()
        .filter(|r| r.result.t >= args.plot_min_t - 1e-9 && is_benchmark_configuration(&r.params))
        .map(|r| plot_run(r))
        .collect();
    let plots = if plot_runs.is_empty() {
        Vec::new()
    } else {
        ball::write_plots(&args.out, &plot_runs)?
    };
    if !args.compare.is_empty() {
        let chosen = args
            .compare
            .iter()
            .map(|name| {
                runs.iter()
                    .find(|r| &r.name == name)
                    .map(plot_run)
                    .ok_or_else(|| eulerfsi::Error::InvalidParameter {
                        name: "compare".into(),
                        reason: format!("no run `{name}` in {}", args.out.display()),
                    })
            })
            .collect::<eulerfsi::Result<Vec<PlotRun>>>()?;
        let dir = args.out.join(&args.compare_dir);
        std::fs::create_dir_all(&dir).map_err(|e| eulerfsi::Error::io(&dir, e))?;
        for f in ball::write_plots(&dir, &chosen)? {
            eprintln!("wrote {}", dir.join(f).display());
        }
    }
    // Step 4: the tables.
    let mut md = String::new();
    let rel = |p: &Path| {
        p.strip_prefix(args.doc.parent().unwrap_or(Path::new("")))
            .unwrap_or(p)
            .display()
            .to_string()
    };
    let _ = writeln!(
        md,
        "# Falling elastic ball with contact (seed §6.6.3, BENCHMARKS §3)\n\n\
         Generated by `cargo run --release --example falling_ball -- --report-only` from the \
         files in `{}` (one folder per run: `params.json`, `series.jsonl`, `result.json`). \
         Every number below is measured; the seed's values are quoted for comparison.\n",
        args.out.display()
    );
    let notes = args.out.join("notes.md");
    if let Ok(n) = std::fs::read_to_string(&notes) {
        md.push_str(&n);
        md.push('\n');
    }
    let _ = writeln!(md, "## Runs\n");
    let _ = writeln!(
        md,
        "| run | h | k | θ | γ_s | ν_f | u on bottom | LU | locally modified | unknowns | steps | t reached | s/step | Newton/step (max) | split steps | lagged-geometry steps | status |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for r in &runs {
        let res = &r.result;
        let _ = writeln!(
            md,
            "| {} | 2^-{} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {:.3} | {:.1} | {:.1} ({}) | {} | {} | {} |",
            r.name,
            r.params.refinements,
            r.params.dt,
            r.params.theta,
            r.params.fsi.gravity,
            r.params.fsi.nu_f,
            if r.params.fix_u_bottom {
                "u = 0".to_string()
            } else if r.params.wall_film > 0.0 {
                format!("wall film {} h", r.params.wall_film)
            } else {
                "natural".to_string()
            },
            if r.params.multifrontal {
                "multifrontal"
            } else {
                "COLAMD"
            },
            if r.params.fsi.locally_modified {
                "yes"
            } else {
                "no"
            },
            res.n_dofs,
            r.rows.len() - 1,
            res.t,
            res.seconds_per_step,
            res.mean_newton,
            res.max_newton,
            res.n_split_steps,
            r.rows.iter().filter(|row| row.lagged_geometry > 0).count(),
            if res.finished {
                "finished".to_string()
            } else {
                r.stopped
                    .clone()
                    .unwrap_or_else(|| "stopped".into())
                    .chars()
                    .take(160)
                    .collect()
            }
        );
    }
    let _ = writeln!(
        md,
        "\n## Table 6.3 analogue: mass conservation\n\n\
         `‖J_mass − ρ̂_s π r²‖_{{L²(0,t)}}` (trapezoidal rule over the steps), absolute (kg·s^½/m) and \
         relative to `ρ̂_s π r² = {:.3}`, on the interval actually computed; the seed's value \
         (its size suggests it is relative).\n\n\
         | run | t | absolute | relative | max relative | seed (Table 6.3) |\n|---|---|---|---|---|---|",
        ball::exact_mass(&BallParams::default())
    );
    for r in &table_runs {
        let res = &r.result;
        let seed = seed_index(&r.params)
            .map(|(i, j)| format!("{:.2e}", SEED_MASS_ERROR[i][j]))
            .unwrap_or_default();
        let _ = writeln!(
            md,
            "| {} | {:.3} | {:.3e} | {:.3e} | {:.3e} | {seed} |",
            r.name, res.t, res.mass_error_l2, res.mass_error_l2_rel, res.mass_error_max_rel
        );
    }
    // The same per family of runs (the same tag, i.e. the same settings, on several meshes; natural
    // data for u, k = 0.01) on the interval all runs of the family reached.
    let family = |r: &Loaded| {
        let suffix = format!("h{}_k{}", r.params.refinements, r.params.dt);
        r.name.strip_suffix(&suffix).unwrap_or(&r.name).to_string()
    };
    let mut families: Vec<(String, Vec<&Loaded>)> = Vec::new();
    for r in table_runs
        .iter()
        .copied()
        .filter(|r| !r.params.fix_u_bottom && (r.params.dt - 0.01).abs() < 1e-12)
    {
        let f = family(r);
        match families.iter_mut().find(|(name, _)| *name == f) {
            Some((_, v)) => v.push(r),
            None => families.push((f, vec![r])),
        }
    }
    families.retain(|(_, v)| v.len() >= 2);
    if !families.is_empty() {
        let _ = writeln!(
            md,
            "\nPer family of runs (the same tag and settings on several meshes, k = 0.01), on the \
             interval all runs of the family reached (the rate between neighbouring meshes: \
             `log2(e_coarse / e_fine)`):\n\n\
             | family | run | h | interval | relative L² mass error | rate |\n|---|---|---|---|---|---|"
        );
        for (name, mut members) in families {
            members.sort_by_key(|r| r.params.refinements);
            let t_common = members
                .iter()
                .map(|r| r.result.t)
                .fold(f64::INFINITY, f64::min);
            let mut prev: Option<f64> = None;
            for r in members {
                let rows: Vec<StepRow> = r
                    .rows
                    .iter()
                    .filter(|row| row.t <= t_common + 1e-9)
                    .cloned()
                    .collect();
                let e = BallResult::from_rows(&r.params, &rows).mass_error_l2_rel;
                let rate = prev
                    .map(|p| format!("{:.2}", (p / e).log2()))
                    .unwrap_or_default();
                let _ = writeln!(
                    md,
                    "| `{}` | {} | 2^-{} | [0, {t_common:.2}] | {e:.3e} | {rate} |",
                    if name.is_empty() { "(no tag)" } else { &name },
                    r.name,
                    r.params.refinements
                );
                prev = Some(e);
            }
        }
    }
    let _ = writeln!(
        md,
        "\n## Table 6.4 analogue: fall and bounce-off velocity\n\n\
         `first contact`: the first time the ball enters the last layer of cells (gap < h, \
         interpolated; the seed's `t_C ≈ {}`, which `ball::GAMMA_S` is calibrated to on h = 2^-5, \
         k = 0.01). `J_v = ∫_S v_y` at its first minimum (the largest fall velocity C; in the seed \
         at the first contact, here earlier) and its maximum after \
         the bounce (B, seed `t_B ≈ {}`); time and value at the vertex of the parabola through the \
         extreme step and its neighbours (the sampled value in parentheses), the mean velocity \
         `J_v/J_vol` at the sample, and the deviation from the seed's value on the same h and k. \
         `gap(C)`, `gap(B)`: the gap between ball and bottom at the step nearest to C and B (B is \
         the largest `J_v` after it turns positive, a bounce-off only if the gap grows; see the \
         contact table).\n\n\
         | run | γ_s | first contact | dev. | t(C) | J_v(C) | mean v_y(C) | seed | dev. | gap(C) | t_B | J_v(B) | seed | dev. | gap(B) |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ball::T_CONTACT_SEED,
        ball::T_BOUNCE_SEED
    );
    for r in &runs {
        let res = &r.result;
        let seed = seed_index(&r.params);
        let gap_at = |t: f64| {
            r.rows
                .iter()
                .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
                .map(|row| format!("{:.4}", row.gap))
                .unwrap_or_default()
        };
        let (c_cell, c_seed, c_dev) = match res.contact {
            Some(c) => {
                let s = seed.map(|(i, j)| SEED_FALL_VELOCITY[i][j]);
                (
                    format!(
                        "{:.4} | {:.4} ({:.4}) | {:.4}",
                        c.t, c.jv, c.jv_sample, c.vy_mean
                    ),
                    s.map(|v| format!("{v:.4}")).unwrap_or_default(),
                    s.map(|v| pct(c.jv, v)).unwrap_or_default(),
                )
            }
            None => ("not reached | | ".into(), String::new(), String::new()),
        };
        let c_gap = res.contact.map(|c| gap_at(c.t)).unwrap_or_default();
        let b_gap = res.bounce.map(|b| gap_at(b.t)).unwrap_or_default();
        let (b_cell, b_seed, b_dev) = match res.bounce {
            Some(b) => {
                let s = seed.map(|(i, j)| SEED_BOUNCE_VELOCITY[i][j]);
                (
                    format!("{:.4} | {:.4} ({:.4})", b.t, b.jv, b.jv_sample),
                    s.map(|v| format!("{v:.3}")).unwrap_or_default(),
                    s.map(|v| pct(b.jv, v)).unwrap_or_default(),
                )
            }
            None => ("not reached | ".into(), String::new(), String::new()),
        };
        let (fc, fc_dev) = match res.first_contact {
            Some(t) => (format!("{t:.4}"), pct(t, ball::T_CONTACT_SEED)),
            None => ("not reached".into(), String::new()),
        };
        let _ = writeln!(
            md,
            "| {} | {} | {fc} | {fc_dev} | {c_cell} | {c_seed} | {c_dev} | {c_gap} | {b_cell} | {b_seed} | {b_dev} | {b_gap} |",
            r.name, r.params.fsi.gravity
        );
    }
    let _ = writeln!(
        md,
        "\n## Contact\n\n`largest gap afterwards`: the largest gap after the smallest one (a lift-off shows as a gap growing by cells).\n\n| run | smallest gap (t) | largest gap afterwards (t) | smallest volume / π r² (t) | mass error at the end (relative) |\n|---|---|---|---|---|"
    );
    for r in &runs {
        let res = &r.result;
        let last = r.rows.last().expect("two rows");
        let after = r
            .rows
            .iter()
            .filter(|row| row.t >= res.min_gap.1)
            .max_by(|a, b| a.gap.total_cmp(&b.gap))
            .map(|row| format!("{:.4} ({:.3})", row.gap, row.t))
            .unwrap_or_default();
        let _ = writeln!(
            md,
            "| {} | {:.4} ({:.3}) | {after} | {:.5} ({:.3}) | {:+.3e} |",
            r.name,
            res.min_gap.0,
            res.min_gap.1,
            res.min_volume_rel.0,
            res.min_volume_rel.1,
            last.mass_error / ball::exact_mass(&r.params)
        );
    }
    if !plots.is_empty() {
        let _ = writeln!(
            md,
            "\n## Time series (Figs. 6.6, 6.7 analogues; the runs of the benchmark configuration that reached t = {}; other runs: `--compare`)\n",
            args.plot_min_t
        );
        for name in &plots {
            let _ = writeln!(md, "![{name}]({})\n", rel(&args.out.join(name)));
        }
    }
    let with_snapshots = || {
        table_runs
            .iter()
            .filter(|r| args.out.join(&r.name).join("snapshot_t0.000.png").exists())
    };
    let snap = with_snapshots()
        .find(|r| r.name == args.snapshot_run)
        .or_else(|| with_snapshots().max_by(|a, b| a.result.t.total_cmp(&b.result.t)));
    if let Some(first) = snap {
        let dir = args.out.join(&first.name);
        let _ = writeln!(
            md,
            "\n## Snapshots ({}; fluid blue, cut red, solid orange, red line: the discrete interface)\n",
            first.name
        );
        for ts in SNAPSHOT_TIMES {
            for suffix in ["", "_zoom"] {
                let p = dir.join(format!("snapshot_t{ts:.3}{suffix}.png"));
                if p.exists() {
                    let _ = writeln!(md, "![t = {ts}{suffix}]({})\n", rel(&p));
                }
            }
        }
        if dir.join("ball.pvd").exists() {
            let _ = writeln!(
                md,
                "ParaView time series: `{}` (fields v, u, p; cell data `phase`).\n",
                rel(&dir.join("ball.pvd"))
            );
        }
    }
    std::fs::write(&args.doc, md).map_err(|e| eulerfsi::Error::io(&args.doc, e))?;
    eprintln!("wrote {}", args.doc.display());
    Ok(())
}
