//! # Trabecula
//!
//! Interior structures for 3D-printed parts, computed from a triangle mesh. This umbrella
//! crate re-exports the workspace's libraries for tools that embed them:
//! [`geom`] (meshes, solid queries, grids, fields, GPU runtime), [`fem`] (finite elements),
//! and the four methods [`tpms`], [`frame`], [`octet`], [`foam`].

pub use fem;
pub use foam;
pub use frame;
pub use geom;
pub use octet;
pub use tpms;
