//! # Refinement study: DFG 2D-1 drag with uniform, DWR and baseline adaptive refinement (Q1)
//!
//! The goal is the residual (Babuška–Miller) drag coefficient of the DFG 2D-1 benchmark
//! (Schäfer & Turek 1996, reference 5.57953523384). Strategies:
//! * `uniform`: every cell refined;
//! * `dwr`: DWR patch indicators of the drag, error-balancing marking;
//! * `dwr_fraction`: DWR indicators, fixed fraction (Dörfler 0.5);
//! * `dwr_pu`: DWR indicators localized by the partition of unity, Dörfler 0.5;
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

fn settings_of(name: &str, cfg: &Config) -> AdaptiveSettings {
    let (indicator, marking) = match name {
        "uniform" => (Indicator::Uniform, Marking::FixedFraction(1.0)),
        "dwr" => (Indicator::Dwr, Marking::ErrorBalancing { order: 2.0 }),
        "dwr_fraction" => (Indicator::Dwr, Marking::FixedFraction(0.5)),
        "dwr_pu" => (Indicator::DwrPu, Marking::FixedFraction(0.5)),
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
    }
}

fn mesh_pictures(dir: &Path, name: &str, st: &CycleState) -> Result<()> {
    let cells = eulerfsi::output::fields::cell_quads(st.dofs);
    let eta: Vec<f64> = st
        .estimate
        .cell_indicators()
        .iter()
        .map(|v| v.abs().max(1e-14).log10())
        .collect();
    let level: Vec<f64> = st.mesh.cells().iter().map(|c| c.level as f64).collect();
    for (suffix, window, values, what) in [
        ("channel", None, &level, "level"),
        ("zoom", Some(([0.05, 0.0], [0.6, 0.41])), &level, "level"),
        (
            "eta_zoom",
            Some(([0.05, 0.0], [0.6, 0.41])),
            &eta,
            "log10 |eta_K|",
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
    let mut series = Vec::new();
    for (name, r) in records {
        series.push(Series {
            label: format!("|error|, {name}"),
            points: values(r, "goal_error")
                .into_iter()
                .map(|(n, e)| (n, e.abs() / dfg::reference::DRAG))
                .collect(),
            style: SeriesStyle::LinePoints,
        });
        series.push(Series {
            label: format!("|eta|, {name}"),
            points: values(r, "estimate")
                .into_iter()
                .map(|(n, e)| (n, e.abs() / dfg::reference::DRAG))
                .collect(),
            style: SeriesStyle::Dashed,
        });
    }
    let plot = LinePlot {
        title: "DFG 2D-1, Q1: relative drag error and estimate against unknowns".into(),
        x_label: "unknowns".into(),
        y_label: "relative error / estimate".into(),
        log_x: true,
        log_y: true,
        series,
        reference_slopes: vec![(-1.0, "O(N^-1) = O(h^2)".into())],
        hlines: vec![(1e-4, "1e-4".into())],
        ..Default::default()
    };
    write_line_plot(&dir.join("error_vs_dofs.png"), &plot, (1100, 760))?;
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

/// Unknowns uniform refinement needs for relative error `tol`, log-log interpolation of the
/// uniform record (extrapolation beyond the last cycle with the last slope).
fn uniform_dofs_for(r: &RunRecord, tol: f64) -> Option<f64> {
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
    for w in pts.windows(2).rev().take(1).chain(pts.windows(2)) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        let t = (tol.ln() - y0) / (y1 - y0);
        if (0.0..=1.0).contains(&t) || (w[1] == *pts.last().unwrap() && t > 1.0) {
            return Some((x0 + t * (x1 - x0)).exp());
        }
    }
    None
}

/// Step 3: the markdown page from the records.
fn markdown(records: &[(String, RunRecord)], path: &Path) -> Result<()> {
    use std::fmt::Write;
    let mut s = String::new();
    writeln!(s, "# Refinement study: DFG 2D-1 residual drag, Q1 (generated by `examples/refinement_study.rs`)\n").unwrap();
    writeln!(s, "Reference drag coefficient {:.11}. Error = J_ref − J_h (signed, relative), η the DWR estimate, effectivity η/(J_ref − J_h). η contains η_D, the error of the interpolated parabolic inflow data (`estimator::dirichlet_data_estimate`); its residual part is evaluated on the patch map with the cylinder faces bent onto the parabola through their nodes (`navier_stokes::residual_tested_into`), so it contains the error of the polygonal cylinder. Σ|η_P|/|η| measures how much the signed patch indicators cancel.\n", dfg::reference::DRAG).unwrap();
    let uniform = records.iter().find(|(n, _)| n == "uniform").map(|(_, r)| r);
    for (name, r) in records {
        writeln!(s, "## {name}\n").unwrap();
        writeln!(s, "| cycle | dofs | cells | drag J_h | rel. error | η/J_ref | η_D/J_ref | Σ\\|η_P\\|/\\|η\\| | effectivity | Newton | t total (s) | t dual (s) | t estimate (s) |").unwrap();
        writeln!(s, "|---|---|---|---|---|---|---|---|---|---|---|---|---|").unwrap();
        for c in &r.cycles {
            let v = &c.values;
            writeln!(
                s,
                "| {} | {} | {} | {:.8} | {:+.3e} | {:+.3e} | {:+.3e} | {:.0} | {:.3} | {} | {:.2} | {:.2} | {:.2} |",
                c.cycle,
                c.n_dofs,
                c.n_cells,
                v["goal"],
                v["goal_error"] / dfg::reference::DRAG,
                v["estimate"] / dfg::reference::DRAG,
                v.get("estimate_data").copied().unwrap_or(f64::NAN) / dfg::reference::DRAG,
                v["estimate_abs"] / v["estimate"].abs(),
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
            let need = uniform_dofs_for(u, 1e-4);
            match (r.cycles.get(k), need) {
                (Some(c), Some(nu)) => writeln!(s, "First cycle from which on the relative error stays ≤ 1e-4: cycle {} with {} unknowns; uniform refinement needs ≈ {:.0} (log-log interpolation of the uniform record): ratio {:.1}.\n", c.cycle, c.n_dofs, nu, nu / c.n_dofs as f64).unwrap(),
                _ => {
                    if let Some(c) = r.cycles.last() {
                        writeln!(s, "Relative error 1e-4 not reached for good: last cycle {} with {} unknowns at {:.2e}.\n", c.cycle, c.n_dofs, rel(c)).unwrap();
                    }
                }
            }
        }
    }
    writeln!(s, "## Plots\n\n![error](refinement_study/error_vs_dofs.png)\n\n![effectivity](refinement_study/effectivity.png)\n").unwrap();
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
        strategies = ["uniform", "dwr", "dwr_fraction", "dwr_pu", "gradient"]
            .map(String::from)
            .to_vec();
    }
    let out_dir = PathBuf::from("docs/results/refinement_study");
    let cfg = Config {
        out_dir: out_dir.clone(),
        max_dofs,
        cycles: 30,
        strategies,
        pictures: true,
    };
    // `report` alone: only the plots and the page from the records on disk.
    if cfg.strategies != ["report"] {
        run(&cfg)?;
    }
    // Plots and page from *all* records on disk (strategies may be run separately).
    let mut records = Vec::new();
    for name in ["uniform", "dwr", "dwr_fraction", "dwr_pu", "gradient"] {
        let p = out_dir.join(name).join("record.json");
        if p.exists() {
            records.push((name.to_string(), RunRecord::read(&p)?));
        }
    }
    plots(&records, &out_dir)?;
    markdown(&records, Path::new("docs/results/refinement_study.md"))?;
    Ok(())
}
