//! Linear algebra: sparse matrices, the direct solver, GMRES with a multigrid preconditioner,
//! Newton's method, time stepping.

pub mod direct;
pub mod gmres;
pub mod lagged;
pub mod mg_solver;
pub mod multifrontal;
pub mod multigrid;
pub mod newton;
pub mod ordering;
pub mod scaled;
pub mod sparse;
pub mod time;
pub mod vanka;
