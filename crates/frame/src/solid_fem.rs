//! The printed solids judged (§5, Table 2 and Fig. 5): the frame's solid (shell + struts)
//! against a uniformly hollowed part of the same volume, under the same random loads as the
//! frame's evaluation, through `fem::judge` — one resolution for both, picked from the
//! thinnest designed wall (2 r̲: the struts at their lower radius and the shell at its
//! thinnest) and the element budget, with every answer at h and at 2h.
//!
//! Both solids are voxelised at element centres at the judge's h: the frame's where the part
//! and its field are inside (its largest face-connected piece kept); the hollowing's as many
//! of the part's inside voxels, those nearest its surface (ties in index order), so the two
//! volumes are equal voxel for voxel; at 2h the hollowing is the part within that depth t of
//! its surface.
//!
//! The loads are the frame evaluation's: a force at each of the frame's surface nodes, each
//! acting on the solid's surface nodes within [`PATCH_MM`] of it (a fingertip's contact, and
//! a load whose displacement converges as the voxels shrink, where a point load's does not),
//! equilibrated at the patches' centroids and scaled to 10 N there, so both solids, at both
//! resolutions, carry the same load. The body floats (3-2-1, no reaction). A load's
//! deformation is the largest nodal displacement of the solid. The loads judged are the one
//! that deforms the uniform frame most (pictured in `deformation_solid.png`), the one that
//! deforms the optimised frame most, then the first others in order.

use crate::evaluate::RandomLoads;
use fem::beam::BeamMaterial;
use fem::judge::{JudgeError, JudgeOptions, Loading, Solid, Verdict, Voxels, judge};
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::render::{Image, View, colour_bar, colour_map};
use rayon::prelude::*;
use serde::Serialize;

/// How the solids are judged.
#[derive(Clone, Debug, PartialEq)]
pub struct SolidFemOptions {
    /// How many of the frame's loads the solids get (see the module docs for which).
    /// Default value: 4 (each is one solve of each solid at each resolution).
    pub loads: usize,
    /// The judge: its element budget caps the resolution (default: 1 500 000 elements of
    /// the part's box, 2 across the thinnest wall — displacements only, which this element
    /// gives within 1–2 % at 1–2 across; `fem::judge`), solves to a relative residual of
    /// 1e-5 (a largest displacement to about that).
    pub judge: JudgeOptions,
}

impl Default for SolidFemOptions {
    fn default() -> Self {
        SolidFemOptions {
            loads: 4,
            judge: JudgeOptions {
                elements_across: 2.0,
                solve: fem::SolveOptions {
                    tol: 1e-5,
                    ..Default::default()
                },
                ..Default::default()
            },
        }
    }
}

/// One solid's deformations over the loads (Table 2's rows), at the judge's h and at 2h.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct SolidDeformations {
    /// Mean over the loads of the largest nodal displacement, mm.
    pub mean_deformation_mm: f64,
    /// Largest nodal displacement under any of the loads, mm.
    pub max_deformation_mm: f64,
    /// The same mean at 2h, mm.
    pub coarse_mean_deformation_mm: f64,
    /// The same max at 2h, mm.
    pub coarse_max_deformation_mm: f64,
    /// |max − coarse max| / max: the max's convergence figure.
    pub max_change: f64,
    /// PCG iterations of its solves at h and at 2h, summed over the loads.
    pub pcg_iterations: [usize; 2],
    /// Seconds of its judging at h and at 2h.
    pub seconds: [f64; 2],
}

impl SolidDeformations {
    fn of(v: &Verdict) -> SolidDeformations {
        SolidDeformations {
            mean_deformation_mm: v.mean_displacement.fine,
            max_deformation_mm: v.max_displacement.fine,
            coarse_mean_deformation_mm: v.mean_displacement.coarse,
            coarse_max_deformation_mm: v.max_displacement.coarse,
            max_change: v.max_displacement.change,
            pcg_iterations: [
                v.fine.iterations,
                v.coarse.as_ref().map_or(0, |c| c.iterations),
            ],
            seconds: [v.fine.seconds, v.coarse.as_ref().map_or(0.0, |c| c.seconds)],
        }
    }
}

/// Table 2: the uniformly hollowed part and the frame's solid under the same loads.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct SolidComparison {
    /// The judge's voxel edge, mm (the check's is twice it).
    pub voxel_mm: f64,
    /// The thinnest designed wall the edge was picked from, mm.
    pub wall_mm: f64,
    /// Elements across it.
    pub elements_across: f64,
    /// Whether the walls are resolved; when not, `note` says why (the budget).
    pub resolved: bool,
    /// Why not resolved, or what failed at 2h.
    pub note: Option<String>,
    /// Loads of 10 N applied to each solid.
    pub loads: usize,
    /// Which of the frame's loads, in order.
    pub load_indices: Vec<usize>,
    /// The frame solid's volume in the voxel model at h, mm³.
    pub frame_volume_mm3: f64,
    /// The uniformly hollowed part's at h, mm³.
    pub hollowing_volume_mm3: f64,
    /// Frame solid left out as not face-connected to its main piece at h, mm³.
    pub dropped_mm3: f64,
    /// Hollowing left out the same way, mm³ (its volume is the frame's less this).
    pub hollowing_dropped_mm3: f64,
    /// The uniform hollowing's wall thickness, mm.
    pub hollowing_wall_mm: f64,
    /// The uniformly hollowed part.
    pub uniform_hollowing: SolidDeformations,
    /// The frame's solid.
    pub optimised: SolidDeformations,
    /// (optimised max − hollowing max) / hollowing max at h: negative when the frame's
    /// solid deforms less.
    pub max_difference: f64,
    /// The same at 2h.
    pub coarse_max_difference: f64,
    /// Seconds of the judge, both solids, both resolutions.
    pub seconds: f64,
    /// The load pictured in `deformation_solid.png`, as an index into the frame's loads.
    pub pictured_load: usize,
    /// The colour scale of that picture: 0 to this, mm.
    pub picture_scale_mm: f64,
}

/// Why the solids could not be judged.
#[derive(Debug, thiserror::Error)]
pub enum SolidFemError {
    /// The judge.
    #[error("the voxel FEM of the {solid} solid: {source}")]
    Judge {
        /// Which solid.
        solid: &'static str,
        /// Why.
        source: JudgeError,
    },
}

/// The radius of the patch a frame node's force acts on, mm.
pub const PATCH_MM: f64 = 2.0;

/// Table 2 and the Fig. 5 picture: the frame's `solid` and the uniformly hollowed part of the
/// same volume, under `o.loads` of `loads` (`worst`: the loads that deform the uniform and
/// the optimised frame most, judged first); `r_min` is the struts' lower radius bound.
pub fn compare(
    surface: &MeshBvh,
    solid: &impl Field,
    loads: &RandomLoads,
    worst: [usize; 2],
    r_min: f64,
    material: BeamMaterial,
    o: &SolidFemOptions,
) -> Result<(SolidComparison, Image), SolidFemError> {
    let t = std::time::Instant::now();
    let nu = material.e / (2.0 * material.g) - 1.0;
    let materials = vec![fem::Material::new("print", material.e, nu)];
    let v3 = |p: [f64; 3]| Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
    let (bounds, in_frame) = fem::judge::printed_in_part(surface, solid);
    let frame_solid = Solid {
        bounds,
        material_at: &in_frame,
        materials: materials.clone(),
        voxels: None,
    };
    let err = |solid| move |source| SolidFemError::Judge { solid, source };
    // The loads: the two worst first, then the others in order.
    let mut chosen: Vec<usize> = Vec::new();
    for k in worst.into_iter().chain(0..loads.count) {
        if chosen.len() >= o.loads.min(loads.count) {
            break;
        }
        if !chosen.contains(&k) {
            chosen.push(k);
        }
    }
    let forces: Vec<Vec<[f64; 3]>> = chosen.iter().map(|&k| loads.forces(k)).collect();
    let loading = Loading::Patches {
        points: &loads.points,
        forces: &forces,
        radius_mm: PATCH_MM,
        scale_n: 10.0,
    };
    let jo = JudgeOptions {
        wall_mm: Some(2.0 * r_min),
        keep_field: true,
        ..o.judge.clone()
    };
    let framed = judge(&frame_solid, &loading, &jo).map_err(err("frame"))?;
    let h = framed.pick.h_mm;
    // The hollowing at h: the frame's count of voxels (its main piece), the inside voxel
    // centres nearest the surface (ties in index order). At 2h: within the n-th's depth.
    let n = framed.fine.elements;
    let (origin, dims) = fem::judge::grid_of(bounds, h);
    let centre = Vec3::new(origin[0] as f32, origin[1] as f32, origin[2] as f32)
        + Vec3::splat(0.5 * h as f32);
    let sdf = geom::grid::sdf(surface, centre, h as f32, dims, f32::INFINITY);
    let mut inside: Vec<usize> = (0..sdf.data.len()).filter(|&v| sdf.data[v] < 0.0).collect();
    inside.par_sort_unstable_by(|&x, &y| sdf.data[y].total_cmp(&sdf.data[x]).then(x.cmp(&y)));
    inside.truncate(n);
    let wall = inside.last().map_or(0.0, |&v| -sdf.data[v]);
    let mut hollow_voxels = vec![0u8; sdf.data.len()];
    for v in inside {
        hollow_voxels[v] = 1;
    }
    let in_hollow = |p: [f64; 3]| {
        let q = v3(p);
        (surface.inside(q) && surface.closest(q, wall).is_some_and(|c| c.distance <= wall)) as u8
    };
    let hollow_solid = Solid {
        bounds,
        material_at: &in_hollow,
        materials,
        voxels: Some(Voxels {
            h,
            material: &hollow_voxels,
        }),
    };
    let hollow = judge(
        &hollow_solid,
        &loading,
        &JudgeOptions {
            h_mm: Some(h),
            ..jo
        },
    )
    .map_err(err("uniformly hollowed"))?;
    // Fig. 5: both solids' surfaces under the first load.
    let positions = &surface.mesh().positions;
    let on_surface = |v: &Verdict| -> Vec<f32> {
        let field = v.fine.field.as_ref().expect("kept");
        positions
            .par_iter()
            .map(|p| field.at(p.as_dvec3().to_array()))
            .collect()
    };
    let (vh, vf) = (on_surface(&hollow), on_surface(&framed));
    let scale = vh.iter().chain(&vf).copied().fold(0.0f32, f32::max);
    let picture = Image::beside(
        &[
            colour_map(surface.mesh(), &vh, [0.0, scale], View::FRONT, 400)
                .titled("UNIFORM HOLLOWING"),
            colour_map(surface.mesh(), &vf, [0.0, scale], View::FRONT, 400).titled("FRAME SOLID"),
            colour_bar(400, [0.0, scale as f64], "mm").titled("DISPLACEMENT"),
        ],
        [255; 4],
    );
    let (uh, uf) = (
        SolidDeformations::of(&hollow),
        SolidDeformations::of(&framed),
    );
    let diff = |f: f64, h: f64| (f - h) / h;
    // The frame's note (the wall at its pick, which names the budget; no answer at 2h), and
    // the hollowing's when it has no answer at 2h.
    let note = match (&framed.note, hollow.coarse.is_none()) {
        (a, true) => Some(format!(
            "{}hollowing: {}",
            a.as_ref().map_or(String::new(), |a| format!("{a}; ")),
            hollow.note.clone().unwrap_or_default()
        )),
        (a, false) => a.clone(),
    };
    Ok((
        SolidComparison {
            voxel_mm: h,
            wall_mm: framed.pick.wall_mm,
            elements_across: framed.pick.elements_across,
            resolved: framed.pick.resolved,
            note,
            loads: chosen.len(),
            load_indices: chosen.clone(),
            frame_volume_mm3: framed.fine.volume_mm3,
            hollowing_volume_mm3: hollow.fine.volume_mm3,
            dropped_mm3: framed.fine.dropped_mm3,
            hollowing_wall_mm: wall as f64,
            hollowing_dropped_mm3: hollow.fine.dropped_mm3,
            max_difference: diff(uf.max_deformation_mm, uh.max_deformation_mm),
            coarse_max_difference: diff(uf.coarse_max_deformation_mm, uh.coarse_max_deformation_mm),
            uniform_hollowing: uh,
            optimised: uf,
            seconds: t.elapsed().as_secs_f64(),
            pictured_load: chosen[0],
            picture_scale_mm: scale as f64,
        },
        picture,
    ))
}
