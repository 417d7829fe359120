//! The printed solids in voxel FEM (§5, Table 2 and Fig. 5): the frame's solid (shell + struts)
//! against a uniformly hollowed part of the same volume, under the same random loads as the
//! frame's evaluation.
//!
//! Both solids are voxelised on one grid as solid fractions: each voxel's 3×3×3 sub-samples
//! inside the solid give its share k/27, and its modulus is k/27 of the material's (the
//! "ersatz material" of topology optimisation), so walls thinner than a voxel (the frame's
//! shell is 2r̲ = 0.8 mm thick where its beams are thinnest) stay connected and carry in
//! proportion to their material. The hollowed part keeps the inside sub-samples nearest the
//! surface, as many as the frame's solid has, so the two volumes are equal sample for sample.
//! A solid keeps its largest face-connected piece (voxels that touch it only along an edge or
//! a corner would be hinges, so a stiffness with mechanisms).
//!
//! Each frame surface node's force is spread over the solid's nodes within 2 mm of the
//! nearest one (a patch load, not a point load, whose displacement would grow without bound
//! as the voxels shrink); the loads are equilibrated there again and scaled to
//! 10 N, held statically determinately (3-2-1: no reactions under an equilibrated load) and
//! the rigid motion projected out, as the frame evaluation does. One sparse Cholesky factor
//! per solid serves every load, solved in blocks. The deformation of a load is the largest
//! nodal displacement of the solid.

use crate::evaluate::{RandomLoads, equilibrated, norm, project, rigid_basis};
use fem::beam::BeamMaterial;
use fem::sparse::{FactorError, SparseCholesky};
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::grid::Grid3;
use geom::render::{Image, View, colour_bar, colour_map};
use rayon::prelude::*;
use serde::Serialize;

/// How the solids are simulated.
#[derive(Clone, Debug, PartialEq)]
pub struct SolidFemOptions {
    /// Voxels along the part's longest side. Default value: 48 (the solids are not converged
    /// at any size a direct solve affords: see BENCHMARKS.md).
    pub voxels: usize,
    /// How many of the frame's random loads (the first ones, in order) the solids get.
    /// Default value: 200 (each is a solve of the whole solid; the frame gets all of them).
    pub loads: usize,
}

impl Default for SolidFemOptions {
    fn default() -> Self {
        SolidFemOptions {
            voxels: 48,
            loads: 200,
        }
    }
}

/// One solid's deformations over the loads (Table 2's rows).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SolidDeformations {
    /// Mean over the loads of the largest nodal displacement, mm.
    pub mean_deformation_mm: f64,
    /// Largest nodal displacement under any of the loads, mm.
    pub max_deformation_mm: f64,
}

/// Table 2: the uniformly hollowed part and the frame's solid under the same loads.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolidComparison {
    /// The voxel edge, mm.
    pub voxel_mm: f64,
    /// Loads of 10 N applied to each solid.
    pub loads: usize,
    /// The frame solid's volume in the voxel model, mm³ (its solid sub-samples).
    pub frame_volume_mm3: f64,
    /// The uniformly hollowed part's, mm³: the same, less any piece not face-connected to
    /// its main one.
    pub hollowing_volume_mm3: f64,
    /// Frame solid left out as not face-connected to its main piece, mm³.
    pub dropped_mm3: f64,
    /// The uniform hollowing's wall thickness, mm.
    pub hollowing_wall_mm: f64,
    /// The uniformly hollowed part.
    pub uniform_hollowing: SolidDeformations,
    /// The frame's solid.
    pub optimised: SolidDeformations,
    /// The load pictured in `deformation_solid.png` (the one that deforms the hollowed part
    /// most), as an index into the frame's loads.
    pub pictured_load: usize,
    /// The colour scale of that picture: 0 to this, mm.
    pub picture_scale_mm: f64,
}

/// Why the solids could not be simulated.
#[derive(Debug, thiserror::Error)]
pub enum SolidFemError {
    /// Fewer than three solid nodes, or all on one line: nothing to hold.
    #[error("the {0} solid is too small to simulate at this voxel size")]
    TooSmall(&'static str),
    /// The solid's stiffness could not be factored.
    #[error("the {solid} solid's stiffness: {source}")]
    Factor {
        /// Which solid.
        solid: &'static str,
        /// Why.
        source: FactorError,
    },
}

/// A voxelised solid ready for loads: its nodes, a factor of its held stiffness, and the map
/// from its nodes to free DOFs.
struct VoxelSolid {
    model: fem::voxel::VoxelModel,
    /// Node indices (into the grid's nodes) used by solid voxels.
    used: Vec<usize>,
    /// For each grid node: its index in `used`, or `usize::MAX`.
    local: Vec<usize>,
    /// Positions of `used`, mm.
    positions: Vec<[f64; 3]>,
    /// For each used node's 3 DOFs: its row in the factor, or `usize::MAX` when held.
    free: Vec<usize>,
    chol: SparseCholesky,
    /// Orthonormal rigid motions of the used nodes.
    rigid: Vec<Vec<f64>>,
}

/// The voxels of the largest face-connected set of non-empty voxels (ties: the first found
/// in index order); the others emptied.
fn largest_piece(mask: &Grid3<u8>) -> Grid3<u8> {
    let [nx, ny, nz] = mask.dims;
    let mut label = vec![u32::MAX; mask.data.len()];
    let (mut best, mut best_size, mut next) = (u32::MAX, 0usize, 0u32);
    let mut stack = Vec::new();
    for start in 0..mask.data.len() {
        if mask.data[start] == 0 || label[start] != u32::MAX {
            continue;
        }
        let mut size = 0;
        label[start] = next;
        stack.push(start);
        while let Some(v) = stack.pop() {
            size += 1;
            let (i, j, k) = (v % nx, v / nx % ny, v / (nx * ny));
            let mut visit = |w: usize| {
                if mask.data[w] > 0 && label[w] == u32::MAX {
                    label[w] = next;
                    stack.push(w);
                }
            };
            if i > 0 {
                visit(v - 1);
            }
            if i + 1 < nx {
                visit(v + 1);
            }
            if j > 0 {
                visit(v - nx);
            }
            if j + 1 < ny {
                visit(v + nx);
            }
            if k > 0 {
                visit(v - nx * ny);
            }
            if k + 1 < nz {
                visit(v + nx * ny);
            }
        }
        if size > best_size {
            (best, best_size) = (next, size);
        }
        next += 1;
    }
    Grid3 {
        data: label
            .iter()
            .zip(&mask.data)
            .map(|(&l, &c)| if l == best && best != u32::MAX { c } else { 0 })
            .collect(),
        ..mask.clone()
    }
}

/// The six held DOFs (node, axis) of a 3-2-1 support: all of `a`, two of `b`, one of `c`,
/// chosen so that no rigid motion survives (the largest determinant of the rotations' map).
fn three_two_one(p: &[[f64; 3]], a: usize, b: usize, c: usize) -> [(usize, usize); 6] {
    let sub = |x: [f64; 3], y: [f64; 3]| [x[0] - y[0], x[1] - y[1], x[2] - y[2]];
    let (rb, rc) = (sub(p[b], p[a]), sub(p[c], p[a]));
    // Component i of ω × r, as a row over ω.
    let row = |r: [f64; 3], i: usize| {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        let mut w = [0.0; 3];
        w[j] = r[k];
        w[k] = -r[j];
        w
    };
    let det = |m: [[f64; 3]; 3]| {
        m[0][0] * (m[1][1] * m[2][2] - m[1][2] * m[2][1])
            - m[0][1] * (m[1][0] * m[2][2] - m[1][2] * m[2][0])
            + m[0][2] * (m[1][0] * m[2][1] - m[1][1] * m[2][0])
    };
    let mut best = (0.0, 0, 1, 0);
    for (i1, i2) in [(0, 1), (0, 2), (1, 2)] {
        for j in 0..3 {
            let d = det([row(rb, i1), row(rb, i2), row(rc, j)]).abs();
            if d > best.0 {
                best = (d, i1, i2, j);
            }
        }
    }
    let (_, i1, i2, j) = best;
    [(a, 0), (a, 1), (a, 2), (b, i1), (b, i2), (c, j)]
}

fn dist2(x: [f64; 3], y: [f64; 3]) -> f64 {
    (0..3).map(|a| (x[a] - y[a]).powi(2)).sum()
}

impl VoxelSolid {
    /// The solid of sub-sample `counts` (0 ..= 27 per voxel).
    fn new(
        name: &'static str,
        counts: &Grid3<u8>,
        material: BeamMaterial,
    ) -> Result<VoxelSolid, SolidFemError> {
        let nu = material.e / (2.0 * material.g) - 1.0;
        let mask = Grid3 {
            data: counts.data.iter().map(|&c| c > 0).collect(),
            origin: counts.origin,
            spacing: counts.spacing,
            dims: counts.dims,
        };
        let mut model = fem::voxel::VoxelModel::from_mask(
            &mask,
            fem::voxel::Material::new(name, material.e, nu),
        );
        // Material k: k sub-samples of 27 solid, modulus k/27 of the material's.
        model.materials = (1..=FULL)
            .map(|k| fem::voxel::Material::new(name, material.e * k as f64 / FULL as f64, nu))
            .collect();
        model.material = counts.data.clone();
        let [ex, ey, ez] = model.dims;
        let mut is_used = vec![false; (ex + 1) * (ey + 1) * (ez + 1)];
        for k in 0..ez {
            for j in 0..ey {
                for i in 0..ex {
                    if model.material[model.element(i, j, k)] != 0 {
                        for c in 0..8 {
                            is_used[model.node(i + (c & 1), j + ((c >> 1) & 1), k + (c >> 2))] =
                                true;
                        }
                    }
                }
            }
        }
        let used: Vec<usize> = (0..is_used.len()).filter(|&n| is_used[n]).collect();
        if used.len() < 8 {
            return Err(SolidFemError::TooSmall(name));
        }
        let positions: Vec<[f64; 3]> = used.iter().map(|&n| model.node_position(n)).collect();
        // 3-2-1 on three far-apart nodes: a, the farthest from a, the farthest from line ab.
        let a = 0;
        let b = (0..used.len())
            .max_by(|&x, &y| {
                dist2(positions[x], positions[a]).total_cmp(&dist2(positions[y], positions[a]))
            })
            .expect("nodes");
        let ab = std::array::from_fn::<f64, 3, _>(|i| positions[b][i] - positions[a][i]);
        let off_line = |x: usize| {
            let r: [f64; 3] = std::array::from_fn(|i| positions[x][i] - positions[a][i]);
            let t = (0..3).map(|i| r[i] * ab[i]).sum::<f64>()
                / (0..3).map(|i| ab[i] * ab[i]).sum::<f64>();
            (0..3).map(|i| (r[i] - t * ab[i]).powi(2)).sum::<f64>()
        };
        let c = (0..used.len())
            .max_by(|&x, &y| off_line(x).total_cmp(&off_line(y)))
            .expect("nodes");
        if off_line(c) < 1e-12 {
            return Err(SolidFemError::TooSmall(name));
        }
        let mut held = vec![false; 3 * used.len()];
        for (n, axis) in three_two_one(&positions, a, b, c) {
            held[3 * n + axis] = true;
        }
        let mut free = vec![usize::MAX; 3 * used.len()];
        let mut rows = 0;
        for d in 0..held.len() {
            if !held[d] {
                free[d] = rows;
                rows += 1;
            }
        }
        // The grid's DOFs → the used nodes' free rows.
        let mut local = vec![usize::MAX; is_used.len()];
        for (u, &n) in used.iter().enumerate() {
            local[n] = u;
        }
        let k = model.assembled_stiffness();
        let local_of = local.clone();
        let lower: Vec<(usize, usize, f64)> = k
            .iter()
            .filter_map(|(&v, (r, c))| {
                let (nr, nc) = (local[r / 3], local[c / 3]);
                if nr == usize::MAX || nc == usize::MAX {
                    return None;
                }
                let (fr, fc) = (free[3 * nr + r % 3], free[3 * nc + c % 3]);
                (fr != usize::MAX && fc != usize::MAX && fc <= fr).then_some((fr, fc, v))
            })
            .collect();
        let chol = SparseCholesky::new(rows, &lower).map_err(|source| SolidFemError::Factor {
            solid: name,
            source,
        })?;
        Ok(VoxelSolid {
            local: local_of,
            rigid: rigid_basis(&positions, false),
            model,
            used,
            positions,
            free,
            chol,
        })
    }

    /// The used node nearest to each point (a grid walk outward from the point's node).
    fn nearest_nodes(&self, points: &[[f64; 3]]) -> Vec<usize> {
        let grid = self.model.nodes();
        let local = &self.local;
        points
            .par_iter()
            .map(|&p| {
                let ijk: [i64; 3] = std::array::from_fn(|a| {
                    ((p[a] - self.model.origin[a]) / self.model.h).round() as i64
                });
                // Rings of growing radius; the nearest node within ring r is final once r·h
                // exceeds its distance.
                let mut best = (f64::INFINITY, usize::MAX);
                for r in 0i64.. {
                    if best.1 != usize::MAX && best.0.sqrt() <= (r as f64 - 1.0) * self.model.h {
                        break;
                    }
                    if r as usize > grid.iter().max().copied().unwrap_or(0) {
                        break;
                    }
                    for dk in -r..=r {
                        for dj in -r..=r {
                            for di in -r..=r {
                                if di.abs().max(dj.abs()).max(dk.abs()) != r {
                                    continue;
                                }
                                let q = [ijk[0] + di, ijk[1] + dj, ijk[2] + dk];
                                if (0..3).any(|a| q[a] < 0 || q[a] >= grid[a] as i64) {
                                    continue;
                                }
                                let n =
                                    self.model.node(q[0] as usize, q[1] as usize, q[2] as usize);
                                let u = local[n];
                                if u != usize::MAX {
                                    let d = dist2(self.positions[u], p);
                                    if d < best.0 || (d == best.0 && u < best.1) {
                                        best = (d, u);
                                    }
                                }
                            }
                        }
                    }
                }
                best.1
            })
            .collect()
    }

    /// Each point's patch: the used nodes within [`PATCH_MM`] of the used node nearest to it
    /// (that one at least).
    fn patches(&self, points: &[[f64; 3]]) -> Vec<Vec<usize>> {
        let grid = self.model.nodes();
        let reach = (PATCH_MM / self.model.h).floor() as i64;
        self.nearest_nodes(points)
            .into_iter()
            .map(|u| {
                let c = self.model.node_ijk(self.used[u]);
                let mut patch = Vec::new();
                for dk in -reach..=reach {
                    for dj in -reach..=reach {
                        for di in -reach..=reach {
                            let q = [c[0] as i64 + di, c[1] as i64 + dj, c[2] as i64 + dk];
                            if (0..3).any(|a| q[a] < 0 || q[a] >= grid[a] as i64) {
                                continue;
                            }
                            let w = self.local
                                [self.model.node(q[0] as usize, q[1] as usize, q[2] as usize)];
                            let r2 = (di * di + dj * dj + dk * dk) as f64 * self.model.h.powi(2);
                            if w != usize::MAX && r2 <= PATCH_MM * PATCH_MM {
                                patch.push(w);
                            }
                        }
                    }
                }
                patch
            })
            .collect()
    }

    /// `reduce` of the displacements (3 per used node, rigid motion removed) under each of
    /// `loads`, each a force per patch of `at` (shared equally by the patch's nodes),
    /// equilibrated at those nodes and scaled to 10 N. Blocks of loads are solved at once, in
    /// parallel; the results come in the loads' order.
    fn displacements<R: Send>(
        &self,
        at: &[Vec<usize>],
        loads: &[Vec<[f64; 3]>],
        reduce: impl Fn(Vec<f64>) -> R + Sync,
    ) -> Vec<R> {
        let nodes: Vec<usize> = at.iter().flatten().copied().collect();
        let positions: Vec<[f64; 3]> = nodes.iter().map(|&u| self.positions[u]).collect();
        let basis = rigid_basis(&positions, false);
        let rows = self.chol_rows();
        loads
            .par_chunks(16)
            .flat_map_iter(|block| {
                let rhs: Vec<Vec<f64>> = block
                    .iter()
                    .map(|forces| {
                        let flat: Vec<f64> = forces
                            .iter()
                            .zip(at)
                            .flat_map(|(f, patch)| {
                                let share = 1.0 / patch.len() as f64;
                                patch.iter().flat_map(move |_| f.map(|x| x * share))
                            })
                            .collect();
                        let f = equilibrated(&basis, flat);
                        let mut b = vec![0.0; rows];
                        for (i, &u) in nodes.iter().enumerate() {
                            for a in 0..3 {
                                let row = self.free[3 * u + a];
                                if row != usize::MAX {
                                    b[row] += f[3 * i + a];
                                }
                            }
                        }
                        b
                    })
                    .collect();
                let x = self.chol.solve_columns(&rhs);
                x.into_iter()
                    .map(|x| {
                        let mut d: Vec<f64> = self
                            .free
                            .iter()
                            .map(|&r| if r == usize::MAX { 0.0 } else { x[r] })
                            .collect();
                        project(&self.rigid, &mut d);
                        reduce(d)
                    })
                    .collect::<Vec<_>>()
            })
            .collect()
    }

    fn chol_rows(&self) -> usize {
        self.free.iter().filter(|&&r| r != usize::MAX).count()
    }
}

/// The largest nodal displacement.
fn largest(d: &[f64]) -> f64 {
    d.chunks(3).map(norm).fold(0.0, f64::max)
}

/// The radius of the patch a frame node's force is spread over, mm: a fingertip's contact,
/// and a load whose displacement converges as the voxels shrink (a point load's does not).
const PATCH_MM: f64 = 2.0;

/// Sub-samples per voxel: 3 per edge.
const FULL: u8 = 27;

/// The two solids' voxels, as solid sub-samples per voxel.
struct Solids {
    frame: Grid3<u8>,
    hollow: Grid3<u8>,
    /// The hollowing's wall, mm.
    wall: f64,
    /// Frame sub-samples in voxels not face-connected to its main piece.
    dropped: usize,
}

/// Solid sub-samples in all.
fn count(g: &Grid3<u8>) -> usize {
    g.data.iter().map(|&c| c as usize).sum()
}

/// The frame solid's sub-samples per voxel, and the uniform hollowing's of the same total.
fn solids(surface: &MeshBvh, solid: &impl Field, voxels: usize) -> Solids {
    let b = surface.mesh().bounds();
    let size = b.size();
    let h = size.max_element() / voxels.max(2) as f32;
    let dims: [usize; 3] = std::array::from_fn(|a| (size[a] / h).ceil() as usize + 2);
    // Voxel centres, and the 3×3×3 sub-samples of each voxel.
    let origin = b.min - Vec3::splat(0.5 * h);
    let fine = dims.map(|d| 3 * d);
    let sub = geom::grid::sdf(
        surface,
        origin - Vec3::splat(h / 3.0),
        h / 3.0,
        fine,
        f32::INFINITY,
    );
    let voxel_of = |v: usize| {
        let (i, j, k) = (v % fine[0], v / fine[0] % fine[1], v / (fine[0] * fine[1]));
        (k / 3 * dims[1] + j / 3) * dims[0] + i / 3
    };
    let inside: Vec<usize> = (0..sub.data.len()).filter(|&v| sub.data[v] < 0.0).collect();
    let in_frame: Vec<bool> = inside
        .par_iter()
        .map(|&v| {
            let (i, j, k) = (v % fine[0], v / fine[0] % fine[1], v / (fine[0] * fine[1]));
            solid.eval(sub.point(i, j, k)) < 0.0
        })
        .collect();
    let empty = Grid3::filled(origin, h, dims, 0u8);
    let mut frame = empty.clone();
    for (&v, &s) in inside.iter().zip(&in_frame) {
        frame.data[voxel_of(v)] += s as u8;
    }
    let all = count(&frame);
    let frame = largest_piece(&frame);
    let n = count(&frame);
    // As many inside sub-samples, nearest the surface first (ties in index order).
    let mut by_depth = inside;
    by_depth.sort_by(|&x, &y| sub.data[y].total_cmp(&sub.data[x]).then(x.cmp(&y)));
    let mut hollow = empty;
    for &v in &by_depth[..n] {
        hollow.data[voxel_of(v)] += 1;
    }
    let wall = by_depth
        .get(n.saturating_sub(1))
        .map_or(0.0, |&v| -sub.data[v] as f64 + h as f64 / 6.0);
    Solids {
        frame,
        hollow: largest_piece(&hollow),
        wall,
        dropped: all - n,
    }
}

/// Table 2 and the Fig. 5 picture: the frame's `solid` and the uniformly hollowed part of the
/// same volume, under the first `o.loads` of `loads`.
pub fn compare(
    surface: &MeshBvh,
    solid: &impl Field,
    loads: &RandomLoads,
    material: BeamMaterial,
    o: &SolidFemOptions,
) -> Result<(SolidComparison, Image), SolidFemError> {
    let v = solids(surface, solid, o.voxels);
    let sample = (v.frame.spacing as f64 / 3.0).powi(3);
    let hollow = VoxelSolid::new("uniformly hollowed", &v.hollow, material)?;
    let framed = VoxelSolid::new("frame", &v.frame, material)?;
    let points = &loads.points;
    let forces: Vec<Vec<[f64; 3]>> = (0..o.loads.min(loads.count))
        .map(|k| loads.forces(k))
        .collect();
    let run = |s: &VoxelSolid| {
        let at = s.patches(points);
        let d: Vec<f64> = s.displacements(&at, &forces, |d| largest(&d));
        let (k, max) = d
            .iter()
            .copied()
            .enumerate()
            .fold((0, 0.0f64), |a, (k, x)| if x > a.1 { (k, x) } else { a });
        (
            SolidDeformations {
                mean_deformation_mm: d.iter().sum::<f64>() / d.len().max(1) as f64,
                max_deformation_mm: max,
            },
            k,
            at,
        )
    };
    let (uniform_hollowing, worst, at_h) = run(&hollow);
    let (optimised, _, at_f) = run(&framed);
    // Fig. 5: both solids' surfaces under the load that deforms the hollowing most.
    let one = &forces[worst..worst + 1];
    let field = |s: &VoxelSolid, at: &[Vec<usize>]| -> Vec<f32> {
        let d = s.displacements(at, one, |d| d).pop().expect("one load");
        let v: Vec<[f64; 3]> = surface
            .mesh()
            .positions
            .iter()
            .map(|p| p.as_dvec3().to_array())
            .collect();
        s.nearest_nodes(&v)
            .iter()
            .map(|&u| norm(&d[3 * u..3 * u + 3]) as f32)
            .collect()
    };
    let (vh, vf) = (field(&hollow, &at_h), field(&framed, &at_f));
    let scale = vh.iter().chain(&vf).copied().fold(0.0f32, f32::max);
    let view = View::FRONT;
    let picture = Image::beside(
        &[
            colour_map(surface.mesh(), &vh, [0.0, scale], view, 400),
            colour_map(surface.mesh(), &vf, [0.0, scale], view, 400),
            colour_bar(40, 400),
        ],
        [255; 4],
    );
    Ok((
        SolidComparison {
            voxel_mm: v.frame.spacing as f64,
            loads: forces.len(),
            frame_volume_mm3: count(&v.frame) as f64 * sample,
            hollowing_volume_mm3: count(&v.hollow) as f64 * sample,
            dropped_mm3: v.dropped as f64 * sample,
            hollowing_wall_mm: v.wall,
            uniform_hollowing,
            optimised,
            pictured_load: worst,
            picture_scale_mm: scale as f64,
        },
        picture,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A bar of `n` voxels of 1 mm along x and 3 × 3 across, every voxel `k` sub-samples full.
    fn bar(n: usize, k: u8) -> Grid3<u8> {
        Grid3::filled(Vec3::splat(0.5), 1.0, [n, 3, 3], k)
    }

    /// Forces ±F on the two end faces, shared equally by their nodes: by Betti's theorem
    /// against the exact uniform-tension solution, the end faces' mean axial displacements
    /// (weighted as a uniform traction's consistent loads: corners ¼, edges ½) differ by
    /// exactly F L / (E A), whatever the load's spread; with 9 of 27 sub-samples solid the
    /// modulus is a third. The 3-2-1 hold gives no reaction, else this would not be exact.
    #[test]
    fn a_bar_under_end_loads_stretches_by_f_l_over_e_a() {
        let material = BeamMaterial::isotropic(2000.0, 0.3);
        let (n, f) = (12, 10.0);
        for (k, e) in [(27, 2000.0), (9, 2000.0 / 3.0)] {
            let s = VoxelSolid::new("bar", &bar(n, k), material).unwrap();
            let face = |i: usize| -> Vec<(usize, f64)> {
                let mut out = Vec::new();
                for kk in 0..4 {
                    for j in 0..4 {
                        let w = |a: usize| if a == 0 || a == 3 { 0.5 } else { 1.0 };
                        out.push((s.local[s.model.node(i, j, kk)], w(j) * w(kk) / 9.0));
                    }
                }
                out
            };
            let (left, right) = (face(0), face(n));
            let at = vec![
                left.iter().map(|p| p.0).collect::<Vec<_>>(),
                right.iter().map(|p| p.0).collect::<Vec<_>>(),
            ];
            let loads = vec![vec![[-f, 0.0, 0.0], [f, 0.0, 0.0]]];
            let d = s.displacements(&at, &loads, |d| d).pop().unwrap();
            // The load is rescaled to ‖F‖ = 10 N over its node shares.
            let shares = 16.0f64;
            let scale = 10.0 / (2.0 * shares * (f / shares).powi(2)).sqrt();
            let mean = |face: &[(usize, f64)]| face.iter().map(|&(u, w)| w * d[3 * u]).sum::<f64>();
            let stretch = mean(&right) - mean(&left);
            let want = f * scale * n as f64 / (e * 9.0);
            assert!(
                (stretch / want - 1.0).abs() < 1e-8,
                "k = {k}: {stretch} mm, want {want} mm"
            );
        }
    }

    /// A ball field in a 20 mm cube: the "frame" keeps the ball's volume, and the uniform
    /// hollowing of that volume is the cube's wall t with 20³ − (20 − 2t)³ = V, both within
    /// what the 3×3×3 sub-samples resolve.
    #[test]
    fn the_uniform_hollowing_has_the_solid_volume_and_the_wall_that_holds_it() {
        struct Ball;
        impl Field for Ball {
            fn eval(&self, p: Vec3) -> f32 {
                (p - Vec3::splat(10.0)).length() - 7.0
            }
        }
        let cube = MeshBvh::new(geom::Mesh::cube(20.0));
        let v = solids(&cube, &Ball, 20);
        let sample = (v.frame.spacing as f64 / 3.0).powi(3);
        let ball = 4.0 / 3.0 * std::f64::consts::PI * 343.0;
        let frame = count(&v.frame) as f64 * sample;
        assert!(
            (frame / ball - 1.0).abs() < 0.02,
            "{frame} mm³ against {ball}"
        );
        assert_eq!(count(&v.hollow), count(&v.frame));
        assert_eq!(v.dropped, 0);
        let t = (20.0 - (8000.0 - frame).cbrt()) / 2.0;
        assert!(
            (v.wall - t).abs() < v.frame.spacing as f64 / 3.0,
            "wall {} mm, want {t}",
            v.wall
        );
    }

    /// A voxel touching the main piece only along an edge is not part of it.
    #[test]
    fn the_largest_piece_is_face_connected() {
        let mut g = Grid3::filled(Vec3::ZERO, 1.0, [4, 4, 1], 0u8);
        for i in [0, 1, 4, 5, 10] {
            g.data[i] = 27;
        }
        let p = largest_piece(&g);
        assert_eq!(count(&p), 4 * 27);
        assert_eq!(p.data[10], 0);
    }
}
