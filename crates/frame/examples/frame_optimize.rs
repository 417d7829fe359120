//! The frame infill's whole preparation on a model, as `--infill frame` runs it: the initial
//! frame, Algorithm 1, the clean-up and a second pass, the solid, and the paper's Table 1
//! against the uniform frame of the same volume (4000 random 10 N loads); prints
//! `report.json` and the λ*_min history.
//!
//! `cargo run --release -p frame --example frame_optimize -- assets/spot.obj 150 0.35 [1500000 4 [1 [2]]]`
//! (model, sites, material fraction of the solid volume; the judge's element budget and its
//! loads; a scale for the model; the judge's elements across the thinnest wall)

use frame::infill::{FrameInfill, FrameOptions};
use frame::initial::InitialOptions;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let model = args.next().unwrap_or_else(|| "assets/spot.obj".into());
    let sites: usize = args.next().map_or(1000, |a| a.parse().expect("sites"));
    let fraction: f64 = args.next().map_or(0.2, |a| a.parse().expect("a fraction"));
    let mut solid_fem = frame::solid_fem::SolidFemOptions::default();
    if let Some(v) = args.next() {
        solid_fem.judge.max_elements = v.parse().expect("an element budget");
    }
    if let Some(l) = args.next() {
        solid_fem.loads = l.parse().expect("voxel FEM loads");
    }
    let scale: f64 = args.next().map_or(1.0, |a| a.parse().expect("a scale"));
    if let Some(a) = args.next() {
        solid_fem.judge.elements_across = a.parse().expect("elements across the wall");
    }
    let mut mesh = geom::io::load(
        std::path::Path::new(&model),
        &geom::io::LoadOptions::default(),
    )
    .expect("a closed mesh");
    mesh.scale(scale);
    let bvh = std::sync::Arc::new(geom::bvh::MeshBvh::new(mesh));
    let o = FrameOptions {
        material_fraction: fraction,
        initial: InitialOptions {
            sites,
            ..InitialOptions::default()
        },
        solid_fem,
        ..FrameOptions::default()
    };
    let t = Instant::now();
    let f = FrameInfill::new(bvh, &o, None, &|s| eprintln!("{s}")).expect("a frame");
    let total = t.elapsed().as_secs_f64();
    // The text files printed; the pictures written to the temporary directory.
    for (name, bytes) in f.files() {
        if name.ends_with(".png") {
            let path = std::env::temp_dir().join(&name);
            std::fs::write(&path, &bytes).expect("a writable temporary directory");
            println!("--- {name} written to {}", path.display());
        } else {
            println!("--- {name}\n{}", String::from_utf8_lossy(&bytes));
        }
    }
    let r = f.report();
    println!(
        "{model}: {sites} sites, {:.0} % of the volume: λ*_min {:.4e} → {:.4e} N/mm; max deformation uniform {:.4} → optimised {:.4} mm ({:+.1} %); {total:.2} s in all",
        100.0 * fraction,
        r.lambda_min_initial,
        r.lambda_min_final,
        r.uniform.max_deformation_mm,
        r.optimised.max_deformation_mm,
        100.0 * (r.optimised.max_deformation_mm / r.uniform.max_deformation_mm - 1.0)
    );
    let t2 = &r.voxel_fem;
    let (uh, fs) = (&t2.uniform_hollowing, &t2.optimised);
    println!(
        "judge ({:.3} mm voxels, {:.2} across the {:.2} mm wall, resolved {}, {} loads, {:.1} s): max deformation uniform hollowing {:.4} → frame solid {:.4} mm ({:+.1} %), at 2h {:.4} → {:.4} mm ({:+.1} %); mean {:.4} → {:.4} mm; hollowing wall {:.2} mm{}",
        t2.voxel_mm,
        t2.elements_across,
        t2.wall_mm,
        t2.resolved,
        t2.loads,
        t2.seconds,
        uh.max_deformation_mm,
        fs.max_deformation_mm,
        100.0 * t2.max_difference,
        uh.coarse_max_deformation_mm,
        fs.coarse_max_deformation_mm,
        100.0 * t2.coarse_max_difference,
        uh.mean_deformation_mm,
        fs.mean_deformation_mm,
        t2.hollowing_wall_mm,
        t2.note.as_ref().map_or(String::new(), |n| format!("; {n}")),
    );
}
