//! The literal foam kernel (`shaders/foam.wgsl`) over a slice's pixel grid, and foam's WGSL
//! sources (the tiled fast path's kernel, `shaders/foam_tiles.wgsl`, runs from
//! [`crate::slice`]).

use crate::{EvalError, FoamError, FoamParams};
use geom::gpu::{Gpu, GpuError};

/// WGSL source of the literal foam kernel (`slice`).
pub const SHADER: &str = include_str!("../../../shaders/foam.wgsl");

/// WGSL source of the tiled fast path's kernel (`tiles`).
pub const TILES_SHADER: &str = include_str!("../../../shaders/foam_tiles.wgsl");

/// foam's WGSL files, by name (for validation and for kernels).
pub const SHADERS: &[(&str, &str)] = &[("foam.wgsl", SHADER), ("foam_tiles.wgsl", TILES_SHADER)];

/// The parameter block (`Params`) of `shaders/foam.wgsl`; its layout is checked against the
/// WGSL by `crates/foam/tests/foam_gpu_layout.rs`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SliceParams {
    /// Coarse cell, mm.
    pub cell: f32,
    /// Beam radius τ, mm.
    pub radius: f32,
    /// Seeds per mm³.
    pub density: f32,
    /// The slice's height, mm.
    pub z: f32,
    /// Global seed of the hash.
    pub seed: u32,
    /// Columns and rows of the slice.
    pub nx: u32,
    /// Rows of the slice.
    pub ny: u32,
    /// Seeds a pixel may gather before the kernel gives up (its array's size).
    pub max_seeds: u32,
}

/// The parameter block (`Params`) of `shaders/foam_tiles.wgsl`; its layout is checked
/// against the WGSL by `crates/foam/tests/foam_gpu_layout.rs`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TilesParams {
    /// x, y of the sample grid's origin (mm).
    pub ox: f32,
    /// y of the origin, mm.
    pub oy: f32,
    /// Sample spacing (pixel / s), mm.
    pub sub: f32,
    /// The slice's height, mm.
    pub z: f32,
    /// τ, the beams' radius, mm.
    pub tau: f32,
    /// Samples per pixel along each axis (≤ 5).
    pub s: u32,
    /// Tiles in the data buffer.
    pub n_tiles: u32,
    /// Workgroups along x of the dispatch.
    pub wg_x: u32,
    /// Word offsets into the data buffer.
    pub off_cands: u32,
    /// Where the edges start.
    pub off_edges: u32,
    /// Where the inside masks start.
    pub off_masks: u32,
    /// Padding to 16 bytes.
    pub pad: u32,
}

/// Evaluates Algorithm 1 at every (xs[i], ys[j], z) on the GPU: 1 solid, 0 void, row-major
/// (x fastest). The kernel draws seeds at the uniform density of an aperiodic foam: a graded
/// or periodic foam is refused ([`FoamError::GpuUnsupported`]), as is a pixel that gathered
/// more seeds than the kernel holds (512).
pub fn eval_slice(
    gpu: &Gpu,
    p: &FoamParams,
    xs: &[f32],
    ys: &[f32],
    z: f32,
) -> Result<Vec<bool>, EvalError> {
    if p.grading.is_some() {
        return Err(FoamError::GpuUnsupported("graded").into());
    }
    if p.period.is_some() {
        return Err(FoamError::GpuUnsupported("periodic").into());
    }
    let k = gpu.kernel("foam.slice", SHADER, "slice");
    let params = SliceParams {
        cell: p.cell,
        radius: p.radius,
        density: p.density,
        z,
        seed: p.seed,
        nx: xs.len() as u32,
        ny: ys.len() as u32,
        max_seeds: 512,
    };
    let coords: Vec<f32> = xs.iter().chain(ys).copied().collect();
    let wg = [xs.len().div_ceil(8) as u32, ys.len().div_ceil(8) as u32, 1];
    let v = k.run_with(
        gpu,
        &params,
        &[bytemuck::cast_slice(&coords)],
        xs.len() * ys.len(),
        wg,
    )?;
    if v.contains(&2.0) {
        return Err(GpuError::Readback(
            "foam kernel: too many seeds around a pixel (density too high for the literal kernel)"
                .into(),
        )
        .into());
    }
    Ok(v.into_iter().map(|x| x == 1.0).collect())
}
