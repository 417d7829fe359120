//! The clipping plane's cut, capped: the mesh's exact section by the plane
//! (`geom::section`, through `MeshBvh::section`) as constraint edges of a constrained Delaunay
//! triangulation (`spade`), keeping the triangles whose centroid the section encloses
//! (non-zero winding), so holes stay open.
//!
//! The plane is axis-aligned: x, y or z = `offset`. For x and y the mesh is first turned by a
//! cyclic permutation of its coordinates (an even permutation: orientation is kept), so one
//! z-section code serves all three.

use geom::bvh::MeshBvh;
use geom::glam::{DVec2, Vec3};
use spade::{ConstrainedDelaunayTriangulation, Point2, Triangulation};

/// The axis the clipping plane is perpendicular to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// x = offset.
    X,
    /// y = offset.
    Y,
    /// z = offset.
    Z,
}

impl Axis {
    /// The axis' index (0, 1, 2).
    pub fn index(self) -> usize {
        match self {
            Axis::X => 0,
            Axis::Y => 1,
            Axis::Z => 2,
        }
    }

    /// A point in the permuted frame where this axis is z.
    fn to_frame(self, p: Vec3) -> Vec3 {
        match self {
            Axis::Z => p,
            Axis::X => Vec3::new(p.y, p.z, p.x),
            Axis::Y => Vec3::new(p.z, p.x, p.y),
        }
    }

    /// Back from the permuted frame: (u, v) on the plane at `offset`.
    fn back_from_frame(self, u: f64, v: f64, offset: f64) -> Vec3 {
        let (u, v, w) = (u as f32, v as f32, offset as f32);
        match self {
            Axis::Z => Vec3::new(u, v, w),
            Axis::X => Vec3::new(w, u, v),
            Axis::Y => Vec3::new(v, w, u),
        }
    }
}

/// A mesh prepared for cuts perpendicular to one axis.
pub struct Cutter {
    axis: Axis,
    bvh: MeshBvh,
}

impl Cutter {
    /// Prepares `mesh` for cuts perpendicular to `axis`.
    pub fn new(mesh: &geom::Mesh, axis: Axis) -> Cutter {
        let mut m = mesh.clone();
        for p in &mut m.positions {
            *p = axis.to_frame(*p);
        }
        Cutter {
            axis,
            bvh: MeshBvh::new(m),
        }
    }

    /// The axis it cuts along.
    pub fn axis(&self) -> Axis {
        self.axis
    }

    /// The cap's triangles at `offset` (mm along the axis), in model coordinates, wound so
    /// that they face +axis.
    pub fn cap(&self, offset: f64) -> Vec<[Vec3; 3]> {
        let section = self.bvh.section(offset);
        triangulate(&section.segments)
            .into_iter()
            .map(|t| t.map(|p| self.axis.back_from_frame(p.x, p.y, offset)))
            .collect()
    }
}

/// Winding number of the closed, oriented segments around p.
fn winding(segments: &[[DVec2; 2]], p: DVec2) -> i32 {
    let mut w = 0;
    for &[a, b] in segments {
        if a.y <= p.y {
            if b.y > p.y && (b - a).perp_dot(p - a) > 0.0 {
                w += 1;
            }
        } else if b.y <= p.y && (b - a).perp_dot(p - a) < 0.0 {
            w -= 1;
        }
    }
    w
}

/// The triangles (counter-clockwise) of the region the oriented `segments` enclose.
pub fn triangulate(segments: &[[DVec2; 2]]) -> Vec<[DVec2; 3]> {
    let mut cdt: ConstrainedDelaunayTriangulation<Point2<f64>> =
        ConstrainedDelaunayTriangulation::new();
    for &[a, b] in segments {
        if a == b {
            continue;
        }
        let (Ok(ha), Ok(hb)) = (
            cdt.insert(Point2::new(a.x, a.y)),
            cdt.insert(Point2::new(b.x, b.y)),
        ) else {
            continue;
        };
        if ha != hb && cdt.can_add_constraint(ha, hb) {
            cdt.add_constraint(ha, hb);
        }
    }
    cdt.inner_faces()
        .filter_map(|f| {
            let [a, b, c] = f.positions().map(|p| DVec2::new(p.x, p.y));
            let centroid = (a + b + c) / 3.0;
            (winding(segments, centroid) != 0).then_some([a, b, c])
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn area(t: &[[DVec2; 3]]) -> f64 {
        t.iter()
            .map(|[a, b, c]| 0.5 * (*b - *a).perp_dot(*c - *a))
            .sum()
    }

    #[test]
    fn a_square_with_a_hole_is_capped_around_the_hole() {
        let sq = |s: f64, ccw: bool| {
            let p = [
                DVec2::new(-s, -s),
                DVec2::new(s, -s),
                DVec2::new(s, s),
                DVec2::new(-s, s),
            ];
            (0..4)
                .map(|i| {
                    if ccw {
                        [p[i], p[(i + 1) % 4]]
                    } else {
                        [p[(i + 1) % 4], p[i]]
                    }
                })
                .collect::<Vec<_>>()
        };
        let mut segs = sq(2.0, true);
        segs.extend(sq(1.0, false));
        let tris = triangulate(&segs);
        assert!((area(&tris) - 12.0).abs() < 1e-9, "{}", area(&tris));
    }

    #[test]
    fn the_cube_cut_in_each_axis_is_capped_with_its_section_area() {
        let mesh = geom::Mesh::cube(10.0);
        for axis in [Axis::X, Axis::Y, Axis::Z] {
            let cap = Cutter::new(&mesh, axis).cap(4.0);
            let a: f64 = cap
                .iter()
                .map(|[a, b, c]| 0.5 * (*b - *a).cross(*c - *a).length() as f64)
                .sum();
            assert!((a - 100.0).abs() < 1e-3, "{axis:?}: {a}");
            assert!(
                cap.iter()
                    .flatten()
                    .all(|p| (p[axis.index()] - 4.0).abs() < 1e-5)
            );
        }
    }
}
