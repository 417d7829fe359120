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
    /// A support or load is malformed.
    #[error("{what} {name:?}: {why}")]
    Invalid {
        /// `"support"` or `"load"`.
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

impl LoadCase {
    /// Parses the JSON `text`; `path` names it in errors.
    pub fn from_json(text: &str, path: &str) -> Result<LoadCase, LoadCaseError> {
        serde_json::from_str(text).map_err(|e| LoadCaseError::Parse {
            path: path.into(),
            why: e.to_string(),
        })
    }

    /// Reads and parses the load case file at `path`.
    pub fn load(path: &std::path::Path) -> Result<LoadCase, LoadCaseError> {
        let p = path.display().to_string();
        let text = std::fs::read_to_string(path).map_err(|e| LoadCaseError::Parse {
            path: p.clone(),
            why: e.to_string(),
        })?;
        LoadCase::from_json(&text, &p)
    }

    /// Puts the supports, loads, gravity and materials on `model`.
    pub fn apply(&self, model: &mut VoxelModel) -> Result<Applied, LoadCaseError> {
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
            let invalid = |why: &str| LoadCaseError::Invalid {
                what: "load",
                name: l.name.clone(),
                why: why.into(),
            };
            if l.force_n.is_some() == l.pressure_mpa.is_some() {
                return Err(invalid("give exactly one of force_N and pressure_MPa"));
            }
            if l.force_n.is_some_and(|f| f.iter().any(|x| !x.is_finite()))
                || l.pressure_mpa.is_some_and(|p| !p.is_finite())
            {
                return Err(invalid("the load is not a finite number"));
            }
            let cos_max = match &l.facing {
                Some(f) => {
                    let n = f.direction.iter().map(|x| x * x).sum::<f64>().sqrt();
                    if n.is_nan() || n <= 0.0 {
                        return Err(invalid("facing direction is zero"));
                    }
                    Some((f.direction.map(|x| x / n), f.angle_deg.to_radians().cos()))
                }
                None => None,
            };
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
