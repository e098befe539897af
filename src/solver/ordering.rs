//! Fill-reducing orderings computed by this crate: nested dissection (ND) of the node graph
//! of a sparse matrix.
//!
//! This module owns the graph side of the ordering (node compression, separators, the
//! recursion); it does not factorize anything. [`crate::solver::direct`] turns the result into
//! a column permutation for faer's supernodal LU.
//!
//! # Conventions
//!
//! * Permutations are stored as `perm[new] = old` (faer's "forward" array) together with the
//!   inverse `perm_inv[old] = new`.
//! * **Node compression.** Finite-element patterns are node-wise blocked (`dof = node *
//!   n_fields + field`, all fields of two coupled nodes coupled). Consecutive rows with
//!   identical column patterns are merged into one graph vertex (a "node"); the ordering is
//!   computed on nodes and expanded to all rows of a node, which keeps each node's block
//!   contiguous. No block size has to be given; a pattern without blocks gives one vertex per
//!   row.
//! * The node graph is the pattern of `A + Aᵀ` (symmetrized, so a structurally unsymmetric
//!   matrix is accepted), without self loops.
//! * **Separators** are level sets of a breadth-first search from a pseudo-peripheral vertex
//!   (George–Liu), so meshes with holes (the DFG cylinder) need no coordinates. With
//!   separator width `w` the separator is `w` consecutive levels; with `w = 2` the two halves
//!   are at graph distance ≥ 3, i.e. they are also separated in the graph of `AᵀA` (whose
//!   pattern is that of `A²` for a structurally symmetric `A`), which is the graph that bounds
//!   an LU with partial pivoting (George–Ng). Each subgraph is ordered before its separator;
//!   the separator is ordered last. A disconnected subgraph is split into its components with
//!   an empty separator.
//! * **Index split** ([`NestedDissectionParams::index_split`], the default): the split at the
//!   median node index is the second candidate at every level, and the cheaper separator (by
//!   `|S| / (|A| |B|)`) is kept. This crate numbers nodes in the cells' Morton order, so the
//!   index halves are the halves of a space-filling curve, a geometric bisection without
//!   coordinates. Why: on locally refined meshes graph distance is short through coarse
//!   cells, so a BFS level set runs *along* a band of fine cells (the fsi-1 interface meshes:
//!   a front of order 41,565 on ≈ 4e5 unknowns); the curve cuts the band across. Measured
//!   (`solver_benchmark --ordering mf`, predicted factor entries, BFS only → both): DFG level 4
//!   34.2 → 26.2 M, level 5 172.7 → 124.1 M, fsi-1 level 4 106.7 → 82.4 M (flops −42 … −48 %).
//! * Leaves (at most `leaf_size` nodes, or no usable level structure) keep their original
//!   relative order, which for this crate's meshes is the cells' Morton order.
//! * The recursion runs the two halves in parallel (rayon) above a size threshold; every
//!   subproblem writes its own slice of the result, so the ordering does not depend on the
//!   thread count.
//!
//! Cost: `O(|E| log n)` time, `O(|E|)` memory on the node graph.

/// Parameters of [`nested_dissection`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct NestedDissectionParams {
    /// Subgraphs with at most this many nodes are not dissected further.
    pub leaf_size: usize,
    /// Number of consecutive BFS levels forming a separator (1 separates the graph of `A`, 2
    /// also the graph of `AᵀA`). Values below 1 are treated as 1.
    pub separator_width: usize,
    /// Also try the split at the median node index (a space-filling-curve bisection for this
    /// crate's Morton-numbered meshes) and keep the cheaper of the two separators (the
    /// default); `false`: BFS level sets only.
    pub index_split: bool,
}

impl Default for NestedDissectionParams {
    fn default() -> Self {
        Self {
            leaf_size: 64,
            separator_width: 1,
            index_split: true,
        }
    }
}

/// A permutation `perm[new] = old` with its inverse.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Permutation {
    /// `fwd[new] = old`.
    pub fwd: Vec<usize>,
    /// `inv[old] = new`.
    pub inv: Vec<usize>,
}

impl Permutation {
    /// Builds the permutation from `fwd` (`fwd[new] = old`).
    ///
    /// # Panics
    /// If `fwd` is not a permutation of `0..fwd.len()`.
    pub fn from_fwd(fwd: Vec<usize>) -> Self {
        let mut inv = vec![usize::MAX; fwd.len()];
        for (new, &old) in fwd.iter().enumerate() {
            assert!(
                old < fwd.len() && inv[old] == usize::MAX,
                "not a permutation"
            );
            inv[old] = new;
        }
        Self { fwd, inv }
    }

    /// Length of the permutation.
    pub fn len(&self) -> usize {
        self.fwd.len()
    }

    /// Whether the permutation is empty.
    pub fn is_empty(&self) -> bool {
        self.fwd.is_empty()
    }
}

/// The compressed node graph of a square pattern: vertices are runs of consecutive rows with
/// identical column patterns, edges the symmetrized couplings between them.
#[derive(Clone, Debug)]
pub struct NodeGraph {
    /// Rows of node `v` are `node_ptr[v]..node_ptr[v + 1]`.
    pub node_ptr: Vec<usize>,
    /// Neighbours of `v` are `adj[xadj[v]..xadj[v + 1]]` (sorted, no self loop).
    pub xadj: Vec<usize>,
    /// Concatenated adjacency lists.
    pub adj: Vec<u32>,
}

impl NodeGraph {
    /// Compresses the pattern given as CSR arrays (`row_ptr` of length `n + 1`, sorted column
    /// indices `< n`) of a square `n x n` matrix.
    ///
    /// # Panics
    /// If there are 2³² nodes or more.
    pub fn from_csr(n: usize, row_ptr: &[usize], col_idx: &[usize]) -> Self {
        use rayon::prelude::*;
        debug_assert_eq!(row_ptr.len(), n + 1);
        let row = |r: usize| &col_idx[row_ptr[r]..row_ptr[r + 1]];
        // Node boundaries: a row starts a new node unless it equals the previous row.
        let mut node_ptr = Vec::with_capacity(n + 1);
        for r in 0..n {
            if r == 0 || row(r) != row(r - 1) {
                node_ptr.push(r);
            }
        }
        node_ptr.push(n);
        let n_nodes = node_ptr.len() - 1;
        assert!(n_nodes < u32::MAX as usize, "too many nodes");
        let mut node_of = vec![0u32; n];
        for v in 0..n_nodes {
            node_of[node_ptr[v]..node_ptr[v + 1]].fill(v as u32);
        }
        // Directed adjacency from each node's first row, in parallel by chunks.
        let chunk = 4096;
        let parts: Vec<(Vec<usize>, Vec<u32>)> = (0..n_nodes.div_ceil(chunk))
            .into_par_iter()
            .map(|ck| {
                let mut lens = Vec::with_capacity(chunk);
                let mut out = Vec::new();
                for v in ck * chunk..((ck + 1) * chunk).min(n_nodes) {
                    let start = out.len();
                    for &c in row(node_ptr[v]) {
                        let u = node_of[c];
                        if u as usize != v && out[start..].last() != Some(&u) {
                            out.push(u);
                        }
                    }
                    // Columns are sorted and nodes are runs of rows, so `out` is sorted but a
                    // node whose columns are not contiguous could repeat: dedup.
                    out[start..].sort_unstable();
                    let mut w = start;
                    for k in start..out.len() {
                        if w == start || out[w - 1] != out[k] {
                            out[w] = out[k];
                            w += 1;
                        }
                    }
                    out.truncate(w);
                    lens.push(out.len() - start);
                }
                (lens, out)
            })
            .collect();
        let mut dir_ptr = Vec::with_capacity(n_nodes + 1);
        dir_ptr.push(0usize);
        let mut dir = Vec::with_capacity(parts.iter().map(|p| p.1.len()).sum());
        for (lens, out) in parts {
            for l in lens {
                dir_ptr.push(dir_ptr.last().unwrap() + l);
            }
            dir.extend_from_slice(&out);
        }
        // Symmetrize: union of the directed graph and its transpose.
        let mut deg = vec![0usize; n_nodes + 1];
        for v in 0..n_nodes {
            for &u in &dir[dir_ptr[v]..dir_ptr[v + 1]] {
                deg[u as usize + 1] += 1;
            }
        }
        for v in 0..n_nodes {
            deg[v + 1] += deg[v];
        }
        let mut tr = vec![0u32; dir.len()];
        let mut next = deg[..n_nodes].to_vec();
        for v in 0..n_nodes {
            for &u in &dir[dir_ptr[v]..dir_ptr[v + 1]] {
                tr[next[u as usize]] = v as u32;
                next[u as usize] += 1;
            }
        }
        let mut xadj = Vec::with_capacity(n_nodes + 1);
        xadj.push(0usize);
        let mut adj = Vec::with_capacity(dir.len());
        for v in 0..n_nodes {
            // Merge two sorted lists (the transpose lists are sorted by construction).
            let (a, b) = (&dir[dir_ptr[v]..dir_ptr[v + 1]], &tr[deg[v]..deg[v + 1]]);
            let (mut i, mut j) = (0, 0);
            while i < a.len() || j < b.len() {
                let x = if j == b.len() || (i < a.len() && a[i] <= b[j]) {
                    i += 1;
                    a[i - 1]
                } else {
                    j += 1;
                    b[j - 1]
                };
                if adj.len() == *xadj.last().unwrap() || *adj.last().unwrap() != x {
                    adj.push(x);
                }
            }
            xadj.push(adj.len());
        }
        Self {
            node_ptr,
            xadj,
            adj,
        }
    }

    /// Number of nodes.
    pub fn n_nodes(&self) -> usize {
        self.node_ptr.len() - 1
    }

    /// Expands a node permutation to the rows: each node's rows stay contiguous and in order.
    pub fn expand(&self, node_perm: &[usize]) -> Permutation {
        let n = *self.node_ptr.last().unwrap_or(&0);
        let mut fwd = Vec::with_capacity(n);
        for &v in node_perm {
            fwd.extend(self.node_ptr[v]..self.node_ptr[v + 1]);
        }
        Permutation::from_fwd(fwd)
    }
}

/// Nested-dissection ordering of the square pattern given by CSR arrays, expanded from the
/// compressed node graph to all rows (see the [module documentation](self)).
pub fn nested_dissection(
    n: usize,
    row_ptr: &[usize],
    col_idx: &[usize],
    params: NestedDissectionParams,
) -> (NodeGraph, Permutation) {
    let graph = NodeGraph::from_csr(n, row_ptr, col_idx);
    let node_perm = nested_dissection_nodes(&graph, params);
    let perm = graph.expand(&node_perm);
    (graph, perm)
}

/// Nested-dissection ordering of the nodes of `graph`: `result[new] = old node`.
pub fn nested_dissection_nodes(graph: &NodeGraph, params: NestedDissectionParams) -> Vec<usize> {
    let n = graph.n_nodes();
    let sub = SubGraph {
        ids: (0..n as u32).collect(),
        xadj: graph.xadj.clone(),
        adj: graph.adj.clone(),
    };
    let mut out = vec![0u32; n];
    dissect(sub, &mut out, &params);
    out.into_iter().map(|v| v as usize).collect()
}

/// A subgraph in local numbering; `ids[local] = global node`, ascending.
struct SubGraph {
    ids: Vec<u32>,
    xadj: Vec<usize>,
    adj: Vec<u32>,
}

impl SubGraph {
    fn len(&self) -> usize {
        self.ids.len()
    }

    fn nbrs(&self, v: usize) -> &[u32] {
        &self.adj[self.xadj[v]..self.xadj[v + 1]]
    }

    /// The subgraph induced by the local vertices `keep` (ascending).
    fn induced(&self, keep: &[u32], local: &mut [u32]) -> SubGraph {
        for (k, &v) in keep.iter().enumerate() {
            local[v as usize] = k as u32;
        }
        let mut xadj = Vec::with_capacity(keep.len() + 1);
        xadj.push(0);
        let mut adj = Vec::new();
        for &v in keep {
            for &u in self.nbrs(v as usize) {
                if local[u as usize] != u32::MAX {
                    adj.push(local[u as usize]);
                }
            }
            xadj.push(adj.len());
        }
        for &v in keep {
            local[v as usize] = u32::MAX;
        }
        SubGraph {
            ids: keep.iter().map(|&v| self.ids[v as usize]).collect(),
            xadj,
            adj,
        }
    }

    /// BFS levels from `root`: `level[v]` (`u32::MAX` if unreached) and the number of levels.
    /// `order` receives the reached vertices in BFS order.
    fn bfs(&self, root: usize, level: &mut [u32], order: &mut Vec<u32>) -> usize {
        level.fill(u32::MAX);
        self.bfs_unvisited(root, level, order)
    }

    /// [`Self::bfs`] without resetting `level`: only vertices with `level == u32::MAX` are
    /// visited (all of `root`'s component, if no vertex of it was visited before).
    fn bfs_unvisited(&self, root: usize, level: &mut [u32], order: &mut Vec<u32>) -> usize {
        order.clear();
        level[root] = 0;
        order.push(root as u32);
        let mut head = 0;
        while head < order.len() {
            let v = order[head] as usize;
            head += 1;
            for &u in self.nbrs(v) {
                if level[u as usize] == u32::MAX {
                    level[u as usize] = level[v] + 1;
                    order.push(u);
                }
            }
        }
        level[*order.last().unwrap() as usize] as usize + 1
    }
}

/// Orders a disconnected `g` into `out`: its connected components one after the other (in the
/// order of their smallest vertex), each dissected on its own. Why not the reached component
/// against the rest, recursively: that recursed once per component, and a graph with
/// thousands of components (the fifth DWR mesh of fsi-1, 2.5e5 unknowns) overflowed the stack
/// of a rayon worker.
fn dissect_components(g: &SubGraph, out: &mut [u32], params: &NestedDissectionParams) {
    let n = g.len();
    let mut level = vec![u32::MAX; n];
    let mut local = vec![u32::MAX; n];
    let mut queue: Vec<u32> = Vec::new();
    let mut rest: &mut [u32] = out;
    for start in 0..n {
        if level[start] != u32::MAX {
            continue;
        }
        g.bfs_unvisited(start, &mut level, &mut queue);
        let (o, r) = std::mem::take(&mut rest).split_at_mut(queue.len());
        rest = r;
        if queue.len() == 1 {
            o[0] = g.ids[start];
        } else {
            queue.sort_unstable();
            dissect(g.induced(&queue, &mut local), o, params);
        }
    }
    debug_assert!(rest.is_empty());
}

/// Parallel recursion threshold (nodes).
const PAR_THRESHOLD: usize = 20_000;

/// Orders `g` into `out` (global ids), subgraphs first, separator last.
fn dissect(g: SubGraph, out: &mut [u32], params: &NestedDissectionParams) {
    let n = g.len();
    debug_assert_eq!(out.len(), n);
    if n <= params.leaf_size.max(1) {
        out.copy_from_slice(&g.ids);
        return;
    }
    let width = params.separator_width.max(1);
    let mut level = vec![0u32; n];
    let mut order = Vec::with_capacity(n);
    // Pseudo-peripheral root (George–Liu): restart from a minimum-degree vertex of the last
    // level while the eccentricity grows.
    let mut root = 0usize;
    let mut n_levels = g.bfs(root, &mut level, &mut order);
    if order.len() < n {
        dissect_components(&g, out, params);
        return;
    }
    {
        for _ in 0..4 {
            let last = level[*order.last().unwrap() as usize];
            let cand = order
                .iter()
                .rev()
                .take_while(|&&v| level[v as usize] == last)
                .min_by_key(|&&v| (g.nbrs(v as usize).len(), v))
                .copied()
                .unwrap() as usize;
            let mut l2 = vec![0u32; n];
            let mut o2 = Vec::with_capacity(n);
            let nl = g.bfs(cand, &mut l2, &mut o2);
            if nl > n_levels {
                root = cand;
                n_levels = nl;
                level = l2;
                order = o2;
            } else {
                break;
            }
        }
    }
    let _ = root;
    let mut local = vec![u32::MAX; n];
    // Candidate 1: `width` consecutive BFS levels `s..s + width`; both sides non-empty and
    // balanced (the smaller at least n/5); cost |S| / (|A| |B|) (small and balanced).
    let bfs_best: Option<(f64, usize)> = {
        let mut count = vec![0usize; n_levels];
        for &l in &level {
            count[l as usize] += 1;
        }
        let mut best: Option<(f64, usize)> = None;
        let mut below = 0usize;
        for s in 0..n_levels {
            if s + width < n_levels && below > 0 {
                let sep: usize = count[s..s + width].iter().sum();
                let above = n - below - sep;
                if above > 0 && below.min(above) * 5 >= n {
                    let cost = sep as f64 / (below as f64 * above as f64);
                    if best.is_none_or(|(c, _)| cost < c) {
                        best = Some((cost, s));
                    }
                }
            }
            below += count[s];
        }
        best
    };
    // Candidate 2: the split at the median vertex index. This crate numbers the nodes in the
    // cells' Morton order, so the index halves are the halves of a space-filling curve: a
    // geometric bisection, which on locally refined meshes cuts a band of fine cells across
    // instead of along (a BFS level set runs along such a band: graph distance through the
    // coarse cells is short). Separator: the vertices of the lower half with a neighbour in the
    // upper half, and with `width ≥ 2` also those of the upper half with one in the lower.
    let index_split: Option<(f64, Vec<bool>)> = if !params.index_split {
        None
    } else {
        let m = n / 2;
        let mut in_sep = vec![false; n];
        for v in 0..n {
            let lower = v < m;
            if (lower || width >= 2) && g.nbrs(v).iter().any(|&u| ((u as usize) < m) != lower) {
                in_sep[v] = true;
            }
        }
        let sep_lo = in_sep[..m].iter().filter(|&&b| b).count();
        let sep_hi = in_sep[m..].iter().filter(|&&b| b).count();
        let (a, b) = (m - sep_lo, n - m - sep_hi);
        (a > 0 && b > 0 && a.min(b) * 5 >= n)
            .then(|| ((sep_lo + sep_hi) as f64 / (a as f64 * b as f64), in_sep))
    };
    // The cheaper candidate (the BFS levels on a tie).
    let use_index = match (&bfs_best, &index_split) {
        (None, None) => {
            out.copy_from_slice(&g.ids);
            return;
        }
        (Some((cb, _)), Some((ci, _))) => ci < cb,
        (bfs, _) => bfs.is_none(),
    };
    let pick = |f: &dyn Fn(usize) -> bool| -> Vec<u32> {
        (0..n).filter(|&v| f(v)).map(|v| v as u32).collect()
    };
    let (first, second, sep): (Vec<u32>, Vec<u32>, Vec<u32>) = match (use_index, index_split) {
        (true, Some((_, in_sep))) => {
            let m = n / 2;
            (
                pick(&|v| v < m && !in_sep[v]),
                pick(&|v| v >= m && !in_sep[v]),
                pick(&|v| in_sep[v]),
            )
        }
        _ => {
            let s = bfs_best.map_or(0, |(_, s)| s) as u32;
            let e = s + width as u32;
            (
                pick(&|v| level[v] < s),
                pick(&|v| level[v] >= e),
                pick(&|v| level[v] >= s && level[v] < e),
            )
        }
    };
    let ga = g.induced(&first, &mut local);
    let gb = g.induced(&second, &mut local);
    let (oa, rest) = out.split_at_mut(first.len());
    let (ob, os) = rest.split_at_mut(second.len());
    for (o, &v) in os.iter_mut().zip(&sep) {
        *o = g.ids[v as usize];
    }
    drop(g);
    if n > PAR_THRESHOLD {
        rayon::join(|| dissect(ga, oa, params), || dissect(gb, ob, params));
    } else {
        dissect(ga, oa, params);
        dissect(gb, ob, params);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// CSR of an `m x m` grid of nodes, 9-point node stencil, `k` fields per node.
    fn grid_pattern(m: usize, k: usize) -> (usize, Vec<usize>, Vec<usize>) {
        let mut row_ptr = vec![0];
        let mut col_idx = Vec::new();
        for i in 0..m {
            for j in 0..m {
                let mut nb = Vec::new();
                for di in -1i64..=1 {
                    for dj in -1i64..=1 {
                        let (a, b) = (i as i64 + di, j as i64 + dj);
                        if a >= 0 && b >= 0 && a < m as i64 && b < m as i64 {
                            nb.push(a as usize * m + b as usize);
                        }
                    }
                }
                nb.sort_unstable();
                for _ in 0..k {
                    for &q in &nb {
                        col_idx.extend((0..k).map(|f| q * k + f));
                    }
                    row_ptr.push(col_idx.len());
                }
            }
        }
        (m * m * k, row_ptr, col_idx)
    }

    #[test]
    fn compression_finds_node_blocks_and_symmetric_graph() {
        let (n, rp, ci) = grid_pattern(7, 3);
        let g = NodeGraph::from_csr(n, &rp, &ci);
        assert_eq!(g.n_nodes(), 49);
        assert!(g.node_ptr.windows(2).all(|w| w[1] - w[0] == 3));
        // Interior node has 8 neighbours; the graph is symmetric without self loops.
        assert_eq!(g.xadj[3 * 7 + 4] - g.xadj[3 * 7 + 3], 8);
        for v in 0..g.n_nodes() {
            for &u in &g.adj[g.xadj[v]..g.xadj[v + 1]] {
                assert_ne!(u as usize, v);
                let nu = &g.adj[g.xadj[u as usize]..g.xadj[u as usize + 1]];
                assert!(nu.binary_search(&(v as u32)).is_ok());
            }
        }
    }

    #[test]
    fn nested_dissection_is_a_deterministic_blocked_permutation() {
        for (width, index_split) in [(1, false), (2, false), (1, true), (2, true)] {
            let params = NestedDissectionParams {
                leaf_size: 8,
                separator_width: width,
                index_split,
            };
            let (n, rp, ci) = grid_pattern(150, 3);
            let (g, p) = nested_dissection(n, &rp, &ci, params);
            assert_eq!(p.len(), n);
            let mut seen = vec![false; n];
            for &o in &p.fwd {
                assert!(!seen[o]);
                seen[o] = true;
            }
            for (new, &old) in p.fwd.iter().enumerate() {
                assert_eq!(p.inv[old], new);
            }
            // Fields of a node stay together and in order.
            for c in p.fwd.chunks(3) {
                assert_eq!((c[0] % 3, c[1], c[2]), (0, c[0] + 1, c[0] + 2));
            }
            assert_eq!(g.n_nodes(), 150 * 150);
            // Deterministic, also on a different thread count.
            let (_, q) = nested_dissection(n, &rp, &ci, params);
            assert_eq!(p, q);
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(1)
                .build()
                .unwrap();
            let (_, r) = pool.install(|| nested_dissection(n, &rp, &ci, params));
            assert_eq!(p, r);
            // The last node is a separator node, not a corner (the natural order's last).
            assert_ne!(*p.fwd.last().unwrap(), n - 1);
        }
    }

    /// Entries of the Cholesky factor `L` (diagonal included) of the node graph eliminated in
    /// the order `perm[new] = old` (Liu's row-subtree count on the elimination tree).
    fn cholesky_entries(g: &NodeGraph, perm: &[usize]) -> usize {
        let n = perm.len();
        let mut inv = vec![0usize; n];
        for (new, &old) in perm.iter().enumerate() {
            inv[old] = new;
        }
        let (mut parent, mut mark) = (vec![usize::MAX; n], vec![usize::MAX; n]);
        let mut count = n;
        for i in 0..n {
            mark[i] = i;
            let old = perm[i];
            for &u in &g.adj[g.xadj[old]..g.xadj[old + 1]] {
                let mut j = inv[u as usize];
                if j >= i {
                    continue;
                }
                while mark[j] != i {
                    mark[j] = i;
                    count += 1;
                    if parent[j] == usize::MAX {
                        parent[j] = i;
                        break;
                    }
                    j = parent[j];
                }
            }
        }
        count
    }

    #[test]
    fn index_split_cuts_a_refined_band_across() {
        // The unit square (level 3) with a band of cells around a circle refined to level 8:
        // most nodes sit in the band, where BFS level sets (graph distance is short through
        // the coarse cells) run along the band. The median-index split of the Morton-numbered
        // nodes cuts it across. Measured (11,893 nodes): Cholesky entries 1.49e6 (BFS only) against
        // 4.84e5.
        use crate::fe::{DofHandler, FeQ};
        use crate::mesh::QuadMesh;
        let mut mesh = QuadMesh::new(crate::problems::ball::coarse_mesh(), 3).unwrap();
        for _ in 3..8 {
            let flags: Vec<bool> = (0..mesh.n_active_cells())
                .map(|c| {
                    let v = mesh.cell_vertices(c);
                    let m = [
                        0.25 * v.iter().map(|p| p[0]).sum::<f64>(),
                        0.25 * v.iter().map(|p| p[1]).sum::<f64>(),
                    ];
                    ((m[0] * m[0] + m[1] * m[1]).sqrt() - 0.4).abs() < 1.5 * mesh.cell_diameter(c)
                })
                .collect();
            mesh = mesh.refine(&flags).unwrap().0;
        }
        let dofs = DofHandler::new(&mesh, FeQ::Q1, 1);
        let pattern = dofs.sparsity_pattern();
        let graph = NodeGraph::from_csr(pattern.n_rows(), pattern.row_ptr(), pattern.col_idx());
        let fill = |index_split| {
            let params = NestedDissectionParams {
                index_split,
                ..Default::default()
            };
            cholesky_entries(&graph, &nested_dissection_nodes(&graph, params))
        };
        let (bfs, both) = (fill(false), fill(true));
        eprintln!(
            "{} nodes: Cholesky entries {bfs} (BFS only), {both} (with index split)",
            graph.n_nodes()
        );
        assert!((both as f64) < 0.5 * bfs as f64, "{bfs} {both}");
    }

    #[test]
    fn disconnected_and_tiny_graphs() {
        // Two disjoint 2x2 blocks plus an isolated row.
        let rows = [vec![0, 1], vec![0, 1], vec![2, 3], vec![2, 3], vec![4]];
        let mut rp = vec![0];
        let mut ci = Vec::new();
        for r in &rows {
            ci.extend_from_slice(r);
            rp.push(ci.len());
        }
        let params = NestedDissectionParams {
            leaf_size: 1,
            separator_width: 1,
            ..Default::default()
        };
        let (g, p) = nested_dissection(5, &rp, &ci, params);
        assert_eq!(g.n_nodes(), 3);
        let mut s = p.fwd.clone();
        s.sort_unstable();
        assert_eq!(s, vec![0, 1, 2, 3, 4]);
        let (_, e) = nested_dissection(0, &[0], &[], params);
        assert!(e.is_empty());
    }

    /// A graph of many components (a grid and 200,000 isolated nodes, as constrained rows
    /// give) is ordered component by component: a permutation, computed on a thread with a
    /// 256 KiB stack (splitting off one component per recursion level overflowed it).
    #[test]
    fn many_components_do_not_recurse_per_component() {
        let (m, isolated) = (30, 200_000);
        let (n_grid, mut rp, mut ci) = grid_pattern(m, 1);
        for v in n_grid..n_grid + isolated {
            ci.push(v);
            rp.push(ci.len());
        }
        let n = n_grid + isolated;
        let graph = NodeGraph::from_csr(n, &rp, &ci);
        let order = std::thread::Builder::new()
            .stack_size(256 << 10)
            .spawn(move || nested_dissection_nodes(&graph, NestedDissectionParams::default()))
            .unwrap()
            .join()
            .expect("no stack overflow");
        let mut sorted = order.clone();
        sorted.sort_unstable();
        assert_eq!(sorted, (0..n).collect::<Vec<_>>());
        // The grid's component comes first (its smallest node is 0).
        assert!(order[..n_grid].iter().all(|&v| v < n_grid));
    }
}
