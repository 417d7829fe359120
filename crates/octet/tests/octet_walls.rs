//! The minimum wall T_min (eq. 17–18) holds normal to the cavity faces: sampled on the solid
//! itself, every wall between two cavities is at least T_min thick, at the finest cells and
//! at merged ones, and the bound is tight (rays along the face normals find walls of T_min
//! where cells sit at X_min).

use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::DVec3;
use octet::cavity::{inradius, sigma_of, x_min_wall};
use octet::lattice::{CellKey, Lattice, LatticeOptions};
use octet::optimize::{merge_thin, plan_merge};
use octet::solid::{OctetSolid, distance_grid};
use rayon::prelude::*;

/// Along the ray p + t·d from a cavity point: the length of the first wall crossed and the
/// cells on both sides, when the ray comes out into another cavity within `reach` mm; steps
/// of `step` mm, each crossing refined by bisection. None when it leaves the part first.
fn first_wall(
    solid: &OctetSolid,
    lattice: &Lattice,
    inside: &dyn Fn(DVec3) -> bool,
    p: DVec3,
    d: DVec3,
    step: f64,
    reach: f64,
) -> Option<(f64, usize, usize)> {
    let cell = |t: f64| lattice.leaf_at(lattice.frame.to_q(p + d * t));
    let void = |t: f64| solid.eval_precise(p + d * t) > 0.0;
    let edge = |mut a: f64, mut b: f64| {
        // void(a) != void(b): the crossing between them.
        let va = void(a);
        for _ in 0..40 {
            let m = 0.5 * (a + b);
            if void(m) == va {
                a = m;
            } else {
                b = m;
            }
        }
        0.5 * (a + b)
    };
    let start = cell(0.0)?;
    let (mut t, mut entered) = (0.0, None::<f64>);
    while t < reach {
        let next = t + step;
        if !inside(p + d * next) {
            return None;
        }
        match (entered, void(next)) {
            (None, false) => entered = Some(edge(t, next)),
            (None, true) => {
                // Still in void: the cell must not change without a wall between.
                let c = cell(next)?;
                assert_eq!(
                    c, start,
                    "from {p} along {d}: cavity of cell {start} runs into cell {c} with no wall (t = {next:.4} mm)"
                );
            }
            (Some(t1), true) => {
                let t2 = edge(t, next);
                return Some((t2 - t1, start, cell(next)?));
            }
            (Some(_), false) => {}
        }
        t = next;
    }
    None
}

#[test]
fn every_wall_between_two_cavities_is_at_least_t_min_thick_normal_to_its_faces() {
    let t_min = 0.4;
    let bvh = MeshBvh::new(geom::Mesh::cube(16.0));
    let mut lat = Lattice::new(&bvh, &LatticeOptions::default());
    let frame = lat.frame;
    // Below z = 8 the cells want nothing (x = 0) and merge into their parents; above they
    // want 0.75, over the finest octahedra's X_min (0.657) and below the tetrahedra's
    // (0.936), so the finest cells stay, the tetrahedra raised: walls at T_min between
    // finest cells, between merged cells and across the two.
    let x: Vec<f64> = lat
        .cells()
        .map(|k| {
            if frame.to_mm(k.centre()).z < 8.0 {
                0.0
            } else {
                0.75
            }
        })
        .collect();
    let x_min = |k: &CellKey| x_min_wall(inradius(&frame, k), t_min);
    let n = x.len();
    let volume: Vec<f64> = lat.cells().map(|k| frame.volume(k)).collect();
    let plan = plan_merge(&lat, &x, &vec![false; n], &volume, &x_min);
    assert!(plan.report.merged > 0, "{:?}", plan.report);
    let (xm, _) = merge_thin(&mut lat, &plan, &vec![false; n]);
    let levels: std::collections::BTreeSet<u8> = lat.cells().map(|k| k.level).collect();
    assert!(levels.len() >= 3, "cells of levels {levels:?}");
    let sigma: Vec<f64> = xm.iter().map(|&v| sigma_of(v)).collect();
    let sdf = distance_grid(&bvh, 0.25, 1.0, 2.0);
    let solid = OctetSolid::new(&lat, &sigma, &sdf, 0.0);
    let inside = |p: DVec3| p.min_element() > 0.05 && p.max_element() < 15.95;
    // The eight face normals in mm (every face of every cell has one of them), then seeded
    // random directions.
    let b = frame.b;
    let mut dirs: Vec<DVec3> = (0..8)
        .map(|s| {
            let sg = |k: usize| if s >> k & 1 == 1 { -1.0 } else { 1.0 };
            DVec3::new(sg(0) / b.x, sg(1) / b.y, sg(2) / b.z).normalize()
        })
        .collect();
    let mut r = geom::rand::Xorshift64::new(0x9E37_79B9_7F4A_7C15);
    let mut rnd = move || r.f64();
    for _ in 0..24 {
        let v = DVec3::new(rnd() - 0.5, rnd() - 0.5, rnd() - 0.5);
        if v.length() > 0.1 {
            dirs.push(v.normalize());
        }
    }
    // Cavity points: seeded, inside the cube, in void.
    let mut starts = Vec::new();
    while starts.len() < 3000 {
        let p = DVec3::new(rnd(), rnd(), rnd()) * 15.0 + DVec3::splat(0.5);
        if solid.eval_precise(p) > 0.0 && lat.leaf_at(frame.to_q(p)).is_some() {
            starts.push(p);
        }
    }
    let step = 0.01;
    let (solid, lat, inside) = (&solid, &lat, &inside);
    let walls: Vec<(f64, usize, usize, bool)> = starts
        .par_iter()
        .flat_map_iter(|&p| {
            dirs.iter().enumerate().filter_map(move |(k, &d)| {
                first_wall(solid, lat, inside, p, d, step, 6.0)
                    .map(|(len, a, b)| (len, a, b, k < 8))
            })
        })
        .collect();
    let keys: Vec<CellKey> = lat.cells().copied().collect();
    let (mut thinnest, mut normal_thinnest) = (f64::INFINITY, f64::INFINITY);
    let mut across_levels = 0;
    for &(len, a, b, normal) in &walls {
        assert!(
            len >= t_min - 1e-6,
            "a wall of {len:.4} mm between cells {:?} and {:?}",
            keys[a],
            keys[b]
        );
        thinnest = thinnest.min(len);
        if normal {
            normal_thinnest = normal_thinnest.min(len);
        }
        across_levels += (keys[a].level != keys[b].level) as usize;
    }
    eprintln!(
        "{} walls crossed ({} between cells of different levels): thinnest {thinnest:.4} mm, along a face normal {normal_thinnest:.4} mm",
        walls.len(),
        across_levels
    );
    assert!(
        walls.len() > 10_000 && across_levels > 100,
        "{}",
        walls.len()
    );
    // Tight: along a face normal, between two cells at X_min, the wall is T_min.
    assert!(normal_thinnest < t_min + 0.01, "{normal_thinnest}");
}
