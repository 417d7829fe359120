//! The smoothing masks of §4.1.2 (eq. 3): control points p_i sampled on the zero set TP by
//! the design grid, a Gaussian M_i(x) = exp(−‖x − p_i‖²/(2σ_i²)) about each with
//! σ_i = 0.25·P(p_i), summed and normalised to a largest value of 1, so that a step
//! P := P(1 ± kM) (eq. 4, 10) or γ := γ(1 − kM) (eq. 6) changes the design by exactly k at
//! the heart of the masked region and fades smoothly away from it — the local tuning keeps
//! the surface smooth.
//!
//! The sum is computed as splats blurred by a separable Gaussian, one blur per band of σ
//! (bands 5 % wide, each blurred with its geometric mean, so σ is within 2.5 % of 0.25·P) and
//! each cut at 3σ and to the box its control points reach: an exact per-point sum would cost
//! (control points × nodes within 3σ), far too much when the whole zero set is masked.

use crate::field::{Design, Form, Surface, TpmsField};
use geom::glam::Vec3;
use geom::grid::Grid3;
use rayon::prelude::*;

/// σ = `SIGMA_PER_PERIOD`·P (§4.1.2: "σ is set to 0.25P(p_i) in all our experiments").
pub const SIGMA_PER_PERIOD: f32 = 0.25;

/// The relative width of one band of σ sharing one blur.
const BAND: f32 = 0.05;

/// Per node of the design grid: whether it lies on the zero set TP, i.e. its first-order
/// distance |F|/|∇F| to it is below half the grid's cell diagonal, so that every cell TP
/// crosses has a node marked (the control points of eq. 3 are these nodes).
pub fn on_zero_set(surface: Surface, design: &Design) -> Vec<bool> {
    let g = &design.period;
    let dummy = Grid3::filled(g.origin, 1.0, [2, 2, 2], -1.0f32);
    let f = TpmsField::new(surface, design, Form::Sheet { level: 0.0 }, &dummy);
    let reach = 0.5 * 3f64.sqrt() * g.spacing as f64;
    let [nx, ny, _] = g.dims;
    (0..g.data.len())
        .into_par_iter()
        .map(|e| {
            let p = g.point(e % nx, e / nx % ny, e / (nx * ny));
            f.distance_and_half_width(p.as_dvec3()).0 < reach
        })
        .collect()
}

/// One pass of a Gaussian of `taps` (centre at `taps.len() / 2`) along `axis` over the box
/// `lo..hi` (node indices) of a grid of `dims`, in place; values outside the box are read as
/// they are and left untouched.
fn blur_axis(
    data: &mut [f32],
    dims: [usize; 3],
    axis: usize,
    taps: &[f32],
    lo: [usize; 3],
    hi: [usize; 3],
) {
    let strides = [1, dims[0], dims[0] * dims[1]];
    let (s, n) = (strides[axis], dims[axis]);
    let r = (taps.len() / 2) as isize;
    // The lines along `axis` through the box, by their first node.
    let others: Vec<usize> = (0..3).filter(|&a| a != axis).collect();
    let (a, b) = (others[0], others[1]);
    let starts: Vec<usize> = (lo[b]..hi[b])
        .flat_map(|q| (lo[a]..hi[a]).map(move |p| p * strides[a] + q * strides[b]))
        .collect();
    let src: &[f32] = data;
    let lines: Vec<(usize, Vec<f32>)> = starts
        .par_iter()
        .map(|&base| {
            let out = (lo[axis]..hi[axis])
                .map(|c| {
                    let mut acc = 0.0f32;
                    for (t, &w) in taps.iter().enumerate() {
                        let q = c as isize + t as isize - r;
                        if q >= 0 && q < n as isize {
                            acc += w * src[base + q as usize * s];
                        }
                    }
                    acc
                })
                .collect();
            (base, out)
        })
        .collect();
    for (base, out) in lines {
        for (c, v) in (lo[axis]..hi[axis]).zip(out) {
            data[base + c * s] = v;
        }
    }
}

/// The unnormalised Gaussian's taps exp(−x²/(2σ²)) at node steps of `h`, cut at 3σ.
fn taps(sigma: f32, h: f32) -> Vec<f32> {
    let r = ((3.0 * sigma / h).ceil() as isize).max(1);
    (-r..=r)
        .map(|i| {
            let x = i as f32 * h / sigma.max(1e-6);
            (-0.5 * x * x).exp()
        })
        .collect()
}

/// A separable Gaussian of standard deviation `sigma` mm over a grid of spacing `h` mm, in
/// place over the whole grid (the masked smoothing of eq. 2's stress uses it too).
pub(crate) fn gaussian_blur(data: &mut [f32], dims: [usize; 3], h: f32, sigma: f32) {
    let w = taps(sigma, h);
    for axis in 0..3 {
        blur_axis(data, dims, axis, &w, [0; 3], dims);
    }
}

/// Eq. 3: M = Σ_i M_i over the design grid of `period`, M_i the Gaussian of σ = 0.25·P(p_i)
/// about the node `controls[i]`, normalised so that its largest value is 1 (all zero when
/// there is no control point).
pub fn mask(period: &Grid3<f32>, controls: &[usize]) -> Vec<f32> {
    let n = period.data.len();
    let mut sum = vec![0.0f32; n];
    if controls.is_empty() {
        return sum;
    }
    let [nx, ny, _] = period.dims;
    let h = period.spacing;
    let band = |p: f32| ((SIGMA_PER_PERIOD * p).max(1e-6).ln() / (1.0 + BAND).ln()).round();
    let mut bands: Vec<(i64, usize)> = controls
        .iter()
        .map(|&e| (band(period.data[e]) as i64, e))
        .collect();
    bands.sort_unstable();
    let mut splat = vec![0.0f32; n];
    for group in bands.chunk_by(|a, b| a.0 == b.0) {
        let sigma = (1.0 + BAND).powi(group[0].0 as i32);
        let w = taps(sigma, h);
        let r = w.len() / 2;
        let (mut lo, mut hi) = ([usize::MAX; 3], [0usize; 3]);
        for &(_, e) in group {
            let ijk = [e % nx, e / nx % ny, e / (nx * ny)];
            for a in 0..3 {
                lo[a] = lo[a].min(ijk[a].saturating_sub(r));
                hi[a] = hi[a].max((ijk[a] + r + 1).min(period.dims[a]));
            }
            splat[e] += 1.0;
        }
        // Blurring axis by axis, each pass only needs the box widened along the axes still to
        // come; the splats outside it are zero, so the box of reach is enough throughout.
        for axis in 0..3 {
            blur_axis(&mut splat, period.dims, axis, &w, lo, hi);
        }
        for k in lo[2]..hi[2] {
            for j in lo[1]..hi[1] {
                for i in lo[0]..hi[0] {
                    let e = (k * ny + j) * nx + i;
                    sum[e] += splat[e];
                    splat[e] = 0.0;
                }
            }
        }
    }
    let top = sum.iter().fold(0.0f32, |a, &b| a.max(b));
    if top > 0.0 {
        sum.iter_mut().for_each(|v| *v /= top);
    }
    sum
}

/// The design node nearest to `p` (clamped to the grid).
pub fn nearest_node(g: &Grid3<f32>, p: Vec3) -> usize {
    let c = ((p - g.origin) / g.spacing).round().to_array();
    let ijk: [usize; 3] =
        std::array::from_fn(|a| (c[a].max(0.0) as usize).min(g.dims[a].saturating_sub(1)));
    g.index(ijk[0], ijk[1], ijk[2])
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid(p: f32) -> Grid3<f32> {
        Grid3::filled(Vec3::ZERO, 0.5, [41, 41, 41], p)
    }

    /// The mask peaks at 1 on its control point, at the point's neighbours is the Gaussian's
    /// exp(−d²/2σ²) and is zero beyond 3σ (its cut).
    #[test]
    fn one_control_point_gives_a_normalised_gaussian_of_a_quarter_period() {
        let g = grid(8.0);
        let c = g.index(20, 20, 20);
        let m = mask(&g, &[c]);
        // σ = 0.25·8 = 2 mm, blurred with its band's 1.05^14 = 1.98 mm.
        let sigma = 2.0f32;
        assert!((m[c] - 1.0).abs() < 1e-6);
        assert!(m.iter().all(|&v| (0.0..=1.0 + 1e-6).contains(&v)));
        let band_sigma = (1.05f32).powi((2.0f32.ln() / 1.05f32.ln()).round() as i32);
        assert!((band_sigma / sigma - 1.0).abs() < 0.025);
        for d in [1usize, 2, 4, 8] {
            let want = (-((d as f32 * 0.5).powi(2)) / (2.0 * band_sigma * band_sigma)).exp();
            let got = m[g.index(20 + d, 20, 20)];
            assert!((got - want).abs() < 1e-5, "{d}: {got} vs {want}");
        }
        // Beyond 3σ (5.94 mm: cut after 12 nodes) nothing.
        assert_eq!(m[g.index(20 + 14, 20, 20)], 0.0);
        assert_eq!(m[g.index(0, 0, 0)], 0.0);
    }

    /// Twice the period, twice σ: the mask at 2 mm from a point of P = 16 equals the one at
    /// 1 mm from a point of P = 8.
    #[test]
    fn sigma_follows_the_period_at_the_control_point() {
        let (a, b) = (grid(8.0), grid(16.0));
        let c = a.index(20, 20, 20);
        let (ma, mb) = (mask(&a, &[c]), mask(&b, &[c]));
        let near = ma[a.index(22, 20, 20)];
        let far = mb[b.index(24, 20, 20)];
        // Each band's σ is within 2.5 % of 0.25·P: the two values agree to that.
        assert!((near - far).abs() < 0.03, "{near} vs {far}");
        assert!(mb[b.index(22, 20, 20)] > near);
    }

    /// Many points: the sum normalised to a largest value of 1, more where points crowd; no
    /// point, no mask.
    #[test]
    fn the_sum_is_normalised_and_larger_where_points_crowd() {
        let g = grid(8.0);
        let crowd: Vec<usize> = (18..23).map(|i| g.index(i, 20, 20)).collect();
        let lone = g.index(5, 5, 5);
        let m = mask(&g, &[crowd.clone(), vec![lone]].concat());
        let top = m.iter().fold(0.0f32, |a, &b| a.max(b));
        assert!((top - 1.0).abs() < 1e-6);
        assert!((m[g.index(20, 20, 20)] - 1.0).abs() < 1e-6);
        assert!(m[lone] < 0.5, "{}", m[lone]);
        assert!(mask(&g, &[]).iter().all(|&v| v == 0.0));
    }

    /// The nodes marked on TP of a uniform Schwarz P lie within half a cell diagonal of it:
    /// on the plane x = 0 of P = 8 the surface crosses z = 2 (cos 0 + cos(π/2·…)), and the
    /// nodes far from any sheet (the cell centres, F = ±3) are not marked.
    #[test]
    fn the_control_points_lie_on_the_zero_set() {
        let d = Design {
            period: Grid3::filled(Vec3::ZERO, 0.5, [17, 17, 17], 8.0f32),
            gamma: vec![1.0; 17 * 17 * 17],
            width: vec![2.0; 17 * 17 * 17],
        };
        let on = on_zero_set(Surface::SchwarzP, &d);
        let g = &d.period;
        // F(0, 0, 0) = 3 and F(4, 4, 4) = −3: far from TP.
        assert!(!on[g.index(0, 0, 0)] && !on[g.index(8, 8, 8)]);
        // F(0, 4, 2) = 1 − 1 + 0 = 0: on it.
        assert!(on[g.index(0, 8, 4)]);
        let share = on.iter().filter(|&&b| b).count() as f64 / on.len() as f64;
        assert!(share > 0.1 && share < 0.6, "{share}");
    }
}
