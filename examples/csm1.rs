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
//!
//! `-- --report-only` solves nothing: it regenerates `docs/results/csm1.md` from the stored
//! runs in `docs/results/csm1/*/` (`csm1.json` of this example, `record.json` of
//! `eulerfsi csm1`, the step logs `*_steps.jsonl`); the analysis prose of the page is fixed
//! text kept below, the numbers of its tables come from the files.
use clap::Parser;
use eulerfsi::problems::csm::{self, CsmParams, CsmResult};
use serde_json::Value;
use std::fmt::Write as _;
use std::io::Write;
use std::path::{Path, PathBuf};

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
    /// Reuse each step's first LU factorization as the GMRES preconditioner of its later
    /// Newton matrices.
    #[arg(long)]
    lagged_lu: bool,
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
    /// Largest number of time steps (default of `CsmParams`).
    #[arg(long)]
    max_steps: Option<usize>,
    /// Stationary only when every monitored tip value changed by at most this, relative, per
    /// step (default of `CsmParams`: 5e-3, loose enough for the flip-flop of single quadrature
    /// points at g = 2, 4; the g = 8 states creep below it).
    #[arg(long)]
    monitor_tol: Option<f64>,
    /// Reject (and retry smaller) a step whose Newton solve needs more iterations than this.
    #[arg(long, default_value_t = 15)]
    max_step_iterations: usize,
    /// LPS pressure stabilization constant α_0 (`FsiParams::alpha0`; diagnostics; default of
    /// `CsmParams`).
    #[arg(long)]
    alpha0: Option<f64>,
    /// Pressure extension weight α_p in the solid (`FsiParams::alpha_p`; diagnostics; default
    /// of `CsmParams`).
    #[arg(long)]
    alpha_p: Option<f64>,
    /// Fluid viscosity ν_f (diagnostics; default of `CsmParams`).
    #[arg(long)]
    nu_f: Option<f64>,
    /// Harmonic extension weight α_u (default of `CsmParams`); a comma separated list gives
    /// one value per entry of `--levels` (the last repeats), e.g. `--levels 4,4,5
    /// --alpha-u 0.1,0.01 --nested`: a continuation in α_u on level 4, then level 5.
    #[arg(long, value_delimiter = ',')]
    alpha_u: Vec<f64>,
    /// Points whose `J = det(I - ∇u)` (frozen deformation) lies outside
    /// `[solid_det_min, 1/solid_det_min]` count as fluid (default: `csm::SOLID_DET_MIN`).
    #[arg(long)]
    solid_det_min: Option<f64>,
    /// Points whose Green–Lagrange strain (frozen deformation) exceeds this in Frobenius norm
    /// count as fluid (`FsiParams::solid_strain_max`; default of `CsmParams`).
    #[arg(long)]
    solid_strain_max: Option<f64>,
    /// Free slip on the bottom wall (`CsmParams::bottom_free_slip`, a contact diagnostic).
    #[arg(long)]
    bottom_free_slip: bool,
    /// Columns of the coarse mesh downstream of the cylinder's box
    /// (`CsmParams::downstream_columns`; default 22, a mesh line on the bar's tip): other
    /// values move the cut positions along the bar.
    #[arg(long)]
    downstream_columns: Option<usize>,
    /// Element: q1 (cells) or q2 (patches).
    #[arg(long, default_value = "q1")]
    element: String,
    /// Width of the refined band around the interface (target cell diameters).
    #[arg(long, default_value_t = 2.0)]
    band: f64,
    /// Nested iteration over `--levels` (per gravity): each level after the first starts
    /// from the previous level's final state with the full load (`csm::continue_on_level`);
    /// after a failed level the next one starts from rest.
    #[arg(long)]
    nested: bool,
    /// Only regenerate the page `--doc` from the runs stored in `--results`.
    #[arg(long)]
    report_only: bool,
    /// Folder of the stored runs (one subfolder per study).
    #[arg(long, default_value = "docs/results/csm1")]
    results: PathBuf,
    /// The generated page.
    #[arg(long, default_value = "docs/results/csm1.md")]
    doc: PathBuf,
}

/// One row of the table; `error` is set when the run failed.
#[derive(serde::Serialize)]
struct Row {
    gravity: f64,
    level: u8,
    /// The extension weight of this run.
    alpha_u: f64,
    /// The step log's file name.
    log: String,
    /// Columns of the coarse mesh downstream of the cylinder's box (absent: 22).
    #[serde(skip_serializing_if = "Option::is_none")]
    downstream_columns: Option<usize>,
    result: Option<CsmResult>,
    error: Option<String>,
}

/// Runs one configuration, from `prev` (state and tip position of a coarser level) if given;
/// returns the final state too.
fn run(
    g: f64,
    level: u8,
    alpha_u: Option<f64>,
    log_name: &str,
    args: &Args,
    prev: Option<&(csm::CsmSolution, [f64; 2])>,
) -> (Row, Option<(csm::CsmSolution, [f64; 2])>) {
    let mut p = CsmParams {
        gravity: g,
        target_level: level,
        gravity_steps: args.gravity_steps,
        band: args.band,
        ..Default::default()
    };
    p.fsi.cut_depth = args.cut_depth;
    p.lagged_lu = args.lagged_lu.then(Default::default);
    p.element = match args.element.as_str() {
        "q2" => eulerfsi::fe::FeQ::Q2,
        _ => eulerfsi::fe::FeQ::Q1,
    };
    if let Some(nu) = args.nu_f {
        p.fsi.nu_f = nu;
    }
    if let Some(a) = args.alpha0 {
        p.fsi.alpha0 = a;
    }
    if let Some(a) = args.alpha_p {
        p.fsi.alpha_p = a;
    }
    if let Some(a) = alpha_u {
        p.fsi.alpha_u = a;
    }
    if let Some(d) = args.solid_det_min {
        p.fsi.solid_det_min = d;
    }
    p.bottom_free_slip = args.bottom_free_slip;
    p.downstream_columns = args.downstream_columns;
    if let Some(e) = args.solid_strain_max {
        p.fsi.solid_strain_max = e;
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
    if let Some(n) = args.max_steps {
        pt.settings.max_steps = n;
    }
    if let Some(t) = args.monitor_tol {
        pt.settings.monitor_tol = t;
    }
    let log_path = format!("{}/{log_name}", args.out);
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
    let res = if let Some((sol, tip)) = prev {
        csm::continue_on_level(&p, sol, *tip, &mut on_step)
    } else if args.method == "continuation" {
        csm::solve(&p)
    } else {
        csm::solve_pseudo_time(&p, &mut on_step)
    };
    match res {
        Ok((r, sol)) => {
            let tag = log_name.trim_end_matches("_steps.jsonl");
            if let Err(e) = csm::write_pictures_with(
                std::path::Path::new(&args.out),
                &tag,
                &sol,
                p.fsi.solid_det_min,
            ) {
                eprintln!("cannot write the pictures of {tag}: {e}");
            }
            let x_a = r.x_a;
            (
                Row {
                    gravity: g,
                    level,
                    alpha_u: p.fsi.alpha_u,
                    log: log_name.into(),
                    downstream_columns: p.downstream_columns,
                    result: Some(r),
                    error: None,
                },
                Some((sol, x_a)),
            )
        }
        Err(e) => (
            Row {
                gravity: g,
                level,
                alpha_u: p.fsi.alpha_u,
                log: log_name.into(),
                downstream_columns: p.downstream_columns,
                result: None,
                error: Some(e.to_string().chars().take(3000).collect()),
            },
            None,
        ),
    }
}

fn main() {
    let args = Args::parse();
    if args.report_only {
        match report(&args.results) {
            Ok(page) => match std::fs::write(&args.doc, page) {
                Ok(()) => eprintln!("wrote {}", args.doc.display()),
                Err(e) => {
                    eprintln!("error: cannot write {}: {e}", args.doc.display());
                    std::process::exit(1);
                }
            },
            Err(e) => {
                eprintln!("error: {e}");
                std::process::exit(1);
            }
        }
        return;
    }
    let _ = std::fs::create_dir_all(&args.out);
    let mut rows = Vec::new();
    let mut md = String::from(
        "| g | level | h_min | unknowns | u_x(A) [1e-3] | u_y(A) [1e-3] | ref u_x | ref u_y | err u_x | err u_y | steps / solves | stationary | tip osc. u_y [1e-3] | max abs v | lowest solid y | time [s] |\n|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    if args.nested && args.method == "continuation" {
        eprintln!("error: --nested needs the pseudo-time method");
        std::process::exit(2);
    }
    for &g in &args.gravity {
        let mut prev = None;
        for (i, &l) in args.levels.iter().enumerate() {
            let alpha_u = args.alpha_u.get(i).or(args.alpha_u.last()).copied();
            // A level repeated within one gravity (a continuation in α_u) gets its own log.
            let repeat = args.levels[..i].iter().filter(|&&m| m == l).count();
            let log_name = if repeat == 0 {
                format!("csm1_g{g}_l{l}_steps.jsonl")
            } else {
                format!("csm1_g{g}_l{l}_{}_steps.jsonl", repeat + 1)
            };
            let (row, state) = run(g, l, alpha_u, &log_name, &args, prev.as_ref());
            if args.nested {
                prev = state;
            }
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

// Fixed prose of docs/results/csm1.md (analysis written by hand; the numbers in the tables
// come from the records). Emitted verbatim by `report`.

/// The runs with the small extension weight: folder, `--alpha-u`, `--k-max` / `--ramp` (s).
const SMALL_ALPHA_RUNS: [(&str, &str, &str); 11] = [
    ("s9_g2_nested", "1e-2", "2 / 5"),
    ("s10_g2_nested_auh", "", "2 / 5"),
    ("s9_g2_nested_auh", "", "2 / 5, strain guard 0.25"),
    ("s9_g2_nested_au0.1", "0.1", "2 / 5"),
    ("s9_g4_nested", "1e-2", "0.5 / 5"),
    ("s9_g4_nested_au0.1", "0.1", "0.5 / 5"),
    ("s10_g4_nested_auh", "", "0.5 / 5"),
    ("s9_g4_nested_auh", "", "0.5 / 5, strain guard 0.25"),
    ("s9_g8_cont", "", "0.5 / 10"),
    ("s9_g8_au1_nested", "1", "0.5 / 10"),
    ("s12_g8_au1_nested_l7", "1", "0.5 / 10"),
];

/// g = 8 with the free-slip bottom (`--bottom-free-slip`): folder, `--alpha-u`,
/// `--k-max` / `--ramp` (s).
const FREE_SLIP_RUNS: [(&str, &str, &str); 4] = [
    ("s9_g8_fs_nested", "1", "0.5 / 10"),
    ("s12_g8_fs_nested_l7", "1", "0.5 / 10"),
    ("s10_g8_fs_nested_auh", "", "0.5 / 10"),
    ("s9_g8_fs_l5_rest", "1", "0.5 / 10"),
];

/// The g = 2, level 4 runs from rest that isolate the extension weight: folder,
/// `--alpha-u`, `--solid-strain-max`.
const SENSITIVITY_RUNS: [(&str, &str, &str); 5] = [
    ("q2_det08", "1", "–"),
    ("s9_g2_l4_au1e-2", "1e-2", "–"),
    ("s9_g2_l4_au1e-3", "1e-3", "–"),
    ("s9_g2_l4_au1e-4", "1e-4", "–"),
    ("s9_g2_l4_au1e-3_e025", "1e-3", "0.25"),
];

/// Rows of the tables with the extension weight: finished runs with their largest nodal
/// velocity and lowest solid node, failed runs where they stopped. `only` keeps the runs of
/// one `(gravity, level)`.
fn alpha_rows(
    s: &mut String,
    dir: &Path,
    runs: &[(&str, &str, &str)],
    only: Option<(f64, u64)>,
) -> Result<(), String> {
    for (name, a_default, b) in runs {
        for run in load(&dir.join(name))? {
            let a = run
                .alpha_u
                .map_or(a_default.to_string(), |v| format!("{v}"));
            if only.is_some_and(|(g, l)| run.gravity != g || run.level != l) {
                continue;
            }
            let rejected = run.rejected();
            let _ = match &run.result {
                Some(r) => writeln!(
                    s,
                    "| {} | {} | {a} | {b} | {} | {} ({rejected}) | {} | {:.1e} | {:.4} | {:.0} | `{name}/` |",
                    run.gravity,
                    run.level,
                    result_cells(run.gravity, r),
                    run.steps.len(),
                    stationary_cell(r),
                    f(&r["max_velocity"]),
                    f(&r["lowest_solid_y"]),
                    f(&r["t_total"]),
                ),
                None => {
                    let (t, n, dofs, m) = stopped_at(&run);
                    let (_, refs) = reference_cell(run.gravity);
                    let done: f64 = run.steps.iter().map(|st| f(&st["seconds"])).sum();
                    let how = if run.interrupted {
                        "**stopped by hand**, not stationary, at t ="
                    } else {
                        "**failed** at t ="
                    };
                    writeln!(
                        s,
                        "| {} | {} | {a} | {b} | – | {dofs} | ({:.3}) | ({:.3}) | {refs} | | | {n} ({rejected}) | {how} {t} (step {}) | | | > {done:.0} | `{name}/` |",
                        run.gravity,
                        run.level,
                        1e3 * m[0],
                        1e3 * m[1],
                        n + 1
                    )
                }
            };
        }
    }
    Ok(())
}

/// Header of the tables of [`alpha_rows`] with the load path column.
const ALPHA_TABLE_HEAD: &str = "| g | level | α_u | k_max / T_ramp [s] | h_min | unknowns | u_x(A) [1e-3] | u_y(A) [1e-3] | ref u_x / u_y | err u_x | err u_y | steps (rejected) | stationary | max abs v [m/s] | lowest solid y | time [s] | folder |\n\
     |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|";

/// The cut-position families (session 14): gravity, then per family the folder and its
/// downstream column count (22: the default coarse mesh, a mesh line on the bar's tip).
const OFFSET_FAMILIES: [(f64, &[(&str, usize)]); 2] = [
    (
        2.0,
        &[
            ("s15_g2_auh_l7_c19", 19),
            ("s15_g2_auh_l7_c20", 20),
            ("s15_g2_auh_l7_c21", 21),
            ("s15_g2_auh_l7_c22", 22),
            ("s15_g2_auh_l7_c23", 23),
            ("s15_g2_auh_l7_c25", 25),
        ],
    ),
    (
        4.0,
        &[
            ("s16_g4_auh_l7_c19", 19),
            ("s16_g4_auh_l7_c20", 20),
            ("s14_g4_auh_c21", 21),
            ("s17_g4_auh_l7_c22", 22),
            ("s17_g4_auh_l7_c23", 23),
            ("s17_g4_auh_l7_c25", 25),
        ],
    ),
];

/// The free-slip g = 8 runs with the tight stationary test (folder, `--alpha-u`, settings).
const FREE_SLIP_TIGHT_RUNS: [(&str, &str, &str); 1] = [(
    "s14_g8_fs_mtol1e-4_nested_l7",
    "1",
    "0.5 / 10, `--monitor-tol 1e-4`",
)];

/// Per level of one gravity's offset families: each family's tip value, the mean over the
/// stationary ones, their spread, the mean's deviation from the reference and its change to
/// the next level, for `u_y(A)` and `u_x(A)`. Families or levels without a record are left
/// out; a state that did not pass the stationary test is shown in parentheses and not
/// averaged.
fn offset_tables(s: &mut String, dir: &Path, g: f64, families: &[(&str, usize)]) {
    let loaded: Vec<(usize, Vec<Stored>)> = families
        .iter()
        .filter_map(|(name, c)| load(&dir.join(name)).ok().map(|r| (*c, r)))
        .collect();
    if loaded.is_empty() {
        let _ = writeln!(s, "(no stored families for g = {g})\n");
        return;
    }
    let ((rx, ry), _) = reference_cell(g);
    let mut levels: Vec<u64> = loaded
        .iter()
        .flat_map(|(_, runs)| runs.iter().map(|r| r.level))
        .collect();
    levels.sort_unstable();
    levels.dedup();
    // Levels that every family reached which reached any (a family that failed on every
    // level is shown as such, not averaged).
    levels.retain(|&l| {
        loaded
            .iter()
            .filter(|(_, runs)| runs.iter().any(|r| r.result.is_some()))
            .all(|(_, runs)| runs.iter().any(|r| r.level == l && r.result.is_some()))
    });
    for (key, name, reference) in [("uy_a", "u_y(A)", ry), ("ux_a", "u_x(A)", rx)] {
        let _ = writeln!(
            s,
            "**g = {g}, {name} [1e-3]** (reference {:.3}):\n",
            1e3 * reference
        );
        let mut head = String::from("| level | h_min |");
        let mut rule = String::from("|---|---|");
        for (c, _) in &loaded {
            let _ = write!(head, " {c} columns |");
            rule.push_str("---|");
        }
        let _ = writeln!(
            s,
            "{head} mean | spread (max − min) | \\|mean\\| − \\|reference\\| | change of the mean to the next level |\n{rule}---|---|---|---|"
        );
        let means: Vec<(u64, f64, f64, f64)> = levels
            .iter()
            .map(|&l| {
                let mut vals = Vec::new();
                let mut h = f64::NAN;
                for (_, runs) in &loaded {
                    if let Some(r) = runs
                        .iter()
                        .find(|r| r.level == l)
                        .and_then(|r| r.result.as_ref())
                    {
                        h = f(&r["h_min"]);
                        if r["stationary"].as_bool() == Some(true) {
                            vals.push(f(&r[key]));
                        }
                    }
                }
                let mean = vals.iter().sum::<f64>() / vals.len() as f64;
                let spread = vals.iter().cloned().fold(f64::MIN, f64::max)
                    - vals.iter().cloned().fold(f64::MAX, f64::min);
                (l, h, mean, spread)
            })
            .collect();
        for (i, &(l, h, mean, spread)) in means.iter().enumerate() {
            let mut row = format!("| {l} | {h:.4} |");
            for (_, runs) in &loaded {
                let cell = match runs
                    .iter()
                    .find(|r| r.level == l)
                    .and_then(|r| r.result.as_ref())
                {
                    Some(r) if r["stationary"].as_bool() == Some(true) => {
                        format!("{:.3}", 1e3 * f(&r[key]))
                    }
                    Some(r) => format!("({:.3}, not stationary)", 1e3 * f(&r[key])),
                    None if runs.iter().any(|r| r.level == l) => "failed".into(),
                    None => "–".into(),
                };
                let _ = write!(row, " {cell} |");
            }
            let next = means
                .get(i + 1)
                .map_or("–".to_string(), |n| format!("{:+.3}", 1e3 * (n.2 - mean)));
            let _ = writeln!(
                s,
                "{row} **{:.3}** | {:.3} | {:+.3} ({:+.2} %) | {next} |",
                1e3 * mean,
                1e3 * spread,
                1e3 * (mean.abs() - reference.abs()),
                dev(mean, reference),
            );
        }
        let _ = writeln!(s);
        if key == "uy_a" {
            offsets_plot(s, dir, g, &loaded, &means, reference);
        }
    }
}

/// The u_y(A) of [`offset_tables`] against h_min: every family's stationary states (markers,
/// dashed), their mean (line) and the reference; written to `dir/offsets_g{g}.png` and
/// embedded in `s`.
fn offsets_plot(
    s: &mut String,
    dir: &Path,
    g: f64,
    loaded: &[(usize, Vec<Stored>)],
    means: &[(u64, f64, f64, f64)],
    reference: f64,
) {
    use eulerfsi::output::plot::{write_line_plot, LinePlot, Series, SeriesStyle};
    let mut series: Vec<Series> = loaded
        .iter()
        .filter(|(_, runs)| runs.iter().any(|r| r.result.is_some()))
        .map(|(c, runs)| Series {
            label: format!("{c} columns"),
            points: runs
                .iter()
                .filter_map(|r| r.result.as_ref())
                .filter(|r| r["stationary"].as_bool() == Some(true))
                .map(|r| (f(&r["h_min"]), 1e3 * f(&r["uy_a"])))
                .collect(),
            style: SeriesStyle::Dashed,
        })
        .collect();
    series.push(Series {
        label: "mean over the families".into(),
        points: means.iter().map(|m| (m.1, 1e3 * m.2)).collect(),
        style: SeriesStyle::LinePoints,
    });
    let plot = LinePlot {
        title: format!("csm-1, g = {g}: u_y(A) per cut position and averaged"),
        x_label: "h_min".into(),
        y_label: "u_y(A) [1e-3 m]".into(),
        log_x: true,
        series,
        hlines: vec![(1e3 * reference, "reference".into())],
        ..Default::default()
    };
    let name = format!("offsets_g{g}.png");
    match write_line_plot(&dir.join(&name), &plot, (1000, 640)) {
        Ok(()) => {
            let folder = dir
                .file_name()
                .map_or(String::new(), |d| d.to_string_lossy().into());
            let _ = writeln!(s, "![u_y(A) per cut position, g = {g}]({folder}/{name})\n");
        }
        Err(e) => eprintln!("cannot write {name}: {e}"),
    }
}

/// This session's folders in table order, with their `--k-max` and `--ramp` (s).
const GUARD_RUNS: [(&str, &str, &str); 10] = [
    ("q2_det08_l2", "2", "5"),
    ("q2_det08", "2", "5"),
    ("q2_k05_g2_l5", "0.5", "5"),
    ("q2_k05_g4", "0.5", "5"),
    ("q2_k05_gi3_g4_l3", "0.5, 3 geometry iterations", "5"),
    ("q2_k05_g8", "0.5", "10"),
    ("q2_k05_g8_l5", "0.5", "10"),
    ("csm8_g2_l3", "2, guarded motion test", "5"),
    ("csm8_g8_l4", "0.5, guarded motion test", "10"),
    ("csm8_g8_l5", "0.5, guarded motion test", "10"),
];

const INTRO_OFFSETS: &str = r##"## Where the cuts fall: the same levels on offset meshes (session 14)

Criterion 4 asks that the values converge as h_min is halved. On the default coarse mesh (22
columns downstream of the cylinder's box, a mesh line on the bar's tip) the level-to-level
changes at g = 2 and 4 are a few 0.01e-3 and change sign (the α_u ∝ h rows below). To see how
much of a level's value is where the interface cuts the cells, the same nested α_u ∝ h path
runs on coarse meshes with 19, 20, 21, 23, 25 columns (`--downstream-columns`, new; the
vertical mesh lines downstream of x = 0.3 move, and with them every cut along the bent bar
and at its tip), everything else as the `s10_*_nested_auh` commands:

```
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --max-steps 300 --gravity 2 --levels 3,4,5,6 --nested --alpha-u 1e-2,1e-2,5e-3,2.5e-3 --downstream-columns C --out docs/results/csm1/s14_g2_auh_cC
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --k-max 0.5 --max-steps 300 --gravity 4 --levels 3,4,5,6 --nested --alpha-u 1e-2,1e-2,5e-3,2.5e-3 --downstream-columns C --out docs/results/csm1/s14_g4_auh_cC
```

(5–8 min per family at g = 2 with two other runs on the two cores.) The 22-column column is
the `s10_*_nested_auh` run. A state that did not pass the stationary test in its 300 steps
(or by t = 200 s) is shown in parentheses and left out of the mean."##;

const OFFSET_FINDINGS: &str = r##"What the g = 2 families show:
* **The cut positions move a level's value by up to 0.52e-3 (level 3), 0.09e-3 (4),
  0.24e-3 (5) and 0.05e-3 (6) in u_y(A)** — on level 5 as much as the change of the mean
  from level 4 to 6 is small: there, two families (23, 25 columns) sit at −65.78e-3 while three
  sit at −65.96 … −66.01e-3. So the single-family changes of the table below (−65.999,
  −65.976, −65.961, −66.005 on levels 4–7) are within this scatter, and no order can be read
  from one family.
* **Two states have no stationary limit**: 21 columns level 5 and 25 columns level 4 run into a
  periodic orbit of the pseudo-time path (21 columns, level 5: from step 20 on, u_y(A)
  alternates from one 2 s step to the next between ≈ −65.43e-3 and ≈ −65.87e-3, and the
  whole sequence repeats every 20 steps to 2e-10; 25 columns, level 4: between −65.83e-3 and
  −66.01e-3, repeating every 6 steps; the step logs `s14_g2_auh_c21/csm1_g2_l5_steps.jsonl`,
  `s14_g2_auh_c25/csm1_g2_l4_steps.jsonl`): the quadrature points' affiliation switches
  back and forth with the state, and the discrete problem with frozen affiliation has no
  fixed point there. The next level, started from a state on the orbit, settles again.
* **The mean over the cut positions converges to ≈ −65.99e-3, 0.17 % short of the
  reference**: −65.973 (level 4), −65.904 (5; four of six families), −65.988 (6), and in u_x
  −7.160, −7.144, −7.162 (0.34 % short on level 6). Between levels 4 and 6 the mean moves by
  0.015e-3 while the scatter shrinks from 0.09 to 0.05: the 0.17 % is a systematic offset of
  this discretization, not the cut position's and not h's. Excluded as its cause (session 13
  and this one): the stationary test (`--monitor-tol 2e-4`: −65.995), the fluid's viscosity
  (ν_f = 1e-4: −66.020), the extension weight (α_u = 1e-3 with the strain guard: −66.015),
  and the cut-patch quadrature: depth 5 instead of 3 gives −65.810 / −65.991 on levels 3 / 4
  (`s14_g2_depth5/`) against −65.779 / −65.999, depth 2 −66.099 / −66.060 (`s14_g2_depth2/`) —
  depth 3 is converged in the quadrature to 0.03e-3, and depth 2's agreement with the
  reference is an under-resolved rule's; nor the pressure stabilization: the LPS constant
  α_0 = 0.005 / 0.05 / 2 instead of 0.5 (`--alpha0`, new; `s14_g2_a0_*/`) gives −65.997 /
  −66.004 / −65.999e-3 on level 4.
* **Measured candidate: the fluid next to the bar is not at rest.** In the stored states the
  fluid's pressure just below the bar is higher than just above it, on average over the
  node columns along the bar by 0.119 Pa (level 4) and 0.096 Pa (level 6, 21 columns), 0.106 /
  0.104 Pa with α_0 = 0.005 / 2 (`docs/results/csm1/tools/pressure_across_bar.py` on the
  VTU files; the exact state has a uniform pressure), with a steady flow of up to 7e-3 m/s.
  An upward load of 0.1 N/m² along the bar against its weight ρ̂_s g t = 40 N/m² per unit
  length is 0.25 % of the load — the size of the 0.17 % the tip is short. Where the pressure
  difference comes from (the cut patches' unfitted traction coupling, or the extension's
  consistency flow) is not decided; it shrinks only slowly with h (0.119 → 0.096 over two
  levels). At g = 8 the same measurement gives 4.6 / 7.0 / 6.2 Pa on the free-slip levels
  4 / 5 / 6 with α_u = 1 (max |v| 0.15–0.27 m/s): 3–4 % of that bar's weight, where part of
  the bar's underside is the film on the wall.
* Criterion 1 (1 % / 2 %) holds on every level and family that is stationary; criterion 4 at
  g = 2: the values are bounded and their scatter shrinks, but they converge to a value
  0.17 % off, and between levels 4 and 6 the mean does not move by more than the scatter — no
  order is claimed.

What the g = 4 families show:
* **The 21-column mesh fails on every level from rest** (levels 3–6, at t = 3.63, 1.72, 1.71, 1.29 s
  of the ramp: a step fails at the smallest step size, Newton's line search finding no
  decrease, the largest residual entries in the momentum rows at the bar's end, x ≈
  0.52–0.60; after a failed level the next one starts from rest, so none is nested). The
  pseudo-time path with the cut-cell rule is not robust against where the cuts fall; the
  other five families reach level 6.
* **The mean converges; single families do not** (session 14's runs, levels 3–6; the table
  above now holds the level-7 runs of sessions 16–17, see below): u_y(A) −122.308, −122.152,
  −122.538, −122.521e-3 on levels 3–6 (spread 0.28, 0.51, 0.34, 0.15), the last change
  +0.017e-3, ten times below the scatter; u_x(A) −25.357, −25.264, −25.424, −25.414e-3. Level 6: 0.18 % /
  0.33 % beyond Wick's ALE values (−25.33, −122.30), 0.08 % / 0.16 % short of the Lagrangian
  P3 values (−25.456, −122.614), which are converged to four digits. So at g = 4 as at g = 2
  the converged Eulerian value lies a little short of the Lagrangian one — the direction of
  the upward pressure difference above.
* Criterion 2 (1.5 % / 3 %) holds on every level of every family that ran; criterion 4 at
  g = 4: the mean over the cut positions settles from level 5 to 6 within its own scatter
  (no rate can be fitted to two changes of which the last is below the noise)."##;

const OFFSET_LEVEL7: &str = r##"**Session 15: the g = 2 families carried to level 7.** The same commands with
`--levels 3,4,5,6,7 --alpha-u 1e-2,1e-2,5e-3,2.5e-3,1.25e-3` (α_u ∝ h continued), the 22-column
family included (`--downstream-columns 22`), into `docs/results/csm1/s15_g2_auh_l7_cC/` — the
g = 2 table above is now these runs. Levels 3–6 repeat the session-14 (and s10) values to the
printed digits, with the nested dissection's new separators (`docs/PERFORMANCE.md`), including
the two orbits. Level 7 (h_min 0.0005, 122,140–132,670 unknowns, 13–15 steps each, 10–15 min
per family with other runs on the cores): u_y(A) −66.017, −65.967, −66.016, −66.005, −66.009,
−66.033e-3 on 19–25 columns, **mean −66.008e-3, 0.14 % short of the reference** (level 6:
−65.988, 0.17 %), spread 0.066 (level 6: 0.048); u_x(A) mean −7.167e-3 (0.28 % short; level 6
−7.162). The mean moves by −0.020e-3 from level 6 to 7 after −0.083 from 5 to 6 (level 5's mean
from four families): toward the reference and shrinking, but each change is of the size of the
scatter's standard error (≈ 0.03e-3 over six families), so criterion 4 still has no rate at
g = 2; all six level-7 states pass the stationary test (criterion 1 on every one).
* The pressure "difference across the bar" of session 14 does not hold up as the cause of the
  0.17 %: on the 19-column family the same script gives 0.016 / 0.056 / 0.016 Pa on levels
  4 / 6 / 7 (not 0.1), and the difference between the fluid nodes k rows below and above the
  bar changes sign with k (level 7, k = 1…6: −0.028, −0.038, −0.023, +0.007, +0.032, +0.024 Pa;
  level 4: +0.015, −0.018, +0.023, +0.027, +0.039, +0.038; a temporary script,
  `/tmp`-only) — interface-local pressure oscillations of ±0.03 Pa, ≤ 0.08 % of the bar's
  weight per unit length. The fsi-1 known-load control measures the pressure just outside the
  bar's free edges as exactly 0 on its interface meshes (`fsi1_analysis.md`, session 15). So
  the 0.17 % offset at g = 2 has no measured cause.

**Session 16: two g = 4 families carried to level 7** (the same command with `--gravity 4`,
`--downstream-columns 19` and `20`, one thread each, into
`docs/results/csm1/s16_g4_auh_l7_cC/`).
Levels 3–6 do *not* repeat session 14 to the printed digits at g = 4 (unlike g = 2): u_y(A)
−122.498, −122.411, −122.358, −122.433e-3 against −122.351, −122.452, −122.367, −122.510 on
the 19-column family, −122.380, −122.269, −122.433, −122.543 against −122.265, −122.237,
−122.498, −122.582 on the 20-column one — differences of 0.03–0.15e-3 (≤ 0.12 %), all states
stationary. The pseudo-time path lands on stationary states that differ by up to the
cut-position scatter. Not the thread count: level 3 of the 19-column family with one and
with two threads gives the same state (u_y(A) −122.498e-3 both); so a change of the code since
session 14 changed the path at round-off — most likely the session-15 separators of the
multifrontal LU (other orderings, other round-off) — and the g = 4 path is sensitive enough to
carry that to 0.1 %. Level 7 (h_min 0.0005,
125,890 / 129,850 unknowns, 13 steps, 9 / 7 min): **u_y(A) −122.528 and −122.531e-3, u_x(A)
−25.418 and −25.419e-3** — the two cut positions agree to 0.003e-3 where they differed by
0.11e-3 on level 6: 0.19 % / 0.35 % beyond the ALE reference (−122.30, −25.33), 0.07 % /
0.15 % short of the Lagrangian P3 values (−122.614, −25.456). Criterion 2 holds on both;
criterion 4 at g = 4: two families are not a mean over the cut positions, so no rate is
claimed, but level 7 is the first level on which two cut positions give the same value to
three digits of the last place.

**Session 17: the other g = 4 families to level 7** (the same command, `--downstream-columns 22`,
`23`, `25`, one thread each, into `docs/results/csm1/s17_g4_auh_l7_cC/`; the g = 4 tables above
now read these with session 16's 19/20-column runs and session 14's failed 21-column one).
Levels 3–6 of the 22-, 23- and 25-column families repeat session 14 to the printed digits (only
the 19/20-column paths moved, see above). Level 7 (137,580–148,190 unknowns, 9–13 steps,
18–21 min each with other runs on the cores): u_y(A) −122.434, −122.539, −122.576e-3 — so the
agreement of the 19/20-column values on level 7 (−122.528 / −122.531) was a coincidence of two
cut positions: over five families the level-7 spread is 0.142e-3 (level 6: 0.129). The mean
over the five: **u_y(A) −122.523, −122.497, −122.521e-3 on levels 5, 6, 7** (u_x(A) −25.417,
−25.404, −25.415e-3): from level 5 on it moves by 0.02–0.03e-3, below the standard error of a
five-family mean (≈ 0.03e-3), and stays 0.18 % (u_y) / 0.33 % (u_x) beyond Wick's ALE values
and 0.08 % / 0.16 % short of the Lagrangian P3 values. Criterion 2 holds on every level-7
state; criterion 4 at g = 4: bounded and settled within the cut-position scatter from
h_min 0.002 to 0.0005, no rate."##;

const FREE_SLIP_TIGHT_FINDINGS: &str = r##"The free-slip g = 8 path of session 13 with the tight stationary test carried to level 7
(`cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5
--max-steps 200 --gravity 8 --levels 4,5,6,7 --nested --alpha-u 1 --bottom-free-slip
--monitor-tol 1e-4 --out docs/results/csm1/s14_g8_fs_mtol1e-4_nested_l7`; levels 4–6 repeat
session 13's values to every digit). **Level 7 does not settle**: in 71 steps (t = 33.5 s, 63
min with other runs on the cores; stopped by hand) u_x(A) crept from −66.925e-3 to ≈ −67.36e-3
by step 50 and then jumped by 0.1–0.16e-3 at every remeshing (every second step), over the
last 20 steps between −67.32 and −67.49e-3 (mean −67.40), u_y(A) between −192.87 and −193.02e-3
(mean −192.91). Taking the means, the increments from level 6 are −0.42e-3 (u_x) and −0.47e-3
(u_y) after −0.677e-3 and −0.876e-3 from level 5 to 6: they shrink (ratios 1.6, 1.9), but
slower than from level 4 to 6 (3.7, 3.4), and the level-7 state lies 0.8 % / 0.3 % beyond the
seed's h_min ≈ 0.002 values; the no-wall Lagrangian bound is (−72.09, −198.56)e-3. So with the
free-slip bottom the g = 8 values converge on levels 4–6 within the criterion (3 % / 5 %), and on
level 7 the remeshing of the cut-cell path keeps the state from settling."##;

const INTRO_ALPHA: &str = r##"The Q2 patch element, J guard and pseudo-time path of the next section, with three changes
(commits of session 9):
* **the extension weight α_u = 1e-2** (`CsmParams::default`, was 1): the cause of the
  steady "spurious" flow next to the bar, and of most of the tip error on the finer meshes
  (mechanism and the α_u study below the tables);
* **nested levels** (`--nested`, `csm::continue_on_level`): every level after the first
  starts from the previous level's stationary state, transferred to the mesh rebuilt around
  its interface, with the full load (no ramp) — 9–13 steps instead of 30–300 from rest;
* **the stationary test settles only at the largest step** (`TimeSettings::settle_min_k`,
  raised to `k_max` by the path): short backward-Euler steps near the limit move the state
  by `≈ k²ω²δ` and looked stationary — the first nested level-4 run stopped after 3 steps at
  u_y(A) = −65.780e-3, 0.2 mm from its limit −65.999e-3.

```
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --max-steps 300 --gravity 2 --levels 3,4,5,6 --nested --alpha-u 1e-2 --out docs/results/csm1/s9_g2_nested
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --max-steps 300 --gravity 2 --levels 3,4,5 --nested --alpha-u 1e-1 --out docs/results/csm1/s9_g2_nested_au0.1
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --k-max 0.5 --max-steps 300 --gravity 4 --levels 3,4,5,6 --nested --alpha-u 1e-2 --out docs/results/csm1/s9_g4_nested
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --max-steps 300 --gravity 2 --levels 3,4,5,6,7 --nested --alpha-u 1e-2,1e-2,5e-3,2.5e-3,1.25e-3 --out docs/results/csm1/s10_g2_nested_auh
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --k-max 0.5 --max-steps 300 --gravity 4 --levels 3,4,5,6,7 --nested --alpha-u 1e-2,1e-2,5e-3,2.5e-3,1.25e-3 --out docs/results/csm1/s10_g4_nested_auh
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --k-max 0.5 --max-steps 300 --gravity 4 --levels 3,4,5 --nested --alpha-u 1e-1 --out docs/results/csm1/s9_g4_nested_au0.1
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 300 --gravity 8 --levels 4,4,5,6 --alpha-u 0.1,0.01 --nested --out docs/results/csm1/s9_g8_cont
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 300 --gravity 8 --levels 4,5,6,7 --nested --alpha-u 1 --out docs/results/csm1/s12_g8_au1_nested_l7
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --gravity 2 --levels 4 --alpha-u 1e-2 --out docs/results/csm1/s9_g2_l4_au1e-2   # likewise 1e-3, 1e-4
```
(`--alpha-u 1e-2` is the default now; written out for the record.) Wall clock with one or
two other runs on the 2 cores. "max abs v": the largest nodal velocity of the stationary
state (exactly 0 for the continuous problem: the fluid is at rest)."##;

const ALPHA_FINDINGS: &str = r##"What the table shows, by the issue's criteria (targets: g = 2 u_y 1 % / u_x 2 %, g = 4
1.5 % / 3 %, g = 8 3 % / 5 %; errors against BENCHMARKS §2.1):
* **g = 2 (criterion 1): met on every level, stationary.** Level 5 (h_min 0.0020):
  (−7.156, −65.956)e-3, 0.43 % / 0.22 %; level 6 (h_min 0.0010, 49,220 unknowns):
  (−7.138, −65.878)e-3, 0.68 % / 0.34 %. Levels 3 / 4 / 5 / 6: u_y = −65.779 / −65.999 /
  −65.956 / −65.878, u_x = −7.122 / −7.166 / −7.156 / −7.138 (criterion 4: changes 0.22e-3,
  0.04e-3, 0.08e-3 in u_y — the last one away from the reference, with max |v| up from
  0.011 to 0.019 m/s: the consistency error grows like α_u/h, see the mechanism below, so a
  fixed α_u shows on fine enough meshes; with α_u ∝ h it shrinks, next bullet but one). The
  seed's Eulerian values: −64.70 / −66.07 (h 0.004 / 0.002).
* **g = 4 (criterion 2): met on every level, stationary** — the explicit-interface cycles of
  the α_u = 1 runs (u_y wandering between −116e-3 and −120e-3 on level 4) are gone. Level 5:
  (−25.352, −122.376)e-3, 0.09 % / 0.06 % from Wick's ALE values; level 6 (50,630 unknowns):
  (−25.285, −122.226)e-3, 0.18 % / 0.06 %. Levels 3 / 4 / 5 / 6: u_y = −122.395 / −122.084 /
  −122.376 / −122.226, u_x = −25.391 / −25.236 / −25.352 / −25.285 (changes 0.31e-3, 0.29e-3,
  0.15e-3 in u_y, alternating around ≈ −122.25e-3, between Wick's (−25.33, −122.30) and the
  Lagrangian P3 values (−25.456, −122.614)). The seed's Eulerian values: −121.25 / −122.16.
* **α_u ∝ h from level 4 on, no guard (criterion 4; session 10)** (`--levels 3,4,5,6,7
  --alpha-u 1e-2,1e-2,5e-3,2.5e-3,1.25e-3`, folders `s10_g2_nested_auh/`, `s10_g4_nested_auh/`,
  about 20 min each with the two side by side; level 7: h_min 0.0005, 132,670 / 137,580
  unknowns, 15 / 9 steps of ≈ 80 s): the consistency velocity ~ α_u/h stops growing (g = 2
  level 6: max |v| 6.8e-3 against 0.019 m/s with the fixed 1e-2). g = 2: u_y = −65.999 /
  −65.976 / −65.961 / −66.005 on levels 4 / 5 / 6 / 7, u_x = −7.166 / −7.160 / −7.156 /
  −7.166; level 7 (−7.166, −66.005)e-3, 0.29 % / 0.14 %. g = 4: u_y = −122.084 / −122.502 /
  −122.522 / −122.434, u_x = −25.236 / −25.407 / −25.413 / −25.376; level 7 (−25.376,
  −122.434)e-3, 0.18 % / 0.11 % beyond Wick's values — but its monitor still moved by
  0.008e-3 per step when the stationary test (5e-3 relative per step) stopped it, towards the
  reference. So the levels stay within 0.2 % (g = 2) and 0.35 % (g = 4) of each other and of
  the references, the changes shrink from level 3 to 6, and level 7 moves back by 0.04e-3 /
  0.09e-3: bounded, **not a clean convergence rate**; no order is fitted. The
  nested start from the previous level's state needs no strain guard at α_u = 5e-3 and 2.5e-3
  (the from-rest paths broke at 1e-3, the mechanism below). The same schedule with the strain
  guard 0.25 (session 9, `s9_g2_nested_auh/`, `s9_g4_nested_auh/`) gives g = 2 −65.969 / −65.959
  on levels 5 / 6, but **spoils g = 4 on level 3 already**, where α_u is the default 1e-2 and
  only the guard differs: a "stationary" bar at (−12.687, −96.258)e-3, 21 % short, with a
  curled end (`s9_g4_nested_auh/csm1_g4_l3_bar.png`; the guard turns points of the bar fluid
  somewhere on the load path — not analysed). So the strain guard is not safe; the α_u ∝ h
  rows above do without it.
* **α_u = 0.1 against 1e-2** (same paths): g = 2 level 5 −65.748 against −65.956 (0.53 % /
  0.22 %), g = 4 level 5 −121.878 against −122.376; on levels 3 and 4 the two agree to
  0.1–0.2 %. The larger α_u drifts away from the reference as h falls — the signature of
  the consistency error below (its velocity grows like 1/h): max |v| 0.013 / 0.024 /
  0.026 m/s (g = 2, levels 3 / 4 / 5) against 0.011 / 0.0056 / 0.011 with 1e-2.
* **g = 8 (criterion 3): not met.** With α_u = 1e-2 the finer levels did not run through
  (the level-5 state could not be reached from the level-4 one at α_u = 1e-2 or 0.1 — the
  step from a two-cell to a one-cell film under the bar is a large move, and the nested start
  has no ramp). On level 4 α_u does not matter (0.1 → 0.01 moves u(A) by 0.002e-3 / 0.03e-3;
  max |v| 0.041 → 0.011 m/s): g = 8's u_x error is the contact, not the extension. With
  α_u = 1, nested 4 → 5 → 6 (`s9_g8_au1_nested/`, last rows of the table): level 6
  (h_min 0.0010, 54,310 unknowns, 619 s) ends at (−63.085, −191.379)e-3, 5.64 % / 0.50 % —
  u_y within its 3 %, u_x not within 5 %; the test called it stationary, but u_x was still
  moving by 0.05e-3 per 0.5 s step *away* from the reference (−63.63 at t = 4.2 s, −63.09 at
  10.2 s; 8e-4 relative per step passes `monitor_tol` 5e-3). The tip zoom
  (`csm1_g8_l6_tip.png`) shows the bar standing on its lower end corner at x ≈ 0.531.
  Level 7 on the same path (session 12, `s12_g8_au1_nested_l7/`, levels 4–6 reproduced to
  every printed digit; h_min 0.0005, 149,160 unknowns, 29 steps, 1,768 s):
  (−63.385, −192.128)e-3, **5.19 %** / 0.12 % — u_x still just outside its 5 %, and again
  still moving away from the reference when the test stopped it (0.004e-3 per step). The
  increments from level 5 shrink: u_x −1.057e-3 then −0.300e-3, u_y −1.785e-3 then
  −0.749e-3 (ratios 3.5 and 2.4).
* **The g = 8 stationary state depends on the path.** Level 5, α_u = 1: from rest with
  T_ramp = 10 s (`s8_g8_l5_300/`, session 8) (−62.543, −191.998)e-3; from the level-4 state
  (`s9_g8_au1_nested/`) (−62.028, −189.594)e-3 — both stationary, 1.3 % apart in u_y. Why:
  the walls are no-slip, so the solid points in the patches next to the bottom are pinned
  through `v = 0` at the wall nodes and the deformation equation: the bar sticks where it
  touches down (the extension of `u` has Neumann data on the walls; nothing else represents
  the contact). The seed's reference comes from its own load path. A free-slip bottom (below)
  lets the bar slide but does not make the limit unique either."##;

const FREE_SLIP: &str = r##"**g = 8 with a free-slip bottom** (`--bottom-free-slip`, `CsmParams::bottom_free_slip`:
`v_y = 0` and `v_x` free on the bottom wall, a diagnostic). The fluid is at rest in csm-1, so
the wall condition of the fluid does not enter the continuous stationary state; what it changes
is the contact: the solid's points next to the wall may slide.
```
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 300 --gravity 8 --levels 4,5,6 --nested --alpha-u 1 --bottom-free-slip --out docs/results/csm1/s9_g8_fs_nested
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 300 --gravity 8 --levels 5 --alpha-u 1 --bottom-free-slip --out docs/results/csm1/s9_g8_fs_l5_rest
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 300 --gravity 8 --levels 4,5,6 --nested --alpha-u 1,0.5,0.25 --bottom-free-slip --out docs/results/csm1/s10_g8_fs_nested_auh
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 300 --gravity 8 --levels 4,5,6,7 --nested --alpha-u 1 --bottom-free-slip --out docs/results/csm1/s12_g8_fs_nested_l7
```"##;

const FREE_SLIP_FINDINGS: &str = r##"* **Criterion 3's numbers are reached with the free-slip bottom**: level 6 (nested,
  55,520 unknowns) (−66.644, −192.050)e-3, 0.32 % / 0.16 %; level 5 from rest
  (−67.142, −193.874)e-3, 0.43 % / 0.79 % beyond the reference; level 5 nested
  (−65.123, −190.192)e-3, 2.59 % / 1.12 %; level 4 4.84 % / 2.02 %. With the no-slip bottom
  the same paths give 5.64 % / 0.50 % (level 6) and 7.2–6.5 % in u_x on level 5: held where it
  first touches, the bar's end cannot slide out to its equilibrium.
* **But on levels 4–6 the values are not converged in h, and the path still matters.** The nested levels
  4 / 5 / 6 change u_x by −1.50e-3 and −1.52e-3, u_y by −1.72e-3 and −1.86e-3: no decrease —
  the film between the bar and the wall is one cell thick on every level (lowest solid node
  y = 0.0063 / 0.0031 / 0.0016), so the bar sinks by about a cell per level and the deflection
  grows with it; the seed's value lies between our levels 6 and 7 by this trend, not at a
  limit. From rest, level 5 overshoots during the ramp onto the wall row (lowest solid node
  y = 0) and settles 1.9e-3 (u_x) / 3.7e-3 (u_y) deeper than the nested level 5. Contact is
  what csm-1 at g = 8 tests, and this discretization has no contact model (the wall acts only
  through the film of extension points that the J guard keeps fluid); the seed's reference is
  as path- and film-dependent. α_u = 1 in these runs because α_u = 1e-2 breaks the g = 8 path
  at the bar's end corner (above).
* **Level 7 (session 12, `s12_g8_fs_nested_l7/`: the same nested path 4 → 5 → 6 → 7, levels
  4–6 reproduced to every printed digit; level 7 h_min 0.0005, 152,220 unknowns, 13 steps,
  826 s):** (−67.096, −192.600)e-3, 0.36 % / 0.13 % *beyond* the reference. The increment
  from level 6 is −0.452e-3 in u_x and −0.550e-3 in u_y, 3.4× smaller than the two before it
  (−1.50, −1.52 / −1.72, −1.86): the first sign of convergence at g = 8, one increment only,
  so no order is claimed. Aitken's extrapolation of levels 5–7 (ratio 0.30 in both
  components) gives (−67.29, −192.83)e-3, 0.6 % / 0.25 % beyond the seed's values and below
  the wall-free Lagrangian bound (−72.09, −198.56)e-3. The lowest solid node is still
  1.5 h_min above the wall (y = 0.0008): the film keeps shrinking with the mesh.
* **α_u ∝ h does not change this** (session 10, `s10_g8_fs_nested_auh/`, α_u = 1 / 0.5 / 0.25
  on levels 4 / 5 / 6, 12 min): (−63.622, −188.473), (−64.876, −189.861), (−66.452,
  −191.828)e-3, level 6 0.61 % / 0.27 %; the increments grow (u_x 1.25e-3 then 1.58e-3, u_y
  1.39e-3 then 1.97e-3), so the g = 8 drift is the contact's, not the extension's.
* **Nor the fluid's viscosity at the benchmark's ν_f = 1e-3** (session 13; the fluid is at rest
  in csm-1, so ν_f must not matter in the limit; records `s13_*`, the commands of the table with
  `--nu-f`). No-slip bottom, level 4 from rest: ν_f = 1e-4 (−59.492, −185.155)e-3 against
  (−59.534, −185.442)e-3 at 1e-3 — the stationary state no longer depends on ν_f below the
  benchmark's value. ν_f = 1e-2 (nested 4 → 5): (−49.889, −169.374) and (−53.502,
  −174.651)e-3: ten times the viscosity holds the sticking bar 15–16e-3 higher (its end
  standing 0.025 / 0.019 above the wall instead of 0.0125 / 0.0031), while the free-slip bar
  at ν_f = 1e-2 reaches almost the same level-5 state (−65.121, −190.271)e-3 as at 1e-3
  (−65.123, −190.192)e-3 — the wall friction of the no-slip contact acts through the fluid in
  the film. At g = 2 (nested 3 → 4, α_u = 1e-2) level 4 gives u_y(A) −65.941, −65.999,
  −66.020, −66.005e-3 for ν_f = 1e-2, 1e-3, 1e-4, 1e-5: below 1e-3 the changes are ≤ 0.02e-3,
  so the 0.15 % offset of g = 2 is not the fluid's either.
* **The g = 8 states above are not stationary: the stationary test is too loose for them**
  (session 13, `--monitor-tol 1e-4` instead of the default 5e-3 per step, otherwise the commands
  of the table, `--max-steps 200`; records `s13_g8_fs_mtol1e-4_nested/`,
  `s13_g8_mtol1e-4_nested/`). Free-slip bottom: level 4 settles after 76 steps at
  (−63.769, −188.568)e-3 (the loose test stopped at (−63.622, −188.473)e-3), level 5 after 86
  steps (t = 41 s) at (−66.303, −191.562)e-3, **0.83 % / 0.41 %** from the seed's values (loose:
  (−65.123, −190.192)e-3, 2.59 % / 1.12 %) — the loose test had stopped level 5 1.2e-3 short in
  u_x while it crept by 0.03–0.06e-3 per step —, and level 6 after 55 steps (430 s) at
  **(−66.980, −192.438)e-3, 0.18 % / 0.05 % beyond** the seed's. Increments from level 4: u_x
  −2.534e-3 then −0.677e-3 (ratio 3.7), u_y −2.994e-3 then −0.876e-3 (ratio 3.4): with the tight
  test the free-slip values converge as h_min is halved (Aitken: (−67.23, −192.80)e-3, 0.6 % /
  0.2 % beyond the seed; one ratio each, no order claimed). No-slip bottom: level 4 never settles — after the
  loose test's stop at t = 13 s (−59.534e-3) u_x keeps creeping *away* from the reference,
  −59.1, −58.4, −57.8, −57.4e-3 at t = 16, 24, 40, 60 s, u_y wandering between −182.7 and
  −186.4e-3, until the 200 steps end at t = 63.8 s (−57.798, −182.700)e-3 (with step
  reductions at the end); level 5, started from there, reaches (−63.030, −192.647)e-3 at
  t = 7.5 s, still moving by 0.006e-3 per step (stopped by hand). So with the benchmark's
  no-slip bottom this discretization has no stationary g = 8 state on these meshes — the tip,
  held by the wall's `v = 0`, slides on —, and every no-slip value of the table is where the
  loose test happened to stop; with free slip the states settle, and the level-4/5 values above
  replace the table's as the stationary ones. At g = 2 and 4 the loose test is not what limits:
  with `--monitor-tol 2e-4` (nested 3 → 4; records `s13_g2_mtol2e-4_nested/`,
  `s13_g4_mtol2e-4_nested/`) level 4 ends at u_y(A) −65.995e-3 (g = 2; the quadrature-point
  flip-flop keeps it from passing the tight test within 108 steps, the value does not move) and
  −122.061e-3 (g = 4, stationary after 16 steps), against −65.999 and −122.084e-3 with the loose
  test — the 0.15 % offset of g = 2 is not the test's either."##;

const ALPHA_MECHANISM: &str = r##"**The mechanism (measured with the runs above; g = 2, level 4 from rest).** A node of a cut
patch has one pair of deformation rows, and in a cut patch they carry both terms:
`s_d (v·∇u − v, ψ_k)_S + α_u (∇u, ∇ψ_k)_F`. In the stationary state `∇u` has a kink at the
interface the discrete `u` cannot follow, so the extension part is not zero, and the row can
only be satisfied by a velocity `v ≈ −(α_u/s_d) M_S⁻¹ (∇u, ∇ψ)_F` with `M_S` the mass matrix of
the solid part — large at the nodes whose functions barely touch the solid. These nodal
velocities drive the steady flow next to the bar that every earlier run showed (max |v| grew
with refinement, 0.038 / 0.068 / 0.079 m/s on levels 3 / 4 / 5 at g = 2), and the flow's
traction bends the bar back. The table: α_u 1 → 1e-2 lowers max |v| by 12× and moves u(A)
by 0.6 % onto the reference. Smaller α_u breaks the path (1e-3 and 1e-4 fail at the same
state, t = 2.77 s, u_y(A) ≈ −0.032 … −0.035: the lower corner of the bar's end crosses a mesh row, a
step after remeshing starts at ‖R‖ ≈ 1e8 in the momentum rows there): the fluid nodes' `u`
is then decided by the deformation equation on solid slivers, extrapolated across the patch.
g = 8 on level 4 also failed with α_u = 1e-2 from rest (t = 4.39 s) and with 3e-2 (t =
1.96 s, the same corner at u_y(A) ≈ −0.037), so the table's g = 8 run starts at α_u = 0.1 and
continues at 1e-2 on the same level (`--levels 4,4,… --alpha-u 0.1,0.01`).
Tried and dropped (the code is not kept): rows by the phase of the node (a solid node's
`ψ_k` tests the deformation equation only, a fluid node's the extension only, over the whole
patch) — the bar then does not bend at all (u(A) ≈ 0, max |v| 0.29 / 1.3 m/s on levels 3 /
4): without the deformation equation in the fluid nodes' rows nothing ties their velocity to
the solid's motion, the solid next to the interface flows with the fluid, and its weight is
carried by a steady flow. The deformation equation has to be tested with every function
that sees the solid.

**A strain guard** (`--solid-strain-max E`, `FsiParams::solid_strain_max`, off by default):
the failing steps at small α_u start with solid points whose stress (≈ 3e10 Pa from the
residual 8.6e7 N/m of a row with h = 0.003) needs `|∇u|` of order 100 while `J` is inside
the guard, i.e. extension points with an absurd shear. Counting points whose Green–Lagrange
strain exceeds 0.25 as fluid (the bar strains by a few per cent) lets g = 2 level 4 run with
α_u = 1e-3: (−7.172, −66.015)e-3, 0.20 % / 0.13 %, max |v| 1.8e-3 m/s (table, last row) — 0.016e-3
from the α_u = 1e-2 value, so 1e-2 is converged in α_u to 0.03 % here. It does not rescue
g = 8 at α_u = 1e-2 from rest: that run failed at t = 7.82 s instead of 4.39 s, after the tip
value had jumped by 25e-3 at a remeshing (`s9_g8_l4_au1e-2_e025/`), and at g = 4 it spoils the result on level 3 (21 % short,
`s9_g4_nested_auh/`, above). Not made the default."##;

const INTRO_GUARD: &str = r##"The Q2 patch element and pseudo-time path of the section below, with one change: a point
of the IPS solid (`x − u(x) ∈ Ŝ`) counts as solid only if `J = det(I − ∇u)` of the frozen
deformation lies in `[0.8, 1.25]` (`csm::SOLID_DET_MIN`, now csm-1's default; it was the
kernel's `[0.2, 5]`). Why, measured: the step of the old g = 2 level-4 run that was rejected
five times (t = 2.57 s) starts with quadrature points of one cut patch at the lower corner of
the bar's end that have just changed from fluid to solid; their deformation is the
extension's, `∂u_y/∂y ≈ −0.30`, `J = 1.21 … 1.29`, and Newton's first trial steps give
`|∇u| ≈ 5`, `|σ_s| ≈ 3e8` Pa there (kernel diagnostics, not kept in the code). The bar's
strains are small, so such points are extension, not material. A step's Newton solve also
stops at the 15 iterations after which the step is rejected anyway (it ran to 25).

```
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --gravity 2 --levels 2 --out docs/results/csm1/q2_det08_l2
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --gravity 2,4 --levels 3,4,5 --out docs/results/csm1/q2_det08  # stopped by hand in g = 4 level 4 (not kept)
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --k-max 0.5 --gravity 4 --levels 2,3,4 --out docs/results/csm1/q2_k05_g4  # level 4 stopped by hand
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --k-max 0.5 --max-steps 150 --geometry-iterations 3 --gravity 4 --levels 3 --out docs/results/csm1/q2_k05_gi3_g4_l3
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 150 --gravity 8 --levels 2,3,4 --out docs/results/csm1/q2_k05_g8
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 150 --gravity 8 --levels 5 --out docs/results/csm1/q2_k05_g8_l5
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --k-max 0.5 --max-steps 150 --gravity 2 --levels 5 --out docs/results/csm1/q2_k05_g2_l5  # stopped by hand
cargo test --release --test csm1 q2_coarse     # criterion 5: level 2 within 10 %, level 3 closer (64 s)
# branch csm8, code of commit 0c16f1d (binary built from its working tree before the commit; the later edits removed an unused option): the motion test and the pictures with the J guard (section "The arm" below)
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 5 --gravity 2 --levels 3 --out docs/results/csm1/csm8_g2_l3
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 150 --gravity 8 --levels 4 --out docs/results/csm1/csm8_g8_l4
cargo run --release --example csm1 -- --element q2 --solid-det-min 0.8 --ramp 10 --k-max 0.5 --max-steps 150 --gravity 8 --levels 5 --out docs/results/csm1/csm8_g8_l5
```
Example defaults otherwise (k0 = 0.05 s, k_max = 2 s, remesh every 2 steps, at most one
smallest cell of solid motion per step, cut depth 3, band 2). Errors |(|u| − |ref|)/|ref||;
"tip osc." = max − min of u(A) over the last 6 steps (includes the approach to the limit);
"steps (rejected)": accepted steps and rejected step sizes; wall clock on 2 cores shared
with two other heavy runs. Failed and stopped runs: u(A) (in parentheses), its errors and
the unknowns of the last accepted step; their time is the sum of the logged steps."##;

const GUARD_FINDINGS: &str = r##"What the table shows, by the issue's criteria (targets: g = 2 u_y 1 % / u_x 2 %, g = 4
1.5 % / 3 %, g = 8 3 % / 5 %):
* **Cost.** The guard removes the rejected steps that dominated the old runs: g = 2 level 4
  in 29 steps and 88 s instead of 74 steps and 982 s (698 s of which were 5 rejected
  steps), u(A) moves by 0.4 % / 0.2 % ((−7.113, −65.763) → (−7.082, −65.621)e-3). Profile of
  that run (`--verbose`, 10,750 unknowns, 127 Newton iterations): Jacobian assembly 32 s
  (0.25 s per iteration, the depth-3 cut rule on the cut patches), LU 35 s (0.27 s),
  back-substitutions 3 s; the other 13 s are the line-search residuals, remeshing and the tip
  search. Level 5 (21k unknowns) costs 5–8 s per step. Level 5 now runs through the load ramp
  (the earlier level-5 run, T_ramp = 10 s, half a cell per step, failed at t = 4.38 s).
* **g = 2 (criterion 1): met on level 4, not on level 5.** Level 4: 0.72 % / 1.46 %,
  stationary. Level 5 with k_max = 2 s never becomes stationary: from t ≈ 20 s on it
  alternates between two states, u(A) = (−6.83, −64.52)e-3 and (−6.92, −64.85)e-3 (a
  period-2 cycle of the explicit interface: the domain frozen at one state gives the other),
  1.9–2.4 % / 3.7–5.0 % below the reference, until t_end = 200 s. The same with
  k_max = 0.5 s (`q2_k05_g2_l5/`) took the same steps through the load ramp (k < 0.5 s
  there) and was stopped by hand at t = 5.15 s to leave the cores to g = 8 level 5, before
  it could show whether smaller steps remove the cycle.
* **g = 4 (criterion 2): not met.** Level 2 happens to lie at 0.31 % / 0.47 %, but level 3 is
  3.3 % / 6.8 % below (stationary only with 3 geometry iterations per step,
  `--geometry-iterations 3`, (−23.60, −118.25)e-3; the explicit runs cycle: between
  u_y = −110e-3 and −120e-3 with k_max = 2 s, by 0.45e-3 around −118.1e-3 with 0.5 s), and level 4
  (explicit, k_max = 0.5 s) wanders between u_y = −116e-3 and −120e-3 (stopped by hand at
  step 101, t = 38 s). Level 5 was not run for g = 4.
* **g = 8 (criterion 3): u_y met on level 5, u_x not; not met on level 4.** Levels 2, 3, 4 are stationary with the bar on
  the channel bottom, 21.3 %, 9.3 %, 3.5 % (u_y) and 42 %, 22 %, 11 % (u_x) below the seed's
  value. The lowest solid node is at y = 0.05, 0.025, 0.0125 m: the bar stops about four
  cells above the wall at every level, so this error is first order in h (differences
  23.2e-3 and 11.1e-3 in u_y). Not because of a wall condition (an earlier version of this
  page said u = 0 on the wall; `csm::constraints` sets u = 0 on the cylinder only, and on
  the wall under the bar's end u follows the bar: u = (−63.0, −183.7)e-3 at (0.54, 0) on
  level 4, where J = det(I − ∇u) = 0.56); what the section "The arm" below measured: on
  level 5 the material's lower tip corner φ(0.6, 0.19) = (0.5325, 0.0013) has J = 0.70,
  below the guard's 0.8, so the guard treats the bar's corner at the wall as fluid. Level 5 (`q2_k05_g8_l5/`, 22,810 unknowns) ends at the
  step limit (150, t = 13.4 s) one step short of the stationary test: the last two steps
  meet it (rate 9e-5 and 7e-5 m/s, u(A) changes by at most 2e-5 per step; three such
  steps are required), the step before was a remeshing. Its u(A) = (−61.82, −190.82)e-3 is
  0.80 % (u_y, target 3 %: met) and 7.5 % (u_x, target 5 %: not met) from the seed's value,
  the lowest solid node at y = 0.0031 m (the gap to the wall halves again); u_y over levels
  2–5: −151.3, −174.5, −185.6, −190.8e-3 (differences 23.2, 11.1, 5.3e-3: first order), u_x
  −38.6, −52.4, −59.3, −61.8e-3. Formally not stationary (flag false in the record).
* **Convergence under halving h (criterion 4): only for g = 8** (four levels, see above). g = 2: u_y −64.70, −65.73,
  −65.62, (−64.5 … −64.9)e-3 on levels 2–5 — not monotone, and the finest mesh is farther
  from the reference than levels 3 and 4; the level-to-level differences (0.1–1e-3) are of
  the size of the limit cycles. g = 4: −121.9, −118.3, (−116 … −120)e-3 on levels 2–4, away
  from the reference. Why the finer meshes deflect less at g = 2, 4 is not found: the guard
  changes level 4 by 0.2 % only; the level-5 states are cycles, not stationary solutions.
* **Criterion 5: met** by `tests/csm1.rs`
  (`q2_coarse_mesh_within_ten_percent_and_refinement_approaches_reference`, 64 s): Q2,
  g = 2, level 2 (h_min = 0.018) 4.1 % / 2.1 % from the reference, level 3 1.0 % / 0.55 %.
* **Limit cycles (explicit interface).** Smaller pseudo-time steps shrink them (g = 4
  level 3: tip amplitude 7e-3 with k_max = 2 s, 0.45e-3 with 0.5 s) but do not remove them;
  re-freezing the domain at the new iterate within the step (3 geometry iterations) made
  g = 4 level 3 stationary at 3× the cost per step. Not tried on finer meshes for lack of
  time.
* Also measured: α_u = 1e3 instead of 1 (kernel guard [0.2, 5], level 4, g = 2): the bar
  does not come down (u_y(A) stays between −0.027 and −0.034 while the load reaches g = 2;
  `q2_l4_alpha_u1e3_stopped/`, stopped by hand). The diagnosis behind the guard:
  `diag_q2_l4_g2_step12/`."##;

const ARM: &str = r##"## The arm beyond the bar's end at g = 8 (branch csm8, commit 0c16f1d)

The g = 8 level-5 picture of `q2_k05_g8_l5/` shows solid cells rising up-right from the
contact point to (0.56, 0.05), outlined in red; on level 4 (`q2_k05_g8/`) only the red line.
Measured with `examples/csm1_arm.rs` (it repeats the run, stores the final state and samples
it; `cargo run --release --example csm1_arm -- --level 5 --gravity 8 --dump <file>`, the
same u(A) as the stored runs to all digits printed: (−59.268, −185.561)e-3 on level 4,
(−61.821, −190.817)e-3 on level 5). The material motion φ was computed by continuation from
the clamp (`ips::branch::MaterialBranch`: Newton for `x − u(x) = X̂` on a grid of spacing
h_min / 2 over the bar, each solve started from its neighbour's solution; every point on
level 4, all but the upper tip corner (0.6, 0.21) on level 5).

* **Level 4: only the picture.** No sample point (2 mm grid over [0.48, 0.62] × [0, 0.09])
  beyond the bar's end has `x − u(x) ∈ Ŝ`; the reference points near the tip have one
  preimage each (Newton from 1271 starts), all on the material branch. The red line was the
  picture's fixed point `x ← X̂ + u(x)` (30 iterations, no convergence test) for the upper
  tip corner (0.6, 0.21): it ended at (0.554, 0.034) with residual |x − u(x) − X̂| = 1.4e-3,
  while φ(0.6, 0.21) = (0.5469, 0.0223).
* **Level 5: a fold of the extension, fluid in the computation.** 69 sample points beyond
  the bar's end (x ≈ 0.54 … 0.56, y ≈ 0.018 … 0.052) have `x − u(x) ∈ Ŝ`, all in the
  upper tip corner of Ŝ, `X̂ ∈ [0.590, 0.600] × [0.204, 0.210]`, with
  `J = det(I − ∇u) ∈ [−0.70, 0.34]` (J changes sign: ψ = id − u folds): 13 of the 14 such `X̂`
  tried have three preimages (the arm point, the material one in the bar, 0.012 … 0.037
  away, and a third between them, on the fold's middle sheet; the 14th, J = 0.002, lies on
  the fold line and has two); e.g. the arm point (0.5560, 0.0520), J = 0.34, and the
  material preimage (0.5429, 0.0178) of the same `X̂` = (0.5985, 0.2098). So the arm is not the bar's end folding: it is the harmonic
  extension folding over the bar's upper tip corner, a second (and third) preimage of it,
  which seed Remark 6.5 excludes. No point there passes the J guard, so the kernel
  (`FullyEulerian`, J ∈ [0.8, 1.25]) already treats all of it as **fluid**; the picture drew
  it as solid because its affiliation (5 × 5 points per cell) tested `x − u(x) ∈ Ŝ` only, and
  the red line followed the fixed point to the arm (the only preimage it found for the corner
  (0.6, 0.21) is the arm's end (0.558, 0.054), J = 0.37). The solid and cut cells of the
  picture form one edge-connected component, so a flood fill from the clamp would not have
  removed it; no sample point passing the guard is off the material branch, so rejecting
  non-material preimages in the kernel (written on this branch, removed without a run)
  would change nothing in these final states.
* **What still saw the arm:** the pseudo-time path's motion measure and stationary test
  (`csm::solid_motion`: nodes with `x − u(x) ∈ Ŝ` in both states, i.e. the arm's nodes,
  which move with the extension) and the reported lowest solid node / solid velocity.
* **Changed (branch csm8):** (1) the motion and stationary test and `lowest_solid_y` use the
  kernel's solid test at the nodes, `x − u(x) ∈ Ŝ` and J in the guard (`csm::solid_nodes`);
  (2) the pictures' affiliation applies the run's J guard
  (`pictures::cell_affiliation_guarded`), the red line is the material boundary φ(∂Ŝ) by
  continuation (the fixed point only on the cylinder arc, and `deformed_points` now drops
  points whose fixed point does not converge), and the `_tip.png` zoom is centred at the
  current tip x_A instead of the reference tip (0.6, 0.2), which at g = 8 showed empty
  fluid. g = 2 level 3 is unchanged to all digits (`csm8_g2_l3/`: (−7.113, −65.734)e-3, 22
  steps); g = 8 level 4 moves by 0.45 % (u_x) and 0.06 % (u_y) (a different step sequence,
  63 steps as before, 11,130 unknowns instead of 11,250; `csm8_g8_l4/`). Level 5 (`csm8_g8_l5/`): u(A) =
  (−62.513, −192.024)e-3, 6.50 % (u_x, target 5 %: not met) and 0.17 % (u_y) from the seed's
  value, but **not stationary**: the step limit (150) stopped it at t = 11.06 s (the old run:
  t = 13.39 s), rate 9.2e-3 m/s against the test's 1e-3, u_y(A) still changing by up to
  0.15e-3 per step, 12 rejected step sizes (old run: 6), 1376 s. Its pictures show no arm, by the
  guard, but the fold is still there: `csm1_arm --level 5 --gravity 8` repeats the run (the
  same u(A) to all digits, 1030 s) and finds 78 sample points beyond the bar's end with
  `x − u(x)` in the upper tip corner of Ŝ and J ∈ [−0.94, 0.37], all fluid in the kernel,
  none passing the guard off the material branch; the corner (0.6, 0.21) now has three
  preimages: the material one (0.5437, 0.0158), J = 1.00, one on the middle sheet, J = −0.65,
  and the arm's end (0.5581, 0.0544), J = 0.37. The material lower tip corner φ(0.6, 0.19) =
  (0.5313, 0.0001) (J = 0.89) touches the wall."##;

const INTRO_Q2: &str = r##"The same Fully Eulerian system, pseudo-time path and meshes as below, with the biquadratic
patch element (`--element q2`; same nodes and unknowns as Q1, one Q2 element per patch of four
cells). The Q1 error below is the bending bar's: Q1 with 3 cells across the 0.02 m thick bar
locks (too stiff); Q2 does not.

```
cargo run --release --example csm1 -- --gravity 2,4 --levels 4 --element q2 --ramp 5 --out docs/results/csm1/q2_l4
cargo run --release -- csm1 --gravity 2 --element q2 --level 4 --ramp-time 5     # the same through the CLI
```"##;

const Q2_NOT_RECORDED: &str = r##"| 0.5 | Q2 | 3 | 0.0084 | 6560 | −0.458 | −16.682 | (g = 2 values / 4: −1.80 / −16.53) | | +0.9 % | 108 | no (tip limit cycle 0.75e-3) | 123 |"##;

const Q2_FINDINGS: &str = r##"* **g = 2 meets the issue's targets** (u_y within 1 %, u_x within 2 %) on the level-4 mesh
  with 10,750 unknowns; the run is deterministic (repeated twice, identical to all digits
  printed). Pictures: `docs/results/csm1/q2_l4/csm1_g2_l4_bar.png`, `..._tip.png`, ParaView:
  `csm1_g2_l4.vtu` (fields, `solid` = 1 / 0.5 cut / 0 fluid per cell).
* **g = 4 now reaches its stationary limit with Q2 on level 4, but not the accuracy targets**:
  u(A) = (−24.06, −119.38)e-3, 5.0 % (u_x, target 3 %) and 2.4 % (u_y, target 1.5 %) from
  the reference, 281 steps (T_ramp = 10 s, half a cell of motion per step), the tip in a
  limit cycle of 0.85e-3 in u_y (single quadrature points flipping phase with the explicit
  interface; the last steps alternate between −119.4e-3 and −120.0e-3):
  `cargo run --release --example csm1 -- --gravity 4 --levels 4 --element q2 --ramp 10
  --max-move 0.5 --out docs/results/csm1/q2_l4_g4_ramp10` (2,661 s on the shared cores).
  What changed: a step whose Newton solve needs more than 15 iterations is rejected and
  retried smaller (`TimeSettings::max_accepted_iterations`; the g = 2 steps need at most 12).
  The failing run below had accepted a 22-iteration step at t = 8.0 s that moved the tip
  *up* by 2.3 mm during the ramp — another solution of that step's system — and the next
  step started from ‖R‖ = 5.4e5 (largest entries: v_y rows of fluid nodes beside the tip).
  With the limit that step is retried at k/2 and k/4 and the run goes on. Level 5 (the next
  halving of h, about 4× the unknowns) was not run in this session.
* **g = 8 with Q2 on level 4 reaches its stationary limit** with the bar's tip down at the
  channel bottom (lowest solid node y = 0.0125 m): u(A) = (−59.69, −185.17)e-3, 10.7 % (u_x,
  target 5 %) and 3.7 % (u_y, target 3 %) from the seed's values, 144 steps, 1,009 s:
  `cargo run --release --example csm1 -- --gravity 8 --levels 4 --element q2 --ramp 10
  --max-move 0.5 --out docs/results/csm1/q2_l4_g8_ramp10`. Targets not reached on level 4.
* Before that fix, g = 4 was not reached with Q2: on level 4 the pseudo-time path stopped during the load ramp
  (T_ramp = 5 s) at t = 4.04 s, u(A) = (−14.5, −92.9)e-3: the step after a remeshing starts
  at ‖R‖ = 6.7e3 and Newton (natural monotonicity) cannot reduce it at any step size down
  to k_min = 1e-3, with and without the new near-fold guard (identical steps). With
  T_ramp = 10 s and half the motion per step it failed at t = 8.0 s (before the guard) with
  ‖R‖ = 1.3e10 at a step start — the near-fold blow-up the guard now removes (points with
  det(I − ∇u) outside [0.2, 5] count as fluid, `FsiParams::solid_det_min`). Rerun with the
  guard and the same settings: identical steps up to step 91, then the same step 92 at
  t = 8.0 s fails, now from ‖R‖ = 5.4e5 instead of 1.3e10 — the blow-up is gone, the step
  after the remeshing still cannot be solved at any step size. Not resolved in this session:
  the state transferred to the rebuilt mesh is far from equilibrium near the tip and the
  frozen-domain Newton does not recover from it; an implicit domain (shape derivatives) or
  locally modified elements on the cut patches are the candidates.
* Q2 on level 3 (patches 0.025 m, wider than the bar) is not robust: g = 2 failed at
  t = 2.5 s (T_ramp = 1) and t = 6.6 s (T_ramp = 5) with ‖R‖ ≈ 1e10–1e11 at a step start."##;

const METHOD: &str = r##"## Method (pseudo-time path, `problems::csm::solve_pseudo_time`)
Backward-Euler time stepping of the full Problem 6.7 to its stationary limit:
time terms `(ρ(v − v^{n−1})/k, φ)` (ρ = ρ_f in F, J ρ̂_s in S) and `s_d((u − u^{n−1})/k, ψ)_S`
in `physics::fully_eulerian` (`TimeTerms`, old values = old nodal solution, exact Jacobian,
FD-tested), driver `solver::time::run` (adaptive k, stationary test), gravity ramp
`g(t) = g·min(1, t/T_ramp)`, domain affiliation of each step frozen at the old step (explicit
interface), the solid's motion per step limited to `max_move_cells` smallest cells, mesh rebuilt
around the interface after every step, Newton with the natural monotonicity test
(`solver::newton::solve_natural`). Q1, cut depth 3, band 2 cells, α_u = 1, α_p = 1e-6,
s_d = μ_s/0.02².

Commands (release; outputs as stored here):
```
cargo run --release --example csm1 -- --gravity 2,4,8 --levels 3 --out docs/results/csm1/l3_ramp1
cargo run --release --example csm1 -- --gravity 8 --levels 3 --ramp 10 --out docs/results/csm1/g8_l3_ramp10
cargo run --release --example csm1 -- --gravity 2 --levels 4 --ramp 5 --max-move 0.5 --out docs/results/csm1/l4_g2_ramp5_failed
cargo run --release --example csm1 -- --gravity 2 --levels 3 --nu-f 1e-5 --out docs/results/csm1/g2_l3_nu1e-5
cargo test --release --test csm1        # 2 tests, 17 s alone (79 s with two other runs on the cores)
cargo test --release --lib -- fully_eulerian solver::time   # FD Jacobians incl. time terms
```
Each writes `csm1.json` (full records incl. every time step), `csm1_table.md` and a per-run
step log `csm1_g{g}_l{level}_steps.jsonl` written as the steps are computed.
"##;

const Q1_NOT_RECORDED: &str = r##"| 4 | 4 | 5 | 0.0041 | ~10,800 | – | – | | | ≥ 56 | no | | | | | | stopped at t = 3.0 s at the end of the session (same difficulty at step 56: 3 rejections) |"##;

const Q1_NOTES: &str = r##"Reference (BENCHMARKS §2.1): g = 2: (−7.187, −66.10), g = 4 (Wick): (−25.33, −122.30),
g = 8 (seed, finest Eulerian): (−66.857, −192.35). Columns: error as (|u| − |ref|)/|ref|, so −
means too little deflection; "tip osc." = max − min of u(A) over the last 6 steps; velocities in
m/s; |p| in Pa; "lowest solid node y" = lowest node with x − u(x) ∈ Ŝ (the bottom wall is y = 0).
Level-3 runs: `docs/results/csm1/l3_ramp1`, g = 8 with T_ramp = 10 s:
`docs/results/csm1/g8_l3_ramp10`, the failed level-4 run: `docs/results/csm1/l4_g2_ramp5_failed`,
g = 2 with ν_f = 1e-5: `docs/results/csm1/g2_l3_nu1e-5` (−4.526, −52.822), 80 steps.
Level-3 g = 4, 8 were computed before the fold guard of the kernel (points with
det(I − ∇u) ≤ 0 treated as fluid) was added; g = 2 level 3 was recomputed with it (identical,
−53.071 with the final settings in `tests/csm1.rs`).
Runtimes are wall clock on 2 cores shared with two or three other runs.
"##;

const REACHED: &str = r##"## What is reached, what is not
* **g = 2, 4, 8 are reached** (the gravity continuation of the previous version stalled
  below g = 2): on level 3 all three runs end in the stationary limit (g = 4 meets the test
  only on the tip, see below), on level 4 see the table. Solid velocity at the end 1e-5 m/s
  (the stationary state has v = 0 in S).
* **Accuracy targets are not reached.** Level 3 is 20 % (g = 2) and 17 % (g = 4) below the
  reference in u_y(A), 33–37 % in u_x(A); g = 8 is 4.9 % below, but there the bar is stopped by
  the wall, so this says little about the discretization. Between level 3 and 4 the error
  falls by about 2.5–3× (g = 0.5 with the continuation: 18.0 % → 6.5 %), so with this Q1
  discretization 1 % needs level 6 (about 20 cells across the bar, 50k–60k unknowns); level 5
  already costs 3 s per LU here (20k unknowns, COLAMD; `Ordering::Amd` and nested dissection
  were slower on this matrix), i.e. 10–20 minutes per run, which did not fit.
* Cause of the large error (measured, not fixed): not the fluid. With ν_f = 1e-5 instead of
  1e-3 the level-3 g = 2 limit is the same (−52.82e-3 vs −53.04e-3, 0.4 %), so the spurious fluid
  currents at the end (max |v| = 3.8e-2 m/s, |p| ≤ 11.5 Pa in the fluid, all near the
  interface) carry no load. What remains is the solid discretization on the unfitted mesh:
  Q1 in bending with 3 cells across the bar at level 3 (shear locking is too stiff, the
  error sign is right: under-deflection) plus the cut-patch coupling.
* Level 4 (the main open problem; measured): the same failure at the same state with and
  without the fold guard — after step 60 (g = 2, t = 5.2 s, u_y(A) = −61.6e-3, i.e. already
  closer to the reference than level 3) the next step starts from ‖R‖ = 4.8e15 at every step
  size: the explicit domain update puts nearly folded extension points (J ≈ 0⁺) inside
  the solid, where σ_s explodes. The deeper cause is the small-cut problem below; the cure is
  a stabilized extension on cut patches (ghost-penalty-like, or the locally modified
  elements of DESIGN §2.6), or an implicit domain per step with the shape derivatives. Not
  done in this session.
* Robustness limits (measured): (1) Single quadrature points flipping phase between steps
  leave a limit cycle (tip amplitude 1e-4 … 3e-3 relative, reported as `tip_oscillation`).
  (2) Extension nodes on patches with a small solid part have their u fixed by the stress of
  that small part against the weak extension (α_u = 1); they jump by up to half a cell when a
  quadrature point flips. The motion limit therefore uses the solid's nodes only. A jump can
  still leave an inverted "solid" point at the start of the next step (level 4, g = 2 with
  T_ramp = 1: NaN residual at t = 2.49 s in the dynamic overshoot, u_y = −79e-3 vs ~−60e-3
  static). Ramping the load slowly (T_ramp = 5 s for g = 2, 4; 10 s for g = 8: the bar's first
  period is ~1 s, so a fast ramp overshoots by up to 2×, and at g = 8 it hits the wall hard —
  level 3 with T_ramp = 1 failed at t = 3.2 s with ‖R‖ = 1e7) avoids it. α_u = 1e3 also
  removed the Newton failures at level 4 but made the level-3 tip value jumpier; not adopted.
* Old values in the time terms are the old nodal values, not the IPS transfer along
  T_n^{-1}: irrelevant for the stationary limit (time terms vanish), needed for the falling
  ball (not implemented; the kernel's `TimeTerms` takes per-patch old coefficients, so a
  transferred old solution can be passed in without changing the kernel)."##;

/// "yes" / "**no**": whether the run's result met the stationary test.
fn stationary_cell(r: &Value) -> &'static str {
    if r["stationary"].as_bool() == Some(true) {
        "yes"
    } else {
        "**no**"
    }
}

impl Stored {
    /// Rejected step sizes over the whole run.
    fn rejected(&self) -> u64 {
        self.steps
            .iter()
            .map(|st| st["rejected"].as_u64().unwrap_or(0))
            .sum()
    }
}

/// One stored run of one gravity, read back from its folder.
struct Stored {
    gravity: f64,
    level: u64,
    /// The extension weight, if the record has it.
    alpha_u: Option<f64>,
    /// `CsmResult` as JSON (None: the run failed).
    result: Option<Value>,
    /// The step log: one JSON object per accepted step.
    steps: Vec<Value>,
    /// The residual norm at the start of the failed step (from the failure message).
    start_residual: Option<f64>,
    /// Stopped by hand: a step log without a row in `csm1.json`.
    interrupted: bool,
}

/// `(g, level)` of a step log of the example, `csm1_g{g}_l{level}_steps.jsonl` (the CLI's
/// logs, `csm1_g{g}_steps.jsonl`, have no level).
fn step_log_key(name: &str) -> Option<(f64, u64)> {
    let rest = name.strip_prefix("csm1_g")?.strip_suffix("_steps.jsonl")?;
    let (g, l) = rest.split_once("_l")?;
    Some((g.parse().ok()?, l.parse().ok()?))
}

/// Whether `dir` holds step logs of the example.
fn has_step_logs(dir: &Path) -> bool {
    std::fs::read_dir(dir).is_ok_and(|d| {
        d.filter_map(|e| e.ok())
            .any(|e| step_log_key(&e.file_name().to_string_lossy()).is_some())
    })
}

/// A study folder: its runs, from `csm1.json` (this example) or `record.json` (the CLI).
fn load(dir: &Path) -> Result<Vec<Stored>, String> {
    let read = |p: &Path| -> Result<Value, String> {
        let text = std::fs::read_to_string(p).map_err(|e| format!("{}: {e}", p.display()))?;
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", p.display()))
    };
    let steps = |name: String| -> Vec<Value> {
        std::fs::read_to_string(dir.join(name))
            .map(|t| {
                t.lines()
                    .filter_map(|l| serde_json::from_str(l).ok())
                    .collect()
            })
            .unwrap_or_default()
    };
    let example = dir.join("csm1.json");
    if example.is_file() || has_step_logs(dir) {
        let rows = if example.is_file() {
            read(&example)?
        } else {
            Value::Array(Vec::new())
        };
        let rows = rows
            .as_array()
            .ok_or(format!("{}: not a list", example.display()))?;
        let mut stored: Vec<Stored> = rows
            .iter()
            .map(|r| {
                let g = r["gravity"].as_f64().unwrap_or(f64::NAN);
                let l = r["level"].as_u64().unwrap_or(0);
                Stored {
                    gravity: g,
                    level: l,
                    alpha_u: r["alpha_u"].as_f64(),
                    result: Some(r["result"].clone()).filter(|v| v.is_object()),
                    steps: steps(
                        r["log"]
                            .as_str()
                            .map_or(format!("csm1_g{g}_l{l}_steps.jsonl"), String::from),
                    ),
                    start_residual: r["error"].as_str().and_then(|e| {
                        let rest = e.split("residual history [").nth(1)?;
                        rest.split([',', ']']).next()?.trim().parse().ok()
                    }),
                    interrupted: false,
                }
            })
            .collect();
        // Step logs without a row: runs stopped by hand (no result, no error).
        let mut logs: Vec<(f64, u64, String)> = std::fs::read_dir(dir)
            .map_err(|e| format!("{}: {e}", dir.display()))?
            .filter_map(|e| {
                let name = e.ok()?.file_name().into_string().ok()?;
                let (g, l) = step_log_key(&name)?;
                Some((g, l, name))
            })
            .collect();
        logs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        for (g, l, name) in logs {
            if !stored.iter().any(|r| r.gravity == g && r.level == l) {
                stored.push(Stored {
                    gravity: g,
                    level: l,
                    alpha_u: None,
                    result: None,
                    steps: steps(name),
                    start_residual: None,
                    interrupted: true,
                });
            }
        }
        return Ok(stored);
    }
    // The CLI's record: one cycle per gravity with the contract's keys.
    let rec = read(&dir.join("record.json"))?;
    let level = rec["parameters"]["level"].as_u64().unwrap_or(0);
    let cycles = rec["cycles"].as_array().cloned().unwrap_or_default();
    Ok(cycles
        .iter()
        .map(|c| {
            let v = &c["values"];
            let g = v["gravity"].as_f64().unwrap_or(f64::NAN);
            let result = serde_json::json!({
                "h_min": c["h_min"], "n_dofs": c["n_dofs"], "ux_a": v["ux_a"], "uy_a": v["uy_a"],
                "stationary": v["stationary"].as_f64() == Some(1.0),
                "max_velocity": v["max_velocity"], "lowest_solid_y": v["lowest_solid_y"],
                "t_total": c["times"]["total"],
            });
            Stored {
                gravity: g,
                level,
                alpha_u: None,
                result: Some(result),
                steps: steps(format!("csm1_g{g}_steps.jsonl")),
                start_residual: None,
                interrupted: false,
            }
        })
        .collect())
}

fn f(v: &Value) -> f64 {
    v.as_f64().unwrap_or(f64::NAN)
}

/// `(|u| − |ref|) / |ref|` in %.
fn dev(u: f64, r: f64) -> f64 {
    100.0 * (u.abs() - r.abs()) / r.abs()
}

/// Where a failed run stopped: `(t, step, unknowns, u(A))` of the last accepted step; `t`
/// with the residual at the start of the failed step if known.
fn stopped_at(s: &Stored) -> (String, usize, String, [f64; 2]) {
    let last = s.steps.last();
    let t = last.map_or(f64::NAN, |l| f(&l["t"]));
    let t = match s.start_residual {
        Some(r) => format!("{t:.2} s, ‖R‖ = {r:.1e} at the step start"),
        None => format!("{t:.2} s"),
    };
    let n = last
        .and_then(|l| l["n_dofs"].as_u64())
        .map_or("–".into(), |n| format!("~{n}"));
    let m = last.map_or([f64::NAN; 2], |l| {
        [f(&l["monitor"][0]), f(&l["monitor"][1])]
    });
    (t, s.steps.len(), n, m)
}

/// The last accepted step of a failed run: rejected step sizes, Newton iterations and the
/// rate of change `|ΔU|/k`.
fn last_step(s: &Stored) -> String {
    match s.steps.last() {
        Some(l) => format!(
            "{} rejected step sizes, {} Newton iterations, rate of change {:.1e}",
            l["rejected"].as_u64().unwrap_or(0),
            l["newton_iterations"].as_u64().unwrap_or(0),
            f(&l["rate"])
        ),
        None => "none".into(),
    }
}

/// The page: fixed prose and tables from the stored runs in `dir`.
fn report(dir: &Path) -> Result<String, String> {
    let find = |name: &str| load(&dir.join(name));
    let pick = |runs: &[Stored], g: f64| -> Option<usize> {
        runs.iter().position(|r| (r.gravity - g).abs() < 1e-12)
    };
    let q2 = find("q2_l4")?;
    let q2_ramp10 = find("q2_l4_g4_ramp10_failed")?;
    let q2_g4 = find("q2_l4_g4_ramp10")?;
    let q2_g8 = find("q2_l4_g8_ramp10")?;
    let q2_l5 = find("q2_l5_g2_ramp10_failed")?;
    let cli = find("cli_g2")?;
    let l3 = find("l3_ramp1")?;
    let g8 = find("g8_l3_ramp10")?;
    let l4 = find("l4_g2_ramp5_failed")?;
    let nu = find("g2_l3_nu1e-5")?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# csm-1 (issue 6): status and measurements\n\n\
         Generated by `cargo run --release --example csm1 -- --report-only` from the stored runs \
         in `{}/*/` (`csm1.json` of the example, `record.json` of `eulerfsi csm1`, the step logs \
         `*_steps.jsonl`): every number in the tables comes from those files, the text between \
         them is fixed. Rows marked \"no record\" were measured in an earlier session whose \
         files were not kept.\n\n\
         Goal-oriented adaptivity for the tip value (`eulerfsi csm1 --adaptive dwr`, Q1): \
         [csm1_dwr.md](csm1_dwr.md).\n",
        dir.display()
    );
    let _ = writeln!(s, "{INTRO_OFFSETS}\n");
    for (g, families) in &OFFSET_FAMILIES {
        offset_tables(&mut s, dir, *g, families);
    }
    let _ = writeln!(s, "{OFFSET_FINDINGS}\n");
    let _ = writeln!(s, "{OFFSET_LEVEL7}\n");
    let _ = writeln!(s, "{ALPHA_TABLE_HEAD}");
    alpha_rows(&mut s, dir, &FREE_SLIP_TIGHT_RUNS, None)?;
    let _ = writeln!(s, "\n{FREE_SLIP_TIGHT_FINDINGS}\n");
    let _ = writeln!(
        s,
        "## The extension weight α_u = 1e-2 and nested levels (current)\n\n{INTRO_ALPHA}\n"
    );
    let _ = writeln!(s, "{ALPHA_TABLE_HEAD}");
    alpha_rows(&mut s, dir, &SMALL_ALPHA_RUNS, None)?;
    let _ = writeln!(s, "\n{ALPHA_FINDINGS}\n");
    let _ = writeln!(s, "{FREE_SLIP}\n");
    let _ = writeln!(s, "{ALPHA_TABLE_HEAD}");
    alpha_rows(&mut s, dir, &FREE_SLIP_RUNS, None)?;
    let _ = writeln!(s, "\n{FREE_SLIP_FINDINGS}\n");
    let _ = writeln!(
        s,
        "| g | level | α_u | strain guard | h_min | unknowns | u_x(A) [1e-3] | u_y(A) [1e-3] | ref u_x / u_y | err u_x | err u_y | steps (rejected) | stationary | max abs v [m/s] | lowest solid y | time [s] | folder |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    alpha_rows(&mut s, dir, &SENSITIVITY_RUNS, Some((2.0, 4)))?;
    let _ = writeln!(s, "\n{ALPHA_MECHANISM}\n");
    // Session 8's runs: Q2 with csm-1's J guard (`csm::SOLID_DET_MIN`), α_u = 1.
    let _ = writeln!(
        s,
        "## Q2 on patches with the solid J guard, α_u = 1 (previous)\n\n{INTRO_GUARD}\n"
    );
    let _ = writeln!(
        s,
        "| g | level | k_max / T_ramp [s] | h_min | unknowns | u_x(A) [1e-3] | u_y(A) [1e-3] | ref u_x / u_y | err u_x | err u_y | steps (rejected) | stationary | tip osc. u_x / u_y [1e-3] | time [s] | folder |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    for (name, k_max, ramp) in GUARD_RUNS {
        let Ok(runs) = find(name) else {
            let _ = writeln!(
                s,
                "| | | {k_max} / {ramp} | | | | | | | | | | | | `{name}/`: not stored |"
            );
            continue;
        };
        for run in &runs {
            let ((rx, ry), refs) = reference_cell(run.gravity);
            let rejected = run.rejected();
            let _ = match &run.result {
                Some(r) => writeln!(
                    s,
                    "| {} | {} | {k_max} / {ramp} | {} | {} ({rejected}) | {} | {:.3} / {:.3} | {:.0} | `{name}/` |",
                    run.gravity,
                    run.level,
                    result_cells(run.gravity, r),
                    run.steps.len(),
                    stationary_cell(r),
                    1e3 * f(&r["tip_oscillation"][0]),
                    1e3 * f(&r["tip_oscillation"][1]),
                    f(&r["t_total"]),
                ),
                None if run.interrupted => {
                    let (t, n, dofs, m) = stopped_at(run);
                    let done: f64 = run.steps.iter().map(|st| f(&st["seconds"])).sum();
                    let tail = run.steps.len().saturating_sub(6);
                    let osc = |c: usize| {
                        let v = run.steps[tail..].iter().map(|st| f(&st["monitor"][c]));
                        let (lo, hi) = v.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), x| {
                            (lo.min(x), hi.max(x))
                        });
                        1e3 * (hi - lo)
                    };
                    writeln!(
                        s,
                        "| {} | {} | {k_max} / {ramp} | – | {dofs} | ({:.3}) | ({:.3}) | {refs} | ({:.2} %) | ({:.2} %) | {n} ({rejected}) | **stopped by hand** at t = {t} (not stationary) | {:.3} / {:.3} | > {done:.0} | `{name}/` |",
                        run.gravity,
                        run.level,
                        1e3 * m[0],
                        1e3 * m[1],
                        dev(m[0], rx).abs(),
                        dev(m[1], ry).abs(),
                        osc(0),
                        osc(1),
                    )
                }
                None => {
                    let (t, n, dofs, m) = stopped_at(run);
                    let done: f64 = run.steps.iter().map(|st| f(&st["seconds"])).sum();
                    writeln!(
                        s,
                        "| {} | {} | {k_max} / {ramp} | – | {dofs} | ({:.3}) | ({:.3}) | {refs} | | | {n} ({rejected}) | **failed** at t = {t} (step {}) | | > {done:.0} | `{name}/` |",
                        run.gravity,
                        run.level,
                        1e3 * m[0],
                        1e3 * m[1],
                        n + 1
                    )
                }
            };
        }
    }
    let _ = writeln!(s, "\n{GUARD_FINDINGS}\n\n{ARM}\n");
    let _ = writeln!(
        s,
        "## Q2 on patches, kernel guard J ∈ [0.2, 5] (previous session; `{}/q2_l4/`)\n\n{INTRO_Q2}\n",
        dir.display()
    );
    let _ = writeln!(
        s,
        "| g | element | level | h_min | unknowns | u_x(A) [1e-3] | u_y(A) [1e-3] | ref u_x / u_y | err u_x | err u_y | steps | stationary | time [s] |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let q2_row = |s: &mut String, run: &Stored, element: &str, note: &str| {
        let (_, refs) = reference_cell(run.gravity);
        let _ = match &run.result {
            Some(r) => writeln!(
                s,
                "| {} | {element} | {} | {} | {} | {} | {:.0}{note} |",
                run.gravity,
                run.level,
                result_cells(run.gravity, r),
                run.steps.len(),
                if r["stationary"].as_bool() == Some(true) {
                    "yes"
                } else {
                    "no"
                },
                f(&r["t_total"]),
            ),
            None => {
                let (t, n, dofs, m) = stopped_at(run);
                writeln!(
                    s,
                    "| {} | {element} | {} | – | {dofs} | ({:.3}) | ({:.3}) | {refs} | | | {n} | failed at t = {t} (step {}){note} | – |",
                    run.gravity,
                    run.level,
                    1e3 * m[0],
                    1e3 * m[1],
                    n + 1
                )
            }
        };
    };
    let get = |runs: &[Stored], g: f64, name: &str| -> Result<usize, String> {
        pick(runs, g).ok_or(format!("{name}: no run with g = {g}"))
    };
    q2_row(&mut s, &q2[get(&q2, 2.0, "q2_l4")?], "Q2", "");
    q2_row(&mut s, &cli[get(&cli, 2.0, "cli_g2")?], "Q2", " (CLI)");
    q2_row(&mut s, &l3[get(&l3, 2.0, "l3_ramp1")?], "Q1", "");
    q2_row(&mut s, &q2[get(&q2, 4.0, "q2_l4")?], "Q2", "");
    q2_row(
        &mut s,
        &q2_ramp10[get(&q2_ramp10, 4.0, "q2_l4_g4_ramp10_failed")?],
        "Q2",
        ", T_ramp = 10 s",
    );
    q2_row(
        &mut s,
        &q2_g4[get(&q2_g4, 4.0, "q2_l4_g4_ramp10")?],
        "Q2",
        ", T_ramp = 10 s, steps of > 15 Newton iterations rejected",
    );
    q2_row(
        &mut s,
        &q2_g8[get(&q2_g8, 8.0, "q2_l4_g8_ramp10")?],
        "Q2",
        ", T_ramp = 10 s",
    );
    q2_row(
        &mut s,
        &q2_l5[get(&q2_l5, 2.0, "q2_l5_g2_ramp10_failed")?],
        "Q2",
        ", T_ramp = 10 s, max-move 0.5, lagged LU",
    );
    let _ = writeln!(
        s,
        "{} (no record) |\n",
        Q2_NOT_RECORDED.trim_end_matches(" |")
    );
    let _ = writeln!(
        s,
        "Errors as |(|u| − |ref|)/|ref||; for failed runs the unknowns and u(A) (in parentheses) of \
         the last accepted step. Sources: `q2_l4/`, `cli_g2/`, `l3_ramp1/`, `q2_l4_g4_ramp10_failed/`, `q2_l4_g4_ramp10/`, `q2_l4_g8_ramp10/`, `q2_l5_g2_ramp10_failed/` (`cargo run --release --example csm1 -- --gravity 2 --levels 5 --element q2 --ramp 10 --max-move 0.5 --lagged-lu`, 17 min: the step at t = 4.38 s starts from ‖R‖ = 1.3e3 in the v_y / u_y rows at the tip and fails at every step size down to k_min).\n"
    );
    if let Some(r) = cli.first().and_then(|c| c.result.as_ref()) {
        let _ = writeln!(
            s,
            "* Through the CLI (`cargo run --release -- --output {}/cli_g2 csm1 --gravity 2\n  \
             --element q2 --level 4 --ramp-time 5`, {:.0} s with three other runs on the cores): {} \
             steps and u(A) = ({:.3}, {:.3})e-3; pictures with the deformed bar outline:\n  \
             `{}/cli_g2/csm1_g2_bar.png`, `csm1_g2_tip.png`.",
            dir.display(),
            f(&r["t_total"]),
            cli[0].steps.len(),
            1e3 * f(&r["ux_a"]),
            1e3 * f(&r["uy_a"]),
            dir.display()
        );
    }
    let _ = writeln!(s, "{Q2_FINDINGS}\n\n## Q1 (previous session)\n\n{METHOD}\n## Measured (Table 6.1 analogue; u in 1e-3)\n");
    let _ = writeln!(
        s,
        "| g | level | T_ramp [s] | h_min | unknowns | u_x(A) [1e-3] | u_y(A) [1e-3] | (abs u_x − abs ref)/abs ref | same, u_y | steps | stationary | tip osc. u_x / u_y | max abs v (all / solid) | max abs p fluid | lowest solid node y | time [s] |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
    );
    let q1_row = |s: &mut String, run: &Stored, ramp: f64, note: &str| {
        let (rx, ry) =
            eulerfsi::problems::csm::reference(run.gravity).unwrap_or((f64::NAN, f64::NAN));
        let _ = match &run.result {
            Some(r) => writeln!(
                s,
                "| {} | {} | {ramp} | {:.4} | {} | {:.3} | {:.3} | {:+.1} % | {:+.1} % | {} | {} | {:.3} / {:.3} | {:.1e} / {:.1e} | {:.1} | {:.4} | {:.0}{note} |",
                run.gravity,
                run.level,
                f(&r["h_min"]),
                r["n_dofs"],
                1e3 * f(&r["ux_a"]),
                1e3 * f(&r["uy_a"]),
                dev(f(&r["ux_a"]), rx),
                dev(f(&r["uy_a"]), ry),
                run.steps.len(),
                r["stationary"].as_bool() == Some(true),
                1e3 * f(&r["tip_oscillation"][0]),
                1e3 * f(&r["tip_oscillation"][1]),
                f(&r["max_velocity"]),
                f(&r["max_solid_velocity"]),
                f(&r["max_fluid_pressure"]),
                f(&r["lowest_solid_y"]),
                f(&r["t_total"]),
            ),
            None => {
                let (t, n, dofs, m) = stopped_at(run);
                writeln!(
                    s,
                    "| {} | {} | {ramp} | – | {dofs} | ({:.3}) | ({:.3}) | | | {n} | failed at t = {t} (step {}) | | | | | –{note}; last accepted step: {} |",
                    run.gravity,
                    run.level,
                    1e3 * m[0],
                    1e3 * m[1],
                    n + 1,
                    last_step(run)
                )
            }
        };
    };
    for g in [2.0, 4.0, 8.0] {
        q1_row(&mut s, &l3[get(&l3, g, "l3_ramp1")?], 1.0, "");
    }
    q1_row(&mut s, &g8[get(&g8, 8.0, "g8_l3_ramp10")?], 10.0, "");
    q1_row(
        &mut s,
        &l4[get(&l4, 2.0, "l4_g2_ramp5_failed")?],
        5.0,
        " (max-move 0.5)",
    );
    q1_row(
        &mut s,
        &nu[get(&nu, 2.0, "g2_l3_nu1e-5")?],
        1.0,
        " (ν_f = 1e-5)",
    );
    let _ = writeln!(
        s,
        "{} (no record) |\n",
        Q1_NOT_RECORDED.trim_end_matches(" |")
    );
    let _ = writeln!(
        s,
        "Failed runs: u(A) in parentheses and the unknowns of the last accepted step; the \
         failure messages with the residual histories are in the `error` field of each folder's \
         `csm1.json`. Sources: `l3_ramp1/`, `g8_l3_ramp10/`, `l4_g2_ramp5_failed/`, `g2_l3_nu1e-5/`.\n"
    );
    let _ = writeln!(s, "{Q1_NOTES}\n{REACHED}");
    Ok(s)
}

/// The table cells `h_min | unknowns | u_x(A) | u_y(A) | references | err u_x | err u_y` of a
/// finished run's result `r` (tip values in 1e-3, errors in %).
fn result_cells(gravity: f64, r: &Value) -> String {
    let ((rx, ry), refs) = reference_cell(gravity);
    format!(
        "{:.4} | {} | {:.3} | {:.3} | {refs} | {:.2} % | {:.2} %",
        f(&r["h_min"]),
        r["n_dofs"],
        1e3 * f(&r["ux_a"]),
        1e3 * f(&r["uy_a"]),
        dev(f(&r["ux_a"]), rx).abs(),
        dev(f(&r["uy_a"]), ry).abs(),
    )
}

/// The reference tip values for `gravity` (NaN if there are none) and their table cell
/// (`u_x / u_y` in 1e-3).
fn reference_cell(gravity: f64) -> ((f64, f64), String) {
    let (rx, ry) = eulerfsi::problems::csm::reference(gravity).unwrap_or((f64::NAN, f64::NAN));
    ((rx, ry), format!("{:.3} / {:.2}", 1e3 * rx, 1e3 * ry))
}
