//! Linear algebra: sparse matrices, the direct solver, Newton's method, time stepping.

pub mod direct;
pub mod newton;
pub mod ordering;
pub mod sparse;
pub mod time;
