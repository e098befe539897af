//! Meshes: coarse quadrilateral meshes with exact edge geometry ([`coarse`]) and the forest of
//! quadtrees refined from them, with hanging nodes, patch structure and 2:1 balance
//! ([`forest`]).

pub mod coarse;
pub mod forest;

pub use coarse::{CoarseMesh, EdgeShape, INTERIOR};
pub use forest::{CellFate, CellId, PointKey, QuadMesh};
