//! Locally modified patches on fsi-1 (`ips::modified`, DESIGN §2.6): on the same band mesh
//! (the bar's tip off the mesh lines), the residual drag with the interface resolved by the
//! modified patches is far closer to the reference than with the cut-cell quadrature, whose
//! velocity vanishes on the whole cut cells (the fluid sees the hull of the cut cells: +2 %
//! measured, `docs/results/fsi1_analysis.md`), and the geometric fixed point converges.

use eulerfsi::problems::fsi1::{self, Fsi1Params};

/// BENCHMARKS §2.2.
const DRAG_REF: f64 = 14.294;

#[test]
fn resolving_the_interface_removes_the_hull_error_of_the_drag() {
    // Bulk at two global refinements, the obstacle's boundary band at level 3 (cells of
    // 12.5 mm), its interior at level 5: 13,350 unknowns.
    let coarse = fsi1::coarse_mesh(Some(21)).unwrap();
    let mesh = fsi1::obstacle_band_mesh_on(coarse, 2, 3, 3.0, 5, None).unwrap();
    let mut drag = Vec::new();
    for modified in [false, true] {
        let mut params = Fsi1Params::default();
        params.lagged_lu = Some(Default::default());
        params.fsi.locally_modified = modified;
        let (r, _, _) = fsi1::solve(&mesh, &params, None).unwrap();
        let err = (r.drag - DRAG_REF) / DRAG_REF;
        eprintln!(
            "locally modified {modified}: drag {:.5} ({:+.3} %), {} geometry iterations",
            r.drag,
            100.0 * err,
            r.geometry.len()
        );
        if modified {
            assert!(
                r.geometry.len() < params.max_geometry_iterations,
                "the fixed point converges"
            );
        }
        drag.push(err);
    }
    assert!(
        drag[0] > 0.015,
        "the hull: cut-cell drag error {:+.3e}",
        drag[0]
    );
    assert!(
        drag[1].abs() < 0.005 && drag[1].abs() < drag[0] / 4.0,
        "resolved drag error {:+.3e} against {:+.3e} with the cut-cell rule",
        drag[1],
        drag[0]
    );
}

/// The multifrontal LU (`Fsi1Params::multifrontal`) gives the same fsi-1 solution as the
/// default LU, with the modified patches and the lagged factorizations.
#[test]
fn the_multifrontal_lu_gives_the_same_fsi1_solution() {
    let coarse = fsi1::coarse_mesh(Some(21)).unwrap();
    let mesh = fsi1::obstacle_band_mesh_on(coarse, 1, 2, 3.0, 3, None).unwrap();
    let mut out = Vec::new();
    for multifrontal in [false, true] {
        let mut params = Fsi1Params::default();
        params.lagged_lu = Some(Default::default());
        params.fsi.locally_modified = true;
        params.multifrontal = multifrontal;
        let (r, _, _) = fsi1::solve(&mesh, &params, None).unwrap();
        out.push([r.drag, r.lift, r.uy_a]);
    }
    for k in 0..3 {
        let rel = (out[1][k] - out[0][k]).abs() / out[0][k].abs();
        assert!(rel < 1e-7, "value {k}: {:?} vs {:?}", out[1], out[0]);
    }
}
