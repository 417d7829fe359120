//! Elasticity → foam parameters (§4): periodic foam cells are voxelised and homogenized with
//! `fem`; a degree-4 polynomial E(ρ, τ) is fitted by least squares and inverted at τ_min into
//! a table ρ(E); the Gibson–Ashby law E/E_s = C·ωⁿ is fitted to the same samples.

use crate::FoamParams;
use crate::cells::SliceFoam;
use glam::Vec3;
use rayon::prelude::*;

/// One homogenized periodic foam cell.
#[derive(Clone, Debug)]
pub struct Sample {
    /// Seeds per mm³.
    pub density: f32,
    /// Beam radius τ, mm.
    pub radius: f32,
    /// The realization's seed.
    pub seed: u32,
    /// Relative Young's modulus E/E_s of the nearest isotropic tensor.
    pub e_rel: f64,
    /// Solid volume over the cell's volume.
    pub volume_fraction: f64,
    /// Relative distance of the homogenized tensor from its nearest isotropic one.
    pub isotropy_error: f64,
}

/// Why a foam cell could not be homogenized.
#[derive(Debug, thiserror::Error)]
pub enum CalibrateError {
    /// The foam's values (no period, cells not prepared).
    #[error(transparent)]
    Foam(#[from] crate::FoamError),
    /// The homogenization's solve.
    #[error(transparent)]
    Fem(#[from] fem::FemError),
}

/// Voxelises a periodic foam cell of `period` coarse cells on `voxels`³ voxels and
/// homogenizes it (solid E = 1, ν = 0.3; void 1e-9).
pub fn homogenize_cell(p: &FoamParams, voxels: usize) -> Result<Sample, CalibrateError> {
    let period = p.period.ok_or(crate::FoamError::NoPeriod)?;
    let size = period as f32 * p.cell;
    let h = size / voxels as f32;
    let mut f = SliceFoam::new(p.clone());
    f.prepare(Vec3::ZERO, Vec3::splat(size));
    let xs: Vec<f32> = (0..voxels).map(|i| (i as f32 + 0.5) * h).collect();
    let mut solid = vec![false; voxels * voxels * voxels];
    solid
        .par_chunks_mut(voxels)
        .enumerate()
        .try_for_each(|(r, row)| {
            let (j, k) = (r % voxels, r / voxels);
            f.eval_row((j as f32 + 0.5) * h, (k as f32 + 0.5) * h, &xs, row)
        })?;
    let mat: Vec<u8> = solid.iter().map(|&s| s as u8).collect();
    let hz = fem::homogenize(
        [voxels; 3],
        h as f64,
        &mat,
        &[(1e-9, 0.3), (1.0, 0.3)],
        &solid,
        1e-6,
    )?;
    Ok(Sample {
        density: p.density,
        radius: p.radius,
        seed: p.seed,
        e_rel: hz.e_iso,
        volume_fraction: hz.volume_fraction,
        isotropy_error: hz.isotropy_error,
    })
}

/// Monomials ρ^a τ^b with a + b ≤ 4.
fn monomials(rho: f64, tau: f64) -> Vec<f64> {
    (0..=4)
        .flat_map(|d| (0..=d).map(move |b| rho.powi(d - b) * tau.powi(b)))
        .collect()
}

/// Least-squares coefficients of E(ρ, τ) over the monomials of degree ≤ 4, each sample
/// weighted by 1/E so the fit is good in *relative* terms (E spans two decades, and the light
/// foams matter as much as the dense ones). Fewer distinct samples than terms fit through the
/// pseudo-inverse.
pub fn fit_polynomial(samples: &[Sample]) -> Vec<f64> {
    let w: Vec<f64> = samples.iter().map(|s| 1.0 / s.e_rel.max(1e-6)).collect();
    let rows: Vec<Vec<f64>> = samples
        .iter()
        .map(|s| monomials(s.density as f64, s.radius as f64))
        .collect();
    let a = nalgebra::DMatrix::from_fn(rows.len(), rows[0].len(), |i, j| rows[i][j] * w[i]);
    let b = nalgebra::DVector::from_iterator(
        samples.len(),
        samples.iter().zip(&w).map(|(s, w)| s.e_rel * w),
    );
    let svd = a.svd(true, true);
    svd.solve(&b, 1e-12)
        .expect("SVD solve")
        .iter()
        .copied()
        .collect()
}

/// E(ρ, τ) of the fitted coefficients `c` ([`fit_polynomial`]).
pub fn eval_polynomial(c: &[f64], rho: f64, tau: f64) -> f64 {
    monomials(rho, tau).iter().zip(c).map(|(m, c)| m * c).sum()
}

/// The Gibson–Ashby fit E/E_s = C·ωⁿ (log-log least squares) over 0.04 < ω < 0.5: (C, n).
pub fn gibson_ashby(samples: &[Sample]) -> Option<(f64, f64)> {
    let pts: Vec<(f64, f64)> = samples
        .iter()
        .filter(|s| s.volume_fraction > 0.04 && s.volume_fraction < 0.5 && s.e_rel > 0.0)
        .map(|s| (s.volume_fraction.ln(), s.e_rel.ln()))
        .collect();
    if pts.len() < 2 {
        return None;
    }
    let n = pts.len() as f64;
    let (sx, sy) = (
        pts.iter().map(|p| p.0).sum::<f64>(),
        pts.iter().map(|p| p.1).sum::<f64>(),
    );
    let (sxx, sxy) = (
        pts.iter().map(|p| p.0 * p.0).sum::<f64>(),
        pts.iter().map(|p| p.0 * p.1).sum::<f64>(),
    );
    let slope = (n * sxy - sx * sy) / (n * sxx - sx * sx);
    let c = ((sy - slope * sx) / n).exp();
    Some((c, slope))
}
