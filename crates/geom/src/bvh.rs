//! Solid queries on a mesh through a BVH (obvhs): closest points, plane sections, the inside
//! test and the generalised winding number.

use crate::mesh::{Aabb, Mesh};
use crate::section::Section;
use glam::{DVec3, Vec3, Vec3A};
use obvhs::bvh2::Bvh2;
use obvhs::triangle::Triangle;
use std::f64::consts::PI;

/// Clusters farther than this many radii use their dipole (first-order) expansion: at 3 the
/// truncation error stays below 0.05 on the test models, far from the 0.5 that decides inside.
const WINDING_BETA: f64 = 3.0;

/// A mesh with its BVH and per-node winding-number moments.
pub struct MeshBvh {
    mesh: Mesh,
    tris: Vec<Triangle>,
    bvh: Bvh2,
    /// Per BVH node: area-weighted centroid, vector area Σ ½(b−a)×(c−a), and radius.
    moments: Vec<(DVec3, DVec3, f64)>,
}

/// The closest point of the mesh to a query.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Closest {
    /// Distance from the query to `point`, mm.
    pub distance: f32,
    /// The closest point on the surface, mm.
    pub point: Vec3,
    /// The index of the triangle it lies on.
    pub triangle: u32,
}

impl MeshBvh {
    /// Builds the BVH over the mesh's triangles and the moments of the fast winding number;
    /// the mesh is kept, unchanged.
    pub fn new(mesh: Mesh) -> MeshBvh {
        let tris: Vec<Triangle> = (0..mesh.triangles.len())
            .map(|t| {
                let [a, b, c] = mesh.corners(t).map(Vec3A::from);
                Triangle {
                    v0: a,
                    v1: b,
                    v2: c,
                }
            })
            .collect();
        let bvh = obvhs::bvh2::builder::build_bvh2_from_tris(
            &tris,
            obvhs::BvhBuildParams::medium_build(),
            &mut std::time::Duration::default(),
        );
        let mut s = MeshBvh {
            mesh,
            tris,
            bvh,
            moments: Vec::new(),
        };
        s.moments = vec![(DVec3::ZERO, DVec3::ZERO, 0.0); s.bvh.nodes.len()];
        if !s.bvh.nodes.is_empty() {
            s.fill_moments(0);
        }
        s
    }

    /// The mesh the BVH was built on.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    fn leaf_prims(&self, node: usize) -> impl Iterator<Item = usize> + '_ {
        let n = &self.bvh.nodes[node];
        let r = n.first_index as usize..(n.first_index + n.prim_count) as usize;
        self.bvh.primitive_indices[r].iter().map(|&i| i as usize)
    }

    /// Bottom-up moments for the fast winding number (Barill et al. 2018, first order).
    fn fill_moments(&mut self, node: usize) -> (f64, DVec3, DVec3) {
        let n = self.bvh.nodes[node];
        let (area, weighted, vec_area) = if n.is_leaf() {
            let mut acc = (0.0, DVec3::ZERO, DVec3::ZERO);
            for t in self.leaf_prims(node).collect::<Vec<_>>() {
                let [a, b, c] = self.mesh.corners(t).map(|v| v.as_dvec3());
                let va = 0.5 * (b - a).cross(c - a);
                let ar = va.length();
                acc.0 += ar;
                acc.1 += ar * (a + b + c) / 3.0;
                acc.2 += va;
            }
            acc
        } else {
            let l = self.fill_moments(n.first_index as usize);
            let r = self.fill_moments(n.first_index as usize + 1);
            (l.0 + r.0, l.1 + r.1, l.2 + r.2)
        };
        let bb = n.aabb();
        let c = if area > 0.0 {
            weighted / area
        } else {
            DVec3::from(Vec3::from(bb.center()))
        };
        let (lo, hi) = (Vec3::from(bb.min).as_dvec3(), Vec3::from(bb.max).as_dvec3());
        let radius = (c - lo).abs().max((hi - c).abs()).length();
        self.moments[node] = (c, vec_area, radius);
        (area, weighted, vec_area)
    }

    /// Indices of the triangles whose box meets `b`.
    fn triangles_in(&self, b: Aabb) -> Vec<usize> {
        let mut out = Vec::new();
        let q = obvhs::aabb::Aabb::new(b.min.into(), b.max.into());
        self.bvh.aabb_traverse(q, |bvh, node| {
            let n = &bvh.nodes[node as usize];
            for i in n.first_index..n.first_index + n.prim_count {
                let t = bvh.primitive_indices[i as usize] as usize;
                if self.tris[t].aabb().intersect_aabb(&q) {
                    out.push(t);
                }
            }
            true
        });
        out.sort_unstable(); // deterministic order for callers
        out
    }

    /// The exact section of the mesh by the plane z = `z` (mm).
    pub fn section(&self, z: f64) -> Section {
        let b = self.mesh.bounds();
        let zf = z as f32;
        let slab = Aabb {
            min: Vec3::new(b.min.x, b.min.y, zf.next_down()),
            max: Vec3::new(b.max.x, b.max.y, zf.next_up()),
        };
        Section::new(&self.mesh, self.triangles_in(slab), z)
    }

    /// Signed depth of q under the surface (negative outside) and the outward unit normal at
    /// the closest point, when the surface is within `r`: what a structure near the surface
    /// (a foam's frame, a shell) needs. On the surface itself, the triangle's normal.
    pub fn surface_near(&self, q: Vec3, r: f32) -> Option<(f32, Vec3)> {
        let c = self.closest(q, r)?;
        let tri = self.mesh().triangle_normal(c.triangle as usize);
        if c.distance <= 1e-6 * (1.0 + q.abs().max_element()) {
            return Some((0.0, tri));
        }
        // Towards the closest point is outward from inside; from outside the depth is
        // negative and the normal points back.
        let v = (c.point - q) / c.distance;
        Some(if v.dot(tri) >= 0.0 {
            (c.distance, v)
        } else {
            (-c.distance, -v)
        })
    }

    /// The closest point of the mesh to `p` within `max_dist` (exact, f32).
    pub fn closest(&self, p: Vec3, max_dist: f32) -> Option<Closest> {
        self.closest_with(p, max_dist, &mut Vec::new())
    }

    /// [`Self::closest`] with a caller-owned traversal stack (no allocation per query).
    /// A triangle at exactly `max_dist` is found, so a known triangle's distance is a valid bound.
    pub(crate) fn closest_with(
        &self,
        p: Vec3,
        max_dist: f32,
        stack: &mut Vec<(f32, u32)>,
    ) -> Option<Closest> {
        if self.bvh.nodes.is_empty() {
            return None;
        }
        let pa = Vec3A::from(p);
        let mut best_d2 = max_dist * max_dist;
        let mut best: Option<(Vec3A, u32)> = None;
        stack.clear();
        stack.push((box_dist2(self.bvh.nodes[0].aabb(), pa), 0));
        while let Some((d2, node)) = stack.pop() {
            if d2 > best_d2 {
                continue;
            }
            let n = &self.bvh.nodes[node as usize];
            if n.is_leaf() {
                for i in n.first_index..n.first_index + n.prim_count {
                    let t = self.bvh.primitive_indices[i as usize];
                    let q = closest_on_triangle(&self.tris[t as usize], pa);
                    let d2 = (q - pa).length_squared();
                    if d2 < best_d2 || (best.is_none() && d2 <= best_d2) {
                        best_d2 = d2;
                        best = Some((q, t));
                    }
                }
            } else {
                let (l, r) = (n.first_index, n.first_index + 1);
                let dl = box_dist2(self.bvh.nodes[l as usize].aabb(), pa);
                let dr = box_dist2(self.bvh.nodes[r as usize].aabb(), pa);
                // Nearer child on top of the stack.
                let (near, far) = if dl <= dr {
                    ((dl, l), (dr, r))
                } else {
                    ((dr, r), (dl, l))
                };
                if far.0 <= best_d2 {
                    stack.push(far);
                }
                if near.0 <= best_d2 {
                    stack.push(near);
                }
            }
        }
        best.map(|(q, t)| Closest {
            distance: best_d2.sqrt(),
            point: q.into(),
            triangle: t,
        })
    }

    /// Appends to `out` every triangle whose box lies within `max_dist` of box `b`, with that
    /// box-to-box distance: a lower bound of the triangle's distance to any point of `b`.
    pub(crate) fn triangles_near_box(&self, b: Aabb, max_dist: f32, out: &mut Vec<(f32, u32)>) {
        if self.bvh.nodes.is_empty() {
            return;
        }
        let q = obvhs::aabb::Aabb::new(b.min.into(), b.max.into());
        let max2 = max_dist * max_dist;
        let mut stack = vec![0u32];
        while let Some(node) = stack.pop() {
            let n = &self.bvh.nodes[node as usize];
            if box_box_dist2(n.aabb(), &q) > max2 {
                continue;
            }
            if n.is_leaf() {
                for i in n.first_index..n.first_index + n.prim_count {
                    let t = self.bvh.primitive_indices[i as usize];
                    let d2 = box_box_dist2(&self.tris[t as usize].aabb(), &q);
                    if d2 <= max2 {
                        out.push((d2.sqrt(), t));
                    }
                }
            } else {
                stack.push(n.first_index);
                stack.push(n.first_index + 1);
            }
        }
    }

    /// Triangle `t` as the BVH stores it.
    pub(crate) fn triangle(&self, t: u32) -> &Triangle {
        &self.tris[t as usize]
    }

    /// Signed count of the surface crossings of the ray from `p` along +x: +1 where it leaves
    /// through a face, −1 where it enters. For a closed mesh it is the winding number of `p`.
    /// Ties (the ray through an edge or vertex) are broken by symbolic perturbation of `p`,
    /// evaluated identically for both faces of an edge, so no crossing is lost or doubled.
    fn ray_winding(&self, p: DVec3) -> i32 {
        let mut w = 0;
        if self.bvh.nodes.is_empty() {
            return 0;
        }
        let (py, pz) = (p.y as f32, p.z as f32);
        let mut stack = vec![0u32];
        while let Some(node) = stack.pop() {
            let n = &self.bvh.nodes[node as usize];
            let b = n.aabb();
            // The box must span p's (y, z) (with one ulp of slack) and reach past p.x.
            if b.min.y > py.next_up()
                || b.max.y < py.next_down()
                || b.min.z > pz.next_up()
                || b.max.z < pz.next_down()
                || (b.max.x as f64) < p.x
            {
                continue;
            }
            if n.is_leaf() {
                for i in n.first_index..n.first_index + n.prim_count {
                    w += self.crossing(self.bvh.primitive_indices[i as usize] as usize, p);
                }
            } else {
                stack.push(n.first_index);
                stack.push(n.first_index + 1);
            }
        }
        w
    }

    /// ±1 if the +x ray from `p` crosses triangle `t` (sign of the normal's x), else 0.
    fn crossing(&self, t: usize, p: DVec3) -> i32 {
        let ids = self.mesh.triangles[t];
        let v = ids.map(|i| self.mesh.positions[i as usize].as_dvec3());
        let mut s = [0.0f64; 3];
        let mut sign = [0i32; 3];
        for e in 0..3 {
            let (u, w) = (e, (e + 1) % 3);
            let flip = ids[u] > ids[w];
            let (a, b) = if flip { (v[w], v[u]) } else { (v[u], v[w]) };
            let (dy, dz) = (b.y - a.y, b.z - a.z);
            let o = dy * (p.z - a.z) - dz * (p.y - a.y);
            // p perturbed by (ε, ε²) in (y, z): the sign of o + dy·ε² − dz·ε.
            let sg = if o != 0.0 {
                o.signum()
            } else if dz != 0.0 {
                -dz.signum()
            } else {
                dy.signum()
            } as i32;
            s[e] = if flip { -o } else { o };
            sign[e] = if flip { -sg } else { sg };
        }
        if sign[0] == 0 || sign[0] != sign[1] || sign[1] != sign[2] {
            return 0;
        }
        // Barycentric x at (p.y, p.z): the weight of a vertex is its opposite edge's orientation.
        let sum = s[0] + s[1] + s[2];
        let x = if sum != 0.0 {
            (s[1] * v[0].x + s[2] * v[1].x + s[0] * v[2].x) / sum
        } else {
            (v[0].x + v[1].x + v[2].x) / 3.0
        };
        if x > p.x { sign[0] } else { 0 }
    }

    /// Robust inside test for a closed mesh (`p` in mm): the signed count of the surface
    /// crossings of the +x ray from `p` is non-zero. Ties (the ray through an edge or a
    /// vertex) are broken by symbolic perturbation, alike for both faces of an edge, so no
    /// crossing is lost or doubled.
    pub fn inside(&self, p: Vec3) -> bool {
        self.ray_winding(p.as_dvec3()) != 0
    }

    /// The first hit of the ray from `origin` along the unit `dir` within (`t_min`, `t_max`)
    /// mm: its distance and triangle. What visibility needs (is a surface point seen from a
    /// direction?): obvhs's closest-hit traversal with its Möller–Trumbore test.
    pub fn ray_hit(&self, origin: Vec3, dir: Vec3, t_min: f32, t_max: f32) -> Option<(f32, u32)> {
        if self.bvh.nodes.is_empty() {
            return None;
        }
        let ray = obvhs::ray::Ray::new(origin.into(), dir.into(), t_min, t_max);
        let mut hit = obvhs::ray::RayHit::none();
        self.bvh
            .ray_traverse(ray, &mut hit, |r, i| {
                let t = self.bvh.primitive_indices[i] as usize;
                self.tris[t].intersect(r)
            })
            .then(|| (hit.t, self.bvh.primitive_indices[hit.primitive_id as usize]))
    }

    /// Signed distance from `p` to the surface, mm: the exact closest-point distance, negative
    /// where [`Self::inside`] holds (+∞ for a mesh without triangles).
    pub fn signed_distance(&self, p: Vec3) -> f32 {
        let d = self
            .closest(p, f32::INFINITY)
            .map_or(f32::INFINITY, |c| c.distance);
        if self.inside(p) { -d } else { d }
    }

    /// Generalised winding number (Jacobson et al. 2013), hierarchical: clusters seen from
    /// farther than `WINDING_BETA` (3) radii use their dipole moment (Barill et al. 2018); near
    /// triangles are summed exactly. ≈1 inside a closed outward mesh, ≈0 outside.
    pub fn winding_number(&self, p: Vec3) -> f64 {
        if self.bvh.nodes.is_empty() {
            return 0.0;
        }
        let p = p.as_dvec3();
        let mut w = 0.0;
        let mut stack = vec![0usize];
        while let Some(node) = stack.pop() {
            let (c, va, r) = self.moments[node];
            let d = c - p;
            let dl = d.length();
            if dl > WINDING_BETA * r {
                w += d.dot(va) / (4.0 * PI * dl * dl * dl);
                continue;
            }
            let n = &self.bvh.nodes[node];
            if n.is_leaf() {
                w += self
                    .leaf_prims(node)
                    .map(|t| solid_angle(self.mesh.corners(t), p))
                    .sum::<f64>()
                    / (4.0 * PI);
            } else {
                stack.push(n.first_index as usize);
                stack.push(n.first_index as usize + 1);
            }
        }
        w
    }
}

/// Exact winding number by summing every triangle's solid angle (the reference).
pub fn winding_number_brute(mesh: &Mesh, p: Vec3) -> f64 {
    let p = p.as_dvec3();
    (0..mesh.triangles.len())
        .map(|t| solid_angle(mesh.corners(t), p))
        .sum::<f64>()
        / (4.0 * PI)
}

/// Signed solid angle of a triangle seen from `p` (Van Oosterom & Strackee 1983).
fn solid_angle(tri: [Vec3; 3], p: DVec3) -> f64 {
    let [a, b, c] = tri.map(|v| v.as_dvec3() - p);
    let (la, lb, lc) = (a.length(), b.length(), c.length());
    let num = a.dot(b.cross(c));
    let den = la * lb * lc + a.dot(b) * lc + b.dot(c) * la + c.dot(a) * lb;
    2.0 * num.atan2(den)
}

fn box_box_dist2(a: &obvhs::aabb::Aabb, b: &obvhs::aabb::Aabb) -> f32 {
    let d = (a.min - b.max).max(b.min - a.max).max(Vec3A::ZERO);
    d.length_squared()
}

pub(crate) fn box_dist2(b: &obvhs::aabb::Aabb, p: Vec3A) -> f32 {
    let d = (b.min - p).max(p - b.max).max(Vec3A::ZERO);
    d.length_squared()
}

/// Closest point on a triangle (Ericson, Real-Time Collision Detection §5.1.5).
pub(crate) fn closest_on_triangle(t: &Triangle, p: Vec3A) -> Vec3A {
    let (a, b, c) = (t.v0, t.v1, t.v2);
    let (ab, ac, ap) = (b - a, c - a, p - a);
    let (d1, d2) = (ab.dot(ap), ac.dot(ap));
    if d1 <= 0.0 && d2 <= 0.0 {
        return a;
    }
    let bp = p - b;
    let (d3, d4) = (ab.dot(bp), ac.dot(bp));
    if d3 >= 0.0 && d4 <= d3 {
        return b;
    }
    let vc = d1 * d4 - d3 * d2;
    if vc <= 0.0 && d1 >= 0.0 && d3 <= 0.0 {
        return a + ab * (d1 / (d1 - d3));
    }
    let cp = p - c;
    let (d5, d6) = (ab.dot(cp), ac.dot(cp));
    if d6 >= 0.0 && d5 <= d6 {
        return c;
    }
    let vb = d5 * d2 - d1 * d6;
    if vb <= 0.0 && d2 >= 0.0 && d6 <= 0.0 {
        return a + ac * (d2 / (d2 - d6));
    }
    let va = d3 * d6 - d5 * d4;
    if va <= 0.0 && (d4 - d3) >= 0.0 && (d5 - d6) >= 0.0 {
        return b + (c - b) * ((d4 - d3) / ((d4 - d3) + (d5 - d6)));
    }
    let denom = 1.0 / (va + vb + vc);
    a + ab * (vb * denom) + ac * (vc * denom)
}

/// Closest distance from `p` to any triangle, by checking them all (the reference).
pub fn closest_distance_brute(mesh: &Mesh, p: Vec3) -> f32 {
    let pa = Vec3A::from(p);
    (0..mesh.triangles.len())
        .map(|t| {
            let [a, b, c] = mesh.corners(t).map(Vec3A::from);
            (closest_on_triangle(
                &Triangle {
                    v0: a,
                    v1: b,
                    v2: c,
                },
                pa,
            ) - pa)
                .length_squared()
        })
        .fold(f32::INFINITY, f32::min)
        .sqrt()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tests_support::cube;

    #[test]
    fn closest_and_inside_on_a_cube() {
        let bvh = MeshBvh::new(cube(2.0));
        let c = bvh
            .closest(Vec3::new(1.0, 1.0, 5.0), f32::INFINITY)
            .unwrap();
        assert_eq!((c.distance, c.point), (3.0, Vec3::new(1.0, 1.0, 2.0)));
        assert!(bvh.closest(Vec3::new(1.0, 1.0, 5.0), 2.9).is_none());
        assert!(bvh.inside(Vec3::splat(1.0)) && !bvh.inside(Vec3::splat(2.5)));
        assert_eq!(bvh.signed_distance(Vec3::new(1.0, 1.0, 0.5)), -0.5);
    }

    /// Rays onto the 2 mm cube [0, 2]³: down onto the top face at 3 mm, out through a side
    /// from inside at 0.5 mm, away from it nothing, and nothing beyond `t_max`.
    #[test]
    fn rays_hit_the_first_face_in_their_way() {
        let bvh = MeshBvh::new(cube(2.0));
        let (t, tri) = bvh
            .ray_hit(Vec3::new(1.1, 0.7, 5.0), -Vec3::Z, 0.0, f32::INFINITY)
            .unwrap();
        assert!((t - 3.0).abs() < 1e-6, "{t}");
        assert!(bvh.mesh().triangle_normal(tri as usize).z > 0.99);
        let (t, _) = bvh
            .ray_hit(Vec3::new(1.5, 1.2, 0.9), Vec3::X, 0.0, f32::INFINITY)
            .unwrap();
        assert!((t - 0.5).abs() < 1e-6, "{t}");
        assert!(
            bvh.ray_hit(Vec3::new(1.0, 1.0, 5.0), Vec3::Z, 0.0, f32::INFINITY)
                .is_none()
        );
        assert!(
            bvh.ray_hit(Vec3::new(1.1, 0.7, 5.0), -Vec3::Z, 0.0, 2.5)
                .is_none()
        );
    }
}
