//! Fields, isosurfaces, export round trips and the GPU kernels.

use geom::field::{Field, SchwarzP, Sphere};
use geom::glam::Vec3;
use geom::io::{LoadOptions, load, save};
use std::collections::HashMap;

/// Every undirected edge is shared by exactly two faces, walked once each way.
fn assert_closed_manifold(m: &geom::Mesh) {
    let mut edges: HashMap<(u32, u32), i32> = HashMap::new();
    for &[a, b, c] in &m.triangles {
        for (u, v) in [(a, b), (b, c), (c, a)] {
            *edges.entry((u, v)).or_default() += 1;
        }
    }
    for (&(u, v), &n) in &edges {
        assert_eq!(n, 1, "edge {u}-{v} walked {n} times the same way");
        assert_eq!(
            edges.get(&(v, u)),
            Some(&1),
            "edge {u}-{v} has no opposite face"
        );
    }
    let r = geom::validate::ValidationReport::of(m);
    assert_eq!(
        (
            r.boundary_edges,
            r.non_manifold_edges.0,
            r.inconsistent_edges.0
        ),
        (0, 0, 0)
    );
}

#[test]
fn sphere_isosurface_is_watertight_with_exact_volume_and_area() {
    let r = 10.0f32;
    let s = Sphere {
        center: Vec3::new(0.3, -0.2, 0.1),
        radius: r,
    };
    let n = 128;
    let h = 2.4 * r / (n - 1) as f32;
    let origin = Vec3::splat(-1.2 * r);
    let mesh = geom::isosurface::extract_field(&s, origin, h, [n; 3], 0.0);
    assert_closed_manifold(&mesh);
    let (v, a) = (mesh.signed_volume(), mesh.area());
    let (v0, a0) = (
        4.0 / 3.0 * std::f64::consts::PI * (r as f64).powi(3),
        4.0 * std::f64::consts::PI * (r as f64).powi(2),
    );
    assert!((v - v0).abs() < 0.005 * v0, "volume {v} vs {v0}");
    assert!((a - a0).abs() < 0.01 * a0, "area {a} vs {a0}");
    // The same through a sampled grid.
    let grid = geom::grid::Grid3::from_fn(origin, h, [n; 3], |p| s.eval(p));
    let from_grid = geom::isosurface::extract(&grid, 0.0);
    assert_eq!(from_grid, mesh);

    // Export and re-import in every writable format.
    let dir = std::env::temp_dir().join(format!("trabecula-export-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for ext in ["stl", "obj", "3mf"] {
        let p = dir.join(format!("sphere.{ext}"));
        save(&mesh, &p).unwrap();
        let back = load(&p, &LoadOptions::default()).unwrap();
        let vb = back.signed_volume();
        assert!((vb - v).abs() <= 1e-9 * v, "{ext}: {vb} vs {v}");
        assert_eq!(back.triangles.len(), mesh.triangles.len(), "{ext}");
        // Deterministic bytes.
        let first = std::fs::read(&p).unwrap();
        save(&mesh, &p).unwrap();
        assert_eq!(
            first,
            std::fs::read(&p).unwrap(),
            "{ext} output is not deterministic"
        );
    }
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn csg_combinators() {
    let a = Sphere {
        center: Vec3::ZERO,
        radius: 2.0,
    };
    let b = Sphere {
        center: Vec3::X * 2.0,
        radius: 2.0,
    };
    let p = Vec3::new(-1.5, 0.0, 0.0);
    assert_eq!(a.union(b).eval(p), -0.5);
    assert_eq!(a.intersect(b).eval(p), 1.5);
    assert_eq!(a.subtract(b).eval(p), -0.5);
    assert_eq!(a.offset(1.0).eval(p), -1.5);
    assert!((a.shell(0.4).eval(Vec3::X * 2.1) + 0.1).abs() < 1e-6);
}

fn require_gpu() -> Option<&'static geom::gpu::Gpu> {
    match geom::gpu::Gpu::get() {
        Ok(g) => {
            eprintln!("GPU: {} ({:?})", g.info.name, g.info.backend);
            Some(g)
        }
        Err(e) if std::env::var_os("REQUIRE_GPU").is_some_and(|v| v != "0") => {
            panic!("REQUIRE_GPU is set: {e}")
        }
        Err(e) => {
            eprintln!(
                "note: {e}; GPU parity not checked (set REQUIRE_GPU=1 to make this a failure)"
            );
            None
        }
    }
}

#[test]
fn gpu_and_cpu_schwarz_p_agree() {
    let Some(gpu) = require_gpu() else { return };
    // lavapipe's cos is accurate; Vulkan lets hardware be looser.
    let tol = if gpu.is_software() { 1e-5 } else { 1e-3 };
    let mut rng = 0x1234_5678_9abc_def0u64;
    let mut unit = || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        (rng >> 40) as f32 / (1u64 << 24) as f32
    };
    for period in [1.0f32, 3.7, 10.0] {
        let f = SchwarzP { period, level: 0.3 };
        let pts: Vec<Vec3> = (0..100_000)
            .map(|_| (Vec3::new(unit(), unit(), unit()) * 2.0 - 1.0) * 200.0)
            .collect();
        let gpu_v = f.eval_points_gpu(gpu, &pts).unwrap();
        let worst = pts
            .iter()
            .zip(&gpu_v)
            .map(|(p, g)| (f.eval(*p) - g).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= tol, "P={period}: points differ by {worst}");
        // Grid path (three coordinate axes), across slab splits.
        let dims = [37, 41, 29];
        let grid_gpu = f.sample(Some(gpu), Vec3::new(-200.0, -3.3, 150.0), 0.71, dims);
        let grid_cpu = f.sample(None, Vec3::new(-200.0, -3.3, 150.0), 0.71, dims);
        let worst = grid_gpu
            .data
            .iter()
            .zip(&grid_cpu.data)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0f32, f32::max);
        assert!(worst <= tol, "P={period}: grids differ by {worst}");
    }
}
