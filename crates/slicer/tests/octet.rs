//! `--infill octet`: the optimised octet lattice sliced and exported, with its report, history
//! and plot; the exported mesh checked for overhangs; bad values refused with nothing written;
//! the kernel's slices the CPU's bytes.

mod common;
use common::*;

/// The 20 mm cube as a cantilever: the face x = −10 held, 40 N down on the far end's top.
/// The load's box reaches 3 mm past the top: the super elements (4 mm cubes at
/// --octet-cell 4,8, anchored on the lattice) end at z = 22 mm.
fn cantilever(dir: &std::path::Path) -> std::path::PathBuf {
    let p = dir.join("cantilever.json");
    std::fs::write(
        &p,
        r#"{ "materials": [{ "name": "PLA", "E": 1200, "nu": 0.35 }],
             "supports": [{ "name": "wall", "region": { "halfspace": { "point": [-9.7, 0, 0], "normal": [-1, 0, 0] } }, "fix": ["x", "y", "z"] }],
             "loads": [{ "name": "tip", "region": { "box": { "min": [6, -11, 17], "max": [11, 11, 23] } },
                         "facing": { "direction": [0, 0, 1], "angle_deg": 10 }, "force_N": [0, 0, -40] }] }"#,
    )
    .unwrap();
    p
}

#[test]
fn an_octet_infill_is_optimised_reported_sliced_and_self_supporting() {
    let dir = tmp("octet-cube");
    let aux = tmp("octet-cube-aux");
    let loads = cantilever(&aux);
    let stl = aux.join("octet.stl");
    let s = run(
        &assets().join("cube20.stl"),
        &dir,
        &[
            "--infill",
            "octet",
            "--loads",
            loads.to_str().unwrap(),
            "--volume-fraction",
            "0.45",
            "--octet-cell",
            "4,8",
            "--pixel-size",
            "0.2",
            "--layer-height",
            "0.4",
            "--supports",
            "none",
            "--export-mesh",
            stl.to_str().unwrap(),
            "--mesh-voxel",
            "0.2",
        ],
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    let num = |k: &str| {
        report[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} in {report}"))
    };
    for k in [
        "preprocess_s",
        "iterations",
        "optimisation_s",
        "postprocess_s",
        "cells",
        "volume_mm3",
        "volume_fraction",
        "compliance_uniform",
        "compliance_optimised",
        "overhang_violation_percent",
    ] {
        assert!(num(k).is_finite(), "{k}: {report}");
    }
    assert!(
        num("compliance_optimised") < num("compliance_uniform"),
        "{report}"
    );
    assert!(
        (num("lattice_volume_fraction") - 0.45).abs() <= 0.01,
        "{report}"
    );
    let history = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    assert!(history.starts_with("iteration,compliance_n_mm,volume_fraction,"));
    assert_eq!(history.lines().count() as f64, num("iterations") + 1.0);
    let png = image::open(dir.join("history.png")).unwrap();
    assert_eq!((png.width(), png.height()), (640, 400));
    // cells.json: one record per output cell (octet::cells's format).
    let cells = octet::cells::CellsFile::read(&dir.join("cells.json")).unwrap();
    assert_eq!(cells.cells.len() as f64, num("cells"));
    assert!(
        cells
            .cells
            .iter()
            .all(|c| c.x > 0.0 && c.x <= 1.0 && c.wall_mm > 0.0)
    );
    // The slices and the exported mesh hold the solid the report measured (Monte Carlo).
    let m = &s.manifest;
    assert_eq!(m.infill, "octet");
    let solid = num("volume_mm3");
    let sliced = m.sliced_volume_mm3 - m.islands.pillar_volume_mm3;
    assert!(
        (sliced - solid).abs() <= 0.05 * solid,
        "sliced {sliced} vs {solid} mm³"
    );
    let mesh = s.mesh.as_ref().expect("the mesh was exported");
    assert!(
        (mesh.volume_mm3 - solid).abs() <= 0.05 * solid,
        "mesh {} vs {solid}",
        mesh.volume_mm3
    );
    let (back, _) = geom::validate::load_valid(&stl, &Default::default(), &Default::default())
        .expect("the exported mesh loads back closed and manifold");
    // Eq. 1 and 3 on the exported mesh: no interior downward facet overhangs beyond 45°
    // unless it is a bridge shorter than ε_max = 5 mm.
    let part = geom::bvh::MeshBvh::new(
        geom::validate::load_valid(
            &assets().join("cube20.stl"),
            &Default::default(),
            &Default::default(),
        )
        .unwrap()
        .0,
    );
    let o = octet::overhang::measure(&back, std::f64::consts::FRAC_PI_4, 5.0, &|p| {
        part.signed_distance(p) < -0.4
    });
    eprintln!("exported mesh: {o:?}; report: {}", report["overhang"]);
    assert!(o.downward_mm2 > 100.0, "{o:?}");
    assert_eq!(o.violation_percent, 0.0, "{o:?}");
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&aux);
}

#[test]
fn bad_octet_values_are_refused_with_nothing_written() {
    let cube = assets().join("cube20.stl");
    let aux = tmp("octet-bad-aux");
    let loads = cantilever(&aux);
    let air = aux.join("air.json");
    std::fs::write(
        &air,
        r#"{ "supports": [{ "name": "wall", "region": { "halfspace": { "point": [-9.7, 0, 0], "normal": [-1, 0, 0] } }, "fix": ["x"] }],
             "loads": [{ "name": "air", "region": { "box": { "min": [50, 50, 50], "max": [60, 60, 60] } }, "force_N": [0, 0, -1] }] }"#,
    )
    .unwrap();
    let broken = aux.join("broken.json");
    std::fs::write(&broken, "{ \"supports\": [").unwrap();
    let l = loads.to_str().unwrap();
    for (args, says) in [
        (vec![], "--infill octet needs --loads FILE"),
        (
            vec!["--loads", l, "--volume-fraction", "1.5"],
            "--volume-fraction must lie in (0, 1]",
        ),
        (
            vec!["--loads", l, "--volume-fraction", "0"],
            "--volume-fraction must lie in (0, 1]",
        ),
        (
            vec!["--loads", l, "--volume-fraction", "0.05"],
            "--volume-fraction: the target volume fraction 0.05 is below",
        ),
        (vec!["--loads", l, "--octet-cell", "2,1"], "eq. 2"),
        (vec!["--loads", l, "--octet-cell", "2"], "W,H"),
        (
            vec!["--loads", air.to_str().unwrap()],
            "\"air\": its region selects nothing",
        ),
        (
            vec!["--loads", broken.to_str().unwrap()],
            "not a valid load case",
        ),
        (
            vec!["--loads", l, "--octet-levels", "1"],
            "--octet-levels 1",
        ),
        (
            vec!["--loads", l, "--octet-min-wall=-0.1"],
            "--octet-min-wall: the minimum wall",
        ),
        (
            vec!["--loads", l, "--octet-bridge", "0"],
            "--octet-bridge: the longest bridge",
        ),
    ] {
        assert_refused(cube.to_str().unwrap(), "octet", &args, says);
    }
    let _ = std::fs::remove_dir_all(&aux);
}

/// The octet solid through its WGSL kernel (`--gpu`, lavapipe in CI) gives the slices' bytes
/// of the CPU twin.
#[test]
fn the_octet_gives_the_same_bytes_on_the_gpu_and_the_cpu() {
    if !gpu_here() {
        return;
    }
    let dir = tmp("octet-gpu");
    let aux = tmp("octet-gpu-aux");
    let loads = cantilever(&aux);
    let args = [
        "--infill",
        "octet",
        "--loads",
        loads.to_str().unwrap(),
        "--octet-cell",
        "4,8",
        "--pixel-size",
        "0.2",
        "--layer-height",
        "0.8",
        "--supports",
        "none",
    ];
    assert_gpu_gives_cpu_bytes(&assets().join("cube20.stl"), &dir, &args);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&aux);
}
