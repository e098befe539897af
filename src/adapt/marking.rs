//! Marking strategies: which patches to refine (and which to coarsen) from patch indicators.
//!
//! All strategies work on the magnitudes `|η_P|` of the patch indicators and mark whole
//! patches (the four cells of a patch are refined together; [`crate::mesh::QuadMesh::refine`]
//! adds what 2:1 balance needs).

/// A marking strategy.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub enum Marking {
    /// Dörfler (bulk) marking: the fewest patches whose indicators sum to at least this
    /// fraction of `Σ|η_P|`.
    FixedFraction(f64),
    /// The given fraction of all patches, those with the largest indicators.
    FixedNumber(f64),
    /// Error balancing: refine the `k` largest patches where `k` minimizes the predicted
    /// `E(k) · N(k)`, with `E(k) = 2^{-order} Σ_{i<k} |η_i| + Σ_{i≥k} |η_i|` (refining a patch
    /// reduces its indicator by `2^{-order}`) and `N(k) = N_cells + 12 k` (a refined patch adds
    /// twelve cells). `order = 2` for the Q1 residual drag or a smoothed point value.
    ErrorBalancing {
        /// Convergence order of the indicators in `h`.
        order: f64,
    },
}

impl Marking {
    /// Patch flags (`true` = refine) for the indicators `eta` (one per patch).
    pub fn mark(&self, eta: &[f64]) -> Vec<bool> {
        let n = eta.len();
        let mut order: Vec<usize> = (0..n).collect();
        order.sort_by(|&a, &b| eta[b].abs().total_cmp(&eta[a].abs()));
        let total: f64 = eta.iter().map(|v| v.abs()).sum();
        let k = match *self {
            Marking::FixedFraction(theta) => {
                let mut s = 0.0;
                let mut k = 0;
                while k < n && s < theta * total {
                    s += eta[order[k]].abs();
                    k += 1;
                }
                k
            }
            Marking::FixedNumber(f) => ((f * n as f64).ceil() as usize).min(n),
            Marking::ErrorBalancing { order: p } => {
                let red = 2f64.powf(-p);
                let n_cells = 4.0 * n as f64;
                let (mut best, mut best_k) = (total * n_cells, 0);
                let mut e = total;
                for (i, &pi) in order.iter().enumerate() {
                    e -= (1.0 - red) * eta[pi].abs();
                    let v = e * (n_cells + 12.0 * (i + 1) as f64);
                    if v < best {
                        best = v;
                        best_k = i + 1;
                    }
                }
                best_k
            }
        };
        let k = k.max(1).min(n);
        let mut flags = vec![false; n];
        for &p in &order[..k] {
            flags[p] = true;
        }
        flags
    }

    /// A short label for records and plots.
    pub fn label(&self) -> String {
        match self {
            Marking::FixedFraction(t) => format!("fixed fraction {t}"),
            Marking::FixedNumber(f) => format!("fixed number {f}"),
            Marking::ErrorBalancing { order } => format!("error balancing (order {order})"),
        }
    }
}

/// Expands patch flags to cell flags (patch `P` owns cells `4P..4P+4`).
pub fn cell_flags(patch_flags: &[bool]) -> Vec<bool> {
    patch_flags.iter().flat_map(|&f| [f; 4]).collect()
}

/// Patches whose indicator is below `fraction` of the mean patch indicator: candidates for
/// coarsening (see [`crate::mesh::QuadMesh::adapt`]).
pub fn coarsen_candidates(eta: &[f64], fraction: f64) -> Vec<bool> {
    let mean = eta.iter().map(|v| v.abs()).sum::<f64>() / eta.len().max(1) as f64;
    eta.iter().map(|v| v.abs() < fraction * mean).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn strategies_mark_the_largest() {
        let eta = [1.0, -8.0, 0.5, 4.0, 0.1, 0.2, 0.05, 0.15];
        let f = Marking::FixedFraction(0.5).mark(&eta);
        assert_eq!(
            f,
            vec![false, true, false, false, false, false, false, false]
        );
        let f = Marking::FixedFraction(0.8).mark(&eta);
        assert_eq!(f.iter().filter(|&&b| b).count(), 2);
        assert!(f[1] && f[3]);
        let f = Marking::FixedNumber(0.25).mark(&eta);
        assert!(f[1] && f[3] && f.iter().filter(|&&b| b).count() == 2);
        // Error balancing refines the dominant ones, never the negligible tail.
        let f = Marking::ErrorBalancing { order: 2.0 }.mark(&eta);
        assert!(f[1] && !f[6]);
        assert_eq!(
            cell_flags(&[true, false]),
            vec![true, true, true, true, false, false, false, false]
        );
    }
}
