//! Implicit fields: `eval(p) < 0` inside, in millimetres, with CSG combinators.

use crate::gpu::{self, Gpu, GpuError};
use crate::grid::Grid3;
use glam::Vec3;
use rayon::prelude::*;

/// The arithmetic a field's CPU twin is written in: `f32` to match its WGSL kernel bit for
/// bit, or `f64` where a sample lies so near zero that the kernel's rounding decides its side
/// (the twins then take the point's own f64 weights, see [`Real::PRECISE`]).
pub trait Real:
    Copy
    + PartialOrd
    + std::ops::Add<Output = Self>
    + std::ops::Sub<Output = Self>
    + std::ops::Mul<Output = Self>
    + std::ops::Div<Output = Self>
    + std::ops::Neg<Output = Self>
{
    /// `f64`: weights from the point itself, not the kernel's `f32` ones.
    const PRECISE: bool;
    /// From the kernel's `f32`.
    fn of(x: f32) -> Self;
    /// From an `f64` (rounded for `f32`).
    fn of64(x: f64) -> Self;
    /// 2π.
    fn tau() -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// The larger of the two.
    fn max(self, o: Self) -> Self;
    /// The smaller of the two.
    fn min(self, o: Self) -> Self;
    /// ⌊x⌋.
    fn floor(self) -> Self;
    /// cos x.
    fn cos(self) -> Self;
    /// sin x.
    fn sin(self) -> Self;
    /// √x.
    fn sqrt(self) -> Self;
    /// x truncated to an index, as WGSL's `u32(x)` for x ≥ 0.
    fn index(self) -> usize;
}

macro_rules! real {
    ($t:ident, $precise:expr, $tau:expr) => {
        impl Real for $t {
            const PRECISE: bool = $precise;
            fn of(x: f32) -> $t {
                x as $t
            }
            fn of64(x: f64) -> $t {
                x as $t
            }
            fn tau() -> $t {
                $tau
            }
            fn abs(self) -> $t {
                $t::abs(self)
            }
            fn max(self, o: $t) -> $t {
                $t::max(self, o)
            }
            fn min(self, o: $t) -> $t {
                $t::min(self, o)
            }
            fn floor(self) -> $t {
                $t::floor(self)
            }
            fn cos(self) -> $t {
                $t::cos(self)
            }
            fn sin(self) -> $t {
                $t::sin(self)
            }
            fn sqrt(self) -> $t {
                $t::sqrt(self)
            }
            fn index(self) -> usize {
                self as usize
            }
        }
    };
}
real!(f32, false, std::f32::consts::TAU);
real!(f64, true, std::f64::consts::TAU);

/// A scalar field over space, negative inside the solid it describes.
pub trait Field: Sync {
    /// The field's value at `p` (mm): negative inside, positive outside (in mm for distance
    /// fields).
    fn eval(&self, p: Vec3) -> f32;

    /// The field along a row of x values at (y, z), into `out`. Equal to calling
    /// [`Self::eval`] per point; fields with a cheaper row form override it.
    fn eval_row(&self, xs: &[f32], y: f32, z: f32, out: &mut [f32]) {
        for (o, &x) in out.iter_mut().zip(xs) {
            *o = self.eval(Vec3::new(x, y, z));
        }
    }

    /// The field in f64 at a point given in f64: where a sign decided in f32 must not
    /// depend on the device ([`crate::infill::FieldInfill`] decides samples within 1e-5 of
    /// zero with it). Fields with an f64 form override it.
    fn eval_precise(&self, p: glam::DVec3) -> f64 {
        self.eval(p.as_vec3()) as f64
    }

    /// Union with another field (min).
    fn union<B: Field>(self, b: B) -> Union<Self, B>
    where
        Self: Sized,
    {
        Union(self, b)
    }
    /// Intersection with another field (max).
    fn intersect<B: Field>(self, b: B) -> Intersection<Self, B>
    where
        Self: Sized,
    {
        Intersection(self, b)
    }
    /// This solid minus `b`.
    fn subtract<B: Field>(self, b: B) -> Difference<Self, B>
    where
        Self: Sized,
    {
        Difference(self, b)
    }
    /// Grown by `d` mm (shrunk for d < 0); exact for distance fields.
    fn offset(self, d: f32) -> Offset<Self>
    where
        Self: Sized,
    {
        Offset(self, d)
    }
    /// A shell of thickness `t` mm centred on the zero set.
    fn shell(self, t: f32) -> Shell<Self>
    where
        Self: Sized,
    {
        Shell(self, t)
    }
}

impl<F: Fn(Vec3) -> f32 + Sync> Field for F {
    fn eval(&self, p: Vec3) -> f32 {
        self(p)
    }
}

/// The union of two fields, min(a, b): made by [`Field::union`].
pub struct Union<A, B>(pub A, pub B);
/// The intersection of two fields, max(a, b): made by [`Field::intersect`].
pub struct Intersection<A, B>(pub A, pub B);
/// The first solid minus the second, max(a, −b): made by [`Field::subtract`].
pub struct Difference<A, B>(pub A, pub B);
/// A field minus a distance in mm, f − d: made by [`Field::offset`].
pub struct Offset<A>(pub A, pub f32);
/// A shell of a thickness in mm, |f| − t/2: made by [`Field::shell`].
pub struct Shell<A>(pub A, pub f32);

impl<A: Field, B: Field> Field for Union<A, B> {
    fn eval(&self, p: Vec3) -> f32 {
        self.0.eval(p).min(self.1.eval(p))
    }
}
impl<A: Field, B: Field> Field for Intersection<A, B> {
    fn eval(&self, p: Vec3) -> f32 {
        self.0.eval(p).max(self.1.eval(p))
    }
}
impl<A: Field, B: Field> Field for Difference<A, B> {
    fn eval(&self, p: Vec3) -> f32 {
        self.0.eval(p).max(-self.1.eval(p))
    }
}
impl<A: Field> Field for Offset<A> {
    fn eval(&self, p: Vec3) -> f32 {
        self.0.eval(p) - self.1
    }
}
impl<A: Field> Field for Shell<A> {
    fn eval(&self, p: Vec3) -> f32 {
        self.0.eval(p).abs() - 0.5 * self.1
    }
}

/// A ball: exact signed distance.
#[derive(Clone, Copy, Debug)]
pub struct Sphere {
    /// The centre, mm.
    pub center: Vec3,
    /// The radius, mm.
    pub radius: f32,
}

impl Field for Sphere {
    fn eval(&self, p: Vec3) -> f32 {
        (p - self.center).length() - self.radius
    }
}

/// A sampled field, trilinearly interpolated and clamped at the border.
impl Field for Grid3<f32> {
    fn eval(&self, p: Vec3) -> f32 {
        self.sample_trilinear(p)
    }
}

/// Schwarz P, the triply periodic minimal surface: cos(2πx/P) + cos(2πy/P) + cos(2πz/P) − level.
/// Its twin kernel is `shaders/schwarz_p.wgsl`.
#[derive(Clone, Copy, Debug)]
pub struct SchwarzP {
    /// Period P in mm.
    pub period: f32,
    /// Iso level (0: the minimal surface, equal volumes on both sides).
    pub level: f32,
}

/// The parameter block (`Params`) of `shaders/schwarz_p.wgsl`, for both its kernels; its
/// layout is checked against the WGSL by `crates/geom/tests/gpu_layout.rs`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SchwarzPParams {
    /// 1 / period (mm⁻¹).
    pub inv_period: f32,
    /// Iso level, as [`SchwarzP::level`].
    pub level: f32,
    /// Grid mode: the number of x coordinates.
    pub nx: u32,
    /// Grid mode: the number of y coordinates.
    pub ny: u32,
    /// Grid mode: the number of z coordinates.
    pub nz: u32,
    /// Point mode: the number of points.
    pub count: u32,
    /// Padding to 32 bytes, a whole number of 16-byte uniform rows (0).
    pub _pad0: u32,
    /// Padding to 32 bytes, a whole number of 16-byte uniform rows (0).
    pub _pad1: u32,
}

#[inline]
fn wave(x: f32, inv_period: f32) -> f32 {
    let t = x * inv_period;
    (std::f32::consts::TAU * (t - t.floor())).cos()
}

impl SchwarzP {
    fn inv_period(&self) -> f32 {
        1.0 / self.period
    }

    fn params(&self, n: [usize; 3], count: usize) -> SchwarzPParams {
        SchwarzPParams {
            inv_period: self.inv_period(),
            level: self.level,
            nx: n[0] as u32,
            ny: n[1] as u32,
            nz: n[2] as u32,
            count: count as u32,
            _pad0: 0,
            _pad1: 0,
        }
    }

    /// The field over the grid `xs × ys × zs` (x fastest) on the GPU. Splits into z-slabs
    /// that fit the device's storage-buffer limit.
    fn eval_grid_gpu(
        &self,
        gpu: &Gpu,
        xs: &[f32],
        ys: &[f32],
        zs: &[f32],
    ) -> Result<Vec<f32>, GpuError> {
        let k = gpu.kernel("geom.schwarz_p.grid", gpu::SCHWARZ_P, "grid");
        let layer = xs.len() * ys.len();
        let slab = (gpu.max_f32_per_buffer() / layer.max(1)).clamp(1, zs.len().max(1));
        let mut out = Vec::with_capacity(layer * zs.len());
        for zc in zs.chunks(slab) {
            let coords: Vec<f32> = xs.iter().chain(ys).chain(zc).copied().collect();
            let n = [xs.len(), ys.len(), zc.len()];
            let wg = [
                xs.len().div_ceil(8) as u32,
                ys.len().div_ceil(8) as u32,
                zc.len() as u32,
            ];
            out.extend(k.run_with(
                gpu,
                &self.params(n, 0),
                &[bytemuck::cast_slice(&coords)],
                layer * zc.len(),
                wg,
            )?);
        }
        Ok(out)
    }

    /// The field at arbitrary points on the GPU.
    pub fn eval_points_gpu(&self, gpu: &Gpu, points: &[Vec3]) -> Result<Vec<f32>, GpuError> {
        let k = gpu.kernel("geom.schwarz_p.points", gpu::SCHWARZ_P, "points");
        let flat: Vec<f32> = points.iter().flat_map(|p| p.to_array()).collect();
        k.run_with(
            gpu,
            &self.params([0; 3], points.len()),
            &[bytemuck::cast_slice(&flat)],
            points.len(),
            gpu::dispatch_1d(points.len(), 64),
        )
    }

    /// The field over a grid: on the GPU when one is given, else with rayon on the CPU.
    pub fn sample(
        &self,
        gpu: Option<&Gpu>,
        origin: Vec3,
        spacing: f32,
        dims: [usize; 3],
    ) -> Grid3<f32> {
        let axes = Grid3::<f32>::axes(origin, spacing, dims);
        if let Some(g) = gpu
            && let Ok(data) = self.eval_grid_gpu(g, &axes[0], &axes[1], &axes[2])
        {
            return Grid3 {
                origin,
                spacing,
                dims,
                data,
            };
        }
        let mut data = vec![0f32; dims[0] * dims[1] * dims[2]];
        data.par_chunks_mut(dims[0].max(1))
            .enumerate()
            .for_each(|(r, row)| {
                self.eval_row(&axes[0], axes[1][r % dims[1]], axes[2][r / dims[1]], row)
            });
        Grid3 {
            origin,
            spacing,
            dims,
            data,
        }
    }
}

impl crate::infill::GpuField for SchwarzP {
    fn eval_points_gpu(&self, gpu: &Gpu, points: &[Vec3]) -> Result<Vec<f32>, GpuError> {
        SchwarzP::eval_points_gpu(self, gpu, points)
    }
}

impl Field for SchwarzP {
    fn eval_precise(&self, p: glam::DVec3) -> f64 {
        let w = |x: f64| (std::f64::consts::TAU * x / self.period as f64).cos();
        w(p.x) + w(p.y) + w(p.z) - self.level as f64
    }

    fn eval(&self, p: Vec3) -> f32 {
        let ip = self.inv_period();
        wave(p.x, ip) + wave(p.y, ip) + wave(p.z, ip) - self.level
    }

    /// Separable: the y and z terms once per row (same operations and order as `eval`).
    fn eval_row(&self, xs: &[f32], y: f32, z: f32, out: &mut [f32]) {
        let ip = self.inv_period();
        let (wy, wz) = (wave(y, ip), wave(z, ip));
        for (o, &x) in out.iter_mut().zip(xs) {
            *o = wave(x, ip) + wy + wz - self.level;
        }
    }
}
