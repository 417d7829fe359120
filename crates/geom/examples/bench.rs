//! Benchmarks of BENCHMARKS.md (run each case in its own process, so peak memory is its own):
//!
//! ```sh
//! cargo run --release -p geom --example bench -- sdf ../shared/models/good/bunny.obj 256
//! cargo run --release -p geom --example bench -- schwarz-p 256
//! cargo run --release -p geom --example bench -- schwarz-p-split 256
//! ```
//! `schwarz-p N` is the scikit-image peer's problem (`../shared/peers/marching_cubes_skimage.py`):
//! cos 2πx + cos 2πy + cos 2πz on the N³ grid x_i = 2i/(N−1) over [0, 2]³, sampling included
//! (streamed: `isosurface::extract_field`, two layers alive). `schwarz-p-split N` times the
//! peer's two phases apart: sampling the whole N³ grid, then `isosurface::extract` on it.

use geom::bvh::MeshBvh;
use geom::field::SchwarzP;
use geom::glam::Vec3;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage = "usage: bench sdf MODEL N | bench schwarz-p N | bench schwarz-p-split N";
    match args.first().map(String::as_str) {
        Some("sdf") if args.len() == 3 => {
            let n: usize = args[2].parse().expect(usage);
            let t = Instant::now();
            let (mesh, _) = geom::validate::load_valid(
                args[1].as_ref(),
                &Default::default(),
                &Default::default(),
            )
            .unwrap_or_else(|e| panic!("{e}"));
            let b = mesh.bounds();
            let bvh = MeshBvh::new(mesh);
            let t_bvh = t.elapsed().as_secs_f64();
            let (o, h, dims) = geom::grid::cell_centres(b, n, 0);
            let t = Instant::now();
            let g = geom::grid::sdf(&bvh, o, h, dims, f32::INFINITY);
            let s = t.elapsed().as_secs_f64();
            let inside = g.data.iter().filter(|&&d| d < 0.0).count();
            println!(
                "{{\"case\": \"sdf\", \"model\": {:?}, \"dims\": {:?}, \"points\": {}, \"load_bvh_s\": {t_bvh:.4}, \"sdf_s\": {s:.3}, \"points_per_s\": {:.0}, \"inside_volume_mm3\": {:.1}, \"peak_rss_mb\": {:.0}}}",
                args[1],
                dims,
                g.len(),
                g.len() as f64 / s,
                inside as f64 * (h as f64).powi(3),
                geom::process::peak_rss_mb()
            );
        }
        Some("schwarz-p") if args.len() == 2 => {
            let n: usize = args[1].parse().expect(usage);
            let f = SchwarzP {
                period: 1.0,
                level: 0.0,
            };
            let h = 2.0 / (n - 1) as f32;
            let t = Instant::now();
            let mesh = geom::isosurface::extract_field(&f, Vec3::ZERO, h, [n; 3], 0.0);
            let s = t.elapsed().as_secs_f64();
            println!(
                "{{\"case\": \"schwarz_p_isosurface\", \"n\": {n}, \"total_s\": {s:.3}, \"vertices\": {}, \"triangles\": {}, \"area\": {:.5}, \"triangles_per_s\": {:.0}, \"peak_rss_mb\": {:.0}}}",
                mesh.positions.len(),
                mesh.triangles.len(),
                mesh.area(),
                mesh.triangles.len() as f64 / s,
                geom::process::peak_rss_mb()
            );
        }
        Some("schwarz-p-split") if args.len() == 2 => {
            let n: usize = args[1].parse().expect(usage);
            let f = SchwarzP {
                period: 1.0,
                level: 0.0,
            };
            let h = 2.0 / (n - 1) as f32;
            let t = Instant::now();
            let grid = f.sample(None, Vec3::ZERO, h, [n; 3]);
            let s_sample = t.elapsed().as_secs_f64();
            let t = Instant::now();
            let mesh = geom::isosurface::extract(&grid, 0.0);
            let s_mc = t.elapsed().as_secs_f64();
            println!(
                "{{\"case\": \"schwarz_p_isosurface_split\", \"n\": {n}, \"sample_s\": {s_sample:.3}, \"extract_s\": {s_mc:.3}, \"vertices\": {}, \"triangles\": {}, \"area\": {:.5}, \"peak_rss_mb\": {:.0}}}",
                mesh.positions.len(),
                mesh.triangles.len(),
                mesh.area(),
                geom::process::peak_rss_mb()
            );
        }
        _ => {
            eprintln!("{usage}");
            std::process::exit(2);
        }
    }
}
