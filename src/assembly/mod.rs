//! The parallel assembly driver.
//!
//! A [`PatchKernel`] computes the local matrix and vector of one patch (nine nodes times the
//! number of fields); the [`Assembler`] runs it on every patch in parallel and scatters the
//! results through the [`AffineConstraints`] into a CSR matrix with a fixed pattern.
//!
//! # Determinism
//! Patches are coloured so that two patches of one colour share no effective dof (hanging nodes
//! replaced by their masters). Colours are processed one after the other, the patches of a
//! colour in parallel; every matrix entry therefore receives its contributions in the same order
//! (colour order, one patch per colour) whatever the number of threads, and results are
//! bitwise identical with 1 or N threads.

pub mod norms;

use crate::fe::{AffineConstraints, DofHandler, N_NODES};
use crate::solver::sparse::{SparseMatrix, SparsityPattern};
use rayon::prelude::*;
use std::sync::Arc;

/// Local matrix and vector of one patch. Local dof `field * 9 + node`; the matrix is row-major
/// with rows for test functions and columns for trial functions.
#[derive(Clone, Debug)]
pub struct LocalSystem {
    /// Number of local dofs (`9 * n_fields`).
    pub n: usize,
    /// Row-major `n × n` matrix.
    pub matrix: Vec<f64>,
    /// Vector of length `n`.
    pub vector: Vec<f64>,
    /// Whether the caller wants the matrix (kernels may skip computing it otherwise).
    pub want_matrix: bool,
}

impl LocalSystem {
    /// A zero system for `n_fields` fields.
    pub fn new(n_fields: usize) -> Self {
        let n = N_NODES * n_fields;
        Self {
            n,
            matrix: vec![0.0; n * n],
            vector: vec![0.0; n],
            want_matrix: true,
        }
    }

    fn clear(&mut self) {
        if self.want_matrix {
            self.matrix.iter_mut().for_each(|v| *v = 0.0);
        }
        self.vector.iter_mut().for_each(|v| *v = 0.0);
    }

    /// Adds `v` to entry `(i, j)`.
    #[inline]
    pub fn add(&mut self, i: usize, j: usize, v: f64) {
        self.matrix[i * self.n + j] += v;
    }
}

/// What a kernel sees of the patch it works on.
pub struct PatchContext<'a> {
    /// Patch index.
    pub patch: usize,
    /// Physical positions of the nine nodes.
    pub nodes: &'a [[f64; 2]; N_NODES],
    /// Local coefficients of the current solution (`field * 9 + node`), if one was given.
    pub solution: Option<&'a [f64]>,
    /// Boundary ids of the patch's four faces ([`crate::mesh::INTERIOR`] if interior).
    pub face_ids: [u8; 4],
}

/// Computes the local system of one patch.
pub trait PatchKernel: Sync {
    /// Per-thread scratch (FE values, buffers), created once per thread and reused.
    type Scratch: Send;
    /// A fresh scratch.
    fn scratch(&self) -> Self::Scratch;
    /// Fills `out` (zeroed on entry) for the patch in `ctx`.
    fn local_system(&self, ctx: &PatchContext, scratch: &mut Self::Scratch, out: &mut LocalSystem);
}

/// Raw pointer that may be shared between threads; soundness comes from the colouring.
#[derive(Clone, Copy)]
struct SharedMut(*mut f64);
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

/// Assembles global systems on one dof handler.
pub struct Assembler<'a> {
    dofs: &'a DofHandler,
    pattern: Arc<SparsityPattern>,
    colors: Vec<Vec<usize>>,
}

struct ThreadState<S> {
    scratch: S,
    local: LocalSystem,
    solution: Vec<f64>,
    dofs: Vec<usize>,
}

impl<'a> Assembler<'a> {
    /// Builds the sparsity pattern and the colouring for `dofs`.
    pub fn new(dofs: &'a DofHandler) -> Self {
        Self::with_pattern(dofs, Arc::new(dofs.sparsity_pattern()))
    }

    /// Builds the colouring for `dofs` on a given `pattern`, which must be
    /// [`DofHandler::sparsity_pattern`] (or contain it).
    pub fn with_pattern(dofs: &'a DofHandler, pattern: Arc<SparsityPattern>) -> Self {
        assert_eq!(
            pattern.n_rows(),
            dofs.n_dofs(),
            "pattern of another dof handler"
        );
        let colors = color_patches(dofs);
        Self {
            dofs,
            pattern,
            colors,
        }
    }

    /// The sparsity pattern shared by all matrices of this assembler.
    pub fn pattern(&self) -> &Arc<SparsityPattern> {
        &self.pattern
    }

    /// A zero matrix on the pattern.
    pub fn new_matrix(&self) -> SparseMatrix {
        SparseMatrix::zeros(self.pattern.clone())
    }

    /// Number of colours.
    pub fn n_colors(&self) -> usize {
        self.colors.len()
    }

    /// The dof handler.
    pub fn dofs(&self) -> &DofHandler {
        self.dofs
    }

    /// Assembles matrix and vector. With `use_inhomogeneities` the constraint data are moved to
    /// the right-hand side (linear problems); without, constraints act as homogeneous (Newton
    /// updates, where `vector` is the residual of an iterate that satisfies the constraints).
    /// Constrained rows get a diagonal equal to the mean free diagonal and a zero right-hand side.
    pub fn assemble_system<K: PatchKernel>(
        &self,
        kernel: &K,
        constraints: &AffineConstraints,
        solution: Option<&[f64]>,
        matrix: &mut SparseMatrix,
        vector: &mut [f64],
        use_inhomogeneities: bool,
    ) {
        assert!(
            Arc::ptr_eq(matrix.pattern(), &self.pattern),
            "matrix has a foreign pattern"
        );
        matrix.set_zero();
        vector.iter_mut().for_each(|v| *v = 0.0);
        self.run(
            kernel,
            constraints,
            solution,
            Some(matrix),
            vector,
            use_inhomogeneities,
        );
        // Constrained diagonal.
        let mut sum = 0.0;
        let mut count = 0usize;
        for d in 0..self.dofs.n_dofs() {
            if !constraints.is_constrained(d) {
                sum += matrix.get(d, d).abs();
                count += 1;
            }
        }
        let scale = if count > 0 && sum > 0.0 {
            sum / count as f64
        } else {
            1.0
        };
        for l in constraints.lines() {
            matrix.add(l.dof, l.dof, scale);
            vector[l.dof] = 0.0;
        }
    }

    /// Assembles only the vector (for residuals), constraints acting as in
    /// [`Self::assemble_system`].
    pub fn assemble_vector<K: PatchKernel>(
        &self,
        kernel: &K,
        constraints: &AffineConstraints,
        solution: Option<&[f64]>,
        vector: &mut [f64],
        use_inhomogeneities: bool,
    ) {
        vector.iter_mut().for_each(|v| *v = 0.0);
        self.run(
            kernel,
            constraints,
            solution,
            None,
            vector,
            use_inhomogeneities,
        );
        for l in constraints.lines() {
            vector[l.dof] = 0.0;
        }
    }

    /// Runs `kernel` on every patch and collects `f(patch, local system)` per patch, in patch
    /// order (for estimators and functionals that need per-patch values).
    pub fn map_patches<K: PatchKernel, T: Send>(
        &self,
        kernel: &K,
        solution: Option<&[f64]>,
        want_matrix: bool,
        f: impl Fn(usize, &LocalSystem) -> T + Sync,
    ) -> Vec<T> {
        let nf = self.dofs.n_fields();
        (0..self.dofs.n_patches())
            .into_par_iter()
            .map_init(
                || self.thread_state(kernel, want_matrix),
                |st, p| {
                    self.local(kernel, st, p, solution, nf);
                    f(p, &st.local)
                },
            )
            .collect()
    }

    fn thread_state<K: PatchKernel>(
        &self,
        kernel: &K,
        want_matrix: bool,
    ) -> ThreadState<K::Scratch> {
        let nf = self.dofs.n_fields();
        let mut local = LocalSystem::new(nf);
        local.want_matrix = want_matrix;
        ThreadState {
            scratch: kernel.scratch(),
            local,
            solution: vec![0.0; N_NODES * nf],
            dofs: vec![0; N_NODES * nf],
        }
    }

    fn local<K: PatchKernel>(
        &self,
        kernel: &K,
        st: &mut ThreadState<K::Scratch>,
        p: usize,
        solution: Option<&[f64]>,
        nf: usize,
    ) {
        let nodes = self.dofs.patch_nodes(p);
        for f in 0..nf {
            for (ln, &n) in nodes.iter().enumerate() {
                st.dofs[f * N_NODES + ln] = n * nf + f;
            }
        }
        if let Some(x) = solution {
            for (i, &d) in st.dofs.iter().enumerate() {
                st.solution[i] = x[d];
            }
        }
        let points = self.dofs.patch_points(p);
        st.local.clear();
        let ctx = PatchContext {
            patch: p,
            nodes: &points,
            solution: solution.map(|_| &st.solution[..]),
            face_ids: self.dofs.patch_face_ids(p),
        };
        kernel.local_system(&ctx, &mut st.scratch, &mut st.local);
    }

    fn run<K: PatchKernel>(
        &self,
        kernel: &K,
        constraints: &AffineConstraints,
        solution: Option<&[f64]>,
        matrix: Option<&mut SparseMatrix>,
        vector: &mut [f64],
        use_inhomogeneities: bool,
    ) {
        debug_assert!(constraints.is_closed());
        let nf = self.dofs.n_fields();
        let want_matrix = matrix.is_some();
        let (mat_ptr, pattern) = match matrix {
            Some(m) => (
                SharedMut(m.values_mut().as_mut_ptr()),
                Some(self.pattern.clone()),
            ),
            None => (SharedMut(std::ptr::null_mut()), None),
        };
        let vec_ptr = SharedMut(vector.as_mut_ptr());
        for color in &self.colors {
            color.par_iter().for_each_init(
                || self.thread_state(kernel, want_matrix),
                |st, &p| {
                    self.local(kernel, st, p, solution, nf);
                    // SAFETY: patches of one colour share no effective dof, so no two threads
                    // write to the same row of the matrix or entry of the vector.
                    unsafe {
                        scatter(
                            &st.local,
                            &st.dofs,
                            constraints,
                            pattern.as_deref(),
                            mat_ptr,
                            vec_ptr,
                            use_inhomogeneities,
                        );
                    }
                },
            );
        }
    }
}

/// Scatters a local system through the constraints.
///
/// # Safety
/// The caller guarantees exclusive access to the rows touched (the effective dofs of `dofs`).
unsafe fn scatter(
    local: &LocalSystem,
    dofs: &[usize],
    constraints: &AffineConstraints,
    pattern: Option<&SparsityPattern>,
    mat: SharedMut,
    vec: SharedMut,
    use_inhomogeneities: bool,
) {
    let n = local.n;
    let any_constrained = dofs.iter().any(|&d| constraints.is_constrained(d));
    if !any_constrained {
        for i in 0..n {
            *vec.0.add(dofs[i]) += local.vector[i];
        }
        if let Some(pat) = pattern {
            for i in 0..n {
                let row = dofs[i];
                let start = pat.row_ptr()[row];
                let cols = pat.row(row);
                for j in 0..n {
                    let k = start + cols.binary_search(&dofs[j]).expect("entry not in pattern");
                    *mat.0.add(k) += local.matrix[i * n + j];
                }
            }
        }
        return;
    }
    // General path: expand every local dof into (free dof, weight) pairs.
    let expand = |i: usize| -> (&[(usize, f64)], f64, bool) {
        match constraints.line(dofs[i]) {
            Some(l) => (&l.entries[..], l.inhomogeneity, true),
            None => (&[], 0.0, false),
        }
    };
    for i in 0..n {
        let (ei, _, ci) = expand(i);
        let mut fi = local.vector[i];
        if use_inhomogeneities && local.want_matrix {
            for j in 0..n {
                let (_, bj, cj) = expand(j);
                if cj && bj != 0.0 {
                    fi -= local.matrix[i * n + j] * bj;
                }
            }
        }
        if ci {
            for &(r, w) in ei {
                *vec.0.add(r) += w * fi;
            }
        } else {
            *vec.0.add(dofs[i]) += fi;
        }
        let Some(pat) = pattern else { continue };
        let rows: &[(usize, f64)] = if ci { ei } else { &[] };
        let add_row = |r: usize, wr: f64| {
            let start = pat.row_ptr()[r];
            let cols = pat.row(r);
            for j in 0..n {
                let kij = local.matrix[i * n + j];
                if kij == 0.0 {
                    continue;
                }
                let (ej, _, cj) = expand(j);
                if cj {
                    for &(c, wc) in ej {
                        let k = start + cols.binary_search(&c).expect("entry not in pattern");
                        *mat.0.add(k) += wr * wc * kij;
                    }
                } else {
                    let k = start + cols.binary_search(&dofs[j]).expect("entry not in pattern");
                    *mat.0.add(k) += wr * kij;
                }
            }
        };
        if ci {
            for &(r, w) in rows {
                add_row(r, w);
            }
        } else {
            add_row(dofs[i], 1.0);
        }
    }
}

/// Greedy colouring of the patches: no two patches of one colour share an effective node.
/// Each patch takes the smallest colour not used by an earlier patch sharing an effective node.
fn color_patches(dofs: &DofHandler) -> Vec<Vec<usize>> {
    // Masks of colours used at each node; narrow masks first (less memory to touch), the
    // same colouring with wide ones if more colours are needed.
    greedy_colors::<u32>(dofs)
        .unwrap_or_else(|| greedy_colors::<u128>(dofs).expect("more than 128 colours needed"))
}

/// Bit masks for [`greedy_colors`].
trait ColorMask: Copy + Default + std::ops::BitOr<Output = Self> + std::ops::BitOrAssign {
    const BITS: u32;
    fn lowest_free(self) -> u32;
    fn bit(c: u32) -> Self;
}

impl ColorMask for u32 {
    const BITS: u32 = 32;
    fn lowest_free(self) -> u32 {
        (!self).trailing_zeros()
    }
    fn bit(c: u32) -> Self {
        1 << c
    }
}

impl ColorMask for u128 {
    const BITS: u32 = 128;
    fn lowest_free(self) -> u32 {
        (!self).trailing_zeros()
    }
    fn bit(c: u32) -> Self {
        1 << c
    }
}

/// The greedy colouring with at most `M::BITS` colours, or `None` if more are needed.
fn greedy_colors<M: ColorMask>(dofs: &DofHandler) -> Option<Vec<Vec<usize>>> {
    let hanging = !dofs.hanging_nodes().is_empty();
    let lookup = if hanging {
        dofs.master_lookup()
    } else {
        Vec::new()
    };
    let mut mask = vec![M::default(); dofs.n_nodes()];
    let mut colors: Vec<Vec<usize>> = Vec::new();
    let mut buf = Vec::with_capacity(32);
    for p in 0..dofs.n_patches() {
        let nodes = dofs.patch_nodes(p);
        let eff: &[usize] = if hanging && nodes.iter().any(|&n| dofs.is_hanging(n)) {
            dofs.effective_nodes_with(p, &lookup, &mut buf);
            &buf
        } else {
            nodes
        };
        let used = eff.iter().fold(M::default(), |m, &n| m | mask[n]);
        let c = used.lowest_free();
        if c >= M::BITS {
            return None;
        }
        for &n in eff {
            mask[n] |= M::bit(c);
        }
        let c = c as usize;
        if c == colors.len() {
            colors.push(Vec::new());
        }
        colors[c].push(p);
    }
    Some(colors)
}
