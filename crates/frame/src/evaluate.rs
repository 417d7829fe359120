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

/// An orthonormal basis of the rigid motions of the nodes (6 DOFs each).
fn rigid_basis(nodes: &[[f64; 3]]) -> Vec<Vec<f64>> {
    let mut basis: Vec<Vec<f64>> = Vec::new();
    for mut v in fem::eigen::rigid_modes(nodes, true) {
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

/// Removes the rigid motions from v.
fn project(basis: &[Vec<f64>], v: &mut [f64]) {
    for b in basis {
        let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
        v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
    }
}

fn norm(v: &[f64]) -> f64 {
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
            basis: rigid_basis(&m.nodes),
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

/// Mean and max ‖D‖ over `count` random loads of 10 N in all (forces on the surface nodes,
/// equilibrated), and the worst case from λ*_min; seeded.
pub fn random_loads(
    m: &FrameModel,
    material: BeamMaterial,
    lambda_min: f64,
    count: usize,
    seed: u64,
) -> Result<Deformations, StiffnessError> {
    let s = Solver::new(m, material)?;
    let mut rng = crate::initial::Rng(seed ^ 0x9E37_79B9_7F4A_7C15);
    let mut rnd = move || rng.next() - 0.5;
    // The loads drawn in order (seeded), solved in parallel, summed in order.
    let loads: Vec<Vec<f64>> = (0..count)
        .map(|_| {
            (0..s.n)
                .map(|k| {
                    if k % 6 < 3 && m.on_surface[k / 6] {
                        rnd()
                    } else {
                        0.0
                    }
                })
                .collect()
        })
        .collect();
    let norms: Vec<f64> = loads
        .into_par_iter()
        .map(|mut load| {
            project(&s.basis, &mut load);
            let scale = 10.0 / norm(&load);
            load.iter_mut().for_each(|x| *x *= scale);
            norm(&s.displacement(&load))
        })
        .collect();
    let sum: f64 = norms.iter().sum();
    let max = norms.iter().copied().fold(0.0f64, f64::max);
    Ok(Deformations {
        mean_deformation_mm: sum / count.max(1) as f64,
        max_deformation_mm: max,
        worst_case_deformation_mm: 10.0 / lambda_min,
    })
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
