//! The errors of `geom`: each names the file (or the input) and the fault.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    #[error("{path}: cannot read the file: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: the file is empty")]
    Empty { path: PathBuf },
    #[error("{path}: unknown mesh format (expected .obj, .stl, .gltf, .glb or .3mf)")]
    UnknownFormat { path: PathBuf },
    #[error("{path}: not a valid {format} file: {reason}")]
    Parse {
        path: PathBuf,
        format: &'static str,
        reason: String,
    },
    #[error("{path}: the file holds no triangles")]
    NoTriangles { path: PathBuf },
    #[error("{path}: {count} vertices have non-finite coordinates (first: vertex {first})")]
    NonFinite {
        path: PathBuf,
        count: usize,
        first: usize,
    },
    #[error(
        "{path}: {count} degenerate faces (zero area or repeated vertex; first: face {first}); \
         they can be dropped safely (--repair)"
    )]
    Degenerate {
        path: PathBuf,
        count: usize,
        first: usize,
    },
    #[error(
        "{path}: {count} non-manifold edges (shared by more than two faces; first near {near_mm:?} mm)"
    )]
    NonManifold {
        path: PathBuf,
        count: usize,
        near_mm: [f32; 3],
    },
    #[error("{path}: the surface is open: {edges} boundary edges in {loops} holes, at {locations}")]
    Open {
        path: PathBuf,
        edges: usize,
        loops: usize,
        locations: String,
    },
    #[error(
        "{path}: inconsistent orientation: {count} edges are walked the same way by both of their \
         faces (first near {near_mm:?} mm)"
    )]
    InconsistentOrientation {
        path: PathBuf,
        count: usize,
        near_mm: [f32; 3],
    },
    #[error(
        "{path}: the mesh is inside out (signed volume {volume_mm3:.3} mm³); it can be flipped \
         safely (--repair)"
    )]
    InsideOut { path: PathBuf, volume_mm3: f64 },
    #[error("{path}: cannot write: {reason}")]
    Write { path: PathBuf, reason: String },
}
