//! The topology clean-up after Algorithm 1 (§4.2): node pairs joined by an interior strut
//! shorter than the minimum length are merged, and interior struts left at their lower radius
//! bound that carry little of the eigen-mode's energy are dropped, lightest first, while the
//! frame stays connected and λ*_min does not fall by more than its tolerance (the paper's
//! sparse optimisation drops them too; a strut's removal changes the mode, so the tolerance
//! is wider than Algorithm 1's ε).

use crate::initial::FrameModel;
use crate::stiffness::{StiffnessError, smallest_mode};
use fem::beam::BeamMaterial;
use geom::bvh::MeshBvh;
use geom::glam::DVec3;

/// What the clean-up did.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct Cleanup {
    /// Node pairs merged.
    pub merged: usize,
    /// Thin struts dropped.
    pub dropped: usize,
    /// λ*_min before, N/mm.
    pub lambda_before: f64,
    /// λ*_min after, N/mm.
    pub lambda_after: f64,
}

/// How the clean-up decides.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CleanupOptions {
    /// Interior struts shorter than this are collapsed, mm.
    pub min_length: f64,
    /// λ*_min may fall by at most this fraction of itself (e.g. 0.01).
    pub eps: f64,
    /// The lower radius bound r̲ and slenderness α of eq. 5.
    pub r_min: f64,
    /// See `r_min`.
    pub slenderness: f64,
    /// Test points per interior strut for the shape barrier.
    pub test_points: usize,
}

fn p(m: &FrameModel, i: u32) -> DVec3 {
    DVec3::from(m.nodes[i as usize])
}

/// Is the frame one piece?
fn connected(n: usize, beams: &[[u32; 2]]) -> bool {
    let mut at: Vec<Vec<u32>> = vec![Vec::new(); n];
    for &[a, b] in beams {
        at[a as usize].push(b);
        at[b as usize].push(a);
    }
    let mut seen = vec![false; n];
    let mut stack = vec![0u32];
    seen[0] = true;
    while let Some(v) = stack.pop() {
        for &w in &at[v as usize] {
            if !seen[w as usize] {
                seen[w as usize] = true;
                stack.push(w);
            }
        }
    }
    seen.iter().all(|&s| s)
}

/// The frame without the beams `drop` flags and with node `from` merged into `into` (at
/// `at`), nodes renumbered; duplicate beams keep the larger radius.
fn rebuild(m: &FrameModel, merge: Option<(u32, u32, DVec3)>, drop: &[bool]) -> FrameModel {
    let n = m.nodes.len();
    let mut map: Vec<u32> = (0..n as u32).collect();
    let mut nodes = m.nodes.clone();
    if let Some((from, into, at)) = merge {
        map[from as usize] = into;
        nodes[into as usize] = at.to_array();
    }
    // Renumber the surviving nodes.
    let mut id = vec![u32::MAX; n];
    let mut out = FrameModel {
        nodes: Vec::new(),
        on_surface: Vec::new(),
        beams: Vec::new(),
        beam_on_surface: Vec::new(),
        radii: Vec::new(),
        lower: Vec::new(),
        area: Vec::new(),
        faces: Vec::new(),
    };
    for i in 0..n {
        if map[i] == i as u32 {
            id[i] = out.nodes.len() as u32;
            out.nodes.push(nodes[i]);
            out.on_surface.push(m.on_surface[i]);
        }
    }
    let to = |v: u32| id[map[v as usize] as usize];
    let mut beams: Vec<([u32; 2], usize)> = Vec::new();
    for (j, &[a, b]) in m.beams.iter().enumerate() {
        let (a, b) = (to(a), to(b));
        if a != b && !drop[j] {
            beams.push(([a.min(b), a.max(b)], j));
        }
    }
    beams.sort_unstable_by(|x, y| x.0.cmp(&y.0).then(m.radii[y.1].total_cmp(&m.radii[x.1])));
    beams.dedup_by(|x, y| x.0 == y.0);
    for (e, j) in beams {
        out.beams.push(e);
        out.beam_on_surface.push(m.beam_on_surface[j]);
        out.radii.push(m.radii[j]);
        out.lower.push(m.lower[j]);
        out.area.push(m.area[j]);
    }
    // A merge collapses the faces it shared between its two nodes: they are dropped.
    out.faces = m
        .faces
        .iter()
        .map(|f| f.map(to))
        .filter(|f| f[0] != f[1] && f[1] != f[2] && f[0] != f[2])
        .collect();
    out
}

/// The eigen-mode's energy in each beam, ũ_jᵀ K_j ũ_j.
fn beam_energy(m: &FrameModel, material: BeamMaterial, u: &[f64]) -> Vec<f64> {
    (0..m.beams.len())
        .map(|j| {
            let [a, b] = m.beams[j];
            let k = fem::beam::stiffness(
                material,
                m.nodes[a as usize],
                m.nodes[b as usize],
                crate::stiffness::section_radius(m, j),
            );
            let dof = |x: usize| {
                if x < 6 {
                    6 * a as usize + x
                } else {
                    6 * b as usize + x - 6
                }
            };
            (0..12)
                .map(|x| u[dof(x)] * (0..12).map(|y| k[x][y] * u[dof(y)]).sum::<f64>())
                .sum()
        })
        .collect()
}

/// Cleans the frame `m` (see the module's doc).
pub fn clean(
    bvh: &MeshBvh,
    mut m: FrameModel,
    material: BeamMaterial,
    o: &CleanupOptions,
) -> Result<(FrameModel, Cleanup), StiffnessError> {
    let (lambda_before, _) = smallest_mode(&m, material)?;
    let floor = lambda_before * (1.0 - o.eps);
    let inside = |m: &FrameModel, j: usize| {
        let [a, b] = m.beams[j].map(|v| p(m, v));
        (1..=o.test_points).all(|s| {
            let t = s as f64 / (o.test_points + 1) as f64;
            bvh.inside((a + (b - a) * t).as_vec3())
        })
    };
    // Merges, shortest strut first, one at a time.
    let mut merged = 0;
    loop {
        let short = (0..m.beams.len())
            .filter(|&j| !m.beam_on_surface[j])
            .map(|j| {
                let [a, b] = m.beams[j];
                (j, (p(&m, a) - p(&m, b)).length())
            })
            .filter(|&(j, l)| {
                let [a, b] = m.beams[j];
                l < o.min_length && !(m.on_surface[a as usize] && m.on_surface[b as usize])
            })
            .min_by(|x, y| x.1.total_cmp(&y.1));
        let Some((j, _)) = short else { break };
        let [a, b] = m.beams[j];
        // A surface node stays; two interior nodes meet halfway.
        let (from, into, at) = match (m.on_surface[a as usize], m.on_surface[b as usize]) {
            (true, _) => (b, a, p(&m, a)),
            (_, true) => (a, b, p(&m, b)),
            _ => (b, a, 0.5 * (p(&m, a) + p(&m, b))),
        };
        let mut trial = rebuild(&m, Some((from, into, at)), &vec![false; m.beams.len()]);
        // The merged node's struts changed length: their bounds follow.
        for k in 0..trial.beams.len() {
            let [x, y] = trial.beams[k];
            let l = (p(&trial, x) - p(&trial, y)).length();
            trial.lower[k] = crate::initial::lower_bound(l, o.r_min, o.slenderness);
            trial.radii[k] = trial.radii[k].max(trial.lower[k]);
        }
        let ok = (0..trial.beams.len()).all(|k| trial.beam_on_surface[k] || inside(&trial, k))
            && connected(trial.nodes.len(), &trial.beams)
            && smallest_mode(&trial, material).is_ok_and(|(l, _)| l >= floor);
        if !ok {
            break;
        }
        m = trial;
        merged += 1;
    }
    // Drops: interior struts at their lower bound carrying under 0.1 % of the mode's energy,
    // least first.
    let (_, u) = smallest_mode(&m, material)?;
    let energy = beam_energy(&m, material, &u);
    let total: f64 = energy.iter().sum();
    let mut thin: Vec<usize> = (0..m.beams.len())
        .filter(|&j| !m.beam_on_surface[j] && m.radii[j] <= m.lower[j] * (1.0 + 1e-9))
        .filter(|&j| energy[j] < 1e-3 * total)
        .collect();
    thin.sort_by(|&x, &y| energy[x].total_cmp(&energy[y]).then(x.cmp(&y)));
    // The longest prefix of them whose removal keeps the frame connected and λ*_min above
    // the floor (bisection: removing more takes more away).
    let with = |k: usize| {
        let mut drop = vec![false; m.beams.len()];
        for &j in &thin[..k] {
            drop[j] = true;
        }
        drop
    };
    let holds = |k: usize| {
        let t = rebuild(&m, None, &with(k));
        connected(t.nodes.len(), &t.beams)
            && smallest_mode(&t, material).is_ok_and(|(l, _)| l >= floor)
    };
    let (mut lo, mut hi) = (0, thin.len());
    if holds(hi) {
        lo = hi;
    } else {
        while hi - lo > 1 {
            let mid = (lo + hi) / 2;
            if holds(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
    }
    let (drop, dropped) = (with(lo), lo);
    let mut m = rebuild(&m, None, &drop);
    // Merges may have changed the outer faces: the areas the surface beams stand for follow.
    m.area = crate::shell::ShellMap::new(&m, bvh).areas(&m);
    let (lambda_after, _) = smallest_mode(&m, material)?;
    Ok((
        m,
        Cleanup {
            merged,
            dropped,
            lambda_before,
            lambda_after,
        },
    ))
}
