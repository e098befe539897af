//! Compressed sparse row (CSR) matrices with a fixed, shared sparsity pattern.
//!
//! One [`SparsityPattern`] is built per mesh (and per set of constraints) and shared by every
//! matrix assembled on that mesh through an [`Arc`], so refactorizations can reuse the symbolic
//! analysis of the pattern. Column indices in each row are sorted and unique.

use std::sync::Arc;

/// The nonzero structure of a sparse matrix in CSR form.
///
/// Invariants: `row_ptr.len() == n_rows + 1`, `row_ptr[0] == 0`, `row_ptr` is non-decreasing,
/// and the column indices of each row are strictly increasing and `< n_cols`.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct SparsityPattern {
    n_rows: usize,
    n_cols: usize,
    row_ptr: Vec<usize>,
    col_idx: Vec<usize>,
}

impl SparsityPattern {
    /// Builds a pattern from CSR arrays.
    ///
    /// # Panics
    /// If the arrays violate the invariants documented on the type.
    pub fn new(n_rows: usize, n_cols: usize, row_ptr: Vec<usize>, col_idx: Vec<usize>) -> Self {
        assert_eq!(
            row_ptr.len(),
            n_rows + 1,
            "row_ptr must have n_rows + 1 entries"
        );
        assert_eq!(row_ptr[0], 0);
        assert_eq!(*row_ptr.last().unwrap(), col_idx.len());
        for r in 0..n_rows {
            let row = &col_idx[row_ptr[r]..row_ptr[r + 1]];
            assert!(
                row.windows(2).all(|w| w[0] < w[1]),
                "row {r}: columns not strictly increasing"
            );
            assert!(
                row.iter().all(|&c| c < n_cols),
                "row {r}: column out of range"
            );
        }
        Self {
            n_rows,
            n_cols,
            row_ptr,
            col_idx,
        }
    }

    /// Builds a pattern from CSR arrays that the caller guarantees to satisfy the invariants
    /// (checked in debug builds only); for the pattern builder of the dof handler.
    pub(crate) fn new_trusted(
        n_rows: usize,
        n_cols: usize,
        row_ptr: Vec<usize>,
        col_idx: Vec<usize>,
    ) -> Self {
        if cfg!(debug_assertions) {
            return Self::new(n_rows, n_cols, row_ptr, col_idx);
        }
        assert_eq!(row_ptr.len(), n_rows + 1);
        assert_eq!(*row_ptr.last().unwrap(), col_idx.len());
        Self {
            n_rows,
            n_cols,
            row_ptr,
            col_idx,
        }
    }

    /// Builds a pattern from per-row column lists (each sorted and unique).
    pub fn from_rows(n_cols: usize, rows: &[Vec<usize>]) -> Self {
        let mut row_ptr = Vec::with_capacity(rows.len() + 1);
        row_ptr.push(0);
        let nnz: usize = rows.iter().map(Vec::len).sum();
        let mut col_idx = Vec::with_capacity(nnz);
        for row in rows {
            col_idx.extend_from_slice(row);
            row_ptr.push(col_idx.len());
        }
        Self::new(rows.len(), n_cols, row_ptr, col_idx)
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.n_rows
    }

    /// Number of columns.
    pub fn n_cols(&self) -> usize {
        self.n_cols
    }

    /// Number of stored entries.
    pub fn n_nonzeros(&self) -> usize {
        self.col_idx.len()
    }

    /// Row pointer array (`n_rows + 1` entries).
    pub fn row_ptr(&self) -> &[usize] {
        &self.row_ptr
    }

    /// Column indices of all rows, concatenated.
    pub fn col_idx(&self) -> &[usize] {
        &self.col_idx
    }

    /// Sorted column indices of row `r`.
    pub fn row(&self, r: usize) -> &[usize] {
        &self.col_idx[self.row_ptr[r]..self.row_ptr[r + 1]]
    }

    /// Position of entry `(r, c)` in the value array, if it is stored.
    #[inline]
    pub fn find(&self, r: usize, c: usize) -> Option<usize> {
        let start = self.row_ptr[r];
        self.row(r).binary_search(&c).ok().map(|k| start + k)
    }
}

/// A CSR matrix: a shared pattern and one value per stored entry.
#[derive(Clone, Debug)]
pub struct SparseMatrix {
    pattern: Arc<SparsityPattern>,
    values: Vec<f64>,
}

impl SparseMatrix {
    /// The zero matrix on `pattern`.
    pub fn zeros(pattern: Arc<SparsityPattern>) -> Self {
        let values = vec![0.0; pattern.n_nonzeros()];
        Self { pattern, values }
    }

    /// The shared pattern.
    pub fn pattern(&self) -> &Arc<SparsityPattern> {
        &self.pattern
    }

    /// Number of rows.
    pub fn n_rows(&self) -> usize {
        self.pattern.n_rows
    }

    /// Number of columns.
    pub fn n_cols(&self) -> usize {
        self.pattern.n_cols
    }

    /// Stored values, in pattern order.
    pub fn values(&self) -> &[f64] {
        &self.values
    }

    /// Mutable stored values, in pattern order.
    pub fn values_mut(&mut self) -> &mut [f64] {
        &mut self.values
    }

    /// Sets every stored value to zero, keeping the pattern.
    pub fn set_zero(&mut self) {
        self.values.iter_mut().for_each(|v| *v = 0.0);
    }

    /// The value at `(r, c)`; zero if the entry is not stored.
    pub fn get(&self, r: usize, c: usize) -> f64 {
        self.pattern.find(r, c).map_or(0.0, |k| self.values[k])
    }

    /// Adds `v` to entry `(r, c)`.
    ///
    /// # Panics
    /// If `(r, c)` is not in the pattern.
    #[inline]
    pub fn add(&mut self, r: usize, c: usize, v: f64) {
        let k = self
            .pattern
            .find(r, c)
            .unwrap_or_else(|| panic!("entry ({r}, {c}) not in the sparsity pattern"));
        self.values[k] += v;
    }

    /// `y = A x`.
    pub fn matvec_into(&self, x: &[f64], y: &mut [f64]) {
        debug_assert_eq!(x.len(), self.n_cols());
        debug_assert_eq!(y.len(), self.n_rows());
        let p = &*self.pattern;
        for (r, yr) in y.iter_mut().enumerate() {
            let mut s = 0.0;
            for k in p.row_ptr[r]..p.row_ptr[r + 1] {
                s += self.values[k] * x[p.col_idx[k]];
            }
            *yr = s;
        }
    }

    /// `y = Aᵀ x`.
    pub fn matvec_transpose_into(&self, x: &[f64], y: &mut [f64]) {
        debug_assert_eq!(x.len(), self.n_rows());
        debug_assert_eq!(y.len(), self.n_cols());
        y.iter_mut().for_each(|v| *v = 0.0);
        let p = &*self.pattern;
        for (r, &xr) in x.iter().enumerate() {
            for k in p.row_ptr[r]..p.row_ptr[r + 1] {
                y[p.col_idx[k]] += self.values[k] * xr;
            }
        }
    }
}

/// Small test matrices shared by the solver tests.
#[cfg(test)]
pub(crate) mod test_matrices {
    use super::{SparseMatrix, SparsityPattern};
    use std::sync::Arc;

    /// 2D 5-point Laplacian on an `m x m` grid (Dirichlet), plus a nonsymmetric upwind
    /// convection term of strength `c` in x and `0.5 c` in y, plus `shift` on the diagonal.
    pub(crate) fn convection_diffusion(m: usize, c: f64, shift: f64) -> SparseMatrix {
        let idx = |i: usize, j: usize| i * m + j;
        let mut rows = Vec::with_capacity(m * m);
        for i in 0..m {
            for j in 0..m {
                let mut r = vec![idx(i, j)];
                if i > 0 {
                    r.push(idx(i - 1, j));
                }
                if i + 1 < m {
                    r.push(idx(i + 1, j));
                }
                if j > 0 {
                    r.push(idx(i, j - 1));
                }
                if j + 1 < m {
                    r.push(idx(i, j + 1));
                }
                r.sort_unstable();
                rows.push(r);
            }
        }
        let mut a = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(m * m, &rows)));
        for i in 0..m {
            for j in 0..m {
                let k = idx(i, j);
                a.add(k, k, 4.0 + c + 0.5 * c + shift);
                if i > 0 {
                    a.add(k, idx(i - 1, j), -1.0 - 0.5 * c);
                }
                if i + 1 < m {
                    a.add(k, idx(i + 1, j), -1.0);
                }
                if j > 0 {
                    a.add(k, idx(i, j - 1), -1.0 - c);
                }
                if j + 1 < m {
                    a.add(k, idx(i, j + 1), -1.0);
                }
            }
        }
        a
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn find_add_and_products() {
        // [[2, 1, 0], [0, 3, 4], [5, 0, 6]]
        let p = Arc::new(SparsityPattern::from_rows(
            3,
            &[vec![0, 1], vec![1, 2], vec![0, 2]],
        ));
        let mut a = SparseMatrix::zeros(p);
        for (r, c, v) in [
            (0, 0, 2.0),
            (0, 1, 1.0),
            (1, 1, 3.0),
            (1, 2, 4.0),
            (2, 0, 5.0),
            (2, 2, 6.0),
        ] {
            a.add(r, c, v);
        }
        assert_eq!(a.get(1, 0), 0.0);
        let x = [1.0, 2.0, 3.0];
        let mut y = [0.0; 3];
        a.matvec_into(&x, &mut y);
        assert_eq!(y, [4.0, 18.0, 23.0]);
        a.matvec_transpose_into(&x, &mut y);
        assert_eq!(y, [17.0, 7.0, 26.0]);
    }
}
