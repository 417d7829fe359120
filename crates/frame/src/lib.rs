//! # frame — global-stiffness frames under unknown loads (Wang et al., JCGT 2016)
//!
//! Planned: a beam frame inside the shape whose node positions and radii maximise the smallest
//! positive eigenvalue of its stiffness matrix, turned into a printable shell + struts solid.
//!
//! Built so far: the initial frame (§4.1, [`initial`]): sites relaxed by constrained CVT, their
//! [`delaunay`] tetrahedralisation (exact predicates, near-linear time) cut to the shape, its
//! edges as beams at their lower radius bound; and the frame's stiffness and smallest positive
//! eigenpair ([`stiffness`], through `fem`). The saddle-point optimisation, the topology
//! clean-up and the printed solid are not built yet.

pub mod cleanup;
pub mod delaunay;
pub mod evaluate;
pub mod infill;
pub mod initial;
pub mod optimize;
pub mod solid;
pub mod solid_fem;
pub mod stiffness;
