//! The slicer end to end: areas against exact sections, refusals, determinism.

use geom::bvh::MeshBvh;
use std::path::{Path, PathBuf};
use std::process::Command;

fn assets() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets")
}

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("trabecula-slicer-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn slicer(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_slicer"))
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn slice_areas_match_exact_sections() {
    for model in ["spot.obj", "torus.obj", "cube20.stl", "featuretype.stl"] {
        let out = tmp(&format!("area-{model}"));
        let dir = out.join("s");
        let path = assets().join(model);
        let args = slicer::Args::from_args([
            path.to_str().unwrap(),
            "--layer-height",
            "0.7",
            "--pixel-size",
            "0.1",
            "-q",
            "-o",
            dir.to_str().unwrap(),
        ])
        .unwrap();
        let summary = slicer::run(&args).unwrap();
        let m = &summary.manifest;
        let mesh = geom::io::load(&path, &Default::default()).unwrap();
        let z_min = mesh.bounds().min.z as f64;
        assert_eq!(m.origin_mm[2], z_min);
        let bvh = MeshBvh::new(mesh);
        let mut checked = 0;
        for i in 0..m.slices {
            let img = image::open(dir.join(format!("slice_{i:05}.png")))
                .unwrap()
                .into_luma8();
            assert_eq!(
                (img.width() as usize, img.height() as usize),
                (m.width_px, m.height_px)
            );
            let area: f64 =
                img.pixels().map(|p| p.0[0] as f64 / 255.0).sum::<f64>() * m.pixel_size_mm.powi(2);
            let exact = bvh
                .section(z_min + (i as f64 + 0.5) * m.layer_height_mm)
                .area();
            if exact >= 10.0 {
                assert!(
                    (area - exact).abs() <= 0.01 * exact,
                    "{model} slice {i}: {area} vs exact {exact}"
                );
                checked += 1;
            }
        }
        assert!(checked > 10, "{model}: only {checked} slices checked");
        // Row 0 is the largest y: the top image row of a slice through the cube is empty
        // margin, and the first covered row lies 2 px (the margin) below it.
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn output_is_byte_deterministic() {
    let out = tmp("det");
    let path = assets().join("spot.obj");
    let mut runs = Vec::new();
    for k in 0..2 {
        let dir = out.join(format!("r{k}"));
        let o = slicer(&[
            path.to_str().unwrap(),
            "--layer-height",
            "2",
            "--pixel-size",
            "0.2",
            "-q",
            "-o",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let mut files: Vec<(String, Vec<u8>)> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap())
            .filter(|e| e.file_name() != "run.json")
            .map(|e| {
                (
                    e.file_name().to_string_lossy().into_owned(),
                    std::fs::read(e.path()).unwrap(),
                )
            })
            .collect();
        files.sort();
        runs.push(files);
    }
    assert_eq!(runs[0].len(), 31); // 30 slices + manifest
    assert!(runs[0] == runs[1], "two runs differ");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn broken_meshes_are_refused_with_their_fault_and_no_slices() {
    let out = tmp("broken");
    // A cube with its top missing, written here so the test needs no outside files.
    let open_box = out.join("open_box.obj");
    std::fs::write(&open_box, "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 1 1 1\nv 0 1 1\nf 1 3 2\nf 1 4 3\nf 1 2 6\nf 1 6 5\nf 2 3 7\nf 2 7 6\nf 3 4 8\nf 3 8 7\nf 4 1 5\nf 4 5 8\n").unwrap();
    let mut cases: Vec<(PathBuf, &str)> = vec![(open_box, "open: 4 boundary edges in 1 holes")];
    let shared = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/models/broken");
    if shared.exists() {
        cases.push((shared.join("horse_inside_out.obj"), "inside out"));
        cases.push((shared.join("nonmanifold_edges.stl"), "non-manifold"));
        cases.push((
            shared.join("thingi10k_43859_inconsistent_winding.stl"),
            "inconsistent orientation",
        ));
    } else {
        eprintln!("note: ../shared/models is absent: only the embedded broken case is tested");
    }
    for (model, fault) in cases {
        let dir = out.join("s");
        let o = slicer(&[model.to_str().unwrap(), "-o", dir.to_str().unwrap()]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{}: accepted", model.display());
        assert!(
            err.contains(fault) && err.contains(model.file_name().unwrap().to_str().unwrap()),
            "{}: {err}",
            model.display()
        );
        assert!(!dir.exists(), "{}: output written", model.display());
        assert_eq!(
            std::fs::read_dir(&out).unwrap().count(),
            1,
            "stray files left behind"
        );
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn bad_options_and_paths_are_clear_errors() {
    let out = tmp("bad");
    let spot = assets().join("spot.obj");
    let spot = spot.to_str().unwrap();
    let dir = out.join("s");
    let d = dir.to_str().unwrap();
    for (args, want) in [
        (
            vec![spot, "--layer-height", "0", "-o", d],
            "--layer-height must be a positive",
        ),
        (
            vec![spot, "--pixel-size", "-1", "-o", d],
            "--pixel-size must be a positive",
        ),
        (vec![spot, "--supersample", "0", "-o", d], "--supersample"),
        (
            vec!["/nonexistent/model.stl", "-o", d],
            "cannot read the file",
        ),
        (vec!["model.xyz", "-o", d], "unknown mesh format"),
        (vec![spot, "--units", "furlong", "-o", d], "unknown unit"),
    ] {
        let o = slicer(&args);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(want), "{args:?}: {err}");
        assert!(!dir.exists());
    }
    // A directory holding other files is never overwritten.
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::write(dir.join("notes.txt"), "mine").unwrap();
    let o = slicer(&[spot, "--layer-height", "5", "-o", d]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("not a slice"));
    assert_eq!(
        std::fs::read_to_string(dir.join("notes.txt")).unwrap(),
        "mine"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn an_unnamed_output_directory_is_refused() {
    let spot = assets().join("spot.obj");
    let o = slicer(&[spot.to_str().unwrap(), "--layer-height", "5", "-o", "."]);
    assert!(
        !o.status.success()
            && String::from_utf8_lossy(&o.stderr).contains("give the output directory a name")
    );
}

#[test]
fn a_second_run_replaces_a_previous_stack() {
    let out = tmp("replace");
    let dir = out.join("s");
    let spot = assets().join("spot.obj");
    let d = dir.to_str().unwrap();
    for lh in ["5", "10"] {
        let o = slicer(&[spot.to_str().unwrap(), "--layer-height", lh, "-q", "-o", d]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    }
    // 60 mm at 10 mm: 6 slices + manifest + run.json, nothing left of the 12-slice stack.
    assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 8);
    assert_eq!(
        std::fs::read_dir(&out).unwrap().count(),
        1,
        "staging or backup left behind"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn foam_infill_lies_inside_the_solid_and_is_deterministic() {
    let out = tmp("foam");
    let cube = assets().join("cube20.stl");
    let c = cube.to_str().unwrap();
    let common = ["--layer-height", "4", "--pixel-size", "0.2", "-q"];
    let run = |dir: &str, extra: &[&str]| {
        let mut a = vec![c];
        a.extend(common);
        a.extend(extra);
        a.extend(["-o", dir]);
        let o = slicer(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (solid, f1, f2) = (out.join("solid"), out.join("f1"), out.join("f2"));
    run(solid.to_str().unwrap(), &[]);
    let foam_args = [
        "--infill",
        "foam",
        "--foam-cell",
        "3",
        "--foam-radius",
        "0.4",
        "--seed",
        "7",
    ];
    run(f1.to_str().unwrap(), &foam_args);
    run(f2.to_str().unwrap(), &foam_args);
    let mut foam_total = 0u64;
    for i in 0..5 {
        let name = format!("slice_{i:05}.png");
        let s = image::open(solid.join(&name)).unwrap().into_luma8();
        let f = image::open(f1.join(&name)).unwrap().into_luma8();
        assert!(
            s.pixels().zip(f.pixels()).all(|(a, b)| b.0[0] <= a.0[0]),
            "slice {i}: foam outside the part"
        );
        foam_total += f.pixels().map(|p| p.0[0] as u64).sum::<u64>();
        assert_eq!(
            std::fs::read(f1.join(&name)).unwrap(),
            std::fs::read(f2.join(&name)).unwrap(),
            "slice {i} differs between runs"
        );
    }
    assert!(foam_total > 0, "no foam at all");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(f1.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["infill"], "foam");
    assert_eq!(m["infill_params"]["seed"], 7);
    // A density below one seed per coarse cell is refused, naming the minimum.
    let o = slicer(&[
        c,
        "--infill",
        "foam",
        "--foam-cell",
        "3",
        "--foam-density",
        "0.01",
        "-o",
        out.join("bad").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("minimum 0.03704"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn peak_memory_does_not_grow_with_the_number_of_slices() {
    let out = tmp("mem");
    let cube = assets().join("cube20.stl");
    let rss = |layer: &str, name: &str| -> (f64, u64) {
        let dir = out.join(name);
        let o = slicer(&[
            cube.to_str().unwrap(),
            "--layer-height",
            layer,
            "--pixel-size",
            "0.1",
            "-q",
            "-o",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let run: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
        let m: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
        let _ = std::fs::remove_dir_all(&dir);
        (
            run["peak_rss_mb"].as_f64().unwrap(),
            m["slices"].as_u64().unwrap(),
        )
    };
    let (small, n_small) = rss("0.1", "a");
    let (large, n_large) = rss("0.01", "b");
    assert_eq!((n_small, n_large), (200, 2000));
    assert!(
        large <= 1.1 * small,
        "peak RSS {large:.1} MiB for 2000 slices vs {small:.1} MiB for 200"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn foam_islands_without_support_are_removed() {
    let out = tmp("islands");
    let dir = out.join("s");
    let cube = assets().join("cube20.stl");
    let o = slicer(&[
        cube.to_str().unwrap(),
        "--infill",
        "foam",
        "--foam-cell",
        "3",
        "--layer-height",
        "0.2",
        "--pixel-size",
        "0.2",
        "--supersample",
        "2",
        "-q",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    let filtered = m["filtered_percent"].as_f64().unwrap();
    assert!(filtered > 0.0 && filtered < 20.0, "filtered {filtered} %");
    // Every 8-connected region of a slice touches a covered pixel of the slice below.
    let (w, h) = (
        m["width_px"].as_u64().unwrap() as usize,
        m["height_px"].as_u64().unwrap() as usize,
    );
    let load = |i: usize| -> Vec<bool> {
        image::open(dir.join(format!("slice_{i:05}.png")))
            .unwrap()
            .into_luma8()
            .pixels()
            .map(|p| p.0[0] > 0)
            .collect()
    };
    let mut below = load(0);
    for i in 1..m["slices"].as_u64().unwrap() as usize {
        let cur = load(i);
        let mut seen = vec![false; cur.len()];
        for s in 0..cur.len() {
            if !cur[s] || seen[s] {
                continue;
            }
            let (mut stack, mut ok) = (vec![s], false);
            seen[s] = true;
            while let Some(p) = stack.pop() {
                ok |= below[p];
                let (x, y) = ((p % w) as i64, (p / w) as i64);
                for (dx, dy) in [
                    (-1, -1),
                    (0, -1),
                    (1, -1),
                    (-1, 0),
                    (1, 0),
                    (-1, 1),
                    (0, 1),
                    (1, 1),
                ] {
                    let (nx, ny) = (x + dx, y + dy);
                    if nx >= 0 && ny >= 0 && (nx as usize) < w && (ny as usize) < h {
                        let q = ny as usize * w + nx as usize;
                        if cur[q] && !seen[q] {
                            seen[q] = true;
                            stack.push(q);
                        }
                    }
                }
            }
            assert!(ok, "slice {i}: a region floats");
        }
        below = cur;
    }
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn foam_modulus_goes_through_the_table_and_outside_it_is_an_error() {
    let out = tmp("modulus");
    let cube = assets().join("cube20.stl");
    let dir = out.join("s");
    let o = slicer(&[
        cube.to_str().unwrap(),
        "--infill",
        "foam",
        "--foam-modulus",
        "0.05",
        "--foam-cell",
        "3",
        "--layer-height",
        "5",
        "--pixel-size",
        "0.5",
        "-q",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap();
    let want = foam::table::ModulusTable::shipped()
        .density_for(0.05)
        .unwrap() as f64;
    assert!((m["infill_params"]["density_per_mm3"].as_f64().unwrap() - want).abs() < 1e-6 * want);
    assert_eq!(m["infill_params"]["modulus_rel"], 0.05);
    let o = slicer(&[
        cube.to_str().unwrap(),
        "--infill",
        "foam",
        "--foam-modulus",
        "0.001",
        "-o",
        out.join("bad").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("outside the printable range"),
        "{err}"
    );
    assert!(!out.join("bad").exists());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_skin_adds_solid_under_the_surface_and_only_there() {
    let out = tmp("skin");
    let cube = assets().join("cube20.stl");
    let c = cube.to_str().unwrap();
    let args = [
        "--infill",
        "foam",
        "--foam-cell",
        "3",
        "--layer-height",
        "5",
        "--pixel-size",
        "0.25",
        "-q",
    ];
    let run = |dir: &std::path::Path, extra: &[&str]| {
        let mut a = vec![c];
        a.extend(args);
        a.extend(extra);
        a.extend(["-o", dir.to_str().unwrap()]);
        let o = slicer(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (bare, skin, solid) = (out.join("bare"), out.join("skin"), out.join("solid"));
    run(&bare, &[]);
    run(&skin, &["--frame", "skin", "--skin-mm", "0.8"]);
    let o = slicer(&[
        c,
        "--layer-height",
        "5",
        "--pixel-size",
        "0.25",
        "-q",
        "-o",
        solid.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    for i in 0..4 {
        let name = format!("slice_{i:05}.png");
        let load = |d: &std::path::Path| {
            image::open(d.join(&name))
                .unwrap()
                .into_luma8()
                .pixels()
                .map(|p| p.0[0])
                .collect::<Vec<u8>>()
        };
        let (b, s, full) = (load(&bare), load(&skin), load(&solid));
        assert!(
            b.iter().zip(&s).all(|(b, s)| s >= b),
            "slice {i}: the skin removed foam"
        );
        assert!(
            s.iter().zip(&full).all(|(s, f)| s <= f),
            "slice {i}: the skin leaves the part"
        );
        let (sb, ss): (u64, u64) = (
            b.iter().map(|&x| x as u64).sum(),
            s.iter().map(|&x| x as u64).sum(),
        );
        assert!(ss > sb + 1000, "slice {i}: no skin");
    }
    let o = slicer(&[
        c,
        "--infill",
        "foam",
        "--frame",
        "skin",
        "--skin-mm",
        "0",
        "-o",
        out.join("bad").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--skin-mm"));
    let _ = std::fs::remove_dir_all(&out);
}
