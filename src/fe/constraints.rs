//! Affine constraints `x_i = Σ_j w_ij x_j + b_i` on degrees of freedom: hanging nodes and
//! Dirichlet data, applied while local contributions are scattered (deal.II's
//! `distribute_local_to_global`), so the global matrix keeps one pattern per mesh.
//!
//! Constrained rows and columns receive nothing during assembly; afterwards the constrained
//! diagonal is set to a positive scale and the right-hand side to zero, so the solution has
//! zero there and [`AffineConstraints::distribute`] fills in the constrained values.
//! For Newton's method the iterate carries the real data and the updates the homogeneous
//! constraints ([`AffineConstraints::homogenized`]), as in deal.II's step-57.

use super::dofs::DofHandler;

/// One constraint line: the masters with weights and the inhomogeneity.
#[derive(Clone, Debug, PartialEq)]
pub struct ConstraintLine {
    /// The constrained dof.
    pub dof: usize,
    /// Free dofs and weights.
    pub entries: Vec<(usize, f64)>,
    /// The inhomogeneity `b`.
    pub inhomogeneity: f64,
}

/// A set of affine constraints on the dofs of one [`DofHandler`].
#[derive(Clone, Debug)]
pub struct AffineConstraints {
    n_dofs: usize,
    line_of: Vec<u32>,
    lines: Vec<ConstraintLine>,
    closed: bool,
}

const FREE: u32 = u32::MAX;

impl AffineConstraints {
    /// No constraints on `n_dofs` dofs.
    pub fn new(n_dofs: usize) -> Self {
        Self {
            n_dofs,
            line_of: vec![FREE; n_dofs],
            lines: Vec::new(),
            closed: false,
        }
    }

    /// Hanging-node constraints of every field of `dofs`, plus nothing else.
    pub fn hanging_nodes(dofs: &DofHandler) -> Self {
        let mut c = Self::new(dofs.n_dofs());
        for h in dofs.hanging_nodes() {
            for f in 0..dofs.n_fields() {
                let entries = h
                    .masters
                    .iter()
                    .map(|&(m, w)| (dofs.dof(m, f), w))
                    .collect();
                c.add_line(dofs.dof(h.node, f), entries, 0.0);
            }
        }
        c
    }

    /// Constrains `field` to `g(x)` at every node on a boundary with an id in `ids`.
    /// Dofs that are already constrained keep their first constraint.
    pub fn add_dirichlet(
        &mut self,
        dofs: &DofHandler,
        ids: &[u8],
        field: usize,
        g: impl Fn([f64; 2]) -> f64,
    ) {
        for &(n, id) in dofs.boundary_nodes() {
            if ids.contains(&id) {
                let d = dofs.dof(n, field);
                if !self.is_constrained(d) {
                    self.add_line(d, Vec::new(), g(dofs.node_point(n)));
                }
            }
        }
    }

    /// Adds a constraint line.
    ///
    /// # Panics
    /// If the dof is already constrained or the set was closed.
    pub fn add_line(&mut self, dof: usize, entries: Vec<(usize, f64)>, inhomogeneity: f64) {
        assert!(!self.closed, "constraints already closed");
        assert_eq!(self.line_of[dof], FREE, "dof {dof} constrained twice");
        self.line_of[dof] = self.lines.len() as u32;
        self.lines.push(ConstraintLine {
            dof,
            entries,
            inhomogeneity,
        });
    }

    /// Resolves chains (a master that is itself constrained is replaced by its own line), so
    /// every line refers to free dofs only. Must be called before use.
    pub fn close(&mut self) {
        for i in 0..self.lines.len() {
            let mut depth = 0;
            while self.lines[i]
                .entries
                .iter()
                .any(|&(m, _)| self.line_of[m] != FREE)
            {
                depth += 1;
                assert!(depth < 10, "constraint cycle at dof {}", self.lines[i].dof);
                let old = std::mem::take(&mut self.lines[i].entries);
                let mut b = self.lines[i].inhomogeneity;
                let mut new: Vec<(usize, f64)> = Vec::with_capacity(old.len());
                for (m, w) in old {
                    let l = self.line_of[m];
                    if l == FREE {
                        new.push((m, w));
                    } else {
                        let ml = &self.lines[l as usize];
                        b += w * ml.inhomogeneity;
                        new.extend(ml.entries.iter().map(|&(mm, ww)| (mm, w * ww)));
                    }
                }
                new.sort_unstable_by_key(|e| e.0);
                let mut merged: Vec<(usize, f64)> = Vec::with_capacity(new.len());
                for (m, w) in new {
                    match merged.last_mut() {
                        Some(last) if last.0 == m => last.1 += w,
                        _ => merged.push((m, w)),
                    }
                }
                self.lines[i].entries = merged;
                self.lines[i].inhomogeneity = b;
            }
        }
        self.closed = true;
    }

    /// The same constraints with all inhomogeneities set to zero (for Newton updates).
    pub fn homogenized(&self) -> Self {
        let mut c = self.clone();
        c.lines.iter_mut().for_each(|l| l.inhomogeneity = 0.0);
        c
    }

    /// Number of dofs.
    pub fn n_dofs(&self) -> usize {
        self.n_dofs
    }

    /// Number of constrained dofs.
    pub fn n_constraints(&self) -> usize {
        self.lines.len()
    }

    /// Whether the set was closed.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// Whether `dof` is constrained.
    #[inline]
    pub fn is_constrained(&self, dof: usize) -> bool {
        self.line_of[dof] != FREE
    }

    /// The constraint line of `dof`, if constrained.
    #[inline]
    pub fn line(&self, dof: usize) -> Option<&ConstraintLine> {
        let l = self.line_of[dof];
        (l != FREE).then(|| &self.lines[l as usize])
    }

    /// All lines.
    pub fn lines(&self) -> &[ConstraintLine] {
        &self.lines
    }

    /// Sets every constrained entry of `x` from its masters: `x_i = Σ w_ij x_j + b_i`.
    pub fn distribute(&self, x: &mut [f64]) {
        debug_assert!(self.closed);
        for l in &self.lines {
            x[l.dof] = l.entries.iter().map(|&(m, w)| w * x[m]).sum::<f64>() + l.inhomogeneity;
        }
    }

    /// Sets every constrained entry of `x` to zero.
    pub fn set_zero(&self, x: &mut [f64]) {
        for l in &self.lines {
            x[l.dof] = 0.0;
        }
    }

    /// Moves the entries of a vector assembled *without* constraints onto the free dofs
    /// (`r_j += w_ij r_i` for every constrained `i`) and zeroes the constrained entries:
    /// the transpose of [`Self::distribute`] without inhomogeneities.
    pub fn condense_vector(&self, r: &mut [f64]) {
        for l in &self.lines {
            let ri = r[l.dof];
            for &(m, w) in &l.entries {
                r[m] += w * ri;
            }
            r[l.dof] = 0.0;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn chains_are_resolved_with_inhomogeneities() {
        // x0 = 0.5 x1 + 0.5 x2, x2 = 3 (Dirichlet), x3 free.
        let mut c = AffineConstraints::new(4);
        c.add_line(0, vec![(1, 0.5), (2, 0.5)], 0.0);
        c.add_line(2, vec![], 3.0);
        c.close();
        let l = c.line(0).unwrap();
        assert_eq!(l.entries, vec![(1, 0.5)]);
        assert_eq!(l.inhomogeneity, 1.5);
        let mut x = vec![0.0, 4.0, 0.0, 7.0];
        c.distribute(&mut x);
        assert_eq!(x, vec![3.5, 4.0, 3.0, 7.0]);
        let h = c.homogenized();
        h.distribute(&mut x);
        assert_eq!(x, vec![2.0, 4.0, 0.0, 7.0]);
    }
}
