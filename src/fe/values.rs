//! Shape functions mapped to a physical patch at the points of a quadrature rule.
//!
//! [`FeValues`] holds the reference tables of one element and one rule (computed once) and,
//! after [`FeValues::reinit`] on a patch, the physical points, gradients and `JxW` values.
//! It allocates only when created, never per patch or per point.

use super::element::{FeQ, CHILD_NODES, N_NODES};
use super::quadrature::Quadrature;

/// Per-point values of the nine patch shape functions on one physical patch.
#[derive(Clone, Debug)]
pub struct FeValues {
    fe: FeQ,
    quad: Quadrature,
    ref_values: Vec<[f64; N_NODES]>,
    ref_grads: Vec<[[f64; 2]; N_NODES]>,
    support: Vec<&'static [usize]>,
    points: Vec<[f64; 2]>,
    grads: Vec<[[f64; 2]; N_NODES]>,
    jxw: Vec<f64>,
    /// The rule per triangle of [`Self::triangles`] (barycentric points, weights summing
    /// to 1); empty for the patch rules.
    tri_rule: Vec<([f64; 3], f64)>,
}

impl FeValues {
    /// Tables of `fe` at the points of `quad` (a rule on the patch reference square).
    pub fn new(fe: FeQ, quad: Quadrature) -> Self {
        let n = quad.len();
        let mut ref_values = Vec::with_capacity(n);
        let mut ref_grads = Vec::with_capacity(n);
        let mut support = Vec::with_capacity(n);
        for &p in &quad.points {
            let (v, g) = fe.shape(p);
            ref_values.push(v);
            ref_grads.push(g);
            support.push(fe.support(p));
        }
        Self {
            fe,
            quad,
            ref_values,
            ref_grads,
            support,
            points: vec![[0.0; 2]; n],
            grads: vec![[[0.0; 2]; N_NODES]; n],
            jxw: vec![0.0; n],
            tri_rule: Vec::new(),
        }
    }

    /// The standard rule for `fe` on a patch: `n × n` Gauss points on each of the four cells,
    /// with `n = degree + 1`.
    pub fn standard(fe: FeQ) -> Self {
        Self::new(fe, Quadrature::gauss_subdivided(fe.degree() + 1, 1))
    }

    /// The element.
    pub fn fe(&self) -> FeQ {
        self.fe
    }

    /// Number of quadrature points.
    pub fn n_points(&self) -> usize {
        self.quad.len()
    }

    /// Maps the tables to the patch with node positions `nodes` (lexicographic, see
    /// [`super::element`]). Returns the smallest Jacobian determinant; a non-positive value means
    /// a degenerate or inverted patch.
    pub fn reinit(&mut self, nodes: &[[f64; 2]; N_NODES]) -> f64 {
        let mut min_det = f64::INFINITY;
        for q in 0..self.quad.len() {
            let (v, g) = (&self.ref_values[q], &self.ref_grads[q]);
            let mut x = [0.0; 2];
            let mut jac = [[0.0; 2]; 2]; // jac[i][j] = ∂x_i/∂s_j
            for &n in self.support[q] {
                for i in 0..2 {
                    x[i] += nodes[n][i] * v[n];
                    jac[i][0] += nodes[n][i] * g[n][0];
                    jac[i][1] += nodes[n][i] * g[n][1];
                }
            }
            let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
            min_det = min_det.min(det);
            let inv_det = 1.0 / det;
            // ∇_x φ = J^{-T} ∇_s φ.
            let (a, b, c, d) = (jac[0][0], jac[0][1], jac[1][0], jac[1][1]);
            for n in 0..N_NODES {
                let (gs, gt) = (g[n][0], g[n][1]);
                self.grads[q][n] = [(d * gs - c * gt) * inv_det, (-b * gs + a * gt) * inv_det];
            }
            self.points[q] = x;
            self.jxw[q] = det * self.quad.weights[q];
        }
        min_det
    }

    /// Shape function values at point `q` (all nine; zero outside the support).
    #[inline]
    pub fn values(&self, q: usize) -> &[f64; N_NODES] {
        &self.ref_values[q]
    }

    /// Physical gradients at point `q`.
    #[inline]
    pub fn grads(&self, q: usize) -> &[[f64; 2]; N_NODES] {
        &self.grads[q]
    }

    /// Local nodes whose shape functions may be nonzero at point `q`.
    #[inline]
    pub fn support(&self, q: usize) -> &'static [usize] {
        self.support[q]
    }

    /// Physical position of point `q`.
    #[inline]
    pub fn point(&self, q: usize) -> [f64; 2] {
        self.points[q]
    }

    /// Jacobian determinant times quadrature weight at point `q`.
    #[inline]
    pub fn jxw(&self, q: usize) -> f64 {
        self.jxw[q]
    }

    /// Reference position of point `q` on the patch.
    #[inline]
    pub fn reference_point(&self, q: usize) -> [f64; 2] {
        self.quad.points[q]
    }

    /// Tables for the P1 element on `n_triangles` triangles of a patch (the locally modified
    /// patches of [`crate::ips::modified`]), [`TRIANGLE_RULE`] on each of the `4^depth`
    /// sub-triangles of every triangle (midpoint subdivision); filled by
    /// [`Self::reinit_triangles`]. Points `q` of triangle `t` are
    /// `t * m .. (t + 1) * m` with `m = 6 · 4^depth` ([`Self::points_per_triangle`]).
    pub fn triangles(n_triangles: usize, depth: u32) -> Self {
        let tri_rule = subdivided_triangle_rule(depth);
        let n = n_triangles * tri_rule.len();
        Self {
            fe: FeQ::Q1,
            quad: Quadrature {
                points: vec![[0.0; 2]; n],
                weights: vec![0.0; n],
            },
            ref_values: vec![[0.0; N_NODES]; n],
            ref_grads: vec![[[0.0; 2]; N_NODES]; n],
            support: vec![&CHILD_NODES[0][..]; n],
            points: vec![[0.0; 2]; n],
            grads: vec![[[0.0; 2]; N_NODES]; n],
            jxw: vec![0.0; n],
            tri_rule,
        }
    }

    /// Quadrature points per triangle of [`Self::triangles`].
    pub fn points_per_triangle(&self) -> usize {
        self.tri_rule.len()
    }

    /// P1 on the straight triangles `triangles = [(local nodes (counterclockwise), cell)]` with
    /// the node positions `nodes`: per point the three barycentric values, the constant
    /// gradients and `JxW`; the support is the triangle's cell ([`CHILD_NODES`]), whose fourth
    /// node has value and gradient zero. The reference points are the unmodified patch's
    /// reference positions of the same barycentric combinations. Returns the smallest triangle
    /// area (non-positive: degenerate or inverted).
    ///
    /// # Panics
    /// If `triangles` does not have the length given to [`Self::triangles`].
    pub fn reinit_triangles(
        &mut self,
        nodes: &[[f64; 2]; N_NODES],
        triangles: &[([usize; 3], usize)],
    ) -> f64 {
        let nq = self.tri_rule.len();
        assert_eq!(triangles.len() * nq, self.points.len());
        let mut min_area = f64::INFINITY;
        for (t, &(tri, cell)) in triangles.iter().enumerate() {
            let p = tri.map(|k| nodes[k]);
            let r = tri.map(|k| [(k % 3) as f64 * 0.5, (k / 3) as f64 * 0.5]);
            let det = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
            min_area = min_area.min(0.5 * det);
            // Gradients of the barycentric coordinates.
            let inv = 1.0 / det;
            let g = [
                [(p[1][1] - p[2][1]) * inv, (p[2][0] - p[1][0]) * inv],
                [(p[2][1] - p[0][1]) * inv, (p[0][0] - p[2][0]) * inv],
                [(p[0][1] - p[1][1]) * inv, (p[1][0] - p[0][0]) * inv],
            ];
            for (i, &(lam, w)) in self.tri_rule.iter().enumerate() {
                let q = t * nq + i;
                let mut x = [0.0; 2];
                let mut xr = [0.0; 2];
                self.ref_values[q] = [0.0; N_NODES];
                self.grads[q] = [[0.0; 2]; N_NODES];
                for j in 0..3 {
                    self.ref_values[q][tri[j]] = lam[j];
                    self.grads[q][tri[j]] = g[j];
                    for a in 0..2 {
                        x[a] += lam[j] * p[j][a];
                        xr[a] += lam[j] * r[j][a];
                    }
                }
                self.points[q] = x;
                self.quad.points[q] = xr;
                self.quad.weights[q] = w;
                self.jxw[q] = 0.5 * det * w;
                self.support[q] = &CHILD_NODES[cell];
            }
        }
        min_area
    }
}

/// [`TRIANGLE_RULE`] on each of the `4^depth` sub-triangles of the midpoint subdivision of a
/// triangle, in barycentric coordinates.
fn subdivided_triangle_rule(depth: u32) -> Vec<([f64; 3], f64)> {
    let m = 1usize << depth;
    let h = 1.0 / m as f64;
    let w_scale = h * h;
    let mut rule = Vec::with_capacity(m * m * TRIANGLE_RULE.len());
    // Sub-triangles in the (λ1, λ2) lattice: "up" (i, j), (i+1, j), (i, j+1) and "down"
    // (i+1, j), (i+1, j+1), (i, j+1).
    let mut push = |c: [[f64; 2]; 3]| {
        for &(lam, w) in &TRIANGLE_RULE {
            let l1 = lam[0] * c[0][0] + lam[1] * c[1][0] + lam[2] * c[2][0];
            let l2 = lam[0] * c[0][1] + lam[1] * c[1][1] + lam[2] * c[2][1];
            rule.push(([1.0 - l1 - l2, l1, l2], w * w_scale));
        }
    };
    for j in 0..m {
        for i in 0..m - j {
            let (x, y) = (i as f64 * h, j as f64 * h);
            push([[x, y], [x + h, y], [x, y + h]]);
            if i + j + 1 < m {
                push([[x + h, y], [x + h, y + h], [x, y + h]]);
            }
        }
    }
    rule
}

/// The symmetric 6-point rule on a triangle, exact for degree 4 (Dunavant 1985): barycentric
/// coordinates and weights (summing to 1; times the area).
pub const TRIANGLE_RULE: [([f64; 3], f64); 6] = {
    const A1: f64 = 0.816_847_572_980_459;
    const B1: f64 = 0.091_576_213_509_771;
    const W1: f64 = 0.109_951_743_655_322;
    const A2: f64 = 0.108_103_018_168_070;
    const B2: f64 = 0.445_948_490_915_965;
    const W2: f64 = 0.223_381_589_678_011;
    [
        ([A1, B1, B1], W1),
        ([B1, A1, B1], W1),
        ([B1, B1, A1], W1),
        ([A2, B2, B2], W2),
        ([B2, A2, B2], W2),
        ([B2, B2, A2], W2),
    ]
};

/// Maps a reference point of a patch to physical coordinates (isoparametric map of `fe`).
pub fn map_point(fe: FeQ, nodes: &[[f64; 2]; N_NODES], p: [f64; 2]) -> [f64; 2] {
    let (v, _) = fe.shape(p);
    let mut x = [0.0; 2];
    for n in fe.support(p) {
        x[0] += v[*n] * nodes[*n][0];
        x[1] += v[*n] * nodes[*n][1];
    }
    x
}

/// Finds the reference point of a physical point `x` on a patch by Newton's method on the
/// isoparametric map. Returns `None` if it does not converge or the point lies outside the
/// patch (with a small tolerance).
pub fn inverse_map(fe: FeQ, nodes: &[[f64; 2]; N_NODES], x: [f64; 2]) -> Option<[f64; 2]> {
    inverse_map_within(fe, nodes, x, 0.0).map(|p| [p[0].clamp(0.0, 1.0), p[1].clamp(0.0, 1.0)])
}

/// The reference point of `x` like [`inverse_map`], but also for points up to `margin` (in
/// reference coordinates) outside the cell, by the map's extension; the point is returned
/// unclamped. `None` if `x` lies farther outside or the Newton iteration fails.
pub fn inverse_map_within(
    fe: FeQ,
    nodes: &[[f64; 2]; N_NODES],
    x: [f64; 2],
    margin: f64,
) -> Option<[f64; 2]> {
    let mut p = [0.5, 0.5];
    for _ in 0..30 {
        let (v, g) = fe.shape(p);
        let mut r = [-x[0], -x[1]];
        let mut jac = [[0.0; 2]; 2];
        for n in 0..N_NODES {
            for i in 0..2 {
                r[i] += nodes[n][i] * v[n];
                jac[i][0] += nodes[n][i] * g[n][0];
                jac[i][1] += nodes[n][i] * g[n][1];
            }
        }
        let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
        if det.abs() < 1e-300 {
            return None;
        }
        let ds = (jac[1][1] * r[0] - jac[0][1] * r[1]) / det;
        let dt = (-jac[1][0] * r[0] + jac[0][0] * r[1]) / det;
        p = [p[0] - ds, p[1] - dt];
        // Keep Q1 iterates in a sane range; points far outside are rejected below.
        p = [p[0].clamp(-1.0, 2.0), p[1].clamp(-1.0, 2.0)];
        if ds.abs() + dt.abs() < 1e-14 {
            break;
        }
    }
    let tol = 1e-10 + margin;
    let inside = p.iter().all(|&c| (-tol..=1.0 + tol).contains(&c));
    if !inside {
        return None;
    }
    let y = map_point(fe, nodes, p);
    let scale = nodes
        .iter()
        .fold(0.0f64, |m, n| m.max(n[0].abs()).max(n[1].abs()))
        .max(1.0);
    ((y[0] - x[0]).abs() + (y[1] - x[1]).abs() < 1e-9 * scale).then_some(p)
}

#[cfg(test)]
mod tests {

    /// The subdivided triangle rules integrate degree-4 polynomials exactly, and P1 on the
    /// triangles of a patch reproduces linear functions with their gradients.
    #[test]
    fn triangle_rules_and_p1_on_patch_triangles() {
        // A skewed patch split into eight triangles (cell diagonals a–d).
        let nodes: [[f64; 2]; N_NODES] = std::array::from_fn(|k| {
            let (s, t) = ((k % 3) as f64 * 0.5, (k / 3) as f64 * 0.5);
            [0.3 + s + 0.1 * t, -0.2 + 0.05 * s + 0.8 * t]
        });
        let mut tris = Vec::new();
        for (cell, &[a, b, c, d]) in CHILD_NODES.iter().enumerate() {
            tris.push(([a, b, d], cell));
            tris.push(([a, d, c], cell));
        }
        for depth in 0..3 {
            let mut fv = FeValues::triangles(8, depth);
            assert_eq!(fv.points_per_triangle(), 6 << (2 * depth));
            assert!(fv.reinit_triangles(&nodes, &tris) > 0.0);
            // Exact integrals over the polygon via the triangles' own exact rule at depth 0
            // agree with every depth for x⁴ + x y³ (degree 4).
            let f = |x: [f64; 2]| x[0].powi(4) + x[0] * x[1].powi(3);
            let mut ref_fv = FeValues::triangles(8, 0);
            ref_fv.reinit_triangles(&nodes, &tris);
            let int = |fv: &FeValues| {
                (0..fv.n_points())
                    .map(|q| f(fv.point(q)) * fv.jxw(q))
                    .sum::<f64>()
            };
            assert!((int(&fv) - int(&ref_fv)).abs() < 1e-13, "depth {depth}");
            // Area of the patch (the straight-sided polygon of its nine nodes).
            let area: f64 = (0..fv.n_points()).map(|q| fv.jxw(q)).sum();
            let exact: f64 = tris
                .iter()
                .map(|(t, _)| {
                    let p = t.map(|k| nodes[k]);
                    0.5 * ((p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                        - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]))
                })
                .sum();
            assert!((area - exact).abs() < 1e-14);
            // P1 reproduces l(x) = 2 + 3x - y and its gradient.
            let l = |x: [f64; 2]| 2.0 + 3.0 * x[0] - x[1];
            for q in 0..fv.n_points() {
                let (v, g) = (fv.values(q), fv.grads(q));
                let val: f64 = (0..N_NODES).map(|k| v[k] * l(nodes[k])).sum();
                let gx: f64 = (0..N_NODES).map(|k| g[k][0] * l(nodes[k])).sum();
                let gy: f64 = (0..N_NODES).map(|k| g[k][1] * l(nodes[k])).sum();
                assert!((val - l(fv.point(q))).abs() < 1e-13);
                assert!((gx - 3.0).abs() < 1e-12 && (gy + 1.0).abs() < 1e-12);
                assert!(fv
                    .support(q)
                    .iter()
                    .all(|k| CHILD_NODES[tris[q / fv.points_per_triangle()].1].contains(k)));
            }
        }
    }
    use super::*;

    fn skewed_patch() -> [[f64; 2]; 9] {
        // A bilinear image of [0,1]^2: x = 2s + 0.3t + 0.2st, y = 0.1s + t.
        let f = |s: f64, t: f64| [2.0 * s + 0.3 * t + 0.2 * s * t, 0.1 * s + t];
        let mut n = [[0.0; 2]; 9];
        for b in 0..3 {
            for a in 0..3 {
                n[a + 3 * b] = f(a as f64 / 2.0, b as f64 / 2.0);
            }
        }
        n
    }

    #[test]
    fn area_and_gradients_of_linear_functions() {
        let nodes = skewed_patch();
        for fe in [FeQ::Q1, FeQ::Q2] {
            let mut fv = FeValues::standard(fe);
            assert!(fv.reinit(&nodes) > 0.0);
            // Area of the bilinear patch = ∫ det J = 2*1 - 0.3*0.1 + (0.2*1)/2 ... compute exactly:
            // det = (2 + 0.2t)(1) - (0.3 + 0.2s)(0.1) → mean = 2 + 0.1 - 0.03 - 0.01 = 2.06.
            let area: f64 = (0..fv.n_points()).map(|q| fv.jxw(q)).sum();
            assert!((area - 2.06).abs() < 1e-13, "{fe:?}: {area}");
            // The interpolant of f = 3x - 2y has gradient (3, -2) everywhere.
            let coef: Vec<f64> = nodes.iter().map(|x| 3.0 * x[0] - 2.0 * x[1]).collect();
            for q in 0..fv.n_points() {
                let g = fv.grads(q);
                let gx: f64 = (0..9).map(|n| coef[n] * g[n][0]).sum();
                let gy: f64 = (0..9).map(|n| coef[n] * g[n][1]).sum();
                assert!((gx - 3.0).abs() < 1e-12 && (gy + 2.0).abs() < 1e-12);
            }
        }
    }

    #[test]
    fn inverse_map_round_trip() {
        let nodes = skewed_patch();
        for fe in [FeQ::Q1, FeQ::Q2] {
            for p in [[0.1, 0.2], [0.7, 0.4], [0.5, 0.5], [1.0, 0.0]] {
                let x = map_point(fe, &nodes, p);
                let q = inverse_map(fe, &nodes, x).unwrap();
                assert!((q[0] - p[0]).abs() < 1e-10 && (q[1] - p[1]).abs() < 1e-10);
            }
            assert!(inverse_map(fe, &nodes, [5.0, 5.0]).is_none());
        }
    }
}

/// Shape functions on one face of a patch: points, values, gradients, `JxW` and outward normals.
#[derive(Clone, Debug)]
pub struct FaceValues {
    fe: FeQ,
    n_1d: usize,
    ref_points: Vec<[f64; 2]>,
    weights: Vec<f64>,
    values: Vec<[f64; N_NODES]>,
    grads: Vec<[[f64; 2]; N_NODES]>,
    points: Vec<[f64; 2]>,
    normals: Vec<[f64; 2]>,
    jxw: Vec<f64>,
}

impl FaceValues {
    /// Face values with `n_1d` Gauss points on each of the two cell edges of a patch face.
    pub fn new(fe: FeQ, n_1d: usize) -> Self {
        let m = 2 * n_1d;
        Self {
            fe,
            n_1d,
            ref_points: vec![[0.0; 2]; m],
            weights: vec![0.0; m],
            values: vec![[0.0; N_NODES]; m],
            grads: vec![[[0.0; 2]; N_NODES]; m],
            points: vec![[0.0; 2]; m],
            normals: vec![[0.0; 2]; m],
            jxw: vec![0.0; m],
        }
    }

    /// Number of points.
    pub fn n_points(&self) -> usize {
        self.points.len()
    }

    /// Evaluates on face `f` (numbered as in [`crate::mesh::coarse`]) of the patch `nodes`.
    pub fn reinit(&mut self, nodes: &[[f64; 2]; N_NODES], f: usize) {
        self.reinit_pieces(nodes, f, &[(0.0, 0.5), (0.5, 1.0)]);
    }

    /// [`Self::reinit`] with the face additionally split at the face parameters `breaks`
    /// (in `(0, 1)`, the face's two cell edges being `[0, 1/2]` and `[1/2, 1]`): `n_1d` Gauss
    /// points on every piece, for integrands that jump at known points of the face.
    pub fn reinit_split(&mut self, nodes: &[[f64; 2]; N_NODES], f: usize, breaks: &[f64]) {
        let mut ends = vec![0.0, 0.5, 1.0];
        ends.extend(breaks.iter().copied().filter(|&t| t > 0.0 && t < 1.0));
        ends.sort_by(f64::total_cmp);
        ends.dedup();
        let pieces: Vec<(f64, f64)> = ends.windows(2).map(|w| (w[0], w[1])).collect();
        self.reinit_pieces(nodes, f, &pieces);
    }

    /// `n_1d` Gauss points on each piece `[a, b]` of the face parameter.
    fn reinit_pieces(&mut self, nodes: &[[f64; 2]; N_NODES], f: usize, pieces: &[(f64, f64)]) {
        let (x1, w1) = super::quadrature::gauss_1d(self.n_1d);
        let m = x1.len() * pieces.len();
        for v in [&mut self.ref_points, &mut self.points, &mut self.normals] {
            v.resize(m, [0.0; 2]);
        }
        self.weights.resize(m, 0.0);
        self.jxw.resize(m, 0.0);
        self.values.resize(m, [0.0; N_NODES]);
        self.grads.resize(m, [[0.0; 2]; N_NODES]);
        let mut k = 0;
        for &(a, b) in pieces {
            for (t, w) in x1.iter().zip(&w1) {
                // Gauss points on [0, 1] (weights summing to 1) mapped onto [a, b].
                let t = a + (b - a) * t;
                let p = match f {
                    0 => [0.0, t],
                    1 => [1.0, t],
                    2 => [t, 0.0],
                    _ => [t, 1.0],
                };
                self.ref_points[k] = p;
                self.weights[k] = (b - a) * w;
                k += 1;
            }
        }
        for q in 0..self.points.len() {
            let (v, g) = self.fe.shape(self.ref_points[q]);
            let mut x = [0.0; 2];
            let mut jac = [[0.0; 2]; 2];
            for n in 0..N_NODES {
                for i in 0..2 {
                    x[i] += nodes[n][i] * v[n];
                    jac[i][0] += nodes[n][i] * g[n][0];
                    jac[i][1] += nodes[n][i] * g[n][1];
                }
            }
            let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
            let (a, b, c, d) = (jac[0][0], jac[0][1], jac[1][0], jac[1][1]);
            for n in 0..N_NODES {
                let (gs, gt) = (g[n][0], g[n][1]);
                self.grads[q][n] = [(d * gs - c * gt) / det, (-b * gs + a * gt) / det];
            }
            // Tangent along the face parameter.
            let tan = if f < 2 {
                [jac[0][1], jac[1][1]]
            } else {
                [jac[0][0], jac[1][0]]
            };
            let len = tan[0].hypot(tan[1]);
            self.normals[q] = if f == 1 || f == 2 {
                [tan[1] / len, -tan[0] / len]
            } else {
                [-tan[1] / len, tan[0] / len]
            };
            self.values[q] = v;
            self.points[q] = x;
            self.jxw[q] = len * self.weights[q];
        }
    }

    /// Values at point `q`.
    #[inline]
    pub fn values(&self, q: usize) -> &[f64; N_NODES] {
        &self.values[q]
    }

    /// Physical gradients at point `q`.
    #[inline]
    pub fn grads(&self, q: usize) -> &[[f64; 2]; N_NODES] {
        &self.grads[q]
    }

    /// Outward unit normal at point `q`.
    #[inline]
    pub fn normal(&self, q: usize) -> [f64; 2] {
        self.normals[q]
    }

    /// Physical position of point `q`.
    #[inline]
    pub fn point(&self, q: usize) -> [f64; 2] {
        self.points[q]
    }

    /// Length element times weight at point `q`.
    #[inline]
    pub fn jxw(&self, q: usize) -> f64 {
        self.jxw[q]
    }
}

#[cfg(test)]
mod face_tests {
    use super::*;

    #[test]
    fn face_lengths_and_normals_of_unit_square() {
        let mut nodes = [[0.0; 2]; 9];
        for b in 0..3 {
            for a in 0..3 {
                nodes[a + 3 * b] = [a as f64 / 2.0 * 2.0, b as f64 / 2.0];
            }
        }
        let expect = [[-1.0, 0.0], [1.0, 0.0], [0.0, -1.0], [0.0, 1.0]];
        let lens = [1.0, 1.0, 2.0, 2.0];
        for fe in [FeQ::Q1, FeQ::Q2] {
            let mut fv = FaceValues::new(fe, 2);
            for f in 0..4 {
                fv.reinit(&nodes, f);
                let len: f64 = (0..fv.n_points()).map(|q| fv.jxw(q)).sum();
                assert!((len - lens[f]).abs() < 1e-14);
                for q in 0..fv.n_points() {
                    let n = fv.normal(q);
                    assert!(
                        (n[0] - expect[f][0]).abs() < 1e-14 && (n[1] - expect[f][1]).abs() < 1e-14
                    );
                }
            }
        }
    }

    #[test]
    fn split_face_integrates_a_jump_exactly() {
        // Face 2 (bottom, y = 0) of the patch [0, 2] x [0, 1]; the integrand x² for x < 0.7,
        // 5 for x > 0.7: exact with the split at t = 0.35, not without.
        let mut nodes = [[0.0; 2]; 9];
        for b in 0..3 {
            for a in 0..3 {
                nodes[a + 3 * b] = [a as f64, b as f64 / 2.0];
            }
        }
        let exact = 0.7f64.powi(3) / 3.0 + 5.0 * 1.3;
        let integral = |fv: &FaceValues| -> f64 {
            (0..fv.n_points())
                .map(|q| {
                    let x = fv.point(q)[0];
                    fv.jxw(q) * if x < 0.7 { x * x } else { 5.0 }
                })
                .sum()
        };
        let mut fv = FaceValues::new(FeQ::Q1, 2);
        fv.reinit_split(&nodes, 2, &[0.35]);
        assert_eq!(fv.n_points(), 6);
        assert!((integral(&fv) - exact).abs() < 1e-13, "{}", integral(&fv));
        fv.reinit(&nodes, 2);
        assert_eq!(fv.n_points(), 4);
        assert!((integral(&fv) - exact).abs() > 1e-3);
    }
}
