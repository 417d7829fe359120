//! # fem — finite elements for Trabecula's design loops
//!
//! Built: voxel linear elasticity on 8-node hexahedra ([`voxel`]), solved by matrix-free
//! conjugate gradients preconditioned with a geometric multigrid V-cycle ([`solver`]) over
//! matrix-free grid operators (the element in [`hex8`]); periodic homogenization
//! ([`homogenize`](mod@homogenize)); 3-D circular beams (Euler–Bernoulli or Timoshenko) with
//! analytic derivatives and frames solved sparsely ([`beam`]); the smallest positive
//! eigenpairs of free-floating stiffness matrices
//! (frames or voxels) by shift-invert Lanczos with rigid-mode deflation ([`eigen`]);
//! Frame3DD input files with shear-deformable general sections ([`frame3dd`]); and the judge
//! every method's "stronger than the simple alternative" goes through ([`judge`]): a printed
//! solid solved at the voxel its thinnest wall needs (incompatible-mode hexahedra, which do not
//! lock in bending) and again at twice it, each answer with its convergence figure, and an
//! unresolved wall said as such. Its method and limits are in its module docs.
//!
//! Load cases (supports, loads, materials by region) come from one JSON format ([`loadcase`]).
//! Units: mm, N, MPa.
//!
//! ## Example: the axial stiffness of a voxel bar
//!
//! A 6 × 2 × 2 mm bar of 1 mm voxels on symmetry rollers, pulled along x: the stress is
//! uniaxial, which trilinear voxels represent exactly, so [`solve`] gives the analytic axial
//! stiffness E·A/L and the lateral contraction −ν·σ·y/E to within the solver's tolerance.
//!
//! ```
//! use fem::{Material, SolveOptions, VoxelModel, solve};
//!
//! let (e, nu, f) = (1000.0, 0.3, 10.0); // MPa, –, N
//! let (l, a) = (6.0, 4.0); // mm, mm²
//! let mut m = VoxelModel::solid([6, 2, 2], 1.0, Material::new("bar", e, nu));
//! let [nx, ny, nz] = m.nodes();
//! for n in 0..nx * ny * nz {
//!     let [i, j, k] = m.node_ijk(n);
//!     // Rollers: x = 0 held in x, y = 0 in y, z = 0 in z.
//!     m.fix(n, [i == 0, j == 0, k == 0], [0.0; 3]);
//!     if i + 1 == nx {
//!         // F spread over the end face as a uniform traction (edge nodes ½, corners ¼).
//!         let w = |x: usize, n: usize| if x == 0 || x + 1 == n { 0.5 } else { 1.0 };
//!         m.add_force(n, [f * w(j, ny) * w(k, nz) / a, 0.0, 0.0]);
//!     }
//! }
//! let sol = solve(&m, &SolveOptions { tol: 1e-10, ..Default::default() })?;
//! let end = m.node(6, 2, 2);
//! let stiffness = f / sol.u[3 * end]; // N/mm
//! assert!((stiffness / (e * a / l) - 1.0).abs() < 1e-8, "{stiffness} N/mm");
//! let contraction = -nu * (f / a) * 2.0 / e; // u_y at y = 2 mm
//! assert!((sol.u[3 * end + 1] / contraction - 1.0).abs() < 1e-8);
//! # Ok::<(), fem::FemError>(())
//! ```

pub mod beam;
pub mod eigen;
pub mod frame3dd;
pub mod hex8;
pub mod homogenize;
pub mod judge;
pub mod loadcase;
mod operator;
pub mod solver;
pub mod sparse;
pub mod voxel;

pub use hex8::{Element, lame};
pub use homogenize::{Homogenized, homogenize};
pub use solver::{Preconditioner, SolveOptions, SolveStats};
pub use voxel::{FemError, Material, Prepared, Solution, VoxelModel, solve, solve_from};
