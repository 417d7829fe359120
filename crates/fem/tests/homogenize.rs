//! Periodic homogenization against closed forms.

use fem::hex8::{d_matrix, lame};
use fem::homogenize;

const E: f64 = 1000.0;
const NU: f64 = 0.3;

fn cell(dims: [usize; 3], solid: impl Fn(usize, usize, usize) -> bool) -> (Vec<u8>, Vec<bool>) {
    let s: Vec<bool> = (0..dims.iter().product::<usize>())
        .map(|v| solid(v % dims[0], v / dims[0] % dims[1], v / (dims[0] * dims[1])))
        .collect();
    (s.iter().map(|&b| b as u8).collect(), s)
}

#[test]
fn solid_cell_gives_the_base_tensor() {
    let (m, s) = cell([4, 6, 4], |_, _, _| true);
    let h = homogenize([4, 6, 4], 1.0, &m, &[(E * 1e-9, NU), (E, NU)], &s, 1e-10).unwrap();
    let (l, mu) = lame(E, NU);
    let d = d_matrix(l, mu);
    for i in 0..6 {
        for j in 0..6 {
            assert!(
                (h.c[i][j] - d[i][j]).abs() <= 1e-9 * E,
                "C[{i}][{j}] = {} vs {}",
                h.c[i][j],
                d[i][j]
            );
        }
    }
    assert!(
        (h.e_iso - E).abs() < 1e-9 * E && (h.nu_iso - NU).abs() < 1e-12 && h.isotropy_error < 1e-12
    );
    assert_eq!(h.volume_fraction, 1.0);
}

#[test]
fn laminate_normal_to_x() {
    // Solid layers i < 4 of 10: fraction f = 0.4, plane stress in each layer.
    let f = 0.4;
    let (m, s) = cell([10, 4, 4], |i, _, _| i < 4);
    let h = homogenize([10, 4, 4], 1.0, &m, &[(E * 1e-9, NU), (E, NU)], &s, 1e-12).unwrap();
    let cyy = f * E / (1.0 - NU * NU);
    let tol = 1e-6 * cyy;
    let c = h.c;
    assert!(
        (c[1][1] - cyy).abs() < tol && (c[2][2] - cyy).abs() < tol,
        "{} {} vs {cyy}",
        c[1][1],
        c[2][2]
    );
    assert!((c[1][2] - NU * cyy).abs() < tol, "C_yz {}", c[1][2]);
    assert!(
        (c[3][3] - f * E / (2.0 * (1.0 + NU))).abs() < tol,
        "C_yzyz {}",
        c[3][3]
    );
    // Everything that involves x (xx, zx, xy) is carried by the void only.
    for (i, j) in [(0, 0), (0, 1), (0, 2), (4, 4), (5, 5), (0, 4), (1, 5)] {
        assert!(c[i][j].abs() < tol, "C[{i}][{j}] = {}", c[i][j]);
    }
    assert!((h.volume_fraction - f).abs() < 1e-12);
}

#[test]
fn cubic_lattice_is_cubic() {
    // Three orthogonal square bars through an 8³ cell.
    let bar = |a: usize| (2..5).contains(&a);
    let (m, s) = cell([8, 8, 8], |i, j, k| {
        (bar(i) as u8 + bar(j) as u8 + bar(k) as u8) >= 2
    });
    let h = homogenize([8, 8, 8], 1.0, &m, &[(E * 1e-9, NU), (E, NU)], &s, 1e-10).unwrap();
    let c = h.c;
    for (a, b) in [
        (c[0][0], c[1][1]),
        (c[1][1], c[2][2]),
        (c[0][1], c[1][2]),
        (c[3][3], c[5][5]),
    ] {
        assert!((a - b).abs() < 1e-6 * c[0][0], "{a} vs {b}");
    }
    assert!(c[0][0] < 0.5 * E && c[0][0] > 0.0 && h.isotropy_error > 0.01);
}
