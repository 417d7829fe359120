//! The frame infill's whole preparation on a model, as `--infill frame` runs it: the initial
//! frame, Algorithm 1, the clean-up and a second pass, the solid, and the paper's Table 1
//! against the uniform frame of the same volume (4000 random 10 N loads); prints
//! `report.json` and the λ*_min history.
//!
//! `cargo run --release -p frame --example frame_optimize -- assets/spot.obj 150 0.35`
//! (model, sites, material fraction of the solid volume)

use frame::infill::{FrameInfill, FrameOptions};
use frame::initial::InitialOptions;
use geom::infill::Infill;
use std::time::Instant;

fn main() {
    let mut args = std::env::args().skip(1);
    let model = args.next().unwrap_or_else(|| "assets/spot.obj".into());
    let sites: usize = args.next().map_or(1000, |a| a.parse().expect("sites"));
    let fraction: f64 = args.next().map_or(0.2, |a| a.parse().expect("a fraction"));
    let mesh = geom::io::load(
        std::path::Path::new(&model),
        &geom::io::LoadOptions::default(),
    )
    .expect("a closed mesh");
    let bvh = std::sync::Arc::new(geom::bvh::MeshBvh::new(mesh));
    let o = FrameOptions {
        material_fraction: fraction,
        initial: InitialOptions {
            sites,
            ..InitialOptions::default()
        },
        ..FrameOptions::default()
    };
    let t = Instant::now();
    let f = FrameInfill::new(bvh, &o, None, &|s| eprintln!("{s}")).expect("a frame");
    let total = t.elapsed().as_secs_f64();
    for (name, bytes) in f.files() {
        println!("--- {name}\n{}", String::from_utf8_lossy(&bytes));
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
}
