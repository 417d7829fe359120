//! The paper's Fig. 3 claim on the two embedded models: the graded channel (eq. 2 and the width
//! rounds) carries the load with a lower max von Mises stress than a uniform-period,
//! uniform-width channel of the same injected volume, in the same two-material voxel FEM.
//!
//! With the period rounds of eq. 10 it holds on both at 40 FEM voxels and 2 rounds: on the
//! torus (below χ from the start) the strong regions' periods lengthen and the output saves
//! 10 % of the injected volume (5.91 against 6.12 MPa for the uniform channel of that volume;
//! with width rounds alone it was 5.917 against 5.900); on spot 41.5 against 47.6 MPa. It is
//! sensitive to the resolution (at 30 voxels, with an earlier normalisation of ρ, spot gave
//! 51.8 vs 46.4 MPa).
//!
//! Also here, on the same models and the cube: the connectivity repair of eq. 4 (fewer
//! components on the genus-9 featuretype, one on the cube), raising the widths in the weak
//! region lowering its stress (spot), and the output's print mesh free of wall overhangs
//! over the tolerance.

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

/// An embedded model.
fn model(name: &str) -> Arc<MeshBvh> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../assets")
        .join(name);
    let mesh = geom::io::load(&path, &geom::io::LoadOptions::default()).unwrap();
    Arc::new(MeshBvh::new(mesh))
}

/// The channel of `name` under `force` N at 40 FEM voxels and at most `rounds` rounds.
fn designed(name: &str, force: f64, rounds: usize) -> (Arc<MeshBvh>, TpmsInfill) {
    let bvh = model(name);
    let load = load_case(&bvh, force);
    let o = TpmsOptions {
        fem_voxels: 40,
        volume_samples: 100_000,
        width: tpms::optimize::WidthOptions {
            max_rounds: rounds,
            ..Default::default()
        },
        ..TpmsOptions::default()
    };
    let t = TpmsInfill::new(bvh.clone(), &load, &o, None, &|_| {}).unwrap();
    (bvh, t)
}

/// The graded and the uniform channel's max von Mises stress on `model` under `force` N; the
/// loop ends below χ or says why not; the output's print, as a mesh, has no wall overhang
/// over the tolerance.
fn graded_against_uniform(model: &str, force: f64) -> (f64, f64) {
    let (bvh, t) = designed(model, force, 2);
    let r = t.report();
    match r.stopped {
        "below yield" => assert!(r.below_yield, "{r:?}"),
        "channel full" | "round limit" | "no lower stress" => {
            assert!(!r.below_yield, "{r:?}")
        }
        other => panic!("{other}"),
    }
    let sdf = tpms::infill::distance_grid(&bvh, 0.4, 0.8 + 1.6);
    let mesh = tpms::overhang::print_mesh(t.print(), &sdf, 0.4);
    let walls = tpms::support::walls_only(&sdf, 0.8, 0.4);
    let o = tpms::overhang::measure(&mesh, &Default::default(), &walls);
    assert_eq!(o.violating_regions, 0, "{model}: {o:?}");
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
fn on_the_torus_the_graded_channel_is_less_stressed_than_a_uniform_one_of_the_same_volume() {
    let (graded, uniform) = graded_against_uniform("torus.obj", 200.0);
    assert!(graded < uniform, "{graded} vs {uniform}");
}

/// Eq. 4 on the genus-9 featuretype: the repair leaves fewer components than the initial
/// design had (12 → 5 at 0.5 mm labelling; what cannot join is reported).
#[test]
fn on_featuretype_the_repair_leaves_fewer_channel_components_than_it_found() {
    let (_, t) = designed("featuretype.stl", 200.0, 0);
    let r = t.report();
    eprintln!(
        "featuretype: {} → {} components ({} specks, isolated {:?})",
        r.channel_components_initial,
        r.channel_components,
        r.channel_specks,
        r.isolated_component_voxels
    );
    assert!(r.channel_components < r.channel_components_initial, "{r:?}");
}

/// Eq. 4 on a sphere-like part (the cube, genus 0): one component in the end (3 at first).
#[test]
fn on_the_cube_the_repair_leaves_one_channel_component() {
    let (_, t) = designed("cube20.stl", 400.0, 0);
    let r = t.report();
    assert!(r.channel_components_initial > 1, "{r:?}");
    assert_eq!(r.channel_components, 1, "{r:?}");
}

/// §4.2.1 on spot: raising the widths where the injected part exceeds χ (one step of δ up to
/// the medial-axis bound, periods unchanged) lowers the largest stress of those elements in the next FEM.
#[test]
fn raising_the_widths_in_the_weak_region_of_spot_lowers_its_stress() {
    use tpms::design;
    let bvh = model("spot.obj");
    let load = load_case(&bvh, 500.0);
    let o = TpmsOptions::default();
    let grid = design::FemGrid::new(&bvh, 40);
    let stress = design::solid_stress(&grid, &load, &o.print).unwrap();
    let smoothed = design::smooth_masked(&stress.von_mises, &grid.inside.data, o.smoothing_mm);
    let period = design::initial_period(&smoothed, &grid.inside.data, o.alpha_mm, o.max_period_mm);
    let mut d = design::uniform_width(period, o.width_mm);
    let sdf = tpms::infill::distance_grid(&bvh, o.sdf_spacing_mm, o.shell_mm + 1.6);
    let solve = |d: &tpms::Design| {
        let (c, p) = design::fields(o.surface, d, &sdf, o.shell_mm, o.wall_mm);
        design::injected_stress(&grid, &bvh, &p, &c, &load, [&o.print, &o.channel], 2, None)
            .unwrap()
    };
    let before = solve(&d);
    let weak: Vec<usize> = (0..before.von_mises.len())
        .filter(|&e| before.von_mises[e] > 20.0)
        .collect();
    assert!(!weak.is_empty());
    // Up to eq. 8–9's bound less one wall, as the rounds do.
    let (c, _) = design::fields(o.surface, &d, &sdf, o.shell_mm, o.wall_mm);
    let bound: Vec<f32> = tpms::medial::width_bound(&c, &d, &o.medial)
        .into_iter()
        .map(|b| b - o.wall_mm)
        .collect();
    let raise = tpms::optimize::weak_nodes(&d, &before.von_mises, 20.0);
    let n = tpms::optimize::raise_widths(&mut d, &raise, 2.0, &bound);
    assert!(n > 0);
    let after = solve(&d);
    let top = |s: &design::Injected| weak.iter().fold(0.0f32, |a, &e| a.max(s.von_mises[e]));
    eprintln!(
        "spot: {} weak elements, {n} widths raised: their max {} → {} MPa",
        weak.len(),
        top(&before),
        top(&after)
    );
    assert!(top(&after) < top(&before));
}

/// A cancel asked for while the rounds run stops the design at the next stage or round:
/// nothing is reported after round 0 and the call returns `Cancelled` (the slicer says
/// "interrupted: nothing was written"); without it the same design goes on to its later
/// stages.
#[test]
fn a_cancel_asked_during_the_rounds_stops_the_design_at_the_next_one() {
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, Ordering};
    let bvh = model("cube20.stl");
    let load = load_case(&bvh, 400.0);
    let run = |stop_after_round_0: bool| {
        let asked = Arc::new(AtomicBool::new(false));
        let seen = Mutex::new(Vec::<String>::new());
        let o = TpmsOptions {
            fem_voxels: 20,
            volume_samples: 20_000,
            width: tpms::optimize::WidthOptions {
                max_rounds: 2,
                ..Default::default()
            },
            cancel: {
                let asked = asked.clone();
                geom::process::Cancel::new(move || asked.load(Ordering::SeqCst))
            },
            ..TpmsOptions::default()
        };
        let out = TpmsInfill::new(bvh.clone(), &load, &o, None, &|stage| {
            seen.lock().unwrap().push(stage.to_string());
            if stop_after_round_0 && stage.contains("round 0") {
                asked.store(true, Ordering::SeqCst);
            }
        });
        (out.err(), seen.into_inner().unwrap())
    };
    // Stages reported after round 0's.
    let after = |seen: &[String]| {
        let at = seen
            .iter()
            .position(|s| s.contains("round 0"))
            .expect("round 0");
        seen.len() - at - 1
    };
    let (err, seen) = run(true);
    assert!(matches!(err, Some(tpms::TpmsError::Cancelled)), "{err:?}");
    assert_eq!(after(&seen), 0, "{seen:?}");
    let (err, seen) = run(false);
    assert!(err.is_none(), "{err:?}");
    assert!(after(&seen) >= 3, "{seen:?}");
}

/// Issue 22's case at test scale: spot under the load that puts its solid part just above χ
/// off the supports and loads (21 MPa; stress is linear in the force). The rounds keep only
/// what lowers that stress, so the kept rounds' stress falls and the output is below round
/// 0's (20.37 → 20.14 MPa at 40 voxels, 2 of 6 rounds not kept). Not claimed: that it is
/// below the uniform channel's of the same injected volume. It is not (19.10 MPa) in this
/// design-grid FEM, which cannot see the walls (issue 22, item 1).
#[test]
fn just_above_yield_the_kept_rounds_lower_the_stress_they_measure() {
    use tpms::design;
    let bvh = model("spot.obj");
    let o = TpmsOptions {
        fem_voxels: 40,
        volume_samples: 100_000,
        width: tpms::optimize::WidthOptions {
            max_rounds: 6,
            ..Default::default()
        },
        ..TpmsOptions::default()
    };
    let grid = design::FemGrid::new(&bvh, o.fem_voxels);
    let unit = design::solid_stress(&grid, &load_case(&bvh, 1.0), &o.print).unwrap();
    let force = 21.0 / unit.max_off_bc_mpa;
    let load = load_case(&bvh, force);
    let t = TpmsInfill::new(bvh.clone(), &load, &o, None, &|s| eprintln!("{s}")).unwrap();
    let r = t.report();
    let csv = String::from_utf8(
        t.files()
            .into_iter()
            .find(|(n, _)| n == "history.csv")
            .unwrap()
            .1,
    )
    .unwrap();
    eprintln!(
        "{force:.1} N: {csv}output {} MPa, uniform channel {} MPa",
        r.max_von_mises_mpa, r.max_von_mises_uniform_mpa
    );
    assert!(
        (r.max_von_mises_solid_off_bc_mpa - 21.0).abs() < 0.05,
        "{r:?}"
    );
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let off: Vec<f64> = rows.iter().map(|c| c[8].parse().unwrap()).collect();
    let kept: Vec<bool> = rows.iter().map(|c| c[9] == "true").collect();
    let kept_off: Vec<f64> = (0..off.len())
        .filter(|&i| kept[i])
        .map(|i| off[i])
        .collect();
    assert!(kept_off.len() >= 2, "no round kept: {csv}");
    assert!(kept_off.windows(2).all(|w| w[1] < w[0]), "{csv}");
    assert!(r.max_von_mises_off_bc_mpa < off[0], "{csv}");
    assert!(
        kept.contains(&false),
        "every round kept: the rule is not shown: {csv}"
    );
}
