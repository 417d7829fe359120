//! Wavefront OBJ through tobj: positions only, polygons triangulated, all objects merged.

use crate::mesh::Mesh;
use std::fmt::Write;

pub(super) fn read(bytes: &[u8]) -> Result<Mesh, String> {
    let opts = tobj::LoadOptions {
        triangulate: true,
        single_index: false,
        ..Default::default()
    };
    let (models, _) = tobj::load_obj_buf(&mut std::io::Cursor::new(bytes), &opts, |_| {
        Err(tobj::LoadError::OpenFileFailed) // materials are irrelevant to geometry
    })
    .map_err(|e| e.to_string())?;
    let mut mesh = Mesh::default();
    for m in &models {
        let p = &m.mesh.positions;
        if p.len() % 3 != 0 {
            return Err(format!("object {:?}: malformed vertex list", m.name));
        }
        let pos = p
            .chunks_exact(3)
            .map(|c| glam::Vec3::new(c[0], c[1], c[2]))
            .collect();
        mesh.append(
            &super::mesh_from(pos, &m.mesh.indices)
                .map_err(|e| format!("object {:?}: {e}", m.name))?,
        );
    }
    Ok(mesh)
}

/// OBJ text; `{:?}` prints the shortest digits that read back to the same f32.
pub fn write_obj(mesh: &Mesh) -> Vec<u8> {
    let mut s = String::with_capacity(40 * (mesh.positions.len() + mesh.triangles.len()));
    s.push_str("# Trabecula OBJ, units: mm\n");
    for p in &mesh.positions {
        let _ = writeln!(s, "v {:?} {:?} {:?}", p.x, p.y, p.z);
    }
    for [a, b, c] in &mesh.triangles {
        let _ = writeln!(s, "f {} {} {}", a + 1, b + 1, c + 1);
    }
    s.into_bytes()
}
