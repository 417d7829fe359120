//! The initial design (§4.1.1): the von Mises stress of the solid part under the load case by
//! `fem`'s voxel FEM, smoothed and normalised to ρ ∈ (0, 1], then P(x) = α/ρ^(1/3) (eq. 2),
//! γ = 1 and the uniform initial width W₀; and the judge (`fem::judge`) of a channel design,
//! printed PLA and injected epoxy (§5) each read on its own, that the report and the
//! optimisation use.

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
/// the voxel stress is singular: it grows without bound as the voxels shrink; gravity aside).
fn at_bc(m: &VoxelModel, load: &LoadCase) -> Vec<bool> {
    m.elements_touching(&load.singular_nodes(m))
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
    let max_off_bc_mpa = max_off(&vm, &at_bc(&m, load));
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

/// The injected part as [`fem::judge`] sees it: printed walls, injected channel and void
/// each resolved at the judge's h, each material's stress read on its own.
#[derive(Clone, Debug)]
pub struct Injected {
    /// The judge's verdict (the fine and the 2h resolution, the pick and its note), without
    /// its element fields.
    pub verdict: fem::judge::Verdict,
    /// The print's (PLA's) largest von Mises stress off the supports and loads, MPa, at h.
    pub print_mpa: f64,
    /// The channel's (epoxy's) largest, MPa, at h.
    pub channel_mpa: f64,
    /// What the rounds steer by, in the print's MPa: χ · max(σ_print/χ, σ_channel/χ_channel)
    /// off the supports and loads (the print's stress unless the channel is nearer its own
    /// limit).
    pub max_off_bc_von_mises_mpa: f64,
    /// The largest element von Mises stress, either material, supports and loads included,
    /// MPa.
    pub max_von_mises_mpa: f64,
    /// The mean of the largest 1 % of the element stresses, MPa (the paper's Fig. 6 measure).
    pub top1_mean_von_mises_mpa: f64,
    /// The same utilisation per element of the design grid ([`FemGrid`]): the largest of the
    /// judge's elements off the supports and loads whose centre lies in it, MPa (NaN, unknown,
    /// where none is): where the rounds raise widths and lengthen periods.
    pub von_mises: Vec<f32>,
    /// fᵀu, N·mm.
    pub compliance: f64,
    /// The fine displacement: the next round's judge starts its PCG from it.
    pub displacement: Option<std::sync::Arc<Vec<f64>>>,
}

impl Injected {
    /// Whether the part is below `chi` (the print's χ; the channel's against its own limit):
    /// measured so, not a material that no element off the supports and loads reads at 0.
    pub fn below(&self, chi: f64) -> bool {
        self.verdict.fine.unmeasured.is_empty() && self.max_off_bc_von_mises_mpa <= chi
    }
}

/// Judges the injected part of `surface`: material 1 where `print` is negative (PLA),
/// material 2 where `channel` is (the injected epoxy), void elsewhere, under `load`, with
/// `judge` (its `keep_stress` and `guess` are set here; `guess` is the last round's
/// [`Injected::displacement`]). `limits` are the materials' limits, MPa, whose ratio weighs the
/// channel's stress against the print's.
#[allow(clippy::too_many_arguments)]
pub fn injected_stress(
    grid: &FemGrid,
    surface: &MeshBvh,
    print: &TpmsField,
    channel: &TpmsField,
    load: &LoadCase,
    materials: [&Material; 2],
    limits: [f64; 2],
    judge: &fem::judge::JudgeOptions,
    guess: Option<std::sync::Arc<Vec<f64>>>,
) -> Result<Injected, TpmsError> {
    use fem::judge::{JudgeOptions, Loading, Solid};
    let b = surface.mesh().bounds();
    let material_at = |p: [f64; 3]| {
        let q = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
        if !surface.inside(q) {
            0
        } else if channel.eval(q) < 0.0 {
            2
        } else if print.eval(q) < 0.0 {
            1
        } else {
            0
        }
    };
    let solid = Solid {
        bounds: (b.min.as_dvec3().to_array(), b.max.as_dvec3().to_array()),
        material_at: &material_at,
        materials: materials.iter().map(|&m| m.clone()).collect(),
        voxels: None,
    };
    // The materials are the design's (the load case's, when it names them, were read into
    // them already): a case naming one would replace the two-material table.
    let case = LoadCase {
        materials: Vec::new(),
        ..load.clone()
    };
    let o = JudgeOptions {
        keep_stress: true,
        guess,
        ..judge.clone()
    };
    let mut verdict = fem::judge::judge(&solid, &Loading::Case(&case), &o)?;
    let stress = verdict.fine.stress.take().expect("kept");
    let displacement = verdict.fine.displacement.take();
    let weight = [1.0, limits[0] / limits[1]];
    let utilisation = |e: usize| {
        let m = stress.material[e] as usize;
        (m > 0).then(|| stress.von_mises[e] as f64 * weight[m - 1])
    };
    let at = |c: &fem::judge::Convergence| c.fine;
    let print_mpa = verdict.max_von_mises.first().map_or(0.0, at);
    let channel_mpa = verdict.max_von_mises.get(1).map_or(0.0, at);
    // The judge's elements off the supports and loads, onto the design grid's cells; a cell
    // none of them lies in (the supports' and loads' band, void) is unknown: NaN, which the
    // rounds neither raise nor lengthen by.
    let [nx, ny, nz] = grid.dims;
    let [ex, ey, _] = stress.dims;
    let mut steer = vec![f32::NAN; grid.inside.data.len()];
    for e in 0..stress.material.len() {
        let Some(u) = utilisation(e).filter(|_| !stress.at_bc[e]) else {
            continue;
        };
        let ijk = [e % ex, e / ex % ey, e / (ex * ey)];
        let cell: [usize; 3] = std::array::from_fn(|a| {
            let c = stress.origin[a] + stress.h * (ijk[a] as f64 + 0.5);
            let o = grid.origin.to_array()[a] as f64;
            ((c - o) / grid.h as f64)
                .round()
                .clamp(0.0, [nx, ny, nz][a] as f64 - 1.0) as usize
        });
        let s = &mut steer[(cell[2] * ny + cell[1]) * nx + cell[0]];
        *s = s.max(u as f32);
    }
    let mut sorted: Vec<f32> = stress
        .von_mises
        .iter()
        .copied()
        .filter(|&v| v > 0.0)
        .collect();
    sorted.sort_by(|a, b| b.total_cmp(a));
    let top = (sorted.len() / 100).max(1).min(sorted.len());
    Ok(Injected {
        print_mpa,
        channel_mpa,
        max_off_bc_von_mises_mpa: print_mpa.max(channel_mpa * weight[1]),
        max_von_mises_mpa: sorted.first().copied().unwrap_or(0.0) as f64,
        top1_mean_von_mises_mpa: if top > 0 {
            sorted[..top].iter().map(|&v| v as f64).sum::<f64>() / top as f64
        } else {
            0.0
        },
        von_mises: steer,
        compliance: verdict.compliance.fine,
        displacement,
        verdict,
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
