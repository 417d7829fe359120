//! The self-supporting check of §4.1.4, measured on an output mesh (not on the field): of the
//! facets inside the part (the channel walls on both sides, and the shell's inner side; the
//! part's own outer surface, which the channel does not change, is left out), those whose
//! subtended angle acos(n_z) to the build direction +z exceeds 145° overhang; overhanging
//! facets that share a vertex form a region, and a region under 16 × 16 mm² = 256 mm² is
//! self-supporting (the paper's FDM tolerance). What remains violates.
//!
//! The facets and regions are [`geom::overhang::overhangs`] (shared with octet's check, which
//! applies a bridge rule instead of an area rule). [`print_mesh`] extracts the print (shell
//! and channel walls, inside the part) by marching cubes for the report; the check takes any
//! mesh, e.g. the one `--export-mesh` wrote.

use crate::field::TpmsField;
use geom::Mesh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::grid::Grid3;
use serde::Serialize;

/// The rule's values.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OverhangOptions {
    /// The largest subtended angle a facet may make with +z, degrees (§4.1.4, FDM).
    /// Default value: 145.
    pub limit_deg: f64,
    /// Regions smaller than this are self-supporting, mm² (§4.1.4: 16 mm × 16 mm).
    /// Default value: 256.
    pub tolerance_mm2: f64,
}

impl Default for OverhangOptions {
    fn default() -> Self {
        OverhangOptions {
            limit_deg: 145.0,
            tolerance_mm2: 256.0,
        }
    }
}

/// What the check measured.
#[derive(Clone, Copy, Debug, Default, Serialize, PartialEq)]
pub struct Overhang {
    /// Area of the counted facets that face down (n_z < 0), mm².
    pub downward_mm2: f64,
    /// Area of those past the limit angle, mm².
    pub overhanging_mm2: f64,
    /// Overhanging regions.
    pub regions: usize,
    /// Regions of at least the tolerance area: the ones that need support.
    pub violating_regions: usize,
    /// Their area, mm².
    pub violating_mm2: f64,
    /// The largest region's area (mm²) and the centre of its box (mm): where to look.
    pub largest: Option<(f64, [f32; 3])>,
}

/// Measures `mesh` by the rule `o`; facets count where `counted(centroid)` holds.
pub fn measure(mesh: &Mesh, o: &OverhangOptions, counted: &dyn Fn(Vec3) -> bool) -> Overhang {
    let g = geom::overhang::overhangs(mesh, o.limit_deg.to_radians(), counted);
    let mut out = Overhang {
        downward_mm2: g.downward_mm2,
        overhanging_mm2: g.overhanging_mm2,
        regions: g.regions.len(),
        ..Default::default()
    };
    for r in &g.regions {
        if out.largest.is_none_or(|l| r.area_mm2 > l.0) {
            out.largest = Some((r.area_mm2, r.centre()));
        }
        if r.area_mm2 >= o.tolerance_mm2 {
            out.violating_regions += 1;
            out.violating_mm2 += r.area_mm2;
        }
    }
    out
}

/// The print of `print` (shell and channel walls) inside the part whose signed distance
/// (negative inside) `sdf` samples, as a mesh: marching cubes on `voxel` mm over `sdf`'s box.
/// Nodes more than two voxels outside the part take the distance alone: max(print, d) is
/// positive there and at every neighbour (d is 1-Lipschitz), so no edge from them crosses
/// the surface and the mesh is the same; most of a part's box is outside it, and the print
/// field is the costly one.
pub fn print_mesh(print: &TpmsField, sdf: &Grid3<f32>, voxel: f32) -> Mesh {
    let solid = |p: Vec3| {
        let d = sdf.eval(p);
        if d > 2.0 * voxel {
            d
        } else {
            print.eval(p).max(d)
        }
    };
    let lo = sdf.origin;
    let size = sdf.spacing * (Vec3::from(sdf.dims.map(|n| n as f32)) - 1.0);
    let dims = size
        .to_array()
        .map(|s| ((s / voxel).ceil() as usize + 1).max(2));
    geom::isosurface::extract_field(&solid, lo, voxel, dims, 0.0)
}

/// The facets to count on a print mesh: deeper than half the shell under the part's surface
/// (the part's own outer faces lie at depth 0, every channel wall and the shell's inner side
/// at least a shell deep).
pub fn interior(sdf: &Grid3<f32>, shell_mm: f32) -> impl Fn(Vec3) -> bool + '_ {
    move |p| sdf.eval(p) < -0.5 * shell_mm
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Two closed cavities in a 40 mm box: a 20 mm one (its 400 mm² ceiling violates) and a
    /// 10 mm one (100 mm², under the 256 mm² tolerance: self-supporting); walls and floors
    /// face sideways or up; the box's own faces are left out.
    #[test]
    fn ceilings_over_the_tolerance_violate_and_smaller_ones_do_not() {
        let mut m = Mesh::cube(40.0);
        for (s, at) in [(20.0, 5.0), (10.0, 28.0)] {
            let mut void = Mesh::cube(s);
            void.positions
                .iter_mut()
                .for_each(|p| *p += Vec3::splat(at));
            void.flip();
            m.append(&void);
        }
        let interior = |p: Vec3| p.min_element() > 1.0 && p.max_element() < 39.0;
        let o = measure(&m, &OverhangOptions::default(), &interior);
        assert!((o.downward_mm2 - 500.0).abs() < 1e-3, "{o:?}");
        assert!((o.overhanging_mm2 - 500.0).abs() < 1e-3, "{o:?}");
        assert_eq!((o.regions, o.violating_regions), (2, 1), "{o:?}");
        assert!((o.violating_mm2 - 400.0).abs() < 1e-3, "{o:?}");
        let (area, at) = o.largest.unwrap();
        assert!((area - 400.0).abs() < 1e-3);
        assert_eq!(at, [15.0, 15.0, 25.0]);
        // A ceiling tilted 40° from horizontal (subtended angle 140°) is within the limit.
        let tilt = 40f32.to_radians();
        let turn = |p: Vec3, a: f32| {
            let (y, z) = (p.y - 20.0, p.z - 20.0);
            Vec3::new(
                p.x,
                20.0 + y * a.cos() - z * a.sin(),
                20.0 + y * a.sin() + z * a.cos(),
            )
        };
        let mut t = m.clone();
        t.positions.iter_mut().for_each(|p| *p = turn(*p, tilt));
        let inner = |p: Vec3| interior(turn(p, -tilt));
        let o = measure(&t, &OverhangOptions::default(), &inner);
        // The ceilings (500 mm²) and the walls that faced −y (500 mm²) face down now.
        assert!((o.downward_mm2 - 1000.0).abs() < 1e-2, "{o:?}");
        assert_eq!(o.regions, 0, "{o:?}");
    }
}
