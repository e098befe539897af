//! Reference solid domains $\hat{\mathcal S}$ for the Initial Point Set.
//!
//! # What this module owns
//!
//! Exact geometric descriptions of the solid in its reference configuration. By the Initial Point
//! Set (Definition 6.6 of the seed) a point $x\in\Omega$ belongs to the solid $\mathcal S(t)$ iff
//! $$\Phi_{\rm IPS}(x,t) = x - \mathbf u(x,t) \in \hat{\mathcal S},$$
//! i.e. the characteristic function of (6.7) is
//! $\chi_s(x,t) = [\,x - \mathbf u(x,t)\in\hat{\mathcal S}\,]$. This module answers only the
//! question "is $\hat x$ in $\hat{\mathcal S}$, and how far from its boundary?"; evaluating
//! $x - \mathbf u_h(x)$ and deciding which cells are cut belong to the rest of `ips`.
//!
//! # Conventions
//!
//! Every shape provides a signed distance-like function $d$ with
//! $$d(\hat x) < 0 \iff \hat x\in\hat{\mathcal S}\ (\text{open interior}),\qquad
//!   d = 0 \text{ on } \partial\hat{\mathcal S},\qquad d>0 \text{ outside}.$$
//! For [`Disk`] and [`Rectangle`] $d$ is the *exact* Euclidean signed distance (corners
//! included). The set operations combine operands by
//! $$d_{A\cup B} = \min(d_A,d_B),\qquad d_{A\cap B} = \max(d_A,d_B),\qquad
//!   d_{A\setminus B} = \max(d_A,-d_B),$$
//! which are **not** exact distances: only the sign and the zero level set are exact. Since each
//! is 1-Lipschitz and vanishes on the boundary, $|d(\hat x)| \le \operatorname{dist}(\hat x,
//! \partial\hat{\mathcal S})$ — a conservative bound: $|d(\hat x)| > r$ proves that the ball of
//! radius $r$ around $\hat x$ does not meet the boundary. (The union is exact outside, the
//! intersection and difference exact inside.)
//!
//! Points are `[f64; 2]`; bounding boxes are `(min, max)` corners and always contain the shape
//! (for set operations they may be larger than the tight box).

use std::f64::consts::PI;

/// A reference solid domain $\hat{\mathcal S}\subset\mathbb R^2$ (Definition 6.6).
///
/// Implementors are immutable geometry, shared across assembly threads.
pub trait ReferenceSolid: Send + Sync {
    /// Signed distance-like function: negative inside, zero on the boundary, positive outside.
    /// Exact or a conservative lower bound of the distance, see the module docs.
    fn signed_distance(&self, x: [f64; 2]) -> f64;

    /// `true` iff `x` lies in the open interior, i.e. `signed_distance(x) < 0`.
    fn contains(&self, x: [f64; 2]) -> bool {
        self.signed_distance(x) < 0.0
    }

    /// An axis-aligned box `(min, max)` containing the shape.
    fn bounding_box(&self) -> ([f64; 2], [f64; 2]);

    /// Boundary as closed polylines (first point repeated at the end), for plots. `n` controls
    /// the resolution of curved parts. The default returns no curves; shapes whose boundary
    /// cannot be written down simply keep it.
    fn boundary_polyline(&self, n: usize) -> Vec<Vec<[f64; 2]>> {
        let _ = n;
        Vec::new()
    }

    /// Corners of the boundary (points where it is not smooth), for the locally modified
    /// patches ([`crate::ips::modified`]), which put a node on them. The default: none.
    fn corners(&self) -> Vec<[f64; 2]> {
        Vec::new()
    }
}

/// The corners of `a` that lie on the boundary of the set combination (neither strictly
/// inside nor strictly outside it by more than rounding).
fn boundary_corners(of: &[&dyn ReferenceSolid], result: &dyn ReferenceSolid) -> Vec<[f64; 2]> {
    of.iter()
        .flat_map(|s| s.corners())
        .filter(|&c| result.signed_distance(c).abs() <= 1e-12)
        .collect()
}

/// Disk $\{\hat x : |\hat x - c| < r\}$; exact signed distance $|\hat x - c| - r$.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Disk {
    /// Centre $c$.
    pub center: [f64; 2],
    /// Radius $r > 0$.
    pub radius: f64,
}

impl ReferenceSolid for Disk {
    fn signed_distance(&self, x: [f64; 2]) -> f64 {
        (x[0] - self.center[0]).hypot(x[1] - self.center[1]) - self.radius
    }

    fn bounding_box(&self) -> ([f64; 2], [f64; 2]) {
        let [cx, cy] = self.center;
        let r = self.radius;
        ([cx - r, cy - r], [cx + r, cy + r])
    }

    /// One counter-clockwise circle with `max(n, 3)` distinct points.
    fn boundary_polyline(&self, n: usize) -> Vec<Vec<[f64; 2]>> {
        let n = n.max(3);
        let arc = (0..=n)
            .map(|i| {
                let t = 2.0 * PI * (i % n) as f64 / n as f64;
                [
                    self.center[0] + self.radius * t.cos(),
                    self.center[1] + self.radius * t.sin(),
                ]
            })
            .collect();
        vec![arc]
    }
}

impl Disk {
    /// Signed area of `polygon ∩ disk` (positive for a counter-clockwise polygon, negative for a
    /// clockwise one; the polygon may be any simple polygon, closed implicitly). Exact up to
    /// rounding: the sum over the edges `[p, q]` of the signed area of the disk's intersection
    /// with the triangle `(c, p, q)`, each split at its crossings of the circle into straight
    /// pieces inside (triangle area) and pieces outside (sector area).
    pub fn polygon_overlap_area(&self, polygon: &[[f64; 2]]) -> f64 {
        let [cx, cy] = self.center;
        let r2 = self.radius * self.radius;
        let n = polygon.len();
        let mut area = 0.0;
        for i in 0..n {
            let a = [polygon[i][0] - cx, polygon[i][1] - cy];
            let b = [polygon[(i + 1) % n][0] - cx, polygon[(i + 1) % n][1] - cy];
            // |a + t d|² = r²: t² |d|² + 2 t a·d + |a|² − r² = 0.
            let d = [b[0] - a[0], b[1] - a[1]];
            let dd = d[0] * d[0] + d[1] * d[1];
            let mut cuts = [0.0, 1.0, 1.0, 1.0];
            let mut n_cuts = 1;
            if dd > 0.0 {
                let ad = a[0] * d[0] + a[1] * d[1];
                let disc = ad * ad - dd * (a[0] * a[0] + a[1] * a[1] - r2);
                if disc > 0.0 {
                    let s = disc.sqrt();
                    for t in [(-ad - s) / dd, (-ad + s) / dd] {
                        if t > 0.0 && t < 1.0 {
                            cuts[n_cuts] = t;
                            n_cuts += 1;
                        }
                    }
                }
            }
            cuts[n_cuts] = 1.0;
            for k in 0..n_cuts {
                let (t0, t1) = (cuts[k], cuts[k + 1]);
                let p = [a[0] + t0 * d[0], a[1] + t0 * d[1]];
                let q = [a[0] + t1 * d[0], a[1] + t1 * d[1]];
                let cross = p[0] * q[1] - p[1] * q[0];
                let tm = 0.5 * (t0 + t1);
                let m = [a[0] + tm * d[0], a[1] + tm * d[1]];
                if m[0] * m[0] + m[1] * m[1] <= r2 {
                    area += 0.5 * cross;
                } else {
                    let dot = p[0] * q[0] + p[1] * q[1];
                    area += 0.5 * r2 * cross.atan2(dot);
                }
            }
        }
        area
    }
}

/// Axis-aligned rectangle $(\text{min}_0,\text{max}_0)\times(\text{min}_1,\text{max}_1)$ with
/// exact signed distance (Euclidean distance to the nearest corner outside a corner region).
///
/// Invariant: `min[i] < max[i]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rectangle {
    /// Lower-left corner.
    pub min: [f64; 2],
    /// Upper-right corner.
    pub max: [f64; 2],
}

impl ReferenceSolid for Rectangle {
    fn signed_distance(&self, x: [f64; 2]) -> f64 {
        debug_assert!(self.min[0] < self.max[0] && self.min[1] < self.max[1]);
        // q_i > 0: outside the slab in direction i, by q_i.
        let q = [0, 1].map(|i| {
            let c = 0.5 * (self.min[i] + self.max[i]);
            let h = 0.5 * (self.max[i] - self.min[i]);
            (x[i] - c).abs() - h
        });
        let outside = q[0].max(0.0).hypot(q[1].max(0.0));
        let inside = q[0].max(q[1]).min(0.0);
        outside + inside
    }

    fn bounding_box(&self) -> ([f64; 2], [f64; 2]) {
        (self.min, self.max)
    }

    /// The four corners counter-clockwise (closed, 5 points); `n` is ignored.
    fn boundary_polyline(&self, _n: usize) -> Vec<Vec<[f64; 2]>> {
        let ([x0, y0], [x1, y1]) = (self.min, self.max);
        vec![vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]]]
    }

    fn corners(&self) -> Vec<[f64; 2]> {
        let ([x0, y0], [x1, y1]) = (self.min, self.max);
        vec![[x0, y0], [x1, y0], [x1, y1], [x0, y1]]
    }
}

/// Union $A\cup B$, $d = \min(d_A, d_B)$ (sign-exact; exact distance outside only).
pub struct Union(pub Box<dyn ReferenceSolid>, pub Box<dyn ReferenceSolid>);

/// Intersection $A\cap B$, $d = \max(d_A, d_B)$ (sign-exact; exact distance inside only).
pub struct Intersection(pub Box<dyn ReferenceSolid>, pub Box<dyn ReferenceSolid>);

/// Difference $A\setminus B$ (the first operand minus the second), $d = \max(d_A, -d_B)$.
///
/// Only the sign and the zero level set are exact; the value is a lower bound of the distance
/// (exact inside). Points on $\partial B$ inside $A$ are boundary points ($d = 0$, not contained).
pub struct Difference(pub Box<dyn ReferenceSolid>, pub Box<dyn ReferenceSolid>);

impl ReferenceSolid for Union {
    /// The operands' corners on the boundary of the result (corners where the operands'
    /// boundaries intersect are not listed).
    fn corners(&self) -> Vec<[f64; 2]> {
        boundary_corners(&[self.0.as_ref(), self.1.as_ref()], self)
    }

    fn signed_distance(&self, x: [f64; 2]) -> f64 {
        self.0.signed_distance(x).min(self.1.signed_distance(x))
    }

    /// Union of the operands' boxes.
    fn bounding_box(&self) -> ([f64; 2], [f64; 2]) {
        let (a0, a1) = self.0.bounding_box();
        let (b0, b1) = self.1.bounding_box();
        (
            [a0[0].min(b0[0]), a0[1].min(b0[1])],
            [a1[0].max(b1[0]), a1[1].max(b1[1])],
        )
    }
}

impl ReferenceSolid for Intersection {
    /// The operands' corners on the boundary of the result (corners where the operands'
    /// boundaries intersect are not listed).
    fn corners(&self) -> Vec<[f64; 2]> {
        boundary_corners(&[self.0.as_ref(), self.1.as_ref()], self)
    }

    fn signed_distance(&self, x: [f64; 2]) -> f64 {
        self.0.signed_distance(x).max(self.1.signed_distance(x))
    }

    /// Intersection of the operands' boxes (may be empty, i.e. `min > max`, for disjoint operands).
    fn bounding_box(&self) -> ([f64; 2], [f64; 2]) {
        let (a0, a1) = self.0.bounding_box();
        let (b0, b1) = self.1.bounding_box();
        (
            [a0[0].max(b0[0]), a0[1].max(b0[1])],
            [a1[0].min(b1[0]), a1[1].min(b1[1])],
        )
    }
}

impl ReferenceSolid for Difference {
    /// The operands' corners on the boundary of the result (corners where the operands'
    /// boundaries intersect are not listed).
    fn corners(&self) -> Vec<[f64; 2]> {
        boundary_corners(&[self.0.as_ref(), self.1.as_ref()], self)
    }

    fn signed_distance(&self, x: [f64; 2]) -> f64 {
        self.0.signed_distance(x).max(-self.1.signed_distance(x))
    }

    /// The first operand's box (conservative).
    fn bounding_box(&self) -> ([f64; 2], [f64; 2]) {
        self.0.bounding_box()
    }
}

/// Centre of the cylinder in the Turek–Hron benchmarks.
pub const TUREK_HRON_CYLINDER_CENTER: [f64; 2] = [0.2, 0.2];
/// Radius of the cylinder in the Turek–Hron benchmarks.
pub const TUREK_HRON_CYLINDER_RADIUS: f64 = 0.05;
/// The rectangle from which the cylinder is cut to form the elastic bar.
pub const TUREK_HRON_BAR_RECTANGLE: Rectangle = Rectangle {
    min: [0.2, 0.19],
    max: [0.6, 0.21],
};

/// The elastic bar of the Turek–Hron CSM/FSI benchmarks:
/// $[0.2,0.6]\times[0.19,0.21]$ minus the cylinder $|\hat x - (0.2,0.2)| < 0.05$.
///
/// Its left end lies on the cylinder, at $x = 0.2 + \sqrt{0.05^2-0.01^2}\approx 0.24899$ on the
/// edges $y = 0.19, 0.21$ and at $x = 0.25$ on the axis $y = 0.2$. The bounding box reported is
/// the rectangle's; the closed boundary curve is [`turek_hron_bar_boundary`].
pub fn turek_hron_bar() -> Difference {
    Difference(
        Box::new(TUREK_HRON_BAR_RECTANGLE),
        Box::new(Disk {
            center: TUREK_HRON_CYLINDER_CENTER,
            radius: TUREK_HRON_CYLINDER_RADIUS,
        }),
    )
}

/// Boundary of [`turek_hron_bar`] as one closed counter-clockwise polyline: the three straight
/// edges, then the cylinder arc with `max(n, 2)` segments from $(x_l, 0.21)$ to $(x_l, 0.19)$,
/// $x_l = 0.2 + \sqrt{0.05^2 - 0.01^2}$.
pub fn turek_hron_bar_boundary(n: usize) -> Vec<Vec<[f64; 2]>> {
    let n = n.max(2);
    let [cx, cy] = TUREK_HRON_CYLINDER_CENTER;
    let r = TUREK_HRON_CYLINDER_RADIUS;
    let Rectangle {
        min: [_, y0],
        max: [x1, y1],
    } = TUREK_HRON_BAR_RECTANGLE;
    let half_angle = ((y1 - cy) / r).asin();
    let xl = cx + r * half_angle.cos();
    let mut curve = vec![[xl, y0], [x1, y0], [x1, y1], [xl, y1]];
    for i in 1..n {
        let t = half_angle * (1.0 - 2.0 * i as f64 / n as f64);
        curve.push([cx + r * t.cos(), cy + r * t.sin()]);
    }
    curve.push([xl, y0]);
    vec![curve]
}

/// The falling ball: disk with centre $(0,0)$ and radius $0.4$.
pub fn falling_ball() -> Disk {
    Disk {
        center: [0.0, 0.0],
        radius: 0.4,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const TOL: f64 = 1e-14;

    #[test]
    fn disk_signs_and_exact_distances() {
        let d = Disk {
            center: [1.0, -2.0],
            radius: 0.5,
        };
        assert!((d.signed_distance([1.0, -2.0]) + 0.5).abs() < TOL);
        assert!((d.signed_distance([1.3, -2.4]) - 0.0).abs() < TOL);
        assert!((d.signed_distance([4.0, 2.0]) - 4.5).abs() < TOL);
        assert!((d.signed_distance([1.0, -1.8]) + 0.3).abs() < TOL);
        assert!(d.contains([1.2, -2.0]) && !d.contains([1.6, -2.0]));
        assert_eq!(d.bounding_box(), ([0.5, -2.5], [1.5, -1.5]));
        let ball = falling_ball();
        assert_eq!((ball.center, ball.radius), ([0.0, 0.0], 0.4));
        assert!(ball.contains([0.0, 0.39]) && !ball.contains([0.3, 0.3]));
    }

    #[test]
    fn rectangle_exact_signed_distance() {
        let r = Rectangle {
            min: [0.0, 0.0],
            max: [2.0, 1.0],
        };
        // inside: distance to the nearest edge
        assert!((r.signed_distance([1.0, 0.5]) + 0.5).abs() < TOL);
        assert!((r.signed_distance([0.2, 0.5]) + 0.2).abs() < TOL);
        assert!((r.signed_distance([1.5, 0.9]) + 0.1).abs() < 1e-12);
        // on edges and corners
        assert!(r.signed_distance([2.0, 0.3]).abs() < TOL);
        assert!(r.signed_distance([0.0, 0.0]).abs() < TOL);
        // outside an edge
        assert!((r.signed_distance([1.0, 1.7]) - 0.7).abs() < 1e-12);
        assert!((r.signed_distance([-0.3, 0.5]) - 0.3).abs() < TOL);
        // outside a corner: Euclidean distance to the corner
        assert!((r.signed_distance([2.3, 1.4]) - 0.5).abs() < 1e-12);
        assert!((r.signed_distance([-3.0, -4.0]) - 5.0).abs() < TOL);
        assert!(r.contains([1.9, 0.1]) && !r.contains([2.1, 0.1]));
        let poly = r.boundary_polyline(0);
        assert_eq!(poly[0].len(), 5);
        assert!(poly[0].iter().all(|&p| r.signed_distance(p).abs() < TOL));
    }

    #[test]
    fn set_operations_signs() {
        let a = || {
            Box::new(Disk {
                center: [0.0, 0.0],
                radius: 1.0,
            }) as Box<dyn ReferenceSolid>
        };
        let b = || {
            Box::new(Disk {
                center: [1.0, 0.0],
                radius: 1.0,
            }) as Box<dyn ReferenceSolid>
        };
        let (u, i, d) = (
            Union(a(), b()),
            Intersection(a(), b()),
            Difference(a(), b()),
        );
        let in_a_only = [-0.5, 0.0];
        let in_both = [0.5, 0.0];
        let in_b_only = [1.5, 0.0];
        let outside = [0.5, 3.0];
        assert!(u.contains(in_a_only) && u.contains(in_both) && u.contains(in_b_only));
        assert!(!u.contains(outside));
        assert!(!i.contains(in_a_only) && i.contains(in_both) && !i.contains(in_b_only));
        assert!(d.contains(in_a_only) && !d.contains(in_both) && !d.contains(in_b_only));
        assert!(!d.contains(outside) && !i.contains(outside));
        // Exact where promised: union outside, intersection inside.
        assert!((u.signed_distance([3.0, 0.0]) - 1.0).abs() < TOL);
        assert!((i.signed_distance([0.5, 0.0]) + 0.5).abs() < TOL);
        assert_eq!(u.bounding_box(), ([-1.0, -1.0], [2.0, 1.0]));
        assert_eq!(i.bounding_box(), ([0.0, -1.0], [1.0, 1.0]));
        assert_eq!(d.bounding_box(), ([-1.0, -1.0], [1.0, 1.0]));
        assert!(d.boundary_polyline(10).is_empty());
    }

    #[test]
    fn turek_hron_bar_membership() {
        let bar = turek_hron_bar();
        assert!(bar.contains([0.5, 0.2]));
        assert!(!bar.contains([0.22, 0.2])); // inside the cylinder
        assert!(!bar.contains([0.5, 0.22])); // above the bar
        assert!(!bar.contains([0.61, 0.2])); // beyond the tip
        assert!(bar.contains([0.2505, 0.2])); // just right of the cylinder on the axis
        assert!(!bar.contains([0.2495, 0.2]));
        // Exact inside value far from the cylinder: distance to the nearest long edge.
        assert!((bar.signed_distance([0.4, 0.205]) + 0.005).abs() < 1e-12);
        let xl = 0.2 + (0.05f64.powi(2) - 0.01f64.powi(2)).sqrt();
        assert!((xl - 0.24899).abs() < 1e-5);
        for p in [[xl, 0.19], [xl, 0.21], [0.25, 0.2], [0.6, 0.2]] {
            assert!(bar.signed_distance(p).abs() < 1e-12, "{p:?}");
        }
    }

    #[test]
    fn disk_polygon_overlap_is_exact() {
        let d = Disk {
            center: [0.3, -0.2],
            radius: 0.4,
        };
        let [cx, cy] = d.center;
        // Inside: the triangle's own area, with the sign of its orientation.
        let tri = [[cx, cy], [cx + 0.1, cy], [cx, cy + 0.2]];
        assert!((d.polygon_overlap_area(&tri) - 0.01).abs() < TOL);
        let rev = [tri[2], tri[1], tri[0]];
        assert!((d.polygon_overlap_area(&rev) + 0.01).abs() < TOL);
        // Around the whole disk: π r².
        let sq = [[-2.0, -2.0], [2.0, -2.0], [2.0, 2.0], [-2.0, 2.0]];
        assert!((d.polygon_overlap_area(&sq) - PI * 0.16).abs() < 1e-13);
        // Disjoint: 0.
        let far = [[3.0, 3.0], [4.0, 3.0], [3.0, 4.0]];
        assert!(d.polygon_overlap_area(&far).abs() < TOL);
        // The half plane above the centre: half the disk.
        let half = [[-2.0, cy], [2.0, cy], [2.0, 2.0], [-2.0, 2.0]];
        assert!((d.polygon_overlap_area(&half) - 0.5 * PI * 0.16).abs() < 1e-13);
        // A segment cut off by the chord at distance s from the centre:
        // r² acos(s/r) − s √(r² − s²).
        let s = 0.25;
        let seg = [[-2.0, cy + s], [2.0, cy + s], [2.0, 2.0], [-2.0, 2.0]];
        let exact = 0.16 * (s / 0.4_f64).acos() - s * (0.16 - s * s).sqrt();
        assert!((d.polygon_overlap_area(&seg) - exact).abs() < 1e-13);
        // The triangles of a grid over the disk sum to π r² (edges crossing twice, vertices
        // inside and outside).
        let n = 7;
        let mut total = 0.0;
        for i in 0..n {
            for j in 0..n {
                let x0 = cx - 0.5 + i as f64 / n as f64;
                let y0 = cy - 0.45 + j as f64 / n as f64;
                let h = 1.0 / n as f64;
                total += d.polygon_overlap_area(&[[x0, y0], [x0 + h, y0], [x0 + h, y0 + h]]);
                total += d.polygon_overlap_area(&[[x0, y0], [x0 + h, y0 + h], [x0, y0 + h]]);
            }
        }
        assert!((total - PI * 0.16).abs() < 1e-13, "{total}");
    }

    #[test]
    fn turek_hron_bar_boundary_is_on_the_zero_level() {
        let bar = turek_hron_bar();
        let curves = turek_hron_bar_boundary(32);
        assert_eq!(curves.len(), 1);
        let c = &curves[0];
        assert_eq!(c.first(), c.last());
        assert_eq!(c.len(), 4 + 31 + 1);
        assert!(c.iter().all(|&p| bar.signed_distance(p).abs() < 1e-12));
        // Counter-clockwise: positive shoelace area. The chords cut off circular segments of
        // total area r²(θ - n sin(θ/n))/2 ≈ r²θ³/(24 n²) (θ the arc's opening angle), which
        // the polygon area exceeds the true area by.
        let area: f64 = c
            .windows(2)
            .map(|w| 0.5 * (w[0][0] * w[1][1] - w[1][0] * w[0][1]))
            .sum();
        let (r, theta, n) = (0.05f64, 2.0 * 0.2f64.asin(), 32.0);
        let chord_excess = 0.5 * r * r * (theta - n * (theta / n).sin());
        assert!(
            (area - bar_area_exact() - chord_excess).abs() < 1e-15,
            "{area}"
        );
    }

    /// Area of the bar: rectangle minus its overlap with the cylinder, in closed form.
    /// With $h = 0.01$ (half height), $r = 0.05$, $x_0 = \sqrt{r^2-h^2}$ the overlap is
    /// $2h x_0 + 2\int_{x_0}^{r}\sqrt{r^2-s^2}\,ds$ (full-height strip, then the circular cap).
    fn bar_area_exact() -> f64 {
        let (h, r) = (0.01f64, 0.05f64);
        let x0 = (r * r - h * h).sqrt();
        let prim = |s: f64| 0.5 * (s * (r * r - s * s).max(0.0).sqrt() + r * r * (s / r).asin());
        0.4 * 0.02 - (2.0 * h * x0 + 2.0 * (prim(r) - prim(x0)))
    }

    #[test]
    fn turek_hron_bar_area() {
        let (h, r) = (0.01f64, 0.05f64);
        // Overlap A = ∫_{0.2}^{0.25} 2 min(h, sqrt(r² - (x-0.2)²)) dx by a fine composite
        // Simpson rule on each smooth piece (the kink is at x0).
        let x0 = (r * r - h * h).sqrt();
        let f = |s: f64| 2.0 * h.min((r * r - s * s).max(0.0).sqrt());
        let simpson = |a: f64, b: f64, n: usize| {
            let dx = (b - a) / n as f64;
            (0..n)
                .map(|k| {
                    let (l, m, rr) = (
                        a + k as f64 * dx,
                        a + (k as f64 + 0.5) * dx,
                        a + (k + 1) as f64 * dx,
                    );
                    dx / 6.0 * (f(l) + 4.0 * f(m) + f(rr))
                })
                .sum::<f64>()
        };
        // The square-root singularity at s = r limits Simpson; 10^6 panels give ~1e-12 relative.
        let overlap = simpson(0.0, x0, 10) + simpson(x0, r, 1_000_000);
        let area_1d = 0.4 * 0.02 - overlap;
        assert!((area_1d - bar_area_exact()).abs() < 1e-10 * bar_area_exact());

        // 2000 x 2000 midpoint grid on the bounding box.
        let bar = turek_hron_bar();
        let ([xa, ya], [xb, yb]) = bar.bounding_box();
        let n = 2000;
        let (dx, dy) = ((xb - xa) / n as f64, (yb - ya) / n as f64);
        let mut count = 0usize;
        for i in 0..n {
            for j in 0..n {
                let p = [xa + (i as f64 + 0.5) * dx, ya + (j as f64 + 0.5) * dy];
                count += bar.contains(p) as usize;
            }
        }
        let area_grid = count as f64 * dx * dy;
        let rel = (area_grid - area_1d).abs() / area_1d;
        assert!(
            rel < 1e-4,
            "grid {area_grid}, integral {area_1d}, rel {rel:e}"
        );
    }
}
