//! The printed solid of a frame (§4.3): H = H_S ∪ H_I, as a [`geom::field::Field`] (negative
//! inside) that the slicer intersects with the part, with its WGSL kernel
//! (`shaders/frame_solid.wgsl`) and this CPU twin.
//!
//! - H_S, the shell: the points within ζ(p) of the surface S, p the closest point of S. ζ is
//!   linear over S's triangles from a value per vertex of S: the thickness of the frame's
//!   nearest outer face of E_S, itself linear over that face from 2 × each node's mean
//!   surface-beam radius ([`crate::shell`]; the paper pairs a face's barycentric weights with
//!   its three beams; values per node and per vertex make ζ continuous, which edge weights
//!   are not).
//! - H_I, the struts: capsules of radius r_j around the interior beams.
//!
//! Both are looked up on one uniform grid of small cells (about 4 M, fewer for a thick
//! shell; slicing costs what a cell lists): each cell lists the struts within r + its
//! half-diagonal h of its centre c, and of the triangles of S within ζ_max + h of c only those
//! within d_c + 2h, d_c the distance from c to S (`list_triangles` proves it). So a point's
//! cell holds every strut that contains it, and its closest triangle whenever that lies within
//! ζ_max: the value is exact wherever it is ≤ 0 (inside H, or on its boundary) and positive
//! elsewhere. It is min(distance to the closest listed triangle − ζ there, distance to the
//! listed struts − r), a cell's triangles nearest first and one skipped when its plane lies
//! farther than the closest so far by more than the plane distance's rounding (so the skip
//! changes nothing): the same operations in the same order on the CPU (f32
//! in [`Field::eval`], f64 in [`Field::eval_precise`]) and in the kernel.

use crate::initial::FrameModel;
use crate::shell::ShellMap;
use geom::bvh::MeshBvh;
use geom::field::{Field, Real};
use geom::glam::{DVec3, Vec3};
use geom::gpu::{Gpu, GpuError};
use geom::infill::GpuField;

/// WGSL source of the frame's solid (`points`).
pub const SHADER: &str = include_str!("../../../shaders/frame_solid.wgsl");

/// frame's WGSL files, by name.
pub const SHADERS: &[(&str, &str)] = &[("frame_solid.wgsl", SHADER)];

/// The parameter block (`Params`) of `shaders/frame_solid.wgsl`; its layout is checked
/// against the WGSL by `crates/frame/tests/solid_gpu.rs`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
pub struct SolidParams {
    /// The grid's lowest corner, mm.
    pub lo: [f32; 3],
    /// A cell's side, mm.
    pub cell: f32,
    /// Cells along x, y, z.
    pub dims: [u32; 3],
    /// The value of a point outside the grid or with nothing listed (> 0: void).
    pub far: f32,
    /// Points to evaluate.
    pub count: u32,
    /// Where the triangles' cell starts begin in the index buffer.
    pub tri_start: u32,
    /// Where the struts' and the triangles' items begin.
    pub strut_items: u32,
    /// Where the triangles' items begin.
    pub tri_items: u32,
}

/// The solid of a frame in its part.
pub struct FrameSolid {
    params: SolidParams,
    /// Cell starts and items, struts then triangles (offsets in `params`).
    index: Vec<u32>,
    /// Per strut: a.xyz, r, b.xyz, 0.
    struts: Vec<f32>,
    /// Per triangle of S: a.xyz, ζ_a, b.xyz, ζ_b, c.xyz, ζ_c, n.xyz, n·a (its unit normal).
    tris: Vec<f32>,
}

type V<T> = [T; 3];

fn sub<T: Real>(a: V<T>, b: V<T>) -> V<T> {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn dot<T: Real>(a: V<T>, b: V<T>) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn clamp01<T: Real>(x: T) -> T {
    let (zero, one) = (T::of(0.0), T::of(1.0));
    if x < zero {
        zero
    } else if x > one {
        one
    } else {
        x
    }
}

/// Distance from p to the segment [a, b].
fn segment_distance<T: Real>(p: V<T>, a: V<T>, b: V<T>) -> T {
    let (d, ap) = (sub(b, a), sub(p, a));
    let dd = dot(d, d);
    let t = if dd > T::of(0.0) {
        clamp01(dot(ap, d) / dd)
    } else {
        T::of(0.0)
    };
    let q = [ap[0] - d[0] * t, ap[1] - d[1] * t, ap[2] - d[2] * t];
    dot(q, q).sqrt()
}

/// Squared distance from p to the triangle abc and the barycentric weights of the closest
/// point (Ericson, Real-Time Collision Detection §5.1.5: the Voronoi regions of the vertices,
/// the edges, then the face).
pub(crate) fn triangle_closest<T: Real>(p: V<T>, a: V<T>, b: V<T>, c: V<T>) -> (T, [T; 3]) {
    let (zero, one) = (T::of(0.0), T::of(1.0));
    let (ab, ac, ap) = (sub(b, a), sub(c, a), sub(p, a));
    let (d1, d2) = (dot(ab, ap), dot(ac, ap));
    let w = if d1 <= zero && d2 <= zero {
        [one, zero, zero]
    } else {
        let bp = sub(p, b);
        let (d3, d4) = (dot(ab, bp), dot(ac, bp));
        if d3 >= zero && d4 <= d3 {
            [zero, one, zero]
        } else {
            let vc = d1 * d4 - d3 * d2;
            if vc <= zero && d1 >= zero && d3 <= zero {
                let v = d1 / (d1 - d3);
                [one - v, v, zero]
            } else {
                let cp = sub(p, c);
                let (d5, d6) = (dot(ab, cp), dot(ac, cp));
                if d6 >= zero && d5 <= d6 {
                    [zero, zero, one]
                } else {
                    let vb = d5 * d2 - d1 * d6;
                    if vb <= zero && d2 >= zero && d6 <= zero {
                        let w = d2 / (d2 - d6);
                        [one - w, zero, w]
                    } else {
                        let va = d3 * d6 - d5 * d4;
                        if va <= zero && (d4 - d3) >= zero && (d5 - d6) >= zero {
                            let w = (d4 - d3) / ((d4 - d3) + (d5 - d6));
                            [zero, one - w, w]
                        } else {
                            let den = one / (va + vb + vc);
                            let (v, w) = (vb * den, vc * den);
                            [one - v - w, v, w]
                        }
                    }
                }
            }
        }
    };
    let q = [
        a[0] * w[0] + b[0] * w[1] + c[0] * w[2] - p[0],
        a[1] * w[0] + b[1] * w[1] + c[1] * w[2] - p[1],
        a[2] * w[0] + b[2] * w[1] + c[2] * w[2] - p[2],
    ];
    (dot(q, q), w)
}

/// Cells of the lookup grid at most, about: small cells keep a cell's lists short, the
/// cost that bounds slicing (a point tests every item of its cell).
const GRID_CELLS: f32 = 4.0e6;

/// Cell tests of the listing at most, about: each strut and triangle is tested against the
/// cells of its box grown by its reach, so a thick shell (a large ζ_max) on a fine grid costs
/// more than the slicing it saves.
const LISTING_TESTS: f32 = 8.0e7;

/// The lookup grid of the part of `mesh` whose shell reaches `zeta_max` out of it, for the
/// `struts` (a.xyz, r, b.xyz, 0 each): its lowest corner, its cell's side and its cells along
/// x, y, z. As fine as [`GRID_CELLS`] (and 256 along the longest side) and [`LISTING_TESTS`]
/// allow.
fn solid_grid(mesh: &geom::Mesh, struts: &[f32], zeta_max: f32) -> (Vec3, f32, [u32; 3]) {
    let b = mesh.bounds();
    let size = b.size() + Vec3::splat(2.0 * zeta_max);
    let finest = (size.max_element() / 256.0)
        .max((size.x * size.y * size.z / GRID_CELLS).cbrt())
        .max(1e-3);
    // The cells each item's box grown by its reach covers, summed.
    let tests = |cell: f32| {
        let hd = half_diagonal(cell);
        let boxed = |lo: Vec3, hi: Vec3, reach: f32| {
            let s = (hi - lo + Vec3::splat(2.0 * reach)) / cell + 1.0;
            s.x * s.y * s.z
        };
        let tris: f32 = mesh
            .triangles
            .iter()
            .map(|t| {
                let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
                boxed(a.min(b).min(c), a.max(b).max(c), zeta_max + hd)
            })
            .sum();
        let rods: f32 = struts
            .chunks(8)
            .map(|s| {
                let (a, b) = (Vec3::new(s[0], s[1], s[2]), Vec3::new(s[4], s[5], s[6]));
                boxed(a.min(b), a.max(b), s[3] + hd)
            })
            .sum();
        tris + rods
    };
    let mut cell = finest;
    while tests(cell) > LISTING_TESTS {
        cell *= 1.25;
    }
    let dims = [size.x, size.y, size.z].map(|s| ((s / cell).ceil() as u32).max(1));
    (b.min - Vec3::splat(zeta_max), cell, dims)
}

/// Half the diagonal of a cubic cell of side `cell`: how far a point of it lies from its centre.
fn half_diagonal(cell: f32) -> f32 {
    0.5 * 3f32.sqrt() * cell
}

/// The centre of cell `k` in f64.
fn cell_centre(k: usize, lo: Vec3, cell: f32, dims: [u32; 3]) -> V<f64> {
    let (x, y, z) = (
        k as u32 % dims[0],
        k as u32 / dims[0] % dims[1],
        k as u32 / (dims[0] * dims[1]),
    );
    (lo + (Vec3::new(x as f32, y as f32, z as f32) + 0.5) * cell)
        .as_dvec3()
        .to_array()
}

/// The cells (clamped to the grid) of the box [p0, p1], as the ids of its rows along x:
/// (first id of the row, cells in it).
fn cell_box(p0: Vec3, p1: Vec3, lo: Vec3, cell: f32, dims: [u32; 3]) -> Vec<(u32, u32)> {
    let c = |p: Vec3| {
        let q = ((p - lo) / cell).floor();
        [q.x, q.y, q.z]
            .iter()
            .zip(dims)
            .map(|(&x, d)| (x.max(0.0) as u32).min(d - 1))
            .collect::<Vec<_>>()
    };
    let (c0, c1) = (c(p0), c(p1));
    let mut rows = Vec::new();
    for z in c0[2]..=c1[2] {
        for y in c0[1]..=c1[1] {
            rows.push(((z * dims[1] + y) * dims[0] + c0[0], c1[0] - c0[0] + 1));
        }
    }
    rows
}

/// Per cell, the struts (a.xyz, r, b.xyz, 0 each) within r + the cell's half-diagonal of its
/// centre: every strut that contains a point of the cell.
fn list_struts(struts: &[f32], lo: Vec3, cell: f32, dims: [u32; 3]) -> Lists {
    use rayon::prelude::*;
    let half_diag = half_diagonal(cell);
    let mut pairs: Vec<(u32, u32)> = struts
        .par_chunks(8)
        .enumerate()
        .flat_map_iter(|(k, s)| {
            let (a, b, r) = (
                Vec3::new(s[0], s[1], s[2]),
                Vec3::new(s[4], s[5], s[6]),
                s[3],
            );
            let reach = Vec3::splat(r + half_diag);
            let (ad, bd) = (a.as_dvec3().to_array(), b.as_dvec3().to_array());
            cell_box(a.min(b) - reach, a.max(b) + reach, lo, cell, dims)
                .into_iter()
                .flat_map(move |(first, n)| first..first + n)
                .filter(move |&id| {
                    segment_distance(cell_centre(id as usize, lo, cell, dims), ad, bd)
                        <= (r + half_diag) as f64 * 1.0001 + 1e-6
                })
                .map(move |id| (id, k as u32))
        })
        .collect();
    pairs.par_sort_unstable();
    Lists::of((dims[0] * dims[1] * dims[2]) as usize, &pairs)
}

/// Items per cell in compressed rows: cell k's are `items[starts[k]..starts[k + 1]]`.
struct Lists {
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl Lists {
    /// The lists of (cell, item) pairs sorted by cell.
    fn of(cells: usize, pairs: &[(u32, u32)]) -> Lists {
        let mut starts = vec![0u32; cells + 1];
        for &(id, _) in pairs {
            starts[id as usize + 1] += 1;
        }
        for k in 0..cells {
            starts[k + 1] += starts[k];
        }
        Lists {
            starts,
            items: pairs.iter().map(|p| p.1).collect(),
        }
    }
}

/// Per cell, nearest to its centre first, the triangles of S that can be the closest to one
/// of its points within reach of the shell: of those within ζ_max + h of its centre c (h its
/// half-diagonal), the ones within d_c + 2h, d_c the distance from c to S. A point p of the cell whose closest
/// triangle T lies within ζ_max has |cT| ≤ |pT| + h ≤ ζ_max + h, and |pT| ≤ |pS| ≤ d_c + h,
/// so T is listed; a point farther than ζ_max from S is outside the shell whatever is listed.
///
/// `cancel` is polled at each triangle (a fine S lists for seconds): `None` when it asked.
fn list_triangles(
    mesh: &geom::Mesh,
    zeta_max: f32,
    (lo, cell, dims): (Vec3, f32, [u32; 3]),
    cancel: &geom::process::Cancel,
) -> Option<Lists> {
    use rayon::prelude::*;
    let half_diag = half_diagonal(cell);
    let reach = (zeta_max + half_diag) as f64 * 1.0001 + 1e-6;
    let mut pairs: Vec<(u32, f64, u32)> = mesh
        .triangles
        .par_iter()
        .enumerate()
        .flat_map_iter(|(k, t)| {
            let [a, b, c] = t.map(|v| mesh.positions[v as usize]);
            let r = Vec3::splat(zeta_max + half_diag);
            let [ad, bd, cd] = [a, b, c].map(|v| v.as_dvec3().to_array());
            let cells = if cancel.requested() {
                Vec::new()
            } else {
                cell_box(a.min(b).min(c) - r, a.max(b).max(c) + r, lo, cell, dims)
            };
            cells
                .into_iter()
                .flat_map(move |(first, n)| first..first + n)
                .filter_map(move |id| {
                    let (d2, _) =
                        triangle_closest(cell_centre(id as usize, lo, cell, dims), ad, bd, cd);
                    (d2.sqrt() <= reach).then(|| (id, d2.sqrt(), k as u32))
                })
        })
        .collect();
    if cancel.requested() {
        return None;
    }
    pairs.par_sort_unstable_by(|x, y| (x.0, x.2).cmp(&(y.0, y.2)));
    let slack = 2.0 * half_diag as f64 * 1.0001 + 1e-6;
    let kept: Vec<(u32, u32)> = pairs
        .par_chunk_by(|x, y| x.0 == y.0)
        .flat_map_iter(|run| {
            let near = run.iter().map(|x| x.1).fold(f64::INFINITY, f64::min);
            // Nearest first, so that the plane test skips most of the rest.
            let mut kept: Vec<_> = if cancel.requested() {
                Vec::new()
            } else {
                run.iter().filter(|x| x.1 <= near + slack).collect()
            };
            kept.sort_by(|x, y| x.1.total_cmp(&y.1).then(x.2.cmp(&y.2)));
            kept.into_iter().map(|x| (x.0, x.2))
        })
        .collect();
    if cancel.requested() {
        return None;
    }
    Some(Lists::of((dims[0] * dims[1] * dims[2]) as usize, &kept))
}

impl FrameSolid {
    /// The solid of frame `m` in the part of `surface`.
    pub fn new(m: &FrameModel, surface: &MeshBvh) -> FrameSolid {
        Self::new_polled(m, surface, &Default::default()).unwrap_or_else(|| unreachable!())
    }

    /// [`FrameSolid::new`], polling `cancel` while it lists the shell's triangles per cell
    /// (seconds on a fine S): `None` when it asked.
    pub fn new_polled(
        m: &FrameModel,
        surface: &MeshBvh,
        cancel: &geom::process::Cancel,
    ) -> Option<FrameSolid> {
        let node = |i: u32| {
            let p = m.nodes[i as usize];
            Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32)
        };
        // S refined and ζ per vertex of it (`shell`).
        let shell = ShellMap::new(m, surface);
        let zeta_vertex: Vec<f32> = shell.zeta(m).into_iter().map(|z| z as f32).collect();
        let zeta_max = zeta_vertex.iter().copied().fold(0.0, f32::max);
        let mesh = &shell.surface;
        let mut struts = Vec::new();
        for (j, &[a, b]) in m.beams.iter().enumerate() {
            if !m.beam_on_surface[j] {
                let (a, b) = (node(a), node(b));
                struts.extend([a.x, a.y, a.z, m.radii[j] as f32, b.x, b.y, b.z, 0.0]);
            }
        }
        let mut tris = Vec::with_capacity(16 * mesh.triangles.len());
        for t in &mesh.triangles {
            for &v in t {
                let p = mesh.positions[v as usize];
                tris.extend([p.x, p.y, p.z, zeta_vertex[v as usize]]);
            }
            // The unit normal and its offset (0 for a degenerate triangle: never culled).
            let [a, b, c] = t.map(|v| mesh.positions[v as usize].as_dvec3());
            let n = (b - a).cross(c - a).normalize_or_zero();
            tris.extend([n.x as f32, n.y as f32, n.z as f32, n.dot(a) as f32]);
        }
        let (lo, cell, dims) = solid_grid(mesh, &struts, zeta_max);
        let strut_lists = list_struts(&struts, lo, cell, dims);
        let tri_lists = list_triangles(mesh, zeta_max, (lo, cell, dims), cancel)?;
        let cells = strut_lists.starts.len() - 1;
        // One index buffer: strut starts, triangle starts, strut items, triangle items.
        let strut_items = 2 * (cells as u32 + 1);
        let tri_items = strut_items + strut_lists.items.len() as u32;
        let mut index = strut_lists.starts;
        index.extend(tri_lists.starts);
        index.extend(strut_lists.items);
        index.extend(tri_lists.items);
        let params = SolidParams {
            lo: lo.to_array(),
            cell,
            dims,
            far: zeta_max + cell,
            count: 0,
            tri_start: cells as u32 + 1,
            strut_items,
            tri_items,
        };
        Some(FrameSolid {
            params,
            index,
            struts,
            tris,
        })
    }

    /// The cell of p, if it lies in the grid (its f32 arithmetic the kernel's).
    fn cell_of(&self, p: Vec3) -> Option<usize> {
        let s = &self.params;
        let q = [
            ((p.x - s.lo[0]) / s.cell).floor(),
            ((p.y - s.lo[1]) / s.cell).floor(),
            ((p.z - s.lo[2]) / s.cell).floor(),
        ];
        if q.iter().zip(s.dims).any(|(&c, d)| c < 0.0 || c >= d as f32) {
            return None;
        }
        let [x, y, z] = q.map(|c| c as u32);
        Some(((z * s.dims[1] + y) * s.dims[0] + x) as usize)
    }

    /// The struts and the triangles cell `k` lists.
    fn lists(&self, k: usize) -> (&[u32], &[u32]) {
        let p = &self.params;
        let (ts, si, ti) = (
            p.tri_start as usize,
            p.strut_items as usize,
            p.tri_items as usize,
        );
        let s = |k: usize| self.index[k] as usize;
        (
            &self.index[si + s(k)..si + s(k + 1)],
            &self.index[ti + s(ts + k)..ti + s(ts + k + 1)],
        )
    }

    /// The field at p in T, the cell found in f32 (as the kernel finds it).
    fn value<T: Real>(&self, cell: Option<usize>, p: V<T>) -> T {
        match cell {
            Some(k) => {
                let (struts, tris) = self.lists(k);
                self.value_of(struts, tris, p)
            }
            None => T::of(self.params.far),
        }
    }

    /// The shell H_S alone at p (negative inside it; the struts left out): which part of the
    /// solid a point is in, for the report's shell share.
    pub fn shell(&self, p: Vec3) -> f32 {
        match self.cell_of(p) {
            Some(k) => self.value_of(&[], self.lists(k).1, p.to_array()),
            None => self.params.far,
        }
    }

    /// The field at p from the struts and triangles listed, in their order.
    fn value_of<T: Real>(&self, struts: &[u32], tris: &[u32], p: V<T>) -> T {
        let f = |x: f32| T::of(x);
        let mut best = T::of(self.params.far);
        for &j in struts {
            let s = &self.struts[8 * j as usize..8 * j as usize + 8];
            let d = segment_distance(p, [f(s[0]), f(s[1]), f(s[2])], [f(s[4]), f(s[5]), f(s[6])])
                - f(s[3]);
            if d < best {
                best = d;
            }
        }
        let (mut d2, mut zeta, mut any) = (T::of(0.0), T::of(0.0), false);
        for &t in tris {
            let v = &self.tris[16 * t as usize..16 * t as usize + 16];
            // A triangle whose plane is farther than the closest so far cannot be closer:
            // skipped for a dot product when the plane distance, less a bound on its f32
            // rounding (16 ulps of its terms' magnitude), still exceeds it.
            if any {
                let pd = p[0] * f(v[12]) + p[1] * f(v[13]) + p[2] * f(v[14]) - f(v[15]);
                let slack = T::of(1e-6) * (p[0].abs() + p[1].abs() + p[2].abs() + f(v[15]).abs());
                let gap = pd.abs() - slack;
                if gap > T::of(0.0) && gap * gap > d2 {
                    continue;
                }
            }
            let (e2, w) = triangle_closest(
                p,
                [f(v[0]), f(v[1]), f(v[2])],
                [f(v[4]), f(v[5]), f(v[6])],
                [f(v[8]), f(v[9]), f(v[10])],
            );
            if !any || e2 < d2 {
                (d2, zeta, any) = (e2, w[0] * f(v[3]) + w[1] * f(v[7]) + w[2] * f(v[11]), true);
            }
        }
        if any {
            let shell = d2.sqrt() - zeta;
            if shell < best {
                best = shell;
            }
        }
        best
    }

    /// The field at p in f64 with every strut and every triangle of S tested, no grid: what
    /// the grid's lists must give wherever the solid is (slow: the tests' reference).
    pub fn eval_exhaustive(&self, p: DVec3) -> f64 {
        let all = |n: usize| (0..n as u32).collect::<Vec<_>>();
        self.value_of(
            &all(self.struts.len() / 8),
            &all(self.tris.len() / 16),
            p.to_array(),
        )
    }
}

impl Field for FrameSolid {
    fn eval(&self, p: Vec3) -> f32 {
        self.value(self.cell_of(p), p.to_array())
    }

    fn eval_precise(&self, p: DVec3) -> f64 {
        self.value(self.cell_of(p.as_vec3()), p.to_array())
    }
}

impl GpuField for FrameSolid {
    fn eval_points_gpu(&self, gpu: &Gpu, points: &[Vec3]) -> Result<Vec<f32>, GpuError> {
        let k = gpu.kernel_with_inputs("frame.solid.points", SHADER, "points", 4);
        let flat: Vec<f32> = points.iter().flat_map(|p| p.to_array()).collect();
        let params = SolidParams {
            count: points.len() as u32,
            ..self.params
        };
        // A frame with no interior beam still binds a (never read) strut.
        let none = [0f32; 8];
        let struts: &[f32] = if self.struts.is_empty() {
            &none
        } else {
            &self.struts
        };
        k.run_with(
            gpu,
            &params,
            &[
                bytemuck::cast_slice(&flat),
                bytemuck::cast_slice(&self.index),
                bytemuck::cast_slice(struts),
                bytemuck::cast_slice(&self.tris),
            ],
            points.len(),
            geom::gpu::dispatch_1d(points.len(), 64),
        )
    }
}
