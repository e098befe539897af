//! csm-1 system checks on small meshes (release build: `cargo test --release --test csm1`).
//!
//! Criterion 5 of issue 6 (g = 2 within 10 % on a coarse mesh, refinement toward the
//! reference) is `q2_coarse_mesh_within_ten_percent_and_refinement_approaches_reference`
//! (Q2 on patches, levels 2 and 3). The two Q1 tests below are older: Q1 locks in bending
//! (level 3 is about 20 % below the reference), so the g = 0.5 test of the gravity
//! continuation checks the direction of convergence under refinement against the g = 2
//! reference scaled linearly to the load (an approximation, csm-1 is mildly nonlinear in g),
//! and the g = 2 test pins the stationary limit of the pseudo-time path on level 3.
use eulerfsi::problems::csm::{self, CsmParams};

fn run(g: f64, level: u8) -> csm::CsmResult {
    let p = CsmParams {
        gravity: g,
        target_level: level,
        gravity_steps: 1,
        ..Default::default()
    };
    csm::solve(&p).expect("csm-1 solve").0
}

#[test]
fn moderate_load_converges_and_refinement_approaches_reference() {
    let g = 0.5;
    let (_, uy_ref) = csm::reference(2.0).unwrap();
    let target = uy_ref * g / 2.0;
    let coarse = run(g, 3);
    let fine = run(g, 4);
    for r in [&coarse, &fine] {
        assert!(r.uy_a < 0.0 && r.ux_a < 0.0, "bends down and left: {r:?}");
        // The continuous state has v = 0; the discrete one keeps a steady flow driven by the
        // extension terms of the cut patches' deformation rows (docs/results/csm1.md):
        // max |v| = 6.2e-3 m/s (level 3), 2.0e-2 (level 4) with α_u = 1 (not re-measured with
        // the default 1e-2). Guard against it growing.
        assert!(r.max_velocity < 5e-2, "|v| = {}", r.max_velocity);
        assert!(r.solves.iter().all(|s| s.converged || s.u_tip[0].is_nan()));
    }
    let e_coarse = (coarse.uy_a - target).abs() / target.abs();
    let e_fine = (fine.uy_a - target).abs() / target.abs();
    eprintln!(
        "u_y(A): level 3 {:.4e} (err {:.1}%), level 4 {:.4e} (err {:.1}%), target {:.4e}",
        coarse.uy_a,
        100.0 * e_coarse,
        fine.uy_a,
        100.0 * e_fine,
        target
    );
    assert!(e_fine < e_coarse, "refinement moves toward the reference");
    assert!(
        e_fine < 0.15,
        "level 4 within 15 % of the load-scaled reference"
    );
}

/// Issue 6: g = 2 is reached by implicit pseudo-time stepping (backward Euler, domain frozen
/// at the old step, mesh following the interface) on the coarse level-3 mesh, and the
/// stationary limit is found. Measured: u(A) = (-4.588, -53.218)e-3, 19.5 % below the reference
/// in u_y (Q1 on a bar about 3 cells thick; see docs/results/csm1.md); with α_u = 1 (the
/// default before session 9) it was (-4.56, -53.05)e-3. 17 s alone, 79 s with
/// two other runs on the 2 cores.
#[test]
fn g2_pseudo_time_reaches_stationary_limit() {
    let p = CsmParams {
        gravity: 2.0,
        target_level: 3,
        ..Default::default()
    };
    let t = std::time::Instant::now();
    let (r, _) = csm::solve_pseudo_time(&p, &mut |_| {}).expect("pseudo-time csm-1");
    let (ux_ref, uy_ref) = csm::reference(2.0).unwrap();
    eprintln!(
        "g = 2, level 3: u(A) = ({:.4e}, {:.4e}), {} steps, stationary {}, max|v| = {:.2e}, {:.1} s",
        r.ux_a,
        r.uy_a,
        r.steps.len(),
        r.stationary,
        r.max_velocity,
        t.elapsed().as_secs_f64()
    );
    assert!(r.stationary, "stationary limit reached");
    assert!(r.uy_a < 0.0 && r.ux_a < 0.0, "bends down and left");
    let err_y = (r.uy_a - uy_ref).abs() / uy_ref.abs();
    assert!(
        err_y < 0.25,
        "level 3 within 25 % of the reference, got {err_y}"
    );
    assert!(
        r.ux_a / ux_ref > 0.4 && r.ux_a / ux_ref < 1.1,
        "u_x {}",
        r.ux_a
    );
    // The last steps: the tip settled to 1e-3.
    let n = r.steps.len();
    let last = &r.steps[n - 1].monitor;
    let before = &r.steps[n - 2].monitor;
    assert!((last[1] - before[1]).abs() <= 1e-3 * last[1].abs());
}

/// Issue 6, criterion 5: Q2 on patches (`--element q2`), g = 2, the pseudo-time path with the
/// example's settings (`cargo run --release --example csm1 -- --gravity 2 --levels 2,3
/// --element q2 --ramp 5`): on the coarse level-2 mesh (h_min = 0.018, 4,310 unknowns) u(A)
/// is within 10 % of the reference, and refining the interface to level 3 (h_min = 0.0084)
/// moves both components toward it. Measured (α_u = 1e-2, the default): level 2
/// (−7.015, −65.230)e-3, 2.4 % / 1.3 % off; level 3 (−7.122, −65.779)e-3, 0.91 % / 0.49 %
/// (with α_u = 1: 4.1 % / 2.1 % and 1.0 % / 0.55 %, docs/results/csm1.md).
///
/// The stationary state of the continuous problem has v = 0; the discrete one keeps a steady
/// flow next to the bar driven by the extension term of the cut patches' deformation rows
/// (`csm::CsmParams::default`, `docs/results/csm1.md`): max |v| on level 3 was 0.038 m/s with
/// α_u = 1 and is 0.011 m/s with 1e-2. The test fails if it comes back.
#[test]
fn q2_coarse_mesh_within_ten_percent_and_refinement_approaches_reference() {
    let (ux_ref, uy_ref) = csm::reference(2.0).unwrap();
    let run = |level: u8| {
        let mut p = CsmParams {
            gravity: 2.0,
            target_level: level,
            element: eulerfsi::fe::FeQ::Q2,
            ..Default::default()
        };
        p.pseudo_time.ramp_time = 5.0;
        p.pseudo_time.remesh_every = 2;
        let t = std::time::Instant::now();
        let (r, _) = csm::solve_pseudo_time(&p, &mut |_| {}).expect("pseudo-time csm-1");
        let err = [
            (r.ux_a - ux_ref).abs() / ux_ref.abs(),
            (r.uy_a - uy_ref).abs() / uy_ref.abs(),
        ];
        eprintln!(
            "Q2 level {level}: u(A) = ({:.4e}, {:.4e}), errors {:.2} % / {:.2} %, {} steps, {:.1} s",
            r.ux_a,
            r.uy_a,
            100.0 * err[0],
            100.0 * err[1],
            r.steps.len(),
            t.elapsed().as_secs_f64()
        );
        assert!(r.stationary, "level {level}: stationary limit reached");
        (err, r.max_velocity)
    };
    let (coarse, _) = run(2);
    assert!(
        coarse[0] < 0.10 && coarse[1] < 0.10,
        "coarse mesh within 10 %: {coarse:?}"
    );
    let (fine, v_fine) = run(3);
    assert!(
        v_fine < 0.02,
        "steady flow next to the bar: max |v| = {v_fine} m/s"
    );
    assert!(
        fine[0] < coarse[0] && fine[1] < coarse[1],
        "refinement moves u(A) toward the reference: {coarse:?} -> {fine:?}"
    );
}
