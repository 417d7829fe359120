//! The slicer as a library: [`Args`] (every flag, with its help) and [`run`], so scripts and
//! tests drive exactly what the command line does. Geometry lives in `geom`; this crate only
//! plans, streams slices to files and reports.
//!
//! ```
//! // The embedded 20 mm cube (rounded edges), solid, in 1 mm pixels and layers, without
//! // supports.
//! let model = concat!(env!("CARGO_MANIFEST_DIR"), "/../../assets/cube20.stl");
//! let out = std::env::temp_dir().join(format!("trabecula-doc-{}", std::process::id()));
//! let args = slicer::Args::from_args([
//!     model, "-q", "--infill", "solid", "--pixel-size", "1", "--layer-height", "1",
//!     "--supersample", "1", "--supports", "none", "-o", out.to_str().unwrap(),
//! ])?;
//! let run = slicer::run(&args)?;
//! assert_eq!(run.manifest.slices, 20);
//! // The slices hold the part's volume (the mesh's, by its divergence theorem) within 0.1 %.
//! let (sliced, model) = (run.manifest.sliced_volume_mm3, run.manifest.model_volume_mm3);
//! assert!((sliced - model).abs() < 1e-3 * model, "{sliced} vs {model} mm³");
//! std::fs::remove_dir_all(&out)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

mod cli;
mod export;
mod finish;
mod infills;
mod islands;
mod output;
mod shard;
mod sl1;
mod supports;

pub use cli::{Args, DecideArgs, FinishArgs, Infill, IslandPolicy, MergeArgs, Skin, SupportMode};
pub use export::MeshReport;
pub use output::{Manifest, RunStats, remove_partials};
pub use shard::{decide, finish, merge};
pub use sl1::Printer;
pub use supports::{IslandReport, MidAir, SupportOptions, SupportReport};

use geom::bvh::MeshBvh;
use geom::raster::{LayerPlan, PixelGrid};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

/// Why a run wrote nothing.
#[derive(Debug, thiserror::Error)]
pub enum SliceError {
    /// The model could not be read, or is not a closed surface.
    #[error(transparent)]
    Mesh(#[from] geom::MeshError),
    /// An option, or the combination of options and model, cannot give a print (the
    /// message names the flag).
    #[error("{0}")]
    Option(String),
    /// An output could not be written.
    #[error("{path}: {reason}")]
    Output {
        /// The output.
        path: PathBuf,
        /// What went wrong.
        reason: String,
    },
    /// Ctrl-C or SIGTERM: the partial outputs were removed.
    #[error("interrupted: nothing was written")]
    Interrupted,
}

/// Rotates the model about x, then y, then z (degrees).
fn orient(mesh: &mut geom::Mesh, deg: [f64; 3]) {
    if let Some(r) = rotation(deg) {
        for p in &mut mesh.positions {
            *p = (r * p.as_dvec3()).as_vec3();
        }
    }
}

/// The rotation of --rotate (none for 0,0,0).
pub(crate) fn rotation(deg: [f64; 3]) -> Option<geom::glam::DQuat> {
    (deg != [0.0; 3]).then(|| {
        geom::glam::DQuat::from_rotation_z(deg[2].to_radians())
            * geom::glam::DQuat::from_rotation_y(deg[1].to_radians())
            * geom::glam::DQuat::from_rotation_x(deg[0].to_radians())
    })
}

fn model_stem(args: &Args) -> String {
    args.model
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "model".into())
}

/// What a run produced.
#[derive(Debug)]
pub struct Summary {
    /// The output directory.
    pub output: PathBuf,
    /// What `manifest.json` says.
    pub manifest: Manifest,
    /// The mesh written with `--export-mesh`.
    pub mesh: Option<MeshReport>,
    /// Wall time of the run, s.
    pub seconds: f64,
}

/// The size of the model's box after rotating it by `deg`.
fn rotated_size(mesh: &geom::Mesh, deg: [f64; 3]) -> geom::glam::DVec3 {
    let r = rotation(deg).unwrap_or_default();
    let pts: Vec<geom::glam::Vec3> = mesh
        .positions
        .iter()
        .map(|p| (r * p.as_dvec3()).as_vec3())
        .collect();
    geom::mesh::Aabb::from_points(&pts).size().as_dvec3()
}

/// Refuses a part (lifted by `lift`) larger than the printer's bed, naming a quarter-turn
/// orientation that would fit, if one does.
fn check_bed(
    args: &Args,
    mesh: &geom::Mesh,
    bed: [f64; 3],
    lift: f64,
    brim: f64,
) -> Result<(), SliceError> {
    let fits = |s: geom::glam::DVec3| {
        s.x + 2.0 * brim <= bed[0] && s.y + 2.0 * brim <= bed[1] && s.z + lift <= bed[2]
    };
    let size = mesh.bounds().size().as_dvec3();
    if fits(size) {
        return Ok(());
    }
    // Quarter turns about x, y and z, applied after the given orientation.
    let hint = (1..8)
        .map(|k: u32| [0, 1, 2].map(|a| if k & (1 << a) != 0 { 90.0 } else { 0.0 }))
        .find(|&t| fits(rotated_size(mesh, t)))
        .map(|t| {
            let total: Vec<String> = (0..3)
                .map(|k| format!("{}", args.rotate[k] + t[k]))
                .collect();
            format!("--rotate {} would fit", total.join(","))
        })
        .unwrap_or_else(|| "no quarter turn fits: scale it (--units) or split it".into());
    Err(SliceError::Option(format!(
        "{}: the model is {:.1} × {:.1} × {:.1} mm{}, larger than the bed {} × {} × {} mm; {hint}",
        args.model.display(),
        size.x,
        size.y,
        size.z,
        if lift > 0.0 {
            format!(" plus {lift:.1} mm of support lift and a {brim:.1} mm pad brim")
        } else {
            String::new()
        },
        bed[0],
        bed[1],
        bed[2]
    )))
}

/// Is `a` the same file as `b`, or would writing `a` replace `b`?
fn same_file(a: &std::path::Path, b: &std::path::Path) -> bool {
    match (a.canonicalize(), b.canonicalize()) {
        (Ok(x), Ok(y)) => x == y,
        _ => false,
    }
}

/// Every output path, checked before any work: an archive never replaces the model, an
/// existing file (without --force), a directory, or lands inside the slice directory.
fn check_outputs(args: &Args) -> Result<(), SliceError> {
    let out = args.output_dir();
    let bad = |path: &std::path::Path, reason: String| SliceError::Output {
        path: path.into(),
        reason,
    };
    if same_file(&out, &args.model) {
        return Err(bad(
            &out,
            "is the input model: choose another output directory (-o)".into(),
        ));
    }
    if out.exists() && !out.is_dir() {
        return Err(bad(
            &out,
            "is a file, not a directory: choose another output directory (-o)".into(),
        ));
    }
    if let Some(mesh) = &args.export_mesh {
        check_archive("--export-mesh", mesh, &out, Some(&args.model), args.force)?;
    }
    match &args.sl1 {
        // A shard writes no archive (merge does): its --sl1 names only the printer's grid.
        Some(_) if args.slices.is_some() || args.shard.is_some() => Ok(()),
        Some(sl1) => check_archive("--sl1", sl1, &out, Some(&args.model), args.force),
        None => Ok(()),
    }
}

/// An archive path that destroys nothing: not the model, not a directory, not inside the
/// slice directory `out`, not an existing file without `force`.
pub(crate) fn check_archive(
    flag: &str,
    sl1: &std::path::Path,
    out: &std::path::Path,
    model: Option<&std::path::Path>,
    force: bool,
) -> Result<(), SliceError> {
    let bad = |path: &std::path::Path, reason: String| SliceError::Output {
        path: path.into(),
        reason,
    };
    if model.is_some_and(|m| same_file(sl1, m)) {
        return Err(bad(
            sl1,
            format!("is the input model: {flag} would destroy it"),
        ));
    }
    if sl1.is_dir() {
        return Err(bad(
            sl1,
            format!("is a directory: {flag} names the file to write"),
        ));
    }
    let parent = match sl1.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(bad(
            sl1,
            format!("its directory {} does not exist", parent.display()),
        ));
    }
    let inside_out = parent
        .canonicalize()
        .ok()
        .zip(out.canonicalize().ok())
        .is_some_and(|(p, o)| p.starts_with(o));
    if inside_out || sl1.starts_with(out) {
        return Err(bad(
            sl1,
            format!(
                "lies in the slice directory {}, which each run replaces: write {flag} elsewhere",
                out.display()
            ),
        ));
    }
    if sl1.exists() && !force {
        return Err(bad(sl1, "exists: add --force to replace it".into()));
    }
    Ok(())
}

/// Refuses a part no slice of which could hold a solid pixel.
fn check_printable(args: &Args, b: geom::mesh::Aabb) -> Result<(), SliceError> {
    let size = b.size().as_dvec3();
    let pixel = if args.sl1.is_some() {
        args.printer.profile().pixel()
    } else {
        args.pixel_size
    };
    let why = if size.x.min(size.y) < pixel {
        Some(format!(
            "the part is {:.4} × {:.4} mm across, less than one pixel of {pixel} mm (--pixel-size, or --units if its numbers are not mm)",
            size.x, size.y
        ))
    } else if args.layer_height > size.z {
        Some(format!(
            "the layer ({} mm) is taller than the part ({:.4} mm): its one slice would sample above it (--layer-height)",
            args.layer_height, size.z
        ))
    } else if args.infill == Infill::SchwarzP
        && !(2.0 * pixel..=size.max_element()).contains(&(args.schwarz_period as f64))
    {
        Some(format!(
            "--schwarz-period {} mm is outside [{:.4}, {:.4}] mm: below two pixels of {pixel} mm its surface aliases into noise, above the part's longest side not one period fits",
            args.schwarz_period,
            2.0 * pixel,
            size.max_element()
        ))
    } else if args.infill == Infill::Foam
        && args.skin == Skin::Solid
        && args.drain_holes > 0
        && args.drain_mm as f64 > size.min_element()
    {
        Some(format!(
            "a drain hole of {} mm (--drain-mm) is wider than the part ({:.2} mm at its narrowest)",
            args.drain_mm,
            size.min_element()
        ))
    } else {
        None
    };
    match why {
        Some(w) => Err(SliceError::Option(format!(
            "{}: nothing to print: {w}",
            args.model.display()
        ))),
        None => Ok(()),
    }
}

/// The most pixels a slice may have (a 20 000 × 20 000 image).
const MAX_SLICE_PIXELS: f64 = 4e8;
/// The most slices a stack may have.
const MAX_SLICES: f64 = 1e7;
/// The most pixels a stack may have: 2·10¹² (a day and a half of slicing at the foam's
/// 14 Mpx/s on 2 cores).
const MAX_STACK_PIXELS: f64 = 2e12;

/// Counts, before any work, what the run would allocate or stream: the pixels of a slice,
/// the slices, their product, and the infill's own grids ([`infills::needs`]), all in f64
/// ([`geom::budget`]), so a huge coordinate or option is refused with the size it would need.
fn check_budget(args: &Args, b: geom::mesh::Aabb) -> Result<(), SliceError> {
    use geom::budget::{Need, box_size};
    let size = box_size(b);
    let across = match &args.sl1 {
        Some(_) => args.printer.profile().pixels.map(|n| n as f64),
        None => {
            // The grid's margin and the pad's brim around the part, as `plan_run` lays them.
            let s = supports::SupportOptions::default();
            let margin = 2.0 * (2.0 + ((s.pad_brim + s.pillar_radius) / args.pixel_size).ceil());
            let across = |s: f64| (s / args.pixel_size).ceil() + margin;
            [across(size[0]), across(size[1])]
        }
    };
    let px = across[0] * across[1];
    let slices = (size[2] + args.support_lift.max(0.0)) / args.layer_height + 1.0;
    let mut needs = vec![
        Need::new(
            "a slice's pixels",
            px,
            MAX_SLICE_PIXELS,
            2.0 * (args.supersample * args.supersample) as f64,
            "use a larger --pixel-size (or check the model's units and coordinates: --units)",
        ),
        Need::new(
            "the slices",
            slices,
            MAX_SLICES,
            0.0,
            "use a larger --layer-height (or check the model's units: --units)",
        ),
        Need::new(
            "the stack's pixels (slices × pixels)",
            px * slices,
            MAX_STACK_PIXELS,
            1.0,
            "use a larger --pixel-size or --layer-height",
        ),
    ];
    needs.extend(infills::needs(args, b));
    geom::budget::check(&needs).map_err(|e| {
        SliceError::Option(format!(
            "{} ({:.4} × {:.4} × {:.4} mm): refused before any work: {e}",
            args.model.display(),
            size[0],
            size[1],
            size[2]
        ))
    })
}

static CANCEL: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Asks the runs in progress to stop at their next slice window, or the next stage or round
/// of an optimising design (from a signal handler):
/// they return [`SliceError::Interrupted`], and their staged outputs are removed.
pub fn cancel() {
    CANCEL.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Has [`cancel`] been called?
pub fn cancelled() -> bool {
    CANCEL.load(std::sync::atomic::Ordering::SeqCst)
}

/// What a caller watching a run sees and controls: how many of its slices are made and a
/// cancel flag of its own (the viewer's progress bar and Cancel button; the command line
/// uses [`cancel`], which stops every run of the process).
#[derive(Clone, Debug, Default)]
pub struct Control {
    /// Slices made so far (raw layers, before the top-down finishing of their window).
    pub done: Arc<std::sync::atomic::AtomicUsize>,
    /// Slices of the run, set once it is planned (0 before).
    pub total: Arc<std::sync::atomic::AtomicUsize>,
    /// Set it to stop this run at its next window: it returns [`SliceError::Interrupted`],
    /// and its staged outputs are removed.
    pub cancel: Arc<std::sync::atomic::AtomicBool>,
}

impl Control {
    /// Has this run, or every run ([`cancel`]), been asked to stop?
    pub fn cancelled(&self) -> bool {
        cancelled() || self.cancel.load(std::sync::atomic::Ordering::SeqCst)
    }
}

/// The infill the job `args` describe builds, with the part it fills (the model loaded,
/// validated and oriented as [`run`] does it): what the viewer's close-up samples in a box
/// to show the structure in 3D before printing.
pub fn infill_of(args: &Args) -> Result<(Box<dyn geom::infill::Infill>, Arc<MeshBvh>), SliceError> {
    let Planned { infill, bvh, .. } = plan_run(args, &geom::process::Cancel::new(cancelled))?;
    Ok((infill, bvh))
}

/// Loads, validates and slices the model as `args` say. Slices are written one window after
/// another, so memory does not grow with their number; the output directory appears only when
/// every file is complete.
pub fn run(args: &Args) -> Result<Summary, SliceError> {
    run_with(args, &Control::default())
}

/// [`run`], reporting its progress into `control` and stopping when it is cancelled: the
/// same job, stages and bytes.
pub fn run_with(args: &Args, control: &Control) -> Result<Summary, SliceError> {
    if args.slices.is_some() || args.shard.is_some() {
        return Err(SliceError::Option(
            "--slices and --shard write a shard of the run: slicer::run_shard (the command line does this itself)".into(),
        ));
    }
    let Planned {
        spec,
        mut infill,
        bvh,
        grid,
        plan,
        gpu,
        t0,
        t_load,
    } = plan_run(args, &{
        let control = control.clone();
        geom::process::Cancel::new(move || control.cancelled())
    })?;
    let mesh = mesh_plan(args, &mut *infill, &bvh)?;
    let out_dir = args.output_dir();
    let mut fin = finish::Finisher::new(
        &spec,
        &out_dir,
        args.sl1.as_deref(),
        false,
        args.svg,
        args.quiet,
    )?;
    let t_slice = Instant::now();
    let ordering = std::sync::atomic::Ordering::SeqCst;
    control.total.store(plan.count, ordering);
    let held = finish::stream(&spec, &mut fin, window(), |chunk| {
        if control.cancelled() {
            return Err(SliceError::Interrupted);
        }
        let raw = stream(&grid, &plan, &bvh, &mut *infill, chunk)?;
        control.done.fetch_add(chunk.len(), ordering);
        Ok(raw)
    })?;
    let slice_s = t_slice.elapsed().as_secs_f64();
    let manifest = fin.manifest(&held)?;
    let total = t0.elapsed().as_secs_f64();
    let px = (plan.count * grid.width * grid.height) as f64;
    let run = output::RunStats {
        load_s: t_load,
        slice_s,
        total_s: total,
        pixels_per_s: px / slice_s.max(1e-9),
        slices_per_s: plan.count as f64 / slice_s.max(1e-9),
        threads: rayon::current_num_threads(),
        gpu: gpu.map(|g| g.info.name.clone()),
        peak_rss_mb: geom::process::peak_rss_mb(),
        shards: 0,
    };
    fin.commit(&manifest, infill.files(), &run)?;
    if !args.quiet {
        summarize(&manifest, &out_dir, total, px / slice_s.max(1e-9));
    }
    let mesh = match mesh {
        Some(m) => Some(write_mesh(args, &mut *infill, &bvh, m)?),
        None => None,
    };
    Ok(Summary {
        output: out_dir,
        manifest,
        mesh,
        seconds: t0.elapsed().as_secs_f64(),
    })
}

/// Writes the shard `--slices A..B` of the run (see [`Args::slices`]): its raw layers and
/// `shard.json`, into the output directory. Returns that directory.
pub fn run_shard(args: &Args) -> Result<PathBuf, SliceError> {
    if args.slices.is_none() && args.shard.is_none() {
        return Err(SliceError::Option(
            "run_shard needs --slices A..B or --shard K/N".into(),
        ));
    }
    let Planned {
        spec,
        mut infill,
        bvh,
        grid,
        plan,
        ..
    } = plan_run(args, &geom::process::Cancel::new(cancelled))?;
    let range = match (args.slices, args.shard) {
        (Some(r), _) => r,
        (None, Some((k, n))) => shard_range(k, n, &bvh, &grid, &plan),
        (None, None) => unreachable!("checked above"),
    };
    let out_dir = args.output_dir();
    shard::write(
        args,
        &spec,
        &mut *infill,
        &bvh,
        &grid,
        &plan,
        range,
        &out_dir,
    )?;
    Ok(out_dir)
}

/// Shard k of n: a range of slices of about 1/n of the run's work. A slice costs about one
/// unit per pixel inside the part (where the infill is evaluated) and [`GRID_COST`] per pixel
/// of the grid (finding, encoding and writing it), estimated from the part's section areas
/// at up to 256 heights: every shard computes the same cuts, from the model alone.
fn shard_range(
    k: usize,
    n: usize,
    bvh: &MeshBvh,
    grid: &PixelGrid,
    plan: &LayerPlan,
) -> (usize, usize) {
    let count = plan.count;
    let samples = count.clamp(1, 256);
    let at = |j: usize| (j as f64 + 0.5) * count as f64 / samples as f64 - 0.5;
    let areas: Vec<f64> = (0..samples)
        .into_par_iter()
        .map(|j| {
            bvh.section(plan.z(at(j).round().clamp(0.0, count as f64 - 1.0) as usize))
                .area()
                .abs()
        })
        .collect();
    let px = grid.pixel * grid.pixel;
    let fixed = GRID_COST * (grid.width * grid.height) as f64;
    // Each slice's cost, the section area interpolated between the samples around it.
    let mut prefix = vec![0.0; count + 1];
    for i in 0..count {
        let t = (i as f64 + 0.5) * samples as f64 / count as f64 - 0.5;
        let (j0, f) = (
            t.floor().clamp(0.0, samples as f64 - 1.0) as usize,
            t - t.floor(),
        );
        let j1 = (j0 + 1).min(samples - 1);
        let area = if t < 0.0 {
            areas[0]
        } else {
            areas[j0] * (1.0 - f) + areas[j1] * f
        };
        prefix[i + 1] = prefix[i] + area / px + fixed;
    }
    let cut = |k: usize| {
        if k == 0 {
            return 0;
        }
        if k >= n {
            return count;
        }
        let goal = prefix[count] * k as f64 / n as f64;
        prefix.partition_point(|&p| p < goal).min(count)
    };
    (cut(k), cut(k + 1))
}

/// A grid pixel's cost relative to an inside pixel's in [`shard_range`] (measured on spot
/// with the foam: 5 ms a slice of 0.9 M pixels outside the part, 75 ns an inside pixel).
const GRID_COST: f64 = 0.07;

/// The mesh export of the flags: its path and voxel, and its estimated triangles (refused
/// above `--max-triangles`, before any other work).
fn mesh_plan<'a>(
    args: &'a Args,
    infill: &mut dyn geom::infill::Infill,
    bvh: &MeshBvh,
) -> Result<Option<(&'a std::path::Path, f64, usize)>, SliceError> {
    let Some(path) = &args.export_mesh else {
        return Ok(None);
    };
    let voxel = args.mesh_voxel.unwrap_or(2.0 * args.pixel_size);
    let estimated = export::check(infill, bvh, voxel, args.max_triangles)?;
    Ok(Some((path, voxel, estimated)))
}

/// Writes the planned mesh, saying what it holds.
fn write_mesh(
    args: &Args,
    infill: &mut dyn geom::infill::Infill,
    bvh: &MeshBvh,
    (path, voxel, estimated): (&std::path::Path, f64, usize),
) -> Result<MeshReport, SliceError> {
    let r = export::write(infill, bvh, path, voxel, estimated)?;
    if !args.quiet {
        eprintln!(
            "mesh: {} triangles, {} vertices at {voxel} mm voxels, {:.1} mm³ → {}",
            r.triangles, r.vertices, r.volume_mm3, r.path
        );
    }
    Ok(r)
}

/// Writes only `--export-mesh` (`--no-slices`): the printed part as a watertight mesh (see
/// [`Args::export_mesh`]). [`run`] writes it too, after the slices, when it is asked for.
pub fn export_mesh(args: &Args) -> Result<MeshReport, SliceError> {
    let Planned {
        mut infill, bvh, ..
    } = plan_run(args, &geom::process::Cancel::new(cancelled))?;
    let Some(m) = mesh_plan(args, &mut *infill, &bvh)? else {
        return Err(SliceError::Option(
            "export_mesh needs --export-mesh FILE".into(),
        ));
    };
    write_mesh(args, &mut *infill, &bvh, m)
}

/// What the first stage decides: the spec of the run and what streams it.
struct Planned {
    spec: finish::Spec,
    infill: Box<dyn geom::infill::Infill>,
    bvh: Arc<MeshBvh>,
    grid: PixelGrid,
    plan: LayerPlan,
    gpu: Option<&'static geom::gpu::Gpu>,
    t0: Instant,
    t_load: f64,
}

/// Loads, validates, orients and checks the model, decides supports, the layers and the
/// pixel grid, and builds the infill (an optimising design polls `cancel`).
fn plan_run(args: &Args, cancel: &geom::process::Cancel) -> Result<Planned, SliceError> {
    let t0 = Instant::now();
    args.check()?;
    let load = geom::io::LoadOptions { units: args.units };
    let opts = geom::validate::ValidateOptions {
        repair: args.repair,
        allow_open: args.allow_open,
    };
    check_outputs(args)?;
    let (mut mesh, report) = geom::validate::load_valid(&args.model, &load, &opts)?;
    orient(&mut mesh, args.rotate);
    let bounds = mesh.bounds();
    check_printable(args, bounds)?;
    check_budget(args, bounds)?;

    // Supports: wanted (auto) where the part needs them, the part then lifted whole layers.
    let support_opts = supports::SupportOptions {
        angle_deg: args.support_angle,
        lift_mm: args.support_lift,
        ..Default::default()
    };
    let mode = match (args.supports, args.islands) {
        (Some(m), _) => m,
        (None, IslandPolicy::Drop) => SupportMode::None,
        (None, IslandPolicy::Pillar) => SupportMode::Auto,
    };
    let needed = supports::needs_supports(&mesh, args.support_angle, args.layer_height);
    let with_supports = mode == SupportMode::Auto && needed.is_some();
    let lift_layers = if with_supports {
        (args.support_lift / args.layer_height - 1e-9)
            .ceil()
            .max(0.0) as usize
    } else {
        0
    };
    let lift = lift_layers as f64 * args.layer_height;
    let bed = match (&args.sl1, args.bed_mm) {
        (Some(_), b) => Some(sl1::bed(
            args.printer,
            b.map_or(args.printer.profile().max_print_height, |b| b[2]),
        )),
        (None, b) => b,
    };
    // The pad reaches beyond the outermost pillars.
    let brim = if with_supports {
        support_opts.pad_brim + support_opts.pillar_radius
    } else {
        0.0
    };
    if let Some(bed) = bed {
        check_bed(args, &mesh, bed, lift, brim)?;
    }
    let t_load = t0.elapsed().as_secs_f64();
    let bvh = Arc::new(MeshBvh::new(mesh));
    let gpu = if args.gpu && args.infill != Infill::Solid {
        geom::gpu::Gpu::get_or_warn()
    } else {
        None
    };
    let infill = infills::build(args, &bvh, gpu, cancel)?;

    let model_plan = LayerPlan::new(bounds.min.z as f64, bounds.max.z as f64, args.layer_height);
    let plan = LayerPlan {
        z_min: model_plan.z_min - lift,
        layer_height: model_plan.layer_height,
        count: model_plan.count + lift_layers,
    };
    let grid = match &args.sl1 {
        Some(_) => sl1::grid(args.printer, bounds, args.supersample),
        None => {
            // Room for the pad's brim around supports.
            let margin = if with_supports {
                2 + ((support_opts.pad_brim + support_opts.pillar_radius) / args.pixel_size).ceil()
                    as usize
            } else {
                2
            };
            PixelGrid::covering(bounds, args.pixel_size, margin, args.supersample)
        }
    };
    // The pad: whole layers at the bottom of the lift.
    let pad_layers =
        ((support_opts.pad_thickness / args.layer_height - 1e-9).ceil() as usize).min(lift_layers);
    let pad_mm = pad_layers as f64 * args.layer_height;
    let pillars = args.islands == IslandPolicy::Pillar;
    let size = bounds.size().as_dvec3();
    let spec = finish::Spec {
        model: args
            .model
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        model_stem: model_stem(args),
        model_volume_mm3: report.signed_volume,
        model_size_mm: size.to_array(),
        infill: infill.name().into(),
        infill_params: infill.params(),
        empty_reason: if args.skin == Skin::Solid
            && args.infill == Infill::Foam
            && args.drain_holes > 0
        {
            format!(
                "the drain holes (--drain-mm {}) or the skin leave no solid",
                args.drain_mm
            )
        } else {
            "no pixel of any slice is solid at this --pixel-size and --layer-height".into()
        },
        origin_mm: grid.origin.to_array(),
        pixel_mm: grid.pixel,
        width_px: grid.width,
        height_px: grid.height,
        supersample: grid.supersample,
        z_min: plan.z_min,
        layer_height: plan.layer_height,
        slices: plan.count,
        islands: finish::Spec::policy(args.islands),
        supports_allowed: mode == SupportMode::Auto,
        support_opts: support_opts.clone(),
        support_plan: (pillars && with_supports).then(|| {
            supports::plan(
                &bvh,
                &support_opts,
                grid.pixel,
                args.layer_height,
                plan.z_min,
            )
        }),
        pad_top: (pad_layers > 0).then_some(plan.z_min + pad_mm),
        pillar_radius: infill.pillar_radius(),
        support_report: supports::SupportReport {
            mode: if mode == SupportMode::Auto {
                "auto"
            } else {
                "none"
            }
            .into(),
            needed_because: needed.clone(),
            lift_mm: lift,
            pad_mm,
            angle_deg: args.support_angle,
            ..Default::default()
        },
        printer: args.sl1.is_some().then_some(args.printer),
    };
    Ok(Planned {
        spec,
        infill,
        bvh,
        grid,
        plan,
        gpu,
        t0,
        t_load,
    })
}

/// Slices per window of the stream: a few per thread, so memory stays flat.
pub(crate) fn window() -> usize {
    2 * rayon::current_num_threads().max(1)
}

/// The first half of the stream: the raw slices of a window (the infill prepared for it
/// first, in stream order; the slices in parallel).
fn stream(
    grid: &PixelGrid,
    plan: &LayerPlan,
    bvh: &MeshBvh,
    infill: &mut dyn geom::infill::Infill,
    chunk: &[usize],
) -> Result<Vec<finish::RawSlice>, SliceError> {
    if cancelled() {
        return Err(SliceError::Interrupted);
    }
    let b = bvh.mesh().bounds();
    let zs = chunk.iter().map(|&i| plan.z(i) as f32);
    let (z0, z1) = zs.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), z| {
        (a.min(z), b.max(z))
    });
    infill.prepare(
        geom::glam::Vec3::new(b.min.x, b.min.y, z0),
        geom::glam::Vec3::new(b.max.x, b.max.y, z1),
    );
    let inf: &dyn geom::infill::Infill = infill;
    chunk
        .par_iter()
        .map(|&i| raw_layer(grid, bvh, inf, i, plan.z(i)))
        .collect()
}

/// Layer `index` at height z as the infill gives it, over the part's section.
pub(crate) fn raw_layer(
    grid: &PixelGrid,
    bvh: &MeshBvh,
    infill: &dyn geom::infill::Infill,
    index: usize,
    z: f64,
) -> Result<finish::RawSlice, SliceError> {
    let samples = grid.samples(&bvh.section(z));
    let q = geom::infill::LayerQuery {
        grid,
        index,
        z,
        inside: &samples,
    };
    let c = infill
        .layer(&q)
        .map_err(|e| SliceError::Option(format!("the {} infill: {e}", infill.name())))?;
    Ok(finish::RawSlice {
        index,
        inside: samples.coverage(),
        infill: c.infill,
        skin: c.skin,
    })
}

/// The run's summary on stderr: what was printed, what holds it, and any loss or warning.
fn summarize(m: &Manifest, out_dir: &std::path::Path, total: f64, px_per_s: f64) {
    let printed = m.sliced_volume_mm3 - m.supports.volume_mm3 - m.islands.pillar_volume_mm3;
    eprintln!(
        "{} slices of {}×{} px in {:.2} s ({:.1} Mpx/s) → {}\n  model {:.1} mm³, printed {:.1} mm³ of part: volume fraction {:.2} %",
        m.slices,
        m.width_px,
        m.height_px,
        total,
        px_per_s / 1e6,
        out_dir.display(),
        m.model_volume_mm3,
        printed,
        100.0 * printed / m.model_volume_mm3,
    );
    let s = &m.supports;
    if s.supports > 0 {
        eprintln!(
            "  supports: {} ({} braces), {:.1} mm³, part lifted {:.2} mm on a {:.1} mm pad ({})",
            s.supports,
            s.braces,
            s.volume_mm3,
            s.lift_mm,
            s.pad_mm,
            s.needed_because.as_deref().unwrap_or("")
        );
    }
    let i = &m.islands;
    if i.pillars > 0 {
        eprintln!(
            "  {} island(s) of the infill start in mid-air inside the part: held by pillars ({:.2} mm³)",
            i.islands, i.pillar_volume_mm3
        );
    }
    if i.dropped_percent > 1.0 {
        eprintln!(
            "  warning: {:.1} % of the infill was dropped as unsupported islands (--islands drop); --islands pillar keeps it",
            i.dropped_percent
        );
    } else if i.dropped_percent > 0.0 {
        eprintln!(
            "  unsupported infill islands removed: {:.3} % of the infill",
            i.dropped_percent
        );
    }
    if m.model_islands_needing_supports > 0 {
        let first = m
            .regions_starting_in_mid_air
            .iter()
            .map(|r| {
                format!(
                    "z = {:.2} mm at ({:.1}, {:.1}) mm, {:.2} mm²",
                    r.z_mm, r.at_mm[0], r.at_mm[1], r.area_mm2
                )
            })
            .take(5)
            .collect::<Vec<_>>()
            .join("; ");
        eprintln!(
            "  warning: {} region(s) of the part start in mid-air with no support ({}{}): add --supports auto or supports in another tool",
            m.model_islands_needing_supports,
            first,
            if m.model_islands_needing_supports > 5 {
                "; …"
            } else {
                ""
            }
        );
    }
}
