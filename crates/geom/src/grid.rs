//! Regular 3-D grids of samples, voxelisation of a solid and signed-distance grids.

use crate::bvh::MeshBvh;
use crate::mesh::Aabb;
use glam::Vec3;
use rayon::prelude::*;

/// Samples at `origin + spacing·(i, j, k)`, x fastest, then y, then z.
#[derive(Clone, Debug, PartialEq)]
pub struct Grid3<T> {
    pub origin: Vec3,
    pub spacing: f32,
    pub dims: [usize; 3],
    pub data: Vec<T>,
}

impl<T: Clone + Send + Sync> Grid3<T> {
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

    #[inline]
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    #[inline]
    pub fn point(&self, i: usize, j: usize, k: usize) -> Vec3 {
        let o = self.origin.as_dvec3();
        let h = self.spacing as f64;
        (o + h * glam::DVec3::new(i as f64, j as f64, k as f64)).as_vec3()
    }

    pub fn len(&self) -> usize {
        self.data.len()
    }
    pub fn is_empty(&self) -> bool {
        self.data.is_empty()
    }
}

impl Grid3<f32> {
    /// Trilinear interpolation, clamped to the grid's box.
    pub fn sample_trilinear(&self, p: Vec3) -> f32 {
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

/// Signed distance at every grid point: exact closest-point distance (through the BVH) with
/// the sign of [`voxelize`]. Points farther than `band` mm from the surface get ±`band`
/// (pass `f32::INFINITY` for the full grid); a narrow band makes thin shells cheap.
pub fn sdf(bvh: &MeshBvh, origin: Vec3, spacing: f32, dims: [usize; 3], band: f32) -> Grid3<f32> {
    let inside = voxelize(bvh, origin, spacing, dims);
    let [xs, ys, zs] = Grid3::<f32>::axes(origin, spacing, dims);
    let nx = dims[0];
    let mut data = vec![0f32; inside.data.len()];
    data.par_chunks_mut(nx.max(1))
        .enumerate()
        .for_each(|(row, out)| {
            let (j, k) = (row % dims[1], row / dims[1]);
            // Neighbouring points usually share their closest triangle: its distance is an upper
            // bound that is nearly always exact, so the BVH search only has to confirm it.
            let mut stack = Vec::with_capacity(64);
            let mut prev: Option<u32> = None;
            for (i, o) in out.iter_mut().enumerate() {
                let p = Vec3::new(xs[i], ys[j], zs[k]);
                // A little slack: the bound is squared again inside the search, which may round down.
                let limit = prev.map_or(band, |t| {
                    (bvh.distance_to_triangle(p, t) * (1.0 + 1e-5)).min(band)
                });
                let mut c = bvh.closest_with(p, limit, &mut stack);
                if c.is_none() && limit < band {
                    c = bvh.closest_with(p, band, &mut stack);
                }
                prev = c.map(|c| c.triangle);
                let d = c.map_or(band, |c| c.distance);
                *o = if inside.data[row * nx + i] { -d } else { d };
            }
        });
    Grid3 {
        origin,
        spacing,
        dims,
        data,
    }
}
