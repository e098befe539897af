//! # fsi-1 on uniform meshes, averaged over where the bar's tip falls between mesh lines
//!
//! On an unfitted mesh the error of the drag has a part that depends on where the interface
//! cuts the cells (the cut fractions), and on nested uniform meshes those fractions change
//! irregularly from level to level: at x = 0.6 the bar's tip lies at the fraction
//! `frac(2^L · 0.3 n / 2.2)` of a cell column on level `L` for `n` coarse downstream columns.
//! A single family's fitted order then measures the level-to-level noise as much as the
//! convergence. This example solves the uniform family (bulk refinements 2–5, locally
//! modified patches, the fsi-1 defaults of `examples/fsi1.rs`) for several downstream column
//! counts — the same problem, the tip at other cut fractions — and reports per level the
//! values of every family, their mean and spread, and the orders of the mean (against the
//! reference and self-convergence).
//!
//! Run: `cargo run --release --example fsi1_offsets` (columns 19, 20, 21, 23, 25; about half an
//! hour on 2 cores, 5.5 GB peak), `-- --columns 21,23 --cycles 3` for fewer, `-- --report-only`
//! to rebuild the page from the stored records. Writes `DIR/c<N>/record.json` per family
//! (after every mesh), `DIR/offsets_drag.png` and `DIR/../fsi1_offsets.md` (default DIR
//! `docs/results/fsi1_offsets`). Options: `--graded` (the graded family of `examples/fsi1
//! --graded-cycles` instead: h_min at the bar one level finer, up to ~0.9M unknowns, 6–14 min
//! and ~10 GB per family; default DIR `docs/results/fsi1_offsets_graded`), `--mu-s`,
//! `--lambda-s` (the bar's Lamé parameters) and `--newton-abs-tol` (needed for a much stiffer
//! bar).

use clap::Parser;
use eulerfsi::output::plot::{write_line_plot, LinePlot, Series, SeriesStyle};
use eulerfsi::output::record::{keys, RecordWriter, RunRecord};
use eulerfsi::problems::fsi1::{self, reference, Fsi1Refinement, Fsi1Study};
use eulerfsi::problems::poisson::{consecutive_differences, fitted_rate, neighbour_rates};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

/// The uniform fsi-1 family for several tip offsets, with the offset-averaged orders.
#[derive(Parser, Debug)]
struct Args {
    /// Coarse columns between the cylinder's box and the outflow, one family each (22 puts
    /// a mesh line on the tip on every level and is refused).
    #[arg(long, value_delimiter = ',', default_values_t = [19usize, 20, 21, 23, 25])]
    columns: Vec<usize>,
    /// Meshes per family (bulk refinements 2, 3, …).
    #[arg(long, default_value_t = 4, value_parser = clap::value_parser!(u64).range(2..=5))]
    cycles: u64,
    /// The graded family instead of the uniform one (`examples/fsi1 --graded-cycles`: the first
    /// interface mesh, a band of two cells around cylinder and bar one level finer than the
    /// bulk, refined uniformly per cycle; h_min at the bar one level finer, up to 1e6 unknowns).
    #[arg(long)]
    graded: bool,
    /// Shear modulus μ_s of the bar (default: fsi-1's 5e5).
    #[arg(long)]
    mu_s: Option<f64>,
    /// First Lamé parameter λ_s of the bar (default: fsi-1's 2e6).
    #[arg(long)]
    lambda_s: Option<f64>,
    /// Absolute residual at which a frozen-domain Newton solve stops (default 1e-10).
    #[arg(long)]
    newton_abs_tol: Option<f64>,
    /// Output directory (default `docs/results/fsi1_offsets`, with `--graded`
    /// `docs/results/fsi1_offsets_graded`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Solve nothing: rebuild the page and the plot from the stored records.
    #[arg(long)]
    report_only: bool,
}

/// What the report needs of one mesh.
#[derive(Clone, Copy)]
struct Row {
    n_dofs: usize,
    h_min: f64,
    drag: f64,
    drag_boundary: f64,
    lift: f64,
    uy_a: f64,
}

fn rows(rec: &RunRecord) -> Vec<Row> {
    rec.cycles
        .iter()
        .map(|c| {
            let v = |k: &str| c.values.get(k).copied().unwrap_or(f64::NAN);
            Row {
                n_dofs: c.n_dofs,
                h_min: c.h_min,
                drag: v(keys::DRAG),
                drag_boundary: v(keys::DRAG_BOUNDARY),
                lift: v(keys::LIFT),
                uy_a: v(keys::UY_A),
            }
        })
        .collect()
}

fn main() {
    let args = Args::parse();
    if let Err(e) = run(&args) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn solve_family(args: &Args, columns: usize, dir: &Path) -> eulerfsi::Result<()> {
    let mut study = Fsi1Study {
        refinement: if args.graded {
            Fsi1Refinement::Graded
        } else {
            Fsi1Refinement::Uniform
        },
        first_refinements: 2,
        cycles: args.cycles as usize,
        max_dofs: if args.graded { 1_000_000 } else { 700_000 },
        downstream_columns: Some(columns),
        ..Default::default()
    };
    study.params.fsi.locally_modified = true;
    study.params.multifrontal = true;
    study.params.lagged_lu = Some(Default::default());
    if let Some(m) = args.mu_s {
        study.params.fsi.mu_s = m;
    }
    if let Some(l) = args.lambda_s {
        study.params.fsi.lambda_s = l;
    }
    if let Some(t) = args.newton_abs_tol {
        study.params.newton.abs_tol = t;
    }
    let mut params = serde_json::Map::new();
    params.insert(
        "study".into(),
        serde_json::to_value(&study).unwrap_or_default(),
    );
    let mut writer = RecordWriter::create(dir, "fsi1", params)?;
    println!("== {columns} downstream columns ==");
    fsi1::run_study(&study, Some(&mut writer), &mut |r| {
        println!(
            "{:>9} {:>8.5} drag {:>10.5} bnd {:>10.5} lift {:>8.5} u_y(A) {:>10.4e} {:>6.1} s",
            r.n_dofs, r.h_min, r.drag, r.drag_boundary, r.lift, r.uy_a, r.t_total
        )
    })?;
    Ok(())
}

fn run(args: &Args) -> eulerfsi::Result<()> {
    let out = args.out.clone().unwrap_or_else(|| {
        PathBuf::from(if args.graded {
            "docs/results/fsi1_offsets_graded"
        } else {
            "docs/results/fsi1_offsets"
        })
    });
    if args.columns.is_empty() || args.columns.contains(&22) || args.columns.contains(&0) {
        return Err(eulerfsi::Error::InvalidParameter {
            name: "columns".into(),
            reason: "need at least one column count, none 0 or 22 (22 puts a mesh line on the bar's tip)".into(),
        });
    }
    let mut families = Vec::new();
    for &c in &args.columns {
        let dir = out.join(format!("c{c}"));
        if !args.report_only {
            solve_family(args, c, &dir)?;
        }
        families.push((c, rows(&RunRecord::read(&dir.join("record.json"))?)));
    }
    let levels = families.iter().map(|(_, r)| r.len()).min().unwrap_or(0);
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# fsi-1, {} meshes averaged over the tip's cut position\n\nGenerated by `cargo run --release --example fsi1_offsets{}` (`-- --report-only` rebuilds it from `{}/c*/record.json`). {} with {} downstream columns (one family each: the bar's tip x = 0.6 falls at other fractions of a cell column, everything else is the same problem; the bar's long edges y = 0.19, 0.21 cut the same fractions in every family). Locally modified patches, multifrontal LU. Reference drag {}, lift {}, u_y(A) {:e}.\n",
        if args.graded { "graded" } else { "uniform" },
        if args.graded { " -- --graded" } else { "" },
        out.display(),
        if args.graded {
            "The first interface mesh (bulk 2 refinements, a band of two cells around cylinder and bar one level finer) refined uniformly 0, 1, 2, … times"
        } else {
            "Uniform refinements 2, 3, … of the coarse mesh"
        },
        args.columns.iter().map(|c| c.to_string()).collect::<Vec<_>>().join(", "),
        reference::DRAG,
        reference::LIFT,
        reference::UY_A
    );
    let stem = out
        .file_name()
        .map_or("fsi1_offsets".into(), |n| n.to_string_lossy().into_owned());
    let _ = writeln!(
        s,
        "![drag]({stem}/offsets_drag.png)\n![self-convergence]({stem}/offsets_self_convergence.png)\n"
    );
    type Pick = fn(&Row) -> f64;
    let quantities: [(&str, Pick, f64); 4] = [
        ("residual drag", |r| r.drag, reference::DRAG),
        ("boundary drag", |r| r.drag_boundary, reference::DRAG),
        ("lift (residual)", |r| r.lift, reference::LIFT),
        ("u_y(A)", |r| r.uy_a, reference::UY_A),
    ];
    let mut mean_drag = Vec::new();
    for (name, pick, reference) in quantities {
        let _ = writeln!(s, "## {name}\n");
        let mut head = String::from("| bulk level | h_min |");
        let mut rule = String::from("|---|---|");
        for (c, _) in &families {
            let _ = write!(head, " {c} columns |");
            rule.push_str("---|");
        }
        let _ = writeln!(
            s,
            "{head} mean | spread (max − min) | mean − reference | difference of means to next |\n{rule}---|---|---|---|"
        );
        let fmt = |v: f64| {
            if reference.abs() < 1e-2 {
                format!("{v:.5e}")
            } else {
                format!("{v:.6}")
            }
        };
        // Per level: the families' values, then (h_min, mean, spread).
        let values: Vec<Vec<f64>> = (0..levels)
            .map(|l| families.iter().map(|(_, r)| pick(&r[l])).collect())
            .collect();
        let means: Vec<(f64, f64, f64)> = values
            .iter()
            .enumerate()
            .map(|(l, vals)| {
                let mean = vals.iter().sum::<f64>() / vals.len() as f64;
                let spread = vals.iter().cloned().fold(f64::NEG_INFINITY, f64::max)
                    - vals.iter().cloned().fold(f64::INFINITY, f64::min);
                (families[0].1[l].h_min, mean, spread)
            })
            .collect();
        for (l, (vals, &(h, mean, spread))) in values.iter().zip(&means).enumerate() {
            let _ = write!(s, "| {} | {h:.5} |", l + 2);
            for v in vals {
                let _ = write!(s, " {} |", fmt(*v));
            }
            let next = means
                .get(l + 1)
                .map_or("–".into(), |m1| format!("{:.3e}", (mean - m1.1).abs()));
            let _ = writeln!(
                s,
                " **{}** | {spread:.2e} | {:+.3e} ({:+.3} %) | {next} |",
                fmt(mean),
                mean - reference,
                100.0 * (mean - reference) / reference
            );
        }
        let err: Vec<(f64, f64)> = means
            .iter()
            .map(|&(h, m, _)| (h, (m - reference).abs()))
            .collect();
        let diffs =
            consecutive_differences(&means.iter().map(|&(h, m, _)| (h, m)).collect::<Vec<_>>());
        let rate = |p: &[(f64, f64)]| -> Vec<String> {
            neighbour_rates(p)
                .iter()
                .map(|r| format!("{r:.2}"))
                .collect()
        };
        let last3 = |p: &[(f64, f64)]| fitted_rate(&p[p.len().saturating_sub(3)..]);
        let _ = writeln!(
            s,
            "\nOrders of the mean: against the reference {} (least squares over the last three: **{:.2}**); self-convergence of consecutive means {} (fit **{:.2}**).\n",
            rate(&err).join(", "),
            last3(&err),
            rate(&diffs).join(", "),
            if diffs.len() >= 2 { last3(&diffs) } else { f64::NAN }
        );
        // Single families, for comparison: their own fitted orders against the reference.
        let single: Vec<String> = families
            .iter()
            .map(|(c, r)| {
                let e: Vec<(f64, f64)> = r
                    .iter()
                    .take(levels)
                    .map(|x| (x.h_min, (pick(x) - reference).abs()))
                    .collect();
                format!("{c}: {:.2}", last3(&e))
            })
            .collect();
        let _ = writeln!(
            s,
            "Each family alone, fitted order against the reference over its last three meshes: {}.\n",
            single.join(", ")
        );
        if name == "residual drag" {
            mean_drag = means;
        }
    }
    // The plot: the residual drag's error per family and of the mean.
    let mut series: Vec<Series> = families
        .iter()
        .map(|(c, r)| Series {
            label: format!("{c} columns"),
            points: r
                .iter()
                .take(levels)
                .map(|x| {
                    (
                        x.n_dofs as f64,
                        (x.drag - reference::DRAG).abs() / reference::DRAG,
                    )
                })
                .collect(),
            style: SeriesStyle::Dashed,
        })
        .collect();
    let n_mean: Vec<f64> = (0..levels)
        .map(|l| {
            families
                .iter()
                .map(|(_, r)| r[l].n_dofs as f64)
                .sum::<f64>()
                / families.len() as f64
        })
        .collect();
    series.push(Series {
        label: "mean over the families".into(),
        points: mean_drag
            .iter()
            .zip(&n_mean)
            .map(|(&(_, m, _), &n)| (n, (m - reference::DRAG).abs() / reference::DRAG))
            .collect(),
        style: SeriesStyle::LinePoints,
    });
    let plot = LinePlot {
        title: "fsi-1 residual drag, uniform meshes: per tip offset and averaged".into(),
        x_label: "unknowns".into(),
        y_label: "|drag - 14.2940| / 14.2940".into(),
        log_x: true,
        log_y: true,
        series,
        reference_slopes: vec![(-0.5, "O(h)".into()), (-1.0, "O(h^2)".into())],
        ..Default::default()
    };
    write_line_plot(&out.join("offsets_drag.png"), &plot, (1000, 720))?;
    // Self-convergence: differences of consecutive values, per family and of the mean.
    let mut series: Vec<Series> = families
        .iter()
        .map(|(c, r)| Series {
            label: format!("{c} columns"),
            points: consecutive_differences(
                &r.iter()
                    .take(levels)
                    .map(|x| (x.h_min, x.drag))
                    .collect::<Vec<_>>(),
            ),
            style: SeriesStyle::Dashed,
        })
        .collect();
    series.push(Series {
        label: "mean over the families".into(),
        points: consecutive_differences(
            &mean_drag
                .iter()
                .map(|&(h, m, _)| (h, m))
                .collect::<Vec<_>>(),
        ),
        style: SeriesStyle::LinePoints,
    });
    series.push(Series {
        label: "spread (max - min) of the values on that mesh".into(),
        points: mean_drag.iter().map(|&(h, _, sp)| (h, sp)).collect(),
        style: SeriesStyle::LinePoints,
    });
    let plot = LinePlot {
        title: "fsi-1 residual drag: |c_k - c_(k+1)| per family, of the mean, and the spread"
            .into(),
        x_label: "h_min (of the coarser mesh, for the differences)".into(),
        y_label: "N/m".into(),
        log_x: true,
        log_y: true,
        series,
        reference_slopes: vec![(1.0, "O(h)".into()), (2.0, "O(h^2)".into())],
        ..Default::default()
    };
    write_line_plot(
        &out.join("offsets_self_convergence.png"),
        &plot,
        (1000, 720),
    )?;
    let page = out
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!("{stem}.md"));
    std::fs::write(&page, &s).map_err(|e| eulerfsi::Error::Io {
        path: page.display().to_string(),
        source: e,
    })?;
    println!("\n{s}\nwrote {}", page.display());
    Ok(())
}
