//! # frame — global-stiffness frames under unknown loads (Wang et al., JCGT 2016)
//!
//! A beam frame inside the shape whose node positions and radii maximise the smallest positive
//! eigenvalue λ*_min of its stiffness, turned into a printable shell + struts solid. The data
//! flow, one module per stage:
//!
//! - [`initial`] (§4.1): sites relaxed by constrained CVT, their [`delaunay`]
//!   tetrahedralisation (exact predicates, near-linear time) cut to the shape, its edges as
//!   beams at their lower radius bound;
//! - [`stiffness`] (§3.2–3.3): K(V, r) through `fem::beam` and its smallest positive eigenpair;
//! - [`optimize`] (§4.2, Algorithm 1): the saddle-point iteration with MMA inner steps, the
//!   volume budget (eq. 6), radius bounds and the shape barrier; [`cleanup`]: short struts
//!   merged, idle thin struts dropped;
//! - [`shell`] (§4.3, eq. 6): the shell's thickness ζ over S from the surface beams, and the
//!   area each surface beam stands for, from one map;
//! - [`solid`] (§4.3): H = H_S ∪ H_I as a `geom::Field` with its WGSL kernel;
//! - [`evaluate`] (§5, Table 1): random equilibrated loads on the frame, against the uniform
//!   frame of the same volume; [`solid_fem`] (Table 2, Fig. 5): the printed solid against a
//!   uniformly hollowed part of the same volume in voxel FEM;
//! - [`infill`]: all of it as the slicer's `--infill frame`, with `report.json`,
//!   `history.csv` and the deformation pictures.

pub mod cleanup;
pub mod delaunay;
pub mod evaluate;
pub mod infill;
pub mod initial;
pub mod optimize;
pub mod shell;
pub mod solid;
pub mod solid_fem;
pub mod stiffness;
