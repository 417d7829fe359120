//! Inputs that cannot break a run, and outputs that never destroy: every bad value is a clear
//! error with a non-zero exit and nothing left behind; an interrupted run removes what it
//! staged.

mod common;
use common::*;

use std::path::Path;
use std::process::Command;

/// The names in a directory, sorted.
fn listing(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

/// Runs the slicer on `model` into `dir/s`, expecting a refusal that mentions `says`, with
/// `dir` holding afterwards exactly what it held before.
fn refused(dir: &Path, model: &Path, args: &[&str], says: &str) {
    let before = listing(dir);
    let out = dir.join("s");
    let mut a = vec![model.to_str().unwrap(), "-o", out.to_str().unwrap()];
    a.extend(args);
    let o = slicer(&a);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} ran: {err}");
    assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
    assert!(err.contains(says), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert_eq!(listing(dir), before, "{args:?} left files behind");
}

#[test]
fn values_that_would_exhaust_the_machine_or_print_nothing_are_refused() {
    let dir = tmp("refusals-values");
    let cube = dir.join("cube.stl");
    geom::io::save(&geom::Mesh::cube(10.0), &cube).unwrap();
    let coarse = ["--layer-height", "1", "--pixel-size", "0.25"];
    for d in ["10", "1000"] {
        refused(
            &dir,
            &cube,
            &[&coarse[..], &["--foam-density", d]].concat(),
            "densest the calibration table covers",
        );
    }
    refused(
        &dir,
        &cube,
        &["--layer-height", "1e9"],
        "taller than the part",
    );
    refused(
        &dir,
        &cube,
        &[&coarse[..], &["--skin", "solid", "--drain-mm", "1e9"]].concat(),
        "wider than the part",
    );
    // A 1 µm part (a 1 mm cube read as µm... as 0.001 mm).
    let tiny = dir.join("tiny.stl");
    geom::io::save(&geom::Mesh::cube(0.001), &tiny).unwrap();
    refused(&dir, &tiny, &[], "less than one pixel");
    // A 0.3 mm part, inside out, repaired: it has pixels but no printable foam.
    let mut small = geom::Mesh::cube(0.3);
    small.flip();
    let small_path = dir.join("small.stl");
    geom::io::save(&small, &small_path).unwrap();
    refused(
        &dir,
        &small_path,
        &["--repair", "--skin", "none", "--supports", "none"],
        "none of the part",
    );
}

#[test]
fn an_archive_never_destroys_a_file() {
    let dir = tmp("refusals-archive");
    let model = dir.join("cube.obj");
    geom::io::save(&geom::Mesh::cube(10.0), &model).unwrap();
    let original = std::fs::read(&model).unwrap();
    let quick = ["--infill", "solid", "--layer-height", "2"];
    // The input model itself, with or without --force.
    for force in [&[][..], &["--force"][..]] {
        refused(
            &dir,
            &model,
            &[&quick[..], &["--sl1", model.to_str().unwrap()], force].concat(),
            "is the input model",
        );
        assert_eq!(std::fs::read(&model).unwrap(), original);
    }
    // An existing file, a directory, a place inside the slice directory: refused before any
    // slicing.
    let existing = dir.join("old.sl1");
    std::fs::write(&existing, b"keep me").unwrap();
    refused(
        &dir,
        &model,
        &[&quick[..], &["--sl1", existing.to_str().unwrap()]].concat(),
        "add --force",
    );
    assert_eq!(std::fs::read(&existing).unwrap(), b"keep me");
    refused(
        &dir,
        &model,
        &[&quick[..], &["--sl1", dir.to_str().unwrap()]].concat(),
        "is a directory",
    );
    let inside = dir.join("s").join("a.sl1");
    std::fs::create_dir_all(dir.join("s")).unwrap();
    refused(
        &dir,
        &model,
        &[&quick[..], &["--sl1", inside.to_str().unwrap()]].concat(),
        "lies in the slice directory",
    );
    std::fs::remove_dir_all(dir.join("s")).unwrap();
    // The output directory onto the model.
    let o = slicer(&[
        model.to_str().unwrap(),
        "-o",
        model.to_str().unwrap(),
        "--infill",
        "solid",
    ]);
    assert!(!o.status.success() && String::from_utf8_lossy(&o.stderr).contains("input model"));
    assert_eq!(std::fs::read(&model).unwrap(), original);
    // --force replaces an archive that is not the model.
    let o = slicer(&[
        model.to_str().unwrap(),
        "-q",
        "-o",
        dir.join("s").to_str().unwrap(),
        "--infill",
        "solid",
        "--layer-height",
        "2",
        "--sl1",
        existing.to_str().unwrap(),
        "--force",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert_ne!(std::fs::read(&existing).unwrap(), b"keep me");
}

#[test]
fn an_interrupted_run_leaves_no_partial_file() {
    let dir = tmp("refusals-sigint");
    let out = dir.join("s");
    let sl1 = dir.join("spot.sl1");
    // A run of many seconds: the embedded model at the default 0.05 mm.
    let mut child = Command::new(env!("CARGO_BIN_EXE_slicer"))
        .args([
            assets().join("spot.obj").to_str().unwrap(),
            "-q",
            "-o",
            out.to_str().unwrap(),
            "--sl1",
            sl1.to_str().unwrap(),
            "--layer-height",
            "0.025",
        ])
        .spawn()
        .unwrap();
    // Wait until it has staged its outputs, then interrupt it.
    let t = std::time::Instant::now();
    while !listing(&dir).iter().any(|n| n.contains(".partial")) {
        assert!(t.elapsed().as_secs() < 60, "nothing staged");
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    std::thread::sleep(std::time::Duration::from_millis(300));
    let pid = child.id().to_string();
    assert!(
        Command::new("kill")
            .args(["-INT", &pid])
            .status()
            .unwrap()
            .success()
    );
    let status = child.wait().unwrap();
    assert!(!status.success(), "the run finished before the signal");
    assert_eq!(status.code(), Some(130));
    assert_eq!(listing(&dir), Vec::<String>::new(), "left behind");
}

/// A 3MF package as another tool writes it (hand-written XML after the 3MF core spec): a
/// 10 mm cube object placed twice, once scaled 2× and once moved, and an object the build
/// does not use; the root part named in `_rels/.rels`, not `3D/3dmodel.model`.
fn package(model_xml: &str) -> Vec<u8> {
    use std::io::Write;
    let mut z = zip::ZipWriter::new(std::io::Cursor::new(Vec::new()));
    let o = zip::write::SimpleFileOptions::default();
    let parts = [
        ("[Content_Types].xml", r#"<?xml version="1.0" encoding="UTF-8"?><Types xmlns="http://schemas.openxmlformats.org/package/2006/content-types"><Default Extension="rels" ContentType="application/vnd.openxmlformats-package.relationships+xml"/><Default Extension="model" ContentType="application/vnd.ms-package.3dmanufacturing-3dmodel+xml"/></Types>"#.to_string()),
        ("_rels/.rels", r#"<?xml version="1.0" encoding="UTF-8"?><Relationships xmlns="http://schemas.openxmlformats.org/package/2006/relationships"><Relationship Target="/3D/part.model" Id="r0" Type="http://schemas.microsoft.com/3dmanufacturing/2013/01/3dmodel"/></Relationships>"#.to_string()),
        ("3D/part.model", model_xml.to_string()),
    ];
    for (name, text) in parts {
        z.start_file(name, o).unwrap();
        z.write_all(text.as_bytes()).unwrap();
    }
    z.finish().unwrap().into_inner()
}

fn cube_object(id: u32, s: f64) -> String {
    let v: String = (0..8)
        .map(|i| {
            format!(
                r#"<vertex x="{}" y="{}" z="{}"/>"#,
                (i & 1) as f64 * s,
                ((i >> 1) & 1) as f64 * s,
                ((i >> 2) & 1) as f64 * s
            )
        })
        .collect();
    let t: String = [
        [0, 2, 3],
        [0, 3, 1],
        [4, 5, 7],
        [4, 7, 6],
        [0, 1, 5],
        [0, 5, 4],
        [2, 6, 7],
        [2, 7, 3],
        [0, 4, 6],
        [0, 6, 2],
        [1, 3, 7],
        [1, 7, 5],
    ]
    .iter()
    .map(|[a, b, c]| format!(r#"<triangle v1="{a}" v2="{b}" v3="{c}"/>"#))
    .collect();
    format!(
        r#"<object id="{id}" type="model"><mesh><vertices>{v}</vertices><triangles>{t}</triangles></mesh></object>"#
    )
}

#[test]
fn a_3mf_from_another_tool_slices_to_the_part_it_describes() {
    let dir = tmp("refusals-3mf");
    let xml = format!(
        r#"<?xml version="1.0" encoding="UTF-8"?>
<model unit="millimeter" xmlns="http://schemas.microsoft.com/3dmanufacturing/core/2015/02">
<resources>{}{}</resources>
<build><item objectid="1" transform="2 0 0 0 2 0 0 0 2 0 0 0"/><item objectid="1" transform="1 0 0 0 1 0 0 0 1 30 0 0"/></build>
</model>"#,
        cube_object(1, 10.0),
        cube_object(2, 50.0)
    );
    let path = dir.join("plate.3mf");
    std::fs::write(&path, package(&xml)).unwrap();
    let out = dir.join("s");
    let o = slicer(&[
        path.to_str().unwrap(),
        "-q",
        "-o",
        out.to_str().unwrap(),
        "--infill",
        "solid",
        "--supports",
        "none",
        "--layer-height",
        "0.5",
        "--pixel-size",
        "0.25",
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    // 20³ + 10³ mm³: the scaled copy, the moved copy, and not the unused 50 mm cube.
    let v = m["sliced_volume_mm3"].as_f64().unwrap();
    assert!((v - 9000.0).abs() < 0.005 * 9000.0, "{v}");
    assert!((m["model_volume_mm3"].as_f64().unwrap() - 9000.0).abs() < 1e-6);
    std::fs::remove_dir_all(&out).unwrap();
    // Truncated XML: refused, naming the part, nothing written.
    let cut = &xml[..xml.len() * 2 / 3];
    std::fs::write(&path, package(cut)).unwrap();
    refused(&dir, &path, &["--infill", "solid"], "3D/part.model");
}
