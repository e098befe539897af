//! Integrals over the mesh: error norms against exact solutions, domain integrals, and point
//! evaluation of finite element functions.
//!
//! Sums are formed per patch in parallel and added in patch order, so the results do not
//! depend on the number of threads.

use crate::fe::{values, DofHandler, FeValues, Quadrature, N_NODES};
use rayon::prelude::*;

/// `L2` and `H1`-seminorm errors of one field of `x` against an exact solution.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Errors {
    /// `‖u - u_h‖_{L2}`.
    pub l2: f64,
    /// `‖∇(u - u_h)‖_{L2}`.
    pub h1_semi: f64,
}

/// Errors of field `field` of the nodal vector `x` (constraints distributed) against
/// `exact(x) = (u, ∇u)`, with `n × n` Gauss points on each cell.
pub fn errors(
    dofs: &DofHandler,
    x: &[f64],
    field: usize,
    exact: impl Fn([f64; 2]) -> (f64, [f64; 2]) + Sync,
    n: usize,
) -> Errors {
    let nf = dofs.n_fields();
    let quad = Quadrature::gauss_subdivided(n, 1);
    let per_patch: Vec<(f64, f64)> = (0..dofs.n_patches())
        .into_par_iter()
        .map_init(
            || FeValues::new(dofs.fe(), quad.clone()),
            |fv, p| {
                fv.reinit(&dofs.patch_points(p));
                let nodes = dofs.patch_nodes(p);
                let mut e0 = 0.0;
                let mut e1 = 0.0;
                for q in 0..fv.n_points() {
                    let (v, g) = (fv.values(q), fv.grads(q));
                    let mut uh = 0.0;
                    let mut gh = [0.0; 2];
                    for &i in fv.support(q) {
                        let c = x[nodes[i] * nf + field];
                        uh += c * v[i];
                        gh[0] += c * g[i][0];
                        gh[1] += c * g[i][1];
                    }
                    let (u, gu) = exact(fv.point(q));
                    e0 += (u - uh).powi(2) * fv.jxw(q);
                    e1 += ((gu[0] - gh[0]).powi(2) + (gu[1] - gh[1]).powi(2)) * fv.jxw(q);
                }
                (e0, e1)
            },
        )
        .collect();
    let (e0, e1) = per_patch
        .iter()
        .fold((0.0, 0.0), |s, e| (s.0 + e.0, s.1 + e.1));
    Errors {
        l2: e0.sqrt(),
        h1_semi: e1.sqrt(),
    }
}

/// `∫_Ω f(x) dx` over the discrete (isoparametric) domain with `n × n` Gauss points per cell.
pub fn integrate(dofs: &DofHandler, f: impl Fn([f64; 2]) -> f64 + Sync, n: usize) -> f64 {
    let quad = Quadrature::gauss_subdivided(n, 1);
    let per_patch: Vec<f64> = (0..dofs.n_patches())
        .into_par_iter()
        .map_init(
            || FeValues::new(dofs.fe(), quad.clone()),
            |fv, p| {
                fv.reinit(&dofs.patch_points(p));
                (0..fv.n_points())
                    .map(|q| f(fv.point(q)) * fv.jxw(q))
                    .sum::<f64>()
            },
        )
        .collect();
    per_patch.iter().sum()
}

/// A located point: the patch containing it and its reference coordinates there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PointLocation {
    /// Patch index.
    pub patch: usize,
    /// Reference coordinates on the patch.
    pub reference: [f64; 2],
}

/// Finds the patch containing `x` (linear search with a bounding-box filter; fine for the few
/// points a benchmark evaluates). `None` if `x` is outside the mesh.
pub fn locate_point(dofs: &DofHandler, x: [f64; 2]) -> Option<PointLocation> {
    (0..dofs.n_patches()).find_map(|p| {
        let nodes = dofs.patch_points(p);
        let (mut lo, mut hi) = ([f64::INFINITY; 2], [f64::NEG_INFINITY; 2]);
        for n in &nodes {
            for d in 0..2 {
                lo[d] = lo[d].min(n[d]);
                hi[d] = hi[d].max(n[d]);
            }
        }
        let pad = 1e-9 * (hi[0] - lo[0]).max(hi[1] - lo[1]);
        if x[0] < lo[0] - pad || x[0] > hi[0] + pad || x[1] < lo[1] - pad || x[1] > hi[1] + pad {
            return None;
        }
        values::inverse_map(dofs.fe(), &nodes, x).map(|r| PointLocation {
            patch: p,
            reference: r,
        })
    })
}

/// Value and gradient of field `field` of `x` at a located point.
pub fn evaluate(dofs: &DofHandler, x: &[f64], field: usize, at: &PointLocation) -> (f64, [f64; 2]) {
    let nf = dofs.n_fields();
    let fe = dofs.fe();
    let nodes = dofs.patch_points(at.patch);
    let (v, g) = fe.shape(at.reference);
    // Reference Jacobian for the gradient.
    let mut jac = [[0.0; 2]; 2];
    for n in 0..N_NODES {
        for i in 0..2 {
            jac[i][0] += nodes[n][i] * g[n][0];
            jac[i][1] += nodes[n][i] * g[n][1];
        }
    }
    let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
    let ids = dofs.patch_nodes(at.patch);
    let mut u = 0.0;
    let mut gu = [0.0; 2];
    for n in 0..N_NODES {
        let c = x[ids[n] * nf + field];
        u += c * v[n];
        let gx = (jac[1][1] * g[n][0] - jac[1][0] * g[n][1]) / det;
        let gy = (-jac[0][1] * g[n][0] + jac[0][0] * g[n][1]) / det;
        gu[0] += c * gx;
        gu[1] += c * gy;
    }
    (u, gu)
}
