//! # foam — procedural Voronoi open-cell foams (Martínez, Dumas, Lefebvre 2016)
//!
//! The foam is the set of points within τ of the edges of the Voronoi diagram of seeds drawn
//! on the fly from a virtual grid ([`seeds`]); nothing is stored, so any slice can be
//! evaluated on its own. [`eval::eval_reference`] follows Algorithms 1–2 literally;
//! [`cells`] builds each seed's Voronoi cell once and tests a point against its closest seed's edges,
//! with the same semantics; `shaders/foam.wgsl` runs the literal algorithm per pixel on the GPU
//! ([`gpu`]).
//!
//! [`slice`] is the slicer's path: a whole slice's supersampled coverage by tiles, with the
//! skin (the paper's object frame, §5.3), on the CPU or with its samples counted on the GPU
//! (`shaders/foam_tiles.wgsl`). [`field`] grades the foam from a target modulus field through
//! the calibration table (`calibrate`, behind the `calibrate` feature; [`table`]).

#[cfg(feature = "calibrate")]
pub mod calibrate;
pub mod cells;
pub mod eval;
pub mod field;
pub mod gpu;
pub mod infill;
pub mod seeds;
pub mod slice;
pub mod table;

use glam::Vec3;
use std::sync::Arc;

/// Foam parameters (the paper's values where it gives them).
#[derive(Clone, Debug, PartialEq)]
pub struct FoamParams {
    /// Coarse grid cell, mm (2–5 mm; the paper's prints used 2–5).
    pub cell: f32,
    /// Beam radius τ, mm (τ_min = 0.25 mm by default, §4.2).
    pub radius: f32,
    /// Seeds per mm³ (at least 1/cell³, one seed per coarse cell); the nominal value when
    /// `grading` is set.
    pub density: f32,
    /// A spatially varying density, replacing `density` (CPU paths only).
    pub grading: Option<Grading>,
    /// Global seed of the hash.
    pub seed: u32,
    /// Make the foam periodic with this many coarse cells per period along each axis (for
    /// homogenizing unit cells); `None` for the aperiodic foam. CPU paths only.
    pub period: Option<i32>,
}

impl Default for FoamParams {
    fn default() -> Self {
        FoamParams {
            cell: 5.0,
            radius: 0.25,
            density: 1.0 / 125.0,
            grading: None,
            seed: 1,
            period: None,
        }
    }
}

/// What is wrong with a foam's values (the CLI names the flags that gave them).
#[derive(Debug, thiserror::Error, PartialEq)]
// The variants' fields are the values their messages name.
#[allow(missing_docs)]
pub enum FoamError {
    /// A target modulus the calibration table cannot reach.
    #[error(
        "relative modulus {got} is outside the printable range {lo:.4}–{hi:.4} of the foam table"
    )]
    Modulus { got: f64, lo: f64, hi: f64 },
    /// A coarse cell outside 2–5 mm (the paper's range, and the table's).
    #[error("the coarse cell must be between 2 and 5 mm, got {0}")]
    Cell(f32),
    /// A beam radius that is not a positive number.
    #[error("the beam radius must be a positive number of mm, got {0}")]
    Radius(f32),
    /// Fewer seeds than one per coarse cell.
    #[error(
        "a foam density of {got} seeds/mm³ is below the minimum {min:.5} (one seed per {cell} mm cell)"
    )]
    Density { got: f32, min: f32, cell: f32 },
    /// More seeds than the table covers ([`MAX_DENSITY`]).
    #[error(
        "a foam density of {got} seeds/mm³ is above {max}, the densest the calibration table covers (cells of 0.5 mm: solid at any printable beam radius)"
    )]
    DensityAbove { got: f32, max: f32 },
    /// Points outside the box the cells were built for.
    #[error(
        "the foam's cells were not prepared for the points of {lo:?}–{hi:?} mm (prepare the box first)"
    )]
    NotPrepared { lo: [f32; 3], hi: [f32; 3] },
    /// A foam the literal GPU kernel cannot draw (`graded` or `periodic`).
    #[error("the literal GPU kernel evaluates a uniform aperiodic foam; this one is {0}")]
    GpuUnsupported(&'static str),
    /// A periodic cell asked of an aperiodic foam.
    #[error("a periodic foam cell needs a period (coarse cells per side)")]
    NoPeriod,
    /// A modulus table that is not as `foam_calibrate` writes it.
    #[error("the foam table is malformed: {0}")]
    Table(String),
}

/// Why the foam could not be evaluated on a device or a slice.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// The foam's cells were not built where the slice needs them.
    #[error(transparent)]
    Foam(#[from] FoamError),
    /// The GPU could not count the samples (the CPU path can: [`cells::SliceFoam`]'s `coverage`).
    #[error(transparent)]
    Gpu(#[from] geom::gpu::GpuError),
}

/// The densest foam, seeds per mm³: the calibration table's ρ_max (its `rho_max`). Denser
/// foams are solid at any printable beam radius and would only exhaust memory and time.
pub const MAX_DENSITY: f32 = 8.0;

impl FoamParams {
    /// Checks the values against the ranges the method and its table hold for.
    pub fn check(&self) -> Result<(), FoamError> {
        if !(2.0..=5.0).contains(&self.cell) {
            return Err(FoamError::Cell(self.cell));
        }
        if !(self.radius > 0.0 && self.radius.is_finite()) {
            return Err(FoamError::Radius(self.radius));
        }
        let min = 1.0 / self.cell.powi(3);
        // NaN fails the comparison too.
        if self
            .density
            .partial_cmp(&(min * (1.0 - 1e-6)))
            .is_none_or(|o| o.is_lt())
            || !self.density.is_finite()
        {
            return Err(FoamError::Density {
                got: self.density,
                min,
                cell: self.cell,
            });
        }
        if self.density > MAX_DENSITY {
            return Err(FoamError::DensityAbove {
                got: self.density,
                max: MAX_DENSITY,
            });
        }
        Ok(())
    }

    /// The seeds of coarse cell `c` (Algorithm 3), wrapped onto the period if there is one.
    pub fn cell_seeds(&self, c: glam::IVec3, out: &mut Vec<Vec3>) {
        let rho = |x: Vec3| self.density_at(x);
        match self.period {
            None => seeds::cell_seeds(c, self.cell, self.seed, &rho, out),
            Some(n) => {
                let w = glam::IVec3::new(c.x.rem_euclid(n), c.y.rem_euclid(n), c.z.rem_euclid(n));
                let shift = (c - w).as_vec3() * self.cell;
                let start = out.len();
                seeds::cell_seeds(w, self.cell, self.seed, &rho, out);
                for s in &mut out[start..] {
                    *s += shift;
                }
            }
        }
    }

    /// ρ at a point, seeds/mm³.
    #[inline]
    pub fn density_at(&self, p: Vec3) -> f32 {
        match &self.grading {
            Some(g) => (g.0)(p),
            None => self.density,
        }
    }
}

/// ρ(x) in seeds/mm³: a graded foam's density (see [`field`]).
#[derive(Clone)]
pub struct Grading(pub Arc<dyn Fn(Vec3) -> f32 + Send + Sync>);

impl std::fmt::Debug for Grading {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("Grading(..)")
    }
}

impl PartialEq for Grading {
    fn eq(&self, other: &Self) -> bool {
        Arc::ptr_eq(&self.0, &other.0)
    }
}
