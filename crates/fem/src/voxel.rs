//! Linear elasticity on a voxel grid: the model (materials, supports, loads), the solve, and
//! what comes out (displacement, strain, stress, von Mises, compliance, VTK).
//!
//! Units: mm, N, MPa. Element (i, j, k) spans origin + h·[i, i+1] × …; node (i, j, k) sits at
//! origin + h·(i, j, k).

use crate::hex8::{b_matrix, d_matrix, lame};
use crate::operator::{Level, lam_mu_of};
use crate::solver::{Multigrid, Preconditioner, SolveOptions, SolveStats, pcg_from};
use rayon::prelude::*;
use std::io::Write;
use std::path::Path;

/// An isotropic material. E and yield in MPa, density in g/cm³.
#[derive(Clone, Debug, PartialEq)]
pub struct Material {
    /// A name for reports and errors.
    pub name: String,
    /// Young's modulus, MPa.
    pub e: f64,
    /// Poisson's ratio (−1 < ν < 0.5).
    pub nu: f64,
    /// Density, g/cm³ (for self-weight).
    pub density: f64,
    /// Yield stress, MPa, where known (carried for reports; the solve does not use it).
    pub yield_mpa: Option<f64>,
}

impl Material {
    /// A material of Young's modulus `e` (MPa) and Poisson's ratio `nu`, density 1 g/cm³, no
    /// yield stress.
    pub fn new(name: &str, e: f64, nu: f64) -> Material {
        Material {
            name: name.into(),
            e,
            nu,
            density: 1.0,
            yield_mpa: None,
        }
    }
    /// PLA as printed: E = 1.2 GPa, ν = 0.35, 1.24 g/cm³.
    pub fn pla() -> Material {
        Material {
            name: "PLA".into(),
            e: 1200.0,
            nu: 0.35,
            density: 1.24,
            yield_mpa: Some(50.0),
        }
    }
    /// Injected epoxy: E = 2.4 GPa, ν = 0.35, 1.15 g/cm³.
    pub fn epoxy() -> Material {
        Material {
            name: "epoxy".into(),
            e: 2400.0,
            nu: 0.35,
            density: 1.15,
            yield_mpa: None,
        }
    }
}

/// Why a voxel model could not be solved or a cell homogenized: ill-posed input is an error,
/// not a diverging solve.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FemError {
    /// No DOF is held, so the body floats freely.
    #[error("the model has no supports: fix some nodes, or the body floats freely")]
    NoSupports,
    /// Every voxel is void.
    #[error("the model has no solid voxels")]
    Empty,
    /// A force or prescribed displacement is NaN or infinite.
    #[error("{what} is not a finite number at node {node}")]
    NonFinite {
        /// Which input: "a force" or "a prescribed displacement".
        what: &'static str,
        /// The node's index.
        node: usize,
    },
    /// A force acts on a free DOF of a node that no solid voxel touches.
    #[error("a load acts on node {node} at {pos_mm:?} mm, which no solid voxel holds")]
    LoadOnVoid {
        /// The node's index.
        node: usize,
        /// The node's position, mm.
        pos_mm: [f64; 3],
    },
    /// A material's E is not positive and finite, or ν is outside (−1, 0.5).
    #[error("material {index} ({name}): E must be > 0 and −1 < ν < 0.5, got E = {e}, ν = {nu}")]
    BadMaterial {
        /// Its place in the table: 1-based in a [`VoxelModel`] (as voxel values count),
        /// 0-based in [`crate::homogenize()`]'s.
        index: usize,
        /// Its name.
        name: String,
        /// Its Young's modulus, MPa.
        e: f64,
        /// Its Poisson's ratio.
        nu: f64,
    },
    /// A face-connected group of solid voxels touches no held node.
    #[error("{count} solid voxels (e.g. near {near_mm:?} mm) are not connected to any support")]
    Disconnected {
        /// Voxels in the group.
        count: usize,
        /// The centre of one of them, mm.
        near_mm: [f64; 3],
    },
    /// The coarsest multigrid operator is not positive definite (part of the model is not
    /// held); why.
    #[error("the stiffness is singular: {0}")]
    Singular(String),
    /// PCG did not reach the tolerance within `max_iter` iterations (or its residual is not
    /// finite).
    #[error(
        "the solver did not converge: relative residual {rel_residual:.3e} after {iterations} iterations"
    )]
    NotConverged {
        /// Iterations done.
        iterations: usize,
        /// The final relative residual ‖f − K u‖ / ‖f‖.
        rel_residual: f64,
    },
    /// Its [`crate::SolveOptions::cancel`] asked it to stop.
    #[error("cancelled")]
    Cancelled,
    /// Array lengths do not match the grid (or a cell has a zero size), or a voxel names a
    /// missing material; what is wrong.
    #[error("grid sizes do not match: {0}")]
    Shape(String),
}

/// A voxel elasticity problem.
#[derive(Clone, Debug)]
pub struct VoxelModel {
    /// Elements per axis.
    pub dims: [usize; 3],
    /// Voxel edge, mm.
    pub h: f64,
    /// The position of node (0, 0, 0), mm.
    pub origin: [f64; 3],
    /// Per element: 0 = void, m ≥ 1 = `materials[m − 1]`.
    pub material: Vec<u8>,
    /// The material table.
    pub materials: Vec<Material>,
    /// Per element: a factor on its material's stiffness (E·s, same ν), as a density-scaled
    /// super element needs; empty means 1 everywhere. Regions of one scale keep the operator's
    /// assembled stencils.
    pub stiffness_scale: Vec<f64>,
    /// Per DOF (3 per node): held?
    pub fixed: Vec<bool>,
    /// Per DOF: the displacement of held DOFs (mm; zero unless prescribed).
    pub prescribed: Vec<f64>,
    /// Per DOF: nodal force, N.
    pub force: Vec<f64>,
    /// The hexahedron (default: trilinear; the judge uses the incompatible-mode one).
    pub element: crate::hex8::Element,
}

impl VoxelModel {
    /// A grid of `dims` voxels of side `h`, every voxel of material 1.
    pub fn solid(dims: [usize; 3], h: f64, material: Material) -> VoxelModel {
        let n = dims.iter().map(|d| d + 1).product::<usize>() * 3;
        VoxelModel {
            dims,
            h,
            origin: [0.0; 3],
            material: vec![1; dims.iter().product()],
            materials: vec![material],
            stiffness_scale: Vec::new(),
            fixed: vec![false; n],
            prescribed: vec![0.0; n],
            force: vec![0.0; n],
            element: Default::default(),
        }
    }

    /// A model of the solid voxels of a `geom` inside mask (as [`geom::grid::voxelize`] gives:
    /// samples at voxel centres), all of `material`, with no supports or loads yet.
    pub fn from_mask(mask: &geom::grid::Grid3<bool>, material: Material) -> VoxelModel {
        let h = mask.spacing as f64;
        let mut m = VoxelModel::solid(mask.dims, h, material);
        m.origin = std::array::from_fn(|a| mask.origin.to_array()[a] as f64 - 0.5 * h);
        m.material = mask.data.iter().map(|&s| s as u8).collect();
        m
    }

    /// The benchmark cantilever of `../shared/peers/README.md`: `dims` voxels of 1 mm, beam
    /// along x, every node of x = 0 held, 1 N in −z spread over the end face x = nx with
    /// tributary weights (corners ¼, edges ½) — the consistent load of a uniform shear traction.
    pub fn peer_cantilever(dims: [usize; 3], material: Material) -> VoxelModel {
        let [nx, ny, nz] = dims;
        let mut m = VoxelModel::solid(dims, 1.0, material);
        let w = |i: usize, n: usize| if i == 0 || i == n { 0.5 } else { 1.0 };
        for k in 0..=nz {
            for j in 0..=ny {
                let n0 = m.node(0, j, k);
                m.fix(n0, [true; 3], [0.0; 3]);
                let n1 = m.node(nx, j, k);
                m.add_force(n1, [0.0, 0.0, -w(j, ny) * w(k, nz) / (ny * nz) as f64]);
            }
        }
        m
    }

    /// Mean z-displacement of the nodes on the face x = nx (the peer's `tip_deflection`).
    pub fn mean_end_deflection(&self, u: &[f64]) -> f64 {
        let [nx, ny, nz] = self.dims;
        let s: f64 = (0..=nz)
            .flat_map(|k| (0..=ny).map(move |j| (j, k)))
            .map(|(j, k)| u[3 * self.node(nx, j, k) + 2])
            .sum();
        s / ((ny + 1) * (nz + 1)) as f64
    }

    /// Nodes per axis (`dims` + 1).
    pub fn nodes(&self) -> [usize; 3] {
        self.dims.map(|d| d + 1)
    }
    /// The index of node (i, j, k) (x fastest); its DOFs are 3n, 3n + 1, 3n + 2.
    pub fn node(&self, i: usize, j: usize, k: usize) -> usize {
        let [nx, ny, _] = self.nodes();
        (k * ny + j) * nx + i
    }
    /// The grid coordinates (i, j, k) of node `n`.
    pub fn node_ijk(&self, n: usize) -> [usize; 3] {
        let [nx, ny, _] = self.nodes();
        [n % nx, n / nx % ny, n / (nx * ny)]
    }
    /// The position of node `n`, mm.
    pub fn node_position(&self, n: usize) -> [f64; 3] {
        let ijk = self.node_ijk(n);
        std::array::from_fn(|a| self.origin[a] + self.h * ijk[a] as f64)
    }
    /// The index of element (i, j, k) in `material` (x fastest).
    pub fn element(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    /// Holds node `n` in the components where `mask` is true, at displacement `value`.
    pub fn fix(&mut self, n: usize, mask: [bool; 3], value: [f64; 3]) {
        for r in 0..3 {
            if mask[r] {
                self.fixed[3 * n + r] = true;
                self.prescribed[3 * n + r] = value[r];
            }
        }
    }

    /// Adds force `f` (N) to node `n`.
    pub fn add_force(&mut self, n: usize, f: [f64; 3]) {
        for r in 0..3 {
            self.force[3 * n + r] += f[r];
        }
    }

    /// Per element, its face-connected piece of solid elements (`u32::MAX` for void), and
    /// how many pieces there are. Elements that touch only along an edge or a corner are in
    /// different pieces.
    pub fn pieces(&self) -> (Vec<u32>, usize) {
        let [ex, ey, ez] = self.dims;
        let n = self.material.len();
        let mut label = vec![u32::MAX; n];
        let mut count = 0u32;
        let mut stack = Vec::new();
        for start in 0..n {
            if label[start] != u32::MAX || self.material[start] == 0 {
                continue;
            }
            label[start] = count;
            stack.push(start);
            while let Some(e) = stack.pop() {
                let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
                let next = [
                    (i > 0).then(|| e - 1),
                    (i + 1 < ex).then(|| e + 1),
                    (j > 0).then(|| e - ex),
                    (j + 1 < ey).then(|| e + ex),
                    (k > 0).then(|| e - ex * ey),
                    (k + 1 < ez).then(|| e + ex * ey),
                ];
                for q in next.into_iter().flatten() {
                    if label[q] == u32::MAX && self.material[q] != 0 {
                        label[q] = count;
                        stack.push(q);
                    }
                }
            }
            count += 1;
        }
        (label, count as usize)
    }

    /// Empties the solid elements of the pieces ([`Self::pieces`]) for which `keep` is false;
    /// how many were emptied.
    fn keep_pieces(&mut self, label: &[u32], keep: &[bool]) -> usize {
        let mut dropped = 0;
        for (m, &l) in self.material.iter_mut().zip(label) {
            if l != u32::MAX && !keep[l as usize] {
                *m = 0;
                dropped += 1;
            }
        }
        dropped
    }

    /// Empties the solid elements whose face-connected piece touches no held DOF (a piece
    /// the supports do not reach would make the stiffness singular: [`FemError::Disconnected`]);
    /// how many were emptied.
    pub fn drop_unheld(&mut self) -> usize {
        let (label, count) = self.pieces();
        let [ex, ey, _] = self.dims;
        let mut held = vec![false; count];
        for (e, &l) in label.iter().enumerate() {
            if l == u32::MAX || held[l as usize] {
                continue;
            }
            let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
            held[l as usize] = (0..8).any(|c| {
                let nd = self.node(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                self.fixed[3 * nd..3 * nd + 3].iter().any(|&f| f)
            });
        }
        self.keep_pieces(&label, &held)
    }

    /// Empties every solid element outside the largest face-connected piece (ties: the first
    /// in element order); how many were emptied.
    pub fn keep_largest_piece(&mut self) -> usize {
        let (label, count) = self.pieces();
        let mut size = vec![0usize; count];
        for &l in label.iter().filter(|&&l| l != u32::MAX) {
            size[l as usize] += 1;
        }
        let best = (0..count).fold(0, |b, p| if size[p] > size[b] { p } else { b });
        let keep: Vec<bool> = (0..count).map(|p| p == best).collect();
        self.keep_pieces(&label, &keep)
    }

    /// Per element: whether it is solid and one of its nodes is flagged in `nodes`.
    pub fn elements_touching(&self, nodes: &[bool]) -> Vec<bool> {
        let [ex, ey, _] = self.dims;
        (0..self.material.len())
            .into_par_iter()
            .map(|e| {
                let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
                self.material[e] != 0
                    && (0..8)
                        .any(|c| nodes[self.node(i + (c & 1), j + ((c >> 1) & 1), k + (c >> 2))])
            })
            .collect()
    }

    /// Self-weight under acceleration `g` (m/s²; (0, 0, −9.81) on Earth), lumped to nodes.
    pub fn add_gravity(&mut self, g: [f64; 3]) {
        let mut force = std::mem::take(&mut self.force);
        self.gravity_into(g, &mut force);
        self.force = force;
    }

    /// The self-weight alone that [`VoxelModel::add_gravity`] adds, per DOF: added in the
    /// same order, so a node that carries nothing else reads exactly this after it.
    pub fn gravity_force(&self, g: [f64; 3]) -> Vec<f64> {
        let mut force = vec![0.0; self.force.len()];
        self.gravity_into(g, &mut force);
        force
    }

    fn gravity_into(&self, g: [f64; 3], force: &mut [f64]) {
        let v = self.h.powi(3);
        let [ex, ey] = [self.dims[0], self.dims[1]];
        for e in 0..self.material.len() {
            let m = self.material[e];
            if m == 0 {
                continue;
            }
            // mm³ · g/cm³ · 1e-6 = kg; kg · m/s² = N.
            let mass = v * self.materials[m as usize - 1].density * 1e-6;
            let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
            for c in 0..8 {
                let n = self.node(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                for (a, gr) in g.iter().enumerate() {
                    force[3 * n + a] += mass * gr / 8.0;
                }
            }
        }
    }

    fn check(&self) -> Result<(), FemError> {
        let nd = 3 * self.nodes().iter().product::<usize>();
        if self.material.len() != self.dims.iter().product::<usize>()
            || self.fixed.len() != nd
            || self.force.len() != nd
            || self.prescribed.len() != nd
        {
            return Err(FemError::Shape(format!(
                "dims {:?} need {} voxels and {nd} DOFs",
                self.dims,
                self.dims.iter().product::<usize>()
            )));
        }
        for (index, m) in self.materials.iter().enumerate() {
            if !(m.e > 0.0 && m.e.is_finite() && m.nu > -1.0 && m.nu < 0.5) {
                return Err(FemError::BadMaterial {
                    index: index + 1,
                    name: m.name.clone(),
                    e: m.e,
                    nu: m.nu,
                });
            }
        }
        if !self.stiffness_scale.is_empty() {
            if self.stiffness_scale.len() != self.material.len() {
                return Err(FemError::Shape(format!(
                    "{} stiffness scales for {} voxels",
                    self.stiffness_scale.len(),
                    self.material.len()
                )));
            }
            if let Some((e, s)) = self
                .stiffness_scale
                .iter()
                .enumerate()
                .find(|(e, s)| self.material[*e] != 0 && !(s.is_finite() && **s > 0.0))
            {
                return Err(FemError::Shape(format!(
                    "solid voxel {e} has stiffness scale {s} (must be finite and > 0)"
                )));
            }
        }
        if let Some(&m) = self
            .material
            .iter()
            .find(|&&m| m as usize > self.materials.len())
        {
            return Err(FemError::Shape(format!(
                "voxel material {m} but only {} materials",
                self.materials.len()
            )));
        }
        if self.material.iter().all(|&m| m == 0) {
            return Err(FemError::Empty);
        }
        for (d, (f, p)) in self.force.iter().zip(&self.prescribed).enumerate() {
            if !f.is_finite() {
                return Err(FemError::NonFinite {
                    what: "a force",
                    node: d / 3,
                });
            }
            if !p.is_finite() {
                return Err(FemError::NonFinite {
                    what: "a prescribed displacement",
                    node: d / 3,
                });
            }
        }
        if !self.fixed.iter().any(|&f| f) {
            return Err(FemError::NoSupports);
        }
        self.check_connected()
    }

    /// Every face-connected group of solid voxels must touch a held node.
    fn check_connected(&self) -> Result<(), FemError> {
        let [ex, ey, ez] = self.dims;
        let mut seen = vec![false; self.material.len()];
        let held = |e: usize| {
            let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
            (0..8).any(|c| {
                let n = self.node(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
                self.fixed[3 * n..3 * n + 3].iter().any(|&f| f)
            })
        };
        for start in 0..self.material.len() {
            if seen[start] || self.material[start] == 0 {
                continue;
            }
            let mut stack = vec![start];
            seen[start] = true;
            let (mut count, mut ok) = (0usize, false);
            while let Some(e) = stack.pop() {
                count += 1;
                ok |= held(e);
                let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
                let nb = [
                    (i > 0).then(|| e - 1),
                    (i + 1 < ex).then(|| e + 1),
                    (j > 0).then(|| e - ex),
                    (j + 1 < ey).then(|| e + ex),
                    (k > 0).then(|| e - ex * ey),
                    (k + 1 < ez).then(|| e + ex * ey),
                ];
                for n in nb.into_iter().flatten() {
                    if !seen[n] && self.material[n] != 0 {
                        seen[n] = true;
                        stack.push(n);
                    }
                }
            }
            if !ok {
                let (i, j, k) = (start % ex, start / ex % ey, start / (ex * ey));
                let near_mm = [i, j, k]
                    .map(|x| x as f64)
                    .iter()
                    .zip(&self.origin)
                    .map(|(x, o)| o + self.h * (x + 0.5))
                    .collect::<Vec<_>>();
                return Err(FemError::Disconnected {
                    count,
                    near_mm: [near_mm[0], near_mm[1], near_mm[2]],
                });
            }
        }
        Ok(())
    }

    /// The assembled stiffness of all DOFs, supports ignored (CSR, both triangles): for
    /// direct methods such as the eigen-solver on a free-floating body.
    pub fn assembled_stiffness(&self) -> sprs::CsMat<f64> {
        let nd = 3 * self.nodes().iter().product::<usize>();
        let table: Vec<(f64, f64)> = self.materials.iter().map(|m| (m.e, m.nu)).collect();
        let lm = lam_mu_of(&self.material, &table);
        let [ex, ey, _] = self.dims;
        let mut tri = sprs::TriMat::new((nd, nd));
        for (e, &(l, mu)) in lm.iter().enumerate() {
            if self.material[e] == 0 {
                continue;
            }
            let s = self.stiffness_scale.get(e).copied().unwrap_or(1.0);
            let k = crate::hex8::element_stiffness(self.element, self.h, s * l, s * mu);
            let (i, j, kk) = (e % ex, e / ex % ey, e / (ex * ey));
            let dof = |a: usize| {
                let c = a / 3;
                3 * self.node(i + (c & 1), j + ((c >> 1) & 1), kk + ((c >> 2) & 1)) + a % 3
            };
            for a in 0..24 {
                for b in 0..24 {
                    tri.add_triplet(dof(a), dof(b), k[a * 24 + b]);
                }
            }
        }
        tri.to_csr()
    }

    fn level(&self) -> Level {
        let table: Vec<(f64, f64)> = self.materials.iter().map(|m| (m.e, m.nu)).collect();
        let lm = lam_mu_of(&self.material, &table);
        if self.stiffness_scale.is_empty() {
            Level::new(self.dims, self.h, lm, self.fixed.clone(), self.element)
        } else {
            Level::new_scaled(
                self.dims,
                self.h,
                lm,
                self.stiffness_scale.clone(),
                self.fixed.clone(),
                self.element,
            )
        }
    }
}

/// A solved model.
#[derive(Clone, Debug)]
pub struct Solution {
    /// Displacement per DOF, mm.
    pub u: Vec<f64>,
    /// How the solve went.
    pub stats: SolveStats,
    /// fᵀu, N·mm.
    pub compliance: f64,
}

/// Solves the model. Errors, not a diverging solve, for ill-posed input.
pub fn solve(model: &VoxelModel, opts: &SolveOptions) -> Result<Solution, FemError> {
    solve_from(model, opts, None)
}

/// [`solve`] with PCG started from `guess` (a displacement per DOF, e.g. the solution of the
/// same grid with slightly different stiffness scales, as an optimisation loop has from its
/// last iteration) instead of zero. The same stopping rule, ‖f − K u‖ ≤ tol·‖f‖, so the
/// answer is as accurate; only the iterations differ. A guess of another length or with a
/// non-finite value is not used (the solve starts from zero).
pub fn solve_from(
    model: &VoxelModel,
    opts: &SolveOptions,
    guess: Option<&[f64]>,
) -> Result<Solution, FemError> {
    Prepared::new(model, opts)?.solve(&model.force, guess)
}

/// A model's operator and multigrid hierarchy, built once for many right-hand sides (the
/// judge's loads, a design loop's iterations on one grid): each [`Prepared::solve`] is PCG
/// only, with the model's supports and prescribed displacements.
pub struct Prepared<'m> {
    model: &'m VoxelModel,
    op: Level,
    mg: Option<Multigrid>,
    /// The free block's Cholesky factor and each DOF's index in it ([`Prepared::direct`]).
    direct: Option<(crate::sparse::SparseCholesky, Vec<u32>)>,
    opts: SolveOptions,
    setup_s: f64,
}

impl<'m> Prepared<'m> {
    /// Checks the model and builds its operator and (with the multigrid preconditioner) its
    /// hierarchy. Errors as [`solve`] does for ill-posed input.
    pub fn new(model: &'m VoxelModel, opts: &SolveOptions) -> Result<Prepared<'m>, FemError> {
        model.check()?;
        let t = std::time::Instant::now();
        Prepared::iterative(model, model.level(), opts, t)
    }

    /// The PCG of `opts` on the operator `op` of `model`, its setup timed from `t`.
    fn iterative(
        model: &'m VoxelModel,
        op: Level,
        opts: &SolveOptions,
        t: std::time::Instant,
    ) -> Result<Prepared<'m>, FemError> {
        // The hierarchy (a second or more of a fine model) cannot poll: it is waited for.
        let mg = match opts.preconditioner {
            Preconditioner::Multigrid => {
                let (level, smoothing) = (op.clone(), opts.smoothing);
                Some(
                    opts.cancel
                        .run_polled(move || Multigrid::new(level, smoothing))
                        .ok_or(FemError::Cancelled)??,
                )
            }
            _ => None,
        };
        Ok(Prepared {
            model,
            op,
            mg,
            direct: None,
            opts: opts.clone(),
            setup_s: t.elapsed().as_secs_f64(),
        })
    }

    /// As [`Prepared::new`], but solved by a sparse Cholesky factor of the free block (faer,
    /// AMD ordering) when that factor holds at most `max_factor` values: thin walls and
    /// struts, where the geometric multigrid coarsens the walls it must resolve and PCG
    /// needs hundreds of iterations, factor with little fill (a shell is nearly 2-D), and
    /// then every load is two triangular solves. A bulkier model (more fill) or a periodic
    /// cell keeps the multigrid PCG of `opts`.
    pub fn direct(
        model: &'m VoxelModel,
        opts: &SolveOptions,
        max_factor: usize,
    ) -> Result<Prepared<'m>, FemError> {
        model.check()?;
        let t = std::time::Instant::now();
        let op = model.level();
        if let Some(b) = op.free_block() {
            let n = b.col_ptr.len() - 1;
            // The factorisation (seconds on a fine model) cannot poll: it is waited for.
            let (col_ptr, row_idx, values) = (b.col_ptr, b.row_idx, b.values);
            let chol = opts
                .cancel
                .run_polled(move || {
                    crate::sparse::SparseCholesky::lower_csc_within(
                        n, col_ptr, row_idx, values, max_factor,
                    )
                })
                .ok_or(FemError::Cancelled)?
                .map_err(|e| FemError::Singular(format!("the direct factor: {e}")))?;
            if let Some(chol) = chol {
                return Ok(Prepared {
                    model,
                    op,
                    mg: None,
                    direct: Some((chol, b.index)),
                    opts: opts.clone(),
                    setup_s: t.elapsed().as_secs_f64(),
                });
            }
        }
        Prepared::iterative(model, op, opts, t)
    }

    /// Whether its solves are direct (see [`Prepared::direct`]).
    pub fn is_direct(&self) -> bool {
        self.direct.is_some()
    }

    /// Degrees of freedom (3 per grid node).
    pub fn dofs(&self) -> usize {
        self.op.n_dofs()
    }

    /// Whether DOF `d` is free: held by no support and touched by a solid element.
    pub fn is_free(&self, d: usize) -> bool {
        self.op.free[d] != 0.0
    }

    /// K u = `force` (N per DOF) with the model's supports, from `guess` (see [`solve_from`]).
    pub fn solve(&self, force: &[f64], guess: Option<&[f64]>) -> Result<Solution, FemError> {
        let (model, op) = (self.model, &self.op);
        if force.len() != op.n_dofs() {
            return Err(FemError::Shape(format!(
                "{} forces for {} DOFs",
                force.len(),
                op.n_dofs()
            )));
        }
        if let Some(d) = force.iter().position(|f| !f.is_finite()) {
            return Err(FemError::NonFinite {
                what: "a force",
                node: d / 3,
            });
        }
        for (d, &f) in force.iter().enumerate() {
            if f != 0.0 && op.free[d] == 0.0 && !model.fixed[d] {
                return Err(FemError::LoadOnVoid {
                    node: d / 3,
                    pos_mm: model.node_position(d / 3),
                });
            }
        }
        // Prescribed displacements move to the right-hand side.
        let mut b = force.to_vec();
        if model.prescribed.iter().any(|&p| p != 0.0) {
            let up: Vec<f64> = model
                .prescribed
                .iter()
                .zip(&model.fixed)
                .map(|(&p, &f)| if f { p } else { 0.0 })
                .collect();
            let mut kup = vec![0.0; b.len()];
            op.apply(&up, &mut kup, false);
            b.iter_mut().zip(&kup).for_each(|(b, k)| *b -= k);
        }
        b.iter_mut().zip(&op.free).for_each(|(b, f)| *b *= f);
        let mut u = match guess {
            Some(g) if g.len() == b.len() && g.iter().all(|x| x.is_finite()) => g.to_vec(),
            _ => vec![0.0; b.len()],
        };
        let mut stats = match &self.direct {
            Some((chol, index)) => {
                let free: Vec<f64> = (0..b.len())
                    .filter(|&d| index[d] != u32::MAX)
                    .map(|d| b[d])
                    .collect();
                let x = chol.solve(&free);
                for (d, u) in u.iter_mut().enumerate() {
                    *u = if index[d] == u32::MAX {
                        0.0
                    } else {
                        x[index[d] as usize]
                    };
                }
                // The true residual, as PCG reports it.
                let mut ku = vec![0.0; b.len()];
                op.apply(&u, &mut ku, true);
                let r: f64 = b.iter().zip(&ku).map(|(b, k)| (b - k).powi(2)).sum();
                let bn: f64 = b.iter().map(|b| b * b).sum();
                let rel = if bn > 0.0 { (r / bn).sqrt() } else { 0.0 };
                crate::solver::SolveStats {
                    iterations: 1,
                    rel_residual: rel,
                    converged: rel <= self.opts.tol,
                    levels: 1,
                    ..Default::default()
                }
            }
            None => pcg_from(op, self.mg.as_ref(), &b, &mut u, &self.opts),
        };
        stats.setup_s = self.setup_s;
        if stats.cancelled {
            return Err(FemError::Cancelled);
        }
        if !stats.converged || !stats.rel_residual.is_finite() {
            return Err(FemError::NotConverged {
                iterations: stats.iterations,
                rel_residual: stats.rel_residual,
            });
        }
        for (d, u) in u.iter_mut().enumerate() {
            if model.fixed[d] {
                *u = model.prescribed[d];
            }
        }
        let compliance = force.iter().zip(&u).map(|(f, u)| f * u).sum();
        Ok(Solution {
            u,
            stats,
            compliance,
        })
    }
}

impl Solution {
    /// Strain (Voigt, engineering shears) at the centre of element e.
    pub fn strain(&self, model: &VoxelModel, e: usize) -> [f64; 6] {
        let [ex, ey] = [model.dims[0], model.dims[1]];
        let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
        let b = b_matrix([0.5; 3]);
        let mut s = [0.0; 6];
        for c in 0..8 {
            let n = model.node(i + (c & 1), j + ((c >> 1) & 1), k + ((c >> 2) & 1));
            for a in 0..3 {
                let u = self.u[3 * n + a] / model.h;
                for (r, sr) in s.iter_mut().enumerate() {
                    *sr += b[r * 24 + 3 * c + a] * u;
                }
            }
        }
        s
    }

    /// Stress (MPa, Voigt) at the centre of element e; zero in void.
    pub fn stress(&self, model: &VoxelModel, e: usize) -> [f64; 6] {
        let m = model.material[e];
        if m == 0 {
            return [0.0; 6];
        }
        let mat = &model.materials[m as usize - 1];
        let s = model.stiffness_scale.get(e).copied().unwrap_or(1.0);
        let (l, mu) = lame(s * mat.e, mat.nu);
        let d = d_matrix(l, mu);
        let eps = self.strain(model, e);
        std::array::from_fn(|r| (0..6).map(|c| d[r][c] * eps[c]).sum())
    }

    /// Per element, twice its strain energy u_eᵀ K_e u_e (N·mm), its stiffness scale
    /// included; zero in void. They sum to the compliance fᵀu when no displacement is
    /// prescribed. One element matrix per material, in parallel.
    pub fn element_energies(&self, model: &VoxelModel) -> Vec<f64> {
        let ks: Vec<_> = model
            .materials
            .iter()
            .map(|mat| {
                let (l, mu) = lame(mat.e, mat.nu);
                crate::hex8::element_stiffness(model.element, model.h, l, mu)
            })
            .collect();
        let [ex, ey] = [model.dims[0], model.dims[1]];
        (0..model.material.len())
            .into_par_iter()
            .map(|e| {
                let m = model.material[e];
                if m == 0 {
                    return 0.0;
                }
                let k = &ks[m as usize - 1];
                let s = model.stiffness_scale.get(e).copied().unwrap_or(1.0);
                let (i, j, kk) = (e % ex, e / ex % ey, e / (ex * ey));
                let ue: [f64; 24] = std::array::from_fn(|a| {
                    let c = a / 3;
                    self.u[3 * model.node(i + (c & 1), j + ((c >> 1) & 1), kk + ((c >> 2) & 1))
                        + a % 3]
                });
                s * (0..24)
                    .map(|a| ue[a] * (0..24).map(|b| k[a * 24 + b] * ue[b]).sum::<f64>())
                    .sum::<f64>()
            })
            .collect()
    }

    /// Von Mises stress (MPa) at the centre of element e; zero in void.
    pub fn von_mises(&self, model: &VoxelModel, e: usize) -> f64 {
        von_mises(self.stress(model, e))
    }

    /// Legacy VTK (ParaView): displacement per node, material and von Mises per voxel.
    pub fn write_vtk(&self, model: &VoxelModel, path: &Path) -> std::io::Result<()> {
        let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
        let [nx, ny, nz] = model.nodes();
        writeln!(
            w,
            "# vtk DataFile Version 3.0\nTrabecula voxel elasticity (mm, N, MPa)\nASCII\nDATASET STRUCTURED_POINTS"
        )?;
        writeln!(
            w,
            "DIMENSIONS {nx} {ny} {nz}\nORIGIN {} {} {}\nSPACING {} {} {}",
            model.origin[0], model.origin[1], model.origin[2], model.h, model.h, model.h
        )?;
        writeln!(
            w,
            "POINT_DATA {}\nVECTORS displacement double",
            nx * ny * nz
        )?;
        for u in self.u.chunks(3) {
            writeln!(w, "{} {} {}", u[0], u[1], u[2])?;
        }
        writeln!(
            w,
            "CELL_DATA {}\nSCALARS material int 1\nLOOKUP_TABLE default",
            model.material.len()
        )?;
        for m in &model.material {
            writeln!(w, "{m}")?;
        }
        writeln!(w, "SCALARS von_mises double 1\nLOOKUP_TABLE default")?;
        for e in 0..model.material.len() {
            writeln!(w, "{}", self.von_mises(model, e))?;
        }
        w.flush()
    }
}

/// Von Mises equivalent stress of a Voigt stress vector.
fn von_mises(s: [f64; 6]) -> f64 {
    let [xx, yy, zz, yz, zx, xy] = s;
    (0.5 * ((xx - yy).powi(2) + (yy - zz).powi(2) + (zz - xx).powi(2))
        + 3.0 * (yz * yz + zx * zx + xy * xy))
        .sqrt()
}
