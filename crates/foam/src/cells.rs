//! Voronoi cells of the seeds, for evaluating Algorithm 1 fast with its semantics: each seed's Voronoi edges are built once (the
//! bisector line of every pair of candidate neighbours, clipped to the interval where no
//! other candidate is nearer), then a point tests only the edges of its closest seed:
//! solid iff the foot of the perpendicular from q lies on an edge and within τ of q.
//! Edges are cached per coarse cell and shared by all the slices that cross it.

use crate::eval::coarse_cell;
use crate::{FoamError, FoamParams};
use glam::{IVec3, Vec3};
use rayon::prelude::*;
use std::cell::RefCell;
use std::collections::HashMap;
use std::sync::{Arc, OnceLock};

/// One Voronoi edge of a seed, relative to the seed: points c + t·d (d unit), t ∈ [t0, t1].
#[derive(Clone, Copy, Debug)]
pub(crate) struct Edge {
    /// A point of the edge's line, relative to the seed, mm.
    pub c: Vec3,
    /// The line's unit direction.
    pub d: Vec3,
    /// Where the edge starts along d from c, mm.
    pub t0: f32,
    /// Where it ends, mm.
    pub t1: f32,
}

/// A seed's Voronoi cell: its edges and the planes of its faces.
#[derive(Debug, Default)]
pub(crate) struct VoronoiCell {
    /// The cell's edges: the beams' axes.
    pub edges: Vec<Edge>,
    /// Each face's bisector plane relative to the seed: points p with n·p = h (n unit,
    /// pointing to the neighbour); the cell is n·p ≤ h.
    pub faces: Vec<(Vec3, f32)>,
}

/// A seed, and its cell built on first use (a slice needs only the cells of seeds near it).
#[derive(Debug)]
pub(crate) struct Cell {
    /// The seed, mm.
    pub seed: Vec3,
    coarse: IVec3,
    /// The seeds of the 2-ring of the seed's coarse cell, shared by the cell's seeds.
    ring: Arc<OnceLock<Vec<Vec3>>>,
    geometry: OnceLock<VoronoiCell>,
}

impl Cell {
    /// The seed's Voronoi cell; `cache` supplies its neighbours' seeds where it has them.
    pub(crate) fn voronoi(&self, p: &FoamParams, cache: &EdgeCache) -> &VoronoiCell {
        self.geometry.get_or_init(|| {
            let ring = self.ring.get_or_init(|| ring_seeds(p, cache, self.coarse));
            // Clip with the nearest first, sorting the rest only if they are needed: the
            // cell is usually complete within about two mean spacings.
            let spacing = (125.0 * p.cell.powi(3) / ring.len().max(1) as f32).cbrt();
            build_cell(self.seed, ring, 3.5 * p.cell, 2.2 * spacing)
        })
    }
}

/// The seeds of the 2-ring of cell `c`: copied from the cache's cells, drawn where missing.
fn ring_seeds(p: &FoamParams, cache: &EdgeCache, c: IVec3) -> Vec<Vec3> {
    let mut n = Vec::with_capacity(160);
    for k in -2..=2 {
        for j in -2..=2 {
            for i in -2..=2 {
                let o = c + IVec3::new(i, j, k);
                match cache.get(o) {
                    Some(cells) => n.extend(cells.iter().map(|c| c.seed)),
                    None => p.cell_seeds(o, &mut n),
                }
            }
        }
    }
    n
}

/// The Voronoi cell (edges and faces) of seed `s0` among the candidates `others` (its 2-ring: a superset of
/// its Voronoi neighbours, by the paper's shadow argument). The cell is built by clipping a
/// box of half-size `reach` around the seed with the bisector half-spaces, nearest seeds
/// first, stopping once the next bisector lies beyond the cell's farthest vertex; an edge is
/// where the faces of two seeds meet — the points equidistant to s0 and both, nearer than any
/// other seed: exactly the lines and intervals Algorithm 1 accepts.
#[cfg(test)]
fn cell_of(s0: Vec3, others: &[Vec3], reach: f32) -> VoronoiCell {
    build_cell(s0, others, reach, f32::INFINITY)
}

/// [`cell_of`], sorting first the seeds nearer than `near` (> 0; any choice gives the same
/// cell: the clipping order is the distance order either way).
fn build_cell(s0: Vec3, others: &[Vec3], reach: f32, near: f32) -> VoronoiCell {
    let near2 = near * near;
    // Buffers reused across cells: building a cell then allocates only its result.
    thread_local! {
        static SCRATCH: RefCell<(Vec<(f32, Vec3)>, Poly)> = RefCell::default();
    }
    SCRATCH.with_borrow_mut(|(a, poly)| {
        a.clear();
        a.extend(
            others
                .iter()
                .map(|&s| s - s0)
                .filter(|v| *v != Vec3::ZERO)
                .map(|v| (v.length_squared(), v)),
        );
        let by_distance = |x: &(f32, Vec3), y: &(f32, Vec3)| {
            x.0.total_cmp(&y.0)
                .then(x.1.to_array().partial_cmp(&y.1.to_array()).unwrap())
        };
        // Only the nearest few usually cut the cell: sort the seeds nearer than `bound` first,
        // then, if they are needed, those nearer than a bound grown by half, and so on.
        let (mut head, mut bound2) = (0, near2);
        poly.reset_cube(reach);
        let mut k = 0;
        while k < a.len() {
            while k == head {
                // The range is fixed at the loop's start; `head` grows within it on purpose.
                #[allow(clippy::mut_range_bound)]
                for i in head..a.len() {
                    if a[i].0 < bound2 {
                        a.swap(head, i);
                        head += 1;
                    }
                }
                a[k..head].sort_unstable_by(by_distance);
                bound2 = (bound2 * 2.25).max(1e-6);
            }
            let (l2, ak) = a[k];
            // Plane p·a = |a|²/2 lies |a|/2 from the seed: beyond every vertex, it cuts
            // nothing, and neither do the farther ones.
            if 0.25 * l2 > poly.max_r2() {
                break;
            }
            poly.clip(ak, 0.5 * l2, k as u32);
            k += 1;
        }
        let faces = poly
            .faces
            .iter()
            .filter(|f| f.plane < BOX)
            .map(|f| {
                let a = a[f.plane as usize].1;
                (a.normalize(), 0.5 * a.length())
            })
            .collect();
        VoronoiCell {
            edges: poly.edges(),
            faces,
        }
    })
}

const BOX: u32 = u32::MAX - 8;

/// A face of a [`Poly`]: its plane id and its vertex cycle, `idx[start..start + len]`.
#[derive(Clone, Copy)]
struct Face {
    plane: u32,
    start: u32,
    len: u32,
}

/// A convex polyhedron: vertices and faces, stored flat with the buffers `clip` works in, so
/// that clipping allocates nothing once they have grown.
#[derive(Default)]
struct Poly {
    verts: Vec<Vec3>,
    faces: Vec<Face>,
    idx: Vec<u32>,
    side: Vec<f32>,
    /// Cut edges (lower vertex, higher vertex) → the new vertex on them.
    cut: Vec<(u32, u32, u32)>,
    next_verts: Vec<Vec3>,
    next_faces: Vec<Face>,
    next_idx: Vec<u32>,
    ring: Vec<u32>,
    /// The new face's vertices with their angle about its centroid.
    angled: Vec<(f32, u32)>,
    renumber: Vec<u32>,
    /// Per vertex pair, the plane of the first face through it (see `edges`).
    first: Vec<u32>,
}

impl Poly {
    fn reset_cube(&mut self, r: f32) {
        self.verts.clear();
        self.verts.extend((0..8).map(|i| {
            Vec3::new(
                if i & 1 == 1 { r } else { -r },
                if i & 2 == 2 { r } else { -r },
                if i & 4 == 4 { r } else { -r },
            )
        }));
        let faces = [
            [0, 2, 6, 4],
            [1, 5, 7, 3],
            [0, 4, 5, 1],
            [2, 3, 7, 6],
            [0, 1, 3, 2],
            [4, 6, 7, 5],
        ];
        self.idx.clear();
        self.idx.extend(faces.iter().flatten());
        self.faces.clear();
        self.faces.extend((0..6).map(|f| Face {
            plane: BOX + f,
            start: 4 * f,
            len: 4,
        }));
    }

    fn max_r2(&self) -> f32 {
        self.verts
            .iter()
            .map(|v| v.length_squared())
            .fold(0.0, f32::max)
    }

    /// Keeps the part with p·n ≤ h; the cut face gets plane id `id`.
    fn clip(&mut self, n: Vec3, h: f32, id: u32) {
        let Poly {
            verts: old,
            faces: old_faces,
            idx: old_idx,
            side,
            cut,
            next_verts: verts,
            next_faces: faces,
            next_idx: idx,
            ring,
            angled,
            renumber,
            ..
        } = self;
        side.clear();
        side.extend(old.iter().map(|v| v.dot(n) - h));
        if side.iter().all(|&s| s <= 0.0) {
            return;
        }
        cut.clear();
        verts.clear();
        verts.extend_from_slice(old);
        faces.clear();
        idx.clear();
        ring.clear();
        for f in old_faces.iter() {
            let cycle = &old_idx[f.start as usize..(f.start + f.len) as usize];
            let start = idx.len();
            for e in 0..cycle.len() {
                let (u, v) = (cycle[e], cycle[(e + 1) % cycle.len()]);
                let (iu, iv) = (side[u as usize] <= 0.0, side[v as usize] <= 0.0);
                if iu {
                    idx.push(u);
                }
                if iu != iv {
                    // The other face through this edge made the same point: reuse it.
                    let key = (u.min(v), u.max(v));
                    let w = match cut.iter().find(|c| (c.0, c.1) == key) {
                        Some(c) => c.2,
                        None => {
                            let (su, sv) = (side[u as usize], side[v as usize]);
                            let t = su / (su - sv);
                            let (pu, pv) = (old[u as usize], old[v as usize]);
                            verts.push(pu + t * (pv - pu));
                            let w = (verts.len() - 1) as u32;
                            cut.push((key.0, key.1, w));
                            ring.push(w);
                            w
                        }
                    };
                    idx.push(w);
                }
            }
            if idx.len() - start >= 3 {
                faces.push(Face {
                    plane: f.plane,
                    start: start as u32,
                    len: (idx.len() - start) as u32,
                });
            } else {
                idx.truncate(start);
            }
        }
        // `ring`: the new vertices, once each, in increasing order.
        if ring.len() >= 3 {
            // Order the new face around its centroid (it is convex).
            let c = ring.iter().map(|&i| verts[i as usize]).sum::<Vec3>() / ring.len() as f32;
            let u = (verts[ring[0] as usize] - c).normalize();
            let w = n.normalize().cross(u);
            angled.clear();
            angled.extend(ring.iter().map(|&x| {
                let px = verts[x as usize] - c;
                (px.dot(w).atan2(px.dot(u)), x)
            }));
            angled.sort_by(|a, b| a.0.total_cmp(&b.0));
            faces.push(Face {
                plane: id,
                start: idx.len() as u32,
                len: ring.len() as u32,
            });
            idx.extend(angled.iter().map(|a| a.1));
        }
        // Drop vertices no face uses (the clipped-off ones), numbering in order of use.
        renumber.clear();
        renumber.resize(verts.len(), u32::MAX);
        old.clear();
        for v in idx.iter_mut() {
            if renumber[*v as usize] == u32::MAX {
                renumber[*v as usize] = old.len() as u32;
                old.push(verts[*v as usize]);
            }
            *v = renumber[*v as usize];
        }
        std::mem::swap(old_faces, faces);
        std::mem::swap(old_idx, idx);
    }

    /// Edges between two seed faces (box faces excluded), once each, in the order their
    /// second face reaches them.
    fn edges(&mut self) -> Vec<Edge> {
        const NONE: u32 = u32::MAX;
        let nv = self.verts.len();
        // The plane of the face that reached edge (u, v) first, u < v.
        let first = &mut self.first;
        first.clear();
        first.resize(nv * nv, NONE);
        let mut out = Vec::with_capacity(self.idx.len() / 2);
        for f in &self.faces {
            let cycle = &self.idx[f.start as usize..(f.start + f.len) as usize];
            for e in 0..cycle.len() {
                let (u, v) = (cycle[e], cycle[(e + 1) % cycle.len()]);
                let (a, b) = (u.min(v) as usize, u.max(v) as usize);
                let other = std::mem::replace(&mut first[a * nv + b], NONE);
                if other == NONE {
                    first[a * nv + b] = f.plane;
                } else if other < BOX && f.plane < BOX {
                    let (p, q) = (self.verts[a], self.verts[b]);
                    let len = (q - p).length();
                    if len > 0.0 {
                        out.push(Edge {
                            c: p,
                            d: (q - p) / len,
                            t0: 0.0,
                            t1: len,
                        });
                    }
                }
            }
        }
        out
    }
}

/// Cached cells (seeds with their edges) by coarse cell; a window that slides with z.
#[derive(Default)]
pub(crate) struct EdgeCache {
    cells: HashMap<IVec3, Arc<Vec<Cell>>>,
}

impl EdgeCache {
    /// Makes sure every coarse cell in [lo, hi] is built (in parallel), dropping cells whose
    /// z is below `lo.z`.
    pub(crate) fn ensure(&mut self, p: &FoamParams, lo: IVec3, hi: IVec3) {
        // Slices may come bottom up or top down: keep only the cells near the window.
        self.cells.retain(|c, _| c.z >= lo.z - 2 && c.z <= hi.z + 2);
        let missing: Vec<IVec3> = (lo.z..=hi.z)
            .flat_map(|z| {
                (lo.y..=hi.y).flat_map(move |y| (lo.x..=hi.x).map(move |x| IVec3::new(x, y, z)))
            })
            .filter(|c| !self.cells.contains_key(c))
            .collect();
        let built: Vec<(IVec3, Arc<Vec<Cell>>)> = missing
            .par_iter()
            .map(|&c| {
                let mut own = Vec::new();
                p.cell_seeds(c, &mut own);
                let ring = Arc::new(OnceLock::new());
                let cells = own.into_iter().map(|seed| Cell {
                    seed,
                    coarse: c,
                    ring: ring.clone(),
                    geometry: OnceLock::new(),
                });
                (c, Arc::new(cells.collect()))
            })
            .collect();
        self.cells.extend(built);
    }

    /// The cells of coarse cell `c`, if built.
    pub(crate) fn get(&self, c: IVec3) -> Option<&Arc<Vec<Cell>>> {
        self.cells.get(&c)
    }
}

/// Is q solid, given the cells that may hold its closest seed (those of the 2-ring of its
/// coarse cell)?
#[inline]
pub(crate) fn eval_cells(
    p: &FoamParams,
    cache: &EdgeCache,
    cands: &[&Cell],
    q: Vec3,
    tau2: f32,
) -> bool {
    let mut best = f32::INFINITY;
    let mut cell: Option<&Cell> = None;
    for c in cands {
        let d = (c.seed - q).length_squared();
        if d < best {
            best = d;
            cell = Some(c);
        }
    }
    let Some(cell) = cell else { return false };
    let qr = q - cell.seed;
    cell.voronoi(p, cache).edges.iter().any(|e| {
        let t = (qr - e.c).dot(e.d);
        t >= e.t0 && t <= e.t1 && (qr - e.c - t * e.d).length_squared() <= tau2
    })
}

/// Candidates for the closest seed of any point in the box [lo, hi]: the seeds whose nearest
/// distance to the box is at most the smallest farthest distance.
pub(crate) fn candidates<'a>(
    cache: &'a EdgeCache,
    p: &FoamParams,
    lo: Vec3,
    hi: Vec3,
) -> Vec<&'a Cell> {
    let (a, b) = (coarse_cell(lo, p.cell), coarse_cell(hi, p.cell));
    let cells = |c0: IVec3, c1: IVec3| {
        (c0.z..=c1.z).flat_map(move |z| {
            (c0.y..=c1.y).flat_map(move |y| {
                (c0.x..=c1.x).filter_map(move |x| cache.get(IVec3::new(x, y, z)))
            })
        })
    };
    // The coarse cells the box touches each hold a seed: their farthest distance bounds the
    // closest seed's, which limits the ring to search (at most the 2-ring of Algorithm 2).
    let far = |s: Vec3| (s - lo).abs().max((s - hi).abs()).length_squared();
    let r = cells(a, b)
        .flat_map(|c| c.iter())
        .map(|c| far(c.seed))
        .fold(f32::INFINITY, f32::min)
        .sqrt()
        + 1e-4; // f32 slack for seeds on a cell boundary
    let reach = |v: Vec3, d: f32| coarse_cell(v + Vec3::splat(d), p.cell);
    let (c0, c1) = (
        reach(lo, -r).max(a - IVec3::splat(2)),
        reach(hi, r).min(b + IVec3::splat(2)),
    );
    let all: Vec<&Cell> = cells(c0, c1).flat_map(|c| c.iter()).collect();
    let mut out = Vec::new();
    closest_candidates(&all, lo, hi, &mut out);
    out
}

/// The cells of `pool` whose seed can be the closest somewhere in the box [lo, hi]: the seeds
/// whose nearest distance to the box is at most the smallest farthest distance.
pub(crate) fn closest_candidates<'a>(
    pool: &[&'a Cell],
    lo: Vec3,
    hi: Vec3,
    out: &mut Vec<&'a Cell>,
) {
    let far = |s: Vec3| (s - lo).abs().max((s - hi).abs()).length_squared();
    let near = |s: Vec3| (lo - s).max(s - hi).max(Vec3::ZERO).length_squared();
    let bound = pool
        .iter()
        .map(|c| far(c.seed))
        .fold(f32::INFINITY, f32::min);
    out.extend(pool.iter().filter(|c| near(c.seed) <= bound));
}

/// Evaluates the foam along rows of slices, sharing one edge cache (prepare it for the box
/// of the slices first, then evaluate rows from any number of threads; a point outside the
/// prepared box is an error, [`FoamError::NotPrepared`]).
///
/// ```
/// use foam::{FoamParams, cells::SliceFoam};
/// use glam::Vec3;
///
/// let mut f = SliceFoam::new(FoamParams::default());
/// f.prepare(Vec3::ZERO, Vec3::new(20.0, 20.0, 0.0));
/// let xs: Vec<f32> = (0..200).map(|i| 0.05 + 0.1 * i as f32).collect();
/// let mut solid = vec![false; xs.len()];
/// f.eval_row(10.0, 0.0, &xs, &mut solid)?;
/// assert!(solid.contains(&true) && solid.contains(&false)); // beams and voids
/// assert!(f.eval_row(10.0, 50.0, &xs, &mut solid).is_err()); // not prepared there
/// # Ok::<(), foam::FoamError>(())
/// ```
pub struct SliceFoam {
    /// The foam it evaluates.
    pub params: FoamParams,
    pub(crate) cache: EdgeCache,
    /// The coarse cells built by the last [`Self::prepare`], inclusive.
    window: Option<(IVec3, IVec3)>,
    /// Evaluate every sample, deciding no pixel from its centre (to test the margins).
    pub(crate) exhaustive: bool,
}

impl SliceFoam {
    /// The foam of `params`, with no cells built yet: [`Self::prepare`] a box before use.
    pub fn new(params: FoamParams) -> SliceFoam {
        SliceFoam {
            params,
            cache: EdgeCache::default(),
            window: None,
            exhaustive: false,
        }
    }

    /// For tests: evaluate every sample of every pixel, so that the margins' decisions can be
    /// checked against it.
    #[doc(hidden)]
    pub fn set_exhaustive(&mut self, on: bool) {
        self.exhaustive = on;
    }

    /// Builds the cells that points of the box [lo, hi] can need (and drops those below it).
    pub fn prepare(&mut self, lo: Vec3, hi: Vec3) {
        // A point's closest seed lies in the 2-ring of its coarse cell.
        let r = IVec3::splat(2);
        let (a, b) = (
            coarse_cell(lo, self.params.cell) - r,
            coarse_cell(hi, self.params.cell) + r,
        );
        self.cache.ensure(&self.params, a, b);
        self.window = Some((a, b));
    }

    /// Points of the box [lo, hi] find their candidates among the prepared cells (their
    /// coarse cells' 2-rings were built), or the error says where they are.
    pub(crate) fn check_prepared(&self, lo: Vec3, hi: Vec3) -> Result<(), FoamError> {
        let r = IVec3::splat(2);
        let (a, b) = (
            coarse_cell(lo, self.params.cell) - r,
            coarse_cell(hi, self.params.cell) + r,
        );
        match self.window {
            Some((wa, wb)) if a.cmpge(wa).all() && b.cmple(wb).all() => Ok(()),
            _ => Err(FoamError::NotPrepared {
                lo: lo.to_array(),
                hi: hi.to_array(),
            }),
        }
    }

    /// Solid flags of the points (xs[i], y, z), xs increasing. Candidates for the closest
    /// seed are found once per stretch of one cell (measured: a quarter cell was 1.5× slower,
    /// finding candidates dominating; two cells gained nothing).
    pub fn eval_row(&self, y: f32, z: f32, xs: &[f32], out: &mut [bool]) -> Result<(), FoamError> {
        if let (Some(&a), Some(&b)) = (xs.first(), xs.last()) {
            self.check_prepared(Vec3::new(a, y, z), Vec3::new(b, y, z))?;
        }
        let tau2 = self.params.radius * self.params.radius;
        let span = self.params.cell;
        let mut i = 0;
        while i < xs.len() {
            let mut j = i + 1;
            while j < xs.len() && xs[j] - xs[i] <= span {
                j += 1;
            }
            let c = candidates(
                &self.cache,
                &self.params,
                Vec3::new(xs[i], y, z),
                Vec3::new(xs[j - 1], y, z),
            );
            for k in i..j {
                out[k] = eval_cells(&self.params, &self.cache, &c, Vec3::new(xs[k], y, z), tau2);
            }
            i = j;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A cell built on demand (ring copied from the cache, nearest seeds sorted first) is bit for
    /// bit the cell clipped by the whole 2-ring in distance order, at several densities, in
    /// periodic and graded foams too.
    #[test]
    fn cells_from_the_cache_equal_the_direct_construction() {
        let graded = crate::Grading(std::sync::Arc::new(|p: Vec3| 0.02 + 0.01 * p.x));
        let cases = [
            (3.0, 0.2, None, None),
            (3.0, 1.0 / 27.0, None, None),
            (5.0, 0.008, Some(3), None),
            (2.0, 0.5, Some(4), None),
            (3.0, 0.05, None, Some(graded)),
        ];
        for (cell, density, period, grading) in cases {
            let p = FoamParams {
                cell,
                radius: 0.25,
                density,
                seed: 9,
                period,
                grading,
            };
            let mut cache = EdgeCache::default();
            let (lo, hi) = (IVec3::new(-1, -1, -1), IVec3::new(3, 3, 2));
            cache.ensure(&p, lo, hi);
            let mut cells = 0;
            for z in lo.z..=hi.z {
                for y in lo.y..=hi.y {
                    for x in lo.x..=hi.x {
                        let c = IVec3::new(x, y, z);
                        let mut ring = Vec::new();
                        for o in (-2..=2).flat_map(|k| {
                            (-2..=2).flat_map(move |j| (-2..=2).map(move |i| IVec3::new(i, j, k)))
                        }) {
                            p.cell_seeds(c + o, &mut ring);
                        }
                        for s in cache.get(c).unwrap().iter() {
                            let (a, b) =
                                (s.voronoi(&p, &cache), cell_of(s.seed, &ring, 3.5 * cell));
                            assert!(!a.edges.is_empty() && a.faces.len() >= 4);
                            let bits = |g: &VoronoiCell| {
                                let e = g.edges.iter().flat_map(|e| {
                                    [e.c.x, e.c.y, e.c.z, e.d.x, e.d.y, e.d.z, e.t0, e.t1]
                                });
                                let f = g.faces.iter().flat_map(|(n, h)| [n.x, n.y, n.z, *h]);
                                e.chain(f).map(f32::to_bits).collect::<Vec<_>>()
                            };
                            assert_eq!(bits(a), bits(&b), "cell of {} (ρ = {density})", s.seed);
                            cells += 1;
                        }
                    }
                }
            }
            assert!(cells as f32 >= 0.9 * density * (5.0 * 5.0 * 4.0) * cell.powi(3));
        }
    }
}
