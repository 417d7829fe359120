//! # octet — self-supporting octahedron/tetrahedron infill
//!
//! Planned: an octet lattice whose cavity wall thicknesses are optimised (BESO-like) on a coarse
//! hex FEM, printable with no supports.
//!
//! Built so far: nothing of the method; it waits for `fem`'s voxel elasticity.
