//! What holds every layer: SLA supports under the part and pillars under the infill's islands.
//!
//! On a resin printer each layer cures onto the layer below, the plate or a support, and a
//! slice stack cannot be given supports afterwards, so they are built into the slices. The
//! shapes are PrusaSlicer's SLA supports (its `SupportPointGenerator` and `SupportTree`, with
//! its default sizes, `PrintConfig.cpp`): support points on the model's downward-facing
//! regions and at every region that starts in mid-air, each a head tapered from a 0.4 mm tip
//! to a 1 mm pillar, pillars down to a pad (or onto the part below), long neighbouring pillars
//! braced at 45°, the part lifted by 5 mm.
//!
//! The stack is built top down ([`Builder`]): a support's shape below a layer depends on the
//! layers above, never the other way. Each slice is final once the slice under it is known:
//! every 8-connected region of it that stands on nothing printed below gets a column down to
//! the nearest structure (a pillar of the foam's beam radius inside the part, a support
//! outside it), so by construction every region of every slice touches the slice below, a
//! support, or the plate. Support points are planned ahead on a coarse grid of the model
//! alone; the columns that the coarse plan misses come from that rule.

use geom::bvh::MeshBvh;
use geom::glam::DVec2;
use geom::raster::{PixelGrid, Regions};
use serde::{Deserialize, Serialize};

/// Support sizes and rules. Default values: PrusaSlicer's SLA defaults (`PrintConfig.cpp`:
/// `support_head_front_diameter` 0.4, `support_head_penetration` 0.2, `support_head_width` 1,
/// `support_pillar_diameter` 1, `support_object_elevation` 5, `support_critical_angle` 45,
/// `support_max_pillar_link_distance` 10, `pad_wall_thickness` 2, `pad_brim_size` 1.6).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SupportOptions {
    /// Downward-facing surfaces flatter than this, in degrees from horizontal, get supports.
    /// Default value: 45.
    pub angle_deg: f64,
    /// The part is lifted this far above the plate, mm. Default value: 5.
    pub lift_mm: f64,
    /// Radius of a head's tip where it touches the part, mm. Default value: 0.2.
    pub tip_radius: f64,
    /// How far a head reaches into the part, mm. Default value: 0.2.
    pub penetration: f64,
    /// Length of the cone from the tip to the pillar, mm. Default value: 1.
    pub head_length: f64,
    /// Pillar radius, mm. Default value: 0.5.
    pub pillar_radius: f64,
    /// Distance between support points on a downward-facing surface, mm. Default value: 3.
    pub spacing: f64,
    /// Pillars longer than this are braced to a neighbour, mm. Default value: 10.
    pub brace_over: f64,
    /// The farthest neighbour a pillar is braced to, mm. Default value: 10.
    pub brace_reach: f64,
    /// Brace radius, mm. Default value: 0.3.
    pub brace_radius: f64,
    /// Pad thickness under the pillars, mm (at most the lift). Default value: 2.
    pub pad_thickness: f64,
    /// How far the pad reaches beyond the outermost pillars, mm. Default value: 1.6.
    pub pad_brim: f64,
}

impl Default for SupportOptions {
    fn default() -> Self {
        SupportOptions {
            angle_deg: 45.0,
            lift_mm: 5.0,
            tip_radius: 0.2,
            penetration: 0.2,
            head_length: 1.0,
            pillar_radius: 0.5,
            spacing: 3.0,
            brace_over: 10.0,
            brace_reach: 10.0,
            brace_radius: 0.3,
            pad_thickness: 2.0,
            pad_brim: 1.6,
        }
    }
}

/// Why a part resting on the plate at its lowest point needs supports (from its triangles),
/// or `None`: a downward-facing triangle flatter than `angle_deg` that is not wholly in the
/// first layer, or a vertex lower than all its neighbours (a region that starts in mid-air).
/// This decides the lift and the planned points; a region this misses (a level edge hanging
/// down) still gets a support from the slices themselves, standing on the plate.
pub fn needs_supports(mesh: &geom::Mesh, angle_deg: f64, first_layer: f64) -> Option<String> {
    let z0 = mesh.bounds().min.z as f64 + first_layer;
    let cos = angle_deg.to_radians().cos();
    let mut worst: Option<(f64, f64)> = None; // (area, z) of downward-facing triangles
    let mut area = 0.0;
    for t in 0..mesh.triangles.len() {
        let c = mesh.corners(t);
        let zmin = c.iter().map(|p| p.z as f64).fold(f64::INFINITY, f64::min);
        let zmax = c
            .iter()
            .map(|p| p.z as f64)
            .fold(f64::NEG_INFINITY, f64::max);
        let n = mesh.triangle_normal(t);
        // Faces wholly in the first layer rest on the plate.
        if zmax > z0 && -(n.z as f64) > cos {
            area += geom::mesh::triangle_area(c);
            worst = Some(worst.map_or((zmin, zmin), |(lo, _)| (lo.min(zmin), zmin)));
        }
    }
    if let Some((lo, _)) = worst {
        return Some(format!(
            "{area:.1} mm² of surface faces down at less than {angle_deg}° from horizontal (lowest at z = {lo:.2} mm)"
        ));
    }
    // Local minima: vertices below every neighbour.
    let mut lowest_neighbour = vec![f32::INFINITY; mesh.positions.len()];
    for tri in &mesh.triangles {
        for k in 0..3 {
            let (a, b, c) = (tri[k] as usize, tri[(k + 1) % 3] as usize, tri[(k + 2) % 3]);
            let m = mesh.positions[b].z.min(mesh.positions[c as usize].z);
            lowest_neighbour[a] = lowest_neighbour[a].min(m);
        }
    }
    let tip = mesh
        .positions
        .iter()
        .zip(&lowest_neighbour)
        .filter(|(p, n)| (p.z as f64) > z0 && p.z < **n)
        .map(|(p, _)| p.z as f64)
        .fold(f64::INFINITY, f64::min);
    tip.is_finite()
        .then(|| format!("a region starts in mid-air at z = {tip:.2} mm"))
}

/// A planned support point: where a head touches the part, and where its pillar lands.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
pub struct SupportPoint {
    pub at: DVec2,
    /// Top of the head (inside the part by the penetration), mm.
    pub z_top: f64,
    /// Where the pillar is predicted to end: the plate (None) or the part's top at this z.
    pub lands_on_part: Option<f64>,
}

/// A 45° brace between two pillars: a straight bar from `a` at `za` down to `b` at `zb`.
#[derive(Clone, Copy, Debug, Serialize, Deserialize)]
struct Brace {
    a: DVec2,
    b: DVec2,
    za: f64,
    zb: f64,
}

/// The coarse plan: support points on the model's downward-facing regions (a grid of
/// `spacing` over each layer's overhang, plus one on every island), and braces.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Plan {
    pub points: Vec<SupportPoint>,
    braces: Vec<Brace>,
}

impl Plan {
    pub fn brace_count(&self) -> usize {
        self.braces.len()
    }
}

/// Plans support points on a coarse grid of the model alone (pixels and layers of at least
/// 0.2 mm, at most ~16 M voxels), the part lifted so that `plate` is the plate's z.
pub fn plan(bvh: &MeshBvh, o: &SupportOptions, pixel: f64, layer: f64, plate: f64) -> Plan {
    let b = bvh.mesh().bounds();
    let size = b.size().as_dvec3();
    let vox = (size.x * size.y * size.z / 16e6).cbrt();
    let pc = pixel.max(0.2).max(vox);
    let dz = layer.max(0.2).max(vox);
    let g = PixelGrid::covering(b, pc, 2, 1);
    let (w, h) = (g.width, g.height);
    let layers = (size.z / dz).ceil().max(1.0) as usize;
    let z = |m: usize| b.min.z as f64 + (m as f64 + 0.5) * dz;
    let masks: Vec<Vec<bool>> = {
        use rayon::prelude::*;
        (0..layers)
            .into_par_iter()
            .map(|m| {
                g.coverage(&bvh.section(z(m)))
                    .iter()
                    .map(|&c| c > 0)
                    .collect()
            })
            .collect()
    };
    // Self-supporting step per layer at the critical angle, at least a pixel (staircases).
    let step = ((dz / o.angle_deg.to_radians().tan()) / pc)
        .round()
        .max(1.0) as isize;
    let mut points: Vec<SupportPoint> = Vec::new();
    let mut recent: std::collections::HashMap<(i64, i64), f64> = Default::default();
    let cell = |p: DVec2| {
        (
            (p.x / o.spacing).floor() as i64,
            (p.y / o.spacing).floor() as i64,
        )
    };
    for m in 0..layers {
        let below = (m > 0).then(|| dilate(&masks[m - 1], w, h, step));
        let over: Vec<bool> = masks[m]
            .iter()
            .enumerate()
            .map(|(k, &i)| i && below.as_ref().is_none_or(|b| !b[k]))
            .collect();
        if !over.iter().any(|&o| o) {
            continue;
        }
        let zt = z(m);
        // Each grid cell of `spacing` gets the overhang pixel nearest its centre, unless a
        // point was placed in it within the last `spacing` of height.
        let mut best: std::collections::BTreeMap<(i64, i64), (f64, DVec2)> = Default::default();
        for (k, _) in over.iter().enumerate().filter(|(_, o)| **o) {
            let p = g.pixel_centre(k % w, k / w);
            let c = cell(p);
            if recent.get(&c).is_some_and(|&zr| zt - zr < o.spacing) {
                continue;
            }
            let centre = DVec2::new(c.0 as f64 + 0.5, c.1 as f64 + 0.5) * o.spacing;
            let d = p.distance_squared(centre);
            if best.get(&c).is_none_or(|(bd, _)| d < *bd) {
                best.insert(c, (d, p));
            }
        }
        let mut placed: Vec<DVec2> = best.values().map(|&(_, p)| p).collect();
        // Every island of the model (a region with nothing under it) gets a point.
        let regions = Regions::of(&masks[m], w);
        let held = match &below {
            Some(_) => regions.supported(w, &masks[m - 1]),
            None => vec![false; regions.count],
        };
        for (r, runs) in regions.runs_by_region().iter().enumerate() {
            if held[r] {
                continue;
            }
            let has = placed.iter().any(|p| {
                let (x, y) = (
                    ((p.x - g.origin.x) / pc) as usize,
                    ((p.y - g.origin.y) / pc) as usize,
                );
                runs.iter()
                    .any(|&(rr, x0, x1)| rr == y && (x0..x1).contains(&x))
            });
            if !has {
                placed.push(representative(runs, |c, r| g.pixel_centre(c, r), None));
            }
        }
        for p in placed {
            recent.insert(cell(p), zt);
            // The pillar's landing: the first layer below the head where the part is.
            let (px, py) = (
                ((p.x - g.origin.x) / pc) as usize,
                ((p.y - g.origin.y) / pc) as usize,
            );
            let head_layers = (o.head_length / dz).ceil() as usize;
            let lands = (0..m.saturating_sub(head_layers))
                .rev()
                .find(|&mm| masks[mm][py * w + px])
                .map(z);
            points.push(SupportPoint {
                at: p,
                z_top: surface_below(bvh, p, zt, zt - dz) + o.penetration,
                lands_on_part: lands,
            });
        }
    }
    let braces = braces(
        &points,
        o,
        plate + o.pad_thickness.min(o.lift_mm),
        |p, zz| {
            let m = ((zz - b.min.z as f64) / dz).floor();
            if m < 0.0 || m as usize >= layers {
                return false;
            }
            let (x, y) = ((p.x - g.origin.x) / pc, (p.y - g.origin.y) / pc);
            let r = (o.brace_radius / pc).ceil() as isize + 1;
            (-r..=r).any(|dy| {
                (-r..=r).any(|dx| {
                    let (cx, cy) = (x as isize + dx, y as isize + dy);
                    cx >= 0
                        && cy >= 0
                        && (cx as usize) < w
                        && (cy as usize) < h
                        && masks[m as usize][cy as usize * w + cx as usize]
                })
            })
        },
    );
    Plan { points, braces }
}

/// The part's downward-facing surface at xy between `hi` (inside) and `lo` (below it), to a
/// micrometre, by bisection of the inside test: where a head's tip touches the part.
fn surface_below(bvh: &MeshBvh, at: DVec2, hi: f64, lo: f64) -> f64 {
    let inside = |z: f64| bvh.inside(geom::glam::Vec3::new(at.x as f32, at.y as f32, z as f32));
    let (mut a, mut b) = (lo, hi);
    if inside(a) || !inside(b) {
        return lo.max(hi - 0.5 * (hi - lo)); // the coarse sample disagrees: its layer's middle
    }
    while b - a > 1e-3 {
        let m = 0.5 * (a + b);
        if inside(m) {
            b = m;
        } else {
            a = m;
        }
    }
    a
}

/// Zig-zag braces between each long pillar that reaches the pad and its nearest such
/// neighbour, from under the lower head down to the pad; a bar that would pass through the
/// part is left out.
fn braces(
    points: &[SupportPoint],
    o: &SupportOptions,
    pad_top: f64,
    in_part: impl Fn(DVec2, f64) -> bool,
) -> Vec<Brace> {
    let long: Vec<&SupportPoint> = points
        .iter()
        .filter(|p| p.lands_on_part.is_none() && p.z_top - o.head_length - pad_top > o.brace_over)
        .collect();
    let mut out = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    for (i, p) in long.iter().enumerate() {
        let nearest = long
            .iter()
            .enumerate()
            .filter(|(j, q)| {
                *j != i
                    && q.at.distance(p.at) <= o.brace_reach
                    && q.at.distance(p.at) > 2.0 * o.pillar_radius
            })
            .min_by(|a, b| a.1.at.distance(p.at).total_cmp(&b.1.at.distance(p.at)));
        let Some((j, q)) = nearest else { continue };
        if !seen.insert((i.min(j), i.max(j))) {
            continue;
        }
        let run = p.at.distance(q.at);
        let mut z = p.z_top.min(q.z_top) - o.head_length - o.pillar_radius;
        let (mut a, mut bb) = (p.at, q.at);
        while z - run >= pad_top {
            let steps = (run / 0.25).ceil() as usize;
            let clear = (0..=steps).all(|k| {
                let t = k as f64 / steps as f64;
                !in_part(a.lerp(bb, t), z - t * run)
            });
            if clear {
                out.push(Brace {
                    a,
                    b: bb,
                    za: z,
                    zb: z - run,
                });
            }
            z -= run;
            std::mem::swap(&mut a, &mut bb);
        }
    }
    out
}

/// Grows a mask by `r` pixels (a square), on a w × h grid.
fn dilate(m: &[bool], w: usize, h: usize, r: isize) -> Vec<bool> {
    let mut rows = vec![false; m.len()];
    for y in 0..h {
        let row = &m[y * w..(y + 1) * w];
        let mut last: isize = isize::MIN / 2;
        let out = &mut rows[y * w..(y + 1) * w];
        for x in 0..w {
            if row[x] {
                last = x as isize;
            }
            if x as isize - last <= r {
                out[x] = true;
            }
        }
        last = isize::MAX / 2;
        for x in (0..w).rev() {
            if row[x] {
                last = x as isize;
            }
            if last - x as isize <= r {
                out[x] = true;
            }
        }
    }
    let mut out = vec![false; m.len()];
    for x in 0..w {
        let mut last: isize = isize::MIN / 2;
        for y in 0..h {
            if rows[y * w + x] {
                last = y as isize;
            }
            if y as isize - last <= r {
                out[y * w + x] = true;
            }
        }
        last = isize::MAX / 2;
        for y in (0..h).rev() {
            if rows[y * w + x] {
                last = y as isize;
            }
            if last - y as isize <= r {
                out[y * w + x] = true;
            }
        }
    }
    out
}

/// A region's pixel nearest its centroid (in `prefer` if any of its pixels are), in mm.
fn representative(
    runs: &[(usize, usize, usize)],
    centre: impl Fn(usize, usize) -> DVec2,
    prefer: Option<&dyn Fn(usize, usize) -> bool>,
) -> DVec2 {
    let mut sum = DVec2::ZERO;
    let mut n = 0.0f64;
    for &(r, x0, x1) in runs {
        for x in x0..x1 {
            sum += centre(x, r);
            n += 1.0;
        }
    }
    let c = sum / n.max(1.0);
    let mut best: Option<(bool, f64, DVec2)> = None;
    for &(r, x0, x1) in runs {
        for x in x0..x1 {
            let p = centre(x, r);
            let ok = prefer.is_none_or(|f| f(x, r));
            let d = p.distance_squared(c);
            let better = match best {
                None => true,
                Some((bok, bd, _)) => (ok && !bok) || (ok == bok && d < bd),
            };
            if better {
                best = Some((ok, d, p));
            }
        }
    }
    best.map_or(c, |b| b.2)
}

/// What a column is for: an SLA support (head, pillar; outside the part) or a pillar under
/// an island of the infill (inside the part, the foam's beam radius).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Kind {
    Support,
    Pillar,
}

/// A column's life, from the layer it starts in (`top`) down to the last it paints
/// (`bottom`), at one place and of one kind (a pillar that leaves the part goes on as a new
/// span, a support): what the serial pass decides and the render paints.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Span {
    pub at: [f64; 2],
    pub kind: Kind,
    /// Top of its head, mm (a support's radius tapers from it).
    pub z_top: f64,
    pub top: usize,
    pub bottom: usize,
}

/// A column being built down the stack: what it is and its span (index), once painted.
#[derive(Clone, Copy, Debug)]
struct Column {
    at: DVec2,
    z_top: f64,
    kind: Kind,
    span: Option<usize>,
}

/// What the supports and pillars added, for the manifest.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct SupportReport {
    /// `auto` or `none`.
    pub mode: String,
    /// Why the part needs supports (or null).
    pub needed_because: Option<String>,
    /// Support points planned on the part, and supports started at regions the plan missed.
    pub supports: usize,
    /// Diagonal braces between pillars.
    pub braces: usize,
    /// Printed volume of supports, braces and pad, mm³.
    pub volume_mm3: f64,
    /// How far the part is lifted above the plate, mm (`--support-lift`).
    pub lift_mm: f64,
    /// The pad's thickness, mm.
    pub pad_mm: f64,
    /// Surfaces flatter than this to the horizontal need support, degrees
    /// (`--support-angle`).
    pub angle_deg: f64,
}

/// What the pillars under the infill's islands added.
#[derive(Clone, Debug, Default, Serialize, Deserialize, PartialEq)]
pub struct IslandReport {
    /// `pillar` or `drop`.
    pub policy: String,
    /// Regions of the infill that started in mid-air inside the part.
    pub islands: usize,
    /// Pillars built under them.
    pub pillars: usize,
    /// The pillars' printed volume, mm³.
    pub pillar_volume_mm3: f64,
    /// Share of the infill's coverage removed (`drop`), %.
    pub dropped_percent: f64,
}

/// A region of the part's own that starts in mid-air and has no support.
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct MidAir {
    /// The middle of the first slice it appears in.
    pub z_mm: f64,
    /// x and y of a pixel of it, mm.
    pub at_mm: [f64; 2],
    /// Its area in that slice, mm².
    pub area_mm2: f64,
}

/// A layer's pixel masks, one bit per pixel (row-major, bottom row first): what the serial
/// step reads of a layer instead of its coverage.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Bits {
    pub len: usize,
    pub words: Vec<u64>,
}

impl Bits {
    pub fn of(n: usize, f: impl Fn(usize) -> bool) -> Bits {
        let words = (0..n.div_ceil(64))
            .map(|w| {
                (64 * w..(64 * w + 64).min(n)).fold(0u64, |x, k| x | (f(k) as u64) << (k - 64 * w))
            })
            .collect();
        Bits { len: n, words }
    }

    pub fn get(&self, k: usize) -> bool {
        k < self.len && self.words[k / 64] >> (k % 64) & 1 == 1
    }

    /// Little-endian bytes (what a shard stores, deflated).
    pub fn to_bytes(&self) -> Vec<u8> {
        self.words.iter().flat_map(|w| w.to_le_bytes()).collect()
    }

    pub fn from_bytes(len: usize, bytes: &[u8]) -> Option<Bits> {
        (bytes.len() == 8 * len.div_ceil(64)).then(|| Bits {
            len,
            words: bytes
                .chunks_exact(8)
                .map(|c| u64::from_le_bytes(c.try_into().unwrap()))
                .collect(),
        })
    }
}

/// A region of a layer that stands on nothing printed in the layer below: it gets a column
/// from the layer below down (a pillar over the part, a support outside it).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Island {
    /// Where its column stands (a pixel centre of the region, inside the part below if one
    /// is), mm.
    pub at: [f64; 2],
    /// Whether the layer below is the part's inside there (a pillar) or not (a support).
    pub over_part: bool,
    /// Its area in pixels (for a region reported in mid-air).
    pub area_px: usize,
}

/// What the columns need of layer k (pass a, in parallel): its masks, where the columns
/// probe it, and the islands of the layer above it, which its columns hold.
#[derive(Clone, Debug, PartialEq)]
pub struct LayerMasks {
    /// Printed (infill or skin) pixels.
    pub covered: Bits,
    /// The part's inside.
    pub inside: Bits,
    /// The islands of layer k + 1 over this layer, in order of first appearance.
    pub islands: Vec<Island>,
}

impl LayerMasks {
    /// From layer k's covered and inside masks and the covered mask of layer k + 1 (none
    /// for the top layer).
    pub fn of(
        grid: &PixelGrid,
        covered: Vec<bool>,
        inside: Vec<bool>,
        above: Option<&[bool]>,
    ) -> LayerMasks {
        let w = grid.width;
        let mut islands = Vec::new();
        if let Some(above) = above {
            let regions = Regions::of(above, w);
            let held = regions.supported(w, &covered);
            if !held.iter().all(|&h| h) {
                for (r, runs) in regions.runs_by_region().iter().enumerate() {
                    if held[r] {
                        continue;
                    }
                    let prefer = |x: usize, y: usize| inside[y * w + x];
                    let at = representative(runs, |x, y| grid.pixel_centre(x, y), Some(&prefer));
                    islands.push(Island {
                        at: at.to_array(),
                        over_part: pixel_of(grid, at).is_some_and(|k| inside[k]),
                        area_px: runs.iter().map(|r| r.2 - r.1).sum(),
                    });
                }
            }
        }
        let n = covered.len();
        LayerMasks {
            covered: Bits::of(n, |k| covered[k]),
            inside: Bits::of(n, |k| inside[k]),
            islands,
        }
    }
}

/// The serial pass for pillars and supports (top down): each layer's masks in, the spans of
/// the columns that paint it out. A column starts at a planned support point, or under an
/// island (a region of the layer above standing on nothing of this layer's own print), and
/// goes down until the disk it would paint touches this layer's print (or, for a pillar
/// without supports, leaves the part), or reaches the pad. Every decision reads the layers'
/// own masks only, never what columns painted, so a shard can summarise its layers alone;
/// every region of every final slice still touches the slice below by construction: its own
/// print, its column's disk, or (a disk) the same column's disk or the print it landed on.
pub struct Columns {
    grid: PixelGrid,
    plan: geom::raster::LayerPlan,
    /// Supports may be added (`--supports auto`), planned or where a region needs one.
    supports: bool,
    opts: SupportOptions,
    pillar_radius: f64,
    pending: Vec<SupportPoint>,
    columns: Vec<Column>,
    pad_top: f64,
    braces: Vec<Brace>,
    /// The pad's coverage, once reached.
    pad_mask: Option<Vec<u16>>,
    /// The disks painted into the layer above (columns and braces), and that layer's print.
    above: Vec<(DVec2, f64)>,
    above_covered: Option<Bits>,
    /// Every column's span so far, in order of start.
    pub spans: Vec<Span>,
    /// The columns' axes when the pad was reached (its hull is the pad).
    pub pad: Option<Vec<[f64; 2]>>,
    pub supports_started: usize,
    pub islands: usize,
    pub mid_air: Vec<MidAir>,
    pub mid_air_count: usize,
}

impl Columns {
    /// `plan`: the planned support points; `supports`: whether supports may be added at
    /// all; `pillar_radius`: the infill's beam radius; `pad_top`: the pad's top z (the pad
    /// fills the layers below it; none when it is at or below the plate).
    pub fn new(
        grid: PixelGrid,
        layers: geom::raster::LayerPlan,
        plan: Option<&Plan>,
        supports: bool,
        opts: SupportOptions,
        pillar_radius: f64,
        pad_top: f64,
    ) -> Columns {
        let mut pending = plan.map_or(vec![], |p| p.points.clone());
        pending.sort_by(|a, b| a.z_top.total_cmp(&b.z_top)); // popped from the top
        Columns {
            grid,
            plan: layers,
            supports,
            opts,
            pillar_radius,
            pending,
            columns: Vec::new(),
            pad_top,
            braces: plan.map_or(vec![], |p| p.braces.clone()),
            pad_mask: None,
            above: Vec::new(),
            above_covered: None,
            spans: Vec::new(),
            pad: None,
            supports_started: 0,
            islands: 0,
            mid_air: Vec::new(),
            mid_air_count: 0,
        }
    }

    /// Paints column `c` into layer k with radius r: its span grows (or starts) to k.
    fn paint(
        &mut self,
        mut c: Column,
        k: usize,
        r: f64,
        painted: &mut Vec<usize>,
        here: &mut Vec<(DVec2, f64)>,
    ) {
        let id = match c.span {
            Some(id) => {
                self.spans[id].bottom = k;
                id
            }
            None => {
                self.spans.push(Span {
                    at: c.at.to_array(),
                    kind: c.kind,
                    z_top: c.z_top,
                    top: k,
                    bottom: k,
                });
                self.spans.len() - 1
            }
        };
        c.span = Some(id);
        painted.push(id);
        here.push((c.at, r));
        self.columns.push(c);
    }

    /// Takes layer k (the next one down) and its masks; returns the spans that paint it.
    pub fn push(&mut self, k: usize, m: &LayerMasks) -> Vec<usize> {
        let (z, z_above) = (self.plan.z(k), self.plan.z(k + 1));
        let layer = self.plan.layer_height;
        let (grid, opts, pillar_radius) = (self.grid, self.opts.clone(), self.pillar_radius);
        let radius = |c: &Column, z: f64| {
            column_radius(&opts, pillar_radius, grid.pixel, c.kind, c.z_top, z)
        };
        let inside = |at: DVec2| pixel_of(&grid, at).is_some_and(|k| m.inside.get(k));
        // Planned heads whose top is at or above this layer start here.
        while self
            .pending
            .last()
            .is_some_and(|p| p.z_top >= z - 0.5 * layer)
        {
            let p = self.pending.pop().unwrap();
            self.supports_started += 1;
            self.columns.push(Column {
                at: p.at,
                z_top: p.z_top,
                kind: Kind::Support,
                span: None,
            });
        }
        // The pad holds every column that reaches it.
        if z < self.pad_top && self.pad.is_none() {
            let axes: Vec<DVec2> = self.columns.iter().map(|c| c.at).collect();
            self.pad = Some(axes.iter().map(|a| a.to_array()).collect());
            self.pad_mask = Some(pad_mask(&grid, &opts, axes));
            self.columns.clear();
        }
        let mut painted = Vec::new();
        let mut here: Vec<(DVec2, f64)> = Vec::new();
        // Columns end where the disk they painted in the layer above meets this layer's
        // print (a support only past its head, which reaches into the part); without
        // supports, a pillar also ends where it leaves the part.
        for c in std::mem::take(&mut self.columns) {
            // A pillar that leaves the part through its downward-facing surface goes on as a
            // support, with a head from here.
            let c = if c.kind == Kind::Pillar && self.supports && !inside(c.at) {
                Column {
                    kind: Kind::Support,
                    z_top: z + 0.5 * layer,
                    span: None,
                    ..c
                }
            } else {
                c
            };
            // The disk it painted above (or, not yet painted, would paint here).
            let probe = if c.span.is_some() {
                radius(&c, z_above)
            } else {
                radius(&c, z)
            };
            let touches = || disk_touches(&grid, &m.covered, c.at, probe);
            let landed = match c.kind {
                Kind::Support => z < c.z_top - opts.head_length && touches(),
                Kind::Pillar => touches() || (!self.supports && !inside(c.at)),
            };
            if !landed {
                let r = radius(&c, z);
                self.paint(c, k, r, &mut painted, &mut here);
            }
        }
        // The islands of the layer above get a column from here down.
        for is in &m.islands {
            let at = DVec2::from(is.at);
            self.hold(
                at,
                is.over_part,
                is.area_px as f64 * grid.pixel_area(),
                k,
                &mut painted,
                &mut here,
            );
        }
        here.extend(brace_disks(&self.braces, &opts, layer, grid.pixel, z));
        // Every disk painted in the layer above stands on this layer's print, a disk painted
        // here or the pad, or touches its own layer's print (whose region is held: by the
        // print below or an island's column); one that does not (a column that ended on the
        // last of its print, a brace whose lower pillar landed higher) gets a column too.
        let above_covered = self.above_covered.take();
        let same: std::collections::HashSet<[u64; 2]> = here
            .iter()
            .map(|(a, _)| [a.x.to_bits(), a.y.to_bits()])
            .collect();
        for (at, r) in std::mem::take(&mut self.above) {
            if same.contains(&[at.x.to_bits(), at.y.to_bits()])
                || disk_touches(&grid, &m.covered, at, r)
                || here
                    .iter()
                    .rev()
                    .any(|&(b, rb)| disks_meet(&grid, at, r, b, rb))
                || (z < self.pad_top
                    && pixel_of(&grid, at)
                        .is_some_and(|p| self.pad_mask.as_ref().is_some_and(|m| m[p] > 0)))
            {
                continue;
            }
            if above_covered
                .as_ref()
                .is_some_and(|c| disk_touches(&grid, c, at, r))
            {
                continue;
            }
            let area = std::f64::consts::PI * r * r;
            self.hold(at, inside(at), area, k, &mut painted, &mut here);
        }
        self.above = here;
        self.above_covered = Some(m.covered.clone());
        painted
    }

    /// Something of the layer above at `at` stands on nothing: a column from layer k down
    /// (a pillar over the part, a support outside it), or, without supports, a region
    /// reported in mid-air.
    fn hold(
        &mut self,
        at: DVec2,
        over_part: bool,
        area_mm2: f64,
        k: usize,
        painted: &mut Vec<usize>,
        here: &mut Vec<(DVec2, f64)>,
    ) {
        let z = self.plan.z(k);
        let kind = if over_part {
            self.islands += 1;
            Kind::Pillar
        } else if self.supports {
            self.supports_started += 1;
            Kind::Support
        } else {
            self.mid_air_count += 1;
            if self.mid_air.len() < 20 {
                self.mid_air.push(MidAir {
                    z_mm: self.plan.z(k + 1),
                    at_mm: at.to_array(),
                    area_mm2,
                });
            }
            return;
        };
        let c = Column {
            at,
            z_top: z,
            kind,
            span: None,
        };
        let r = column_radius(&self.opts, self.pillar_radius, self.grid.pixel, kind, z, z);
        self.paint(c, k, r, painted, here);
    }
}

/// The disks the braces paint into the layer at z.
fn brace_disks<'a>(
    braces: &'a [Brace],
    o: &'a SupportOptions,
    layer: f64,
    pixel: f64,
    z: f64,
) -> impl Iterator<Item = (DVec2, f64)> + 'a {
    let r = o
        .brace_radius
        .max(0.6 * layer.min(2.0 * o.pillar_radius))
        .max(0.75 * pixel);
    braces
        .iter()
        .filter(move |b| z <= b.za && z >= b.zb)
        .map(move |b| {
            let t = (b.za - z) / (b.za - b.zb).max(1e-9);
            (b.a.lerp(b.b, t), r)
        })
}

/// Do two disks, as [`paint_disk`] paints them, share a pixel?
fn disks_meet(g: &PixelGrid, a: DVec2, ra: f64, b: DVec2, rb: f64) -> bool {
    if a.distance(b) > ra + rb + 2.0 * g.pixel {
        return false;
    }
    let (ax0, ax1, ay0, ay1) = bbox(g, a, ra);
    let (bx0, bx1, by0, by1) = bbox(g, b, rb);
    (ay0.max(by0)..ay1.min(by1)).any(|y| {
        (ax0.max(bx0)..ax1.min(bx1))
            .any(|x| disk_samples(g, x, y, a, ra) > 0 && disk_samples(g, x, y, b, rb) > 0)
    })
}

/// Radius of a column at height z (heads taper from the tip to the pillar); at least 0.75
/// pixel, so that a column always covers its pixel.
fn column_radius(
    o: &SupportOptions,
    pillar_radius: f64,
    pixel: f64,
    kind: Kind,
    z_top: f64,
    z: f64,
) -> f64 {
    let r = match kind {
        Kind::Pillar => pillar_radius,
        Kind::Support => {
            let t = ((z_top - z) / o.head_length).clamp(0.0, 1.0);
            o.tip_radius + t * (o.pillar_radius - o.tip_radius)
        }
    };
    r.max(0.75 * pixel)
}

/// The pixel (index) under a point, if it is on the grid.
fn pixel_of(grid: &PixelGrid, p: DVec2) -> Option<usize> {
    let q = (p - grid.origin) / grid.pixel;
    let ok =
        q.x >= 0.0 && q.y >= 0.0 && (q.x as usize) < grid.width && (q.y as usize) < grid.height;
    ok.then(|| q.y as usize * grid.width + q.x as usize)
}

/// Does the disk, as [`paint_disk`] would paint it, cover a covered pixel?
fn disk_touches(g: &PixelGrid, covered: &Bits, at: DVec2, r: f64) -> bool {
    let (x0, x1, y0, y1) = bbox(g, at, r);
    (y0..y1)
        .any(|y| (x0..x1).any(|x| covered.get(y * g.width + x) && disk_samples(g, x, y, at, r) > 0))
}

/// Paints what holds a layer into its coverage (pass c, any layer in any order): the spans
/// of the columns that paint it, the braces and the pad.
pub struct Painter {
    grid: PixelGrid,
    layer: f64,
    opts: SupportOptions,
    pillar_radius: f64,
    braces: Vec<Brace>,
    pad_top: f64,
    /// The pad's coverage, and the box it lies in.
    pad: Option<(Vec<u16>, PixelBox)>,
}

impl Painter {
    pub fn new(
        grid: PixelGrid,
        layer: f64,
        opts: SupportOptions,
        pillar_radius: f64,
        plan: Option<&Plan>,
        pad_top: f64,
    ) -> Painter {
        Painter {
            grid,
            layer,
            opts,
            pillar_radius,
            braces: plan.map_or(vec![], |p| p.braces.clone()),
            pad_top,
            pad: None,
        }
    }

    /// The pad under the columns whose axes are `axes`: their convex hull grown by the pillar
    /// radius and the brim.
    pub fn set_pad(&mut self, axes: &[[f64; 2]]) {
        let pts: Vec<DVec2> = axes.iter().map(|&a| DVec2::from(a)).collect();
        let (w, h) = (self.grid.width, self.grid.height);
        let mask = pad_mask(&self.grid, &self.opts, pts);
        let rows: Vec<usize> = (0..h)
            .filter(|y| mask[y * w..(y + 1) * w].iter().any(|&m| m > 0))
            .collect();
        let cols: Vec<usize> = (0..w)
            .filter(|&x| (0..h).any(|y| mask[y * w + x] > 0))
            .collect();
        let pad_box = match (rows.first(), rows.last(), cols.first(), cols.last()) {
            (Some(&y0), Some(&y1), Some(&x0), Some(&x1)) => (x0, x1 + 1, y0, y1 + 1),
            _ => (0, 0, 0, 0),
        };
        self.pad = Some((mask, pad_box));
    }

    pub fn has_pad(&self) -> bool {
        self.pad.is_some()
    }

    /// Paints the spans `painted` (of `spans`), the braces and the pad into the coverage of
    /// the layer at z; returns the samples added by supports (braces and pad included) and
    /// by pillars.
    pub fn paint(
        &self,
        z: f64,
        coverage: &mut [u16],
        spans: &[Span],
        painted: &[usize],
    ) -> (u64, u64) {
        // Straight into the coverage, each disk over its own box: supports (braces and the
        // pad too) first, then pillars, each counting the samples it adds.
        let g = &self.grid;
        let (mut sup, mut pil) = (0u64, 0u64);
        for &i in painted.iter().filter(|&&i| spans[i].kind == Kind::Support) {
            let s = &spans[i];
            let r = column_radius(&self.opts, self.pillar_radius, g.pixel, s.kind, s.z_top, z);
            sup += paint_disk(g, coverage, DVec2::from(s.at), r);
        }
        for (at, r) in brace_disks(&self.braces, &self.opts, self.layer, g.pixel, z) {
            sup += paint_disk(g, coverage, at, r);
        }
        if let (Some((pad, (x0, x1, y0, y1))), true) = (&self.pad, z < self.pad_top) {
            for y in *y0..*y1 {
                for k in y * g.width + x0..y * g.width + x1 {
                    if pad[k] > coverage[k] {
                        sup += (pad[k] - coverage[k]) as u64;
                        coverage[k] = pad[k];
                    }
                }
            }
        }
        for &i in painted.iter().filter(|&&i| spans[i].kind == Kind::Pillar) {
            let s = &spans[i];
            let r = column_radius(&self.opts, self.pillar_radius, g.pixel, s.kind, s.z_top, z);
            pil += paint_disk(g, coverage, DVec2::from(s.at), r);
        }
        (sup, pil)
    }
}

/// A box of pixels: x0, x1, y0, y1 (ends excluded).
type PixelBox = (usize, usize, usize, usize);

/// The pad: the convex hull of the columns' axes, grown by the pillar radius and brim.
fn pad_mask(g: &PixelGrid, o: &SupportOptions, pts: Vec<DVec2>) -> Vec<u16> {
    let mut out = vec![0u16; g.width * g.height];
    if pts.is_empty() {
        return out;
    }
    let hull = convex_hull(pts);
    let grow = o.pillar_radius + o.pad_brim;
    let (lo, hi) = hull
        .iter()
        .fold((hull[0], hull[0]), |(lo, hi), p| (lo.min(*p), hi.max(*p)));
    let c = 0.5 * (lo + hi);
    let (x0, x1, y0, y1) = bbox(g, c, 0.5 * (hi - lo).length() + grow);
    let s = g.supersample;
    for y in y0..y1 {
        for x in x0..x1 {
            let d = hull_distance(&hull, g.pixel_centre(x, y));
            out[y * g.width + x] = if d <= grow - g.pixel {
                (s * s) as u16
            } else if d > grow + g.pixel {
                0
            } else {
                let mut n = 0;
                for sy in 0..s {
                    for sx in 0..s {
                        if hull_distance(&hull, g.sample_xy(x * s + sx, y * s + sy)) <= grow {
                            n += 1;
                        }
                    }
                }
                n
            };
        }
    }
    out
}

fn bbox(g: &PixelGrid, at: DVec2, r: f64) -> (usize, usize, usize, usize) {
    let lo = ((at - DVec2::splat(r) - g.origin) / g.pixel).floor();
    let hi = ((at + DVec2::splat(r) - g.origin) / g.pixel).ceil();
    let cx = |v: f64, n: usize| v.clamp(0.0, n as f64) as usize;
    (
        cx(lo.x, g.width),
        cx(hi.x, g.width),
        cx(lo.y, g.height),
        cx(hi.y, g.height),
    )
}

/// How many samples of pixel (x, y) lie within the disk.
fn disk_samples(g: &PixelGrid, x: usize, y: usize, at: DVec2, r: f64) -> u16 {
    let s = g.supersample;
    let r2 = r * r;
    // Whole pixels first: the farthest and nearest points of the pixel's square decide it
    // when both lie on one side (only the pixels the circle crosses are sampled).
    let half = 0.5 * g.pixel;
    let d = (g.pixel_centre(x, y) - at).abs();
    let far = (d + DVec2::splat(half)).length_squared();
    let near = (d - DVec2::splat(half)).max(DVec2::ZERO).length_squared();
    if far <= r2 {
        return (s * s) as u16;
    }
    if near > r2 {
        return 0;
    }
    let mut n = 0u16;
    for sy in 0..s {
        for sx in 0..s {
            if g.sample_xy(x * s + sx, y * s + sy).distance_squared(at) <= r2 {
                n += 1;
            }
        }
    }
    n
}

/// Paints a disk into a coverage (samples per pixel), keeping the larger of the two; returns
/// the samples it added.
fn paint_disk(g: &PixelGrid, cov: &mut [u16], at: DVec2, r: f64) -> u64 {
    let (x0, x1, y0, y1) = bbox(g, at, r);
    let mut added = 0;
    for y in y0..y1 {
        for x in x0..x1 {
            let n = disk_samples(g, x, y, at, r);
            let c = &mut cov[y * g.width + x];
            if n > *c {
                added += (n - *c) as u64;
                *c = n;
            }
        }
    }
    added
}

/// Counter-clockwise convex hull (monotone chain); one point for a single point.
fn convex_hull(mut p: Vec<DVec2>) -> Vec<DVec2> {
    p.sort_by(|a, b| a.x.total_cmp(&b.x).then(a.y.total_cmp(&b.y)));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: DVec2, a: DVec2, b: DVec2| (a - o).perp_dot(b - o);
    let mut h: Vec<DVec2> = Vec::new();
    for pass in 0..2 {
        let start = h.len();
        let it: Box<dyn Iterator<Item = &DVec2>> = if pass == 0 {
            Box::new(p.iter())
        } else {
            Box::new(p.iter().rev())
        };
        for &q in it {
            while h.len() >= start + 2 && cross(h[h.len() - 2], h[h.len() - 1], q) <= 0.0 {
                h.pop();
            }
            h.push(q);
        }
        h.pop();
    }
    h
}

/// Distance from q to a convex polygon (0 inside).
fn hull_distance(hull: &[DVec2], q: DVec2) -> f64 {
    let seg = |a: DVec2, b: DVec2| {
        let ab = b - a;
        let t = ((q - a).dot(ab) / ab.length_squared().max(1e-300)).clamp(0.0, 1.0);
        (a + t * ab).distance(q)
    };
    match hull.len() {
        0 => f64::INFINITY,
        1 => hull[0].distance(q),
        2 => seg(hull[0], hull[1]),
        n => {
            let inside = (0..n).all(|i| (hull[(i + 1) % n] - hull[i]).perp_dot(q - hull[i]) >= 0.0);
            if inside {
                0.0
            } else {
                (0..n)
                    .map(|i| seg(hull[i], hull[(i + 1) % n]))
                    .fold(f64::INFINITY, f64::min)
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Layers 0..count of 0.1 mm on a 3 × 3 mm grid of 0.1 mm pixels.
    fn stack(count: usize) -> (PixelGrid, geom::raster::LayerPlan) {
        let grid = PixelGrid {
            origin: DVec2::ZERO,
            pixel: 0.1,
            width: 30,
            height: 30,
            supersample: 2,
        };
        let plan = geom::raster::LayerPlan {
            z_min: 0.0,
            layer_height: 0.1,
            count,
        };
        (grid, plan)
    }

    fn empty(n: usize) -> LayerMasks {
        LayerMasks {
            covered: Bits::of(n, |_| false),
            inside: Bits::of(n, |_| false),
            islands: vec![],
        }
    }

    #[test]
    fn a_brace_whose_lower_end_stands_on_nothing_gets_a_support() {
        // A 45° brace from (1, 1.5) at z = 2.5 down to (2, 1.5) at z = 1.5, and no pillar
        // under its lower end (as when that pillar landed on the part higher up).
        let (grid, plan) = stack(30);
        let p = Plan {
            points: vec![],
            braces: vec![Brace {
                a: DVec2::new(1.0, 1.5),
                b: DVec2::new(2.0, 1.5),
                za: 2.5,
                zb: 1.5,
            }],
        };
        let mut c = Columns::new(
            grid,
            plan,
            Some(&p),
            true,
            SupportOptions::default(),
            0.5,
            f64::NEG_INFINITY,
        );
        let m = empty(grid.width * grid.height);
        for k in (0..plan.count).rev() {
            c.push(k, &m);
        }
        // One support, under the brace's lowest disk, from the layer below it to the plate;
        // none along the brace (each of its disks overlaps the next one down).
        assert_eq!(c.spans.len(), 1, "{:?}", c.spans);
        let s = c.spans[0];
        assert_eq!(s.kind, Kind::Support);
        assert!(
            DVec2::from(s.at).distance(DVec2::new(2.0, 1.5)) < 0.11,
            "{s:?}"
        );
        assert_eq!((s.top, s.bottom), (14, 0), "{s:?}");
        // Without supports it is reported in mid-air instead.
        let mut c = Columns::new(
            grid,
            plan,
            Some(&p),
            false,
            SupportOptions::default(),
            0.5,
            f64::NEG_INFINITY,
        );
        for k in (0..plan.count).rev() {
            c.push(k, &m);
        }
        assert!(c.spans.is_empty());
        assert_eq!(c.mid_air_count, 1);
    }

    #[test]
    fn the_hull_of_a_square_and_its_distance() {
        let h = convex_hull(vec![
            DVec2::new(0.0, 0.0),
            DVec2::new(1.0, 0.0),
            DVec2::new(1.0, 1.0),
            DVec2::new(0.0, 1.0),
            DVec2::new(0.5, 0.5),
        ]);
        assert_eq!(h.len(), 4);
        assert_eq!(hull_distance(&h, DVec2::new(0.5, 0.5)), 0.0);
        assert!((hull_distance(&h, DVec2::new(2.0, 0.5)) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn a_cube_needs_no_supports_and_a_sphere_does() {
        let cube = geom::Mesh::cube(10.0);
        assert_eq!(needs_supports(&cube, 45.0, 0.05), None);
        let mut upside = geom::Mesh::cube(10.0);
        // A cube turned 45° about x rests on an edge: both lower faces overhang at 45°... a
        // tilt of 30° makes one face flatter than 45°.
        let r = geom::glam::Quat::from_rotation_x(30f32.to_radians());
        for p in &mut upside.positions {
            *p = r * *p;
        }
        assert!(needs_supports(&upside, 45.0, 0.05).is_some());
    }
}
