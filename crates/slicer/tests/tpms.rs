//! `--infill tpms`: the graded TPMS injection channel designed for a load case, sliced, with
//! its report and history; bad load cases refused with nothing written; the kernel's slices
//! the CPU's bytes.

mod common;
use common::*;

/// The 20 mm cube as a cantilever: the face x = −10 held, 400 N down on the far end's top.
fn cantilever(dir: &std::path::Path) -> std::path::PathBuf {
    let p = dir.join("cantilever.json");
    std::fs::write(
        &p,
        r#"{ "supports": [{ "name": "wall", "region": { "halfspace": { "point": [-9.5, 0, 0], "normal": [-1, 0, 0] } }, "fix": ["x", "y", "z"] }],
             "loads": [{ "name": "tip", "region": { "box": { "min": [6, -11, 19], "max": [11, 11, 21] } },
                         "facing": { "direction": [0, 0, 1], "angle_deg": 10 }, "force_N": [0, 0, -400] }] }"#,
    )
    .unwrap();
    p
}

const SMALL: [&str; 14] = [
    "--tpms-width-rounds",
    "2",
    "--tpms-judge-elements",
    "30000",
    "--tpms-fem-voxels",
    "20",
    "--pixel-size",
    "0.4",
    "--layer-height",
    "0.8",
    "--supports",
    "none",
    "--tpms-alpha",
    "8",
];

#[test]
fn a_tpms_channel_is_designed_reported_and_sliced() {
    let dir = tmp("tpms-cube");
    let aux = tmp("tpms-cube-aux");
    let loads = cantilever(&aux);
    let injected = aux.join("injected.stl");
    let mut args = vec![
        "--infill",
        "tpms",
        "--loads",
        loads.to_str().unwrap(),
        "--export-injected",
        injected.to_str().unwrap(),
        "--mesh-voxel",
        "0.4",
    ];
    args.extend(SMALL);
    let s = run(&assets().join("cube20.stl"), &dir, &args);
    assert!(s.manifest.slices >= 20);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("report.json")).unwrap()).unwrap();
    let num = |k: &str| {
        report[k]
            .as_f64()
            .unwrap_or_else(|| panic!("{k} in {report}"))
    };
    // Table 2's columns: the model's volume, and the relation its rows hold.
    assert!(
        (num("solid_volume_mm3") - s.manifest.model_volume_mm3).abs() < 1e-6,
        "{report}"
    );
    let (print, fluid) = (num("print_volume_mm3"), num("fluid_volume_mm3"));
    assert!(
        print > 0.0 && fluid > 0.0 && print + fluid < num("solid_volume_mm3"),
        "{report}"
    );
    let saved = 100.0 * (1.0 - (print + fluid) / num("solid_volume_mm3"));
    assert!((num("saved_percent") - saved).abs() < 1e-9);
    // The shell alone (0.8 mm of a 20 mm cube) is 8000 − 18.4³ ≈ 1770 mm³: the print holds it.
    assert!(print > 1700.0, "{report}");
    // The uniform channel of the comparison holds the same channel volume (bisection, 1 %);
    // neither counts the bores of the entries and vents, which the injected volume adds.
    let channel = num("channel_volume_mm3");
    assert!(
        (num("uniform_fluid_volume_mm3") - channel).abs() < 0.01 * channel,
        "{report}"
    );
    assert!(
        fluid > channel,
        "the bores add to the injected volume: {report}"
    );
    // Eq. 2: the smallest period is α where the smoothed stress peaks.
    let range = report["period_range_mm"].as_array().unwrap();
    let pmin = range[0].as_f64().unwrap();
    assert!((pmin - 8.0).abs() < 1e-4, "{report}");
    assert!(range[1].as_f64().unwrap() > pmin, "{report}");
    for k in [
        "max_von_mises_MPa",
        "max_von_mises_uniform_MPa",
        "max_von_mises_solid_MPa",
        "stress_s",
        "evaluate_s",
    ] {
        assert!(num(k).is_finite() && num(k) >= 0.0, "{k}: {report}");
    }
    assert!(num("channel_components") >= 1.0);
    // The rounds of Algorithm 1: at most 2, each a row of history.csv after the initial
    // design's; the output is a round below χ or the least stressed one, and why the loop
    // stopped.
    let rounds = num("iterations") as usize;
    assert!(rounds <= 2, "{report}");
    let csv = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    assert_eq!(csv.lines().count(), rounds + 2, "{csv}");
    let header: Vec<&str> = csv.lines().next().unwrap().split(',').collect();
    let column = |name: &str| -> Vec<String> {
        let c = header.iter().position(|&h| h == name).expect(name);
        csv.lines()
            .skip(1)
            .map(|l| l.split(',').nth(c).unwrap().to_string())
            .collect()
    };
    let number =
        |name: &str| -> Vec<f64> { column(name).iter().map(|v| v.parse().unwrap()).collect() };
    let (stresses, off) = (
        number("max_von_mises_mpa"),
        number("max_off_bc_von_mises_mpa"),
    );
    let kept: Vec<bool> = column("kept").iter().map(|v| v == "true").collect();
    let out = num("output_round") as usize;
    assert_eq!(stresses[out], num("max_von_mises_MPa"), "{csv}");
    assert!(kept[0] && kept[out], "{csv}");
    let stopped = report["stopped"].as_str().unwrap();
    if stopped != "below yield" {
        // Above χ the output is the least stressed round off the supports and loads, and
        // the stress falls across the kept rounds.
        assert!(off.iter().all(|&m| m >= off[out]), "{csv}");
        let kept_off: Vec<f64> = (0..off.len())
            .filter(|&r| kept[r])
            .map(|r| off[r])
            .collect();
        assert!(kept_off.windows(2).all(|w| w[1] < w[0]), "{csv}");
    }
    assert!(
        [
            "below yield",
            "channel full",
            "round limit",
            "no lower stress"
        ]
        .contains(&stopped),
        "{report}"
    );
    let png = image::open(dir.join("history.png")).unwrap();
    assert_eq!((png.width(), png.height()), (640, 400));
    // The output's stress per design voxel, in foam's grid format: its largest value is what
    // the rounds steer by, the report's largest stress off the supports and loads (the same
    // judge's elements, stored in f32), its voxel the report's.
    let stress = foam::field::ModulusGrid::load(&dir.join("stress.json")).unwrap();
    let (lo, hi) = stress.range();
    assert_eq!(lo, 0.0, "void voxels carry no stress");
    let off = num("max_von_mises_off_supports_and_loads_MPa");
    assert!(
        off > 0.0 && (hi / off - 1.0).abs() < 1e-6,
        "{hi} against {report}"
    );
    assert_eq!(stress.spacing.x as f64, num("fem_voxel_mm"), "{report}");
    // §4.3: the entry holes (5 mm, at least the largest component's) and the vents (1 mm).
    assert_eq!(num("entry_mm"), 5.0, "{report}");
    let inj = &report["injection"];
    assert!(!inj["entries"].as_array().unwrap().is_empty(), "{inj}");
    assert!(report["vents_mm"].is_null() || num("vents_mm") == 1.0);
    // The overhangs measured on the print's mesh.
    let oh = &report["print_overhang"];
    assert!(oh["downward_mm2"].as_f64().unwrap() > 0.0, "{oh}");
    assert!(num("injection_s") >= 0.0 && num("overhang_s") >= 0.0);
    // What the paper has and this does not is said: its print times.
    let not_built: Vec<&str> = report["not_built"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_str().unwrap())
        .collect();
    assert_eq!(not_built, tpms::infill::NOT_BUILT, "{report}");
    assert!(not_built.iter().any(|s| s.contains("AllPrintT")));
    // --export-injected: the injected volume, closed and manifold, holding the report's
    // fluid volume.
    let (mesh, _) = geom::validate::load_valid(&injected, &Default::default(), &Default::default())
        .expect("the injected mesh loads back closed and manifold");
    let v = mesh.signed_volume();
    eprintln!("injected mesh {v:.1} mm³ vs fluid_volume_mm3 {fluid:.1}");
    assert!((v - fluid).abs() < 0.05 * fluid, "mesh {v} vs {fluid} mm³");
    // The slices hold the print: its share of the part's area, layer by layer, near the
    // reported share of the volume.
    let (mut on, mut all) = (0u64, 0u64);
    for i in 0..s.manifest.slices {
        let img = image::open(dir.join(format!("slice_{i:05}.png")))
            .unwrap()
            .to_luma8();
        for p in img.pixels() {
            all += 1;
            on += (p.0[0] as u64 * 100) / 255;
        }
    }
    let area = on as f64 / 100.0 * 0.4 * 0.4 * 0.8;
    assert!(
        (area - print).abs() < 0.1 * print,
        "slices {area} mm³ vs reported {print} ({all} px)"
    );
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&aux);
}

#[test]
fn bad_tpms_load_cases_are_refused_with_nothing_written() {
    let cube = assets().join("cube20.stl");
    let aux = tmp("tpms-bad-aux");
    let write = |name: &str, text: &str| {
        let p = aux.join(name);
        std::fs::write(&p, text).unwrap();
        p.to_str().unwrap().to_string()
    };
    let unheld = write(
        "unheld.json",
        r#"{ "loads": [{ "name": "tip", "region": { "box": { "min": [6, -11, 9], "max": [11, 11, 11] } }, "force_N": [0, 0, -1] }] }"#,
    );
    let air = write(
        "air.json",
        r#"{ "supports": [{ "name": "wall", "region": { "halfspace": { "point": [-9.5, 0, 0], "normal": [-1, 0, 0] } }, "fix": ["x", "y", "z"] }],
             "loads": [{ "name": "air", "region": { "box": { "min": [50, 50, 50], "max": [60, 60, 60] } }, "force_N": [0, 0, -1] }] }"#,
    );
    let free = write(
        "free.json",
        r#"{ "supports": [{ "name": "wall", "region": { "halfspace": { "point": [-9.5, 0, 0], "normal": [-1, 0, 0] } }, "fix": ["x"] }],
             "loads": [{ "name": "tip", "region": { "box": { "min": [6, -11, 9], "max": [11, 11, 11] } }, "force_N": [0, 0, -1] }] }"#,
    );
    let broken = write("broken.json", "{ \"supports\": [");
    let good = cantilever(&aux);
    let good = good.to_str().unwrap();
    // A flat square: no volume.
    let flat = aux.join("flat.obj");
    std::fs::write(
        &flat,
        "v 0 0 0\nv 10 0 0\nv 10 10 0\nv 0 10 0\nf 1 2 3\nf 1 3 4\nf 1 3 2\nf 1 4 3\n",
    )
    .unwrap();
    let flat = flat.to_str().unwrap().to_string();
    let cube = cube.to_str().unwrap().to_string();
    for (model, args, says) in [
        (&cube, vec![], "--infill tpms needs --loads FILE"),
        (&cube, vec!["--loads", unheld.as_str()], "no supports"),
        (
            &cube,
            vec!["--loads", air.as_str()],
            "\"air\": its region selects nothing",
        ),
        (&cube, vec!["--loads", free.as_str()], "the FEM"),
        (
            &cube,
            vec!["--loads", broken.as_str()],
            "not a valid load case",
        ),
        (
            &cube,
            vec!["--loads", good, "--tpms-width", "0"],
            "the channel width W₀ (mm) must be positive",
        ),
        (&flat, vec!["--loads", good], ""),
        (
            &cube,
            vec![
                "--loads",
                good,
                "--export-injected",
                "/nonexistent-dir/injected.stl",
            ],
            "does not exist",
        ),
        (
            &cube,
            vec!["--loads", good, "--export-injected", "injected.ply"],
            "unknown mesh extension",
        ),
        (
            &cube,
            vec![
                "--loads",
                good,
                "--export-injected",
                "both.stl",
                "--export-mesh",
                "both.stl",
            ],
            "the two meshes need two files",
        ),
    ] {
        let args = [&["--tpms-fem-voxels", "12"][..], &args].concat();
        assert_refused(model.as_str(), "tpms", &args, says);
    }
    let stl = aux.join("not-tpms.stl");
    assert_refused(
        cube.as_str(),
        "solid",
        &["--export-injected", stl.to_str().unwrap()],
        "--export-injected needs --infill tpms",
    );
    assert!(!stl.exists());
    let _ = std::fs::remove_dir_all(&aux);
}

/// The print through its WGSL kernel (`--gpu`, lavapipe in CI) gives the slices' bytes of the
/// CPU twin.
#[test]
fn the_tpms_print_gives_the_same_bytes_on_the_gpu_and_the_cpu() {
    if !gpu_here() {
        return;
    }
    let dir = tmp("tpms-gpu");
    let aux = tmp("tpms-gpu-aux");
    let loads = cantilever(&aux);
    let mut args = vec![
        "--infill",
        "tpms",
        "--tpms-surface",
        "gyroid",
        "--loads",
        loads.to_str().unwrap(),
    ];
    args.extend(SMALL);
    assert_gpu_gives_cpu_bytes(&assets().join("cube20.stl"), &dir, &args);
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(&aux);
}
