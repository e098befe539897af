//! Vanka-type block smoothers for coupled saddle-point systems (Vanka, J. Comput. Phys. 65
//! (1986); the cell- and patch-oriented variants for finite elements: Turek, *Efficient Solvers
//! for Incompressible Flow Problems*, Springer 1999, §3.1; John & Tobiska, Int. J. Numer.
//! Meth. Fluids 33 (2000)).
//!
//! A *block* is a set of dofs — all fields (velocity and pressure) of the nodes of one cell or
//! of one patch. For every block `B` the dense local matrix `A_BB` is extracted from the global
//! matrix and inverted once (setup). One smoothing step is then either
//!
//! * **additive** (damped block Jacobi): `x ← x + ω Σ_B R_Bᵀ A_BB⁻¹ R_B (b − A x)`, or
//! * **multiplicative** (block Gauss–Seidel): for the blocks in a fixed order,
//!   `x ← x + ω R_Bᵀ A_BB⁻¹ R_B (b − A x)` with the residual of the current `x`.
//!
//! The multiplicative sweep goes colour by colour; two blocks of one colour have no matrix
//! entry coupling their dofs, so their updates commute and are made in parallel: the result
//! is that of the sequential sweep in colour order, independent of the thread count. The
//! backward sweep ([`Vanka::smooth_backward`]) reverses the colour order (symmetric
//! Gauss–Seidel when combined with the forward sweep).
//!
//! The inverses are stored in single precision, column-major (applied as a sum of columns).
//! When the matrix is node-blocked (every field of a node has the same columns, all fields of
//! each neighbour node), the block residuals and [`Vanka::residual`] run over a 32-bit list of
//! neighbour nodes, one index and one contiguous field vector of `x` per neighbour.
//!
//! On the DFG Navier–Stokes systems the multiplicative patch variant is the one that pays
//! (`docs/PERFORMANCE.md`, "Multigrid-preconditioned GMRES"): the additive one does not converge
//! as a multigrid smoother there, the cell blocks converge like the patch blocks at a higher
//! cost per sweep.

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::fe::element::CHILD_NODES;
use crate::fe::DofHandler;
use crate::solver::gmres::par_residual;
use crate::solver::sparse::SparseMatrix;

/// Which dof groups form the blocks.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub enum VankaBlocks {
    /// All fields of the 4 nodes of each cell (12 dofs for 3 fields).
    Cell,
    /// All fields of the 9 nodes of each patch (27 dofs for 3 fields).
    Patch,
}

/// Additive or multiplicative application.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub enum VankaMode {
    /// Damped block Jacobi.
    Additive,
    /// Block Gauss–Seidel in colour order.
    Multiplicative,
}

/// Settings of [`Vanka`].
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct VankaSettings {
    /// Block choice.
    pub blocks: VankaBlocks,
    /// Application.
    pub mode: VankaMode,
    /// Damping ω.
    pub omega: f64,
}

impl Default for VankaSettings {
    fn default() -> Self {
        Self {
            blocks: VankaBlocks::Patch,
            mode: VankaMode::Multiplicative,
            omega: 1.0,
        }
    }
}

/// The dof blocks of `dofs` (each sorted): all fields of the nodes of each patch or cell.
pub fn blocks(dofs: &DofHandler, kind: VankaBlocks) -> Vec<Vec<usize>> {
    let nf = dofs.n_fields();
    let of_nodes = |nodes: &mut dyn Iterator<Item = usize>| {
        let mut v: Vec<usize> = nodes
            .flat_map(|n| (0..nf).map(move |f| n * nf + f))
            .collect();
        v.sort_unstable();
        v.dedup();
        v
    };
    (0..dofs.n_patches())
        .into_par_iter()
        .flat_map_iter(|p| {
            let nodes = dofs.patch_nodes(p);
            let out: Vec<Vec<usize>> = match kind {
                VankaBlocks::Patch => vec![of_nodes(&mut nodes.iter().copied())],
                VankaBlocks::Cell => CHILD_NODES
                    .iter()
                    .map(|cn| of_nodes(&mut cn.iter().map(|&l| nodes[l])))
                    .collect(),
            };
            out
        })
        .collect()
}

/// Raw pointer shared between threads; soundness from the colouring (disjoint writes, no
/// reads of another block's dofs within a colour).
#[derive(Clone, Copy)]
struct SharedMut(*mut f64);
unsafe impl Send for SharedMut {}
unsafe impl Sync for SharedMut {}

/// A Vanka smoother for one matrix: blocks, their dense inverses and a colouring.
#[derive(Debug)]
pub struct Vanka {
    settings: VankaSettings,
    n: usize,
    block_ptr: Vec<usize>,
    block_dofs: Vec<usize>,
    /// Offsets of each block's inverse (column-major) in `inv`.
    inv_ptr: Vec<usize>,
    /// Single precision: the smoother needs no more, and the sweeps are bound by memory traffic.
    inv: Vec<f32>,
    /// Blocks of each colour (multiplicative mode).
    colors: Vec<Vec<usize>>,
    /// Rows are processed in groups of this many (the fields of a node, 1 if not applicable).
    grouped: usize,
    /// Node-blocked column structure ([`node_structure`]) if `grouped > 1`.
    node_ptr: Vec<usize>,
    node_cols: Vec<u32>,
    /// For each dof the blocks containing it and the position there (additive mode).
    dof_ptr: Vec<usize>,
    dof_slots: Vec<usize>,
}

/// Inverts the row-major `n × n` matrix `m` in place (Gauss–Jordan with partial pivoting,
/// `n³` multiply-adds; the row interchanges are undone as column interchanges of the inverse
/// at the end) and stores the inverse column-major in `m`. Returns `false` if a pivot is zero
/// or tiny relative to the largest entry.
fn invert_dense(m: &mut [f64], n: usize) -> bool {
    let scale = m.iter().fold(0.0f64, |s, v| s.max(v.abs()));
    if scale == 0.0 || !scale.is_finite() {
        return false;
    }
    let mut piv = vec![0usize; n];
    let mut rowk = vec![0.0; n];
    for k in 0..n {
        let (mut p, mut best) = (k, m[k * n + k].abs());
        for i in k + 1..n {
            let v = m[i * n + k].abs();
            if v > best {
                p = i;
                best = v;
            }
        }
        if best <= 1e-14 * scale {
            return false;
        }
        if p != k {
            for j in 0..n {
                m.swap(k * n + j, p * n + j);
            }
        }
        piv[k] = p;
        let d = 1.0 / m[k * n + k];
        m[k * n + k] = 1.0;
        for j in 0..n {
            m[k * n + j] *= d;
            rowk[j] = m[k * n + j];
        }
        for i in 0..n {
            if i == k {
                continue;
            }
            let f = m[i * n + k];
            if f == 0.0 {
                continue;
            }
            m[i * n + k] = 0.0;
            m[i * n..(i + 1) * n]
                .iter_mut()
                .zip(&rowk)
                .for_each(|(x, r)| *x -= f * r);
        }
    }
    for k in (0..n).rev() {
        let p = piv[k];
        if p != k {
            for i in 0..n {
                m.swap(i * n + k, i * n + p);
            }
        }
    }
    // Stored column-major, so that applying it is a sum of columns (vectorizable).
    for i in 0..n {
        for j in i + 1..n {
            m.swap(i * n + j, j * n + i);
        }
    }
    true
}

impl Vanka {
    /// Sets up the smoother for `a` with the given dof blocks (each sorted, together covering
    /// every dof). `nodal` is the number of consecutive dofs per node (the fields), used to
    /// colour the blocks on the node graph (the pattern must be structurally symmetric).
    ///
    /// # Errors
    /// [`Error::LinearSolver`] naming the smoother if a block is singular.
    pub fn new(
        a: &SparseMatrix,
        blocks: &[Vec<usize>],
        nodal: usize,
        settings: VankaSettings,
    ) -> Result<Self> {
        let n = a.n_rows();
        let mut block_ptr = Vec::with_capacity(blocks.len() + 1);
        block_ptr.push(0);
        let mut inv_ptr = Vec::with_capacity(blocks.len() + 1);
        inv_ptr.push(0);
        for b in blocks {
            block_ptr.push(block_ptr.last().unwrap() + b.len());
            inv_ptr.push(inv_ptr.last().unwrap() + b.len() * b.len());
        }
        let block_dofs: Vec<usize> = blocks.iter().flatten().copied().collect();
        let mut inv = vec![0.0f32; *inv_ptr.last().unwrap()];
        let structure =
            if matches!(nodal, 2 | 3 | 5) && blocks_grouped(&block_ptr, &block_dofs, nodal) {
                node_structure(a, nodal)
            } else {
                None
            };
        // Dense local matrices and their inverses, blocks in parallel (disjoint ranges).
        let p = a.pattern();
        let (rp, ci, vals) = (p.row_ptr(), p.col_idx(), a.values());
        let mut pieces: Vec<(usize, &mut [f32])> = Vec::with_capacity(blocks.len());
        {
            let mut rest = &mut inv[..];
            for (k, b) in blocks.iter().enumerate() {
                let (head, tail) = std::mem::take(&mut rest).split_at_mut(b.len() * b.len());
                pieces.push((k, head));
                rest = tail;
            }
        }
        let bad: Option<usize> = pieces
            .into_par_iter()
            .map_init(Vec::new, |buf: &mut Vec<f64>, (k, out)| {
                let b = &blocks[k];
                let nb = b.len();
                buf.clear();
                buf.resize(nb * nb, 0.0);
                let m = &mut buf[..];
                match &structure {
                    Some((nptr, ncol)) => {
                        // Node-blocked: one search per neighbour node, F × F values copied.
                        let f = nodal;
                        for (gi, g) in b.chunks_exact(f).enumerate() {
                            let node = g[0] / f;
                            for (j, &mn) in ncol[nptr[node]..nptr[node + 1]].iter().enumerate() {
                                let Some(gj) =
                                    b.chunks_exact(f).position(|h| h[0] == mn as usize * f)
                                else {
                                    continue;
                                };
                                for fi in 0..f {
                                    let src = rp[g[0] + fi] + j * f;
                                    let dst = (gi * f + fi) * nb + gj * f;
                                    m[dst..dst + f].copy_from_slice(&vals[src..src + f]);
                                }
                            }
                        }
                    }
                    None => {
                        for (li, &i) in b.iter().enumerate() {
                            for j in rp[i]..rp[i + 1] {
                                if let Ok(lj) = b.binary_search(&ci[j]) {
                                    m[li * nb + lj] = vals[j];
                                }
                            }
                        }
                    }
                }
                let ok = invert_dense(m, nb);
                out.iter_mut()
                    .zip(m.iter())
                    .for_each(|(o, v)| *o = *v as f32);
                (!ok).then_some(k)
            })
            .flatten()
            .min();
        if let Some(k) = bad {
            return Err(Error::LinearSolver {
                solver: "Vanka smoother".into(),
                reason: format!("local block {k} (dofs {:?}) is singular", blocks[k]),
            });
        }
        // Dof → (block slot) incidence.
        let mut count = vec![0usize; n + 1];
        for &d in &block_dofs {
            count[d + 1] += 1;
        }
        for i in 0..n {
            count[i + 1] += count[i];
        }
        let dof_ptr = count.clone();
        let mut dof_slots = vec![0usize; block_dofs.len()];
        let mut fill = count;
        for (s, &d) in block_dofs.iter().enumerate() {
            dof_slots[fill[d]] = s;
            fill[d] += 1;
        }
        if let Some(d) = (0..n).find(|&d| dof_ptr[d] == dof_ptr[d + 1]) {
            return Err(Error::LinearSolver {
                solver: "Vanka smoother".into(),
                reason: format!("dof {d} is in no block"),
            });
        }
        let colors = match settings.mode {
            VankaMode::Multiplicative => color_blocks(a, &block_ptr, &block_dofs, nodal),
            VankaMode::Additive => Vec::new(),
        };
        let grouped = if structure.is_some() { nodal } else { 1 };
        let (node_ptr, node_cols) = structure.unwrap_or_default();
        Ok(Self {
            settings,
            grouped,
            node_ptr,
            node_cols,
            n,
            block_ptr,
            block_dofs,
            inv_ptr,
            inv,
            colors,
            dof_ptr,
            dof_slots,
        })
    }

    /// Number of blocks.
    pub fn n_blocks(&self) -> usize {
        self.block_ptr.len() - 1
    }

    /// Number of colours (multiplicative mode; 0 otherwise).
    pub fn n_colors(&self) -> usize {
        self.colors.len()
    }

    /// Bytes held by the block inverses and index arrays.
    pub fn memory_bytes(&self) -> usize {
        4 * self.inv.len()
            + 8 * (self.block_dofs.len()
                + self.block_ptr.len()
                + self.inv_ptr.len()
                + self.dof_ptr.len()
                + self.dof_slots.len()
                + self.node_ptr.len())
            + 4 * self.node_cols.len()
    }

    /// `r = b − A x` (`b = None`: `r = A x`), in parallel by rows, over the node-blocked column
    /// structure when it is available (each row summed in a fixed order).
    pub fn residual(&self, a: &SparseMatrix, x: &[f64], b: Option<&[f64]>, r: &mut [f64]) {
        match self.grouped {
            3 => self.grouped_residual::<3>(a, x, b, r),
            2 => self.grouped_residual::<2>(a, x, b, r),
            5 => self.grouped_residual::<5>(a, x, b, r),
            _ => match b {
                Some(b) => par_residual(a, x, b, r),
                None => crate::solver::gmres::par_matvec(a, x, r),
            },
        }
    }

    fn grouped_residual<const F: usize>(
        &self,
        a: &SparseMatrix,
        x: &[f64],
        b: Option<&[f64]>,
        r: &mut [f64],
    ) {
        const NODES: usize = 512;
        assert_eq!(x.len(), self.n);
        assert_eq!(r.len(), self.n);
        let (rp, vals) = (a.pattern().row_ptr(), a.values());
        r.par_chunks_mut(F * NODES).enumerate().for_each(|(c, rs)| {
            for (k, rn) in rs.chunks_exact_mut(F).enumerate() {
                let node = c * NODES + k;
                let cols = &self.node_cols[self.node_ptr[node]..self.node_ptr[node + 1]];
                let rows: [&[f64]; F] = std::array::from_fn(|f| {
                    let s = rp[node * F + f];
                    &vals[s..s + cols.len() * F]
                });
                let mut acc = [[0.0; F]; F];
                for (j, &m) in cols.iter().enumerate() {
                    let xm = &x[m as usize * F..m as usize * F + F];
                    for f in 0..F {
                        for q in 0..F {
                            // SAFETY: `j · F + q < cols.len() · F`, the length of the row slice.
                            acc[f][q] += unsafe { *rows[f].get_unchecked(j * F + q) } * xm[q];
                        }
                    }
                }
                for f in 0..F {
                    let ax: f64 = acc[f].iter().sum();
                    rn[f] = match b {
                        Some(b) => b[node * F + f] - ax,
                        None => ax,
                    };
                }
            }
        });
    }

    /// One smoothing step on `A x = b` (forward colour order if multiplicative).
    pub fn smooth(&self, a: &SparseMatrix, b: &[f64], x: &mut [f64]) {
        match self.settings.mode {
            VankaMode::Additive => self.additive(a, b, x),
            VankaMode::Multiplicative => {
                for c in 0..self.colors.len() {
                    self.color_step(a, b, x, c);
                }
            }
        }
    }

    /// One smoothing step in backward colour order (as [`Self::smooth`] if additive).
    pub fn smooth_backward(&self, a: &SparseMatrix, b: &[f64], x: &mut [f64]) {
        match self.settings.mode {
            VankaMode::Additive => self.additive(a, b, x),
            VankaMode::Multiplicative => {
                for c in (0..self.colors.len()).rev() {
                    self.color_step(a, b, x, c);
                }
            }
        }
    }

    fn additive(&self, a: &SparseMatrix, b: &[f64], x: &mut [f64]) {
        assert_eq!(x.len(), self.n);
        let mut r = vec![0.0; self.n];
        par_residual(a, x, b, &mut r);
        // Block corrections, one slot per block dof.
        let nb = self.n_blocks();
        let mut corr = vec![0.0; self.block_dofs.len()];
        let mut pieces: Vec<(usize, &mut [f64])> = Vec::with_capacity(nb);
        {
            let mut rest = &mut corr[..];
            for k in 0..nb {
                let len = self.block_ptr[k + 1] - self.block_ptr[k];
                let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
                pieces.push((k, head));
                rest = tail;
            }
        }
        pieces.into_par_iter().for_each(|(k, out)| {
            let dofs = &self.block_dofs[self.block_ptr[k]..self.block_ptr[k + 1]];
            let m = &self.inv[self.inv_ptr[k]..self.inv_ptr[k + 1]];
            let len = dofs.len();
            out.iter_mut().for_each(|o| *o = 0.0);
            for (j, &d) in dofs.iter().enumerate() {
                let (col, rj) = (&m[j * len..(j + 1) * len], r[d]);
                out.iter_mut()
                    .zip(col)
                    .for_each(|(o, &w)| *o += f64::from(w) * rj);
            }
        });
        // Gather per dof in the fixed block order.
        let omega = self.settings.omega;
        x.par_iter_mut().enumerate().for_each(|(d, xd)| {
            let s: f64 = self.dof_slots[self.dof_ptr[d]..self.dof_ptr[d + 1]]
                .iter()
                .map(|&s| corr[s])
                .sum();
            *xd += omega * s;
        });
    }

    fn color_step(&self, a: &SparseMatrix, b: &[f64], x: &mut [f64], c: usize) {
        assert_eq!(x.len(), self.n);
        let p = a.pattern();
        let (rp, ci, vals) = (p.row_ptr(), p.col_idx(), a.values());
        let omega = self.settings.omega;
        let xp = SharedMut(x.as_mut_ptr());
        self.colors[c].par_iter().for_each_init(
            || (Vec::new(), Vec::new()),
            |(r, dx): &mut (Vec<f64>, Vec<f64>), &k| {
                let xp = xp;
                let dofs = &self.block_dofs[self.block_ptr[k]..self.block_ptr[k + 1]];
                let m = &self.inv[self.inv_ptr[k]..self.inv_ptr[k + 1]];
                let len = dofs.len();
                r.clear();
                // SAFETY: blocks of one colour are not coupled by `a`: this block reads only
                // entries of `x` that no other block of the colour writes, and writes only
                // its own dofs, which no other block of the colour reads or writes.
                let (np, nc) = (&self.node_ptr[..], &self.node_cols[..]);
                match self.grouped {
                    3 => block_residual::<3>(dofs, rp, np, nc, vals, b, xp, r),
                    2 => block_residual::<2>(dofs, rp, np, nc, vals, b, xp, r),
                    5 => block_residual::<5>(dofs, rp, np, nc, vals, b, xp, r),
                    _ => {
                        for &i in dofs {
                            let mut s = b[i];
                            for j in rp[i]..rp[i + 1] {
                                s -= vals[j] * unsafe { *xp.0.add(ci[j]) };
                            }
                            r.push(s);
                        }
                    }
                }
                dx.clear();
                dx.resize(len, 0.0);
                for (j, &rj) in r.iter().enumerate() {
                    let col = &m[j * len..(j + 1) * len];
                    dx.iter_mut()
                        .zip(col)
                        .for_each(|(d, &w)| *d += f64::from(w) * rj);
                }
                for (&d, &v) in dofs.iter().zip(dx.iter()) {
                    unsafe { *xp.0.add(d) += omega * v };
                }
            },
        );
    }
}

/// `r = (b − A x)_B` for the rows of block `dofs`, in groups of the `F` fields of a node,
/// whose rows share one node-blocked column structure: `ncol[nptr[n]..nptr[n + 1]]` are the
/// neighbour nodes `m` and the row of field `f` holds the entries of `(m, 0..F)` consecutively.
/// One index load and one contiguous `F`-vector of `x` per neighbour node.
#[allow(clippy::too_many_arguments)]
#[inline]
fn block_residual<const F: usize>(
    dofs: &[usize],
    rp: &[usize],
    nptr: &[usize],
    ncol: &[u32],
    vals: &[f64],
    b: &[f64],
    xp: SharedMut,
    r: &mut Vec<f64>,
) {
    for g in dofs.chunks_exact(F) {
        let i0 = g[0];
        let node = i0 / F;
        let mut s = [0.0; F];
        let mut off = [0usize; F];
        for f in 0..F {
            s[f] = b[i0 + f];
            off[f] = rp[i0 + f];
        }
        // F × F independent partial sums (no dependency chain through one accumulator).
        let mut acc = [[0.0; F]; F];
        let cols = &ncol[nptr[node]..nptr[node + 1]];
        // The F rows of the node, each `cols.len() · F` entries ([`node_structure`] checked it).
        let rows: [&[f64]; F] = std::array::from_fn(|f| &vals[off[f]..off[f] + cols.len() * F]);
        for (j, &m) in cols.iter().enumerate() {
            // SAFETY: see `Vanka::color_step` for `x`; `j · F + q < cols.len() · F`, the length
            // of every row slice.
            let xm: [f64; F] = unsafe { *(xp.0.add(m as usize * F) as *const [f64; F]) };
            for f in 0..F {
                for q in 0..F {
                    acc[f][q] += unsafe { *rows[f].get_unchecked(j * F + q) } * xm[q];
                }
            }
        }
        for f in 0..F {
            s[f] -= acc[f].iter().sum::<f64>();
        }
        r.extend_from_slice(&s);
    }
}

/// Node-blocked structure of `a` for `nf` fields: for every node the list of neighbour nodes,
/// if every row of the node's fields is `[(m, 0), …, (m, nf − 1) for m in the list]`.
fn node_structure(a: &SparseMatrix, nf: usize) -> Option<(Vec<usize>, Vec<u32>)> {
    if nf <= 1
        || a.n_rows() % nf != 0
        || a.n_cols() != a.n_rows()
        || a.n_rows() / nf > u32::MAX as usize
    {
        return None;
    }
    let p = a.pattern();
    let n_nodes = a.n_rows() / nf;
    let ok = (0..n_nodes).into_par_iter().all(|n| {
        let r0 = p.row(n * nf);
        r0.len() % nf == 0
            && r0
                .chunks_exact(nf)
                .all(|c| c[0] % nf == 0 && c.iter().enumerate().all(|(g, &x)| x == c[0] + g))
            && (1..nf).all(|f| p.row(n * nf + f) == r0)
    });
    if !ok {
        return None;
    }
    let mut nptr = Vec::with_capacity(n_nodes + 1);
    nptr.push(0usize);
    for n in 0..n_nodes {
        nptr.push(nptr[n] + p.row(n * nf).len() / nf);
    }
    let ncol: Vec<u32> = (0..n_nodes)
        .flat_map(|n| {
            p.row(n * nf)
                .iter()
                .step_by(nf)
                .map(move |&c| (c / nf) as u32)
        })
        .collect();
    Some((nptr, ncol))
}

/// Whether every block consists of whole groups of `nf` consecutive dofs starting at a
/// multiple of `nf`.
fn blocks_grouped(block_ptr: &[usize], block_dofs: &[usize], nf: usize) -> bool {
    block_ptr.windows(2).all(|w| {
        let d = &block_dofs[w[0]..w[1]];
        d.len() % nf == 0
            && d.chunks_exact(nf)
                .all(|g| g[0] % nf == 0 && g.iter().enumerate().all(|(f, &x)| x == g[0] + f))
    })
}

/// Greedy colouring of the blocks such that no matrix entry couples two blocks of one colour
/// (on the node graph: dof `d` belongs to node `d / nodal`).
fn color_blocks(
    a: &SparseMatrix,
    block_ptr: &[usize],
    block_dofs: &[usize],
    nodal: usize,
) -> Vec<Vec<usize>> {
    let n_nodes = a.n_rows().div_ceil(nodal);
    let nb = block_ptr.len() - 1;
    let nodes_of = |k: usize| {
        let mut v: Vec<usize> = block_dofs[block_ptr[k]..block_ptr[k + 1]]
            .iter()
            .map(|d| d / nodal)
            .collect();
        v.dedup();
        v
    };
    // Node → blocks.
    let mut cnt = vec![0usize; n_nodes + 1];
    let block_nodes: Vec<Vec<usize>> = (0..nb).into_par_iter().map(nodes_of).collect();
    for ns in &block_nodes {
        for &n in ns {
            cnt[n + 1] += 1;
        }
    }
    for i in 0..n_nodes {
        cnt[i + 1] += cnt[i];
    }
    let mut fill = cnt.clone();
    let mut node_blocks = vec![0usize; *cnt.last().unwrap()];
    for (k, ns) in block_nodes.iter().enumerate() {
        for &n in ns {
            node_blocks[fill[n]] = k;
            fill[n] += 1;
        }
    }
    // Nodes coupled to each block (columns of its rows), in parallel.
    let p = a.pattern();
    let touched: Vec<Vec<usize>> = block_nodes
        .par_iter()
        .map(|ns| {
            let mut t: Vec<usize> = Vec::new();
            for &n in ns {
                let row = (n * nodal).min(a.n_rows() - 1);
                t.extend(p.row(row).iter().map(|c| c / nodal));
            }
            t.sort_unstable();
            t.dedup();
            t
        })
        .collect();
    let mut color = vec![u32::MAX; nb];
    let mut stamp: Vec<usize> = Vec::new();
    let mut colors: Vec<Vec<usize>> = Vec::new();
    for k in 0..nb {
        for &m in &touched[k] {
            for &q in &node_blocks[cnt[m]..cnt[m + 1]] {
                let c = color[q];
                if c != u32::MAX {
                    if stamp.len() <= c as usize {
                        stamp.resize(c as usize + 1, usize::MAX);
                    }
                    stamp[c as usize] = k;
                }
            }
        }
        let c = (0..)
            .find(|&c| stamp.get(c).is_none_or(|&s| s != k))
            .unwrap();
        color[k] = c as u32;
        if colors.len() <= c {
            colors.resize_with(c + 1, Vec::new);
        }
        colors[c].push(k);
    }
    colors
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dense_inverse() {
        let mut m = vec![0.0, 2.0, 1.0, 1.0, 1.0, 0.0, 3.0, 0.0, 1.0];
        let a = m.clone();
        assert!(invert_dense(&mut m, 3));
        for i in 0..3 {
            for j in 0..3 {
                let s: f64 = (0..3).map(|k| a[i * 3 + k] * m[j * 3 + k]).sum();
                assert!((s - if i == j { 1.0 } else { 0.0 }).abs() < 1e-14);
            }
        }
        let mut s = vec![1.0, 2.0, 2.0, 4.0];
        assert!(!invert_dense(&mut s, 2));
    }
}
