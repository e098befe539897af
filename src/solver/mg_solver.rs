//! GMRES preconditioned by geometric multigrid behind the [`LinearSolver`] trait, so that
//! Newton's method ([`crate::solver::newton`]) can use it in place of the direct LU.
//!
//! # What `factorize` and `solve` do
//! * [`LinearSolver::set_linearization_point`] stores the Newton iterate `x`;
//!   [`LinearSolver::factorize`]`(A)` builds the level operators of the [`MeshHierarchy`]
//!   (rediscretized by the problem's kernel at `x` injected into every level, or Galerkin
//!   products `Pᵀ A P`), the Vanka smoothers and the coarsest LU ([`Multigrid::new`]).
//! * [`LinearSolver::solve_in_place`] solves `A x = b` by right-preconditioned restarted
//!   GMRES(m) ([`gmres`], Saad 2003, Alg. 6.9 / §9.3.2) from `x₀ = 0`, one multigrid cycle
//!   as the preconditioner, to `‖b − A x‖ ≤ max(rel_tol ‖b‖, abs_tol)`.
//! * [`LinearSolver::solve_transpose_in_place`] solves `Aᵀ x = b` by the same GMRES with a
//!   multigrid built from the transposed level operators `A_lᵀ` (set up at the first transposed
//!   solve after each `factorize` and kept). The transfers are unchanged: `Pᵀ Aᵀ P = (Pᵀ A P)ᵀ`,
//!   so the transposed hierarchy is the Galerkin (or rediscretized) hierarchy of `Aᵀ`. This is a
//!   preconditioner *for* `Aᵀ`, not the adjoint of the cycle for `A`; right-preconditioned GMRES
//!   needs no more.
//!
//! # Tolerance inside Newton (inexact Newton)
//! With `b = −R(x_k)` the relative tolerance is a forcing term `η` of the inexact Newton method
//! (Dembo, Eisenstat & Steihaug, SIAM J. Numer. Anal. 19 (1982)): `‖R(x_k) + A δx‖ ≤ η ‖R(x_k)‖`
//! gives linear convergence with rate about `η` once the quadratic term is smaller. Measured on
//! DFG 2D-1 levels 4 and 5 (`docs/PERFORMANCE.md`): `η = 10⁻⁴, 10⁻⁶, 10⁻⁸` all keep the 5
//! Newton steps of the exact method, with 0.57×, 0.82× and 1× the GMRES iterations; the
//! default `10⁻⁶` is the value also measured on the Fully Eulerian systems. Set
//! `abs_tol` below Newton's absolute tolerance (callers use a tenth of it), so the last linear
//! solve is not wasted on digits below the nonlinear stopping test.
//!
//! # Coarse operators
//! The rediscretized operators are the default and the only ones that work on the LPS-stabilized
//! equal-order systems: the Galerkin products drop the pressure stabilization and the Vanka
//! blocks of the first coarse level become singular (`docs/PERFORMANCE.md`, "Galerkin vs
//! rediscretized coarse operators"); [`CoarseOperator::Galerkin`] is kept for systems without
//! patch stabilization and for comparison.
//!
//! # Kernels with per-mesh data (the Fully Eulerian frozen affiliation)
//! The coarse levels are assembled by the kernel given to [`GmresMultigrid::new`]. A kernel
//! that carries data of one mesh — the Fully Eulerian kernel with its
//! `frozen_affiliation`, a per-patch table — needs one kernel per level
//! ([`GmresMultigrid::with_level_kernels`]), frozen at the injection of the *same* state, so that
//! all levels see one interface. Measured on csm-1 (`docs/PERFORMANCE.md`, "Multigrid on the Fully
//! Eulerian systems"): with the coarse affiliation taken from the current iterate instead, GMRES
//! stagnates (relative residual 2·10⁻³ after 300 iterations on level 3) once Newton's iterate is
//! far from the frozen state; with consistent levels it needs 12–29 iterations per step.
//!
//! # Errors
//! Every error is an [`Error::LinearSolver`] naming the solver (`GMRES(m) + multigrid …`); a
//! non-converged solve names the iterations and the residual reached ([`gmres`]).
//!
//! # Determinism
//! As [`gmres`] and [`Multigrid`]: the result does not depend on the number of threads.

use std::sync::{Arc, Mutex};
use std::time::Instant;

use crate::assembly::PatchKernel;
use crate::error::{Error, Result};
use crate::solver::direct::LinearSolver;
use crate::solver::gmres::{gmres, GmresReport, GmresSettings};
use crate::solver::multigrid::{
    transpose, CoarseOperator, MeshHierarchy, Multigrid, MultigridSettings,
};
use crate::solver::sparse::SparseMatrix;

/// Which linear solver Newton's method uses (a problem parameter, e.g. of DFG 2D-1).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LinearSolverKind {
    /// The sparse direct LU ([`crate::solver::direct::DirectSolver`]).
    #[default]
    Direct,
    /// [`GmresMultigrid`] with its default settings, on uniformly refined meshes only.
    GmresMg,
    /// The multifrontal LU with nested dissection
    /// ([`crate::solver::multifrontal::MultifrontalSolver`]): much less memory than
    /// [`LinearSolverKind::Direct`] on large meshes.
    Multifrontal,
}

/// Settings of [`GmresMultigrid`].
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct GmresMultigridSettings {
    /// How the coarse-level matrices are obtained.
    pub coarse_operator: CoarseOperator,
    /// Cycle and smoother.
    pub multigrid: MultigridSettings,
    /// Restart length, tolerances and iteration limit of GMRES.
    pub gmres: GmresSettings,
}

impl Default for GmresMultigridSettings {
    /// Rediscretized coarse operators, V(1,1) with multiplicative patch Vanka, GMRES(50) to a
    /// relative residual of `10⁻⁶` within 300 iterations.
    fn default() -> Self {
        Self {
            coarse_operator: CoarseOperator::Rediscretized,
            multigrid: MultigridSettings::default(),
            gmres: GmresSettings {
                restart: 50,
                rel_tol: 1e-6,
                abs_tol: 0.0,
                max_iter: 300,
            },
        }
    }
}

/// Seconds spent by a [`GmresMultigrid`] since its creation.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct GmresMultigridTimes {
    /// Coarse operators (rediscretization or Galerkin products).
    pub operators: f64,
    /// Vanka blocks, inverses and colourings.
    pub smoother: f64,
    /// Coarsest-level LU.
    pub coarse_lu: f64,
}

/// GMRES + geometric multigrid as a [`LinearSolver`] on a [`MeshHierarchy`]; the finest level
/// is the mesh of the systems it is given. See the [module documentation](self).
pub struct GmresMultigrid<'a, K: PatchKernel> {
    hierarchy: &'a MeshHierarchy,
    kernel: &'a K,
    /// Kernels of the coarse levels (coarsest first) if they differ from `kernel`.
    level_kernels: Option<Vec<K>>,
    settings: GmresMultigridSettings,
    name: String,
    state: Option<Vec<f64>>,
    ops: Vec<Arc<SparseMatrix>>,
    mg: Option<Multigrid>,
    transposed: Mutex<Option<Multigrid>>,
    last: Mutex<Option<GmresReport>>,
    times: Mutex<GmresMultigridTimes>,
}

impl<'a, K: PatchKernel> GmresMultigrid<'a, K> {
    /// A solver for the systems of `kernel` on the finest level of `hierarchy` (the systems'
    /// constrained rows and columns decoupled as [`crate::assembly::Assembler::assemble_system`]
    /// does with the hierarchy's homogeneous constraints). `kernel` rediscretizes every coarse
    /// level, so it must not carry data of one mesh (use [`Self::with_level_kernels`] then).
    pub fn new(
        hierarchy: &'a MeshHierarchy,
        kernel: &'a K,
        settings: GmresMultigridSettings,
    ) -> Self {
        let s = &settings.multigrid;
        let name = format!(
            "GMRES({}) + multigrid {:?}({},{}) {} levels",
            settings.gmres.restart,
            s.cycle,
            s.pre,
            s.post,
            hierarchy.n_levels()
        );
        Self {
            hierarchy,
            kernel,
            level_kernels: None,
            settings,
            name,
            state: None,
            ops: Vec::new(),
            mg: None,
            transposed: Mutex::new(None),
            last: Mutex::new(None),
            times: Mutex::new(GmresMultigridTimes::default()),
        }
    }

    /// As [`Self::new`], with `coarse_kernels[l]` rediscretizing coarse level `l` (coarsest
    /// first, one per level below the finest): for kernels with per-mesh data, e.g. the
    /// Fully Eulerian kernel with a frozen domain affiliation, which must then be frozen on
    /// every level at the injection of the same state, so that all levels see one interface.
    ///
    /// # Panics
    /// If `coarse_kernels` does not have one kernel per coarse level.
    pub fn with_level_kernels(
        hierarchy: &'a MeshHierarchy,
        kernel: &'a K,
        coarse_kernels: Vec<K>,
        settings: GmresMultigridSettings,
    ) -> Self {
        assert_eq!(
            coarse_kernels.len(),
            hierarchy.finest(),
            "one kernel per coarse level"
        );
        let mut s = Self::new(hierarchy, kernel, settings);
        s.level_kernels = Some(coarse_kernels);
        s
    }

    /// The settings.
    pub fn settings(&self) -> &GmresMultigridSettings {
        &self.settings
    }

    /// The report of the last successful solve.
    pub fn last_report(&self) -> Option<GmresReport> {
        self.last.lock().expect("report").clone()
    }

    /// Setup seconds summed over all `factorize` calls (and transposed setups).
    pub fn times(&self) -> GmresMultigridTimes {
        *self.times.lock().expect("times")
    }

    fn error(&self, reason: impl Into<String>) -> Error {
        Error::LinearSolver {
            solver: self.name.clone(),
            reason: reason.into(),
        }
    }

    fn check_rhs(&self, b: &[f64]) -> Result<&Multigrid> {
        let mg = self
            .mg
            .as_ref()
            .ok_or_else(|| self.error("no matrix set up (call factorize first)"))?;
        let n = self.ops.last().map_or(0, |a| a.n_rows());
        if b.len() != n {
            return Err(self.error(format!(
                "right-hand side has length {}, the matrix dimension is {n}",
                b.len()
            )));
        }
        Ok(mg)
    }

    /// GMRES from zero with `mg` as the preconditioner of `op`; the solution replaces `b`.
    fn run(
        &self,
        op: &dyn crate::solver::gmres::LinearOperator,
        mg: &Multigrid,
        b: &mut [f64],
    ) -> Result<()> {
        let mut x = vec![0.0; b.len()];
        let report = gmres(op, mg, b, &mut x, &self.settings.gmres)?;
        b.copy_from_slice(&x);
        *self.last.lock().expect("report") = Some(report);
        Ok(())
    }
}

impl<K: PatchKernel> LinearSolver for GmresMultigrid<'_, K> {
    /// Sets up the multigrid for `a`: the coarse operators at the linearization point (see
    /// [`LinearSolver::set_linearization_point`]) or by Galerkin products, the smoothers and
    /// the coarsest LU.
    ///
    /// # Errors
    /// [`Error::LinearSolver`] naming this solver if `a` is not a square matrix on the
    /// hierarchy's finest pattern, has a non-finite entry, no linearization point was set for
    /// rediscretized coarse operators, or a Vanka block or the coarsest matrix is singular.
    fn factorize(&mut self, a: &SparseMatrix) -> Result<()> {
        self.mg = None;
        self.ops.clear();
        *self.transposed.lock().expect("transposed") = None;
        let h = self.hierarchy;
        let fine = &h.patterns[h.finest()];
        let p = a.pattern();
        let same = Arc::ptr_eq(p, fine)
            || (p.n_rows() == fine.n_rows()
                && p.n_cols() == fine.n_cols()
                && p.row_ptr() == fine.row_ptr()
                && p.col_idx() == fine.col_idx());
        if !same {
            return Err(self.error(format!(
                "the matrix ({} x {}, {} entries) is not on the finest level's pattern \
                 ({} unknowns, {} entries) of the mesh hierarchy",
                a.n_rows(),
                a.n_cols(),
                p.n_nonzeros(),
                fine.n_rows(),
                fine.n_nonzeros()
            )));
        }
        if let Some(k) = a.values().iter().position(|v| !v.is_finite()) {
            return Err(self.error(format!("matrix entry {k} is not finite")));
        }
        let a_fine = Arc::new(a.clone());
        let t = Instant::now();
        let ops = match self.settings.coarse_operator {
            CoarseOperator::Galerkin => h.galerkin(a_fine),
            CoarseOperator::Rediscretized => {
                let x = self.state.as_ref().ok_or_else(|| {
                    self.error(
                        "rediscretized coarse operators need the linearization point \
                         (set_linearization_point) before factorize",
                    )
                })?;
                match &self.level_kernels {
                    None => h.rediscretize(self.kernel, x, a_fine),
                    Some(k) => h.rediscretize_with(|l| &k[l], x, a_fine),
                }
            }
        };
        let t_ops = t.elapsed().as_secs_f64();
        let mg = Multigrid::new(h, ops.clone(), self.settings.multigrid)
            .map_err(|e| self.error(format!("multigrid setup: {e}")))?;
        let st = mg.setup_times();
        let mut times = self.times.lock().expect("times");
        times.operators += t_ops;
        times.smoother += st.smoother;
        times.coarse_lu += st.coarse_lu;
        drop(times);
        self.ops = ops;
        self.mg = Some(mg);
        Ok(())
    }

    /// Solves `A x = b` by GMRES + multigrid from zero.
    ///
    /// # Errors
    /// [`Error::LinearSolver`] naming GMRES and the preconditioner, with the iterations and the
    /// relative residual reached, if the tolerance is not met within the iteration limit or the
    /// iteration breaks down; also if nothing is set up or `b` has the wrong length.
    fn solve_in_place(&self, b: &mut [f64]) -> Result<()> {
        let mg = self.check_rhs(b)?;
        self.run(&mg.fine_operator(), mg, b)
    }

    /// Solves `Aᵀ x = b` by GMRES preconditioned by the multigrid of the transposed level
    /// operators (set up at the first call after [`LinearSolver::factorize`]).
    ///
    /// # Errors
    /// As [`LinearSolver::solve_in_place`]; also a singular transposed Vanka block.
    fn solve_transpose_in_place(&self, b: &mut [f64]) -> Result<()> {
        self.check_rhs(b)?;
        let mut guard = self.transposed.lock().expect("transposed");
        if guard.is_none() {
            let t = Instant::now();
            let ops: Vec<Arc<SparseMatrix>> =
                self.ops.iter().map(|a| Arc::new(transpose(a))).collect();
            let t_ops = t.elapsed().as_secs_f64();
            let mg = Multigrid::new(self.hierarchy, ops, self.settings.multigrid)
                .map_err(|e| self.error(format!("multigrid setup (transposed): {e}")))?;
            let st = mg.setup_times();
            let mut times = self.times.lock().expect("times");
            times.operators += t_ops;
            times.smoother += st.smoother;
            times.coarse_lu += st.coarse_lu;
            *guard = Some(mg);
        }
        let mg = guard.as_ref().expect("set up above");
        self.run(&mg.fine_operator(), mg, b)
    }

    fn name(&self) -> &str {
        &self.name
    }

    fn set_linearization_point(&mut self, x: &[f64]) {
        match &mut self.state {
            Some(s) if s.len() == x.len() => s.copy_from_slice(x),
            _ => self.state = Some(x.to_vec()),
        }
    }

    fn last_iterations(&self) -> Option<usize> {
        self.last
            .lock()
            .expect("report")
            .as_ref()
            .map(|r| r.iterations)
    }
}

impl<K: PatchKernel> std::fmt::Debug for GmresMultigrid<'_, K> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("GmresMultigrid")
            .field("name", &self.name)
            .field("settings", &self.settings)
            .field("set_up", &self.mg.is_some())
            .finish()
    }
}
