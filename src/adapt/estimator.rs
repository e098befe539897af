//! The dual-weighted residual estimator: dual solve, weights by patch-wise higher-order
//! interpolation, and the localized estimate.
//!
//! # Weights
//! For a Q1 dual `z_h` the patch-wise biquadratic interpolation `I^{(2)}_{2h} z_h` is the Q2
//! function on the patch with the *same nine nodal values*. The weight
//! `w = I^{(2)}_{2h} z_h - z_h` therefore vanishes at all nodes, and on patch `P`
//! \[ η_P = -R(U_h)(w)|_P = -\sum_{n} z_n \big( r^{Q2}_{P,n} - r^{Q1}_{P,n} \big), \]
//! with `r^{E}_{P,n}` the patch residual of the Q1 solution tested with the `E` basis function
//! of local dof `n` ([`WeightedResidual::residual_difference`]). The sign convention
//! (`η ≈ J(U) - J(U_h)`) is derived in [`crate::adapt::goal`]. The Q1-tested part is the
//! *discrete* residual (standard rule, with the LPS stabilization: exactly what Newton solved),
//! the Q2-tested part the *continuous* form (3×3 Gauss points per cell, no stabilization), so
//! `η = -R(U_h)(I^{(2)}_{2h} z_h) + R_h(U_h)(z_h)` also contains the stabilization and
//! quadrature consistency errors.
//!
//! # Localization and hanging nodes
//! `η_P` is the patch's own contribution (no jump terms are formed: the weak form is evaluated
//! patch by patch, which is what makes the patch sums a localization of the global `η`).
//! Per cell we report a quarter of `η_P` (cells are refined in whole patches anyway).
//! At a hanging node the dual `z_h` has its constrained value (the mean of the coarse edge's
//! ends), and `I^{(2)}_{2h}` is applied patch-locally to the nine values: on the fine side of a
//! hanging edge the three edge values are collinear, so `w = 0` there, while on the coarse side
//! the patch edge is twice as long and `w ≠ 0`. The patch-wise `w` is thus discontinuous across
//! edges with hanging nodes (a non-conforming weight); the global sum `Σ_P η_P` is still the
//! patch-wise evaluation of `R(U_h)(w)`, and the missing jump terms are of higher order (the
//! Poisson effectivity test runs on meshes full of hanging nodes).

use super::goal::DualData;
use crate::assembly::{Assembler, LocalSystem, PatchContext, PatchKernel};
use crate::error::Result;
use crate::fe::{AffineConstraints, DofHandler, FeQ, FeValues, Quadrature, N_NODES};
use crate::physics::navier_stokes::{NavierStokes, NsTestScratch};
use crate::physics::poisson::{Poisson, PoissonTestScratch, TestValues};
use crate::solver::direct::LinearSolver;

/// Gauss points per cell and direction for the Q2-tested (continuous) residual.
pub const N_GAUSS_Q2: usize = 3;

/// A physics kernel whose residual can be tested with Q2 against a Q1 solution.
pub trait WeightedResidual: Sync {
    /// Per-thread scratch.
    type WeightScratch: Send;
    /// A fresh scratch.
    fn weight_scratch(&self) -> Self::WeightScratch;
    /// `out[k] = R(U_h)(ψ^{Q2}_k) - R_h(U_h)(φ^{Q1}_k)` for every local dof `k` of the patch in
    /// `ctx` (`ctx.solution` the Q1 solution's local coefficients).
    fn residual_difference(&self, ctx: &PatchContext, s: &mut Self::WeightScratch, out: &mut [f64]);
}

/// Scratch of the Navier–Stokes estimator kernel.
pub struct NsWeightScratch {
    q1: NsTestScratch,
    q2: NsTestScratch,
    buf: Vec<f64>,
}

impl WeightedResidual for NavierStokes {
    type WeightScratch = NsWeightScratch;
    fn weight_scratch(&self) -> NsWeightScratch {
        debug_assert_eq!(
            self.fe,
            FeQ::Q1,
            "DWR weights by Q2 interpolation need a Q1 solution"
        );
        NsWeightScratch {
            q1: self.tested_scratch(FeQ::Q1, self.fe.degree() + 1),
            q2: self.tested_scratch(FeQ::Q2, N_GAUSS_Q2),
            buf: vec![0.0; 27],
        }
    }
    fn residual_difference(&self, ctx: &PatchContext, s: &mut NsWeightScratch, out: &mut [f64]) {
        self.residual_tested_into(ctx, false, &mut s.q2, out);
        self.residual_tested_into(ctx, true, &mut s.q1, &mut s.buf);
        for (o, b) in out.iter_mut().zip(&s.buf) {
            *o -= b;
        }
    }
}

/// Scratch of the Poisson estimator kernel.
pub struct PoissonWeightScratch {
    q1: PoissonTestScratch,
    q2: PoissonTestScratch,
    buf: [f64; N_NODES],
}

impl<F: Fn([f64; 2]) -> f64 + Sync> WeightedResidual for Poisson<F> {
    type WeightScratch = PoissonWeightScratch;
    fn weight_scratch(&self) -> PoissonWeightScratch {
        PoissonWeightScratch {
            q1: self.tested_scratch(FeQ::Q1, 2),
            q2: self.tested_scratch(FeQ::Q2, N_GAUSS_Q2),
            buf: [0.0; N_NODES],
        }
    }
    fn residual_difference(
        &self,
        ctx: &PatchContext,
        s: &mut PoissonWeightScratch,
        out: &mut [f64],
    ) {
        self.residual_tested_into(ctx, &mut s.q2, out);
        self.residual_tested_into(ctx, &mut s.q1, &mut s.buf);
        for (o, b) in out.iter_mut().zip(&s.buf) {
            *o -= b;
        }
    }
}

/// Runs a [`WeightedResidual`] through the assembler (its vector is the residual difference).
struct DifferenceKernel<'a, E>(&'a E);

impl<E: WeightedResidual> PatchKernel for DifferenceKernel<'_, E> {
    type Scratch = E::WeightScratch;
    fn scratch(&self) -> Self::Scratch {
        self.0.weight_scratch()
    }
    fn local_system(&self, ctx: &PatchContext, s: &mut Self::Scratch, out: &mut LocalSystem) {
        self.0.residual_difference(ctx, s, &mut out.vector);
    }
}

/// A localized error estimate.
#[derive(Clone, Debug, Default)]
pub struct DwrEstimate {
    /// Signed indicator of every patch; `Σ_P η_P = η`.
    pub patch: Vec<f64>,
    /// `η ≈ J(U) - J(U_h)`.
    pub total: f64,
}

impl DwrEstimate {
    /// `Σ_P |η_P|`.
    pub fn total_abs(&self) -> f64 {
        self.patch.iter().map(|v| v.abs()).sum()
    }
    /// Per-cell indicators (a quarter of the patch value each), in cell order.
    pub fn cell_indicators(&self) -> Vec<f64> {
        self.patch.iter().flat_map(|&v| [0.25 * v; 4]).collect()
    }
}

/// Solves the dual problem of [`crate::adapt::goal`] with the factors of the last Newton
/// matrix in `solver` (assembled with the homogeneous version of `constraints`):
/// `z = z_0 + g`, `A'ᵀ z_0 = C^T(rhs - A'_{raw}ᵀ g)`, where `A'_{raw}ᵀ g` is assembled patch-wise
/// from the kernel's local Jacobians at `x` (no constraints) and `C^T` condenses hanging rows.
///
/// # Errors
/// Linear solver errors.
pub fn solve_dual<K: PatchKernel>(
    assembler: &Assembler,
    kernel: &K,
    constraints: &AffineConstraints,
    x: &[f64],
    solver: &dyn LinearSolver,
    data: &DualData,
) -> Result<Vec<f64>> {
    let dofs = assembler.dofs();
    let nf = dofs.n_fields();
    let hom = constraints.homogenized();
    let mut rhs = data.rhs.clone();
    if let Some(g) = &data.lifting {
        let parts = assembler.map_patches(kernel, Some(x), true, |p, loc| {
            let nodes = dofs.patch_nodes(p);
            let gl: Vec<f64> = (0..loc.n)
                .map(|k| g[nodes[k % N_NODES] * nf + k / N_NODES])
                .collect();
            if gl.iter().all(|&v| v == 0.0) {
                return None;
            }
            let mut t = vec![0.0; loc.n];
            for i in 0..loc.n {
                if gl[i] != 0.0 {
                    for j in 0..loc.n {
                        t[j] += gl[i] * loc.matrix[i * loc.n + j];
                    }
                }
            }
            Some(t)
        });
        for (p, t) in parts.into_iter().enumerate() {
            let Some(t) = t else { continue };
            let nodes = dofs.patch_nodes(p);
            for (k, v) in t.iter().enumerate() {
                rhs[nodes[k % N_NODES] * nf + k / N_NODES] -= v;
            }
        }
    }
    hom.condense_vector(&mut rhs);
    solver.solve_transpose_in_place(&mut rhs)?;
    hom.distribute(&mut rhs);
    if let Some(g) = &data.lifting {
        for (z, gi) in rhs.iter_mut().zip(g) {
            *z += gi;
        }
    }
    Ok(rhs)
}

/// The localized estimate `η_P = -Σ_k z_k (R(U_h)(ψ^{Q2}_k) - R_h(U_h)(φ^{Q1}_k))` (module docs).
pub fn estimate<E: WeightedResidual>(
    assembler: &Assembler,
    kernel: &E,
    x: &[f64],
    z: &[f64],
) -> DwrEstimate {
    let dofs = assembler.dofs();
    let nf = dofs.n_fields();
    let patch = assembler.map_patches(&DifferenceKernel(kernel), Some(x), false, |p, loc| {
        let nodes = dofs.patch_nodes(p);
        -(0..loc.n)
            .map(|k| z[nodes[k % N_NODES] * nf + k / N_NODES] * loc.vector[k])
            .sum::<f64>()
    });
    let total = patch.iter().sum();
    DwrEstimate { patch, total }
}

/// A goal-independent baseline indicator: the hierarchical (energy-norm) indicator
/// `η_P = ‖∇(I^{(2)}_{2h} u_h - u_h)‖_{L²(P)}` summed in quadrature over `fields`
/// (a recovered-gradient type indicator of `‖∇(u - u_h)‖_P`).
pub fn gradient_indicator(dofs: &DofHandler, x: &[f64], fields: &[usize]) -> Vec<f64> {
    use rayon::prelude::*;
    let nf = dofs.n_fields();
    (0..dofs.n_patches())
        .into_par_iter()
        .map_init(
            || {
                let fv = FeValues::new(dofs.fe(), Quadrature::gauss_subdivided(N_GAUSS_Q2, 1));
                let tv = TestValues::new(FeQ::Q2, &fv);
                (fv, tv)
            },
            |(fv, tv), p| {
                fv.reinit(&dofs.patch_points(p));
                tv.reinit(fv);
                let nodes = dofs.patch_nodes(p);
                let mut s = 0.0;
                for q in 0..fv.n_points() {
                    let (g1, g2) = (fv.grads(q), tv.grads(q));
                    for &f in fields {
                        let mut d = [0.0; 2];
                        for k in 0..N_NODES {
                            let c = x[nodes[k] * nf + f];
                            d[0] += c * (g2[k][0] - g1[k][0]);
                            d[1] += c * (g2[k][1] - g1[k][1]);
                        }
                        s += (d[0] * d[0] + d[1] * d[1]) * fv.jxw(q);
                    }
                }
                s.sqrt()
            },
        )
        .collect()
}
