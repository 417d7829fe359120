//! The initial design (§4.1.1): the von Mises stress of the solid part under the load case by
//! `fem`'s voxel FEM, smoothed and normalised to ρ ∈ (0, 1], then P(x) = α/ρ^(1/3) (eq. 2),
//! γ = 1 and the uniform initial width W₀; and the two-material voxel FEM of a channel design
//! (printed PLA and injected epoxy, §5) that the report and the optimisation use.

use crate::TpmsError;
use crate::field::{Design, Form, TpmsField};
use fem::loadcase::LoadCase;
use fem::{Material, SolveOptions, VoxelModel};
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::grid::Grid3;
use rayon::prelude::*;

/// The voxel grid of the FEM: element centres covering the part.
#[derive(Clone, Debug)]
pub struct FemGrid {
    /// The first element's centre, mm.
    pub origin: Vec3,
    /// The voxel's edge, mm.
    pub h: f32,
    /// Elements along x, y, z.
    pub dims: [usize; 3],
    /// Element centres inside the part.
    pub inside: Grid3<bool>,
    /// How its solves iterate (default; the design puts its cancel here, so a long solve
    /// stops within a poll).
    pub solve: SolveOptions,
}

impl FemGrid {
    /// `voxels` elements along the part's longest side, one spare element beyond each face.
    pub fn new(surface: &MeshBvh, voxels: usize) -> FemGrid {
        let b = surface.mesh().bounds();
        let (origin, h, dims) = geom::grid::cell_centres(b, voxels.max(2), 1);
        let inside = geom::grid::voxelize(surface, origin, h, dims);
        FemGrid {
            origin,
            h,
            dims,
            inside,
            solve: SolveOptions::default(),
        }
    }
}

/// Per element, the largest von Mises stress of the solid part (MPa) and the model solved.
pub struct StressField {
    /// Von Mises stress per element (0 on void), MPa.
    pub von_mises: Grid3<f32>,
    /// The largest of them, MPa.
    pub max_mpa: f64,
    /// The largest off the supports and loads, MPa.
    pub max_off_bc_mpa: f64,
    /// PCG iterations of the solve.
    pub pcg_iterations: usize,
}

/// Checks the load case before any solve: it has supports and loads.
pub fn check_load_case(load: &LoadCase) -> Result<(), TpmsError> {
    if load.supports.is_empty() {
        return Err(TpmsError::NoSupports);
    }
    if load.loads.is_empty() && load.gravity_m_s2.is_none() {
        return Err(TpmsError::NoLoads);
    }
    Ok(())
}

/// Per element: whether it has a held or loaded node (the supports' and loads' edges, where
/// the voxel stress is singular: it grows without bound as the voxels shrink).
fn at_bc(m: &VoxelModel) -> Vec<bool> {
    let [ex, ey, _] = m.dims;
    (0..m.material.len())
        .into_par_iter()
        .map(|e| {
            let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
            (0..8).any(|c| {
                let nd = m.node(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                (0..3).any(|a| m.fixed[3 * nd + a] || m.force[3 * nd + a] != 0.0)
            })
        })
        .collect()
}

/// The largest of `vm` off the elements `at_bc` flags, MPa.
fn max_off(vm: &[f32], at_bc: &[bool]) -> f64 {
    vm.iter()
        .zip(at_bc)
        .filter(|&(_, &b)| !b)
        .fold(0.0f32, |a, (&v, _)| a.max(v)) as f64
}

/// The von Mises stress of the solid part (one material) under `load`.
pub fn solid_stress(
    grid: &FemGrid,
    load: &LoadCase,
    material: &Material,
) -> Result<StressField, TpmsError> {
    if !grid.inside.data.iter().any(|&b| b) {
        return Err(TpmsError::Empty);
    }
    let mut m = VoxelModel::from_mask(&grid.inside, material.clone());
    load.apply(&mut m)?;
    let sol = fem::solve(&m, &grid.solve)?;
    let vm: Vec<f32> = (0..m.material.len())
        .into_par_iter()
        .map(|e| {
            if m.material[e] == 0 {
                0.0
            } else {
                sol.von_mises(&m, e) as f32
            }
        })
        .collect();
    let max_mpa = vm.iter().fold(0.0f32, |a, &b| a.max(b)) as f64;
    let max_off_bc_mpa = max_off(&vm, &at_bc(&m));
    Ok(StressField {
        von_mises: Grid3 {
            origin: grid.origin,
            spacing: grid.h,
            dims: grid.dims,
            data: vm,
        },
        max_mpa,
        max_off_bc_mpa,
        pcg_iterations: sol.stats.iterations,
    })
}

/// A separable Gaussian of standard deviation `sigma` mm over the values where `mask` holds,
/// normalised by the mask's weight (so void voxels take their solid neighbours' mean and the
/// field extends beyond the part).
pub fn smooth_masked(values: &Grid3<f32>, mask: &[bool], sigma: f32) -> Grid3<f32> {
    let mut v: Vec<f32> = values
        .data
        .iter()
        .zip(mask)
        .map(|(&x, &m)| if m { x } else { 0.0 })
        .collect();
    let mut m: Vec<f32> = mask.iter().map(|&b| b as u8 as f32).collect();
    crate::masks::gaussian_blur(&mut v, values.dims, values.spacing, sigma);
    crate::masks::gaussian_blur(&mut m, values.dims, values.spacing, sigma);
    Grid3 {
        origin: values.origin,
        spacing: values.spacing,
        dims: values.dims,
        data: v
            .iter()
            .zip(&m)
            .map(|(&a, &b)| if b > 1e-12 { a / b } else { 0.0 })
            .collect(),
    }
}

/// Eq. 2: P = α/ρ^(1/3) from a smoothed stress field, ρ = σ/σ_max (σ_max over the nodes where
/// `inside` holds, so the part's most stressed node gets α) clamped to [(α/P_max)³, 1] (so no
/// period exceeds `max_period_mm`).
pub fn initial_period(
    smoothed: &Grid3<f32>,
    inside: &[bool],
    alpha_mm: f32,
    max_period_mm: f32,
) -> Grid3<f32> {
    let top = smoothed
        .data
        .iter()
        .zip(inside)
        .filter(|&(_, &i)| i)
        .fold(0.0f32, |a, (&b, _)| a.max(b));
    let rho_min = (alpha_mm / max_period_mm).powi(3);
    Grid3 {
        origin: smoothed.origin,
        spacing: smoothed.spacing,
        dims: smoothed.dims,
        data: smoothed
            .data
            .iter()
            .map(|&s| {
                let rho = if top > 0.0 { s / top } else { 1.0 };
                alpha_mm / rho.clamp(rho_min, 1.0).cbrt()
            })
            .collect(),
    }
}

/// A design of period `period`, γ = 1 and the uniform width `width_mm`.
pub fn uniform_width(period: Grid3<f32>, width_mm: f32) -> Design {
    let n = period.data.len();
    Design {
        period,
        gamma: vec![1.0; n],
        width: vec![width_mm; n],
    }
}

/// The two-material voxel FEM of a channel design.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Injected {
    /// The largest element von Mises stress, MPa (of the voxel's mixture: see
    /// [`injected_stress`]).
    pub max_von_mises_mpa: f64,
    /// The mean of the largest 1 % of element stresses, MPa (the paper's Fig. 6 measure).
    pub top1_mean_von_mises_mpa: f64,
    /// The largest von Mises stress of the elements that have no held or loaded node, MPa
    /// (the supports' and loads' edges are singular in a voxel FEM).
    pub max_off_bc_von_mises_mpa: f64,
    /// Per element: whether it has a held or loaded node.
    #[serde(skip)]
    pub at_bc: Vec<bool>,
    /// Voxels holding material.
    pub voxels: usize,
    /// PCG iterations.
    pub pcg_iterations: usize,
    /// fᵀu, N·mm.
    pub compliance: f64,
    /// Von Mises stress per element, MPa (0 on void).
    #[serde(skip)]
    pub von_mises: Vec<f32>,
    /// The displacement per DOF of the FEM grid, mm: the next round's PCG starts from it.
    #[serde(skip)]
    pub displacement: Vec<f64>,
}

/// The injected part in a voxel FEM: each voxel's shares of print and channel from
/// `samples`³ sub-samples; a voxel holding any is solid, with the modulus of the mixture
/// (Voigt: s_print·E_print + s_channel·E_channel) as `fem`'s per-voxel stiffness scale of the
/// printed material (both materials have ν = 0.35 in the paper). Pieces no support holds are
/// dropped. The stress reported is the voxel's (a mixture's), not resolved inside walls thinner
/// than a voxel. PCG starts from `guess` when one is given (the last round's displacement,
/// [`Injected::displacement`]: the same stopping rule, fewer iterations).
#[allow(clippy::too_many_arguments)]
pub fn injected_stress(
    grid: &FemGrid,
    surface: &MeshBvh,
    print: &TpmsField,
    channel: &TpmsField,
    load: &LoadCase,
    materials: [&Material; 2],
    samples: usize,
    guess: Option<&[f64]>,
) -> Result<Injected, TpmsError> {
    let [nx, ny, _] = grid.dims;
    let n = samples.max(1);
    let h = grid.h;
    let shares: Vec<(f32, f32)> = (0..grid.inside.data.len())
        .into_par_iter()
        .map(|e| {
            let (i, j, k) = (e % nx, e / nx % ny, e / (nx * ny));
            let c = grid.origin + Vec3::new(i as f32, j as f32, k as f32) * h;
            let (mut sp, mut sc) = (0usize, 0usize);
            for s in 0..n * n * n {
                let d = Vec3::new((s % n) as f32, (s / n % n) as f32, (s / (n * n)) as f32);
                let p = c + ((d + 0.5) / n as f32 - 0.5) * h;
                if !surface.inside(p) {
                    continue;
                }
                if channel.eval(p) < 0.0 {
                    sc += 1;
                } else if print.eval(p) < 0.0 {
                    sp += 1;
                }
            }
            let t = (n * n * n) as f32;
            (sp as f32 / t, sc as f32 / t)
        })
        .collect();
    let mut mask = grid.inside.clone();
    mask.data = shares.iter().map(|&(a, b)| a + b > 0.0).collect();
    if !mask.data.iter().any(|&b| b) {
        return Err(TpmsError::Empty);
    }
    let base = materials[0].clone();
    // Pieces the supports do not reach carry nothing and would make K singular.
    let mut m0 = VoxelModel::from_mask(&mask, base.clone());
    load.apply(&mut m0)?;
    m0.drop_unheld();
    mask.data = m0.material.iter().map(|&x| x != 0).collect();
    let mut m = VoxelModel::from_mask(&mask, base.clone());
    let ratio = materials[1].e / base.e;
    m.stiffness_scale = shares
        .iter()
        .map(|&(sp, sc)| {
            let s = sp as f64 + sc as f64 * ratio;
            if s > 0.0 { s } else { 1.0 }
        })
        .collect();
    load.apply(&mut m)?;
    let sol = fem::solve_from(&m, &grid.solve, guess)?;
    let vm: Vec<f32> = (0..m.material.len())
        .into_par_iter()
        .map(|e| {
            if m.material[e] == 0 {
                0.0
            } else {
                sol.von_mises(&m, e) as f32
            }
        })
        .collect();
    let at_bc = at_bc(&m);
    let max_off_bc = max_off(&vm, &at_bc);
    let mut sorted: Vec<f32> = vm.iter().copied().filter(|&v| v > 0.0).collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let top = (sorted.len() / 100).max(1).min(sorted.len());
    Ok(Injected {
        max_von_mises_mpa: sorted.first().copied().unwrap_or(0.0) as f64,
        top1_mean_von_mises_mpa: if top > 0 {
            sorted[..top].iter().map(|&v| v as f64).sum::<f64>() / top as f64
        } else {
            0.0
        },
        max_off_bc_von_mises_mpa: max_off_bc,
        at_bc,
        voxels: m.material.iter().filter(|&&x| x != 0).count(),
        pcg_iterations: sol.stats.iterations,
        compliance: sol.compliance,
        von_mises: vm,
        displacement: sol.u,
    })
}

/// The channel and print fields of a design.
pub fn fields(
    surface: crate::Surface,
    design: &Design,
    sdf: &Grid3<f32>,
    shell_mm: f32,
    wall_mm: f32,
) -> (TpmsField, TpmsField) {
    let channel = TpmsField::new(surface, design, Form::Channel { shell_mm }, sdf);
    let print = channel.with_form(Form::Print { shell_mm, wall_mm });
    (channel, print)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Eq. 2: the part's peak stress gets α, a stress 1/8 of it 2α, none beyond P_max.
    #[test]
    fn the_initial_period_is_alpha_over_the_cube_root_of_rho() {
        let g = Grid3 {
            origin: Vec3::ZERO,
            spacing: 1.0,
            dims: [4, 1, 1],
            data: vec![8.0f32, 1.0, 0.0, 16.0],
        };
        let p = initial_period(&g, &[true, true, true, false], 8.0, 64.0);
        assert!((p.data[0] - 8.0).abs() < 1e-5);
        assert!((p.data[1] - 16.0).abs() < 1e-4);
        assert!((p.data[2] - 64.0).abs() < 1e-3);
        // Outside the part, above the inside's peak: clamped to α.
        assert!((p.data[3] - 8.0).abs() < 1e-5);
    }

    /// The masked smoothing keeps a constant field constant, void voxels included (they take
    /// their masked neighbours' mean).
    #[test]
    fn the_masked_smoothing_keeps_constants_and_extends_beyond_the_mask() {
        let dims = [9, 7, 5];
        let n = dims.iter().product();
        let mask: Vec<bool> = (0..n).map(|e| e % 9 < 6).collect();
        let g = Grid3 {
            origin: Vec3::ZERO,
            spacing: 1.0,
            dims,
            data: vec![3.0f32; n],
        };
        let s = smooth_masked(&g, &mask, 1.5);
        assert!(s.data.iter().all(|&v| (v - 3.0).abs() < 1e-4));
    }
}
