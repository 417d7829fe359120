//! Regenerates `assets/foam_modulus_table.json` (§4 of the foam paper): homogenize periodic
//! foam cells over (ρ, τ) and realizations, fit E(ρ, τ), invert at τ_min.
//!
//! ```sh
//! cargo run --release -p foam --features calibrate --example foam_calibrate -- [--voxels 60] [--period 3] [--cell 5] \
//!     [--realizations 2] [--rhos A,B,..] [--taus A,B,..] [--merge OLD.json] \
//!     [--out assets/foam_modulus_table.json]
//! cargo run --release -p foam --features calibrate --example foam_calibrate -- --isotropy-study [--cell 3]
//! ```
//! `--isotropy-study` prints the isotropy error of one seed per cell at τ_min against the
//! periodic cell's size (2, 3, 4 coarse cells a side at the same voxel size).

use foam::FoamParams;
use foam::calibrate::{eval_polynomial, fit_polynomial, gibson_ashby, homogenize_cell};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let get = |k: &str, d: f64| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1)?.parse().ok())
            .unwrap_or(d)
    };
    let voxels = get("--voxels", 60.0) as usize;
    let period = get("--period", 3.0) as i32;
    let cell = get("--cell", 5.0) as f32;
    let reals = get("--realizations", 2.0) as u32;
    let tau_min = get("--tau-min", 0.25) as f32;
    let out = args
        .iter()
        .position(|a| a == "--out")
        .and_then(|i| args.get(i + 1).cloned())
        .unwrap_or_else(|| "assets/foam_modulus_table.json".into());
    let rho_min = 1.0 / (cell * cell * cell);
    let rho_max = 1.0 / (2.0 * tau_min).powi(3);
    if args.iter().any(|a| a == "--isotropy-study") {
        isotropy_study(cell, tau_min, reals);
        return;
    }
    let list = |k: &str| -> Option<Vec<f32>> {
        let i = args.iter().position(|a| a == k)?;
        Some(
            args.get(i + 1)?
                .split(',')
                .filter(|x| !x.is_empty())
                .map(|x| x.parse().expect("a number"))
                .collect(),
        )
    };
    // Default: 5 densities × 4 radii, 20 distinct (ρ, τ) for the 15 coefficients of the quartic.
    let rhos: Vec<f32> = list("--rhos").unwrap_or_else(|| {
        (0..5)
            .map(|i| rho_min * (rho_max / 8.0 / rho_min).powf(i as f32 / 4.0))
            .collect()
    });
    let taus = list("--taus")
        .unwrap_or_else(|| vec![tau_min, 1.25 * tau_min, 1.5 * tau_min, 2.0 * tau_min]);
    // Samples of an earlier table (made with other cells) join this run's in the fit.
    let merge = args
        .iter()
        .position(|a| a == "--merge")
        .and_then(|i| args.get(i + 1).cloned());
    let mut samples = Vec::new();
    let mut commands = Vec::new();
    let mut rho_floor = rho_min;
    if let Some(path) = &merge {
        let old: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(path).expect("read --merge"))
                .expect("a table");
        match &old["command"] {
            serde_json::Value::Array(c) => {
                commands.extend(c.iter().filter_map(|c| c.as_str()).map(String::from))
            }
            c => commands.extend(c.as_str().map(String::from)),
        }
        rho_floor = rho_floor.min(old["rho_min"].as_f64().unwrap_or(1.0) as f32);
        for s in old["samples"].as_array().expect("samples") {
            samples.push(foam::calibrate::Sample {
                density: s["rho"].as_f64().unwrap() as f32,
                radius: s["tau"].as_f64().unwrap() as f32,
                seed: s["seed"].as_u64().unwrap() as u32,
                e_rel: s["E_rel"].as_f64().unwrap(),
                volume_fraction: s["volume_fraction"].as_f64().unwrap(),
                isotropy_error: s["isotropy_error"].as_f64().unwrap(),
            });
        }
    }
    let rho_min = rho_floor.min(rho_min);
    let arg_list = |k: &str| {
        args.iter()
            .position(|a| a == k)
            .and_then(|i| args.get(i + 1))
            .map(|v| format!(" {k} {v}"))
            .unwrap_or_default()
    };
    commands.push(format!(
        "cargo run --release -p foam --features calibrate --example foam_calibrate -- --voxels {voxels} --period {period} --cell {cell} --realizations {reals}{}{}{}",
        arg_list("--rhos"), arg_list("--taus"), arg_list("--merge")
    ));
    let t = std::time::Instant::now();
    for &rho in &rhos {
        for &tau in &taus {
            for r in 0..reals {
                let p = FoamParams {
                    cell,
                    radius: tau,
                    density: rho,
                    seed: 1000 + r,
                    period: Some(period),
                    grading: None,
                };
                match homogenize_cell(&p, voxels) {
                    Ok(s) => {
                        eprintln!(
                            "ρ={rho:.4} τ={tau:.3} seed={}: E/Es={:.5} ω={:.4} isotropy error {:.3} ({:.0} s)",
                            s.seed,
                            s.e_rel,
                            s.volume_fraction,
                            s.isotropy_error,
                            t.elapsed().as_secs_f64()
                        );
                        samples.push(s);
                    }
                    Err(e) => eprintln!("ρ={rho} τ={tau}: {e}"),
                }
            }
        }
    }
    let coef = fit_polynomial(&samples);
    let ga = gibson_ashby(&samples);
    // Spread between realizations: max relative deviation from the mean per (ρ, τ).
    let mut spread = 0.0f64;
    let mut points: Vec<(f32, f32)> = samples.iter().map(|s| (s.density, s.radius)).collect();
    points.sort_by(|a, b| a.partial_cmp(b).unwrap());
    points.dedup();
    for &(rho, tau) in &points {
        {
            let e: Vec<f64> = samples
                .iter()
                .filter(|s| s.density == rho && s.radius == tau)
                .map(|s| s.e_rel)
                .collect();
            if e.len() > 1 {
                let m = e.iter().sum::<f64>() / e.len() as f64;
                spread = spread.max(e.iter().map(|x| (x - m).abs() / m).fold(0.0, f64::max));
            }
        }
    }
    // ρ(E) at τ_min: E along ρ on a fine grid, kept while it increases, and only over the
    // sampled densities (the polynomial is not extrapolated).
    let sampled_max = samples.iter().map(|s| s.density).fold(0.0, f32::max);
    let rho_top = rho_max.min(sampled_max) as f64;
    let mut table = Vec::new();
    let mut last = f64::NEG_INFINITY;
    for i in 0..=64 {
        let rho = rho_min as f64 * (rho_top / rho_min as f64).powf(i as f64 / 64.0);
        let e = eval_polynomial(&coef, rho, tau_min as f64);
        if e > last && e > 0.0 {
            table.push([e, rho]);
            last = e;
        }
    }
    let json = serde_json::json!({
        "format": "trabecula-foam-modulus/1",
        "command": commands,
        "cell_mm": cell, "tau_min_mm": tau_min, "rho_min": rho_min, "rho_max": rho_max,
        "solid": { "E": 1.0, "nu": 0.3 }, "voxels": voxels, "period_cells": period,
        "samples": samples.iter().map(|s| serde_json::json!({ "rho": s.density, "tau": s.radius, "seed": s.seed, "E_rel": s.e_rel, "volume_fraction": s.volume_fraction, "isotropy_error": s.isotropy_error })).collect::<Vec<_>>(),
        "polynomial_degree4_coefficients": coef,
        "gibson_ashby": ga.map(|(c, n)| serde_json::json!({ "C": c, "n": n, "paper": { "C": 0.85, "n": 1.95 } })),
        "realization_spread": spread,
        "table_E_rel_to_rho_at_tau_min": table,
    });
    std::fs::write(&out, serde_json::to_string_pretty(&json).unwrap() + "\n")
        .expect("write the table");
    eprintln!(
        "wrote {out}: Gibson–Ashby {ga:?}, realization spread {:.1} %",
        100.0 * spread
    );
}

/// Isotropy error ‖C^I − C^H‖/‖C^H‖ against the size of the periodic cell.
fn isotropy_study(cell: f32, tau: f32, reals: u32) {
    let h = 0.225f32; // voxel, mm (< τ, as the paper's half-diameter rule asks)
    println!(
        "| period (coarse cells) | box (mm) | voxels | isotropy error (mean of {reals}) | E/E_s |"
    );
    println!("|---|---|---|---|---|");
    for period in [2, 3, 4] {
        let size = period as f32 * cell;
        // A multiple of 8, so the multigrid coarsens three times.
        let voxels = ((size / h / 8.0).round() as usize).max(1) * 8;
        let (mut iso, mut e) = (0.0, 0.0);
        for r in 0..reals {
            let p = FoamParams {
                cell,
                radius: tau,
                density: 1.0 / (cell * cell * cell),
                seed: 2000 + r,
                period: Some(period),
                grading: None,
            };
            let s = homogenize_cell(&p, voxels).expect("homogenize");
            iso += s.isotropy_error / reals as f64;
            e += s.e_rel / reals as f64;
        }
        println!(
            "| {period} | {size} | {voxels}³ | {:.1} % | {e:.4} |",
            100.0 * iso
        );
    }
}
