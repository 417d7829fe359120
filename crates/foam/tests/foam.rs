//! Reference, fast path and GPU agree; density and solid fraction behave.

use foam::FoamParams;
use foam::eval::eval_reference;
use foam::seeds::cell_seeds;
use geom::glam::{IVec3, Vec3};

/// The fast path over a slice grid (x fastest), row by row.
fn fast_slice(p: &FoamParams, xs: &[f32], ys: &[f32], z: f32) -> Vec<bool> {
    let mut f = foam::cells::SliceFoam::new(p.clone());
    let (x1, y1) = (*xs.last().unwrap(), *ys.last().unwrap());
    f.prepare(Vec3::new(xs[0], ys[0], z), Vec3::new(x1, y1, z));
    let mut out = vec![false; xs.len() * ys.len()];
    for (row, &y) in out.chunks_mut(xs.len()).zip(ys) {
        f.eval_row(y, z, xs, row).unwrap();
    }
    out
}

fn grid(x0: f32, n: usize, h: f32) -> Vec<f32> {
    (0..n).map(|i| x0 + (i as f32 + 0.5) * h).collect()
}

fn gpu() -> Option<&'static geom::gpu::Gpu> {
    match geom::gpu::Gpu::get() {
        Ok(g) => Some(g),
        Err(e) if std::env::var_os("REQUIRE_GPU").is_some_and(|v| v != "0") => {
            panic!("REQUIRE_GPU is set: {e}")
        }
        Err(e) => {
            eprintln!("note: {e}; GPU foam parity not checked");
            None
        }
    }
}

#[test]
fn reference_fast_path_and_gpu_agree_on_test_slices() {
    for (density, z) in [(1.0 / 27.0, 1.37f32), (0.06, -4.21)] {
        let p = FoamParams {
            cell: 3.0,
            radius: 0.25,
            density,
            seed: 9,
            period: None,
            grading: None,
        };
        let (xs, ys) = (grid(-2.0, 64, 0.1), grid(10.3, 64, 0.1));
        let reference: Vec<bool> = ys
            .iter()
            .flat_map(|&y| xs.iter().map(move |&x| (x, y)))
            .map(|(x, y)| eval_reference(&p, Vec3::new(x, y, z)))
            .collect();
        let solid = reference.iter().filter(|&&s| s).count();
        assert!(
            solid > 50 && solid < reference.len() / 2,
            "ρ={density}: {solid} solid pixels: not a foam slice"
        );
        let fast = fast_slice(&p, &xs, &ys, z);
        let allowed = (reference.len() as f64 * 1e-4).ceil() as usize; // 0.01 %
        let diff = reference.iter().zip(&fast).filter(|(a, b)| a != b).count();
        assert!(
            diff <= allowed,
            "ρ={density}: fast path differs on {diff} pixels"
        );
        if let Some(g) = gpu() {
            let on_gpu = foam::gpu::eval_slice(g, &p, &xs, &ys, z).unwrap();
            let diff = reference
                .iter()
                .zip(&on_gpu)
                .filter(|(a, b)| a != b)
                .count();
            assert!(diff <= allowed, "ρ={density}: GPU differs on {diff} pixels");
            assert_eq!(
                on_gpu,
                foam::gpu::eval_slice(g, &p, &xs, &ys, z).unwrap(),
                "GPU not deterministic"
            );
        }
    }
}

#[test]
fn seed_count_matches_the_density() {
    for rho in [0.2f32, 0.55, 1.3] {
        let mut n = 0;
        let mut s = Vec::new();
        for z in 0..12 {
            for y in 0..12 {
                for x in 0..12 {
                    s.clear();
                    cell_seeds(IVec3::new(x, y, z), 3.0, 5, &|_| rho, &mut s);
                    n += s.len();
                }
            }
        }
        let got = n as f32 / (36.0f32).powi(3);
        assert!((got / rho - 1.0).abs() < 0.03, "ρ={rho}: {got} seeds/mm³");
    }
}

#[test]
fn solid_fraction_grows_with_radius_and_density() {
    let fraction = |p: &FoamParams| {
        let (xs, ys) = (grid(0.0, 48, 0.25), grid(0.0, 48, 0.25));
        let mut solid = 0;
        for z in [0.3f32, 2.1, 4.6] {
            solid += fast_slice(p, &xs, &ys, z).iter().filter(|&&s| s).count();
        }
        solid as f64 / (3 * 48 * 48) as f64
    };
    let base = FoamParams {
        cell: 3.0,
        radius: 0.2,
        density: 1.0 / 27.0,
        seed: 3,
        period: None,
        grading: None,
    };
    let by_tau: Vec<f64> = [0.2, 0.3, 0.45]
        .iter()
        .map(|&r| {
            fraction(&FoamParams {
                radius: r,
                ..base.clone()
            })
        })
        .collect();
    let by_rho: Vec<f64> = [1.0 / 27.0, 0.08, 0.16]
        .iter()
        .map(|&d| {
            fraction(&FoamParams {
                density: d,
                ..base.clone()
            })
        })
        .collect();
    assert!(by_tau.windows(2).all(|w| w[0] < w[1]), "τ: {by_tau:?}");
    assert!(by_rho.windows(2).all(|w| w[0] < w[1]), "ρ: {by_rho:?}");
}

#[test]
fn bad_parameters_are_refused() {
    assert!(
        FoamParams {
            cell: 1.0,
            ..Default::default()
        }
        .check()
        .is_err()
    );
    assert!(
        FoamParams {
            radius: 0.0,
            ..Default::default()
        }
        .check()
        .is_err()
    );
    let e = FoamParams {
        cell: 3.0,
        density: 0.01,
        ..Default::default()
    }
    .check()
    .unwrap_err();
    assert!(e.to_string().contains("0.03704"), "{e}");
}

/// The shipped table: foams built from it reach the requested modulus (checked by
/// homogenizing them again, at other seeds), and the Gibson–Ashby exponent is plausible.
///
/// Cost (2-core VM, shared with other builds; CI's slowest test): voxelising a 60³ cell takes
/// 0.2 s, the rest is `fem`'s solve, 53–65 multigrid PCG iterations per strain case at tol 1e-6
/// (E/E_s = 0.1, seed 7). Since `fem`'s operator applies one assembled 27-point stencil per
/// distinct arrangement of materials around a node (at most 256 here) instead of summing the
/// eight elements of every mixed node, fine-level K·x takes 21 ms instead of 44, a V-cycle
/// 132 ms instead of 243–289, a cell 86 s instead of 196 s, with the same iterations and E
/// (0.10034745268771339 vs …333). The whole test: about 13 min in CI before, 258 s here after.
///
/// What stays, measured: the instance is the calibration's own (3×3×3 cells of 5 mm at
/// 0.25 mm). A 2×2×2 cell (40³ voxels, 20–33 s each) is stiffer by about 3 % at E/E_s = 0.02
/// (seeds 7–10: +2.8, +3.6, +0.9, +4.5 %; at 0.1: −0.8, −1.6, −0.8, +2.6 %): that finite-size
/// bias would use a third of the 10 % margin, so the check would be weaker, and it is not used.
/// All six strain cases are needed: E of the nearest isotropic tensor takes Σ C_ij (i, j ≤ 3,
/// the hydrostatic case) and the trace of C^H, i.e. every diagonal entry. The tolerance 1e-6 is
/// the calibration's; the solves start from zero (the strain cases and the four cells share no
/// solution, nor do the two moduli: different densities, different operators).
#[test]
fn foams_from_the_table_have_the_requested_modulus() {
    let json: serde_json::Value = serde_json::from_str(foam::table::DEFAULT_TABLE).unwrap();
    let n = json["gibson_ashby"]["n"].as_f64().unwrap();
    assert!((1.7..=2.2).contains(&n), "fitted Gibson–Ashby n = {n}");
    let t = foam::table::ModulusTable::shipped();
    let (lo, hi) = t.range();
    assert!(t.density_for(lo * 0.5).is_err() && t.density_for(hi * 1.5).is_err());
    let voxels = json["voxels"].as_u64().unwrap() as usize;
    let (cell, period) = (
        json["cell_mm"].as_f64().unwrap() as f32,
        json["period_cells"].as_i64().unwrap() as i32,
    );
    for e in [0.02, 0.1] {
        let rho = t.density_for(e).unwrap();
        // Two realizations not used by the calibration; their mean must be within 10 %.
        let mean = [7u32, 8]
            .iter()
            .map(|&seed| {
                foam::calibrate::homogenize_cell(
                    &FoamParams {
                        cell,
                        radius: t.tau_min,
                        density: rho,
                        seed,
                        period: Some(period),
                        grading: None,
                    },
                    voxels,
                )
                .unwrap()
                .e_rel
            })
            .sum::<f64>()
            / 2.0;
        assert!(
            (mean / e - 1.0).abs() < 0.10,
            "asked E/Es = {e}, got {mean} at ρ = {rho}"
        );
    }
}

/// Every sample of an `nx`×`ny` grid inside (the slicer's section of a part that covers it).
fn all_inside(nx: usize, ny: usize, s: usize) -> geom::raster::SampleRows {
    geom::raster::SampleRows {
        width: nx,
        supersample: s,
        runs: vec![vec![(0, (nx * s) as u32)]; ny * s],
    }
}

/// The slicer's tiled coverage is the supersampled count of Algorithm 1 (fast path per
/// sample): at 1 and at 4×4 samples per pixel, with margins deciding most pixels from their
/// centre; and partial inside coverage counts only the inside samples.
#[test]
fn tiled_slice_coverage_counts_exactly_the_solid_samples() {
    for (density, z) in [(1.0 / 27.0, 3.37f32), (0.2, -1.21)] {
        let p = FoamParams {
            cell: 3.0,
            radius: 0.25,
            density,
            seed: 5,
            period: None,
            grading: None,
        };
        let (nx, ny) = (150, 130);
        for s in [1usize, 4] {
            let grid = geom::raster::PixelGrid {
                origin: geom::glam::DVec2::new(-3.1, 4.2),
                pixel: 0.05,
                width: nx,
                height: ny,
                supersample: s,
            };
            let mut f = foam::cells::SliceFoam::new(p.clone());
            f.prepare(Vec3::new(-4.0, 3.0, z), Vec3::new(5.0, 12.0, z));
            // Half of the samples inside: a disc of the part's section.
            let mut inside = all_inside(nx, ny, s);
            for (r, runs) in inside.runs.iter_mut().enumerate() {
                let keep = (r * 7) % (nx * s);
                runs[0] = (keep as u32 / 2, (keep + nx * s) as u32 / 2);
            }
            let cov = f
                .coverage(&grid, z as f64, &inside, &foam::slice::Skin::None, None)
                .unwrap();
            let mut expected = vec![0u16; nx * ny];
            let mut pixels_decided = 0;
            for row in 0..ny * s {
                let y = grid.sample_xy(0, row).y as f32;
                let xs: Vec<f32> = (0..nx * s)
                    .map(|c| grid.sample_xy(c, row).x as f32)
                    .collect();
                let mut out = vec![false; xs.len()];
                f.eval_row(y, z, &xs, &mut out).unwrap();
                for (c, &o) in out.iter().enumerate() {
                    expected[(row / s) * nx + c / s] += (o && inside.inside(c, row)) as u16;
                }
            }
            let diff = cov
                .infill
                .iter()
                .zip(&expected)
                .filter(|(a, b)| a != b)
                .count();
            for &c in &cov.infill {
                pixels_decided += (c as usize == s * s) as usize;
            }
            assert_eq!(diff, 0, "ρ={density}, {s}×{s}: {diff} pixels differ");
            assert!(pixels_decided > 0 && cov.skin.is_empty());
            // The GPU fast path counts the same samples: the samples its f32 doubts (within
            // rounding of a bisector or a beam's boundary) it hands back to the CPU's f64.
            if let Some(g) = gpu() {
                let on_gpu = f
                    .coverage_on(
                        Some(g),
                        &grid,
                        z as f64,
                        &inside,
                        &foam::slice::Skin::None,
                        None,
                    )
                    .unwrap();
                assert!(
                    on_gpu.infill == cov.infill,
                    "ρ={density}, {s}×{s}: the GPU's counts differ from the CPU's"
                );
                assert!(on_gpu.infill.iter().any(|&c| c > 0));
            }
        }
    }
}

/// The flat surface z = 0 above the foam, for frame tests.
struct Ceiling;
impl foam::slice::Surface for Ceiling {
    fn near(&self, q: Vec3, r: f32) -> Option<(f32, Vec3)> {
        (-q.z <= r).then_some((-q.z, Vec3::Z))
    }
}

/// The foam frame keeps the Voronoi faces just under the surface: a slice 0.2 mm under it
/// holds more solid than the bare foam (a web of beams along the faces), the same slice
/// 3 mm down none extra; a skin is solid up to its thickness, except in a drain hole.
#[test]
fn frames_add_material_only_under_the_surface() {
    let p = FoamParams {
        cell: 3.0,
        radius: 0.25,
        density: 1.0 / 27.0,
        seed: 3,
        period: None,
        grading: None,
    };
    let (n, s) = (200, 2);
    let grid = geom::raster::PixelGrid {
        origin: geom::glam::DVec2::new(0.0, 0.0),
        pixel: 0.05,
        width: n,
        height: n,
        supersample: s,
    };
    let inside = all_inside(n, n, s);
    let mut f = foam::cells::SliceFoam::new(p.clone());
    f.prepare(Vec3::new(0.0, 0.0, -4.0), Vec3::new(10.0, 10.0, 0.0));
    let total = |c: &[u16]| c.iter().map(|&c| c as u64).sum::<u64>();
    let frame = foam::slice::Skin::Foam { t: 0.25 };
    for (z, extra) in [(-0.2f64, true), (-3.0, false)] {
        let bare = f
            .coverage(&grid, z, &inside, &foam::slice::Skin::None, Some(&Ceiling))
            .unwrap();
        let framed = f
            .coverage(&grid, z, &inside, &frame, Some(&Ceiling))
            .unwrap();
        assert!(framed.infill.iter().zip(&bare.infill).all(|(a, b)| a >= b));
        let (a, b) = (total(&framed.infill), total(&bare.infill));
        assert_eq!(a > b + b / 10, extra, "z={z}: framed {a} vs bare {b}");
    }
    let hole = foam::slice::DrainHole {
        at: Vec3::new(5.0, 5.0, 0.0),
        axis: Vec3::Z,
        radius: 1.0,
    };
    let skin = foam::slice::Skin::Solid {
        thickness: 0.8,
        holes: vec![hole],
    };
    let full = (s * s) as u16;
    let c = f
        .coverage(&grid, -0.5, &inside, &skin, Some(&Ceiling))
        .unwrap();
    for (k, (&i, &sk)) in c.infill.iter().zip(&c.skin).enumerate() {
        let q = grid.pixel_centre(k % n, k / n);
        let in_hole = (q - geom::glam::DVec2::new(5.0, 5.0)).length() < 0.95;
        let out_hole = (q - geom::glam::DVec2::new(5.0, 5.0)).length() > 1.05;
        assert!(i + sk <= full);
        if in_hole {
            assert_eq!(sk, 0, "skin in the drain hole at {q}");
        } else if out_hole {
            assert_eq!(i + sk, full, "skin missing at {q}");
        }
    }
    let deep = f
        .coverage(&grid, -1.0, &inside, &skin, Some(&Ceiling))
        .unwrap();
    assert_eq!(total(&deep.skin), 0, "skin below its thickness");
    // With a GPU, the tiles away from the frame go to it, the frame's stay on the CPU: the
    // same coverage, sample for sample.
    if let Some(g) = gpu() {
        for z in [-0.2f64, -3.0] {
            let cpu = f
                .coverage(&grid, z, &inside, &frame, Some(&Ceiling))
                .unwrap();
            let on = f
                .coverage_on(Some(g), &grid, z, &inside, &frame, Some(&Ceiling))
                .unwrap();
            assert!(on.infill == cpu.infill, "z={z}: the GPU's counts differ");
        }
    }
}

/// Every pixel decided from its centre (margins) gets the count that evaluating each of its
/// samples gives, with and without frames, near a tilted surface and partly outside it.
#[test]
fn margins_decide_pixels_as_every_sample_would() {
    struct Tilted;
    impl foam::slice::Surface for Tilted {
        fn near(&self, q: Vec3, r: f32) -> Option<(f32, Vec3)> {
            // The plane through the origin with outward normal (0.6, 0, 0.8), the part below.
            let n = Vec3::new(0.6, 0.0, 0.8);
            let d = -q.dot(n);
            (d.abs() <= r).then_some((d, n))
        }
    }
    let p = FoamParams {
        cell: 3.0,
        radius: 0.25,
        density: 0.08,
        seed: 11,
        period: None,
        grading: None,
    };
    let (n, s) = (160, 3);
    let grid = geom::raster::PixelGrid {
        origin: geom::glam::DVec2::new(-6.0, 1.0),
        pixel: 0.05,
        width: n,
        height: n,
        supersample: s,
    };
    let z = -0.3f64;
    // The part's inside: where the tilted plane's depth is ≥ 0 (x ≤ −z·0.8/0.6), per sample.
    let edge_x = -z * 0.8 / 0.6;
    let mut inside = all_inside(n, n, s);
    for runs in inside.runs.iter_mut() {
        let c1 = (((edge_x - grid.origin.x) / (grid.pixel / s as f64)) - 0.5).ceil() as u32;
        runs[0] = (0, c1.min((n * s) as u32));
    }
    let frames = [
        foam::slice::Skin::None,
        foam::slice::Skin::Foam { t: 0.25 },
        foam::slice::Skin::Solid {
            thickness: 0.8,
            holes: vec![foam::slice::DrainHole {
                at: Vec3::new(-2.0, 5.0, 0.0),
                axis: Vec3::new(0.6, 0.0, 0.8),
                radius: 0.7,
            }],
        },
    ];
    for frame in &frames {
        let mut f = foam::cells::SliceFoam::new(p.clone());
        f.prepare(
            Vec3::new(-7.0, 0.0, z as f32),
            Vec3::new(3.0, 10.0, z as f32),
        );
        let fast = f.coverage(&grid, z, &inside, frame, Some(&Tilted)).unwrap();
        f.set_exhaustive(true);
        let every = f.coverage(&grid, z, &inside, frame, Some(&Tilted)).unwrap();
        assert!(every.infill.iter().any(|&c| c > 0));
        if let foam::slice::Skin::Solid { .. } = frame {
            let full = (s * s) as u16;
            let (some, partial) = (
                every.skin.iter().filter(|&&c| c > 0).count(),
                every.skin.iter().filter(|&&c| c > 0 && c < full).count(),
            );
            assert!(
                some > 1000 && partial > 50,
                "skin pixels {some}, partial {partial}"
            );
        }
        assert_eq!(fast, every, "{frame:?}: margins changed the coverage");
    }
}

/// An unprepared foam, or one prepared elsewhere, is an error, not an empty slice; the
/// literal GPU kernel refuses the foams it cannot draw (graded, periodic).
#[test]
fn unprepared_and_unsupported_foams_are_errors() {
    let p = FoamParams::default();
    let grid = geom::raster::PixelGrid {
        origin: geom::glam::DVec2::ZERO,
        pixel: 0.5,
        width: 20,
        height: 20,
        supersample: 1,
    };
    let inside = all_inside(20, 20, 1);
    let none = foam::slice::Skin::None;
    let mut f = foam::cells::SliceFoam::new(p.clone());
    let unprepared = f.coverage(&grid, 0.0, &inside, &none, None);
    assert!(
        matches!(unprepared, Err(foam::FoamError::NotPrepared { .. })),
        "{unprepared:?}"
    );
    f.prepare(Vec3::new(0.0, 0.0, 40.0), Vec3::new(10.0, 10.0, 41.0));
    assert!(f.coverage(&grid, 0.0, &inside, &none, None).is_err());
    let mut row = [false; 3];
    assert!(f.eval_row(5.0, 0.0, &[1.0, 2.0, 3.0], &mut row).is_err());
    f.prepare(Vec3::ZERO, Vec3::new(10.0, 10.0, 0.0));
    let c = f.coverage(&grid, 0.0, &inside, &none, None).unwrap();
    assert!(
        c.infill.iter().any(|&v| v > 0),
        "a prepared slice has beams"
    );
    if let Some(g) = gpu() {
        let xs = [1.0f32, 2.0];
        let graded = FoamParams {
            grading: Some(foam::Grading(std::sync::Arc::new(|_| 0.01))),
            ..p.clone()
        };
        let periodic = FoamParams {
            period: Some(2),
            ..p.clone()
        };
        for (q, what) in [(graded, "graded"), (periodic, "periodic")] {
            let r = foam::gpu::eval_slice(g, &q, &xs, &xs, 0.0);
            assert!(
                matches!(
                    r,
                    Err(foam::EvalError::Foam(foam::FoamError::GpuUnsupported(w))) if w == what
                ),
                "{what}: {r:?}"
            );
        }
        assert!(foam::gpu::eval_slice(g, &p, &xs, &xs, 0.0).is_ok());
    }
}
