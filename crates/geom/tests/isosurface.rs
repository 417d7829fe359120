//! Marching cubes (`geom::isosurface`): closed, manifold, outward and non-degenerate on smooth
//! fields, noise and every cube configuration; volumes against the exact ones; triangle counts
//! against scikit-image's on the peer benchmark's grid; the push form against the sweep.

use geom::Mesh;
use geom::field::{Field, SchwarzP, Sphere};
use geom::glam::{Vec2, Vec3};
use geom::isosurface::{LayerMesher, extract, extract_field, extract_layers};
use std::collections::{HashMap, HashSet};
use std::f64::consts::PI;

/// Every undirected edge is used by exactly two triangles, once each way; every vertex is used
/// and its fan is a single cycle; no triangle repeats a vertex, has zero area or repeats
/// another; no two vertices share a position (each edge vertex is made once). Returns the
/// Euler characteristic V − E + F.
fn assert_closed_manifold(m: &Mesh, what: &str) -> i64 {
    let mut dir: HashMap<(u32, u32), u32> = HashMap::new();
    let mut seen: HashSet<[u32; 3]> = HashSet::new();
    // Per vertex: the fan's links (next → previous corner of each triangle around it).
    let mut link: Vec<Vec<(u32, u32)>> = vec![Vec::new(); m.positions.len()];
    for (t, &[a, b, c]) in m.triangles.iter().enumerate() {
        assert!(
            a != b && b != c && a != c,
            "{what}: triangle {t} repeats a vertex"
        );
        let [p, q, r] = m.corners(t).map(|p| p.as_dvec3());
        assert!(
            (q - p).cross(r - p).length() > 0.0,
            "{what}: triangle {t} has zero area"
        );
        let mut key = [a, b, c];
        key.sort();
        assert!(seen.insert(key), "{what}: triangle {t} repeated");
        for (u, v, w) in [(a, b, c), (b, c, a), (c, a, b)] {
            *dir.entry((u, v)).or_default() += 1;
            link[u as usize].push((v, w));
        }
    }
    for (&(u, v), &n) in &dir {
        assert_eq!(n, 1, "{what}: edge {u}-{v} walked {n} times the same way");
        assert_eq!(
            dir.get(&(v, u)),
            Some(&1),
            "{what}: edge {u}-{v} has no opposite"
        );
    }
    for (v, l) in link.iter().enumerate() {
        assert!(
            l.len() >= 3,
            "{what}: vertex {v} is in {} triangles",
            l.len()
        );
        let next: HashMap<u32, u32> = l.iter().copied().collect();
        assert_eq!(next.len(), l.len(), "{what}: vertex {v}: pinched fan");
        let (start, mut x, mut steps) = (l[0].0, l[0].0, 0);
        loop {
            x = next[&x];
            steps += 1;
            if x == start {
                break;
            }
        }
        assert_eq!(steps, l.len(), "{what}: vertex {v}: fan is not one disk");
    }
    let pos: HashSet<[u32; 3]> = m
        .positions
        .iter()
        .map(|p| p.to_array().map(f32::to_bits))
        .collect();
    assert_eq!(
        pos.len(),
        m.positions.len(),
        "{what}: duplicate vertex positions"
    );
    let r = geom::validate::ValidationReport::of(m);
    assert!(r.is_watertight(), "{what}: {r:?}");
    m.positions.len() as i64 - (dir.len() / 2) as i64 + m.triangles.len() as i64
}

fn rel(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn sphere_closed_with_exact_volume() {
    // 64³ over [−12, 12]³, r = 10: h = 0.38 = r/26. The inscribed-polyhedron error of the
    // volume is O((h/r)²) ≈ 0.15 %; 0.5 % is the bound.
    let r = 10.0f32;
    let s = Sphere {
        center: Vec3::new(0.3, -0.2, 0.1),
        radius: r,
    };
    let n = 64;
    let h = 24.0 / (n - 1) as f32;
    let m = extract_field(&s, Vec3::splat(-12.0), h, [n; 3], 0.0);
    assert_eq!(assert_closed_manifold(&m, "sphere"), 2);
    let v0 = 4.0 / 3.0 * PI * (r as f64).powi(3);
    let a0 = 4.0 * PI * (r as f64).powi(2);
    // The same bytes whatever the thread count (blocks of rows are joined in order).
    for threads in [1, 3] {
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap();
        let again = pool.install(|| extract_field(&s, Vec3::splat(-12.0), h, [n; 3], 0.0));
        assert!(again == m, "{threads} threads");
    }
    eprintln!(
        "sphere 64³: volume {} vs {v0}, area {} vs {a0}",
        m.signed_volume(),
        m.area()
    );
    assert!(
        rel(m.signed_volume(), v0) < 0.005,
        "{} vs {v0}",
        m.signed_volume()
    );
    assert!(rel(m.area(), a0) < 0.01, "{} vs {a0}", m.area());
}

#[test]
fn torus_closed_genus_one() {
    let (big, small) = (6.0f32, 2.0f32);
    let f = move |p: Vec3| (Vec2::new(p.x, p.y).length() - big).hypot(p.z) - small;
    let n = 48;
    let h = 18.0 / (n - 1) as f32;
    let m = extract_field(&f, Vec3::new(-9.0, -9.0, -4.0), h, [n, n, 20], 0.0);
    assert_eq!(assert_closed_manifold(&m, "torus"), 0);
    let v0 = 2.0 * PI * PI * big as f64 * (small as f64).powi(2);
    assert!(
        rel(m.signed_volume(), v0) < 0.01,
        "{} vs {v0}",
        m.signed_volume()
    );
}

/// Signed distance to the box [lo, hi]³ (exact outside the edges, max of the slabs inside).
fn box_field(lo: f32, hi: f32) -> impl Fn(Vec3) -> f32 + Sync {
    move |p: Vec3| {
        let c = Vec3::splat(0.5 * (lo + hi));
        let d = (p - c).abs() - Vec3::splat(0.5 * (hi - lo));
        d.max(Vec3::ZERO).length() + d.max_element().min(0.0)
    }
}

#[test]
fn schwarz_p_block_closed_half_volume() {
    // Schwarz P ∩ [0.1, 2.1]³: two whole periods per axis, so exactly half the box is solid
    // (f(p + ½) = −f(p)). 128³ samples over [−0.05, 2.25]³ (h = 0.018, 55 per period). The
    // error is marching cubes bevelling the creases where the surface meets the box faces
    // (length ≈ 50, loss ≈ h²/2 per unit length: ≈ 0.2 % of the solid's 4); 0.5 % is the bound.
    let p = SchwarzP {
        period: 1.0,
        level: 0.0,
    };
    let bx = box_field(0.1, 2.1);
    let f = move |q: Vec3| p.eval(q).max(bx(q));
    let n = 128;
    let h = 2.3 / (n - 1) as f32;
    let m = extract_field(&f, Vec3::splat(-0.05), h, [n; 3], 0.0);
    assert_closed_manifold(&m, "schwarz p block");
    let frac = m.signed_volume() / 8.0;
    eprintln!("Schwarz P block: volume fraction {frac}");
    assert!((frac - 0.5).abs() < 0.0025, "volume fraction {frac}");
}

struct Rng(u64);
impl Rng {
    fn next(&mut self) -> u64 {
        // splitmix64
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    fn unit(&mut self) -> f32 {
        (self.next() >> 40) as f32 / (1u64 << 24) as f32
    }
}

/// A grid of `values` inside a border of outside samples (`pad`), so the surface is closed.
fn padded(
    dims: [usize; 3],
    pad: f32,
    mut value: impl FnMut([usize; 3]) -> f32,
) -> geom::grid::Grid3<f32> {
    let mut g = geom::grid::Grid3::filled(Vec3::new(-1.0, 2.0, 0.5), 0.5, dims, pad);
    for k in 1..dims[2] - 1 {
        for j in 1..dims[1] - 1 {
            for i in 1..dims[0] - 1 {
                let at = g.index(i, j, k);
                g.data[at] = value([i, j, k]);
            }
        }
    }
    g
}

#[test]
fn noise_fields_closed() {
    let mut rng = Rng(7);
    for trial in 0..300 {
        let dims = [
            3 + (rng.next() % 8) as usize,
            3 + (rng.next() % 8) as usize,
            3 + (rng.next() % 8) as usize,
        ];
        // Alternately: continuous noise; values on a few levels with many exactly at the
        // level (0), which count as outside; and noise around a level ≠ 0.
        let kind = trial % 3;
        let level = if kind == 2 { 0.25 } else { 0.0 };
        let g = padded(dims, 1.0, |_| match kind {
            0 => 2.0 * rng.unit() - 1.0,
            1 => (rng.next() % 5) as f32 * 0.5 - 1.0,
            _ => rng.unit(),
        });
        let m = extract(&g, level);
        if m.triangles.is_empty() {
            continue;
        }
        let what = format!("noise trial {trial} {dims:?}");
        assert_closed_manifold(&m, &what);
        // The same mesh when the layers are pushed one by one.
        let [nx, ny, nz] = g.dims;
        let mut lm = LayerMesher::new(g.origin.truncate(), g.spacing, [nx, ny], level);
        let zs = &geom::grid::Grid3::<f32>::axes(g.origin, g.spacing, g.dims)[2];
        for k in 0..nz {
            lm.push(zs[k], &g.data[k * nx * ny..(k + 1) * nx * ny]);
        }
        assert_eq!(lm.finish(), m, "{what}: push form");
    }
}

#[test]
fn samples_on_the_level_make_no_slivers() {
    // A box whose faces pass through whole layers of samples, and a diamond through single
    // samples: many values exactly 0 (outside), next to inside ones.
    let bx = box_field(-2.0, 2.0);
    let m = extract_field(&bx, Vec3::splat(-4.0), 0.5, [17; 3], 0.0);
    assert_closed_manifold(&m, "box on samples");
    // Faces on the samples: the surface stays T_MIN of a cell inside them; marching cubes
    // bevels the 12 edges (a right triangle of legs h per unit length) and the corners.
    let v = m.signed_volume();
    let h = 0.5 * (1.0 - geom::isosurface::T_MIN as f64);
    let side = 3.0 + 2.0 * h;
    let bevelled = side.powi(3) - 12.0 * (side - 2.0 * h) * h * h / 2.0;
    eprintln!("box on samples: volume {v}, bevelled box {bevelled}");
    assert!(
        v < bevelled && v > bevelled - 8.0 * h.powi(3),
        "box volume {v} vs {bevelled}"
    );
    let diamond = |p: Vec3| p.abs().element_sum() - 3.0;
    let m = extract_field(&diamond, Vec3::splat(-4.0), 0.5, [17; 3], 0.0);
    assert_closed_manifold(&m, "diamond on samples");
    let v = m.signed_volume();
    assert!(rel(v, 36.0) < 0.05, "diamond volume {v}");
}

/// The face decider, as the module documents it: the centre of an ambiguous face (samples
/// v00, v10, v01, v11) is inside when the bilinear saddle value is below the level.
fn saddle_inside(v: [f32; 4]) -> bool {
    let [a, b, c, d] = v.map(|x| x as f64);
    (a * d - b * c) / (a + d - b - c) < 0.0
}

#[test]
fn every_cube_configuration_closed() {
    // One cube of samples (the 2×2×2 centre of a 4×4×4 grid padded with outside values), in
    // all 256 inside patterns, each with random magnitudes until every combination of its
    // ambiguous faces' decisions (saddle above or below the level) has been met: all 2^m for
    // m ambiguous faces, except in the two case-13 patterns (105, 150: all six faces
    // ambiguous), where only 46 of the 64 combinations can come from corner values (2·10⁵
    // random cubes per pattern meet 620 combinations in all, these 46 included).
    const FACES: [[usize; 4]; 6] = [
        [0, 2, 4, 6],
        [1, 3, 5, 7],
        [0, 1, 4, 5],
        [2, 3, 6, 7],
        [0, 1, 2, 3],
        [4, 5, 6, 7],
    ];
    let mut rng = Rng(11);
    let mut meshes = 0;
    for case in 0..256usize {
        let ins = |c: usize| case >> c & 1 == 1;
        let amb: Vec<usize> = (0..6)
            .filter(|&f| {
                let q = FACES[f];
                ins(q[0]) == ins(q[3]) && ins(q[1]) == ins(q[2]) && ins(q[0]) != ins(q[1])
            })
            .collect();
        let target = if amb.len() == 6 { 46 } else { 1 << amb.len() };
        let mut met = HashSet::new();
        let mut tries = 0;
        while met.len() < target {
            tries += 1;
            assert!(tries < 20_000, "case {case}: decisions met {met:?}");
            // Magnitudes log-uniform over [1/64, 64]; outside corners sometimes exactly 0.
            let v: [f32; 8] = std::array::from_fn(|c| {
                let m = 64f32.powf(2.0 * rng.unit() - 1.0);
                if ins(c) {
                    -m
                } else if rng.next().is_multiple_of(8) {
                    0.0
                } else {
                    m
                }
            });
            let dec = amb.iter().enumerate().fold(0, |d, (b, &f)| {
                d | (saddle_inside(FACES[f].map(|c| v[c])) as usize) << b
            });
            if !met.insert(dec) {
                continue;
            }
            let g = padded([4; 3], 1.0, |[i, j, k]| {
                v[(i - 1) | (j - 1) << 1 | (k - 1) << 2]
            });
            let m = extract(&g, 0.0);
            if case == 0 {
                assert!(m.triangles.is_empty());
                continue;
            }
            let what = format!("case {case} values {v:?}");
            assert_closed_manifold(&m, &what);
            meshes += 1;
        }
    }
    assert_eq!(meshes, 620 - 1); // case 0 has no surface
}

/// Triangle count of scikit-image's marching cubes on the peer's Schwarz P grid, from
/// `/work/shared/peers/results/mc_{n}.json` (skimage 0.26.0, Lewiner, numpy 2.4.6), read
/// again from that file when it is there.
fn skimage_triangles(n: usize) -> usize {
    let stored = match n {
        128 => 243_712,
        256 => 984_100,
        512 => 3_950_752,
        _ => unreachable!(),
    };
    let path = format!(
        "{}/../../../shared/peers/results/mc_{n}.json",
        env!("CARGO_MANIFEST_DIR")
    );
    if let Ok(s) = std::fs::read_to_string(&path) {
        let at = s
            .find("\"triangles\":")
            .expect("triangles in the peer's JSON")
            + 12;
        let num: String = s[at..]
            .chars()
            .skip_while(|c| c.is_whitespace())
            .take_while(char::is_ascii_digit)
            .collect();
        assert_eq!(num.parse::<usize>().unwrap(), stored, "{path}");
    }
    stored
}

#[test]
fn schwarz_p_no_more_triangles_than_skimage() {
    // The peer's problem (marching_cubes_skimage.py): cos 2πx + cos 2πy + cos 2πz at level 0
    // on the N³ grid x_i = i·h, h = float32(2/(N − 1)), over [0, 2]³, boundary included (the
    // surface is open where it leaves the box). Area and Euler characteristic as the peer's.
    let f = SchwarzP {
        period: 1.0,
        level: 0.0,
    };
    for n in [128, 256, 512] {
        let h = 2.0 / (n - 1) as f32;
        let m = extract_field(&f, Vec3::ZERO, h, [n; 3], 0.0);
        let peer = skimage_triangles(n);
        eprintln!(
            "Schwarz P N = {n}: {} triangles, {} vertices, area {:.5} (skimage: {peer} triangles)",
            m.triangles.len(),
            m.positions.len(),
            m.area()
        );
        assert!(
            m.triangles.len() <= peer,
            "N = {n}: {} triangles, skimage {peer}",
            m.triangles.len()
        );
        assert!(
            (m.area() - 18.82).abs() < 0.01,
            "N = {n}: area {}",
            m.area()
        );
        // skimage has 668 zero-area triangles at N = 256; none here.
        let zero = (0..m.triangles.len())
            .filter(|&t| {
                let [p, q, r] = m.corners(t).map(|p| p.as_dvec3());
                (q - p).cross(r - p).length() == 0.0
            })
            .count();
        assert_eq!(zero, 0, "N = {n}: zero-area triangles");
        if n == 128 {
            let r = geom::validate::ValidationReport::of(&m);
            assert_eq!(
                (
                    r.degenerate.0,
                    r.non_manifold_edges.0,
                    r.inconsistent_edges.0
                ),
                (0, 0, 0)
            );
            let mut edges = HashSet::new();
            for &[a, b, c] in &m.triangles {
                for (u, v) in [(a, b), (b, c), (c, a)] {
                    edges.insert((u.min(v), u.max(v)));
                }
            }
            let chi = m.positions.len() as i64 - edges.len() as i64 + m.triangles.len() as i64;
            assert_eq!(chi, -32, "Euler characteristic");
        }
    }
}

#[test]
fn push_form_with_uneven_layers() {
    // Layers at uneven heights through a ball: closed, and its volume close to the ball's.
    let s = Sphere {
        center: Vec3::new(0.0, 0.0, 0.0),
        radius: 5.0,
    };
    let n = 40;
    let h = 12.0 / (n - 1) as f32;
    let o = Vec2::splat(-6.0);
    let [xs, ys, _] = geom::grid::Grid3::<f32>::axes(o.extend(0.0), h, [n, n, 0]);
    let mut lm = LayerMesher::new(o, h, [n, n], 0.0);
    let mut z = -6.0f32;
    let mut layer = vec![0f32; n * n];
    let mut k = 0;
    while z <= 6.0 {
        for j in 0..n {
            for i in 0..n {
                layer[j * n + i] = s.eval(Vec3::new(xs[i], ys[j], z));
            }
        }
        lm.push(z, &layer);
        z += if k % 2 == 0 { 0.15 } else { 0.45 };
        k += 1;
    }
    let m = lm.finish();
    assert_eq!(assert_closed_manifold(&m, "uneven layers"), 2);
    let v0 = 4.0 / 3.0 * PI * 125.0;
    assert!(
        rel(m.signed_volume(), v0) < 0.01,
        "{} vs {v0}",
        m.signed_volume()
    );

    // Degenerate inputs: no cells, no mesh.
    let mut one = LayerMesher::new(o, h, [n, n], 0.0);
    one.push(0.0, &layer);
    assert_eq!(one.finish(), Mesh::default());
    assert_eq!(
        extract_layers(Vec3::ZERO, 1.0, [1, 5, 5], 0.0, |_, _| {}),
        Mesh::default()
    );
}
