//! The paper's evaluation (§5, Table 1): the deformation of a frame under random load
//! distributions of 10 N on its surface nodes with zero net force and moment (eq. 2), and the
//! worst case 10 N / λ*_min along the eigen-mode.
//!
//! An equilibrated load needs no reaction: the frame is solved with one node clamped (one
//! factorisation for every load) and the rigid motions projected out of the displacement,
//! which gives the minimum-norm solution K̂⁻¹F of §3.3.

use crate::initial::FrameModel;
use crate::stiffness::{StiffnessError, beams};
use fem::beam::BeamMaterial;
use fem::eigen::{project_out, rigid_basis};
use fem::sparse::SparseCholesky;
use rayon::prelude::*;
use serde::Serialize;

/// Deformations under random loads, mm.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Deformations {
    /// Mean ‖D‖ over the loads.
    pub mean_deformation_mm: f64,
    /// Largest ‖D‖ over the loads.
    pub max_deformation_mm: f64,
    /// 10 N / λ*_min: the largest ‖D‖ any equilibrated load of 10 N can give.
    pub worst_case_deformation_mm: f64,
}

/// The Euclidean norm.
pub fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The minimum-norm displacements of frame `m` under equilibrated loads.
pub struct Solver {
    chol: SparseCholesky,
    basis: Vec<Vec<f64>>,
}

impl Solver {
    /// Factors the frame's stiffness with node 0 clamped.
    pub fn new(m: &FrameModel, material: BeamMaterial) -> Result<Solver, StiffnessError> {
        let k = beams(m, material).stiffness()?;
        let n = k.rows();
        // Free DOFs: all but node 0's six, renumbered from 0.
        let lower: Vec<(usize, usize, f64)> = k
            .iter()
            .filter(|&(_, (r, c))| r >= 6 && c >= 6 && c <= r)
            .map(|(v, (r, c))| (r - 6, c - 6, *v))
            .collect();
        let chol = SparseCholesky::new(n - 6, &lower)
            .map_err(|_| StiffnessError::Frame(fem::beam::FrameError::Singular))?;
        Ok(Solver {
            chol,
            basis: rigid_basis(&m.nodes, true),
        })
    }

    /// K̂⁻¹F for a load F (6 per node), made equilibrated first (its rigid part removed).
    pub fn displacement(&self, load: &[f64]) -> Vec<f64> {
        self.displacements(std::slice::from_ref(&load.to_vec()))
            .pop()
            .expect("one load")
    }

    /// [`Self::displacement`] for a block of loads at once (one pass over the factor).
    pub fn displacements(&self, loads: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let rhs: Vec<Vec<f64>> = loads
            .iter()
            .map(|l| {
                let mut f = l.clone();
                project_out(&mut f, &self.basis);
                f.split_off(6)
            })
            .collect();
        self.chol
            .solve_columns(&rhs)
            .into_iter()
            .map(|x| {
                let mut d = vec![0.0; 6];
                d.extend(x);
                project_out(&mut d, &self.basis);
                d
            })
            .collect()
    }
}

/// The paper's random loads (§5): load k puts on every loaded point (the surface nodes of
/// the frame they were drawn for) a force with independent components in [−½, ½), from a
/// generator seeded by (seed, k), so any load is made on demand and none is stored. Not yet
/// equilibrated or scaled: [`RandomLoads::on_frame`] does that where they are applied.
#[derive(Clone, Debug, PartialEq)]
pub struct RandomLoads {
    /// How many loads.
    pub count: usize,
    /// The loaded points, mm.
    pub points: Vec<[f64; 3]>,
    seed: u64,
}

impl RandomLoads {
    /// `count` loads on the surface nodes of `m`.
    pub fn new(m: &FrameModel, count: usize, seed: u64) -> RandomLoads {
        RandomLoads {
            count,
            points: (0..m.nodes.len())
                .filter(|&i| m.on_surface[i])
                .map(|i| m.nodes[i])
                .collect(),
            seed,
        }
    }

    /// Load k: one force per point, N.
    pub fn forces(&self, k: usize) -> Vec<[f64; 3]> {
        // SplitMix64 of (seed, k): independent streams for neighbouring k.
        let mut z = (self.seed ^ 0x9E37_79B9_7F4A_7C15)
            .wrapping_add((k as u64 + 1).wrapping_mul(0xBF58_476D_1CE4_E5B9));
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        let mut rng = crate::initial::Rng(z ^ (z >> 31));
        (0..self.points.len())
            .map(|_| std::array::from_fn(|_| rng.next() - 0.5))
            .collect()
    }

    /// For each point, the surface node of frame `m` nearest to it: where its force acts on
    /// `m` (forces meeting at a node add up), so two frames of one part (the initial and the
    /// cleaned-up one) carry the same loads.
    pub fn targets(&self, m: &FrameModel) -> Vec<usize> {
        let surface: Vec<usize> = (0..m.nodes.len()).filter(|&i| m.on_surface[i]).collect();
        let d2 = |a: [f64; 3], b: [f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>();
        self.points
            .par_iter()
            .map(|&p| {
                surface
                    .iter()
                    .copied()
                    .min_by(|&a, &b| d2(m.nodes[a], p).total_cmp(&d2(m.nodes[b], p)))
                    .expect("a frame has surface nodes")
            })
            .collect()
    }

    /// Load k on frame `m` as a load vector (6 DOFs per node), through `targets`,
    /// equilibrated as eq. 2 asks: the forces summed per target node, their net force and
    /// moment removed within those nodes' translations alone (no correction on interior
    /// nodes or rotations), then scaled to ‖F‖ = 10 N.
    pub fn on_frame(&self, k: usize, m: &FrameModel, targets: &[usize]) -> Vec<f64> {
        let mut nodes = targets.to_vec();
        nodes.sort_unstable();
        nodes.dedup();
        let slot = |j: usize| nodes.binary_search(&j).expect("a target");
        let mut f = vec![0.0; 3 * nodes.len()];
        for (force, &j) in self.forces(k).iter().zip(targets) {
            for a in 0..3 {
                f[3 * slot(j) + a] += force[a];
            }
        }
        let at: Vec<[f64; 3]> = nodes.iter().map(|&j| m.nodes[j]).collect();
        project_out(&mut f, &rigid_basis(&at, false));
        let scale = 10.0 / norm(&f);
        let mut out = vec![0.0; 6 * m.nodes.len()];
        for (i, &j) in nodes.iter().enumerate() {
            for a in 0..3 {
                out[6 * j + a] = scale * f[3 * i + a];
            }
        }
        out
    }
}

/// Frame deformations under random loads, with the load that deformed it most.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadResponse {
    /// Mean, max and worst case.
    pub deformations: Deformations,
    /// The index of the load with the largest ‖D‖.
    pub worst_load: usize,
}

/// Mean and max ‖D‖ of frame `m` under `loads` (10 N each once equilibrated), and the worst
/// case from λ*_min.
pub fn random_loads(
    m: &FrameModel,
    material: BeamMaterial,
    lambda_min: f64,
    loads: &RandomLoads,
) -> Result<LoadResponse, StiffnessError> {
    let s = Solver::new(m, material)?;
    let targets = loads.targets(m);
    // Solved in blocks, in parallel, summed in order.
    let index: Vec<usize> = (0..loads.count).collect();
    let norms: Vec<f64> = index
        .par_chunks(32)
        .flat_map_iter(|block| {
            let f: Vec<Vec<f64>> = block
                .iter()
                .map(|&k| loads.on_frame(k, m, &targets))
                .collect();
            s.displacements(&f).into_iter().map(|d| norm(&d))
        })
        .collect();
    let sum: f64 = norms.iter().sum();
    let (worst_load, max) = norms
        .iter()
        .copied()
        .enumerate()
        .fold((0, 0.0f64), |a, (k, d)| if d > a.1 { (k, d) } else { a });
    Ok(LoadResponse {
        deformations: Deformations {
            mean_deformation_mm: sum / loads.count.max(1) as f64,
            max_deformation_mm: max,
            worst_case_deformation_mm: 10.0 / lambda_min,
        },
        worst_load,
    })
}

/// Fig. 3–4: frames side by side, each under one of `loads` (by index) and titled, beams
/// coloured by the displacement of their nodes on one scale, with a colour bar numbered in
/// mm; and that scale's top, mm.
pub fn picture(
    frames: &[(&FrameModel, usize, &str)],
    loads: &RandomLoads,
    material: BeamMaterial,
) -> Result<(geom::render::Image, f64), StiffnessError> {
    use geom::glam::Vec3;
    use geom::render::{Image, View, colour_bar, colour_segments};
    let mut fields = Vec::new();
    for &(m, k, _) in frames {
        let s = Solver::new(m, material)?;
        let load = loads.on_frame(k, m, &loads.targets(m));
        let d = s.displacement(&load);
        let node: Vec<f32> = (0..m.nodes.len())
            .map(|i| norm(&d[6 * i..6 * i + 3]) as f32)
            .collect();
        fields.push(node);
    }
    let top = fields.iter().flatten().copied().fold(0.0f32, f32::max);
    let mut parts: Vec<Image> = frames
        .iter()
        .zip(&fields)
        .map(|(&(m, _, title), d)| {
            let v = |i: u32| {
                let p = m.nodes[i as usize];
                Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32)
            };
            let segments: Vec<[Vec3; 2]> = m.beams.iter().map(|e| e.map(v)).collect();
            let values: Vec<[f32; 2]> = m.beams.iter().map(|e| e.map(|i| d[i as usize])).collect();
            colour_segments(&segments, &values, [0.0, top], View::FRONT, 400, 3.0).titled(title)
        })
        .collect();
    parts.push(colour_bar(400, [0.0, top as f64], "mm").titled("DISPLACEMENT"));
    Ok((Image::beside(&parts, [255; 4]), top as f64))
}

/// The frame `m` with every radius equal, of volume `volume` (eq. 6): the paper's uniform
/// control frame (bisection on the radius).
pub fn uniform_of_volume(m: &FrameModel, volume: f64) -> FrameModel {
    let mut u = m.clone();
    let (mut lo, mut hi) = (1e-6, 1.0);
    let set = |u: &mut FrameModel, r: f64| {
        u.radii.iter_mut().for_each(|x| *x = r);
        crate::optimize::volume(u)
    };
    while set(&mut u, hi) < volume && hi < 1e6 {
        hi *= 2.0;
    }
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if set(&mut u, mid) > volume {
            hi = mid;
        } else {
            lo = mid;
        }
    }
    set(&mut u, lo);
    u
}
