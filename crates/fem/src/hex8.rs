//! The 8-node trilinear hexahedron on a cube of side h, fully integrated (2×2×2 Gauss), and
//! its incompatible-mode form.
//!
//! The fully integrated trilinear element locks in bending: its displacement cannot bend a
//! wall without a parasitic shear, so a cantilever a few elements thick comes out far too
//! stiff. Wilson's incompatible modes (Wilson, Taylor, Doherty & Ghaboussi 1973) add three
//! bubble displacements P_a = 4 ξ_a (1 − ξ_a) per displacement component, condensed out
//! element by element: K = K_uu − K_ua K_aa⁻¹ K_au. On a cube the bubbles' gradients
//! integrate to zero, so the element still passes the patch test (uniform strain is exact),
//! and pure bending is represented exactly. The bubbles' gradients vanish at the centre, so
//! the centre strain of the compatible part holds for both elements.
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

/// Which hexahedron the voxel operators use.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub enum Element {
    /// Trilinear, fully integrated: exact in uniform strain, locks in bending (a wall needs
    /// many elements across).
    #[default]
    Trilinear,
    /// Trilinear plus Wilson's nine incompatible bubble modes, condensed: exact in uniform
    /// strain and in pure bending (the judge's element: `crate::judge`).
    Incompatible,
}

/// The bubbles' strain–"displacement" matrix (6×9, row-major) at ξ: mode a of component d is
/// column 3a + d, with ∂u_d/∂x_a = dP_a/dξ_a = 4 − 8ξ_a (unit cube).
fn g_matrix(xi: [f64; 3]) -> [f64; 54] {
    let mut g = [0.0; 54];
    for a in 0..3 {
        let dp = 4.0 - 8.0 * xi[a];
        for d in 0..3 {
            // The Voigt row of ∂u_d/∂x_a: normal when a = d, else the engineering shear.
            let row = if a == d { a } else { 6 - a - d };
            g[row * 9 + 3 * a + d] = dp;
        }
    }
    g
}

/// The unit-cube blocks of the bubbles, each as (λ part, μ part): K_ua (24×9) and K_aa (9×9).
type Bubbles = ([f64; 216], [f64; 216], [f64; 81], [f64; 81]);

fn bubble_matrices() -> &'static Bubbles {
    static M: OnceLock<Bubbles> = OnceLock::new();
    M.get_or_init(|| {
        let (mut ual, mut uam, mut aal, mut aam) = ([0.0; 216], [0.0; 216], [0.0; 81], [0.0; 81]);
        // D = λ m mᵀ + μ diag(2, 2, 2, 1, 1, 1): x ·D· y split into its two parts.
        let parts = |x: &dyn Fn(usize) -> f64, y: &dyn Fn(usize) -> f64| {
            let tr = |f: &dyn Fn(usize) -> f64| f(0) + f(1) + f(2);
            let m: f64 = (0..6)
                .map(|r| if r < 3 { 2.0 } else { 1.0 } * x(r) * y(r))
                .sum();
            (tr(x) * tr(y), m)
        };
        for xi in gauss_points() {
            let (b, g) = (b_matrix(xi), g_matrix(xi));
            for i in 0..24 {
                for j in 0..9 {
                    let (l, m) = parts(&|r| b[r * 24 + i], &|r| g[r * 9 + j]);
                    ual[i * 9 + j] += l / 8.0;
                    uam[i * 9 + j] += m / 8.0;
                }
            }
            for i in 0..9 {
                for j in 0..9 {
                    let (l, m) = parts(&|r| g[r * 9 + i], &|r| g[r * 9 + j]);
                    aal[i * 9 + j] += l / 8.0;
                    aam[i * 9 + j] += m / 8.0;
                }
            }
        }
        (ual, uam, aal, aam)
    })
}

/// The stiffness of a cube of side `h` mm of `element`.
pub(crate) fn element_stiffness(element: Element, h: f64, lam: f64, mu: f64) -> Mat24 {
    let mut k = stiffness(h, lam, mu);
    if element == Element::Incompatible {
        let (ual, uam, aal, aam) = bubble_matrices();
        let ua = nalgebra::SMatrix::<f64, 24, 9>::from_fn(|i, j| {
            h * (lam * ual[i * 9 + j] + mu * uam[i * 9 + j])
        });
        let aa = nalgebra::SMatrix::<f64, 9, 9>::from_fn(|i, j| {
            h * (lam * aal[i * 9 + j] + mu * aam[i * 9 + j])
        });
        // K_aa is positive definite for μ > 0 (the bubbles have no rigid motion).
        let inv = aa.cholesky().expect("μ > 0").inverse();
        let c = ua * inv * ua.transpose();
        for i in 0..24 {
            for j in 0..24 {
                k[i * 24 + j] -= c[(i, j)];
            }
        }
    }
    k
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

    /// The condensed element keeps symmetry, the rigid motions and the uniform strains
    /// (patch test) of the plain one, and is softer: K_plain − K_incompatible is positive
    /// semi-definite (it only adds displacement modes).
    #[test]
    fn the_incompatible_element_passes_the_patch_test_and_is_softer() {
        let (lam, mu, h) = (700.0, 300.0, 1.5);
        let (k0, k) = (
            stiffness(h, lam, mu),
            element_stiffness(Element::Incompatible, h, lam, mu),
        );
        for i in 0..24 {
            for j in 0..24 {
                assert!((k[i * 24 + j] - k[j * 24 + i]).abs() < 1e-9);
            }
        }
        // Uniform strains ε_xx and γ_xy, and a rotation: the same forces as the plain element.
        for u in [
            |p: [f64; 3]| [p[0], 0.0, 0.0],
            |p: [f64; 3]| [p[1], 0.0, 0.0],
            |p: [f64; 3]| [-p[1], p[0], 0.0],
        ] {
            let u: Vec<f64> = (0..8)
                .flat_map(|c| {
                    u([
                        h * (c & 1) as f64,
                        h * ((c >> 1) & 1) as f64,
                        h * (c >> 2) as f64,
                    ])
                })
                .collect();
            for i in 0..24 {
                let f = |k: &Mat24| (0..24).map(|j| k[i * 24 + j] * u[j]).sum::<f64>();
                assert!((f(&k) - f(&k0)).abs() < 1e-9 * (1.0 + f(&k0).abs()));
            }
        }
        let diff = nalgebra::DMatrix::from_fn(24, 24, |i, j| k0[i * 24 + j] - k[i * 24 + j]);
        let min = diff.symmetric_eigenvalues().min();
        assert!(min > -1e-9, "smallest eigenvalue of K0 − K: {min}");
        assert!(diff.norm() > 1.0, "the bubbles change the element");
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
