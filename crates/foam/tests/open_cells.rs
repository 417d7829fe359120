//! The foam is open-celled and in one piece (the structure test).

use foam::FoamParams;
use foam::cells::SliceFoam;
use geom::glam::Vec3;
use rayon::prelude::*;

/// Solid flags of an n³ block of voxels of side h from the origin, x fastest.
fn voxels(p: &FoamParams, n: usize, h: f32) -> Vec<bool> {
    let mut f = SliceFoam::new(p.clone());
    f.prepare(Vec3::ZERO, Vec3::splat(n as f32 * h));
    let xs: Vec<f32> = (0..n).map(|i| (i as f32 + 0.5) * h).collect();
    let mut out = vec![false; n * n * n];
    out.par_chunks_mut(n).enumerate().for_each(|(r, row)| {
        let (j, k) = (r % n, r / n);
        f.eval_row((j as f32 + 0.5) * h, (k as f32 + 0.5) * h, &xs, row)
            .unwrap();
    });
    out
}

/// Connected components of the voxels where `mask` equals `value` (6- or 26-connectivity):
/// for each, (size, touches the block's faces).
fn components(mask: &[bool], n: usize, value: bool, full: bool) -> Vec<(usize, bool)> {
    let mut label = vec![u32::MAX; mask.len()];
    let mut out = Vec::new();
    let mut stack = Vec::new();
    for start in 0..mask.len() {
        if mask[start] != value || label[start] != u32::MAX {
            continue;
        }
        let id = out.len() as u32;
        let (mut size, mut face) = (0usize, false);
        label[start] = id;
        stack.push(start);
        while let Some(v) = stack.pop() {
            size += 1;
            let (i, j, k) = ((v % n) as i64, (v / n % n) as i64, (v / (n * n)) as i64);
            face |= [i, j, k].iter().any(|&c| c == 0 || c == n as i64 - 1);
            for dk in -1i64..=1 {
                for dj in -1i64..=1 {
                    for di in -1i64..=1 {
                        let nz = (di != 0) as u8 + (dj != 0) as u8 + (dk != 0) as u8;
                        if nz == 0 || (!full && nz > 1) {
                            continue;
                        }
                        let (a, b, c) = (i + di, j + dj, k + dk);
                        if a < 0
                            || b < 0
                            || c < 0
                            || a >= n as i64
                            || b >= n as i64
                            || c >= n as i64
                        {
                            continue;
                        }
                        let w = (c as usize * n + b as usize) * n + a as usize;
                        if mask[w] == value && label[w] == u32::MAX {
                            label[w] = id;
                            stack.push(w);
                        }
                    }
                }
            }
        }
        out.push((size, face));
    }
    out
}

#[test]
fn open_cells_and_one_solid_piece() {
    // A 40 mm block at 0.1 mm voxels (64 M voxels, ~30 s on 2 cores), relative volume well
    // below 0.5.
    let (n, h) = (400, 0.1f32);
    let p = FoamParams {
        cell: 3.0,
        radius: 0.25,
        density: 1.0 / 27.0,
        seed: 11,
        period: None,
        grading: None,
    };
    let v = voxels(&p, n, h);
    let solid = v.iter().filter(|&&s| s).count();
    let fraction = solid as f64 / v.len() as f64;
    assert!(
        fraction > 0.02 && fraction < 0.5,
        "relative volume {fraction}"
    );
    // Void (6-connected, dual of 26-connected solid): pockets not reaching the outside.
    let void = components(&v, n, false, false);
    let enclosed: usize = void.iter().filter(|c| !c.1).map(|c| c.0).sum();
    let void_total: usize = void.iter().map(|c| c.0).sum();
    assert!(
        enclosed as f64 <= 0.01 * void_total as f64,
        "{enclosed} of {void_total} void voxels enclosed"
    );
    // Solid (26-connected): one piece, apart from beam stubs cut off by the block's faces.
    let parts = components(&v, n, true, true);
    let largest = parts.iter().map(|c| c.0).max().unwrap();
    let stray: Vec<&(usize, bool)> = parts.iter().filter(|c| c.0 != largest && !c.1).collect();
    assert!(
        stray.is_empty(),
        "{} solid fragments float inside the block: {:?}",
        stray.len(),
        &stray[..stray.len().min(5)]
    );
    assert!(
        largest as f64 > 0.9 * solid as f64,
        "the main piece holds only {largest} of {solid} voxels"
    );
}
