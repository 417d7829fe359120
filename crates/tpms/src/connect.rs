//! Connectivity of the channel (§4.1.3, labelling only): the channel's face-connected
//! components inside the part on a voxel grid. The repair of eq. 4 (raising the frequency
//! around the smallest component until it joins another) is not built.

use crate::field::TpmsField;
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use rayon::prelude::*;

/// The six face neighbours of element `e` of a grid of `dims` (None past the border).
pub(crate) fn face_neighbours(e: usize, dims: [usize; 3]) -> [Option<usize>; 6] {
    let [ex, ey, ez] = dims;
    let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
    [
        (i > 0).then(|| e - 1),
        (i + 1 < ex).then(|| e + 1),
        (j > 0).then(|| e - ex),
        (j + 1 < ey).then(|| e + ex),
        (k > 0).then(|| e - ex * ey),
        (k + 1 < ez).then(|| e + ex * ey),
    ]
}

/// The channel's components: their voxel counts, largest first.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Components {
    /// Voxels per component, largest first.
    pub voxels: Vec<usize>,
    /// The labelling voxel's edge, mm.
    pub voxel_mm: f64,
}

/// Labels the voxels (centres at `voxel` mm over the part's box) inside the part and the
/// channel by face connectivity.
pub fn components(surface: &MeshBvh, channel: &TpmsField, voxel: f32) -> Components {
    let b = surface.mesh().bounds();
    let (origin, h, dims) = geom::grid::cell_centres(
        b,
        (b.size().max_element() / voxel).ceil().max(2.0) as usize,
        0,
    );
    let inside = geom::grid::voxelize(surface, origin, h, dims);
    let [nx, ny, _] = dims;
    let wet: Vec<bool> = (0..inside.data.len())
        .into_par_iter()
        .map(|e| {
            let (i, j, k) = (e % nx, e / nx % ny, e / (nx * ny));
            inside.data[e]
                && channel.eval(origin + Vec3::new(i as f32, j as f32, k as f32) * h) < 0.0
        })
        .collect();
    let mut seen = vec![false; wet.len()];
    let mut sizes = Vec::new();
    for s in 0..wet.len() {
        if !wet[s] || seen[s] {
            continue;
        }
        seen[s] = true;
        let (mut stack, mut count) = (vec![s], 0usize);
        while let Some(e) = stack.pop() {
            count += 1;
            for q in face_neighbours(e, dims).into_iter().flatten() {
                if wet[q] && !seen[q] {
                    seen[q] = true;
                    stack.push(q);
                }
            }
        }
        sizes.push(count);
    }
    sizes.sort_by(|a, b| b.cmp(a));
    Components {
        voxels: sizes,
        voxel_mm: h as f64,
    }
}
