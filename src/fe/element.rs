//! The reference elements on a patch: Q1 on each of the patch's four cells, or Q2 on the patch.
//!
//! # Conventions
//! Every element lives on a *patch* (four sibling cells) with reference coordinates
//! `(s, t) ∈ [0,1]^2` and nine nodes `(a/2, b/2)`, `a, b ∈ {0,1,2}`, numbered `a + 3b`
//! (lexicographic). Child cell `k = kx + 2 ky` covers `[kx/2, (kx+1)/2] × [ky/2, (ky+1)/2]` and
//! has the nodes `(kx + i) + 3 (ky + j)`, `i, j ∈ {0,1}`.
//!
//! * [`FeQ::Q1`]: the nine patch nodes carry the bilinear functions of the four cells (tensor
//!   products of 1D hat functions on `0, 1/2, 1`). At a point, at most four are nonzero.
//! * [`FeQ::Q2`]: the biquadratic Lagrange functions on the patch (tensor products of the
//!   quadratic Lagrange polynomials on `0, 1/2, 1`).
//!
//! Both are isoparametric: the geometry is `x(s,t) = Σ_n X_n φ_n(s,t)` with the node positions
//! `X_n`, so Q1 cells are bilinear quadrilaterals and Q2 patches are biquadratic.

/// The finite element used for every field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum FeQ {
    /// Bilinear on each cell of the patch.
    Q1,
    /// Biquadratic on the patch.
    Q2,
}

/// Number of nodes (shape functions per scalar field) of a patch element.
pub const N_NODES: usize = 9;

/// Patch nodes on each patch face (faces numbered as in [`crate::mesh::coarse`]), in the face's
/// parameter direction.
pub const FACE_NODES: [[usize; 3]; 4] = [[0, 3, 6], [2, 5, 8], [0, 1, 2], [6, 7, 8]];

/// Patch nodes of child cell `k` in lexicographic order.
pub const CHILD_NODES: [[usize; 4]; 4] = [[0, 1, 3, 4], [1, 2, 4, 5], [3, 4, 6, 7], [4, 5, 7, 8]];

impl FeQ {
    /// Polynomial degree.
    pub fn degree(self) -> usize {
        match self {
            FeQ::Q1 => 1,
            FeQ::Q2 => 2,
        }
    }

    /// 1D basis values and derivatives on `0, 1/2, 1` at `s`.
    #[inline]
    fn basis_1d(self, s: f64) -> ([f64; 3], [f64; 3]) {
        match self {
            FeQ::Q1 => {
                if s < 0.5 {
                    ([1.0 - 2.0 * s, 2.0 * s, 0.0], [-2.0, 2.0, 0.0])
                } else {
                    ([0.0, 2.0 - 2.0 * s, 2.0 * s - 1.0], [0.0, -2.0, 2.0])
                }
            }
            FeQ::Q2 => (
                [
                    (2.0 * s - 1.0) * (s - 1.0),
                    4.0 * s * (1.0 - s),
                    s * (2.0 * s - 1.0),
                ],
                [4.0 * s - 3.0, 4.0 - 8.0 * s, 4.0 * s - 1.0],
            ),
        }
    }

    /// Values and reference gradients of the nine shape functions at `(s, t)`.
    ///
    /// For Q1 a point on the line `s = 1/2` (or `t = 1/2`) is evaluated from the upper cell;
    /// values agree from both sides, gradients are one-sided there.
    pub fn shape(self, p: [f64; 2]) -> ([f64; N_NODES], [[f64; 2]; N_NODES]) {
        let (vs, ds) = self.basis_1d(p[0]);
        let (vt, dt) = self.basis_1d(p[1]);
        let mut val = [0.0; N_NODES];
        let mut grad = [[0.0; 2]; N_NODES];
        for b in 0..3 {
            for a in 0..3 {
                val[a + 3 * b] = vs[a] * vt[b];
                grad[a + 3 * b] = [ds[a] * vt[b], vs[a] * dt[b]];
            }
        }
        (val, grad)
    }

    /// The local nodes whose shape functions may be nonzero at `p` (all nine for Q2, the four
    /// nodes of the containing cell for Q1).
    pub fn support(self, p: [f64; 2]) -> &'static [usize] {
        match self {
            FeQ::Q2 => &[0, 1, 2, 3, 4, 5, 6, 7, 8],
            FeQ::Q1 => {
                let k = (p[0] >= 0.5) as usize + 2 * (p[1] >= 0.5) as usize;
                &CHILD_NODES[k]
            }
        }
    }

    /// Weights expressing a hanging node in terms of master nodes along the coarse edge.
    ///
    /// The hanging node sits at parameter `1/4` (`first_half`) or `3/4` of the coarse patch
    /// edge. For Q1 the masters are the two ends of the coarse *cell* edge containing it (weights
    /// ½, ½); for Q2 they are the three nodes of the coarse *patch* edge (1D quadratic Lagrange
    /// interpolation: 3/8, 3/4, −1/8).
    pub fn hanging_weights(self, first_half: bool) -> &'static [f64] {
        match (self, first_half) {
            (FeQ::Q1, _) => &[0.5, 0.5],
            (FeQ::Q2, true) => &[0.375, 0.75, -0.125],
            (FeQ::Q2, false) => &[-0.125, 0.75, 0.375],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const PTS: [[f64; 2]; 4] = [[0.13, 0.71], [0.62, 0.27], [0.9, 0.95], [0.4, 0.05]];

    #[test]
    fn kronecker_and_partition_of_unity() {
        for fe in [FeQ::Q1, FeQ::Q2] {
            for b in 0..3 {
                for a in 0..3 {
                    let p = [a as f64 / 2.0, b as f64 / 2.0];
                    let (v, _) = fe.shape(p);
                    for n in 0..9 {
                        let expect = if n == a + 3 * b { 1.0 } else { 0.0 };
                        assert!((v[n] - expect).abs() < 1e-15, "{fe:?} node {n} at {p:?}");
                    }
                }
            }
            for p in PTS {
                let (v, g) = fe.shape(p);
                assert!((v.iter().sum::<f64>() - 1.0).abs() < 1e-14);
                let gs = g.iter().fold([0.0, 0.0], |s, g| [s[0] + g[0], s[1] + g[1]]);
                assert!(gs[0].abs() < 1e-13 && gs[1].abs() < 1e-13);
                // Support: functions outside it vanish.
                let sup = fe.support(p);
                for n in 0..9 {
                    if !sup.contains(&n) {
                        assert_eq!(v[n], 0.0);
                    }
                }
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        let h = 1e-6;
        for fe in [FeQ::Q1, FeQ::Q2] {
            for p in PTS {
                let (_, g) = fe.shape(p);
                for d in 0..2 {
                    let mut pp = p;
                    let mut pm = p;
                    pp[d] += h;
                    pm[d] -= h;
                    let (vp, _) = fe.shape(pp);
                    let (vm, _) = fe.shape(pm);
                    for n in 0..9 {
                        let fd = (vp[n] - vm[n]) / (2.0 * h);
                        assert!((fd - g[n][d]).abs() < 1e-8, "{fe:?} n={n} d={d}");
                    }
                }
            }
        }
    }

    #[test]
    fn reproduces_polynomials() {
        // Q1 reproduces bilinear, Q2 biquadratic functions from nodal values.
        let f1 = |p: [f64; 2]| 1.0 + 2.0 * p[0] - p[1] + 3.0 * p[0] * p[1];
        let f2 = |p: [f64; 2]| f1(p) + p[0] * p[0] * p[1] * p[1] - 2.0 * p[1] * p[1];
        for (fe, f) in [(FeQ::Q1, &f1 as &dyn Fn([f64; 2]) -> f64), (FeQ::Q2, &f2)] {
            for p in PTS {
                let (v, _) = fe.shape(p);
                let s: f64 = (0..9)
                    .map(|n| v[n] * f([(n % 3) as f64 / 2.0, (n / 3) as f64 / 2.0]))
                    .sum();
                if fe == FeQ::Q1 {
                    // Q1 on the patch is bilinear per cell: exact for globally bilinear f.
                    assert!((s - f(p)).abs() < 1e-14);
                } else {
                    assert!((s - f(p)).abs() < 1e-14);
                }
            }
        }
    }

    #[test]
    fn hanging_weights_interpolate() {
        // Q2: the weights evaluate the quadratic Lagrange basis at 1/4 and 3/4.
        for (first, t) in [(true, 0.25), (false, 0.75)] {
            let (v, _) = FeQ::Q2.basis_1d(t);
            let w = FeQ::Q2.hanging_weights(first);
            for k in 0..3 {
                assert!((v[k] - w[k]).abs() < 1e-15);
            }
        }
        assert_eq!(FeQ::Q1.hanging_weights(true).iter().sum::<f64>(), 1.0);
    }
}
