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

/// An orthonormal basis of the rigid motions of the nodes (6 DOFs each, or 3 without
/// `rotations`).
pub fn rigid_basis(nodes: &[[f64; 3]], rotations: bool) -> Vec<Vec<f64>> {
    let mut basis: Vec<Vec<f64>> = Vec::new();
    for mut v in fem::eigen::rigid_modes(nodes, rotations) {
        for b in &basis {
            let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
        }
        let l = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        v.iter_mut().for_each(|x| *x /= l);
        basis.push(v);
    }
    basis
}

/// Removes the rigid motions (an orthonormal `basis`) from v.
pub fn project(basis: &[Vec<f64>], v: &mut [f64]) {
    for b in basis {
        let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
        v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
    }
}

/// The Euclidean norm.
pub fn norm(v: &[f64]) -> f64 {
    v.iter().map(|x| x * x).sum::<f64>().sqrt()
}

/// The minimum-norm displacements of frame `m` under equilibrated loads.
pub struct Solver {
    chol: SparseCholesky,
    basis: Vec<Vec<f64>>,
    n: usize,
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
            n,
        })
    }

    /// K̂⁻¹F for a load F (6 per node), made equilibrated first (its rigid part removed).
    pub fn displacement(&self, load: &[f64]) -> Vec<f64> {
        let mut f = load.to_vec();
        project(&self.basis, &mut f);
        let x = self.chol.solve(&f[6..]);
        let mut d = vec![0.0; self.n];
        d[6..].copy_from_slice(&x);
        project(&self.basis, &mut d);
        d
    }
}

/// `count` random loads of the paper's §5, seeded: a force with independent components in
/// [−½, ½) on every surface node (6 DOFs per node, moments zero), drawn in order. Not yet
/// equilibrated or scaled: [`equilibrated`] does that for the positions it is applied at.
pub fn draw_loads(m: &FrameModel, count: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut rng = crate::initial::Rng(seed ^ 0x9E37_79B9_7F4A_7C15);
    let mut rnd = move || rng.next() - 0.5;
    (0..count)
        .map(|_| {
            (0..6 * m.nodes.len())
                .map(|k| {
                    if k % 6 < 3 && m.on_surface[k / 6] {
                        rnd()
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect()
}

/// `load` with its rigid part removed (zero net force and moment, eq. 2) and scaled to
/// ‖F‖ = 10 N, for the orthonormal rigid `basis` of the DOFs it acts on.
pub fn equilibrated(basis: &[Vec<f64>], mut load: Vec<f64>) -> Vec<f64> {
    project(basis, &mut load);
    let scale = 10.0 / norm(&load);
    load.iter_mut().for_each(|x| *x *= scale);
    load
}

/// Frame deformations under random loads, with the load that deformed it most.
#[derive(Clone, Debug, PartialEq)]
pub struct LoadResponse {
    /// Mean, max and worst case.
    pub deformations: Deformations,
    /// The index (in [`draw_loads`] order) of the load with the largest ‖D‖.
    pub worst_load: usize,
}

/// Mean and max ‖D‖ over `loads` (as [`draw_loads`] gives, 10 N each once equilibrated),
/// and the worst case from λ*_min.
pub fn random_loads(
    m: &FrameModel,
    material: BeamMaterial,
    lambda_min: f64,
    loads: &[Vec<f64>],
) -> Result<LoadResponse, StiffnessError> {
    let s = Solver::new(m, material)?;
    // Solved in parallel, summed in order.
    let norms: Vec<f64> = loads
        .par_iter()
        .map(|load| norm(&s.displacement(&equilibrated(&s.basis, load.clone()))))
        .collect();
    let sum: f64 = norms.iter().sum();
    let (worst_load, max) = norms
        .iter()
        .copied()
        .enumerate()
        .fold((0, 0.0f64), |a, (k, d)| if d > a.1 { (k, d) } else { a });
    Ok(LoadResponse {
        deformations: Deformations {
            mean_deformation_mm: sum / loads.len().max(1) as f64,
            max_deformation_mm: max,
            worst_case_deformation_mm: 10.0 / lambda_min,
        },
        worst_load,
    })
}

/// `loads` drawn on frame `from`'s surface nodes moved onto frame `to`'s: each force to the
/// nearest surface node of `to` (forces meeting at a node add up), so two frames of one part
/// (the initial and the cleaned-up one) carry the same loads.
pub fn transfer(loads: &[Vec<f64>], from: &FrameModel, to: &FrameModel) -> Vec<Vec<f64>> {
    let targets: Vec<usize> = (0..to.nodes.len()).filter(|&i| to.on_surface[i]).collect();
    let d2 = |a: [f64; 3], b: [f64; 3]| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f64>();
    let map: Vec<(usize, usize)> = (0..from.nodes.len())
        .filter(|&i| from.on_surface[i])
        .map(|i| {
            let j = targets
                .iter()
                .copied()
                .min_by(|&a, &b| {
                    d2(to.nodes[a], from.nodes[i]).total_cmp(&d2(to.nodes[b], from.nodes[i]))
                })
                .expect("a frame has surface nodes");
            (i, j)
        })
        .collect();
    loads
        .iter()
        .map(|l| {
            let mut out = vec![0.0; 6 * to.nodes.len()];
            for &(i, j) in &map {
                for a in 0..3 {
                    out[6 * j + a] += l[6 * i + a];
                }
            }
            out
        })
        .collect()
}

/// Fig. 3–4: the frames `frames` side by side under one load each (the same load moved onto
/// each, see [`transfer`]), beams coloured by the displacement of their nodes on one scale,
/// with a colour bar; and that scale's top, mm.
pub fn picture(
    frames: &[(&FrameModel, &[f64])],
    material: BeamMaterial,
) -> Result<(geom::render::Image, f64), StiffnessError> {
    use geom::glam::Vec3;
    use geom::render::{Image, View, colour_bar, colour_segments};
    let mut fields = Vec::new();
    for &(m, load) in frames {
        let s = Solver::new(m, material)?;
        let d = s.displacement(&equilibrated(&s.basis, load.to_vec()));
        let node: Vec<f32> = (0..m.nodes.len())
            .map(|i| norm(&d[6 * i..6 * i + 3]) as f32)
            .collect();
        fields.push(node);
    }
    let top = fields.iter().flatten().copied().fold(0.0f32, f32::max);
    let mut parts: Vec<Image> = frames
        .iter()
        .zip(&fields)
        .map(|(&(m, _), d)| {
            let v = |i: u32| {
                let p = m.nodes[i as usize];
                Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32)
            };
            let segments: Vec<[Vec3; 2]> = m.beams.iter().map(|e| e.map(v)).collect();
            let values: Vec<[f32; 2]> = m.beams.iter().map(|e| e.map(|i| d[i as usize])).collect();
            colour_segments(&segments, &values, [0.0, top], View::FRONT, 400, 3.0)
        })
        .collect();
    parts.push(colour_bar(40, 400));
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
