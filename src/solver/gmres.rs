//! Restarted, right-preconditioned GMRES(m) (Saad & Schultz 1986; Saad, *Iterative Methods for
//! Sparse Linear Systems*, 2nd ed. 2003, Alg. 6.9 with right preconditioning, §9.3.2).
//!
//! GMRES minimizes `‖b − A x‖₂` over `x₀ + M⁻¹ K_k(A M⁻¹, r₀)`: the Arnoldi process builds an
//! orthonormal basis `V_k` of the Krylov space of `A M⁻¹` (modified Gram–Schmidt), Givens
//! rotations reduce the Hessenberg matrix to triangular form and give the residual norm of the
//! current minimizer without forming it. With *right* preconditioning that norm is the true
//! residual norm of the unpreconditioned system (up to rounding), so the tolerance is a bound
//! on `‖b − A x‖ / ‖b‖`. After every restart cycle the true residual is recomputed.
//!
//! # Determinism
//! Operator applications may run in parallel by rows ([`ParallelMatrix`]); the inner products
//! are summed over fixed chunks of [`CHUNK`] entries, the chunk sums then in chunk order, so
//! the result does not depend on the number of rayon threads.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::solver::sparse::SparseMatrix;

/// Entries per chunk of the deterministic parallel reductions.
pub const CHUNK: usize = 8192;

/// A linear map `y = A x` on vectors of length [`LinearOperator::n`].
pub trait LinearOperator: Sync {
    /// Dimension.
    fn n(&self) -> usize;
    /// `y = A x` (overwrites `y`).
    fn apply(&self, x: &[f64], y: &mut [f64]);
}

/// A preconditioner `z ≈ A⁻¹ r`. It must be a fixed linear map (GMRES, not FGMRES).
pub trait Preconditioner: Sync {
    /// `z = M⁻¹ r` (overwrites `z`).
    ///
    /// # Errors
    /// If the preconditioner fails (e.g. its coarse solve).
    fn apply(&self, r: &[f64], z: &mut [f64]) -> Result<()>;
    /// Short name for reports and error messages.
    fn name(&self) -> String;
}

/// The identity preconditioner (plain GMRES).
#[derive(Clone, Copy, Debug, Default)]
pub struct Identity;

impl Preconditioner for Identity {
    fn apply(&self, r: &[f64], z: &mut [f64]) -> Result<()> {
        z.copy_from_slice(r);
        Ok(())
    }
    fn name(&self) -> String {
        "none".into()
    }
}

/// A CSR matrix as an operator whose product runs in parallel by blocks of rows (each row is
/// summed in its own fixed order, so the result is independent of the thread count).
#[derive(Clone, Copy, Debug)]
pub struct ParallelMatrix<'a>(pub &'a SparseMatrix);

impl LinearOperator for ParallelMatrix<'_> {
    fn n(&self) -> usize {
        self.0.n_rows()
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        par_matvec(self.0, x, y);
    }
}

impl LinearOperator for SparseMatrix {
    fn n(&self) -> usize {
        self.n_rows()
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        par_matvec(self, x, y);
    }
}

/// `y = A x` in parallel by blocks of rows.
pub fn par_matvec(a: &SparseMatrix, x: &[f64], y: &mut [f64]) {
    assert_eq!(x.len(), a.n_cols());
    assert_eq!(y.len(), a.n_rows());
    let p = a.pattern();
    let (rp, ci, v) = (p.row_ptr(), p.col_idx(), a.values());
    y.par_chunks_mut(1024).enumerate().for_each(|(b, ys)| {
        for (k, yr) in ys.iter_mut().enumerate() {
            let r = b * 1024 + k;
            let mut s = 0.0;
            for j in rp[r]..rp[r + 1] {
                s += v[j] * x[ci[j]];
            }
            *yr = s;
        }
    });
}

/// `r = b − A x` in parallel by blocks of rows.
pub fn par_residual(a: &SparseMatrix, x: &[f64], b: &[f64], r: &mut [f64]) {
    let p = a.pattern();
    let (rp, ci, v) = (p.row_ptr(), p.col_idx(), a.values());
    r.par_chunks_mut(1024).enumerate().for_each(|(blk, rs)| {
        for (k, rr) in rs.iter_mut().enumerate() {
            let i = blk * 1024 + k;
            let mut s = b[i];
            for j in rp[i]..rp[i + 1] {
                s -= v[j] * x[ci[j]];
            }
            *rr = s;
        }
    });
}

/// Inner product, deterministic for any thread count (fixed chunks, summed in order).
pub fn dot(a: &[f64], b: &[f64]) -> f64 {
    debug_assert_eq!(a.len(), b.len());
    if a.len() <= CHUNK {
        return a.iter().zip(b).map(|(x, y)| x * y).sum();
    }
    let parts: Vec<f64> = a
        .par_chunks(CHUNK)
        .zip(b.par_chunks(CHUNK))
        .map(|(x, y)| x.iter().zip(y).map(|(p, q)| p * q).sum::<f64>())
        .collect();
    parts.iter().sum()
}

/// Euclidean norm ([`dot`]).
pub fn norm(a: &[f64]) -> f64 {
    dot(a, a).sqrt()
}

/// `y += alpha x`, in parallel.
pub fn axpy(alpha: f64, x: &[f64], y: &mut [f64]) {
    y.par_chunks_mut(CHUNK)
        .zip(x.par_chunks(CHUNK))
        .for_each(|(ys, xs)| ys.iter_mut().zip(xs).for_each(|(p, q)| *p += alpha * q));
}

/// Settings of [`gmres`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GmresSettings {
    /// Restart length `m` (Krylov vectors kept).
    pub restart: usize,
    /// Relative tolerance: stop when `‖b − A x‖ ≤ rel_tol ‖b‖`.
    pub rel_tol: f64,
    /// Absolute tolerance: also stop when `‖b − A x‖ ≤ abs_tol`.
    pub abs_tol: f64,
    /// Maximal number of iterations (preconditioned operator applications), all cycles.
    pub max_iter: usize,
}

impl Default for GmresSettings {
    fn default() -> Self {
        Self {
            restart: 50,
            rel_tol: 1e-8,
            abs_tol: 0.0,
            max_iter: 500,
        }
    }
}

/// What a successful [`gmres`] run did.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize)]
pub struct GmresReport {
    /// Iterations (preconditioned operator applications).
    pub iterations: usize,
    /// `‖b − A x_k‖ / ‖b‖` for `k = 0, 1, …` (Arnoldi estimates; at restarts and at the end the
    /// recomputed true residual).
    pub residual_history: Vec<f64>,
    /// The final true relative residual.
    pub relative_residual: f64,
}

/// Solves `A x = b` by right-preconditioned restarted GMRES(m), starting from the given `x`.
///
/// # Errors
/// [`Error::LinearSolver`] naming `GMRES(m)` and the preconditioner, with the iteration count
/// and the residual reached, if the tolerance is not met within `max_iter` iterations, if a
/// NaN or infinity appears, or if the preconditioner fails.
pub fn gmres(
    a: &dyn LinearOperator,
    m: &dyn Preconditioner,
    b: &[f64],
    x: &mut [f64],
    settings: &GmresSettings,
) -> Result<GmresReport> {
    let n = a.n();
    let name = format!("GMRES({}) + {}", settings.restart, m.name());
    let fail = |it: usize, res: f64, why: &str| Error::LinearSolver {
        solver: name.clone(),
        reason: format!(
            "{why} after {it} iterations: relative residual {res:.3e} (tolerance {:.1e})",
            settings.rel_tol
        ),
    };
    assert_eq!(b.len(), n);
    assert_eq!(x.len(), n);
    let restart = settings.restart.max(1);
    let bnorm = norm(b);
    let mut report = GmresReport::default();
    if bnorm == 0.0 {
        x.iter_mut().for_each(|v| *v = 0.0);
        report.residual_history.push(0.0);
        return Ok(report);
    }
    if !bnorm.is_finite() {
        return Err(fail(0, f64::NAN, "non-finite right-hand side"));
    }
    let target = (settings.rel_tol * bnorm).max(settings.abs_tol);
    let mut r = vec![0.0; n];
    let mut w = vec![0.0; n];
    let mut z = vec![0.0; n];
    let mut v: Vec<Vec<f64>> = Vec::with_capacity(restart + 1);
    let mut h = vec![vec![0.0; restart]; restart + 1]; // h[i][j], column j
    let mut cs = vec![0.0; restart];
    let mut sn = vec![0.0; restart];
    let mut g = vec![0.0; restart + 1];
    let mut it = 0usize;
    loop {
        // True residual.
        a.apply(x, &mut w);
        r.par_iter_mut()
            .zip(b.par_iter().zip(&w))
            .for_each(|(ri, (bi, wi))| *ri = bi - wi);
        let beta = norm(&r);
        let rel = beta / bnorm;
        if report.residual_history.is_empty() || it > 0 {
            report.residual_history.push(rel);
        }
        if !beta.is_finite() {
            return Err(fail(it, rel, "non-finite residual"));
        }
        report.relative_residual = rel;
        report.iterations = it;
        if beta <= target {
            return Ok(report);
        }
        if it >= settings.max_iter {
            return Err(fail(it, rel, "no convergence"));
        }
        // Arnoldi cycle.
        // Basis vectors are kept across restarts (no fresh allocation per cycle).
        if v.is_empty() {
            v.push(vec![0.0; n]);
        }
        v[0].par_iter_mut()
            .zip(&r)
            .for_each(|(e, ri)| *e = ri / beta);
        g.iter_mut().for_each(|e| *e = 0.0);
        g[0] = beta;
        let mut k = 0;
        let mut est = beta;
        while k < restart && it < settings.max_iter {
            m.apply(&v[k], &mut z)?;
            a.apply(&z, &mut w);
            // Modified Gram–Schmidt.
            for i in 0..=k {
                let hik = dot(&w, &v[i]);
                h[i][k] = hik;
                axpy(-hik, &v[i], &mut w);
            }
            let hk1 = norm(&w);
            h[k + 1][k] = hk1;
            // Apply the previous rotations to the new column, then a new one.
            for i in 0..k {
                let t = cs[i] * h[i][k] + sn[i] * h[i + 1][k];
                h[i + 1][k] = -sn[i] * h[i][k] + cs[i] * h[i + 1][k];
                h[i][k] = t;
            }
            let d = h[k][k].hypot(hk1);
            if !d.is_finite() {
                return Err(fail(it, est / bnorm, "non-finite Arnoldi vector"));
            }
            if d == 0.0 {
                // Breakdown with zero column: the operator is singular on the Krylov space.
                return Err(fail(it, est / bnorm, "breakdown (singular operator)"));
            }
            cs[k] = h[k][k] / d;
            sn[k] = hk1 / d;
            h[k][k] = d;
            h[k + 1][k] = 0.0;
            g[k + 1] = -sn[k] * g[k];
            g[k] *= cs[k];
            est = g[k + 1].abs();
            it += 1;
            k += 1;
            report.residual_history.push(est / bnorm);
            if est <= target || hk1 == 0.0 {
                break;
            }
            if v.len() <= k {
                v.push(vec![0.0; n]);
            }
            v[k].par_iter_mut()
                .zip(&w)
                .for_each(|(e, wi)| *e = wi / hk1);
        }
        // y = H⁻¹ g (upper triangular k × k), x += M⁻¹ (V y).
        let mut y = vec![0.0; k];
        for i in (0..k).rev() {
            let mut s = g[i];
            for j in i + 1..k {
                s -= h[i][j] * y[j];
            }
            y[i] = s / h[i][i];
        }
        w.iter_mut().for_each(|e| *e = 0.0);
        for (i, yi) in y.iter().enumerate() {
            axpy(*yi, &v[i], &mut w);
        }
        m.apply(&w, &mut z)?;
        axpy(1.0, &z, x);
        // The Arnoldi estimate is replaced by the recomputed residual at the loop head.
        report.residual_history.pop();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::sparse::SparsityPattern;
    use std::sync::Arc;

    /// A nonsymmetric tridiagonal convection–diffusion matrix `tridiag(-1 - c, 2, -1 + c)`.
    fn convection_diffusion(n: usize, c: f64) -> SparseMatrix {
        let rows: Vec<Vec<usize>> = (0..n)
            .map(|i| (i.saturating_sub(1)..(i + 2).min(n)).collect())
            .collect();
        let mut a = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(n, &rows)));
        for i in 0..n {
            a.add(i, i, 2.0);
            if i > 0 {
                a.add(i, i - 1, -1.0 - c);
            }
            if i + 1 < n {
                a.add(i, i + 1, -1.0 + c);
            }
        }
        a
    }

    struct Jacobi(Vec<f64>);
    impl Preconditioner for Jacobi {
        fn apply(&self, r: &[f64], z: &mut [f64]) -> Result<()> {
            z.iter_mut()
                .zip(r.iter().zip(&self.0))
                .for_each(|(z, (r, d))| *z = r / d);
            Ok(())
        }
        fn name(&self) -> String {
            "Jacobi".into()
        }
    }

    #[test]
    fn solves_a_nonsymmetric_system_with_and_without_restarts() {
        let n = 60;
        let a = convection_diffusion(n, 0.4);
        let xe: Vec<f64> = (0..n).map(|i| (i as f64 * 0.3).sin() + 1.0).collect();
        let mut b = vec![0.0; n];
        a.matvec_into(&xe, &mut b);
        for restart in [n, 10] {
            let mut x = vec![0.0; n];
            let s = GmresSettings {
                restart,
                rel_tol: 1e-10,
                max_iter: 2000,
                ..Default::default()
            };
            let rep = gmres(&a, &Identity, &b, &mut x, &s).unwrap();
            assert!(rep.relative_residual <= 1e-10, "{rep:?}");
            let err: f64 = x
                .iter()
                .zip(&xe)
                .map(|(p, q)| (p - q).abs())
                .fold(0.0, f64::max);
            assert!(err < 1e-7, "restart {restart}: error {err}");
            // Full GMRES terminates in at most n steps; the history decreases monotonically.
            if restart == n {
                assert!(rep.iterations <= n);
            }
            assert!(rep
                .residual_history
                .windows(2)
                .all(|w| w[1] <= w[0] * (1.0 + 1e-8)));
        }
        // Jacobi right preconditioning converges to the same solution.
        let mut x = vec![0.0; n];
        let rep = gmres(
            &a,
            &Jacobi(vec![2.0; n]),
            &b,
            &mut x,
            &GmresSettings::default(),
        )
        .unwrap();
        assert!(rep.relative_residual <= 1e-8);
    }

    #[test]
    fn errors_name_the_solver_and_the_residual() {
        let a = convection_diffusion(100, 0.1);
        let b = vec![1.0; 100];
        let mut x = vec![0.0; 100];
        let s = GmresSettings {
            restart: 5,
            rel_tol: 1e-12,
            max_iter: 3,
            ..Default::default()
        };
        let e = gmres(&a, &Identity, &b, &mut x, &s)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("GMRES(5)") && e.contains("after 3 iterations"),
            "{e}"
        );
        // A singular matrix (zero row and column) with the right-hand side in its kernel's
        // complement direction: breakdown.
        let mut z =
            SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(2, &[vec![0], vec![1]])));
        z.add(0, 0, 1.0);
        let mut x = vec![0.0; 2];
        let e = gmres(
            &z,
            &Identity,
            &[0.0, 1.0],
            &mut x,
            &GmresSettings::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("GMRES") && e.contains("singular"), "{e}");
        // NaN in the right-hand side.
        let e = gmres(
            &z,
            &Identity,
            &[f64::NAN, 1.0],
            &mut x,
            &GmresSettings::default(),
        )
        .unwrap_err()
        .to_string();
        assert!(e.contains("non-finite"), "{e}");
    }

    #[test]
    fn dot_does_not_depend_on_the_thread_count() {
        let a: Vec<f64> = (0..100_000)
            .map(|i| ((i * 7919) % 1000) as f64 * 1e-3 - 0.4)
            .collect();
        let b: Vec<f64> = (0..100_000)
            .map(|i| ((i * 104_729) % 997) as f64 * 1e-2)
            .collect();
        let one = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap()
            .install(|| dot(&a, &b));
        let three = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap()
            .install(|| dot(&a, &b));
        assert_eq!(one.to_bits(), three.to_bits());
    }
}
