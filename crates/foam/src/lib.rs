//! # foam — procedural Voronoi foams with controlled elasticity
//!
//! Planned (Martínez, Dumas, Lefebvre 2016): aperiodic open-cell foams evaluated per slice in
//! constant memory, density graded from a target Young's-modulus field, on WGSL with a CPU twin.
//!
//! Built so far: nothing of the method; the slicer's `--infill foam` arrives with it.
