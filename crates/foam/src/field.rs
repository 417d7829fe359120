//! Graded foams (§5.3): a target relative Young's modulus E/E_s over space, turned into a seed
//! density ρ(x) through the calibration table at τ_min on lookup.
//!
//! The grid file format (the viewer writes the same): a JSON header
//! ```json
//! { "dims": [nx, ny, nz], "origin_mm": [x, y, z], "spacing_mm": [dx, dy, dz], "data": "e.f32" }
//! ```
//! (`spacing_mm` may be one number), values at cell centres — value i, j, k sits at
//! origin + (i + ½, j + ½, k + ½)·spacing — in the raw little-endian f32 file `data` (relative
//! to the header's folder), x fastest, then y, then z; read with trilinear interpolation,
//! clamped at the border.

use crate::Grading;
use crate::table::ModulusTable;
use glam::Vec3;
use std::path::{Path, PathBuf};
use std::sync::Arc;

/// What is wrong with a modulus field or its files.
#[derive(Debug, thiserror::Error)]
// The variants' fields are the values their messages name.
#[allow(missing_docs)]
pub enum FieldError {
    /// A file could not be read or written.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// A header or data file that is not in the grid's format.
    #[error("{path}: {reason}")]
    Format { path: PathBuf, reason: String },
    /// Values the table cannot print.
    #[error(
        "{what}: E/E_s spans {min:.5}–{max:.5}, outside the printable range {lo:.5}–{hi:.5} of the foam table"
    )]
    Range {
        what: String,
        min: f64,
        max: f64,
        lo: f64,
        hi: f64,
    },
    /// A crust rule grades by the distance to the part's surface, which was not given.
    #[error("{what}: the crust rule needs the distance to the part's surface")]
    NoDepth { what: String },
}

/// E/E_s on a regular grid of cell-centred values.
#[derive(Clone, Debug, PartialEq)]
pub struct ModulusGrid {
    /// Cells along x, y, z.
    pub dims: [usize; 3],
    /// The grid's lowest corner, mm.
    pub origin: Vec3,
    /// A cell's size, mm.
    pub spacing: Vec3,
    /// x fastest, then y, then z.
    pub values: Vec<f32>,
}

impl ModulusGrid {
    /// Reads a header and its data file.
    pub fn load(header: &Path) -> Result<ModulusGrid, FieldError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| FieldError::Io { path, source }
        };
        let text = geom::io::read_file(header, 1 << 20)
            .and_then(|b| String::from_utf8(b).map_err(std::io::Error::other))
            .map_err(io(header))?;
        let bad = |reason: String| FieldError::Format {
            path: header.to_path_buf(),
            reason,
        };
        let v: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("not JSON: {e}")))?;
        let vec3 = |key: &str, scalar_ok: bool| -> Result<Vec3, FieldError> {
            match &v[key] {
                serde_json::Value::Number(n) if scalar_ok => {
                    Ok(Vec3::splat(n.as_f64().unwrap() as f32))
                }
                serde_json::Value::Array(a) if a.len() == 3 => {
                    let f: Option<Vec<f32>> =
                        a.iter().map(|x| x.as_f64().map(|x| x as f32)).collect();
                    f.map(|f| Vec3::new(f[0], f[1], f[2]))
                        .ok_or_else(|| bad(format!("`{key}` must hold three numbers")))
                }
                _ => Err(bad(format!("`{key}` must be three numbers"))),
            }
        };
        let dims = v["dims"]
            .as_array()
            .filter(|a| a.len() == 3)
            .and_then(|a| {
                a.iter()
                    .map(|d| d.as_u64().map(|d| d as usize))
                    .collect::<Option<Vec<_>>>()
            })
            .filter(|d| d.iter().all(|&d| d > 0))
            .ok_or_else(|| bad("`dims` must be three positive integers".into()))?;
        let origin = vec3("origin_mm", false)?;
        let spacing = vec3("spacing_mm", true)?;
        if spacing.min_element().partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater)
            || !spacing.is_finite()
            || !origin.is_finite()
        {
            return Err(bad(
                "`spacing_mm` must be positive and `origin_mm` finite".into()
            ));
        }
        let data = v["data"]
            .as_str()
            .ok_or_else(|| bad("`data` must name the raw f32 file".into()))?;
        let data_path = header.parent().unwrap_or(Path::new(".")).join(data);
        let n = dims[0]
            .checked_mul(dims[1])
            .and_then(|n| n.checked_mul(dims[2]))
            .filter(|&n| n <= usize::MAX / 4)
            .ok_or_else(|| bad(format!("dims {dims:?} are too large")))?;
        // Read only a file of the size the dims need: a wrong one is refused unread.
        let len = std::fs::metadata(&data_path).map_err(io(&data_path))?.len();
        if len != 4 * n as u64 {
            return Err(bad(format!(
                "{} holds {len} bytes; dims {dims:?} need {} (little-endian f32)",
                data_path.display(),
                4 * n
            )));
        }
        let bytes = geom::io::read_file(&data_path, len).map_err(io(&data_path))?;
        let values: Vec<f32> = bytes
            .chunks_exact(4)
            .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
            .collect();
        if let Some(i) = values.iter().position(|x| !x.is_finite()) {
            return Err(bad(format!("value {i} is not a finite number")));
        }
        Ok(ModulusGrid {
            dims: [dims[0], dims[1], dims[2]],
            origin,
            spacing,
            values,
        })
    }

    /// Writes the header and its data file beside it (`<stem>.f32`).
    pub fn save(&self, header: &Path) -> std::io::Result<()> {
        let stem = header.file_stem().unwrap_or_default().to_string_lossy();
        let [(_, json), (data_name, bytes)] = self.files(&stem);
        std::fs::write(header.with_file_name(data_name), bytes)?;
        std::fs::write(header, json)
    }

    /// The header `<stem>.json` and its data file `<stem>.f32`, by name and bytes (the same
    /// values give the same bytes), for a writer that puts files somewhere other than a path
    /// (tpms's `stress.json` beside the slices).
    pub fn files(&self, stem: &str) -> [(String, Vec<u8>); 2] {
        let data_name = format!("{stem}.f32");
        let json = serde_json::json!({
            "dims": self.dims, "origin_mm": self.origin.to_array(),
            "spacing_mm": self.spacing.to_array(), "data": data_name,
        });
        let bytes: Vec<u8> = self.values.iter().flat_map(|v| v.to_le_bytes()).collect();
        let text = serde_json::to_string_pretty(&json).expect("plain numbers") + "\n";
        [
            (format!("{stem}.json"), text.into_bytes()),
            (data_name, bytes),
        ]
    }

    /// The two cells bracketing `p` along x, y and z, and `p`'s fraction from the first
    /// cell's centre to the second's, clamped at the border.
    fn bracket(&self, p: Vec3) -> [(usize, usize, f32); 3] {
        let g = (p - self.origin) / self.spacing - Vec3::splat(0.5);
        let axis = |x: f32, n: usize| -> (usize, usize, f32) {
            let x = x.clamp(0.0, (n - 1) as f32);
            let i = (x.floor() as usize).min(n.saturating_sub(2));
            let j = (i + 1).min(n - 1);
            (i, j, x - i as f32)
        };
        let [nx, ny, nz] = self.dims;
        [axis(g.x, nx), axis(g.y, ny), axis(g.z, nz)]
    }

    /// Trilinear interpolation of the cell-centred values, clamped at the border.
    pub fn sample(&self, p: Vec3) -> f32 {
        let [(x0, x1, fx), (y0, y1, fy), (z0, z1, fz)] = self.bracket(p);
        let [nx, ny, _] = self.dims;
        let at = |x: usize, y: usize, z: usize| self.values[(z * ny + y) * nx + x];
        let lerp = |a: f32, b: f32, t: f32| a + t * (b - a);
        let plane = |z: usize| {
            lerp(
                lerp(at(x0, y0, z), at(x1, y0, z), fx),
                lerp(at(x0, y1, z), at(x1, y1, z), fx),
                fy,
            )
        };
        lerp(plane(z0), plane(z1), fz)
    }

    /// [`Self::sample`]'s trilinear weights over the non-zero cells alone, renormalised; 0
    /// where no non-zero cell has weight. For a grid that is 0 on void (tpms's stress), so
    /// that a point on the part's surface reads the stress of the part's cells beside it,
    /// not its blend with the empty cells outside.
    pub fn sample_nonzero(&self, p: Vec3) -> f32 {
        let [(x0, x1, fx), (y0, y1, fy), (z0, z1, fz)] = self.bracket(p);
        let [nx, ny, _] = self.dims;
        let (mut sum, mut weight) = (0.0f32, 0.0f32);
        for (z, wz) in [(z0, 1.0 - fz), (z1, fz)] {
            for (y, wy) in [(y0, 1.0 - fy), (y1, fy)] {
                for (x, wx) in [(x0, 1.0 - fx), (x1, fx)] {
                    let v = self.values[(z * ny + y) * nx + x];
                    if v != 0.0 {
                        sum += wx * wy * wz * v;
                        weight += wx * wy * wz;
                    }
                }
            }
        }
        if weight > 0.0 { sum / weight } else { 0.0 }
    }

    /// Smallest and largest value.
    pub fn range(&self) -> (f64, f64) {
        self.values
            .iter()
            .fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), &v| {
                (a.min(v as f64), b.max(v as f64))
            })
    }
}

/// A target relative Young's modulus E/E_s over space.
#[derive(Clone, Debug, PartialEq)]
pub enum ModulusField {
    /// The same E/E_s everywhere.
    Constant(f64),
    /// E/E_s sampled on a grid, in the model's own frame.
    Grid(ModulusGrid),
    /// Dense crust, light core: `crust` at the surface, `core` from `depth` mm inward, and
    /// log-linear in between (depth = distance to the surface).
    Crust {
        /// E/E_s at the surface.
        crust: f64,
        /// E/E_s in the core.
        core: f64,
        /// Depth where the core starts, mm.
        depth: f32,
    },
}

/// Distance from a point inside the part to its surface, mm (for [`ModulusField::Crust`]).
pub type DepthFn = Arc<dyn Fn(Vec3) -> f32 + Send + Sync>;

impl ModulusField {
    /// The smallest and largest E/E_s the field asks for.
    pub fn range(&self) -> (f64, f64) {
        match self {
            ModulusField::Constant(e) => (*e, *e),
            ModulusField::Grid(g) => g.range(),
            ModulusField::Crust { crust, core, .. } => (crust.min(*core), crust.max(*core)),
        }
    }

    /// ρ(x) through the table; an error if any value the field can take is not printable.
    /// `depth` is needed by the crust rule only.
    pub fn grading(
        &self,
        what: &str,
        table: &ModulusTable,
        depth: Option<DepthFn>,
    ) -> Result<Grading, FieldError> {
        let (min, max) = self.range();
        let (lo, hi) = table.range();
        if !(min >= lo && max <= hi) {
            return Err(FieldError::Range {
                what: what.into(),
                min,
                max,
                lo,
                hi,
            });
        }
        let t = table.clone();
        let rho = move |e: f64| t.density_for(e.clamp(lo, hi)).expect("clamped into range");
        Ok(Grading(match self.clone() {
            ModulusField::Constant(e) => {
                let r = rho(e);
                Arc::new(move |_| r)
            }
            ModulusField::Grid(g) => Arc::new(move |p| rho(g.sample(p) as f64)),
            ModulusField::Crust {
                crust,
                core,
                depth: dmax,
            } => {
                let Some(depth) = depth else {
                    return Err(FieldError::NoDepth { what: what.into() });
                };
                Arc::new(move |p| {
                    let s = (depth(p) / dmax).clamp(0.0, 1.0) as f64;
                    rho((crust.ln() + s * (core.ln() - crust.ln())).exp())
                })
            }
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// 2 × 1 × 1 cells of 1 mm: `values` left to right.
    fn row(values: [f32; 2]) -> ModulusGrid {
        ModulusGrid {
            dims: [2, 1, 1],
            origin: Vec3::ZERO,
            spacing: Vec3::ONE,
            values: values.to_vec(),
        }
    }

    #[test]
    fn the_nonzero_sample_reads_the_part_beside_void_and_trilinear_within_it() {
        let p = |x: f32| Vec3::new(x, 0.5, 0.5);
        // Beside void: the whole sample blends towards 0, the non-zero one does not.
        let edge = row([8.0, 0.0]);
        assert_eq!(edge.sample(p(1.0)), 4.0);
        assert_eq!(edge.sample(p(1.25)), 2.0);
        assert_eq!(edge.sample_nonzero(p(1.0)), 8.0);
        assert_eq!(edge.sample_nonzero(p(1.25)), 8.0);
        assert_eq!(row([0.0, 0.0]).sample_nonzero(p(1.0)), 0.0);
        // Within the part both are the same trilinear value.
        let inside = row([2.0, 6.0]);
        for x in [0.5, 0.75, 1.0, 1.4] {
            assert!((inside.sample_nonzero(p(x)) - inside.sample(p(x))).abs() < 1e-6);
        }
        assert_eq!(inside.sample(p(1.0)), 4.0);
    }
}
