//! The graded TPMS field (eq. 1 and 5): F(x) = cos(2πx/P(x)) + cos(2πy/P(x)) +
//! γ(x)·cos(2πz/P(x)) for Schwarz P, with P, γ and the channel's half width sampled on a
//! design grid and interpolated trilinearly; the gyroid and the diamond surface through the
//! same machinery (γ scales the amplitude of the z wave: cos Z → γ cos Z, sin Z → γ sin Z,
//! which for Schwarz P is eq. 5 exactly).
//!
//! The grid holds the frequency 1/P rather than P, so the phase is one multiply and a
//! `floor` (reduced exactly before `cos`, as `shaders/schwarz_p.wgsl` does) on the CPU and on
//! the device alike.
//!
//! Its forms ([`Form`]): the solid {F > t} and the sheet {|F| < t} on the raw function (the
//! reference volume fractions are for these), and the injection channel of §4.3: the points
//! whose first-order distance |F|/|∇F| to the zero set is below the local half width w/2
//! (the envelope of spheres of diameter w about TP, to first order), deeper than the printed
//! shell; its print is the shell within T of the part's surface united with walls T_wall
//! thick around the channel. ∇F is taken at a locally constant period.
//!
//! [`Hole`]s (the entry hole and the air vents of §4.3) bore through the print into the
//! channel: injected volume in the channel form, carved from the print, which prints a sleeve
//! T_wall thick around each bore wherever it is not channel.
//!
//! [`Field::eval`] (f32) is the CPU twin of `shaders/tpms.wgsl`: the same operations in the
//! same order; [`Field::eval_precise`] the same formula in f64 (the slicer decides samples
//! within 1e-5 of zero with it).

use geom::field::{Field, Real};
use geom::glam::{DVec3, Vec3};
use geom::gpu::{Gpu, GpuError};
use geom::grid::Grid3;
use geom::infill::GpuField;

/// WGSL source of the TPMS field (`points`).
pub const SHADER: &str = include_str!("../../../shaders/tpms.wgsl");

/// tpms's WGSL files, by name.
pub const SHADERS: &[(&str, &str)] = &[("tpms.wgsl", SHADER)];

/// Which triply periodic surface.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Surface {
    /// Schwarz P: cos X + cos Y + γ cos Z (the paper's choice, eq. 5).
    #[default]
    SchwarzP,
    /// The gyroid: sin X cos Y + sin Y γ cos Z + γ sin Z cos X.
    Gyroid,
    /// The Schwarz diamond: sin X sin Y γ sin Z + sin X cos Y γ cos Z + cos X sin Y γ cos Z +
    /// cos X cos Y γ sin Z.
    Diamond,
}

impl Surface {
    fn code(self) -> u32 {
        match self {
            Surface::SchwarzP => 0,
            Surface::Gyroid => 1,
            Surface::Diamond => 2,
        }
    }
}

/// What the field's negative side is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Form {
    /// {F > t}: the value t − F.
    Solid {
        /// The level t.
        level: f32,
    },
    /// {|F| < t}: the value |F| − t.
    Sheet {
        /// The level t.
        level: f32,
    },
    /// The injected volume (§4.3): max(|F|/|∇F| − w/2, d + T), d the part's signed distance.
    Channel {
        /// The printed shell T between channel and outside, mm.
        shell_mm: f32,
    },
    /// What is printed: min(the channel's walls, −d − T), the walls being the points between
    /// w/2 and w/2 + T_wall from the zero set.
    Print {
        /// The printed shell T between channel and outside, mm.
        shell_mm: f32,
        /// The channel's wall thickness T_wall, mm.
        wall_mm: f32,
    },
}

/// The parameter block (`Params`) of `shaders/tpms.wgsl`; its layout is checked against the
/// WGSL by `crates/tpms/tests/field_gpu.rs`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct TpmsParams {
    /// The design grid's first node, mm.
    pub design_lo: [f32; 3],
    /// Its spacing, mm.
    pub design_h: f32,
    /// Its nodes along x, y, z (each ≥ 2).
    pub design_dims: [u32; 3],
    /// 0 Schwarz P, 1 gyroid, 2 diamond.
    pub surface: u32,
    /// The signed-distance grid's first node, mm.
    pub sdf_lo: [f32; 3],
    /// Its spacing, mm.
    pub sdf_h: f32,
    /// Its nodes along x, y, z (each ≥ 2).
    pub sdf_dims: [u32; 3],
    /// 0 solid, 1 sheet, 2 channel, 3 print.
    pub form: u32,
    /// The level t of the solid and sheet forms.
    pub level: f32,
    /// The shell T, mm.
    pub shell: f32,
    /// The wall T_wall, mm.
    pub wall: f32,
    /// Points to evaluate.
    pub count: u32,
    /// Bores through the print (the entry hole and the vents, §4.3), 8 floats each in the
    /// holes buffer.
    pub holes: u32,
    /// Padding to the WGSL struct's 16-byte size.
    pub pad: [u32; 3],
}

/// A bore through the print into the channel (an entry hole or an air vent, §4.3): the
/// points within `radius` of the segment `a`–`b` (a capsule). In the channel form it is
/// injected volume (inside the part); in the print form it is carved out, and a sleeve of the
/// wall thickness T_wall around it is printed wherever it is not channel, so that a bore that
/// crosses a cavity between channel walls does not open that cavity.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Hole {
    /// One end, mm.
    pub a: Vec3,
    /// The other end, mm.
    pub b: Vec3,
    /// The radius, mm.
    pub radius: f32,
}

/// The distance (mm) from `p` to the nearest of the bores in `holes` (8 floats each: a,
/// radius, b, 0), negative inside one; 1e30 when there is none.
fn bores<T: Real>(holes: &[f32], p: [T; 3]) -> T {
    holes
        .chunks_exact(8)
        .fold(T::of(1e30), |best, h| best.min(bore(h, p)))
}

/// The distance (mm) from `p` to the bore `h` (8 floats: a, radius, b, 0), negative inside.
fn bore<T: Real>(h: &[f32], p: [T; 3]) -> T {
    let (dx, dy, dz) = (p[0] - T::of(h[0]), p[1] - T::of(h[1]), p[2] - T::of(h[2]));
    let (ex, ey, ez) = (
        T::of(h[4]) - T::of(h[0]),
        T::of(h[5]) - T::of(h[1]),
        T::of(h[6]) - T::of(h[2]),
    );
    let ee = (ex * ex + ey * ey + ez * ez).max(T::of(1e-12));
    let t = ((dx * ex + dy * ey + dz * ez) / ee)
        .max(T::of(0.0))
        .min(T::of(1.0));
    let (qx, qy, qz) = (dx - t * ex, dy - t * ey, dz - t * ez);
    (qx * qx + qy * qy + qz * qz).sqrt() - T::of(h[3])
}

/// The bores near each cell of a coarse grid: a vent plan has hundreds of bores, and a point
/// needs only those closer than the value they could change (see [`TpmsField::value`]).
/// Each cell lists every bore within [`BoreIndex::COVER`] of it; a point whose threshold is
/// larger reads them all. The minimum over the bores it reads is then the same float as
/// over all (a min does not round), so the field is the kernel's, which reads them all.
#[derive(Clone, Debug, Default)]
struct BoreIndex(geom::bins::BoxBins);

impl BoreIndex {
    /// The cell's edge and the distance its lists cover, mm.
    const COVER: f32 = 4.0;

    fn new(holes: &[f32]) -> BoreIndex {
        // Each bore's box, widened by the cover and a rounding margin.
        let pad = |h: &[f32]| h[3] + Self::COVER + 0.01;
        let boxes: Vec<([f64; 3], [f64; 3])> = holes
            .chunks_exact(8)
            .map(|h| {
                (
                    [0, 1, 2].map(|a| (h[a].min(h[4 + a]) - pad(h)) as f64),
                    [0, 1, 2].map(|a| (h[a].max(h[4 + a]) + pad(h)) as f64),
                )
            })
            .collect();
        BoreIndex(geom::bins::BoxBins::new(&boxes, Self::COVER as f64))
    }

    /// [`bores`] of `holes` at `p` where only a value below `threshold` matters: exactly it
    /// when it is below, else it or another value not below `threshold` (1e30 where no bore
    /// is within the cover).
    fn near<T: Real>(&self, holes: &[f32], p: [T; 3], threshold: T) -> T {
        if holes.is_empty() {
            return T::of(1e30);
        }
        // (A NaN threshold reads them all too.)
        let covered = threshold <= T::of(Self::COVER);
        if !covered {
            return bores(holes, p);
        }
        let b = &self.0;
        let mut ijk = [0usize; 3];
        for a in 0..3 {
            let c = ((p[a] - T::of64(b.lo[a])) / T::of64(b.size)).floor();
            let inside = c >= T::of(0.0) && c < T::of(b.dims[a] as f32);
            if !inside {
                // Outside every widened box: no bore within the cover.
                return T::of(1e30);
            }
            ijk[a] = c.index();
        }
        b.items(ijk).iter().fold(T::of(1e30), |best, &id| {
            let i = id as usize * 8;
            best.min(bore(&holes[i..i + 8], p))
        })
    }
}

/// The design: per node of a grid, the period P (mm), γ and the channel's width w (mm).
#[derive(Clone, Debug)]
pub struct Design {
    /// P(x), mm.
    pub period: Grid3<f32>,
    /// γ(x) (1: the plain surface).
    pub gamma: Vec<f32>,
    /// w(x), the channel's width (diameter), mm.
    pub width: Vec<f32>,
}

impl Design {
    /// A uniform design of period `period` mm, γ = 1 and width `width` mm on a 2 × 2 × 2 grid
    /// covering `lo`..`hi`.
    pub fn uniform(lo: Vec3, hi: Vec3, period: f32, width: f32) -> Design {
        let h = (hi - lo).max_element().max(1e-3);
        Design {
            period: Grid3::filled(lo, h, [2, 2, 2], period),
            gamma: vec![1.0; 8],
            width: vec![width; 8],
        }
    }
}

/// The graded TPMS field of a [`Design`], in one [`Form`], inside a part whose signed
/// distance a grid samples.
#[derive(Clone, Debug)]
pub struct TpmsField {
    params: TpmsParams,
    /// Per design node: 1/P, γ, w/2, 0.
    design: Vec<f32>,
    /// The part's distance samples, shared by the forms and designs made from this field
    /// (on a 150 mm part they are over 100 MB; a repair makes a field every step).
    sdf: std::sync::Arc<[f32]>,
    /// The bores, 8 floats each (a, radius, b, 0).
    holes: Vec<f32>,
    /// The bores near each cell, for the CPU twin.
    bore_index: std::sync::Arc<BoreIndex>,
}

/// The lower node (as T) and the upper node's weight along one axis (the kernel's `axis`).
fn axis<T: Real>(x: T, lo: f32, h: f32, n: u32) -> (T, T) {
    let c = (x - T::of(lo)) / T::of(h);
    let hi = T::of((n - 1) as f32);
    let c = if c < T::of(0.0) {
        T::of(0.0)
    } else if c > hi {
        hi
    } else {
        c
    };
    let i = c.floor().min(T::of((n - 2) as f32));
    (i, c - i)
}

/// Trilinear interpolation of channel `ch` of `data` (`stride` values per node).
fn trilinear<T: Real>(
    data: &[f32],
    stride: usize,
    ch: usize,
    lo: [f32; 3],
    h: f32,
    n: [u32; 3],
    p: [T; 3],
) -> T {
    let (ax, ay, az) = (
        axis(p[0], lo[0], h, n[0]),
        axis(p[1], lo[1], h, n[1]),
        axis(p[2], lo[2], h, n[2]),
    );
    let (i, j, k) = (ax.0.index(), ay.0.index(), az.0.index());
    let (nx, ny) = (n[0] as usize, n[1] as usize);
    let d = |b: usize| T::of(data[b]);
    let row = |jj: usize, kk: usize| {
        let b = ((kk * ny + jj) * nx + i) * stride + ch;
        d(b) + (d(b + stride) - d(b)) * ax.1
    };
    let (x00, x10, x01, x11) = (row(j, k), row(j + 1, k), row(j, k + 1), row(j + 1, k + 1));
    let y0 = x00 + (x10 - x00) * ay.1;
    let y1 = x01 + (x11 - x01) * ay.1;
    y0 + (y1 - y0) * az.1
}

/// 2π·fract(x f).
fn phase<T: Real>(x: T, f: T) -> T {
    let t = x * f;
    T::tau() * (t - t.floor())
}

/// F and |∇F|/(2πf) at a locally constant frequency `f` and amplitude `g`.
fn tpms<T: Real>(surface: u32, p: [T; 3], f: T, g: T) -> (T, T) {
    let (a, b, c) = (phase(p[0], f), phase(p[1], f), phase(p[2], f));
    let (ca, sa, cb, sb) = (a.cos(), a.sin(), b.cos(), b.sin());
    let (cc, sc) = (g * c.cos(), g * c.sin());
    let (v, dx, dy, dz) = match surface {
        0 => (ca + cb + cc, -sa, -sb, -sc),
        1 => (
            sa * cb + sb * cc + sc * ca,
            ca * cb - sc * sa,
            cb * cc - sa * sb,
            ca * cc - sb * sc,
        ),
        _ => (
            sa * sb * sc + sa * cb * cc + ca * sb * cc + ca * cb * sc,
            ca * sb * sc + ca * cb * cc - sa * sb * cc - sa * cb * sc,
            sa * cb * sc - sa * sb * cc + ca * cb * cc - ca * sb * sc,
            sa * sb * cc - sa * cb * sc - ca * sb * sc + ca * cb * cc,
        ),
    };
    (v, (dx * dx + dy * dy + dz * dz).sqrt())
}

impl TpmsField {
    /// The field of `design` for `surface` in `form`, inside the part whose signed distance
    /// (negative inside) `sdf` samples (used by the channel and print forms only; each grid
    /// needs ≥ 2 nodes an axis).
    pub fn new(surface: Surface, design: &Design, form: Form, sdf: &Grid3<f32>) -> TpmsField {
        let g = &design.period;
        assert!(
            g.dims.iter().all(|&n| n >= 2) && sdf.dims.iter().all(|&n| n >= 2),
            "the design and distance grids need 2 nodes an axis"
        );
        let data = Self::design_data(design);
        let (code, level, shell, wall) = match form {
            Form::Solid { level } => (0, level, 0.0, 0.0),
            Form::Sheet { level } => (1, level, 0.0, 0.0),
            Form::Channel { shell_mm } => (2, 0.0, shell_mm, 0.0),
            Form::Print { shell_mm, wall_mm } => (3, 0.0, shell_mm, wall_mm),
        };
        TpmsField {
            params: TpmsParams {
                design_lo: g.origin.to_array(),
                design_h: g.spacing,
                design_dims: g.dims.map(|x| x as u32),
                surface: surface.code(),
                sdf_lo: sdf.origin.to_array(),
                sdf_h: sdf.spacing,
                sdf_dims: sdf.dims.map(|x| x as u32),
                form: code,
                level,
                shell,
                wall,
                count: 0,
                holes: 0,
                pad: [0; 3],
            },
            design: data,
            sdf: sdf.data.as_slice().into(),
            holes: Vec::new(),
            bore_index: Default::default(),
        }
    }

    /// Per design node: 1/P, γ, w/2, 0.
    fn design_data(design: &Design) -> Vec<f32> {
        let g = &design.period;
        assert!(
            g.dims.iter().all(|&n| n >= 2),
            "the design grid needs 2 nodes an axis"
        );
        assert_eq!(design.gamma.len(), g.data.len());
        assert_eq!(design.width.len(), g.data.len());
        let mut data = Vec::with_capacity(4 * g.data.len());
        for ((&p, &gm), &w) in g.data.iter().zip(&design.gamma).zip(&design.width) {
            data.extend([1.0 / p, gm, 0.5 * w, 0.0]);
        }
        data
    }

    /// The same surface, form and part for another `design` (sharing the distance samples;
    /// what [`TpmsField::new`] would give), without bores.
    pub fn with_design(&self, design: &Design) -> TpmsField {
        let g = &design.period;
        TpmsField {
            params: TpmsParams {
                design_lo: g.origin.to_array(),
                design_h: g.spacing,
                design_dims: g.dims.map(|x| x as u32),
                holes: 0,
                ..self.params
            },
            design: Self::design_data(design),
            sdf: self.sdf.clone(),
            holes: Vec::new(),
            bore_index: Default::default(),
        }
    }

    /// The same field with `holes` bored through its print into its channel (replacing any
    /// it had).
    pub fn with_holes(&self, holes: &[Hole]) -> TpmsField {
        let mut f = self.clone();
        f.holes = holes
            .iter()
            .flat_map(|h| [h.a.x, h.a.y, h.a.z, h.radius, h.b.x, h.b.y, h.b.z, 0.0])
            .collect();
        f.params.holes = holes.len() as u32;
        f.bore_index = std::sync::Arc::new(BoreIndex::new(&f.holes));
        f
    }

    /// The distance from `p` to the bore `hole` (negative inside it), mm.
    pub fn bore_distance(hole: &Hole, p: Vec3) -> f32 {
        let h = [
            hole.a.x,
            hole.a.y,
            hole.a.z,
            hole.radius,
            hole.b.x,
            hole.b.y,
            hole.b.z,
            0.0,
        ];
        bores(&h, p.to_array())
    }

    /// The part's signed distance (negative inside) as the field samples it, mm.
    pub fn part_distance(&self, p: Vec3) -> f32 {
        let s = &self.params;
        trilinear(&self.sdf, 1, 0, s.sdf_lo, s.sdf_h, s.sdf_dims, p.to_array())
    }

    /// The kernel's parameters.
    pub fn params(&self) -> TpmsParams {
        self.params
    }

    /// The same surface and design in another form.
    pub fn with_form(&self, form: Form) -> TpmsField {
        let mut f = self.clone();
        let (code, level, shell, wall) = match form {
            Form::Solid { level } => (0, level, 0.0, 0.0),
            Form::Sheet { level } => (1, level, 0.0, 0.0),
            Form::Channel { shell_mm } => (2, 0.0, shell_mm, 0.0),
            Form::Print { shell_mm, wall_mm } => (3, 0.0, shell_mm, wall_mm),
        };
        f.params.form = code;
        f.params.level = level;
        f.params.shell = shell;
        f.params.wall = wall;
        f
    }

    /// The raw F(x) (eq. 5) in f64.
    pub fn tpms_value(&self, p: DVec3) -> f64 {
        let q = p.to_array();
        let s = &self.params;
        let d = |ch| {
            trilinear(
                &self.design,
                4,
                ch,
                s.design_lo,
                s.design_h,
                s.design_dims,
                q,
            )
        };
        tpms(s.surface, q, d(0), d(1)).0
    }

    /// The first-order distance |F|/|∇F| to the zero set, mm, and the local half width (f64).
    pub fn distance_and_half_width(&self, p: DVec3) -> (f64, f64) {
        let q = p.to_array();
        let s = &self.params;
        let d = |ch| {
            trilinear(
                &self.design,
                4,
                ch,
                s.design_lo,
                s.design_h,
                s.design_dims,
                q,
            )
        };
        let f: f64 = d(0);
        let (v, g) = tpms(s.surface, q, f, d(1));
        (v.abs() / (std::f64::consts::TAU * f * g).max(1e-6), d(2))
    }

    fn value<T: Real>(&self, p: [T; 3]) -> T {
        let s = &self.params;
        let d = |ch| {
            trilinear(
                &self.design,
                4,
                ch,
                s.design_lo,
                s.design_h,
                s.design_dims,
                p,
            )
        };
        let f = d(0);
        let (v, g) = tpms(s.surface, p, f, d(1));
        match s.form {
            0 => return T::of(s.level) - v,
            1 => return v.abs() - T::of(s.level),
            _ => {}
        }
        let dist = v.abs() / (T::tau() * f * g).max(T::of(1e-6));
        let half = d(2);
        let sd = trilinear(&self.sdf, 1, 0, s.sdf_lo, s.sdf_h, s.sdf_dims, p);
        let channel = (dist - half).max(sd + T::of(s.shell));
        // A bore no closer than `channel` leaves the channel's value; one at least |print| +
        // T_wall away leaves the print's (both read off the lines below): only nearer bores
        // are looked up (with a margin for rounding), and the kernel, which reads all, agrees.
        if s.form == 2 {
            let bore = self.bore_index.near(&self.holes, p, channel);
            return channel.min(bore.max(sd));
        }
        let walls = (dist - half - T::of(s.wall)).max(half - dist);
        let print = walls.min(-sd - T::of(s.shell));
        let reach = (print.abs() + T::of(s.wall)) * T::of(1.0 + 1e-5) + T::of(1e-5);
        let bore = self.bore_index.near(&self.holes, p, reach);
        let sleeve = (bore - T::of(s.wall)).max(-bore).max(half - dist);
        print.max(-bore).min(sleeve)
    }
}

impl Field for TpmsField {
    fn eval(&self, p: Vec3) -> f32 {
        self.value(p.to_array())
    }

    fn eval_precise(&self, p: DVec3) -> f64 {
        self.value(p.to_array())
    }
}

impl GpuField for TpmsField {
    fn eval_points_gpu(&self, gpu: &Gpu, points: &[Vec3]) -> Result<Vec<f32>, GpuError> {
        let k = gpu.kernel_with_inputs("tpms.field.points", SHADER, "points", 4);
        // A buffer may not be empty: no bores is one 8-float record the count skips.
        let holes = if self.holes.is_empty() {
            vec![0.0f32; 8]
        } else {
            self.holes.clone()
        };
        let flat: Vec<f32> = points.iter().flat_map(|p| p.to_array()).collect();
        let params = TpmsParams {
            count: points.len() as u32,
            ..self.params
        };
        k.run_with(
            gpu,
            &params,
            &[
                bytemuck::cast_slice(&flat),
                bytemuck::cast_slice(&self.design),
                bytemuck::cast_slice(&self.sdf[..]),
                bytemuck::cast_slice(&holes),
            ],
            points.len(),
            geom::gpu::dispatch_1d(points.len(), 64),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn unit(surface: Surface, form: Form) -> TpmsField {
        let d = Design::uniform(Vec3::ZERO, Vec3::ONE, 1.0, 0.1);
        let sdf = Grid3::filled(Vec3::ZERO, 1.0, [2, 2, 2], -1.0f32);
        TpmsField::new(surface, &d, form, &sdf)
    }

    /// At a uniform period the field is the textbook formula, in f32 and f64.
    #[test]
    fn a_uniform_design_gives_the_textbook_surfaces() {
        let tau = std::f64::consts::TAU;
        for &(x, y, z) in &[(0.1, 0.2, 0.3), (0.77, 0.41, 0.05), (0.5, 0.9, 0.66)] {
            let (a, b, c) = (tau * x, tau * y, tau * z);
            let want = [
                a.cos() + b.cos() + c.cos(),
                a.sin() * b.cos() + b.sin() * c.cos() + c.sin() * a.cos(),
                a.sin() * b.sin() * c.sin()
                    + a.sin() * b.cos() * c.cos()
                    + a.cos() * b.sin() * c.cos()
                    + a.cos() * b.cos() * c.sin(),
            ];
            for (s, w) in [Surface::SchwarzP, Surface::Gyroid, Surface::Diamond]
                .into_iter()
                .zip(want)
            {
                let f = unit(s, Form::Solid { level: 0.0 });
                let p = DVec3::new(x, y, z);
                assert!((f.eval_precise(p) + w).abs() < 1e-12, "{s:?}");
                assert!((f.eval(p.as_vec3()) as f64 + w).abs() < 1e-5, "{s:?}");
            }
        }
    }

    /// Two hundred bores scattered through a 40 mm part: the index's lookup gives the bores'
    /// minimum exactly wherever it is below the threshold, and the channel and print fields
    /// are bit for bit those that read every bore (an index whose every cell lists all).
    #[test]
    fn the_bore_index_changes_no_value() {
        let mut r = geom::rand::Xorshift64::new(0x9e37_79b9_7f4a_7c15);
        let mut rnd = move || r.f32();
        let holes: Vec<Hole> = (0..200)
            .map(|_| {
                let a = Vec3::new(rnd(), rnd(), rnd()) * 40.0;
                Hole {
                    a,
                    b: a + Vec3::new(rnd() - 0.5, rnd() - 0.5, rnd()) * 6.0,
                    radius: 0.5 + 2.0 * rnd(),
                }
            })
            .collect();
        let sdf = Grid3::from_fn(Vec3::splat(-2.0), 0.5, [89, 89, 89], |p: Vec3| {
            (p - Vec3::splat(20.0)).length() - 19.0
        });
        let d = Design::uniform(Vec3::ZERO, Vec3::splat(40.0), 8.0, 2.0);
        let channel = TpmsField::new(Surface::SchwarzP, &d, Form::Channel { shell_mm: 0.8 }, &sdf)
            .with_holes(&holes);
        let flat = &channel.holes;
        let index = &channel.bore_index;
        for _ in 0..20_000 {
            let p = [rnd(), rnd(), rnd()].map(|x| x * 48.0 - 4.0);
            let threshold = 6.0 * rnd() - 1.0;
            let (all, near) = (bores(flat, p), index.near(flat, p, threshold));
            if all < threshold {
                assert_eq!(all.to_bits(), near.to_bits(), "{p:?}");
            } else {
                assert!(near >= threshold, "{p:?}");
            }
        }
        // Every cell of a grid over the points lists every bore.
        let every = std::sync::Arc::new(BoreIndex(geom::bins::BoxBins::new(
            &[([-8.0; 3], [48.0; 3]); 200],
            4.0,
        )));
        assert!(every.0.dims.iter().all(|&n| n > 1));
        assert_eq!(every.0.at([0.0; 3]).len(), 200);
        let print = channel.with_form(Form::Print {
            shell_mm: 0.8,
            wall_mm: 0.8,
        });
        let (mut near_bores, mut changed) = (0, 0);
        for f in [channel, print] {
            let mut reference = f.clone();
            reference.bore_index = every.clone();
            let plain = f.with_holes(&[]);
            for _ in 0..20_000 {
                let p = Vec3::new(rnd(), rnd(), rnd()) * 44.0 - 2.0;
                assert_eq!(f.eval(p).to_bits(), reference.eval(p).to_bits(), "{p}");
                let q = p.as_dvec3();
                assert_eq!(
                    f.eval_precise(q).to_bits(),
                    reference.eval_precise(q).to_bits()
                );
                near_bores += (bores(&f.holes, p.to_array()) < 0.0) as usize;
                changed += (f.eval(p) != plain.eval(p)) as usize;
            }
        }
        // The bores do change the fields at many of the points checked.
        assert!(
            near_bores > 1000 && changed > 1000,
            "{near_bores} {changed}"
        );
    }

    /// Another design on the same part through `with_design` is the field `new` makes of it,
    /// bit for bit, in every form.
    #[test]
    fn with_design_is_new_on_the_same_part() {
        let sdf = Grid3::from_fn(Vec3::splat(-1.0), 0.5, [45, 45, 45], |p: Vec3| {
            (p - Vec3::splat(10.0)).length() - 9.0
        });
        let a = Design::uniform(Vec3::ZERO, Vec3::splat(20.0), 8.0, 2.0);
        let mut b = Design::uniform(Vec3::splat(1.0), Vec3::splat(19.0), 6.0, 1.5);
        b.gamma[3] = 0.7;
        b.period.data[5] = 9.0;
        for form in [
            Form::Solid { level: 0.3 },
            Form::Sheet { level: 0.3 },
            Form::Channel { shell_mm: 0.8 },
            Form::Print {
                shell_mm: 0.8,
                wall_mm: 0.6,
            },
        ] {
            let via = TpmsField::new(Surface::Gyroid, &a, form, &sdf).with_design(&b);
            let direct = TpmsField::new(Surface::Gyroid, &b, form, &sdf);
            assert_eq!(via.params(), direct.params());
            for i in 0..500 {
                let p = Vec3::new(
                    i as f32 * 0.041,
                    (i * 7 % 20) as f32,
                    (i * 13 % 20) as f32 + 0.3,
                );
                assert_eq!(
                    via.eval(p).to_bits(),
                    direct.eval(p).to_bits(),
                    "{form:?} {p}"
                );
            }
        }
    }

    /// A bore through a 20 mm box's top shell: injected inside the part and not beyond it,
    /// carved from the print, and sleeved by T_wall where it crosses what is neither channel
    /// nor print; the field is unchanged far from it.
    #[test]
    fn a_bore_is_channel_inside_the_part_carved_from_the_print_and_sleeved() {
        // A thin channel (w = 0.2 mm at P = 8 mm) so that most of the box is cavity.
        let d = Design::uniform(Vec3::ZERO, Vec3::splat(20.0), 8.0, 0.2);
        let sdf = Grid3::from_fn(Vec3::splat(-1.0), 0.5, [45, 45, 45], |p: Vec3| {
            let q = (p - Vec3::splat(10.0)).abs() - Vec3::splat(10.0);
            q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
        });
        let channel = TpmsField::new(Surface::SchwarzP, &d, Form::Channel { shell_mm: 0.8 }, &sdf);
        let print = channel.with_form(Form::Print {
            shell_mm: 0.8,
            wall_mm: 0.8,
        });
        let hole = Hole {
            a: Vec3::new(10.0, 10.0, 21.0),
            b: Vec3::new(10.0, 10.0, 15.0),
            radius: 2.5,
        };
        let (c, p) = (channel.with_holes(&[hole]), print.with_holes(&[hole]));
        let top = Vec3::new(10.0, 10.0, 19.6); // in the shell, on the bore's axis
        assert!(channel.eval(top) > 0.0 && print.eval(top) < 0.0);
        assert!(c.eval(top) < 0.0 && p.eval(top) > 0.0);
        assert!(
            c.eval(Vec3::new(10.0, 10.0, 20.5))
                .max(sdf.eval(Vec3::new(10.0, 10.0, 20.5)))
                > 0.0
        );
        // Beside the bore, 3 mm off its axis at 17 mm: inside the sleeve (2.5 + 0.8 mm) where
        // the raw field is cavity (neither channel nor print).
        let side = (0..64)
            .map(|k| {
                let a = k as f32 * std::f32::consts::TAU / 64.0;
                Vec3::new(10.0 + 3.0 * a.cos(), 10.0 + 3.0 * a.sin(), 17.0)
            })
            .find(|&q| channel.eval(q) > 0.0 && print.eval(q) > 0.0)
            .expect("a cavity point beside the bore");
        assert!(p.eval(side) < 0.0 && c.eval(side) > 0.0, "{side}");
        // Far away the bore changes nothing.
        let far = Vec3::new(3.3, 4.1, 5.7);
        assert_eq!(c.eval(far), channel.eval(far));
        assert_eq!(p.eval(far), print.eval(far));
    }

    /// 0.02 periods off the zero set along its normal, the first-order distance is 0.02
    /// within 5 %, for each surface.
    #[test]
    fn the_channel_distance_is_the_distance_to_the_zero_set_near_it() {
        for s in [Surface::SchwarzP, Surface::Gyroid, Surface::Diamond] {
            let f = unit(s, Form::Sheet { level: 0.0 });
            let at = |x: f64| f.tpms_value(DVec3::new(x, 0.2, 0.3));
            // A sign change along x, then bisection.
            let k = (0..100)
                .find(|&k| (at(k as f64 / 100.0) > 0.0) != (at((k + 1) as f64 / 100.0) > 0.0))
                .expect("the surface crosses the line");
            let (mut a, mut b) = (k as f64 / 100.0, (k + 1) as f64 / 100.0);
            for _ in 0..60 {
                let m = 0.5 * (a + b);
                if (at(m) > 0.0) == (at(a) > 0.0) {
                    a = m;
                } else {
                    b = m;
                }
            }
            let z = DVec3::new(a, 0.2, 0.3);
            let e = 1e-6;
            let grad = DVec3::new(
                f.tpms_value(z + DVec3::X * e) - f.tpms_value(z - DVec3::X * e),
                f.tpms_value(z + DVec3::Y * e) - f.tpms_value(z - DVec3::Y * e),
                f.tpms_value(z + DVec3::Z * e) - f.tpms_value(z - DVec3::Z * e),
            )
            .normalize();
            for side in [1.0, -1.0] {
                let (dist, half) = f.distance_and_half_width(z + grad * (0.02 * side));
                assert!((dist - 0.02).abs() < 0.001, "{s:?}: {dist}");
                assert!((half - 0.05).abs() < 1e-7);
            }
        }
    }
}
