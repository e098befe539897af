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

/// The bar's tip corner carried by the deflection across a patch-vertex row (y = 0.190625 on
/// level 6) stays resolved: the geometric fixed point settles on every obstacle level 3–6 and
/// the tip deflection grows monotonically towards the solid's limit. Before the fix in
/// `ips::modified` (the corner found by neither patch, cut off along a patch diagonal) level 6
/// alternated between u_y(A) ≈ 2.1e-4 and 7.1e-4 in this case and failed after 30 geometry
/// iterations. Ū = 0.1 and a bar half as stiff: the same crossing as fsi-1's, at a tenth of
/// its cost (`docs/results/fsi1_analysis.md`).
#[test]
fn the_tip_corner_crossing_a_patch_vertex_row_settles() {
    let mut study = fsi1::Fsi1Study {
        refinement: fsi1::Fsi1Refinement::Interface,
        first_refinements: 2,
        cycles: 4,
        max_dofs: 400_000,
        write_vtu: false,
        downstream_columns: Some(21),
        ..Default::default()
    };
    study.params.lagged_lu = Some(Default::default());
    study.params.multifrontal = true;
    study.params.fsi.locally_modified = true;
    study.params.inflow = 0.1;
    study.params.fsi.mu_s = 2.5e5;
    study.params.fsi.lambda_s = 1e6;
    let (results, _) = fsi1::run_study(&study, None, &mut |_| {}).expect("all four levels settle");
    let uy: Vec<f64> = results.iter().map(|r| r.uy_a).collect();
    eprintln!(
        "u_y(A) on obstacle levels 3-6: {uy:?}, geometry iterations {:?}",
        results.iter().map(|r| r.geometry.len()).collect::<Vec<_>>()
    );
    assert_eq!(results.len(), 4);
    // The corner crosses the row: the deflection exceeds its distance from the bar's edge.
    assert!(uy[3] > 0.190625 - 0.19, "{uy:?}");
    for w in uy.windows(2) {
        assert!(w[1] > w[0], "monotone towards the limit: {uy:?}");
    }
    assert!(
        (uy[3] - uy[2]).abs() < (uy[2] - uy[1]).abs(),
        "the increments shrink: {uy:?}"
    );
}
