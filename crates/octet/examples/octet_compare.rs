//! The octet infill of a model under a load case against the uniform infill of the same
//! printed volume, through the judge (`fem::judge`: h from T_min, 2 elements across, within
//! an element budget; answers at h and 2h).
//!
//! `cargo run --release -p octet --example octet_compare -- MODEL LOADS.json [ELEMENTS]
//! [FRACTION] [W,H]`

use geom::bvh::MeshBvh;
use geom::field::Field;
use octet::infill::{OctetInfill, OctetOptions, judged};
use std::sync::Arc;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let a: Vec<String> = std::env::args().collect();
    if a.len() < 3 {
        return Err("usage: octet_compare MODEL LOADS.json [ELEMENTS] [FRACTION] [W,H]".into());
    }
    let (mesh, _) = geom::validate::load_valid(
        std::path::Path::new(&a[1]),
        &Default::default(),
        &Default::default(),
    )?;
    let bvh = Arc::new(MeshBvh::new(mesh));
    let load = fem::loadcase::LoadCase::load(std::path::Path::new(&a[2]))?;
    let budget: usize = a.get(3).map_or(Ok(1_500_000), |v| v.parse())?;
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
    // The judge: h from T_min (2 elements across), capped by ELEMENTS (default 1 500 000).
    let jo = fem::judge::JudgeOptions {
        elements_across: 2.0,
        max_elements: budget,
        ..Default::default()
    };
    let sdf = inf.distance();
    for (name, solid) in [("optimised", inf.solid()), ("uniform", inf.uniform_solid())] {
        let t = std::time::Instant::now();
        let f = |p| solid.eval(p).max(sdf.eval(p));
        let v = judged(&bvh, &f, &load, o.t_min_mm, &jo)?;
        let c = |x: fem::judge::Convergence| {
            format!("{:.4} (2h {:.4}, change {:.3})", x.fine, x.coarse, x.change)
        };
        println!(
            "{name}: h = {:.3} mm ({} across {} mm, resolved {}): compliance {} N·mm, max von Mises {} MPa, max displacement {} mm, solid {:.0} mm³ in {} elements, direct {} ({:.1} s){}",
            v.fine.h_mm,
            v.pick.elements_across,
            v.pick.wall_mm,
            v.pick.resolved,
            c(v.compliance),
            c(v.max_von_mises[0]),
            c(v.max_displacement),
            v.fine.volume_mm3,
            v.fine.elements,
            v.fine.direct,
            t.elapsed().as_secs_f64(),
            v.note.map_or(String::new(), |n| format!("; {n}")),
        );
    }
    Ok(())
}
