//! Domain affiliation by the Initial Point Set and the quadrature of cut patches.
//!
//! # What this module owns
//!
//! * The characteristic function of the solid (seed Def. 6.6, eq. (6.7)),
//!   $$\chi_s(x) = [\,x - \mathbf u_h(x) \in \hat{\mathcal S}\,],$$
//!   evaluated pointwise from the nodal deformation of one patch ([`is_solid`],
//!   [`PatchSampler::deformation_at`]).
//! * The classification of a patch as fluid, solid or cut ([`PatchAffiliation`],
//!   [`PatchSampler::classify`]): $\chi_s$ is tested on a sub-grid of
//!   $(2^{k+1}+1)^2$ reference points of the patch (the corners of the sub-squares of the cut rule,
//!   which include the nine nodes). Since a thin feature may slip between samples, a patch is also
//!   called cut when some sample's initial point lies closer to $\partial\hat{\mathcal S}$ than a
//!   safety distance (see below). Calling a patch cut that is not only costs quadrature points.
//! * The subdivided rule for cut patches ([`cut_quadrature`]): every one of the patch's four cells
//!   split into $2^k\times 2^k$ sub-squares with $2\times 2$ Gauss points each (DESIGN §2.3).
//!
//! It does **not** own the weak form (see `physics::fully_eulerian`) or mesh refinement.
//!
//! # The safety distance
//! The initial point map $T(x) = x - \mathbf u_h(x)$ is Lipschitz with constant
//! $L = 1 + \|\nabla\mathbf u_h\|$, and the signed distance of [`ReferenceSolid`] is 1-Lipschitz.
//! Every point of the patch lies within half a sample-cell diagonal $r$ of a sample, so if
//! $|d(T(x_s))| > L r$ for every sample $x_s$ and all samples agree, the interface misses the
//! patch. We use $L = 2$ (the csm-1 deformations have $\|\nabla\mathbf u\| < 1$) and $r$ from the
//! patch diameter.

use super::ReferenceSolid;
use crate::fe::{FeQ, FeValues, Quadrature, N_NODES};

/// Field indices of the deformation in the Fully Eulerian system, local layout
/// `field * 9 + node` (`u_x` = field 3, `u_y` = field 4).
pub const U_OFFSET: usize = 27;

/// How a patch lies relative to the solid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PatchAffiliation {
    /// Every point is fluid.
    Fluid,
    /// Every point is solid.
    Solid,
    /// The interface crosses the patch (or passes so close that this cannot be excluded).
    Cut,
}

/// `x - u` (the initial point of `x`, seed Def. 6.6).
#[inline]
pub fn initial_point(x: [f64; 2], u: [f64; 2]) -> [f64; 2] {
    [x[0] - u[0], x[1] - u[1]]
}

/// At the patch reference point `r` of a patch with nodes `nodes` and nodal deformation
/// `u = [u_x (9), u_y (9)]`: the point `x`, its initial point `x − u(x)` and
/// `J = det(I − ∇u(x))`, the quantities of the kernel's solid test (`x − u ∈ Ŝ` and `J` in
/// `[det_min, 1/det_min]`, see `physics::fully_eulerian`).
pub fn point_ips_state(
    fe: FeQ,
    nodes: &[[f64; 2]; N_NODES],
    u: &[f64; 18],
    r: [f64; 2],
) -> ([f64; 2], [f64; 2], f64) {
    let (phi, g) = fe.shape(r);
    let mut x = [0.0; 2];
    let mut uu = [0.0; 2];
    // dx/dr and du/dr (rows: components).
    let mut dx = [[0.0; 2]; 2];
    let mut du = [[0.0; 2]; 2];
    for k in 0..N_NODES {
        for a in 0..2 {
            x[a] += phi[k] * nodes[k][a];
            uu[a] += phi[k] * u[9 * a + k];
            for b in 0..2 {
                dx[a][b] += nodes[k][a] * g[k][b];
                du[a][b] += u[9 * a + k] * g[k][b];
            }
        }
    }
    // ∇u = du · dx⁻¹.
    let det_x = dx[0][0] * dx[1][1] - dx[0][1] * dx[1][0];
    let inv = [
        [dx[1][1] / det_x, -dx[0][1] / det_x],
        [-dx[1][0] / det_x, dx[0][0] / det_x],
    ];
    let mut gu = [[0.0; 2]; 2];
    for a in 0..2 {
        for b in 0..2 {
            gu[a][b] = du[a][0] * inv[0][b] + du[a][1] * inv[1][b];
        }
    }
    let j = (1.0 - gu[0][0]) * (1.0 - gu[1][1]) - gu[0][1] * gu[1][0];
    (x, initial_point(x, uu), j)
}

/// Whether `J` passes the kernel's guard `J ∈ [det_min, 1/det_min]` (see
/// `FsiParams::solid_det_min`).
#[inline]
pub fn passes_det_guard(j: f64, det_min: f64) -> bool {
    j >= det_min && j * det_min <= 1.0
}

/// `χ_s`: whether the point `x` with deformation `u` is solid.
#[inline]
pub fn is_solid(solid: &dyn ReferenceSolid, x: [f64; 2], u: [f64; 2]) -> bool {
    solid.contains(initial_point(x, u))
}

/// The quadrature rule for cut patches: `2 × 2` Gauss points on each of the `2^k × 2^k`
/// sub-squares of every cell of the patch (`2^{k+1} × 2^{k+1}` sub-squares of the patch
/// reference square). `k = 0` is the standard rule of [`FeValues::standard`] for Q1.
pub fn cut_quadrature(depth: u32) -> Quadrature {
    Quadrature::gauss_subdivided(2, depth + 1)
}

/// Reference shape values on the classification sub-grid of a patch (created once per thread).
#[derive(Clone, Debug)]
pub struct PatchSampler {
    values: Vec<[f64; N_NODES]>,
    n_1d: usize,
}

impl PatchSampler {
    /// Sampler on the `(2^{k+1} + 1)^2` corner points of the sub-squares of [`cut_quadrature`].
    pub fn new(fe: FeQ, depth: u32) -> Self {
        let m = 1usize << (depth + 1);
        let mut points = Vec::with_capacity((m + 1) * (m + 1));
        for j in 0..=m {
            for i in 0..=m {
                points.push([i as f64 / m as f64, j as f64 / m as f64]);
            }
        }
        let n = points.len();
        let fv = FeValues::new(
            fe,
            Quadrature {
                points,
                weights: vec![0.0; n],
            },
        );
        let values = (0..n).map(|q| *fv.values(q)).collect();
        Self { values, n_1d: m }
    }

    /// Number of sample points.
    pub fn n_samples(&self) -> usize {
        self.values.len()
    }

    /// Physical position and deformation at sample `s`, from the patch nodes and the local
    /// deformation coefficients `u = [u_x (9), u_y (9)]`.
    #[inline]
    pub fn deformation_at(
        &self,
        s: usize,
        nodes: &[[f64; 2]; N_NODES],
        u: &[f64],
    ) -> ([f64; 2], [f64; 2]) {
        let phi = &self.values[s];
        let mut x = [0.0; 2];
        let mut d = [0.0; 2];
        for k in 0..N_NODES {
            x[0] += phi[k] * nodes[k][0];
            x[1] += phi[k] * nodes[k][1];
            d[0] += phi[k] * u[k];
            d[1] += phi[k] * u[9 + k];
        }
        (x, d)
    }

    /// Classifies the patch with nodes `nodes` and local deformation `u = [u_x (9), u_y (9)]`
    /// (see the module docs for the criterion).
    pub fn classify(
        &self,
        solid: &dyn ReferenceSolid,
        nodes: &[[f64; 2]; N_NODES],
        u: &[f64],
    ) -> PatchAffiliation {
        debug_assert!(u.len() >= 18);
        let diam = crate::physics::navier_stokes::patch_diameter(nodes);
        // Half the diagonal of one sample square, times the Lipschitz bound 2.
        let safety = 2.0 * 0.5 * diam / self.n_1d as f64;
        let (mut n_in, mut near) = (0usize, false);
        for s in 0..self.values.len() {
            let (x, d) = self.deformation_at(s, nodes, u);
            let dist = solid.signed_distance(initial_point(x, d));
            if dist < 0.0 {
                n_in += 1;
            }
            if dist.abs() <= safety {
                near = true;
            }
        }
        if near || (n_in != 0 && n_in != self.values.len()) {
            PatchAffiliation::Cut
        } else if n_in == 0 {
            PatchAffiliation::Fluid
        } else {
            PatchAffiliation::Solid
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ips::reference_solid::{turek_hron_bar, Rectangle};

    fn square_patch(x0: f64, y0: f64, h: f64) -> [[f64; 2]; 9] {
        let mut n = [[0.0; 2]; 9];
        for b in 0..3 {
            for a in 0..3 {
                n[a + 3 * b] = [x0 + h * a as f64 / 2.0, y0 + h * b as f64 / 2.0];
            }
        }
        n
    }

    #[test]
    fn classifies_fluid_solid_and_cut_patches() {
        let bar = turek_hron_bar();
        let s = PatchSampler::new(FeQ::Q1, 3);
        let zero = [0.0; 18];
        let h = 0.004;
        assert_eq!(
            s.classify(&bar, &square_patch(0.4, 0.195, h), &zero),
            PatchAffiliation::Solid
        );
        assert_eq!(
            s.classify(&bar, &square_patch(0.4, 0.25, h), &zero),
            PatchAffiliation::Fluid
        );
        assert_eq!(
            s.classify(&bar, &square_patch(0.4, 0.208, h), &zero),
            PatchAffiliation::Cut
        );
        // The tip corner inside the patch, between all samples of a coarse sampler.
        let coarse = PatchSampler::new(FeQ::Q1, 0);
        let thin = Rectangle {
            min: [0.4011, 0.2011],
            max: [0.4012, 0.2012],
        };
        assert_eq!(
            coarse.classify(&thin, &square_patch(0.4, 0.2, h), &zero),
            PatchAffiliation::Cut
        );
    }

    #[test]
    fn a_translation_moves_the_solid() {
        // u = (0, -0.1) everywhere: the patch at y = 0.095 holds initial points y + 0.1 ∈ bar.
        let bar = turek_hron_bar();
        let s = PatchSampler::new(FeQ::Q1, 2);
        let mut u = [0.0; 18];
        u[9..].iter_mut().for_each(|v| *v = -0.1);
        let nodes = square_patch(0.4, 0.093, 0.004);
        assert_eq!(s.classify(&bar, &nodes, &u), PatchAffiliation::Solid);
        assert!(is_solid(&bar, [0.4, 0.095], [0.0, -0.1]));
        assert!(!is_solid(&bar, [0.4, 0.195], [0.0, -0.1]));
    }

    #[test]
    fn cut_rule_has_unit_weight() {
        let q = cut_quadrature(3);
        assert_eq!(q.len(), 16 * 16 * 4);
        let s: f64 = q.weights.iter().sum();
        assert!((s - 1.0).abs() < 1e-13);
    }
}
