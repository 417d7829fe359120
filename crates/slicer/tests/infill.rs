//! The infill interface: solid and foam give the bytes they gave before it, and any
//! `geom::Field` is an infill whose slices hold its exact intersection with the part, the
//! same bytes on the GPU as on the CPU.

mod common;
use common::*;

use geom::field::Field;
use std::path::Path;

/// FNV-1a over the slice PNGs in order: a fingerprint of the stack's bytes.
fn stack_hash(dir: &Path, slices: usize) -> u64 {
    let mut h = 0xcbf29ce484222325u64;
    for i in 0..slices {
        for b in std::fs::read(dir.join(format!("slice_{i:05}.png"))).unwrap() {
            h = (h ^ b as u64).wrapping_mul(0x100000001b3);
        }
    }
    h
}

/// The stacks written by the slicer before the infill interface (commit 718257b, whose
/// SHA-256 of the same PNGs matched this tree's before these fingerprints were taken):
/// `--layer-height 0.5 --pixel-size 0.2`, supports as the default gives them. The foam's
/// were taken again when samples within f32 rounding of a beam's boundary came to be decided
/// in f64 (issue 23: the GPU's bytes equal the CPU's): 3, 3 and 2 pixels of spot, the torus
/// and featuretype changed by one sample each. All eight were taken again when what holds a
/// layer came to be decided from each layer's own print (issue 24, so that shards can decide
/// it from summaries): a region a passing support used to hold now gets its own column (the
/// cube's supports 64 → 65, 6 of its 50 slices differ; spot's supports 195 → 201).
#[test]
fn solid_and_foam_give_the_bytes_they_gave_before_the_interface() {
    let want: [(&str, &str, usize, u64); 8] = [
        ("spot.obj", "solid", 130, 0x88a5bd58592e7614),
        ("spot.obj", "foam", 130, 0xc0c2a1b842d0857c),
        ("torus.obj", "solid", 130, 0xebd0c1d4932439a6),
        ("torus.obj", "foam", 130, 0xfa94baf034d856c4),
        ("featuretype.stl", "solid", 43, 0x732091713b91b209),
        ("featuretype.stl", "foam", 43, 0x229ca9f5e5c4634c),
        ("cube20.stl", "solid", 50, 0x2ba707f3e2f9e8d5),
        ("cube20.stl", "foam", 50, 0xfb3cf30dfd4bfe66),
    ];
    let dir = tmp("infill-bytes");
    let mut got = Vec::new();
    for (model, infill, slices, _) in want {
        let out = dir.join(format!("{model}-{infill}"));
        let s = run(
            &assets().join(model),
            &out,
            &[
                "--infill",
                infill,
                "--layer-height",
                "0.5",
                "--pixel-size",
                "0.2",
            ],
        );
        assert_eq!(s.manifest.slices, slices, "{model} {infill}");
        got.push(stack_hash(&out, slices));
        let _ = std::fs::remove_dir_all(&out);
    }
    let expected: Vec<u64> = want.iter().map(|w| w.3).collect();
    assert_eq!(
        got,
        expected,
        "{}",
        got.iter()
            .map(|h| format!("{h:#018x}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
}

/// The Schwarz P solid {F < 0}, sampled independently on a fine grid of points (2 mm cells
/// of 1/8 mm) inside the part, against what the slices hold.
fn exact_volume(mesh: &geom::Mesh, period: f32, h: f32) -> f64 {
    let bvh = geom::bvh::MeshBvh::new(mesh.clone());
    let b = mesh.bounds();
    let f = geom::field::SchwarzP { period, level: 0.0 };
    let n = ((b.size() / h).ceil()).as_uvec3();
    use rayon::prelude::*;
    let count: u64 = (0..n.z)
        .into_par_iter()
        .map(|k| {
            let mut c = 0u64;
            for j in 0..n.y {
                for i in 0..n.x {
                    let p = b.min + (geom::glam::UVec3::new(i, j, k).as_vec3() + 0.5) * h;
                    if f.eval(p) < 0.0 && bvh.inside(p) {
                        c += 1;
                    }
                }
            }
            c
        })
        .sum();
    count as f64 * (h as f64).powi(3)
}

#[test]
fn a_field_infill_holds_its_exact_intersection_with_the_part() {
    let dir = tmp("infill-field");
    // A cube of four whole periods: the solid is exactly half of it (F(x + P/2) = −F(x)).
    let cube = dir.join("cube.stl");
    geom::io::save(&geom::Mesh::cube(20.0), &cube).unwrap();
    let m = run(
        &cube,
        &dir.join("c"),
        &[
            "--infill",
            "schwarz-p",
            "--schwarz-period",
            "5",
            "--layer-height",
            "0.1",
            "--pixel-size",
            "0.1",
        ],
    )
    .manifest;
    assert_eq!(m.infill, "schwarz-p");
    assert_eq!(m.infill_params["period_mm"], 5.0);
    assert!(
        (m.sliced_volume_mm3 / 4000.0 - 1.0).abs() < 0.01,
        "{}",
        m.sliced_volume_mm3
    );
    // The torus, not aligned with the lattice: against an independent point count.
    let torus = assets().join("torus.obj");
    let mesh = geom::io::load(&torus, &Default::default()).unwrap();
    let exact = exact_volume(&mesh, 7.0, 0.125);
    let m = run(
        &torus,
        &dir.join("t"),
        &[
            "--infill",
            "schwarz-p",
            "--schwarz-period",
            "7",
            "--layer-height",
            "0.1",
            "--pixel-size",
            "0.1",
            "--supports",
            "none",
        ],
    )
    .manifest;
    assert!(
        (m.sliced_volume_mm3 / exact - 1.0).abs() < 0.01,
        "{} vs {exact}",
        m.sliced_volume_mm3
    );
}

#[test]
fn a_field_infill_gives_the_same_bytes_on_the_gpu_and_the_cpu() {
    if !gpu_here() {
        return;
    }
    let dir = tmp("infill-gpu");
    let model = assets().join("spot.obj");
    let args = [
        "--infill",
        "schwarz-p",
        "--schwarz-period",
        "4",
        "--layer-height",
        "1",
        "--pixel-size",
        "0.1",
        "--supports",
        "none",
    ];
    assert_gpu_gives_cpu_bytes(&model, &dir, &args);
}

/// Issue 23: the foam on lavapipe gave other bytes than on the CPU in one pixel of three
/// slices of spot at 0.5 mm layers and 0.2 mm pixels (a sample within f32 rounding of a beam's
/// boundary). Both now decide such samples in f64: the same bytes.
#[test]
fn the_foam_gives_the_same_bytes_on_the_gpu_and_the_cpu() {
    if !gpu_here() {
        return;
    }
    let dir = tmp("foam-gpu");
    let args = ["--layer-height", "0.5", "--pixel-size", "0.2"];
    assert_gpu_gives_cpu_bytes(&assets().join("spot.obj"), &dir, &args);
}
