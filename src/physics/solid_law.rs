//! Eulerian St. Venant–Kirchhoff material law, pointwise on $2\times 2$ matrices.
//!
//! # What this module owns
//!
//! The constitutive law of the solid in the Fully Eulerian formulation: the Cauchy stress
//! $\sigma_s$ as a function of the Eulerian deformation gradient $\nabla\mathbf u$ at one point
//! (Lemma 6.1, Problem 6.2 of the seed), its directional derivative and its full fourth-order
//! tangent (Lemma 6.9), the determinant $J$ and its derivative, and — for verification only — the
//! Lagrangian first Piola–Kirchhoff stress. It does **not** own quadrature, shape functions,
//! domain affiliation (`ips`), or the density $\rho_s = J\hat\rho_s$ of (6.2)/(6.3), which the
//! element code forms from [`jacobian_det`].
//!
//! Everything here takes and returns plain numbers and `nalgebra::Matrix2<f64>`; nothing allocates.
//!
//! # Conventions
//!
//! * Gradients are stored row-by-component: `grad_u[(i, j)]` $= \partial u_i/\partial x_j$.
//! * $\mathbf u(x) = x - X(x)$ is the Eulerian deformation, $X$ the initial point, so the
//!   inverse map $T(x) = x - \mathbf u(x)$ has gradient
//!   $$\mathbf F = \nabla T = I - \nabla\mathbf u = \hat{\mathbf F}^{-1},\qquad
//!   J = \det\mathbf F = \hat J^{-1} \qquad\text{(6.1)}.$$
//! * Directional derivatives in direction $\mathbf w$ are written with $W := \nabla\mathbf w$.
//!
//! # The stress (Lemma 6.1, Problem 6.2)
//!
//! $$\mathbf E = \tfrac12\left(\mathbf F^{-T}\mathbf F^{-1} - I\right),\qquad
//!   \Sigma = 2\mu\,\mathbf E + \lambda\operatorname{tr}(\mathbf E)\,I,\qquad
//!   \sigma_s = J\,\mathbf F^{-1}\,\Sigma\,\mathbf F^{-T}.$$
//!
//! With $\hat{\mathbf F} = \mathbf F^{-1}$ this is exactly the Piola push-forward
//! $\hat J^{-1}\hat{\mathbf F}\hat\Sigma\hat{\mathbf F}^T$ of the Lagrangian SVK law
//! $\hat\Sigma = 2\mu\hat{\mathbf E} + \lambda\operatorname{tr}(\hat{\mathbf E})I$,
//! $\hat{\mathbf E} = \frac12(\hat{\mathbf F}^T\hat{\mathbf F}-I)$; see
//! [`SvkEulerian::piola_lagrangian`] and the test `eulerian_equals_push_forward_of_lagrangian`.
//!
//! # The derivative (Lemma 6.9)
//!
//! Write $A := \mathbf F^{-1}$ and $B := A\,W = \mathbf F^{-1}\nabla\mathbf w$. Then
//!
//! * (i)   $d\mathbf F(\mathbf w) = -W$,
//! * (iii) $dA(\mathbf w) = -A\,d\mathbf F\,A = A\,W\,A = B\,A$
//!   (the seed prints $\mathbf F^{-1}\nabla\mathbf w\,\nabla\mathbf F^{-1}$; the second $\nabla$
//!   is a typo, the correct expression is $\mathbf F^{-1}\nabla\mathbf w\,\mathbf F^{-1}$),
//! * (iv)  $dA^T(\mathbf w) = A^T W^T A^T$,
//! * (v)   $dJ(\mathbf w) = J\operatorname{tr}(A\,d\mathbf F) = -J\operatorname{tr}(B)$,
//!   i.e. $\partial J/\partial(\nabla\mathbf u) = -J\mathbf F^{-T} = -\operatorname{cof}\mathbf F$,
//! * (vi)  $d\mathbf E(\mathbf w) = \frac12\left(A^TW^TA^TA + A^TAWA\right)
//!   = A^T\operatorname{sym}(B)\,A =: D$,
//!
//! and by the product rule, using $J A\Sigma A^T = \sigma_s$ to collect terms,
//!
//! $$d\sigma_s(\mathbf w) = -\operatorname{tr}(B)\,\sigma_s + B\,\sigma_s + \sigma_s B^T +
//!   J\,A\left(2\mu D + \lambda\operatorname{tr}(D)\,I\right)A^T .$$
//!
//! The fourth-order tangent $\mathbb C_{kl} := \partial\sigma_s/\partial(\nabla\mathbf u)_{kl}$ is
//! this formula with $W = e_k e_l^T$, so that $d\sigma_s(\mathbf w) = \sum_{k,l}\mathbb C_{kl}W_{kl}$.
//! Both are checked against central finite differences of [`SvkEulerian::stress`] in the tests.
//!
//! # Admissibility
//!
//! The law is physical only for $J > 0$ (orientation-preserving inverse map). The functions here
//! do not refuse other inputs, because a Newton iterate may pass through them transiently:
//! for $J \ne 0$ everything is evaluated by the same formulas (and is smooth in $\nabla\mathbf u$);
//! for $J = 0$ ($\mathbf F$ singular) the stress and its derivatives are `NaN` matrices, so a
//! residual built from them is visibly non-finite. Callers that need a guard use
//! [`is_admissible`] or [`SvkEulerian::try_stress`].

use nalgebra::Matrix2;

/// Eulerian deformation gradient $\mathbf F = I - \nabla\mathbf u$ (Problem 6.2).
#[inline]
pub fn deformation_gradient(grad_u: &Matrix2<f64>) -> Matrix2<f64> {
    Matrix2::identity() - grad_u
}

/// $J = \det\mathbf F = \det(I - \nabla\mathbf u)$, the inverse of the Lagrangian $\hat J$ (6.1).
///
/// It scales the solid density, $\rho_s = J\hat\rho_s$ (6.3).
#[inline]
pub fn jacobian_det(grad_u: &Matrix2<f64>) -> f64 {
    det2(&deformation_gradient(grad_u))
}

/// $\partial J/\partial(\nabla\mathbf u)$, entry $(k,l)$ = $\partial J/\partial(\nabla\mathbf u)_{kl}$.
///
/// From Lemma 6.9 (v), $dJ(\mathbf w) = -J\operatorname{tr}(\mathbf F^{-1}\nabla\mathbf w)
/// = -J\mathbf F^{-T}:\nabla\mathbf w$, so the result is $-J\mathbf F^{-T} = -\operatorname{cof}\mathbf F$.
/// The cofactor form is used, so this is finite and correct even for singular $\mathbf F$.
#[inline]
pub fn jacobian_det_derivative(grad_u: &Matrix2<f64>) -> Matrix2<f64> {
    -cofactor2(&deformation_gradient(grad_u))
}

/// `true` iff $J = \det(I - \nabla\mathbf u)$ is finite and strictly positive, i.e. the inverse
/// map $x \mapsto x - \mathbf u(x)$ is locally invertible and orientation preserving, which is
/// where the Eulerian stress is physically meaningful.
#[inline]
pub fn is_admissible(grad_u: &Matrix2<f64>) -> bool {
    let j = jacobian_det(grad_u);
    j.is_finite() && j > 0.0
}

/// Eulerian Green–Lagrange strain $\mathbf E = \frac12(\mathbf F^{-T}\mathbf F^{-1} - I)$ (Lemma 6.1).
///
/// `NaN` entries if $\mathbf F$ is singular.
#[inline]
pub fn green_strain_eulerian(grad_u: &Matrix2<f64>) -> Matrix2<f64> {
    let a = inverse2(&deformation_gradient(grad_u));
    0.5 * (a.transpose() * a - Matrix2::identity())
}

/// The St. Venant–Kirchhoff material in Eulerian coordinates (Lemma 6.1) with Lamé
/// parameters $\mu$ (`mu`, shear modulus $\mu_s$) and $\lambda$ (`lambda`, $\lambda_s$).
///
/// Invariant expected by the physics (not enforced): `mu > 0`, `lambda > -mu` (2D).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SvkEulerian {
    /// Shear modulus $\mu_s$.
    pub mu: f64,
    /// First Lamé parameter $\lambda_s$.
    pub lambda: f64,
}

/// Quantities shared by the stress and all its derivatives at one $\nabla\mathbf u$.
struct SvkState {
    /// $A = \mathbf F^{-1}$.
    a: Matrix2<f64>,
    /// $J = \det\mathbf F$.
    j: f64,
    /// $\sigma_s$.
    sigma: Matrix2<f64>,
}

impl SvkEulerian {
    /// Material with the given Lamé parameters.
    pub fn new(mu: f64, lambda: f64) -> Self {
        Self { mu, lambda }
    }

    /// Material from the shear modulus $\mu$ and Poisson ratio $\nu$ (the form in which the
    /// Turek–Hron benchmarks give the solid): $\lambda = 2\mu\nu/(1-2\nu)$.
    ///
    /// # Panics
    /// In debug builds if $\nu \ge 1/2$ (incompressible limit, $\lambda = \infty$).
    pub fn from_shear_poisson(mu: f64, nu: f64) -> Self {
        debug_assert!(nu < 0.5, "Poisson ratio must be < 1/2, got {nu}");
        Self {
            mu,
            lambda: 2.0 * mu * nu / (1.0 - 2.0 * nu),
        }
    }

    /// Eulerian second Piola–Kirchhoff tensor $\Sigma = 2\mu\mathbf E + \lambda\operatorname{tr}(\mathbf E)I$.
    #[inline]
    fn sigma_of_strain(&self, e: &Matrix2<f64>) -> Matrix2<f64> {
        2.0 * self.mu * e + Matrix2::identity() * (self.lambda * e.trace())
    }

    #[inline]
    fn state(&self, grad_u: &Matrix2<f64>) -> SvkState {
        let f = deformation_gradient(grad_u);
        let j = det2(&f);
        let a = inverse2(&f);
        let e = 0.5 * (a.transpose() * a - Matrix2::identity());
        let sigma = j * a * self.sigma_of_strain(&e) * a.transpose();
        SvkState { a, j, sigma }
    }

    /// Derivative of $\sigma_s$ in direction $W = \nabla\mathbf w$ from a precomputed state
    /// (formula in the module docs).
    #[inline]
    fn derivative_from_state(&self, s: &SvkState, grad_w: &Matrix2<f64>) -> Matrix2<f64> {
        let b = s.a * grad_w;
        let sym_b = 0.5 * (b + b.transpose());
        let d = s.a.transpose() * sym_b * s.a;
        -b.trace() * s.sigma
            + b * s.sigma
            + s.sigma * b.transpose()
            + s.j * s.a * self.sigma_of_strain(&d) * s.a.transpose()
    }

    /// Cauchy stress $\sigma_s = J\mathbf F^{-1}(2\mu\mathbf E + \lambda\operatorname{tr}(\mathbf E)I)\mathbf F^{-T}$
    /// (Lemma 6.1) at a point with Eulerian deformation gradient `grad_u`.
    ///
    /// Symmetric up to rounding. Evaluated for any non-singular $\mathbf F$, also for $J<0$
    /// (see [`is_admissible`]); `NaN` entries if $\mathbf F$ is singular.
    #[inline]
    pub fn stress(&self, grad_u: &Matrix2<f64>) -> Matrix2<f64> {
        self.state(grad_u).sigma
    }

    /// Strain energy per unit *reference* volume, $W = \mu\operatorname{tr}(\mathbf E^2) +
    /// \frac\lambda2(\operatorname{tr}\mathbf E)^2$ with the Green–Lagrange strain of Lemma 6.1
    /// (Definition 2.18: $\hat\Sigma_s = \partial W/\partial\hat{\mathbf E}$); `NaN` if $\mathbf F$ is
    /// singular. The energy of a region `S` of the current configuration is `∫_S W J dx`.
    pub fn energy(&self, grad_u: &Matrix2<f64>) -> f64 {
        let e = green_strain_eulerian(grad_u);
        self.mu * (e * e).trace() + 0.5 * self.lambda * e.trace().powi(2)
    }

    /// [`Self::stress`] if [`is_admissible`]`(grad_u)` ($J>0$), otherwise `None`.
    #[inline]
    pub fn try_stress(&self, grad_u: &Matrix2<f64>) -> Option<Matrix2<f64>> {
        is_admissible(grad_u).then(|| self.stress(grad_u))
    }

    /// Directional derivative $\frac{d\sigma_s}{d\mathbf u}(\mathbf w)$ at `grad_u` in the direction
    /// with gradient `grad_w` $=\nabla\mathbf w$ (Lemma 6.9 (i)–(vi)):
    ///
    /// $$d\sigma_s(\mathbf w) = -\operatorname{tr}(B)\sigma_s + B\sigma_s + \sigma_s B^T +
    ///   J A(2\mu D + \lambda\operatorname{tr}(D)I)A^T,$$
    /// $A = \mathbf F^{-1}$, $B = A\nabla\mathbf w$, $D = A^T\operatorname{sym}(B)A = d\mathbf E(\mathbf w)$.
    ///
    /// Linear in `grad_w`; symmetric up to rounding. `NaN` entries if $\mathbf F$ is singular.
    #[inline]
    pub fn stress_derivative(&self, grad_u: &Matrix2<f64>, grad_w: &Matrix2<f64>) -> Matrix2<f64> {
        let s = self.state(grad_u);
        self.derivative_from_state(&s, grad_w)
    }

    /// Fourth-order tangent: entry `[k][l]` is $\partial\sigma_s/\partial(\nabla\mathbf u)_{kl}$,
    /// so that `stress_derivative(grad_u, W)` $=\sum_{k,l}$ `tangent[k][l] * W[(k,l)]`.
    ///
    /// For an element Jacobian with vector shape function $\mathbf w = \varphi\,e_k$ one has
    /// $(\nabla\mathbf w)_{kl} = \partial_l\varphi$, so the needed derivative is
    /// $\sum_l$ `tangent[k][l]` $\partial_l\varphi$: the tangent is computed once per quadrature
    /// point and contracted with all shape-function gradients.
    #[inline]
    pub fn stress_tangent(&self, grad_u: &Matrix2<f64>) -> [[Matrix2<f64>; 2]; 2] {
        self.stress_and_tangent(grad_u).1
    }

    /// [`Self::stress`] and [`Self::stress_tangent`] together, sharing $\mathbf F^{-1}$, $J$ and
    /// $\sigma_s$ (what a Newton assembly needs at each quadrature point).
    #[inline]
    pub fn stress_and_tangent(
        &self,
        grad_u: &Matrix2<f64>,
    ) -> (Matrix2<f64>, [[Matrix2<f64>; 2]; 2]) {
        let s = self.state(grad_u);
        let unit = |k: usize, l: usize| {
            let mut w = Matrix2::zeros();
            w[(k, l)] = 1.0;
            w
        };
        let tangent = [
            [
                self.derivative_from_state(&s, &unit(0, 0)),
                self.derivative_from_state(&s, &unit(0, 1)),
            ],
            [
                self.derivative_from_state(&s, &unit(1, 0)),
                self.derivative_from_state(&s, &unit(1, 1)),
            ],
        ];
        (s.sigma, tangent)
    }

    /// Lagrangian SVK first Piola–Kirchhoff stress $\hat P = \hat{\mathbf F}\hat\Sigma$,
    /// $\hat{\mathbf F} = I + \hat\nabla\hat{\mathbf u}$,
    /// $\hat\Sigma = 2\mu\hat{\mathbf E} + \lambda\operatorname{tr}(\hat{\mathbf E})I$,
    /// $\hat{\mathbf E} = \frac12(\hat{\mathbf F}^T\hat{\mathbf F} - I)$ (proof of Lemma 6.1).
    ///
    /// For comparison only: the Cauchy stress is its push-forward
    /// $\sigma = \hat J^{-1}\hat P\hat{\mathbf F}^T$, and with $\nabla\mathbf u = I - \hat{\mathbf F}^{-1}$
    /// it equals [`Self::stress`]. `grad_uhat[(i,j)]` $=\partial\hat u_i/\partial\hat x_j$.
    #[inline]
    pub fn piola_lagrangian(&self, grad_uhat: &Matrix2<f64>) -> Matrix2<f64> {
        let f_hat = Matrix2::identity() + grad_uhat;
        let e_hat = 0.5 * (f_hat.transpose() * f_hat - Matrix2::identity());
        f_hat * self.sigma_of_strain(&e_hat)
    }
}

/// A compressible neo-Hookean material in Eulerian coordinates, with the notation of the
/// module docs ($\mathbf F = I - \nabla\mathbf u$, $A = \mathbf F^{-1} = \hat{\mathbf F}$,
/// $J = \det\mathbf F = \hat J^{-1}$):
/// $$\sigma_s = \hat J^{-1}\left(\mu(\hat{\mathbf F}\hat{\mathbf F}^T - I)
///   + \lambda\ln\hat J\, I\right) = J\left(\mu(AA^T - I) - \lambda\ln J\, I\right).$$
/// Its linearization at $\nabla\mathbf u = 0$ is that of [`SvkEulerian`] (the same Lamé
/// parameters), but the stress grows without bound under compression ($\hat J \to 0$), where
/// St. Venant–Kirchhoff has a limit point (uniaxial stretch $1/\sqrt3$). Not the seed's law: a
/// diagnostic for the falling ball (`FsiParams::solid_model`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NeoHookeEulerian {
    /// Shear modulus $\mu_s$.
    pub mu: f64,
    /// First Lamé parameter $\lambda_s$.
    pub lambda: f64,
}

impl NeoHookeEulerian {
    /// `(A, J, σ_s)` at `grad_u`.
    fn state(&self, grad_u: &Matrix2<f64>) -> (Matrix2<f64>, f64, Matrix2<f64>) {
        let f = deformation_gradient(grad_u);
        let j = det2(&f);
        let a = inverse2(&f);
        let sigma = j
            * (self.mu * (a * a.transpose() - Matrix2::identity())
                - Matrix2::identity() * (self.lambda * j.ln()));
        (a, j, sigma)
    }

    /// Cauchy stress at `grad_u`; `NaN` entries if $\mathbf F$ is singular or $J \le 0$.
    pub fn stress(&self, grad_u: &Matrix2<f64>) -> Matrix2<f64> {
        self.state(grad_u).2
    }

    /// Strain energy per unit reference volume, $W = \frac\mu2(\operatorname{tr}(\hat{\mathbf F}^T
    /// \hat{\mathbf F}) - 2) - \mu\ln\hat J + \frac\lambda2(\ln\hat J)^2$ with $\hat{\mathbf F} = A$,
    /// $\hat J = 1/J$ (the energy whose Cauchy stress is [`Self::stress`]); `NaN` for $J \le 0$.
    pub fn energy(&self, grad_u: &Matrix2<f64>) -> f64 {
        let (a, j, _) = self.state(grad_u);
        let ln_jhat = -j.ln();
        0.5 * self.mu * ((a.transpose() * a).trace() - 2.0) - self.mu * ln_jhat
            + 0.5 * self.lambda * ln_jhat * ln_jhat
    }

    /// The stress and its derivatives `tangent[k][l]` $= \partial\sigma_s/\partial(\nabla\mathbf u)_{kl}$:
    /// with $W$ the direction, $dJ = -J\operatorname{tr}(AW)$, $dA = AWA$, so
    /// $d\sigma_s = -\operatorname{tr}(AW)\sigma_s + J\left(\mu(AWAA^T + AA^TW^TA^T)
    /// + \lambda\operatorname{tr}(AW) I\right)$.
    pub fn stress_and_tangent(
        &self,
        grad_u: &Matrix2<f64>,
    ) -> (Matrix2<f64>, [[Matrix2<f64>; 2]; 2]) {
        let (a, j, sigma) = self.state(grad_u);
        let d = |k: usize, l: usize| {
            let mut w = Matrix2::zeros();
            w[(k, l)] = 1.0;
            let b = a * w;
            let da = b * a;
            -b.trace() * sigma
                + j * (self.mu * (da * a.transpose() + a * da.transpose())
                    + Matrix2::identity() * (self.lambda * b.trace()))
        };
        (sigma, [[d(0, 0), d(0, 1)], [d(1, 0), d(1, 1)]])
    }
}

/// Which constitutive law the solid follows ([`SolidLaw`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SolidModel {
    /// St. Venant–Kirchhoff (Lemma 6.1, the seed's law; [`SvkEulerian`]).
    #[default]
    StVenantKirchhoff,
    /// Compressible neo-Hookean ([`NeoHookeEulerian`]), a diagnostic.
    NeoHooke,
}

/// The solid's law with its parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum SolidLaw {
    /// St. Venant–Kirchhoff.
    Svk(SvkEulerian),
    /// Neo-Hookean.
    NeoHooke(NeoHookeEulerian),
}

impl SolidLaw {
    /// The law of `model` with Lamé parameters `mu`, `lambda`.
    pub fn new(model: SolidModel, mu: f64, lambda: f64) -> Self {
        match model {
            SolidModel::StVenantKirchhoff => Self::Svk(SvkEulerian::new(mu, lambda)),
            SolidModel::NeoHooke => Self::NeoHooke(NeoHookeEulerian { mu, lambda }),
        }
    }

    /// Cauchy stress at `grad_u`.
    pub fn stress(&self, grad_u: &Matrix2<f64>) -> Matrix2<f64> {
        match self {
            Self::Svk(l) => l.stress(grad_u),
            Self::NeoHooke(l) => l.stress(grad_u),
        }
    }

    /// Strain energy per unit reference volume at `grad_u` ([`SvkEulerian::energy`],
    /// [`NeoHookeEulerian::energy`]).
    pub fn energy(&self, grad_u: &Matrix2<f64>) -> f64 {
        match self {
            Self::Svk(l) => l.energy(grad_u),
            Self::NeoHooke(l) => l.energy(grad_u),
        }
    }

    /// Cauchy stress and its derivatives with respect to the entries of `grad_u`.
    pub fn stress_and_tangent(
        &self,
        grad_u: &Matrix2<f64>,
    ) -> (Matrix2<f64>, [[Matrix2<f64>; 2]; 2]) {
        match self {
            Self::Svk(l) => l.stress_and_tangent(grad_u),
            Self::NeoHooke(l) => l.stress_and_tangent(grad_u),
        }
    }

    /// The stress and tangent of the *clamped* law: each principal stretch `σ` of
    /// `F = I − ∇u` (its singular values, `F = U Σ Vᵀ`) is saturated in `ℓ = ln σ`,
    /// `sat(ℓ) = ℓ` for `|ℓ| ≤ ℓ₁` and `sign(ℓ)(L − (L − ℓ₁) e^{−(|ℓ| − ℓ₁)/(L − ℓ₁)})` beyond
    /// (C¹, tending to `±L`), `L = ½ ln(1/det_min)`, `ℓ₁ = L/2`, and the law is evaluated at
    /// `∇u' = I − U e^{sat(ln Σ)} Vᵀ`. With `det_min = 0.2` the law is unchanged for stretches in
    /// `[0.67, 1.50]`, and every evaluated stretch lies in `(0.447, 2.236)`, so `J` of the
    /// evaluated state lies in the guard `(det_min, 1/det_min)`: a point stretched or
    /// compressed without limit in one direction (a sliver of a locally modified patch, an
    /// extension gradient at a cut point) sees a bounded stress instead of one growing without
    /// limit, and a Newton iterate that leaves the guard sees a smooth law instead of a switch
    /// of the point to fluid ([`crate::physics::fully_eulerian::FsiParams::fold_clamp`]). For
    /// `J ≤ 0` or `det_min ≤ 0` this is [`Self::stress_and_tangent`].
    ///
    /// Written `F' = F h(C)`, `C = FᵀF = V Λ Vᵀ`, `h(λ) = e^{sat(ℓ) − ℓ}`, `ℓ = ½ ln λ`, an
    /// isotropic function of `C`; its derivative by the Daleckii–Krein formula
    /// `dh = V (Δ ∘ (Vᵀ dC V)) Vᵀ`, `Δ_ii = h'(λ_i)`, `Δ_12 = (h(λ_1) − h(λ_2))/(λ_1 − λ_2)`,
    /// and the tangent by the chain rule, `δ∇u' = −(δF h(C) + F dh(δC))`, `δF = −δ∇u`.
    pub fn clamped_stress_and_tangent(
        &self,
        grad_u: &Matrix2<f64>,
        det_min: f64,
    ) -> (Matrix2<f64>, [[Matrix2<f64>; 2]; 2]) {
        let Some(sc) = StretchClamp::new(grad_u, det_min) else {
            return self.stress_and_tangent(grad_u);
        };
        let (sigma, c) = self.stress_and_tangent(&sc.grad());
        let mut t = c;
        for (k, row) in t.iter_mut().enumerate() {
            for (l, entry) in row.iter_mut().enumerate() {
                let mut e = Matrix2::zeros();
                e[(k, l)] = 1.0;
                let dg = sc.d_grad(&e);
                let mut acc = Matrix2::zeros();
                for (m, cm) in c.iter().enumerate() {
                    for (n, cmn) in cm.iter().enumerate() {
                        acc += cmn * dg[(m, n)];
                    }
                }
                *entry = acc;
            }
        }
        (sigma, t)
    }

    /// The stress of the clamped law ([`Self::clamped_stress_and_tangent`]).
    pub fn clamped_stress(&self, grad_u: &Matrix2<f64>, det_min: f64) -> Matrix2<f64> {
        match StretchClamp::new(grad_u, det_min) {
            Some(sc) => self.stress(&sc.grad()),
            None => self.stress(grad_u),
        }
    }
}

/// The principal-stretch saturation of [`SolidLaw::clamped_stress_and_tangent`]: `F' = F h(C)`.
struct StretchClamp {
    /// `F = I − ∇u`.
    f: Matrix2<f64>,
    /// `h(C)`.
    hc: Matrix2<f64>,
    /// Eigenvectors of `C` (columns).
    v: Matrix2<f64>,
    /// The Daleckii–Krein divided differences of `h` at the eigenvalues of `C`.
    delta: Matrix2<f64>,
}

impl StretchClamp {
    /// `None` if `J ≤ 0`, `det_min ≤ 0` or every principal stretch `σ` has
    /// `|ln σ| ≤ ½ |ln a|` (the law unchanged).
    fn new(grad_u: &Matrix2<f64>, det_min: f64) -> Option<Self> {
        if det_min <= 0.0 {
            return None;
        }
        let f = Matrix2::identity() - grad_u;
        if !(det2(&f) > 0.0) {
            return None;
        }
        let a = det_min.sqrt();
        let eig = nalgebra::SymmetricEigen::new(f.transpose() * f);
        let lam = [eig.eigenvalues[0], eig.eigenvalues[1]];
        let big_l = -a.ln();
        let l1 = 0.5 * big_l;
        if lam.iter().all(|&l| (0.5 * l.ln()).abs() <= l1) {
            return None;
        }
        let w = big_l - l1;
        // h(λ) = exp(sat(ℓ) − ℓ), ℓ = ½ ln λ, and h'(λ) = h (sat'(ℓ) − 1)/(2λ).
        let h_and_slope = |l: f64| {
            let el = 0.5 * l.ln();
            if el.abs() <= l1 {
                return (1.0, 0.0);
            }
            let e = (-(el.abs() - l1) / w).exp();
            let sat = el.signum() * (big_l - w * e);
            let hv = (sat - el).exp();
            (hv, hv * (e - 1.0) / (2.0 * l))
        };
        let (h0, d0) = h_and_slope(lam[0]);
        let (h1, d1) = h_and_slope(lam[1]);
        let off = if (lam[0] - lam[1]).abs() > 1e-12 * lam[0].abs().max(lam[1].abs()) {
            (h0 - h1) / (lam[0] - lam[1])
        } else {
            0.5 * (d0 + d1)
        };
        let v = eig.eigenvectors;
        let hc = v * Matrix2::new(h0, 0.0, 0.0, h1) * v.transpose();
        let delta = Matrix2::new(d0, off, off, d1);
        Some(Self { f, hc, v, delta })
    }

    /// The clamped gradient `∇u' = I − F h(C)`.
    fn grad(&self) -> Matrix2<f64> {
        Matrix2::identity() - self.f * self.hc
    }

    /// `δ∇u'` for a change `dg` of `∇u`: `δF = −dg`, `δC = δFᵀF + FᵀδF`,
    /// `δ∇u' = −(δF h(C) + F dh(δC))`.
    fn d_grad(&self, dg: &Matrix2<f64>) -> Matrix2<f64> {
        let df = -dg;
        let dc = df.transpose() * self.f + self.f.transpose() * df;
        let m = self.v.transpose() * dc * self.v;
        let dh = self.v * m.component_mul(&self.delta) * self.v.transpose();
        -(df * self.hc + self.f * dh)
    }
}

/// Determinant of a 2x2 matrix, written out (no LU).
#[inline]
fn det2(m: &Matrix2<f64>) -> f64 {
    m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)]
}

/// Cofactor matrix, $\operatorname{cof} M = \det(M) M^{-T}$.
#[inline]
fn cofactor2(m: &Matrix2<f64>) -> Matrix2<f64> {
    Matrix2::new(m[(1, 1)], -m[(1, 0)], -m[(0, 1)], m[(0, 0)])
}

/// Inverse of a 2x2 matrix by the adjugate; a `NaN` matrix if singular (see module docs).
#[inline]
fn inverse2(m: &Matrix2<f64>) -> Matrix2<f64> {
    let det = det2(m);
    if det == 0.0 {
        return Matrix2::repeat(f64::NAN);
    }
    cofactor2(m).transpose() / det
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Turek–Hron CSM/FSI-like parameters ($\mu_s = 0.5\cdot10^6$, $\nu_s = 0.4$).
    fn material() -> SvkEulerian {
        SvkEulerian::from_shear_poisson(0.5e6, 0.4)
    }

    /// Deterministic pseudo-random numbers in $[-1, 1)$ (no `rand` dependency).
    struct Lcg(u64);
    impl Lcg {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64 / (1u64 << 53) as f64) * 2.0 - 1.0
        }
        /// A matrix with Frobenius norm exactly `size`.
        fn matrix(&mut self, size: f64) -> Matrix2<f64> {
            let m = Matrix2::new(self.next(), self.next(), self.next(), self.next());
            m * (size / m.norm())
        }
    }

    /// Gradients with $|\nabla\mathbf u|_F \in \{0.05, \dots, 0.5\}$ (so $J>0$ always).
    fn sample_gradients() -> Vec<Matrix2<f64>> {
        let mut rng = Lcg(12345);
        let mut out = vec![
            Matrix2::new(0.5, 0.0, 0.0, 0.0),
            Matrix2::new(0.0, 0.5, 0.0, 0.0),
            Matrix2::new(0.3, -0.2, 0.1, -0.3),
        ];
        for i in 1..=10 {
            out.push(rng.matrix(0.05 * i as f64));
        }
        out
    }

    fn rel_err(a: &Matrix2<f64>, b: &Matrix2<f64>) -> f64 {
        (a - b).norm() / b.norm()
    }

    fn linear_elastic(m: &SvkEulerian, g: &Matrix2<f64>) -> Matrix2<f64> {
        let eps = 0.5 * (g + g.transpose());
        2.0 * m.mu * eps + Matrix2::identity() * (m.lambda * eps.trace())
    }

    fn rotation(theta: f64) -> Matrix2<f64> {
        let (s, c) = theta.sin_cos();
        Matrix2::new(c, -s, s, c)
    }

    #[test]
    fn lame_from_poisson() {
        let m = material();
        assert!((m.lambda - 2.0e6).abs() < 1e-6);
        assert_eq!(
            SvkEulerian::new(1.0, 2.0),
            SvkEulerian {
                mu: 1.0,
                lambda: 2.0
            }
        );
    }

    #[test]
    fn stress_vanishes_without_deformation() {
        let s = material().stress(&Matrix2::zeros());
        assert_eq!(s, Matrix2::zeros());
        assert_eq!(jacobian_det(&Matrix2::zeros()), 1.0);
    }

    #[test]
    fn small_deformation_is_linear_elasticity_to_second_order() {
        let m = material();
        let mut rng = Lcg(7);
        for _ in 0..5 {
            let g0 = rng.matrix(1.0);
            let err = |s: f64| (m.stress(&(s * g0)) - linear_elastic(&m, &(s * g0))).norm();
            let mut s = 1e-2;
            for _ in 0..4 {
                let ratio = err(s) / err(0.5 * s);
                assert!((3.8..4.2).contains(&ratio), "ratio {ratio} at size {s}");
                // The error is second order relative to the linear stress itself.
                assert!(err(s) < 10.0 * s * linear_elastic(&m, &(s * g0)).norm());
                s *= 0.5;
            }
        }
    }

    #[test]
    fn stress_derivative_matches_central_differences() {
        let m = material();
        let mut rng = Lcg(99);
        let h = 1e-6;
        let mut worst: f64 = 0.0;
        for g in sample_gradients() {
            for _ in 0..3 {
                let w = rng.matrix(1.0);
                let fd = (m.stress(&(g + h * w)) - m.stress(&(g - h * w))) / (2.0 * h);
                let an = m.stress_derivative(&g, &w);
                worst = worst.max(rel_err(&fd, &an));
            }
        }
        assert!(worst < 1e-7, "worst relative error {worst:e}");
    }

    #[test]
    fn stress_tangent_matches_central_differences_and_derivative() {
        let m = material();
        let h = 1e-6;
        let mut rng = Lcg(3);
        for g in sample_gradients() {
            let (sigma, c) = m.stress_and_tangent(&g);
            assert_eq!(sigma, m.stress(&g));
            assert_eq!(c, m.stress_tangent(&g));
            let (mut err2, mut norm2) = (0.0, 0.0);
            for k in 0..2 {
                for l in 0..2 {
                    let mut e = Matrix2::zeros();
                    e[(k, l)] = h;
                    let fd = (m.stress(&(g + e)) - m.stress(&(g - e))) / (2.0 * h);
                    err2 += (fd - c[k][l]).norm_squared();
                    norm2 += c[k][l].norm_squared();
                }
            }
            let rel = (err2 / norm2).sqrt();
            assert!(rel < 1e-7, "tangent relative error {rel:e} at {g}");
            // Contraction of the tangent reproduces the directional derivative.
            let w = rng.matrix(1.0);
            let mut contracted = Matrix2::zeros();
            for k in 0..2 {
                for l in 0..2 {
                    contracted += c[k][l] * w[(k, l)];
                }
            }
            assert!(rel_err(&contracted, &m.stress_derivative(&g, &w)) < 1e-13);
        }
    }

    /// The principal-stretch saturation: the tangent against central differences where one,
    /// both or no stretch is saturated, the evaluated stretches within the bounds, the stress
    /// bounded on a sliver-like gradient (`∂u_y/∂y ≈ 1`, J ≈ 0.015, measured on the ball's
    /// h = 2^-5 mesh), the law unchanged inside the onset and C¹ across it.
    #[test]
    fn the_energies_generate_the_stresses() {
        // Hyperelasticity: the first Piola–Kirchhoff stress P = ∂W/∂F̂ equals Ĵ σ F̂^{-T}.
        // Checked by central differences of W along random directions H of F̂ = (I − ∇u)^{-1}
        // (∇u' = I − (F̂ + εH)^{-1}), relative error of the O(ε²) difference quotient.
        let mut rng = Lcg(777);
        for law in [
            SolidLaw::new(SolidModel::StVenantKirchhoff, 1e4, 4e4),
            SolidLaw::new(SolidModel::NeoHooke, 1e4, 4e4),
        ] {
            assert_eq!(law.energy(&Matrix2::zeros()), 0.0);
            for g in sample_gradients() {
                let fhat = inverse2(&deformation_gradient(&g));
                let jhat = det2(&fhat);
                let p = jhat * law.stress(&g) * inverse2(&fhat).transpose();
                for _ in 0..3 {
                    let h = rng.matrix(1.0);
                    let w = |e: f64| {
                        let gu = Matrix2::identity() - inverse2(&(fhat + h * e));
                        law.energy(&gu)
                    };
                    let eps = 1e-5;
                    let fd = (w(eps) - w(-eps)) / (2.0 * eps);
                    let exact = p.component_mul(&h).sum();
                    let scale = p.norm().max(law.energy(&g).abs()).max(1.0);
                    assert!(
                        (fd - exact).abs() < 1e-7 * scale,
                        "{law:?} at {g}: dW {fd} against P:H {exact}"
                    );
                }
            }
        }
        // A uniform dilation F̂ = s I: SVK W = (μ + λ) (s² − 1)²/2 in 2D.
        let s2: f64 = 1.1 * 1.1;
        let g = Matrix2::identity() * (1.0 - 1.0 / 1.1);
        let svk = SolidLaw::new(SolidModel::StVenantKirchhoff, 1e4, 4e4);
        let expect = 0.5 * (1e4 + 4e4) * (s2 - 1.0).powi(2);
        assert!(
            (svk.energy(&g) - expect).abs() < 1e-9 * expect,
            "{}",
            svk.energy(&g)
        );
    }

    #[test]
    fn clamped_law_is_continuous_and_its_tangent_matches_central_differences() {
        let det_min: f64 = 0.2;
        let a = det_min.sqrt();
        let onset = (0.5 * (1.0 / a).ln()).exp(); // 1.495
        let h = 1e-7;
        let tangent_error = |law: &SolidLaw, g: &Matrix2<f64>| {
            let (sigma, c) = law.clamped_stress_and_tangent(g, det_min);
            assert_eq!(sigma, law.clamped_stress(g, det_min));
            let (mut err2, mut norm2) = (0.0, 0.0);
            for k in 0..2 {
                for l in 0..2 {
                    let mut e = Matrix2::zeros();
                    e[(k, l)] = h;
                    let fd = (law.clamped_stress(&(g + e), det_min)
                        - law.clamped_stress(&(g - e), det_min))
                        / (2.0 * h);
                    err2 += (fd - c[k][l]).norm_squared();
                    norm2 += c[k][l].norm_squared();
                }
            }
            (err2 / norm2).sqrt()
        };
        for law in [
            SolidLaw::new(SolidModel::StVenantKirchhoff, 1e4, 4e4),
            SolidLaw::new(SolidModel::NeoHooke, 1e4, 4e4),
        ] {
            let mut rng = Lcg(17);
            // (∇u, how many stretches are beyond the onset)
            for (base, saturated) in [
                (Matrix2::new(0.11775, 0.0812, -0.2713, 1.0078), 1), // sliver, J ≈ 0.015
                (Matrix2::new(-0.158, -0.155, 3.89, 0.826), 2),      // sheared cut point
                (Matrix2::new(-3.0, 0.3, 0.2, -0.5), 1),             // compressed in x
                (Matrix2::new(-1.5, 0.3, 0.2, -2.0), 2),             // compressed both ways
                (Matrix2::new(0.1, 0.05, -0.02, -0.2), 0),           // inside
            ] {
                let g = base + rng.matrix(0.01);
                let sv = (Matrix2::identity() - g).singular_values();
                let beyond = sv.iter().filter(|&&x| x < 1.0 / onset || x > onset).count();
                assert_eq!(beyond, saturated, "{g}");
                let rel = tangent_error(&law, &g);
                assert!(rel < 1e-5, "clamped tangent relative error {rel:e} at {g}");
                let fc = StretchClamp::new(&g, det_min).map_or(g, |s| s.grad());
                for x in (Matrix2::identity() - fc).singular_values().iter() {
                    assert!(*x > a && *x < 1.0 / a, "{g}: {x}");
                }
                if saturated == 0 {
                    assert_eq!(law.clamped_stress(&g, det_min), law.stress(&g));
                }
            }
            // The sliver's stress: below 100 μ saturated; unclamped 16 (SVK) / 2.5e4
            // (neo-Hooke) times more with the hard bound.
            let sliver = Matrix2::new(0.11775, 0.0812, -0.2713, 1.0078);
            let (s_free, s_clamped) = (
                law.stress(&sliver).norm(),
                law.clamped_stress(&sliver, det_min).norm(),
            );
            assert!(
                s_clamped < 1e6 && s_free > 5.0 * s_clamped,
                "{s_free:e} {s_clamped:e}"
            );
            // C¹ at the onset: stress and tangent agree just inside and just beyond it.
            let at = |x: f64| Matrix2::identity() - Matrix2::new(x, 0.0, 0.0, 1.1);
            let (s_in, c_in) = law.clamped_stress_and_tangent(&at(onset * (1.0 - 1e-9)), det_min);
            let (s_out, c_out) = law.clamped_stress_and_tangent(&at(onset * (1.0 + 1e-9)), det_min);
            assert!((s_in - s_out).norm() < 1e-6 * s_in.norm());
            for k in 0..2 {
                for l in 0..2 {
                    let d = (c_in[k][l] - c_out[k][l]).norm();
                    assert!(d < 1e-6 * c_in[k][l].norm().max(1.0), "tangent jump {d:e}");
                }
            }
        }
    }

    #[test]
    fn stress_and_derivative_are_symmetric() {
        let m = material();
        let mut rng = Lcg(5);
        for g in sample_gradients() {
            let s = m.stress(&g);
            assert!((s - s.transpose()).norm() <= 1e-13 * s.norm(), "{s}");
            let ds = m.stress_derivative(&g, &rng.matrix(1.0));
            assert!((ds - ds.transpose()).norm() <= 1e-13 * ds.norm(), "{ds}");
        }
    }

    #[test]
    fn jacobian_derivative_matches_central_differences_and_lemma() {
        let h = 1e-6;
        let mut rng = Lcg(11);
        for g in sample_gradients() {
            let dj = jacobian_det_derivative(&g);
            for k in 0..2 {
                for l in 0..2 {
                    let mut e = Matrix2::zeros();
                    e[(k, l)] = h;
                    let fd = (jacobian_det(&(g + e)) - jacobian_det(&(g - e))) / (2.0 * h);
                    assert!((fd - dj[(k, l)]).abs() < 1e-9, "{fd} vs {}", dj[(k, l)]);
                }
            }
            // Lemma 6.9 (v): dJ(w) = -J tr(F^{-1} ∇w).
            let w = rng.matrix(1.0);
            let f = deformation_gradient(&g);
            let lemma = -jacobian_det(&g) * (f.try_inverse().unwrap() * w).trace();
            assert!((dj.component_mul(&w).sum() - lemma).abs() < 1e-13);
        }
    }

    #[test]
    fn rigid_rotation_is_stress_free() {
        // x̂ = x - u(x) = Rᵀx  ⇒  F = Rᵀ, ∇u = I - Rᵀ.
        for m in [SvkEulerian::new(1.0, 1.5), material()] {
            for theta in [0.1, 0.5, 1.0, std::f64::consts::FRAC_PI_2, 2.5, -3.0] {
                let g = Matrix2::identity() - rotation(theta).transpose();
                let s = m.stress(&g);
                assert!(s.norm() <= 1e-12 * (m.mu + m.lambda), "θ={theta}: {s}");
                assert!((jacobian_det(&g) - 1.0).abs() < 1e-14);
                assert!(green_strain_eulerian(&g).norm() < 1e-15);
            }
        }
    }

    #[test]
    fn stress_is_objective() {
        // Superposed rotation Q: F̂' = Q F̂ ⇒ F' = F Qᵀ ⇒ σ' = Q σ Qᵀ.
        let m = material();
        for g in sample_gradients() {
            let q = rotation(0.7);
            let g_rot = Matrix2::identity() - deformation_gradient(&g) * q.transpose();
            let expected = q * m.stress(&g) * q.transpose();
            assert!(rel_err(&m.stress(&g_rot), &expected) < 1e-12);
        }
    }

    #[test]
    fn eulerian_equals_push_forward_of_lagrangian() {
        // Homogeneous deformation x = F̂ x̂: ∇u = I - F̂^{-1}, σ = Ĵ^{-1} P̂ F̂ᵀ.
        let m = material();
        for g_hat in sample_gradients() {
            let f_hat = Matrix2::identity() + g_hat;
            let j_hat = f_hat.determinant();
            let g = Matrix2::identity() - f_hat.try_inverse().unwrap();
            let push = m.piola_lagrangian(&g_hat) * f_hat.transpose() / j_hat;
            assert!(rel_err(&m.stress(&g), &push) < 1e-12);
            assert!((jacobian_det(&g) * j_hat - 1.0).abs() < 1e-14);
        }
    }

    #[test]
    fn admissibility() {
        assert!(is_admissible(&Matrix2::zeros()));
        // F = -I is a rotation by π in 2D: admissible.
        assert!(is_admissible(&(2.0 * Matrix2::identity())));
        // F = diag(-1, 1): reflection, J = -1; stress is still evaluated.
        let reflect = Matrix2::new(2.0, 0.0, 0.0, 0.0);
        assert!(!is_admissible(&reflect));
        assert!(material().try_stress(&reflect).is_none());
        assert!(material().stress(&reflect).iter().all(|x| x.is_finite()));
        // F = 0: singular, NaN stress, finite J derivative.
        let singular = Matrix2::identity();
        assert!(!is_admissible(&singular));
        assert!(material().stress(&singular).iter().all(|x| x.is_nan()));
        assert_eq!(jacobian_det_derivative(&singular), Matrix2::zeros());
        let ok = Matrix2::new(0.1, 0.0, 0.0, 0.1);
        assert_eq!(material().try_stress(&ok), Some(material().stress(&ok)));
    }

    /// Neo-Hooke: the tangent matches central differences of the stress, and for a small
    /// deformation gradient the stress is St. Venant–Kirchhoff's to second order.
    #[test]
    fn neo_hooke_tangent_and_small_strain_limit() {
        let nh = NeoHookeEulerian {
            mu: 1e4,
            lambda: 4e4,
        };
        let g = Matrix2::new(0.12, -0.07, 0.05, -0.2);
        let (sigma, tangent) = nh.stress_and_tangent(&g);
        assert!((sigma - nh.stress(&g)).norm() < 1e-12 * sigma.norm());
        let eps = 1e-6;
        for k in 0..2 {
            for l in 0..2 {
                let mut e = Matrix2::zeros();
                e[(k, l)] = eps;
                let fd = (nh.stress(&(g + e)) - nh.stress(&(g - e))) / (2.0 * eps);
                assert!(
                    (fd - tangent[k][l]).norm() < 1e-6 * tangent[k][l].norm().max(1.0),
                    "({k}, {l}): {fd} vs {}",
                    tangent[k][l]
                );
            }
        }
        let svk = SvkEulerian::new(1e4, 4e4);
        for t in [1e-2, 1e-3] {
            let small = g * t;
            let diff = (nh.stress(&small) - svk.stress(&small)).norm() / svk.stress(&small).norm();
            assert!(diff < 10.0 * t, "t = {t}: relative difference {diff}");
        }
        // Compression: uniaxial stretch 0.5 (past SVK's limit point 1/√3), F̂_yy = 0.5 means
        // ∇u_yy = 1 − 1/0.5 = −1. Neo-Hooke's σ_yy keeps growing in magnitude, SVK's does not.
        let uni = |s: f64| Matrix2::new(0.0, 0.0, 0.0, 1.0 - 1.0 / s);
        let (n1, n2) = (nh.stress(&uni(0.6))[(1, 1)], nh.stress(&uni(0.5))[(1, 1)]);
        let (s1, s2) = (svk.stress(&uni(0.6))[(1, 1)], svk.stress(&uni(0.5))[(1, 1)]);
        assert!(n2 < n1 && n1 < 0.0, "neo-Hooke {n1} {n2}");
        assert!(s2 > s1, "SVK past its limit point: {s1} {s2}");
    }
}
