//! Load cases: supports, loads and materials on a model, by regions in model millimetres,
//! in one documented JSON format used by every method that takes loads.
//!
//! ```json
//! {
//!   "materials": [{ "name": "PLA", "E": 1200, "nu": 0.35, "yield": 50, "density": 1.24 }],
//!   "gravity_m_s2": [0, 0, -9.81],
//!   "supports": [
//!     { "name": "base", "region": { "halfspace": { "point": [0, 0, 0.5], "normal": [0, 0, -1] } },
//!       "fix": ["x", "y", "z"] }
//!   ],
//!   "loads": [
//!     { "name": "handle", "region": { "box": { "min": [-5, -5, 40], "max": [5, 5, 50] } },
//!       "facing": { "direction": [0, 0, 1], "angle_deg": 30 }, "force_N": [0, 0, -100] },
//!     { "name": "lid", "region": { "sphere": { "center": [0, 0, 50], "radius": 8 } },
//!       "pressure_MPa": 0.2 }
//!   ]
//! }
//! ```
//! Units: mm, N, MPa; E in MPa, density in g/cm³. Regions: `box` {min, max}, `halfspace`
//! {point, normal} (the side the normal points to), `sphere` {center, radius}, or the string
//! `"all"`.
//! A support holds the listed components of every solid node inside its region. A load acts
//! on the boundary faces of the voxelised solid whose centres lie in the region (and, with
//! `facing`, whose outward normal is within `angle_deg` of `direction`): `force_N` is the
//! total force, spread over those faces by area, each face's share split equally between its
//! four nodes; `pressure_MPa` pushes on each face along its inward normal. A region that
//! selects nothing is an error naming it. `materials` replaces the model's material table
//! (voxel material m is the m-th entry, 1-based).
//!
//! A file's values are checked when it is read ([`LoadCase::check_values`]): every number
//! finite, a material's E within [`E_RANGE_MPA`] and ν within (−1, ½), a sphere's radius and a
//! facing's direction not zero, forces at most [`MAX_FORCE_N`] (beyond, their stresses pass any
//! printed material's and their squares overflow the solvers' norms). When it is used
//! ([`LoadCase::check`], by [`LoadCase::apply`] and the methods before their work) it must
//! also load something: a case whose forces and pressures are all nothing (below
//! [`MIN_FORCE_N`]) and without gravity is refused, for it would give a design of a part that
//! carries nothing (compliance 0, "below yield"). A file of supports alone is read (the
//! viewer adds the loads picked on the model to it).

use crate::voxel::{Material, VoxelModel};
use serde::{Deserialize, Serialize};

/// A load case as its JSON file holds it (see the module docs).
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct LoadCase {
    /// When not empty, replaces the model's material table.
    #[serde(default)]
    pub materials: Vec<MaterialSpec>,
    /// Acceleration for self-weight, m/s² (e.g. [0, 0, −9.81]).
    #[serde(default)]
    pub gravity_m_s2: Option<[f64; 3]>,
    /// The supports.
    #[serde(default)]
    pub supports: Vec<Support>,
    /// The loads.
    #[serde(default)]
    pub loads: Vec<Load>,
}

/// A material of a load case's table.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MaterialSpec {
    /// Its name.
    pub name: String,
    /// Young's modulus (`"E"`), MPa.
    #[serde(rename = "E")]
    pub e: f64,
    /// Poisson's ratio.
    pub nu: f64,
    /// Yield stress, MPa, if given.
    #[serde(default)]
    pub r#yield: Option<f64>,
    /// Density, g/cm³ (default 1).
    #[serde(default = "one")]
    pub density: f64,
}

fn one() -> f64 {
    1.0
}

/// A region of the model, mm.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(rename_all = "lowercase", deny_unknown_fields)]
pub enum Region {
    /// An axis-aligned box, faces included.
    Box {
        /// The low corner.
        min: [f64; 3],
        /// The high corner.
        max: [f64; 3],
    },
    /// The side of a plane that its normal points to, the plane included.
    Halfspace {
        /// A point of the plane.
        point: [f64; 3],
        /// The normal (any length).
        normal: [f64; 3],
    },
    /// A ball, its surface included.
    Sphere {
        /// The centre.
        center: [f64; 3],
        /// The radius.
        radius: f64,
    },
    /// Everywhere (the JSON string `"all"`).
    All,
}

impl Region {
    /// Whether point `p` (mm) lies in the region.
    fn contains(&self, p: [f64; 3]) -> bool {
        match self {
            Region::Box { min, max } => (0..3).all(|a| p[a] >= min[a] && p[a] <= max[a]),
            Region::Halfspace { point, normal } => {
                (0..3).map(|a| (p[a] - point[a]) * normal[a]).sum::<f64>() >= 0.0
            }
            Region::Sphere { center, radius } => {
                (0..3).map(|a| (p[a] - center[a]).powi(2)).sum::<f64>() <= radius * radius
            }
            Region::All => true,
        }
    }
}

/// A load's filter on face orientation: only faces whose outward normal is within `angle_deg`
/// of `direction`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Facing {
    /// The wanted outward normal (any length but zero).
    pub direction: [f64; 3],
    /// The largest angle from it, degrees.
    pub angle_deg: f64,
}

/// A support: holds the listed components of every solid node in its region.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Support {
    /// Its name, in errors and in [`Applied`].
    pub name: String,
    /// The region whose solid nodes it holds.
    pub region: Region,
    /// Components held: any of "x", "y", "z".
    pub fix: Vec<String>,
}

/// A load on the boundary faces of the solid whose centres lie in its region: exactly one of
/// `force_n` and `pressure_mpa`.
#[derive(Clone, Debug, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Load {
    /// Its name, in errors and in [`Applied`].
    pub name: String,
    /// The faces it loads (by their centres).
    pub region: Region,
    /// Only faces facing this way, if given.
    #[serde(default)]
    pub facing: Option<Facing>,
    /// Total force (`"force_N"`), N, spread over the faces by area.
    #[serde(default, rename = "force_N")]
    pub force_n: Option<[f64; 3]>,
    /// Pressure (`"pressure_MPa"`), MPa, on each face along its inward normal.
    #[serde(default, rename = "pressure_MPa")]
    pub pressure_mpa: Option<f64>,
}

/// Why a load case could not be read or applied.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum LoadCaseError {
    /// The file could not be read, or is not a valid load case.
    #[error("{path}: not a valid load case: {why}")]
    Parse {
        /// The file (or the name given to [`LoadCase::from_json`]).
        path: String,
        /// The reader's or the JSON parser's message.
        why: String,
    },
    /// A support or load selects nothing on the model.
    #[error("{what} {name:?}: its region selects nothing on the model")]
    EmptyRegion {
        /// `"support"` or `"load"`.
        what: &'static str,
        /// Its name.
        name: String,
    },
    /// Nothing is loaded: no load of at least [`MIN_FORCE_N`] (or a pressure of at least
    /// 1 Pa) and no gravity.
    #[error(
        "the load case loads nothing: its {loads} load(s) are below 1e-6 N (or 1 Pa) and it has no gravity; a design for no load is no design"
    )]
    Unloaded {
        /// How many loads it lists.
        loads: usize,
    },
    /// A support, load or material is malformed.
    #[error("{what} {name:?}: {why}")]
    Invalid {
        /// `"support"`, `"load"`, `"material"` or `"gravity"`.
        what: &'static str,
        /// Its name.
        name: String,
        /// What is wrong.
        why: String,
    },
}

/// What applying a load case did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Applied {
    /// Per support: nodes held.
    pub supported_nodes: Vec<(String, usize)>,
    /// Per load: faces loaded and the total force put on the nodes (N).
    pub loaded_faces: Vec<(String, usize, [f64; 3])>,
}

/// The Young's moduli a material may have, MPa: from a soft silicone's to above diamond's
/// (1.2·10⁶). Beyond them the stiffness matrix's entries leave the range where the solvers'
/// sums keep their digits.
pub const E_RANGE_MPA: (f64, f64) = (1e-3, 1e7);
/// The least force a load may have, N (1 µN): below it the load loads nothing.
pub const MIN_FORCE_N: f64 = 1e-6;
/// The largest force a load may have, N (a hundred thousand tonnes).
pub const MAX_FORCE_N: f64 = 1e9;
/// The pressures a load may have, MPa: 1 Pa to 100 GPa.
pub const PRESSURE_RANGE_MPA: (f64, f64) = (1e-6, 1e5);
/// The largest acceleration of self-weight, m/s² (a centrifuge's 10⁵ g).
pub const MAX_GRAVITY_M_S2: f64 = 1e6;

impl Region {
    /// Why the region is malformed, if it is.
    fn fault(&self) -> Option<String> {
        let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
        match self {
            Region::Box { min, max } => {
                if !finite(min) || !finite(max) {
                    Some("the box's corners are not finite numbers".into())
                } else if (0..3).any(|a| min[a] > max[a]) {
                    Some(format!("the box's min {min:?} lies above its max {max:?}"))
                } else {
                    None
                }
            }
            Region::Halfspace { point, normal } => {
                if !finite(point) || !finite(normal) {
                    Some("the halfspace's point or normal is not finite".into())
                } else if normal.iter().all(|&x| x == 0.0) {
                    Some("the halfspace's normal is zero".into())
                } else {
                    None
                }
            }
            Region::Sphere { center, radius } => {
                if !finite(center) || !radius.is_finite() {
                    Some("the sphere's centre or radius is not finite".into())
                } else if *radius <= 0.0 {
                    Some(format!(
                        "the sphere's radius is {radius} mm: it must be positive"
                    ))
                } else {
                    None
                }
            }
            Region::All => None,
        }
    }
}

impl LoadCase {
    /// Parses the JSON `text` and checks its values ([`LoadCase::check_values`]; whether it
    /// loads anything is [`LoadCase::check`]'s, when it is used); `path` names it in errors.
    pub fn from_json(text: &str, path: &str) -> Result<LoadCase, LoadCaseError> {
        let case: LoadCase = serde_json::from_str(text).map_err(|e| LoadCaseError::Parse {
            path: path.into(),
            why: e.to_string(),
        })?;
        case.check_values()?;
        Ok(case)
    }

    /// [`LoadCase::check_values`], and that it loads something: what a method checks before
    /// its work.
    pub fn check(&self) -> Result<(), LoadCaseError> {
        if !self.check_values()? {
            return Err(LoadCaseError::Unloaded {
                loads: self.loads.len(),
            });
        }
        Ok(())
    }

    /// Refuses values no part can carry (see the module docs): non-finite numbers, a modulus
    /// or Poisson's ratio no material has, a region that is no region, a force above
    /// [`MAX_FORCE_N`]. Says whether it loads anything (a force of at least [`MIN_FORCE_N`],
    /// a pressure of at least 1 Pa, or gravity).
    pub fn check_values(&self) -> Result<bool, LoadCaseError> {
        let invalid = |what: &'static str, name: &str, why: String| LoadCaseError::Invalid {
            what,
            name: name.into(),
            why,
        };
        for m in &self.materials {
            let (lo, hi) = E_RANGE_MPA;
            if !(m.e >= lo && m.e <= hi) {
                return Err(invalid(
                    "material",
                    &m.name,
                    format!(
                        "E = {:e} MPa: a material's E lies within [{lo}, {hi}] MPa (diamond's is 1.2e6)",
                        m.e
                    ),
                ));
            }
            if !(m.nu > -1.0 && m.nu < 0.5) {
                return Err(invalid(
                    "material",
                    &m.name,
                    format!("nu = {}: Poisson's ratio lies within (-1, 0.5)", m.nu),
                ));
            }
            if !(m.density > 0.0 && m.density <= 100.0) {
                return Err(invalid(
                    "material",
                    &m.name,
                    format!("density = {} g/cm³: it lies within (0, 100]", m.density),
                ));
            }
            if m.r#yield.is_some_and(|y| !(y > 0.0 && y.is_finite())) {
                return Err(invalid(
                    "material",
                    &m.name,
                    format!("yield = {:?} MPa: it must be a positive number", m.r#yield),
                ));
            }
        }
        for s in &self.supports {
            if let Some(why) = s.region.fault() {
                return Err(invalid("support", &s.name, why));
            }
        }
        let mut loaded = false;
        for l in &self.loads {
            if let Some(why) = l.region.fault() {
                return Err(invalid("load", &l.name, why));
            }
            // The direction's norm, as `apply` divides by it: positive and finite (a tiny
            // direction's square underflows to 0).
            if let Some(f) = &l.facing
                && !(f
                    .direction
                    .iter()
                    .map(|x| x * x)
                    .sum::<f64>()
                    .sqrt()
                    .is_normal()
                    && (0.0..=180.0).contains(&f.angle_deg))
            {
                return Err(invalid(
                    "load",
                    &l.name,
                    "facing: the direction must be a finite non-zero vector and angle_deg within [0, 180]".into(),
                ));
            }
            let too_big = |what: String| invalid("load", &l.name, what);
            match (l.force_n, l.pressure_mpa) {
                (Some(f), None) => {
                    let n = f.iter().map(|x| x * x).sum::<f64>().sqrt();
                    if !f.iter().all(|x| x.is_finite()) || n > MAX_FORCE_N {
                        return Err(too_big(format!(
                            "force_N {f:?}: at most {MAX_FORCE_N:e} N, in finite numbers"
                        )));
                    }
                    loaded |= n >= MIN_FORCE_N;
                }
                (None, Some(p)) => {
                    let (lo, hi) = PRESSURE_RANGE_MPA;
                    if !p.is_finite() || p.abs() > hi {
                        return Err(too_big(format!(
                            "pressure_MPa {p}: at most {hi:e} MPa, a finite number"
                        )));
                    }
                    loaded |= p.abs() >= lo;
                }
                _ => {
                    return Err(invalid(
                        "load",
                        &l.name,
                        "give exactly one of force_N and pressure_MPa".into(),
                    ));
                }
            }
        }
        if let Some(g) = self.gravity_m_s2 {
            let n = g.iter().map(|x| x * x).sum::<f64>().sqrt();
            if !g.iter().all(|x| x.is_finite()) || n > MAX_GRAVITY_M_S2 {
                return Err(invalid(
                    "gravity",
                    "gravity_m_s2",
                    format!("{g:?}: at most {MAX_GRAVITY_M_S2:e} m/s², in finite numbers"),
                ));
            }
            loaded |= n > 0.0;
        }
        Ok(loaded)
    }

    /// Reads and parses the load case file at `path`.
    pub fn load(path: &std::path::Path) -> Result<LoadCase, LoadCaseError> {
        let p = path.display().to_string();
        // A load case is a few kB: 64 MB bounds a wrong path (a device, a mesh).
        let text = geom::io::read_file(path, 64 << 20)
            .and_then(|b| String::from_utf8(b).map_err(std::io::Error::other))
            .map_err(|e| LoadCaseError::Parse {
                path: p.clone(),
                why: e.to_string(),
            })?;
        LoadCase::from_json(&text, &p)
    }

    /// Per node of `model`, after [`LoadCase::apply`]: whether it is held or carries a
    /// surface or point load, the places where a voxel FEM's stress is singular. Gravity, which
    /// loads every node, is left out.
    pub fn singular_nodes(&self, model: &VoxelModel) -> Vec<bool> {
        let body = self.gravity_m_s2.map(|g| model.gravity_force(g));
        (0..model.force.len() / 3)
            .map(|n| {
                (3 * n..3 * n + 3).any(|d| {
                    model.fixed[d] || model.force[d] != body.as_ref().map_or(0.0, |b| b[d])
                })
            })
            .collect()
    }

    /// Puts the supports, loads, gravity and materials on `model`.
    pub fn apply(&self, model: &mut VoxelModel) -> Result<Applied, LoadCaseError> {
        self.check()?;
        let mut out = Applied::default();
        if !self.materials.is_empty() {
            model.materials = self
                .materials
                .iter()
                .map(|m| Material {
                    name: m.name.clone(),
                    e: m.e,
                    nu: m.nu,
                    density: m.density,
                    yield_mpa: m.r#yield,
                })
                .collect();
        }
        let [ex, ey, ez] = model.dims;
        let is_solid: Vec<bool> = model.material.iter().map(|&m| m != 0).collect();
        let solid = |i: i64, j: i64, k: i64| {
            i >= 0
                && j >= 0
                && k >= 0
                && (i as usize) < ex
                && (j as usize) < ey
                && (k as usize) < ez
                && is_solid[(k as usize * ey + j as usize) * ex + i as usize]
        };
        for s in &self.supports {
            let mut mask = [false; 3];
            for c in &s.fix {
                match c.as_str() {
                    "x" => mask[0] = true,
                    "y" => mask[1] = true,
                    "z" => mask[2] = true,
                    other => {
                        return Err(LoadCaseError::Invalid {
                            what: "support",
                            name: s.name.clone(),
                            why: format!("unknown component {other:?} (use \"x\", \"y\", \"z\")"),
                        });
                    }
                }
            }
            let nodes: Vec<usize> = (0..model.nodes().iter().product::<usize>())
                .filter(|&n| {
                    let [i, j, k] = model.node_ijk(n).map(|x| x as i64);
                    (0..8).any(|c| solid(i - (c & 1), j - ((c >> 1) & 1), k - ((c >> 2) & 1)))
                        && s.region.contains(model.node_position(n))
                })
                .collect();
            if nodes.is_empty() {
                return Err(LoadCaseError::EmptyRegion {
                    what: "support",
                    name: s.name.clone(),
                });
            }
            for &n in &nodes {
                model.fix(n, mask, [0.0; 3]);
            }
            out.supported_nodes.push((s.name.clone(), nodes.len()));
        }
        // Boundary faces: (element, axis, side ±1).
        let mut faces = Vec::new();
        for k in 0..ez as i64 {
            for j in 0..ey as i64 {
                for i in 0..ex as i64 {
                    if !solid(i, j, k) {
                        continue;
                    }
                    for axis in 0..3 {
                        for side in [-1i64, 1] {
                            let mut q = [i, j, k];
                            q[axis] += side;
                            if !solid(q[0], q[1], q[2]) {
                                faces.push(([i as usize, j as usize, k as usize], axis, side));
                            }
                        }
                    }
                }
            }
        }
        let h = model.h;
        for l in &self.loads {
            // Checked above: a finite non-zero direction.
            let cos_max = l.facing.as_ref().map(|f| {
                let n = f.direction.iter().map(|x| x * x).sum::<f64>().sqrt();
                (f.direction.map(|x| x / n), f.angle_deg.to_radians().cos())
            });
            let selected: Vec<&([usize; 3], usize, i64)> = faces
                .iter()
                .filter(|(e, axis, side)| {
                    let mut c = std::array::from_fn(|a| model.origin[a] + h * (e[a] as f64 + 0.5));
                    c[*axis] += 0.5 * h * *side as f64;
                    let facing_ok =
                        cos_max.is_none_or(|(d, cmax)| d[*axis] * *side as f64 >= cmax - 1e-12);
                    facing_ok && l.region.contains(c)
                })
                .collect();
            if selected.is_empty() {
                return Err(LoadCaseError::EmptyRegion {
                    what: "load",
                    name: l.name.clone(),
                });
            }
            let area = h * h;
            let mut total = [0.0; 3];
            for (e, axis, side) in &selected {
                let f: [f64; 3] = match (l.force_n, l.pressure_mpa) {
                    (Some(fv), _) => fv.map(|x| x / selected.len() as f64),
                    (_, Some(p)) => {
                        let mut v = [0.0; 3];
                        v[*axis] = -p * area * *side as f64; // along the inward normal
                        v
                    }
                    _ => unreachable!("checked above"),
                };
                // The face's four nodes: the element corner with the face's coordinate fixed.
                let fixed = if *side > 0 { 1 } else { 0 };
                for c in (0..8usize).filter(|c| (c >> axis) & 1 == fixed) {
                    let n =
                        model.node(e[0] + (c & 1), e[1] + ((c >> 1) & 1), e[2] + ((c >> 2) & 1));
                    model.add_force(n, f.map(|x| x / 4.0));
                }
                for a in 0..3 {
                    total[a] += f[a];
                }
            }
            out.loaded_faces
                .push((l.name.clone(), selected.len(), total));
        }
        if let Some(g) = self.gravity_m_s2 {
            model.add_gravity(g);
        }
        Ok(out)
    }
}
