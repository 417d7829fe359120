//! Voxel elasticity against closed forms, reference values and the plain CG solve.

use fem::{FemError, Material, Preconditioner, SolveOptions, VoxelModel, solve};

fn cantilever(nx: usize, ny: usize, nz: usize, mat: Material) -> VoxelModel {
    VoxelModel::peer_cantilever([nx, ny, nz], mat)
}

fn tip(m: &VoxelModel, u: &[f64]) -> f64 {
    m.mean_end_deflection(u)
}

fn tight() -> SolveOptions {
    SolveOptions {
        tol: 1e-11,
        ..Default::default()
    }
}

#[test]
fn cantilever_tip_within_3_percent_of_timoshenko() {
    // 10 × 10 × 100 mm, E = 1000 MPa, ν = 0.3, P = 1 N.
    let (e, nu, p, l, b): (f64, f64, f64, f64, f64) = (1000.0, 0.3, 1.0, 100.0, 10.0);
    let m = cantilever(100, 10, 10, Material::new("m", e, nu));
    let sol = solve(&m, &tight()).unwrap();
    let i = b * b * b * b / 12.0;
    let (g, a, kappa) = (
        e / (2.0 * (1.0 + nu)),
        b * b,
        10.0 * (1.0 + nu) / (12.0 + 11.0 * nu),
    );
    let timoshenko = p * l.powi(3) / (3.0 * e * i) + p * l / (kappa * g * a);
    let fem = -tip(&m, &sol.u);
    assert!(
        (fem / timoshenko - 1.0).abs() < 0.03,
        "tip {fem} vs Timoshenko {timoshenko}"
    );
}

#[test]
fn matches_the_peers_direct_solution() {
    // ../shared/peers/BASELINE.md: CHOLMOD on the same problem, 16³.
    let m = cantilever(16, 16, 16, Material::new("m", 1000.0, 0.3));
    let sol = solve(&m, &tight()).unwrap();
    let (t, c) = (tip(&m, &sol.u), sol.compliance);
    assert!((t / -4.257163693499e-4 - 1.0).abs() < 1e-8, "tip {t}");
    assert!((c / 4.250093920585e-4 - 1.0).abs() < 1e-8, "compliance {c}");
    assert!(sol.stats.iterations < 30 && sol.stats.levels >= 3);
}

#[test]
fn multigrid_and_plain_cg_agree() {
    let mut m = cantilever(12, 6, 8, Material::new("m", 1000.0, 0.3));
    // A second, stiffer material in part of the beam, and a void hole.
    m.materials.push(Material::epoxy());
    for k in 0..8 {
        for j in 0..6 {
            for i in 6..9 {
                let e = m.element(i, j, k);
                m.material[e] = 2;
            }
        }
    }
    let e = m.element(3, 3, 4);
    m.material[e] = 0;
    let mg = solve(&m, &tight()).unwrap();
    let cg = solve(
        &m,
        &SolveOptions {
            tol: 1e-12,
            max_iter: 100_000,
            preconditioner: Preconditioner::Identity,
            ..Default::default()
        },
    )
    .unwrap();
    let jac = solve(
        &m,
        &SolveOptions {
            tol: 1e-12,
            max_iter: 100_000,
            preconditioner: Preconditioner::Jacobi,
            ..Default::default()
        },
    )
    .unwrap();
    let n = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
    for other in [&cg, &jac] {
        let d: Vec<f64> = mg.u.iter().zip(&other.u).map(|(a, b)| a - b).collect();
        assert!(
            n(&d) <= 1e-6 * n(&other.u),
            "differ by {}",
            n(&d) / n(&other.u)
        );
    }
    assert!(
        mg.stats.iterations * 5 < cg.stats.iterations,
        "multigrid {} vs CG {}",
        mg.stats.iterations,
        cg.stats.iterations
    );
}

#[test]
fn uniform_strain_patch_test() {
    // Every boundary node moved by u = ε·x: the interior must follow exactly.
    let eps = [1e-3, -4e-4, 2e-4, 3e-4, -1e-4, 5e-4]; // xx yy zz yz zx xy (engineering)
    let grad = [
        [eps[0], eps[5] / 2.0, eps[4] / 2.0],
        [eps[5] / 2.0, eps[1], eps[3] / 2.0],
        [eps[4] / 2.0, eps[3] / 2.0, eps[2]],
    ];
    let mut m = VoxelModel::solid([5, 4, 6], 0.7, Material::new("m", 2000.0, 0.33));
    m.origin = [1.0, -2.0, 0.5];
    let disp = |p: [f64; 3]| -> [f64; 3] {
        std::array::from_fn(|r| (0..3).map(|c| grad[r][c] * p[c]).sum())
    };
    let [nx, ny, nz] = m.nodes();
    for n in 0..nx * ny * nz {
        let [i, j, k] = m.node_ijk(n);
        if i == 0 || j == 0 || k == 0 || i + 1 == nx || j + 1 == ny || k + 1 == nz {
            let d = disp(m.node_position(n));
            m.fix(n, [true; 3], d);
        }
    }
    let sol = solve(&m, &tight()).unwrap();
    for n in 0..nx * ny * nz {
        let d = disp(m.node_position(n));
        for r in 0..3 {
            assert!(
                (sol.u[3 * n + r] - d[r]).abs() < 1e-9 * 1e-3 + 1e-15,
                "node {n}: {} vs {}",
                sol.u[3 * n + r],
                d[r]
            );
        }
    }
    for e in 0..m.material.len() {
        let s = sol.strain(&m, e);
        for r in 0..6 {
            assert!(
                (s[r] - eps[r]).abs() < 1e-9 * 1e-3,
                "element {e} strain {r}: {} vs {}",
                s[r],
                eps[r]
            );
        }
    }
}

#[test]
fn two_materials_in_series_under_uniaxial_stress() {
    // ν = 0 and symmetry rollers: the stress is exactly uniaxial, so the end moves by
    // F (L₁/E₁ + L₂/E₂) / A.
    let (e1, e2, f, a) = (1200.0, 2400.0, 50.0, 4.0 * 3.0);
    let mut m = VoxelModel::solid([10, 4, 3], 1.0, Material::new("PLA", e1, 0.0));
    m.materials.push(Material::new("epoxy", e2, 0.0));
    for k in 0..3 {
        for j in 0..4 {
            for i in 6..10 {
                let e = m.element(i, j, k);
                m.material[e] = 2;
            }
        }
    }
    let [nx, ny, nz] = m.nodes();
    for n in 0..nx * ny * nz {
        let [i, j, k] = m.node_ijk(n);
        m.fix(n, [i == 0, j == 0, k == 0], [0.0; 3]);
        if i + 1 == nx {
            let w = |x: usize, n: usize| if x == 0 || x + 1 == n { 0.5 } else { 1.0 };
            m.add_force(n, [f * w(j, ny) * w(k, nz) / a, 0.0, 0.0]);
        }
    }
    let sol = solve(&m, &tight()).unwrap();
    let want = f * (6.0 / e1 + 4.0 / e2) / a;
    for n in (0..nx * ny * nz).filter(|&n| m.node_ijk(n)[0] + 1 == nx) {
        assert!(
            (sol.u[3 * n] - want).abs() < 1e-9 * want,
            "{} vs {want}",
            sol.u[3 * n]
        );
    }
    let sigma = f / a;
    for e in [m.element(0, 0, 0), m.element(9, 3, 2)] {
        assert!((sol.stress(&m, e)[0] - sigma).abs() < 1e-9 * sigma);
        assert!((sol.von_mises(&m, e) - sigma).abs() < 1e-9 * sigma);
    }
    // Compliance equals Fᵀu = F · end displacement.
    assert!((sol.compliance - f * want).abs() < 1e-9 * f * want);
}

#[test]
fn ill_posed_problems_are_errors() {
    let base = cantilever(6, 3, 3, Material::new("m", 1000.0, 0.3));
    let mut free = base.clone();
    free.fixed.iter_mut().for_each(|f| *f = false);
    assert_eq!(
        solve(&free, &Default::default()).unwrap_err(),
        FemError::NoSupports
    );

    let mut nan = base.clone();
    nan.force[10] = f64::NAN;
    assert!(matches!(
        solve(&nan, &Default::default()),
        Err(FemError::NonFinite { .. })
    ));

    let mut island = base.clone();
    // Cut the beam: a void layer at i = 3 leaves the tip floating.
    for k in 0..3 {
        for j in 0..3 {
            let e = island.element(3, j, k);
            island.material[e] = 0;
        }
    }
    assert!(matches!(
        solve(&island, &Default::default()),
        Err(FemError::Disconnected { count: 18, .. })
    ));

    let mut on_void = base.clone();
    let e = on_void.element(5, 2, 2);
    on_void.material[e] = 0;
    let n = on_void.node(6, 3, 3);
    on_void.add_force(n, [0.0, 1.0, 0.0]);
    assert!(matches!(
        solve(&on_void, &Default::default()),
        Err(FemError::LoadOnVoid { .. })
    ));

    let mut bad = base.clone();
    bad.materials[0].nu = 0.5;
    assert!(matches!(
        solve(&bad, &Default::default()),
        Err(FemError::BadMaterial { .. })
    ));
}

#[test]
fn vtk_export_opens_as_structured_points() {
    let m = cantilever(4, 2, 2, Material::new("m", 1000.0, 0.3));
    let sol = solve(&m, &Default::default()).unwrap();
    let p = std::env::temp_dir().join(format!("trabecula-fem-{}.vtk", std::process::id()));
    sol.write_vtk(&m, &p).unwrap();
    let t = std::fs::read_to_string(&p).unwrap();
    assert!(
        t.starts_with("# vtk DataFile Version 3.0")
            && t.contains("DIMENSIONS 5 3 3")
            && t.contains("POINT_DATA 45")
            && t.contains("CELL_DATA 16")
    );
    let _ = std::fs::remove_file(&p);
}

#[test]
fn a_voxelised_mesh_becomes_a_model_in_place() {
    // A 20 mm cube voxelised at 2 mm, held at its bottom, pressed on top via a load case.
    let mesh = geom::Mesh::cube(20.0);
    let b = mesh.bounds();
    let bvh = geom::bvh::MeshBvh::new(mesh);
    let (o, h, dims) = geom::grid::cell_centres(b, 10, 1);
    let mask = geom::grid::voxelize(&bvh, o, h, dims);
    let mut m = VoxelModel::from_mask(&mask, Material::pla());
    assert_eq!(m.material.iter().filter(|&&x| x != 0).count(), 1000);
    assert!(
        (m.origin[0] + 2.0).abs() < 1e-6,
        "one margin cell below the box: {:?}",
        m.origin
    );
    let lc = fem::loadcase::LoadCase::from_json(
        r#"{ "supports": [{ "name": "base", "region": { "box": { "min": [-1, -1, -0.1], "max": [21, 21, 0.1] } }, "fix": ["x", "y", "z"] }],
             "loads": [{ "name": "top", "region": "all", "facing": { "direction": [0, 0, 1], "angle_deg": 1 }, "pressure_MPa": 1 }] }"#,
        "t",
    )
    .unwrap();
    lc.apply(&mut m).unwrap();
    let sol = solve(&m, &Default::default()).unwrap();
    // Uniaxial compression: free lateral expansion gives δ = pL/E; the clamped base stiffens
    // the block a little (full lateral confinement would give 0.62 pL/E at ν = 0.35).
    let top = m.node(6, 6, 11);
    let d = -sol.u[3 * top + 2];
    let e = Material::pla().e;
    assert!(d > 0.8 * 20.0 / e && d < 1.0 * 20.0 / e * 1.01, "{d}");
}

/// The rollers-and-traction bar of the series test, `dims` voxels, pulled by `f` N along x.
fn pulled_bar(dims: [usize; 3], mat: Material, f: f64) -> VoxelModel {
    let mut m = VoxelModel::solid(dims, 1.0, mat);
    let a = (dims[1] * dims[2]) as f64;
    let [nx, ny, nz] = m.nodes();
    for n in 0..nx * ny * nz {
        let [i, j, k] = m.node_ijk(n);
        m.fix(n, [i == 0, j == 0, k == 0], [0.0; 3]);
        if i + 1 == nx {
            let w = |x: usize, n: usize| if x == 0 || x + 1 == n { 0.5 } else { 1.0 };
            m.add_force(n, [f * w(j, ny) * w(k, nz) / a, 0.0, 0.0]);
        }
    }
    m
}

/// A cantilever (bending, shear, Poisson: every stencil entry matters) with every voxel's
/// stiffness scaled by s gives the unscaled displacements divided by s, to solver tolerance;
/// stresses are unchanged (statically determinate loads).
#[test]
fn a_uniformly_scaled_model_gives_displacements_divided_by_the_scale() {
    let m = cantilever(24, 4, 6, Material::new("m", 1000.0, 0.3));
    let s = 0.37;
    let mut ms = m.clone();
    ms.stiffness_scale = vec![s; m.material.len()];
    let (a, b) = (solve(&m, &tight()).unwrap(), solve(&ms, &tight()).unwrap());
    let umax = a.u.iter().fold(0.0f64, |x, u| x.max(u.abs()));
    for (ua, ub) in a.u.iter().zip(&b.u) {
        assert!((ub * s - ua).abs() < 1e-8 * umax, "{ub} · {s} vs {ua}");
    }
    assert!((b.compliance * s / a.compliance - 1.0).abs() < 1e-8);
    // The element energies sum to the compliance, and scale by 1/s.
    let (eb, ea) = (b.element_energies(&ms), a.element_energies(&m));
    let energy: f64 = eb.iter().sum();
    assert!(
        (energy / b.compliance - 1.0).abs() < 1e-6,
        "{energy} vs {}",
        b.compliance
    );
    let e0 = m.element(5, 1, 2);
    assert!((eb[e0] * s / ea[e0] - 1.0).abs() < 1e-6);
}

/// Two scaled regions in series under uniaxial stress (ν = 0): the end moves by
/// F (L₁/(s₁E) + L₂/(s₂E)) / A, the series-spring answer, and the voxel scale acts exactly
/// as a second material of modulus s·E would.
#[test]
fn a_two_region_scaled_bar_is_two_springs_in_series() {
    let (e, f, a) = (1200.0, 50.0, 12.0);
    let (s1, s2) = (0.6, 0.15);
    let mut m = pulled_bar([10, 4, 3], Material::new("PLA", e, 0.0), f);
    m.stiffness_scale = (0..m.material.len())
        .map(|el| if el % 10 < 6 { s1 } else { s2 })
        .collect();
    let sol = solve(&m, &tight()).unwrap();
    let want = f * (6.0 / (s1 * e) + 4.0 / (s2 * e)) / a;
    let [nx, ny, nz] = m.nodes();
    for n in (0..nx * ny * nz).filter(|&n| m.node_ijk(n)[0] + 1 == nx) {
        assert!(
            (sol.u[3 * n] - want).abs() < 1e-9 * want,
            "{} vs {want}",
            sol.u[3 * n]
        );
    }
    // The same bar made of two materials instead.
    let mut two = pulled_bar([10, 4, 3], Material::new("a", s1 * e, 0.0), f);
    two.materials.push(Material::new("b", s2 * e, 0.0));
    for (el, m) in two.material.iter_mut().enumerate() {
        if el % 10 >= 6 {
            *m = 2;
        }
    }
    let ref_sol = solve(&two, &tight()).unwrap();
    for (x, y) in sol.u.iter().zip(&ref_sol.u) {
        assert!((x - y).abs() < 1e-9 * want, "{x} vs {y}");
    }
    let sigma = f / a;
    assert!((sol.stress(&m, m.element(8, 1, 1))[0] - sigma).abs() < 1e-9 * sigma);
}

/// A graded bar (a different scale in every voxel column, so no node keeps a stencil) and
/// bad scales: a non-positive scale on a solid voxel is an error, not a singular solve.
#[test]
fn graded_scales_solve_and_bad_scales_are_refused() {
    let (e, f, a) = (1000.0, 10.0, 4.0);
    let mut m = pulled_bar([8, 2, 2], Material::new("m", e, 0.0), f);
    let s = |i: usize| 0.2 + 0.1 * i as f64;
    m.stiffness_scale = (0..m.material.len()).map(|el| s(el % 8)).collect();
    let sol = solve(&m, &tight()).unwrap();
    let want: f64 = (0..8).map(|i| f / (a * s(i) * e)).sum();
    let end = m.node(8, 2, 2);
    assert!(
        (sol.u[3 * end] / want - 1.0).abs() < 1e-9,
        "{}",
        sol.u[3 * end]
    );
    m.stiffness_scale[5] = 0.0;
    assert!(matches!(solve(&m, &tight()), Err(FemError::Shape(_))));
    m.stiffness_scale.pop();
    assert!(matches!(solve(&m, &tight()), Err(FemError::Shape(_))));
}

/// A held block keeps its voxels; a block beside it that touches it only along an edge, and
/// a floating voxel, are emptied; the model then solves.
#[test]
fn pieces_the_supports_do_not_reach_are_dropped() {
    let mut m = VoxelModel::solid([6, 3, 3], 1.0, Material::pla());
    m.material.iter_mut().for_each(|x| *x = 0);
    // Block A: x 0..2, y 0..2, z 0..2; block B: x 2..4, y 2..3 (meets A along an edge);
    // a lone voxel at (5, 0, 2).
    for k in 0..2 {
        for j in 0..2 {
            for i in 0..2 {
                let e = m.element(i, j, k);
                m.material[e] = 1;
            }
        }
        for i in 2..4 {
            let e = m.element(i, 2, k);
            m.material[e] = 1;
        }
    }
    let lone = m.element(5, 0, 2);
    m.material[lone] = 1;
    for j in 0..=2 {
        for k in 0..=2 {
            let n = m.node(0, j, k);
            m.fix(n, [true; 3], [0.0; 3]);
        }
    }
    assert_eq!(m.drop_unheld(), 4 + 1);
    assert_eq!(m.material.iter().filter(|&&x| x != 0).count(), 8);
    let n = m.node(2, 1, 1);
    m.add_force(n, [0.0, 0.0, -1.0]);
    assert!(solve(&m, &SolveOptions::default()).is_ok());
}

/// A warm start (PCG from the solution of the same grid with other stiffness scales, as an
/// optimisation loop has) stops by the same rule as a cold one: the same displacement to the
/// tolerance, in fewer iterations; from the answer itself, none; a guess of the wrong length
/// is not used.
#[test]
fn a_warm_started_solve_gives_the_cold_answer_in_fewer_iterations() {
    let mut m = cantilever(24, 6, 6, Material::new("m", 1000.0, 0.3));
    let s = |el: usize, t: f64| 0.3 + 0.7 * (((el * 7919) % 13) as f64 / 13.0 + t).fract();
    m.stiffness_scale = (0..m.material.len()).map(|el| s(el, 0.0)).collect();
    let o = SolveOptions {
        tol: 1e-8,
        ..Default::default()
    };
    let before = solve(&m, &o).unwrap();
    // A nearby design: a tenth of the voxels change their scale.
    for el in (0..m.material.len()).step_by(10) {
        m.stiffness_scale[el] = s(el, 0.37);
    }
    let cold = solve(&m, &o).unwrap();
    let warm = fem::solve_from(&m, &o, Some(&before.u)).unwrap();
    let (tc, tw) = (tip(&m, &cold.u), tip(&m, &warm.u));
    assert!((tw / tc - 1.0).abs() < 1e-6, "{tw} vs {tc}");
    assert!(warm.stats.rel_residual <= o.tol, "{:?}", warm.stats);
    assert!(
        warm.stats.iterations < cold.stats.iterations,
        "warm {} vs cold {}",
        warm.stats.iterations,
        cold.stats.iterations
    );
    let again = fem::solve_from(&m, &o, Some(&warm.u)).unwrap();
    assert_eq!(again.stats.iterations, 0);
    assert_eq!(again.u, warm.u);
    let short = fem::solve_from(&m, &o, Some(&warm.u[1..])).unwrap();
    assert_eq!(short.stats.iterations, cold.stats.iterations);
}

/// The direct solve (a sparse Cholesky factor of the free block) gives PCG's displacements on
/// a cantilever with a hole, a second material, incompatible-mode elements and a prescribed
/// displacement; with too small a factor budget it falls back to PCG.
#[test]
fn the_direct_solve_gives_the_pcg_answer() {
    let mut m = cantilever(24, 6, 6, Material::new("a", 1000.0, 0.3));
    m.materials.push(Material::new("b", 3000.0, 0.2));
    m.element = fem::Element::Incompatible;
    let [ex, ey, _] = m.dims;
    for e in 0..m.material.len() {
        let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
        if (10..14).contains(&i) && (2..4).contains(&j) {
            m.material[e] = 0;
        } else if i >= 18 && k >= 3 {
            m.material[e] = 2;
        }
    }
    let corner = m.node(24, 6, 6);
    m.fix(corner, [false, false, true], [0.0, 0.0, -0.05]);
    let pcg = fem::Prepared::new(&m, &tight())
        .unwrap()
        .solve(&m.force, None)
        .unwrap();
    let p = fem::Prepared::direct(&m, &tight(), usize::MAX).unwrap();
    assert!(p.is_direct());
    let direct = p.solve(&m.force, None).unwrap();
    let top = pcg.u.iter().fold(0.0f64, |a, u| a.max(u.abs()));
    let worst = pcg
        .u
        .iter()
        .zip(&direct.u)
        .map(|(a, b)| (a - b).abs())
        .fold(0.0, f64::max);
    assert!(
        top > 1e-3 && worst <= 1e-8 * top,
        "differ by {worst} of {top}"
    );
    assert!(direct.stats.converged && direct.stats.rel_residual < 1e-11);
    assert_eq!(direct.u[3 * corner + 2], -0.05);
    let fallback = fem::Prepared::direct(&m, &tight(), 10).unwrap();
    assert!(!fallback.is_direct());
}
