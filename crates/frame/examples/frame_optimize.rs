//! Optimises a model's frame and compares it with the uniform-radius frame of the same volume
//! under random equilibrated loads (the paper's Table 1), printing λ*_min per iteration.
//!
//! `cargo run --release -p frame --example frame_optimize -- assets/spot.obj 1000 0.2`
//! (model, sites, material fraction of the solid volume)

use frame::initial::{FrameModel, InitialOptions, initial_frame};
use frame::optimize::{OptimizeOptions, optimize, volume};
use frame::stiffness::{beams, smallest_mode};
use std::time::Instant;

/// Mean and max ‖D‖ (mm) over `n` random loads of 10 N in all on the surface nodes, with zero
/// net force and moment (the rigid motions projected out of load and displacement).
fn deformations(m: &FrameModel, mat: fem::beam::BeamMaterial, n: usize) -> (f64, f64) {
    let f = beams(m, mat);
    let dofs = f.n_dofs();
    let mut basis: Vec<Vec<f64>> = Vec::new();
    for mut v in fem::eigen::rigid_modes(&m.nodes, true) {
        for b in &basis {
            let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
        }
        let l = v.iter().map(|x| x * x).sum::<f64>().sqrt();
        v.iter_mut().for_each(|x| *x /= l);
        basis.push(v);
    }
    let project = |v: &mut Vec<f64>| {
        for b in &basis {
            let d: f64 = v.iter().zip(b).map(|(x, y)| x * y).sum();
            v.iter_mut().zip(b).for_each(|(x, y)| *x -= d * y);
        }
    };
    let mut held = vec![false; dofs];
    held[..6].iter_mut().for_each(|h| *h = true);
    let mut s = 99u64;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    let (mut sum, mut max) = (0.0, 0.0f64);
    for _ in 0..n {
        let mut load: Vec<f64> = (0..dofs)
            .map(|k| {
                if k % 6 < 3 && m.on_surface[k / 6] {
                    rnd()
                } else {
                    0.0
                }
            })
            .collect();
        project(&mut load);
        let scale = 10.0 / norm(&load);
        load.iter_mut().for_each(|x| *x *= scale);
        let mut d = f.solve(&held, &load).expect("a rigid frame");
        project(&mut d);
        sum += norm(&d);
        max = max.max(norm(&d));
    }
    (sum / n as f64, max)
}

fn main() {
    let mut args = std::env::args().skip(1);
    let model = args.next().unwrap_or_else(|| "assets/spot.obj".into());
    let sites: usize = args.next().map_or(1000, |a| a.parse().expect("sites"));
    let fraction: f64 = args.next().map_or(0.2, |a| a.parse().expect("a fraction"));
    let mesh = geom::io::load(
        std::path::Path::new(&model),
        &geom::io::LoadOptions::default(),
    )
    .expect("a closed mesh");
    let solid = mesh.signed_volume();
    let bvh = geom::bvh::MeshBvh::new(mesh);
    let io = InitialOptions {
        sites,
        ..InitialOptions::default()
    };
    let t = Instant::now();
    let (m0, _) = initial_frame(&bvh, &io).expect("an initial frame");
    let t_init = t.elapsed().as_secs_f64();
    let o = OptimizeOptions {
        budget_mm3: fraction * solid,
        ..OptimizeOptions::default()
    };
    let t = Instant::now();
    let r = optimize(&bvh, m0.clone(), io.r_min, io.slenderness, &o).expect("optimised");
    let t_opt = t.elapsed().as_secs_f64();
    for (k, it) in r.history.iter().enumerate() {
        println!(
            "iteration {k}: λ*_min {:.5e} N/mm, volume {:.1} mm³{}",
            it.lambda,
            it.volume,
            if it.accepted { "" } else { " (refused)" }
        );
    }
    // The uniform frame of the same volume.
    let v = volume(&r.model);
    let mut uniform = m0.clone();
    let (mut lo, mut hi) = (1e-3, 10.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        uniform.radii.iter_mut().for_each(|x| *x = mid);
        if volume(&uniform) > v {
            hi = mid
        } else {
            lo = mid
        }
    }
    uniform.radii.iter_mut().for_each(|x| *x = lo);
    let (lu, _) = smallest_mode(&uniform, o.material).unwrap();
    let (mean_u, max_u) = deformations(&uniform, o.material, 400);
    let (mean_o, max_o) = deformations(&r.model, o.material, 400);
    println!(
        "{model}: {sites} sites, budget {:.0} % of {solid:.0} mm³ = {:.0} mm³ (used {v:.0}); initial frame {t_init:.2} s, optimisation {t_opt:.2} s in {} iterations\n  λ*_min: initial {:.4e}, optimised {:.4e}, uniform r = {lo:.3} mm of the same volume {lu:.4e} N/mm\n  400 random 10 N loads: uniform mean {mean_u:.4} max {max_u:.4} mm; optimised mean {mean_o:.4} max {max_o:.4} mm ({:+.1} % max); worst case 10/λ: uniform {:.4}, optimised {:.4} mm",
        100.0 * fraction,
        fraction * solid,
        r.history.len(),
        r.lambda_initial,
        r.lambda_final,
        100.0 * (max_o / max_u - 1.0),
        10.0 / lu,
        10.0 / r.lambda_final
    );
}
