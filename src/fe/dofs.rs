//! Degrees of freedom: global node numbering on the patch elements, hanging nodes, boundary
//! nodes and the sparsity pattern.
//!
//! # Conventions
//! A system has `n_fields` scalar fields (Poisson 1; Navier–Stokes `v_x, v_y, p`; Fully
//! Eulerian FSI `v_x, v_y, p, u_x, u_y`), all discretized with the same element. Global dof
//! `node * n_fields + field` (node-wise blocking); local dof `field * 9 + local_node`.
//! Nodes are numbered in order of first appearance in the Morton-ordered patches, which gives
//! the matrix a small bandwidth.

use super::element::{FeQ, CHILD_NODES, FACE_NODES, N_NODES};
use crate::mesh::forest::{morton_code, point_key_in, SHIFT, SIDE};
use crate::mesh::{CellId, CoarseMesh, PointKey, QuadMesh, INTERIOR};
use crate::solver::sparse::SparsityPattern;
use rustc_hash::FxHashMap;
use std::sync::{Arc, OnceLock};

/// A node whose value is fixed by its neighbours along a coarser edge.
#[derive(Clone, Debug, PartialEq)]
pub struct HangingNode {
    /// The constrained node.
    pub node: usize,
    /// Master nodes and weights (2 for Q1, 3 for Q2; weights sum to 1).
    pub masters: Vec<(usize, f64)>,
}

/// Node numbering and per-patch node lists for one mesh and element.
#[derive(Clone, Debug)]
pub struct DofHandler {
    fe: FeQ,
    n_fields: usize,
    patch_nodes: Vec<[usize; N_NODES]>,
    node_points: Vec<[f64; 2]>,
    /// The parent cell of each patch (for [`Self::node_at`]).
    patch_parents: Vec<CellId>,
    coarse: Arc<CoarseMesh>,
    /// Point key to node, built on the first call of [`Self::node_at`].
    node_index: OnceLock<FxHashMap<PointKey, usize>>,
    hanging: Vec<HangingNode>,
    is_hanging: Vec<bool>,
    boundary_nodes: Vec<(usize, u8)>,
    patch_face_ids: Vec<[u8; 4]>,
}

impl DofHandler {
    /// Numbers the nodes of `mesh` for `n_fields` fields of element `fe`.
    ///
    /// Nodes are numbered in order of first appearance in the patches (patch order, then local
    /// node order). The first appearance is found without a global point hash: a node of a
    /// patch inside a root is also a node of an earlier patch only if one of the active cells
    /// around it that comes before the patch in Morton order (found by
    /// [`QuadMesh::find_cell`]) has it as a vertex; only the nodes on root edges, which are
    /// shared between roots, go through a hash of their point keys.
    pub fn new(mesh: &QuadMesh, fe: FeQ, n_fields: usize) -> Self {
        use rayon::prelude::*;
        assert!(n_fields >= 1);
        let n_patches = mesh.n_patches();
        let cells = mesh.cells();
        let offsets = mesh.root_offsets();
        let parents = mesh.patch_parents();
        // Pass 1 (parallel): for every patch node, the patch and local node of its first
        // appearance, encoded as `9 * patch + local`; `ROOT_EDGE` for nodes on a root edge.
        let (mut patch_nodes, same_level): (Vec<[usize; N_NODES]>, Vec<u8>) = (0..n_patches)
            .into_par_iter()
            .map(|p| first_appearances(mesh, &offsets, &parents, p))
            .unzip();
        // Pass 2 (serial, only the patches touching a root edge): first appearances of the
        // nodes on root edges, through their point keys.
        let mut edge_index: FxHashMap<PointKey, usize> = FxHashMap::default();
        for (p, nodes) in patch_nodes.iter_mut().enumerate() {
            let parent = &parents[p];
            let last = (1u32 << parent.level) - 1;
            if parent.ix != 0 && parent.iy != 0 && parent.ix != last && parent.iy != last {
                continue;
            }
            for (ln, e) in nodes.iter_mut().enumerate() {
                if *e == ROOT_EDGE {
                    let (x, y) = parent.sub_point((ln % 3) as u64, (ln / 3) as u64, 1);
                    *e = *edge_index
                        .entry(mesh.point_key(parent.root, x, y))
                        .or_insert(N_NODES * p + ln);
                }
            }
        }
        // Pass 3: the nodes each patch numbers first (bit masks), their offsets.
        let owned: Vec<u16> = patch_nodes
            .par_iter()
            .enumerate()
            .map(|(p, nodes)| {
                (0..N_NODES).fold(0u16, |m, ln| {
                    m | (((nodes[ln] == N_NODES * p + ln) as u16) << ln)
                })
            })
            .collect();
        let mut first = Vec::with_capacity(n_patches + 1);
        first.push(0usize);
        for &m in &owned {
            first.push(first.last().unwrap() + m.count_ones() as usize);
        }
        let n_nodes = first[n_patches];
        // Pass 4 (parallel): global numbers.
        let number = |e: usize| {
            let (q, lq) = (e / N_NODES, e % N_NODES);
            first[q] + (owned[q] & ((1u16 << lq) - 1)).count_ones() as usize
        };
        patch_nodes
            .par_iter_mut()
            .for_each(|nodes| nodes.iter_mut().for_each(|e| *e = number(*e)));
        for e in edge_index.values_mut() {
            *e = number(*e);
        }
        // Pass 5 (parallel over blocks of patches, each writing its own range of nodes):
        // positions of the nodes.
        let mut node_points = vec![[0.0; 2]; n_nodes];
        {
            const BLOCK: usize = 1024;
            let mut jobs = Vec::with_capacity(n_patches.div_ceil(BLOCK));
            let mut rest = &mut node_points[..];
            for start in (0..n_patches).step_by(BLOCK) {
                let end = (start + BLOCK).min(n_patches);
                let (head, tail) =
                    std::mem::take(&mut rest).split_at_mut(first[end] - first[start]);
                jobs.push((start..end, head));
                rest = tail;
            }
            jobs.into_par_iter().for_each(|(range, pts)| {
                let mut k = 0;
                for p in range {
                    let parent = &parents[p];
                    for ln in 0..N_NODES {
                        if owned[p] & (1 << ln) != 0 {
                            let (x, y) = parent.sub_point((ln % 3) as u64, (ln / 3) as u64, 1);
                            pts[k] = mesh.point_coords(parent.root, x, y);
                            k += 1;
                        }
                    }
                }
            });
        }
        drop(owned);
        drop(first);
        // The node at the midpoint of face `f` of cell `c` (index `ci`), if any.
        let face_midpoint_node = |ci: usize, f: usize| -> Option<usize> {
            let c = &cells[ci];
            let (a, b) = match f {
                0 => (0, 1),
                1 => (2, 1),
                2 => (1, 0),
                _ => (1, 2),
            };
            let (x, y) = c.sub_point(a, b, 1);
            if on_root_edge(x, y) {
                return edge_index.get(&mesh.point_key(c.root, x, y)).copied();
            }
            // The cell across the face next to the midpoint.
            let (sx, sy) = match f {
                0 => (x - 1, y),
                2 => (x, y - 1),
                _ => (x, y),
            };
            let k = mesh.find_cell(&offsets, c.root, sx, sy, ci);
            local_node(mesh, k, x, y).map(|(q, lq)| patch_nodes[q][lq])
        };
        // Boundary faces and hanging nodes (midpoints of cell edges on the patch boundary that
        // are nodes), per block of patches in parallel; merged in patch order so the result
        // does not depend on the thread count.
        let patch_face_ids: Vec<[u8; 4]> = (0..n_patches)
            .into_par_iter()
            .map(|p| [0, 1, 2, 3].map(|f| mesh.face_boundary_id(&parents[p], f)))
            .collect();
        const BLOCK: usize = 4096;
        type BlockInfo = (Vec<(usize, u8)>, Vec<HangingNode>);
        let parts: Vec<BlockInfo> = (0..n_patches.div_ceil(BLOCK))
            .into_par_iter()
            .map(|b| {
                let mut bnd = Vec::new();
                let mut hang = Vec::new();
                for p in b * BLOCK..((b + 1) * BLOCK).min(n_patches) {
                    let ids = patch_face_ids[p];
                    for f in 0..4 {
                        if ids[f] != INTERIOR {
                            bnd.extend(
                                FACE_NODES[f].iter().map(|&ln| (patch_nodes[p][ln], ids[f])),
                            );
                        }
                    }
                    // A face with a neighbour patch of the same level has no hanging node.
                    if same_level[p] == 0b1111 {
                        continue;
                    }
                    for k in 0..4 {
                        let (kx, ky) = (k & 1, k >> 1);
                        // Faces of child k on the patch boundary.
                        let faces = [if kx == 0 { 0 } else { 1 }, if ky == 0 { 2 } else { 3 }];
                        for f in faces {
                            if ids[f] != INTERIOR || same_level[p] & (1 << f) != 0 {
                                continue;
                            }
                            let Some(h) = face_midpoint_node(4 * p + k, f) else {
                                continue;
                            };
                            // Position along the patch face: first or second half.
                            let first_half = if f < 2 { ky == 0 } else { kx == 0 };
                            let w = fe.hanging_weights(first_half);
                            let masters: Vec<(usize, f64)> = match fe {
                                FeQ::Q1 => {
                                    let cn = CHILD_NODES[k];
                                    let fv = crate::mesh::coarse::FACE_VERTICES[f];
                                    vec![
                                        (patch_nodes[p][cn[fv[0]]], w[0]),
                                        (patch_nodes[p][cn[fv[1]]], w[1]),
                                    ]
                                }
                                FeQ::Q2 => FACE_NODES[f]
                                    .iter()
                                    .zip(w)
                                    .map(|(&ln, &w)| (patch_nodes[p][ln], w))
                                    .collect(),
                            };
                            hang.push(HangingNode { node: h, masters });
                        }
                    }
                }
                (bnd, hang)
            })
            .collect();
        let mut hanging = Vec::new();
        let mut is_hanging = vec![false; n_nodes];
        let mut boundary_nodes = Vec::new();
        for (bnd, hang) in parts {
            boundary_nodes.extend(bnd);
            for h in hang {
                if !is_hanging[h.node] {
                    is_hanging[h.node] = true;
                    hanging.push(h);
                }
            }
        }
        // Place each hanging node on the coarse side's edge (the straight Q1 cell edge, or the
        // Q2 patch edge's parabola), so the mesh is geometrically conforming: the fine cells then
        // tile exactly what the coarse cell leaves, also inside curved roots.
        for h in &hanging {
            let mut x = [0.0; 2];
            for &(m, w) in &h.masters {
                x[0] += w * node_points[m][0];
                x[1] += w * node_points[m][1];
            }
            node_points[h.node] = x;
        }
        boundary_nodes.sort_unstable();
        boundary_nodes.dedup();
        Self {
            fe,
            n_fields,
            patch_nodes,
            node_points,
            patch_parents: parents,
            coarse: mesh.coarse().clone(),
            node_index: OnceLock::new(),
            hanging,
            is_hanging,
            boundary_nodes,
            patch_face_ids,
        }
    }

    /// The element.
    pub fn fe(&self) -> FeQ {
        self.fe
    }

    /// Number of scalar fields.
    pub fn n_fields(&self) -> usize {
        self.n_fields
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.node_points.len()
    }

    /// Number of degrees of freedom (`n_nodes * n_fields`).
    pub fn n_dofs(&self) -> usize {
        self.node_points.len() * self.n_fields
    }

    /// Number of patches (elements).
    pub fn n_patches(&self) -> usize {
        self.patch_nodes.len()
    }

    /// Global dof of `(node, field)`.
    #[inline]
    pub fn dof(&self, node: usize, field: usize) -> usize {
        node * self.n_fields + field
    }

    /// The nine global nodes of patch `p`.
    #[inline]
    pub fn patch_nodes(&self, p: usize) -> &[usize; N_NODES] {
        &self.patch_nodes[p]
    }

    /// Boundary ids of the four faces of patch `p` ([`INTERIOR`] for interior faces).
    #[inline]
    pub fn patch_face_ids(&self, p: usize) -> [u8; 4] {
        self.patch_face_ids[p]
    }

    /// Physical positions of the nine nodes of patch `p`.
    pub fn patch_points(&self, p: usize) -> [[f64; 2]; N_NODES] {
        self.patch_nodes[p].map(|n| self.node_points[n])
    }

    /// Position of node `n`.
    pub fn node_point(&self, n: usize) -> [f64; 2] {
        self.node_points[n]
    }

    /// All node positions.
    pub fn node_points(&self) -> &[[f64; 2]] {
        &self.node_points
    }

    /// The node at a mesh point, if any.
    pub fn node_at(&self, key: PointKey) -> Option<usize> {
        self.node_index
            .get_or_init(|| {
                let mut map =
                    FxHashMap::with_capacity_and_hasher(self.n_nodes(), Default::default());
                for (parent, nodes) in self.patch_parents.iter().zip(&self.patch_nodes) {
                    for (ln, &n) in nodes.iter().enumerate() {
                        let (x, y) = parent.sub_point((ln % 3) as u64, (ln / 3) as u64, 1);
                        map.entry(point_key_in(&self.coarse, parent.root, x, y))
                            .or_insert(n);
                    }
                }
                map
            })
            .get(&key)
            .copied()
    }

    /// Hanging nodes with their masters.
    pub fn hanging_nodes(&self) -> &[HangingNode] {
        &self.hanging
    }

    /// Whether node `n` is hanging.
    pub fn is_hanging(&self, n: usize) -> bool {
        self.is_hanging[n]
    }

    /// Nodes on the domain boundary with their boundary ids (a corner node appears once per id).
    pub fn boundary_nodes(&self) -> &[(usize, u8)] {
        &self.boundary_nodes
    }

    /// The sparsity pattern of the system matrix: every field of every effective node of a
    /// patch couples with every field of every other.
    ///
    /// Built node by node (the row of a node is the union of the effective node lists of the
    /// patches around it, plus the node itself) in blocks of nodes in parallel, then expanded
    /// to the fields into the column array, each block writing its own range.
    pub fn sparsity_pattern(&self) -> SparsityPattern {
        use rayon::prelude::*;
        let n_nodes = self.n_nodes();
        assert!(
            n_nodes < u32::MAX as usize,
            "too many nodes for the pattern builder"
        );
        let nf = self.n_fields;
        let eff = EffectiveLists::new(self);
        let (inc_ptr, inc) = incidence(n_nodes, self.n_patches(), &eff);
        let patches_of = |n: usize| &inc[inc_ptr[n] as usize..inc_ptr[n + 1] as usize];
        // Rows are built in waves of blocks of nodes: the blocks of a wave in parallel, each
        // into a reused buffer; then the wave's row pointers are known and the blocks copy
        // their rows, expanded to the fields, into their ranges of the column array. The
        // column array is written once, without zero-filling it first; its capacity is an
        // upper bound of the number of entries (untouched capacity costs no memory).
        const BLOCK: usize = 2048;
        const WAVE: usize = 32;
        // Each patch adds its list to the row of each of its nodes.
        let bound: usize = n_nodes
            + (0..self.n_patches())
                .into_par_iter()
                .map(|p| eff.get(p).len().pow(2))
                .sum::<usize>();
        let mut col_idx: Vec<usize> = Vec::with_capacity(bound * nf * nf);
        let mut row_ptr = Vec::with_capacity(n_nodes * nf + 1);
        row_ptr.push(0usize);
        let n_blocks = n_nodes.div_ceil(BLOCK);
        let mut buffers: Vec<(Vec<u32>, Vec<u32>)> = Vec::new();
        for wave in (0..n_blocks).step_by(WAVE) {
            let blocks = wave..(wave + WAVE).min(n_blocks);
            buffers.resize_with(blocks.len(), Default::default);
            buffers
                .par_iter_mut()
                .zip(blocks.clone())
                .for_each(|((lens, cols), b)| {
                    lens.clear();
                    cols.clear();
                    for n in b * BLOCK..((b + 1) * BLOCK).min(n_nodes) {
                        let before = cols.len();
                        node_row(n, patches_of(n), &eff, cols);
                        lens.push((cols.len() - before) as u32);
                    }
                });
            let first = *row_ptr.last().unwrap();
            for (lens, _) in &buffers {
                for &l in lens {
                    for _ in 0..nf {
                        row_ptr.push(row_ptr.last().unwrap() + l as usize * nf);
                    }
                }
            }
            let last = *row_ptr.last().unwrap();
            let mut rest = &mut col_idx.spare_capacity_mut()[..last - first];
            let mut jobs = Vec::with_capacity(buffers.len());
            for (lens, cols) in &buffers {
                let (head, tail) = std::mem::take(&mut rest).split_at_mut(cols.len() * nf * nf);
                jobs.push((lens, cols, head));
                rest = tail;
            }
            jobs.into_par_iter().for_each(|(lens, cols, out)| {
                if nf == 1 {
                    for (o, &c) in out.iter_mut().zip(cols) {
                        o.write(c as usize);
                    }
                    return;
                }
                let mut k = 0;
                let mut c0 = 0;
                for &l in lens {
                    let row = &cols[c0..c0 + l as usize];
                    c0 += l as usize;
                    for _field in 0..nf {
                        for &m in row {
                            for g in 0..nf {
                                out[k].write(m as usize * nf + g);
                                k += 1;
                            }
                        }
                    }
                }
            });
            // SAFETY: the wave's blocks wrote all of `first..last`, which follows the
            // initialized part of `col_idx`.
            unsafe { col_idx.set_len(last) };
        }
        drop(buffers);
        drop((inc_ptr, inc));
        col_idx.shrink_to_fit();
        SparsityPattern::new_trusted(n_nodes * nf, n_nodes * nf, row_ptr, col_idx)
    }

    /// For each node: index into `hanging` or `usize::MAX`.
    pub fn master_lookup(&self) -> Vec<usize> {
        let mut m = vec![usize::MAX; self.n_nodes()];
        for (i, h) in self.hanging.iter().enumerate() {
            m[h.node] = i;
        }
        m
    }

    /// Effective nodes of patch `p`: its nodes with hanging nodes replaced by their masters,
    /// sorted and unique. `lookup` is [`Self::master_lookup`].
    pub fn effective_nodes_with(&self, p: usize, lookup: &[usize], out: &mut Vec<usize>) {
        out.clear();
        for &n in &self.patch_nodes[p] {
            if lookup[n] == usize::MAX {
                out.push(n);
            } else {
                out.extend(self.hanging[lookup[n]].masters.iter().map(|m| m.0));
            }
        }
        out.sort_unstable();
        out.dedup();
    }
}

/// Marks a patch node on a root edge in the first pass of the numbering.
const ROOT_EDGE: usize = usize::MAX;

/// Whether the point with integer root coordinates `(x, y)` lies on an edge of its root.
#[inline]
fn on_root_edge(x: u64, y: u64) -> bool {
    x == 0 || y == 0 || x == SIDE || y == SIDE
}

/// If the point `(x, y)` of the root of cell `k` is a vertex of that cell: the cell's patch and
/// the point's local node in it.
#[inline]
fn local_node(mesh: &QuadMesh, k: usize, x: u64, y: u64) -> Option<(usize, usize)> {
    let c = &mesh.cells()[k];
    let s = SHIFT - c.level as u32;
    if (x | y) & ((1u64 << s) - 1) != 0 {
        return None;
    }
    let parent = mesh.cells()[k & !3].parent();
    let (x0, y0) = parent.sub_point(0, 0, 0);
    Some((k / 4, (((x - x0) >> s) + 3 * ((y - y0) >> s)) as usize))
}

/// First pass of the numbering for patch `p`: for each local node, `9 * q + lq` for the patch
/// `q <= p` and local node `lq` where the node appears first, or [`ROOT_EDGE`]; and a bit mask
/// of the patch faces (`1 << f`) across which the neighbour is a patch of the same level.
///
/// A node inside the root is shared only with the patches of the active cells around it. Of
/// the (up to four) unit squares at the node, those outside the patch with a smaller Morton
/// code than the patch lie in earlier cells, the others in the patch or in later cells; the
/// first appearance is the earliest earlier cell that has the node as a vertex, if any. Only
/// nodes 0, 1, 2, 3 and 6 (left and bottom side) have such squares. Where the neighbour patch
/// on that side has the patch's level the answer is known without a search.
fn first_appearances(
    mesh: &QuadMesh,
    offsets: &[usize],
    parents: &[CellId],
    p: usize,
) -> ([usize; N_NODES], u8) {
    let parent = &parents[p];
    let code = morton_code(parent.ix as u64, parent.iy as u64);
    let nb = |dx: i32, dy: i32| mesh.neighbor_patch(offsets, parents, p, code, dx, dy);
    let (w, e, s, n) = (nb(-1, 0), nb(1, 0), nb(0, -1), nb(0, 1));
    let same = [w, e, s, n]
        .iter()
        .enumerate()
        .fold(0u8, |m, (f, q)| m | ((q.is_some() as u8) << f));
    let (x0, y0) = parent.sub_point(0, 0, 0);
    let start = interleave_coords(x0, y0);
    let mut out = [0usize; N_NODES];
    for (ln, o) in out.iter_mut().enumerate() {
        let (x, y) = parent.sub_point((ln % 3) as u64, (ln / 3) as u64, 1);
        if on_root_edge(x, y) {
            *o = ROOT_EDGE;
            continue;
        }
        let fast = match ln {
            0 => nb(-1, -1).map(|q| N_NODES * q + 8),
            1 => s.map(|q| N_NODES * q + 7),
            2 => s.map(|q| N_NODES * q + 8),
            3 => w.map(|q| N_NODES * q + 5),
            6 => w.map(|q| N_NODES * q + 8),
            _ => Some(N_NODES * p + ln),
        };
        if let Some(f) = fast {
            *o = f;
            continue;
        }
        let mut best = N_NODES * p + ln;
        for (sx, sy) in [(x - 1, y - 1), (x, y - 1), (x - 1, y)] {
            if interleave_coords(sx, sy) >= start {
                continue;
            }
            let k = mesh.find_cell(offsets, parent.root, sx, sy, 4 * p);
            if let Some((q, lq)) = local_node(mesh, k, x, y) {
                best = best.min(N_NODES * q + lq);
            }
        }
        *o = best;
    }
    (out, same)
}

/// Morton code of the unit square at integer root coordinates `(x, y)` at the finest level.
#[inline]
fn interleave_coords(x: u64, y: u64) -> u64 {
    morton_code(x >> 2, y >> 2)
}

/// The effective node lists of all patches (see [`DofHandler::effective_nodes_with`]): the
/// patch's nodes for patches without hanging nodes, stored lists for the others.
struct EffectiveLists<'a> {
    dofs: &'a DofHandler,
    /// Per patch: index of its stored list, or `u32::MAX`; empty without hanging nodes.
    index: Vec<u32>,
    ptr: Vec<usize>,
    lists: Vec<usize>,
}

impl<'a> EffectiveLists<'a> {
    fn new(dofs: &'a DofHandler) -> Self {
        use rayon::prelude::*;
        let mut e = Self {
            dofs,
            index: Vec::new(),
            ptr: vec![0],
            lists: Vec::new(),
        };
        if dofs.hanging.is_empty() {
            return e;
        }
        let lookup = dofs.master_lookup();
        let with_hanging: Vec<(usize, Vec<usize>)> = (0..dofs.n_patches())
            .into_par_iter()
            .filter(|&p| dofs.patch_nodes[p].iter().any(|&n| dofs.is_hanging[n]))
            .map(|p| {
                let mut l = Vec::new();
                dofs.effective_nodes_with(p, &lookup, &mut l);
                (p, l)
            })
            .collect();
        e.index = vec![u32::MAX; dofs.n_patches()];
        for (i, (p, l)) in with_hanging.into_iter().enumerate() {
            e.index[p] = i as u32;
            e.lists.extend(l);
            e.ptr.push(e.lists.len());
        }
        e
    }

    /// The effective nodes of patch `p` (not sorted).
    #[inline]
    fn get(&self, p: usize) -> &[usize] {
        match self.index.get(p) {
            Some(&i) if i != u32::MAX => {
                &self.lists[self.ptr[i as usize]..self.ptr[i as usize + 1]]
            }
            _ => &self.dofs.patch_nodes[p],
        }
    }
}

/// Node-to-patch incidence of the effective node lists, in CSR form (the patches of each node
/// in increasing order).
fn incidence(n_nodes: usize, n_patches: usize, eff: &EffectiveLists) -> (Vec<u32>, Vec<u32>) {
    assert!(n_patches < u32::MAX as usize);
    // Counts, then end pointers; filling backwards turns them into start pointers.
    let mut start = vec![0u32; n_nodes + 1];
    for p in 0..n_patches {
        for &n in eff.get(p) {
            start[n] += 1;
        }
    }
    let mut sum = 0u32;
    for s in start.iter_mut() {
        sum = sum.checked_add(*s).expect("pattern too large");
        *s = sum;
    }
    let mut inc = vec![0u32; sum as usize];
    for p in (0..n_patches).rev() {
        for &n in eff.get(p) {
            let s = &mut start[n];
            *s -= 1;
            inc[*s as usize] = p as u32;
        }
    }
    (start, inc)
}

/// Appends the row of node `n` of the node graph to `cols`: the sorted union of `n` and the
/// effective node lists of `patches`.
#[inline]
fn node_row(n: usize, patches: &[u32], eff: &EffectiveLists, cols: &mut Vec<u32>) {
    // Most rows have all their columns within a few hundred of `n`: a bit set over the window
    // `lo .. lo + 64 * WORDS` around `n`; otherwise sort.
    const WORDS: usize = 16;
    let lo = n.saturating_sub(32 * WORDS);
    let mut bits = [0u64; WORDS];
    let mut inside = true;
    let mut set = |m: usize| {
        let d = m.wrapping_sub(lo);
        if d < 64 * WORDS {
            bits[d >> 6] |= 1 << (d & 63);
        } else {
            inside = false;
        }
    };
    set(n);
    for &p in patches {
        eff.get(p as usize).iter().for_each(|&m| set(m));
    }
    if inside {
        let count = bits.iter().map(|w| w.count_ones() as usize).sum::<usize>();
        cols.reserve(count);
        let out = &mut cols.spare_capacity_mut()[..count];
        let mut k = 0;
        for (w, &word) in bits.iter().enumerate() {
            let mut b = word;
            while b != 0 {
                out[k].write((lo + 64 * w) as u32 + b.trailing_zeros());
                k += 1;
                b &= b - 1;
            }
        }
        // SAFETY: the `count` entries after the old length were written above.
        unsafe { cols.set_len(cols.len() + count) };
    } else {
        let start = cols.len();
        cols.push(n as u32);
        for &p in patches {
            cols.extend(eff.get(p as usize).iter().map(|&m| m as u32));
        }
        cols[start..].sort_unstable();
        let mut k = start + 1;
        for i in start + 1..cols.len() {
            if cols[i] != cols[k - 1] {
                cols[k] = cols[i];
                k += 1;
            }
        }
        cols.truncate(k);
    }
}
