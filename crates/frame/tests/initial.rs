//! The initial frame of a 20 mm cube: nodes on and in the shape, the CVT energy falling, beams
//! at their bounds, one connected rigid frame; its eigen-mode bounds every equilibrated load.

mod common;

use fem::beam::BeamMaterial;
use frame::initial::{InitialError, InitialOptions, initial_frame};
use frame::stiffness::{beams, smallest_mode};
use geom::bvh::MeshBvh;
use geom::glam::{DVec3, Vec3};

fn cube() -> MeshBvh {
    MeshBvh::new(geom::Mesh::cube(20.0))
}

fn options() -> InitialOptions {
    InitialOptions {
        sites: 120,
        lloyd_iterations: 8,
        samples_per_site: 30,
        ..InitialOptions::default()
    }
}

#[test]
fn the_initial_frame_fills_the_shape_at_its_radius_bounds() {
    let bvh = cube();
    let o = options();
    let (m, r) = initial_frame(&bvh, &o).unwrap();
    // V/h³ + A/(√3/2 h²) = 120 at h = 5.87 mm: 80 sites on the cube's 2400 mm², 40 inside.
    assert_eq!((m.nodes.len(), r.surface_sites), (120, 80), "{r:?}");
    for (p, &s) in m.nodes.iter().zip(&m.on_surface) {
        let q = Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
        if s {
            let d = bvh.closest(q, f32::INFINITY).unwrap().distance;
            assert!(d < 1e-4, "surface node {p:?} is {d} mm off the surface");
        } else {
            assert!(bvh.inside(q), "interior node {p:?} is outside");
        }
    }
    // Lloyd lowers the CVT energy.
    let (first, last) = (r.energy[0], *r.energy.last().unwrap());
    assert!(last < 0.8 * first, "CVT energy {first} → {last}");
    // Bounds, surface beams between surface nodes, their areas the cube's surface.
    let mut area = 0.0;
    let mut carried = 0;
    for (j, &[a, b]) in m.beams.iter().enumerate() {
        let l = (DVec3::from(m.nodes[a as usize]) - DVec3::from(m.nodes[b as usize])).length();
        assert_eq!(m.lower[j], (l / o.slenderness).max(o.r_min));
        assert_eq!(m.radii[j], m.lower[j]);
        if m.beam_on_surface[j] {
            assert!(m.on_surface[a as usize] && m.on_surface[b as usize]);
            carried += (m.area[j] > 0.0) as usize;
            area += m.area[j];
        } else {
            assert_eq!(m.area[j], 0.0);
        }
    }
    // The surface beams share out the cube's 2400 mm², each some of it: S (12 triangles) is
    // refined for the shell, so no beam is left standing for no area.
    assert!(
        (area - 2400.0).abs() < 1e-9 * 2400.0,
        "surface beams cover {area} of 2400 mm²"
    );
    let surface_beams = m.beam_on_surface.iter().filter(|&&s| s).count();
    assert_eq!(carried, surface_beams);
    // One connected frame.
    let mut seen = vec![false; m.nodes.len()];
    let mut stack = vec![0usize];
    seen[0] = true;
    while let Some(v) = stack.pop() {
        for &[a, b] in &m.beams {
            for (x, y) in [(a, b), (b, a)] {
                if x as usize == v && !seen[y as usize] {
                    seen[y as usize] = true;
                    stack.push(y as usize);
                }
            }
        }
    }
    assert!(seen.iter().all(|&s| s), "the frame is in pieces");
    assert_eq!(initial_frame(&bvh, &o).unwrap().0, m, "deterministic");
}

/// ‖K̂⁻¹F‖ / ‖F‖ ≤ 1/λ*_min for every load F with zero net force and moment, with equality
/// for F = ũ (the eigen-mode property, §3.3): random loads on the surface nodes, each solved
/// with one node clamped (an equilibrated load needs no reaction) and the rigid motions
/// projected out of the displacement.
#[test]
fn no_equilibrated_load_deforms_the_frame_more_than_the_eigen_mode() {
    let (m, _) = initial_frame(&cube(), &options()).unwrap();
    let mat = BeamMaterial::isotropic(2000.0, 0.35);
    let (lambda, u) = smallest_mode(&m, mat).unwrap();
    assert!(lambda > 0.0);
    let f = beams(&m, mat);
    let n = f.n_dofs();
    let rigid = fem::eigen::rigid_modes(&m.nodes, true);
    // Orthonormal rigid basis (Gram–Schmidt).
    let mut basis: Vec<Vec<f64>> = Vec::new();
    for mut v in rigid {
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
    let mut held = vec![false; n];
    held[..6].iter_mut().for_each(|h| *h = true);
    let ratio = |mut load: Vec<f64>| {
        project(&mut load);
        let mut d = f.solve(&held, &load).unwrap();
        project(&mut d);
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        norm(&d) / norm(&load)
    };
    let mut s = 7u64;
    let mut rnd = move || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut worst: f64 = 0.0;
    for _ in 0..40 {
        // Forces (no torques) on the surface nodes, made equilibrated by the projection.
        let load: Vec<f64> = (0..n)
            .map(|k| {
                if k % 6 < 3 && m.on_surface[k / 6] {
                    rnd()
                } else {
                    0.0
                }
            })
            .collect();
        worst = worst.max(ratio(load));
    }
    assert!(
        worst <= (1.0 + 1e-8) / lambda,
        "a load deforms by {worst}, above 1/λ = {}",
        1.0 / lambda
    );
    let along_mode = ratio(u);
    assert!(
        (along_mode * lambda - 1.0).abs() < 1e-6,
        "ũ deforms by {along_mode}, 1/λ = {}",
        1.0 / lambda
    );
}

#[test]
fn too_few_sites_and_bad_bounds_are_refused() {
    let bvh = cube();
    let few = InitialOptions {
        sites: 4,
        ..options()
    };
    let r = initial_frame(&bvh, &few);
    assert!(
        matches!(r, Err(InitialError::TooFewSites { sites: 4, .. })),
        "{r:?}"
    );
    let bad = InitialOptions {
        r_min: 0.0,
        ..options()
    };
    assert!(matches!(
        initial_frame(&bvh, &bad),
        Err(InitialError::Bounds { .. })
    ));
}

/// The printed solid (§4.3): inside on every strut's axis and within ζ under the surface,
/// outside away from both.
#[test]
fn the_solid_holds_the_struts_and_the_shell() {
    use geom::field::Field;
    let bvh = std::sync::Arc::new(cube());
    let (m, _) = initial_frame(&bvh, &options()).unwrap();
    let solid = frame::solid::FrameSolid::new(&m, &bvh);
    let p = |i: u32| DVec3::from(m.nodes[i as usize]);
    let mut struts = 0;
    for (j, &[a, b]) in m.beams.iter().enumerate() {
        if !m.beam_on_surface[j] {
            let mid = (0.5 * (p(a) + p(b))).as_vec3();
            assert!(
                solid.eval(mid) <= -(m.radii[j] as f32) * 0.99,
                "strut {j} axis at {mid}"
            );
            struts += 1;
        }
    }
    assert!(struts > 20);
    // Under the middle of a face, 0.3 mm deep: within the shell (ζ ≥ 2 r_min = 0.8 mm).
    assert!(solid.eval(Vec3::new(10.0, 10.0, 0.3)) < 0.0);
    // A point farther than every ζ from the surface and from every strut is void.
    let far = (0..2000)
        .map(|k| {
            Vec3::new(
                2.0 + (k % 16) as f32,
                2.0 + (k / 16 % 16) as f32,
                2.0 + (k / 256) as f32 * 2.0,
            )
        })
        .find(|&q| {
            let d_struts = m
                .beams
                .iter()
                .enumerate()
                .filter(|(j, _)| !m.beam_on_surface[*j])
                .all(|(j, &[a, b])| {
                    let (a, b, qd) = (p(a), p(b), q.as_dvec3());
                    let t = ((qd - a).dot(b - a) / (b - a).length_squared()).clamp(0.0, 1.0);
                    (qd - (a + (b - a) * t)).length() > m.radii[j] + 0.1
                });
            d_struts && bvh.signed_distance(q) < -3.0
        })
        .expect("a point away from the struts, deep inside");
    assert!(solid.eval(far) > 0.0, "{far} is void");
}

/// Table 1's baseline is a sound frame: on the embedded feature-type part at 200 sites (thin
/// plates and holes, where the cut to the shape leaves nodes hanging) every node of the initial frame has at least four
/// beams spread out of a plane, the report's worst valence and spread are the frame's own,
/// and some nodes had to be dropped for it (so the check is not empty).
#[test]
fn the_initial_frame_has_no_hanging_node() {
    use frame::initial::{MIN_SPREAD, MIN_VALENCE, spread, tet_quality};
    let bvh = MeshBvh::new(common::asset("featuretype.stl"));
    let o = InitialOptions {
        sites: 200,
        ..InitialOptions::default()
    };
    let (m, r) = initial_frame(&bvh, &o).unwrap();
    let mut at: Vec<Vec<DVec3>> = vec![Vec::new(); m.nodes.len()];
    for &[a, b] in &m.beams {
        let (pa, pb) = (
            DVec3::from(m.nodes[a as usize]),
            DVec3::from(m.nodes[b as usize]),
        );
        at[a as usize].push(pb - pa);
        at[b as usize].push(pa - pb);
    }
    let valence = at.iter().map(Vec::len).min().unwrap();
    let worst = at.iter().map(|d| spread(d)).fold(f64::INFINITY, f64::min);
    assert!(
        valence >= MIN_VALENCE && worst >= MIN_SPREAD,
        "{valence} beams, spread {worst}"
    );
    assert_eq!(r.worst_valence, valence, "{r:?}");
    assert!(
        (r.worst_spread - worst).abs() < 1e-12,
        "{} against {worst}",
        r.worst_spread
    );
    assert!(r.unsound_nodes > 0 && r.unsound_tets > 0, "{r:?}");
    assert!(
        r.worst_tet_quality > 0.0 && r.worst_tet_quality < 1.0,
        "{r:?}"
    );
    // The quality's scale: 1 for a regular tetrahedron, 0 for a flat one.
    let regular = [
        [1.0, 1.0, 1.0],
        [1.0, -1.0, -1.0],
        [-1.0, 1.0, -1.0],
        [-1.0, -1.0, 1.0],
    ];
    assert!((tet_quality(regular.map(DVec3::from)) - 1.0).abs() < 1e-12);
    let flat = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [1.0, 1.0, 0.0],
    ];
    assert_eq!(tet_quality(flat.map(DVec3::from)), 0.0);
}

/// On spot the shape's cut leaves interior nodes on the frame's outer faces. The shell
/// reads ζ only from faces of E_S, so it is nowhere thinner than the printable 2 r̲ (reading
/// those faces gave ζ = 0 at their interior nodes: holes in the printed shell), and the areas
/// the surface beams stand for are S's area, shared out exactly.
#[test]
fn the_shell_is_nowhere_thinner_than_printable_and_its_areas_are_the_surface() {
    let (bvh, m, o) = common::spot_frame(150);
    let cut = m
        .faces
        .iter()
        .filter(|f| f.iter().any(|&i| !m.on_surface[i as usize]))
        .count();
    assert!(
        cut > 0,
        "{cut} outer faces with an interior node: the case is not shown"
    );
    let map = frame::shell::ShellMap::new(&m, &bvh);
    let zeta = map.zeta(&m);
    assert_eq!(zeta.len(), map.surface.positions.len());
    let thinnest = zeta.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(
        thinnest >= 2.0 * o.r_min * (1.0 - 1e-12),
        "ζ {thinnest} mm somewhere, below 2 r̲ = {} mm ({cut} cut faces)",
        2.0 * o.r_min
    );
    let areas = map.areas(&m);
    assert_eq!(areas, m.area);
    let (sum, s) = (areas.iter().sum::<f64>(), bvh.mesh().area());
    assert!((map.surface.area() - s).abs() < 1e-9 * s);
    assert!(
        (sum - s).abs() < 1e-9 * s,
        "Σ a_j {sum} against S's {s} mm²"
    );
    for (j, &a) in areas.iter().enumerate() {
        assert!(m.beam_on_surface[j] || a == 0.0);
    }
}
