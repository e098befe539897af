//! Coarse meshes: a few convex quadrilaterals whose exact geometry (straight or circular edges)
//! every refined mesh inherits.
//!
//! # Conventions
//! A cell is the image of the reference square `[0,1]^2`. Its four vertices are listed in
//! *lexicographic* order `(0,0), (1,0), (0,1), (1,1)`; its faces are numbered as in deal.II:
//! face 0 is `ξ = 0` (vertices 0, 2), face 1 is `ξ = 1` (1, 3), face 2 is `η = 0` (0, 1),
//! face 3 is `η = 1` (2, 3). A face's parameter runs from its first to its second vertex.
//!
//! The map of a root cell is the transfinite (Gordon–Hall) interpolation of its four edges,
//! \[ x(ξ,η) = (1-ξ)E_0(η) + ξE_1(η) + (1-η)E_2(ξ) + ηE_3(ξ) - B(ξ,η), \]
//! with `B` the bilinear interpolation of the corners. On a root with straight edges this is the
//! bilinear map; where an edge is an arc, points of refined meshes on that edge lie exactly on
//! the arc and interior points follow smoothly, which keeps refined cells shape-regular.

use crate::error::{Error, Result};

/// Boundary id of a face that has a neighbour (interior face).
pub const INTERIOR: u8 = u8::MAX;

/// Vertex pairs of the four faces, in the face's parameter direction.
pub const FACE_VERTICES: [[usize; 2]; 4] = [[0, 2], [1, 3], [0, 1], [2, 3]];

/// The exact shape of a coarse edge.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum EdgeShape {
    /// A straight segment between the end points.
    Straight,
    /// The shorter arc of the circle with this centre and radius through both end points,
    /// parametrized proportionally to the angle.
    Arc { center: [f64; 2], radius: f64 },
}

/// A coarse mesh of convex quadrilaterals with boundary ids and exact edge shapes.
#[derive(Clone, Debug)]
pub struct CoarseMesh {
    vertices: Vec<[f64; 2]>,
    cells: Vec<[usize; 4]>,
    /// Per cell and face: global edge index.
    cell_edges: Vec<[usize; 4]>,
    /// Per edge: its two vertices (smaller index first), shape and boundary id.
    edges: Vec<([usize; 2], EdgeShape, u8)>,
}

impl CoarseMesh {
    /// Builds a coarse mesh. `boundary_id(midpoint)` gives the id of every boundary face (faces
    /// with only one adjacent cell); `arc(v0, v1)` may declare the edge between two vertices an
    /// arc. Interior faces get [`INTERIOR`].
    ///
    /// # Errors
    /// If a cell has a vertex index out of range, is not convex with positive orientation, or a
    /// face is shared by more than two cells.
    pub fn new(
        vertices: Vec<[f64; 2]>,
        cells: Vec<[usize; 4]>,
        boundary_id: impl Fn([f64; 2]) -> u8,
        arc: impl Fn([f64; 2], [f64; 2]) -> Option<EdgeShape>,
    ) -> Result<Self> {
        let bad = |reason: String| Error::InvalidParameter {
            name: "coarse mesh".into(),
            reason,
        };
        let mut edge_index = std::collections::HashMap::new();
        let mut edges: Vec<([usize; 2], EdgeShape, u8)> = Vec::new();
        let mut count: Vec<usize> = Vec::new();
        let mut cell_edges = Vec::with_capacity(cells.len());
        for (c, cell) in cells.iter().enumerate() {
            if cell.iter().any(|&v| v >= vertices.len()) {
                return Err(bad(format!("cell {c} has a vertex index out of range")));
            }
            // Convexity and orientation: every corner turns left (counter-clockwise order 0,1,3,2).
            let ccw = [cell[0], cell[1], cell[3], cell[2]];
            for k in 0..4 {
                let a = vertices[ccw[k]];
                let b = vertices[ccw[(k + 1) % 4]];
                let d = vertices[ccw[(k + 2) % 4]];
                let cross = (b[0] - a[0]) * (d[1] - b[1]) - (b[1] - a[1]) * (d[0] - b[0]);
                if cross <= 0.0 {
                    return Err(bad(format!(
                        "cell {c} is not convex or not counter-clockwise"
                    )));
                }
            }
            let mut ce = [0; 4];
            for (f, fv) in FACE_VERTICES.iter().enumerate() {
                let (a, b) = (cell[fv[0]], cell[fv[1]]);
                let key = (a.min(b), a.max(b));
                let e = *edge_index.entry(key).or_insert_with(|| {
                    let shape =
                        arc(vertices[key.0], vertices[key.1]).unwrap_or(EdgeShape::Straight);
                    edges.push(([key.0, key.1], shape, INTERIOR));
                    count.push(0);
                    edges.len() - 1
                });
                count[e] += 1;
                if count[e] > 2 {
                    return Err(bad(format!(
                        "edge {key:?} is shared by more than two cells"
                    )));
                }
                ce[f] = e;
            }
            cell_edges.push(ce);
        }
        for (e, edge) in edges.iter_mut().enumerate() {
            if count[e] == 1 {
                let (a, b) = (vertices[edge.0[0]], vertices[edge.0[1]]);
                edge.2 = boundary_id([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]);
            }
        }
        Ok(Self {
            vertices,
            cells,
            cell_edges,
            edges,
        })
    }

    /// Number of coarse cells (roots of the forest).
    pub fn n_cells(&self) -> usize {
        self.cells.len()
    }

    /// Number of coarse vertices.
    pub fn n_vertices(&self) -> usize {
        self.vertices.len()
    }

    /// Number of coarse edges.
    pub fn n_edges(&self) -> usize {
        self.edges.len()
    }

    /// Vertex indices of a coarse cell (lexicographic order).
    pub fn cell(&self, c: usize) -> [usize; 4] {
        self.cells[c]
    }

    /// Coordinates of coarse vertex `v`.
    pub fn vertex(&self, v: usize) -> [f64; 2] {
        self.vertices[v]
    }

    /// Global edge index of face `f` of cell `c`.
    pub fn cell_edge(&self, c: usize, f: usize) -> usize {
        self.cell_edges[c][f]
    }

    /// Whether face `f` of cell `c` runs in the same direction as its global edge
    /// (from the smaller to the larger vertex index).
    pub fn face_is_forward(&self, c: usize, f: usize) -> bool {
        let fv = FACE_VERTICES[f];
        self.cells[c][fv[0]] < self.cells[c][fv[1]]
    }

    /// Boundary id of face `f` of cell `c`; [`INTERIOR`] for interior faces.
    pub fn boundary_id(&self, c: usize, f: usize) -> u8 {
        self.edges[self.cell_edges[c][f]].2
    }

    /// Point at parameter `t ∈ [0,1]` along face `f` of cell `c`, on the exact edge.
    pub fn face_point(&self, c: usize, f: usize, t: f64) -> [f64; 2] {
        let fv = FACE_VERTICES[f];
        let a = self.vertices[self.cells[c][fv[0]]];
        let b = self.vertices[self.cells[c][fv[1]]];
        match self.edges[self.cell_edges[c][f]].1 {
            EdgeShape::Straight => [a[0] + t * (b[0] - a[0]), a[1] + t * (b[1] - a[1])],
            EdgeShape::Arc { center, radius } => {
                let ta = (a[1] - center[1]).atan2(a[0] - center[0]);
                let mut tb = (b[1] - center[1]).atan2(b[0] - center[0]);
                let pi = std::f64::consts::PI;
                if tb - ta > pi {
                    tb -= 2.0 * pi;
                } else if ta - tb > pi {
                    tb += 2.0 * pi;
                }
                let th = ta + t * (tb - ta);
                [center[0] + radius * th.cos(), center[1] + radius * th.sin()]
            }
        }
    }

    /// The transfinite map of cell `c` at reference point `(xi, eta)`.
    pub fn map_point(&self, c: usize, xi: f64, eta: f64) -> [f64; 2] {
        let v = self.cells[c].map(|i| self.vertices[i]);
        let all_straight =
            (0..4).all(|f| self.edges[self.cell_edges[c][f]].1 == EdgeShape::Straight);
        let bil = |k: usize| {
            (1.0 - xi) * (1.0 - eta) * v[0][k]
                + xi * (1.0 - eta) * v[1][k]
                + (1.0 - xi) * eta * v[2][k]
                + xi * eta * v[3][k]
        };
        if all_straight {
            return [bil(0), bil(1)];
        }
        let e0 = self.face_point(c, 0, eta);
        let e1 = self.face_point(c, 1, eta);
        let e2 = self.face_point(c, 2, xi);
        let e3 = self.face_point(c, 3, xi);
        let p =
            |k: usize| (1.0 - xi) * e0[k] + xi * e1[k] + (1.0 - eta) * e2[k] + eta * e3[k] - bil(k);
        [p(0), p(1)]
    }
}

/// A structured coarse mesh of `[x0, x1] × [y0, y1]` with `nx × ny` cells; boundary ids
/// 0 (left, x = x0), 1 (right), 2 (bottom), 3 (top).
pub fn rectangle(min: [f64; 2], max: [f64; 2], nx: usize, ny: usize) -> Result<CoarseMesh> {
    if !(nx >= 1 && ny >= 1 && max[0] > min[0] && max[1] > min[1]) {
        return Err(Error::InvalidParameter {
            name: "rectangle".into(),
            reason: "need nx, ny >= 1 and max > min".into(),
        });
    }
    let xs: Vec<f64> = (0..=nx)
        .map(|i| min[0] + (max[0] - min[0]) * i as f64 / nx as f64)
        .collect();
    let ys: Vec<f64> = (0..=ny)
        .map(|j| min[1] + (max[1] - min[1]) * j as f64 / ny as f64)
        .collect();
    grid(&xs, &ys, &[], |_, _| None, min, max)
}

/// A tensor grid on the lines `xs × ys`, leaving out the cells listed in `holes` (as `(i, j)`)
/// and appending `extra` cells given by a closure that receives the vertex lookup. Boundary ids
/// are 0 (x = min x), 1 (x = max x), 2 (y = min y), 3 (y = max y) and 4 for any other boundary.
pub(crate) fn grid(
    xs: &[f64],
    ys: &[f64],
    holes: &[(usize, usize)],
    arc: impl Fn([f64; 2], [f64; 2]) -> Option<EdgeShape>,
    min: [f64; 2],
    max: [f64; 2],
) -> Result<CoarseMesh> {
    let nx = xs.len() - 1;
    let ny = ys.len() - 1;
    let mut vertices = Vec::new();
    for &y in ys {
        for &x in xs {
            vertices.push([x, y]);
        }
    }
    let id = |i: usize, j: usize| j * (nx + 1) + i;
    let mut cells = Vec::new();
    for j in 0..ny {
        for i in 0..nx {
            if !holes.contains(&(i, j)) {
                cells.push([id(i, j), id(i + 1, j), id(i, j + 1), id(i + 1, j + 1)]);
            }
        }
    }
    CoarseMesh::new(
        vertices,
        cells,
        move |m| outer_boundary_id(m, min, max),
        arc,
    )
}

fn outer_boundary_id(m: [f64; 2], min: [f64; 2], max: [f64; 2]) -> u8 {
    let tol = 1e-12 * (max[0] - min[0]).max(max[1] - min[1]);
    if (m[0] - min[0]).abs() < tol {
        0
    } else if (m[0] - max[0]).abs() < tol {
        1
    } else if (m[1] - min[1]).abs() < tol {
        2
    } else if (m[1] - max[1]).abs() < tol {
        3
    } else {
        4
    }
}

/// A channel `[0, length] × [0, height]` with a circular hole (boundary id 4), meshed with
/// square-ish cells of size about `h0` and a ring of eight cells around the hole.
///
/// The hole's centre `c` and radius `r` must leave a box `[c - 2r, c + 2r]^2` inside the channel
/// whose lines `c ± 2r` and `c` fall on the grid; the grid spacing near the hole is `2r`.
/// Boundary ids: 0 inflow (x = 0), 1 outflow (x = length), 2 bottom, 3 top, 4 the hole.
pub fn channel_with_hole(
    length: f64,
    height: f64,
    center: [f64; 2],
    radius: f64,
) -> Result<CoarseMesh> {
    channel_with_hole_columns(length, height, center, radius, None)
}

/// [`channel_with_hole`] with `downstream_columns` equal columns between the hole's box and
/// the outflow (`None`: as many as make them closest to square, the default). Another number
/// moves the vertical mesh lines downstream of the box off the multiples of the box spacing
/// (e.g. off the fsi-1 bar's tip at `x = 0.6`).
///
/// # Errors
/// As [`channel_with_hole`]; `downstream_columns = Some(0)`.
pub fn channel_with_hole_columns(
    length: f64,
    height: f64,
    center: [f64; 2],
    radius: f64,
    downstream_columns: Option<usize>,
) -> Result<CoarseMesh> {
    let s = 2.0 * radius; // grid spacing of the box around the hole
    let bad = |reason: &str| Error::InvalidParameter {
        name: "channel".into(),
        reason: reason.into(),
    };
    if center[0] - 2.0 * s < -1e-12
        || center[1] - 2.0 * s < -1e-12
        || center[1] + 2.0 * s > height + 1e-12
    {
        return Err(bad("the hole's box does not fit into the channel"));
    }
    // x lines: multiples of s from 0 up to the box, then steps of about s to the end.
    let mut xs = vec![0.0];
    let x_box0 = center[0] - s;
    let n_left = (x_box0 / s).round().max(1.0) as usize;
    for i in 1..=n_left {
        xs.push(x_box0 * i as f64 / n_left as f64);
    }
    xs.push(center[0]);
    xs.push(center[0] + s);
    let rest = length - (center[0] + s);
    if downstream_columns == Some(0) {
        return Err(bad("at least one column downstream of the hole's box"));
    }
    let n_right = downstream_columns.unwrap_or_else(|| (rest / s).round().max(1.0) as usize);
    for i in 1..=n_right {
        xs.push(center[0] + s + rest * i as f64 / n_right as f64);
    }
    let mut ys = vec![0.0];
    let y_box0 = center[1] - s;
    let n_below = (y_box0 / s).round().max(1.0) as usize;
    for j in 1..=n_below {
        ys.push(y_box0 * j as f64 / n_below as f64);
    }
    ys.push(center[1]);
    ys.push(center[1] + s);
    let top = height - (center[1] + s);
    let n_above = (top / s).round().max(1.0) as usize;
    for j in 1..=n_above {
        ys.push(center[1] + s + top * j as f64 / n_above as f64);
    }
    let ib = n_left; // column index of the box's left half
    let jb = n_below;
    let holes = [(ib, jb), (ib + 1, jb), (ib, jb + 1), (ib + 1, jb + 1)];
    let base = grid(&xs, &ys, &holes, |_, _| None, [0.0, 0.0], [length, height])?;
    // Ring: 8 cells between the circle and the box boundary.
    let mut vertices = base.vertices.clone();
    let mut cells = base.cells.clone();
    let nxv = xs.len();
    let id = |i: usize, j: usize| j * nxv + i;
    // Box boundary points counter-clockwise starting at the right midpoint (angle 0).
    let box_pts = [
        id(ib + 2, jb + 1),
        id(ib + 2, jb + 2),
        id(ib + 1, jb + 2),
        id(ib, jb + 2),
        id(ib, jb + 1),
        id(ib, jb),
        id(ib + 1, jb),
        id(ib + 2, jb),
    ];
    let first_circle = vertices.len();
    for k in 0..8 {
        let th = std::f64::consts::PI * k as f64 / 4.0;
        vertices.push([center[0] + radius * th.cos(), center[1] + radius * th.sin()]);
    }
    for k in 0..8 {
        let k1 = (k + 1) % 8;
        // Reference ξ runs from the circle outwards, η counter-clockwise.
        cells.push([first_circle + k, box_pts[k], first_circle + k1, box_pts[k1]]);
    }
    let tol = 1e-9 * radius;
    let on_circle =
        move |p: [f64; 2]| ((p[0] - center[0]).hypot(p[1] - center[1]) - radius).abs() < tol;
    CoarseMesh::new(
        vertices,
        cells,
        move |m| {
            let d = (m[0] - center[0]).hypot(m[1] - center[1]);
            if d < 2.0 * radius {
                4
            } else {
                outer_boundary_id(m, [0.0, 0.0], [length, height])
            }
        },
        move |a, b| (on_circle(a) && on_circle(b)).then_some(EdgeShape::Arc { center, radius }),
    )
}

/// A channel `[0, length] × [0, height]` with a square hole `[c − a/2, c + a/2]²` of side
/// `a = side` (boundary id 4), on a tensor grid of spacing `a/2` whose lines pass through the
/// square's edges: the obstacle is fitted, with four corners of interior angle `3π/2` in the
/// fluid (the corner type of the fsi-1 bar's tip). The last row and column absorb the rest of
/// the channel (between `a/4` and `3a/4` wide).
///
/// Boundary ids: 0 inflow (x = 0), 1 outflow (x = length), 2 bottom, 3 top, 4 the square.
///
/// # Errors
/// If the square does not fit into the channel at least one grid cell away from its walls, or
/// its edges do not lie on multiples of `a/2`.
pub fn channel_with_square_hole(
    length: f64,
    height: f64,
    center: [f64; 2],
    side: f64,
) -> Result<CoarseMesh> {
    let s = side / 2.0;
    let bad = |reason: &str| Error::InvalidParameter {
        name: "channel".into(),
        reason: reason.into(),
    };
    if !(side.is_finite() && side > 0.0) {
        return Err(bad("the square's side must be finite and positive"));
    }
    let lines = |extent: f64, lo: f64| -> Result<Vec<f64>> {
        let k0 = lo / s;
        if (k0 - k0.round()).abs() > 1e-9 || k0.round() < 1.0 || lo + side + s > extent + 1e-12 {
            return Err(bad(
                "the square must lie one grid cell (side/2) inside the channel, its edges on multiples of side/2",
            ));
        }
        let n = (extent / s - 0.5).round().max(1.0) as usize;
        let mut v: Vec<f64> = (0..n).map(|k| k as f64 * s).collect();
        v.push(extent);
        Ok(v)
    };
    let xs = lines(length, center[0] - s)?;
    let ys = lines(height, center[1] - s)?;
    let inside = |a: f64, b: f64, lo: f64| a >= lo - 1e-12 && b <= lo + side + 1e-12;
    let mut holes = Vec::new();
    for j in 0..ys.len() - 1 {
        for i in 0..xs.len() - 1 {
            if inside(xs[i], xs[i + 1], center[0] - s) && inside(ys[j], ys[j + 1], center[1] - s) {
                holes.push((i, j));
            }
        }
    }
    grid(&xs, &ys, &holes, |_, _| None, [0.0, 0.0], [length, height])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn channel_faces_and_arcs() {
        let m = channel_with_hole(2.2, 0.41, [0.2, 0.2], 0.05).unwrap();
        let mut n_arc = 0;
        for c in 0..m.n_cells() {
            for f in 0..4 {
                if m.boundary_id(c, f) == 4 {
                    n_arc += 1;
                    for t in [0.0, 0.3, 0.5, 1.0] {
                        let p = m.face_point(c, f, t);
                        assert!(((p[0] - 0.2).hypot(p[1] - 0.2) - 0.05).abs() < 1e-14);
                    }
                }
            }
        }
        assert_eq!(n_arc, 8);
        // The map is continuous across a shared arc-free edge and hits the circle on arc faces.
        let p = m.map_point(m.n_cells() - 1, 0.0, 0.5);
        assert!(((p[0] - 0.2).hypot(p[1] - 0.2) - 0.05).abs() < 1e-14);
    }

    #[test]
    fn square_hole_is_fitted_with_id_4_and_four_cells_removed() {
        let m = channel_with_square_hole(2.2, 0.41, [0.2, 0.2], 0.1).unwrap();
        // 44 columns of 0.05; rows 0, 0.05, …, 0.35, 0.41 (the last one 0.06 high).
        assert_eq!(m.n_cells(), 44 * 8 - 4);
        let (mut len, mut n) = (0.0, 0);
        for c in 0..m.n_cells() {
            for f in 0..4 {
                if m.boundary_id(c, f) == 4 {
                    let (a, b) = (m.face_point(c, f, 0.0), m.face_point(c, f, 1.0));
                    len += (b[0] - a[0]).hypot(b[1] - a[1]);
                    n += 1;
                    let mid = m.face_point(c, f, 0.5);
                    let d = (mid[0] - 0.2).abs().max((mid[1] - 0.2).abs());
                    assert!((d - 0.05).abs() < 1e-14, "face off the square: {mid:?}");
                }
            }
        }
        assert_eq!(n, 8);
        assert!((len - 0.4).abs() < 1e-14);
        assert!(channel_with_square_hole(2.2, 0.41, [0.2, 0.2], 0.07).is_err());
        assert!(channel_with_square_hole(2.2, 0.41, [0.05, 0.2], 0.1).is_err());
    }

    #[test]
    fn rejects_clockwise_cells() {
        let v = vec![[0.0, 0.0], [1.0, 0.0], [0.0, 1.0], [1.0, 1.0]];
        assert!(CoarseMesh::new(v.clone(), vec![[0, 1, 2, 3]], |_| 0, |_, _| None).is_ok());
        assert!(CoarseMesh::new(v, vec![[1, 0, 3, 2]], |_| 0, |_, _| None).is_err());
    }
}
