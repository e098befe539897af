//! The adaptive loop: solve → estimate → mark → refine → transfer, one record per cycle.
//!
//! # The loop (DFG 2D-1, [`run_dfg_adaptive`])
//! 1. Number the dofs of the current mesh, interpolate the previous solution onto it
//!    ([`crate::fe::transfer::interpolate`]) as Newton's start (rest on the first mesh).
//! 2. Newton's method; keep the LU of its last step.
//! 3. Functionals: residual and boundary drag/lift, `Δp`; the goal `J_h`.
//! 4. The dual problem with the transposed LU ([`super::estimator::solve_dual`]), the DWR
//!    estimate `η` and its patch indicators ([`super::estimator::estimate`]); the effectivity
//!    `η / (J_ref - J_h)`.
//! 5. Marking by the chosen [`Indicator`] (default: the mean of the partition-of-unity
//!    indicators of the primal residual, with absolute values, plus the data part, and of the
//!    dual residual) and [`Marking`] (default: error balancing; Dörfler
//!    0.5 or 0.3 reach the same errors with the same unknowns in smaller, steadier steps, see
//!    the refinement study), refinement of whole patches with 2:1 balance
//!    ([`QuadMesh::refine`]).
//!
//! The DWR estimate is computed in every cycle whatever drives the refinement, so uniform and
//! baseline runs report `η` and its effectivity too.

use super::estimator::{self, DwrEstimate};
use super::goal::{GoalContext, GoalFunctional, ResidualFunctional};
use super::marking::{cell_flags, Marking};
use crate::assembly::Assembler;
use crate::error::{Error, Result};
use crate::fe::{AffineConstraints, DofHandler, FeQ};
use crate::mesh::QuadMesh;
use crate::output::record::{keys, CycleRecord, RecordWriter};
use crate::physics::navier_stokes::{NavierStokes, VX, VY};
use crate::physics::poisson::Poisson;
use crate::problems::dfg::{self, DfgParams, DfgResult};
use crate::solver::direct::{DirectSolver, LinearSolver};
use crate::solver::newton::{self, AssembledSystem};
use std::time::Instant;

/// What drives the refinement.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Indicator {
    /// Refine every cell.
    Uniform,
    /// The patch-wise split of the DWR estimate ([`estimator::estimate`]). Its patch values
    /// contain cancelling patch-boundary terms (see [`estimator`], "Localization for
    /// marking"): kept for comparison, not suited to marking.
    Dwr,
    /// The DWR indicators of the goal localized by the partition of unity
    /// ([`estimator::pu_indicators`], plus the Dirichlet data part).
    DwrPu,
    /// As [`Indicator::DwrPu`], with the absolute values of the nodal, consistency and data
    /// parts ([`estimator::PuLocalization::patch_indicators`] with `absolute`): no
    /// cancellation inside a patch.
    DwrPuAbs,
    /// The mean of the [`Indicator::DwrPuAbs`] indicators and of the absolute dual residual
    /// indicators of the symmetric estimator ([`estimator::dual_pu_localization`]).
    DwrSym,
    /// The goal-independent hierarchical gradient indicator of the velocity
    /// ([`estimator::gradient_indicator`]).
    Gradient,
}

/// The goal of a DFG run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DfgGoal {
    /// Drag coefficient (residual form).
    Drag,
    /// Lift coefficient (residual form).
    Lift,
}

/// Settings of an adaptive DFG run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AdaptiveSettings {
    /// Global refinements of the coarse mesh before the first cycle (at least 1).
    pub first_refinements: u8,
    /// Maximum number of cycles (solved meshes).
    pub cycles: usize,
    /// Stop before solving on a mesh with more unknowns than this.
    pub max_dofs: usize,
    /// The refinement indicator.
    pub indicator: Indicator,
    /// The marking strategy (ignored for [`Indicator::Uniform`]).
    pub marking: Marking,
    /// The goal functional.
    pub goal: DfgGoal,
    /// Coarsen the patches whose marking indicator is below this fraction of the mean patch
    /// indicator ([`super::marking::coarsen_candidates`], [`QuadMesh::adapt`]; never below
    /// `first_refinements`); `None`: refine only.
    #[serde(default)]
    pub coarsen_below: Option<f64>,
}

impl Default for AdaptiveSettings {
    fn default() -> Self {
        Self {
            first_refinements: 1,
            cycles: 10,
            max_dofs: 200_000,
            indicator: Indicator::DwrSym,
            marking: Marking::FixedFraction(0.5),
            goal: DfgGoal::Drag,
            coarsen_below: None,
        }
    }
}

/// Results of one adaptive cycle.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct AdaptiveCycle {
    /// Cycle number.
    pub cycle: usize,
    /// The DFG functionals and Newton report.
    pub result: DfgResult,
    /// The goal value `J_h`.
    pub goal_value: f64,
    /// The reference value `J_ref`.
    pub goal_reference: f64,
    /// The DWR estimate `η ≈ J_ref - J_h`.
    pub estimate: f64,
    /// The part of `η` from the interpolated Dirichlet data
    /// ([`estimator::dirichlet_data_estimate`]).
    pub estimate_data: f64,
    /// `Σ_P |η_P|`.
    pub estimate_abs: f64,
    /// `Σ_P |m_P|` of the indicators `m_P` that drove the marking.
    pub marking_abs: f64,
    /// `Σ_P m_P` of the indicators that drove the marking.
    pub marking_sum: f64,
    /// `η / (J_ref - J_h)`.
    pub effectivity: f64,
    /// Seconds for the dual solve.
    pub t_dual: f64,
    /// Seconds for the estimator.
    pub t_estimate: f64,
    /// Seconds for marking and refinement (of the step after this cycle).
    pub t_refine: f64,
}

impl AdaptiveCycle {
    /// `|J_ref - J_h| / |J_ref|`.
    pub fn relative_error(&self) -> f64 {
        ((self.goal_reference - self.goal_value) / self.goal_reference).abs()
    }

    /// The record entry (keys of [`keys`] plus `goal`, `goal_error`, `estimate_abs`).
    pub fn record(&self) -> CycleRecord {
        let mut rec = dfg::cycle_record(self.cycle, &self.result);
        rec.values.insert(keys::ESTIMATE.into(), self.estimate);
        rec.values
            .insert(keys::EFFECTIVITY.into(), self.effectivity);
        rec.values.insert("goal".into(), self.goal_value);
        rec.values
            .insert("goal_error".into(), self.goal_reference - self.goal_value);
        rec.values.insert("estimate_abs".into(), self.estimate_abs);
        rec.values.insert("marking_abs".into(), self.marking_abs);
        rec.values.insert("marking_sum".into(), self.marking_sum);
        rec.values
            .insert("estimate_data".into(), self.estimate_data);
        rec.times.insert("dual".into(), self.t_dual);
        rec.times.insert("estimate".into(), self.t_estimate);
        rec.times.insert("refine".into(), self.t_refine);
        rec
    }
}

/// What the observer of [`run_dfg_adaptive`] sees after each cycle (before refinement).
pub struct CycleState<'a> {
    /// The cycle's results.
    pub cycle: &'a AdaptiveCycle,
    /// The mesh.
    pub mesh: &'a QuadMesh,
    /// Its dofs.
    pub dofs: &'a DofHandler,
    /// The primal solution.
    pub x: &'a [f64],
    /// The dual solution.
    pub z: &'a [f64],
    /// The DWR estimate with its patch indicators.
    pub estimate: &'a DwrEstimate,
    /// The indicators used for marking (one per patch).
    pub marking_indicators: &'a [f64],
}

/// Runs the adaptive DFG 2D-1 loop (module docs) with Q1 elements. Pushes one
/// [`CycleRecord`] per cycle to `writer` and calls `observer` after each cycle.
///
/// # Errors
/// Invalid parameters (Q2 elements, `first_refinements` 0), Newton or linear solver failures,
/// output errors.
pub fn run_dfg_adaptive(
    params: &DfgParams,
    settings: &AdaptiveSettings,
    mut writer: Option<&mut RecordWriter>,
    observer: &mut dyn FnMut(&CycleState),
) -> Result<Vec<AdaptiveCycle>> {
    params.validate()?;
    if params.element != FeQ::Q1 {
        return Err(Error::InvalidParameter {
            name: "element".into(),
            reason: "the DWR weights by patch-wise Q2 interpolation need Q1 elements".into(),
        });
    }
    let mut mesh = QuadMesh::new(dfg::coarse_mesh(), settings.first_refinements)?;
    let mut previous: Option<(QuadMesh, DofHandler, Vec<f64>)> = None;
    let mut out = Vec::new();
    for cycle in 0..settings.cycles {
        let dofs = DofHandler::new(&mesh, FeQ::Q1, 3);
        if dofs.n_dofs() > settings.max_dofs && cycle > 0 {
            break;
        }
        let start = previous
            .as_ref()
            .map(|(om, od, ox)| (om, od, ox.as_slice()));
        let DfgCycle {
            cycle: mut rec,
            dofs,
            x,
            z,
            estimate: est,
        } = dfg_cycle(&mesh, dofs, params, settings.goal, start)?;
        rec.cycle = cycle;
        // Step 5: marking indicators.
        let marking_indicators = match settings.indicator {
            Indicator::Uniform => vec![1.0; dofs.n_patches()],
            Indicator::Dwr => est.patch.clone(),
            Indicator::DwrPu => pu_marking_indicators(&mesh, &dofs, params, &x, &z, false)?,
            Indicator::DwrPuAbs => pu_marking_indicators(&mesh, &dofs, params, &x, &z, true)?,
            Indicator::DwrSym => {
                let mut m = pu_marking_indicators(&mesh, &dofs, params, &x, &z, true)?;
                let assembler = Assembler::new(&dofs);
                let dual =
                    estimator::dual_pu_localization(&mesh, &assembler, &ns_kernel(params), &x, &z)
                        .expect("the Navier–Stokes kernel provides the dual localization")
                        .patch_indicators(&dofs, true);
                for (a, b) in m.iter_mut().zip(&dual) {
                    *a = 0.5 * (*a + b);
                }
                m
            }
            Indicator::Gradient => estimator::gradient_indicator(&mesh, &dofs, &x, &[VX, VY]),
        };
        rec.marking_abs = marking_indicators.iter().map(|v| v.abs()).sum();
        rec.marking_sum = marking_indicators.iter().sum();
        observer(&CycleState {
            cycle: &rec,
            mesh: &mesh,
            dofs: &dofs,
            x: &x,
            z: &z,
            estimate: &est,
            marking_indicators: &marking_indicators,
        });
        let last = cycle + 1 == settings.cycles;
        if !last {
            let t3 = Instant::now();
            let flags = match settings.indicator {
                Indicator::Uniform => vec![true; mesh.n_active_cells()],
                _ => cell_flags(&settings.marking.mark(&marking_indicators)),
            };
            let new_mesh = match (settings.indicator, settings.coarsen_below) {
                (Indicator::Uniform, _) | (_, None) => mesh.refine(&flags)?.0,
                (_, Some(fraction)) => {
                    let coarsen = cell_flags(&super::marking::coarsen_candidates(
                        &marking_indicators,
                        fraction,
                    ));
                    mesh.adapt(&flags, &coarsen, settings.first_refinements)?
                }
            };
            rec.t_refine = t3.elapsed().as_secs_f64();
            previous = Some((std::mem::replace(&mut mesh, new_mesh), dofs.clone(), x));
        }
        if let Some(w) = writer.as_deref_mut() {
            w.push_cycle(rec.record())?;
        }
        out.push(rec);
        if last {
            break;
        }
    }
    Ok(out)
}

/// The partition-of-unity localized DWR indicators of a solved DFG mesh: residual part
/// ([`estimator::pu_indicators`]) plus Dirichlet data part.
fn pu_marking_indicators(
    mesh: &QuadMesh,
    dofs: &DofHandler,
    params: &DfgParams,
    x: &[f64],
    z: &[f64],
    absolute: bool,
) -> Result<Vec<f64>> {
    let cons = dfg::constraints(dofs, params.inflow);
    let assembler = Assembler::new(dofs);
    let kernel = ns_kernel(params);
    let pu = estimator::pu_localization(mesh, &assembler, &kernel, x, z).ok_or_else(|| {
        Error::InvalidParameter {
            name: "indicator".into(),
            reason: "the kernel has no partition-of-unity localization".into(),
        }
    })?;
    let mut eta = pu.patch_indicators(dofs, absolute);
    let data = estimator::dirichlet_data_estimate(mesh, &assembler, &kernel, &cons, x, z)
        .unwrap_or_default();
    for (e, d) in eta.iter_mut().zip(&data) {
        *e += if absolute { d.abs() } else { *d };
    }
    Ok(eta)
}

/// The Q1 Navier–Stokes kernel of a DFG run.
fn ns_kernel(params: &DfgParams) -> NavierStokes {
    dfg::kernel(params, FeQ::Q1)
}

/// One solved and estimated DFG mesh ([`dfg_cycle`]).
pub struct DfgCycle {
    /// The cycle's results (`cycle` 0, `t_refine` 0).
    pub cycle: AdaptiveCycle,
    /// Its dofs.
    pub dofs: DofHandler,
    /// The primal solution.
    pub x: Vec<f64>,
    /// The dual solution.
    pub z: Vec<f64>,
    /// The DWR estimate (residual and Dirichlet data parts) with its patch indicators.
    pub estimate: DwrEstimate,
}

/// Steps 1 to 4 of the loop (module docs) on `mesh` with the Q1 dofs `dofs`: Newton from
/// `start` (a previous mesh, its dofs and solution, interpolated) or from rest, the
/// functionals, the dual and the estimate `η = η_R + η_D` (residual part,
/// [`estimator::estimate`], and Dirichlet data part, [`estimator::dirichlet_data_estimate`]).
///
/// # Errors
/// Newton or linear solver failures.
pub fn dfg_cycle(
    mesh: &QuadMesh,
    dofs: DofHandler,
    params: &DfgParams,
    goal_kind: DfgGoal,
    start: Option<(&QuadMesh, &DofHandler, &[f64])>,
) -> Result<DfgCycle> {
    let t0 = Instant::now();
    let (component, reference) = match goal_kind {
        DfgGoal::Drag => (VX, dfg::reference::DRAG),
        DfgGoal::Lift => (VY, dfg::reference::LIFT),
    };
    // Step 1: transfer of the previous solution.
    let mut x = match start {
        None => vec![0.0; dofs.n_dofs()],
        Some((om, od, ox)) => crate::fe::transfer::interpolate(om, od, ox, mesh, &dofs),
    };
    let cons = dfg::constraints(&dofs, params.inflow);
    cons.distribute(&mut x);
    let assembler = Assembler::new(&dofs);
    let t_setup = t0.elapsed().as_secs_f64();
    let kernel = ns_kernel(params);
    // Step 2: Newton.
    let system = AssembledSystem::new(&assembler, &kernel, &cons);
    let mut solver = DirectSolver::new();
    let report = newton::solve(&system, &mut x, &mut solver, &params.newton)?;
    drop(system);
    // Step 3: functionals.
    let (drag_boundary, lift_boundary) = dfg::boundary_forces(&dofs, &x, params);
    let (drag, lift) = dfg::residual_forces(&dofs, &assembler, &kernel, &x, params);
    let dp = dfg::pressure_difference(&dofs, &x)?;
    let mut none = AffineConstraints::new(dofs.n_dofs());
    none.close();
    let mut raw = vec![0.0; dofs.n_dofs()];
    assembler.assemble_vector(&kernel, &none, Some(&x), &mut raw, false);
    let goal = ResidualFunctional {
        label: format!("{goal_kind:?}").to_lowercase(),
        psi: dfg::cylinder_test_function(&dofs, component),
        scale: dfg::coefficient_scale(params),
    };
    let ctx = GoalContext {
        dofs: &dofs,
        x: &x,
        raw_residual: &raw,
    };
    let j_h = goal.value(&ctx);
    // Step 4: dual and estimate.
    let t1 = Instant::now();
    let z = estimator::solve_dual(
        &assembler,
        &kernel,
        &cons,
        &x,
        &solver,
        &goal.derivative(&ctx),
    )?;
    let t_dual = t1.elapsed().as_secs_f64();
    let t2 = Instant::now();
    let mut est = estimator::estimate(mesh, &assembler, &kernel, &x, &z);
    let data = estimator::dirichlet_data_estimate(mesh, &assembler, &kernel, &cons, &x, &z)
        .expect("the Navier–Stokes kernel provides the linearized form");
    for (e, d) in est.patch.iter_mut().zip(&data) {
        *e += d;
    }
    let estimate_data: f64 = data.iter().sum();
    est.total += estimate_data;
    let t_estimate = t2.elapsed().as_secs_f64();
    let result = DfgResult {
        n_dofs: dofs.n_dofs(),
        n_cells: mesh.n_active_cells(),
        h_min: mesh.h_min(),
        drag,
        lift,
        drag_boundary,
        lift_boundary,
        dp,
        newton: report,
        t_setup,
        t_total: t0.elapsed().as_secs_f64(),
    };
    let rec = AdaptiveCycle {
        cycle: 0,
        result,
        goal_value: j_h,
        goal_reference: reference,
        estimate: est.total,
        estimate_data,
        estimate_abs: est.total_abs(),
        marking_abs: 0.0,
        marking_sum: 0.0,
        effectivity: est.total / (reference - j_h),
        t_dual,
        t_estimate,
        t_refine: 0.0,
    };
    Ok(DfgCycle {
        cycle: rec,
        dofs,
        x,
        z,
        estimate: est,
    })
}

/// One cycle of the Poisson verification ([`poisson_dwr_cycle`]).
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct PoissonCycle {
    /// Unknowns.
    pub n_dofs: usize,
    /// Active cells.
    pub n_cells: usize,
    /// Hanging nodes.
    pub n_hanging: usize,
    /// `J(u_h)`.
    pub goal_value: f64,
    /// `J(u) - J(u_h)` (from the given reference value).
    pub error: f64,
    /// `η`.
    pub estimate: f64,
    /// `η / (J(u) - J(u_h))`.
    pub effectivity: f64,
}

/// Solves `-Δu = f`, `u = g` on the boundary, with Q1 on `mesh`, estimates the error of
/// `goal` by DWR and returns the cycle data and the patch indicators.
///
/// # Errors
/// Linear solver errors.
pub fn poisson_dwr_cycle(
    mesh: &QuadMesh,
    f: impl Fn([f64; 2]) -> f64 + Sync,
    g: impl Fn([f64; 2]) -> f64,
    goal: &dyn GoalFunctional,
    reference: f64,
) -> Result<(PoissonCycle, DwrEstimate)> {
    let dofs = DofHandler::new(mesh, FeQ::Q1, 1);
    let mut cons = AffineConstraints::hanging_nodes(&dofs);
    let ids: Vec<u8> = (0..=254).collect();
    cons.add_dirichlet(&dofs, &ids, 0, g);
    cons.close();
    let assembler = Assembler::new(&dofs);
    let kernel = Poisson { fe: FeQ::Q1, f };
    let mut a = assembler.new_matrix();
    let mut x = vec![0.0; dofs.n_dofs()];
    assembler.assemble_system(&kernel, &cons, None, &mut a, &mut x, true);
    let mut solver = DirectSolver::new();
    solver.factorize(&a)?;
    solver.solve_in_place(&mut x)?;
    cons.distribute(&mut x);
    let ctx = GoalContext {
        dofs: &dofs,
        x: &x,
        raw_residual: &[],
    };
    let j_h = goal.value(&ctx);
    // The Poisson kernel ignores the solution for its matrix, so the "Newton matrix" is `a`.
    let z = estimator::solve_dual(
        &assembler,
        &kernel,
        &cons,
        &x,
        &solver,
        &goal.derivative(&ctx),
    )?;
    let est = estimator::estimate(mesh, &assembler, &kernel, &x, &z);
    let error = reference - j_h;
    Ok((
        PoissonCycle {
            n_dofs: dofs.n_dofs(),
            n_cells: mesh.n_active_cells(),
            n_hanging: dofs.hanging_nodes().len(),
            goal_value: j_h,
            error,
            estimate: est.total,
            effectivity: est.total / error,
        },
        est,
    ))
}
