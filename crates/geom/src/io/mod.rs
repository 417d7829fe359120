//! Mesh files in and out: OBJ, STL (binary and ASCII), glTF/GLB and 3MF, all in millimetres.
//!
//! Loading returns the raw triangles, welded; [`crate::validate`] then says what is wrong with
//! them. Every loader turns malformed bytes into a [`MeshError`], never a panic: the readers
//! check what they read, and [`load_bytes`] contains any panic that would still escape one as
//! an error naming the file. No declared count is trusted for an allocation, and no loader
//! returns more than 2²⁸ triangles (`MAX_TRIANGLES`).

mod gltf_in;
mod obj;
mod stl;
mod threemf;
mod xml;

use crate::error::MeshError;
use crate::mesh::Mesh;
use std::path::Path;

pub use obj::write_obj;
pub use stl::write_stl;
pub use threemf::write_3mf;

/// The most triangles a loader returns (the 3MF and glTF readers bound their vertices by it
/// too). A file's size bounds what STL and OBJ can hold, but 3MF components and glTF node
/// instancing multiply a mesh: a small file could otherwise ask for billions of triangles.
/// Larger models are refused with an error, before their triangles are made.
const MAX_TRIANGLES: usize = 1 << 28;

/// The largest input file read, bytes: 16 GiB (a binary STL of `MAX_TRIANGLES` is 13.4 GB).
pub const MAX_FILE_BYTES: u64 = 16 << 30;

/// Reads a whole input file of at most `max` bytes, refusing anything but a regular file
/// first: a path that names `/dev/zero`, a FIFO or a directory (a mesh's, a glTF buffer's,
/// a field's data) would otherwise read forever or fill the memory.
pub fn read_file(path: &Path, max: u64) -> std::io::Result<Vec<u8>> {
    let meta = std::fs::metadata(path)?;
    if !meta.is_file() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "not a regular file",
        ));
    }
    let too_large = |n: u64| {
        std::io::Error::new(
            std::io::ErrorKind::FileTooLarge,
            format!("{n} bytes or more, more than the {max} read"),
        )
    };
    if meta.len() > max {
        return Err(too_large(meta.len()));
    }
    // Bounded as it is read too: a file may grow meanwhile, or report no length.
    let mut bytes = Vec::with_capacity(meta.len() as usize);
    std::io::Read::read_to_end(
        &mut std::io::Read::take(std::fs::File::open(path)?, max.saturating_add(1)),
        &mut bytes,
    )?;
    if bytes.len() as u64 > max {
        return Err(too_large(bytes.len() as u64));
    }
    Ok(bytes)
}

/// Mesh file formats.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Format {
    /// Wavefront OBJ (`.obj`), taken as mm.
    Obj,
    /// STL, binary or ASCII (`.stl`), taken as mm.
    Stl,
    /// glTF 2.0, JSON or binary (`.gltf`, `.glb`), in metres by its spec.
    Gltf,
    /// 3MF (`.3mf`), in the unit its root model declares (mm by default).
    ThreeMf,
}

impl Format {
    /// The format a file name says, by its extension.
    fn from_path(path: &Path) -> Option<Format> {
        let ext = path.extension()?.to_str()?.to_ascii_lowercase();
        Some(match ext.as_str() {
            "obj" => Format::Obj,
            "stl" => Format::Stl,
            "gltf" | "glb" => Format::Gltf,
            "3mf" => Format::ThreeMf,
            _ => return None,
        })
    }

    fn name(self) -> &'static str {
        match self {
            Format::Obj => "OBJ",
            Format::Stl => "STL",
            Format::Gltf => "glTF",
            Format::ThreeMf => "3MF",
        }
    }
}

/// Length units a file's numbers may be in.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Units {
    /// µm, 0.001 mm.
    Micron,
    /// mm.
    Millimetre,
    /// cm, 10 mm.
    Centimetre,
    /// m, 1000 mm.
    Metre,
    /// in, 25.4 mm.
    Inch,
    /// ft, 304.8 mm.
    Foot,
}

impl Units {
    /// Millimetres per unit.
    fn to_mm(self) -> f64 {
        match self {
            Units::Micron => 1e-3,
            Units::Millimetre => 1.0,
            Units::Centimetre => 10.0,
            Units::Metre => 1000.0,
            Units::Inch => 25.4,
            Units::Foot => 304.8,
        }
    }

    /// Parses `mm`, `cm`, `m`, `in`/`inch`, `ft`, `um`/`micron` (also 3MF's unit names).
    pub fn parse(s: &str) -> Option<Units> {
        Some(match s.to_ascii_lowercase().as_str() {
            "um" | "micron" | "µm" => Units::Micron,
            "mm" | "millimeter" | "millimetre" => Units::Millimetre,
            "cm" | "centimeter" | "centimetre" => Units::Centimetre,
            "m" | "meter" | "metre" => Units::Metre,
            "in" | "inch" => Units::Inch,
            "ft" | "foot" => Units::Foot,
            _ => return None,
        })
    }
}

/// How to read a file.
#[derive(Clone, Copy, Debug, Default)]
pub struct LoadOptions {
    /// Override the units the file's numbers are in. `None`: the format's own rule
    /// (OBJ and STL are taken as mm, glTF is metres by its spec, 3MF says its unit).
    pub units: Option<Units>,
}

/// Reads a mesh file (format from the extension), converts it to millimetres and welds
/// coincident vertices. The result is not validated yet: see [`crate::validate`].
pub fn load(path: &Path, opts: &LoadOptions) -> Result<Mesh, MeshError> {
    let format =
        Format::from_path(path).ok_or_else(|| MeshError::UnknownFormat { path: path.into() })?;
    let bytes = read_file(path, MAX_FILE_BYTES).map_err(|source| MeshError::Io {
        path: path.into(),
        source,
    })?;
    load_bytes(&bytes, format, path, opts)
}

/// Reads a mesh from memory. `path` names the data in errors, and is where glTF looks for
/// external buffers.
pub fn load_bytes(
    bytes: &[u8],
    format: Format,
    path: &Path,
    opts: &LoadOptions,
) -> Result<Mesh, MeshError> {
    if bytes.is_empty() {
        return Err(MeshError::Empty { path: path.into() });
    }
    let fail = |reason: String| MeshError::Parse {
        path: path.into(),
        format: format.name(),
        reason,
    };
    // The readers check what they read so as not to panic (glTF's in particular checks every
    // index and byte range before reading, because the `gltf` crate's own readers panic on
    // malformed files). Should a panic still escape one of them or a library below it, it is
    // caught here and becomes an error naming the file: a last resort, since the process-wide
    // panic hook (which this library leaves alone) will already have printed its message.
    let read = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| match format {
        Format::Obj => obj::read(bytes).map(|m| (m, Units::Millimetre)),
        Format::Stl => stl::read(bytes).map(|m| (m, Units::Millimetre)),
        Format::Gltf => gltf_in::read(bytes, path).map(|m| (m, Units::Metre)),
        Format::ThreeMf => threemf::read(bytes),
    }));
    let (mut mesh, native) = match read {
        Ok(r) => r.map_err(fail)?,
        Err(payload) => {
            let what = payload
                .downcast_ref::<&str>()
                .map(|s| s.to_string())
                .or_else(|| payload.downcast_ref::<String>().cloned())
                .unwrap_or_default();
            return Err(fail(format!(
                "internal error: the {} reader panicked ({what}); the file was refused",
                format.name()
            )));
        }
    };
    if mesh.triangles.len() > MAX_TRIANGLES {
        return Err(fail(format!(
            "{} triangles, more than the {MAX_TRIANGLES} this library accepts",
            mesh.triangles.len()
        )));
    }
    if mesh.triangles.is_empty() {
        return Err(MeshError::NoTriangles { path: path.into() });
    }
    let scale = opts.units.unwrap_or(native).to_mm();
    if scale != 1.0 {
        mesh.scale(scale);
    }
    mesh.weld();
    Ok(mesh)
}

/// Writes a mesh; the format follows the extension (`.stl` binary, `.obj`, `.3mf`).
pub fn save(mesh: &Mesh, path: &Path) -> Result<(), MeshError> {
    let werr = |reason: String| MeshError::Write {
        path: path.into(),
        reason,
    };
    let bytes = match Format::from_path(path) {
        Some(Format::Stl) => write_stl(mesh),
        Some(Format::Obj) => write_obj(mesh),
        Some(Format::ThreeMf) => write_3mf(mesh).map_err(werr)?,
        _ => return Err(werr("unknown extension: use .stl, .obj or .3mf".into())),
    };
    crate::fsutil::write_atomic(path, &bytes).map_err(|e| werr(e.to_string()))
}

/// Builds a mesh from flat position and index lists, checking every index.
pub(crate) fn mesh_from(positions: Vec<glam::Vec3>, indices: &[u32]) -> Result<Mesh, String> {
    if !indices.len().is_multiple_of(3) {
        return Err(format!(
            "{} indices is not a whole number of triangles",
            indices.len()
        ));
    }
    let n = positions.len() as u32;
    if let Some(bad) = indices.iter().find(|&&i| i >= n) {
        return Err(format!("vertex index {bad} out of range ({n} vertices)"));
    }
    let triangles = indices
        .chunks_exact(3)
        .map(|c| [c[0], c[1], c[2]])
        .collect();
    Ok(Mesh::new(positions, triangles))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tests_support::cube;

    #[test]
    fn ascii_stl_and_unit_override() {
        let m = cube(2.0);
        let mut s = String::from("solid cube\n");
        for t in 0..m.triangles.len() {
            s.push_str(" facet normal 0 0 0\n  outer loop\n");
            for v in m.corners(t) {
                s.push_str(&format!("   vertex {} {} {}\n", v.x, v.y, v.z));
            }
            s.push_str("  endloop\n endfacet\n");
        }
        s.push_str("endsolid cube\n");
        let p = Path::new("cube.stl");
        let mm = load_bytes(s.as_bytes(), Format::Stl, p, &LoadOptions::default()).unwrap();
        assert_eq!(mm.positions.len(), 8); // welded
        assert!((mm.signed_volume() - 8.0).abs() < 1e-12);
        let inch = load_bytes(
            s.as_bytes(),
            Format::Stl,
            p,
            &LoadOptions {
                units: Some(Units::Inch),
            },
        )
        .unwrap();
        assert!((inch.signed_volume() - 8.0 * 25.4f64.powi(3)).abs() < 1e-6 * inch.signed_volume());
        // Binary round trip.
        let back = load_bytes(&write_stl(&mm), Format::Stl, p, &LoadOptions::default()).unwrap();
        assert_eq!(back, mm);
    }
}
