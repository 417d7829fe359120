//! Foam evaluation speed (BENCHMARKS.md): pixels/s of a 2000×2000 slice at 0.05 mm.
//!
//! ```sh
//! cargo run --release -p foam --example foam_bench -- [--density RHO] [--cell MM] [--radius MM] [--size N]
//! ```
//! Prints the fast CPU path's time (cache building and per-pixel evaluation separately), the
//! literal reference's speed on a 64×64 tile, and the GPU literal kernel's on the same tile.

use foam::FoamParams;
use foam::cells::SliceFoam;
use geom::glam::Vec3;
use rayon::prelude::*;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str, d: f32| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1)?.parse().ok())
            .unwrap_or(d)
    };
    let cell = get("--cell", 3.0);
    let p = FoamParams {
        cell,
        radius: get("--radius", 0.25),
        density: get("--density", 1.0 / (cell * cell * cell)),
        seed: 1,
        period: None,
        grading: None,
    };
    p.check().unwrap();
    let n = get("--size", 2000.0) as usize;
    let px = 0.05f32;
    let z = 17.3;
    let xs: Vec<f32> = (0..n).map(|i| (i as f32 + 0.5) * px).collect();
    let t = Instant::now();
    let mut f = SliceFoam::new(p.clone());
    f.prepare(
        Vec3::new(0.0, 0.0, z),
        Vec3::new(n as f32 * px, n as f32 * px, z),
    );
    let prep = t.elapsed().as_secs_f64();
    let pixels = (n * n) as f64;
    // The slicer's tiled path, with every sample inside the part: one sample per pixel, then
    // 4×4 supersampled grey levels.
    // Cells are built on first use: the first pass pays for them (a lone slice), the others
    // find them built (a slice of a stack, whose cells its neighbours share).
    for (s, pass) in [(1usize, "cold"), (1, "warm"), (4, "warm")] {
        let grid = geom::raster::PixelGrid {
            origin: geom::glam::DVec2::ZERO,
            pixel: px as f64,
            width: n,
            height: n,
            supersample: s,
        };
        let inside = geom::raster::SampleRows {
            width: n,
            supersample: s,
            runs: vec![vec![(0, (n * s) as u32)]; n * s],
        };
        let t = Instant::now();
        let c = f
            .coverage(&grid, z as f64, &inside, &foam::slice::Skin::None, None)
            .expect("prepared above");
        let eval = t.elapsed().as_secs_f64();
        let solid = c.infill.iter().map(|&v| v as f64).sum::<f64>() / (s * s) as f64;
        println!(
            "fast CPU tiled ({} threads, {pass}), {s}×{s} samples/pixel: ρ = {:.4}/mm³, {n}×{n} px: seeds {prep:.3} s + pixels {eval:.3} s = {:.1} M px/s overall, {:.1} M px/s per-pixel phase; solid {:.1} %",
            rayon::current_num_threads(),
            p.density,
            pixels / (prep + eval) / 1e6,
            pixels / eval / 1e6,
            100.0 * solid / pixels
        );
    }
    let t = Instant::now();
    let solid: usize = (0..n)
        .into_par_iter()
        .map(|j| {
            let mut out = vec![false; n];
            f.eval_row((j as f32 + 0.5) * px, z, &xs, &mut out)
                .expect("prepared above");
            out.iter().filter(|&&s| s).count()
        })
        .sum();
    let eval = t.elapsed().as_secs_f64();
    println!(
        "fast CPU per point (eval_row): {:.1} M px/s per-pixel phase; solid {:.1} %",
        pixels / eval / 1e6,
        100.0 * solid as f64 / pixels
    );
    let tile: Vec<f32> = xs[..64].to_vec();
    // The literal reference costs O(|N|²) a pixel: timed at one seed per cell only.
    let low = p.density <= 1.0001 / (cell * cell * cell);
    if low {
        let t = Instant::now();
        let pr = &p;
        let _: usize = tile
            .par_iter()
            .flat_map(|&y| {
                tile.par_iter()
                    .map(move |&x| foam::eval::eval_reference(pr, Vec3::new(x, y, z)) as usize)
            })
            .sum();
        let r = t.elapsed().as_secs_f64();
        println!(
            "reference (Algorithm 1 literally, {} threads): {:.3} M px/s on a 64×64 tile",
            rayon::current_num_threads(),
            4096.0 / r / 1e6
        );
    }
    match geom::gpu::Gpu::get() {
        Ok(g) => {
            if low {
                let _ = foam::gpu::eval_slice(g, &p, &tile, &tile, z); // compile the pipeline
                let t = Instant::now();
                match foam::gpu::eval_slice(g, &p, &tile, &tile, z) {
                    Ok(_) => println!(
                        "GPU literal kernel on {}: {:.3} M px/s on a 64×64 tile",
                        g.info.name,
                        4096.0 / t.elapsed().as_secs_f64() / 1e6
                    ),
                    Err(e) => println!("GPU literal kernel: {e}"),
                }
            }
            // The fast path: tiles gathered on the CPU, every sample counted on the GPU.
            let grid = geom::raster::PixelGrid {
                origin: geom::glam::DVec2::ZERO,
                pixel: px as f64,
                width: n,
                height: n,
                supersample: 1,
            };
            let inside = geom::raster::SampleRows {
                width: n,
                supersample: 1,
                runs: vec![vec![(0, n as u32)]; n],
            };
            let none = foam::slice::Skin::None;
            let _ = f.coverage_on(Some(g), &grid, z as f64, &inside, &none, None);
            let t = Instant::now();
            match f.coverage_on(Some(g), &grid, z as f64, &inside, &none, None) {
                Ok(_) => println!(
                    "GPU fast path on {}: {n}×{n} px in {:.3} s = {:.1} M px/s (tile gathering on the CPU included)",
                    g.info.name,
                    t.elapsed().as_secs_f64(),
                    pixels / t.elapsed().as_secs_f64() / 1e6
                ),
                Err(e) => println!("GPU fast path: {e}"),
            }
        }
        Err(e) => println!("no GPU: {e}"),
    }
}
