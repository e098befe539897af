//! The Poisson problem `-Δu = f` — the verification problem of the discretization.
//!
//! Weak form: `(∇u, ∇φ) = (f, φ)` for all `φ`, Dirichlet data through constraints.
//!
//! Besides the [`PatchKernel`] (trial = test element) this module provides the residual
//! `R(u_h)(ψ) = (∇u_h, ∇ψ) - (f, ψ)` tested with the basis of a *different* element
//! ([`Poisson::residual_tested_into`]), used by the DWR estimator (`crate::adapt`), and the
//! helper [`TestValues`] that evaluates a test element on the geometry of the trial element.

use crate::assembly::{LocalSystem, PatchContext, PatchKernel};
use crate::fe::{FeQ, FeValues, Quadrature, N_NODES};

/// The Poisson kernel with a right-hand side `f`.
pub struct Poisson<F: Fn([f64; 2]) -> f64 + Sync> {
    /// The element.
    pub fe: FeQ,
    /// The right-hand side.
    pub f: F,
}

impl<F: Fn([f64; 2]) -> f64 + Sync> PatchKernel for Poisson<F> {
    type Scratch = FeValues;

    fn scratch(&self) -> FeValues {
        FeValues::standard(self.fe)
    }

    fn local_system(&self, ctx: &PatchContext, fv: &mut FeValues, out: &mut LocalSystem) {
        fv.reinit(ctx.nodes);
        let n = N_NODES;
        for q in 0..fv.n_points() {
            let (v, g, w) = (fv.values(q), fv.grads(q), fv.jxw(q));
            let fq = (self.f)(fv.point(q)) * w;
            let sup = fv.support(q);
            for &i in sup {
                out.vector[i] += fq * v[i];
                if out.want_matrix {
                    for &j in sup {
                        out.matrix[i * n + j] += (g[i][0] * g[j][0] + g[i][1] * g[j][1]) * w;
                    }
                }
            }
        }
    }
}

/// Values and physical gradients of the nine shape functions of a *test* element at the
/// quadrature points of a trial [`FeValues`], on the trial element's geometry.
///
/// The physical gradient uses `∇_x N = ∂_s N ∇_x s + ∂_t N ∇_x t`, where the patch reference
/// coordinates `s, t` are linear and hence reproduced exactly by the trial element:
/// `∇_x s = Σ_n s_n ∇φ_n`. So the test functions live on exactly the discrete domain of the
/// trial solution (for Q1 the bilinear cells, also next to the curved cylinder), and the same
/// points and `JxW` are used for both.
#[derive(Clone, Debug)]
pub struct TestValues {
    fe: FeQ,
    values: Vec<[f64; N_NODES]>,
    ref_grads: Vec<[[f64; 2]; N_NODES]>,
    grads: Vec<[[f64; 2]; N_NODES]>,
}

impl TestValues {
    /// Tables of `test_fe` at the reference points of `trial`.
    pub fn new(test_fe: FeQ, trial: &FeValues) -> Self {
        let n = trial.n_points();
        let (mut values, mut ref_grads) = (Vec::with_capacity(n), Vec::with_capacity(n));
        for q in 0..n {
            let (v, g) = test_fe.shape(trial.reference_point(q));
            values.push(v);
            ref_grads.push(g);
        }
        Self {
            fe: test_fe,
            values,
            ref_grads,
            grads: vec![[[0.0; 2]; N_NODES]; n],
        }
    }

    /// The test element.
    pub fn fe(&self) -> FeQ {
        self.fe
    }

    /// Recomputes the tables at the current reference points of `trial` (which change from
    /// patch to patch for the triangles of a locally modified patch,
    /// [`FeValues::reinit_triangles`]), then maps the gradients as [`Self::reinit`]. On such a
    /// patch the test functions are `ψ̂_k ∘ Φ⁻¹`, `Φ` the piecewise affine map from the
    /// reference patch's triangles to the modified ones: continuous, and equal to `δ_kj` at
    /// the (moved) nodes.
    ///
    /// # Panics
    /// If `trial` has a different number of points than the tables.
    pub fn reinit_points(&mut self, trial: &FeValues) {
        assert_eq!(trial.n_points(), self.values.len());
        for q in 0..self.values.len() {
            let (v, g) = self.fe.shape(trial.reference_point(q));
            self.values[q] = v;
            self.ref_grads[q] = g;
        }
        self.reinit(trial);
    }

    /// Maps the gradients to the patch `trial` was last reinitialized on.
    pub fn reinit(&mut self, trial: &FeValues) {
        for q in 0..self.values.len() {
            let g = trial.grads(q);
            let (mut ds, mut dt) = ([0.0; 2], [0.0; 2]);
            for &n in trial.support(q) {
                let (sn, tn) = ((n % 3) as f64 / 2.0, (n / 3) as f64 / 2.0);
                for d in 0..2 {
                    ds[d] += sn * g[n][d];
                    dt[d] += tn * g[n][d];
                }
            }
            let rg = &self.ref_grads[q];
            for n in 0..N_NODES {
                self.grads[q][n] = [
                    rg[n][0] * ds[0] + rg[n][1] * dt[0],
                    rg[n][0] * ds[1] + rg[n][1] * dt[1],
                ];
            }
        }
    }

    /// Test function values at point `q`.
    #[inline]
    pub fn values(&self, q: usize) -> &[f64; N_NODES] {
        &self.values[q]
    }

    /// Physical test function gradients at point `q` (after [`Self::reinit`]).
    #[inline]
    pub fn grads(&self, q: usize) -> &[[f64; 2]; N_NODES] {
        &self.grads[q]
    }
}

/// Scratch of [`Poisson::residual_tested_into`].
pub struct PoissonTestScratch {
    fv: FeValues,
    tv: TestValues,
}

impl<F: Fn([f64; 2]) -> f64 + Sync> Poisson<F> {
    /// Scratch for testing with `test_fe` on `n_gauss × n_gauss` Gauss points per cell.
    pub fn tested_scratch(&self, test_fe: FeQ, n_gauss: usize) -> PoissonTestScratch {
        let fv = FeValues::new(self.fe, Quadrature::gauss_subdivided(n_gauss, 1));
        let tv = TestValues::new(test_fe, &fv);
        PoissonTestScratch { fv, tv }
    }

    /// `out[i] = (∇u_h, ∇ψ_i)_P - (f, ψ_i)_P` for the nine basis functions `ψ_i` of the test
    /// element of `scratch`, `u_h` the trial function with the local coefficients of
    /// `ctx.solution`.
    ///
    /// # Panics
    /// If `ctx.solution` is `None` or `out` is shorter than 9.
    pub fn residual_tested_into(
        &self,
        ctx: &PatchContext,
        s: &mut PoissonTestScratch,
        out: &mut [f64],
    ) {
        let c = ctx.solution.expect("the residual needs a solution");
        out[..N_NODES].iter_mut().for_each(|v| *v = 0.0);
        s.fv.reinit(ctx.nodes);
        s.tv.reinit(&s.fv);
        let fv = &s.fv;
        for q in 0..fv.n_points() {
            let (g, w) = (fv.grads(q), fv.jxw(q));
            let mut gu = [0.0; 2];
            for &k in fv.support(q) {
                gu[0] += c[k] * g[k][0];
                gu[1] += c[k] * g[k][1];
            }
            let fq = (self.f)(fv.point(q));
            let (tv, tg) = (s.tv.values(q), s.tv.grads(q));
            for i in 0..N_NODES {
                out[i] += w * (gu[0] * tg[i][0] + gu[1] * tg[i][1] - fq * tv[i]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tested_residual_with_trial_element_matches_kernel() {
        let nodes = crate::physics::navier_stokes::tests::test_patch();
        let k = Poisson {
            fe: FeQ::Q1,
            f: |x: [f64; 2]| 1.0 + x[0] * x[1],
        };
        let c: Vec<f64> = (0..9).map(|i| (i as f64 * 0.37).sin()).collect();
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [255; 4],
        };
        let mut out = LocalSystem::new(1);
        let mut fv = k.scratch();
        k.local_system(&ctx, &mut fv, &mut out);
        let mut s = k.tested_scratch(FeQ::Q1, 2);
        let mut r = [0.0; 9];
        k.residual_tested_into(&ctx, &mut s, &mut r);
        for i in 0..9 {
            let ai: f64 = (0..9).map(|j| out.matrix[i * 9 + j] * c[j]).sum();
            assert!((r[i] - (ai - out.vector[i])).abs() < 1e-13);
        }
        // Q2 test functions: the sum over all of them (the constant 1) agrees with Q1.
        let mut s2 = k.tested_scratch(FeQ::Q2, 3);
        let mut r2 = [0.0; 9];
        k.residual_tested_into(&ctx, &mut s2, &mut r2);
        let mut s1 = k.tested_scratch(FeQ::Q1, 3);
        k.residual_tested_into(&ctx, &mut s1, &mut r);
        assert!((r.iter().sum::<f64>() - r2.iter().sum::<f64>()).abs() < 1e-13);
    }
}
