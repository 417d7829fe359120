//! The frame solid: its lookup grid gives the exhaustive value wherever the solid is (and a
//! positive one elsewhere); its kernel's parameter block is the WGSL's, and its values those
//! of the CPU twin (on lavapipe in CI).

mod common;

use frame::initial::{InitialOptions, initial_frame};
use frame::solid::{FrameSolid, SHADER, SolidParams};
use geom::assert_wgsl_layout;
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::infill::GpuField;

#[test]
fn solid_params_match_the_wgsl() {
    assert_wgsl_layout!(
        SHADER,
        "Params",
        SolidParams {
            lo,
            cell,
            dims,
            far,
            count,
            tri_start,
            strut_items,
            tri_items
        }
    );
}

/// On a grid of points through the cube's frame, the kernel gives the twin's values within
/// float rounding, and the same sign wherever the value is not within 1e-5 of zero (the
/// infill decides those in f64 on the CPU).
#[test]
fn the_kernel_gives_the_cpu_twins_values() {
    let gpu = match geom::gpu::Gpu::get() {
        Ok(g) => g,
        Err(e) if std::env::var_os("REQUIRE_GPU").is_some_and(|v| v != "0") => {
            panic!("REQUIRE_GPU is set: {e}")
        }
        Err(e) => {
            eprintln!("note: {e}; the frame kernel is not compared");
            return;
        }
    };
    let bvh = MeshBvh::new(geom::Mesh::cube(20.0));
    let o = InitialOptions {
        sites: 120,
        lloyd_iterations: 8,
        samples_per_site: 30,
        ..InitialOptions::default()
    };
    let (m, _) = initial_frame(&bvh, &o).unwrap();
    let solid = FrameSolid::new(&m, &bvh);
    let points: Vec<Vec3> = (0..40_000)
        .map(|k| {
            let (x, y, z) = (k % 40, k / 40 % 40, k / 1600);
            Vec3::new(-1.0, -1.0, -1.0)
                + Vec3::new(x as f32, y as f32, z as f32)
                    * (22.0 / 39.0)
                    * Vec3::new(1.0, 1.0, 39.0 / 24.0)
        })
        .collect();
    let on_gpu = solid.eval_points_gpu(gpu, &points).unwrap();
    let (mut inside, mut differ) = (0, 0);
    for (p, g) in points.iter().zip(&on_gpu) {
        let c = solid.eval(*p);
        assert!(
            (c - g).abs() <= 1e-4 * c.abs().max(1.0),
            "{p}: CPU {c}, GPU {g}"
        );
        if c.abs() >= 1e-5 && (c < 0.0) != (*g < 0.0) {
            differ += 1;
        }
        inside += (c < 0.0) as usize;
    }
    assert_eq!(differ, 0, "signs differ");
    assert!(
        inside > 1000 && inside < points.len() / 2,
        "{inside} points of the solid"
    );
}

/// At points all through spot's box (the embedded model: curved, with thin legs), the grid's
/// value equals the value with every strut and triangle tested wherever that is ≤ 0, and is
/// positive wherever that is positive: the lists miss nothing that decides a point.
#[test]
fn the_grid_gives_the_exhaustive_value_wherever_the_solid_is() {
    let (bvh, mut m, _) = common::spot_frame(150);
    // Radii that vary, as an optimised frame's do.
    for (j, r) in m.radii.iter_mut().enumerate() {
        *r *= 1.0 + (j % 5) as f64;
    }
    let solid = FrameSolid::new(&m, &bvh);
    let b = bvh.mesh().bounds();
    let (lo, size) = (b.min - Vec3::splat(1.0), b.size() + Vec3::splat(2.0));
    let mut rng = geom::rand::Xorshift64::new(7);
    let (mut inside, mut near) = (0, 0);
    for _ in 0..60_000 {
        let p = (lo + Vec3::new(rng.f32(), rng.f32(), rng.f32()) * size).as_dvec3();
        let (grid, exact) = (solid.eval_precise(p), solid.eval_exhaustive(p));
        if exact <= 0.0 {
            assert!(
                (grid - exact).abs() <= 1e-12,
                "{p}: grid {grid}, exhaustive {exact}"
            );
            inside += 1;
        } else {
            assert!(grid > 0.0, "{p}: grid {grid}, exhaustive {exact}");
            near += (exact < 0.5) as usize;
        }
    }
    assert!(
        inside > 2000 && near > 1000,
        "{inside} points inside, {near} within 0.5 mm"
    );
}
