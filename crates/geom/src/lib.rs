//! # geom — the geometry every Trabecula method shares
//!
//! Units are millimetres throughout. The data flow: a mesh file → [`io::load`] →
//! [`validate::validate`] → [`Mesh`] → solid queries ([`bvh::MeshBvh`]: inside, closest point;
//! [`section`]: exact plane sections and scanlines) → grids ([`grid::Grid3`]: voxels, SDF) →
//! implicit [`field::Field`]s → [`isosurface`] meshes or slices; [`gpu`] runs the same
//! fields as WGSL compute kernels.
//!
//! # Example
//!
//! A 2 mm cube through the whole path: written as STL and read back (what [`io::load`] does
//! with a file), validated, then queried through its BVH. Volume and section area are exact.
//!
//! ```
//! use geom::bvh::MeshBvh;
//! use geom::glam::Vec3;
//! use geom::io::{Format, LoadOptions, load_bytes, write_stl};
//! use geom::validate::{ValidateOptions, validate};
//! use geom::Mesh;
//! use std::path::Path;
//!
//! let stl = write_stl(&Mesh::cube(2.0)); // [0, 2]³ mm
//! let path = Path::new("cube.stl");
//! let mut mesh = load_bytes(&stl, Format::Stl, path, &LoadOptions::default()).unwrap();
//! let report = validate(&mut mesh, path, &ValidateOptions::default()).unwrap();
//! assert!(report.is_watertight());
//! assert_eq!(report.signed_volume, 8.0); // mm³
//!
//! let bvh = MeshBvh::new(mesh);
//! assert!(bvh.inside(Vec3::new(1.0, 1.0, 1.0)));
//! assert!(!bvh.inside(Vec3::new(2.5, 1.0, 1.0)));
//! assert_eq!(bvh.signed_distance(Vec3::new(1.0, 1.0, 0.5)), -0.5); // mm, negative inside
//! assert_eq!(bvh.section(1.0).area(), 4.0); // mm², the plane z = 1 mm
//! ```

pub mod bins;
pub mod budget;
pub mod bvh;
pub mod error;
pub mod field;
mod fsutil;
pub mod gpu;
pub mod grid;
pub mod infill;
pub mod io;
pub mod isosurface;
pub mod mesh;
pub mod overhang;
pub mod process;
pub mod rand;
pub mod raster;
pub mod render;
pub mod roots;
pub mod section;
pub mod validate;

pub use error::MeshError;
pub use glam;
pub use mesh::{Aabb, Mesh};
