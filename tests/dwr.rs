//! System checks of the DWR estimator: the Poisson smoothed point value (textbook
//! verification: effectivity near 1 on adapted meshes with hanging nodes) and the DFG drag on a
//! tiny configuration.

use eulerfsi::adapt::adaptive::poisson_dwr_cycle;
use eulerfsi::adapt::goal::{mollified_value, mollifier, DomainIntegral};
use eulerfsi::adapt::marking::{cell_flags, Marking};
use eulerfsi::mesh::{coarse, QuadMesh};
use std::f64::consts::PI;
use std::sync::Arc;

/// `u = e^x sin(πx) sin(πy)`: smooth, zero on the boundary of the unit square (so the boundary
/// interpolation adds no error the estimator does not see).
fn exact(x: [f64; 2]) -> f64 {
    x[0].exp() * (PI * x[0]).sin() * (PI * x[1]).sin()
}

fn rhs(x: [f64; 2]) -> f64 {
    let (sx, cx, sy) = ((PI * x[0]).sin(), (PI * x[0]).cos(), (PI * x[1]).sin());
    -x[0].exp() * sy * ((1.0 - 2.0 * PI * PI) * sx + 2.0 * PI * cx)
}

#[test]
fn poisson_smoothed_point_value_effectivity() {
    let x0 = [0.3, 0.65];
    let eps = 0.1;
    let reference = mollified_value(exact, x0, eps);
    let goal = DomainIntegral {
        label: "u_eps(x0)".into(),
        field: 0,
        weight: mollifier(x0, eps),
        n_gauss: 4,
    };
    let cm = Arc::new(coarse::rectangle([0.0, 0.0], [1.0, 1.0], 2, 2).unwrap());
    let mut mesh = QuadMesh::new(cm, 2).unwrap();
    let mut effs = Vec::new();
    let mut hanging = 0;
    for cycle in 0..(if std::env::var("DWR_UNIFORM").is_ok() {
        6
    } else {
        9
    }) {
        let (c, est) = poisson_dwr_cycle(&mesh, rhs, |_| 0.0, &goal, reference).unwrap();
        println!(
            "cycle {cycle}: dofs {:6} hanging {:4} J_h {:.10} error {:+.3e} eta {:+.3e} eff {:.3}",
            c.n_dofs, c.n_hanging, c.goal_value, c.error, c.estimate, c.effectivity
        );
        effs.push(c.effectivity);
        hanging = hanging.max(c.n_hanging);
        let flags = if std::env::var("DWR_UNIFORM").is_ok() {
            vec![true; est.patch.len()]
        } else {
            Marking::FixedFraction(0.5).mark(&est.patch)
        };
        mesh = mesh.refine(&cell_flags(&flags)).unwrap().0;
    }
    assert!(hanging > 0, "the adapted meshes should have hanging nodes");
    for e in &effs[effs.len() - 3..] {
        assert!((0.8..=1.25).contains(e), "effectivities {effs:?}");
    }
}

/// The DFG adaptive loop on a tiny configuration: runs, records one cycle per mesh, the goal
/// is the residual drag, the dual satisfies its Dirichlet data, and the meshes grow near the
/// cylinder.
#[test]
fn dfg_adaptive_loop_small() {
    use eulerfsi::adapt::{run_dfg_adaptive, AdaptiveSettings, CycleState, Indicator};
    use eulerfsi::problems::dfg::{self, DfgParams};
    let params = DfgParams::default();
    let settings = AdaptiveSettings {
        first_refinements: 1,
        cycles: 3,
        max_dofs: 20_000,
        indicator: Indicator::Dwr,
        marking: Marking::FixedFraction(0.5),
        ..Default::default()
    };
    let dir = tempfile::tempdir().unwrap();
    let mut writer = eulerfsi::output::record::RecordWriter::create(
        dir.path(),
        "dfg-adaptive",
        Default::default(),
    )
    .unwrap();
    let scale = dfg::coefficient_scale(&params);
    let mut max_level_near = Vec::new();
    let mut obs = |st: &CycleState| {
        // z = +sΨ on the cylinder (goal module docs).
        for &(n, id) in st.dofs.boundary_nodes() {
            if id == dfg::ids::CYLINDER {
                assert!((st.z[st.dofs.dof(n, 0)] - scale).abs() < 1e-9 * scale);
            }
        }
        let lev = (0..st.mesh.n_active_cells())
            .filter(|&i| {
                let v = st.mesh.cell_vertices(i);
                (v[0][0] - dfg::CENTER[0]).hypot(v[0][1] - dfg::CENTER[1]) < 0.1
            })
            .map(|i| st.mesh.cells()[i].level)
            .max()
            .unwrap();
        max_level_near.push(lev);
    };
    let cycles = run_dfg_adaptive(&params, &settings, Some(&mut writer), &mut obs).unwrap();
    assert_eq!(cycles.len(), 3);
    assert_eq!(writer.record().cycles.len(), 3);
    for c in &cycles {
        assert!((c.goal_value - c.result.drag).abs() < 1e-12 * c.result.drag.abs());
        assert!(c.estimate.is_finite() && c.effectivity.is_finite());
    }
    assert!(cycles[2].result.n_dofs > cycles[0].result.n_dofs);
    assert!(max_level_near[2] > max_level_near[0], "{max_level_near:?}");
}
