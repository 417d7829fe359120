//! Eq. 1 and 3 on a real model's extracted mesh: spot (`../shared/models/good`, base held,
//! 100 N down on the top: `examples/loads/spot_press.json`) at the default 2 × 4 mm cells and
//! 0.4 mm minimum wall. Before the wall bound was taken normal to the faces, walls of
//! 0.03–0.1 mm fell out of the 0.25 mm mesh and the cavities they should have parted
//! joined into ceilings the check found overhanging and wider than ε_max (0.22 % of the
//! downward area on spot after the full optimisation, 1.5 % on kitten).

use geom::bvh::MeshBvh;
use octet::infill::{OctetInfill, OctetOptions};
use std::path::Path;
use std::sync::Arc;

#[test]
fn no_downward_facet_of_spots_octet_infill_overhangs_beyond_a_bridge() {
    let model = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models/good/spot.obj");
    if !model.exists() {
        eprintln!("skipped: {} is not here", model.display());
        return;
    }
    let (mesh, _) =
        geom::validate::load_valid(&model, &Default::default(), &Default::default()).unwrap();
    let bvh = Arc::new(MeshBvh::new(mesh));
    let loads = Path::new(env!("CARGO_MANIFEST_DIR")).join("examples/loads/spot_press.json");
    let load = fem::loadcase::LoadCase::load(&loads).unwrap();
    let mut o = OctetOptions::default();
    // 20 of the optimisation's iterations, not all (the CI budget): the wall bound holds in
    // every design it makes, merged and raised as printed.
    o.beso.max_iterations = 20;
    let t = std::time::Instant::now();
    let inf = OctetInfill::new(bvh, &load, &o, None, &|_| {}).unwrap();
    let r = inf.report();
    eprintln!(
        "spot: {:?}, thinnest half-wall {} mm, {} cells, {:.1} s",
        r.overhang,
        r.thinnest_normal_half_wall_mm,
        r.cells,
        t.elapsed().as_secs_f64()
    );
    assert!(r.thinnest_normal_half_wall_mm >= 0.2 - 1e-9, "{r:?}");
    assert!(r.overhang.downward_mm2 > 5000.0, "{:?}", r.overhang);
    assert!(r.merge.merged > 0, "{:?}", r.merge);
    assert_eq!(r.overhang.violation_percent, 0.0, "{:?}", r.overhang);
}
