//! # Poisson convergence: the verification of mesh, elements, constraints and solver
//!
//! Solves `-Δu = f` with the manufactured solution `u = sin(πx)cos(πy) + x²y` on
//! (a) uniform meshes of the unit square, (b) a randomly refined hanging-node mesh of the unit
//! square refined globally, (c) the DFG channel with its curved hole, for Q1 and Q2, and prints
//! and writes the L2 and H1 errors with their rates (JSON and a PNG plot).
//!
//! Run: `cargo run --release --example poisson_convergence [-- OUTPUT_DIR]`
//! (default `output/poisson_convergence`).

use eulerfsi::fe::FeQ;
use eulerfsi::mesh::{coarse, QuadMesh};
use eulerfsi::output::plot::{write_line_plot, LinePlot, Series, SeriesStyle};
use eulerfsi::problems::poisson::{fitted_rate, solve};
use std::sync::Arc;

fn main() -> eulerfsi::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "output/poisson_convergence".into());
    std::fs::create_dir_all(&dir).map_err(|e| eulerfsi::Error::io(&dir, e))?;
    // Step 1: the three mesh families.
    let square = Arc::new(coarse::rectangle([0.0, 0.0], [1.0, 1.0], 2, 2)?);
    let channel = Arc::new(coarse::channel_with_hole(2.2, 0.41, [0.2, 0.2], 0.05)?);
    let mut random = QuadMesh::new(square.clone(), 1)?;
    let mut state = 7u64;
    for _ in 0..3 {
        let flags: Vec<bool> = (0..random.n_active_cells())
            .map(|_| {
                state = state
                    .wrapping_mul(6364136223846793005)
                    .wrapping_add(1442695040888963407);
                (state >> 11) as f64 / (1u64 << 53) as f64 > 0.7
            })
            .collect();
        random = random.refine(&flags)?.0;
    }
    let families = [
        ("uniform square", QuadMesh::new(square, 1)?),
        ("random hanging-node square", random),
        ("DFG channel", QuadMesh::new(channel, 1)?),
    ];
    let mut json = Vec::new();
    let mut series = Vec::new();
    // Step 2: solve on global refinements of each family, for each element.
    for (name, base) in &families {
        for fe in [FeQ::Q1, FeQ::Q2] {
            let n = if fe == FeQ::Q1 { 5 } else { 4 };
            println!("\n{name}, {fe:?}");
            println!(
                "{:>9} {:>8} {:>11} {:>6} {:>11} {:>6}",
                "dofs", "hanging", "L2", "rate", "H1", "rate"
            );
            let mut mesh = base.clone();
            let mut rows: Vec<(usize, f64, f64)> = Vec::new();
            for k in 0..n {
                if k > 0 {
                    mesh = mesh.refine(&vec![true; mesh.n_active_cells()])?.0;
                }
                let (run, _, _) = solve(&mesh, fe)?;
                let rate = |prev: Option<f64>, now: f64| prev.map(|p| (p / now).log2());
                let (rl2, rh1) = match rows.last() {
                    Some(&(_, l2, h1)) => (rate(Some(l2), run.l2), rate(Some(h1), run.h1)),
                    None => (None, None),
                };
                let fmt = |r: Option<f64>| r.map_or("   -  ".to_string(), |r| format!("{r:6.3}"));
                println!(
                    "{:9} {:8} {:11.3e} {} {:11.3e} {}",
                    run.n_dofs,
                    run.n_hanging,
                    run.l2,
                    fmt(rl2),
                    run.h1,
                    fmt(rh1)
                );
                rows.push((run.n_dofs, run.l2, run.h1));
                json.push(serde_json::json!({
                    "family": name, "element": format!("{fe:?}"), "refinement": k,
                    "n_dofs": run.n_dofs, "n_hanging": run.n_hanging, "h_max": run.h_max,
                    "l2": run.l2, "h1": run.h1, "area": run.area,
                }));
            }
            let h: Vec<f64> = (0..n).map(|k| 0.5f64.powi(k as i32)).collect();
            let fit = |e: &dyn Fn(&(usize, f64, f64)) -> f64| {
                fitted_rate(&(n - 3..n).map(|k| (h[k], e(&rows[k]))).collect::<Vec<_>>())
            };
            println!(
                "fitted rates (last three meshes): L2 {:.3}, H1 {:.3}",
                fit(&|r| r.1),
                fit(&|r| r.2)
            );
            for (label, idx) in [("L2", 1), ("H1", 2)] {
                series.push(Series {
                    label: format!("{name}, {fe:?}, {label}"),
                    points: rows
                        .iter()
                        .map(|r| (r.0 as f64, if idx == 1 { r.1 } else { r.2 }))
                        .collect(),
                    style: SeriesStyle::LinePoints,
                });
            }
        }
    }
    // Step 3: output.
    let path = std::path::Path::new(&dir);
    std::fs::write(
        path.join("poisson_convergence.json"),
        serde_json::to_string_pretty(&json).unwrap(),
    )
    .map_err(|e| eulerfsi::Error::io(path, e))?;
    write_line_plot(
        &path.join("poisson_convergence.png"),
        &LinePlot {
            title: "Poisson, manufactured solution: errors against unknowns".into(),
            x_label: "unknowns".into(),
            y_label: "error".into(),
            log_x: true,
            log_y: true,
            series,
            reference_slopes: vec![
                (-0.5, "O(h)".into()),
                (-1.0, "O(h^2)".into()),
                (-1.5, "O(h^3)".into()),
            ],
            ..Default::default()
        },
        (1000, 750),
    )?;
    println!("\nwrote {dir}/poisson_convergence.json and .png");
    Ok(())
}
