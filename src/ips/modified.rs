//! Locally modified patches: the interface resolved by the edges of eight triangles
//! (DESIGN §2.6; the locally modified parametric finite elements of Frei & Richter, SIAM J.
//! Numer. Anal. 52 (2014) 2315–2334, here on the Q1 patches of this code).
//!
//! # Why
//! On a cut patch the Q1 functions of the four cells cannot have a kink inside a cell. The
//! deformation equation of the solid, `s_d (v·∇u − v, ψ)_S`, forces `v = 0` on the solid part
//! of a cut cell, and a bilinear function that vanishes on a set of positive area vanishes on
//! the whole cell: the fluid then flows around the hull of the cut cells (measured on fsi-1:
//! a bar 25 % too thick on three levels, drag +2 %, `docs/results/fsi1_analysis.md`).
//!
//! # What
//! A patch the interface crosses once (two crossings of its boundary, on two different patch
//! edges) keeps its nine nodes and its dofs, but the nodes move: the midpoints of the two
//! crossed edges slide along their edges onto the crossings, and the centre moves onto the
//! interface when the interface passes near it (or cuts the patch between opposite edges).
//! The four cells are split into two triangles each, and the element on the patch is P1 on
//! these eight triangles, every triangle in one phase (decided at its centroid). The interface
//! is then a polyline of triangle edges through nodes: `v = 0` holds on it exactly, and the
//! fluid velocity is free up to it.
//!
//! The configurations (patch edges numbered bottom 0, right 1, top 2, left 3):
//! * **opposite** edges crossed: both midpoints onto the crossings, the centre onto the
//!   interface along the line through the other two midpoints;
//! * **adjacent** edges crossed (a corner cut off): both midpoints onto the crossings; if the
//!   interface passes within 0.2 diagonals of the centre, the centre moves onto it along the
//!   diagonal from the cut-off corner and the corner cell is split through corner and centre,
//!   else the centre stays and the corner cell is split along the interface.
//!
//! Crossings are located by bisection of `χ_s` along a straight path, with the deformation
//! that decides the affiliation interpolated by the unmodified Q1 functions (the frozen state
//! of the geometric fixed point). A crossing is kept at least [`MIN_FRACTION`] of a cell edge
//! away from the vertices, so no triangle degenerates (this moves the discrete interface by at
//! most that fraction of a cell where it passes close to a vertex). A crossed edge on the
//! domain boundary is modified only where the boundary is marked sliding (the cylinder under
//! the bar's root in fsi-1, `FsiParams::sliding_ids`): its midpoint slides along the circle
//! through the edge's three nodes, and the phase there is that of the closure of `Ŝ` (the
//! base lies on `∂Ŝ`). Every other case — more crossings, two on one edge, a crossed edge on
//! another boundary, hanging nodes, a triangle that would be inverted or would contain points
//! of both phases — keeps the unmodified patch and its subdivided cut rule
//! ([`super::affiliation::cut_quadrature`]).
//!
//! Neighbouring patches share the moved midpoint of their common edge: [`modified_patches`]
//! computes it from the edge alone (canonical orientation, bitwise equal from both sides) and
//! drops a modification whose moved node is not moved identically by every patch containing it.

use crate::fe::element::{FeQ, CHILD_NODES, FACE_NODES, N_NODES};
use crate::fe::DofHandler;
use crate::ips::affiliation::initial_point;
use crate::ips::ReferenceSolid;
use rayon::prelude::*;

/// Smallest distance of a moved node from a vertex, as a fraction of a cell edge.
pub const MIN_FRACTION: f64 = 0.04;

/// The boundary of a patch as a loop of local nodes, counterclockwise from node 0; loop
/// sub-edges `2e` and `2e + 1` form patch edge `e` (bottom, right, top, left).
const LOOP: [usize; 8] = [0, 1, 2, 5, 8, 7, 6, 3];
/// Midpoint node of patch edge `e`.
const EDGE_MID: [usize; 4] = [1, 5, 7, 3];
/// The vertex shared by patch edges `e` and `e + 1 (mod 4)`.
const CORNER: [usize; 4] = [2, 8, 6, 0];
/// Bisection steps (the crossing to 2^-50 of the path length).
const BISECTION_STEPS: usize = 50;

/// Where a moved node is put on its edge (or, the centre, on its path).
///
/// The moved node carries its own value `u_k` of the deformation; the P1 field on the eight
/// triangles then interpolates between it and the unmoved vertices. Its own initial point
/// `x_k − u_k` lies on `∂Ŝ` only if the position was found with that value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum CrossingRule {
    /// Where the unmodified Q1 interpolation of the frozen `u` changes phase (along the
    /// crossed half-edge: linear between the vertex's and the unmoved midpoint's values). The
    /// node's own initial point then misses `∂Ŝ` by the interpolant's change between the
    /// unmoved and the moved position, `O(h |∇u|)`: zero for a rigid motion, up to 0.1–0.3 h in
    /// a compressed contact (`StepRow::interface_offset_max` of the falling ball).
    #[default]
    Interpolated,
    /// Where the node's own value puts its initial point on `∂Ŝ`: `x − u_k ∈ ∂Ŝ` along the
    /// crossed half-edge (the centre: along its path). At the geometric fixed point this is
    /// the interface of the discrete P1 field itself, and every vertex of the discrete
    /// interface is the image of a point of `∂Ŝ`. Where the node's value has no such point on
    /// the half-edge (both ends on one side: in a compressed contact the node's value can map
    /// the whole half-edge into `Ŝ`), the node goes to the end whose initial point is nearest
    /// to `∂Ŝ` (kept [`MIN_FRACTION`] from the vertex): continuous in `u_k`, since the crossing
    /// leaves the half-edge through that end.
    NodeValue,
}

impl std::str::FromStr for CrossingRule {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "interpolated" => Ok(Self::Interpolated),
            "node-value" => Ok(Self::NodeValue),
            _ => Err(format!("expected interpolated or node-value, got '{s}'")),
        }
    }
}

/// The spelling [`CrossingRule::from_str`](std::str::FromStr) reads (the CLI's defaults).
impl std::fmt::Display for CrossingRule {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Interpolated => "interpolated",
            Self::NodeValue => "node-value",
        })
    }
}

/// One triangle of a modified patch.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Triangle {
    /// Local patch nodes, counterclockwise.
    pub nodes: [usize; 3],
    /// The patch cell (0..4) it lies in: its nodes are among [`CHILD_NODES`]`[cell]`.
    pub cell: usize,
    /// Whether it is solid.
    pub solid: bool,
}

/// A locally modified patch: moved node positions and eight single-phase triangles.
#[derive(Clone, Debug, PartialEq)]
pub struct ModifiedPatch {
    /// Physical positions of the nine nodes after the modification.
    pub nodes: [[f64; 2]; N_NODES],
    /// Which nodes moved.
    pub moved: [bool; N_NODES],
    /// The eight triangles, two per cell.
    pub triangles: [Triangle; 8],
    /// Whether the triangles resolve the interface (each in one phase, [`Triangle::solid`]).
    /// `false`: a patch whose own cut is not resolved but whose neighbours moved nodes of its
    /// edges; it takes their positions to stay conforming, and its phases are decided per
    /// quadrature point of a subdivided triangle rule (`Triangle::solid` meaningless).
    pub resolved: bool,
}

impl ModifiedPatch {
    /// Area of the solid triangles.
    pub fn solid_area(&self) -> f64 {
        self.triangles
            .iter()
            .filter(|t| t.solid)
            .map(|t| triangle_area(t.nodes.map(|k| self.nodes[k])))
            .sum()
    }
}

/// Reference coordinates of local node `k`.
fn reference(k: usize) -> [f64; 2] {
    [(k % 3) as f64 * 0.5, (k / 3) as f64 * 0.5]
}

/// Signed area of the triangle `p` (positive if counter-clockwise).
pub fn triangle_area(p: [[f64; 2]; 3]) -> f64 {
    0.5 * ((p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]))
}

/// The boundary curve through a patch edge's vertex `a`, midpoint `m` and other vertex `b`, as
/// the map `s ↦ x(s)` from `a` (`s = 0`) to `m` (`s = 1`): the arc of the circle through the
/// three points (the cylinder's nodes lie on it), or the straight segment if they are
/// collinear.
fn boundary_curve(a: [f64; 2], m: [f64; 2], b: [f64; 2]) -> impl Fn(f64) -> [f64; 2] {
    let (d1, d2) = ([m[0] - a[0], m[1] - a[1]], [b[0] - a[0], b[1] - a[1]]);
    let cross = d1[0] * d2[1] - d1[1] * d2[0];
    let scale = (d2[0] * d2[0] + d2[1] * d2[1]).max(f64::MIN_POSITIVE);
    // Circumcentre relative to `a`.
    let circle = (cross.abs() > 1e-10 * scale).then(|| {
        let (n1, n2) = (d1[0] * d1[0] + d1[1] * d1[1], d2[0] * d2[0] + d2[1] * d2[1]);
        let c = [
            a[0] + (d2[1] * n1 - d1[1] * n2) / (2.0 * cross),
            a[1] + (d1[0] * n2 - d2[0] * n1) / (2.0 * cross),
        ];
        let r = (a[0] - c[0]).hypot(a[1] - c[1]);
        let ta = (a[1] - c[1]).atan2(a[0] - c[0]);
        let mut dt = (m[1] - c[1]).atan2(m[0] - c[0]) - ta;
        if dt > std::f64::consts::PI {
            dt -= 2.0 * std::f64::consts::PI;
        } else if dt < -std::f64::consts::PI {
            dt += 2.0 * std::f64::consts::PI;
        }
        (c, r, ta, dt)
    });
    move |s: f64| match circle {
        Some((c, r, ta, dt)) => {
            let t = ta + s * dt;
            [c[0] + r * t.cos(), c[1] + r * t.sin()]
        }
        None => [a[0] + s * d1[0], a[1] + s * d1[1]],
    }
}

/// Gradients of the three barycentric coordinates of the triangle `p` (the P1 functions of a
/// modified patch's triangle; constant on it).
pub fn barycentric_gradients(p: [[f64; 2]; 3]) -> [[f64; 2]; 3] {
    let det = 2.0 * triangle_area(p);
    std::array::from_fn(|i| {
        let (b, c) = (p[(i + 1) % 3], p[(i + 2) % 3]);
        [(b[1] - c[1]) / det, (c[0] - b[0]) / det]
    })
}

/// The crossing parameter in `[0, 1]` of a phase change along a path, by bisection:
/// `same(t)` tells whether the point at `t` has the phase of the start.
fn bisect(same: impl Fn(f64) -> bool) -> f64 {
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..BISECTION_STEPS {
        let mid = 0.5 * (lo + hi);
        if same(mid) {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// The parameter in `[0, 1]` where the signed distance `d` changes sign (bisection), or, if
/// `d(0)` and `d(1)` have the same sign, the end where `|d|` is smaller: continuous in the data
/// as the zero leaves the interval through that end ([`CrossingRule::NodeValue`]).
fn zero_or_nearest_end(d: impl Fn(f64) -> f64) -> f64 {
    let (d0, d1) = (d(0.0), d(1.0));
    if (d0 < 0.0) != (d1 < 0.0) {
        bisect(|t| (d(t) < 0.0) == (d0 < 0.0))
    } else if d0.abs() <= d1.abs() {
        0.0
    } else {
        1.0
    }
}

/// Largest interior angle (radians) of a triangle.
fn max_angle(p: [[f64; 2]; 3]) -> f64 {
    let mut m = 0.0f64;
    for i in 0..3 {
        let (a, b, c) = (p[i], p[(i + 1) % 3], p[(i + 2) % 3]);
        let (u, v) = ([b[0] - a[0], b[1] - a[1]], [c[0] - a[0], c[1] - a[1]]);
        let cos = (u[0] * v[0] + u[1] * v[1]) / (u[0].hypot(u[1]) * v[0].hypot(v[1]));
        m = m.max(cos.clamp(-1.0, 1.0).acos());
    }
    m
}

/// The patch data the modification needs.
struct Local<'a> {
    solid: &'a dyn ReferenceSolid,
    nodes: &'a [[f64; 2]; N_NODES],
    /// `[u_x (9), u_y (9)]`.
    u: &'a [f64],
    /// Patch edges (bottom, right, top, left) on a domain boundary whose midpoint may slide
    /// along it ([`modify_patch`]).
    sliding: [bool; 4],
    /// Distance below which a boundary point counts as on `∂Ŝ` (a fraction of the patch size).
    closed_tol: f64,
    /// How the moved nodes are placed.
    rule: CrossingRule,
}

impl<'a> Local<'a> {
    /// The data of one patch (`sliding` per node, as [`modify_patch`] takes it).
    fn new(
        solid: &'a dyn ReferenceSolid,
        nodes: &'a [[f64; 2]; N_NODES],
        u: &'a [f64],
        sliding: &[bool; N_NODES],
        rule: CrossingRule,
    ) -> Self {
        let size = (nodes[8][0] - nodes[0][0]).hypot(nodes[8][1] - nodes[0][1]);
        Local {
            solid,
            nodes,
            u,
            sliding: EDGE_MID.map(|k| sliding[k]),
            closed_tol: 1e-9 * size,
            rule,
        }
    }

    /// `χ_s` of the initial point `x0` of a point at reference coordinates `r`: on a sliding
    /// boundary edge the closure of `Ŝ` decides (the bar's base on the cylinder is on `∂Ŝ`:
    /// the reference solid is the rectangle minus the disk, so the open set would make the
    /// whole circle fluid), elsewhere `Ŝ` itself.
    fn phase(&self, r: [f64; 2], x0: [f64; 2]) -> bool {
        let on_sliding = (0..4).any(|e| {
            self.sliding[e]
                && match e {
                    0 => r[1] == 0.0,
                    1 => r[0] == 1.0,
                    2 => r[1] == 1.0,
                    _ => r[0] == 0.0,
                }
        });
        if on_sliding {
            self.solid.signed_distance(x0) <= self.closed_tol
        } else {
            self.solid.contains(x0)
        }
    }

    fn node_solid(&self, k: usize) -> bool {
        let x0 = initial_point(self.nodes[k], [self.u[k], self.u[9 + k]]);
        self.phase(reference(k), x0)
    }

    /// Position and `χ_s` at reference point `r` (unmodified Q1 interpolation).
    fn at(&self, r: [f64; 2]) -> ([f64; 2], bool) {
        let (val, _) = FeQ::Q1.shape(r);
        let (mut x, mut u) = ([0.0; 2], [0.0; 2]);
        for k in 0..N_NODES {
            for a in 0..2 {
                x[a] += self.nodes[k][a] * val[k];
            }
            u[0] += self.u[k] * val[k];
            u[1] += self.u[9 + k] * val[k];
        }
        (x, self.phase(r, initial_point(x, u)))
    }

    /// The crossing on the boundary sub-edge between the vertex `vertex` and the midpoint
    /// `mid` of a sliding patch edge (phases differ), on the circle through the edge's
    /// three nodes (a straight line if they are collinear): the nodes lie on the domain's
    /// boundary, so the moved midpoint stays on it. Kept [`MIN_FRACTION`] of the sub-edge's
    /// parameter away from the vertex. Returns the physical point and its reference
    /// coordinates (on the reference sub-edge, at the same parameter).
    fn boundary_crossing(&self, vertex: usize, mid: usize) -> ([f64; 2], [f64; 2]) {
        let far = {
            // The edge's other vertex: the loop neighbours of the midpoint.
            let i = LOOP.iter().position(|&k| k == mid).unwrap_or(0);
            let (a, b) = (LOOP[(i + 7) % 8], LOOP[(i + 1) % 8]);
            if a == vertex {
                b
            } else {
                a
            }
        };
        let (xv, xm, xf) = (self.nodes[vertex], self.nodes[mid], self.nodes[far]);
        let curve = boundary_curve(xv, xm, xf);
        let (uv, um) = (
            [self.u[vertex], self.u[9 + vertex]],
            [self.u[mid], self.u[9 + mid]],
        );
        let (rv, rm) = (reference(vertex), reference(mid));
        let at = |s: f64| {
            let x = curve(s);
            let u = [uv[0] + s * (um[0] - uv[0]), uv[1] + s * (um[1] - uv[1])];
            let r = [rv[0] + s * (rm[0] - rv[0]), rv[1] + s * (rm[1] - rv[1])];
            (x, r, self.phase(r, initial_point(x, u)))
        };
        let s0 = at(0.0).2;
        let s = bisect(|t| at(t).2 == s0).clamp(MIN_FRACTION, 1.0);
        let (x, r, _) = at(s);
        (x, r)
    }

    /// The crossing on the cell edge between local nodes `a` and `b` (phases differ), kept
    /// [`MIN_FRACTION`] away from `vertex`. Computed from the edge alone in a canonical
    /// orientation, so both patches sharing the edge get the same bits. Returns the physical
    /// point and its reference coordinates in this patch.
    fn edge_crossing(&self, a: usize, b: usize, vertex: usize) -> ([f64; 2], [f64; 2]) {
        let (xa, xb) = (self.nodes[a], self.nodes[b]);
        let (p, q) = if (xa[0], xa[1]) <= (xb[0], xb[1]) {
            (a, b)
        } else {
            (b, a)
        };
        let (xp, xq) = (self.nodes[p], self.nodes[q]);
        let (up, uq) = ([self.u[p], self.u[9 + p]], [self.u[q], self.u[9 + q]]);
        let point = |s: f64| [xp[0] + s * (xq[0] - xp[0]), xp[1] + s * (xq[1] - xp[1])];
        let solid_at = |s: f64| {
            let u = [up[0] + s * (uq[0] - up[0]), up[1] + s * (uq[1] - up[1])];
            self.solid.contains(initial_point(point(s), u))
        };
        // The moved node's own value (`CrossingRule::NodeValue`): the node of the two that is
        // not the vertex.
        let own = if vertex == p { uq } else { up };
        let own_distance = |s: f64| self.solid.signed_distance(initial_point(point(s), own));
        let mut s = if self.rule == CrossingRule::NodeValue {
            zero_or_nearest_end(own_distance)
        } else {
            let s0 = solid_at(0.0);
            bisect(|t| solid_at(t) == s0)
        };
        if vertex == p {
            s = s.max(MIN_FRACTION);
        } else {
            s = s.min(1.0 - MIN_FRACTION);
        }
        let x = [xp[0] + s * (xq[0] - xp[0]), xp[1] + s * (xq[1] - xp[1])];
        let (rp, rq) = (reference(p), reference(q));
        let r = [rp[0] + s * (rq[0] - rp[0]), rp[1] + s * (rq[1] - rp[1])];
        (x, r)
    }

    /// The current position `x` (and its reference coordinates) of the reference solid's corner
    /// `x − u(x) = ĉ` in this patch, kept half [`MIN_FRACTION`] (in reference coordinates)
    /// inside it: `Some(None)` if no corner lies in it, `None` (the patch cannot be modified)
    /// if two do.
    fn corner_in_patch(&self) -> Option<Option<([f64; 2], [f64; 2])>> {
        let mut found = None;
        for c in self.solid.corners() {
            // x = ĉ + u(x), started at ĉ; u varies little over a patch. The iterates may lie
            // outside the patch — ĉ itself does when the deformation has carried the corner
            // across a patch edge — so they are located by the map's extension (up to a patch
            // width outside, `u` taken at the nearest point of the patch), and only the last
            // one has to lie in the patch. (With the iteration confined to the patch, a corner
            // that had moved into another patch than ĉ's was found by neither: measured on
            // fsi-1 level 6, where the bar's lower tip corner crosses the patch-vertex row
            // y = 0.190625 and the frozen solves alternated between the resolved corner and
            // the corner cut off along the patch diagonal, u_y(A) 7.1e-4 and 2.1e-4.)
            let mut x = c;
            let mut r = None;
            for _ in 0..8 {
                r = crate::fe::values::inverse_map_within(FeQ::Q1, self.nodes, x, 1.0);
                let Some(rr) = r else { break };
                let (val, _) = FeQ::Q1.shape([rr[0].clamp(0.0, 1.0), rr[1].clamp(0.0, 1.0)]);
                let mut u = [0.0; 2];
                for k in 0..N_NODES {
                    u[0] += self.u[k] * val[k];
                    u[1] += self.u[9 + k] * val[k];
                }
                x = [c[0] + u[0], c[1] + u[1]];
            }
            let Some(r) = r else { continue };
            if !r.iter().all(|&t| (-1e-10..=1.0 + 1e-10).contains(&t)) {
                continue;
            }
            if found.is_some() {
                return None;
            }
            // Kept as far from the patch boundary as the crossings are from the vertices
            // (an O(MIN_FRACTION · h) move of the corner), so that the corner cell does not
            // degenerate as the corner passes from one patch into the next.
            let margin = 0.5 * MIN_FRACTION;
            let r = r.map(|t| t.clamp(margin, 1.0 - margin));
            found = Some((self.at(r).0, r));
        }
        Some(found)
    }

    /// The parameter on the reference path `from → to` where the moved centre goes: the
    /// interpolated crossing `t` ([`Self::path_crossing`]), or with
    /// [`CrossingRule::NodeValue`] where the centre's own value puts its initial point on `∂Ŝ`
    /// (the path's end nearest to that if no point of it does).
    fn centre_crossing(&self, t: f64, from: [f64; 2], to: [f64; 2]) -> f64 {
        if self.rule != CrossingRule::NodeValue {
            return t;
        }
        let own = [self.u[4], self.u[9 + 4]];
        let distance = |t: f64| {
            let r = [
                from[0] + t * (to[0] - from[0]),
                from[1] + t * (to[1] - from[1]),
            ];
            self.solid.signed_distance(initial_point(self.at(r).0, own))
        };
        zero_or_nearest_end(distance)
    }

    /// The centre node moved to parameter `t` of the reference path `from → to` (kept half
    /// [`MIN_FRACTION`] from its ends): physical point and reference coordinates.
    fn move_centre(&self, t: f64, from: [f64; 2], to: [f64; 2]) -> ([f64; 2], [f64; 2]) {
        let t = t.clamp(0.5 * MIN_FRACTION, 1.0 - 0.5 * MIN_FRACTION);
        let r = [
            from[0] + t * (to[0] - from[0]),
            from[1] + t * (to[1] - from[1]),
        ];
        (self.at(r).0, r)
    }

    /// The crossing on the patch edge whose midpoint is `mid`, if the interface crosses the
    /// edge once (on one of its two halves): the moved midpoint's physical point and reference
    /// coordinates, as [`modify_patch`] computes it (on the boundary curve if `sliding`).
    fn midpoint_crossing(&self, mid: usize, sliding: bool) -> Option<([f64; 2], [f64; 2])> {
        let i = LOOP.iter().position(|&l| l == mid)?;
        let (a, b) = (LOOP[(i + 7) % 8], LOOP[(i + 1) % 8]);
        let (pa, pm, pb) = (self.node_solid(a), self.node_solid(mid), self.node_solid(b));
        let vertex = match (pa != pm, pm != pb) {
            (true, false) => a,
            (false, true) => b,
            _ => return None,
        };
        Some(if sliding {
            self.boundary_crossing(vertex, mid)
        } else {
            self.edge_crossing(mid, vertex, vertex)
        })
    }

    /// The crossing of `χ_s` on the straight reference path `from → to` as a path parameter,
    /// or `None` if both ends are in the same phase.
    fn path_crossing(&self, from: [f64; 2], to: [f64; 2]) -> Option<f64> {
        let point = |t: f64| {
            [
                from[0] + t * (to[0] - from[0]),
                from[1] + t * (to[1] - from[1]),
            ]
        };
        let s0 = self.at(from).1;
        if self.at(to).1 == s0 {
            return None;
        }
        Some(bisect(|t| self.at(point(t)).1 == s0))
    }
}

/// The locally modified version of one patch, or `None` if the interface does not cross it
/// in one of the configurations of the [module documentation](self).
///
/// `nodes` are the nine node positions, `u = [u_x (9), u_y (9)]` the deformation that decides
/// the affiliation, `fixed[k]` forbids moving node `k` (domain boundary nodes) unless
/// `sliding[k]`: the midpoint of a patch edge on a boundary along which it may slide (the
/// cylinder under the bar's root in fsi-1, where `u = v = 0`, so the Dirichlet values do not
/// change with the position). On a sliding edge the phase is that of the closure of `Ŝ` (the
/// base of the bar lies on `∂Ŝ`), and the crossing is located on the circle through the edge's
/// three nodes, so the moved midpoint stays on the boundary.
pub fn modify_patch(
    solid: &dyn ReferenceSolid,
    nodes: &[[f64; 2]; N_NODES],
    u: &[f64],
    fixed: &[bool; N_NODES],
    sliding: &[bool; N_NODES],
    rule: CrossingRule,
) -> Option<ModifiedPatch> {
    let loc = Local::new(solid, nodes, u, sliding, rule);
    let phase: [bool; N_NODES] = std::array::from_fn(|k| loc.node_solid(k));
    if phase.iter().all(|&p| p == phase[0]) {
        return None;
    }
    // Phase changes along the boundary loop.
    let changes: Vec<usize> = (0..8)
        .filter(|&i| phase[LOOP[i]] != phase[LOOP[(i + 1) % 8]])
        .collect();
    if changes.len() != 2 {
        return None;
    }
    let (e1, e2) = (changes[0] / 2, changes[1] / 2);
    if e1 == e2 {
        return None;
    }
    let mut pos = *nodes;
    let mut refs: [[f64; 2]; N_NODES] = std::array::from_fn(reference);
    let mut moved = [false; N_NODES];
    for &i in &changes {
        let e = i / 2;
        let mid = EDGE_MID[e];
        if fixed[mid] && !sliding[mid] {
            return None;
        }
        let (a, b) = (LOOP[i], LOOP[(i + 1) % 8]);
        let vertex = if a == mid { b } else { a };
        let (x, r) = if sliding[mid] {
            loc.boundary_crossing(vertex, mid)
        } else {
            loc.edge_crossing(a, b, vertex)
        };
        pos[mid] = x;
        refs[mid] = r;
        moved[mid] = true;
    }
    // The centre and the forced diagonals: `forced[cell] = Some(d)` with `d` the pair of
    // opposite cell nodes the split must use.
    let mut forced: [Option<(usize, usize)>; 4] = [None; 4];
    // A corner of the reference solid whose current position lies in the patch (at most
    // one, away from the patch boundary): only the corner configuration can take it.
    let solid_corner = loc.corner_in_patch()?;
    if (e1 + 2) % 4 == e2 {
        if solid_corner.is_some() {
            return None;
        }
        // Opposite edges: the centre onto the interface between the other two midpoints.
        let (from, to) = (
            reference(EDGE_MID[(e1 + 1) % 4]),
            reference(EDGE_MID[(e1 + 3) % 4]),
        );
        let t = loc.path_crossing(from, to)?;
        let (x, r) = loc.move_centre(loc.centre_crossing(t, from, to), from, to);
        pos[4] = x;
        refs[4] = r;
        moved[4] = true;
    } else {
        // Adjacent edges: the corner between them is cut off.
        let e = if (e1 + 1) % 4 == e2 { e1 } else { e2 };
        let corner = CORNER[e];
        let opposite = 8 - corner;
        let cell = CHILD_NODES.iter().position(|c| c.contains(&corner))?;
        let (from, to) = (reference(corner), reference(opposite));
        let t = loc.path_crossing(from, to)?;
        if let Some((x, r)) = solid_corner {
            // A corner of the solid: the centre onto it, the interface crossing → corner →
            // crossing resolved exactly.
            pos[4] = x;
            refs[4] = r;
            moved[4] = true;
            forced[cell] = Some((corner, 4));
        } else if t >= 0.3 {
            let (x, r) = loc.move_centre(loc.centre_crossing(t, from, to), from, to);
            pos[4] = x;
            refs[4] = r;
            moved[4] = true;
            forced[cell] = Some((corner, 4));
        } else {
            let mids: Vec<usize> = CHILD_NODES[cell]
                .iter()
                .copied()
                .filter(|&k| k != corner && k != 4)
                .collect();
            forced[cell] = Some((mids[0], mids[1]));
        }
    }
    let cells = triangulate(&pos, nodes, &forced)?;
    let mut triangles = Vec::with_capacity(8);
    for (tri, cell) in cells {
        // Unmoved vertices lie off the interface and decide the phase (they must agree); a
        // triangle with all vertices on the interface takes the phase of its centroid.
        let mut fixed_phase = tri.iter().filter(|&&k| !moved[k]).map(|&k| phase[k]);
        let solid = match fixed_phase.next() {
            Some(p) => {
                if fixed_phase.any(|q| q != p) {
                    return None;
                }
                p
            }
            None => {
                let r = [
                    (refs[tri[0]][0] + refs[tri[1]][0] + refs[tri[2]][0]) / 3.0,
                    (refs[tri[0]][1] + refs[tri[1]][1] + refs[tri[2]][1]) / 3.0,
                ];
                loc.at(r).1
            }
        };
        triangles.push(Triangle {
            nodes: tri,
            cell,
            solid,
        });
    }
    Some(ModifiedPatch {
        nodes: pos,
        moved,
        triangles: triangles.try_into().ok()?,
        resolved: true,
    })
}

/// The modified patch `m` of a patch (`nodes`, `sliding` as in [`modify_patch`]) re-shaped
/// for the deformation `u`: its configuration (which nodes move and how, the triangles and
/// their phases) kept, its moved nodes onto the interface of `u` — each moved midpoint onto
/// the crossing of its patch edge, a moved centre onto the crossing of its path (the line
/// between the other two midpoints, or the diagonal from the cut-off corner) or onto the
/// solid's corner — computed as [`modify_patch`] computes them, so that at the deformation
/// the patch was modified for the positions are the same to the bit, and a midpoint shared
/// with a neighbour moves identically in both. `None` if the configuration cannot be kept (an
/// edge not crossed once, a path not crossed, a triangle degenerate or inverted).
///
/// The positions are continuous in `u` (the thresholds of [`modify_patch`]'s choices — the
/// centre moved or not, the diagonal of each cell — are not re-evaluated), so the residual on
/// the patch is a smooth function of its 18 deformation coefficients: the shape derivative
/// of the Jacobian (`FullyEulerian::shape_derivative`) differentiates it.
pub fn reshape_patch(
    solid: &dyn ReferenceSolid,
    nodes: &[[f64; 2]; N_NODES],
    u: &[f64],
    sliding: &[bool; N_NODES],
    m: &ModifiedPatch,
    rule: CrossingRule,
) -> Option<ModifiedPatch> {
    let loc = Local::new(solid, nodes, u, sliding, rule);
    let mut pos = m.nodes;
    let mut edges = Vec::with_capacity(2);
    for (e, &mid) in EDGE_MID.iter().enumerate() {
        if m.moved[mid] {
            pos[mid] = loc.midpoint_crossing(mid, sliding[mid])?.0;
            edges.push(e);
        }
    }
    if m.moved[4] {
        // Only resolved patches move their centre.
        let &[e1, e2] = edges.as_slice() else {
            return None;
        };
        let solid_corner = loc.corner_in_patch()?;
        pos[4] = if (e1 + 2) % 4 == e2 {
            let (from, to) = (
                reference(EDGE_MID[(e1 + 1) % 4]),
                reference(EDGE_MID[(e1 + 3) % 4]),
            );
            let t = loc.path_crossing(from, to)?;
            loc.move_centre(loc.centre_crossing(t, from, to), from, to)
                .0
        } else {
            let e = if (e1 + 1) % 4 == e2 { e1 } else { e2 };
            let corner = CORNER[e];
            match solid_corner {
                Some((x, _)) => x,
                None => {
                    let (from, to) = (reference(corner), reference(8 - corner));
                    let t = loc.path_crossing(from, to)?;
                    loc.move_centre(loc.centre_crossing(t, from, to), from, to)
                        .0
                }
            }
        };
    }
    for t in &m.triangles {
        let [a, b, _, d] = CHILD_NODES[t.cell];
        let cell_area = triangle_area([nodes[a], nodes[b], nodes[d]]).abs();
        if !(triangle_area(t.nodes.map(|k| pos[k])) > 1e-9 * cell_area) {
            return None;
        }
    }
    Some(ModifiedPatch { nodes: pos, ..*m })
}

/// The node flags [`modify_patch`] takes for patch `p` of `dofs`: `fixed` (domain boundary
/// nodes) and `sliding` (midpoints of faces with a boundary id in `sliding_ids`).
pub fn patch_flags(
    dofs: &DofHandler,
    boundary: &[bool],
    p: usize,
    sliding_ids: &[u8],
) -> ([bool; N_NODES], [bool; N_NODES]) {
    let fixed = dofs.patch_nodes(p).map(|n| boundary[n]);
    let mut sliding = [false; N_NODES];
    for (f, id) in dofs.patch_face_ids(p).into_iter().enumerate() {
        if sliding_ids.contains(&id) {
            sliding[FACE_NODES[f][1]] = true;
        }
    }
    (fixed, sliding)
}

/// Per node of `dofs`, whether it lies on the domain boundary.
pub fn boundary_node_mask(dofs: &DofHandler) -> Vec<bool> {
    let mut boundary = vec![false; dofs.n_nodes()];
    for &(n, _) in dofs.boundary_nodes() {
        boundary[n] = true;
    }
    boundary
}

/// Two counterclockwise triangles per cell of the patch with node positions `pos`, along the
/// diagonal `forced[cell]` (a pair of opposite cell nodes) or else the one with the smaller
/// largest angle; `None` if a triangle is degenerate or inverted. `nodes` (the unmodified
/// positions) set the scale of the degeneracy test.
fn triangulate(
    pos: &[[f64; 2]; N_NODES],
    nodes: &[[f64; 2]; N_NODES],
    forced: &[Option<(usize, usize)>; 4],
) -> Option<[([usize; 3], usize); 8]> {
    let mut out = [([0; 3], 0); 8];
    for (cell, &[a, b, c, d]) in CHILD_NODES.iter().enumerate() {
        // Splits along a–d or b–c (cell nodes lexicographic).
        let splits = [([a, b, d], [a, d, c]), ([a, b, c], [b, d, c])];
        let angle = |s: &([usize; 3], [usize; 3])| {
            max_angle(s.0.map(|k| pos[k])).max(max_angle(s.1.map(|k| pos[k])))
        };
        let split = match forced[cell] {
            Some((p, q)) if (p == a && q == d) || (p == d && q == a) => splits[0],
            Some(_) => splits[1],
            None => {
                // A valid split (a non-convex cell has only one), then the better angles.
                let valid = |s: &([usize; 3], [usize; 3])| {
                    triangle_area(s.0.map(|k| pos[k])) > 0.0
                        && triangle_area(s.1.map(|k| pos[k])) > 0.0
                };
                match (valid(&splits[0]), valid(&splits[1])) {
                    (true, false) => splits[0],
                    (false, true) => splits[1],
                    _ if angle(&splits[0]) <= angle(&splits[1]) => splits[0],
                    _ => splits[1],
                }
            }
        };
        let cell_area = triangle_area([nodes[a], nodes[b], nodes[d]]).abs();
        for (i, tri) in [split.0, split.1].into_iter().enumerate() {
            if !(triangle_area(tri.map(|k| pos[k])) > 1e-9 * cell_area) {
                return None;
            }
            out[2 * cell + i] = (tri, cell);
        }
    }
    Some(out)
}

/// A patch that only takes the moved positions `moved_to` of nodes on its edges from its
/// neighbours ([`ModifiedPatch::resolved`] `false`), or `None` if that inverts a triangle.
fn conforming_patch(
    nodes: &[[f64; 2]; N_NODES],
    moved_to: &[Option<[f64; 2]>; N_NODES],
) -> Option<ModifiedPatch> {
    let mut pos = *nodes;
    let mut moved = [false; N_NODES];
    for k in 0..N_NODES {
        if let Some(x) = moved_to[k] {
            pos[k] = x;
            moved[k] = true;
        }
    }
    let cells = triangulate(&pos, nodes, &[None; 4])?;
    Some(ModifiedPatch {
        nodes: pos,
        moved,
        triangles: cells.map(|(nodes, cell)| Triangle {
            nodes,
            cell,
            solid: false,
        }),
        resolved: false,
    })
}

/// The locally modified patches of a mesh for the deformation `u_local` (per patch
/// `[u_x (9), u_y (9)]`, e.g. [`crate::physics::fully_eulerian::FullyEulerian::local_deformations`]).
///
/// Resolved patches ([`modify_patch`]) for every cut patch without hanging nodes whose
/// configuration allows it; every other patch containing a node they move as an edge midpoint
/// takes that position ([`ModifiedPatch::resolved`] `false`) so that the element stays
/// conforming. A resolved patch is dropped (repeatedly, until nothing conflicts) if a node it
/// moves is moved elsewhere by another patch, is a vertex or centre of another patch (hanging
/// node situations), or lies on a patch with hanging nodes.
///
/// The midpoints of patch faces with a boundary id in `sliding_ids` may slide along the
/// boundary ([`modify_patch`]); the ids must be boundaries where every Dirichlet value is zero
/// (the positions of the Dirichlet nodes do not enter the constraints).
pub fn modified_patches(
    dofs: &DofHandler,
    solid: &dyn ReferenceSolid,
    u_local: &[[f64; 18]],
    sliding_ids: &[u8],
    rule: CrossingRule,
) -> Vec<Option<ModifiedPatch>> {
    let n_nodes = dofs.n_nodes();
    let mut hanging = vec![false; n_nodes];
    for h in dofs.hanging_nodes() {
        hanging[h.node] = true;
    }
    let boundary = boundary_node_mask(dofs);
    let has_hanging = |p: usize| dofs.patch_nodes(p).iter().any(|&n| hanging[n]);
    let mut resolved: Vec<Option<ModifiedPatch>> = (0..dofs.n_patches())
        .into_par_iter()
        .map(|p| {
            if has_hanging(p) {
                return None;
            }
            let (fixed, sliding) = patch_flags(dofs, &boundary, p, sliding_ids);
            modify_patch(
                solid,
                &dofs.patch_points(p),
                &u_local[p],
                &fixed,
                &sliding,
                rule,
            )
        })
        .collect();
    // Every patch touching a node some resolved patch moves.
    let mut touched = vec![false; n_nodes];
    for (p, m) in resolved.iter().enumerate() {
        if let Some(m) = m {
            for k in 0..N_NODES {
                touched[dofs.patch_nodes(p)[k]] |= m.moved[k];
            }
        }
    }
    let mut users: std::collections::BTreeMap<usize, Vec<(usize, usize)>> = Default::default();
    for p in 0..dofs.n_patches() {
        for (k, &n) in dofs.patch_nodes(p).iter().enumerate() {
            if touched[n] {
                users.entry(n).or_default().push((p, k));
            }
        }
    }
    let is_midpoint = |k: usize| EDGE_MID.contains(&k);
    loop {
        let mut drop = std::collections::BTreeSet::new();
        // Moved positions, and the patches that move each node.
        let mut moved_to: std::collections::BTreeMap<usize, ([f64; 2], Vec<usize>)> =
            Default::default();
        for (&n, list) in &users {
            for &(p, k) in list {
                let Some(m) = resolved[p].as_ref().filter(|m| m.moved[k]) else {
                    continue;
                };
                let e = moved_to.entry(n).or_insert((m.nodes[k], Vec::new()));
                if e.0 != m.nodes[k] {
                    drop.insert(p);
                    drop.extend(e.1.iter().copied());
                }
                e.1.push(p);
            }
        }
        // Every other user must be able to take the position.
        for (n, (_, movers)) in &moved_to {
            for &(q, k) in &users[n] {
                let takes = match &resolved[q] {
                    Some(m) => m.moved[k],
                    None => is_midpoint(k) && !has_hanging(q),
                };
                if !takes {
                    drop.extend(movers.iter().copied());
                }
            }
        }
        drop.retain(|&p| resolved[p].is_some());
        if drop.is_empty() {
            // The conforming neighbours.
            let mut out = resolved.clone();
            let mut failed = Vec::new();
            let mut pending: std::collections::BTreeMap<usize, [Option<[f64; 2]>; N_NODES]> =
                Default::default();
            for (n, (x, _)) in &moved_to {
                for &(q, k) in &users[n] {
                    if resolved[q].is_none() {
                        pending.entry(q).or_insert([None; N_NODES])[k] = Some(*x);
                    }
                }
            }
            for (q, to) in pending {
                match conforming_patch(&dofs.patch_points(q), &to) {
                    Some(m) => out[q] = Some(m),
                    None => failed.push(q),
                }
            }
            if failed.is_empty() {
                return out;
            }
            // Drop the movers of the nodes of a patch that cannot take them.
            for q in failed {
                for &n in dofs.patch_nodes(q) {
                    if let Some((_, movers)) = moved_to.get(&n) {
                        drop.extend(movers.iter().copied());
                    }
                }
            }
        }
        for p in drop {
            resolved[p] = None;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ips::reference_solid::Rectangle;

    /// `{x + y < c}`.
    struct HalfPlane(f64);

    impl ReferenceSolid for HalfPlane {
        fn signed_distance(&self, x: [f64; 2]) -> f64 {
            (x[0] + x[1] - self.0) / 2f64.sqrt()
        }
        fn bounding_box(&self) -> ([f64; 2], [f64; 2]) {
            ([-1e3; 2], [1e3; 2])
        }
    }

    /// [`modify_patch`] with no fixed and no sliding node.
    fn modify_free(
        solid: &dyn ReferenceSolid,
        nodes: &[[f64; 2]; N_NODES],
        u: &[f64],
    ) -> Option<ModifiedPatch> {
        modify_patch(
            solid,
            nodes,
            u,
            &[false; N_NODES],
            &[false; N_NODES],
            CrossingRule::Interpolated,
        )
    }

    fn rect(min: [f64; 2], max: [f64; 2]) -> Rectangle {
        Rectangle { min, max }
    }

    fn unit_patch(x0: f64, y0: f64, h: f64) -> [[f64; 2]; N_NODES] {
        std::array::from_fn(|k| [x0 + reference(k)[0] * h, y0 + reference(k)[1] * h])
    }

    fn check_partition(m: &ModifiedPatch, area: f64) {
        let total: f64 = m
            .triangles
            .iter()
            .map(|t| triangle_area(t.nodes.map(|k| m.nodes[k])))
            .sum();
        assert!(
            (total - area).abs() < 1e-14 * area.max(1.0),
            "{total} vs {area}"
        );
        for t in &m.triangles {
            assert!(
                CHILD_NODES[t.cell]
                    .iter()
                    .filter(|k| t.nodes.contains(k))
                    .count()
                    == 3
            );
            assert!(max_angle(t.nodes.map(|k| m.nodes[k])) < 179f64.to_radians());
        }
    }

    /// `CrossingRule::NodeValue` puts every moved node's own initial point on `∂Ŝ`; the
    /// interpolated crossing misses it by the interpolant's change between the unmoved and the
    /// moved position. An affine deformation with gradient `G` (nodal values at the unmoved
    /// nodes, which the Q1 interpolant reproduces): the interpolated crossing is the exact
    /// interface of that field, so the moved node's own value is off by `G (x' − x_m)`.
    #[test]
    fn node_value_rule_puts_the_moved_nodes_initial_points_on_the_interface() {
        let nodes = unit_patch(0.0, 0.0, 1.0);
        let field = |x: [f64; 2]| [0.02 + 0.1 * x[0] - 0.05 * x[1], -0.03 + 0.3 * x[1]];
        let mut u = [0.0; 18];
        for k in 0..N_NODES {
            let d = field(nodes[k]);
            u[k] = d[0];
            u[9 + k] = d[1];
        }
        // Opposite edges (y ≈ 0.37) and a corner cut off with the centre moved.
        for solid in [
            Box::new(rect([-1.0, -1.0], [2.0, 0.37])) as Box<dyn ReferenceSolid>,
            Box::new(HalfPlane(0.8)),
        ] {
            let offsets = |rule: CrossingRule| {
                let m = modify_patch(solid.as_ref(), &nodes, &u, &[false; 9], &[false; 9], rule)
                    .expect("resolved");
                check_partition(&m, 1.0);
                assert!(m.moved[4], "the centre moves in both configurations");
                (0..N_NODES)
                    .filter(|&k| m.moved[k])
                    .map(|k| {
                        let x = m.nodes[k];
                        solid.signed_distance([x[0] - u[k], x[1] - u[9 + k]]).abs()
                    })
                    .fold(0.0, f64::max)
            };
            let (interpolated, own) = (
                offsets(CrossingRule::Interpolated),
                offsets(CrossingRule::NodeValue),
            );
            assert!(interpolated > 1e-3, "{interpolated}");
            assert!(own < 1e-12, "{own}");
        }
        // A node whose own value puts its whole half-edge on one side goes to the end nearest
        // to `∂Ŝ`: the left midpoint's value shifted far down maps the half-edge
        // [(0, 0), (0, 0.5)] to y ∈ [0.5, 1] above the solid y < 0.37, nearest at the vertex,
        // where the node is kept MIN_FRACTION of the cell edge (0.5) away.
        let half = rect([-1.0, -1.0], [2.0, 0.37]);
        let mut far = u;
        far[9 + 3] = -0.5;
        let b = modify_patch(
            &half,
            &nodes,
            &far,
            &[false; 9],
            &[false; 9],
            CrossingRule::NodeValue,
        )
        .expect("resolved");
        assert!(
            (b.nodes[3][1] - MIN_FRACTION * 0.5).abs() < 1e-15,
            "{:?}",
            b.nodes[3]
        );
    }

    /// A straight interface is resolved exactly: the solid triangles cover exactly the solid
    /// part of the patch, in the opposite-edge and both corner configurations.
    #[test]
    fn straight_interfaces_are_resolved_exactly() {
        let nodes = unit_patch(0.0, 0.0, 1.0);
        let u = [0.0; 18];
        // Horizontal edge y = 0.37: opposite edges.
        let half = rect([-1.0, -1.0], [2.0, 0.37]);
        let m = modify_free(&half, &nodes, &u).expect("opposite configuration");
        check_partition(&m, 1.0);
        assert!((m.solid_area() - 0.37).abs() < 1e-12, "{}", m.solid_area());
        assert!(m.moved[3] && m.moved[5] && m.moved[4]);
        // A small corner cut off by a straight line (centre stays).
        let small = HalfPlane(0.25);
        let m = modify_free(&small, &nodes, &u).expect("corner configuration");
        check_partition(&m, 1.0);
        assert!(!m.moved[4]);
        assert!(
            (m.solid_area() - 0.5 * 0.25 * 0.25).abs() < 1e-12,
            "{}",
            m.solid_area()
        );
        // A rectangle's corner in the patch: the centre moves onto it, resolved exactly.
        let corner = rect([0.8, 0.7], [2.0, 2.0]);
        let m = modify_free(&corner, &nodes, &u).expect("corner configuration");
        check_partition(&m, 1.0);
        assert!(m.moved[4]);
        assert!(
            (m.solid_area() - 0.2 * 0.3).abs() < 1e-12,
            "{}",
            m.solid_area()
        );
        // A large corner, the interface a straight line through the patch near the centre.
        let diag = HalfPlane(0.9);
        let m = modify_free(&diag, &nodes, &u).expect("corner with centre moved");
        check_partition(&m, 1.0);
        assert!(m.moved[4]);
        let exact = 0.5 * 0.9 * 0.9;
        assert!(
            (m.solid_area() - exact).abs() < 1e-12,
            "{} vs {exact}",
            m.solid_area()
        );
    }

    /// A corner of the solid inside the patch: the centre moves onto it and the solid part is
    /// resolved exactly (the bar's tip corner, the rectangle `[x0, 0.6] × [y0, 0.21]`).
    #[test]
    fn a_solid_corner_gets_the_centre_node() {
        let bar = crate::ips::reference_solid::turek_hron_bar();
        // Cells of 4 mm: a patch (8 mm) sees only the corner, not the bar's other edge.
        let h = 0.004;
        for (fx, fy) in [(0.3, 0.4), (0.7, 0.2), (0.8, 0.9), (0.25, 0.6)] {
            let (x0, y0) = (0.6 - fx * 2.0 * h, 0.21 - fy * 2.0 * h);
            let nodes = unit_patch(x0, y0, 2.0 * h);
            let m = modify_free(&bar, &nodes, &[0.0; 18])
                .unwrap_or_else(|| panic!("corner at ({fx}, {fy}) of the patch"));
            check_partition(&m, 4.0 * h * h);
            assert!(m.moved[4]);
            assert!((m.nodes[4][0] - 0.6).abs() < 1e-14 && (m.nodes[4][1] - 0.21).abs() < 1e-14);
            let exact = (0.6 - x0) * (0.21 - y0);
            assert!(
                (m.solid_area() - exact).abs() < 1e-12 * h * h,
                "{} vs {exact}",
                m.solid_area()
            );
        }
    }

    /// The deformation carries the bar's tip corner across a patch edge: the reference corner
    /// (0.6, 0.19) lies below the patch, its current position `ĉ + u` inside. The patch must
    /// find it there (centre on the corner, the solid part resolved exactly), and the patch
    /// below, which holds `ĉ` but not the corner, must not.
    #[test]
    fn a_corner_carried_into_the_patch_by_the_deformation_is_found() {
        let bar = crate::ips::reference_solid::turek_hron_bar();
        let h = 0.0015625;
        let (x0, y0) = (0.6 - 1.3 * h, 0.190625);
        let nodes = unit_patch(x0, y0, 2.0 * h);
        for d in [0.1 * h, 0.3 * h, 0.6 * h] {
            // u = (0, 0.4 h + d): the corner at y = 0.19 + 0.4 h + d = y0 + d (0.4 h = 0.625 mm).
            let mut u = [0.0; 18];
            u[9..].iter_mut().for_each(|v| *v = 0.4 * h + d);
            let m = modify_free(&bar, &nodes, &u).unwrap_or_else(|| panic!("d = {d}"));
            check_partition(&m, 4.0 * h * h);
            assert!(m.moved[4], "d = {d}");
            let corner = [0.6, y0 + d];
            assert!(
                (m.nodes[4][0] - corner[0]).abs() < 1e-12
                    && (m.nodes[4][1] - corner[1]).abs() < 1e-12,
                "d = {d}: centre at {:?}, corner at {corner:?}",
                m.nodes[4]
            );
            let exact = (0.6 - x0) * (y0 + 2.0 * h - corner[1]);
            assert!(
                (m.solid_area() - exact).abs() < 1e-9 * h * h,
                "d = {d}: {} vs {exact}",
                m.solid_area()
            );
            // The patch below: all nine nodes fluid, no modification.
            let below = unit_patch(x0, y0 - 2.0 * h, 2.0 * h);
            assert!(modify_free(&bar, &below, &u).is_none());
        }
    }

    /// A corner near the patch's far corner makes the last cell non-convex: the split goes
    /// through its reflex node (the fsi-1 tip on the level-4 band mesh, 21 downstream columns).
    #[test]
    fn a_non_convex_cell_is_split_through_its_reflex_node() {
        let bar = crate::ips::reference_solid::turek_hron_bar();
        let (hx, hy) = (0.10476190476190476 / 16.0, 0.00625);
        let x0 = 0.6011904761904763 - 2.0 * hx;
        for y0 in [0.2, 0.1875] {
            let nodes: [[f64; 2]; 9] =
                std::array::from_fn(|k| [x0 + (k % 3) as f64 * hx, y0 + (k / 3) as f64 * hy]);
            let m = modify_free(&bar, &nodes, &[0.0; 18]).unwrap();
            check_partition(&m, 4.0 * hx * hy);
            let exact = (0.6 - x0) * if y0 == 0.2 { 0.01 } else { 2.0 * hy - 0.0025 };
            assert!(
                (m.solid_area() - exact).abs() < 1e-12 * hx * hy,
                "{} vs {exact}",
                m.solid_area()
            );
        }
    }

    /// The deformation moves the interface: with `u = (0, d)` the solid `y < 0.3` appears as
    /// `y < 0.3 + d`.
    #[test]
    fn the_deformation_moves_the_interface() {
        let nodes = unit_patch(0.0, 0.0, 1.0);
        let mut u = [0.0; 18];
        u[9..].iter_mut().for_each(|v| *v = 0.25);
        let half = rect([-1.0, -1.0], [2.0, 0.3]);
        let m = modify_free(&half, &nodes, &u).unwrap();
        assert!((m.solid_area() - 0.55).abs() < 1e-12, "{}", m.solid_area());
    }

    /// Interfaces near a vertex keep a minimum distance; a fixed node is never moved; two
    /// crossings of one edge are not modified.
    #[test]
    fn degenerate_cases() {
        let nodes = unit_patch(0.0, 0.0, 1.0);
        let u = [0.0; 18];
        let low = rect([-1.0, -1.0], [2.0, 1e-6]);
        if let Some(m) = modify_free(&low, &nodes, &u) {
            check_partition(&m, 1.0);
            assert!(m.nodes[3][1] >= MIN_FRACTION * 0.5 - 1e-15);
        }
        let half = rect([-1.0, -1.0], [2.0, 0.37]);
        let mut fixed = [false; N_NODES];
        fixed[3] = true;
        assert!(modify_patch(
            &half,
            &nodes,
            &u,
            &fixed,
            &[false; N_NODES],
            CrossingRule::Interpolated
        )
        .is_none());
        // A thin strip entering and leaving through the bottom edge.
        let strip = rect([0.4, -1.0], [0.6, 0.3]);
        assert!(modify_free(&strip, &nodes, &u).is_none());
    }

    /// The bar's root on the cylinder: the crossed circle edge's midpoint slides along the
    /// circle onto the base's corner `(x_l, 0.21)` (the closure of `Ŝ` decides on the circle),
    /// the solid triangles lie below the bar's edge.
    #[test]
    fn a_sliding_midpoint_lands_on_the_bar_root_corner() {
        let bar = crate::ips::reference_solid::turek_hron_bar();
        let (c, r0) = ([0.2, 0.2], 0.05);
        let theta_c = (0.01f64 / r0).asin();
        let xl = [c[0] + r0 * theta_c.cos(), 0.21];
        let (h, dt) = (0.002, 1f64.to_radians());
        for shift in [0.3, 0.5, 0.8] {
            let t0 = theta_c - (2.0 - shift) * dt;
            // Ring patch: ξ = node % 3 outwards from the circle, η = node / 3 counterclockwise.
            let nodes: [[f64; 2]; N_NODES] = std::array::from_fn(|k| {
                let (r, t) = (r0 + (k % 3) as f64 * h, t0 + (k / 3) as f64 * dt);
                [c[0] + r * t.cos(), c[1] + r * t.sin()]
            });
            let mut fixed = [false; N_NODES];
            for k in [0, 3, 6] {
                fixed[k] = true;
            }
            let mut sliding = [false; N_NODES];
            sliding[3] = true;
            let u = [0.0; 18];
            // Without sliding the circle's nodes stay (and count as fluid: the open set).
            assert!(modify_patch(
                &bar,
                &nodes,
                &u,
                &fixed,
                &[false; N_NODES],
                CrossingRule::Interpolated
            )
            .is_none_or(|m| !m.moved[3]));
            let m = modify_patch(
                &bar,
                &nodes,
                &u,
                &fixed,
                &sliding,
                CrossingRule::Interpolated,
            )
            .unwrap_or_else(|| panic!("root patch, shift {shift}"));
            assert!(m.resolved && m.moved[3]);
            let d = (m.nodes[3][0] - xl[0]).hypot(m.nodes[3][1] - xl[1]);
            // To the closed-set tolerance (1e-9 of the patch size).
            assert!(
                d < 1e-8 * h,
                "moved midpoint {:?} is {d} from the corner",
                m.nodes[3]
            );
            for t in &m.triangles {
                let ys = t.nodes.map(|k| m.nodes[k][1]);
                let centroid_y = (ys[0] + ys[1] + ys[2]) / 3.0;
                assert_eq!(t.solid, centroid_y < 0.21, "triangle {:?}", t.nodes);
            }
        }
    }
}
