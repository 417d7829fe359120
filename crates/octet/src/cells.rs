//! `cells.json`: the output's cells, one record each, beside `report.json` — what the viewer
//! colours the model by, and what a user can plot or check.
//!
//! ## Format
//! One JSON object, the same bytes for the same design (fields in this order, numbers rounded
//! to 1e-6, one cell a line, the cells in the lattice's order):
//!
//! ```json
//! { "format": "trabecula octet cells 1", "units": "mm", "cell_mm": [2, 4], "t_min_mm": 0.4,
//!   "cells": [
//!   {"shape":"octahedron","level":1,"centre":[x,y,z],"vertices":[[x,y,z],…],"x":0.6,"wall_mm":0.53,"normal_half_wall_mm":0.35},
//!   … ] }
//! ```
//!
//! - `shape`: `octahedron` (6 vertices: +x, −x, +y, −y, +z, −z of its centre, in that order)
//!   or `tetrahedron` (4 vertices); `level` ℓ: the cell is 2^ℓ times the finest (0) along
//!   each axis (merged cells, §4.4, have ℓ > 0); `centre` and `vertices` in mm.
//! - `x`: the cell's volume fraction as printed (after the merge, raised to X_min); 1 is
//!   solid.
//! - `wall_mm`: the paper's wall t = w_ℓ·(1 − (1 − x)^⅓) along the horizontal axis (§3.2,
//!   w_ℓ = w·2^ℓ the cell's axial length; t = w_ℓ for a solid cell); `normal_half_wall_mm`:
//!   the wall the cell keeps along its face normals, t·r_in/w_ℓ ([`crate::cavity`]; two
//!   face-adjacent cells' half-walls add up to the printed wall between their cavities).
//!
//! [`CellsFile::locate`] finds the cell holding a point (a grid of bins over the cells'
//! boxes, then the point-in-polyhedron test from the vertices).

use crate::cavity::{axial_length, normal_half_wall, wall_of};
use crate::lattice::{Lattice, Shape};
use serde::{Deserialize, Serialize};
use std::path::Path;

/// The format's name, first in the file.
pub const FORMAT: &str = "trabecula octet cells 1";

/// One cell of the output.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CellRecord {
    /// `octahedron` or `tetrahedron`.
    pub shape: String,
    /// ℓ: the cell is 2^ℓ times the finest along each axis.
    pub level: u8,
    /// Its centre, mm.
    pub centre: [f64; 3],
    /// Its vertices, mm (an octahedron's +x, −x, +y, −y, +z, −z of the centre).
    pub vertices: Vec<[f64; 3]>,
    /// The volume fraction it prints with (1: solid).
    pub x: f64,
    /// The wall t along the horizontal axis (§3.2), mm.
    pub wall_mm: f64,
    /// The wall it keeps along its face normals, mm.
    pub normal_half_wall_mm: f64,
}

/// The file.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct CellsFile {
    /// [`FORMAT`].
    pub format: String,
    /// "mm".
    pub units: String,
    /// The finest cell (w, h), mm.
    pub cell_mm: [f64; 2],
    /// The minimum wall between two cavities, mm.
    pub t_min_mm: f64,
    /// The cells.
    pub cells: Vec<CellRecord>,
    /// The point lookup (the cells' boxes on bins of one finest cell's width), built on read.
    #[serde(skip)]
    bins: Option<geom::bins::BoxBins>,
}

fn round6(v: f64) -> f64 {
    (v * 1e6).round() / 1e6
}

impl CellsFile {
    /// The records of `lattice`'s cells at printed fractions `x` (one per leaf).
    pub fn new(lattice: &Lattice, x: &[f64], t_min_mm: f64) -> CellsFile {
        let f = &lattice.frame;
        let p3 = |p: geom::glam::DVec3| p.to_array().map(round6);
        let cells = lattice
            .cells()
            .zip(x)
            .map(|(k, &x)| CellRecord {
                shape: match k.shape {
                    Shape::Octa => "octahedron",
                    _ => "tetrahedron",
                }
                .into(),
                level: k.level,
                centre: p3(f.to_mm(k.centre())),
                vertices: k.vertices().into_iter().map(|v| p3(f.to_mm(v))).collect(),
                x: round6(x),
                wall_mm: round6(wall_of(x, axial_length(f, k))),
                normal_half_wall_mm: round6(normal_half_wall(f, k, x)),
            })
            .collect();
        CellsFile {
            format: FORMAT.into(),
            units: "mm".into(),
            cell_mm: [2.0 * f.b.x, 2.0 * f.b.z],
            t_min_mm,
            cells,
            bins: None,
        }
    }

    /// The file's bytes: the header, then one cell a line.
    pub fn to_bytes(&self) -> Vec<u8> {
        let j = |v: serde_json::Value| v.to_string();
        let mut s = format!(
            "{{\"format\":{},\"units\":{},\"cell_mm\":{},\"t_min_mm\":{},\"cells\":[\n",
            j(self.format.clone().into()),
            j(self.units.clone().into()),
            j(serde_json::json!(self.cell_mm)),
            j(self.t_min_mm.into()),
        );
        for (i, c) in self.cells.iter().enumerate() {
            s += &serde_json::to_string(c).expect("plain fields");
            s += if i + 1 < self.cells.len() {
                ",\n"
            } else {
                "\n"
            };
        }
        s += "]}\n";
        s.into_bytes()
    }

    /// Reads a file written by [`Self::to_bytes`], its point lookup built; an error says what
    /// is wrong with it.
    pub fn read(path: &Path) -> Result<CellsFile, String> {
        let bytes = std::fs::read(path).map_err(|e| format!("{}: {e}", path.display()))?;
        let mut f: CellsFile =
            serde_json::from_slice(&bytes).map_err(|e| format!("{}: {e}", path.display()))?;
        if f.format != FORMAT {
            return Err(format!(
                "{}: format `{}`, not `{FORMAT}`",
                path.display(),
                f.format
            ));
        }
        if let Some(i) = f
            .cells
            .iter()
            .position(|c| !matches!(c.vertices.len(), 4 | 6))
        {
            return Err(format!(
                "{}: cell {i} has {} vertices (4 or 6)",
                path.display(),
                f.cells[i].vertices.len()
            ));
        }
        f.bin();
        Ok(f)
    }

    /// The largest `wall_mm` of a cell that is not solid (x < 1), or 0 if all are.
    pub fn thickest_hollow_wall_mm(&self) -> f64 {
        self.cells
            .iter()
            .filter(|c| c.x < 1.0)
            .map(|c| c.wall_mm)
            .fold(0.0, f64::max)
    }

    fn bin(&mut self) {
        let boxes: Vec<([f64; 3], [f64; 3])> = self
            .cells
            .iter()
            .map(|c| {
                c.vertices.iter().fold(
                    ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
                    |(lo, hi), v| {
                        (
                            [0, 1, 2].map(|a| lo[a].min(v[a])),
                            [0, 1, 2].map(|a| hi[a].max(v[a])),
                        )
                    },
                )
            })
            .collect();
        self.bins = Some(geom::bins::BoxBins::new(&boxes, self.cell_mm[0].max(1e-3)));
    }

    /// The cell holding `p` (mm; faces included, to 1e-6 of the cell's size), the first in
    /// the file's order; None outside every cell or before the lookup is built ([`Self::read`]).
    pub fn locate(&self, p: [f64; 3]) -> Option<usize> {
        self.bins
            .as_ref()?
            .at(p)
            .iter()
            .map(|&c| c as usize)
            .find(|&c| contains(&self.cells[c], p))
    }
}

/// Whether the cell holds `p`: an octahedron Σ|p − c|ᵢ/aᵢ ≤ 1 (aᵢ its half-diagonals), a
/// tetrahedron its barycentric coordinates ≥ 0; 1e-6 of slack for points on the faces.
fn contains(c: &CellRecord, p: [f64; 3]) -> bool {
    let v = &c.vertices;
    let eps = 1e-6;
    if v.len() == 6 {
        let g: f64 = (0..3)
            .map(|a| {
                let half = 0.5 * (v[2 * a][a] - v[2 * a + 1][a]).abs();
                (p[a] - c.centre[a]).abs() / half.max(1e-12)
            })
            .sum();
        return g <= 1.0 + eps;
    }
    let d = |a: [f64; 3], b: [f64; 3]| [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    let cross = |a: [f64; 3], b: [f64; 3]| {
        [
            a[1] * b[2] - a[2] * b[1],
            a[2] * b[0] - a[0] * b[2],
            a[0] * b[1] - a[1] * b[0],
        ]
    };
    let dot = |a: [f64; 3], b: [f64; 3]| a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
    let vol = |a, b, c, d0| dot(d(b, a), cross(d(c, a), d(d0, a)));
    let total = vol(v[0], v[1], v[2], v[3]);
    if total == 0.0 {
        return false;
    }
    // The signed volumes with p in place of each vertex, over the whole: the barycentrics.
    [
        vol(p, v[1], v[2], v[3]),
        vol(v[0], p, v[2], v[3]),
        vol(v[0], v[1], p, v[3]),
        vol(v[0], v[1], v[2], p),
    ]
    .iter()
    .all(|&b| b / total >= -eps)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::LatticeOptions;

    /// The records of a cube's lattice read back equal, the same bytes each time, and every
    /// sampled point of the part is located in the cell the lattice's own table gives.
    #[test]
    fn cells_json_reads_back_and_locates_points_as_the_lattice_does() {
        let bvh = geom::bvh::MeshBvh::new(geom::Mesh::cube(16.0));
        let lat = Lattice::new(&bvh, &LatticeOptions::default());
        let x: Vec<f64> = (0..lat.leaves.len())
            .map(|i| (i % 5) as f64 / 4.0)
            .collect();
        let f = CellsFile::new(&lat, &x, 0.4);
        let bytes = f.to_bytes();
        assert_eq!(bytes, CellsFile::new(&lat, &x, 0.4).to_bytes());
        let path = std::env::temp_dir().join(format!("octet-cells-{}.json", std::process::id()));
        std::fs::write(&path, &bytes).unwrap();
        let back = CellsFile::read(&path).unwrap();
        let _ = std::fs::remove_file(&path);
        assert_eq!(back.cells, f.cells);
        assert_eq!(back.cells.len(), lat.leaves.len());
        let solid = back.cells.iter().find(|c| c.x == 1.0).unwrap();
        assert!((solid.wall_mm - 2.0 * lat.frame.b.x * 2f64.powi(solid.level as i32)).abs() < 1e-6);
        for i in 0..2000u64 {
            let h =
                |s: u64| ((i.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> s) & 0xffff) as f64 / 65536.0;
            let p = geom::glam::DVec3::new(h(3), h(19), h(35)) * 16.0;
            let want = lat.leaf_at(lat.frame.to_q(p));
            let got = back.locate(p.to_array());
            assert!(got.is_some(), "{p} in no cell");
            // On a shared face both cells hold the point: the lattice's and the file's
            // answers must both contain it.
            if got != want {
                let k = lat.cells().nth(got.unwrap()).unwrap();
                assert!(k.contains(lat.frame.to_q(p)), "{p}: {got:?} vs {want:?}");
            }
        }
        assert_eq!(back.locate([1e3, 0.0, 0.0]), None);
    }
}
