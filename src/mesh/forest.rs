//! The forest of quadtrees: active cells of a hanging-node mesh with patch structure.
//!
//! # Representation
//! A cell is addressed by its root (a coarse cell), its level `l` and integer position
//! `(ix, iy)` in the root's reference square, `0 <= ix, iy < 2^l`; it covers
//! `[ix, ix+1] × [iy, iy+1] / 2^l`. The mesh stores only the active cells, sorted by root and by
//! the Morton (z-order) code of their lower-left corner. Two different active cells never share
//! that corner (cells with a common lower-left corner are nested), so the order is total.
//!
//! # Patch structure
//! Every active cell has its three siblings active too (refinement and coarsening act on whole
//! sibling groups), so in Morton order the active cells come in consecutive groups of four
//! children of one parent — the *patches*. Patch `P` owns cells `4P .. 4P+4` in the order
//! `(0,0), (1,0), (0,1), (1,1)`, and the nine vertices of its children are the nodes of a Q2
//! element on the parent. The patch mesh is a valid coarser mesh (used by LPS and the DWR
//! weights).
//!
//! # 2:1 balance
//! Active cells sharing an edge differ by at most one level, so an edge carries at most one
//! hanging node and constraints never chain.

use super::coarse::{CoarseMesh, INTERIOR};
use crate::error::{Error, Result};
use rustc_hash::FxHashSet;
use std::sync::Arc;

/// Deepest level a cell may have (integer coordinates use `MAX_LEVEL + 2` bits per root side,
/// so that quarter points of the finest edges are representable).
pub const MAX_LEVEL: u8 = 26;
/// Bits of the integer root coordinates (`MAX_LEVEL + 2`).
pub const SHIFT: u32 = MAX_LEVEL as u32 + 2;
/// Side of a root square in integer root coordinates (`2^SHIFT`).
pub const SIDE: u64 = 1 << SHIFT;

/// An active cell: root, level and position in the root's reference square.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct CellId {
    /// Index of the coarse cell.
    pub root: u32,
    /// Refinement level (0 = the coarse cell itself).
    pub level: u8,
    /// Position in x at this level, `< 2^level`.
    pub ix: u32,
    /// Position in y at this level, `< 2^level`.
    pub iy: u32,
}

impl CellId {
    /// Integer root coordinates (at resolution `2^-SHIFT`) of the cell point `(a, b) / 2^k`
    /// relative to the cell's lower-left corner, for `a, b <= 2^k`.
    #[inline]
    pub fn sub_point(&self, a: u64, b: u64, k: u32) -> (u64, u64) {
        let s = SHIFT - self.level as u32;
        (
            (((self.ix as u64) << k) + a) << (s - k),
            (((self.iy as u64) << k) + b) << (s - k),
        )
    }

    /// The parent cell (for `level >= 1`).
    pub fn parent(&self) -> CellId {
        CellId {
            root: self.root,
            level: self.level - 1,
            ix: self.ix / 2,
            iy: self.iy / 2,
        }
    }

    /// Child `c` in lexicographic order.
    pub fn child(&self, c: usize) -> CellId {
        CellId {
            root: self.root,
            level: self.level + 1,
            ix: 2 * self.ix + (c & 1) as u32,
            iy: 2 * self.iy + (c >> 1) as u32,
        }
    }

    /// Which child of its parent this cell is (lexicographic index 0..4).
    pub fn child_index(&self) -> usize {
        (self.ix & 1) as usize + 2 * (self.iy & 1) as usize
    }

    fn morton(&self) -> (u32, u64) {
        let s = MAX_LEVEL - self.level;
        (
            self.root,
            interleave((self.ix as u64) << s, (self.iy as u64) << s),
        )
    }
}

fn spread(mut v: u64) -> u64 {
    v &= 0xffff_ffff;
    v = (v | (v << 16)) & 0x0000_ffff_0000_ffff;
    v = (v | (v << 8)) & 0x00ff_00ff_00ff_00ff;
    v = (v | (v << 4)) & 0x0f0f_0f0f_0f0f_0f0f;
    v = (v | (v << 2)) & 0x3333_3333_3333_3333;
    (v | (v << 1)) & 0x5555_5555_5555_5555
}

/// Inverse of [`spread`]: the even bits of `v`, packed.
fn compact(v: u64) -> u64 {
    let mut v = v & 0x5555_5555_5555_5555;
    v = (v | (v >> 1)) & 0x3333_3333_3333_3333;
    v = (v | (v >> 2)) & 0x0f0f_0f0f_0f0f_0f0f;
    v = (v | (v >> 4)) & 0x00ff_00ff_00ff_00ff;
    v = (v | (v >> 8)) & 0x0000_ffff_0000_ffff;
    (v | (v >> 16)) & 0x0000_0000_ffff_ffff
}

fn interleave(x: u64, y: u64) -> u64 {
    spread(x) | (spread(y) << 1)
}

/// A mesh point identified exactly and independently of the cell it is seen from.
///
/// Points are given by integer root coordinates; a point on a root's corner or edge is mapped to
/// the coarse vertex or to the coarse edge with a canonical parameter, so neighbouring roots agree.
pub type PointKey = u128;

/// Morton (z-order) code of the position `(ix, iy)`: the bits of `ix` at the even and those of
/// `iy` at the odd positions (`ix, iy < 2^32`).
#[inline]
pub fn morton_code(ix: u64, iy: u64) -> u64 {
    interleave(ix, iy)
}

/// Adds `d` (-1, 0 or 1) to the coordinate whose bits are `mask` in the Morton code `c`.
#[inline]
fn morton_step(c: u64, d: i32, mask: u64) -> u64 {
    match d {
        0 => c,
        1 => ((c | !mask).wrapping_add(1) & mask) | (c & !mask),
        _ => ((c & mask).wrapping_sub(1) & mask) | (c & !mask),
    }
}

/// The key of the point with integer root coordinates `(x, y)` in root `r` of the coarse mesh
/// `cm` (what [`QuadMesh::point_key`] returns).
pub fn point_key_in(cm: &CoarseMesh, r: u32, x: u64, y: u64) -> PointKey {
    let corner = |x: u64, y: u64| -> Option<usize> {
        match (x, y) {
            (0, 0) => Some(0),
            (SIDE, 0) => Some(1),
            (0, SIDE) => Some(2),
            (SIDE, SIDE) => Some(3),
            _ => None,
        }
    };
    if let Some(k) = corner(x, y) {
        return cm.cell(r as usize)[k] as u128;
    }
    let face_t = if x == 0 {
        Some((0, y))
    } else if x == SIDE {
        Some((1, y))
    } else if y == 0 {
        Some((2, x))
    } else if y == SIDE {
        Some((3, x))
    } else {
        None
    };
    if let Some((f, t)) = face_t {
        let e = cm.cell_edge(r as usize, f) as u128;
        let t = if cm.face_is_forward(r as usize, f) {
            t
        } else {
            SIDE - t
        };
        return (1u128 << 126) | (e << 64) | t as u128;
    }
    (2u128 << 126) | ((r as u128) << 64) | ((x as u128) << 32) | y as u128
}

/// The active cells of a refined coarse mesh with patch structure and 2:1 balance.
#[derive(Clone, Debug)]
pub struct QuadMesh {
    coarse: Arc<CoarseMesh>,
    cells: Vec<CellId>,
}

/// What became of each old active cell in a refinement.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum CellFate {
    /// The cell is still active, at this new index.
    Kept(usize),
    /// The cell was refined; its four children start at this new index (lexicographic order).
    Refined(usize),
    /// The cell was coarsened away; its parent is active at this new index.
    Coarsened(usize),
}

impl QuadMesh {
    /// The coarse mesh refined `n_global` times (at least once, so that patches exist).
    ///
    /// # Errors
    /// If `n_global` is 0 or larger than [`MAX_LEVEL`].
    pub fn new(coarse: Arc<CoarseMesh>, n_global: u8) -> Result<Self> {
        if n_global == 0 || n_global > MAX_LEVEL {
            return Err(Error::InvalidParameter {
                name: "refinements".into(),
                reason: format!("need 1 <= refinements <= {MAX_LEVEL}, got {n_global}"),
            });
        }
        // Cells of each root directly in Morton order: the i-th cell of a root has the
        // de-interleaved bits of i as its position.
        use rayon::prelude::*;
        let n = 1u64 << (2 * n_global as u32);
        let cells: Vec<CellId> = (0..coarse.n_cells() as u64 * n)
            .into_par_iter()
            .map(|k| {
                let i = k % n;
                CellId {
                    root: (k / n) as u32,
                    level: n_global,
                    ix: compact(i) as u32,
                    iy: compact(i >> 1) as u32,
                }
            })
            .collect();
        let mesh = Self { coarse, cells };
        debug_assert!(mesh.cells.windows(2).all(|w| w[0].morton() < w[1].morton()));
        Ok(mesh)
    }

    /// The coarse mesh.
    pub fn coarse(&self) -> &Arc<CoarseMesh> {
        &self.coarse
    }

    /// Active cells in Morton order.
    pub fn cells(&self) -> &[CellId] {
        &self.cells
    }

    /// Number of active cells.
    pub fn n_active_cells(&self) -> usize {
        self.cells.len()
    }

    /// Number of patches (groups of four sibling cells).
    pub fn n_patches(&self) -> usize {
        self.cells.len() / 4
    }

    /// The parent cell of patch `p`.
    pub fn patch(&self, p: usize) -> CellId {
        self.cells[4 * p].parent()
    }

    /// Start of each root's cells in [`Self::cells`] (one entry per root, plus the number of
    /// cells at the end), for [`Self::find_cell`].
    pub fn root_offsets(&self) -> Vec<usize> {
        (0..=self.coarse.n_cells())
            .map(|r| self.cells.partition_point(|c| (c.root as usize) < r))
            .collect()
    }

    /// Index of the active cell of root `r` that contains the point `(x + ½, y + ½)`
    /// (integer root coordinates, `x, y < SIDE`). `offsets` is [`Self::root_offsets`];
    /// `hint` is the index of a cell of root `r` near the point: if the cells between them all
    /// have the hint's level, the answer is found by index arithmetic, otherwise by binary
    /// search over the root's cells.
    #[inline]
    pub fn find_cell(&self, offsets: &[usize], r: u32, x: u64, y: u64, hint: usize) -> usize {
        debug_assert!(x < SIDE && y < SIDE);
        let (lo, hi) = (offsets[r as usize], offsets[r as usize + 1]);
        let m = interleave(x >> 2, y >> 2);
        let contains = |c: &CellId| {
            let s = 2 * (MAX_LEVEL - c.level) as u32;
            interleave(c.ix as u64, c.iy as u64) == m >> s
        };
        let h = &self.cells[hint];
        let s = 2 * (MAX_LEVEL - h.level) as u32;
        let guess = hint as i64 + ((m >> s) as i64 - interleave(h.ix as u64, h.iy as u64) as i64);
        if guess >= lo as i64 && guess < hi as i64 && contains(&self.cells[guess as usize]) {
            return guess as usize;
        }
        let k = lo + self.cells[lo..hi].partition_point(|c| c.morton().1 <= m) - 1;
        debug_assert!(contains(&self.cells[k]));
        k
    }

    /// The parent cells of all patches ([`Self::patch`] for every patch).
    pub fn patch_parents(&self) -> Vec<CellId> {
        use rayon::prelude::*;
        (0..self.n_patches())
            .into_par_iter()
            .map(|p| self.patch(p))
            .collect()
    }

    /// The patch whose parent is the neighbour of the parent of patch `p` at offset `(dx, dy)`
    /// (each -1, 0 or 1) in the same root, if that neighbour is the parent of a patch (its
    /// children are active). `parents` is [`Self::patch_parents`], `code` the
    /// [`morton_code`]`(ix, iy)` of patch `p`'s parent. `None` also where the neighbour patch
    /// exists but the cells between the two patches are not all of the patches' level (the
    /// index arithmetic used here does not find it then): this is a fast path for callers
    /// that fall back to [`Self::find_cell`].
    #[inline]
    pub fn neighbor_patch(
        &self,
        offsets: &[usize],
        parents: &[CellId],
        p: usize,
        code: u64,
        dx: i32,
        dy: i32,
    ) -> Option<usize> {
        const XM: u64 = 0x5555_5555_5555_5555;
        let parent = &parents[p];
        let n = 1i64 << parent.level;
        let (nx, ny) = (parent.ix as i64 + dx as i64, parent.iy as i64 + dy as i64);
        if nx < 0 || ny < 0 || nx >= n || ny >= n {
            return None;
        }
        let c = morton_step(morton_step(code, dx, XM), dy, !XM);
        let q = p as i64 + (c as i64 - code as i64);
        let r = parent.root as usize;
        if q < (offsets[r] / 4) as i64 || q >= (offsets[r + 1] / 4) as i64 {
            return None;
        }
        let other = &parents[q as usize];
        (other.level == parent.level
            && other.ix == nx as u32
            && other.iy == ny as u32
            && other.root == parent.root)
            .then_some(q as usize)
    }

    /// The key of the point with integer root coordinates `(x, y)` in root `r`.
    pub fn point_key(&self, r: u32, x: u64, y: u64) -> PointKey {
        point_key_in(&self.coarse, r, x, y)
    }
    /// Physical coordinates of the point with integer root coordinates `(x, y)` in root `r`.
    pub fn point_coords(&self, r: u32, x: u64, y: u64) -> [f64; 2] {
        let s = SIDE as f64;
        self.coarse
            .map_point(r as usize, x as f64 / s, y as f64 / s)
    }

    /// Key of vertex `(a, b)` (each 0 or 1) of cell `c`.
    pub fn vertex_key(&self, c: &CellId, a: u64, b: u64) -> PointKey {
        let (x, y) = c.sub_point(a, b, 0);
        self.point_key(c.root, x, y)
    }

    /// Boundary id of face `f` of cell `c` ([`INTERIOR`] if the face is not on the domain boundary).
    pub fn face_boundary_id(&self, c: &CellId, f: usize) -> u8 {
        let n = (1u32 << c.level) - 1;
        let on_root_face = match f {
            0 => c.ix == 0,
            1 => c.ix == n,
            2 => c.iy == 0,
            _ => c.iy == n,
        };
        if on_root_face {
            self.coarse.boundary_id(c.root as usize, f)
        } else {
            INTERIOR
        }
    }

    /// Keys of all active vertices.
    pub fn vertex_keys(&self) -> FxHashSet<PointKey> {
        let mut set =
            FxHashSet::with_capacity_and_hasher(self.cells.len() + 64, Default::default());
        for c in &self.cells {
            for b in 0..2 {
                for a in 0..2 {
                    set.insert(self.vertex_key(c, a, b));
                }
            }
        }
        set
    }

    /// Refines the cells with `flags[i] == true`, together with their siblings (patch
    /// structure), plus whatever 2:1 balance requires. Returns the new mesh and the fate of
    /// each old cell.
    ///
    /// # Errors
    /// If a cell would exceed [`MAX_LEVEL`].
    pub fn refine(&self, flags: &[bool]) -> Result<(QuadMesh, Vec<CellFate>)> {
        assert_eq!(flags.len(), self.cells.len());
        // Whole sibling groups.
        let mut refine: Vec<bool> = (0..self.n_patches())
            .flat_map(|p| {
                let any = flags[4 * p..4 * p + 4].iter().any(|&f| f);
                [any; 4]
            })
            .collect();
        let mut mesh = self.clone();
        // The cell list and the fates after all passes are composed through `origin`:
        // for each current cell, the old cell it descends from.
        let mut origin: Vec<usize> = (0..self.cells.len()).collect();
        loop {
            if refine.iter().all(|&r| !r) {
                break;
            }
            let mut cells = Vec::with_capacity(mesh.cells.len() + 3 * refine.len());
            let mut new_origin = Vec::with_capacity(cells.capacity());
            for (i, c) in mesh.cells.iter().enumerate() {
                if refine[i] {
                    if c.level >= MAX_LEVEL {
                        return Err(Error::InvalidParameter {
                            name: "refinement".into(),
                            reason: format!("cell would exceed the maximum level {MAX_LEVEL}"),
                        });
                    }
                    for k in 0..4 {
                        cells.push(c.child(k));
                        new_origin.push(origin[i]);
                    }
                } else {
                    cells.push(*c);
                    new_origin.push(origin[i]);
                }
            }
            mesh.cells = cells;
            origin = new_origin;
            // Children of one cell stay contiguous and in Morton order: no re-sort needed.
            refine = mesh.unbalanced_cells();
        }
        // Fates: an old cell is kept if it maps to exactly one new cell of the same level.
        let mut fates = vec![CellFate::Kept(usize::MAX); self.cells.len()];
        let mut first = vec![usize::MAX; self.cells.len()];
        for (j, &o) in origin.iter().enumerate() {
            if first[o] == usize::MAX {
                first[o] = j;
            }
        }
        for (i, c) in self.cells.iter().enumerate() {
            let j = first[i];
            fates[i] = if mesh.cells[j] == *c {
                CellFate::Kept(j)
            } else {
                CellFate::Refined(j)
            };
        }
        Ok((mesh, fates))
    }

    /// Cells that violate 2:1 balance (a neighbour across an edge is two or more levels finer),
    /// widened to whole sibling groups.
    ///
    /// A cell edge has a much finer neighbour if a vertex lies at one of its quarter points.
    /// Only edges on the patch boundary can (siblings have the same level), and not those where
    /// the neighbour is a patch of the same level. Inside a root the cell across the edge at
    /// the quarter point is found by [`Self::find_cell`]; vertices on root edges, which other
    /// roots see, by their point keys.
    fn unbalanced_cells(&self) -> Vec<bool> {
        use rayon::prelude::*;
        let offsets = self.root_offsets();
        let on_root_edge = |x: u64, y: u64| x == 0 || y == 0 || x == SIDE || y == SIDE;
        let edge_keys: FxHashSet<PointKey> = {
            let keys: Vec<PointKey> = self
                .cells
                .par_iter()
                .flat_map_iter(|c| {
                    let last = (1u32 << c.level) - 1;
                    let touches = c.ix == 0 || c.iy == 0 || c.ix == last || c.iy == last;
                    [(0, 0), (1, 0), (0, 1), (1, 1)]
                        .into_iter()
                        .filter(move |_| touches)
                        .filter_map(move |(a, b)| {
                            let (x, y) = c.sub_point(a, b, 0);
                            on_root_edge(x, y).then(|| self.point_key(c.root, x, y))
                        })
                })
                .collect();
            keys.into_iter().collect()
        };
        // Quarter points of each face of a cell, `(a, b) / 4`.
        const QUARTERS: [[(u64, u64); 2]; 4] = [
            [(0, 1), (0, 3)],
            [(4, 1), (4, 3)],
            [(1, 0), (3, 0)],
            [(1, 4), (3, 4)],
        ];
        // Children on each face of the patch.
        const FACE_CHILDREN: [[usize; 2]; 4] = [[0, 2], [1, 3], [0, 1], [2, 3]];
        const OFFSETS: [(i32, i32); 4] = [(-1, 0), (1, 0), (0, -1), (0, 1)];
        let parents = self.patch_parents();
        let bad: Vec<bool> = (0..self.n_patches())
            .into_par_iter()
            .map(|p| {
                let parent = &parents[p];
                let code = morton_code(parent.ix as u64, parent.iy as u64);
                (0..4).any(|f| {
                    let (dx, dy) = OFFSETS[f];
                    if self
                        .neighbor_patch(&offsets, &parents, p, code, dx, dy)
                        .is_some()
                    {
                        return false;
                    }
                    FACE_CHILDREN[f].iter().any(|&k| {
                        let c = &self.cells[4 * p + k];
                        QUARTERS[f].iter().any(|&(a, b)| {
                            let (x, y) = c.sub_point(a, b, 2);
                            if on_root_edge(x, y) {
                                return edge_keys.contains(&self.point_key(c.root, x, y));
                            }
                            // The unit square across the face next to the quarter point.
                            let (sx, sy) = match f {
                                0 => (x - 1, y),
                                2 => (x, y - 1),
                                _ => (x, y),
                            };
                            let n =
                                &self.cells[self.find_cell(&offsets, c.root, sx, sy, 4 * p + k)];
                            (x | y) & ((1u64 << (SHIFT - n.level as u32)) - 1) == 0
                        })
                    })
                })
            })
            .collect();
        bad.iter().flat_map(|&b| [b; 4]).collect()
    }

    /// Refines the patches with a `refine` flag and coarsens those whose four cells all carry
    /// a `coarsen` flag (and no `refine` flag), never below level `min_level`: the mesh is
    /// rebuilt from the `min_level` mesh by refining every cell that is an ancestor of a
    /// wanted cell. So coarsening a patch happens only where the patch structure and the 2:1
    /// balance allow it — the patch's parent and its three siblings must all become leaves, and
    /// no neighbour may stay two levels finer — and is silently dropped elsewhere.
    ///
    /// # Errors
    /// `min_level` 0 or above [`MAX_LEVEL`]; a cell would exceed [`MAX_LEVEL`].
    pub fn adapt(&self, refine: &[bool], coarsen: &[bool], min_level: u8) -> Result<QuadMesh> {
        assert_eq!(refine.len(), self.cells.len());
        assert_eq!(coarsen.len(), self.cells.len());
        // Cells that must be refined in the new mesh: every proper ancestor of a wanted cell.
        let mut split: FxHashSet<CellId> = FxHashSet::default();
        for p in 0..self.n_patches() {
            let r = refine[4 * p..4 * p + 4].iter().any(|&f| f);
            let c = !r && coarsen[4 * p..4 * p + 4].iter().all(|&f| f);
            let cell = self.cells[4 * p];
            let wanted = if r {
                cell.level + 1
            } else if c && cell.level > min_level {
                cell.level - 1
            } else {
                cell.level
            };
            for k in 0..4 {
                let mut a = self.cells[4 * p + k];
                if a.level >= wanted {
                    while a.level >= wanted && a.level > 0 {
                        a = a.parent();
                    }
                    if a.level >= wanted {
                        continue;
                    }
                }
                loop {
                    if !split.insert(a) || a.level == 0 {
                        break;
                    }
                    a = a.parent();
                }
            }
        }
        let mut mesh = QuadMesh::new(self.coarse.clone(), min_level)?;
        loop {
            let flags: Vec<bool> = mesh.cells.iter().map(|c| split.contains(c)).collect();
            if !flags.iter().any(|&f| f) {
                return Ok(mesh);
            }
            mesh = mesh.refine(&flags)?.0;
        }
    }

    /// Checks the invariants: sorted, patch structure, 2:1 balance. Used by tests.
    pub fn check_invariants(&self) -> std::result::Result<(), String> {
        if self.cells.len() % 4 != 0 {
            return Err("number of cells is not a multiple of 4".into());
        }
        for w in self.cells.windows(2) {
            if w[0].morton() >= w[1].morton() {
                return Err(format!("cells out of order: {:?} {:?}", w[0], w[1]));
            }
        }
        for p in 0..self.n_patches() {
            let parent = self.cells[4 * p].parent();
            for k in 0..4 {
                if self.cells[4 * p + k] != parent.child(k) {
                    return Err(format!("patch {p} is not a sibling group"));
                }
            }
        }
        if self.unbalanced_cells().iter().any(|&b| b) {
            return Err("2:1 balance violated".into());
        }
        Ok(())
    }

    /// Minimum and maximum level of the active cells.
    pub fn level_range(&self) -> (u8, u8) {
        let lo = self.cells.iter().map(|c| c.level).min().unwrap_or(0);
        let hi = self.cells.iter().map(|c| c.level).max().unwrap_or(0);
        (lo, hi)
    }

    /// The four vertex coordinates of cell `i` (lexicographic order).
    pub fn cell_vertices(&self, i: usize) -> [[f64; 2]; 4] {
        let c = &self.cells[i];
        [(0, 0), (1, 0), (0, 1), (1, 1)].map(|(a, b)| {
            let (x, y) = c.sub_point(a, b, 0);
            self.point_coords(c.root, x, y)
        })
    }

    /// Diameter of cell `i` (longer diagonal of its vertex quadrilateral).
    pub fn cell_diameter(&self, i: usize) -> f64 {
        let v = self.cell_vertices(i);
        let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
        d(v[0], v[3]).max(d(v[1], v[2]))
    }

    /// Smallest cell diameter.
    pub fn h_min(&self) -> f64 {
        (0..self.cells.len())
            .map(|i| self.cell_diameter(i))
            .fold(f64::INFINITY, f64::min)
    }

    /// Largest cell diameter.
    pub fn h_max(&self) -> f64 {
        (0..self.cells.len())
            .map(|i| self.cell_diameter(i))
            .fold(0.0, f64::max)
    }
}

#[cfg(test)]
mod tests {
    use super::super::coarse;
    use super::*;

    fn unit() -> Arc<CoarseMesh> {
        Arc::new(coarse::rectangle([0.0, 0.0], [1.0, 1.0], 2, 1).unwrap())
    }

    #[test]
    fn global_refinement_has_patches() {
        let m = QuadMesh::new(unit(), 2).unwrap();
        assert_eq!(m.n_active_cells(), 2 * 16);
        m.check_invariants().unwrap();
        // Vertices: 9 x 5 grid.
        assert_eq!(m.vertex_keys().len(), 9 * 5);
    }

    #[test]
    fn local_refinement_keeps_balance() {
        let mut m = QuadMesh::new(unit(), 1).unwrap();
        // Refine repeatedly at the corner (0,0): the balance closure must kick in.
        for _ in 0..5 {
            let flags: Vec<bool> = (0..m.n_active_cells())
                .map(|i| {
                    let v = m.cell_vertices(i);
                    v[0][0] < 1e-12 && v[0][1] < 1e-12
                })
                .collect();
            let (m2, fates) = m.refine(&flags).unwrap();
            m2.check_invariants().unwrap();
            // Refined cells map to their children.
            for (i, f) in fates.iter().enumerate() {
                match *f {
                    CellFate::Kept(j) => assert_eq!(m2.cells()[j], m.cells()[i]),
                    CellFate::Refined(j) => assert_eq!(m2.cells()[j].parent(), m.cells()[i]),
                    CellFate::Coarsened(_) => unreachable!(),
                }
            }
            m = m2;
        }
        let (lo, hi) = m.level_range();
        assert_eq!(hi, 6);
        assert!(lo <= 3, "the far corner should stay coarse, got level {lo}");
    }

    #[test]
    fn adapt_refines_coarsens_and_keeps_the_rest() {
        let m = QuadMesh::new(unit(), 3).unwrap();
        let n = m.n_active_cells();
        let none = vec![false; n];
        let all = vec![true; n];
        // Nothing flagged: the same mesh.
        assert_eq!(m.adapt(&none, &none, 1).unwrap().cells(), m.cells());
        // Everything coarsened: one level less; never below min_level.
        let c = m.adapt(&none, &all, 1).unwrap();
        assert_eq!(c.cells(), QuadMesh::new(unit(), 2).unwrap().cells());
        let c = m.adapt(&none, &all, 3).unwrap();
        assert_eq!(c.cells(), m.cells());
        // Refinement flags: as `refine`.
        let corner: Vec<bool> = (0..n)
            .map(|i| {
                let v = m.cell_vertices(i);
                v[0][0] < 1e-12 && v[0][1] < 1e-12
            })
            .collect();
        assert_eq!(
            m.adapt(&corner, &none, 1).unwrap().cells(),
            m.refine(&corner).unwrap().0.cells()
        );
        // Refine at one corner, coarsen the right half (x > 0.5 is the second root): the
        // right half drops to level 2, the corner goes to level 4, balance holds.
        let right: Vec<bool> = (0..n).map(|i| m.cell_vertices(i)[0][0] >= 0.5).collect();
        let a = m.adapt(&corner, &right, 1).unwrap();
        a.check_invariants().unwrap();
        for (i, cell) in a.cells().iter().enumerate() {
            let x = a.cell_vertices(i)[0][0];
            if x >= 0.5 {
                assert_eq!(cell.level, 2, "cell {i} at x = {x}");
            }
        }
        assert_eq!(a.level_range().1, 4);
        // A coarsening flag on part of a patch group is dropped (patch structure).
        let one: Vec<bool> = (0..n).map(|i| i < 4).collect();
        assert_eq!(m.adapt(&none, &one, 1).unwrap().cells(), m.cells());
    }

    #[test]
    fn keys_agree_across_roots() {
        // The shared edge x = 0.5 between the two roots must give one vertex per point.
        let m = QuadMesh::new(unit(), 3).unwrap();
        assert_eq!(m.vertex_keys().len(), 17 * 9);
    }

    #[test]
    fn morton_order_of_children() {
        let c = CellId {
            root: 0,
            level: 3,
            ix: 5,
            iy: 2,
        };
        let kids: Vec<_> = (0..4).map(|k| c.child(k).morton()).collect();
        assert!(kids.windows(2).all(|w| w[0] < w[1]));
        assert_eq!(c.child(3).child_index(), 3);
    }
}
