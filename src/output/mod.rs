//! Output: VTU files for ParaView ([`vtu`]), PNG plots and mesh pictures ([`plot`]), and the JSON
//! run records that are the only source of the tables and plots in `docs/` ([`record`]).

pub mod fields;
pub mod pictures;
pub mod plot;
pub mod record;
pub mod vtu;
