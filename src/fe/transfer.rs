//! Transfer of finite element functions between meshes of the same coarse mesh.
//!
//! Every new node is located in an old active cell through the quadtree addresses (no
//! geometric search): starting from a new cell containing the node, its ancestors are looked up
//! among the old active cells; if the old mesh is finer there (coarsening), the descendant
//! containing the node is taken. The old FE function is then evaluated at the node's reference
//! coordinates in the old patch (exact integer arithmetic), which is the usual prolongation for
//! nested meshes. Hanging values of the new function come from the new constraints.

use super::dofs::DofHandler;
use super::N_NODES;
use crate::mesh::{CellId, QuadMesh};
use rustc_hash::FxHashMap;

/// Evaluates the old FE function `x_old` (all fields, constraints distributed) at the nodes of
/// `new_dofs`. Both dof handlers must use the same element and number of fields.
///
/// # Panics
/// If the meshes do not share the coarse mesh or the dof handlers differ in fields.
pub fn interpolate(
    old_mesh: &QuadMesh,
    old_dofs: &DofHandler,
    x_old: &[f64],
    new_mesh: &QuadMesh,
    new_dofs: &DofHandler,
) -> Vec<f64> {
    assert_eq!(old_dofs.n_fields(), new_dofs.n_fields());
    assert!(
        std::sync::Arc::ptr_eq(old_mesh.coarse(), new_mesh.coarse())
            || old_mesh.coarse().n_cells() == new_mesh.coarse().n_cells()
    );
    let nf = new_dofs.n_fields();
    let fe = old_dofs.fe();
    let index: FxHashMap<CellId, usize> = old_mesh
        .cells()
        .iter()
        .enumerate()
        .map(|(i, c)| (*c, i))
        .collect();
    let mut x = vec![0.0; new_dofs.n_dofs()];
    let mut done = vec![false; new_dofs.n_nodes()];
    for p in 0..new_mesh.n_patches() {
        let parent = new_mesh.patch(p);
        let nodes = new_dofs.patch_nodes(p);
        for b in 0..3u64 {
            for a in 0..3u64 {
                let node = nodes[(a + 3 * b) as usize];
                if done[node] {
                    continue;
                }
                done[node] = true;
                // The node in root integer coordinates, and a child of `parent` containing it.
                let (nx, ny) = parent.sub_point(a, b, 1);
                let child = parent.child((a.min(1) + 2 * b.min(1)) as usize);
                let old_cell = find_old_cell(&index, child, nx, ny);
                let oc = old_mesh.cells()[old_cell];
                let op = old_cell / 4;
                let opar = oc.parent();
                // Reference coordinates of the node in the old patch.
                let (x0, y0) = opar.sub_point(0, 0, 0);
                let (x1, _) = opar.sub_point(1, 0, 0);
                let size = (x1 - x0) as f64;
                let r = [
                    (nx as f64 - x0 as f64) / size,
                    (ny as f64 - y0 as f64) / size,
                ];
                let (v, _) = fe.shape(r);
                let on = old_dofs.patch_nodes(op);
                for f in 0..nf {
                    let mut s = 0.0;
                    for k in 0..N_NODES {
                        s += v[k] * x_old[on[k] * nf + f];
                    }
                    x[node * nf + f] = s;
                }
            }
        }
    }
    x
}

/// The old active cell containing the point `(nx, ny)` (root integer coordinates), starting
/// from a new cell `c` that contains it.
fn find_old_cell(index: &FxHashMap<CellId, usize>, c: CellId, nx: u64, ny: u64) -> usize {
    // Ancestors (refinement case and unchanged cells).
    let mut a = c;
    loop {
        if let Some(&i) = index.get(&a) {
            return i;
        }
        if a.level == 0 {
            break;
        }
        a = a.parent();
    }
    // Descendants (coarsening case): walk down towards the point.
    let mut d = c;
    loop {
        let (x0, y0) = d.sub_point(0, 0, 0);
        let (xm, ym) = d.sub_point(1, 1, 1);
        let k = (nx >= xm && xm > x0) as usize + 2 * (ny >= ym && ym > y0) as usize;
        d = d.child(k.min(3));
        if let Some(&i) = index.get(&d) {
            return i;
        }
        assert!(
            d.level < crate::mesh::forest::MAX_LEVEL,
            "node not found in the old mesh"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fe::{AffineConstraints, FeQ};
    use crate::mesh::coarse;
    use std::sync::Arc;

    #[test]
    fn transfer_reproduces_polynomials_under_refinement() {
        let cm = Arc::new(coarse::rectangle([0.0, 0.0], [2.0, 1.0], 2, 1).unwrap());
        let m0 = QuadMesh::new(cm, 2).unwrap();
        let flags: Vec<bool> = (0..m0.n_active_cells()).map(|i| i % 7 == 0).collect();
        let (m1, _) = m0.refine(&flags).unwrap();
        for (fe, g) in [
            (
                FeQ::Q1,
                (|p: [f64; 2]| 1.0 + p[0] - 2.0 * p[1] + 0.5 * p[0] * p[1]) as fn([f64; 2]) -> f64,
            ),
            (FeQ::Q2, |p: [f64; 2]| {
                1.0 + p[0] * p[0] - p[1] * p[0] * p[1] * p[0] + p[1]
            }),
        ] {
            let d0 = DofHandler::new(&m0, fe, 2);
            let d1 = DofHandler::new(&m1, fe, 2);
            let mut x0 = vec![0.0; d0.n_dofs()];
            for n in 0..d0.n_nodes() {
                x0[2 * n] = g(d0.node_point(n));
                x0[2 * n + 1] = -g(d0.node_point(n));
            }
            let x1 = interpolate(&m0, &d0, &x0, &m1, &d1);
            for n in 0..d1.n_nodes() {
                let e = g(d1.node_point(n));
                assert!(
                    (x1[2 * n] - e).abs() < 1e-12 && (x1[2 * n + 1] + e).abs() < 1e-12,
                    "{fe:?}"
                );
            }
            // And back (the new mesh is finer everywhere it differs: interpolation onto the
            // coarser mesh through the descendant search).
            let mut c1 = AffineConstraints::hanging_nodes(&d1);
            c1.close();
            let mut x1c = x1.clone();
            c1.distribute(&mut x1c);
            let x0b = interpolate(&m1, &d1, &x1c, &m0, &d0);
            for (a, b) in x0b.iter().zip(&x0) {
                assert!((a - b).abs() < 1e-12);
            }
        }
    }
}
