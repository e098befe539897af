//! # eulerfsi
//!
//! Fluid-structure interaction in the Fully Eulerian formulation: fluid and elastic solid on
//! one fixed mesh, the interface captured by the Initial Point Set (a point `x` is solid iff
//! `x - u(x)` lies in the reference solid), solved monolithically with Newton's method on
//! hanging-node quadtree meshes with dual-weighted-residual adaptivity.
//!
//! # Conventions
//! * Reference cell `[0,1]^2`, vertices in lexicographic order `(0,0), (1,0), (0,1), (1,1)`;
//!   faces 0: `ξ=0`, 1: `ξ=1`, 2: `η=0`, 3: `η=1` ([`mesh::coarse`]).
//! * Elements live on patches of four sibling cells with nine nodes numbered `a + 3b`
//!   ([`fe::element`]); Q1 is bilinear on each cell, Q2 biquadratic on the patch.
//! * Global dof `node * n_fields + field`; local dof `field * 9 + node` ([`fe::dofs`]).
//! * SI units; forces per unit depth.
//!
//! # Data flow
//! problem → mesh → dofs/constraints → assembly → Newton/LU → functionals → estimator →
//! marking → refined mesh → transfer. No module reaches up this chain.

pub mod adapt;
pub mod assembly;
pub mod error;
pub mod fe;
pub mod ips;
pub mod mesh;
pub mod output;
pub mod perf;
pub mod physics;
pub mod problems;
pub mod solver;

pub use error::{Error, Result};
