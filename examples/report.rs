//! # The results tables of the README and the index of `docs/`, from the stored records
//!
//! Solves nothing. Reads the records under `docs/results/` (the same files the benchmark
//! pages are generated from) and prints the README's results section — one Markdown table per
//! benchmark (dfg, csm1, fsi1, ball) with the reference values beside the computed ones — to
//! stdout. `--index` also writes `docs/README.md`, the list of benchmark pages with the command
//! that regenerates each from its records.
//!
//! ```text
//! cargo run --release --example report                 # README tables on stdout
//! cargo run --release --example report -- --index      # and docs/README.md
//! ```
//!
//! The pages themselves: `examples/dfg_2d1 --report-only`, `examples/csm1 --report-only`,
//! `examples/fsi1 --report-only`, `examples/falling_ball --report-only`.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use eulerfsi::output::record::{read_series, RunRecord, SERIES_FILE};
use eulerfsi::problems::ball::{self, BallParams, BallResult, StepRow};
use eulerfsi::problems::poisson::fitted_rate;
use eulerfsi::problems::{csm, dfg, fsi1};
use serde_json::Value;

type Res<T> = Result<T, String>;

fn main() {
    let mut root = PathBuf::from("docs/results");
    let mut index = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--index" => index = true,
            "--results" => match args.next() {
                Some(v) => root = PathBuf::from(v),
                None => fail("--results needs a folder", 2),
            },
            other => fail(
                &format!("unknown option `{other}` (known: --index, --results DIR)"),
                2,
            ),
        }
    }
    let mut out = String::new();
    for (name, section) in [
        ("dfg", dfg_table(&root)),
        ("csm1", csm1_table(&root)),
        ("fsi1", fsi1_table(&root)),
        ("ball", ball_table(&root)),
    ] {
        match section {
            Ok(s) => out.push_str(&s),
            Err(e) => fail(&format!("{name}: {e}"), 1),
        }
    }
    print!("{out}");
    if index {
        let path = root.parent().unwrap_or(Path::new(".")).join("README.md");
        if let Err(e) = std::fs::write(&path, index_page()) {
            fail(&format!("cannot write {}: {e}", path.display()), 1);
        }
        eprintln!("wrote {}", path.display());
    }
}

fn fail(message: &str, code: i32) -> ! {
    eprintln!("error: {message}");
    std::process::exit(code)
}

fn record(path: &Path) -> Res<RunRecord> {
    RunRecord::read(path).map_err(|e| e.to_string())
}

fn json(path: &Path) -> Res<Value> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))
}

fn val(c: &eulerfsi::output::record::CycleRecord, k: &str) -> f64 {
    c.values.get(k).copied().unwrap_or(f64::NAN)
}

/// Relative error.
fn rel(v: f64, r: f64) -> f64 {
    ((v - r) / r).abs()
}

/// Signed deviation in %.
fn pct(v: f64, r: f64) -> String {
    format!("{:+.1} %", 100.0 * (v - r) / r.abs())
}

/// `1234567` as `1,234,567`.
fn thousands(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(',');
        }
        out.push(c);
    }
    out
}

fn dfg_table(root: &Path) -> Res<String> {
    use dfg::reference::{DP, DRAG, LIFT};
    let dir = root.join("dfg_2d1");
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### DFG 2D-1 (Re = 20), references c_D = {DRAG}, c_L = {LIFT}, Δp = {DP}\n\n\
         | discretization | unknowns | c_D (residual) | rel. error | c_D (boundary) | rel. error | c_L | rel. error | Δp | abs. error |\n\
         |---|---|---|---|---|---|---|---|---|---|"
    );
    let q1 = record(&dir.join("q1_uniform/record.json"))?;
    let rows: Vec<(&str, RunRecord, usize)> = vec![
        ("Q1 uniform", q1.clone(), 2),
        (
            "Q2 uniform",
            record(&dir.join("q2_uniform/record.json"))?,
            1,
        ),
        (
            "Q2 graded towards the cylinder",
            record(&dir.join("q2_graded/record.json"))?,
            1,
        ),
    ];
    for (label, rec, last) in &rows {
        let n = rec.cycles.len();
        for c in &rec.cycles[n.saturating_sub(*last)..] {
            let _ = writeln!(
                s,
                "| {label} | {} | {:.8} | {:.1e} | {:.8} | {:.1e} | {:.8} | {:.1e} | {:.8} | {:.1e} |",
                thousands(c.n_dofs),
                val(c, "drag"),
                rel(val(c, "drag"), DRAG),
                val(c, "drag_boundary"),
                rel(val(c, "drag_boundary"), DRAG),
                val(c, "lift"),
                rel(val(c, "lift"), LIFT),
                val(c, "dp"),
                (val(c, "dp") - DP).abs(),
            );
        }
    }
    let _ = writeln!(
        s,
        "| reference | | {DRAG:.8} | | {DRAG:.8} | | {LIFT:.8} | | {DP:.8} | |"
    );
    let n = q1.cycles.len();
    if n >= 3 {
        let fit = |k: &str| {
            let pts: Vec<(f64, f64)> = (n - 3..n)
                .map(|i| (0.5f64.powi(i as i32), (val(&q1.cycles[i], k) - DRAG).abs()))
                .collect();
            fitted_rate(&pts)
        };
        let _ = writeln!(
            s,
            "\nFitted orders in h (Q1, last three uniform meshes): residual drag **{:.2}**, \
             boundary drag **{:.2}**. Records: `docs/results/dfg_2d1/*/record.json`; full \
             tables [`docs/results/dfg_2d1.md`](docs/results/dfg_2d1.md).\n",
            fit("drag"),
            fit("drag_boundary")
        );
    }
    Ok(s)
}

/// One csm-1 level of a run of the example: the entry of `csm1.json` with gravity `g`, level
/// `level` (and harmonic-extension weight `alpha_u` if given; a nested run with a continuation
/// in α_u stores one entry per weight), and its step log (required).
struct CsmLevel {
    result: Option<Value>,
    steps: Vec<Value>,
}

fn csm1_level(dir: &Path, g: f64, level: u64, alpha_u: Option<f64>) -> Res<CsmLevel> {
    let rows = json(&dir.join("csm1.json"))?;
    let close = |v: &Value, x: f64| v.as_f64().is_some_and(|y| (y - x).abs() <= 1e-12 * x.abs());
    let row = rows.as_array().and_then(|r| {
        r.iter().rev().find(|r| {
            close(&r["gravity"], g)
                && r["level"].as_u64() == Some(level)
                && alpha_u.is_none_or(|a| close(&r["alpha_u"], a))
        })
    });
    let log = dir.join(format!("csm1_g{g}_l{level}_steps.jsonl"));
    let steps = std::fs::read_to_string(&log)
        .map_err(|e| format!("{}: {e}", log.display()))?
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .collect();
    // A level stopped by hand has its step log but no entry.
    Ok(CsmLevel {
        result: row
            .filter(|r| r["result"].is_object())
            .map(|r| r["result"].clone()),
        steps,
    })
}

/// `u(A)` of a step-log line.
fn csm1_monitor(step: &Value) -> Option<(f64, f64)> {
    Some((step["monitor"][0].as_f64()?, step["monitor"][1].as_f64()?))
}

/// The README's Table 6.1 analogue: the nested Q2 families of g = 2 and 4 (α_u ∝ h), the
/// g = 8 states with the no-slip and the free-slip bottom. Per row the record's stationary flag
/// and how far the last accepted step still moved `u(A)`; a run stopped before its stationary
/// test is shown with the mean of its last 20 steps in parentheses.
fn csm1_table(root: &Path) -> Res<String> {
    let dir = root.join("csm1");
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### csm-1 (seed Table 6.1): the bar under gravity, fluid at rest\n\n\
         | g | bottom | level | h_min | unknowns | u_x(A) [1e-3 m] | u_y(A) [1e-3 m] | error u_x / u_y | stationary | last step's change of u_x / u_y [1e-3 m] | path, record |\n\
         |---|---|---|---|---|---|---|---|---|---|---|"
    );
    let auh = "α_u ∝ h, nested 3 → … → 7";
    let mut rows: Vec<(f64, &str, u64, &str, Option<f64>, &str)> = Vec::new();
    for (g, folder) in [(2.0, "s10_g2_nested_auh"), (4.0, "s10_g4_nested_auh")] {
        rows.extend((3..=7).map(|level| (g, "no-slip", level, folder, None, auh)));
    }
    let (nested6, nested7) = ("α_u = 1, nested 4 → 5 → 6", "α_u = 1, nested 4 → … → 7");
    let (tight6, tight7) = (
        "α_u = 1, `--monitor-tol 1e-4`, nested 4 → 5 → 6",
        "α_u = 1, `--monitor-tol 1e-4`, nested 4 → … → 7",
    );
    let tight = "s14_g8_fs_mtol1e-4_nested_l7";
    rows.extend([
        (
            8.0,
            "no-slip",
            4,
            "s9_g8_cont",
            Some(1e-2),
            "α_u 0.1, then 1e-2",
        ),
        (
            8.0,
            "no-slip",
            5,
            "s8_g8_l5_300",
            None,
            "α_u = 1, from rest",
        ),
        (8.0, "no-slip", 6, "s9_g8_au1_nested", None, nested6),
        (8.0, "no-slip", 7, "s12_g8_au1_nested_l7", None, nested7),
        (8.0, "free slip", 6, "s9_g8_fs_nested", None, nested6),
        (8.0, "free slip", 7, "s12_g8_fs_nested_l7", None, nested7),
        (8.0, "free slip", 6, tight, None, tight6),
        (8.0, "free slip", 7, tight, None, tight7),
    ]);
    for (g, bottom, level, folder, alpha_u, path) in rows {
        let (rx, ry) = csm::reference(g).ok_or(format!("no reference for g = {g}"))?;
        let run = csm1_level(&dir.join(folder), g, level, alpha_u)?;
        let mut latest = run.steps.iter().rev().map(csm1_monitor);
        let change = match (latest.next().flatten(), latest.next().flatten()) {
            (Some(a), Some(b)) => format!("{:+.4} / {:+.4}", 1e3 * (a.0 - b.0), 1e3 * (a.1 - b.1)),
            _ => "–".to_string(),
        };
        let record = format!("{path}; `csm1/{folder}`");
        let _ = match &run.result {
            Some(r) => {
                let f = |k: &str| r[k].as_f64().unwrap_or(f64::NAN);
                let (ux, uy) = (f("ux_a"), f("uy_a"));
                let stationary = if r["stationary"].as_bool() == Some(true) {
                    "yes"
                } else {
                    "no"
                };
                writeln!(
                    s,
                    "| {g} | {bottom} | {level} | {:.4} | {} | {:.3} | {:.3} | {:.2} % / {:.2} % | {stationary} | {change} | {record} |",
                    f("h_min"),
                    thousands(r["n_dofs"].as_u64().unwrap_or(0) as usize),
                    1e3 * ux,
                    1e3 * uy,
                    100.0 * rel(ux, rx),
                    100.0 * rel(uy, ry)
                )
            }
            None => {
                // Stopped before its test: the mean of the last 20 steps.
                let last: Vec<(f64, f64)> = run
                    .steps
                    .iter()
                    .rev()
                    .take(20)
                    .filter_map(csm1_monitor)
                    .collect();
                if last.is_empty() {
                    return Err(format!("csm1/{folder}: level {level} has no steps"));
                }
                let n = last.len() as f64;
                let ux = last.iter().map(|m| m.0).sum::<f64>() / n;
                let uy = last.iter().map(|m| m.1).sum::<f64>() / n;
                let dofs = run
                    .steps
                    .last()
                    .and_then(|st| st["n_dofs"].as_u64())
                    .unwrap_or(0);
                writeln!(
                    s,
                    "| {g} | {bottom} | {level} | – | ≈ {} | ({:.3}) | ({:.3}) | ({:.2} % / {:.2} %) | no: stopped after {} steps, means of the last {} | {change} | {record} |",
                    thousands(dofs as usize),
                    1e3 * ux,
                    1e3 * uy,
                    100.0 * rel(ux, rx),
                    100.0 * rel(uy, ry),
                    run.steps.len(),
                    last.len()
                )
            }
        };
    }
    let refs: Vec<String> = [2.0, 4.0, 8.0]
        .iter()
        .filter_map(|&g| {
            let (x, y) = csm::reference(g)?;
            Some(format!("g = {g}: {:.3} / {:.2}", 1e3 * x, 1e3 * y))
        })
        .collect();
    let _ = writeln!(
        s,
        "\nReferences u_x / u_y [1e-3 m]: {} (g = 2, 4: Wick, ALE; g = 8: the seed). \
         Q2 on patches, J guard [0.8, 1.25]. Records: `docs/results/csm1/<folder>/{{csm1.json, \
         csm1_g<G>_l<L>_steps.jsonl}}`; every run in [`docs/results/csm1.md`](docs/results/csm1.md). \
         (This table: `cargo run --release --example report`.)\n",
        refs.join(", ")
    );
    Ok(s)
}

/// The README's fsi-1 table: locally modified patches on the 21-column mesh (the uniform,
/// capped and uncapped DWR, Dörfler, graded and band sequences), the seed's two finest uniform
/// meshes and the reference.
fn fsi1_table(root: &Path) -> Res<String> {
    use fsi1::reference::{DRAG, LIFT, SEED_TABLE, UY_A};
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### fsi-1 (seed Table 6.2, Fig. 6.3): stationary FSI, reference drag {DRAG:.4}, lift {LIFT} N/m\n\n\
         | mesh (Q1, locally modified patches) | unknowns | drag residual | drag boundary | lift residual | u_y(A) [m] |\n\
         |---|---|---|---|---|---|"
    );
    let uniform = record(&root.join("fsi1_modified/uniform/record.json"))?;
    let capped = record(&root.join("fsi1_modified/dwr/record.json"))?;
    let doerfler = record(&root.join("fsi1_dwr_doerfler/dwr/record.json"))?;
    let graded = record(&root.join("fsi1_graded/graded/record.json"))?;
    let uncapped = record(&root.join("fsi1_dwr_uncapped/dwr/record.json"))?;
    let band = record(&root.join("fsi1_modified/band/record.json"))?;
    let mut rows: Vec<(String, &eulerfsi::output::record::CycleRecord)> = Vec::new();
    let first = first_refinements(&uniform).unwrap_or(2) as usize;
    for (i, c) in uniform.cycles.iter().enumerate() {
        rows.push((format!("uniform, {} refinements", first + i), c));
    }
    for (rec, label, cycles) in [
        (
            &capped,
            "DWR + interface, cells at most level 5",
            &[2, 3, 4][..],
        ),
        (
            &doerfler,
            "DWR (Dörfler θ = 0.5) + interface, at most level 5",
            &[9, 12][..],
        ),
        (
            &graded,
            "graded (first interface mesh refined uniformly)",
            &[2, 3][..],
        ),
        (&uncapped, "DWR + interface, no level cap", &[3, 4][..]),
    ] {
        for &i in cycles {
            let c = rec.cycles.get(i).ok_or(format!("{label}: no cycle {i}"))?;
            rows.push((format!("{label}, cycle {i}"), c));
        }
    }
    if let Some(c) = band.cycles.last() {
        rows.push((
            "band of 3 cells at level 5, bulk 3 refinements".to_string(),
            c,
        ));
    }
    let pct2 = |v: f64, r: f64| {
        let e = 100.0 * (v - r) / r.abs();
        if e.abs() < 0.1 {
            format!("{e:+.3} %")
        } else {
            format!("{e:+.2} %")
        }
    };
    for (label, c) in rows {
        let _ = writeln!(
            s,
            "| {label} | {} | {:.4} ({}) | {:.4} ({}) | {:.4} ({}) | {:.3e} ({}) |",
            thousands(c.n_dofs),
            val(c, "drag"),
            pct2(val(c, "drag"), DRAG),
            val(c, "drag_boundary"),
            pct(val(c, "drag_boundary"), DRAG),
            val(c, "lift"),
            pct2(val(c, "lift"), LIFT),
            val(c, "uy_a"),
            pct(val(c, "uy_a"), UY_A),
        );
    }
    for &(_, n, bnd, res) in &SEED_TABLE[SEED_TABLE.len() - 2..] {
        let _ = writeln!(
            s,
            "| seed, uniform Q1 | {} | {res:.4} ({}) | {bnd:.4} ({}) | | |",
            thousands(n),
            pct2(res, DRAG),
            pct(bnd, DRAG)
        );
    }
    let _ = writeln!(
        s,
        "| reference | | {DRAG:.4} | {DRAG:.4} | {LIFT} | {UY_A:.3e} |\n\n\
         Coarse mesh with 21 columns downstream of the cylinder: no mesh line on the bar's edges \
         or its tip. Records: `docs/results/{{fsi1_modified/{{uniform,dwr,band}},\
         fsi1_dwr_doerfler/dwr,fsi1_graded/graded,fsi1_dwr_uncapped/dwr}}/record.json`. \
         (This table: `cargo run --release --example report`.)\n"
    );
    Ok(s)
}

/// First uniform refinements of a study: `refinements` (CLI record) or
/// `study.first_refinements` (example record).
fn first_refinements(rec: &RunRecord) -> Option<u64> {
    let p = &rec.parameters;
    p.get("refinements")
        .and_then(Value::as_u64)
        .or_else(|| p.get("study")?.get("first_refinements")?.as_u64())
}

/// The seed's table index of a run (h = 2^-5, 2^-6, 2^-7; k = 0.01, 0.005, 0.0025).
fn seed_index(p: &BallParams) -> Option<(usize, usize)> {
    let i = (p.refinements as usize).checked_sub(5).filter(|&i| i < 3)?;
    let j = [0.01, 0.005, 0.0025]
        .iter()
        .position(|&k| (k - p.dt).abs() < 1e-12)?;
    Some((i, j))
}

/// The runs of the README's falling-ball tables: the default placement (node value) on the
/// uniform meshes, neo-Hookean control and St. Venant–Kirchhoff benchmark, k = 0.01 over
/// h = 2^-3 … 2^-6, and the smaller k on h = 2^-5, 2^-6 (sessions 22, 23; missing folders are
/// skipped, so a run not yet stored leaves its row out).
const BALL_RUNS: [&str; 16] = [
    "nv_s22h3_k0.01",
    "nv_s22h4_k0.01",
    "nv_s22h5_k0.01",
    "nv_s22h6_k0.01",
    "nv_s23h5_k0.005",
    "nv_s23h5_k0.0025",
    "nv_s23h6_k0.005",
    "nv_s24h7_k0.01",
    "svknv_s23h3_k0.01",
    "svknv_s22h4_k0.01",
    "svknv_s22h5_k0.01",
    "svknv_s23h6_k0.01",
    "svknv_s24h7_k0.01",
    "nvrf_s25h5_k0.01",
    "svkrf_s25h5_k0.01",
    "svkrf_s25h6_k0.01",
];

fn ball_table(root: &Path) -> Res<String> {
    use eulerfsi::physics::solid_law::SolidModel;
    let dir = root.join("falling_ball");
    let mut s = String::new();
    let _ = writeln!(
        s,
        "### Falling ball (seed §6.6.3, Tables 6.3, 6.4)\n\n\
         Relative L² error in time of the mass on the solid triangles of the modified patches \
         (rate: against the same law, k and options one h coarser), the largest fall velocity (first \
         minimum of `J_v = ∫_S v_y dx`), the first contact (entry into the last cell layer; \
         seed ≈ {}), the largest `J_v` after the contact (seed at ≈ {}) and how far the \
         ball's bottom lifts off after its smallest gap; all over [0, 2] or the interval \
         reached.\n\n\
         | run | ball | h | k | unknowns | t reached | mass error [0, 2] (rate) | [0, 0.9] (rate) | seed | first contact | fall `J_v` (t) | seed | after contact `J_v` (t) | seed | lift-off |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|",
        ball::T_CONTACT_SEED,
        ball::T_BOUNCE_SEED
    );
    // (law, k, re-frozen values interpolated) → (h level, [0, 2] error if reached, [0, 0.9]
    // error) of the previous row.
    let mut previous: Vec<((SolidModel, u64, bool), (u8, Option<f64>, f64))> = Vec::new();
    for name in BALL_RUNS {
        let run = dir.join(name);
        if !run.join("params.json").exists() {
            continue;
        }
        let params: BallParams = serde_json::from_value(json(&run.join("params.json"))?)
            .map_err(|e| format!("{name}/params.json: {e}"))?;
        let rows: Vec<StepRow> = read_series(&run.join(SERIES_FILE))
            .map_err(|e| e.to_string())?
            .into_iter()
            .filter_map(|v| serde_json::from_value(v).ok())
            .filter(|r: &StepRow| r.t <= 2.0 + 1e-9)
            .collect();
        if rows.len() < 2 {
            return Err(format!("{name}: fewer than two rows in {SERIES_FILE}"));
        }
        let r = BallResult::from_rows(&params, &rows);
        // The mass error on [0, 2] and on the fall [0, 0.9]: the summary of the rows up to there.
        let up_to = |t: f64| {
            let head: Vec<StepRow> = rows.iter().filter(|x| x.t <= t + 1e-9).cloned().collect();
            BallResult::from_rows(&params, &head).mass_error_l2_rel
        };
        let whole = (r.t >= 2.0 - 1e-9).then_some(r.mass_error_l2_rel);
        let fall = (r.t >= 0.9 - 1e-9).then(|| up_to(0.9));
        let law = params.fsi.solid_model;
        let key = (
            law,
            (params.dt * 1e6).round() as u64,
            params.refreeze_transfer,
        );
        let prev = previous
            .iter()
            .find(|(k, (l, _, _))| *k == key && *l + 1 == params.refinements)
            .map(|(_, v)| *v);
        let rate = |now: Option<f64>, before: Option<f64>| match (now, before) {
            (Some(a), Some(b)) => format!(" ({:.2})", (b / a).log2()),
            _ => String::new(),
        };
        let whole_s = whole.map_or(
            format!("{:.2e} on [0, {:.2}]", r.mass_error_l2_rel, r.t),
            |e| format!("{e:.2e}{}", rate(whole, prev.and_then(|p| p.1))),
        );
        let fall_s = fall.map_or(String::new(), |e| {
            format!("{e:.2e}{}", rate(fall, prev.map(|p| p.2)))
        });
        if let Some(f) = fall {
            previous.push((key, (params.refinements, whole, f)));
        }
        let seed = seed_index(&params);
        let seed_of = |table: &[[f64; 3]; 3], fmt: fn(f64) -> String| {
            seed.map_or(String::new(), |(i, j)| fmt(table[i][j]))
        };
        // The largest fall velocity: "–" while the run has not passed it.
        let fall_jv = r
            .contact
            .map_or("–".into(), |c| format!("{:+.4} ({:.2})", c.jv, c.t));
        let bounce = r
            .bounce
            .map_or("–".into(), |b| format!("{:+.3} ({:.2})", b.jv, b.t));
        let (g_min, t_min) = r.min_gap;
        let lift = rows
            .iter()
            .filter(|x| x.t >= t_min)
            .map(|x| x.gap - g_min)
            .fold(0.0, f64::max);
        let _ = writeln!(
            s,
            "| `{name}` | {} | 2^-{} | {} | {} | {:.2} | {whole_s} | {fall_s} | {} | {} | {fall_jv} | {} | {bounce} | {} | {lift:.3} |",
            format!(
                "{}{}",
                match law {
                    SolidModel::NeoHooke => "neo-Hooke",
                    _ => "St. Venant–Kirchhoff",
                },
                if params.refreeze_transfer {
                    ", `--refreeze-transfer`"
                } else {
                    ""
                }
            ),
            params.refinements,
            params.dt,
            thousands(r.n_dofs),
            r.t,
            seed_of(&ball::SEED_MASS_ERROR, |v| format!("{v:.2e}")),
            r.first_contact
                .map_or("–".into(), |t| format!("{t:.4}")),
            seed_of(&ball::SEED_FALL_VELOCITY, |v| format!("{v:+.4}")),
            seed_of(&ball::SEED_BOUNCE_VELOCITY, |v| format!("{v:+.3}")),
        );
    }
    let _ = writeln!(
        s,
        "\nThe seed's values are for its St. Venant–Kirchhoff ball on the same h and k. Records: \
         `docs/results/falling_ball/<run>/{{params.json,series.jsonl}}`; analysis and all runs \
         in [`docs/results/falling_ball.md`](docs/results/falling_ball.md).\n"
    );
    Ok(s)
}

fn index_page() -> String {
    "# Benchmark pages\n\n\
     One page per benchmark, each generated from the JSON records stored beside it (nothing is \
     recomputed; the analysis prose of a page is fixed text in its generator):\n\n\
     | benchmark | page | records | regenerate |\n\
     |---|---|---|---|\n\
     | DFG 2D-1 | [results/dfg_2d1.md](results/dfg_2d1.md) | `results/dfg_2d1/*/record.json` | `cargo run --release --example dfg_2d1 -- --report-only` |\n\
     | csm-1 | [results/csm1.md](results/csm1.md) (the findings in words: [results/csm1_findings.md](results/csm1_findings.md); the tip goal's DWR: [results/csm1_dwr.md](results/csm1_dwr.md)) | `results/csm1/*/{csm1.json,record.json,*_steps.jsonl}` | `cargo run --release --example csm1 -- --report-only` |\n\
     | fsi-1, locally modified patches (the README's) | [results/fsi1_modified.md](results/fsi1_modified.md), [results/fsi1_dwr_doerfler.md](results/fsi1_dwr_doerfler.md), [results/fsi1_dwr_uncapped.md](results/fsi1_dwr_uncapped.md), [results/fsi1_graded.md](results/fsi1_graded.md) (the findings in words: [results/fsi1_findings.md](results/fsi1_findings.md)) | `results/<page>/*/record.json` | `cargo run --release --example fsi1 -- --report-only --out docs/results/<page>` |\n\
     | fsi-1, cut-cell rule | [results/fsi1.md](results/fsi1.md) (analysis of both rules: [results/fsi1_analysis.md](results/fsi1_analysis.md)) | `results/fsi1/*/record.json` | `cargo run --release --example fsi1 -- --report-only` |\n\
     | falling ball | [results/falling_ball.md](results/falling_ball.md) | `results/falling_ball/*/{params.json,series.jsonl,result.json}`, prose in `notes.md` | `cargo run --release --example falling_ball -- --report-only` |\n\n\
     Hand-written, not generated: `fsi1_analysis.md`, `csm1_findings.md`, `fsi1_findings.md` \
     and the falling ball's `notes.md` (which its page includes).\n\n\
     The results tables of the top-level README: `cargo run --release --example report` \
     (this page: `-- --index`). Without `--report-only` each example reruns its study \
     (minutes to hours; see the head of each example).\n\n\
     Other pages: [results/refinement_study.md](results/refinement_study.md) (DWR and gradient \
     refinement on DFG), [results/square_cylinder.md](results/square_cylinder.md) (the residual \
     drag around a fitted square's corners, `--example square_cylinder`), \
     [results/fsi1_offsets.md](results/fsi1_offsets.md) (fsi-1 uniform meshes averaged over the \
     tip's cut position, `--example fsi1_offsets`; graded: \
     [results/fsi1_offsets_graded.md](results/fsi1_offsets_graded.md)), [PERFORMANCE.md](PERFORMANCE.md) (setup, \
     assembly, LU).\n"
        .to_string()
}
