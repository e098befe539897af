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

/// The default indicator (mean of the partition-of-unity indicators of the primal residual,
/// absolute values, plus the data part, and of the dual residual) with Dörfler 0.5 on DFG 2D-1
/// up to 30000 unknowns: effectivity within [0.5, 2] from 10000 unknowns on (measured 0.99,
/// 1.10, 0.95), the error below 3e-4 at the end (measured 2.2e-4; uniform refinement has
/// 6.6e-4 with 72096 unknowns), and the cylinder refined at least as far as the inflow in every
/// cycle (measured: one level more in most cycles, the same level 6 at the end, where the
/// inflow's data error and the dual's upstream layer get their share).
#[test]
fn dfg_pu_marking_effectivity_and_mesh() {
    use eulerfsi::adapt::{run_dfg_adaptive, AdaptiveSettings, CycleState, Indicator};
    use eulerfsi::problems::dfg::{self, DfgParams};
    let params = DfgParams::default();
    let settings = AdaptiveSettings {
        first_refinements: 1,
        cycles: 12,
        max_dofs: 30_000,
        marking: Marking::FixedFraction(0.5),
        ..Default::default()
    };
    assert_eq!(settings.indicator, Indicator::DwrSym);
    let mut levels = Vec::new();
    let mut obs = |st: &CycleState| {
        let max_level = |f: &dyn Fn([f64; 2]) -> bool| {
            (0..st.mesh.n_active_cells())
                .filter(|&i| st.mesh.cell_vertices(i).iter().any(|&v| f(v)))
                .map(|i| st.mesh.cells()[i].level)
                .max()
                .unwrap()
        };
        let cylinder = max_level(&|v| (v[0] - dfg::CENTER[0]).hypot(v[1] - dfg::CENTER[1]) < 0.06);
        let inflow = max_level(&|v| v[0] < 0.05);
        levels.push((cylinder, inflow));
    };
    let cycles = run_dfg_adaptive(&params, &settings, None, &mut obs).unwrap();
    for (c, l) in cycles.iter().zip(&levels) {
        println!(
            "dofs {:6}: error {:+.3e} eff {:.3}, max level cylinder {} inflow {}",
            c.result.n_dofs,
            (c.goal_reference - c.goal_value) / c.goal_reference,
            c.effectivity,
            l.0,
            l.1
        );
    }
    let last = cycles.last().unwrap();
    assert!(last.result.n_dofs > 20_000);
    for c in cycles.iter().filter(|c| c.result.n_dofs > 10_000) {
        assert!((0.5..=2.0).contains(&c.effectivity), "{}", c.effectivity);
    }
    assert!(last.relative_error() < 3e-4, "{}", last.relative_error());
    assert!(levels.iter().all(|(c, i)| c >= i), "{levels:?}");
}

/// The estimator with the continuous Navier–Stokes form on the *discrete* (polygonal)
/// geometry, for the decomposition in [`dfg_drag_effectivity_uniform`].
struct PolygonalNs(eulerfsi::physics::navier_stokes::NavierStokes);

impl eulerfsi::adapt::WeightedResidual for PolygonalNs {
    type WeightScratch = (
        eulerfsi::physics::navier_stokes::NsTestScratch,
        eulerfsi::physics::navier_stokes::NsTestScratch,
    );
    fn weight_scratch(&self) -> Self::WeightScratch {
        use eulerfsi::fe::FeQ;
        let mut q2 = self.0.tested_scratch(FeQ::Q2, 3);
        q2.curved_boundaries = false;
        (self.0.tested_scratch(FeQ::Q1, 2), q2)
    }
    fn residual_tested(
        &self,
        ctx: &eulerfsi::assembly::PatchContext,
        test: eulerfsi::fe::FeQ,
        s: &mut Self::WeightScratch,
        out: &mut [f64],
    ) {
        match test {
            eulerfsi::fe::FeQ::Q1 => self.0.residual_tested_into(ctx, true, &mut s.0, out),
            eulerfsi::fe::FeQ::Q2 => self.0.residual_tested_into(ctx, false, &mut s.1, out),
        }
    }
}

/// DFG 2D-1 drag on the four coarsest uniform meshes (1284 to 72096 unknowns): the estimate
/// `η = η_R + η_D` (residual part with the continuous form on the bent cylinder boundary,
/// Dirichlet data part) has effectivity within [0.5, 2] on the finest of them (measured 0.71;
/// the estimator before the curved-boundary and data terms gave -0.08 there). The data and
/// geometry parts are both positive (the interpolated parabola carries too little flux, the
/// polygon is smaller than the cylinder) and of order `h²`. On the coarser meshes the
/// linearized error representation itself is off (with the dual of a much finer mesh it gives
/// effectivity -0.3, 0.45, 0.8 on the three coarsest meshes), so they are not tested.
#[test]
fn dfg_drag_effectivity_uniform() {
    use eulerfsi::adapt::estimator;
    use eulerfsi::adapt::{run_dfg_adaptive, AdaptiveSettings, CycleState, Indicator};
    use eulerfsi::assembly::Assembler;
    use eulerfsi::physics::navier_stokes::{FluidParams, NavierStokes};
    use eulerfsi::problems::dfg::{self, DfgParams};
    let params = DfgParams::default();
    let settings = AdaptiveSettings {
        first_refinements: 1,
        cycles: 4,
        max_dofs: 100_000,
        indicator: Indicator::Uniform,
        ..Default::default()
    };
    let mut polygonal = Vec::new();
    let mut obs = |st: &CycleState| {
        let kernel = PolygonalNs(NavierStokes {
            fe: eulerfsi::fe::FeQ::Q1,
            params: FluidParams {
                rho: params.rho,
                nu: params.nu,
                alpha0: params.alpha0,
                delta0: params.delta0,
                outflow_ids: vec![dfg::ids::OUTFLOW],
            },
        });
        let assembler = Assembler::new(st.dofs);
        let e = estimator::estimate(st.mesh, &assembler, &kernel, st.x, st.z);
        polygonal.push(e.total);
    };
    let cycles = run_dfg_adaptive(&params, &settings, None, &mut obs).unwrap();
    for (c, poly) in cycles.iter().zip(&polygonal) {
        let err = c.goal_reference - c.goal_value;
        println!(
            "dofs {:6}: error {err:+.4e}  eta {:+.4e} (eff {:.3}) = residual {:+.4e} + data {:+.4e}; polygonal residual {poly:+.4e}",
            c.result.n_dofs,
            c.estimate,
            c.effectivity,
            c.estimate - c.estimate_data,
            c.estimate_data,
        );
    }
    let effs: Vec<f64> = cycles.iter().map(|c| c.effectivity).collect();
    let last = cycles.last().unwrap();
    assert_eq!(last.result.n_dofs, 72096);
    assert!(
        (0.5..=2.0).contains(&last.effectivity),
        "effectivities {effs:?}"
    );
    // Data and geometry parts: positive, reduced by about 4 per refinement.
    let geometry: Vec<f64> = cycles
        .iter()
        .zip(&polygonal)
        .map(|(c, p)| c.estimate - c.estimate_data - p)
        .collect();
    for k in 1..cycles.len() {
        for (what, v) in [
            (
                "data",
                [cycles[k - 1].estimate_data, cycles[k].estimate_data],
            ),
            ("geometry", [geometry[k - 1], geometry[k]]),
        ] {
            assert!(v[1] > 0.0, "{what} {v:?}");
            let r = v[0] / v[1];
            assert!((3.0..=5.0).contains(&r), "{what} reduction {r} ({v:?})");
        }
    }
}

/// The Dirichlet data estimate with hanging nodes next to the inflow: refining the inflow
/// layer below `y = 0.2` (hanging nodes on `y = 0.2` and `x ≈ 0.1` next to the boundary) gives
/// a value between the coarse one and the one with the whole inflow layer refined, which is a
/// quarter of the coarse one (`g - g_h = O(h²)`); the data function `G` is conforming there.
/// Its patch values are all positive (the patch-supported direction of
/// `estimator::data_direction`; the former direction `I_2h G - G` gave alternating values that
/// cancelled by a factor 100 on adapted meshes), and the partition-of-unity indicators plus the
/// data part sum to the estimate.
#[test]
fn dfg_data_estimate_with_hanging_nodes_at_the_inflow() {
    use eulerfsi::adapt::adaptive::dfg_cycle;
    use eulerfsi::adapt::estimator::{self, dirichlet_values};
    use eulerfsi::adapt::DfgGoal;
    use eulerfsi::assembly::Assembler;
    use eulerfsi::fe::{AffineConstraints, DofHandler, FeQ};
    use eulerfsi::physics::navier_stokes::{FluidParams, NavierStokes};
    use eulerfsi::problems::dfg::{self, DfgParams};
    let params = DfgParams::default();
    let base = QuadMesh::new(dfg::coarse_mesh(), 2).unwrap();
    let data = |f: &dyn Fn([f64; 2]) -> bool| {
        let flags: Vec<bool> = (0..base.n_active_cells())
            .map(|i| {
                let v = base.cell_vertices(i);
                f([(v[0][0] + v[3][0]) / 2.0, (v[0][1] + v[3][1]) / 2.0])
            })
            .collect();
        let mesh = base.refine(&flags).unwrap().0;
        let dofs = DofHandler::new(&mesh, FeQ::Q1, 3);
        let n_hanging = dofs.hanging_nodes().len();
        // `G` is conforming: every hanging value is the mean of its masters (also next to the
        // inflow, where one master carries data and the constraint line keeps the other).
        let g = dirichlet_values(&dofs, &dfg::constraints(&dofs, params.inflow));
        let mut h = AffineConstraints::hanging_nodes(&dofs);
        h.close();
        for line in h.lines() {
            let mean: f64 = line.entries.iter().map(|&(m, w)| w * g[m]).sum();
            assert!(
                (g[line.dof] - mean).abs() < 1e-14,
                "hanging dof {}",
                line.dof
            );
        }
        let c = dfg_cycle(&mesh, dofs, &params, DfgGoal::Drag, None).unwrap();
        // The localized indicators sum to the estimate.
        let sum: f64 = c.estimate.patch.iter().sum();
        assert!(
            (sum - c.cycle.estimate).abs() < 1e-9 * c.estimate.total_abs(),
            "{sum:e} {:e}",
            c.cycle.estimate
        );
        let kernel = NavierStokes {
            fe: FeQ::Q1,
            params: FluidParams {
                rho: params.rho,
                nu: params.nu,
                alpha0: params.alpha0,
                delta0: params.delta0,
                outflow_ids: vec![dfg::ids::OUTFLOW],
            },
        };
        let asm = Assembler::new(&c.dofs);
        let cons = dfg::constraints(&c.dofs, params.inflow);
        let d =
            estimator::dirichlet_data_estimate(&mesh, &asm, &kernel, &cons, &c.x, &c.z).unwrap();
        let d_sum: f64 = d.iter().sum();
        assert!((d_sum - c.cycle.estimate_data).abs() < 1e-12 * d_sum.abs());
        assert!(d.iter().all(|&v| v >= 0.0), "negative data patch values");
        let pu = estimator::pu_localization(&mesh, &asm, &kernel, &c.x, &c.z).unwrap();
        let signed = pu.patch_indicators(&c.dofs, false);
        let pu_sum = signed.iter().sum::<f64>() + d_sum;
        assert!(
            (pu_sum - c.cycle.estimate).abs() < 1e-9 * c.estimate.total_abs(),
            "{pu_sum:e} {:e}",
            c.cycle.estimate
        );
        let absolute = pu.patch_indicators(&c.dofs, true);
        assert!(signed
            .iter()
            .zip(&absolute)
            .all(|(s, a)| *a >= s.abs() * (1.0 - 1e-12)));
        (c.cycle.estimate_data, n_hanging)
    };
    let (coarse, _) = data(&|_| false);
    let (half, n_half) = data(&|c| c[0] < 0.1 && c[1] < 0.2);
    let (full, _) = data(&|c| c[0] < 0.1);
    println!("data estimate: coarse {coarse:+.4e}, lower half refined {half:+.4e} ({n_half} hanging nodes), inflow layer refined {full:+.4e}");
    assert!(n_half > 0);
    assert!(
        (3.5..=4.5).contains(&(coarse / full)),
        "{coarse:e} {full:e}"
    );
    assert!(full < half && half < coarse, "{coarse:e} {half:e} {full:e}");
}
