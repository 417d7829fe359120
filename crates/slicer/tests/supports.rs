//! Printable by construction: every region of every slice stands on the slice below, a
//! support or the plate; islands of the foam get pillars, not loss; parts that need them get
//! SLA supports inside the stack.

mod common;
use common::*;

use geom::glam::Vec3;
use geom::raster::Regions;
use std::path::{Path, PathBuf};

/// Shared models, when `../shared` is beside the project (a fresh clone may lack it).
fn shared(name: &str) -> Option<PathBuf> {
    let p = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/models/good")
        .join(name);
    p.exists().then_some(p)
}

/// A unit icosphere refined `n` times, scaled to radius r, resting on z = 0.
fn sphere(r: f32, n: usize) -> geom::Mesh {
    let t = (1.0 + 5f32.sqrt()) / 2.0;
    let mut p: Vec<Vec3> = [
        (-1., t, 0.),
        (1., t, 0.),
        (-1., -t, 0.),
        (1., -t, 0.),
        (0., -1., t),
        (0., 1., t),
        (0., -1., -t),
        (0., 1., -t),
        (t, 0., -1.),
        (t, 0., 1.),
        (-t, 0., -1.),
        (-t, 0., 1.),
    ]
    .iter()
    .map(|&(x, y, z)| Vec3::new(x, y, z).normalize())
    .collect();
    let mut f: Vec<[u32; 3]> = vec![
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ];
    for _ in 0..n {
        let mut mid = std::collections::HashMap::new();
        let mut m = |a: u32, b: u32, p: &mut Vec<Vec3>| {
            *mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                p.push(((p[a as usize] + p[b as usize]) * 0.5).normalize());
                p.len() as u32 - 1
            })
        };
        f = f
            .iter()
            .flat_map(|&[a, b, c]| {
                let (ab, bc, ca) = (m(a, b, &mut p), m(b, c, &mut p), m(c, a, &mut p));
                [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
            })
            .collect();
    }
    let lowest = p.iter().map(|v| v.z).fold(f32::INFINITY, f32::min);
    let p = p
        .into_iter()
        .map(|v| v * r - Vec3::new(0.0, 0.0, lowest * r))
        .collect();
    geom::Mesh::new(p, f)
}

/// A 10 mm cube on the plate and another beside it floating 5 mm up: a part with a region
/// that starts in mid-air.
fn floating_cubes() -> geom::Mesh {
    let mut m = geom::Mesh::cube(10.0);
    let mut b = geom::Mesh::cube(10.0);
    for v in &mut b.positions {
        *v += Vec3::new(15.0, 0.0, 5.0);
    }
    m.append(&b);
    m
}

fn save(mesh: &geom::Mesh, dir: &Path, name: &str) -> PathBuf {
    let p = dir.join(name);
    geom::io::save(mesh, &p).unwrap();
    p
}

/// The covered pixels of every slice, bottom first, rows as in the PNG.
fn masks(dir: &Path, m: &slicer::Manifest) -> Vec<Vec<bool>> {
    (0..m.slices)
        .map(|i| {
            let img = image::open(dir.join(format!("slice_{i:05}.png")))
                .unwrap()
                .into_luma8();
            img.pixels().map(|p| p.0[0] > 0).collect()
        })
        .collect()
}

/// Regions of slice i (i ≥ 1) that stand on no covered pixel of slice i − 1, with the z of
/// the slice.
fn unheld(masks: &[Vec<bool>], width: usize) -> Vec<usize> {
    (1..masks.len())
        .filter(|&i| {
            let r = Regions::of(&masks[i], width);
            r.supported(width, &masks[i - 1]).iter().any(|&h| !h)
        })
        .collect()
}

/// Flood fill from the plate, upwards only (stricter than a 3-D flood fill): the solid
/// pixels of each slice reached through the slice below. Returns the pixels left unreached.
fn unreached(masks: &[Vec<bool>], width: usize) -> usize {
    let mut reached = masks[0].clone();
    let mut left = 0;
    for m in &masks[1..] {
        let r = Regions::of(m, width);
        let held = r.supported(width, &reached);
        let mut next = vec![false; m.len()];
        for (&(row, x0, x1), &g) in r.runs.iter().zip(&r.region) {
            for p in row * width + x0..row * width + x1 {
                if held[g] {
                    next[p] = true;
                } else {
                    left += 1;
                }
            }
        }
        reached = next;
    }
    left
}

#[test]
fn a_sphere_on_the_plate_keeps_its_foam_and_stands_on_supports() {
    let dir = tmp("supports-sphere");
    let model = save(&sphere(10.0, 4), &dir, "sphere.stl");
    for skin in ["foam", "none"] {
        let out = dir.join(format!("s-{skin}"));
        let s = run(
            &model,
            &out,
            &[
                "--layer-height",
                "0.2",
                "--pixel-size",
                "0.1",
                "--skin",
                skin,
            ],
        );
        let m = &s.manifest;
        assert!(m.supports.supports >= 4, "{skin}: {:?}", m.supports);
        assert!((m.supports.lift_mm - 5.0).abs() < 1e-9);
        assert_eq!(m.origin_mm[2], -5.0, "the plate lies a lift below the part");
        assert_eq!(m.filtered_percent, 0.0);
        // The foam is kept: the part's share is what the table gives for E/E_s = 0.01 (the
        // skin adds to it), not the empty stack of the bottom-up filter.
        let part = m.sliced_volume_mm3 - m.supports.volume_mm3 - m.islands.pillar_volume_mm3;
        let vf = part / m.model_volume_mm3;
        let want = foam::table::ModulusTable::shipped()
            .volume_fraction_for(0.01)
            .unwrap()
            .unwrap();
        assert!(
            vf > 0.8 * want && vf < 2.0 * want,
            "{skin}: {vf} vs the table's {want}"
        );
        let mk = masks(&out, m);
        assert_eq!(unheld(&mk, m.width_px), Vec::<usize>::new(), "{skin}");
        assert_eq!(unreached(&mk, m.width_px), 0, "{skin}");
    }
}

/// The part's own share of the printed volume (without supports and pillars).
fn part_fraction(m: &slicer::Manifest) -> f64 {
    (m.sliced_volume_mm3 - m.supports.volume_mm3 - m.islands.pillar_volume_mm3) / m.model_volume_mm3
}

/// Every model that fits the SL1, with the defaults at a coarse pixel: the foam the table
/// promises is there (the knight printed 0 % of it when islands were dropped), nothing is
/// dropped, and every region of every final slice stands on the slice below, a support or
/// the plate.
#[test]
fn models_keep_their_foam_and_every_region_of_every_slice_stands_on_what_is_below() {
    let mut models = vec![
        assets().join("spot.obj"),
        assets().join("torus.obj"),
        assets().join("featuretype.stl"),
        assets().join("cube20.stl"),
    ];
    let more = ["knight.obj", "kitten.obj", "elephant.obj", "3holes.obj"];
    models.extend(more.iter().filter_map(|m| shared(m)));
    let want = foam::table::ModulusTable::shipped()
        .volume_fraction_for(0.01)
        .unwrap()
        .unwrap();
    let dir = tmp("supports-held");
    let coarse = ["--layer-height", "0.25", "--pixel-size", "0.125"];
    for (k, model) in models.iter().enumerate() {
        let name = model.file_name().unwrap().to_string_lossy().into_owned();
        let out = dir.join(format!("s{k}"));
        let m = run(model, &out, &coarse).manifest;
        assert!(
            m.filtered_percent < 1.0 && m.islands.dropped_percent == 0.0,
            "{name}"
        );
        let mk = masks(&out, &m);
        let bad = unheld(&mk, m.width_px);
        assert!(
            bad.is_empty(),
            "{name}: slices {:?} hold regions on nothing",
            &bad[..bad.len().min(10)]
        );
        assert_eq!(m.model_islands_needing_supports, 0, "{name}");
        // The foam skin only adds to the foam.
        let vf = part_fraction(&m);
        assert!(
            vf >= 0.98 * want && vf < want + 0.07,
            "{name}: {vf} with its skin, the table's foam {want}"
        );
        let _ = std::fs::remove_dir_all(&out);
        // The foam alone, cut by the surface: what the table says, within a few percent.
        let m = run(model, &out, &[&coarse[..], &["--skin", "none"]].concat()).manifest;
        let vf = part_fraction(&m);
        assert!(
            (vf / want - 1.0).abs() < 0.04,
            "{name}: {vf} vs the table's {want}"
        );
        let _ = std::fs::remove_dir_all(&out);
    }
}

#[test]
fn pillars_keep_the_islands_that_drop_removes() {
    let dir = tmp("supports-pillars");
    let model = shared("knight.obj").unwrap_or(assets().join("spot.obj"));
    let common = ["--layer-height", "0.2", "--pixel-size", "0.1"];
    let drop = run(
        &model,
        &dir.join("drop"),
        &[&common[..], &["--islands", "drop", "--supports", "none"]].concat(),
    );
    let kept = run(
        &model,
        &dir.join("kept"),
        &[&common[..], &["--supports", "none"]].concat(),
    );
    let pillar = run(&model, &dir.join("pillar"), &common);
    let (d, k, p) = (&drop.manifest, &kept.manifest, &pillar.manifest);
    assert!(
        d.filtered_percent > 0.0,
        "drop removes islands: {}",
        d.filtered_percent
    );
    assert_eq!(d.supports.supports, 0);
    for m in [k, p] {
        assert_eq!(m.filtered_percent, 0.0);
        assert!(
            m.islands.pillars > 0 && m.islands.pillar_volume_mm3 > 0.0,
            "{:?}",
            m.islands
        );
    }
    // Without supports the same part keeps more than drop does: the islands and what stands
    // on them.
    assert!(k.sliced_volume_mm3 > d.sliced_volume_mm3);
    // With supports, every solid pixel is reached from the plate: each formerly dropped
    // island is connected to the structure below.
    let mk = masks(&dir.join("pillar"), p);
    assert_eq!(unreached(&mk, p.width_px), 0);
}

#[test]
fn without_supports_the_regions_in_mid_air_are_named() {
    let dir = tmp("supports-none");
    let model = save(&floating_cubes(), &dir, "cubes.stl");
    let out = dir.join("s");
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_slicer"))
        .args([
            model.to_str().unwrap(),
            "--infill",
            "solid",
            "--layer-height",
            "0.5",
            "--pixel-size",
            "0.25",
            "--supports",
            "none",
            "-o",
            out.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("start in mid-air") && err.contains("z = 5.25"),
        "{err}"
    );
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(m["supports"]["supports"], 0);
    assert_eq!(m["supports"]["lift_mm"], 0.0);
    assert_eq!(m["model_islands_needing_supports"], 1);
    let r = &m["regions_starting_in_mid_air"][0];
    assert!((r["at_mm"][0].as_f64().unwrap() - 20.0).abs() < 5.0, "{r}");
    assert!((r["area_mm2"].as_f64().unwrap() - 100.0).abs() < 5.0, "{r}");

    // With supports (the default), the floating cube stands on pillars from the pad.
    let out = dir.join("auto");
    let s = run(
        &model,
        &out,
        &[
            "--infill",
            "solid",
            "--layer-height",
            "0.5",
            "--pixel-size",
            "0.25",
        ],
    );
    let m = &s.manifest;
    assert!(m.supports.supports >= 4, "{:?}", m.supports);
    assert_eq!(m.model_islands_needing_supports, 0);
    let mk = masks(&out, m);
    assert!(unheld(&mk, m.width_px).is_empty());
    // The part sliced is the part: its volume comes back exactly beside the supports'.
    let part = m.sliced_volume_mm3 - m.supports.volume_mm3;
    assert!((part - 2000.0).abs() < 0.01 * 2000.0, "{part}");
}

#[test]
fn a_part_that_needs_no_supports_gets_none() {
    let dir = tmp("supports-cube");
    let model = save(&geom::Mesh::cube(20.0), &dir, "cube.stl");
    let s = run(
        &model,
        &dir.join("s"),
        &[
            "--infill",
            "solid",
            "--layer-height",
            "0.5",
            "--pixel-size",
            "0.25",
        ],
    );
    let m = &s.manifest;
    assert_eq!(m.supports.supports, 0);
    assert_eq!(m.supports.needed_because, None);
    assert_eq!(m.origin_mm[2], 0.0);
}

#[test]
fn a_large_part_is_sliced_unless_a_printer_is_named() {
    let dir = tmp("supports-bed");
    let mut big = geom::Mesh::cube(10.0);
    big.scale(10.0); // 100 mm: larger than an SL1
    let model = save(&big, &dir, "big.stl");
    let out = dir.join("s");
    let args = [
        "--infill",
        "solid",
        "--layer-height",
        "20",
        "--pixel-size",
        "2",
    ];
    run(&model, &out, &args);
    let a = slicer::Args::from_args(
        [
            model.to_str().unwrap(),
            "-q",
            "-o",
            dir.join("t").to_str().unwrap(),
            "--bed-mm",
            "120,68,150",
        ]
        .into_iter()
        .chain(args),
    )
    .unwrap();
    let e = slicer::run(&a).unwrap_err().to_string();
    assert!(
        e.contains("larger than the bed") && e.contains("no quarter turn fits"),
        "{e}"
    );
    assert!(!dir.join("t").exists());
}

/// An SL1 of a part on supports: the printer prints exactly these layers, so the supports are
/// in them, and the layers are stored in order though they are built from the top down.
#[test]
fn an_sl1_carries_the_supports_in_layer_order() {
    let dir = tmp("supports-sl1");
    let model = save(&floating_cubes(), &dir, "cubes.stl");
    let sl1 = dir.join("cubes.sl1");
    let s = run(
        &model,
        &dir.join("s"),
        &[
            "--infill",
            "solid",
            "--layer-height",
            "1",
            "--sl1",
            sl1.to_str().unwrap(),
        ],
    );
    let m = &s.manifest;
    assert!(m.supports.supports > 0);
    let mut z = zip::ZipArchive::new(std::fs::File::open(&sl1).unwrap()).unwrap();
    let layers: Vec<String> = (0..z.len())
        .map(|i| z.by_index(i).unwrap().name().to_string())
        .filter(|n| n.starts_with("cubes") && n.ends_with(".png"))
        .collect();
    let want: Vec<String> = (0..m.slices).map(|i| format!("cubes{i:05}.png")).collect();
    assert_eq!(layers, want);
    // The first layers are the pad: exposed, though the part starts 5 mm up.
    let mut png = Vec::new();
    use std::io::Read;
    z.by_name("cubes00000.png")
        .unwrap()
        .read_to_end(&mut png)
        .unwrap();
    let img = image::load_from_memory(&png).unwrap().into_luma8();
    assert!(img.pixels().any(|p| p.0[0] > 0));
    let left: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .filter(|n| n.to_string_lossy().contains("partial"))
        .collect();
    assert!(left.is_empty(), "{left:?}");
}
