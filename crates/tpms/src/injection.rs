//! The entry hole and the air vents of §4.3, placed once the channel is designed (Algorithm 1,
//! step 10).
//!
//! - **Visibility**: surface points sampled by area (seeded); each one's visibility is the
//!   cosine-weighted share of the view directions (a Fibonacci sphere) of its hemisphere from
//!   which a ray leaving it meets no other part of the surface (`geom::bvh::MeshBvh::ray_hit`);
//!   a region's visibility is the mean over the samples within the entry hole's diameter.
//! - **Specks are sealed**: a component under `min_component_voxels` (the tpms infill's rule:
//!   less than a ball of the channel's width W₀, where the channel grazes the shell between
//!   labelling samples) gets no entry and no vent. Boring a 5 mm entry and its vents for a few
//!   mm³ would weaken the shell and mark the surface for nothing; left sealed, it is a closed
//!   pocket of that size in the print, which is not injected.
//! - **Entry** (5 mm): for each other channel component, the least visible sample whose inward axis
//!   enters that component within one wall below the printed shell ("reaches the channel");
//!   ties (a convex part is equally visible everywhere) go to the lowest sample, the underside
//!   that hides the hole when the part stands as printed. Its bore runs from 1 mm outside the
//!   surface to the middle of the channel. A component no inward axis reaches (deep inside,
//!   or walled off by the others) gets an entry bored straight from the surface point
//!   nearest to it to its voxel nearest the surface (`deep_entries` counts them), so every
//!   component but the specks is injected.
//! - **Injection orientation**: the largest component's entry facing up (gravity along its
//!   inward normal): the resin is poured in from the top, as the moulds of the paper's
//!   reference 51 (FlexMolds) are, and air must leave through the entry or a vent.
//! - **Maxima**: the channel's local maxima along `up` on the labelling voxels: voxels taken
//!   highest first, a voxel with no higher wet face neighbour starts a pocket, and where two
//!   pockets meet the lower-peaked one ends; a pocket deeper than one voxel diagonal (the
//!   voxelisation's own error) is a maximum where air stays trapped, and each component's
//!   highest voxel is one.
//! - **Vents** (1 mm): an opening covers a maximum of its component that lies inside its bore
//!   or within the 40° shaking cone below its inner end (tilting the part by up to 40° puts
//!   the opening straight above the maximum). The entries count as openings; the vents are
//!   then the fewest maxima covering all others, chosen greedily (each step the maximum that
//!   covers most uncovered ones, ties to the highest): the classic ln n approximation of set
//!   cover, not the minimum. Each vent bores from its maximum to the nearest surface point and
//!   1 mm beyond.

use crate::connect::{LabelGrid, Labels, face_neighbours};
use crate::field::{Hole, TpmsField};
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use rayon::prelude::*;
use serde::Serialize;

/// The holes' sizes and the searches' effort; defaults are the paper's (§4.3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct InjectionOptions {
    /// The entry hole's diameter, mm. Default value: 5.
    pub entry_mm: f32,
    /// The air vents' diameter, mm. Default value: 1.
    pub vent_mm: f32,
    /// The shaking cone's half angle, degrees. Default value: 40.
    pub shaking_deg: f32,
    /// View directions of the visibility map (over the whole sphere). Default value: 128.
    pub views: usize,
    /// Surface samples of the visibility map. Default value: 3000.
    pub sites: usize,
    /// The sampling's seed. Default value: 1.
    pub seed: u64,
    /// Components of fewer labelling voxels are specks, left sealed (see the module docs).
    /// Default value: 0 (every component is injected); the tpms infill sets a ball of W₀.
    pub min_component_voxels: usize,
}

impl Default for InjectionOptions {
    fn default() -> Self {
        InjectionOptions {
            entry_mm: 5.0,
            vent_mm: 1.0,
            shaking_deg: 40.0,
            views: 128,
            sites: 3000,
            seed: 1,
            min_component_voxels: 0,
        }
    }
}

/// A hole and where it opens into the channel.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Opening {
    /// The bore.
    pub hole: Hole,
    /// Its end inside the channel, mm.
    pub inner: Vec3,
    /// The channel component it opens (its index in the labels, largest first).
    pub component: usize,
    /// The visibility of the surface region it opens on (entries; 0–1), None for vents.
    pub visibility: Option<f64>,
}

/// The entry holes, the injection orientation and the vents.
#[derive(Clone, Debug, Serialize)]
pub struct Injection {
    /// Up while injecting, unit (gravity is −up).
    pub up: Vec3,
    /// One entry per component (specks aside), largest component first.
    pub entries: Vec<Opening>,
    /// The vents.
    pub vents: Vec<Opening>,
    /// The local maxima along `up` of the injected components, mm.
    pub maxima: Vec<Vec3>,
    /// Of the entries, those bored from the nearest surface point to a component that no
    /// inward axis within a wall below the shell reaches: every component but the specks
    /// has an entry.
    pub deep_entries: usize,
    /// Specks left sealed: components under `min_component_voxels`.
    pub sealed: usize,
}

impl Injection {
    /// Every bore, entries first.
    pub fn holes(&self) -> Vec<Hole> {
        self.entries
            .iter()
            .chain(&self.vents)
            .map(|o| o.hole)
            .collect()
    }

    /// The openings, entries first.
    pub fn openings(&self) -> impl Iterator<Item = &Opening> {
        self.entries.iter().chain(&self.vents)
    }
}

/// `n` directions spread evenly over the sphere (a Fibonacci lattice).
pub fn view_directions(n: usize) -> Vec<Vec3> {
    let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
    (0..n)
        .map(|i| {
            let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let a = golden * i as f32;
            Vec3::new(r * a.cos(), r * a.sin(), z)
        })
        .collect()
}

/// The cosine-weighted share of `views` in the hemisphere of the outward normal `n` from which
/// the surface point `p` is seen (a ray from it meets no other part of the surface).
pub fn visibility(surface: &MeshBvh, p: Vec3, n: Vec3, views: &[Vec3]) -> f64 {
    let scale = surface.mesh().bounds().size().max_element().max(1.0);
    let from = p + n * (1e-4 * scale);
    let (mut seen, mut all) = (0.0f64, 0.0f64);
    for &d in views {
        let c = d.dot(n);
        if c <= 0.0 {
            continue;
        }
        all += c as f64;
        if surface.ray_hit(from, d, 0.0, f32::INFINITY).is_none() {
            seen += c as f64;
        }
    }
    if all > 0.0 { seen / all } else { 0.0 }
}

/// `count` points on the surface, uniform by area (seeded), with their triangles' outward
/// normals.
fn surface_samples(mesh: &geom::Mesh, count: usize, seed: u64) -> Vec<(Vec3, Vec3)> {
    let areas: Vec<f64> = (0..mesh.triangles.len())
        .map(|t| geom::mesh::triangle_area(mesh.corners(t)))
        .collect();
    let total: f64 = areas.iter().sum();
    if total <= 0.0 {
        return Vec::new();
    }
    let mut cum = Vec::with_capacity(areas.len());
    let mut acc = 0.0;
    for a in &areas {
        acc += a / total;
        cum.push(acc);
    }
    let mut state = seed.wrapping_mul(0x9E37_79B9_7F4A_7C15) | 1;
    let mut u = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..count)
        .map(|_| {
            let t = cum.partition_point(|&c| c < u()).min(areas.len() - 1);
            let (mut a, mut b) = (u() as f32, u() as f32);
            if a + b > 1.0 {
                (a, b) = (1.0 - a, 1.0 - b);
            }
            let [p, q, r] = mesh.corners(t);
            (p + (q - p) * a + (r - p) * b, mesh.triangle_normal(t))
        })
        .collect()
}

/// The voxel of `grid` holding `p`, if any.
pub fn voxel_of(grid: &LabelGrid, p: Vec3) -> Option<usize> {
    let c = ((p - grid.origin) / grid.h + 0.5).floor();
    let [nx, ny, nz] = grid.dims;
    if c.min_element() < 0.0 || c.x >= nx as f32 || c.y >= ny as f32 || c.z >= nz as f32 {
        return None;
    }
    Some((c.z as usize * ny + c.y as usize) * nx + c.x as usize)
}

/// The component (index, largest first) of the wet voxel at or next to `p`.
fn component_at(grid: &LabelGrid, labels: &Labels, p: Vec3) -> Option<usize> {
    let e = voxel_of(grid, p)?;
    std::iter::once(e)
        .chain(face_neighbours(e, grid.dims).into_iter().flatten())
        .map(|q| labels.label[q])
        .find(|&l| l > 0)
        .map(|l| l as usize - 1)
}

/// The channel's local maxima along `up` (see the module docs): per maximum its voxel and
/// component (index, largest first). A pocket shallower than `min_depth` mm is voxel noise.
pub fn maxima(grid: &LabelGrid, labels: &Labels, up: Vec3, min_depth: f32) -> Vec<(usize, usize)> {
    let height = |e: usize| grid.centre(e).dot(up);
    let mut order: Vec<usize> = (0..labels.label.len())
        .filter(|&e| labels.label[e] > 0)
        .collect();
    order.par_sort_by(|&a, &b| height(b).total_cmp(&height(a)).then(a.cmp(&b)));
    const NONE: u32 = u32::MAX;
    // Union-find over the voxels taken so far; each root knows its pocket's peak.
    let mut parent = vec![NONE; labels.label.len()];
    let mut peak = vec![NONE; labels.label.len()];
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    let mut out = Vec::new();
    for &v in &order {
        parent[v] = v as u32;
        let taken: Vec<usize> = face_neighbours(v, grid.dims)
            .into_iter()
            .flatten()
            .filter(|&q| parent[q] != NONE)
            .collect();
        let mut roots: Vec<u32> = taken
            .into_iter()
            .map(|q| find(&mut parent, q as u32))
            .collect();
        roots.sort_unstable();
        roots.dedup();
        if roots.is_empty() {
            peak[v] = v as u32;
            continue;
        }
        // The pocket with the highest peak (earliest in the order) survives.
        let keep = *roots
            .iter()
            .min_by(|&&a, &&b| {
                let (pa, pb) = (peak[a as usize] as usize, peak[b as usize] as usize);
                height(pb).total_cmp(&height(pa)).then(pa.cmp(&pb))
            })
            .expect("non-empty");
        for &r in &roots {
            if r == keep {
                continue;
            }
            let p = peak[r as usize] as usize;
            if height(p) - height(v) >= min_depth {
                out.push((p, labels.label[p] as usize - 1));
            }
            parent[r as usize] = keep;
        }
        parent[v] = keep;
    }
    // The survivors: each component's highest voxel.
    for &v in &order {
        if find(&mut parent, v as u32) == v as u32 {
            let p = peak[v] as usize;
            out.push((p, labels.label[p] as usize - 1));
        }
    }
    out.sort_unstable();
    out
}

/// Whether `opening` lets the air out of the maximum at `m` of component `component`: it
/// opens that component and `m` lies in its bore (within `slack` mm) or within the shaking
/// cone of half angle `cone_deg` below its inner end.
pub fn covers(
    opening: &Opening,
    m: Vec3,
    component: usize,
    up: Vec3,
    cone_deg: f32,
    slack: f32,
) -> bool {
    if opening.component != component {
        return false;
    }
    let bore = TpmsField::bore_distance(&opening.hole, m);
    if bore <= slack {
        return true;
    }
    let d = opening.inner - m;
    d.length() <= slack || d.normalize().dot(up) >= cone_deg.to_radians().cos()
}

/// The entries, the orientation and the vents of the channel `channel` (no bores yet) of the
/// part `surface`, on the labelling `grid` (its `labels`); `shell_mm` and `wall_mm` are the
/// print's.
pub fn plan(
    surface: &MeshBvh,
    channel: &TpmsField,
    grid: &LabelGrid,
    labels: &Labels,
    shell_mm: f32,
    wall_mm: f32,
    o: &InjectionOptions,
) -> Injection {
    let views = view_directions(o.views.max(8));
    let sites = surface_samples(surface.mesh(), o.sites.max(1), o.seed);
    let vis: Vec<f64> = sites
        .par_iter()
        .map(|&(p, n)| visibility(surface, p, n, &views))
        .collect();
    let r2 = o.entry_mm * o.entry_mm;
    let region: Vec<f64> = sites
        .par_iter()
        .map(|&(p, _)| {
            let (mut s, mut k) = (0.0, 0usize);
            for (q, v) in sites.iter().zip(&vis) {
                if (q.0 - p).length_squared() <= r2 {
                    s += v;
                    k += 1;
                }
            }
            s / k.max(1) as f64
        })
        .collect();
    // Where each sample's inward axis enters the channel (within a wall below the shell),
    // the bore's inner end there and the component.
    let step = 0.25 * grid.h.min(wall_mm.max(0.1));
    let reach: Vec<Option<(Vec3, usize)>> = sites
        .par_iter()
        .map(|&(p, n)| {
            let mut t = 0.0f32;
            while t <= shell_mm + wall_mm {
                let q = p - n * t;
                if channel.eval(q) < 0.0 {
                    let half = channel.distance_and_half_width(q.as_dvec3()).1 as f32;
                    let inner = p - n * (t + half);
                    return component_at(grid, labels, inner).map(|c| (inner, c));
                }
                t += step;
            }
            None
        })
        .collect();
    let injected = |c: usize| labels.voxels[c] >= o.min_component_voxels;
    let mut entries = Vec::new();
    let mut unreached = Vec::new();
    for c in 0..labels.voxels.len() {
        if !injected(c) {
            continue;
        }
        let best = (0..sites.len())
            .filter(|&i| reach[i].is_some_and(|r| r.1 == c))
            .min_by(|&a, &b| {
                region[a]
                    .total_cmp(&region[b])
                    .then(sites[a].0.z.total_cmp(&sites[b].0.z))
                    .then(a.cmp(&b))
            });
        match best {
            Some(i) => {
                let (p, n) = sites[i];
                let (inner, _) = reach[i].expect("filtered");
                entries.push(Opening {
                    hole: Hole {
                        a: p + n,
                        b: inner,
                        radius: 0.5 * o.entry_mm,
                    },
                    inner,
                    component: c,
                    visibility: Some(region[i]),
                });
            }
            None => unreached.push(c),
        }
    }
    // A component no inward axis reaches (deeper than a wall below the shell, or walled off
    // from the surface by the other components) gets its own entry: bored straight from the
    // surface point nearest to it to its voxel nearest the surface, so none is left dry.
    let mut deep_entries = 0;
    for c in unreached {
        let Some((m, s)) = (0..labels.label.len())
            .into_par_iter()
            .filter(|&v| labels.label[v] == c as u32 + 1)
            .filter_map(|v| {
                let m = grid.centre(v);
                surface.closest(m, f32::INFINITY).map(|s| (m, s, v))
            })
            .min_by(|a, b| a.1.distance.total_cmp(&b.1.distance).then(a.2.cmp(&b.2)))
            .map(|(m, s, _)| (m, s))
        else {
            continue;
        };
        let out = (s.point - m).normalize_or(Vec3::Z);
        entries.push(Opening {
            hole: Hole {
                a: s.point + out,
                b: m,
                radius: 0.5 * o.entry_mm,
            },
            inner: m,
            component: c,
            visibility: Some(visibility(surface, s.point, out, &views)),
        });
        deep_entries += 1;
    }
    // Largest component first (its entry sets the injection orientation), deep or not.
    entries.sort_by_key(|e| e.component);
    let up = match entries.first() {
        Some(e) => (e.hole.a - e.hole.b).normalize_or(Vec3::Z),
        None => Vec3::Z,
    };
    let min_depth = grid.h * 3f32.sqrt();
    let found: Vec<(usize, usize)> = maxima(grid, labels, up, min_depth)
        .into_iter()
        .filter(|&(_, c)| injected(c))
        .collect();
    let slack = grid.h * 3f32.sqrt();
    let mut uncovered: Vec<(usize, usize)> = found
        .iter()
        .copied()
        .filter(|&(v, c)| {
            !entries
                .iter()
                .any(|e| covers(e, grid.centre(v), c, up, o.shaking_deg, slack))
        })
        .collect();
    let mut vents: Vec<Opening> = Vec::new();
    let vent_at = |v: usize, c: usize| {
        let m = grid.centre(v);
        let s = surface
            .closest(m, f32::INFINITY)
            .map_or(m + up, |s| s.point);
        let dir = (s - m).normalize_or(up);
        Opening {
            hole: Hole {
                a: m,
                b: s + dir,
                radius: 0.5 * o.vent_mm,
            },
            inner: m,
            component: c,
            visibility: None,
        }
    };
    while !uncovered.is_empty() {
        let (best, _) = uncovered
            .par_iter()
            .map(|&(v, c)| {
                let vent = vent_at(v, c);
                let n = uncovered
                    .iter()
                    .filter(|&&(w, d)| covers(&vent, grid.centre(w), d, up, o.shaking_deg, slack))
                    .count();
                ((v, c), (n, grid.centre(v).dot(up), std::cmp::Reverse(v)))
            })
            .max_by(|a, b| {
                a.1.0
                    .cmp(&b.1.0)
                    .then(a.1.1.total_cmp(&b.1.1))
                    .then(a.1.2.cmp(&b.1.2))
            })
            .expect("non-empty");
        let vent = vent_at(best.0, best.1);
        uncovered.retain(|&(w, d)| !covers(&vent, grid.centre(w), d, up, o.shaking_deg, slack));
        vents.push(vent);
    }
    Injection {
        up,
        entries,
        vents,
        maxima: found.iter().map(|&(v, _)| grid.centre(v)).collect(),
        deep_entries,
        sealed: (0..labels.voxels.len()).filter(|&c| !injected(c)).count(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geom::Mesh;

    /// Two 10 mm cubes 1 mm apart: the faces that look at each other are hardly seen (only
    /// grazing rays leave the gap), the far faces are seen from their whole hemisphere.
    #[test]
    fn a_face_in_a_gap_is_less_visible_than_an_open_one() {
        let mut m = Mesh::cube(10.0);
        let mut b = Mesh::cube(10.0);
        b.positions.iter_mut().for_each(|p| p.x += 11.0);
        m.append(&b);
        let bvh = MeshBvh::new(m);
        let views = view_directions(256);
        let open = visibility(&bvh, Vec3::new(0.0, 5.0, 5.0), -Vec3::X, &views);
        let gap = visibility(&bvh, Vec3::new(10.0, 5.0, 5.0), Vec3::X, &views);
        assert!((open - 1.0).abs() < 1e-9, "{open}");
        assert!(gap < 0.1, "{gap}");
    }

    /// A U of voxels (two columns joined at the bottom, the right one 3 voxels shorter) and a
    /// lone column: the U's two tops and the lone column's top are the maxima along +z; along
    /// −z the U has one (its bottom) and so has the column.
    #[test]
    fn the_maxima_are_the_tops_of_the_pockets() {
        let dims = [5, 1, 10];
        let grid = LabelGrid {
            origin: Vec3::ZERO,
            h: 1.0,
            dims,
            inside: vec![true; 50],
        };
        let at = |i: usize, k: usize| k * 5 + i;
        let mut label = vec![0u32; 50];
        for k in 0..10 {
            label[at(0, k)] = 1;
            label[at(4, k)] = 2;
        }
        for k in 0..7 {
            label[at(2, k)] = 1;
        }
        label[at(1, 0)] = 1;
        let labels = Labels {
            label,
            voxels: vec![18, 10],
        };
        let up = maxima(&grid, &labels, Vec3::Z, 1.5);
        assert_eq!(up, vec![(at(2, 6), 0), (at(0, 9), 0), (at(4, 9), 1)]);
        let down = maxima(&grid, &labels, -Vec3::Z, 1.5);
        assert_eq!(down.len(), 2, "{down:?}");
        // A pocket's depth runs from its top down to where it meets a higher one: the short
        // column's 6 mm (it joins the tall one at the bottom), so a 6.5 mm threshold drops it.
        let deep = maxima(&grid, &labels, Vec3::Z, 6.5);
        assert_eq!(deep, vec![(at(0, 9), 0), (at(4, 9), 1)]);
    }
}
