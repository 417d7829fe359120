//! The fast finite elements of §4.3: hexahedral super elements aligned with the lattice, each
//! of stiffness K_i = a_i Σ_j b_ij x_j K₀ (eq. 15), solved by `fem`'s multigrid PCG with the
//! per-voxel stiffness scale ρ_i = a_i Σ_j b_ij x_j.
//!
//! ## a_i and b_ij for this alignment
//! The super elements are cubes of edge e (default w), their grid anchored on the lattice's
//! q = 0, so that at h = 2w each super element is exactly 2 × 2 × 1 lattice boxes
//! (w/2 × w/2 × h/2), and with e = w/2 each box is exactly two super elements stacked in z. a_i is the share of super element i inside the part and b_ij
//! the share of its inside volume that cell j holds: both from n³ midpoint samples per super
//! element (the part's inside from its signed-distance grid, the cell from the lattice
//! table), a_i·b_ij = (samples inside and in j) / n³. At e = w/2 the exact shares of a lower
//! or upper half-box are: its tetrahedron 1/3, the two octahedra whose
//! centres lie in its face 7/24 each, the two others 1/24 each (∫ of the cross-sections
//! 2z(1 − z), (1 − z)²/2 and z²/2 over half the box: the paper's 1/3 for a tetrahedron, and
//! octahedra in place of its 1/6 since its super element is cut differently); the
//! quadrature converges to them as n grows (`tests`).
//!
//! ## Cell compliance (eq. 16)
//! C_j = Σ_i b_ij c_ij with c_ij taken as the super element's energy at unit density share:
//! here C_j = Σ_i a_i b_ij u_iᵀK₀u_i, which is exactly −∂C/∂x_j of eq. 15's model (C = fᵀu), the
//! BESO sensitivity; [`SuperModel::cell_sensitivity`] gives it.

use crate::lattice::Lattice;
use fem::loadcase::LoadCase;
use fem::{Material, SolveOptions, VoxelModel};
use geom::field::Field;
use geom::glam::DVec3;
use geom::grid::Grid3;
use rayon::prelude::*;

/// The smallest stiffness scale of a super element that holds material (cells at x = 0 would
/// make it singular): BESO's soft-kill density.
pub const RHO_MIN: f64 = 1e-3;

/// How the super elements are laid out.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SuperOptions {
    /// Edge e of a super element as a share of w: e = w·`edge_per_w`. Default value: 1 (a
    /// super element is 2 × 2 × 1 lattice boxes at h = 2w; 0.5 makes each box two super
    /// elements, 8× the unknowns).
    pub edge_per_w: f64,
    /// Midpoint samples per axis of each super element for a_i and b_ij. Default value: 4.
    pub samples: usize,
}

impl Default for SuperOptions {
    fn default() -> Self {
        SuperOptions {
            edge_per_w: 1.0,
            samples: 4,
        }
    }
}

/// The super-element model of a lattice in its part, with its load case applied.
#[derive(Clone, Debug)]
pub struct SuperModel {
    /// The voxel model (material 1 where a_i > 0; the scale set per solve).
    pub model: VoxelModel,
    /// Per super element: a_i.
    pub a: Vec<f64>,
    /// CSR starts into `weights`, one per super element plus one.
    starts: Vec<u32>,
    /// (cell, a_i·b_ij) pairs.
    weights: Vec<(u32, f64)>,
    /// Per cell: its volume inside the part, mm³ (Σ_i a_i b_ij · e³).
    pub cell_volume: Vec<f64>,
}

/// A solved super-element model.
#[derive(Clone, Debug)]
pub struct SuperSolution {
    /// fᵀu, N·mm.
    pub compliance: f64,
    /// Per super element: u_iᵀ K₀ u_i at unit scale (its energy over its scale).
    pub unit_energy: Vec<f64>,
    /// The voxel solution (displacements, stats).
    pub solution: fem::Solution,
}

impl SuperModel {
    /// The super elements of `lattice` in the part of signed distance `sdf`, with `load`
    /// applied (its first material, or `material` if it names none).
    pub fn new(
        lattice: &Lattice,
        sdf: &Grid3<f32>,
        load: &LoadCase,
        material: Material,
        o: &SuperOptions,
    ) -> Result<SuperModel, crate::OctetError> {
        let f = &lattice.frame;
        let e = 2.0 * f.b.x * o.edge_per_w;
        let (lo_mm, hi_mm) = (
            sdf.origin.as_dvec3(),
            sdf.origin.as_dvec3()
                + DVec3::from_array(sdf.dims.map(|d| (d - 1) as f64)) * sdf.spacing as f64,
        );
        // Anchored on q = 0: origin = frame origin + e·⌊(lo − frame origin)/e⌋.
        let origin = f.origin + ((lo_mm - f.origin) / e).floor() * e;
        let dims = [0, 1, 2].map(|a| (((hi_mm[a] - origin[a]) / e).ceil() as usize).max(1));
        let n = o.samples.max(1);
        let per = (n * n * n) as f64;
        let cells: usize = dims.iter().product();
        let lists: Vec<(f64, Vec<(u32, f64)>)> = (0..cells)
            .into_par_iter()
            .map(|c| {
                let (i, j, k) = (c % dims[0], c / dims[0] % dims[1], c / (dims[0] * dims[1]));
                let mut w: Vec<(u32, f64)> = Vec::new();
                let mut inside = 0usize;
                for s in 0..n * n * n {
                    let (si, sj, sk) = (s % n, s / n % n, s / (n * n));
                    let p = origin
                        + DVec3::new(
                            i as f64 + (si as f64 + 0.5) / n as f64,
                            j as f64 + (sj as f64 + 0.5) / n as f64,
                            k as f64 + (sk as f64 + 0.5) / n as f64,
                        ) * e;
                    if sdf.eval(p.as_vec3()) >= 0.0 {
                        continue;
                    }
                    let Some(l) = lattice.leaf_at(f.to_q(p)) else {
                        continue;
                    };
                    inside += 1;
                    match w.iter_mut().find(|(c, _)| *c == l as u32) {
                        Some(x) => x.1 += 1.0 / per,
                        None => w.push((l as u32, 1.0 / per)),
                    }
                }
                w.sort_unstable_by_key(|x| x.0);
                (inside as f64 / per, w)
            })
            .collect();
        let mut starts = Vec::with_capacity(cells + 1);
        let mut weights = Vec::new();
        let mut a = Vec::with_capacity(cells);
        let mut cell_volume = vec![0.0; lattice.leaves.len()];
        for (ai, w) in lists {
            starts.push(weights.len() as u32);
            for &(l, x) in &w {
                cell_volume[l as usize] += x * e * e * e;
            }
            weights.extend(w);
            a.push(ai);
        }
        starts.push(weights.len() as u32);
        let mut model = VoxelModel::solid(dims, e, material);
        model.origin = origin.to_array();
        model.material = a.iter().map(|&x| (x > 0.0) as u8).collect();
        if model.material.iter().all(|&m| m == 0) {
            return Err(crate::OctetError::Empty);
        }
        load.apply(&mut model)?;
        Ok(SuperModel {
            model,
            a,
            starts,
            weights,
            cell_volume,
        })
    }

    /// The (cell, a_i·b_ij) pairs of super element i.
    pub fn weights(&self, i: usize) -> &[(u32, f64)] {
        &self.weights[self.starts[i] as usize..self.starts[i + 1] as usize]
    }

    /// ρ_i = a_i Σ_j b_ij x_j per super element (eq. 15's factor on K₀).
    pub fn density(&self, x: &[f64]) -> Vec<f64> {
        (0..self.a.len())
            .map(|i| {
                self.weights(i)
                    .iter()
                    .map(|&(j, w)| w * x[j as usize])
                    .sum()
            })
            .collect()
    }

    /// Solves eq. 15's model for cell volume fractions `x`, PCG started from `guess` (a
    /// displacement of this model, e.g. the last iteration's: the grid is the same, only
    /// the scales move) or from zero; the stopping rule is the same either way.
    pub fn solve(
        &mut self,
        x: &[f64],
        o: &SolveOptions,
        guess: Option<&[f64]>,
    ) -> Result<SuperSolution, crate::OctetError> {
        let rho = self.density(x);
        self.model.stiffness_scale = rho
            .iter()
            .zip(&self.model.material)
            .map(|(&r, &m)| if m == 0 { 1.0 } else { r.max(RHO_MIN) })
            .collect();
        let sol = fem::solve_from(&self.model, o, guess)?;
        let unit_energy: Vec<f64> = sol
            .element_energies(&self.model)
            .iter()
            .zip(&self.model.stiffness_scale)
            .map(|(e, s)| e / s)
            .collect();
        Ok(SuperSolution {
            compliance: sol.compliance,
            unit_energy,
            solution: sol,
        })
    }

    /// Per cell: −∂C/∂x_j = Σ_i a_i b_ij u_iᵀK₀u_i (eq. 16's cell compliance, see the module
    /// docs).
    pub fn cell_sensitivity(&self, unit_energy: &[f64]) -> Vec<f64> {
        let mut s = vec![0.0; self.cell_volume.len()];
        for (i, &en) in unit_energy.iter().enumerate() {
            for &(j, w) in self.weights(i) {
                s[j as usize] += w * en;
            }
        }
        s
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lattice::LatticeOptions;
    use crate::solid::distance_grid;
    use geom::bvh::MeshBvh;

    /// Bottom held, 0.05 MPa pressing the top.
    pub(crate) fn press() -> LoadCase {
        LoadCase::from_json(
            r#"{ "supports": [{ "name": "floor", "region": { "halfspace": { "point": [0, 0, 0.01], "normal": [0, 0, -1] } }, "fix": ["x", "y", "z"] }],
                 "loads": [{ "name": "top", "region": "all", "facing": { "direction": [0, 0, 1], "angle_deg": 5 }, "pressure_MPa": 0.05 }] }"#,
            "test",
        )
        .unwrap()
    }

    fn cube(s: f32, samples: usize, edge_per_w: f64) -> (Lattice, SuperModel) {
        let bvh = MeshBvh::new(geom::Mesh::cube(s));
        let lat = Lattice::new(&bvh, &LatticeOptions::default());
        let sdf = distance_grid(&bvh, 0.5, 1.0, 2.0);
        let m = SuperModel::new(
            &lat,
            &sdf,
            &press(),
            Material::new("m", 1000.0, 0.3),
            &SuperOptions {
                samples,
                edge_per_w,
            },
        )
        .unwrap();
        (lat, m)
    }

    #[test]
    fn aligned_shares_are_a_third_seven_24ths_and_a_24th() {
        let (_, m) = cube(8.0, 24, 0.5);
        // A super element in the middle of the cube: 1 × 1 × 1 mm at (3..4, 3..4, 3..4).
        let [ox, oy, oz] = m.model.origin;
        let i = m.model.element(
            (3.0 - ox) as usize,
            (3.0 - oy) as usize,
            (3.0 - oz) as usize,
        );
        assert_eq!(m.a[i], 1.0);
        let mut w: Vec<f64> = m.weights(i).iter().map(|x| x.1).collect();
        w.sort_by(|a, b| b.total_cmp(a));
        let want = [1.0 / 3.0, 7.0 / 24.0, 7.0 / 24.0, 1.0 / 24.0, 1.0 / 24.0];
        assert_eq!(w.len(), 5, "{w:?}");
        for (g, t) in w.iter().zip(want) {
            assert!((g - t).abs() < 0.01, "{w:?} vs {want:?}");
        }
        assert!((w.iter().sum::<f64>() - 1.0).abs() < 1e-12);
    }

    /// All cells solid: every super element of the cube is K₀, so the model is the solid
    /// material's voxel model; a uniform x scales it as eq. 14 (K = x·K₀, compliance / x).
    #[test]
    fn all_solid_is_the_solid_and_uniform_x_scales_as_eq_14() {
        let (lat, mut m) = cube(8.0, 4, 1.0);
        let n = lat.leaves.len();
        let solid = m.solve(&vec![1.0; n], &tight(), None).unwrap();
        let mut plain = m.model.clone();
        plain.stiffness_scale.clear();
        let reference = fem::solve(&plain, &tight()).unwrap();
        assert!(
            (solid.compliance / reference.compliance - 1.0).abs() < 1e-12,
            "{} vs {}",
            solid.compliance,
            reference.compliance
        );
        assert!(
            m.model
                .stiffness_scale
                .iter()
                .zip(&m.model.material)
                .all(|(&s, &mm)| mm == 0 || s == 1.0)
        );
        let x = 0.35;
        let half = m.solve(&vec![x; n], &tight(), None).unwrap();
        assert!(
            (half.compliance * x / reference.compliance - 1.0).abs() < 1e-8,
            "{} vs {}",
            half.compliance * x,
            reference.compliance
        );
        // Σ_j x_j · (−∂C/∂x_j) = C for the linear model (C is homogeneous of degree −1 in x).
        let s = m.cell_sensitivity(&half.unit_energy);
        let sum: f64 = s.iter().map(|v| v * x).sum();
        assert!(
            (sum / half.compliance - 1.0).abs() < 1e-6,
            "{sum} vs {}",
            half.compliance
        );
        let vol: f64 = m.cell_volume.iter().sum();
        assert!((vol - 512.0).abs() < 1e-9, "{vol}");
    }

    fn tight() -> SolveOptions {
        SolveOptions {
            tol: 1e-10,
            ..Default::default()
        }
    }
}
