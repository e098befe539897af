use eulerfsi::fe::FeQ;
use eulerfsi::mesh::QuadMesh;
use eulerfsi::problems::dfg::{self, DfgParams};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let fe = if args.get(1).map(|s| s == "q2").unwrap_or(false) {
        FeQ::Q2
    } else {
        FeQ::Q1
    };
    let lmax: u8 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let a0: f64 = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.5);
    let mut p = DfgParams {
        element: fe,
        alpha0: a0,
        ..Default::default()
    };
    p.newton.verbose = false;
    p.newton.verbose = true;
    for l in 1..=lmax {
        let mesh = QuadMesh::new(dfg::coarse_mesh(), l).unwrap();
        let (r, _) = dfg::solve(&mesh, &p, None).unwrap();
        println!(
            "{l} {:8} drag {:.8} ({:.8}) lift {:.8} ({:.8}) dp {:.8} it {} t {:.1}",
            r.n_dofs,
            r.drag,
            r.drag_boundary,
            r.lift,
            r.lift_boundary,
            r.dp,
            r.newton.iterations(),
            r.t_total
        );
    }
}
