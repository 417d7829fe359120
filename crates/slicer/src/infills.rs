//! The infill list: each `--infill` and the method that answers it, built from the flags.
//! Adding a method is one arm here; everything else goes through `geom::infill::Infill`.

use crate::SliceError;
use crate::cli::{Args, Infill, Skin, TpmsSurface};
use geom::bvh::MeshBvh;
use geom::infill::{FieldInfill, GpuFieldInfill, Solid};
use std::sync::Arc;

/// The infill of `args` for the part of `bvh` (rotated as --rotate says); the optimising
/// designs poll `cancel` between their stages and rounds ([`SliceError::Interrupted`]).
pub fn build(
    args: &Args,
    bvh: &Arc<MeshBvh>,
    gpu: Option<&'static geom::gpu::Gpu>,
    cancel: &geom::process::Cancel,
) -> Result<Box<dyn geom::infill::Infill>, SliceError> {
    Ok(match args.infill {
        Infill::Solid => Box::new(Solid),
        Infill::SchwarzP => {
            let field = geom::field::SchwarzP {
                period: args.schwarz_period,
                level: 0.0,
            };
            let params = serde_json::json!({ "period_mm": field.period, "level": field.level });
            Box::new(GpuFieldInfill(FieldInfill {
                gpu,
                ..FieldInfill::new(field, "schwarz-p", params)
            }))
        }
        Infill::Foam => Box::new(foam(args, bvh, gpu)?),
        Infill::Frame => Box::new(frame(args, bvh, gpu, cancel)?.into_infill()),
        Infill::Octet => Box::new(octet(args, bvh, gpu, cancel)?.into_infill()),
        Infill::Tpms => {
            // An unwritable --export-injected is refused before the design's work.
            if let Some(path) = &args.export_injected {
                crate::check_archive(
                    "--export-injected",
                    path,
                    &args.output_dir(),
                    Some(&args.model),
                    args.force,
                )?;
            }
            let t = tpms(args, bvh, gpu, cancel)?;
            if let Some(path) = &args.export_injected {
                export_injected(args, &t, bvh, path)?;
            }
            Box::new(t.into_infill())
        }
    })
}

/// What the infill of `args` would allocate for a part of box `b` ([`geom::budget`]),
/// counted before any work: the optimising methods' grids, lattices and nodes.
pub fn needs(args: &Args, b: geom::Aabb) -> Vec<geom::budget::Need> {
    let never = geom::process::Cancel::default();
    match args.infill {
        Infill::Octet => octet::infill::needs(b, &octet_options(args, &never)),
        Infill::Tpms => tpms::infill::needs(b, &tpms_options(args, &never)),
        Infill::Frame => frame::infill::needs(&frame_options(args, &never)),
        Infill::Solid | Infill::SchwarzP | Infill::Foam => Vec::new(),
    }
}

/// The load case of --loads, read and checked whole (it loads something) before any work.
fn load_case(path: &std::path::Path) -> Result<fem::loadcase::LoadCase, SliceError> {
    fem::loadcase::LoadCase::load(path)
        .and_then(|l| l.check().map(|()| l))
        .map_err(|e| SliceError::Option(format!("--loads: {e}")))
}

/// The TPMS options of the flags.
fn tpms_options(args: &Args, cancel: &geom::process::Cancel) -> tpms::TpmsOptions {
    tpms::TpmsOptions {
        surface: match args.tpms_surface {
            TpmsSurface::SchwarzP => tpms::Surface::SchwarzP,
            TpmsSurface::Gyroid => tpms::Surface::Gyroid,
            TpmsSurface::Diamond => tpms::Surface::Diamond,
        },
        alpha_mm: args.tpms_alpha,
        width_mm: args.tpms_width,
        fem_voxels: args.tpms_fem_voxels,
        width: tpms::optimize::WidthOptions {
            max_rounds: args.tpms_width_rounds,
            ..Default::default()
        },
        judge: fem::judge::JudgeOptions {
            max_elements: args.tpms_judge_elements,
            ..tpms::TpmsOptions::default().judge
        },
        cancel: cancel.clone(),
        ..Default::default()
    }
}

/// The octet options of the flags.
fn octet_options(args: &Args, cancel: &geom::process::Cancel) -> octet::infill::OctetOptions {
    let mut o = octet::infill::OctetOptions {
        lattice: octet::lattice::LatticeOptions {
            w: args.octet_cell[0],
            h: args.octet_cell[1],
        },
        ..Default::default()
    };
    o.beso.target = args.volume_fraction;
    o.beso.levels = args.octet_levels;
    o.t_min_mm = args.octet_min_wall;
    o.eps_max_mm = args.octet_bridge;
    o.shell_mm = args.octet_shell;
    o.cancel = cancel.clone();
    o
}

/// The frame options of the flags.
fn frame_options(args: &Args, cancel: &geom::process::Cancel) -> frame::infill::FrameOptions {
    frame::infill::FrameOptions {
        material_fraction: args.material_fraction,
        initial: frame::initial::InitialOptions {
            sites: args.frame_sites,
            seed: u64::from(args.seed),
            ..Default::default()
        },
        solid_fem: {
            let mut f = frame::solid_fem::SolidFemOptions {
                loads: args.frame_fem_loads,
                ..Default::default()
            };
            f.judge.max_elements = args.frame_fem_elements;
            f
        },
        cancel: cancel.clone(),
        ..Default::default()
    }
}

/// The TPMS injection channel of the flags, designed for --loads (the stages named on
/// stderr).
fn tpms(
    args: &Args,
    bvh: &Arc<MeshBvh>,
    gpu: Option<&'static geom::gpu::Gpu>,
    cancel: &geom::process::Cancel,
) -> Result<tpms::TpmsInfill, SliceError> {
    let path = args
        .loads
        .as_ref()
        .ok_or_else(|| SliceError::Option("--infill tpms needs --loads FILE".into()))?;
    let load = load_case(path)?;
    let o = tpms_options(args, cancel);
    let quiet = args.quiet;
    let say = move |stage: &str| {
        if !quiet {
            eprintln!("tpms: {stage}");
        }
    };
    tpms::TpmsInfill::new(bvh.clone(), &load, &o, gpu, &say).map_err(|e| {
        if let tpms::TpmsError::Cancelled = e {
            return SliceError::Interrupted;
        }
        let flag = match e {
            tpms::TpmsError::Option { .. } | tpms::TpmsError::Budget(_) => "--infill tpms",
            tpms::TpmsError::Empty => "the model",
            _ => "--loads",
        };
        SliceError::Option(format!("{flag}: {e}"))
    })
}

/// Writes `--export-injected`: the channel of `t` (with its bores) inside the part, through the
/// same voxel sweep and triangle limit as --export-mesh.
fn export_injected(
    args: &Args,
    t: &tpms::TpmsInfill,
    bvh: &Arc<MeshBvh>,
    path: &std::path::Path,
) -> Result<(), SliceError> {
    let mut injected =
        FieldInfill::new(t.channel().clone(), "tpms-injected", serde_json::json!({}));
    let voxel = args.mesh_voxel.unwrap_or(2.0 * args.pixel_size);
    let estimated = crate::export::check(&mut injected, bvh, voxel, args.max_triangles)?;
    let r = crate::export::write(&mut injected, bvh, path, voxel, estimated)?;
    if !args.quiet {
        eprintln!(
            "injected volume: {} triangles at {voxel} mm voxels, {:.1} mm³ (the report's fluid_volume_mm3 is {:.1}) → {}",
            r.triangles,
            r.volume_mm3,
            t.report().fluid_volume_mm3,
            r.path
        );
    }
    Ok(())
}

/// The octet infill of the flags, optimised for --loads (the stages named on stderr).
fn octet(
    args: &Args,
    bvh: &Arc<MeshBvh>,
    gpu: Option<&'static geom::gpu::Gpu>,
    cancel: &geom::process::Cancel,
) -> Result<octet::infill::OctetInfill, SliceError> {
    let path = args
        .loads
        .as_ref()
        .ok_or_else(|| SliceError::Option("--infill octet needs --loads FILE".into()))?;
    let load = load_case(path)?;
    let o = octet_options(args, cancel);
    let quiet = args.quiet;
    let say = move |stage: &str| {
        if !quiet {
            eprintln!("octet: {stage}");
        }
    };
    octet::infill::OctetInfill::new(bvh.clone(), &load, &o, gpu, &say).map_err(|e| {
        if let octet::OctetError::Cancelled = e {
            return SliceError::Interrupted;
        }
        let flag = match e {
            octet::OctetError::Target { .. } | octet::OctetError::Unreachable { .. } => {
                "--volume-fraction"
            }
            octet::OctetError::Aspect { .. } => "--octet-cell",
            octet::OctetError::Option { what, .. } if what.starts_with("the cell") => {
                "--octet-cell"
            }
            octet::OctetError::Loads(_) => "--loads",
            octet::OctetError::Option { what, .. } if what.starts_with("the minimum wall") => {
                "--octet-min-wall"
            }
            octet::OctetError::Option { what, .. } if what.starts_with("the longest bridge") => {
                "--octet-bridge"
            }
            octet::OctetError::Option { what, .. } if what.starts_with("the shell") => {
                "--octet-shell"
            }
            _ => "--infill octet",
        };
        SliceError::Option(format!("{flag}: {e}"))
    })
}

/// The frame of the flags, optimised for the part (the stages named on stderr).
fn frame(
    args: &Args,
    bvh: &Arc<MeshBvh>,
    gpu: Option<&'static geom::gpu::Gpu>,
    cancel: &geom::process::Cancel,
) -> Result<frame::infill::FrameInfill, SliceError> {
    let o = frame_options(args, cancel);
    let quiet = args.quiet;
    let say = move |stage: &str| {
        if !quiet {
            eprintln!("frame: {stage}");
        }
    };
    frame::infill::FrameInfill::new(bvh.clone(), &o, gpu, &say).map_err(|e| match e {
        frame::infill::FrameInfillError::Cancelled => SliceError::Interrupted,
        e => SliceError::Option(format!("--infill frame: {e}")),
    })
}

/// The foam of the flags: its parameters through the table, graded in the model's own frame,
/// held by its skin.
fn foam(
    args: &Args,
    bvh: &Arc<MeshBvh>,
    gpu: Option<&'static geom::gpu::Gpu>,
) -> Result<foam::infill::FoamInfill, SliceError> {
    let b = bvh.clone();
    let depth: foam::field::DepthFn =
        Arc::new(move |p| b.closest(p, f32::INFINITY).map_or(0.0, |c| c.distance));
    // The modulus field, read once: described for the manifest, then turned into the foam.
    let field = args.modulus_field()?;
    let described = field.as_ref().map(|f| match f {
        foam::field::ModulusField::Constant(e) => serde_json::json!({ "constant": e }),
        foam::field::ModulusField::Grid(g) => serde_json::json!({
            "grid": args.foam_field.as_ref().map(|p| p.display().to_string()),
            "dims": g.dims,
            "range": g.range()
        }),
        foam::field::ModulusField::Crust { crust, core, depth } => {
            serde_json::json!({ "crust": crust, "core": core, "depth_mm": depth })
        }
    });
    let mut p = args.foam_params(field, depth)?;
    // A grid field is given in the model's own frame: look it up before --rotate.
    if let (Some(r), Some(g), true) = (
        crate::rotation(args.rotate),
        p.grading.clone(),
        args.foam_field.is_some(),
    ) {
        let inv = r.inverse();
        p.grading = Some(foam::Grading(Arc::new(move |x| {
            (g.0)((inv * x.as_dvec3()).as_vec3())
        })));
    }
    let frame = match args.skin {
        Skin::None => foam::slice::Skin::None,
        Skin::Foam => foam::slice::Skin::Foam { t: p.radius },
        Skin::Solid => foam::slice::Skin::Solid {
            thickness: args.skin_mm,
            holes: drain_holes(bvh.mesh(), args.drain_holes, 0.5 * args.drain_mm),
        },
    };
    Ok(foam::infill::FoamInfill::new(
        p,
        frame,
        bvh.clone(),
        gpu,
        serde_json::json!({ "modulus_rel": described }),
    ))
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
