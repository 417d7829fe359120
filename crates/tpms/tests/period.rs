//! Eq. 10's pieces on a small uniform design: which zero-set nodes are its control points (weak:
//! a neighbourhood above χ; strong: one below 1.5 MPa; neither in between, nor off TP or
//! outside the part), and the step P := P(1 + kM) with M normalised to 1 at its heart.

use geom::glam::Vec3;
use geom::grid::Grid3;
use tpms::Design;
use tpms::optimize::{lengthen_periods, period_controls};

fn design() -> Design {
    let n = 17 * 17 * 17;
    Design {
        period: Grid3::filled(Vec3::ZERO, 0.5, [17; 3], 8.0f32),
        gamma: vec![1.0; n],
        width: vec![2.0; n],
    }
}

#[test]
fn weak_and_strong_zero_set_nodes_are_the_control_points_of_eq_10() {
    let d = design();
    let g = &d.period;
    let on = tpms::masks::on_zero_set(tpms::Surface::SchwarzP, &d);
    let inside = vec![true; g.data.len()];
    // 10 MPa everywhere (neither weak nor strong), 30 MPa around x = 1 mm, 1 MPa for x > 6 mm.
    let vm: Vec<f32> = (0..g.data.len())
        .map(|e| match e % 17 {
            2 => 30.0,
            13.. => 1.0,
            _ => 10.0,
        })
        .collect();
    let both = period_controls(&d, &on, &inside, &vm, 20.0, 1.5, true);
    let strong = period_controls(&d, &on, &inside, &vm, 20.0, 1.5, false);
    assert!(!strong.is_empty() && both.len() > strong.len());
    // Every control point is on TP; weak ones within the neighbourhood (w/2 = 1 mm, two
    // nodes) of x = 1 mm, strong ones at least as far from the 10 MPa nodes.
    for &e in &both {
        assert!(on[e]);
        let i = e % 17;
        assert!(i <= 4 || i >= 15, "{i}");
    }
    assert!(strong.iter().all(|&e| e % 17 >= 15));
    // Outside the part: none.
    let none = period_controls(&d, &on, &vec![false; g.data.len()], &vm, 20.0, 1.5, true);
    assert!(none.is_empty());
}

#[test]
fn a_step_of_eq_10_lengthens_the_period_by_k_at_the_masks_heart_up_to_the_largest() {
    let mut d = design();
    let heart = d.period.index(8, 8, 8);
    let m = tpms::masks::mask(&d.period, &[heart]);
    lengthen_periods(&mut d, &m, 0.05, 64.0);
    assert!((d.period.data[heart] - 8.4).abs() < 1e-5);
    assert!(
        d.period
            .data
            .iter()
            .all(|&p| (8.0..=8.4 + 1e-5).contains(&p))
    );
    // The largest period bounds it.
    lengthen_periods(&mut d, &m, 0.05, 8.5);
    assert!((d.period.data[heart] - 8.5).abs() < 1e-6);
}
