//! The painted field, without a window: painted on a real model, extended into the volume,
//! saved in `foam::field`'s format, loaded back equal, and read by `slicer --foam-field`.

mod common;

use common::{TempDir, repo};
use geom::bvh::MeshBvh;
use std::ffi::OsString;
use std::sync::atomic::AtomicBool;
use viewer::extend::{ExtendOptions, extend};
use viewer::paint::{Brush, Painting};

fn painted_cube() -> (MeshBvh, Painting) {
    let (mesh, _) = geom::validate::load_valid(
        &repo("assets/cube20.stl"),
        &Default::default(),
        &Default::default(),
    )
    .expect("the embedded cube loads");
    let map = viewer::colormap::ColourMap::foam();
    let mut p = Painting::new(&mesh, 0.01, (map.lo, map.hi));
    let top = mesh.bounds().max;
    let brush = Brush {
        radius_mm: 8.0,
        value: 0.15,
        ..Brush::default()
    };
    let hit = p.dab(&mesh.positions, top, &brush);
    assert!(!hit.is_empty(), "the brush met the corner");
    (MeshBvh::new(mesh), p)
}

#[test]
fn the_saved_grid_loads_back_equal_and_the_slicer_reads_it() {
    let dir = TempDir::new("field");
    let (bvh, p) = painted_cube();
    let opts = ExtendOptions {
        spacing_mm: 1.0,
        ..ExtendOptions::default()
    };
    let grid = extend(&bvh, &p.values, &opts, &AtomicBool::new(false)).expect("extends");
    let (lo, hi) = grid.range();
    assert!(
        lo >= 0.01 - 1e-6 && hi <= 0.15 + 1e-6 && hi > 0.02,
        "{lo}–{hi}"
    );
    let header = dir.join("painted.json");
    grid.save(&header).expect("saves");
    let back = foam::field::ModulusGrid::load(&header).expect("loads");
    assert_eq!(back, grid);

    let out = dir.join("slices");
    let argv: Vec<OsString> = [
        repo("assets/cube20.stl").into_os_string(),
        "--quiet".into(),
        "--foam-field".into(),
        header.into_os_string(),
        "--pixel-size".into(),
        "0.5".into(),
        "--layer-height".into(),
        "2".into(),
        "--supersample".into(),
        "1".into(),
        "-o".into(),
        out.clone().into_os_string(),
    ]
    .into();
    common::slicer(&argv).expect("slicer --foam-field accepts the viewer's grid");
    let manifest = std::fs::read_to_string(out.join("manifest.json")).expect("a manifest");
    assert!(manifest.contains("\"infill\": \"foam\""), "{manifest}");
}
