//! Cavities (§3.2, Fig. 4): each cell's cavity is the cell scaled about its centre by
//! σ = (w − t)/w, w the cell's horizontal axial length and t the wall it loses along that
//! axis, so the cell keeps the volume fraction x = 1 − σ³ = 1 − ((w − t)/w)³ of solid.
//! Thicknesses are discrete: `levels` volume fractions evenly spaced from 1 (solid) down to
//! `x_lo` (Fig. 4: six levels, 0.2 apart, from solid to empty).
//!
//! ## The wall, axial and normal
//! Scaling by σ about the centre moves every face plane towards the centre by (1 − σ) of
//! its distance: a face at the cell's inradius r_in (the distance in mm from the centre to
//! each face plane; all faces of a cell are at the same distance, see [`inradius`]) keeps a
//! wall of (1 − σ)·r_in measured along its normal, while along the horizontal axis (the
//! vertex at w/2 from the centre) it keeps (1 − σ)·w/2, the paper's t/2. So the paper's
//! axial t and the normal half-wall t_n of a cell are
//!
//!   t_n = (1 − σ)·r_in = t·r_in/w,
//!
//! with r_in = R·s/|B⁻¹| (R = 1 for an octahedron, ½ for a tetrahedron, s = 2^ℓ, B the
//! lattice box): at h = 2w, |B⁻¹| = 1.5·(2/w), so r_in = w/3 for an octahedron and w/6 for a
//! tetrahedron of the finest level, and t_n = t/3 and t/6. The printed wall between two
//! face-adjacent cavities is the two cells' normal half-walls added: the cavity faces are
//! parallel to the shared face, one on each side.
//!
//! ## Bounds on t
//! - The minimum printable wall T_min (eq. 17–18) is taken *normal to the faces*, what a
//!   nozzle or a resin layer has to print: each cell keeps t_n ≥ T_min/2, i.e.
//!   σ ≤ 1 − T_min/(2·r_in) and X ≥ X_min = 1 − (1 − T_min/(2·r_in))³ (eq. 18 with
//!   t_min/w replaced by T_min/(2·r_in)); then every wall between two cavities is at least
//!   T_min thick along its normal (`tests/octet_walls.rs` samples it). A cell too small for
//!   any cavity (r_in ≤ T_min/2) stays solid. The paper's own reading, t ≥ T_min/2 of the
//!   axial length, leaves a finest tetrahedron at h = 2w with a normal wall of T_min/6 on
//!   each side (0.033 mm at T_min = 0.4 mm, w = 2 mm): not printable.
//!   Cells that end below X_min are merged into their parent (§4.4) or raised to it.
//! - The longest bridge ε_max (eq. 3–4): under a shell facet that overhangs more than α the
//!   cavity's bridge ε = √2·(2w − 2t) must stay below ε_max, so x ≥ 1 − (√2·ε_max/(4w))³.

use crate::lattice::{CellKey, Frame};

/// The cavity scale σ of a volume fraction x: σ = (1 − x)^(1/3).
pub fn sigma_of(x: f64) -> f64 {
    (1.0 - x.clamp(0.0, 1.0)).cbrt()
}

/// The volume fraction of a cavity scale: x = 1 − σ³.
pub fn x_of_sigma(s: f64) -> f64 {
    1.0 - s * s * s
}

/// The wall t (mm) that leaves volume fraction x in a cell of axial length w: w·(1 − σ).
pub fn wall_of(x: f64, w: f64) -> f64 {
    w * (1.0 - sigma_of(x))
}

/// Eq. 18 normal to the faces: the least volume fraction of a cell of inradius `r_in` (mm)
/// whose cavity leaves a wall of at least T_min/2 (`t_min` mm) along every face normal,
/// 1 − (1 − T_min/(2·r_in))³; 1 (solid) when the cell is too small for such a cavity.
pub fn x_min_wall(r_in: f64, t_min: f64) -> f64 {
    let r = (1.0 - 0.5 * t_min / r_in).max(0.0);
    1.0 - r * r * r
}

/// Eq. 4: the least volume fraction whose cavity bridges at most ε_max under a shell facet.
pub fn x_min_bridge(w: f64, eps_max: f64) -> f64 {
    let r = (2f64.sqrt() * eps_max / (4.0 * w)).min(1.0);
    1.0 - r * r * r
}

/// Eq. 3: the bridge ε = √2·(2w − 2t) of a cell of axial length w at volume fraction x.
pub fn bridge_of(x: f64, w: f64) -> f64 {
    2f64.sqrt() * (2.0 * w - 2.0 * wall_of(x, w))
}

/// The `n` discrete volume fractions from 1 down to `x_lo`, evenly spaced (n ≥ 2).
pub fn levels(n: usize, x_lo: f64) -> Vec<f64> {
    (0..n)
        .map(|k| 1.0 - k as f64 * (1.0 - x_lo) / (n - 1) as f64)
        .collect()
}

/// A cell's horizontal axial length, mm: w·2^ℓ for an octahedron; a tetrahedron of level ℓ
/// shares its edges with the octahedra of its level, so the same.
pub fn axial_length(frame: &Frame, k: &CellKey) -> f64 {
    2.0 * frame.b.x * k.scale()
}

/// A cell's inradius, mm: the distance from its centre to each of its face planes,
/// R·s/|B⁻¹| (a face n·u = R·s in q-space has the normal (nₓ/Bₓ, nᵧ/Bᵧ, n_z/B_z) in mm).
pub fn inradius(frame: &Frame, k: &CellKey) -> f64 {
    let inv = (1.0 / (frame.b.x * frame.b.x)
        + 1.0 / (frame.b.y * frame.b.y)
        + 1.0 / (frame.b.z * frame.b.z))
        .sqrt();
    k.shape.reach() * k.scale() / inv
}

/// The wall (mm) a cell at volume fraction x keeps normal to its faces: (1 − σ)·r_in.
pub fn normal_half_wall(frame: &Frame, k: &CellKey, x: f64) -> f64 {
    (1.0 - sigma_of(x)) * inradius(frame, k)
}

/// Eq. 1: whether a facet of outward normal n is self-supporting as the *ceiling* it forms
/// inside the part: the inner side faces −n, which must lie within π/2 + α of the build
/// direction +z, i.e. n_z ≤ sin α.
pub fn ceiling_supported(n: [f64; 3], alpha: f64) -> bool {
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    len == 0.0 || n[2] / len <= alpha.sin() + 1e-12
}

/// Eq. 1 for a facet as printed: a facet of outward normal n is within the overhang limit
/// when the angle between n and +z is at most π/2 + α.
pub fn facet_supported(n: [f64; 3], alpha: f64) -> bool {
    let len = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
    len == 0.0
        || (n[2] / len).clamp(-1.0, 1.0).acos() <= std::f64::consts::FRAC_PI_2 + alpha + 1e-12
}

/// Whether shape faces tilt at least as steeply as the overhang limit: their outward
/// normals in mm are (±1/Bₓ, ±1/Bᵧ, ±1/B_z), so every face of every cell passes eq. 1 when
/// the downward ones do.
pub fn cell_faces_supported(frame: &Frame, alpha: f64) -> bool {
    let n = [1.0 / frame.b.x, 1.0 / frame.b.y, -1.0 / frame.b.z];
    facet_supported(n, alpha)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn volume_fraction_and_wall_are_inverse() {
        for &x in &[0.0, 0.2, 0.45, 0.8, 1.0] {
            let t = wall_of(x, 2.0);
            let back = 1.0 - ((2.0 - t) / 2.0f64).powi(3);
            assert!((back - x).abs() < 1e-12, "{x}: t {t} gives {back}");
        }
        let l = levels(6, 0.0);
        for (a, b) in l.iter().zip([1.0, 0.8, 0.6, 0.4, 0.2, 0.0]) {
            assert!((a - b).abs() < 1e-12, "{l:?}");
        }
    }

    #[test]
    fn the_bounds_follow_eqs_3_4_17_18() {
        // Eq. 18 normal to the faces at r_in = 2/3 mm (the finest octahedron at w = 2,
        // h = 4), T_min = 0.4: σ = 1 − 0.2/(2/3) = 0.7, X_min = 1 − 0.7³; the wall it keeps
        // is T_min/2 along the normal. A cell of r_in ≤ T_min/2 stays solid.
        assert!((x_min_wall(2.0 / 3.0, 0.4) - (1.0 - 0.343)).abs() < 1e-12);
        let f = Frame {
            origin: Default::default(),
            b: geom::glam::DVec3::new(1.0, 1.0, 2.0),
        };
        let octa = CellKey {
            shape: crate::lattice::Shape::Octa,
            level: 0,
            centre2: [0, 0, 2],
        };
        let tet = CellKey {
            shape: crate::lattice::Shape::TetEven,
            ..octa
        };
        assert!((inradius(&f, &octa) - 2.0 / 3.0).abs() < 1e-12);
        assert!((inradius(&f, &tet) - 1.0 / 3.0).abs() < 1e-12);
        for k in [octa, tet] {
            let x = x_min_wall(inradius(&f, &k), 0.4);
            assert!((normal_half_wall(&f, &k, x) - 0.2).abs() < 1e-12, "{k:?}");
        }
        assert_eq!(x_min_wall(0.15, 0.4), 1.0);
        // At eq. 4's bound the bridge of eq. 3 is exactly ε_max.
        let x = x_min_bridge(2.0, 5.0);
        assert!(
            (bridge_of(x, 2.0) - 5.0).abs() < 1e-9,
            "{}",
            bridge_of(x, 2.0)
        );
        assert!(bridge_of(x + 0.01, 2.0) < 5.0);
        // h/w = 2: faces at atan(2√2) = 70.5° pass α = 45°; h/w = 0.5 fails.
        let f = |h: f64| Frame {
            origin: Default::default(),
            b: geom::glam::DVec3::new(1.0, 1.0, 0.5 * h),
        };
        assert!(cell_faces_supported(&f(4.0), std::f64::consts::FRAC_PI_4));
        assert!(!cell_faces_supported(&f(1.0), std::f64::consts::FRAC_PI_4));
        assert!(ceiling_supported(
            [1.0, 0.0, 1.0],
            std::f64::consts::FRAC_PI_4
        ));
        assert!(!ceiling_supported(
            [0.1, 0.0, 1.0],
            std::f64::consts::FRAC_PI_4
        ));
    }
}
