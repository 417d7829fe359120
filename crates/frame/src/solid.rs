//! The printed solid of a frame (§4.3): H = H_S ∪ H_I, as a [`geom::field::Field`] (negative
//! inside) that the slicer intersects with the part, with its WGSL kernel
//! (`shaders/frame_solid.wgsl`) and this CPU twin.
//!
//! - H_S, the shell: the points within ζ(p) of the surface S, p the closest point of S. ζ is
//!   linear over S's triangles from a value per vertex of S: the thickness of the frame's
//!   outer face nearest to the vertex, itself linear over that face from 2 × each surface
//!   node's mean beam radius (the paper pairs a face's barycentric weights with its three
//!   beams; values per node and per vertex make ζ continuous, which edge weights are not).
//! - H_I, the struts: capsules of radius r_j around the interior beams.
//!
//! Both are looked up on one uniform grid: each cell lists the struts within r + its
//! half-diagonal of its centre and the triangles of S within ζ_max + its half-diagonal, so a
//! point's cell holds every strut that contains it and its closest triangle whenever the
//! shell can reach it. The value is min(distance to the closest listed triangle − ζ there,
//! distance to the listed struts − r): the same operations in the same order on the CPU (f32
//! in [`Field::eval`], f64 in [`Field::eval_precise`]) and in the kernel.

use crate::initial::FrameModel;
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
    /// Per triangle of S: a.xyz, ζ_a, b.xyz, ζ_b, c.xyz, ζ_c.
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
fn triangle_closest<T: Real>(p: V<T>, a: V<T>, b: V<T>, c: V<T>) -> (T, [T; 3]) {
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

impl FrameSolid {
    /// The solid of frame `m` in the part of `surface`.
    pub fn new(m: &FrameModel, surface: &MeshBvh) -> FrameSolid {
        let node = |i: u32| {
            let p = m.nodes[i as usize];
            Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32)
        };
        // ζ per surface node: twice the mean radius of its surface beams.
        let (mut sum, mut count) = (vec![0.0f64; m.nodes.len()], vec![0usize; m.nodes.len()]);
        for (j, e) in m.beams.iter().enumerate() {
            if m.beam_on_surface[j] {
                for &n in e {
                    sum[n as usize] += m.radii[j];
                    count[n as usize] += 1;
                }
            }
        }
        let zeta_node: Vec<f32> = (0..m.nodes.len())
            .map(|i| {
                if count[i] > 0 {
                    (2.0 * sum[i] / count[i] as f64) as f32
                } else {
                    0.0
                }
            })
            .collect();
        // ζ per vertex of S: from the frame's outer face nearest to it.
        let outer = MeshBvh::new(geom::Mesh::new(
            (0..m.nodes.len() as u32).map(node).collect(),
            m.faces.clone(),
        ));
        let mesh = surface.mesh();
        let zeta_vertex: Vec<f32> = mesh
            .positions
            .iter()
            .map(|&v| {
                outer.closest(v, f32::INFINITY).map_or(0.0, |c| {
                    let f = m.faces[c.triangle as usize];
                    let [a, b, cc] = f.map(node).map(|x| x.to_array());
                    let (_, w) = triangle_closest(c.point.to_array(), a, b, cc);
                    let z = f.map(|i| zeta_node[i as usize]);
                    w[0] * z[0] + w[1] * z[1] + w[2] * z[2]
                })
            })
            .collect();
        let zeta_max = zeta_vertex.iter().copied().fold(0.0, f32::max);
        let mut struts = Vec::new();
        for (j, &[a, b]) in m.beams.iter().enumerate() {
            if !m.beam_on_surface[j] {
                let (a, b) = (node(a), node(b));
                struts.extend([a.x, a.y, a.z, m.radii[j] as f32, b.x, b.y, b.z, 0.0]);
            }
        }
        let mut tris = Vec::with_capacity(12 * mesh.triangles.len());
        for t in &mesh.triangles {
            for &v in t {
                let p = mesh.positions[v as usize];
                tris.extend([p.x, p.y, p.z, zeta_vertex[v as usize]]);
            }
        }
        // The grid: cells about a beam long, at most 200 along the part's longest side.
        let b = mesh.bounds();
        let n_struts = struts.len() / 8;
        let mean_len = (0..n_struts)
            .map(|k| {
                let s = &struts[8 * k..8 * k + 8];
                Vec3::new(s[4] - s[0], s[5] - s[1], s[6] - s[2]).length()
            })
            .sum::<f32>()
            / n_struts.max(1) as f32;
        let size = b.size() + Vec3::splat(2.0 * zeta_max);
        let cell = mean_len.max(size.max_element() / 200.0).max(1e-3);
        let lo = b.min - Vec3::splat(zeta_max);
        let dims = [size.x, size.y, size.z].map(|s| ((s / cell).ceil() as u32).max(1));
        let cells = (dims[0] * dims[1] * dims[2]) as usize;
        let half_diag = 0.5 * 3f32.sqrt() * cell;
        let centre = |k: usize| {
            let (x, y, z) = (
                k as u32 % dims[0],
                k as u32 / dims[0] % dims[1],
                k as u32 / (dims[0] * dims[1]),
            );
            (lo + (Vec3::new(x as f32, y as f32, z as f32) + 0.5) * cell)
                .as_dvec3()
                .to_array()
        };
        let cell_range = |p0: Vec3, p1: Vec3| {
            let c = |p: Vec3| {
                let q = ((p - lo) / cell).floor();
                [q.x, q.y, q.z]
                    .iter()
                    .zip(dims)
                    .map(|(&x, d)| (x.max(0.0) as u32).min(d - 1))
                    .collect::<Vec<_>>()
            };
            (c(p0), c(p1))
        };
        let mut strut_lists: Vec<Vec<u32>> = vec![Vec::new(); cells];
        for k in 0..n_struts {
            let s = &struts[8 * k..8 * k + 8];
            let (a, bb, r) = (
                Vec3::new(s[0], s[1], s[2]),
                Vec3::new(s[4], s[5], s[6]),
                s[3],
            );
            let reach = Vec3::splat(r + half_diag);
            let (c0, c1) = cell_range(a.min(bb) - reach, a.max(bb) + reach);
            for z in c0[2]..=c1[2] {
                for y in c0[1]..=c1[1] {
                    for x in c0[0]..=c1[0] {
                        let id = ((z * dims[1] + y) * dims[0] + x) as usize;
                        let d = segment_distance(
                            centre(id),
                            a.as_dvec3().to_array(),
                            bb.as_dvec3().to_array(),
                        );
                        if d <= (r + half_diag) as f64 * 1.0001 + 1e-6 {
                            strut_lists[id].push(k as u32);
                        }
                    }
                }
            }
        }
        let mut tri_lists: Vec<Vec<u32>> = vec![Vec::new(); cells];
        for (k, t) in mesh.triangles.iter().enumerate() {
            let [a, bb, c] = t.map(|v| mesh.positions[v as usize]);
            let reach = Vec3::splat(zeta_max + half_diag);
            let (c0, c1) = cell_range(a.min(bb).min(c) - reach, a.max(bb).max(c) + reach);
            let [ad, bd, cd] = [a, bb, c].map(|v| v.as_dvec3().to_array());
            for z in c0[2]..=c1[2] {
                for y in c0[1]..=c1[1] {
                    for x in c0[0]..=c1[0] {
                        let id = ((z * dims[1] + y) * dims[0] + x) as usize;
                        let (d2, _) = triangle_closest(centre(id), ad, bd, cd);
                        if d2.sqrt() <= (zeta_max + half_diag) as f64 * 1.0001 + 1e-6 {
                            tri_lists[id].push(k as u32);
                        }
                    }
                }
            }
        }
        // One index buffer: strut starts, triangle starts, strut items, triangle items.
        let mut index = Vec::with_capacity(2 * (cells + 1));
        let total = |l: &[Vec<u32>]| l.iter().map(Vec::len).sum::<usize>() as u32;
        let (ns, _nt) = (total(&strut_lists), total(&tri_lists));
        let strut_items = 2 * (cells as u32 + 1);
        let tri_items = strut_items + ns;
        let mut acc = 0u32;
        for l in &strut_lists {
            index.push(acc);
            acc += l.len() as u32;
        }
        index.push(acc);
        acc = 0;
        for l in &tri_lists {
            index.push(acc);
            acc += l.len() as u32;
        }
        index.push(acc);
        index.extend(strut_lists.into_iter().flatten());
        index.extend(tri_lists.into_iter().flatten());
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
        FrameSolid {
            params,
            index,
            struts,
            tris,
        }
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

    /// The field at p in T, the cell found in f32 (as the kernel finds it).
    fn value<T: Real>(&self, cell: Option<usize>, p: V<T>) -> T {
        let far = T::of(self.params.far);
        let Some(k) = cell else {
            return far;
        };
        let (ts, si, ti) = (
            self.params.tri_start as usize,
            self.params.strut_items,
            self.params.tri_items,
        );
        let f = |x: f32| T::of(x);
        let mut best = far;
        for &j in &self.index[(si + self.index[k]) as usize..(si + self.index[k + 1]) as usize] {
            let s = &self.struts[8 * j as usize..8 * j as usize + 8];
            let d = segment_distance(p, [f(s[0]), f(s[1]), f(s[2])], [f(s[4]), f(s[5]), f(s[6])])
                - f(s[3]);
            if d < best {
                best = d;
            }
        }
        let (mut d2, mut zeta, mut any) = (T::of(0.0), T::of(0.0), false);
        for &t in
            &self.index[(ti + self.index[ts + k]) as usize..(ti + self.index[ts + k + 1]) as usize]
        {
            let v = &self.tris[12 * t as usize..12 * t as usize + 12];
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
