//! Ray–mesh picking (which point of the surface is under the cursor): Möller–Trumbore on
//! every triangle, in parallel. Meshes here are tens of thousands of triangles; one pick is
//! a millisecond or so, well within a frame.

use geom::glam::Vec3;
use rayon::prelude::*;

/// Where a ray meets a triangle: the ray parameter t and the barycentric (u, v) of the hit
/// (weights 1 − u − v, u, v on the corners a, b, c); both faces count.
pub fn ray_triangle(o: Vec3, d: Vec3, [a, b, c]: [Vec3; 3]) -> Option<(f32, f32, f32)> {
    let (e1, e2) = (b - a, c - a);
    let p = d.cross(e2);
    let det = e1.dot(p);
    if det.abs() <= f32::EPSILON * e1.length() * e2.length() * d.length() {
        return None;
    }
    let inv = 1.0 / det;
    let s = o - a;
    let u = s.dot(p) * inv;
    if !(-1e-6..=1.0 + 1e-6).contains(&u) {
        return None;
    }
    let q = s.cross(e1);
    let v = d.dot(q) * inv;
    if v < -1e-6 || u + v > 1.0 + 1e-6 {
        return None;
    }
    Some((e2.dot(q) * inv, u, v))
}

/// The surface point a ray meets first.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// Ray parameter (distance along a unit direction), mm.
    pub t: f32,
    /// The triangle.
    pub triangle: u32,
    /// The point, mm.
    pub point: Vec3,
}

/// The first hit of the ray `o + t·d` (t > 0) on `mesh`, if any.
pub fn pick(mesh: &geom::Mesh, o: Vec3, d: Vec3) -> Option<Hit> {
    mesh.triangles
        .par_iter()
        .enumerate()
        .filter_map(|(i, _)| {
            let (t, _, _) = ray_triangle(o, d, mesh.corners(i))?;
            (t > 0.0).then_some(Hit {
                t,
                triangle: i as u32,
                point: o + t * d,
            })
        })
        .min_by(|a, b| a.t.total_cmp(&b.t).then(a.triangle.cmp(&b.triangle)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_down_the_axis_hits_the_cube_top_first() {
        let mesh = geom::Mesh::cube(10.0);
        let b = mesh.bounds();
        let top = b.max.z;
        let c = b.center();
        let hit = pick(&mesh, Vec3::new(c.x + 0.3, c.y - 0.2, 100.0), -Vec3::Z).expect("hits");
        assert!((hit.point.z - top).abs() < 1e-4, "{hit:?}");
        assert!(pick(&mesh, Vec3::new(1e3, 0.0, 100.0), -Vec3::Z).is_none());
    }
}
