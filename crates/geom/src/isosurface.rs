//! Isosurfaces by marching cubes with a face-consistent ambiguity resolution.
//!
//! Each grid cube's corners are classified inside (value < level) or outside (value ≥ level,
//! so a sample exactly at the level is outside, consistently). Every cut edge gets one vertex,
//! computed once and shared by the (up to four) cubes around the edge. On each cube face the
//! surface crosses in segments between the face's cut edges; a face with four cut edges is
//! ambiguous and is decided by the sign of its bilinear saddle value (the asymptotic decider),
//! computed from the face's four samples in a fixed order, so the two cubes that share the face
//! decide it identically. The segments on a cube's six faces close into disjoint loops, and
//! each loop is triangulated as one disk, by a table built once for all 256 cases × face
//! decisions: `k` edge vertices → `k − 2` triangles, never a chord between two vertices of one
//! face; the few loops that have no such triangulation (the 9-edge loop of case 7 with two
//! faces joined, some 8- and 12-edge loops of cases 10, 12 and 13) become a fan of `k`
//! triangles around a vertex at their centroid, as in Lewiner's tables. The cube's interior
//! is never resolved into a tunnel. Hence:
//!
//! * watertight and manifold: every segment on an inner face is the border of exactly the two
//!   loops on its two sides, walked once each way; no other edge lies in a face, so no edge
//!   is shared by cubes other than the segments; around a cut edge the fans of its four cubes
//!   chain into one disk;
//! * no more triangles than a marching cubes that decides faces the same way and may add
//!   tunnels (Lewiner's MC33, as in scikit-image): on the peer benchmark's Schwarz P grids the
//!   counts are the same (see `tests/isosurface.rs`);
//! * triangles oriented from the inside (values below the level) to the outside;
//! * no zero-area triangles: cut positions are kept [`T_MIN`] of an edge away from its
//!   samples, so a level that hits samples exactly gives small, but proper, triangles.
//!
//! The surface is open where it meets the grid's border (pad the grid with outside samples for
//! a closed mesh). The grid is swept layer by layer ([`LayerMesher`]): only two layers of
//! samples, their inside codes and edge-vertex tables are alive at once, so a field can be
//! meshed at sizes whose full sample grid would not fit in memory; each layer's work runs in
//! parallel over blocks of rows, into per-block buffers reused from layer to layer. Output
//! order does not depend on the thread count.

use crate::field::Field;
use crate::grid::Grid3;
use crate::mesh::Mesh;
use glam::{Vec2, Vec3};
use rayon::prelude::*;
use std::sync::OnceLock;

/// Cut positions are clamped to `[T_MIN, 1 − T_MIN]` along their edge, so vertices never sit
/// on a sample (where several of them would coincide).
pub const T_MIN: f32 = 1.0 / 256.0;

// Cube numbering. Corner c: bit 0 = x, bit 1 = y, bit 2 = z. Edge e = 4·axis + k, k holding
// the start corner's bits on the two other axes (lower axis first). Face f = 2·axis + side.

/// Corners of each face in the canonical order (u, v) = 00, 10, 01, 11, u < v the face's axes:
/// the same global samples in the same order from both cubes that share the face.
const FACE_CORNERS: [[usize; 4]; 6] = [
    [0, 2, 4, 6],
    [1, 3, 5, 7],
    [0, 1, 4, 5],
    [2, 3, 6, 7],
    [0, 1, 2, 3],
    [4, 5, 6, 7],
];

const ONES: u64 = 0x0101_0101_0101_0101;

/// The edge slot of a vertex inside the cube, for the loops that have no triangulation of
/// their own (see [`triangulate`]).
const CENTRE: usize = 12;

/// Whether the centre of an ambiguous face (corners `v00, v11` on one side, `v10, v01` on the
/// other) is inside: the bilinear interpolant's saddle value `(ad − bc)/(a + d − b − c)` (values
/// relative to the level) is below zero. The denominator's sign is that of `a` on an ambiguous
/// face, and never zero. A saddle exactly at the level counts as outside, like a sample.
#[inline]
fn centre_inside(v: [f32; 4], level: f32) -> bool {
    let l = level as f64;
    let [a, b, c, d] = v.map(|x| x as f64 - l);
    let num = a * d - b * c;
    if a + d - b - c > 0.0 {
        num < 0.0
    } else {
        num > 0.0
    }
}

/// The case tables: per case, its ambiguous faces; per (case, face decisions), its triangles.
struct Tables {
    /// Bit f set when face f of the case is ambiguous.
    amb: [u8; 256],
    /// `(case << 6 | decisions)` → `offset << 5 | centre << 4 | count` into `tris`; decision
    /// bit f (for ambiguous faces only) set when the face's centre is inside; `centre` when
    /// the triangles use a vertex inside the cube ([`CENTRE`]).
    entry: Vec<u32>,
    /// Triangles as cube edges, oriented inside → outside.
    tris: Vec<[u8; 3]>,
}

fn other_axes(axis: usize) -> (usize, usize) {
    match axis {
        0 => (1, 2),
        1 => (0, 2),
        _ => (0, 1),
    }
}

fn corner_pos(c: usize) -> Vec3 {
    Vec3::new((c & 1) as f32, (c >> 1 & 1) as f32, (c >> 2 & 1) as f32)
}

/// The edge between corners `a` and `b` (which differ in one bit).
fn edge_of(a: usize, b: usize) -> usize {
    let axis = (a ^ b).trailing_zeros() as usize;
    let s = a.min(b);
    let (u, v) = other_axes(axis);
    4 * axis + (s >> u & 1) + 2 * (s >> v & 1)
}

fn edge_ends(e: usize) -> (usize, usize) {
    let axis = e / 4;
    let (u, v) = other_axes(axis);
    let s = (e & 1) << u | (e >> 1 & 1) << v;
    (s, s | 1 << axis)
}

fn edge_mid(e: usize) -> Vec3 {
    let (a, b) = edge_ends(e);
    0.5 * (corner_pos(a) + corner_pos(b))
}

/// The two faces that contain edge `e`, as a bit set.
fn edge_faces(e: usize) -> u8 {
    let (s, _) = edge_ends(e);
    let (u, v) = other_axes(e / 4);
    1 << (2 * u + (s >> u & 1)) | 1 << (2 * v + (s >> v & 1))
}

fn face_normal(f: usize) -> Vec3 {
    let mut n = [0.0; 3];
    n[f / 2] = if f & 1 == 1 { 1.0 } else { -1.0 };
    Vec3::from_array(n)
}

/// Triangles of one loop of cube edges (in walking order), as a disk without interior
/// vertices: the least-area triangulation (on the edge midpoints) among those that use no
/// chord between two edges of one face, so that no chord can meet another cube's triangles.
/// None when there is no such triangulation: the 9-edge loops of two-faces-joined case 7 and
/// some 8- and 12-edge loops (cases 10, 12, 13), where Lewiner's tables also add a vertex
/// inside the cube; those become a fan around the loop's centroid (k triangles for k edges).
fn triangulate(lp: &[usize]) -> Option<Vec<[u8; 3]>> {
    let k = lp.len();
    let ok = |i: usize, j: usize| {
        let d = (j + k - i) % k;
        d == 1 || d == k - 1 || edge_faces(lp[i]) & edge_faces(lp[j]) == 0
    };
    let area = |i: usize, m: usize, j: usize| {
        let [a, b, c] = [lp[i], lp[m], lp[j]].map(edge_mid);
        0.5 * (b - a).cross(c - a).length()
    };
    let mut best = vec![vec![f32::INFINITY; k]; k];
    let mut pick = vec![vec![0usize; k]; k];
    for i in 0..k - 1 {
        best[i][i + 1] = 0.0;
    }
    for len in 2..k {
        for i in 0..k - len {
            let j = i + len;
            for m in i + 1..j {
                if !(ok(i, m) && ok(m, j)) {
                    continue;
                }
                let c = best[i][m] + best[m][j] + area(i, m, j);
                if c < best[i][j] - 1e-6 {
                    best[i][j] = c;
                    pick[i][j] = m;
                }
            }
        }
    }
    if !best[0][k - 1].is_finite() {
        return None;
    }
    let mut out = Vec::new();
    let mut stack = vec![(0, k - 1)];
    while let Some((i, j)) = stack.pop() {
        if j - i < 2 {
            continue;
        }
        let m = pick[i][j];
        out.push([lp[i], lp[m], lp[j]].map(|e| e as u8));
        stack.push((i, m));
        stack.push((m, j));
    }
    Some(out)
}

/// The loops of cut edges of a case under the given face decisions, each in walking order
/// (inside corners on the right seen from outside the cube, which orients the loop's
/// triangles from inside to outside).
fn loops(case: usize, amb: u8, dec: usize) -> Vec<Vec<usize>> {
    let ins = |c: usize| case >> c & 1 == 1;
    let mut next = [usize::MAX; 12];
    for f in 0..6 {
        let fc = FACE_CORNERS[f];
        let cyc = [fc[0], fc[1], fc[3], fc[2]];
        let mut segs = Vec::new();
        if amb >> f & 1 == 1 {
            // Cut off the corners on the other side than the centre.
            let centre_in = dec >> f & 1 == 1;
            for i in 0..4 {
                if ins(cyc[i]) != centre_in {
                    segs.push((
                        edge_of(cyc[(i + 3) % 4], cyc[i]),
                        edge_of(cyc[i], cyc[(i + 1) % 4]),
                    ));
                }
            }
        } else {
            let cut: Vec<usize> = (0..4)
                .filter(|&i| ins(cyc[i]) != ins(cyc[(i + 1) % 4]))
                .map(|i| edge_of(cyc[i], cyc[(i + 1) % 4]))
                .collect();
            assert!(cut.is_empty() || cut.len() == 2);
            if cut.len() == 2 {
                segs.push((cut[0], cut[1]));
            }
        }
        let n = face_normal(f);
        for (p, q) in segs {
            let (a, b) = edge_ends(p);
            let cin = corner_pos(if ins(a) { a } else { b });
            let (pp, qq) = (edge_mid(p), edge_mid(q));
            let left = (qq - pp).cross(cin - pp).dot(n) > 0.0;
            let (p, q) = if left { (q, p) } else { (p, q) };
            assert_eq!(next[p], usize::MAX, "case {case}: edge {p} leaves twice");
            next[p] = q;
        }
    }
    let mut seen = 0u16;
    let mut out = Vec::new();
    for e in 0..12 {
        let (a, b) = edge_ends(e);
        let cut = ins(a) != ins(b);
        assert_eq!(cut, next[e] != usize::MAX, "case {case}: edge {e}");
        if !cut || seen >> e & 1 == 1 {
            continue;
        }
        let mut lp = Vec::new();
        let mut x = e;
        while seen >> x & 1 == 0 {
            seen |= 1 << x;
            lp.push(x);
            x = next[x];
        }
        assert_eq!(x, e, "case {case}: open loop");
        out.push(lp);
    }
    out
}

fn tables() -> &'static Tables {
    static T: OnceLock<Tables> = OnceLock::new();
    T.get_or_init(|| {
        let mut t = Tables {
            amb: [0; 256],
            entry: vec![0; 256 * 64],
            tris: Vec::new(),
        };
        for case in 0..256 {
            let ins = |c: usize| case >> c & 1 == 1;
            let mut amb = 0u8;
            for (f, fc) in FACE_CORNERS.iter().enumerate() {
                if ins(fc[0]) == ins(fc[3]) && ins(fc[1]) == ins(fc[2]) && ins(fc[0]) != ins(fc[1])
                {
                    amb |= 1 << f;
                }
            }
            t.amb[case] = amb;
            for dec in 0..64 {
                if dec & !(amb as usize) != 0 {
                    continue;
                }
                let start = t.tris.len();
                let mut centre = 0;
                for lp in loops(case, amb, dec) {
                    match triangulate(&lp) {
                        Some(tris) => t.tris.extend(tris),
                        None => {
                            // A fan around a vertex inside the cube (edge slot 12), first in
                            // each triangle.
                            centre += 1;
                            let k = lp.len();
                            t.tris.extend(
                                (0..k).map(|i| [CENTRE as u8, lp[i] as u8, lp[(i + 1) % k] as u8]),
                            );
                        }
                    }
                }
                let count = t.tris.len() - start;
                assert!(count < 16 && centre <= 1);
                t.entry[case << 6 | dec] = (start as u32) << 5 | centre << 4 | count as u32;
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

/// The core sweep: `layer(k, out)` fills the `nx·ny` samples of layer k (x fastest), at the
/// points of [`Grid3::axes`]; a [`LayerMesher`] fed in order.
pub fn extract_layers(
    origin: Vec3,
    spacing: f32,
    dims: [usize; 3],
    level: f32,
    mut layer: impl FnMut(usize, &mut [f32]),
) -> Mesh {
    let [nx, ny, nz] = dims;
    if nx < 2 || ny < 2 || nz < 2 {
        return Mesh::default();
    }
    let zs = &Grid3::<f32>::axes(origin, spacing, dims)[2];
    let mut m = LayerMesher::new(origin.truncate(), spacing, [nx, ny], level);
    for (k, &z) in zs.iter().enumerate() {
        m.push_with(z, |out| layer(k, out));
    }
    m.finish()
}

/// Marching cubes fed one z-layer of samples at a time, by a loop the caller owns.
///
/// Why a push form: callers that produce their samples layer by layer in their own loop (the
/// slicer's voxel layers of a printed solid, a solver's output planes) cannot hand over a
/// callback, and should not hold the whole N³ grid only to mesh it. The mesher keeps two
/// layers (samples, inside codes, edge-vertex ids) and the mesh so far; each [`Self::push`]
/// meshes the slab between the previous layer and the new one at once. Layers may come at any
/// strictly increasing z (non-uniform spacing is fine); x and y follow
/// `origin + spacing·(i, j)`, computed as in [`Grid3::axes`]. The result is the same mesh, bit
/// for bit, as [`extract_layers`] on the same samples.
pub struct LayerMesher {
    nx: usize,
    ny: usize,
    level: f32,
    xs: Vec<f32>,
    ys: Vec<f32>,
    /// Rows per parallel block.
    rows: usize,
    lo: Layer,
    hi: Layer,
    /// Local vertex ids of the edges from layer `lo` up to `hi`, per node.
    zid: Vec<u32>,
    /// z of layer `lo`, and the number of layers pushed.
    z: f32,
    count: usize,
    blocks: Vec<Scratch>,
    mesh: Mesh,
}

#[derive(Default)]
struct Layer {
    v: Vec<f32>,
    /// Per node, inside bits of the cell square (i, j)…(i+1, j+1): bit 0 (i, j), 1 (i+1, j),
    /// 2 (i, j+1), 3 (i+1, j+1); past the last column/row the missing corners repeat the
    /// node's own bits (no cut there).
    q: Vec<u8>,
    /// Block-local vertex ids of the +x and +y edges from each node (valid on cut edges only).
    xid: Vec<u32>,
    yid: Vec<u32>,
    /// Per block, the global id of its first vertex.
    base: Vec<u32>,
}

#[derive(Default)]
struct Scratch {
    pos: Vec<Vec3>,
    tris: Vec<[u32; 3]>,
    /// Cube-centre vertices of this block's slab, and the triangles whose first corner is
    /// one of them (as a block-local index until the block's vertices are appended).
    centres: Vec<Vec3>,
    fix: Vec<u32>,
}

#[inline]
// Not `clamp`: `max` then `min` takes a NaN ratio (NaN or infinite samples) to T_MIN, where
// `clamp` would keep the NaN.
#[allow(clippy::manual_clamp)]
fn cut_at(a: f32, b: f32, level: f32) -> f32 {
    ((level - a) / (b - a)).max(T_MIN).min(1.0 - T_MIN)
}

impl LayerMesher {
    /// A mesher for layers of `dims[0]·dims[1]` samples at x = origin.x + spacing·i,
    /// y = origin.y + spacing·j, of the level set `level` (inside below it).
    pub fn new(origin: Vec2, spacing: f32, dims: [usize; 2], level: f32) -> Self {
        let [nx, ny] = dims;
        let [xs, ys, _] = Grid3::<f32>::axes(origin.extend(0.0), spacing, [nx, ny, 0]);
        let rows = ny.div_ceil(4 * rayon::current_num_threads()).max(1);
        let nb = ny.div_ceil(rows);
        let n = if nx < 2 || ny < 2 { 0 } else { nx * ny };
        let layer = || Layer {
            v: vec![0.0; n],
            q: vec![0; n],
            xid: vec![0; n],
            yid: vec![0; n],
            base: vec![0; nb],
        };
        LayerMesher {
            nx,
            ny,
            level,
            xs,
            ys,
            rows,
            lo: layer(),
            hi: layer(),
            zid: vec![0; n],
            z: f32::NEG_INFINITY,
            count: 0,
            blocks: (0..nb).map(|_| Scratch::default()).collect(),
            mesh: Mesh::default(),
        }
    }

    /// Adds the layer at height `z` (above every earlier one), samples x fastest.
    pub fn push(&mut self, z: f32, samples: &[f32]) {
        assert_eq!(samples.len(), self.nx * self.ny, "layer size");
        self.push_with(z, |out| out.copy_from_slice(samples));
    }

    /// Adds the layer at height `z`, whose samples `fill` writes in place (no copy).
    fn push_with(&mut self, z: f32, fill: impl FnOnce(&mut [f32])) {
        if self.hi.v.is_empty() {
            return; // fewer than 2 samples along x or y: no cells
        }
        assert!(
            self.count == 0 || z > self.z,
            "layers must come at increasing z ({z} after {})",
            self.z
        );
        fill(&mut self.hi.v);
        self.vertices(z);
        if self.count > 0 {
            self.cubes();
        }
        std::mem::swap(&mut self.lo, &mut self.hi);
        self.z = z;
        self.count += 1;
    }

    /// The mesh of every slab pushed (empty before two layers).
    pub fn finish(self) -> Mesh {
        if self.count < 2 {
            return Mesh::default();
        }
        self.mesh
    }

    /// Inside codes of layer `hi`, and the vertices on its +x, +y edges and on the edges
    /// down to layer `lo`.
    fn vertices(&mut self, z: f32) {
        let (nx, ny, level, rows) = (self.nx, self.ny, self.level, self.rows);
        let (xs, ys, z0) = (&self.xs, &self.ys, self.z);
        let zmask = if self.count == 0 { 0u8 } else { 1 };
        let zword = zmask as u64 * ONES;
        let lo = &self.lo;
        let Layer {
            v,
            q,
            xid,
            yid,
            base,
        } = &mut self.hi;
        let hv: &[f32] = v;
        let chunk = rows * nx;
        q.par_chunks_mut(chunk)
            .zip(xid.par_chunks_mut(chunk))
            .zip(yid.par_chunks_mut(chunk))
            .zip(self.zid.par_chunks_mut(chunk))
            .zip(self.blocks.par_iter_mut())
            .enumerate()
            .for_each(|(b, ((((q, xid), yid), zid), s))| {
                s.pos.clear();
                for (jj, qrow) in q.chunks_mut(nx).enumerate() {
                    let j = b * rows + jj;
                    let r0 = &hv[j * nx..(j + 1) * nx];
                    let r1 = if j + 1 < ny {
                        &hv[(j + 1) * nx..(j + 2) * nx]
                    } else {
                        r0
                    };
                    for i in 0..nx - 1 {
                        qrow[i] = (r0[i] < level) as u8
                            | ((r0[i + 1] < level) as u8) << 1
                            | ((r1[i] < level) as u8) << 2
                            | ((r1[i + 1] < level) as u8) << 3;
                    }
                    let (b0, b2) = ((r0[nx - 1] < level) as u8, (r1[nx - 1] < level) as u8);
                    qrow[nx - 1] = (b0 * 3) | (b2 * 12);
                    let qlo = &lo.q[j * nx..(j + 1) * nx];
                    let mut i = 0;
                    while i < nx {
                        if i + 8 <= nx {
                            let w = u64::from_le_bytes(qrow[i..i + 8].try_into().unwrap());
                            let wl = u64::from_le_bytes(qlo[i..i + 8].try_into().unwrap());
                            if w == (w & ONES) * 15 && (w ^ wl) & zword == 0 {
                                i += 8;
                                continue;
                            }
                        }
                        let a = qrow[i];
                        let xc = (a ^ a >> 1) & 1;
                        let yc = (a ^ a >> 2) & 1;
                        let zc = (a ^ qlo[i]) & zmask;
                        if xc | yc | zc != 0 {
                            let n = j * nx + i;
                            let l = jj * nx + i;
                            let v0 = hv[n];
                            if xc != 0 {
                                let t = cut_at(v0, hv[n + 1], level);
                                xid[l] = s.pos.len() as u32;
                                s.pos
                                    .push(Vec3::new(xs[i] + t * (xs[i + 1] - xs[i]), ys[j], z));
                            }
                            if yc != 0 {
                                let t = cut_at(v0, hv[n + nx], level);
                                yid[l] = s.pos.len() as u32;
                                s.pos
                                    .push(Vec3::new(xs[i], ys[j] + t * (ys[j + 1] - ys[j]), z));
                            }
                            if zc != 0 {
                                let t = cut_at(lo.v[n], v0, level);
                                zid[l] = s.pos.len() as u32;
                                s.pos.push(Vec3::new(xs[i], ys[j], z0 + t * (z - z0)));
                            }
                        }
                        i += 1;
                    }
                }
            });
        for (b, s) in self.blocks.iter().enumerate() {
            let first = self.mesh.positions.len();
            assert!(
                first + s.pos.len() < u32::MAX as usize,
                "isosurface: too many vertices for u32 ids"
            );
            base[b] = first as u32;
            self.mesh.positions.extend_from_slice(&s.pos);
        }
    }

    /// The triangles of the slab between layers `lo` and `hi`.
    fn cubes(&mut self) {
        let (nx, ny, level, rows) = (self.nx, self.ny, self.level, self.rows);
        let tab = tables();
        let (lo, hi, zid) = (&self.lo, &self.hi, &self.zid);
        let pos = &self.mesh.positions;
        self.blocks.par_iter_mut().enumerate().for_each(|(b, s)| {
            s.tris.clear();
            s.centres.clear();
            s.fix.clear();
            for j in b * rows..((b + 1) * rows).min(ny - 1) {
                let (ql, qh) = (&lo.q[j * nx..(j + 1) * nx], &hi.q[j * nx..(j + 1) * nx]);
                let mut i = 0;
                while i < nx - 1 {
                    if i + 8 < nx {
                        let wl = u64::from_le_bytes(ql[i..i + 8].try_into().unwrap());
                        let wh = u64::from_le_bytes(qh[i..i + 8].try_into().unwrap());
                        if wl == wh && wl == (wl & ONES) * 15 {
                            i += 8;
                            continue;
                        }
                    }
                    let case = (ql[i] | qh[i] << 4) as usize;
                    if case != 0 && case != 255 {
                        let n = j * nx + i;
                        let amb = tab.amb[case];
                        let mut key = case << 6;
                        if amb != 0 {
                            let v = [&lo.v, &hi.v];
                            let val = |c: usize| v[c >> 2][n + (c >> 1 & 1) * nx + (c & 1)];
                            for (f, fc) in FACE_CORNERS.iter().enumerate() {
                                if amb >> f & 1 == 1 && centre_inside(fc.map(val), level) {
                                    key |= 1 << f;
                                }
                            }
                        }
                        let e = tab.entry[key];
                        let (off, cnt) = ((e >> 5) as usize, (e & 15) as usize);
                        let (r0, r1) = (j / rows, (j + 1) / rows);
                        let (l0, l1, h0, h1) = (lo.base[r0], lo.base[r1], hi.base[r0], hi.base[r1]);
                        let (m, p) = (n + nx, n + 1);
                        let ids = [
                            lo.xid[n].wrapping_add(l0),
                            lo.xid[m].wrapping_add(l1),
                            hi.xid[n].wrapping_add(h0),
                            hi.xid[m].wrapping_add(h1),
                            lo.yid[n].wrapping_add(l0),
                            lo.yid[p].wrapping_add(l0),
                            hi.yid[n].wrapping_add(h0),
                            hi.yid[p].wrapping_add(h0),
                            zid[n].wrapping_add(h0),
                            zid[p].wrapping_add(h0),
                            zid[m].wrapping_add(h1),
                            zid[m + 1].wrapping_add(h1),
                        ];
                        let tris = &tab.tris[off..off + cnt];
                        if e & 16 == 0 {
                            for t in tris {
                                s.tris.push(t.map(|e| ids[e as usize]));
                            }
                        } else {
                            let c = s.centres.len() as u32;
                            let (mut sum, mut k) = (Vec3::ZERO, 0.0);
                            for t in tris {
                                if t[0] as usize == CENTRE {
                                    sum += pos[ids[t[1] as usize] as usize];
                                    k += 1.0;
                                    s.fix.push(s.tris.len() as u32);
                                    s.tris.push([c, ids[t[1] as usize], ids[t[2] as usize]]);
                                } else {
                                    s.tris.push(t.map(|e| ids[e as usize]));
                                }
                            }
                            s.centres.push(sum / k);
                        }
                    }
                    i += 1;
                }
            }
        });
        for s in &mut self.blocks {
            let base = self.mesh.positions.len() as u32;
            self.mesh.positions.extend_from_slice(&s.centres);
            for &t in &s.fix {
                s.tris[t as usize][0] += base;
            }
            self.mesh.triangles.extend_from_slice(&s.tris);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    /// Every table entry: each cut edge in exactly one loop, each loop a disk of k − 2
    /// triangles, interior chords used twice (once each way), loop segments once.
    #[test]
    fn tables_are_disks() {
        let t = tables();
        let mut entries = 0;
        for case in 0..256usize {
            let amb = t.amb[case];
            for dec in 0..64usize {
                if dec & !(amb as usize) != 0 {
                    continue;
                }
                entries += 1;
                let e = t.entry[case << 6 | dec];
                let tris = &t.tris[(e >> 5) as usize..((e >> 5) + (e & 15)) as usize];
                let lps = loops(case, amb, dec);
                let cut: usize = lps.iter().map(Vec::len).sum();
                let centre = (e >> 4 & 1) as usize;
                assert_eq!(tris.len(), cut - 2 * lps.len() + 2 * centre, "case {case}");
                let mut dir: HashMap<(u8, u8), i32> = HashMap::new();
                for tri in tris {
                    for k in 0..3 {
                        *dir.entry((tri[k], tri[(k + 1) % 3])).or_default() += 1;
                    }
                }
                for lp in &lps {
                    for k in 0..lp.len() {
                        let (a, b) = (lp[k] as u8, lp[(k + 1) % lp.len()] as u8);
                        assert_eq!(dir.remove(&(a, b)), Some(1), "case {case}: segment");
                        assert_eq!(dir.get(&(b, a)), None, "case {case}: segment");
                    }
                }
                for (&(a, b), &c) in &dir {
                    assert_eq!(c, 1, "case {case}: chord");
                    assert_eq!(dir.get(&(b, a)), Some(&1), "case {case}: chord");
                    if a as usize != CENTRE && b as usize != CENTRE {
                        assert_eq!(edge_faces(a as usize) & edge_faces(b as usize), 0);
                    }
                }
            }
        }
        assert!(entries > 256);
    }

    /// Case 1 (corner 0 inside): one triangle facing away from the corner.
    #[test]
    fn orientation() {
        let t = tables();
        let e = t.entry[1 << 6];
        assert_eq!(e & 31, 1);
        let tri = t.tris[(e >> 5) as usize].map(|e| edge_mid(e as usize));
        let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]);
        assert!(n.dot(Vec3::ONE) > 0.0);
    }
}
