//! The eigen-solver against dense decompositions, on frames and on voxel stiffness.

use fem::beam::{BeamMaterial, Frame};
use fem::eigen::{EigenOptions, rigid_modes, smallest_positive};
use fem::{Material, VoxelModel};

/// A jittered grid of nodes with beams to the axis neighbours and one face diagonal.
fn grid_frame(n: [usize; 3], h: f64) -> Frame {
    let id = |i: usize, j: usize, k: usize| (k * n[1] + j) * n[0] + i;
    let mut s = 12345u64;
    let mut jitter = || {
        s = s
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((s >> 33) as f64 / (1u64 << 31) as f64 - 0.5) * 0.3 * h
    };
    let mut nodes = Vec::new();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                nodes.push([
                    i as f64 * h + jitter(),
                    j as f64 * h + jitter(),
                    k as f64 * h + jitter(),
                ]);
            }
        }
    }
    let mut beams = Vec::new();
    for k in 0..n[2] {
        for j in 0..n[1] {
            for i in 0..n[0] {
                let a = id(i, j, k);
                let r = 0.05 * h * (1.0 + 0.3 * ((a % 7) as f64 / 7.0));
                if i + 1 < n[0] {
                    beams.push((a, id(i + 1, j, k), r));
                }
                if j + 1 < n[1] {
                    beams.push((a, id(i, j + 1, k), r));
                }
                if k + 1 < n[2] {
                    beams.push((a, id(i, j, k + 1), r));
                }
                if i + 1 < n[0] && k + 1 < n[2] {
                    beams.push((a, id(i + 1, j, k + 1), r));
                }
            }
        }
    }
    Frame {
        nodes,
        beams,
        material: Some(BeamMaterial::isotropic(1000.0, 0.3)),
    }
}

fn dense_eigenvalues(k: &sprs::CsMat<f64>) -> Vec<f64> {
    let n = k.rows();
    let mut d = nalgebra::DMatrix::<f64>::zeros(n, n);
    for (v, (r, c)) in k.iter() {
        d[(r, c)] += *v;
    }
    let mut e: Vec<f64> = d.symmetric_eigenvalues().iter().copied().collect();
    e.sort_by(f64::total_cmp);
    e
}

#[test]
fn frame_eigenvalues_equal_the_dense_decomposition() {
    let f = grid_frame([3, 3, 4], 10.0); // 36 nodes, 216 DOFs
    let k = f.stiffness().unwrap();
    let dense = dense_eigenvalues(&k);
    let scale = dense[dense.len() - 1];
    assert!(
        dense[..6].iter().all(|l| l.abs() < 1e-10 * scale),
        "six rigid modes: {:?}",
        &dense[..7]
    );
    let r = smallest_positive(
        &k,
        &rigid_modes(&f.nodes, true),
        &EigenOptions {
            count: 3,
            ..Default::default()
        },
    )
    .unwrap();
    for (got, want) in r.values.iter().zip(&dense[6..9]) {
        assert!((got - want).abs() <= 1e-8 * want, "{got} vs dense {want}");
    }
    // Deflation leaves no spurious near-zero eigenvalue: the first one found is λ7.
    assert!(r.values[0] > 1e3 * dense[5].abs().max(1e-300));
    assert!(
        r.rigid.iter().all(|q| q.abs() < 1e-10 * scale),
        "rigid modes are not in the null space: {:?}",
        r.rigid
    );
    assert!(r.residuals.iter().all(|&x| x < 1e-8), "{:?}", r.residuals);
}

#[test]
fn eigenvector_residual_on_a_30k_dof_frame() {
    let f = grid_frame([8, 8, 78], 5.0); // 4992 nodes, 29 952 DOFs
    assert!(f.n_dofs() >= 29_000);
    let k = f.stiffness().unwrap();
    let r = smallest_positive(&k, &rigid_modes(&f.nodes, true), &Default::default()).unwrap();
    assert!(r.values[0] > 0.0);
    assert!(
        r.residuals[0] <= 1e-6,
        "‖Ku − λu‖/‖Ku‖ = {}",
        r.residuals[0]
    );
}

#[test]
fn voxel_stiffness_eigenvalues_equal_the_dense_decomposition() {
    let mut m = VoxelModel::solid([3, 2, 2], 1.5, Material::new("m", 1000.0, 0.3));
    m.materials.push(Material::new("stiff", 3000.0, 0.25));
    m.material[5] = 2;
    let k = m.assembled_stiffness();
    let dense = dense_eigenvalues(&k);
    let nodes: Vec<[f64; 3]> = (0..k.rows() / 3).map(|n| m.node_position(n)).collect();
    let r = smallest_positive(
        &k,
        &rigid_modes(&nodes, false),
        &EigenOptions {
            count: 2,
            ..Default::default()
        },
    )
    .unwrap();
    for (got, want) in r.values.iter().zip(&dense[6..8]) {
        assert!((got - want).abs() <= 1e-8 * want, "{got} vs dense {want}");
    }
}

#[test]
fn asking_too_much_is_an_error() {
    let f = grid_frame([2, 2, 2], 1.0);
    let k = f.stiffness().unwrap();
    assert!(
        smallest_positive(
            &k,
            &rigid_modes(&f.nodes, true),
            &EigenOptions {
                count: 48,
                ..Default::default()
            }
        )
        .is_err()
    );
}

/// The sparse factor says why it refuses a matrix: an indefinite one, an entry outside it.
#[test]
fn sparse_cholesky_names_what_is_wrong() {
    use fem::sparse::{FactorError, SparseCholesky};
    // [[2, 1], [1, 2]] factors and solves; [[1, 2], [2, 1]] has eigenvalues 3 and −1.
    let spd = SparseCholesky::new(2, &[(0, 0, 2.0), (1, 0, 1.0), (1, 1, 2.0)]).unwrap();
    let x = spd.solve(&[3.0, 3.0]);
    assert!(
        (x[0] - 1.0).abs() < 1e-12 && (x[1] - 1.0).abs() < 1e-12,
        "{x:?}"
    );
    // A block of right-hand sides gives each column's own solution.
    let xs = spd.solve_columns(&[vec![3.0, 3.0], vec![2.0, 1.0], vec![0.0, 3.0]]);
    for (x, want) in xs.iter().zip([[1.0, 1.0], [1.0, 0.0], [-1.0, 2.0]]) {
        assert!(
            (x[0] - want[0]).abs() < 1e-12 && (x[1] - want[1]).abs() < 1e-12,
            "{x:?}"
        );
    }
    assert_eq!(
        SparseCholesky::new(2, &[(0, 0, 1.0), (1, 0, 2.0), (1, 1, 1.0)]).err(),
        Some(FactorError::NotPositiveDefinite)
    );
    assert_eq!(
        SparseCholesky::new(2, &[(0, 0, 1.0), (2, 0, 1.0)]).err(),
        Some(FactorError::OutOfRange {
            row: 2,
            col: 0,
            n: 2
        })
    );
}
