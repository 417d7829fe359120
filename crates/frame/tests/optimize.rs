//! The saddle-point algorithm: analytic ∂Q against finite differences, and on a cube frame
//! λ*_min rising without a fall, within the budget, the bounds and the shape.

mod common;

use fem::beam::BeamMaterial;
use frame::initial::{FrameModel, InitialOptions, initial_frame};
use frame::optimize::{
    OptimizeError, OptimizeOptions, optimize, rayleigh, rayleigh_gradient, volume,
};
use frame::stiffness::smallest_mode;
use geom::bvh::MeshBvh;
use geom::glam::DVec3;

fn cube_frame() -> (MeshBvh, FrameModel, InitialOptions) {
    let bvh = MeshBvh::new(geom::Mesh::cube(20.0));
    let o = InitialOptions {
        sites: 120,
        lloyd_iterations: 8,
        samples_per_site: 30,
        ..InitialOptions::default()
    };
    let (m, _) = initial_frame(&bvh, &o).unwrap();
    (bvh, m, o)
}

/// ∂Q/∂r and ∂Q/∂v against central differences, at radii off their bounds.
#[test]
fn analytic_rayleigh_gradients_match_finite_differences() {
    let (_, mut m, _) = cube_frame();
    for (j, r) in m.radii.iter_mut().enumerate() {
        *r *= 1.0 + 0.5 * ((j * 37 % 11) as f64 / 11.0);
    }
    let mat = BeamMaterial::isotropic(2000.0, 0.35);
    let (_, u) = smallest_mode(&m, mat).unwrap();
    let (dr, dv) = rayleigh_gradient(&m, mat, &u).unwrap();
    let q = |m: &FrameModel| rayleigh(m, mat, &u).unwrap();
    let scale = dr.iter().map(|g| g.abs()).fold(0.0, f64::max);
    for j in (0..m.beams.len()).step_by(m.beams.len() / 15) {
        let h = 1e-5 * m.radii[j];
        let (mut a, mut b) = (m.clone(), m.clone());
        a.radii[j] += h;
        b.radii[j] -= h;
        let fd = (q(&a) - q(&b)) / (2.0 * h);
        assert!(
            (fd - dr[j]).abs() <= 1e-5 * dr[j].abs().max(1e-3 * scale),
            "beam {j}: ∂Q/∂r = {} analytic, {fd} by differences",
            dr[j]
        );
    }
    let vscale = dv.iter().flatten().map(|g| g.abs()).fold(0.0, f64::max);
    for i in (0..m.nodes.len()).filter(|&i| !m.on_surface[i]).step_by(7) {
        for k in 0..3 {
            let h = 1e-5;
            let (mut a, mut b) = (m.clone(), m.clone());
            a.nodes[i][k] += h;
            b.nodes[i][k] -= h;
            let fd = (q(&a) - q(&b)) / (2.0 * h);
            assert!(
                (fd - dv[i][k]).abs() <= 1e-5 * dv[i][k].abs().max(1e-3 * vscale),
                "node {i}, axis {k}: ∂Q/∂v = {} analytic, {fd} by differences",
                dv[i][k]
            );
        }
    }
}

#[test]
fn optimisation_raises_lambda_within_budget_bounds_and_shape() {
    let (bvh, m0, io) = cube_frame();
    let budget = 1.6 * volume(&m0);
    let o = OptimizeOptions {
        budget_mm3: budget,
        max_outer: 12,
        ..OptimizeOptions::default()
    };
    let r = optimize(&bvh, m0.clone(), io.r_min, io.slenderness, &o).unwrap();
    assert!(
        r.lambda_final > 1.2 * r.lambda_initial,
        "λ*_min {} → {}",
        r.lambda_initial,
        r.lambda_final
    );
    let mut prev = r.lambda_initial;
    for it in &r.history {
        assert!(
            it.lambda >= prev * (1.0 - o.eps),
            "λ*_min fell: {prev} → {}",
            it.lambda
        );
        assert!(
            it.volume <= budget * (1.0 + 1e-9),
            "volume {} over {budget}",
            it.volume
        );
        prev = it.lambda;
    }
    let m = &r.model;
    assert!(volume(m) <= budget * (1.0 + 1e-9));
    for j in 0..m.beams.len() {
        let [a, b] = m.beams[j].map(|v| DVec3::from(m.nodes[v as usize]));
        let l = (a - b).length();
        let eta = (l / io.slenderness).max(io.r_min);
        assert!(
            m.radii[j] >= eta * (1.0 - 1e-12) && m.radii[j] <= o.r_max,
            "beam {j}: r = {}",
            m.radii[j]
        );
        if !m.beam_on_surface[j] {
            for s in 1..=o.test_points {
                let t = s as f64 / (o.test_points + 1) as f64;
                assert!(
                    bvh.inside((a + (b - a) * t).as_vec3()),
                    "beam {j} leaves the shape"
                );
            }
        }
    }
    for i in 0..m.nodes.len() {
        if m.on_surface[i] {
            assert_eq!(m.nodes[i], m0.nodes[i], "surface node {i} moved");
        }
    }
    // The eigen-solve agrees with the reported λ.
    let (l, _) = smallest_mode(m, o.material).unwrap();
    assert!((l - r.lambda_final).abs() <= 1e-9 * l);
}

#[test]
fn a_budget_below_the_thinnest_frame_is_refused() {
    let (bvh, m, io) = cube_frame();
    let o = OptimizeOptions {
        budget_mm3: 0.5 * volume(&m),
        ..OptimizeOptions::default()
    };
    let r = optimize(&bvh, m, io.r_min, io.slenderness, &o);
    assert!(matches!(r, Err(OptimizeError::Budget { .. })), "{r:?}");
}

/// The paper's Table 1 on the two embedded models: under 4000 random equilibrated loads of
/// 10 N, the optimised frame's largest deformation is at least 10 % below the uniform frame's
/// of the same volume (the paper: 6–35 %; 13.7 % on the torus here since the surface beams
/// are modelled as the shell strips they print, which stiffens the uniform frame too), and no
/// load exceeds the eigen-mode's worst case.
#[test]
fn the_optimised_frame_deforms_less_than_the_uniform_one_on_two_models() {
    use frame::infill::{FrameInfill, FrameOptions};
    for (model, sites, fraction) in [("spot.obj", 80, 0.35), ("torus.obj", 60, 0.5)] {
        let mesh = common::asset(model);
        let bvh = std::sync::Arc::new(MeshBvh::new(mesh));
        let o = FrameOptions {
            material_fraction: fraction,
            initial: InitialOptions {
                sites,
                ..InitialOptions::default()
            },
            // Table 2 is checked end to end in the slicer's tests; small here.
            solid_fem: {
                let mut s = frame::solid_fem::SolidFemOptions {
                    loads: 1,
                    ..Default::default()
                };
                s.judge.max_elements = 8000;
                s
            },
            ..FrameOptions::default()
        };
        let f = FrameInfill::new(bvh, &o, None, &|_| {}).unwrap();
        let r = f.report();
        let (u, opt) = (r.uniform, r.optimised);
        assert!(
            opt.max_deformation_mm <= 0.9 * u.max_deformation_mm,
            "{model}: max deformation {} optimised vs {} uniform",
            opt.max_deformation_mm,
            u.max_deformation_mm
        );
        for d in [u, opt] {
            assert!(
                d.max_deformation_mm <= d.worst_case_deformation_mm * (1.0 + 1e-9),
                "{model}: {d:?}"
            );
        }
        assert!(
            (r.volume_fraction - fraction).abs() < 0.01 * fraction,
            "{model}: {}",
            r.volume_fraction
        );
    }
}

/// The clean-up merges the ends of a too-short strut and drops thin struts that carry little,
/// keeping the frame connected, inside the shape and λ*_min within ε.
#[test]
fn the_clean_up_merges_short_struts_and_drops_idle_ones() {
    use frame::cleanup::{CleanupOptions, clean};
    let (bvh, m0, io) = cube_frame();
    let o = OptimizeOptions {
        budget_mm3: 1.6 * volume(&m0),
        max_outer: 12,
        ..OptimizeOptions::default()
    };
    let mut m = optimize(&bvh, m0, io.r_min, io.slenderness, &o)
        .unwrap()
        .model;
    // Bring one interior strut's ends within 1 mm of each other.
    let j = (0..m.beams.len())
        .find(|&j| {
            let [a, b] = m.beams[j];
            !m.on_surface[a as usize] && !m.on_surface[b as usize]
        })
        .unwrap();
    let [a, b] = m.beams[j];
    let (pa, pb) = (
        DVec3::from(m.nodes[a as usize]),
        DVec3::from(m.nodes[b as usize]),
    );
    m.nodes[b as usize] = (pa + (pb - pa).normalize() * 0.5).to_array();
    let co = CleanupOptions {
        min_length: 1.6,
        eps: 0.01,
        r_min: io.r_min,
        slenderness: io.slenderness,
        test_points: o.test_points,
    };
    let (c, r) = clean(&bvh, m.clone(), o.material, &co).unwrap();
    assert!(
        r.merged >= 1 && c.nodes.len() == m.nodes.len() - r.merged,
        "{r:?}"
    );
    assert!(r.dropped > 0, "{r:?}");
    assert!(c.beams.len() + r.dropped <= m.beams.len());
    assert!(r.lambda_after >= r.lambda_before * (1.0 - co.eps), "{r:?}");
    let (l, _) = smallest_mode(&c, o.material).unwrap();
    assert!((l - r.lambda_after).abs() <= 1e-9 * l);
    for j in 0..c.beams.len() {
        let [a, b] = c.beams[j].map(|v| DVec3::from(c.nodes[v as usize]));
        assert!(
            (a - b).length() >= 1.6 || c.beam_on_surface[j],
            "a short strut is left"
        );
        if !c.beam_on_surface[j] {
            for s in 1..=o.test_points {
                let t = s as f64 / (o.test_points + 1) as f64;
                assert!(
                    bvh.inside((a + (b - a) * t).as_vec3()),
                    "strut {j} leaves the shape"
                );
            }
        }
    }
}

/// A cancel asked once the optimisation has started stops the design inside it (at its next
/// outer iteration, before any later stage is announced) with `Cancelled`, and nothing is
/// made.
#[test]
fn a_cancel_during_the_optimisation_stops_the_frame_design() {
    use frame::infill::{FrameInfill, FrameInfillError, FrameOptions};
    use std::sync::Arc;
    use std::sync::atomic::{AtomicBool, Ordering};
    let started = Arc::new(AtomicBool::new(false));
    let asked = started.clone();
    let o = FrameOptions {
        material_fraction: 0.4,
        initial: InitialOptions {
            sites: 60,
            ..InitialOptions::default()
        },
        cancel: geom::process::Cancel::new(move || asked.load(Ordering::SeqCst)),
        ..FrameOptions::default()
    };
    let stages = std::sync::Mutex::new(Vec::new());
    let told = |stage: &str| {
        stages.lock().unwrap().push(stage.to_string());
        if stage.starts_with("optimisation") {
            started.store(true, Ordering::SeqCst);
        }
    };
    let bvh = Arc::new(MeshBvh::new(geom::Mesh::cube(20.0)));
    let r = FrameInfill::new(bvh, &o, None, &told);
    assert!(
        matches!(r, Err(FrameInfillError::Cancelled)),
        "{:?}",
        r.err()
    );
    let stages = stages.into_inner().unwrap();
    assert_eq!(stages.len(), 2, "{stages:?}");
    assert!(stages[1].starts_with("optimisation"));
}

/// Table 2's claim with the walls resolved: on spot at half size (30 mm, 60 sites, 55 % by
/// eq. 6, the shell paid for over all of S), the judge at 2 elements across the 0.8 mm struts
/// (h = 0.4 mm) finds the printed frame solid's max deformation under the hollowing's of the
/// same voxel volume, at h and again at 2h, and each solid's answer moves less than 20 %
/// between the two (measured: −5.4 % at h, −6.2 % at 2h; BENCHMARKS).
#[test]
fn with_its_walls_resolved_the_frame_solid_deforms_less_than_the_hollowing() {
    use frame::infill::{FrameInfill, FrameOptions};
    let mut mesh = common::asset("spot.obj");
    mesh.scale(0.5);
    let o = FrameOptions {
        material_fraction: 0.55,
        initial: InitialOptions {
            sites: 60,
            ..InitialOptions::default()
        },
        solid_fem: frame::solid_fem::SolidFemOptions {
            loads: 2,
            ..Default::default()
        },
        ..FrameOptions::default()
    };
    let f = FrameInfill::new(std::sync::Arc::new(MeshBvh::new(mesh)), &o, None, &|_| {}).unwrap();
    let t = &f.report().voxel_fem;
    assert!(t.resolved && (t.voxel_mm - 0.4).abs() < 1e-9, "{t:?}");
    let (h, s) = (&t.uniform_hollowing, &t.optimised);
    assert!(s.max_deformation_mm < h.max_deformation_mm, "{t:?}");
    assert!(
        s.coarse_max_deformation_mm < h.coarse_max_deformation_mm,
        "{t:?}"
    );
    for d in [h, s] {
        assert!(d.max_change < 0.2, "{t:?}");
    }
}
