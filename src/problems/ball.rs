//! The falling elastic ball with contact (seed §6.6.3, Tables 6.3–6.4; BENCHMARKS §3): an
//! elastic disk of radius 0.4, at rest at the centre of the container `Ω = (-1, 1)²` filled with
//! fluid at rest, falls under gravity acting on the solid only, touches the bottom, is
//! compressed and bounces off; on `[0, 2]` it hits the bottom twice.
//!
//! # Setting
//! Coarse mesh: four unit squares ([`coarse::rectangle`], boundary ids 0 = left, 1 = right,
//! 2 = bottom, 3 = top); `h = 2^{-L}` after `L` uniform refinements. Reference solid `Ŝ` =
//! [`falling_ball`]. Unknowns `(v, p, u)` of [`FullyEulerian`] (Q1 on every cell).
//! * `v = 0` on the bottom (no-slip), do-nothing `ρν ∂_n v − p n = 0` on top and sides.
//! * `u`: natural (homogeneous Neumann) data of the harmonic extension on the whole boundary
//!   ([`BallParams::fix_u_bottom`] `= false`, the default), the hanging-node constraints only.
//!   The first choice was `u = 0` on the bottom (the wall does not move, so `x ↦ x − u(x)` is
//!   the identity there and the bottom nodes stay fluid). Measured (h = 2^-4, k = 0.01,
//!   γ_s = 4.5): it forces the extension to compress the whole reference layer
//!   `y ∈ (−1, −0.4)` into the film below the ball (`∂_y u_y ≈ −2` at a gap of 0.2), the cut
//!   patches mix that gradient into the solid, the ball loses 3 % of its volume while still
//!   0.2 above the wall, and Newton fails at t = 0.79 (gap 0.18); with natural data the same
//!   run reaches the wall (gap 0.03 at t = 1.0). Natural data let a bottom node become solid
//!   only when the ball itself reaches it (`x − u(x) ∈ Ŝ`), where `v = 0` holds it — the
//!   seed's "solid and boundary never touch" is then the mesh's resolution of the film.
//!
//! # Time stepping (seed §6.3, DESIGN §2.9)
//! Backward Euler with step `k`: in step `n` the unknown is `U^n`, the old solution enters
//! *transferred along the IPS map* `T_n^{-1}(x) = x − u^n(x) + u^{n−1}(x)`:
//! `Û^{n−1}(x_i) = U^{n−1}(x_i − u^n_i + u^{n−1}_i)` at every node `x_i` (point location and
//! evaluation on the mesh of the step, [`PointLocator`]; points leaving `Ω` through the open
//! boundaries are clamped to `Ω̄`), with all convection relative to the frame velocity
//! `w_i = (u^n_i − u^{n−1}_i)/k` ([`TimeTerms`]). The transfer is recomputed from the *current
//! iterate* `u^n` at every residual evaluation of Newton's method ([`StepSystem`]), so the
//! converged state solves the implicit scheme; its derivative is left out of the Jacobian
//! (the affiliation is frozen there as well). The neglected derivative nearly cancels:
//! `∂/∂u [ (v − v^{n−1}∘T^{-1})/k + (v − w)·∇v ] = (∇v^{n−1} − ∇v)·δu/k = O(k)`.
//! Newton: Deuflhard's natural monotonicity test ([`crate::solver::newton::solve_natural`]) in the scaled norm
//! of `v` and `u`, stopping at `‖R‖ ≤ load_rel_tol · ‖R_load‖` (`R_load`: the residual of the
//! resting ball under gravity). A step whose Newton iteration fails is repeated as two half
//! steps (up to [`BallParams::max_halvings`] times); then the run stops with the error, its
//! iteration count and residual history.
//!
//! With [`BallParams::theta`] `< 1` the step is a θ-scheme instead: the dynamic terms of the
//! kernel (convection, viscous and solid stress, gravity, the deformation equation's
//! `(v − w)·∇u − v`) are weighted `θ` at `U^n` and `1 − θ` at the transferred old state `Û^{n−1}`,
//! the latter assembled once per geometric iteration on its frozen domain
//! ([`FullyEulerian::explicit_weight`]); time derivatives, pressure, divergence, extensions and
//! LPS stay implicit. Measured (h = 2^-4, k = 0.01, θ = 0.51 (`--shifted-cn`), the defaults
//! otherwise, session 18): without [`BallParams::moved_node_transfer`] `J_v` oscillates from
//! t = 0.35 on (−0.40, −0.47, −0.35 at t = 0.35, 0.40, 0.45 against backward Euler's −0.33,
//! −0.36, −0.39) and the residual is not finite at t = 0.62 — the explicit solid stress of an old
//! state transferred at the unmoved nodes of the locally modified patches; with it the fall
//! agrees with backward Euler within 4 % (`J_v` −0.4790 against −0.4549 at t = 0.6) and the step
//! to t = 0.93 (gap 0.053, inside the last cell layer) fails (records `scn_s18h4_k0.01`,
//! `scnmt_s18h4_k0.01` in `docs/results/falling_ball/`).
//!
//! The Jacobians are factorized by the multifrontal LU under nested dissection
//! ([`BallParams::multifrontal`], the default; its symbolic analysis is kept while the mesh
//! stays): on h = 2^-4 it gives the run of the COLAMD LU to all printed digits (gap, volume and
//! mass error to 12 digits up to t = 1.01) at 0.66 instead of 1.65 s per step (0.04–0.09 s per
//! LU). When the Newton solve on a re-frozen domain fails although the previous geometric
//! iteration converged, the step keeps that solution ([`BallParams::geometry_fallback`]).
//!
//! # Contact: the wall film ([`BallParams::wall_film`])
//! With natural data the extension copies the solid's `u` across the last cell layer, so the
//! bottom nodes become solid as soon as the discrete ball reaches them; the no-slip wall then
//! holds solid nodes, the solid passes into the wall without resistance (`∇u` across the layer
//! stays small) and its reference material is lost behind it (measured on h = 2^-4: volume
//! −30 %, mass −2 … −30 % after t = 1.3, no bounce). With `wall_film = δ > 0` the bottom nodes
//! under the ball get `u` constrained such that their initial point lies `δ h` outside `∂Ŝ`
//! ([`step_constraints`], per geometric iteration, continuous in the state), and the affiliation
//! keeps every bottom node fluid ([`wall_affiliation`]): the solid never touches the wall (the
//! seed: "solid and boundary never touch"), `∇u` across the last layer measures the compression
//! and the solid stress resists it. This is a model of the unresolved film, not the seed's
//! (which does not say how its ball is kept off the wall).
//!
//! # Mesh
//! [`MeshMode::Uniform`] (`h = 2^{-L}`, the seed's tables) or [`MeshMode::Interface`]: every
//! [`BallParams::remesh_every`] steps the mesh is rebuilt from the uniform base mesh of level
//! [`BallParams::base_refinements`], refined to level [`BallParams::refinements`] in the solid,
//! the cut cells and a band of [`BallParams::band`] fine-cell diameters around the interface
//! ([`csm::adapt_to_interface`]; the region the ball has left is coarse again), with the state
//! interpolated to the new mesh ([`transfer::interpolate`]).
//!
//! # Functionals (BENCHMARKS §3), after every step
//! `J_mass = ∫_S J ρ̂_s`, `J_vol = ∫_S 1`, `J_v = ∫_S v_y` and `J_v / J_vol`, the wall stress
//! `∫_{Γ_bot} σ_f n·n`, `(∫_S σ_s:σ_s)^{1/2}` and the gap between ball and bottom (the lowest
//! zero of the nodal level set `d(x_i − u_i)` of `∂Ŝ` along the cell edges, linearly
//! interpolated). The solid integrals use the kernel's quadrature and phase test (cut patches
//! subdivided [`FsiParams::cut_depth`] times, folded points fluid). Besides, the solid's energy
//! budget: kinetic `∫_S ½ J ρ̂_s |v|²`, strain `∫_S W(F̂) J` ([`SolidLaw::energy`]) and the
//! weight's `∫_S J ρ̂_s γ_s (y + 1)` (not in the seed; where the energy of the fall goes).
//!
//! # Extension parameters (choices, with reasons; compare `problems::csm`)
//! * `deformation_scale s_d = μ_s / L²` with `L = 0.4` the ball radius: with the time term the
//!   deformation equation's block is `s_d h²/(9k)` (`6.8e2` at `h = 2^{-5}`, `k = 0.01`) against
//!   the solid stiffness `μ_s = 1e4`, and its coupling to `v`, `s_d h²/9 ≈ 6.8`, is of the size of
//!   the momentum mass block `ρ h²/(9k) ≈ 11`: all blocks within 1–2 orders of each other.
//! * `α_u = 1`: the extension rows stand alone in the fluid (their size does not change `u`);
//!   on cut patches they are `1e-3…2.5e-2` of the deformation rows for `h = 2^{-5} … 2^{-7}`.
//! * `α_p = 1e-4`: of the size of the fluid's LPS coefficient `α_0 h_P²/(ρ_f ν_f)` (`4e-4` at
//!   `h = 2^{-5}`, `2.4e-5` at `2^{-7}`), so the pressure extension neither dominates nor vanishes.
//! * `cut_depth = 3`: cut patches integrated on `h/8` sub-squares.
//!
//! # γ_s
//! The seed does not state the gravity of the solid. [`GAMMA_S`] = 4.8 is fixed once by
//! matching the seed's first-contact time `t_C ≈ 0.952` on `h = 2^{-5}`, `k = 0.01` with the
//! defaults (locally modified patches, wall film 0.5 h, St. Venant–Kirchhoff). "First contact" is
//! taken as the seed's Fig. 6.5 shows it: the ball enters the last layer of cells, i.e. the
//! first time the [`gap`] falls below `h` (linear interpolation between steps). Measured
//! (runs `cal_lm_g*_h5_k0.01`): γ_s = 4.8 → 0.9509, γ_s = 5.0 → 0.9239, γ_s = 4.5 → 0.99 (an
//! earlier code version). The first minimum of `J_v` is a different event here: it comes at
//! t = 0.72, 0.17 above the wall (the fluid pushed out of the narrowing gap decelerates the ball
//! before the last layer); matching *its* time would need γ_s ≈ 2.7. Everything else in
//! `docs/results/falling_ball.md` is a prediction.

use crate::assembly::Assembler;
use crate::error::{Error, Result};
use crate::fe::locate::PointLocator;
use crate::fe::values::FaceValues;
use crate::fe::{transfer, AffineConstraints, DofHandler, FeQ, FeValues, N_NODES};
use crate::ips::affiliation::{cut_quadrature, initial_point, PatchAffiliation, PatchSampler};
use crate::ips::reference_solid::falling_ball;
use crate::ips::ReferenceSolid;
use crate::mesh::{coarse, QuadMesh};
use crate::physics::fully_eulerian::{
    FsiParams, FullyEulerian, TimeTerms, FIELD_NAMES, N_FIELDS, P, UX, UY, VX, VY,
};
use crate::physics::solid_law::{jacobian_det, SolidLaw};
use crate::problems::csm;
use crate::solver::direct::DirectSolver;
use crate::solver::newton::{NewtonSettings, NonlinearSystem};
use crate::solver::sparse::SparseMatrix;
use nalgebra::Matrix2;
use rayon::prelude::*;
use std::io::{Read, Write};
use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

/// Radius of the ball.
pub const RADIUS: f64 = 0.4;
/// The first-contact time of the seed (Table 6.4, `t_C`).
pub const T_CONTACT_SEED: f64 = 0.952;
/// The time of the largest bounce-off velocity in the seed (`t_B`).
pub const T_BOUNCE_SEED: f64 = 1.105;

/// Gravity `γ_s` of the solid (m/s²), calibrated by the first-contact time (module docs, "γ_s"):
/// with the default [`BallParams`] on `h = 2^{-5}`, `k = 0.01` the ball enters the last layer
/// of cells (gap `< h`) at t = 0.9509 (seed: `t_C ≈ 0.952`).
pub const GAMMA_S: f64 = 4.8;

/// Boundary ids of the container.
pub mod ids {
    /// `x = -1` (do-nothing).
    pub const LEFT: u8 = 0;
    /// `x = 1` (do-nothing).
    pub const RIGHT: u8 = 1;
    /// `y = -1`, the no-slip bottom.
    pub const BOTTOM: u8 = 2;
    /// `y = 1` (do-nothing).
    pub const TOP: u8 = 3;
}

/// Seed Table 6.3: `‖J_mass − ρ̂_s π r²‖_{L²(0,2)}` for `h = 2^{-5,-6,-7}` (rows) and
/// `k = 0.01, 0.005, 0.0025` (columns).
pub const SEED_MASS_ERROR: [[f64; 3]; 3] = [
    [2.68e-3, 2.66e-3, 2.69e-3],
    [7.82e-4, 6.95e-4, 6.72e-4],
    [2.63e-4, 1.92e-4, 1.68e-4],
];
/// Seed Table 6.4, left: maximum (negative) `J_v` in free fall.
pub const SEED_FALL_VELOCITY: [[f64; 3]; 3] = [
    [-0.4977, -0.4990, -0.5006],
    [-0.5248, -0.5286, -0.5298],
    [-0.5402, -0.5311, -0.5315],
];
/// Seed Table 6.4, right: maximum `J_v` after the first bounce-off.
pub const SEED_BOUNCE_VELOCITY: [[f64; 3]; 3] = [
    [0.320, 0.348, 0.365],
    [0.318, 0.369, 0.396],
    [0.357, 0.388, 0.404],
];

/// How the mesh is chosen.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MeshMode {
    /// Uniform, `h = 2^{-refinements}` everywhere (the seed's tables).
    Uniform,
    /// Level `refinements` around the interface and in the solid, `base_refinements`
    /// elsewhere, rebuilt every `remesh_every` steps.
    Interface,
}

/// Parameters of a falling-ball run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct BallParams {
    /// Materials, gravity `γ_s` (`fsi.gravity`), extension and quadrature parameters.
    pub fsi: FsiParams,
    /// Level of the finest cells: `h = 2^{-refinements}` (1..=9).
    pub refinements: u8,
    /// Mesh mode.
    pub mesh: MeshMode,
    /// Level of the coarse cells away from the ball ([`MeshMode::Interface`] only).
    pub base_refinements: u8,
    /// Width of the refined band in fine-cell diameters ([`MeshMode::Interface`] only).
    pub band: f64,
    /// Rebuild the mesh every this many steps ([`MeshMode::Interface`] only, >= 1).
    pub remesh_every: usize,
    /// Time step `k` (s).
    pub dt: f64,
    /// Final time (s).
    pub t_end: f64,
    /// A failed step is repeated as two half steps, at most this many times nested.
    pub max_halvings: u32,
    /// Newton settings (`abs_tol` is raised to `load_rel_tol · ‖R_load‖`).
    pub newton: NewtonSettings,
    /// Newton stops at `‖R‖ ≤ load_rel_tol · ‖R_load‖`.
    pub load_rel_tol: f64,
    /// The chord Newton solves keep a factorized Jacobian (also across geometric iterations
    /// and steps) while an accepted step reduces `‖R‖` at least by this factor; a slower step
    /// refactorizes at the next iterate. Smaller: more factorizations and fewer iterations
    /// (records written before it existed used 0.7).
    #[serde(default = "default_refactor_rate")]
    pub refactor_rate: f64,
    /// At every re-freezing of the domain (geometric iterations 2, 3, ...) the iterate's values
    /// at the nodes whose position changes (moved onto the interface, or back) are replaced by
    /// the iterate evaluated at the new position by the previous frozen domain's own functions
    /// (P1 on its modified patches, Q1 elsewhere): the Newton solve then starts from the same
    /// discrete field on the new domain instead of moving the nodes with their values. Why:
    /// a node moved next to a vertex (down to `ips::modified::MIN_FRACTION` of a cell) carries
    /// a value solved for a point up to half a cell away, and the thin solid triangle between
    /// them gets that difference as its strain (measured on h = 2^-6: smallest stretch 0.61 on
    /// a re-frozen start, 0.33 after one damped Newton step, below St. Venant–Kirchhoff's limit
    /// stretch `1/√3`). Only the start of the re-frozen solves changes, not the equations.
    /// `false` (off) in files written before it existed.
    #[serde(default)]
    pub refreeze_transfer: bool,
    /// Write a checkpoint every this many steps (0: never).
    pub checkpoint_every: usize,
    /// Geometric iterations per step: Newton is run with the domain affiliation frozen at the
    /// previous geometric iterate (first: the predictor), at most this many times (>= 1).
    pub geometry_iterations: usize,
    /// `u = 0` on the bottom (`true`) or natural data there as on the other sides (`false`, the
    /// default: only `v = 0` at the wall); see the module docs for the measurements.
    #[serde(default = "yes")]
    pub fix_u_bottom: bool,
    /// The geometric iteration stops when `max |Δu| ≤ geometry_tol · h` over the solid nodes.
    pub geometry_tol: f64,
    /// Relaxation `ω ∈ (0, 1]` of the geometric iteration: the next domain is frozen at
    /// `x_f + ω (x − x_f)`, `x_f` the state the last domain was frozen at and `x` its Newton
    /// solution (which is what a step accepts). 1, the default: frozen at `x` (the plain
    /// fixed-point iteration). Why: in the contact the plain iteration does not settle
    /// ([`StepRow::geometry_unconverged`]; h = 2^-6, neo-Hookean ball: every step of
    /// t = 1.00–1.08, also with eight re-freezes). `1` in files written before it existed.
    #[serde(default = "one")]
    pub geometry_relaxation: f64,
    /// Factorize the Jacobians with the multifrontal LU under nested dissection
    /// ([`crate::solver::multifrontal`], its symbolic analysis reused while the mesh stays) instead
    /// of faer's LU (COLAMD) of the equilibrated matrix. `false` in files written before it existed.
    #[serde(default)]
    pub multifrontal: bool,
    /// If the Newton solve on a re-frozen domain fails (geometric iteration 2, 3, ...), keep the
    /// converged solution of the previous geometric iteration instead of failing the step: the
    /// step is then solved with the domain affiliation (and the IPS transfer) lagged by one
    /// geometric iterate, the solid having moved by more than `geometry_tol · h` in the last
    /// iteration. Counted per step in [`StepRow::lagged_geometry`]. Why: near the wall the
    /// re-frozen problems cycle (nodes of the last cell layer flipping phase, `‖R‖` jumping to
    /// 1e2–1e3 on re-freezing after a converged solve; measured on h = 2^-4 at gap 0.03 and
    /// 0.003), also with k/2, k/4, k/8. `false` in files written before it existed.
    #[serde(default)]
    pub geometry_fallback: bool,
    /// Keep the nodes on the bottom outside the ball: under the ball their `u` is constrained
    /// such that `x_i − u_i` lies `wall_film · h` outside `∂Ŝ` (`h` = [`Self::h_wall`], the size of
    /// the cells along the bottom; [`step_constraints`]), and the
    /// affiliation treats every bottom node as fluid ([`wall_affiliation`]).
    /// So the no-slip wall never holds solid nodes (the seed: "solid and boundary never touch")
    /// and the solid stress resists the compression across the last cell layer (module docs,
    /// "Contact"). 0: off; default 0.5 (0.1 and 0.5 measured on h = 2^-4: the same fall, stop and
    /// re-expansion, with 0.5 the ball's bottom rises from a gap of 0.011 to 0.024 afterwards,
    /// with 0.1 it stays at 0.004). `0` in files written before it existed.
    #[serde(default)]
    pub wall_film: f64,
    /// Extra refinement levels of the strip `y < −1 + wall_band` along the bottom
    /// ([`MeshMode::Uniform`] only; 0, the default: none). The wall film and its constraint
    /// then refer to the strip's cells, [`Self::h_wall`] `= 2^{−(refinements + wall_refinements)}`:
    /// the fluid film between ball and wall is resolved by `wall_refinements` more levels than
    /// the ball's bulk (on one cell layer its velocity is linear between the wall and the
    /// interface and cannot carry the squeeze flow). `0` in files written before it existed.
    #[serde(default)]
    pub wall_refinements: u8,
    /// Height of the refined strip along the bottom ([`Self::wall_refinements`]).
    #[serde(default = "default_wall_band")]
    pub wall_band: f64,
    /// θ of the θ-scheme in time (`FullyEulerian::theta`): 1 is backward Euler (the default),
    /// `1/2 + k` the shifted Crank–Nicolson scheme. The dynamic terms (convection, viscous and
    /// solid stress, gravity, the deformation equation's `(v − w)·∇u − v`) are weighted `θ` at
    /// the new state and `1 − θ` at the old state transferred along the IPS map, on the domain
    /// of the new state; pressure, divergence and the extensions stay implicit. `1` in files
    /// written before it existed.
    #[serde(default = "one")]
    pub theta: f64,
    /// DIAGNOSTIC, not the benchmark: free slip on the bottom (only `v_y = 0` there, `v_x`
    /// natural) instead of no-slip. Tests whether the no-slip wall locks the incompressible
    /// fluid sliver under the flattened ball (`docs/results/falling_ball.md`, session 8).
    /// `false` (no-slip) in files written before it existed.
    #[serde(default)]
    pub bottom_free_slip: bool,
    /// Subdivision depth of the quadrature of the solid functionals ([`functionals`]: mass,
    /// volume, `J_v`, `(σ:σ)^{1/2}`): cut patches integrated on `h/2^d` sub-squares with the
    /// point test `x − u(x) ∈ Ŝ`. It does not enter the equations (the kernel keeps
    /// [`FsiParams::cut_depth`]), only how accurately the functionals of the discrete solution
    /// are evaluated: the disk's area error of this rule at `t = 0` is 1.5e-3, −1.8e-4, 2.1e-4,
    /// 4.6e-5 for `h = 2^-3 … 2^-6` with `d = 3` (exactly the measured initial mass errors), its
    /// RMS over centre offsets falls like `(h/2^d)²`. `3` (the kernel's depth) in files written
    /// before it existed.
    #[serde(default = "three")]
    pub functional_depth: u32,
    /// Evaluate the solid functionals on the discretization's own solid: on every resolved
    /// locally modified patch ([`crate::ips::modified::ModifiedPatch`]) over its solid P1
    /// triangles (`J = det(I − ∇u)` of the P1 deformation at the moved nodes), elsewhere as
    /// before. On such a triangle `J|T|` is the area of its image under `x ↦ x − u(x)`, so the
    /// mass is `ρ̂_s` times the area of a polygon whose interface vertices lie on `∂Ŝ`: its error
    /// is the chords' (one sign, O(h²)), not the scatter of a point test. `false` (the point
    /// test on every patch) in files written before it existed.
    #[serde(default)]
    pub functionals_on_modified: bool,
    /// The old solution's transfer at the nodes of the locally modified patches
    /// ([`transferred_old_modified`]): each node at its position `x_i` in the new frozen domain
    /// (moved onto the interface on resolved patches), the old state evaluated by its own
    /// functions (P1 on its modified patches, Q1 elsewhere), `Û_i = U^{n−1}(x_i − u^n_i +
    /// u^{n−1}(x_i))` and the frame velocity `(u^n_i − u^{n−1}(x_i))/k`. `false` (the default):
    /// [`transferred_old`], the nodes taken at their unmoved positions and the old state by Q1
    /// of its nodal values, which shifts the deformation by up to half a cell per step where
    /// `∇u` is large (measured: the contact's loss of the triangles' material,
    /// `docs/results/falling_ball.md`). Applies to the time derivative and, with θ < 1, to the
    /// explicit part. `false` in files written before it existed.
    #[serde(default)]
    pub moved_node_transfer: bool,
    /// How the old solution is evaluated at the transferred points ([`TransferEval`]; `Q1` in
    /// files written before it existed).
    #[serde(default)]
    pub transfer_eval: TransferEval,
    /// The transfer as a function of the Newton iterate, with its derivative in the Jacobian
    /// ([`transferred_old_with_derivative`], [`TimeTerms::old_derivative`]): each frozen-domain solve is
    /// then Newton's method for the step with the IPS map implicit. `false` (the default): the
    /// transfer is computed once per geometric iteration from its iterate and held fixed —
    /// a fixed-point iteration on the transfer whose gain is of the size of the change of
    /// `∇u` per step (measured at the contact: the geometric iteration plateaus at 0.1–0.2 h).
    /// Only with the default (unmoved-node) transfer. `false` in files written before it
    /// existed.
    #[serde(default)]
    pub newton_transfer: bool,
    /// The moved nodes of the locally modified patches follow the Newton iterate, with their
    /// shape derivative in the Jacobian (`FullyEulerian::reshape`,
    /// `FullyEulerian::shape_derivative`): the residual of an iterate is that of its own
    /// interface positions, the configuration of the patches (which are modified, which nodes
    /// move, the triangles and phases) stays that of the geometric iterate, so the residual is
    /// smooth within a Newton solve and the geometric iteration handles only the changes of
    /// configuration. Why: with the positions frozen too, the fixed-point iteration on them
    /// plateaus at the contact (session 15, `docs/results/falling_ball.md`); the frozen-domain
    /// Jacobian misses a part of the size of the rest (measured: `J d` off by 22–38 % on
    /// h = 2^-4 without the shape derivative, 1e-9 with it). Re-freezing the whole domain at every
    /// iterate instead makes the residual jump with the configuration (tried: Newton stalls in
    /// the free fall at t = 0.07). With [`Self::newton_transfer`] the transfer is implicit as
    /// well, and a Newton solve that stalls on its kinks is continued with the transfer
    /// linearized at its last iterate ([`Self::linearized_transfer`]); otherwise the transfer
    /// stays the geometric iterate's. From the second geometric iteration on, the previous
    /// configuration is kept while it fits (`FullyEulerian::refreeze_keeping`: without it the
    /// iteration alternated between two configurations at the contact), and the wall film's
    /// constraint is linearized at the iterate instead of held ([`step_constraints`]). The θ-scheme's
    /// explicit part stays on the geometric iterate's domain. `false` in files written before
    /// it existed.
    #[serde(default)]
    pub newton_geometry: bool,
    /// The transfer linearized at the geometric iterate `x*` ([`linearized_transfer`]):
    /// `Û(x) = Û(x*) + ∂Û/∂u^n (x*) (u(x) − u(x*))` and the frame velocity `(u^n − u^{n−1})/k`
    /// at the iterate, with that derivative in the Jacobian. Why: the exact transfer of
    /// [`Self::newton_transfer`] evaluates the old Q1 state at points moving with the iterate,
    /// so the residual kinks wherever a point crosses an old cell edge (measured at the contact
    /// on h = 2^-4: slope jumps of ≈ 800 per unit Newton step against ‖R‖ ≈ 6, where Newton's
    /// line search stalls); the linearized one is smooth within a Newton solve, exact at `x*`,
    /// and the geometric iteration re-linearizes. Overrides [`Self::newton_transfer`]; only with
    /// the default (unmoved-node) transfer. `false` in files written before it existed.
    #[serde(default)]
    pub linearized_transfer: bool,
    /// The first Newton iterate of a step: `2 Uⁿ⁻¹ − Uⁿ⁻²` (linear extrapolation in time)
    /// instead of `Uⁿ⁻¹`. Off by default (the calibration and the records use `Uⁿ⁻¹`). `false`
    /// in files written before it existed.
    #[serde(default)]
    pub linear_predictor: bool,
}

fn one() -> f64 {
    1.0
}

fn default_wall_band() -> f64 {
    0.25
}

fn three() -> u32 {
    3
}

impl Default for BallParams {
    fn default() -> Self {
        let mut fsi = csm::CsmParams::default().fsi;
        let mu_s = 1e4;
        // csm-1's guard (`csm::SOLID_DET_MIN`) is not this benchmark's.
        fsi.solid_det_min = crate::physics::fully_eulerian::default_solid_det_min();
        fsi.rho_f = 1e3;
        fsi.nu_f = 1e-2;
        fsi.alpha0 = 0.5;
        fsi.outflow_ids = vec![ids::LEFT, ids::RIGHT, ids::TOP];
        fsi.rho_s = 1e3;
        fsi.mu_s = mu_s;
        fsi.lambda_s = 4e4;
        fsi.gravity = GAMMA_S;
        fsi.alpha_u = 1.0;
        fsi.alpha_p = 1e-4;
        fsi.deformation_scale = mu_s / (RADIUS * RADIUS);
        fsi.cut_depth = 3;
        // The calibration of `GAMMA_S` and the contact runs use the locally modified patches.
        fsi.locally_modified = true;
        // The moved interface nodes where their own initial points lie on `∂Ŝ`: the mass
        // error is then the inscribed polygon's also in the contact (order ≈ 2 in h on
        // [0, 2], docs/results/falling_ball.md, session 22), and the St. Venant–Kirchhoff
        // ball gets through the contact on h = 2^-5. The interpolated crossing (`FsiParams`'s
        // default, used by the runs before session 23) lets them drift off `∂Ŝ` by up to 0.6 h.
        fsi.crossing_rule = crate::ips::modified::CrossingRule::NodeValue;
        Self {
            fsi,
            refinements: 5,
            mesh: MeshMode::Uniform,
            base_refinements: 3,
            band: 3.0,
            remesh_every: 1,
            dt: 0.01,
            t_end: 2.0,
            max_halvings: 6,
            refactor_rate: default_refactor_rate(),
            refreeze_transfer: false,
            newton: NewtonSettings {
                abs_tol: 0.0,
                rel_tol: 1e-12,
                max_iterations: 60,
                max_backtracks: 8,
                verbose: false,
            },
            load_rel_tol: 1e-4,
            checkpoint_every: 10,
            geometry_iterations: 4,
            geometry_tol: 1e-2,
            geometry_relaxation: 1.0,
            fix_u_bottom: false,
            multifrontal: true,
            geometry_fallback: true,
            wall_film: 0.5,
            wall_refinements: 0,
            wall_band: default_wall_band(),
            theta: 1.0,
            bottom_free_slip: false,
            functional_depth: 3,
            functionals_on_modified: false,
            moved_node_transfer: false,
            transfer_eval: TransferEval::Q1,
            newton_transfer: false,
            newton_geometry: false,
            linearized_transfer: false,
            linear_predictor: false,
        }
    }
}

impl BallParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first bad one and why.
    pub fn validate(&self) -> Result<()> {
        let bad = |name: &str, reason: String| {
            Err(Error::InvalidParameter {
                name: name.into(),
                reason,
            })
        };
        let f = &self.fsi;
        for (name, v) in [
            ("rho-f", f.rho_f),
            ("viscosity", f.nu_f),
            ("rho-s", f.rho_s),
            ("mu-s", f.mu_s),
            ("alpha-u", f.alpha_u),
            ("alpha-p", f.alpha_p),
            ("deformation-scale", f.deformation_scale),
            ("dt", self.dt),
            ("t-end", self.t_end),
            ("load-rel-tol", self.load_rel_tol),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return bad(name, format!("must be finite and positive, got {v}"));
            }
        }
        if !(f.alpha0.is_finite() && f.alpha0 >= 0.0) {
            return bad(
                "alpha0",
                format!("must be finite and >= 0, got {}", f.alpha0),
            );
        }
        if !(f.gravity.is_finite() && f.gravity >= 0.0) {
            return bad(
                "gravity",
                format!("must be finite and >= 0, got {}", f.gravity),
            );
        }
        if !(f.lambda_s.is_finite() && f.lambda_s > -f.mu_s) {
            return bad(
                "lambda-s",
                format!(
                    "must be finite and > -mu_s = {}, got {}",
                    -f.mu_s, f.lambda_s
                ),
            );
        }
        if !(1..=9).contains(&self.refinements) {
            return bad(
                "refinements",
                format!("must be in 1..=9 (h = 2^-L), got {}", self.refinements),
            );
        }
        if self.mesh == MeshMode::Interface {
            if self.base_refinements < 1 || self.base_refinements > self.refinements {
                return bad(
                    "base-refinements",
                    format!(
                        "need 1 <= base-refinements <= refinements = {}, got {}",
                        self.refinements, self.base_refinements
                    ),
                );
            }
            if self.remesh_every == 0 {
                return bad("remesh-every", "must be >= 1".into());
            }
            if !(self.band.is_finite() && self.band >= 0.0) {
                return bad(
                    "band",
                    format!("must be finite and >= 0, got {}", self.band),
                );
            }
        }
        if self.dt > self.t_end {
            return bad(
                "dt",
                format!("must not exceed t-end = {}, got {}", self.t_end, self.dt),
            );
        }
        if f.cut_depth > 6 {
            return bad("cut-depth", format!("must be <= 6, got {}", f.cut_depth));
        }
        if !(f.solid_det_min > 0.0 && f.solid_det_min < 1.0) {
            return bad(
                "solid-det-min",
                format!("must lie in (0, 1), got {}", f.solid_det_min),
            );
        }
        if self.functional_depth > 6 {
            return bad(
                "functional-depth",
                format!("must be <= 6, got {}", self.functional_depth),
            );
        }
        if !(self.refactor_rate > 0.0 && self.refactor_rate <= 1.0) {
            return bad(
                "refactor-rate",
                format!("must lie in (0, 1], got {}", self.refactor_rate),
            );
        }
        if self.max_halvings > 10 {
            return bad(
                "max-halvings",
                format!("must be <= 10, got {}", self.max_halvings),
            );
        }
        if self.wall_refinements > 0 {
            if self.mesh != MeshMode::Uniform {
                return bad(
                    "wall-refinements",
                    "only with the uniform mesh (the interface mesh refines where the ball is)"
                        .into(),
                );
            }
            if u32::from(self.refinements) + u32::from(self.wall_refinements) > 9 {
                return bad(
                    "wall-refinements",
                    format!(
                        "refinements + wall-refinements must be <= 9, got {} + {}",
                        self.refinements, self.wall_refinements
                    ),
                );
            }
            if !(self.wall_band.is_finite() && self.wall_band > 0.0 && self.wall_band <= 2.0) {
                return bad(
                    "wall-band",
                    format!("must lie in (0, 2], got {}", self.wall_band),
                );
            }
        }
        if !(self.wall_film.is_finite() && self.wall_film >= 0.0) {
            return bad(
                "wall-film",
                format!("must be finite and >= 0, got {}", self.wall_film),
            );
        }
        if !(self.theta >= 0.5 && self.theta <= 1.0) {
            return bad("theta", format!("must be in [0.5, 1], got {}", self.theta));
        }
        if self.geometry_iterations == 0 {
            return bad("geometry-iterations", "must be >= 1".into());
        }
        if !(self.geometry_tol.is_finite() && self.geometry_tol > 0.0) {
            return bad(
                "geometry-tol",
                format!("must be finite and positive, got {}", self.geometry_tol),
            );
        }
        if !(self.geometry_relaxation > 0.0 && self.geometry_relaxation <= 1.0) {
            return bad(
                "geometry-relaxation",
                format!("must be in (0, 1], got {}", self.geometry_relaxation),
            );
        }
        if self.newton.max_iterations == 0 {
            return bad("newton-max-iterations", "must be >= 1".into());
        }
        if self.moved_node_transfer && (self.newton_transfer || self.linearized_transfer) {
            return bad(
                "moved-node-transfer",
                "the Newton and the linearized transfer are the unmoved-node transfer; \
                 choose one"
                    .into(),
            );
        }
        if self.newton_geometry && !f.locally_modified {
            return bad(
                "newton-geometry",
                "needs the locally modified patches (their moved nodes follow the iterate)".into(),
            );
        }
        let allowed = [ids::LEFT, ids::RIGHT, ids::TOP];
        if f.outflow_ids.iter().any(|i| !allowed.contains(i)) {
            return bad(
                "outflow-ids",
                format!(
                    "must be a subset of the open boundaries {allowed:?}, got {:?}",
                    f.outflow_ids
                ),
            );
        }
        Ok(())
    }

    /// The point locator of the old solution `x_old`'s transfer on `mesh`
    /// ([`Self::transfer_eval`]).
    pub fn locator<'a>(
        &self,
        mesh: &'a QuadMesh,
        dofs: &'a DofHandler,
        x_old: &[f64],
    ) -> PointLocator<'a> {
        let l = PointLocator::new(mesh, dofs);
        match self.transfer_eval {
            TransferEval::Q1 => l,
            TransferEval::Q2Velocity => l.with_field_evaluation(&[VX, VY], FeQ::Q2),
            TransferEval::Q2 => l.with_evaluation(FeQ::Q2),
            TransferEval::Q2OffInterface => {
                let solid = falling_ball();
                let nf = dofs.n_fields();
                let inside: Vec<bool> = (0..dofs.n_nodes())
                    .map(|i| {
                        let u = [x_old[i * nf + UX], x_old[i * nf + UY]];
                        solid.contains(initial_point(dofs.node_point(i), u))
                    })
                    .collect();
                let cut = (0..dofs.n_patches())
                    .map(|p| {
                        let n = dofs.patch_nodes(p);
                        n.iter().any(|&i| inside[i]) && n.iter().any(|&i| !inside[i])
                    })
                    .collect();
                l.with_evaluation(FeQ::Q2).with_native_patches(cut)
            }
        }
    }

    /// The finest mesh size `h = 2^{-refinements}` of the ball's bulk.
    pub fn h(&self) -> f64 {
        0.5f64.powi(i32::from(self.refinements))
    }

    /// The size of the cells along the bottom, `2^{-(refinements + wall_refinements)}`
    /// ([`Self::wall_refinements`]; `h` without them): the unit of the wall film.
    pub fn h_wall(&self) -> f64 {
        self.h() * 0.5f64.powi(i32::from(self.wall_refinements))
    }
}

/// How the transfer evaluates the old solution `U^{n−1}` at the points `x_i − u^n_i + u^{n−1}_i`
/// ([`BallParams::transfer_eval`], [`PointLocator::with_evaluation`]).
///
/// The nodal transfer re-interpolates the shifted old state in Q1 every step: a
/// semi-Lagrangian step, which with Q1 evaluation damps like a viscosity
/// `≈ h |w| (1 − |w| k / h) / 2` (`w` the frame velocity); the patch's biquadratic interpolant of
/// the nodal values damps at fourth order in `h` (test
/// `transfer_damping_is_second_order_with_q1_and_fourth_with_q2`), but overshoots at the
/// interface, where the fields have kinks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TransferEval {
    /// Q1 on the cell containing the point (the default).
    #[default]
    Q1,
    /// The patch's biquadratic interpolant for the velocity, Q1 for pressure and deformation
    /// (the interface position stays Q1-interpolated).
    Q2Velocity,
    /// The patch's biquadratic interpolant for every field.
    Q2,
    /// The patch's biquadratic interpolant for every field except on the patches the old
    /// state's interface cuts (a node's initial point `x_i − u_i` inside `Ŝ`, another's
    /// outside), Q1 there.
    Q2OffInterface,
}

impl std::str::FromStr for TransferEval {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        match s {
            "q1" => Ok(Self::Q1),
            "q2-velocity" => Ok(Self::Q2Velocity),
            "q2" => Ok(Self::Q2),
            "q2-off-interface" => Ok(Self::Q2OffInterface),
            _ => Err(format!(
                "expected q1, q2-velocity, q2 or q2-off-interface, got '{s}'"
            )),
        }
    }
}

/// The functionals after one step (one row of `series.jsonl`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct StepRow {
    /// Step number (0: the initial state).
    pub step: usize,
    /// Time.
    pub t: f64,
    /// Step size.
    pub k: f64,
    /// `∫_S J ρ̂_s`.
    pub mass: f64,
    /// `mass − ρ̂_s π r²`.
    pub mass_error: f64,
    /// `∫_S 1`.
    pub volume: f64,
    /// `J_v = ∫_S v_y` (key `vy_integral`; files written before read as `jv`).
    #[serde(rename = "vy_integral", alias = "jv")]
    pub jv: f64,
    /// `J_v / J_vol`, the mean vertical velocity of the solid.
    pub vy_mean: f64,
    /// `∫_{Γ_bot} σ_f n·n`.
    pub wall_stress: f64,
    /// `(∫_S σ_s:σ_s)^{1/2}`.
    pub solid_stress: f64,
    /// Kinetic energy of the solid, `∫_S ½ J ρ̂_s |v|²` (0 in files written before it existed;
    /// also below).
    #[serde(default)]
    pub kinetic_energy: f64,
    /// Strain energy of the solid, `∫_S W(F̂) J` (`SolidLaw::energy`, per reference volume).
    #[serde(default)]
    pub strain_energy: f64,
    /// Potential energy of the solid's weight above the bottom, `∫_S J ρ̂_s γ_s (y + 1)`.
    #[serde(default)]
    pub potential_energy: f64,
    /// Kinetic energy of the fluid, `∫_F ½ ρ_f |v|²` (0 in files written before it existed;
    /// also the next three).
    #[serde(default)]
    pub fluid_kinetic_energy: f64,
    /// Viscous dissipation rate of the fluid, `∫_F 2 ρ_f ν_f ε(v):ε(v)` (W/m).
    #[serde(default)]
    pub viscous_dissipation: f64,
    /// Power of the pressure on the discrete divergence, `−∫_F p div v` (W/m): zero for a
    /// divergence-free velocity; testing the continuity rows with `p` makes it
    /// `s_F(p, p) + α_p ‖∇p‖²_S ≥ 0` at a converged state, the energy the pressure
    /// stabilization takes (the leak of the unresolved film).
    #[serde(default)]
    pub pressure_power: f64,
    /// Energy flux out through the open boundaries,
    /// `∫_{Γ_out} ½ ρ_f |v|² v·n − ρ_f ν_f (∇vᵀ n)·v` (W/m; the do-nothing traction
    /// `ρ_f ν_f ∂_n v − p n` does no work, the rest of `σ_f n` does).
    #[serde(default)]
    pub outflow_power: f64,
    /// Kinetic energy (solid and fluid) the step's nodal transfer takes away:
    /// `(K + K_f)(U^{n−1}) − (K + K_f)(Û^{n−1})`, `Û^{n−1} = U^{n−1}∘T_n^{−1}` at the nodes
    /// ([`transferred_old_nodal`] at the converged state, with [`BallParams::transfer_eval`];
    /// J/m in the step; for a step split into sub-steps, the transfer over the whole step). It
    /// is this default transfer also in runs with [`BallParams::moved_node_transfer`],
    /// [`BallParams::newton_transfer`] or [`BallParams::linearized_transfer`], whose own transfer
    /// differs. 0 in files written before it existed; also the next.
    #[serde(default)]
    pub transfer_loss: f64,
    /// Strain energy the step's nodal transfer takes away: `W(U^{n−1}) − W(Û^{n−1})` (the
    /// transported deformation should carry its strain energy; J/m in the step; as
    /// [`Self::transfer_loss`]). Noisy where the compressed ball has extreme quadrature
    /// points (single steps of ±10⁴ J/m and swings of ±200 J/m over the contact, h = 2^-4).
    #[serde(default)]
    pub transfer_strain_loss: f64,
    /// The solid's mass the step's nodal transfer loses, `J_mass(U^{n−1}) − J_mass(Û^{n−1})`
    /// (kg/m in the step; as [`Self::transfer_loss`]); the rest of the step's change of the
    /// mass, `J_mass(Û^{n−1}) − J_mass(U^n)`, is the solve's.
    #[serde(default)]
    pub transfer_mass_loss: f64,
    /// Backward Euler's numerical dissipation in the step: `(K + K_f)` of `v^n − Û^{n−1}` (the
    /// remainder of `(v^n − v̂)·v^n = ½|v^n|² − ½|v̂|² + ½|v^n − v̂|²`; J/m in the step).
    #[serde(default)]
    pub euler_loss: f64,
    /// Where the discrete solid's mass error sits: the material the cells counted as fluid
    /// hold, `ρ̂_s ∫_F J 1[x − u ∈ Ŝ]` (kg/m; on a resolved locally modified triangle
    /// `ρ̂_s |X(T) ∩ Ŝ|` exactly, `X = id − u` affine on it). With
    /// [`Self::foreign_in_solid`] and [`Self::material_image`]:
    /// `mass_error = foreign_in_solid − material_in_fluid + (material_image − ρ̂_s |Ŝ|)`.
    /// 0 in files written before it existed; also the next two.
    #[serde(default)]
    pub material_in_fluid: f64,
    /// The part of [`Self::material_in_fluid`] in the bottom row of patches (those with a
    /// face on the bottom wall, where the wall film holds the nodes outside `Ŝ`). 0 in files
    /// written before it existed.
    #[serde(default)]
    pub material_in_fluid_wall: f64,
    /// `ρ̂_s ∫_S J 1[x − u ∉ Ŝ]`: fluid counted as solid (nonzero only on locally modified
    /// triangles, whose affiliation is the triangle's, not the point's).
    #[serde(default)]
    pub foreign_in_solid: f64,
    /// `ρ̂_s ∫_Ω J 1[x − u ∈ Ŝ]`, the reference solid's mass as the map `x − u` covers it:
    /// `ρ̂_s |Ŝ|` where the map is one-to-one onto a set containing `Ŝ` (up to the quadrature
    /// of the patches that are not locally modified); less where the material left the mesh's
    /// image, more where the map folds over `Ŝ`.
    #[serde(default)]
    pub material_image: f64,
    /// The moved interface nodes' own initial points against `∂Ŝ`: the largest
    /// `|dist(x_i − u_i, ∂Ŝ)|` over the moved nodes of the resolved locally modified patches
    /// (m; with `CrossingRule::Interpolated`, `FsiParams`'s default, the crossings are found
    /// with the unmodified Q1 interpolation of `u`, so a node's own value `u_i` puts it on `∂Ŝ`
    /// only where that interpolation is exact; with `CrossingRule::NodeValue`, the ball's
    /// default, it is zero at the geometric fixed point but where a node has no crossing of
    /// its own). 0 in files written before it existed; also the next.
    #[serde(default)]
    pub interface_offset_max: f64,
    /// The mean of `|dist(x_i − u_i, ∂Ŝ)|` over the same nodes (each counted once per patch).
    #[serde(default)]
    pub interface_offset_mean: f64,
    /// The smallest principal stretch of the material over the solid points,
    /// `min λ_min(F̂)` with `F̂ = (I − ∇u)^{-1}` (`λ_min = 1/σ_max(I − ∇u)`): below
    /// `1/√3` a uniaxially compressed St. Venant–Kirchhoff material is past its limit point
    /// (the stress softens). Capped at 1 (a ball only stretched reads 1). `None` in files
    /// written before it existed; also the next.
    #[serde(default)]
    pub stretch_min: Option<f64>,
    /// The solid area (m²) whose smallest principal stretch is below `1/√3`.
    #[serde(default)]
    pub area_below_limit_stretch: Option<f64>,
    /// Distance between the lowest point of the ball and the bottom.
    pub gap: f64,
    /// Newton iterations of the step (summed over sub-steps).
    pub newton_iterations: usize,
    /// Sub-steps the step was split into (1: none).
    pub substeps: usize,
    /// Sub-steps solved on the domain frozen one geometric iterate behind
    /// ([`BallParams::geometry_fallback`]; 0 in files written before it existed). The row's
    /// functionals are evaluated on the solution's own domain; a lagged step's state is
    /// consistent with neither that nor its frozen domain (evaluated on the frozen one the
    /// mass spikes were measured larger, `docs/results/falling_ball/notes.md`, session 24).
    #[serde(default)]
    pub lagged_geometry: usize,
    /// Sub-steps accepted when the geometric iteration ran out
    /// ([`BallParams::geometry_iterations`]) with the solid still moving by more than
    /// [`BallParams::geometry_tol`] `· h` in the last re-freeze: solved on a domain that is not
    /// their own (measured at the contact: 0.1–0.2 h per re-freeze, `falling_ball.md`,
    /// session 15). 0 in files written before it existed.
    #[serde(default)]
    pub geometry_unconverged: usize,
    /// Final residual norm.
    pub residual: f64,
    /// Unknowns.
    pub n_dofs: usize,
    /// Active cells.
    pub n_cells: usize,
    /// Seconds for the step (solve, functionals, remeshing).
    pub seconds: f64,
}

impl StepRow {
    /// The solid's energy `K + W + P` (kinetic, strain, weight; see the fields).
    pub fn solid_energy(&self) -> f64 {
        self.kinetic_energy + self.strain_energy + self.potential_energy
    }

    /// The kinetic energy of the state, solid and fluid (`K + K_f`).
    pub fn kinetic_total(&self) -> f64 {
        self.kinetic_energy + self.fluid_kinetic_energy
    }
}

/// A turning point of `J_v`, refined by the parabola through the extreme sample and its
/// neighbours.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Extremum {
    /// Time of the extreme sample.
    pub t_sample: f64,
    /// `J_v` there.
    pub jv_sample: f64,
    /// Time of the parabola's vertex.
    pub t: f64,
    /// `J_v` at the vertex.
    pub jv: f64,
    /// Mean vertical velocity `J_v/J_vol` at the extreme sample.
    pub vy_mean: f64,
}

/// The first time the gap between ball and bottom falls below `h` (the size of the cells along
/// the bottom, [`BallParams::h_wall`]), i.e. the ball enters the last layer of cells (linear
/// interpolation between the two steps around it; `None` if it does not). This is the seed's
/// "first contact" (Fig. 6.5: "the time where the structure enters the last layer of
/// elements"), which [`GAMMA_S`] is calibrated to.
pub fn first_contact_time(rows: &[StepRow], h: f64) -> Option<f64> {
    rows.windows(2).find_map(|w| {
        (w[0].gap >= h && w[1].gap < h)
            .then(|| w[0].t + (w[1].t - w[0].t) * (w[0].gap - h) / (w[0].gap - w[1].gap))
    })
}

/// Summary of a run.
#[derive(Clone, Debug, Default, serde::Serialize, serde::Deserialize)]
pub struct BallResult {
    /// The parameters.
    pub refinements: u8,
    /// Step size.
    pub dt: f64,
    /// Gravity used.
    pub gravity: f64,
    /// Final time reached.
    pub t: f64,
    /// Whether `t_end` was reached.
    pub finished: bool,
    /// The error that stopped the run, if any.
    pub error: Option<String>,
    /// Unknowns of the last mesh.
    pub n_dofs: usize,
    /// `‖J_mass − ρ̂_s π r²‖_{L²(0,t)}` (trapezoidal rule over the steps).
    pub mass_error_l2: f64,
    /// ... divided by `ρ̂_s π r²`.
    pub mass_error_l2_rel: f64,
    /// `max |J_mass − ρ̂_s π r²| / (ρ̂_s π r²)`.
    pub mass_error_max_rel: f64,
    /// The largest fall velocity: the first minimum of `J_v` (the seed's `t_C`, which there is
    /// also the first contact; here it comes well above the wall, see [`GAMMA_S`]).
    pub contact: Option<Extremum>,
    /// First contact: the first time the ball enters the last layer of cells
    /// ([`first_contact_time`]); [`GAMMA_S`] is calibrated by it.
    #[serde(default)]
    pub first_contact: Option<f64>,
    /// Largest `J_v` after the first contact, before the ball falls again.
    pub bounce: Option<Extremum>,
    /// Smallest gap and its time.
    pub min_gap: (f64, f64),
    /// Smallest volume relative to `π r²` and its time.
    pub min_volume_rel: (f64, f64),
    /// Mean Newton iterations per step.
    pub mean_newton: f64,
    /// Largest Newton iterations of a step.
    pub max_newton: usize,
    /// Steps that needed sub-steps.
    pub n_split_steps: usize,
    /// Wall seconds of the run (this process).
    pub seconds: f64,
    /// Mean seconds per step.
    pub seconds_per_step: f64,
}

impl BallResult {
    /// Evaluates the summary of the rows (the first one the initial state).
    pub fn from_rows(params: &BallParams, rows: &[StepRow]) -> Self {
        let exact = exact_mass(params);
        let mut l2 = 0.0;
        for w in rows.windows(2) {
            let dt = w[1].t - w[0].t;
            l2 += 0.5 * dt * (w[0].mass_error.powi(2) + w[1].mass_error.powi(2));
        }
        let l2 = l2.sqrt();
        let steps = &rows[rows.len().min(1)..];
        let (contact, bounce) = turning_points(rows);
        let min_gap = rows
            .iter()
            .map(|r| (r.gap, r.t))
            .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
        let vol0 = std::f64::consts::PI * RADIUS * RADIUS;
        let min_volume_rel = rows
            .iter()
            .map(|r| (r.volume / vol0, r.t))
            .fold((f64::INFINITY, 0.0), |a, b| if b.0 < a.0 { b } else { a });
        let n = steps.len().max(1) as f64;
        BallResult {
            refinements: params.refinements,
            dt: params.dt,
            gravity: params.fsi.gravity,
            t: rows.last().map_or(0.0, |r| r.t),
            n_dofs: rows.last().map_or(0, |r| r.n_dofs),
            mass_error_l2: l2,
            mass_error_l2_rel: l2 / exact,
            mass_error_max_rel: rows
                .iter()
                .map(|r| r.mass_error.abs() / exact)
                .fold(0.0, f64::max),
            contact,
            first_contact: first_contact_time(rows, params.h_wall()),
            bounce,
            min_gap,
            min_volume_rel,
            mean_newton: steps
                .iter()
                .map(|r| r.newton_iterations as f64)
                .sum::<f64>()
                / n,
            max_newton: steps.iter().map(|r| r.newton_iterations).max().unwrap_or(0),
            n_split_steps: steps.iter().filter(|r| r.substeps > 1).count(),
            seconds_per_step: steps.iter().map(|r| r.seconds).sum::<f64>() / n,
            ..Default::default()
        }
    }
}

/// The exact solid mass `ρ̂_s π r²`.
pub fn exact_mass(params: &BallParams) -> f64 {
    params.fsi.rho_s * std::f64::consts::PI * RADIUS * RADIUS
}

/// The first minimum of `J_v` (contact) and the following maximum (bounce-off): the minimum
/// over the rows before `J_v` first turns positive, the maximum over the rows after it up to
/// where `J_v` turns negative again.
pub fn turning_points(rows: &[StepRow]) -> (Option<Extremum>, Option<Extremum>) {
    let n = rows.len();
    let first_up = rows
        .iter()
        .position(|r| r.jv > 0.0 && r.t > 0.0)
        .unwrap_or(n);
    let ic = (1..first_up.min(n)).min_by(|&a, &b| rows[a].jv.total_cmp(&rows[b].jv));
    let Some(ic) = ic else {
        return (None, None);
    };
    // The minimum must be a turning point, not the last row.
    let contact = (ic + 1 < n).then(|| refine_extremum(rows, ic));
    if first_up >= n {
        return (contact, None);
    }
    let down = (first_up..n).find(|&i| rows[i].jv < 0.0).unwrap_or(n);
    let ib = (first_up..down).max_by(|&a, &b| rows[a].jv.total_cmp(&rows[b].jv));
    let bounce = ib.filter(|&i| i + 1 < n).map(|i| refine_extremum(rows, i));
    (contact, bounce)
}

fn refine_extremum(rows: &[StepRow], i: usize) -> Extremum {
    let mut e = Extremum {
        t_sample: rows[i].t,
        jv_sample: rows[i].jv,
        t: rows[i].t,
        jv: rows[i].jv,
        vy_mean: rows[i].vy_mean,
    };
    if i >= 1 && i + 1 < rows.len() {
        let (t0, t1, t2) = (rows[i - 1].t, rows[i].t, rows[i + 1].t);
        let (y0, y1, y2) = (rows[i - 1].jv, rows[i].jv, rows[i + 1].jv);
        // Parabola through the three points (Newton form).
        let d01 = (y1 - y0) / (t1 - t0);
        let d12 = (y2 - y1) / (t2 - t1);
        let a = (d12 - d01) / (t2 - t0);
        if a.abs() > 1e-300 {
            let tv = 0.5 * (t0 + t1) - d01 / (2.0 * a);
            if tv >= t0 && tv <= t2 {
                e.t = tv;
                e.jv = y0 + d01 * (tv - t0) + a * (tv - t0) * (tv - t1);
            }
        }
    }
    e
}

/// The coarse mesh: four unit squares on `(-1, 1)²`.
pub fn coarse_mesh() -> Arc<coarse::CoarseMesh> {
    Arc::new(coarse::rectangle([-1.0, -1.0], [1.0, 1.0], 2, 2).expect("the container is valid"))
}

fn yes() -> bool {
    true
}

/// Constraints: hanging nodes; `v = 0` and (if `fix_u`) `u = 0` on the bottom (see the module
/// docs).
pub fn constraints(dofs: &DofHandler, fix_u: bool) -> AffineConstraints {
    constraints_with(dofs, fix_u, false)
}

/// The fields fixed to 0 on the bottom: `v_y`, `v_x` unless `free_slip`
/// ([`BallParams::bottom_free_slip`], a diagnostic), `u` if `fix_u`.
pub fn bottom_fields(fix_u: bool, free_slip: bool) -> Vec<usize> {
    let mut f = if free_slip { vec![VY] } else { vec![VX, VY] };
    if fix_u {
        f.extend([UX, UY]);
    }
    f
}

/// [`constraints`] with the bottom's `v_x` left free if `free_slip`
/// ([`BallParams::bottom_free_slip`]).
pub fn constraints_with(dofs: &DofHandler, fix_u: bool, free_slip: bool) -> AffineConstraints {
    let mut c = AffineConstraints::hanging_nodes(dofs);
    for f in bottom_fields(fix_u, free_slip) {
        c.add_dirichlet(dofs, &[ids::BOTTOM], f, |_| 0.0);
    }
    c.close();
    c
}

/// The nodal old solution transferred along `T_n^{-1}` and the frame velocity, as per-patch
/// coefficient arrays for [`TimeTerms`].
///
/// `Û_i = U^{n−1}(x_i − u^n_i + u^{n−1}_i)` (evaluated on the mesh of `x_old`, the point clamped
/// to `Ω̄`), `w_i = (u^n_i − u^{n−1}_i)/k`.
pub fn transferred_old(
    dofs: &DofHandler,
    locator: &PointLocator,
    x_old: &[f64],
    x: &[f64],
    k: f64,
) -> TimeTerms {
    let flat = transferred_old_nodal(dofs, locator, x_old, x);
    time_terms_from_nodal(dofs, &flat, x_old, x, k)
}

/// The [`TimeTerms`] of the transferred nodal vector `flat` (the old values) with the frame
/// velocity `(u^n − u^{n−1}) / k` at the nodes.
fn time_terms_from_nodal(
    dofs: &DofHandler,
    flat: &[f64],
    x_old: &[f64],
    x: &[f64],
    k: f64,
) -> TimeTerms {
    let old = FullyEulerian::local_coefficients(dofs, flat);
    let nf = dofs.n_fields();
    let frame: Vec<[f64; 18]> = (0..dofs.n_patches())
        .map(|p| {
            let nodes = dofs.patch_nodes(p);
            let mut w = [0.0; 18];
            for kk in 0..N_NODES {
                let n = nodes[kk];
                w[kk] = (x[n * nf + UX] - x_old[n * nf + UX]) / k;
                w[9 + kk] = (x[n * nf + UY] - x_old[n * nf + UY]) / k;
            }
            w
        })
        .collect();
    TimeTerms {
        k,
        old: Arc::new(old),
        frame_velocity: Some(Arc::new(frame)),
        old_derivative: None,
    }
}

/// The transfer `t` (with its derivative, [`transferred_old_with_derivative`] at the state
/// whose local deformations are `u_star`) continued linearly to the state `x`:
/// `Û = Û* + ∂Û/∂u^n (u − u*)` per node and the frame velocity `w = w* + (u − u*)/k`, the
/// derivative kept ([`BallParams::linearized_transfer`]).
pub fn linearized_transfer(
    t: &TimeTerms,
    dofs: &DofHandler,
    u_star: &[[f64; 18]],
    x: &[f64],
) -> TimeTerms {
    let d = t
        .old_derivative
        .as_ref()
        .expect("a transfer with its derivative");
    let u = FullyEulerian::local_deformations(dofs, x);
    let mut old = t.old.as_ref().clone();
    let mut frame = t.frame_velocity.as_ref().map(|w| w.as_ref().clone());
    for p in 0..old.len() {
        let du: [f64; 18] = std::array::from_fn(|j| u[p][j] - u_star[p][j]);
        for c in 0..45 {
            let kk = c % 9;
            old[p][c] += d[p][c][0] * du[kk] + d[p][c][1] * du[9 + kk];
        }
        if let Some(w) = frame.as_mut() {
            for j in 0..18 {
                w[p][j] += du[j] / t.k;
            }
        }
    }
    TimeTerms {
        k: t.k,
        old: Arc::new(old),
        frame_velocity: frame.map(Arc::new),
        old_derivative: t.old_derivative.clone(),
    }
}

/// [`transferred_old`] with its derivative ([`TimeTerms::old_derivative`], for
/// [`BallParams::newton_transfer`]'s Jacobian): per patch and local coefficient
/// `field * 9 + node`, `∂Û_i/∂u^n_i = −∇U^{n−1}(y_i)` at the node's transferred point (zero in
/// a direction in which `y_i` was clamped to `Ω̄`, or outside the mesh).
pub fn transferred_old_with_derivative(
    dofs: &DofHandler,
    locator: &PointLocator,
    x_old: &[f64],
    x: &[f64],
    k: f64,
) -> TimeTerms {
    let (flat, grads) = transfer_nodes(dofs, locator, x_old, x, true);
    let grads = grads.expect("gradients requested");
    let mut t = time_terms_from_nodal(dofs, &flat, x_old, x, k);
    let per_patch = (0..dofs.n_patches())
        .map(|p| {
            let nodes = dofs.patch_nodes(p);
            let mut d = [[0.0; 2]; 45];
            for f in 0..N_FIELDS {
                for kk in 0..N_NODES {
                    d[f * 9 + kk] = grads[nodes[kk]][f];
                }
            }
            d
        })
        .collect();
    t.old_derivative = Some(Arc::new(per_patch));
    t
}

/// The transfer of [`BallParams::moved_node_transfer`]: [`transferred_old`] on the locally
/// modified patches' own nodes — each node at its position in the new frozen domain (moved
/// onto the interface on `new_mod`'s resolved patches), the old solution evaluated by the old
/// state's own functions (P1 on `old_mod`'s patches, Q1 elsewhere) both for `u^{n−1}(x_i)` in
/// the IPS map and at the transferred point (`transferred_old_modified_parts`).
pub fn transferred_old_modified(
    dofs: &DofHandler,
    locator: &PointLocator,
    x_old: &[f64],
    x: &[f64],
    k: f64,
    new_mod: &[Option<crate::ips::modified::ModifiedPatch>],
    old_mod: &[Option<crate::ips::modified::ModifiedPatch>],
) -> TimeTerms {
    let (flat, old_at_nodes) =
        transferred_old_modified_parts(dofs, locator, x_old, x, new_mod, old_mod);
    time_terms_from_nodal(dofs, &flat, &old_at_nodes, x, k)
}

/// The nodal vector `Û_i = U^{n−1}(x_i − u^n_i + u^{n−1}_i)` of [`transferred_old`].
pub fn transferred_old_nodal(
    dofs: &DofHandler,
    locator: &PointLocator,
    x_old: &[f64],
    x: &[f64],
) -> Vec<f64> {
    transfer_nodes(dofs, locator, x_old, x, false).0
}

/// `Û_i = U^{n−1}(y_i)`, `y_i = x_i − u^n_i + u^{n−1}_i` clamped to `Ω̄` (the old nodal values
/// where `y_i` is outside the mesh), and with `grads` also `∂Û_i/∂u^n_i = −∇U^{n−1}(y_i)` per
/// field (zero in a clamped direction): one point location per node for both.
fn transfer_nodes(
    dofs: &DofHandler,
    locator: &PointLocator,
    x_old: &[f64],
    x: &[f64],
    grads: bool,
) -> (Vec<f64>, Option<Vec<[[f64; 2]; N_FIELDS]>>) {
    let nf = dofs.n_fields();
    let n_nodes = dofs.n_nodes();
    let nodal: Vec<([f64; N_FIELDS], [[f64; 2]; N_FIELDS])> = (0..n_nodes)
        .into_par_iter()
        .map(|i| {
            let p = dofs.node_point(i);
            let raw = [
                p[0] - x[i * nf + UX] + x_old[i * nf + UX],
                p[1] - x[i * nf + UY] + x_old[i * nf + UY],
            ];
            let y = raw.map(|c| c.clamp(-1.0, 1.0));
            let mut out = [0.0; N_FIELDS];
            let mut g = [[0.0; 2]; N_FIELDS];
            match locator.locate(y) {
                Some(loc) => {
                    locator.evaluate_into(x_old, &loc, &mut out);
                    if grads {
                        locator.gradient_into(x_old, &loc, &mut g);
                        for gf in g.iter_mut() {
                            for d in 0..2 {
                                gf[d] = if raw[d] == y[d] { -gf[d] } else { 0.0 };
                            }
                        }
                    }
                }
                None => out.copy_from_slice(&x_old[i * nf..i * nf + N_FIELDS]),
            }
            (out, g)
        })
        .collect();
    let mut flat = vec![0.0; n_nodes * nf];
    for (i, (v, _)) in nodal.iter().enumerate() {
        flat[i * nf..i * nf + N_FIELDS].copy_from_slice(v);
    }
    let g = grads.then(|| nodal.into_iter().map(|(_, g)| g).collect());
    (flat, g)
}

/// The old solution `U^{n−1}` evaluated at the point `y` as the old state represents it: by the
/// P1 functions of the old state's modified patch (`old_mod`) if `y` lies in one of its
/// triangles, by Q1 otherwise; `false` (and `out` untouched) outside the mesh.
fn old_value_at(
    dofs: &DofHandler,
    locator: &PointLocator,
    x_old: &[f64],
    old_mod: &[Option<crate::ips::modified::ModifiedPatch>],
    y: [f64; 2],
    out: &mut [f64],
) -> bool {
    let nf = dofs.n_fields();
    let Some(loc) = locator.locate(y) else {
        return false;
    };
    if let Some(m) = &old_mod[loc.patch] {
        let nodes = dofs.patch_nodes(loc.patch);
        for t in &m.triangles {
            let [a, b, c] = t.nodes.map(|k| m.nodes[k]);
            let det = (b[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (b[1] - a[1]);
            let l1 = ((y[0] - a[0]) * (c[1] - a[1]) - (c[0] - a[0]) * (y[1] - a[1])) / det;
            let l2 = ((b[0] - a[0]) * (y[1] - a[1]) - (y[0] - a[0]) * (b[1] - a[1])) / det;
            let l0 = 1.0 - l1 - l2;
            if l0 >= -1e-12 && l1 >= -1e-12 && l2 >= -1e-12 {
                for (f, o) in out.iter_mut().enumerate() {
                    *o = [l0, l1, l2]
                        .iter()
                        .zip(t.nodes)
                        .map(|(l, k)| l * x_old[nodes[k] * nf + f])
                        .sum();
                }
                return true;
            }
        }
    }
    locator.evaluate_into(x_old, &loc, out);
    true
}

/// The node positions of a frozen domain: every node at its grid point, the nodes the modified
/// patches moved at their moved positions (unmoved nodes of a modified patch are at their grid
/// point, so the result does not depend on which patch sets a shared node).
fn node_positions(
    dofs: &DofHandler,
    patches: &[Option<crate::ips::modified::ModifiedPatch>],
) -> Vec<[f64; 2]> {
    let mut pos: Vec<[f64; 2]> = (0..dofs.n_nodes()).map(|i| dofs.node_point(i)).collect();
    for (p, m) in patches.iter().enumerate() {
        if let Some(m) = m {
            let nodes = dofs.patch_nodes(p);
            for k in (0..N_NODES).filter(|&k| m.moved[k]) {
                pos[nodes[k]] = m.nodes[k];
            }
        }
    }
    pos
}

/// [`BallParams::refreeze_transfer`]: the state `x`, frozen on the modified patches `old_mod`,
/// moved onto the patches `new_mod` — every node whose position differs between the two gets
/// the values of `x` at its new position, evaluated by `old_mod`'s functions
/// ([`old_value_at`]). Returns how many nodes changed position.
fn refreeze_values(
    dofs: &DofHandler,
    locator: &PointLocator,
    x: &mut [f64],
    new_mod: &[Option<crate::ips::modified::ModifiedPatch>],
    old_mod: &[Option<crate::ips::modified::ModifiedPatch>],
) -> usize {
    let nf = dofs.n_fields();
    let (new_pos, old_pos) = (node_positions(dofs, new_mod), node_positions(dofs, old_mod));
    let changed: Vec<(usize, [f64; N_FIELDS])> = (0..dofs.n_nodes())
        .into_par_iter()
        .filter(|&i| new_pos[i] != old_pos[i])
        .filter_map(|i| {
            let mut out = [0.0; N_FIELDS];
            old_value_at(dofs, locator, x, old_mod, new_pos[i], &mut out).then_some((i, out))
        })
        .collect();
    for (i, v) in &changed {
        x[i * nf..i * nf + N_FIELDS].copy_from_slice(v);
    }
    changed.len()
}

/// The nodal vector `Û` of [`transferred_old_modified`] and the old solution at the node
/// positions themselves: `(Û, U^{n−1}(x_i))` with `x_i` the node's position in the new frozen domain (moved onto the
/// interface on `new_mod`'s patches) and `Û_i = U^{n−1}(x_i − u^n_i + u^{n−1}(x_i))`, every
/// old value evaluated by [`old_value_at`] (the old state's own functions), so that the
/// transfer and the frame velocity `(u^n_i − u^{n−1}(x_i))/k` refer to the same point.
fn transferred_old_modified_parts(
    dofs: &DofHandler,
    locator: &PointLocator,
    x_old: &[f64],
    x: &[f64],
    new_mod: &[Option<crate::ips::modified::ModifiedPatch>],
    old_mod: &[Option<crate::ips::modified::ModifiedPatch>],
) -> (Vec<f64>, Vec<f64>) {
    let nf = dofs.n_fields();
    let n_nodes = dofs.n_nodes();
    let pos = node_positions(dofs, new_mod);
    let mut flat = vec![0.0; n_nodes * nf];
    let mut at_node = x_old.to_vec();
    for i in 0..n_nodes {
        let p = pos[i];
        let here = &mut at_node[i * nf..i * nf + N_FIELDS];
        if !old_value_at(dofs, locator, x_old, old_mod, p, here) {
            here.copy_from_slice(&x_old[i * nf..i * nf + N_FIELDS]);
        }
        let y = [
            (p[0] - x[i * nf + UX] + here[UX]).clamp(-1.0, 1.0),
            (p[1] - x[i * nf + UY] + here[UY]).clamp(-1.0, 1.0),
        ];
        let out = &mut flat[i * nf..i * nf + N_FIELDS];
        if !old_value_at(dofs, locator, x_old, old_mod, y, out) {
            out.copy_from_slice(&x_old[i * nf..i * nf + N_FIELDS]);
        }
    }
    (flat, at_node)
}

/// One backward-Euler step as a nonlinear system: the residual at `x` is the kernel's with the
/// old solution transferred along the IPS map of `x` itself (recomputed at every evaluation),
/// the Jacobian the kernel's with that transfer (and the affiliation) frozen.
pub struct StepSystem<'a> {
    /// Assembler of the mesh of the step.
    pub assembler: &'a Assembler<'a>,
    /// Point location on the mesh of the step (the old solution lives there).
    pub locator: &'a PointLocator<'a>,
    /// The kernel without time terms (its parameters and solid).
    pub kernel: &'a FullyEulerian,
    /// `U^{n−1}`.
    pub x_old: &'a [f64],
    /// Step size.
    pub k: f64,
    /// Homogeneous constraints of the updates.
    pub constraints: AffineConstraints,
    /// If set, the transfer is this one (computed from the geometric iterate) instead of the
    /// Newton iterate's: the system is then smooth with an exact Jacobian.
    pub fixed_transfer: Option<TimeTerms>,
    /// The explicit part of a θ-scheme ([`BallParams::theta`] < 1): `(1 − θ)` times the
    /// dynamic terms at the transferred old solution on the frozen domain (assembled once per
    /// geometric iteration), added to the residual.
    pub explicit: Option<Vec<f64>>,
    /// If set ([`BallParams::linearized_transfer`]), [`Self::fixed_transfer`] (with its
    /// derivative) is continued linearly from the state with these local deformations to the
    /// iterate ([`linearized_transfer`]).
    pub linearized_at: Option<Arc<Vec<[f64; 18]>>>,
    /// If set ([`BallParams::newton_geometry`]), the kernel's modified patches are re-shaped
    /// at every evaluated iterate (`FullyEulerian::reshape` of its wall affiliation with these
    /// parameters; the configuration stays the frozen one).
    pub refreeze: Option<&'a BallParams>,
}

impl StepSystem<'_> {
    fn add_explicit(&self, r: &mut [f64]) {
        if let Some(e) = &self.explicit {
            for (ri, ei) in r.iter_mut().zip(e) {
                *ri += ei;
            }
        }
    }

    /// The kernel with the time terms at `x`: the fixed transfer, or the one of `x` itself
    /// (with its derivative for a Jacobian, `with_derivative`).
    fn kernel_at(&self, x: &[f64], with_derivative: bool) -> FullyEulerian {
        let mut kernel = self.kernel.clone();
        if let Some(params) = self.refreeze {
            let dofs = self.assembler.dofs();
            kernel.reshape(dofs, &wall_affiliation(params, dofs, x));
        }
        if let Some(t) = &self.fixed_transfer {
            kernel.time = Some(match &self.linearized_at {
                Some(u_star) => linearized_transfer(t, self.assembler.dofs(), u_star, x),
                None => t.clone(),
            });
            return kernel;
        }
        let dofs = self.assembler.dofs();
        kernel.time = Some(if with_derivative {
            transferred_old_with_derivative(dofs, self.locator, self.x_old, x, self.k)
        } else {
            transferred_old(dofs, self.locator, self.x_old, x, self.k)
        });
        kernel
    }
}

impl NonlinearSystem for StepSystem<'_> {
    fn residual(&self, x: &[f64], r: &mut [f64]) -> Result<()> {
        let kernel = self.kernel_at(x, false);
        self.assembler
            .assemble_vector(&kernel, &self.constraints, Some(x), r, false);
        self.add_explicit(r);
        Ok(())
    }
    fn jacobian(&self, x: &[f64], a: &mut SparseMatrix, r: &mut [f64]) -> Result<()> {
        let kernel = self.kernel_at(x, true);
        self.assembler
            .assemble_system(&kernel, &self.constraints, Some(x), a, r, false);
        self.add_explicit(r);
        Ok(())
    }
    fn update_constraints(&self) -> &AffineConstraints {
        &self.constraints
    }
    fn new_matrix(&self) -> SparseMatrix {
        self.assembler.new_matrix()
    }
}

pub use crate::solver::scaled::ScaledSolver;

static NEXT_GENERATION: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);

/// A factorized Jacobian with what it belongs to (step size, mesh). The solver object is kept
/// when the factorization is dropped (`valid = false`), so that the multifrontal LU reuses its
/// symbolic analysis (ordering and fronts) for the next Jacobian of the same pattern.
pub struct Factorization {
    solver: Box<dyn crate::solver::direct::LinearSolver>,
    k: f64,
    generation: usize,
    valid: bool,
    /// The factors are faer's LU after the multifrontal LU failed on this matrix
    /// ([`factorize_with_fallback`]); the next Jacobian goes back to the multifrontal LU.
    fallback: bool,
}

impl Factorization {
    fn is_valid(lu: &Option<Factorization>) -> bool {
        lu.as_ref().is_some_and(|f| f.valid)
    }
    fn invalidate(lu: &mut Option<Factorization>) {
        if let Some(f) = lu.as_mut() {
            f.valid = false;
        }
    }
}

/// A new linear solver for the step Jacobians: the multifrontal LU under nested dissection
/// ([`BallParams::multifrontal`]) or faer's LU (COLAMD) of the equilibrated matrix.
fn new_linear_solver(multifrontal: bool) -> Box<dyn crate::solver::direct::LinearSolver> {
    if multifrontal {
        Box::new(crate::solver::multifrontal::MultifrontalSolver::new())
    } else {
        Box::new(ScaledSolver::new(DirectSolver::new()))
    }
}

/// Factorizes `a` with `solver`; if that is the multifrontal LU and it fails (static pivoting
/// with iterative refinement has no delayed pivots, so a nearly singular front at the contact can
/// defeat it: measured in three runs near the wall, γ_s = 5 on h = 2^-5 at t = 0.99, k = 0.005 at
/// t = 0.905, h = 2^-6 at t = 0.68, refined residuals 1.7e-10 … 3.2e-10 against the bound 1e-10),
/// factorizes `a` again with faer's LU (COLAMD, partial pivoting) of the
/// equilibrated matrix and returns that solver instead. Returns the solver and whether it is
/// the fallback. The first error is returned if the fallback fails too.
fn factorize_with_fallback(
    mut solver: Box<dyn crate::solver::direct::LinearSolver>,
    a: &SparseMatrix,
    multifrontal: bool,
) -> Result<(Box<dyn crate::solver::direct::LinearSolver>, bool)> {
    match solver.factorize(a) {
        Ok(()) => Ok((solver, false)),
        Err(e) if multifrontal => {
            let mut alt = new_linear_solver(false);
            match alt.factorize(a) {
                Ok(()) => {
                    eprintln!(
                        "ball: the multifrontal LU failed ({e}); factorized with faer's LU instead"
                    );
                    Ok((alt, true))
                }
                Err(_) => Err(e),
            }
        }
        Err(e) => Err(e),
    }
}

fn l2(v: &[f64]) -> f64 {
    v.iter().map(|a| a * a).sum::<f64>().sqrt()
}

/// Adds to a linear solver error that names a zero column (`"… column N …"`) the node, field,
/// position, deformation `u` and initial point `x − u` of that column, so that a singular
/// Jacobian says where it is singular. Other errors are returned unchanged.
fn locate_singular_column(e: Error, dofs: &DofHandler, x: &[f64]) -> Error {
    let Error::LinearSolver { solver, reason } = e else {
        return e;
    };
    let nf = dofs.n_fields();
    let Some(col) = reason
        .split("column ")
        .nth(1)
        .and_then(|t| t.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|t| t.parse::<usize>().ok())
        .filter(|&c| c / nf < dofs.n_nodes())
    else {
        return Error::LinearSolver { solver, reason };
    };
    let node = col / nf;
    let p = dofs.node_point(node);
    let u = [x[node * nf + UX], x[node * nf + UY]];
    let xi = initial_point(p, u);
    Error::LinearSolver {
        solver,
        reason: format!(
            "{reason} (node {node} at ({:.5}, {:.5}), field {}, u = ({:.3e}, {:.3e}), \
             initial point ({:.5}, {:.5}))",
            p[0],
            p[1],
            col % nf,
            u[0],
            u[1],
            xi[0],
            xi[1]
        ),
    }
}

/// Newton's method with the Jacobian kept as long as it contracts well (a chord / Shamanskii
/// iteration across iterations *and* time steps): the factorization in `lu` is reused while
/// each iteration reduces `‖R‖` by at least 30 %; otherwise it is recomputed at the current
/// iterate. A step that does not reduce `‖R‖` is first retried with a fresh Jacobian, then
/// halved (`max_backtracks` times). Stops at `‖R‖ ≤ max(tol, settings.abs_tol, rel_tol ‖R_0‖)`.
///
/// Why: the LU factorization costs 10–20 residual evaluations here (the monolithic matrix of
/// 5 fields fills in), while the Jacobian changes little over a step (the interface moves by
/// a fraction of a cell).
///
/// A failed factorization's error names the node, field, position, `u` and initial point of
/// the zero column the LU reports ([`locate_singular_column`]).
///
/// Returns `(iterations, final residual)`.
///
/// # Errors
/// [`Error::NewtonFailed`] with the residual history (iteration limit, no decrease at the
/// smallest damping, non-finite residual); linear solver errors.
fn chord_newton(
    sys: &StepSystem,
    x: &mut [f64],
    lu: &mut Option<Factorization>,
    key: (f64, usize),
    settings: &NewtonSettings,
    tol: f64,
    multifrontal: bool,
    refactor_rate: f64,
) -> Result<(usize, f64)> {
    let n = x.len();
    let mut r = vec![0.0; n];
    let mut r_trial = vec![0.0; n];
    let mut trial = vec![0.0; n];
    sys.residual(x, &mut r)?;
    let mut res = l2(&r);
    let tol = tol.max(settings.abs_tol).max(settings.rel_tol * res);
    let mut history = vec![res];
    if settings.verbose {
        let dofs = sys.assembler.dofs();
        let nf = dofs.n_fields();
        let mut norms = [0.0f64; N_FIELDS];
        let (mut imax, mut vmax) = (0, 0.0f64);
        for (i, v) in r.iter().enumerate() {
            norms[i % nf] += v * v;
            if v.abs() > vmax {
                (imax, vmax) = (i, v.abs());
            }
        }
        let node = imax / nf;
        eprintln!(
            "  residual per field (v_x v_y p u_x u_y): {}, max {vmax:.2e} field {} at {:?}, u there {:?}",
            norms.map(f64::sqrt).iter().map(|v| format!("{v:.2e}")).collect::<Vec<_>>().join(" "),
            imax % nf,
            dofs.node_point(node),
            [x[node * nf + UX], x[node * nf + UY]]
        );
        solid_triangle_stretches(sys, x, "start");
    }
    let mut fresh = false;
    // A multifrontal solve failed: factorize the next Jacobian with faer's LU.
    let mut faer_next = false;
    let mut n_lu = 0usize;
    let fail = |history: &[f64], its: usize, reason: String| Error::NewtonFailed {
        iterations: its,
        reason,
        history: history.to_vec(),
    };
    let mut its = 0usize;
    let mut matrix: Option<SparseMatrix> = None;
    loop {
        if !res.is_finite() {
            return Err(fail(&history, its, "residual is not finite".into()));
        }
        if res <= tol {
            if settings.verbose {
                eprintln!("  Newton: {its} iterations, {n_lu} LU, |R| {:.2e}", res);
            }
            return Ok((its, res));
        }
        if its >= settings.max_iterations {
            return Err(fail(
                &history,
                its,
                format!(
                    "no convergence within {} iterations (tolerance {tol:.3e})",
                    settings.max_iterations
                ),
            ));
        }
        if !Factorization::is_valid(lu) {
            let a = matrix.get_or_insert_with(|| sys.new_matrix());
            sys.jacobian(x, a, &mut r)?;
            let use_multifrontal = multifrontal && !std::mem::take(&mut faer_next);
            let solver = match lu.take() {
                Some(f) if !f.fallback && use_multifrontal => f.solver,
                _ => new_linear_solver(use_multifrontal),
            };
            let t_lu = Instant::now();
            let (solver, fallback) = match factorize_with_fallback(solver, a, use_multifrontal) {
                Ok((s, fallback)) => (s, fallback || (multifrontal && !use_multifrontal)),
                Err(e) => return Err(locate_singular_column(e, sys.assembler.dofs(), x)),
            };
            if settings.verbose {
                eprintln!(
                    "  LU ({}): {:.2} s",
                    solver.name(),
                    t_lu.elapsed().as_secs_f64()
                );
            }
            *lu = Some(Factorization {
                solver,
                k: key.0,
                generation: key.1,
                valid: true,
                fallback,
            });
            fresh = true;
            n_lu += 1;
        }
        let f = lu.as_ref().expect("factorized above");
        let mut dx: Vec<f64> = r.iter().map(|v| -v).collect();
        if let Err(e) = f.solver.solve_in_place(&mut dx) {
            if !multifrontal || f.fallback {
                return Err(e);
            }
            // The multifrontal solve's iterative refinement failed: faer's LU of the Jacobian
            // at the current iterate (`factorize_with_fallback`), then the same iteration again.
            eprintln!("ball: a multifrontal solve failed ({e}); refactorizing with faer's LU");
            faer_next = true;
            Factorization::invalidate(lu);
            continue;
        }
        sys.update_constraints().distribute(&mut dx);
        let mut lambda = 1.0f64;
        let mut accepted = None;
        // Rejected trials: how many had a non-finite residual (an inverted solid point) and
        // the smallest finite trial residual.
        let (mut n_nonfinite, mut n_tried, mut best_rejected) = (0usize, 0usize, f64::INFINITY);
        for _ in 0..=settings.max_backtracks {
            for i in 0..n {
                trial[i] = x[i] + lambda * dx[i];
            }
            sys.residual(&trial, &mut r_trial)?;
            let rt = l2(&r_trial);
            if rt.is_finite() && rt < res {
                accepted = Some(rt);
                break;
            }
            n_tried += 1;
            if rt.is_finite() {
                best_rejected = best_rejected.min(rt);
            } else {
                n_nonfinite += 1;
            }
            if !fresh {
                break;
            }
            lambda *= 0.5;
        }
        its += 1;
        match accepted {
            Some(rt) => {
                if settings.verbose {
                    eprintln!(
                        "  newton {its:2}: |R| {res:.3e} -> {rt:.3e} (step {lambda}, {} Jacobian)",
                        if fresh { "fresh" } else { "old" }
                    );
                }
                x.copy_from_slice(&trial);
                std::mem::swap(&mut r, &mut r_trial);
                if rt > refactor_rate * res {
                    Factorization::invalidate(lu);
                }
                fresh = false;
                res = rt;
                history.push(res);
            }
            None if !fresh => {
                // The old Jacobian does not give a decrease: refactorize here and retry.
                Factorization::invalidate(lu);
            }
            None => {
                if settings.verbose {
                    modified_patches_at_largest_update(sys, &dx);
                    if let Some(a) = matrix.as_ref() {
                        linear_solve_at_largest_update(sys, a, f.solver.as_ref(), &r, &dx);
                    }
                    solid_triangle_stretches(sys, x, "iterate");
                    let smallest: Vec<f64> = (0..n).map(|i| x[i] + 2.0 * lambda * dx[i]).collect();
                    solid_triangle_stretches(
                        sys,
                        &smallest,
                        &format!("trial {:.1e}", 2.0 * lambda),
                    );
                }
                return Err(fail(
                    &history,
                    its,
                    format!(
                        "no decrease of the residual with a fresh Jacobian down to damping \
                         {lambda:.1e} ({n_nonfinite} of {n_tried} trial residuals not finite, \
                         i.e. a solid point inverted; smallest finite trial residual \
                         {best_rejected:.3e} against {res:.3e}; {})",
                        largest_update(sys.assembler.dofs(), &dx)
                    ),
                ));
            }
        }
    }
}

/// The entry of `dx` largest in magnitude: `(index, |value|)`.
fn largest_entry(dx: &[f64]) -> (usize, f64) {
    dx.iter().enumerate().fold(
        (0, 0.0f64),
        |(j, m), (i, v)| if v.abs() > m { (i, v.abs()) } else { (j, m) },
    )
}

/// Where a Newton update is largest: `|dx|_max`, its field and node (for failure messages).
fn largest_update(dofs: &DofHandler, dx: &[f64]) -> String {
    let (i, v) = largest_entry(dx);
    let nf = dofs.n_fields();
    format!(
        "|dx|_max {v:.3e} in {} at {:?}",
        FIELD_NAMES[i % nf],
        dofs.node_point(i / nf)
    )
}

/// Diagnostic (`--verbose`, after a failed line search): the frozen modified patches around
/// the node of the largest update — per patch whether it resolves the interface, whether the
/// node moved, and the areas of its triangles at the node by phase.
fn modified_patches_at_largest_update(sys: &StepSystem, dx: &[f64]) {
    let dofs = sys.assembler.dofs();
    let i = largest_entry(dx).0 / dofs.n_fields();
    let Some(mp) = sys.kernel.modified_patches.as_ref() else {
        eprintln!("  node {:?}: no modified patches", dofs.node_point(i));
        return;
    };
    for p in 0..dofs.n_patches() {
        let Some(k) = dofs.patch_nodes(p).iter().position(|&n| n == i) else {
            continue;
        };
        match &mp[p] {
            None => eprintln!("  node {:?}: patch {p} not modified", dofs.node_point(i)),
            Some(m) => {
                let (mut solid, mut fluid) = (0.0, 0.0);
                for t in m.triangles.iter().filter(|t| t.nodes.contains(&k)) {
                    let a = crate::ips::modified::triangle_area(t.nodes.map(|l| m.nodes[l]));
                    if t.solid {
                        solid += a;
                    } else {
                        fluid += a;
                    }
                }
                eprintln!(
                    "  node {:?}: patch {p} resolved {} local {k} moved {} at {:?}; its triangles: solid area {solid:.3e}, fluid area {fluid:.3e}",
                    dofs.node_point(i),
                    m.resolved,
                    m.moved[k],
                    m.nodes[k]
                );
            }
        }
    }
}

/// Diagnostic (`--verbose`, after a failed line search): how well the Newton update solves its
/// linear system (`‖J dx + R‖ / ‖R‖`, solved again), the update's largest entries per field
/// with their nodes, and the Jacobian's row and column at the largest entry's dof (their
/// largest entries), to tell a nearly singular Jacobian from an inaccurate factorization.
fn linear_solve_at_largest_update(
    sys: &StepSystem,
    a: &SparseMatrix,
    solver: &dyn crate::solver::direct::LinearSolver,
    r: &[f64],
    dx: &[f64],
) {
    let dofs = sys.assembler.dofs();
    let nf = dofs.n_fields();
    let name = |j: usize| format!("{} at {:?}", FIELD_NAMES[j % nf], dofs.node_point(j / nf));
    let mut z: Vec<f64> = r.iter().map(|v| -v).collect();
    if solver.solve_in_place(&mut z).is_ok() {
        let mut q = vec![0.0; r.len()];
        a.matvec_into(&z, &mut q);
        let lin: f64 = q.iter().zip(r).map(|(qi, ri)| (qi + ri) * (qi + ri)).sum();
        eprintln!(
            "  linear solve ({}): |J dx + R| / |R| = {:.3e}",
            solver.name(),
            lin.sqrt() / l2(r)
        );
    }
    // The indices of the `n` largest nonzero entries of `v` among those `keep` accepts.
    let top = |v: &[f64], n: usize, keep: &dyn Fn(usize) -> bool| {
        let mut idx: Vec<usize> = (0..v.len()).filter(|&j| v[j] != 0.0 && keep(j)).collect();
        idx.sort_by(|&i, &j| v[j].abs().total_cmp(&v[i].abs()));
        idx.truncate(n);
        idx
    };
    for f in 0..nf {
        for j in top(dx, 4, &|j| j % nf == f) {
            eprintln!("  dx {:+.3e} {}", dx[j], name(j));
        }
    }
    let i = largest_entry(dx).0;
    let (cols, vals) = {
        let pat = a.pattern();
        let (lo, hi) = (pat.row_ptr()[i], pat.row_ptr()[i + 1]);
        (&pat.col_idx()[lo..hi], &a.values()[lo..hi])
    };
    let mut row = vec![0.0; r.len()];
    for (&c, &v) in cols.iter().zip(vals) {
        row[c] = v;
    }
    let mut e = vec![0.0; r.len()];
    e[i] = 1.0;
    let mut col = vec![0.0; r.len()];
    a.matvec_transpose_into(&e, &mut col);
    eprintln!(
        "  Jacobian at {}: diagonal {:.3e}, |row| {:.3e}, |column| {:.3e}, R there {:.3e}",
        name(i),
        a.get(i, i),
        l2(&row),
        l2(&col),
        r[i]
    );
    for j in top(&row, 8, &|_| true) {
        eprintln!("    row    {:+.3e} {}", row[j], name(j));
    }
    for j in top(&col, 8, &|_| true) {
        eprintln!("    column {:+.3e} {}", col[j], name(j));
    }
}

/// The smallest principal stretch of the deformation whose inverse is `F = I − ∇u`:
/// `1 / σ_max(F)`.
fn smallest_stretch(grad_u: &Matrix2<f64>) -> f64 {
    1.0 / (Matrix2::identity() - grad_u).singular_values().max()
}

/// Diagnostic (`--verbose`, after a failed line search): the smallest principal stretch of
/// `I − ∇u` on the solid P1 triangles of the frozen resolved modified patches at the state `x`,
/// the triangle's vertices, and how many of these triangles are inverted (`J ≤ 0`) or compressed beyond
/// St. Venant–Kirchhoff's limit stretch `1/√3` (where its tangent stiffness changes sign).
fn solid_triangle_stretches(sys: &StepSystem, x: &[f64], label: &str) {
    let Some(mp) = sys.kernel.modified_patches.as_ref() else {
        return;
    };
    let dofs = sys.assembler.dofs();
    let nf = dofs.n_fields();
    let (mut n, mut inverted, mut below) = (0usize, 0usize, 0usize);
    let mut smallest = (f64::INFINITY, [[0.0; 2]; 3]);
    for (p, m) in mp.iter().enumerate() {
        let Some(m) = m.as_ref().filter(|m| m.resolved) else {
            continue;
        };
        let nodes = dofs.patch_nodes(p);
        for t in m.triangles.iter().filter(|t| t.solid) {
            let pts = t.nodes.map(|k| m.nodes[k]);
            let grads = crate::ips::modified::barycentric_gradients(pts);
            let mut gu = Matrix2::zeros();
            for (l, &k) in t.nodes.iter().enumerate() {
                for a in 0..2 {
                    for b in 0..2 {
                        gu[(a, b)] += x[nodes[k] * nf + UX + a] * grads[l][b];
                    }
                }
            }
            n += 1;
            if !(jacobian_det(&gu) > 0.0) {
                inverted += 1;
                continue;
            }
            let stretch = smallest_stretch(&gu);
            if stretch < 1.0 / 3f64.sqrt() {
                below += 1;
            }
            if stretch < smallest.0 {
                smallest = (stretch, pts);
            }
        }
    }
    eprintln!(
        "  {label}: {n} solid triangles on resolved patches, {inverted} inverted, {below} with \
         stretch < 1/√3, smallest stretch {:.3} on the triangle {:?}",
        smallest.0, smallest.1
    );
}

/// The fields of the natural monotonicity test: `v` and `u`.
pub const STEP_MASK: [bool; N_FIELDS] = [true, true, false, true, true];

/// The state of a run: mesh, dofs, constraints, the current and the previous solution.
pub struct BallState {
    /// The mesh.
    pub mesh: QuadMesh,
    /// The dof handler.
    pub dofs: DofHandler,
    /// Constraints of the iterate.
    pub cons: AffineConstraints,
    /// `U^n` (constraints distributed).
    pub x: Vec<f64>,
    /// `U^{n−1}` on the same mesh, for the predictor (`None` after a remesh).
    pub x_prev: Option<Vec<f64>>,
    /// Step number.
    pub step: usize,
    /// Time.
    pub t: f64,
    /// Counter of the mesh (a new mesh gets a new number; factorizations belong to one).
    pub generation: usize,
}

/// What the observer of a run sees after every step (and once for the initial state).
pub struct StepView<'a> {
    /// The state.
    pub state: &'a BallState,
    /// The functionals.
    pub row: &'a StepRow,
}

/// The mesh of [`MeshMode::Uniform`]: `h = 2^{-refinements}`, the strip `y < −1 + wall_band`
/// refined [`BallParams::wall_refinements`] times more (with the 2:1 balance above it).
///
/// # Errors
/// If refinement fails (maximum level).
pub fn uniform_mesh(params: &BallParams) -> Result<QuadMesh> {
    let mut mesh = QuadMesh::new(coarse_mesh(), params.refinements)?;
    for _ in 0..params.wall_refinements {
        let flags: Vec<bool> = (0..mesh.n_active_cells())
            .map(|c| {
                let lowest = mesh
                    .cell_vertices(c)
                    .iter()
                    .map(|v| v[1])
                    .fold(f64::INFINITY, f64::min);
                lowest < -1.0 + params.wall_band - 1e-12
            })
            .collect();
        mesh = mesh.refine(&flags)?.0;
    }
    Ok(mesh)
}

/// The ball problem on the current mesh: kernel, base mesh, Newton tolerance.
struct Ball<'p> {
    params: &'p BallParams,
    solid: Arc<dyn ReferenceSolid>,
    base: QuadMesh,
    fine: QuadMesh,
    newton_tol: f64,
    /// The last factorized Jacobian, reused across Newton iterations and steps.
    lu: std::cell::RefCell<Option<Factorization>>,
    /// The active bottom nodes of the last [`step_constraints`].
    wall_active: std::cell::RefCell<Vec<usize>>,
    /// `BALL_DEBUG_THETA=1` only: the explicit part of the last step's first geometric
    /// iteration (see [`theta_debug`]).
    theta_debug_last: std::cell::RefCell<Option<(Vec<f64>, Option<Vec<f64>>)>>,
    /// `BALL_DEBUG_THETA=1` only: the affiliation the last step's kept solve was frozen at.
    theta_debug_aff: std::cell::RefCell<Option<Vec<f64>>>,
}

impl<'p> Ball<'p> {
    fn new(params: &'p BallParams) -> Result<Self> {
        let solid: Arc<dyn ReferenceSolid> = Arc::new(falling_ball());
        let fine = uniform_mesh(params)?;
        let base = match params.mesh {
            MeshMode::Uniform => fine.clone(),
            MeshMode::Interface => QuadMesh::new(fine.coarse().clone(), params.base_refinements)?,
        };
        Ok(Self {
            params,
            solid,
            base,
            fine,
            newton_tol: 0.0,
            lu: std::cell::RefCell::new(None),
            wall_active: std::cell::RefCell::new(Vec::new()),
            theta_debug_last: std::cell::RefCell::new(None),
            theta_debug_aff: std::cell::RefCell::new(None),
        })
    }

    fn kernel(&self) -> FullyEulerian {
        let mut k = FullyEulerian::new(FeQ::Q1, self.params.fsi.clone(), self.solid.clone());
        k.shape_derivative = self.params.newton_geometry;
        k
    }

    /// The mesh for the state `x` on (`mesh`, `dofs`).
    fn mesh_for(&self, mesh: &QuadMesh, dofs: &DofHandler, x: &[f64]) -> Result<QuadMesh> {
        match self.params.mesh {
            MeshMode::Uniform => Ok(self.fine.clone()),
            MeshMode::Interface => csm::adapt_to_interface(
                &self.base,
                mesh,
                dofs,
                x,
                self.solid.as_ref(),
                self.params.refinements,
                self.params.band,
            ),
        }
    }

    fn state_on(
        &self,
        mesh: QuadMesh,
        from: Option<(&QuadMesh, &DofHandler, &[f64])>,
    ) -> BallState {
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let cons = constraints_with(
            &dofs,
            self.params.fix_u_bottom,
            self.params.bottom_free_slip,
        );
        let mut x = match from {
            Some((m, d, x)) => transfer::interpolate(m, d, x, &mesh, &dofs),
            None => vec![0.0; dofs.n_dofs()],
        };
        cons.distribute(&mut x);
        BallState {
            mesh,
            dofs,
            cons,
            x,
            x_prev: None,
            step: 0,
            t: 0.0,
            generation: NEXT_GENERATION.fetch_add(1, std::sync::atomic::Ordering::Relaxed),
        }
    }

    /// The initial state: the mesh around the reference ball, everything at rest.
    fn initial_state(&self) -> Result<BallState> {
        let dofs = DofHandler::new(&self.base, FeQ::Q1, N_FIELDS);
        let zero = vec![0.0; dofs.n_dofs()];
        let mesh = self.mesh_for(&self.base, &dofs, &zero)?;
        Ok(self.state_on(mesh, None))
    }

    /// `‖R_load‖`: the residual of the resting ball under gravity (step `dt`).
    fn load_residual(&self, st: &BallState) -> Result<f64> {
        let assembler = Assembler::new(&st.dofs);
        let locator = self.params.locator(&st.mesh, &st.dofs, &st.x);
        let kernel = self.kernel();
        let sys = StepSystem {
            assembler: &assembler,
            locator: &locator,
            kernel: &kernel,
            x_old: &st.x,
            k: self.params.dt,
            constraints: st.cons.homogenized(),
            fixed_transfer: None,
            explicit: None,
            linearized_at: None,
            refreeze: None,
        };
        let mut r = vec![0.0; st.x.len()];
        sys.residual(&st.x, &mut r)?;
        Ok(r.iter().map(|v| v * v).sum::<f64>().sqrt())
    }

    /// One step `t → t + k` from `x_old` with predictor `guess`; on failure two half steps,
    /// up to `depth` times nested. Returns `(U^n, Newton iterations, sub-steps, residual,
    /// sub-steps kept on a lagged domain, sub-steps whose geometric iteration ran out)`.
    fn step(
        &self,
        st: &BallState,
        x_old: &[f64],
        guess: Vec<f64>,
        k: f64,
        depth: u32,
    ) -> Result<(Vec<f64>, usize, usize, f64, usize, usize)> {
        let assembler = Assembler::new(&st.dofs);
        let locator = self.params.locator(&st.mesh, &st.dofs, x_old);
        let mut x = guess;
        st.cons.distribute(&mut x);
        let mut lu = self.lu.borrow_mut();
        if lu
            .as_ref()
            .is_some_and(|f| f.k != k || f.generation != st.generation)
        {
            Factorization::invalidate(&mut lu);
        }
        let h = self.params.h();
        let mut its = 0;
        let mut lagged = 0;
        let mut unconverged = 0;
        let mut attempt = Err(Error::NewtonFailed {
            iterations: 0,
            reason: "no geometric iteration".into(),
            history: Vec::new(),
        });
        // BallParams::moved_node_transfer: the old state's modified patches.
        let old_mod = self
            .params
            .moved_node_transfer
            .then(|| {
                let mut ko = self.kernel();
                ko.freeze(&st.dofs, &wall_affiliation(self.params, &st.dofs, x_old));
                ko.modified_patches
            })
            .flatten();
        // `BALL_DEBUG_THETA` only: the affiliation of the kept geometric iterate.
        let mut aff_ok: Option<Vec<f64>> = None;
        // The frozen kernel of the last geometric iterate.
        let mut last_kernel: Option<FullyEulerian> = None;
        // BallParams::refreeze_transfer: the modified patches of the last frozen domain.
        let mut last_mod: Option<Arc<Vec<Option<crate::ips::modified::ModifiedPatch>>>> = None;
        // ... and the iterate's own functions off them (Q1, whatever BallParams::transfer_eval).
        let q1_locator = self
            .params
            .refreeze_transfer
            .then(|| PointLocator::new(&st.mesh, &st.dofs));
        // Geometric fixed point: Newton on the domain frozen at the last iterate (a smooth
        // residual), then re-freeze, until the deformation no longer moves.
        for g in 0..self.params.geometry_iterations {
            let (cons, active) = step_constraints(self.params, &st.dofs, &x);
            {
                let mut last = self.wall_active.borrow_mut();
                if *last != active {
                    // Other constraint rows: the factorized Jacobian does not fit.
                    Factorization::invalidate(&mut lu);
                    if self.params.newton.verbose {
                        eprintln!("  wall film: {} active bottom nodes", active.len());
                    }
                    *last = active;
                }
            }
            cons.distribute(&mut x);
            let aff = wall_affiliation(self.params, &st.dofs, &x);
            // BallParams::newton_geometry: the previous geometric iterate's configuration
            // kept while it fits (FullyEulerian::refreeze_keeping).
            let kernel_prev = last_kernel.take();
            let mut kernel = match kernel_prev {
                Some(mut kp) if self.params.newton_geometry => {
                    let kept = kp.refreeze_keeping(&st.dofs, &aff);
                    if self.params.newton.verbose {
                        eprintln!(
                            "  configuration {}",
                            if kept { "kept" } else { "re-chosen" }
                        );
                    }
                    kp
                }
                _ => {
                    let mut k = self.kernel();
                    k.freeze(&st.dofs, &aff);
                    k
                }
            };
            if self.params.refreeze_transfer {
                if let (Some(om), Some(nm), Some(l)) =
                    (&last_mod, &kernel.modified_patches, &q1_locator)
                {
                    let n_moved = refreeze_values(&st.dofs, l, &mut x, nm, om);
                    cons.distribute(&mut x);
                    if self.params.newton.verbose {
                        eprintln!(
                            "  re-frozen: {n_moved} node positions changed, values re-interpolated"
                        );
                    }
                }
                last_mod = kernel.modified_patches.clone();
            }
            // The old solution transferred along the IPS map of this geometric iterate (nodal
            // values and the old state at the nodes for the frame velocity), once: the fixed
            // transfer and the θ-scheme's explicit part use it.
            let (old_nodal, old_at_nodes) = match (&old_mod, &kernel.modified_patches) {
                (Some(om), Some(nm)) => {
                    transferred_old_modified_parts(&st.dofs, &locator, x_old, &x, nm, om)
                }
                _ => (
                    transferred_old_nodal(&st.dofs, &locator, x_old, &x),
                    x_old.to_vec(),
                ),
            };
            let iterate_transfer =
                || time_terms_from_nodal(&st.dofs, &old_nodal, &old_at_nodes, &x, k);
            let linearized = self.params.linearized_transfer;
            let fixed_transfer = if linearized {
                Some(transferred_old_with_derivative(
                    &st.dofs, &locator, x_old, &x, k,
                ))
            } else {
                (!self.params.newton_transfer).then(iterate_transfer)
            };
            let homogenized = cons.homogenized();
            let debug_theta = std::env::var_os("BALL_DEBUG_THETA").is_some();
            // θ-scheme: the explicit part at the old solution transferred along the IPS map
            // of this geometric iterate, on its frozen domain (the transfer as in the
            // fixed-transfer mode, also with BallParams::newton_transfer).
            let theta = self.params.theta;
            let explicit = (theta < 1.0).then(|| {
                let mut ek = kernel.clone();
                ek.time = Some(fixed_transfer.clone().unwrap_or_else(iterate_transfer));
                ek.explicit_weight = Some(1.0 - theta);
                let mut e = vec![0.0; x.len()];
                assembler.assemble_vector(&ek, &homogenized, Some(&old_nodal), &mut e, false);
                e
            });
            kernel.theta = theta;
            if self.params.newton_geometry {
                last_kernel = Some(kernel.clone());
            }
            let sys = StepSystem {
                assembler: &assembler,
                locator: &locator,
                kernel: &kernel,
                x_old,
                k,
                constraints: homogenized,
                fixed_transfer,
                explicit,
                linearized_at: linearized
                    .then(|| Arc::new(FullyEulerian::local_deformations(&st.dofs, &x))),
                refreeze: self.params.newton_geometry.then_some(self.params),
            };
            if let (Some(e), true) = (&sys.explicit, debug_theta) {
                let mut r = vec![0.0; x.len()];
                sys.residual(&x, &mut r)?;
                let implicit: Vec<f64> = r.iter().zip(e).map(|(a, b)| a - b).collect();
                // The explicit part's pieces: without the solid stress (μ_s = λ_s = 0) and
                // without the inertia, convection and gravity terms (ρ_s = ρ_f = 0).
                let piece = |f: &dyn Fn(&mut FsiParams)| {
                    let mut ek = kernel.clone();
                    f(&mut ek.params);
                    ek.time = Some(transferred_old(&st.dofs, &locator, x_old, &x, k));
                    ek.explicit_weight = Some(1.0 - theta);
                    let old = transferred_old_nodal(&st.dofs, &locator, x_old, &x);
                    let mut v = vec![0.0; x.len()];
                    assembler.assemble_vector(&ek, &sys.constraints, Some(&old), &mut v, false);
                    e.iter().zip(&v).map(|(a, b)| a - b).collect::<Vec<f64>>()
                };
                let e_stress = piece(&|q| {
                    q.mu_s = 0.0;
                    q.lambda_s = 0.0;
                });
                let e_inertia = piece(&|q| {
                    q.rho_s = 0.0;
                    q.rho_f = 0.0;
                });
                let mut vectors: Vec<(&str, &[f64])> = vec![
                    ("e", e),
                    ("e_sig", &e_stress),
                    ("e_rho", &e_inertia),
                    ("R-e", &implicit),
                    ("R", &r),
                ];
                // At the first geometric iteration (the iterate is U^{n−1}, the transfer the
                // identity): the explicit part on the domain the previous step's kept Newton
                // solve was frozen at, `e_lag`, against `e` on the domain of U^{n−1} itself.
                let lagged_aff = self.theta_debug_aff.borrow().clone();
                let e_lag = match (g, &lagged_aff) {
                    (0, Some(aff)) => {
                        let mut ek = self.kernel();
                        ek.freeze(&st.dofs, aff);
                        ek.time = Some(transferred_old(&st.dofs, &locator, x_old, &x, k));
                        ek.explicit_weight = Some(1.0 - theta);
                        let old = transferred_old_nodal(&st.dofs, &locator, x_old, &x);
                        let mut v = vec![0.0; x.len()];
                        assembler.assemble_vector(&ek, &sys.constraints, Some(&old), &mut v, false);
                        Some(v)
                    }
                    _ => None,
                };
                let diff: Option<Vec<f64>> = e_lag
                    .as_ref()
                    .map(|v| e.iter().zip(v).map(|(a, b)| a - b).collect());
                if let (Some(v), Some(d)) = (&e_lag, &diff) {
                    vectors.push(("e_lag", v));
                    vectors.push(("e-elag", d));
                }
                let prev = self.theta_debug_last.borrow().clone();
                let mut pairs: Vec<(&str, &[f64], &[f64])> = Vec::new();
                if let (0, Some((pe, pl))) = (g, &prev) {
                    pairs.push(("e vs e_prev", e, pe));
                    if let (Some(v), Some(q)) = (&e_lag, pl) {
                        pairs.push(("e_lag vs e_lag_prev", v, q));
                    }
                }
                theta_debug(&st.dofs, &x, g, &vectors, &pairs);
                if g == 0 {
                    *self.theta_debug_last.borrow_mut() = Some((e.clone(), e_lag));
                }
            }
            let before = x.clone();
            let solve = |sys: &StepSystem, x: &mut Vec<f64>, lu: &mut Option<Factorization>| {
                chord_newton(
                    sys,
                    x,
                    lu,
                    (k, st.generation),
                    &self.params.newton,
                    self.newton_tol,
                    self.params.multifrontal,
                    self.params.refactor_rate,
                )
            };
            let mut solved = solve(&sys, &mut x, &mut lu);
            if let (Err(Error::NewtonFailed { iterations, .. }), true) = (
                &solved,
                self.params.newton_transfer && !linearized && self.params.newton_geometry,
            ) {
                // The exact transfer kinks where a transferred point crosses an old cell edge
                // (BallParams::linearized_transfer): from the last iterate, the transfer
                // linearized there, a smooth problem close to its solution.
                let done = *iterations;
                if self.params.newton.verbose {
                    eprintln!(
                        "  Newton stalled after {done} iterations; the transfer linearized there"
                    );
                }
                let sys_lin = StepSystem {
                    constraints: sys.constraints.clone(),
                    fixed_transfer: Some(transferred_old_with_derivative(
                        &st.dofs, &locator, x_old, &x, k,
                    )),
                    explicit: sys.explicit.clone(),
                    linearized_at: Some(Arc::new(FullyEulerian::local_deformations(&st.dofs, &x))),
                    ..sys
                };
                Factorization::invalidate(&mut lu);
                solved = solve(&sys_lin, &mut x, &mut lu).map(|(i, res)| (i + done, res));
                Factorization::invalidate(&mut lu);
            }
            match solved {
                Ok((i, res)) => {
                    its += i;
                    let change = solid_motion(&st.dofs, self.solid.as_ref(), &before, &x);
                    if self.params.newton.verbose {
                        eprintln!("  geometry {g}: {i} Newton, max|Δu| = {:.3e} h", change / h);
                    }
                    attempt = Ok((x.clone(), its, res));
                    if debug_theta {
                        aff_ok = Some(aff.clone());
                    }
                    // The new affiliation differs from the frozen one: count it in the LU key
                    // (the Jacobian changes with the frozen domain).
                    if change <= self.params.geometry_tol * h {
                        break;
                    }
                    if g + 1 == self.params.geometry_iterations {
                        unconverged = 1;
                    } else if self.params.geometry_relaxation < 1.0 {
                        // BallParams::geometry_relaxation: the next domain frozen between the
                        // last frozen state and its solution (the accepted one stays `attempt`).
                        let w = self.params.geometry_relaxation;
                        for (xi, bi) in x.iter_mut().zip(&before) {
                            *xi = bi + w * (*xi - bi);
                        }
                    }
                }
                Err(e) => {
                    if g > 0 && self.params.geometry_fallback && attempt.is_ok() {
                        // Keep the solution on the domain frozen at the previous geometric
                        // iterate (converged there); see `BallParams::geometry_fallback`.
                        if self.params.newton.verbose {
                            eprintln!("  geometry {g} failed ({e}); keeping geometry {}", g - 1);
                        }
                        lagged = 1;
                    } else {
                        attempt = Err(e);
                    }
                    break;
                }
            }
        }
        drop(lu);
        if let (Ok(_), Some(a)) = (&attempt, aff_ok) {
            *self.theta_debug_aff.borrow_mut() = Some(a);
        }
        match attempt {
            Ok((x, its, res)) => Ok((x, its, 1, res, lagged, unconverged)),
            Err(e) if depth > 0 => {
                if self.params.newton.verbose {
                    eprintln!("  step k = {k:.3e} failed ({e}); two half steps");
                }
                let half = 0.5 * k;
                let (x1, i1, s1, _, l1, u1) =
                    self.step(st, x_old, x_old.to_vec(), half, depth - 1)?;
                let mut guess = x1.clone();
                for (g, o) in guess.iter_mut().zip(x_old) {
                    *g += *g - o;
                }
                let (x2, i2, s2, r2, l2, u2) = self.step(st, &x1, guess, half, depth - 1)?;
                Ok((x2, i1 + i2, s1 + s2, r2, l1 + l2, u1 + u2))
            }
            Err(e) => Err(e),
        }
    }
}

/// Diagnostic of the θ-scheme (`BALL_DEBUG_THETA=1`, printed to stderr at the start of every
/// geometric iteration): the norms of named nodal vectors (the explicit part
/// `e = (1 − θ) F_dyn(Û^{n−1})`, the implicit part `R − e`, the residual `R`, ...) per field
/// and per node class at the iterate `x`: `solid` / `fluid` by the initial point `X = x − u`,
/// `iface` the nodes with `| |X| − r | < 1.5 h` (any phase), `wall` the two node rows next to
/// the bottom (any phase); and for pairs `(a, b)` the ratio `‖a + b‖ / ‖a − b‖` over the
/// momentum rows per class (against the previous step's vector: ≪ 1 the vector alternates in
/// sign from step to step, ≈ 1 it is uncorrelated, ≫ 1 it is smooth in time).
fn theta_debug(
    dofs: &DofHandler,
    x: &[f64],
    g: usize,
    vectors: &[(&str, &[f64])],
    pairs: &[(&str, &[f64], &[f64])],
) {
    let nf = dofs.n_fields();
    let h = (0..dofs.n_nodes())
        .map(|i| dofs.node_point(i)[1])
        .filter(|&y| y > -1.0 + 1e-12)
        .fold(f64::INFINITY, f64::min)
        + 1.0;
    const NAMES: [&str; 4] = ["solid", "fluid", "iface", "wall"];
    let class = |i: usize| {
        let p = dofs.node_point(i);
        let big_x = initial_point(p, [x[i * nf + UX], x[i * nf + UY]]);
        let r = (big_x[0] * big_x[0] + big_x[1] * big_x[1]).sqrt();
        if p[1] < -1.0 + 1.5 * h {
            3
        } else if (r - RADIUS).abs() < 1.5 * h {
            2
        } else if r < RADIUS {
            0
        } else {
            1
        }
    };
    let classes: Vec<usize> = (0..dofs.n_nodes()).map(class).collect();
    for (name, v) in vectors {
        let mut norms = [[0.0f64; N_FIELDS]; 4];
        for (i, &c) in classes.iter().enumerate() {
            for f in 0..nf {
                norms[c][f] += v[i * nf + f].powi(2);
            }
        }
        let line: Vec<String> = (0..4)
            .map(|c| {
                let v: Vec<String> = norms[c]
                    .iter()
                    .map(|v| format!("{:.2e}", v.sqrt()))
                    .collect();
                format!("{} [{}]", NAMES[c], v.join(" "))
            })
            .collect();
        eprintln!(
            "  theta g{g} {name:>6} (v_x v_y p u_x u_y): {}",
            line.join(" | ")
        );
    }
    for (name, a, b) in pairs {
        let mut sums = [[0.0f64; 2]; 4];
        for (i, &c) in classes.iter().enumerate() {
            for f in [VX, VY] {
                let d = i * nf + f;
                sums[c][0] += (a[d] + b[d]).powi(2);
                sums[c][1] += (a[d] - b[d]).powi(2);
            }
        }
        let v: Vec<String> = (0..4)
            .map(|c| {
                format!(
                    "{} {:.3}",
                    NAMES[c],
                    (sums[c][0] / sums[c][1].max(1e-300)).sqrt()
                )
            })
            .collect();
        eprintln!("  theta {name} |a+b|/|a-b| (v rows): {}", v.join(" "));
    }
}

/// The nodal vector whose deformation decides the domain affiliation: `x` itself, or with
/// [`BallParams::wall_film`] `= δ > 0` the deformation of the bottom nodes `x_i` whose initial
/// point `X_i = x_i − u_i` (`h` = [`BallParams::h_wall`], here and in [`step_constraints`]) lies
/// within `δ h` outside `∂Ŝ` or inside `Ŝ` replaced by `x_i − X_i'`,
/// `X_i' = (r + δ h) X_i / |X_i|` (the radial projection to distance `δ h`
/// outside the reference disk of radius `r`): those nodes are fluid, the rest of the patch keeps
/// the iterate's deformation.
pub fn wall_affiliation(params: &BallParams, dofs: &DofHandler, x: &[f64]) -> Vec<f64> {
    let mut xa = x.to_vec();
    let delta = params.wall_film * params.h_wall();
    if delta <= 0.0 {
        return xa;
    }
    let nf = dofs.n_fields();
    let r_min = RADIUS + delta;
    for i in 0..dofs.n_nodes() {
        let p = dofs.node_point(i);
        if p[1] > -1.0 + 1e-12 {
            continue;
        }
        let big_x = initial_point(p, [x[i * nf + UX], x[i * nf + UY]]);
        let norm = (big_x[0] * big_x[0] + big_x[1] * big_x[1]).sqrt();
        if norm >= r_min {
            continue;
        }
        let dir = if norm > 1e-14 {
            [big_x[0] / norm, big_x[1] / norm]
        } else {
            [0.0, -1.0]
        };
        xa[i * nf + UX] = p[0] - r_min * dir[0];
        xa[i * nf + UY] = p[1] - r_min * dir[1];
    }
    xa
}

/// Bottom nodes with `|X_p| < r + δ h + WALL_BAND · h` are constrained by [`step_constraints`].
pub const WALL_BAND: f64 = 2.0;

/// The constraints of one geometric iteration at the iterate `x`: [`constraints`] plus, with
/// [`BallParams::wall_film`] `= δ > 0`, `u_i = x_i − X_i'` on every *active* bottom node `x_i`:
/// the node `x_i + (0, h)` above it has the initial point `X_a = x_a − u_a` with
/// `X_p = X_a − (0, h)` (the wall node's initial point if `u` were constant across the last
/// cell layer, as the natural extension makes it) closer than `r + δ h + WALL_BAND · h` to the
/// centre of `Ŝ`; `X_i' = max(|X_p|, r + δ h) X_p / |X_p|` (continuous in `X_p`: nodes enter
/// and leave the set with `u_i = u_a`, no jump). The wall node then stays fluid at distance `δ h` outside `∂Ŝ`
/// in the reference configuration, and `∇u` across the last layer measures how far the solid is
/// pushed into it (the solid stress resists; with natural data `u` copies the solid's there and
/// the solid passes into the wall without resistance: measured on h = 2^-4, volume −30 % and
/// mass −2 … −30 % after t = 1.3). With [`BallParams::newton_geometry`] the constraint is
/// `u_i = g(u_a)` linearized at `x` (`u_i = g(u_a*) + ∂g/∂u_a (u_a − u_a*)`), so that within a
/// Newton solve the wall node follows the node above instead of keeping the geometric
/// iterate's value (measured from rest on h = 2^-4, `docs/results/falling_ball/notes.md`:
/// to t = 1.09 with it, to t = 1.01 with the held value). Returns the constraints and the
/// active nodes.
pub fn step_constraints(
    params: &BallParams,
    dofs: &DofHandler,
    x: &[f64],
) -> (AffineConstraints, Vec<usize>) {
    let mut c = AffineConstraints::hanging_nodes(dofs);
    for f in bottom_fields(params.fix_u_bottom, params.bottom_free_slip) {
        c.add_dirichlet(dofs, &[ids::BOTTOM], f, |_| 0.0);
    }
    let mut active = Vec::new();
    let h = params.h_wall();
    let delta = params.wall_film * h;
    if delta > 0.0 && !params.fix_u_bottom {
        let nf = dofs.n_fields();
        let key = |p: [f64; 2]| {
            (
                (p[0] / h * 4.0).round() as i64,
                (p[1] / h * 4.0).round() as i64,
            )
        };
        let mut by_point = std::collections::HashMap::new();
        for i in 0..dofs.n_nodes() {
            let p = dofs.node_point(i);
            if p[1] < -1.0 + 1.5 * h {
                by_point.insert(key(p), i);
            }
        }
        let r_min = RADIUS + delta;
        for i in 0..dofs.n_nodes() {
            let p = dofs.node_point(i);
            if p[1] > -1.0 + 1e-12 || c.is_constrained(i * nf + UX) || c.is_constrained(i * nf + UY)
            {
                continue;
            }
            let Some(&a) = by_point.get(&key([p[0], p[1] + h])) else {
                continue;
            };
            let xa = initial_point(dofs.node_point(a), [x[a * nf + UX], x[a * nf + UY]]);
            let xp = [xa[0], xa[1] - h];
            let norm = (xp[0] * xp[0] + xp[1] * xp[1]).sqrt();
            if norm >= r_min + WALL_BAND * h {
                continue;
            }
            let dir = if norm > 1e-14 {
                [xp[0] / norm, xp[1] / norm]
            } else {
                [0.0, -1.0]
            };
            // Continuous in X_p: X_p itself (u copied from the node above) outside r_min.
            let r = norm.max(r_min);
            let value = [p[0] - r * dir[0], p[1] - r * dir[1]];
            if params.newton_geometry {
                // u_i = g(u_a) linearized at the iterate, G = ∂u_i/∂u_a: identity outside
                // r_min, the tangential projection scaled by r_min/|X_p| inside.
                let g = if norm >= r_min {
                    [[1.0, 0.0], [0.0, 1.0]]
                } else {
                    let s = r_min / norm;
                    [
                        [s * (1.0 - dir[0] * dir[0]), -s * dir[0] * dir[1]],
                        [-s * dir[0] * dir[1], s * (1.0 - dir[1] * dir[1])],
                    ]
                };
                let ua = [x[a * nf + UX], x[a * nf + UY]];
                for (row, f) in [UX, UY].into_iter().enumerate() {
                    let c0 = value[row] - g[row][0] * ua[0] - g[row][1] * ua[1];
                    let entries = vec![(a * nf + UX, g[row][0]), (a * nf + UY, g[row][1])];
                    c.add_line(i * nf + f, entries, c0);
                }
            } else {
                c.add_line(i * nf + UX, Vec::new(), value[0]);
                c.add_line(i * nf + UY, Vec::new(), value[1]);
            }
            active.push(i);
        }
    }
    c.close();
    (c, active)
}

/// `max max(|Δu_x|, |Δu_y|)` over the nodes that are solid (`x_i − u_i ∈ Ŝ`) in both nodal
/// vectors: the motion of the solid between two geometric iterates. Extension nodes next to the
/// interface are left out: on patches with a small solid part their `u` jumps when a
/// quadrature point changes phase (as in `problems::csm`), which says nothing about the ball.
fn solid_motion(dofs: &DofHandler, solid: &dyn ReferenceSolid, a: &[f64], b: &[f64]) -> f64 {
    let nf = dofs.n_fields();
    (0..dofs.n_nodes())
        .filter(|&n| {
            let p = dofs.node_point(n);
            [a, b]
                .iter()
                .all(|v| solid.contains(initial_point(p, [v[n * nf + UX], v[n * nf + UY]])))
        })
        .map(|n| {
            (a[n * nf + UX] - b[n * nf + UX])
                .abs()
                .max((a[n * nf + UY] - b[n * nf + UY]).abs())
        })
        .fold(0.0f64, f64::max)
}

/// Default of [`BallParams::refactor_rate`].
pub fn default_refactor_rate() -> f64 {
    0.7
}

/// Slots of the per-patch sums in [`functionals`].
const N_FUNCTIONALS: usize = 21;

/// The functionals of BENCHMARKS §3 for the state `x` on `dofs` (see the module docs), the
/// solid's kinetic, strain and potential energy, and the fluid's kinetic energy, dissipation
/// and boundary flux ([`StepRow`]). Every quadrature point is solid or fluid by the same test,
/// so the two parts cover `Ω` once.
pub fn functionals(params: &BallParams, dofs: &DofHandler, x: &[f64]) -> StepRow {
    let xa = wall_affiliation(params, dofs, x);
    let solid = falling_ball();
    let fsi = &params.fsi;
    let law = SolidLaw::new(fsi.solid_model, fsi.mu_s, fsi.lambda_s);
    let nf = dofs.n_fields();
    let depth = params.functional_depth;
    // The discretization's own solid on resolved modified patches (see
    // `BallParams::functionals_on_modified`).
    let modified = (params.functionals_on_modified && fsi.locally_modified).then(|| {
        crate::ips::modified::modified_patches(
            dofs,
            &solid,
            &FullyEulerian::local_deformations(dofs, &xa),
            &fsi.sliding_ids,
            fsi.crossing_rule,
        )
    });
    // One quadrature point (weight `w`, `∇u`, `v`, height `y`) of the solid functionals; with
    // an initial point it counts only if that lies in `Ŝ`. Inverted points (`J ≤ 0`) are not
    // solid. Slots: mass, volume, ∫v_y, ∫σ:σ, (wall stress), kinetic, strain and potential
    // energy; 19: the largest `1 − λ_min` (reduced by max), 20: the area with
    // `λ_min < 1/√3`. Returns whether the point is solid.
    let matrix = |gu: [[f64; 2]; 2]| Matrix2::new(gu[0][0], gu[0][1], gu[1][0], gu[1][1]);
    let add_solid_point = |out: &mut [f64; N_FUNCTIONALS],
                           w: f64,
                           gu: [[f64; 2]; 2],
                           v: [f64; 2],
                           y: f64,
                           big_x: Option<[f64; 2]>| {
        let gm = matrix(gu);
        let j = jacobian_det(&gm);
        if !(j > 0.0) || big_x.is_some_and(|p| !solid.contains(p)) {
            return false;
        }
        let sigma = law.stress(&gm);
        let rho = j * fsi.rho_s;
        out[0] += w * rho;
        out[1] += w;
        out[2] += w * v[1];
        out[3] += w * sigma.component_mul(&sigma).sum();
        out[5] += w * 0.5 * rho * (v[0] * v[0] + v[1] * v[1]);
        out[6] += w * j * law.energy(&gm);
        out[7] += w * rho * fsi.gravity * (y + 1.0);
        let stretch = smallest_stretch(&gm);
        out[19] = out[19].max(1.0 - stretch);
        if stretch < 1.0 / 3f64.sqrt() {
            out[20] += w;
        }
        true
    };
    let mu_f = fsi.rho_f * fsi.nu_f;
    // One fluid point (`∇v`, `v`, `p`). Slots: kinetic energy, viscous dissipation, pressure
    // power (the open boundaries' flux, slot 11, is added per face).
    let add_fluid_point =
        |out: &mut [f64; N_FUNCTIONALS], w: f64, gv: [[f64; 2]; 2], v: [f64; 2], p: f64| {
            let mut eps2 = 0.0;
            for a in 0..2 {
                for b in 0..2 {
                    let e = 0.5 * (gv[a][b] + gv[b][a]);
                    eps2 += e * e;
                }
            }
            out[8] += w * 0.5 * fsi.rho_f * (v[0] * v[0] + v[1] * v[1]);
            out[9] += w * 2.0 * mu_f * eps2;
            out[10] -= w * p * (gv[0][0] + gv[1][1]);
        };
    // Per patch: the slots of `add_solid_point`, the wall stress in slot 4.
    let per_patch: Vec<[f64; N_FUNCTIONALS]> = (0..dofs.n_patches())
        .into_par_iter()
        .map_init(
            || {
                (
                    FeValues::standard(FeQ::Q1),
                    FeValues::new(FeQ::Q1, cut_quadrature(depth)),
                    PatchSampler::new(FeQ::Q1, depth.max(2)),
                    FaceValues::new(FeQ::Q1, 2),
                )
            },
            |(std_fv, cut_fv, sampler, face), p| {
                let nodes = dofs.patch_points(p);
                let gn = dofs.patch_nodes(p);
                let c = |f: usize, k: usize| x[gn[k] * nf + f];
                // The deformation deciding the affiliation (see `wall_affiliation`).
                let ca = |f: usize, k: usize| xa[gn[k] * nf + f];
                let mut u18 = [0.0; 18];
                for k in 0..N_NODES {
                    u18[k] = ca(UX, k);
                    u18[9 + k] = ca(UY, k);
                }
                let mut out = [0.0; N_FUNCTIONALS];
                let on_wall = dofs.patch_face_ids(p).contains(&ids::BOTTOM);
                if dofs.patch_face_ids(p)[2] == ids::BOTTOM {
                    face.reinit(&nodes, 2);
                    for q in 0..face.n_points() {
                        let (phi, g, w, nrm) =
                            (face.values(q), face.grads(q), face.jxw(q), face.normal(q));
                        let mut gv = [[0.0; 2]; 2];
                        let mut pr = 0.0;
                        for k in 0..N_NODES {
                            for a in 0..2 {
                                for b in 0..2 {
                                    gv[a][b] += c(VX + a, k) * g[k][b];
                                }
                            }
                            pr += c(P, k) * phi[k];
                        }
                        let mut snn = 0.0;
                        for a in 0..2 {
                            for b in 0..2 {
                                let s =
                                    mu_f * (gv[a][b] + gv[b][a]) - if a == b { pr } else { 0.0 };
                                snn += nrm[a] * s * nrm[b];
                            }
                        }
                        out[4] += w * snn;
                    }
                }
                // The open boundaries' energy flux (slot 11).
                for f in 0..4 {
                    if !fsi.outflow_ids.contains(&dofs.patch_face_ids(p)[f]) {
                        continue;
                    }
                    face.reinit(&nodes, f);
                    for q in 0..face.n_points() {
                        let (phi, g, w, nrm) =
                            (face.values(q), face.grads(q), face.jxw(q), face.normal(q));
                        let mut gv = [[0.0; 2]; 2];
                        let mut v = [0.0; 2];
                        for k in 0..N_NODES {
                            for a in 0..2 {
                                v[a] += c(VX + a, k) * phi[k];
                                for b in 0..2 {
                                    gv[a][b] += c(VX + a, k) * g[k][b];
                                }
                            }
                        }
                        let vn = v[0] * nrm[0] + v[1] * nrm[1];
                        // (∇vᵀ n)·v = Σ_a Σ_b ∂_a v_b n_b v_a.
                        let mut gtn_v = 0.0;
                        for a in 0..2 {
                            for b in 0..2 {
                                gtn_v += gv[b][a] * nrm[b] * v[a];
                            }
                        }
                        out[11] +=
                            w * (0.5 * fsi.rho_f * (v[0] * v[0] + v[1] * v[1]) * vn - mu_f * gtn_v);
                    }
                }
                if let Some(m) = modified
                    .as_ref()
                    .and_then(|m| m[p].as_ref())
                    .filter(|m| m.resolved)
                {
                    // Slots 15 (max, reduced by max), 16 (count) and 17 (sum).
                    for k in (0..N_NODES).filter(|&k| m.moved[k]) {
                        let xi = m.nodes[k];
                        let d = solid
                            .signed_distance([xi[0] - c(UX, k), xi[1] - c(UY, k)])
                            .abs();
                        out[15] = out[15].max(d);
                        out[16] += 1.0;
                        out[17] += d;
                    }
                    for t in &m.triangles {
                        let pts = t.nodes.map(|k| m.nodes[k]);
                        let area = 0.5
                            * ((pts[1][0] - pts[0][0]) * (pts[2][1] - pts[0][1])
                                - (pts[2][0] - pts[0][0]) * (pts[1][1] - pts[0][1]));
                        let grads = crate::ips::modified::barycentric_gradients(pts);
                        let mut gu = [[0.0; 2]; 2];
                        let mut gv = [[0.0; 2]; 2];
                        let mut v = [0.0; 2];
                        let mut pr = 0.0;
                        for (l, &k) in t.nodes.iter().enumerate() {
                            for a in 0..2 {
                                for b in 0..2 {
                                    gu[a][b] += c(UX + a, k) * grads[l][b];
                                    gv[a][b] += c(VX + a, k) * grads[l][b];
                                }
                                v[a] += c(VX + a, k) / 3.0;
                            }
                            pr += c(P, k) / 3.0;
                        }
                        let y = (pts[0][1] + pts[1][1] + pts[2][1]) / 3.0;
                        // The triangle's image under `x − u` (slots 12–14).
                        let image: [[f64; 2]; 3] = std::array::from_fn(|l| {
                            let k = t.nodes[l];
                            [pts[l][0] - c(UX, k), pts[l][1] - c(UY, k)]
                        });
                        let overlap = fsi.rho_s * solid.polygon_overlap_area(&image);
                        out[14] += overlap;
                        if t.solid && add_solid_point(&mut out, area, gu, v, y, None) {
                            out[13] += area * jacobian_det(&matrix(gu)) * fsi.rho_s - overlap;
                        } else {
                            out[12] += overlap;
                            add_fluid_point(&mut out, area, gv, v, pr);
                        }
                    }
                    if on_wall {
                        out[18] = out[12];
                    }
                    return out;
                }
                let kind = sampler.classify(&solid, &nodes, &u18);
                let fv = if kind == PatchAffiliation::Cut {
                    cut_fv
                } else {
                    std_fv
                };
                fv.reinit(&nodes);
                for q in 0..fv.n_points() {
                    let (phi, g, w) = (fv.values(q), fv.grads(q), fv.jxw(q));
                    let mut ua = [0.0; 2];
                    let mut gu = [[0.0; 2]; 2];
                    let mut gv = [[0.0; 2]; 2];
                    let mut v = [0.0; 2];
                    let mut pr = 0.0;
                    for &k in fv.support(q) {
                        for a in 0..2 {
                            ua[a] += ca(UX + a, k) * phi[k];
                            for b in 0..2 {
                                gu[a][b] += c(UX + a, k) * g[k][b];
                                gv[a][b] += c(VX + a, k) * g[k][b];
                            }
                            v[a] += c(VX + a, k) * phi[k];
                        }
                        pr += c(P, k) * phi[k];
                    }
                    let pt = fv.point(q);
                    let big_x = initial_point(pt, ua);
                    let is_solid = kind != PatchAffiliation::Fluid
                        && add_solid_point(&mut out, w, gu, v, pt[1], Some(big_x));
                    if solid.contains(big_x) {
                        let m = w * jacobian_det(&matrix(gu)) * fsi.rho_s;
                        out[14] += m;
                        if !is_solid {
                            out[12] += m;
                        }
                    }
                    if !is_solid {
                        add_fluid_point(&mut out, w, gv, v, pr);
                    }
                }
                if on_wall {
                    out[18] = out[12];
                }
                out
            },
        )
        .collect();
    let mut s = [0.0f64; N_FUNCTIONALS];
    for v in &per_patch {
        for i in 0..N_FUNCTIONALS {
            s[i] = if i == 15 || i == 19 {
                s[i].max(v[i])
            } else {
                s[i] + v[i]
            };
        }
    }
    StepRow {
        mass: s[0],
        mass_error: s[0] - exact_mass(params),
        volume: s[1],
        jv: s[2],
        vy_mean: if s[1] > 0.0 { s[2] / s[1] } else { f64::NAN },
        solid_stress: s[3].sqrt(),
        wall_stress: s[4],
        kinetic_energy: s[5],
        strain_energy: s[6],
        potential_energy: s[7],
        fluid_kinetic_energy: s[8],
        viscous_dissipation: s[9],
        pressure_power: s[10],
        outflow_power: s[11],
        material_in_fluid: s[12],
        material_in_fluid_wall: s[18],
        foreign_in_solid: s[13],
        material_image: s[14],
        interface_offset_max: s[15],
        interface_offset_mean: if s[16] > 0.0 { s[17] / s[16] } else { 0.0 },
        stretch_min: (s[1] > 0.0).then(|| 1.0 - s[19]),
        area_below_limit_stretch: Some(s[20]),
        gap: gap(dofs, &xa, &solid),
        n_dofs: dofs.n_dofs(),
        ..Default::default()
    }
}

/// The step's [`TransferLosses`] for the old state `x_old` and the new state `x` on the same
/// mesh (`dofs`, `locator`).
pub fn transfer_losses(
    params: &BallParams,
    dofs: &DofHandler,
    locator: &PointLocator,
    x_old: &[f64],
    x: &[f64],
) -> TransferLosses {
    let moved = transferred_old_nodal(dofs, locator, x_old, x);
    let (before, after) = (
        functionals(params, dofs, x_old),
        functionals(params, dofs, &moved),
    );
    // v^n − v̂ on the new state's affiliation and density.
    let nf = dofs.n_fields();
    let mut diff = x.to_vec();
    for i in 0..dofs.n_nodes() {
        for f in [VX, VY] {
            diff[i * nf + f] -= moved[i * nf + f];
        }
    }
    TransferLosses {
        kinetic: before.kinetic_total() - after.kinetic_total(),
        euler: functionals(params, dofs, &diff).kinetic_total(),
        strain: before.strain_energy - after.strain_energy,
        mass: before.mass - after.mass,
    }
}

/// What the step's nodal transfer and backward Euler take away ([`transfer_losses`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TransferLosses {
    /// [`StepRow::transfer_loss`].
    pub kinetic: f64,
    /// [`StepRow::euler_loss`].
    pub euler: f64,
    /// [`StepRow::transfer_strain_loss`].
    pub strain: f64,
    /// [`StepRow::transfer_mass_loss`].
    pub mass: f64,
}

/// Distance between the ball and the bottom: the lowest zero of the nodal level set
/// `d(x_i − u_i)` along the edges of the cells, linearly interpolated (0 if a node on the
/// bottom is solid).
pub fn gap(dofs: &DofHandler, x: &[f64], solid: &dyn ReferenceSolid) -> f64 {
    let nf = dofs.n_fields();
    let phi: Vec<f64> = (0..dofs.n_nodes())
        .map(|i| {
            let p = dofs.node_point(i);
            solid.signed_distance(initial_point(p, [x[i * nf + UX], x[i * nf + UY]]))
        })
        .collect();
    let mut lowest = f64::INFINITY;
    for cell in crate::output::fields::cell_quads(dofs) {
        for (a, b) in [(0, 1), (2, 3), (0, 2), (1, 3)] {
            let (i, j) = (cell[a], cell[b]);
            let (pi, pj) = (dofs.node_point(i), dofs.node_point(j));
            if phi[i] < 0.0 {
                lowest = lowest.min(pi[1]);
            }
            if phi[i] * phi[j] < 0.0 {
                let s = phi[i] / (phi[i] - phi[j]);
                lowest = lowest.min(pi[1] + s * (pj[1] - pi[1]));
            }
        }
    }
    (lowest + 1.0).max(0.0)
}

/// Checkpoint file names in the output directory.
pub const CHECKPOINT_JSON: &str = "checkpoint.json";
/// Binary part: `U^n` and `U^{n−1}` (little-endian `f64`) on the uniform finest mesh
/// ([`uniform_mesh`]).
pub const CHECKPOINT_BIN: &str = "checkpoint.bin";

/// The metadata of a checkpoint.
#[derive(Clone, Debug, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    /// Step number.
    pub step: usize,
    /// Time.
    pub t: f64,
    /// Unknowns of each stored vector (the uniform mesh of level `refinements`, with its wall
    /// strip: [`uniform_mesh`]).
    pub n_dofs: usize,
    /// Whether `U^{n−1}` is stored too.
    pub has_prev: bool,
    /// The parameters of the run (a resume must use the same).
    pub params: BallParams,
}

fn write_checkpoint(dir: &Path, params: &BallParams, ball: &Ball, st: &BallState) -> Result<()> {
    let fine_dofs = DofHandler::new(&ball.fine, FeQ::Q1, N_FIELDS);
    let to_fine = |v: &[f64]| transfer::interpolate(&st.mesh, &st.dofs, v, &ball.fine, &fine_dofs);
    let x = to_fine(&st.x);
    let prev = st.x_prev.as_deref().map(to_fine);
    let meta = Checkpoint {
        step: st.step,
        t: st.t,
        n_dofs: fine_dofs.n_dofs(),
        has_prev: prev.is_some(),
        params: params.clone(),
    };
    let mut bytes = Vec::with_capacity(16 * x.len());
    for v in x.iter().chain(prev.iter().flatten()) {
        bytes.extend_from_slice(&v.to_le_bytes());
    }
    let tmp = dir.join(format!("{CHECKPOINT_BIN}.tmp"));
    std::fs::File::create(&tmp)
        .and_then(|mut f| f.write_all(&bytes))
        .map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, dir.join(CHECKPOINT_BIN)).map_err(|e| Error::io(dir, e))?;
    let json = serde_json::to_string_pretty(&meta)
        .map_err(|e| Error::Output(format!("checkpoint: {e}")))?;
    let tmp = dir.join(format!("{CHECKPOINT_JSON}.tmp"));
    std::fs::write(&tmp, json).map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, dir.join(CHECKPOINT_JSON)).map_err(|e| Error::io(dir, e))?;
    Ok(())
}

fn read_checkpoint(dir: &Path, params: &BallParams, ball: &Ball) -> Result<Option<BallState>> {
    let path = dir.join(CHECKPOINT_JSON);
    if !path.exists() {
        return Ok(None);
    }
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let meta: Checkpoint = serde_json::from_str(&text)
        .map_err(|e| Error::Config(format!("{}: {e}", path.display())))?;
    // The final time and the solver tolerances may change between a run and its
    // continuation; the physics, the mesh and the step may not.
    let normalized = |p: &BallParams| {
        let mut q = p.clone();
        q.t_end = 0.0;
        q.newton = NewtonSettings::default();
        q.load_rel_tol = 0.0;
        q.geometry_iterations = 0;
        q.geometry_tol = 0.0;
        q.geometry_relaxation = 1.0;
        q.max_halvings = 0;
        q.checkpoint_every = 0;
        q.multifrontal = false;
        q.geometry_fallback = false;
        // A diagnostic that may be switched on at a checkpoint of a no-slip run.
        q.bottom_free_slip = false;
        q
    };
    if normalized(&meta.params) != normalized(params) {
        return Err(Error::Config(format!(
            "{}: the checkpoint was written with other parameters; remove it or use them",
            path.display()
        )));
    }
    let bin = dir.join(CHECKPOINT_BIN);
    let mut bytes = Vec::new();
    std::fs::File::open(&bin)
        .and_then(|mut f| f.read_to_end(&mut bytes))
        .map_err(|e| Error::io(&bin, e))?;
    let n = meta.n_dofs;
    let want = n * 8 * if meta.has_prev { 2 } else { 1 };
    if bytes.len() != want {
        return Err(Error::Config(format!(
            "{}: {} bytes, expected {want}",
            bin.display(),
            bytes.len()
        )));
    }
    let vals: Vec<f64> = bytes
        .chunks_exact(8)
        .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")))
        .collect();
    let fine_dofs = DofHandler::new(&ball.fine, FeQ::Q1, N_FIELDS);
    let x_fine = &vals[..n];
    let mesh = ball.mesh_for(&ball.fine, &fine_dofs, x_fine)?;
    let mut st = ball.state_on(mesh, Some((&ball.fine, &fine_dofs, x_fine)));
    if meta.has_prev {
        let mut p = transfer::interpolate(&ball.fine, &fine_dofs, &vals[n..], &st.mesh, &st.dofs);
        st.cons.distribute(&mut p);
        st.x_prev = Some(p);
    }
    st.step = meta.step;
    st.t = meta.t;
    Ok(Some(st))
}

/// Runs the falling ball.
///
/// With `out = Some(dir)`, every row goes to `dir/series.jsonl` as it is computed and a
/// checkpoint (`checkpoint.json` + `checkpoint.bin`) is written every
/// [`BallParams::checkpoint_every`] steps; with `resume`, the run continues from the checkpoint
/// in `dir` if there is one (rows after it are dropped from the series). `observe` sees the
/// initial state and every step; returning `false` stops the run after that step (e.g. once
/// the contact has been seen).
///
/// A failing step does not lose the run: the rows so far are in the result, whose `error` says
/// what failed (Newton's iteration count and residual history).
///
/// # Errors
/// Invalid parameters, unreadable checkpoints, output errors, and errors of `observe`.
pub fn run(
    params: &BallParams,
    out: Option<&Path>,
    resume: bool,
    observe: &mut dyn FnMut(&StepView) -> Result<bool>,
) -> Result<(BallResult, Vec<StepRow>)> {
    use crate::output::record::{read_series, SeriesWriter, SERIES_FILE};
    params.validate()?;
    let t0 = Instant::now();
    let mut ball = Ball::new(params)?;
    let (mut st, mut rows, mut series) = match (out, resume) {
        (Some(dir), true) => match read_checkpoint(dir, params, &ball)? {
            Some(st) => {
                let old = read_series(&dir.join(SERIES_FILE))?;
                let rows: Vec<StepRow> = old
                    .into_iter()
                    .filter_map(|v| serde_json::from_value::<StepRow>(v).ok())
                    .filter(|r| r.step <= st.step)
                    .collect();
                let mut w = SeriesWriter::create(dir)?;
                for r in &rows {
                    w.write_row(r)?;
                }
                (st, rows, Some(w))
            }
            None => (
                ball.initial_state()?,
                Vec::new(),
                Some(SeriesWriter::create(dir)?),
            ),
        },
        (Some(dir), false) => (
            ball.initial_state()?,
            Vec::new(),
            Some(SeriesWriter::create(dir)?),
        ),
        (None, _) => (ball.initial_state()?, Vec::new(), None),
    };
    let r_load = {
        let st0 = ball.initial_state()?;
        ball.load_residual(&st0)?
    };
    ball.newton_tol = params.load_rel_tol * r_load;
    let mut n_stop = false;
    if rows.is_empty() {
        let mut row = functionals(params, &st.dofs, &st.x);
        row.n_cells = st.mesh.n_active_cells();
        row.substeps = 1;
        if let Some(w) = series.as_mut() {
            w.write_row(&row)?;
        }
        if !observe(&StepView {
            state: &st,
            row: &row,
        })? {
            n_stop = true;
        }
        rows.push(row);
    }
    let mut error = None;
    let n_total = (params.t_end / params.dt).round() as usize;
    while st.step < n_total && !n_stop {
        let ts = Instant::now();
        let k = params.dt;
        let guess = match &st.x_prev {
            Some(p) if params.linear_predictor => {
                st.x.iter().zip(p).map(|(a, b)| 2.0 * a - b).collect()
            }
            Some(_) => st.x.clone(),
            None => st.x.clone(),
        };
        let solved = ball.step(&st, &st.x, guess, k, params.max_halvings);
        let (x_new, its, subs, res, lagged, unconverged) = match solved {
            Ok(s) => s,
            Err(e) => {
                error = Some(format!(
                    "step {} (t = {:.4} → {:.4}) failed: {e}",
                    st.step + 1,
                    st.t,
                    st.t + k
                ));
                break;
            }
        };
        let losses = {
            let locator = params.locator(&st.mesh, &st.dofs, &st.x);
            transfer_losses(params, &st.dofs, &locator, &st.x, &x_new)
        };
        st.x_prev = Some(std::mem::replace(&mut st.x, x_new));
        st.step += 1;
        st.t = st.step as f64 * k;
        let mut row = functionals(params, &st.dofs, &st.x);
        row.transfer_loss = losses.kinetic;
        row.euler_loss = losses.euler;
        row.transfer_strain_loss = losses.strain;
        row.transfer_mass_loss = losses.mass;
        row.step = st.step;
        row.t = st.t;
        row.k = k;
        row.newton_iterations = its;
        row.substeps = subs;
        row.lagged_geometry = lagged;
        row.geometry_unconverged = unconverged;
        row.residual = res;
        row.n_cells = st.mesh.n_active_cells();
        if params.mesh == MeshMode::Interface && st.step.is_multiple_of(params.remesh_every) {
            let new_mesh = ball.mesh_for(&st.mesh, &st.dofs, &st.x)?;
            if new_mesh.cells() != st.mesh.cells() {
                let mut ns = ball.state_on(new_mesh, Some((&st.mesh, &st.dofs, &st.x)));
                ns.step = st.step;
                ns.t = st.t;
                st = ns;
            }
        }
        row.seconds = ts.elapsed().as_secs_f64();
        if params.newton.verbose {
            eprintln!(
                "ball: step {} t = {:.3} Newton {its} (sub {subs}) |R| = {res:.2e} mass err {:.3e} J_v = {:.4} gap = {:.4} vol = {:.5} {:.2} s",
                st.step, st.t, row.mass_error, row.jv, row.gap, row.volume, row.seconds
            );
        }
        if let Some(w) = series.as_mut() {
            w.write_row(&row)?;
        }
        let go_on = observe(&StepView {
            state: &st,
            row: &row,
        })?;
        rows.push(row);
        if let Some(dir) = out {
            let every = params.checkpoint_every;
            if every > 0 && (st.step.is_multiple_of(every) || st.step == n_total) {
                write_checkpoint(dir, params, &ball, &st)?;
            }
        }
        if !go_on {
            break;
        }
    }
    let mut result = BallResult::from_rows(params, &rows);
    result.finished = error.is_none() && st.step >= n_total;
    result.error = error;
    result.n_dofs = st.dofs.n_dofs();
    result.seconds = t0.elapsed().as_secs_f64();
    Ok((result, rows))
}

/// Phase of every active cell (order of [`crate::output::fields::cell_quads`]): 0 fluid,
/// 1 cut, 2 solid, from the phase test at the cell's 3 × 3 corner, edge-midpoint and centre
/// points.
pub fn cell_phases(dofs: &DofHandler, x: &[f64]) -> Vec<u8> {
    let solid = falling_ball();
    let nf = dofs.n_fields();
    let fe = dofs.fe();
    let mut out = Vec::with_capacity(4 * dofs.n_patches());
    for p in 0..dofs.n_patches() {
        let nodes = dofs.patch_points(p);
        let gn = dofs.patch_nodes(p);
        for child in 0..4 {
            let (kx, ky) = ((child & 1) as f64, (child >> 1) as f64);
            let mut n_in = 0;
            for b in 0..3 {
                for a in 0..3 {
                    let r = [(kx + a as f64 / 2.0) / 2.0, (ky + b as f64 / 2.0) / 2.0];
                    let (phi, _) = fe.shape(r);
                    let (mut pt, mut u) = ([0.0; 2], [0.0; 2]);
                    for k in 0..N_NODES {
                        for d in 0..2 {
                            pt[d] += phi[k] * nodes[k][d];
                            u[d] += phi[k] * x[gn[k] * nf + UX + d];
                        }
                    }
                    if solid.contains(initial_point(pt, u)) {
                        n_in += 1;
                    }
                }
            }
            out.push(match n_in {
                0 => 0,
                9 => 2,
                _ => 1,
            });
        }
    }
    out
}

/// The discrete interface: per cell the segment between the zeros of the nodal level set
/// `d(x_i − u_i)` on its edges (for plots).
pub fn interface_segments(dofs: &DofHandler, x: &[f64]) -> Vec<Vec<[f64; 2]>> {
    let solid = falling_ball();
    let nf = dofs.n_fields();
    let phi: Vec<f64> = (0..dofs.n_nodes())
        .map(|i| {
            let p = dofs.node_point(i);
            solid.signed_distance(initial_point(p, [x[i * nf + UX], x[i * nf + UY]]))
        })
        .collect();
    let mut segs = Vec::new();
    for cell in crate::output::fields::cell_quads(dofs) {
        let mut pts = Vec::new();
        for (a, b) in [(0, 1), (1, 3), (3, 2), (2, 0)] {
            let (i, j) = (cell[a], cell[b]);
            if (phi[i] < 0.0) != (phi[j] < 0.0) {
                let s = phi[i] / (phi[i] - phi[j]);
                let (pi, pj) = (dofs.node_point(i), dofs.node_point(j));
                pts.push([pi[0] + s * (pj[0] - pi[0]), pi[1] + s * (pj[1] - pi[1])]);
            }
        }
        if pts.len() >= 2 {
            if pts.len() == 4 {
                segs.push(vec![pts[2], pts[3]]);
            }
            segs.push(vec![pts[0], pts[1]]);
        }
    }
    segs
}

/// Writes a PNG of the mesh with fluid (blue), cut (red) and solid (orange) cells and the
/// discrete interface; `window` zooms.
///
/// # Errors
/// Output errors.
pub fn write_snapshot(
    path: &Path,
    state: &BallState,
    title: &str,
    window: Option<([f64; 2], [f64; 2])>,
) -> Result<()> {
    use crate::output::plot::{write_mesh_picture, MeshPicture};
    let cells = crate::output::fields::cell_quads(&state.dofs);
    let colors: Vec<[u8; 3]> = cell_phases(&state.dofs, &state.x)
        .iter()
        .map(|&c| match c {
            0 => [200, 220, 245],
            1 => [235, 110, 90],
            _ => [250, 190, 90],
        })
        .collect();
    write_mesh_picture(
        path,
        &MeshPicture {
            points: state.dofs.node_points(),
            cells: &cells,
            cell_colors: Some(&colors),
            cell_values: None,
            draw_edges: true,
            window,
            title: title.into(),
            overlay_polylines: interface_segments(&state.dofs, &state.x),
        },
        900,
    )
}

/// Writes the state as VTU: `v`, `u` (vectors), `p`, and per cell the phase (0 fluid, 1 cut,
/// 2 solid).
///
/// # Errors
/// Output errors.
pub fn write_state_vtu(path: &Path, state: &BallState) -> Result<()> {
    let phase: Vec<f64> = cell_phases(&state.dofs, &state.x)
        .iter()
        .map(|&c| f64::from(c))
        .collect();
    crate::output::fields::write_solution(
        path,
        &state.mesh,
        &state.dofs,
        &state.x,
        &[("p", P)],
        &[("v", [VX, VY]), ("u", [UX, UY])],
        &[("phase", &phase)],
    )
}

/// One run for [`write_plots`]: a legend label, its rows and its summary.
pub struct PlotRun<'a> {
    /// Legend entry.
    pub label: String,
    /// The time series.
    pub rows: &'a [StepRow],
    /// The summary (contact and bounce are marked).
    pub result: &'a BallResult,
}

/// Writes the time-series plots (the Fig. 6.6/6.7 analogues) into `dir`:
/// `falling_ball_{jv,vy_mean,volume,mass,gap,wall_stress,solid_stress}.png`, with the contact
/// (C) and bounce (B) of the first run marked, and `falling_ball_energy.png` (the solid's
/// kinetic, strain and potential energy) if a run's series has the energies, the energy
/// budget plots if it has the fluid's terms, and `falling_ball_mass_split.png` (the mass error
/// and its two parts, [`StepRow::material_in_fluid`]) if it has the split. Returns the file
/// names.
///
/// # Errors
/// Output errors.
pub fn write_plots(dir: &Path, runs: &[PlotRun]) -> Result<Vec<String>> {
    use crate::output::plot::{write_line_plot, LinePlot, Series, SeriesStyle};
    type Get = fn(&StepRow) -> f64;
    let specs: [(&str, &str, &str, Get); 7] = [
        ("jv", "J_v = ∫_S v_y dx", "J_v (m³/s)", |r| r.jv),
        (
            "vy_mean",
            "mean vertical velocity J_v / J_vol",
            "v_y (m/s)",
            |r| r.vy_mean,
        ),
        (
            "volume",
            "relative volume J_vol / (π r²)",
            "J_vol / π r²",
            |r| r.volume / (std::f64::consts::PI * RADIUS * RADIUS),
        ),
        (
            "mass",
            "relative mass error (J_mass − ρ̂ π r²) / ρ̂ π r²",
            "relative error",
            |r| r.mass_error / (r.mass - r.mass_error),
        ),
        ("gap", "gap between ball and bottom", "gap (m)", |r| r.gap),
        (
            "wall_stress",
            "wall stress ∫_bottom σ_f n·n",
            "N/m",
            |r| r.wall_stress,
        ),
        (
            "solid_stress",
            "solid stress (∫_S σ_s:σ_s)^½",
            "Pa·m",
            |r| r.solid_stress,
        ),
    ];
    let mut names = Vec::new();
    for (key, title, ylabel, get) in specs {
        let mut plot = LinePlot {
            title: title.into(),
            x_label: "t (s)".into(),
            y_label: ylabel.into(),
            ..Default::default()
        };
        for run in runs {
            plot.series.push(Series {
                label: run.label.clone(),
                points: run.rows.iter().map(|r| (r.t, get(r))).collect(),
                style: SeriesStyle::Line,
            });
        }
        if let Some(first) = runs.first() {
            if let Some(c) = first.result.contact {
                plot.vlines.push((c.t, format!("C {:.3}", c.t)));
            }
            if let Some(b) = first.result.bounce {
                plot.vlines.push((b.t, format!("B {:.3}", b.t)));
            }
        }
        let name = format!("falling_ball_{key}.png");
        write_line_plot(&dir.join(&name), &plot, (900, 560))?;
        names.push(name);
    }
    // The solid's energy budget, for the runs whose series carry it (written since
    // session 18): each run's K + W + P, the first one's parts as well.
    let with_energy: Vec<&PlotRun> = runs
        .iter()
        .filter(|r| r.rows.iter().any(|row| row.potential_energy != 0.0))
        .collect();
    if let Some(first) = with_energy.first() {
        let clip = energy_clip(&with_energy);
        let clipped = |v: f64| v.min(clip);
        let mut plot = energy_plot(
            format!(
                "energy of the solid: kinetic K, strain W, weight P (above the bottom); \
                 clipped at {clip:.0}"
            ),
            first,
        );
        for run in &with_energy {
            plot.series.push(Series {
                label: format!("{}: K + W + P", run.label),
                points: run
                    .rows
                    .iter()
                    .map(|r| (r.t, clipped(r.solid_energy())))
                    .collect(),
                style: SeriesStyle::Line,
            });
        }
        type Part = (&'static str, fn(&StepRow) -> f64);
        let parts: [Part; 3] = [
            ("K", |r| r.kinetic_energy),
            ("W", |r| r.strain_energy),
            ("P", |r| r.potential_energy),
        ];
        for (part, get) in parts {
            plot.series.push(Series {
                label: format!("{}: {part}", first.label),
                points: first.rows.iter().map(|r| (r.t, clipped(get(r)))).collect(),
                style: SeriesStyle::Dashed,
            });
        }
        let name = "falling_ball_energy.png".to_string();
        write_line_plot(&dir.join(&name), &plot, (900, 560))?;
        names.push(name);
    }
    // The whole budget, for the runs whose series carry the fluid's terms (since session 19).
    let with_fluid: Vec<&PlotRun> = runs
        .iter()
        .filter(|r| r.rows.iter().any(|row| row.fluid_kinetic_energy != 0.0))
        .collect();
    if let Some(first) = with_fluid.first() {
        let clip = energy_clip(&with_fluid);
        let clipped = |v: f64| v.min(clip);
        let mut plot = energy_plot(
            format!(
                "energy budget: each run's balance (the sum of the parts), the first's parts \
                 dashed; clipped at {clip:.0}"
            ),
            first,
        );
        for run in &with_fluid {
            let budget = energy_budget(&run.rows);
            plot.series.push(Series {
                label: format!("{}: balance", run.label),
                points: budget.iter().map(|b| (b.t, clipped(b.balance()))).collect(),
                style: SeriesStyle::Line,
            });
        }
        type Part = (&'static str, fn(&EnergyBudget) -> f64);
        let parts: [Part; 7] = [
            ("K + W + P", |b| b.solid),
            ("K_f", |b| b.fluid_kinetic),
            ("∫D", |b| b.viscous),
            ("∫Π", |b| b.pressure),
            ("∫Φ", |b| b.outflow),
            ("Σ transfer", |b| b.transfer),
            ("Σ Euler", |b| b.euler),
        ];
        let budget = energy_budget(&first.rows);
        for (part, get) in parts {
            plot.series.push(Series {
                label: part.to_string(),
                points: budget.iter().map(|b| (b.t, clipped(get(b)))).collect(),
                style: SeriesStyle::Dashed,
            });
        }
        let name = "falling_ball_energy_budget.png".to_string();
        write_line_plot(&dir.join(&name), &plot, (1000, 640))?;
        names.push(name);
        // What the measured parts do not account for: the start's energy minus the balance.
        let mut plot = energy_plot(
            "energy not accounted for: the start's minus the balance (spikes: single steps of W)"
                .into(),
            first,
        );
        for run in &with_fluid {
            let budget = energy_budget(&run.rows);
            let start = budget.first().map_or(0.0, EnergyBudget::balance);
            plot.series.push(Series {
                label: run.label.clone(),
                points: budget
                    .iter()
                    .map(|b| (b.t, (start - b.balance()).clamp(-0.2 * clip, clip)))
                    .collect(),
                style: SeriesStyle::Line,
            });
        }
        let name = "falling_ball_energy_unaccounted.png".to_string();
        write_line_plot(&dir.join(&name), &plot, (900, 560))?;
        names.push(name);
    }
    // Where the mass error sits, for the runs whose series carry the split (since
    // session 22): each run's error (solid line), the material its fluid cells hold and the
    // fluid its solid cells hold (dashed), all relative to the exact mass.
    let with_split: Vec<&PlotRun> = runs
        .iter()
        .filter(|r| r.rows.iter().any(|row| row.material_image != 0.0))
        .collect();
    if !with_split.is_empty() {
        let mut plot = LinePlot {
            title: "mass error = fluid in solid cells − material in fluid cells (relative)".into(),
            x_label: "t (s)".into(),
            y_label: "relative to ρ̂ π r²".into(),
            ..Default::default()
        };
        type Part = (&'static str, fn(&StepRow) -> f64, SeriesStyle);
        let parts: [Part; 3] = [
            ("error", |r| r.mass_error, SeriesStyle::Line),
            (
                "−material in fluid",
                |r| -r.material_in_fluid,
                SeriesStyle::Dashed,
            ),
            (
                "fluid in solid",
                |r| r.foreign_in_solid,
                SeriesStyle::Dashed,
            ),
        ];
        for run in &with_split {
            for (part, get, style) in parts {
                plot.series.push(Series {
                    label: format!("{}: {part}", run.label),
                    points: run
                        .rows
                        .iter()
                        .map(|r| (r.t, get(r) / (r.mass - r.mass_error)))
                        .collect(),
                    style,
                });
            }
        }
        if let Some(c) = with_split[0].result.contact {
            plot.vlines.push((c.t, format!("C {:.3}", c.t)));
        }
        let name = "falling_ball_mass_split.png".to_string();
        write_line_plot(&dir.join(&name), &plot, (1000, 600))?;
        names.push(name);
    }
    Ok(names)
}

/// 1.2× the largest energy at rest of `runs`, where the energy plots clip: single steps with a
/// few extreme quadrature points give spikes of `W` (up to 20× the start's energy on
/// h = 2^-4).
fn energy_clip(runs: &[&PlotRun]) -> f64 {
    1.2 * runs
        .iter()
        .filter_map(|r| r.rows.first())
        .map(StepRow::solid_energy)
        .fold(0.0, f64::max)
}

/// An empty energy plot over time (J/m) with `first`'s contact marked.
fn energy_plot(title: String, first: &PlotRun) -> crate::output::plot::LinePlot {
    let mut plot = crate::output::plot::LinePlot {
        title,
        x_label: "t (s)".into(),
        y_label: "J/m".into(),
        ..Default::default()
    };
    if let Some(c) = first.result.contact {
        plot.vlines.push((c.t, format!("C {:.3}", c.t)));
    }
    plot
}

/// The energy budget at one step: the energies and the time integrals of the fluid's loss
/// rates (viscous dissipation, pressure power, outflow), by the trapezoidal rule over the
/// steps, and the sums of the per-step losses.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize)]
pub struct EnergyBudget {
    /// Time.
    pub t: f64,
    /// The solid's `K + W + P`.
    pub solid: f64,
    /// The fluid's kinetic energy.
    pub fluid_kinetic: f64,
    /// `∫_0^t` viscous dissipation.
    pub viscous: f64,
    /// `∫_0^t` pressure power on the discrete divergence.
    pub pressure: f64,
    /// `∫_0^t` flux out through the open boundaries.
    pub outflow: f64,
    /// The transfer's kinetic energy losses summed over the steps ([`StepRow::transfer_loss`];
    /// its strain energy loss, [`StepRow::transfer_strain_loss`], is left out: too noisy).
    pub transfer: f64,
    /// Backward Euler's dissipation summed over the steps ([`StepRow::euler_loss`]).
    pub euler: f64,
}

impl EnergyBudget {
    /// `K + W + P + K_f + ∫(D + Π + Φ) + Σ transfer + Σ Euler`: the start's energy if every
    /// loss were measured; its fall is the energy lost elsewhere (the material and strain
    /// energy leaving the discrete solid, the solid's transfer of `u`).
    pub fn balance(&self) -> f64 {
        self.solid
            + self.fluid_kinetic
            + self.viscous
            + self.pressure
            + self.outflow
            + self.transfer
            + self.euler
    }
}

/// [`EnergyBudget`] at every row (rows in time order).
pub fn energy_budget(rows: &[StepRow]) -> Vec<EnergyBudget> {
    let mut out: Vec<EnergyBudget> = Vec::with_capacity(rows.len());
    for (i, r) in rows.iter().enumerate() {
        let mut b = EnergyBudget {
            t: r.t,
            solid: r.solid_energy(),
            fluid_kinetic: r.fluid_kinetic_energy,
            ..Default::default()
        };
        if let (Some(prev), Some(pr)) = (out.last(), i.checked_sub(1).map(|j| &rows[j])) {
            let dt = r.t - pr.t;
            b.viscous = prev.viscous + 0.5 * dt * (pr.viscous_dissipation + r.viscous_dissipation);
            b.pressure = prev.pressure + 0.5 * dt * (pr.pressure_power + r.pressure_power);
            b.outflow = prev.outflow + 0.5 * dt * (pr.outflow_power + r.outflow_power);
            b.transfer = prev.transfer + r.transfer_loss;
            b.euler = prev.euler + r.euler_loss;
        }
        out.push(b);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn first_contact_is_the_interpolated_entry_into_the_last_cell_layer() {
        let row = |t: f64, gap: f64| StepRow {
            t,
            gap,
            ..Default::default()
        };
        let h = 0.5f64.powi(5);
        // The gap falls through h between t = 0.95 and 0.96, dips further and rises again
        // above h (a noisy interface): the first crossing counts.
        let rows = [
            row(0.94, 0.05),
            row(0.95, 0.04),
            row(0.96, 0.02),
            row(0.97, 0.04),
            row(0.98, 0.01),
        ];
        let t = first_contact_time(&rows, h).unwrap();
        assert!((t - (0.95 + 0.01 * (0.04 - h) / 0.02)).abs() < 1e-12, "{t}");
        assert_eq!(first_contact_time(&rows[..2], h), None);
        let p = BallParams::default();
        let mut all = vec![row(0.0, 0.6)];
        all.extend_from_slice(&rows);
        assert_eq!(BallResult::from_rows(&p, &all).first_contact, Some(t));
    }

    #[test]
    fn the_modified_patches_mass_is_an_inscribed_polygon_converging_at_order_two() {
        // At rest `J = 1`: the mass error is the error of the discrete solid's area.
        let rel = |level: u8, on_modified: bool, depth: u32| {
            let mut p = BallParams::default();
            p.refinements = level;
            p.functionals_on_modified = on_modified;
            p.functional_depth = depth;
            let mesh = QuadMesh::new(coarse_mesh(), level).unwrap();
            let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
            let x = vec![0.0; dofs.n_dofs()];
            functionals(&p, &dofs, &x).mass_error / exact_mass(&p)
        };
        // On the resolved patches the solid is bounded by chords between points of the circle:
        // below the exact mass on every mesh, and at order ≈ 2 (measured 2.24, 2.35).
        let e: Vec<f64> = (4..=6).map(|l| rel(l, true, 3)).collect();
        assert!(e.iter().all(|&v| v < 0.0), "{e:?}");
        for w in e.windows(2) {
            assert!((w[0] / w[1]).log2() > 1.8, "{e:?}");
        }
        // The point test's error is its rule's: depth d + 2 on level L uses the sub-squares and
        // points of depth d on level L + 2.
        let (a, b) = (rel(3, false, 5), rel(5, false, 3));
        assert!((a - b).abs() <= 1e-12 * a.abs().max(1e-3), "{a} vs {b}");
        assert!((rel(3, false, 3) - a).abs() > 1e-4);
    }

    /// [`functionals`] of the state at rest but for the deformation `u` at the nodes, on the
    /// uniform mesh of level `p.refinements`.
    fn functionals_of_deformation(p: &BallParams, u: &dyn Fn([f64; 2]) -> [f64; 2]) -> StepRow {
        let mesh = QuadMesh::new(coarse_mesh(), p.refinements).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let nf = dofs.n_fields();
        let mut x = vec![0.0; dofs.n_dofs()];
        for i in 0..dofs.n_nodes() {
            let d = u(dofs.node_point(i));
            x[i * nf + UX] = d[0];
            x[i * nf + UY] = d[1];
        }
        functionals(p, &dofs, &x)
    }

    #[test]
    fn the_mass_error_splits_into_misplaced_material_and_the_image_of_the_map() {
        // `mass_error = foreign_in_solid − material_in_fluid + (material_image − ρ̂_s |Ŝ|)`
        // (`StepRow::material_in_fluid`). On the resolved modified patches `x − u` is affine on
        // each triangle and conforming across them, so where it is one-to-one its image covers
        // `Ŝ` once: `material_image` is the exact mass up to rounding. At rest the solid is the
        // inscribed polygon: nothing foreign in it, the missing circle segments are fluid.
        use crate::ips::modified::CrossingRule;
        let split_with =
            |level: u8, on_modified: bool, rule: CrossingRule, u: &dyn Fn([f64; 2]) -> [f64; 2]| {
                let mut p = BallParams::default();
                p.refinements = level;
                p.functionals_on_modified = on_modified;
                p.fsi.crossing_rule = rule;
                let r = functionals_of_deformation(&p, u);
                let m = exact_mass(&p);
                let identity = r.foreign_in_solid - r.material_in_fluid + r.material_image - m;
                assert!(
                    (identity - r.mass_error).abs() <= 1e-12 * m,
                    "level {level}: {identity} vs {}",
                    r.mass_error
                );
                // The moved nodes' own initial points: on `∂Ŝ` at rest and with the node-value
                // rule; with the interpolated one off by the difference of the Q1 interpolant at
                // the moved position and the node's value, at most |∇u| (≤ 0.1 here) times the
                // shift (≤ h, the cell size).
                let h = 0.5f64.powi(level as i32);
                let offset = r.interface_offset_max / h;
                if u([0.1, 0.2]) == [0.0, 0.0] || rule == CrossingRule::NodeValue {
                    assert!(
                        offset < 1e-12,
                        "level {level}: offset {offset} h ({rule:?})"
                    );
                } else if on_modified {
                    assert!(
                        offset > 1e-6 && offset < 0.1,
                        "level {level}: offset {offset} h"
                    );
                }
                eprintln!(
                    "level {level}: interface offset max {offset:.2e} h, mean {:.2e} h",
                    r.interface_offset_mean / h
                );
                (
                    r.mass_error / m,
                    r.material_in_fluid / m,
                    r.foreign_in_solid / m,
                    r.material_image / m - 1.0,
                )
            };
        let split = |level: u8, on_modified: bool, u: &dyn Fn([f64; 2]) -> [f64; 2]| {
            split_with(level, on_modified, CrossingRule::Interpolated, u)
        };
        let rest = |_: [f64; 2]| [0.0, 0.0];
        // Translated by a non-mesh vector and smoothly deformed (|∇u| ≤ 0.1: one-to-one).
        let moved = |y: [f64; 2]| {
            [
                0.013 + 0.02 * y[1],
                -0.21 + 0.05 * (y[0] * y[0] - 0.3 * y[1]),
            ]
        };
        for level in [3, 4] {
            let (e, in_fluid, foreign, image) = split(level, true, &rest);
            assert!(e < 0.0 && foreign.abs() < 1e-13, "{e} {foreign}");
            assert!((in_fluid + e).abs() < 1e-13 && image.abs() < 1e-13);
            let (e, in_fluid, foreign, image) = split(level, true, &moved);
            assert!(image.abs() < 1e-12, "level {level}: image {image}");
            // The deformed polygon is no longer inscribed: both parts appear.
            assert!(in_fluid > 0.0 && foreign > 0.0, "{in_fluid} {foreign}");
            assert!(e.abs() < in_fluid + foreign);
            // The point test: every solid point has its initial point in `Ŝ`.
            let (_, _, foreign, _) = split(level, false, &moved);
            assert!(foreign == 0.0);
            // The node-value rule (the ball's default): the identity and the exact image hold
            // as well, the moved nodes' initial points on `∂Ŝ` (asserted in `split_with`).
            let (e, in_fluid, foreign, image) =
                split_with(level, true, CrossingRule::NodeValue, &moved);
            assert!(image.abs() < 1e-12, "level {level}: image {image}");
            assert!(e.abs() < in_fluid + foreign + 1e-13);
        }
    }

    #[test]
    fn stretch_diagnostic_of_a_uniform_compression() {
        // `u = c x + d`: the solid is the reference ball scaled by `1/(1 − c)` and shifted,
        // compressed uniformly with both principal stretches `1/(1 − c)`; below `1/√3` for
        // `c = −1`. The point test (the Q1 field at the quadrature points) sees it to rounding
        // of the cut rule; on the modified patches the dof values are those of the unmoved
        // nodes, which the moved nodes' P1 field reads at the moved positions, so there only
        // the translation (`c = 0`) is exact.
        for (on_modified, c) in [(false, -0.5), (false, -1.0), (false, 0.0), (true, 0.0)] {
            let mut p = BallParams::default();
            p.refinements = 3;
            p.functionals_on_modified = on_modified;
            let r = functionals_of_deformation(&p, &|y| [c * y[0] + 0.013, c * y[1] - 0.21]);
            let stretch = r.stretch_min.unwrap();
            assert!(
                (stretch - 1.0 / (1.0 - c)).abs() < 1e-7,
                "{on_modified} {c}: {stretch}"
            );
            let below = r.area_below_limit_stretch.unwrap();
            let expected = if c < -0.8 { r.volume } else { 0.0 };
            assert!(
                (below - expected).abs() <= 1e-12,
                "{c}: {below} vs {expected}"
            );
            assert!(r.volume > 0.1);
        }
    }

    #[test]
    fn refreeze_values_are_exact_for_affine_fields_at_the_new_positions() {
        // An affine state `U(x) = A x + b` given by its values at the node positions of the
        // domain frozen at rest (`a`); re-frozen on the domain of the ball moved by `c` (`b`),
        // every node whose position changes gets `U` at its new position (P1 and Q1 reproduce
        // affine fields), every other node keeps its value; moving the nodes with their
        // values instead is off by `A` times the node's shift there.
        let p = BallParams::default();
        let mesh = QuadMesh::new(coarse_mesh(), 3).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let nf = dofs.n_fields();
        let frozen = |c: [f64; 2]| {
            let mut kernel = FullyEulerian::new(FeQ::Q1, p.fsi.clone(), Arc::new(falling_ball()));
            let mut aff = vec![0.0; dofs.n_dofs()];
            for i in 0..dofs.n_nodes() {
                aff[i * nf + UX] = c[0];
                aff[i * nf + UY] = c[1];
            }
            kernel.freeze(&dofs, &aff);
            kernel.modified_patches.expect("locally modified patches")
        };
        let (a, b) = (frozen([0.0, 0.0]), frozen([0.021, -0.037]));
        let (pos_a, pos_b) = (node_positions(&dofs, &a), node_positions(&dofs, &b));
        let affine = |f: usize, y: [f64; 2]| 0.01 * (f as f64 + 1.0) * (y[0] - 2.0 * y[1]) + 0.003;
        let mut x = vec![0.0; dofs.n_dofs()];
        for i in 0..dofs.n_nodes() {
            for f in 0..N_FIELDS {
                x[i * nf + f] = affine(f, pos_a[i]);
            }
        }
        let kept = x.clone();
        let locator = PointLocator::new(&mesh, &dofs);
        let n_changed = refreeze_values(&dofs, &locator, &mut x, &b, &a);
        let expected = (0..dofs.n_nodes())
            .filter(|&i| pos_a[i] != pos_b[i])
            .count();
        assert!(n_changed > 10, "{n_changed}");
        assert_eq!(n_changed, expected);
        let mut kept_err = 0.0f64;
        for i in 0..dofs.n_nodes() {
            for f in 0..N_FIELDS {
                let want = affine(f, pos_b[i]);
                assert!(
                    (x[i * nf + f] - want).abs() < 1e-12,
                    "node {i} field {f}: {} against {want}",
                    x[i * nf + f]
                );
                kept_err = kept_err.max((kept[i * nf + f] - want).abs());
            }
        }
        assert!(kept_err > 1e-4, "{kept_err}");
    }

    #[test]
    fn moved_node_transfer_is_exact_for_affine_fields_at_the_moved_nodes() {
        // An affine old state `U^{n−1}(x) = A x + b` (all five fields; P1 and Q1 reproduce it)
        // and `u^n = u^{n−1} + c`: the IPS map sends every node `x_i` to `x_i − c`, so
        // `Û_i = U^{n−1}(x_i − c)` and `w_i = c/k` exactly — at the moved nodes' own positions.
        // The unmoved-node transfer evaluates at the unmoved position instead: its error at the
        // moved nodes is `A` times the shift of the node.
        let p = BallParams::default();
        let mesh = QuadMesh::new(coarse_mesh(), 3).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let nf = dofs.n_fields();
        let mut kernel = FullyEulerian::new(FeQ::Q1, p.fsi.clone(), Arc::new(falling_ball()));
        kernel.freeze(&dofs, &vec![0.0; dofs.n_dofs()]);
        let patches = kernel
            .modified_patches
            .clone()
            .expect("locally modified patches");
        let affine = |f: usize, y: [f64; 2]| 0.01 * (f as f64 + 1.0) * (y[0] - 2.0 * y[1]) + 0.003;
        // The nodal values of the affine field: at the moved positions on resolved patches.
        let pos = node_positions(&dofs, &patches);
        let mut x_old = vec![0.0; dofs.n_dofs()];
        for i in 0..dofs.n_nodes() {
            for f in 0..N_FIELDS {
                x_old[i * nf + f] = affine(f, pos[i]);
            }
        }
        let c = [0.004, -0.011];
        let mut x = x_old.clone();
        for i in 0..dofs.n_nodes() {
            x[i * nf + UX] += c[0];
            x[i * nf + UY] += c[1];
        }
        let locator = PointLocator::new(&mesh, &dofs);
        let k = 0.01;
        let (flat, at_nodes) =
            transferred_old_modified_parts(&dofs, &locator, &x_old, &x, &patches, &patches);
        let default = transferred_old_nodal(&dofs, &locator, &x_old, &x);
        let mut moved = 0;
        let mut default_err = 0.0f64;
        for (pi, m) in patches.iter().enumerate() {
            let Some(m) = m else { continue };
            let nodes = dofs.patch_nodes(pi);
            for kk in 0..N_NODES {
                let (i, pos) = (nodes[kk], m.nodes[kk]);
                let y = [pos[0] - c[0], pos[1] - c[1]];
                for f in 0..N_FIELDS {
                    assert!(
                        (flat[i * nf + f] - affine(f, y)).abs() < 1e-12,
                        "node {i} field {f} pos {pos:?} moved {} point {:?} got {} want {} at {}",
                        m.moved[kk],
                        dofs.node_point(i),
                        flat[i * nf + f],
                        affine(f, y),
                        at_nodes[i * nf + f]
                    );
                    assert!((at_nodes[i * nf + f] - affine(f, pos)).abs() < 1e-12);
                }
                if m.moved[kk] {
                    moved += 1;
                    default_err = default_err.max((default[i * nf + UY] - affine(UY, y)).abs());
                }
            }
        }
        assert!(moved > 0);
        // The unmoved-node transfer at the moved nodes: off by |A|·shift (1e-4 … 1e-3 here).
        assert!(default_err > 1e-5, "{default_err}");
        let tt = transferred_old_modified(&dofs, &locator, &x_old, &x, k, &patches, &patches);
        for w in tt.frame_velocity.unwrap().iter() {
            for kk in 0..N_NODES {
                assert!((w[kk] - c[0] / k).abs() < 1e-9 && (w[9 + kk] - c[1] / k).abs() < 1e-9);
            }
        }
    }

    /// A smooth old state (all fields, deformation of a few per cent) and a perturbed new one
    /// on `dofs`, the new one with the homogeneous constraints distributed.
    /// The step system of the Jacobian tests: k = 0.01, homogenized free-bottom constraints,
    /// the transfer recomputed at the iterate, `refreeze` as given.
    fn test_step_system<'a>(
        assembler: &'a Assembler<'a>,
        locator: &'a PointLocator<'a>,
        kernel: &'a FullyEulerian,
        x_old: &'a [f64],
        dofs: &DofHandler,
        refreeze: Option<&'a BallParams>,
    ) -> StepSystem<'a> {
        StepSystem {
            assembler,
            locator,
            kernel,
            x_old,
            k: 0.01,
            constraints: constraints(dofs, false).homogenized(),
            fixed_transfer: None,
            explicit: None,
            linearized_at: None,
            refreeze,
        }
    }

    fn smooth_step_states(dofs: &DofHandler) -> (Vec<f64>, Vec<f64>) {
        let nf = dofs.n_fields();
        let smooth = |f: usize, q: [f64; 2]| {
            let a = [0.05, -0.08, 30.0, 0.03, -0.06][f];
            a * ((1.3 + f as f64) * q[0] + 0.7).sin() * (1.1 * q[1] - 0.4 * f as f64).cos()
        };
        let mut x_old = vec![0.0; dofs.n_dofs()];
        let mut x = vec![0.0; dofs.n_dofs()];
        for i in 0..dofs.n_nodes() {
            let q = dofs.node_point(i);
            for f in 0..N_FIELDS {
                x_old[i * nf + f] = smooth(f, q);
                x[i * nf + f] =
                    smooth(f, q) * 1.1 + 0.02 * smooth((f + 1) % N_FIELDS, [q[1], q[0]]);
            }
        }
        constraints(dofs, false).distribute(&mut x);
        (x_old, x)
    }

    /// `‖J d − (R(x + εd) − R(x − εd))/2ε‖ / ‖…‖` of each matrix `J` of `mats` for three random
    /// directions `d` in the deformation only (the transfer and the geometry depend on `u`).
    fn jacobian_errors(sys: &StepSystem, x: &[f64], mats: &[&SparseMatrix]) -> Vec<Vec<f64>> {
        let dofs = sys.assembler.dofs();
        let (n, nf) = (x.len(), dofs.n_fields());
        let mut seed = 7u64;
        let mut rnd = || {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((seed >> 11) as f64 / (1u64 << 53) as f64) - 0.5
        };
        let norm = |v: &[f64]| v.iter().map(|t| t * t).sum::<f64>().sqrt();
        (0..3)
            .map(|_| {
                let mut d: Vec<f64> = (0..n).map(|_| rnd()).collect();
                for i in 0..dofs.n_nodes() {
                    for f in [VX, VY, P] {
                        d[i * nf + f] = 0.0;
                    }
                }
                sys.constraints.set_zero(&mut d);
                let eps = 1e-7;
                let shifted = |s: f64| {
                    let xs: Vec<f64> = x.iter().zip(&d).map(|(a, b)| a + s * eps * b).collect();
                    let mut rs = vec![0.0; n];
                    sys.residual(&xs, &mut rs).unwrap();
                    rs
                };
                let (rp, rm) = (shifted(1.0), shifted(-1.0));
                let fd: Vec<f64> = rp
                    .iter()
                    .zip(&rm)
                    .map(|(a, b)| (a - b) / (2.0 * eps))
                    .collect();
                mats.iter()
                    .map(|a| {
                        let mut jd = vec![0.0; n];
                        a.matvec_into(&d, &mut jd);
                        let diff: Vec<f64> = jd.iter().zip(&fd).map(|(a, b)| a - b).collect();
                        norm(&diff) / norm(&fd)
                    })
                    .collect()
            })
            .collect()
    }

    /// [`jacobian_errors`] of the exact Jacobian `a` below `tol` and of the lagged one `a0`
    /// (without `what`) above a hundred times that error, for each direction.
    fn assert_exact_against_lagged(
        sys: &StepSystem,
        x: &[f64],
        a: &SparseMatrix,
        a0: &SparseMatrix,
        tol: f64,
        what: &str,
    ) {
        for e in jacobian_errors(sys, x, &[a, a0]) {
            eprintln!(
                "relative error of J d: {:.3e} with {what}, {:.3e} without",
                e[0], e[1]
            );
            assert!(e[0] < tol, "{}", e[0]);
            assert!(e[1] > 100.0 * e[0], "{} {}", e[1], e[0]);
        }
    }

    #[test]
    fn newton_transfer_jacobian_matches_finite_differences() {
        // The smooth states on h = 2^-3, the domain frozen at the new state: the step system
        // with the transfer recomputed at the iterate (BallParams::newton_transfer) has the
        // Jacobian J = ∂R/∂U including the transfer's derivative. Checked along random
        // directions against central differences of the residual; without the derivative the
        // same check is off by a multiple (the old, lagged Jacobian).
        let p = BallParams::default();
        let mesh = QuadMesh::new(coarse_mesh(), 3).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let (x_old, x) = smooth_step_states(&dofs);
        let mut kernel = FullyEulerian::new(FeQ::Q1, p.fsi.clone(), Arc::new(falling_ball()));
        kernel.freeze(&dofs, &x);
        let assembler = Assembler::new(&dofs);
        let locator = PointLocator::new(&mesh, &dofs);
        let sys = test_step_system(&assembler, &locator, &kernel, &x_old, &dofs, None);
        let mut a = sys.new_matrix();
        let mut r = vec![0.0; x.len()];
        sys.jacobian(&x, &mut a, &mut r).unwrap();
        // The same Jacobian without the transfer's derivative.
        let mut a0 = sys.new_matrix();
        let mut k0 = kernel.clone();
        k0.time = Some(transferred_old(&dofs, &locator, &x_old, &x, 0.01));
        assembler.assemble_system(&k0, &sys.constraints, Some(&x), &mut a0, &mut r, false);
        assert_exact_against_lagged(&sys, &x, &a, &a0, 1e-5, "the transfer's derivative");
    }

    #[test]
    fn linearized_transfer_is_the_transfer_to_second_order() {
        // Continued linearly from x* (BallParams::linearized_transfer), the transfer equals the
        // exact one at x* and differs from it at x* + s d by O(s²) (halving s quarters the
        // difference), while the fixed transfer differs by O(s). The shifts are small enough
        // that no transferred point crosses an edge of the old mesh (where the exact transfer
        // kinks: at s = 1e-4 some do, and the maximum difference is then O(s) there too).
        let mesh = QuadMesh::new(coarse_mesh(), 3).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let (x_old, x) = smooth_step_states(&dofs);
        let locator = PointLocator::new(&mesh, &dofs);
        let k = 0.01;
        let t = transferred_old_with_derivative(&dofs, &locator, &x_old, &x, k);
        let u_star = FullyEulerian::local_deformations(&dofs, &x);
        let diff = |a: &TimeTerms, b: &TimeTerms| {
            let mut m = 0.0f64;
            for (pa, pb) in a.old.iter().zip(b.old.iter()) {
                for c in 0..45 {
                    m = m.max((pa[c] - pb[c]).abs());
                }
            }
            let (wa, wb) = (
                a.frame_velocity.as_ref().unwrap(),
                b.frame_velocity.as_ref().unwrap(),
            );
            for (pa, pb) in wa.iter().zip(wb.iter()) {
                for j in 0..18 {
                    m = m.max((pa[j] - pb[j]).abs() * k);
                }
            }
            m
        };
        assert_eq!(diff(&linearized_transfer(&t, &dofs, &u_star, &x), &t), 0.0);
        let nf = dofs.n_fields();
        let errors: Vec<(f64, f64)> = [1e-6, 5e-7]
            .iter()
            .map(|&s| {
                let mut xs = x.clone();
                for i in 0..dofs.n_nodes() {
                    let q = dofs.node_point(i);
                    xs[i * nf + UX] += s * (3.0 * q[1]).sin();
                    xs[i * nf + UY] += s * (2.0 * q[0]).cos();
                }
                let exact = transferred_old(&dofs, &locator, &x_old, &xs, k);
                let lin = linearized_transfer(&t, &dofs, &u_star, &xs);
                let fixed = TimeTerms {
                    frame_velocity: exact.frame_velocity.clone(),
                    ..t.clone()
                };
                (diff(&lin, &exact), diff(&fixed, &exact))
            })
            .collect();
        eprintln!("linearized / fixed transfer errors at s, s/2: {errors:?}");
        let (lin_ratio, fixed_ratio) = (errors[0].0 / errors[1].0, errors[0].1 / errors[1].1);
        assert!((3.5..4.5).contains(&lin_ratio), "{lin_ratio}");
        assert!((1.8..2.2).contains(&fixed_ratio), "{fixed_ratio}");
        assert!(errors[0].0 < 1e-2 * errors[0].1);
    }

    #[test]
    fn shape_derivative_makes_the_refrozen_jacobian_exact() {
        // The smooth states on h = 2^-4 with the modified patches re-shaped at every
        // evaluation (BallParams::newton_geometry) and the transfer in Newton: the residual of
        // an iterate is that of its own interface positions. With the moved nodes' shape
        // derivative J d matches central differences of that residual; without it (the
        // frozen-domain Jacobian) it is off by the geometry's part.
        let mut p = BallParams::default();
        p.refinements = 4;
        p.newton_geometry = true;
        let mesh = QuadMesh::new(coarse_mesh(), 4).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let (x_old, x) = smooth_step_states(&dofs);
        let mut kernel = FullyEulerian::new(FeQ::Q1, p.fsi.clone(), Arc::new(falling_ball()));
        kernel.shape_derivative = true;
        kernel.freeze(&dofs, &wall_affiliation(&p, &dofs, &x));
        let assembler = Assembler::new(&dofs);
        let locator = PointLocator::new(&mesh, &dofs);
        let sys = test_step_system(&assembler, &locator, &kernel, &x_old, &dofs, Some(&p));
        let mut a = sys.new_matrix();
        let mut r = vec![0.0; x.len()];
        sys.jacobian(&x, &mut a, &mut r).unwrap();
        let mut k0 = kernel.clone();
        k0.shape_derivative = false;
        let sys0 = StepSystem {
            kernel: &k0,
            constraints: sys.constraints.clone(),
            ..sys
        };
        let mut a0 = sys0.new_matrix();
        sys0.jacobian(&x, &mut a0, &mut r).unwrap();
        let m = kernel.modified_patches.as_ref().unwrap();
        // Re-shaped at the frozen state itself, every patch keeps its geometry to the bit (the
        // next geometric iteration then starts converged).
        let mut same = kernel.clone();
        same.reshape(&dofs, &wall_affiliation(&p, &dofs, &x));
        assert_eq!(same.modified_patches.as_deref(), Some(m.as_ref()));
        let live = same.patch_flags.as_ref().unwrap().iter().flatten().count();
        assert_eq!(live, m.iter().flatten().count());
        let resolved = m.iter().flatten().filter(|m| m.resolved).count();
        assert!(resolved > 10, "{resolved} resolved patches");
        assert_exact_against_lagged(&sys0, &x, &a, &a0, 1e-4, "the shape derivative");
    }

    #[test]
    fn a_singular_column_is_located_in_the_error() {
        let mesh = QuadMesh::new(coarse_mesh(), 2).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let nf = dofs.n_fields();
        let node = dofs.n_nodes() / 3;
        let mut x = vec![0.0; dofs.n_dofs()];
        x[node * nf + UY] = -0.25;
        let e = Error::LinearSolver {
            solver: "multifrontal".into(),
            reason: format!(
                "matrix is singular: column {} (ordered position 7) is zero",
                node * nf + P
            ),
        };
        let p = dofs.node_point(node);
        let msg = locate_singular_column(e, &dofs, &x).to_string();
        assert!(
            msg.contains(&format!(
                "node {node} at ({:.5}, {:.5}), field {P}",
                p[0], p[1]
            )),
            "{msg}"
        );
        assert!(
            msg.contains(&format!("initial point ({:.5}, {:.5})", p[0], p[1] + 0.25)),
            "{msg}"
        );
        // Other errors, and columns beyond the system, are passed on unchanged.
        let other = Error::Output("x".into());
        assert_eq!(
            locate_singular_column(other, &dofs, &x).to_string(),
            "output: x"
        );
        let beyond = Error::LinearSolver {
            solver: "lu".into(),
            reason: format!("column {} is zero", dofs.n_dofs() + nf),
        };
        let text = beyond.to_string();
        assert_eq!(locate_singular_column(beyond, &dofs, &x).to_string(), text);
    }

    #[test]
    fn wall_refinements_refine_the_bottom_strip_and_scale_the_film() {
        // h = 2^-3 with two wall levels: the cells touching y < -1 + 0.25 have size 2^-5, the
        // ones above the 2:1 transition 2^-3; the wall film counts in the strip's cells.
        let mut p = BallParams::default();
        p.refinements = 3;
        p.wall_refinements = 2;
        p.wall_film = 0.5;
        assert!(p.validate().is_ok());
        assert_eq!(p.h_wall(), 0.5f64.powi(5));
        let mesh = uniform_mesh(&p).unwrap();
        let size = |c: usize| {
            let v = mesh.cell_vertices(c);
            let ys = v.iter().map(|q| q[1]);
            (
                ys.clone().fold(f64::INFINITY, f64::min),
                v.iter().map(|q| q[0]).fold(f64::NEG_INFINITY, f64::max)
                    - v.iter().map(|q| q[0]).fold(f64::INFINITY, f64::min),
            )
        };
        for c in 0..mesh.n_active_cells() {
            let (lowest, w) = size(c);
            if lowest < -0.75 - 1e-12 {
                assert!(
                    (w - p.h_wall()).abs() < 1e-12,
                    "cell at y = {lowest}: size {w}"
                );
            }
            if lowest > -0.5 + 1e-12 {
                assert!((w - p.h()).abs() < 1e-12, "cell at y = {lowest}: size {w}");
            }
        }
        // The ball 0.05 below the wall: the active wall nodes' initial points lie 0.5 h_wall
        // outside the reference disk, every bottom node is fluid in the affiliation.
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let nf = dofs.n_fields();
        let mut x = vec![0.0; dofs.n_dofs()];
        for i in 0..dofs.n_nodes() {
            x[i * nf + UY] = -0.65;
        }
        let (c, active) = step_constraints(&p, &dofs, &x);
        assert!(!active.is_empty());
        c.distribute(&mut x);
        let solid = falling_ball();
        let xa = wall_affiliation(&p, &dofs, &x);
        let mut closest = f64::INFINITY;
        for &i in &active {
            let pt = dofs.node_point(i);
            let big_x = initial_point(pt, [x[i * nf + UX], x[i * nf + UY]]);
            closest = closest.min((big_x[0].hypot(big_x[1]) - RADIUS) / p.h_wall());
            let xa_i = initial_point(pt, [xa[i * nf + UX], xa[i * nf + UY]]);
            assert!(!solid.contains(xa_i), "node {pt:?} solid");
        }
        assert!((closest - 0.5).abs() < 1e-9, "film {closest} h_wall");
        // Refused where it does not apply.
        let mut q = p.clone();
        q.mesh = MeshMode::Interface;
        assert!(q.validate().is_err());
        q = p.clone();
        q.wall_refinements = 7;
        assert!(q.validate().is_err());
    }

    #[test]
    fn wall_film_keeps_the_bottom_nodes_outside_the_reference_ball() {
        let mut p = BallParams::default();
        p.refinements = 3;
        let mesh = QuadMesh::new(coarse_mesh(), 3).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let nf = dofs.n_fields();
        // The ball translated by 0.65 down: its bottom 0.05 below the wall.
        let mut x = vec![0.0; dofs.n_dofs()];
        for i in 0..dofs.n_nodes() {
            x[i * nf + UY] = -0.65;
        }
        let solid = falling_ball();
        let base = constraints(&dofs, false).n_constraints();
        p.wall_film = 0.0;
        let (c, active) = step_constraints(&p, &dofs, &x);
        assert!(active.is_empty());
        assert_eq!(c.n_constraints(), base);
        p.wall_film = 0.1;
        let (c, active) = step_constraints(&p, &dofs, &x);
        assert!(!active.is_empty());
        assert_eq!(c.n_constraints(), base + 2 * active.len());
        let mut y = x.clone();
        c.distribute(&mut y);
        let r_min = RADIUS + 0.1 * p.h();
        for i in 0..dofs.n_nodes() {
            let pt = dofs.node_point(i);
            if pt[1] > -1.0 + 1e-12 {
                continue;
            }
            let big_x = initial_point(pt, [y[i * nf + UX], y[i * nf + UY]]);
            let norm = (big_x[0] * big_x[0] + big_x[1] * big_x[1]).sqrt();
            if active.contains(&i) {
                assert!(norm >= r_min - 1e-12, "node {pt:?}: |X| = {norm}");
                assert!(!solid.contains(big_x));
            }
            // The affiliation never holds a solid bottom node.
            let xa = wall_affiliation(&p, &dofs, &y);
            let xa_i = initial_point(pt, [xa[i * nf + UX], xa[i * nf + UY]]);
            assert!(!solid.contains(xa_i), "node {pt:?} solid");
        }
        // Nodes directly under the ball's centre are active, far ones not.
        let at = |x0: f64| {
            (0..dofs.n_nodes())
                .find(|&i| {
                    let q = dofs.node_point(i);
                    (q[0] - x0).abs() < 1e-12 && q[1] < -1.0 + 1e-12
                })
                .unwrap()
        };
        assert!(active.contains(&at(0.0)));
        assert!(!active.contains(&at(0.875)));
        // BallParams::newton_geometry: the constraint linearized at x, u_i = g(u_a) to first
        // order. At x itself it gives the held values; perturbing the nodes above moves the
        // wall nodes as g does, to O(s²) (a second-order remainder: quartered when s halves).
        let mut q = p.clone();
        q.newton_geometry = true;
        let (cl, active_l) = step_constraints(&q, &dofs, &x);
        assert_eq!(active_l, active);
        let mut yl = x.clone();
        cl.distribute(&mut yl);
        assert!(y.iter().zip(&yl).all(|(a, b)| (a - b).abs() < 1e-14));
        let errors: Vec<f64> = [1e-3, 5e-4]
            .iter()
            .map(|&s| {
                let mut xs = x.clone();
                for i in 0..dofs.n_nodes() {
                    let pt = dofs.node_point(i);
                    xs[i * nf + UX] += s * (5.0 * pt[0]).sin();
                    xs[i * nf + UY] += s * (3.0 * pt[0]).cos();
                }
                let (held, _) = step_constraints(&p, &dofs, &xs);
                let (mut exact, mut lin) = (xs.clone(), xs.clone());
                held.distribute(&mut exact);
                cl.distribute(&mut lin);
                active
                    .iter()
                    .flat_map(|&i| [i * nf + UX, i * nf + UY])
                    .map(|d| (exact[d] - lin[d]).abs())
                    .fold(0.0, f64::max)
            })
            .collect();
        let ratio = errors[0] / errors[1];
        assert!((3.5..4.5).contains(&ratio), "{errors:?}");
    }

    #[test]
    fn bottom_free_slip_fixes_only_the_normal_velocity_on_the_bottom() {
        let mesh = QuadMesh::new(coarse_mesh(), 3).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let nf = dofs.n_fields();
        let mut p = BallParams::default();
        p.refinements = 3;
        p.wall_film = 0.0;
        let x = vec![0.0; dofs.n_dofs()];
        for free_slip in [false, true] {
            p.bottom_free_slip = free_slip;
            let (c, _) = step_constraints(&p, &dofs, &x);
            let d = constraints_with(&dofs, false, free_slip);
            let mut n_bottom = 0;
            for i in 0..dofs.n_nodes() {
                let pt = dofs.node_point(i);
                let bottom = pt[1] < -1.0 + 1e-12;
                n_bottom += usize::from(bottom);
                for cons in [&c, &d] {
                    assert_eq!(cons.is_constrained(i * nf + VY), bottom, "{pt:?}");
                    assert_eq!(
                        cons.is_constrained(i * nf + VX),
                        bottom && !free_slip,
                        "{pt:?}"
                    );
                    assert!(!cons.is_constrained(i * nf + UX) && !cons.is_constrained(i * nf + P));
                }
            }
            assert_eq!(n_bottom, 17);
            let fixed = if free_slip { 1 } else { 2 };
            assert_eq!(c.n_constraints(), fixed * n_bottom);
        }
        // The default is no-slip, and old parameter files read as no-slip.
        assert!(!BallParams::default().bottom_free_slip);
        let mut v = serde_json::to_value(BallParams::default()).unwrap();
        v.as_object_mut().unwrap().remove("bottom_free_slip");
        let q: BallParams = serde_json::from_value(v).unwrap();
        assert!(!q.bottom_free_slip);
    }

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        let p = BallParams::default();
        p.validate().unwrap();
        let mut q = p.clone();
        q.dt = -1.0;
        let e = q.validate().unwrap_err().to_string();
        assert!(e.contains("dt"), "{e}");
        let mut q = p.clone();
        q.refinements = 0;
        assert!(q
            .validate()
            .unwrap_err()
            .to_string()
            .contains("refinements"));
        for d in [0.0, 1.0, f64::NAN] {
            let mut q = p.clone();
            q.fsi.solid_det_min = d;
            let e = q.validate().unwrap_err().to_string();
            assert!(e.contains("solid-det-min"), "{e}");
        }
        for r in [0.0, 1.5, f64::NAN] {
            let mut q = p.clone();
            q.refactor_rate = r;
            let e = q.validate().unwrap_err().to_string();
            assert!(e.contains("refactor-rate"), "{e}");
        }
    }

    #[test]
    fn resting_ball_has_exact_volume_up_to_quadrature() {
        let mut p = BallParams::default();
        p.refinements = 4;
        let ball = Ball::new(&p).unwrap();
        let st = ball.initial_state().unwrap();
        let row = functionals(&p, &st.dofs, &st.x);
        let vol = std::f64::consts::PI * RADIUS * RADIUS;
        assert!((row.volume - vol).abs() < 2e-3 * vol, "{}", row.volume);
        assert!((row.gap - 0.6).abs() < 1e-12, "{}", row.gap);
        assert_eq!(row.jv, 0.0);
        // Energies: at rest only the weight's, m γ_s (y_c + 1) with the centre at y_c = 0.
        let m = exact_mass(&p);
        assert_eq!((row.kinetic_energy, row.strain_energy), (0.0, 0.0));
        let pot = m * p.fsi.gravity;
        assert!(
            (row.potential_energy - pot).abs() < 2e-3 * pot,
            "{}",
            row.potential_energy
        );
        // A uniform velocity: ½ m |v|²; a uniform dilation F̂ = s I about the centre (the
        // ball of radius s r): St. Venant–Kirchhoff's ½ (μ + λ)(s² − 1)² per reference area.
        let nf = st.dofs.n_fields();
        let s_dil = 1.05;
        let mut x = st.x.clone();
        for i in 0..st.dofs.n_nodes() {
            let q = st.dofs.node_point(i);
            x[i * nf + VX] = 0.3;
            x[i * nf + VY] = -0.5;
            x[i * nf + UX] = (1.0 - 1.0 / s_dil) * q[0];
            x[i * nf + UY] = (1.0 - 1.0 / s_dil) * q[1];
        }
        let row = functionals(&p, &st.dofs, &x);
        let kin = 0.5 * m * (0.3f64.powi(2) + 0.5f64.powi(2));
        assert!(
            (row.kinetic_energy - kin).abs() < 5e-3 * kin,
            "{}",
            row.kinetic_energy
        );
        let w = 0.5 * (p.fsi.mu_s + p.fsi.lambda_s) * (s_dil * s_dil - 1.0).powi(2);
        let strain = w * vol;
        assert!(
            (row.strain_energy - strain).abs() < 5e-3 * strain,
            "{} against {strain}",
            row.strain_energy
        );
    }

    #[test]
    fn fluid_energy_terms_of_linear_fields() {
        // Solid and fluid points partition Ω (their weights sum to its area 4), and on linear
        // fields (interpolated exactly by Q1 on the unmodified mesh) the fluid's terms are the
        // closed forms.
        for on_modified in [false, true] {
            let mut p = BallParams::default();
            p.refinements = 3;
            p.functionals_on_modified = on_modified;
            let ball = Ball::new(&p).unwrap();
            let st = ball.initial_state().unwrap();
            let nf = st.dofs.n_fields();
            let (rho, mu) = (p.fsi.rho_f, p.fsi.rho_f * p.fsi.nu_f);
            let close = |a: f64, b: f64| (a - b).abs() <= 1e-10 * b.abs().max(1.0);
            // Uniform v = (0.3, −0.5): K_f = ½ ρ |v|² |F|; the flux ½ ρ |v|² ∫ v·n = −½ ρ |v|²
            // (the top's outflow −0.5 · 2; the sides' cancel), no dissipation.
            let mut x = st.x.clone();
            for i in 0..st.dofs.n_nodes() {
                x[i * nf + VX] = 0.3;
                x[i * nf + VY] = -0.5;
            }
            let row = functionals(&p, &st.dofs, &x);
            let fluid_area = 4.0 - row.volume;
            let v2 = 0.3f64.powi(2) + 0.5f64.powi(2);
            assert!(
                close(row.fluid_kinetic_energy, 0.5 * rho * v2 * fluid_area),
                "{on_modified}: {} against {}",
                row.fluid_kinetic_energy,
                0.5 * rho * v2 * fluid_area
            );
            assert!(
                close(row.outflow_power, -0.5 * rho * v2),
                "{}",
                row.outflow_power
            );
            assert!(close(row.viscous_dissipation, 0.0) && close(row.pressure_power, 0.0));
            if on_modified {
                // The modified patches' nodes are moved to the interface: a linear field
                // sampled at the mesh nodes is not linear on their triangles.
                continue;
            }
            // Straining flow v = a (x, −y): 2μ ε:ε = 4 μ a²; through the sides and the top
            // ½ ρ ∫|v|² v·n = (4/3) ρ a³ and ∫(∇vᵀn)·v = 6 a².
            let a = 0.2;
            for i in 0..st.dofs.n_nodes() {
                let q = st.dofs.node_point(i);
                x[i * nf + VX] = a * q[0];
                x[i * nf + VY] = -a * q[1];
                x[i * nf + P] = 2.0;
            }
            let row = functionals(&p, &st.dofs, &x);
            let d = 4.0 * mu * a * a * fluid_area;
            assert!(
                close(row.viscous_dissipation, d),
                "{} against {d}",
                row.viscous_dissipation
            );
            let flux = 4.0 / 3.0 * rho * a.powi(3) - 6.0 * mu * a * a;
            assert!(
                close(row.outflow_power, flux),
                "{} against {flux}",
                row.outflow_power
            );
            assert!(close(row.pressure_power, 0.0), "{}", row.pressure_power);
            // Expansion v = (a x, 0) under p = 2: −∫_F p div v = −2 a |F|.
            for i in 0..st.dofs.n_nodes() {
                x[i * nf + VY] = 0.0;
            }
            let row = functionals(&p, &st.dofs, &x);
            let pw = -2.0 * a * fluid_area;
            assert!(
                close(row.pressure_power, pw),
                "{} against {pw}",
                row.pressure_power
            );
        }
    }

    #[test]
    fn transfer_damping_is_second_order_with_q1_and_fourth_with_q2() {
        // A smooth velocity (vanishing to second order on ∂Ω, so the clamped boundary points
        // do not matter) shifted by a third of a cell: the nodal transfer's loss of kinetic
        // energy per step is Q1 interpolation's diffusion `∝ h²`; the patch's biquadratic
        // interpolant damps at fourth order (measured, J/m per step at h = 2^-3, 2^-4, 2^-5:
        // Q1 7.81, 2.05, 0.520, rates 1.93, 1.98; Q2 0.351, 0.0232, 0.00147, rates 3.92,
        // 3.98). A uniform velocity change Δv at rest shows up as backward Euler's
        // ½ ρ |Δv|² |Ω| alone (the transfer is the identity: no mass or strain lost).
        let field = |q: [f64; 2]| {
            let b = (1.0 - q[0] * q[0]).powi(2) * (1.0 - q[1] * q[1]).powi(2);
            [b * (2.0 * q[0]).cos(), b * (1.5 * q[1] + 0.3).sin()]
        };
        let loss = |level: u8, q2: bool| {
            let mut p = BallParams::default();
            p.refinements = level;
            p.transfer_eval = if q2 {
                TransferEval::Q2
            } else {
                TransferEval::Q1
            };
            let ball = Ball::new(&p).unwrap();
            let st = ball.initial_state().unwrap();
            let nf = st.dofs.n_fields();
            let h = p.h();
            let mut x_old = st.x.clone();
            for i in 0..st.dofs.n_nodes() {
                let v = field(st.dofs.node_point(i));
                x_old[i * nf + VX] = v[0];
                x_old[i * nf + VY] = v[1];
            }
            let mut x = x_old.clone();
            for i in 0..st.dofs.n_nodes() {
                x[i * nf + UX] += 0.3 * h;
                x[i * nf + UY] -= 0.2 * h;
            }
            let locator = p.locator(&st.mesh, &st.dofs, &x_old);
            transfer_losses(&p, &st.dofs, &locator, &x_old, &x).kinetic
        };
        let rate = |a: f64, b: f64| (a / b).log2();
        let (q1_3, q1_4, q1_5) = (loss(3, false), loss(4, false), loss(5, false));
        let (q2_3, q2_4, q2_5) = (loss(3, true), loss(4, true), loss(5, true));
        let (r1, r2) = (rate(q1_4, q1_5), rate(q2_4, q2_5));
        assert!(
            q1_5 > 0.0 && (1.8..2.3).contains(&r1),
            "Q1 losses {q1_3:.3e} {q1_4:.3e} {q1_5:.3e}, rate {r1:.2}"
        );
        assert!(
            q2_5.abs() < 0.05 * q1_5 && r2 > 3.5,
            "Q2 losses {q2_3:.3e} {q2_4:.3e} {q2_5:.3e}, rate {r2:.2}"
        );
        // At rest, a uniform velocity change: the transfer loses nothing.
        let mut p = BallParams::default();
        p.refinements = 3;
        let ball = Ball::new(&p).unwrap();
        let st = ball.initial_state().unwrap();
        let nf = st.dofs.n_fields();
        let mut x = st.x.clone();
        for i in 0..st.dofs.n_nodes() {
            x[i * nf + VY] = -0.1;
        }
        let locator = p.locator(&st.mesh, &st.dofs, &st.x);
        let l = transfer_losses(&p, &st.dofs, &locator, &st.x, &x);
        let (tl, el) = (l.kinetic, l.euler);
        assert!(l.mass.abs() < 1e-12 && l.strain.abs() < 1e-12, "{l:?}");
        let e = 0.5 * p.fsi.rho_f * 0.01 * 4.0;
        assert!(
            tl.abs() < 1e-12 && (el - e).abs() < 1e-9 * e,
            "{tl} {el} against {e}"
        );
    }

    #[test]
    fn energy_budget_integrates_the_loss_rates() {
        // Energy moving from the solid into viscous dissipation at a linear rate 2 t, into the
        // pressure and out of the fluid at rate 1 (trapezoidal rule exact for linear rates),
        // per-step losses summed.
        let rows: Vec<StepRow> = (0..=20)
            .map(|i| {
                let t = 0.05 * i as f64;
                StepRow {
                    t,
                    potential_energy: 10.0 - t * t,
                    viscous_dissipation: 2.0 * t,
                    pressure_power: 1.0,
                    fluid_kinetic_energy: -t,
                    transfer_loss: if i > 0 { 0.5 } else { 0.0 },
                    euler_loss: if i > 0 { 0.25 } else { 0.0 },
                    ..Default::default()
                }
            })
            .collect();
        let b = energy_budget(&rows);
        let last = b.last().unwrap();
        assert!((last.viscous - 1.0).abs() < 1e-12, "{last:?}");
        assert!((last.pressure - 1.0).abs() < 1e-12, "{last:?}");
        assert!((last.transfer - 10.0).abs() < 1e-12 && (last.euler - 5.0).abs() < 1e-12);
        // The solid's energy 10 − t², the fluid's −t, the rates 2t and 1, the per-step losses
        // 0.5 and 0.25 (20 steps per second): the balance rises as 15 t.
        assert!(
            b.iter()
                .all(|b| (b.balance() - 10.0 - 15.0 * b.t).abs() < 1e-9),
            "{b:?}"
        );
    }

    #[test]
    fn turning_points_of_a_bounce() {
        let rows: Vec<StepRow> = (0..40)
            .map(|i| {
                let t = i as f64 * 0.1;
                StepRow {
                    t,
                    jv: (t - 1.0).powi(2) - 1.0 + if t > 2.0 { 2.0 * (t - 2.0) } else { 0.0 },
                    ..Default::default()
                }
            })
            .collect();
        let (c, _) = turning_points(&rows);
        let c = c.unwrap();
        assert!(
            (c.t - 1.0).abs() < 1e-9 && (c.jv + 1.0).abs() < 1e-9,
            "{c:?}"
        );
    }
}
