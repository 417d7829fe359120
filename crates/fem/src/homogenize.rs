//! Periodic homogenization of a voxel unit cell: the 6×6 effective stiffness C^H from the six
//! unit-strain cases, and its nearest isotropic tensor (the foam paper's eq. 1).
//!
//! For each unit macro-strain ε_a the periodic fluctuation χ_a solves K χ_a = −Σₑ Kₑ ε_a·x;
//! then C^H_ab = (1/V) Σₑ (ε_a·x + χ_a)ₑᵀ Kₑ (ε_b·x + χ_b)ₑ. Voigt order xx, yy, zz, yz, zx,
//! xy with engineering shear strains.

use crate::hex8::{lame, stiffness};
use crate::operator::Level;
use crate::solver::{Multigrid, Preconditioner, SolveOptions, pcg};
use crate::voxel::FemError;
use rayon::prelude::*;

/// The result of homogenizing a cell.
#[derive(Clone, Debug)]
pub struct Homogenized {
    /// C^H, MPa (Voigt, engineering shears).
    pub c: [[f64; 6]; 6],
    /// The nearest isotropic tensor's E, MPa.
    pub e_iso: f64,
    /// The nearest isotropic tensor's ν.
    pub nu_iso: f64,
    /// ‖C^I − C^H‖_F / ‖C^H‖_F.
    pub isotropy_error: f64,
    /// The fraction of voxels marked solid.
    pub volume_fraction: f64,
    /// PCG iterations of the six cases.
    pub iterations: [usize; 6],
}

/// Homogenizes a periodic cell of `dims` voxels of side `h`, voxel v of material `mat[v]`
/// from `materials` as (E, ν); `solid[v]` says which voxels count as solid for the volume
/// fraction; `h` in mm, E in MPa, `tol` PCG's relative residual for each of the six cases.
/// Void should be given a tiny E (e.g. 1e-9·E), which keeps K definite.
pub fn homogenize(
    dims: [usize; 3],
    h: f64,
    mat: &[u8],
    materials: &[(f64, f64)],
    solid: &[bool],
    tol: f64,
) -> Result<Homogenized, FemError> {
    let n: usize = dims.iter().product();
    if mat.len() != n || solid.len() != n || dims.contains(&0) {
        return Err(FemError::Shape(format!("a {dims:?} cell needs {n} voxels")));
    }
    for (index, &(e, nu)) in materials.iter().enumerate() {
        if !(e > 0.0 && e.is_finite() && nu > -1.0 && nu < 0.5) {
            return Err(FemError::BadMaterial {
                index,
                name: format!("material {index}"),
                e,
                nu,
            });
        }
    }
    if let Some(&m) = mat.iter().find(|&&m| m as usize >= materials.len()) {
        return Err(FemError::Shape(format!(
            "voxel material {m} but only {} materials",
            materials.len()
        )));
    }
    let lm: Vec<(f64, f64)> = mat
        .iter()
        .map(|&m| lame(materials[m as usize].0, materials[m as usize].1))
        .collect();
    // Pin node 0: the fluctuation is defined up to a translation.
    let mut fixed = vec![false; 3 * n];
    fixed[..3].fill(true);
    let op = Level::new_periodic(dims, h, lm.clone(), fixed);
    let mg = Multigrid::new(op.clone(), 2)?;
    let ke: Vec<[f64; 576]> = lm.iter().map(|&(l, m)| stiffness(h, l, m)).collect();
    let [ex, ey, _] = dims;
    let corners = |e: usize| -> [usize; 8] {
        let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
        std::array::from_fn(|c| {
            let (a, b, d) = (
                (i + (c & 1)) % dims[0],
                (j + ((c >> 1) & 1)) % dims[1],
                (k + ((c >> 2) & 1)) % dims[2],
            );
            (d * dims[1] + b) * dims[0] + a
        })
    };
    // The affine field of unit strain a on an element's corners (local coordinates).
    let affine = |a: usize| -> [f64; 24] {
        let mut g = [[0.0; 3]; 3];
        match a {
            0..=2 => g[a][a] = 1.0,
            3 => (g[1][2], g[2][1]) = (0.5, 0.5),
            4 => (g[2][0], g[0][2]) = (0.5, 0.5),
            _ => (g[0][1], g[1][0]) = (0.5, 0.5),
        }
        let mut u = [0.0; 24];
        for c in 0..8 {
            let x = [
                (c & 1) as f64 * h,
                ((c >> 1) & 1) as f64 * h,
                ((c >> 2) & 1) as f64 * h,
            ];
            for r in 0..3 {
                u[3 * c + r] = (0..3).map(|q| g[r][q] * x[q]).sum();
            }
        }
        u
    };
    let opts = SolveOptions {
        tol,
        preconditioner: Preconditioner::Multigrid,
        ..Default::default()
    };
    let mut chi = Vec::with_capacity(6);
    let mut iterations = [0; 6];
    for a in 0..6 {
        let u0 = affine(a);
        let mut f = vec![0.0; 3 * n];
        for e in 0..n {
            let k = &ke[e];
            for (c, &node) in corners(e).iter().enumerate() {
                for r in 0..3 {
                    f[3 * node + r] -= (0..24)
                        .map(|q| k[(3 * c + r) * 24 + q] * u0[q])
                        .sum::<f64>();
                }
            }
        }
        f[..3].fill(0.0);
        let mut x = vec![0.0; 3 * n];
        let st = pcg(&op, Some(&mg), &f, &mut x, &opts);
        if !st.converged {
            return Err(FemError::NotConverged {
                iterations: st.iterations,
                rel_residual: st.rel_residual,
            });
        }
        iterations[a] = st.iterations;
        chi.push(x);
    }
    let fields: Vec<[f64; 24]> = (0..6).map(affine).collect();
    let v = n as f64 * h.powi(3);
    // Per element: the six total fields, K_e times each, then all 36 products at once.
    let sums: Vec<[[f64; 6]; 6]> = (0..n)
        .into_par_iter()
        .with_min_len(256)
        .map(|e| {
            let cs = corners(e);
            let u: [[f64; 24]; 6] = std::array::from_fn(|a| {
                std::array::from_fn(|q| fields[a][q] + chi[a][3 * cs[q / 3] + q % 3])
            });
            let k = &ke[e];
            let w: [[f64; 24]; 6] = std::array::from_fn(|b| {
                std::array::from_fn(|i| (0..24).map(|j| k[i * 24 + j] * u[b][j]).sum())
            });
            std::array::from_fn(|a| {
                std::array::from_fn(|b| (0..24).map(|i| u[a][i] * w[b][i]).sum())
            })
        })
        .collect();
    let mut c = [[0.0; 6]; 6];
    for s in &sums {
        for a in 0..6 {
            for b in 0..6 {
                c[a][b] += s[a][b];
            }
        }
    }
    for a in 0..6 {
        for b in 0..6 {
            c[a][b] /= v;
        }
    }
    // Exactly symmetric (the two halves differ by rounding only).
    for a in 0..6 {
        for b in a + 1..6 {
            let m = 0.5 * (c[a][b] + c[b][a]);
            (c[a][b], c[b][a]) = (m, m);
        }
    }
    let (e_iso, nu_iso, isotropy_error) = nearest_isotropic(&c);
    let volume_fraction = solid.iter().filter(|&&s| s).count() as f64 / n as f64;
    Ok(Homogenized {
        c,
        e_iso,
        nu_iso,
        isotropy_error,
        volume_fraction,
        iterations,
    })
}

/// The isotropic tensor λ·m mᵀ + μ·diag(2,2,2,1,1,1) nearest to `c` in the Frobenius norm:
/// (E, ν, relative residual).
fn nearest_isotropic(c: &[[f64; 6]; 6]) -> (f64, f64, f64) {
    let ac: f64 = (0..3)
        .flat_map(|i| (0..3).map(move |j| (i, j)))
        .map(|(i, j)| c[i][j])
        .sum();
    let bc = 2.0 * (c[0][0] + c[1][1] + c[2][2]) + c[3][3] + c[4][4] + c[5][5];
    // Normal equations [[9, 6], [6, 15]] (λ, μ) = (A:C, B:C).
    let det = 9.0 * 15.0 - 36.0;
    let lam = (15.0 * ac - 6.0 * bc) / det;
    let mu = (9.0 * bc - 6.0 * ac) / det;
    let iso = crate::hex8::d_matrix(lam, mu);
    let diff: f64 = (0..6)
        .flat_map(|i| (0..6).map(move |j| (i, j)))
        .map(|(i, j)| (iso[i][j] - c[i][j]).powi(2))
        .sum();
    let norm: f64 = c.iter().flatten().map(|x| x * x).sum();
    (
        mu * (3.0 * lam + 2.0 * mu) / (lam + mu),
        lam / (2.0 * (lam + mu)),
        (diff / norm).sqrt(),
    )
}
