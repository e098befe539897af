//! Diagnostics of the csm-1 state beyond the bar's end at g = 8 (the "arm" of solid points
//! rising from the contact point, `docs/results/csm1.md`): for sample points there `x`, `u(x)`,
//! `ψ(x) = x − u(x)`, `J = det(I − ∇u)`, whether `ψ(x) ∈ Ŝ`, the distance to the material
//! preimage `φ(ψ(x))` of [`eulerfsi::ips::branch::MaterialBranch`], the connectivity of the
//! solid and cut cells to the clamp, and all preimages of reference points near the tip.
//!
//! Run (solves, then writes the state to `--dump` and analyses it):
//! `cargo run --release --example csm1_arm -- --level 4 --gravity 8 --dump /tmp/g8l4.json`;
//! analyse a stored state: `... -- --load /tmp/g8l4.json`.
use clap::Parser;
use eulerfsi::assembly::norms::{self, PointLocation};
use eulerfsi::fe::locate::PointLocator;
use eulerfsi::fe::{DofHandler, FeQ};
use eulerfsi::ips::branch::{preimage, MaterialBranch};
use eulerfsi::ips::reference_solid::turek_hron_bar;
use eulerfsi::ips::ReferenceSolid;
use eulerfsi::mesh::{CellId, QuadMesh};
use eulerfsi::output::pictures::cell_affiliation;
use eulerfsi::physics::fully_eulerian::{N_FIELDS, UX, UY};
use eulerfsi::problems::csm::{self, CsmParams};

#[derive(Parser, Debug)]
struct Args {
    #[arg(long, default_value_t = 8.0)]
    gravity: f64,
    #[arg(long, default_value_t = 4)]
    level: u8,
    #[arg(long)]
    dump: Option<String>,
    #[arg(long)]
    load: Option<String>,
    /// Analysis window `x0,x1,y0,y1`.
    #[arg(long, value_delimiter = ',', default_value = "0.48,0.62,0.0,0.09")]
    window: Vec<f64>,
    /// Sample spacing of the ASCII map.
    #[arg(long, default_value_t = 0.002)]
    step: f64,
}

#[derive(serde::Serialize, serde::Deserialize)]
struct Dump {
    cells: Vec<[u32; 4]>,
    x: Vec<f64>,
}

fn rebuild(cells: &[[u32; 4]]) -> QuadMesh {
    use std::collections::HashSet;
    let target: HashSet<CellId> = cells
        .iter()
        .map(|c| CellId {
            root: c[0],
            level: c[1] as u8,
            ix: c[2],
            iy: c[3],
        })
        .collect();
    let mut ancestors = HashSet::new();
    for c in &target {
        let mut a = *c;
        while a.level > 0 {
            a = a.parent();
            ancestors.insert(a);
        }
    }
    let mut mesh = QuadMesh::new(csm::coarse_mesh(), 1).unwrap();
    loop {
        let flags: Vec<bool> = mesh.cells().iter().map(|c| ancestors.contains(c)).collect();
        if !flags.iter().any(|&f| f) {
            return mesh;
        }
        mesh = mesh.refine(&flags).unwrap().0;
    }
}

fn main() {
    let args = Args::parse();
    let (mesh, x) = if let Some(path) = &args.load {
        let d: Dump = serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        let mesh = rebuild(&d.cells);
        assert_eq!(mesh.n_active_cells(), d.cells.len(), "mesh not rebuilt");
        for (c, s) in mesh.cells().iter().zip(&d.cells) {
            assert_eq!(
                [c.root, c.level as u32, c.ix, c.iy],
                *s,
                "cell order differs"
            );
        }
        (mesh, d.x)
    } else {
        let mut p = CsmParams {
            gravity: args.gravity,
            target_level: args.level,
            element: FeQ::Q2,
            ..Default::default()
        };
        p.fsi.solid_det_min = 0.8;
        let pt = &mut p.pseudo_time;
        pt.ramp_time = 10.0;
        pt.settings.k_max = 0.5;
        pt.settings.max_steps = 150;
        pt.remesh_every = 2;
        let t = std::time::Instant::now();
        let (r, sol) = csm::solve_pseudo_time(&p, &mut |s| {
            eprintln!("t={:.3} tip={:?}", s.t, s.monitor);
        })
        .unwrap();
        eprintln!(
            "u(A) = ({:.3}, {:.3})e-3 x_A = {:?}, stationary {}, {} steps, {:.0} s",
            r.ux_a * 1e3,
            r.uy_a * 1e3,
            r.x_a,
            r.stationary,
            r.steps.len(),
            t.elapsed().as_secs_f64()
        );
        if let Some(path) = &args.dump {
            let d = Dump {
                cells: sol
                    .mesh
                    .cells()
                    .iter()
                    .map(|c| [c.root, c.level as u32, c.ix, c.iy])
                    .collect(),
                x: sol.x.clone(),
            };
            std::fs::write(path, serde_json::to_string(&d).unwrap()).unwrap();
        }
        (sol.mesh, sol.x)
    };
    analyse(&args, &mesh, &x);
}

fn analyse(args: &Args, mesh: &QuadMesh, x: &[f64]) {
    let dofs = DofHandler::new(mesh, FeQ::Q2, N_FIELDS);
    let bar = turek_hron_bar();
    let loc = PointLocator::new(mesh, &dofs);
    let eval_at = |at: &PointLocation| {
        let (ux, gx) = norms::evaluate(&dofs, x, UX, at);
        let (uy, gy) = norms::evaluate(&dofs, x, UY, at);
        ([ux, uy], [gx, gy])
    };
    let eval = |p: [f64; 2]| loc.locate(p).map(|at| eval_at(&at));
    let jac = |g: [[f64; 2]; 2]| (1.0 - g[0][0]) * (1.0 - g[1][1]) - g[0][1] * g[1][0];
    let h_min = mesh.h_min();
    println!("h_min = {h_min:.4}, unknowns {}", dofs.n_dofs());
    // Step 1: the material branch φ by continuation from the clamp.
    let n0 = (0.35 / (0.5 * h_min)).ceil() as usize;
    let n1 = (0.02 / (0.5 * h_min)).ceil() as usize;
    let t = std::time::Instant::now();
    let branch = MaterialBranch::by_continuation([0.25, 0.19], [0.6, 0.21], [n0, n1], h_min, &eval);
    println!(
        "branch grid {n0} x {n1}: {} unknown, {:.3} s; φ(A) = {:?}, φ(0.6, 0.19) = {:?}, φ(0.6, 0.21) = {:?}",
        branch.n_unknown(),
        t.elapsed().as_secs_f64(),
        branch.forward([0.6, 0.2]),
        branch.forward([0.6, 0.19]),
        branch.forward([0.6, 0.21])
    );
    // Step 2: ASCII map of the window: '#' ψ ∈ Ŝ, J ok and on the branch; 'A' ψ ∈ Ŝ, J ok, off
    // the branch; 'j' ψ ∈ Ŝ but J outside [0.8, 1.25]; '.' fluid; ' ' outside the mesh.
    let w = &args.window;
    let (nx, ny) = (
        ((w[1] - w[0]) / args.step).round() as usize,
        ((w[3] - w[2]) / args.step).round() as usize,
    );
    let mut off_branch = Vec::new();
    let mut guarded = Vec::new();
    println!(
        "map x {}..{}, y {}..{} (top row y max), step {}",
        w[0], w[1], w[2], w[3], args.step
    );
    for jy in (0..=ny).rev() {
        let mut line = String::new();
        for ix in 0..=nx {
            let p = [w[0] + ix as f64 * args.step, w[2] + jy as f64 * args.step];
            let c = match eval(p) {
                None => ' ',
                Some((u, g)) => {
                    let r = [p[0] - u[0], p[1] - u[1]];
                    let jj = jac(g);
                    if !bar.contains(r) {
                        '.'
                    } else if !(0.8..=1.25).contains(&jj) {
                        guarded.push((p, u, r, jj, branch.distance(p, r)));
                        'j'
                    } else if branch.admits(p, r) {
                        '#'
                    } else {
                        off_branch.push((p, u, r, jj, branch.distance(p, r)));
                        'A'
                    }
                }
            };
            line.push(c);
        }
        println!("{:7.4} {line}", w[2] + jy as f64 * args.step);
    }
    println!(
        "{} sample points off the material branch (ψ ∈ Ŝ, J ok):",
        off_branch.len()
    );
    for (p, u, r, jj, d) in off_branch.iter().step_by((off_branch.len() / 25).max(1)) {
        let fw = branch.forward(*r).unwrap();
        println!(
            "  x = ({:.4}, {:.4}) u = ({:.4}, {:.4}) ψ = ({:.4}, {:.4}) J = {jj:.3}  φ(ψ) = ({:.4}, {:.4}) |x − φ(ψ)| = {:.4}",
            p[0], p[1], u[0], u[1], r[0], r[1], fw[0], fw[1], d.unwrap()
        );
    }
    println!(
        "{} sample points with ψ ∈ Ŝ but J outside [0.8, 1.25] ('j'):",
        guarded.len()
    );
    if !guarded.is_empty() {
        let jmin = guarded.iter().map(|g| g.3).fold(f64::INFINITY, f64::min);
        let jmax = guarded
            .iter()
            .map(|g| g.3)
            .fold(f64::NEG_INFINITY, f64::max);
        let (mut r0, mut r1) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for g in &guarded {
            for d in 0..2 {
                r0[d] = r0[d].min(g.2[d]);
                r1[d] = r1[d].max(g.2[d]);
            }
        }
        println!(
            "  J in [{jmin:.3}, {jmax:.3}], ψ in ({:.4}, {:.4})..({:.4}, {:.4})",
            r0[0], r0[1], r1[0], r1[1]
        );
    }
    for (p, u, r, jj, d) in guarded.iter().step_by((guarded.len() / 12).max(1)) {
        // Every preimage of ψ(p), from a grid of starts.
        let mut sols: Vec<[f64; 2]> = Vec::new();
        for i in 0..=40 {
            for j in 0..=30 {
                let s = [0.3 + 0.35 * i as f64 / 40.0, 0.25 * j as f64 / 30.0];
                if let Ok((q, _)) = preimage(*r, s, &eval) {
                    if !sols.iter().any(|z| (z[0] - q[0]).hypot(z[1] - q[1]) < 1e-7) {
                        sols.push(q);
                    }
                }
            }
        }
        println!(
            "  x = ({:.4}, {:.4}) u = ({:.4}, {:.4}) ψ = ({:.4}, {:.4}) J = {jj:.3} |x − φ(ψ)| = {:?}; preimages of ψ: {:?}",
            p[0], p[1], u[0], u[1], r[0], r[1], d,
            sols.iter().map(|q| [(q[0] * 1e4).round() / 1e4, (q[1] * 1e4).round() / 1e4]).collect::<Vec<_>>()
        );
    }
    // Step 3: connectivity of solid and cut cells (5×5 samples per cell) to the clamp.
    let aff = cell_affiliation(&dofs, x, &bar, UX);
    let boxes: Vec<([f64; 2], [f64; 2])> = (0..aff.len())
        .map(|i| {
            let v = mesh.cell_vertices(i);
            let mut lo = [f64::INFINITY; 2];
            let mut hi = [f64::NEG_INFINITY; 2];
            for q in v {
                for d in 0..2 {
                    lo[d] = lo[d].min(q[d]);
                    hi[d] = hi[d].max(q[d]);
                }
            }
            (lo, hi)
        })
        .collect();
    let nonfluid: Vec<usize> = (0..aff.len()).filter(|&i| aff[i] != Some(false)).collect();
    let touch = |a: usize, b: usize| {
        let (la, ha) = boxes[a];
        let (lb, hb) = boxes[b];
        let e = 1e-9;
        // Share an edge (overlap of positive length in one direction), not only a corner.
        let ox = ha[0].min(hb[0]) - la[0].max(lb[0]);
        let oy = ha[1].min(hb[1]) - la[1].max(lb[1]);
        (ox > e && oy > -e) || (oy > e && ox > -e)
    };
    let mut comp = vec![usize::MAX; aff.len()];
    let mut n_comp = 0;
    for &s in &nonfluid {
        if comp[s] != usize::MAX {
            continue;
        }
        let mut stack = vec![s];
        comp[s] = n_comp;
        while let Some(a) = stack.pop() {
            for &b in &nonfluid {
                if comp[b] == usize::MAX && touch(a, b) {
                    comp[b] = n_comp;
                    stack.push(b);
                }
            }
        }
        n_comp += 1;
    }
    println!(
        "{} solid/cut cells in {n_comp} edge-connected components",
        nonfluid.len()
    );
    for c in 0..n_comp {
        let cells: Vec<usize> = nonfluid.iter().copied().filter(|&i| comp[i] == c).collect();
        let (lo, hi) = cells.iter().fold(
            ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]),
            |(lo, hi), &i| {
                (
                    [lo[0].min(boxes[i].0[0]), lo[1].min(boxes[i].0[1])],
                    [hi[0].max(boxes[i].1[0]), hi[1].max(boxes[i].1[1])],
                )
            },
        );
        let n_solid = cells.iter().filter(|&&i| aff[i] == Some(true)).count();
        println!(
            "  component {c}: {} cells ({n_solid} solid), box ({:.4}, {:.4})..({:.4}, {:.4})",
            cells.len(),
            lo[0],
            lo[1],
            hi[0],
            hi[1]
        );
    }
    // Step 4: every preimage of reference points near the tip, from a grid of starts.
    for a in [
        [0.6, 0.2],
        [0.6, 0.19],
        [0.6, 0.21],
        [0.58, 0.2],
        [0.55, 0.2],
        [0.5, 0.2],
    ] {
        let mut sols: Vec<[f64; 2]> = Vec::new();
        for i in 0..=40 {
            for j in 0..=30 {
                let s = [0.3 + 0.35 * i as f64 / 40.0, 0.0 + 0.25 * j as f64 / 30.0];
                if let Ok((p, _)) = preimage(a, s, &eval) {
                    if !sols.iter().any(|q| (q[0] - p[0]).hypot(q[1] - p[1]) < 1e-7) {
                        sols.push(p);
                    }
                }
            }
        }
        println!("preimages of X̂ = {a:?}:");
        for p in sols {
            let (u, g) = eval(p).unwrap();
            println!(
                "  x = ({:.5}, {:.5}) u = ({:.3}, {:.3})e-3 J = {:.3} ∇u = {:.3?}; |x − φ(X̂)| = {:?}",
                p[0],
                p[1],
                u[0] * 1e3,
                u[1] * 1e3,
                jac(g),
                g,
                branch.distance(p, a)
            );
        }
    }
    // Step 5: the forward images of the reference tip edge by the pictures' fixed point
    // (x ← X̂ + u(x), 30 iterations from X̂) and their residuals.
    println!("picture outline (fixed point from X̂) vs continuation along the tip edge:");
    for k in 0..=4 {
        let a = [0.6, 0.19 + 0.005 * k as f64];
        let mut y = a;
        for _ in 0..30 {
            match eval(y) {
                Some((u, _)) => y = [a[0] + u[0], a[1] + u[1]],
                None => break,
            }
        }
        let res = eval(y).map(|(u, _)| (y[0] - u[0] - a[0]).hypot(y[1] - u[1] - a[1]));
        println!(
            "  X̂ = ({:.3}, {:.3}): fixed point y = ({:.4}, {:.4}) residual {:?}; φ = {:?}",
            a[0],
            a[1],
            y[0],
            y[1],
            res,
            branch.forward(a)
        );
    }
    // Step 6: u on the bottom wall under the bar's end (Dirichlet u = 0 there or not).
    println!("u on the bottom wall y = 0:");
    for k in 0..=7 {
        let p = [0.46 + 0.02 * k as f64, 0.0];
        if let Some((u, g)) = eval(p) {
            let r = [p[0] - u[0], p[1] - u[1]];
            println!(
                "  x = {:.3}: u = ({:.3}, {:.3})e-3, ψ = ({:.4}, {:.4}) in Ŝ {}, J = {:.3}",
                p[0],
                u[0] * 1e3,
                u[1] * 1e3,
                r[0],
                r[1],
                bar.contains(r),
                jac(g)
            );
        }
    }
    let _: &dyn ReferenceSolid = &bar;
}
