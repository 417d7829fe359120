//! The Delaunay tetrahedralisation is one: positive tetrahedra, empty circumspheres, a closed
//! convex hull holding every point, every face shared by at most two tetrahedra; on random,
//! grid, co-spherical and duplicated points.

use frame::delaunay::{Delaunay, DelaunayError};
use robust::{Coord3D, insphere, orient3d};
use std::collections::HashMap;

fn c(p: [f64; 3]) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// A small deterministic generator of points in [0, 1)³.
fn random_points(n: usize, mut s: u64) -> Vec<[f64; 3]> {
    let mut u = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64
    };
    (0..n).map(|_| [u(), u(), u()]).collect()
}

/// Checks every property of a Delaunay tetrahedralisation of `p`; returns its volume.
fn check(p: &[[f64; 3]], d: &Delaunay) -> f64 {
    let distinct: Vec<usize> = (0..p.len())
        .filter(|&i| d.vertex_of[i] as usize == i)
        .collect();
    for (i, &v) in d.vertex_of.iter().enumerate() {
        assert_eq!(
            p[i], p[v as usize],
            "point {i} merged into a point elsewhere"
        );
        assert_eq!(
            d.vertex_of[v as usize], v,
            "point {i} merged into a duplicate"
        );
    }
    let mut faces: HashMap<[u32; 3], usize> = HashMap::new();
    let mut used = vec![false; p.len()];
    let mut volume = 0.0;
    for t in &d.tets {
        let o = orient3d(
            c(p[t[0] as usize]),
            c(p[t[1] as usize]),
            c(p[t[2] as usize]),
            c(p[t[3] as usize]),
        );
        assert!(o > 0.0, "tetrahedron {t:?} is flat or inverted ({o})");
        volume += o / 6.0;
        for &v in t {
            assert_eq!(d.vertex_of[v as usize], v, "a duplicate is a vertex");
            used[v as usize] = true;
        }
        for &q in &distinct {
            if !t.contains(&(q as u32)) {
                let s = insphere(
                    c(p[t[0] as usize]),
                    c(p[t[1] as usize]),
                    c(p[t[2] as usize]),
                    c(p[t[3] as usize]),
                    c(p[q]),
                );
                assert!(
                    s <= 0.0,
                    "point {q} is strictly inside the circumsphere of {t:?}"
                );
            }
        }
        for f in [[0, 1, 2], [0, 1, 3], [0, 2, 3], [1, 2, 3]] {
            let mut k = f.map(|j| t[j]);
            k.sort_unstable();
            *faces.entry(k).or_default() += 1;
        }
    }
    assert!(
        faces.values().all(|&n| n <= 2),
        "a face of three or more tetrahedra"
    );
    let mut open: Vec<[u32; 3]> = faces
        .into_iter()
        .filter(|&(_, n)| n == 1)
        .map(|(k, _)| k)
        .collect();
    open.sort_unstable();
    let mut hull: Vec<[u32; 3]> = d
        .hull
        .iter()
        .map(|f| {
            let mut k = *f;
            k.sort_unstable();
            k
        })
        .collect();
    hull.sort_unstable();
    assert_eq!(open, hull, "the faces of one tetrahedron are the hull's");
    // The hull is convex and holds every point; its faces enclose the tetrahedra's volume.
    let mut hull_volume = 0.0;
    for f in &d.hull {
        let [a, b, cc] = f.map(|v| p[v as usize]);
        for &q in &distinct {
            assert!(
                orient3d(c(a), c(b), c(cc), c(p[q])) <= 0.0,
                "point {q} beyond hull face {f:?}"
            );
        }
        // Outward faces have the points on their negative side: −orient3d(a, b, c, 0)/6 each.
        hull_volume -= orient3d(c(a), c(b), c(cc), c([0.0; 3])) / 6.0;
    }
    assert!(
        (hull_volume - volume).abs() <= 1e-9 * volume.abs().max(1.0),
        "hull encloses {hull_volume}, tetrahedra fill {volume}"
    );
    for &q in &distinct {
        assert!(used[q], "point {q} is in no tetrahedron");
    }
    volume
}

#[test]
fn random_points_give_a_delaunay_tetrahedralisation() {
    for (n, seed) in [(5, 1), (40, 2), (400, 3)] {
        let p = random_points(n, seed);
        let d = Delaunay::new(&p).unwrap();
        check(&p, &d);
        assert!(d.tets.len() >= n - 3);
        assert_eq!(d, Delaunay::new(&p).unwrap(), "deterministic");
    }
}

#[test]
fn grids_and_cospherical_points_give_no_flat_tetrahedra() {
    // A 5×5×5 grid: every unit cube's eight corners are co-spherical, its faces coplanar.
    let grid: Vec<[f64; 3]> = (0..125)
        .map(|i| [(i % 5) as f64, (i / 5 % 5) as f64, (i / 25) as f64])
        .collect();
    let v = check(&grid, &Delaunay::new(&grid).unwrap());
    assert!(
        (v - 64.0).abs() < 1e-12,
        "the grid's hull is its 4³ box: {v}"
    );
    // The 84 integer points on the sphere x² + y² + z² = 50 (exactly co-spherical), and its centre.
    let mut sphere: Vec<[f64; 3]> = Vec::new();
    for x in -7i32..=7 {
        for y in -7i32..=7 {
            for z in -7i32..=7 {
                if x * x + y * y + z * z == 50 {
                    sphere.push([x as f64, y as f64, z as f64]);
                }
            }
        }
    }
    assert_eq!(sphere.len(), 84);
    check(&sphere, &Delaunay::new(&sphere).unwrap());
    sphere.push([0.0; 3]);
    check(&sphere, &Delaunay::new(&sphere).unwrap());
}

#[test]
fn duplicates_merge_into_the_first_point_at_their_place() {
    let mut p = random_points(60, 7);
    let copies: Vec<[f64; 3]> = p.iter().step_by(3).copied().collect();
    p.extend(copies);
    p.insert(0, p[5]);
    let d = Delaunay::new(&p).unwrap();
    check(&p, &d);
    assert_eq!(d.vertex_of[6], 0, "the copy of point 0 at index 6");
    assert_eq!(
        d.vertex_of
            .iter()
            .enumerate()
            .filter(|&(i, &v)| i != v as usize)
            .count(),
        21
    );
}

#[test]
fn flat_and_non_finite_inputs_are_refused() {
    let plane: Vec<[f64; 3]> = (0..20)
        .map(|i| [i as f64, (i * i % 7) as f64, 2.0])
        .collect();
    assert_eq!(Delaunay::new(&plane), Err(DelaunayError::Flat(20)));
    assert_eq!(Delaunay::new(&plane[..3]), Err(DelaunayError::Flat(3)));
    assert_eq!(Delaunay::new(&[]), Err(DelaunayError::Flat(0)));
    let mut bad = random_points(10, 1);
    bad[4][1] = f64::NAN;
    assert_eq!(Delaunay::new(&bad), Err(DelaunayError::NonFinite(4)));
}
