//! The TPMS injection channel as a [`geom::infill::Infill`]: designed once for the part (the
//! solid part's stress, the initial period of eq. 2, the uniform initial width, then rounds
//! steered by [`fem::judge`] of the injected part, its walls resolved and its print and
//! channel read against their own limits, and the same judge of a uniform channel of the
//! same injected volume, the channel's components), then its print (the shell and the
//! channel walls) sliced as any [`geom::field::Field`]; `report.json`, `history.csv`,
//! `history.png` and `stress.json` (the output's stress on the solid part's FEM grid) beside
//! the slices.

use crate::TpmsError;
use crate::connect::{self, LabelGrid, RepairOptions};
use crate::design::{self, FemGrid, Injected};
use crate::field::{Design, Surface, TpmsField};
use crate::support::{self, SupportFix};
use fem::Material;
use fem::loadcase::LoadCase;
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::grid::Grid3;
use geom::infill::{DesignedInfill, FieldInfill, GpuFieldInfill, Infill};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// What the user asks of the channel; defaults are the paper's (§4–§5) where it gives them.
#[derive(Clone, Debug)]
pub struct TpmsOptions {
    /// The surface. Default value: Schwarz P (§4.1).
    pub surface: Surface,
    /// α, the smallest period, mm (eq. 2). Default value: 8.
    pub alpha_mm: f32,
    /// The largest period, mm: ρ is clamped to (α/P_max)³ so that unstressed regions keep a
    /// finite period. Default value: 64 (the top of the paper's Fig. 6 sampling, 65 mm).
    pub max_period_mm: f32,
    /// W₀, the initial channel width, mm (§4.1.1). Default value: 2.
    pub width_mm: f32,
    /// The printed shell between the channel and the outside, mm (§5). Default value: 0.8.
    pub shell_mm: f32,
    /// The printed wall around the channel, mm (§5: "the thickness of the TPMS shell").
    /// Default value: 0.8.
    pub wall_mm: f32,
    /// The standard deviation of the Gaussian that smooths the stress, mm (the paper smooths
    /// without saying how). Default value: α/2 = 4.
    pub smoothing_mm: f32,
    /// FEM elements along the part's longest side. Default value: 40 (the paper: 70).
    pub fem_voxels: usize,
    /// The channel-labelling voxel, mm, at least (the labelling, the repair of eq. 4 and the
    /// overhang check of eq. 6 sample the channel on it; it is coarsened to the longest side
    /// over 200, the paper's 200³ channel grid of §4.3, on parts over 100 mm). Default value:
    /// 0.5.
    pub label_voxel_mm: f32,
    /// Seeded points for the volumes. Default value: 200 000.
    pub volume_samples: usize,
    /// The distance grid's spacing, mm. Default value: 0.4 (half the shell).
    pub sdf_spacing_mm: f32,
    /// The width optimisation; its `max_rounds` bounds all rounds of Algorithm 1.
    pub width: crate::optimize::WidthOptions,
    /// The period optimisation (eq. 10).
    pub period: crate::optimize::PeriodOptions,
    /// The connectivity repair (eq. 4).
    pub repair: RepairOptions,
    /// The self-support correction (eq. 6).
    pub support: crate::support::SupportOptions,
    /// The width bound of eq. 8–9 (less one wall T_wall).
    pub medial: crate::medial::MedialOptions,
    /// The entry holes and air vents (§4.3).
    pub injection: crate::injection::InjectionOptions,
    /// The judge of every round and of the uniform channel ([`fem::judge`]): the printed
    /// walls, the injected channel and the void resolved at its h, each material's stress read
    /// on its own. Its `wall_mm`, when not set, is the thinnest of the shell, the channel wall
    /// and W₀ (the walls where the part yields); its cancel is the design's. Default value:
    /// 3 elements across (the element-centre stress reads (n − 1)/n of a bending surface's),
    /// at most 1 500 000 elements (the verdict says when that leaves the walls unresolved),
    /// multigrid PCG only (the injected part is bulky: its sparse factor never fits, and the
    /// symbolic analysis that finds so took a third of a judge; PCG converges in about 50
    /// iterations), and each element's stress the mean over 0.4 mm (half a wall) of its own
    /// material ([`fem::judge::JudgeOptions::average_mm`]): the element-centre maximum sits at
    /// the voxels' staircase corners and rose 44 % when h halved on the 12 mm cube.
    pub judge: fem::judge::JudgeOptions,
    /// The printed material when the load case names none. Default value: PLA (E = 1200 MPa,
    /// ν = 0.35, χ = 20 MPa, §5).
    pub print: Material,
    /// The injected material when the load case names no second one. Default value: epoxy
    /// (E = 2400 MPa, ν = 0.35, §5; its limit 70 MPa, the epoxy's yield strength in the
    /// paper's Table 1).
    pub channel: Material,
    /// Polled at every stage and round: when it asks, the design stops with
    /// [`TpmsError::Cancelled`]. Default value: never.
    pub cancel: geom::process::Cancel,
}

impl Default for TpmsOptions {
    fn default() -> Self {
        TpmsOptions {
            surface: Surface::SchwarzP,
            alpha_mm: 8.0,
            max_period_mm: 64.0,
            width_mm: 2.0,
            shell_mm: 0.8,
            wall_mm: 0.8,
            smoothing_mm: 4.0,
            fem_voxels: 40,
            label_voxel_mm: 0.5,
            volume_samples: 200_000,
            width: crate::optimize::WidthOptions::default(),
            period: crate::optimize::PeriodOptions::default(),
            repair: RepairOptions::default(),
            support: crate::support::SupportOptions::default(),
            medial: crate::medial::MedialOptions::default(),
            injection: crate::injection::InjectionOptions::default(),
            sdf_spacing_mm: 0.4,
            print: Material {
                yield_mpa: Some(20.0),
                ..Material::new("PLA", 1200.0, 0.35)
            },
            channel: Material {
                yield_mpa: Some(70.0),
                ..Material::new("epoxy", 2400.0, 0.35)
            },
            judge: fem::judge::JudgeOptions {
                elements_across: 3.0,
                average_mm: Some(0.4),
                direct_max_factor: 0,
                ..Default::default()
            },
            cancel: Default::default(),
        }
    }
}

impl TpmsOptions {
    /// Refuses values out of range, naming them.
    pub fn check(&self) -> Result<(), TpmsError> {
        let bad = |what, why, value: f32| {
            Err(TpmsError::Option {
                what,
                why,
                value: value as f64,
            })
        };
        for (what, v) in [
            ("the smallest period α (mm)", self.alpha_mm),
            ("the channel width W₀ (mm)", self.width_mm),
            ("the smoothing σ (mm)", self.smoothing_mm),
            ("the labelling voxel (mm)", self.label_voxel_mm),
            ("the distance grid's spacing (mm)", self.sdf_spacing_mm),
        ] {
            if !(v > 0.0 && v.is_finite()) {
                return bad(what, "positive", v);
            }
        }
        if !(self.max_period_mm >= self.alpha_mm && self.max_period_mm.is_finite()) {
            return bad("the largest period (mm)", "at least α", self.max_period_mm);
        }
        for (what, v) in [
            ("the shell (mm)", self.shell_mm),
            ("the channel wall (mm)", self.wall_mm),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(what, "zero or positive", v);
            }
        }
        if self.fem_voxels < 4 {
            return bad("the FEM voxels", "at least 4", self.fem_voxels as f32);
        }
        Ok(())
    }
}

/// What the design of a part of box `b` would allocate ([`geom::budget`]): the FEM's
/// elements, the judge's budget, the distance grid and the volume samples, sized as
/// [`TpmsInfill::new`] sizes them. (The labelling grid needs no bound: its voxel is at least
/// the longest side over 200.)
pub fn needs(b: geom::Aabb, o: &TpmsOptions) -> Vec<geom::budget::Need> {
    use geom::budget::{Need, box_size, grid_points};
    let size = box_size(b);
    let longest = size.iter().fold(0.0f64, |a, &s| a.max(s));
    let fem_h = longest / o.fem_voxels as f64;
    let sdf = o.sdf_spacing_mm as f64;
    vec![
        Need::new(
            "the TPMS design's FEM elements",
            grid_points(size, fem_h),
            2e8,
            50.0,
            "use fewer --tpms-fem-voxels",
        ),
        Need::new(
            "the TPMS distance grid",
            grid_points(size.map(|s| s + 4.0 * sdf), sdf),
            1e9,
            8.0,
            "a coarser distance grid (TpmsOptions::sdf_spacing_mm), or check the model's units (--units)",
        ),
        Need::new(
            "the TPMS judge's FEM elements (its budget)",
            o.judge.max_elements as f64,
            5e7,
            400.0,
            "use fewer --tpms-judge-elements",
        ),
        Need::new(
            "the TPMS volume samples",
            o.volume_samples as f64,
            1e9,
            16.0,
            "fewer volume samples (TpmsOptions::volume_samples)",
        ),
    ]
}

/// The channel-labelling voxel for a part whose longest side is `longest` mm:
/// [`TpmsOptions::label_voxel_mm`], coarsened to the side over 200 (§4.3's 200³ grid).
fn label_voxel(o: &TpmsOptions, longest: f32) -> f32 {
    o.label_voxel_mm.max(longest / 200.0)
}

/// Refuses a channel the part cannot hold: wider than the part's narrowest side, or a
/// smallest period α longer than its longest side (not one cell of channel would fit), or
/// periods or widths the labelling grid (of `label_mm` voxels) cannot see: a channel
/// narrower than a voxel, or α under four voxels (a period holds a channel and a wall, each
/// at least a voxel either side).
pub fn check_fits(b: geom::Aabb, o: &TpmsOptions) -> Result<(), TpmsError> {
    let size = geom::budget::box_size(b);
    let narrowest = size.iter().fold(f64::INFINITY, |a, &s| a.min(s));
    let longest = size.iter().fold(0.0f64, |a, &s| a.max(s));
    let label = label_voxel(o, longest as f32) as f64;
    let bad = |what, why, value: f32| {
        Err(TpmsError::Option {
            what,
            why,
            value: value as f64,
        })
    };
    if o.width_mm as f64 > narrowest {
        return bad(
            "the channel width W₀ (mm, --tpms-width)",
            "at most the part's narrowest side",
            o.width_mm,
        );
    }
    if o.width_mm as f64 <= label {
        return bad(
            "the channel width W₀ (mm, --tpms-width)",
            "wider than one voxel of the channel's labelling grid (TpmsOptions::label_voxel_mm, at least the part's longest side / 200)",
            o.width_mm,
        );
    }
    if o.alpha_mm as f64 > longest {
        return bad(
            "the smallest period α (mm, --tpms-alpha)",
            "at most the part's longest side (not one period fits otherwise)",
            o.alpha_mm,
        );
    }
    if (o.alpha_mm as f64) < 4.0 * label {
        return bad(
            "the smallest period α (mm, --tpms-alpha)",
            "at least 4 voxels of the channel's labelling grid (a channel and a wall, each resolved)",
            o.alpha_mm,
        );
    }
    Ok(())
}

/// What the paper has that this does not: `report.json`'s `not_built`.
pub const NOT_BUILT: &[&str] =
    &["Table 2's print times (AllPrintT, PrintInjectT, SavedT): no time model of the FDM print"];

/// `report.json`: the paper's Table 2 columns, the stresses, the channel's components and each
/// stage's seconds. What is not built is listed in `not_built` ([`NOT_BUILT`]).
#[derive(Clone, Debug, Serialize)]
pub struct TpmsReport {
    /// The surface.
    pub surface: Surface,
    /// The part's volume, mm³ (Table 2's SolidV).
    pub solid_volume_mm3: f64,
    /// The printed volume (shell and channel walls) inside the part, mm³ (PrintV; Monte
    /// Carlo on `volume_samples` seeded points of the part's box).
    pub print_volume_mm3: f64,
    /// The injected volume, mm³: the channel and the bores of its entries and vents inside
    /// the part (FluidV; the same points).
    pub fluid_volume_mm3: f64,
    /// The channel's volume without the bores of the entries and vents, mm³ (what the
    /// uniform channel of the comparison matches: it has no bores either).
    pub channel_volume_mm3: f64,
    /// 100·(1 − (PrintV + FluidV)/SolidV) (SavedV; the relation Table 2's rows hold).
    pub saved_percent: f64,
    /// The largest element von Mises stress of the injected part, either material, supports
    /// and loads included, MPa ([`fem::judge`] at its h, see [`design::injected_stress`]).
    #[serde(rename = "max_von_mises_MPa")]
    pub max_von_mises_mpa: f64,
    /// The print's (PLA's) largest von Mises stress off the supports and loads, MPa, at the
    /// judge's h and 2h with their relative change (the fine answer's error estimate).
    #[serde(rename = "max_von_mises_print_MPa")]
    pub max_von_mises_print_mpa: fem::judge::Convergence,
    /// The channel's (epoxy's), MPa, at h and 2h.
    #[serde(rename = "max_von_mises_channel_MPa")]
    pub max_von_mises_channel_mpa: fem::judge::Convergence,
    /// The uniform channel's print stress, MPa, at h and 2h.
    #[serde(rename = "max_von_mises_print_uniform_MPa")]
    pub max_von_mises_print_uniform_mpa: fem::judge::Convergence,
    /// The uniform channel's channel stress, MPa, at h and 2h.
    #[serde(rename = "max_von_mises_channel_uniform_MPa")]
    pub max_von_mises_channel_uniform_mpa: fem::judge::Convergence,
    /// The judge's resolution of the output (h, the wall it resolves and whether it does).
    pub judge: fem::judge::Pick,
    /// Why the walls are not resolved, or why there is no answer at 2h; null when neither.
    pub judge_note: Option<String>,
    /// The judge's solid elements at h (the output).
    pub judge_elements: usize,
    /// The same for the uniform-period, uniform-width channel of the same injected volume.
    #[serde(rename = "max_von_mises_uniform_MPa")]
    pub max_von_mises_uniform_mpa: f64,
    /// The mean of the top 1 % of element stresses, injected part, MPa.
    #[serde(rename = "top1_von_mises_MPa")]
    pub top1_von_mises_mpa: f64,
    /// The same for the uniform channel, MPa.
    #[serde(rename = "top1_von_mises_uniform_MPa")]
    pub top1_von_mises_uniform_mpa: f64,
    /// The largest von Mises stress of the solid part (print material only), MPa.
    #[serde(rename = "max_von_mises_solid_MPa")]
    pub max_von_mises_solid_mpa: f64,
    /// The same off the supports and loads, MPa (a channel redistributes the stress, so a
    /// solid part above χ does not prove the injected one cannot be below it).
    pub max_von_mises_solid_off_bc_mpa: f64,
    /// χ, the printed material's yield stress, MPa.
    #[serde(rename = "yield_MPa")]
    pub yield_mpa: f64,
    /// The injected material's limit, MPa.
    #[serde(rename = "channel_yield_MPa")]
    pub channel_yield_mpa: f64,
    /// Whether each material's max stress off the supports and loads is at most its limit.
    pub below_yield: bool,
    /// The uniform channel's period, mm (found by bisection on the injected volume).
    pub uniform_period_mm: f64,
    /// Its injected volume, mm³.
    pub uniform_fluid_volume_mm3: f64,
    /// The graded period's range over the part, mm.
    pub period_range_mm: [f64; 2],
    /// The channel width's range over the part after the width optimisation, mm.
    pub width_range_mm: [f64; 2],
    /// Rounds of Algorithm 1 done after the initial design (each one FEM: the widths and the
    /// periods of eq. 10 stepped from the previous round's stress, self-support re-checked).
    pub iterations: usize,
    /// Why the loop stopped: "below yield" (a round is below χ off the supports and loads and
    /// the period steps of the strong regions saved no more volume, or went above χ),
    /// "channel full" (no width can rise, no period step keeps the channel connected,
    /// nothing overhangs), "no lower stress" (rounds not kept until δ and k were too small
    /// to matter), or "round limit".
    pub stopped: &'static str,
    /// The round whose design is the output: the least injected volume below χ, else the
    /// least stressed.
    pub output_round: usize,
    /// What the rounds steer by, of the output: χ · max(σ_print/χ, σ_channel/χ_channel) off
    /// the supports' and loads' elements, MPa (the print's stress unless the channel is
    /// nearer its own limit).
    #[serde(rename = "max_von_mises_off_supports_and_loads_MPa")]
    pub max_von_mises_off_bc_mpa: f64,
    /// The channel's components inside the part (of the output design).
    pub channel_components: usize,
    /// Their voxel counts, largest first.
    pub channel_component_voxels: Vec<usize>,
    /// How many of them are specks: pieces holding less than a ball of W₀ where the channel
    /// grazes the shell between labelling samples (not repaired, not counted by the checks of
    /// eq. 4 and 10).
    pub channel_specks: usize,
    /// The components of the initial design, before the repair of eq. 4.
    pub channel_components_initial: usize,
    /// Voxels of each component the repair could not join to another (left to be injected
    /// on its own, §4.1.3).
    pub isolated_component_voxels: Vec<usize>,
    /// Steps of eq. 4 kept.
    pub repair_steps: usize,
    /// Steps of eq. 6 (γ lowered), initial and after every round.
    pub support_steps: usize,
    /// The channel walls' overhangs of the initial design before eq. 6 (detected on the
    /// channel's boundary at the labelling voxel, see [`crate::support`]).
    pub wall_overhang_initial: crate::overhang::Overhang,
    /// The same for the output design.
    pub wall_overhang: crate::overhang::Overhang,
    /// The labelling voxel, mm.
    pub label_voxel_mm: f64,
    /// The entry holes' diameter, mm (§4.3; null when no surface point reaches the channel).
    pub entry_mm: Option<f64>,
    /// The air vents' diameter, mm (null when the entries let out every maximum).
    pub vents_mm: Option<f64>,
    /// The entries, the injection orientation, the channel's maxima along it and the vents
    /// ([`crate::injection`]).
    pub injection: crate::injection::Injection,
    /// The overhangs measured on the print's mesh (marching cubes at the distance grid's
    /// spacing): facets past 145° inside the part, regions of 16 × 16 mm² or more violate
    /// ([`crate::overhang`]).
    pub print_overhang: crate::overhang::Overhang,
    /// Elements of the solid part's FEM (eq. 2's stress; the rounds' steering map is on its
    /// grid).
    pub fem_voxels: usize,
    /// That FEM's voxel, mm.
    pub fem_voxel_mm: f64,
    /// Seconds: the solid part's FEM.
    pub stress_s: f64,
    /// Seconds: smoothing, eq. 2, the distance grid and the fields.
    pub design_s: f64,
    /// Seconds: volumes and the injected part's FEM.
    pub evaluate_s: f64,
    /// Seconds: the uniform channel's bisection and FEM.
    pub uniform_s: f64,
    /// Seconds: the repair of eq. 4, the first self-support correction and the output's
    /// labelling and overhang check.
    pub connectivity_s: f64,
    /// Seconds: the visibility map, the entries, the maxima and the vents.
    pub injection_s: f64,
    /// Seconds: the print's mesh and its overhangs.
    pub overhang_s: f64,
    /// What the paper does that this report does not.
    pub not_built: Vec<&'static str>,
}

/// One row of `history.csv`.
#[derive(Clone, Debug, Serialize)]
pub struct Round {
    /// 0 the initial design, then the width rounds of Algorithm 1.
    pub iteration: usize,
    /// Which design (no comma: a plain `history.csv` field).
    pub stage: &'static str,
    /// The injected volume, mm³.
    pub fluid_volume_mm3: f64,
    /// The printed volume, mm³.
    pub print_volume_mm3: f64,
    /// The channel's components, specks aside.
    pub channel_components: usize,
    /// k of eq. 10 at this round.
    pub period_k: f64,
    /// δ of §4.2.1 at this round, mm (halved after each round not kept).
    pub width_step_mm: f64,
    /// The largest von Mises stress, MPa.
    pub max_von_mises_mpa: f64,
    /// What the rounds steer by, MPa (see [`TpmsReport::max_von_mises_off_bc_mpa`]).
    pub max_off_bc_von_mises_mpa: f64,
    /// Whether the round was kept: it lowered that stress (or, below χ, saved volume and
    /// stayed below). The next round steps from the best kept one.
    pub kept: bool,
    /// The print's largest stress off the supports and loads, MPa.
    pub print_von_mises_mpa: f64,
    /// The channel's, MPa.
    pub channel_von_mises_mpa: f64,
    /// The judge's seconds for this round (h and 2h).
    pub judge_s: f64,
}

/// The TPMS injection channel of a part.
pub struct TpmsInfill {
    field: Box<dyn Infill>,
    report: TpmsReport,
    history: Vec<Round>,
    channel: TpmsField,
    print: TpmsField,
    design: Design,
    stress: foam::field::ModulusGrid,
}

/// A round's design and what it gave.
struct Best {
    /// Its channel's components, specks aside.
    components: usize,
    round: usize,
    channel: TpmsField,
    print: TpmsField,
    fluid: f64,
    injected: Injected,
    design: Design,
}

/// Seeded uniform points of the part's box.
fn box_points(surface: &MeshBvh, n: usize) -> (Vec<Vec3>, f64) {
    let b = surface.mesh().bounds();
    let (lo, size) = (b.min, b.size());
    let mut r = geom::rand::Xorshift64::new(0x2545_F491_4F6C_DD1D);
    let mut u = move || r.f32();
    let pts = (0..n)
        .map(|_| lo + size * Vec3::new(u(), u(), u()))
        .filter(|&p| surface.inside(p))
        .collect();
    (pts, (size.x * size.y * size.z) as f64 / n as f64)
}

/// The volume of the points of the part (`inside`, each `dv` mm³) where `f` is negative.
fn volume(inside: &[Vec3], dv: f64, f: &dyn Field) -> f64 {
    use rayon::prelude::*;
    inside.par_iter().filter(|&&p| f.eval(p) < 0.0).count() as f64 * dv
}

impl TpmsInfill {
    /// Designs the channel of the part of `surface` under `load` and makes its print,
    /// evaluated through its WGSL kernel on `gpu` when one is given; `progress` is told each
    /// stage's name as it starts.
    pub fn new(
        surface: Arc<MeshBvh>,
        load: &LoadCase,
        o: &TpmsOptions,
        gpu: Option<&'static geom::gpu::Gpu>,
        progress: &dyn Fn(&str),
    ) -> Result<TpmsInfill, TpmsError> {
        o.check()?;
        let bounds = surface.mesh().bounds();
        geom::budget::check(&needs(bounds, o))?;
        check_fits(bounds, o)?;
        // Each stage and round starts here: a cancel asked for stops the design.
        let progress = o.cancel.polled(progress, || TpmsError::Cancelled);
        design::check_load_case(load)?;
        let spec = |i: usize, dflt: &Material| {
            load.materials.get(i).map_or(dflt.clone(), |m| Material {
                name: m.name.clone(),
                e: m.e,
                nu: m.nu,
                density: m.density,
                yield_mpa: m.r#yield.or(dflt.yield_mpa),
            })
        };
        let (print_m, channel_m) = (spec(0, &o.print), spec(1, &o.channel));
        let solid_volume = surface.mesh().signed_volume();
        if solid_volume.is_nan() || solid_volume <= 0.0 {
            return Err(TpmsError::Empty);
        }
        progress("the solid part's stress (FEM)")?;
        let t = Instant::now();
        let mut grid = FemGrid::new(&surface, o.fem_voxels);
        grid.solve.cancel = o.cancel.clone();
        let stress = design::solid_stress(&grid, load, &print_m)?;
        let stress_s = t.elapsed().as_secs_f64();
        progress("the initial period (eq. 2) and the channel")?;
        let t = Instant::now();
        let smoothed = design::smooth_masked(&stress.von_mises, &grid.inside.data, o.smoothing_mm);
        let period =
            design::initial_period(&smoothed, &grid.inside.data, o.alpha_mm, o.max_period_mm);
        let inside_periods: Vec<f32> = period
            .data
            .iter()
            .zip(&grid.inside.data)
            .filter(|&(_, &i)| i)
            .map(|(&p, _)| p)
            .collect();
        let period_range = [
            inside_periods.iter().fold(f32::INFINITY, |a, &b| a.min(b)) as f64,
            inside_periods.iter().fold(0.0f32, |a, &b| a.max(b)) as f64,
        ];
        let mut dsn = design::uniform_width(period, o.width_mm);
        let sdf = distance_grid(
            &surface,
            o.sdf_spacing_mm,
            o.shell_mm + 4.0 * o.sdf_spacing_mm,
        );
        let design_s = t.elapsed().as_secs_f64();
        progress("connectivity (§4.1.3, eq. 4) and self-support (§4.1.4, eq. 6)")?;
        let t = Instant::now();
        let longest = surface.mesh().bounds().size().max_element();
        let labels = LabelGrid::new(&surface, label_voxel(o, longest));
        let min_voxels = connect::speck_voxels(o.width_mm, labels.h);
        let base = design::fields(o.surface, &dsn, &sdf, o.shell_mm, o.wall_mm).0;
        let make = |d: &Design| base.with_design(d);
        let repair = connect::repair(
            &mut dsn,
            &labels,
            &make,
            &RepairOptions {
                min_period_mm: o.repair.min_period_mm.min(o.alpha_mm),
                min_voxels,
                ..o.repair
            },
            &o.cancel,
        );
        // A cancel asked during the repair stops here.
        if o.cancel.requested() {
            return Err(TpmsError::Cancelled);
        }
        progress(&format!(
            "  components {} → {} ({} under a ball of W₀, {} left on their own), {} steps of eq. 4",
            repair.before.len(),
            repair.after.len(),
            repair.specks,
            repair.isolated.len(),
            repair.steps
        ))?;
        let first_support = support::correct(
            &mut dsn, o.surface, &labels, &sdf, o.shell_mm, &make, &o.support,
        );
        progress(&format!(
            "  wall overhangs over {} mm²: {} → {} regions, {} steps of eq. 6",
            o.support.rule.tolerance_mm2,
            first_support.before.violating_regions,
            first_support.after.violating_regions,
            first_support.steps
        ))?;
        let connectivity_s = t.elapsed().as_secs_f64();
        progress(
            "Algorithm 1: widths (§4.2.1) and periods (eq. 10), judged (fem::judge) each round",
        )?;
        let t = Instant::now();
        let (pts, dv) = box_points(&surface, o.volume_samples);
        let mats = [&print_m, &channel_m];
        let yield_mpa = print_m.yield_mpa.unwrap_or(20.0);
        let limits = [yield_mpa, channel_m.yield_mpa.unwrap_or(70.0)];
        let judge = judge_options(o);
        let mut history = Vec::new();
        let stopped;
        let mut best: Option<Best> = None;
        let mut stage = "initial (eq. 2; W0; eq. 4; eq. 6)";
        let mut k = o.period.k;
        let mut delta = o.width.delta_mm;
        let mut components_now = repair.after.len() - repair.specks;
        let mut support_steps = first_support.steps;
        // Each round's judge starts from the last one's displacement.
        let mut last_u = None;
        // The rounds steer by the largest stress off the supports and loads (their edges are
        // singular in a voxel FEM). A round is kept when it lowers that (or, once below χ,
        // saves injected volume and stays below); each next step starts from the best kept
        // round, and a round that is not kept halves δ and k before the next try.
        let off_bc = |b: &Best| b.injected.max_off_bc_von_mises_mpa;
        loop {
            let round = history.len();
            let (channel, print) = design::fields(o.surface, &dsn, &sdf, o.shell_mm, o.wall_mm);
            let fluid = volume(&pts, dv, &channel);
            let printed = volume(&pts, dv, &print);
            let judged = Instant::now();
            let mut injected = design::injected_stress(
                &grid,
                &surface,
                &print,
                &channel,
                load,
                mats,
                limits,
                &judge,
                last_u.take(),
            )?;
            let judge_s = judged.elapsed().as_secs_f64();
            last_u = injected.displacement.take();
            let (max, max_off) = (
                injected.max_von_mises_mpa,
                injected.max_off_bc_von_mises_mpa,
            );
            let below = injected.below(yield_mpa);
            let best_below = best.as_ref().is_some_and(|b| b.injected.below(yield_mpa));
            let kept = best.as_ref().is_none_or(|b| {
                if below {
                    !best_below || fluid < b.fluid
                } else {
                    !best_below && max_off < off_bc(b)
                }
            });
            progress(&format!(
                "  round {round} ({stage}): injected {fluid:.1} mm³, printed {printed:.1} mm³, off the supports and loads: print {:.3} MPa, channel {:.3} MPa (judge: h = {:.3} mm, {} elements, {} {}, {:.1} s), {components_now} components, {}",
                injected.print_mpa,
                injected.channel_mpa,
                injected.verdict.pick.h_mm,
                injected.verdict.fine.elements,
                injected.verdict.fine.iterations,
                if injected.verdict.fine.direct {
                    "direct solves"
                } else {
                    "PCG iterations"
                },
                judge_s,
                if kept { "kept" } else { "not kept" }
            ))?;
            history.push(Round {
                iteration: round,
                stage,
                fluid_volume_mm3: fluid,
                print_volume_mm3: printed,
                channel_components: components_now,
                period_k: k as f64,
                width_step_mm: delta as f64,
                max_von_mises_mpa: max,
                max_off_bc_von_mises_mpa: max_off,
                kept,
                print_von_mises_mpa: injected.print_mpa,
                channel_von_mises_mpa: injected.channel_mpa,
                judge_s,
            });
            // Once a round is below χ the rounds only lengthen strong regions' periods to save
            // volume; the first that goes above χ, or saves nothing, ends the loop.
            if best_below && !kept {
                stopped = "below yield";
                break;
            }
            if kept {
                best = Some(Best {
                    round,
                    channel,
                    print,
                    fluid,
                    injected,
                    design: dsn.clone(),
                    components: components_now,
                });
            } else {
                delta *= 0.5;
                k *= 0.5;
            }
            let b = best.as_ref().expect("round 0 is kept");
            // The next step is the best round's, so are its components.
            components_now = b.components;
            let below = b.injected.below(yield_mpa);
            // The next step, from the best round and its stress.
            let mut next = b.design.clone();
            let raised = if below {
                0
            } else {
                // Eq. 8–9's w̄ of that round's periods, less one wall between the sheets.
                let weak =
                    crate::optimize::weak_nodes(&next, &b.injected.von_mises, yield_mpa as f32);
                let medial = crate::medial::MedialOptions {
                    cancel: o.cancel.clone(),
                    ..o.medial.clone()
                };
                let bound: Vec<f32> =
                    crate::medial::width_bound_at(&b.channel, &next, &medial, &weak)
                        .into_iter()
                        .map(|w| w - o.wall_mm)
                        .collect();
                if o.cancel.requested() {
                    return Err(TpmsError::Cancelled);
                }
                crate::optimize::raise_widths(&mut next, &weak, delta, &bound)
            };
            // Eq. 10 on the weak and the strong regions (only the strong ones once below χ),
            // k halved while a step would split the channel.
            let on = crate::masks::on_zero_set(o.surface, &next);
            let controls = crate::optimize::period_controls(
                &next,
                &on,
                &grid.inside.data,
                &b.injected.von_mises,
                yield_mpa as f32,
                o.period.strong_mpa,
                !below,
            );
            let mut lengthened = false;
            if !controls.is_empty() && round < o.width.max_rounds {
                let m = crate::masks::mask(&next.period, &controls);
                while k >= o.period.k_min {
                    let mut trial = next.clone();
                    crate::optimize::lengthen_periods(&mut trial, &m, k, o.max_period_mm);
                    let n = connect::label(&labels, &make(&trial)).count_over(min_voxels);
                    if n <= components_now {
                        next = trial;
                        components_now = n;
                        lengthened = true;
                        break;
                    }
                    k *= 0.5;
                }
            }
            // Self-support, re-checked after every round.
            let fix = if round < o.width.max_rounds {
                support::correct(
                    &mut next, o.surface, &labels, &sdf, o.shell_mm, &make, &o.support,
                )
            } else {
                SupportFix::default()
            };
            support_steps += fix.steps;
            if round >= o.width.max_rounds {
                stopped = if below { "below yield" } else { "round limit" };
                break;
            }
            if raised == 0 && !lengthened && fix.steps == 0 {
                stopped = if below { "below yield" } else { "channel full" };
                break;
            }
            if delta < o.width.delta_mm / 16.0 && k < o.period.k_min {
                stopped = if below {
                    "below yield"
                } else {
                    "no lower stress"
                };
                break;
            }
            stage = if below {
                "period (eq. 10: strong regions)"
            } else {
                "width and period (§4.2.1; eq. 10)"
            };
            dsn = next;
        }
        let Best {
            round: output_round,
            channel,
            print,
            fluid: channel_fluid,
            injected,
            design: dsn,
            ..
        } = best.expect("one round at least");
        let evaluate_s = t.elapsed().as_secs_f64();
        progress("the entry holes and air vents (§4.3)")?;
        let t = Instant::now();
        let injection = crate::injection::plan(
            &surface,
            &channel,
            &labels,
            &connect::label(&labels, &channel),
            o.shell_mm,
            o.wall_mm,
            &crate::injection::InjectionOptions {
                min_component_voxels: min_voxels,
                ..o.injection
            },
        );
        // Bored: the volumes are the output's (the FEM above is the channel's without them).
        let holes = injection.holes();
        let (channel, print) = (channel.with_holes(&holes), print.with_holes(&holes));
        let (fluid, printed) = (volume(&pts, dv, &channel), volume(&pts, dv, &print));
        let injection_s = t.elapsed().as_secs_f64();
        progress("the uniform channel of the same injected volume")?;
        let t = Instant::now();
        let (uniform_period, uniform, uniform_fluid) = uniform_of_volume(
            &surface,
            &sdf,
            o,
            &pts,
            dv,
            channel_fluid,
            &grid,
            load,
            mats,
            limits,
            &judge,
        )?;
        let uniform_s = t.elapsed().as_secs_f64();
        progress("the channel's components and wall overhangs")?;
        let t = Instant::now();
        let comps = connect::label(&labels, &channel);
        let specks = comps.voxels.len() - comps.count_over(min_voxels);
        let comps = comps.voxels;
        let (wall_overhang, _) =
            support::wall_overhangs(&labels, &channel, &sdf, o.shell_mm, &o.support.rule);
        let connectivity_s = connectivity_s + t.elapsed().as_secs_f64();
        progress("the print's overhangs, on its mesh (§4.1.4)")?;
        let t = Instant::now();
        let print_overhang = crate::overhang::measure(
            &crate::overhang::print_mesh(&print, &sdf, o.sdf_spacing_mm),
            &crate::overhang::OverhangOptions::default(),
            &crate::overhang::interior(&sdf, o.shell_mm),
        );
        let overhang_s = t.elapsed().as_secs_f64();
        let widths: Vec<f32> = dsn
            .width
            .iter()
            .zip(&grid.inside.data)
            .filter(|&(_, &i)| i)
            .map(|(&w, _)| w)
            .collect();
        let report = TpmsReport {
            surface: o.surface,
            solid_volume_mm3: solid_volume,
            print_volume_mm3: printed,
            fluid_volume_mm3: fluid,
            channel_volume_mm3: channel_fluid,
            saved_percent: 100.0 * (1.0 - (printed + fluid) / solid_volume),
            max_von_mises_mpa: injected.max_von_mises_mpa,
            max_von_mises_print_mpa: injected.verdict.max_von_mises[0],
            max_von_mises_channel_mpa: injected.verdict.max_von_mises[1],
            max_von_mises_print_uniform_mpa: uniform.verdict.max_von_mises[0],
            max_von_mises_channel_uniform_mpa: uniform.verdict.max_von_mises[1],
            judge: injected.verdict.pick.clone(),
            judge_note: injected.verdict.note.clone(),
            judge_elements: injected.verdict.fine.elements,
            max_von_mises_uniform_mpa: uniform.max_von_mises_mpa,
            top1_von_mises_mpa: injected.top1_mean_von_mises_mpa,
            top1_von_mises_uniform_mpa: uniform.top1_mean_von_mises_mpa,
            max_von_mises_solid_mpa: stress.max_mpa,
            max_von_mises_solid_off_bc_mpa: stress.max_off_bc_mpa,
            yield_mpa,
            channel_yield_mpa: limits[1],
            below_yield: injected.below(yield_mpa),
            uniform_period_mm: uniform_period as f64,
            uniform_fluid_volume_mm3: uniform_fluid,
            period_range_mm: period_range,
            width_range_mm: [
                widths.iter().fold(f32::INFINITY, |a, &b| a.min(b)) as f64,
                widths.iter().fold(0.0f32, |a, &b| a.max(b)) as f64,
            ],
            iterations: history.len() - 1,
            stopped,
            output_round,
            max_von_mises_off_bc_mpa: injected.max_off_bc_von_mises_mpa,
            channel_components: comps.len(),
            channel_component_voxels: comps,
            channel_specks: specks,
            channel_components_initial: repair.before.len(),
            isolated_component_voxels: repair.isolated.clone(),
            repair_steps: repair.steps,
            support_steps,
            wall_overhang_initial: first_support.before,
            wall_overhang,
            label_voxel_mm: labels.h as f64,
            entry_mm: (!injection.entries.is_empty()).then_some(o.injection.entry_mm as f64),
            vents_mm: (!injection.vents.is_empty()).then_some(o.injection.vent_mm as f64),
            injection,
            print_overhang,
            fem_voxels: grid.inside.data.iter().filter(|&&b| b).count(),
            fem_voxel_mm: grid.h as f64,
            stress_s,
            design_s,
            evaluate_s,
            uniform_s,
            connectivity_s,
            injection_s,
            overhang_s,
            not_built: NOT_BUILT.to_vec(),
        };
        let params = serde_json::json!({
            "surface": o.surface,
            "alpha_mm": o.alpha_mm,
            "max_period_mm": o.max_period_mm,
            "width_mm": o.width_mm,
            "shell_mm": o.shell_mm,
            "wall_mm": o.wall_mm,
            "fem_voxels": o.fem_voxels,
        });
        let field = FieldInfill::new(print.clone(), "tpms", params);
        let field: Box<dyn Infill> = match gpu {
            Some(g) => Box::new(GpuFieldInfill(FieldInfill {
                gpu: Some(g),
                ..field
            })),
            None => Box::new(field),
        };
        // The output's element stresses in foam's grid format: values at cell centres, so the
        // grid's corner is half a voxel below the first element's centre.
        let stress = foam::field::ModulusGrid {
            dims: grid.dims,
            origin: grid.origin - Vec3::splat(0.5 * grid.h),
            spacing: Vec3::splat(grid.h),
            values: injected
                .von_mises
                .iter()
                .map(|&v| if v.is_nan() { 0.0 } else { v })
                .collect(),
        };
        Ok(TpmsInfill {
            field,
            report,
            history,
            channel,
            print,
            design: dsn,
            stress,
        })
    }

    /// What `report.json` says.
    pub fn report(&self) -> &TpmsReport {
        &self.report
    }

    /// The injected volume (negative inside; intersect with the part).
    pub fn channel(&self) -> &TpmsField {
        &self.channel
    }

    /// The print: shell and channel walls (negative inside; intersect with the part).
    pub fn print(&self) -> &TpmsField {
        &self.print
    }

    /// The design: period, γ and width per design node.
    pub fn design(&self) -> &Design {
        &self.design
    }

    /// The output design's stress on the solid part's FEM grid, as `stress.json` holds it:
    /// per element, the largest of the judge's elements off the supports and loads whose
    /// centre lies in it (in the print's MPa, the channel's weighed by the limits' ratio; 0
    /// where none): its largest value is the report's
    /// `max_von_mises_off_supports_and_loads_MPa`.
    pub fn stress(&self) -> &foam::field::ModulusGrid {
        &self.stress
    }
}

/// The part's signed distance (negative inside) on a grid of `spacing` mm covering its box
/// and 2 spacings beyond, exact within `band` mm of the surface and ±`band` beyond.
pub fn distance_grid(surface: &MeshBvh, spacing: f32, band: f32) -> Grid3<f32> {
    let b = surface.mesh().bounds();
    let margin = 2.0 * spacing;
    let lo = b.min - Vec3::splat(margin);
    let size = b.size() + Vec3::splat(2.0 * margin);
    let dims = size
        .to_array()
        .map(|s| ((s / spacing).ceil() as usize + 1).max(2));
    geom::grid::sdf(surface, lo, spacing, dims, band.max(2.0 * spacing))
}

/// The judge of the rounds: [`TpmsOptions::judge`], its wall the thinnest of the shell, the
/// channel wall and W₀ unless set, its cancel the design's.
fn judge_options(o: &TpmsOptions) -> fem::judge::JudgeOptions {
    let thinnest = [o.shell_mm, o.wall_mm, o.width_mm]
        .into_iter()
        .filter(|&w| w > 0.0)
        .fold(f32::INFINITY, f32::min);
    fem::judge::JudgeOptions {
        wall_mm: o
            .judge
            .wall_mm
            .or((thinnest.is_finite()).then_some(thinnest as f64)),
        cancel: o.cancel.clone(),
        ..o.judge.clone()
    }
}

/// The uniform-period channel of width W₀ whose injected volume is `fluid` (bisection on the
/// period over [α/2, 4·P_max] on the same points), and its judge.
#[allow(clippy::too_many_arguments)]
fn uniform_of_volume(
    surface: &MeshBvh,
    sdf: &Grid3<f32>,
    o: &TpmsOptions,
    pts: &[Vec3],
    dv: f64,
    fluid: f64,
    grid: &FemGrid,
    load: &LoadCase,
    mats: [&Material; 2],
    limits: [f64; 2],
    judge: &fem::judge::JudgeOptions,
) -> Result<(f32, Injected, f64), TpmsError> {
    let b = surface.mesh().bounds();
    let make = |p: f32| {
        let d = Design::uniform(b.min - Vec3::ONE, b.max + Vec3::ONE, p, o.width_mm);
        design::fields(o.surface, &d, sdf, o.shell_mm, o.wall_mm)
    };
    // A longer period: fewer sheets, less channel. Bisect in log P.
    let (mut lo, mut hi) = ((0.5 * o.alpha_mm).ln(), (4.0 * o.max_period_mm).ln());
    for _ in 0..14 {
        let mid = 0.5 * (lo + hi);
        let v = volume(pts, dv, &make(mid.exp()).0);
        if v > fluid {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let p = (0.5 * (lo + hi)).exp();
    let (channel, print) = make(p);
    let v = volume(pts, dv, &channel);
    let inj = design::injected_stress(
        grid, surface, &print, &channel, load, mats, limits, judge, None,
    )?;
    Ok((p, inj, v))
}

impl TpmsInfill {
    /// The files it writes beside the slices, by name.
    pub fn files(&self) -> Vec<(String, Vec<u8>)> {
        let report = serde_json::to_string_pretty(&self.report).expect("plain numbers") + "\n";
        let mut csv = String::from(
            "iteration,stage,fluid_volume_mm3,print_volume_mm3,channel_components,period_k,width_step_mm,max_von_mises_mpa,max_off_bc_von_mises_mpa,kept,print_von_mises_mpa,channel_von_mises_mpa,judge_s\n",
        );
        for r in &self.history {
            csv += &format!(
                "{},{},{},{},{},{},{},{},{},{},{},{},{}\n",
                r.iteration,
                r.stage,
                r.fluid_volume_mm3,
                r.print_volume_mm3,
                r.channel_components,
                r.period_k,
                r.width_step_mm,
                r.max_von_mises_mpa,
                r.max_off_bc_von_mises_mpa,
                r.kept,
                r.print_von_mises_mpa,
                r.channel_von_mises_mpa,
                r.judge_s
            );
        }
        let v: Vec<f64> = self.history.iter().map(|r| r.fluid_volume_mm3).collect();
        let m: Vec<f64> = self
            .history
            .iter()
            .map(|r| r.max_off_bc_von_mises_mpa)
            .collect();
        // `stress.json` and its data `stress.f32`: the viewer colours the model by it.
        let [stress, stress_data] = self.stress.files("stress");
        vec![
            ("report.json".into(), report.into_bytes()),
            ("history.csv".into(), csv.into_bytes()),
            (
                "history.png".into(),
                crate::plot::history_png(&v, &m, self.report.yield_mpa),
            ),
            stress,
            stress_data,
        ]
    }

    /// The design as the slicer's infill: its solid, sliced through its field (on the GPU
    /// when one was given), with [`Self::files`] beside the slices.
    pub fn into_infill(self) -> DesignedInfill {
        DesignedInfill {
            files: self.files(),
            pillar_radius: self.field.pillar_radius(),
            name: "tpms".into(),
            solid: self.field,
        }
    }
}
