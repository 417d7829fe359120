//! Isosurfaces by marching tetrahedra over the Kuhn split of each grid cube.
//!
//! Each cube is cut into six tetrahedra along its main diagonal; every cut edge is the same
//! edge seen from every cube that shares it, so the surface is watertight and manifold by
//! construction (no ambiguous cases, unlike marching cubes), and each triangle is oriented
//! from the inside (values below the level) to the outside. The grid is swept layer by layer:
//! only two layers of samples and their edge-vertex tables are alive at once, so a field can
//! be meshed at sizes whose full sample grid would not fit in memory.

use crate::field::Field;
use crate::grid::Grid3;
use crate::mesh::Mesh;
use glam::Vec3;
use rayon::prelude::*;
use std::sync::OnceLock;

const NONE: u32 = u32::MAX;

/// The six tetrahedra of the cube, as paths 0 → a → b → 7 through its corners
/// (corner bits: x = 1, y = 2, z = 4).
const TETS: [[u8; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// An edge as (start corner, direction bits); the end corner is `start | dir`.
type Edge = (u8, u8);
/// Per tetrahedron and inside-pattern: up to two triangles of edges.
type Table = [[([[Edge; 3]; 2], u8); 16]; 6];

fn corner(c: u8) -> Vec3 {
    Vec3::new((c & 1) as f32, ((c >> 1) & 1) as f32, ((c >> 2) & 1) as f32)
}

fn table() -> &'static Table {
    static T: OnceLock<Table> = OnceLock::new();
    T.get_or_init(|| {
        let mut t = [[([[(0u8, 0u8); 3]; 2], 0u8); 16]; 6];
        for (ti, tet) in TETS.iter().enumerate() {
            for case in 0..16u8 {
                let inn: Vec<u8> = (0..4)
                    .filter(|m| case >> m & 1 == 1)
                    .map(|m| tet[m])
                    .collect();
                let out: Vec<u8> = (0..4)
                    .filter(|m| case >> m & 1 == 0)
                    .map(|m| tet[m])
                    .collect();
                let e = |a: u8, b: u8| -> Edge { (a.min(b), a ^ b) }; // corners nest: min is the subset
                let tris: Vec<[Edge; 3]> = match (inn.len(), out.len()) {
                    (1, 3) => vec![[e(inn[0], out[0]), e(inn[0], out[1]), e(inn[0], out[2])]],
                    (3, 1) => vec![[e(out[0], inn[0]), e(out[0], inn[1]), e(out[0], inn[2])]],
                    (2, 2) => {
                        let q = [
                            e(inn[0], out[0]),
                            e(inn[0], out[1]),
                            e(inn[1], out[1]),
                            e(inn[1], out[0]),
                        ];
                        vec![[q[0], q[1], q[2]], [q[0], q[2], q[3]]]
                    }
                    _ => vec![],
                };
                let dir = if inn.is_empty() || out.is_empty() {
                    Vec3::ZERO
                } else {
                    corner(out[0]) - corner(inn[0])
                };
                for (k, mut tri) in tris.into_iter().enumerate() {
                    let m = tri.map(|(a, d)| 0.5 * (corner(a) + corner(a | d)));
                    if (m[1] - m[0]).cross(m[2] - m[0]).dot(dir) < 0.0 {
                        tri.swap(1, 2);
                    }
                    t[ti][case as usize].0[k] = tri;
                    t[ti][case as usize].1 += 1;
                }
            }
        }
        t
    })
}

/// Mesh of the level set `level` of a sample grid.
pub fn extract(grid: &Grid3<f32>, level: f32) -> Mesh {
    let layer = grid.dims[0] * grid.dims[1];
    extract_layers(grid.origin, grid.spacing, grid.dims, level, |k, out| {
        out.copy_from_slice(&grid.data[k * layer..(k + 1) * layer])
    })
}

/// Mesh of the level set of a field sampled on the grid, one layer at a time (in parallel
/// within a layer); memory stays proportional to one layer plus the output.
pub fn extract_field(
    field: &impl Field,
    origin: Vec3,
    spacing: f32,
    dims: [usize; 3],
    level: f32,
) -> Mesh {
    let [xs, ys, zs] = Grid3::<f32>::axes(origin, spacing, dims);
    extract_layers(origin, spacing, dims, level, |k, out| {
        out.par_chunks_mut(dims[0])
            .enumerate()
            .for_each(|(j, row)| field.eval_row(&xs, ys[j], zs[k], row))
    })
}

/// The core sweep: `layer(k, out)` fills the `nx·ny` samples of layer k.
pub fn extract_layers(
    origin: Vec3,
    spacing: f32,
    dims: [usize; 3],
    level: f32,
    mut layer: impl FnMut(usize, &mut [f32]),
) -> Mesh {
    let [nx, ny, nz] = dims;
    let mut mesh = Mesh::default();
    if nx < 2 || ny < 2 || nz < 2 {
        return mesh;
    }
    let [xs, ys, zs] = Grid3::<f32>::axes(origin, spacing, dims);
    let n = nx * ny;
    let (mut lo, mut hi) = (vec![0f32; n], vec![0f32; n]);
    let (mut plane_lo, mut plane_hi) = (vec![NONE; 3 * n], vec![NONE; 3 * n]);
    let mut vert = vec![NONE; 4 * n];
    layer(0, &mut lo);
    let ctx = Ctx {
        nx,
        ny,
        xs: &xs,
        ys: &ys,
        level,
    };
    ctx.plane_vertices(&lo, zs[0], &mut plane_lo, &mut mesh.positions);
    for k in 0..nz - 1 {
        layer(k + 1, &mut hi);
        ctx.plane_vertices(&hi, zs[k + 1], &mut plane_hi, &mut mesh.positions);
        ctx.vertical_vertices(&lo, &hi, [zs[k], zs[k + 1]], &mut vert, &mut mesh.positions);
        let tris = ctx.slab_triangles([&lo, &hi], [&plane_lo, &plane_hi], &vert);
        mesh.triangles.extend(tris);
        std::mem::swap(&mut lo, &mut hi);
        std::mem::swap(&mut plane_lo, &mut plane_hi);
    }
    mesh
}

struct Ctx<'a> {
    nx: usize,
    ny: usize,
    xs: &'a [f32],
    ys: &'a [f32],
    level: f32,
}

fn cut(a: f32, b: f32, level: f32) -> Option<f32> {
    ((a < level) != (b < level)).then(|| (level - a) / (b - a))
}

impl Ctx<'_> {
    /// Vertices on the in-plane edges (+x, +y, +x+y) of one layer, ids into `ids[3·node + d]`.
    fn plane_vertices(&self, v: &[f32], z: f32, ids: &mut [u32], out: &mut Vec<Vec3>) {
        self.edge_vertices([v, v], [z, z], &[(1, 0), (0, 1), (1, 1)], ids, out);
    }

    /// Vertices on the edges from layer k up to k+1 (+z, +x+z, +y+z, +x+y+z).
    fn vertical_vertices(
        &self,
        lo: &[f32],
        hi: &[f32],
        z: [f32; 2],
        ids: &mut [u32],
        out: &mut Vec<Vec3>,
    ) {
        self.edge_vertices([lo, hi], z, &[(0, 0), (1, 0), (0, 1), (1, 1)], ids, out);
    }

    /// Vertices on the edges from each node of layer `v[0]` (at z[0]) to the node offset by
    /// `steps[d]` in layer `v[1]` (at z[1]); ids into `ids[steps.len()·node + d]`, rows in
    /// parallel, numbered in row order.
    fn edge_vertices(
        &self,
        v: [&[f32]; 2],
        z: [f32; 2],
        steps: &[(usize, usize)],
        ids: &mut [u32],
        out: &mut Vec<Vec3>,
    ) {
        let (nx, ny, m) = (self.nx, self.ny, steps.len());
        let rows: Vec<Vec<Vec3>> = ids
            .par_chunks_mut(m * nx)
            .enumerate()
            .map(|(j, ids)| {
                let mut pts = Vec::new();
                for i in 0..nx {
                    let a = v[0][j * nx + i];
                    let p = Vec3::new(self.xs[i], self.ys[j], z[0]);
                    for (d, &(di, dj)) in steps.iter().enumerate() {
                        ids[m * i + d] = NONE;
                        if i + di >= nx || j + dj >= ny {
                            continue;
                        }
                        if let Some(t) = cut(a, v[1][(j + dj) * nx + i + di], self.level) {
                            let q = Vec3::new(self.xs[i + di], self.ys[j + dj], z[1]);
                            ids[m * i + d] = pts.len() as u32;
                            pts.push(p + t * (q - p));
                        }
                    }
                }
                pts
            })
            .collect();
        append_rows(rows, ids, m * nx, out);
    }

    fn slab_triangles(&self, v: [&[f32]; 2], plane: [&[u32]; 2], vert: &[u32]) -> Vec<[u32; 3]> {
        let (nx, ny, level) = (self.nx, self.ny, self.level);
        let tab = table();
        let rows: Vec<Vec<[u32; 3]>> = (0..ny - 1)
            .into_par_iter()
            .map(|j| {
                let mut tris = Vec::new();
                for i in 0..nx - 1 {
                    let node = |c: u8| (j + (c as usize >> 1 & 1)) * nx + i + (c as usize & 1);
                    let mut inside = 0u8;
                    for c in 0..8u8 {
                        inside |= ((v[(c >> 2) as usize][node(c)] < level) as u8) << c;
                    }
                    if inside == 0 || inside == 255 {
                        continue;
                    }
                    let edge = |(a, d): Edge| -> u32 {
                        if d & 4 == 0 {
                            plane[(a >> 2) as usize][3 * node(a) + d as usize - 1]
                        } else {
                            vert[4 * node(a) + (d - 4) as usize]
                        }
                    };
                    for (t, tet) in TETS.iter().enumerate() {
                        let case = (0..4).fold(0usize, |acc, m| {
                            acc | (((inside >> tet[m]) & 1) as usize) << m
                        });
                        let (tt, count) = &tab[t][case];
                        for tri in &tt[..*count as usize] {
                            tris.push(tri.map(edge));
                        }
                    }
                }
                tris
            })
            .collect();
        rows.concat()
    }
}

/// Appends per-row vertex lists in order and turns the rows' local ids into global ones.
fn append_rows(rows: Vec<Vec<Vec3>>, ids: &mut [u32], row_len: usize, out: &mut Vec<Vec3>) {
    let mut bases = Vec::with_capacity(rows.len());
    for r in &rows {
        bases.push(out.len() as u32);
        out.extend_from_slice(r);
    }
    ids.par_chunks_mut(row_len)
        .zip(bases)
        .for_each(|(ids, base)| {
            for id in ids.iter_mut().filter(|id| **id != NONE) {
                *id += base;
            }
        });
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_has_every_case() {
        let t = table();
        for tet in t {
            assert_eq!(tet[0].1, 0);
            assert_eq!(tet[15].1, 0);
            for case in 1..15 {
                let ones = (case as u32).count_ones();
                assert_eq!(tet[case].1, if ones == 2 { 2 } else { 1 });
            }
        }
    }
}
