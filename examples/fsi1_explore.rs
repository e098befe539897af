//! Exploration tool for the stationary fsi-1 problem (not yet the benchmark example).
//!
//! `cargo run --release --example fsi1_explore -- GLOBAL INTERFACE [STIFF] [SD] [ALPHA_U]`:
//! `GLOBAL` global refinements, refinement to level `INTERFACE` around the bar, and factors
//! multiplying the solid's Lamé parameters (`STIFF`, e.g. 1000 for an almost rigid bar), the
//! deformation-equation scale `s_d` (`SD`) and the extension weight `α_u` (`ALPHA_U`).
//! Prints unknowns, h_min, drag and lift (residual, boundary in parentheses), u(A).
use eulerfsi::problems::fsi1::{self, Fsi1Params};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let g: u8 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    let il: u8 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(g);
    let mut p = Fsi1Params::default();
    if let Some(s) = args.get(3) {
        let f: f64 = s.parse().unwrap();
        p.fsi.mu_s *= f;
        p.fsi.lambda_s *= f;
        p.fsi.deformation_scale *= f;
    }
    p.newton.verbose = false;
    p.newton.abs_tol = 1e-7;
    if let Some(s) = args.get(4) {
        p.fsi.deformation_scale *= s.parse::<f64>().unwrap();
    }
    if let Some(s) = args.get(5) {
        p.fsi.alpha_u *= s.parse::<f64>().unwrap();
    }
    let mesh = fsi1::mesh(g, il, 2.0).unwrap();
    match fsi1::solve(&mesh, &p, None) {
        Ok((r, _, _)) => println!(
            "{} hmin {:.4} drag {:.5} ({:.5}) lift {:.5} ({:.5}) ux {:.4e} uy {:.4e} it {} t {:.1}",
            r.n_dofs,
            r.h_min,
            r.drag,
            r.drag_boundary,
            r.lift,
            r.lift_boundary,
            r.ux_a,
            r.uy_a,
            r.newton.iterations(),
            r.t_total
        ),
        Err(e) => println!("error: {e}"),
    }
}
