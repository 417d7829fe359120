//! # fem — finite elements for Trabecula's design loops
//!
//! Built: voxel linear elasticity on 8-node hexahedra ([`voxel`]), solved by matrix-free
//! conjugate gradients preconditioned with a geometric multigrid V-cycle ([`solver`]) over the
//! operators of [`operator`] (the element in [`hex8`]); periodic homogenization
//! ([`homogenize`]); 3-D circular beams (Euler–Bernoulli or Timoshenko) with analytic
//! derivatives and frames solved
//! sparsely ([`beam`]); the smallest positive eigenpairs of free-floating stiffness matrices
//! (frames or voxels) by shift-invert Lanczos with rigid-mode deflation ([`eigen`]);
//! Frame3DD input files with shear-deformable general sections ([`frame3dd`]).
//!
//! Load cases (supports, loads, materials by region) come from one JSON format ([`loadcase`]).

pub mod beam;
pub mod eigen;
pub mod frame3dd;
pub mod hex8;
pub mod homogenize;
pub mod loadcase;
pub mod operator;
pub mod solver;
pub mod sparse;
pub mod voxel;

pub use hex8::lame;
pub use homogenize::{Homogenized, homogenize};
pub use solver::{Preconditioner, SolveOptions, SolveStats};
pub use voxel::{FemError, Material, Solution, VoxelModel, solve};
