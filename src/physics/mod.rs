//! Weak forms: the element kernels of each physical model.

pub mod fully_eulerian;
pub mod navier_stokes;
pub mod poisson;
pub mod solid_law;
