//! # DFG 2D-1: stationary flow around a cylinder at Re = 20, to the digits
//!
//! The pure-fluid verification of the Fully Eulerian code's fluid half (Schäfer & Turek 1996;
//! reference values of Nabh 1998 and John & Matthies 2001, see `BENCHMARKS.md` §1).
//! Stationary Navier–Stokes, equal-order Q1 (cells) or Q2 (patches) with local projection
//! stabilization, solved by Newton's method with a direct LU. The drag is evaluated as a
//! boundary integral (O(h) for Q1) and as the Babuška–Miller residual (O(h²) for Q1, O(h⁴) for
//! Q2) — the behaviour the seed reports for the FSI drag (Fig. 6.3).
//!
//! Run: `cargo run --release --example dfg_2d1` (about 15 minutes, peak memory ~15 GB for the
//! 1.1M-unknown Q1 mesh), or `-- --quick` for three small meshes per study (seconds).
//! Writes `docs/results/dfg_2d1/*/record.json` (one record per study), the PNG plot and
//! `docs/results/dfg_2d1.md` (quick mode: `output/dfg_2d1_quick/`).
//! `-- --report-only` solves nothing: it rebuilds the plot and the page from the stored
//! records (a second).

use eulerfsi::fe::FeQ;
use eulerfsi::output::record::{RecordWriter, RunRecord};
use eulerfsi::problems::dfg::{self, reference, DfgParams, DfgResult, DfgStudy};
use eulerfsi::problems::poisson::fitted_rate;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

struct Case {
    name: &'static str,
    label: &'static str,
    element: FeQ,
    first: u8,
    cycles: usize,
    radii: Vec<f64>,
}

fn main() -> eulerfsi::Result<()> {
    let quick = std::env::args().any(|a| a == "--quick");
    let report_only = std::env::args().any(|a| a == "--report-only");
    if let Some(a) = std::env::args()
        .skip(1)
        .find(|a| a != "--quick" && a != "--report-only")
    {
        eprintln!("error: unknown option `{a}` (known: --quick, --report-only)");
        std::process::exit(2);
    }
    let (dir, doc) = if quick {
        (
            PathBuf::from("output/dfg_2d1_quick"),
            PathBuf::from("output/dfg_2d1_quick/dfg_2d1.md"),
        )
    } else {
        (
            PathBuf::from("docs/results/dfg_2d1"),
            PathBuf::from("docs/results/dfg_2d1.md"),
        )
    };
    // Step 1: the studies — uniform Q1 and Q2, and Q2 on meshes graded towards the cylinder.
    let c = |full: usize| if quick { 3 } else { full };
    let cases = [
        Case {
            name: "q1_uniform",
            label: "Q1 uniform",
            element: FeQ::Q1,
            first: 1,
            cycles: c(6),
            radii: vec![],
        },
        Case {
            name: "q2_uniform",
            label: "Q2 uniform",
            element: FeQ::Q2,
            first: 1,
            cycles: c(5),
            radii: vec![],
        },
        Case {
            name: "q2_graded",
            label: "Q2 graded (r < 0.2, 0.1)",
            element: FeQ::Q2,
            first: 1,
            cycles: c(4),
            radii: vec![0.2, 0.1],
        },
    ];
    let mut all: Vec<(String, Vec<DfgResult>)> = Vec::new();
    for case in &cases {
        if report_only {
            let rec = RunRecord::read(&dir.join(case.name).join("record.json"))?;
            all.push((case.label.to_string(), dfg::results_from_record(&rec)));
            continue;
        }
        // Step 2: solve the sequence; the record is rewritten after every mesh.
        let study = DfgStudy {
            params: DfgParams {
                element: case.element,
                ..Default::default()
            },
            first_refinements: case.first,
            cycles: case.cycles,
            max_dofs: 1_300_000,
            write_vtu: false,
            cylinder_radii: case.radii.clone(),
        };
        let sub = dir.join(case.name);
        let params = match serde_json::to_value(&study) {
            Ok(serde_json::Value::Object(m)) => m,
            _ => serde_json::Map::new(),
        };
        let mut writer = RecordWriter::create(&sub, "dfg", params)?;
        println!("\n{}", case.label);
        println!(
            "{:>9} {:>3} {:>12} {:>9} {:>12} {:>9} {:>11} {:>9} {:>10} {:>9} {:>8}",
            "unknowns",
            "it",
            "c_D resid",
            "err",
            "c_D bound",
            "err",
            "c_L",
            "err",
            "dp",
            "err",
            "time"
        );
        let results = dfg::run_study(&study, Some(&mut writer), &mut |r| {
            let rel = |v: f64, r: f64| ((v - r) / r).abs();
            println!(
                "{:9} {:3} {:12.8} {:9.2e} {:12.8} {:9.2e} {:11.8} {:9.2e} {:10.8} {:9.2e} {:7.1}s",
                r.n_dofs,
                r.newton.iterations(),
                r.drag,
                rel(r.drag, reference::DRAG),
                r.drag_boundary,
                rel(r.drag_boundary, reference::DRAG),
                r.lift,
                rel(r.lift, reference::LIFT),
                r.dp,
                (r.dp - reference::DP).abs(),
                r.t_total
            );
        })?;
        all.push((case.label.to_string(), results));
    }
    // Step 3: plot and the results page, both from what was recorded.
    let studies: Vec<(&str, &[DfgResult])> =
        all.iter().map(|(l, r)| (l.as_str(), &r[..])).collect();
    dfg::write_convergence_plot(&studies, &dir.join("dfg_convergence.png"))?;
    let page = results_page(&dir, &cases)?;
    std::fs::write(&doc, page).map_err(|e| eulerfsi::Error::io(&doc, e))?;
    println!("\nwrote {} and {}", dir.display(), doc.display());
    Ok(())
}

/// The plotted quantities of each mesh, as stored in a record.
/// The markdown page, generated from the JSON records alone.
fn results_page(dir: &Path, cases: &[Case]) -> eulerfsi::Result<String> {
    let mut s = String::new();
    let _ = writeln!(
        s,
        "# DFG 2D-1 (stationary flow around a cylinder, Re = 20)\n"
    );
    let _ = writeln!(s, "Generated by `cargo run --release --example dfg_2d1` (or, from the stored records alone, `-- --report-only`) from the records in `docs/results/dfg_2d1/*/record.json`.");
    let _ = writeln!(s, "References: c_D = {}, c_L = {}, Δp = {} (BENCHMARKS.md §1). Errors are relative for c_D, c_L and absolute for Δp. Peak memory is the process's VmHWM, reset at the start of each mesh; memory that earlier (larger) meshes freed but the allocator kept counts as well, so after the 1.1M-unknown Q1 mesh the Q2 rows show that floor, not their own need.\n", reference::DRAG, reference::LIFT, reference::DP);
    let _ = writeln!(s, "![convergence](dfg_2d1/dfg_convergence.png)\n");
    for case in cases {
        let rec = RunRecord::read(&dir.join(case.name).join("record.json"))?;
        let _ = writeln!(s, "## {}\n", case.label);
        let _ = writeln!(s, "| unknowns | Newton | c_D residual | error | c_D boundary | error | c_L residual | error | Δp | error | assembly (s) | factorization (s) | solve (s) | total (s) | peak memory (MiB) |");
        let _ = writeln!(
            s,
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for c in &rec.cycles {
            let v = |k: &str| c.values.get(k).copied().unwrap_or(f64::NAN);
            let t = |k: &str| c.times.get(k).copied().unwrap_or(f64::NAN);
            let rel = |x: f64, r: f64| ((x - r) / r).abs();
            let _ = writeln!(
                s,
                "| {} | {} | {:.8} | {:.2e} | {:.8} | {:.2e} | {:.8} | {:.2e} | {:.8} | {:.2e} | {:.2} | {:.2} | {:.2} | {:.2} | {:.0} |",
                c.n_dofs,
                c.newton_iterations,
                v("drag"),
                rel(v("drag"), reference::DRAG),
                v("drag_boundary"),
                rel(v("drag_boundary"), reference::DRAG),
                v("lift"),
                rel(v("lift"), reference::LIFT),
                v("dp"),
                (v("dp") - reference::DP).abs(),
                t("assembly"),
                t("factorization"),
                t("solve"),
                t("total"),
                c.peak_memory_mib.unwrap_or(f64::NAN)
            );
        }
        let n = rec.cycles.len();
        if n >= 3 && case.radii.is_empty() {
            let fit = |k: &str| {
                let pts: Vec<(f64, f64)> = (n - 3..n)
                    .map(|i| {
                        (
                            0.5f64.powi(i as i32),
                            (rec.cycles[i].values[k] - reference::DRAG).abs(),
                        )
                    })
                    .collect();
                fitted_rate(&pts)
            };
            let _ = writeln!(s, "\nFitted order in h over the last three meshes: residual drag **{:.2}**, boundary drag **{:.2}**.\n", fit("drag"), fit("drag_boundary"));
        } else {
            let _ = writeln!(s);
        }
    }
    Ok(s)
}
