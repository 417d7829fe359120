//! The saddle-point algorithm (§4.2, Algorithm 1): with the eigenvector ũ of λ*_min fixed,
//! raise the Rayleigh quotient Q(V, r, ũ) = ũᵀK(V, r)ũ / ũᵀũ over the radii and the interior
//! nodes' positions within Θ, then recompute the eigenpair; stop when λ*_min gains at most ε.
//!
//! The inner step is the method of moving asymptotes (MMA, Svanberg 1987), the standard of
//! topology optimisation: −Q and the volume of eq. 6 are replaced by separable convex
//! approximations around the current design, whose minimum under the one volume constraint
//! is found exactly through its dual (a bisection on the multiplier). Θ's radius bounds
//! η_j ≤ r_j ≤ r̄ and move limits are the variables' boxes; the shape barrier is kept by
//! moving back any interior node whose beams' test points would leave the shape. A step that
//! lowers λ*_min by more than ε is refused and the move limits halved, so λ*_min never falls.

use crate::initial::FrameModel;
use crate::stiffness::{StiffnessError, beams, smallest_mode};
use fem::beam::BeamMaterial;
use geom::bvh::MeshBvh;
use geom::glam::DVec3;

/// How the frame is optimised.
#[derive(Clone, Debug, PartialEq)]
pub struct OptimizeOptions {
    /// The material budget V̄ of eq. 6, mm³.
    pub budget_mm3: f64,
    /// The radius upper bound r̄, mm.
    pub r_max: f64,
    /// The beams' material.
    pub material: BeamMaterial,
    /// Outer iterations (eigen-solves) at most.
    pub max_outer: usize,
    /// MMA steps per outer iteration (ũ fixed).
    pub inner: usize,
    /// Stop when λ*_min gains less than this fraction of itself.
    pub eps: f64,
    /// The largest move of a radius per step, as a fraction of r̄ − η, and of a node, as a
    /// fraction of its shortest beam.
    pub move_limit: f64,
    /// Whether the interior nodes move (geometry) or only the radii (size).
    pub move_nodes: bool,
    /// Test points per interior beam for the shape barrier.
    pub test_points: usize,
    /// Polled at each outer iteration: [`OptimizeError::Cancelled`]. Default value: never.
    pub cancel: geom::process::Cancel,
}

impl Default for OptimizeOptions {
    fn default() -> Self {
        OptimizeOptions {
            budget_mm3: 0.0,
            r_max: 3.0,
            material: BeamMaterial::isotropic(2000.0, 0.35),
            max_outer: 30,
            inner: 3,
            eps: 1e-3,
            move_limit: 0.2,
            move_nodes: true,
            test_points: 3,
            cancel: Default::default(),
        }
    }
}

/// One outer iteration.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Iteration {
    /// λ*_min after the step (of the kept design), N/mm.
    pub lambda: f64,
    /// The material volume of eq. 6, mm³.
    pub volume: f64,
    /// Whether the step was kept (a refused one halves the move limits).
    pub accepted: bool,
}

/// The optimised frame and how the optimisation went.
#[derive(Clone, Debug)]
pub struct Optimized {
    /// The frame.
    pub model: FrameModel,
    /// λ*_min of the initial frame, N/mm.
    pub lambda_initial: f64,
    /// λ*_min of the optimised frame, N/mm.
    pub lambda_final: f64,
    /// One row per outer iteration.
    pub history: Vec<Iteration>,
}

/// Why the frame could not be optimised.
#[derive(Debug, thiserror::Error)]
pub enum OptimizeError {
    /// The budget is below the frame at its lower radius bounds.
    #[error(
        "a budget of {budget:.1} mm³ is below the {min:.1} mm³ of the frame at its smallest printable radii: give more material or fewer sites"
    )]
    Budget {
        /// V̄, mm³.
        budget: f64,
        /// The frame's volume at η, mm³.
        min: f64,
    },
    /// r̄ below a beam's lower bound.
    #[error("r_max = {r_max} mm is below a beam's lower bound {eta:.3} mm")]
    RMax {
        /// r̄, mm.
        r_max: f64,
        /// The largest η, mm.
        eta: f64,
    },
    /// The stiffness or its eigenpair.
    #[error(transparent)]
    Stiffness(#[from] StiffnessError),
    /// Its cancel was asked.
    #[error("cancelled")]
    Cancelled,
}

/// The material volume of eq. 6: interior beams πr²l, surface beams 2r·a, mm³.
pub fn volume(m: &FrameModel) -> f64 {
    (0..m.beams.len())
        .map(|j| beam_volume(m, j, m.radii[j]))
        .sum()
}

fn length(m: &FrameModel, j: usize) -> f64 {
    let [a, b] = m.beams[j];
    (DVec3::from(m.nodes[a as usize]) - DVec3::from(m.nodes[b as usize])).length()
}

fn beam_volume(m: &FrameModel, j: usize, r: f64) -> f64 {
    if m.beam_on_surface[j] {
        2.0 * r * m.area[j]
    } else {
        std::f64::consts::PI * r * r * length(m, j)
    }
}

/// Q(V, r, u) = uᵀKu / uᵀu.
pub fn rayleigh(m: &FrameModel, material: BeamMaterial, u: &[f64]) -> Result<f64, StiffnessError> {
    let k = beams(m, material).stiffness()?;
    let ku: Vec<f64> = k
        .outer_iterator()
        .map(|row| row.iter().map(|(c, v)| v * u[c]).sum())
        .collect();
    Ok(dot(&ku, u) / dot(u, u))
}

/// ∂Q/∂r per beam and ∂Q/∂v per node (u fixed). ∂Q/∂v leaves out how a surface beam's
/// section radius follows its length: only interior nodes move, so it is never read there.
pub fn rayleigh_gradient(
    m: &FrameModel,
    material: BeamMaterial,
    u: &[f64],
) -> Result<(Vec<f64>, Vec<[f64; 3]>), StiffnessError> {
    let f = beams(m, material);
    let uu = dot(u, u);
    let dr = f.d_energy_d_radius(u).map_err(StiffnessError::from)?;
    let dv = f.d_energy_d_positions(u).map_err(StiffnessError::from)?;
    Ok((
        dr.into_iter()
            .enumerate()
            .map(|(j, g)| g * crate::stiffness::d_section_radius(m, j) / uu)
            .collect(),
        dv.into_iter().map(|g| g.map(|x| x / uu)).collect(),
    ))
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Is every test point of every interior beam at node `i` inside the shape?
fn barrier_holds(bvh: &MeshBvh, m: &FrameModel, at: &[Vec<usize>], i: usize, k: usize) -> bool {
    at[i].iter().filter(|&&j| !m.beam_on_surface[j]).all(|&j| {
        let [a, b] = m.beams[j].map(|v| DVec3::from(m.nodes[v as usize]));
        (1..=k).all(|s| {
            let t = s as f64 / (k + 1) as f64;
            bvh.inside((a + (b - a) * t).as_vec3())
        })
    })
}

/// η_j = max(l_j/α, r̲) for the current lengths.
fn lower_bounds(m: &FrameModel, r_min: f64, alpha: f64) -> Vec<f64> {
    (0..m.beams.len())
        .map(|j| crate::initial::lower_bound(length(m, j), r_min, alpha))
        .collect()
}

/// Runs Algorithm 1 from `m` (its radii at their lower bounds, or any feasible design).
/// `r_min` and `slenderness` are the bounds of eq. 5 the initial frame was made with.
pub fn optimize(
    bvh: &MeshBvh,
    mut m: FrameModel,
    r_min: f64,
    slenderness: f64,
    o: &OptimizeOptions,
) -> Result<Optimized, OptimizeError> {
    let eta_max = m.lower.iter().copied().fold(0.0, f64::max);
    if o.r_max < eta_max {
        return Err(OptimizeError::RMax {
            r_max: o.r_max,
            eta: eta_max,
        });
    }
    let at_lower = FrameModel {
        radii: m.lower.clone(),
        ..m.clone()
    };
    let min = volume(&at_lower);
    if o.budget_mm3 < min {
        return Err(OptimizeError::Budget {
            budget: o.budget_mm3,
            min,
        });
    }
    let mut at: Vec<Vec<usize>> = vec![Vec::new(); m.nodes.len()];
    for (j, e) in m.beams.iter().enumerate() {
        for &v in e {
            at[v as usize].push(j);
        }
    }
    let (mut lambda, mut u) = smallest_mode(&m, o.material)?;
    let lambda_initial = lambda;
    let mut history = Vec::new();
    let mut limit = o.move_limit;
    for _ in 0..o.max_outer {
        if o.cancel.requested() {
            return Err(OptimizeError::Cancelled);
        }
        let mut trial = m.clone();
        for _ in 0..o.inner {
            mma_step(bvh, &mut trial, &at, &u, o, limit, r_min, slenderness)?;
        }
        // A trial whose eigen-solve fails (Lanczos not converging on a near-degenerate
        // design) is refused like one that lowers λ*_min.
        let (l2, u2) = match smallest_mode(&trial, o.material) {
            Ok(pair) => pair,
            Err(StiffnessError::Eigen(_)) => (f64::NEG_INFINITY, Vec::new()),
            Err(e) => return Err(e.into()),
        };
        let accepted = l2 >= lambda * (1.0 - o.eps);
        if accepted {
            let gain = l2 - lambda;
            (m, lambda, u) = (trial, l2, u2);
            history.push(Iteration {
                lambda,
                volume: volume(&m),
                accepted,
            });
            if gain <= o.eps * lambda {
                break;
            }
        } else {
            history.push(Iteration {
                lambda,
                volume: volume(&m),
                accepted,
            });
            limit *= 0.5;
            if limit < 1e-3 * o.move_limit {
                break;
            }
        }
    }
    Ok(Optimized {
        model: m,
        lambda_initial,
        lambda_final: lambda,
        history,
    })
}

/// One MMA step on (r, interior node positions) with u fixed: maximise Q subject to the
/// volume budget, within the bounds and move limits; then the shape barrier.
#[allow(clippy::too_many_arguments)]
fn mma_step(
    bvh: &MeshBvh,
    m: &mut FrameModel,
    at: &[Vec<usize>],
    u: &[f64],
    o: &OptimizeOptions,
    limit: f64,
    r_min: f64,
    slenderness: f64,
) -> Result<(), StiffnessError> {
    let (dq_dr, dq_dv) = rayleigh_gradient(m, o.material, u)?;
    let nb = m.beams.len();
    // Variables: radii, then the interior nodes' coordinates.
    let movable: Vec<usize> = if o.move_nodes {
        (0..m.nodes.len()).filter(|&i| !m.on_surface[i]).collect()
    } else {
        Vec::new()
    };
    let eta = lower_bounds(m, r_min, slenderness);
    let mut x: Vec<f64> = m.radii.clone();
    let mut lo: Vec<f64> = Vec::with_capacity(nb + 3 * movable.len());
    let mut hi: Vec<f64> = Vec::with_capacity(nb + 3 * movable.len());
    let mut g0: Vec<f64> = Vec::with_capacity(nb + 3 * movable.len());
    let mut g1: Vec<f64> = Vec::with_capacity(nb + 3 * movable.len());
    for j in 0..nb {
        let span = o.r_max - eta[j];
        let r = m.radii[j].clamp(eta[j], o.r_max);
        x[j] = r;
        lo.push((r - limit * span).max(eta[j]));
        hi.push((r + limit * span).min(o.r_max));
        g0.push(-dq_dr[j]);
        g1.push(if m.beam_on_surface[j] {
            2.0 * m.area[j]
        } else {
            2.0 * std::f64::consts::PI * r * length(m, j)
        });
    }
    // ∂vol/∂v: interior beams' π r² ∂l/∂v.
    let mut dvol_dv = vec![[0.0; 3]; m.nodes.len()];
    for j in 0..nb {
        if m.beam_on_surface[j] {
            continue;
        }
        let [a, b] = m.beams[j];
        let d = DVec3::from(m.nodes[a as usize]) - DVec3::from(m.nodes[b as usize]);
        let g = d / d.length() * std::f64::consts::PI * m.radii[j] * m.radii[j];
        for k in 0..3 {
            dvol_dv[a as usize][k] += g[k];
            dvol_dv[b as usize][k] -= g[k];
        }
    }
    for &i in &movable {
        let reach = at[i]
            .iter()
            .map(|&j| length(m, j))
            .fold(f64::INFINITY, f64::min)
            * limit;
        for k in 0..3 {
            let v = m.nodes[i][k];
            x.push(v);
            lo.push(v - reach);
            hi.push(v + reach);
            g0.push(-dq_dv[i][k]);
            g1.push(dvol_dv[i][k]);
        }
    }
    let v0 = volume(m);
    let xn = mma_solve(&x, &lo, &hi, &g0, &g1, v0 - o.budget_mm3);
    let old = m.clone();
    m.radii.copy_from_slice(&xn[..nb]);
    for (k, &i) in movable.iter().enumerate() {
        m.nodes[i] = [xn[nb + 3 * k], xn[nb + 3 * k + 1], xn[nb + 3 * k + 2]];
    }
    // The shape barrier: a node whose interior beams leave the shape goes back.
    for &i in &movable {
        if !barrier_holds(bvh, m, at, i, o.test_points) {
            m.nodes[i] = old.nodes[i];
        }
    }
    // Moved nodes change lengths: the radii stay within their bounds, and a volume over the
    // budget (linearisation error) is scaled back onto it along the radii above η.
    let eta = lower_bounds(m, r_min, slenderness);
    for j in 0..nb {
        m.radii[j] = m.radii[j].clamp(eta[j], o.r_max);
    }
    m.lower = eta;
    fit_budget(m, o.budget_mm3);
    Ok(())
}

/// Shrinks the radii above their lower bounds uniformly towards them until the volume is
/// within the budget (bisection on the share kept).
fn fit_budget(m: &mut FrameModel, budget: f64) {
    if volume(m) <= budget {
        return;
    }
    let (r, eta) = (m.radii.clone(), m.lower.clone());
    let at = |s: f64, m: &mut FrameModel| {
        for j in 0..r.len() {
            m.radii[j] = eta[j] + s * (r[j] - eta[j]);
        }
        volume(m)
    };
    let (mut lo, mut hi) = (0.0, 1.0);
    for _ in 0..60 {
        let mid = 0.5 * (lo + hi);
        if at(mid, m) <= budget {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    at(lo, m);
}

/// The MMA subproblem with one constraint: minimise the convex approximation of f0 (gradient
/// g0) subject to that of the volume (gradient g1, value c = vol − budget at x) ≤ 0, over the
/// boxes [lo, hi], with asymptotes at twice the boxes' reach. Returns the new x.
fn mma_solve(x: &[f64], lo: &[f64], hi: &[f64], g0: &[f64], g1: &[f64], c: f64) -> Vec<f64> {
    let n = x.len();
    // Asymptotes L < lo ≤ x ≤ hi < U.
    let (ll, uu): (Vec<f64>, Vec<f64>) = (0..n)
        .map(|j| {
            let s = (hi[j] - lo[j]).max(1e-12);
            (lo[j].min(x[j]) - s, hi[j].max(x[j]) + s)
        })
        .unzip();
    // p, q of each function: (U − x)² max(g, 0) and (x − L)² max(−g, 0), with a small share of
    // the other side for strict convexity.
    let pq = |g: &[f64]| -> Vec<(f64, f64)> {
        (0..n)
            .map(|j| {
                let (a, b) = ((uu[j] - x[j]).powi(2), (x[j] - ll[j]).powi(2));
                let (gp, gm) = (g[j].max(0.0), (-g[j]).max(0.0));
                let eps = 1e-3 * g[j].abs() + 1e-12;
                (
                    a * (1.001 * gp + 0.001 * gm + eps),
                    b * (0.001 * gp + 1.001 * gm + eps),
                )
            })
            .collect()
    };
    let (f0, f1) = (pq(g0), pq(g1));
    // The constraint's approximation at y: Σ p/(U−y) + q/(y−L) − (same at x) + c.
    let base: f64 = (0..n)
        .map(|j| f1[j].0 / (uu[j] - x[j]) + f1[j].1 / (x[j] - ll[j]))
        .sum();
    let x_of = |lam: f64| -> Vec<f64> {
        (0..n)
            .map(|j| {
                let p = f0[j].0 + lam * f1[j].0;
                let q = f0[j].1 + lam * f1[j].1;
                let (sp, sq) = (p.sqrt(), q.sqrt());
                let y = (ll[j] * sp + uu[j] * sq) / (sp + sq);
                y.clamp(lo[j], hi[j])
            })
            .collect()
    };
    let g = |y: &[f64]| -> f64 {
        (0..n)
            .map(|j| f1[j].0 / (uu[j] - y[j]) + f1[j].1 / (y[j] - ll[j]))
            .sum::<f64>()
            - base
            + c
    };
    let y0 = x_of(0.0);
    if g(&y0) <= 0.0 {
        return y0;
    }
    // The constraint falls as λ grows: bracket, then bisect.
    let mut hi_l = 1.0;
    while g(&x_of(hi_l)) > 0.0 && hi_l < 1e30 {
        hi_l *= 10.0;
    }
    let mut lo_l = 0.0;
    for _ in 0..100 {
        let mid = 0.5 * (lo_l + hi_l);
        if g(&x_of(mid)) > 0.0 {
            lo_l = mid;
        } else {
            hi_l = mid;
        }
    }
    x_of(hi_l)
}
