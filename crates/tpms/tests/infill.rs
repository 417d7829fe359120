//! The paper's Fig. 3 claim: the graded channel (eq. 2 and the width and period rounds)
//! carries the load with a lower max von Mises stress in the print (PLA, off the supports and
//! loads, read by `fem::judge` with each material on its own) than a uniform-period,
//! uniform-width channel of the same injected volume.
//!
//! On the torus at 150 000 judge elements (quick, the walls not resolved) and 2 rounds:
//! 10.15 against 13.86 MPa. On spot at 45 mm with the 0.8 mm walls 3 elements across, just
//! above yield: 27.81 (round 0) → 26.29 MPa against the uniform channel's 34.25. At 30 mm the
//! graded channel loses (README's doubts). The convergence of what the rounds read is checked
//! on the cube at h and h/2.
//!
//! Also here, on the same models and the cube: the connectivity repair of eq. 4 (fewer
//! components on the genus-9 featuretype, one on the cube), raising the widths in the weak
//! region lowering its stress (spot), a cancel during the rounds, and the output's print
//! mesh free of wall overhangs over the tolerance.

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

/// The channel of `name` under `force` N at 40 FEM voxels and at most `rounds` rounds, judged
/// at 150 000 elements (walls 1–2 elements across: fast, not resolved; the resolved
/// comparison is `just_above_yield_…`).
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
        judge: fem::judge::JudgeOptions {
            max_elements: 150_000,
            ..TpmsOptions::default().judge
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
    let (graded, uniform) = (
        r.max_von_mises_print_mpa.fine,
        r.max_von_mises_print_uniform_mpa.fine,
    );
    eprintln!(
        "{model}: print graded {graded:.3} MPa (round {}), uniform {uniform:.3} MPa, injected {:.1} / {:.1} mm³",
        r.output_round, r.fluid_volume_mm3, r.uniform_fluid_volume_mm3
    );
    assert!(
        (r.uniform_fluid_volume_mm3 - r.fluid_volume_mm3).abs() < 0.01 * r.fluid_volume_mm3,
        "{model}: {r:?}"
    );
    (graded, uniform)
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
        let judge = fem::judge::JudgeOptions {
            wall_mm: Some(o.shell_mm as f64),
            ..o.judge.clone()
        };
        let limits = [20.0, 70.0];
        design::injected_stress(
            &grid,
            &bvh,
            &p,
            &c,
            &load,
            [&o.print, &o.channel],
            limits,
            &judge,
            None,
        )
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

/// Issue 22's case at test scale: spot at three quarters of its size (45 mm) under the load
/// that puts its solid part just above χ off the supports and loads (21 MPa on the solid
/// part's 40-voxel FEM; stress is linear in the force). The rounds are steered by
/// `fem::judge` of the injected part with the 0.8 mm walls 3 elements across (resolved): the
/// print's stress, read on its own, is above the solid part's (the walls carry what the
/// voxel average spread). The kept rounds lower it, and the output's is below round 0's and
/// below the uniform channel's of the same injected volume, in the same judge (measured:
/// 27.81 → 26.29 MPa, round 2 not kept, against 34.25; about 3 minutes of judging).
#[test]
fn just_above_yield_the_rounds_lower_the_print_stress_below_the_uniform_channel() {
    use tpms::design;
    let mut mesh = model("spot.obj").mesh().clone();
    mesh.scale(0.75);
    let bvh = Arc::new(MeshBvh::new(mesh));
    let o = TpmsOptions {
        fem_voxels: 40,
        volume_samples: 100_000,
        width: tpms::optimize::WidthOptions {
            max_rounds: 2,
            ..Default::default()
        },
        judge: fem::judge::JudgeOptions {
            max_elements: 3_000_000,
            ..TpmsOptions::default().judge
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
    let (out, uniform) = (r.max_von_mises_print_mpa, r.max_von_mises_print_uniform_mpa);
    eprintln!(
        "{force:.1} N: {csv}output print {out:?} MPa, uniform channel's {uniform:?} MPa, judge {:?}",
        r.judge
    );
    assert!(
        (r.max_von_mises_solid_off_bc_mpa - 21.0).abs() < 0.05,
        "{r:?}"
    );
    assert!(
        r.judge.resolved && r.judge.elements_across >= 3.0,
        "{:?}",
        r.judge
    );
    let rows: Vec<Vec<&str>> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').collect())
        .collect();
    let off: Vec<f64> = rows.iter().map(|c| c[8].parse().unwrap()).collect();
    let print: Vec<f64> = rows.iter().map(|c| c[10].parse().unwrap()).collect();
    let kept: Vec<bool> = rows.iter().map(|c| c[9] == "true").collect();
    let kept_off: Vec<f64> = (0..off.len())
        .filter(|&i| kept[i])
        .map(|i| off[i])
        .collect();
    assert!(kept_off.len() >= 2, "no round kept: {csv}");
    assert!(kept_off.windows(2).all(|w| w[1] < w[0]), "{csv}");
    assert!(out.fine < print[0], "{csv}");
    assert!(out.fine < uniform.fine, "{out:?} vs {uniform:?}");
}

/// The judge's convergence figure bounds what halving h does to the stresses the rounds steer
/// by: the cube at 12 mm (a channel of 1.5 periods), its initial design judged at the h the
/// judge picks (3 elements across the 0.8 mm walls), then at h/2; each material's largest
/// stress off the supports and loads moves by less than its reported change between 2h and h.
#[test]
fn halving_the_judges_h_moves_the_rounds_stress_by_less_than_its_convergence_figure() {
    use tpms::design;
    let mut mesh = model("cube20.stl").mesh().clone();
    mesh.scale(0.6);
    let bvh = Arc::new(MeshBvh::new(mesh));
    let load = load_case(&bvh, 100.0);
    let o = TpmsOptions {
        fem_voxels: 20,
        volume_samples: 20_000,
        width: tpms::optimize::WidthOptions {
            max_rounds: 0,
            ..Default::default()
        },
        ..TpmsOptions::default()
    };
    let t = TpmsInfill::new(bvh.clone(), &load, &o, None, &|_| {}).unwrap();
    let r = t.report();
    assert!(r.judge.resolved, "{:?}", r.judge);
    let sdf =
        tpms::infill::distance_grid(&bvh, o.sdf_spacing_mm, o.shell_mm + 4.0 * o.sdf_spacing_mm);
    let (channel, print) = design::fields(o.surface, t.design(), &sdf, o.shell_mm, o.wall_mm);
    let grid = design::FemGrid::new(&bvh, o.fem_voxels);
    let judged = |h: f64| {
        let judge = fem::judge::JudgeOptions {
            h_mm: Some(h),
            wall_mm: Some(0.8),
            ..o.judge.clone()
        };
        let materials = [&o.print, &o.channel];
        design::injected_stress(
            &grid,
            &bvh,
            &print,
            &channel,
            &load,
            materials,
            [20.0, 70.0],
            &judge,
            None,
        )
        .unwrap()
    };
    let h = r.judge.h_mm;
    // The same design at the same h: the report's figures.
    let again = judged(h);
    assert_eq!(again.verdict.max_von_mises[0], r.max_von_mises_print_mpa);
    let half = judged(h / 2.0);
    let reported = [r.max_von_mises_print_mpa, r.max_von_mises_channel_mpa];
    for (m, reported) in reported.into_iter().enumerate() {
        let finer = half.verdict.max_von_mises[m].fine;
        let moved = (finer - reported.fine).abs() / reported.fine;
        eprintln!(
            "material {m}: 2h {:.3}, h {:.3}, h/2 {finer:.3} MPa: moved {moved:.3} against {:.3}",
            reported.coarse, reported.fine, reported.change
        );
        assert!(
            moved < reported.change,
            "material {m}: {moved} vs {reported:?}"
        );
    }
}
