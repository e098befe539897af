//! Poisson convergence on uniform and randomly refined hanging-node meshes, Q1 and Q2, on the
//! unit square and on the DFG channel with its curved hole (issue: foundation).

use eulerfsi::fe::FeQ;
use eulerfsi::mesh::{coarse, QuadMesh};
use eulerfsi::problems::poisson::{fitted_rate, solve, PoissonRun};
use std::sync::Arc;

/// A small deterministic generator (no external crate needed for tests).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn randomly_refined(mesh: QuadMesh, rounds: usize, fraction: f64, seed: u64) -> QuadMesh {
    let mut rng = Lcg(seed);
    let mut m = mesh;
    for _ in 0..rounds {
        let flags: Vec<bool> = (0..m.n_active_cells())
            .map(|_| rng.next() < fraction)
            .collect();
        m = m.refine(&flags).unwrap().0;
    }
    m
}

fn global(m: &QuadMesh) -> QuadMesh {
    m.refine(&vec![true; m.n_active_cells()]).unwrap().0
}

/// Solves on `base` refined globally `n` more times and returns the runs.
fn sequence(base: QuadMesh, fe: FeQ, n: usize) -> Vec<PoissonRun> {
    let mut runs = Vec::new();
    let mut m = base;
    for k in 0..n {
        if k > 0 {
            m = global(&m);
        }
        m.check_invariants().unwrap();
        runs.push(solve(&m, fe).unwrap().0);
    }
    runs
}

/// Rates against the nominal mesh size `2^-k` of the k-th global refinement (the measured
/// `h_max` of curved cells does not halve exactly, which would bias a three-point fit).
fn rates(runs: &[PoissonRun]) -> (f64, f64) {
    let n = runs.len();
    let h = |k: usize| 0.5f64.powi(k as i32);
    let l2: Vec<(f64, f64)> = (n - 3..n).map(|k| (h(k), runs[k].l2)).collect();
    let h1: Vec<(f64, f64)> = (n - 3..n).map(|k| (h(k), runs[k].h1)).collect();
    (fitted_rate(&l2), fitted_rate(&h1))
}

fn check(runs: &[PoissonRun], fe: FeQ, what: &str) {
    let (rl2, rh1) = rates(runs);
    let p = fe.degree() as f64;
    for r in runs {
        eprintln!(
            "{what} {fe:?}: dofs {} hanging {} h {:.4} L2 {:.3e} H1 {:.3e}",
            r.n_dofs, r.n_hanging, r.h_max, r.l2, r.h1
        );
    }
    eprintln!("{what} {fe:?}: rates L2 {rl2:.3} H1 {rh1:.3}");
    assert!(
        (rl2 - (p + 1.0)).abs() < 0.15,
        "{what} {fe:?}: L2 rate {rl2}"
    );
    assert!((rh1 - p).abs() < 0.15, "{what} {fe:?}: H1 rate {rh1}");
}

fn unit_square() -> Arc<coarse::CoarseMesh> {
    Arc::new(coarse::rectangle([0.0, 0.0], [1.0, 1.0], 2, 2).unwrap())
}

#[test]
fn uniform_rates_unit_square() {
    for (fe, n) in [(FeQ::Q1, 5), (FeQ::Q2, 4)] {
        let runs = sequence(QuadMesh::new(unit_square(), 1).unwrap(), fe, n);
        assert_eq!(runs[0].n_hanging, 0);
        check(&runs, fe, "uniform square");
    }
}

#[test]
fn random_hanging_node_rates_unit_square() {
    for (fe, n) in [(FeQ::Q1, 4), (FeQ::Q2, 3)] {
        let base = randomly_refined(QuadMesh::new(unit_square(), 1).unwrap(), 3, 0.3, 7);
        let runs = sequence(base, fe, n);
        assert!(
            runs[0].n_hanging > 10,
            "the random mesh should have hanging nodes"
        );
        check(&runs, fe, "random square");
    }
}

#[test]
fn channel_with_curved_hole_rates_and_area() {
    let exact_area = 2.2 * 0.41 - std::f64::consts::PI * 0.05f64.powi(2);
    let cm = Arc::new(coarse::channel_with_hole(2.2, 0.41, [0.2, 0.2], 0.05).unwrap());
    for (fe, n) in [(FeQ::Q1, 4), (FeQ::Q2, 3)] {
        let base = randomly_refined(QuadMesh::new(cm.clone(), 1).unwrap(), 1, 0.2, 11);
        let runs = sequence(base, fe, n);
        check(&runs, fe, "channel");
        let area: Vec<(f64, f64)> = runs
            .iter()
            .enumerate()
            .map(|(k, r)| (0.5f64.powi(k as i32), (r.area - exact_area).abs()))
            .collect();
        let rate = fitted_rate(&area[area.len() - 3..]);
        eprintln!("channel {fe:?}: area errors {area:?} rate {rate:.3}");
        assert!(rate >= 1.9, "area rate {rate}");
    }
}
