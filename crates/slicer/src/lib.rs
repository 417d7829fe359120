//! The slicer as a library: [`Args`] (every flag, with its help) and [`run`], so scripts and
//! tests drive exactly what the command line does. Geometry lives in `geom`; this crate only
//! plans, streams slices to files and reports.

mod cli;
mod infills;
mod islands;
mod output;
mod sl1;
mod supports;

pub use cli::{Args, Infill, IslandPolicy, Skin, SupportMode};
pub use supports::{IslandReport, MidAir, SupportOptions, SupportReport};
use islands::Islands;
pub use output::{Manifest, remove_partials};
pub use sl1::Printer;

use geom::bvh::MeshBvh;
use geom::raster::{LayerPlan, PixelGrid};
use rayon::prelude::*;
use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

#[derive(Debug, thiserror::Error)]
pub enum SliceError {
    #[error(transparent)]
    Mesh(#[from] geom::MeshError),
    #[error("{0}")]
    Option(String),
    #[error("{path}: {reason}")]
    Output { path: PathBuf, reason: String },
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
    pub output: PathBuf,
    pub manifest: Manifest,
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
            let total: Vec<String> = (0..3).map(|k| format!("{}", args.rotate[k] + t[k])).collect();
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
        return Err(bad(&out, "is the input model: choose another output directory (-o)".into()));
    }
    if out.exists() && !out.is_dir() {
        return Err(bad(&out, "is a file, not a directory: choose another output directory (-o)".into()));
    }
    let Some(sl1) = &args.sl1 else { return Ok(()) };
    if same_file(sl1, &args.model) {
        return Err(bad(sl1, "is the input model: the archive would destroy it".into()));
    }
    if sl1.is_dir() {
        return Err(bad(sl1, "is a directory: --sl1 names the archive file to write".into()));
    }
    let parent = match sl1.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    };
    if !parent.is_dir() {
        return Err(bad(sl1, format!("its directory {} does not exist", parent.display())));
    }
    let inside_out = parent
        .canonicalize()
        .ok()
        .zip(out.canonicalize().ok())
        .is_some_and(|(p, o)| p.starts_with(o));
    if inside_out || sl1.starts_with(&out) {
        return Err(bad(sl1, format!("lies in the slice directory {}, which each run replaces: write the archive elsewhere", out.display())));
    }
    if sl1.exists() && !args.force {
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
        Some(w) => Err(SliceError::Option(format!("{}: nothing to print: {w}", args.model.display()))),
        None => Ok(()),
    }
}

/// A slice before anything holds it: for the top-down builder, its printed coverage and
/// inside; for bottom-up island dropping, the part's inside and the infill and skin apart.
enum RawSlice {
    Pillar(supports::Layer),
    Drop {
        index: usize,
        inside: Vec<u16>,
        infill: Vec<u16>,
        skin: Vec<u16>,
    },
}

static CANCEL: std::sync::atomic::AtomicBool = std::sync::atomic::AtomicBool::new(false);

/// Asks the runs in progress to stop at their next slice window (from a signal handler):
/// they return [`SliceError::Interrupted`], and their staged outputs are removed.
pub fn cancel() {
    CANCEL.store(true, std::sync::atomic::Ordering::SeqCst);
}

/// Has [`cancel`] been called?
pub fn cancelled() -> bool {
    CANCEL.load(std::sync::atomic::Ordering::SeqCst)
}

/// Loads, validates and slices the model as `args` say. Slices are written one window after
/// another, so memory does not grow with their number; the output directory appears only when
/// every file is complete.
pub fn run(args: &Args) -> Result<Summary, SliceError> {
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
        (args.support_lift / args.layer_height - 1e-9).ceil().max(0.0) as usize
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
    let mut infill = infills::build(args, &bvh, gpu)?;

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
                2 + ((support_opts.pad_brim + support_opts.pillar_radius) / args.pixel_size).ceil() as usize
            } else {
                2
            };
            PixelGrid::covering(bounds, args.pixel_size, margin, args.supersample)
        }
    };
    let pixels = grid.width as u64 * grid.height as u64;
    if pixels > 400_000_000 || plan.count > 10_000_000 {
        return Err(SliceError::Option(format!(
            "{} slices of {} × {} pixels is beyond what this slicer handles (at most 400 M pixels a slice); use a larger --pixel-size or --layer-height",
            plan.count, grid.width, grid.height
        )));
    }
    let out_dir = args.output_dir();
    let stage = output::Stage::new(&out_dir)?;
    let mut archive = match &args.sl1 {
        Some(path) => Some(sl1::Writer::new(
            path,
            &model_stem(args),
            &plan,
            args.printer,
        )?),
        None => None,
    };

    // The pad: whole layers at the bottom of the lift.
    let pad_layers = ((support_opts.pad_thickness / args.layer_height - 1e-9).ceil() as usize).min(lift_layers);
    let pad_mm = pad_layers as f64 * args.layer_height;
    let support_report = supports::SupportReport {
        mode: if mode == SupportMode::Auto { "auto" } else { "none" }.into(),
        needed_because: needed.clone(),
        lift_mm: lift,
        pad_mm,
        angle_deg: args.support_angle,
        ..Default::default()
    };
    let pillar_radius = infill.pillar_radius();
    let mut builder = (args.islands == IslandPolicy::Pillar).then(|| {
        let support_plan = with_supports.then(|| {
            supports::plan(&bvh, &support_opts, grid.pixel, args.layer_height, plan.z_min)
        });
        supports::Builder::new(
            grid,
            args.layer_height,
            support_plan,
            mode == SupportMode::Auto,
            support_opts.clone(),
            pillar_radius,
            if pad_layers > 0 { plan.z_min + pad_mm } else { f64::NEG_INFINITY },
            support_report.clone(),
        )
    });
    // Pillars and supports are built from the top down; dropping islands, from the bottom up.
    let order: Vec<usize> = if builder.is_some() {
        (0..plan.count).rev().collect()
    } else {
        (0..plan.count).collect()
    };

    let progress = output::progress(plan.count as u64, args.quiet);
    let window = 2 * rayon::current_num_threads().max(1);
    let t_slice = Instant::now();
    let mut solid_px = 0f64;
    let mut islands = Islands::default();
    for chunk in order.chunks(window) {
        let zs = chunk.iter().map(|&i| plan.z(i) as f32);
        let (z0, z1) = zs.fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), z| (a.min(z), b.max(z)));
        infill.prepare(
            geom::glam::Vec3::new(bounds.min.x, bounds.min.y, z0),
            geom::glam::Vec3::new(bounds.max.x, bounds.max.y, z1),
        );
        if cancelled() {
            return Err(SliceError::Interrupted);
        }
        let full = (grid.supersample * grid.supersample) as u16;
        let pillars = builder.is_some();
        let inf: &dyn geom::infill::Infill = &*infill;
        let raw: Vec<RawSlice> = chunk
            .par_iter()
            .map(|&i| {
                let z = plan.z(i);
                let samples = grid.samples(&bvh.section(z));
                let q = geom::infill::LayerQuery {
                    grid: &grid,
                    index: i,
                    z,
                    inside: &samples,
                };
                let c = inf.layer(&q).map_err(|e| SliceError::Option(format!("the {} infill: {e}", inf.name())))?;
                let inside = samples.coverage();
                if !pillars {
                    return Ok(RawSlice::Drop {
                        index: i,
                        inside,
                        infill: c.infill,
                        skin: c.skin,
                    });
                }
                // What is printed: the infill and the skin (disjoint samples; capped all the
                // same).
                let mut coverage = c.infill;
                for (o, s) in coverage.iter_mut().zip(&c.skin) {
                    *o = (*o + s).min(full);
                }
                Ok(RawSlice::Pillar(supports::Layer {
                    index: i,
                    z,
                    inside: inside.iter().map(|&c| c > 0).collect(),
                    coverage,
                }))
            })
            .collect::<Result<_, SliceError>>()?;
        let mut done: Vec<(usize, Vec<u16>)> = Vec::with_capacity(raw.len() + 1);
        for r in raw {
            match (r, builder.as_mut()) {
                (RawSlice::Pillar(layer), Some(b)) => {
                    if let Some(l) = b.push(layer) {
                        done.push((l.index, l.coverage));
                    }
                }
                (RawSlice::Drop { index, inside, infill, skin }, _) => done.push((
                    index,
                    islands.next(plan.z(index), &inside, &infill, &skin, &grid),
                )),
                (RawSlice::Pillar(_), None) => unreachable!("pillar layers only with a builder"),
            }
        }
        if chunk.last() == order.last() {
            if let Some(l) = builder.as_mut().and_then(|b| b.finish()) {
                done.push((l.index, l.coverage));
            }
        }
        let images: Vec<(usize, Vec<u8>, f64, Vec<u8>)> = done
            .par_iter()
            .map(|(i, coverage)| {
                let grey = grid.grey(coverage);
                let sum: f64 = grey.iter().map(|&g| g as f64).sum::<f64>() / 255.0;
                (*i, output::png(&grey, grid.width, grid.height), sum, grey)
            })
            .collect();
        for (i, png, sum, grey) in images {
            stage.write(&output::slice_name(i), &png)?;
            if args.svg {
                let svg = output::svg(&grey, &grid);
                stage.write(
                    &output::slice_name(i).replace(".png", ".svg"),
                    svg.as_bytes(),
                )?;
            }
            if let Some(a) = archive.as_mut() {
                a.slice(i, &grey)?;
            }
            solid_px += sum;
            progress.inc(1);
        }
    }
    progress.finish_and_clear();
    let slice_s = t_slice.elapsed().as_secs_f64();

    let (support_report, island_report, mid_air, mid_air_count) = match &builder {
        Some(b) => (b.report.clone(), b.islands.clone(), b.mid_air.clone(), b.mid_air_count),
        None => (
            support_report,
            supports::IslandReport {
                policy: "drop".into(),
                dropped_percent: islands.filtered_percent(),
                ..Default::default()
            },
            islands.mid_air.clone(),
            islands.model_islands,
        ),
    };
    let manifest = Manifest {
        model: args
            .model
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        infill: infill.name().into(),
        pixel_size_mm: grid.pixel,
        layer_height_mm: plan.layer_height,
        origin_mm: [grid.origin.x, grid.origin.y, plan.z_min],
        width_px: grid.width,
        height_px: grid.height,
        supersample: grid.supersample,
        slices: plan.count,
        slice_files: "slice_%05d.png".into(),
        infill_params: infill.params(),
        filtered_percent: island_report.dropped_percent,
        model_islands_needing_supports: mid_air_count,
        regions_starting_in_mid_air: mid_air,
        islands: island_report,
        supports: support_report,
        model_volume_mm3: report.signed_volume,
        sliced_volume_mm3: solid_px * grid.pixel_area() * plan.layer_height,
    };
    let part = manifest.sliced_volume_mm3 - manifest.supports.volume_mm3 - manifest.islands.pillar_volume_mm3;
    if !(part > 0.5 * grid.pixel_area() * plan.layer_height) {
        return Err(SliceError::Option(format!(
            "{}: the run would print none of the part ({:.3} × {:.3} × {:.3} mm, {:.4} mm³): {}; nothing was written",
            args.model.display(),
            bounds.size().x,
            bounds.size().y,
            bounds.size().z,
            manifest.model_volume_mm3,
            if args.skin == Skin::Solid && args.infill == Infill::Foam && args.drain_holes > 0 {
                format!("the drain holes (--drain-mm {}) or the skin leave no solid", args.drain_mm)
            } else {
                "no pixel of any slice is solid at this --pixel-size and --layer-height".into()
            }
        )));
    }
    stage.write("manifest.json", manifest.to_json().as_bytes())?;
    for (name, bytes) in infill.files() {
        stage.write(&name, &bytes)?;
    }
    let total = t0.elapsed().as_secs_f64();
    let px = (plan.count * grid.width * grid.height) as f64;
    let run = serde_json::json!({
        "load_s": t_load, "slice_s": slice_s, "total_s": total,
        "pixels_per_s": px / slice_s.max(1e-9), "slices_per_s": plan.count as f64 / slice_s.max(1e-9),
        "threads": rayon::current_num_threads(),
        "gpu": gpu.map(|g| g.info.name.clone()),
        "peak_rss_mb": geom::process::peak_rss_mb(),
    });
    stage.write(
        "run.json",
        serde_json::to_string_pretty(&run).unwrap().as_bytes(),
    )?;
    if let Some(a) = archive.as_mut() {
        a.finish(&grid, &manifest)?;
    }
    if cancelled() {
        return Err(SliceError::Interrupted);
    }
    // The archive first: if the slices cannot be placed after it, it is there and complete.
    if let Some(a) = archive.take() {
        a.place()?;
    }
    stage.commit()?;
    if !args.quiet {
        summarize(&manifest, &out_dir, total, px / slice_s.max(1e-9));
    }
    Ok(Summary {
        output: out_dir,
        manifest,
        seconds: total,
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
        eprintln!("  unsupported infill islands removed: {:.3} % of the infill", i.dropped_percent);
    }
    if m.model_islands_needing_supports > 0 {
        let first = m.regions_starting_in_mid_air.iter().map(|r| format!("z = {:.2} mm at ({:.1}, {:.1}) mm, {:.2} mm²", r.z_mm, r.at_mm[0], r.at_mm[1], r.area_mm2)).take(5).collect::<Vec<_>>().join("; ");
        eprintln!(
            "  warning: {} region(s) of the part start in mid-air with no support ({}{}): add --supports auto or supports in another tool",
            m.model_islands_needing_supports,
            first,
            if m.model_islands_needing_supports > 5 { "; …" } else { "" }
        );
    }
}
