//! # frame — global-stiffness frames under unknown loads (Wang et al., JCGT 2016)
//!
//! Planned: a beam frame inside the shape whose node positions and radii maximise the smallest
//! positive eigenvalue of its stiffness matrix, turned into a printable shell + struts solid.
//!
//! Built so far: the initial frame's tetrahedralisation, [`delaunay`] (exact predicates,
//! near-linear time); the frame's beams are its edges. The sites' relaxation, the saddle-point
//! optimisation and the solid are not built yet.

pub mod delaunay;
