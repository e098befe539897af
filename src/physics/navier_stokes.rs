//! Stationary incompressible Navier–Stokes equations with local projection stabilization (LPS).
//!
//! Unknowns `U = (v_x, v_y, p)` (fields 0, 1, 2), equal-order Q1 or Q2. For all test functions
//! `Φ = (φ, ξ)` the residual is
//! \[ R(U)(Φ) = (ρ\, v·∇v, φ) + (σ_f, ∇φ) - (ρν\,∇v^T n, φ)_{Γ_{out}} + (\operatorname{div} v, ξ)
//!   + \sum_P α_P (∇(p - i_{2h}p), ∇(ξ - i_{2h}ξ))_P, \]
//! with the symmetric Cauchy stress `σ_f = ρν(∇v + ∇vᵀ) - pI` (as in the fluid part of the
//! seed's Problem 6.7). The outflow term turns the natural condition of the symmetric form into
//! the classical do-nothing condition `ρν ∂_n v - p n = 0` on `Γ_out` (seed §6.6.3).
//!
//! The LPS term (DESIGN §2.2) uses the patch-wise bilinear interpolation `i_{2h}` onto the
//! patch's four corners and `α_P = α_0 h_P² / (ρ(ν + |\bar v|_P h_P))`, `\bar v` the mean nodal
//! velocity of the patch. A second, switchable LPS term stabilizes the convection
//! (`δ_0 > 0`, see [`FluidParams::delta0`]; off by default, Re = 20 needs none).
//!
//! The element Jacobian is the exact derivative of the element residual, including the
//! dependence of `α_P` on the velocity; a unit test compares it with finite differences.

use crate::assembly::{LocalSystem, PatchContext, PatchKernel};
use crate::fe::values::FaceValues;
use crate::fe::{FeQ, FeValues, Quadrature, N_NODES};
use crate::physics::poisson::TestValues;

/// Field indices.
pub const VX: usize = 0;
/// Field index of `v_y`.
pub const VY: usize = 1;
/// Field index of the pressure.
pub const P: usize = 2;

/// Material and stabilization parameters of the fluid.
#[derive(Clone, Debug, PartialEq)]
pub struct FluidParams {
    /// Density `ρ_f` (kg/m³).
    pub rho: f64,
    /// Kinematic viscosity `ν_f` (m²/s).
    pub nu: f64,
    /// LPS pressure stabilization constant `α_0` (dimensionless).
    pub alpha0: f64,
    /// LPS convection stabilization constant `δ_0` (dimensionless); 0 switches it off.
    pub delta0: f64,
    /// Boundary ids with the do-nothing outflow condition.
    pub outflow_ids: Vec<u8>,
}

/// The Navier–Stokes patch kernel.
#[derive(Clone, Debug)]
pub struct NavierStokes {
    /// The element.
    pub fe: FeQ,
    /// Parameters.
    pub params: FluidParams,
}

/// Per-thread scratch of [`NavierStokes`].
pub struct NsScratch {
    fv: FeValues,
    face: FaceValues,
    stiffness: [[f64; N_NODES]; N_NODES],
}

/// `Π[n][m]`: value at patch node `n` of the patch-bilinear function of corner `m` (zero for
/// non-corner `m`); `i_{2h} p = Π p`.
pub fn corner_interpolation() -> [[f64; N_NODES]; N_NODES] {
    let mut pi = [[0.0; N_NODES]; N_NODES];
    for n in 0..N_NODES {
        let (s, t) = ((n % 3) as f64 / 2.0, (n / 3) as f64 / 2.0);
        for (m, (a, b)) in [
            (0, (1.0 - s, 1.0 - t)),
            (2, (s, 1.0 - t)),
            (6, (1.0 - s, t)),
            (8, (s, t)),
        ] {
            pi[n][m] = a * b;
        }
    }
    pi
}

/// The LPS matrix `Mᵀ K M` with `M = I - Π` and `K` the patch stiffness matrix.
pub fn fluctuation_stiffness(k: &[[f64; N_NODES]; N_NODES]) -> [[f64; N_NODES]; N_NODES] {
    let pi = corner_interpolation();
    let mut m = [[0.0; N_NODES]; N_NODES];
    for i in 0..N_NODES {
        for j in 0..N_NODES {
            m[i][j] = if i == j { 1.0 } else { 0.0 } - pi[i][j];
        }
    }
    let mut km = [[0.0; N_NODES]; N_NODES];
    for i in 0..N_NODES {
        for j in 0..N_NODES {
            km[i][j] = (0..N_NODES).map(|l| k[i][l] * m[l][j]).sum();
        }
    }
    let mut s = [[0.0; N_NODES]; N_NODES];
    for i in 0..N_NODES {
        for j in 0..N_NODES {
            s[i][j] = (0..N_NODES).map(|l| m[l][i] * km[l][j]).sum();
        }
    }
    s
}

/// Patch diameter from its node positions (longer diagonal).
pub fn patch_diameter(nodes: &[[f64; 2]; N_NODES]) -> f64 {
    let d = |a: [f64; 2], b: [f64; 2]| (a[0] - b[0]).hypot(a[1] - b[1]);
    d(nodes[0], nodes[8]).max(d(nodes[2], nodes[6]))
}

/// The LPS coefficient `α_P` and its derivative with respect to every nodal velocity
/// (`dα[c][n]` for component `c`, node `n`).
pub fn lps_coefficient(
    alpha0: f64,
    rho: f64,
    nu: f64,
    h: f64,
    vx: &[f64],
    vy: &[f64],
) -> (f64, [[f64; N_NODES]; 2]) {
    let mean = [vx.iter().sum::<f64>() / 9.0, vy.iter().sum::<f64>() / 9.0];
    // A tiny regularization keeps |v̄| differentiable at rest.
    let eps = 1e-14;
    let norm = (mean[0] * mean[0] + mean[1] * mean[1] + eps * eps).sqrt();
    let denom = nu + norm * h;
    let alpha = alpha0 * h * h / (rho * denom);
    let mut d = [[0.0; N_NODES]; 2];
    for c in 0..2 {
        let dmean = -alpha * h / denom * mean[c] / norm;
        d[c] = [dmean / 9.0; N_NODES];
    }
    (alpha, d)
}

/// Local projection stabilization of the convection (switched on by `δ_0 > 0`):
/// \[ s_c(v)(φ) = \sum_P ρ δ_P (b·∇(v - i_{2h}v), b·∇(φ - i_{2h}φ))_P, \quad
///   δ_P = δ_0 h_P^2/(ν + |b| h_P), \]
/// with `b` the mean nodal velocity of the patch. Adds residual and exact Jacobian (including
/// the dependence of `δ_P` and `b` on the velocity).
fn convection_lps(
    fv: &FeValues,
    cv: [&[f64]; 2],
    delta0: f64,
    rho: f64,
    nu: f64,
    h: f64,
    out: &mut LocalSystem,
) {
    let n = out.n;
    let b = [
        cv[0].iter().sum::<f64>() / 9.0,
        cv[1].iter().sum::<f64>() / 9.0,
    ];
    let (delta, ddelta) = lps_coefficient(delta0, 1.0, nu, h, cv[0], cv[1]);
    let mut c = [[0.0; N_NODES]; N_NODES];
    let mut dc = [[[0.0; N_NODES]; N_NODES]; 2];
    for q in 0..fv.n_points() {
        let (g, w) = (fv.grads(q), fv.jxw(q));
        let sup = fv.support(q);
        for &i in sup {
            let bi = b[0] * g[i][0] + b[1] * g[i][1];
            for &j in sup {
                let bj = b[0] * g[j][0] + b[1] * g[j][1];
                c[i][j] += w * bi * bj;
                for k in 0..2 {
                    dc[k][i][j] += w * (g[i][k] * bj + bi * g[j][k]);
                }
            }
        }
    }
    let sc = fluctuation_stiffness(&c);
    let sdc = [fluctuation_stiffness(&dc[0]), fluctuation_stiffness(&dc[1])];
    for a in 0..2 {
        for i in 0..N_NODES {
            let sv: f64 = (0..N_NODES).map(|j| sc[i][j] * cv[a][j]).sum();
            out.vector[a * 9 + i] += rho * delta * sv;
            if !out.want_matrix {
                continue;
            }
            let row = (a * 9 + i) * n;
            let sdv = [
                (0..N_NODES).map(|j| sdc[0][i][j] * cv[a][j]).sum::<f64>(),
                (0..N_NODES).map(|j| sdc[1][i][j] * cv[a][j]).sum::<f64>(),
            ];
            for j in 0..N_NODES {
                out.matrix[row + a * 9 + j] += rho * delta * sc[i][j];
                for k in 0..2 {
                    out.matrix[row + k * 9 + j] += rho * (ddelta[k][j] * sv + delta * sdv[k] / 9.0);
                }
            }
        }
    }
}

impl PatchKernel for NavierStokes {
    type Scratch = NsScratch;

    fn scratch(&self) -> NsScratch {
        NsScratch {
            fv: FeValues::standard(self.fe),
            face: FaceValues::new(self.fe, self.fe.degree() + 1),
            stiffness: [[0.0; N_NODES]; N_NODES],
        }
    }

    fn local_system(&self, ctx: &PatchContext, s: &mut NsScratch, out: &mut LocalSystem) {
        let c = ctx
            .solution
            .expect("Navier–Stokes needs the current iterate");
        let (rho, nu) = (self.params.rho, self.params.nu);
        let mu = rho * nu;
        let n = out.n;
        let jac = out.want_matrix;
        s.fv.reinit(ctx.nodes);
        s.stiffness = [[0.0; N_NODES]; N_NODES];
        let fv = &s.fv;
        let cv = [&c[0..9], &c[9..18]];
        let cp = &c[18..27];
        for q in 0..fv.n_points() {
            let (phi, g, w) = (fv.values(q), fv.grads(q), fv.jxw(q));
            let sup = fv.support(q);
            let mut v = [0.0; 2];
            let mut gv = [[0.0; 2]; 2]; // gv[a][b] = ∂_b v_a
            let mut p = 0.0;
            for &k in sup {
                for a in 0..2 {
                    v[a] += cv[a][k] * phi[k];
                    gv[a][0] += cv[a][k] * g[k][0];
                    gv[a][1] += cv[a][k] * g[k][1];
                }
                p += cp[k] * phi[k];
            }
            let div = gv[0][0] + gv[1][1];
            let conv = [
                v[0] * gv[0][0] + v[1] * gv[0][1],
                v[0] * gv[1][0] + v[1] * gv[1][1],
            ];
            for &i in sup {
                for a in 0..2 {
                    let visc: f64 = (0..2).map(|b| (gv[a][b] + gv[b][a]) * g[i][b]).sum();
                    out.vector[a * 9 + i] += w * (rho * conv[a] * phi[i] + mu * visc - p * g[i][a]);
                }
                out.vector[18 + i] += w * div * phi[i];
                for &j in sup {
                    s.stiffness[i][j] += w * (g[i][0] * g[j][0] + g[i][1] * g[j][1]);
                }
            }
            if !jac {
                continue;
            }
            for &i in sup {
                for &j in sup {
                    let v_grad_j = v[0] * g[j][0] + v[1] * g[j][1];
                    let gij = g[i][0] * g[j][0] + g[i][1] * g[j][1];
                    for a in 0..2 {
                        let row = (a * 9 + i) * n;
                        for cc in 0..2 {
                            let mut val =
                                rho * phi[j] * gv[a][cc] * phi[i] + mu * g[j][a] * g[i][cc];
                            if a == cc {
                                val += rho * v_grad_j * phi[i] + mu * gij;
                            }
                            out.matrix[row + cc * 9 + j] += w * val;
                        }
                        out.matrix[row + 18 + j] -= w * phi[j] * g[i][a];
                        out.matrix[(18 + i) * n + a * 9 + j] += w * g[j][a] * phi[i];
                    }
                }
            }
        }
        // Local projection stabilization of the pressure.
        let h = patch_diameter(ctx.nodes);
        let (alpha, dalpha) = lps_coefficient(self.params.alpha0, rho, nu, h, cv[0], cv[1]);
        let sm = fluctuation_stiffness(&s.stiffness);
        for i in 0..N_NODES {
            let sp: f64 = (0..N_NODES).map(|j| sm[i][j] * cp[j]).sum();
            out.vector[18 + i] += alpha * sp;
            if jac {
                let row = (18 + i) * n;
                for j in 0..N_NODES {
                    out.matrix[row + 18 + j] += alpha * sm[i][j];
                    for cc in 0..2 {
                        out.matrix[row + cc * 9 + j] += dalpha[cc][j] * sp;
                    }
                }
            }
        }
        if self.params.delta0 > 0.0 {
            convection_lps(&s.fv, cv, self.params.delta0, rho, nu, h, out);
        }
        // Do-nothing correction on outflow faces: -(ρν ∇vᵀ n, φ).
        for f in 0..4 {
            if !self.params.outflow_ids.contains(&ctx.face_ids[f]) {
                continue;
            }
            s.face.reinit(ctx.nodes, f);
            let fc = &s.face;
            for q in 0..fc.n_points() {
                let (phi, g, w, nrm) = (fc.values(q), fc.grads(q), fc.jxw(q), fc.normal(q));
                let mut gv = [[0.0; 2]; 2];
                for k in 0..N_NODES {
                    for a in 0..2 {
                        gv[a][0] += cv[a][k] * g[k][0];
                        gv[a][1] += cv[a][k] * g[k][1];
                    }
                }
                for i in 0..N_NODES {
                    if phi[i] == 0.0 {
                        continue;
                    }
                    for a in 0..2 {
                        let t: f64 = (0..2).map(|b| gv[b][a] * nrm[b]).sum();
                        out.vector[a * 9 + i] -= w * mu * t * phi[i];
                        if jac {
                            for j in 0..N_NODES {
                                for cc in 0..2 {
                                    out.matrix[(a * 9 + i) * n + cc * 9 + j] -=
                                        w * mu * g[j][a] * nrm[cc] * phi[i];
                                }
                            }
                        }
                    }
                }
            }
        }
    }
}

/// Reference nodes of the four patch faces in the direction of the face parameter `τ`
/// (face 0: `s = 0`, 1: `s = 1`, 2: `t = 0`, 3: `t = 1`; see [`crate::mesh::coarse`]).
const FACE_NODES: [[usize; 3]; 4] = [[0, 3, 6], [2, 5, 8], [0, 1, 2], [6, 7, 8]];

/// `L2_k(τ) - L1_k(τ)` and its derivative for the 1D quadratic Lagrange basis `L2` and the
/// piecewise linear hats `L1` on the nodes `0, 1/2, 1`.
fn bulge_basis(tau: f64) -> ([f64; 3], [f64; 3]) {
    let l2 = [
        (1.0 - tau) * (1.0 - 2.0 * tau),
        4.0 * tau * (1.0 - tau),
        tau * (2.0 * tau - 1.0),
    ];
    let d2 = [4.0 * tau - 3.0, 4.0 - 8.0 * tau, 4.0 * tau - 1.0];
    let (l1, d1) = if tau < 0.5 {
        ([1.0 - 2.0 * tau, 2.0 * tau, 0.0], [-2.0, 2.0, 0.0])
    } else {
        ([0.0, 2.0 - 2.0 * tau, 2.0 * tau - 1.0], [0.0, -2.0, 2.0])
    };
    (
        [l2[0] - l1[0], l2[1] - l1[1], l2[2] - l1[2]],
        [d2[0] - d1[0], d2[1] - d1[1], d2[2] - d1[2]],
    )
}

/// Which faces of a patch lie on a curved boundary: boundary faces (not `skip`) whose three
/// nodes are not collinear.
pub fn curved_faces(nodes: &[[f64; 2]; N_NODES], face_ids: [u8; 4], skip: &[u8]) -> [bool; 4] {
    let mut out = [false; 4];
    for f in 0..4 {
        if face_ids[f] == crate::mesh::INTERIOR || skip.contains(&face_ids[f]) {
            continue;
        }
        let [a, b, c] = FACE_NODES[f].map(|n| nodes[n]);
        let (u, w) = ([c[0] - a[0], c[1] - a[1]], [b[0] - a[0], b[1] - a[1]]);
        let cross = u[0] * w[1] - u[1] * w[0];
        out[f] = cross.abs() > 1e-10 * (u[0] * u[0] + u[1] * u[1]);
    }
    out
}

/// The map of a Q1 patch whose boundary faces on a curved boundary are bent into the parabola
/// through their three nodes:
/// \[ x(s,t) = \sum_n x_n \hat φ_n(s,t) + \sum_{f\ \mathrm{curved}} λ_f(s,t)
///    \sum_{k=0}^{2} x_{f,k} \big(L^{(2)}_k - L^{(1)}_k\big)(τ_f), \]
/// with `λ_f` the patch-linear blend that is 1 on face `f` and 0 on the opposite face, `τ_f`
/// the face parameter, `L^{(2)}` the quadratic Lagrange and `L^{(1)}` the piecewise linear
/// basis on the face's nodes. The correction vanishes at every node and on every face other
/// than `f` (there `τ_f ∈ {0, 1}` or `λ_f = 0`), so the mapped patches stay conforming with
/// their (straight) neighbours, and on `f` the boundary is the parabola through three points of
/// the exact curve (position error `O(h³)` instead of the chord's `O(h²)`).
///
/// Returns `∂x/∂(s,t)` at the reference point `p` given the Q1 Jacobian `jac` there.
fn bent_jacobian(
    nodes: &[[f64; 2]; N_NODES],
    curved: [bool; 4],
    p: [f64; 2],
    mut jac: [[f64; 2]; 2],
) -> [[f64; 2]; 2] {
    let (s, t) = (p[0], p[1]);
    for f in 0..4 {
        if !curved[f] {
            continue;
        }
        let tau = if f < 2 { t } else { s };
        let (b, db) = bulge_basis(tau);
        let mut bx = [0.0; 2];
        let mut dbx = [0.0; 2];
        for k in 0..3 {
            let x = nodes[FACE_NODES[f][k]];
            for i in 0..2 {
                bx[i] += x[i] * b[k];
                dbx[i] += x[i] * db[k];
            }
        }
        // (λ, ∂λ/∂(s,t)) and the column of τ.
        let (lam, dlam, tcol) = match f {
            0 => (1.0 - s, [-1.0, 0.0], 1),
            1 => (s, [1.0, 0.0], 1),
            2 => (1.0 - t, [0.0, -1.0], 0),
            _ => (t, [0.0, 1.0], 0),
        };
        for i in 0..2 {
            jac[i][0] += dlam[0] * bx[i];
            jac[i][1] += dlam[1] * bx[i];
            jac[i][tcol] += lam * dbx[i];
        }
    }
    jac
}

/// Trial (Q1 or Q2, isoparametric) and test shape functions at the points of a rule, on the
/// trial geometry with curved boundary faces bent ([`bent_jacobian`], Q1 trial only).
struct CurvedValues {
    quad: Quadrature,
    trial_v: Vec<[f64; N_NODES]>,
    trial_rg: Vec<[[f64; 2]; N_NODES]>,
    test_v: Vec<[f64; N_NODES]>,
    test_rg: Vec<[[f64; 2]; N_NODES]>,
    trial_g: Vec<[[f64; 2]; N_NODES]>,
    test_g: Vec<[[f64; 2]; N_NODES]>,
    jxw: Vec<f64>,
}

impl CurvedValues {
    fn new(trial: FeQ, test: FeQ, quad: Quadrature) -> Self {
        let n = quad.len();
        let (mut trial_v, mut trial_rg, mut test_v, mut test_rg) = (
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
            Vec::with_capacity(n),
        );
        for &p in &quad.points {
            let (v, g) = trial.shape(p);
            trial_v.push(v);
            trial_rg.push(g);
            let (v, g) = test.shape(p);
            test_v.push(v);
            test_rg.push(g);
        }
        Self {
            quad,
            trial_v,
            trial_rg,
            test_v,
            test_rg,
            trial_g: vec![[[0.0; 2]; N_NODES]; n],
            test_g: vec![[[0.0; 2]; N_NODES]; n],
            jxw: vec![0.0; n],
        }
    }

    fn reinit(&mut self, nodes: &[[f64; 2]; N_NODES], curved: [bool; 4]) {
        let bend = curved.iter().any(|&c| c);
        for q in 0..self.quad.len() {
            let g = &self.trial_rg[q];
            let mut jac = [[0.0; 2]; 2];
            for n in 0..N_NODES {
                for i in 0..2 {
                    jac[i][0] += nodes[n][i] * g[n][0];
                    jac[i][1] += nodes[n][i] * g[n][1];
                }
            }
            if bend {
                jac = bent_jacobian(nodes, curved, self.quad.points[q], jac);
            }
            let det = jac[0][0] * jac[1][1] - jac[0][1] * jac[1][0];
            let inv_det = 1.0 / det;
            let (a, b, c, d) = (jac[0][0], jac[0][1], jac[1][0], jac[1][1]);
            let map =
                |gs: f64, gt: f64| [(d * gs - c * gt) * inv_det, (-b * gs + a * gt) * inv_det];
            for n in 0..N_NODES {
                self.trial_g[q][n] = map(g[n][0], g[n][1]);
                let tg = self.test_rg[q][n];
                self.test_g[q][n] = map(tg[0], tg[1]);
            }
            self.jxw[q] = det * self.quad.weights[q];
        }
    }
}

/// Scratch of [`NavierStokes::residual_tested_into`].
pub struct NsTestScratch {
    fv: FeValues,
    tv: TestValues,
    cv: CurvedValues,
    face: FaceValues,
    face_test: FaceValues,
    stiffness: [[f64; N_NODES]; N_NODES],
    /// Evaluate the continuous form (without LPS) on the patch map with curved boundary faces
    /// bent (`bent_jacobian`); default `true`. With `false` it is evaluated on the bilinear
    /// cells of the discrete domain.
    pub curved_boundaries: bool,
}

impl NavierStokes {
    /// Scratch for testing with `test_fe` on `n_gauss × n_gauss` Gauss points per cell (and
    /// `n_gauss` points per cell edge on outflow faces).
    pub fn tested_scratch(&self, test_fe: FeQ, n_gauss: usize) -> NsTestScratch {
        let quad = Quadrature::gauss_subdivided(n_gauss, 1);
        let fv = FeValues::new(self.fe, quad.clone());
        let tv = TestValues::new(test_fe, &fv);
        NsTestScratch {
            fv,
            tv,
            cv: CurvedValues::new(self.fe, test_fe, quad),
            face: FaceValues::new(self.fe, n_gauss),
            face_test: FaceValues::new(test_fe, n_gauss),
            stiffness: [[0.0; N_NODES]; N_NODES],
            curved_boundaries: true,
        }
    }

    /// The faces of the patch `ctx` that the continuous form bends (none for a Q2 trial element,
    /// whose isoparametric map is curved already, and none on do-nothing faces).
    fn bent_faces(&self, ctx: &PatchContext, s: &NsTestScratch) -> [bool; 4] {
        if !s.curved_boundaries || self.fe != FeQ::Q1 {
            return [false; 4];
        }
        curved_faces(ctx.nodes, ctx.face_ids, &self.params.outflow_ids)
    }

    /// The residual of the trial function with local coefficients `ctx.solution`, tested with
    /// the 27 basis functions of the *test* element of `scratch` (local dof `field * 9 + node`).
    ///
    /// With `with_lps` (the *discrete* residual) it is evaluated on the trial element's
    /// geometry ([`TestValues`]) and includes the pressure stabilization
    /// `Σ_P α_P (∇(p - i_{2h}p), ∇(ξ - i_{2h}ξ))_P` (the fluctuation of a test function is taken
    /// with the same corner interpolation `i_{2h}`). With the trial element as test element and
    /// the standard rule (`n_gauss = degree + 1`) this is exactly the vector of
    /// [`PatchKernel::local_system`].
    ///
    /// Without `with_lps` it is the *continuous* form `R(U_h)(ψ)`, evaluated on the exact
    /// domain up to `O(h³)`: patches with a face on a curved boundary use the bent map of
    /// `bent_jacobian` (unless [`NsTestScratch::curved_boundaries`] is off). The Q1 solution
    /// is transported with the map (it still vanishes on the bent no-slip face), so the
    /// DWR estimate `-R(U_h)(I^{(2)}_{2h} z_h) + R_h(U_h)(z_h)` also contains the error of the
    /// polygonal boundary approximation (see [`crate::adapt::estimator`]). The DWR estimator
    /// uses it with Q2 test functions against a Q1 solution.
    ///
    /// # Panics
    /// If `ctx.solution` is `None` or `out` is shorter than 27.
    pub fn residual_tested_into(
        &self,
        ctx: &PatchContext,
        with_lps: bool,
        s: &mut NsTestScratch,
        out: &mut [f64],
    ) {
        let c = ctx
            .solution
            .expect("Navier–Stokes needs the current iterate");
        let (rho, nu) = (self.params.rho, self.params.nu);
        let mu = rho * nu;
        out[..27].iter_mut().for_each(|v| *v = 0.0);
        s.stiffness = [[0.0; N_NODES]; N_NODES];
        let cv = [&c[0..9], &c[9..18]];
        let cp = &c[18..27];
        let continuous = !with_lps;
        if continuous {
            let bent = self.bent_faces(ctx, s);
            s.cv.reinit(ctx.nodes, bent);
        } else {
            s.fv.reinit(ctx.nodes);
            s.tv.reinit(&s.fv);
        }
        for q in 0..s.fv.n_points() {
            let (phi, g, w, psi, tg) = if continuous {
                (
                    &s.cv.trial_v[q],
                    &s.cv.trial_g[q],
                    s.cv.jxw[q],
                    &s.cv.test_v[q],
                    &s.cv.test_g[q],
                )
            } else {
                (
                    s.fv.values(q),
                    s.fv.grads(q),
                    s.fv.jxw(q),
                    s.tv.values(q),
                    s.tv.grads(q),
                )
            };
            let sup = s.fv.support(q);
            let mut v = [0.0; 2];
            let mut gv = [[0.0; 2]; 2];
            let mut p = 0.0;
            for &k in sup {
                for a in 0..2 {
                    v[a] += cv[a][k] * phi[k];
                    gv[a][0] += cv[a][k] * g[k][0];
                    gv[a][1] += cv[a][k] * g[k][1];
                }
                p += cp[k] * phi[k];
            }
            let div = gv[0][0] + gv[1][1];
            let conv = [
                v[0] * gv[0][0] + v[1] * gv[0][1],
                v[0] * gv[1][0] + v[1] * gv[1][1],
            ];
            for i in 0..N_NODES {
                for a in 0..2 {
                    let visc: f64 = (0..2).map(|b| (gv[a][b] + gv[b][a]) * tg[i][b]).sum();
                    out[a * 9 + i] += w * (rho * conv[a] * psi[i] + mu * visc - p * tg[i][a]);
                }
                out[18 + i] += w * div * psi[i];
                if with_lps {
                    for &j in sup {
                        s.stiffness[i][j] += w * (tg[i][0] * g[j][0] + tg[i][1] * g[j][1]);
                    }
                }
            }
        }
        if with_lps {
            let h = patch_diameter(ctx.nodes);
            let (alpha, _) = lps_coefficient(self.params.alpha0, rho, nu, h, cv[0], cv[1]);
            let sm = fluctuation_stiffness(&s.stiffness);
            for i in 0..N_NODES {
                let sp: f64 = (0..N_NODES).map(|j| sm[i][j] * cp[j]).sum();
                out[18 + i] += alpha * sp;
            }
        }
        for f in 0..4 {
            if !self.params.outflow_ids.contains(&ctx.face_ids[f]) {
                continue;
            }
            s.face.reinit(ctx.nodes, f);
            s.face_test.reinit(ctx.nodes, f);
            let fc = &s.face;
            for q in 0..fc.n_points() {
                let (g, w, nrm) = (fc.grads(q), fc.jxw(q), fc.normal(q));
                let psi = s.face_test.values(q);
                let mut gv = [[0.0; 2]; 2];
                for k in 0..N_NODES {
                    for a in 0..2 {
                        gv[a][0] += cv[a][k] * g[k][0];
                        gv[a][1] += cv[a][k] * g[k][1];
                    }
                }
                for i in 0..N_NODES {
                    for a in 0..2 {
                        let t: f64 = (0..2).map(|b| gv[b][a] * nrm[b]).sum();
                        out[a * 9 + i] -= w * mu * t * psi[i];
                    }
                }
            }
        }
    }

    /// The partition-of-unity localization of the continuous form: `out[n] = R(U_h)(w φ_n)`
    /// for the nine Q1 hat functions `φ_n` of the patch, with the weight
    /// `w = Σ_k w^{(2)}_k ψ_k - Σ_k w^{(1)}_k φ_k` (per field; `w_test` the coefficients in the
    /// scratch's test element, `w_trial` in the Q1 trial element), on the geometry of the
    /// continuous form of [`Self::residual_tested_into`]. Summed over the nodes this is
    /// `R(U_h)(w)|_P` (the hats sum to one); the nodal sums over the patches are the localized
    /// indicators of Richter & Wick (2015), free of the cancelling patch-boundary terms of the
    /// patch-wise split.
    ///
    /// # Panics
    /// If `ctx.solution` is `None` or a slice is shorter than 27.
    pub fn pu_localized_into(
        &self,
        ctx: &PatchContext,
        w_test: &[f64],
        w_trial: &[f64],
        s: &mut NsTestScratch,
        out: &mut [f64; N_NODES],
    ) {
        let c = ctx
            .solution
            .expect("Navier–Stokes needs the current iterate");
        let (rho, nu) = (self.params.rho, self.params.nu);
        let mu = rho * nu;
        *out = [0.0; N_NODES];
        let bent = self.bent_faces(ctx, s);
        s.cv.reinit(ctx.nodes, bent);
        let cv = &s.cv;
        for q in 0..cv.quad.len() {
            let (phi, g, jw, psi, tg) = (
                &cv.trial_v[q],
                &cv.trial_g[q],
                cv.jxw[q],
                &cv.test_v[q],
                &cv.test_g[q],
            );
            let mut v = [0.0; 2];
            let mut gv = [[0.0; 2]; 2];
            let mut p = 0.0;
            let mut w = [0.0; 3];
            let mut gw = [[0.0; 2]; 3];
            for k in 0..N_NODES {
                for a in 0..2 {
                    v[a] += c[a * 9 + k] * phi[k];
                    for b in 0..2 {
                        gv[a][b] += c[a * 9 + k] * g[k][b];
                    }
                }
                p += c[18 + k] * phi[k];
                for f in 0..3 {
                    let (a2, a1) = (w_test[f * 9 + k], w_trial[f * 9 + k]);
                    w[f] += a2 * psi[k] - a1 * phi[k];
                    for b in 0..2 {
                        gw[f][b] += a2 * tg[k][b] - a1 * g[k][b];
                    }
                }
            }
            let div = gv[0][0] + gv[1][1];
            // Densities: R(W) = Σ_a (f_a W_a + F_a · ∇W_a) + f_p W_p.
            let f = [
                rho * (v[0] * gv[0][0] + v[1] * gv[0][1]),
                rho * (v[0] * gv[1][0] + v[1] * gv[1][1]),
            ];
            let mut big_f = [[0.0; 2]; 2];
            for a in 0..2 {
                for b in 0..2 {
                    big_f[a][b] = mu * (gv[a][b] + gv[b][a]) - if a == b { p } else { 0.0 };
                }
            }
            for &n in s.fv.support(q) {
                let mut r = div * w[2] * phi[n];
                for a in 0..2 {
                    r += f[a] * w[a] * phi[n];
                    for b in 0..2 {
                        r += big_f[a][b] * (phi[n] * gw[a][b] + w[a] * g[n][b]);
                    }
                }
                out[n] += jw * r;
            }
        }
        for fi in 0..4 {
            if !self.params.outflow_ids.contains(&ctx.face_ids[fi]) {
                continue;
            }
            s.face.reinit(ctx.nodes, fi);
            s.face_test.reinit(ctx.nodes, fi);
            let fc = &s.face;
            for q in 0..fc.n_points() {
                let (phi, g, jw, nrm) = (fc.values(q), fc.grads(q), fc.jxw(q), fc.normal(q));
                let psi = s.face_test.values(q);
                let mut gv = [[0.0; 2]; 2];
                let mut w = [0.0; 2];
                for k in 0..N_NODES {
                    for a in 0..2 {
                        gv[a][0] += c[a * 9 + k] * g[k][0];
                        gv[a][1] += c[a * 9 + k] * g[k][1];
                        w[a] += w_test[a * 9 + k] * psi[k] - w_trial[a * 9 + k] * phi[k];
                    }
                }
                for n in 0..N_NODES {
                    if phi[n] == 0.0 {
                        continue;
                    }
                    for a in 0..2 {
                        let t: f64 = (0..2).map(|b| gv[b][a] * nrm[b]).sum();
                        out[n] -= jw * mu * t * w[a] * phi[n];
                    }
                }
            }
        }
    }

    /// The partition-of-unity localization of the linearized continuous form in a weighted
    /// *direction*: `out[n] = R'(U_h)(δ φ_n, Z)` for the nine Q1 hats `φ_n` of the patch, the
    /// direction `δ = Σ_k d^{(2)}_k ψ_k - Σ_k d^{(1)}_k φ_k` (per field; `dir_test` in the
    /// scratch's test element, `dir_trial` in the Q1 trial element) and the Q1 function
    /// `Z = Σ_k z_k φ_k`, on the geometry of the continuous form of
    /// [`Self::residual_tested_into`]. With `δ = I^{(2)}_{2h} u_h - u_h` and `Z` the dual this
    /// localizes the dual residual `-R'(U_h)(I^{(2)}_{2h} u_h - u_h, z_h)` of the symmetric DWR
    /// estimator. The do-nothing face term is left out (the drag dual is negligible at the
    /// outflow).
    ///
    /// # Panics
    /// If `ctx.solution` is `None` or a slice is shorter than 27.
    pub fn linearized_pu_into(
        &self,
        ctx: &PatchContext,
        dir_test: &[f64],
        dir_trial: &[f64],
        z: &[f64],
        s: &mut NsTestScratch,
        out: &mut [f64; N_NODES],
    ) {
        let c = ctx
            .solution
            .expect("Navier–Stokes needs the current iterate");
        let (rho, nu) = (self.params.rho, self.params.nu);
        let mu = rho * nu;
        *out = [0.0; N_NODES];
        let bent = self.bent_faces(ctx, s);
        s.cv.reinit(ctx.nodes, bent);
        let cv = &s.cv;
        for q in 0..cv.quad.len() {
            let (phi, g, jw, psi, tg) = (
                &cv.trial_v[q],
                &cv.trial_g[q],
                cv.jxw[q],
                &cv.test_v[q],
                &cv.test_g[q],
            );
            let mut v = [0.0; 2];
            let mut gv = [[0.0; 2]; 2];
            let mut dv = [0.0; 2];
            let mut gdv = [[0.0; 2]; 2];
            let mut dp = 0.0;
            let mut zv = [0.0; 2];
            let mut gz = [[0.0; 2]; 2];
            let mut zp = 0.0;
            for k in 0..N_NODES {
                for a in 0..2 {
                    v[a] += c[a * 9 + k] * phi[k];
                    let (d2, d1) = (dir_test[a * 9 + k], dir_trial[a * 9 + k]);
                    dv[a] += d2 * psi[k] - d1 * phi[k];
                    zv[a] += z[a * 9 + k] * phi[k];
                    for b in 0..2 {
                        gv[a][b] += c[a * 9 + k] * g[k][b];
                        gdv[a][b] += d2 * tg[k][b] - d1 * g[k][b];
                        gz[a][b] += z[a * 9 + k] * g[k][b];
                    }
                }
                dp += dir_test[18 + k] * psi[k] - dir_trial[18 + k] * phi[k];
                zp += z[18 + k] * phi[k];
            }
            let div_z = gz[0][0] + gz[1][1];
            for &n in s.fv.support(q) {
                // D = δv φ_n, ∇D = φ_n ∇δv + δv ⊗ ∇φ_n.
                let d = [dv[0] * phi[n], dv[1] * phi[n]];
                let mut gd = [[0.0; 2]; 2];
                for a in 0..2 {
                    for b in 0..2 {
                        gd[a][b] = gdv[a][b] * phi[n] + dv[a] * g[n][b];
                    }
                }
                let mut r = (gd[0][0] + gd[1][1]) * zp - dp * phi[n] * div_z;
                for a in 0..2 {
                    let conv =
                        d[0] * gv[a][0] + d[1] * gv[a][1] + v[0] * gd[a][0] + v[1] * gd[a][1];
                    r += rho * conv * zv[a];
                    for b in 0..2 {
                        r += mu * (gd[a][b] + gd[b][a]) * gz[a][b];
                    }
                }
                out[n] += jw * r;
            }
        }
    }

    /// The linearized continuous form `R'(U_h)(δ, ψ_k)` for the 27 test functions `ψ_k` of the
    /// scratch's test element, in the direction
    /// `δ = Σ_n d^{(2)}_n ψ_n - Σ_n d^{(1)}_n φ_n` (per field; `dir_test` the coefficients in the
    /// test element, `dir_trial` in the trial element), on the same geometry as the continuous
    /// form of [`Self::residual_tested_into`]:
    /// \[ R'(U)(δ, ψ) = (ρ(δv·∇v + v·∇δv), ψ_v) + (ρν(∇δv + ∇δvᵀ), ∇ψ_v) - (δp, \operatorname{div} ψ_v)
    ///    + (\operatorname{div} δv, ψ_p). \]
    /// The do-nothing face term is left out: it is meant for directions supported next to
    /// Dirichlet boundaries (the estimate of the Dirichlet data error), which do not touch the
    /// outflow boundary.
    ///
    /// # Panics
    /// If `ctx.solution` is `None` or a slice is shorter than 27.
    pub fn linearized_tested_into(
        &self,
        ctx: &PatchContext,
        dir_test: &[f64],
        dir_trial: &[f64],
        s: &mut NsTestScratch,
        out: &mut [f64],
    ) {
        let c = ctx
            .solution
            .expect("Navier–Stokes needs the current iterate");
        let (rho, nu) = (self.params.rho, self.params.nu);
        let mu = rho * nu;
        out[..27].iter_mut().for_each(|v| *v = 0.0);
        let bent = self.bent_faces(ctx, s);
        s.cv.reinit(ctx.nodes, bent);
        let cv = &s.cv;
        for q in 0..cv.quad.len() {
            let (phi, g, w, psi, tg) = (
                &cv.trial_v[q],
                &cv.trial_g[q],
                cv.jxw[q],
                &cv.test_v[q],
                &cv.test_g[q],
            );
            let mut v = [0.0; 2];
            let mut gv = [[0.0; 2]; 2];
            let mut dv = [0.0; 2];
            let mut gdv = [[0.0; 2]; 2];
            let mut dp = 0.0;
            for k in 0..N_NODES {
                for a in 0..2 {
                    v[a] += c[a * 9 + k] * phi[k];
                    let (d2, d1) = (dir_test[a * 9 + k], dir_trial[a * 9 + k]);
                    dv[a] += d2 * psi[k] - d1 * phi[k];
                    for b in 0..2 {
                        gv[a][b] += c[a * 9 + k] * g[k][b];
                        gdv[a][b] += d2 * tg[k][b] - d1 * g[k][b];
                    }
                }
                dp += dir_test[18 + k] * psi[k] - dir_trial[18 + k] * phi[k];
            }
            let div = gdv[0][0] + gdv[1][1];
            let conv = [
                dv[0] * gv[0][0] + dv[1] * gv[0][1] + v[0] * gdv[0][0] + v[1] * gdv[0][1],
                dv[0] * gv[1][0] + dv[1] * gv[1][1] + v[0] * gdv[1][0] + v[1] * gdv[1][1],
            ];
            for i in 0..N_NODES {
                for a in 0..2 {
                    let visc: f64 = (0..2).map(|b| (gdv[a][b] + gdv[b][a]) * tg[i][b]).sum();
                    out[a * 9 + i] += w * (rho * conv[a] * psi[i] + mu * visc - dp * tg[i][a]);
                }
                out[18 + i] += w * div * psi[i];
            }
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// A skewed, curved patch (biquadratic image of the unit square).
    pub fn test_patch() -> [[f64; 2]; 9] {
        let f = |s: f64, t: f64| {
            [
                0.1 * s + 0.02 * t + 0.01 * s * t + 0.005 * t * t,
                0.004 * s + 0.09 * t - 0.006 * s * s,
            ]
        };
        let mut n = [[0.0; 2]; 9];
        for b in 0..3 {
            for a in 0..3 {
                n[a + 3 * b] = f(a as f64 / 2.0, b as f64 / 2.0);
            }
        }
        n
    }

    /// Compares the kernel's matrix with central differences of its vector.
    pub fn check_jacobian<K: PatchKernel>(
        kernel: &K,
        n_fields: usize,
        nodes: &[[f64; 2]; 9],
        face_ids: [u8; 4],
        c0: &[f64],
    ) -> f64 {
        let mut scratch = kernel.scratch();
        let mut out = LocalSystem::new(n_fields);
        let ctx = PatchContext {
            patch: 0,
            nodes,
            solution: Some(c0),
            face_ids,
        };
        kernel.local_system(&ctx, &mut scratch, &mut out);
        let n = out.n;
        let jac = out.matrix.clone();
        let scale = jac.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        let mut worst = 0.0f64;
        let mut c = c0.to_vec();
        for j in 0..n {
            let h = 1e-6 * (1.0 + c0[j].abs());
            let mut r = [vec![0.0; n], vec![0.0; n]];
            for (k, sign) in [(0, 1.0), (1, -1.0)] {
                c[j] = c0[j] + sign * h;
                let mut o = LocalSystem::new(n_fields);
                o.want_matrix = false;
                let ctx = PatchContext {
                    patch: 0,
                    nodes,
                    solution: Some(&c),
                    face_ids,
                };
                kernel.local_system(&ctx, &mut scratch, &mut o);
                r[k] = o.vector;
            }
            c[j] = c0[j];
            for i in 0..n {
                let fd = (r[0][i] - r[1][i]) / (2.0 * h);
                worst = worst.max((fd - jac[i * n + j]).abs() / scale);
            }
        }
        worst
    }

    #[test]
    fn jacobian_matches_finite_differences() {
        let nodes = test_patch();
        for fe in [FeQ::Q1, FeQ::Q2] {
            let kernel = NavierStokes {
                fe,
                params: FluidParams {
                    rho: 1.3,
                    nu: 0.01,
                    alpha0: 0.5,
                    delta0: 0.3,
                    outflow_ids: vec![1],
                },
            };
            let c: Vec<f64> = (0..27)
                .map(|k| ((k * 7919) % 23) as f64 / 23.0 - 0.4 + if k >= 18 { 2.0 } else { 0.0 })
                .collect();
            // With an outflow face (face 1) and without.
            for ids in [[255, 1, 255, 255], [255; 4]] {
                let err = check_jacobian(&kernel, 3, &nodes, ids, &c);
                assert!(err < 1e-7, "{fe:?}: relative Jacobian error {err:e}");
            }
        }
    }

    #[test]
    fn lps_vanishes_on_patch_bilinear_pressure() {
        let mut k = [[0.0; 9]; 9];
        // Any symmetric K: the fluctuation of a patch-bilinear function is zero.
        for i in 0..9 {
            for j in 0..9 {
                k[i][j] = 1.0 / (1.0 + (i as f64 - j as f64).abs());
            }
        }
        let s = fluctuation_stiffness(&k);
        let p: Vec<f64> = (0..9)
            .map(|n| 1.0 + 2.0 * (n % 3) as f64 - (n / 3) as f64 + 0.5 * ((n % 3) * (n / 3)) as f64)
            .collect();
        for row in &s {
            let v: f64 = row.iter().zip(&p).map(|(a, b)| a * b).sum();
            assert!(v.abs() < 1e-13);
        }
    }

    #[test]
    fn tested_residual_matches_kernel_and_partition_of_unity() {
        let nodes = test_patch();
        let kernel = NavierStokes {
            fe: FeQ::Q1,
            params: FluidParams {
                rho: 1.3,
                nu: 0.01,
                alpha0: 0.5,
                delta0: 0.0,
                outflow_ids: vec![1],
            },
        };
        let c: Vec<f64> = (0..27)
            .map(|k| ((k * 7919) % 23) as f64 / 23.0 - 0.4)
            .collect();
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [255, 1, 255, 255],
        };
        let mut out = LocalSystem::new(3);
        out.want_matrix = false;
        let mut sc = kernel.scratch();
        kernel.local_system(&ctx, &mut sc, &mut out);
        let mut s = kernel.tested_scratch(FeQ::Q1, 2);
        let mut r = vec![0.0; 27];
        kernel.residual_tested_into(&ctx, true, &mut s, &mut r);
        for i in 0..27 {
            assert!(
                (r[i] - out.vector[i]).abs() < 1e-13,
                "{i}: {} {}",
                r[i],
                out.vector[i]
            );
        }
        // Testing with the constant (sum of all basis functions) is element independent.
        let mut s2 = kernel.tested_scratch(FeQ::Q2, 3);
        let mut s1 = kernel.tested_scratch(FeQ::Q1, 3);
        let mut r2 = vec![0.0; 27];
        kernel.residual_tested_into(&ctx, false, &mut s2, &mut r2);
        kernel.residual_tested_into(&ctx, false, &mut s1, &mut r);
        for f in 0..3 {
            let a: f64 = r[f * 9..f * 9 + 9].iter().sum();
            let b: f64 = r2[f * 9..f * 9 + 9].iter().sum();
            assert!((a - b).abs() < 1e-12, "field {f}: {a} {b}");
        }
    }

    #[test]
    fn q2_tested_residual_matches_q2_kernel_on_bilinear_fields() {
        // On a parallelogram patch a patch-bilinear field is both Q1 and Q2 with the same
        // nodal values, so Q1-trial/Q2-test equals the Q2 kernel (whose LPS vanishes on it).
        let mut nodes = [[0.0; 2]; 9];
        for n in 0..9 {
            let (s, t) = ((n % 3) as f64 / 2.0, (n / 3) as f64 / 2.0);
            nodes[n] = [0.1 * s + 0.03 * t, 0.01 * s + 0.08 * t];
        }
        // Bilinear in the patch reference coordinates (not in x: x·y has s² terms).
        let f = |x: [f64; 2], k: usize| match k {
            0 => 1.0 + 3.0 * x[0] - 2.0 * x[1] + 40.0 * x[0] * x[1],
            1 => -0.5 + x[0] + 4.0 * x[1] - 30.0 * x[0] * x[1],
            _ => 2.0 - x[0] + 5.0 * x[1] + 20.0 * x[0] * x[1],
        };
        let c: Vec<f64> = (0..27)
            .map(|k| f([(k % 3) as f64 / 2.0, ((k % 9) / 3) as f64 / 2.0], k / 9))
            .collect();
        let params = FluidParams {
            rho: 1.3,
            nu: 0.01,
            alpha0: 0.5,
            delta0: 0.0,
            outflow_ids: vec![1],
        };
        let q2 = NavierStokes {
            fe: FeQ::Q2,
            params: params.clone(),
        };
        let q1 = NavierStokes {
            fe: FeQ::Q1,
            params,
        };
        for ids in [[255, 1, 255, 255], [255; 4]] {
            let ctx = PatchContext {
                patch: 0,
                nodes: &nodes,
                solution: Some(&c),
                face_ids: ids,
            };
            let mut out = LocalSystem::new(3);
            out.want_matrix = false;
            let mut sc = q2.scratch();
            q2.local_system(&ctx, &mut sc, &mut out);
            let mut s = q1.tested_scratch(FeQ::Q2, 3);
            let mut r = vec![0.0; 27];
            q1.residual_tested_into(&ctx, false, &mut s, &mut r);
            for i in 0..27 {
                assert!(
                    (r[i] - out.vector[i]).abs() < 1e-12,
                    "{i}: {} {}",
                    r[i],
                    out.vector[i]
                );
            }
        }
    }
    /// A patch of the annulus `r ≤ |x| ≤ r + d`, angle `θ_0 ≤ θ ≤ θ_0 + Δ` (reference `s`
    /// radially, `t` along the angle), nodes on the circles.
    fn annulus_patch(r: f64, d: f64, th0: f64, dth: f64) -> [[f64; 2]; 9] {
        let mut n = [[0.0; 2]; 9];
        for b in 0..3 {
            for a in 0..3 {
                let (rr, th) = (r + d * a as f64 / 2.0, th0 + dth * b as f64 / 2.0);
                n[a + 3 * b] = [rr * th.cos(), rr * th.sin()];
            }
        }
        n
    }

    fn ns_q1() -> NavierStokes {
        NavierStokes {
            fe: FeQ::Q1,
            params: FluidParams {
                rho: 1.3,
                nu: 0.01,
                alpha0: 0.5,
                delta0: 0.0,
                outflow_ids: vec![1],
            },
        }
    }

    #[test]
    fn bent_map_reproduces_the_annulus_area() {
        // Inner and outer faces on boundaries (ids 4), the radial faces interior.
        let (r, d, dth) = (0.05, 0.02, 0.4);
        let nodes = annulus_patch(r, d, 0.3, dth);
        let ids = [4, 4, crate::mesh::INTERIOR, crate::mesh::INTERIOR];
        assert_eq!(curved_faces(&nodes, ids, &[1]), [true, true, false, false]);
        // A do-nothing face is never bent.
        let ids_out = [1, 4, crate::mesh::INTERIOR, crate::mesh::INTERIOR];
        assert_eq!(
            curved_faces(&nodes, ids_out, &[1]),
            [false, true, false, false]
        );
        let rel_area_error = |dth: f64, curved: [bool; 4]| {
            let nodes = annulus_patch(r, d, 0.3, dth);
            let exact = 0.5 * dth * ((r + d) * (r + d) - r * r);
            let mut cv = CurvedValues::new(FeQ::Q1, FeQ::Q2, Quadrature::gauss_subdivided(3, 1));
            cv.reinit(&nodes, curved);
            (cv.jxw.iter().sum::<f64>() - exact) / exact
        };
        let bent = [true, true, false, false];
        let (es, eb) = (rel_area_error(dth, [false; 4]), rel_area_error(dth, bent));
        assert!(es < -1e-3, "the chords cut off {es:e}");
        assert!(eb.abs() < 1e-2 * es.abs(), "bent {eb:e} vs straight {es:e}");
        // Orders under halving the angle: O(Δ²) for the chords, O(Δ⁴) for the parabolas.
        let (es2, eb2) = (
            rel_area_error(dth / 2.0, [false; 4]),
            rel_area_error(dth / 2.0, bent),
        );
        assert!((es / es2 - 4.0).abs() < 0.1, "chords {es:e} {es2:e}");
        assert!((eb / eb2 - 16.0).abs() < 1.0, "parabolas {eb:e} {eb2:e}");
        // Without curved faces the map is the bilinear one of FeValues.
        let mut fv = FeValues::new(FeQ::Q1, Quadrature::gauss_subdivided(3, 1));
        fv.reinit(&nodes);
        let mut cv = CurvedValues::new(FeQ::Q1, FeQ::Q1, Quadrature::gauss_subdivided(3, 1));
        cv.reinit(&nodes, [false; 4]);
        for q in 0..fv.n_points() {
            assert!((fv.jxw(q) - cv.jxw[q]).abs() < 1e-15);
            for k in 0..9 {
                for c in 0..2 {
                    assert!((fv.grads(q)[k][c] - cv.trial_g[q][k][c]).abs() < 1e-9);
                }
            }
        }
    }

    #[test]
    fn linearized_form_matches_finite_differences_on_a_bent_patch() {
        let nodes = annulus_patch(0.05, 0.02, 0.3, 0.4);
        let kernel = ns_q1();
        let ctx_ids = [
            4,
            crate::mesh::INTERIOR,
            crate::mesh::INTERIOR,
            crate::mesh::INTERIOR,
        ];
        let c: Vec<f64> = (0..27)
            .map(|k| ((k * 7919) % 23) as f64 / 23.0 - 0.4)
            .collect();
        let d: Vec<f64> = (0..27)
            .map(|k| ((k * 104729) % 17) as f64 / 17.0 - 0.5)
            .collect();
        let mut s = kernel.tested_scratch(FeQ::Q2, 3);
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: ctx_ids,
        };
        // Q1 direction `d`: δ = Σ 0·ψ - Σ (-d) φ.
        let minus_d: Vec<f64> = d.iter().map(|v| -v).collect();
        let mut lin = vec![0.0; 27];
        kernel.linearized_tested_into(&ctx, &[0.0; 27], &minus_d, &mut s, &mut lin);
        let eps = 1e-6;
        let mut r = [vec![0.0; 27], vec![0.0; 27]];
        for (k, sign) in [(0, 1.0), (1, -1.0)] {
            let ck: Vec<f64> = c.iter().zip(&d).map(|(a, b)| a + sign * eps * b).collect();
            let ctx = PatchContext {
                patch: 0,
                nodes: &nodes,
                solution: Some(&ck),
                face_ids: ctx_ids,
            };
            kernel.residual_tested_into(&ctx, false, &mut s, &mut r[k]);
        }
        let scale = lin.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..27 {
            let fd = (r[0][i] - r[1][i]) / (2.0 * eps);
            assert!((fd - lin[i]).abs() < 1e-7 * scale, "{i}: {fd} {}", lin[i]);
        }
    }

    #[test]
    fn linearized_form_q2_direction_of_a_bilinear_field_is_its_q1_direction() {
        // On a parallelogram a patch-bilinear field has the same nodal values in Q1 and Q2.
        let mut nodes = [[0.0; 2]; 9];
        for n in 0..9 {
            let (s, t) = ((n % 3) as f64 / 2.0, (n / 3) as f64 / 2.0);
            nodes[n] = [0.1 * s + 0.03 * t, 0.01 * s + 0.08 * t];
        }
        let kernel = ns_q1();
        let c: Vec<f64> = (0..27)
            .map(|k| ((k * 7919) % 23) as f64 / 23.0 - 0.4)
            .collect();
        let d: Vec<f64> = (0..27)
            .map(|k| {
                let (s, t) = ((k % 3) as f64 / 2.0, ((k % 9) / 3) as f64 / 2.0);
                1.0 + (k / 9) as f64 + 2.0 * s - t + 3.0 * s * t
            })
            .collect();
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [crate::mesh::INTERIOR; 4],
        };
        let mut s = kernel.tested_scratch(FeQ::Q2, 3);
        let (mut a, mut b) = (vec![0.0; 27], vec![0.0; 27]);
        kernel.linearized_tested_into(&ctx, &d, &[0.0; 27], &mut s, &mut a);
        let minus_d: Vec<f64> = d.iter().map(|v| -v).collect();
        kernel.linearized_tested_into(&ctx, &[0.0; 27], &minus_d, &mut s, &mut b);
        let scale = a.iter().fold(0.0f64, |m, v| m.max(v.abs()));
        for i in 0..27 {
            assert!(
                (a[i] - b[i]).abs() < 1e-12 * scale,
                "{i}: {} {}",
                a[i],
                b[i]
            );
        }
    }
    /// The partition-of-unity localization in the direction sums to the linearized form tested
    /// with `Z`: for `Z` bilinear in the patch's reference coordinates (so the same function in
    /// the Q1 and the Q2 basis) `Σ_n R'(U)(δ φ_n, Z) = Σ_k z_k R'(U)(δ, ψ_k)`, on a bent patch.
    #[test]
    fn linearized_pu_sums_to_the_linearized_form() {
        let nodes = annulus_patch(0.05, 0.02, 0.3, 0.4);
        let kernel = ns_q1();
        let c: Vec<f64> = (0..27)
            .map(|k| ((k * 7919) % 23) as f64 / 23.0 - 0.4)
            .collect();
        let d2: Vec<f64> = (0..27)
            .map(|k| ((k * 104729) % 17) as f64 / 17.0 - 0.5)
            .collect();
        let d1: Vec<f64> = (0..27).map(|k| ((k * 31) % 11) as f64 / 11.0).collect();
        let z: Vec<f64> = (0..27)
            .map(|k| {
                let (f, n) = ((k / 9) as f64, k % 9);
                let (s, t) = ((n % 3) as f64 / 2.0, (n / 3) as f64 / 2.0);
                0.3 + f * 0.2 - (0.5 + f) * s + 0.7 * t + (1.1 - f) * s * t
            })
            .collect();
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [
                4,
                crate::mesh::INTERIOR,
                crate::mesh::INTERIOR,
                crate::mesh::INTERIOR,
            ],
        };
        let mut s2 = kernel.tested_scratch(FeQ::Q2, 3);
        let mut pu = [0.0; 9];
        kernel.linearized_pu_into(&ctx, &d2, &d1, &z, &mut s2, &mut pu);
        let mut r = vec![0.0; 27];
        kernel.linearized_tested_into(&ctx, &d2, &d1, &mut s2, &mut r);
        let direct: f64 = (0..27).map(|k| z[k] * r[k]).sum();
        let sum: f64 = pu.iter().sum();
        assert!(
            (sum - direct).abs() < 1e-12 * direct.abs().max(1e-3),
            "{sum} {direct}"
        );
    }

    #[test]
    fn pu_localization_sums_to_the_tested_residual() {
        let nodes = annulus_patch(0.05, 0.02, 0.3, 0.4);
        let kernel = ns_q1();
        let c: Vec<f64> = (0..27)
            .map(|k| ((k * 7919) % 23) as f64 / 23.0 - 0.4)
            .collect();
        let w2: Vec<f64> = (0..27)
            .map(|k| ((k * 104729) % 17) as f64 / 17.0 - 0.5)
            .collect();
        let w1: Vec<f64> = (0..27).map(|k| ((k * 31) % 11) as f64 / 11.0).collect();
        // Bent face 0 and an outflow face 1.
        let ctx = PatchContext {
            patch: 0,
            nodes: &nodes,
            solution: Some(&c),
            face_ids: [4, 1, crate::mesh::INTERIOR, crate::mesh::INTERIOR],
        };
        let mut s2 = kernel.tested_scratch(FeQ::Q2, 3);
        let mut s1 = kernel.tested_scratch(FeQ::Q1, 3);
        let mut pu = [0.0; 9];
        kernel.pu_localized_into(&ctx, &w2, &w1, &mut s2, &mut pu);
        let (mut r2, mut r1) = (vec![0.0; 27], vec![0.0; 27]);
        kernel.residual_tested_into(&ctx, false, &mut s2, &mut r2);
        kernel.residual_tested_into(&ctx, false, &mut s1, &mut r1);
        let direct: f64 = (0..27).map(|k| w2[k] * r2[k] - w1[k] * r1[k]).sum();
        let sum: f64 = pu.iter().sum();
        assert!(
            (sum - direct).abs() < 1e-12 * direct.abs().max(1e-3),
            "{sum} {direct}"
        );
    }
}
