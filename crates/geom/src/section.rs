//! Exact plane sections of a closed mesh, and scanline crossings through them.
//!
//! Robustness comes from consistency, not tolerance: a vertex on the plane counts as above
//! it, an edge's crossing point is computed from its endpoints in index order (so the two
//! faces of an edge produce bit-identical points), and a scanline counts a segment with the
//! same half-open rule. A watertight mesh therefore always gives closed contours and an even
//! crossing count, even where the plane or a scanline passes exactly through vertices.

use crate::mesh::Mesh;
use glam::DVec2;

/// The section of a mesh by the plane z = `z`: oriented segments, material on their left
/// (outer contours counter-clockwise seen from +z).
#[derive(Clone, Debug, Default)]
pub struct Section {
    /// The plane's height, mm.
    pub z: f64,
    /// The oriented segments (x, y) in mm, in the order of their triangles.
    pub segments: Vec<[DVec2; 2]>,
}

impl Section {
    /// The section through the given triangles of `mesh` (others are ignored, so a caller may
    /// pass only those whose z-range spans the plane).
    pub(crate) fn new(mesh: &Mesh, triangles: impl IntoIterator<Item = usize>, z: f64) -> Section {
        let mut segments = Vec::new();
        for t in triangles {
            let ids = mesh.triangles[t];
            let above = ids.map(|i| mesh.positions[i as usize].z as f64 >= z);
            let n_above = above.iter().filter(|&&a| a).count();
            if n_above == 0 || n_above == 3 {
                continue;
            }
            // The lone vertex: the one on its own side of the plane.
            let lone = (0..3).find(|&i| above[i] == (n_above == 1)).unwrap();
            let (a, b, c) = (ids[lone], ids[(lone + 1) % 3], ids[(lone + 2) % 3]);
            let (p, q) = (edge_point(mesh, a, b, z), edge_point(mesh, a, c, z));
            segments.push(if above[lone] { [p, q] } else { [q, p] });
        }
        Section { z, segments }
    }

    /// Enclosed area in mm² (shoelace over the segments; holes count negative).
    pub fn area(&self) -> f64 {
        0.5 * self
            .segments
            .iter()
            .map(|[p, q]| p.perp_dot(*q))
            .sum::<f64>()
    }

    /// For the rows y = `y0` + r·`dy`, r < `rows`: each row's inside intervals [x0, x1) along x
    /// under the non-zero winding rule, sorted. Work is proportional to segments + crossings.
    pub(crate) fn row_intervals(&self, y0: f64, dy: f64, rows: usize) -> Vec<Vec<(f64, f64)>> {
        let mut crossings: Vec<Vec<(f64, i32)>> = vec![Vec::new(); rows];
        for &[p, q] in &self.segments {
            if p.y == q.y {
                continue;
            }
            let (lo, hi) = if p.y < q.y { (p, q) } else { (q, p) };
            // Rows with lo.y <= y < hi.y (half-open, the same rule for every segment).
            let r0 = (((lo.y - y0) / dy).ceil().max(0.0) as usize).saturating_sub(1);
            let r1 = ((((hi.y - y0) / dy).floor() + 1.0).max(0.0) as usize).min(rows);
            // Upward segments have material on their left, i.e. the scan leaves there.
            let delta = if q.y > p.y { -1 } else { 1 };
            let slope = (hi.x - lo.x) / (hi.y - lo.y);
            for (r, row) in crossings.iter_mut().enumerate().take(r1).skip(r0) {
                let y = y0 + r as f64 * dy;
                if lo.y <= y && y < hi.y {
                    row.push((lo.x + (y - lo.y) * slope, delta));
                }
            }
        }
        crossings.into_iter().map(intervals).collect()
    }
}

/// Where edge (u, v) meets the plane, computed from its endpoints in index order.
fn edge_point(mesh: &Mesh, u: u32, v: u32, z: f64) -> DVec2 {
    let (a, b) = (
        mesh.positions[u.min(v) as usize].as_dvec3(),
        mesh.positions[u.max(v) as usize].as_dvec3(),
    );
    let t = (z - a.z) / (b.z - a.z);
    DVec2::new(a.x + t * (b.x - a.x), a.y + t * (b.y - a.y))
}

/// Inside intervals of one scanline from its crossings (x, winding change).
fn intervals(mut c: Vec<(f64, i32)>) -> Vec<(f64, f64)> {
    c.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut out = Vec::with_capacity(c.len() / 2);
    let mut w = 0;
    let mut start = 0.0;
    for (x, d) in c {
        let before = w;
        w += d;
        if before == 0 && w != 0 {
            start = x;
        } else if before != 0 && w == 0 && x > start {
            out.push((start, x));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tests_support::cube;

    #[test]
    fn cube_section_is_exact_even_through_vertices() {
        let m = cube(2.0);
        for z in [0.0, 0.5, 1.0, 2.0] {
            let s = Section::new(&m, 0..m.triangles.len(), z);
            // Vertices on the plane count as above it: the plane through the bottom face
            // passes just under the solid, the one through the top face just inside it.
            let want = if z > 0.0 { 4.0 } else { 0.0 };
            assert!((s.area() - want).abs() < 1e-12, "z={z}: {}", s.area());
        }
        let s = Section::new(&m, 0..m.triangles.len(), 1.0);
        // Rows through the cube's edges (y = 0 and y = 2) still give consistent intervals.
        let rows = s.row_intervals(0.0, 0.5, 5);
        for (r, iv) in rows.iter().enumerate() {
            let want: &[(f64, f64)] = if r < 4 { &[(0.0, 2.0)] } else { &[] };
            assert_eq!(iv.as_slice(), want, "row {r}");
        }
    }
}
