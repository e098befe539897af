//! The dual-weighted residual estimator: dual solve, weights by patch-wise higher-order
//! interpolation, and the localized estimate.
//!
//! # Weights
//! For a Q1 dual `z_h` the patch-wise biquadratic interpolation `I^{(2)}_{2h} z_h` is the Q2
//! function on the patch with the same nine nodal values `z̃_n` (below: `z̃_n = z_n` except at
//! hanging nodes). With `r^{E}_{P,n}` the patch residual of the Q1 solution tested with the `E`
//! basis function of local dof `n` ([`WeightedResidual::residual_tested`]),
//! \[ η_P = -R(U_h)(I^{(2)}_{2h} z_h - z_h)|_P = -\sum_{n} \big( z̃_n r^{Q2}_{P,n} - z_n r^{Q1}_{P,n} \big). \]
//! The sign convention (`η ≈ J(U) - J(U_h)`) is derived in [`crate::adapt::goal`]. The
//! Q1-tested part is the *discrete* residual (standard rule, with the LPS stabilization: exactly
//! what Newton solved), the Q2-tested part the *continuous* form (3×3 Gauss points per cell, no
//! stabilization, curved boundary faces bent, see below), so
//! `η = -R(U_h)(I^{(2)}_{2h} z_h) + R_h(U_h)(z_h)` also contains the stabilization and
//! quadrature consistency errors. Since `R_h(U_h)(z_h - g) = 0`,
//! `J_h + η = -R(U_h)(I^{(2)}_{2h} z_h)` for the residual drag.
//!
//! # What the residual part does not see (measured on DFG 2D-1, not details)
//! The representation `J(U) - J_h ≈ -R(U)(z) + R_h(U_h)(z_h)` of [`crate::adapt::goal`]
//! holds on the *exact* domain with the *exact* Dirichlet data. The Q1 solution lives on the
//! polygon inscribed in the cylinder and takes the nodal interpolant of the parabolic inflow;
//! both errors are `O(h²)`, the order of the goal error, and the patch-wise estimate above
//! missed them (uniform meshes: effectivity −3.3 … +0.10). Hence:
//! * the Q2-tested continuous form is evaluated on the patch map with the cylinder faces bent
//!   onto the parabola through their nodes
//!   ([`crate::physics::navier_stokes::NavierStokes::residual_tested_into`]); this adds the
//!   polygon's error, `+0.95 %` of the drag on the coarsest mesh, falling by 3.6 to 3.8 per
//!   refinement;
//! * the data error `-R'(U_h)(e_D, z)`, `e_D` the data error `g - g_h` extended into each
//!   inflow patch ([`data_direction`]), is added per patch ([`dirichlet_data_estimate`]):
//!   `+1.9 %` of the drag on the coarsest mesh, falling by 3.7 to 4.0 per refinement (the
//!   interpolated parabola carries `Σ h_i³ / H³` too little flux).
//!
//! With both, the uniform effectivities are 0.71 and 0.99 on the meshes with 72096 and 285504
//! unknowns. On the coarser meshes the linearized representation itself fails (with a dual from
//! a four times refined mesh instead of `I^{(2)}_{2h} z_h` it gives −0.3, 0.45, 0.8 on the three
//! coarsest meshes).
//!
//! # Hanging nodes (measured, not a detail)
//! Taking the nine nodal values of `z_h` as they are (hanging node = mean of the coarse
//! *cell* edge's ends) gives a patch-wise Q2 function that is *discontinuous* across edges with
//! hanging nodes: on the fine side the three edge values are collinear, so the interpolant is
//! linear there, on the coarse side it is quadratic over the twice longer patch edge. The
//! patch-wise weak form then misses `Σ_E ∫_E ∂_n u_h [w]`, with `[w] = O(h²)` — the *same* order
//! as the goal error. Measured on the Poisson smoothed point value (tests/dwr.rs): uniform
//! meshes gave effectivity 1.000, adapted ones 2 to 10. The fix used here: the Q2 interpolant
//! is made conforming by giving each hanging node the Q2 hanging-node value (quadratic
//! interpolation along the coarse patch edge, 3/8, 3/4, −1/8), [`q2_interpolant_values`]. Then
//! `I^{(2)}_{2h} z_h` is a continuous piecewise-Q2 function on the patch mesh and the weight
//! `w` is nonzero at hanging nodes. Per cell we report a quarter of `η_P` (cells are refined
//! in whole patches anyway).
//!
//! # Localization for marking (measured, not a detail)
//! The patch-wise split `η_P` of [`estimate`] sums to the estimate but is useless for marking:
//! `-R(U_h)(w)|_P` contains the patch-boundary terms `∫_{∂P} σ(U_h) n · w`, of lower order
//! than the local contributions, which cancel between neighbours; with the absolute pressure in
//! `σ` and the upstream layer of the drag dual they dominate near the inflow. On the meshes of
//! the study's `dwr_fraction` (53382 unknowns) the absolute patch values over `x < 0.1` summed
//! to 9.6e-3 of the drag, those of the partition-of-unity localization [`pu_localization`] of
//! the same residual to 2.5e-5; over the whole domain `Σ_P |η_P| / |η|` is 60 to 280. The
//! partition-of-unity indicators have a clear sign structure instead (around the cylinder a
//! positive layer within 0.009 of the surface and a negative one outside, negative along the
//! channel walls beside it). Marking uses them ([`PuLocalization::patch_indicators`]) plus
//! the data part of [`dirichlet_data_estimate`], which is localized on the inflow patches.
//! Measured in the refinement study (`examples/refinement_study.rs`, Dörfler marking with 0.5
//! or 0.3): with both, the drag error crosses 1e-4 at 76000 to 78000 unknowns (log-log
//! interpolation between cycles; uniform refinement: about 428000), the effectivity is 0.92 to
//! 1.12 from 10000 unknowns on, and the meshes are refined at the cylinder, in the gaps beside
//! it along the walls, upstream and in the near wake. The patch-wise split reached 1e-4 for
//! good only with 141636 unknowns. Adding the dual residual of the symmetric estimator
//! ([`dual_pu_localization`], `-R'(U_h)(I^{(2)}_{2h} u_h - u_h, z_h)`, whose total follows the
//! primal one: 0.7 of it on the uniform mesh with 72096 unknowns) to the marking, as the mean
//! of both absolute localizations, moves the crossing to about 72000 unknowns.

use super::goal::DualData;
use crate::assembly::{Assembler, LocalSystem, PatchContext, PatchKernel};
use crate::error::Result;
use crate::fe::{AffineConstraints, DofHandler, FeQ, FeValues, Quadrature, N_NODES};
use crate::mesh::QuadMesh;
use crate::physics::fully_eulerian::{FsiScratch, FsiTestScratch, FullyEulerian};
use crate::physics::navier_stokes::{NavierStokes, NsTestScratch};
use crate::physics::poisson::{Poisson, PoissonTestScratch, TestValues};
use crate::solver::direct::LinearSolver;

/// Gauss points per cell and direction for the Q2-tested (continuous) residual.
pub const N_GAUSS_Q2: usize = 3;

/// A physics kernel whose residual can be tested with Q2 against a Q1 solution.
pub trait WeightedResidual: Sync {
    /// Per-thread scratch.
    type WeightScratch: Send;
    /// A fresh scratch.
    fn weight_scratch(&self) -> Self::WeightScratch;
    /// The residual of the Q1 solution (`ctx.solution`) tested with the nine (per field)
    /// basis functions of `test`: for [`FeQ::Q1`] the *discrete* residual `R_h(U_h)(φ_k)`
    /// (exactly what the solver made zero), for [`FeQ::Q2`] the *continuous* form
    /// `R(U_h)(ψ_k)` ([`N_GAUSS_Q2`] points, no stabilization).
    fn residual_tested(
        &self,
        ctx: &PatchContext,
        test: FeQ,
        s: &mut Self::WeightScratch,
        out: &mut [f64],
    );
    /// The linearized continuous form `R'(U_h)(δ, ψ_k)` for the Q2 basis functions `ψ_k`
    /// in the direction `δ = Σ_n d^{(2)}_n ψ_n - Σ_n d^{(1)}_n φ_n` (`dir_q2`, `dir_q1`:
    /// local coefficients in the Q2 and Q1 basis), on the geometry of the Q2-tested residual.
    /// Returns `false` if the kernel does not provide it (then the Dirichlet data error is not
    /// estimated, [`dirichlet_data_estimate`]).
    /// The partition-of-unity localization `out[n] = R(U_h)(w φ_n)` of the continuous form
    /// for the nine Q1 hats of the patch and the weight
    /// `w = Σ_k w^{(2)}_k ψ_k - Σ_k w^{(1)}_k φ_k` ([`pu_indicators`]); also returns in
    /// `consistency` the patch's `R_h(U_h)(z_h) - R(U_h)(z_h)` for the Q1 coefficients `w_q1`.
    /// Returns `false` if the kernel does not provide it.
    fn pu_localized(
        &self,
        _ctx: &PatchContext,
        _w_q2: &[f64],
        _w_q1: &[f64],
        _s: &mut Self::WeightScratch,
        _out: &mut [f64; N_NODES],
        _consistency: &mut f64,
    ) -> bool {
        false
    }
    /// The partition-of-unity localization of the linearized form in a weighted direction,
    /// `out[n] = R'(U_h)(δ φ_n, Z)` with `δ = Σ_k d^{(2)}_k ψ_k - Σ_k d^{(1)}_k φ_k` and the Q1
    /// function `Z` with local coefficients `z` ([`dual_pu_localization`]). Returns `false` if
    /// the kernel does not provide it.
    fn linearized_pu(
        &self,
        _ctx: &PatchContext,
        _dir_q2: &[f64],
        _dir_q1: &[f64],
        _z: &[f64],
        _s: &mut Self::WeightScratch,
        _out: &mut [f64; N_NODES],
    ) -> bool {
        false
    }
    fn linearized_tested_q2(
        &self,
        _ctx: &PatchContext,
        _dir_q2: &[f64],
        _dir_q1: &[f64],
        _s: &mut Self::WeightScratch,
        _out: &mut [f64],
    ) -> bool {
        false
    }
}

/// Scratch of the Navier–Stokes estimator kernel.
pub struct NsWeightScratch {
    q1: NsTestScratch,
    q2: NsTestScratch,
    q1_continuous: NsTestScratch,
    buf: [Vec<f64>; 2],
}

impl WeightedResidual for NavierStokes {
    type WeightScratch = NsWeightScratch;
    fn weight_scratch(&self) -> NsWeightScratch {
        debug_assert_eq!(
            self.fe,
            FeQ::Q1,
            "DWR weights by Q2 interpolation need a Q1 solution"
        );
        NsWeightScratch {
            q1: self.tested_scratch(FeQ::Q1, self.fe.degree() + 1),
            q2: self.tested_scratch(FeQ::Q2, N_GAUSS_Q2),
            q1_continuous: self.tested_scratch(FeQ::Q1, N_GAUSS_Q2),
            buf: [vec![0.0; 27], vec![0.0; 27]],
        }
    }
    fn pu_localized(
        &self,
        ctx: &PatchContext,
        w_q2: &[f64],
        w_q1: &[f64],
        s: &mut NsWeightScratch,
        out: &mut [f64; N_NODES],
        consistency: &mut f64,
    ) -> bool {
        self.pu_localized_into(ctx, w_q2, w_q1, &mut s.q2, out);
        self.residual_tested_into(ctx, true, &mut s.q1, &mut s.buf[0]);
        self.residual_tested_into(ctx, false, &mut s.q1_continuous, &mut s.buf[1]);
        *consistency = (0..27).map(|k| w_q1[k] * (s.buf[0][k] - s.buf[1][k])).sum();
        true
    }
    fn residual_tested(
        &self,
        ctx: &PatchContext,
        test: FeQ,
        s: &mut NsWeightScratch,
        out: &mut [f64],
    ) {
        match test {
            FeQ::Q1 => self.residual_tested_into(ctx, true, &mut s.q1, out),
            FeQ::Q2 => self.residual_tested_into(ctx, false, &mut s.q2, out),
        }
    }
    fn linearized_tested_q2(
        &self,
        ctx: &PatchContext,
        dir_q2: &[f64],
        dir_q1: &[f64],
        s: &mut NsWeightScratch,
        out: &mut [f64],
    ) -> bool {
        self.linearized_tested_into(ctx, dir_q2, dir_q1, &mut s.q2, out);
        true
    }
    fn linearized_pu(
        &self,
        ctx: &PatchContext,
        dir_q2: &[f64],
        dir_q1: &[f64],
        z: &[f64],
        s: &mut NsWeightScratch,
        out: &mut [f64; N_NODES],
    ) -> bool {
        self.linearized_pu_into(ctx, dir_q2, dir_q1, z, &mut s.q2, out);
        true
    }
}

/// Scratch of the Fully Eulerian estimator kernel.
pub struct FsiWeightScratch {
    s: FsiScratch,
    t: FsiTestScratch,
    local: LocalSystem,
}

impl WeightedResidual for FullyEulerian {
    type WeightScratch = FsiWeightScratch;
    fn weight_scratch(&self) -> FsiWeightScratch {
        debug_assert_eq!(
            self.fe,
            FeQ::Q1,
            "DWR weights by Q2 interpolation need a Q1 solution"
        );
        let n = crate::physics::fully_eulerian::N_FIELDS * N_NODES;
        let local = LocalSystem {
            n,
            matrix: Vec::new(),
            vector: vec![0.0; n],
            want_matrix: false,
        };
        FsiWeightScratch {
            s: self.scratch(),
            t: self.tested_scratch(),
            local,
        }
    }
    fn residual_tested(
        &self,
        ctx: &PatchContext,
        test: FeQ,
        s: &mut FsiWeightScratch,
        out: &mut [f64],
    ) {
        match test {
            FeQ::Q1 => {
                s.local.vector.iter_mut().for_each(|v| *v = 0.0);
                self.local_system(ctx, &mut s.s, &mut s.local);
                out[..s.local.vector.len()].copy_from_slice(&s.local.vector);
            }
            FeQ::Q2 => self.residual_tested_q2_into(ctx, &mut s.s, &mut s.t, out),
        }
    }
}

/// Scratch of the Poisson estimator kernel.
pub struct PoissonWeightScratch {
    q1: PoissonTestScratch,
    q2: PoissonTestScratch,
}

impl<F: Fn([f64; 2]) -> f64 + Sync> WeightedResidual for Poisson<F> {
    type WeightScratch = PoissonWeightScratch;
    fn weight_scratch(&self) -> PoissonWeightScratch {
        PoissonWeightScratch {
            q1: self.tested_scratch(FeQ::Q1, 2),
            q2: self.tested_scratch(FeQ::Q2, N_GAUSS_Q2),
        }
    }
    fn residual_tested(
        &self,
        ctx: &PatchContext,
        test: FeQ,
        s: &mut PoissonWeightScratch,
        out: &mut [f64],
    ) {
        match test {
            FeQ::Q1 => self.residual_tested_into(ctx, &mut s.q1, out),
            FeQ::Q2 => self.residual_tested_into(ctx, &mut s.q2, out),
        }
    }
}

/// Runs a [`WeightedResidual`] with one test element through the assembler.
struct TestedKernel<'a, E>(&'a E, FeQ);

impl<E: WeightedResidual> PatchKernel for TestedKernel<'_, E> {
    type Scratch = E::WeightScratch;
    fn scratch(&self) -> Self::Scratch {
        self.0.weight_scratch()
    }
    fn local_system(&self, ctx: &PatchContext, s: &mut Self::Scratch, out: &mut LocalSystem) {
        self.0.residual_tested(ctx, self.1, s, &mut out.vector);
    }
}

/// The nodal values of the conforming patch-wise Q2 interpolant `I^{(2)}_{2h} z_h` of a Q1
/// function `z` on `mesh`: `z` itself except at hanging nodes, which get the Q2 hanging-node
/// value (1D quadratic interpolation along the coarse patch edge) instead of the Q1 one (mean of
/// the coarse cell edge's ends). See the module docs for why.
pub fn q2_interpolant_values(mesh: &QuadMesh, dofs: &DofHandler, z: &[f64]) -> Vec<f64> {
    let mut zt = z.to_vec();
    if dofs.hanging_nodes().is_empty() {
        return zt;
    }
    let dofs2 = DofHandler::new(mesh, FeQ::Q2, dofs.n_fields());
    debug_assert_eq!(
        dofs2.n_nodes(),
        dofs.n_nodes(),
        "node numbering must not depend on the element"
    );
    let mut c = AffineConstraints::hanging_nodes(&dofs2);
    c.close();
    c.distribute(&mut zt);
    zt
}

/// A localized error estimate.
#[derive(Clone, Debug, Default)]
pub struct DwrEstimate {
    /// Signed indicator of every patch; `Σ_P η_P = η`.
    pub patch: Vec<f64>,
    /// `η ≈ J(U) - J(U_h)`.
    pub total: f64,
}

impl DwrEstimate {
    /// `Σ_P |η_P|`.
    pub fn total_abs(&self) -> f64 {
        self.patch.iter().map(|v| v.abs()).sum()
    }
    /// Per-cell indicators (a quarter of the patch value each), in cell order.
    pub fn cell_indicators(&self) -> Vec<f64> {
        self.patch.iter().flat_map(|&v| [0.25 * v; 4]).collect()
    }
}

/// Solves the dual problem of [`crate::adapt::goal`] with the factors of the last Newton
/// matrix in `solver` (assembled with the homogeneous version of `constraints`):
/// `z = z_0 + g`, `A'ᵀ z_0 = C^T(rhs - A'_{raw}ᵀ g)`, where `A'_{raw}ᵀ g` is assembled patch-wise
/// from the kernel's local Jacobians at `x` (no constraints) and `C^T` condenses hanging rows.
///
/// # Errors
/// Linear solver errors.
pub fn solve_dual<K: PatchKernel>(
    assembler: &Assembler,
    kernel: &K,
    constraints: &AffineConstraints,
    x: &[f64],
    solver: &dyn LinearSolver,
    data: &DualData,
) -> Result<Vec<f64>> {
    let dofs = assembler.dofs();
    let nf = dofs.n_fields();
    let hom = constraints.homogenized();
    let mut rhs = data.rhs.clone();
    if let Some(g) = &data.lifting {
        let parts = assembler.map_patches(kernel, Some(x), true, |p, loc| {
            let nodes = dofs.patch_nodes(p);
            let gl: Vec<f64> = (0..loc.n)
                .map(|k| g[nodes[k % N_NODES] * nf + k / N_NODES])
                .collect();
            if gl.iter().all(|&v| v == 0.0) {
                return None;
            }
            let mut t = vec![0.0; loc.n];
            for i in 0..loc.n {
                if gl[i] != 0.0 {
                    for j in 0..loc.n {
                        t[j] += gl[i] * loc.matrix[i * loc.n + j];
                    }
                }
            }
            Some(t)
        });
        for (p, t) in parts.into_iter().enumerate() {
            let Some(t) = t else { continue };
            let nodes = dofs.patch_nodes(p);
            for (k, v) in t.iter().enumerate() {
                rhs[nodes[k % N_NODES] * nf + k / N_NODES] -= v;
            }
        }
    }
    hom.condense_vector(&mut rhs);
    solver.solve_transpose_in_place(&mut rhs)?;
    hom.distribute(&mut rhs);
    if let Some(g) = &data.lifting {
        for (z, gi) in rhs.iter_mut().zip(g) {
            *z += gi;
        }
    }
    Ok(rhs)
}

/// The DWR estimate at a converged Newton state in one call: the Jacobian of `kernel` at `x`
/// (Dirichlet and hanging-node rows of `constraints`, the kernel's own linearization, e.g.
/// the domain affiliation frozen for [`FullyEulerian`]) factorized by a direct LU, the dual
/// `A'(U_h)ᵀ z = J'(U_h)` solved with the transposed factors ([`solve_dual`], data `data`),
/// and the localized estimate ([`estimate`]). Returns the estimate and the dual `z`.
///
/// # Errors
/// Assembly or linear solver errors.
pub fn jacobian_dual_estimate<E: WeightedResidual + PatchKernel>(
    mesh: &QuadMesh,
    assembler: &Assembler,
    kernel: &E,
    constraints: &AffineConstraints,
    x: &[f64],
    data: &DualData,
) -> Result<(DwrEstimate, Vec<f64>)> {
    let mut solver = crate::solver::direct::DirectSolver::new();
    jacobian_dual_estimate_with(mesh, assembler, kernel, constraints, x, data, &mut solver)
}

/// [`jacobian_dual_estimate`] with the LU `solver` (e.g. the multifrontal one, which needs a
/// fraction of the memory on the five-field systems).
///
/// # Errors
/// Assembly or linear solver errors.
pub fn jacobian_dual_estimate_with<E: WeightedResidual + PatchKernel>(
    mesh: &QuadMesh,
    assembler: &Assembler,
    kernel: &E,
    constraints: &AffineConstraints,
    x: &[f64],
    data: &DualData,
    solver: &mut dyn LinearSolver,
) -> Result<(DwrEstimate, Vec<f64>)> {
    use crate::solver::newton::{AssembledSystem, NonlinearSystem};
    let system = AssembledSystem::new(assembler, kernel, constraints);
    let mut a = assembler.new_matrix();
    let mut r = vec![0.0; x.len()];
    system.jacobian(x, &mut a, &mut r)?;
    solver.factorize(&a)?;
    let z = solve_dual(assembler, kernel, constraints, x, &*solver, data)?;
    Ok((estimate(mesh, assembler, kernel, x, &z), z))
}

/// The localized estimate
/// `η_P = -Σ_k (z̃_k R(U_h)(ψ^{Q2}_k) - z_k R_h(U_h)(φ^{Q1}_k))` with `z̃` =
/// [`q2_interpolant_values`] of `z` (module docs).
pub fn estimate<E: WeightedResidual>(
    mesh: &QuadMesh,
    assembler: &Assembler,
    kernel: &E,
    x: &[f64],
    z: &[f64],
) -> DwrEstimate {
    let dofs = assembler.dofs();
    let nf = dofs.n_fields();
    let zt = q2_interpolant_values(mesh, dofs, z);
    let tested = |test: FeQ, w: &[f64]| -> Vec<f64> {
        assembler.map_patches(&TestedKernel(kernel, test), Some(x), false, |p, loc| {
            let nodes = dofs.patch_nodes(p);
            (0..loc.n)
                .map(|k| w[nodes[k % N_NODES] * nf + k / N_NODES] * loc.vector[k])
                .sum::<f64>()
        })
    };
    let r2 = tested(FeQ::Q2, &zt);
    let r1 = tested(FeQ::Q1, z);
    let patch: Vec<f64> = r2.iter().zip(&r1).map(|(a, b)| -(a - b)).collect();
    let total = patch.iter().sum();
    DwrEstimate { patch, total }
}

/// Patch indicators by the partition-of-unity localization (Richter & Wick 2015) of the
/// residual part `η_R = -R(U_h)(I^{(2)}_{2h} z_h - z_h) + [R_h(U_h)(z_h) - R(U_h)(z_h)]`
/// (the same total as [`estimate`]): with the global Q1 hats `ψ_i` (`Σ_i ψ_i = 1`, hanging
/// nodes folded into their masters),
/// \[ η_i = -R(U_h)\big((I^{(2)}_{2h} z_h - z_h) ψ_i\big), \qquad
///     η_P = \sum_{i ∈ P} η_i / n_i + [R_h(U_h)(z_h) - R(U_h)(z_h)]_P , \]
/// `n_i` the number of patches containing the regular node `i`. The patch-wise split of
/// [`estimate`] contains the patch-boundary terms `∫_{∂P} σ(U_h) n · w`, of first order, that
/// cancel between neighbours (measured on adapted DFG meshes: `Σ_P |η_P|` 60 to 280 times
/// `|η|`). `ψ_i w` vanishes on the boundary of the support of `ψ_i`, so these terms do not
/// appear (module docs, "Localization for marking"). Returns `None` if the kernel does not
/// provide it.
pub fn pu_indicators<E: WeightedResidual>(
    mesh: &QuadMesh,
    assembler: &Assembler,
    kernel: &E,
    x: &[f64],
    z: &[f64],
) -> Option<Vec<f64>> {
    let pu = pu_localization(mesh, assembler, kernel, x, z)?;
    Some(pu.patch_indicators(assembler.dofs(), false))
}

/// The partition-of-unity localization of [`pu_indicators`] before it is distributed to the
/// patches.
#[derive(Clone, Debug, Default)]
pub struct PuLocalization {
    /// `η_i` of every regular node (zero at hanging nodes, whose share went to their masters).
    pub nodal: Vec<f64>,
    /// Number of patches containing each regular node.
    pub count: Vec<usize>,
    /// The consistency part `[R_h(U_h)(z_h) - R(U_h)(z_h)]_P` of every patch.
    pub consistency: Vec<f64>,
}

impl PuLocalization {
    /// Patch indicators `Σ_{i ∈ P} η_i / n_i + c_P` (`absolute = false`, signed, summing to
    /// the estimate) or `Σ_{i ∈ P} |η_i| / n_i + |c_P|` (`absolute = true`: no cancellation
    /// between the nodes of a patch, summing to `Σ_i |η_i| + Σ_P |c_P|`).
    pub fn patch_indicators(&self, dofs: &DofHandler, absolute: bool) -> Vec<f64> {
        let f = |v: f64| if absolute { v.abs() } else { v };
        (0..dofs.n_patches())
            .map(|p| {
                let mut e = f(self.consistency[p]);
                for &node in dofs.patch_nodes(p) {
                    if self.count[node] > 0 {
                        e += f(self.nodal[node]) / self.count[node] as f64;
                    }
                }
                e
            })
            .collect()
    }
}

/// Computes the [`PuLocalization`] (see [`pu_indicators`]); `None` if the kernel does not
/// provide it.
pub fn pu_localization<E: WeightedResidual>(
    mesh: &QuadMesh,
    assembler: &Assembler,
    kernel: &E,
    x: &[f64],
    z: &[f64],
) -> Option<PuLocalization> {
    let dofs = assembler.dofs();
    let zt = q2_interpolant_values(mesh, dofs, z);
    let supported = std::sync::atomic::AtomicBool::new(true);
    let k = PuKernel {
        dofs,
        kernel,
        zt: &zt,
        z,
        supported: &supported,
    };
    // Per patch: the nine local nodal parts and the consistency part.
    let parts = assembler.map_patches(&k, Some(x), false, |_, loc| {
        let mut a = [0.0; N_NODES + 1];
        a.copy_from_slice(&loc.vector[..N_NODES + 1]);
        a
    });
    if !supported.load(std::sync::atomic::Ordering::Relaxed) {
        return None;
    }
    let (nodal, count) = fold_nodal(dofs, &parts);
    Some(PuLocalization {
        nodal,
        count,
        consistency: parts.iter().map(|a| a[N_NODES]).collect(),
    })
}

/// Sums `-a_P[n]` of every patch `P` to its global nodes (`η_i`), hanging nodes folded into
/// their masters (the global hat of a master contains the master's share of the hanging node's
/// local hat); also returns the number of patches containing each regular node.
fn fold_nodal(dofs: &DofHandler, parts: &[[f64; N_NODES + 1]]) -> (Vec<f64>, Vec<usize>) {
    let nf = dofs.n_fields();
    let mut h = AffineConstraints::hanging_nodes(dofs);
    h.close();
    let n_nodes = dofs.n_nodes();
    let mut nodal = vec![0.0; n_nodes];
    let mut count = vec![0usize; n_nodes];
    for (p, a) in parts.iter().enumerate() {
        for (n, &node) in dofs.patch_nodes(p).iter().enumerate() {
            match h.line(node * nf) {
                Some(line) if !line.entries.is_empty() => {
                    for &(m, w) in &line.entries {
                        nodal[m / nf] -= w * a[n];
                    }
                }
                _ => {
                    nodal[node] -= a[n];
                    count[node] += 1;
                }
            }
        }
    }
    (nodal, count)
}

/// The partition-of-unity localization of the dual residual part of the symmetric DWR
/// estimator, `η*_i = -R'(U_h)((I^{(2)}_{2h} u_h - u_h) ψ_i, z_h)` with the global Q1 hats
/// `ψ_i` ([`WeightedResidual::linearized_pu`]; consistency part zero). For the residual drag
/// the dual data are zero, so this is `ρ*(z_h)(I^{(2)}_{2h} u_h - u_h)` localized. Returns
/// `None` if the kernel does not provide it.
pub fn dual_pu_localization<E: WeightedResidual>(
    mesh: &QuadMesh,
    assembler: &Assembler,
    kernel: &E,
    x: &[f64],
    z: &[f64],
) -> Option<PuLocalization> {
    let dofs = assembler.dofs();
    let xt = q2_interpolant_values(mesh, dofs, x);
    let supported = std::sync::atomic::AtomicBool::new(true);
    let k = DualPuKernel {
        dofs,
        kernel,
        xt: &xt,
        x,
        z,
        supported: &supported,
    };
    let parts = assembler.map_patches(&k, Some(x), false, |_, loc| {
        let mut a = [0.0; N_NODES + 1];
        a[..N_NODES].copy_from_slice(&loc.vector[..N_NODES]);
        a
    });
    if !supported.load(std::sync::atomic::Ordering::Relaxed) {
        return None;
    }
    let (nodal, count) = fold_nodal(dofs, &parts);
    Some(PuLocalization {
        nodal,
        count,
        consistency: vec![0.0; parts.len()],
    })
}

/// Runs [`WeightedResidual::linearized_pu`] through the assembler.
struct DualPuKernel<'a, E> {
    dofs: &'a DofHandler,
    kernel: &'a E,
    xt: &'a [f64],
    x: &'a [f64],
    z: &'a [f64],
    supported: &'a std::sync::atomic::AtomicBool,
}

impl<E: WeightedResidual> PatchKernel for DualPuKernel<'_, E> {
    type Scratch = (E::WeightScratch, [Vec<f64>; 3]);
    fn scratch(&self) -> Self::Scratch {
        (self.kernel.weight_scratch(), Default::default())
    }
    fn local_system(&self, ctx: &PatchContext, s: &mut Self::Scratch, out: &mut LocalSystem) {
        let n = out.n;
        let nf = n / N_NODES;
        let (ws, [d2, d1, zl]) = s;
        d2.clear();
        d1.clear();
        zl.clear();
        let gn = self.dofs.patch_nodes(ctx.patch);
        for k in 0..n {
            let i = gn[k % N_NODES] * nf + k / N_NODES;
            d2.push(self.xt[i]);
            d1.push(self.x[i]);
            zl.push(self.z[i]);
        }
        let mut loc = [0.0; N_NODES];
        if !self.kernel.linearized_pu(ctx, d2, d1, zl, ws, &mut loc) {
            self.supported
                .store(false, std::sync::atomic::Ordering::Relaxed);
        }
        out.vector[..N_NODES].copy_from_slice(&loc);
    }
}

/// Runs [`WeightedResidual::pu_localized`] through the assembler: `vector[0..9]` the nodal
/// parts, `vector[9]` the consistency part.
struct PuKernel<'a, E> {
    dofs: &'a DofHandler,
    kernel: &'a E,
    zt: &'a [f64],
    z: &'a [f64],
    supported: &'a std::sync::atomic::AtomicBool,
}

impl<E: WeightedResidual> PatchKernel for PuKernel<'_, E> {
    type Scratch = (E::WeightScratch, Vec<f64>, Vec<f64>);
    fn scratch(&self) -> Self::Scratch {
        (self.kernel.weight_scratch(), Vec::new(), Vec::new())
    }
    fn local_system(&self, ctx: &PatchContext, s: &mut Self::Scratch, out: &mut LocalSystem) {
        let n = out.n;
        let nf = n / N_NODES;
        let (ws, w2, w1) = s;
        w2.clear();
        w1.clear();
        let gn = self.dofs.patch_nodes(ctx.patch);
        for k in 0..n {
            let i = gn[k % N_NODES] * nf + k / N_NODES;
            w2.push(self.zt[i]);
            w1.push(self.z[i]);
        }
        let mut loc = [0.0; N_NODES];
        let mut cons = 0.0;
        if !self
            .kernel
            .pu_localized(ctx, w2, w1, ws, &mut loc, &mut cons)
        {
            self.supported
                .store(false, std::sync::atomic::Ordering::Relaxed);
        }
        out.vector[..N_NODES].copy_from_slice(&loc);
        out.vector[N_NODES] = cons;
    }
}

/// The Q1 function `G` of the Dirichlet data of `constraints`: `g_i` at every dof with a
/// Dirichlet line (a line without entries), zero at the other regular nodes, and the Q1
/// hanging-node values (mean of the masters) at hanging nodes, so that `G` is conforming.
///
/// The hanging values matter: a hanging node next to a Dirichlet boundary has a line with an
/// entry (its interior master) and `G` must take half the boundary value there, not zero;
/// measured on adapted DFG meshes, leaving it zero made the data estimate jump between cycles
/// by factors of 2 to 10.
pub fn dirichlet_values(dofs: &DofHandler, constraints: &AffineConstraints) -> Vec<f64> {
    let mut g = vec![0.0; constraints.n_dofs()];
    for line in constraints.lines() {
        if line.entries.is_empty() {
            g[line.dof] = line.inhomogeneity;
        }
    }
    let mut h = AffineConstraints::hanging_nodes(dofs);
    h.close();
    h.distribute(&mut g);
    g
}

/// The error of the interpolated Dirichlet data, localized per patch.
///
/// The discrete solution takes the nodal interpolant `g_h` of the Dirichlet data `g`, so
/// `e = U - U_h` is not in `V^0` and the error representation of [`crate::adapt::goal`] gets
/// the term `-R'(U_h)(e_D, z)` with `e_D` any extension of `g - g_h` (the dual equation kills
/// the rest of `e`):
/// \[ J(U) - J_h ≈ -R(U_h)(z - z_h) - R'(U_h)(e_D, z). \]
/// With `G` the Q1 function of the data ([`dirichlet_values`]) we take
/// `e_D = Σ_P δ_P`, the sum over the patches with a data face of the patch-supported
/// directions of [`data_direction`]: on a Dirichlet patch face `δ_P` is the quadratic
/// interpolant of `g` through the face's three nodes minus the piecewise linear one (exact for
/// the parabolic DFG inflow), blended linearly to zero across the patch. The dual is replaced
/// by `I^{(2)}_{2h} z_h` as for the weights:
/// \[ η^D_P = -R'(U_h)(δ_P, I^{(2)}_{2h} z_h)|_P . \]
/// Patches without a data face contribute zero. Returns `None` if the kernel does not provide
/// the linearized form.
///
/// # The extension matters for the localization (measured, not a detail)
/// Only the trace of `e_D` is data; the extension is arbitrary for the *total* only if the dual
/// is exact. The former choice `e_D = I^{(2)}_{2h} G - G` has the right trace but is `O(g)`
/// inside the inflow patches (the Q2 interpolant of nodal values `g, 0, 0` across the patch
/// undershoots to `-g/8` where the Q1 one is zero), with `O(g/h)` gradients. Its patch values
/// were dominated by these interior parts: on adapted DFG meshes they alternated in sign
/// along the inflow, ±2.4e-4 of the drag on level-7 patches and ±1.9e-4 on level-8 patches (not
/// reduced by refining them), summing to 5e-5 (`Σ|η^D_P| / |η^D|` about 130), and dominated the
/// marking near the inflow. `δ_P` is `O(h²)` with `O(h)` gradients and supported in its patch;
/// the totals on uniform meshes changed by 4 to 5 % (relative to the drag:
/// 1.91e-2, 5.15e-3, 1.31e-3, 3.30e-4 on the meshes with 1284 to 72096 unknowns, reduction
/// 3.7 to 4.0 per refinement), and every patch value is positive (`Σ|η^D_P| = η^D`).
pub fn dirichlet_data_estimate<E: WeightedResidual>(
    mesh: &QuadMesh,
    assembler: &Assembler,
    kernel: &E,
    constraints: &AffineConstraints,
    x: &[f64],
    z: &[f64],
) -> Option<Vec<f64>> {
    let dofs = assembler.dofs();
    let nf = dofs.n_fields();
    let g = dirichlet_values(dofs, constraints);
    let zt = q2_interpolant_values(mesh, dofs, z);
    let supported = std::sync::atomic::AtomicBool::new(true);
    let kernel = DataKernel {
        dofs,
        kernel,
        g: &g,
        supported: &supported,
    };
    let patch = assembler.map_patches(&kernel, Some(x), false, |p, loc| {
        let nodes = dofs.patch_nodes(p);
        -(0..loc.n)
            .map(|k| zt[nodes[k % N_NODES] * nf + k / N_NODES] * loc.vector[k])
            .sum::<f64>()
    });
    supported
        .load(std::sync::atomic::Ordering::Relaxed)
        .then_some(patch)
}

/// Runs [`WeightedResidual::linearized_tested_q2`] in the direction `δ_P` of
/// [`data_direction`] (zero on patches without a data face).
struct DataKernel<'a, E> {
    dofs: &'a DofHandler,
    kernel: &'a E,
    g: &'a [f64],
    supported: &'a std::sync::atomic::AtomicBool,
}

/// The local coefficients of the patch-supported data direction
/// `δ_P = Σ_f λ_f(s,t) (L^{(2)} - L^{(1)}) g_f(τ_f)` over the faces `f` of the patch on a
/// Dirichlet boundary: `g_f` the data at the face's three nodes, `L^{(2)}` their quadratic
/// and `L^{(1)}` their piecewise linear interpolant along the face, `λ_f` the patch-linear
/// blend that is 1 on `f` and 0 on the opposite face. In the representation
/// `δ = Σ_n d_n ψ_n - Σ_n d_n φ_n` (the same coefficients `d` in the Q2 and the Q1 basis) the
/// coefficients are the nodal values `d_n = Σ_f λ_f(n) g_f(τ_f(n))`: the Q2 interpolant of
/// these values is `λ_f L^{(2)} g_f`, the Q1 one `λ_f L^{(1)} g_f` (both exact, `λ_f` is
/// linear in the normal direction). `δ_P` is `O(h²)` with `O(h)` gradients, vanishes on the
/// patch's other faces (so the sum over the patches is conforming) and its trace on `f` is the
/// data error `g - g_h` of a quadratic `g`. Returns `false` if no face carries data.
pub fn data_direction(face_ids: [u8; 4], g: &[f64], nf: usize, out: &mut [f64]) -> bool {
    use crate::fe::element::FACE_NODES;
    out.iter_mut().for_each(|v| *v = 0.0);
    let mut any = false;
    for f in 0..4 {
        if face_ids[f] == crate::mesh::INTERIOR {
            continue;
        }
        for field in 0..nf {
            let gf = FACE_NODES[f].map(|n| g[field * N_NODES + n]);
            if gf.iter().all(|&v| v == 0.0) {
                continue;
            }
            any = true;
            for n in 0..N_NODES {
                let (i, j) = (n % 3, n / 3);
                // (λ_f at node n, index of n's projection on the face).
                let (lam, k) = match f {
                    0 => (1.0 - 0.5 * i as f64, j),
                    1 => (0.5 * i as f64, j),
                    2 => (1.0 - 0.5 * j as f64, i),
                    _ => (0.5 * j as f64, i),
                };
                out[field * N_NODES + n] += lam * gf[k];
            }
        }
    }
    any
}

impl<E: WeightedResidual> PatchKernel for DataKernel<'_, E> {
    type Scratch = (E::WeightScratch, Vec<f64>, Vec<f64>);
    fn scratch(&self) -> Self::Scratch {
        (self.kernel.weight_scratch(), Vec::new(), Vec::new())
    }
    fn local_system(&self, ctx: &PatchContext, s: &mut Self::Scratch, out: &mut LocalSystem) {
        let n = out.n;
        let nf = n / N_NODES;
        out.vector.iter_mut().for_each(|v| *v = 0.0);
        let (ws, gl, d) = s;
        gl.clear();
        let gn = self.dofs.patch_nodes(ctx.patch);
        for k in 0..n {
            gl.push(self.g[gn[k % N_NODES] * nf + k / N_NODES]);
        }
        d.resize(n, 0.0);
        if !data_direction(ctx.face_ids, gl, nf, d) {
            return;
        }
        if !self
            .kernel
            .linearized_tested_q2(ctx, d, d, ws, &mut out.vector)
        {
            self.supported
                .store(false, std::sync::atomic::Ordering::Relaxed);
        }
    }
}

/// A goal-independent baseline indicator: the hierarchical (energy-norm) indicator
/// `η_P = ‖∇(I^{(2)}_{2h} u_h - u_h)‖_{L²(P)}` summed in quadrature over `fields`
/// (a recovered-gradient type indicator of `‖∇(u - u_h)‖_P`).
pub fn gradient_indicator(
    mesh: &QuadMesh,
    dofs: &DofHandler,
    x: &[f64],
    fields: &[usize],
) -> Vec<f64> {
    use rayon::prelude::*;
    let nf = dofs.n_fields();
    let xt = q2_interpolant_values(mesh, dofs, x);
    (0..dofs.n_patches())
        .into_par_iter()
        .map_init(
            || {
                let fv = FeValues::new(dofs.fe(), Quadrature::gauss_subdivided(N_GAUSS_Q2, 1));
                let tv = TestValues::new(FeQ::Q2, &fv);
                (fv, tv)
            },
            |(fv, tv), p| {
                fv.reinit(&dofs.patch_points(p));
                tv.reinit(fv);
                let nodes = dofs.patch_nodes(p);
                let mut s = 0.0;
                for q in 0..fv.n_points() {
                    let (g1, g2) = (fv.grads(q), tv.grads(q));
                    for &f in fields {
                        let mut d = [0.0; 2];
                        for k in 0..N_NODES {
                            let (c, ct) = (x[nodes[k] * nf + f], xt[nodes[k] * nf + f]);
                            d[0] += ct * g2[k][0] - c * g1[k][0];
                            d[1] += ct * g2[k][1] - c * g1[k][1];
                        }
                        s += (d[0] * d[0] + d[1] * d[1]) * fv.jxw(q);
                    }
                }
                s.sqrt()
            },
        )
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The data direction of a patch with data `g(τ) = τ (1 - τ)` on face 0 (`s = 0`): the
    /// coefficients are `g` on the face, `g / 2` in the middle column and zero on the opposite
    /// face; the implied `δ = Σ d_n (ψ_n - φ_n)` is `g - L1 g` on the face (the data error of the
    /// piecewise linear trace), `λ (g - L1 g)` inside, and vanishes on the other faces.
    #[test]
    fn data_direction_is_the_face_error_blended_into_the_patch() {
        let g = |t: f64| t * (1.0 - t);
        let mut gl = vec![0.0; 2 * N_NODES];
        for (k, &n) in crate::fe::element::FACE_NODES[0].iter().enumerate() {
            gl[N_NODES + n] = g(0.5 * k as f64); // second field only
        }
        let ids = [0, crate::mesh::INTERIOR, 2, crate::mesh::INTERIOR];
        let mut d = vec![0.0; 2 * N_NODES];
        assert!(data_direction(ids, &gl, 2, &mut d));
        assert!(d[..N_NODES].iter().all(|&v| v == 0.0));
        for n in 0..N_NODES {
            let (i, j) = (n % 3, n / 3);
            let want = (1.0 - 0.5 * i as f64) * g(0.5 * j as f64);
            assert!((d[N_NODES + n] - want).abs() < 1e-15, "node {n}");
        }
        let delta = |p: [f64; 2]| {
            let (v2, _) = FeQ::Q2.shape(p);
            let (v1, _) = FeQ::Q1.shape(p);
            (0..N_NODES)
                .map(|n| d[N_NODES + n] * (v2[n] - v1[n]))
                .sum::<f64>()
        };
        for &t in &[0.1, 0.3, 0.6, 0.85] {
            let l1 = if t < 0.5 {
                2.0 * t * g(0.5)
            } else {
                (2.0 - 2.0 * t) * g(0.5)
            };
            for &s in &[0.0, 0.25, 0.7] {
                let want = (1.0 - s) * (g(t) - l1);
                assert!((delta([s, t]) - want).abs() < 1e-14, "({s}, {t})");
            }
            // Other faces.
            assert!(delta([1.0, t]).abs() < 1e-15);
            assert!(delta([t, 0.0]).abs() < 1e-15 && delta([t, 1.0]).abs() < 1e-15);
        }
        // No data on the boundary faces: nothing to estimate.
        assert!(!data_direction(ids, &vec![0.0; 2 * N_NODES], 2, &mut d));
    }
}
