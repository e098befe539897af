//! The monolithic Fully Eulerian fluid-structure system (seed Problem 6.7), stationary or one
//! backward-Euler step of it ([`TimeTerms`]).
//!
//! # Unknowns and residual
//! Fields `U = (v_x, v_y, p, u_x, u_y)` = 0..5 ([`VX`], [`VY`], [`P`], [`UX`], [`UY`]), equal
//! order on the patch elements, local dof `field * 9 + node`. With the solid indicator
//! $\chi_s(x) = [x - \mathbf u_h(x) \in \hat{\mathcal S}]$ (Def. 6.6), $\mathcal F = \{\chi_s = 0\}$,
//! $\mathcal S = \{\chi_s = 1\}$, $J = \det(I - \nabla\mathbf u)$:
//!
//! $$\begin{aligned}
//! R(U)(\Phi) ={}& (\rho_f\, v\cdot\nabla v, \phi)_{\mathcal F} + (\sigma_f, \nabla\phi)_{\mathcal F}
//!   - (\rho_f\nu_f \nabla v^T n, \phi)_{\Gamma_{out}}
//!   + (\operatorname{div} v, \xi)_{\mathcal F} + s_{\mathcal F}(p, \xi)
//!   + \alpha_u (\nabla \mathbf u, \nabla\psi)_{\mathcal F} \\
//! &+ (J\hat\rho_s\, v\cdot\nabla v, \phi)_{\mathcal S} + (\sigma_s, \nabla\phi)_{\mathcal S}
//!   + (J\hat\rho_s g\, e_y, \phi)_{\mathcal S}
//!   + \alpha_p (\nabla p, \nabla\xi)_{\mathcal S}
//!   + s_d\, (v\cdot\nabla\mathbf u - v, \psi)_{\mathcal S},
//! \end{aligned}$$
//!
//! With [`FullyEulerian::time`] set, one backward-Euler step (seed §6.3) adds
//! $(\rho_f (v - \hat v^{n-1})/k, \phi)_{\mathcal F} + (J\hat\rho_s (v - \hat v^{n-1})/k, \phi)_{\mathcal S} +
//! s_d ((\mathbf u - \hat{\mathbf u}^{n-1})/k, \psi)_{\mathcal S}$ (old values: the old nodal
//! solution, see [`TimeTerms`]); its Jacobian is exact as well.
//!
//! $\sigma_f = \rho_f\nu_f(\nabla v + \nabla v^T) - pI$, $\sigma_s$ the Eulerian St. Venant–Kirchhoff
//! stress of Lemma 6.1 ([`crate::physics::solid_law::SvkEulerian`]), gravity $f = -g e_y$ on the solid only (csm-1, (6.13)).
//! $s_{\mathcal F}$ is the LPS pressure stabilization of [`super::navier_stokes`] with the patch
//! stiffness integrated over the fluid part of the patch only. The do-nothing correction is the
//! one of the Navier–Stokes kernel (outflow faces are fluid).
//!
//! # Jacobian
//! The exact derivative of the element residual *with the domain affiliation frozen*: the
//! shape derivatives of Theorem 6.11 are neglected (Remark 6.12, DESIGN §2.4). The derivatives of
//! $J$ and $\sigma_s$ are those of Lemma 6.9 ([`jacobian_det_derivative`],
//! [`crate::physics::solid_law::SvkEulerian::stress_and_tangent`]); the LPS coefficient's dependence on $v$ is included.
//! For testing, [`FullyEulerian::local_system_with_affiliation`] takes the deformation that
//! decides $\chi_s$ separately from the iterate, so finite differences of the residual can be
//! taken with the affiliation frozen.
//!
//! # Quadrature
//! Patches are classified by [`PatchSampler::classify`]; fluid and solid patches use the
//! standard `2 × 2` Gauss rule per cell, cut patches [`cut_quadrature`] of depth
//! [`FsiParams::cut_depth`] (each cell split into `2^k × 2^k` sub-squares), $\chi_s$ evaluated at
//! every quadrature point.
//!
//! # Scaling and the extension parameters (choices, with reasons)
//! * The momentum equation is kept in physical units (N/m per unit test function): it is one
//!   equation across the interface, so it can only be scaled as a whole, and its solid part
//!   (`μ_s = 5e5`) dominates anyway.
//! * The deformation equation $(v\cdot\nabla u - v,\psi)_{\mathcal S}$ is the only equation that
//!   determines $v$ in the solid; its Jacobian block is a mass matrix of size `h²`, while the
//!   momentum block that determines $u$ is `μ_s`. It is multiplied by
//!   $s_d$ = [`FsiParams::deformation_scale`] (default $\mu_s / L_{ref}^2$ with the bar
//!   thickness $L_{ref} = 0.02$, see `problems::csm`), which brings the two blocks within one to two orders
//!   of magnitude of each other on the meshes used (`h` = 2e-3 … 1e-2), so pivots of the LU and
//!   the residual norm of Newton's line search see both equations. A row scaling of one
//!   equation does not change the solution of a fully solid or fully fluid patch; on cut
//!   patches it sets the weight of the deformation equation against the harmonic extension.
//! * $\alpha_u$ (harmonic extension of `u` into the fluid) and $\alpha_p$ (pressure extension
//!   into the solid) only have to make the extended fields unique and smooth. On cut patches
//!   their rows share test functions with the physical equations of the other phase
//!   ($\alpha_u(\nabla u,\nabla\psi)_{\mathcal F}$ with $s_d(v\cdot\nabla u - v,\psi)_{\mathcal S}$ and
//!   $\alpha_p(\nabla p,\nabla\xi)_{\mathcal S}$ with $(\operatorname{div} v,\xi)_{\mathcal F}$), where
//!   they perturb `v` and `p`; small values keep that consistency error small. Defaults in
//!   `problems::csm`: $\alpha_u = 10^{-2}\,s_d h_{ref}^2$-like small numbers, documented there.

use crate::assembly::{LocalSystem, PatchContext, PatchKernel};
use crate::fe::values::FaceValues;
use crate::fe::{FeQ, FeValues, Quadrature, N_NODES};
use crate::ips::affiliation::{
    cut_quadrature, initial_point, passes_det_guard, PatchAffiliation, PatchSampler,
};
use crate::ips::modified::{
    boundary_node_mask, modified_patches, patch_flags, reshape_patch, ModifiedPatch, Triangle,
};
use crate::ips::ReferenceSolid;
use crate::physics::navier_stokes::{fluctuation_stiffness, lps_coefficient, patch_diameter};
use crate::physics::poisson::TestValues;
use crate::physics::solid_law::{jacobian_det, jacobian_det_derivative, SolidLaw, SolidModel};
use nalgebra::Matrix2;
use rayon::prelude::*;
use std::sync::Arc;

/// Field index of `v_x`.
pub const VX: usize = 0;
/// Field index of `v_y`.
pub const VY: usize = 1;
/// Field index of the pressure.
pub const P: usize = 2;
/// Field index of `u_x`.
pub const UX: usize = 3;
/// Field index of `u_y`.
pub const UY: usize = 4;
/// Number of fields.
pub const N_FIELDS: usize = 5;
/// The fields' names, by field index (for messages).
pub const FIELD_NAMES: [&str; N_FIELDS] = ["v_x", "v_y", "p", "u_x", "u_y"];

/// Material, load, extension and quadrature parameters of the Fully Eulerian system.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FsiParams {
    /// Fluid density `ρ_f` (kg/m³).
    pub rho_f: f64,
    /// Fluid kinematic viscosity `ν_f` (m²/s).
    pub nu_f: f64,
    /// LPS pressure stabilization constant `α_0` of the fluid.
    pub alpha0: f64,
    /// Boundary ids with the do-nothing outflow condition.
    pub outflow_ids: Vec<u8>,
    /// Reference solid density `ρ̂_s` (kg/m³).
    pub rho_s: f64,
    /// Shear modulus `μ_s` (Pa).
    pub mu_s: f64,
    /// First Lamé parameter `λ_s` (Pa).
    pub lambda_s: f64,
    /// Gravity `g_s` (m/s²) acting in `-y` on the solid only.
    pub gravity: f64,
    /// Harmonic extension weight `α_u` of the deformation in the fluid (Pa-like units of the
    /// momentum equation are not needed: the fluid `u` rows stand alone).
    pub alpha_u: f64,
    /// Pressure extension weight `α_p` in the solid.
    pub alpha_p: f64,
    /// Row scale `s_d` of the deformation equation in the solid.
    pub deformation_scale: f64,
    /// Depth `k` of the cut-patch rule (each cell split into `2^k × 2^k` sub-squares).
    pub cut_depth: u32,
    /// A point whose initial point lies in `Ŝ` counts as solid only if
    /// `J = det(I - ∇u) ∈ [solid_det_min, 1/solid_det_min]` for the deformation deciding the
    /// affiliation (see [`FullyEulerian`], "Quadrature"); 0 keeps only the fold test `J > 0`.
    #[serde(default = "default_solid_det_min")]
    pub solid_det_min: f64,
    /// ... and only if the Green–Lagrange strain `E = (FᵀF − I)/2`, `F = (I − ∇u)^{-1}`, of that
    /// deformation has Frobenius norm at most this (0: no limit). Like the J guard, a rule
    /// that extension points with an unphysical deformation are not material: csm-1's bar
    /// strains by a few per cent, while the steps that broke the path with small α_u started
    /// with solid points whose stress (3e10 Pa, `docs/results/csm1.md`) needs `|∇u|` of
    /// order 100 at J within the guard. A diagnostic, not safe: with 0.25 it let g = 2 run at
    /// α_u = 1e-3, but it spoiled g = 4 on level 3 (a stationary bar 21 % short of the
    /// reference; `docs/results/csm1.md`).
    #[serde(default)]
    pub solid_strain_max: f64,
    /// Resolve the interface on the cut patches by locally modified patches
    /// ([`crate::ips::modified`]: P1 on eight triangles whose edges follow the interface) in
    /// the frozen-domain problems ([`FullyEulerian::freeze`]); patches the modification cannot
    /// handle keep the subdivided cut rule.
    #[serde(default)]
    pub locally_modified: bool,
    /// Where the locally modified patches put their moved nodes
    /// ([`crate::ips::modified::CrossingRule`]; files written before it existed read the
    /// default, the interpolated crossing).
    #[serde(default)]
    pub crossing_rule: crate::ips::modified::CrossingRule,
    /// Boundary ids along which the locally modified patches may slide a crossed edge's
    /// midpoint ([`crate::ips::modified::modified_patches`]): boundaries the interface meets
    /// and where every Dirichlet value is zero (fsi-1: the cylinder, the bar's root). Empty:
    /// patches with a crossed boundary edge keep the cut rule.
    #[serde(default)]
    pub sliding_ids: Vec<u8>,
    /// The solid's constitutive law (default St. Venant–Kirchhoff, Lemma 6.1; neo-Hooke is a
    /// diagnostic, [`crate::physics::solid_law::NeoHookeEulerian`]).
    #[serde(default)]
    pub solid_model: SolidModel,
    /// How points of the IPS solid with `J = det(I − ∇u)` outside
    /// `[solid_det_min, 1/solid_det_min]` are treated. `false` (default): they are fluid, a
    /// switch of the residual at the guard. `true`: they stay solid, and the stress of every
    /// solid point is evaluated with the principal stretches of `I − ∇u` saturated smoothly
    /// (C¹, unchanged within `[d^{1/4}, d^{-1/4}]`, bounded by `[d^{1/2}, d^{-1/2}]`,
    /// `d = solid_det_min`; [`SolidLaw::clamped_stress_and_tangent`], at the iterate; so the
    /// evaluated `J` stays in the guard); only `J ≤ 0` of the
    /// affiliation's deformation makes a point fluid. For contact, where the compressed
    /// solid's triangles pass the guard within a Newton solve (`docs/results/falling_ball/notes.md`,
    /// sessions 16–17: a zero pressure row at t = 1.10 on h = 2^-4, sliver triangles with a
    /// stress of 4.8e8 Pa on h = 2^-5).
    #[serde(default)]
    pub fold_clamp: bool,
}

impl FsiParams {
    /// The guard of the affiliation's fold test: [`Self::solid_det_min`], or 0 (only `J ≤ 0`
    /// is fluid) with [`Self::fold_clamp`].
    pub fn affiliation_det_min(&self) -> f64 {
        if self.fold_clamp {
            0.0
        } else {
            self.solid_det_min
        }
    }
}

/// Default of [`FsiParams::solid_det_min`]: a volume change by a factor 5 either way. The
/// benchmarks' solids stay within a few per cent of `J = 1` (csm-1, fsi-1) or compress by
/// tens of per cent at contact (the ball).
pub fn default_solid_det_min() -> f64 {
    0.2
}

/// Frobenius norm of the Green–Lagrange strain `E = (FᵀF − I)/2` of the Eulerian deformation
/// gradient `gu = ∇u` (`F = (I − ∇u)^{-1}`, seed (6.5)); infinite if `I − ∇u` is singular.
pub fn green_strain_norm(gu: &[[f64; 2]; 2]) -> f64 {
    let (a, b, c, d) = (1.0 - gu[0][0], -gu[0][1], -gu[1][0], 1.0 - gu[1][1]);
    let det = a * d - b * c;
    if det == 0.0 {
        return f64::INFINITY;
    }
    // F = (I − ∇u)^{-1} = [[d, −b], [−c, a]] / det.
    let f = [[d / det, -b / det], [-c / det, a / det]];
    let mut e = [[0.0; 2]; 2];
    for i in 0..2 {
        for j in 0..2 {
            let cij: f64 = (0..2).map(|k| f[k][i] * f[k][j]).sum();
            e[i][j] = 0.5 * (cij - if i == j { 1.0 } else { 0.0 });
        }
    }
    (e[0][0] * e[0][0] + 2.0 * e[0][1] * e[0][1] + e[1][1] * e[1][1]).sqrt()
}

/// Per-patch node masks of the closures of the discrete phases (see
/// [`FullyEulerian::closure_masks`]): bit `k` if local node `k` of the patch is a node of a
/// solid patch or a vertex of a solid triangle of a resolved modified patch anywhere in the
/// mesh, bit `16 + k` likewise for the fluid. Unresolved cut patches mark nothing (their
/// interface is not a set of element edges), so their nodes keep both terms unless another
/// patch marks them.
///
/// A solid triangle whose frozen deformation folds or nearly folds (`det(I − ∇u)` outside
/// `[det_min, 1/det_min]`, constant on the P1 triangle) counts as fluid, as the kernel treats its
/// points. Why: otherwise its vertices lose the extension rows while their solid rows have no
/// solid points. Measured (ball, h = 2^-5, locally modified, wall film, t = 0.93): an exactly
/// zero `u_x` column of the Jacobian at a node one row above the constrained wall nodes, gone
/// with this rule (the mechanism is inferred, not traced point by point); h = 2^-4 with u = 0 on
/// the bottom had a zero `u_x` column at t = 0.54 and gets to t = 0.62 with it.
pub fn closure_masks(
    dofs: &crate::fe::DofHandler,
    solid: &dyn ReferenceSolid,
    sampler: &PatchSampler,
    modified: &[Option<ModifiedPatch>],
    u_local: &[[f64; 18]],
    det_min: f64,
) -> Vec<u32> {
    let n_patches = dofs.n_patches();
    let local: Vec<u32> = (0..n_patches)
        .into_par_iter()
        .map(|p| match &modified[p] {
            Some(m) if m.resolved => m.triangles.iter().fold(0u32, |acc, t| {
                let solid_here = t.solid && !triangle_folds(m, t, &u_local[p], det_min);
                let shift = if solid_here { 0 } else { 16 };
                t.nodes.iter().fold(acc, |a, &k| a | 1 << (shift + k))
            }),
            Some(_) => 0,
            None => match sampler.classify(solid, &dofs.patch_points(p), &u_local[p]) {
                PatchAffiliation::Solid => 0x1ff,
                PatchAffiliation::Fluid => 0x1ff << 16,
                PatchAffiliation::Cut => 0,
            },
        })
        .collect();
    let mut node = vec![0u32; dofs.n_nodes()];
    for (p, &m) in local.iter().enumerate() {
        for (k, &n) in dofs.patch_nodes(p).iter().enumerate() {
            node[n] |= ((m >> k) & 1) | ((m >> (16 + k)) & 1) << 16;
        }
    }
    (0..n_patches)
        .map(|p| {
            dofs.patch_nodes(p)
                .iter()
                .enumerate()
                .fold(0u32, |a, (k, &n)| {
                    a | (node[n] & 1) << k | (node[n] >> 16 & 1) << (16 + k)
                })
        })
        .collect()
}

/// Whether the P1 deformation `u` (`[u_x (9), u_y (9)]`) on triangle `t` of `m` has
/// `det(I − ∇u)` outside `[det_min, 1/det_min]` (the kernel's folding test).
fn triangle_folds(m: &ModifiedPatch, t: &Triangle, u: &[f64; 18], det_min: f64) -> bool {
    let p = t.nodes.map(|k| m.nodes[k]);
    let det = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1]) - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
    if det == 0.0 {
        return true;
    }
    let inv = 1.0 / det;
    let g = [
        [(p[1][1] - p[2][1]) * inv, (p[2][0] - p[1][0]) * inv],
        [(p[2][1] - p[0][1]) * inv, (p[0][0] - p[2][0]) * inv],
        [(p[0][1] - p[1][1]) * inv, (p[1][0] - p[0][0]) * inv],
    ];
    let mut gu = [[0.0; 2]; 2];
    for (j, &k) in t.nodes.iter().enumerate() {
        for b in 0..2 {
            gu[0][b] += u[k] * g[j][b];
            gu[1][b] += u[9 + k] * g[j][b];
        }
    }
    let d = (1.0 - gu[0][0]) * (1.0 - gu[1][1]) - gu[0][1] * gu[1][0];
    !passes_det_guard(d, det_min)
}

/// The Fully Eulerian patch kernel.
#[derive(Clone)]
pub struct FullyEulerian {
    /// The element (Q1 is the core element of the Fully Eulerian discretization).
    pub fe: FeQ,
    /// Parameters.
    pub params: FsiParams,
    /// The reference solid `Ŝ`.
    pub solid: Arc<dyn ReferenceSolid>,
    /// If set, the domain affiliation is decided by these per-patch deformations
    /// `[u_x (9), u_y (9)]` (indexed by patch) instead of the iterate's: the *frozen-domain*
    /// problem of the geometric fixed-point iteration in `problems::csm`.
    pub frozen_affiliation: Option<Arc<Vec<[f64; 18]>>>,
    /// The locally modified patches of the frozen state (indexed by patch; `None` entries and
    /// a `None` table: unmodified), set by [`Self::freeze`] with
    /// [`FsiParams::locally_modified`]. Used by the discrete residual and Jacobian only (the
    /// Q2-tested residual of the estimator keeps the cut rule).
    pub modified_patches: Option<Arc<Vec<Option<ModifiedPatch>>>>,
    /// Per patch, which of its nine nodes lie in the closure of the resolved discrete solid
    /// (bits 0..9) and of the discrete fluid (bits 16..25), set with
    /// [`Self::modified_patches`] ([`closure_masks`]). The extension terms are tested only
    /// with the functions of the other phase's interior: `α_u (∇u, ∇ψ_i)_F` skips solid-closure
    /// nodes `i` and `α_p (∇p, ∇ξ_i)_S` skips fluid-closure nodes, so that a node on the
    /// interface carries the deformation equation and the divergence equation alone — the
    /// test space `ψ_f ∈ H¹_0(F(t); I)` of Problem 6.7 (the extension with Dirichlet data on
    /// the interface, seed §6.2).
    pub closure_masks: Option<Arc<Vec<u32>>>,
    /// If set, the backward-Euler time derivative terms of one step (see [`TimeTerms`]).
    pub time: Option<TimeTerms>,
    /// θ of the θ-scheme: the weight of the *dynamic* spatial terms at the iterate (1:
    /// backward Euler, the default). Dynamic: convection, viscous stress and the do-nothing
    /// correction in the fluid; convection, gravity and the St. Venant–Kirchhoff stress in the
    /// solid; `(v − w)·∇u − v` in the deformation equation. The time derivatives, the pressure,
    /// the divergence, the extensions and the LPS stabilization stay fully implicit (weight 1).
    /// The other `1 − θ` of the dynamic terms is the explicit part, assembled separately at the
    /// old solution ([`Self::explicit_weight`]).
    pub theta: f64,
    /// If set, the kernel evaluates *only* the dynamic terms (see [`Self::theta`]) at its
    /// coefficients, times this weight (`1 − θ`), without time derivatives and without a
    /// Jacobian: the explicit part of the θ-scheme, evaluated at the transferred old solution
    /// on the frozen domain of the step.
    pub explicit_weight: Option<f64>,
    /// Differentiate the Jacobian also through the positions of the moved nodes of the locally
    /// modified patches (the *shape derivative*): the node positions of a patch are functions
    /// of its 18 deformation coefficients (the interface of `x − u(x) ∈ Ŝ` on its edges and
    /// its diagonal, [`crate::ips::modified`]), and so is the residual on its triangles. Taken
    /// by central differences of the patch residual over re-shaped geometries
    /// ([`reshape_patch`], same configuration), added to the columns of `u`; skipped for a
    /// column whose perturbation changes the configuration and for unresolved patches the
    /// interface crosses (their quadrature points decide the phase). With the domain
    /// re-frozen at every evaluation (the residual of the iterate's own geometry), the
    /// Jacobian is then that residual's derivative: Newton on the geometric fixed point itself.
    /// Set [`Self::freeze`]'s flags with it (`false` by default).
    pub shape_derivative: bool,
    /// Per patch the `fixed` / `sliding` node flags [`reshape_patch`] needs, set by
    /// [`Self::freeze`] with [`Self::shape_derivative`] for every modified patch, and by
    /// [`Self::reshape`] for those whose geometry follows the iterate (`None`: no shape
    /// derivative on that patch).
    pub patch_flags: Option<Arc<Vec<Option<PatchFlags>>>>,
}

/// The `fixed` and `sliding` node flags of [`crate::ips::modified::modify_patch`] for one patch.
pub type PatchFlags = ([bool; N_NODES], [bool; N_NODES]);

/// The backward-Euler time derivative of one step `t_{n-1} → t_n = t_{n-1} + k` (seed §6.3):
/// momentum `(ρ (v - v̂^{n-1})/k, φ)` with `ρ = ρ_f` in `F`, `J ρ̂_s` in `S`, and the
/// deformation equation `s_d ((u - û^{n-1})/k, ψ)_S` added to `s_d (v·∇u - v, ψ)_S`.
///
/// The old values `v̂^{n-1}, û^{n-1}` are nodal coefficients interpolated at the quadrature
/// point (`old[patch]`, local coefficients `field * 9 + node` as in [`PatchContext::solution`]).
///
/// * Without [`Self::frame_velocity`] they are the old nodal solution itself (no transfer):
///   first order in time away from the interface and exact in the stationary limit (the time
///   terms vanish there), which is all the pseudo-time path of csm-1 needs; points changing
///   phase between steps difference values of different phases (DESIGN §2.9).
/// * With it, they are the old solution *transferred along the IPS map*
///   `T_n^{-1}(x) = x - u^n(x) + u^{n-1}(x)` (seed §6.3): `Û^{n-1}(x) = U^{n-1}(T_n^{-1}(x))`,
///   so that a node never differences values of different phases. The difference quotient
///   `(f^n(x) - f^{n-1}(x - k w))/k` then approximates `∂_t f + w·∇f` with the *frame velocity*
///   `w = (u^n - u^{n-1})/k`, so every convective term is taken relative to it:
///   `ρ (v - w)·∇v` in the momentum equation and `(v - w)·∇u - v` in the deformation equation.
///   `w` is data of the step (its dependence on `u^n` is left out of the Jacobian, as the
///   transfer's is; DESIGN §2.9).
#[derive(Clone)]
pub struct TimeTerms {
    /// Step size `k` (s).
    pub k: f64,
    /// Per-patch local coefficients of the old solution `U^{n-1}` (45 per patch), transferred
    /// along `T_n^{-1}` if [`Self::frame_velocity`] is set.
    pub old: Arc<Vec<[f64; 45]>>,
    /// Per-patch nodal frame velocity `[w_x (9), w_y (9)]` of the transfer (see above).
    pub frame_velocity: Option<Arc<Vec<[f64; 18]>>>,
    /// If set, the transfer is a function of the state (`Û_i = U^{n-1}(x_i − u^n_i + u^{n-1}_i)`,
    /// `w_i = (u^n_i − u^{n-1}_i)/k`, both node-local) and the Jacobian includes its
    /// derivative: per patch and local coefficient `field * 9 + node`, `∂Û/∂(u^n_x, u^n_y)` of
    /// that node (`−∇U^{n-1}` at the transferred point); `∂w/∂u^n = I/k`. `None`: the transfer
    /// and the frame velocity are data (their dependence on `u^n` is left out).
    pub old_derivative: Option<Arc<Vec<[[f64; 2]; 45]>>>,
}

/// All nine local nodes (support of a Q2 test function table).
const ALL_NODES: [usize; N_NODES] = [0, 1, 2, 3, 4, 5, 6, 7, 8];

/// Scratch of [`FullyEulerian::residual_tested_q2_into`]: Q1 trial tables on the estimator's
/// rules with the Q2 test tables at the same points.
pub struct FsiTestScratch {
    standard: FeValues,
    cut: FeValues,
    t_standard: TestValues,
    t_cut: TestValues,
    /// The triangles of a resolved / unresolved locally modified patch and their Q2 tables.
    modified: FeValues,
    modified_cut: FeValues,
    t_modified: TestValues,
    t_modified_cut: TestValues,
    face_test: FaceValues,
    local: LocalSystem,
}

/// Per-thread scratch of [`FullyEulerian`].
pub struct FsiScratch {
    standard: FeValues,
    cut: FeValues,
    /// P1 on the triangles of a resolved locally modified patch.
    modified: FeValues,
    /// The same on the sub-triangles of an unresolved (conforming neighbour) patch.
    modified_cut: FeValues,
    face: FaceValues,
    sampler: PatchSampler,
    stiffness: [[f64; N_NODES]; N_NODES],
}

/// Values of the five fields and their gradients at one point.
#[derive(Default)]
struct PointState {
    v: [f64; 2],
    gv: [[f64; 2]; 2], // gv[a][b] = ∂_b v_a
    p: f64,
    gp: [f64; 2],
    u: [f64; 2],
    gu: [[f64; 2]; 2], // gu[a][b] = ∂_b u_a
}

impl FullyEulerian {
    /// The kernel for `params` and the reference solid `solid`.
    pub fn new(fe: FeQ, params: FsiParams, solid: Arc<dyn ReferenceSolid>) -> Self {
        Self {
            fe,
            params,
            solid,
            frozen_affiliation: None,
            modified_patches: None,
            closure_masks: None,
            time: None,
            theta: 1.0,
            explicit_weight: None,
            shape_derivative: false,
            patch_flags: None,
        }
    }

    /// Freezes the domain affiliation at the deformation of the nodal vector `x` on `dofs`
    /// (the frozen-domain problem of the geometric fixed point, [`Self::frozen_affiliation`]),
    /// with [`FsiParams::locally_modified`] also the locally modified patches of that state
    /// (Q1 only: the modification replaces the bilinear cells by linear triangles).
    pub fn freeze(&mut self, dofs: &crate::fe::DofHandler, x: &[f64]) {
        let u = Self::local_deformations(dofs, x);
        self.modified_patches = (self.params.locally_modified && self.fe == FeQ::Q1).then(|| {
            Arc::new(modified_patches(
                dofs,
                self.solid.as_ref(),
                &u,
                &self.params.sliding_ids,
                self.params.crossing_rule,
            ))
        });
        self.closure_masks = self.modified_patches.as_ref().map(|m| {
            let sampler = PatchSampler::new(self.fe, self.params.cut_depth.max(2));
            Arc::new(closure_masks(
                dofs,
                self.solid.as_ref(),
                &sampler,
                m,
                &u,
                self.params.affiliation_det_min(),
            ))
        });
        self.patch_flags = match (&self.modified_patches, self.shape_derivative) {
            (Some(m), true) => {
                let boundary = boundary_node_mask(dofs);
                Some(Arc::new(
                    (0..dofs.n_patches())
                        .map(|p| {
                            m[p].as_ref()
                                .map(|_| patch_flags(dofs, &boundary, p, &self.params.sliding_ids))
                        })
                        .collect(),
                ))
            }
            _ => None,
        };
        self.frozen_affiliation = Some(Arc::new(u));
    }

    /// Moves the moved nodes of the frozen locally modified patches onto the interface of the
    /// deformation of `x` ([`reshape_patch`]), keeping every patch's configuration (which
    /// patches are modified, which nodes move, the triangles and their phases, the closure
    /// masks) from [`Self::freeze`]: the residual is then a smooth function of `x` whose
    /// derivative [`Self::shape_derivative`] gives. A patch whose configuration would change
    /// keeps its frozen geometry (and no shape derivative); a later freeze takes the new
    /// configuration. The affiliation of the modified patches becomes `x`'s, that of the
    /// others (the cut rule's points) stays frozen. No-op without modified patches. Returns
    /// the number of modified patches that kept their frozen geometry.
    pub fn reshape(&mut self, dofs: &crate::fe::DofHandler, x: &[f64]) -> usize {
        let (Some(mods), Some(frozen)) = (&self.modified_patches, &self.frozen_affiliation) else {
            return 0;
        };
        let boundary = boundary_node_mask(dofs);
        let nf = dofs.n_fields();
        let reshaped: Vec<_> = (0..dofs.n_patches())
            .into_par_iter()
            .map(|p| {
                let m = mods[p].as_ref()?;
                let nodes = dofs.patch_nodes(p);
                let mut u = [0.0; 18];
                for k in 0..N_NODES {
                    u[k] = x[nodes[k] * nf + UX];
                    u[9 + k] = x[nodes[k] * nf + UY];
                }
                let flags = patch_flags(dofs, &boundary, p, &self.params.sliding_ids);
                let r = reshape_patch(
                    self.solid.as_ref(),
                    &dofs.patch_points(p),
                    &u,
                    &flags.1,
                    m,
                    self.params.crossing_rule,
                )?;
                Some((r, u, flags))
            })
            .collect();
        let mut new_mods = mods.as_ref().clone();
        let mut new_frozen = frozen.as_ref().clone();
        let mut flags = vec![None; dofs.n_patches()];
        let mut kept = 0;
        for (p, r) in reshaped.into_iter().enumerate() {
            match r {
                Some((m, u, f)) => {
                    new_mods[p] = Some(m);
                    new_frozen[p] = u;
                    flags[p] = Some(f);
                }
                None => kept += usize::from(mods[p].is_some()),
            }
        }
        self.modified_patches = Some(Arc::new(new_mods));
        self.frozen_affiliation = Some(Arc::new(new_frozen));
        self.patch_flags = self.shape_derivative.then(|| Arc::new(flags));
        kept
    }

    /// [`Self::freeze`] at `x`, but keeping the frozen configuration of the modified patches
    /// (re-shaped to `x`, [`Self::reshape`]) if the fresh one crosses the same patch edges:
    /// the same patches modified, resolved or conforming, with the same moved midpoints; only
    /// the soft choices may differ (whether a centre moves, the diagonals). A hysteresis for
    /// the geometric iteration: without it, a state near such a threshold can alternate
    /// between two configurations, each solve landing in the other's domain (measured at the
    /// ball's contact: the same `max|Δu|` = 0.022, 0.029, 0.059 h repeated in every geometric
    /// iteration of a step). Returns whether the configuration was kept.
    pub fn refreeze_keeping(&mut self, dofs: &crate::fe::DofHandler, x: &[f64]) -> bool {
        let mut fresh = self.clone();
        fresh.freeze(dofs, x);
        let same_edges = match (&self.modified_patches, &fresh.modified_patches) {
            (Some(a), Some(b)) => a.iter().zip(b.iter()).all(|(p, q)| match (p, q) {
                (None, None) => true,
                (Some(p), Some(q)) => {
                    p.resolved == q.resolved
                        && (0..N_NODES).all(|k| k == 4 || p.moved[k] == q.moved[k])
                }
                _ => false,
            }),
            _ => false,
        };
        if !same_edges {
            *self = fresh;
            return false;
        }
        let mut kept = self.clone();
        // The affiliation of every patch from `x` (the modified ones' again by the reshape).
        kept.frozen_affiliation = fresh.frozen_affiliation.clone();
        if kept.reshape(dofs, x) > 0 {
            *self = fresh;
            return false;
        }
        let u = kept.frozen_affiliation.as_ref().expect("set above");
        let sampler = PatchSampler::new(kept.fe, kept.params.cut_depth.max(2));
        kept.closure_masks = kept.modified_patches.as_ref().map(|m| {
            Arc::new(closure_masks(
                dofs,
                kept.solid.as_ref(),
                &sampler,
                m,
                u,
                kept.params.affiliation_det_min(),
            ))
        });
        *self = kept;
        true
    }

    /// Adds the shape derivative ([`Self::shape_derivative`]) of the patch in `ctx` to the
    /// matrix of `out` (filled by [`Self::evaluate`] for the frozen geometry).
    fn add_shape_derivative(&self, ctx: &PatchContext, s: &mut FsiScratch, out: &mut LocalSystem) {
        let (Some(mods), Some(flags), Some(frozen)) = (
            &self.modified_patches,
            &self.patch_flags,
            &self.frozen_affiliation,
        ) else {
            return;
        };
        let (Some(m), Some((_, sliding))) = (mods[ctx.patch].as_ref(), &flags[ctx.patch]) else {
            return;
        };
        let ua = frozen[ctx.patch];
        if !m.resolved
            && s.sampler.classify(self.solid.as_ref(), ctx.nodes, &ua) == PatchAffiliation::Cut
        {
            return;
        }
        let size = (ctx.nodes[8][0] - ctx.nodes[0][0]).hypot(ctx.nodes[8][1] - ctx.nodes[0][1]);
        let eps = 1e-7 * size;
        let n = out.n;
        let mut loc = LocalSystem {
            n,
            matrix: Vec::new(),
            vector: vec![0.0; n],
            want_matrix: false,
        };
        let mut plus = vec![0.0; n];
        for j in 0..18 {
            let mut shifted = |sign: f64, r: &mut Vec<f64>| {
                let mut up = ua;
                up[j] += sign * eps;
                let mp = reshape_patch(
                    self.solid.as_ref(),
                    ctx.nodes,
                    &up,
                    sliding,
                    m,
                    self.params.crossing_rule,
                )?;
                loc.vector.iter_mut().for_each(|v| *v = 0.0);
                self.evaluate(ctx, s, &mut loc, None, None, Some(&mp));
                r.copy_from_slice(&loc.vector);
                Some(())
            };
            if shifted(1.0, &mut plus).is_none() {
                continue;
            }
            let mut minus = vec![0.0; n];
            if shifted(-1.0, &mut minus).is_none() {
                continue;
            }
            let dof = if j < 9 { UX * 9 + j } else { UY * 9 + j - 9 };
            for i in 0..n {
                out.matrix[i * n + dof] += (plus[i] - minus[i]) / (2.0 * eps);
            }
        }
    }

    /// Per-patch local coefficients `field * 9 + node` of the nodal vector `x` on `dofs`
    /// (all five fields), for [`TimeTerms::old`].
    pub fn local_coefficients(dofs: &crate::fe::DofHandler, x: &[f64]) -> Vec<[f64; 45]> {
        let nf = dofs.n_fields();
        (0..dofs.n_patches())
            .map(|p| {
                let nodes = dofs.patch_nodes(p);
                let mut c = [0.0; 45];
                for f in 0..N_FIELDS {
                    for k in 0..N_NODES {
                        c[f * 9 + k] = x[nodes[k] * nf + f];
                    }
                }
                c
            })
            .collect()
    }

    /// Per-patch local deformations `[u_x (9), u_y (9)]` of the nodal vector `x` (fields as
    /// in this kernel) on `dofs`, for [`Self::frozen_affiliation`].
    pub fn local_deformations(dofs: &crate::fe::DofHandler, x: &[f64]) -> Vec<[f64; 18]> {
        let nf = dofs.n_fields();
        (0..dofs.n_patches())
            .map(|p| {
                let nodes = dofs.patch_nodes(p);
                let mut u = [0.0; 18];
                for k in 0..N_NODES {
                    u[k] = x[nodes[k] * nf + UX];
                    u[9 + k] = x[nodes[k] * nf + UY];
                }
                u
            })
            .collect()
    }

    /// The solid law.
    pub fn law(&self) -> SolidLaw {
        SolidLaw::new(
            self.params.solid_model,
            self.params.mu_s,
            self.params.lambda_s,
        )
    }

    /// Classifies a patch by the deformation part of its local coefficients.
    pub fn classify(&self, s: &FsiScratch, ctx: &PatchContext) -> PatchAffiliation {
        let c = ctx
            .solution
            .expect("the Fully Eulerian kernel needs the iterate");
        s.sampler
            .classify(self.solid.as_ref(), ctx.nodes, &c[UX * 9..UY * 9 + 9])
    }

    /// [`PatchKernel::local_system`] with the domain affiliation decided by the deformation
    /// `affiliation_u = [u_x (9), u_y (9)]` instead of the iterate's (`None`: the frozen
    /// affiliation if set, else the iterate's).
    /// With a fixed `affiliation_u` the matrix is the exact derivative of the vector.
    pub fn local_system_with_affiliation(
        &self,
        ctx: &PatchContext,
        s: &mut FsiScratch,
        out: &mut LocalSystem,
        affiliation_u: Option<&[f64]>,
    ) {
        self.evaluate(ctx, s, out, affiliation_u, None, None);
    }

    /// Scratch for [`Self::residual_tested_q2_into`].
    pub fn tested_scratch(&self) -> FsiTestScratch {
        let standard = FeValues::new(self.fe, Quadrature::gauss_subdivided(3, 1));
        let cut = FeValues::new(self.fe, cut_quadrature(self.params.cut_depth));
        // One subdivision more than the discrete form on resolved modified patches (the Q2
        // tests raise the degree); the discrete form's rule on unresolved ones, where the
        // points decide the phase.
        let modified = FeValues::triangles(8, 1);
        let modified_cut = FeValues::triangles(8, self.params.cut_depth);
        FsiTestScratch {
            t_standard: TestValues::new(FeQ::Q2, &standard),
            t_cut: TestValues::new(FeQ::Q2, &cut),
            t_modified: TestValues::new(FeQ::Q2, &modified),
            t_modified_cut: TestValues::new(FeQ::Q2, &modified_cut),
            standard,
            cut,
            modified,
            modified_cut,
            face_test: FaceValues::new(FeQ::Q2, self.fe.degree() + 1),
            local: LocalSystem {
                n: N_FIELDS * N_NODES,
                matrix: Vec::new(),
                vector: vec![0.0; N_FIELDS * N_NODES],
                want_matrix: false,
            },
        }
    }

    /// The residual of the (Q1) iterate `ctx.solution` tested with the 45 patch-wise
    /// biquadratic basis functions (local dof `field * 9 + node`) on the trial element's
    /// geometry ([`TestValues`]): the *continuous* form of the DWR estimator (no LPS, `3 × 3`
    /// Gauss points per cell on uncut patches, the cut rule on cut patches), affiliation as in
    /// [`PatchKernel::local_system`]. `s` provides the sampler and face values, `t` the test
    /// tables.
    ///
    /// # Panics
    /// If `ctx.solution` is `None` or `out` is shorter than 45.
    pub fn residual_tested_q2_into(
        &self,
        ctx: &PatchContext,
        s: &mut FsiScratch,
        t: &mut FsiTestScratch,
        out: &mut [f64],
    ) {
        // The vector-only local system lives in `t`; move it out while `t` is lent.
        let mut loc = std::mem::replace(
            &mut t.local,
            LocalSystem {
                n: 0,
                matrix: Vec::new(),
                vector: Vec::new(),
                want_matrix: false,
            },
        );
        loc.vector.iter_mut().for_each(|v| *v = 0.0);
        self.evaluate(ctx, s, &mut loc, None, Some(t), None);
        out[..loc.vector.len()].copy_from_slice(&loc.vector);
        t.local = loc;
    }

    /// The element residual (and Jacobian if `out.want_matrix`), tested with the trial
    /// functions, or, with `tested`, the residual tested with Q2 (no matrix, no LPS);
    /// `geometry` replaces the patch's locally modified geometry (the shape derivative's
    /// perturbed patches).
    fn evaluate(
        &self,
        ctx: &PatchContext,
        s: &mut FsiScratch,
        out: &mut LocalSystem,
        affiliation_u: Option<&[f64]>,
        mut tested: Option<&mut FsiTestScratch>,
        geometry: Option<&ModifiedPatch>,
    ) {
        let c = ctx
            .solution
            .expect("the Fully Eulerian kernel needs the iterate");
        let frozen = self.frozen_affiliation.as_ref().map(|f| &f[ctx.patch][..]);
        let ua = affiliation_u.or(frozen).unwrap_or(&c[UX * 9..UY * 9 + 9]);
        // A locally modified patch: P1 on its triangles, each in one phase (the Q2-tested
        // form too: the trial function is the discrete one, the tests `ψ̂_k ∘ Φ⁻¹` on the
        // triangles, [`TestValues::reinit_points`]).
        let modified = geometry.or_else(|| {
            self.modified_patches
                .as_ref()
                .and_then(|m| m[ctx.patch].as_ref())
        });
        let kind = match modified {
            Some(_) => PatchAffiliation::Cut,
            None => s.sampler.classify(self.solid.as_ref(), ctx.nodes, ua),
        };
        let prm = &self.params;
        let (rho_f, mu_f) = (prm.rho_f, prm.rho_f * prm.nu_f);
        let (rho_s, grav) = (prm.rho_s, prm.gravity);
        let (alpha_u, alpha_p, sd) = (prm.alpha_u, prm.alpha_p, prm.deformation_scale);
        let law = self.law();
        let n = out.n;
        // θ-scheme: `th` weights the dynamic terms ([`Self::theta`]); in the explicit mode
        // only they are evaluated ([`Self::explicit_weight`]).
        let (th, explicit) = match self.explicit_weight {
            Some(e) => (e, true),
            None => (self.theta, false),
        };
        let jac = out.want_matrix && tested.is_none() && !explicit;
        s.stiffness = [[0.0; N_NODES]; N_NODES];
        // Trial values, and the test tables (the trial functions themselves if not `tested`).
        let cut = kind == PatchAffiliation::Cut;
        let (fv, tv): (&FeValues, Option<&TestValues>) = match tested.as_deref_mut() {
            None => match modified {
                Some(m) => {
                    let tris = m.triangles.map(|t| (t.nodes, t.cell));
                    let fv = if m.resolved {
                        &mut s.modified
                    } else {
                        &mut s.modified_cut
                    };
                    fv.reinit_triangles(&m.nodes, &tris);
                    (&*fv, None)
                }
                None => {
                    let fv = if cut { &mut s.cut } else { &mut s.standard };
                    fv.reinit(ctx.nodes);
                    (&*fv, None)
                }
            },
            Some(t) => match modified {
                Some(m) => {
                    let tris = m.triangles.map(|t| (t.nodes, t.cell));
                    let (fv, tv) = if m.resolved {
                        (&mut t.modified, &mut t.t_modified)
                    } else {
                        (&mut t.modified_cut, &mut t.t_modified_cut)
                    };
                    fv.reinit_triangles(&m.nodes, &tris);
                    tv.reinit_points(fv);
                    (&*fv, Some(&*tv))
                }
                None => {
                    let (fv, tv) = if cut {
                        (&mut t.cut, &mut t.t_cut)
                    } else {
                        (&mut t.standard, &mut t.t_standard)
                    };
                    fv.reinit(ctx.nodes);
                    tv.reinit(fv);
                    (&*fv, Some(&*tv))
                }
            },
        };
        // Rows the extension terms skip (see [`Self::closure_masks`]).
        let mask = self.closure_masks.as_ref().map_or(0, |m| m[ctx.patch]);
        let extends_u = |i: usize| mask & (1 << i) == 0;
        let extends_p = |i: usize| mask & (1 << (16 + i)) == 0;
        let coef = |f: usize| &c[f * 9..f * 9 + 9];
        let (cvx, cvy, cp, cux, cuy) = (coef(VX), coef(VY), coef(P), coef(UX), coef(UY));
        // Backward Euler: 1/k and the old coefficients (zero 1/k: stationary).
        let (inv_k, old) = match &self.time {
            Some(_) if explicit => (0.0, c),
            Some(t) => (1.0 / t.k, &t.old[ctx.patch][..]),
            None => (0.0, c),
        };
        let frame = self
            .time
            .as_ref()
            .and_then(|t| t.frame_velocity.as_ref())
            .map(|w| &w[ctx.patch]);
        // The transfer's derivative (TimeTerms::old_derivative), implicit steps only.
        let dold = match &self.time {
            Some(t) if !explicit => t.old_derivative.as_ref().map(|d| &d[ctx.patch]),
            _ => None,
        };
        let fw = if frame.is_some() { 1.0 } else { 0.0 };
        for q in 0..fv.n_points() {
            let (phi, g, w) = (fv.values(q), fv.grads(q), fv.jxw(q));
            let sup = fv.support(q);
            // Test functions of the residual: the trial ones, or the Q2 ones (all nine).
            let (tphi, tg, tsup): (&[f64; N_NODES], &[[f64; 2]; N_NODES], &[usize]) = match tv {
                None => (phi, g, sup),
                Some(t) => (t.values(q), t.grads(q), &ALL_NODES),
            };
            let mut st = PointState::default();
            let mut ua_q = [0.0; 2];
            // (v - v_old)/k and (u - u_old)/k at the point.
            let mut dtv = [0.0; 2];
            let mut dtu = [0.0; 2];
            for &k in sup {
                for a in 0..2 {
                    dtv[a] += (c[a * 9 + k] - old[a * 9 + k]) * phi[k];
                    dtu[a] += (c[(UX + a) * 9 + k] - old[(UX + a) * 9 + k]) * phi[k];
                }
                for (a, cv) in [cvx, cvy].into_iter().enumerate() {
                    st.v[a] += cv[k] * phi[k];
                    st.gv[a][0] += cv[k] * g[k][0];
                    st.gv[a][1] += cv[k] * g[k][1];
                }
                for (a, cu) in [cux, cuy].into_iter().enumerate() {
                    st.u[a] += cu[k] * phi[k];
                    st.gu[a][0] += cu[k] * g[k][0];
                    st.gu[a][1] += cu[k] * g[k][1];
                }
                st.p += cp[k] * phi[k];
                st.gp[0] += cp[k] * g[k][0];
                st.gp[1] += cp[k] * g[k][1];
                ua_q[0] += ua[k] * phi[k];
                ua_q[1] += ua[9 + k] * phi[k];
            }
            for a in 0..2 {
                dtv[a] *= inv_k;
                dtu[a] *= inv_k;
            }
            // The convecting velocity `v - w` (w: frame velocity of the IPS transfer).
            let mut cv = st.v;
            if let Some(w) = frame {
                for &k in sup {
                    cv[0] -= w[k] * phi[k];
                    cv[1] -= w[9 + k] * phi[k];
                }
            }
            // A point whose initial point lies in Ŝ but where the map x ↦ x - u(x) folds
            // (det(I - ∇u) ≤ 0 for the deformation deciding the affiliation) is an artefact
            // of the harmonic extension (it is not injective in the fluid), not solid: it is
            // treated as fluid. Measured on level 4 (g = 2, t = 5.2 s): such points gave a
            // non-finite residual at the start of a step, for every step size. Likewise a
            // point about to fold (J = det(I - ∇u) → 0⁺, a volume change by 1/J): the Eulerian
            // stress grows like J^{-3} there. Measured (Q2, level 4, g = 4, t = 8.0 s): a step
            // starting at ‖R‖ = 1.3e10 after remeshing, which no step size could reduce. Points
            // with J outside [solid_det_min, 1/solid_det_min] are fluid.
            let folded = || {
                let mut gua = [[0.0; 2]; 2];
                for &k in sup {
                    for b in 0..2 {
                        gua[0][b] += ua[k] * g[k][b];
                        gua[1][b] += ua[9 + k] * g[k][b];
                    }
                }
                let det = (1.0 - gua[0][0]) * (1.0 - gua[1][1]) - gua[0][1] * gua[1][0];
                if !passes_det_guard(det, prm.affiliation_det_min()) {
                    return true;
                }
                prm.solid_strain_max > 0.0 && green_strain_norm(&gua) > prm.solid_strain_max
            };
            let is_solid = match (modified, kind) {
                (Some(m), _) if m.resolved => {
                    m.triangles[q / fv.points_per_triangle()].solid && !folded()
                }
                (None, PatchAffiliation::Fluid) => false,
                (None, PatchAffiliation::Solid) => !folded(),
                (_, PatchAffiliation::Cut) | (Some(_), _) => {
                    self.solid.contains(initial_point(fv.point(q), ua_q)) && !folded()
                }
            };
            let conv = [
                cv[0] * st.gv[0][0] + cv[1] * st.gv[0][1],
                cv[0] * st.gv[1][0] + cv[1] * st.gv[1][1],
            ];
            if !is_solid {
                // Fluid: Navier–Stokes and the harmonic extension of u.
                let div = st.gv[0][0] + st.gv[1][1];
                for &i in tsup {
                    for a in 0..2 {
                        let visc: f64 =
                            (0..2).map(|b| (st.gv[a][b] + st.gv[b][a]) * tg[i][b]).sum();
                        let pres = if explicit { 0.0 } else { st.p };
                        out.vector[a * 9 + i] += w
                            * (rho_f * (dtv[a] + th * conv[a]) * tphi[i] + th * mu_f * visc
                                - pres * tg[i][a]);
                        if extends_u(i) && !explicit {
                            let lap = st.gu[a][0] * tg[i][0] + st.gu[a][1] * tg[i][1];
                            out.vector[(UX + a) * 9 + i] += w * alpha_u * lap;
                        }
                    }
                    if !explicit {
                        out.vector[P * 9 + i] += w * div * tphi[i];
                    }
                }
                for &i in sup {
                    for &j in sup {
                        s.stiffness[i][j] += w * (g[i][0] * g[j][0] + g[i][1] * g[j][1]);
                    }
                }
                if !jac {
                    continue;
                }
                for &i in sup {
                    for &j in sup {
                        let v_grad_j = cv[0] * g[j][0] + cv[1] * g[j][1];
                        let gij = g[i][0] * g[j][0] + g[i][1] * g[j][1];
                        for a in 0..2 {
                            let row = (a * 9 + i) * n;
                            for cc in 0..2 {
                                let mut val = th
                                    * (rho_f * phi[j] * st.gv[a][cc] * phi[i]
                                        + mu_f * g[j][a] * g[i][cc]);
                                if a == cc {
                                    val += rho_f * (th * v_grad_j + inv_k * phi[j]) * phi[i]
                                        + th * mu_f * gij;
                                }
                                out.matrix[row + cc * 9 + j] += w * val;
                            }
                            out.matrix[row + P * 9 + j] -= w * phi[j] * g[i][a];
                            out.matrix[(P * 9 + i) * n + a * 9 + j] += w * g[j][a] * phi[i];
                            if extends_u(i) {
                                out.matrix[((UX + a) * 9 + i) * n + (UX + a) * 9 + j] +=
                                    w * alpha_u * gij;
                            }
                        }
                    }
                }
                // The transfer's dependence on u^n: ∂(v − v̂)/k and the frame velocity's
                // −(∂w·∇)v, w = (u^n − u^{n-1})/k (TimeTerms::old_derivative).
                if let Some(dd) = dold {
                    for &i in sup {
                        for &j in sup {
                            for a in 0..2 {
                                for cc in 0..2 {
                                    let t = dd[a * 9 + j][cc] + th * fw * st.gv[a][cc];
                                    out.matrix[(a * 9 + i) * n + (UX + cc) * 9 + j] -=
                                        w * rho_f * inv_k * t * phi[j] * phi[i];
                                }
                            }
                        }
                    }
                }
            } else {
                // Solid: Eulerian St. Venant–Kirchhoff, gravity, pressure extension and the
                // deformation equation.
                let gu = Matrix2::new(st.gu[0][0], st.gu[0][1], st.gu[1][0], st.gu[1][1]);
                let j_det = jacobian_det(&gu);
                if !(j_det > 0.0) {
                    // An inverted solid: make the residual visibly invalid so that the line
                    // search rejects the step.
                    out.vector[0] = f64::NAN;
                }
                let clamp = if prm.fold_clamp {
                    prm.solid_det_min
                } else {
                    0.0
                };
                let (sigma, tangent) = if jac {
                    law.clamped_stress_and_tangent(&gu, clamp)
                } else {
                    (law.clamped_stress(&gu, clamp), [[Matrix2::zeros(); 2]; 2])
                };
                let rho = j_det * rho_s;
                // Per unit J: inertia and gravity load of component a.
                let load = [
                    rho_s * (dtv[0] + th * conv[0]),
                    rho_s * (dtv[1] + th * (conv[1] + grav)),
                ];
                for &i in tsup {
                    for a in 0..2 {
                        let stress: f64 = (0..2).map(|b| sigma[(a, b)] * tg[i][b]).sum();
                        out.vector[a * 9 + i] += w * (j_det * load[a] * tphi[i] + th * stress);
                        let def =
                            dtu[a] + th * (cv[0] * st.gu[a][0] + cv[1] * st.gu[a][1] - st.v[a]);
                        out.vector[(UX + a) * 9 + i] += w * sd * def * tphi[i];
                    }
                    if extends_p(i) && !explicit {
                        let lap_p = st.gp[0] * tg[i][0] + st.gp[1] * tg[i][1];
                        out.vector[P * 9 + i] += w * alpha_p * lap_p;
                    }
                }
                if !jac {
                    continue;
                }
                let dj = jacobian_det_derivative(&gu);
                for &j in sup {
                    let v_grad_j = cv[0] * g[j][0] + cv[1] * g[j][1];
                    // d J / d u_c^j and d σ / d u_c^j.
                    let dj_c = [
                        dj[(0, 0)] * g[j][0] + dj[(0, 1)] * g[j][1],
                        dj[(1, 0)] * g[j][0] + dj[(1, 1)] * g[j][1],
                    ];
                    let ds_c = [
                        tangent[0][0] * g[j][0] + tangent[0][1] * g[j][1],
                        tangent[1][0] * g[j][0] + tangent[1][1] * g[j][1],
                    ];
                    for &i in sup {
                        let gij = g[i][0] * g[j][0] + g[i][1] * g[j][1];
                        for a in 0..2 {
                            let row = (a * 9 + i) * n;
                            for cc in 0..2 {
                                let mut val = th * rho * phi[j] * st.gv[a][cc] * phi[i];
                                if a == cc {
                                    val += rho * (th * v_grad_j + inv_k * phi[j]) * phi[i];
                                }
                                out.matrix[row + cc * 9 + j] += w * val;
                                let ds: f64 = (0..2).map(|b| ds_c[cc][(a, b)] * g[i][b]).sum();
                                out.matrix[row + (UX + cc) * 9 + j] +=
                                    w * (dj_c[cc] * load[a] * phi[i] + th * ds);
                            }
                            let row_d = ((UX + a) * 9 + i) * n;
                            for cc in 0..2 {
                                let mut val = phi[j] * st.gu[a][cc];
                                if a == cc {
                                    val -= phi[j];
                                }
                                out.matrix[row_d + cc * 9 + j] += w * sd * th * val * phi[i];
                            }
                            out.matrix[row_d + (UX + a) * 9 + j] +=
                                w * sd * (th * v_grad_j + inv_k * phi[j]) * phi[i];
                        }
                        if extends_p(i) {
                            out.matrix[(P * 9 + i) * n + P * 9 + j] += w * alpha_p * gij;
                        }
                    }
                }
                // The transfer's dependence on u^n (see the fluid branch), in the momentum
                // (weight J ρ̂_s) and the deformation equation (weight s_d).
                if let Some(dd) = dold {
                    for &i in sup {
                        for &j in sup {
                            for a in 0..2 {
                                for cc in 0..2 {
                                    let col = (UX + cc) * 9 + j;
                                    let tv = dd[a * 9 + j][cc] + th * fw * st.gv[a][cc];
                                    out.matrix[(a * 9 + i) * n + col] -=
                                        w * rho * inv_k * tv * phi[j] * phi[i];
                                    let tu = dd[(UX + a) * 9 + j][cc] + th * fw * st.gu[a][cc];
                                    out.matrix[((UX + a) * 9 + i) * n + col] -=
                                        w * sd * inv_k * tu * phi[j] * phi[i];
                                }
                            }
                        }
                    }
                }
            }
        }
        // LPS of the pressure on the fluid part of the patch (discrete form only).
        if kind != PatchAffiliation::Solid && tested.is_none() && !explicit {
            let h = patch_diameter(ctx.nodes);
            let (alpha, dalpha) = lps_coefficient(prm.alpha0, rho_f, prm.nu_f, h, cvx, cvy);
            let sm = fluctuation_stiffness(&s.stiffness);
            for i in 0..N_NODES {
                let sp: f64 = (0..N_NODES).map(|j| sm[i][j] * cp[j]).sum();
                out.vector[P * 9 + i] += alpha * sp;
                if jac {
                    let row = (P * 9 + i) * n;
                    for j in 0..N_NODES {
                        out.matrix[row + P * 9 + j] += alpha * sm[i][j];
                        for cc in 0..2 {
                            out.matrix[row + cc * 9 + j] += dalpha[cc][j] * sp;
                        }
                    }
                }
            }
        }
        // Do-nothing correction on outflow faces: -(ρν ∇vᵀ n, φ) (fluid).
        for f in 0..4 {
            if !prm.outflow_ids.contains(&ctx.face_ids[f]) {
                continue;
            }
            s.face.reinit(ctx.nodes, f);
            let fc = &s.face;
            // The Q2 test functions on the face (same 1D Gauss points, straight faces).
            let ft = tested.as_deref_mut().map(|t| {
                t.face_test.reinit(ctx.nodes, f);
                &t.face_test
            });
            for q in 0..fc.n_points() {
                let (g, w, nrm) = (fc.grads(q), fc.jxw(q), fc.normal(q));
                let phi = ft.map_or(fc.values(q), |t| t.values(q));
                let mut gv = [[0.0; 2]; 2];
                for k in 0..N_NODES {
                    for (a, cv) in [cvx, cvy].into_iter().enumerate() {
                        gv[a][0] += cv[k] * g[k][0];
                        gv[a][1] += cv[k] * g[k][1];
                    }
                }
                for i in 0..N_NODES {
                    if phi[i] == 0.0 {
                        continue;
                    }
                    for a in 0..2 {
                        let t: f64 = (0..2).map(|b| gv[b][a] * nrm[b]).sum();
                        out.vector[a * 9 + i] -= w * th * mu_f * t * phi[i];
                        if jac {
                            for j in 0..N_NODES {
                                for cc in 0..2 {
                                    out.matrix[(a * 9 + i) * n + cc * 9 + j] -=
                                        w * th * mu_f * g[j][a] * nrm[cc] * phi[i];
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

impl PatchKernel for FullyEulerian {
    type Scratch = FsiScratch;

    fn scratch(&self) -> FsiScratch {
        FsiScratch {
            standard: FeValues::standard(self.fe),
            cut: FeValues::new(self.fe, cut_quadrature(self.params.cut_depth)),
            modified: FeValues::triangles(8, 0),
            modified_cut: FeValues::triangles(8, self.params.cut_depth),
            face: FaceValues::new(self.fe, self.fe.degree() + 1),
            sampler: PatchSampler::new(self.fe, self.params.cut_depth.max(2)),
            stiffness: [[0.0; N_NODES]; N_NODES],
        }
    }

    fn local_system(&self, ctx: &PatchContext, s: &mut FsiScratch, out: &mut LocalSystem) {
        self.local_system_with_affiliation(ctx, s, out, None);
        if out.want_matrix && self.shape_derivative && self.explicit_weight.is_none() {
            self.add_shape_derivative(ctx, s, out);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ips::reference_solid::{turek_hron_bar, Rectangle};
    use crate::physics::navier_stokes::tests::check_jacobian;

    /// The kernel with the affiliation frozen at a given deformation.
    struct Frozen<'a> {
        kernel: &'a FullyEulerian,
        u: Vec<f64>,
    }

    impl PatchKernel for Frozen<'_> {
        type Scratch = FsiScratch;
        fn scratch(&self) -> FsiScratch {
            self.kernel.scratch()
        }
        fn local_system(&self, ctx: &PatchContext, s: &mut FsiScratch, out: &mut LocalSystem) {
            self.kernel
                .local_system_with_affiliation(ctx, s, out, Some(&self.u));
        }
    }

    fn params() -> FsiParams {
        FsiParams {
            rho_f: 1.3,
            nu_f: 0.01,
            alpha0: 0.5,
            outflow_ids: vec![1],
            rho_s: 2.0,
            mu_s: 5.0,
            lambda_s: 20.0,
            gravity: 2.0,
            alpha_u: 0.3,
            alpha_p: 0.2,
            deformation_scale: 7.0,
            cut_depth: 2,
            solid_det_min: default_solid_det_min(),
            solid_strain_max: 0.0,
            locally_modified: false,
            crossing_rule: Default::default(),
            sliding_ids: Vec::new(),
            solid_model: SolidModel::default(),
            fold_clamp: false,
        }
    }

    /// A skewed patch of size ~0.1 with lower left corner `(x0, y0)`. (On patches of the bar's
    /// size, 0.01, the central differences of `check_jacobian` (step 1e-6) carry a truncation
    /// error of 2e-7 from the strongly nonlinear stress; it falls as the step squared, 2e-9
    /// at step 1e-7, so the Jacobian is right. A larger patch keeps the shared checker.)
    fn patch(x0: f64, y0: f64) -> [[f64; 2]; 9] {
        let f = |s: f64, t: f64| {
            [
                x0 + 0.1 * s + 0.02 * t + 0.01 * s * t,
                y0 + 0.004 * s + 0.09 * t - 0.006 * s * s,
            ]
        };
        let mut n = [[0.0; 2]; 9];
        for b in 0..3 {
            for a in 0..3 {
                n[a + 3 * b] = f(a as f64 / 2.0, b as f64 / 2.0);
            }
        }
        n
    }

    /// Pseudo-random coefficients: moderate velocities and pressures, deformation gradients of
    /// size ~0.1 (so that J > 0).
    fn coefficients(nodes: &[[f64; 2]; 9]) -> Vec<f64> {
        let mut c: Vec<f64> = (0..45)
            .map(|k| ((k * 7919) % 23) as f64 / 23.0 - 0.4)
            .collect();
        for k in 0..9 {
            c[UX * 9 + k] = 1e-3 * c[UX * 9 + k] + 0.05 * nodes[k][1];
            c[UY * 9 + k] = 1e-3 * c[UY * 9 + k] - 0.08 * nodes[k][0];
        }
        c
    }

    fn check(
        kernel: &FullyEulerian,
        nodes: &[[f64; 2]; 9],
        ids: [u8; 4],
        expect: PatchAffiliation,
    ) {
        let c = coefficients(nodes);
        let frozen = Frozen {
            kernel,
            u: c[UX * 9..].to_vec(),
        };
        let s = kernel.scratch();
        let ctx = PatchContext {
            patch: 0,
            nodes,
            solution: Some(&c),
            face_ids: ids,
        };
        assert_eq!(kernel.classify(&s, &ctx), expect);
        let err = check_jacobian(&frozen, N_FIELDS, nodes, ids, &c);
        assert!(err < 1e-7, "{expect:?}: relative Jacobian error {err:e}");
    }

    #[test]
    fn jacobian_matches_finite_differences_fluid_solid_cut() {
        // A slab Ŝ = (0, 2) × (0.5, 1) and u ≈ (0.05 y, -0.08 x): at x ≈ 0.45 the initial points
        // are shifted by ≈ (-0.03, +0.036).
        let slab = Rectangle {
            min: [0.0, 0.5],
            max: [2.0, 1.0],
        };
        let kernel = FullyEulerian::new(FeQ::Q1, params(), Arc::new(slab));
        // Fluid, with an outflow face.
        check(
            &kernel,
            &patch(0.4, 0.2),
            [255, 1, 255, 255],
            PatchAffiliation::Fluid,
        );
        // Solid: initial points y ∈ (0.5 + 0.036 - 0.03, 0.6 + 0.036).
        check(&kernel, &patch(0.4, 0.5), [255; 4], PatchAffiliation::Solid);
        // Cut by the lower edge of the slab.
        check(&kernel, &patch(0.4, 0.42), [255; 4], PatchAffiliation::Cut);
    }

    /// With [`FsiParams::fold_clamp`] a solid patch compressed beyond the guard
    /// (`det(I − ∇u) ≈ 6 > 1/0.2`, stretch 4 in x) keeps its solid rows with the clamped stress, and the
    /// element Jacobian (with the clamp's chain rule) matches central differences; without the
    /// clamp the same points are fluid.
    #[test]
    fn fold_clamp_keeps_compressed_points_solid_with_an_exact_jacobian() {
        let block = Rectangle {
            min: [0.0, 0.0],
            max: [5.0, 5.0],
        };
        let nodes = patch(0.4, 0.5);
        let mut c = coefficients(&nodes);
        for k in 0..9 {
            c[UX * 9 + k] = -3.0 * nodes[k][0] + 0.01 * nodes[k][1];
            c[UY * 9 + k] = -0.5 * nodes[k][1] - 0.02 * nodes[k][0];
        }
        let residual = |fold_clamp: bool| {
            let kernel = FullyEulerian::new(
                FeQ::Q1,
                FsiParams {
                    fold_clamp,
                    ..params()
                },
                Arc::new(block.clone()),
            );
            let frozen = Frozen {
                kernel: &kernel,
                u: c[UX * 9..].to_vec(),
            };
            let mut s = kernel.scratch();
            let ctx = PatchContext {
                patch: 0,
                nodes: &nodes,
                solution: Some(&c),
                face_ids: [255; 4],
            };
            assert_eq!(kernel.classify(&s, &ctx), PatchAffiliation::Solid);
            let err = check_jacobian(&frozen, N_FIELDS, &nodes, [255; 4], &c);
            assert!(
                err < 1e-7,
                "fold_clamp {fold_clamp}: relative Jacobian error {err:e}"
            );
            let mut out = LocalSystem::new(N_FIELDS);
            out.want_matrix = false;
            kernel.local_system_with_affiliation(&ctx, &mut s, &mut out, Some(&c[UX * 9..]));
            out.vector
        };
        let (clamped, switched) = (residual(true), residual(false));
        // The deformation rows: the solid's deformation equation with the clamp, the
        // harmonic extension without it.
        let diff: f64 = (UX * 9..N_FIELDS * 9)
            .map(|r| (clamped[r] - switched[r]).abs())
            .sum();
        assert!(diff > 1e-3, "deformation rows differ by {diff:e}");
    }

    /// The strain of the solid strain guard: zero for a rigid rotation (∇u = I − Rᵀ), the
    /// uniaxial value for a stretch, infinite for a singular `I − ∇u`.
    #[test]
    fn green_strain_norm_of_rotation_stretch_and_fold() {
        let (c, s) = (0.7f64.cos(), 0.7f64.sin());
        let rot = [[1.0 - c, -s], [s, 1.0 - c]]; // I − Rᵀ with R = [[c, −s], [s, c]]
        assert!(green_strain_norm(&rot) < 1e-14);
        // F = diag(1.2, 1): I − ∇u = diag(1/1.2, 1).
        let stretch = [[1.0 - 1.0 / 1.2, 0.0], [0.0, 0.0]];
        let e = 0.5 * (1.2f64 * 1.2 - 1.0);
        assert!((green_strain_norm(&stretch) - e).abs() < 1e-14);
        assert!(green_strain_norm(&[[1.0, 0.0], [0.0, 0.0]]).is_infinite());
    }

    /// With a strain limit, the points of a cut patch strained beyond it are fluid: the
    /// deformation rows then carry the extension alone (they do not depend on `v`), while
    /// without the limit, or with a loose one, the deformation equation is there.
    #[test]
    fn strain_guard_turns_overstrained_points_fluid() {
        let slab = Rectangle {
            min: [0.0, 0.5],
            max: [2.0, 1.0],
        };
        let nodes = patch(0.4, 0.42);
        let c = coefficients(&nodes);
        // The coefficients' deformation gradient is about (0.05, −0.08): strain ≈ 0.05.
        let residual = |strain_max: f64, v_shift: f64| {
            let mut p = params();
            p.solid_strain_max = strain_max;
            let k = FullyEulerian::new(FeQ::Q1, p, Arc::new(slab));
            let mut cc = c.clone();
            for x in &mut cc[..18] {
                *x += v_shift;
            }
            let mut s = k.scratch();
            let ctx = PatchContext {
                patch: 0,
                nodes: &nodes,
                solution: Some(&cc),
                face_ids: [255; 4],
            };
            let mut out = LocalSystem::new(N_FIELDS);
            out.want_matrix = false;
            k.local_system_with_affiliation(&ctx, &mut s, &mut out, Some(&c[UX * 9..]));
            out.vector[UX * 9..].to_vec()
        };
        let free = residual(0.0, 0.0);
        assert_eq!(residual(1.0, 0.0), free, "a loose limit changes nothing");
        assert!(
            residual(0.0, 0.1) != free,
            "the deformation equation sees v"
        );
        assert_eq!(
            residual(1e-3, 0.1),
            residual(1e-3, 0.0),
            "overstrained points are fluid: no v in the deformation rows"
        );
    }

    /// The element Jacobian of a locally modified patch (P1 on its triangles, resolved and
    /// unresolved) against central differences, affiliation and geometry frozen.
    /// A slab `(0, 2) × (0.5, 1)` whose lower edge crosses the patch `patch(0.4, 0.42)` between
    /// opposite edges: the slab, the patch, its coefficients, and its resolved modification
    /// with the same patch marked unresolved.
    fn slab_modified_patch() -> (Rectangle, [[f64; 2]; 9], Vec<f64>, [ModifiedPatch; 2]) {
        let slab = Rectangle {
            min: [0.0, 0.5],
            max: [2.0, 1.0],
        };
        let nodes = patch(0.4, 0.42);
        let c = coefficients(&nodes);
        let mp = crate::ips::modified::modify_patch(
            &slab,
            &nodes,
            &c[UX * 9..],
            &[false; 9],
            &[false; 9],
            crate::ips::modified::CrossingRule::Interpolated,
        )
        .expect("the slab's edge crosses the patch between opposite edges");
        assert!(mp.resolved && mp.moved[4]);
        let mut unresolved = mp.clone();
        unresolved.resolved = false;
        (slab, nodes, c, [mp, unresolved])
    }

    #[test]
    fn folding_test_of_modified_triangles_is_the_kernels() {
        // u = a (x − x_0): det(I − ∇u) = (1 − a)² on every triangle; the closure masks count a
        // solid triangle as fluid exactly when the kernel's folding test does.
        let (_, _, _, [mp, _]) = slab_modified_patch();
        let det_min = default_solid_det_min();
        for (a, folds) in [
            (0.0, false),
            (0.5, false),
            (0.6, true),
            (-1.5, true),
            (-1.2, false),
        ] {
            // Affine in the moved node positions: ∇u = a I on every triangle.
            let mut u = [0.0; 18];
            for k in 0..N_NODES {
                u[k] = a * (mp.nodes[k][0] - 0.4);
                u[9 + k] = a * (mp.nodes[k][1] - 0.42);
            }
            for t in &mp.triangles {
                assert_eq!(triangle_folds(&mp, t, &u, det_min), folds, "a = {a}");
            }
        }
    }

    #[test]
    fn jacobian_matches_finite_differences_on_locally_modified_patches() {
        let (slab, nodes, c, patches) = slab_modified_patch();
        for m in patches {
            let mut kernel = FullyEulerian::new(FeQ::Q1, params(), Arc::new(slab));
            kernel.modified_patches = Some(Arc::new(vec![Some(m.clone())]));
            let frozen = Frozen {
                kernel: &kernel,
                u: c[UX * 9..].to_vec(),
            };
            let err = check_jacobian(&frozen, N_FIELDS, &nodes, [255; 4], &c);
            assert!(
                err < 1e-7,
                "resolved {}: relative Jacobian error {err:e}",
                m.resolved
            );
        }
    }

    /// The Q2-tested (continuous) form on a locally modified patch tests the *discrete* trial
    /// function (P1 on the triangles) on the triangles' phases: with weights `a + b s_k + c t_k`
    /// (`s, t` the patch reference coordinates, reproduced exactly by both test spaces) it
    /// equals the discrete form with the same weights. With the bilinear trial function on the
    /// unmodified cells (the form before the modified patches were honoured) it does not.
    #[test]
    fn q2_tested_form_on_locally_modified_patches_is_the_discrete_one_for_linear_weights() {
        let (slab, nodes, c, patches) = slab_modified_patch();
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [255; 4],
        };
        let weighted = |r: &[f64], f: usize| -> f64 {
            (0..9)
                .map(|k| {
                    let (sk, tk) = ((k % 3) as f64 / 2.0, (k / 3) as f64 / 2.0);
                    (0.7 - 1.3 * sk + 2.1 * tk) * r[f * 9 + k]
                })
                .sum()
        };
        let forms = |kernel: &FullyEulerian| {
            let (mut s, mut t) = (kernel.scratch(), kernel.tested_scratch());
            let mut q1 = LocalSystem {
                n: 45,
                matrix: Vec::new(),
                vector: vec![0.0; 45],
                want_matrix: false,
            };
            kernel.local_system(&ctx, &mut s, &mut q1);
            let mut q2 = vec![0.0; 45];
            kernel.residual_tested_q2_into(&ctx, &mut s, &mut t, &mut q2);
            (q1.vector, q2)
        };
        for m in patches {
            let mut kernel = FullyEulerian::new(FeQ::Q1, params(), Arc::new(slab));
            kernel.frozen_affiliation = Some(Arc::new(vec![c[UX * 9..].try_into().unwrap()]));
            kernel.modified_patches = Some(Arc::new(vec![Some(m.clone())]));
            let (q1, q2) = forms(&kernel);
            for f in [VX, VY, UX, UY] {
                let (a, b) = (weighted(&q1, f), weighted(&q2, f));
                let scale = q1[f * 9..f * 9 + 9].iter().map(|v| v.abs()).sum::<f64>();
                assert!(
                    (a - b).abs() <= 1e-10 * scale,
                    "resolved {}, field {f}: discrete {a:e}, Q2-tested {b:e}",
                    m.resolved
                );
            }
            // The same weights on the unmodified cells' form differ (the hull geometry).
            if m.resolved {
                let mut plain = FullyEulerian::new(FeQ::Q1, params(), Arc::new(slab));
                plain.frozen_affiliation = Some(Arc::new(vec![c[UX * 9..].try_into().unwrap()]));
                let (_, q2_plain) = forms(&plain);
                let (a, b) = (weighted(&q1, VX), weighted(&q2_plain, VX));
                assert!(
                    (a - b).abs() > 1e-6 * a.abs().max(b.abs()),
                    "{a:e} vs {b:e}"
                );
            }
        }
    }

    #[test]
    fn jacobian_with_time_terms_matches_finite_differences() {
        let slab = Rectangle {
            min: [0.0, 0.5],
            max: [2.0, 1.0],
        };
        for (x0, y0, ids, expect) in [
            (0.4, 0.2, [255, 1, 255, 255], PatchAffiliation::Fluid),
            (0.4, 0.5, [255; 4], PatchAffiliation::Solid),
            (0.4, 0.42, [255; 4], PatchAffiliation::Cut),
        ] {
            let nodes = patch(x0, y0);
            // Old state: a different pseudo-random state of the same kind.
            let mut old = [0.0; 45];
            let c = coefficients(&nodes);
            for (k, o) in old.iter_mut().enumerate() {
                *o = c[k] * 0.7 + 0.01 * ((k * 31) % 7) as f64;
            }
            // With and without a frame velocity of the IPS transfer.
            let mut w = [0.0; 18];
            for (k, wk) in w.iter_mut().enumerate() {
                *wk = 0.1 * ((k * 13) % 5) as f64 - 0.2;
            }
            // Backward Euler and the implicit part of a θ-scheme.
            for (frame, theta) in [(None, 1.0), (Some(w), 1.0), (Some(w), 0.6)] {
                let mut kernel = FullyEulerian::new(FeQ::Q1, params(), Arc::new(slab));
                kernel.theta = theta;
                kernel.time = Some(TimeTerms {
                    k: 0.37,
                    old: Arc::new(vec![old]),
                    frame_velocity: frame.map(|w| Arc::new(vec![w])),
                    old_derivative: None,
                });
                check(&kernel, &nodes, ids, expect);
            }
        }
    }

    #[test]
    fn q2_tested_residual_agrees_with_the_discrete_one_on_patch_bilinear_tests() {
        // A function bilinear on the whole patch is both a Q1 (cells) and a Q2 (patch)
        // function with the same nine nodal values, and its LPS fluctuation vanishes: testing
        // with it must give the same number either way wherever the two rules integrate
        // exactly — fluid patches on a parallelogram (polynomial integrands of degree <= 3
        // per direction, exact for 2 and 3 Gauss points) and cut patches (the same cut rule).
        let slab = Rectangle {
            min: [0.0, 0.5],
            max: [2.0, 1.0],
        };
        let kernel = FullyEulerian::new(FeQ::Q1, params(), Arc::new(slab));
        let parallelogram = |x0: f64, y0: f64| {
            let mut n = [[0.0; 2]; 9];
            for b in 0..3 {
                for a in 0..3 {
                    let (s, t) = (a as f64 / 2.0, b as f64 / 2.0);
                    n[a + 3 * b] = [x0 + 0.1 * s + 0.03 * t, y0 + 0.01 * s + 0.09 * t];
                }
            }
            n
        };
        let bilinear: Vec<f64> = (0..9)
            .map(|k| {
                let (s, t) = ((k % 3) as f64 / 2.0, (k / 3) as f64 / 2.0);
                0.3 - 0.7 * s + 1.1 * t + 0.9 * s * t
            })
            .collect();
        for (nodes, ids, expect) in [
            (
                parallelogram(0.4, 0.2),
                [255, 1, 255, 255],
                PatchAffiliation::Fluid,
            ),
            (parallelogram(0.4, 0.42), [255; 4], PatchAffiliation::Cut),
        ] {
            let c = coefficients(&nodes);
            let ctx = PatchContext {
                patch: 0,
                nodes: &nodes,
                solution: Some(&c),
                face_ids: ids,
            };
            let mut s = kernel.scratch();
            assert_eq!(kernel.classify(&s, &ctx), expect);
            let mut t = kernel.tested_scratch();
            let mut out = LocalSystem::new(N_FIELDS);
            out.want_matrix = false;
            kernel.local_system(&ctx, &mut s, &mut out);
            let mut r2 = vec![0.0; 45];
            kernel.residual_tested_q2_into(&ctx, &mut s, &mut t, &mut r2);
            for f in 0..N_FIELDS {
                let a: f64 = (0..9).map(|k| bilinear[k] * out.vector[f * 9 + k]).sum();
                let b: f64 = (0..9).map(|k| bilinear[k] * r2[f * 9 + k]).sum();
                let scale = (0..9)
                    .map(|k| out.vector[f * 9 + k].abs())
                    .fold(1e-14, f64::max);
                assert!(
                    (a - b).abs() <= 1e-11 * scale,
                    "{expect:?}, field {f}: Q1-tested {a:e}, Q2-tested {b:e}"
                );
            }
        }
    }

    #[test]
    fn time_terms_vanish_at_a_steady_state() {
        // With U^{n-1} = U the time terms add nothing.
        let kernel0 = FullyEulerian::new(FeQ::Q1, params(), Arc::new(turek_hron_bar()));
        let nodes = patch(0.35, 0.15);
        let c = coefficients(&nodes);
        let mut kernel = kernel0.clone();
        let mut old = [0.0; 45];
        old.copy_from_slice(&c);
        kernel.time = Some(TimeTerms {
            k: 0.1,
            old: Arc::new(vec![old]),
            frame_velocity: None,
            old_derivative: None,
        });
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [255; 4],
        };
        let (mut s0, mut s1) = (kernel0.scratch(), kernel.scratch());
        let (mut o0, mut o1) = (LocalSystem::new(N_FIELDS), LocalSystem::new(N_FIELDS));
        o0.want_matrix = false;
        o1.want_matrix = false;
        kernel0.local_system(&ctx, &mut s0, &mut o0);
        kernel.local_system(&ctx, &mut s1, &mut o1);
        for (a, b) in o0.vector.iter().zip(&o1.vector) {
            assert!((a - b).abs() <= 1e-12 * a.abs().max(1.0));
        }
    }

    #[test]
    fn theta_parts_add_up_to_backward_euler() {
        // θ · (dynamic terms at U) + time terms + implicit terms, plus the explicit part
        // (1 − θ) · (dynamic terms) at the same U, is the backward-Euler residual at U; on a
        // fluid, a solid and a cut patch, with an outflow face and a frame velocity.
        let slab = Rectangle {
            min: [0.0, 0.5],
            max: [2.0, 1.0],
        };
        for (x0, y0, ids) in [
            (0.4, 0.2, [255, 1, 255, 255]),
            (0.4, 0.5, [255; 4]),
            (0.4, 0.42, [255; 4]),
        ] {
            let nodes = patch(x0, y0);
            let c = coefficients(&nodes);
            let mut old = [0.0; 45];
            for (k, o) in old.iter_mut().enumerate() {
                *o = c[k] * 0.7 + 0.01 * ((k * 31) % 7) as f64;
            }
            let mut w = [0.0; 18];
            for (k, wk) in w.iter_mut().enumerate() {
                *wk = 0.1 * ((k * 13) % 5) as f64 - 0.2;
            }
            let mut be = FullyEulerian::new(FeQ::Q1, params(), Arc::new(slab));
            be.time = Some(TimeTerms {
                k: 0.37,
                old: Arc::new(vec![old]),
                frame_velocity: Some(Arc::new(vec![w])),
                old_derivative: None,
            });
            let mut implicit = be.clone();
            implicit.theta = 0.6;
            let mut explicit = be.clone();
            explicit.explicit_weight = Some(0.4);
            let ctx = PatchContext {
                patch: 0,
                nodes: &nodes,
                solution: Some(&c),
                face_ids: ids,
            };
            let eval = |k: &FullyEulerian| {
                let mut s = k.scratch();
                let mut o = LocalSystem::new(N_FIELDS);
                o.want_matrix = false;
                k.local_system(&ctx, &mut s, &mut o);
                o.vector
            };
            let (r_be, r_i, r_e) = (eval(&be), eval(&implicit), eval(&explicit));
            let scale = r_be.iter().fold(0.0f64, |m, v| m.max(v.abs()));
            assert!(r_e.iter().any(|v| v.abs() > 1e-6 * scale));
            for ((a, b), e) in r_be.iter().zip(&r_i).zip(&r_e) {
                assert!((a - b - e).abs() <= 1e-10 * scale, "{a} vs {b} + {e}");
            }
        }
    }

    #[test]
    fn bar_at_rest_under_no_load_has_zero_residual() {
        let mut p = params();
        p.gravity = 0.0;
        let kernel = FullyEulerian::new(FeQ::Q1, p, Arc::new(turek_hron_bar()));
        let mut nodes = patch(0.0, 0.0);
        for x in nodes.iter_mut() {
            *x = [0.4 + 0.1 * x[0], 0.195 + 0.1 * x[1]];
        }
        let c = vec![0.0; 45];
        let mut s = kernel.scratch();
        let mut out = LocalSystem::new(N_FIELDS);
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [255; 4],
        };
        kernel.local_system(&ctx, &mut s, &mut out);
        assert!(out.vector.iter().all(|v| v.abs() < 1e-14));
    }

    #[test]
    fn gravity_load_equals_solid_weight() {
        // u = 0, patch fully inside the bar: Σ_i R_{v_y, i} = ρ̂_s g |patch|.
        let kernel = FullyEulerian::new(FeQ::Q1, params(), Arc::new(turek_hron_bar()));
        let mut nodes = [[0.0; 2]; 9];
        for b in 0..3 {
            for a in 0..3 {
                nodes[a + 3 * b] = [0.4 + 0.004 * a as f64, 0.194 + 0.004 * b as f64];
            }
        }
        let c = vec![0.0; 45];
        let mut s = kernel.scratch();
        let mut out = LocalSystem::new(N_FIELDS);
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [255; 4],
        };
        kernel.local_system(&ctx, &mut s, &mut out);
        let total: f64 = out.vector[9..18].iter().sum();
        let expect = 2.0 * 2.0 * 0.008 * 0.008;
        assert!((total - expect).abs() < 1e-14, "{total} vs {expect}");
    }
}
