//! The octet infill as a [`geom::infill::Infill`]: prepared once for the part (the lattice,
//! the super elements under the load case, the thickness optimisation, the topology merge,
//! the comparison with the uniform infill), then its solid sliced as any
//! [`geom::field::Field`]; `report.json`, `history.csv`, `history.png` and `cells.json`
//! ([`crate::cells`]) beside the slices.

use crate::OctetError;
use crate::cavity::{self, axial_length, inradius, x_min_bridge, x_min_wall};
use crate::lattice::{Lattice, LatticeOptions};
use crate::optimize::{BesoOptions, Merged, merge_thin, optimize, plan_frozen, plan_merge};
use crate::solid::{OctetSolid, distance_grid};
use crate::superfem::{SuperModel, SuperOptions};
use fem::loadcase::LoadCase;
use fem::{Material, SolveOptions};
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::infill::{DesignedInfill, FieldInfill, GpuFieldInfill, Infill};
use serde::Serialize;
use std::sync::Arc;
use std::time::Instant;

/// What the user asks of the octet infill; defaults are the paper's (§5) where it gives them.
#[derive(Clone, Debug)]
pub struct OctetOptions {
    /// The cells (w, h). Default value: w = 2 mm, h = 4 mm.
    pub lattice: LatticeOptions,
    /// The overhang limit α, degrees (eq. 1–2). Default value: 45.
    pub alpha_deg: f64,
    /// The thickness optimisation (levels, target, Table 1's band).
    pub beso: BesoOptions,
    /// The minimum printable wall T_min between two cavities, mm, measured normal to their
    /// faces (eq. 17–18 taken normal to the faces, see [`cavity`]: each cell keeps T_min/2).
    /// Default value: 0.4 (one 0.4 mm FDM nozzle line; resin prints it too).
    pub t_min_mm: f64,
    /// The longest unsupported bridge ε_max, mm (eq. 3–4). Default value: 5.
    pub eps_max_mm: f64,
    /// The shell's thickness, mm. Default value: 0.8.
    pub shell_mm: f64,
    /// The super elements.
    pub super_elements: SuperOptions,
    /// Merge thin cells into their parents (§4.4). Default value: true.
    pub merge: bool,
    /// The material when the load case names none. Default value: PLA.
    pub material: Material,
    /// Polled at every stage and BESO iteration: when it asks, the design stops with
    /// [`OctetError::Cancelled`]. Default value: never.
    pub cancel: geom::process::Cancel,
}

impl Default for OctetOptions {
    fn default() -> Self {
        OctetOptions {
            lattice: LatticeOptions::default(),
            alpha_deg: 45.0,
            beso: BesoOptions::default(),
            t_min_mm: 0.4,
            eps_max_mm: 5.0,
            shell_mm: 0.8,
            super_elements: SuperOptions::default(),
            merge: true,
            material: Material::pla(),
            cancel: Default::default(),
        }
    }
}

/// The most cells the lattice may have over the part's box: 5·10⁷ (about 10 GB of tree and
/// cavities; a 300 mm part at the default 2 × 4 mm cells has 2·10⁷).
pub const MAX_CELLS: f64 = 5e7;

/// What the design of a part of box `b` would allocate ([`geom::budget`]): the lattice's
/// cells (12 per w²h of the box: an octahedron of w²h/6 and two tetrahedra of a quarter of it
/// tile w²h/4), the distance grid (its spacing and margin as [`OctetInfill::new`] picks them)
/// and the super elements (one per e³ of the box, e = w · `edge_per_w`).
pub fn needs(b: geom::Aabb, o: &OctetOptions) -> Vec<geom::budget::Need> {
    use geom::budget::{Need, box_size, grid_points};
    let size = box_size(b);
    let (w, h) = (o.lattice.w, o.lattice.h);
    let (spacing, margin, _) = distance_grid_of(o);
    let e = w * o.super_elements.edge_per_w;
    let smaller = "use larger cells (--octet-cell W,H)";
    vec![
        Need::new(
            "the octet lattice's cells",
            12.0 * size.iter().product::<f64>() / (w * w * h),
            MAX_CELLS,
            200.0,
            smaller,
        ),
        Need::new(
            "the octet's distance grid",
            grid_points(size.map(|s| s + 2.0 * margin), spacing),
            1e9,
            8.0,
            "use a thicker --octet-shell (the grid's spacing is half the shell), or larger --octet-cell where the spacing is held to a quarter cell (or check the model's units: --units)",
        ),
        Need::new(
            "the octet's super elements' midpoint samples",
            grid_points(size, e) * (o.super_elements.samples as f64).powi(3),
            2e9,
            16.0,
            smaller,
        ),
    ]
}

/// The distance grid's spacing, margin and band, mm: half the shell, within [0.05, w/4]; one
/// cell beyond the box; the shell and 4 spacings within it.
fn distance_grid_of(o: &OctetOptions) -> (f64, f64, f64) {
    let w = o.lattice.w;
    let spacing = (0.5 * o.shell_mm).max(0.05).min(0.25 * w);
    (
        spacing,
        w.max(2.0 * spacing),
        (o.shell_mm + 4.0 * spacing).max(2.0 * spacing),
    )
}

impl OctetOptions {
    /// Refuses values out of range, naming them.
    pub fn check(&self) -> Result<(), OctetError> {
        let bad = |what, why, value| Err(OctetError::Option { what, why, value });
        let (w, h) = (self.lattice.w, self.lattice.h);
        if !(w > 0.0 && w.is_finite()) {
            return bad("the cell width w (mm)", "positive", w);
        }
        if !(h > 0.0 && h.is_finite()) {
            return bad("the cell height h (mm)", "positive", h);
        }
        if !(self.alpha_deg > 0.0 && self.alpha_deg < 90.0) {
            return bad(
                "the overhang angle α (degrees)",
                "in (0, 90)",
                self.alpha_deg,
            );
        }
        let tan = self.alpha_deg.to_radians().tan();
        if h / w < tan - 1e-12 {
            return Err(OctetError::Aspect {
                ratio: h / w,
                tan_alpha: tan,
            });
        }
        if self.beso.levels < 2 {
            return bad(
                "the thickness levels",
                "at least 2",
                self.beso.levels as f64,
            );
        }
        if !(self.beso.x_lo >= 0.0 && self.beso.x_lo < 1.0) {
            return bad(
                "the thinnest level's volume fraction",
                "in [0, 1)",
                self.beso.x_lo,
            );
        }
        let t = self.beso.target;
        if !(t > self.beso.x_lo && t <= 1.0) {
            return Err(OctetError::Target {
                target: t,
                x_lo: self.beso.x_lo,
            });
        }
        for (what, v) in [
            ("the minimum wall T_min (mm)", self.t_min_mm),
            ("the shell (mm)", self.shell_mm),
        ] {
            if !(v >= 0.0 && v.is_finite()) {
                return bad(what, "zero or positive", v);
            }
        }
        if !(self.eps_max_mm > 0.0 && self.eps_max_mm.is_finite()) {
            return bad("the longest bridge ε_max (mm)", "positive", self.eps_max_mm);
        }
        // The octahedron's inradius 1/√(8/w² + 4/h²) must leave a cavity inside walls of
        // T_min/2 (eq. 17–18): else no cell of the lattice can have one.
        if 2.0 / (8.0 / (w * w) + 4.0 / (h * h)).sqrt() <= self.t_min_mm {
            return bad(
                "the cell width w (mm)",
                "large enough that its octahedra hold a cavity inside walls of T_min (twice the inradius 1/√(8/w² + 4/h²) above T_min)",
                w,
            );
        }
        Ok(())
    }
}

/// `report.json`: Table 2's columns, the compliances, the volume and the overhang check.
#[derive(Clone, Debug, Serialize)]
pub struct OctetReport {
    /// Seconds of the preprocessing: lattice, distance grid, super elements, shell support.
    pub preprocess_s: f64,
    /// Thickness-optimisation iterations.
    pub iterations: usize,
    /// Seconds of the thickness optimisation.
    pub optimisation_s: f64,
    /// Seconds of the postprocessing: merge, final and uniform solves, volume, overhangs.
    pub postprocess_s: f64,
    /// The postprocessing's stages, seconds.
    pub postprocess_stages_s: PostprocessStages,
    /// PCG iterations of the final solve (to 1e-6, from the optimisation's last
    /// displacement).
    pub final_pcg_iterations: usize,
    /// Cells of the output (after the merge).
    pub cells: usize,
    /// Cells before the merge.
    pub cells_initial: usize,
    /// The printed solid (shell and walls) inside the part, mm³ (Monte Carlo on 200 000
    /// seeded points of the part's box).
    pub volume_mm3: f64,
    /// volume_mm3 over the part's volume.
    pub volume_fraction: f64,
    /// The cells' volume fraction of eq. 9 (Σ x_j v_j / Σ v_j), after the merge.
    pub lattice_volume_fraction: f64,
    /// The target of eq. 9 asked for.
    pub target_volume_fraction: f64,
    /// The least cell volume fraction the lattice prints with (every cell at its thinnest,
    /// merged, no wall below T_min): targets below it are refused.
    pub least_volume_fraction: f64,
    /// The super-element model's compliance fᵀu (N·mm) of the uniform infill of the same
    /// printed volume (every initial cell at `uniform_x`, not held to T_min; the shell the
    /// same).
    pub compliance_uniform: f64,
    /// The uniform infill's cell volume fraction.
    pub uniform_x: f64,
    /// The super-element compliance of the output (after the merge).
    pub compliance_optimised: f64,
    /// The super-element compliance at the end of the thickness optimisation.
    pub compliance_levels: f64,
    /// Whether the thickness optimisation met its convergence rule (volume within the band
    /// of the target and the compliance settled, see [`crate::optimize`]).
    pub converged: bool,
    /// The iteration from which the merge was frozen (the target first reached), if it was.
    pub merge_frozen_at: Option<usize>,
    /// The topology step.
    pub merge: Merged,
    /// Cells holding an overhanging shell facet (eq. 3–4 bound).
    pub shell_support_cells: usize,
    /// Super elements of the model.
    pub super_elements: usize,
    /// The thinnest wall a cell keeps normal to its faces, mm (see [`cavity`]): at least
    /// T_min/2, so walls between two cavities are at least T_min.
    pub thinnest_normal_half_wall_mm: f64,
    /// The overhang check of the solid's mesh extracted at `overhang_voxel_mm`.
    pub overhang: crate::overhang::Overhang,
    /// The voxel of that mesh, mm.
    pub overhang_voxel_mm: f64,
    /// Equal to `overhang.violation_percent`.
    pub overhang_violation_percent: f64,
}

/// The postprocessing's stages, seconds (they add up to `postprocess_s` but for the report).
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct PostprocessStages {
    /// The merge applied, the merged lattice's super elements and its solve.
    pub merge_and_final_solve: f64,
    /// The output's printed volume (Monte Carlo).
    pub volume: f64,
    /// The uniform infill's x of the same volume, searched on that estimate.
    pub uniform_x: f64,
    /// The uniform infill's solve.
    pub uniform_solve: f64,
    /// The output's mesh extracted and its overhangs measured.
    pub overhang: f64,
}

/// The octet infill of a part.
pub struct OctetInfill {
    field: Box<dyn Infill>,
    report: OctetReport,
    history: Vec<crate::optimize::Iteration>,
    uniform: OctetSolid,
    optimised: OctetSolid,
    sdf: geom::grid::Grid3<f32>,
    /// `cells.json`'s bytes ([`crate::cells`]).
    cells: Vec<u8>,
}

/// The leaves that carry a surface facet overhanging as a ceiling (eq. 1): those cut by the
/// facet and those cut by the shell's inner side under it (the facet moved in by the shell's
/// thickness), found by points on every such facet spaced a quarter of the finest cell apart.
fn shell_support(lattice: &Lattice, bvh: &MeshBvh, alpha: f64, shell: f64) -> Vec<bool> {
    let mut out = vec![false; lattice.leaves.len()];
    let mesh = bvh.mesh();
    let step = 0.25 * lattice.frame.b.x.min(lattice.frame.b.z);
    for t in 0..mesh.triangles.len() {
        let n = mesh.triangle_normal(t).as_dvec3().to_array();
        if cavity::ceiling_supported(n, alpha) {
            continue;
        }
        let [a, b, c] = mesh.corners(t).map(|p| p.as_dvec3());
        let longest = (b - a).length().max((c - a).length()).max((c - b).length());
        let k = ((longest / step).ceil() as usize).max(1);
        for i in 0..=k {
            for j in 0..=k - i {
                let (u, v) = (i as f64 / k as f64, j as f64 / k as f64);
                let p = a + (b - a) * u + (c - a) * v;
                let inward = geom::glam::DVec3::from_array(n) * shell;
                for q in [p, p - inward] {
                    if let Some(l) = lattice.leaf_at(lattice.frame.to_q(q)) {
                        out[l] = true;
                    }
                }
            }
        }
    }
    out
}

/// The volume of the part of `surface` inside `solid`, by `n` seeded uniform points of its
/// box.
fn solid_volume(surface: &MeshBvh, solid: &OctetSolid, n: usize) -> f64 {
    use rayon::prelude::*;
    let b = surface.mesh().bounds();
    let (lo, size) = (b.min, b.size());
    let mut r = geom::rand::Xorshift64::new(0x2545_F491_4F6C_DD1D);
    let mut u = move || r.f32();
    let points: Vec<Vec3> = (0..n)
        .map(|_| lo + size * Vec3::new(u(), u(), u()))
        .collect();
    let hits = points
        .par_iter()
        .filter(|&&p| surface.inside(p) && solid.eval(p) < 0.0)
        .count();
    hits as f64 / n as f64 * (size.x * size.y * size.z) as f64
}

/// The solid intersected with the part (through the distance grid), for meshing.
struct InPart<'a>(&'a OctetSolid, &'a geom::grid::Grid3<f32>);

impl Field for InPart<'_> {
    fn eval(&self, p: Vec3) -> f32 {
        self.0.eval(p).max(self.1.eval(p))
    }
}

/// The judge's verdict (`fem::judge`) on a printed solid in its part under `load`: the
/// resolution picked from `wall_mm` (the thinnest wall it must resolve: the octet's T_min)
/// within `o`'s element budget, compliance, largest displacement and von Mises stress off
/// the supports and loads at h and 2h with their convergence figures. The load case's
/// materials are the print's (PLA without any).
pub fn judged(
    surface: &MeshBvh,
    solid: &dyn Field,
    load: &LoadCase,
    wall_mm: f64,
    o: &fem::judge::JudgeOptions,
) -> Result<fem::judge::Verdict, OctetError> {
    use fem::judge::{JudgeOptions, Loading, Solid, judge, printed_in_part};
    let (bounds, in_solid) = printed_in_part(surface, solid);
    let s = Solid {
        bounds,
        material_at: &in_solid,
        materials: vec![Material::pla()],
        voxels: None,
    };
    let o = JudgeOptions {
        wall_mm: Some(wall_mm),
        ..o.clone()
    };
    judge(&s, &Loading::Case(load), &o).map_err(OctetError::from)
}

impl OctetInfill {
    /// Optimises the octet infill of the part of `surface` under `load` and makes its solid,
    /// evaluated through its WGSL kernel on `gpu` when one is given; `progress` is told each
    /// stage's name as it starts.
    pub fn new(
        surface: Arc<MeshBvh>,
        load: &LoadCase,
        o: &OctetOptions,
        gpu: Option<&'static geom::gpu::Gpu>,
        progress: &dyn Fn(&str),
    ) -> Result<OctetInfill, OctetError> {
        o.check()?;
        let bounds = surface.mesh().bounds();
        let longest = bounds.size().max_element() as f64;
        if o.lattice.w.min(o.lattice.h) > longest {
            return Err(OctetError::Option {
                what: "the cell's smaller side (mm)",
                why: "at most the part's longest side (no cell fits otherwise)",
                value: o.lattice.w.min(o.lattice.h),
            });
        }
        geom::budget::check(&needs(bounds, o))?;
        // Each stage starts here: a cancel asked for stops the design.
        let told = progress;
        let progress = o.cancel.polled(told, || OctetError::Cancelled);
        let alpha = o.alpha_deg.to_radians();
        let material = load
            .materials
            .first()
            .map_or(o.material.clone(), |m| Material {
                name: m.name.clone(),
                e: m.e,
                nu: m.nu,
                density: m.density,
                yield_mpa: m.r#yield,
            });
        progress("preprocessing (lattice, distance, super elements)")?;
        let t = Instant::now();
        let mut lattice = Lattice::new(&surface, &o.lattice);
        if lattice.leaves.is_empty() {
            return Err(OctetError::Empty);
        }
        let w = o.lattice.w;
        let (spacing, margin, band) = distance_grid_of(o);
        let sdf = distance_grid(&surface, spacing as f32, margin as f32, band as f32);
        let mut sm0 = SuperModel::new(&lattice, &sdf, load, material.clone(), &o.super_elements)?;
        let support = shell_support(&lattice, &surface, alpha, o.shell_mm);
        let xs = cavity::levels(o.beso.levels, o.beso.x_lo);
        let thinnest: Vec<usize> = lattice
            .cells()
            .zip(&support)
            .map(|(k, &s)| {
                if !s {
                    return o.beso.levels - 1;
                }
                let lo = x_min_bridge(axial_length(&lattice.frame, k), o.eps_max_mm);
                (0..o.beso.levels).rev().find(|&l| xs[l] >= lo).unwrap_or(0)
            })
            .collect();
        let preprocess_s = t.elapsed().as_secs_f64();
        progress("thickness optimisation (BESO on super elements)")?;
        let t = Instant::now();
        let t_it = std::cell::Cell::new(Instant::now());
        let count = std::cell::Cell::new(0usize);
        let frame = lattice.frame;
        let x_min = |k: &crate::lattice::CellKey| x_min_wall(inradius(&frame, k), o.t_min_mm);
        let no_merge = vec![true; lattice.leaves.len()];
        let fixed = if o.merge { &support } else { &no_merge };
        let volume0 = sm0.cell_volume.clone();
        let plan = |x: &[f64]| plan_merge(&lattice, x, fixed, &volume0, &x_min);
        let printed = |x: &[f64]| plan(x).printed;
        // The optimisation's merge: planned afresh each iteration until it is frozen, then
        // the last fresh plan's topology (optimize's module docs).
        let last_plan: std::cell::RefCell<Option<crate::optimize::MergePlan>> =
            std::cell::RefCell::new(None);
        let mut printed_in_loop = |x: &[f64], frozen: bool| {
            let mut last = last_plan.borrow_mut();
            match (frozen, last.as_ref()) {
                (true, Some(f)) => plan_frozen(&lattice, x, &volume0, &x_min, f).printed,
                _ => {
                    let p = plan(x);
                    let out = p.printed.clone();
                    *last = Some(p);
                    out
                }
            }
        };
        // The least volume fraction the lattice prints with: every cell at its thinnest,
        // merged. A target below it cannot be met: refused before the optimisation.
        let v_all: f64 = volume0.iter().sum();
        let fraction =
            |xp: &[f64]| xp.iter().zip(&volume0).map(|(x, v)| x * v).sum::<f64>() / v_all;
        let thinnest_x: Vec<f64> = thinnest.iter().map(|&l| xs[l]).collect();
        let least = fraction(&printed(&thinnest_x));
        if o.beso.target < least - o.beso.band {
            return Err(OctetError::Unreachable {
                target: o.beso.target,
                least,
                t_min: o.t_min_mm,
            });
        }
        // Its solves poll the design's cancel.
        let mut beso = o.beso.clone();
        beso.solve.cancel = o.cancel.clone();
        let opt = optimize(
            &mut sm0,
            &thinnest,
            &mut printed_in_loop,
            &beso,
            &mut |it| {
                let k = count.replace(count.get() + 1);
                told(&format!(
                    "  iteration {k}: compliance {:.5e} N·mm, volume fraction {:.4}, {} PCG iterations (set-up {:.2} s, PCG {:.2} s), {:.2} s",
                    it.compliance,
                    it.volume_fraction,
                    it.pcg_iterations,
                    it.setup_s,
                    it.pcg_s,
                    t_it.replace(Instant::now()).elapsed().as_secs_f64()
                ));
                !o.cancel.requested()
            },
        )?;
        if o.cancel.requested() {
            return Err(OctetError::Cancelled);
        }
        let optimisation_s = t.elapsed().as_secs_f64();
        progress("topology merge, comparison, volume")?;
        let t = Instant::now();
        let cells_initial = lattice.leaves.len();
        let compliance_levels = opt.history.last().map_or(f64::NAN, |h| h.compliance);
        let lattice0 = lattice.clone();
        let plan = match (opt.merge_frozen_at, last_plan.borrow().as_ref()) {
            (Some(_), Some(f)) => plan_frozen(&lattice, &opt.x, &volume0, &x_min, f),
            _ => plan(&opt.x),
        };
        let merge = plan.report;
        let (x, _) = merge_thin(&mut lattice, &plan, fixed);
        let mut sm1 = SuperModel::new(&lattice, &sdf, load, material.clone(), &o.super_elements)?;
        // Started from the optimisation's last displacement: the same printed design on the
        // same grid (a merged cell's share of a super element is its children's), solved on
        // to 1e-6.
        let final_sol = sm1.solve(&x, &SolveOptions::default(), Some(&opt.u))?;
        let t_final = t.elapsed().as_secs_f64();
        let lattice_fraction = x
            .iter()
            .zip(&sm1.cell_volume)
            .map(|(x, v)| x * v)
            .sum::<f64>()
            / v_all;
        let cells = crate::cells::CellsFile::new(&lattice, &x, o.t_min_mm).to_bytes();
        let sigma: Vec<f64> = x.iter().map(|&v| cavity::sigma_of(v)).collect();
        let optimised = OctetSolid::new(&lattice, &sigma, &sdf, o.shell_mm);
        let part = surface.mesh().signed_volume();
        let volume_mm3 = solid_volume(&surface, &optimised, 200_000);
        let t_volume = t.elapsed().as_secs_f64();
        // The uniform infill of the same printed volume: every initial cell at one x, found on
        // the same seeded volume estimate (monotone in x; below). It is not held to
        // T_min (at the finest cells no uniform x both prints T_min walls and reaches the
        // volume: the finest tetrahedra alone need x ≥ 0.94 at w = 2 mm, T_min = 0.4 mm), so
        // the comparison credits the uniform infill with walls thinner than the optimised
        // one may have.
        let uniform_cells = |xu: f64| vec![xu; cells_initial];
        let uniform_of = |xu: f64| {
            let sigma: Vec<f64> = uniform_cells(xu)
                .into_iter()
                .map(cavity::sigma_of)
                .collect();
            OctetSolid::new(&lattice0, &sigma, &sdf, o.shell_mm)
        };
        // The root of vol(x) − volume_mm3 by regula falsi with the Illinois rule (vol is
        // nearly affine in x: the shell plus x times the cells), bracketed by x = 0 and 1;
        // it stops when the volumes agree to one sample of the estimate (box / points, below
        // its resolution) or the bracket is 2⁻¹⁴ wide, as the bisection it replaces was
        // (14 estimates; this takes about 5).
        let samples = 200_000;
        let box_mm3 = {
            let s = surface.mesh().bounds().size();
            (s.x * s.y * s.z) as f64
        };
        let f = |xu: f64| solid_volume(&surface, &uniform_of(xu), samples) - volume_mm3;
        let xu = geom::roots::illinois(
            &f,
            (0.0, f(0.0)),
            (1.0, f(1.0)),
            box_mm3 / samples as f64,
            1.0 / 16384.0,
            30,
        );
        let uniform = uniform_of(xu);
        let t_search = t.elapsed().as_secs_f64();
        let uniform_sol = sm0.solve(&uniform_cells(xu), &SolveOptions::default(), None)?;
        let t_uniform = t.elapsed().as_secs_f64();
        let thinnest_wall = lattice
            .cells()
            .zip(&x)
            .map(|(k, &v)| cavity::normal_half_wall(&frame, k, v))
            .fold(f64::INFINITY, f64::min);
        // The overhang check on the solid's mesh at an eighth of the finest cell.
        let voxel = (0.125 * w).max(0.05) as f32;
        let b = surface.mesh().bounds();
        let lo = b.min - Vec3::splat(2.0 * voxel);
        let dims = (b.size() + Vec3::splat(4.0 * voxel))
            .to_array()
            .map(|s| (s / voxel).ceil() as usize + 1);
        let mesh = geom::isosurface::extract_field(&InPart(&optimised, &sdf), lo, voxel, dims, 0.0);
        let depth = (0.5 * o.shell_mm as f32).max(voxel);
        let overhang =
            crate::overhang::measure(&mesh, alpha, o.eps_max_mm, &|p| sdf.eval(p) < -depth);
        let t_overhang = t.elapsed().as_secs_f64();
        let report = OctetReport {
            postprocess_stages_s: PostprocessStages {
                merge_and_final_solve: t_final,
                volume: t_volume - t_final,
                uniform_x: t_search - t_volume,
                uniform_solve: t_uniform - t_search,
                overhang: t_overhang - t_uniform,
            },
            final_pcg_iterations: final_sol.solution.stats.iterations,
            preprocess_s,
            iterations: opt.history.len(),
            optimisation_s,
            postprocess_s: t.elapsed().as_secs_f64(),
            cells: lattice.leaves.len(),
            cells_initial,
            volume_mm3,
            volume_fraction: volume_mm3 / part,
            lattice_volume_fraction: lattice_fraction,
            target_volume_fraction: o.beso.target,
            least_volume_fraction: least,
            compliance_uniform: uniform_sol.compliance,
            uniform_x: xu,
            compliance_optimised: final_sol.compliance,
            compliance_levels,
            converged: opt.converged,
            merge_frozen_at: opt.merge_frozen_at,
            merge,
            shell_support_cells: support.iter().filter(|&&s| s).count(),
            super_elements: sm1.model.material.iter().filter(|&&m| m != 0).count(),
            thinnest_normal_half_wall_mm: thinnest_wall,
            overhang,
            overhang_voxel_mm: voxel as f64,
            overhang_violation_percent: overhang.violation_percent,
        };
        let params = serde_json::json!({
            "cell_mm": [o.lattice.w, o.lattice.h],
            "volume_fraction": o.beso.target,
            "levels": o.beso.levels,
            "x_lo": o.beso.x_lo,
            "alpha_deg": o.alpha_deg,
            "t_min_mm": o.t_min_mm,
            "eps_max_mm": o.eps_max_mm,
            "shell_mm": o.shell_mm,
            "cells": report.cells,
        });
        let field_solid = OctetSolid::new(&lattice, &sigma, &sdf, o.shell_mm);
        let field = FieldInfill::new(field_solid, "octet", params);
        let field: Box<dyn Infill> = match gpu {
            Some(g) => Box::new(GpuFieldInfill(FieldInfill {
                gpu: Some(g),
                ..field
            })),
            None => Box::new(field),
        };
        Ok(OctetInfill {
            field,
            report,
            history: opt.history,
            uniform,
            optimised,
            sdf,
            cells,
        })
    }

    /// What `report.json` says.
    pub fn report(&self) -> &OctetReport {
        &self.report
    }

    /// The thickness optimisation's iterations, as `history.csv` has them.
    pub fn history(&self) -> &[crate::optimize::Iteration] {
        &self.history
    }

    /// The optimised solid (shell and walls, negative inside; intersect with the part).
    pub fn solid(&self) -> &OctetSolid {
        &self.optimised
    }

    /// The uniform infill of the same printed volume: every initial cell at one x.
    pub fn uniform_solid(&self) -> &OctetSolid {
        &self.uniform
    }

    /// The part's signed-distance grid the solids use.
    pub fn distance(&self) -> &geom::grid::Grid3<f32> {
        &self.sdf
    }
}

impl OctetInfill {
    /// The files it writes beside the slices, by name.
    pub fn files(&self) -> Vec<(String, Vec<u8>)> {
        let report = serde_json::to_string_pretty(&self.report).expect("plain numbers") + "\n";
        let mut csv = String::from(
            "iteration,compliance_n_mm,volume_fraction,case,p_add,p_dec,damping,merge_frozen\n",
        );
        for (k, it) in self.history.iter().enumerate() {
            csv += &format!(
                "{k},{:e},{},{},{},{},{},{}\n",
                it.compliance,
                it.volume_fraction,
                it.case,
                it.p_add,
                it.p_dec,
                it.damping,
                it.merge_frozen as u8
            );
        }
        let c: Vec<f64> = self.history.iter().map(|h| h.compliance).collect();
        let v: Vec<f64> = self.history.iter().map(|h| h.volume_fraction).collect();
        vec![
            ("report.json".into(), report.into_bytes()),
            ("history.csv".into(), csv.into_bytes()),
            ("history.png".into(), crate::plot::history_png(&c, &v)),
            ("cells.json".into(), self.cells.clone()),
        ]
    }

    /// The design as the slicer's infill: its solid, sliced through its field (on the GPU
    /// when one was given), with [`Self::files`] beside the slices.
    pub fn into_infill(self) -> DesignedInfill {
        DesignedInfill {
            files: self.files(),
            pillar_radius: self.field.pillar_radius(),
            name: "octet".into(),
            solid: self.field,
        }
    }
}
