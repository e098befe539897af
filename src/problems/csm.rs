//! The csm-1 benchmark of Turek & Hron in the Fully Eulerian formulation (seed §6.6.1,
//! Table 6.1; BENCHMARKS §2.1): the elastic bar attached to the cylinder bends under gravity
//! `g_s` acting on the solid only, the fluid is at rest, and the stationary state is sought.
//!
//! # Setting
//! Channel `[0, 2.5] × [0, 0.41]` minus the cylinder of radius 0.05 around (0.2, 0.2); reference
//! solid `Ŝ` = [`turek_hron_bar`]. Unknowns `(v, p, u)` of [`FullyEulerian`] (Q1 everywhere).
//! Boundary conditions ([`constraints`]): `v = 0` on the inflow, the walls and the cylinder,
//! do-nothing at the outflow; `u = 0` on the cylinder only, which clamps the bar, and
//! homogeneous Neumann data for the harmonic extension of `u` on the channel's outer boundary
//! (Problem 6.7 takes `u ∈ H¹₀(Ω)`; the outer Dirichlet condition was dropped in commit
//! 7bfa9b4). Nothing but the extension keeps the walls fluid: at `g = 8` the bar comes down to
//! the bottom wall, and `u` there follows the bar (measured: `docs/results/csm1.md`).
//!
//! # Pseudo-time path ([`solve_pseudo_time`], the one that reaches g = 2, 4, 8)
//! The stationary limit of backward-Euler time stepping of the full Problem 6.7 with the time
//! terms of [`crate::physics::fully_eulerian::TimeTerms`], driven by
//! [`crate::solver::time::run`]: gravity ramped over [`PseudoTime::ramp_time`], each step one
//! frozen-domain Newton solve ([`newton_natural`]) with the affiliation taken from the old step
//! (explicit interface), the step size limited so that the solid moves by at most about one cell
//! per step ([`PseudoTime::max_move_cells`]) and grown on easy steps up to `k_max`, the mesh
//! rebuilt around the interface after every step, until the solid's motion per second, the tip
//! value and the mesh have settled. See [`solve_pseudo_time`] for why this works where the
//! continuation below stalled.
//!
//! # Gravity continuation ([`solve`], the older path; stalls below g = 2)
//! 1. The base mesh ([`CsmParams::n_global`] uniform refinements) is refined, level by level,
//!    in every cell that is solid, cut, or within [`CsmParams::band`] target-cell diameters of
//!    the interface, until those cells reach [`CsmParams::target_level`] ([`adapt_to_interface`]).
//!    The solid interior is refined as well: the bar is only 0.02 thick and bends, and Q1
//!    needs several cells across it.
//! 2. Gravity continuation: `g` is raised in [`CsmParams::gravity_steps`] equal steps (halved on
//!    a Newton failure); each step is a damped Newton solve with the affiliation frozen in
//!    the Jacobian, from the previous state.
//! 3. After every step the mesh is rebuilt from the base mesh around the *current* interface
//!    (so the region the bar has left is coarse again), the solution is transferred, and the
//!    step is re-solved; at the final gravity this is repeated until the rebuilt mesh equals
//!    the mesh of the last solve ("mesh and solution agree") or [`CsmParams::max_cycles`].
//! 4. The tip value: `x_A` with `x_A - u(x_A) = A` by Newton's method with `F = I - ∇u`
//!    ([`tip_deformation`]); reported `u(x_A)`.
//!
//! # Parameter choices (see also `physics::fully_eulerian`)
//! * `deformation_scale s_d = μ_s / 0.02²` (bar thickness): puts the deformation equation's
//!   mass-matrix block (`s_d h²/9`) within two orders of the solid stiffness block (`μ_s`).
//! * `α_u = 1`: the harmonic extension rows stand alone in the fluid, so its size does not
//!   change `u` there; on cut patches it is `~1e-2…1e-3` of the deformation-equation block, so
//!   its perturbation of `v` (the velocity must vanish in the stationary state) stays small —
//!   [`CsmResult::max_velocity`] reports it.
//! * `α_p = 1e-6`: of the size of the fluid's LPS coefficient `α_0 h²/(ρ_f ν_f)` on the finest
//!   meshes, so the pressure extension neither dominates nor vanishes against the fluid rows.

use crate::assembly::{norms, Assembler};
use crate::error::{Error, Result};
use crate::fe::{transfer, AffineConstraints, DofHandler, FeQ, N_NODES};
use crate::ips::branch::MaterialBranch;
use crate::ips::reference_solid::turek_hron_bar;
use crate::ips::ReferenceSolid;
use crate::mesh::{coarse, CoarseMesh, QuadMesh};
use crate::physics::fully_eulerian::{
    FsiParams, FullyEulerian, FIELD_NAMES, N_FIELDS, UX, UY, VX, VY,
};
use crate::solver::direct::{DirectSolver, LinearSolver};
use crate::solver::lagged::{LaggedSettings, LaggedSolver};
use crate::solver::newton::{self, AssembledSystem, NewtonSettings};
use std::sync::Arc;
use std::time::Instant;

/// Channel length.
pub const LENGTH: f64 = 2.5;
/// Channel height.
pub const HEIGHT: f64 = 0.41;
/// Cylinder centre.
pub const CENTER: [f64; 2] = [0.2, 0.2];
/// Cylinder radius.
pub const RADIUS: f64 = 0.05;
/// The tip of the bar in the reference configuration.
pub const TIP: [f64; 2] = [0.6, 0.2];

/// Boundary ids of the coarse mesh.
pub mod ids {
    /// Inflow, x = 0.
    pub const INFLOW: u8 = 0;
    /// Outflow, x = L.
    pub const OUTFLOW: u8 = 1;
    /// Bottom wall.
    pub const BOTTOM: u8 = 2;
    /// Top wall.
    pub const TOP: u8 = 3;
    /// The cylinder.
    pub const CYLINDER: u8 = 4;
}

/// Reference values `(g, u_x(A), u_y(A))` (BENCHMARKS §2.1): Turek–Hron 2006 for g = 2, Wick
/// for g = 4, the seed's finest Eulerian mesh for g = 8 (the bar touches the bottom).
pub const REFERENCE: [(f64, f64, f64); 3] = [
    (2.0, -7.187e-3, -66.10e-3),
    (4.0, -25.33e-3, -122.3e-3),
    (8.0, -66.857e-3, -192.35e-3),
];

/// The reference `(u_x(A), u_y(A))` for gravity `g`, if tabulated.
pub fn reference(g: f64) -> Option<(f64, f64)> {
    REFERENCE
        .iter()
        .find(|r| (r.0 - g).abs() < 1e-12)
        .map(|r| (r.1, r.2))
}

/// csm-1's [`FsiParams::solid_det_min`]: a point of the IPS solid counts as solid only if
/// `J = det(I − ∇u)` of the frozen deformation lies in `[0.8, 1.25]`.
///
/// Why (measured, Q2, level 4, g = 2, the step at t = 2.57 s that was rejected five times
/// with the kernel default 0.2): the largest entries of the step's residual came from
/// quadrature points of one cut patch at the lower corner of the bar's end that had just
/// changed from fluid to solid; their frozen deformation was the extension's, with
/// `∂u_y/∂y ≈ −0.30` and `J = 1.21 … 1.29`, and Newton's first trial steps there reached
/// `|∇u| ≈ 5` and `|σ_s| ≈ 3e8` Pa. Such a point is not solid material: the bar's strains are
/// small, so no solid point should change its volume by 20 %. With 0.8 they stay fluid
/// until the extension has relaxed: the same run has no rejected step (29 steps, 83 s
/// instead of 74 steps, 982 s) and moves u(A) by 0.2 % (`docs/results/csm1.md`).
pub const SOLID_DET_MIN: f64 = 0.8;

/// Parameters of a csm-1 run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CsmParams {
    /// Gravity `g_s` on the solid (m/s²).
    pub gravity: f64,
    /// Material, extension and quadrature parameters of the Fully Eulerian system (its
    /// `gravity` is overwritten by the continuation).
    pub fsi: FsiParams,
    /// The element of every field: Q1 on cells (the seed's) or Q2 on patches (same nodes).
    #[serde(default = "default_element")]
    pub element: FeQ,
    /// Uniform refinements of the coarse mesh (>= 1).
    pub n_global: u8,
    /// Level of the cells in and around the solid (coarse cells near the bar are 0.1 wide,
    /// so level `L` cells have diameter `0.1·√2 / 2^L`).
    pub target_level: u8,
    /// Width of the refined band around the interface, in target-level cell diameters.
    pub band: f64,
    /// Number of equal gravity steps.
    pub gravity_steps: usize,
    /// Maximum number of rebuild-and-resolve cycles at the final gravity.
    pub max_cycles: usize,
    /// Relative tolerance of the geometric fixed point ([`solve_fixed_point`]).
    pub fp_tol: f64,
    /// Maximum number of geometric fixed-point iterations per solve.
    pub max_fp: usize,
    /// Newton settings of the frozen-domain solves.
    pub newton: NewtonSettings,
    /// Settings of the pseudo-time path ([`solve_pseudo_time`]).
    pub pseudo_time: PseudoTime,
    /// Reuse each pseudo-time step's first LU factorization over its later Newton matrices
    /// as a GMRES preconditioner ([`LaggedSolver`]); `None`: factorize every Newton matrix.
    #[serde(default)]
    pub lagged_lu: Option<LaggedSettings>,
    /// Free slip (`v_x` free, `v_y = 0`) on the bottom wall instead of no-slip, in the
    /// pseudo-time path only: a diagnostic of the g = 8 contact, where the no-slip wall holds
    /// the bar's points next to it (through the deformation equation) where it touches down.
    #[serde(default)]
    pub bottom_free_slip: bool,
    /// Columns of the coarse mesh between the cylinder's box and the outflow
    /// ([`crate::mesh::coarse::channel_with_hole_columns`]; `None`: 22, spacing 0.1, a mesh line on the
    /// bar's tip `x = 0.6` on every level). Other values move the vertical mesh lines
    /// downstream of the box, and with them the cut positions along the bar: a family of
    /// meshes per value measures how much of a level's tip value is the cut position's.
    #[serde(default)]
    pub downstream_columns: Option<usize>,
}

/// Settings of the pseudo-time path to the stationary limit ([`solve_pseudo_time`]).
///
/// Choices, with reasons: the bar's first bending period is about 1 s, so a load ramped
/// faster than that overshoots dynamically by up to 2× (measured, level 4, g = 2, T_ramp = 1:
/// u_y(A) = −79e-3 at t = 2.4 s against about −60e-3 static, and the run failed there with an
/// inverted point; at g = 8 the bar hits the wall). `ramp_time = 1` is enough on level 3 for
/// g = 2, 4; use 5 s on finer meshes and 10 s for g = 8. Backward Euler with `k` up to 2 s
/// damps what remains within a few steps.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PseudoTime {
    /// Gravity ramp `g(t) = g · min(1, t / ramp_time)` (0: applied at once).
    pub ramp_time: f64,
    /// Rebuild the mesh around the interface after every this many steps.
    pub remesh_every: usize,
    /// Geometric iterations per step: 1 freezes the domain at `U^{n-1}` (explicit interface),
    /// more re-freeze it at the new iterate and re-solve (implicit, fixed point).
    pub geometry_iterations: usize,
    /// Newton stops at `‖R‖ ≤ max(newton.abs_tol, load_rel_tol · ‖R_load‖)`, `R_load` the
    /// residual of the resting bar under the full gravity.
    pub load_rel_tol: f64,
    /// Largest motion of the deformation per step, in smallest cell diameters: the domain of
    /// a step is frozen at the old state (explicit interface), so the interface may not run
    /// ahead of it by more than about a cell. A step moving more than twice this is rejected;
    /// the next step is sized to move about this much.
    pub max_move_cells: f64,
    /// Step size control and stationary test.
    pub settings: crate::solver::time::TimeSettings,
}

impl Default for PseudoTime {
    fn default() -> Self {
        Self {
            ramp_time: 1.0,
            remesh_every: 1,
            geometry_iterations: 1,
            load_rel_tol: 1e-8,
            max_move_cells: 1.0,
            settings: crate::solver::time::TimeSettings {
                k0: 0.05,
                k_min: 1e-3,
                k_max: 2.0,
                grow: 1.5,
                shrink: 0.5,
                easy_iterations: 5,
                // Steps of the g = 2, level 4 run need at most 12 (measured).
                max_accepted_iterations: 15,
                t_end: 200.0,
                max_steps: 300,
                // m/s, max over the solid's nodes: the flip-flop of single quadrature points
                // at the interface keeps solid nodes next to it moving by ~1e-4 m per step
                // (level 3, g = 4: rate 2.8e-4 m/s at t = 200 s with the tip settled to 1e-5).
                stationary_tol: 1e-3,
                // The explicit interface leaves a limit cycle of single quadrature points
                // flipping phase: measured tip amplitude ~1e-4 relative (level 3, g = 2).
                // g = 4, level 3: the tip keeps alternating by 3e-3 relative (flip-flop);
                // the amplitude is reported ([`CsmResult::tip_oscillation`]).
                monitor_tol: 5e-3,
                monitor_floor: 1e-4,
                settled_steps: 3,
                // Raised to `k_max` by the path ([`pseudo_time_from`]).
                settle_min_k: 0.0,
            },
        }
    }
}

impl Default for CsmParams {
    fn default() -> Self {
        let mu_s = 0.5e6;
        Self {
            gravity: 2.0,
            fsi: FsiParams {
                rho_f: 1e3,
                nu_f: 1e-3,
                alpha0: 0.5,
                outflow_ids: vec![ids::OUTFLOW],
                rho_s: 1e3,
                mu_s,
                lambda_s: 2e6,
                gravity: 2.0,
                // Small against the deformation equation's weight s_d |S ∩ supp ψ| on the cut
                // patches: a node shares one deformation row between both terms, and the
                // stationary state has a velocity ~ α_u / (s_d |S ∩ supp ψ|) at the nodes whose
                // functions barely touch the solid, which drives a steady flow next to the bar.
                // Measured (Q2, g = 2, level 4 from rest): α_u = 1: max |v| 0.068 m/s, u(A)
                // (−7.082, −65.621)e-3; 1e-2: 5.6e-3 m/s, (−7.167, −65.999)e-3; 1e-3 and 1e-4:
                // the path fails at t = 2.77 s (the fluid nodes' deformation is then left to the
                // deformation equation on solid slivers, and a step after remeshing starts with
                // a stress of 1e8 there). `docs/results/csm1.md`.
                alpha_u: 1e-2,
                alpha_p: 1e-6,
                deformation_scale: mu_s / (0.02 * 0.02),
                cut_depth: 3,
                solid_det_min: SOLID_DET_MIN,
                locally_modified: false,
                crossing_rule: Default::default(),
                sliding_ids: Vec::new(),
                solid_model: Default::default(),
                solid_strain_max: 0.0,
                fold_clamp: false,
            },
            element: FeQ::Q1,
            n_global: 1,
            target_level: 4,
            band: 2.0,
            gravity_steps: 2,
            max_cycles: 6,
            fp_tol: 1e-6,
            max_fp: 40,
            newton: NewtonSettings {
                abs_tol: 1e-10,
                rel_tol: 1e-9,
                max_iterations: 25,
                max_backtracks: 10,
                verbose: false,
            },
            pseudo_time: PseudoTime::default(),
            lagged_lu: None,
            bottom_free_slip: false,
            downstream_columns: None,
        }
    }
}

impl CsmParams {
    /// Checks the parameters.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: String| {
            Err(Error::InvalidParameter {
                name: name.into(),
                reason,
            })
        };
        if let Some(l) = &self.lagged_lu {
            l.validate()?;
        }
        let f = &self.fsi;
        for (name, v) in [
            ("rho-f", f.rho_f),
            ("nu-f", f.nu_f),
            ("rho-s", f.rho_s),
            ("mu-s", f.mu_s),
            ("alpha-u", f.alpha_u),
            ("alpha-p", f.alpha_p),
            ("deformation-scale", f.deformation_scale),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, format!("must be finite and positive, got {v}"));
            }
        }
        if !(self.gravity.is_finite() && self.gravity >= 0.0) {
            return bad(
                "gravity",
                format!("must be finite and >= 0, got {}", self.gravity),
            );
        }
        if !(f.lambda_s.is_finite() && f.lambda_s > -f.mu_s) {
            return bad("lambda-s", "must be > -mu_s".into());
        }
        if self.n_global < 1 || self.target_level < self.n_global || self.target_level > 12 {
            return bad(
                "levels",
                format!(
                    "need 1 <= n_global <= target_level <= 12, got {} and {}",
                    self.n_global, self.target_level
                ),
            );
        }
        if f.cut_depth > 6 {
            return bad("cut-depth", format!("must be <= 6, got {}", f.cut_depth));
        }
        if self.gravity_steps == 0 {
            return bad("gravity-steps", "must be >= 1".into());
        }
        if !(self.band.is_finite() && self.band >= 0.0) {
            return bad("band", "must be finite and >= 0".into());
        }
        Ok(())
    }
}

fn default_element() -> FeQ {
    FeQ::Q1
}

/// The coarse mesh of the Turek–Hron channel.
pub fn coarse_mesh() -> Arc<CoarseMesh> {
    Arc::new(
        coarse::channel_with_hole(LENGTH, HEIGHT, CENTER, RADIUS)
            .expect("the Turek–Hron channel is valid"),
    )
}

/// The coarse Turek–Hron channel with `downstream_columns` columns downstream of the
/// cylinder's box (`None`: [`coarse_mesh`], 22 columns).
///
/// # Errors
/// `downstream_columns = Some(0)`.
pub fn coarse_mesh_columns(downstream_columns: Option<usize>) -> Result<Arc<CoarseMesh>> {
    match downstream_columns {
        None => Ok(coarse_mesh()),
        Some(n) => Ok(Arc::new(coarse::channel_with_hole_columns(
            LENGTH,
            HEIGHT,
            CENTER,
            RADIUS,
            Some(n),
        )?)),
    }
}

/// Constraints: hanging nodes; `v = 0` on inflow, walls and cylinder; `u = 0` on the cylinder
/// only (homogeneous Neumann data for the harmonic extension elsewhere, see the module docs).
pub fn constraints(dofs: &DofHandler) -> AffineConstraints {
    constraints_with(dofs, false)
}

/// [`constraints`], with `bottom_free_slip` only `v_y = 0` on the bottom wall (`v_x` free): a
/// diagnostic of the contact at g = 8 ([`CsmParams::bottom_free_slip`]).
pub fn constraints_with(dofs: &DofHandler, bottom_free_slip: bool) -> AffineConstraints {
    use ids::*;
    let mut c = AffineConstraints::hanging_nodes(dofs);
    for f in [VX, VY] {
        let walls: &[u8] = if bottom_free_slip && f == VX {
            &[INFLOW, TOP, CYLINDER]
        } else {
            &[INFLOW, BOTTOM, TOP, CYLINDER]
        };
        c.add_dirichlet(dofs, walls, f, |_| 0.0);
    }
    for f in [UX, UY] {
        c.add_dirichlet(dofs, &[CYLINDER], f, |_| 0.0);
    }
    c.close();
    c
}

/// Flags the cells of `mesh` below `target_level` that are solid, cut, or within `band`
/// target-level cell diameters of the interface of the deformation in `x` (a nodal vector on
/// `dofs`, fields as in [`FullyEulerian`]).
///
/// Each cell is sampled at its 3 × 3 vertex, edge-midpoint and centre points; with the Lipschitz
/// bound 2 of `x ↦ x - u(x)` (see `ips::affiliation`) a cell whose samples are all fluid and
/// farther than `band·h_target + diam/2` from `∂Ŝ` cannot meet the band.
pub fn interface_flags(
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    solid: &dyn ReferenceSolid,
    target_level: u8,
    band: f64,
) -> Vec<bool> {
    interface_band_flags(mesh, dofs, x, solid, target_level, band, target_level)
}

/// [`interface_flags`] with the solid's interior graded: cells within `band` target-cell
/// diameters of the interface (on either side) are flagged up to `target_level`, cells deeper
/// inside the solid only up to `interior_level` (`interior_level >= target_level` gives
/// [`interface_flags`]). Why: the error of the cut cells is geometric and needs small cells at
/// the interface only (`docs/results/fsi1_analysis.md`), while the interior of a long bar at the
/// interface level would dominate the unknowns.
pub fn interface_band_flags(
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    solid: &dyn ReferenceSolid,
    target_level: u8,
    band: f64,
    interior_level: u8,
) -> Vec<bool> {
    let nf = dofs.n_fields();
    let fe = dofs.fe();
    let cells = mesh.cells();
    (0..cells.len())
        .map(|i| {
            let level = cells[i].level;
            if level >= target_level {
                return false;
            }
            let p = i / 4;
            let (kx, ky) = ((i % 4) & 1, (i % 4) >> 1);
            let nodes = dofs.patch_points(p);
            let gn = dofs.patch_nodes(p);
            let diam = mesh.cell_diameter(i);
            let h_target = diam / f64::from(1u32 << (target_level - level));
            let reach = band * h_target + 0.5 * diam;
            let mut min_dist = f64::INFINITY;
            let (mut inside, mut outside) = (false, false);
            for b in 0..3 {
                for a in 0..3 {
                    let r = [
                        (kx as f64 + a as f64 / 2.0) / 2.0,
                        (ky as f64 + b as f64 / 2.0) / 2.0,
                    ];
                    let (phi, _) = fe.shape(r);
                    let mut pt = [0.0; 2];
                    let mut u = [0.0; 2];
                    for k in 0..N_NODES {
                        pt[0] += phi[k] * nodes[k][0];
                        pt[1] += phi[k] * nodes[k][1];
                        u[0] += phi[k] * x[gn[k] * nf + UX];
                        u[1] += phi[k] * x[gn[k] * nf + UY];
                    }
                    let d = solid.signed_distance([pt[0] - u[0], pt[1] - u[1]]);
                    if d < 0.0 && level < interior_level {
                        return true;
                    }
                    inside |= d < 0.0;
                    outside |= d >= 0.0;
                    min_dist = min_dist.min(d.abs());
                }
            }
            // A cell with samples on both sides is cut.
            min_dist < reach || (inside && outside)
        })
        .collect()
}

/// Builds, from `base`, the mesh refined to `target_level` around the interface of the
/// deformation `x_old` on (`old_mesh`, `old_dofs`) (see [`interface_flags`]); the deformation is
/// transferred to every intermediate mesh to decide its flags.
///
/// # Errors
/// If refinement fails (maximum level).
pub fn adapt_to_interface(
    base: &QuadMesh,
    old_mesh: &QuadMesh,
    old_dofs: &DofHandler,
    x_old: &[f64],
    solid: &dyn ReferenceSolid,
    target_level: u8,
    band: f64,
) -> Result<QuadMesh> {
    adapt_to_interface_band(
        base,
        old_mesh,
        old_dofs,
        x_old,
        solid,
        target_level,
        band,
        target_level,
    )
}

/// [`adapt_to_interface`] with the solid's interior refined only to `interior_level`
/// ([`interface_band_flags`]).
///
/// # Errors
/// If refinement fails (maximum level).
#[allow(clippy::too_many_arguments)]
pub fn adapt_to_interface_band(
    base: &QuadMesh,
    old_mesh: &QuadMesh,
    old_dofs: &DofHandler,
    x_old: &[f64],
    solid: &dyn ReferenceSolid,
    target_level: u8,
    band: f64,
    interior_level: u8,
) -> Result<QuadMesh> {
    let mut mesh = base.clone();
    loop {
        let dofs = DofHandler::new(&mesh, old_dofs.fe(), old_dofs.n_fields());
        let mut x = transfer::interpolate(old_mesh, old_dofs, x_old, &mesh, &dofs);
        let mut hanging = AffineConstraints::hanging_nodes(&dofs);
        hanging.close();
        hanging.distribute(&mut x);
        let flags =
            interface_band_flags(&mesh, &dofs, &x, solid, target_level, band, interior_level);
        if !flags.iter().any(|&f| f) {
            return Ok(mesh);
        }
        mesh = mesh.refine(&flags)?.0;
    }
}

/// The material branch of the bar for the deformation of the nodal vector `x` on `dofs`
/// ([`MaterialBranch`]): the motion `φ` on a grid of spacing about `h_min / 2` over the bar's
/// rectangle right of the cylinder, `[0.25, 0.6] × [0.19, 0.21]`, continued from its clamped
/// end `X̂_1 = 0.25` (1e-3 from the cylinder, where `u = 0`), `admits` with tolerance
/// `h_min`. Used for the pictures' outline and tip ([`write_pictures_with`]) and the
/// diagnostics of `examples/csm1_arm.rs`.
///
/// Why `h_min`: on the material branch `|x − φ(x − u(x))|` is the bilinear interpolation error
/// of `φ` on the grid (measured below 3e-7 on levels 4 and 5 at g = 8), while the second and
/// third preimages of the fold beyond the bar's end at g = 8, level 5, lie 0.012 … 0.037 from
/// their material preimage (`docs/results/csm1.md`).
pub fn material_branch(mesh: &QuadMesh, dofs: &DofHandler, x: &[f64]) -> MaterialBranch {
    let loc = crate::fe::locate::PointLocator::new(mesh, dofs);
    let eval = |pt: [f64; 2]| {
        let at = loc.locate(pt)?;
        let (ux, gx) = norms::evaluate(dofs, x, UX, &at);
        let (uy, gy) = norms::evaluate(dofs, x, UY, &at);
        Some(([ux, uy], [gx, gy]))
    };
    let h = mesh.h_min();
    let (lo, hi) = ([0.25, 0.19], [TIP[0], 0.21]);
    let n = [
        ((hi[0] - lo[0]) / (0.5 * h)).ceil() as usize,
        ((hi[1] - lo[1]) / (0.5 * h)).ceil() as usize,
    ];
    MaterialBranch::by_continuation(lo, hi, n, h, &eval)
}

/// Finds `x_A` with `x_A - u(x_A) = a` by Newton's method (`F = I - ∇u`) and returns
/// `(x_A, u(x_A))`.
///
/// # Errors
/// If an iterate leaves the mesh or the iteration does not converge in 50 steps.
pub fn tip_deformation(dofs: &DofHandler, x: &[f64], a: [f64; 2]) -> Result<([f64; 2], [f64; 2])> {
    tip_deformation_from(dofs, x, a, a)
}

/// [`tip_deformation`] with Newton's method started at `start` (e.g. the tip position of the
/// previous time step). Why: in the fluid, `x ↦ x - u(x)` is the harmonic extension and need
/// not be injective, so `x - u(x) = a` can have spurious solutions there; started at the
/// reference point `a` far from the bent bar's tip, Newton found one on level 4 at g = 2
/// (`u(A) = (+36, +1)e-3`) while the bar itself had hardly moved.
///
/// # Errors
/// As [`tip_deformation`].
pub fn tip_deformation_from(
    dofs: &DofHandler,
    x: &[f64],
    a: [f64; 2],
    start: [f64; 2],
) -> Result<([f64; 2], [f64; 2])> {
    initial_point_preimage(a, start, |pt| {
        let loc = norms::locate_point(dofs, pt)?;
        let (ux, gx) = norms::evaluate(dofs, x, UX, &loc);
        let (uy, gy) = norms::evaluate(dofs, x, UY, &loc);
        Some(([ux, uy], [gx, gy]))
    })
}

/// Newton's method for `x − u(x) = a` (`F = I − ∇u`) from `start`, with `eval(x)` giving
/// `u(x)` and `∇u(x)` (rows: components), `None` outside the mesh. Returns `(x, u(x))`
/// ([`crate::ips::branch::preimage`]).
///
/// # Errors
/// If an iterate leaves the mesh, `I − ∇u` is singular, or no convergence in 50 steps.
pub fn initial_point_preimage(
    a: [f64; 2],
    start: [f64; 2],
    eval: impl Fn([f64; 2]) -> Option<([f64; 2], [[f64; 2]; 2])>,
) -> Result<([f64; 2], [f64; 2])> {
    crate::ips::branch::preimage(a, start, &eval)
}

/// One Newton solve of the continuation or adaptation.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SolveRecord {
    /// Gravity of this solve.
    pub gravity: f64,
    /// Unknowns.
    pub n_dofs: usize,
    /// Active cells.
    pub n_cells: usize,
    /// Smallest cell diameter.
    pub h_min: f64,
    /// Newton iterations of each frozen-domain solve of the geometric fixed point.
    pub newton_iterations: Vec<usize>,
    /// `max |u_{k+1} - u_k|` of each fixed-point iteration.
    pub fixed_point_changes: Vec<f64>,
    /// Residual norm of the full system at the end.
    pub final_residual: f64,
    /// Whether the solve converged.
    pub converged: bool,
    /// Tip deformation after the solve (NaN if not converged).
    pub u_tip: [f64; 2],
    /// Seconds.
    pub seconds: f64,
}

/// Results of a csm-1 run.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct CsmResult {
    /// Gravity.
    pub gravity: f64,
    /// Target level of the cells around the solid.
    pub target_level: u8,
    /// Depth of the cut-patch quadrature.
    pub cut_depth: u32,
    /// Smallest cell diameter.
    pub h_min: f64,
    /// Unknowns of the final mesh.
    pub n_dofs: usize,
    /// Active cells of the final mesh.
    pub n_cells: usize,
    /// `u_x(A)`.
    pub ux_a: f64,
    /// `u_y(A)`.
    pub uy_a: f64,
    /// Current tip position `x_A`.
    pub x_a: [f64; 2],
    /// Lowest `y` of the solid's nodes (distance of the bar from the bottom wall).
    pub lowest_solid_y: f64,
    /// Largest nodal |v| (the stationary state has v = 0; this measures the perturbation by
    /// the extension terms on cut patches).
    pub max_velocity: f64,
    /// Largest nodal |v| over the solid's nodes (`x - u(x) ∈ Ŝ`).
    pub max_solid_velocity: f64,
    /// Largest nodal |p| over the fluid's nodes (the fluid at rest has p = 0: do-nothing
    /// outflow and no load on the fluid).
    pub max_fluid_pressure: f64,
    /// Whether the final mesh equals the mesh rebuilt around the final interface.
    pub mesh_converged: bool,
    /// Every Newton solve in order (continuation path).
    pub solves: Vec<SolveRecord>,
    /// Every time step (pseudo-time path).
    pub steps: Vec<crate::solver::time::StepRecord>,
    /// Whether the pseudo-time path met its stationary test.
    pub stationary: bool,
    /// `max - min` of `(u_x(A), u_y(A))` over the last 6 time steps: the amplitude of the
    /// limit cycle left by quadrature points flipping phase (0 if fewer steps).
    pub tip_oscillation: [f64; 2],
    /// Total seconds.
    pub t_total: f64,
}

/// The state after a run.
pub struct CsmSolution {
    /// The final mesh.
    pub mesh: QuadMesh,
    /// Its dofs.
    pub dofs: DofHandler,
    /// Nodal solution `(v, p, u)`.
    pub x: Vec<f64>,
}

/// What the geometric fixed-point iteration did on one mesh at one gravity.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct FixedPointReport {
    /// Newton iterations of every frozen-domain solve.
    pub newton_iterations: Vec<usize>,
    /// `max |u_{k+1} - u_k|` after every frozen-domain solve.
    pub changes: Vec<f64>,
    /// Residual norm of the full (unfrozen) system at the end.
    pub final_residual: f64,
}

/// Solves the stationary system on one mesh at gravity `g`, starting from `x` (replaced by the
/// solution), by a fixed-point iteration on the geometry:
///
/// 1. freeze the affiliation `χ_s` at the current deformation `u_k`,
/// 2. solve the frozen-domain problem with [`newton_natural`] (its residual is smooth in the
///    unknowns, so Newton converges quadratically),
/// 3. stop when `max|u_{k+1} - u_k| ≤ fp_tol · max(‖u‖_∞, 1e-3)`, else repeat.
///
/// Why not Newton on the full system (the affiliation taken from each iterate, frozen only in
/// the Jacobian): a step that moves the interface leaves a large *high-frequency* residual at
/// the interface nodes, `∫_{δS} σ_s:∇φ_i ≈ σ_s·δ` per node (`∇φ_i ~ 1/h`), which the soft fluid
/// rows (`ρ_f ν_f = 1` against `μ_s = 5e5`) answer with large spurious velocities and
/// pressures. Measured on level 4 from rest: at `g = 0.25` full Newton steps sent `|v|` to
/// 0.6 m/s and `‖R‖` from 0.12 to 3.9e3 before recovering, at `g = 0.5` they diverged, and
/// at `g = 0.125` they ended in a flip-flop of a few quadrature points with `‖R‖` stuck at
/// 3e-3; `newton::solve`'s residual line search accepted only steps of 1e-2. On a frozen
/// domain the exact discrete solution has `v = 0`, and the geometric iteration contracts at
/// a rate of about `σ_s/μ_s` (the neglected shape derivative of Theorem 6.11 against the
/// solid stiffness).
///
/// # Errors
/// A failing frozen-domain Newton solve; no convergence within `max_fp` iterations.
pub fn solve_fixed_point(
    dofs: &DofHandler,
    fsi: &FsiParams,
    g: f64,
    x: &mut Vec<f64>,
    settings: &NewtonSettings,
    fp_tol: f64,
    max_fp: usize,
) -> Result<FixedPointReport> {
    let cons = constraints(dofs);
    cons.distribute(x);
    let assembler = Assembler::new(dofs);
    let mut fp = fsi.clone();
    fp.gravity = g;
    let solid: Arc<dyn ReferenceSolid> = Arc::new(turek_hron_bar());
    let mut report = FixedPointReport::default();
    let nf = dofs.n_fields();
    let u_max = |x: &[f64]| {
        (0..dofs.n_nodes())
            .map(|n| x[n * nf + UX].abs().max(x[n * nf + UY].abs()))
            .fold(0.0f64, f64::max)
    };
    let mut solver = DirectSolver::new();
    let mut settings = settings.clone();
    let mut first_residual = None;
    for _ in 0..max_fp {
        let mut kernel = FullyEulerian::new(dofs.fe(), fp.clone(), solid.clone());
        kernel.freeze(dofs, x);
        let system = AssembledSystem::new(&assembler, &kernel, &cons);
        let old = x.clone();
        let rep = newton_natural(&system, x, &mut solver, &settings)?;
        // Later frozen solves start close to their solution: judge them against the first
        // residual (the load), not against their own small initial residual.
        let r0 = *first_residual.get_or_insert(rep.history()[0]);
        settings.abs_tol = settings.abs_tol.max(settings.rel_tol * r0);
        report.newton_iterations.push(rep.iterations());
        let change = (0..dofs.n_nodes())
            .map(|n| {
                (x[n * nf + UX] - old[n * nf + UX])
                    .abs()
                    .max((x[n * nf + UY] - old[n * nf + UY]).abs())
            })
            .fold(0.0f64, f64::max);
        report.changes.push(change);
        if settings.verbose {
            eprintln!(
                "  fixed point {}: {} Newton steps, max|du| = {change:.3e}",
                report.changes.len(),
                rep.iterations()
            );
        }
        // A few quadrature points may flip between the phases from one frozen domain to the
        // next (a limit cycle of the discontinuous χ_s): accept when the change has not
        // decreased for four iterations and is below 1e-3 of the deformation.
        let n_ch = report.changes.len();
        let stagnated = n_ch > 4
            && change
                >= 0.999
                    * report.changes[n_ch - 5..n_ch - 1]
                        .iter()
                        .fold(f64::INFINITY, |m, &c| m.min(c));
        let scale = u_max(x).max(1e-3);
        if change <= fp_tol * scale || (stagnated && change <= 1e-3 * scale) {
            let kernel = FullyEulerian::new(dofs.fe(), fp.clone(), solid.clone());
            let system = AssembledSystem::new(&assembler, &kernel, &cons);
            let mut r = vec![0.0; x.len()];
            newton::NonlinearSystem::residual(&system, x, &mut r)?;
            report.final_residual = r.iter().map(|v| v * v).sum::<f64>().sqrt();
            return Ok(report);
        }
    }
    Err(Error::NewtonFailed {
        iterations: report.newton_iterations.iter().sum(),
        reason: format!(
            "geometric fixed point not converged in {max_fp} iterations (changes {:?})",
            report.changes
        ),
        history: report.changes.clone(),
    })
}

/// Damped Newton's method with Deuflhard's *natural monotonicity test* (affine covariant):
/// a step `x + λ Δx` is accepted when the simplified correction `Δx̄ = -A(x)^{-1} R(x + λΔx)`
/// (same factors) satisfies `‖Δx̄‖ ≤ (1 - λ/4) ‖Δx‖`; otherwise `λ` is halved.
///
/// Why not [`newton::solve`] (backtracking on `‖R‖`): the bending bar's geometric
/// nonlinearity (the quadratic part `½∇uᵀ∇u` of the strain times `μ_s`) leaves, after a full
/// and excellent Newton step, a nodal residual at the bar's surface nodes that is two orders
/// larger than the gravity load per node. Measured on level 3 at `g = 0.0625` from rest (domain
/// frozen): full steps give `‖R‖ = 5.2e-2 → 6.1 → 5.5e-2 → 8.1e-7 → 7.7e-12`, while the
/// residual line search accepts only steps of 1e-2 and stalls. The correction `A^{-1}R` of that
/// residual is small, which is what the natural monotonicity test measures.
///
/// Norm: per-field scaled Euclidean norm over `u_x, u_y`, `s_f = max(‖x_f‖_∞, ‖Δx_f‖_∞,
/// 1e-12)` fixed per iteration. Convergence: `‖R‖ ≤ max(abs_tol, rel_tol ‖R_0‖)`. The
/// implementation is [`newton::solve_natural`] with [`DEFORMATION_MASK`].
///
/// # Errors
/// [`Error::NewtonFailed`] when the iteration limit is hit, `λ` falls below
/// `2^{-max_backtracks}`, or the residual is not finite; linear solver errors.
pub fn newton_natural(
    system: &dyn newton::NonlinearSystem,
    x: &mut [f64],
    solver: &mut dyn crate::solver::direct::LinearSolver,
    settings: &NewtonSettings,
) -> Result<newton::NewtonReport> {
    // Only the deformation enters the monotonicity test: it carries the geometry, while v and
    // p are slaved to it (and v vanishes at the solution).
    newton::solve_natural(system, x, solver, settings, &DEFORMATION_MASK)
}

/// The fields of the natural monotonicity test: `u_x, u_y` only.
pub const DEFORMATION_MASK: [bool; N_FIELDS] = [false, false, false, true, true];

fn record(
    g: f64,
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    rep: &Result<FixedPointReport>,
    t: Instant,
) -> SolveRecord {
    let (newton_iterations, fixed_point_changes, final_residual, converged) = match rep {
        Ok(r) => (
            r.newton_iterations.clone(),
            r.changes.clone(),
            r.final_residual,
            true,
        ),
        Err(Error::NewtonFailed { history, .. }) => (Vec::new(), history.clone(), f64::NAN, false),
        Err(_) => (Vec::new(), Vec::new(), f64::NAN, false),
    };
    let u_tip = if converged {
        tip_deformation(dofs, x, TIP)
            .map(|r| r.1)
            .unwrap_or([f64::NAN; 2])
    } else {
        [f64::NAN; 2]
    };
    SolveRecord {
        gravity: g,
        n_dofs: dofs.n_dofs(),
        n_cells: mesh.n_active_cells(),
        h_min: mesh.h_min(),
        newton_iterations,
        fixed_point_changes,
        final_residual,
        converged,
        u_tip,
        seconds: t.elapsed().as_secs_f64(),
    }
}

/// Runs csm-1 (see the module docs for the algorithm).
///
/// # Errors
/// Invalid parameters; Newton failure at the smallest continuation step; the tip not found.
pub fn solve(params: &CsmParams) -> Result<(CsmResult, CsmSolution)> {
    params.validate()?;
    let t0 = Instant::now();
    let solid = turek_hron_bar();
    let base = QuadMesh::new(
        coarse_mesh_columns(params.downstream_columns)?,
        params.n_global,
    )?;
    let verbose = params.newton.verbose;
    // Step 1: the mesh around the reference bar.
    let base_dofs = DofHandler::new(&base, params.element, N_FIELDS);
    let zero = vec![0.0; base_dofs.n_dofs()];
    let (tl, band) = (params.target_level, params.band);
    let mut mesh = adapt_to_interface(&base, &base, &base_dofs, &zero, &solid, tl, band)?;
    let mut dofs = DofHandler::new(&mesh, params.element, N_FIELDS);
    let mut x = vec![0.0; dofs.n_dofs()];
    let mut solves = Vec::new();
    // Step 2 and 3: gravity continuation with the mesh following the interface.
    let g_end = params.gravity;
    let mut g_done = 0.0;
    let mut dg = g_end / params.gravity_steps as f64;
    let mut mesh_converged = false;
    while g_done < g_end * (1.0 - 1e-12) || g_end == 0.0 {
        let g = (g_done + dg).min(g_end);
        let last = (g - g_end).abs() <= 1e-12 * g_end.max(1.0);
        let mut trial = x.clone();
        // Predictor: the deformation scaled with the load, so that the first frozen domain is
        // already close to the new one (the geometric iteration then only corrects).
        if g_done > 0.0 {
            let nf = dofs.n_fields();
            for n in 0..dofs.n_nodes() {
                for f in [UX, UY] {
                    trial[n * nf + f] *= g / g_done;
                }
            }
        }
        let t = Instant::now();
        let rep = solve_fixed_point(
            &dofs,
            &params.fsi,
            g,
            &mut trial,
            &params.newton,
            params.fp_tol,
            params.max_fp,
        );
        solves.push(record(g, &mesh, &dofs, &trial, &rep, t));
        if verbose {
            eprintln!("csm: {:?}", solves.last().unwrap());
        }
        if let Err(e) = rep {
            dg *= 0.5;
            if dg < g_end / (64.0 * params.gravity_steps as f64) {
                return Err(e);
            }
            continue;
        }
        x = trial;
        g_done = g;
        dg *= 1.5;
        // Rebuild the mesh around the new interface and re-solve, once per step, until the
        // mesh agrees at the end.
        let n_cycles = if last { params.max_cycles } else { 1 };
        for _ in 0..n_cycles {
            let new_mesh = adapt_to_interface(&base, &mesh, &dofs, &x, &solid, tl, band)?;
            if new_mesh.cells() == mesh.cells() {
                mesh_converged = true;
                break;
            }
            let new_dofs = DofHandler::new(&new_mesh, params.element, N_FIELDS);
            let mut xn = transfer::interpolate(&mesh, &dofs, &x, &new_mesh, &new_dofs);
            let t = Instant::now();
            let rep = solve_fixed_point(
                &new_dofs,
                &params.fsi,
                g,
                &mut xn,
                &params.newton,
                params.fp_tol,
                params.max_fp,
            );
            solves.push(record(g, &new_mesh, &new_dofs, &xn, &rep, t));
            if verbose {
                eprintln!("csm: {:?}", solves.last().unwrap());
            }
            rep?;
            mesh = new_mesh;
            dofs = new_dofs;
            x = xn;
            mesh_converged = false;
        }
        if g_end == 0.0 {
            break;
        }
    }
    // Step 4: functionals.
    let mut result = functionals(params, &mesh, &dofs, &x, TIP)?;
    result.mesh_converged = mesh_converged;
    result.solves = solves;
    result.t_total = t0.elapsed().as_secs_f64();
    Ok((result, CsmSolution { mesh, dofs, x }))
}

/// The tip deformation and the checks of the final state (fields of [`CsmResult`] other than
/// the histories and the timing).
fn functionals(
    params: &CsmParams,
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    tip_start: [f64; 2],
) -> Result<CsmResult> {
    let solid = turek_hron_bar();
    let (x_a, u_a) = tip_deformation_from(dofs, x, TIP, tip_start)?;
    let is_solid = solid_nodes(mesh, dofs, x, &solid, params.fsi.solid_det_min);
    let nf = dofs.n_fields();
    let mut max_velocity = 0.0f64;
    let mut lowest_solid_y = f64::INFINITY;
    let mut max_solid_velocity = 0.0f64;
    let mut max_fluid_pressure = 0.0f64;
    for n in 0..dofs.n_nodes() {
        let v = [x[n * nf + VX], x[n * nf + VY]];
        max_velocity = max_velocity.max(v[0].hypot(v[1]));
        let pt = dofs.node_point(n);
        if is_solid[n] {
            lowest_solid_y = lowest_solid_y.min(pt[1]);
            max_solid_velocity = max_solid_velocity.max(v[0].hypot(v[1]));
        } else {
            max_fluid_pressure =
                max_fluid_pressure.max(x[n * nf + crate::physics::fully_eulerian::P].abs());
        }
    }
    Ok(CsmResult {
        max_solid_velocity,
        max_fluid_pressure,
        gravity: params.gravity,
        target_level: params.target_level,
        cut_depth: params.fsi.cut_depth,
        h_min: mesh.h_min(),
        n_dofs: dofs.n_dofs(),
        n_cells: mesh.n_active_cells(),
        ux_a: u_a[0],
        uy_a: u_a[1],
        x_a,
        lowest_solid_y,
        max_velocity,
        ..Default::default()
    })
}

/// The pseudo-time problem of csm-1 for [`crate::solver::time::run`].
struct CsmTime<'p> {
    params: &'p CsmParams,
    base: QuadMesh,
    mesh: QuadMesh,
    dofs: DofHandler,
    cons: AffineConstraints,
    solid: Arc<dyn ReferenceSolid>,
    newton_tol: f64,
    /// Smallest cell diameter of the current mesh.
    h_min: f64,
    /// Tip position of the last monitor evaluation (start of the next tip search).
    tip: std::cell::Cell<[f64; 2]>,
    /// Whether the last remeshing check left the mesh unchanged.
    mesh_converged: bool,
    /// Rebuild the mesh around the interface ([`PseudoTime::remesh_every`]); `false`: keep
    /// the mesh (the adaptive DWR loop's meshes).
    remesh: bool,
}

impl CsmTime<'_> {
    /// The largest nodal `max(|Δu_x|, |Δu_y|)` between `a` and `b` over the nodes that are
    /// solid in both by the kernel's test ([`solid_nodes`]; [`solid_motion`] without the `J`
    /// guard).
    fn motion(&self, a: &[f64], b: &[f64]) -> f64 {
        let (sa, sb) = (self.solid_nodes(a), self.solid_nodes(b));
        let nf = self.dofs.n_fields();
        (0..self.dofs.n_nodes())
            .filter(|&n| sa[n] && sb[n])
            .map(|n| {
                (a[n * nf + UX] - b[n * nf + UX])
                    .abs()
                    .max((a[n * nf + UY] - b[n * nf + UY]).abs())
            })
            .fold(0.0f64, f64::max)
    }

    /// [`solid_nodes`] of the nodal vector `x` with this run's guard.
    fn solid_nodes(&self, x: &[f64]) -> Vec<bool> {
        solid_nodes(
            &self.mesh,
            &self.dofs,
            x,
            self.solid.as_ref(),
            self.params.fsi.solid_det_min,
        )
    }

    fn gravity(&self, t: f64) -> f64 {
        let p = &self.params.pseudo_time;
        if p.ramp_time > 0.0 {
            self.params.gravity * (t / p.ramp_time).min(1.0)
        } else {
            self.params.gravity
        }
    }
}

impl crate::solver::time::TimeProblem for CsmTime<'_> {
    fn solve_step(
        &mut self,
        t: f64,
        k: f64,
        x_old: &[f64],
        x: &mut Vec<f64>,
    ) -> Result<crate::solver::time::StepSolve> {
        let mut fsi = self.params.fsi.clone();
        fsi.gravity = self.gravity(t + k);
        let assembler = Assembler::new(&self.dofs);
        let mut kernel = FullyEulerian::new(self.dofs.fe(), fsi, self.solid.clone());
        kernel.time = Some(crate::physics::fully_eulerian::TimeTerms {
            k,
            old: Arc::new(FullyEulerian::local_coefficients(&self.dofs, x_old)),
            frame_velocity: None,
            old_derivative: None,
        });
        let mut settings = self.params.newton.clone();
        settings.abs_tol = settings.abs_tol.max(self.newton_tol);
        // A step needing more iterations is rejected anyway
        // (`TimeSettings::max_accepted_iterations`): stop its Newton solve there.
        settings.max_iterations = settings
            .max_iterations
            .min(self.params.pseudo_time.settings.max_accepted_iterations);
        let mut direct = DirectSolver::new();
        let mut lagged = self
            .params
            .lagged_lu
            .clone()
            .map(|l| LaggedSolver::new(DirectSolver::new(), l));
        let solver: &mut dyn LinearSolver = match lagged.as_mut() {
            Some(l) => l,
            None => &mut direct,
        };
        let mut its = 0;
        let mut res = f64::NAN;
        let nf = self.dofs.n_fields();
        let mut frozen_at = x_old.to_vec();
        for it in 0..self.params.pseudo_time.geometry_iterations.max(1) {
            kernel.freeze(&self.dofs, &frozen_at);
            let system = AssembledSystem::new(&assembler, &kernel, &self.cons);
            let start = x.clone();
            if it > 0 {
                // Re-frozen: the phases changed at some quadrature points.
                solver.expect_new_matrix();
            }
            let rep = match newton_natural(&system, x, solver, &settings) {
                Ok(rep) => rep,
                Err(Error::NewtonFailed {
                    iterations,
                    reason,
                    history,
                }) => {
                    let worst = largest_residuals(&system, &self.dofs, self.solid.as_ref(), &start);
                    return Err(Error::NewtonFailed {
                        iterations,
                        reason: format!(
                            "{reason}; largest entries of the initial residual: {worst}"
                        ),
                        history,
                    });
                }
                Err(e) => return Err(e),
            };
            its += rep.iterations();
            res = rep.final_residual;
            let change = max_deformation_change(&self.dofs, &frozen_at, x);
            if self.params.newton.verbose {
                let (ta, tf, ts) = rep.times();
                eprintln!(
                    "  step t={:.4} k={k:.4} geometry {it}: {} Newton, max|u - u_frozen| = {change:.3e}, \
                     assembly {ta:.2} s, LU {tf:.2} s, solves {ts:.2} s",
                    t + k,
                    rep.iterations(),
                );
            }
            let scale = (0..self.dofs.n_nodes())
                .map(|n| x[n * nf + UX].abs().max(x[n * nf + UY].abs()))
                .fold(1e-3f64, f64::max);
            if change <= self.params.fp_tol * scale {
                break;
            }
            frozen_at.copy_from_slice(x);
        }
        let moved = self.motion(x_old, x);
        let limit = 2.0 * self.params.pseudo_time.max_move_cells * self.h_min;
        if moved > limit {
            return Err(Error::NewtonFailed {
                iterations: its,
                reason: format!("the step moves u by {moved:.3e} > {limit:.3e}"),
                history: vec![res],
            });
        }
        Ok(crate::solver::time::StepSolve {
            newton_iterations: its,
            final_residual: res,
        })
    }

    fn max_next_step(&self, k: f64, x_old: &[f64], x: &[f64]) -> f64 {
        let moved = self.motion(x_old, x);
        let target = self.params.pseudo_time.max_move_cells * self.h_min;
        if moved > 0.0 {
            k * target / moved
        } else {
            f64::INFINITY
        }
    }

    fn change(&self, x_old: &[f64], x: &[f64]) -> f64 {
        self.motion(x_old, x)
    }

    fn monitor(&self, x: &[f64]) -> Vec<f64> {
        match tip_deformation_from(&self.dofs, x, TIP, self.tip.get()) {
            Ok((xa, u)) => {
                self.tip.set(xa);
                u.to_vec()
            }
            Err(_) => vec![f64::NAN; 2],
        }
    }

    fn after_step(&mut self, n: usize, _t: f64, x: &mut Vec<f64>) -> Result<bool> {
        if !self.remesh {
            self.mesh_converged = true;
            return Ok(false);
        }
        if !n.is_multiple_of(self.params.pseudo_time.remesh_every.max(1)) {
            return Ok(false);
        }
        let p = self.params;
        let new_mesh = adapt_to_interface(
            &self.base,
            &self.mesh,
            &self.dofs,
            x,
            self.solid.as_ref(),
            p.target_level,
            p.band,
        )?;
        if new_mesh.cells() == self.mesh.cells() {
            self.mesh_converged = true;
            return Ok(false);
        }
        let new_dofs = DofHandler::new(&new_mesh, self.params.element, N_FIELDS);
        let mut xn = transfer::interpolate(&self.mesh, &self.dofs, x, &new_mesh, &new_dofs);
        let cons = constraints_with(&new_dofs, self.params.bottom_free_slip);
        cons.distribute(&mut xn);
        self.h_min = new_mesh.h_min();
        self.mesh = new_mesh;
        self.dofs = new_dofs;
        self.cons = cons;
        *x = xn;
        self.mesh_converged = false;
        Ok(true)
    }

    fn data_changing(&self, t: f64) -> bool {
        t < self.params.pseudo_time.ramp_time * (1.0 - 1e-12)
    }

    fn n_dofs(&self) -> usize {
        self.dofs.n_dofs()
    }
}

/// The five largest entries of the residual of `system` at `x`, each with its field, node
/// position and phase (`s` solid, `f` fluid by the node's own `x - u(x)`): where a failing
/// Newton solve starts badly (e.g. the step after a remeshing).
fn largest_residuals(
    system: &AssembledSystem<'_, FullyEulerian>,
    dofs: &DofHandler,
    solid: &dyn ReferenceSolid,
    x: &[f64],
) -> String {
    let mut r = vec![0.0; x.len()];
    if newton::NonlinearSystem::residual(system, x, &mut r).is_err() {
        return "(residual not computable)".into();
    }
    let nf = dofs.n_fields();
    let mut idx: Vec<usize> = (0..r.len()).collect();
    idx.sort_by(|&a, &b| r[b].abs().total_cmp(&r[a].abs()));
    idx.iter()
        .take(5)
        .map(|&i| {
            let n = i / nf;
            let pt = dofs.node_point(n);
            let u = [x[n * nf + UX], x[n * nf + UY]];
            let phase = if solid.contains([pt[0] - u[0], pt[1] - u[1]]) {
                's'
            } else {
                'f'
            };
            format!(
                "{:.3e} ({} at ({:.5}, {:.5}), {phase})",
                r[i],
                FIELD_NAMES.get(i % nf).copied().unwrap_or("?"),
                pt[0],
                pt[1]
            )
        })
        .collect::<Vec<_>>()
        .join(", ")
}

/// `max max(|Δu_x|, |Δu_y|)` over the nodes that are solid in both nodal vectors on `dofs`
/// (`x - u(x) ∈ Ŝ`): the motion of the solid. Nodes of the extension next to the interface
/// are left out: on patches with a small solid part their `u` is fixed by the stress of that
/// small part against the weak harmonic extension (`α_u`), and jumps by up to half a cell when
/// a quadrature point changes phase (measured on level 4 at g = 2: 2.2e-3 in a step of
/// 4.5e-3 s while the tip moved by 7e-5), which says nothing about the motion of the bar.
pub(crate) fn solid_motion(
    dofs: &DofHandler,
    solid: &dyn ReferenceSolid,
    a: &[f64],
    b: &[f64],
) -> f64 {
    let nf = dofs.n_fields();
    (0..dofs.n_nodes())
        .filter(|&n| {
            let x = dofs.node_point(n);
            [a, b]
                .iter()
                .all(|v| solid.contains([x[0] - v[n * nf + UX], x[1] - v[n * nf + UY]]))
        })
        .map(|n| {
            (a[n * nf + UX] - b[n * nf + UX])
                .abs()
                .max((a[n * nf + UY] - b[n * nf + UY]).abs())
        })
        .fold(0.0f64, f64::max)
}

/// Per node of `dofs`: whether the kernel's solid test passes at the node for the deformation
/// of `x`: `x − u(x) ∈ Ŝ`, `J = det(I − ∇u)` in `[det_min, 1/det_min]` (∇u from the patch
/// the point locator finds for the node).
///
/// Why not `x − u(x) ∈ Ŝ` alone (`solid_motion`): nodes the kernel treats as fluid then
/// count as solid; at g = 8 on level 5 a strip of nodes beyond the bar's end with
/// `J ∈ [−0.70, 0.34]` (fluid in the kernel) moves with the extension
/// (`docs/results/csm1.md`).
pub fn solid_nodes(
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    solid: &dyn ReferenceSolid,
    det_min: f64,
) -> Vec<bool> {
    use crate::ips::affiliation::{passes_det_guard, point_ips_state};
    let loc = crate::fe::locate::PointLocator::new(mesh, dofs);
    let nf = dofs.n_fields();
    (0..dofs.n_nodes())
        .map(|n| {
            let pt = dofs.node_point(n);
            let r = [pt[0] - x[n * nf + UX], pt[1] - x[n * nf + UY]];
            if !solid.contains(r) {
                return false;
            }
            let Some(at) = loc.locate(pt) else {
                return false;
            };
            let gn = dofs.patch_nodes(at.patch);
            let mut u = [0.0; 18];
            for k in 0..N_NODES {
                u[k] = x[gn[k] * nf + UX];
                u[9 + k] = x[gn[k] * nf + UY];
            }
            let (_, _, j) =
                point_ips_state(dofs.fe(), &dofs.patch_points(at.patch), &u, at.reference);
            passes_det_guard(j, det_min)
        })
        .collect()
}

/// `max_nodes max(|Δu_x|, |Δu_y|)` between two nodal vectors on `dofs`.
fn max_deformation_change(dofs: &DofHandler, a: &[f64], b: &[f64]) -> f64 {
    let nf = dofs.n_fields();
    (0..dofs.n_nodes())
        .map(|n| {
            (a[n * nf + UX] - b[n * nf + UX])
                .abs()
                .max((a[n * nf + UY] - b[n * nf + UY]).abs())
        })
        .fold(0.0f64, f64::max)
}

/// Runs csm-1 to the stationary limit by implicit pseudo-time stepping (backward Euler):
///
/// 1. the mesh around the reference bar as in [`solve`];
/// 2. time steps of the Fully Eulerian system with the time terms
///    ([`crate::physics::fully_eulerian::TimeTerms`], old values: the old nodal solution),
///    gravity ramped `g(t) = g·min(1, t/T_ramp)`, each step solved by [`newton_natural`] with
///    the domain affiliation frozen at `U^{n-1}` (explicit interface; more
///    [`PseudoTime::geometry_iterations`] make it implicit), the step size adapted by
///    [`crate::solver::time::run`];
/// 3. every [`PseudoTime::remesh_every`] steps the mesh is rebuilt around the current
///    interface ([`adapt_to_interface`]) and the state transferred;
/// 4. stop at the stationary limit (rate `max|Δu|/k`, tip value settled, mesh unchanged),
///    then `u(A)`.
///
/// Why it works where the continuation stalled: the inertia terms `ρ/k` keep every step's
/// Newton iteration near its start (the interface moves by `k v` per step, and the bar's
/// motion is damped by backward Euler), and the domain is frozen at a state the step starts
/// from, so the stiff solid rows never see a domain several cells away from the iterate.
/// At the stationary limit the time terms vanish and the frozen domain equals the domain of
/// the solution, so the limit solves the stationary Problem 6.7.
///
/// `on_step` sees every step as it is computed (for logs that survive an interrupted run).
///
/// # Errors
/// Invalid parameters; a step failing at `k_min`; the tip not found.
pub fn solve_pseudo_time(
    params: &CsmParams,
    on_step: &mut dyn FnMut(&crate::solver::time::StepRecord),
) -> Result<(CsmResult, CsmSolution)> {
    params.validate()?;
    let base = QuadMesh::new(
        coarse_mesh_columns(params.downstream_columns)?,
        params.n_global,
    )?;
    let base_dofs = DofHandler::new(&base, params.element, N_FIELDS);
    let rest = CsmSolution {
        x: vec![0.0; base_dofs.n_dofs()],
        mesh: base,
        dofs: base_dofs,
    };
    let start = on_target_level(params, &rest)?;
    pseudo_time_from(params, start, TIP, true, on_step)
}

/// The state `prev` transferred to the mesh built from the coarse mesh around its interface
/// at `params.target_level` ([`adapt_to_interface`]).
fn on_target_level(params: &CsmParams, prev: &CsmSolution) -> Result<CsmSolution> {
    let base = QuadMesh::new(
        coarse_mesh_columns(params.downstream_columns)?,
        params.n_global,
    )?;
    let mesh = adapt_to_interface(
        &base,
        &prev.mesh,
        &prev.dofs,
        &prev.x,
        &turek_hron_bar(),
        params.target_level,
        params.band,
    )?;
    let dofs = DofHandler::new(&mesh, params.element, N_FIELDS);
    let x = transfer::interpolate(&prev.mesh, &prev.dofs, &prev.x, &mesh, &dofs);
    Ok(CsmSolution { mesh, dofs, x })
}

/// Nested iteration over the levels: the state `prev` (a loaded solution, e.g. the
/// stationary limit on a coarser target level) is transferred to the mesh rebuilt around its
/// interface at `params.target_level` ([`adapt_to_interface`]), and the pseudo-time path of
/// [`solve_pseudo_time`] continues from it with the full load (no ramp), the tip search
/// started at `tip_start` (the previous `x_A`). The finer level then starts next to its
/// limit instead of from the resting bar: on level 5 the ramped path from rest takes 150–300
/// steps (`docs/results/csm1.md`).
///
/// # Errors
/// As [`solve_pseudo_time`]; `prev` on a different element than `params.element`.
pub fn continue_on_level(
    params: &CsmParams,
    prev: &CsmSolution,
    tip_start: [f64; 2],
    on_step: &mut dyn FnMut(&crate::solver::time::StepRecord),
) -> Result<(CsmResult, CsmSolution)> {
    params.validate()?;
    if prev.dofs.fe() != params.element {
        return Err(Error::InvalidParameter {
            name: "element".into(),
            reason: format!(
                "the previous state uses {:?}, the parameters {:?}",
                prev.dofs.fe(),
                params.element
            ),
        });
    }
    let start = on_target_level(params, prev)?;
    let mut loaded = params.clone();
    loaded.pseudo_time.ramp_time = 0.0;
    pseudo_time_from(&loaded, start, tip_start, true, on_step)
}

/// The pseudo-time path of [`solve_pseudo_time`] from the state `start` (on its mesh), the
/// tip search started at `tip_start`; with `remesh = false` the mesh is kept (the meshes of
/// the adaptive DWR loop, [`crate::problems::csm_dwr`]) and [`CsmResult::mesh_converged`] is
/// `true`. The gravity ramp of `params` applies from `t = 0` (set
/// [`PseudoTime::ramp_time`] to 0 when `start` is already loaded).
///
/// # Errors
/// As [`solve_pseudo_time`].
pub fn pseudo_time_from(
    params: &CsmParams,
    start: CsmSolution,
    tip_start: [f64; 2],
    remesh: bool,
    on_step: &mut dyn FnMut(&crate::solver::time::StepRecord),
) -> Result<(CsmResult, CsmSolution)> {
    params.validate()?;
    let t0 = Instant::now();
    let solid: Arc<dyn ReferenceSolid> = Arc::new(turek_hron_bar());
    let base = QuadMesh::new(
        coarse_mesh_columns(params.downstream_columns)?,
        params.n_global,
    )?;
    let CsmSolution { mesh, dofs, mut x } = start;
    let cons = constraints_with(&dofs, params.bottom_free_slip);
    cons.distribute(&mut x);
    // The load scale of the Newton tolerance: the residual of the resting bar at full gravity.
    let newton_tol = {
        let assembler = Assembler::new(&dofs);
        let mut fsi = params.fsi.clone();
        fsi.gravity = params.gravity;
        let kernel = FullyEulerian::new(dofs.fe(), fsi, solid.clone());
        let system = AssembledSystem::new(&assembler, &kernel, &cons);
        let rest = vec![0.0; dofs.n_dofs()];
        let mut r = vec![0.0; rest.len()];
        newton::NonlinearSystem::residual(&system, &rest, &mut r)?;
        params.pseudo_time.load_rel_tol * r.iter().map(|v| v * v).sum::<f64>().sqrt()
    };
    let h_min = mesh.h_min();
    let mut problem = CsmTime {
        params,
        base,
        mesh,
        dofs,
        cons,
        solid,
        newton_tol,
        h_min,
        tip: std::cell::Cell::new(tip_start),
        mesh_converged: false,
        remesh,
    };
    // The path settles only at its largest step (`TimeSettings::settle_min_k`).
    let mut settings = params.pseudo_time.settings.clone();
    settings.settle_min_k = settings.settle_min_k.max(settings.k_max);
    let report = crate::solver::time::run(&mut problem, &mut x, &settings, on_step)?;
    let tip = problem.tip.get();
    let mut result = functionals(params, &problem.mesh, &problem.dofs, &x, tip)?;
    result.mesh_converged = problem.mesh_converged;
    result.stationary = report.stationary;
    let n = report.steps.len();
    if n >= 6 {
        for c in 0..2 {
            let vals = report.steps[n - 6..].iter().map(|s| s.monitor[c]);
            let (lo, hi) = vals.fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                (lo.min(v), hi.max(v))
            });
            result.tip_oscillation[c] = hi - lo;
        }
    }
    result.steps = report.steps;
    result.t_total = t0.elapsed().as_secs_f64();
    Ok((
        result,
        CsmSolution {
            mesh: problem.mesh,
            dofs: problem.dofs,
            x,
        },
    ))
}

/// Writes the pictures and the VTU file of a csm-1 solution into `dir`: `{tag}_bar.png` (the
/// mesh around the bar, solid / fluid / cut cells coloured, the deformed bar boundary in red),
/// `{tag}_tip.png` (zoom on the current tip `x_A`) and `{tag}.vtu` (all fields and the
/// affiliation), with csm-1's default guard [`SOLID_DET_MIN`]; see [`write_pictures_with`].
///
/// # Errors
/// Output errors.
pub fn write_pictures(dir: &std::path::Path, tag: &str, sol: &CsmSolution) -> Result<()> {
    write_pictures_with(dir, tag, sol, SOLID_DET_MIN)
}

/// [`write_pictures`] with the kernel's solid test of the run: a sample point (5 × 5 per cell)
/// is solid if `x − u(x) ∈ Ŝ`, `J = det(I − ∇u)` lies in `[det_min, 1/det_min]`
/// ([`FsiParams::solid_det_min`]), as in the kernel. The red line is the
/// material boundary `φ(∂Ŝ)` of [`material_branch`] (the pictures' fixed point `x ← X̂ + u(x)`
/// where `φ` is unknown, i.e. on the cylinder arc), and the tip zoom is centred at
/// `x_A = φ(A)` refined by [`tip_deformation_from`].
///
/// Why not the fixed point everywhere: it converges to whichever preimage attracts it (or to
/// none: it stops after 30 iterations), and at g = 8 drew the outline around a second
/// preimage beyond the bar's end (`docs/results/csm1.md`).
///
/// # Errors
/// Output errors.
pub fn write_pictures_with(
    dir: &std::path::Path,
    tag: &str,
    sol: &CsmSolution,
    det_min: f64,
) -> Result<()> {
    use crate::ips::reference_solid::turek_hron_bar_boundary;
    use crate::output::pictures::{
        cell_affiliation_guarded, deformed_points, densify, write_affiliation_picture_with,
        AffiliationPicture,
    };
    let bar = turek_hron_bar();
    let boundary = turek_hron_bar_boundary(400);
    let (dofs, x) = (&sol.dofs, &sol.x);
    let branch = material_branch(&sol.mesh, dofs, x);
    let tip = branch
        .forward(TIP)
        .and_then(|start| tip_deformation_from(dofs, x, TIP, start).ok())
        .or_else(|| tip_deformation(dofs, x, TIP).ok())
        .map_or(TIP, |r| r.0);
    let affiliation = cell_affiliation_guarded(dofs, x, &bar, UX, Some(det_min));
    let step = 0.5 * sol.mesh.h_min();
    let overlay: Vec<Vec<[f64; 2]>> = boundary
        .iter()
        .map(|line| {
            densify(line, step)
                .into_iter()
                .filter_map(|r| {
                    branch.forward(r).or_else(|| {
                        deformed_points(&sol.mesh, dofs, x, UX, &[r])
                            .first()
                            .copied()
                    })
                })
                .collect()
        })
        .collect();
    let n = dofs.n_dofs();
    for (suffix, window) in [
        ("bar", ([0.12, 0.0], [0.68, 0.3])),
        (
            "tip",
            (
                [tip[0] - 0.04, tip[1] - 0.03],
                [tip[0] + 0.04, tip[1] + 0.03],
            ),
        ),
    ] {
        let pic = AffiliationPicture {
            solid: &bar,
            ux: UX,
            reference_boundary: &boundary,
            window: Some(window),
            title: format!(
                "csm-1 {tag}, {n} unknowns: solid / fluid / cut cells, deformed bar boundary in red"
            ),
            cell_values: None,
            draw_edges: true,
        };
        write_affiliation_picture_with(
            &dir.join(format!("{tag}_{suffix}.png")),
            dofs,
            &pic,
            1600,
            &affiliation,
            overlay.clone(),
        )?;
    }
    let aff: Vec<f64> = affiliation
        .iter()
        .map(|a| match a {
            Some(true) => 1.0,
            Some(false) => 0.0,
            None => 0.5,
        })
        .collect();
    crate::output::fields::write_solution(
        &dir.join(format!("{tag}.vtu")),
        &sol.mesh,
        dofs,
        x,
        &[("p", crate::physics::fully_eulerian::P)],
        &[("velocity", [VX, VY]), ("deformation", [UX, UY])],
        &[("solid", &aff)],
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::pictures::{cell_affiliation, cell_affiliation_guarded};

    /// The free-slip bottom frees `v_x` on the bottom wall's nodes that are not also on
    /// another Dirichlet boundary (the inflow corner keeps `v_x = 0`), and changes nothing else.
    #[test]
    fn bottom_free_slip_frees_only_the_tangential_velocity_on_the_bottom() {
        let mesh = QuadMesh::new(coarse_mesh(), 2).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q2, N_FIELDS);
        let nf = dofs.n_fields();
        let (no_slip, free) = (
            constraints_with(&dofs, false),
            constraints_with(&dofs, true),
        );
        let mut freed = 0;
        for i in 0..dofs.n_nodes() {
            let pt = dofs.node_point(i);
            for f in 0..N_FIELDS {
                let (a, b) = (
                    no_slip.is_constrained(i * nf + f),
                    free.is_constrained(i * nf + f),
                );
                let inner_bottom = pt[1].abs() < 1e-12 && pt[0] > 1e-12;
                if f == VX && inner_bottom {
                    assert!(a && !b, "v_x at {pt:?}");
                    freed += 1;
                } else {
                    assert_eq!(a, b, "field {f} at {pt:?}");
                }
            }
        }
        assert!(freed > 10, "{freed} bottom nodes");
    }

    /// The channel's level-2 mesh with a deformation at rest on the bar and an "island" in
    /// the fluid around the node `c` nearest to (1.5, 0.2): `ψ(x) = x − u(x) = X̂_0 + s (x − c)`
    /// for `|x − c| < 0.1` (blended to `u = 0` at 0.2), `X̂_0 = (0.4, 0.2)` a point of the bar.
    /// So every island point with `|x − c| < 0.01 / s` is a second preimage of a bar point,
    /// with `J = det(I − ∇u) = s²`.
    fn island(s: f64) -> (QuadMesh, DofHandler, Vec<f64>, [f64; 2]) {
        let mesh = QuadMesh::new(coarse_mesh(), 2).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q2, N_FIELDS);
        let nf = dofs.n_fields();
        let x0 = [0.4, 0.2];
        let c = (0..dofs.n_nodes())
            .map(|n| dofs.node_point(n))
            .min_by(|a, b| {
                let d = |p: &[f64; 2]| (p[0] - 1.5).hypot(p[1] - 0.2);
                d(a).total_cmp(&d(b))
            })
            .unwrap();
        let mut x = vec![0.0; dofs.n_dofs()];
        for n in 0..dofs.n_nodes() {
            let p = dofs.node_point(n);
            let r = (p[0] - c[0]).hypot(p[1] - c[1]);
            let b = ((0.2 - r) / 0.1).clamp(0.0, 1.0);
            for a in 0..2 {
                x[n * nf + UX + a] = (p[a] - x0[a] - s * (p[a] - c[a])) * b;
            }
        }
        (mesh, dofs, x, c)
    }

    /// Whether any vertex of cell `i` lies within `r` of `c`.
    fn near(mesh: &QuadMesh, i: usize, c: [f64; 2], r: f64) -> bool {
        mesh.cell_vertices(i)
            .iter()
            .any(|p| (p[0] - c[0]).hypot(p[1] - c[1]) < r)
    }

    #[test]
    fn the_guard_keeps_a_compressed_second_preimage_fluid_in_pictures_and_nodes() {
        // s = 0.5: J = 0.25 < SOLID_DET_MIN in the island.
        let (mesh, dofs, x, c) = island(0.5);
        let bar = turek_hron_bar();
        let plain = cell_affiliation(&dofs, &x, &bar, UX);
        let guarded = cell_affiliation_guarded(&dofs, &x, &bar, UX, Some(SOLID_DET_MIN));
        let mut n_island = 0;
        for i in 0..plain.len() {
            if near(&mesh, i, c, 0.05) {
                n_island += usize::from(plain[i] != Some(false));
                assert_eq!(guarded[i], Some(false), "cell {i}");
            } else if !near(&mesh, i, c, 0.25) {
                assert_eq!(plain[i], guarded[i], "cell {i}");
            }
        }
        assert!(n_island > 0, "the plain test sees no island");
        // The nodes: c is IPS-solid (ψ(c) = X̂_0) but not solid by the kernel's test; the
        // bar's nodes are.
        let nodes = solid_nodes(&mesh, &dofs, &x, &bar, SOLID_DET_MIN);
        let nf = dofs.n_fields();
        for n in 0..dofs.n_nodes() {
            let p = dofs.node_point(n);
            let r = [p[0] - x[n * nf + UX], p[1] - x[n * nf + UY]];
            if (p[0] - c[0]).hypot(p[1] - c[1]) < 0.08 {
                assert!(!nodes[n], "island node {p:?}");
                if (p[0] - c[0]).hypot(p[1] - c[1]) < 1e-12 {
                    assert!(bar.contains(r));
                }
            } else if p[0] < 1.0 {
                assert_eq!(nodes[n], bar.contains(r), "node {p:?}");
            }
        }
        assert!(nodes.iter().any(|&s| s));
    }

    #[test]
    fn material_branch_rejects_an_undeformed_second_preimage() {
        // s = 1: the island is a translated copy of the bar's neighbourhood of X̂_0, J = 1,
        // which the guard cannot reject; the material branch (continued from the clamp, where
        // u = 0) maps X̂_0 to itself, 1.1 away from c.
        let (mesh, dofs, x, c) = island(1.0);
        let branch = material_branch(&mesh, &dofs, &x);
        assert_eq!(branch.n_unknown(), 0);
        let x0 = [0.4, 0.2];
        let phi = branch.forward(x0).unwrap();
        assert!(
            (phi[0] - x0[0]).abs() + (phi[1] - x0[1]).abs() < 1e-12,
            "{phi:?}"
        );
        assert!(branch.admits(x0, x0));
        assert!(!branch.admits(c, x0));
        let bar = turek_hron_bar();
        let guarded = cell_affiliation_guarded(&dofs, &x, &bar, UX, Some(SOLID_DET_MIN));
        assert!((0..guarded.len()).any(|i| near(&mesh, i, c, 0.05) && guarded[i] != Some(false)));
    }
}
