//! Geometric multigrid on a hierarchy of nested meshes of one coarse mesh, as a preconditioner
//! for [`gmres`](crate::solver::gmres::gmres) (Hackbusch, *Multi-Grid Methods and
//! Applications*, Springer 1985; for the coupled Navier–Stokes systems with Vanka smoothers:
//! Turek 1999, ch. 3; John & Tobiska 2000).
//!
//! # Levels and transfer
//! Level 0 is the coarsest mesh, level `L` the finest, each a refinement of the previous one.
//! The prolongation `P_l` (level `l−1` → `l`) is the finite element interpolation of all fields:
//! the value at a fine node is the coarse FE function (hanging-node constraints of the coarse
//! level applied) at that point, evaluated in the reference coordinates of the coarse patch
//! (exact integer arithmetic, as [`crate::fe::transfer`]). It acts on *system* vectors, where
//! the constrained dofs (hanging nodes and Dirichlet data, [`AffineConstraints`]) carry no
//! information: the Newton/linear systems of this crate have the row `s · x_i = 0` and a zero
//! column for every constrained dof `i` (see [`crate::assembly::Assembler::assemble_system`]).
//! Hence `P_l` has a zero **row** for every constrained fine dof and expresses constrained coarse
//! dofs through their masters (a zero **column** for Dirichlet dofs). The restriction is
//! `R_l = P_lᵀ`, stored explicitly so that both products run in parallel by rows.
//!
//! # Coarse operators
//! * [`CoarseOperator::Rediscretized`] (default): each coarse level's Jacobian is assembled by
//!   the same kernel at the injected iterate (coarse nodes are fine nodes), with the coarse
//!   level's own constraints. This keeps the LPS pressure stabilization at the coarse scale.
//! * [`CoarseOperator::Galerkin`]: `A_{l−1} = R_l A_l P_l`, plus the constrained diagonal. For
//!   the equal-order LPS systems this *drops the pressure stabilization* on every coarse level:
//!   a coarse Q1 function is bilinear on each fine patch (a fine patch is a coarse cell), so its
//!   fluctuation `p − i_{2h} p` vanishes and `R S P = 0` for the LPS term `S`. The coarse
//!   operators are then unstabilized Q1/Q1 saddle-point matrices. Kept for comparison.
//!
//! # Cycle
//! V- or W-cycle ([`Cycle`]) with `pre` forward and `post` backward sweeps of a [`Vanka`]
//! smoother, the coarsest level solved by the direct LU ([`DirectSolver`]). One cycle from a
//! zero initial guess is a fixed linear map: the preconditioner of GMRES.
//!
//! # Determinism
//! All products are parallel by rows, the smoother's parallel sweeps are equivalent to a fixed
//! sequential order, the Galerkin product sums each row in a fixed order: results do not depend
//! on the number of rayon threads.

use std::sync::Arc;
use std::time::Instant;

use rayon::prelude::*;
use rustc_hash::FxHashMap;

use crate::assembly::{Assembler, PatchKernel};
use crate::error::{Error, Result};
use crate::fe::{transfer, AffineConstraints, DofHandler, FeQ, N_NODES};
use crate::mesh::{CellId, CoarseMesh, QuadMesh};
use crate::solver::direct::{DirectSolver, LinearSolver};
use crate::solver::gmres::{axpy, par_matvec, LinearOperator, Preconditioner};
use crate::solver::sparse::{SparseMatrix, SparsityPattern};
use crate::solver::vanka::{self, Vanka, VankaBlocks, VankaMode, VankaSettings};

/// How the coarse-level matrices are obtained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum CoarseOperator {
    /// Assembled on each level at the injected iterate.
    Rediscretized,
    /// `Pᵀ A P` (drops the LPS pressure stabilization, see the module documentation).
    Galerkin,
}

/// The recursion of the cycle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum Cycle {
    /// One coarse-grid correction per level.
    V,
    /// Two coarse-grid corrections per level (except above the coarsest level).
    W,
}

/// Settings of [`Multigrid`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct MultigridSettings {
    /// Smoothing steps before the coarse-grid correction (forward order).
    pub pre: usize,
    /// Smoothing steps after the coarse-grid correction (backward order).
    pub post: usize,
    /// V or W.
    pub cycle: Cycle,
    /// The smoother.
    pub smoother: VankaSettings,
}

impl Default for MultigridSettings {
    fn default() -> Self {
        Self {
            pre: 1,
            post: 1,
            cycle: Cycle::V,
            smoother: VankaSettings::default(),
        }
    }
}

/// `Aᵀ` as a CSR matrix (rows of the transpose in order, entries of each in column order).
pub fn transpose(a: &SparseMatrix) -> SparseMatrix {
    let p = a.pattern();
    let (m, n) = (p.n_rows(), p.n_cols());
    let mut ptr = vec![0usize; n + 1];
    for &c in p.col_idx() {
        ptr[c + 1] += 1;
    }
    for i in 0..n {
        ptr[i + 1] += ptr[i];
    }
    let mut fill = ptr.clone();
    let mut idx = vec![0usize; p.n_nonzeros()];
    let mut val = vec![0.0; p.n_nonzeros()];
    for r in 0..m {
        for k in p.row_ptr()[r]..p.row_ptr()[r + 1] {
            let c = p.col_idx()[k];
            idx[fill[c]] = r;
            val[fill[c]] = a.values()[k];
            fill[c] += 1;
        }
    }
    let mut t = SparseMatrix::zeros(Arc::new(SparsityPattern::new(n, m, ptr, idx)));
    t.values_mut().copy_from_slice(&val);
    t
}

/// The prolongation from `coarse` to `fine` (a refinement of it) on system vectors: FE
/// interpolation of all fields, zero rows for constrained fine dofs, constrained coarse dofs
/// replaced by their masters (see the [module documentation](self)). `coarse_constraints` and
/// `fine_constraints` must be closed; their inhomogeneities are ignored.
///
/// # Panics
/// If `fine` is not a refinement of `coarse` or the dof handlers differ in element or fields.
pub fn prolongation(
    coarse: (&QuadMesh, &DofHandler, &AffineConstraints),
    fine: (&QuadMesh, &DofHandler, &AffineConstraints),
) -> SparseMatrix {
    let (cmesh, cdofs, ccons) = coarse;
    let (fmesh, fdofs, fcons) = fine;
    assert_eq!(cdofs.n_fields(), fdofs.n_fields());
    assert_eq!(cdofs.fe(), fdofs.fe());
    let nf = fdofs.n_fields();
    let fe = cdofs.fe();
    let index: FxHashMap<CellId, usize> = cmesh
        .cells()
        .iter()
        .enumerate()
        .map(|(i, c)| (*c, i))
        .collect();
    // Node weights: fine node → (coarse node, weight).
    let mut first_patch = vec![(usize::MAX, 0u8); fdofs.n_nodes()];
    for p in 0..fmesh.n_patches() {
        for (ln, &n) in fdofs.patch_nodes(p).iter().enumerate() {
            if first_patch[n].0 == usize::MAX {
                first_patch[n] = (p, ln as u8);
            }
        }
    }
    let node_weights: Vec<Vec<(usize, f64)>> = first_patch
        .par_iter()
        .map(|&(p, ln)| {
            let parent = fmesh.patch(p);
            let (a, b) = ((ln % 3) as u64, (ln / 3) as u64);
            let (nx, ny) = parent.sub_point(a, b, 1);
            let mut c = parent.child((a.min(1) + 2 * b.min(1)) as usize);
            let old = loop {
                if let Some(&i) = index.get(&c) {
                    break i;
                }
                assert!(
                    c.level > 0,
                    "the fine mesh is not a refinement of the coarse mesh"
                );
                c = c.parent();
            };
            let opar = cmesh.cells()[old].parent();
            let (x0, y0) = opar.sub_point(0, 0, 0);
            let (x1, _) = opar.sub_point(1, 0, 0);
            let size = (x1 - x0) as f64;
            let r = [
                (nx as f64 - x0 as f64) / size,
                (ny as f64 - y0 as f64) / size,
            ];
            let (v, _) = fe.shape(r);
            let on = cdofs.patch_nodes(old / 4);
            (0..N_NODES)
                .filter(|&k| v[k].abs() > 1e-14)
                .map(|k| (on[k], v[k]))
                .collect()
        })
        .collect();
    drop(first_patch);
    // Dof rows.
    let rows: Vec<Vec<(usize, f64)>> = (0..fdofs.n_dofs())
        .into_par_iter()
        .map(|i| {
            if fcons.is_constrained(i) {
                return Vec::new();
            }
            let (n, f) = (i / nf, i % nf);
            let mut row: Vec<(usize, f64)> = Vec::with_capacity(8);
            for &(k, w) in &node_weights[n] {
                let d = k * nf + f;
                match ccons.line(d) {
                    Some(l) => row.extend(l.entries.iter().map(|&(m, wm)| (m, w * wm))),
                    None => row.push((d, w)),
                }
            }
            row.sort_unstable_by_key(|e| e.0);
            let mut merged: Vec<(usize, f64)> = Vec::with_capacity(row.len());
            for (c, w) in row {
                match merged.last_mut() {
                    Some(last) if last.0 == c => last.1 += w,
                    _ => merged.push((c, w)),
                }
            }
            merged
        })
        .collect();
    let mut ptr = Vec::with_capacity(rows.len() + 1);
    ptr.push(0usize);
    for r in &rows {
        ptr.push(ptr.last().unwrap() + r.len());
    }
    let idx: Vec<usize> = rows.iter().flatten().map(|e| e.0).collect();
    let val: Vec<f64> = rows.iter().flatten().map(|e| e.1).collect();
    let mut p = SparseMatrix::zeros(Arc::new(SparsityPattern::new(
        fdofs.n_dofs(),
        cdofs.n_dofs(),
        ptr,
        idx,
    )));
    p.values_mut().copy_from_slice(&val);
    p
}

/// The Galerkin product `R A P` (`R = Pᵀ`), each row summed in a fixed order, with a diagonal
/// entry in every row; rows that come out empty (constrained coarse dofs) get the mean absolute
/// diagonal of the other rows, as the assembled systems do.
pub fn galerkin_product(a: &SparseMatrix, p: &SparseMatrix, r: &SparseMatrix) -> SparseMatrix {
    let nc = p.n_cols();
    let (ap, pp, rp) = (a.pattern(), p.pattern(), r.pattern());
    let rows: Vec<(Vec<usize>, Vec<f64>)> = (0..nc)
        .into_par_iter()
        .map_init(
            || (vec![0.0; nc], vec![usize::MAX; nc], Vec::<usize>::new()),
            |(acc, mark, cols), row| {
                cols.clear();
                let mut touch = |j: usize, v: f64, acc: &mut Vec<f64>, cols: &mut Vec<usize>| {
                    if mark[j] != row {
                        mark[j] = row;
                        acc[j] = 0.0;
                        cols.push(j);
                    }
                    acc[j] += v;
                };
                touch(row, 0.0, acc, cols);
                for kr in rp.row_ptr()[row]..rp.row_ptr()[row + 1] {
                    let (i, rv) = (rp.col_idx()[kr], r.values()[kr]);
                    for ka in ap.row_ptr()[i]..ap.row_ptr()[i + 1] {
                        let (k, av) = (ap.col_idx()[ka], a.values()[ka]);
                        let ra = rv * av;
                        for kp in pp.row_ptr()[k]..pp.row_ptr()[k + 1] {
                            touch(pp.col_idx()[kp], ra * p.values()[kp], acc, cols);
                        }
                    }
                }
                cols.sort_unstable();
                let vals = cols.iter().map(|&j| acc[j]).collect();
                (cols.clone(), vals)
            },
        )
        .collect();
    let empty: Vec<bool> = rows
        .iter()
        .map(|(_, v)| v.iter().all(|&x| x == 0.0))
        .collect();
    let (sum, count) = rows.iter().enumerate().filter(|(i, _)| !empty[*i]).fold(
        (0.0, 0usize),
        |(s, c), (i, (cols, vals))| {
            let k = cols.binary_search(&i).unwrap();
            (s + vals[k].abs(), c + 1)
        },
    );
    let scale = if count > 0 && sum > 0.0 {
        sum / count as f64
    } else {
        1.0
    };
    let mut ptr = Vec::with_capacity(nc + 1);
    ptr.push(0usize);
    for (cols, _) in &rows {
        ptr.push(ptr.last().unwrap() + cols.len());
    }
    let idx: Vec<usize> = rows.iter().flat_map(|(c, _)| c.iter().copied()).collect();
    let mut val: Vec<f64> = rows.iter().flat_map(|(_, v)| v.iter().copied()).collect();
    for (i, (cols, _)) in rows.iter().enumerate() {
        if empty[i] {
            let k = cols.binary_search(&i).unwrap();
            val[ptr[i] + k] = scale;
        }
    }
    let mut c = SparseMatrix::zeros(Arc::new(SparsityPattern::new(nc, nc, ptr, idx)));
    c.values_mut().copy_from_slice(&val);
    c
}

/// Meshes, dofs, constraints and transfer operators of a hierarchy of uniformly refined meshes
/// of one coarse mesh.
pub struct MeshHierarchy {
    /// Meshes, coarsest first.
    pub meshes: Vec<QuadMesh>,
    /// Dof handlers.
    pub dofs: Vec<DofHandler>,
    /// Constraints with their real data (hanging nodes, Dirichlet values).
    pub constraints: Vec<AffineConstraints>,
    /// The same, homogeneous (the systems of Newton updates).
    pub homogeneous: Vec<AffineConstraints>,
    /// Sparsity patterns.
    pub patterns: Vec<Arc<SparsityPattern>>,
    /// `prolongations[l − 1]`: level `l − 1` → `l`.
    pub prolongations: Vec<Arc<SparseMatrix>>,
    /// Their transposes.
    pub restrictions: Vec<Arc<SparseMatrix>>,
}

impl MeshHierarchy {
    /// The coarse mesh refined `coarsest, coarsest + 1, …, finest` times (`coarsest ≥ 1`),
    /// dofs of `n_fields` fields of element `fe`, constraints from `constraints` (closed).
    ///
    /// # Errors
    /// Invalid levels.
    pub fn uniform(
        coarse: Arc<CoarseMesh>,
        coarsest: u8,
        finest: u8,
        fe: FeQ,
        n_fields: usize,
        constraints: impl Fn(&DofHandler) -> AffineConstraints,
    ) -> Result<Self> {
        if coarsest == 0 || coarsest > finest {
            return Err(Error::InvalidParameter {
                name: "multigrid levels".into(),
                reason: format!("need 1 <= coarsest <= finest, got {coarsest}..={finest}"),
            });
        }
        let mut h = Self {
            meshes: Vec::new(),
            dofs: Vec::new(),
            constraints: Vec::new(),
            homogeneous: Vec::new(),
            patterns: Vec::new(),
            prolongations: Vec::new(),
            restrictions: Vec::new(),
        };
        for l in coarsest..=finest {
            let mesh = QuadMesh::new(coarse.clone(), l)?;
            let dofs = DofHandler::new(&mesh, fe, n_fields);
            let cons = constraints(&dofs);
            h.homogeneous.push(cons.homogenized());
            h.constraints.push(cons);
            h.patterns.push(Arc::new(dofs.sparsity_pattern()));
            h.meshes.push(mesh);
            h.dofs.push(dofs);
            let k = h.meshes.len() - 1;
            if k > 0 {
                let p = prolongation(
                    (&h.meshes[k - 1], &h.dofs[k - 1], &h.homogeneous[k - 1]),
                    (&h.meshes[k], &h.dofs[k], &h.homogeneous[k]),
                );
                h.restrictions.push(Arc::new(transpose(&p)));
                h.prolongations.push(Arc::new(p));
            }
        }
        Ok(h)
    }

    /// The hierarchy whose finest level is `mesh`, which must be a uniform refinement of its
    /// coarse mesh (every active cell on one level `L`): levels `min(coarsest, L) ..= L`.
    /// The finest level's mesh and dofs are rebuilt from the coarse mesh; its cells are checked
    /// to be those of `mesh` in the same order (hence the same dof numbering).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] (`solver`) if `mesh` is not uniformly refined or its level
    /// is 0, or its cells are in another order: no hierarchy of nested uniform meshes exists for it (adaptive and locally refined
    /// meshes need a hierarchy of their own, which is not implemented).
    pub fn for_uniform_mesh(
        mesh: &QuadMesh,
        coarsest: u8,
        fe: FeQ,
        n_fields: usize,
        constraints: impl Fn(&DofHandler) -> AffineConstraints,
    ) -> Result<Self> {
        let (lo, hi) = mesh.level_range();
        if lo != hi || hi == 0 {
            return Err(Error::InvalidParameter {
                name: "solver".into(),
                reason: format!(
                    "GMRES + multigrid needs a uniformly refined mesh (at least once), but the \
                     active cells are on levels {lo}..={hi}; there is no multigrid hierarchy for \
                     locally refined meshes, use the direct solver"
                ),
            });
        }
        let h = Self::uniform(
            mesh.coarse().clone(),
            coarsest.clamp(1, hi),
            hi,
            fe,
            n_fields,
            constraints,
        )?;
        if h.meshes[h.finest()].cells() != mesh.cells() {
            return Err(Error::InvalidParameter {
                name: "solver".into(),
                reason: "the mesh is uniform but its cells are not in the order of a fresh \
                         uniform refinement, so the multigrid hierarchy's dof numbering would \
                         differ; use the direct solver"
                    .into(),
            });
        }
        Ok(h)
    }

    /// Number of levels.
    pub fn n_levels(&self) -> usize {
        self.meshes.len()
    }

    /// The finest level's index.
    pub fn finest(&self) -> usize {
        self.meshes.len() - 1
    }

    /// The iterate `x_fine` (a finest-level FE function, constraints distributed) injected into
    /// every level (coarsest first; the last entry is `x_fine` itself).
    pub fn inject(&self, x_fine: &[f64]) -> Vec<Vec<f64>> {
        let mut states = vec![x_fine.to_vec()];
        for l in (0..self.finest()).rev() {
            let x = transfer::interpolate(
                &self.meshes[l + 1],
                &self.dofs[l + 1],
                states.last().unwrap(),
                &self.meshes[l],
                &self.dofs[l],
            );
            states.push(x);
        }
        states.reverse();
        states
    }

    /// The operators of all levels for the finest-level Jacobian `a_fine` (assembled by
    /// `kernel` at `x_fine` with the homogeneous constraints): the coarse levels rediscretized
    /// by `kernel` at the injected iterate.
    pub fn rediscretize<K: PatchKernel>(
        &self,
        kernel: &K,
        x_fine: &[f64],
        a_fine: Arc<SparseMatrix>,
    ) -> Vec<Arc<SparseMatrix>> {
        self.rediscretize_with(|_| kernel, x_fine, a_fine)
    }

    /// As [`Self::rediscretize`], with the kernel of coarse level `l` given by `kernel_of(l)`
    /// (for kernels that carry per-mesh data, e.g. a frozen domain affiliation per patch).
    pub fn rediscretize_with<'k, K: PatchKernel + 'k>(
        &self,
        kernel_of: impl Fn(usize) -> &'k K,
        x_fine: &[f64],
        a_fine: Arc<SparseMatrix>,
    ) -> Vec<Arc<SparseMatrix>> {
        let states = self.inject(x_fine);
        let mut ops: Vec<Arc<SparseMatrix>> = (0..self.finest())
            .map(|l| {
                let assembler = Assembler::with_pattern(&self.dofs[l], self.patterns[l].clone());
                let mut a = assembler.new_matrix();
                let mut b = vec![0.0; self.dofs[l].n_dofs()];
                assembler.assemble_system(
                    kernel_of(l),
                    &self.homogeneous[l],
                    Some(&states[l]),
                    &mut a,
                    &mut b,
                    false,
                );
                Arc::new(a)
            })
            .collect();
        ops.push(a_fine);
        ops
    }

    /// The operators of all levels by Galerkin products from the finest-level matrix.
    pub fn galerkin(&self, a_fine: Arc<SparseMatrix>) -> Vec<Arc<SparseMatrix>> {
        let mut ops = vec![a_fine];
        for l in (1..=self.finest()).rev() {
            let c = galerkin_product(
                ops.last().unwrap(),
                &self.prolongations[l - 1],
                &self.restrictions[l - 1],
            );
            ops.push(Arc::new(c));
        }
        ops.reverse();
        ops
    }

    /// The level operators for `kind`.
    pub fn operators<K: PatchKernel>(
        &self,
        kind: CoarseOperator,
        kernel: &K,
        x_fine: &[f64],
        a_fine: Arc<SparseMatrix>,
    ) -> Vec<Arc<SparseMatrix>> {
        match kind {
            CoarseOperator::Rediscretized => self.rediscretize(kernel, x_fine, a_fine),
            CoarseOperator::Galerkin => self.galerkin(a_fine),
        }
    }
}

/// One level of [`Multigrid`] above the coarsest.
struct Level {
    a: Arc<SparseMatrix>,
    p: Arc<SparseMatrix>,
    r: Arc<SparseMatrix>,
    smoother: Vanka,
}

/// Setup times of [`Multigrid::new`], seconds.
#[derive(Clone, Copy, Debug, Default, serde::Serialize)]
pub struct MultigridSetupTimes {
    /// Vanka blocks, inverses and colourings of all levels.
    pub smoother: f64,
    /// The coarsest level's LU.
    pub coarse_lu: f64,
}

/// The multigrid preconditioner: operators, transfers, smoothers and the coarse LU.
pub struct Multigrid {
    coarse_a: Arc<SparseMatrix>,
    coarse: DirectSolver,
    levels: Vec<Level>,
    settings: MultigridSettings,
    times: MultigridSetupTimes,
    scratch: std::sync::Mutex<Vec<Scratch>>,
}

impl Multigrid {
    /// Sets up the multigrid for the hierarchy `h` with level operators `ops` (coarsest first,
    /// e.g. [`MeshHierarchy::operators`]).
    ///
    /// # Errors
    /// [`Error::LinearSolver`] if a smoother block or the coarsest matrix is singular.
    pub fn new(
        h: &MeshHierarchy,
        ops: Vec<Arc<SparseMatrix>>,
        settings: MultigridSettings,
    ) -> Result<Self> {
        assert_eq!(ops.len(), h.n_levels());
        let mut times = MultigridSetupTimes::default();
        let t = Instant::now();
        let mut levels = Vec::with_capacity(h.finest());
        for l in 1..h.n_levels() {
            let blocks = vanka::blocks(&h.dofs[l], settings.smoother.blocks);
            let smoother = Vanka::new(&ops[l], &blocks, h.dofs[l].n_fields(), settings.smoother)?;
            levels.push(Level {
                a: ops[l].clone(),
                p: h.prolongations[l - 1].clone(),
                r: h.restrictions[l - 1].clone(),
                smoother,
            });
        }
        times.smoother = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let mut coarse = DirectSolver::new();
        coarse.factorize(&ops[0])?;
        times.coarse_lu = t.elapsed().as_secs_f64();
        let scratch =
            std::sync::Mutex::new((0..levels.len()).map(|_| Scratch::default()).collect());
        Ok(Self {
            coarse_a: ops[0].clone(),
            coarse,
            levels,
            settings,
            times,
            scratch,
        })
    }

    /// The finest-level matrix as an operator for GMRES, its products over the smoother's
    /// node-blocked column structure (the same values as the CSR product up to rounding, and
    /// as deterministic).
    pub fn fine_operator(&self) -> FineOperator<'_> {
        FineOperator(self)
    }

    /// Setup times.
    pub fn setup_times(&self) -> MultigridSetupTimes {
        self.times
    }

    /// Number of levels.
    pub fn n_levels(&self) -> usize {
        self.levels.len() + 1
    }

    /// Bytes of the smoothers' block inverses.
    pub fn smoother_bytes(&self) -> usize {
        self.levels.iter().map(|l| l.smoother.memory_bytes()).sum()
    }

    /// Unknowns per level, coarsest first.
    pub fn level_sizes(&self) -> Vec<usize> {
        std::iter::once(self.coarse_a.n_rows())
            .chain(self.levels.iter().map(|l| l.a.n_rows()))
            .collect()
    }

    /// Stored entries of the level matrices, coarsest first.
    pub fn level_nonzeros(&self) -> Vec<usize> {
        std::iter::once(self.coarse_a.pattern().n_nonzeros())
            .chain(self.levels.iter().map(|l| l.a.pattern().n_nonzeros()))
            .collect()
    }

    /// One cycle on level `l` (index into `levels` plus one) from a zero initial guess.
    fn cycle(&self, l: usize, b: &[f64], x: &mut [f64]) -> Result<()> {
        if l == 0 {
            x.copy_from_slice(b);
            return self.coarse.solve_in_place(x);
        }
        let lv = &self.levels[l - 1];
        let a = &*lv.a;
        let (n, nc) = (a.n_rows(), lv.p.n_cols());
        // Reused buffers (fresh large allocations cost page faults on every cycle).
        let mut s = std::mem::take(&mut self.scratch.lock().expect("scratch")[l - 1]);
        s.r.resize(n, 0.0);
        s.rc.resize(nc, 0.0);
        s.ec.resize(nc, 0.0);
        x.iter_mut().for_each(|v| *v = 0.0);
        for _ in 0..self.settings.pre {
            lv.smoother.smooth(a, b, x);
        }
        lv.smoother.residual(a, x, Some(b), &mut s.r);
        par_matvec(&lv.r, &s.r, &mut s.rc);
        let result = self.cycle(l - 1, &s.rc, &mut s.ec).and_then(|_| {
            if self.settings.cycle == Cycle::W && l > 1 {
                // Second coarse correction on the updated coarse residual.
                let coarser = &self.levels[l - 2];
                s.rc2.resize(nc, 0.0);
                s.e2.resize(nc, 0.0);
                coarser
                    .smoother
                    .residual(&coarser.a, &s.ec, Some(&s.rc), &mut s.rc2);
                self.cycle(l - 1, &s.rc2, &mut s.e2)?;
                axpy(1.0, &s.e2, &mut s.ec);
            }
            Ok(())
        });
        if result.is_ok() {
            // r ← P e_c, x += r.
            par_matvec(&lv.p, &s.ec, &mut s.r);
            axpy(1.0, &s.r, x);
            for _ in 0..self.settings.post {
                lv.smoother.smooth_backward(a, b, x);
            }
        }
        self.scratch.lock().expect("scratch")[l - 1] = s;
        result
    }
}

/// Work vectors of one level of the cycle.
#[derive(Default)]
struct Scratch {
    r: Vec<f64>,
    rc: Vec<f64>,
    ec: Vec<f64>,
    rc2: Vec<f64>,
    e2: Vec<f64>,
}

/// See [`Multigrid::fine_operator`].
pub struct FineOperator<'a>(&'a Multigrid);

impl LinearOperator for FineOperator<'_> {
    fn n(&self) -> usize {
        self.0
            .levels
            .last()
            .map_or(self.0.coarse_a.n_rows(), |l| l.a.n_rows())
    }
    fn apply(&self, x: &[f64], y: &mut [f64]) {
        match self.0.levels.last() {
            Some(l) => l.smoother.residual(&l.a, x, None, y),
            None => par_matvec(&self.0.coarse_a, x, y),
        }
    }
}

impl Preconditioner for Multigrid {
    fn apply(&self, r: &[f64], z: &mut [f64]) -> Result<()> {
        self.cycle(self.levels.len(), r, z)
    }

    fn name(&self) -> String {
        let s = &self.settings;
        format!(
            "multigrid {:?}({},{}), {} levels, Vanka {} {} ω={}",
            s.cycle,
            s.pre,
            s.post,
            self.n_levels(),
            match s.smoother.blocks {
                VankaBlocks::Cell => "cell",
                VankaBlocks::Patch => "patch",
            },
            match s.smoother.mode {
                VankaMode::Additive => "additive",
                VankaMode::Multiplicative => "multiplicative",
            },
            s.smoother.omega
        )
    }
}
