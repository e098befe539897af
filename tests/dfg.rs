//! DFG 2D-1 on the three coarsest uniform Q1 meshes: drag near the reference, the residual
//! (Babuška–Miller) drag converging faster than the boundary-integral drag, and Newton's
//! method converging quadratically.

use eulerfsi::fe::FeQ;
use eulerfsi::mesh::QuadMesh;
use eulerfsi::problems::dfg::{self, reference, DfgParams, DfgStudy};

#[test]
fn coarse_meshes_drag_and_orders() {
    let study = DfgStudy {
        cycles: 3,
        write_vtu: false,
        ..Default::default()
    };
    let r = dfg::run_study(&study, None, &mut |_| {}).unwrap();
    let err = |v: f64| ((v - reference::DRAG) / reference::DRAG).abs();
    for x in &r {
        eprintln!(
            "dofs {} drag {:.6} ({:.2e}) boundary {:.6} ({:.2e})",
            x.n_dofs,
            x.drag,
            err(x.drag),
            x.drag_boundary,
            err(x.drag_boundary)
        );
    }
    // The two finer meshes are within 2 % (the coarsest, 1284 unknowns, is at 3.3 %).
    assert!(
        err(r[1].drag) < 0.02 && err(r[2].drag) < 0.02,
        "drag errors {:e} {:e}",
        err(r[1].drag),
        err(r[2].drag)
    );
    // Residual drag is more accurate on every mesh and its error falls faster.
    for x in &r {
        assert!(err(x.drag) < err(x.drag_boundary));
    }
    let reduction_residual = err(r[0].drag) / err(r[2].drag);
    let reduction_boundary = err(r[0].drag_boundary) / err(r[2].drag_boundary);
    eprintln!("error reduction over two refinements: residual {reduction_residual:.1}, boundary {reduction_boundary:.1}");
    assert!(
        reduction_residual > 8.0,
        "residual drag should converge at about O(h^2)"
    );
    assert!(reduction_residual > 2.0 * reduction_boundary);
}

#[test]
fn newton_converges_quadratically() {
    let mesh = QuadMesh::new(dfg::coarse_mesh(), 2).unwrap();
    let params = DfgParams {
        element: FeQ::Q1,
        ..Default::default()
    };
    let (r, _) = dfg::solve(&mesh, &params, None).unwrap();
    let h = r.newton.history();
    eprintln!("residual history {h:?}");
    let n = h.len();
    assert!(n >= 4);
    // The last two steps: r_{k+1} <= C r_k^2 with a moderate C, and a tiny final contraction.
    for k in n - 3..n - 1 {
        let c = h[k + 1] / (h[k] * h[k]);
        assert!(c < 1e3, "step {k}: r_(k+1)/r_k^2 = {c:e}");
    }
    assert!(
        h[n - 1] / h[n - 2] < 1e-3,
        "final contraction {:e}",
        h[n - 1] / h[n - 2]
    );
}
