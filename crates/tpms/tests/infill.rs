//! The paper's Fig. 3 claim on the two embedded models: the graded channel (eq. 2 and the width
//! rounds) carries the load with a lower max von Mises stress than a uniform-period,
//! uniform-width channel of the same injected volume, in the same two-material voxel FEM.
//!
//! It does not hold on both: on the torus (ignored test, run with `--ignored`) the graded
//! channel's max is 5.917 MPa against 5.900 MPa for the uniform one (the part is below χ from
//! the start, so no width round runs). On spot it holds at the default 40 FEM voxels; it is
//! sensitive to the resolution (at 30 voxels, with an earlier normalisation of ρ, spot gave
//! 51.8 vs 46.4 MPa).

use geom::bvh::MeshBvh;
use std::sync::Arc;
use tpms::{TpmsInfill, TpmsOptions};

/// Held on the bottom 3 % of the height, pushed down with `force` N on the faces facing up in
/// the top third.
fn load_case(bvh: &MeshBvh, force: f64) -> fem::loadcase::LoadCase {
    let b = bvh.mesh().bounds();
    let (lo, hi) = (b.min.as_dvec3(), b.max.as_dvec3());
    let h = hi.z - lo.z;
    let text = format!(
        r#"{{ "supports": [{{ "name": "base", "region": {{ "halfspace": {{ "point": [0, 0, {}], "normal": [0, 0, -1] }} }}, "fix": ["x", "y", "z"] }}],
             "loads": [{{ "name": "top", "region": {{ "box": {{ "min": [{}, {}, {}], "max": [{}, {}, {}] }} }},
                         "facing": {{ "direction": [0, 0, 1], "angle_deg": 45 }}, "force_N": [0, 0, {}] }}] }}"#,
        lo.z + 0.03 * h,
        lo.x - 1.0,
        lo.y - 1.0,
        lo.z + 0.67 * h,
        hi.x + 1.0,
        hi.y + 1.0,
        hi.z + 1.0,
        -force
    );
    fem::loadcase::LoadCase::from_json(&text, "test").unwrap()
}

/// The graded and the uniform channel's max von Mises stress on `model` under `force` N.
fn graded_against_uniform(model: &str, force: f64) -> (f64, f64) {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets")
        .join(model);
    let mesh = geom::io::load(&path, &geom::io::LoadOptions::default()).unwrap();
    let bvh = Arc::new(MeshBvh::new(mesh));
    let load = load_case(&bvh, force);
    let o = TpmsOptions {
        fem_voxels: 40,
        volume_samples: 100_000,
        width: tpms::optimize::WidthOptions {
            max_rounds: 2,
            ..Default::default()
        },
        ..TpmsOptions::default()
    };
    let t = TpmsInfill::new(bvh, &load, &o, None, &|_| {}).unwrap();
    let r = t.report();
    eprintln!(
        "{model}: graded {:.3} MPa (round {}), uniform {:.3} MPa, injected {:.1} / {:.1} mm³",
        r.max_von_mises_mpa,
        r.output_round,
        r.max_von_mises_uniform_mpa,
        r.fluid_volume_mm3,
        r.uniform_fluid_volume_mm3
    );
    assert!(
        (r.uniform_fluid_volume_mm3 - r.fluid_volume_mm3).abs() < 0.01 * r.fluid_volume_mm3,
        "{model}: {r:?}"
    );
    (r.max_von_mises_mpa, r.max_von_mises_uniform_mpa)
}

#[test]
fn on_spot_the_graded_channel_is_less_stressed_than_a_uniform_one_of_the_same_volume() {
    let (graded, uniform) = graded_against_uniform("spot.obj", 500.0);
    assert!(graded < uniform, "{graded} vs {uniform}");
}

#[test]
#[ignore = "fails: on the torus the graded channel's max von Mises is 5.917 MPa against the uniform channel's 5.900 (0.3 % above)"]
fn on_the_torus_the_graded_channel_is_less_stressed_than_a_uniform_one_of_the_same_volume() {
    let (graded, uniform) = graded_against_uniform("torus.obj", 200.0);
    assert!(graded < uniform, "{graded} vs {uniform}");
}
