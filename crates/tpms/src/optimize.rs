//! The width optimisation of Algorithm 1 (§4.2.1, W.Opt.): each round the judge of the
//! injected part (`fem::judge`, each material's stress on its own); every design node whose neighbourhood (the sphere of radius
//! max(w/2, one voxel)) holds a stress above χ has its width raised by δ = 2 mm, up to its
//! bound; stop when the stress is below χ, when no width can rise, or after the round limit,
//! and say which.
//!
//! The bound is the caller's, per node: [`crate::infill`] passes eq. 8–9's w̄
//! ([`crate::medial::width_bound`]) less one wall T_wall, so that a printed wall stays between
//! the channel's sheets where they meet at a medial axis.
//!
//! The period optimisation of §4.2.2 (eq. 10, P.Opt.): the zero-set nodes whose
//! neighbourhood is weak (above χ) or strong (below 1.5 MPa) are the control points of a
//! mask M, and P := P(1 + kM); the loop in [`crate::infill`] checks each step against the
//! channel's connectivity and halves k when it would split the channel.

use crate::field::Design;
use geom::grid::Grid3;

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

/// The largest of `von_mises` (per node of the grid `g`) within `r` mm of node `(i, j, k)`,
/// its NaNs (unknown) skipped: NaN when all are, which compares neither above χ nor below
/// the strong bound, so such a node is left as it is.
fn neighbourhood_max(g: &Grid3<f32>, von_mises: &[f32], [i, j, k]: [usize; 3], r: f32) -> f32 {
    let [nx, ny, nz] = g.dims;
    let h = g.spacing;
    // The reach, clamped to the grid: a width far beyond the part must not loop over void.
    let q = (r / h).floor().min(nx.max(ny).max(nz) as f32) as isize;
    let span = |c: usize, n: usize| (-q.min(c as isize))..=q.min(n as isize - 1 - c as isize);
    let mut top = f32::NAN;
    for dk in span(k, nz) {
        for dj in span(j, ny) {
            for di in span(i, nx) {
                let d2 = (di * di + dj * dj + dk * dk) as f32 * h * h;
                if d2 > r * r {
                    continue;
                }
                let (a, b, c) = (i as isize + di, j as isize + dj, k as isize + dk);
                top = top.max(von_mises[(c as usize * ny + b as usize) * nx + a as usize]);
            }
        }
    }
    top
}

/// The neighbourhood of a design node (§4.2.1): the sphere of radius w/2, at least one grid
/// spacing (a node between voxels would see none otherwise).
fn radius(width: f32, h: f32) -> f32 {
    (0.5 * width).max(h)
}

/// The design nodes whose neighbourhood in `von_mises` (per element, on the design's own grid)
/// exceeds `chi` (§4.2.1's weak nodes): those [`raise_widths`] raises.
pub fn weak_nodes(design: &Design, von_mises: &[f32], chi: f32) -> Vec<usize> {
    let g = &design.period;
    let [nx, ny, _] = g.dims;
    assert_eq!(von_mises.len(), g.data.len());
    (0..g.data.len())
        .filter(|&e| {
            let ijk = [e % nx, e / nx % ny, e / (nx * ny)];
            neighbourhood_max(g, von_mises, ijk, radius(design.width[e], g.spacing)) > chi
        })
        .collect()
}

/// Raises by `delta` (clamped to the node's `bound`, mm, never lowered) the width of each
/// design node of `weak` ([`weak_nodes`]) below its bound.
/// Returns how many widths rose.
pub fn raise_widths(design: &mut Design, weak: &[usize], delta: f32, bound: &[f32]) -> usize {
    let mut raised = 0;
    for &e in weak {
        let w = &mut design.width[e];
        if *w < bound[e] {
            *w = (*w + delta).min(bound[e]);
            raised += 1;
        }
    }
    raised
}

/// Options of the period optimisation (§4.2.2, eq. 10).
#[derive(Clone, Copy, Debug)]
pub struct PeriodOptions {
    /// The first step k of eq. 10. Default value: 0.05 (the paper's).
    pub k: f32,
    /// k is halved each time a step would split the channel; below this the period
    /// optimisation stops ("k gradually diminishing to zero"). Default value: 0.05/16.
    pub k_min: f32,
    /// Strong regions: a neighbourhood whose largest stress is below this, MPa (§4.2.2).
    /// Default value: 1.5.
    pub strong_mpa: f32,
}

impl Default for PeriodOptions {
    fn default() -> Self {
        PeriodOptions {
            k: 0.05,
            k_min: 0.05 / 16.0,
            strong_mpa: 1.5,
        }
    }
}

/// The control points of eq. 10: the nodes on the zero set (`on_tp`) inside the part
/// (`inside`) whose neighbourhood is weak (its largest stress above `chi`, when `weak` is
/// asked for) or strong (below `strong`).
pub fn period_controls(
    design: &Design,
    on_tp: &[bool],
    inside: &[bool],
    von_mises: &[f32],
    chi: f32,
    strong: f32,
    weak: bool,
) -> Vec<usize> {
    let g = &design.period;
    let [nx, ny, _] = g.dims;
    assert_eq!(von_mises.len(), g.data.len());
    (0..g.data.len())
        .filter(|&e| {
            if !(on_tp[e] && inside[e]) {
                return false;
            }
            let ijk = [e % nx, e / nx % ny, e / (nx * ny)];
            let top = neighbourhood_max(g, von_mises, ijk, radius(design.width[e], g.spacing));
            (weak && top > chi) || top < strong
        })
        .collect()
}

/// Eq. 10: P := P(1 + kM), no period beyond `max_period_mm`.
pub fn lengthen_periods(design: &mut Design, mask: &[f32], k: f32, max_period_mm: f32) {
    for (p, &m) in design.period.data.iter_mut().zip(mask) {
        *p = (*p * (1.0 + k * m)).min(max_period_mm.max(*p));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use geom::glam::Vec3;

    /// Nodes within max(w/2, h) of an element above χ rise by δ, clamped to their bound;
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
        let weak = weak_nodes(&d, &vm, 20.0);
        assert_eq!(weak, [1, 2, 3, 8, 9]);
        let n = raise_widths(&mut d, &weak, 2.0, &[3.2; 10]);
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
