//! The initial frame (§4.1): sites relaxed by constrained centroidal Voronoi iterations, their
//! Delaunay tetrahedralisation cut to the shape, its edges as beams at their lower radius
//! bound.
//!
//! Sites: `sites` in all, spaced h apart, h such that the interior's V/h³ and the surface's
//! A/(√3/2 · h²) (its area over a triangle cell's) make `sites`. The constrained CVT is Lloyd's iteration
//! on dense samplings: each interior site moves to the centroid of the volume samples nearest
//! to it (its Voronoi cell clipped to the shape), each surface site to the centroid of the
//! surface samples nearest to it among the surface sites (its restricted Voronoi cell on S),
//! projected back onto S. The tetrahedra whose centroid is inside S are kept, less those of
//! unsound nodes (fewer than four beams, or beams nearly in a plane: where the cut leaves a
//! node hanging, a near-mechanism that would make the uniform frame a straw man), dropped
//! until none is left; their edges are the beams, those on the kept set's boundary faces
//! between surface sites forming E_S.

use crate::delaunay::{Delaunay, DelaunayError};
use geom::bvh::MeshBvh;
use geom::glam::DVec3;
use rayon::prelude::*;

/// How the initial frame is made.
#[derive(Clone, Debug, PartialEq)]
pub struct InitialOptions {
    /// Sites (frame nodes) in all, on the surface and inside.
    pub sites: usize,
    /// Lloyd iterations of the constrained CVT.
    pub lloyd_iterations: usize,
    /// Samples per site of the dense volume and surface samplings.
    pub samples_per_site: usize,
    /// The smallest printable radius r̲, mm.
    pub r_min: f64,
    /// The slenderness ratio α of the Euler buckling bound r ≥ l/α.
    pub slenderness: f64,
    /// Seed of the samplings (same seed, same frame).
    pub seed: u64,
}

impl Default for InitialOptions {
    fn default() -> Self {
        InitialOptions {
            sites: 500,
            lloyd_iterations: 20,
            samples_per_site: 40,
            r_min: 0.4,
            slenderness: 30.0,
            seed: 1,
        }
    }
}

/// A frame inside a shape: nodes, beams and radii, with what lies on the surface.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameModel {
    /// Node positions, mm.
    pub nodes: Vec<[f64; 3]>,
    /// Whether each node is on the surface (V_S) or inside (V_I).
    pub on_surface: Vec<bool>,
    /// Beams as node pairs, lower index first.
    pub beams: Vec<[u32; 2]>,
    /// Whether each beam is on the surface (E_S) or inside (E_I).
    pub beam_on_surface: Vec<bool>,
    /// Beam radii, mm.
    pub radii: Vec<f64>,
    /// Each beam's lower radius bound η_j = max(l_j/α, r̲), mm (eq. 5).
    pub lower: Vec<f64>,
    /// The surface area a surface beam stands for: that of S whose shell thickness it sets
    /// ([`crate::shell`]), mm²; 0 for interior beams (eq. 6).
    pub area: Vec<f64>,
    /// The frame's outer faces (the kept tetrahedra's boundary), as node triples: the
    /// triangles the shell's thickness is interpolated on (§4.3).
    pub faces: Vec<[u32; 3]>,
}

/// What the relaxation did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct InitialReport {
    /// Sites on the surface.
    pub surface_sites: usize,
    /// The CVT energy (mean squared distance of a volume sample to its site, mm²) before each
    /// Lloyd iteration and after the last.
    pub energy: Vec<f64>,
    /// Tetrahedra kept (centroid inside the shape) out of all.
    pub tets_kept: usize,
    /// All the Delaunay tetrahedra.
    pub tets: usize,
    /// Nodes dropped as unsound (fewer than [`MIN_VALENCE`] beams, or beams nearly in a
    /// plane: [`MIN_SPREAD`]) with their tetrahedra, until none was left.
    pub unsound_nodes: usize,
    /// Tetrahedra dropped with them.
    pub unsound_tets: usize,
    /// The kept frame's fewest beams at a node.
    pub worst_valence: usize,
    /// The kept frame's smallest spread of beam directions at a node (see [`spread`]).
    pub worst_spread: f64,
    /// The kept tetrahedra's worst quality (see [`tet_quality`]; 1 for a regular one).
    pub worst_tet_quality: f64,
}

/// A node needs this many beams: fewer leave it hanging (a near-mechanism of the frame).
pub const MIN_VALENCE: usize = 4;

/// A node's beam directions must spread out of a plane at least this much ([`spread`]): three
/// beams in a plane and a fourth 18° out of it give about 0.1.
pub const MIN_SPREAD: f64 = 0.1;

/// The smallest eigenvalue of Σ d̂ d̂ᵀ over a node's unit beam directions d̂: 0 when they lie
/// in a plane (the node can move across it against the beams' bending alone), 4/3 for a
/// regular tetrahedron's four.
pub fn spread(directions: &[DVec3]) -> f64 {
    let mut m = nalgebra::Matrix3::<f64>::zeros();
    for d in directions {
        let u = d.normalize_or_zero();
        let v = nalgebra::Vector3::new(u.x, u.y, u.z);
        m += v * v.transpose();
    }
    m.symmetric_eigenvalues().min()
}

/// A tetrahedron's quality 6√2·V / l_rms³ (l_rms the root mean square of its six edges): 1 for
/// a regular tetrahedron, 0 for a flat one.
pub fn tet_quality(p: [DVec3; 4]) -> f64 {
    let v = ((p[1] - p[0]).cross(p[2] - p[0]).dot(p[3] - p[0]) / 6.0).abs();
    let l2 = [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
        .iter()
        .map(|&(i, j)| (p[i] - p[j]).length_squared())
        .sum::<f64>()
        / 6.0;
    if l2 > 0.0 {
        6.0 * 2f64.sqrt() * v / l2.powf(1.5)
    } else {
        0.0
    }
}

/// Per node of the tetrahedra `tets` (indices into `sites`): its distinct neighbours.
fn neighbours(sites: usize, tets: &[[u32; 4]]) -> Vec<Vec<u32>> {
    let mut at: Vec<Vec<u32>> = vec![Vec::new(); sites];
    for t in tets {
        for (i, j) in [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)] {
            at[t[i] as usize].push(t[j]);
            at[t[j] as usize].push(t[i]);
        }
    }
    for a in &mut at {
        a.sort_unstable();
        a.dedup();
    }
    at
}

/// Whether each node of `tets` is sound: at least [`MIN_VALENCE`] beams, spread at least
/// [`MIN_SPREAD`]; with the worst valence and spread of the used nodes.
fn soundness(sites: &[[f64; 3]], tets: &[[u32; 4]]) -> (Vec<bool>, usize, f64) {
    let at = neighbours(sites.len(), tets);
    let (mut valence, mut worst) = (usize::MAX, f64::INFINITY);
    let sound = at
        .iter()
        .enumerate()
        .map(|(i, n)| {
            if n.is_empty() {
                return true;
            }
            let p = DVec3::from(sites[i]);
            let dirs: Vec<DVec3> = n
                .iter()
                .map(|&j| DVec3::from(sites[j as usize]) - p)
                .collect();
            let s = spread(&dirs);
            valence = valence.min(n.len());
            worst = worst.min(s);
            n.len() >= MIN_VALENCE && s >= MIN_SPREAD
        })
        .collect();
    (sound, valence, worst)
}

/// Drops the tetrahedra of unsound nodes until every node left is sound: (nodes, tetrahedra)
/// dropped.
fn drop_unsound(sites: &[[f64; 3]], tets: &mut Vec<[u32; 4]>) -> (usize, usize) {
    let (mut nodes, before) = (0, tets.len());
    loop {
        // Nodes no tetrahedron uses count as sound.
        let (sound, _, _) = soundness(sites, tets);
        let bad = sound.iter().filter(|s| !**s).count();
        if bad == 0 {
            return (nodes, before - tets.len());
        }
        nodes += bad;
        tets.retain(|t| t.iter().all(|&v| sound[v as usize]));
    }
}

/// Why no initial frame could be made.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum InitialError {
    /// Too few sites to span the shape with both surface and interior nodes, or to make
    /// tetrahedra that fill at least half of it.
    #[error("{sites} sites cannot make a frame of this shape: give at least {min}")]
    TooFewSites {
        /// Sites asked for.
        sites: usize,
        /// The least that gives a surface and an interior.
        min: usize,
    },
    /// The shape encloses no volume.
    #[error("the shape encloses no volume")]
    NoVolume,
    /// A radius bound or the slenderness that is not a positive number.
    #[error("r_min and the slenderness must be positive numbers, got {r_min} and {slenderness}")]
    Bounds {
        /// r̲, mm.
        r_min: f64,
        /// α.
        slenderness: f64,
    },
    /// The sites are degenerate (all in a plane).
    #[error(transparent)]
    Delaunay(#[from] DelaunayError),
}

/// The crate's small deterministic generator of uniform numbers in [0, 1) (an LCG mod 2⁶⁴,
/// its top 53 bits): the samplings, the random loads and the volume estimate.
pub(crate) struct Rng(pub(crate) u64);

impl Rng {
    pub(crate) fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` points uniform in the shape (rejection in its box), `n` uniform on its surface.
fn samplings(
    bvh: &MeshBvh,
    n_vol: usize,
    n_surf: usize,
    rng: &mut Rng,
) -> (Vec<DVec3>, Vec<DVec3>) {
    let mesh = bvh.mesh();
    let b = mesh.bounds();
    let (lo, size) = (b.min.as_dvec3(), b.size().as_dvec3());
    // Draw candidates serially (deterministic), test them in parallel.
    let mut vol = Vec::with_capacity(n_vol);
    while vol.len() < n_vol {
        let batch: Vec<DVec3> = (0..n_vol.max(1024))
            .map(|_| lo + size * DVec3::new(rng.next(), rng.next(), rng.next()))
            .collect();
        let inside: Vec<bool> = batch.par_iter().map(|p| bvh.inside(p.as_vec3())).collect();
        vol.extend(
            batch
                .iter()
                .zip(inside)
                .filter(|(_, i)| *i)
                .map(|(p, _)| *p),
        );
    }
    vol.truncate(n_vol);
    // Area-weighted triangles, uniform barycentric points.
    let areas: Vec<f64> = (0..mesh.triangles.len())
        .map(|t| geom::mesh::triangle_area(mesh.corners(t)))
        .collect();
    let total: f64 = areas.iter().sum();
    let mut cdf = Vec::with_capacity(areas.len());
    let mut acc = 0.0;
    for a in &areas {
        acc += a / total;
        cdf.push(acc);
    }
    let surf = (0..n_surf)
        .map(|_| {
            let t = cdf
                .partition_point(|&c| c < rng.next())
                .min(areas.len() - 1);
            let [a, b, c] = mesh.corners(t).map(|v| v.as_dvec3());
            let (mut u, mut v) = (rng.next(), rng.next());
            if u + v > 1.0 {
                (u, v) = (1.0 - u, 1.0 - v);
            }
            a + (b - a) * u + (c - a) * v
        })
        .collect();
    (vol, surf)
}

/// Nearest-site queries on a uniform grid of cells of side `h`.
struct SiteGrid {
    lo: DVec3,
    h: f64,
    dims: [i64; 3],
    /// Site indices by cell, and where each cell's run starts.
    start: Vec<u32>,
    items: Vec<u32>,
}

impl SiteGrid {
    fn new(sites: &[DVec3], h: f64) -> SiteGrid {
        let lo = sites.iter().fold(DVec3::splat(f64::MAX), |a, &s| a.min(s)) - DVec3::splat(h);
        let hi = sites.iter().fold(DVec3::splat(f64::MIN), |a, &s| a.max(s)) + DVec3::splat(h);
        let d = ((hi - lo) / h).ceil();
        let dims = [d.x as i64, d.y as i64, d.z as i64].map(|x| x.max(1));
        let n = (dims[0] * dims[1] * dims[2]) as usize;
        let mut grid = SiteGrid {
            lo,
            h,
            dims,
            start: vec![0; n + 1],
            items: vec![0; sites.len()],
        };
        let cells: Vec<usize> = sites
            .iter()
            .map(|&s| grid.cell_index(grid.cell(s)))
            .collect();
        for &c in &cells {
            grid.start[c + 1] += 1;
        }
        for i in 0..n {
            grid.start[i + 1] += grid.start[i];
        }
        let mut fill = grid.start.clone();
        for (s, &c) in cells.iter().enumerate() {
            grid.items[fill[c] as usize] = s as u32;
            fill[c] += 1;
        }
        grid
    }

    fn cell(&self, p: DVec3) -> [i64; 3] {
        let c = ((p - self.lo) / self.h).floor();
        [c.x as i64, c.y as i64, c.z as i64]
            .iter()
            .zip(self.dims)
            .map(|(&x, d)| x.clamp(0, d - 1))
            .collect::<Vec<_>>()
            .try_into()
            .unwrap()
    }

    fn cell_index(&self, c: [i64; 3]) -> usize {
        ((c[2] * self.dims[1] + c[1]) * self.dims[0] + c[0]) as usize
    }

    /// The site nearest to p (the lowest index among equals), searching rings of cells
    /// until the ring is farther than the best found.
    fn nearest(&self, sites: &[DVec3], p: DVec3) -> u32 {
        let c = self.cell(p);
        let mut best = (f64::INFINITY, u32::MAX);
        for ring in 0i64.. {
            // Every point of ring k's cells is at least (k − 1)·h from p.
            if best.1 != u32::MAX && ((ring - 1) as f64 * self.h).powi(2) > best.0 {
                break;
            }
            if ring > self.dims.iter().copied().max().unwrap() {
                break;
            }
            for z in c[2] - ring..=c[2] + ring {
                for y in c[1] - ring..=c[1] + ring {
                    for x in c[0] - ring..=c[0] + ring {
                        let on_ring = (x - c[0]).abs() == ring
                            || (y - c[1]).abs() == ring
                            || (z - c[2]).abs() == ring;
                        let inside = x >= 0
                            && y >= 0
                            && z >= 0
                            && x < self.dims[0]
                            && y < self.dims[1]
                            && z < self.dims[2];
                        if !on_ring || !inside {
                            continue;
                        }
                        let k = self.cell_index([x, y, z]);
                        for &s in &self.items[self.start[k] as usize..self.start[k + 1] as usize] {
                            let d = (sites[s as usize] - p).length_squared();
                            if d < best.0 || (d == best.0 && s < best.1) {
                                best = (d, s);
                            }
                        }
                    }
                }
            }
        }
        best.1
    }
}

/// One Lloyd step: each site to the centroid of its samples (a site with none stays);
/// returns the energy before the step.
fn lloyd(sites: &mut [DVec3], samples: &[DVec3], h: f64) -> f64 {
    let grid = SiteGrid::new(sites, h);
    let owner: Vec<u32> = samples
        .par_iter()
        .map(|&p| grid.nearest(sites, p))
        .collect();
    let mut sum = vec![DVec3::ZERO; sites.len()];
    let mut count = vec![0usize; sites.len()];
    let mut energy = 0.0;
    for (&p, &o) in samples.iter().zip(&owner) {
        sum[o as usize] += p;
        count[o as usize] += 1;
        energy += (p - sites[o as usize]).length_squared();
    }
    for ((s, sm), &n) in sites.iter_mut().zip(&sum).zip(&count) {
        if n > 0 {
            *s = *sm / n as f64;
        }
    }
    energy / samples.len().max(1) as f64
}

/// η = max(l/α, r̲): a beam of length l's lower radius bound (eq. 5), mm.
pub(crate) fn lower_bound(l: f64, r_min: f64, slenderness: f64) -> f64 {
    (l / slenderness).max(r_min)
}

/// The sites' spacing h and how many lie on the surface: the h at which V/h³ interior sites
/// and A/(√3/2 · h²) surface sites make `sites` (bisection; both counts fall with h).
fn spacing(volume: f64, area: f64, sites: usize) -> (f64, usize) {
    let count = |h: f64| volume / h.powi(3) + area / (0.75f64.sqrt() * h * h);
    let (mut lo, mut hi) = (1e-9 * volume.cbrt(), 10.0 * volume.cbrt());
    for _ in 0..200 {
        let mid = (lo * hi).sqrt();
        if count(mid) > sites as f64 {
            lo = mid
        } else {
            hi = mid
        }
    }
    let n_surf = (area / (0.75f64.sqrt() * hi * hi)).round() as usize;
    (hi, n_surf.min(sites))
}

/// The initial frame of the shape of `bvh` (a closed mesh, mm).
pub fn initial_frame(
    bvh: &MeshBvh,
    o: &InitialOptions,
) -> Result<(FrameModel, InitialReport), InitialError> {
    if !(o.r_min > 0.0 && o.r_min.is_finite() && o.slenderness > 0.0 && o.slenderness.is_finite()) {
        return Err(InitialError::Bounds {
            r_min: o.r_min,
            slenderness: o.slenderness,
        });
    }
    let mesh = bvh.mesh();
    let volume = mesh.signed_volume();
    if volume.is_nan() || volume <= 0.0 {
        return Err(InitialError::NoVolume);
    }
    let (h, n_surf) = spacing(volume, mesh.area(), o.sites);
    // A frame needs a surface of at least a tetrahedron's four sites and an interior.
    if n_surf < 4 || n_surf >= o.sites {
        return Err(InitialError::TooFewSites {
            sites: o.sites,
            min: n_surf.max(4) + 1,
        });
    }
    let n_in = o.sites - n_surf;
    let mut rng = Rng(o.seed ^ 0x2545_F491_4F6C_DD1D);
    let per = o.samples_per_site.max(4);
    let (vol, surf) = samplings(bvh, per * o.sites, per * n_surf, &mut rng);
    // Start from samples: surface sites from the surface sampling, interior ones from the
    // volume's.
    let mut s_sites: Vec<DVec3> = surf.iter().step_by(per).copied().take(n_surf).collect();
    let mut i_sites: Vec<DVec3> = vol.iter().step_by(per).copied().take(n_in).collect();
    let mut energy = Vec::with_capacity(o.lloyd_iterations + 1);
    for _ in 0..o.lloyd_iterations {
        let mut all: Vec<DVec3> = s_sites.iter().chain(&i_sites).copied().collect();
        energy.push(lloyd(&mut all, &vol, h));
        i_sites.copy_from_slice(&all[n_surf..]);
        // Surface sites: their restricted Voronoi cells on S, then back onto S.
        lloyd(&mut s_sites, &surf, h);
        for s in &mut s_sites {
            if let Some(c) = bvh.closest(s.as_vec3(), f32::INFINITY) {
                *s = c.point.as_dvec3();
            }
        }
        // Interior sites that the step took out of the shape (a concave cell) go back to
        // their nearest sample.
        for s in &mut i_sites {
            if !bvh.inside(s.as_vec3()) {
                *s = *vol
                    .iter()
                    .min_by(|a, b| {
                        (**a - *s)
                            .length_squared()
                            .total_cmp(&(**b - *s).length_squared())
                    })
                    .unwrap();
            }
        }
    }
    // The energy the iterations ended with (the step itself is not kept).
    let mut all: Vec<DVec3> = s_sites.iter().chain(&i_sites).copied().collect();
    energy.push(lloyd(&mut all, &vol, h));
    let sites: Vec<[f64; 3]> = s_sites
        .iter()
        .chain(&i_sites)
        .map(|s| s.to_array())
        .collect();
    let d = Delaunay::new(&sites)?;
    let mut kept: Vec<[u32; 4]> = d
        .tets
        .iter()
        .filter(|t| {
            let c = t
                .iter()
                .fold(DVec3::ZERO, |a, &v| a + DVec3::from(sites[v as usize]))
                / 4.0;
            bvh.inside(c.as_vec3())
        })
        .copied()
        .collect();
    let (unsound_nodes, unsound_tets) = drop_unsound(&sites, &mut kept);
    // Too few sites cut the shape to a sliver: the frame must stand for most of it.
    let kept_volume: f64 = kept
        .iter()
        .map(|t| {
            let [a, b, c, d] = t.map(|v| DVec3::from(sites[v as usize]));
            ((b - a).cross(c - a).dot(d - a) / 6.0).abs()
        })
        .sum();
    if kept_volume < 0.5 * volume {
        return Err(InitialError::TooFewSites {
            sites: o.sites,
            min: 2 * o.sites,
        });
    }
    let (_, worst_valence, worst_spread) = soundness(&sites, &kept);
    let worst_tet_quality = kept
        .iter()
        .map(|t| tet_quality(t.map(|v| DVec3::from(sites[v as usize]))))
        .fold(f64::INFINITY, f64::min);
    let report = InitialReport {
        surface_sites: n_surf,
        energy,
        tets_kept: kept.len(),
        tets: d.tets.len(),
        unsound_nodes,
        unsound_tets,
        worst_valence,
        worst_spread,
        worst_tet_quality,
    };
    let mut m = frame_of(&sites, n_surf, &kept, o);
    m.area = crate::shell::ShellMap::new(&m, bvh).areas(&m);
    Ok((m, report))
}

/// The frame of the kept tetrahedra: their used nodes, edges, surface flags, areas and radii.
fn frame_of(
    sites: &[[f64; 3]],
    n_surf: usize,
    tets: &[[u32; 4]],
    o: &InitialOptions,
) -> FrameModel {
    use std::collections::{HashMap, HashSet};
    // Boundary faces: those of exactly one kept tetrahedron.
    let mut faces: HashMap<[u32; 3], u32> = HashMap::new();
    for t in tets {
        for f in [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]] {
            let mut k = f.map(|j| t[j]);
            k.sort_unstable();
            *faces.entry(k).or_default() += 1;
        }
    }
    let mut boundary: Vec<[u32; 3]> = faces
        .into_iter()
        .filter(|&(_, n)| n == 1)
        .map(|(k, _)| k)
        .collect();
    boundary.sort_unstable();
    // Renumber the nodes that some kept tetrahedron uses.
    let mut id = vec![u32::MAX; sites.len()];
    let mut nodes = Vec::new();
    let mut on_surface = Vec::new();
    for t in tets {
        for &v in t {
            if id[v as usize] == u32::MAX {
                id[v as usize] = nodes.len() as u32;
                nodes.push(sites[v as usize]);
                on_surface.push((v as usize) < n_surf);
            }
        }
    }
    let edge = |a: u32, b: u32| {
        let (a, b) = (id[a as usize], id[b as usize]);
        [a.min(b), a.max(b)]
    };
    let mut beams: Vec<[u32; 2]> = tets
        .iter()
        .flat_map(|t| {
            [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)].map(|(i, j)| edge(t[i], t[j]))
        })
        .collect();
    beams.sort_unstable();
    beams.dedup();
    // E_S: the edges of boundary faces between two surface sites.
    let mut on_boundary = HashSet::new();
    for f in &boundary {
        for (i, j) in [(0, 1), (0, 2), (1, 2)] {
            if (f[i] as usize) < n_surf && (f[j] as usize) < n_surf {
                on_boundary.insert(edge(f[i], f[j]));
            }
        }
    }
    let beam_on_surface: Vec<bool> = beams.iter().map(|e| on_boundary.contains(e)).collect();
    let lower: Vec<f64> = beams
        .iter()
        .map(|&[a, b]| {
            let l = (DVec3::from(nodes[a as usize]) - DVec3::from(nodes[b as usize])).length();
            lower_bound(l, o.r_min, o.slenderness)
        })
        .collect();
    let faces = boundary.iter().map(|f| f.map(|v| id[v as usize])).collect();
    FrameModel {
        nodes,
        on_surface,
        area: vec![0.0; beams.len()],
        beams,
        beam_on_surface,
        radii: lower.clone(),
        lower,
        faces,
    }
}
