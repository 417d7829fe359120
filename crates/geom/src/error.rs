//! The errors of `geom`: each names the file (or the input) and the fault.

use std::path::PathBuf;

/// Why a mesh could not be loaded, accepted or written. Every variant carries the `path`
/// of the file (or the name given to in-memory data), so the message says which input is
/// at fault; lengths are in mm.
#[derive(Debug, thiserror::Error)]
pub enum MeshError {
    /// The file could not be read from disk.
    #[error("{path}: cannot read the file: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        source: std::io::Error,
    },
    /// The file (or the data) has no bytes.
    #[error("{path}: the file is empty")]
    Empty {
        /// The file.
        path: PathBuf,
    },
    /// The extension names no format geom reads.
    #[error("{path}: unknown mesh format (expected .obj, .stl, .gltf, .glb or .3mf)")]
    UnknownFormat {
        /// The file.
        path: PathBuf,
    },
    /// The bytes could not be read as their format (malformed, or more triangles than geom
    /// accepts); the reader's diagnosis is in `reason`.
    #[error("{path}: not a valid {format} file: {reason}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// The format it was read as: `OBJ`, `STL`, `glTF` or `3MF`.
        format: &'static str,
        /// What is wrong, and where.
        reason: String,
    },
    /// The file parsed but holds no triangles.
    #[error("{path}: the file holds no triangles")]
    NoTriangles {
        /// The file.
        path: PathBuf,
    },
    /// Vertices with NaN or infinite coordinates.
    #[error("{path}: {count} vertices have non-finite coordinates (first: vertex {first})")]
    NonFinite {
        /// The file.
        path: PathBuf,
        /// How many vertices.
        count: usize,
        /// The index of the first one.
        first: usize,
    },
    /// Faces of zero area or with a repeated vertex (repairable: dropped under
    /// [`ValidateOptions::repair`](crate::validate::ValidateOptions::repair)).
    #[error(
        "{path}: {count} degenerate faces (zero area or repeated vertex; first: face {first}); \
         they can be dropped safely (--repair)"
    )]
    Degenerate {
        /// The file.
        path: PathBuf,
        /// How many faces.
        count: usize,
        /// The index of the first one.
        first: usize,
    },
    /// Edges shared by more than two faces.
    #[error(
        "{path}: {count} non-manifold edges (shared by more than two faces; first near {near_mm:?} mm)"
    )]
    NonManifold {
        /// The file.
        path: PathBuf,
        /// How many edges.
        count: usize,
        /// The midpoint of the first one, mm.
        near_mm: [f32; 3],
    },
    /// Edges used by one face only: the surface has holes.
    #[error("{path}: the surface is open: {edges} boundary edges in {loops} holes, at {locations}")]
    Open {
        /// The file.
        path: PathBuf,
        /// How many boundary edges.
        edges: usize,
        /// How many holes (connected loops of boundary edges).
        loops: usize,
        /// The centres of the first holes' boxes, in mm, as text (at most 8, then a count).
        locations: String,
    },
    /// Edges walked the same way by both of their faces: the faces disagree on which side
    /// is out.
    #[error(
        "{path}: inconsistent orientation: {count} edges are walked the same way by both of their \
         faces (first near {near_mm:?} mm)"
    )]
    InconsistentOrientation {
        /// The file.
        path: PathBuf,
        /// How many edges.
        count: usize,
        /// The midpoint of the first one, mm.
        near_mm: [f32; 3],
    },
    /// The closed mesh has a negative (or zero) signed volume: its normals point inwards
    /// (repairable: flipped under
    /// [`ValidateOptions::repair`](crate::validate::ValidateOptions::repair)).
    #[error(
        "{path}: the mesh is inside out (signed volume {volume_mm3:.3} mm³); it can be flipped \
         safely (--repair)"
    )]
    InsideOut {
        /// The file.
        path: PathBuf,
        /// The signed volume, mm³.
        volume_mm3: f64,
    },
    /// A mesh could not be written (unknown extension, encoding or file-system failure).
    #[error("{path}: cannot write: {reason}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What failed.
        reason: String,
    },
}
