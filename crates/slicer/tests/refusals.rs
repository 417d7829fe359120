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

/// A quick solid run of `model` into `out` with the archive `sl1`, and `extra` flags.
fn solid_with_sl1(model: &Path, out: &Path, sl1: &Path, extra: &[&str]) -> std::process::Output {
    let mut a = vec![
        model.to_str().unwrap(),
        "-q",
        "-o",
        out.to_str().unwrap(),
        "--infill",
        "solid",
        "--layer-height",
        "2",
        "--sl1",
        sl1.to_str().unwrap(),
    ];
    a.extend(extra);
    slicer(&a)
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
    let o = solid_with_sl1(&model, &dir.join("s"), &existing, &["--force"]);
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

/// cube20 with its first vertex's x set to `x` (the welded vertex: the surface stays
/// closed): what the fuzzer's one huge coordinate made of cube20.
fn cube_with_corner_at(dir: &Path, x: f32) -> std::path::PathBuf {
    let mut m = geom::io::load(&assets().join("cube20.stl"), &Default::default()).unwrap();
    let first = m.triangles[0][0] as usize;
    m.positions[first].x = x;
    let p = dir.join(format!("cube_{x:e}.stl"));
    geom::io::save(&m, &p).unwrap();
    p
}

/// A cantilever load case for cube20 with the force `force` and, when given, a material.
fn case(dir: &Path, name: &str, material: &str, load: &str) -> String {
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!(
            r#"{{ "materials": [{material}],
                 "supports": [{{ "name": "wall", "region": {{ "halfspace": {{ "point": [-9.7, 0, 0], "normal": [-1, 0, 0] }} }}, "fix": ["x", "y", "z"] }}],
                 "loads": [{load}] }}"#
        ),
    )
    .unwrap();
    p.to_str().unwrap().to_string()
}

/// Issue 23's panics, aborts and hangs: every size is counted before any work (in f64, which
/// cannot wrap) and refused with what it would need and the option that lowers it.
#[test]
fn sizes_beyond_the_machine_are_refused_before_any_work_saying_what_they_need() {
    let dir = tmp("refusals-sizes");
    let aux = tmp("refusals-sizes-aux");
    let cube = assets().join("cube20.stl");
    let pla = r#"{ "name": "PLA", "E": 1200, "nu": 0.35 }"#;
    let tip = r#"{ "name": "tip", "region": { "box": { "min": [6, -11, 7], "max": [11, 11, 11] } }, "force_N": [0, 0, -40] }"#;
    let loads = case(&aux, "case.json", pla, tip);
    let octet = ["--infill", "octet", "--loads", &loads];
    for (cell, says) in [
        (
            "1e6,1e6",
            "the octet's distance grid would be 1.25e20 items",
        ),
        (
            "1e4,1e4",
            "the octet's distance grid would be 1.25e14 items (about 1 PB)",
        ),
        (
            "0.01,0.02",
            "the octet lattice's cells would be 4.80e10 items",
        ),
    ] {
        refused(
            &dir,
            &cube,
            &[&octet[..], &["--octet-cell", cell]].concat(),
            says,
        );
    }
    // Octahedra too small for a cavity inside 0.4 mm walls, but small enough for the budget.
    refused(
        &dir,
        &cube,
        &[&octet[..], &["--octet-cell", "0.5,1"]].concat(),
        "--octet-cell: the cell width w (mm) must be large enough that its octahedra hold a cavity",
    );
    // One huge coordinate: support planning, then slicing, would hang or ask for petabytes.
    for (x, extra) in [
        (1e19, &[][..]),
        (1e20, &[][..]),
        (1.8e19, &["--supports", "none"][..]),
    ] {
        let m = cube_with_corner_at(&aux, x);
        refused(
            &dir,
            &m,
            extra,
            "refused before any work: a slice's pixels would be",
        );
    }
    refused(
        &dir,
        &cube,
        &["--infill", "tpms", "--loads", &loads, "--tpms-width", "1e9"],
        "--tpms-width) must be at most the part's narrowest side",
    );
    refused(
        &dir,
        &cube,
        &["--infill", "frame", "--frame-sites", "1000000"],
        "the frame's sites would be 1.00e6 items",
    );
    refused(
        &dir,
        &cube,
        &["--layer-height", "1e-4", "--pixel-size", "0.005"],
        "the stack's pixels (slices × pixels) would be 5.87e12 items",
    );
    let _ = std::fs::remove_dir_all(&aux);
}

/// Issue 23's silent wrong answers and misleading messages: each refused, naming the fault.
#[test]
fn inputs_that_would_mislead_are_refused_naming_the_real_fault() {
    let dir = tmp("refusals-mislead");
    let aux = tmp("refusals-mislead-aux");
    let cube = assets().join("cube20.stl");
    let pla = r#"{ "name": "PLA", "E": 1200, "nu": 0.35 }"#;
    let force = |f: &str| {
        format!(
            r#"{{ "name": "tip", "region": {{ "box": {{ "min": [6, -11, 7], "max": [11, 11, 11] }} }}, "force_N": {f} }}"#
        )
    };
    let good = case(&aux, "good.json", pla, &force("[0, 0, -40]"));
    for (name, material, load, says) in [
        ("none.json", pla, String::new(), "loads nothing"),
        ("zero.json", pla, force("[0, 0, 0]"), "loads nothing"),
        ("tiny.json", pla, force("[0, 0, -1e-300]"), "loads nothing"),
        ("huge.json", pla, force("[0, 0, -1e308]"), "at most 1e9 N"),
        (
            "stiff.json",
            r#"{ "name": "PLA", "E": 1e308, "nu": 0.35 }"#,
            force("[0, 0, -40]"),
            "E = 1e308 MPa",
        ),
        (
            "ball.json",
            pla,
            r#"{ "name": "ball", "region": { "sphere": { "center": [10, 0, 10], "radius": -5 } }, "force_N": [0, 0, -1] }"#.into(),
            "the sphere's radius is -5 mm",
        ),
    ] {
        let l = case(&aux, name, material, &load);
        for infill in ["octet", "tpms"] {
            refused(&dir, &cube, &["--infill", infill, "--loads", &l], says);
        }
    }
    let tpms = ["--infill", "tpms", "--loads", &good];
    refused(
        &dir,
        &cube,
        &[&tpms[..], &["--tpms-alpha", "1e-9"]].concat(),
        "the smallest period α (mm, --tpms-alpha) must be at least 4 voxels",
    );
    refused(
        &dir,
        &cube,
        &["--infill", "schwarz-p", "--schwarz-period", "1e-9"],
        "below two pixels",
    );
    refused(
        &dir,
        &cube,
        &["--infill", "schwarz-p", "--schwarz-period", "1e4"],
        "not one period fits",
    );
    refused(
        &dir,
        &cube,
        &["--loads", &good],
        "--infill foam would ignore it",
    );
    // A binary STL longer than its header says, a GLB with bytes past its stated length.
    let mut stl = std::fs::read(&cube).unwrap();
    stl.extend([0u8; 100]);
    let long_stl = aux.join("long.stl");
    std::fs::write(&long_stl, &stl).unwrap();
    refused(&dir, &long_stl, &[], "100 bytes past its last triangle");
    let mut glb = std::fs::read(assets().join("spot.glb")).unwrap();
    glb.extend([0u8; 8]);
    let long_glb = aux.join("long.glb");
    std::fs::write(&long_glb, &glb).unwrap();
    refused(&dir, &long_glb, &[], "bytes past its stated end");
    let _ = std::fs::remove_dir_all(&aux);
}

/// Sets a file's or a directory's modification time to `ago` in the past.
fn age(p: &Path, ago: std::time::Duration) {
    let t = std::time::SystemTime::now() - ago;
    std::fs::File::open(p).unwrap().set_modified(t).unwrap();
}

/// A run killed with SIGKILL cannot remove what it staged: the next run into the same place
/// removes staging whose process is gone and which nothing has touched for a minute, says
/// so, and puts back a previous output a killed commit had moved aside; it leaves a running
/// process's staging alone, and a dead one's that was written just now (a run on another
/// machine sharing the folder looks dead from here).
#[test]
fn the_next_run_removes_what_a_killed_run_staged() {
    let dir = tmp("refusals-stale");
    let model = dir.join("cube.obj");
    geom::io::save(&geom::Mesh::cube(10.0), &model).unwrap();
    // A process that has ended: its pid names the killed run's staging.
    let mut child = Command::new("true").spawn().unwrap();
    let dead = child.id();
    child.wait().unwrap();
    let minutes = std::time::Duration::from_secs(120);
    let stale_dir = dir.join(format!(".s.partial-{dead}"));
    std::fs::create_dir_all(&stale_dir).unwrap();
    std::fs::write(stale_dir.join("slice_00000.png"), b"x").unwrap();
    // The previous output, moved aside by a commit killed before it moved the new one in.
    let backup = dir.join(format!(".s.partial-{dead}.old"));
    std::fs::create_dir_all(&backup).unwrap();
    std::fs::write(backup.join("manifest.json"), b"{}").unwrap();
    let stale_layers = dir.join(format!("cube.sl1.layers.partial-{dead}"));
    std::fs::write(&stale_layers, b"x").unwrap();
    let stale_zip = dir.join(format!("cube.sl1.partial-{dead}"));
    std::fs::write(&stale_zip, b"x").unwrap();
    for p in [&stale_dir, &backup, &stale_layers, &stale_zip] {
        age(p, minutes);
    }
    // A running process's (this test's own), and a dead one's touched just now: kept.
    let live = dir.join(format!(".s.partial-{}", std::process::id()));
    std::fs::create_dir_all(&live).unwrap();
    let fresh = dir.join(format!("cube.sl1.partial-{}", dead + 1_000_000));
    std::fs::write(&fresh, b"x").unwrap();
    let o = solid_with_sl1(&model, &dir.join("s"), &dir.join("cube.sl1"), &[]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{err}");
    for p in [&stale_dir, &backup, &stale_layers, &stale_zip] {
        assert!(!p.exists(), "{} left", p.display());
    }
    for p in [&stale_dir, &stale_layers, &stale_zip] {
        assert!(
            err.contains(&format!("removed {}", p.display())),
            "not said: {err}"
        );
    }
    assert!(
        err.contains(&format!("from {}", backup.display())),
        "not restored: {err}"
    );
    assert!(err.contains(&format!("process {dead}")), "{err}");
    assert!(live.exists(), "a live run's staging was removed");
    assert!(fresh.exists(), "staging written just now was removed");
    std::fs::remove_dir_all(&live).unwrap();
    std::fs::remove_file(&fresh).unwrap();
    assert_eq!(listing(&dir), ["cube.obj", "cube.sl1", "s"]);
}

/// Issue 23: a cancel asked at a seeded random moment (two per method, within the first
/// 2.5 s: its design, the judge's solves, or its slicing) ends the run within a second, as
/// `Interrupted`, with nothing written. The runs are each many seconds long uncancelled, so
/// every cancel lands inside one.
#[test]
fn a_cancel_at_a_random_moment_ends_each_method_within_a_second() {
    use std::sync::atomic::Ordering;
    use std::time::{Duration, Instant};
    let dir = tmp("refusals-cancel");
    let pla = r#"{ "name": "PLA", "E": 1200, "nu": 0.35 }"#;
    let tip = r#"{ "name": "tip", "region": { "box": { "min": [6, -11, 7], "max": [11, 11, 11] } }, "force_N": [0, 0, -40] }"#;
    let loads = case(&dir, "case.json", pla, tip);
    let (cube, spot) = (assets().join("cube20.stl"), assets().join("spot.obj"));
    let jobs: [(&Path, &[&str]); 5] = [
        (&spot, &["--infill", "foam"]),
        (&spot, &["--infill", "schwarz-p"]),
        (
            &cube,
            &[
                "--infill",
                "frame",
                "--frame-sites",
                "60",
                "--material-fraction",
                "0.45",
            ],
        ),
        (&cube, &["--infill", "octet", "--loads", &loads]),
        (&cube, &["--infill", "tpms", "--loads", &loads]),
    ];
    let mut rng = geom::rand::Xorshift64::new(23);
    for &(model, extra) in jobs.iter().flat_map(|j| [j, j]) {
        let out = dir.join("s");
        let mut a = vec![model.to_str().unwrap(), "-q", "-o", out.to_str().unwrap()];
        a.extend(extra);
        let args = slicer::Args::from_args(a).unwrap();
        let control = slicer::Control::default();
        let c = control.clone();
        let job = std::thread::spawn(move || {
            let r = slicer::run_with(&args, &c);
            (r, Instant::now())
        });
        let delay = Duration::from_secs_f64(0.2 + 2.3 * rng.f64());
        std::thread::sleep(delay);
        let asked = Instant::now();
        control.cancel.store(true, Ordering::SeqCst);
        let (r, ended) = job.join().unwrap();
        assert!(
            matches!(r, Err(slicer::SliceError::Interrupted)),
            "{extra:?}: not interrupted after {delay:?}: {:?}",
            r.map(|s| s.output)
        );
        let took = ended.saturating_duration_since(asked);
        assert!(
            took < Duration::from_secs(1),
            "{extra:?}: cancelled after {delay:?}, ended {took:?} later"
        );
        assert!(!out.exists(), "{extra:?} left its output");
    }
}
