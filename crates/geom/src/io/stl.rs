//! STL, binary and ASCII. A triangle soup by format: the caller welds.

use crate::mesh::Mesh;
use glam::Vec3;

pub(super) fn read(bytes: &[u8]) -> Result<Mesh, String> {
    if bytes.len() >= 84 {
        let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as u64;
        if 84 + 50 * n == bytes.len() as u64 {
            return Ok(read_binary(&bytes[84..], n as usize));
        }
    }
    let head = bytes
        .iter()
        .skip_while(|b| b.is_ascii_whitespace())
        .take(5)
        .collect::<Vec<_>>();
    if head.iter().map(|&&b| b.to_ascii_lowercase()).eq(*b"solid") {
        return read_ascii(bytes);
    }
    if bytes.len() < 84 {
        return Err(format!(
            "{} bytes: too short for a binary STL (84-byte header)",
            bytes.len()
        ));
    }
    let n = u32::from_le_bytes(bytes[80..84].try_into().unwrap()) as u64;
    let (stated, have) = (84 + 50 * n, bytes.len() as u64);
    Err(if have < stated {
        format!(
            "binary STL header says {n} triangles ({stated} bytes) but the file has {have} bytes: truncated, {} bytes missing",
            stated - have
        )
    } else {
        format!(
            "binary STL header says {n} triangles ({stated} bytes) but the file has {have} bytes: {} bytes past its last triangle (trailing data, or a wrong count in the header)",
            have - stated
        )
    })
}

fn read_binary(body: &[u8], n: usize) -> Mesh {
    let f = |b: &[u8], i: usize| f32::from_le_bytes(b[4 * i..4 * i + 4].try_into().unwrap());
    let mut positions = Vec::with_capacity(3 * n);
    for rec in body.chunks_exact(50) {
        for v in 0..3 {
            positions.push(Vec3::new(
                f(rec, 3 + 3 * v),
                f(rec, 4 + 3 * v),
                f(rec, 5 + 3 * v),
            ));
        }
    }
    soup(positions)
}

fn read_ascii(bytes: &[u8]) -> Result<Mesh, String> {
    let text = std::str::from_utf8(bytes).map_err(|e| format!("ASCII STL is not UTF-8: {e}"))?;
    let mut positions = Vec::new();
    let mut tok = text.split_ascii_whitespace();
    while let Some(t) = tok.next() {
        if t.eq_ignore_ascii_case("vertex") {
            let mut c = [0f32; 3];
            for x in &mut c {
                let s = tok.next().ok_or("file ends inside a vertex")?;
                *x = s.parse().map_err(|_| format!("bad coordinate {s:?}"))?;
            }
            positions.push(Vec3::from_array(c));
        }
    }
    if positions.len() % 3 != 0 {
        return Err(format!(
            "{} vertices is not a whole number of facets",
            positions.len()
        ));
    }
    Ok(soup(positions))
}

fn soup(positions: Vec<Vec3>) -> Mesh {
    let triangles = (0..positions.len() as u32 / 3)
        .map(|t| [3 * t, 3 * t + 1, 3 * t + 2])
        .collect();
    Mesh::new(positions, triangles)
}

/// Binary STL, with per-facet normals.
pub fn write_stl(mesh: &Mesh) -> Vec<u8> {
    let mut out = Vec::with_capacity(84 + 50 * mesh.triangles.len());
    let mut header = [0u8; 80];
    header[..24].copy_from_slice(b"Trabecula binary STL, mm");
    out.extend_from_slice(&header);
    out.extend_from_slice(&(mesh.triangles.len() as u32).to_le_bytes());
    for t in 0..mesh.triangles.len() {
        let [a, b, c] = mesh.corners(t);
        let n = (b - a).cross(c - a).normalize_or_zero();
        for v in [n, a, b, c] {
            for x in v.to_array() {
                out.extend_from_slice(&x.to_le_bytes());
            }
        }
        out.extend_from_slice(&[0, 0]);
    }
    out
}
