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

/// Scratch of [`NavierStokes::residual_tested_into`].
pub struct NsTestScratch {
    fv: FeValues,
    tv: TestValues,
    face: FaceValues,
    face_test: FaceValues,
    stiffness: [[f64; N_NODES]; N_NODES],
}

impl NavierStokes {
    /// Scratch for testing with `test_fe` on `n_gauss × n_gauss` Gauss points per cell (and
    /// `n_gauss` points per cell edge on outflow faces).
    pub fn tested_scratch(&self, test_fe: FeQ, n_gauss: usize) -> NsTestScratch {
        let fv = FeValues::new(self.fe, Quadrature::gauss_subdivided(n_gauss, 1));
        let tv = TestValues::new(test_fe, &fv);
        NsTestScratch {
            fv,
            tv,
            face: FaceValues::new(self.fe, n_gauss),
            face_test: FaceValues::new(test_fe, n_gauss),
            stiffness: [[0.0; N_NODES]; N_NODES],
        }
    }

    /// The residual of the trial function with local coefficients `ctx.solution`, tested with
    /// the 27 basis functions of the *test* element of `scratch` (local dof `field * 9 + node`),
    /// on the trial element's geometry ([`TestValues`]). With `with_lps` the pressure
    /// stabilization `Σ_P α_P (∇(p - i_{2h}p), ∇(ξ - i_{2h}ξ))_P` is included (the fluctuation
    /// of a test function is taken with the same corner interpolation `i_{2h}`).
    ///
    /// With the trial element as test element, `with_lps` and the standard rule
    /// (`n_gauss = degree + 1`) this is exactly the vector of [`PatchKernel::local_system`].
    /// The DWR estimator uses it with Q2 test functions against a Q1 solution.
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
        s.fv.reinit(ctx.nodes);
        s.tv.reinit(&s.fv);
        s.stiffness = [[0.0; N_NODES]; N_NODES];
        let fv = &s.fv;
        let cv = [&c[0..9], &c[9..18]];
        let cp = &c[18..27];
        for q in 0..fv.n_points() {
            let (phi, g, w) = (fv.values(q), fv.grads(q), fv.jxw(q));
            let (psi, tg) = (s.tv.values(q), s.tv.grads(q));
            let mut v = [0.0; 2];
            let mut gv = [[0.0; 2]; 2];
            let mut p = 0.0;
            for &k in fv.support(q) {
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
                    for &j in fv.support(q) {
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
}
