//! Overhanging facets of a printed mesh and the regions they form: what the self-supporting
//! checks of the methods measure on their output meshes (octet's eq. 1 and 3, tpms's §4.1.4),
//! each with its own rule for which regions may stay (octet: bridges narrower than ε_max;
//! tpms: regions under 16 × 16 mm²).
//!
//! The build direction is +z. A facet of unit normal n overhangs when the subtended angle
//! acos(n_z) between its normal and the build direction exceeds the limit (for a limit of
//! 90° + α, the facet leans more than α past vertical). Overhanging facets that share a
//! vertex form a region.

use crate::Mesh;
use glam::Vec3;

/// An overhanging region: its facets' area and their extents.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverhangRegion {
    /// Area, mm².
    pub area_mm2: f64,
    /// Least coordinates along x, y, (x + y)/√2 and (x − y)/√2, mm.
    pub lo: [f32; 4],
    /// Largest coordinates along the same axes, mm.
    pub hi: [f32; 4],
    /// Least and largest z, mm.
    pub z: [f32; 2],
}

impl OverhangRegion {
    /// The horizontal width: the least of its extents along x, y and the two diagonals, mm
    /// (what a bridge spans).
    pub fn width_mm(&self) -> f64 {
        (0..4)
            .map(|k| self.hi[k] - self.lo[k])
            .fold(f32::INFINITY, f32::min) as f64
    }

    /// The centre of its box, mm: where to look.
    pub fn centre(&self) -> [f32; 3] {
        [
            0.5 * (self.lo[0] + self.hi[0]),
            0.5 * (self.lo[1] + self.hi[1]),
            0.5 * (self.z[0] + self.z[1]),
        ]
    }
}

/// The downward and overhanging facets of a mesh, and the regions of the overhanging ones.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Overhangs {
    /// Area of the counted facets that face down (n_z < 0), mm².
    pub downward_mm2: f64,
    /// Area of those that overhang, mm².
    pub overhanging_mm2: f64,
    /// The overhanging regions, in a deterministic order (by their least vertex index).
    pub regions: Vec<OverhangRegion>,
}

/// The overhangs of `mesh` beyond the subtended angle `limit_rad` (between a facet's normal
/// and +z); facets count only where `counted(centroid)` holds (e.g. inside the part, leaving
/// out its own outer surface).
pub fn overhangs(mesh: &Mesh, limit_rad: f64, counted: &dyn Fn(Vec3) -> bool) -> Overhangs {
    let nt = mesh.triangles.len();
    let limit = limit_rad.cos();
    let mut over = vec![false; nt];
    let mut area = vec![0.0f64; nt];
    let mut out = Overhangs::default();
    for t in 0..nt {
        let [a, b, c] = mesh.corners(t);
        let cr = (b - a).cross(c - a);
        let len = cr.length();
        if len == 0.0 || !counted((a + b + c) / 3.0) {
            continue;
        }
        let nz = (cr.z / len) as f64;
        area[t] = 0.5 * len as f64;
        if nz < 0.0 {
            out.downward_mm2 += area[t];
        }
        if nz < limit - 1e-9 {
            over[t] = true;
            out.overhanging_mm2 += area[t];
        }
    }
    // Regions: union-find over the vertices of overhanging facets.
    let mut parent: Vec<u32> = (0..mesh.positions.len() as u32).collect();
    fn find(p: &mut [u32], mut x: u32) -> u32 {
        while p[x as usize] != x {
            p[x as usize] = p[p[x as usize] as usize];
            x = p[x as usize];
        }
        x
    }
    for t in (0..nt).filter(|&t| over[t]) {
        let [a, b, c] = mesh.triangles[t];
        for (u, v) in [(a, b), (b, c)] {
            let (ru, rv) = (find(&mut parent, u), find(&mut parent, v));
            if ru != rv {
                parent[ru as usize] = rv;
            }
        }
    }
    let mut regions: std::collections::BTreeMap<u32, OverhangRegion> = Default::default();
    for t in (0..nt).filter(|&t| over[t]) {
        let root = find(&mut parent, mesh.triangles[t][0]);
        let e = regions.entry(root).or_insert(OverhangRegion {
            area_mm2: 0.0,
            lo: [f32::INFINITY; 4],
            hi: [f32::NEG_INFINITY; 4],
            z: [f32::INFINITY, f32::NEG_INFINITY],
        });
        for p in mesh.corners(t) {
            let d = [
                p.x,
                p.y,
                (p.x + p.y) / 2f32.sqrt(),
                (p.x - p.y) / 2f32.sqrt(),
            ];
            for k in 0..4 {
                e.lo[k] = e.lo[k].min(d[k]);
                e.hi[k] = e.hi[k].max(d[k]);
            }
            e.z = [e.z[0].min(p.z), e.z[1].max(p.z)];
        }
        e.area_mm2 += area[t];
    }
    out.regions = regions.into_values().collect();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 mm box with a closed 12 mm cavity: the cavity's ceiling (144 mm², 12 mm wide) is
    /// the one overhanging region past 145°; its walls face sideways, its floor up; the box's
    /// own faces are left out.
    #[test]
    fn a_cavitys_flat_ceiling_is_one_overhanging_region() {
        let mut m = Mesh::cube(20.0);
        let mut void = Mesh::cube(12.0);
        void.positions
            .iter_mut()
            .for_each(|p| *p += Vec3::splat(4.0));
        void.flip();
        m.append(&void);
        let interior = |p: Vec3| p.min_element() > 1.0 && p.max_element() < 19.0;
        let o = overhangs(&m, 145f64.to_radians(), &interior);
        assert!((o.downward_mm2 - 144.0).abs() < 1e-3, "{o:?}");
        assert!((o.overhanging_mm2 - 144.0).abs() < 1e-3, "{o:?}");
        assert_eq!(o.regions.len(), 1);
        let r = o.regions[0];
        assert!((r.area_mm2 - 144.0).abs() < 1e-3);
        assert!((r.width_mm() - 12.0).abs() < 1e-5, "{r:?}");
        assert_eq!(r.centre(), [10.0, 10.0, 16.0]);
        // Nothing counted: nothing found.
        let o = overhangs(&m, 145f64.to_radians(), &|_| false);
        assert_eq!(o, Overhangs::default());
    }
}
