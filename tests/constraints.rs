//! Hanging-node constraints: the finite element interpolant is continuous across every hanging
//! edge, and bilinear (Q1) / biquadratic (Q2) functions are reproduced exactly on randomly
//! refined meshes.

use eulerfsi::assembly::norms;
use eulerfsi::fe::{values, AffineConstraints, DofHandler, FeQ};
use eulerfsi::mesh::{coarse, QuadMesh};
use std::sync::Arc;

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn random_mesh(cm: Arc<coarse::CoarseMesh>, seed: u64) -> QuadMesh {
    let mut rng = Lcg(seed);
    let mut m = QuadMesh::new(cm, 1).unwrap();
    for _ in 0..4 {
        let flags: Vec<bool> = (0..m.n_active_cells()).map(|_| rng.next() < 0.25).collect();
        m = m.refine(&flags).unwrap().0;
    }
    m.check_invariants().unwrap();
    m
}

/// Nodal interpolant of `g` with hanging values set by the constraints.
fn interpolate(dofs: &DofHandler, g: impl Fn([f64; 2]) -> f64) -> Vec<f64> {
    let mut x: Vec<f64> = dofs.node_points().iter().map(|&p| g(p)).collect();
    let mut c = AffineConstraints::hanging_nodes(dofs);
    c.close();
    c.distribute(&mut x);
    x
}

/// Value of the FE function at `p` seen from every patch containing `p`.
fn values_at(dofs: &DofHandler, x: &[f64], p: [f64; 2]) -> Vec<f64> {
    (0..dofs.n_patches())
        .filter_map(|k| {
            let nodes = dofs.patch_points(k);
            let (lo, hi) = nodes
                .iter()
                .fold(([f64::MAX; 2], [f64::MIN; 2]), |(lo, hi), n| {
                    (
                        [lo[0].min(n[0]), lo[1].min(n[1])],
                        [hi[0].max(n[0]), hi[1].max(n[1])],
                    )
                });
            let pad = 1e-6;
            if p[0] < lo[0] - pad || p[0] > hi[0] + pad || p[1] < lo[1] - pad || p[1] > hi[1] + pad
            {
                return None;
            }
            values::inverse_map(dofs.fe(), &nodes, p).map(|r| {
                norms::evaluate(
                    dofs,
                    x,
                    0,
                    &norms::PointLocation {
                        patch: k,
                        reference: r,
                    },
                )
                .0
            })
        })
        .collect()
}

#[test]
fn interpolant_is_continuous_across_hanging_edges() {
    let g = |p: [f64; 2]| (3.0 * p[0]).sin() * (2.0 * p[1]).exp() + p[0] * p[1] * p[1];
    for cm in [
        Arc::new(coarse::rectangle([0.0, 0.0], [1.0, 1.0], 2, 2).unwrap()),
        Arc::new(coarse::channel_with_hole(1.0, 0.41, [0.2, 0.2], 0.05).unwrap()),
    ] {
        let mesh = random_mesh(cm, 3);
        for fe in [FeQ::Q1, FeQ::Q2] {
            let dofs = DofHandler::new(&mesh, fe, 1);
            assert!(dofs.hanging_nodes().len() > 20);
            let x = interpolate(&dofs, g);
            let mut worst = 0.0f64;
            let mut n_checked = 0;
            for h in dofs.hanging_nodes() {
                // Points along the coarse edge through the hanging node: between the hanging node
                // and each of its first and last masters.
                let ph = dofs.node_point(h.node);
                for m in [h.masters[0].0, h.masters[h.masters.len() - 1].0] {
                    let pm = dofs.node_point(m);
                    for t in [0.13, 0.5, 0.77] {
                        let p = [ph[0] + t * (pm[0] - ph[0]), ph[1] + t * (pm[1] - ph[1])];
                        let v = values_at(&dofs, &x, p);
                        if v.len() >= 2 {
                            n_checked += 1;
                            let (lo, hi) = v
                                .iter()
                                .fold((f64::MAX, f64::MIN), |(a, b), &c| (a.min(c), b.max(c)));
                            worst = worst.max(hi - lo);
                        }
                    }
                }
            }
            eprintln!("{fe:?}: {n_checked} points on hanging edges, max jump {worst:.2e}");
            assert!(n_checked > 20);
            assert!(worst < 1e-13, "{fe:?}: jump {worst}");
        }
    }
}

#[test]
fn polynomials_are_reproduced_on_random_meshes() {
    let mesh = random_mesh(
        Arc::new(coarse::rectangle([0.0, 0.0], [2.0, 1.0], 2, 1).unwrap()),
        5,
    );
    let bilinear = |p: [f64; 2]| 1.0 + 2.0 * p[0] - 3.0 * p[1] + 0.5 * p[0] * p[1];
    let biquadratic = |p: [f64; 2]| {
        bilinear(p) + p[0] * p[0] * p[1] * p[1] - p[1] * p[1] + 0.3 * p[0] * p[0] * p[1]
    };
    for (fe, g) in [
        (FeQ::Q1, &bilinear as &(dyn Fn([f64; 2]) -> f64 + Sync)),
        (FeQ::Q2, &biquadratic),
    ] {
        let dofs = DofHandler::new(&mesh, fe, 1);
        let x = interpolate(&dofs, g);
        // Hanging values from the constraints equal the function itself.
        for h in dofs.hanging_nodes() {
            assert!((x[h.node] - g(dofs.node_point(h.node))).abs() < 1e-13);
        }
        let e = norms::errors(&dofs, &x, 0, |p| (g(p), [0.0, 0.0]), 4);
        assert!(e.l2 < 1e-13, "{fe:?}: L2 error {}", e.l2);
    }
}
