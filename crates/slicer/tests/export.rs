//! `--export-mesh`: the printed part as a watertight mesh that loads back, holds the slice
//! stack's volume, is byte-deterministic, and is refused before any work when too large.

mod common;
use common::*;

use std::path::Path;

/// Slices and exports in one run; returns the stack's part volume and the mesh as loaded
/// back (validated: closed, manifold, outward).
fn both(model: &Path, dir: &Path, mesh: &str, args: &[&str]) -> (f64, geom::Mesh) {
    std::fs::create_dir_all(dir).unwrap();
    let out = dir.join("s");
    let m = dir.join(mesh);
    let mut a = vec![
        model.to_str().unwrap(),
        "-q",
        "--supports",
        "none",
        "-o",
        out.to_str().unwrap(),
        "--export-mesh",
        m.to_str().unwrap(),
    ];
    a.extend(args);
    let o = slicer(&a);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let man: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    let part = man["sliced_volume_mm3"].as_f64().unwrap()
        - man["islands"]["pillar_volume_mm3"].as_f64().unwrap();
    let (mesh, _) =
        geom::validate::load_valid(&m, &Default::default(), &Default::default()).unwrap();
    (part, mesh)
}

#[test]
fn the_mesh_is_watertight_and_holds_the_stacks_volume() {
    let dir = tmp("export-volume");
    // Solid: the embedded model.
    let (v, mesh) = both(
        &assets().join("spot.obj"),
        &dir.join("a"),
        "spot.stl",
        &[
            "--infill",
            "solid",
            "--layer-height",
            "0.2",
            "--pixel-size",
            "0.2",
            "--mesh-voxel",
            "0.2",
        ],
    );
    assert!(
        (mesh.signed_volume() / v - 1.0).abs() < 0.01,
        "solid: {} vs {v}",
        mesh.signed_volume()
    );
    // A Field infill: Schwarz P in a cube of whole periods.
    let cube = dir.join("cube.stl");
    geom::io::save(&geom::Mesh::cube(20.0), &cube).unwrap();
    let (v, mesh) = both(
        &cube,
        &dir.join("b"),
        "p.3mf",
        &[
            "--infill",
            "schwarz-p",
            "--schwarz-period",
            "5",
            "--layer-height",
            "0.2",
            "--pixel-size",
            "0.2",
            "--mesh-voxel",
            "0.2",
        ],
    );
    assert!(
        (mesh.signed_volume() / v - 1.0).abs() < 0.01,
        "schwarz-p: {} vs {v}",
        mesh.signed_volume()
    );
    // Foam, coarse: 1 mm beams at 0.1 mm voxels, its skin included.
    let small = dir.join("small.stl");
    geom::io::save(&geom::Mesh::cube(10.0), &small).unwrap();
    let (v, mesh) = both(
        &small,
        &dir.join("c"),
        "f.obj",
        &[
            "--foam-radius",
            "0.5",
            "--foam-cell",
            "5",
            "--layer-height",
            "0.1",
            "--pixel-size",
            "0.1",
            "--mesh-voxel",
            "0.1",
        ],
    );
    assert!(
        (mesh.signed_volume() / v - 1.0).abs() < 0.01,
        "foam: {} vs {v}",
        mesh.signed_volume()
    );
}

#[test]
fn stl_and_3mf_bytes_are_deterministic() {
    let dir = tmp("export-bytes");
    for ext in ["stl", "3mf"] {
        let mut runs = Vec::new();
        for k in 0..2 {
            let m = dir.join(format!("m{k}.{ext}"));
            let o = slicer(&[
                assets().join("torus.obj").to_str().unwrap(),
                "-q",
                "--infill",
                "schwarz-p",
                "--layer-height",
                "0.5",
                "--pixel-size",
                "0.25",
                "--export-mesh",
                m.to_str().unwrap(),
                "--no-slices",
            ]);
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            runs.push(std::fs::read(&m).unwrap());
        }
        assert!(runs[0] == runs[1], "{ext} differs between runs");
    }
    // --no-slices wrote no stack.
    assert!(!Path::new("torus-slices").exists());
}

#[test]
fn a_mesh_too_large_or_of_an_unknown_kind_is_refused_before_any_work() {
    let dir = tmp("export-refused");
    let out = dir.join("s");
    let mesh = dir.join("big.stl");
    let spot = assets().join("spot.obj");
    let o = slicer(&[
        spot.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--export-mesh",
        mesh.to_str().unwrap(),
        "--max-triangles",
        "1000",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("--max-triangles 1000"),
        "{err}"
    );
    assert!(!out.exists() && !mesh.exists(), "something was written");
    let o = slicer(&[
        spot.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--export-mesh",
        dir.join("part.ply").to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("unknown mesh extension"),
        "{err}"
    );
    assert_eq!(
        std::fs::read_dir(&dir).unwrap().count(),
        0,
        "something was written"
    );
}
