//! The Initial Point Set: reference solids `Ŝ` and the domain affiliation
//! `χ_s(x) = [x - u(x) ∈ Ŝ]` (seed Def. 6.6).

pub mod affiliation;
pub mod branch;
pub mod modified;
pub mod reference_solid;

pub use reference_solid::ReferenceSolid;
