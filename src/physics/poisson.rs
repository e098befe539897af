//! The Poisson problem `-Δu = f` — the verification problem of the discretization.
//!
//! Weak form: `(∇u, ∇φ) = (f, φ)` for all `φ`, Dirichlet data through constraints.

use crate::assembly::{LocalSystem, PatchContext, PatchKernel};
use crate::fe::{FeQ, FeValues, N_NODES};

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
