use eulerfsi::assembly::Assembler;
use eulerfsi::fe::{DofHandler, FeQ};
use eulerfsi::ips::reference_solid::turek_hron_bar;
use eulerfsi::mesh::QuadMesh;
use eulerfsi::physics::fully_eulerian::{FullyEulerian, N_FIELDS};
use eulerfsi::problems::csm::{self, CsmParams};
use eulerfsi::solver::direct::{DirectSolver, LinearSolver};
use eulerfsi::solver::newton::{AssembledSystem, NonlinearSystem};
use std::sync::Arc;
fn main() {
    let a: Vec<String> = std::env::args().collect();
    let l: u8 = a.get(1).and_then(|s| s.parse().ok()).unwrap_or(3);
    let sd: f64 = a.get(2).and_then(|s| s.parse().ok()).unwrap_or(1.25e9);
    let mut p = CsmParams::default();
    p.fsi.deformation_scale = sd;
    p.fsi.gravity = a.get(3).and_then(|s| s.parse().ok()).unwrap_or(0.0625);
    let base = QuadMesh::new(csm::coarse_mesh(), 1).unwrap();
    let bd = DofHandler::new(&base, FeQ::Q1, N_FIELDS);
    let z = vec![0.0; bd.n_dofs()];
    let mesh = csm::adapt_to_interface(&base, &base, &bd, &z, &turek_hron_bar(), l, 2.0).unwrap();
    let dofs = DofHandler::new(&mesh, FeQ::Q1, N_FIELDS);
    let cons = csm::constraints(&dofs);
    let asm = Assembler::new(&dofs);
    let k = FullyEulerian::new(FeQ::Q1, p.fsi.clone(), Arc::new(turek_hron_bar()));
    let sys = AssembledSystem::new(&asm, &k, &cons);
    let n = dofs.n_dofs();
    let x = vec![0.0; n];
    let mut am = sys.new_matrix();
    let mut r = vec![0.0; n];
    sys.jacobian(&x, &mut am, &mut r).unwrap();
    let mut s = DirectSolver::new();
    s.factorize(&am).unwrap();
    let mut dx: Vec<f64> = r.iter().map(|v| -v).collect();
    s.solve_in_place(&mut dx).unwrap();
    // linear residual
    let mut ad = vec![0.0; n];
    am.matvec_into(&dx, &mut ad);
    let lin: f64 = ad.iter().zip(&r).map(|(a, b)| (a + b) * (a + b)).sum::<f64>().sqrt();
    let nr: f64 = r.iter().map(|v| v * v).sum::<f64>().sqrt();
    println!("n {n} |r| {nr:e} linres {lin:e} |dx|max {:e}", dx.iter().fold(0.0f64, |m, v| m.max(v.abs())));
    sys.update_constraints().distribute(&mut dx);
    let mut fm = [(0.0f64, 0usize); 5];
    for (i, v) in dx.iter().enumerate() { if v.abs() > fm[i % 5].0 { fm[i % 5] = (v.abs(), i / 5); } }
    for (f, (m, node)) in fm.iter().enumerate() { println!("field {f}: max {m:e} at {:?}", dofs.node_point(*node)); }
    let mut x = x;
    for it in 0..12 {
        let mut r = vec![0.0; n];
        sys.jacobian(&x, &mut am, &mut r).unwrap();
        s.factorize(&am).unwrap();
        let mut dx: Vec<f64> = r.iter().map(|v| -v).collect();
        s.solve_in_place(&mut dx).unwrap();
        sys.update_constraints().distribute(&mut dx);
        let nr: f64 = r.iter().map(|v| v * v).sum::<f64>().sqrt();
        let mut fm = [0.0f64; 5];
        for (i, v) in dx.iter().enumerate() { fm[i % 5] = fm[i % 5].max(v.abs()); }
        let tip = csm::tip_deformation(&dofs, &x, csm::TIP).map(|t| t.1).unwrap_or([f64::NAN; 2]);
        println!("it {it}: |R| {nr:.3e} |dx|_inf per field {:?} tip {:?}", fm.map(|v| format!("{v:.2e}")), tip);
        for i in 0..n { x[i] += dx[i]; }
    }
}
