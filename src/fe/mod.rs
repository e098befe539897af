//! Finite elements: quadrature, the Q1/Q2 patch elements, mapped shape-function values, the
//! dof numbering with hanging nodes, and affine constraints.

pub mod constraints;
pub mod dofs;
pub mod element;
pub mod locate;
pub mod quadrature;
pub mod transfer;
pub mod values;

pub use constraints::AffineConstraints;
pub use dofs::DofHandler;
pub use element::{FeQ, N_NODES};
pub use quadrature::Quadrature;
pub use values::FeValues;
