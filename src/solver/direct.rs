//! Sparse direct solution of the linear systems `A x = b` and `Aᵀ x = b` by LU factorization
//! (faer's sparse LU with partial pivoting and a fill-reducing column ordering).
//!
//! This module owns the [`LinearSolver`] trait (the interface Newton and the adjoint/dual
//! solves use, so that an iterative solver can be swapped in later) and its direct
//! implementation [`DirectSolver`].
//!
//! # Conventions
//!
//! * Matrices are the crate's CSR [`SparseMatrix`]; they must be square.
//! * The symbolic analysis (column ordering, elimination tree, supernodal structure) depends
//!   only on the [`SparsityPattern`]. It is computed on the first [`LinearSolver::factorize`]
//!   and kept; later factorizations with the *same pattern* (the same `Arc`, or an equal pattern
//!   behind another `Arc`) only redo the numeric factorization. A different pattern triggers a
//!   new symbolic analysis.
//! * **No copy of the structure.** The CSR arrays of `A` (`row_ptr`, `col_idx`, values) are
//!   exactly the CSC arrays of `Aᵀ`, so faer is handed `Aᵀ` as a zero-copy CSC view and
//!   factorizes `Aᵀ = P₁ᵀ L U P₂`. A solve with `A` is then a *transposed* solve with these
//!   factors and a solve with `Aᵀ` is a plain one. Partial (row) pivoting of `Aᵀ` is column
//!   pivoting of `A`; both are equally stable.
//! * Singularity: faer reports structurally singular matrices itself. A numerically zero pivot
//!   is not reported by faer (it divides by zero), so after every numeric factorization one
//!   probe solve with a right-hand side of ones is made and a non-finite result is reported as
//!   a singular matrix. Every solve also checks its result for NaN/inf.
//! * All failures are [`Error::LinearSolver`] with `solver = "direct LU (faer)"`; no
//!   user-reachable path panics.
//! * Fill-reducing ordering ([`Ordering`]): by default faer's own pipeline (COLAMD, then an
//!   automatic choice between simplicial and supernodal LU). [`Ordering::Amd`] orders
//!   `A + Aᵀ` with AMD and drives faer's supernodal LU directly; it gives much less fill on
//!   finite-element patterns, *but* faer's supernodal LU allocates the static structure
//!   bound of the column elimination tree (the Cholesky factor of `AᵀA`), which COLAMD
//!   minimizes and AMD does not; with AMD that bound is far larger, so time and memory are
//!   several times worse (see `tests::ordering_benchmark`). Keep the default.
//! * [`Ordering::NestedDissection`] orders the compressed node graph of `A + Aᵀ` by nested
//!   dissection ([`ordering`]) and drives faer's supernodal LU directly. faer's numeric
//!   supernodal LU computes the row and column structure of every supernode *dynamically*
//!   (from `A`, the pivots and the descendants' blocks); of the symbolic analysis it uses only
//!   the partition of the columns into supernodes. faer derives that partition from the
//!   Cholesky structure of `XᵀX` for the matrix `X` it is given; passing `A` gives `AᵀA`,
//!   whose supernodes under an `A + Aᵀ` ordering are far too wide (the AMD problem above:
//!   7x the memory of COLAMD on the DFG level-4 Jacobian with nested dissection). Here `X` is
//!   instead the node-pair incidence matrix of the node graph, whose `XᵀX` has the pattern of
//!   `A + Aᵀ`, so the supernodes follow the fill of an LU without off-structure pivoting
//!   (the separators). Any contiguous partition gives a correct factorization; pivoting
//!   beyond that structure only adds fill. A symmetric permutation (rows too) would not
//!   change anything: the row order is chosen by partial pivoting inside each supernode.
//!   faer keeps every supernode's update block until it is consumed, which costs as much
//!   memory as COLAMD under ND; the multifrontal LU with the same ordering
//!   ([`crate::solver::multifrontal::MultifrontalSolver`]) frees them at once and needs 2.6–5×
//!   less memory (`docs/PERFORMANCE.md`).
//! * Parallelism defaults to [`Par::Seq`] (faster than rayon on small core counts); see
//!   [`DirectSolver::with_parallelism`].

use std::sync::Arc;
use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack, StackReq};
use faer::perm::PermRef;
use faer::sparse::linalg::lu::supernodal::{
    factorize_supernodal_numeric_lu, factorize_supernodal_numeric_lu_scratch,
    factorize_supernodal_symbolic_lu, factorize_supernodal_symbolic_lu_scratch, SupernodalLu,
    SymbolicSupernodalLu,
};
use faer::sparse::linalg::lu::{factorize_symbolic_lu, LuRef, NumericLu, SymbolicLu};
use faer::sparse::linalg::{amd, qr};
use faer::sparse::{SparseColMatRef, SymbolicSparseColMatRef};
use faer::{Conj, MatMut, Par};

use crate::error::{Error, Result};
use crate::solver::ordering::{self, NestedDissectionParams, NodeGraph};
use crate::solver::sparse::{SparseMatrix, SparsityPattern};

/// Name reported in [`Error::LinearSolver`] and by [`LinearSolver::name`].
const SOLVER_NAME: &str = "direct LU (faer)";

/// Builds the crate error for this solver.
fn lu_error(reason: impl Into<String>) -> Error {
    Error::LinearSolver {
        solver: SOLVER_NAME.into(),
        reason: reason.into(),
    }
}

/// A solver for square sparse linear systems `A x = b` and `Aᵀ x = b`.
///
/// Usage: [`factorize`](LinearSolver::factorize) (or otherwise set up) once per matrix, then
/// any number of [`solve_in_place`](LinearSolver::solve_in_place) /
/// [`solve_transpose_in_place`](LinearSolver::solve_transpose_in_place) calls.
pub trait LinearSolver {
    /// Prepares the solver for the matrix `a` (for a direct solver: computes its factorization).
    ///
    /// # Errors
    /// [`Error::LinearSolver`] if `a` is not square, contains non-finite values, is singular,
    /// or the factorization fails for another reason (e.g. out of memory). After an error the
    /// solver holds no usable factorization until the next successful call.
    fn factorize(&mut self, a: &SparseMatrix) -> Result<()>;

    /// Overwrites `b` with the solution `x` of `A x = b`, `A` being the last factorized matrix.
    ///
    /// # Errors
    /// [`Error::LinearSolver`] if no factorization is available, `b.len()` differs from the
    /// matrix dimension, or the solution is not finite.
    fn solve_in_place(&self, b: &mut [f64]) -> Result<()>;

    /// Overwrites `b` with the solution `x` of `Aᵀ x = b`, `A` being the last factorized matrix.
    ///
    /// # Errors
    /// As [`solve_in_place`](LinearSolver::solve_in_place).
    fn solve_transpose_in_place(&self, b: &mut [f64]) -> Result<()>;

    /// A short human-readable name of the solver, for logs and error messages.
    fn name(&self) -> &str;

    /// Tells the solver that the next matrix may differ much from the last one (e.g. the
    /// equations changed at some quadrature points), so reusing work done for the last one is
    /// not worth trying. Solvers that reuse nothing ignore it.
    fn expect_new_matrix(&mut self) {}

    /// Tells the solver the iterate `x` at which the next matrix given to
    /// [`factorize`](LinearSolver::factorize) is the Jacobian (constraints distributed).
    /// Solvers that rediscretize the problem on coarser meshes (the multigrid of
    /// [`crate::solver::mg_solver::GmresMultigrid`]) need it; the default ignores it.
    fn set_linearization_point(&mut self, _x: &[f64]) {}

    /// Iterations of the last successful [`solve_in_place`](LinearSolver::solve_in_place) or
    /// [`solve_transpose_in_place`](LinearSolver::solve_transpose_in_place) of an iterative
    /// solver; `None` for a direct solver (the default).
    fn last_iterations(&self) -> Option<usize> {
        None
    }
}

/// Fill-reducing column ordering used by [`DirectSolver`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Ordering {
    /// COLAMD on the columns of the factorized matrix, faer's default pipeline (which also
    /// chooses between its simplicial and supernodal LU).
    #[default]
    Colamd,
    /// AMD on the pattern of `A + Aᵀ`, always with faer's supernodal LU. Less true fill on
    /// (nearly) symmetric patterns, but faer's supernodes follow the `AᵀA` structure, which is
    /// much larger for this ordering: slower and far more memory (experimental).
    Amd,
    /// Nested dissection of the compressed node graph of `A + Aᵀ`
    /// ([`ordering::nested_dissection`]), always with faer's supernodal LU, whose supernode
    /// partition is taken from the Cholesky structure of `A + Aᵀ` under that ordering (see the
    /// [module documentation](self)). Use [`Ordering::nested_dissection`] for the defaults.
    NestedDissection {
        /// Subgraphs with at most this many nodes are not dissected further.
        leaf_size: usize,
        /// Number of BFS levels per separator (1: separators of `A`; 2: also of `AᵀA`).
        separator_width: usize,
    },
}

impl Ordering {
    /// [`Ordering::NestedDissection`] with the default parameters
    /// ([`NestedDissectionParams::default`]).
    pub fn nested_dissection() -> Self {
        let d = NestedDissectionParams::default();
        Self::NestedDissection {
            leaf_size: d.leaf_size,
            separator_width: d.separator_width,
        }
    }
}

/// Symbolic analysis for the orderings computed outside faer ([`Ordering::Amd`],
/// [`Ordering::NestedDissection`]): faer's high-level `SymbolicLu` cannot take a user
/// ordering, so the supernodal pieces are driven directly.
#[derive(Debug)]
struct PermutedSymbolic {
    col_perm_fwd: Vec<usize>,
    col_perm_inv: Vec<usize>,
    supernodal: SymbolicSupernodalLu<usize>,
    /// CSC structure of the transpose of the factorized matrix (that is, `A` itself in CSC),
    /// needed by the supernodal numeric factorization; empty if the pattern is structurally
    /// symmetric (then it is the CSR structure of `A`, used in place).
    t_col_ptr: Vec<usize>,
    t_row_idx: Vec<usize>,
    /// For each entry of that structure, the position of its value in the CSR value array.
    t_src: Vec<usize>,
}

/// Numeric factors for the orderings of [`PermutedSymbolic`].
#[derive(Debug, Default)]
struct PermutedNumeric {
    lu: SupernodalLu<usize, f64>,
    row_perm_fwd: Vec<usize>,
    row_perm_inv: Vec<usize>,
}

/// Symbolic analysis of `Aᵀ`, by ordering.
#[derive(Debug)]
enum Symbolic {
    Faer(SymbolicLu<usize>),
    Permuted(PermutedSymbolic),
}

/// Sparse LU solver (faer) that keeps the symbolic analysis of the sparsity pattern and reuses
/// it for every numeric refactorization on the same pattern.
///
/// See the [module documentation](self) for the storage convention (faer factorizes `Aᵀ`).
#[derive(Debug)]
pub struct DirectSolver {
    /// Parallelism used for factorization and solves.
    par: Par,
    /// Pattern the symbolic analysis belongs to.
    pattern: Option<Arc<SparsityPattern>>,
    /// Fill-reducing ordering used for the next symbolic analysis.
    ordering: Ordering,
    /// Symbolic factorization of `Aᵀ` for `pattern`.
    symbolic: Option<Symbolic>,
    /// Numeric factors of `Aᵀ` ([`Ordering::Colamd`]); valid only when `factorized` is true.
    numeric: NumericLu<usize, f64>,
    /// Numeric factors of `Aᵀ` (orderings other than COLAMD); valid only when `factorized` is true.
    numeric_amd: PermutedNumeric,
    /// Whether `numeric` holds a successful factorization matching `symbolic`.
    factorized: bool,
    n_factorizations: usize,
    n_symbolic_factorizations: usize,
    last_symbolic_seconds: f64,
    last_numeric_seconds: f64,
}

impl Default for DirectSolver {
    fn default() -> Self {
        Self::new()
    }
}

impl DirectSolver {
    /// A solver with no factorization yet, sequential execution ([`Par::Seq`]).
    pub fn new() -> Self {
        Self {
            par: Par::Seq,
            pattern: None,
            ordering: Ordering::Colamd,
            symbolic: None,
            numeric: NumericLu::new(),
            numeric_amd: PermutedNumeric::default(),
            factorized: false,
            n_factorizations: 0,
            n_symbolic_factorizations: 0,
            last_symbolic_seconds: 0.0,
            last_numeric_seconds: 0.0,
        }
    }

    /// Sets the parallelism of factorization and solves (default [`Par::Seq`]).
    pub fn with_parallelism(mut self, par: Par) -> Self {
        self.par = par;
        self
    }

    /// Sets the fill-reducing ordering (default [`Ordering::Colamd`]). Changing it discards
    /// any symbolic analysis already held.
    pub fn with_ordering(mut self, ordering: Ordering) -> Self {
        if ordering != self.ordering {
            self.ordering = ordering;
            self.pattern = None;
            self.symbolic = None;
            self.factorized = false;
        }
        self
    }

    /// The fill-reducing ordering in use.
    pub fn ordering(&self) -> Ordering {
        self.ordering
    }

    /// The parallelism in use.
    pub fn parallelism(&self) -> Par {
        self.par
    }

    /// Number of successful numeric factorizations so far.
    pub fn n_factorizations(&self) -> usize {
        self.n_factorizations
    }

    /// Number of symbolic analyses computed so far (one per distinct sparsity pattern seen in
    /// sequence).
    pub fn n_symbolic_factorizations(&self) -> usize {
        self.n_symbolic_factorizations
    }

    /// Wall time in seconds of the last symbolic analysis (0 before the first one).
    pub fn last_symbolic_seconds(&self) -> f64 {
        self.last_symbolic_seconds
    }

    /// Wall time in seconds of the last numeric factorization, including the singularity probe
    /// solve (0 before the first one).
    pub fn last_numeric_seconds(&self) -> f64 {
        self.last_numeric_seconds
    }

    /// Whether a usable factorization is held (the last [`LinearSolver::factorize`] succeeded).
    pub fn is_factorized(&self) -> bool {
        self.factorized
    }

    /// Dimension of the factorized matrix, if a factorization is held.
    pub fn dim(&self) -> Option<usize> {
        if self.factorized {
            self.pattern.as_ref().map(|p| p.n_rows())
        } else {
            None
        }
    }

    /// Zero-copy CSC view of `Aᵀ` from the CSR pattern of `A`.
    fn transpose_view(p: &SparsityPattern) -> SymbolicSparseColMatRef<'_, usize> {
        // `SparsityPattern` guarantees `row_ptr` of length n+1, non-decreasing, and sorted,
        // unique, in-range column indices per row, so `new_checked` cannot panic here.
        SymbolicSparseColMatRef::new_checked(p.n_cols(), p.n_rows(), p.row_ptr(), None, p.col_idx())
    }

    /// Makes sure `self.symbolic` belongs to `pattern`, recomputing it if needed.
    fn ensure_symbolic(&mut self, pattern: &Arc<SparsityPattern>) -> Result<()> {
        if let (Some(old), Some(_)) = (&self.pattern, &self.symbolic) {
            if Arc::ptr_eq(old, pattern) {
                return Ok(());
            }
            if **old == **pattern {
                // Same structure behind another Arc: keep the analysis, remember the new Arc
                // so the next check is a pointer comparison.
                self.pattern = Some(Arc::clone(pattern));
                return Ok(());
            }
        }
        self.pattern = None;
        self.symbolic = None;
        self.factorized = false;
        // faer 0.24 does not shrink the internal arrays of a reused `NumericLu` when the
        // dimension changes (its solve then panics on a col_ptr length check), so start over.
        self.numeric = NumericLu::new();
        self.numeric_amd = PermutedNumeric::default();
        let t = Instant::now();
        let symbolic = match self.ordering {
            Ordering::Colamd => Symbolic::Faer(
                factorize_symbolic_lu(Self::transpose_view(pattern), Default::default())
                    .map_err(|e| lu_error(format!("symbolic factorization failed: {e:?}")))?,
            ),
            ordering => Symbolic::Permuted(
                permuted_symbolic(pattern, ordering)
                    .map_err(|e| lu_error(format!("symbolic factorization failed: {e:?}")))?,
            ),
        };
        self.last_symbolic_seconds = t.elapsed().as_secs_f64();
        self.n_symbolic_factorizations += 1;
        self.symbolic = Some(symbolic);
        self.pattern = Some(Arc::clone(pattern));
        Ok(())
    }

    /// Solves with the stored factors of `Aᵀ`; `transpose_of_factors` selects `(Aᵀ)ᵀ = A`.
    fn solve_impl(&self, b: &mut [f64], transpose_of_factors: bool) -> Result<()> {
        let (Some(symbolic), Some(pattern), true) =
            (&self.symbolic, &self.pattern, self.factorized)
        else {
            return Err(lu_error(
                "solve requested before a successful factorization",
            ));
        };
        let n = pattern.n_rows();
        if b.len() != n {
            return Err(lu_error(format!(
                "right-hand side has length {} but the matrix has dimension {n}",
                b.len()
            )));
        }
        let req = match symbolic {
            Symbolic::Faer(s) => s.solve_in_place_scratch::<f64>(1, self.par),
            Symbolic::Permuted(_) => {
                faer::sparse::linalg::lu::supernodal::solve_in_place_scratch::<usize, f64>(
                    n, 1, self.par,
                )
            }
        };
        let mut mem = MemBuffer::try_new(req)
            .map_err(|_| lu_error("out of memory allocating solve workspace"))?;
        let stack = MemStack::new(&mut mem);
        let rhs = MatMut::from_column_major_slice_mut(b, n, 1);
        match symbolic {
            Symbolic::Faer(s) => {
                let lu = LuRef::new_unchecked(s, &self.numeric);
                if transpose_of_factors {
                    lu.solve_transpose_in_place_with_conj(Conj::No, rhs, self.par, stack);
                } else {
                    lu.solve_in_place_with_conj(Conj::No, rhs, self.par, stack);
                }
            }
            Symbolic::Permuted(s) => {
                let num = &self.numeric_amd;
                let row_perm = PermRef::new_checked(&num.row_perm_fwd, &num.row_perm_inv, n);
                let col_perm = PermRef::new_checked(&s.col_perm_fwd, &s.col_perm_inv, n);
                if transpose_of_factors {
                    num.lu.solve_transpose_in_place_with_conj(
                        row_perm,
                        col_perm,
                        Conj::No,
                        rhs,
                        self.par,
                        stack,
                    );
                } else {
                    num.lu.solve_in_place_with_conj(
                        row_perm,
                        col_perm,
                        Conj::No,
                        rhs,
                        self.par,
                        stack,
                    );
                }
            }
        }
        if let Some(i) = b.iter().position(|v| !v.is_finite()) {
            return Err(lu_error(format!(
                "solution is not finite (entry {i} = {}); the matrix is singular or badly \
                 conditioned, or the right-hand side is not finite",
                b[i]
            )));
        }
        Ok(())
    }

    /// Numeric factorization of `Aᵀ` with the current symbolic analysis.
    fn factorize_numeric(&mut self, a: &SparseMatrix) -> Result<()> {
        self.factorized = false;
        let Some(symbolic) = &self.symbolic else {
            return Err(lu_error("internal: no symbolic factorization"));
        };
        let t = Instant::now();
        let at = SparseColMatRef::new(Self::transpose_view(a.pattern()), a.values());
        let oom = |_| lu_error("out of memory allocating factorization workspace");
        let failed = |e| lu_error(format!("numeric factorization failed: {e:?}"));
        match symbolic {
            Symbolic::Faer(symbolic) => {
                let req: StackReq =
                    symbolic.factorize_numeric_lu_scratch::<f64>(self.par, Default::default());
                let mut mem = MemBuffer::try_new(req).map_err(oom)?;
                symbolic
                    .factorize_numeric_lu(
                        &mut self.numeric,
                        at,
                        self.par,
                        MemStack::new(&mut mem),
                        Default::default(),
                    )
                    .map_err(failed)?;
            }
            Symbolic::Permuted(s) => {
                let n = a.n_rows();
                let num = &mut self.numeric_amd;
                // Values of `A` in CSC order; only needed during the factorization.
                let t_val: Vec<f64> = s.t_src.iter().map(|&k| a.values()[k]).collect();
                num.row_perm_fwd.resize(n, 0);
                num.row_perm_inv.resize(n, 0);
                let t_sym = if s.t_col_ptr.is_empty() {
                    Self::transpose_view(a.pattern())
                } else {
                    SymbolicSparseColMatRef::new_checked(n, n, &s.t_col_ptr, None, &s.t_row_idx)
                };
                let t_mat = SparseColMatRef::new(t_sym, &t_val);
                let col_perm = PermRef::new_checked(&s.col_perm_fwd, &s.col_perm_inv, n);
                // faer sizes this workspace by the row count of the matrix the symbolic
                // structure was computed from, which for nested dissection is the node-pair
                // incidence, not `A`; the bound for an `n x n` matrix is added.
                let req = StackReq::any_of(&[
                    factorize_supernodal_numeric_lu_scratch::<usize, f64>(
                        &s.supernodal,
                        Default::default(),
                    ),
                    StackReq::all_of(&[
                        StackReq::new::<usize>(n).array(7),
                        StackReq::new::<usize>(n + 1),
                    ]),
                ]);
                let mut mem = MemBuffer::try_new(req).map_err(oom)?;
                factorize_supernodal_numeric_lu(
                    &mut num.row_perm_fwd,
                    &mut num.row_perm_inv,
                    &mut num.lu,
                    at,
                    t_mat,
                    col_perm,
                    &s.supernodal,
                    self.par,
                    MemStack::new(&mut mem),
                    Default::default(),
                )
                .map_err(failed)?;
            }
        }
        self.factorized = true;
        // faer does not report numerically zero pivots (it divides by them); a probe solve
        // exposes them as non-finite values.
        let mut probe = vec![1.0; a.n_rows()];
        if self.solve_impl(&mut probe, true).is_err() {
            self.factorized = false;
            return Err(lu_error(
                "matrix is numerically singular (zero pivot: the probe solve produced non-finite \
                 values)",
            ));
        }
        self.last_numeric_seconds = t.elapsed().as_secs_f64();
        self.n_factorizations += 1;
        Ok(())
    }
}

/// Symbolic analysis of `Aᵀ` (the CSC view of the CSR pattern of `A`) with a column ordering
/// computed here ([`Ordering::Amd`] or [`Ordering::NestedDissection`]), mirroring what faer's
/// `factorize_symbolic_lu` does after its COLAMD step.
fn permuted_symbolic(
    p: &SparsityPattern,
    ordering: Ordering,
) -> std::result::Result<PermutedSymbolic, String> {
    let n = p.n_rows();
    let nnz = p.n_nonzeros();
    let m = DirectSolver::transpose_view(p);

    // Transpose of `m` (= A in CSC) with the map back to CSR value positions.
    let mut t_col_ptr = vec![0usize; n + 1];
    for &r in p.col_idx() {
        t_col_ptr[r + 1] += 1;
    }
    for j in 0..n {
        t_col_ptr[j + 1] += t_col_ptr[j];
    }
    let mut next = t_col_ptr[..n].to_vec();
    let mut t_row_idx = vec![0usize; nnz];
    let mut t_src = vec![0usize; nnz];
    for c in 0..n {
        for k in p.row_ptr()[c]..p.row_ptr()[c + 1] {
            let r = p.col_idx()[k];
            t_row_idx[next[r]] = c;
            t_src[next[r]] = k;
            next[r] += 1;
        }
    }
    drop(next);

    let (col_perm_fwd, col_perm_inv, graph) = match ordering {
        Ordering::Amd => {
            let mut mem = MemBuffer::try_new(amd::order_scratch::<usize>(n, nnz))
                .map_err(|_| "out of memory".to_string())?;
            let mut fwd = vec![0usize; n];
            let mut inv = vec![0usize; n];
            amd::order(
                &mut fwd,
                &mut inv,
                m,
                amd::Control::default(),
                MemStack::new(&mut mem),
            )
            .map_err(|e| format!("AMD ordering: {e:?}"))?;
            (fwd, inv, None)
        }
        Ordering::NestedDissection {
            leaf_size,
            separator_width,
        } => {
            let params = NestedDissectionParams {
                leaf_size,
                separator_width,
                ..Default::default()
            };
            let (graph, perm) = ordering::nested_dissection(n, p.row_ptr(), p.col_idx(), params);
            (perm.fwd, perm.inv, Some(graph))
        }
        Ordering::Colamd => return Err("internal: COLAMD is faer's own pipeline".into()),
    };
    let col_perm = PermRef::new_checked(&col_perm_fwd, &col_perm_inv, n);
    let supernodal = match graph {
        Some(graph) => {
            // Supernodes from the Cholesky structure of `A + Aᵀ` (see the module docs): the
            // structure of `XᵀX` for the node-pair incidence `X` is that of `A + Aᵀ`.
            let x = NodePairIncidence::new(&graph);
            drop(graph);
            let (xv, xtv) = (x.view(), x.transpose_view());
            ata_supernodes(xv, xtv, col_perm)?
        }
        None => {
            let t = SymbolicSparseColMatRef::new_checked(n, n, &t_col_ptr, None, &t_row_idx);
            ata_supernodes(m, t, col_perm)?
        }
    };
    if t_col_ptr == p.row_ptr() && t_row_idx == p.col_idx() {
        // Structurally symmetric: `A` in CSC has the CSR structure of `A`; keep only the map.
        t_col_ptr = Vec::new();
        t_row_idx = Vec::new();
    }
    Ok(PermutedSymbolic {
        col_perm_fwd,
        col_perm_inv,
        supernodal,
        t_col_ptr,
        t_row_idx,
        t_src,
    })
}

/// faer's supernodal LU structure for the column ordering `col_perm`, from the column
/// elimination tree and column counts of `x` (the etree and Cholesky column counts of `xᵀx`);
/// `xt` is the transpose of `x`.
fn ata_supernodes(
    x: SymbolicSparseColMatRef<'_, usize>,
    xt: SymbolicSparseColMatRef<'_, usize>,
    col_perm: PermRef<'_, usize>,
) -> std::result::Result<SymbolicSupernodalLu<usize>, String> {
    let (m, n) = (x.nrows(), x.ncols());
    let req = StackReq::any_of(&[
        qr::col_etree_scratch::<usize>(m, n),
        qr::postorder_scratch::<usize>(n),
        qr::column_counts_aat_scratch::<usize>(xt.nrows(), xt.ncols()),
        factorize_supernodal_symbolic_lu_scratch::<usize>(m, n),
    ]);
    let mut mem = MemBuffer::try_new(req).map_err(|_| "out of memory".to_string())?;
    let stack = MemStack::new(&mut mem);
    let mut etree = vec![0usize; n];
    let etree = qr::col_etree(x, Some(col_perm), &mut etree, stack);
    let mut post = vec![0usize; n];
    qr::postorder(&mut post, etree, stack);
    let mut col_counts = vec![0usize; n];
    let mut min_col = vec![0usize; m];
    qr::column_counts_ata(
        &mut col_counts,
        &mut min_col,
        xt,
        Some(col_perm),
        etree,
        &post,
        stack,
    );
    factorize_supernodal_symbolic_lu(
        x,
        Some(col_perm),
        &min_col,
        etree,
        &col_counts,
        stack,
        Default::default(),
    )
    .map_err(|e| format!("supernodal structure: {e:?}"))
}

/// The node-pair incidence matrix `X` of a compressed node graph: one row per edge `{v, u}`
/// holding all rows (dofs) of both nodes, and one row per isolated node holding its own, so
/// that the pattern of `XᵀX` is the node-blocked pattern of `A + Aᵀ`. Stored as CSC of `X`
/// (columns = dofs) and of `Xᵀ`.
struct NodePairIncidence {
    n_rows: usize,
    n_cols: usize,
    col_ptr: Vec<usize>,
    row_idx: Vec<usize>,
    t_col_ptr: Vec<usize>,
    t_row_idx: Vec<usize>,
}

impl NodePairIncidence {
    fn new(g: &NodeGraph) -> Self {
        let n_cols = *g.node_ptr.last().unwrap_or(&0);
        let dofs = |v: usize| g.node_ptr[v]..g.node_ptr[v + 1];
        let mut t_col_ptr = vec![0usize];
        let mut t_row_idx = Vec::new();
        for v in 0..g.n_nodes() {
            let nbrs = &g.adj[g.xadj[v]..g.xadj[v + 1]];
            if nbrs.is_empty() {
                t_row_idx.extend(dofs(v));
                t_col_ptr.push(t_row_idx.len());
            }
            for &u in nbrs.iter().filter(|&&u| u as usize > v) {
                t_row_idx.extend(dofs(v));
                t_row_idx.extend(dofs(u as usize));
                t_col_ptr.push(t_row_idx.len());
            }
        }
        let n_rows = t_col_ptr.len() - 1;
        let mut col_ptr = vec![0usize; n_cols + 1];
        for &c in &t_row_idx {
            col_ptr[c + 1] += 1;
        }
        for j in 0..n_cols {
            col_ptr[j + 1] += col_ptr[j];
        }
        let mut next = col_ptr[..n_cols].to_vec();
        let mut row_idx = vec![0usize; t_row_idx.len()];
        for e in 0..n_rows {
            for &c in &t_row_idx[t_col_ptr[e]..t_col_ptr[e + 1]] {
                row_idx[next[c]] = e;
                next[c] += 1;
            }
        }
        Self {
            n_rows,
            n_cols,
            col_ptr,
            row_idx,
            t_col_ptr,
            t_row_idx,
        }
    }

    fn view(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(
            self.n_rows,
            self.n_cols,
            &self.col_ptr,
            None,
            &self.row_idx,
        )
    }

    fn transpose_view(&self) -> SymbolicSparseColMatRef<'_, usize> {
        SymbolicSparseColMatRef::new_checked(
            self.n_cols,
            self.n_rows,
            &self.t_col_ptr,
            None,
            &self.t_row_idx,
        )
    }
}

impl LinearSolver for DirectSolver {
    /// Factorizes `a`, reusing the symbolic analysis if `a.pattern()` is the pattern of the
    /// previous call (pointer-equal `Arc` or equal contents).
    ///
    /// # Errors
    /// [`Error::LinearSolver`] if `a` is not square, has a non-finite entry, is structurally or
    /// numerically singular, or faer fails (e.g. out of memory).
    fn factorize(&mut self, a: &SparseMatrix) -> Result<()> {
        self.factorized = false;
        if a.n_rows() != a.n_cols() {
            return Err(lu_error(format!(
                "matrix is not square ({} x {})",
                a.n_rows(),
                a.n_cols()
            )));
        }
        if let Some(k) = a.values().iter().position(|v| !v.is_finite()) {
            let p = a.pattern();
            let row = p.row_ptr().partition_point(|&s| s <= k) - 1;
            return Err(lu_error(format!(
                "matrix entry ({row}, {}) is not finite ({})",
                p.col_idx()[k],
                a.values()[k]
            )));
        }
        self.ensure_symbolic(a.pattern())?;
        self.factorize_numeric(a)
    }

    /// Solves `A x = b` in place (a transposed solve with the stored factors of `Aᵀ`).
    ///
    /// # Errors
    /// [`Error::LinearSolver`] if there is no factorization, `b` has the wrong length, or the
    /// solution is not finite.
    fn solve_in_place(&self, b: &mut [f64]) -> Result<()> {
        self.solve_impl(b, true)
    }

    /// Solves `Aᵀ x = b` in place (a plain solve with the stored factors of `Aᵀ`).
    ///
    /// # Errors
    /// As [`LinearSolver::solve_in_place`].
    fn solve_transpose_in_place(&self, b: &mut [f64]) -> Result<()> {
        self.solve_impl(b, false)
    }

    fn name(&self) -> &str {
        SOLVER_NAME
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::solver::sparse::test_matrices::convection_diffusion;

    /// Saddle-point-like matrix `[[K, Bᵀ], [B, 0]]` whose (2,2) block has *stored* zero
    /// diagonal entries, so pivoting is required.
    fn saddle_point(nu: usize) -> SparseMatrix {
        let np = nu / 2;
        let n = nu + np;
        let mut rows: Vec<Vec<usize>> = vec![Vec::new(); n];
        for (i, row) in rows.iter_mut().enumerate().take(nu) {
            row.push(i);
            if i > 0 {
                row.push(i - 1);
            }
            if i + 1 < nu {
                row.push(i + 1);
            }
            row.push(nu + i / 2);
        }
        for p in 0..np {
            let row = &mut rows[nu + p];
            row.extend([2 * p, 2 * p + 1, nu + p]);
        }
        for r in &mut rows {
            r.sort_unstable();
            r.dedup();
        }
        let mut a = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(n, &rows)));
        for i in 0..nu {
            a.add(i, i, 2.0 + 0.01 * i as f64);
            if i > 0 {
                a.add(i, i - 1, -1.0);
            }
            if i + 1 < nu {
                a.add(i, i + 1, -0.7);
            }
            let b = if i % 2 == 0 { 1.0 } else { -0.5 };
            a.add(i, nu + i / 2, b);
            a.add(nu + i / 2, i, b);
        }
        // (2,2) block: stored zeros on the diagonal.
        a
    }

    /// Grid Laplacian-like operator on an `m x m` grid with `k` fully coupled unknowns per
    /// node (dense `k x k` blocks for every node pair of the 5-point stencil), nonsymmetric.
    fn block_grid(m: usize, k: usize) -> SparseMatrix {
        let node = |i: usize, j: usize| i * m + j;
        let mut rows = Vec::with_capacity(m * m * k);
        let mut nbrs = Vec::new();
        for i in 0..m {
            for j in 0..m {
                nbrs.clear();
                nbrs.push(node(i, j));
                if i > 0 {
                    nbrs.push(node(i - 1, j));
                }
                if i + 1 < m {
                    nbrs.push(node(i + 1, j));
                }
                if j > 0 {
                    nbrs.push(node(i, j - 1));
                }
                if j + 1 < m {
                    nbrs.push(node(i, j + 1));
                }
                nbrs.sort_unstable();
                let cols: Vec<usize> = nbrs
                    .iter()
                    .flat_map(|&q| (0..k).map(move |c| q * k + c))
                    .collect();
                for _ in 0..k {
                    rows.push(cols.clone());
                }
            }
        }
        let n = m * m * k;
        let mut a = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(n, &rows)));
        let p = Arc::clone(a.pattern());
        for r in 0..n {
            for (pos, &c) in (p.row_ptr()[r]..).zip(p.row(r)) {
                let (nr, nc) = (r / k, c / k);
                let (cr, cc) = (r % k, c % k);
                let v = if nr == nc {
                    if cr == cc {
                        4.0 * k as f64 + 1.0
                    } else {
                        0.3 / (1.0 + cr as f64 + 2.0 * cc as f64)
                    }
                } else {
                    let s = if nc > nr { -1.0 } else { -0.8 };
                    if cr == cc {
                        s
                    } else {
                        0.05 * s / (1.0 + (cr + cc) as f64)
                    }
                };
                a.values_mut()[pos] = v;
            }
        }
        a
    }

    /// Number of supernodes of the symbolic analysis (parsed from faer's `Debug` output, since
    /// the field is private), 0 for the simplicial path. Benchmark only.
    fn supernode_count(s: &DirectSolver) -> usize {
        let d = format!("{:?}", s.symbolic);
        d.find("supernode_ptr: [").map_or(0, |i| {
            let rest = &d[i + 16..];
            rest[..rest.find(']').unwrap_or(0)].matches(',').count()
        })
    }

    fn is_supernodal(s: &DirectSolver) -> bool {
        format!("{:?}", s.symbolic).contains("Supernodal")
    }

    fn rhs(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| ((i * 7919) % 101) as f64 / 101.0 - 0.3)
            .collect()
    }

    fn norm(v: &[f64]) -> f64 {
        v.iter().map(|x| x * x).sum::<f64>().sqrt()
    }

    fn rel_residual(a: &SparseMatrix, x: &[f64], b: &[f64], transpose: bool) -> f64 {
        let mut ax = vec![0.0; b.len()];
        if transpose {
            a.matvec_transpose_into(x, &mut ax);
        } else {
            a.matvec_into(x, &mut ax);
        }
        let r: Vec<f64> = ax.iter().zip(b).map(|(p, q)| p - q).collect();
        norm(&r) / norm(b)
    }

    fn check_solves(a: &SparseMatrix) {
        check_solves_with(a, Ordering::Colamd);
        check_solves_with(a, Ordering::Amd);
        check_solves_with(a, Ordering::nested_dissection());
    }

    fn check_solves_with(a: &SparseMatrix, ordering: Ordering) {
        let mut s = DirectSolver::new().with_ordering(ordering);
        s.factorize(a).expect("factorization");
        let b = rhs(a.n_rows());
        let mut x = b.clone();
        s.solve_in_place(&mut x).unwrap();
        let r = rel_residual(a, &x, &b, false);
        assert!(r < 1e-12, "residual {r}");
        let mut y = b.clone();
        s.solve_transpose_in_place(&mut y).unwrap();
        let rt = rel_residual(a, &y, &b, true);
        assert!(rt < 1e-12, "transposed residual {rt}");
        // A is nonsymmetric: the two solutions must differ.
        let d: Vec<f64> = x.iter().zip(&y).map(|(p, q)| p - q).collect();
        assert!(norm(&d) > 1e-6 * norm(&x));
    }

    #[test]
    fn solve_and_transpose_solve_convection_diffusion() {
        check_solves(&convection_diffusion(30, 3.0, 0.0));
    }

    #[test]
    fn solve_and_transpose_solve_saddle_point() {
        let a = saddle_point(40);
        assert_eq!(a.get(45, 45), 0.0);
        check_solves(&a);
    }

    #[test]
    fn supernodal_path_solves_and_detects_singularity() {
        let mut a = block_grid(30, 3);
        check_solves(&a);
        let mut s = DirectSolver::new();
        s.factorize(&a).unwrap();
        assert!(is_supernodal(&s), "expected the supernodal code path");
        // Refactorization on the supernodal path matches a fresh factorization bitwise.
        a.values_mut()
            .iter_mut()
            .enumerate()
            .for_each(|(i, v)| *v *= 1.0 + 1e-3 * (i % 7) as f64);
        s.factorize(&a).unwrap();
        let mut f = DirectSolver::new();
        f.factorize(&a).unwrap();
        let b = rhs(a.n_rows());
        let (mut x1, mut x2) = (b.clone(), b.clone());
        s.solve_in_place(&mut x1).unwrap();
        f.solve_in_place(&mut x2).unwrap();
        assert_eq!(x1, x2);
        // Zero row (stored zeros) on the supernodal path.
        let p = Arc::clone(a.pattern());
        for k in p.row_ptr()[1234]..p.row_ptr()[1235] {
            a.values_mut()[k] = 0.0;
        }
        let e = s.factorize(&a).unwrap_err();
        assert!(e.to_string().contains("singular"), "{e}");
        let mut s = DirectSolver::new().with_ordering(Ordering::Amd);
        let e = s.factorize(&a).unwrap_err();
        assert!(e.to_string().contains("singular"), "{e}");
        let e = s
            .factorize(&convection_diffusion(10, 1.0, 0.0))
            .and_then(|()| {
                let rows = vec![vec![0, 1], vec![], vec![1, 2]];
                let z = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(3, &rows)));
                s.factorize(&z)
            });
        assert!(e.is_err());
    }

    /// nnz(L) + nnz(U) (counting the diagonal once) of a simplicial LU of `Aᵀ` with the
    /// column ordering of `s`'s symbolic analysis. Slow; for the benchmark only.
    fn factor_nnz_with_ordering(s: &DirectSolver, a: &SparseMatrix) -> usize {
        use faer::sparse::linalg::lu::simplicial;
        let n = a.n_rows();
        let (fwd, inv): (Vec<usize>, Vec<usize>) = match s.symbolic.as_ref().unwrap() {
            Symbolic::Faer(f) => {
                let (fw, iv) = f.col_perm().arrays();
                (fw.to_vec(), iv.to_vec())
            }
            Symbolic::Permuted(m) => (m.col_perm_fwd.clone(), m.col_perm_inv.clone()),
        };
        let col_perm = PermRef::new_checked(&fwd, &inv, n);
        let at = SparseColMatRef::new(DirectSolver::transpose_view(a.pattern()), a.values());
        let mut lu = simplicial::SimplicialLu::<usize, f64>::new();
        let (mut rf, mut ri) = (vec![0usize; n], vec![0usize; n]);
        let mut mem = MemBuffer::new(simplicial::factorize_simplicial_numeric_lu_scratch::<
            usize,
            f64,
        >(n, n));
        simplicial::factorize_simplicial_numeric_lu(
            &mut rf,
            &mut ri,
            &mut lu,
            at,
            col_perm,
            MemStack::new(&mut mem),
        )
        .unwrap();
        lu.l_factor_unsorted().compute_nnz() + lu.u_factor_unsorted().compute_nnz() - n
    }

    /// `cargo test --release -- --ignored --nocapture ordering_benchmark`; grid size from
    /// `BENCH_GRID` (default 300), exact factor nnz (slow simplicial run) if `BENCH_NNZ=1`.
    #[test]
    #[ignore]
    fn ordering_benchmark() {
        let m: usize = std::env::var("BENCH_GRID")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(300);
        let with_nnz = std::env::var("BENCH_NNZ").is_ok_and(|v| v == "1");
        let t = Instant::now();
        let a = block_grid(m, 5);
        eprintln!(
            "grid {m}x{m}, 5 coupled unknowns/node: n = {}, nnz(A) = {} (assembly {:.2} s)",
            a.n_rows(),
            a.pattern().n_nonzeros(),
            t.elapsed().as_secs_f64()
        );
        let b = rhs(a.n_rows());
        for ordering in [
            Ordering::Colamd,
            Ordering::Amd,
            Ordering::nested_dissection(),
        ] {
            let mut s = DirectSolver::new().with_ordering(ordering);
            s.factorize(&a).unwrap();
            let first = s.last_numeric_seconds();
            s.factorize(&a).unwrap();
            let mut x = b.clone();
            let ts = Instant::now();
            s.solve_in_place(&mut x).unwrap();
            let solve = ts.elapsed().as_secs_f64();
            let res = rel_residual(&a, &x, &b, false);
            let nnz = if with_nnz {
                format!("{}", factor_nnz_with_ordering(&s, &a))
            } else {
                "n/a".into()
            };
            eprintln!(
                "{ordering:?}: symbolic {:.2} s, numeric {:.2} s (refactor {:.2} s), solve {:.3} s, \
                 residual {res:.1e}, supernodes {}, nnz(L+U) {nnz}",
                s.last_symbolic_seconds(),
                first,
                s.last_numeric_seconds(),
                solve,
                supernode_count(&s),
            );
        }
    }

    #[test]
    fn nested_dissection_solution_equals_colamd_solution() {
        for a in [
            block_grid(40, 3),
            convection_diffusion(40, 3.0, 0.0),
            saddle_point(60),
        ] {
            let b = rhs(a.n_rows());
            let mut x = [b.clone(), b.clone(), b.clone()];
            let orderings = [
                Ordering::Colamd,
                Ordering::nested_dissection(),
                Ordering::NestedDissection {
                    leaf_size: 4,
                    separator_width: 2,
                },
            ];
            for (o, xo) in orderings.iter().zip(&mut x) {
                let mut s = DirectSolver::new().with_ordering(*o);
                s.factorize(&a).unwrap();
                assert_eq!(s.ordering(), *o);
                s.solve_in_place(xo).unwrap();
                assert!(rel_residual(&a, xo, &b, false) < 1e-12);
            }
            for xo in &x[1..] {
                let d: Vec<f64> = xo.iter().zip(&x[0]).map(|(p, q)| p - q).collect();
                assert!(
                    norm(&d) <= 1e-12 * norm(&x[0]),
                    "{}",
                    norm(&d) / norm(&x[0])
                );
            }
            // Deterministic: a second solver gives bitwise the same solution.
            let mut s = DirectSolver::new().with_ordering(Ordering::nested_dissection());
            s.factorize(&a).unwrap();
            let mut y = b.clone();
            s.solve_in_place(&mut y).unwrap();
            assert_eq!(y, x[1]);
        }
    }

    #[test]
    fn refactorization_reuses_symbolic_and_matches_fresh_solver_nd() {
        refactorization_with(Ordering::nested_dissection());
    }

    #[test]
    fn refactorization_reuses_symbolic_and_matches_fresh_solver() {
        refactorization_with(Ordering::Colamd);
    }

    #[test]
    fn refactorization_reuses_symbolic_and_matches_fresh_solver_amd() {
        refactorization_with(Ordering::Amd);
    }

    fn refactorization_with(ordering: Ordering) {
        let mut a = convection_diffusion(30, 1.0, 0.0);
        let b = rhs(a.n_rows());
        let mut s = DirectSolver::new().with_ordering(ordering);
        s.factorize(&a).unwrap();
        assert_eq!(
            (s.n_factorizations(), s.n_symbolic_factorizations()),
            (1, 1)
        );

        // New values on the same pattern (same Arc).
        let a2 = convection_diffusion(30, 5.0, 0.3);
        a.values_mut().copy_from_slice(a2.values());
        s.factorize(&a).unwrap();
        assert_eq!(
            (s.n_factorizations(), s.n_symbolic_factorizations()),
            (2, 1)
        );
        let mut x_reused = b.clone();
        s.solve_in_place(&mut x_reused).unwrap();
        let mut xt_reused = b.clone();
        s.solve_transpose_in_place(&mut xt_reused).unwrap();

        // Equal pattern behind a different Arc: still no new symbolic analysis.
        s.factorize(&a2).unwrap();
        assert_eq!(
            (s.n_factorizations(), s.n_symbolic_factorizations()),
            (3, 1)
        );

        let mut fresh = DirectSolver::new().with_ordering(ordering);
        fresh.factorize(&a).unwrap();
        let mut x_fresh = b.clone();
        fresh.solve_in_place(&mut x_fresh).unwrap();
        let mut xt_fresh = b.clone();
        fresh.solve_transpose_in_place(&mut xt_fresh).unwrap();

        for (u, v) in [(&x_reused, &x_fresh), (&xt_reused, &xt_fresh)] {
            let d: Vec<f64> = u.iter().zip(v.iter()).map(|(p, q)| p - q).collect();
            assert!(
                norm(&d) <= 1e-14 * norm(v),
                "difference {}",
                norm(&d) / norm(v)
            );
        }
        assert!(rel_residual(&a, &x_reused, &b, false) < 1e-12);

        // A different pattern triggers a new symbolic analysis, and then works.
        let c = convection_diffusion(20, 1.0, 0.0);
        s.factorize(&c).unwrap();
        assert_eq!(s.n_symbolic_factorizations(), 2);
        assert_eq!(s.dim(), Some(400));
        let bc = rhs(400);
        let mut xc = bc.clone();
        s.solve_in_place(&mut xc).unwrap();
        assert!(rel_residual(&c, &xc, &bc, false) < 1e-12);
        assert!(s.last_symbolic_seconds() >= 0.0 && s.last_numeric_seconds() > 0.0);
    }

    #[test]
    fn singular_matrices_are_errors_not_panics() {
        // Numerically singular: a row of stored zeros.
        let mut a = convection_diffusion(10, 1.0, 0.0);
        let p = Arc::clone(a.pattern());
        for k in p.row_ptr()[37]..p.row_ptr()[38] {
            a.values_mut()[k] = 0.0;
        }
        let mut s = DirectSolver::new();
        let e = s.factorize(&a).unwrap_err();
        assert!(matches!(e, Error::LinearSolver { .. }), "{e}");
        eprintln!("zero row: {e}");
        assert!(!s.is_factorized());
        let mut b = vec![1.0; 100];
        assert!(s.solve_in_place(&mut b).is_err());

        // Structurally singular: an empty row.
        let rows = vec![vec![0, 1], vec![], vec![1, 2]];
        let mut z = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(3, &rows)));
        z.add(0, 0, 1.0);
        z.add(0, 1, 2.0);
        z.add(2, 1, 3.0);
        z.add(2, 2, 4.0);
        let e = DirectSolver::new().factorize(&z).unwrap_err();
        assert!(matches!(e, Error::LinearSolver { .. }), "{e}");
        eprintln!("structurally singular: {e}");

        // Rank-deficient with all diagonals nonzero: [[1, 1], [1, 1]].
        let mut r = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(
            2,
            &[vec![0, 1], vec![0, 1]],
        )));
        r.values_mut().copy_from_slice(&[1.0, 1.0, 1.0, 1.0]);
        assert!(DirectSolver::new().factorize(&r).is_err());

        // The solver recovers after an error once given a regular matrix.
        let good = convection_diffusion(10, 1.0, 0.0);
        s.factorize(&good).unwrap();
        s.solve_in_place(&mut b).unwrap();
    }

    #[test]
    fn misuse_is_reported() {
        let s = DirectSolver::new();
        let mut b = vec![1.0; 4];
        assert!(matches!(
            s.solve_in_place(&mut b),
            Err(Error::LinearSolver { .. })
        ));
        assert!(s.solve_transpose_in_place(&mut b).is_err());

        // Non-square.
        let rect = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(
            3,
            &[vec![0, 2], vec![1]],
        )));
        let mut s = DirectSolver::new();
        let e = s.factorize(&rect).unwrap_err();
        assert!(e.to_string().contains("not square"), "{e}");

        // Wrong rhs length.
        let a = convection_diffusion(5, 0.0, 0.0);
        s.factorize(&a).unwrap();
        let mut short = vec![1.0; 24];
        let e = s.solve_in_place(&mut short).unwrap_err();
        assert!(e.to_string().contains("length"), "{e}");

        // Non-finite matrix entry and non-finite rhs.
        let mut bad = a.clone();
        bad.values_mut()[3] = f64::NAN;
        assert!(s.factorize(&bad).is_err());
        s.factorize(&a).unwrap();
        let mut nan_rhs = vec![1.0; 25];
        nan_rhs[2] = f64::INFINITY;
        assert!(s.solve_in_place(&mut nan_rhs).is_err());
        assert_eq!(s.name(), "direct LU (faer)");
        // The trait is object safe (Newton takes `&mut dyn LinearSolver`).
        let dyn_solver: &mut dyn LinearSolver = &mut s;
        dyn_solver.factorize(&a).unwrap();
    }
}
