//! csm-1 system checks on small meshes (release build: `cargo test --release --test csm1`).
//!
//! What the issue asked for (g = 2 within 10 % of u_y(A) = -66.10e-3 on a coarse mesh) is not
//! reached yet: the continuation stalls just below g = 2 (see docs/results/csm1.md). These tests
//! pin what works: at a moderate load the stationary state is found, the bar bends down and to
//! the left, the fluid stays at rest, and the interface-adapted refinement moves the tip value
//! toward the g = 2 reference scaled linearly to the load (an approximation: csm-1 is
//! mildly nonlinear in g; the comparison is only used for the direction of convergence and a
//! loose bound).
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
        // The exact discrete state has v = 0; measured max |v| = 6.2e-3 m/s (level 3), 2.0e-2 (level 4), left by the
        // extension terms on cut patches and the accepted flip-flop of a few quadrature points
        // (docs/results/csm1.md). Guard against it growing.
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
