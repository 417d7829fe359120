//! The octet infill of a model under a load case against the uniform infill of the same
//! printed volume, in a full-resolution voxel FEM of both solids (each voxel's solid share
//! from 3³ samples scales its stiffness).
//!
//! `cargo run --release -p octet --example octet_compare -- MODEL LOADS.json [VOXEL_MM]
//! [FRACTION] [W,H]`

use geom::bvh::MeshBvh;
use geom::field::Field;
use octet::infill::{OctetInfill, OctetOptions, full_resolution};
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        return Err("usage: octet_compare MODEL LOADS.json [VOXEL_MM] [FRACTION] [W,H]".into());
    }
    let (mesh, _) = geom::validate::load_valid(
        std::path::Path::new(&a[1]),
        &Default::default(),
        &Default::default(),
    )?;
    let bvh = Arc::new(MeshBvh::new(mesh));
    let load = fem::loadcase::LoadCase::load(std::path::Path::new(&a[2]))?;
    let voxel: f32 = a.get(3).map_or(Ok(0.5), |v| v.parse())?;
    let mut o = OctetOptions::default();
    o.beso.target = a.get(4).map_or(Ok(0.45), |v| v.parse())?;
    if let Some(c) = a.get(5) {
        let v: Vec<f64> = c.split(',').map(str::parse).collect::<Result<_, _>>()?;
        o.lattice.w = v[0];
        o.lattice.h = v[1];
    }
    let t = std::time::Instant::now();
    let inf = OctetInfill::new(bvh.clone(), &load, &o, None, &|s| eprintln!("octet: {s}"))?;
    eprintln!("octet infill: {:.1} s", t.elapsed().as_secs_f64());
    println!("{}", serde_json::to_string_pretty(inf.report())?);
    let material = load.materials.first().map_or(fem::Material::pla(), |m| {
        fem::Material::new(&m.name, m.e, m.nu)
    });
    let sdf = inf.distance();
    for (name, solid) in [("optimised", inf.solid()), ("uniform", inf.uniform_solid())] {
        let t = std::time::Instant::now();
        let f = |p| solid.eval(p).max(sdf.eval(p));
        let r = full_resolution(&bvh, &f, &load, material.clone(), voxel, 3)?;
        println!(
            "{name}: compliance {:.4} N·mm, max von Mises {:.3} MPa, solid {:.0} mm³ in {} voxels of {voxel} mm ({:.1} s)",
            r.compliance,
            r.max_von_mises,
            r.solid_mm3,
            r.voxels,
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}
