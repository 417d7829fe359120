//! The 8-node trilinear hexahedron on a cube of side h, fully integrated (2×2×2 Gauss).
//!
//! Corner c has offsets (c & 1, c >> 1 & 1, c >> 2 & 1); DOFs are corner-major (ux, uy, uz).
//! Strains are Voigt vectors (xx, yy, zz, yz, zx, xy) with engineering shears. The stiffness
//! of an isotropic element is λ·K_λ + μ·K_μ with the two unit matrices below, times h.

use std::sync::OnceLock;

/// A 24×24 element matrix, row-major.
pub(crate) type Mat24 = [f64; 576];

/// Strain–displacement matrix (6×24, row-major) of the unit cube at local point ξ ∈ [0,1]³.
pub(crate) fn b_matrix(xi: [f64; 3]) -> [f64; 144] {
    let mut b = [0.0; 144];
    for c in 0..8 {
        let s = [(c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64];
        // N_c = Π (s ξ + (1 − s)(1 − ξ)); dN/dξ_a = ±Π_{b≠a}.
        let f = |a: usize| if s[a] == 1.0 { xi[a] } else { 1.0 - xi[a] };
        let sign = |a: usize| if s[a] == 1.0 { 1.0 } else { -1.0 };
        let d = [
            sign(0) * f(1) * f(2),
            sign(1) * f(0) * f(2),
            sign(2) * f(0) * f(1),
        ];
        let col = 3 * c;
        let mut set = |r: usize, k: usize, v: f64| b[r * 24 + col + k] = v;
        set(0, 0, d[0]);
        set(1, 1, d[1]);
        set(2, 2, d[2]);
        set(3, 1, d[2]);
        set(3, 2, d[1]);
        set(4, 0, d[2]);
        set(4, 2, d[0]);
        set(5, 0, d[1]);
        set(5, 1, d[0]);
    }
    b
}

/// Gauss points of the unit cube (weights 1/8 each).
fn gauss_points() -> [[f64; 3]; 8] {
    let g = [0.5 - 0.5 / 3f64.sqrt(), 0.5 + 0.5 / 3f64.sqrt()];
    std::array::from_fn(|c| [g[c & 1], g[(c >> 1) & 1], g[(c >> 2) & 1]])
}

/// (K_λ, K_μ) of the unit cube: ∫ Bᵀ D B with D = m mᵀ (λ part) and diag(2,2,2,1,1,1) (μ part).
fn unit_matrices() -> &'static (Mat24, Mat24) {
    static M: OnceLock<(Mat24, Mat24)> = OnceLock::new();
    M.get_or_init(|| {
        let (mut kl, mut km) = ([0.0; 576], [0.0; 576]);
        for xi in gauss_points() {
            let b = b_matrix(xi);
            for i in 0..24 {
                for j in 0..24 {
                    let tr_i = b[i] + b[24 + i] + b[48 + i];
                    let tr_j = b[j] + b[24 + j] + b[48 + j];
                    let mut m = 0.0;
                    for r in 0..6 {
                        m += if r < 3 { 2.0 } else { 1.0 } * b[r * 24 + i] * b[r * 24 + j];
                    }
                    kl[i * 24 + j] += tr_i * tr_j / 8.0;
                    km[i * 24 + j] += m / 8.0;
                }
            }
        }
        (kl, km)
    })
}

/// Lamé parameters (λ, μ) in MPa of an isotropic material (E in MPa, ν).
pub fn lame(e: f64, nu: f64) -> (f64, f64) {
    (
        e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
        e / (2.0 * (1.0 + nu)),
    )
}

/// The stiffness of a cube of side `h` mm: h·(λ K_λ + μ K_μ).
pub(crate) fn stiffness(h: f64, lam: f64, mu: f64) -> Mat24 {
    let (kl, km) = unit_matrices();
    std::array::from_fn(|i| h * (lam * kl[i] + mu * km[i]))
}

/// Isotropic elasticity matrix D (6×6, Voigt, engineering shears) of the Lamé parameters
/// (MPa): σ = D ε, MPa.
pub fn d_matrix(lam: f64, mu: f64) -> [[f64; 6]; 6] {
    let mut d = [[0.0; 6]; 6];
    for (i, row) in d.iter_mut().enumerate() {
        if i < 3 {
            row[..3].fill(lam);
            row[i] += 2.0 * mu;
        } else {
            row[i] = mu;
        }
    }
    d
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rigid_motions_are_in_the_null_space_and_matrix_is_symmetric() {
        let k = stiffness(2.0, 1000.0, 400.0);
        for i in 0..24 {
            for j in 0..24 {
                assert!((k[i * 24 + j] - k[j * 24 + i]).abs() < 1e-9);
            }
        }
        // Translations and a rotation about z.
        type Mode = Box<dyn Fn([f64; 3]) -> [f64; 3]>;
        let modes: [Mode; 4] = [
            Box::new(|_| [1.0, 0.0, 0.0]),
            Box::new(|_| [0.0, 1.0, 0.0]),
            Box::new(|_| [0.0, 0.0, 1.0]),
            Box::new(|p| [-p[1], p[0], 0.0]),
        ];
        for m in &modes {
            let u: Vec<f64> = (0..8)
                .flat_map(|c| m([(c & 1) as f64, ((c >> 1) & 1) as f64, ((c >> 2) & 1) as f64]))
                .collect();
            for i in 0..24 {
                let f: f64 = (0..24).map(|j| k[i * 24 + j] * u[j]).sum();
                assert!(f.abs() < 1e-9, "rigid mode gives force {f}");
            }
        }
    }

    #[test]
    fn uniform_strain_energy_is_exact() {
        // u = ε·x for ε_xx = 1: energy ½ uᵀKu = ½ (λ + 2μ) · volume.
        let (lam, mu, h) = (700.0, 300.0, 1.5);
        let k = stiffness(h, lam, mu);
        let u: Vec<f64> = (0..8)
            .flat_map(|c| [h * (c & 1) as f64, 0.0, 0.0])
            .collect();
        let e: f64 = (0..24)
            .map(|i| (0..24).map(|j| u[i] * k[i * 24 + j] * u[j]).sum::<f64>())
            .sum::<f64>()
            / 2.0;
        assert!((e - 0.5 * (lam + 2.0 * mu) * h.powi(3)).abs() < 1e-9 * e);
    }
}
