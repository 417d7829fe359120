//! The frame's stiffness K(V, r) (`fem::beam`, 6 DOFs per node) and its smallest positive
//! eigenpair λ*_min, ũ with the six rigid motions deflated (§3.2–3.3): the worst-case load of
//! unit norm deforms the frame by 1/λ*_min, along ũ.

use crate::initial::FrameModel;
use fem::beam::{BeamMaterial, Frame};
use fem::eigen::{EigenError, EigenOptions, rigid_modes, smallest_positive};

/// The frame as `fem` beams of `material`.
pub fn beams(m: &FrameModel, material: BeamMaterial) -> Frame {
    Frame {
        nodes: m.nodes.clone(),
        beams: m
            .beams
            .iter()
            .zip(&m.radii)
            .map(|(&[a, b], &r)| (a as usize, b as usize, r))
            .collect(),
        material: Some(material),
    }
}

/// Why the frame's stiffness or eigenpair could not be computed.
#[derive(Debug, thiserror::Error)]
pub enum StiffnessError {
    /// A beam cannot be assembled (zero length, a radius that is not positive).
    #[error(transparent)]
    Frame(#[from] fem::beam::FrameError),
    /// The eigen-solver failed (a mechanism: the frame is not rigid).
    #[error(transparent)]
    Eigen(#[from] EigenError),
}

/// λ*_min (N/mm) and its unit eigenvector ũ (6 DOFs per node).
pub fn smallest_mode(
    m: &FrameModel,
    material: BeamMaterial,
) -> Result<(f64, Vec<f64>), StiffnessError> {
    let f = beams(m, material);
    let k = f.stiffness()?;
    // Ritz residuals to 1e-6: ũ to about that, λ far better (its error goes as the residual
    // squared), enough for a step whose λ is checked afterwards. Tighter, the optimiser's
    // trial designs often did not converge in 400 Lanczos steps (BENCHMARKS: a 2000-node
    // frame's optimisation took 412 s at 1e-8, 75 s at 1e-6).
    let opts = EigenOptions {
        tol: 1e-6,
        ..EigenOptions::default()
    };
    let r = smallest_positive(&k, &rigid_modes(&m.nodes, true), &opts)?;
    Ok((r.values[0], r.vectors[0].clone()))
}
