//! # What corners do to the residual drag's order: a square obstacle against the DFG cylinder
//!
//! The fsi-1 bar has sharp corners at its tip: there the fluid occupies an angle `ω = 3π/2`
//! around a point where the velocity vanishes (the stationary bar is a no-slip wall for the
//! fluid). Near such a corner the Stokes velocity behaves like `r^λ` with the smallest root
//! `λ ≈ 0.5445` of `sin(λω) = −λ sin ω` (Williams 1952; Dauge 1989), so neither the flow nor
//! the drag's dual solution is in `H²`, and a functional such as the drag converges on uniform
//! meshes at best like `h^{2λ} ≈ h^{1.09}` — not the `O(h²)` that the Babuška–Miller residual
//! drag shows around the smooth DFG cylinder (`docs/results/dfg_2d1.md`: 2.07).
//!
//! This example measures that in isolation, with no interface and no solid: the DFG 2D-1
//! channel flow (Re = 20, Q1 with LPS, the code of `examples/dfg_2d1.rs`) around a square of
//! side 0.1 centred at (0.2, 0.2), on meshes whose lines pass through the square's edges (a
//! fitted obstacle with four `3π/2` fluid corners). No reference value is known, so the order
//! is the self-convergence order of consecutive differences `|c_k − c_{k+1}|` on uniformly
//! refined meshes; the circle's stored DFG record (`docs/results/dfg_2d1/q1_uniform/`) is
//! evaluated the same way beside it.
//!
//! Run: `cargo run --release --example square_cylinder` (levels 1–5, about 1.1M unknowns on
//! the last mesh, a few minutes and ~6 GB with the multifrontal LU), `-- --levels 3` for a
//! quick check, `-- --report-only` to rebuild the page from the stored record. Writes
//! `docs/results/square_cylinder/square/record.json` (after every mesh), the PNG
//! `docs/results/square_cylinder/self_convergence.png` and `docs/results/square_cylinder.md`.

use clap::Parser;
use eulerfsi::fe::FeQ;
use eulerfsi::mesh::coarse;
use eulerfsi::output::plot::{write_line_plot, LinePlot, Series, SeriesStyle};
use eulerfsi::output::record::{RecordWriter, RunRecord};
use eulerfsi::problems::dfg::{self, DfgParams, DfgResult, DfgStudy};
use eulerfsi::problems::poisson::{consecutive_differences, fitted_rate, neighbour_rates};
use eulerfsi::solver::mg_solver::LinearSolverKind;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// Residual and boundary drag on a fitted square obstacle: self-convergence orders against
/// the smooth DFG cylinder.
#[derive(Parser, Debug)]
struct Args {
    /// Finest number of uniform refinements of the coarse mesh (348 cells of side 0.025 after
    /// one refinement); the study runs levels 1 to this.
    #[arg(long, default_value_t = 5, value_parser = clap::value_parser!(u8).range(3..=7))]
    levels: u8,
    /// Side of the square (its edges must lie on multiples of side/2 from the channel's
    /// corner, at least one grid cell away from the walls).
    #[arg(long, default_value_t = 0.1)]
    side: f64,
    /// Output directory of the record and the plot.
    #[arg(long, default_value = "docs/results/square_cylinder")]
    out: PathBuf,
    /// Solve nothing: rebuild the plot and the page from the stored records.
    #[arg(long)]
    report_only: bool,
}

/// `(h_k, |c_k − c_{k+1}|)` for consecutive meshes, with `h_k` the coarser mesh's `h_min`.
fn differences(results: &[DfgResult], f: impl Fn(&DfgResult) -> f64) -> Vec<(f64, f64)> {
    consecutive_differences(&results.iter().map(|r| (r.h_min, f(r))).collect::<Vec<_>>())
}

/// Least-squares order over the last three differences (all if fewer).
fn fit(d: &[(f64, f64)]) -> f64 {
    fitted_rate(&d[d.len().saturating_sub(3)..])
}

fn table(s: &mut String, label: &str, results: &[DfgResult]) {
    let dr = differences(results, |r| r.drag);
    let db = differences(results, |r| r.drag_boundary);
    let (rr, rb) = (neighbour_rates(&dr), neighbour_rates(&db));
    let _ = writeln!(s, "### {label}\n");
    let _ = writeln!(
        s,
        "| unknowns | h_min | c_D residual | difference to next | order | c_D boundary | difference to next | order |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for (k, r) in results.iter().enumerate() {
        let cell = |d: &[(f64, f64)], k: usize| {
            d.get(k)
                .map_or(String::from("–"), |&(_, v)| format!("{v:.3e}"))
        };
        let rate = |x: &[f64], k: usize| {
            k.checked_sub(1)
                .and_then(|j| x.get(j))
                .map_or(String::from("–"), |v| format!("{v:.2}"))
        };
        let _ = writeln!(
            s,
            "| {} | {:.5} | {:.8} | {} | {} | {:.8} | {} | {} |",
            r.n_dofs,
            r.h_min,
            r.drag,
            cell(&dr, k),
            rate(&rr, k),
            r.drag_boundary,
            cell(&db, k),
            rate(&rb, k),
        );
    }
    if dr.len() >= 2 {
        let _ = writeln!(
            s,
            "\nLeast-squares order of the last three differences: residual drag **{:.2}**, boundary drag **{:.2}**.\n",
            fit(&dr),
            fit(&db)
        );
    }
}

fn plot(studies: &[(&str, &[DfgResult])], lambda: f64, path: &Path) -> eulerfsi::Result<()> {
    let mut series = Vec::new();
    for (label, results) in studies {
        series.push(Series {
            label: format!("residual drag, {label}"),
            points: differences(results, |r| r.drag),
            style: SeriesStyle::LinePoints,
        });
        series.push(Series {
            label: format!("boundary drag, {label}"),
            points: differences(results, |r| r.drag_boundary),
            style: SeriesStyle::Dashed,
        });
    }
    let p = LinePlot {
        title: "Drag coefficient: |c_k - c_(k+1)| on uniform Q1 meshes, circle vs square".into(),
        x_label: "h_min of the coarser mesh".into(),
        y_label: "difference of consecutive values".into(),
        log_x: true,
        log_y: true,
        series,
        reference_slopes: vec![
            (1.0, "O(h)".into()),
            (
                2.0 * lambda,
                format!("O(h^{:.2}) = O(h^(2 lambda))", 2.0 * lambda),
            ),
            (2.0, "O(h^2)".into()),
        ],
        ..Default::default()
    };
    write_line_plot(path, &p, (1000, 720))
}

fn main() {
    let args = Args::parse();
    if let Err(e) = run(&args) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run(args: &Args) -> eulerfsi::Result<()> {
    let lambda = dfg::stokes_corner_exponent(1.5 * std::f64::consts::PI);
    let square_dir = args.out.join("square");
    let mesh = Arc::new(coarse::channel_with_square_hole(
        dfg::LENGTH,
        dfg::HEIGHT,
        dfg::CENTER,
        args.side,
    )?);
    let square = if args.report_only {
        dfg::results_from_record(&RunRecord::read(&square_dir.join("record.json"))?)
    } else {
        let study = DfgStudy {
            params: DfgParams {
                element: FeQ::Q1,
                linear_solver: LinearSolverKind::Multifrontal,
                ..Default::default()
            },
            first_refinements: 1,
            cycles: args.levels as usize,
            max_dofs: 1_300_000,
            write_vtu: false,
            cylinder_radii: Vec::new(),
        };
        let mut params = match serde_json::to_value(&study) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => serde_json::Map::new(),
        };
        params.insert("obstacle".into(), "square".into());
        params.insert("side".into(), args.side.into());
        let mut writer = RecordWriter::create(&square_dir, "dfg", params)?;
        println!(
            "square of side {} at {:?}; Stokes corner exponent λ = {lambda:.6} (ω = 3π/2): expected drag order 2λ = {:.3}",
            args.side,
            dfg::CENTER,
            2.0 * lambda
        );
        println!(
            "{:>9} {:>9} {:>3} {:>14} {:>14} {:>8}",
            "unknowns", "h_min", "it", "c_D residual", "c_D boundary", "time"
        );
        dfg::run_study_on(mesh, &study, Some(&mut writer), &mut |r| {
            println!(
                "{:9} {:9.5} {:3} {:14.8} {:14.8} {:7.1}s",
                r.n_dofs,
                r.h_min,
                r.newton.iterations(),
                r.drag,
                r.drag_boundary,
                r.t_total
            );
        })?
    };
    // The circle: the stored DFG 2D-1 record (same kernel, Q1 uniform, levels 1–6).
    let circle_record = PathBuf::from("docs/results/dfg_2d1/q1_uniform/record.json");
    let circle = dfg::results_from_record(&RunRecord::read(&circle_record)?);
    let studies: [(&str, &[DfgResult]); 2] = [("circle", &circle), ("square", &square)];
    plot(&studies, lambda, &args.out.join("self_convergence.png"))?;
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# Residual drag around a corner: square obstacle against the DFG cylinder\n"
    );
    let _ = writeln!(
        s,
        "Generated by `cargo run --release --example square_cylinder` (`-- --report-only` rebuilds it from `{}/square/record.json` and the circle's `{}`). DFG 2D-1 flow (Re = 20, Q1 with LPS, Newton, uniform refinement); the square (side {}, centred at (0.2, 0.2)) is fitted by the mesh and has four corners of fluid angle 3π/2. The Stokes corner exponent there is λ = {lambda:.6} (smallest root of sin(λω) + λ sin ω = 0, ω = 3π/2), so asymptotically the drag converges no faster than about h^(2λ) = h^{:.3} on uniform meshes (an upper bound on the order; how small the singular part's coefficient is decides from which h on it shows). No reference value exists for the square: the orders are self-convergence orders of consecutive differences.\n",
        args.out.display(),
        circle_record.display(),
        args.side,
        2.0 * lambda
    );
    let _ = writeln!(
        s,
        "![self-convergence](square_cylinder/self_convergence.png)\n"
    );
    table(
        &mut s,
        "Circle (the DFG 2D-1 cylinder, stored record)",
        &circle,
    );
    table(&mut s, "Square (fitted, four 3π/2 fluid corners)", &square);
    let dr = differences(&square, |r| r.drag);
    if dr.len() >= 3 {
        let order = fit(&dr);
        let h = square.last().map_or(f64::NAN, |r| r.h_min);
        let verdict = if order > 2.0 * lambda + 0.3 {
            format!(
                "above 2λ = {:.2}: down to h_min = {h:.4} the corners' singular part is not what limits the residual drag (the regular O(h²) part of the error still dominates), so on meshes of this size a 3π/2 corner does not explain a residual-drag order below 2",
                2.0 * lambda
            )
        } else {
            format!(
                "close to or below 2λ = {:.2}: the corners' singular part limits the residual drag on these meshes",
                2.0 * lambda
            )
        };
        let _ = writeln!(
            s,
            "**Measured:** the square's residual drag self-converges at order {order:.2} over its last three differences, {verdict}.\n"
        );
    }
    let page = args
        .out
        .parent()
        .unwrap_or(Path::new("."))
        .join("square_cylinder.md");
    std::fs::write(&page, &s).map_err(|e| eulerfsi::Error::Io {
        path: page.display().to_string(),
        source: e,
    })?;
    println!("\n{s}");
    println!("wrote {}", page.display());
    Ok(())
}
