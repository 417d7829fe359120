//! §4.3's entry hole and vents on a 20 mm cube's uniform Schwarz P channels (P = 8 mm and
//! 16 mm, W = 2 mm), with the tpms infill's speck rule: a flood fill from the entry hole
//! reaches every voxel of its channel component, every local maximum of the bored channel's
//! injected components along gravity lies in a bore or within the 40° shaking cone of an
//! opening of its component, and no speck is bored.

use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use geom::grid::Grid3;
use tpms::connect::{LabelGrid, label, speck_voxels};
use tpms::field::{Design, Surface};
use tpms::injection::{Injection, InjectionOptions, Opening, covers, maxima, plan, voxel_of};

#[test]
fn the_entry_fills_its_component_and_every_maximum_is_vented() {
    for period in [8.0, 16.0] {
        check(uniform(period), None);
    }
}

fn uniform(period: f32) -> Design {
    Design::uniform(Vec3::splat(-1.0), Vec3::splat(21.0), period, 2.0)
}

/// A channel only within 5 mm of the cube's centre (widths 0 elsewhere): no inward axis
/// reaches it within a wall below the 0.8 mm shell, and still every component gets an entry
/// (bored from the nearest surface point) that fills it, and its maxima are vented.
#[test]
fn a_component_deep_inside_gets_its_own_entry() {
    let dims = [23; 3];
    let period = Grid3::filled(Vec3::splat(-1.0), 1.0, dims, 8.0f32);
    let n = period.data.len();
    let width = (0..n)
        .map(|e| {
            let p = period.point(e % 23, e / 23 % 23, e / (23 * 23));
            if p.distance(Vec3::splat(10.0)) < 5.0 {
                2.0
            } else {
                0.0
            }
        })
        .collect();
    let d = Design {
        period,
        gamma: vec![1.0; n],
        width,
    };
    let inj = check(d, None);
    assert!(inj.deep_entries > 0, "{inj:?}");
}

/// The cube's channels have no specks at these periods, so the sealing is shown by counting
/// every component under the largest as one: they get no opening, the largest is still
/// filled and vented.
#[test]
fn specks_are_sealed_and_the_rest_still_filled_and_vented() {
    check(uniform(16.0), Some(|l: &tpms::connect::Labels| l.voxels[0]));
}

/// `speck_rule` replaces the infill's speck rule (a ball of W₀) when given. Every component
/// but the specks has an entry.
fn check(d: Design, speck_rule: Option<fn(&tpms::connect::Labels) -> usize>) -> Injection {
    let bvh = MeshBvh::new(geom::Mesh::cube(20.0));
    let (shell, wall) = (0.8, 0.8);
    let sdf = tpms::infill::distance_grid(&bvh, 0.4, shell + 1.6);
    let (channel, _) = tpms::design::fields(Surface::SchwarzP, &d, &sdf, shell, wall);
    let grid = LabelGrid::new(&bvh, 0.5);
    let labels = label(&grid, &channel);
    let o = InjectionOptions {
        min_component_voxels: speck_rule.map_or(speck_voxels(2.0, grid.h), |r| r(&labels)),
        ..InjectionOptions::default()
    };
    let inj = plan(&bvh, &channel, &grid, &labels, shell, wall, &o);
    assert!(!inj.entries.is_empty(), "{inj:?}");
    assert!((inj.up.length() - 1.0).abs() < 1e-5);
    assert!(inj.entries.iter().all(|e| e.hole.radius == 2.5));
    assert!(inj.vents.iter().all(|e| e.hole.radius == 0.5));
    assert!(!inj.maxima.is_empty());
    let speck = |c: usize| labels.voxels[c] < o.min_component_voxels;
    if speck_rule.is_some() {
        assert!(
            inj.sealed > 0 && inj.sealed < labels.voxels.len(),
            "{inj:?}"
        );
    }
    assert_eq!(
        inj.sealed,
        (0..labels.voxels.len()).filter(|&c| speck(c)).count()
    );
    assert!(
        inj.openings().all(|op| !speck(op.component)),
        "a speck bored"
    );
    let mut entered: Vec<usize> = inj.entries.iter().map(|e| e.component).collect();
    entered.sort_unstable();
    let want: Vec<usize> = (0..labels.voxels.len()).filter(|&c| !speck(c)).collect();
    assert_eq!(entered, want, "components without an entry");
    let bored = channel.with_holes(&inj.holes());
    let [nx, ny, _] = grid.dims;
    let wet: Vec<bool> = (0..grid.inside.len())
        .map(|e| grid.inside[e] && bored.eval(grid.centre(e)) < 0.0)
        .collect();
    for e in &inj.entries {
        // The first wet voxel along the bore's axis from the surface inward.
        let n = (e.hole.a - e.hole.b).normalize();
        let outer = e.hole.a - n;
        let start = (0..40)
            .filter_map(|k| voxel_of(&grid, outer - n * (0.1 * k as f32)))
            .find(|&v| wet[v])
            .expect("the bore is wet inside the part");
        // The flood fill.
        let mut seen = vec![false; wet.len()];
        seen[start] = true;
        let mut stack = vec![start];
        while let Some(v) = stack.pop() {
            let (i, j, k) = (v % nx, v / nx % ny, v / (nx * ny));
            let mut nb = Vec::new();
            if i > 0 {
                nb.push(v - 1);
            }
            if i + 1 < nx {
                nb.push(v + 1);
            }
            if j > 0 {
                nb.push(v - nx);
            }
            if j + 1 < ny {
                nb.push(v + nx);
            }
            if k > 0 {
                nb.push(v - nx * ny);
            }
            if k + 1 < grid.dims[2] {
                nb.push(v + nx * ny);
            }
            for q in nb {
                if wet[q] && !seen[q] {
                    seen[q] = true;
                    stack.push(q);
                }
            }
        }
        let want = e.component as u32 + 1;
        let missed = (0..wet.len())
            .filter(|&v| labels.label[v] == want && !seen[v])
            .count();
        assert_eq!(
            missed, 0,
            "component {} ({} voxels): the entry's flood misses {missed}",
            e.component, labels.voxels[e.component]
        );
    }
    // The maxima of the bored channel's injected components along gravity, each let out by
    // an opening.
    let bl = label(&grid, &bored);
    let slack = grid.h * 3f32.sqrt();
    let openings: Vec<Opening> = inj
        .openings()
        .map(|op| {
            let v = voxel_of(&grid, op.inner).unwrap();
            Opening {
                component: bl.label[v] as usize - 1,
                ..*op
            }
        })
        .collect();
    let found = maxima(&grid, &bl, inj.up, slack);
    for &(v, c) in found
        .iter()
        .filter(|&&(_, c)| bl.voxels[c] >= o.min_component_voxels)
    {
        let m = grid.centre(v);
        assert!(
            openings
                .iter()
                .any(|op| covers(op, m, c, inj.up, o.shaking_deg, slack)),
            "the maximum at {m} (component {c}) has no vent"
        );
    }
    eprintln!(
        "{} components ({} sealed specks), {} entries ({} deep), up {}, {} maxima before the bores, {} vents, {} maxima after",
        labels.voxels.len(),
        inj.sealed,
        inj.entries.len(),
        inj.deep_entries,
        inj.up,
        inj.maxima.len(),
        inj.vents.len(),
        found.len()
    );
    inj
}
