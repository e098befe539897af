//! The stationary fsi-1 benchmark of Turek & Hron in the Fully Eulerian formulation (seed
//! §6.6.2, Table 6.2): parabolic inflow with mean velocity `Ū = 0.2` around the rigid cylinder
//! with the elastic bar attached, solved monolithically with Newton's method.
//!
//! # Functionals (forces in N/m, on cylinder *and* bar)
//! * Residual (Babuška–Miller): `F = -R(U_h)(Ψ_h)` with `Ψ_h = e_x` (drag) or `e_y` (lift) at
//!   the velocity nodes on the cylinder and zero elsewhere, `R` the full monolithic residual.
//!   In the stationary limit this is the force on the whole obstacle (seed §6.6.2: the bar's
//!   own stress divergence integrates to zero).
//! * Boundary integral: `F = -∫_{Γ_circle} σ n ds` with the fluid's outward normal and `σ` the
//!   fluid stress where the circle is wetted and the solid stress on the bar's base (seed §6.6.2,
//!   the reformulation over the fixed circle).
//! * `u(A)`: the deformation of the material point `A = (0.6, 0.2)`.
//!
//! The mesh is the Turek–Hron channel's quadtree mesh, whose lines are *not* aligned with the
//! bar's edges `y = 0.19, 0.21` (grid lines at `y = 0.2 ± k·0.1/2^l`), as an Eulerian code meets
//! the benchmark.

use super::csm::{self, ids, TIP};
use crate::adapt::estimator::DwrEstimate;
use crate::assembly::Assembler;
use crate::error::{Error, Result};
use crate::fe::values::FaceValues;
use crate::fe::{AffineConstraints, DofHandler, FeQ, N_NODES};
use crate::ips::modified::ModifiedPatch;
use crate::ips::reference_solid::{turek_hron_bar, TUREK_HRON_BAR_RECTANGLE};
use crate::ips::ReferenceSolid;
use crate::mesh::coarse::CoarseMesh;
use crate::mesh::QuadMesh;
use crate::physics::fully_eulerian::{FsiParams, FullyEulerian, N_FIELDS, P, UX, UY, VX, VY};
use crate::physics::solid_law::SolidLaw;
use crate::solver::direct::{DirectSolver, LinearSolver};
use crate::solver::lagged::{LaggedSettings, LaggedSolver, LaggedStats};
use crate::solver::multifrontal::MultifrontalSolver;
use crate::solver::newton::{self, AssembledSystem, NewtonReport, NewtonSettings};
use crate::solver::scaled::ScaledSolver;
use nalgebra::Matrix2;
use std::sync::Arc;
use std::time::Instant;

/// Reference values (BENCHMARKS §2.2).
pub mod reference {
    /// Drag (N/m), seed / Featflow.
    pub const DRAG: f64 = 14.2940;
    /// Lift (N/m), Turek–Hron 2006.
    pub const LIFT: f64 = 0.7638;
    /// `u_x(A)` (m).
    pub const UX_A: f64 = 2.2700e-5;
    /// `u_y(A)` (m).
    pub const UY_A: f64 = 8.2090e-4;
    /// The seed's Fully Eulerian drag on uniform Q1 meshes (Table 6.2): (mesh size, dofs,
    /// boundary, residual).
    pub const SEED_TABLE: [(f64, usize, f64, f64); 4] = [
        (0.1, 53_450, 15.1052, 14.9004),
        (0.05, 176_790, 15.2333, 14.5971),
        (0.025, 640_490, 14.7836, 14.4062),
        (0.0125, 2_466_390, 14.5118, 14.3280),
    ];
}

/// Parameters of an fsi-1 run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Fsi1Params {
    /// Material, extension and quadrature parameters (gravity 0).
    pub fsi: FsiParams,
    /// Mean inflow velocity Ū (m/s).
    pub inflow: f64,
    /// The element.
    pub element: FeQ,
    /// Newton settings of the frozen-domain solves.
    pub newton: NewtonSettings,
    /// Relative change of `u` below which the domain affiliation has settled.
    #[serde(default = "default_geometry_tol")]
    pub geometry_tol: f64,
    /// Largest number of geometry (re-freeze and re-solve) iterations.
    #[serde(default = "default_max_geometry_iterations")]
    pub max_geometry_iterations: usize,
    /// Reuse LU factorizations over Newton steps and geometry iterations as GMRES
    /// preconditioners ([`LaggedSolver`]); `None`: factorize every Newton matrix.
    #[serde(default)]
    pub lagged_lu: Option<LaggedSettings>,
    /// Equilibrate rows and columns before the LU ([`ScaledSolver`]).
    #[serde(default)]
    pub equilibrate: bool,
    /// Factorize with the multifrontal LU under nested dissection
    /// ([`crate::solver::multifrontal`]: 2.6–5× less peak memory than the default LU, measured
    /// in `docs/PERFORMANCE.md`) instead of faer's COLAMD LU; it equilibrates internally, so
    /// [`Self::equilibrate`] is ignored with it.
    #[serde(default)]
    pub multifrontal: bool,
}

fn default_geometry_tol() -> f64 {
    1e-6
}

fn default_max_geometry_iterations() -> usize {
    30
}

impl Default for Fsi1Params {
    fn default() -> Self {
        let mut fsi = csm::CsmParams::default().fsi;
        fsi.gravity = 0.0;
        // csm-1's guard (`csm::SOLID_DET_MIN`) is not this benchmark's.
        fsi.solid_det_min = crate::physics::fully_eulerian::default_solid_det_min();
        // Nor its extension weight: the fsi-1 records were computed with α_u = 1; with the
        // locally modified patches the results do not depend on it (α_u = 1e-2 gives the same
        // drag, lift and u(A) to all printed digits on the first two uniform meshes: the
        // interface nodes carry no extension rows there, `FullyEulerian::closure_masks`).
        fsi.alpha_u = 1.0;
        // The bar's root: with locally modified patches the crossed cylinder edges' midpoints
        // slide onto the base's corners (`u = v = 0` there). Without it the circle's nodes count
        // as fluid (`Ŝ` is open, the base lies on its boundary) and the root patches put a row
        // of fluid triangles between the bar and the cylinder.
        fsi.sliding_ids = vec![ids::CYLINDER];
        Self {
            fsi,
            inflow: 0.2,
            element: FeQ::Q1,
            newton: NewtonSettings {
                max_iterations: 25,
                ..Default::default()
            },
            geometry_tol: default_geometry_tol(),
            max_geometry_iterations: default_max_geometry_iterations(),
            lagged_lu: None,
            equilibrate: false,
            multifrontal: false,
        }
    }
}

impl Fsi1Params {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        use super::dfg::positive;
        positive("rho-f", self.fsi.rho_f)?;
        positive("viscosity", self.fsi.nu_f)?;
        positive("rho-s", self.fsi.rho_s)?;
        positive("mu-s", self.fsi.mu_s)?;
        for (name, v) in [("inflow", self.inflow), ("gravity", self.fsi.gravity)] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::InvalidParameter {
                    name: name.into(),
                    reason: format!("must be finite and >= 0, got {v}"),
                });
            }
        }
        if !(self.fsi.lambda_s.is_finite() && self.fsi.lambda_s > -self.fsi.mu_s) {
            return Err(Error::InvalidParameter {
                name: "lambda-s".into(),
                reason: format!("must be finite and > -mu_s, got {}", self.fsi.lambda_s),
            });
        }
        if let Some(l) = &self.lagged_lu {
            l.validate()?;
        }
        Ok(())
    }
}

/// Results on one mesh.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Fsi1Result {
    /// Unknowns.
    pub n_dofs: usize,
    /// Active cells.
    pub n_cells: usize,
    /// Smallest cell diameter.
    pub h_min: f64,
    /// Drag, residual form (N/m).
    pub drag: f64,
    /// Lift, residual form (N/m).
    pub lift: f64,
    /// Drag, boundary integral (N/m).
    pub drag_boundary: f64,
    /// Lift, boundary integral (N/m).
    pub lift_boundary: f64,
    /// The solid part of the boundary drag: `-∫_{Γ_base} σ_s n e_x ds` over the bar's base
    /// (N/m; the rest is the fluid stress on the wetted circle).
    pub drag_boundary_base: f64,
    /// `u_x(A)` (m).
    pub ux_a: f64,
    /// `u_y(A)` (m).
    pub uy_a: f64,
    /// Newton's report of the last frozen-domain solve (phase times of that solve).
    pub newton: NewtonReport,
    /// Newton iterations over all geometry iterations.
    pub newton_iterations: usize,
    /// Per geometry iteration: Newton iterations and the largest change of `u` (m).
    pub geometry: Vec<(usize, f64)>,
    /// Seconds in assembly, LU factorization and triangular solves, summed over every Newton
    /// iteration of every geometry iteration.
    pub t_phases: [f64; 3],
    /// DWR estimate `η ≈ J - J_h` of the residual drag (N/m), if computed.
    pub estimate: Option<f64>,
    /// Seconds for the dual solve and the estimate.
    pub t_estimate: f64,
    /// Total seconds.
    pub t_total: f64,
    /// What the lagged LU did (`None`: every Newton matrix factorized).
    pub linear: Option<LaggedStats>,
}

/// Constraints: hanging nodes; parabolic inflow; no-slip walls and cylinder; `u = 0` on the
/// cylinder (the bar is clamped there), natural conditions for the extension elsewhere.
pub fn constraints(dofs: &DofHandler, mean: f64) -> AffineConstraints {
    let mut c = AffineConstraints::hanging_nodes(dofs);
    for f in [VX, VY] {
        c.add_dirichlet(dofs, &[ids::BOTTOM, ids::TOP, ids::CYLINDER], f, |_| 0.0);
    }
    c.add_dirichlet(dofs, &[ids::INFLOW], VX, |x| {
        super::dfg::inflow_profile(mean, x[1])
    });
    c.add_dirichlet(dofs, &[ids::INFLOW], VY, |_| 0.0);
    for f in [UX, UY] {
        c.add_dirichlet(dofs, &[ids::CYLINDER], f, |_| 0.0);
    }
    c.close();
    c
}

/// The fsi-1 mesh: `n_global` global refinements, then refinement to `interface_level`
/// around the bar's reference position (cells that are solid, cut, or within `band` target cells
/// of the interface).
///
/// # Errors
/// Invalid levels.
pub fn mesh(n_global: u8, interface_level: u8, band: f64) -> Result<QuadMesh> {
    let base = QuadMesh::new(csm::coarse_mesh(), n_global)?;
    if interface_level <= n_global {
        return Ok(base);
    }
    let dofs = DofHandler::new(&base, FeQ::Q1, N_FIELDS);
    let x = vec![0.0; dofs.n_dofs()];
    csm::adapt_to_interface(
        &base,
        &base,
        &dofs,
        &x,
        &turek_hron_bar(),
        interface_level,
        band,
    )
}

/// Solves fsi-1 on `mesh` starting from `x0` (or from rest with the inflow data).
///
/// # Errors
/// Invalid parameters, Newton or linear solver failure.
pub fn solve(
    mesh: &QuadMesh,
    params: &Fsi1Params,
    x0: Option<Vec<f64>>,
) -> Result<(Fsi1Result, DofHandler, Vec<f64>)> {
    params.validate()?;
    let t0 = Instant::now();
    let dofs = DofHandler::new(mesh, params.element, N_FIELDS);
    let cons = constraints(&dofs, params.inflow);
    let assembler = Assembler::new(&dofs);
    let solid: Arc<dyn ReferenceSolid> = Arc::new(turek_hron_bar());
    let kernel = FullyEulerian::new(params.element, params.fsi.clone(), solid);
    let mut x = x0.unwrap_or_else(|| vec![0.0; dofs.n_dofs()]);
    cons.distribute(&mut x);
    let mut solver = Fsi1Solver::new(params);
    let (report, geometry, geometry_times, frozen) = solve_geometric_fixed_point(
        &dofs,
        &assembler,
        &kernel,
        &cons,
        &mut x,
        solver.as_dyn(),
        params,
    )?;
    let linear = solver.stats();
    let newton_iterations = geometry.iter().map(|g| g.0).sum();
    let t_phases = geometry_phase_times(&geometry_times);
    // The residual of the discrete problem the last solve satisfied: the affiliation (and the
    // locally modified patches) frozen at the state that solve started from.
    let (drag, lift) = residual_forces(&dofs, &assembler, &frozen, &x);
    let [fluid, base] = boundary_force_parts(
        &dofs,
        &x,
        &params.fsi,
        frozen.modified_patches.as_deref().map(|v| v.as_slice()),
    );
    let (drag_boundary, lift_boundary) = (fluid[0] + base[0], fluid[1] + base[1]);
    let (_, u_a) = tip_deformation(&dofs, &x, &frozen, TIP)?;
    drop(assembler);
    let result = Fsi1Result {
        n_dofs: dofs.n_dofs(),
        n_cells: mesh.n_active_cells(),
        h_min: mesh.h_min(),
        drag,
        lift,
        drag_boundary,
        drag_boundary_base: base[0],
        lift_boundary,
        ux_a: u_a[0],
        uy_a: u_a[1],
        newton: report,
        newton_iterations,
        geometry,
        t_phases,
        estimate: None,
        t_estimate: 0.0,
        t_total: t0.elapsed().as_secs_f64(),
        linear,
    };
    Ok((result, dofs, x))
}

/// `(x_A, u(x_A))` with `x_A − u(x_A) = a` as [`csm::tip_deformation`], the deformation
/// evaluated with the element of the solve: P1 on the triangles of the locally modified
/// patches of `kernel` (Q1 elsewhere).
///
/// # Errors
/// As [`csm::tip_deformation`].
pub fn tip_deformation(
    dofs: &DofHandler,
    x: &[f64],
    kernel: &FullyEulerian,
    a: [f64; 2],
) -> Result<([f64; 2], [f64; 2])> {
    use crate::assembly::norms;
    let Some(mods) = &kernel.modified_patches else {
        return csm::tip_deformation(dofs, x, a);
    };
    let nf = dofs.n_fields();
    // u and ∇u at `pt`.
    let eval = |pt: [f64; 2]| -> Option<([f64; 2], [[f64; 2]; 2])> {
        let loc = norms::locate_point(dofs, pt)?;
        let Some(m) = mods[loc.patch].as_ref() else {
            let (ux, gx) = norms::evaluate(dofs, x, UX, &loc);
            let (uy, gy) = norms::evaluate(dofs, x, UY, &loc);
            return Some(([ux, uy], [gx, gy]));
        };
        // The triangle whose smallest barycentric coordinate of `pt` is largest.
        let g = dofs.patch_nodes(loc.patch);
        let mut best: Option<(f64, [usize; 3], [f64; 3], [[f64; 2]; 3])> = None;
        for t in &m.triangles {
            let p = t.nodes.map(|k| m.nodes[k]);
            let det = (p[1][0] - p[0][0]) * (p[2][1] - p[0][1])
                - (p[2][0] - p[0][0]) * (p[1][1] - p[0][1]);
            let lam = |i: usize| {
                let (b, c) = (p[(i + 1) % 3], p[(i + 2) % 3]);
                ((b[0] - pt[0]) * (c[1] - pt[1]) - (c[0] - pt[0]) * (b[1] - pt[1])) / det
            };
            let l = [lam(0), lam(1), lam(2)];
            let grads = crate::ips::modified::barycentric_gradients(p);
            let worst = l[0].min(l[1]).min(l[2]);
            if best.as_ref().is_none_or(|b| worst > b.0) {
                best = Some((worst, t.nodes, l, grads));
            }
        }
        let (_, tri, l, grads) = best?;
        let (mut u, mut gu) = ([0.0; 2], [[0.0; 2]; 2]);
        for i in 0..3 {
            let node = g[tri[i]];
            for (c, f) in [UX, UY].into_iter().enumerate() {
                u[c] += x[node * nf + f] * l[i];
                gu[c][0] += x[node * nf + f] * grads[i][0];
                gu[c][1] += x[node * nf + f] * grads[i][1];
            }
        }
        Some((u, gu))
    };
    csm::initial_point_preimage(a, a, eval)
}

/// The linear solver of [`solve`] chosen by [`Fsi1Params::lagged_lu`] and
/// [`Fsi1Params::equilibrate`] and [`Fsi1Params::multifrontal`].
enum Fsi1Solver {
    Direct(DirectSolver),
    Scaled(ScaledSolver),
    Lagged(LaggedSolver<DirectSolver>),
    LaggedScaled(LaggedSolver<ScaledSolver>),
    Multifrontal(MultifrontalSolver),
    LaggedMultifrontal(LaggedSolver<MultifrontalSolver>),
}

impl Fsi1Solver {
    fn new(params: &Fsi1Params) -> Self {
        if params.multifrontal {
            return match params.lagged_lu.clone() {
                None => Self::Multifrontal(MultifrontalSolver::new()),
                Some(l) => {
                    Self::LaggedMultifrontal(LaggedSolver::new(MultifrontalSolver::new(), l))
                }
            };
        }
        match (params.lagged_lu.clone(), params.equilibrate) {
            (None, false) => Self::Direct(DirectSolver::new()),
            (None, true) => Self::Scaled(ScaledSolver::new(DirectSolver::new())),
            (Some(l), false) => Self::Lagged(LaggedSolver::new(DirectSolver::new(), l)),
            (Some(l), true) => {
                Self::LaggedScaled(LaggedSolver::new(ScaledSolver::new(DirectSolver::new()), l))
            }
        }
    }

    fn as_dyn(&mut self) -> &mut dyn LinearSolver {
        match self {
            Self::Direct(s) => s,
            Self::Scaled(s) => s,
            Self::Lagged(s) => s,
            Self::LaggedScaled(s) => s,
            Self::Multifrontal(s) => s,
            Self::LaggedMultifrontal(s) => s,
        }
    }

    fn stats(&self) -> Option<LaggedStats> {
        match self {
            Self::Lagged(s) => Some(s.stats()),
            Self::LaggedScaled(s) => Some(s.stats()),
            Self::LaggedMultifrontal(s) => Some(s.stats()),
            _ => None,
        }
    }
}

/// The stationary solve as a fixed point over the domain affiliation: Newton's method on the
/// problem with `χ_s` frozen at the current iterate (a smooth problem, quadratic convergence),
/// then `χ_s` re-frozen at the result, until the deformation of the solid's nodes changes by
/// at most
/// [`Fsi1Params::geometry_tol`] times its size (or, when single quadrature points keep flipping
/// phase — a limit cycle of the discontinuous `χ_s` — the change has stagnated below 1e-3 of
/// it), at most [`Fsi1Params::max_geometry_iterations`] times.
///
/// Why: Newton on the full problem (affiliation taken from each iterate) stalls when started
/// close to the solution, e.g. from the previous mesh's solution: measured on 2 → 3
/// refinements, `‖R‖ = 9.8, 0.17, 0.043, 0.042, 0.042` (quadrature points flip at every step,
/// so the residual has a floor the line search cannot pass).
///
/// Returns the last frozen solve's report and `(Newton iterations, max |Δu|)` per geometry
/// iteration.
///
/// # Errors
/// A failed frozen solve; no convergence of the fixed point.
fn solve_geometric_fixed_point(
    dofs: &DofHandler,
    assembler: &Assembler,
    kernel: &FullyEulerian,
    cons: &AffineConstraints,
    x: &mut Vec<f64>,
    solver: &mut dyn LinearSolver,
    params: &Fsi1Params,
) -> Result<(
    NewtonReport,
    Vec<(usize, f64)>,
    Vec<[f64; 3]>,
    FullyEulerian,
)> {
    let nf = dofs.n_fields();
    let u_max = |x: &[f64]| {
        (0..dofs.n_nodes())
            .map(|n| x[n * nf + UX].abs().max(x[n * nf + UY].abs()))
            .fold(0.0f64, f64::max)
    };
    let mut settings = params.newton.clone();
    let mut first_residual = None;
    let mut history: Vec<(usize, f64)> = Vec::new();
    let mut times: Vec<[f64; 3]> = Vec::new();
    let mut earlier: std::collections::VecDeque<Vec<f64>> = std::collections::VecDeque::new();
    let mut aitken: Option<(Vec<f64>, f64)> = None;
    let mut omega = 1.0;
    let mut previous_patches: Option<Arc<Vec<Option<ModifiedPatch>>>> = None;
    for _ in 0..params.max_geometry_iterations {
        let mut frozen = kernel.clone();
        frozen.freeze(dofs, x);
        if params.newton.verbose {
            if let (Some(old), Some(new), Some(u)) = (
                &previous_patches,
                &frozen.modified_patches,
                &frozen.frozen_affiliation,
            ) {
                report_topology_changes(dofs, kernel.solid.as_ref(), u, old, new);
            }
            previous_patches.clone_from(&frozen.modified_patches);
        }
        let system = AssembledSystem::new(assembler, &frozen, cons);
        let old = x.clone();
        if !history.is_empty() && !kernel.params.locally_modified {
            // Phases changed at some quadrature points: a different matrix. (With locally
            // modified patches the frozen geometry, and so the matrix, moves continuously with
            // the deformation: a lagged LU decides itself, by its GMRES iteration count,
            // whether its factors still serve.)
            solver.expect_new_matrix();
        }
        let rep = newton::solve(&system, x, solver, &settings)?;
        let (ta, tf, ts) = rep.times();
        times.push([ta, tf, ts]);
        // Later frozen solves start close to their solution: judge them against the first
        // residual (the load), not against their own small initial residual.
        let r0 = *first_residual.get_or_insert(rep.history()[0]);
        settings.abs_tol = settings.abs_tol.max(settings.rel_tol * r0);
        // The motion of the solid's nodes: extension nodes on patches with a small solid part
        // jump when a quadrature point flips phase (see `csm::solid_motion`).
        let change = csm::solid_motion(dofs, kernel.solid.as_ref(), &old, x);
        history.push((rep.iterations(), change));
        if params.newton.verbose {
            let tip = tip_deformation(dofs, x, &frozen, TIP).map_or(f64::NAN, |t| t.1[1]);
            // Where the deformation changed most.
            let (at, _) = (0..dofs.n_nodes()).fold((0, -1.0), |(m, d), n| {
                let dn = (x[n * nf + UX] - old[n * nf + UX])
                    .abs()
                    .max((x[n * nf + UY] - old[n * nf + UY]).abs());
                if dn > d {
                    (n, dn)
                } else {
                    (m, d)
                }
            });
            let pt = dofs.node_point(at);
            let (_, lift) = residual_forces(dofs, assembler, &frozen, x);
            let base = boundary_force_parts(
                dofs,
                x,
                &kernel.params,
                frozen.modified_patches.as_deref().map(|v| v.as_slice()),
            )[1];
            eprintln!(
                "  geometry iteration {}: {} Newton steps, max|du| = {change:.3e}, u_y(A) = \
                 {tip:.6e}, lift {lift:.5}, base force ({:.5}, {:.5}), largest change of u \
                 at ({:.5}, {:.5})",
                history.len(),
                rep.iterations(),
                base[0],
                base[1],
                pt[0],
                pt[1]
            );
        }
        let n = history.len();
        let stagnated = n > 4
            && change
                >= 0.999
                    * history[n - 5..n - 1]
                        .iter()
                        .fold(f64::INFINITY, |m, c| m.min(c.1));
        let scale = u_max(x).max(1e-6);
        // A limit cycle of the discontinuous χ_s: the frozen solve returns to the state of
        // two to eight iterations before (measured on the level-5 obstacle mesh: a node of
        // the extension alternating by 1.09e-3 m, the rest unchanged to 1e-14). Either state
        // is a solution of its own frozen problem; the second is kept.
        // Compared in the deformation only, against the deformation's size: the pressure
        // (O(10) Pa) repeats only to rounding, which exceeded 1e-9 · |u|_max = 2e-12 on the
        // level-7 band mesh and hid a period-8 cycle there.
        let u_difference = |b: &[f64]| {
            (0..dofs.n_nodes())
                .map(|n| {
                    (b[n * nf + UX] - x[n * nf + UX])
                        .abs()
                        .max((b[n * nf + UY] - x[n * nf + UY]).abs())
                })
                .fold(0.0f64, f64::max)
        };
        let cycled = earlier
            .iter()
            .any(|b: &Vec<f64>| u_difference(b) <= 1e-9 * scale);
        if change <= params.geometry_tol * scale || (stagnated && change <= 1e-3 * scale) || cycled
        {
            return Ok((rep, history, times, frozen));
        }
        // Keep the states of the last seven iterations before this one: cycles of period
        // 2 to 8 (measured on the fourth DWR mesh of fsi-1: period 4, max |du| 1.26e-3,
        // 1.14e-3, 0.53e-3, 0.66e-3 repeating to 1e-14; on the level-7 band mesh, 170k
        // unknowns: period 8, max |du| 0.92e-3 ... 1.02e-3 repeating to 1e-15).
        if kernel.params.locally_modified {
            // Locally modified patches make the frozen geometry a continuous function of the
            // deformation: the iteration contracts, but slowly (measured on the level-3 band
            // mesh with the tip off the mesh lines: factor 0.86 per iteration). Aitken's
            // dynamic relaxation of the next frozen state `x_k + ω_k r_k`, `r_k = G(x_k) - x_k`
            // (Küttler & Wall, Comput. Mech. 43 (2008)), with the products taken over the
            // deformation.
            let r: Vec<f64> = x.iter().zip(&old).map(|(a, b)| a - b).collect();
            if let Some((r_prev, w_prev)) = &aitken {
                let (mut num, mut den) = (0.0, 0.0);
                for n in 0..dofs.n_nodes() {
                    for f in [UX, UY] {
                        let d = r[n * nf + f] - r_prev[n * nf + f];
                        num += r_prev[n * nf + f] * d;
                        den += d * d;
                    }
                }
                omega = if den > 0.0 {
                    (-w_prev * num / den).clamp(0.1, AITKEN_MAX)
                } else {
                    *w_prev
                };
            }
            for (xi, (oi, ri)) in x.iter_mut().zip(old.iter().zip(&r)) {
                *xi = oi + omega * ri;
            }
            if params.newton.verbose {
                eprintln!("  Aitken relaxation: omega = {omega:.3}");
            }
            aitken = Some((r, omega));
        }
        earlier.push_back(old);
        if earlier.len() > 7 {
            earlier.pop_front();
        }
    }
    Err(Error::NewtonFailed {
        iterations: history.iter().map(|h| h.0).sum(),
        reason: format!(
            "the domain affiliation did not settle in {} geometry iterations \
             (max |du| per iteration: {:?})",
            params.max_geometry_iterations,
            history.iter().map(|h| h.1).collect::<Vec<_>>()
        ),
        history: history.iter().map(|h| h.1).collect(),
    })
}

/// Largest Aitken relaxation factor of the geometric fixed point with locally modified patches.
const AITKEN_MAX: f64 = 20.0;

/// Prints (stderr) the patches whose locally modified configuration changed between two
/// freezes: modified or not, resolved or not, which nodes moved, the triangles and their
/// phases. Only the *positions* of the moved nodes may change for the frozen geometry to depend
/// continuously on the deformation; a change listed here is a jump.
fn report_topology_changes(
    dofs: &DofHandler,
    solid: &dyn ReferenceSolid,
    u: &[[f64; 18]],
    old: &[Option<ModifiedPatch>],
    new: &[Option<ModifiedPatch>],
) {
    let topology = |m: &Option<ModifiedPatch>| {
        m.as_ref()
            .map(|m| (m.resolved, m.moved, m.triangles.map(|t| (t.nodes, t.solid))))
    };
    let changed: Vec<usize> = (0..old.len())
        .filter(|&p| topology(&old[p]) != topology(&new[p]))
        .collect();
    if changed.is_empty() {
        return;
    }
    eprintln!(
        "  modified patches: {} changed their configuration",
        changed.len()
    );
    let describe = |m: &Option<ModifiedPatch>| match m {
        None => "unmodified".to_string(),
        Some(m) => format!(
            "{} moved {:?}",
            if m.resolved { "resolved" } else { "unresolved" },
            (0..N_NODES).filter(|&k| m.moved[k]).collect::<Vec<_>>()
        ),
    };
    for &p in changed.iter().take(6) {
        let pts = dofs.patch_points(p);
        // Node phases now (rows bottom to top) and the signed distance of the initial points.
        let phases: String = (0..N_NODES)
            .map(|k| {
                let x0 = crate::ips::affiliation::initial_point(pts[k], [u[p][k], u[p][9 + k]]);
                let c = if solid.contains(x0) { 's' } else { 'f' };
                if k % 3 == 2 && k < 8 {
                    format!("{c}|")
                } else {
                    c.to_string()
                }
            })
            .collect();
        eprintln!(
            "    patch {p} at ({:.5}, {:.5}), size {:.5} x {:.5}, node phases {phases}: {} -> {}",
            pts[4][0],
            pts[4][1],
            pts[8][0] - pts[0][0],
            pts[8][1] - pts[0][1],
            describe(&old[p]),
            describe(&new[p])
        );
    }
}

/// `Ψ_h`: `e_k` at the velocity nodes on the cylinder, hanging values from the constraints
/// (the DFG construction: both channels give the cylinder boundary id 4, and the velocity
/// fields are 0 and 1 in both systems).
pub fn cylinder_test_function(dofs: &DofHandler, component: usize) -> Vec<f64> {
    debug_assert_eq!(ids::CYLINDER, super::dfg::ids::CYLINDER);
    super::dfg::cylinder_test_function(dofs, component)
}

/// Drag and lift as residuals `F = -R(U_h)(Ψ_h)` (N/m).
pub fn residual_forces(
    dofs: &DofHandler,
    assembler: &Assembler,
    kernel: &FullyEulerian,
    x: &[f64],
) -> (f64, f64) {
    let mut none = AffineConstraints::new(dofs.n_dofs());
    none.close();
    let mut r = vec![0.0; dofs.n_dofs()];
    assembler.assemble_vector(kernel, &none, Some(x), &mut r, false);
    let f = |k: usize| {
        -r.iter()
            .zip(&cylinder_test_function(dofs, k))
            .map(|(a, b)| a * b)
            .sum::<f64>()
    };
    (f(VX), f(VY))
}

/// Drag and lift as boundary integrals over the circle (N/m): fluid stress where the circle is
/// wetted, solid stress on the bar's base. A circle point belongs to the base when its initial
/// point `x - u(x)` lies in the bar's rectangle (the circle itself is the boundary of `Ŝ`, so
/// the rectangle decides).
pub fn boundary_forces(dofs: &DofHandler, x: &[f64], p: &FsiParams) -> (f64, f64) {
    let [fluid, base] = boundary_force_parts(dofs, x, p, None);
    (fluid[0] + base[0], fluid[1] + base[1])
}

/// The two parts of [`boundary_forces`]: `[fluid, base]`, the fluid stress over the wetted
/// circle and the solid stress over the bar's base, each `[drag, lift]` (N/m). The base part
/// carries the stress singularities of the bar's re-entrant corners at the cylinder.
///
/// With `mods` (the locally modified patches of the solve, [`FullyEulerian::modified_patches`])
/// a modified patch's circle faces are integrated with the element of the solve: along the
/// edges of its triangles (moved nodes, P1 values, the triangle's constant gradients).
pub fn boundary_force_parts(
    dofs: &DofHandler,
    x: &[f64],
    p: &FsiParams,
    mods: Option<&[Option<ModifiedPatch>]>,
) -> [[f64; 2]; 2] {
    let nf = dofs.n_fields();
    let mu = p.rho_f * p.nu_f;
    let svk = SolidLaw::new(p.solid_model, p.mu_s, p.lambda_s);
    let rect = TUREK_HRON_BAR_RECTANGLE;
    let mut fv = FaceValues::new(dofs.fe(), dofs.fe().degree() + 2);
    // The same Gauss rule along a modified patch's triangle edges.
    let edge_rule = crate::fe::quadrature::gauss_1d(dofs.fe().degree() + 2);
    let mut force = [[0.0; 2]; 2];
    // `-σ n w` at the circle point `xq` with `u`, `∇u`, `∇v`, `p` there, and the part it
    // belongs to: the solid's stress where the initial point lies in the bar's rectangle, else
    // the fluid's.
    let traction = |xq: [f64; 2],
                    u: [f64; 2],
                    gu: [[f64; 2]; 2],
                    gv: [[f64; 2]; 2],
                    pr: f64,
                    n: [f64; 2],
                    w: f64|
     -> (usize, [f64; 2]) {
        let x0 = [xq[0] - u[0], xq[1] - u[1]];
        let solid = x0[0] > rect.min[0]
            && x0[0] < rect.max[0]
            && x0[1] > rect.min[1]
            && x0[1] < rect.max[1];
        let sigma: [[f64; 2]; 2] = if solid {
            let s = svk.stress(&Matrix2::new(gu[0][0], gu[0][1], gu[1][0], gu[1][1]));
            [[s[(0, 0)], s[(0, 1)]], [s[(1, 0)], s[(1, 1)]]]
        } else {
            let mut s = [[0.0; 2]; 2];
            for a in 0..2 {
                for b in 0..2 {
                    s[a][b] = mu * (gv[a][b] + gv[b][a]) - if a == b { pr } else { 0.0 };
                }
            }
            s
        };
        let t = std::array::from_fn(|a| -(sigma[a][0] * n[0] + sigma[a][1] * n[1]) * w);
        (usize::from(solid), t)
    };
    let add = |force: &mut [[f64; 2]; 2], (part, t): (usize, [f64; 2])| {
        force[part][0] += t[0];
        force[part][1] += t[1];
    };
    for patch in 0..dofs.n_patches() {
        let fids = dofs.patch_face_ids(patch);
        let gn = dofs.patch_nodes(patch);
        for f in 0..4 {
            if fids[f] != ids::CYLINDER {
                continue;
            }
            let face_nodes = crate::fe::element::FACE_NODES[f];
            if let Some(m) = mods.and_then(|m| m[patch].as_ref()) {
                // The face's two cell edges, each an edge of one triangle; the moved midpoint
                // of a resolved root patch is the base's corner, so no edge is split.
                for half in 0..2 {
                    let (ka, kb) = (face_nodes[half], face_nodes[half + 1]);
                    let Some(t) = m
                        .triangles
                        .iter()
                        .find(|t| t.nodes.contains(&ka) && t.nodes.contains(&kb))
                    else {
                        continue;
                    };
                    let pt = t.nodes.map(|k| m.nodes[k]);
                    let grads = crate::ips::modified::barycentric_gradients(pt);
                    let mut gv = [[0.0; 2]; 2];
                    let mut gu = [[0.0; 2]; 2];
                    for (i, g) in grads.iter().enumerate() {
                        let node = gn[t.nodes[i]];
                        for a in 0..2 {
                            for d in 0..2 {
                                gv[a][d] += x[node * nf + VX + a] * g[d];
                                gu[a][d] += x[node * nf + UX + a] * g[d];
                            }
                        }
                    }
                    let (pa, pb) = (m.nodes[ka], m.nodes[kb]);
                    let e = [pb[0] - pa[0], pb[1] - pa[1]];
                    let len = e[0].hypot(e[1]);
                    let mut n = [e[1] / len, -e[0] / len];
                    // Outward: away from the triangle's third vertex.
                    let third = pt[t
                        .nodes
                        .iter()
                        .position(|&k| k != ka && k != kb)
                        .unwrap_or(0)];
                    if n[0] * (third[0] - pa[0]) + n[1] * (third[1] - pa[1]) > 0.0 {
                        n = [-n[0], -n[1]];
                    }
                    for (&s, &w) in edge_rule.0.iter().zip(&edge_rule.1) {
                        let val = |field: usize| {
                            (1.0 - s) * x[gn[ka] * nf + field] + s * x[gn[kb] * nf + field]
                        };
                        let xq = [pa[0] + s * e[0], pa[1] + s * e[1]];
                        add(
                            &mut force,
                            traction(xq, [val(UX), val(UY)], gu, gv, val(P), n, len * w),
                        );
                    }
                }
                continue;
            }
            let nodes = dofs.patch_points(patch);
            // The base's corners (the bar's edges y = 0.19, 0.21 meeting the circle; `u = 0`
            // on the circle, so they do not move) split the face: the integrand jumps there
            // from the fluid stress to the solid's. Measured without the split: the boundary
            // drag moved by up to 0.2 N/m between 3 and 6 Gauss points per edge.
            let mut breaks = Vec::new();
            for half in 0..2 {
                let (a, b) = (nodes[face_nodes[half]], nodes[face_nodes[half + 1]]);
                for y in [rect.min[1], rect.max[1]] {
                    if (a[1] - y) * (b[1] - y) < 0.0 && a[0].min(b[0]) >= rect.min[0] {
                        breaks.push(0.5 * (half as f64 + (y - a[1]) / (b[1] - a[1])));
                    }
                }
            }
            fv.reinit_split(&nodes, f, &breaks);
            for q in 0..fv.n_points() {
                let (phi, g) = (fv.values(q), fv.grads(q));
                let mut gv = [[0.0; 2]; 2];
                let mut gu = [[0.0; 2]; 2];
                let mut u = [0.0; 2];
                let mut pr = 0.0;
                for k in 0..N_NODES {
                    for a in 0..2 {
                        let cv = x[gn[k] * nf + VX + a];
                        let cu = x[gn[k] * nf + UX + a];
                        u[a] += cu * phi[k];
                        for b in 0..2 {
                            gv[a][b] += cv * g[k][b];
                            gu[a][b] += cu * g[k][b];
                        }
                    }
                    pr += x[gn[k] * nf + P] * phi[k];
                }
                add(
                    &mut force,
                    traction(fv.point(q), u, gu, gv, pr, fv.normal(q), fv.jxw(q)),
                );
            }
        }
    }
    force
}

/// How the meshes of an fsi-1 study are built.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Fsi1Refinement {
    /// Cycle `c`: `first_refinements + c` uniform refinements (the seed's Table 6.2).
    Uniform,
    /// Cycle `c`: `first_refinements` uniform refinements, then the cells in, on or within
    /// `band` target-cell diameters of the obstacle (cylinder ∪ bar) refined to level
    /// `first_refinements + 1 + c` ([`obstacle_mesh`]).
    Interface,
    /// Cycle `c`: the `Interface` mesh of cycle 0 (obstacle band one level finer than the
    /// bulk) refined uniformly `c` times: a graded mesh whose every cell halves per cycle, so
    /// that `h_min` at the obstacle is a level finer than the uniform family's at the same
    /// bulk resolution.
    Graded,
    /// Cycle 0: the `Interface` mesh of level `first_refinements + 1`; then the patches marked
    /// by the DWR estimator of the residual drag ([`drag_estimate`], error-balancing marking)
    /// together with every cell the interface cuts (the interface indicator: the O(h)
    /// geometric error of the cut cells is not seen by the estimator's patch weights).
    Dwr,
}

/// A sequence of fsi-1 meshes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Fsi1Study {
    /// Physical and numerical parameters.
    pub params: Fsi1Params,
    /// How the meshes are built.
    pub refinement: Fsi1Refinement,
    /// Uniform refinements of the coarse mesh on the first mesh (at least 1).
    pub first_refinements: u8,
    /// Number of meshes.
    pub cycles: usize,
    /// Stop before a mesh with more unknowns than this.
    pub max_dofs: usize,
    /// Width of the refined band around the obstacle (target-cell diameters).
    pub band: f64,
    /// `Interface` meshes: the level of the obstacle's interior farther than `band` cells from
    /// its boundary (`None`: the interface level, the whole obstacle refined). With a level
    /// set, the meshes after the first follow the previous mesh's deformed interface
    /// ([`csm::adapt_to_interface_band`]).
    #[serde(default)]
    pub interior_level: Option<u8>,
    /// Write a VTU file of every solution.
    pub write_vtu: bool,
    /// Columns of the coarse mesh between the cylinder's box and the outflow
    /// ([`crate::mesh::coarse::channel_with_hole_columns`]; `None`: 22, spacing 0.1, which puts a mesh
    /// line on the bar's tip `x = 0.6` on every level; 21 moves the lines off it).
    #[serde(default)]
    pub downstream_columns: Option<usize>,
    /// `Dwr` meshes: no cell is refined beyond this level (`None`: no cap). With a cap the
    /// cells the interface cuts stop at it, the patches at the cap are left out of the
    /// marking, and the estimator's marks elsewhere go on, so the cycles after the cap is
    /// reached refine the flow only.
    #[serde(default)]
    pub max_level: Option<u8>,
    /// `Dwr` meshes: the marking strategy of the estimator's patch indicators (default: error
    /// balancing for order 2).
    #[serde(default = "default_marking")]
    pub marking: crate::adapt::marking::Marking,
}

fn default_marking() -> crate::adapt::marking::Marking {
    crate::adapt::marking::Marking::ErrorBalancing { order: 2.0 }
}

impl Default for Fsi1Study {
    fn default() -> Self {
        Self {
            params: Fsi1Params::default(),
            refinement: Fsi1Refinement::Uniform,
            first_refinements: 1,
            cycles: 3,
            max_dofs: 200_000,
            band: 2.0,
            interior_level: None,
            write_vtu: true,
            downstream_columns: None,
            max_level: None,
            marking: default_marking(),
        }
    }
}

/// The coarse Turek–Hron channel with `downstream_columns` columns downstream of the
/// cylinder's box (`None`: the default of [`csm::coarse_mesh`]).
pub fn coarse_mesh(downstream_columns: Option<usize>) -> Result<Arc<CoarseMesh>> {
    csm::coarse_mesh_columns(downstream_columns)
}

/// Rough number of unknowns of the Turek–Hron mesh after `refinements` uniform refinements
/// (five fields on about `150 · 4^r` nodes; measured 2410, 8980, 34,600 for r = 1, 2, 3).
pub fn estimated_dofs(refinements: u8) -> usize {
    5 * (135usize << (2 * refinements as usize))
}

/// The Turek–Hron mesh with `n_global` uniform refinements, refined to `level` in and within
/// `band` level-`level` cell diameters of the obstacle: the bar (in its reference position) and
/// the cylinder (so the drag's boundary layer is resolved as well as the interface).
///
/// # Errors
/// Invalid levels.
pub fn obstacle_mesh(n_global: u8, level: u8, band: f64) -> Result<QuadMesh> {
    obstacle_band_mesh(n_global, level, band, level, None)
}

/// The obstacle (cylinder ∪ bar) as a reference solid.
fn obstacle() -> crate::ips::reference_solid::Union {
    use crate::ips::reference_solid::{Disk, Union};
    Union(
        Box::new(turek_hron_bar()),
        Box::new(Disk {
            center: csm::CENTER,
            radius: csm::RADIUS,
        }),
    )
}

/// The Turek–Hron mesh with `n_global` uniform refinements, refined to `level` within `band`
/// level-`level` cell diameters of the obstacle's boundary and to `interior_level` inside it
/// ([`csm::interface_band_flags`]); the interface is that of the deformation of `previous`
/// (the bar's reference position if `None`), so the fine band follows the deflected tip.
///
/// # Errors
/// Invalid levels.
pub fn obstacle_band_mesh(
    n_global: u8,
    level: u8,
    band: f64,
    interior_level: u8,
    previous: Option<&Fsi1Solution>,
) -> Result<QuadMesh> {
    obstacle_band_mesh_on(
        csm::coarse_mesh(),
        n_global,
        level,
        band,
        interior_level,
        previous,
    )
}

/// [`obstacle_band_mesh`] on the coarse mesh `coarse` (e.g. [`coarse_mesh`]).
///
/// # Errors
/// Invalid levels.
pub fn obstacle_band_mesh_on(
    coarse: Arc<CoarseMesh>,
    n_global: u8,
    level: u8,
    band: f64,
    interior_level: u8,
    previous: Option<&Fsi1Solution>,
) -> Result<QuadMesh> {
    let base = QuadMesh::new(coarse, n_global)?;
    if level <= n_global {
        return Ok(base);
    }
    // Without a previous solution: the reference position (zero deformation on the base).
    let rest;
    let (mesh, dofs, x) = match previous {
        Some(old) => (&old.mesh, &old.dofs, &old.x),
        None => {
            let dofs = DofHandler::new(&base, FeQ::Q1, N_FIELDS);
            let x = vec![0.0; dofs.n_dofs()];
            rest = (dofs, x);
            (&base, &rest.0, &rest.1)
        }
    };
    csm::adapt_to_interface_band(
        &base,
        mesh,
        dofs,
        x,
        &obstacle(),
        level,
        band,
        interior_level,
    )
}

/// The `Interface` mesh of cycle 0 — the first mesh of the `Dwr` and `Graded` studies:
/// `first_refinements` uniform refinements, the obstacle's band of `band` cells one level finer.
///
/// # Errors
/// Invalid refinements or downstream columns.
pub fn first_interface_mesh(study: &Fsi1Study) -> Result<QuadMesh> {
    first_interface_mesh_on(coarse_mesh(study.downstream_columns)?, study)
}

fn first_interface_mesh_on(coarse: Arc<CoarseMesh>, study: &Fsi1Study) -> Result<QuadMesh> {
    obstacle_band_mesh_on(
        coarse,
        study.first_refinements,
        study.first_refinements + 1,
        study.band,
        study.first_refinements + 1,
        None,
    )
}

/// The record entry of one solved mesh.
pub fn cycle_record(cycle: usize, r: &Fsi1Result) -> crate::output::record::CycleRecord {
    use crate::output::record::{keys, CycleRecord};
    let [ta, tf, ts] = r.t_phases;
    let mut rec = CycleRecord {
        cycle,
        n_dofs: r.n_dofs,
        n_cells: r.n_cells,
        h_min: r.h_min,
        newton_iterations: r.newton_iterations,
        ..Default::default()
    };
    for (k, v) in [
        (keys::DRAG, r.drag),
        (keys::LIFT, r.lift),
        (keys::DRAG_BOUNDARY, r.drag_boundary),
        (keys::DRAG_BOUNDARY_BASE, r.drag_boundary_base),
        (keys::LIFT_BOUNDARY, r.lift_boundary),
        ("geometry_iterations", r.geometry.len() as f64),
        (keys::UX_A, r.ux_a),
        (keys::UY_A, r.uy_a),
    ] {
        rec.values.insert(k.to_string(), v);
    }
    if let Some(eta) = r.estimate {
        rec.values.insert(keys::ESTIMATE.to_string(), eta);
        rec.values.insert(
            keys::EFFECTIVITY.to_string(),
            eta / (reference::DRAG - r.drag),
        );
        rec.times.insert("estimate".to_string(), r.t_estimate);
    }
    if let Some(l) = &r.linear {
        for (k, v) in [
            ("factorizations", l.factorizations),
            ("lu_reuses", l.reuses),
            ("gmres_iterations", l.gmres_iterations),
            ("lu_reuse_fallbacks", l.fallbacks),
        ] {
            rec.values.insert(k.to_string(), v as f64);
        }
        rec.times
            .insert("all_factorizations".to_string(), l.factorization_seconds);
    }
    for (k, v) in [
        ("assembly", ta),
        ("factorization", tf),
        ("solve", ts),
        ("total", r.t_total),
    ] {
        rec.times.insert(k.to_string(), v);
    }
    rec
}

/// The last mesh of a study with its solution (for pictures).
pub struct Fsi1Solution {
    /// The mesh.
    pub mesh: QuadMesh,
    /// Its dofs.
    pub dofs: DofHandler,
    /// The solution.
    pub x: Vec<f64>,
}

/// Runs the study: solves on each mesh (Newton started from the previous solution
/// interpolated), pushes one cycle per mesh to `writer` (which rewrites `record.json` after every
/// cycle), writes `fsi1_NN.vtu` if asked, and calls `observer` after each cycle.
///
/// # Errors
/// Invalid parameters, Newton or solver failures, output errors.
pub fn run_study(
    study: &Fsi1Study,
    mut writer: Option<&mut crate::output::record::RecordWriter>,
    observer: &mut dyn FnMut(&Fsi1Result),
) -> Result<(Vec<Fsi1Result>, Option<Fsi1Solution>)> {
    study.params.validate()?;
    if study.first_refinements == 0 || study.first_refinements > 10 {
        return Err(Error::InvalidParameter {
            name: "refinements".into(),
            reason: format!(
                "need 1 <= refinements <= 10, got {}",
                study.first_refinements
            ),
        });
    }
    if !(study.band.is_finite() && study.band >= 0.0) {
        return Err(Error::InvalidParameter {
            name: "band".into(),
            reason: format!("must be finite and >= 0, got {}", study.band),
        });
    }
    if estimated_dofs(study.first_refinements) > study.max_dofs {
        return Err(Error::InvalidParameter {
            name: "max-dofs".into(),
            reason: format!(
                "the first mesh has about {} unknowns, more than --max-dofs {}",
                estimated_dofs(study.first_refinements),
                study.max_dofs
            ),
        });
    }
    let coarse = coarse_mesh(study.downstream_columns)?;
    let mut results = Vec::new();
    let mut previous: Option<Fsi1Solution> = None;
    let mut last_estimate: Option<DwrEstimate> = None;
    let first_interface_mesh = || first_interface_mesh_on(coarse.clone(), study);
    for cycle in 0..study.cycles {
        let c = cycle as u8;
        let mesh = match (study.refinement, &previous) {
            (Fsi1Refinement::Dwr, Some(old)) => {
                let mut est = last_estimate
                    .take()
                    .expect("the DWR cycle computed its estimate");
                if let Some(m) = study.max_level {
                    // Patches at the cap cannot be refined: leave them out of the marking, so
                    // that the error-balancing threshold is taken among the refinable ones.
                    for (p, eta) in est.patch.iter_mut().enumerate() {
                        if old.mesh.cells()[4 * p].level >= m {
                            *eta = 0.0;
                        }
                    }
                }
                let mut flags = dwr_flags_marked(
                    &old.dofs,
                    &old.x,
                    &est,
                    study.params.fsi.locally_modified,
                    &study.marking,
                );
                if let Some(m) = study.max_level {
                    cap_flags(&old.mesh, &mut flags, m);
                }
                old.mesh.refine(&flags)?.0
            }
            // Every cell of the previous mesh once more.
            (Fsi1Refinement::Graded, Some(old)) => {
                old.mesh.refine(&vec![true; old.mesh.n_active_cells()])?.0
            }
            _ => match study.refinement {
                Fsi1Refinement::Uniform => {
                    if estimated_dofs(study.first_refinements + c) > study.max_dofs {
                        break;
                    }
                    QuadMesh::new(coarse.clone(), study.first_refinements + c)?
                }
                Fsi1Refinement::Interface => match study.interior_level {
                    None => obstacle_band_mesh_on(
                        coarse.clone(),
                        study.first_refinements,
                        study.first_refinements + 1 + c,
                        study.band,
                        study.first_refinements + 1 + c,
                        None,
                    )?,
                    Some(interior) => obstacle_band_mesh_on(
                        coarse.clone(),
                        study.first_refinements,
                        study.first_refinements + 1 + c,
                        study.band,
                        interior,
                        previous.as_ref(),
                    )?,
                },
                Fsi1Refinement::Dwr => first_interface_mesh()?,
                Fsi1Refinement::Graded => first_interface_mesh()?,
            },
        };
        if cycle > 0 && mesh.n_active_cells() * N_FIELDS > study.max_dofs {
            break;
        }
        crate::perf::reset_peak_memory();
        let x0 = previous.as_ref().map(|old| {
            let new_dofs = DofHandler::new(&mesh, study.params.element, N_FIELDS);
            crate::fe::transfer::interpolate(&old.mesh, &old.dofs, &old.x, &mesh, &new_dofs)
        });
        let (mut result, dofs, x) = solve(&mesh, &study.params, x0)?;
        if study.refinement == Fsi1Refinement::Dwr {
            let t = Instant::now();
            let est = drag_estimate(&mesh, &dofs, &x, &study.params)?;
            result.estimate = Some(est.total);
            result.t_estimate = t.elapsed().as_secs_f64();
            last_estimate = Some(est);
        }
        if let Some(w) = writer.as_deref_mut() {
            let mut rec = cycle_record(cycle, &result);
            rec.peak_memory_mib = crate::perf::peak_memory_mib();
            w.push_cycle(rec)?;
            if study.write_vtu {
                let path = w.dir().join(format!("fsi1_{cycle:02}.vtu"));
                let aff =
                    crate::output::pictures::affiliation_values(&dofs, &x, &turek_hron_bar(), UX);
                crate::output::fields::write_solution(
                    &path,
                    &mesh,
                    &dofs,
                    &x,
                    &[("p", P)],
                    &[("velocity", [VX, VY]), ("deformation", [UX, UY])],
                    &[("solid", &aff)],
                )?;
            }
        }
        observer(&result);
        results.push(result);
        previous = Some(Fsi1Solution { mesh, dofs, x });
    }
    Ok((results, previous))
}

/// Writes `path`: the relative drag error (residual and boundary form) against the unknowns
/// for each labelled study, with the seed's uniform Q1 values (Table 6.2) for comparison —
/// the Fig. 6.3 analogue.
///
/// # Errors
/// Output errors.
pub fn write_convergence_plot(
    studies: &[(&str, &[Fsi1Result])],
    path: &std::path::Path,
) -> Result<()> {
    use crate::output::plot::{write_line_plot, LinePlot, Series, SeriesStyle};
    let rel = |v: f64| ((v - reference::DRAG) / reference::DRAG).abs();
    let mut series = Vec::new();
    for (label, results) in studies {
        series.push(Series {
            label: format!("residual drag, {label}"),
            points: results
                .iter()
                .map(|r| (r.n_dofs as f64, rel(r.drag)))
                .collect(),
            style: SeriesStyle::LinePoints,
        });
        series.push(Series {
            label: format!("boundary drag, {label}"),
            points: results
                .iter()
                .map(|r| (r.n_dofs as f64, rel(r.drag_boundary)))
                .collect(),
            style: SeriesStyle::Dashed,
        });
    }
    let seed = reference::SEED_TABLE;
    series.push(Series {
        label: "residual drag, seed Table 6.2".into(),
        points: seed.iter().map(|s| (s.1 as f64, rel(s.3))).collect(),
        style: SeriesStyle::Points,
    });
    series.push(Series {
        label: "boundary drag, seed Table 6.2".into(),
        points: seed.iter().map(|s| (s.1 as f64, rel(s.2))).collect(),
        style: SeriesStyle::Points,
    });
    let plot = LinePlot {
        title: "fsi-1: relative drag error against unknowns (Fully Eulerian, Q1)".into(),
        x_label: "unknowns".into(),
        y_label: "relative drag error".into(),
        log_x: true,
        log_y: true,
        series,
        // In 2D, N ~ h^-2: O(h) is slope -1/2 and O(h^2) slope -1 against unknowns.
        reference_slopes: vec![(-0.5, "O(h)".into()), (-1.0, "O(h^2)".into())],
        ..Default::default()
    };
    write_line_plot(path, &plot, (1000, 720))
}

/// Writes the pictures of a solution into `dir`: `{tag}_velocity.png` (|v| per cell around
/// cylinder and bar, interface in red), `{tag}_mesh.png` (the mesh around the bar, solid /
/// fluid / cut cells coloured) and `{tag}_tip.png` (zoom on the tip).
///
/// # Errors
/// Output errors.
pub fn write_pictures(dir: &std::path::Path, tag: &str, sol: &Fsi1Solution) -> Result<()> {
    use crate::ips::reference_solid::turek_hron_bar_boundary;
    use crate::output::pictures::{write_affiliation_picture, AffiliationPicture};
    let (dofs, x) = (&sol.dofs, &sol.x);
    let nf = dofs.n_fields();
    let speed: Vec<f64> = crate::output::fields::cell_quads(dofs)
        .iter()
        .map(|c| {
            c.iter()
                .map(|&n| x[n * nf + VX].hypot(x[n * nf + VY]))
                .sum::<f64>()
                / 4.0
        })
        .collect();
    let bar = turek_hron_bar();
    let boundary = turek_hron_bar_boundary(400);
    let n = dofs.n_dofs();
    for (suffix, window, values, edges, what) in [
        (
            "velocity",
            ([0.1, 0.0], [0.9, 0.41]),
            Some(&speed[..]),
            false,
            "|v| (m/s)",
        ),
        (
            "mesh",
            ([0.12, 0.1], [0.68, 0.3]),
            None,
            true,
            "solid / fluid / cut cells",
        ),
        (
            "tip",
            ([0.56, 0.175], [0.63, 0.225]),
            None,
            true,
            "solid / fluid / cut cells at the tip",
        ),
    ] {
        let pic = AffiliationPicture {
            solid: &bar,
            ux: UX,
            reference_boundary: &boundary,
            window: Some(window),
            title: format!("fsi-1, {n} unknowns: {what}; deformed bar boundary in red"),
            cell_values: values,
            draw_edges: edges,
        };
        write_affiliation_picture(
            &dir.join(format!("{tag}_{suffix}.png")),
            &sol.mesh,
            dofs,
            x,
            &pic,
            1600,
        )?;
    }
    Ok(())
}

/// The DWR estimate of the residual drag `J_h = -R(U_h)(Ψ_h)` (seed §6.6.2; DESIGN §2.8):
/// the dual `A'(U_h)ᵀ z = 0` with `z = Ψ` on the cylinder, solved with the transposed LU of the
/// Jacobian at `x` (affiliation of `x` frozen), weights by patch-wise Q2 interpolation, the
/// estimate localized per patch ([`crate::adapt::estimator`]). `η ≈ J - J_h`.
///
/// # Errors
/// Linear solver errors.
pub fn drag_estimate(
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    params: &Fsi1Params,
) -> Result<DwrEstimate> {
    use crate::adapt::estimator;
    use crate::adapt::goal::DualData;
    if dofs.fe() != FeQ::Q1 {
        return Err(Error::InvalidParameter {
            name: "element".into(),
            reason: "the DWR weights by patch-wise Q2 interpolation need Q1 elements".into(),
        });
    }
    let cons = constraints(dofs, params.inflow);
    let assembler = Assembler::new(dofs);
    // The frozen-domain problem the solution satisfies (with the locally modified patches of
    // its state if they are on): its Jacobian for the dual, its discrete and Q2-tested forms
    // for the estimate.
    let mut kernel = FullyEulerian::new(FeQ::Q1, params.fsi.clone(), Arc::new(turek_hron_bar()));
    kernel.freeze(dofs, x);
    let data = DualData {
        rhs: vec![0.0; dofs.n_dofs()],
        lifting: Some(cylinder_test_function(dofs, VX)),
    };
    // The solve's LU choice (multifrontal, equilibrated), factorized fresh for the dual.
    let mut solver = Fsi1Solver::new(&Fsi1Params {
        lagged_lu: None,
        ..params.clone()
    });
    let (est, _) = estimator::jacobian_dual_estimate_with(
        mesh,
        &assembler,
        &kernel,
        &cons,
        x,
        &data,
        solver.as_dyn(),
    )?;
    Ok(est)
}

/// Cell flags of a Fully Eulerian DWR cycle on the Turek–Hron bar (fsi-1 drag, csm-1 tip):
/// the patches the error-balancing strategy marks from the patch indicators of `est`, and every
/// cell the interface of the solution `x` on `dofs` cuts.
pub(crate) fn dwr_flags(dofs: &DofHandler, x: &[f64], est: &DwrEstimate) -> Vec<bool> {
    dwr_flags_with_layer(dofs, x, est, false)
}

/// [`dwr_flags`], with `layer` also every cell sharing a node with a cut cell: the interface's
/// neighbours are refined with it, so that no hanging node lies on a patch the interface
/// crosses (such patches keep the cut rule instead of the locally modified element).
pub(crate) fn dwr_flags_with_layer(
    dofs: &DofHandler,
    x: &[f64],
    est: &DwrEstimate,
    layer: bool,
) -> Vec<bool> {
    dwr_flags_marked(dofs, x, est, layer, &default_marking())
}

/// [`dwr_flags_with_layer`] with the patches marked by `marking`.
pub(crate) fn dwr_flags_marked(
    dofs: &DofHandler,
    x: &[f64],
    est: &DwrEstimate,
    layer: bool,
    marking: &crate::adapt::marking::Marking,
) -> Vec<bool> {
    use crate::adapt::marking::cell_flags;
    use crate::fe::element::CHILD_NODES;
    let mut flags = cell_flags(&marking.mark(&est.patch));
    let cut = crate::output::pictures::cell_affiliation(dofs, x, &turek_hron_bar(), UX);
    let cell_nodes = |c: usize| CHILD_NODES[c % 4].map(|k| dofs.patch_nodes(c / 4)[k]);
    let mut near = vec![false; dofs.n_nodes()];
    for (c, a) in cut.iter().enumerate() {
        if a.is_none() {
            flags[c] = true;
            for n in cell_nodes(c) {
                near[n] = true;
            }
        }
    }
    if layer {
        for (c, f) in flags.iter_mut().enumerate() {
            *f |= cell_nodes(c).iter().any(|&n| near[n]);
        }
    }
    flags
}

/// Clears the refinement flags of the cells of `mesh` at level `max_level` or above.
fn cap_flags(mesh: &QuadMesh, flags: &mut [bool], max_level: u8) {
    for (f, c) in flags.iter_mut().zip(mesh.cells()) {
        *f &= c.level < max_level;
    }
}

/// Column sums of the per-iteration phase times.
fn geometry_phase_times(times: &[[f64; 3]]) -> [f64; 3] {
    times
        .iter()
        .fold([0.0; 3], |a, t| [a[0] + t[0], a[1] + t[1], a[2] + t[2]])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::fe::element::CHILD_NODES;

    /// The DWR flags with the interface layer contain every cut cell and every cell sharing a
    /// node with one; without the layer, uncut neighbours stay unflagged.
    #[test]
    fn dwr_flags_with_layer_refine_the_neighbours_of_cut_cells() {
        let mesh = QuadMesh::new(coarse_mesh(Some(21)).unwrap(), 2).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let x = vec![0.0; dofs.n_dofs()];
        let mut patch = vec![0.0; dofs.n_patches()];
        patch[0] = 1.0;
        let est = DwrEstimate { patch, total: 1.0 };
        let cut: Vec<bool> =
            crate::output::pictures::cell_affiliation(&dofs, &x, &turek_hron_bar(), UX)
                .iter()
                .map(Option::is_none)
                .collect();
        let cell_nodes = |c: usize| CHILD_NODES[c % 4].map(|k| dofs.patch_nodes(c / 4)[k]);
        let mut near = vec![false; dofs.n_nodes()];
        for c in (0..cut.len()).filter(|&c| cut[c]) {
            for n in cell_nodes(c) {
                near[n] = true;
            }
        }
        let neighbours: Vec<usize> = (0..cut.len())
            .filter(|&c| !cut[c] && c / 4 != 0 && cell_nodes(c).iter().any(|&n| near[n]))
            .collect();
        assert!(cut.iter().filter(|&&c| c).count() > 10 && neighbours.len() > 10);
        let with = dwr_flags_with_layer(&dofs, &x, &est, true);
        let without = dwr_flags_with_layer(&dofs, &x, &est, false);
        for c in 0..cut.len() {
            if cut[c] {
                assert!(with[c] && without[c], "cut cell {c} not flagged");
            }
        }
        assert!(neighbours.iter().all(|&c| with[c]));
        assert!(neighbours.iter().all(|&c| !without[c]));
        assert!(with[0] && without[0], "the marked patch");
    }

    /// The boundary forces on the locally modified root patches: the base's corners are nodes
    /// (the cylinder's crossed edges slide onto them), so a constant pressure and a linear
    /// shear, integrated exactly by the P1 and Q1 face rules, give the closed-polygon values:
    /// over the wetted circle `∫ n ds = (|base|, 0)` with `|base| = 0.02` (the base's chord
    /// between its corners), `-σ n = p n − μ a (n_y, n_x)` for `p = 1`, `v = (0, a x)`; the
    /// solid part is zero with `u = 0`. (The affiliation, and so the modification, depends
    /// on `u` only.)
    #[test]
    fn boundary_forces_on_the_modified_root_patches_are_exact_for_linear_fields() {
        let mesh = QuadMesh::new(coarse_mesh(Some(21)).unwrap(), 4).unwrap();
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let mut params = Fsi1Params::default().fsi;
        params.locally_modified = true;
        let (mu, a) = (params.rho_f * params.nu_f, 0.7);
        let nf = dofs.n_fields();
        let mut x = vec![0.0; dofs.n_dofs()];
        for n in 0..dofs.n_nodes() {
            x[n * nf + P] = 1.0;
            x[n * nf + VY] = a * dofs.node_point(n)[0];
        }
        let mut kernel = FullyEulerian::new(FeQ::Q1, params.clone(), Arc::new(turek_hron_bar()));
        kernel.freeze(&dofs, &x);
        let mods = kernel.modified_patches.clone().unwrap();
        // The nodal values of a moved node belong to its moved position.
        for (p, m) in mods.iter().enumerate() {
            let Some(m) = m else { continue };
            for k in (0..N_NODES).filter(|&k| m.moved[k]) {
                x[dofs.patch_nodes(p)[k] * nf + VY] = a * m.nodes[k][0];
            }
        }
        // Root patches whose cylinder face's midpoint moved onto a corner of the base.
        let xl = 0.2 + (0.05f64.powi(2) - 0.01f64.powi(2)).sqrt();
        let mut roots = 0;
        for (p, m) in mods.iter().enumerate() {
            let Some(m) = m else { continue };
            for (f, id) in dofs.patch_face_ids(p).into_iter().enumerate() {
                let mid = crate::fe::element::FACE_NODES[f][1];
                if id == ids::CYLINDER && m.moved[mid] {
                    let c = m.nodes[mid];
                    let d = (c[0] - xl).abs() + (c[1] - 0.19).abs().min((c[1] - 0.21).abs());
                    assert!(
                        d < 1e-10,
                        "moved cylinder node {c:?} is not a corner of the base"
                    );
                    roots += 1;
                }
            }
        }
        assert_eq!(roots, 2, "both root patches resolved");
        let [fluid, base] = boundary_force_parts(&dofs, &x, &params, Some(&mods));
        assert!(
            (fluid[0] - 0.02).abs() < 1e-10 && (fluid[1] + 0.02 * mu * a).abs() < 1e-10,
            "fluid part {fluid:?}"
        );
        assert!(base[0].abs() < 1e-14 && base[1].abs() < 1e-14, "{base:?}");
    }

    /// With the level cap, the refined mesh keeps every cell at or below the cap and refines
    /// the flagged cells below it.
    #[test]
    fn capped_flags_never_refine_beyond_the_cap() {
        let mesh = QuadMesh::new(coarse_mesh(Some(21)).unwrap(), 2).unwrap();
        // One more level on the first half of the cells: levels 2 and 3.
        let half: Vec<bool> = (0..mesh.n_active_cells())
            .map(|c| c < mesh.n_active_cells() / 2)
            .collect();
        let mesh = mesh.refine(&half).unwrap().0;
        assert_eq!(mesh.level_range(), (2, 3));
        let mut flags = vec![true; mesh.n_active_cells()];
        cap_flags(&mesh, &mut flags, 3);
        let refined = mesh.refine(&flags).unwrap().0;
        assert_eq!(refined.level_range(), (3, 3));
        assert!(refined.n_active_cells() > mesh.n_active_cells());
    }
}
