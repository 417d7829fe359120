//! A whole slice's foam coverage, tile by tile: the fast path the slicer uses.
//!
//! Each tile of 8×8 pixels gathers once the seeds that can be closest anywhere in it and, of
//! their Voronoi edges, the few that pass within τ of it; a tile with none is void at once.
//! A pixel is then classified from its centre with margins: if its closest seed cannot
//! change within the pixel (the centre is farther than the pixel's half-diagonal h from
//! every bisector) and every edge is clearly in (foot inside the edge by h, distance ≤ τ − h)
//! or clearly out, all its samples agree and it costs one evaluation; otherwise its s×s
//! samples are evaluated one by one, each exactly as [`crate::cells::eval_cells`] does. The
//! result is therefore the supersampled coverage of Algorithm 1 (§3.2's grey levels), at the
//! price of one sample for most pixels.
//!
//! Near the part's surface the [`Skin`] adds material: a solid skin (with drain holes) or
//! the Voronoi faces cut by a shell under the surface (§5.3, Fig. 11a).

use crate::cells::{Cell, Edge, EdgeCache, SliceFoam, VoronoiCell, candidates, closest_candidates};
use crate::{EvalError, FoamError, FoamParams};
use geom::raster::{PixelGrid, SampleRows};
use glam::{DVec3, Vec3};
use rayon::prelude::*;

/// Tile side in pixels.
const TILE: usize = 8;
/// Tiles per candidate block along x (candidates of a block are gathered from the cache once).
const BLOCK: usize = 8;
/// Slack for float rounding in the conservative tests, mm.
const SLACK: f32 = 1e-4;

/// The distance, mm, within which a sample's f32 decision of Algorithm 1 is doubted and taken
/// again in f64: 1e-6 of the sample's largest coordinate plus the sample grid's origin's
/// (`om`, its largest |x| or |y|), with 1 µm at the origin. The GPU computes a sample's
/// position in f32 from the grid's origin and its offset (an error of a few ulps of both),
/// and its distances in its own order (fused or not); the CPU rounds them from f64: their
/// results differ by well under this, so a sample farther than this from every boundary gets
/// the same answer from both.
#[inline]
fn doubt_margin(q: Vec3, om: f32) -> f32 {
    1e-6 * (1.0 + q.abs().max_element() + om)
}

/// The sample grid's origin's largest |x| or |y|, mm: [`doubt_margin`]'s `om`, the kernel's
/// `max(abs(ox), abs(oy))`.
#[inline]
fn origin_mag(grid: &PixelGrid) -> f32 {
    (grid.origin.x as f32)
        .abs()
        .max((grid.origin.y as f32).abs())
}

/// Algorithm 1 at q in f32 over the candidate seeds `seed(i)`, i < n, and their edges
/// `edges(i)`, or `None` when q lies within [`doubt_margin`] of a boundary it tests: the
/// bisector of its two closest seeds, a beam's surface or an end of it.
/// `shaders/foam_tiles.wgsl` makes the same test in the same order.
#[inline]
fn solid_or_doubt<'e>(
    q: Vec3,
    om: f32,
    tau: f32,
    n: usize,
    seed: impl Fn(usize) -> Vec3,
    edges: impl Fn(usize) -> &'e [Edge],
) -> Option<bool> {
    let m = doubt_margin(q, om);
    let (mut best, mut second, mut bi) = (f32::INFINITY, f32::INFINITY, 0);
    for i in 0..n {
        let d = (seed(i) - q).length_squared();
        if d < best {
            (second, best, bi) = (best, d, i);
        } else if d < second {
            second = d;
        }
    }
    if n > 1 && second - best <= 4.0 * m * second.sqrt() + 1e-6 * second {
        return None;
    }
    let qr = q - seed(bi);
    let (inner, outer) = (tau - m, tau + m);
    let mut doubt = false;
    for e in edges(bi) {
        let t = (qr - e.c).dot(e.d);
        if t < e.t0 - m || t > e.t1 + m {
            continue;
        }
        let r2 = (qr - e.c - t * e.d).length_squared();
        if r2 > outer * outer {
            continue;
        }
        if t >= e.t0 + m && t <= e.t1 - m && inner > 0.0 && r2 <= inner * inner {
            return Some(true);
        }
        doubt = true;
    }
    (!doubt).then_some(false)
}

/// Algorithm 1 at q in f64 (the candidates' f32 data taken as exact): the closest seed (the
/// first of equals) and whether q is on one of its beams.
fn solid_f64<'e>(
    q: DVec3,
    tau: f32,
    n: usize,
    seed: impl Fn(usize) -> Vec3,
    edges: impl Fn(usize) -> &'e [Edge],
) -> bool {
    let (mut best, mut bi) = (f64::INFINITY, 0);
    for i in 0..n {
        let d = (seed(i).as_dvec3() - q).length_squared();
        if d < best {
            (best, bi) = (d, i);
        }
    }
    let qr = q - seed(bi).as_dvec3();
    let tau2 = (tau as f64).powi(2);
    edges(bi).iter().any(|e| {
        let (c, d) = (e.c.as_dvec3(), e.d.as_dvec3());
        let t = (qr - c).dot(d);
        t >= e.t0 as f64 && t <= e.t1 as f64 && (qr - c - t * d).length_squared() <= tau2
    })
}

/// What holds the part's surface: the paper's object frame (§5.3).
#[derive(Clone, Debug, PartialEq)]
pub enum Skin {
    /// The foam is cut by the surface.
    None,
    /// Solid within `thickness` mm of the surface, except in the drain holes.
    Solid {
        /// The skin's thickness, mm.
        thickness: f32,
        /// Where the skin is pierced.
        holes: Vec<DrainHole>,
    },
    /// The Voronoi faces are kept where they cross a shell of beams of radius `t` whose axes
    /// lie at depth t under the surface (Fig. 11a): a web of beams on the surface that joins
    /// the foam's own beams.
    Foam {
        /// The shell's beam radius, mm.
        t: f32,
    },
}

impl Skin {
    /// How deep under the surface the skin reaches, mm.
    pub fn band(&self) -> f32 {
        match self {
            Skin::None => 0.0,
            Skin::Solid { thickness, .. } => *thickness,
            Skin::Foam { t } => 2.0 * t,
        }
    }
}

/// A cylinder through the skin: resin drains out of it, air in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrainHole {
    /// Where the axis meets the surface, mm.
    pub at: Vec3,
    /// Outward unit normal of the surface there.
    pub axis: Vec3,
    /// The hole's radius, mm.
    pub radius: f32,
}

impl DrainHole {
    #[inline]
    fn contains(&self, q: Vec3, depth: f32) -> bool {
        let v = q - self.at;
        let along = v.dot(self.axis);
        (-depth..=self.radius).contains(&along)
            && (v - along * self.axis).length_squared() <= self.radius * self.radius
    }
}

/// The part's surface as a narrow-band distance field.
pub trait Surface: Sync {
    /// Signed depth of q under the surface (negative outside) and the outward unit normal at
    /// the closest point (minus the depth's gradient), when the distance is at most r.
    fn near(&self, q: Vec3, r: f32) -> Option<(f32, Vec3)>;
}

/// A slice's coverage in samples per pixel (bottom row first): the infill structure (foam
/// and foam skin), and the solid skin apart (model solid: never filtered as an island).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Coverage {
    /// Solid samples of the foam (and foam skin) per pixel.
    pub infill: Vec<u16>,
    /// Empty unless the skin is solid.
    pub skin: Vec<u16>,
}

/// The seeds that can be closest to q somewhere in a tile, with their edges near the tile.
#[derive(Default)]
struct TileCands<'a> {
    cells: Vec<&'a Cell>,
    /// Edges of cells[i] passing within τ of the tile: edges[ranges[i].0 .. ranges[i].1].
    edges: Vec<Edge>,
    ranges: Vec<(u32, u32)>,
    /// 1 / (2 |s_i − s_k|), row-major: turns squared-distance gaps into bisector distances.
    inv_gap: Vec<f32>,
    /// Scratch: the candidates' seeds relative to the tile's centre.
    rel: Vec<Vec3>,
}

impl<'a> TileCands<'a> {
    fn gather(
        &mut self,
        (p, cache): (&FoamParams, &EdgeCache),
        pool: &[&'a Cell],
        lo: Vec3,
        hi: Vec3,
        reach: f32,
    ) {
        self.cells.clear();
        self.edges.clear();
        self.ranges.clear();
        closest_candidates(pool, lo, hi, &mut self.cells);
        self.drop_beaten(lo, hi);
        let n = self.cells.len();
        self.inv_gap.clear();
        self.inv_gap.extend(self.cells.iter().flat_map(|a| {
            self.cells
                .iter()
                .map(move |b| 0.5 / (b.seed - a.seed).length())
        }));
        debug_assert_eq!(self.inv_gap.len(), n * n);
        let c = 0.5 * (lo + hi);
        let r = 0.5 * (hi - lo).length() + reach + SLACK;
        for cell in &self.cells {
            let start = self.edges.len() as u32;
            let cr = c - cell.seed;
            self.edges
                .extend(cell.voronoi(p, cache).edges.iter().filter(|e| {
                    let t = (cr - e.c).dot(e.d).clamp(e.t0, e.t1);
                    (cr - e.c - t * e.d).length_squared() <= r * r
                }));
            self.ranges.push((start, self.edges.len() as u32));
        }
    }

    /// Drops the seeds that another candidate beats everywhere in the box [lo, hi]: they are
    /// never closest there, so their cells need not be built nor their bisectors tested. Seed
    /// s loses to k on the whole box iff min over q of |q − s|² − |q − k|², a linear function
    /// of q (taken at a corner), stays above rounding.
    fn drop_beaten(&mut self, lo: Vec3, hi: Vec3) {
        let (c, h) = (0.5 * (lo + hi), 0.5 * (hi - lo));
        self.rel.clear();
        self.rel.extend(self.cells.iter().map(|cell| cell.seed - c));
        let rel = &self.rel;
        let mut i = 0;
        self.cells.retain(|_| {
            let s = rel[i];
            i += 1;
            rel.iter().all(|&k| {
                s.length_squared() - k.length_squared() - 2.0 * h.dot((k - s).abs()) <= SLACK
            })
        });
    }

    #[inline]
    fn closest(&self, q: Vec3) -> (usize, f32) {
        let mut best = (0, f32::INFINITY);
        for (i, c) in self.cells.iter().enumerate() {
            let d = (c.seed - q).length_squared();
            if d < best.1 {
                best = (i, d);
            }
        }
        best
    }

    #[inline]
    fn edges_of(&self, i: usize) -> &[Edge] {
        let (a, b) = self.ranges[i];
        &self.edges[a as usize..b as usize]
    }

    /// Algorithm 1 at q: the closest seed's cell and whether q is on one of its beams.
    #[inline]
    fn solid(&self, q: Vec3, tau2: f32) -> (usize, bool) {
        let (i, _) = self.closest(q);
        let qr = q - self.cells[i].seed;
        let on = self.edges_of(i).iter().any(|e| {
            let t = (qr - e.c).dot(e.d);
            t >= e.t0 && t <= e.t1 && (qr - e.c - t * e.d).length_squared() <= tau2
        });
        (i, on)
    }

    /// Algorithm 1 at the sample q (exactly at `q64`), decided at the rounding tolerance: in
    /// f32 unless doubted ([`solid_or_doubt`]), then in f64, so that the GPU's kernel, which
    /// hands back the pixels it doubts, and the CPU decide every sample alike.
    #[inline]
    fn decide(&self, q: Vec3, q64: DVec3, om: f32, tau: f32) -> bool {
        let (n, seed) = (self.cells.len(), |i: usize| self.cells[i].seed);
        solid_or_doubt(q, om, tau, n, seed, |i| self.edges_of(i))
            .unwrap_or_else(|| solid_f64(q64, tau, n, seed, |i| self.edges_of(i)))
    }

    /// The seed closest to every point within h of q, if one is.
    #[inline]
    fn sole_closest(&self, q: Vec3, h: f32) -> Option<usize> {
        let (i, d0) = self.closest(q);
        let n = self.cells.len();
        for (k, c) in self.cells.iter().enumerate() {
            if k != i {
                // Distance from q to the bisector of the two seeds.
                let gap = ((c.seed - q).length_squared() - d0) * self.inv_gap[i * n + k];
                if gap <= h {
                    return None;
                }
            }
        }
        Some(i)
    }

    /// The answer shared by every point within h of q, if there is one.
    #[inline]
    fn uniform(&self, q: Vec3, tau: f32, h: f32) -> Option<bool> {
        let i = self.sole_closest(q, h)?;
        let qr = q - self.cells[i].seed;
        let (inner, outer) = ((tau - h).max(0.0), tau + h);
        let mut all_out = true;
        for e in self.edges_of(i) {
            let t = (qr - e.c).dot(e.d);
            let d2 = (qr - e.c - t * e.d).length_squared();
            if t >= e.t0 + h && t <= e.t1 - h && tau > h && d2 <= inner * inner {
                return Some(true);
            }
            if t >= e.t0 - h && t <= e.t1 + h && d2 <= outer * outer {
                all_out = false;
            }
        }
        all_out.then_some(false)
    }
}

/// Is q on the foam skin's beam along a face of its cell (Fig. 11a)? d: q's depth, n: the
/// outward normal there, assuming the surface planar near q as the paper does. The beam's
/// axis is where the face's bisector plane meets the plane at depth t; q is on it iff within
/// t of that line.
#[inline]
fn on_skin_face(cell: &VoronoiCell, qr: Vec3, d: f32, n: Vec3, t: f32) -> bool {
    let b = t - d;
    cell.faces.iter().any(|&(nb, hb)| {
        let a = nb.dot(qr) - hb;
        if a.abs() > t {
            return false;
        }
        let c = nb.dot(n);
        let s2 = 1.0 - c * c;
        // Faces almost parallel to the surface would make a sheet: the paper leaves them out.
        s2 > 1e-3 && (a * a + b * b - 2.0 * a * b * c) <= t * t * s2
    })
}

/// [`on_skin_face`]'s answer shared by every sample within h of the pixel centre q (whose
/// depth d and normal n the samples extrapolate, so each face's beam axis is one line for
/// the whole pixel and the distance to it is 1-Lipschitz), if there is one.
fn skin_uniform(cell: &VoronoiCell, qr: Vec3, d: f32, n: Vec3, t: f32, h: f32) -> Option<bool> {
    if d - h > 2.0 * t {
        return Some(false); // every sample is under the shell
    }
    let in_band = d + h <= 2.0 * t;
    let b = t - d;
    let mut maybe = false;
    for &(nb, hb) in &cell.faces {
        let a = nb.dot(qr) - hb;
        let c = nb.dot(n);
        let s2 = 1.0 - c * c;
        if a.abs() - h > t || s2 <= 1e-3 {
            continue;
        }
        let dist = ((a * a + b * b - 2.0 * a * b * c) / s2).max(0.0).sqrt();
        if dist + h <= t && in_band {
            return Some(true);
        }
        maybe |= dist - h <= t;
    }
    (!maybe).then_some(false)
}

/// Tiles for the GPU, flattened as `shaders/foam_tiles.wgsl` reads them.
#[derive(Default)]
struct GpuTiles {
    tiles: Vec<u32>,
    cands: Vec<u32>,
    edges: Vec<u32>,
    masks: Vec<u32>,
}

impl GpuTiles {
    fn push(&mut self, t: &TileCands, x0: u32, y0: u32, masks: &[u32]) {
        let c0 = (self.cands.len() / 8) as u32;
        self.tiles.extend([x0, y0, c0, t.cells.len() as u32]);
        for (i, cell) in t.cells.iter().enumerate() {
            let e0 = (self.edges.len() / 8) as u32;
            let es = t.edges_of(i);
            let s = cell.seed.to_array().map(f32::to_bits);
            self.cands
                .extend([s[0], s[1], s[2], e0, es.len() as u32, 0, 0, 0]);
            for e in es {
                let (c, d) = (
                    e.c.to_array().map(f32::to_bits),
                    e.d.to_array().map(f32::to_bits),
                );
                self.edges.extend([
                    c[0],
                    c[1],
                    c[2],
                    e.t0.to_bits(),
                    d[0],
                    d[1],
                    d[2],
                    e.t1.to_bits(),
                ]);
            }
        }
        self.masks.extend_from_slice(masks);
    }

    /// Tile k's candidates, decoded: seeds and their edges.
    fn candidates_of(&self, k: usize) -> (Vec<Vec3>, Vec<Vec<Edge>>) {
        let f = |w: u32| f32::from_bits(w);
        let v = |a: &[u32]| Vec3::new(f(a[0]), f(a[1]), f(a[2]));
        let (c0, cn) = (
            self.tiles[4 * k + 2] as usize,
            self.tiles[4 * k + 3] as usize,
        );
        (c0..c0 + cn)
            .map(|c| {
                let cand = &self.cands[8 * c..8 * c + 8];
                let (e0, en) = (cand[3] as usize, cand[4] as usize);
                let edges = (e0..e0 + en)
                    .map(|e| {
                        let a = &self.edges[8 * e..8 * e + 8];
                        Edge {
                            c: v(&a[0..3]),
                            t0: f(a[3]),
                            d: v(&a[4..7]),
                            t1: f(a[7]),
                        }
                    })
                    .collect();
                (v(&cand[0..3]), edges)
            })
            .unzip()
    }

    /// Pixel l of tile k counted on the CPU, sample by sample as [`TileCands::decide`]: for
    /// the pixels the kernel doubts.
    fn recount(&self, k: usize, l: usize, grid: &PixelGrid, z: f32, tau: f32) -> u16 {
        let (seeds, edges) = self.candidates_of(k);
        let s = grid.supersample;
        let mask = self.masks[k * TILE * TILE + l];
        let (px, py) = (
            self.tiles[4 * k] as usize + l % TILE,
            self.tiles[4 * k + 1] as usize + l / TILE,
        );
        let mut n = 0;
        for sy in 0..s {
            for sx in 0..s {
                if mask & (1 << (sy * s + sx)) == 0 {
                    continue;
                }
                let v = grid.sample_xy(px * s + sx, py * s + sy);
                let q64 = DVec3::new(v.x, v.y, z as f64);
                let (m, seed) = (seeds.len(), |i: usize| seeds[i]);
                let solid =
                    solid_or_doubt(q64.as_vec3(), origin_mag(grid), tau, m, seed, |i| &edges[i])
                        .unwrap_or_else(|| solid_f64(q64, tau, m, seed, |i| &edges[i]));
                n += solid as u16;
            }
        }
        n
    }

    /// Appends another strip's tiles, shifting its indices.
    fn append(&mut self, o: GpuTiles) {
        let (dc, de) = ((self.cands.len() / 8) as u32, (self.edges.len() / 8) as u32);
        self.tiles.extend(
            o.tiles
                .chunks(4)
                .flat_map(|t| [t[0], t[1], t[2] + dc, t[3]]),
        );
        self.cands.extend(o.cands.chunks(8).flat_map(|c| {
            let mut c: [u32; 8] = c.try_into().unwrap();
            c[3] += de;
            c
        }));
        self.edges.extend(o.edges);
        self.masks.extend(o.masks);
    }

    /// Solid samples per pixel of every tile, TILE² per tile.
    fn run(
        &self,
        gpu: &geom::gpu::Gpu,
        grid: &PixelGrid,
        z: f32,
        tau: f32,
    ) -> Result<Vec<f32>, geom::gpu::GpuError> {
        let n = (self.tiles.len() / 4) as u32;
        if n == 0 {
            return Ok(Vec::new());
        }
        let k = gpu.kernel("foam.tiles", crate::gpu::TILES_SHADER, "tiles");
        let wg_x = n.min(65535);
        let (off_cands, off_edges) = (
            self.tiles.len() as u32,
            (self.tiles.len() + self.cands.len()) as u32,
        );
        let off_masks = off_edges + self.edges.len() as u32;
        let sub = (grid.pixel / grid.supersample as f64) as f32;
        let params = crate::gpu::TilesParams {
            ox: grid.origin.x as f32,
            oy: grid.origin.y as f32,
            sub,
            z,
            tau,
            s: grid.supersample as u32,
            n_tiles: n,
            wg_x,
            off_cands,
            off_edges,
            off_masks,
            pad: 0,
        };
        let data: Vec<u32> = [&self.tiles[..], &self.cands, &self.edges, &self.masks].concat();
        if data.len() > gpu.max_f32_per_buffer() {
            return Err(geom::gpu::GpuError::Readback(format!(
                "the slice's tiles need {} MiB, more than one GPU buffer holds",
                (data.len() * 4) >> 20
            )));
        }
        k.run_with(
            gpu,
            &params,
            &[bytemuck::cast_slice(&data)],
            n as usize * TILE * TILE,
            [wg_x, n.div_ceil(wg_x), 1],
        )
    }
}

impl SliceFoam {
    /// The foam's coverage of a slice at height z over `grid`, inside the samples `inside`
    /// (the part's section), with the skin near `surface`. The foam must be prepared for the
    /// part of the slice that `inside` covers (else [`FoamError::NotPrepared`]).
    pub fn coverage(
        &self,
        grid: &PixelGrid,
        z: f64,
        inside: &SampleRows,
        skin: &Skin,
        surface: Option<&dyn Surface>,
    ) -> Result<Coverage, FoamError> {
        self.coverage_on(None, grid, z, inside, skin, surface)
            .map_err(|e| match e {
                EvalError::Foam(e) => e,
                EvalError::Gpu(_) => unreachable!("no GPU was given"),
            })
    }

    /// As [`Self::coverage`], with the samples of tiles away from the skin counted by the
    /// GPU when one is given (`shaders/foam_tiles.wgsl`; up to 5×5 samples per pixel, more
    /// stay on the CPU). The counts equal the CPU's: a pixel with a sample the kernel's f32
    /// cannot decide ([`doubt_margin`]) is counted again here, as the CPU counts it.
    pub fn coverage_on(
        &self,
        gpu: Option<&geom::gpu::Gpu>,
        grid: &PixelGrid,
        z: f64,
        inside: &SampleRows,
        skin: &Skin,
        surface: Option<&dyn Surface>,
    ) -> Result<Coverage, EvalError> {
        let (w, h) = (grid.width, grid.height);
        let gpu = gpu.filter(|_| grid.supersample <= 5);
        let inside_cov = inside.coverage();
        let strip = Strip::new(self, grid, z, inside, &inside_cov, skin, surface);
        let strips: Vec<StripOut> = (0..h.div_ceil(TILE))
            .into_par_iter()
            .map(|tr| strip.run(tr, gpu.is_some()))
            .collect::<Result<_, _>>()?;
        let mut out = Coverage {
            infill: Vec::with_capacity(w * h),
            skin: Vec::new(),
        };
        let mut tiles = GpuTiles::default();
        for s in strips {
            out.infill.extend(s.infill);
            out.skin.extend(s.skin);
            tiles.append(s.gpu);
        }
        if let Some(gpu) = gpu {
            let tau = self.params.radius;
            let counts = tiles.run(gpu, grid, z as f32, tau)?;
            for (k, (t, c)) in tiles
                .tiles
                .chunks(4)
                .zip(counts.chunks(TILE * TILE))
                .enumerate()
            {
                for (l, &n) in c.iter().enumerate() {
                    let (col, row) = (t[0] as usize + l % TILE, t[1] as usize + l / TILE);
                    if col < w && row < h {
                        // A pixel the kernel doubts (−1) is counted here, as the CPU does.
                        out.infill[row * w + col] = if n < 0.0 {
                            tiles.recount(k, l, grid, z as f32, tau)
                        } else {
                            n as u16
                        };
                    }
                }
            }
        }
        Ok(out)
    }
}

/// What every tile of a slice shares: the foam, the slice's grid, the part's section and
/// skin, and the margins that decide a pixel from its centre.
struct Strip<'s> {
    foam: &'s SliceFoam,
    grid: &'s PixelGrid,
    inside: &'s SampleRows,
    inside_cov: &'s [u16],
    skin: &'s Skin,
    /// The surface, when the skin needs it.
    surface: Option<&'s dyn Surface>,
    z: f32,
    /// A pixel's half-diagonal (with slack), mm.
    hp: f32,
    /// The margin deciding a pixel from its centre (none when testing every sample).
    hm: f32,
}

/// One tile's pixels, [t0, t1) × [r0, r1), and the part's surface near it.
struct TileAt {
    t0: usize,
    t1: usize,
    r0: usize,
    r1: usize,
    centre: Vec3,
    /// Half the tile's diagonal (with its pixel of margin), mm.
    hd: f32,
    /// Depth and normal at the centre, when the skin's band comes within hd of it.
    near: Option<(f32, Vec3)>,
}

/// A strip's counts, row-major over its rows, and its tiles left to the GPU.
struct StripOut {
    infill: Vec<u16>,
    skin: Vec<u16>,
    gpu: GpuTiles,
}

/// The solid skin near a tile: its thickness, holes, and whether the whole tile is skin.
struct SolidSkin<'s> {
    thick: f32,
    holes: &'s [DrainHole],
    hole_near: bool,
    whole: bool,
}

impl<'s> Strip<'s> {
    fn new(
        foam: &'s SliceFoam,
        grid: &'s PixelGrid,
        z: f64,
        inside: &'s SampleRows,
        inside_cov: &'s [u16],
        skin: &'s Skin,
        surface: Option<&'s dyn Surface>,
    ) -> Strip<'s> {
        let hp = 0.5 * std::f32::consts::SQRT_2 * grid.pixel as f32 * 1.001 + SLACK;
        Strip {
            foam,
            grid,
            inside,
            inside_cov,
            skin,
            surface: surface.filter(|_| *skin != Skin::None),
            z: z as f32,
            hp,
            hm: if foam.exhaustive { f32::INFINITY } else { hp },
        }
    }

    fn corner(&self, col: usize, row: usize) -> Vec3 {
        let v = self.grid.origin + geom::glam::DVec2::new(col as f64, row as f64) * self.grid.pixel;
        Vec3::new(v.x as f32, v.y as f32, self.z)
    }

    /// The box of pixels [c0, c1) × [r0, r1), one pixel wider each side (for the pixels'
    /// margins of h).
    fn pixel_box(&self, c0: usize, c1: usize, r0: usize, r1: usize) -> (Vec3, Vec3) {
        let px = self.grid.pixel as f32;
        (
            self.corner(c0, r0) - Vec3::new(px, px, 0.0),
            self.corner(c1, r1) + Vec3::new(px, px, 0.0),
        )
    }

    /// Does the part cover any pixel of [c0, c1) × [r0, r1)?
    fn any_inside(&self, c0: usize, c1: usize, r0: usize, r1: usize) -> bool {
        let w = self.grid.width;
        (r0..r1).any(|r| {
            self.inside_cov[r * w + c0..r * w + c1]
                .iter()
                .any(|&c| c > 0)
        })
    }

    /// The box of the samples of the pixels of [c0, c1) × [r0, r1) that the part covers, if any.
    fn inside_extent(&self, c0: usize, c1: usize, r0: usize, r1: usize) -> Option<(Vec3, Vec3)> {
        let w = self.grid.width;
        let (mut lo, mut hi) = ((usize::MAX, usize::MAX), (0, 0));
        for r in r0..r1 {
            for c in c0..c1 {
                if self.inside_cov[r * w + c] > 0 {
                    (lo, hi) = (
                        (lo.0.min(c), lo.1.min(r)),
                        (hi.0.max(c + 1), hi.1.max(r + 1)),
                    );
                }
            }
        }
        // Its outermost samples lie half a sample spacing inside its pixels' corners.
        let e = 0.5 * (self.grid.pixel / self.grid.supersample as f64) as f32;
        let e = Vec3::new(e, e, 0.0);
        (lo.0 < usize::MAX).then(|| (self.corner(lo.0, lo.1) + e, self.corner(hi.0, hi.1) - e))
    }

    /// The strip of TILE pixel rows `tr`: blocks of tiles share a pool of candidate seeds;
    /// each tile is void, left to the GPU (away from the skin, when `gpu`), or counted here.
    fn run(&self, tr: usize, gpu: bool) -> Result<StripOut, FoamError> {
        let (w, p) = (self.grid.width, &self.foam.params);
        let (r0, r1) = (tr * TILE, ((tr + 1) * TILE).min(self.grid.height));
        let skin_len = if matches!(self.skin, Skin::Solid { .. }) {
            w * (r1 - r0)
        } else {
            0
        };
        let mut out = StripOut {
            infill: vec![0u16; w * (r1 - r0)],
            skin: vec![0u16; skin_len],
            gpu: GpuTiles::default(),
        };
        let band = self.skin.band();
        let mut tile = TileCands::default();
        let block_px = TILE * BLOCK;
        for b0 in (0..w).step_by(block_px) {
            let b1 = (b0 + block_px).min(w);
            if !self.any_inside(b0, b1, r0, r1) {
                continue;
            }
            let (lo, hi) = self.pixel_box(b0, b1, r0, r1);
            let pool = candidates(&self.foam.cache, p, lo, hi);
            for t0 in (b0..b1).step_by(TILE) {
                let t1 = (t0 + TILE).min(w);
                let Some((a, b)) = self.inside_extent(t0, t1, r0, r1) else {
                    continue;
                };
                // The cells its samples need were built (missing cells farther out can only
                // widen the candidates, never drop a closest seed).
                self.foam.check_prepared(a, b)?;
                let (lo, hi) = self.pixel_box(t0, t1, r0, r1);
                tile.gather((p, &self.foam.cache), &pool, lo, hi, p.radius);
                let (centre, hd) = (0.5 * (lo + hi), 0.5 * (hi - lo).length());
                let near = self
                    .surface
                    .and_then(|sf| sf.near(centre, band + hd + SLACK));
                if near.is_none() && tile.edges.is_empty() {
                    continue; // no beam comes near: void
                }
                let at = TileAt {
                    t0,
                    t1,
                    r0,
                    r1,
                    centre,
                    hd,
                    near,
                };
                if gpu && near.is_none() {
                    out.gpu
                        .push(&tile, t0 as u32, r0 as u32, &self.sample_masks(&at));
                } else {
                    self.count_tile(&tile, &at, &mut out);
                }
            }
        }
        Ok(out)
    }

    /// Which of each pixel's samples are inside the part, a bit per sample, for the GPU.
    fn sample_masks(&self, at: &TileAt) -> [u32; TILE * TILE] {
        let (w, s) = (self.grid.width, self.grid.supersample);
        let full = (s * s) as u16;
        let mut masks = [0u32; TILE * TILE];
        for (l, m) in masks.iter_mut().enumerate() {
            let (col, row) = (at.t0 + l % TILE, at.r0 + l / TILE);
            if col >= at.t1 || row >= at.r1 {
                continue;
            }
            let icov = self.inside_cov[row * w + col];
            for sy in 0..s {
                for sx in 0..s {
                    let bit = icov == full
                        || (icov > 0 && self.inside.inside(col * s + sx, row * s + sy));
                    *m |= (bit as u32) << (sy * s + sx);
                }
            }
        }
        masks
    }

    /// Away from the skin, the 2×2 pixel blocks whose samples all agree (by the same margins,
    /// taken from the block's centre): quarters of the tile first, then the 2×2 blocks of
    /// the undecided quarters.
    fn uniform_blocks(
        &self,
        tile: &TileCands,
        at: &TileAt,
    ) -> [Option<bool>; (TILE / 2) * (TILE / 2)] {
        let mut blocks = [None; (TILE / 2) * (TILE / 2)];
        if at.near.is_some() || self.foam.exhaustive {
            return blocks;
        }
        let tau = self.foam.params.radius;
        let decide = |c0: usize, q0: usize, side: usize| {
            let (c1, q1) = ((c0 + side).min(at.t1), (q0 + side).min(at.r1));
            if c0 >= c1 || q0 >= q1 {
                return None;
            }
            let (a, b) = (self.corner(c0, q0), self.corner(c1, q1));
            tile.uniform(0.5 * (a + b), tau, 0.5 * (b - a).length() * 1.001 + SLACK)
        };
        const Q: usize = TILE / 2;
        for qi in 0..4 {
            let (qx, qy) = (qi % 2 * Q, qi / 2 * Q);
            let whole = decide(at.t0 + qx, at.r0 + qy, Q);
            for bi in 0..(Q / 2) * (Q / 2) {
                let (bx, by) = (qx + bi % (Q / 2) * 2, qy + bi / (Q / 2) * 2);
                blocks[by / 2 * (TILE / 2) + bx / 2] =
                    whole.or_else(|| decide(at.t0 + bx, at.r0 + by, 2));
            }
        }
        blocks
    }

    /// The solid skin's state over a tile (`None` unless the skin is solid).
    fn solid_skin(&self, at: &TileAt) -> Option<SolidSkin<'s>> {
        let Skin::Solid { thickness, holes } = self.skin else {
            return None;
        };
        let thick = *thickness;
        // A hole reaches √((thick + r)² + r²) from where its axis meets the surface.
        let hole_near = holes.iter().any(|hl| {
            (hl.at - at.centre).length() <= (thick + hl.radius).hypot(hl.radius) + at.hd + SLACK
        });
        // A tile deep in the skin and away from the holes is skin throughout.
        let whole =
            at.near.is_some_and(|(d, _)| d + at.hd <= thick) && !hole_near && !self.foam.exhaustive;
        Some(SolidSkin {
            thick,
            holes,
            hole_near,
            whole,
        })
    }

    /// Counts every pixel of a tile on the CPU, by the skin's case at each pixel.
    fn count_tile(&self, tile: &TileCands, at: &TileAt, out: &mut StripOut) {
        let w = self.grid.width;
        let solid = self.solid_skin(at);
        let blocks = self.uniform_blocks(tile, at);
        let band = self.skin.band();
        for row in at.r0..at.r1 {
            for col in at.t0..at.t1 {
                let icov = self.inside_cov[row * w + col];
                if icov == 0 {
                    continue;
                }
                let li = (row - at.r0) * w + col;
                if let Some(v) = blocks[(row - at.r0) / 2 * (TILE / 2) + (col - at.t0) / 2] {
                    out.infill[li] = if v { icov } else { 0 };
                    continue;
                }
                let q = self.grid.pixel_centre(col, row);
                let px = Pixel {
                    col,
                    row,
                    icov,
                    q: Vec3::new(q.x as f32, q.y as f32, self.z),
                };
                // The surface at this pixel: None (not near), or its depth and normal.
                let here = at.near.and_then(|(dc, _)| {
                    if solid.as_ref().is_some_and(|s| s.whole) {
                        return Some((0.0, Vec3::Z));
                    }
                    // The distance is 1-Lipschitz: most pixels of a tile that only grazes
                    // the band are out of it without a query.
                    if dc - (px.q - at.centre).length() > band + self.hp {
                        return None;
                    }
                    self.surface?.near(px.q, band + self.hp)
                });
                match (self.skin, here, &solid) {
                    (_, None, _) | (Skin::None, ..) => {
                        if !tile.edges.is_empty() {
                            out.infill[li] = self.foam_pixel(tile, &px);
                        }
                    }
                    (Skin::Solid { .. }, Some((d, _)), Some(sk)) => {
                        (out.infill[li], out.skin[li]) = self.solid_skin_pixel(tile, &px, d, sk);
                    }
                    (Skin::Foam { t }, Some((d, n)), _) => {
                        out.infill[li] = self.foam_skin_pixel(tile, &px, d, n, *t);
                    }
                    (Skin::Solid { .. }, Some(_), None) => {
                        unreachable!("a solid skin has its state")
                    }
                }
            }
        }
    }

    /// Calls f at each of the pixel's samples inside the part: its position in f32 and,
    /// exactly, in f64.
    fn each_sample(&self, px: &Pixel, mut f: impl FnMut(Vec3, DVec3)) {
        let s = self.grid.supersample;
        let full = (s * s) as u16;
        for sy in 0..s {
            for sx in 0..s {
                let (c, r) = (px.col * s + sx, px.row * s + sy);
                if px.icov == full || self.inside.inside(c, r) {
                    let v = self.grid.sample_xy(c, r);
                    let q64 = DVec3::new(v.x, v.y, self.z as f64);
                    f(q64.as_vec3(), q64);
                }
            }
        }
    }

    /// A pixel of bare foam: decided from its centre when its margins allow, else sample by
    /// sample.
    fn foam_pixel(&self, tile: &TileCands, px: &Pixel) -> u16 {
        let tau = self.foam.params.radius;
        // A pixel of one sample is that sample: margins would not help.
        let u = if self.grid.supersample == 1 {
            None
        } else {
            tile.uniform(px.q, tau, self.hm)
        };
        match u {
            Some(true) => px.icov,
            Some(false) => 0,
            None => {
                let mut n = 0;
                self.each_sample(px, |x, x64| {
                    n += tile.decide(x, x64, origin_mag(self.grid), tau) as u16
                });
                n
            }
        }
    }

    /// A pixel within the solid skin's band at depth d: (foam, skin) sample counts.
    fn solid_skin_pixel(&self, tile: &TileCands, px: &Pixel, d: f32, sk: &SolidSkin) -> (u16, u16) {
        let tau = self.foam.params.radius;
        let foam_u = if tile.edges.is_empty() {
            Some(false)
        } else {
            tile.uniform(px.q, tau, self.hm)
        };
        let skin_u = (sk.whole || (d + self.hm <= sk.thick && !sk.hole_near)).then_some(true);
        match (foam_u, skin_u) {
            (Some(true), _) => (px.icov, 0),
            (Some(false), Some(true)) => (0, px.icov),
            _ => {
                let (mut nf, mut ns) = (0, 0);
                self.each_sample(px, |x, x64| {
                    let f =
                        foam_u.unwrap_or_else(|| tile.decide(x, x64, origin_mag(self.grid), tau));
                    if f {
                        nf += 1;
                    } else if skin_u.unwrap_or_else(|| {
                        self.surface
                            .is_some_and(|sf| sf.near(x, sk.thick).is_some())
                            && !sk
                                .holes
                                .iter()
                                .any(|hl| hl.contains(x, sk.thick + hl.radius))
                    }) {
                        ns += 1;
                    }
                });
                (nf, ns)
            }
        }
    }

    /// A pixel within the foam skin's band at depth d, normal n: the foam's beams and the
    /// Voronoi faces the shell of beams of radius t cuts. Decided from the centre when the
    /// foam says solid, or the closest seed is the same over the pixel and its skin beams
    /// agree with the foam.
    fn foam_skin_pixel(&self, tile: &TileCands, px: &Pixel, d: f32, n: Vec3, t: f32) -> u16 {
        let (p, cache) = (&self.foam.params, &self.foam.cache);
        let (tau, hm) = (p.radius, self.hm);
        let foam_u = tile.uniform(px.q, tau, hm);
        let decided = match foam_u {
            Some(true) => Some(true),
            _ => tile.sole_closest(px.q, hm).and_then(|i| {
                let c = tile.cells[i];
                match (
                    foam_u,
                    skin_uniform(c.voronoi(p, cache), px.q - c.seed, d, n, t, hm)?,
                ) {
                    (_, true) => Some(true),
                    (Some(false), false) => Some(false),
                    _ => None,
                }
            }),
        };
        if let Some(v) = decided {
            return if v { px.icov } else { 0 };
        }
        let mut nf = 0;
        self.each_sample(px, |x, _| {
            let (i, on) = tile.solid(x, tau * tau);
            let ds = d - n.dot(x - px.q);
            let c = tile.cells[i];
            if on || (ds <= 2.0 * t && on_skin_face(c.voronoi(p, cache), x - c.seed, ds, n, t)) {
                nf += 1;
            }
        });
        nf
    }
}

/// A pixel being counted: its column, row, inside samples and centre.
struct Pixel {
    col: usize,
    row: usize,
    icov: u16,
    q: Vec3,
}
