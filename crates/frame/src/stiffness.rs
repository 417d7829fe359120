//! The frame's stiffness K(V, r) (`fem::beam`, 6 DOFs per node) and its smallest positive
//! eigenpair λ*_min, ũ with the six rigid motions deflated (§3.2–3.3): the worst-case load of
//! unit norm deforms the frame by 1/λ*_min, along ũ.

use crate::initial::FrameModel;
use fem::beam::{BeamMaterial, Frame};
use fem::eigen::{EigenError, EigenOptions, rigid_modes, smallest_positive};

/// The radius `fem` models beam j with: r_j for a strut; for a surface beam, the round
/// section of the shell strip it prints, 2 r_j a_j / l_j (its volume of eq. 6 over its
/// length), so π ρ² l_j = 2 r_j a_j. Read as a rod of radius r_j, a surface beam stood for a
/// shell far weaker than the one printed (π r² against 2 r a / l, some 10× less), and the
/// optimiser put into struts what the printed part needed in its shell (BENCHMARKS, issue
/// 21). A surface beam that stands for no area (a_j = 0) stays a rod.
pub fn section_radius(m: &FrameModel, j: usize) -> f64 {
    let r = m.radii[j];
    if !m.beam_on_surface[j] || m.area[j] <= 0.0 {
        return r;
    }
    let [a, b] = m.beams[j].map(|i| geom::glam::DVec3::from(m.nodes[i as usize]));
    (2.0 * r * m.area[j] / (std::f64::consts::PI * a.distance(b))).sqrt()
}

/// dρ_j/dr_j of [`section_radius`]: 1 for a strut, ρ/(2r) for a surface beam's strip.
pub fn d_section_radius(m: &FrameModel, j: usize) -> f64 {
    if !m.beam_on_surface[j] || m.area[j] <= 0.0 {
        return 1.0;
    }
    section_radius(m, j) / (2.0 * m.radii[j])
}

/// The frame as `fem` beams of `material`, each at its [`section_radius`].
pub fn beams(m: &FrameModel, material: BeamMaterial) -> Frame {
    Frame {
        nodes: m.nodes.clone(),
        beams: m
            .beams
            .iter()
            .enumerate()
            .map(|(j, &[a, b])| (a as usize, b as usize, section_radius(m, j)))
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
