//! Goal-oriented (DWR) adaptivity for the csm-1 tip deformation `u(A)` (DESIGN §2.8, seed
//! §6.5; BENCHMARKS §2.1).
//!
//! # Goal
//! `J(U) = e·u(x_A)` with `e = e_y` (default) or `e_x`, where `x_A` is the *current* position of
//! the material point `A`: `x_A - u(x_A) = A` (Initial Point Set; [`csm::tip_deformation`]).
//! Its derivative is [`TipGoal::evaluate`]'s: differentiating `x_A - u(x_A) = A` in the
//! direction `δu` gives `δx_A - δu(x_A) - ∇u(x_A) δx_A = 0`, and `u(x_A) = x_A - A`, so
//! \[ J'(U)(δU) = e·δx_A = e·(I - ∇u(x_A))^{-1} δu(x_A) . \]
//! (The shift of the evaluation point is what makes this differ from the plain point value:
//! with `F = I - ∇u`, `F^{-1}` mixes the components; for the bent bar `|∇u| ≈ 0.1`.)
//! It is a point functional: the dual has a Dirac right-hand side and a logarithmic
//! singularity at `x_A`, so the weights next to `x_A` are the least reliable part of the
//! estimate (see [`crate::adapt::goal::PointValue`]).
//!
//! # Loop ([`run`])
//! 1. Cycle 0: the pseudo-time path of [`csm::solve_pseudo_time`] on the interface-refined
//!    mesh of [`CsmParams::target_level`] (the mesh follows the interface there).
//! 2. Every cycle: the dual `A'(U_h)ᵀ z = J'(U_h)` with the Jacobian at the converged state
//!    (affiliation frozen as in the last Newton step, that of [`polish`] below), the
//!    transposed LU, weights by patch-wise Q2 interpolation, `η ≈ J(U) - J(U_h)` split per
//!    patch ([`crate::adapt::estimator::jacobian_dual_estimate`], the same kernel and code as
//!    the fsi-1 drag estimate, [`fsi1::drag_estimate`]).
//! 3. Mark as fsi-1's DWR: error balancing on the patch values plus every cut cell
//!    (`fsi1::dwr_flags`); refine (no coarsening), transfer the solution (exact: the old
//!    Q1 function is in the new space), and go to the stationary limit on the new, fixed mesh
//!    by the pseudo-time path from the transferred state (full gravity, half the motion per
//!    step; a stationary Newton solve from there fails, see `solve_on_mesh`).
//!    [`CsmRefinement::Interface`] instead refines to one more interface level (for the
//!    comparison in `docs/results/csm1_dwr.md`, by the same solver path).
//! 4. Before each estimate: the geometric fixed point from the pseudo-time limit ([`settle`]),
//!    then one stationary Newton solve on the domain frozen at its result ([`polish`]), so
//!    that `U_h` solves one discrete problem exactly.
//! 5. Stop after [`CsmDwrSettings::cycles`] cycles or before a mesh above
//!    [`CsmDwrSettings::max_dofs`] unknowns.

use super::csm::{self, CsmParams, CsmSolution, TIP};
use super::fsi1;
use crate::adapt::estimator::{self, DwrEstimate};
use crate::adapt::goal::{DualData, GoalContext, GoalFunctional};
use crate::assembly::{norms, Assembler};
use crate::error::{Error, Result};
use crate::fe::{transfer, DofHandler, FeQ, N_NODES};
use crate::ips::reference_solid::turek_hron_bar;
use crate::physics::fully_eulerian::{FullyEulerian, N_FIELDS, UX, UY};
use std::sync::Arc;
use std::time::Instant;

/// The component of the tip deformation that is the goal.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TipComponent {
    /// `u_x(A)`.
    Ux,
    /// `u_y(A)`.
    Uy,
}

impl TipComponent {
    /// 0 for `u_x`, 1 for `u_y`.
    pub fn index(self) -> usize {
        match self {
            Self::Ux => 0,
            Self::Uy => 1,
        }
    }
    /// `"ux_a"` or `"uy_a"`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Ux => "ux_a",
            Self::Uy => "uy_a",
        }
    }
    /// The reference value for gravity `g` (BENCHMARKS §2.1), if tabulated.
    pub fn reference(self, g: f64) -> Option<f64> {
        csm::reference(g).map(|r| [r.0, r.1][self.index()])
    }
}

/// The goal `J(U) = e·u(x_A)`, `x_A - u(x_A) = A` (module docs).
#[derive(Clone, Debug)]
pub struct TipGoal {
    /// The component `e`.
    pub component: TipComponent,
    /// The material point `A`.
    pub point: [f64; 2],
    /// Where Newton's search for `x_A` starts ([`csm::tip_deformation_from`]).
    pub start: [f64; 2],
}

/// [`TipGoal::evaluate`]'s result.
#[derive(Clone, Debug)]
pub struct TipGoalValue {
    /// `x_A`.
    pub x_a: [f64; 2],
    /// `u(x_A)`.
    pub u_a: [f64; 2],
    /// `J(U_h)`.
    pub value: f64,
    /// `J'(U_h)(φ_i)` for every dof `i` (before constraints).
    pub derivative: Vec<f64>,
}

impl TipGoal {
    /// The goal for csm-1's `A = (0.6, 0.2)`, the search started at `A`.
    pub fn new(component: TipComponent) -> Self {
        Self {
            component,
            point: TIP,
            start: TIP,
        }
    }

    /// `x_A`, `u(x_A)`, `J(U_h)` and `J'(U_h) = e·(I - ∇u(x_A))^{-1} φ_i(x_A)` (for the dofs of
    /// `u_x`, `u_y` of the patch containing `x_A`; derivation in the module docs).
    ///
    /// # Errors
    /// The tip not found ([`csm::tip_deformation_from`]) or `I - ∇u(x_A)` singular.
    pub fn evaluate(&self, dofs: &DofHandler, x: &[f64]) -> Result<TipGoalValue> {
        let (x_a, u_a) = csm::tip_deformation_from(dofs, x, self.point, self.start)?;
        let fail = |reason: String| Error::InvalidParameter {
            name: "tip point".into(),
            reason,
        };
        let loc = norms::locate_point(dofs, x_a)
            .ok_or_else(|| fail(format!("{x_a:?} is outside the mesh")))?;
        let (_, gx) = norms::evaluate(dofs, x, UX, &loc);
        let (_, gy) = norms::evaluate(dofs, x, UY, &loc);
        // F = I - ∇u, row i = component u_i.
        let f = [[1.0 - gx[0], -gx[1]], [-gy[0], 1.0 - gy[1]]];
        let det = f[0][0] * f[1][1] - f[0][1] * f[1][0];
        if !(det.abs() > 1e-12) {
            return Err(fail(format!("singular I - ∇u at {x_a:?}")));
        }
        let inv = [
            [f[1][1] / det, -f[0][1] / det],
            [-f[1][0] / det, f[0][0] / det],
        ];
        let c = self.component.index();
        let (phi, _) = dofs.fe().shape(loc.reference);
        let nodes = dofs.patch_nodes(loc.patch);
        let nf = dofs.n_fields();
        let mut derivative = vec![0.0; dofs.n_dofs()];
        for k in 0..N_NODES {
            if phi[k] == 0.0 {
                continue;
            }
            for (d, field) in [UX, UY].into_iter().enumerate() {
                derivative[nodes[k] * nf + field] += inv[c][d] * phi[k];
            }
        }
        Ok(TipGoalValue {
            x_a,
            u_a,
            value: u_a[c],
            derivative,
        })
    }
}

impl GoalFunctional for TipGoal {
    fn name(&self) -> String {
        self.component.name().into()
    }
    /// `J(U_h)`, NaN if the tip is not found.
    fn value(&self, ctx: &GoalContext) -> f64 {
        self.evaluate(ctx.dofs, ctx.x)
            .map(|v| v.value)
            .unwrap_or(f64::NAN)
    }
    /// `J'(U_h)`, zero if the tip is not found.
    fn derivative(&self, ctx: &GoalContext) -> DualData {
        DualData {
            rhs: self
                .evaluate(ctx.dofs, ctx.x)
                .map(|v| v.derivative)
                .unwrap_or_else(|_| vec![0.0; ctx.dofs.n_dofs()]),
            lifting: None,
        }
    }
}

/// The DWR estimate of the tip goal at the converged csm-1 state `sol`: the Fully Eulerian
/// kernel at gravity `params.gravity` with the affiliation frozen at `frozen_at` (the state of
/// the last Newton solve's domain, [`polish`]), the
/// csm-1 constraints, the dual `A'(U_h)ᵀ z = J'(U_h)` (homogeneous dual data). Returns the
/// goal value and the estimate `η ≈ J(U) - J(U_h)`.
///
/// # Errors
/// Not Q1; the tip not found; linear solver errors.
pub fn tip_estimate(
    params: &CsmParams,
    sol: &CsmSolution,
    frozen_at: &[f64],
    goal: &TipGoal,
) -> Result<(TipGoalValue, DwrEstimate)> {
    let dofs = &sol.dofs;
    if dofs.fe() != FeQ::Q1 {
        return Err(Error::InvalidParameter {
            name: "element".into(),
            reason: "the DWR weights by patch-wise Q2 interpolation need Q1 elements".into(),
        });
    }
    let value = goal.evaluate(dofs, &sol.x)?;
    let cons = csm::constraints(dofs);
    let assembler = Assembler::new(dofs);
    let mut fsi = params.fsi.clone();
    fsi.gravity = params.gravity;
    let mut kernel = FullyEulerian::new(FeQ::Q1, fsi, Arc::new(turek_hron_bar()));
    kernel.frozen_affiliation = Some(Arc::new(FullyEulerian::local_deformations(dofs, frozen_at)));
    let data = DualData {
        rhs: value.derivative.clone(),
        lifting: None,
    };
    let (est, _) =
        estimator::jacobian_dual_estimate(&sol.mesh, &assembler, &kernel, &cons, &sol.x, &data)?;
    Ok((value, est))
}

/// One stationary frozen-domain Newton solve ([`csm::newton_natural`], no time terms) from the
/// converged state `sol`, the affiliation frozen at `sol.x`; returns the state before (the
/// frozen domain) and the Newton iterations, and replaces `sol.x` by the result.
///
/// Why: the pseudo-time limit solves each step on the domain of the *previous* step and ends
/// in a limit cycle of single quadrature points flipping phase, so `U_h` is not the exact
/// solution of any one discrete problem, and `R_h(U_h)(z_h) ≠ 0` enters the estimate. Measured
/// at level 3, g = 2, without it: three runs whose `u_y(A)` agreed to 3e-5 gave estimates
/// −4.4e-3, +3.3e-3 and +11.0e-3. After this solve `U_h` solves the discrete problem on the
/// frozen domain exactly (to the Newton tolerance) and the dual is that problem's.
///
/// # Errors
/// Newton failure (then `sol` is unchanged).
pub fn polish(params: &CsmParams, sol: &mut CsmSolution) -> Result<(Vec<f64>, usize)> {
    use crate::solver::newton::{AssembledSystem, NonlinearSystem};
    let dofs = &sol.dofs;
    let cons = csm::constraints(dofs);
    let assembler = Assembler::new(dofs);
    let mut fsi = params.fsi.clone();
    fsi.gravity = params.gravity;
    let mut kernel = FullyEulerian::new(dofs.fe(), fsi, Arc::new(turek_hron_bar()));
    // The Newton tolerance of the pseudo-time path: relative to the load residual at rest.
    let load = {
        let system = AssembledSystem::new(&assembler, &kernel, &cons);
        let rest = vec![0.0; dofs.n_dofs()];
        let mut r = vec![0.0; rest.len()];
        system.residual(&rest, &mut r)?;
        r.iter().map(|v| v * v).sum::<f64>().sqrt()
    };
    let frozen = sol.x.clone();
    kernel.frozen_affiliation = Some(Arc::new(FullyEulerian::local_deformations(dofs, &frozen)));
    let system = AssembledSystem::new(&assembler, &kernel, &cons);
    let mut settings = params.newton.clone();
    settings.abs_tol = settings.abs_tol.max(params.pseudo_time.load_rel_tol * load);
    let mut x = sol.x.clone();
    let mut solver = crate::solver::direct::DirectSolver::new();
    let rep = csm::newton_natural(&system, &mut x, &mut solver, &settings)?;
    sol.x = x;
    Ok((frozen, rep.iterations()))
}

/// Settings of the adaptive loop.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CsmDwrSettings {
    /// The goal component.
    pub goal: TipComponent,
    /// Number of cycles (meshes), >= 1.
    pub cycles: usize,
    /// The loop stops before a mesh with more unknowns.
    pub max_dofs: usize,
    /// How the next mesh is made.
    #[serde(default)]
    pub refinement: CsmRefinement,
}

/// How [`run`] makes the next mesh.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CsmRefinement {
    /// The DWR marking (`fsi1::dwr_flags`).
    #[default]
    Dwr,
    /// For comparison, by the same solver path: the interface mesh of one more level
    /// around the current interface ([`csm::adapt_to_interface`] from the current mesh, so
    /// nothing is coarsened), the estimate still computed.
    Interface,
}

impl Default for CsmDwrSettings {
    fn default() -> Self {
        Self {
            goal: TipComponent::Uy,
            cycles: 4,
            max_dofs: 50_000,
            refinement: CsmRefinement::Dwr,
        }
    }
}

/// One cycle of the loop.
#[derive(Clone, Debug, serde::Serialize)]
pub struct CsmDwrCycle {
    /// Cycle number.
    pub cycle: usize,
    /// Unknowns.
    pub n_dofs: usize,
    /// Active cells.
    pub n_cells: usize,
    /// Smallest cell diameter.
    pub h_min: f64,
    /// `u_x(A)`.
    pub ux_a: f64,
    /// `u_y(A)`.
    pub uy_a: f64,
    /// `x_A`.
    pub x_a: [f64; 2],
    /// `J(U_h)`.
    pub goal: f64,
    /// `η ≈ J(U) - J(U_h)`.
    pub estimate: f64,
    /// `Σ_P |η_P|`.
    pub estimate_abs: f64,
    /// The reference `J` (BENCHMARKS §2.1) if tabulated for the gravity.
    pub reference: Option<f64>,
    /// `η / (J_ref - J_h)` if a reference exists.
    pub effectivity: Option<f64>,
    /// Whether the state was computed with the mesh following the interface (cycle 0) or on
    /// the fixed DWR mesh.
    pub remeshed: bool,
    /// Newton iterations (all time steps, the fixed point and the polish solve of this cycle).
    pub newton_iterations: usize,
    /// Pseudo-time steps.
    pub steps: usize,
    /// Largest nodal |v| (zero in the exact stationary state).
    pub max_velocity: f64,
    /// Seconds of the stationary solve (pseudo-time path and [`settle`]).
    pub t_solve: f64,
    /// Seconds of the polish solve ([`polish`]), the dual solve and the estimate.
    pub t_estimate: f64,
    /// Seconds of the cycle.
    pub t_total: f64,
    /// If the first pseudo-time attempt on a DWR mesh failed: why (the state is then that of
    /// the retry with half the motion per step).
    pub first_error: Option<String>,
    /// Frozen-domain solves of the geometric fixed point from the pseudo-time limit
    /// ([`settle`]); `None` if it failed.
    pub geometry_iterations: Option<usize>,
    /// Why [`settle`] failed (the state is then the pseudo-time limit, polished).
    pub geometry_error: Option<String>,
    /// Newton iterations of the stationary solve on the frozen domain before the estimate
    /// ([`polish`]); `None` if it failed (the estimate is then of the unpolished state).
    pub polish_iterations: Option<usize>,
}

impl CsmDwrCycle {
    /// The record entry.
    pub fn record(&self) -> crate::output::record::CycleRecord {
        use crate::output::record::{keys, CycleRecord};
        let mut rec = CycleRecord {
            cycle: self.cycle,
            n_dofs: self.n_dofs,
            n_cells: self.n_cells,
            h_min: self.h_min,
            newton_iterations: self.newton_iterations,
            ..Default::default()
        };
        for (k, v) in [
            (keys::UX_A, self.ux_a),
            (keys::UY_A, self.uy_a),
            ("goal", self.goal),
            (keys::ESTIMATE, self.estimate),
            ("estimate_abs", self.estimate_abs),
            ("steps", self.steps as f64),
            ("max_velocity", self.max_velocity),
        ] {
            rec.values.insert(k.to_string(), v);
        }
        rec.values.insert(
            "geometry_converged".into(),
            f64::from(u8::from(self.geometry_iterations.is_some())),
        );
        if let Some(n) = self.geometry_iterations {
            rec.values.insert("geometry_iterations".into(), n as f64);
        }
        if let Some(n) = self.polish_iterations {
            rec.values.insert("polish_iterations".into(), n as f64);
        }
        if let Some(r) = self.reference {
            rec.values.insert("reference".into(), r);
        }
        if let Some(e) = self.effectivity {
            rec.values.insert(keys::EFFECTIVITY.to_string(), e);
        }
        for (k, v) in [
            ("solve", self.t_solve),
            ("estimate", self.t_estimate),
            ("total", self.t_total),
        ] {
            rec.times.insert(k.to_string(), v);
        }
        rec
    }
}

/// Runs the adaptive loop (module docs); `observer` sees every cycle after its estimate (the
/// CLI writes the record there), `on_step` every pseudo-time step.
///
/// # Errors
/// Invalid parameters or settings (not Q1, no cycles), a failed solve (cycle 0's pseudo-time
/// path, or both solves of a later cycle), the tip not found, linear solver errors.
pub fn run(
    params: &CsmParams,
    settings: &CsmDwrSettings,
    observer: &mut dyn FnMut(&CsmDwrCycle),
    on_step: &mut dyn FnMut(&crate::solver::time::StepRecord),
) -> Result<(Vec<CsmDwrCycle>, CsmSolution)> {
    params.validate()?;
    if params.element != FeQ::Q1 {
        return Err(Error::InvalidParameter {
            name: "element".into(),
            reason: "DWR adaptivity needs Q1 (the weights interpolate the Q1 dual into Q2 on \
                     patches)"
                .into(),
        });
    }
    if settings.cycles == 0 {
        return Err(Error::InvalidParameter {
            name: "cycles".into(),
            reason: "must be at least 1".into(),
        });
    }
    let g = params.gravity;
    let reference = settings.goal.reference(g);
    let mut cycles = Vec::new();
    let t = Instant::now();
    let (r0, mut sol) = csm::solve_pseudo_time(params, on_step)?;
    let mut solved = Solved {
        newton_iterations: r0.steps.iter().map(|s| s.newton_iterations).sum(),
        steps: r0.steps.len(),
        max_velocity: r0.max_velocity,
        t_solve: t.elapsed().as_secs_f64(),
        first_error: None,
        polish_iterations: None,
    };
    let mut goal = TipGoal::new(settings.goal);
    goal.start = r0.x_a;
    for cycle in 0..settings.cycles {
        let ts = Instant::now();
        let settled = settle(params, &mut sol);
        if let (Err(e), true) = (&settled, params.newton.verbose) {
            eprintln!("csm dwr: the geometric fixed point failed ({e}); estimate of the pseudo-time state");
        }
        if let Ok((_, its)) = settled {
            solved.newton_iterations += its;
        }
        solved.t_solve += ts.elapsed().as_secs_f64();
        let te = Instant::now();
        let frozen = match polish(params, &mut sol) {
            Ok((frozen, its)) => {
                solved.newton_iterations += its;
                solved.polish_iterations = Some(its);
                frozen
            }
            Err(e) => {
                if params.newton.verbose {
                    eprintln!("csm dwr: the stationary polish failed ({e}); estimate unpolished");
                }
                sol.x.clone()
            }
        };
        let (value, est) = tip_estimate(params, &sol, &frozen, &goal)?;
        let t_estimate = te.elapsed().as_secs_f64();
        goal.start = value.x_a;
        let c = CsmDwrCycle {
            cycle,
            n_dofs: sol.dofs.n_dofs(),
            n_cells: sol.mesh.n_active_cells(),
            h_min: sol.mesh.h_min(),
            ux_a: value.u_a[0],
            uy_a: value.u_a[1],
            x_a: value.x_a,
            goal: value.value,
            estimate: est.total,
            estimate_abs: est.total_abs(),
            reference,
            effectivity: reference.map(|r| est.total / (r - value.value)),
            remeshed: cycle == 0,
            newton_iterations: solved.newton_iterations,
            steps: solved.steps,
            max_velocity: solved.max_velocity,
            t_solve: solved.t_solve,
            t_estimate,
            t_total: solved.t_solve + t_estimate,
            first_error: solved.first_error.clone(),
            polish_iterations: solved.polish_iterations,
            geometry_iterations: settled.as_ref().ok().map(|s| s.0),
            geometry_error: settled.err(),
        };
        observer(&c);
        cycles.push(c);
        if cycle + 1 == settings.cycles {
            break;
        }
        let mesh = match settings.refinement {
            CsmRefinement::Dwr => {
                let flags = fsi1::dwr_flags(&sol.dofs, &sol.x, &est);
                sol.mesh.refine(&flags)?.0
            }
            CsmRefinement::Interface => csm::adapt_to_interface(
                &sol.mesh,
                &sol.mesh,
                &sol.dofs,
                &sol.x,
                &turek_hron_bar(),
                params.target_level + cycle as u8 + 1,
                params.band,
            )?,
        };
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        if dofs.n_dofs() > settings.max_dofs {
            break;
        }
        let x = transfer::interpolate(&sol.mesh, &sol.dofs, &sol.x, &mesh, &dofs);
        let next = CsmSolution { mesh, dofs, x };
        let (s, new_sol) = solve_on_mesh(params, next, goal.start, on_step)?;
        solved = s;
        sol = new_sol;
    }
    Ok((cycles, sol))
}

/// What a cycle's solve did.
struct Solved {
    newton_iterations: usize,
    steps: usize,
    max_velocity: f64,
    t_solve: f64,
    first_error: Option<String>,
    polish_iterations: Option<usize>,
}

/// The stationary state on the mesh of `start` from its (transferred) state: the pseudo-time
/// path on the fixed mesh (full gravity at once, the solid moving by at most
/// [`REFINED_MESH_MOVE`] of the configured [`csm::PseudoTime::max_move_cells`] per step), retried
/// once with half of that if it fails.
///
/// Why not a stationary Newton solve from the transferred state (the geometric fixed point of
/// [`csm::solve_fixed_point`]): measured at g = 2 from the level-3 interface mesh (6270
/// unknowns) refined by one DWR step (8530 unknowns), the transferred state starts at
/// `‖R‖ = 465` and the frozen-domain Newton (natural monotonicity test) fails after 6 to 10
/// iterations (`‖R‖ = 465, 436, 382, 287, 151, 119, 115` or, in another run,
/// `…, 168, 190, 1.0e4`); on the next mesh (15720 unknowns) likewise from `‖R‖ = 2132`. The
/// refined bar is softer (Q1 locks less), so the stationary state is millimetres away from
/// the transferred one, and the frozen domain of the start is wrong by that much. The
/// pseudo-time path gets there in 28 to 59 steps. With the full `max_move_cells = 1` it
/// failed once (step 10, a Newton step that moved an extension node by 0.04 m left
/// `‖R‖ = 1.1e7` for the next step); with 0.5 all measured cycles passed.
fn solve_on_mesh(
    params: &CsmParams,
    start: CsmSolution,
    tip_start: [f64; 2],
    on_step: &mut dyn FnMut(&crate::solver::time::StepRecord),
) -> Result<(Solved, CsmSolution)> {
    let t = Instant::now();
    let mut p = params.clone();
    p.pseudo_time.ramp_time = 0.0;
    p.pseudo_time.max_move_cells *= REFINED_MESH_MOVE;
    let st = &mut p.pseudo_time.settings;
    st.monitor_tol = st.monitor_tol.max(FIXED_MESH_MONITOR_TOL);
    let mut first_error = None;
    let (r, sol) = loop {
        let attempt = CsmSolution {
            mesh: start.mesh.clone(),
            dofs: DofHandler::new(&start.mesh, FeQ::Q1, N_FIELDS),
            x: start.x.clone(),
        };
        match csm::pseudo_time_from(&p, attempt, tip_start, false, on_step) {
            Ok(done) => break done,
            Err(e) if first_error.is_none() => {
                if params.newton.verbose {
                    eprintln!("csm dwr: pseudo-time path failed ({e}); again with half the motion");
                }
                first_error = Some(e.to_string());
                p.pseudo_time.max_move_cells *= 0.5;
            }
            Err(e) => return Err(e),
        }
    };
    Ok((
        Solved {
            newton_iterations: r.steps.iter().map(|s| s.newton_iterations).sum(),
            steps: r.steps.len(),
            max_velocity: r.max_velocity,
            t_solve: t.elapsed().as_secs_f64(),
            first_error,
            polish_iterations: None,
        },
        sol,
    ))
}

/// The relative change of the tip value per step below which the stationary test of the
/// pseudo-time path on a fixed DWR mesh accepts ([`crate::solver::time::TimeSettings::
/// monitor_tol`], at least). Why: on the fixed mesh the explicit interface ends in a two-state
/// limit cycle of quadrature points flipping phase, and the estimate is of the state after
/// [`settle`] and [`polish`] anyway. Measured: on the level-3 meshes of the g = 2 study the
/// paths stop within 12 to 30 steps with it; from the level-2 interface mesh refined once
/// (5260 unknowns) the cycle alternates by 3 % in `u_x` and 1 % in `u_y` at 2.8e-4 m/s, above
/// this, and the path runs to `t_end` (111 steps to 200 s).
pub const FIXED_MESH_MONITOR_TOL: f64 = 2e-2;

/// The geometric fixed point of [`csm::solve_fixed_point`] (frozen-domain Newton solves,
/// re-frozen until the solid's nodes stop moving) from the pseudo-time limit `sol` (replaced
/// by the result if it converges). Returns the frozen-domain solves and their Newton
/// iterations, or why it failed (then `sol` is unchanged).
///
/// Why: the stationary test of the pseudo-time path on a fixed mesh (with
/// [`FIXED_MESH_MONITOR_TOL`]) also passes in a slow swing of the bar: measured on the second
/// DWR mesh from level 3 (15810 unknowns), it stopped at step 19 with `u_y(A) = −64.88e-3`
/// swinging back from −65.40e-3 (rate 1.7e-4 m/s), and on the next mesh (29920 unknowns) at
/// step 12 at −61.56e-3 while the previous mesh's state was −64.7e-3; the stationary solve on
/// the domain frozen there ([`polish`]) then gave −63.16e-3, a state whose domain is that of
/// another deformation.
pub fn settle(
    params: &CsmParams,
    sol: &mut CsmSolution,
) -> std::result::Result<(usize, usize), String> {
    let mut x = sol.x.clone();
    match csm::solve_fixed_point(
        &sol.dofs,
        &params.fsi,
        params.gravity,
        &mut x,
        &params.newton,
        params.fp_tol,
        params.max_fp.min(SETTLE_MAX_FP),
    ) {
        Ok(rep) => {
            sol.x = x;
            Ok((
                rep.newton_iterations.len(),
                rep.newton_iterations.iter().sum(),
            ))
        }
        Err(e) => Err(e.to_string()),
    }
}

/// Largest number of frozen-domain solves of [`settle`].
pub const SETTLE_MAX_FP: usize = 15;

/// The fraction of [`csm::PseudoTime::max_move_cells`] used on the refined meshes
/// (`solve_on_mesh`).
pub const REFINED_MESH_MOVE: f64 = 0.5;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::QuadMesh;

    /// `J'(U)` of the tip goal against central differences of `J` in random directions of the
    /// deformation, on a mesh with hanging nodes and a smooth bent-bar-like deformation
    /// (`|∇u| ≈ 0.1`, so `(I - ∇u)^{-1}` differs from `I` by about 10 %).
    #[test]
    fn tip_goal_derivative_matches_finite_differences() {
        let base = QuadMesh::new(csm::coarse_mesh(), 2).unwrap();
        // Refine near the tip to get hanging nodes around x_A.
        let flags: Vec<bool> = (0..base.n_active_cells())
            .map(|i| {
                let v = base.cell_vertices(i);
                let c = [
                    0.25 * v.iter().map(|p| p[0]).sum::<f64>(),
                    0.25 * v.iter().map(|p| p[1]).sum::<f64>(),
                ];
                (c[0] - 0.6).abs() < 0.08 && (c[1] - 0.2).abs() < 0.08
            })
            .collect();
        let mesh = base.refine(&flags).unwrap().0;
        let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
        let nf = N_FIELDS;
        let mut x = vec![0.0; dofs.n_dofs()];
        for n in 0..dofs.n_nodes() {
            let p = dofs.node_point(n);
            let s = (p[0] - 0.2).max(0.0);
            x[n * nf + UX] = -0.02 * s * s + 0.003 * (p[1] - 0.2);
            x[n * nf + UY] = -0.15 * s * s - 0.01 * s * (p[1] - 0.2);
        }
        let mut h = crate::fe::AffineConstraints::hanging_nodes(&dofs);
        h.close();
        h.distribute(&mut x);
        let mut rng = 12345u64;
        let mut rand = || {
            rng = rng
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (rng >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for comp in [TipComponent::Ux, TipComponent::Uy] {
            let goal = TipGoal::new(comp);
            let v = goal.evaluate(&dofs, &x).unwrap();
            assert!(v.u_a[1] < -0.01, "the tip moved: {:?}", v.u_a);
            for _ in 0..3 {
                let mut d: Vec<f64> = (0..x.len()).map(|_| rand()).collect();
                h.distribute(&mut d);
                let eps = 1e-7;
                let shifted = |s: f64| {
                    let xs: Vec<f64> = x.iter().zip(&d).map(|(a, b)| a + s * b).collect();
                    goal.evaluate(&dofs, &xs).unwrap().value
                };
                let fd = (shifted(eps) - shifted(-eps)) / (2.0 * eps);
                let exact: f64 = v.derivative.iter().zip(&d).map(|(a, b)| a * b).sum();
                assert!(
                    (fd - exact).abs() <= 1e-6 * exact.abs().max(1e-3),
                    "{comp:?}: FD {fd}, derivative {exact}"
                );
            }
            // The plain point value (without (I - ∇u)^{-1}) is measurably different.
            let loc = norms::locate_point(&dofs, v.x_a).unwrap();
            let (phi, _) = FeQ::Q1.shape(loc.reference);
            let field = [UX, UY][comp.index()];
            let mut plain = vec![0.0; x.len()];
            for (k, &node) in dofs.patch_nodes(loc.patch).iter().enumerate() {
                plain[node * nf + field] += phi[k];
            }
            let diff: f64 = plain
                .iter()
                .zip(&v.derivative)
                .map(|(a, b)| (a - b).abs())
                .sum();
            assert!(diff > 1e-3, "{comp:?}: (I - ∇u)^-1 had no effect");
        }
    }
}
