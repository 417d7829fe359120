//! glTF 2.0 (JSON + buffers, or GLB): every triangle primitive of every mesh instanced by the
//! default scene, with node transforms applied. Numbers are metres by the spec.

use crate::mesh::Mesh;
use glam::{Mat4, Vec3};
use std::path::Path;

pub(super) fn read(bytes: &[u8], path: &Path) -> Result<Mesh, String> {
    let gltf = gltf::Gltf::from_slice(bytes).map_err(|e| e.to_string())?;
    let mut buffers = Vec::new();
    for b in gltf.document.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => gltf.blob.clone().ok_or("GLB has no binary chunk")?,
            gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                return Err(
                    "embedded data: URIs are not supported; use .glb or an external .bin".into(),
                );
            }
            gltf::buffer::Source::Uri(uri) => {
                let p = path.parent().unwrap_or(Path::new(".")).join(uri);
                std::fs::read(&p).map_err(|e| format!("buffer {}: {e}", p.display()))?
            }
        };
        if data.len() < b.length() {
            return Err(format!(
                "buffer {} holds {} bytes, {} declared",
                b.index(),
                data.len(),
                b.length()
            ));
        }
        buffers.push(data);
    }
    let mut mesh = Mesh::default();
    let scene = gltf
        .document
        .default_scene()
        .or_else(|| gltf.document.scenes().next());
    match scene {
        Some(scene) => {
            for node in scene.nodes() {
                visit(&node, Mat4::IDENTITY, &buffers, &mut mesh, 0)?;
            }
        }
        // No scene: take each mesh once, untransformed.
        None => {
            for m in gltf.document.meshes() {
                add_mesh(&m, Mat4::IDENTITY, &buffers, &mut mesh)?;
            }
        }
    }
    Ok(mesh)
}

fn visit(
    node: &gltf::Node,
    parent: Mat4,
    buffers: &[Vec<u8>],
    out: &mut Mesh,
    depth: usize,
) -> Result<(), String> {
    if depth > 256 {
        return Err("node hierarchy deeper than 256 (a cycle?)".into());
    }
    let m = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
    if let Some(mesh) = node.mesh() {
        add_mesh(&mesh, m, buffers, out)?;
    }
    for c in node.children() {
        visit(&c, m, buffers, out, depth + 1)?;
    }
    Ok(())
}

fn add_mesh(mesh: &gltf::Mesh, m: Mat4, buffers: &[Vec<u8>], out: &mut Mesh) -> Result<(), String> {
    // A mirroring transform turns faces inside out: undo it.
    let mirrored = m.determinant() < 0.0;
    for prim in mesh.primitives() {
        if prim.mode() != gltf::mesh::Mode::Triangles {
            continue; // points, lines and strips carry no solid
        }
        let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d[..]));
        let pos: Vec<Vec3> = reader
            .read_positions()
            .ok_or("primitive without POSITION")?
            .map(|p| m.transform_point3(Vec3::from_array(p)))
            .collect();
        let idx: Vec<u32> = match reader.read_indices() {
            Some(i) => i.into_u32().collect(),
            None => (0..pos.len() as u32).collect(),
        };
        let mut part = super::mesh_from(pos, &idx)?;
        if mirrored {
            part.flip();
        }
        out.append(&part);
    }
    Ok(())
}
