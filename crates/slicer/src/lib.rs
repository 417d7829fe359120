//! The slicer as a library: [`Args`] (every flag, with its help) and [`run`], so scripts and
//! tests drive exactly what the command line does. Geometry lives in `geom`; this crate only
//! plans, streams slices to files and reports.

mod cli;
mod islands;
mod output;
mod sl1;

pub use cli::{Args, Frame, Infill};
use islands::Islands;
pub use output::Manifest;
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
}

/// The mesh's surface as the foam's narrow-band distance field.
struct BvhSurface<'a>(&'a MeshBvh);

impl foam::slice::Surface for BvhSurface<'_> {
    fn near(&self, q: geom::glam::Vec3, r: f32) -> Option<(f32, geom::glam::Vec3)> {
        let c = self.0.closest(q, r)?;
        let tri = self.0.mesh().triangle_normal(c.triangle as usize);
        if c.distance <= 1e-6 * (1.0 + q.abs().max_element()) {
            return Some((0.0, tri));
        }
        // Towards the closest point is outward from inside; from outside (a sample of an edge
        // pixel whose centre is out) the depth is negative and the normal points back.
        let v = (c.point - q) / c.distance;
        Some(if v.dot(tri) >= 0.0 {
            (c.distance, v)
        } else {
            (-c.distance, -v)
        })
    }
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
fn rotation(deg: [f64; 3]) -> Option<geom::glam::DQuat> {
    (deg != [0.0; 3]).then(|| {
        geom::glam::DQuat::from_rotation_z(deg[2].to_radians())
            * geom::glam::DQuat::from_rotation_y(deg[1].to_radians())
            * geom::glam::DQuat::from_rotation_x(deg[0].to_radians())
    })
}

/// Drain holes through the skin: at the lowest point of the surface, then the highest
/// (centroids of the lowest and highest triangles, along their normals).
fn drain_holes(mesh: &geom::Mesh, n: usize, radius: f32) -> Vec<foam::slice::DrainHole> {
    let centroid = |t: usize| mesh.corners(t).iter().sum::<geom::glam::Vec3>() / 3.0;
    let by_z = |a: &usize, b: &usize| centroid(*a).z.total_cmp(&centroid(*b).z);
    let ts = 0..mesh.triangles.len();
    let (lo, hi) = (ts.clone().min_by(by_z), ts.max_by(by_z));
    [lo, hi]
        .into_iter()
        .flatten()
        .take(n)
        .map(|t| foam::slice::DrainHole {
            at: centroid(t),
            axis: mesh.triangle_normal(t),
            radius,
        })
        .collect()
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
    let (mut mesh, report) = geom::validate::load_valid(&args.model, &load, &opts)?;
    orient(&mut mesh, args.rotate);
    let bounds = mesh.bounds();
    let size = bounds.size().as_dvec3();
    let bed = if args.sl1.is_some() {
        sl1::bed(args.printer, args.bed_mm[2])
    } else {
        args.bed_mm
    };
    if size.x > bed[0] || size.y > bed[1] || size.z > bed[2] {
        return Err(SliceError::Option(format!(
            "{}: the model is {:.1} × {:.1} × {:.1} mm, larger than the bed {} × {} × {} mm (--bed-mm); rotate it (--rotate) or scale it (--units)",
            args.model.display(),
            size.x,
            size.y,
            size.z,
            bed[0],
            bed[1],
            bed[2]
        )));
    }
    let t_load = t0.elapsed().as_secs_f64();
    let bvh = Arc::new(MeshBvh::new(mesh));
    let params = match args.infill {
        Infill::Foam => {
            let b = bvh.clone();
            let mut p = args.foam_params(Arc::new(move |p| {
                b.closest(p, f32::INFINITY).map_or(0.0, |c| c.distance)
            }))?;
            // A grid field is given in the model's own frame: look it up before --rotate.
            if let (Some(r), Some(g), true) = (
                rotation(args.rotate),
                p.grading.clone(),
                args.foam_field.is_some(),
            ) {
                let inv = r.inverse();
                p.grading = Some(foam::Grading(Arc::new(move |x| {
                    (g.0)((inv * x.as_dvec3()).as_vec3())
                })));
            }
            Some(p)
        }
        Infill::Solid => None,
    };

    let plan = LayerPlan::new(bounds.min.z as f64, bounds.max.z as f64, args.layer_height);
    let grid = match &args.sl1 {
        Some(_) => sl1::grid(args.printer, bounds, args.supersample),
        None => PixelGrid::covering(bounds, args.pixel_size, 2, args.supersample),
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

    let progress = output::progress(plan.count as u64, args.quiet);
    let window = 2 * rayon::current_num_threads().max(1);
    let t_slice = Instant::now();
    let mut solid_px = 0f64;
    let mut foam = params.clone().map(foam::fast::SliceFoam::new);
    let frame = match (args.frame, &params) {
        (_, None) | (Frame::None, _) => foam::slice::Frame::None,
        (Frame::Foam, Some(p)) => foam::slice::Frame::Foam { t: p.radius },
        (Frame::Skin, Some(_)) => foam::slice::Frame::Skin {
            thickness: args.skin_mm,
            holes: drain_holes(bvh.mesh(), args.drain_holes, 0.5 * args.drain_mm),
        },
    };
    let surface = BvhSurface(&bvh);
    let mut islands = Islands::default();
    let gpu = if args.gpu && foam.is_some() {
        geom::gpu::Gpu::get_or_warn()
    } else {
        None
    };
    let gpu_failed = std::sync::Once::new();
    for chunk in (0..plan.count).collect::<Vec<_>>().chunks(window) {
        if let Some(f) = foam.as_mut() {
            let (z0, z1) = (
                plan.z(chunk[0]) as f32,
                plan.z(*chunk.last().unwrap()) as f32,
            );
            f.prepare(
                geom::glam::Vec3::new(bounds.min.x, bounds.min.y, z0),
                geom::glam::Vec3::new(bounds.max.x, bounds.max.y, z1),
            );
        }
        let foam = foam.as_ref();
        let mut coverages: Vec<(usize, Vec<u16>, Vec<u16>, Vec<u16>)> = chunk
            .par_iter()
            .map(|&i| {
                let z = plan.z(i);
                let samples = grid.samples(&bvh.section(z));
                let inside = samples.coverage();
                let c = match foam {
                    None => foam::slice::Coverage::default(),
                    Some(f) => f
                        .coverage_on(gpu, &grid, z, &samples, &frame, Some(&surface))
                        .unwrap_or_else(|e| {
                            gpu_failed.call_once(|| {
                                eprintln!("note: {e}; those slices are computed on the CPU")
                            });
                            f.coverage(&grid, z, &samples, &frame, Some(&surface))
                        }),
                };
                (i, inside, c.infill, c.skin)
            })
            .collect();
        let mut done = Vec::with_capacity(coverages.len());
        for (i, inside, infill, skin) in coverages.iter_mut() {
            done.push((
                *i,
                islands.next(plan.z(*i), inside, infill, skin, foam.is_some(), grid.width),
            ));
        }
        coverages.clear();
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
                let svg = output::svg(&grey, grid.width, grid.height, grid.pixel);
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

    let manifest = Manifest {
        model: args
            .model
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default(),
        infill: args.infill.name().into(),
        pixel_size_mm: grid.pixel,
        layer_height_mm: plan.layer_height,
        origin_mm: [grid.origin.x, grid.origin.y, plan.z_min],
        width_px: grid.width,
        height_px: grid.height,
        supersample: grid.supersample,
        slices: plan.count,
        slice_files: "slice_%05d.png".into(),
        infill_params: match &params {
            None => serde_json::Value::Null,
            Some(p) => {
                let field = args.modulus_field()?.map(|f| match f {
                    foam::field::ModulusField::Constant(e) => serde_json::json!({ "constant": e }),
                    foam::field::ModulusField::Grid(g) => serde_json::json!({ "grid": args.foam_field.as_ref().map(|p| p.display().to_string()), "dims": g.dims, "range": g.range() }),
                    foam::field::ModulusField::Crust { crust, core, depth } => serde_json::json!({ "crust": crust, "core": core, "depth_mm": depth }),
                });
                let holes = match &frame {
                    foam::slice::Frame::Skin { holes, .. } => holes.iter().map(|h| serde_json::json!({ "at_mm": h.at.to_array(), "axis": h.axis.to_array(), "diameter_mm": 2.0 * h.radius })).collect(),
                    _ => vec![],
                };
                serde_json::json!({ "cell_mm": p.cell, "radius_mm": p.radius, "density_per_mm3": p.density, "graded": p.grading.is_some(), "seed": p.seed, "modulus_rel": field, "frame": format!("{:?}", args.frame).to_lowercase(), "skin_mm": (args.frame == Frame::Skin).then_some(args.skin_mm), "drain_holes": holes })
            }
        },
        filtered_percent: islands.filtered_percent(),
        model_islands_needing_supports: islands.model_islands,
        model_volume_mm3: report.signed_volume,
        sliced_volume_mm3: solid_px * grid.pixel_area() * plan.layer_height,
    };
    stage.write("manifest.json", manifest.to_json().as_bytes())?;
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
    stage.commit()?;
    if let Some(a) = archive.take() {
        a.place()?;
    }
    if !args.quiet {
        eprintln!(
            "{} slices of {}×{} px in {:.2} s ({:.1} Mpx/s) → {}\n  model {:.1} mm³, printed {:.1} mm³: volume fraction {:.2} %; unsupported infill islands removed: {:.3} % of the infill",
            plan.count,
            grid.width,
            grid.height,
            total,
            px / slice_s.max(1e-9) / 1e6,
            out_dir.display(),
            manifest.model_volume_mm3,
            manifest.sliced_volume_mm3,
            100.0 * manifest.sliced_volume_mm3 / manifest.model_volume_mm3,
            manifest.filtered_percent
        );
        if islands.model_islands > 0 {
            eprintln!(
                "  warning: {} slice(s) start model regions in mid-air (lowest at z = {:.2} mm): the part needs supports there",
                islands.model_islands,
                islands.first_model_island_z.unwrap_or(0.0)
            );
        }
    }
    Ok(Summary {
        output: out_dir,
        manifest,
        seconds: total,
    })
}
