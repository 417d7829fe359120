//! Regular 3-D grids of samples, voxelisation of a solid and signed-distance grids.

use crate::bvh::{MeshBvh, box_dist2, closest_on_triangle};
use crate::mesh::Aabb;
use glam::Vec3;
use glam::Vec3A;
use obvhs::triangle::Triangle;
use rayon::prelude::*;

/// Samples at `origin + spacing·(i, j, k)`, x fastest, then y, then z.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid3<T> {
    /// The position of sample (0, 0, 0), mm.
    pub origin: Vec3,
    /// The distance between neighbouring samples, mm (the same along every axis).
    pub spacing: f32,
    /// The number of samples along x, y and z.
    pub dims: [usize; 3],
    /// The samples, `dims[0]·dims[1]·dims[2]` of them, at [`Self::index`].
    pub data: Vec<T>,
}

impl<T: Clone + Send + Sync> Grid3<T> {
    /// A grid with every sample set to `value`.
    pub fn filled(origin: Vec3, spacing: f32, dims: [usize; 3], value: T) -> Grid3<T> {
        Grid3 {
            origin,
            spacing,
            dims,
            data: vec![value; dims[0] * dims[1] * dims[2]],
        }
    }

    /// Samples `f` at every point, in parallel over z-layers. Coordinates come from
    /// [`Self::axes`], so a GPU kernel fed the same axes sees bit-identical points.
    pub fn from_fn(
        origin: Vec3,
        spacing: f32,
        dims: [usize; 3],
        f: impl Fn(Vec3) -> T + Sync,
    ) -> Grid3<T> {
        let [xs, ys, zs] = Grid3::<T>::axes(origin, spacing, dims);
        let layer = dims[0] * dims[1];
        let mut data = Vec::with_capacity(layer * dims[2]);
        data.par_extend(
            (0..dims[2])
                .into_par_iter()
                .flat_map_iter(|k| {
                    let (xs, ys, z) = (&xs, &ys, zs[k]);
                    ys.iter()
                        .flat_map(move |&y| xs.iter().map(move |&x| (x, y, z)))
                })
                .map(|(x, y, z)| f(Vec3::new(x, y, z))),
        );
        Grid3 {
            origin,
            spacing,
            dims,
            data,
        }
    }
}

impl<T> Grid3<T> {
    /// The sample coordinates along each axis, computed in f64 and rounded once.
    pub fn axes(origin: Vec3, spacing: f32, dims: [usize; 3]) -> [Vec<f32>; 3] {
        let o = origin.to_array();
        std::array::from_fn(|a| {
            (0..dims[a])
                .map(|i| (o[a] as f64 + spacing as f64 * i as f64) as f32)
                .collect()
        })
    }

    /// Where sample (i, j, k) lies in [`Self::data`].
    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// The position of sample (i, j, k), mm, computed in f64 and rounded once (as
    /// [`Self::axes`]).
    #[inline]
    pub fn point(&self, i: usize, j: usize, k: usize) -> Vec3 {
        let o = self.origin.as_dvec3();
        let h = self.spacing as f64;
        (o + h * glam::DVec3::new(i as f64, j as f64, k as f64)).as_vec3()
    }

    /// The number of samples.
    pub fn len(&self) -> usize {
        self.data.len()
    }
    /// True when the grid has no samples.
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

impl Grid3<f32> {
    /// Trilinear interpolation, clamped to the grid's box.
    pub(crate) fn sample_trilinear(&self, p: Vec3) -> f32 {
        let g = ((p - self.origin) / self.spacing).to_array();
        let mut i0 = [0usize; 3];
        let mut t = [0f32; 3];
        for a in 0..3 {
            let n = self.dims[a];
            let x = g[a].clamp(0.0, (n - 1) as f32);
            let f = (x.floor() as usize).min(n.saturating_sub(2));
            i0[a] = f;
            t[a] = if n > 1 { x - f as f32 } else { 0.0 };
        }
        let at = |di: usize, dj: usize, dk: usize| {
            let i = (i0[0] + di).min(self.dims[0] - 1);
            let j = (i0[1] + dj).min(self.dims[1] - 1);
            let k = (i0[2] + dk).min(self.dims[2] - 1);
            self.data[self.index(i, j, k)]
        };
        let lerp = |a: f32, b: f32, t: f32| a + (b - a) * t;
        let x00 = lerp(at(0, 0, 0), at(1, 0, 0), t[0]);
        let x10 = lerp(at(0, 1, 0), at(1, 1, 0), t[0]);
        let x01 = lerp(at(0, 0, 1), at(1, 0, 1), t[0]);
        let x11 = lerp(at(0, 1, 1), at(1, 1, 1), t[0]);
        lerp(lerp(x00, x10, t[1]), lerp(x01, x11, t[1]), t[2])
    }
}

/// The grid placement that covers `b` with `cells` cells along its longest side and `margin`
/// extra cells beyond every face: (origin, spacing, dims) of the cell centres. Cells tile the
/// box from its lower corner, so faces at whole multiples of the spacing from it fall on cell
/// boundaries, never on the sample points (a sample exactly on a face is a tie).
pub fn cell_centres(b: Aabb, cells: usize, margin: usize) -> (Vec3, f32, [usize; 3]) {
    let size = b.size();
    let h = size.max_element() / cells as f32;
    let dims = size
        .to_array()
        .map(|s| (s / h).ceil().max(1.0) as usize + 2 * margin);
    let origin = b.min + Vec3::splat((0.5 - margin as f32) * h);
    (origin, h, dims)
}

/// Inside flags of the solid at every grid point: exact scanline crossings of the plane
/// sections, one section per z-layer, one row of crossings per y (see [`crate::section`]).
pub fn voxelize(bvh: &MeshBvh, origin: Vec3, spacing: f32, dims: [usize; 3]) -> Grid3<bool> {
    let [xs, ys, zs] = Grid3::<bool>::axes(origin, spacing, dims);
    let layer = dims[0] * dims[1];
    let mut data = vec![false; layer * dims[2]];
    data.par_chunks_mut(layer.max(1))
        .enumerate()
        .for_each(|(k, out)| {
            let s = bvh.section(zs[k] as f64);
            let rows = s.row_intervals(ys[0] as f64, spacing as f64, dims[1]);
            for (j, iv) in rows.iter().enumerate() {
                let row = &mut out[j * dims[0]..(j + 1) * dims[0]];
                for &(a, b) in iv {
                    // x is increasing: fill the samples with a <= x < b.
                    let i0 = xs.partition_point(|&x| (x as f64) < a);
                    let i1 = xs.partition_point(|&x| (x as f64) < b);
                    row[i0..i1].fill(true);
                }
            }
        });
    Grid3 {
        origin,
        spacing,
        dims,
        data,
    }
}

/// Points per block edge in [`sdf`]: 6³ points share one candidate list (4 and 8 measured
/// within 10 % of it on the bunny at 256³; 3 is 20 % slower).
const SDF_BLOCK: usize = 6;

/// Signed distance at every grid point: exact closest-point distance with the sign of
/// [`voxelize`]. Points farther than `band` mm from the surface get ±`band` (pass
/// `f32::INFINITY` for the full grid); a narrow band makes thin shells cheap.
///
/// Blocks of 6³ points share the work of the search: the distance d_c of the block's centre
/// bounds every point's distance by d_c + r (r: the block's half-diagonal), so only triangles
/// whose box lies that close to the block's box can matter. Each point scans that list in
/// order of its lower bound and stops when the bound passes its best distance — the same
/// minimum over the same f32 triangle distances as a brute-force search, so the same value.
pub fn sdf(bvh: &MeshBvh, origin: Vec3, spacing: f32, dims: [usize; 3], band: f32) -> Grid3<f32> {
    let inside = voxelize(bvh, origin, spacing, dims);
    let [xs, ys, zs] = Grid3::<f32>::axes(origin, spacing, dims);
    let [nx, ny, nz] = dims;
    let b = SDF_BLOCK;
    let slab = nx * ny * b;
    let mut data = vec![0f32; inside.data.len()];
    data.par_chunks_mut(slab.max(1))
        .enumerate()
        .for_each(|(bk, out)| {
            let k0 = bk * b;
            let k1 = (k0 + b).min(nz);
            let mut cands: Vec<(f32, u32)> = Vec::new();
            let mut local: Vec<(f32, obvhs::aabb::Aabb, Triangle)> = Vec::new();
            let mut stack = Vec::with_capacity(64);
            for j0 in (0..ny).step_by(b) {
                for i0 in (0..nx).step_by(b) {
                    let (i1, j1) = ((i0 + b).min(nx), (j0 + b).min(ny));
                    let lo = Vec3::new(xs[i0], ys[j0], zs[k0]);
                    let hi = Vec3::new(xs[i1 - 1], ys[j1 - 1], zs[k1 - 1]);
                    let (c, r) = (0.5 * (lo + hi), 0.5 * (hi - lo).length());
                    let dc = bvh
                        .closest_with(c, band, &mut stack)
                        .map_or(band, |c| c.distance);
                    // Slack for f32 rounding of the bounds; it only adds candidates.
                    let reach = ((dc + r) * (1.0 + 1e-5) + 1e-6).min(band);
                    cands.clear();
                    bvh.triangles_near_box(Aabb { min: lo, max: hi }, reach, &mut cands);
                    cands.sort_unstable_by(|x, y| x.0.total_cmp(&y.0).then(x.1.cmp(&y.1)));
                    // Contiguous copies for the inner loop: bound, box, triangle.
                    local.clear();
                    local.extend(cands.iter().map(|&(lb, t)| {
                        let tri = *bvh.triangle(t);
                        (lb * (1.0 - 1e-5), tri.aabb(), tri)
                    }));
                    let mut warm: Option<usize> = None;
                    for k in k0..k1 {
                        for j in j0..j1 {
                            for i in i0..i1 {
                                let p = Vec3A::new(xs[i], ys[j], zs[k]);
                                let dist2 = |tri: &Triangle| {
                                    (closest_on_triangle(tri, p) - p).length_squared()
                                };
                                let mut best2 = warm.map_or(f32::INFINITY, |w| dist2(&local[w].2));
                                for (n, (lb, bx, tri)) in local.iter().enumerate() {
                                    if lb * lb > best2 {
                                        break;
                                    }
                                    if box_dist2(bx, p) > best2 {
                                        continue;
                                    }
                                    let d2 = dist2(tri);
                                    if d2 < best2 {
                                        best2 = d2;
                                        warm = Some(n);
                                    }
                                }
                                let d = best2.sqrt().min(band);
                                let idx = ((k - k0) * ny + j) * nx + i;
                                out[idx] = if inside.data[k0 * nx * ny + idx] {
                                    -d
                                } else {
                                    d
                                };
                            }
                        }
                    }
                }
            }
        });
    Grid3 {
        origin,
        spacing,
        dims,
        data,
    }
}
