//! The printed solid of a frame (§4.3): H = H_S ∪ H_I, as a [`geom::field::Field`] (negative
//! inside) that the slicer intersects with the part.
//!
//! - H_S, the shell: the points within ζ(p) of the surface S, ζ interpolated linearly over
//!   the frame's outer faces from a thickness per surface node, 2 × the mean radius of its
//!   surface beams (the paper pairs a face's barycentric weights with its three beams; a
//!   per-node value makes ζ continuous across faces, which edge weights are not);
//! - H_I, the struts: capsules of radius r_j around the interior beams.
//!
//! The field is the smaller of the two signed distances: to the shell's inner boundary
//! (distance to S − ζ) and to the nearest capsule. Evaluated on the CPU (the surface distance
//! is a BVH query); no WGSL kernel yet.

use crate::initial::FrameModel;
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use std::sync::Arc;

/// The solid of a frame in its part.
pub struct FrameSolid {
    /// The part's surface S.
    surface: Arc<MeshBvh>,
    /// The frame's outer faces, for ζ: their BVH and each face's three node thicknesses.
    outer: MeshBvh,
    thickness: Vec<[f32; 3]>,
    /// The largest ζ, mm: farther from S, the shell is not there.
    zeta_max: f32,
    /// The struts (a, b, r), and a grid of the struts near each cell.
    struts: Vec<(Vec3, Vec3, f32)>,
    grid: StrutGrid,
}

/// Struts by cell of a uniform grid: each cell lists the struts whose capsule comes within
/// the cell.
struct StrutGrid {
    lo: Vec3,
    cell: f32,
    dims: [usize; 3],
    start: Vec<u32>,
    items: Vec<u32>,
}

impl StrutGrid {
    fn new(struts: &[(Vec3, Vec3, f32)], lo: Vec3, hi: Vec3) -> StrutGrid {
        let mean_len =
            struts.iter().map(|s| (s.1 - s.0).length()).sum::<f32>() / struts.len().max(1) as f32;
        let size = hi - lo;
        let cell = mean_len.max(size.max_element() / 200.0).max(1e-3);
        let dims = [size.x, size.y, size.z].map(|s| ((s / cell).ceil() as usize).max(1));
        let index = |c: [usize; 3]| (c[2] * dims[1] + c[1]) * dims[0] + c[0];
        let cell_of = |p: Vec3| {
            let c = ((p - lo) / cell).floor();
            [c.x, c.y, c.z]
                .iter()
                .zip(dims)
                .map(|(&x, d)| (x.max(0.0) as usize).min(d - 1))
                .collect::<Vec<_>>()
        };
        let mut lists: Vec<Vec<u32>> = vec![Vec::new(); dims[0] * dims[1] * dims[2]];
        for (k, &(a, b, r)) in struts.iter().enumerate() {
            let (c0, c1) = (
                cell_of(a.min(b) - Vec3::splat(r)),
                cell_of(a.max(b) + Vec3::splat(r)),
            );
            for z in c0[2]..=c1[2] {
                for y in c0[1]..=c1[1] {
                    for x in c0[0]..=c1[0] {
                        // The cell's box against the capsule's: distance from the cell's
                        // centre to the segment within the cell's half-diagonal plus r.
                        let centre = lo + (Vec3::new(x as f32, y as f32, z as f32) + 0.5) * cell;
                        if segment_distance(centre, a, b) <= r + 0.87 * cell {
                            lists[index([x, y, z])].push(k as u32);
                        }
                    }
                }
            }
        }
        let mut start = Vec::with_capacity(lists.len() + 1);
        let mut items = Vec::new();
        start.push(0);
        for l in lists {
            items.extend(l);
            start.push(items.len() as u32);
        }
        StrutGrid {
            lo,
            cell,
            dims,
            start,
            items,
        }
    }

    /// The struts listed at the cell of p (none outside the grid).
    fn near(&self, p: Vec3) -> &[u32] {
        let c = ((p - self.lo) / self.cell).floor();
        let (x, y, z) = (c.x, c.y, c.z);
        if x < 0.0 || y < 0.0 || z < 0.0 {
            return &[];
        }
        let (x, y, z) = (x as usize, y as usize, z as usize);
        if x >= self.dims[0] || y >= self.dims[1] || z >= self.dims[2] {
            return &[];
        }
        let k = (z * self.dims[1] + y) * self.dims[0] + x;
        &self.items[self.start[k] as usize..self.start[k + 1] as usize]
    }
}

/// Distance from p to the segment [a, b].
fn segment_distance(p: Vec3, a: Vec3, b: Vec3) -> f32 {
    let d = b - a;
    let t = ((p - a).dot(d) / d.length_squared().max(f32::MIN_POSITIVE)).clamp(0.0, 1.0);
    (p - (a + d * t)).length()
}

impl FrameSolid {
    /// The solid of frame `m` in the part of `surface`.
    pub fn new(m: &FrameModel, surface: Arc<MeshBvh>) -> FrameSolid {
        let v = |i: u32| {
            let p = m.nodes[i as usize];
            Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32)
        };
        // ζ per surface node: twice the mean radius of its surface beams.
        let (mut sum, mut count) = (vec![0.0f64; m.nodes.len()], vec![0usize; m.nodes.len()]);
        for (j, e) in m.beams.iter().enumerate() {
            if m.beam_on_surface[j] {
                for &n in e {
                    sum[n as usize] += m.radii[j];
                    count[n as usize] += 1;
                }
            }
        }
        let zeta: Vec<f32> = (0..m.nodes.len())
            .map(|i| {
                if count[i] > 0 {
                    (2.0 * sum[i] / count[i] as f64) as f32
                } else {
                    0.0
                }
            })
            .collect();
        let positions: Vec<Vec3> = (0..m.nodes.len() as u32).map(v).collect();
        let outer = MeshBvh::new(geom::Mesh::new(positions, m.faces.clone()));
        let thickness = m
            .faces
            .iter()
            .map(|f| f.map(|i| zeta[i as usize]))
            .collect();
        let zeta_max = zeta.iter().copied().fold(0.0, f32::max);
        let struts: Vec<(Vec3, Vec3, f32)> = m
            .beams
            .iter()
            .enumerate()
            .filter(|&(j, _)| !m.beam_on_surface[j])
            .map(|(j, &[a, b])| (v(a), v(b), m.radii[j] as f32))
            .collect();
        let bounds = surface.mesh().bounds();
        let grid = StrutGrid::new(&struts, bounds.min, bounds.max);
        FrameSolid {
            surface,
            outer,
            thickness,
            zeta_max,
            struts,
            grid,
        }
    }

    /// ζ at a point p of S: the thickness of the frame's outer face nearest to it,
    /// barycentric.
    fn zeta(&self, p: Vec3) -> f32 {
        let Some(c) = self.outer.closest(p, f32::INFINITY) else {
            return 0.0;
        };
        let [a, b, cc] = self.outer.mesh().corners(c.triangle as usize);
        let w = barycentric(c.point, a, b, cc);
        let t = self.thickness[c.triangle as usize];
        w[0] * t[0] + w[1] * t[1] + w[2] * t[2]
    }
}

/// Barycentric coordinates of p (on the triangle's plane) in the triangle abc.
fn barycentric(p: Vec3, a: Vec3, b: Vec3, c: Vec3) -> [f32; 3] {
    let (v0, v1, v2) = (b - a, c - a, p - a);
    let (d00, d01, d11) = (v0.dot(v0), v0.dot(v1), v1.dot(v1));
    let (d20, d21) = (v2.dot(v0), v2.dot(v1));
    let den = d00 * d11 - d01 * d01;
    if den.abs() < f32::MIN_POSITIVE {
        return [1.0 / 3.0; 3];
    }
    let v = ((d11 * d20 - d01 * d21) / den).clamp(0.0, 1.0);
    let w = ((d00 * d21 - d01 * d20) / den).clamp(0.0, 1.0 - v);
    [1.0 - v - w, v, w]
}

impl Field for FrameSolid {
    fn eval(&self, q: Vec3) -> f32 {
        let struts = self
            .grid
            .near(q)
            .iter()
            .map(|&k| {
                let (a, b, r) = self.struts[k as usize];
                segment_distance(q, a, b) - r
            })
            .fold(f32::INFINITY, f32::min);
        // Within ζ_max of S, the shell: distance to S less ζ at the closest point.
        let shell = match self.surface.closest(q, self.zeta_max) {
            Some(c) => c.distance - self.zeta(c.point),
            None => self.zeta_max.max(f32::MIN_POSITIVE),
        };
        struts.min(shell)
    }
}
