//! The width optimisation of Algorithm 1 (§4.2.1, W.Opt.): each round a two-material voxel
//! FEM of the channel; every design node whose neighbourhood (the sphere of radius
//! max(w/2, one voxel)) holds a stress above χ has its width raised by δ = 2 mm, up to its
//! bound; stop when the stress is below χ, when no width can rise, or after the round limit,
//! and say which.
//!
//! The bound here is w̄ = P/2 − T_wall: the spacing of neighbouring sheets of a uniform
//! Schwarz P along an axis (P/2) less one wall between two channels — not the medial-axis
//! bound of eq. 8–9, which
//! is not built. The period optimisation (eq. 10, P.Opt.) is not built either.

use crate::field::Design;

/// Options of the width optimisation.
#[derive(Clone, Copy, Debug)]
pub struct WidthOptions {
    /// δ, the step of a width, mm (§4.2.1). Default value: 2.
    pub delta_mm: f32,
    /// Most rounds (each one FEM). Default value: 6.
    pub max_rounds: usize,
}

impl Default for WidthOptions {
    fn default() -> Self {
        WidthOptions {
            delta_mm: 2.0,
            max_rounds: 6,
        }
    }
}

/// The width bound of a node of period `period_mm` with walls `wall_mm` (see the module
/// docs).
pub fn width_bound(period_mm: f32, wall_mm: f32) -> f32 {
    0.5 * period_mm - wall_mm
}

/// Raises by `delta` (clamped to the bound, never lowered) the width of every design node whose
/// neighbourhood in `von_mises` (per element, on the design's own grid) exceeds `chi`.
/// Returns how many widths rose.
pub fn raise_widths(
    design: &mut Design,
    von_mises: &[f32],
    chi: f32,
    delta: f32,
    wall_mm: f32,
) -> usize {
    let g = &design.period;
    let [nx, ny, nz] = g.dims;
    assert_eq!(von_mises.len(), nx * ny * nz);
    let h = g.spacing;
    let old = design.width.clone();
    let mut raised = 0;
    for k in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                let e = (k * ny + j) * nx + i;
                let bound = width_bound(g.data[e], wall_mm);
                if old[e] >= bound {
                    continue;
                }
                let r = (0.5 * old[e]).max(h);
                let q = (r / h).floor() as isize;
                let mut weak = false;
                'search: for dk in -q..=q {
                    for dj in -q..=q {
                        for di in -q..=q {
                            let d2 = (di * di + dj * dj + dk * dk) as f32 * h * h;
                            let (a, b, c) = (i as isize + di, j as isize + dj, k as isize + dk);
                            if d2 > r * r
                                || a < 0
                                || b < 0
                                || c < 0
                                || a >= nx as isize
                                || b >= ny as isize
                                || c >= nz as isize
                            {
                                continue;
                            }
                            if von_mises[(c as usize * ny + b as usize) * nx + a as usize] > chi {
                                weak = true;
                                break 'search;
                            }
                        }
                    }
                }
                if weak {
                    design.width[e] = (old[e] + delta).min(bound);
                    raised += 1;
                }
            }
        }
    }
    raised
}

#[cfg(test)]
mod tests {
    use super::*;
    use geom::glam::Vec3;
    use geom::grid::Grid3;

    /// Nodes within max(w/2, h) of an element above χ rise by δ, clamped to P/2 − T_wall;
    /// the others keep their width.
    #[test]
    fn widths_rise_by_delta_near_weak_elements_up_to_their_bound() {
        let dims = [10, 1, 1];
        let mut d = Design {
            period: Grid3::filled(Vec3::ZERO, 1.0, dims, 8.0f32),
            gamma: vec![1.0; 10],
            width: vec![2.0; 10],
        };
        d.width[9] = 3.0;
        let mut vm = vec![5.0f32; 10];
        vm[2] = 30.0;
        vm[9] = 30.0;
        let n = raise_widths(&mut d, &vm, 20.0, 2.0, 0.8);
        // Radius max(1, 1) = 1: nodes 1, 2, 3 and 8 (9 is at its bound 3.2 after one step).
        assert_eq!(n, 5, "{:?}", d.width);
        for (i, &w) in d.width.iter().enumerate() {
            let want = match i {
                1..=3 => 3.2,
                8 => 3.2,
                9 => 3.2,
                _ => 2.0,
            };
            assert!((w - want).abs() < 1e-6, "{i}: {w}");
        }
    }
}
