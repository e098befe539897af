use eulerfsi::problems::fsi1::{self, Fsi1Params};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let g: u8 = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    let il: u8 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(g);
    let mut p = Fsi1Params::default();
    p.newton.verbose = true;
    let mesh = fsi1::mesh(g, il, 2.0).unwrap();
    match fsi1::solve(&mesh, &p, None) {
        Ok((r, _, _)) => println!("{} hmin {:.4} drag {:.5} ({:.5}) lift {:.5} ({:.5}) ux {:.4e} uy {:.4e} it {} t {:.1}", r.n_dofs, r.h_min, r.drag, r.drag_boundary, r.lift, r.lift_boundary, r.ux_a, r.uy_a, r.newton.iterations(), r.t_total),
        Err(e) => println!("error: {e}"),
    }
}
