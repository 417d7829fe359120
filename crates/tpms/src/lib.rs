//! # tpms — TPMS injection channels
//!
//! Planned: a Schwarz-P channel whose period P(x) and width follow a FEM stress field, kept
//! connected and self-supporting, with an entry hole and air vents, so a print can be injected
//! with resin (the TPMS-injection paper in `../shared/papers/`).
//!
//! Built so far: nothing of the method. The uniform Schwarz P field itself, with its WGSL twin,
//! lives in [`geom::field::SchwarzP`] and is re-exported here.

pub use geom::field::SchwarzP;
