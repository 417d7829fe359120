//! `--infill frame`: the optimised frame's solid sliced, with its report and history; bad
//! values refused with nothing written.

mod common;
use common::*;

/// The embedded 20 mm cube with a frame of 60 sites: the report's λ*_min rises, the optimised
/// frame's worst case deforms less than the uniform one's of the same volume, and the slices
/// hold a solid of about the budget's share.
#[test]
fn a_frame_infill_is_optimised_reported_and_sliced() {
    let dir = tmp("frame-cube");
    let stl = tmp("frame-cube-mesh").join("frame.stl");
    let s = run(
        &assets().join("cube20.stl"),
        &dir,
        &[
            "--infill",
            "frame",
            "--material-fraction",
            "0.4",
            "--frame-sites",
            "60",
            "--frame-fem-elements",
            "20000",
            "--frame-fem-loads",
            "2",
            "--pixel-size",
            "0.4",
            "--layer-height",
            "0.4",
            "--supersample",
            "2",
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
    assert_eq!(report["nodes"].as_u64(), Some(60));
    assert!(
        num("lambda_min_final") > num("lambda_min_initial"),
        "{report}"
    );
    let (u, o) = (&report["uniform"], &report["optimised"]);
    let max = |d: &serde_json::Value| d["max_deformation_mm"].as_f64().unwrap();
    let worst = |d: &serde_json::Value| d["worst_case_deformation_mm"].as_f64().unwrap();
    // The paper's Table 1 max is the worst-case load's (the inner optimisation's); the
    // largest of the random loads is only a sample of it (here within 3 % of the uniform's).
    assert!(worst(o) < worst(u), "optimised {o} vs uniform {u}");
    // No load deforms more than the eigen-mode's worst case.
    for d in [u, o] {
        assert!(max(d) <= d["worst_case_deformation_mm"].as_f64().unwrap() * (1.0 + 1e-9));
    }
    // Table 2 through fem's judge: the solid and a uniform hollowing of the same voxel
    // volume, under the same two loads, at h and 2h. At this small a budget (20 000 elements
    // of the box: h ≈ 0.8 mm) the 0.8 mm struts are not resolved, and the report says so and
    // why; both solids deform at both resolutions, and the colour maps of both are written.
    let t2 = &report["voxel_fem"];
    let vol = |k: &str| t2[k].as_f64().unwrap_or_else(|| panic!("{k} in {t2}"));
    assert_eq!(t2["resolved"].as_bool(), Some(false), "{t2}");
    assert!(t2["note"].as_str().unwrap().contains("budget"), "{t2}");
    assert_eq!(t2["loads"].as_u64(), Some(2));
    assert!(vol("voxel_mm") >= 0.79 && vol("wall_mm") == 0.8, "{t2}");
    // Voxel for voxel: the hollowing has the frame's count at h, less any piece of it not
    // face-connected to its main one.
    let (fv, hv) = (vol("frame_volume_mm3"), vol("hollowing_volume_mm3"));
    assert!(
        (hv + vol("hollowing_dropped_mm3") - fv).abs() <= 1e-9 * fv,
        "{t2}"
    );
    for solid in ["uniform_hollowing", "optimised"] {
        let d = &t2[solid];
        let at = |k: &str| d[k].as_f64().unwrap_or_else(|| panic!("{k} in {d}"));
        for (mean, max) in [
            (at("mean_deformation_mm"), at("max_deformation_mm")),
            (
                at("coarse_mean_deformation_mm"),
                at("coarse_max_deformation_mm"),
            ),
        ] {
            assert!(mean > 0.0 && mean <= max && max.is_finite(), "{solid}: {d}");
        }
    }
    for png in ["deformation_frame.png", "deformation_solid.png"] {
        let img = image::open(dir.join(png)).unwrap().to_rgb8();
        // Coloured (not white, not grey) pixels: the colour map is drawn.
        let coloured = img
            .pixels()
            .filter(|p| p.0.iter().max().unwrap() - p.0.iter().min().unwrap() > 60)
            .count();
        assert!(
            coloured > img.len() / 3 / 50,
            "{png}: {coloured} coloured pixels"
        );
    }
    let history = std::fs::read_to_string(dir.join("history.csv")).unwrap();
    assert!(history.starts_with("iteration,lambda_min_n_per_mm,volume_mm3,accepted\n"));
    assert!(history.lines().count() >= 2);
    // The slices and the exported mesh (closed, manifold, outward as loaded back) hold the
    // solid the report measured (Monte Carlo, 0.3 % standard error), within the 0.4 mm
    // pixels' error on 0.8 mm walls.
    let m = &s.manifest;
    let solid = num("solid_volume_mm3");
    let sliced = m.sliced_volume_mm3 - m.islands.pillar_volume_mm3;
    assert!(
        (sliced - solid).abs() <= 0.03 * solid,
        "sliced {sliced} vs {solid} mm³"
    );
    let mesh = s.mesh.as_ref().expect("the mesh was exported");
    assert!(
        (mesh.volume_mm3 - solid).abs() <= 0.03 * solid,
        "mesh {} vs {solid} mm³",
        mesh.volume_mm3
    );
    let (back, _) = geom::validate::load_valid(&stl, &Default::default(), &Default::default())
        .expect("the exported mesh loads back closed and manifold");
    assert!((back.signed_volume() - mesh.volume_mm3).abs() <= 1e-3 * solid);
    // Eq. 6 (the shell as 2r·a, the struts as cylinders) estimates the same solid.
    let eq6 = num("volume_fraction") * m.model_volume_mm3;
    assert!(
        (solid - eq6).abs() <= 0.25 * eq6,
        "eq. 6 gives {eq6}, the solid is {solid} mm³"
    );
    // Both parts are printed: the shell holds most of the solid, the struts the rest.
    let shell = num("shell_share");
    assert!(shell > 0.2 && shell < 1.0, "shell share {shell}");
    assert_eq!(m.infill, "frame");
    assert_eq!(m.infill_params["nodes"].as_u64(), Some(60));
    let _ = std::fs::remove_dir_all(&dir);
    let _ = std::fs::remove_dir_all(stl.parent().unwrap());
}

/// Bad values, and an open mesh, are refused with a clear error and no output.
#[test]
fn bad_frame_values_are_refused_with_nothing_written() {
    let cube = assets().join("cube20.stl");
    for (args, says) in [
        (
            vec!["--material-fraction", "1.5"],
            "--material-fraction must lie strictly between 0 and 1",
        ),
        (vec!["--frame-sites", "3"], "--frame-sites 3"),
        (vec!["--frame-fem-elements", "4"], "--frame-fem-elements 4"),
        // A budget below the frame at its thinnest printable beams.
        (vec!["--material-fraction", "0.01"], "below the"),
    ] {
        assert_refused(cube.to_str().unwrap(), "frame", &args, says);
    }
    // An open mesh (a box without its top) has no inside to build a frame in.
    let open = tmp("frame-open").join("open_box.obj");
    std::fs::write(&open, "v 0 0 0\nv 9 0 0\nv 9 9 0\nv 0 9 0\nv 0 0 9\nv 9 0 9\nv 9 9 9\nv 0 9 9\nf 1 3 2\nf 1 4 3\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n").unwrap();
    let dir = tmp("frame-open-out");
    let _ = std::fs::remove_dir_all(&dir);
    let out = slicer(&[
        open.to_str().unwrap(),
        "--infill",
        "frame",
        "-o",
        dir.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("open"), "{err}");
    assert!(!dir.exists());
    let _ = std::fs::remove_dir_all(open.parent().unwrap());
}

/// The frame's solid through its WGSL kernel (`--gpu`, lavapipe in CI) gives the slices'
/// bytes of the CPU twin.
#[test]
fn the_frame_gives_the_same_bytes_on_the_gpu_and_the_cpu() {
    if !gpu_here() {
        return;
    }
    let dir = tmp("frame-gpu");
    let args = [
        "--infill",
        "frame",
        "--material-fraction",
        "0.4",
        "--frame-sites",
        "60",
        "--frame-fem-elements",
        "5000",
        "--frame-fem-loads",
        "1",
        "--pixel-size",
        "0.4",
        "--layer-height",
        "0.8",
        "--supports",
        "none",
    ];
    let model = assets().join("cube20.stl");
    assert_gpu_gives_cpu_bytes(&model, &dir, &args);
    let _ = std::fs::remove_dir_all(&dir);
}
