//! EvalStructure (Algorithm 1) with GatherSeeds (Algorithm 2), literally: the reference that
//! the fast path and the WGSL kernel are checked against.

use crate::FoamParams;
use glam::{IVec3, Vec3};

/// Relative tolerance of the "no other seed claims pl" test: pl is equidistant to N[0], N[i]
/// and N[j] only up to rounding.
pub(crate) const CLAIM_TOL: f32 = 1e-5;

/// The coarse cell containing p.
#[inline]
pub(crate) fn coarse_cell(p: Vec3, l0: f32) -> IVec3 {
    (p / l0).floor().as_ivec3()
}

/// Algorithm 2: the seeds of the 2-ring around q's cell, then of the 2-ring around the
/// closest seed's cell; the closest seed first.
pub(crate) fn gather_seeds(p: &FoamParams, q: Vec3) -> Vec<Vec3> {
    let cq = coarse_cell(q, p.cell);
    let mut n = Vec::with_capacity(256);
    let ring = |c: IVec3| {
        (-2..=2).flat_map(move |k| {
            (-2..=2).flat_map(move |j| (-2..=2).map(move |i| c + IVec3::new(i, j, k)))
        })
    };
    for c in ring(cq) {
        p.cell_seeds(c, &mut n);
    }
    // The first of equally near seeds, as the kernel's strict `<` scan picks it.
    let mut closest = 0;
    for s in 1..n.len() {
        if len2(n[s] - q) < len2(n[closest] - q) {
            closest = s;
        }
    }
    let cs = coarse_cell(n[closest], p.cell);
    for c in ring(cs) {
        if (c - cq).abs().max_element() > 2 {
            p.cell_seeds(c, &mut n);
        }
    }
    n.swap(0, closest);
    n
}

/// |v|² summed as the WGSL kernel does.
#[inline]
pub(crate) fn len2(v: Vec3) -> f32 {
    v.x * v.x + v.y * v.y + v.z * v.z
}

/// The line of points equidistant to a, b, c: (circumcentre, direction), or None when the
/// three are (nearly) collinear.
#[inline]
pub(crate) fn bisector_line(a: Vec3, b: Vec3, c: Vec3) -> Option<(Vec3, Vec3)> {
    let (u, v) = (b - a, c - a);
    let w = u.cross(v);
    let ww = len2(w);
    if ww <= 1e-12 * len2(u) * len2(v) {
        return None;
    }
    let center = a + (len2(u) * v.cross(w) + len2(v) * w.cross(u)) / (2.0 * ww);
    Some((center, w))
}

/// Algorithm 1: is q inside a beam of the foam?
pub fn eval_reference(p: &FoamParams, q: Vec3) -> bool {
    let n = gather_seeds(p, q);
    let tau2 = p.radius * p.radius;
    for i in 1..n.len() {
        for j in i + 1..n.len() {
            let Some((c, d)) = bisector_line(n[0], n[i], n[j]) else {
                continue;
            };
            let pl = c + d * ((q - c).dot(d) / len2(d));
            if len2(q - pl) > tau2 {
                continue;
            }
            let d0 = len2(n[0] - pl);
            let claimed =
                (1..n.len()).any(|k| k != i && k != j && d0 > len2(n[k] - pl) * (1.0 + CLAIM_TOL));
            if !claimed {
                return true;
            }
        }
    }
    false
}
