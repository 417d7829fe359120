//! Self-support of the channel walls (§4.1.4, eq. 6): find the overhangs of the walls —
//! facets whose subtended angle to the build direction +z exceeds 145°, in regions of at
//! least 16 × 16 mm² (smaller ones print unsupported, the paper's FDM tolerance) — and lower
//! the z amplitude there, γ := γ(1 − kM), M the mask (eq. 3) of the zero-set nodes under the
//! violating regions, until none is left or the steps run out.
//!
//! The detection is on the channel as designed: its boundary extracted by marching cubes on
//! the labelling grid and turned to face out of the print (into the channel), so a facet
//! facing down is the underside of a wall over the channel. Facets within a shell and a
//! voxel of the part's surface are the shell's, whose shape is the part's, and are left out.
//! The output mesh is measured independently by [`crate::overhang`].

use crate::connect::LabelGrid;
use crate::field::{Design, Surface, TpmsField};
use crate::overhang::{Overhang, OverhangOptions};
use geom::Mesh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::grid::Grid3;

/// The correction's values.
#[derive(Clone, Copy, Debug)]
pub struct SupportOptions {
    /// k of eq. 6. Default value: 0.2 (the paper's Fig. 5).
    pub k: f32,
    /// Steps of eq. 6 at most, each one extraction and check. Default value: 8.
    pub max_steps: usize,
    /// γ is not lowered below this (γ → 0 flattens the surface into vertical tubes along z).
    /// Default value: 0.2.
    pub min_gamma: f32,
    /// The overhang rule (145°, 256 mm²).
    pub rule: OverhangOptions,
}

impl Default for SupportOptions {
    fn default() -> Self {
        SupportOptions {
            k: 0.2,
            max_steps: 8,
            min_gamma: 0.2,
            rule: OverhangOptions::default(),
        }
    }
}

/// What the correction found and left.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct SupportFix {
    /// The walls' overhangs before the correction.
    pub before: Overhang,
    /// After it.
    pub after: Overhang,
    /// Steps of eq. 6 taken.
    pub steps: usize,
}

/// The channel's boundary on the labelling grid (padded by one voxel of outside, so closed),
/// oriented to face out of the print: into the channel.
pub fn channel_walls(grid: &LabelGrid, channel: &TpmsField) -> Mesh {
    let dims = grid.dims.map(|n| n + 2);
    let mut m = geom::isosurface::extract_field(
        channel,
        grid.origin - Vec3::splat(grid.h),
        grid.h,
        dims,
        0.0,
    );
    m.flip();
    m
}

/// The facets of the walls proper: deeper than the shell and one voxel (`voxel` mm) under the
/// part's surface, whose signed distance `sdf` samples.
pub fn walls_only(sdf: &Grid3<f32>, shell_mm: f32, voxel: f32) -> impl Fn(Vec3) -> bool + '_ {
    move |p| sdf.eval(p) < -(shell_mm + voxel)
}

/// The walls' overhangs of `channel` by rule `o`, and the violating regions' boxes (least and
/// largest x, y, z, mm).
pub fn wall_overhangs(
    grid: &LabelGrid,
    channel: &TpmsField,
    sdf: &Grid3<f32>,
    shell_mm: f32,
    o: &OverhangOptions,
) -> (Overhang, Vec<[Vec3; 2]>) {
    let mesh = channel_walls(grid, channel);
    let counted = walls_only(sdf, shell_mm, grid.h);
    let all = geom::overhang::overhangs(&mesh, o.limit_deg.to_radians(), &counted);
    let boxes = all
        .regions
        .iter()
        .filter(|r| r.area_mm2 >= o.tolerance_mm2)
        .map(|r| {
            [
                Vec3::new(r.lo[0], r.lo[1], r.z[0]),
                Vec3::new(r.hi[0], r.hi[1], r.z[1]),
            ]
        })
        .collect();
    (crate::overhang::measure(&mesh, o, &counted), boxes)
}

/// Eq. 6: while the walls of the channel of `design` (made by `channel`) have violating
/// overhangs, γ := γ(1 − kM) with M the mask of the zero-set nodes within a design cell of
/// their boxes.
pub fn correct(
    design: &mut Design,
    surface: Surface,
    grid: &LabelGrid,
    sdf: &Grid3<f32>,
    shell_mm: f32,
    channel: &dyn Fn(&Design) -> TpmsField,
    o: &SupportOptions,
) -> SupportFix {
    let mut fix = SupportFix::default();
    for step in 0..=o.max_steps {
        let (found, boxes) = wall_overhangs(grid, &channel(design), sdf, shell_mm, &o.rule);
        if step == 0 {
            fix.before = found;
        }
        fix.after = found;
        if boxes.is_empty() || step == o.max_steps {
            break;
        }
        let on = crate::masks::on_zero_set(surface, design);
        let g = &design.period;
        let [nx, ny, _] = g.dims;
        let reach = Vec3::splat(g.spacing);
        let controls: Vec<usize> = (0..g.data.len())
            .filter(|&e| {
                let p = g.point(e % nx, e / nx % ny, e / (nx * ny));
                on[e]
                    && design.gamma[e] > o.min_gamma
                    && boxes
                        .iter()
                        .any(|[lo, hi]| p.cmpge(*lo - reach).all() && p.cmple(*hi + reach).all())
            })
            .collect();
        if controls.is_empty() {
            break;
        }
        let m = crate::masks::mask(g, &controls);
        for (gm, &mk) in design.gamma.iter_mut().zip(&m) {
            *gm = (*gm * (1.0 - o.k * mk)).max(o.min_gamma.min(*gm));
        }
        fix.steps += 1;
    }
    fix
}

#[cfg(test)]
mod tests {
    use super::*;
    use geom::bvh::MeshBvh;

    /// A uniform Schwarz P of period 100 mm is horizontal at its saddles (x, y, z) =
    /// (0, P/2, P/4): the walls about the one inside a 40 mm box overhang on about
    /// π(0.11·P)² ≈ 390 mm² (|n_z| > cos 35° within 0.7·γ·P/2π of it), over the 256 mm²
    /// tolerance. Eq. 6 lowers γ there until no region is over it — on the channel as
    /// designed and on the print's mesh (shell and walls, marching cubes at 0.5 mm, the walls
    /// only) alike.
    #[test]
    fn lowering_gamma_removes_the_wide_overhangs_of_a_long_period() {
        let mut box40 = Mesh::cube(40.0);
        box40
            .positions
            .iter_mut()
            .for_each(|p| *p += Vec3::new(-20.0, 30.0, 5.0));
        let bvh = MeshBvh::new(box40);
        let (shell, wall) = (0.8, 0.8);
        let sdf = crate::infill::distance_grid(&bvh, 0.5, shell + 2.0);
        let labels = LabelGrid::new(&bvh, 0.8);
        let n = 23;
        let mut d = Design {
            period: Grid3::filled(Vec3::new(-22.0, 28.0, 3.0), 2.0, [n; 3], 100.0f32),
            gamma: vec![1.0; n * n * n],
            width: vec![2.0; n * n * n],
        };
        let s = Surface::SchwarzP;
        let make = |d: &Design| crate::design::fields(s, d, &sdf, shell, wall);
        let on_mesh = |d: &Design| {
            let mesh = crate::overhang::print_mesh(&make(d).1, &sdf, 0.5);
            crate::overhang::measure(
                &mesh,
                &OverhangOptions::default(),
                &walls_only(&sdf, shell, 0.5),
            )
        };
        let before = on_mesh(&d);
        assert!(before.violating_regions >= 1, "{before:?}");
        let fix = correct(
            &mut d,
            s,
            &labels,
            &sdf,
            shell,
            &|d| make(d).0,
            &SupportOptions::default(),
        );
        assert!(
            fix.before.violating_regions >= 1 && fix.steps >= 1,
            "{fix:?}"
        );
        assert_eq!(fix.after.violating_regions, 0, "{fix:?}");
        let after = on_mesh(&d);
        assert_eq!(after.violating_regions, 0, "{after:?}");
        // γ fell most at the saddle, less towards the box's corner (σ = 25 mm reaches it).
        let g = &d.period;
        let saddle = crate::masks::nearest_node(g, Vec3::new(0.0, 50.0, 25.0));
        let least = d.gamma.iter().fold(1.0f32, |a, &b| a.min(b));
        assert!(
            d.gamma[saddle] < least + 0.02,
            "{} {least}",
            d.gamma[saddle]
        );
        assert!(
            d.gamma[0] > d.gamma[saddle] + 0.05,
            "{} {}",
            d.gamma[0],
            d.gamma[saddle]
        );
        eprintln!(
            "{fix:?}\n{before:?}\n{after:?}\nγ {} .. {}",
            d.gamma[saddle], d.gamma[0]
        );
    }
}
