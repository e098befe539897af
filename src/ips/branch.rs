//! The material branch of the Initial Point Set map: which preimage of a reference point is the
//! solid's.
//!
//! # What this module owns
//!
//! The IPS map $\psi(x) = x - \mathbf u_h(x)$ is the inverse of the solid's motion
//! $\varphi:\hat{\mathcal S}\to\mathcal S$ only on the solid; in the fluid $\mathbf u_h$ is an
//! extension and $\psi$ need not be injective, so a fluid point $x$ may have
//! $\psi(x)\in\hat{\mathcal S}$ (a *second preimage* of a solid point). The seed requires the
//! opposite (Remark 6.5: fluid points map outside $\hat{\mathcal S}$); the pointwise test
//! $\chi_s(x) = [\psi(x)\in\hat{\mathcal S}]$ cannot see the violation: such points count
//! as solid unless another test rejects them (the kernel's `J` guard rejects those of a
//! fold, where `J = det(I − ∇u_h)` changes sign).
//!
//! [`MaterialBranch`] computes $\varphi$ itself on a structured grid of reference points
//! $\hat X_{ij}$ of a rectangle, by continuation from a column where the solid is clamped
//! ($\mathbf u = 0$ there, so $\varphi(\hat X) = \hat X$ starts the path): each
//! $\varphi(\hat X_{ij})$ solves $\psi(x) = \hat X_{ij}$ by Newton's method ($F = I - \nabla
//! \mathbf u_h$) started from the neighbour's solution moved by $F^{-1}\Delta\hat X$. Since
//! $\varphi$ is continuous and $\hat{\mathcal S}$ connected, the path stays on the material
//! branch as long as its steps are short against the distance to the other preimages (a
//! solve landing more than four grid steps from its prediction is discarded); a second
//! preimage is a different solution of the same equation, at a finite distance. [`MaterialBranch::admits`]`(x, X̂)` then accepts a point $x$ with $\psi(x) = \hat
//! X$ as solid only if $|x - \varphi(\hat X)| \le$ `tol` ($\varphi$ interpolated bilinearly
//! between the grid points).
//!
//! It does **not** decide `ψ(x) ∈ Ŝ` (the reference solid does) nor evaluate `u_h` (the
//! caller's `eval`). Used by csm-1's pictures (the material outline, the tip) and the
//! diagnostics of `examples/csm1_arm.rs`; the kernel's affiliation does not use it.
//!
//! # Conventions
//! Grid points `(i, j)`, `i < n[0] + 1` along the first axis (the continuation direction),
//! stored at `i + j (n[0] + 1)`; column `i = 0` is the clamped one. A grid point whose Newton
//! solve fails, or whose path neighbours all failed, is unknown; where a grid cell has an
//! unknown corner or `X̂` lies outside the grid, [`MaterialBranch::admits`] accepts (the plain
//! IPS test).

use crate::error::{Error, Result};

/// `φ` on a structured grid of reference points, by continuation from the clamped column.
#[derive(Clone, Debug)]
pub struct MaterialBranch {
    lo: [f64; 2],
    hi: [f64; 2],
    n: [usize; 2],
    /// `φ(X̂_ij)`, `None` where not found.
    phi: Vec<Option<[f64; 2]>>,
    tol: f64,
}

/// `u(x)` and `∇u(x)` (rows: components), `None` outside the mesh.
pub type Eval<'a> = dyn Fn([f64; 2]) -> Option<([f64; 2], [[f64; 2]; 2])> + 'a;

impl MaterialBranch {
    /// `φ` on the `(n[0] + 1) × (n[1] + 1)` grid of `[lo, hi]`, the column `X̂_0 = lo[0]` clamped
    /// (its Newton solves start at `x = X̂`), the others continued column by column; `tol` for
    /// [`Self::admits`].
    ///
    /// # Panics
    /// If `n[0]` or `n[1]` is 0.
    pub fn by_continuation(
        lo: [f64; 2],
        hi: [f64; 2],
        n: [usize; 2],
        tol: f64,
        eval: &Eval<'_>,
    ) -> Self {
        assert!(n[0] > 0 && n[1] > 0, "the grid needs at least one cell");
        let (n0, n1) = (n[0] + 1, n[1] + 1);
        let step = [(hi[0] - lo[0]) / n[0] as f64, (hi[1] - lo[1]) / n[1] as f64];
        let point = |i: usize, j: usize| [lo[0] + i as f64 * step[0], lo[1] + j as f64 * step[1]];
        // A continued solve may not jump farther than a few grid steps: a longer jump has left
        // the path (to another preimage).
        let max_jump = 4.0 * step[0].hypot(step[1]);
        let mut phi: Vec<Option<[f64; 2]>> = vec![None; n0 * n1];
        for i in 0..n0 {
            for j in 0..n1 {
                let target = point(i, j);
                let start = if i == 0 {
                    // Clamped: u = 0 there, the start is the point itself; the column is also
                    // continued upward from its known neighbour if that fails.
                    Some((target, target))
                } else {
                    phi[(i - 1) + j * n0].map(|x| (x, point(i - 1, j)))
                }
                .or_else(|| {
                    (j > 0)
                        .then(|| phi[i + (j - 1) * n0].map(|x| (x, point(i, j - 1))))
                        .flatten()
                });
                phi[i + j * n0] = start.and_then(|(x_prev, target_prev)| {
                    let predicted = predict(eval, x_prev, target_prev, target)?;
                    let (x, _) = preimage(target, predicted, eval).ok()?;
                    let jump = (x[0] - predicted[0]).hypot(x[1] - predicted[1]);
                    (i == 0 || jump <= max_jump).then_some(x)
                });
            }
        }
        Self {
            lo,
            hi,
            n,
            phi,
            tol,
        }
    }

    /// `φ(X̂)` by bilinear interpolation, `None` outside the grid or next to an unknown point.
    pub fn forward(&self, reference: [f64; 2]) -> Option<[f64; 2]> {
        let mut cell = [0usize; 2];
        let mut t = [0.0; 2];
        for d in 0..2 {
            let s = (reference[d] - self.lo[d]) / (self.hi[d] - self.lo[d]) * self.n[d] as f64;
            if !(s >= 0.0 && s <= self.n[d] as f64) {
                return None;
            }
            cell[d] = (s.floor() as usize).min(self.n[d] - 1);
            t[d] = s - cell[d] as f64;
        }
        let n0 = self.n[0] + 1;
        let at = |a: usize, b: usize| self.phi[(cell[0] + a) + (cell[1] + b) * n0];
        let (p00, p10, p01, p11) = (at(0, 0)?, at(1, 0)?, at(0, 1)?, at(1, 1)?);
        let w = [
            (1.0 - t[0]) * (1.0 - t[1]),
            t[0] * (1.0 - t[1]),
            (1.0 - t[0]) * t[1],
            t[0] * t[1],
        ];
        Some([
            w[0] * p00[0] + w[1] * p10[0] + w[2] * p01[0] + w[3] * p11[0],
            w[0] * p00[1] + w[1] * p10[1] + w[2] * p01[1] + w[3] * p11[1],
        ])
    }

    /// Whether the point `x` with initial point `reference = ψ(x)` lies on the material branch:
    /// `|x − φ(X̂)| ≤ tol`, or `φ(X̂)` unknown (see the module docs).
    pub fn admits(&self, x: [f64; 2], reference: [f64; 2]) -> bool {
        self.forward(reference)
            .is_none_or(|y| (x[0] - y[0]).hypot(x[1] - y[1]) <= self.tol)
    }

    /// The distance `|x − φ(X̂)|`, `None` where `φ(X̂)` is unknown.
    pub fn distance(&self, x: [f64; 2], reference: [f64; 2]) -> Option<f64> {
        self.forward(reference)
            .map(|y| (x[0] - y[0]).hypot(x[1] - y[1]))
    }

    /// Number of grid points where `φ` is unknown.
    pub fn n_unknown(&self) -> usize {
        self.phi.iter().filter(|p| p.is_none()).count()
    }
}

/// `x_prev + F(x_prev)^{-1} (target − target_prev)`: the first-order prediction of `φ(target)`.
fn predict(
    eval: &Eval<'_>,
    x_prev: [f64; 2],
    target_prev: [f64; 2],
    target: [f64; 2],
) -> Option<[f64; 2]> {
    let (_, gu) = eval(x_prev)?;
    let f = [[1.0 - gu[0][0], -gu[0][1]], [-gu[1][0], 1.0 - gu[1][1]]];
    let det = f[0][0] * f[1][1] - f[0][1] * f[1][0];
    if !(det.abs() > 1e-12) {
        return None;
    }
    let d = [target[0] - target_prev[0], target[1] - target_prev[1]];
    Some([
        x_prev[0] + (f[1][1] * d[0] - f[0][1] * d[1]) / det,
        x_prev[1] + (-f[1][0] * d[0] + f[0][0] * d[1]) / det,
    ])
}

/// Newton's method for `x − u(x) = a` (`F = I − ∇u`) from `start`. Returns `(x, u(x))`.
///
/// # Errors
/// If an iterate leaves the mesh, `I − ∇u` is singular, or no convergence in 50 steps.
pub fn preimage(a: [f64; 2], start: [f64; 2], eval: &Eval<'_>) -> Result<([f64; 2], [f64; 2])> {
    let fail = |reason: String| Error::InvalidParameter {
        name: "initial point preimage".into(),
        reason,
    };
    let mut pt = start;
    for _ in 0..50 {
        let (u, gu) = eval(pt).ok_or_else(|| fail(format!("{pt:?} is outside the mesh")))?;
        let r = [pt[0] - u[0] - a[0], pt[1] - u[1] - a[1]];
        if r[0].abs() + r[1].abs() < 1e-13 {
            return Ok((pt, u));
        }
        let f = [[1.0 - gu[0][0], -gu[0][1]], [-gu[1][0], 1.0 - gu[1][1]]];
        let det = f[0][0] * f[1][1] - f[0][1] * f[1][0];
        if !(det.abs() > 1e-12) {
            return Err(fail(format!("singular I - ∇u at {pt:?}")));
        }
        pt[0] -= (f[1][1] * r[0] - f[0][1] * r[1]) / det;
        pt[1] -= (-f[1][0] * r[0] + f[0][0] * r[1]) / det;
    }
    Err(fail("no convergence in 50 iterations".into()))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deformation whose IPS map `ψ(x) = x − u(x)` folds the strip `x_2 ∈ [0, 1]`: for
    /// `x_1 ≤ 1` it is the identity, beyond it `ψ(x) = (2 − x_1, x_2)` (reflected at `x_1 = 1`,
    /// `u = (2x_1 − 2, 0)`), so every `X̂` with `X̂_1 ∈ [0, 1)` has the material preimage
    /// `x = X̂` and the second one `(2 − X̂_1, X̂_2)`, whose `J = −1` (a
    /// fold, as beyond the bar's end in csm-1 at g = 8).
    fn folded(x: [f64; 2]) -> Option<([f64; 2], [[f64; 2]; 2])> {
        if !(-1.0..=3.0).contains(&x[0]) || !(-1.0..=2.0).contains(&x[1]) {
            return None;
        }
        if x[0] <= 1.0 {
            Some(([0.0, 0.0], [[0.0; 2]; 2]))
        } else {
            Some(([2.0 * x[0] - 2.0, 0.0], [[2.0, 0.0], [0.0, 0.0]]))
        }
    }

    /// A smooth, fold-free but non-injective IPS map: `ψ(z) = z²` (complex notation, `J =
    /// 4|z|² > 0` away from 0), so every `X̂` has the two preimages `±√X̂`, both with `J > 0`:
    /// a J guard cannot tell them apart.
    fn square(x: [f64; 2]) -> Option<([f64; 2], [[f64; 2]; 2])> {
        if x[0].abs() > 5.0 || x[1].abs() > 5.0 {
            return None;
        }
        let psi = [x[0] * x[0] - x[1] * x[1], 2.0 * x[0] * x[1]];
        let gpsi = [[2.0 * x[0], -2.0 * x[1]], [2.0 * x[1], 2.0 * x[0]]];
        let u = [x[0] - psi[0], x[1] - psi[1]];
        let gu = [
            [1.0 - gpsi[0][0], -gpsi[0][1]],
            [-gpsi[1][0], 1.0 - gpsi[1][1]],
        ];
        Some((u, gu))
    }

    #[test]
    fn rejects_the_reflected_second_preimage() {
        let b = MaterialBranch::by_continuation([0.0, 0.0], [0.9, 1.0], [9, 4], 1e-3, &folded);
        assert_eq!(b.n_unknown(), 0);
        let r = [0.5, 0.5];
        // The material preimage is admitted, the reflected one is not.
        assert!(b.admits([0.5, 0.5], r));
        assert!(!b.admits([1.5, 0.5], r));
        assert!(b.distance([1.5, 0.5], r).unwrap() > 0.99);
        // Outside the grid: no opinion.
        assert!(b.admits([1.5, 0.5], [0.95, 0.5]));
    }

    #[test]
    fn rejects_a_second_preimage_with_positive_jacobian() {
        // The clamped column X̂_1 = 1 has ψ(1) = 1 at its centre: the path starts on the
        // principal branch √X̂ and stays there.
        let b = MaterialBranch::by_continuation([1.0, -0.1], [2.0, 0.1], [50, 4], 1e-6, &square);
        assert_eq!(b.n_unknown(), 0);
        let r: [f64; 2] = [1.7, 0.03];
        let (m, a) = (r[0].hypot(r[1]).sqrt(), 0.5 * r[1].atan2(r[0]));
        let root = [m * a.cos(), m * a.sin()];
        let y = b.forward(r).unwrap();
        assert!(
            (root[0] - y[0]).abs() + (root[1] - y[1]).abs() < 1e-4,
            "{root:?} vs {y:?}"
        );
        assert!(b.admits(y, r));
        // −√X̂ is a preimage too (ψ(−z) = ψ(z)), with J = 4|z|² > 0, and is rejected.
        assert!(!b.admits([-root[0], -root[1]], r));
    }
}
