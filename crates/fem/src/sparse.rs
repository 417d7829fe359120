//! Sparse symmetric positive definite factorisation (faer's supernodal Cholesky with AMD
//! ordering), shared by the eigen-solver and the frame solver.

use faer::linalg::solvers::Solve;
use faer::sparse::{SparseColMat, Triplet};

pub struct SparseCholesky {
    n: usize,
    llt: faer::sparse::linalg::solvers::Llt<usize, f64>,
}

impl SparseCholesky {
    /// Factors the n×n matrix given by its lower-triangle entries (row ≥ col; duplicates are
    /// summed). Errors when it is not positive definite.
    pub fn new(n: usize, lower: &[(usize, usize, f64)]) -> Result<SparseCholesky, String> {
        let tri: Vec<Triplet<usize, usize, f64>> = lower
            .iter()
            .map(|&(r, c, v)| Triplet::new(r, c, v))
            .collect();
        let a = SparseColMat::<usize, f64>::try_new_from_triplets(n, n, &tri)
            .map_err(|e| format!("{e:?}"))?;
        let llt = a
            .sp_cholesky(faer::Side::Lower)
            .map_err(|e| e.to_string())?;
        Ok(SparseCholesky { n, llt })
    }

    pub fn solve(&self, b: &[f64]) -> Vec<f64> {
        let mut x = faer::Mat::<f64>::from_fn(self.n, 1, |i, _| b[i]);
        self.llt.solve_in_place(&mut x);
        (0..self.n).map(|i| x[(i, 0)]).collect()
    }
}
