//! Weak forms: the element kernels of each physical model.

pub mod poisson;
pub mod solid_law;
