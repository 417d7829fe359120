//! glTF 2.0 (JSON + buffers, or GLB): every triangle primitive of every mesh instanced by the
//! default scene, with node transforms applied. Numbers are metres by the spec.
//!
//! The `gltf` crate is used for its JSON schema only (`gltf::json`): its validation and its
//! accessor readers index arrays with unchecked indices and panic on malformed files (a
//! POSITION accessor index out of range, an index accessor of float type, a stride shorter
//! than an element, ...). So this module splits the GLB container itself, checks every index
//! it follows, and reads the POSITION and index accessors itself, each byte range checked
//! against its buffer view and buffer first. Nothing from the file is trusted as an array
//! index or an allocation size before it is checked; the work is bounded by the file's size
//! and by [`super::MAX_TRIANGLES`].

use crate::mesh::Mesh;
use glam::{DMat4, DQuat, DVec3};
use gltf::json;
use json::accessor::{ComponentType, Type};
use json::mesh::{Mode, Semantic};
use json::validation::Checked;
use std::path::Path;

/// Extensions a file may require that do not change the geometry we read: materials,
/// textures, lights and metadata. Anything else required (Draco or meshopt compression,
/// quantized positions, GPU instancing, ...) is refused, as glTF requires of a loader that
/// does not implement it.
const NEUTRAL_EXTENSION_PREFIXES: &[&str] = &[
    "KHR_materials_",
    "KHR_texture_",
    "EXT_texture_",
    "MSFT_texture_",
    "KHR_lights_punctual",
    "KHR_xmp",
];

pub(super) fn read(bytes: &[u8], path: &Path) -> Result<Mesh, String> {
    let (json_bytes, bin) = split_glb(bytes)?;
    let root: json::Root =
        json::deserialize::from_slice(json_bytes).map_err(|e| format!("JSON: {e}"))?;
    for ext in &root.extensions_required {
        if !NEUTRAL_EXTENSION_PREFIXES
            .iter()
            .any(|p| ext.starts_with(p))
        {
            return Err(format!(
                "the file requires the extension {ext}, which this reader does not support"
            ));
        }
    }
    let mut buffers = Vec::with_capacity(root.buffers.len());
    for (i, b) in root.buffers.iter().enumerate() {
        let declared = b.byte_length.0;
        let data: Vec<u8> = match b.uri.as_deref() {
            None => match (i, bin) {
                (0, Some(bin)) => bin.to_vec(),
                _ => {
                    return Err(format!(
                        "buffer {i} has no uri and there is no GLB binary chunk"
                    ));
                }
            },
            Some(uri) if uri.starts_with("data:") => {
                return Err(
                    "embedded data: URIs are not supported; use .glb or an external .bin".into(),
                );
            }
            Some(uri) => {
                let p = path.parent().unwrap_or(Path::new(".")).join(uri);
                super::read_file(&p, super::MAX_FILE_BYTES)
                    .map_err(|e| format!("buffer {i} ({}): {e}", p.display()))?
            }
        };
        if (data.len() as u64) < declared {
            return Err(format!(
                "buffer {i} holds {} bytes, {declared} declared",
                data.len()
            ));
        }
        // Views must lie within the declared length.
        let mut data = data;
        data.truncate(declared as usize);
        buffers.push(data);
    }
    let doc = Doc {
        root: &root,
        buffers: &buffers,
    };
    let mut mesh = Mesh::default();
    let scene = match root.scene {
        Some(s) => Some(
            root.scenes
                .get(s.value())
                .ok_or_else(|| format!("scene {} does not exist", s.value()))?,
        ),
        None => root.scenes.first(),
    };
    match scene {
        Some(scene) => {
            // The node hierarchy must be a forest: each node is reached at most once, which
            // also rules out cycles and exponential re-instancing.
            let mut seen = vec![false; root.nodes.len()];
            let mut stack: Vec<(u32, DMat4)> = scene
                .nodes
                .iter()
                .rev()
                .map(|n| (n.value() as u32, DMat4::IDENTITY))
                .collect();
            while let Some((n, parent)) = stack.pop() {
                let node = root
                    .nodes
                    .get(n as usize)
                    .ok_or_else(|| format!("node {n} does not exist"))?;
                if std::mem::replace(&mut seen[n as usize], true) {
                    return Err(format!(
                        "node {n} is reached twice: the node hierarchy must be a tree"
                    ));
                }
                let m = parent * node_matrix(node);
                if let Some(mi) = node.mesh {
                    doc.add_mesh(mi.value(), m, &mut mesh)
                        .map_err(|e| format!("node {n}: {e}"))?;
                }
                for c in node.children.iter().flatten().rev() {
                    stack.push((c.value() as u32, m));
                }
            }
        }
        // No scene: take each mesh once, untransformed.
        None => {
            for i in 0..root.meshes.len() {
                doc.add_mesh(i, DMat4::IDENTITY, &mut mesh)?;
            }
        }
    }
    Ok(mesh)
}

/// Splits a GLB into its JSON and BIN chunks (or passes JSON text through), checking every
/// length against the data.
fn split_glb(bytes: &[u8]) -> Result<(&[u8], Option<&[u8]>), String> {
    if !bytes.starts_with(b"glTF") {
        return Ok((bytes, None));
    }
    let u32_at = |i: usize| -> Option<u32> {
        Some(u32::from_le_bytes(bytes.get(i..i + 4)?.try_into().ok()?))
    };
    let (Some(version), Some(length)) = (u32_at(4), u32_at(8)) else {
        return Err("GLB header truncated".into());
    };
    if version != 2 {
        return Err(format!("GLB version {version}; only glTF 2.0 is read"));
    }
    let length = length as usize;
    // The spec: `length` is the total length of the GLB, header and chunks.
    if length != bytes.len() || length < 20 {
        let why = if length > bytes.len() {
            "truncated"
        } else if length < 20 {
            "too short for a header and a chunk"
        } else {
            "bytes past its stated end (a GLB's length is the file's)"
        };
        return Err(format!(
            "GLB header says {length} bytes, the file has {}: {why}",
            bytes.len()
        ));
    }
    let body = &bytes[..length];
    type Chunk<'b> = Option<(&'b [u8], [u8; 4])>;
    let chunk = |at: usize| -> Result<Chunk, String> {
        if at == body.len() {
            return Ok(None);
        }
        let head = body
            .get(at..at + 8)
            .ok_or_else(|| format!("GLB chunk header at byte {at} truncated"))?;
        let len = u32::from_le_bytes([head[0], head[1], head[2], head[3]]) as usize;
        let ty = [head[4], head[5], head[6], head[7]];
        let data = at
            .checked_add(8 + len)
            .and_then(|end| body.get(at + 8..end))
            .ok_or_else(|| format!("GLB chunk at byte {at} says {len} bytes, past the end"))?;
        Ok(Some((data, ty)))
    };
    let (json, ty) = chunk(12)?.ok_or("GLB without a JSON chunk")?;
    if &ty != b"JSON" {
        return Err("the first GLB chunk is not JSON".into());
    }
    let next = 12 + 8 + json.len();
    let bin = match chunk(next)? {
        Some((data, ty)) if &ty == b"BIN\0" => Some(data),
        _ => None, // chunks of unknown types are to be ignored
    };
    Ok((json, bin))
}

/// A node's local matrix: `matrix`, or translation · rotation · scale.
fn node_matrix(node: &json::Node) -> DMat4 {
    if let Some(m) = node.matrix {
        return DMat4::from_cols_array(&m.map(f64::from));
    }
    let t = node
        .translation
        .map_or(DVec3::ZERO, |t| DVec3::from_array(t.map(f64::from)));
    let s = node
        .scale
        .map_or(DVec3::ONE, |s| DVec3::from_array(s.map(f64::from)));
    let r = node.rotation.map_or(DQuat::IDENTITY, |r| {
        let q = DQuat::from_array(r.0.map(f64::from));
        // The spec wants a unit quaternion; a non-unit one would also scale.
        if q.length() > 0.0 && q.is_finite() {
            q.normalize()
        } else {
            DQuat::IDENTITY
        }
    });
    DMat4::from_scale_rotation_translation(s, r, t)
}

struct Doc<'d> {
    root: &'d json::Root,
    buffers: &'d [Vec<u8>],
}

/// An accessor's elements: `count` elements of `size` bytes, `stride` apart, from `data`.
struct Elements<'d> {
    data: &'d [u8],
    stride: usize,
    count: usize,
}

impl Elements<'_> {
    fn get(&self, i: usize) -> &[u8] {
        // In range by construction (`accessor_elements` checked the last element's end).
        &self.data[i * self.stride..]
    }
}

fn component_size(c: ComponentType) -> usize {
    match c {
        ComponentType::I8 | ComponentType::U8 => 1,
        ComponentType::I16 | ComponentType::U16 => 2,
        ComponentType::U32 | ComponentType::F32 => 4,
    }
}

impl<'d> Doc<'d> {
    fn add_mesh(&self, index: usize, m: DMat4, out: &mut Mesh) -> Result<(), String> {
        let mesh = self
            .root
            .meshes
            .get(index)
            .ok_or_else(|| format!("mesh {index} does not exist"))?;
        // A mirroring transform turns faces inside out: undo it.
        let mirrored = m.determinant() < 0.0;
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            let at = |e: String| format!("mesh {index}, primitive {pi}: {e}");
            let mode = match prim.mode {
                Checked::Valid(m) => m,
                Checked::Invalid => return Err(at("invalid mode".into())),
            };
            if matches!(
                mode,
                Mode::Points | Mode::Lines | Mode::LineLoop | Mode::LineStrip
            ) {
                continue; // points and lines carry no solid
            }
            let pos_acc = prim
                .attributes
                .get(&Checked::Valid(Semantic::Positions))
                .ok_or_else(|| at("no POSITION attribute".into()))?;
            let pos = self
                .positions(pos_acc.value())
                .map_err(|e| at(format!("POSITION: {e}")))?;
            let idx: Vec<u32> = match prim.indices {
                Some(i) => self
                    .indices(i.value())
                    .map_err(|e| at(format!("indices: {e}")))?,
                None => (0..pos.len() as u32).collect(),
            };
            let tris = triangulate(mode, &idx).map_err(at)?;
            let new_total = out.triangles.len() as u64 + tris.len() as u64 / 3;
            let new_verts = out.positions.len() as u64 + pos.len() as u64;
            let max = super::MAX_TRIANGLES as u64;
            if new_total > max || new_verts > max {
                return Err(at(format!(
                    "the scene expands to more than {max} triangles or vertices, the most this \
                     reader accepts"
                )));
            }
            let pos = pos
                .into_iter()
                .map(|p| m.transform_point3(p).as_vec3())
                .collect();
            let mut part = super::mesh_from(pos, &tris).map_err(at)?;
            if mirrored {
                part.flip();
            }
            out.append(&part);
        }
        Ok(())
    }

    /// The checked element layout of accessor `index`, whose elements must be `size` bytes.
    fn elements(&self, index: usize, size: usize) -> Result<Elements<'d>, String> {
        let acc = self
            .root
            .accessors
            .get(index)
            .ok_or_else(|| format!("accessor {index} does not exist"))?;
        let count = acc.count.0;
        if count == 0 {
            return Err(format!("accessor {index} has count 0"));
        }
        let view_index = acc.buffer_view.ok_or_else(|| {
            format!("accessor {index} has no bufferView (all-zero data carries no solid)")
        })?;
        let (view, stride) = self.view(view_index.value(), size)?;
        let offset = acc.byte_offset.map_or(0, |o| o.0);
        // The last element must end inside the view.
        let end = (count - 1)
            .checked_mul(stride as u64)
            .and_then(|x| x.checked_add(offset))
            .and_then(|x| x.checked_add(size as u64));
        match end {
            Some(end) if end <= view.len() as u64 => Ok(Elements {
                data: &view[offset as usize..end as usize],
                stride,
                count: count as usize,
            }),
            _ => Err(format!(
                "accessor {index}: {count} elements of {size} bytes, stride {stride}, from byte \
                 {offset}, overrun its buffer view of {} bytes",
                view.len()
            )),
        }
    }

    /// The bytes of buffer view `index` and its stride for elements of `size` bytes.
    fn view(&self, index: usize, size: usize) -> Result<(&'d [u8], usize), String> {
        let view = self
            .root
            .buffer_views
            .get(index)
            .ok_or_else(|| format!("buffer view {index} does not exist"))?;
        let buffer = self.buffers.get(view.buffer.value()).ok_or_else(|| {
            format!(
                "buffer view {index}: buffer {} does not exist",
                view.buffer.value()
            )
        })?;
        let start = view.byte_offset.map_or(0, |o| o.0);
        let len = view.byte_length.0;
        let data = start
            .checked_add(len)
            .filter(|&end| end <= buffer.len() as u64)
            .map(|end| &buffer[start as usize..end as usize])
            .ok_or_else(|| {
                format!(
                    "buffer view {index} (bytes {start}..+{len}) overruns buffer {} of {} bytes",
                    view.buffer.value(),
                    buffer.len()
                )
            })?;
        let stride = match view.byte_stride {
            Some(s) if s.0 != 0 => s.0,
            _ => size,
        };
        if stride < size {
            return Err(format!(
                "buffer view {index}: stride {stride} is shorter than an element ({size} bytes)"
            ));
        }
        Ok((data, stride))
    }

    fn check_type(
        &self,
        index: usize,
        want: &[ComponentType],
        dims: Type,
    ) -> Result<ComponentType, String> {
        let acc = self
            .root
            .accessors
            .get(index)
            .ok_or_else(|| format!("accessor {index} does not exist"))?;
        let ct = match acc.component_type {
            Checked::Valid(c) => c.0,
            Checked::Invalid => return Err(format!("accessor {index}: invalid componentType")),
        };
        if !want.contains(&ct) {
            return Err(format!(
                "accessor {index} has component type {ct:?} ({}); expected one of {want:?}",
                ct.as_gl_enum()
            ));
        }
        match acc.type_ {
            Checked::Valid(t) if t == dims => Ok(ct),
            Checked::Valid(t) => Err(format!(
                "accessor {index} has type {t:?}; expected {dims:?}"
            )),
            Checked::Invalid => Err(format!("accessor {index}: invalid type")),
        }
    }

    /// POSITION: float VEC3 (sparse substitutions applied).
    fn positions(&self, index: usize) -> Result<Vec<DVec3>, String> {
        self.check_type(index, &[ComponentType::F32], Type::Vec3)?;
        let el = self.elements(index, 12)?;
        let read = |b: &[u8]| {
            let f = |k: usize| f32::from_le_bytes([b[k], b[k + 1], b[k + 2], b[k + 3]]) as f64;
            DVec3::new(f(0), f(4), f(8))
        };
        let mut out: Vec<DVec3> = (0..el.count).map(|i| read(el.get(i))).collect();
        if let Some(sparse) = self.sparse(index, 12)? {
            for (i, v) in sparse {
                out[i] = read(v);
            }
        }
        Ok(out)
    }

    /// Indices: unsigned byte, short or int SCALAR (sparse substitutions applied).
    fn indices(&self, index: usize) -> Result<Vec<u32>, String> {
        let ct = self.check_type(
            index,
            &[ComponentType::U8, ComponentType::U16, ComponentType::U32],
            Type::Scalar,
        )?;
        let size = component_size(ct);
        let el = self.elements(index, size)?;
        let read = |b: &[u8]| match size {
            1 => b[0] as u32,
            2 => u16::from_le_bytes([b[0], b[1]]) as u32,
            _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]),
        };
        let mut out: Vec<u32> = (0..el.count).map(|i| read(el.get(i))).collect();
        if let Some(sparse) = self.sparse(index, size)? {
            for (i, v) in sparse {
                out[i] = read(v);
            }
        }
        Ok(out)
    }

    /// A sparse accessor's (element index, value bytes) pairs, each index checked.
    fn sparse(&self, index: usize, size: usize) -> Result<Option<Sparse<'d>>, String> {
        let acc = self
            .root
            .accessors
            .get(index)
            .ok_or_else(|| format!("accessor {index} does not exist"))?;
        let Some(sp) = acc.sparse.as_ref() else {
            return Ok(None);
        };
        let n = sp.count.0;
        if n == 0 || n > acc.count.0 {
            return Err(format!(
                "accessor {index}: sparse count {n} (of {})",
                acc.count.0
            ));
        }
        let ict = match sp.indices.component_type {
            Checked::Valid(c)
                if matches!(
                    c.0,
                    ComponentType::U8 | ComponentType::U16 | ComponentType::U32
                ) =>
            {
                c.0
            }
            _ => return Err(format!("accessor {index}: invalid sparse index type")),
        };
        let isize_ = component_size(ict);
        let range = |view: usize, offset: u64, size: usize| -> Result<&'d [u8], String> {
            // Sparse data is tightly packed, whatever the view's stride.
            let (data, _) = self.view(view, size)?;
            let end = n
                .checked_mul(size as u64)
                .and_then(|x| x.checked_add(offset))
                .filter(|&e| e <= data.len() as u64)
                .ok_or_else(|| {
                    format!("accessor {index}: sparse data overruns buffer view {view}")
                })?;
            Ok(&data[offset as usize..end as usize])
        };
        let ib = range(
            sp.indices.buffer_view.value(),
            sp.indices.byte_offset.0,
            isize_,
        )?;
        let vb = range(sp.values.buffer_view.value(), sp.values.byte_offset.0, size)?;
        let mut out = Vec::with_capacity(n as usize);
        for k in 0..n as usize {
            let b = &ib[k * isize_..];
            let i = match isize_ {
                1 => b[0] as u64,
                2 => u16::from_le_bytes([b[0], b[1]]) as u64,
                _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as u64,
            };
            if i >= acc.count.0 {
                return Err(format!(
                    "accessor {index}: sparse index {i} out of range ({} elements)",
                    acc.count.0
                ));
            }
            out.push((i as usize, &vb[k * size..(k + 1) * size]));
        }
        Ok(Some(out))
    }
}

/// Sparse substitutions: (element index, the element's bytes).
type Sparse<'d> = Vec<(usize, &'d [u8])>;

/// Triangle-list indices for a primitive of `mode` (strips and fans unrolled; winding kept).
fn triangulate(mode: Mode, idx: &[u32]) -> Result<Vec<u32>, String> {
    Ok(match mode {
        Mode::Triangles => {
            if !idx.len().is_multiple_of(3) {
                return Err(format!(
                    "{} indices is not a whole number of triangles",
                    idx.len()
                ));
            }
            idx.to_vec()
        }
        Mode::TriangleStrip => (0..idx.len().saturating_sub(2))
            .flat_map(|i| {
                if i % 2 == 0 {
                    [idx[i], idx[i + 1], idx[i + 2]]
                } else {
                    [idx[i + 1], idx[i], idx[i + 2]]
                }
            })
            .collect(),
        Mode::TriangleFan => (1..idx.len().saturating_sub(1))
            .flat_map(|i| [idx[0], idx[i], idx[i + 1]])
            .collect(),
        _ => Vec::new(),
    })
}
