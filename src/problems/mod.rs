//! Benchmarks: geometry, parameters and reference values, and their drivers.

pub mod poisson;
