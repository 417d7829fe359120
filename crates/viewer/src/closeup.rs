//! A close-up of the structure itself: in a box the user places (a few foam cells across),
//! the job's own infill (`slicer::infill_of`, the infill the slicer builds for those flags)
//! is asked for its layers on a fine pixel grid, as the slicer asks it for each slice, and the
//! stacked coverage is meshed by `geom`'s isosurface at half coverage. So the user sees the
//! foam (and later each method's structure) in 3D before printing.

use geom::bvh::MeshBvh;
use geom::glam::{DVec2, Vec3};
use geom::grid::Grid3;
use geom::infill::{Infill, LayerQuery};
use geom::raster::PixelGrid;
use std::sync::atomic::{AtomicBool, Ordering};

/// The box of a close-up: its centre and side, mm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CloseupBox {
    /// Centre, mm.
    pub centre: Vec3,
    /// Side, mm. Default value: 12.
    pub side: f32,
    /// Voxel of the sampling, mm. Default value: 0.1.
    pub voxel: f32,
}

impl CloseupBox {
    /// The box's lower and upper corners.
    pub fn corners(&self) -> (Vec3, Vec3) {
        let h = Vec3::splat(0.5 * self.side);
        (self.centre - h, self.centre + h)
    }

    /// Samples along each side (at least 2, at most 256).
    pub fn samples(&self) -> usize {
        ((self.side / self.voxel.max(1e-3)).ceil() as usize).clamp(2, 256)
    }
}

/// Why no close-up came out.
#[derive(Debug, thiserror::Error)]
pub enum CloseupError {
    /// The infill failed on a layer.
    #[error("the {0} infill: {1}")]
    Infill(String, String),
    /// Cancelled.
    #[error("cancelled")]
    Cancelled,
}

/// The structure (the infill and its skin, solid where any of the part is printed) inside
/// `b`, as a mesh.
pub fn structure(
    infill: &mut dyn Infill,
    bvh: &MeshBvh,
    b: &CloseupBox,
    cancel: &AtomicBool,
    progress: &dyn Fn(f32),
) -> Result<geom::Mesh, CloseupError> {
    let (lo, hi) = b.corners();
    let n = b.samples();
    let v = b.side / n as f32;
    infill.prepare(lo, hi);
    let grid = PixelGrid {
        origin: DVec2::new(lo.x as f64, lo.y as f64),
        pixel: v as f64,
        width: n,
        height: n,
        supersample: 1,
    };
    // One sample of padding on every side (empty), so the mesh closes at the box.
    let dims = [n + 2, n + 2, n + 2];
    let origin = lo + Vec3::splat(0.5 * v) - Vec3::splat(v);
    let mut g = Grid3::filled(origin, v, dims, 1.0f32);
    for k in 0..n {
        if cancel.load(Ordering::Relaxed) {
            return Err(CloseupError::Cancelled);
        }
        let z = (lo.z + (k as f32 + 0.5) * v) as f64;
        let samples = grid.samples(&bvh.section(z));
        let q = LayerQuery {
            grid: &grid,
            index: k,
            z,
            inside: &samples,
        };
        let c = infill
            .layer(&q)
            .map_err(|e| CloseupError::Infill(infill.name().into(), e.to_string()))?;
        for r in 0..n {
            for col in 0..n {
                let i = r * n + col;
                let solid =
                    c.infill.get(i).copied().unwrap_or(0) + c.skin.get(i).copied().unwrap_or(0) > 0;
                let at = g.index(col + 1, r + 1, k + 1);
                // Inside is below the level for `geom::isosurface`.
                g.data[at] = if solid { -1.0 } else { 1.0 };
            }
        }
        progress((k + 1) as f32 / n as f32);
    }
    Ok(geom::isosurface::extract(&g, 0.0))
}
