//! The Newton iteration observer (what the CLI's progress bars show): called once per accepted
//! iteration with the new residual, on the solving thread only, and without effect on the
//! result.

use eulerfsi::fe::FeQ;
use eulerfsi::mesh::QuadMesh;
use eulerfsi::problems::dfg::{self, DfgParams};
use eulerfsi::solver::newton;
use std::cell::RefCell;
use std::rc::Rc;

#[test]
fn observer_sees_every_iteration_and_changes_nothing() {
    let mesh = QuadMesh::new(dfg::coarse_mesh(), 1).unwrap();
    let params = DfgParams {
        element: FeQ::Q1,
        ..Default::default()
    };
    let (plain, _) = dfg::solve(&mesh, &params, None).unwrap();

    let seen: Rc<RefCell<Vec<(usize, f64)>>> = Rc::default();
    let sink = seen.clone();
    newton::set_iteration_observer(Some(Box::new(move |it, r| sink.borrow_mut().push((it, r)))));
    let (observed, _) = dfg::solve(&mesh, &params, None).unwrap();
    newton::set_iteration_observer(None);

    let seen = seen.borrow();
    let n = observed.newton.iterations();
    assert!(n >= 2);
    assert_eq!(seen.len(), n, "one call per iteration");
    assert_eq!(
        seen.iter().map(|s| s.0).collect::<Vec<_>>(),
        (1..=n).collect::<Vec<_>>()
    );
    // The history holds the residual before each step and the final one.
    let h = observed.newton.history();
    assert_eq!(seen.last().unwrap().1, *h.last().unwrap());
    assert_eq!(
        observed.drag, plain.drag,
        "the observer does not change the solve"
    );
    assert_eq!(h, plain.newton.history());
}
