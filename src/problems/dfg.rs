//! The DFG flow around a cylinder, benchmark 2D-1 (Schäfer & Turek 1996): stationary flow at
//! Re = 20 in `[0, 2.2] × [0, 0.41]` around a cylinder of diameter 0.1 centred at (0.2, 0.2).
//!
//! Quantities: drag and lift coefficients `c = 2F / (ρ Ū² D)`, both as a boundary integral of
//! the fluid stress over the cylinder and as the Babuška–Miller residual `F = -R(U_h)(Ψ_h)`
//! (DESIGN §2.7), and the pressure difference `Δp = p(0.15, 0.2) - p(0.25, 0.2)`.

use crate::assembly::{norms, Assembler};
use crate::error::{Error, Result};
use crate::fe::values::FaceValues;
use crate::fe::{AffineConstraints, DofHandler, FeQ, N_NODES};
use crate::mesh::{coarse, CoarseMesh, QuadMesh};
use crate::physics::navier_stokes::{FluidParams, NavierStokes, P, VX, VY};
use crate::solver::direct::{DirectSolver, LinearSolver};
use crate::solver::mg_solver::{GmresMultigrid, GmresMultigridSettings, LinearSolverKind};
use crate::solver::multifrontal::MultifrontalSolver;
use crate::solver::multigrid::MeshHierarchy;
use crate::solver::newton::{self, AssembledSystem, NewtonReport, NewtonSettings};
use std::sync::Arc;
use std::time::Instant;

/// Channel length.
pub const LENGTH: f64 = 2.2;
/// Channel height.
pub const HEIGHT: f64 = 0.41;
/// Cylinder centre.
pub const CENTER: [f64; 2] = [0.2, 0.2];
/// Cylinder radius.
pub const RADIUS: f64 = 0.05;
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

/// Reference values (BENCHMARKS §1).
pub mod reference {
    /// Drag coefficient (Nabh 1998; John & Matthies 2001).
    pub const DRAG: f64 = 5.57953523384;
    /// Lift coefficient.
    pub const LIFT: f64 = 0.010618948146;
    /// Pressure difference.
    pub const DP: f64 = 0.11752016697;
}

/// Parameters of a DFG 2D-1 run.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DfgParams {
    /// Fluid density ρ (kg/m³).
    pub rho: f64,
    /// Kinematic viscosity ν (m²/s).
    pub nu: f64,
    /// Mean inflow velocity Ū (m/s); the parabola's maximum is 1.5 Ū.
    pub inflow: f64,
    /// The element.
    pub element: FeQ,
    /// LPS pressure stabilization constant α_0.
    pub alpha0: f64,
    /// LPS convection stabilization constant δ_0 (0: off; Re = 20 needs none).
    #[serde(default)]
    pub delta0: f64,
    /// Newton settings.
    pub newton: NewtonSettings,
    /// The linear solver of the Newton steps; [`LinearSolverKind::GmresMg`] needs a uniformly
    /// refined mesh (hierarchy levels [`MG_COARSEST`]`..=` the mesh's level).
    #[serde(default)]
    pub linear_solver: LinearSolverKind,
    /// Relative tolerance of GMRES per Newton step (the forcing term of the inexact Newton
    /// method, see [`crate::solver::mg_solver`]), for [`LinearSolverKind::GmresMg`].
    #[serde(default = "default_gmres_rel_tol")]
    pub gmres_rel_tol: f64,
}

fn default_gmres_rel_tol() -> f64 {
    GmresMultigridSettings::default().gmres.rel_tol
}

/// Coarsest level of the multigrid hierarchy (one refinement of the 92-cell coarse mesh,
/// about 1.2e3 unknowns: its LU is negligible; a coarsest level 2 or 3 gave the same GMRES counts,
/// `docs/PERFORMANCE.md`).
pub const MG_COARSEST: u8 = 1;

impl Default for DfgParams {
    fn default() -> Self {
        Self {
            rho: 1.0,
            nu: 1e-3,
            inflow: 0.2,
            element: FeQ::Q1,
            alpha0: 0.5,
            delta0: 0.0,
            newton: NewtonSettings::default(),
            linear_solver: LinearSolverKind::Direct,
            gmres_rel_tol: default_gmres_rel_tol(),
        }
    }
}

impl DfgParams {
    /// Checks every parameter.
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] naming the first bad one.
    pub fn validate(&self) -> Result<()> {
        positive("rho-f", self.rho)?;
        positive("viscosity", self.nu)?;
        positive("inflow", self.inflow)?;
        if !(self.delta0.is_finite() && self.delta0 >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "delta0".into(),
                reason: "must be finite and >= 0".into(),
            });
        }
        if !(self.gmres_rel_tol.is_finite() && self.gmres_rel_tol > 0.0 && self.gmres_rel_tol < 1.0)
        {
            return Err(Error::InvalidParameter {
                name: "gmres-tol".into(),
                reason: format!("must be in (0, 1), got {}", self.gmres_rel_tol),
            });
        }
        if !(self.alpha0.is_finite() && self.alpha0 >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "alpha0".into(),
                reason: "must be finite and >= 0".into(),
            });
        }
        Ok(())
    }
}

/// Checks that a parameter is finite and positive.
pub fn positive(name: &str, v: f64) -> Result<()> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: name.into(),
            reason: format!("must be finite and positive, got {v}"),
        })
    }
}

/// The coarse mesh of the DFG channel.
pub fn coarse_mesh() -> Arc<CoarseMesh> {
    Arc::new(
        coarse::channel_with_hole(LENGTH, HEIGHT, CENTER, RADIUS)
            .expect("the DFG channel is valid"),
    )
}

/// Results on one mesh.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct DfgResult {
    /// Unknowns.
    pub n_dofs: usize,
    /// Active cells.
    pub n_cells: usize,
    /// Smallest cell diameter.
    pub h_min: f64,
    /// Drag coefficient, residual form.
    pub drag: f64,
    /// Lift coefficient, residual form.
    pub lift: f64,
    /// Drag coefficient, boundary integral.
    pub drag_boundary: f64,
    /// Lift coefficient, boundary integral.
    pub lift_boundary: f64,
    /// Pressure difference.
    pub dp: f64,
    /// Newton's report (with the GMRES iterations per step for an iterative solver).
    pub newton: NewtonReport,
    /// Setup seconds (dofs, constraints, pattern).
    pub t_setup: f64,
    /// Total seconds.
    pub t_total: f64,
}

/// The state of a solved DFG problem, for functionals, estimators and output.
pub struct DfgSolution {
    /// Dof handler.
    pub dofs: DofHandler,
    /// Constraints (real data).
    pub constraints: AffineConstraints,
    /// The kernel.
    pub kernel: NavierStokes,
    /// Nodal solution.
    pub x: Vec<f64>,
}

/// The inflow profile `v_x(0, y)` for mean velocity `mean`.
pub fn inflow_profile(mean: f64, y: f64) -> f64 {
    4.0 * 1.5 * mean * y * (HEIGHT - y) / (HEIGHT * HEIGHT)
}

/// Constraints of the DFG problem: hanging nodes, parabolic inflow, no-slip walls and cylinder.
pub fn constraints(dofs: &DofHandler, mean: f64) -> AffineConstraints {
    let mut c = AffineConstraints::hanging_nodes(dofs);
    c.add_dirichlet(dofs, &[ids::BOTTOM, ids::TOP, ids::CYLINDER], VX, |_| 0.0);
    c.add_dirichlet(dofs, &[ids::BOTTOM, ids::TOP, ids::CYLINDER], VY, |_| 0.0);
    c.add_dirichlet(dofs, &[ids::INFLOW], VX, |x| inflow_profile(mean, x[1]));
    c.add_dirichlet(dofs, &[ids::INFLOW], VY, |_| 0.0);
    c.close();
    c
}

/// Solves DFG 2D-1 on `mesh`, starting from `initial` (or from rest) and evaluates the
/// functionals.
///
/// # Errors
/// Invalid parameters, Newton or linear solver failure.
pub fn solve(
    mesh: &QuadMesh,
    params: &DfgParams,
    initial: Option<&dyn Fn([f64; 2]) -> [f64; 3]>,
) -> Result<(DfgResult, DfgSolution)> {
    params.validate()?;
    let dofs = DofHandler::new(mesh, params.element, 3);
    let mut x = vec![0.0; dofs.n_dofs()];
    if let Some(f) = initial {
        for n in 0..dofs.n_nodes() {
            let u = f(dofs.node_point(n));
            for k in 0..3 {
                x[dofs.dof(n, k)] = u[k];
            }
        }
    }
    solve_from(mesh, params, dofs, x)
}

/// Solves DFG 2D-1 on `mesh` with the dof handler `dofs`, starting Newton from `x` (whose
/// constrained values are overwritten with the boundary data).
///
/// # Errors
/// Invalid parameters, Newton or linear solver failure.
pub fn solve_from(
    mesh: &QuadMesh,
    params: &DfgParams,
    dofs: DofHandler,
    mut x: Vec<f64>,
) -> Result<(DfgResult, DfgSolution)> {
    params.validate()?;
    let t0 = Instant::now();
    let cons = constraints(&dofs, params.inflow);
    // The multigrid hierarchy, whose finest pattern the assembler then shares.
    let hierarchy = match params.linear_solver {
        LinearSolverKind::Direct | LinearSolverKind::Multifrontal => None,
        LinearSolverKind::GmresMg => Some(MeshHierarchy::for_uniform_mesh(
            mesh,
            MG_COARSEST,
            params.element,
            3,
            |d| constraints(d, params.inflow),
        )?),
    };
    let assembler = match &hierarchy {
        Some(h) => Assembler::with_pattern(&dofs, h.patterns[h.finest()].clone()),
        None => Assembler::new(&dofs),
    };
    let t_setup = t0.elapsed().as_secs_f64();
    let kernel = kernel(params, params.element);
    cons.distribute(&mut x);
    let system = AssembledSystem::new(&assembler, &kernel, &cons);
    let mut direct;
    let mut multifrontal;
    let mut iterative;
    let solver: &mut dyn LinearSolver = match &hierarchy {
        None if params.linear_solver == LinearSolverKind::Multifrontal => {
            multifrontal = MultifrontalSolver::new();
            &mut multifrontal
        }
        None => {
            direct = DirectSolver::new();
            &mut direct
        }
        Some(h) => {
            let mut settings = GmresMultigridSettings::default();
            settings.gmres.rel_tol = params.gmres_rel_tol;
            // The last linear solve need not go far below Newton's own stopping test.
            settings.gmres.abs_tol = 0.1 * params.newton.abs_tol;
            iterative = GmresMultigrid::new(h, &kernel, settings);
            &mut iterative
        }
    };
    let report = newton::solve(&system, &mut x, solver, &params.newton)?;
    let (drag_boundary, lift_boundary) = boundary_forces(&dofs, &x, params);
    let (drag, lift) = residual_forces(&dofs, &assembler, &kernel, &x, params);
    let dp = pressure_difference(&dofs, &x)?;
    drop(system);
    drop(assembler);
    let solution = DfgSolution {
        dofs,
        constraints: cons,
        kernel,
        x,
    };
    let result = DfgResult {
        n_dofs: solution.dofs.n_dofs(),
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
    Ok((result, solution))
}

/// Force coefficients scale `2 / (ρ Ū² D)`.
pub fn coefficient_scale(params: &DfgParams) -> f64 {
    2.0 / (params.rho * params.inflow * params.inflow * 2.0 * RADIUS)
}

/// Drag and lift coefficients as boundary integrals `F = -∫_Γ σ n ds` over the cylinder
/// (`n` the fluid's outward normal), `σ = ρν(∇v + ∇vᵀ) - pI`.
pub fn boundary_forces(dofs: &DofHandler, x: &[f64], params: &DfgParams) -> (f64, f64) {
    let nf = dofs.n_fields();
    let mu = params.rho * params.nu;
    let mut fv = FaceValues::new(dofs.fe(), dofs.fe().degree() + 2);
    let mut force = [0.0; 2];
    for p in 0..dofs.n_patches() {
        let ids = dofs.patch_face_ids(p);
        for f in 0..4 {
            if ids[f] != ids::CYLINDER {
                continue;
            }
            let nodes = dofs.patch_points(p);
            fv.reinit(&nodes, f);
            let gn = dofs.patch_nodes(p);
            for q in 0..fv.n_points() {
                let (phi, g) = (fv.values(q), fv.grads(q));
                let mut gv = [[0.0; 2]; 2];
                let mut pr = 0.0;
                for k in 0..N_NODES {
                    for a in 0..2 {
                        let c = x[gn[k] * nf + a];
                        gv[a][0] += c * g[k][0];
                        gv[a][1] += c * g[k][1];
                    }
                    pr += x[gn[k] * nf + P] * phi[k];
                }
                let n = fv.normal(q);
                for a in 0..2 {
                    let sn: f64 = (0..2)
                        .map(|b| {
                            (mu * (gv[a][b] + gv[b][a]) - if a == b { pr } else { 0.0 }) * n[b]
                        })
                        .sum();
                    force[a] -= sn * fv.jxw(q);
                }
            }
        }
    }
    let s = coefficient_scale(params);
    (s * force[0], s * force[1])
}

/// The Babuška–Miller test function: `e_k` at the velocity nodes on the cylinder, zero elsewhere,
/// hanging values from the constraints.
pub fn cylinder_test_function(dofs: &DofHandler, component: usize) -> Vec<f64> {
    let mut psi = vec![0.0; dofs.n_dofs()];
    for &(n, id) in dofs.boundary_nodes() {
        if id == ids::CYLINDER {
            psi[dofs.dof(n, component)] = 1.0;
        }
    }
    let mut h = AffineConstraints::hanging_nodes(dofs);
    h.close();
    h.distribute(&mut psi);
    psi
}

/// Drag and lift coefficients as residuals `F = -R(U_h)(Ψ_h)`.
pub fn residual_forces(
    dofs: &DofHandler,
    assembler: &Assembler,
    kernel: &NavierStokes,
    x: &[f64],
    params: &DfgParams,
) -> (f64, f64) {
    let mut none = AffineConstraints::new(dofs.n_dofs());
    none.close();
    let mut r = vec![0.0; dofs.n_dofs()];
    assembler.assemble_vector(kernel, &none, Some(x), &mut r, false);
    let s = coefficient_scale(params);
    let f = |k: usize| {
        let psi = cylinder_test_function(dofs, k);
        -s * r.iter().zip(&psi).map(|(a, b)| a * b).sum::<f64>()
    };
    (f(VX), f(VY))
}

/// `Δp = p(0.15, 0.2) - p(0.25, 0.2)`.
///
/// # Errors
/// If a point is not found in the mesh.
pub fn pressure_difference(dofs: &DofHandler, x: &[f64]) -> Result<f64> {
    let at = |pt: [f64; 2]| -> Result<f64> {
        let loc = norms::locate_point(dofs, pt).ok_or_else(|| Error::InvalidParameter {
            name: "point".into(),
            reason: format!("{pt:?} not in the mesh"),
        })?;
        Ok(norms::evaluate(dofs, x, P, &loc).0)
    };
    Ok(at([0.15, 0.2])? - at([0.25, 0.2])?)
}

/// The Stokes corner exponent of a no-slip corner of interior angle `ω ∈ [5π/4, 7π/4]`: the
/// smallest root `λ ∈ (1/2, 1)` of `sin(λω) + λ sin ω = 0` (Williams 1952), found by bisection.
/// Near the corner the velocity behaves like `r^λ`; for `ω = 3π/2` (the fluid around a
/// square's corner, or the fsi-1 bar's tip) `λ ≈ 0.5445`, and a functional like the drag
/// converges on uniform meshes at best like `h^{2λ}` (`examples/square_cylinder.rs`).
pub fn stokes_corner_exponent(omega: f64) -> f64 {
    let f = |l: f64| (l * omega).sin() + l * omega.sin();
    // f(1/2) > 0 > f(1 − ε) on this range of ω.
    let (mut a, mut b) = (0.5, 1.0 - 1e-12);
    for _ in 0..200 {
        let m = 0.5 * (a + b);
        if f(m) > 0.0 {
            a = m;
        } else {
            b = m;
        }
    }
    0.5 * (a + b)
}

/// Helper for callers that only need the FE type of a run.
pub fn element_name(fe: FeQ) -> &'static str {
    match fe {
        FeQ::Q1 => "q1",
        FeQ::Q2 => "q2",
    }
}

/// A sequence of uniformly refined DFG 2D-1 meshes.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DfgStudy {
    /// Physical and numerical parameters.
    pub params: DfgParams,
    /// Global refinements of the coarse mesh on the first mesh (at least 1).
    pub first_refinements: u8,
    /// Number of meshes.
    pub cycles: usize,
    /// Stop before a mesh with more unknowns than this.
    pub max_dofs: usize,
    /// Write a VTU file of every solution.
    pub write_vtu: bool,
    /// Extra refinement around the cylinder: after the global refinements, the cells whose
    /// centre lies within each of these distances of the cylinder centre are refined once more
    /// (in order). Empty for uniform meshes.
    #[serde(default)]
    pub cylinder_radii: Vec<f64>,
}

impl Default for DfgStudy {
    fn default() -> Self {
        Self {
            params: DfgParams::default(),
            first_refinements: 1,
            cycles: 4,
            max_dofs: 2_000_000,
            write_vtu: true,
            cylinder_radii: Vec::new(),
        }
    }
}

/// Rough number of unknowns of the DFG mesh after `refinements` global refinements (three
/// fields on about `92 · 4^r` cells), used to refuse too large problems before they start.
pub fn estimated_dofs(refinements: u8) -> usize {
    3 * (92usize << (2 * refinements as usize)) + 3 * (100usize << refinements)
}

/// The DFG mesh refined `level` times globally, then once more within each of `radii` around
/// the cylinder centre (cells selected by their centre).
///
/// # Errors
/// Invalid levels.
pub fn graded_mesh(level: u8, radii: &[f64]) -> Result<QuadMesh> {
    graded_mesh_on(coarse_mesh(), level, radii)
}

/// [`graded_mesh`] on the coarse mesh `coarse`.
///
/// # Errors
/// Invalid levels.
pub fn graded_mesh_on(coarse: Arc<CoarseMesh>, level: u8, radii: &[f64]) -> Result<QuadMesh> {
    let mut mesh = QuadMesh::new(coarse, level)?;
    for &r in radii {
        let flags: Vec<bool> = (0..mesh.n_active_cells())
            .map(|i| {
                let v = mesh.cell_vertices(i);
                let c = [(v[0][0] + v[3][0]) / 2.0, (v[0][1] + v[3][1]) / 2.0];
                (c[0] - CENTER[0]).hypot(c[1] - CENTER[1]) < r
            })
            .collect();
        mesh = mesh.refine(&flags)?.0;
    }
    Ok(mesh)
}

/// The results of a stored record ([`cycle_record`]'s keys; missing values NaN), for reports
/// rebuilt without solving.
pub fn results_from_record(rec: &crate::output::record::RunRecord) -> Vec<DfgResult> {
    rec.cycles
        .iter()
        .map(|c| {
            let v = |k: &str| c.values.get(k).copied().unwrap_or(f64::NAN);
            DfgResult {
                n_dofs: c.n_dofs,
                n_cells: c.n_cells,
                h_min: c.h_min,
                drag: v("drag"),
                lift: v("lift"),
                drag_boundary: v("drag_boundary"),
                lift_boundary: v("lift_boundary"),
                dp: v("dp"),
                t_total: c.times.get("total").copied().unwrap_or(f64::NAN),
                ..Default::default()
            }
        })
        .collect()
}

/// The record entry of one solved mesh.
pub fn cycle_record(cycle: usize, r: &DfgResult) -> crate::output::record::CycleRecord {
    use crate::output::record::{keys, CycleRecord};
    let (ta, tf, ts) = r.newton.times();
    let mut rec = CycleRecord {
        cycle,
        n_dofs: r.n_dofs,
        n_cells: r.n_cells,
        h_min: r.h_min,
        newton_iterations: r.newton.iterations(),
        linear_solver: Some(r.newton.linear_solver.clone()),
        linear_iterations: r.newton.linear_iterations(),
        ..Default::default()
    };
    for (k, v) in [
        (keys::DRAG, r.drag),
        (keys::LIFT, r.lift),
        (keys::DRAG_BOUNDARY, r.drag_boundary),
        (keys::LIFT_BOUNDARY, r.lift_boundary),
        (keys::DP, r.dp),
    ] {
        rec.values.insert(k.to_string(), v);
    }
    for (k, v) in [
        ("setup", r.t_setup),
        ("assembly", ta),
        ("factorization", tf),
        ("solve", ts),
        ("total", r.t_total),
    ] {
        rec.times.insert(k.to_string(), v);
    }
    rec
}

/// Runs the study: solves on each mesh (starting Newton from the previous solution), pushes
/// one cycle per mesh to `writer` (which rewrites `record.json` after every cycle) and calls
/// `observer` after each cycle.
///
/// # Errors
/// Invalid parameters, a problem larger than `max_dofs` on the first mesh, Newton or solver
/// failures, output errors.
pub fn run_study(
    study: &DfgStudy,
    writer: Option<&mut crate::output::record::RecordWriter>,
    observer: &mut dyn FnMut(&DfgResult),
) -> Result<Vec<DfgResult>> {
    run_study_with(study, writer, observer, &estimated_dofs, &|level| {
        graded_mesh(level, &study.cylinder_radii)
    })
}

/// [`run_study`] on the channel `coarse` instead of the DFG mesh (e.g.
/// [`coarse::channel_with_square_hole`]): the same equations, boundary data (ids 0–4 as in
/// [`ids`]) and functionals, the obstacle being boundary id 4; `cylinder_radii` refine around
/// [`CENTER`] as in [`graded_mesh`].
///
/// # Errors
/// As [`run_study`].
pub fn run_study_on(
    coarse: Arc<CoarseMesh>,
    study: &DfgStudy,
    writer: Option<&mut crate::output::record::RecordWriter>,
    observer: &mut dyn FnMut(&DfgResult),
) -> Result<Vec<DfgResult>> {
    let n = coarse.n_cells();
    let estimate = move |r: u8| 3 * ((n << (2 * r as usize)) + (n << r as usize));
    run_study_with(study, writer, observer, &estimate, &|level| {
        graded_mesh_on(coarse.clone(), level, &study.cylinder_radii)
    })
}

fn run_study_with(
    study: &DfgStudy,
    mut writer: Option<&mut crate::output::record::RecordWriter>,
    observer: &mut dyn FnMut(&DfgResult),
    estimated_dofs: &dyn Fn(u8) -> usize,
    graded_mesh: &dyn Fn(u8) -> Result<QuadMesh>,
) -> Result<Vec<DfgResult>> {
    study.params.validate()?;
    if study.first_refinements == 0 || study.first_refinements > 12 {
        return Err(Error::InvalidParameter {
            name: "refinements".into(),
            reason: format!(
                "need 1 <= refinements <= 12, got {}",
                study.first_refinements
            ),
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
    let mut results = Vec::new();
    let mut previous: Option<(QuadMesh, DfgSolution)> = None;
    for cycle in 0..study.cycles {
        let level = study.first_refinements + cycle as u8;
        if estimated_dofs(level) > study.max_dofs {
            break;
        }
        crate::perf::reset_peak_memory();
        let mesh = graded_mesh(level)?;
        if cycle > 0 && mesh.n_active_cells() * 3 > study.max_dofs {
            break;
        }
        let (result, sol) = match &previous {
            None => solve(&mesh, &study.params, None)?,
            Some((old_mesh, old)) => {
                let new_dofs = DofHandler::new(&mesh, study.params.element, 3);
                let x0 =
                    crate::fe::transfer::interpolate(old_mesh, &old.dofs, &old.x, &mesh, &new_dofs);
                solve_from(&mesh, &study.params, new_dofs, x0)?
            }
        };
        if let Some(w) = writer.as_deref_mut() {
            let mut rec = cycle_record(cycle, &result);
            rec.peak_memory_mib = crate::perf::peak_memory_mib();
            w.push_cycle(rec)?;
            if study.write_vtu {
                let path = w.dir().join(format!("dfg_{cycle:02}.vtu"));
                crate::output::fields::write_solution(
                    &path,
                    &mesh,
                    &sol.dofs,
                    &sol.x,
                    &[("p", P)],
                    &[("velocity", [VX, VY])],
                    &[],
                )?;
            }
        }
        observer(&result);
        results.push(result);
        previous = Some((mesh, sol));
    }
    Ok(results)
}

/// Writes `path`: relative errors of the residual and boundary drag, the lift and Δp against
/// the number of unknowns for each labelled study, log-log, with reference slopes.
///
/// # Errors
/// Output errors.
pub fn write_convergence_plot(
    studies: &[(&str, &[DfgResult])],
    path: &std::path::Path,
) -> Result<()> {
    use crate::output::plot::{write_line_plot, LinePlot, Series, SeriesStyle};
    let rel = |v: f64, r: f64| ((v - r) / r).abs();
    let mut series = Vec::new();
    for (label, results) in studies {
        let mk = |what: &str, style: SeriesStyle, f: &dyn Fn(&DfgResult) -> f64| Series {
            label: format!("{what}, {label}"),
            points: results.iter().map(|r| (r.n_dofs as f64, f(r))).collect(),
            style,
        };
        series.push(mk("drag residual", SeriesStyle::LinePoints, &|r| {
            rel(r.drag, reference::DRAG)
        }));
        series.push(mk("drag boundary", SeriesStyle::Dashed, &|r| {
            rel(r.drag_boundary, reference::DRAG)
        }));
        if studies.len() == 1 {
            series.push(mk("lift residual", SeriesStyle::LinePoints, &|r| {
                rel(r.lift, reference::LIFT)
            }));
            series.push(mk("dp", SeriesStyle::LinePoints, &|r| {
                rel(r.dp, reference::DP)
            }));
        }
    }
    let plot = LinePlot {
        title: "DFG 2D-1: relative drag error against unknowns".into(),
        x_label: "unknowns".into(),
        y_label: "relative error".into(),
        log_x: true,
        log_y: true,
        series,
        // In 2D, N ~ h^-2: O(h) is slope -1/2 and O(h^2) slope -1 against unknowns.
        reference_slopes: vec![
            (-0.5, "O(h)".into()),
            (-1.0, "O(h^2)".into()),
            (-2.0, "O(h^4)".into()),
        ],
        ..Default::default()
    };
    write_line_plot(path, &plot, (1000, 720))
}

/// Writes `dfg_convergence_<element>.png` into `dir` for one study (see
/// [`write_convergence_plot`]).
///
/// # Errors
/// Output errors.
pub fn write_plots(results: &[DfgResult], element: FeQ, dir: &std::path::Path) -> Result<()> {
    let label = element_name(element).to_uppercase();
    write_convergence_plot(
        &[(&label, results)],
        &dir.join(format!("dfg_convergence_{}.png", element_name(element))),
    )
}

/// The Navier–Stokes kernel of a DFG run with element `fe` (do-nothing outflow).
pub fn kernel(params: &DfgParams, fe: FeQ) -> NavierStokes {
    NavierStokes {
        fe,
        params: FluidParams {
            rho: params.rho,
            nu: params.nu,
            alpha0: params.alpha0,
            delta0: params.delta0,
            outflow_ids: vec![ids::OUTFLOW],
        },
    }
}

#[cfg(test)]
mod tests {
    use super::stokes_corner_exponent;
    use std::f64::consts::PI;

    #[test]
    fn stokes_corner_exponent_of_the_three_half_pi_corner() {
        // The known value for the L-shaped corner (Dauge 1989): λ = 0.5444837…
        let l = stokes_corner_exponent(1.5 * PI);
        assert!((l - 0.544_483_7).abs() < 1e-7, "λ = {l}");
        assert!(((l * 1.5 * PI).sin() - l).abs() < 1e-12);
        // A sharper corner is more singular.
        assert!(stokes_corner_exponent(1.75 * PI) < l);
        assert!(stokes_corner_exponent(1.25 * PI) > l);
    }
}
