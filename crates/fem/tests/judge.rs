//! The judge against beam theory: the resolution it picks, its convergence figure, and a wall
//! it cannot resolve.

mod cases;

use fem::Element;
use fem::Material;
use fem::judge::{JudgeOptions, Loading, Solid, judge, pick};

const E: f64 = 2000.0;
const NU: f64 = 0.3;

/// The beam [0, l] × [0, b]² of the test material, `inside` its occupancy.
fn beam(l: f64, b: f64, inside: &(dyn Fn([f64; 3]) -> u8 + Sync)) -> Solid<'_> {
    Solid {
        bounds: ([0.0; 3], [l, b, b]),
        material_at: inside,
        materials: vec![Material::new("test", E, NU)],
        voxels: None,
    }
}

/// A slender cantilever (40 × 4 × 4 mm, L/b = 10): the judge measures its wall, and at the
/// h it picks from it the tip deflection is Timoshenko's within 3 %; at 2h the error (against
/// the converged answer, a solve at h/2) is within the coarse answer's Richardson estimate,
/// twice the reported relative change.
#[test]
fn a_slender_cantilever_matches_timoshenko_at_the_resolution_the_judge_picks() {
    let (l, b, f) = (40.0, 4.0, 10.0);
    let inside = |p: [f64; 3]| cases::in_box(p, [l, b, b]) as u8;
    let solid = beam(l, b, &inside);
    // The wall it measures is the beam's side, within a probe voxel.
    let o = JudgeOptions {
        max_elements: 200_000,
        ..Default::default()
    };
    let p = pick(&solid, &o).expect("picked");
    assert!(p.wall_measured && p.resolved, "{p:?}");
    assert!(
        (p.wall_mm - b).abs() < 0.25,
        "measured wall {} mm",
        p.wall_mm
    );
    assert!((p.h_mm - p.wall_mm / 4.0).abs() < 1e-12);
    // Judged on the beam's own side (a measured 3.9 mm would put the end between voxels).
    let case = cases::cantilever_case(l, b, f);
    let o = JudgeOptions {
        wall_mm: Some(b),
        ..o
    };
    let v = judge(&solid, &Loading::Case(&case), &o).expect("judged");
    assert!(v.pick.resolved, "{:?}", v.note);
    assert_eq!(v.fine.h_mm, 1.0);
    let want = cases::timoshenko_tip(l, b, E, NU, f);
    let fine = v.max_displacement.fine;
    assert!(
        (fine / want - 1.0).abs() < 0.03,
        "{fine} mm at h = {} mm against Timoshenko's {want} mm",
        v.fine.h_mm
    );
    // The load's work: the tip force over its end face's mean deflection, Timoshenko's too.
    let c = v.compliance.fine;
    assert!(
        (c / (f * want) - 1.0).abs() < 0.03,
        "compliance {c} N·mm against F δ = {} N·mm",
        f * want
    );
    let converged = judge(
        &solid,
        &Loading::Case(&case),
        &JudgeOptions {
            h_mm: Some(0.5),
            ..o.clone()
        },
    )
    .expect("judged")
    .max_displacement
    .fine;
    let coarse_err = (v.max_displacement.coarse / converged - 1.0).abs();
    assert!(
        coarse_err <= 2.0 * v.max_displacement.change,
        "coarse error {coarse_err} against the estimate {}",
        2.0 * v.max_displacement.change
    );
    // The root's bending stress M c / I = 6 F L / b³, read at element centres off the clamped
    // nodes (half an element in from the surface and one element from the root): a bound,
    // not a convergence claim.
    let sigma = 6.0 * f * l / b.powi(3);
    let vm = v.max_von_mises[0].fine;
    assert!(
        vm > 0.6 * sigma && vm < 1.1 * sigma,
        "{vm} MPa against {sigma}"
    );
}

/// The locking that makes the judge use incompatible modes: the plain trilinear element at
/// the same h is more than 3 % stiff.
#[test]
fn the_trilinear_element_locks_where_the_judges_does_not() {
    let (l, b, f) = (40.0, 4.0, 10.0);
    let inside = |p: [f64; 3]| cases::in_box(p, [l, b, b]) as u8;
    let solid = beam(l, b, &inside);
    let case = cases::cantilever_case(l, b, f);
    let o = JudgeOptions {
        wall_mm: Some(b),
        element: Element::Trilinear,
        ..Default::default()
    };
    let v = judge(&solid, &Loading::Case(&case), &o).expect("judged");
    let want = cases::timoshenko_tip(l, b, E, NU, f);
    assert!(v.max_displacement.fine < 0.97 * want, "{v:?}");
}

/// A 1 mm plate in bending judged at 1 mm voxels (the element budget allows no finer) is
/// flagged as unresolved, with the reason.
#[test]
fn a_thin_plate_at_one_element_across_is_flagged_unresolved() {
    let (w, t) = (24.0, 1.0);
    let inside = |p: [f64; 3]| cases::in_box(p, [w, w, t]) as u8;
    let solid = Solid {
        bounds: ([0.0; 3], [w, w, t]),
        material_at: &inside,
        materials: vec![Material::new("test", E, NU)],
        voxels: None,
    };
    let case = cases::cantilever_case(w, t.max(w), 1.0);
    // The budget of a 1 mm grid over the plate's box (with its margins).
    let o = JudgeOptions {
        max_elements: 26 * 26 * 3,
        wall_mm: Some(t),
        ..Default::default()
    };
    let v = judge(&solid, &Loading::Case(&case), &o).expect("judged");
    assert!(!v.pick.resolved);
    assert!(
        v.pick.elements_across <= 1.0 + 1e-9,
        "{} across",
        v.pick.elements_across
    );
    let note = v.note.expect("a reason");
    assert!(note.contains("budget"), "{note}");
}

/// A piece that no support holds but that the load's region reaches (a wall thinner than h
/// comes apart, as an octet's top does at a coarse h) is dropped and reported, and the load
/// acts on what is left: the verdict is the beam's without the piece, not a load on void.
#[test]
fn a_loaded_piece_that_comes_apart_is_dropped_and_the_load_carried_by_the_rest() {
    let (l, b, f) = (10.0, 2.0, 1.0);
    let beam = |p: [f64; 3]| cases::in_box(p, [l, b, b]);
    let block = |p: [f64; 3]| p[0] > l + 0.5 && p[0] < l + 1.0 && cases::in_box(p, [l + 2.0, b, b]);
    let with_block = |p: [f64; 3]| (beam(p) || block(p)) as u8;
    let alone = |p: [f64; 3]| beam(p) as u8;
    fn solid(inside: &(dyn Fn([f64; 3]) -> u8 + Sync), size: [f64; 3]) -> Solid<'_> {
        Solid {
            bounds: ([0.0; 3], size),
            material_at: inside,
            materials: vec![Material::new("test", E, NU)],
            voxels: None,
        }
    }
    let case = cases::cantilever_case(l, b, f);
    let o = JudgeOptions {
        h_mm: Some(0.5),
        ..Default::default()
    };
    let size = [l + 2.0, b, b];
    let v = judge(&solid(&with_block, size), &Loading::Case(&case), &o).expect("judged");
    let w = judge(&solid(&alone, size), &Loading::Case(&case), &o).expect("judged");
    assert!(
        (v.fine.dropped_mm3 - 0.5 * b * b).abs() < 1e-9,
        "{} mm³",
        v.fine.dropped_mm3
    );
    assert_eq!(w.fine.dropped_mm3, 0.0);
    let (a, c) = (v.max_displacement.fine, w.max_displacement.fine);
    assert!(
        (a / c - 1.0).abs() < 1e-9,
        "{a} mm with the piece, {c} without"
    );
}

/// A stepped cantilever (20 mm of 4 × 4 mm, its second half 4 × 2 mm) has a re-entrant edge
/// at the step, where the elastic stress is singular: its largest element-centre stress
/// changes as much from h = 0.25 to 0.125 mm as from 0.5 to 0.25 (it does not converge),
/// while its mean over a 0.4 mm ball ([`JudgeOptions::average_mm`]) changes less each halving
/// and reads near the ball mean of beam theory's surface stress at the step, 12 F L / b³
/// (0.85 of it for a ball on a linear field's surface). Measured: 28 % then 25 % raw, 15 % then
/// 6.4 % averaged.
#[test]
fn a_stepped_cantilevers_corner_stress_converges_only_when_averaged() {
    let (l, b, f) = (20.0, 4.0, 10.0);
    let inside =
        |p: [f64; 3]| (cases::in_box(p, [l, b, b]) && (p[0] < l / 2.0 || p[2] < b / 2.0)) as u8;
    let solid = beam(l, b, &inside);
    let case = cases::cantilever_case(l, b, f);
    let at = |h, average_mm| {
        let o = JudgeOptions {
            h_mm: Some(h),
            average_mm,
            ..Default::default()
        };
        judge(&solid, &Loading::Case(&case), &o)
            .expect("judged")
            .max_von_mises[0]
    };
    let raw = [at(0.25, None), at(0.125, None)];
    let mean = [at(0.25, Some(0.4)), at(0.125, Some(0.4))];
    let nominal = 12.0 * f * l / b.powi(3);
    eprintln!("raw {raw:?}\naveraged {mean:?}\nnominal {nominal} MPa");
    assert!(
        raw[1].change > 0.15 && raw[1].change > 0.7 * raw[0].change,
        "{raw:?}"
    );
    assert!(
        mean[1].change < 0.1 && mean[1].change < 0.7 * mean[0].change,
        "{mean:?}"
    );
    assert!(
        mean[1].fine > 0.7 * nominal && mean[1].fine < 1.5 * nominal,
        "{} MPa against {nominal}",
        mean[1].fine
    );
}

/// Gravity loads every node, but only the supports and surface loads are the voxel FEM's
/// singular places: the cantilever's own weight (6 mN against the 10 N tip load) leaves its
/// largest stress off the supports and loads as it was, not zero.
#[test]
fn gravity_does_not_put_every_element_at_a_load() {
    let (l, b, f) = (40.0, 4.0, 10.0);
    let inside = |p: [f64; 3]| cases::in_box(p, [l, b, b]) as u8;
    let solid = beam(l, b, &inside);
    let mut case = cases::cantilever_case(l, b, f);
    let o = JudgeOptions {
        h_mm: Some(1.0),
        ..Default::default()
    };
    let without = judge(&solid, &Loading::Case(&case), &o).expect("judged");
    case.gravity_m_s2 = Some([0.0, 0.0, -9.81]);
    let with = judge(&solid, &Loading::Case(&case), &o).expect("judged");
    let (a, c) = (with.max_von_mises[0].fine, without.max_von_mises[0].fine);
    assert!(
        c > 0.0 && (a / c - 1.0).abs() < 0.01,
        "{a} MPa with gravity, {c} without"
    );
}
