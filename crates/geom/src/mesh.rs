//! Indexed triangle meshes in millimetres, and their exact integral properties.

use glam::{DVec3, Vec3};
use std::collections::HashMap;

/// An indexed triangle mesh. Positions are in millimetres; triangles are counter-clockwise
/// seen from outside (outward normals) once the mesh has been validated.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Mesh {
    /// Vertex positions, mm.
    pub positions: Vec<Vec3>,
    /// Triangles as indices into `positions`.
    pub triangles: Vec<[u32; 3]>,
}

/// Axis-aligned box in millimetres.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Aabb {
    /// The lower corner, mm.
    pub min: Vec3,
    /// The upper corner, mm.
    pub max: Vec3,
}

impl Aabb {
    /// The box of no points (min +∞, max −∞): the start of a fold over points.
    pub(crate) const EMPTY: Aabb = Aabb {
        min: Vec3::INFINITY,
        max: Vec3::NEG_INFINITY,
    };

    /// The smallest box holding the points (min +∞, max −∞ for none).
    pub fn from_points<'a>(points: impl IntoIterator<Item = &'a Vec3>) -> Aabb {
        points.into_iter().fold(Aabb::EMPTY, |b, p| Aabb {
            min: b.min.min(*p),
            max: b.max.max(*p),
        })
    }
    /// The extent along each axis, mm.
    pub fn size(&self) -> Vec3 {
        self.max - self.min
    }
    /// The centre, mm.
    pub fn center(&self) -> Vec3 {
        0.5 * (self.min + self.max)
    }
}

impl Mesh {
    /// A mesh of the given positions (mm) and triangles (indices into them), as they are:
    /// not checked, welded or validated.
    pub fn new(positions: Vec<Vec3>, triangles: Vec<[u32; 3]>) -> Mesh {
        Mesh {
            positions,
            triangles,
        }
    }

    /// The three corners of triangle `t`.
    #[inline]
    pub fn corners(&self, t: usize) -> [Vec3; 3] {
        let [a, b, c] = self.triangles[t];
        [
            self.positions[a as usize],
            self.positions[b as usize],
            self.positions[c as usize],
        ]
    }

    /// Unit normal of triangle t (outward for a well-oriented mesh; zero if degenerate).
    pub fn triangle_normal(&self, t: usize) -> Vec3 {
        let [a, b, c] = self.corners(t);
        (b - a).cross(c - a).normalize_or_zero()
    }

    /// The bounding box of the vertices, mm (also of unused ones).
    pub fn bounds(&self) -> Aabb {
        Aabb::from_points(&self.positions)
    }

    /// Signed volume (mm³) by the divergence theorem, accumulated in f64; positive for
    /// outward-oriented closed meshes.
    pub fn signed_volume(&self) -> f64 {
        // Relative to the box centre, so large offsets do not cost precision.
        let c = self.bounds().center().as_dvec3();
        self.triangles
            .iter()
            .map(|&[a, b, cc]| {
                let p = |i: u32| self.positions[i as usize].as_dvec3() - c;
                p(a).dot(p(b).cross(p(cc)))
            })
            .sum::<f64>()
            / 6.0
    }

    /// Surface area (mm²), in f64.
    pub fn area(&self) -> f64 {
        (0..self.triangles.len())
            .map(|t| triangle_area(self.corners(t)))
            .sum()
    }

    /// Applies `p ↦ p·scale` (unit conversion).
    pub fn scale(&mut self, scale: f64) {
        for p in &mut self.positions {
            *p = (p.as_dvec3() * scale).as_vec3();
        }
    }

    /// Reverses every triangle (turns an inside-out mesh the right way).
    pub fn flip(&mut self) {
        for t in &mut self.triangles {
            t.swap(1, 2);
        }
    }

    /// Merges vertices with bit-identical coordinates (STL is a triangle soup; OBJ and glTF
    /// files are often split at UV seams) and drops vertices no triangle uses.
    /// Deterministic: new indices follow first use.
    pub fn weld(&mut self) {
        let mut map: HashMap<[u32; 3], u32> = HashMap::with_capacity(self.positions.len());
        let mut positions = Vec::with_capacity(self.positions.len());
        for t in &mut self.triangles {
            for i in t.iter_mut() {
                let p = self.positions[*i as usize];
                // -0.0 and 0.0 are the same point.
                let key = (p + Vec3::ZERO).to_array().map(f32::to_bits);
                *i = *map.entry(key).or_insert_with(|| {
                    positions.push(p);
                    (positions.len() - 1) as u32
                });
            }
        }
        self.positions = positions;
    }

    /// The axis cube [0, s]³ (12 outward-oriented triangles): a test and calibration solid.
    pub fn cube(s: f32) -> Mesh {
        let p = (0..8)
            .map(|i| Vec3::new((i & 1) as f32, ((i >> 1) & 1) as f32, ((i >> 2) & 1) as f32) * s)
            .collect();
        let q = |a, b, c, d| [[a, b, c], [a, c, d]];
        let t = [
            q(0, 2, 3, 1),
            q(4, 5, 7, 6),
            q(0, 1, 5, 4),
            q(2, 6, 7, 3),
            q(0, 4, 6, 2),
            q(1, 3, 7, 5),
        ]
        .concat();
        Mesh::new(p, t)
    }

    /// This mesh with every edge longer than `max_edge` (mm) split at its midpoint, round after
    /// round until none is, each triangle cut by its split edges into 2, 3 or 4 with its
    /// orientation: the same surface (area and enclosed volume to rounding) with shared edges
    /// still shared, so a value per vertex interpolated over it stays continuous. Use it where
    /// values at vertices must sample the surface finely (a CAD part's long facets).
    /// A `max_edge` that is not positive, or a position that is not finite, leaves the mesh
    /// as it is.
    pub fn refined(&self, max_edge: f32) -> Mesh {
        let mut m = self.clone();
        // Not finite, an edge never gets short: nothing to refine towards.
        let finite = m.positions.iter().all(|p| p.is_finite());
        if max_edge.is_nan() || max_edge <= 0.0 || !finite {
            return m;
        }
        let long = |m: &Mesh, a: u32, b: u32| {
            m.positions[a as usize].distance(m.positions[b as usize]) > max_edge
        };
        loop {
            // The midpoint of each long edge, numbered in first-met order (deterministic).
            let mut mid: HashMap<(u32, u32), u32> = HashMap::new();
            let mut positions = m.positions.clone();
            for t in &m.triangles {
                for k in 0..3 {
                    let (a, b) = (t[k], t[(k + 1) % 3]);
                    if long(&m, a, b) {
                        mid.entry((a.min(b), a.max(b))).or_insert_with(|| {
                            let p = 0.5 * (m.positions[a as usize] + m.positions[b as usize]);
                            positions.push(p);
                            (positions.len() - 1) as u32
                        });
                    }
                }
            }
            if mid.is_empty() {
                return m;
            }
            let mut triangles = Vec::with_capacity(4 * m.triangles.len());
            for &t in &m.triangles {
                // e_k = (v_k, v_k+1) and its midpoint, if split.
                let at = |k: usize| {
                    let (a, b) = (t[k % 3], t[(k + 1) % 3]);
                    mid.get(&(a.min(b), a.max(b))).copied()
                };
                let split = [at(0), at(1), at(2)];
                let v = |k: usize| t[k % 3];
                match split {
                    [Some(m0), Some(m1), Some(m2)] => triangles.extend([
                        [v(0), m0, m2],
                        [m0, v(1), m1],
                        [m2, m1, v(2)],
                        [m0, m1, m2],
                    ]),
                    [None, None, None] => triangles.push(t),
                    _ => {
                        let n = split.iter().flatten().count();
                        // Rotate so e_r is split and, with two, e_r+1 is too.
                        let r = (0..3)
                            .find(|&r| {
                                split[r].is_some() && (n == 1 || split[(r + 1) % 3].is_some())
                            })
                            .expect("a split edge");
                        let m0 = split[r].expect("split");
                        let (a, b, c) = (v(r), v(r + 1), v(r + 2));
                        if n == 1 {
                            triangles.extend([[a, m0, c], [m0, b, c]]);
                        } else {
                            let m1 = split[(r + 1) % 3].expect("split");
                            triangles.push([m0, b, m1]);
                            // The quad a, m0, m1, c by its shorter diagonal.
                            let d = |i: u32, j: u32| {
                                positions[i as usize].distance(positions[j as usize])
                            };
                            if d(a, m1) <= d(m0, c) {
                                triangles.extend([[a, m0, m1], [a, m1, c]]);
                            } else {
                                triangles.extend([[a, m0, c], [m0, m1, c]]);
                            }
                        }
                    }
                }
            }
            m = Mesh {
                positions,
                triangles,
            };
        }
    }

    /// Appends another mesh.
    pub fn append(&mut self, other: &Mesh) {
        let off = self.positions.len() as u32;
        self.positions.extend_from_slice(&other.positions);
        self.triangles
            .extend(other.triangles.iter().map(|t| t.map(|i| i + off)));
    }

    /// Removes triangles whose area is zero or that repeat a vertex; returns how many.
    pub(crate) fn drop_degenerate(&mut self) -> usize {
        let before = self.triangles.len();
        let pos = &self.positions;
        self.triangles.retain(|&t| !is_degenerate(pos, t));
        before - self.triangles.len()
    }
}

pub(crate) fn is_degenerate(pos: &[Vec3], [a, b, c]: [u32; 3]) -> bool {
    a == b || b == c || a == c || {
        let [p, q, r] = [a, b, c].map(|i| pos[i as usize].as_dvec3());
        (q - p).cross(r - p) == DVec3::ZERO
    }
}

/// The area of a triangle given by its corners, mm², computed in f64.
pub fn triangle_area([a, b, c]: [Vec3; 3]) -> f64 {
    let (a, b, c) = (a.as_dvec3(), b.as_dvec3(), c.as_dvec3());
    0.5 * (b - a).cross(c - a).length()
}

/// Small meshes for unit tests.
#[cfg(test)]
pub(crate) mod tests_support {
    /// The axis cube [0, s]³, outward-oriented.
    pub(crate) fn cube(s: f32) -> super::Mesh {
        super::Mesh::cube(s)
    }
}

#[cfg(test)]
mod tests {
    use super::tests_support::cube;
    use super::*;

    #[test]
    fn cube_volume_area_and_flip() {
        let mut m = cube(2.0);
        assert!((m.signed_volume() - 8.0).abs() < 1e-12);
        assert!((m.area() - 24.0).abs() < 1e-12);
        m.flip();
        assert!((m.signed_volume() + 8.0).abs() < 1e-12);
    }

    #[test]
    fn weld_merges_soup() {
        let c = cube(1.0);
        let mut soup = Mesh::default();
        for t in 0..c.triangles.len() {
            let n = soup.positions.len() as u32;
            soup.positions.extend(c.corners(t));
            soup.triangles.push([n, n + 1, n + 2]);
        }
        soup.weld();
        assert_eq!(soup.positions.len(), 8);
        assert!((soup.signed_volume() - 1.0).abs() < 1e-12);
    }

    /// Refinement keeps the surface and its closedness, and leaves short edges alone.
    #[test]
    fn refined_splits_every_long_edge_and_keeps_the_surface() {
        let c = Mesh::cube(20.0);
        assert_eq!(c.refined(30.0), c);
        assert_eq!(c.refined(f32::NAN), c);
        let mut far = c.clone();
        far.positions[0].x = f32::INFINITY;
        assert_eq!(far.refined(3.0), far);
        let r = c.refined(3.0);
        assert!(
            r.triangles.len() > 12 * 16,
            "{} triangles",
            r.triangles.len()
        );
        assert!((r.area() - 2400.0).abs() < 1e-9 * 2400.0, "{}", r.area());
        assert!((r.signed_volume() - 8000.0).abs() < 1e-9 * 8000.0);
        // Every edge short, every directed edge met once and its reverse once (closed, no
        // T-junction, oriented).
        let mut directed = HashMap::new();
        for t in &r.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                assert!(r.positions[a as usize].distance(r.positions[b as usize]) <= 3.0);
                *directed.entry((a, b)).or_insert(0) += 1;
            }
        }
        for (&(a, b), &n) in &directed {
            assert_eq!((n, directed.get(&(b, a))), (1, Some(&1)), "edge {a}–{b}");
        }
        // A part whose facets are already short is unchanged.
        let fine = c.refined(3.0);
        assert_eq!(fine.refined(3.0), fine);
    }
}
