//! Goal-oriented adaptivity by the dual weighted residual (DWR) method (DESIGN §2.8).
//!
//! * [`goal`]: goal functionals (residual drag/lift, weighted domain integrals and smoothed
//!   point values, point values) and the sign conventions of the dual problem;
//! * [`estimator`]: the dual solve with the transposed LU of the last Newton step, the weights
//!   `I^{(2)}_{2h} z_h - z_h` by patch-wise Q2 interpolation, the estimate with its patch-wise
//!   split, the partition-of-unity localizations of the primal and the dual residual that drive
//!   the marking, and a goal-independent baseline indicator;
//! * [`marking`]: fixed fraction, fixed number and error-balancing marking;
//! * [`adaptive`]: the loop solve → estimate → mark → refine → transfer with one JSON record
//!   per cycle ([`adaptive::run_dfg_adaptive`]) and the Poisson verification cycle.
//!
//! Not here: coarsening of the mesh ([`crate::mesh::QuadMesh`]), the interface indicator for
//! moving solids (DESIGN §2.8, last item).

pub mod adaptive;
pub mod estimator;
pub mod goal;
pub mod marking;

pub use adaptive::{
    run_dfg_adaptive, AdaptiveCycle, AdaptiveSettings, CycleState, DfgGoal, Indicator,
};
pub use estimator::{DwrEstimate, PuLocalization, WeightedResidual};
pub use goal::{DualData, GoalContext, GoalFunctional};
pub use marking::Marking;
