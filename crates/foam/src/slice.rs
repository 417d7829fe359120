//! A whole slice's foam coverage, tile by tile: the fast path the slicer uses.
//!
//! Each tile of 8×8 pixels gathers once the seeds that can be closest anywhere in it and, of
//! their Voronoi edges, the few that pass within τ of it; a tile with none is void at once.
//! A pixel is then classified from its centre with margins: if its closest seed cannot
//! change within the pixel (the centre is farther than the pixel's half-diagonal h from
//! every bisector) and every edge is clearly in (foot inside the edge by h, distance ≤ τ − h)
//! or clearly out, all its samples agree and it costs one evaluation; otherwise its s×s
//! samples are evaluated one by one, each exactly as [`crate::fast::eval_cells`] does. The
//! result is therefore the supersampled coverage of Algorithm 1 (§3.2's grey levels), at the
//! price of one sample for most pixels.
//!
//! Near the part's surface the [`Frame`] adds material: a solid skin (with drain holes) or
//! the Voronoi faces cut by a shell under the surface (§5.3, Fig. 11a).

use crate::FoamParams;
use crate::fast::{Cell, Edge, EdgeCache, Geometry, SliceFoam, candidates, closest_candidates};
use geom::raster::{PixelGrid, SampleRows};
use glam::Vec3;
use rayon::prelude::*;

/// Tile side in pixels.
const TILE: usize = 8;
/// Tiles per candidate block along x (candidates of a block are gathered from the cache once).
const BLOCK: usize = 8;
/// Slack for float rounding in the conservative tests, mm.
const SLACK: f32 = 1e-4;

/// What holds the part's surface (§5.3).
#[derive(Clone, Debug, PartialEq)]
pub enum Frame {
    /// The foam is cut by the surface.
    None,
    /// Solid within `thickness` mm of the surface, except in the drain holes.
    Skin {
        thickness: f32,
        holes: Vec<DrainHole>,
    },
    /// The Voronoi faces are kept where they cross a shell of beams of radius `t` whose axes
    /// lie at depth t under the surface (Fig. 11a): a web of beams on the surface that joins
    /// the foam's own beams.
    Foam { t: f32 },
}

impl Frame {
    /// How deep under the surface the frame reaches, mm.
    pub fn band(&self) -> f32 {
        match self {
            Frame::None => 0.0,
            Frame::Skin { thickness, .. } => *thickness,
            Frame::Foam { t } => 2.0 * t,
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
/// and foam frame), and the solid skin apart (model solid: never filtered as an island).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Coverage {
    pub infill: Vec<u16>,
    /// Empty unless the frame is a skin.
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
                .extend(cell.geometry(p, cache).edges.iter().filter(|e| {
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

/// Is q on the frame's beam along a face of its cell (Fig. 11a)? d: q's depth, n: the
/// outward normal there, assuming the surface planar near q as the paper does. The beam's
/// axis is where the face's bisector plane meets the plane at depth t; q is on it iff within
/// t of that line.
#[inline]
fn on_frame_face(cell: &Geometry, qr: Vec3, d: f32, n: Vec3, t: f32) -> bool {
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

/// [`on_frame_face`]'s answer shared by every sample within h of the pixel centre q (whose
/// depth d and normal n the samples extrapolate, so each face's beam axis is one line for
/// the whole pixel and the distance to it is 1-Lipschitz), if there is one.
fn frame_uniform(cell: &Geometry, qr: Vec3, d: f32, n: Vec3, t: f32, h: f32) -> Option<bool> {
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
struct Plan {
    tiles: Vec<u32>,
    cands: Vec<u32>,
    edges: Vec<u32>,
    masks: Vec<u32>,
}

impl Plan {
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

    /// Appends another strip's tiles, shifting its indices.
    fn append(&mut self, o: Plan) {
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
            tau2: tau * tau,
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
    /// (the part's section), with the frame near `surface`. Prepare the cache for z first.
    pub fn coverage(
        &self,
        grid: &PixelGrid,
        z: f64,
        inside: &SampleRows,
        frame: &Frame,
        surface: Option<&dyn Surface>,
    ) -> Coverage {
        self.coverage_on(None, grid, z, inside, frame, surface)
            .expect("the CPU path does not fail")
    }

    /// As [`Self::coverage`], with the samples of tiles away from the frame counted by the
    /// GPU when one is given (`shaders/foam_tiles.wgsl`; up to 5×5 samples per pixel, more
    /// stay on the CPU). The counts equal the CPU's except where a sample lies within float
    /// rounding of a beam's boundary.
    pub fn coverage_on(
        &self,
        gpu: Option<&geom::gpu::Gpu>,
        grid: &PixelGrid,
        z: f64,
        inside: &SampleRows,
        frame: &Frame,
        surface: Option<&dyn Surface>,
    ) -> Result<Coverage, geom::gpu::GpuError> {
        let (w, h) = (grid.width, grid.height);
        let gpu = gpu.filter(|_| grid.supersample <= 5);
        let inside_cov = inside.coverage();
        let strips: Vec<(Vec<u16>, Vec<u16>, Plan)> = (0..h.div_ceil(TILE))
            .into_par_iter()
            .map(|tr| {
                self.strip(
                    grid,
                    z,
                    inside,
                    &inside_cov,
                    tr,
                    frame,
                    surface,
                    gpu.is_some(),
                )
            })
            .collect();
        let mut out = Coverage {
            infill: Vec::with_capacity(w * h),
            skin: Vec::new(),
        };
        let mut plan = Plan::default();
        for (f, s, p) in strips {
            out.infill.extend(f);
            out.skin.extend(s);
            plan.append(p);
        }
        if let Some(gpu) = gpu {
            let counts = plan.run(gpu, grid, z as f32, self.params.radius)?;
            for (t, c) in plan.tiles.chunks(4).zip(counts.chunks(TILE * TILE)) {
                for (l, &n) in c.iter().enumerate() {
                    let (col, row) = (t[0] as usize + l % TILE, t[1] as usize + l / TILE);
                    if col < w && row < h {
                        out.infill[row * w + col] = n as u16;
                    }
                }
            }
        }
        Ok(out)
    }

    /// One strip of TILE pixel rows.
    #[allow(clippy::too_many_arguments)]
    fn strip(
        &self,
        grid: &PixelGrid,
        z: f64,
        inside: &SampleRows,
        inside_cov: &[u16],
        tr: usize,
        frame: &Frame,
        surface: Option<&dyn Surface>,
        gpu: bool,
    ) -> (Vec<u16>, Vec<u16>, Plan) {
        let mut plan = gpu.then(Plan::default);
        let p = &self.params;
        let (w, s) = (grid.width, grid.supersample);
        let full = (s * s) as u16;
        let (r0, r1) = (tr * TILE, ((tr + 1) * TILE).min(grid.height));
        let mut infill = vec![0u16; w * (r1 - r0)];
        let skin_on = matches!(frame, Frame::Skin { .. });
        let mut skin = if skin_on {
            vec![0u16; infill.len()]
        } else {
            Vec::new()
        };
        let surface = surface.filter(|_| *frame != Frame::None);
        let px = grid.pixel as f32;
        let hp = 0.5 * std::f32::consts::SQRT_2 * px * 1.001 + SLACK;
        // The margin deciding a pixel from its centre (none when testing every sample).
        let hm = if self.exhaustive { f32::INFINITY } else { hp };
        let tau = p.radius;
        let tau2 = tau * tau;
        let band = frame.band();
        let zf = z as f32;
        let corner = |col: usize, row: usize| {
            let v = grid.origin + geom::glam::DVec2::new(col as f64, row as f64) * grid.pixel;
            Vec3::new(v.x as f32, v.y as f32, zf)
        };
        let sample = |col: usize, row: usize| {
            let v = grid.sample_xy(col, row);
            Vec3::new(v.x as f32, v.y as f32, zf)
        };
        let mut tile = TileCands::default();
        let block_px = TILE * BLOCK;
        for b0 in (0..w).step_by(block_px) {
            let b1 = (b0 + block_px).min(w);
            let any = |c0: usize, c1: usize| {
                (r0..r1).any(|r| inside_cov[r * w + c0..r * w + c1].iter().any(|&c| c > 0))
            };
            if !any(b0, b1) {
                continue;
            }
            // The block's pool: seeds that can be closest in it (one pixel of margin, for
            // the pixels' margins of h).
            let (lo, hi) = (
                corner(b0, r0) - Vec3::new(px, px, 0.0),
                corner(b1, r1) + Vec3::new(px, px, 0.0),
            );
            let pool = candidates(&self.cache, p, lo, hi);
            for t0 in (b0..b1).step_by(TILE) {
                let t1 = (t0 + TILE).min(w);
                if !any(t0, t1) {
                    continue;
                }
                let (lo, hi) = (
                    corner(t0, r0) - Vec3::new(px, px, 0.0),
                    corner(t1, r1) + Vec3::new(px, px, 0.0),
                );
                tile.gather((p, &self.cache), &pool, lo, hi, tau);
                if tile.cells.is_empty() {
                    debug_assert!(false, "SliceFoam::prepare was not called for z = {z}");
                    continue;
                }
                let centre = 0.5 * (lo + hi);
                let hd = 0.5 * (hi - lo).length();
                let near = surface.and_then(|sf| sf.near(centre, band + hd + SLACK));
                if near.is_none() && tile.edges.is_empty() {
                    continue; // no beam comes near: void
                }
                if let (Some(plan), None) = (plan.as_mut(), near) {
                    // Away from the frame, the GPU counts this tile's samples.
                    let mut masks = [0u32; TILE * TILE];
                    for (l, m) in masks.iter_mut().enumerate() {
                        let (col, row) = (t0 + l % TILE, r0 + l / TILE);
                        if col >= t1 || row >= r1 {
                            continue;
                        }
                        let icov = inside_cov[row * w + col];
                        for sy in 0..s {
                            for sx in 0..s {
                                let bit = icov == full
                                    || (icov > 0 && inside.inside(col * s + sx, row * s + sy));
                                *m |= (bit as u32) << (sy * s + sx);
                            }
                        }
                    }
                    plan.push(&tile, t0 as u32, r0 as u32, &masks);
                    continue;
                }
                // Skin: a tile deep in the skin and away from the holes is skin throughout.
                let (holes, thick) = match frame {
                    Frame::Skin { thickness, holes } => (holes.as_slice(), *thickness),
                    _ => (&[][..], 0.0),
                };
                // A hole reaches √((thick + r)² + r²) from where its axis meets the surface.
                let hole_near = holes.iter().any(|hl| {
                    (hl.at - centre).length() <= (thick + hl.radius).hypot(hl.radius) + hd + SLACK
                });
                let tile_skin = matches!(frame, Frame::Skin { .. })
                    && near.is_some_and(|(d, _)| d + hd <= thick)
                    && !hole_near
                    && !self.exhaustive;
                // Away from the frame, a block of pixels whose samples all agree (by the same
                // margins, taken from its centre) is decided at once: quarters of the tile,
                // then the 2×2 blocks of the undecided quarters.
                let mut blocks = [None; (TILE / 2) * (TILE / 2)];
                if near.is_none() && !self.exhaustive {
                    let decide = |c0: usize, q0: usize, side: usize| {
                        let (c1, q1) = ((c0 + side).min(t1), (q0 + side).min(r1));
                        if c0 >= c1 || q0 >= q1 {
                            return None;
                        }
                        let (a, b) = (corner(c0, q0), corner(c1, q1));
                        tile.uniform(0.5 * (a + b), tau, 0.5 * (b - a).length() * 1.001 + SLACK)
                    };
                    const Q: usize = TILE / 2;
                    for qi in 0..4 {
                        let (qx, qy) = (qi % 2 * Q, qi / 2 * Q);
                        let whole = decide(t0 + qx, r0 + qy, Q);
                        for bi in 0..(Q / 2) * (Q / 2) {
                            let (bx, by) = (qx + bi % (Q / 2) * 2, qy + bi / (Q / 2) * 2);
                            blocks[by / 2 * (TILE / 2) + bx / 2] =
                                whole.or_else(|| decide(t0 + bx, r0 + by, 2));
                        }
                    }
                }
                for row in r0..r1 {
                    for col in t0..t1 {
                        let k = row * w + col;
                        let icov = inside_cov[k];
                        if icov == 0 {
                            continue;
                        }
                        let li = (row - r0) * w + col;
                        if let Some(v) = blocks[(row - r0) / 2 * (TILE / 2) + (col - t0) / 2] {
                            infill[li] = if v { icov } else { 0 };
                            continue;
                        }
                        let q = grid.pixel_centre(col, row);
                        let q = Vec3::new(q.x as f32, q.y as f32, zf);
                        // Frame at this pixel: None (not near), or the surface there.
                        let here = near.and_then(|(dc, _)| {
                            if tile_skin {
                                return Some((0.0, Vec3::Z));
                            }
                            // The distance is 1-Lipschitz: most pixels of a tile that only
                            // grazes the band are out of it without a query.
                            if dc - (q - centre).length() > band + hp {
                                return None;
                            }
                            surface.unwrap().near(q, band + hp)
                        });
                        let each_sample = |f: &mut dyn FnMut(Vec3)| {
                            for sy in 0..s {
                                for sx in 0..s {
                                    let (c, r) = (col * s + sx, row * s + sy);
                                    if icov == full || inside.inside(c, r) {
                                        f(sample(c, r));
                                    }
                                }
                            }
                        };
                        match (frame, here) {
                            (_, None) | (Frame::None, _) => {
                                if tile.edges.is_empty() {
                                    continue;
                                }
                                // A pixel of one sample is that sample: margins would not help.
                                let u = if s == 1 {
                                    None
                                } else {
                                    tile.uniform(q, tau, hm)
                                };
                                infill[li] = match u {
                                    Some(true) => icov,
                                    Some(false) => 0,
                                    None => {
                                        let mut n = 0;
                                        each_sample(&mut |x| n += tile.solid(x, tau2).1 as u16);
                                        n
                                    }
                                };
                            }
                            (Frame::Skin { .. }, Some((d, _))) => {
                                let foam_u = if tile.edges.is_empty() {
                                    Some(false)
                                } else {
                                    tile.uniform(q, tau, hm)
                                };
                                let skin_u = if tile_skin || (d + hm <= thick && !hole_near) {
                                    Some(true)
                                } else {
                                    None
                                };
                                match (foam_u, skin_u) {
                                    (Some(true), _) => infill[li] = icov,
                                    (Some(false), Some(true)) => skin[li] = icov,
                                    _ => {
                                        let (mut nf, mut ns) = (0, 0);
                                        each_sample(&mut |x| {
                                            let f = match foam_u {
                                                Some(v) => v,
                                                None => tile.solid(x, tau2).1,
                                            };
                                            if f {
                                                nf += 1;
                                            } else if skin_u.unwrap_or_else(|| {
                                                surface.unwrap().near(x, thick).is_some()
                                                    && !holes
                                                        .iter()
                                                        .any(|hl| hl.contains(x, thick + hl.radius))
                                            }) {
                                                ns += 1;
                                            }
                                        });
                                        infill[li] = nf;
                                        skin[li] = ns;
                                    }
                                }
                            }
                            (Frame::Foam { t }, Some((d, n))) => {
                                // Decided from the centre when the foam says solid, or the
                                // closest seed is the same over the pixel and its frame
                                // beams agree with the foam.
                                let foam_u = tile.uniform(q, tau, hm);
                                let decided = match foam_u {
                                    Some(true) => Some(true),
                                    _ => tile.sole_closest(q, hm).and_then(|i| {
                                        let c = tile.cells[i];
                                        match (
                                            foam_u,
                                            frame_uniform(
                                                c.geometry(p, &self.cache),
                                                q - c.seed,
                                                d,
                                                n,
                                                *t,
                                                hm,
                                            )?,
                                        ) {
                                            (_, true) => Some(true),
                                            (Some(false), false) => Some(false),
                                            _ => None,
                                        }
                                    }),
                                };
                                if let Some(v) = decided {
                                    infill[li] = if v { icov } else { 0 };
                                    continue;
                                }
                                let mut nf = 0;
                                each_sample(&mut |x| {
                                    let (i, on) = tile.solid(x, tau2);
                                    let ds = d - n.dot(x - q);
                                    if on
                                        || (ds <= 2.0 * t
                                            && on_frame_face(
                                                tile.cells[i].geometry(p, &self.cache),
                                                x - tile.cells[i].seed,
                                                ds,
                                                n,
                                                *t,
                                            ))
                                    {
                                        nf += 1;
                                    }
                                });
                                infill[li] = nf;
                            }
                        }
                    }
                }
            }
        }
        (infill, skin, plan.unwrap_or_default())
    }
}
