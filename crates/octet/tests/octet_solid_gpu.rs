//! The octet solid's kernel: its parameter block as the WGSL declares it, and its values those
//! of the CPU twin (on lavapipe in CI).

use geom::assert_wgsl_layout;
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::infill::GpuField;
use octet::lattice::{Lattice, LatticeOptions};
use octet::solid::{OctetSolid, SHADER, SolidParams, distance_grid};

#[test]
fn solid_params_match_the_wgsl() {
    assert_wgsl_layout!(
        SHADER,
        "Params",
        SolidParams {
            origin,
            inv_norm,
            inv_b,
            shell,
            table_lo,
            far,
            table_dims,
            count,
            sdf_lo,
            sdf_h,
            sdf_dims,
            pad
        }
    );
}

/// A 12 mm cube's lattice with varied cavities: the solid holds walls and cavities.
fn cube_solid() -> (OctetSolid, MeshBvh) {
    let bvh = MeshBvh::new(geom::Mesh::cube(12.0));
    let lat = Lattice::new(&bvh, &LatticeOptions::default());
    let sigma: Vec<f64> = (0..lat.leaves.len())
        .map(|i| [0.0, 0.5, 0.8, 0.95][i % 4])
        .collect();
    let sdf = distance_grid(&bvh, 0.25, 1.0, 2.0);
    (OctetSolid::new(&lat, &sigma, &sdf, 0.6), bvh)
}

fn grid_points(n: usize, lo: f32, hi: f32) -> Vec<Vec3> {
    (0..n * n * n)
        .map(|k| {
            let (x, y, z) = (k % n, k / n % n, k / (n * n));
            Vec3::splat(lo) + Vec3::new(x as f32, y as f32, z as f32) * ((hi - lo) / (n - 1) as f32)
        })
        .collect()
}

/// On a grid of points through the cube, the kernel gives the twin's values within float
/// rounding, and the same sign wherever the value is not within 1e-5 of zero.
#[test]
fn the_kernel_gives_the_cpu_twins_values() {
    let gpu = match geom::gpu::Gpu::get() {
        Ok(g) => g,
        Err(e) if std::env::var_os("REQUIRE_GPU").is_some_and(|v| v != "0") => {
            panic!("REQUIRE_GPU is set: {e}")
        }
        Err(e) => {
            eprintln!("note: {e}; the octet kernel is not compared");
            return;
        }
    };
    let (solid, bvh) = cube_solid();
    let points = grid_points(37, -0.5, 12.5);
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
        inside += (c < 0.0 && bvh.inside(*p)) as usize;
    }
    assert_eq!(differ, 0, "signs differ");
    let part = points.iter().filter(|p| bvh.inside(**p)).count();
    assert!(
        inside > part / 5 && inside < part,
        "{inside} of {part} points solid"
    );
}
