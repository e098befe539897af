//! Assembly with 1 and with 2 threads gives bitwise identical matrices, right-hand sides and
//! solutions.

use eulerfsi::assembly::Assembler;
use eulerfsi::fe::{AffineConstraints, DofHandler, FeQ};
use eulerfsi::mesh::{coarse, QuadMesh};
use eulerfsi::physics::poisson::Poisson;
use eulerfsi::problems::poisson::{exact, rhs};
use eulerfsi::solver::direct::{DirectSolver, LinearSolver};
use std::sync::Arc;

fn assemble_and_solve(dofs: &DofHandler, fe: FeQ) -> (Vec<f64>, Vec<f64>, Vec<f64>) {
    let mut c = AffineConstraints::hanging_nodes(dofs);
    c.add_dirichlet(dofs, &[0, 1, 2, 3, 4], 0, |x| exact(x).0);
    c.close();
    let asm = Assembler::new(dofs);
    let mut a = asm.new_matrix();
    let mut b = vec![0.0; dofs.n_dofs()];
    asm.assemble_system(&Poisson { fe, f: rhs }, &c, None, &mut a, &mut b, true);
    let rhs_copy = b.clone();
    let mut s = DirectSolver::new();
    s.factorize(&a).unwrap();
    s.solve_in_place(&mut b).unwrap();
    (a.values().to_vec(), rhs_copy, b)
}

#[test]
fn one_and_two_threads_agree_bitwise() {
    let cm = Arc::new(coarse::channel_with_hole(1.0, 0.41, [0.2, 0.2], 0.05).unwrap());
    let mut mesh = QuadMesh::new(cm, 2).unwrap();
    // Refine around the hole to get hanging nodes.
    for _ in 0..2 {
        let flags: Vec<bool> = (0..mesh.n_active_cells())
            .map(|i| {
                let v = mesh.cell_vertices(i)[0];
                (v[0] - 0.2).hypot(v[1] - 0.2) < 0.12
            })
            .collect();
        mesh = mesh.refine(&flags).unwrap().0;
    }
    for fe in [FeQ::Q1, FeQ::Q2] {
        let dofs = DofHandler::new(&mesh, fe, 1);
        assert!(!dofs.hanging_nodes().is_empty());
        let run = |n| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(n)
                .build()
                .unwrap()
                .install(|| assemble_and_solve(&dofs, fe))
        };
        let (a1, b1, x1) = run(1);
        let (a2, b2, x2) = run(2);
        let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&a1), bits(&a2), "{fe:?}: matrices differ");
        assert_eq!(bits(&b1), bits(&b2), "{fe:?}: right-hand sides differ");
        assert_eq!(bits(&x1), bits(&x2), "{fe:?}: solutions differ");
    }
}
