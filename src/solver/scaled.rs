//! Row and column equilibration in front of the direct LU.

use std::sync::Arc;

use crate::error::Result;
use crate::solver::direct::DirectSolver;
use crate::solver::sparse::SparseMatrix;

/// [`DirectSolver`] on the equilibrated matrix `R A C` (`R`, `C` diagonal: every row, then
/// every column scaled to largest entry 1), `x = C (RAC)^{-1} R b`.
///
/// Why: the monolithic matrix mixes rows of very different size (solid stiffness `μ_s`
/// against the deformation equation `s_d h²/k`, the fluid extension `α_u`, the pressure rows
/// `h` and `α_p`); the LU's partial pivoting then pivots off the diagonal and fills in.
pub struct ScaledSolver {
    inner: DirectSolver,
    row: Vec<f64>,
    col: Vec<f64>,
    scaled: Option<SparseMatrix>,
}

impl ScaledSolver {
    /// Wraps `inner`.
    pub fn new(inner: DirectSolver) -> Self {
        Self {
            inner,
            row: Vec::new(),
            col: Vec::new(),
            scaled: None,
        }
    }
}

impl crate::solver::direct::LinearSolver for ScaledSolver {
    fn factorize(&mut self, a: &SparseMatrix) -> Result<()> {
        let pat = a.pattern().clone();
        let n = a.n_rows();
        let (rp, ci) = (pat.row_ptr(), pat.col_idx());
        let vals = a.values();
        self.row = (0..n)
            .map(|i| {
                let m = vals[rp[i]..rp[i + 1]]
                    .iter()
                    .fold(0.0f64, |m, v| m.max(v.abs()));
                if m > 0.0 {
                    1.0 / m
                } else {
                    1.0
                }
            })
            .collect();
        let mut cmax = vec![0.0f64; n];
        for i in 0..n {
            for k in rp[i]..rp[i + 1] {
                cmax[ci[k]] = cmax[ci[k]].max((vals[k] * self.row[i]).abs());
            }
        }
        self.col = cmax
            .iter()
            .map(|&m| if m > 0.0 { 1.0 / m } else { 1.0 })
            .collect();
        let b = self
            .scaled
            .get_or_insert_with(|| SparseMatrix::zeros(pat.clone()));
        if !Arc::ptr_eq(b.pattern(), &pat) {
            *b = SparseMatrix::zeros(pat.clone());
        }
        let bv = b.values_mut();
        for i in 0..n {
            for k in rp[i]..rp[i + 1] {
                bv[k] = vals[k] * self.row[i] * self.col[ci[k]];
            }
        }
        self.inner.factorize(b)
    }
    fn solve_in_place(&self, b: &mut [f64]) -> Result<()> {
        for (v, r) in b.iter_mut().zip(&self.row) {
            *v *= r;
        }
        self.inner.solve_in_place(b)?;
        for (v, c) in b.iter_mut().zip(&self.col) {
            *v *= c;
        }
        Ok(())
    }
    fn solve_transpose_in_place(&self, b: &mut [f64]) -> Result<()> {
        for (v, c) in b.iter_mut().zip(&self.col) {
            *v *= c;
        }
        self.inner.solve_transpose_in_place(b)?;
        for (v, r) in b.iter_mut().zip(&self.row) {
            *v *= r;
        }
        Ok(())
    }
    fn name(&self) -> &str {
        "equilibrated direct LU (faer)"
    }
}
