//! Falling ball: a short coarse run (release build: `cargo test --release --test ball`).
//!
//! h = 2^-3 (16 × 16 cells, the ball 3.2 cells in radius), k = 0.02, the first 0.3 s of the
//! free fall, with the defaults (locally modified interface patches, `γ_s = ball::GAMMA_S`). What is checked, and why the bounds are what they are (all measured on this
//! configuration, see docs/results/falling_ball.md):
//!
//! 1. The ball falls: `J_v < 0` and decreasing at every step, the gap to the bottom decreasing.
//! 2. Mass: `max_t |J_mass − ρ̂_s π r²| / (ρ̂_s π r²)` stays below 0.5 %. On this mesh the ball
//!    is resolved by a few cells; the mass error comes from the Q1 representation of `x − u(x)`
//!    and the interface patches: measured 2.9e-3 (1.5e-3 with the cut-cell quadrature), so the
//!    bound is 1.7× the measured value.
//! 3. Early acceleration. A rigid cylinder accelerated from rest in an unbounded inviscid fluid
//!    has the added mass `ρ_f V`, so with `ρ_f = ρ̂_s` and gravity on the solid only its
//!    acceleration is `γ_s/2`; the bottom wall raises the added mass (`C_a > 1`), the open top
//!    and sides (`p ≈ 0`) lower it. The ball is elastic: in the first `0.8 / c_p ≈ 0.1 s`
//!    (`c_p = ((λ+2μ)/ρ)^{½} ≈ 7.7 m/s`) its interior falls nearly freely before the surface
//!    pressure reaches it, so the mean acceleration starts near `γ_s` and relaxes towards the
//!    rigid value; drag is small at these speeds. Measured mean acceleration of `J_v/J_vol`
//!    over `[0.1, 0.3]`: 0.334 γ_s here (`C_a = γ_s/a − 1 = 2.0`; 0.281 γ_s with the cut-cell
//!    quadrature: the coarse mesh adds numerical drag), 0.38 γ_s on h = 2^-5, k = 0.01
//!    (`C_a ≈ 1.6`). Checked: `a/γ_s` in `[1/(1 + 3.5), 1/(1 + 1)]`, i.e. at least the unbounded
//!    rigid added mass and at most 3.5; and the first step faster than that (the elastic start;
//!    measured 0.68 γ_s).
use eulerfsi::problems::ball::{self, BallParams};

#[test]
fn coarse_ball_falls_conserves_mass_and_accelerates_with_added_mass() {
    let mut p = BallParams::default();
    p.refinements = 3;
    p.dt = 0.02;
    p.t_end = 0.3;
    let (res, rows) = ball::run(&p, None, false, &mut |_| Ok(true)).expect("run");
    assert!(res.finished, "{res:?}");
    assert_eq!(rows.len(), 16);
    let g = p.fsi.gravity;
    for w in rows.windows(2) {
        assert!(
            w[1].jv < w[0].jv,
            "J_v must decrease: {:?} -> {:?}",
            w[0],
            w[1]
        );
        assert!(w[1].gap < w[0].gap + 1e-12, "gap must not grow");
    }
    let m = ball::exact_mass(&p);
    let max_rel = rows
        .iter()
        .map(|r| r.mass_error.abs() / m)
        .fold(0.0, f64::max);
    eprintln!("max relative mass error {max_rel:.3e}");
    assert!(max_rel < 5e-3, "mass error {max_rel}");
    let at = |t: f64| {
        rows.iter()
            .find(|r| (r.t - t).abs() < 1e-9)
            .map(|r| r.vy_mean)
            .expect("row")
    };
    let a = -(at(0.3) - at(0.1)) / 0.2;
    let a1 = -at(0.02) / 0.02;
    eprintln!(
        "first-step acceleration {:.3} γ_s, mean over [0.1, 0.3] {:.3} γ_s (C_a = {:.2})",
        a1 / g,
        a / g,
        g / a - 1.0
    );
    assert!(a > g / 4.5 && a < g / 2.0, "a = {a} for γ_s = {g}");
    // The elastic start: faster than the rigid value at first.
    assert!(a1 > a, "first step {a1} vs later {a}");
}

/// `BallParams::geometry_relaxation`: freezing the next domain between the last frozen state and
/// its solution changes the path of the geometric iteration, not its fixed point. In the free
/// fall the plain iteration converges; with ω = 0.5 both runs must settle in every step, and
/// their difference in `J_v` must shrink with the iteration's tolerance (each run stops within
/// `geometry_tol · h` of the same fixed point; Newton solved tightly, else its own tolerance,
/// 1e-4 relative, is what the two paths differ by). Measured on the first 0.1 s: relative
/// differences 2.2e-4, 1.7e-5, 1.2e-6 for the tolerances 1e-3, 1e-4, 1e-5; here the first two on
/// 0.06 s (8.5e-5, 7.0e-6), required: at least 5× smaller for the tighter one.
/// Values outside (0, 1] are refused.
#[test]
fn relaxed_geometric_iteration_keeps_the_fixed_point() {
    let difference =
        |tol: f64| difference_to_plain_iteration(tol, "relaxed", &|p| p.geometry_relaxation = 0.5);
    let d = [difference(1e-3), difference(1e-4)];
    assert!(d[0] > 0.0, "the relaxation must change the path");
    assert!(d[1] < d[0] / 5.0, "differences {d:?}");
    let mut q = BallParams::default();
    for bad in [0.0, -0.5, 1.5, f64::NAN] {
        q.geometry_relaxation = bad;
        let e = q.validate().unwrap_err().to_string();
        assert!(e.contains("geometry-relaxation"), "{e}");
    }
}

/// `BallParams::refreeze_transfer`: re-interpolating the iterate at the nodes that change
/// position on re-freezing changes where each re-frozen Newton solve starts, not the fixed
/// point of the geometric iteration (at the fixed point no node changes position). As for the
/// relaxation: both runs settle in every step, and their difference in `J_v` shrinks with the
/// iteration's tolerance. Measured (first 0.06 s): 9.4e-6, 2.1e-6, 1.5e-7, 5.4e-9 for the
/// tolerances 1e-3 … 1e-6 (the first two only 4.5× apart); required: at least 20× smaller for
/// a tolerance 100× tighter (1e-4 against 1e-6).
#[test]
fn refreeze_transfer_keeps_the_fixed_point() {
    let difference = |tol: f64| {
        difference_to_plain_iteration(tol, "re-interpolated", &|p| p.refreeze_transfer = true)
    };
    let d = [difference(1e-4), difference(1e-6)];
    assert!(d[0] > 0.0, "the re-interpolation must change the path");
    assert!(d[1] < d[0] / 20.0, "differences {d:?}");
}

/// The largest relative difference in `J_v` between the plain geometric iteration and one
/// changed by `variant`, both run to a fixed point within `geometry_tol = tol` on the first
/// 0.06 s (h = 2^-3, k = 0.02, Newton solved tightly); both must settle in every step.
fn difference_to_plain_iteration(tol: f64, label: &str, variant: &dyn Fn(&mut BallParams)) -> f64 {
    let mut p = BallParams::default();
    p.refinements = 3;
    p.dt = 0.02;
    p.t_end = 0.06;
    p.geometry_iterations = 30;
    p.geometry_tol = tol;
    p.load_rel_tol = 1e-10;
    let (plain, rows_plain) = ball::run(&p, None, false, &mut |_| Ok(true)).expect("plain");
    variant(&mut p);
    let (changed, rows_changed) = ball::run(&p, None, false, &mut |_| Ok(true)).expect(label);
    assert!(plain.finished && changed.finished);
    assert_eq!(rows_plain.len(), rows_changed.len());
    let mut worst: f64 = 0.0;
    for (a, b) in rows_plain.iter().zip(&rows_changed) {
        assert_eq!(a.geometry_unconverged, 0, "plain iteration at t = {}", a.t);
        assert_eq!(
            b.geometry_unconverged, 0,
            "{label} iteration at t = {}",
            b.t
        );
        if a.t > 0.0 {
            worst = worst.max((a.jv - b.jv).abs() / a.jv.abs());
        }
    }
    eprintln!(
        "geometry_tol {tol:.0e}: largest relative J_v difference plain / {label} {worst:.2e}"
    );
    worst
}
