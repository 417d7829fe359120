//! # geom — the geometry every Trabecula method shares
//!
//! Units are millimetres throughout. The data flow: a mesh file → [`io::load`] →
//! [`validate::validate`] → [`Mesh`] → solid queries ([`bvh::MeshBvh`]: inside, closest point;
//! [`section`]: exact plane sections and scanlines) → grids ([`grid::Grid3`]: voxels, SDF) →
//! implicit [`field::Field`]s → [`isosurface`] meshes or slices; [`gpu`] runs the same
//! fields as WGSL compute kernels.

pub mod bvh;
pub mod error;
pub mod field;
pub mod fsutil;
pub mod gpu;
pub mod grid;
pub mod infill;
pub mod io;
pub mod isosurface;
pub mod mesh;
pub mod process;
pub mod raster;
pub mod section;
pub mod validate;

pub use error::MeshError;
pub use glam;
pub use mesh::{Aabb, Mesh};
