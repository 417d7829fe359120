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

/// Measures `mesh`: facets count as interior when `interior(centroid)` holds. The facets and
/// their regions are [`geom::overhang::overhangs`] at the subtended angle 90° + α; this adds
/// the bridge rule.
pub fn measure(mesh: &Mesh, alpha: f64, eps_max: f64, interior: &dyn Fn(Vec3) -> bool) -> Overhang {
    let o = geom::overhang::overhangs(mesh, std::f64::consts::FRAC_PI_2 + alpha, interior);
    let mut out = Overhang {
        downward_mm2: o.downward_mm2,
        overhanging_mm2: o.overhanging_mm2,
        regions: o.regions.len(),
        ..Default::default()
    };
    for r in &o.regions {
        let width = r.width_mm();
        if out.widest.is_none_or(|w| width > w.0) {
            out.widest = Some((width, r.centre()));
        }
        if width >= eps_max {
            out.wide_regions += 1;
            out.violating_mm2 += r.area_mm2;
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
