//! Fast point location on quadtree meshes: physical point → patch and reference coordinates.
//!
//! The point is first mapped back to a root's reference square (inverting the root's exact
//! transfinite map by Newton's method; roots are filtered by bounding boxes), then the active
//! cell containing it is found by walking the levels in a hash of the active cells, and finally
//! the isoparametric map of that cell's patch is inverted. Cost: a few hash lookups per point,
//! so the old solution can be evaluated at every quadrature point of a time step (the transfer
//! along the Initial Point Set map, seed §6.3).

use super::dofs::DofHandler;
use super::element::FeQ;
use super::values::inverse_map;
use crate::assembly::norms::PointLocation;
use crate::mesh::forest::MAX_LEVEL;
use crate::mesh::{CellId, QuadMesh};
use rustc_hash::FxHashMap;

/// Locates points in one mesh.
pub struct PointLocator<'a> {
    mesh: &'a QuadMesh,
    dofs: &'a DofHandler,
    cells: FxHashMap<CellId, usize>,
    root_boxes: Vec<([f64; 2], [f64; 2])>,
    levels: (u8, u8),
    /// The element evaluating each field (see [`Self::with_evaluation`]).
    evaluation: Vec<FeQ>,
    /// Patches evaluated by the dof handler's element whatever [`Self::evaluation`] says
    /// (empty: none; [`Self::with_native_patches`]).
    native: Vec<bool>,
}

impl<'a> PointLocator<'a> {
    /// Prepares the lookup tables for `mesh` with its dof handler.
    pub fn new(mesh: &'a QuadMesh, dofs: &'a DofHandler) -> Self {
        let cells = mesh
            .cells()
            .iter()
            .enumerate()
            .map(|(i, c)| (*c, i))
            .collect();
        let cm = mesh.coarse();
        let root_boxes = (0..cm.n_cells())
            .map(|r| {
                let mut lo = [f64::INFINITY; 2];
                let mut hi = [f64::NEG_INFINITY; 2];
                // Sample the boundary of the root (edges may be arcs).
                for k in 0..=16 {
                    let t = k as f64 / 16.0;
                    for p in [
                        cm.map_point(r, t, 0.0),
                        cm.map_point(r, t, 1.0),
                        cm.map_point(r, 0.0, t),
                        cm.map_point(r, 1.0, t),
                    ] {
                        for d in 0..2 {
                            lo[d] = lo[d].min(p[d]);
                            hi[d] = hi[d].max(p[d]);
                        }
                    }
                }
                let pad = 1e-3 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
                ([lo[0] - pad, lo[1] - pad], [hi[0] + pad, hi[1] + pad])
            })
            .collect();
        Self {
            mesh,
            dofs,
            cells,
            root_boxes,
            levels: mesh.level_range(),
            evaluation: vec![dofs.fe(); dofs.n_fields()],
            native: Vec::new(),
        }
    }

    /// Evaluate fields ([`Self::evaluate_into`], [`Self::gradient_into`]) with the shape
    /// functions of `fe` on the patch's nine nodes instead of the dof handler's element: with
    /// [`FeQ::Q2`] on Q1 fields, the patch's biquadratic interpolant of the nodal values (a
    /// higher-order reconstruction; it reproduces quadratics, Q1 only linears).
    pub fn with_evaluation(mut self, fe: FeQ) -> Self {
        self.evaluation.fill(fe);
        self
    }

    /// [`Self::with_evaluation`] for the listed fields only.
    pub fn with_field_evaluation(mut self, fields: &[usize], fe: FeQ) -> Self {
        for &f in fields {
            self.evaluation[f] = fe;
        }
        self
    }

    /// Evaluate on the patches with `native[p]` by the dof handler's element (e.g. the patches
    /// an interface cuts, where a biquadratic interpolant of kinked fields overshoots).
    pub fn with_native_patches(mut self, native: Vec<bool>) -> Self {
        self.native = native;
        self
    }

    /// The element evaluating field `f` at a point of patch `p`.
    fn element(&self, f: usize, p: usize) -> FeQ {
        if self.native.get(p).copied().unwrap_or(false) {
            self.dofs.fe()
        } else {
            self.evaluation[f]
        }
    }

    /// Shape values and reference gradients of Q1 and Q2 at `r`; Q2's only if some field or
    /// the patch map uses it (zero otherwise, never read).
    fn shapes(&self, r: [f64; 2]) -> [([f64; 9], [[f64; 2]; 9]); 2] {
        let q2 = self.dofs.fe() == FeQ::Q2 || self.evaluation.contains(&FeQ::Q2);
        [
            FeQ::Q1.shape(r),
            if q2 {
                FeQ::Q2.shape(r)
            } else {
                ([0.0; 9], [[0.0; 2]; 9])
            },
        ]
    }

    /// The patch containing `x` and the reference coordinates of `x` in it; `None` outside the
    /// mesh.
    pub fn locate(&self, x: [f64; 2]) -> Option<PointLocation> {
        let cm = self.mesh.coarse();
        for (r, (lo, hi)) in self.root_boxes.iter().enumerate() {
            if x[0] < lo[0] || x[0] > hi[0] || x[1] < lo[1] || x[1] > hi[1] {
                continue;
            }
            let Some(xi) = invert_root(cm, r, x) else {
                continue;
            };
            if let Some(loc) = self.locate_in_root(r as u32, xi, x) {
                return Some(loc);
            }
        }
        None
    }

    fn locate_in_root(&self, root: u32, xi: [f64; 2], x: [f64; 2]) -> Option<PointLocation> {
        let tol = 1e-9;
        if xi.iter().any(|&c| !(-tol..=1.0 + tol).contains(&c)) {
            return None;
        }
        let xi = [xi[0].clamp(0.0, 1.0 - 1e-15), xi[1].clamp(0.0, 1.0 - 1e-15)];
        for level in self.levels.0..=self.levels.1.min(MAX_LEVEL) {
            let n = (1u64 << level) as f64;
            let c = CellId {
                root,
                level,
                ix: (xi[0] * n) as u32,
                iy: (xi[1] * n) as u32,
            };
            if let Some(&i) = self.cells.get(&c) {
                let p = i / 4;
                // The isoparametric patch may differ slightly from the exact root map: invert it,
                // and fall back to the neighbouring patches' candidates by a small search.
                let nodes = self.dofs.patch_points(p);
                if let Some(r) = inverse_map(self.dofs.fe(), &nodes, x) {
                    return Some(PointLocation {
                        patch: p,
                        reference: r,
                    });
                }
                // Exact-map reference coordinates within the patch as a fallback.
                let par = c.parent();
                let m = (1u64 << par.level) as f64;
                let r = [
                    (xi[0] * m - par.ix as f64).clamp(0.0, 1.0),
                    (xi[1] * m - par.iy as f64).clamp(0.0, 1.0),
                ];
                return Some(PointLocation {
                    patch: p,
                    reference: r,
                });
            }
        }
        None
    }

    /// Values of all fields of `x` (constraints distributed) at a located point, into `out`.
    pub fn evaluate_into(&self, x: &[f64], at: &PointLocation, out: &mut [f64]) {
        let nf = self.dofs.n_fields();
        let sh = self.shapes(at.reference);
        let nodes = self.dofs.patch_nodes(at.patch);
        for (f, o) in out.iter_mut().enumerate().take(nf) {
            let v = &sh[self.element(f, at.patch).degree() - 1].0;
            *o = (0..9).map(|k| v[k] * x[nodes[k] * nf + f]).sum();
        }
    }

    /// Physical gradients of all fields of `x` at a located point, into `out` (`out[f]` the
    /// gradient of field `f`; on Q1 patches the gradient of the cell containing the point).
    pub fn gradient_into(&self, x: &[f64], at: &PointLocation, out: &mut [[f64; 2]]) {
        let nf = self.dofs.n_fields();
        let sh = self.shapes(at.reference);
        // The patch map is the dof handler's element's.
        let dv = &sh[self.dofs.fe().degree() - 1].1;
        let pts = self.dofs.patch_points(at.patch);
        let nodes = self.dofs.patch_nodes(at.patch);
        // Map Jacobian J[r][c] = ∂x_r/∂ξ_c and its inverse transpose.
        let mut j = [[0.0; 2]; 2];
        for k in 0..9 {
            for r in 0..2 {
                for c in 0..2 {
                    j[r][c] += pts[k][r] * dv[k][c];
                }
            }
        }
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        let inv_t = [
            [j[1][1] / det, -j[1][0] / det],
            [-j[0][1] / det, j[0][0] / det],
        ];
        for (f, o) in out.iter_mut().enumerate().take(nf) {
            let dv = &sh[self.element(f, at.patch).degree() - 1].1;
            let mut gr = [0.0; 2];
            for k in 0..9 {
                let xv = x[nodes[k] * nf + f];
                gr[0] += xv * dv[k][0];
                gr[1] += xv * dv[k][1];
            }
            *o = [
                inv_t[0][0] * gr[0] + inv_t[0][1] * gr[1],
                inv_t[1][0] * gr[0] + inv_t[1][1] * gr[1],
            ];
        }
    }
}

/// Inverts the exact map of root `r` at `x` by Newton's method with a finite-difference
/// Jacobian (the map is smooth); `None` if it does not converge.
fn invert_root(cm: &crate::mesh::CoarseMesh, r: usize, x: [f64; 2]) -> Option<[f64; 2]> {
    let mut xi = [0.5, 0.5];
    let h = 1e-7;
    for _ in 0..40 {
        let p = cm.map_point(r, xi[0], xi[1]);
        let res = [p[0] - x[0], p[1] - x[1]];
        let px = cm.map_point(r, xi[0] + h, xi[1]);
        let py = cm.map_point(r, xi[0], xi[1] + h);
        let j = [
            [(px[0] - p[0]) / h, (py[0] - p[0]) / h],
            [(px[1] - p[1]) / h, (py[1] - p[1]) / h],
        ];
        let det = j[0][0] * j[1][1] - j[0][1] * j[1][0];
        if det.abs() < 1e-300 {
            return None;
        }
        let d0 = (j[1][1] * res[0] - j[0][1] * res[1]) / det;
        let d1 = (-j[1][0] * res[0] + j[0][0] * res[1]) / det;
        xi = [(xi[0] - d0).clamp(-0.5, 1.5), (xi[1] - d1).clamp(-0.5, 1.5)];
        if d0.abs() + d1.abs() < 1e-13 {
            return Some(xi);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::assembly::norms;
    use crate::fe::FeQ;
    use crate::mesh::coarse;
    use std::sync::Arc;

    #[test]
    fn agrees_with_brute_force_search() {
        let cm = Arc::new(coarse::channel_with_hole(1.0, 0.41, [0.2, 0.2], 0.05).unwrap());
        let m0 = QuadMesh::new(cm, 2).unwrap();
        let flags: Vec<bool> = (0..m0.n_active_cells()).map(|i| i % 5 == 0).collect();
        let mesh = m0.refine(&flags).unwrap().0;
        let dofs = DofHandler::new(&mesh, FeQ::Q1, 2);
        let x: Vec<f64> = (0..dofs.n_dofs())
            .map(|d| {
                let p = dofs.node_point(d / 2);
                if d % 2 == 0 {
                    p[0] + 2.0 * p[1]
                } else {
                    p[0] * p[1]
                }
            })
            .collect();
        let loc = PointLocator::new(&mesh, &dofs);
        let mut out = [0.0; 2];
        let mut n = 0;
        for i in 0..40 {
            for j in 0..12 {
                let p = [0.0123 + i as f64 * 0.0247, 0.007 + j as f64 * 0.033];
                let fast = loc.locate(p);
                let slow = norms::locate_point(&dofs, p);
                assert_eq!(fast.is_some(), slow.is_some(), "{p:?}");
                if let Some(f) = fast {
                    loc.evaluate_into(&x, &f, &mut out);
                    assert!((out[0] - (p[0] + 2.0 * p[1])).abs() < 1e-12, "{p:?}");
                    n += 1;
                }
            }
        }
        assert!(n > 400);
        assert!(loc.locate([5.0, 5.0]).is_none());
    }

    #[test]
    fn biquadratic_evaluation_reproduces_quadratics() {
        // Nodal values of a biquadratic field in both fields: the Q2 evaluation reproduces it
        // (value and gradient) everywhere, Q1 only at the nodes; per field, and Q1 again on
        // the native patches.
        let mesh = QuadMesh::new(
            Arc::new(coarse::rectangle([0.0, 0.0], [1.0, 1.0], 1, 1).unwrap()),
            3,
        )
        .unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, 2);
        let f = |p: [f64; 2]| p[0] * p[0] - 3.0 * p[0] * p[1] * p[1] + p[1];
        let df = |p: [f64; 2]| [2.0 * p[0] - 3.0 * p[1] * p[1], 1.0 - 6.0 * p[0] * p[1]];
        let x: Vec<f64> = (0..dofs.n_dofs())
            .map(|d| f(dofs.node_point(d / 2)))
            .collect();
        let p = [0.337, 0.771];
        let q1 = PointLocator::new(&mesh, &dofs);
        let at = q1.locate(p).unwrap();
        let (mut v, mut g) = ([0.0; 2], [[0.0; 2]; 2]);
        q1.evaluate_into(&x, &at, &mut v);
        assert!((v[0] - f(p)).abs() > 1e-4, "Q1 is not exact: {v:?}");
        let mixed = PointLocator::new(&mesh, &dofs).with_field_evaluation(&[1], FeQ::Q2);
        mixed.evaluate_into(&x, &at, &mut v);
        mixed.gradient_into(&x, &at, &mut g);
        assert!(
            (v[0] - f(p)).abs() > 1e-4 && (v[1] - f(p)).abs() < 1e-12,
            "{v:?}"
        );
        let d = df(p);
        assert!(
            (g[1][0] - d[0]).abs() < 1e-11 && (g[1][1] - d[1]).abs() < 1e-11,
            "{g:?}"
        );
        let mut native = vec![false; dofs.n_patches()];
        native[at.patch] = true;
        let limited = PointLocator::new(&mesh, &dofs)
            .with_evaluation(FeQ::Q2)
            .with_native_patches(native);
        limited.evaluate_into(&x, &at, &mut v);
        let mut v1 = [0.0; 2];
        q1.evaluate_into(&x, &at, &mut v1);
        assert_eq!(v, v1);
    }
}
