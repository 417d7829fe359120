//! The judge: one voxel FEM of a printed solid that every method's claim goes through, with
//! the resolution picked from the solid's thinnest wall and a convergence figure beside each
//! answer.
//!
//! A method says "stronger than the simple alternative of the same volume"; that verdict is
//! only as good as the FEM behind it, and a voxel FEM that does not resolve the walls it
//! judges gives numbers that move several-fold when the voxels halve. So the judge:
//!
//! 1. measures the thinnest wall of the solid on a probe grid (the Euclidean distance
//!    transform of its occupancy; a wall's thickness is twice the distance at its medial
//!    ridge, less one probe voxel; the [`JudgeOptions::wall_quantile`] of the ridge voxels'
//!    thicknesses, so a few thin tips and edges do not set it), unless the caller knows it;
//! 2. picks the voxel edge h = wall / [`JudgeOptions::elements_across`], coarsened to the
//!    element budget when it must be, and says so ([`Verdict::resolved`] false, with why);
//! 3. solves at h and again at 2h, with the incompatible-mode hexahedron
//!    ([`crate::hex8::Element::Incompatible`]: linear hexahedra lock in bending, this one
//!    represents it), one factor or hierarchy for all the loads of a resolution: a sparse
//!    Cholesky factor of the free block when it fits [`JudgeOptions::direct_max_factor`]
//!    (thin walls and struts factor with little fill, and there the geometric multigrid,
//!    which coarsens the walls it should resolve, needs hundreds of PCG iterations), else
//!    the multigrid PCG;
//! 4. reports each quantity (the largest displacement, its mean over the loads, the
//!    compliance, the largest von Mises stress off the supports and loads, per material) at
//!    both resolutions, with their relative change and a Richardson estimate of the fine
//!    answer's error.
//!
//! Limits: the stress is the element-centre stress (it under-reads a surface's by up to half
//! an element's gradient, and a re-entrant corner's, the voxels' staircase included, does not
//! converge at all: its convergence figure says so; [`JudgeOptions::average_mm`] reads the
//! mean over a fixed ball instead, which does, at the price of naming a length); the solid
//! is voxelised at element centres (its faces are staircases at h); loads on the boundary
//! faces or nodes of the voxel solid, so a load concentrated on a few nodes is a singularity
//! whose displacement grows as h shrinks (spread it: a patch, a load case's region). The 2h
//! check of a wall resolved by exactly 2 elements at h is at one element across (its change
//! is large and says so): a converged figure needs the wall 4 elements across at h, whose
//! factor a 60 mm part's shell (about 5·10⁸ values at 0.4 mm) does not fit at 0.2 mm on a
//! desktop.

use crate::eigen::{project_out, rigid_basis};
use crate::hex8::Element;
use crate::loadcase::{LoadCase, LoadCaseError};
use crate::solver::SolveOptions;
use crate::voxel::{FemError, Material, Prepared, VoxelModel};
use rayon::prelude::*;
use serde::Serialize;

/// How the judge resolves a solid.
#[derive(Clone, Debug, PartialEq)]
pub struct JudgeOptions {
    /// Elements across the thinnest wall at the fine resolution. Default value: 4, so the
    /// check at 2h still has 2 across and its voxels keep the wall's faces. Measured
    /// on a 40 × 4 × 4 mm cantilever against Timoshenko's tip deflection (`cargo run
    /// --release -p fem --example locking`): the incompatible-mode element is 1.2 % soft at
    /// 1 element across, 0.8 % at 3 (the rest is the 3-D clamp); the trilinear one is 35 %
    /// stiff at 1, 6.5 % at 3, 2.1 % at 6. Displacements need 1–2 across with this element;
    /// the stress at element centres reads (n − 1)/n of a bending surface's, so 3 for
    /// stresses, and the wall's staircase at h is the other limit.
    pub elements_across: f64,
    /// The most elements (solid or void, of the fine grid's box) a resolution may have; a
    /// finer h that would need more is coarsened to it and the verdict says the walls are
    /// not resolved. Default value: 1 500 000.
    pub max_elements: usize,
    /// Which ridge thickness counts as the thinnest wall: this quantile of the medial
    /// voxels' thicknesses. Default value: 0.05.
    pub wall_quantile: f64,
    /// The wall thickness, mm, when the caller knows it (a designed shell); `None`: measured.
    pub wall_mm: Option<f64>,
    /// The voxel edge, mm, when the caller sets it (e.g. a test of an unresolved case);
    /// `None`: picked from the wall.
    pub h_mm: Option<f64>,
    /// The element (default: incompatible modes).
    pub element: Element,
    /// The PCG of every solve (default: relative residual 1e-8).
    pub solve: SolveOptions,
    /// Solve by a sparse Cholesky factor instead of PCG when it holds at most this many
    /// values (8 bytes each; default 4·10⁸, 3.2 GB): thin walls factor with little fill and are where
    /// multigrid is slow ([`Prepared::direct`]). 0: always PCG.
    pub direct_max_factor: usize,
    /// Keep the first load's displacement at the fine resolution ([`Resolution::field`]), for
    /// a picture. Default value: false.
    pub keep_field: bool,
    /// Read each element's stress as its mean over the ball of this radius, mm, around the
    /// element's centre, over the part of the ball in the element's own material (each
    /// element weighted by its volume inside the ball), and leave out of the maxima the
    /// elements whose ball reaches one that touches a support or load (the volume method of
    /// the theory of critical distances). The largest element-centre stress of a voxel solid sits at a staircase's
    /// re-entrant corner or beside a support's edge and grows without bound as h halves; its
    /// mean over a fixed ball converges. `None` (default): element-centre stresses, the
    /// elements touching a support or load left out.
    pub average_mm: Option<f64>,
    /// Keep the fine resolution's element stresses and the first load's displacement
    /// ([`Resolution::stress`], [`Resolution::displacement`]), for a method that steers by
    /// where the stress is (the tpms rounds) and starts its next judge from this one's
    /// answer. Default value: false.
    pub keep_stress: bool,
    /// PCG's first guess at the fine resolution: a previous judge's
    /// [`Resolution::displacement`] of a solid of the same box at the same h (an
    /// optimisation's last round; only the materials changed). The same stopping rule, so the
    /// same accuracy; a guess of another length is not used. Default value: none.
    pub guess: Option<std::sync::Arc<Vec<f64>>>,
    /// Polled before each solve: [`JudgeError::Cancelled`]. Default value: never.
    pub cancel: geom::process::Cancel,
}

impl Default for JudgeOptions {
    fn default() -> Self {
        JudgeOptions {
            elements_across: 4.0,
            max_elements: 1_500_000,
            wall_quantile: 0.05,
            wall_mm: None,
            h_mm: None,
            element: Element::Incompatible,
            solve: SolveOptions {
                tol: 1e-8,
                ..Default::default()
            },
            direct_max_factor: 400_000_000,
            keep_field: false,
            average_mm: None,
            keep_stress: false,
            guess: None,
            cancel: Default::default(),
        }
    }
}

/// The printed solid: its box and which material (0 = void, m ≥ 1 = `materials[m − 1]`)
/// each point is, in mm.
pub struct Solid<'a> {
    /// The box the solid lies in, mm: (min, max).
    pub bounds: ([f64; 3], [f64; 3]),
    /// The material at a point.
    pub material_at: &'a (dyn Fn([f64; 3]) -> u8 + Sync),
    /// The material table.
    pub materials: Vec<Material>,
    /// Its voxels at one resolution, when the caller has them (a rank-matched set, or a
    /// field too slow to sample twice): used instead of `material_at` at that h.
    pub voxels: Option<Voxels<'a>>,
}

/// A box, mm: (min, max).
pub type Bounds = ([f64; 3], [f64; 3]);

/// The box of a part and its printed material inside it: `field` < 0 within the part of
/// `surface` is material 1, the rest void. What a method hands the judge for its printed
/// solid (`Solid { bounds, material_at: &material, .. }`).
pub fn printed_in_part<'a>(
    surface: &'a geom::bvh::MeshBvh,
    field: &'a dyn geom::field::Field,
) -> (Bounds, impl Fn([f64; 3]) -> u8 + Sync + 'a) {
    let b = surface.mesh().bounds();
    let bounds = (b.min.as_dvec3().to_array(), b.max.as_dvec3().to_array());
    let material = move |p: [f64; 3]| {
        let q = geom::glam::Vec3::new(p[0] as f32, p[1] as f32, p[2] as f32);
        (surface.inside(q) && field.eval(q) < 0.0) as u8
    };
    (bounds, material)
}

/// A solid's voxels on the judge's grid at edge `h` ([`grid_of`]'s layout, x fastest).
#[derive(Clone, Copy)]
pub struct Voxels<'a> {
    /// The voxel edge, mm.
    pub h: f64,
    /// Per element: 0 void, m ≥ 1 material m.
    pub material: &'a [u8],
}

/// What the solid carries.
pub enum Loading<'a> {
    /// The supports and loads of a load case (one right-hand side; its regions are applied
    /// at each resolution, its materials replace the solid's table when it has some).
    Case(&'a LoadCase),
    /// A free body under equilibrated loads (unknown-load evaluations): each load is one
    /// force per point, acting on a patch, the solid's surface nodes within `radius_mm` of
    /// its point (the nearest surface node at least). The load is equilibrated at the
    /// patches' centroids (zero net force and moment) and scaled to `scale_n` N (its
    /// Euclidean norm over the points, as the frame's loads are), then each patch's force is
    /// shared equally by its nodes, so the load is the same whatever h. The body is held
    /// 3-2-1 (no reaction under an equilibrated load) and the rigid motion is removed from
    /// the displacement.
    Patches {
        /// Where the forces act, mm.
        points: &'a [[f64; 3]],
        /// Per load: one force per point, N (rescaled, see above).
        forces: &'a [Vec<[f64; 3]>],
        /// The patch radius, mm.
        radius_mm: f64,
        /// The norm of each load once equilibrated, N.
        scale_n: f64,
    },
}

/// One resolution's answers.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Resolution {
    /// The voxel edge, mm.
    pub h_mm: f64,
    /// Solid elements.
    pub elements: usize,
    /// The materials (1-based) that have solid elements but none off the supports and loads:
    /// their largest stress reads 0 there, which is not a measurement.
    pub unmeasured: Vec<u8>,
    /// The solid's volume in this voxel model, mm³.
    pub volume_mm3: f64,
    /// Per load: the largest nodal displacement, mm.
    pub max_displacement_mm: Vec<f64>,
    /// Per load: the compliance fᵀu, N·mm (the work of the load; for a free body's
    /// equilibrated load the rigid motion does none).
    pub compliance_nmm: Vec<f64>,
    /// Per load, per material: the largest element-centre von Mises stress (with
    /// [`JudgeOptions::average_mm`], its ball mean) of the elements off the supports and loads
    /// ([`ElementStress::at_bc`]), MPa.
    pub max_von_mises_mpa: Vec<Vec<f64>>,
    /// Seconds of this resolution (voxels, operator, hierarchy, every solve).
    pub seconds: f64,
    /// PCG iterations, summed over the loads (one a load when solved directly).
    pub iterations: usize,
    /// Whether the solves were direct (a sparse Cholesky factor, [`Prepared::direct`]).
    pub direct: bool,
    /// Solid elements emptied as not face-connected to a support (a load case) or to the
    /// largest piece (a free body), mm³.
    pub dropped_mm3: f64,
    /// The first load's displacement magnitude per node, with [`JudgeOptions::keep_field`]
    /// at the fine resolution.
    #[serde(skip)]
    pub field: Option<NodalField>,
    /// With [`JudgeOptions::keep_stress`] at the fine resolution: each element's von Mises
    /// stress, the largest over the loads.
    #[serde(skip)]
    pub stress: Option<ElementStress>,
    /// With [`JudgeOptions::keep_stress`] at the fine resolution: the first load's
    /// displacement per DOF of the grid (the next judge's [`JudgeOptions::guess`]).
    #[serde(skip)]
    pub displacement: Option<std::sync::Arc<Vec<f64>>>,
}

/// Element stresses of a resolution, on [`grid_of`]'s layout (x fastest).
#[derive(Clone, Debug, PartialEq)]
pub struct ElementStress {
    /// The first element's corner, mm (element (i, j, k)'s centre is origin + h·(i + ½, …)).
    pub origin: [f64; 3],
    /// The element edge, mm.
    pub h: f64,
    /// Elements per axis.
    pub dims: [usize; 3],
    /// Per element: 0 void, m ≥ 1 material m (after the pieces no support holds are dropped).
    pub material: Vec<u8>,
    /// Per element: the element-centre von Mises stress (with [`JudgeOptions::average_mm`],
    /// its ball mean), MPa, the largest over the loads; 0 on void.
    pub von_mises: Vec<f32>,
    /// Per element: whether it touches a held or loaded node (gravity aside), or with
    /// [`JudgeOptions::average_mm`] its ball reaches one that does (its stress is a voxel
    /// FEM's singularity there, not the part's).
    pub at_bc: Vec<bool>,
}

/// A scalar per grid node (a displacement's magnitude, mm).
#[derive(Clone, Debug, PartialEq)]
pub struct NodalField {
    /// Node (0, 0, 0), mm.
    pub origin: [f64; 3],
    /// Node spacing, mm.
    pub h: f64,
    /// Nodes per axis.
    pub nodes: [usize; 3],
    /// Per node (x fastest).
    pub values: Vec<f32>,
}

impl NodalField {
    /// The largest value of the 8 nodes around `p` (0 outside the grid): on a solid's surface
    /// it reads the solid's nodes, not the zeros of the void beside them.
    pub fn at(&self, p: [f64; 3]) -> f32 {
        let [nx, ny, nz] = self.nodes;
        let c: [f64; 3] = std::array::from_fn(|a| (p[a] - self.origin[a]) / self.h);
        let within = |a: usize| (0.0..=(self.nodes[a] - 1) as f64).contains(&c[a]);
        if !(0..3).all(within) {
            return 0.0;
        }
        let i: [usize; 3] = std::array::from_fn(|a| c[a].floor() as usize);
        let mut best = 0.0f32;
        for corner in 0..8 {
            let q = [
                (i[0] + (corner & 1)).min(nx - 1),
                (i[1] + ((corner >> 1) & 1)).min(ny - 1),
                (i[2] + (corner >> 2)).min(nz - 1),
            ];
            best = best.max(self.values[(q[2] * ny + q[1]) * nx + q[0]]);
        }
        best
    }
}

/// A quantity at the two resolutions.
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct Convergence {
    /// At the fine resolution h: the judge's answer.
    pub fine: f64,
    /// At 2h (NaN, null in JSON, when there is no answer at 2h).
    pub coarse: f64,
    /// |fine − coarse| / |fine| (infinite, null in JSON, without a coarse answer): the
    /// Richardson estimate of the fine answer's relative error for first-order convergence
    /// (the slowest this element shows), and half that of the coarse answer's.
    pub change: f64,
}

impl Convergence {
    fn of(fine: f64, coarse: f64) -> Convergence {
        let change = if coarse.is_nan() {
            f64::INFINITY
        } else if fine != 0.0 {
            ((fine - coarse) / fine).abs()
        } else if coarse == 0.0 {
            0.0
        } else {
            f64::INFINITY
        };
        Convergence {
            fine,
            coarse,
            change,
        }
    }
}

/// The judge's verdict on a solid.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Verdict {
    /// The resolution and whether it resolves the wall.
    pub pick: Pick,
    /// Why the wall is not resolved, or why there is no answer at 2h; none when neither.
    pub note: Option<String>,
    /// The answers at h.
    pub fine: Resolution,
    /// The answers at 2h (none when the solid does not voxelise or hold there: the note
    /// says why).
    pub coarse: Option<Resolution>,
    /// The largest displacement over the loads, mm.
    pub max_displacement: Convergence,
    /// The mean over the loads of each load's largest displacement, mm.
    pub mean_displacement: Convergence,
    /// The largest compliance fᵀu over the loads, N·mm.
    pub compliance: Convergence,
    /// Per material, the largest von Mises stress off the supports and loads over the loads,
    /// MPa.
    pub max_von_mises: Vec<Convergence>,
}

/// Why the judge could not give a verdict.
#[derive(Debug, thiserror::Error)]
pub enum JudgeError {
    /// The box is empty or not finite, or a wall or voxel size is not positive.
    #[error("the judge's input: {0}")]
    Input(String),
    /// No solid voxel at a resolution.
    #[error("the solid has no voxel at h = {h_mm} mm")]
    Empty {
        /// The voxel edge, mm.
        h_mm: f64,
    },
    /// The load case.
    #[error(transparent)]
    LoadCase(#[from] LoadCaseError),
    /// Its cancel was asked.
    #[error("cancelled")]
    Cancelled,
    /// A solve.
    #[error("at h = {h_mm} mm: {source}")]
    Fem {
        /// The voxel edge, mm.
        h_mm: f64,
        /// Why.
        source: FemError,
    },
}

/// The resolution the judge picks for a solid: the voxel edge, the wall it resolves, and
/// whether it resolves it.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Pick {
    /// The fine voxel edge h, mm.
    pub h_mm: f64,
    /// The thinnest wall, mm.
    pub wall_mm: f64,
    /// Whether it was measured (else given).
    pub wall_measured: bool,
    /// Elements across it at h.
    pub elements_across: f64,
    /// Whether h has [`JudgeOptions::elements_across`] across it.
    pub resolved: bool,
    /// Why not, when not.
    pub note: Option<String>,
}

/// The fine voxel edge for `solid` (see the module docs): from the given or measured wall,
/// capped by the element budget.
pub fn pick(solid: &Solid, o: &JudgeOptions) -> Result<Pick, JudgeError> {
    let (lo, hi) = solid.bounds;
    let size: [f64; 3] = std::array::from_fn(|a| hi[a] - lo[a]);
    if size.iter().any(|s| !s.is_finite() || *s <= 0.0) {
        return Err(JudgeError::Input(format!(
            "the box {lo:?}–{hi:?} mm is empty"
        )));
    }
    if !(o.elements_across > 0.0 && o.elements_across.is_finite()) || o.max_elements < 8 {
        return Err(JudgeError::Input(
            "elements_across must be positive and max_elements at least 8".into(),
        ));
    }
    if let Some(r) = o.average_mm.filter(|r| !(r.is_finite() && *r > 0.0)) {
        return Err(JudgeError::Input(format!(
            "an averaging radius of {r} mm (it must be positive)"
        )));
    }
    let box_elements = |h: f64| -> f64 { size.iter().map(|s| (s / h).ceil() + 2.0).product() };
    // The finest h the budget affords.
    let h_budget = {
        let mut h = (size.iter().product::<f64>() / o.max_elements as f64).cbrt();
        while box_elements(h) > o.max_elements as f64 {
            h *= 1.02;
        }
        h
    };
    let (wall, measured) = match o.wall_mm {
        Some(w) if w > 0.0 && w.is_finite() => (w, false),
        Some(w) => return Err(JudgeError::Input(format!("a wall of {w} mm"))),
        None => (
            thinnest_wall(solid, h_budget, o.wall_quantile, &o.cancel)?,
            true,
        ),
    };
    let want = wall / o.elements_across;
    let h = match o.h_mm {
        Some(h) if h > 0.0 && h.is_finite() => h,
        Some(h) => return Err(JudgeError::Input(format!("a voxel edge of {h} mm"))),
        None => want.max(h_budget),
    };
    let across = wall / h;
    let resolved = across >= o.elements_across * (1.0 - 1e-9);
    let note = (!resolved).then(|| {
        format!(
            "the thinnest wall ({wall:.3} mm) is {across:.2} elements across at h = {h:.3} mm, \
             fewer than the {} it needs{}",
            o.elements_across,
            if o.h_mm.is_none() {
                format!(" (the budget of {} elements caps h)", o.max_elements)
            } else {
                String::new()
            }
        )
    });
    Ok(Pick {
        h_mm: h,
        wall_mm: wall,
        wall_measured: measured,
        elements_across: across,
        resolved,
        note,
    })
}

/// The voxel grid of a box at edge `h`: the origin of its first element and its dims (one
/// voxel of margin each side). Element (i, j, k)'s centre is origin + h·(i + ½, …).
pub fn grid_of(bounds: ([f64; 3], [f64; 3]), h: f64) -> ([f64; 3], [usize; 3]) {
    let (lo, hi) = bounds;
    (
        std::array::from_fn(|a| lo[a] - h),
        std::array::from_fn(|a| ((hi[a] - lo[a]) / h).ceil() as usize + 2),
    )
}

/// Judges `solid` under `loading`.
pub fn judge(solid: &Solid, loading: &Loading, o: &JudgeOptions) -> Result<Verdict, JudgeError> {
    let pick = pick(solid, o)?;
    let h = pick.h_mm;
    let fine = resolution(solid, loading, h, o, true)?;
    // A wall under 2h may vanish or come apart at 2h: then there is no convergence figure,
    // and the verdict says why.
    let (coarse, coarse_note) = match resolution(solid, loading, 2.0 * h, o, false) {
        Ok(r) => (Some(r), None),
        Err(JudgeError::Cancelled) => return Err(JudgeError::Cancelled),
        Err(e) => (
            None,
            Some(format!("no answer at 2h = {:.3} mm: {e}", 2.0 * h)),
        ),
    };
    let mean = |r: &Resolution| {
        r.max_displacement_mm.iter().sum::<f64>() / r.max_displacement_mm.len().max(1) as f64
    };
    let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
    let stress = |r: &Resolution, m: usize| {
        r.max_von_mises_mpa
            .iter()
            .map(|l| l.get(m).copied().unwrap_or(0.0))
            .fold(0.0, f64::max)
    };
    let materials = fine.max_von_mises_mpa.first().map_or(0, Vec::len);
    let both = |q: &dyn Fn(&Resolution) -> f64| {
        Convergence::of(q(&fine), coarse.as_ref().map_or(f64::NAN, q))
    };
    // A ball smaller than the element reads little more than the element's own stress.
    let ball_note = o.average_mm.filter(|&r| r < h).map(|r| {
        format!("the averaging radius {r} mm is below h = {h:.3} mm: the stress is read nearly at element centres, where a re-entrant edge's does not converge")
    });
    let unmeasured_note = (!fine.unmeasured.is_empty()).then(|| {
        format!(
            "material(s) {:?} have no element off the supports and loads: their stress reads 0, unmeasured",
            fine.unmeasured
        )
    });
    let note = [pick.note.clone(), coarse_note, ball_note, unmeasured_note]
        .into_iter()
        .flatten()
        .reduce(|a, b| format!("{a}; {b}"));
    Ok(Verdict {
        pick,
        note,
        max_displacement: both(&|r| max(&r.max_displacement_mm)),
        mean_displacement: both(&mean),
        compliance: both(&|r| max(&r.compliance_nmm)),
        max_von_mises: (0..materials).map(|m| both(&|r| stress(r, m))).collect(),
        fine,
        coarse,
    })
}

/// The voxel model of `solid` at edge `h`: element centres sampled, one voxel of margin.
pub fn voxelize(solid: &Solid, h: f64, element: Element) -> Result<VoxelModel, JudgeError> {
    voxelize_polled(solid, h, element, &Default::default())
}

/// [`voxelize`], polling `cancel` at each layer of elements: a printed solid's field (a
/// frame's beams, a lattice's cells) at 10⁶ element centres takes seconds to sample.
fn voxelize_polled(
    solid: &Solid,
    h: f64,
    element: Element,
    cancel: &geom::process::Cancel,
) -> Result<VoxelModel, JudgeError> {
    let (origin, dims) = grid_of(solid.bounds, h);
    let mut m = VoxelModel::solid(
        dims,
        h,
        solid.materials.first().cloned().unwrap_or(Material::pla()),
    );
    m.materials = solid.materials.clone();
    m.origin = origin;
    m.element = element;
    let [nx, ny, _] = dims;
    m.material = match solid.voxels {
        Some(v) if v.h == h && v.material.len() == m.material.len() => v.material.to_vec(),
        _ => {
            let layers: Option<Vec<Vec<u8>>> = (0..dims[2])
                .into_par_iter()
                .map(|k| {
                    if cancel.requested() {
                        return None;
                    }
                    let at = |i: usize, j: usize| {
                        (solid.material_at)([
                            origin[0] + h * (i as f64 + 0.5),
                            origin[1] + h * (j as f64 + 0.5),
                            origin[2] + h * (k as f64 + 0.5),
                        ])
                    };
                    Some((0..nx * ny).map(|e| at(e % nx, e / nx)).collect())
                })
                .collect();
            layers.ok_or(JudgeError::Cancelled)?.concat()
        }
    };
    if m.material.iter().all(|&v| v == 0) {
        return Err(JudgeError::Empty { h_mm: h });
    }
    Ok(m)
}

/// The thinnest wall of `solid`, mm, on a probe grid of edge `h` (see the module docs).
fn thinnest_wall(
    solid: &Solid,
    h: f64,
    quantile: f64,
    cancel: &geom::process::Cancel,
) -> Result<f64, JudgeError> {
    let m = voxelize_polled(solid, h, Element::Trilinear, cancel)?;
    let occupied: Vec<bool> = m.material.iter().map(|&v| v != 0).collect();
    let d2 = distance_to_void(&occupied, m.dims);
    let [nx, ny, nz] = m.dims;
    let at = |i: usize, j: usize, k: usize| d2[(k * ny + j) * nx + i];
    // Ridge voxels: no neighbour of the 26 farther from the void (the medial surface of a
    // wall, the axis of a strut; a corner's diagonal is not, its neighbour inward is farther).
    let ridge_of = |v: usize| -> Option<f64> {
        let (i, j, k) = (v % nx, v / nx % ny, v / (nx * ny));
        let d = d2[v];
        if d == 0 || i == 0 || j == 0 || k == 0 || i + 1 == nx || j + 1 == ny || k + 1 == nz {
            return None;
        }
        for n in 0..27 {
            let (di, dj, dk) = (n % 3, n / 3 % 3, n / 9);
            if at(i + di - 1, j + dj - 1, k + dk - 1) > d {
                return None;
            }
        }
        // Distance to the nearest void centre, less half a voxel to the surface, twice.
        Some((2.0 * (d as f64).sqrt() - 1.0) * h)
    };
    let mut ridge: Vec<f64> = (0..d2.len()).into_par_iter().filter_map(ridge_of).collect();
    ridge.sort_by(f64::total_cmp);
    let q = quantile.clamp(0.0, 1.0);
    // No ridge inside the margin (a solid that fills its box to the grid's edge): one voxel.
    Ok(ridge
        .get((ridge.len().saturating_sub(1) as f64 * q).round() as usize)
        .map_or(h, |&t| t.max(h)))
}

/// Per voxel, the squared distance (in voxels) from its centre to the nearest void voxel's
/// (the grid's outside counts as void): Felzenszwalb and Huttenlocher's exact separable
/// transform, one lower envelope of parabolas per row.
pub fn distance_to_void(occupied: &[bool], dims: [usize; 3]) -> Vec<u64> {
    let [nx, ny, nz] = dims;
    let far = (nx + ny + nz + 2).pow(2) as u64;
    let mut d: Vec<u64> = occupied.iter().map(|&o| if o { far } else { 0 }).collect();
    let strides = [1, nx, nx * ny];
    for axis in 0..3 {
        let n = dims[axis];
        let lines: Vec<usize> = (0..nx * ny * nz)
            .filter(|&v| (v / strides[axis]) % n == 0)
            .collect();
        let s = strides[axis];
        let out: Vec<Vec<u64>> = lines
            .par_iter()
            .map(|&start| {
                // The line, with a void sample just outside each end.
                let f: Vec<u64> = std::iter::once(0)
                    .chain((0..n).map(|t| d[start + t * s]))
                    .chain(std::iter::once(0))
                    .collect();
                let r = envelope(&f);
                r[1..=n].to_vec()
            })
            .collect();
        for (&start, row) in lines.iter().zip(out) {
            for (t, v) in row.into_iter().enumerate() {
                d[start + t * s] = v;
            }
        }
    }
    d
}

/// min over q of (p − q)² + f(q), for every p (the 1-D squared distance transform).
fn envelope(f: &[u64]) -> Vec<u64> {
    let n = f.len();
    let fi = |q: usize| f[q] as f64;
    let (mut v, mut z) = (vec![0usize; n], vec![0.0f64; n + 1]);
    let mut k = 0;
    z[0] = f64::NEG_INFINITY;
    z[1] = f64::INFINITY;
    for q in 1..n {
        loop {
            let p = v[k];
            let s = ((fi(q) + (q * q) as f64) - (fi(p) + (p * p) as f64)) / (2.0 * (q - p) as f64);
            if s <= z[k] && k > 0 {
                k -= 1;
                continue;
            }
            if s <= z[k] {
                // k == 0: q replaces the only parabola.
                v[0] = q;
                z[1] = f64::INFINITY;
                break;
            }
            k += 1;
            v[k] = q;
            z[k] = s;
            z[k + 1] = f64::INFINITY;
            break;
        }
    }
    let mut out = vec![0u64; n];
    let mut k = 0;
    for (p, o) in out.iter_mut().enumerate() {
        while z[k + 1] < p as f64 {
            k += 1;
        }
        let q = v[k];
        *o = (p as i64 - q as i64).pow(2) as u64 + f[q];
    }
    out
}

/// Which grid nodes a solid element touches.
fn used_nodes(m: &VoxelModel) -> Vec<bool> {
    let [ex, ey, ez] = m.dims;
    let mut used = vec![false; m.nodes().iter().product()];
    for k in 0..ez {
        for j in 0..ey {
            for i in 0..ex {
                if m.material[m.element(i, j, k)] != 0 {
                    for c in 0..8 {
                        used[m.node(i + (c & 1), j + ((c >> 1) & 1), k + (c >> 2))] = true;
                    }
                }
            }
        }
    }
    used
}

/// The nodes on the solid's surface: used nodes with a void (or outside) element around.
fn surface_nodes(m: &VoxelModel, used: &[bool]) -> Vec<usize> {
    let [ex, ey, ez] = m.dims;
    (0..used.len())
        .filter(|&n| {
            used[n] && {
                let [i, j, k] = m.node_ijk(n);
                (0..8).any(|c| {
                    let (di, dj, dk) = (c & 1, (c >> 1) & 1, c >> 2);
                    i < di
                        || j < dj
                        || k < dk
                        || i - di >= ex
                        || j - dj >= ey
                        || k - dk >= ez
                        || m.material[m.element(i - di, j - dj, k - dk)] == 0
                })
            }
        })
        .collect()
}

/// The six held DOFs (node, axis) of a 3-2-1 support on three far-apart nodes of `nodes`:
/// all of a, two of b (the farthest from a), one of c (the farthest from line ab), chosen
/// so that no rigid motion survives. `None` when they are on one line.
fn three_two_one(m: &VoxelModel, nodes: &[usize]) -> Option<[(usize, usize); 6]> {
    let p = |n: usize| m.node_position(n);
    let sub = |x: [f64; 3], y: [f64; 3]| -> [f64; 3] { std::array::from_fn(|i| x[i] - y[i]) };
    let dot = |x: [f64; 3], y: [f64; 3]| (0..3).map(|i| x[i] * y[i]).sum::<f64>();
    let a = nodes[0];
    let b = *nodes.iter().max_by(|&&x, &&y| {
        let (dx, dy) = (sub(p(x), p(a)), sub(p(y), p(a)));
        dot(dx, dx).total_cmp(&dot(dy, dy)).then(y.cmp(&x))
    })?;
    let ab = sub(p(b), p(a));
    let off = |x: usize| {
        let r = sub(p(x), p(a));
        let t = dot(r, ab) / dot(ab, ab);
        let q: [f64; 3] = std::array::from_fn(|i| r[i] - t * ab[i]);
        dot(q, q)
    };
    let c = *nodes
        .iter()
        .max_by(|&&x, &&y| off(x).total_cmp(&off(y)).then(y.cmp(&x)))?;
    if off(c) < 1e-12 * dot(ab, ab) {
        return None;
    }
    let (rb, rc) = (ab, sub(p(c), p(a)));
    // Component i of ω × r, as a row over ω.
    let row = |r: [f64; 3], i: usize| {
        let (j, k) = ((i + 1) % 3, (i + 2) % 3);
        let mut w = [0.0; 3];
        w[j] = r[k];
        w[k] = -r[j];
        w
    };
    let det = |q: [[f64; 3]; 3]| {
        q[0][0] * (q[1][1] * q[2][2] - q[1][2] * q[2][1])
            - q[0][1] * (q[1][0] * q[2][2] - q[1][2] * q[2][0])
            + q[0][2] * (q[1][0] * q[2][1] - q[1][1] * q[2][0])
    };
    let mut best = (0.0, 0, 1, 0);
    for (i1, i2) in [(0, 1), (0, 2), (1, 2)] {
        for j in 0..3 {
            let d = det([row(rb, i1), row(rb, i2), row(rc, j)]).abs();
            if d > best.0 {
                best = (d, i1, i2, j);
            }
        }
    }
    let (_, i1, i2, j) = best;
    Some([(a, 0), (a, 1), (a, 2), (b, i1), (b, i2), (c, j)])
}

/// A free body's used nodes and the orthonormal rigid motions of their DOFs.
type FreeBody = (Vec<usize>, Vec<Vec<f64>>);

/// The answers of one resolution.
fn resolution(
    solid: &Solid,
    loading: &Loading,
    h: f64,
    o: &JudgeOptions,
    fine: bool,
) -> Result<Resolution, JudgeError> {
    let (keep_field, keep_stress) = (fine && o.keep_field, fine && o.keep_stress);
    let t = std::time::Instant::now();
    let mut m = voxelize_polled(solid, h, o.element, &o.cancel)?;
    let fem = |source| match source {
        FemError::Cancelled => JudgeError::Cancelled,
        source => JudgeError::Fem { h_mm: h, source },
    };
    let dropped = match loading {
        Loading::Case(case) => {
            case.apply(&mut m)?;
            let dropped = m.drop_unheld();
            // A load whose region reached a dropped piece (a wall thinner than h that came
            // apart) is applied again to what is left: the part that exists carries it.
            if dropped > 0 {
                m.force.fill(0.0);
                m.fixed.fill(false);
                m.prescribed.fill(0.0);
                case.apply(&mut m)?;
            }
            dropped
        }
        Loading::Patches { .. } => m.keep_largest_piece(),
    };
    let used = used_nodes(&m);
    // Per load: the force vector; and the rigid basis of the used nodes when free-floating.
    let (forces, free_body): (Vec<Vec<f64>>, Option<FreeBody>) = match loading {
        Loading::Case(_) => (vec![m.force.clone()], None),
        Loading::Patches {
            points,
            forces,
            radius_mm,
            scale_n,
        } => {
            let surface = surface_nodes(&m, &used);
            if surface.len() < 3 {
                return Err(JudgeError::Empty { h_mm: h });
            }
            let patches = patches(&m, &surface, points, *radius_mm);
            // Equilibrated and scaled at the patches' centroids, then spread with shares
            // that sum to one: zero net force and moment on the nodes, and the same load
            // whatever the patches' node counts (so whatever h and whichever solid).
            let centroids: Vec<[f64; 3]> = patches
                .iter()
                .map(|patch| {
                    let w = 1.0 / patch.len() as f64;
                    patch.iter().fold([0.0; 3], |c, &n| {
                        let p = m.node_position(n);
                        std::array::from_fn(|a| c[a] + w * p[a])
                    })
                })
                .collect();
            let basis = rigid_basis(&centroids, false);
            let n_dofs = 3 * used.len();
            let f: Vec<Vec<f64>> = forces
                .par_iter()
                .map(|load| {
                    let mut flat: Vec<f64> = load.iter().flatten().copied().collect();
                    project_out(&mut flat, &basis);
                    let norm = flat.iter().map(|x| x * x).sum::<f64>().sqrt();
                    let s = if norm > 0.0 { scale_n / norm } else { 0.0 };
                    let mut out = vec![0.0; n_dofs];
                    for (p, patch) in patches.iter().enumerate() {
                        let share = s / patch.len() as f64;
                        for &n in patch {
                            for a in 0..3 {
                                out[3 * n + a] += share * flat[3 * p + a];
                            }
                        }
                    }
                    out
                })
                .collect();
            let nodes: Vec<usize> = (0..used.len()).filter(|&n| used[n]).collect();
            let held = three_two_one(&m, &nodes).ok_or(JudgeError::Empty { h_mm: h })?;
            for (n, axis) in held {
                let mut mask = [false; 3];
                mask[axis] = true;
                m.fix(n, mask, [0.0; 3]);
            }
            let positions: Vec<[f64; 3]> = nodes.iter().map(|&n| m.node_position(n)).collect();
            let basis = rigid_basis(&positions, false);
            (f, Some((nodes, basis)))
        }
    };
    // Its solves poll the judge's cancel.
    let solve = SolveOptions {
        cancel: o.cancel.clone(),
        ..o.solve.clone()
    };
    let prepared = if o.direct_max_factor > 0 {
        Prepared::direct(&m, &solve, o.direct_max_factor)
    } else {
        Prepared::new(&m, &solve)
    }
    .map_err(fem)?;
    // Elements off the supports and loads: none of their nodes held or loaded (gravity,
    // which loads every node, aside).
    let loaded: Vec<bool> = match loading {
        Loading::Case(case) => case.singular_nodes(&m),
        Loading::Patches { .. } => (0..used.len())
            .map(|n| {
                m.fixed[3 * n..3 * n + 3].iter().any(|&f| f)
                    || forces
                        .iter()
                        .any(|f| f[3 * n..3 * n + 3].iter().any(|&x| x != 0.0))
            })
            .collect(),
    };
    let touches = m.elements_touching(&loaded);
    // With an averaging radius, an element is at the supports and loads when one that
    // touches them lies within it (so no average reaches their singular edges: the band left
    // out is about r + h wide).
    let ball = o.average_mm.map(|r| ball_offsets(h, r));
    let at_bc: Vec<bool> = match &ball {
        None => touches,
        Some(ball) => (0..m.material.len())
            .into_par_iter()
            .map(|e| m.material[e] != 0 && ball.around(e, m.dims).any(|(f, _)| touches[f]))
            .collect(),
    };
    let off: Vec<usize> = (0..m.material.len())
        .filter(|&e| m.material[e] != 0 && !at_bc[e])
        .collect();
    let n_materials = m.materials.len();
    let unmeasured: Vec<u8> = (1..=n_materials as u8)
        .filter(|&mat| m.material.contains(&mat) && !off.iter().any(|&e| m.material[e] == mat))
        .collect();
    let (mut max_u, mut max_vm, mut iterations) = (Vec::new(), Vec::new(), 0);
    let mut compliance = Vec::new();
    let (mut field, mut displacement) = (None, None);
    let mut element_vm = vec![0.0f32; if keep_stress { m.material.len() } else { 0 }];
    for (load, f) in forces.iter().enumerate() {
        if o.cancel.requested() {
            return Err(JudgeError::Cancelled);
        }
        let guess = o
            .guess
            .as_deref()
            .filter(|g| fine && load == 0 && g.len() == f.len());
        let mut sol = prepared.solve(f, guess.map(Vec::as_slice)).map_err(fem)?;
        iterations += sol.stats.iterations;
        compliance.push(sol.compliance);
        if let Some((nodes, basis)) = &free_body {
            let mut d: Vec<f64> = nodes
                .iter()
                .flat_map(|&n| [sol.u[3 * n], sol.u[3 * n + 1], sol.u[3 * n + 2]])
                .collect();
            project_out(&mut d, basis);
            for (i, &n) in nodes.iter().enumerate() {
                sol.u[3 * n..3 * n + 3].copy_from_slice(&d[3 * i..3 * i + 3]);
            }
        }
        let magnitude: Vec<f64> = (0..used.len())
            .map(|n| {
                let u = &sol.u[3 * n..3 * n + 3];
                if used[n] {
                    (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt()
                } else {
                    0.0
                }
            })
            .collect();
        max_u.push(magnitude.iter().copied().fold(0.0, f64::max));
        if keep_field && field.is_none() {
            field = Some(NodalField {
                origin: m.origin,
                h,
                nodes: m.nodes(),
                values: magnitude.iter().map(|&x| x as f32).collect(),
            });
        }
        let mut vm = vec![0.0f64; n_materials];
        if keep_stress || ball.is_some() {
            let mut all: Vec<f64> = (0..m.material.len())
                .into_par_iter()
                .map(|e| {
                    if m.material[e] == 0 {
                        0.0
                    } else {
                        sol.von_mises(&m, e)
                    }
                })
                .collect();
            if let Some(ball) = &ball {
                all = averaged(&all, &m.material, m.dims, ball);
            }
            for &e in &off {
                let s = &mut vm[m.material[e] as usize - 1];
                *s = s.max(all[e]);
            }
            if keep_stress {
                for (s, v) in element_vm.iter_mut().zip(all) {
                    *s = s.max(v as f32);
                }
            }
        } else {
            let per: Vec<(u8, f64)> = off
                .par_iter()
                .map(|&e| (m.material[e], sol.von_mises(&m, e)))
                .collect();
            for (mat, v) in per {
                let s = &mut vm[mat as usize - 1];
                *s = s.max(v);
            }
        }
        max_vm.push(vm);
        if keep_stress && displacement.is_none() {
            displacement = Some(std::sync::Arc::new(std::mem::take(&mut sol.u)));
        }
    }
    let stress = keep_stress.then(|| ElementStress {
        origin: m.origin,
        h,
        dims: m.dims,
        material: m.material.clone(),
        von_mises: element_vm,
        at_bc,
    });
    let elements = m.material.iter().filter(|&&v| v != 0).count();
    Ok(Resolution {
        h_mm: h,
        elements,
        unmeasured,
        volume_mm3: elements as f64 * h.powi(3),
        max_displacement_mm: max_u,
        compliance_nmm: compliance,
        max_von_mises_mpa: max_vm,
        seconds: t.elapsed().as_secs_f64(),
        iterations,
        direct: prepared.is_direct(),
        dropped_mm3: dropped as f64 * h.powi(3),
        field,
        stress,
        displacement,
    })
}

/// The elements a ball around an element's centre reaches, each with the share of its volume
/// inside the ball: a mean over the ball that weights them so reads the same ball whatever h
/// (a ball of radius r ≤ h still reaches the neighbours it overlaps).
struct Ball {
    offsets: Vec<([i64; 3], f64)>,
}

/// The [`Ball`] of radius `r` mm on a grid of edge `h`, its volume shares sampled at 8³ points
/// per element (the element itself always counts, however small the ball).
fn ball_offsets(h: f64, r: f64) -> Ball {
    const S: usize = 8;
    let rr = r / h;
    // An element reaches the ball when its nearest point does: centre distance ≤ r + √3 h/2.
    let q = (rr + 0.5 * 3f64.sqrt()).ceil() as i64;
    let mut offsets = Vec::new();
    for dk in -q..=q {
        for dj in -q..=q {
            for di in -q..=q {
                let d = [di, dj, dk].map(|x| x as f64);
                let mut inside = 0usize;
                for s in 0..S * S * S {
                    let p =
                        [s % S, s / S % S, s / (S * S)].map(|x| (x as f64 + 0.5) / S as f64 - 0.5);
                    let r2: f64 = (0..3).map(|a| (d[a] + p[a]).powi(2)).sum();
                    inside += (r2 <= rr * rr) as usize;
                }
                let share = inside as f64 / (S * S * S) as f64;
                if share > 0.0 || [di, dj, dk] == [0, 0, 0] {
                    offsets.push(([di, dj, dk], share.max(1e-6)));
                }
            }
        }
    }
    Ball { offsets }
}

impl Ball {
    /// The elements of the grid the ball around element `e` reaches, with their shares.
    fn around(&self, e: usize, dims: [usize; 3]) -> impl Iterator<Item = (usize, f64)> + '_ {
        let [nx, ny, nz] = dims.map(|d| d as i64);
        let (i, j, k) = (e as i64 % nx, e as i64 / nx % ny, e as i64 / (nx * ny));
        self.offsets.iter().filter_map(move |&([di, dj, dk], w)| {
            let (a, b, c) = (i + di, j + dj, k + dk);
            (a >= 0 && b >= 0 && c >= 0 && a < nx && b < ny && c < nz)
                .then(|| (((c * ny + b) * nx + a) as usize, w))
        })
    }
}

/// Per element: the mean of `stress` over the part of `ball` in elements of its own material,
/// each weighted by its share (0 on void).
fn averaged(stress: &[f64], material: &[u8], dims: [usize; 3], ball: &Ball) -> Vec<f64> {
    (0..stress.len())
        .into_par_iter()
        .map(|e| {
            let m = material[e];
            if m == 0 {
                return 0.0;
            }
            let (sum, w) = ball
                .around(e, dims)
                .filter(|&(f, _)| material[f] == m)
                .fold((0.0, 0.0), |(s, n), (f, w)| (s + w * stress[f], n + w));
            sum / w
        })
        .collect()
}

/// Each point's patch: the surface nodes within `radius` of it, or the nearest one.
fn patches(m: &VoxelModel, surface: &[usize], points: &[[f64; 3]], radius: f64) -> Vec<Vec<usize>> {
    let pos: Vec<[f64; 3]> = surface.iter().map(|&n| m.node_position(n)).collect();
    points
        .par_iter()
        .map(|p| {
            let d2 = |q: &[f64; 3]| (0..3).map(|a| (q[a] - p[a]).powi(2)).sum::<f64>();
            let near: Vec<usize> = (0..surface.len())
                .filter(|&s| d2(&pos[s]) <= radius * radius)
                .map(|s| surface[s])
                .collect();
            if near.is_empty() {
                let s = (0..surface.len())
                    .min_by(|&a, &b| d2(&pos[a]).total_cmp(&d2(&pos[b])))
                    .expect("surface nodes");
                vec![surface[s]]
            } else {
                near
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The transform against brute force on a random occupancy.
    #[test]
    fn the_distance_transform_is_exact() {
        let dims = [7, 5, 6];
        let mut s = 12345u64;
        let occ: Vec<bool> = (0..210)
            .map(|_| {
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                !s.is_multiple_of(5)
            })
            .collect();
        let d = distance_to_void(&occ, dims);
        let [nx, ny, nz] = dims.map(|x| x as i64);
        for v in 0..210 {
            let (i, j, k) = (v as i64 % nx, v as i64 / nx % ny, v as i64 / (nx * ny));
            let mut best = i64::MAX;
            for w in 0..210i64 {
                if !occ[w as usize] {
                    let (a, b, c) = (w % nx, w / nx % ny, w / (nx * ny));
                    best = best.min((a - i).pow(2) + (b - j).pow(2) + (c - k).pow(2));
                }
            }
            // The outside of the grid is void.
            for (x, n) in [(i, nx), (j, ny), (k, nz)] {
                best = best.min((x + 1).pow(2)).min((n - x).pow(2));
            }
            let want = if occ[v] { best as u64 } else { 0 };
            assert_eq!(d[v], want, "voxel {v}");
        }
    }
}
