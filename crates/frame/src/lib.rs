//! # frame — global-stiffness frames under unknown loads
//!
//! Planned: a beam frame inside the shape whose node positions and radii maximise the smallest
//! positive eigenvalue of its stiffness matrix, turned into a printable shell + struts solid.
//!
//! Built so far: nothing of the method; it waits for `fem`'s beam elements and eigen-solver.
