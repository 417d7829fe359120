//! What is wrong with a mesh, and the safe, explicit repairs.
//!
//! [`ValidationReport::of`] measures every fault at once; [`validate`] turns the report into
//! the first fatal [`MeshError`] under the caller's [`ValidateOptions`].

use crate::error::MeshError;
use crate::mesh::{Mesh, is_degenerate};
use glam::Vec3;
use std::collections::HashMap;
use std::path::Path;

/// What to do about faults that have a safe repair.
#[derive(Clone, Copy, Debug, Default)]
pub struct ValidateOptions {
    /// Drop zero-area faces and flip an inside-out mesh instead of refusing them.
    pub repair: bool,
    /// Accept open surfaces (holes) instead of refusing them; inside tests on such a mesh
    /// are then only as good as the holes are small.
    pub allow_open: bool,
}

/// The measured faults of a mesh.
#[derive(Clone, Debug, Default)]
pub struct ValidationReport {
    /// The number of vertices.
    pub vertices: usize,
    /// The number of triangles.
    pub triangles: usize,
    /// Vertices with NaN or infinite coordinates, and the first of them.
    pub non_finite: (usize, usize),
    /// Faces with zero area or a repeated vertex, and the first of them.
    pub degenerate: (usize, usize),
    /// Edges used by one face only.
    pub boundary_edges: usize,
    /// Boundary loops (holes), each as the centre of its box in mm.
    pub boundary_loops: Vec<[f32; 3]>,
    /// Edges used by more than two faces, and where the first one is.
    pub non_manifold_edges: (usize, [f32; 3]),
    /// Two-face edges walked the same way by both faces, and where the first one is.
    pub inconsistent_edges: (usize, [f32; 3]),
    /// Signed volume in mm³ (meaningful for closed, consistent meshes).
    pub signed_volume: f64,
}

impl ValidationReport {
    /// Measures every fault of `mesh` (changing nothing). With non-finite vertices only the
    /// counts and `non_finite` are filled: the geometry is meaningless past them.
    pub fn of(mesh: &Mesh) -> ValidationReport {
        let pos = &mesh.positions;
        let mut r = ValidationReport {
            vertices: pos.len(),
            triangles: mesh.triangles.len(),
            ..Default::default()
        };
        let bad: Vec<usize> = (0..pos.len()).filter(|&i| !pos[i].is_finite()).collect();
        r.non_finite = (bad.len(), bad.first().copied().unwrap_or(0));
        if !bad.is_empty() {
            return r; // geometry is meaningless past this point
        }
        let degenerate: Vec<usize> = (0..mesh.triangles.len())
            .filter(|&t| is_degenerate(pos, mesh.triangles[t]))
            .collect();
        r.degenerate = (degenerate.len(), degenerate.first().copied().unwrap_or(0));

        // Undirected edge -> (faces using it, faces walking it from the lower index).
        let mut edges: HashMap<(u32, u32), (u32, u32)> =
            HashMap::with_capacity(mesh.triangles.len() * 3 / 2);
        for &[a, b, c] in &mesh.triangles {
            for (u, v) in [(a, b), (b, c), (c, a)] {
                if u == v {
                    continue;
                }
                let e = edges.entry((u.min(v), u.max(v))).or_default();
                e.0 += 1;
                e.1 += (u < v) as u32;
            }
        }
        let mid = |(u, v): (u32, u32)| (0.5 * (pos[u as usize] + pos[v as usize])).to_array();
        let mut sorted: Vec<_> = edges.into_iter().collect();
        sorted.sort_unstable_by_key(|(k, _)| *k); // deterministic "first"
        let mut boundary = Vec::new();
        for &(k, (n, fwd)) in &sorted {
            match n {
                1 => boundary.push(k),
                2 if fwd != 1 => {
                    if r.inconsistent_edges.0 == 0 {
                        r.inconsistent_edges.1 = mid(k);
                    }
                    r.inconsistent_edges.0 += 1;
                }
                n if n > 2 => {
                    if r.non_manifold_edges.0 == 0 {
                        r.non_manifold_edges.1 = mid(k);
                    }
                    r.non_manifold_edges.0 += 1;
                }
                _ => {}
            }
        }
        r.boundary_edges = boundary.len();
        r.boundary_loops = loops(&boundary, pos);
        r.signed_volume = mesh.signed_volume();
        r
    }

    /// True when the mesh is a closed, consistently oriented, outward-facing 2-manifold.
    pub fn is_watertight(&self) -> bool {
        self.non_finite.0 == 0
            && self.degenerate.0 == 0
            && self.boundary_edges == 0
            && self.non_manifold_edges.0 == 0
            && self.inconsistent_edges.0 == 0
            && self.signed_volume > 0.0
    }
}

/// Boundary edges grouped into connected loops (union-find on their vertices).
fn loops(boundary: &[(u32, u32)], pos: &[Vec3]) -> Vec<[f32; 3]> {
    let mut parent: HashMap<u32, u32> = HashMap::new();
    fn find(p: &mut HashMap<u32, u32>, x: u32) -> u32 {
        let mut r = x;
        while let Some(&q) = p.get(&r) {
            if q == r {
                break;
            }
            r = q;
        }
        p.insert(x, r);
        r
    }
    for &(u, v) in boundary {
        parent.entry(u).or_insert(u);
        parent.entry(v).or_insert(v);
        let (a, b) = (find(&mut parent, u), find(&mut parent, v));
        if a != b {
            parent.insert(a.max(b), a.min(b));
        }
    }
    let mut boxes: std::collections::BTreeMap<u32, crate::mesh::Aabb> = Default::default();
    let verts: Vec<u32> = parent.keys().copied().collect();
    for v in verts {
        let root = find(&mut parent, v);
        let b = boxes.entry(root).or_insert(crate::mesh::Aabb::EMPTY);
        let p = pos[v as usize];
        *b = crate::mesh::Aabb {
            min: b.min.min(p),
            max: b.max.max(p),
        };
    }
    boxes.values().map(|b| b.center().to_array()).collect()
}

/// Checks `mesh` and applies the repairs `opts` allows; the first fatal fault is the error.
/// Faults are checked from the most basic up, so each broken file gets its own diagnosis.
pub fn validate(
    mesh: &mut Mesh,
    path: &Path,
    opts: &ValidateOptions,
) -> Result<ValidationReport, MeshError> {
    let path = path.to_path_buf();
    let mut r = ValidationReport::of(mesh);
    if r.non_finite.0 > 0 {
        return Err(MeshError::NonFinite {
            path,
            count: r.non_finite.0,
            first: r.non_finite.1,
        });
    }
    if r.degenerate.0 > 0 {
        if !opts.repair {
            return Err(MeshError::Degenerate {
                path,
                count: r.degenerate.0,
                first: r.degenerate.1,
            });
        }
        mesh.drop_degenerate();
        r = ValidationReport::of(mesh);
    }
    if r.non_manifold_edges.0 > 0 {
        return Err(MeshError::NonManifold {
            path,
            count: r.non_manifold_edges.0,
            near_mm: r.non_manifold_edges.1,
        });
    }
    if r.boundary_edges > 0 && !opts.allow_open {
        let mut locations: Vec<String> = r
            .boundary_loops
            .iter()
            .take(8)
            .map(|c| format!("({:.2}, {:.2}, {:.2}) mm", c[0], c[1], c[2]))
            .collect();
        if r.boundary_loops.len() > 8 {
            locations.push(format!("and {} more", r.boundary_loops.len() - 8));
        }
        return Err(MeshError::Open {
            path,
            edges: r.boundary_edges,
            loops: r.boundary_loops.len(),
            locations: locations.join(", "),
        });
    }
    if r.inconsistent_edges.0 > 0 {
        return Err(MeshError::InconsistentOrientation {
            path,
            count: r.inconsistent_edges.0,
            near_mm: r.inconsistent_edges.1,
        });
    }
    if r.signed_volume <= 0.0 {
        if !opts.repair {
            return Err(MeshError::InsideOut {
                path,
                volume_mm3: r.signed_volume,
            });
        }
        mesh.flip();
        r.signed_volume = -r.signed_volume;
    }
    Ok(r)
}

/// Loads and validates in one step: what every program does with a user's file.
pub fn load_valid(
    path: &Path,
    load: &crate::io::LoadOptions,
    opts: &ValidateOptions,
) -> Result<(Mesh, ValidationReport), MeshError> {
    let mut mesh = crate::io::load(path, load)?;
    let report = validate(&mut mesh, path, opts)?;
    Ok((mesh, report))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tests_support::cube;

    #[test]
    fn degenerate_faces_are_refused_or_dropped() {
        let mut m = cube(1.0);
        m.triangles.push([0, 1, 1]); // repeated vertex
        let p = Path::new("t.obj");
        assert!(matches!(
            validate(&mut m.clone(), p, &Default::default()),
            Err(MeshError::Degenerate {
                count: 1,
                first: 12,
                ..
            })
        ));
        let r = validate(
            &mut m,
            p,
            &ValidateOptions {
                repair: true,
                ..Default::default()
            },
        )
        .unwrap();
        assert!(r.is_watertight() && m.triangles.len() == 12);
    }

    #[test]
    fn non_finite_coordinates_are_refused() {
        let mut m = cube(1.0);
        m.positions[3].y = f32::NAN;
        assert!(matches!(
            validate(&mut m, Path::new("t"), &Default::default()),
            Err(MeshError::NonFinite {
                count: 1,
                first: 3,
                ..
            })
        ));
    }
}
