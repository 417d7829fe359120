//! 3-D beams of circular section (Euler–Bernoulli, or Timoshenko with
//! [`BeamMaterial::isotropic_timoshenko`]): the 12×12 element stiffness in global
//! coordinates, its analytic derivatives with respect to the radius and the end positions,
//! frames assembled with sprs, and static solves.
//!
//! DOFs per node: (ux, uy, uz, θx, θy, θz). Section: A = πr², I = πr⁴/4, J = πr⁴/2. With
//! I_y = I_z the element is invariant under rotation about its axis, so it can be written with
//! the axis e₁ alone: the blocks are combinations of e₁e₁ᵀ (axial, torsion), P = 1 − e₁e₁ᵀ
//! (bending) and the cross matrix \[e₁\]× (bending coupling). That makes the position
//! derivatives exact and simple: dL = e₁·d, de₁ = P d / L.

use rayon::prelude::*;

type M3 = [[f64; 3]; 3];
/// A 12×12 element matrix, row-major.
pub type Mat12 = [[f64; 12]; 12];

/// Beam material: Young's modulus and shear modulus, MPa, and the section's shear
/// correction factor κ for Timoshenko beams (`None`: Euler–Bernoulli).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BeamMaterial {
    /// Young's modulus, MPa.
    pub e: f64,
    /// Shear modulus, MPa.
    pub g: f64,
    /// The shear correction factor κ of Timoshenko beams; `None`: Euler–Bernoulli.
    pub timoshenko: Option<f64>,
}

impl BeamMaterial {
    /// Euler–Bernoulli beams of an isotropic material.
    pub fn isotropic(e: f64, nu: f64) -> BeamMaterial {
        BeamMaterial {
            e,
            g: e / (2.0 * (1.0 + nu)),
            timoshenko: None,
        }
    }

    /// Timoshenko beams of an isotropic material, with the circular section's shear
    /// correction κ = 6(1 + ν)/(7 + 6ν).
    pub fn isotropic_timoshenko(e: f64, nu: f64) -> BeamMaterial {
        BeamMaterial {
            timoshenko: Some(6.0 * (1.0 + nu) / (7.0 + 6.0 * nu)),
            ..BeamMaterial::isotropic(e, nu)
        }
    }
}

/// The six stiffness coefficients (EA/L, GJ/L, 12EI/L³, 6EI/L², 4EI/L, 2EI/L, the last four
/// with the Timoshenko factors 1/(1+Φ), 1/(1+Φ), (4+Φ)/(4(1+Φ)), (2−Φ)/(2(1+Φ)) where
/// Φ = 12EI/(κGAL²) = 3Er²/(κGL²)) and their derivatives with respect to L and r.
fn coefficients(m: BeamMaterial, l: f64, r: f64) -> ([f64; 6], [f64; 6], [f64; 6]) {
    use std::f64::consts::PI;
    let (a, i, j) = (PI * r * r, PI * r.powi(4) / 4.0, PI * r.powi(4) / 2.0);
    let (da, di, dj) = (2.0 * PI * r, PI * r.powi(3), 2.0 * PI * r.powi(3));
    // Euler–Bernoulli parts b and their derivatives.
    let b = [
        m.e * a / l,
        m.g * j / l,
        12.0 * m.e * i / l.powi(3),
        6.0 * m.e * i / l.powi(2),
        4.0 * m.e * i / l,
        2.0 * m.e * i / l,
    ];
    let bl = [
        -b[0] / l,
        -b[1] / l,
        -3.0 * b[2] / l,
        -2.0 * b[3] / l,
        -b[4] / l,
        -b[5] / l,
    ];
    let br = [
        m.e * da / l,
        m.g * dj / l,
        12.0 * m.e * di / l.powi(3),
        6.0 * m.e * di / l.powi(2),
        4.0 * m.e * di / l,
        2.0 * m.e * di / l,
    ];
    let phi = m
        .timoshenko
        .map_or(0.0, |k| 3.0 * m.e * r * r / (k * m.g * l * l));
    let d = 1.0 + phi;
    // Shear factors g(Φ) and g'(Φ); Φ_r = 2Φ/r, Φ_L = −2Φ/L.
    let g = [
        1.0,
        1.0,
        1.0 / d,
        1.0 / d,
        (4.0 + phi) / (4.0 * d),
        (2.0 - phi) / (2.0 * d),
    ];
    let gp = [
        0.0,
        0.0,
        -1.0 / (d * d),
        -1.0 / (d * d),
        -3.0 / (4.0 * d * d),
        -3.0 / (2.0 * d * d),
    ];
    let c = std::array::from_fn(|k| b[k] * g[k]);
    let dl = std::array::from_fn(|k| bl[k] * g[k] + b[k] * gp[k] * (-2.0 * phi / l));
    let dr = std::array::from_fn(|k| br[k] * g[k] + b[k] * gp[k] * (2.0 * phi / r));
    (c, dl, dr)
}

/// The element matrix from coefficients and the three direction matrices; linear in each.
fn assemble(c: &[f64; 6], axial: &M3, bend: &M3, cross: &M3) -> Mat12 {
    let mut k = [[0.0; 12]; 12];
    let mut put = |bi: usize, bj: usize, s: f64, m: &M3, transpose: bool| {
        for r in 0..3 {
            for q in 0..3 {
                k[3 * bi + r][3 * bj + q] += s * if transpose { m[q][r] } else { m[r][q] };
            }
        }
    };
    // Blocks: 0 = u₁, 1 = θ₁, 2 = u₂, 3 = θ₂.
    for (a, b, s) in [(0, 0, 1.0), (0, 2, -1.0), (2, 0, -1.0), (2, 2, 1.0)] {
        put(a, b, s * c[0], axial, false);
        put(a, b, s * c[2], bend, false);
    }
    for (a, b, s) in [(1, 1, 1.0), (1, 3, -1.0), (3, 1, -1.0), (3, 3, 1.0)] {
        put(a, b, s * c[1], axial, false);
    }
    put(1, 1, c[4], bend, false);
    put(3, 3, c[4], bend, false);
    put(1, 3, c[5], bend, false);
    put(3, 1, c[5], bend, false);
    // Force on u_a from θ_b: ±c₃ [e₁]×ᵀ (+ at node 1, − at node 2), and its transpose.
    for (a, b, s) in [(0, 1, 1.0), (0, 3, 1.0), (2, 1, -1.0), (2, 3, -1.0)] {
        put(a, b, s * c[3], cross, true);
        put(b, a, s * c[3], cross, false);
    }
    k
}

fn outer(a: [f64; 3], b: [f64; 3]) -> M3 {
    std::array::from_fn(|r| std::array::from_fn(|q| a[r] * b[q]))
}
fn cross_matrix(a: [f64; 3]) -> M3 {
    [[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]]
}
fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
fn dot3(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

fn axis(p1: [f64; 3], p2: [f64; 3]) -> ([f64; 3], f64) {
    let d = sub(p2, p1);
    let l = dot3(d, d).sqrt();
    (d.map(|x| x / l), l)
}

/// The direction matrices of axis e₁: e₁e₁ᵀ, 1 − e₁e₁ᵀ and [e₁]×.
fn pieces(e1: [f64; 3]) -> (M3, M3, M3) {
    let ax = outer(e1, e1);
    let bend = std::array::from_fn(|i| std::array::from_fn(|j| (i == j) as u8 as f64 - ax[i][j]));
    (ax, bend, cross_matrix(e1))
}

/// Global stiffness (in N, mm, rad) of the beam p1–p2 of radius r, positions and r in mm.
pub fn stiffness(m: BeamMaterial, p1: [f64; 3], p2: [f64; 3], r: f64) -> Mat12 {
    let (e1, l) = axis(p1, p2);
    let (ax, bend, cross) = pieces(e1);
    assemble(&coefficients(m, l, r).0, &ax, &bend, &cross)
}

/// ∂K/∂r of [`stiffness`], per mm.
pub fn d_stiffness_d_radius(m: BeamMaterial, p1: [f64; 3], p2: [f64; 3], r: f64) -> Mat12 {
    let (e1, l) = axis(p1, p2);
    let (ax, bend, cross) = pieces(e1);
    assemble(&coefficients(m, l, r).2, &ax, &bend, &cross)
}

/// The derivative of [`stiffness`] as one end moves along `d` (mm; the directional
/// derivative ∂K/∂p · d): `end` 0 moves p1, 1 moves p2.
pub fn d_stiffness_d_position(
    m: BeamMaterial,
    p1: [f64; 3],
    p2: [f64; 3],
    r: f64,
    end: usize,
    d: [f64; 3],
) -> Mat12 {
    let (e1, l) = axis(p1, p2);
    let d = if end == 0 { d.map(|x| -x) } else { d };
    let (c, dl, _) = coefficients(m, l, r);
    let dlen = dot3(e1, d);
    let de1: [f64; 3] = std::array::from_fn(|i| (d[i] - e1[i] * dlen) / l);
    let (ax, bend, cross) = pieces(e1);
    let dax: M3 = std::array::from_fn(|i| std::array::from_fn(|j| de1[i] * e1[j] + e1[i] * de1[j]));
    let dbend: M3 = dax.map(|row| row.map(|x| -x));
    let k1 = assemble(&dl.map(|x| x * dlen), &ax, &bend, &cross);
    let k2 = assemble(&c, &dax, &dbend, &cross_matrix(de1));
    std::array::from_fn(|i| std::array::from_fn(|j| k1[i][j] + k2[i][j]))
}

/// A frame: nodes (mm), beams (end nodes, radius mm), one material.
#[derive(Clone, Debug, Default)]
pub struct Frame {
    /// Node positions, mm.
    pub nodes: Vec<[f64; 3]>,
    /// Beams: (first node, second node, radius in mm).
    pub beams: Vec<(usize, usize, f64)>,
    /// The material of every beam (`None` is [`FrameError::NoMaterial`]).
    pub material: Option<BeamMaterial>,
}

/// Why a frame could not be assembled or solved.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FrameError {
    /// A beam names a missing node, has a radius that is not positive, or has zero length.
    #[error("beam {beam}: {why}")]
    BadBeam {
        /// The beam's index.
        beam: usize,
        /// What is wrong with it.
        why: String,
    },
    /// The free-DOF stiffness is not positive definite: the supports do not hold the frame.
    #[error("the frame is not held: the stiffness with the supports is singular")]
    Singular,
    /// [`Frame::material`] is `None`.
    #[error("the frame has no material")]
    NoMaterial,
}

impl Frame {
    /// Degrees of freedom: 6 per node (ux, uy, uz, θx, θy, θz).
    pub fn n_dofs(&self) -> usize {
        6 * self.nodes.len()
    }

    fn check(&self) -> Result<BeamMaterial, FrameError> {
        let m = self.material.ok_or(FrameError::NoMaterial)?;
        for (b, &(i, j, r)) in self.beams.iter().enumerate() {
            let why = if i >= self.nodes.len() || j >= self.nodes.len() {
                Some("node index out of range".to_string())
            } else if !(r > 0.0 && r.is_finite()) {
                Some(format!("radius {r} mm is not positive"))
            } else if axis(self.nodes[i], self.nodes[j]).1 == 0.0 {
                Some("zero length".into())
            } else {
                None
            };
            if let Some(why) = why {
                return Err(FrameError::BadBeam { beam: b, why });
            }
        }
        Ok(m)
    }

    /// The global stiffness (CSR, both triangles, in 6×6 node blocks: every diagonal entry
    /// stored, explicit zeros included).
    pub fn stiffness(&self) -> Result<sprs::CsMat<f64>, FrameError> {
        let m = self.check()?;
        let n = self.n_dofs();
        let blocks: Vec<(usize, usize, Mat12)> = self
            .beams
            .par_iter()
            .map(|&(i, j, r)| (i, j, stiffness(m, self.nodes[i], self.nodes[j], r)))
            .collect();
        // The pattern of 6×6 node blocks: each node with itself and its beams' other ends,
        // sorted; the blocks summed in beam order straight into the CSR arrays (no triplets
        // to sort: an optimisation assembles K once per trial design).
        let mut adj: Vec<Vec<usize>> = (0..self.nodes.len()).map(|i| vec![i]).collect();
        for &(i, j, _) in &self.beams {
            adj[i].push(j);
            adj[j].push(i);
        }
        for a in &mut adj {
            a.sort_unstable();
            a.dedup();
        }
        let mut indptr = Vec::with_capacity(n + 1);
        indptr.push(0);
        let mut indices = Vec::new();
        for a in &adj {
            for _ in 0..6 {
                indices.extend(a.iter().flat_map(|&k| 6 * k..6 * k + 6));
                indptr.push(indices.len());
            }
        }
        let mut data = vec![0.0; indices.len()];
        for (i, j, k) in blocks {
            for (p, q, rows, cols) in [(i, i, 0, 0), (i, j, 0, 6), (j, i, 6, 0), (j, j, 6, 6)] {
                let slot = adj[p].binary_search(&q).expect("q is p's neighbour");
                for a in 0..6 {
                    let start = indptr[6 * p + a] + 6 * slot;
                    for b in 0..6 {
                        data[start + b] += k[rows + a][cols + b];
                    }
                }
            }
        }
        Ok(sprs::CsMat::new((n, n), indptr, indices, data))
    }

    /// Static solve: `held` DOFs are zero, `f` the nodal loads (N, N·mm); sparse Cholesky of
    /// the free-DOF stiffness.
    pub fn solve(&self, held: &[bool], f: &[f64]) -> Result<Vec<f64>, FrameError> {
        let k = self.stiffness()?;
        crate::sparse::solve_held(&k, held, f, &vec![0.0; f.len()])
            .map_err(|_| FrameError::Singular)
    }

    fn element_dofs(&self, b: usize) -> [usize; 12] {
        let (i, j, _) = self.beams[b];
        std::array::from_fn(|a| if a < 6 { 6 * i + a } else { 6 * j + a - 6 })
    }

    /// ∂(uᵀKu)/∂r per beam, u held fixed.
    pub fn d_energy_d_radius(&self, u: &[f64]) -> Result<Vec<f64>, FrameError> {
        let m = self.check()?;
        Ok((0..self.beams.len())
            .map(|b| {
                let (i, j, r) = self.beams[b];
                quad(
                    &d_stiffness_d_radius(m, self.nodes[i], self.nodes[j], r),
                    u,
                    &self.element_dofs(b),
                )
            })
            .collect())
    }

    /// ∂(uᵀKu)/∂(node position) per node (3 components), u held fixed.
    pub fn d_energy_d_positions(&self, u: &[f64]) -> Result<Vec<[f64; 3]>, FrameError> {
        let m = self.check()?;
        let mut g = vec![[0.0; 3]; self.nodes.len()];
        for b in 0..self.beams.len() {
            let (i, j, r) = self.beams[b];
            let dofs = self.element_dofs(b);
            for (end, node) in [(0, i), (1, j)] {
                for a in 0..3 {
                    let mut d = [0.0; 3];
                    d[a] = 1.0;
                    g[node][a] += quad(
                        &d_stiffness_d_position(m, self.nodes[i], self.nodes[j], r, end, d),
                        u,
                        &dofs,
                    );
                }
            }
        }
        Ok(g)
    }
}

fn quad(k: &Mat12, u: &[f64], dofs: &[usize; 12]) -> f64 {
    (0..12)
        .map(|a| u[dofs[a]] * (0..12).map(|b| k[a][b] * u[dofs[b]]).sum::<f64>())
        .sum()
}
