//! Beam elements against closed forms and finite differences.

use fem::beam::{BeamMaterial, Frame, d_stiffness_d_position, d_stiffness_d_radius, stiffness};
use std::f64::consts::PI;

const M: BeamMaterial = BeamMaterial {
    e: 2000.0,
    g: 750.0,
    timoshenko: None,
};

/// A cantilever of one beam from p1 (clamped) to p2 with tip load f (6 components).
fn cantilever(p1: [f64; 3], p2: [f64; 3], r: f64, f: [f64; 6]) -> Vec<f64> {
    let frame = Frame {
        nodes: vec![p1, p2],
        beams: vec![(0, 1, r)],
        material: Some(M),
    };
    let held: Vec<bool> = (0..12).map(|d| d < 6).collect();
    let mut load = vec![0.0; 12];
    load[6..].copy_from_slice(&f);
    frame.solve(&held, &load).unwrap()
}

fn unit(v: [f64; 3]) -> [f64; 3] {
    let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
    v.map(|x| x / n)
}
fn dot(a: &[f64], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}
fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}
fn close(a: f64, b: f64) {
    assert!((a - b).abs() <= 1e-9 * b.abs(), "{a} vs {b}");
}

#[test]
fn closed_forms_for_an_oblique_cantilever() {
    let (p1, r) = ([1.0, -2.0, 0.5], 0.8);
    let e1 = unit([3.0, 1.0, -2.0]);
    let l = 37.0;
    let p2 = [p1[0] + l * e1[0], p1[1] + l * e1[1], p1[2] + l * e1[2]];
    let (a, i, j) = (PI * r * r, PI * r.powi(4) / 4.0, PI * r.powi(4) / 2.0);
    let n = unit(cross(e1, [0.0, 0.0, 1.0])); // ⊥ e1
    let (p, t, mm) = (3.0, 5.0, 7.0);

    let u = cantilever(p1, p2, r, [p * e1[0], p * e1[1], p * e1[2], 0.0, 0.0, 0.0]);
    close(dot(&u[6..], e1), p * l / (M.e * a)); // PL/EA
    let u = cantilever(p1, p2, r, [0.0, 0.0, 0.0, t * e1[0], t * e1[1], t * e1[2]]);
    close(dot(&u[9..], e1), t * l / (M.g * j)); // TL/GJ
    let u = cantilever(p1, p2, r, [p * n[0], p * n[1], p * n[2], 0.0, 0.0, 0.0]);
    close(dot(&u[6..], n), p * l.powi(3) / (3.0 * M.e * i)); // PL³/3EI
    let u = cantilever(p1, p2, r, [0.0, 0.0, 0.0, mm * n[0], mm * n[1], mm * n[2]]);
    close(dot(&u[6..], cross(n, e1)), mm * l * l / (2.0 * M.e * i)); // ML²/2EI
    close(dot(&u[9..], n), mm * l / (M.e * i));
}

fn max_rel_diff(a: &[[f64; 12]; 12], b: &[[f64; 12]; 12]) -> f64 {
    let scale = b.iter().flatten().fold(0.0f64, |m, x| m.max(x.abs()));
    a.iter()
        .flatten()
        .zip(b.iter().flatten())
        .fold(0.0f64, |m, (x, y)| m.max((x - y).abs()))
        / scale
}

#[test]
fn analytic_derivatives_match_central_differences() {
    let (p1, p2, r) = ([0.3, 1.0, -0.7], [4.0, 2.5, 1.9], 0.35);
    let h = 1e-5;
    let fd = |f: &dyn Fn(f64) -> [[f64; 12]; 12]| -> [[f64; 12]; 12] {
        let (a, b) = (f(h), f(-h));
        std::array::from_fn(|i| std::array::from_fn(|j| (a[i][j] - b[i][j]) / (2.0 * h)))
    };
    let dr = fd(&|e| stiffness(M, p1, p2, r + e));
    assert!(max_rel_diff(&d_stiffness_d_radius(M, p1, p2, r), &dr) < 1e-5);
    for end in 0..2 {
        for a in 0..3 {
            let mut d = [0.0; 3];
            d[a] = 1.0;
            let num = fd(&|e| {
                let (mut q1, mut q2) = (p1, p2);
                if end == 0 {
                    q1[a] += e
                } else {
                    q2[a] += e
                }
                stiffness(M, q1, q2, r)
            });
            let err = max_rel_diff(&d_stiffness_d_position(M, p1, p2, r, end, d), &num);
            assert!(err < 1e-5, "end {end} axis {a}: {err}");
        }
    }
}

#[test]
fn frame_energy_gradients_match_finite_differences() {
    // A small space frame: a tetrahedron of beams on three held corners.
    let nodes = vec![
        [0.0, 0.0, 0.0],
        [10.0, 0.0, 0.0],
        [0.0, 10.0, 0.0],
        [3.0, 3.0, 8.0],
    ];
    let beams = vec![
        (0, 1, 0.5),
        (1, 2, 0.6),
        (2, 0, 0.55),
        (0, 3, 0.4),
        (1, 3, 0.45),
        (2, 3, 0.5),
    ];
    let frame = Frame {
        nodes,
        beams,
        material: Some(M),
    };
    let held: Vec<bool> = (0..24).map(|d| d < 18).collect();
    let mut f = vec![0.0; 24];
    f[18..21].copy_from_slice(&[1.0, -2.0, -3.0]);
    let u = frame.solve(&held, &f).unwrap();
    let energy = |fr: &Frame| {
        let k = fr.stiffness().unwrap();
        let ku = &k * &sprs::CsVec::new(24, (0..24).collect(), u.clone());
        ku.iter().map(|(i, v)| v * u[i]).sum::<f64>()
    };
    let h = 1e-6;
    let gr = frame.d_energy_d_radius(&u).unwrap();
    for b in 0..frame.beams.len() {
        let (mut a, mut c) = (frame.clone(), frame.clone());
        a.beams[b].2 += h;
        c.beams[b].2 -= h;
        let num = (energy(&a) - energy(&c)) / (2.0 * h);
        assert!(
            (gr[b] - num).abs() <= 1e-5 * num.abs(),
            "beam {b}: {} vs {num}",
            gr[b]
        );
    }
    let gp = frame.d_energy_d_positions(&u).unwrap();
    for n in 0..4 {
        for a in 0..3 {
            let (mut p, mut q) = (frame.clone(), frame.clone());
            p.nodes[n][a] += h;
            q.nodes[n][a] -= h;
            let num = (energy(&p) - energy(&q)) / (2.0 * h);
            assert!(
                (gp[n][a] - num).abs() <= 1e-5 * num.abs().max(1e-3 * gr[0].abs()),
                "node {n} axis {a}: {} vs {num}",
                gp[n][a]
            );
        }
    }
}

#[test]
fn bad_frames_are_errors() {
    let f = Frame {
        nodes: vec![[0.0; 3], [0.0; 3]],
        beams: vec![(0, 1, 1.0)],
        material: Some(M),
    };
    assert!(matches!(
        f.stiffness(),
        Err(fem::beam::FrameError::BadBeam { beam: 0, .. })
    ));
    let f = Frame {
        nodes: vec![[0.0; 3], [1.0, 0.0, 0.0]],
        beams: vec![(0, 1, 1.0)],
        material: Some(M),
    };
    assert_eq!(
        f.solve(&[false; 12], &[0.0; 12]),
        Err(fem::beam::FrameError::Singular)
    );
}

#[test]
fn timoshenko_tip_deflection_and_its_derivatives() {
    // Short, thick beam: shear matters. δ = PL³/3EI + PL/(κGA).
    let m = BeamMaterial::isotropic_timoshenko(2000.0, 0.3);
    let (r, l, p) = (2.0, 10.0, 3.0);
    let frame = Frame {
        nodes: vec![[0.0; 3], [0.0, l, 0.0]],
        beams: vec![(0, 1, r)],
        material: Some(m),
    };
    let held: Vec<bool> = (0..12).map(|d| d < 6).collect();
    let mut f = vec![0.0; 12];
    f[8] = p; // +z at the tip
    let u = frame.solve(&held, &f).unwrap();
    let (a, i, kappa) = (PI * r * r, PI * r.powi(4) / 4.0, m.timoshenko.unwrap());
    let want = p * l.powi(3) / (3.0 * m.e * i) + p * l / (kappa * m.g * a);
    close(u[8], want);
    assert!(
        want > 1.05 * p * l.powi(3) / (3.0 * m.e * i),
        "shear should matter here"
    );
    // Derivatives still exact.
    let (p1, p2, r) = ([0.3, 1.0, -0.7], [4.0, 2.5, 1.9], 0.9);
    let h = 1e-5;
    let fd = |f: &dyn Fn(f64) -> [[f64; 12]; 12]| -> [[f64; 12]; 12] {
        let (a, b) = (f(h), f(-h));
        std::array::from_fn(|i| std::array::from_fn(|j| (a[i][j] - b[i][j]) / (2.0 * h)))
    };
    assert!(
        max_rel_diff(
            &d_stiffness_d_radius(m, p1, p2, r),
            &fd(&|e| stiffness(m, p1, p2, r + e))
        ) < 1e-5
    );
    for end in 0..2 {
        for ax in 0..3 {
            let mut d = [0.0; 3];
            d[ax] = 1.0;
            let num = fd(&|e| {
                let (mut q1, mut q2) = (p1, p2);
                if end == 0 {
                    q1[ax] += e
                } else {
                    q2[ax] += e
                }
                stiffness(m, q1, q2, r)
            });
            assert!(
                max_rel_diff(&d_stiffness_d_position(m, p1, p2, r, end, d), &num) < 1e-5,
                "end {end} axis {ax}"
            );
        }
    }
}
