//! # fem — finite elements for Trabecula's design loops
//!
//! Planned (issue "fem crate"): voxel linear elasticity on 8-node hexahedra solved by
//! matrix-free multigrid-preconditioned CG, periodic homogenization (6×6 C^H and its nearest
//! isotropic tensor), 3-D beam frames with analytic radius/position derivatives, and sparse
//! eigen-solvers with rigid-mode deflation.
//!
//! Built so far: the isotropic elasticity constants every element needs. Nothing else here
//! pretends to work yet.

/// Lamé parameters (λ, μ) in MPa of an isotropic material with Young's modulus `e` (MPa) and
/// Poisson's ratio `nu`.
pub fn lame(e: f64, nu: f64) -> (f64, f64) {
    (
        e * nu / ((1.0 + nu) * (1.0 - 2.0 * nu)),
        e / (2.0 * (1.0 + nu)),
    )
}

#[cfg(test)]
mod tests {
    #[test]
    fn lame_of_pla() {
        // E = 1200 MPa, ν = 0.35: λ = 1037.037…, μ = 444.444… MPa.
        let (l, m) = super::lame(1200.0, 0.35);
        assert!((l - 1200.0 * 0.35 / (1.35 * 0.3)).abs() < 1e-9);
        assert!((m - 1200.0 / 2.7).abs() < 1e-9);
    }
}
