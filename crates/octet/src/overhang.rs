//! The self-supporting check of a printed mesh (eq. 1, 3): of the facets that face down
//! inside the part (cavities and the shell's inner side; the part's own outer surface, which
//! the infill does not change, is left out), the share of area that overhangs more than α
//! and is not a bridge shorter than ε_max.
//!
//! A facet of unit normal n overhangs when acos(n_z) > π/2 + α. Overhanging facets that share
//! a vertex form a region; a region whose horizontal width (the least of its extents along
//! x, y and the two diagonals) is below ε_max is a bridge, printable across.

use geom::Mesh;
use geom::glam::Vec3;
use serde::Serialize;

/// What the check measured.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Overhang {
    /// Area of the interior facets that face down (n_z < 0), mm².
    pub downward_mm2: f64,
    /// Area of those that overhang more than α, mm².
    pub overhanging_mm2: f64,
    /// Area of the overhanging regions wider than ε_max, mm².
    pub violating_mm2: f64,
    /// violating / downward, %.
    pub violation_percent: f64,
    /// Overhanging regions found, and how many of them are wider than ε_max.
    pub regions: usize,
    /// Regions wider than ε_max.
    pub wide_regions: usize,
    /// The widest region's width (mm) and the centre of its box (mm): where to look.
    pub widest: Option<(f64, [f32; 3])>,
}

/// An overhanging region's extents along x, y, (x ± y)/√2 and z, and its area.
struct Region {
    lo: [f32; 4],
    hi: [f32; 4],
    area: f64,
    z: [f32; 2],
}

/// Measures `mesh`: facets count as interior when `interior(centroid)` holds.
pub fn measure(mesh: &Mesh, alpha: f64, eps_max: f64, interior: &dyn Fn(Vec3) -> bool) -> Overhang {
    let nt = mesh.triangles.len();
    let limit = -(alpha.sin());
    let mut over = vec![false; nt];
    let mut out = Overhang::default();
    let mut area = vec![0.0f64; nt];
    for t in 0..nt {
        let [a, b, c] = mesh.corners(t);
        let cr = (b - a).cross(c - a);
        let len = cr.length();
        if len == 0.0 || !interior((a + b + c) / 3.0) {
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
    // Regions: union-find over vertices of overhanging facets.
    let nv = mesh.positions.len();
    let mut parent: Vec<u32> = (0..nv as u32).collect();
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
    // Per region: extents along x, y, x + y, x − y, and area.
    let mut regions: std::collections::HashMap<u32, Region> = Default::default();
    for t in (0..nt).filter(|&t| over[t]) {
        let root = find(&mut parent, mesh.triangles[t][0]);
        let e = regions.entry(root).or_insert(Region {
            lo: [f32::INFINITY; 4],
            hi: [f32::NEG_INFINITY; 4],
            area: 0.0,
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
        e.area += area[t];
    }
    out.regions = regions.len();
    let mut keys: Vec<u32> = regions.keys().copied().collect();
    keys.sort_unstable();
    for key in keys {
        let Region { lo, hi, area: a, z } = &regions[&key];
        let width = (0..4).map(|k| hi[k] - lo[k]).fold(f32::INFINITY, f32::min) as f64;
        if out.widest.is_none_or(|w| width > w.0) {
            let c = [
                0.5 * (lo[0] + hi[0]),
                0.5 * (lo[1] + hi[1]),
                0.5 * (z[0] + z[1]),
            ];
            out.widest = Some((width, c));
        }
        if width >= eps_max {
            out.wide_regions += 1;
            out.violating_mm2 += a;
        }
    }
    out.violation_percent = if out.downward_mm2 > 0.0 {
        100.0 * out.violating_mm2 / out.downward_mm2
    } else {
        0.0
    };
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 20 mm box with a closed 12 mm cubic cavity: the cavity's ceiling (144 mm², flat,
    /// 12 mm wide) violates; the cavity's walls and floor face sideways or up; the box's own
    /// faces are left out as exterior. With ε_max above 12 mm it is a bridge.
    #[test]
    fn a_wide_flat_ceiling_violates_and_a_narrow_one_bridges() {
        let mut m = Mesh::cube(20.0);
        let mut void = Mesh::cube(12.0);
        void.positions
            .iter_mut()
            .for_each(|p| *p += Vec3::splat(4.0));
        void.flip();
        m.append(&void);
        let interior = |p: Vec3| p.min_element() > 1.0 && p.max_element() < 19.0;
        let o = measure(&m, std::f64::consts::FRAC_PI_4, 5.0, &interior);
        assert!((o.downward_mm2 - 144.0).abs() < 1e-3, "{o:?}");
        assert!((o.violation_percent - 100.0).abs() < 1e-9, "{o:?}");
        assert_eq!((o.regions, o.wide_regions), (1, 1));
        let o = measure(&m, std::f64::consts::FRAC_PI_4, 13.0, &interior);
        assert_eq!(o.violation_percent, 0.0, "{o:?}");
        // A flat ceiling (n_z = −1) overhangs at any α below 90°.
        let o = measure(&m, 89f64.to_radians(), 5.0, &interior);
        assert_eq!(
            o.violation_percent, 100.0,
            "a flat ceiling overhangs even at 89°: {o:?}"
        );
    }
}
