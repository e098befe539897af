use eulerfsi::fe::FeQ;
use eulerfsi::mesh::QuadMesh;
use eulerfsi::problems::dfg::{self, DfgParams};
fn main() {
    let args: Vec<String> = std::env::args().collect();
    let base: u8 = args[1].parse().unwrap();
    let radii: Vec<f64> = args[2..].iter().map(|s| s.parse().unwrap()).collect();
    let p = DfgParams { element: FeQ::Q2, ..Default::default() };
    let mut mesh = QuadMesh::new(dfg::coarse_mesh(), base).unwrap();
    for r in radii {
        let flags: Vec<bool> = (0..mesh.n_active_cells()).map(|i| { let v = mesh.cell_vertices(i); let c = [(v[0][0]+v[3][0])/2.0, (v[0][1]+v[3][1])/2.0]; (c[0]-0.2).hypot(c[1]-0.2) < r }).collect();
        mesh = mesh.refine(&flags).unwrap().0;
    }
    let (r, _) = dfg::solve(&mesh, &p, None).unwrap();
    println!("{:8} drag {:.8} err {:.2e} lift {:.8} err {:.2e} dp {:.8} err {:.2e} t {:.1}", r.n_dofs, r.drag, (r.drag/dfg::reference::DRAG-1.0).abs(), r.lift, (r.lift/dfg::reference::LIFT-1.0).abs(), r.dp, (r.dp-dfg::reference::DP).abs(), r.t_total);
}
