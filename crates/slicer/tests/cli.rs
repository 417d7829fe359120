//! The slicer end to end: areas against exact sections, refusals, determinism.

mod common;
use common::*;

use geom::bvh::MeshBvh;
use std::path::{Path, PathBuf};

/// Slices the embedded 20 mm cube with these options into `<a fresh temp dir>/s`.
fn slice_cube(name: &str, args: &[&str]) -> (PathBuf, PathBuf, std::process::Output) {
    let out = tmp(name);
    let dir = out.join("s");
    let cube = assets().join("cube20.stl");
    let mut all = vec![cube.to_str().unwrap()];
    all.extend(args);
    all.extend(["-o", dir.to_str().unwrap()]);
    let o = slicer(&all);
    (out, dir, o)
}

#[test]
fn slice_areas_match_exact_sections() {
    for model in ["spot.obj", "torus.obj", "cube20.stl", "featuretype.stl"] {
        let out = tmp(&format!("area-{model}"));
        let dir = out.join("s");
        let path = assets().join(model);
        let args = slicer::Args::from_args([
            "--supports",
            "none",
            path.to_str().unwrap(),
            "--infill",
            "solid",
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
    let out = tmp("cli-det");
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
        runs.push(files(&dir));
    }
    // 30 slices, 3 more under them for the supports' 5 mm lift, and the manifest.
    assert_eq!(runs[0].len(), 34);
    assert!(runs[0] == runs[1], "two runs differ");
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn broken_meshes_are_refused_with_their_fault_and_no_slices() {
    let out = tmp("cli-broken");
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
    let out = tmp("cli-bad");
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
        (
            vec![spot, "--foam-modulus", "NaN", "-o", d],
            "--foam-modulus must be a positive",
        ),
        (
            vec![spot, "--foam-crust", "-0.1", "-o", d],
            "--foam-crust must be a positive",
        ),
        (
            vec![spot, "--pixel-size", "0.0001", "-o", d],
            "at least 0.001",
        ),
        (
            vec![
                spot,
                "--foam-density",
                "0.1",
                "--foam-crust",
                "0.1",
                "-o",
                d,
            ],
            "cannot be used with",
        ),
        (vec![spot, "--bed-mm", "10,10", "-o", d], "three numbers"),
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
    let out = tmp("cli-replace");
    let dir = out.join("s");
    let spot = assets().join("spot.obj");
    let d = dir.to_str().unwrap();
    for lh in ["5", "10"] {
        let o = slicer(&[
            "--supports",
            "none",
            spot.to_str().unwrap(),
            "--layer-height",
            lh,
            "-q",
            "-o",
            d,
        ]);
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
    let out = tmp("cli-foam");
    let cube = assets().join("cube20.stl");
    let c = cube.to_str().unwrap();
    let common = [
        "--layer-height",
        "4",
        "--pixel-size",
        "0.2",
        "-q",
        "--supports",
        "none",
    ];
    let run = |dir: &str, extra: &[&str]| {
        let mut a = vec![c];
        a.extend(common);
        a.extend(extra);
        a.extend(["-o", dir]);
        let o = slicer(&a);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    };
    let (solid, f1, f2) = (out.join("solid"), out.join("f1"), out.join("f2"));
    run(solid.to_str().unwrap(), &["--infill", "solid"]);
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
        "--supports",
        "none",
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
    let out = tmp("cli-mem");
    let cube = assets().join("cube20.stl");
    let rss = |layer: &str, name: &str| -> (f64, u64) {
        let dir = out.join(name);
        let o = slicer(&[
            "--supports",
            "none",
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
    // A plain cube: its only downward face rests on the plate, so nothing anchors an island.
    let out = tmp("cli-islands");
    let dir = out.join("s");
    let cube = out.join("cube.stl");
    geom::io::save(&geom::Mesh::cube(20.0), &cube).unwrap();
    let o = slicer(&[
        cube.to_str().unwrap(),
        "--supports",
        "none",
        "--islands",
        "drop",
        "--infill",
        "foam",
        "--foam-cell",
        "3",
        "--foam-radius",
        "0.25",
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
    let out = tmp("cli-modulus");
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
    assert_eq!(m["infill_params"]["modulus_rel"]["constant"], 0.05);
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
    let out = tmp("cli-skin");
    let cube = assets().join("cube20.stl");
    let c = cube.to_str().unwrap();
    let args = [
        "--infill",
        "foam",
        "--foam-cell",
        "3",
        "--foam-radius",
        "0.25",
        "--layer-height",
        "5",
        "--pixel-size",
        "0.25",
        "-q",
        "--supports",
        "none",
        // Pillars would differ between the two skins: compare the foam itself.
        "--islands",
        "drop",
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
    run(&bare, &["--skin", "none"]);
    run(&skin, &["--skin", "solid", "--skin-mm", "0.8"]);
    let o = slicer(&[
        "--supports",
        "none",
        c,
        "--infill",
        "solid",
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
        "--supports",
        "none",
        c,
        "--infill",
        "foam",
        "--skin",
        "solid",
        "--skin-mm",
        "0",
        "-o",
        out.join("bad").to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--skin-mm"));
    let _ = std::fs::remove_dir_all(&out);
}

fn manifest(dir: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(dir.join("manifest.json")).unwrap()).unwrap()
}

/// `slicer MODEL` alone: a foam of E/E_s = 0.01 from the table, held by its foam skin.
#[test]
fn the_default_is_a_light_foam_with_its_skin() {
    let cube = assets().join("cube20.stl");
    let (out, dir, o) = slice_cube(
        "default",
        &["--layer-height", "1", "--pixel-size", "0.1", "-q"],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = manifest(&dir);
    assert_eq!(m["infill"], "foam");
    assert_eq!(m["infill_params"]["skin"], "foam");
    assert_eq!(m["infill_params"]["modulus_rel"]["constant"], 0.01);
    let fraction =
        m["sliced_volume_mm3"].as_f64().unwrap() / m["model_volume_mm3"].as_f64().unwrap();
    assert!(
        (0.03..0.4).contains(&fraction),
        "volume fraction {fraction}"
    );
    // The foam skin adds material at the surface: the same foam without it is lighter.
    let bare = out.join("bare");
    let o = slicer(&[
        cube.to_str().unwrap(),
        "--layer-height",
        "1",
        "--pixel-size",
        "0.1",
        "--skin",
        "none",
        "-q",
        "-o",
        bare.to_str().unwrap(),
    ]);
    assert!(o.status.success());
    let b = manifest(&bare)["sliced_volume_mm3"].as_f64().unwrap();
    assert!(
        m["sliced_volume_mm3"].as_f64().unwrap() > 1.05 * b,
        "the foam skin adds nothing"
    );
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn a_model_larger_than_the_bed_is_refused() {
    let cube = assets().join("cube20.stl");
    let (out, dir, o) = slice_cube("bed", &["--supports", "none", "--bed-mm", "50,15,50"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("larger than the bed"),
        "{err}"
    );
    assert!(!dir.exists());
    // Turned by 90° about z it still does not fit 15 mm; a bed that fits takes it.
    let o = slicer(&[
        "--supports",
        "none",
        cube.to_str().unwrap(),
        "--bed-mm",
        "0,15,50",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("--bed-mm"));
    let o = slicer(&[
        "--supports",
        "none",
        cube.to_str().unwrap(),
        "--infill",
        "solid",
        "--rotate",
        "0,0,45",
        "--bed-mm",
        "30,30,30",
        "--layer-height",
        "5",
        "-q",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    // Rotated 45° about z, the 20 mm cube's footprint is 20√2 wide.
    let w = manifest(&dir)["width_px"].as_u64().unwrap() as f64 * 0.05;
    assert!((w - 20.0 * 2f64.sqrt()).abs() < 0.5, "rotated width {w}");
    let _ = std::fs::remove_dir_all(&out);
}

/// The SL1 archive: the printer's files, 1440×2560 slices with the part centred, the same
/// bytes twice.
#[test]
fn an_sl1_archive_is_complete_and_byte_deterministic() {
    let out = tmp("cli-sl1");
    let cube = assets().join("cube20.stl");
    let mut bytes = Vec::new();
    for k in 0..2 {
        let (dir, sl1) = (out.join(format!("s{k}")), out.join(format!("cube{k}.sl1")));
        let o = slicer(&[
            "--supports",
            "none",
            cube.to_str().unwrap(),
            "--infill",
            "solid",
            "--layer-height",
            "4",
            "--sl1",
            sl1.to_str().unwrap(),
            "-q",
            "-o",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        bytes.push(std::fs::read(&sl1).unwrap());
        assert!(!out.join(format!("cube{k}.sl1.partial")).exists());
    }
    assert!(bytes[0] == bytes[1], "two archives differ");
    let mut zip = zip::ZipArchive::new(std::io::Cursor::new(&bytes[0])).unwrap();
    let names: Vec<String> = zip.file_names().map(String::from).collect();
    for want in [
        "config.ini",
        "prusaslicer.ini",
        "thumbnail/thumbnail400x400.png",
        "thumbnail/thumbnail800x480.png",
        "cube2000000.png",
        "cube2000004.png",
    ] {
        assert!(
            names.iter().any(|n| n == want),
            "{want} missing from {names:?}"
        );
    }
    assert_eq!(
        names
            .iter()
            .filter(|n| n.starts_with("cube20") && n.ends_with(".png"))
            .count(),
        5
    );
    let mut ini = String::new();
    std::io::Read::read_to_string(&mut zip.by_name("config.ini").unwrap(), &mut ini).unwrap();
    assert!(
        ini.contains("layerHeight = 4")
            && ini.contains("printerModel = SL1")
            && ini.contains("numFast = 5"),
        "{ini}"
    );
    let mut png = Vec::new();
    std::io::Read::read_to_end(&mut zip.by_name("cube2000002.png").unwrap(), &mut png).unwrap();
    let img = image::load_from_memory(&png).unwrap().into_luma8();
    assert_eq!((img.width(), img.height()), (1440, 2560));
    // The 20 mm square sits in the middle: its area, and its centre at the display's.
    let (mut area, mut cx, mut cy) = (0.0, 0.0, 0.0);
    for (x, y, p) in img.enumerate_pixels() {
        let g = p.0[0] as f64 / 255.0;
        area += g;
        cx += g * x as f64;
        cy += g * y as f64;
    }
    // The SL1's pixel is 0.04725 mm (120.96 × 68.04 mm over 2560 × 1440; the firmware's
    // pixel_size_nm = 47250); this test used to expect the wrong 0.046875.
    let px = 0.04725f64;
    let mesh = geom::io::load(&cube, &Default::default()).unwrap();
    let exact = MeshBvh::new(mesh.clone())
        .section(mesh.bounds().min.z as f64 + 10.0)
        .area();
    assert!(
        (area * px * px - exact).abs() < 0.01 * exact,
        "area {} vs {exact}",
        area * px * px
    );
    assert!((cx / area - 720.0).abs() < 2.0 && (cy / area - 1280.0).abs() < 2.0);
    // The archive's grid is fixed: a pixel size of one's own is refused.
    let o = slicer(&[
        "--supports",
        "none",
        cube.to_str().unwrap(),
        "--sl1",
        out.join("x.sl1").to_str().unwrap(),
        "--pixel-size",
        "0.1",
        "-o",
        out.join("x").to_str().unwrap(),
    ]);
    assert!(!o.status.success());
    let _ = std::fs::remove_dir_all(&out);
}

#[test]
fn svg_contours_enclose_the_slice_area() {
    let cube = assets().join("cube20.stl");
    let (out, dir, o) = slice_cube(
        "svg",
        &[
            "--supports",
            "none",
            "--infill",
            "solid",
            "--layer-height",
            "5",
            "--pixel-size",
            "0.1",
            "--svg",
            "-q",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let svg = std::fs::read_to_string(dir.join("slice_00001.svg")).unwrap();
    // Shoelace area of the path's polylines.
    let d = &svg[svg.find(" d=\"").unwrap() + 4..];
    let d = &d[..d.find('"').unwrap()];
    let mut area = 0.0;
    let (mut lo, mut hi) = ((f64::MAX, f64::MAX), (f64::MIN, f64::MIN));
    for poly in d.split('Z').filter(|p| !p.trim().is_empty()) {
        let pts: Vec<(f64, f64)> = poly
            .split(['M', 'L'])
            .filter(|p| !p.trim().is_empty())
            .map(|p| {
                let v: Vec<f64> = p.split_whitespace().map(|x| x.parse().unwrap()).collect();
                (v[0], v[1])
            })
            .collect();
        for &(x, y) in &pts {
            lo = (lo.0.min(x), lo.1.min(y));
            hi = (hi.0.max(x), hi.1.max(y));
        }
        area += pts
            .windows(2)
            .map(|w| w[0].0 * w[1].1 - w[1].0 * w[0].1)
            .sum::<f64>()
            / 2.0;
    }
    let mesh = geom::io::load(&cube, &Default::default()).unwrap();
    let exact = MeshBvh::new(mesh.clone())
        .section(mesh.bounds().min.z as f64 + 7.5)
        .area();
    assert!(
        (area.abs() - exact).abs() < 0.01 * exact,
        "contour area {area} vs {exact}"
    );
    // In model millimetres, y up: the contour is the cube's own box (±10 mm, centred), and
    // counter-clockwise around the material, as y up makes it.
    let b = mesh.bounds();
    for (got, want) in [
        (lo.0, b.min.x),
        (lo.1, b.min.y),
        (hi.0, b.max.x),
        (hi.1, b.max.y),
    ] {
        assert!(
            (got - want as f64).abs() <= 0.1,
            "contour box {lo:?}..{hi:?} vs {b:?}"
        );
    }
    assert!(area > 0.0, "counter-clockwise in y-up coordinates: {area}");
    // Numbers to a sample's precision, no float noise.
    assert!(
        !svg.contains("00000") && !svg.contains("99999"),
        "{}",
        &svg[..200]
    );
    assert!(svg.contains("scale(1,-1)"));
    let _ = std::fs::remove_dir_all(&out);
}

/// Graded foams: a grid file stiff on one side and light on the other puts more material on
/// the stiff side (islands dropped, so each side holds only its graded foam, not pillars); the crust rule puts more under the surface than in the core; values
/// outside the table are refused before any slice is written.
#[test]
fn graded_foams_follow_their_modulus_field() {
    let out = tmp("cli-graded");
    let cube = assets().join("cube20.stl");
    let c = cube.to_str().unwrap();
    let b = geom::io::load(&cube, &Default::default()).unwrap().bounds();
    let (lo, hi) = foam::table::ModulusTable::shipped().range();
    let (soft, stiff) = (lo.max(0.01) * 1.01, (0.2f64).min(hi));
    let field = |name: &str, a: f64, z: f64| {
        let g = foam::field::ModulusGrid {
            dims: [2, 1, 1],
            origin: b.min,
            spacing: geom::glam::Vec3::new(b.size().x / 2.0, b.size().y, b.size().z),
            values: vec![a as f32, z as f32],
        };
        let p = out.join(name);
        g.save(&p).unwrap();
        p
    };
    let grid = field("e.json", soft, stiff);
    let dir = out.join("g");
    let o = slicer(&[
        "--supports",
        "none",
        "--islands",
        "drop",
        c,
        "--foam-field",
        grid.to_str().unwrap(),
        "--skin",
        "none",
        "--layer-height",
        "2",
        "--pixel-size",
        "0.1",
        "-q",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m = manifest(&dir);
    assert_eq!(m["infill_params"]["graded"], true);
    let (w, mut left, mut right) = (m["width_px"].as_u64().unwrap() as usize, 0.0, 0.0);
    for i in 2..8 {
        let img = image::open(dir.join(format!("slice_{i:05}.png")))
            .unwrap()
            .into_luma8();
        for (x, _, p) in img.enumerate_pixels() {
            let g = p.0[0] as f64;
            if (x as usize) < w / 2 {
                left += g
            } else {
                right += g
            }
        }
    }
    assert!(
        right > 2.0 * left,
        "stiff side {right} vs light side {left}"
    );
    // Crust rule: the outer 3 mm ring of a mid slice against its core.
    let crust = out.join("c");
    let o = slicer(&[
        "--supports",
        "none",
        "--islands",
        "drop",
        c,
        "--foam-crust",
        &stiff.to_string(),
        "--foam-modulus",
        &soft.to_string(),
        "--foam-crust-mm",
        "3",
        "--skin",
        "none",
        "--layer-height",
        "2",
        "--pixel-size",
        "0.1",
        "-q",
        "-o",
        crust.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = image::open(crust.join("slice_00005.png"))
        .unwrap()
        .into_luma8();
    let (mut ring, mut nring, mut core, mut ncore) = (0.0, 0.0, 0.0, 0.0);
    for (x, y, p) in img.enumerate_pixels() {
        // Pixel centres in mm from the part's corner (the image has a 2-pixel margin).
        let (u, v) = ((x as f64 + 0.5 - 2.0) * 0.1, (y as f64 + 0.5 - 2.0) * 0.1);
        if !(0.0..20.0).contains(&u) || !(0.0..20.0).contains(&v) {
            continue;
        }
        let d = u.min(v).min(20.0 - u).min(20.0 - v);
        let g = p.0[0] as f64;
        if d < 2.0 {
            ring += g;
            nring += 1.0
        } else if d > 4.0 {
            core += g;
            ncore += 1.0
        }
    }
    assert!(
        ring / nring > 1.5 * core / ncore,
        "crust {} vs core {}",
        ring / nring,
        core / ncore
    );
    // Out of range, and broken files: refused, nothing written.
    let bad = field("bad.json", soft, 10.0);
    let d = out.join("bad");
    let o = slicer(&[
        "--supports",
        "none",
        "--islands",
        "drop",
        c,
        "--foam-field",
        bad.to_str().unwrap(),
        "-o",
        d.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("outside the printable range"),
        "{err}"
    );
    std::fs::write(out.join("bad.f32"), [0u8; 5]).unwrap();
    let o = slicer(&[
        "--supports",
        "none",
        "--islands",
        "drop",
        c,
        "--foam-field",
        bad.to_str().unwrap(),
        "-o",
        d.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("bad.json") && err.contains("need 8"),
        "{err}"
    );
    let o = slicer(&[
        "--supports",
        "none",
        "--islands",
        "drop",
        c,
        "--foam-field",
        out.join("none.json").to_str().unwrap(),
        "-o",
        d.to_str().unwrap(),
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("none.json"));
    assert!(!d.exists());
    let _ = std::fs::remove_dir_all(&out);
}

/// A part that starts in mid-air (a second cube above the first) keeps all of its solid and
/// is reported as needing supports.
#[test]
fn model_islands_are_kept_and_reported() {
    let out = tmp("cli-overhang");
    let mut m = geom::Mesh::cube(10.0);
    let mut top = geom::Mesh::cube(10.0);
    for p in &mut top.positions {
        p.z += 15.0;
        p.x += 3.0;
    }
    m.append(&top);
    let path = out.join("two.stl");
    geom::io::save(&m, &path).unwrap();
    let dir = out.join("s");
    let o = slicer(&[
        "--supports",
        "none",
        path.to_str().unwrap(),
        "--infill",
        "solid",
        "--layer-height",
        "1",
        "--pixel-size",
        "0.1",
        "-o",
        dir.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(String::from_utf8_lossy(&o.stderr).contains("start in mid-air"));
    let man = manifest(&dir);
    assert_eq!(man["model_islands_needing_supports"], 1);
    let v = man["sliced_volume_mm3"].as_f64().unwrap();
    assert!((v - 2000.0).abs() < 20.0, "sliced {v} mm³ of 2000");
    let _ = std::fs::remove_dir_all(&out);
}

/// `--gpu` counts the foam's samples on the GPU (lavapipe in CI): the same slices but for
/// float rounding at beam boundaries.
#[test]
fn gpu_and_cpu_slices_agree() {
    let out = tmp("cli-gpu");
    let cube = assets().join("cube20.stl");
    let mut vols = Vec::new();
    for (k, dev) in ["--cpu", "--gpu", "--gpu"].into_iter().enumerate() {
        let dir = out.join(format!("{k}"));
        let o = slicer(&[
            cube.to_str().unwrap(),
            dev,
            "--layer-height",
            "2",
            "--pixel-size",
            "0.1",
            "-q",
            "-o",
            dir.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        vols.push(manifest(&dir)["sliced_volume_mm3"].as_f64().unwrap());
        let run: serde_json::Value =
            serde_json::from_slice(&std::fs::read(dir.join("run.json")).unwrap()).unwrap();
        if dev == "--gpu" && std::env::var_os("REQUIRE_GPU").is_some_and(|v| v != "0") {
            assert!(
                run["gpu"].is_string(),
                "REQUIRE_GPU is set but the slicer ran without one"
            );
        }
    }
    // The GPU path on its own is byte-deterministic.
    for i in 0..10 {
        let name = format!("slice_{i:05}.png");
        assert_eq!(
            std::fs::read(out.join("1").join(&name)).unwrap(),
            std::fs::read(out.join("2").join(&name)).unwrap(),
            "{name} differs between two GPU runs"
        );
    }
    assert!(
        (vols[0] - vols[1]).abs() <= 1e-4 * vols[0],
        "CPU {} vs GPU {} mm³",
        vols[0],
        vols[1]
    );
    let _ = std::fs::remove_dir_all(&out);
}
