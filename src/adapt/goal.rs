//! Goal functionals `J(U)` for goal-oriented (DWR) error estimation.
//!
//! A [`GoalFunctional`] gives its value `J(U_h)` and the data of the dual problem
//! ([`DualData`]). Conventions (used by [`crate::adapt::estimator`]):
//!
//! * `R(U)(Φ)` is the residual of the discrete problem written so that the exact solution
//!   satisfies `R(U)(φ) = 0` for all test functions `φ ∈ V^0` (zero on Dirichlet boundaries).
//! * The dual solution is `z = z_0 + g` with `z_0 ∈ V_h^0` and
//!   \[ R'(U_h)(φ, z) = \mathrm{rhs}(φ) \quad ∀ φ ∈ V_h^0 , \]
//!   i.e. `A'(U_h)ᵀ z_0 = rhs - A'(U_h)ᵀ g` on the free dofs, with the transposed LU of the last
//!   Newton step. `g` (the *lifting*) carries the dual's Dirichlet data.
//! * Then `J(U) - J_h ≈ η = -R(U_h)(z - z_h)` (weights `z - z_h ≈ I^{(2)}_{2h} z_h - z_h`).
//!
//! # Domain functionals
//! For `J(U) = ∫ ω u_k dx` or a point value `u_k(x_0)` the dual has `rhs = J'(U_h)` and `g = 0`:
//! `J(U) - J(U_h) = J(e) = R'(e, z) ≈ R(U)(z) - R(U_h)(z) = -R(U_h)(z)`.
//!
//! # Residual functionals (Babuška–Miller drag and lift)
//! `J_h = -s R(U_h)(Ψ_h)` with `Ψ_h = e_k` at the velocity nodes on the cylinder and `s` the
//! coefficient scale. Because `R(U)(φ) = 0` for `φ ∈ V^0`, `J(U) = -s R(U)(Ψ)` for *every*
//! extension `Ψ` of `e_k`, and likewise `R(U_h)(Ψ_h) = R(U_h)(Ψ_h + φ_h)` for `φ_h ∈ V_h^0`.
//! Take `z` with `z = s Ψ` on the cylinder, `z = 0` on the other Dirichlet boundaries and
//! `R'(U)(φ, z) = 0` for all `φ ∈ V^0` (zero volume data). Then
//! \[ J(U) - J_h = -R(U)(z) + R(U_h)(z_h) = -[R(U)(z) - R(U_h)(z)] - R(U_h)(z - z_h)
//!    ≈ -R'(U_h)(e, z) - R(U_h)(z - z_h) = -R(U_h)(z - z_h), \]
//! since `e = U - U_h ∈ V^0` — if the discrete Dirichlet data are exact and the discrete
//! domain is the exact one. Otherwise `-R'(U_h)(e_D, z)`, `e_D` an extension of the data error,
//! and the domain error are added ([`crate::adapt::estimator`] module docs). So the **dual Dirichlet data are `z = +sΨ`** (sign `+` with the
//! convention `η = -R(U_h)(w)`; equivalently `ζ = -z = -sΨ` with `η = +R(U_h)(w(ζ))`), the
//! lifting is `g = sΨ_h` and `rhs = 0`. Written as `A'ᵀ z_{std} = J'` with `z_{std} ∈ V^0`,
//! `J'(φ) = -sR'(φ, Ψ_h)`, one has `z = z_{std} + sΨ_h`: the lifting must be added before
//! the weights are taken, otherwise the difference between `J(U_h)` and `J_h` is lost.

use crate::fe::{DofHandler, FeValues, Quadrature, N_NODES};

/// What a goal functional sees of the discrete solution.
pub struct GoalContext<'a> {
    /// Dof handler.
    pub dofs: &'a DofHandler,
    /// The discrete solution (constraints distributed).
    pub x: &'a [f64],
    /// The residual vector `R(U_h)(φ_i)` for every dof `i`, assembled *without* constraints
    /// (needed by residual functionals).
    pub raw_residual: &'a [f64],
}

/// Data of the dual problem; see the [module docs](self) for the convention.
#[derive(Clone, Debug)]
pub struct DualData {
    /// Volume data `rhs(φ_i)` for every dof (before constraints are applied).
    pub rhs: Vec<f64>,
    /// The lifting `g` of the dual Dirichlet data (conforming: hanging values consistent), or
    /// `None` for homogeneous data.
    pub lifting: Option<Vec<f64>>,
}

/// A quantity of interest `J(U)`.
pub trait GoalFunctional: Sync {
    /// A short name for records and plots.
    fn name(&self) -> String;
    /// `J(U_h)`.
    fn value(&self, ctx: &GoalContext) -> f64;
    /// The derivative `J'(U_h)` as data of the dual problem.
    fn derivative(&self, ctx: &GoalContext) -> DualData;
}

/// A force coefficient as a residual: `J_h = -scale · R(U_h)(Ψ_h)`, with `Ψ_h` given (e.g.
/// [`crate::problems::dfg::cylinder_test_function`]).
#[derive(Clone, Debug)]
pub struct ResidualFunctional {
    /// Name (`"drag"`, `"lift"`).
    pub label: String,
    /// The test function `Ψ_h` (nodal vector, hanging values consistent).
    pub psi: Vec<f64>,
    /// The scale `s` (for force coefficients `2/(ρŪ²D)`).
    pub scale: f64,
}

impl GoalFunctional for ResidualFunctional {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn value(&self, ctx: &GoalContext) -> f64 {
        -self.scale
            * ctx
                .raw_residual
                .iter()
                .zip(&self.psi)
                .map(|(r, p)| r * p)
                .sum::<f64>()
    }
    fn derivative(&self, ctx: &GoalContext) -> DualData {
        DualData {
            rhs: vec![0.0; ctx.dofs.n_dofs()],
            lifting: Some(self.psi.iter().map(|p| self.scale * p).collect()),
        }
    }
}

/// A weighted domain integral `J(U) = ∫_Ω ω(x) u_k(x) dx` of field `field`, integrated with
/// `n_gauss × n_gauss` Gauss points per cell.
pub struct DomainIntegral<W: Fn([f64; 2]) -> f64 + Sync> {
    /// Name.
    pub label: String,
    /// The field `k`.
    pub field: usize,
    /// The weight `ω`.
    pub weight: W,
    /// Gauss points per cell and direction.
    pub n_gauss: usize,
}

impl<W: Fn([f64; 2]) -> f64 + Sync> DomainIntegral<W> {
    /// `J'(φ_i) = ∫ ω φ_i` for the dofs of `field` (zero for the other fields).
    fn weights_vector(&self, dofs: &DofHandler) -> Vec<f64> {
        let nf = dofs.n_fields();
        let mut out = vec![0.0; dofs.n_dofs()];
        let mut fv = FeValues::new(dofs.fe(), Quadrature::gauss_subdivided(self.n_gauss, 1));
        for p in 0..dofs.n_patches() {
            fv.reinit(&dofs.patch_points(p));
            let nodes = dofs.patch_nodes(p);
            for q in 0..fv.n_points() {
                let w = (self.weight)(fv.point(q));
                if w == 0.0 {
                    continue;
                }
                let v = fv.values(q);
                for &k in fv.support(q) {
                    out[nodes[k] * nf + self.field] += w * v[k] * fv.jxw(q);
                }
            }
        }
        out
    }
}

impl<W: Fn([f64; 2]) -> f64 + Sync> GoalFunctional for DomainIntegral<W> {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn value(&self, ctx: &GoalContext) -> f64 {
        self.weights_vector(ctx.dofs)
            .iter()
            .zip(ctx.x)
            .map(|(a, b)| a * b)
            .sum()
    }
    fn derivative(&self, ctx: &GoalContext) -> DualData {
        DualData {
            rhs: self.weights_vector(ctx.dofs),
            lifting: None,
        }
    }
}

/// The smooth mollifier `ω_ε(x) = 4/(π ε²) (1 - |x - x_0|²/ε²)³` for `|x - x_0| < ε` (zero
/// outside), `∫ω_ε = 1`, `C²`: `∫ ω_ε u` is a *smoothed point value* of `u` at `x_0`.
pub fn mollifier(x0: [f64; 2], eps: f64) -> impl Fn([f64; 2]) -> f64 + Sync + Clone {
    move |x: [f64; 2]| {
        let r2 = ((x[0] - x0[0]).powi(2) + (x[1] - x0[1]).powi(2)) / (eps * eps);
        if r2 < 1.0 {
            4.0 / (std::f64::consts::PI * eps * eps) * (1.0 - r2).powi(3)
        } else {
            0.0
        }
    }
}

/// `∫ ω_ε u` for a smooth function `u` by polar Gauss quadrature (reference values of the
/// smoothed point value).
pub fn mollified_value(u: impl Fn([f64; 2]) -> f64, x0: [f64; 2], eps: f64) -> f64 {
    use std::f64::consts::PI;
    let (r, wr) = crate::fe::quadrature::gauss_1d(6);
    let (n_sub, n_theta) = (4, 128);
    let omega = mollifier(x0, eps);
    let mut s = 0.0;
    for sub in 0..n_sub {
        for (ri, wi) in r.iter().zip(&wr) {
            // Gauss points on [0, 1] mapped to the radial sub-interval.
            let t = (sub as f64 + ri) / n_sub as f64;
            let (rr, w) = (t * eps, wi * eps / n_sub as f64);
            for k in 0..n_theta {
                let th = 2.0 * PI * k as f64 / n_theta as f64;
                let x = [x0[0] + rr * th.cos(), x0[1] + rr * th.sin()];
                s += omega(x) * u(x) * rr * w * 2.0 * PI / n_theta as f64;
            }
        }
    }
    s
}

/// The point value `J(U) = u_k(x_0)`. Its dual has a Dirac right-hand side, so `z` is not in
/// `H^1` (logarithmic singularity) and the weights `I^{(2)}_{2h} z_h - z_h` are unreliable next
/// to `x_0`; prefer the smoothed value ([`mollifier`]) for verification.
#[derive(Clone, Debug)]
pub struct PointValue {
    /// Name.
    pub label: String,
    /// The field.
    pub field: usize,
    /// The point.
    pub point: [f64; 2],
}

impl PointValue {
    fn located(&self, dofs: &DofHandler) -> Vec<(usize, f64)> {
        let Some(loc) = crate::assembly::norms::locate_point(dofs, self.point) else {
            return Vec::new();
        };
        let (v, _) = dofs.fe().shape(loc.reference);
        let nodes = dofs.patch_nodes(loc.patch);
        (0..N_NODES)
            .filter(|&k| v[k] != 0.0)
            .map(|k| (nodes[k] * dofs.n_fields() + self.field, v[k]))
            .collect()
    }
}

impl GoalFunctional for PointValue {
    fn name(&self) -> String {
        self.label.clone()
    }
    fn value(&self, ctx: &GoalContext) -> f64 {
        self.located(ctx.dofs)
            .iter()
            .map(|&(d, w)| w * ctx.x[d])
            .sum()
    }
    fn derivative(&self, ctx: &GoalContext) -> DualData {
        let mut rhs = vec![0.0; ctx.dofs.n_dofs()];
        for (d, w) in self.located(ctx.dofs) {
            rhs[d] += w;
        }
        DualData { rhs, lifting: None }
    }
}
