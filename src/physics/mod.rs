//! Weak forms: the element kernels of each physical model.

pub mod navier_stokes;
pub mod poisson;
pub mod solid_law;
