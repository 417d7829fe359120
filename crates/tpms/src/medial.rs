//! The width bound of §4.2.1 (eq. 8–9): w̄ = 2·min(dis(p, MA⁺), dis(p, MA⁻)) at the point p of
//! the zero set TP nearest to each design node, MA± the medial axes of the two sides {F > 0}
//! and {F < 0}.
//!
//! Eq. 9 reads the distance to MA⁺ off the signed-distance field: the largest d for which the
//! offset surface f(d) still passes at distance d from p. That is the radius of the largest
//! ball tangent to TP at p on the positive side that holds no point of TP (a larger offset
//! folds over itself near p: the ball's centre is the point of MA⁺ that p's normal meets).
//! Here it is computed on TP itself rather than through a gridded distance field (no grid
//! error in the distance): TP is sampled where it crosses the edges of a grid of spacing
//! P_min/`samples_per_period` (each crossing refined by regula falsi on F in f64, so every
//! sample lies on TP), and the ball through p tangent to the normal n = ∇F/|∇F| with a sample
//! q on its boundary has radius |q − p|²/(2 (q − p)·n) (the shrinking-ball construction): its
//! least value over the samples with (q − p)·n > 0 is dis(p, MA⁺), over (q − p)·n < 0
//! dis(p, MA⁻). As q nears p that value tends to the curvature radius 1/κ along q's
//! direction, which the samples reach only to O(step²); so the principal curvatures at p
//! (from F's Hessian) cap the radii too, and a bound limited by the surface's own bending
//! (where the offset develops a cusp) comes out exactly.
//!
//! Checked on a uniform Schwarz P of period P (tests below, derivation there): at its flat
//! points (P/4, P/4, P/4) the largest empty balls are centred on the lattice nodes
//! (0, 0, 0) and (P/2, P/2, P/2), w̄ = √3·P/2; at a neck point (P/2, P/4, 0) the principal
//! curvatures are ±2π/P, w̄ = P/π.

use crate::field::{Design, Form, TpmsField};
use geom::field::Field;
use geom::glam::{DVec3, Vec3};
use rayon::prelude::*;

/// How finely TP is sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct MedialOptions {
    /// Sample grid steps per smallest period. Default value: 16.
    pub samples_per_period: f32,
    /// The sample grid's most nodes; a finer grid is coarsened to this. Default value:
    /// 16 000 000.
    pub max_nodes: usize,
    /// Polled per layer of the sample grid (16 M nodes take seconds): when it asks, the
    /// sampling stops and the bound is empty, for the caller, which polls it next, to
    /// discard. Default value: never.
    pub cancel: geom::process::Cancel,
}

impl Default for MedialOptions {
    fn default() -> Self {
        MedialOptions {
            samples_per_period: 16.0,
            max_nodes: 16_000_000,
            cancel: Default::default(),
        }
    }
}

/// Points of TP bucketed on a uniform grid for the ball searches.
pub struct ZeroSet {
    /// The sample grid's step, mm.
    pub spacing: f32,
    lo: Vec3,
    cell: f32,
    dims: [usize; 3],
    /// Per bucket, the first index into `points` (and one past the last bucket).
    start: Vec<u32>,
    points: Vec<DVec3>,
}

impl ZeroSet {
    /// TP of `field` (its raw F) sampled over `lo`..`hi` on a grid of step `spacing` mm;
    /// `cancel` is polled per layer (asked: an empty set).
    pub fn sample(
        field: &TpmsField,
        lo: Vec3,
        hi: Vec3,
        spacing: f32,
        cancel: &geom::process::Cancel,
    ) -> ZeroSet {
        let raw = field.with_form(Form::Solid { level: 0.0 });
        let dims = ((hi - lo) / spacing)
            .ceil()
            .to_array()
            .map(|n| n.max(1.0) as usize + 1);
        let [nx, ny, nz] = dims;
        let at =
            |i: usize, j: usize, k: usize| lo + Vec3::new(i as f32, j as f32, k as f32) * spacing;
        // −F at every node (the solid form at level 0), a layer at a time.
        let layers: Option<Vec<Vec<f32>>> = (0..nz)
            .into_par_iter()
            .map(|k| {
                (!cancel.requested()).then(|| {
                    (0..nx * ny)
                        .map(|e| raw.eval(at(e % nx, e / nx, k)))
                        .collect()
                })
            })
            .collect();
        let Some(layers) = layers else {
            return ZeroSet {
                spacing,
                lo,
                cell: 1.0,
                dims: [1, 1, 1],
                start: vec![0, 0],
                points: Vec::new(),
            };
        };
        let values = layers.concat();
        let stop = std::sync::atomic::AtomicBool::new(false);
        let points: Vec<DVec3> = (0..nx * ny * nz)
            .into_par_iter()
            .flat_map_iter(|e| {
                let (i, j, k) = (e % nx, e / nx % ny, e / (nx * ny));
                let v = values[e];
                let mut out = Vec::new();
                // Polled once a row; asked, the rest of the set is left empty.
                if i == 0 && cancel.requested() {
                    stop.store(true, std::sync::atomic::Ordering::Relaxed);
                }
                if stop.load(std::sync::atomic::Ordering::Relaxed) {
                    return out;
                }
                for (di, dj, dk) in [(1, 0, 0), (0, 1, 0), (0, 0, 1)] {
                    let (a, b, c) = (i + di, j + dj, k + dk);
                    if a >= nx || b >= ny || c >= nz {
                        continue;
                    }
                    let w = values[(c * ny + b) * nx + a];
                    if (v < 0.0) == (w < 0.0) {
                        continue;
                    }
                    let (p, q) = (at(i, j, k).as_dvec3(), at(a, b, c).as_dvec3());
                    let (fp, fq) = (field.tpms_value(p), field.tpms_value(q));
                    let sp = fp > 0.0;
                    if sp == (fq > 0.0) {
                        // The f32 values crossed, the f64 ones do not: an end lies on TP
                        // within rounding.
                        out.push(if fp.abs() < fq.abs() { p } else { q });
                        continue;
                    }
                    out.push(refine(|x| field.tpms_value(x), p, q, fp, fq));
                }
                out
            })
            .collect();
        ZeroSet::bucket(points, lo, hi, spacing)
    }

    fn bucket(points: Vec<DVec3>, lo: Vec3, hi: Vec3, spacing: f32) -> ZeroSet {
        let cell = 4.0 * spacing;
        let dims = ((hi - lo) / cell)
            .ceil()
            .to_array()
            .map(|n| n.max(1.0) as usize);
        let key = |p: DVec3| {
            let c = ((p.as_vec3() - lo) / cell).floor();
            let [i, j, k] = [0, 1, 2].map(|a| (c[a].max(0.0) as usize).min(dims[a] - 1));
            (k * dims[1] + j) * dims[0] + i
        };
        let n = dims.iter().product::<usize>();
        let mut count = vec![0u32; n + 1];
        for &p in &points {
            count[key(p) + 1] += 1;
        }
        for b in 0..n {
            count[b + 1] += count[b];
        }
        let mut fill = count.clone();
        let mut sorted = vec![DVec3::ZERO; points.len()];
        for &p in &points {
            let b = key(p);
            sorted[fill[b] as usize] = p;
            fill[b] += 1;
        }
        ZeroSet {
            spacing,
            lo,
            cell,
            dims,
            start: count,
            points: sorted,
        }
    }

    /// The samples.
    pub fn points(&self) -> &[DVec3] {
        &self.points
    }

    /// Calls `f` on every sample within the buckets that meet the ball of radius `r` at `c`.
    fn near(&self, c: DVec3, r: f64, mut f: impl FnMut(DVec3)) {
        let lo = ((c.as_vec3() - self.lo - r as f32) / self.cell).floor();
        let hi = ((c.as_vec3() - self.lo + r as f32) / self.cell).floor();
        let clamp = |v: f32, a: usize| (v.max(0.0) as usize).min(self.dims[a] - 1);
        if hi.min_element() < 0.0
            || lo.x >= self.dims[0] as f32
            || lo.y >= self.dims[1] as f32
            || lo.z >= self.dims[2] as f32
        {
            return;
        }
        for k in clamp(lo.z, 2)..=clamp(hi.z, 2) {
            for j in clamp(lo.y, 1)..=clamp(hi.y, 1) {
                let row = (k * self.dims[1] + j) * self.dims[0];
                let (a, b) = (row + clamp(lo.x, 0), row + clamp(hi.x, 0) + 1);
                for &p in &self.points[self.start[a] as usize..self.start[b] as usize] {
                    f(p);
                }
            }
        }
    }

    /// The sample nearest to `x` within `r` mm.
    pub fn nearest(&self, x: DVec3, r: f64) -> Option<DVec3> {
        let mut best: Option<(f64, DVec3)> = None;
        self.near(x, r, |p| {
            let d = (p - x).length_squared();
            if d <= r * r && best.is_none_or(|b| d < b.0) {
                best = Some((d, p));
            }
        });
        best.map(|b| b.1)
    }

    /// The radii of the largest empty balls tangent to TP at its point `p` of unit normal `n`
    /// (towards F > 0) on its positive and negative sides: dis(p, MA⁺) and dis(p, MA⁻) of
    /// eq. 9, each at most `cap` mm. Samples closer to p than half a grid step are skipped (their
    /// direction from p is below the refinement's resolution).
    pub fn ball_radii(&self, p: DVec3, n: DVec3, cap: f64) -> (f64, f64) {
        let (mut plus, mut minus) = (cap, cap);
        let skip = (0.5 * self.spacing as f64).powi(2);
        self.near(p, 2.0 * cap, |q| {
            let d = q - p;
            let (dd, dn) = (d.length_squared(), d.dot(n));
            if dd < skip {
                return;
            }
            if dn > 0.0 && dd < 2.0 * dn * plus {
                plus = dd / (2.0 * dn);
            } else if dn < 0.0 && dd < -2.0 * dn * minus {
                minus = dd / (-2.0 * dn);
            }
        });
        (plus, minus)
    }
}

/// The point of the segment `p`–`q` where `f` (of signs `fp`, `fq`: opposite) crosses zero,
/// to 1e-9 of the segment's length or |f| ≤ 1e-14, by [`geom::roots::illinois`] on the
/// segment's parameter (a handful of evaluations where 30 halvings took 30).
fn refine(f: impl Fn(DVec3) -> f64, p: DVec3, q: DVec3, fp: f64, fq: f64) -> DVec3 {
    // Signed so that it rises from p to q.
    let s = if fp < 0.0 { 1.0 } else { -1.0 };
    let t = geom::roots::illinois(
        |t| s * f(p + (q - p) * t),
        (0.0, s * fp),
        (1.0, s * fq),
        1e-14,
        1e-9,
        60,
    );
    p + (q - p) * t
}

/// The unit normal of TP at `p` towards F > 0 (central differences of F in f64), or None where
/// ∇F vanishes.
fn normal(field: &TpmsField, p: DVec3, step: f64) -> Option<DVec3> {
    let g = DVec3::new(
        field.tpms_value(p + DVec3::X * step) - field.tpms_value(p - DVec3::X * step),
        field.tpms_value(p + DVec3::Y * step) - field.tpms_value(p - DVec3::Y * step),
        field.tpms_value(p + DVec3::Z * step) - field.tpms_value(p - DVec3::Z * step),
    );
    (g.length() > 1e-12).then(|| g.normalize())
}

/// The curvature limits of the tangent balls at the point `p` of TP with unit normal `n`
/// (towards F > 0): where TP bends towards +n with normal curvature κ > 0, no empty ball on
/// the positive side is wider than 1/κ, and likewise on the negative side (the offset
/// develops a cusp there). From F's Hessian H (central differences in f64) restricted to the
/// tangent plane: κ(t) = −tᵀHt/|∇F|, whose extremes are the principal curvatures.
fn curvature_limits(field: &TpmsField, p: DVec3, n: DVec3, step: f64) -> (f64, f64) {
    let f = |q: DVec3| field.tpms_value(q);
    let axes = [DVec3::X, DVec3::Y, DVec3::Z];
    let grad = DVec3::from_array(axes.map(|a| (f(p + a * step) - f(p - a * step)) / (2.0 * step)));
    let mut h = [[0.0f64; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            let (a, b) = (axes[i] * step, axes[j] * step);
            h[i][j] =
                (f(p + a + b) - f(p + a - b) - f(p - a + b) + f(p - a - b)) / (4.0 * step * step);
        }
    }
    let quad = |u: DVec3, v: DVec3| {
        let hv = DVec3::new(
            h[0][0] * v.x + h[0][1] * v.y + h[0][2] * v.z,
            h[1][0] * v.x + h[1][1] * v.y + h[1][2] * v.z,
            h[2][0] * v.x + h[2][1] * v.y + h[2][2] * v.z,
        );
        -u.dot(hv) / grad.length().max(1e-300)
    };
    let t1 = n.any_orthonormal_vector();
    let t2 = n.cross(t1);
    let (a, b, c) = (quad(t1, t1), quad(t1, t2), quad(t2, t2));
    // The eigenvalues of [[a, b], [b, c]].
    let (mid, rad) = (0.5 * (a + c), (0.25 * (a - c) * (a - c) + b * b).sqrt());
    let (kmax, kmin) = (mid + rad, mid - rad);
    let limit = |k: f64| if k > 0.0 { 1.0 / k } else { f64::INFINITY };
    (limit(kmax), limit(-kmin))
}

/// w̄ of eq. 8 at the point `x` (mm): 2·min(dis(p, MA⁺), dis(p, MA⁻)) at the sample p of TP
/// nearest to x, the radii capped at half the local period. None when no sample lies within
/// `period` mm of x.
pub fn bound_at(field: &TpmsField, zero: &ZeroSet, x: DVec3, period: f64) -> Option<f64> {
    let p = zero.nearest(x, period)?;
    let n = normal(field, p, 1e-4 * period)?;
    let (plus, minus) = zero.ball_radii(p, n, 0.5 * period);
    let (kp, km) = curvature_limits(field, p, n, 1e-3 * period);
    Some(2.0 * plus.min(kp).min(minus).min(km))
}

/// Eq. 8's w̄ (mm) at every node of `design`'s grid, for the surface of `field` (built from
/// `design`): [`width_bound_at`] on all nodes.
pub fn width_bound(field: &TpmsField, design: &Design, o: &MedialOptions) -> Vec<f32> {
    let all: Vec<usize> = (0..design.period.data.len()).collect();
    width_bound_at(field, design, o, &all)
}

/// Eq. 8's w̄ (mm) at the design nodes `nodes` (0 at every other node): TP sampled at
/// P_min/`samples_per_period` (P_min the design's smallest period) over the nodes' box
/// widened by twice their largest period (a node's bound sees TP within that distance),
/// within the design's box; each node's bound at its nearest point of TP. A node with no
/// point of TP within its period keeps the period's half (the sheets' spacing along an axis
/// of a uniform Schwarz P). The width rounds ask only for the nodes they would raise: on a
/// 150 mm part the whole box is tens of millions of samples, the weak regions a few.
pub fn width_bound_at(
    field: &TpmsField,
    design: &Design,
    o: &MedialOptions,
    nodes: &[usize],
) -> Vec<f32> {
    let g = &design.period;
    let mut out = vec![0.0f32; g.data.len()];
    if nodes.is_empty() {
        return out;
    }
    let pmin = g
        .data
        .iter()
        .fold(f32::INFINITY, |a, &b| a.min(b))
        .max(1e-3);
    let [nx, ny, _] = g.dims;
    let at = |e: usize| g.point(e % nx, e / nx % ny, e / (nx * ny));
    let (mut lo, mut hi, mut pmax) = (
        Vec3::splat(f32::INFINITY),
        Vec3::splat(-f32::INFINITY),
        0.0f32,
    );
    for &e in nodes {
        lo = lo.min(at(e));
        hi = hi.max(at(e));
        pmax = pmax.max(g.data[e]);
    }
    let box_lo = g.origin - Vec3::splat(pmin * 0.5);
    let box_hi = g.point(g.dims[0] - 1, g.dims[1] - 1, g.dims[2] - 1) + Vec3::splat(pmin * 0.5);
    let lo = (lo - Vec3::splat(2.0 * pmax)).max(box_lo);
    let hi = (hi + Vec3::splat(2.0 * pmax)).min(box_hi);
    let size = (hi - lo).max(Vec3::splat(1e-3));
    let mut spacing = pmin / o.samples_per_period.max(1.0);
    let count = |s: f32| (size / s + 1.0).to_array().iter().product::<f32>();
    while count(spacing) > o.max_nodes as f32 {
        spacing *= 1.25;
    }
    let zero = ZeroSet::sample(field, lo, hi, spacing, &o.cancel);
    let bounds: Vec<f32> = nodes
        .par_iter()
        .map(|&e| {
            let period = g.data[e] as f64;
            bound_at(field, &zero, at(e).as_dvec3(), period).unwrap_or(0.5 * period) as f32
        })
        .collect();
    for (&e, b) in nodes.iter().zip(bounds) {
        out[e] = b;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use geom::grid::Grid3;

    /// A uniform Schwarz P of period `p` over [−p, 2p]³.
    fn uniform(p: f32) -> (TpmsField, Design) {
        let d = Design::uniform(Vec3::splat(-p), Vec3::splat(2.0 * p), p, 1.0);
        let sdf = Grid3::filled(Vec3::ZERO, 1.0, [2, 2, 2], -1.0f32);
        (
            TpmsField::new(
                crate::Surface::SchwarzP,
                &d,
                Form::Solid { level: 0.0 },
                &sdf,
            ),
            d,
        )
    }

    /// Eq. 8 on a uniform Schwarz P of period P = 8 mm, against two values derived by hand.
    ///
    /// The flat point (P/4, P/4, P/4): F's Hessian vanishes there and its normal is the body
    /// diagonal; the nearest points of TP to the lattice node (0, 0, 0) are the eight flat
    /// points (P/4)(±1, ±1, ±1) at √3·P/4 (on the axes and face diagonals F stays positive
    /// farther out), so the ball of radius √3·P/4 about the node is empty and tangent at
    /// (P/4, P/4, P/4); a larger tangent ball, centred beyond the node, takes in the flat point
    /// (−P/4, P/4, P/4). The negative side is the same about (P/2, P/2, P/2) (F(x + P/2) =
    /// −F(x)). So w̄ = 2·√3·P/4 = √3·P/2.
    ///
    /// The neck point (P/2, P/4, 0) of the tube along x: ∇F ∝ (0, −1, 0), the Hessian
    /// (2π/P)²·diag(1, 0, −1), so the principal curvatures are ±2π/P (along z and x) and the
    /// largest tangent balls on either side are the osculating ones, radius P/(2π) (their
    /// centres are where an offset by more develops a cusp). So w̄ = P/π.
    ///
    /// A design grid of step P/4 has nodes at both points and at the lattice node itself,
    /// whose nearest points of TP are the flat points.
    #[test]
    fn the_width_bound_of_a_uniform_schwarz_p_is_the_derived_one() {
        let p = 8.0f32;
        let (field, _) = uniform(p);
        let design = Design {
            period: Grid3::filled(Vec3::splat(-p), 0.25 * p, [13, 13, 13], p),
            gamma: vec![1.0; 13 * 13 * 13],
            width: vec![1.0; 13 * 13 * 13],
        };
        let bound = width_bound(&field, &design, &MedialOptions::default());
        let at = |x: f32, y: f32, z: f32| {
            let q = |v: f32| ((v + p) / (0.25 * p)).round() as usize;
            bound[design.period.index(q(x), q(y), q(z))] as f64
        };
        let (flat, neck) = (
            3f64.sqrt() * p as f64 / 2.0,
            p as f64 / std::f64::consts::PI,
        );
        let q = 0.25 * p;
        for (got, want, what) in [
            (at(q, q, q), flat, "the flat point"),
            (at(-q, q, -q), flat, "another flat point"),
            (at(0.0, 0.0, 0.0), flat, "the lattice node"),
            (at(2.0 * q, 2.0 * q, 2.0 * q), flat, "the cell's centre"),
            (at(2.0 * q, q, 0.0), neck, "the neck point"),
            (at(0.0, 2.0 * q, -q), neck, "another neck point"),
        ] {
            assert!(
                (got - want).abs() < 0.01 * want,
                "{what}: w̄ = {got:.4} mm, derived {want:.4} mm"
            );
        }
        // Everywhere: no bound above the flat points' (the largest empty balls of Schwarz P
        // are the nodes').
        let (lo, hi) = bound
            .iter()
            .fold((f32::INFINITY, 0.0f32), |a, &b| (a.0.min(b), a.1.max(b)));
        eprintln!("w̄ over the nodes: {lo:.4}..{hi:.4} mm (flat {flat:.4}, neck {neck:.4})");
        assert!(hi as f64 <= 1.02 * flat, "{hi}");
    }
}
