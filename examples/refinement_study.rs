//! # Refinement study: DFG 2D-1 drag with uniform, DWR and baseline adaptive refinement (Q1)
//!
//! The goal is the residual (Babuška–Miller) drag coefficient of the DFG 2D-1 benchmark
//! (Schäfer & Turek 1996, reference 5.57953523384). Strategies:
//! * `uniform`: every cell refined;
//! * `dwr`: DWR patch indicators of the drag, error-balancing marking;
//! * `dwr_fraction`: DWR indicators, fixed fraction (Dörfler 0.5);
//! * `dwr_pu`: DWR indicators localized by the partition of unity (signed patch sums of the
//!   nodal indicators, plus the consistency and data parts), Dörfler 0.5;
//! * `dwr_pu_abs`: as `dwr_pu` with the absolute values of the nodal, consistency and data
//!   parts (no cancellation inside a patch), Dörfler 0.5;
//! * `dwr_pu_abs_03`: as `dwr_pu_abs` with Dörfler 0.3 (smaller steps);
//! * `dwr_pu_balance`: `dwr_pu` indicators, error-balancing marking;
//! * `dwr_sym`: the mean of the `dwr_pu_abs` indicators and of the absolute partition-of-unity
//!   indicators of the dual residual `-R'(U_h)(I_2h u_h - u_h, z_h)` (symmetric estimator),
//!   Dörfler 0.5;
//! * `dwr_sym_coarsen`: as `dwr_sym`, and patches whose indicator is below 25 % of the mean
//!   patch indicator are coarsened where the patch structure and 2:1 balance allow
//!   ([`eulerfsi::mesh::QuadMesh::adapt`]);
//! * `gradient`: the goal-independent hierarchical gradient indicator of the velocity, fixed
//!   fraction 0.5 (baseline).
//! The DWR estimate is computed in every cycle of every strategy.
//!
//! Run: `cargo run --release --example refinement_study [max_dofs] [strategy ...]`
//! (default 200000, all strategies; `report` alone only rewrites plots and page). Output: `docs/results/refinement_study/<strategy>/record.json`,
//! PNG plots and mesh pictures in `docs/results/refinement_study/`, and
//! `docs/results/refinement_study.md`, generated from the JSON records only.

use eulerfsi::adapt::marking::Marking;
use eulerfsi::adapt::{run_dfg_adaptive, AdaptiveSettings, CycleState, DfgGoal, Indicator};
use eulerfsi::output::plot::{
    write_line_plot, write_mesh_picture, LinePlot, MeshPicture, Series, SeriesStyle,
};
use eulerfsi::output::record::{RecordWriter, RunRecord};
use eulerfsi::problems::dfg::{self, DfgParams};
use eulerfsi::Result;
use std::path::{Path, PathBuf};

/// The configuration of the study.
pub struct Config {
    /// Output directory of the records and pictures.
    pub out_dir: PathBuf,
    /// Largest problem solved.
    pub max_dofs: usize,
    /// Maximum cycles per strategy.
    pub cycles: usize,
    /// Strategies to run (names as in the module docs).
    pub strategies: Vec<String>,
    /// Write mesh pictures.
    pub pictures: bool,
}

/// All strategies, in the order of the page.
const STRATEGIES: [&str; 10] = [
    "uniform",
    "dwr",
    "dwr_fraction",
    "dwr_pu",
    "dwr_pu_abs",
    "dwr_pu_abs_03",
    "dwr_pu_balance",
    "dwr_sym",
    "dwr_sym_coarsen",
    "gradient",
];

fn settings_of(name: &str, cfg: &Config) -> AdaptiveSettings {
    let (indicator, marking) = match name {
        "uniform" => (Indicator::Uniform, Marking::FixedFraction(1.0)),
        "dwr" => (Indicator::Dwr, Marking::ErrorBalancing { order: 2.0 }),
        "dwr_fraction" => (Indicator::Dwr, Marking::FixedFraction(0.5)),
        "dwr_pu" => (Indicator::DwrPu, Marking::FixedFraction(0.5)),
        "dwr_pu_abs" => (Indicator::DwrPuAbs, Marking::FixedFraction(0.5)),
        "dwr_pu_abs_03" => (Indicator::DwrPuAbs, Marking::FixedFraction(0.3)),
        "dwr_pu_balance" => (Indicator::DwrPu, Marking::ErrorBalancing { order: 2.0 }),
        "dwr_sym" | "dwr_sym_coarsen" => (Indicator::DwrSym, Marking::FixedFraction(0.5)),
        "gradient" => (Indicator::Gradient, Marking::FixedFraction(0.5)),
        _ => panic!("unknown strategy {name}"),
    };
    AdaptiveSettings {
        first_refinements: 1,
        cycles: cfg.cycles,
        max_dofs: cfg.max_dofs,
        indicator,
        marking,
        goal: DfgGoal::Drag,
        coarsen_below: (name == "dwr_sym_coarsen").then_some(0.25),
    }
}

fn mesh_pictures(dir: &Path, name: &str, st: &CycleState) -> Result<()> {
    let cells = eulerfsi::output::fields::cell_quads(st.dofs);
    // The indicators that drove the marking (a quarter of the patch value per cell).
    let eta: Vec<f64> = st
        .marking_indicators
        .iter()
        .flat_map(|&v| [(0.25 * v.abs()).max(1e-14).log10(); 4])
        .collect();
    let level: Vec<f64> = st.mesh.cells().iter().map(|c| c.level as f64).collect();
    for (suffix, window, values, what) in [
        ("channel", None, &level, "level"),
        ("zoom", Some(([0.05, 0.0], [0.6, 0.41])), &level, "level"),
        (
            "eta_zoom",
            Some(([0.05, 0.0], [0.6, 0.41])),
            &eta,
            "log10 |m_K| (marking)",
        ),
    ] {
        let pic = MeshPicture {
            points: st.dofs.node_points(),
            cells: &cells,
            cell_colors: None,
            cell_values: Some(values),
            draw_edges: true,
            window,
            title: format!(
                "{name}, cycle {}: {} dofs, colour = {what}",
                st.cycle.cycle, st.cycle.result.n_dofs
            ),
            overlay_polylines: Vec::new(),
        };
        write_mesh_picture(&dir.join(format!("mesh_{name}_{suffix}.png")), &pic, 1600)?;
    }
    Ok(())
}

/// Runs the study and returns the records (one per strategy).
pub fn run(cfg: &Config) -> Result<Vec<(String, RunRecord)>> {
    let params = DfgParams::default();
    let mut out = Vec::new();
    // Step 1: one adaptive run per strategy, records written as the cycles finish.
    for name in &cfg.strategies {
        let settings = settings_of(name, cfg);
        let mut p = serde_json::Map::new();
        p.insert("params".into(), serde_json::to_value(&params).unwrap());
        p.insert("settings".into(), serde_json::to_value(&settings).unwrap());
        let mut writer = RecordWriter::create(cfg.out_dir.join(name), "dfg-2d1-adaptive", p)?;
        let mut pic_err = Ok(());
        let max_dofs = cfg.max_dofs;
        let pictures = cfg.pictures;
        let dir = cfg.out_dir.clone();
        let mut observer = |st: &CycleState| {
            let c = st.cycle;
            eprintln!(
                "{name:>12} {:2} dofs {:7} drag {:.8} err {:+.3e} eta {:+.3e} (data {:+.3e}) eff {:6.3} newton {} t {:.1}s",
                c.cycle, c.result.n_dofs, c.goal_value, c.goal_reference - c.goal_value, c.estimate,
                c.estimate_data, c.effectivity, c.result.newton.iterations(), c.result.t_total
            );
            // Pictures of the last mesh that fits (overwritten each cycle; the final one stays).
            if pictures && name != "uniform" && c.result.n_dofs <= max_dofs {
                if let Err(e) = mesh_pictures(&dir, name, st) {
                    pic_err = Err(e);
                }
            }
        };
        run_dfg_adaptive(&params, &settings, Some(&mut writer), &mut observer)?;
        pic_err?;
        out.push((name.clone(), writer.record().clone()));
    }
    Ok(out)
}

fn values(r: &RunRecord, key: &str) -> Vec<(f64, f64)> {
    r.cycles
        .iter()
        .map(|c| (c.n_dofs as f64, c.values[key]))
        .collect()
}

/// Step 2: plots from the records.
fn plots(records: &[(String, RunRecord)], dir: &Path) -> Result<()> {
    let rel = |r: &RunRecord, key: &str| -> Vec<(f64, f64)> {
        values(r, key)
            .into_iter()
            .map(|(n, e)| (n, e.abs() / dfg::reference::DRAG))
            .collect()
    };
    // All strategies' errors, then error and estimate of a few.
    let errors = records
        .iter()
        .map(|(name, r)| Series {
            label: format!("|error|, {name}"),
            points: rel(r, "goal_error"),
            style: SeriesStyle::LinePoints,
        })
        .collect();
    let mut both = Vec::new();
    for (name, r) in records
        .iter()
        .filter(|(n, _)| ["uniform", "dwr_fraction", "dwr_sym", "gradient"].contains(&n.as_str()))
    {
        both.push(Series {
            label: format!("|error|, {name}"),
            points: rel(r, "goal_error"),
            style: SeriesStyle::LinePoints,
        });
        both.push(Series {
            label: format!("|eta|, {name}"),
            points: rel(r, "estimate"),
            style: SeriesStyle::Dashed,
        });
    }
    for (file, title, series) in [
        (
            "error_vs_dofs.png",
            "DFG 2D-1, Q1: relative drag error against unknowns",
            errors,
        ),
        (
            "estimate_vs_dofs.png",
            "DFG 2D-1, Q1: relative drag error and DWR estimate against unknowns",
            both,
        ),
    ] {
        let plot = LinePlot {
            title: title.into(),
            x_label: "unknowns".into(),
            y_label: "relative error / estimate".into(),
            log_x: true,
            log_y: true,
            series,
            reference_slopes: vec![(-1.0, "O(N^-1) = O(h^2)".into())],
            hlines: vec![(1e-4, "1e-4".into())],
            ..Default::default()
        };
        write_line_plot(&dir.join(file), &plot, (1100, 760))?;
    }
    let series = records
        .iter()
        .map(|(name, r)| Series {
            label: name.clone(),
            points: r
                .cycles
                .iter()
                .map(|c| (c.cycle as f64, c.values["effectivity"].clamp(-3.0, 3.0)))
                .collect(),
            style: SeriesStyle::LinePoints,
        })
        .collect();
    let plot = LinePlot {
        title: "DFG 2D-1, Q1: effectivity eta / (J_ref - J_h) of the drag estimator (clipped to [-3, 3])"
            .into(),
        x_label: "cycle".into(),
        y_label: "effectivity".into(),
        series,
        hlines: vec![(1.0, "1".into()), (0.5, "0.5".into()), (2.0, "2".into())],
        ..Default::default()
    };
    write_line_plot(&dir.join("effectivity.png"), &plot, (1000, 700))
}

/// Unknowns a record needs for relative error `tol`: log-log interpolation between the last
/// cycle above `tol` and the next one, from which on the error stays below `tol` (a sign change
/// of the error passes through zero and must not count). If the last cycle is still above
/// `tol`: `None`, or with `extrapolate` the extrapolation with the slope of the last two cycles.
fn dofs_for(r: &RunRecord, tol: f64, extrapolate: bool) -> Option<f64> {
    let pts: Vec<(f64, f64)> = r
        .cycles
        .iter()
        .map(|c| {
            (
                (c.n_dofs as f64).ln(),
                (c.values["goal_error"].abs() / dfg::reference::DRAG).ln(),
            )
        })
        .collect();
    let k = pts.iter().rposition(|p| p.1 > tol.ln())?;
    let (i, j) = match k + 1 < pts.len() {
        true => (k, k + 1),
        false if extrapolate && k > 0 => (k - 1, k),
        false => return None,
    };
    let ((x0, y0), (x1, y1)) = (pts[i], pts[j]);
    let t = (tol.ln() - y0) / (y1 - y0);
    (y1 < y0).then(|| (x0 + t * (x1 - x0)).exp())
}

/// Step 3: the markdown page from the records.
fn markdown(records: &[(String, RunRecord)], path: &Path) -> Result<()> {
    use std::fmt::Write;
    let mut s = String::new();
    writeln!(s, "# Refinement study: DFG 2D-1 residual drag, Q1 (generated by `examples/refinement_study.rs`)\n").unwrap();
    writeln!(s, "Reference drag coefficient {:.11}. Error = J_ref − J_h (signed, relative), η the DWR estimate, effectivity η/(J_ref − J_h). η contains η_D, the error of the interpolated parabolic inflow data (`estimator::dirichlet_data_estimate`, localized on the inflow patches by a patch-supported direction); its residual part is evaluated on the patch map with the cylinder faces bent onto the parabola through their nodes (`navier_stokes::residual_tested_into`), so it contains the error of the polygonal cylinder. Σ|η_P|/|η| measures how much the signed patch-wise split of η (`estimator::estimate`) cancels, Σ|m_P|/|Σm_P| the same for the indicators m_P that drove the marking (1 for nonnegative indicators).\n", dfg::reference::DRAG).unwrap();
    writeln!(s, "Why the patch-wise split is not used for marking (measured on the meshes of `dwr_fraction`, details in `estimator`): its patch values contain the patch-boundary terms ∫_∂P σ(U_h)n·w, which cancel between neighbours; near the inflow (where the absolute pressure is largest and the dual has its upstream layer) they dominate: on the mesh of cycle 10 (53382 unknowns) the absolute patch values over x < 0.1 sum to 9.6e-3 (relative), those of the partition-of-unity localization of the same residual to 2.5e-5. The earlier data estimate used the direction I_2h G − G, which is O(1) (not O(h²)) inside the inflow patches; its patch values alternated (±2.4e-4 relative on level-7 patches, not reduced by refining them) and summed to 5e-5: this is what `dwr_pu` marked in the earlier version of this page (stagnation at 1.77e-4).\n").unwrap();
    let uniform = records.iter().find(|(n, _)| n == "uniform").map(|(_, r)| r);
    for (name, r) in records {
        writeln!(s, "## {name}\n").unwrap();
        writeln!(s, "| cycle | dofs | cells | drag J_h | rel. error | η/J_ref | η_D/J_ref | Σ\\|η_P\\|/\\|η\\| | Σ\\|m_P\\|/\\|Σm_P\\| | effectivity | Newton | t total (s) | t dual (s) | t estimate (s) |").unwrap();
        writeln!(
            s,
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        )
        .unwrap();
        for c in &r.cycles {
            let v = &c.values;
            writeln!(
                s,
                "| {} | {} | {} | {:.8} | {:+.3e} | {:+.3e} | {:+.3e} | {:.0} | {:.1} | {:.3} | {} | {:.2} | {:.2} | {:.2} |",
                c.cycle,
                c.n_dofs,
                c.n_cells,
                v["goal"],
                v["goal_error"] / dfg::reference::DRAG,
                v["estimate"] / dfg::reference::DRAG,
                v.get("estimate_data").copied().unwrap_or(f64::NAN) / dfg::reference::DRAG,
                v["estimate_abs"] / v["estimate"].abs(),
                v.get("marking_abs").copied().unwrap_or(f64::NAN)
                    / v.get("marking_sum").copied().unwrap_or(f64::NAN).abs(),
                v["effectivity"],
                c.newton_iterations,
                c.times["total"],
                c.times["dual"],
                c.times["estimate"]
            )
            .unwrap();
        }
        writeln!(s).unwrap();
        if let Some(u) = uniform {
            // The first cycle from which on the error stays below the tolerance (a sign change
            // of the error passes through zero and must not count).
            let rel = |c: &eulerfsi::output::record::CycleRecord| {
                c.values["goal_error"].abs() / dfg::reference::DRAG
            };
            let k = r
                .cycles
                .iter()
                .rposition(|c| rel(c) > 1e-4)
                .map_or(0, |i| i + 1);
            let need = dofs_for(u, 1e-4, true);
            match (r.cycles.get(k), need) {
                (Some(c), Some(nu)) => {
                    writeln!(s, "First cycle from which on the relative error stays ≤ 1e-4: cycle {} with {} unknowns; uniform refinement needs ≈ {:.0} (log-log extrapolation of the uniform record, see below): ratio {:.1}.", c.cycle, c.n_dofs, nu, nu / c.n_dofs as f64).unwrap();
                    if let Some(na) = dofs_for(r, 1e-4, false).filter(|_| name != "uniform") {
                        writeln!(s, "The same log-log interpolation of this record (between cycle {} and cycle {}) crosses 1e-4 at ≈ {:.0} unknowns: ratio {:.1}.", c.cycle.saturating_sub(1), c.cycle, na, nu / na).unwrap();
                    }
                    writeln!(s).unwrap();
                }
                _ => {
                    if let Some(c) = r.cycles.last() {
                        writeln!(s, "Relative error 1e-4 not reached for good: last cycle {} with {} unknowns at {:.2e}.\n", c.cycle, c.n_dofs, rel(c)).unwrap();
                    }
                }
            }
        }
    }
    if let Some(u) = uniform {
        let n = u.cycles.len();
        if n >= 3 {
            let e = |i: usize| u.cycles[i].values["goal_error"].abs() / dfg::reference::DRAG;
            let d = |i: usize| u.cycles[i].n_dofs as f64;
            let slope = |i: usize| (e(i - 1) / e(i)).ln() / (d(i) / d(i - 1)).ln();
            writeln!(s, "## The uniform reference\n").unwrap();
            writeln!(s, "The uniform record ends above 1e-4 (the next uniform mesh has more than 1.1 million unknowns), so its unknowns for 1e-4 are extrapolated from its last two cycles in log-log scale. The error reduction per refinement on the last three meshes is {:.2} and {:.2} (slopes {:.3} and {:.3} in the unknowns, approaching the asymptotic 1 of O(h²)); with the last slope the uniform sequence needs ≈ {:.0} unknowns, with the asymptotic slope 1 it would need ≈ {:.0}. The ratios above use the smaller number. The \"first cycle\" ratios compare a cycle of an adaptive sequence with this interpolated uniform number, which is conservative for the adaptive runs (their cycles grow the unknowns by factors 1.3 to 1.7, so the crossing can lie anywhere in such a step); the interpolated ratios compare like with like.\n",
                e(n - 3) / e(n - 2), e(n - 2) / e(n - 1), slope(n - 2), slope(n - 1),
                dofs_for(u, 1e-4, true).unwrap_or(f64::NAN), d(n - 1) * e(n - 1) / 1e-4).unwrap();
        }
    }
    writeln!(s, "## Plots\n\n![error](refinement_study/error_vs_dofs.png)\n\n![estimate](refinement_study/estimate_vs_dofs.png)\n\n![effectivity](refinement_study/effectivity.png)\n").unwrap();
    for (name, _) in records.iter().filter(|(n, _)| n != "uniform") {
        writeln!(s, "### Final mesh, {name}\n\n![channel](refinement_study/mesh_{name}_channel.png)\n![zoom](refinement_study/mesh_{name}_zoom.png)\n![eta](refinement_study/mesh_{name}_eta_zoom.png)\n").unwrap();
    }
    std::fs::write(path, s)
        .map_err(|e| eulerfsi::Error::Output(format!("{}: {e}", path.display())))?;
    Ok(())
}

fn main() -> Result<()> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let max_dofs = args.first().and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let mut strategies: Vec<String> = args.iter().skip(1).cloned().collect();
    if strategies.is_empty() {
        strategies = STRATEGIES.map(String::from).to_vec();
    }
    let out_dir = PathBuf::from("docs/results/refinement_study");
    let cfg = Config {
        out_dir: out_dir.clone(),
        max_dofs,
        cycles: 30,
        strategies,
        pictures: true,
    };
    // `report` alone (as the only argument or after max_dofs): only the plots and the page
    // from the records on disk.
    if cfg.strategies != ["report"] && args != ["report"] {
        run(&cfg)?;
    }
    // Plots and page from *all* records on disk (strategies may be run separately).
    let mut records = Vec::new();
    for name in STRATEGIES {
        let p = out_dir.join(name).join("record.json");
        if p.exists() {
            records.push((name.to_string(), RunRecord::read(&p)?));
        }
    }
    plots(&records, &out_dir)?;
    markdown(&records, Path::new("docs/results/refinement_study.md"))?;
    Ok(())
}
