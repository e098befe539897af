//! Benchmarks: geometry, parameters and reference values, and their drivers.

pub mod ball;
pub mod csm;
pub mod csm_dwr;
pub mod dfg;
pub mod fsi1;
pub mod poisson;
