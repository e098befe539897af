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
use crate::assembly::Assembler;
use crate::error::{Error, Result};
use crate::fe::values::FaceValues;
use crate::fe::{AffineConstraints, DofHandler, FeQ, N_NODES};
use crate::ips::reference_solid::{turek_hron_bar, TUREK_HRON_BAR_RECTANGLE};
use crate::ips::ReferenceSolid;
use crate::mesh::QuadMesh;
use crate::physics::fully_eulerian::{FsiParams, FullyEulerian, N_FIELDS, P, UX, UY, VX, VY};
use crate::physics::solid_law::SvkEulerian;
use crate::solver::direct::DirectSolver;
use crate::solver::newton::{self, AssembledSystem, NewtonReport, NewtonSettings};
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
    /// Newton settings.
    pub newton: NewtonSettings,
}

impl Default for Fsi1Params {
    fn default() -> Self {
        let mut fsi = csm::CsmParams::default().fsi;
        fsi.gravity = 0.0;
        Self {
            fsi,
            inflow: 0.2,
            element: FeQ::Q1,
            newton: NewtonSettings {
                max_iterations: 25,
                ..Default::default()
            },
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
        positive("inflow", self.inflow)?;
        if !(self.fsi.lambda_s.is_finite() && self.fsi.lambda_s > -self.fsi.mu_s) {
            return Err(Error::InvalidParameter {
                name: "lambda-s".into(),
                reason: format!("must be finite and > -mu_s, got {}", self.fsi.lambda_s),
            });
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
    /// `u_x(A)` (m).
    pub ux_a: f64,
    /// `u_y(A)` (m).
    pub uy_a: f64,
    /// Newton's report.
    pub newton: NewtonReport,
    /// Total seconds.
    pub t_total: f64,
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
    let system = AssembledSystem::new(&assembler, &kernel, &cons);
    let mut solver = DirectSolver::new();
    let report = newton::solve(&system, &mut x, &mut solver, &params.newton)?;
    let (drag, lift) = residual_forces(&dofs, &assembler, &kernel, &x);
    let (drag_boundary, lift_boundary) = boundary_forces(&dofs, &x, &params.fsi);
    let (_, u_a) = csm::tip_deformation(&dofs, &x, TIP)?;
    drop(system);
    drop(assembler);
    let result = Fsi1Result {
        n_dofs: dofs.n_dofs(),
        n_cells: mesh.n_active_cells(),
        h_min: mesh.h_min(),
        drag,
        lift,
        drag_boundary,
        lift_boundary,
        ux_a: u_a[0],
        uy_a: u_a[1],
        newton: report,
        t_total: t0.elapsed().as_secs_f64(),
    };
    Ok((result, dofs, x))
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
    let nf = dofs.n_fields();
    let mu = p.rho_f * p.nu_f;
    let svk = SvkEulerian {
        mu: p.mu_s,
        lambda: p.lambda_s,
    };
    let rect = TUREK_HRON_BAR_RECTANGLE;
    let mut fv = FaceValues::new(dofs.fe(), dofs.fe().degree() + 2);
    let mut force = [0.0; 2];
    for patch in 0..dofs.n_patches() {
        let fids = dofs.patch_face_ids(patch);
        for f in 0..4 {
            if fids[f] != ids::CYLINDER {
                continue;
            }
            let nodes = dofs.patch_points(patch);
            fv.reinit(&nodes, f);
            let gn = dofs.patch_nodes(patch);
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
                let xq = fv.point(q);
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
                let n = fv.normal(q);
                for a in 0..2 {
                    force[a] -= (sigma[a][0] * n[0] + sigma[a][1] * n[1]) * fv.jxw(q);
                }
            }
        }
    }
    (force[0], force[1])
}
