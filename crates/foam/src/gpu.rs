//! The literal foam kernel (`shaders/foam.wgsl`) over a slice's pixel grid.

use crate::FoamParams;
use geom::gpu::{Gpu, GpuError, Kernel};
use std::sync::OnceLock;

/// WGSL source of the foam kernels.
pub const SHADER: &str = geom::gpu::SHADERS[1].1;

/// Evaluates Algorithm 1 at every (xs[i], ys[j], z) on the GPU: 1 solid, 0 void, row-major
/// (x fastest). Errors if a pixel gathered more seeds than the kernel holds (512).
pub fn eval_slice(
    gpu: &Gpu,
    p: &FoamParams,
    xs: &[f32],
    ys: &[f32],
    z: f32,
) -> Result<Vec<bool>, GpuError> {
    static K: OnceLock<Kernel> = OnceLock::new();
    let k = K.get_or_init(|| Kernel::new(gpu, SHADER, "slice"));
    let params: [u32; 8] = [
        p.cell.to_bits(),
        p.radius.to_bits(),
        p.density.to_bits(),
        z.to_bits(),
        p.seed,
        xs.len() as u32,
        ys.len() as u32,
        512,
    ];
    let coords: Vec<f32> = xs.iter().chain(ys).copied().collect();
    let wg = [xs.len().div_ceil(8) as u32, ys.len().div_ceil(8) as u32, 1];
    let v = k.run(
        gpu,
        bytemuck::cast_slice(&params),
        bytemuck::cast_slice(&coords),
        xs.len() * ys.len(),
        wg,
    )?;
    if v.iter().any(|&x| x == 2.0) {
        return Err(GpuError::Readback(
            "foam kernel: too many seeds around a pixel (density too high for the literal kernel)"
                .into(),
        ));
    }
    Ok(v.into_iter().map(|x| x == 1.0).collect())
}
