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
use crate::mesh::{forest::CellId, PointKey, QuadMesh, INTERIOR};
use crate::solver::sparse::SparsityPattern;
use rustc_hash::FxHashMap;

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
    node_index: FxHashMap<PointKey, usize>,
    hanging: Vec<HangingNode>,
    is_hanging: Vec<bool>,
    boundary_nodes: Vec<(usize, u8)>,
    patch_face_ids: Vec<[u8; 4]>,
}

impl DofHandler {
    /// Numbers the nodes of `mesh` for `n_fields` fields of element `fe`.
    pub fn new(mesh: &QuadMesh, fe: FeQ, n_fields: usize) -> Self {
        assert!(n_fields >= 1);
        let n_patches = mesh.n_patches();
        let mut node_index: FxHashMap<PointKey, usize> =
            FxHashMap::with_capacity_and_hasher(mesh.n_active_cells() + 64, Default::default());
        // Root coordinates of each node in order of numbering; positions are mapped afterwards
        // in parallel.
        let mut node_roots: Vec<(u32, u64, u64)> = Vec::with_capacity(mesh.n_active_cells() + 64);
        // Point keys of all patch nodes, computed in parallel; the numbering pass below is
        // then one hash lookup per node.
        use rayon::prelude::*;
        let keys: Vec<[(PointKey, u64, u64); N_NODES]> = (0..n_patches)
            .into_par_iter()
            .map(|p| {
                let parent = mesh.patch(p);
                let mut k = [(0u128, 0u64, 0u64); N_NODES];
                for b in 0..3u64 {
                    for a in 0..3u64 {
                        let (x, y) = parent.sub_point(a, b, 1);
                        k[(a + 3 * b) as usize] = (mesh.point_key(parent.root, x, y), x, y);
                    }
                }
                k
            })
            .collect();
        let mut patch_nodes = Vec::with_capacity(n_patches);
        for (p, pk) in keys.iter().enumerate() {
            let root = mesh.cells()[4 * p].root;
            let mut nodes = [0; N_NODES];
            for (ln, &(key, x, y)) in pk.iter().enumerate() {
                let next = node_roots.len();
                let id = *node_index.entry(key).or_insert(next);
                if id == next {
                    node_roots.push((root, x, y));
                }
                nodes[ln] = id;
            }
            patch_nodes.push(nodes);
        }
        drop(keys);
        let mut node_points: Vec<[f64; 2]> = {
            node_roots
                .par_iter()
                .map(|&(r, x, y)| mesh.point_coords(r, x, y))
                .collect()
        };
        let n_nodes = node_points.len();
        // Hanging nodes: midpoints of cell edges on the patch boundary that are nodes.
        let mut hanging = Vec::new();
        let mut is_hanging = vec![false; n_nodes];
        // Boundary faces and hanging-node candidates per patch, in parallel; merged in patch
        // order so the result does not depend on the thread count.
        type PatchInfo = ([u8; 4], Vec<(usize, u8)>, Vec<HangingNode>);
        let infos: Vec<PatchInfo> = (0..n_patches)
            .into_par_iter()
            .map(|p| {
                let parent = mesh.patch(p);
                let ids = [0, 1, 2, 3].map(|f| mesh.face_boundary_id(&parent, f));
                let mut bnd = Vec::new();
                for f in 0..4 {
                    if ids[f] != INTERIOR {
                        bnd.extend(FACE_NODES[f].iter().map(|&ln| (patch_nodes[p][ln], ids[f])));
                    }
                }
                let mut hang = Vec::new();
                for k in 0..4 {
                    let cell = parent.child(k);
                    let (kx, ky) = (k & 1, k >> 1);
                    // Faces of child k on the patch boundary.
                    let faces = [if kx == 0 { 0 } else { 1 }, if ky == 0 { 2 } else { 3 }];
                    for f in faces {
                        if ids[f] != INTERIOR {
                            continue;
                        }
                        let Some(h) = face_midpoint_node(mesh, &cell, f, &node_index) else {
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
                (ids, bnd, hang)
            })
            .collect();
        let mut boundary_nodes = Vec::new();
        let mut patch_face_ids = Vec::with_capacity(n_patches);
        for (ids, bnd, hang) in infos {
            patch_face_ids.push(ids);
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
            node_index,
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
        self.node_index.get(&key).copied()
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
    pub fn sparsity_pattern(&self) -> SparsityPattern {
        use rayon::prelude::*;
        let n_nodes = self.n_nodes();
        let n_patches = self.n_patches();
        let masters = self.master_lookup();
        // Effective node lists per patch, flat (CSR over patches).
        let lists: Vec<Vec<usize>> = (0..n_patches)
            .into_par_iter()
            .map_init(
                || Vec::with_capacity(32),
                |buf, p| {
                    self.effective_nodes_with(p, &masters, buf);
                    buf.clone()
                },
            )
            .collect();
        let mut eff_ptr = Vec::with_capacity(n_patches + 1);
        eff_ptr.push(0usize);
        for l in &lists {
            eff_ptr.push(eff_ptr.last().unwrap() + l.len());
        }
        let eff: Vec<usize> = lists.concat();
        drop(lists);
        // Node -> patches incidence (CSR, counting sort).
        let mut count = vec![0usize; n_nodes + 1];
        for &n in &eff {
            count[n + 1] += 1;
        }
        for i in 0..n_nodes {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut incid = vec![0usize; count[n_nodes]];
        for p in 0..n_patches {
            for &n in &eff[eff_ptr[p]..eff_ptr[p + 1]] {
                incid[fill[n]] = p;
                fill[n] += 1;
            }
        }
        drop(fill);
        let nf = self.n_fields;
        let neighbours = |n: usize, nbrs: &mut Vec<usize>| {
            nbrs.clear();
            nbrs.push(n);
            for &p in &incid[count[n]..count[n + 1]] {
                nbrs.extend_from_slice(&eff[eff_ptr[p]..eff_ptr[p + 1]]);
            }
            nbrs.sort_unstable();
            nbrs.dedup();
        };
        // Pass 1: row lengths (in parallel); pass 2: columns written in place, node chunks
        // owning disjoint slices of the column array.
        let node_len: Vec<usize> = (0..n_nodes)
            .into_par_iter()
            .map_init(
                || Vec::with_capacity(64),
                |nbrs, n| {
                    neighbours(n, nbrs);
                    nbrs.len()
                },
            )
            .collect();
        let mut row_ptr = Vec::with_capacity(n_nodes * nf + 1);
        row_ptr.push(0usize);
        for &l in &node_len {
            for _ in 0..nf {
                row_ptr.push(row_ptr.last().unwrap() + l * nf);
            }
        }
        let mut col_idx = vec![0usize; *row_ptr.last().unwrap()];
        let chunk = 4096;
        let mut slices: Vec<(usize, &mut [usize])> = Vec::with_capacity(n_nodes.div_ceil(chunk));
        let mut rest: &mut [usize] = &mut col_idx;
        for start in (0..n_nodes).step_by(chunk) {
            let end = (start + chunk).min(n_nodes);
            let len = row_ptr[end * nf] - row_ptr[start * nf];
            let (head, tail) = std::mem::take(&mut rest).split_at_mut(len);
            slices.push((start, head));
            rest = tail;
        }
        slices.into_par_iter().for_each_init(
            || Vec::with_capacity(64),
            |nbrs, (start, out)| {
                let mut k = 0;
                for n in start..(start + chunk).min(n_nodes) {
                    neighbours(n, nbrs);
                    for _field in 0..nf {
                        for &m in nbrs.iter() {
                            for g in 0..nf {
                                out[k] = m * nf + g;
                                k += 1;
                            }
                        }
                    }
                }
            },
        );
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

fn face_midpoint_node(
    mesh: &QuadMesh,
    cell: &CellId,
    f: usize,
    index: &FxHashMap<PointKey, usize>,
) -> Option<usize> {
    let (a, b) = match f {
        0 => (0, 1),
        1 => (2, 1),
        2 => (1, 0),
        _ => (1, 2),
    };
    let (x, y) = cell.sub_point(a, b, 1);
    index.get(&mesh.point_key(cell.root, x, y)).copied()
}
