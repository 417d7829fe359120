//! # tpms — TPMS injection channels
//!
//! A channel inside a part along a graded triply periodic surface, to be printed hollow and
//! injected with resin (Yan et al., "Strong 3D Printing by TPMS Injection", the paper in
//! `../shared/papers/tpms-injection.txt`; numbers below are its own).
//!
//! Built: the graded field of eq. 1 and 5 (Schwarz P, gyroid, diamond; period, γ and width
//! on a design grid) with its WGSL kernel and CPU twin ([`field`]).
//!
//! The uniform Schwarz P field of the slicer's `--infill schwarz-p` lives in
//! [`geom::field::SchwarzP`] and is re-exported here.

pub mod field;

pub use field::{Design, Form, Surface, TpmsField};
pub use geom::field::SchwarzP;
