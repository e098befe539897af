//! Gauss–Legendre quadrature on `[0,1]` and tensor rules on the unit square.

/// Gauss–Legendre points and weights on `[0, 1]` with `n` points (`1 <= n <= 6`), exact for
/// polynomials of degree `2n - 1`.
///
/// # Panics
/// If `n` is outside `1..=6`.
pub fn gauss_1d(n: usize) -> (Vec<f64>, Vec<f64>) {
    // Points and weights on [-1, 1].
    let (x, w): (&[f64], &[f64]) = match n {
        1 => (&[0.0], &[2.0]),
        2 => (
            &[-0.577_350_269_189_625_8, 0.577_350_269_189_625_8],
            &[1.0, 1.0],
        ),
        3 => (
            &[-0.774_596_669_241_483_4, 0.0, 0.774_596_669_241_483_4],
            &[
                0.555_555_555_555_555_6,
                0.888_888_888_888_888_9,
                0.555_555_555_555_555_6,
            ],
        ),
        4 => (
            &[
                -0.861_136_311_594_052_6,
                -0.339_981_043_584_856_3,
                0.339_981_043_584_856_3,
                0.861_136_311_594_052_6,
            ],
            &[
                0.347_854_845_137_453_9,
                0.652_145_154_862_546_1,
                0.652_145_154_862_546_1,
                0.347_854_845_137_453_9,
            ],
        ),
        5 => (
            &[
                -0.906_179_845_938_664,
                -0.538_469_310_105_683,
                0.0,
                0.538_469_310_105_683,
                0.906_179_845_938_664,
            ],
            &[
                0.236_926_885_056_189_1,
                0.478_628_670_499_366_5,
                0.568_888_888_888_888_9,
                0.478_628_670_499_366_5,
                0.236_926_885_056_189_1,
            ],
        ),
        6 => (
            &[
                -0.932_469_514_203_152,
                -0.661_209_386_466_264_5,
                -0.238_619_186_083_196_9,
                0.238_619_186_083_196_9,
                0.661_209_386_466_264_5,
                0.932_469_514_203_152,
            ],
            &[
                0.171_324_492_379_170_3,
                0.360_761_573_048_138_6,
                0.467_913_934_572_691_1,
                0.467_913_934_572_691_1,
                0.360_761_573_048_138_6,
                0.171_324_492_379_170_3,
            ],
        ),
        _ => panic!("Gauss rule with {n} points not available (1..=6)"),
    };
    (
        x.iter().map(|t| 0.5 * (t + 1.0)).collect(),
        w.iter().map(|w| 0.5 * w).collect(),
    )
}

/// A quadrature rule on the reference square `[0,1]^2`.
#[derive(Clone, Debug)]
pub struct Quadrature {
    /// Points in reference coordinates.
    pub points: Vec<[f64; 2]>,
    /// Weights (summing to 1, the area of the square).
    pub weights: Vec<f64>,
}

impl Quadrature {
    /// The `n × n` tensor Gauss rule on `[0,1]^2`.
    pub fn gauss(n: usize) -> Self {
        Self::gauss_subdivided(n, 0)
    }

    /// The `n × n` Gauss rule on each of the `2^k × 2^k` sub-squares of `[0,1]^2`
    /// (sub-squares in lexicographic order, points within each in lexicographic order).
    pub fn gauss_subdivided(n: usize, k: u32) -> Self {
        let (x, w) = gauss_1d(n);
        let m = 1usize << k;
        let h = 1.0 / m as f64;
        let mut points = Vec::with_capacity(m * m * n * n);
        let mut weights = Vec::with_capacity(points.capacity());
        for sj in 0..m {
            for si in 0..m {
                for j in 0..n {
                    for i in 0..n {
                        points.push([(si as f64 + x[i]) * h, (sj as f64 + x[j]) * h]);
                        weights.push(w[i] * w[j] * h * h);
                    }
                }
            }
        }
        Self { points, weights }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the rule has no points.
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn exactness_degree_2n_minus_1() {
        for n in 1..=6 {
            let (x, w) = gauss_1d(n);
            for deg in 0..(2 * n) {
                let q: f64 = x.iter().zip(&w).map(|(x, w)| w * x.powi(deg as i32)).sum();
                assert!(
                    (q - 1.0 / (deg as f64 + 1.0)).abs() < 1e-14,
                    "n={n} deg={deg}"
                );
            }
            // Degree 2n is not exact.
            let q: f64 = x
                .iter()
                .zip(&w)
                .map(|(x, w)| w * x.powi(2 * n as i32))
                .sum();
            assert!((q - 1.0 / (2.0 * n as f64 + 1.0)).abs() > 1e-8);
        }
    }

    #[test]
    fn subdivided_rule_integrates_tensor_polynomials() {
        let q = Quadrature::gauss_subdivided(2, 3);
        assert_eq!(q.len(), 64 * 4);
        let s: f64 = q
            .points
            .iter()
            .zip(&q.weights)
            .map(|(p, w)| w * p[0].powi(3) * p[1].powi(2))
            .sum();
        assert!((s - 1.0 / 12.0).abs() < 1e-14);
        // A discontinuous integrand aligned with the sub-squares is integrated exactly.
        let s: f64 = q
            .points
            .iter()
            .zip(&q.weights)
            .map(|(p, w)| if p[0] < 0.375 { *w } else { 0.0 })
            .sum();
        assert!((s - 0.375).abs() < 1e-14);
    }
}
