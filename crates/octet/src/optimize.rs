//! Wall-thickness optimisation (§4.2) and topology optimisation (§4.4).
//!
//! BESO on discrete levels: every cell starts solid (level 0, x = 1). Each iteration solves
//! the super-element model (eq. 15), ranks the cells by their sensitivity per unit volume
//! (eq. 16's cell compliance C_j = −∂C/∂x_j over the cell's volume, averaged with the previous
//! iteration's as BESO does [HX08] for stability), thickens the top p_add share of the cells
//! by one level and thins the bottom p_dec share by one, p_add and p_dec from the five cases
//! of Table 1. It stops when the volume is at the target (Table 1's "≈", within `band`) and
//! the compliance summed over the last `window` iterations differs from the `window` before
//! by at most `tol`, or after `max_iterations`.
//!
//! ## Reaching the target and staying there
//! Two things keep the loop from oscillating about the target once it is reached (without
//! them the volume swings ±0.01 about it as merges switch on and off, and a 27 568-cell
//! spot never meets the rule in 60 iterations):
//! - The merge is frozen (hysteresis): from the first iteration whose volume lies within
//!   `band` of the target, or past it, the topology of §4.4 is kept as it was planned then
//!   ([`plan_frozen`]): no new merges, none undone; a merged cell still takes the
//!   volume-weighted mean x of the cells it holds, raised to its X_min. Each merge that
//!   switches on or off moves the volume by a whole parent's worth, more than Table 1's
//!   ratios can hold within the band.
//! - The ratios are damped: from then on p_add and p_dec of Table 1's case are multiplied
//!   by a factor that halves each time the volume crosses from one side of the band to the
//!   other (down to 1/32), so a swing shrinks instead of repeating. The five cases are
//!   Table 1's; only their size changes after the target is first met.
//!
//! The solves far from the target (Table 1's cases 1 and 5, |V_now − V_target| ≥ 5 % of
//! V_all) stop at `far_tol`, looser than `solve.tol`: there a step thins or thickens a share
//! of the cells as large as the volume gap, and the ranking they follow does not change with
//! the last digits of the displacement (PCG's energy error is quadratic in its residual).
//!
//! Topology (§4.4): the children of a parent whose cells are all leaves merge into the parent
//! (the inverse of Fig. 2's subdivision) when their volume-weighted mean x lies below X_min
//! of their level (eq. 18, normal to the faces: see [`crate::cavity`]): the region wants
//! less material than cells that small can print. The parent takes that mean, raised to its
//! own X_min; repeated up the tree. Cells left below their X_min are then raised to it.
//! Cells that carry an overhanging shell facet (eq. 3–4) neither thin past their bound nor
//! merge. The merge is planned each iteration ([`plan_merge`]): the BESO solves and counts
//! the volume of the lattice as it will be printed, so the target is met after the merge,
//! not before it.

use crate::lattice::{CellKey, Lattice};
use crate::superfem::SuperModel;
use fem::SolveOptions;
use serde::Serialize;

/// The optimisation's options.
#[derive(Clone, Debug)]
pub struct BesoOptions {
    /// Discrete thickness levels, solid included. Default value: 6 (§5.2).
    pub levels: usize,
    /// The thinnest level's volume fraction. Default value: 0 (Fig. 4: solid to empty).
    pub x_lo: f64,
    /// The target volume fraction of the cells, in (x_lo, 1]. Default value: 0.45.
    pub target: f64,
    /// Table 1's "≈": |V_now − V_target|/V_all within this. Default value: 0.005.
    pub band: f64,
    /// At most this many iterations. Default value: 100 (the convergence rule stops it
    /// first: spot and kitten at 2 × 4 mm converge in 60–70).
    pub max_iterations: usize,
    /// Convergence: relative change of the compliance summed over `window` iterations.
    /// Default value: 1e-3.
    pub tol: f64,
    /// Convergence window. Default value: 5.
    pub window: usize,
    /// The super-element solves of the iterations. Default value: relative residual 1e-3,
    /// multigrid. The compliance's error is quadratic in the displacement's: on spot the
    /// last iteration's compliance at 1e-3 lies within 6e-7 (relative) of the same design
    /// solved to 1e-6 (`compliance_levels` against `compliance_optimised` in `report.json`),
    /// three orders below the convergence rule's `tol`; the reported compliances are solved
    /// to 1e-6.
    pub solve: SolveOptions,
    /// The solves' relative residual while the volume is far from the target (Table 1's
    /// cases 1 and 5, decided by the previous iteration's volume), where a step moves 5 % of
    /// the cells or more and the ranking needs no more. Default value: 1e-2.
    pub far_tol: f64,
    /// Freeze the merge and damp Table 1's ratios once the target is reached (see the
    /// module docs). Default value: true.
    pub settle: bool,
}

impl Default for BesoOptions {
    fn default() -> Self {
        BesoOptions {
            levels: 6,
            x_lo: 0.0,
            target: 0.45,
            band: 0.005,
            max_iterations: 100,
            tol: 1e-3,
            window: 5,
            solve: SolveOptions {
                tol: 1e-3,
                ..SolveOptions::default()
            },
            far_tol: 1e-2,
            settle: true,
        }
    }
}

/// One iteration, as `history.csv` has it.
#[derive(Clone, Copy, Debug, Serialize, PartialEq)]
pub struct Iteration {
    /// The super-element model's compliance fᵀu at this iteration's design, N·mm.
    pub compliance: f64,
    /// The cells' volume fraction V_now/V_all of that design as printed: merged (§4.4) and
    /// raised to X_min (see [`MergePlan`]).
    pub volume_fraction: f64,
    /// Table 1's case (1–5, top to bottom) for the next step.
    pub case: u8,
    /// Share of the cells thickened next.
    pub p_add: f64,
    /// Share of the cells thinned next.
    pub p_dec: f64,
    /// The damping factor on p_add and p_dec (1 until the target is first reached).
    pub damping: f64,
    /// Whether the merge was frozen at this iteration's design.
    pub merge_frozen: bool,
    /// PCG iterations of the solve.
    pub pcg_iterations: usize,
    /// Seconds of the solve's set-up (checks, operator, multigrid hierarchy).
    pub setup_s: f64,
    /// Seconds of its PCG iterations.
    pub pcg_s: f64,
}

/// Table 1: (case, p_add, p_dec) for the current and target volume fractions (of V_all).
pub fn table1(now: f64, target: f64, band: f64) -> (u8, f64, f64) {
    let d = target - now;
    if now <= target - 0.05 {
        (1, d, d / 2.0)
    } else if (now - target).abs() <= band {
        (3, 0.025, 0.025)
    } else if now < target {
        (2, 0.05, 0.025)
    } else if now < target + 0.05 {
        (4, 0.025, 0.05)
    } else {
        (5, -d / 2.0, -d)
    }
}

/// What the optimisation gives.
#[derive(Clone, Debug)]
pub struct Optimized {
    /// Per cell: its level (0 solid … levels − 1 thinnest).
    pub level: Vec<usize>,
    /// Per cell: its volume fraction.
    pub x: Vec<f64>,
    /// Per iteration.
    pub history: Vec<Iteration>,
    /// Whether it stopped by the convergence rule (else by `max_iterations`).
    pub converged: bool,
    /// The iteration from which the merge was frozen, if it was.
    pub merge_frozen_at: Option<usize>,
    /// The last solve's displacement (the printed design of [`Self::x`]): a start for a
    /// tighter solve of the same design.
    pub u: Vec<f64>,
}

/// Runs BESO on the super-element model. `thinnest[j]` is the thinnest level cell j may
/// take (a bound of eq. 4, or levels − 1); `printed(x, frozen)` maps the cells' level
/// fractions to the fractions they print with (§4.4's merge and eq. 18's X_min, see
/// [`MergePlan`]): each iteration's stiffness (eq. 15) and V_now are those of the printed
/// lattice, so the target holds for it. With `frozen` it keeps the merge topology of its
/// last call without it ([`plan_frozen`]). `progress` is told each iteration and stops the
/// run when it returns false.
pub fn optimize(
    sm: &mut SuperModel,
    thinnest: &[usize],
    printed: &mut dyn FnMut(&[f64], bool) -> Vec<f64>,
    o: &BesoOptions,
    progress: &mut dyn FnMut(&Iteration) -> bool,
) -> Result<Optimized, crate::OctetError> {
    let xs = crate::cavity::levels(o.levels, o.x_lo);
    let n = sm.cell_volume.len();
    let active: Vec<usize> = (0..n).filter(|&j| sm.cell_volume[j] > 0.0).collect();
    let v_all: f64 = active.iter().map(|&j| sm.cell_volume[j]).sum();
    let mut level = vec![0usize; n];
    let mut history = Vec::new();
    let mut previous: Option<Vec<f64>> = None;
    let mut converged = false;
    // The last solution: the next solve starts from its displacement (scaling it by the
    // energy-optimal α = fᵀu/uᵀKu was tried: more PCG iterations far from the target).
    let mut last: Option<crate::superfem::SuperSolution> = None;
    // Settling (module docs): the merge frozen from `frozen_at`, the ratios damped by
    // `damping`, halved at each crossing of the band; `side` is the last side of the band
    // the volume lay on (−1 below, +1 above).
    let mut frozen_at: Option<usize> = None;
    let mut damping = 1.0f64;
    let mut side = 0i8;
    // Every cell starts solid: V_now = 1 (Table 1's case 5 unless the target is near 1).
    let mut far = 1.0 - o.target >= 0.05;
    for it in 0..o.max_iterations {
        let x: Vec<f64> = level.iter().map(|&k| xs[k]).collect();
        let mut xp = printed(&x, frozen_at.is_some());
        let fraction = |xp: &[f64]| {
            active
                .iter()
                .map(|&j| xp[j] * sm.cell_volume[j])
                .sum::<f64>()
                / v_all
        };
        let mut now = fraction(&xp);
        if o.settle && frozen_at.is_none() {
            let s = if (now - o.target).abs() <= o.band {
                0
            } else if now < o.target {
                -1
            } else {
                1
            };
            // At the target, or past it since the last iteration: freeze this design's merge.
            if s == 0 || (side != 0 && s != side) {
                frozen_at = Some(it);
                xp = printed(&x, true);
                now = fraction(&xp);
            }
            side = s;
        }
        // Warm-started from the last iteration's displacement: same answer to the
        // tolerance, fewer PCG iterations.
        let solve = SolveOptions {
            tol: if far {
                o.far_tol.max(o.solve.tol)
            } else {
                o.solve.tol
            },
            ..o.solve.clone()
        };
        let sol = sm.solve(&xp, &solve, last.as_ref().map(|l| &l.solution.u[..]))?;
        let raw = sm.cell_sensitivity(&sol.unit_energy);
        let mut alpha: Vec<f64> = (0..n)
            .map(|j| {
                if sm.cell_volume[j] > 0.0 {
                    raw[j] / sm.cell_volume[j]
                } else {
                    0.0
                }
            })
            .collect();
        if let Some(p) = &previous {
            alpha
                .iter_mut()
                .zip(p)
                .for_each(|(a, p)| *a = 0.5 * (*a + p));
        }
        let (case, p_add, p_dec) = table1(now, o.target, o.band);
        far = case == 1 || case == 5;
        if frozen_at.is_some_and(|f| f < it) {
            let s = match case {
                1 | 2 => -1,
                4 | 5 => 1,
                _ => 0,
            };
            if s != 0 {
                if side != 0 && s != side {
                    damping = (0.5 * damping).max(1.0 / 32.0);
                }
                side = s;
            }
        }
        let (p_add, p_dec) = (damping * p_add, damping * p_dec);
        history.push(Iteration {
            compliance: sol.compliance,
            volume_fraction: now,
            case,
            p_add,
            p_dec,
            damping,
            merge_frozen: frozen_at.is_some(),
            pcg_iterations: sol.solution.stats.iterations,
            setup_s: sol.solution.stats.setup_s,
            pcg_s: sol.solution.stats.solve_s,
        });
        last = Some(sol);
        if !progress(history.last().expect("pushed above")) {
            break;
        }
        let w = o.window.max(1);
        if case == 3 && history.len() >= 2 * w {
            let c =
                |r: std::ops::Range<usize>| history[r].iter().map(|h| h.compliance).sum::<f64>();
            let k = history.len();
            let (last, before) = (c(k - w..k), c(k - 2 * w..k - w));
            if (last - before).abs() <= o.tol * last {
                converged = true;
                break;
            }
        }
        if it + 1 == o.max_iterations {
            break;
        }
        // Rank: highest sensitivity first (ties by index, deterministic). The top n_add of
        // the cells that can thicken thicken one level; the bottom n_dec of those that can
        // thin (and were not just thickened) thin one level.
        let mut order = active.clone();
        order.sort_by(|&a, &b| alpha[b].total_cmp(&alpha[a]).then(a.cmp(&b)));
        let m = order.len() as f64;
        // At least one cell each way while a ratio is positive: a damped ratio never stalls.
        let count = |p: f64| {
            if p > 0.0 {
                ((p * m).round() as usize).max(1)
            } else {
                0
            }
        };
        let (n_add, n_dec) = (count(p_add), count(p_dec));
        let mut moved = vec![false; n];
        let up: Vec<usize> = order
            .iter()
            .copied()
            .filter(|&j| level[j] > 0)
            .take(n_add)
            .collect();
        for j in up {
            level[j] -= 1;
            moved[j] = true;
        }
        let down: Vec<usize> = order
            .iter()
            .rev()
            .copied()
            .filter(|&j| !moved[j] && level[j] < thinnest[j])
            .take(n_dec)
            .collect();
        for j in down {
            level[j] += 1;
        }
        previous = Some(alpha);
    }
    let x = level.iter().map(|&k| xs[k]).collect();
    Ok(Optimized {
        level,
        x,
        history,
        converged,
        merge_frozen_at: frozen_at,
        u: last.map(|l| l.solution.u).unwrap_or_default(),
    })
}

/// What the topology step did.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Merged {
    /// Parents that took their children's place.
    pub merged: usize,
    /// Cells raised to their X_min afterwards.
    pub raised: usize,
}

/// The topology step (§4.4) decided for given volume fractions, without touching the
/// lattice: which tree nodes end as cells and with what x, and per initial cell the x it is
/// printed with. The thickness optimisation counts its volume and solves its stiffness with
/// [`MergePlan::printed`], so the target it meets is the merged lattice's (merging lowers
/// the volume: a merged parent holds its children's mean x, below the X_min they were
/// counted at); [`merge_thin`] then applies the same plan.
#[derive(Clone, Debug)]
pub struct MergePlan {
    /// Per tree node: the cell of the merged lattice that holds it (itself when it is one),
    /// or `u32::MAX` above the cells.
    owner: Vec<u32>,
    /// Per tree node that is a cell of the merged lattice: its x (raised to its X_min).
    x: Vec<f64>,
    /// Per initial cell: the x of the merged cell that holds it.
    pub printed: Vec<f64>,
    /// What the step does.
    pub report: Merged,
}

impl MergePlan {
    /// The plan of the merged lattice's cells (`owner[n] == n`) at `x`: each raised to its
    /// X_min (counted in `report.raised`), and the x each initial cell prints at. Every cell
    /// holds an initial cell, so each is one that [`plan_merge`] or [`plan_frozen`] set.
    fn raised(
        lattice: &Lattice,
        owner: Vec<u32>,
        mut x: Vec<f64>,
        mut report: Merged,
        x_min: &dyn Fn(&CellKey) -> f64,
    ) -> MergePlan {
        for (n, xn) in x.iter_mut().enumerate() {
            if owner[n] == n as u32 {
                let lo = x_min(&lattice.nodes[n].key);
                if *xn < lo {
                    *xn = lo;
                    report.raised += 1;
                }
            }
        }
        let printed = lattice
            .leaves
            .iter()
            .map(|&l| x[owner[l as usize] as usize])
            .collect();
        MergePlan {
            owner,
            x,
            printed,
            report,
        }
    }
}

/// The plan of §4.4 on `lattice` with per-leaf volume fractions `x`, per-leaf `fixed` flags
/// (cells that must not merge) and per-leaf `volume` (mm³ inside the part, the weights of
/// the means); `x_min(cell)` is eq. 18's bound. Bottom-up (the tree lists parents before
/// their children): a parent whose children are all cells, none fixed, merges when their
/// volume-weighted mean x lies below their volume-weighted mean X_min (they cannot print
/// as thin as they want), taking that mean; then every cell of the merged lattice left
/// below its X_min is raised to it.
pub fn plan_merge(
    lattice: &Lattice,
    x: &[f64],
    fixed: &[bool],
    volume: &[f64],
    x_min: &dyn Fn(&CellKey) -> f64,
) -> MergePlan {
    let nodes = &lattice.nodes;
    let nn = nodes.len();
    let (mut xn, mut fixn, mut vol) = (vec![0.0; nn], vec![false; nn], vec![0.0; nn]);
    // A node is a cell of the merged lattice (so far, bottom-up).
    let mut cell = vec![false; nn];
    for (l, &node) in lattice.leaves.iter().enumerate() {
        let n = node as usize;
        (xn[n], fixn[n], vol[n], cell[n]) = (x[l], fixed[l], volume[l], true);
    }
    let mut report = Merged::default();
    for p in (0..nn).rev() {
        let ch = &nodes[p].children;
        if ch.is_empty() || !ch.iter().all(|&c| cell[c as usize]) {
            continue;
        }
        vol[p] = ch.iter().map(|&c| vol[c as usize]).sum();
        if ch.iter().any(|&c| fixn[c as usize]) {
            continue;
        }
        // The children's mean x and the mean X_min they print at (weighted alike: an
        // octahedron's children mix octahedra and tetrahedra of different X_min).
        let mean_of = |f: &dyn Fn(usize) -> f64| {
            if vol[p] > 0.0 {
                ch.iter()
                    .map(|&c| f(c as usize) * vol[c as usize])
                    .sum::<f64>()
                    / vol[p]
            } else {
                ch.iter().map(|&c| f(c as usize)).sum::<f64>() / ch.len() as f64
            }
        };
        let mean = mean_of(&|c| xn[c]);
        let child_min = mean_of(&|c| x_min(&nodes[c].key));
        if mean < child_min - 1e-9 {
            // The mean as wanted, not yet raised to the parent's X_min: raised, it could
            // never lie below the next level's X_min, and no merge would go two levels up.
            xn[p] = mean.min(1.0);
            cell[p] = true;
            ch.iter().for_each(|&c| cell[c as usize] = false);
            report.merged += 1;
        }
    }
    // Owners top-down: a merged cell holds its whole subtree.
    let mut owner = vec![u32::MAX; nn];
    for n in 0..nn {
        let up = nodes[n].parent.map_or(u32::MAX, |p| owner[p as usize]);
        owner[n] = if up != u32::MAX {
            up
        } else if cell[n] {
            n as u32
        } else {
            u32::MAX
        };
    }
    MergePlan::raised(lattice, owner, xn, report, x_min)
}

/// The plan of §4.4 with the topology of `frozen` (a plan of the same lattice): the same
/// cells of the merged lattice, each merged cell at the volume-weighted mean x of the
/// initial cells it holds (the nested means of [`plan_merge`] in one sum; the plain mean
/// when they hold no volume), then raised to its X_min as there. What the optimisation uses
/// once the target is reached (see the module docs).
pub fn plan_frozen(
    lattice: &Lattice,
    x: &[f64],
    volume: &[f64],
    x_min: &dyn Fn(&CellKey) -> f64,
    frozen: &MergePlan,
) -> MergePlan {
    let nn = lattice.nodes.len();
    let owner = frozen.owner.clone();
    let (mut xv, mut vol, mut count, mut xs) = (
        vec![0.0; nn],
        vec![0.0; nn],
        vec![0usize; nn],
        vec![0.0; nn],
    );
    let mut single = vec![0usize; nn];
    for (l, &node) in lattice.leaves.iter().enumerate() {
        let o = owner[node as usize] as usize;
        xv[o] += x[l] * volume[l];
        vol[o] += volume[l];
        xs[o] += x[l];
        count[o] += 1;
        single[o] = l;
    }
    let mut xn = vec![0.0; nn];
    for n in 0..nn {
        if owner[n] != n as u32 || count[n] == 0 {
            continue;
        }
        let mean = if vol[n] > 0.0 {
            xv[n] / vol[n]
        } else {
            xs[n] / count[n] as f64
        };
        // A cell holding one initial cell (one not merged) keeps its x exactly, not x·v/v.
        xn[n] = if count[n] == 1 {
            x[single[n]]
        } else {
            mean.min(1.0)
        };
    }
    let report = Merged {
        merged: frozen.report.merged,
        raised: 0,
    };
    MergePlan::raised(lattice, owner, xn, report, x_min)
}

/// §4.4 applied: the plan's merges made on `lattice` (its leaves and table updated).
/// Returns the new per-leaf x and fixed flags.
pub fn merge_thin(
    lattice: &mut Lattice,
    plan: &MergePlan,
    fixed: &[bool],
) -> (Vec<f64>, Vec<bool>) {
    let mut fixn = vec![false; lattice.nodes.len()];
    for (l, &node) in lattice.leaves.iter().enumerate() {
        fixn[node as usize] = fixed[l];
    }
    let cells: Vec<u32> = (0..lattice.nodes.len() as u32)
        .filter(|&n| plan.owner[n as usize] == n)
        .collect();
    for &n in &cells {
        lattice.nodes[n as usize].children.clear();
    }
    lattice.leaves = cells;
    lattice.rebuild_table();
    let xo = lattice.leaves.iter().map(|&n| plan.x[n as usize]).collect();
    let fo = lattice.leaves.iter().map(|&n| fixn[n as usize]).collect();
    (xo, fo)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn table_1_gives_its_five_cases() {
        let t = 0.45;
        let (c, a, d) = table1(0.30, t, 0.005);
        assert_eq!(c, 1);
        assert!((a - 0.15).abs() < 1e-12 && (d - 0.075).abs() < 1e-12);
        assert_eq!(table1(0.42, t, 0.005), (2, 0.05, 0.025));
        assert_eq!(table1(0.452, t, 0.005), (3, 0.025, 0.025));
        assert_eq!(table1(0.47, t, 0.005), (4, 0.025, 0.05));
        let (c, a, d) = table1(1.0, t, 0.005);
        assert_eq!(c, 5);
        assert!((d - 0.55).abs() < 1e-12 && (a - 0.275).abs() < 1e-12);
    }

    /// A frozen plan ([`plan_frozen`]) at the x it was planned at prints the same lattice
    /// as the fresh plan (the nested means in one sum: equal to rounding); at other x it
    /// keeps the topology: no cell merges or splits, only the merged cells' x follow.
    #[test]
    fn a_frozen_plan_keeps_its_topology() {
        use crate::cavity::{inradius, x_min_wall};
        use crate::lattice::{Lattice, LatticeOptions};
        let bvh = geom::bvh::MeshBvh::new(geom::Mesh::cube(16.0));
        let lat = Lattice::new(&bvh, &LatticeOptions::default());
        let frame = lat.frame;
        let x: Vec<f64> = lat
            .cells()
            .map(|k| {
                if frame.to_mm(k.centre()).z < 8.0 {
                    0.2
                } else {
                    1.0
                }
            })
            .collect();
        let fixed = vec![false; x.len()];
        let x_min = |k: &CellKey| x_min_wall(inradius(&frame, k), 0.4);
        let volume: Vec<f64> = lat.cells().map(|k| frame.volume(k)).collect();
        let fresh = plan_merge(&lat, &x, &fixed, &volume, &x_min);
        assert!(fresh.report.merged > 0);
        let same = plan_frozen(&lat, &x, &volume, &x_min, &fresh);
        assert_eq!(same.owner, fresh.owner);
        assert_eq!(same.report, fresh.report);
        for (a, b) in same.printed.iter().zip(&fresh.printed) {
            assert!((a - b).abs() <= 1e-12, "{a} vs {b}");
        }
        // All solid: the fresh plan merges nothing, the frozen one keeps its merges, each
        // merged cell solid.
        let solid = vec![1.0; x.len()];
        assert_eq!(
            plan_merge(&lat, &solid, &fixed, &volume, &x_min)
                .report
                .merged,
            0
        );
        let kept = plan_frozen(&lat, &solid, &volume, &x_min, &fresh);
        assert_eq!(kept.owner, fresh.owner);
        assert!(kept.printed.iter().all(|&p| (p - 1.0).abs() <= 1e-12));
    }

    /// Thin cells (x = 0) in the lower half of a cube merge into their parents, no cell of
    /// the cube wholly above it (all solid) merges: the merged parents hold their children's mean (raised to their X_min),
    /// every point of the part still finds the one leaf containing it, and no leaf is left
    /// below its X_min.
    #[test]
    fn thin_cells_merge_into_their_parents() {
        use crate::cavity::{inradius, x_min_wall};
        use crate::lattice::{Lattice, LatticeOptions};
        let bvh = geom::bvh::MeshBvh::new(geom::Mesh::cube(16.0));
        let mut lat = Lattice::new(&bvh, &LatticeOptions::default());
        let frame = lat.frame;
        let x: Vec<f64> = lat
            .cells()
            .map(|k| {
                if frame.to_mm(k.centre()).z < 8.0 {
                    0.0
                } else {
                    1.0
                }
            })
            .collect();
        let n0 = x.len();
        let fixed = vec![false; n0];
        let x_min = |k: &CellKey| x_min_wall(inradius(&frame, k), 0.4);
        let volume: Vec<f64> = lat.cells().map(|k| frame.volume(k)).collect();
        let plan = plan_merge(&lat, &x, &fixed, &volume, &x_min);
        let rep = plan.report;
        let initial: Vec<CellKey> = lat.cells().copied().collect();
        let (xm, _) = merge_thin(&mut lat, &plan, &fixed);
        // The plan's printed x of each initial cell is the x of the merged cell that holds
        // its centre.
        for (k, &p) in initial.iter().zip(&plan.printed) {
            let l = lat
                .leaf_at(k.centre())
                .expect("the merged lattice covers it");
            assert_eq!(xm[l], p, "{k:?}");
        }
        assert!(rep.merged > 0, "{rep:?}");
        assert_eq!(xm.len(), lat.leaves.len());
        assert!(lat.leaves.len() < n0);
        for (k, &v) in lat.cells().zip(&xm) {
            assert!(v >= x_min(k) - 1e-12, "{k:?} at {v}");
            let c = frame.to_mm(k.centre());
            let in_cube = c.min_element() > 0.0 && c.max_element() < 16.0;
            if k.level > 0 && in_cube && c.z - frame.circumradius(k) > 8.0 {
                panic!("a solid cell merged: {k:?}");
            }
        }
        let keys: Vec<CellKey> = lat.cells().copied().collect();
        for i in 0..2000u64 {
            let h =
                |s: u64| ((i.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> s) & 0xffff) as f64 / 65536.0;
            let p = geom::glam::DVec3::new(h(3), h(19), h(35)) * 16.0;
            let q = frame.to_q(p);
            let l = lat.leaf_at(q).expect("every point of the part has a cell");
            assert!(keys[l].contains(q), "{p}");
        }
    }
}
