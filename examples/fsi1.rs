//! # fsi-1: stationary Fully Eulerian FSI, drag as boundary integral and as residual
//!
//! The seed's Table 6.2 / Fig. 6.3 analogue (BENCHMARKS §2.2): the Turek–Hron fsi-1 problem
//! (`Ū = 0.2`, elastic bar behind the cylinder) solved monolithically in the Fully Eulerian
//! formulation with equal-order Q1 on meshes whose lines are *not* aligned with the bar's long
//! edges (`y = 0.19, 0.21`; grid lines lie at `y = 0.2 ± k·0.1/2^l`).
//!
//! 1. `uniform`: uniform refinements `2 … 5` (the seed's four meshes have 53k … 2.5M unknowns).
//! 2. `interface`: two uniform refinements, then the obstacle (cylinder ∪ bar) and a band of
//!    two cells around it refined to increasing levels.
//! 3. `dwr`: from the first `interface` mesh, the DWR estimator of the residual drag
//!    (error-balancing marking) together with the cells the interface cuts.
//! 4. `band`: as `interface`, but only a band of `--band-width` cells (default 3) around the
//!    obstacle's boundary is refined to the target level, its interior to `--interior-level`
//!    (default 5), and each mesh follows the previous solution's deformed interface: cut cells
//!    down to level 8 within the unknowns the machine can factorize.
//! 5. `graded` (`--graded-cycles N`, default 0): the first `interface` mesh refined uniformly
//!    `0 … N−1` times — every cell halves per cycle, the obstacle band stays one level finer
//!    than the bulk.
//!
//! Run: `cargo run --release --example fsi1` (about 30 minutes on 2 cores; the largest uniform
//! mesh has ~550k unknowns) or `-- --quick` (three small meshes per study, a minute).
//! `--report-only` rebuilds the plot and the report from the stored records.
//! Options: `--uniform-cycles N`, `--interface-cycles N`, `--dwr-cycles N`, `--band-cycles N`,
//! `--graded-cycles N`
//! (0 skips a study), `--band-width W`, `--interior-level L`,
//! `--max-dofs N`, `--doerfler θ` (`dwr`: Dörfler marking of the fraction θ of the estimate
//! instead of error balancing), `--max-level L` (`dwr`: no cell refined beyond level L; the interface's
//! cells stop there and later cycles refine the flow only), `--out DIR`, `--lagged-lu` (reuse LU factorizations as GMRES
//! preconditioners, [`eulerfsi::solver::lagged`]), `--equilibrate` (scale rows and columns
//! before the LU, [`eulerfsi::solver::scaled`]), `--locally-modified` (resolve the interface
//! on cut patches by locally modified patches, [`eulerfsi::ips::modified`]), `--fixed-root`
//! (with it: the cylinder's nodes stay where they are, so the root patches put fluid
//! triangles between bar and cylinder; the default slides the crossed circle edges'
//! midpoints onto the base's corners, `FsiParams::sliding_ids`), `--verbose`
//! (Newton and geometry iterations on stderr), `--multifrontal` (the multifrontal LU,
//! [`eulerfsi::solver::multifrontal`]), `--downstream-columns N` (coarse columns
//! between the cylinder's box and the outflow; the default 22 puts a mesh line on the bar's
//! tip, 21 does not), `--first-refinements N` (global refinements of the bulk; default 2),
//! `--inflow U` (mean inflow `Ū`, default 0.2) and `--gravity g` (on the solid, default 0:
//! with `--inflow 0` a csm-like test of the solid's discretization on the fsi-1 meshes),
//! `--mu-s`, `--lambda-s` (Lamé parameters of the bar, default 5e5, 2e6), `--newton-abs-tol T`
//! (absolute residual at which a frozen-domain Newton solve stops; default 1e-10 — a much
//! stiffer bar needs more, its residual stagnates at a few 1e-9 for μ_s = 5e7).
//! Writes `DIR/{uniform,interface}/record.json` (+ VTU per mesh), `DIR/fsi1_convergence.png`,
//! pictures of the finest solutions, and `DIR/../fsi1.md` (default DIR `docs/results/fsi1`;
//! quick: `output/fsi1_quick`).

use eulerfsi::output::record::{RecordWriter, RunRecord};
use eulerfsi::problems::fsi1::{
    self, reference, Fsi1Refinement, Fsi1Result, Fsi1Solution, Fsi1Study,
};
use eulerfsi::problems::poisson::fitted_rate;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

struct Options {
    quick: bool,
    report_only: bool,
    uniform_cycles: usize,
    interface_cycles: usize,
    dwr_cycles: usize,
    band_cycles: usize,
    /// Meshes of the graded study (the first interface mesh refined uniformly).
    graded_cycles: usize,
    band_width: f64,
    interior_level: u8,
    max_dofs: usize,
    max_level: Option<u8>,
    doerfler: Option<f64>,
    lagged_lu: bool,
    equilibrate: bool,
    locally_modified: bool,
    fixed_root: bool,
    multifrontal: bool,
    verbose: bool,
    downstream_columns: Option<usize>,
    first_refinements: Option<u8>,
    inflow: Option<f64>,
    gravity: Option<f64>,
    mu_s: Option<f64>,
    lambda_s: Option<f64>,
    newton_abs_tol: Option<f64>,
    out: PathBuf,
}

fn parse() -> Result<Options, String> {
    let mut o = Options {
        quick: false,
        report_only: false,
        uniform_cycles: 4,
        interface_cycles: 5,
        dwr_cycles: 8,
        band_cycles: 6,
        graded_cycles: 0,
        band_width: 3.0,
        interior_level: 5,
        max_dofs: 400_000,
        max_level: None,
        doerfler: None,
        lagged_lu: false,
        equilibrate: false,
        locally_modified: false,
        fixed_root: false,
        multifrontal: false,
        verbose: false,
        downstream_columns: None,
        first_refinements: None,
        inflow: None,
        gravity: None,
        mu_s: None,
        lambda_s: None,
        newton_abs_tol: None,
        out: PathBuf::from("docs/results/fsi1"),
    };
    let mut out_given = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = |name: &str| args.next().ok_or_else(|| format!("{name} needs a value"));
        match a.as_str() {
            "--quick" => o.quick = true,
            "--report-only" => o.report_only = true,
            "--lagged-lu" => o.lagged_lu = true,
            "--equilibrate" => o.equilibrate = true,
            "--locally-modified" => o.locally_modified = true,
            "--fixed-root" => o.fixed_root = true,
            "--multifrontal" => o.multifrontal = true,
            "--verbose" => o.verbose = true,
            "--first-refinements" => {
                o.first_refinements = Some(value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?)
            }
            "--downstream-columns" => {
                o.downstream_columns = Some(value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?)
            }
            "--uniform-cycles" => {
                o.uniform_cycles = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?
            }
            "--interface-cycles" => {
                o.interface_cycles = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?
            }
            "--dwr-cycles" => o.dwr_cycles = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?,
            "--band-cycles" => {
                o.band_cycles = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?
            }
            "--graded-cycles" => {
                o.graded_cycles = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?
            }
            "--band-width" => o.band_width = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?,
            "--interior-level" => {
                o.interior_level = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?
            }
            "--inflow" => o.inflow = Some(value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?),
            "--gravity" => o.gravity = Some(value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?),
            "--mu-s" => o.mu_s = Some(value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?),
            "--lambda-s" => o.lambda_s = Some(value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?),
            "--newton-abs-tol" => {
                let t: f64 = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?;
                if !(t.is_finite() && t > 0.0) {
                    return Err(format!("{a}: must be finite and > 0, got {t}"));
                }
                o.newton_abs_tol = Some(t)
            }
            "--doerfler" => {
                let t: f64 = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?;
                if !(t > 0.0 && t <= 1.0) {
                    return Err(format!("{a}: the fraction must be in (0, 1], got {t}"));
                }
                o.doerfler = Some(t)
            }
            "--max-level" => {
                o.max_level = Some(value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?)
            }
            "--max-dofs" => o.max_dofs = value(&a)?.parse().map_err(|e| format!("{a}: {e}"))?,
            "--out" => {
                o.out = PathBuf::from(value(&a)?);
                out_given = true;
            }
            other => return Err(format!("unknown option `{other}`")),
        }
    }
    if o.quick {
        o.uniform_cycles = o.uniform_cycles.min(3);
        o.interface_cycles = o.interface_cycles.min(3);
        o.dwr_cycles = o.dwr_cycles.min(3);
        o.band_cycles = o.band_cycles.min(3);
        o.max_dofs = o.max_dofs.min(60_000);
        if !out_given {
            o.out = PathBuf::from("output/fsi1_quick");
        }
    }
    Ok(o)
}

fn main() {
    let o = match parse() {
        Ok(o) => o,
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(2);
        }
    };
    if let Err(e) = run(&o) {
        eprintln!("error: {e}");
        std::process::exit(1);
    }
}

fn run(o: &Options) -> eulerfsi::Result<()> {
    let mut all: Vec<(&str, Vec<Fsi1Result>)> = Vec::new();
    // Uniform: from the coarsest mesh (the 550k-unknown fifth mesh needs more than the
    // 24 GB of this machine with the default LU ordering: measured, killed at 23.7 GB).
    let first = o.first_refinements.unwrap_or(if o.quick { 1 } else { 2 });
    for (name, refinement, cycles, first, interior) in [
        (
            "uniform",
            Fsi1Refinement::Uniform,
            o.uniform_cycles,
            // The modified patches need two refinements (on the first mesh a patch spans
            // the bar's thickness, see `fsi1 --locally-modified`).
            o.first_refinements
                .unwrap_or(if o.locally_modified { 2 } else { 1 }),
            None,
        ),
        (
            "interface",
            Fsi1Refinement::Interface,
            o.interface_cycles,
            first,
            None,
        ),
        ("dwr", Fsi1Refinement::Dwr, o.dwr_cycles, first, None),
        (
            "graded",
            Fsi1Refinement::Graded,
            o.graded_cycles,
            first,
            None,
        ),
        (
            "band",
            Fsi1Refinement::Interface,
            o.band_cycles,
            first,
            Some(o.interior_level),
        ),
    ] {
        if cycles == 0 || o.report_only {
            // Rebuild plot and report of this study from its stored record (if any).
            let path = o.out.join(name).join("record.json");
            if let Ok(rec) = RunRecord::read(&path) {
                let results = rec
                    .cycles
                    .iter()
                    .map(|c| Fsi1Result {
                        n_dofs: c.n_dofs,
                        h_min: c.h_min,
                        drag: c.values.get("drag").copied().unwrap_or(f64::NAN),
                        drag_boundary: c.values.get("drag_boundary").copied().unwrap_or(f64::NAN),
                        ..Default::default()
                    })
                    .collect();
                all.push((name, results));
            }
            continue;
        }
        let mut study = Fsi1Study {
            refinement,
            cycles,
            max_dofs: o.max_dofs,
            max_level: o.max_level,
            marking: o.doerfler.map_or(Fsi1Study::default().marking, |t| {
                eulerfsi::adapt::marking::Marking::FixedFraction(t)
            }),
            first_refinements: first,
            interior_level: interior,
            band: if interior.is_some() {
                o.band_width
            } else {
                2.0
            },
            ..Default::default()
        };
        if o.lagged_lu {
            study.params.lagged_lu = Some(Default::default());
        }
        study.params.equilibrate = o.equilibrate;
        study.params.fsi.locally_modified = o.locally_modified;
        if o.fixed_root {
            study.params.fsi.sliding_ids.clear();
        }
        study.params.multifrontal = o.multifrontal;
        study.params.newton.verbose = o.verbose;
        study.downstream_columns = o.downstream_columns;
        if let Some(u) = o.inflow {
            study.params.inflow = u;
        }
        if let Some(g) = o.gravity {
            study.params.fsi.gravity = g;
        }
        if let Some(m) = o.mu_s {
            study.params.fsi.mu_s = m;
        }
        if let Some(l) = o.lambda_s {
            study.params.fsi.lambda_s = l;
        }
        if let Some(t) = o.newton_abs_tol {
            study.params.newton.abs_tol = t;
        }
        let mut params = serde_json::Map::new();
        params.insert("study".into(), serde_json::to_value(&study).unwrap());
        let dir = o.out.join(name);
        let mut writer = RecordWriter::create(&dir, "fsi1", params)?;
        println!("== fsi-1, {name} meshes ==");
        println!(
            "{:>9} {:>8} {:>11} {:>11} {:>9} {:>11} {:>11} {:>3} {:>7}",
            "unknowns", "h_min", "drag res", "drag bnd", "lift", "u_x(A)", "u_y(A)", "it", "time"
        );
        let (results, last) = fsi1::run_study(&study, Some(&mut writer), &mut |r| {
            println!(
                "{:>9} {:>8.5} {:>11.5} {:>11.5} {:>9.5} {:>11.4e} {:>11.4e} {:>3} {:>7.1} {}",
                r.n_dofs,
                r.h_min,
                r.drag,
                r.drag_boundary,
                r.lift,
                r.ux_a,
                r.uy_a,
                r.newton_iterations,
                r.t_total,
                r.estimate.map_or(String::new(), |e| format!(
                    "eta {e:.4e} eff {:.3}",
                    e / (reference::DRAG - r.drag)
                ))
            )
        })?;
        if let Some(sol) = last {
            write_pictures(&o.out, name, &sol)?;
        }
        all.push((name, results));
    }
    let studies: Vec<(&str, &[Fsi1Result])> = all.iter().map(|(n, r)| (*n, r.as_slice())).collect();
    let plot = o.out.join("fsi1_convergence.png");
    fsi1::write_convergence_plot(&studies, &plot)?;
    println!("wrote {}", plot.display());
    // The report is named after the output folder: `docs/results/fsi1` → `docs/results/fsi1.md`.
    let stem = o
        .out
        .file_name()
        .map_or("fsi1".to_string(), |n| n.to_string_lossy().into_owned());
    let doc = o
        .out
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!("{stem}.md"));
    let records: Vec<(String, RunRecord)> = all
        .iter()
        .map(|(n, _)| {
            RunRecord::read(&o.out.join(n).join("record.json")).map(|r| (n.to_string(), r))
        })
        .collect::<eulerfsi::Result<_>>()?;
    std::fs::write(&doc, report(&records, &o.out))
        .map_err(|e| eulerfsi::Error::Output(format!("{}: {e}", doc.display())))?;
    println!("wrote {}", doc.display());
    Ok(())
}

fn write_pictures(dir: &Path, name: &str, sol: &Fsi1Solution) -> eulerfsi::Result<()> {
    fsi1::write_pictures(dir, name, sol)
}

/// The Markdown report, generated from the JSON records only.
fn report(records: &[(String, RunRecord)], out: &Path) -> String {
    let mut s = String::new();
    let rel = |v: f64, r: f64| 100.0 * (v - r) / r;
    let _ = writeln!(
        s,
        "# fsi-1 (seed Table 6.2, Fig. 6.3): Fully Eulerian, Q1, non-aligned meshes\n\n\
         Generated by `cargo run --release --example fsi1` from the records in `{}`.\n\
         Reference (BENCHMARKS §2.2): drag {} N/m, lift {} N/m, u_x(A) {:e} m, u_y(A) {:e} m.\n\
         Errors in % of the reference. The bar's long edges y = 0.19, 0.21 are not mesh lines on\n\
         any mesh (lines at y = 0.2 ± k·0.1/2^l); whether its tip x = 0.6 is depends on the\n\
         coarse mesh (given per study).\n\n\
         Why the drag stalls with the cut-cell quadrature and the lift does not see the\n\
         deformation (the flow goes around the hull of the cut cells), and what the locally\n\
         modified patches change: [fsi1_analysis.md](fsi1_analysis.md).\n",
        out.display(),
        reference::DRAG,
        reference::LIFT,
        reference::UX_A,
        reference::UY_A
    );
    let study = |rec: &RunRecord| rec.parameters.get("study").cloned().unwrap_or_default();
    let modified = records
        .iter()
        .any(|(_, r)| study(r)["params"]["fsi"]["locally_modified"] == serde_json::json!(true));
    if modified {
        let _ = writeln!(
            s,
            "**Locally modified patches** (`--locally-modified`, `eulerfsi::ips::modified`, DESIGN §2.6): \
             on every patch the interface crosses once, the crossed edges' midpoints and the centre \
             move onto the interface and the patch is split into eight P1 triangles, each in one \
             phase; the frozen geometry of the geometric fixed point is then continuous in the \
             deformation. The DWR estimator tests the same discrete functions on the same \
             triangles; at the bar's root the crossed cylinder edges' midpoints slide along the \
             circle onto the base's corners (records with `sliding_ids` = [4]; `--fixed-root` leaves \
             them in place). \"of which base\": the solid part of the boundary drag, the bar's \
             stress on its base on the circle: the small difference of the bending stresses of \
             the base's two halves, which the P1 bar resolves poorly on these meshes (the bar's \
             weight alone: base force 72 % off at h_min 0.002, `fsi1_analysis.md`).\n"
        );
    }
    for (name, rec) in records {
        let _ = writeln!(s, "## {name} meshes\n");
        let st = study(rec);
        let _ = writeln!(
            s,
            "Coarse mesh with {} downstream columns{}, {} global refinement(s) of the bulk, \
             {}{}, Q1.\n",
            st["downstream_columns"].as_u64().unwrap_or(22),
            if st["downstream_columns"].as_u64() == Some(21) {
                " (no mesh line on the tip x = 0.6)"
            } else {
                " (a mesh line on the tip x = 0.6)"
            },
            st["first_refinements"].as_u64().unwrap_or(0),
            if st["params"]["fsi"]["locally_modified"] == serde_json::json!(true) {
                "locally modified patches"
            } else {
                "cut-cell quadrature on cut patches"
            },
            st["max_level"].as_u64().map_or(String::new(), |l| format!(
                ", no cell beyond level {l} (`--max-level`: the interface's cells stop there, \
                 later cycles refine where the estimator marks)"
            )) + &match st["marking"]["FixedFraction"].as_f64() {
                Some(t) if name == "dwr" => format!(", Dörfler marking θ = {t} (`--doerfler`)"),
                _ if name == "dwr" => ", error-balancing marking".to_string(),
                _ if name == "graded" => ", a band of 2 cells around cylinder and bar one level \
                     finer (the first interface mesh), then every cell refined once per cycle \
                     (`--graded-cycles`: a uniform refinement of a graded mesh)"
                    .to_string(),
                _ => String::new(),
            }
        );
        let _ = writeln!(
            s,
            "| unknowns | cells | h_min | drag (res.) | err % | drag (bnd.) | err % | of which base | lift (res.) | err % | lift (bnd.) | u_x(A) | u_y(A) | err % | Newton | time [s] | peak MiB |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"
        );
        for c in &rec.cycles {
            let v = |k: &str| c.values.get(k).copied().unwrap_or(f64::NAN);
            let _ = writeln!(
                s,
                "| {} | {} | {:.5} | {:.5} | {:+.3} | {:.5} | {:+.3} | {} | {:.5} | {:+.1} | {:.5} | {:.4e} | {:.4e} | {:+.1} | {} | {:.1} | {} |",
                c.n_dofs,
                c.n_cells,
                c.h_min,
                v("drag"),
                rel(v("drag"), reference::DRAG),
                v("drag_boundary"),
                rel(v("drag_boundary"), reference::DRAG),
                c.values
                    .get("drag_boundary_base")
                    .map_or_else(|| "–".to_string(), |b| format!("{b:.4}")),
                v("lift"),
                rel(v("lift"), reference::LIFT),
                v("lift_boundary"),
                v("ux_a"),
                v("uy_a"),
                rel(v("uy_a"), reference::UY_A),
                c.newton_iterations,
                c.times.get("total").copied().unwrap_or(f64::NAN),
                c.peak_memory_mib
                    .map_or_else(|| "–".to_string(), |m| format!("{m:.0}")),
            );
        }
        if rec.cycles.len() >= 3 {
            let last3 = &rec.cycles[rec.cycles.len() - 3..];
            // Uniform meshes: the order in h_min. Adaptive ones (h_min stops changing once the
            // interface's cells reach their level): the order in N^{-1/2}, which is the order
            // in h on uniform meshes.
            let in_h = last3.windows(2).all(|w| w[1].h_min < 0.9 * w[0].h_min);
            let fit = |k: &str| {
                let pts: Vec<(f64, f64)> = last3
                    .iter()
                    .map(|c| {
                        let v = c.values.get(k).copied().unwrap_or(f64::NAN);
                        let x = if in_h {
                            c.h_min
                        } else {
                            (c.n_dofs as f64).powf(-0.5)
                        };
                        (x, ((v - reference::DRAG) / reference::DRAG).abs())
                    })
                    .collect();
                fitted_rate(&pts)
            };
            let _ = writeln!(
                s,
                "\nFitted order in {} (last three meshes): residual drag **{:.2}**, \
                 boundary drag **{:.2}**.\n",
                if in_h {
                    "h_min"
                } else {
                    "N^{-1/2} (N unknowns)"
                },
                fit("drag"),
                fit("drag_boundary")
            );
        }
        if out.join(format!("{name}_velocity.png")).is_file() {
            let _ = writeln!(
                s,
                "\n![velocity]({0}/{1}_velocity.png)\n![mesh]({0}/{1}_mesh.png)\n![tip]({0}/{1}_tip.png)\n",
                out.file_name().and_then(|f| f.to_str()).unwrap_or("."),
                name
            );
        } else {
            let _ = writeln!(s, "\n(No pictures stored with this record.)\n");
        }
    }
    let _ = writeln!(
        s,
        "## Seed, Table 6.2 (uniform Q1)\n\n| mesh size | unknowns | drag (bnd.) | drag (res.) |\n|---|---|---|---|"
    );
    for (h, n, b, r) in reference::SEED_TABLE {
        let _ = writeln!(s, "| {h} | {n} | {b} | {r} |");
    }
    let _ = writeln!(
        s,
        "\n![drag convergence]({}/fsi1_convergence.png)",
        out.file_name().and_then(|f| f.to_str()).unwrap_or(".")
    );
    s
}
