//! The slicer as a library: [`Args`] (every flag, with its help) and [`run`], so scripts and
//! tests drive exactly what the command line does. Geometry lives in `geom`; this crate only
//! plans, streams slices to files and reports.

mod cli;
mod output;

pub use cli::{Args, Frame, Infill};
pub use output::Manifest;

use geom::bvh::MeshBvh;
use geom::raster::{LayerPlan, PixelGrid};
use rayon::prelude::*;
use std::path::PathBuf;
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
    let (mesh, report) = geom::validate::load_valid(&args.model, &load, &opts)?;
    let bounds = mesh.bounds();
    let t_load = t0.elapsed().as_secs_f64();
    let bvh = MeshBvh::new(mesh);

    let plan = LayerPlan::new(bounds.min.z as f64, bounds.max.z as f64, args.layer_height);
    let grid = PixelGrid::covering(bounds, args.pixel_size, 2, args.supersample);
    let out_dir = args.output_dir();
    let stage = output::Stage::new(&out_dir)?;

    let progress = output::progress(plan.count as u64, args.quiet);
    let window = 2 * rayon::current_num_threads().max(1);
    let t_slice = Instant::now();
    let mut solid_px = 0f64;
    let mut foam = match args.infill {
        Infill::Foam => Some(foam::fast::SliceFoam::new(args.foam_params()?)),
        Infill::Solid => None,
    };
    let (mut below, mut filtered, mut infill_total): (Option<Vec<bool>>, u64, u64) = (None, 0, 0);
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
        let mut coverages: Vec<(usize, Vec<u16>, Option<Vec<u16>>)> = chunk
            .par_iter()
            .map(|&i| {
                let z = plan.z(i);
                let section = bvh.section(z);
                let coverage = match foam {
                    None => grid.coverage(&section),
                    Some(f) => {
                        let foam_at = |y: f64, xs: &[f64], out: &mut [bool]| {
                            let xs: Vec<f32> = xs.iter().map(|&x| x as f32).collect();
                            f.eval_row(y as f32, z as f32, &xs, out)
                        };
                        grid.coverage_filtered(&section, &foam_at)
                    }
                };
                // The skin (model solid, never filtered): samples within --skin-mm of the
                // surface that the foam does not already cover.
                let skin = (foam.is_some() && args.frame == Frame::Skin).then(|| {
                    grid.coverage_filtered(&section, &|y: f64, xs: &[f64], out: &mut [bool]| {
                        let f = foam.unwrap();
                        let xs32: Vec<f32> = xs.iter().map(|&x| x as f32).collect();
                        let mut in_foam = vec![false; xs.len()];
                        f.eval_row(y as f32, z as f32, &xs32, &mut in_foam);
                        for ((o, &x), &fo) in out.iter_mut().zip(&xs32).zip(&in_foam) {
                            *o = !fo
                                && bvh
                                    .closest(
                                        geom::glam::Vec3::new(x, y as f32, z as f32),
                                        args.skin_mm,
                                    )
                                    .is_some();
                        }
                    })
                });
                (i, coverage, skin)
            })
            .collect();
        // Islands of the infill structure with nothing below them are dropped, slice after
        // slice (the model's own solid parts are never dropped: solid infill is not filtered).
        if foam.is_some() {
            for (_, cov, skin) in coverages.iter_mut() {
                infill_total += cov.iter().map(|&c| c as u64).sum::<u64>();
                let (removed, mask) =
                    geom::raster::drop_unsupported(cov, grid.width, below.as_deref());
                filtered += removed;
                below = Some(mask);
                // The skin is the model's own solid: added after filtering, never dropped, and
                // it supports the foam above it.
                if let Some(sk) = skin.as_ref() {
                    for (c, s) in cov.iter_mut().zip(sk) {
                        *c += s;
                    }
                    below = Some(cov.iter().map(|&c| c > 0).collect());
                }
            }
        }
        let images: Vec<(usize, Vec<u8>, f64)> = coverages
            .par_iter()
            .map(|(i, coverage, _)| {
                let grey = grid.grey(coverage);
                let sum: f64 = grey.iter().map(|&g| g as f64).sum::<f64>() / 255.0;
                (*i, output::png(&grey, grid.width, grid.height), sum)
            })
            .collect();
        for (i, png, sum) in images {
            stage.write(&output::slice_name(i), &png)?;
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
        infill_params: match args.infill {
            Infill::Solid => serde_json::Value::Null,
            Infill::Foam => {
                let p = args.foam_params()?;
                serde_json::json!({ "cell_mm": p.cell, "radius_mm": p.radius, "density_per_mm3": p.density, "seed": p.seed, "modulus_rel": args.foam_modulus, "frame": format!("{:?}", args.frame).to_lowercase(), "skin_mm": (args.frame == Frame::Skin).then_some(args.skin_mm) })
            }
        },
        filtered_percent: if infill_total > 0 {
            100.0 * filtered as f64 / infill_total as f64
        } else {
            0.0
        },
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
        "peak_rss_mb": geom::process::peak_rss_mb(),
    });
    stage.write(
        "run.json",
        serde_json::to_string_pretty(&run).unwrap().as_bytes(),
    )?;
    stage.commit()?;
    if !args.quiet {
        eprintln!(
            "{} slices of {}×{} px in {:.2} s ({:.1} Mpx/s) → {}\n  model {:.1} mm³, sliced {:.1} mm³ ({:+.3} %), unsupported infill islands removed: {:.3} %",
            plan.count,
            grid.width,
            grid.height,
            total,
            px / slice_s.max(1e-9) / 1e6,
            out_dir.display(),
            manifest.model_volume_mm3,
            manifest.sliced_volume_mm3,
            100.0 * (manifest.sliced_volume_mm3 / manifest.model_volume_mm3 - 1.0),
            manifest.filtered_percent
        );
    }
    Ok(Summary {
        output: out_dir,
        manifest,
        seconds: total,
    })
}
