//! `--export-mesh`: the printed part (the infill and its skin, without the SLA supports, which
//! an FDM slicer makes its own) as a watertight triangle mesh, for users who slice in
//! PrusaSlicer, Cura or Orca. The infill's coverage is sampled layer by layer on a voxel grid
//! of `--mesh-voxel` (2×2 samples per voxel in x and y, so the level set is smooth) and
//! meshed by `geom::isosurface`'s streaming sweep, so memory stays one layer plus the mesh.
//! The triangle count is estimated from a few layers first, and a mesh beyond
//! `--max-triangles` is refused before the sweep.

use crate::SliceError;
use geom::bvh::MeshBvh;
use geom::infill::Infill;
use geom::raster::{LayerPlan, PixelGrid};
use serde::Serialize;
use std::path::Path;

/// What the export wrote.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct MeshReport {
    /// The mesh file.
    pub path: String,
    /// The voxel it was sampled on, mm.
    pub voxel_mm: f64,
    /// Triangles written.
    pub triangles: usize,
    /// Vertices written.
    pub vertices: usize,
    /// The count estimated before the work (checked against `--max-triangles`).
    pub estimated_triangles: usize,
    /// The mesh's enclosed volume, mm³.
    pub volume_mm3: f64,
}

/// The voxel grid of the export: the part's box with one empty voxel around it, so that the
/// surface closes.
fn voxels(bvh: &MeshBvh, voxel: f64) -> (PixelGrid, LayerPlan) {
    let b = bvh.mesh().bounds();
    let grid = PixelGrid::covering(b, voxel, 1, 2);
    let plan = LayerPlan::new(b.min.z as f64 - voxel, b.max.z as f64 + voxel, voxel);
    (grid, plan)
}

/// Layer k of the export as field values (negative inside): ½ − the voxel's solid share.
fn layer(
    infill: &mut dyn Infill,
    bvh: &MeshBvh,
    grid: &PixelGrid,
    plan: &LayerPlan,
    k: usize,
    out: &mut [f32],
) -> Result<(), SliceError> {
    let z = plan.z(k);
    let b = bvh.mesh().bounds();
    infill.prepare(
        geom::glam::Vec3::new(b.min.x, b.min.y, z as f32),
        geom::glam::Vec3::new(b.max.x, b.max.y, z as f32),
    );
    let c = crate::raw_layer(grid, bvh, infill, k, z)?;
    let full = (grid.supersample * grid.supersample) as f32;
    for (i, o) in out.iter_mut().enumerate() {
        let s = c.infill[i] + c.skin.get(i).copied().unwrap_or(0);
        *o = 0.5 - (s as f32 / full).min(1.0);
    }
    Ok(())
}

/// Triangles the sweep will make, from `n` evenly spaced layers: two per voxel the surface
/// crosses within a layer, counted on the x and y edges (a lower bound for thin structures
/// crossed in z too, so the count is doubled).
fn estimate(
    infill: &mut dyn Infill,
    bvh: &MeshBvh,
    grid: &PixelGrid,
    plan: &LayerPlan,
    n: usize,
) -> Result<usize, SliceError> {
    let (w, h) = (grid.width, grid.height);
    let mut vals = vec![0f32; w * h];
    let n = n.min(plan.count).max(1);
    let mut crossed = 0usize;
    for s in 0..n {
        let k = (s * plan.count + plan.count / 2) / n;
        layer(infill, bvh, grid, plan, k.min(plan.count - 1), &mut vals)?;
        for y in 0..h {
            for x in 0..w {
                let v = vals[y * w + x] < 0.0;
                let right = x + 1 < w && (vals[y * w + x + 1] < 0.0) != v;
                let up = y + 1 < h && (vals[(y + 1) * w + x] < 0.0) != v;
                crossed += (right || up) as usize;
            }
        }
    }
    Ok((4.0 * crossed as f64 * plan.count as f64 / n as f64) as usize)
}

/// The estimated triangle count, refused above `max_triangles` (before any other work).
pub(crate) fn check(
    infill: &mut dyn Infill,
    bvh: &MeshBvh,
    voxel: f64,
    max_triangles: usize,
) -> Result<usize, SliceError> {
    let (grid, plan) = voxels(bvh, voxel);
    let estimated = estimate(infill, bvh, &grid, &plan, 8)?;
    if estimated > max_triangles {
        return Err(SliceError::Option(format!(
            "--export-mesh: about {estimated} triangles at --mesh-voxel {voxel} mm, more than --max-triangles {max_triangles} (a desktop slicer opens a few tens of millions): use a larger --mesh-voxel or raise --max-triangles; nothing was written"
        )));
    }
    Ok(estimated)
}

/// Writes the printed part of `infill` in the part of `bvh` as a mesh at `path`.
pub(crate) fn write(
    infill: &mut dyn Infill,
    bvh: &MeshBvh,
    path: &Path,
    voxel: f64,
    estimated: usize,
) -> Result<MeshReport, SliceError> {
    let (grid, plan) = voxels(bvh, voxel);
    let cells = grid.width as u64 * grid.height as u64 * plan.count as u64;
    if cells > 50_000_000_000 {
        return Err(SliceError::Option(format!(
            "--mesh-voxel {voxel} mm: {} × {} × {} voxels is beyond any mesh; use a larger --mesh-voxel",
            grid.width, grid.height, plan.count
        )));
    }
    let origin = grid.pixel_centre(0, 0);
    let origin = geom::glam::Vec3::new(origin.x as f32, origin.y as f32, plan.z(0) as f32);
    let mut failed: Option<SliceError> = None;
    let mesh = geom::isosurface::extract_layers(
        origin,
        voxel as f32,
        [grid.width, grid.height, plan.count],
        0.0,
        |k, out| {
            if failed.is_none()
                && let Err(e) = layer(infill, bvh, &grid, &plan, k, out)
            {
                failed = Some(e);
            }
            if failed.is_some() {
                out.fill(1.0);
            }
        },
    );
    if let Some(e) = failed {
        return Err(e);
    }
    if crate::cancelled() {
        return Err(SliceError::Interrupted);
    }
    geom::io::save(&mesh, path)?;
    Ok(MeshReport {
        path: path.display().to_string(),
        voxel_mm: voxel,
        triangles: mesh.triangles.len(),
        vertices: mesh.positions.len(),
        estimated_triangles: estimated,
        volume_mm3: mesh.signed_volume(),
    })
}
