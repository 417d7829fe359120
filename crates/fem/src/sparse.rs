//! Sparse symmetric positive definite factorisation (faer's supernodal Cholesky with AMD
//! ordering), shared by the eigen-solver and the frame solver.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};

/// Why a sparse matrix could not be factored.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum FactorError {
    /// An entry lies outside the n×n matrix.
    #[error("entry ({row}, {col}) lies outside the {n}×{n} matrix")]
    OutOfRange {
        /// The entry's row.
        row: usize,
        /// The entry's column.
        col: usize,
        /// The matrix order.
        n: usize,
    },
    /// A pivot was not positive: the matrix is singular or indefinite (a structure that is
    /// not held, a shift that is too small).
    #[error("the matrix is not positive definite")]
    NotPositiveDefinite,
    /// The factorisation itself failed (memory).
    #[error("the factorisation failed: {0}")]
    Failed(String),
}

/// The Cholesky factor L Lᵀ of a sparse symmetric positive definite matrix.
pub struct SparseCholesky {
    n: usize,
    llt: faer::sparse::linalg::solvers::Llt<usize, f64>,
}

impl SparseCholesky {
    /// Factors the n×n matrix given by its lower-triangle entries (row ≥ col; duplicates are
    /// summed). Errors when it is not positive definite.
    pub fn new(n: usize, lower: &[(usize, usize, f64)]) -> Result<SparseCholesky, FactorError> {
        if let Some(&(row, col, _)) = lower.iter().find(|&&(r, c, _)| r >= n || c >= n) {
            return Err(FactorError::OutOfRange { row, col, n });
        }
        let tri: Vec<Triplet<usize, usize, f64>> = lower
            .iter()
            .map(|&(r, c, v)| Triplet::new(r, c, v))
            .collect();
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &tri)
            .map_err(|e| FactorError::Failed(format!("{e:?}")))?;
        let llt = a.sp_cholesky(faer::Side::Lower).map_err(|e| match e {
            faer::sparse::linalg::LltError::Numeric(_) => FactorError::NotPositiveDefinite,
            e => FactorError::Failed(e.to_string()),
        })?;
        Ok(SparseCholesky { n, llt })
    }

    /// Factors A − σI for a symmetric CSR matrix A with both triangles and every diagonal
    /// entry stored (as [`crate::beam::Frame::stiffness`] gives it), read in place as its own
    /// CSC transpose: no triplets to sort. `None` when a diagonal entry is missing.
    pub fn shifted(
        a: &sprs::CsMat<f64>,
        sigma: f64,
    ) -> Option<Result<SparseCholesky, FactorError>> {
        let a = if a.is_csr() { a.view() } else { return None };
        let n = a.rows();
        let indptr = a.indptr().to_proper().into_owned();
        let indices = a.indices().to_vec();
        let mut values = a.data().to_vec();
        for r in 0..n {
            let row = &indices[indptr[r]..indptr[r + 1]];
            let d = row.binary_search(&r).ok()?;
            values[indptr[r] + d] -= sigma;
        }
        let sym = faer::sparse::SymbolicSparseColMat::new_checked(n, n, indptr, None, indices);
        let mat = SparseColMat::<usize, f64>::new(sym, values);
        Some(
            mat.sp_cholesky(faer::Side::Lower)
                .map(|llt| SparseCholesky { n, llt })
                .map_err(|e| match e {
                    faer::sparse::linalg::LltError::Numeric(_) => FactorError::NotPositiveDefinite,
                    e => FactorError::Failed(e.to_string()),
                }),
        )
    }

    /// Factors the n×n symmetric matrix whose lower triangle is given in compressed columns
    /// (column pointers, row indices sorted within each column, values), when its factor
    /// holds at most `max_factor` values (the ordering and fill are found first, cheaply);
    /// `Ok(None)` when it would hold more.
    pub fn lower_csc_within(
        n: usize,
        col_ptr: Vec<usize>,
        row_idx: Vec<usize>,
        values: Vec<f64>,
        max_factor: usize,
    ) -> Result<Option<SparseCholesky>, FactorError> {
        let sym = faer::sparse::SymbolicSparseColMat::new_checked(n, n, col_ptr, None, row_idx);
        let fill = faer::sparse::linalg::cholesky::factorize_symbolic_cholesky(
            sym.as_ref(),
            faer::Side::Lower,
            Default::default(),
            Default::default(),
        )
        .map_err(|e| FactorError::Failed(format!("{e:?}")))?
        .len_val();
        if fill > max_factor {
            return Ok(None);
        }
        let mat = SparseColMat::<usize, f64>::new(sym, values);
        mat.sp_cholesky(faer::Side::Lower)
            .map(|llt| Some(SparseCholesky { n, llt }))
            .map_err(|e| match e {
                faer::sparse::linalg::LltError::Numeric(_) => FactorError::NotPositiveDefinite,
                e => FactorError::Failed(e.to_string()),
            })
    }

    /// x = A⁻¹ b.
    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut x = faer::Mat::<f64>::from_fn(self.n, 1, |i, _| b[i]);
        self.llt.solve_in_place(&mut x);
        (0..self.n).map(|i| x[(i, 0)]).collect()
    }

    /// X = A⁻¹ B for the columns of B (each of length n) at once: one pass over the factor
    /// for the whole block, which is several times faster per column than [`Self::solve`].
    pub fn solve_columns(&self, b: &[Vec<f64>]) -> Vec<Vec<f64>> {
        let mut x = faer::Mat::<f64>::from_fn(self.n, b.len(), |i, j| b[j][i]);
        self.llt.solve_in_place(&mut x);
        (0..b.len())
            .map(|j| (0..self.n).map(|i| x[(i, j)]).collect())
            .collect()
    }
}

/// y = K x for a CSR matrix.
pub(crate) fn matvec(k: &sprs::CsMat<f64>, x: &[f64]) -> Vec<f64> {
    k.outer_iterator()
        .map(|row| row.iter().map(|(c, v)| v * x[c]).sum())
        .collect()
}

/// Solves K u = f for the DOFs that are not `held`, with u = `up` on the held ones (their
/// couplings moved to the right-hand side); sparse Cholesky of the free block. Errors when the
/// free block is not positive definite (the structure is not held).
pub(crate) fn solve_held(
    k: &sprs::CsMat<f64>,
    held: &[bool],
    f: &[f64],
    up: &[f64],
) -> Result<Vec<f64>, FactorError> {
    let n = f.len();
    let mut index = vec![usize::MAX; n];
    let mut free = Vec::new();
    for d in (0..n).filter(|&d| !held[d]) {
        index[d] = free.len();
        free.push(d);
    }
    let uh: Vec<f64> = (0..n).map(|d| if held[d] { up[d] } else { 0.0 }).collect();
    let kuh = matvec(k, &uh);
    let lower: Vec<(usize, usize, f64)> = k
        .iter()
        .filter(|&(_, (r, c))| {
            index[r] != usize::MAX && index[c] != usize::MAX && index[c] <= index[r]
        })
        .map(|(v, (r, c))| (index[r], index[c], *v))
        .collect();
    let chol = SparseCholesky::new(free.len(), &lower)?;
    let x = chol.solve(&free.iter().map(|&d| f[d] - kuh[d]).collect::<Vec<_>>());
    let mut u = uh;
    for (a, &d) in free.iter().enumerate() {
        u[d] = x[a];
    }
    Ok(u)
}
