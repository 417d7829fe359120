//! The smallest positive eigenpairs of a sparse symmetric positive semi-definite stiffness
//! matrix whose null space is the rigid-body motions of a free-floating body.
//!
//! Shift-invert Lanczos: A = K − σI with a small negative shift σ is positive definite and
//! factored once by faer's supernodal sparse Cholesky (AMD ordering; measured against
//! CHOLMOD in BENCHMARKS.md); Lanczos then runs on P A⁻¹ P, where P projects out the rigid
//! modes built from the node positions — those are exact eigenvectors with the largest
//! θ = 1/(0 − σ), and deflating them explicitly keeps them from swamping the iteration.
//! Full reorthogonalisation; λ = σ + 1/θ.

use crate::sparse::SparseCholesky;
use rayon::prelude::*;

/// Options of [`smallest_positive`] (default: 1 pair, tol 1e-12, 400 Lanczos steps, shift
/// factor −1e-6).
#[derive(Clone, Copy, Debug)]
pub struct EigenOptions {
    /// How many of the smallest positive eigenpairs.
    pub count: usize,
    /// Stop when every wanted Ritz pair has |β sᵢ| ≤ tol·θᵢ.
    pub tol: f64,
    /// Largest Krylov basis.
    pub max_iter: usize,
    /// σ = shift_factor · mean(diag K) (the peer's −1e-6).
    pub shift_factor: f64,
}

impl Default for EigenOptions {
    fn default() -> Self {
        EigenOptions {
            count: 1,
            tol: 1e-12,
            max_iter: 400,
            shift_factor: -1e-6,
        }
    }
}

/// The eigenpairs [`smallest_positive`] found, and how it went.
#[derive(Clone, Debug)]
pub struct EigenResult {
    /// The smallest positive eigenvalues, ascending (units of K).
    pub values: Vec<f64>,
    /// Their eigenvectors, unit length, one per value.
    pub vectors: Vec<Vec<f64>>,
    /// ‖Ku − λu‖ / ‖Ku‖ per pair.
    pub residuals: Vec<f64>,
    /// Rayleigh quotients qᵀKq of the deflated (orthonormalised) rigid modes: ≈ 0.
    pub rigid: Vec<f64>,
    /// The shift σ (units of K).
    pub sigma: f64,
    /// Lanczos steps taken (the Krylov basis size).
    pub iterations: usize,
    /// Time to factor K − σI, seconds.
    pub factor_s: f64,
    /// Time of the rest (deflation basis, Lanczos, Ritz vectors), seconds.
    pub lanczos_s: f64,
}

/// Why [`smallest_positive`] gave no eigenpairs.
#[derive(Debug, thiserror::Error)]
pub enum EigenError {
    /// The matrix is not square.
    #[error("the matrix is {rows}×{cols}, not square")]
    NotSquare {
        /// Its rows.
        rows: usize,
        /// Its columns.
        cols: usize,
    },
    /// The sparse Cholesky of K − σI failed.
    #[error(
        "K − σI could not be factored ({0}): K is not positive semi-definite, or σ is too small"
    )]
    Factor(#[from] crate::sparse::FactorError),
    /// `count` is zero, or `count` plus the rigid modes reaches the matrix order.
    #[error("{count} eigenpairs asked of a {n}-DOF problem with {rigid} rigid modes")]
    TooMany {
        /// Eigenpairs asked for.
        count: usize,
        /// The matrix order.
        n: usize,
        /// Rigid modes deflated.
        rigid: usize,
    },
    /// The wanted Ritz pairs had not converged when the Krylov basis reached its limit; the
    /// steps taken.
    #[error("Lanczos did not converge in {0} steps")]
    NotConverged(usize),
}

/// The six rigid motions of nodes with 6 DOFs each (ux, uy, uz, θx, θy, θz), or with 3 DOFs
/// each (translations only, as voxel elements have) when `rotations` is false. Not yet
/// orthonormal.
pub fn rigid_modes(nodes: &[[f64; 3]], rotations: bool) -> Vec<Vec<f64>> {
    let per = if rotations { 6 } else { 3 };
    let n = nodes.len() as f64;
    let c: [f64; 3] = std::array::from_fn(|a| nodes.iter().map(|p| p[a]).sum::<f64>() / n);
    (0..6)
        .map(|m| {
            let mut v = vec![0.0; per * nodes.len()];
            for (i, p) in nodes.iter().enumerate() {
                let x = [p[0] - c[0], p[1] - c[1], p[2] - c[2]];
                if m < 3 {
                    v[per * i + m] = 1.0;
                } else {
                    // u = w × x for the unit rotation w about axis m − 3, and θ = w.
                    let a = m - 3;
                    let (b, d) = ((a + 1) % 3, (a + 2) % 3);
                    v[per * i + b] = -x[d];
                    v[per * i + d] = x[b];
                    if rotations {
                        v[per * i + 3 + a] = 1.0;
                    }
                }
            }
            v
        })
        .collect()
}

/// [`rigid_modes`] made orthonormal (in their order); a mode the others already span (nodes
/// on one line) is left out, so there may be fewer than six.
pub fn rigid_basis(nodes: &[[f64; 3]], rotations: bool) -> Vec<Vec<f64>> {
    orthonormal(rigid_modes(nodes, rotations))
}

/// Gram–Schmidt of `vectors` in their order ([`project_out`] against those before); one
/// that the others already span is left out.
pub fn orthonormal(vectors: impl IntoIterator<Item = Vec<f64>>) -> Vec<Vec<f64>> {
    let mut q: Vec<Vec<f64>> = Vec::new();
    for mut v in vectors {
        let before = dot(&v, &v).sqrt();
        project_out(&mut v, &q);
        let nv = dot(&v, &v).sqrt();
        if nv > 1e-9 * before {
            v.iter_mut().for_each(|x| *x /= nv);
            q.push(v);
        }
    }
    q
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    crate::solver::dot(a, b)
}

/// Removes from `v` its components along the orthonormal `basis` (twice: "twice is enough").
/// Classical Gram–Schmidt against the whole basis at once (all coefficients from one pass,
/// then one update pass), parallel over chunks of the vector, so a step costs two sweeps
/// instead of one thread hand-off per basis vector.
pub fn project_out(v: &mut [f64], basis: &[Vec<f64>]) {
    const CHUNK: usize = 8192;
    for _ in 0..2 {
        let parts: Vec<Vec<f64>> = v
            .par_chunks(CHUNK)
            .enumerate()
            .map(|(ci, vc)| {
                basis
                    .iter()
                    .map(|q| vc.iter().zip(&q[ci * CHUNK..]).map(|(a, b)| a * b).sum())
                    .collect()
            })
            .collect();
        let coef: Vec<f64> = (0..basis.len())
            .map(|b| parts.iter().map(|p| p[b]).sum())
            .collect();
        v.par_chunks_mut(CHUNK).enumerate().for_each(|(ci, vc)| {
            for (q, c) in basis.iter().zip(&coef) {
                for (x, y) in vc.iter_mut().zip(&q[ci * CHUNK..]) {
                    *x -= c * y;
                }
            }
        });
    }
}

fn spmv(k: &sprs::CsMat<f64>, x: &[f64]) -> Vec<f64> {
    let k = if k.is_csr() {
        k.view()
    } else {
        unreachable!("callers pass CSR")
    };
    (0..k.rows())
        .into_par_iter()
        .map(|r| {
            k.outer_view(r)
                .map_or(0.0, |row| row.iter().map(|(c, v)| v * x[c]).sum())
        })
        .collect()
}

/// The `opts.count` smallest positive eigenpairs of the symmetric matrix `k` (CSR) whose null
/// space is spanned by `rigid` (see [`rigid_modes`]).
pub fn smallest_positive(
    k: &sprs::CsMat<f64>,
    rigid: &[Vec<f64>],
    opts: &EigenOptions,
) -> Result<EigenResult, EigenError> {
    let k = if k.is_csr() { k.clone() } else { k.to_csr() };
    let n = k.rows();
    if k.cols() != n {
        return Err(EigenError::NotSquare {
            rows: n,
            cols: k.cols(),
        });
    }
    if opts.count == 0 || opts.count + rigid.len() >= n {
        return Err(EigenError::TooMany {
            count: opts.count,
            n,
            rigid: rigid.len(),
        });
    }
    let t = std::time::Instant::now();
    let diag_mean = (0..n)
        .map(|i| k.get(i, i).copied().unwrap_or(0.0))
        .sum::<f64>()
        / n as f64;
    let sigma = opts.shift_factor * diag_mean;
    // K − σI factored in place when K stores its diagonal; else from its lower triangle.
    let chol = match SparseCholesky::shifted(&k, sigma) {
        Some(c) => c?,
        None => {
            let mut tri: Vec<(usize, usize, f64)> = (0..n).map(|r| (r, r, -sigma)).collect();
            for (r, row) in k.outer_iterator().enumerate() {
                tri.extend(row.iter().filter(|(c, _)| *c <= r).map(|(c, &v)| (r, c, v)));
            }
            SparseCholesky::new(n, &tri)?
        }
    };
    let factor_s = t.elapsed().as_secs_f64();
    let solve = |b: &[f64]| chol.solve(b);

    let t = std::time::Instant::now();
    let q = orthonormal(rigid.iter().cloned());
    let rigid_rq: Vec<f64> = q.iter().map(|v| dot(v, &spmv(&k, v))).collect();

    // Lanczos on P A⁻¹ P from a deterministic start vector.
    let mut v0: Vec<f64> = (0..n)
        .map(|i| 1.0 + ((i as u64 * 2_654_435_761) % 1000) as f64 / 1000.0)
        .collect();
    project_out(&mut v0, &q);
    let nv = dot(&v0, &v0).sqrt();
    v0.iter_mut().for_each(|x| *x /= nv);
    let mut basis = vec![v0];
    let (mut alpha, mut beta): (Vec<f64>, Vec<f64>) = (vec![], vec![]);
    let want = opts.count;
    let max_iter = opts.max_iter.min(n - rigid.len());
    for j in 0..max_iter {
        let mut w = solve(&basis[j]);
        project_out(&mut w, &q);
        let a = dot(&w, &basis[j]);
        alpha.push(a);
        // Full reorthogonalisation against the whole basis (and the rigid modes).
        project_out(&mut w, &basis);
        project_out(&mut w, &q);
        let b = dot(&w, &w).sqrt();
        let m = alpha.len();
        let check = m >= want + 2 && (m % 5 == 0 || b == 0.0 || m == max_iter);
        if check {
            let tmat = nalgebra::DMatrix::from_fn(m, m, |r, c| {
                if r == c {
                    alpha[r]
                } else if r + 1 == c {
                    beta[r]
                } else if c + 1 == r {
                    beta[c]
                } else {
                    0.0
                }
            });
            let eig = tmat.symmetric_eigen();
            let mut order: Vec<usize> = (0..m).collect();
            order.sort_by(|&x, &y| eig.eigenvalues[y].total_cmp(&eig.eigenvalues[x]));
            let top = &order[..want];
            let converged = top.iter().all(|&i| {
                (b * eig.eigenvectors[(m - 1, i)]).abs() <= opts.tol * eig.eigenvalues[i].abs()
            });
            if converged || b == 0.0 {
                // Ritz vectors, smallest λ first (largest θ).
                let mut values = Vec::new();
                let mut vectors = Vec::new();
                let mut residuals = Vec::new();
                for &i in top {
                    let theta = eig.eigenvalues[i];
                    let lam = sigma + 1.0 / theta;
                    let mut u = vec![0.0; n];
                    for (r, v) in basis.iter().take(m).enumerate() {
                        let c = eig.eigenvectors[(r, i)];
                        u.par_iter_mut().zip(v).for_each(|(u, v)| *u += c * v);
                    }
                    let nu = dot(&u, &u).sqrt();
                    u.iter_mut().for_each(|x| *x /= nu);
                    let ku = spmv(&k, &u);
                    let res: f64 = ku
                        .iter()
                        .zip(&u)
                        .map(|(a, b)| (a - lam * b).powi(2))
                        .sum::<f64>()
                        .sqrt()
                        / dot(&ku, &ku).sqrt();
                    values.push(lam);
                    vectors.push(u);
                    residuals.push(res);
                }
                return Ok(EigenResult {
                    values,
                    vectors,
                    residuals,
                    rigid: rigid_rq,
                    sigma,
                    iterations: m,
                    factor_s,
                    lanczos_s: t.elapsed().as_secs_f64(),
                });
            }
        }
        beta.push(b);
        w.iter_mut().for_each(|x| *x /= b);
        basis.push(w);
    }
    Err(EigenError::NotConverged(max_iter))
}
