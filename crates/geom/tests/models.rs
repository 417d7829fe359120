//! `geom` on real meshes: loading, validation, voxels, inside tests, distances.

mod common;

use common::{Rng, good_models, shared_models};
use geom::bvh::{MeshBvh, closest_distance_brute, winding_number_brute};
use geom::io::{Format, LoadOptions, load, load_bytes};
use geom::validate::{ValidateOptions, validate};
use geom::{MeshError, glam::Vec3};
use rayon::prelude::*;
use std::path::Path;

fn load_ok(path: &Path) -> geom::Mesh {
    let mut m = load(path, &LoadOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    validate(&mut m, path, &ValidateOptions::default()).unwrap_or_else(|e| panic!("{e}"));
    m
}

#[test]
fn every_format_loads_to_the_same_volume_and_validates() {
    for m in good_models() {
        for f in &m.files {
            let mesh = load_ok(f);
            let v = mesh.signed_volume();
            assert!(
                (v - m.volume).abs() <= 1e-6 * m.volume,
                "{}: volume {v} vs {}",
                f.display(),
                m.volume
            );
            let a = mesh.area();
            assert!(
                (a - m.area).abs() <= 1e-6 * m.area,
                "{}: area {a} vs {}",
                f.display(),
                m.area
            );
        }
    }
}

/// Whether an error is the one a broken file should get.
type ErrorCheck = fn(&MeshError) -> bool;

#[test]
fn broken_meshes_get_their_own_error() {
    let Some(dir) = shared_models() else { return };
    let dir = dir.join("broken");
    let expect: &[(&str, ErrorCheck)] = &[
        ("camelhead_open.obj", |e| {
            matches!(
                e,
                MeshError::Open {
                    loops: 1,
                    edges: 56,
                    ..
                }
            )
        }),
        ("cube_holes.stl", |e| {
            matches!(e, MeshError::Open { edges: 4, .. })
        }),
        ("cube_no_bottom.obj", |e| {
            matches!(
                e,
                MeshError::Open {
                    edges: 8,
                    loops: 1,
                    ..
                }
            )
        }),
        ("teapot_open_boundaries.obj", |e| {
            matches!(e, MeshError::Open { edges: 160, .. })
        }),
        ("teapot_open_boundaries.glb", |e| {
            matches!(e, MeshError::Open { edges: 160, .. })
        }),
        ("soup.stl", |e| {
            matches!(
                e,
                MeshError::Open {
                    edges: 300,
                    loops: 100,
                    ..
                }
            )
        }),
        ("nonmanifold_edges.stl", |e| {
            matches!(e, MeshError::NonManifold { count: 4, .. })
        }),
        ("joined_tetrahedra.obj", |e| {
            matches!(e, MeshError::NonManifold { count: 3, .. })
        }),
        ("thingi10k_43859_inconsistent_winding.stl", |e| {
            matches!(e, MeshError::InconsistentOrientation { .. })
        }),
        ("horse_inside_out.obj", |e| {
            matches!(e, MeshError::InsideOut { .. })
        }),
    ];
    for (file, ok) in expect {
        let path = dir.join(file);
        let err =
            geom::validate::load_valid(&path, &LoadOptions::default(), &ValidateOptions::default())
                .err()
                .unwrap_or_else(|| panic!("{file}: accepted"));
        assert!(ok(&err), "{file}: wrong diagnosis: {err}");
        assert!(
            err.to_string().contains(file),
            "{file}: error does not name the file: {err}"
        );
    }
    // The safe repair turns the inside-out horse right.
    let path = dir.join("horse_inside_out.obj");
    let (m, r) = geom::validate::load_valid(
        &path,
        &LoadOptions::default(),
        &ValidateOptions {
            repair: true,
            ..Default::default()
        },
    )
    .unwrap();
    assert!(r.signed_volume > 0.0 && m.signed_volume() > 0.0);
}

#[test]
fn garbage_and_truncated_files_are_errors_not_panics() {
    let mut rng = Rng(0x5eed);
    let mut samples: Vec<Vec<u8>> = (0..200)
        .map(|i| {
            (0..(rng.next_u64() % 4096 + i % 3) as usize)
                .map(|_| rng.next_u64() as u8)
                .collect()
        })
        .collect();
    samples.push(b"solid x\nfacet normal 0 0 0\nouter loop\nvertex 1 2".to_vec());
    samples.push(b"glTF\x02\x00\x00\x00\xff\xff\xff\xff".to_vec());
    samples.push(b"v 1 2 3\nf 1 2 9\n".to_vec());
    for m in good_models().iter().take(4) {
        for f in &m.files {
            let bytes = std::fs::read(f).unwrap();
            for frac in [0.0, 0.01, 0.3, 0.5, 0.77, 0.999] {
                samples.push(bytes[..(bytes.len() as f64 * frac) as usize].to_vec());
            }
            // A few flipped bytes.
            let mut b = bytes.clone();
            for _ in 0..8 {
                let i = rng.next_u64() as usize % b.len();
                b[i] ^= 0xff;
            }
            samples.push(b);
        }
    }
    for (i, s) in samples.iter().enumerate() {
        for format in [Format::Obj, Format::Stl, Format::Gltf, Format::ThreeMf] {
            let r = std::panic::catch_unwind(|| {
                if let Ok(mut m) = load_bytes(s, format, Path::new("fuzz"), &LoadOptions::default())
                {
                    let _ = validate(&mut m, Path::new("fuzz"), &ValidateOptions::default());
                }
            });
            assert!(
                r.is_ok(),
                "sample {i} ({} bytes) panicked the {format:?} loader",
                s.len()
            );
        }
    }
}

#[test]
fn voxel_volume_within_one_percent_at_256() {
    for m in good_models() {
        let mesh = load_ok(&m.files[0]);
        let b = mesh.bounds();
        let bvh = MeshBvh::new(mesh);
        let (o, h, dims) = geom::grid::cell_centres(b, 256, 1);
        let vox = geom::grid::voxelize(&bvh, o, h, dims);
        let v = vox.data.iter().filter(|&&x| x).count() as f64 * (h as f64).powi(3);
        let err = (v - m.volume).abs() / m.volume;
        assert!(
            err < 0.01,
            "{}: voxel volume {v:.1} vs {:.1} ({:.3}%)",
            m.name,
            m.volume,
            100.0 * err
        );
    }
}

/// Random points in the model's box grown by 10%.
fn random_points(b: geom::Aabb, n: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = Rng(seed);
    let (lo, size) = (b.min - 0.05 * b.size(), 1.1 * b.size());
    (0..n)
        .map(|_| lo + size * Vec3::new(rng.unit(), rng.unit(), rng.unit()))
        .collect()
}

#[test]
fn inside_and_sdf_sign_agree_with_the_winding_number() {
    for m in good_models() {
        let mesh = load_ok(&m.files[0]);
        let b = mesh.bounds();
        let bvh = MeshBvh::new(mesh.clone());
        let pts = random_points(b, 100_000, 7);
        // Points exactly on vertices' and edges' y/z lines stress the tie-breaking.
        let mut tricky: Vec<Vec3> = mesh
            .positions
            .iter()
            .step_by(7)
            .map(|p| Vec3::new(b.min.x - 1.0, p.y, p.z))
            .collect();
        tricky.extend(mesh.triangles.iter().step_by(11).map(|t| {
            let (p, q) = (mesh.positions[t[0] as usize], mesh.positions[t[1] as usize]);
            let mid = 0.5 * (p + q);
            Vec3::new(b.min.x - 1.0, mid.y, mid.z)
        }));
        let bad: Vec<String> = pts
            .par_iter()
            .chain(tricky.par_iter())
            .filter_map(|&p| {
                let w = bvh.winding_number(p);
                let inside = bvh.inside(p);
                let sd = bvh.signed_distance(p);
                let ok =
                    (w > 0.5) == inside && (sd < 0.0) == inside && (w - w.round()).abs() < 0.05;
                (!ok).then(|| format!("{p}: w={w:.4} inside={inside} sd={sd}"))
            })
            .collect();
        assert!(
            bad.is_empty(),
            "{}: {} disagreements, e.g. {:?}",
            m.name,
            bad.len(),
            &bad[..bad.len().min(3)]
        );
        // 2k of them against the exact, brute-force winding number.
        let bad: Vec<String> = pts[..2000]
            .par_iter()
            .filter_map(|&p| {
                let (w, fast) = (winding_number_brute(&mesh, p), bvh.winding_number(p));
                ((w > 0.5) != bvh.inside(p) || (w - fast).abs() > 0.05)
                    .then(|| format!("{p}: exact {w:.5} fast {fast:.5}"))
            })
            .collect();
        assert!(
            bad.is_empty(),
            "{}: {} disagree with the exact winding number, e.g. {:?}",
            m.name,
            bad.len(),
            &bad[..bad.len().min(3)]
        );
    }
}

#[test]
fn sdf_grid_is_exact_closest_distance_with_the_inside_sign() {
    for m in good_models().iter().take(6) {
        let mesh = load_ok(&m.files[0]);
        let bvh = MeshBvh::new(mesh.clone());
        let (o, h, dims) = geom::grid::cell_centres(mesh.bounds(), 40, 3);
        let sdf = geom::grid::sdf(&bvh, o, h, dims, f32::INFINITY);
        let band = geom::grid::sdf(&bvh, o, h, dims, 2.0);
        let mut rng = Rng(99);
        for _ in 0..400 {
            let idx = rng.next_u64() as usize % sdf.len();
            let (i, j, k) = (
                idx % dims[0],
                idx / dims[0] % dims[1],
                idx / (dims[0] * dims[1]),
            );
            let p = sdf.point(i, j, k);
            let want = closest_distance_brute(&mesh, p);
            let got = sdf.data[idx];
            assert_eq!(got.abs(), want, "{}: |sdf| at {p}", m.name);
            assert_eq!(got < 0.0, bvh.inside(p), "{}: sign at {p}", m.name);
            let nb = band.data[idx];
            assert_eq!(
                nb,
                if want < 2.0 {
                    got
                } else {
                    2.0f32.copysign(got)
                },
                "{}: narrow band at {p}",
                m.name
            );
        }
    }
}
