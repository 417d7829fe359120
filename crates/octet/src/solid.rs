//! The printed solid of an octet infill (§3.2) as a [`geom::field::Field`] (negative inside),
//! with its WGSL kernel (`shaders/octet_solid.wgsl`) and this CPU twin.
//!
//! - The lattice walls: a point's cell is found in the [`crate::lattice::PieceTable`] (its
//!   unit box, then the first corner octahedron of the box within |f − δ|₁ < 1, else the
//!   box's tetrahedron); the cell's cavity is the cell scaled by σ about its centre, so the
//!   wall is where the gauge g(u) = max n·u exceeds k = σ·R·s, and the value is
//!   (k − g)/|B⁻¹| — the distance in mm to the cavity's face plane inside the cavity's
//!   octant (a bound outside it).
//! - The shell: the points within T of the part's surface, from the part's signed distance
//!   sampled on a grid and interpolated trilinearly: −(d + T).
//!
//! The value is min(walls, shell): the same f32 operations in the same order on the CPU
//! ([`Field::eval`]) and in the kernel; [`Field::eval_precise`] evaluates the same cell (found
//! in f32, as the kernel finds it) in f64.

use crate::lattice::{Lattice, NONE};
use geom::field::{Field, Real};
use geom::glam::{DVec3, Vec3};
use geom::gpu::{Gpu, GpuError};
use geom::grid::Grid3;
use geom::infill::GpuField;

/// WGSL source of the octet solid (`points`).
pub const SHADER: &str = include_str!("../../../shaders/octet_solid.wgsl");

/// octet's WGSL files, by name.
pub const SHADERS: &[(&str, &str)] = &[("octet_solid.wgsl", SHADER)];

/// The parameter block (`Params`) of `shaders/octet_solid.wgsl`; its layout is checked
/// against the WGSL by `crates/octet/tests/solid_gpu.rs`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SolidParams {
    /// The lattice's q = 0, mm.
    pub origin: [f32; 3],
    /// 1/|B⁻¹|: gauge units to mm normal to a face.
    pub inv_norm: f32,
    /// 1/B per axis, mm⁻¹.
    pub inv_b: [f32; 3],
    /// The shell's thickness T, mm.
    pub shell: f32,
    /// The table's first unit box.
    pub table_lo: [i32; 3],
    /// The value where there is no cell (> 0: void).
    pub far: f32,
    /// The table's boxes along x, y, z.
    pub table_dims: [u32; 3],
    /// Points to evaluate.
    pub count: u32,
    /// The signed-distance grid's first sample, mm.
    pub sdf_lo: [f32; 3],
    /// Its spacing, mm.
    pub sdf_h: f32,
    /// Its samples along x, y, z (each ≥ 2).
    pub sdf_dims: [u32; 3],
    /// Padding (0).
    pub pad: u32,
}

/// The solid of an octet lattice with given cavities, in its part.
pub struct OctetSolid {
    params: SolidParams,
    slots: Vec<u32>,
    /// Per leaf: centre.xyz (q), k, shape code, 0, 0, 0.
    cells: Vec<f32>,
    sdf: Vec<f32>,
}

/// The part's signed distance (negative inside) on a grid of `spacing` mm covering its box
/// and `margin` mm beyond, exact within `band` mm of the surface and ±`band` beyond.
pub fn distance_grid(bvh: &geom::bvh::MeshBvh, spacing: f32, margin: f32, band: f32) -> Grid3<f32> {
    let b = bvh.mesh().bounds();
    let lo = b.min - Vec3::splat(margin);
    let size = b.size() + Vec3::splat(2.0 * margin);
    let dims = size
        .to_array()
        .map(|s| ((s / spacing).ceil() as usize + 1).max(2));
    geom::grid::sdf(bvh, lo, spacing, dims, band)
}

impl OctetSolid {
    /// The solid of `lattice` with cavity scale `sigma[l]` for leaf l (σ ∈ [0, 1]; 0 solid),
    /// a shell `shell` mm thick inside the surface whose signed distance `sdf` samples
    /// (≥ 2 samples per axis).
    pub fn new(lattice: &Lattice, sigma: &[f64], sdf: &Grid3<f32>, shell: f64) -> OctetSolid {
        assert_eq!(sigma.len(), lattice.leaves.len());
        let f = &lattice.frame;
        let t = lattice.table();
        let mut cells = Vec::with_capacity(8 * sigma.len());
        for (k, &s) in lattice.cells().zip(sigma) {
            let c = k.centre();
            cells.extend([
                c.x as f32,
                c.y as f32,
                c.z as f32,
                (s.clamp(0.0, 1.0) * k.shape.reach() * k.scale()) as f32,
                k.shape.code() as f32,
                0.0,
                0.0,
                0.0,
            ]);
        }
        let norm = (1.0 / (f.b.x * f.b.x) + 1.0 / (f.b.y * f.b.y) + 1.0 / (f.b.z * f.b.z)).sqrt();
        let params = SolidParams {
            origin: f.origin.as_vec3().to_array(),
            inv_norm: (1.0 / norm) as f32,
            inv_b: (1.0 / f.b).as_vec3().to_array(),
            shell: shell as f32,
            table_lo: t.lo.map(|x| x as i32),
            far: (4.0 * f.b.max_element() + shell) as f32,
            table_dims: t.dims.map(|x| x as u32),
            count: 0,
            sdf_lo: sdf.origin.to_array(),
            sdf_h: sdf.spacing,
            sdf_dims: sdf.dims.map(|x| x as u32),
            pad: 0,
        };
        assert!(
            sdf.dims.iter().all(|&n| n >= 2),
            "the distance grid needs 2 samples an axis"
        );
        OctetSolid {
            params,
            slots: if t.slots.is_empty() {
                vec![NONE; 9]
            } else {
                t.slots.clone()
            },
            cells: if cells.is_empty() {
                vec![0.0; 8]
            } else {
                cells
            },
            sdf: sdf.data.clone(),
        }
    }

    /// The kernel's parameters.
    pub fn params(&self) -> SolidParams {
        self.params
    }

    /// The point's leaf and q (f32, the kernel's arithmetic), or None off the cells.
    fn locate(&self, p: Vec3) -> Option<(usize, [f32; 3])> {
        let s = &self.params;
        let q = [
            (p.x - s.origin[0]) * s.inv_b[0],
            (p.y - s.origin[1]) * s.inv_b[1],
            (p.z - s.origin[2]) * s.inv_b[2],
        ];
        let fl = q.map(f32::floor);
        let b = fl.map(|x| x as i32);
        let r = [0, 1, 2].map(|a| b[a] - s.table_lo[a]);
        if (0..3).any(|a| r[a] < 0 || r[a] >= s.table_dims[a] as i32) {
            return None;
        }
        let f = [q[0] - fl[0], q[1] - fl[1], q[2] - fl[2]];
        let odd = ((b[0] + b[1] + b[2]) & 1) == 1;
        let slot = slot_f32(f, odd);
        let idx = (r[2] as u32 * s.table_dims[1] + r[1] as u32) * s.table_dims[0] + r[0] as u32;
        let leaf = self.slots[9 * idx as usize + slot];
        (leaf != NONE).then_some((leaf as usize, q))
    }

    fn lattice<T: Real>(&self, p: Vec3, q_precise: Option<[f64; 3]>) -> T {
        let Some((leaf, q)) = self.locate(p) else {
            return T::of(self.params.far);
        };
        let c = &self.cells[8 * leaf..8 * leaf + 8];
        let u: [T; 3] = match q_precise {
            Some(qp) => [0, 1, 2].map(|a| T::of64(qp[a]) - T::of(c[a])),
            None => [0, 1, 2].map(|a| T::of(q[a]) - T::of(c[a])),
        };
        let [x, y, z] = u;
        let g = if c[4] == 0.0 {
            x.abs() + y.abs() + z.abs()
        } else if c[4] == 1.0 {
            (x + y + z).max(-x - y + z).max(-x + y - z).max(x - y - z)
        } else {
            (-x - y - z).max(x + y - z).max(x - y + z).max(-x + y + z)
        };
        (T::of(c[3]) - g) * T::of(self.params.inv_norm)
    }

    fn shell<T: Real>(&self, p: [T; 3], pf: Vec3) -> T {
        let s = &self.params;
        let n = s.sdf_dims;
        // The sample and weights found in f32 (as the kernel finds them); weights in T.
        let axis = |x: f32, lo: f32, n: u32| {
            let c = ((x - lo) / s.sdf_h).clamp(0.0, (n - 1) as f32);
            let i = c.floor().min((n - 2) as f32);
            (i, c - i)
        };
        let (ax, ay, az) = (
            axis(pf.x, s.sdf_lo[0], n[0]),
            axis(pf.y, s.sdf_lo[1], n[1]),
            axis(pf.z, s.sdf_lo[2], n[2]),
        );
        let (i, j, k) = (ax.0 as usize, ay.0 as usize, az.0 as usize);
        let (nx, ny) = (n[0] as usize, n[1] as usize);
        let d = |idx: usize| T::of(self.sdf[idx]);
        // The weights: in f32 as the kernel has them, or from p in T (the precise path).
        let w = |a: usize, f32w: f32, i: f32| {
            if !T::PRECISE {
                return T::of(f32w);
            }
            let c = (p[a] - T::of(s.sdf_lo[a])) / T::of(s.sdf_h);
            let (lo, hi) = (T::of(0.0), T::of((n[a] - 1) as f32));
            let c = if c < lo {
                lo
            } else if c > hi {
                hi
            } else {
                c
            };
            c - T::of(i)
        };
        let (wx, wy, wz) = (w(0, ax.1, ax.0), w(1, ay.1, ay.0), w(2, az.1, az.0));
        let row = |jj: usize, kk: usize| {
            let b = (kk * ny + jj) * nx + i;
            d(b) + (d(b + 1) - d(b)) * wx
        };
        let (x00, x10, x01, x11) = (row(j, k), row(j + 1, k), row(j, k + 1), row(j + 1, k + 1));
        let y0 = x00 + (x10 - x00) * wy;
        let y1 = x01 + (x11 - x01) * wy;
        let dd = y0 + (y1 - y0) * wz;
        -dd - T::of(s.shell)
    }
}

/// [`crate::lattice::piece_slot`] in f32, the kernel's arithmetic.
fn slot_f32(f: [f32; 3], odd_box: bool) -> usize {
    for code in 0..8usize {
        let d = [code & 1, (code >> 1) & 1, (code >> 2) & 1];
        if ((d[0] + d[1] + d[2]) % 2 == 1) == odd_box {
            continue;
        }
        let l1 =
            (f[0] - d[0] as f32).abs() + (f[1] - d[1] as f32).abs() + (f[2] - d[2] as f32).abs();
        if l1 < 1.0 {
            return code;
        }
    }
    8
}

impl Field for OctetSolid {
    fn eval(&self, p: Vec3) -> f32 {
        let l: f32 = self.lattice(p, None);
        l.min(self.shell(p.to_array(), p))
    }

    fn eval_precise(&self, p: DVec3) -> f64 {
        let s = &self.params;
        let q = [0, 1, 2].map(|a| (p[a] - s.origin[a] as f64) * s.inv_b[a] as f64);
        let l: f64 = self.lattice(p.as_vec3(), Some(q));
        l.min(self.shell(p.to_array(), p.as_vec3()))
    }
}

impl GpuField for OctetSolid {
    fn eval_points_gpu(&self, gpu: &Gpu, points: &[Vec3]) -> Result<Vec<f32>, GpuError> {
        let k = gpu.kernel_with_inputs("octet.solid.points", SHADER, "points", 4);
        let flat: Vec<f32> = points.iter().flat_map(|p| p.to_array()).collect();
        let params = SolidParams {
            count: points.len() as u32,
            ..self.params
        };
        k.run_with(
            gpu,
            &params,
            &[
                bytemuck::cast_slice(&flat),
                bytemuck::cast_slice(&self.slots),
                bytemuck::cast_slice(&self.cells),
                bytemuck::cast_slice(&self.sdf),
            ],
            points.len(),
            geom::gpu::dispatch_1d(points.len(), 64),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::LatticeOptions;
    use geom::bvh::MeshBvh;

    /// Solid cells (σ = 0) fill the part; at σ the walls of a cell's inside points are the
    /// share 1 − σ³ of the cell; the shell is solid within T of the surface; f32 and f64 agree.
    #[test]
    fn cavities_hold_one_minus_sigma_cubed_of_their_cell() {
        let bvh = MeshBvh::new(geom::Mesh::cube(16.0));
        let lat = Lattice::new(&bvh, &LatticeOptions::default());
        let sdf = distance_grid(&bvh, 0.25, 1.0, 2.0);
        let n = lat.leaves.len();
        let solid0 = OctetSolid::new(&lat, &vec![0.0; n], &sdf, 0.0);
        let sigma = 0.73;
        let solid = OctetSolid::new(&lat, &vec![sigma; n], &sdf, 0.0);
        let shelled = OctetSolid::new(&lat, &vec![sigma; n], &sdf, 1.0);
        // An interior region of whole periods of the honeycomb: q ∈ [−2, 2]³ about the
        // centre, 4 × 4 × 8 mm; seeded uniform points (a regular grid aliases with the faces).
        let mut r = geom::rand::Xorshift64::new(0x2545_F491_4F6C_DD1D);
        let mut rnd = || r.f32();
        let (mut pts, mut s0, mut s, mut sh, mut near) = (0usize, 0usize, 0usize, 0usize, 0usize);
        for _ in 0..200_000 {
            let p = Vec3::new(6.0, 6.0, 4.0)
                + Vec3::new(rnd(), rnd(), rnd()) * Vec3::new(4.0, 4.0, 8.0);
            pts += 1;
            s0 += (solid0.eval(p) < 0.0) as usize;
            let e = solid.eval(p);
            s += (e < 0.0) as usize;
            assert!(
                (e as f64 - solid.eval_precise(p.as_dvec3())).abs() < 1e-5,
                "{p}"
            );
            // Within 0.5 mm of the face x = 0 the shell is solid.
            let q = Vec3::new(0.5 * rnd(), p.y, p.z);
            near += 1;
            sh += (shelled.eval(q) < 0.0) as usize;
        }
        assert_eq!(s0, pts);
        let share = s as f64 / pts as f64;
        let want = 1.0 - sigma * sigma * sigma;
        // 200 000 points: a standard error of 0.0011.
        assert!((share - want).abs() < 0.005, "{share} vs {want}");
        assert_eq!(sh, near, "the shell within 0.5 mm of the face x = 0");
    }

    /// The table finds, for random points, the one leaf that contains them.
    #[test]
    fn the_table_finds_the_containing_cell() {
        let bvh = MeshBvh::new(geom::Mesh::cube(10.0));
        let lat = Lattice::new(&bvh, &LatticeOptions::default());
        let keys: Vec<_> = lat.cells().copied().collect();
        let mut seed = 12345u64;
        for _ in 0..3000 {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            let r = |s: u64, k: u32| ((s >> k) & 0xffff) as f64 / 65536.0;
            let p = geom::glam::DVec3::new(r(seed, 10), r(seed, 26), r(seed, 42)) * 10.0;
            let q = lat.frame.to_q(p);
            let l = lat.leaf_at(q).expect("a point of the part has a cell");
            assert!(keys[l].contains(q), "{p}: leaf {:?}", keys[l]);
            let n = keys.iter().filter(|k| k.contains(q)).count();
            assert_eq!(n, 1, "{p}");
        }
    }
}
