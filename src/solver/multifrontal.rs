//! Multifrontal sparse LU with a nested-dissection ordering: [`MultifrontalSolver`].
//!
//! faer's supernodal LU keeps every supernode's update block alive until all of it has been
//! consumed, which under nested dissection keeps almost all of them alive at once (see
//! `docs/PERFORMANCE.md`, "Direct solver orderings"). A multifrontal LU assembles each front
//! from the original entries and its children's contribution blocks (extend-add), frees the
//! children's blocks right away, partially factorizes the front with dense kernels and passes
//! its Schur complement (the contribution block) on to its parent. Its working memory is the
//! factors plus the contribution blocks alive along one path of the assembly tree.
//!
//! # Method
//!
//! * **Symbolic phase** (once per [`SparsityPattern`]): nested dissection of the compressed
//!   node graph of `A + Aᵀ` ([`ordering::nested_dissection`]); the supernodal Cholesky
//!   structure of `A + Aᵀ` under that ordering (faer's symbolic supernodal Cholesky, with its
//!   default relaxed amalgamation); each supernode is a front: its columns are the fully
//!   summed variables, the supernode's row pattern the contribution-block variables. The
//!   assembly tree is the supernodal elimination tree. Node blocks stay together (the
//!   ordering keeps them contiguous and they have identical structure).
//! * **Numeric phase**: fronts in increasing order (children before parents). A front is a
//!   dense `m x m` matrix (`m = nf + nc`), assembled in place: its first `nf` columns directly
//!   in the factor array (they become `L₁₁\U₁₁` over `L₂₁`), the rows `< nf` of the rest there
//!   too (they become `U₁₂`), and the rows `≥ nf` of the rest in a new `nc x nc` array that
//!   becomes the contribution block, so nothing is copied after the factorization. It
//!   receives the rows and columns of `A` of its fully summed variables (an entry `(i, j)`
//!   belongs to the front of the earlier of `i`, `j` in the ordering) and the contribution
//!   blocks of its children (extend-add in child order), which are then dropped. The first
//!   `nf` columns are factorized by a recursive LU (left half, triangular solve and product
//!   for the right half, right half; panels of at most [`MultifrontalParams::block_size`]
//!   columns column by column) whose pivot search is restricted to the fully summed rows (a
//!   row of the contribution block is not complete yet); row interchanges are applied
//!   lazily, block column by block column, as in LAPACK's `getrf`; then
//!   `U₁₂ = L₁₁⁻¹ P A₁₂` (triangular solve) and the Schur complement `S = A₂₂ − L₂₁ U₁₂`
//!   (one matrix product), which is the front's contribution block.
//! * **Threads** ([`MultifrontalParams::threads`]; default 0 = the current rayon pool, 1 = sequential): the
//!   assembly tree is cut into the subtrees below `1/(8 · threads)` of the total flops, packed
//!   into at most `4 · threads` groups of balanced flops that are factorized concurrently
//!   (sequential dense kernels); the remaining fronts at the top of the tree (DFG: 15 fronts,
//!   a third of the flops) follow in order with faer's parallel dense kernels. Each front is
//!   computed from the same data in the same order whatever the thread count, and faer's
//!   kernels give the same results sequentially and in parallel, so the factors are the same
//!   bit for bit (tests `subtree_parallelism_gives_the_same_factors`,
//!   `parallel_matmul_is_deterministic`, `result_independent_of_thread_count`).
//! * **Scaling.** The matrix factorized is `Dᵣ A D_c` with `Dᵣ` scaling every row to max-norm
//!   1 and then `D_c` every column (the fields of the Fully Eulerian systems differ by orders
//!   of magnitude; an unscaled threshold flags valid pivots of the small-scaled fields).
//! * **Pivoting: static pivoting plus iterative refinement** (no delayed pivots). Within the
//!   fully summed rows the largest entry of the column is the pivot (partial pivoting). If it
//!   is at most `τ = √ε` (of the scaled matrix) it is replaced by `±τ` and counted
//!   ([`MultifrontalSolver::n_static_pivots`]); if the whole remaining column of the front is
//!   exactly zero the matrix is singular and the factorization fails. When static pivots were
//!   used, every solve is followed by iterative refinement with the original matrix (kept as a
//!   copy of its values) until the residual stagnates; a solve whose refined residual stays
//!   above `1e-10 (max|aᵢⱼ| ‖x‖∞ + ‖b‖∞)` (in the max norm) is an error, and so is a factorization whose
//!   probe solve (ones as right-hand side) fails that test.
//! * **Storage**: per front, the first `nf` columns (`L₁₁\U₁₁` and `L₂₁`, `m x nf`) and `U₁₂`
//!   (`nf x nc`) in one array for all fronts, and the local row permutations. The factors are
//!   `P Q Dᵣ A D_c Qᵀ = L U` with `Q` the ordering and `P` block diagonal (one block per
//!   front).
//! * Transposed solves use the same factors (`Aᵀ = Dᵣ⁻¹ Qᵀ Uᵀ Lᵀ P Q D_c⁻¹`).
//! * Measured against faer's COLAMD LU in `docs/PERFORMANCE.md` ("Multifrontal LU with nested
//!   dissection"): 2.6–5× less peak memory; no benchmark system needed a static pivot.
//!
//! All failures are [`Error::LinearSolver`] with `solver = "multifrontal LU"`; no
//! user-reachable path panics.

use std::collections::BinaryHeap;
use std::sync::atomic::{AtomicUsize, Ordering as AtomicOrdering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use faer::linalg::matmul::matmul;
use faer::linalg::triangular_solve::{
    solve_lower_triangular_in_place, solve_unit_lower_triangular_in_place,
    solve_unit_upper_triangular_in_place, solve_upper_triangular_in_place,
};
use faer::perm::PermRef;
use faer::reborrow::{Reborrow, ReborrowMut};
use faer::sparse::linalg::cholesky::{
    factorize_symbolic_cholesky, CholeskySymbolicParams, SymbolicCholeskyRaw, SymmetricOrdering,
};
use faer::sparse::linalg::{SupernodalThreshold, SymbolicSupernodalParams};
use faer::sparse::SymbolicSparseColMatRef;
use faer::{Accum, MatMut, MatRef, Par, Side};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::solver::direct::LinearSolver;
use crate::solver::ordering::{self, NestedDissectionParams};
use crate::solver::sparse::{SparseMatrix, SparsityPattern};

/// Name reported in [`Error::LinearSolver`] and by [`LinearSolver::name`].
const SOLVER_NAME: &str = "multifrontal LU";

fn mf_error(reason: impl Into<String>) -> Error {
    Error::LinearSolver {
        solver: SOLVER_NAME.into(),
        reason: reason.into(),
    }
}

/// Parameters of [`MultifrontalSolver`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MultifrontalParams {
    /// Nested dissection: subgraphs with at most this many nodes are not dissected further.
    pub leaf_size: usize,
    /// Nested dissection: BFS levels per separator.
    pub separator_width: usize,
    /// Nested dissection: also try the median-index split
    /// ([`NestedDissectionParams::index_split`]; default `true`).
    pub index_split: bool,
    /// Panel width below which the recursive dense partial LU of a front works column by
    /// column.
    pub block_size: usize,
    /// Maximum number of iterative-refinement steps per solve (used when static pivots were
    /// needed, or always if `always_refine`).
    pub max_refinement_steps: usize,
    /// Refine every solve, not only after static pivoting.
    pub always_refine: bool,
    /// Relaxed amalgamation of supernodes (faer's default thresholds) if true, fundamental
    /// supernodes only if false.
    pub relaxed_supernodes: bool,
    /// Factor on the column counts of faer's relaxation thresholds (`(4, 1.0), (16, 0.8),
    /// (48, 0.1)`: merge when the merged supernode has at most that many columns and at most
    /// that fraction of explicit zeros): larger values give fewer, larger fronts.
    pub relax_factor: usize,
    /// Threads of the numeric factorization: independent subtrees of the assembly tree are
    /// factorized concurrently on the current rayon pool, the top fronts with parallel dense
    /// kernels. 0 (default): the current rayon pool's size (`eulerfsi --threads`, else all
    /// cores); 1: sequential. The factors are the same bit for bit for every value. (On two
    /// free cores 2 threads refactorize the DFG level-6 matrix in 18.8 s against 26.0 s with
    /// one; on a machine whose cores are busy with other jobs they were slower, see
    /// `docs/PERFORMANCE.md`.)
    pub threads: usize,
    /// With more than one thread: faer's parallel dense kernels for the top fronts (default);
    /// if false they are sequential too (on a machine whose cores are busy with other work
    /// the kernels' thread synchronization can cost more than it gains).
    pub parallel_top_kernels: bool,
    /// Memory (bytes) the factors may take: a factorization whose factors and largest fronts
    /// need more fails with an error instead of being killed by the system. `None`
    /// (default): what the system has available when the factor array is allocated
    /// ([`crate::perf::available_memory_bytes`]; no check where that is unknown).
    pub memory_limit: Option<f64>,
}

impl Default for MultifrontalParams {
    fn default() -> Self {
        let nd = NestedDissectionParams::default();
        Self {
            leaf_size: nd.leaf_size,
            separator_width: nd.separator_width,
            index_split: nd.index_split,
            block_size: 8,
            max_refinement_steps: 10,
            always_refine: false,
            relaxed_supernodes: true,
            relax_factor: 1,
            threads: 0,
            parallel_top_kernels: true,
            memory_limit: None,
        }
    }
}

/// The symbolic analysis: ordering and fronts.
#[derive(Debug)]
struct Symbolic {
    n: usize,
    /// `fwd[new] = old`, `inv[old] = new`.
    fwd: Vec<usize>,
    inv: Vec<usize>,
    /// Front `f` has the fully summed variables `begin[f]..begin[f + 1]` (new numbering).
    begin: Vec<usize>,
    /// Contribution-block variables of `f` (new numbering, ascending, all `≥ begin[f + 1]`):
    /// `rows[row_ptr[f]..row_ptr[f + 1]]`.
    row_ptr: Vec<usize>,
    rows: Vec<u32>,
    /// Parent of `f` in the assembly tree (`usize::MAX` for a root).
    parent: Vec<usize>,
    /// Children of `f`: `children[child_ptr[f]..child_ptr[f + 1]]`.
    child_ptr: Vec<usize>,
    children: Vec<u32>,
    /// Offset of front `f`'s factors in the factor array.
    fac_off: Vec<usize>,
    /// Largest front dimension.
    max_front: usize,
    /// Floating-point operations of one numeric factorization (dense kernels).
    flops: f64,
    /// CSC structure of `A` (`col_ptr`, row, position in the CSR value array) if the pattern
    /// is not structurally symmetric; otherwise transposed entries are found by binary search.
    transpose: Option<(Vec<usize>, Vec<u32>, Vec<usize>)>,
}

impl Symbolic {
    fn n_fronts(&self) -> usize {
        self.begin.len() - 1
    }

    fn front_rows(&self, f: usize) -> &[u32] {
        &self.rows[self.row_ptr[f]..self.row_ptr[f + 1]]
    }

    fn front_children(&self, f: usize) -> &[u32] {
        &self.children[self.child_ptr[f]..self.child_ptr[f + 1]]
    }
}

/// Multifrontal LU solver (nested-dissection ordering, static pivoting with iterative
/// refinement); see the [module documentation](self).
#[derive(Debug)]
pub struct MultifrontalSolver {
    params: MultifrontalParams,
    par: Par,
    pattern: Option<Arc<SparsityPattern>>,
    symbolic: Option<Symbolic>,
    /// Factors of all fronts (see [`Symbolic::fac_off`]).
    factors: Vec<f64>,
    /// Local row permutation of each front: `perm[begin[f] + i]` is the local row of the
    /// front's fully summed block moved to position `i`.
    perm: Vec<u32>,
    /// Copy of the factorized matrix, for iterative refinement.
    matrix: Option<SparseMatrix>,
    /// Equilibration: the factors are those of `diag(row_scale) A diag(col_scale)`.
    row_scale: Vec<f64>,
    col_scale: Vec<f64>,
    factorized: bool,
    n_static_pivots: usize,
    n_factorizations: usize,
    n_symbolic_factorizations: usize,
    last_symbolic_seconds: f64,
    last_numeric_seconds: f64,
    max_live_contribution: usize,
}

impl Default for MultifrontalSolver {
    fn default() -> Self {
        Self::new()
    }
}

impl MultifrontalSolver {
    /// A solver with the default parameters, sequential dense kernels.
    pub fn new() -> Self {
        Self::with_params(MultifrontalParams::default())
    }

    /// A solver with the given parameters.
    pub fn with_params(params: MultifrontalParams) -> Self {
        Self {
            params,
            par: Par::Seq,
            pattern: None,
            symbolic: None,
            factors: Vec::new(),
            perm: Vec::new(),
            matrix: None,
            row_scale: Vec::new(),
            col_scale: Vec::new(),
            factorized: false,
            n_static_pivots: 0,
            n_factorizations: 0,
            n_symbolic_factorizations: 0,
            last_symbolic_seconds: 0.0,
            last_numeric_seconds: 0.0,
            max_live_contribution: 0,
        }
    }

    /// Sets the parallelism of the dense kernels (default [`Par::Seq`]): of all fronts with one
    /// thread ([`MultifrontalParams::threads`]), of the top fronts otherwise (where
    /// [`Par::Seq`] means `Par::rayon(threads)`; the concurrent subtrees always use
    /// [`Par::Seq`]); and of the solves.
    pub fn with_parallelism(mut self, par: Par) -> Self {
        self.par = par;
        self
    }

    /// Number of pivots replaced by `±√ε` (scaled matrix) in the last factorization.
    pub fn n_static_pivots(&self) -> usize {
        self.n_static_pivots
    }

    /// Number of successful numeric factorizations.
    pub fn n_factorizations(&self) -> usize {
        self.n_factorizations
    }

    /// Number of symbolic analyses.
    pub fn n_symbolic_factorizations(&self) -> usize {
        self.n_symbolic_factorizations
    }

    /// Wall time of the last symbolic analysis (s).
    pub fn last_symbolic_seconds(&self) -> f64 {
        self.last_symbolic_seconds
    }

    /// Wall time of the last numeric factorization, including the probe solve (s).
    pub fn last_numeric_seconds(&self) -> f64 {
        self.last_numeric_seconds
    }

    /// Number of stored factor entries (including explicit zeros of the amalgamation).
    pub fn factor_entries(&self) -> usize {
        self.factors.len()
    }

    /// Computes (or keeps) the symbolic analysis of `a`'s pattern without factorizing.
    ///
    /// # Errors
    /// As [`LinearSolver::factorize`] for the symbolic phase.
    pub fn analyze(&mut self, a: &SparseMatrix) -> Result<()> {
        if a.n_rows() != a.n_cols() {
            return Err(mf_error("matrix is not square"));
        }
        self.ensure_symbolic(a.pattern())
    }

    /// Factor entries the symbolic analysis predicts (0 before it), and the largest front
    /// dimension.
    pub fn predicted_factor_entries(&self) -> (usize, usize) {
        self.symbolic
            .as_ref()
            .map_or((0, 0), |s| (*s.fac_off.last().unwrap_or(&0), s.max_front))
    }

    /// Floating-point operations of one numeric factorization (0 before the analysis).
    pub fn predicted_flops(&self) -> f64 {
        self.symbolic.as_ref().map_or(0.0, |s| s.flops)
    }

    /// Number of fronts of the symbolic analysis (0 before the first factorization).
    pub fn n_fronts(&self) -> usize {
        self.symbolic.as_ref().map_or(0, Symbolic::n_fronts)
    }

    /// Largest total number of contribution-block entries alive at one time during the last
    /// factorization.
    pub fn max_live_contribution(&self) -> usize {
        self.max_live_contribution
    }

    /// Whether a usable factorization is held.
    pub fn is_factorized(&self) -> bool {
        self.factorized
    }

    fn ensure_symbolic(&mut self, pattern: &Arc<SparsityPattern>) -> Result<()> {
        if let (Some(old), Some(_)) = (&self.pattern, &self.symbolic) {
            if Arc::ptr_eq(old, pattern) || **old == **pattern {
                self.pattern = Some(Arc::clone(pattern));
                return Ok(());
            }
        }
        self.pattern = None;
        self.symbolic = None;
        self.factorized = false;
        self.factors = Vec::new();
        let t = Instant::now();
        let s = analyse(pattern, &self.params)?;
        self.last_symbolic_seconds = t.elapsed().as_secs_f64();
        self.n_symbolic_factorizations += 1;
        self.symbolic = Some(s);
        self.pattern = Some(Arc::clone(pattern));
        Ok(())
    }

    fn factorize_numeric(&mut self, a: &SparseMatrix) -> Result<()> {
        self.factorized = false;
        let Some(s) = &self.symbolic else {
            return Err(mf_error("internal: no symbolic analysis"));
        };
        let t = Instant::now();
        let n = s.n;
        let total = *s.fac_off.last().unwrap_or(&0);
        let threads = match self.params.threads {
            0 => rayon::current_num_threads(),
            t => t,
        }
        .max(1);
        if self.factors.len() != total {
            self.factors = Vec::new();
            // The allocation below succeeds under Linux's overcommit even where the pages
            // cannot be had, and the process is then killed while the fronts are assembled;
            // compare the factors and the largest front per thread with what the system has
            // left instead (measured: a 4e5-unknown fsi-1 interface mesh killed at 17.4 GB
            // beside another 7 GB run on 24 GB).
            let need = 8.0 * (total as f64 + (threads * s.max_front * s.max_front) as f64);
            let limit = self
                .params
                .memory_limit
                .or_else(crate::perf::available_memory_bytes);
            if let Some(avail) = limit {
                if need > avail {
                    return Err(mf_error(format!(
                        "the factors need {:.1} GB ({total} entries and the largest front of \
                         order {} per thread), the system has {:.1} GB available",
                        need / 1e9,
                        s.max_front,
                        avail / 1e9
                    )));
                }
            }
            // Probe that the allocation succeeds (an error instead of an abort), then allocate
            // zeroed memory: fresh pages from the system, not written here but first touched
            // when the fronts are assembled (by the threads that factorize them), instead of a
            // separate pass over the whole array.
            let mut probe: Vec<f64> = Vec::new();
            probe.try_reserve_exact(total).map_err(|_| {
                mf_error(format!("out of memory allocating {total} factor entries"))
            })?;
            drop(probe);
            self.factors = vec![0.0; total];
        }
        self.perm.resize(n, 0);
        let p = a.pattern();
        // Equilibration: rows scaled to max 1, then columns to max 1.
        let mut rs = vec![0.0f64; n];
        for (r, v) in rs.iter_mut().enumerate() {
            let m = a.values()[p.row_ptr()[r]..p.row_ptr()[r + 1]]
                .iter()
                .fold(0.0f64, |m, v| m.max(v.abs()));
            *v = if m > 0.0 { 1.0 / m } else { 1.0 };
        }
        let mut cs = vec![0.0f64; n];
        for (r, &sr) in rs.iter().enumerate() {
            for k in p.row_ptr()[r]..p.row_ptr()[r + 1] {
                let c = p.col_idx()[k];
                cs[c] = cs[c].max((a.values()[k] * sr).abs());
            }
        }
        for v in &mut cs {
            *v = if *v > 0.0 { 1.0 / *v } else { 1.0 };
        }
        let tau = f64::EPSILON.sqrt();
        let par = self.par;
        let inp = FrontInput {
            s,
            p,
            vals: a.values(),
            rs: &rs,
            cs: &cs,
            tau,
            bs: self.params.block_size.max(1),
        };
        let ns = s.n_fronts();
        let shared = Shared {
            cbs: (0..ns).map(|_| Mutex::new(None)).collect(),
            live: AtomicUsize::new(0),
            max_live: AtomicUsize::new(0),
        };
        // Every front's part of the factor array and of the row permutation.
        let mut outs: Vec<Option<FrontOut<'_>>> = Vec::with_capacity(ns);
        {
            let mut fr = &mut self.factors[..];
            let mut pr = &mut self.perm[..];
            for f in 0..ns {
                let (x, rest) =
                    std::mem::take(&mut fr).split_at_mut(s.fac_off[f + 1] - s.fac_off[f]);
                fr = rest;
                let (q, rest) = std::mem::take(&mut pr).split_at_mut(s.begin[f + 1] - s.begin[f]);
                pr = rest;
                outs.push(Some((f, x, q)));
            }
        }
        let (groups, top) = schedule(s, threads);
        let mut take = |fronts: &[usize]| -> Vec<FrontOut<'_>> {
            fronts.iter().filter_map(|&f| outs[f].take()).collect()
        };
        let jobs: Vec<Vec<FrontOut<'_>>> = groups.iter().map(|g| take(g)).collect();
        let top_job = take(&top);
        // Independent subtrees concurrently (sequential dense kernels), then the top of the
        // tree in order with parallel dense kernels. Every front is computed from the same
        // data in the same order whatever the thread count, so the factors are too.
        let results: Vec<std::result::Result<usize, (usize, Error)>> = if threads > 1 {
            jobs.into_par_iter()
                .map(|job| run_fronts(&inp, &shared, job, Par::Seq))
                .collect()
        } else {
            jobs.into_iter()
                .map(|job| run_fronts(&inp, &shared, job, par))
                .collect()
        };
        let mut n_static = 0usize;
        let mut first_err: Option<(usize, Error)> = None;
        for r in results {
            match r {
                Ok(k) => n_static += k,
                Err((f, e)) => {
                    if first_err.as_ref().is_none_or(|(g, _)| f < *g) {
                        first_err = Some((f, e));
                    }
                }
            }
        }
        if first_err.is_none() && !top_job.is_empty() {
            let par_top =
                if threads > 1 && matches!(par, Par::Seq) && self.params.parallel_top_kernels {
                    Par::rayon(threads)
                } else {
                    par
                };
            match run_fronts(&inp, &shared, top_job, par_top) {
                Ok(k) => n_static += k,
                Err(e) => first_err = Some(e),
            }
        }
        if let Some((_, e)) = first_err {
            return Err(e);
        }
        let max_live = shared.max_live.load(AtomicOrdering::Relaxed);
        drop(shared);
        self.row_scale = rs;
        self.col_scale = cs;
        self.n_static_pivots = n_static;
        self.max_live_contribution = max_live;
        self.factorized = true;
        // The copy for iterative refinement (a full copy of the values) only when it is used.
        self.matrix = (n_static > 0 || self.params.always_refine).then(|| a.clone());
        // Probe solve: exposes a factorization that static pivoting could not make usable.
        let mut probe = vec![1.0; n];
        if let Err(e) = self.solve_impl(&mut probe, false) {
            self.factorized = false;
            self.matrix = None;
            return Err(mf_error(format!(
                "matrix is numerically singular or too ill-conditioned for static pivoting \
                 ({} static pivots; probe solve: {e})",
                n_static
            )));
        }
        self.last_numeric_seconds = t.elapsed().as_secs_f64();
        self.n_factorizations += 1;
        Ok(())
    }

    /// One solve with the factors (no refinement); `y` is in the original numbering.
    ///
    /// `A`: `L` forward (`L₁₁` unit lower, `L₂₁`, the front's row permutation on the way in),
    /// then `U` backward (`U₁₁` upper, `U₁₂`). `Aᵀ`: `Uᵀ` forward (`U₁₁ᵀ` lower, `U₁₂ᵀ`), then
    /// `Lᵀ` backward (`L₁₁ᵀ` unit upper, `L₂₁ᵀ`, the inverse row permutation on the way out).
    /// Both are the same two sweeps with other block views.
    fn solve_factors(&self, s: &Symbolic, y: &mut [f64], transpose: bool) {
        let n = s.n;
        let (s_in, s_out) = if transpose {
            (&self.col_scale, &self.row_scale)
        } else {
            (&self.row_scale, &self.col_scale)
        };
        let mut z: Vec<f64> = (0..n).map(|i| y[s.fwd[i]] * s_in[s.fwd[i]]).collect();
        let mut tmp = vec![0.0; s.max_front];
        let mut w = vec![0.0; s.max_front];
        // Forward sweep (children first): `t = D⁻¹ z_f` with the lower triangular diagonal
        // block `D`, then `z_rows -= O t` with the `nc x nf` off-diagonal block `O`.
        for f in 0..s.n_fronts() {
            let (b, nf, nc, lu, u12) = self.front_factors(s, f);
            let (diag, off, unit) = if transpose {
                (
                    lu.submatrix(0, 0, nf, nf).transpose(),
                    u12.transpose(),
                    false,
                )
            } else {
                (
                    lu.submatrix(0, 0, nf, nf),
                    lu.submatrix(nf, 0, nc, nf),
                    true,
                )
            };
            let t = &mut tmp[..nf];
            if transpose {
                t.copy_from_slice(&z[b..b + nf]);
            } else {
                for (i, ti) in t.iter_mut().enumerate() {
                    *ti = z[b + self.perm[b + i] as usize];
                }
            }
            let tm = MatMut::from_column_major_slice_mut(t, nf, 1);
            if unit {
                solve_unit_lower_triangular_in_place(diag, tm, self.par);
            } else {
                solve_lower_triangular_in_place(diag, tm, self.par);
            }
            z[b..b + nf].copy_from_slice(&tmp[..nf]);
            if nc > 0 {
                let wv = &mut w[..nc];
                matmul(
                    MatMut::from_column_major_slice_mut(wv, nc, 1),
                    Accum::Replace,
                    off,
                    MatRef::from_column_major_slice(&tmp[..nf], nf, 1),
                    1.0,
                    self.par,
                );
                for (&r, &v) in s.front_rows(f).iter().zip(wv.iter()) {
                    z[r as usize] -= v;
                }
            }
        }
        // Backward sweep (parents first): `t = D⁻¹ (z_f − O z_rows)` with the upper triangular
        // diagonal block `D` and the `nf x nc` off-diagonal block `O`.
        for f in (0..s.n_fronts()).rev() {
            let (b, nf, nc, lu, u12) = self.front_factors(s, f);
            let (diag, off, unit) = if transpose {
                (
                    lu.submatrix(0, 0, nf, nf).transpose(),
                    lu.submatrix(nf, 0, nc, nf).transpose(),
                    true,
                )
            } else {
                (lu.submatrix(0, 0, nf, nf), u12, false)
            };
            let t = &mut tmp[..nf];
            t.copy_from_slice(&z[b..b + nf]);
            if nc > 0 {
                let wv = &mut w[..nc];
                for (wi, &r) in wv.iter_mut().zip(s.front_rows(f)) {
                    *wi = z[r as usize];
                }
                matmul(
                    MatMut::from_column_major_slice_mut(t, nf, 1),
                    Accum::Add,
                    off,
                    MatRef::from_column_major_slice(&w[..nc], nc, 1),
                    -1.0,
                    self.par,
                );
            }
            let t = &mut tmp[..nf];
            let tm = MatMut::from_column_major_slice_mut(t, nf, 1);
            if unit {
                solve_unit_upper_triangular_in_place(diag, tm, self.par);
            } else {
                solve_upper_triangular_in_place(diag, tm, self.par);
            }
            if transpose {
                for (i, &v) in tmp[..nf].iter().enumerate() {
                    z[b + self.perm[b + i] as usize] = v;
                }
            } else {
                z[b..b + nf].copy_from_slice(&tmp[..nf]);
            }
        }
        for (i, &v) in z.iter().enumerate() {
            y[s.fwd[i]] = v * s_out[s.fwd[i]];
        }
    }

    /// Front `f`'s first variable, `nf`, `nc` and factor views: `L₁₁\U₁₁` over `L₂₁`
    /// (`m x nf`) and `U₁₂` (`nf x nc`).
    fn front_factors<'a>(
        &'a self,
        s: &Symbolic,
        f: usize,
    ) -> (usize, usize, usize, MatRef<'a, f64>, MatRef<'a, f64>) {
        let (b, e) = (s.begin[f], s.begin[f + 1]);
        let nf = e - b;
        let nc = s.row_ptr[f + 1] - s.row_ptr[f];
        let m = nf + nc;
        let off = s.fac_off[f];
        let lu = MatRef::from_column_major_slice(&self.factors[off..off + m * nf], m, nf);
        let u12 = MatRef::from_column_major_slice(
            &self.factors[off + m * nf..off + m * nf + nf * nc],
            nf,
            nc,
        );
        (b, nf, nc, lu, u12)
    }

    fn solve_impl(&self, b: &mut [f64], transpose: bool) -> Result<()> {
        let (Some(s), true) = (&self.symbolic, self.factorized) else {
            return Err(mf_error(
                "solve requested before a successful factorization",
            ));
        };
        if b.len() != s.n {
            return Err(mf_error(format!(
                "right-hand side has length {} but the matrix has dimension {}",
                b.len(),
                s.n
            )));
        }
        let rhs = self.matrix.as_ref().map(|_| b.to_vec());
        self.solve_factors(s, b, transpose);
        if let (Some(a), Some(rhs)) = (&self.matrix, rhs) {
            let amax = a.values().iter().fold(0.0f64, |m, v| m.max(v.abs()));
            let inf = |v: &[f64]| v.iter().fold(0.0f64, |m, x| m.max(x.abs()));
            let bmax = inf(&rhs);
            let mut r = vec![0.0; s.n];
            let mut last = f64::INFINITY;
            let mut rel = f64::INFINITY;
            for step in 0..=self.params.max_refinement_steps {
                if transpose {
                    a.matvec_transpose_into(b, &mut r);
                } else {
                    a.matvec_into(b, &mut r);
                }
                for (ri, &bi) in r.iter_mut().zip(&rhs) {
                    *ri = bi - *ri;
                }
                let rn = inf(&r);
                rel = rn / (amax * inf(b) + bmax).max(f64::MIN_POSITIVE);
                // With `always_refine` at least one correction is made, so that the residual
                // (not only the backward error) becomes as small as it can.
                let converged =
                    rel <= 4.0 * f64::EPSILON && !(step == 0 && self.params.always_refine);
                if !rel.is_finite() || converged || rn >= 0.5 * last {
                    break;
                }
                if step == self.params.max_refinement_steps {
                    break;
                }
                last = rn;
                self.solve_factors(s, &mut r, transpose);
                for (xi, di) in b.iter_mut().zip(&r) {
                    *xi += di;
                }
            }
            // NaN counts as not converged.
            if rel.is_nan() || rel > 1e-10 {
                return Err(mf_error(format!(
                    "iterative refinement did not converge (relative residual {rel:.1e}); the \
                     matrix is singular or too ill-conditioned for static pivoting"
                )));
            }
        }
        if let Some(i) = b.iter().position(|v| !v.is_finite()) {
            return Err(mf_error(format!(
                "solution is not finite (entry {i} = {})",
                b[i]
            )));
        }
        Ok(())
    }
}

impl LinearSolver for MultifrontalSolver {
    fn factorize(&mut self, a: &SparseMatrix) -> Result<()> {
        if a.n_rows() != a.n_cols() {
            return Err(mf_error(format!(
                "matrix is not square ({} x {})",
                a.n_rows(),
                a.n_cols()
            )));
        }
        if let Some(k) = a.values().iter().position(|v| !v.is_finite()) {
            self.factorized = false;
            return Err(mf_error(format!("matrix entry {k} is not finite")));
        }
        self.ensure_symbolic(a.pattern())?;
        self.factorize_numeric(a)
    }

    fn solve_in_place(&self, b: &mut [f64]) -> Result<()> {
        self.solve_impl(b, false)
    }

    fn solve_transpose_in_place(&self, b: &mut [f64]) -> Result<()> {
        self.solve_impl(b, true)
    }

    fn name(&self) -> &str {
        SOLVER_NAME
    }
}

/// Read-only data of the numeric factorization of the fronts.
struct FrontInput<'a> {
    s: &'a Symbolic,
    p: &'a SparsityPattern,
    vals: &'a [f64],
    /// Equilibration (original numbering).
    rs: &'a [f64],
    cs: &'a [f64],
    /// Static pivot threshold.
    tau: f64,
    /// Panel width of the dense LU.
    bs: usize,
}

/// State shared by the threads: the contribution blocks waiting for their parent and the
/// memory statistics.
struct Shared {
    cbs: Vec<Mutex<Option<Vec<f64>>>>,
    live: AtomicUsize,
    max_live: AtomicUsize,
}

/// A front and its parts of the factor array and of the row permutation.
type FrontOut<'a> = (usize, &'a mut [f64], &'a mut [u32]);

/// Work arrays of one thread.
struct Workspace {
    /// Local position of a variable (new numbering) in the current front, `u32::MAX` outside.
    loc: Vec<u32>,
    rel: Vec<usize>,
    runs: Vec<(usize, usize, usize)>,
    piv: Vec<usize>,
}

/// Dense floating-point operations of a front with `nf` fully summed and `nc` contribution
/// variables: LU of the `m x nf` panel, `U₁₂` solve, Schur product.
fn front_flops(nf: usize, nc: usize) -> f64 {
    let (x, c) = (nf as f64, nc as f64);
    x * x * (c + x) - x * x * x / 3.0 + x * x * c + 2.0 * x * c * c
}

/// Subtrees split off below this fraction of the total flops divided by the thread count.
const SUBTREE_SPLIT: f64 = 8.0;

/// Splits the assembly tree for `threads` threads: the subtrees whose flops are below
/// `total / (SUBTREE_SPLIT · threads)` and whose parent's subtree is not, packed into at most
/// `4 · threads` groups of balanced flops (largest first); and the remaining fronts (the top
/// of the tree). Each group's fronts and the top are in increasing order (children first).
/// With one thread: one group of all fronts.
fn schedule(s: &Symbolic, threads: usize) -> (Vec<Vec<usize>>, Vec<usize>) {
    let ns = s.n_fronts();
    if threads <= 1 || ns == 0 {
        return (vec![(0..ns).collect()], Vec::new());
    }
    let mut sub: Vec<f64> = (0..ns)
        .map(|f| front_flops(s.begin[f + 1] - s.begin[f], s.row_ptr[f + 1] - s.row_ptr[f]))
        .collect();
    for f in 0..ns {
        if s.parent[f] != usize::MAX {
            sub[s.parent[f]] += sub[f];
        }
    }
    let roots: Vec<usize> = (0..ns).filter(|&f| s.parent[f] == usize::MAX).collect();
    let total: f64 = roots.iter().map(|&r| sub[r]).sum();
    let target = total / (SUBTREE_SPLIT * threads as f64);
    // Flops are nonnegative, so their bit patterns order like the values.
    let mut heap: BinaryHeap<(u64, usize)> = roots.iter().map(|&r| (sub[r].to_bits(), r)).collect();
    let mut top = Vec::new();
    while let Some(&(fl, f)) = heap.peek() {
        if f64::from_bits(fl) <= target {
            break;
        }
        heap.pop();
        top.push(f);
        for &c in s.front_children(f) {
            heap.push((sub[c as usize].to_bits(), c as usize));
        }
    }
    top.sort_unstable();
    let mut subtrees: Vec<(u64, usize)> = heap.into_vec();
    subtrees.sort_unstable_by(|x, y| y.cmp(x));
    // Longest processing time first into the least loaded group.
    let n_groups = subtrees.len().min(4 * threads);
    let mut load = vec![0.0f64; n_groups];
    let mut groups: Vec<Vec<usize>> = vec![Vec::new(); n_groups];
    let mut stack = Vec::new();
    for &(fl, r) in &subtrees {
        let g = (0..n_groups)
            .min_by(|&i, &j| load[i].total_cmp(&load[j]).then(i.cmp(&j)))
            .unwrap_or(0);
        load[g] += f64::from_bits(fl);
        stack.push(r);
        while let Some(f) = stack.pop() {
            groups[g].push(f);
            stack.extend(s.front_children(f).iter().map(|&c| c as usize));
        }
    }
    for g in &mut groups {
        g.sort_unstable();
    }
    let mut order: Vec<usize> = (0..n_groups).collect();
    order.sort_by(|&i, &j| load[j].total_cmp(&load[i]).then(i.cmp(&j)));
    let groups = order
        .into_iter()
        .map(|g| std::mem::take(&mut groups[g]))
        .collect();
    if std::env::var_os("EULERFSI_MF_DEBUG").is_some() {
        let top_flops: f64 = top
            .iter()
            .map(|&f| front_flops(s.begin[f + 1] - s.begin[f], s.row_ptr[f + 1] - s.row_ptr[f]))
            .sum();
        eprintln!(
            "multifrontal schedule: {} subtrees in {n_groups} groups (loads {:?}), top {} fronts \
             {:.1} % of {total:.3e} flops",
            subtrees.len(),
            load.iter()
                .map(|l| format!("{:.2e}", l))
                .collect::<Vec<_>>(),
            top.len(),
            100.0 * top_flops / total
        );
    }
    (groups, top)
}

/// Factorizes the fronts of `job` (increasing order) with one workspace; returns the number
/// of static pivots, or the first failing front and its error.
fn run_fronts(
    inp: &FrontInput<'_>,
    sh: &Shared,
    job: Vec<FrontOut<'_>>,
    par: Par,
) -> std::result::Result<usize, (usize, Error)> {
    let s = inp.s;
    let mut ws = Workspace {
        loc: vec![u32::MAX; s.n],
        rel: Vec::new(),
        runs: Vec::new(),
        piv: Vec::new(),
    };
    let mut n_static = 0;
    for (f, fac, perm) in job {
        n_static += factor_front(inp, sh, &mut ws, f, fac, perm, par).map_err(|e| (f, e))?;
    }
    Ok(n_static)
}

/// Assembles front `f` (original entries and the children's contribution blocks, which are
/// freed), factorizes it partially, stores its factors in `fac` and its row permutation in
/// `perm`, and leaves its contribution block in `sh`. Returns the number of static pivots.
fn factor_front(
    inp: &FrontInput<'_>,
    sh: &Shared,
    ws: &mut Workspace,
    f: usize,
    fac: &mut [f64],
    perm: &mut [u32],
    par: Par,
) -> Result<usize> {
    let (s, p, vals, rs, cs) = (inp.s, inp.p, inp.vals, inp.rs, inp.cs);
    let loc = &mut ws.loc;
    let (b, e) = (s.begin[f], s.begin[f + 1]);
    let nf = e - b;
    let rows = s.front_rows(f);
    let nc = rows.len();
    let m = nf + nc;
    for (i, j) in (b..e).enumerate() {
        loc[j] = i as u32;
    }
    for (i, &r) in rows.iter().enumerate() {
        loc[r as usize] = (nf + i) as u32;
    }
    // The front `[L | R]`, `m x m`: its first `nf` columns directly in the factor array
    // (`m x nf`, later `L₁₁\U₁₁` and `L₂₁`), the rest as `R₁ = U₁₂` (`nf x nc`, also in the
    // factor array) and `R₂` (`nc x nc`, becomes the contribution block), all column-major;
    // nothing is copied after the factorization.
    let (lf, u12) = fac.split_at_mut(m * nf);
    lf.fill(0.0);
    u12.fill(0.0);
    let mut schur = Vec::new();
    schur.try_reserve_exact(nc * nc).map_err(|_| {
        mf_error(format!(
            "out of memory allocating a contribution block of {nc}²"
        ))
    })?;
    schur.resize(nc * nc, 0.0);
    // Original entries: row and column of every fully summed variable.
    let bad_structure = || mf_error("internal: matrix entry outside its front (symbolic analysis)");
    for j in b..e {
        let old = s.fwd[j];
        let lj = j - b;
        for pos in p.row_ptr()[old]..p.row_ptr()[old + 1] {
            let nk = s.inv[p.col_idx()[pos]];
            if nk >= b {
                let lk = loc[nk];
                if lk == u32::MAX {
                    return Err(bad_structure());
                }
                let v = vals[pos] * rs[old] * cs[p.col_idx()[pos]];
                let lk = lk as usize;
                if lk < nf {
                    lf[lk * m + lj] += v;
                } else {
                    u12[(lk - nf) * nf + lj] += v;
                }
            }
        }
        match &s.transpose {
            None => {
                for &k in p.row(old) {
                    let nk = s.inv[k];
                    if nk >= e {
                        if let Some(pos) = p.find(k, old) {
                            lf[lj * m + loc[nk] as usize] += vals[pos] * rs[k] * cs[old];
                        }
                    }
                }
            }
            Some((cp, ri, src)) => {
                for q in cp[old]..cp[old + 1] {
                    let nk = s.inv[ri[q] as usize];
                    if nk >= e {
                        let lk = loc[nk];
                        if lk == u32::MAX {
                            return Err(bad_structure());
                        }
                        let k = ri[q] as usize;
                        lf[lj * m + lk as usize] += vals[src[q]] * rs[k] * cs[old];
                    }
                }
            }
        }
    }
    // Extend-add of the children's contribution blocks (in child order), which are freed.
    for &c in s.front_children(f) {
        let c = c as usize;
        let taken = sh.cbs[c]
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
            .take();
        let Some(cb) = taken else {
            return Err(mf_error("internal: missing contribution block"));
        };
        let crows = s.front_rows(c);
        let ncc = crows.len();
        let rel = &mut ws.rel;
        rel.clear();
        for &r in crows {
            let l = loc[r as usize];
            if l == u32::MAX {
                return Err(mf_error(
                    "internal: contribution block row outside the parent front",
                ));
            }
            rel.push(l as usize);
        }
        // Runs of consecutive target rows (node blocks, neighbouring nodes): each run is one
        // contiguous slice addition. A run does not cross row `nf` (in the columns `≥ nf`
        // the rows `< nf` and `≥ nf` are in different arrays).
        let runs = &mut ws.runs;
        runs.clear();
        let mut i = 0;
        while i < ncc {
            let start = i;
            while i + 1 < ncc && rel[i + 1] == rel[i] + 1 && rel[i + 1] != nf {
                i += 1;
            }
            i += 1;
            runs.push((start, rel[start], i - start));
        }
        let add = |col: &mut [f64], src: &[f64], from: usize| {
            for (x, &v) in col.iter_mut().zip(&src[from..]) {
                *x += v;
            }
        };
        for (jj, &cj) in rel.iter().enumerate() {
            let src = &cb[jj * ncc..(jj + 1) * ncc];
            if cj < nf {
                let col = &mut lf[cj * m..(cj + 1) * m];
                for &(from, to, len) in runs.iter() {
                    add(&mut col[to..to + len], src, from);
                }
            } else {
                let c = cj - nf;
                let top = &mut u12[c * nf..(c + 1) * nf];
                let bottom = &mut schur[c * nc..(c + 1) * nc];
                for &(from, to, len) in runs.iter() {
                    if to < nf {
                        add(&mut top[to..to + len], src, from);
                    } else {
                        add(&mut bottom[to - nf..to - nf + len], src, from);
                    }
                }
            }
        }
        sh.live.fetch_sub(cb.len(), AtomicOrdering::Relaxed);
    }
    loc[b..e].fill(u32::MAX);
    for &r in rows {
        loc[r as usize] = u32::MAX;
    }
    // Partial factorization.
    for (i, q) in perm.iter_mut().enumerate() {
        *q = i as u32;
    }
    if ws.piv.len() < nf {
        ws.piv.resize(nf, 0);
    }
    let n_static = partial_lu(
        lf,
        u12,
        &mut schur,
        m,
        nf,
        perm,
        &mut ws.piv,
        inp.tau,
        inp.bs,
        par,
    )
    .map_err(|j| {
        mf_error(format!(
            "matrix is singular: column {} (ordered position {}) is zero after \
                 elimination of the previous ones",
            s.fwd[b + j],
            b + j
        ))
    })?;
    if nc > 0 {
        let cb = schur;
        let now = sh.live.fetch_add(cb.len(), AtomicOrdering::Relaxed) + cb.len();
        sh.max_live.fetch_max(now, AtomicOrdering::Relaxed);
        *sh.cbs[f]
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner) = Some(cb);
    }
    Ok(n_static)
}

/// Partial LU of the front `[L | R]` (`m x m`, `nf` fully summed variables) given as the
/// column-major `m x nf` matrix `l`, the `nf x nc` matrix `u12` (rows `< nf` of `R`) and the
/// `nc x nc` matrix `schur` (rows `≥ nf` of `R`), pivoting in the rows `< nf` only: `L₁₁\U₁₁`
/// and `L₂₁` in `l`, then `U₁₂ = L₁₁⁻¹ P R₁` in `u12` and the Schur complement
/// `R₂ − L₂₁ U₁₂` in `schur`. Returns the number of static pivots, or the local column that
/// is exactly zero.
///
/// The `nf` columns are factorized recursively (left half, triangular solve and product for
/// the right half, right half), down to panels of at most `bs` columns done column by
/// column. Row interchanges are recorded in `piv` (length `≥ nf`) and applied lazily, block
/// column by block column (contiguous memory), as in LAPACK's `getrf`: a panel swaps its own
/// columns, the recursion applies a half's interchanges to the other half, and `U₁₂`
/// receives all of them before it is computed. The result is the same as with whole-row
/// interchanges at every pivot.
#[allow(clippy::too_many_arguments)]
fn partial_lu(
    l: &mut [f64],
    u12: &mut [f64],
    schur: &mut [f64],
    m: usize,
    nf: usize,
    perm: &mut [u32],
    piv: &mut [usize],
    tau: f64,
    bs: usize,
    par: Par,
) -> std::result::Result<usize, usize> {
    let mut n_static = 0;
    lu_columns(l, m, nf, 0, nf, perm, piv, tau, bs, par, &mut n_static)?;
    if m > nf {
        let nc = m - nf;
        apply_interchanges(u12, nf, piv, 0, nf, 0, nc);
        let l = MatRef::from_column_major_slice(l, m, nf);
        let mut top = MatMut::from_column_major_slice_mut(u12, nf, nc);
        solve_unit_lower_triangular_in_place(l.submatrix(0, 0, nf, nf), top.rb_mut(), par);
        matmul(
            MatMut::from_column_major_slice_mut(schur, nc, nc),
            Accum::Add,
            l.submatrix(nf, 0, nc, nf),
            top.rb(),
            -1.0,
            par,
        );
    }
    Ok(n_static)
}

/// Applies the row interchanges `j <-> piv[j]`, `j = j0..j1` in this order, to the columns
/// `c0..c1` of the column-major matrix `a` with `m` rows.
fn apply_interchanges(
    a: &mut [f64],
    m: usize,
    piv: &[usize],
    j0: usize,
    j1: usize,
    c0: usize,
    c1: usize,
) {
    if (j0..j1).all(|j| piv[j] == j) {
        return;
    }
    for col in a[c0 * m..c1 * m].chunks_exact_mut(m) {
        for (j, &p) in piv.iter().enumerate().take(j1).skip(j0) {
            if p != j {
                col.swap(j, p);
            }
        }
    }
}

/// LU of the columns `k0..k1` (rows `k0..m`, pivots among rows `< nf`) of the column-major
/// `m x nf` matrix `a`, all earlier
/// columns' updates and interchanges already applied to them. On return the interchanges of
/// `k0..k1` (recorded in `piv`) are applied to the columns `k0..k1` only.
#[allow(clippy::too_many_arguments)]
fn lu_columns(
    a: &mut [f64],
    m: usize,
    nf: usize,
    k0: usize,
    k1: usize,
    perm: &mut [u32],
    piv: &mut [usize],
    tau: f64,
    bs: usize,
    par: Par,
    n_static: &mut usize,
) -> std::result::Result<(), usize> {
    if k1 - k0 > bs {
        let mid = k0 + (k1 - k0) / 2;
        lu_columns(a, m, nf, k0, mid, perm, piv, tau, bs, par, n_static)?;
        apply_interchanges(a, m, piv, k0, mid, mid, k1);
        {
            let mat = MatMut::from_column_major_slice_mut(a, m, nf);
            let (left, right) = mat.split_at_col_mut(mid);
            let left = left.rb();
            let (top, bottom) = right.split_at_row_mut(mid);
            let mut a12 = top.submatrix_mut(k0, 0, mid - k0, k1 - mid);
            solve_unit_lower_triangular_in_place(
                left.submatrix(k0, k0, mid - k0, mid - k0),
                a12.rb_mut(),
                par,
            );
            matmul(
                bottom.submatrix_mut(0, 0, m - mid, k1 - mid),
                Accum::Add,
                left.submatrix(mid, k0, m - mid, mid - k0),
                a12.rb(),
                -1.0,
                par,
            );
        }
        lu_columns(a, m, nf, mid, k1, perm, piv, tau, bs, par, n_static)?;
        apply_interchanges(a, m, piv, mid, k1, k0, mid);
        return Ok(());
    }
    for j in k0..k1 {
        let col = &a[j * m..(j + 1) * m];
        let (mut p, mut best) = (j, col[j].abs());
        for (i, v) in col.iter().enumerate().take(nf).skip(j + 1) {
            if v.abs() > best {
                best = v.abs();
                p = i;
            }
        }
        piv[j] = p;
        if p != j {
            for c in k0..k1 {
                a.swap(c * m + j, c * m + p);
            }
            perm.swap(j, p);
        }
        let pv = a[j * m + j];
        if pv.abs() <= tau {
            if pv == 0.0 && a[j * m + j + 1..(j + 1) * m].iter().all(|&v| v == 0.0) {
                return Err(j);
            }
            a[j * m + j] = if pv >= 0.0 { tau } else { -tau };
            *n_static += 1;
        }
        let inv = 1.0 / a[j * m + j];
        for v in &mut a[j * m + j + 1..(j + 1) * m] {
            *v *= inv;
        }
        let (left, right) = a.split_at_mut((j + 1) * m);
        let lcol = &left[j * m + j + 1..(j + 1) * m];
        for c in j + 1..k1 {
            let cc = &mut right[(c - j - 1) * m..(c - j) * m];
            let u = cc[j];
            if u != 0.0 {
                for (x, &l) in cc[j + 1..].iter_mut().zip(lcol) {
                    *x -= l * u;
                }
            }
        }
    }
    Ok(())
}

/// Symbolic analysis of `p` (see the [module documentation](self)).
fn analyse(p: &SparsityPattern, params: &MultifrontalParams) -> Result<Symbolic> {
    let n = p.n_rows();
    if n >= u32::MAX as usize {
        return Err(mf_error("matrix too large (2³² rows or more)"));
    }
    let nnz = p.n_nonzeros();
    // Structural symmetry; otherwise the CSC structure of A and the pattern of A + Aᵀ.
    let symmetric = (0..n).all(|r| p.row(r).iter().all(|&c| p.find(c, r).is_some()));
    let (transpose, sym_arrays) = if symmetric {
        (None, None)
    } else {
        let mut cp = vec![0usize; n + 1];
        for &c in p.col_idx() {
            cp[c + 1] += 1;
        }
        for j in 0..n {
            cp[j + 1] += cp[j];
        }
        let mut next = cp[..n].to_vec();
        let mut ri = vec![0u32; nnz];
        let mut src = vec![0usize; nnz];
        for r in 0..n {
            for k in p.row_ptr()[r]..p.row_ptr()[r + 1] {
                let c = p.col_idx()[k];
                ri[next[c]] = r as u32;
                src[next[c]] = k;
                next[c] += 1;
            }
        }
        // Union pattern, row by row (both lists sorted).
        let mut up = vec![0usize];
        let mut ui = Vec::with_capacity(2 * nnz);
        for r in 0..n {
            let a = p.row(r);
            let b = &ri[cp[r]..cp[r + 1]];
            let (mut i, mut j) = (0, 0);
            while i < a.len() || j < b.len() {
                let x = if j == b.len() || (i < a.len() && a[i] <= b[j] as usize) {
                    i += 1;
                    a[i - 1]
                } else {
                    j += 1;
                    b[j - 1] as usize
                };
                if ui.len() == *up.last().unwrap() || *ui.last().unwrap() != x {
                    ui.push(x);
                }
            }
            up.push(ui.len());
        }
        (Some((cp, ri, src)), Some((up, ui)))
    };
    let (rp, ci) = match &sym_arrays {
        Some((up, ui)) => (up.as_slice(), ui.as_slice()),
        None => (p.row_ptr(), p.col_idx()),
    };
    let nd = NestedDissectionParams {
        leaf_size: params.leaf_size,
        separator_width: params.separator_width,
        index_split: params.index_split,
    };
    let (_, perm) = ordering::nested_dissection(n, rp, ci, nd);
    let view = SymbolicSparseColMatRef::new_checked(n, n, rp, None, ci);
    let k = params.relax_factor.max(1);
    let relax = [
        (4 * k, 1.0),
        (16 * k, 0.8),
        (48 * k, 0.1),
        (usize::MAX, 0.05),
    ];
    let supernodal_params = SymbolicSupernodalParams {
        relax: params.relaxed_supernodes.then_some(&relax[..]),
    };
    let chol = factorize_symbolic_cholesky(
        view,
        Side::Upper,
        SymmetricOrdering::Custom(PermRef::new_checked(&perm.fwd, &perm.inv, n)),
        CholeskySymbolicParams {
            supernodal_flop_ratio_threshold: SupernodalThreshold::FORCE_SUPERNODAL,
            supernodal_params,
            ..Default::default()
        },
    )
    .map_err(|e| mf_error(format!("symbolic analysis failed: {e:?}")))?;
    drop(sym_arrays);
    let SymbolicCholeskyRaw::Supernodal(sn) = chol.raw() else {
        return Err(mf_error("internal: faer returned a simplicial structure"));
    };
    let ns = sn.n_supernodes();
    let mut begin: Vec<usize> = sn.supernode_begin().to_vec();
    begin.push(n);
    let rp_s = sn.col_ptr_for_row_idx();
    let mut row_ptr = Vec::with_capacity(ns + 1);
    row_ptr.push(0usize);
    let mut rows: Vec<u32> = Vec::with_capacity(rp_s[ns]);
    for f in 0..ns {
        let start = rows.len();
        rows.extend(sn.row_idx()[rp_s[f]..rp_s[f + 1]].iter().map(|&r| r as u32));
        rows[start..].sort_unstable();
        if rows[start..]
            .first()
            .is_some_and(|&r| (r as usize) < begin[f + 1])
        {
            return Err(mf_error("internal: supernode pattern overlaps its columns"));
        }
        row_ptr.push(rows.len());
    }
    drop(chol);
    // Supernode of each column, parents, children.
    let mut super_of = vec![0u32; n];
    for f in 0..ns {
        super_of[begin[f]..begin[f + 1]].fill(f as u32);
    }
    let parent: Vec<usize> = (0..ns)
        .map(|f| {
            rows[row_ptr[f]..row_ptr[f + 1]]
                .first()
                .map_or(usize::MAX, |&r| super_of[r as usize] as usize)
        })
        .collect();
    drop(super_of);
    let mut child_ptr = vec![0usize; ns + 1];
    for &q in &parent {
        if q != usize::MAX {
            child_ptr[q + 1] += 1;
        }
    }
    for f in 0..ns {
        child_ptr[f + 1] += child_ptr[f];
    }
    let mut next = child_ptr[..ns].to_vec();
    let mut children = vec![0u32; child_ptr[ns]];
    for (f, &q) in parent.iter().enumerate() {
        if q != usize::MAX {
            children[next[q]] = f as u32;
            next[q] += 1;
        }
    }
    let mut fac_off = Vec::with_capacity(ns + 1);
    fac_off.push(0usize);
    let mut max_front = 0;
    let mut flops = 0.0;
    for f in 0..ns {
        let nf = begin[f + 1] - begin[f];
        let nc = row_ptr[f + 1] - row_ptr[f];
        max_front = max_front.max(nf + nc);
        flops += front_flops(nf, nc);
        fac_off.push(fac_off[f] + nf * (nf + 2 * nc));
    }
    Ok(Symbolic {
        n,
        fwd: perm.fwd,
        inv: perm.inv,
        begin,
        row_ptr,
        rows,
        parent,
        child_ptr,
        children,
        fac_off,
        max_front,
        flops,
        transpose,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::solver::direct::DirectSolver;
    use crate::solver::sparse::test_matrices::convection_diffusion;

    fn rhs(n: usize) -> Vec<f64> {
        (0..n)
            .map(|i| ((i * 7919) % 101) as f64 / 101.0 - 0.3)
            .collect()
    }

    fn rel_diff(x: &[f64], y: &[f64]) -> f64 {
        let d: f64 = x.iter().zip(y).map(|(a, b)| (a - b).powi(2)).sum::<f64>();
        let s: f64 = y.iter().map(|b| b * b).sum::<f64>();
        (d / s).sqrt()
    }

    /// Solves `a` and `aᵀ` with the multifrontal and the default direct solver and compares.
    fn compare(a: &SparseMatrix, mf: &mut MultifrontalSolver) -> (f64, f64) {
        let mut d = DirectSolver::new();
        d.factorize(a).unwrap();
        mf.factorize(a).unwrap();
        let b = rhs(a.n_rows());
        let (mut x, mut y) = (b.clone(), b.clone());
        d.solve_in_place(&mut x).unwrap();
        mf.solve_in_place(&mut y).unwrap();
        let plain = rel_diff(&y, &x);
        let (mut x, mut y) = (b.clone(), b);
        d.solve_transpose_in_place(&mut x).unwrap();
        mf.solve_transpose_in_place(&mut y).unwrap();
        (plain, rel_diff(&y, &x))
    }

    /// Node-blocked Stokes-like saddle point on an `m x m` grid: per node (u, v, p), a
    /// nonsymmetric convection-diffusion block for u and v, divergence couplings, and a zero
    /// pressure diagonal (stored), so pivoting inside the fronts is required.
    fn blocked_saddle_point(m: usize) -> SparseMatrix {
        let node = |i: usize, j: usize| i * m + j;
        let mut rows = Vec::new();
        for i in 0..m {
            for j in 0..m {
                let mut nb = Vec::new();
                for (di, dj) in [(0i64, 0i64), (-1, 0), (1, 0), (0, -1), (0, 1)] {
                    let (a, b) = (i as i64 + di, j as i64 + dj);
                    if a >= 0 && b >= 0 && a < m as i64 && b < m as i64 {
                        nb.push(node(a as usize, b as usize));
                    }
                }
                nb.sort_unstable();
                let cols: Vec<usize> = nb.iter().flat_map(|&q| 3 * q..3 * q + 3).collect();
                for _ in 0..3 {
                    rows.push(cols.clone());
                }
            }
        }
        let n = 3 * m * m;
        let mut a = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(n, &rows)));
        for i in 0..m {
            for j in 0..m {
                let q = node(i, j);
                for f in 0..2 {
                    a.add(3 * q + f, 3 * q + f, 4.3);
                }
                for (di, dj, w) in [
                    (-1i64, 0i64, -1.2),
                    (1, 0, -0.8),
                    (0, -1, -1.1),
                    (0, 1, -0.9),
                ] {
                    let (ii, jj) = (i as i64 + di, j as i64 + dj);
                    if ii < 0 || jj < 0 || ii >= m as i64 || jj >= m as i64 {
                        continue;
                    }
                    let r = node(ii as usize, jj as usize);
                    for f in 0..2 {
                        a.add(3 * q + f, 3 * r + f, w);
                    }
                    // Divergence / gradient: B and Bᵀ with the central difference sign.
                    let (f, s) = if di != 0 {
                        (0, di as f64)
                    } else {
                        (1, dj as f64)
                    };
                    a.add(3 * q + 2, 3 * r + f, 0.5 * s);
                    a.add(3 * r + f, 3 * q + 2, -0.5 * s);
                }
            }
        }
        a
    }

    #[test]
    fn solves_convection_diffusion_like_direct_solver() {
        let a = convection_diffusion(40, 1.0, 0.0);
        let mut mf = MultifrontalSolver::new();
        let (d, dt) = compare(&a, &mut mf);
        assert!(d < 1e-12 && dt < 1e-12, "{d:e} {dt:e}");
        assert_eq!(mf.n_static_pivots(), 0);
        assert!(mf.n_fronts() > 1);
    }

    #[test]
    fn saddle_point_with_zero_pressure_diagonal() {
        for relaxed in [true, false] {
            let a = blocked_saddle_point(30);
            let mut mf = MultifrontalSolver::with_params(MultifrontalParams {
                relaxed_supernodes: relaxed,
                leaf_size: 8,
                ..Default::default()
            });
            let (d, dt) = compare(&a, &mut mf);
            eprintln!(
                "relaxed {relaxed}: {d:e} {dt:e}, {} static pivots, {} fronts",
                mf.n_static_pivots(),
                mf.n_fronts()
            );
            assert!(d < 1e-12 && dt < 1e-12, "{d:e} {dt:e}");
        }
    }

    #[test]
    fn nonsymmetric_pattern() {
        // Convection-diffusion with one extra upper entry per row: structurally unsymmetric.
        let base = convection_diffusion(12, 1.0, 0.0);
        let n = base.n_rows();
        let rows: Vec<Vec<usize>> = (0..n)
            .map(|r| {
                let mut v = base.pattern().row(r).to_vec();
                if r + 7 < n {
                    v.push(r + 7);
                }
                v.sort_unstable();
                v.dedup();
                v
            })
            .collect();
        let mut a = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(n, &rows)));
        for r in 0..n {
            for &c in base.pattern().row(r) {
                a.add(r, c, base.get(r, c));
            }
            if r + 7 < n {
                a.add(r, r + 7, 0.3);
            }
        }
        let mut mf = MultifrontalSolver::new();
        let (d, dt) = compare(&a, &mut mf);
        assert!(d < 1e-12 && dt < 1e-12, "{d:e} {dt:e}");
    }

    #[test]
    fn factors_larger_than_the_memory_limit_are_an_error() {
        let a = convection_diffusion(20, 1.0, 0.0);
        let mut small = MultifrontalSolver::with_params(MultifrontalParams {
            memory_limit: Some(1000.0),
            ..Default::default()
        });
        let err = small.factorize(&a).unwrap_err().to_string();
        assert!(
            err.contains("the factors need") && err.contains("available"),
            "{err}"
        );
        assert!(!small.is_factorized());
        // Enough memory: the same matrix factorizes.
        let mut ample = MultifrontalSolver::with_params(MultifrontalParams {
            memory_limit: Some(1e12),
            ..Default::default()
        });
        ample.factorize(&a).unwrap();
        assert!(ample.is_factorized());
    }

    #[test]
    fn refactorization_reuses_symbolic_analysis() {
        let a = blocked_saddle_point(20);
        let mut mf = MultifrontalSolver::new();
        mf.factorize(&a).unwrap();
        let mut a2 = a.clone();
        for (k, v) in a2.values_mut().iter_mut().enumerate() {
            *v *= 1.0 + 0.1 * ((k % 7) as f64 - 3.0) / 3.0;
        }
        let (d, dt) = compare(&a2, &mut mf);
        assert!(d < 1e-12 && dt < 1e-12, "{d:e} {dt:e}");
        assert_eq!(mf.n_symbolic_factorizations(), 1);
        assert_eq!(mf.n_factorizations(), 2);
        // A new pattern gives a new analysis.
        let c = convection_diffusion(9, 0.5, 0.0);
        let (d, _) = compare(&c, &mut mf);
        assert!(d < 1e-12);
        assert_eq!(mf.n_symbolic_factorizations(), 2);
    }

    #[test]
    fn result_independent_of_thread_count() {
        // Fronts large enough for faer's parallel kernels to split the work.
        let a = blocked_saddle_point(60);
        let b = rhs(a.n_rows());
        let solve = |par: Par| {
            let mut mf = MultifrontalSolver::new().with_parallelism(par);
            mf.factorize(&a).unwrap();
            let mut x = b.clone();
            mf.solve_in_place(&mut x).unwrap();
            let mut y = b.clone();
            mf.solve_transpose_in_place(&mut y).unwrap();
            (x, y)
        };
        let seq = solve(Par::Seq);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        let par = pool.install(|| solve(Par::rayon(3)));
        assert!(
            seq == par,
            "results differ between Par::Seq and Par::rayon(3)"
        );
    }

    #[test]
    fn subtree_parallelism_gives_the_same_factors() {
        // Sequential (one thread) against 2 and 3 threads: concurrent subtrees, parallel dense
        // kernels at the top of the tree. Also the transposed solve and a refactorization.
        let a = blocked_saddle_point(70);
        let b = rhs(a.n_rows());
        let solve = |threads: usize| {
            let mut mf = MultifrontalSolver::with_params(MultifrontalParams {
                threads,
                leaf_size: 16,
                ..Default::default()
            });
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .unwrap();
            pool.install(|| {
                mf.factorize(&a).unwrap();
                mf.factorize(&a).unwrap();
            });
            let mut x = b.clone();
            mf.solve_in_place(&mut x).unwrap();
            let mut y = b.clone();
            mf.solve_transpose_in_place(&mut y).unwrap();
            (mf.factors.clone(), mf.perm.clone(), x, y)
        };
        let seq = solve(1);
        let s = MultifrontalSolver::with_params(MultifrontalParams {
            leaf_size: 16,
            ..Default::default()
        });
        let mut s = s;
        s.analyze(&a).unwrap();
        let (groups, top) = schedule(s.symbolic.as_ref().unwrap(), 2);
        assert!(
            groups.len() > 1 && !top.is_empty(),
            "{} {}",
            groups.len(),
            top.len()
        );
        for threads in [2, 3] {
            let par = solve(threads);
            assert!(seq == par, "results differ between 1 and {threads} threads");
        }
    }

    #[test]
    fn parallel_matmul_is_deterministic() {
        // The top fronts use faer's parallel kernels; their results must not depend on the
        // number of threads (shapes as in large fronts: panels, Schur updates).
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(3)
            .build()
            .unwrap();
        for &(m, k, n) in &[
            (700, 300, 500),
            (1200, 64, 1100),
            (257, 513, 1031),
            (900, 900, 40),
        ] {
            let g = |r: usize, c: usize, s: usize| {
                ((r * 7919 + c * 104729 + s * 31) % 1009) as f64 / 1009.0 - 0.5
            };
            let a = faer::Mat::<f64>::from_fn(m, k, |i, j| g(i, j, 1));
            let b = faer::Mat::<f64>::from_fn(k, n, |i, j| g(i, j, 2));
            let c0 = faer::Mat::<f64>::from_fn(m, n, |i, j| g(i, j, 3));
            let run = |par: Par| {
                let mut c = c0.clone();
                matmul(c.as_mut(), Accum::Add, a.as_ref(), b.as_ref(), -1.0, par);
                let mut t = b.clone();
                let l = faer::Mat::<f64>::from_fn(k, k, |i, j| {
                    if i == j {
                        1.0
                    } else {
                        g(i, j, 4) / k as f64
                    }
                });
                solve_unit_lower_triangular_in_place(l.as_ref(), t.as_mut(), par);
                (c, t)
            };
            let seq = run(Par::Seq);
            for t in [2, 3] {
                let par = pool.install(|| run(Par::rayon(t)));
                assert!(
                    seq == par,
                    "{m}x{k}x{n}: Par::rayon({t}) differs from Par::Seq"
                );
            }
        }
    }

    #[test]
    fn singular_matrices_are_errors() {
        let mut a = convection_diffusion(10, 1.0, 0.0);
        let p = Arc::clone(a.pattern());
        for k in p.row_ptr()[37]..p.row_ptr()[38] {
            a.values_mut()[k] = 0.0;
        }
        let mut mf = MultifrontalSolver::new();
        let e = mf.factorize(&a).unwrap_err();
        assert!(
            matches!(&e, Error::LinearSolver { solver, .. } if solver == SOLVER_NAME),
            "{e}"
        );
        assert!(!mf.is_factorized());
        let mut b = vec![1.0; 100];
        assert!(mf.solve_in_place(&mut b).is_err());
        // Rank-deficient with nonzero diagonal.
        let mut r = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(
            2,
            &[vec![0, 1], vec![0, 1]],
        )));
        r.values_mut().copy_from_slice(&[1.0, 1.0, 1.0, 1.0]);
        assert!(MultifrontalSolver::new().factorize(&r).is_err());
        // Structurally singular: an empty row.
        let rows = vec![vec![0, 1], vec![], vec![1, 2]];
        let mut z = SparseMatrix::zeros(Arc::new(SparsityPattern::from_rows(3, &rows)));
        z.add(0, 0, 1.0);
        z.add(0, 1, 2.0);
        z.add(2, 1, 3.0);
        z.add(2, 2, 4.0);
        assert!(MultifrontalSolver::new().factorize(&z).is_err());
        // Recovers with a regular matrix.
        mf.factorize(&convection_diffusion(10, 1.0, 0.0)).unwrap();
        mf.solve_in_place(&mut b).unwrap();
        assert!(mf.solve_in_place(&mut [0.0; 3]).is_err());
    }
}
