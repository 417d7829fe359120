//! The frame as a [`geom::infill::Infill`]: prepared once for the part (the initial frame,
//! Algorithm 1, the evaluation against the uniform frame), then its solid sliced as any
//! [`geom::field::Field`]; `report.json` and `history.csv` beside the slices.

use crate::evaluate::{Deformations, RandomLoads, picture, random_loads, uniform_of_volume};
use crate::initial::{InitialError, InitialOptions, initial_frame};
use crate::optimize::{OptimizeError, OptimizeOptions, optimize, volume};
use crate::solid::FrameSolid;
use crate::solid_fem::{SolidComparison, SolidFemError, SolidFemOptions};
use crate::stiffness::{StiffnessError, smallest_mode};
use geom::bvh::MeshBvh;
use geom::glam::Vec3;
use geom::infill::{DesignedInfill, FieldInfill, GpuFieldInfill, Infill};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// What the user asks of the frame.
#[derive(Clone, Debug, PartialEq)]
pub struct FrameOptions {
    /// Material of the printed solid as a share of the part's volume, in (0, 1).
    pub material_fraction: f64,
    /// The initial frame's sites and bounds.
    pub initial: InitialOptions,
    /// The optimisation (its budget is set from `material_fraction`).
    pub optimize: OptimizeOptions,
    /// Random loads of the evaluation (the paper: 4000).
    pub loads: usize,
    /// The voxel FEM of the printed solid against a uniformly hollowed part (Table 2).
    pub solid_fem: SolidFemOptions,
    /// Polled between the stages, at each outer iteration of the optimisation and before
    /// each solve of the voxel FEM: [`FrameInfillError::Cancelled`]. Default value: never.
    pub cancel: geom::process::Cancel,
}

impl Default for FrameOptions {
    fn default() -> Self {
        FrameOptions {
            material_fraction: 0.35,
            initial: InitialOptions::default(),
            optimize: OptimizeOptions::default(),
            loads: 4000,
            solid_fem: SolidFemOptions::default(),
            cancel: Default::default(),
        }
    }
}

/// Why the frame infill could not be made.
#[derive(Debug, thiserror::Error)]
pub enum FrameInfillError {
    /// A material fraction outside (0, 1).
    #[error("the material fraction must lie strictly between 0 and 1, got {0}")]
    Fraction(f64),
    /// The initial frame.
    #[error(transparent)]
    Initial(#[from] InitialError),
    /// The optimisation.
    #[error(transparent)]
    Optimize(OptimizeError),
    /// The stiffness or an eigen-solve of the evaluation.
    #[error(transparent)]
    Stiffness(#[from] StiffnessError),
    /// The voxel FEM of the printed solids.
    #[error(transparent)]
    SolidFem(SolidFemError),
    /// The design would allocate more than its bound ([`geom::budget`]).
    #[error(transparent)]
    Budget(#[from] geom::budget::OverBudget),
    /// Its cancel was asked; nothing was made.
    #[error("cancelled")]
    Cancelled,
}

/// The most sites a frame may have: 20 000. The optimisation's cost grows faster than the
/// nodes (5 000 take 7 minutes on 2 cores, BENCHMARKS.md).
pub const MAX_SITES: f64 = 20_000.0;

/// What the design would allocate ([`geom::budget`]): the sites and their CVT samples, and
/// the judge's elements of the printed solid.
pub fn needs(o: &FrameOptions) -> Vec<geom::budget::Need> {
    use geom::budget::Need;
    let sites = o.initial.sites as f64;
    vec![
        Need::new(
            "the frame's sites",
            sites,
            MAX_SITES,
            4000.0,
            "use fewer --frame-sites",
        ),
        Need::new(
            "the frame's CVT samples",
            sites * o.initial.samples_per_site as f64,
            1e9,
            24.0,
            "use fewer --frame-sites",
        ),
        Need::new(
            "the judge's elements of the printed frame",
            o.solid_fem.judge.max_elements as f64,
            2e8,
            500.0,
            "use fewer --frame-fem-elements",
        ),
    ]
}

impl From<OptimizeError> for FrameInfillError {
    fn from(e: OptimizeError) -> FrameInfillError {
        match e {
            OptimizeError::Cancelled => FrameInfillError::Cancelled,
            e => FrameInfillError::Optimize(e),
        }
    }
}

impl From<SolidFemError> for FrameInfillError {
    fn from(e: SolidFemError) -> FrameInfillError {
        match e {
            SolidFemError::Judge {
                source: fem::judge::JudgeError::Cancelled,
                ..
            } => FrameInfillError::Cancelled,
            e => FrameInfillError::SolidFem(e),
        }
    }
}

/// `report.json`: the frame, λ*_min before and after, Table 1 for the uniform and the
/// optimised frame, and each stage's time.
#[derive(Clone, Debug, Serialize)]
pub struct FrameReport {
    /// Frame nodes.
    pub nodes: usize,
    /// Frame beams.
    pub beams: usize,
    /// λ*_min of the initial frame (radii at their lower bounds), N/mm.
    pub lambda_min_initial: f64,
    /// λ*_min of the optimised frame, N/mm.
    pub lambda_min_final: f64,
    /// The frame's material volume (eq. 6) over the part's, the budget's share.
    pub volume_fraction: f64,
    /// The printed solid's volume, mm³ (Monte Carlo: the share of 200 000 uniform points of
    /// the part's box inside both the part and the solid; its standard error is below 0.3 %
    /// of the part's volume).
    pub solid_volume_mm3: f64,
    /// The share of that volume in the shell H_S (the rest is struts alone), from the same
    /// points.
    pub shell_share: f64,
    /// The initial frame: its CVT, the tetrahedra kept and the unsound nodes dropped, its
    /// worst node valence, spread and tetrahedron quality (Table 1's uniform frame is it).
    pub initial: crate::initial::InitialReport,
    /// The topology clean-up after the optimisation.
    pub cleanup: crate::cleanup::Cleanup,
    /// The uniform-radius frame of the same volume under the random loads.
    pub uniform: Deformations,
    /// The optimised frame under the same loads.
    pub optimised: Deformations,
    /// Random loads of 10 N evaluated.
    pub loads: usize,
    /// `deformation_frame.png`: the uniform frame (left) and the optimised one under the
    /// load that deforms the uniform frame most, as an index into the loads; its colour scale
    /// runs from 0 to `frame_picture_scale_mm`.
    pub frame_pictured_load: usize,
    /// The top of `deformation_frame.png`'s colour scale, mm.
    pub frame_picture_scale_mm: f64,
    /// Table 2: the printed solid against a uniformly hollowed part of the same volume in
    /// voxel FEM, under the first of the same loads (`deformation_solid.png` pictures one).
    pub voxel_fem: SolidComparison,
    /// Seconds of the initial frame (CVT and Delaunay).
    pub initial_s: f64,
    /// Seconds of the optimisation.
    pub optimisation_s: f64,
    /// Seconds of the frame evaluation (random loads, Table 1).
    pub evaluation_s: f64,
    /// Seconds to build the printed solid's lookup grid ([`FrameSolid::new`]).
    pub solid_s: f64,
    /// Seconds of the voxel FEM of the solids (Table 2).
    pub voxel_fem_s: f64,
}

/// The frame infill of a part.
pub struct FrameInfill {
    /// The solid as a field infill, on the GPU when one was given.
    field: Box<dyn Infill>,
    report: FrameReport,
    history: Vec<crate::optimize::Iteration>,
    r_min: f64,
    /// `deformation_frame.png` and `deformation_solid.png`.
    pictures: [Vec<u8>; 2],
}

impl FrameInfill {
    /// Optimises the frame of the part of `surface` and makes its solid, evaluated through
    /// its WGSL kernel on `gpu` when one is given; `progress` is told each stage's name as it
    /// starts. A cancel asked in `o.cancel` stops it at the next poll with
    /// [`FrameInfillError::Cancelled`].
    pub fn new(
        surface: Arc<MeshBvh>,
        o: &FrameOptions,
        gpu: Option<&'static geom::gpu::Gpu>,
        told: &dyn Fn(&str),
    ) -> Result<FrameInfill, FrameInfillError> {
        geom::budget::check(&needs(o))?;
        let progress = o.cancel.polled(told, || FrameInfillError::Cancelled);
        let f = o.material_fraction;
        if !(f > 0.0 && f < 1.0) {
            return Err(FrameInfillError::Fraction(f));
        }
        let solid = surface.mesh().signed_volume();
        progress("initial frame (constrained CVT, Delaunay)")?;
        let t = Instant::now();
        let (m0, initial) = initial_frame(&surface, &o.initial)?;
        let initial_s = t.elapsed().as_secs_f64();
        progress("optimisation (λ*_min, MMA)")?;
        let t = Instant::now();
        let oo = OptimizeOptions {
            budget_mm3: f * solid,
            cancel: o.cancel.clone(),
            ..o.optimize.clone()
        };
        let r = optimize(
            &surface,
            m0.clone(),
            o.initial.r_min,
            o.initial.slenderness,
            &oo,
        )?;
        progress("topology clean-up")?;
        let (model, cleanup) = crate::cleanup::clean(
            &surface,
            r.model.clone(),
            oo.material,
            &crate::cleanup::CleanupOptions {
                min_length: 4.0 * o.initial.r_min,
                eps: 0.01,
                r_min: o.initial.r_min,
                slenderness: o.initial.slenderness,
                test_points: oo.test_points,
            },
        )?;
        // Interleaved (as the paper's abstract says): the material the clean-up freed goes back
        // into the struts that are left.
        let again = optimize(&surface, model, o.initial.r_min, o.initial.slenderness, &oo)?;
        let r = crate::optimize::Optimized {
            lambda_initial: r.lambda_initial,
            history: r.history.into_iter().chain(again.history).collect(),
            ..again
        };
        let optimisation_s = t.elapsed().as_secs_f64();
        progress("evaluation (random loads)")?;
        let t = Instant::now();
        let v = volume(&r.model);
        let uniform = uniform_of_volume(&m0, v);
        let (lu, _) = smallest_mode(&uniform, oo.material)?;
        // One set of loads on the initial frame's surface nodes, moved onto the optimised one.
        let loads = RandomLoads::new(&uniform, o.loads, 1);
        let on_uniform = random_loads(&uniform, oo.material, lu, &loads)?;
        let on_optimised = random_loads(&r.model, oo.material, r.lambda_final, &loads)?;
        let k = on_uniform.worst_load;
        let (frame_png, frame_scale) = picture(
            &[
                (&uniform, k, "UNIFORM FRAME"),
                (&r.model, k, "OPTIMISED FRAME"),
            ],
            &loads,
            oo.material,
        )?;
        let evaluation_s = t.elapsed().as_secs_f64();
        progress("voxel FEM of the solid against a uniform hollowing (fem's judge)")?;
        let t = Instant::now();
        let solid_field = FrameSolid::new_polled(&r.model, &surface, &o.cancel)
            .ok_or(FrameInfillError::Cancelled)?;
        let solid_s = t.elapsed().as_secs_f64();
        let (solid_volume_mm3, shell_share) = solid_volume(&surface, &solid_field, 200_000);
        let t = Instant::now();
        let (voxel_fem, solid_png) = crate::solid_fem::compare(
            &surface,
            &solid_field,
            &loads,
            [k, on_optimised.worst_load],
            o.initial.r_min,
            oo.material,
            &SolidFemOptions {
                judge: fem::judge::JudgeOptions {
                    cancel: o.cancel.clone(),
                    ..o.solid_fem.judge.clone()
                },
                ..o.solid_fem.clone()
            },
        )?;
        let report = FrameReport {
            nodes: r.model.nodes.len(),
            beams: r.model.beams.len(),
            lambda_min_initial: r.lambda_initial,
            lambda_min_final: r.lambda_final,
            initial,
            cleanup,
            volume_fraction: v / solid,
            solid_volume_mm3,
            shell_share,
            uniform: on_uniform.deformations,
            optimised: on_optimised.deformations,
            loads: o.loads,
            frame_pictured_load: k,
            frame_picture_scale_mm: frame_scale,
            voxel_fem,
            initial_s,
            optimisation_s,
            evaluation_s,
            solid_s,
            voxel_fem_s: t.elapsed().as_secs_f64(),
        };
        let params = serde_json::json!({
            "material_fraction": f,
            "sites": o.initial.sites,
            "r_min_mm": o.initial.r_min,
            "r_max_mm": oo.r_max,
            "slenderness": o.initial.slenderness,
            "nodes": report.nodes,
            "beams": report.beams,
            "lambda_min_final": report.lambda_min_final,
        });
        // Through its kernel on the GPU when one is given, its CPU twin otherwise.
        let field: Box<dyn Infill> = Box::new(GpuFieldInfill(FieldInfill {
            gpu,
            ..FieldInfill::new(solid_field, "frame", params)
        }));
        Ok(FrameInfill {
            field,
            report,
            history: r.history,
            r_min: o.initial.r_min,
            pictures: [frame_png.png(), solid_png.png()],
        })
    }

    /// What `report.json` says.
    pub fn report(&self) -> &FrameReport {
        &self.report
    }
}

/// The volume of the part of `surface` inside `solid`, by `n` uniform points of its box
/// (seeded: the same every run).
fn solid_volume(surface: &MeshBvh, solid: &FrameSolid, n: usize) -> (f64, f64) {
    use geom::field::Field;
    use rayon::prelude::*;
    let b = surface.mesh().bounds();
    let (lo, size) = (b.min, b.size());
    let mut rng = crate::initial::Rng(0x2545_F491_4F6C_DD1D);
    let mut u = move || rng.next() as f32;
    let points: Vec<Vec3> = (0..n)
        .map(|_| lo + size * Vec3::new(u(), u(), u()))
        .collect();
    let (hits, shell) = points
        .par_iter()
        .filter(|&&p| surface.inside(p) && solid.eval(p) < 0.0)
        .map(|&p| (1usize, (solid.shell(p) < 0.0) as usize))
        .reduce(|| (0, 0), |a, b| (a.0 + b.0, a.1 + b.1));
    (
        hits as f64 / n as f64 * (size.x * size.y * size.z) as f64,
        shell as f64 / hits.max(1) as f64,
    )
}

impl FrameInfill {
    /// The files it writes beside the slices, by name.
    pub fn files(&self) -> Vec<(String, Vec<u8>)> {
        let report = serde_json::to_string_pretty(&self.report).expect("plain numbers") + "\n";
        let mut csv = String::from("iteration,lambda_min_n_per_mm,volume_mm3,accepted\n");
        for (k, it) in self.history.iter().enumerate() {
            csv += &format!("{k},{:e},{},{}\n", it.lambda, it.volume, it.accepted);
        }
        vec![
            ("report.json".into(), report.into_bytes()),
            ("history.csv".into(), csv.into_bytes()),
            ("deformation_frame.png".into(), self.pictures[0].clone()),
            ("deformation_solid.png".into(), self.pictures[1].clone()),
        ]
    }

    /// The design as the slicer's infill: its solid, sliced through its field (on the GPU
    /// when one was given), with [`Self::files`] beside the slices.
    pub fn into_infill(self) -> DesignedInfill {
        DesignedInfill {
            files: self.files(),
            pillar_radius: self.r_min,
            name: "frame".into(),
            solid: self.field,
        }
    }
}
