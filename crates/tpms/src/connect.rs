//! Connectivity of the channel (§4.1.3): the channel's face-connected components inside the
//! part on a voxel grid, and the repair of eq. 4 (see [`repair`]).

use crate::field::{Design, TpmsField};
use geom::bvh::MeshBvh;
use geom::field::Field;
use geom::glam::Vec3;
use rayon::prelude::*;

/// The six face neighbours of element `e` of a grid of `dims` (None past the border).
pub(crate) fn face_neighbours(e: usize, dims: [usize; 3]) -> [Option<usize>; 6] {
    let [ex, ey, ez] = dims;
    let (i, j, k) = (e % ex, e / ex % ey, e / (ex * ey));
    [
        (i > 0).then(|| e - 1),
        (i + 1 < ex).then(|| e + 1),
        (j > 0).then(|| e - ex),
        (j + 1 < ey).then(|| e + ex),
        (k > 0).then(|| e - ex * ey),
        (k + 1 < ez).then(|| e + ex * ey),
    ]
}

/// The channel's components: their voxel counts, largest first.
#[derive(Clone, Debug, serde::Serialize)]
pub struct Components {
    /// Voxels per component, largest first.
    pub voxels: Vec<usize>,
    /// The labelling voxel's edge, mm.
    pub voxel_mm: f64,
}

/// The labelling grid: voxel centres over the part's box and which of them are inside the
/// part, computed once and reused by every labelling of the repair and the period rounds.
#[derive(Clone, Debug)]
pub struct LabelGrid {
    /// The first voxel's centre, mm.
    pub origin: Vec3,
    /// The voxel's edge, mm.
    pub h: f32,
    /// Voxels along x, y, z.
    pub dims: [usize; 3],
    /// Per voxel: its centre is inside the part.
    pub inside: Vec<bool>,
}

impl LabelGrid {
    /// Voxels of about `voxel` mm over the part's box.
    pub fn new(surface: &MeshBvh, voxel: f32) -> LabelGrid {
        let b = surface.mesh().bounds();
        let (origin, h, dims) = geom::grid::cell_centres(
            b,
            (b.size().max_element() / voxel).ceil().max(2.0) as usize,
            0,
        );
        let inside = geom::grid::voxelize(surface, origin, h, dims).data;
        LabelGrid {
            origin,
            h,
            dims,
            inside,
        }
    }

    /// The centre of voxel `e`, mm.
    pub fn centre(&self, e: usize) -> Vec3 {
        let [nx, ny, _] = self.dims;
        self.origin
            + Vec3::new(
                (e % nx) as f32,
                (e / nx % ny) as f32,
                (e / (nx * ny)) as f32,
            ) * self.h
    }
}

/// The channel's components on a [`LabelGrid`].
#[derive(Clone, Debug)]
pub struct Labels {
    /// Per voxel: 0 where dry, else 1 + the index of its component in `voxels`.
    pub label: Vec<u32>,
    /// Voxels per component, largest first (ties in the order of their first voxel).
    pub voxels: Vec<usize>,
}

/// Labels the voxels of `grid` inside the part and the channel by face connectivity.
pub fn label(grid: &LabelGrid, channel: &TpmsField) -> Labels {
    let wet: Vec<bool> = (0..grid.inside.len())
        .into_par_iter()
        .map(|e| grid.inside[e] && channel.eval(grid.centre(e)) < 0.0)
        .collect();
    components_of(&wet, grid.dims)
}

/// [`label`] of `channel` after a design change that moved only the design nodes `moved`
/// (per node of `design`, the grid `channel` interpolates) from the design `prev` labelled:
/// the channel is evaluated again only at the voxels within two nodes of a moved node (the
/// interpolation reads the node below and the one above; one more against rounding); every
/// other voxel reads the same design values as before, so its wetness is `prev`'s, and the
/// labels are exactly [`label`]'s. A step of eq. 4 moves the nodes under one component's mask, a small part of
/// the grid.
pub fn relabel(
    grid: &LabelGrid,
    channel: &TpmsField,
    prev: &Labels,
    design: &geom::grid::Grid3<f32>,
    moved: &[bool],
) -> Labels {
    // Per design node: a moved node within two nodes along each axis (a box dilation, axis
    // by axis), so a voxel whose nearest-below node is clear reads only unmoved nodes.
    let [dx, dy, dz] = design.dims;
    let mut near = moved.to_vec();
    for (axis, stride) in [(0, 1), (1, dx), (2, dx * dy)] {
        let n = design.dims[axis];
        let src = near.clone();
        for (e, v) in near.iter_mut().enumerate() {
            let i = e / stride % n;
            *v = (i.saturating_sub(2)..=(i + 2).min(n - 1))
                .any(|t| src[e - i * stride + t * stride]);
        }
    }
    let node = |x: f32, lo: f32, n: usize| {
        (((x - lo) / design.spacing).floor().max(0.0) as usize).min(n - 1)
    };
    let o = design.origin;
    let wet: Vec<bool> = (0..grid.inside.len())
        .into_par_iter()
        .map(|e| {
            if !grid.inside[e] {
                return false;
            }
            let c = grid.centre(e);
            let at = (node(c.z, o.z, dz) * dy + node(c.y, o.y, dy)) * dx + node(c.x, o.x, dx);
            if near[at] {
                channel.eval(c) < 0.0
            } else {
                prev.label[e] != 0
            }
        })
        .collect();
    components_of(&wet, grid.dims)
}

/// The face-connected components of the `wet` voxels of a grid of `dims`.
fn components_of(wet: &[bool], dims: [usize; 3]) -> Labels {
    let mut raw = vec![0u32; wet.len()];
    let mut sizes = Vec::new();
    for s in 0..wet.len() {
        if !wet[s] || raw[s] != 0 {
            continue;
        }
        let id = sizes.len() as u32 + 1;
        raw[s] = id;
        let (mut stack, mut count) = (vec![s], 0usize);
        while let Some(e) = stack.pop() {
            count += 1;
            for q in face_neighbours(e, dims).into_iter().flatten() {
                if wet[q] && raw[q] == 0 {
                    raw[q] = id;
                    stack.push(q);
                }
            }
        }
        sizes.push(count);
    }
    // Largest first; the sort is stable, so equal sizes keep the order of their first voxel.
    let mut order: Vec<usize> = (0..sizes.len()).collect();
    order.sort_by(|&a, &b| sizes[b].cmp(&sizes[a]));
    let mut rank = vec![0u32; sizes.len()];
    for (r, &c) in order.iter().enumerate() {
        rank[c] = r as u32 + 1;
    }
    Labels {
        label: raw
            .iter()
            .map(|&l| if l == 0 { 0 } else { rank[l as usize - 1] })
            .collect(),
        voxels: order.iter().map(|&c| sizes[c]).collect(),
    }
}

/// Labels the voxels (centres at `voxel` mm over the part's box) inside the part and the
/// channel by face connectivity.
pub fn components(surface: &MeshBvh, channel: &TpmsField, voxel: f32) -> Components {
    let grid = LabelGrid::new(surface, voxel);
    Components {
        voxels: label(&grid, channel).voxels,
        voxel_mm: grid.h as f64,
    }
}

/// The repair's values (§4.1.3, eq. 4).
#[derive(Clone, Copy, Debug)]
pub struct RepairOptions {
    /// k, the step of eq. 4. Default value: 0.05 (the paper's).
    pub k: f32,
    /// Steps of eq. 4 tried on one component before it is left on its own (a thin region
    /// the channel cannot reach across). Default value: 12 (the period at the mask's heart
    /// down to 0.95¹² = 54 %).
    pub max_steps: usize,
    /// Labellings in all, each one evaluation of the channel on the label grid: the repair's
    /// cost bound. Default value: 40.
    pub max_labellings: usize,
    /// No step takes a period below this, mm (a period under 2·(W₀ + T_wall) has no room
    /// for the channel and its walls between neighbouring sheets). Default value: 5.6
    /// (W₀ = 2 mm, T_wall = 0.8 mm).
    pub min_period_mm: f32,
    /// Components of fewer voxels are specks — where the channel grazes the shell between
    /// samples; they hold less than a ball of the channel's width — repaired after the
    /// others, and not counted by the connectivity check of eq. 10. Default value: 1 (the
    /// caller sets the ball of W₀ in labelling voxels).
    pub min_voxels: usize,
}

/// The speck rule: a component of fewer labelling voxels (of `voxel_mm`) than a ball of the
/// channel's width `width_mm` holds is a speck.
pub fn speck_voxels(width_mm: f32, voxel_mm: f32) -> usize {
    (std::f32::consts::PI / 6.0 * width_mm.powi(3) / voxel_mm.powi(3)).ceil() as usize
}

impl Default for RepairOptions {
    fn default() -> Self {
        RepairOptions {
            k: 0.05,
            max_steps: 12,
            max_labellings: 40,
            min_period_mm: 5.6,
            min_voxels: 1,
        }
    }
}

/// What the repair did.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Repair {
    /// Voxels per component before, largest first.
    pub before: Vec<usize>,
    /// Voxels per component after, largest first.
    pub after: Vec<usize>,
    /// Voxels of each component that could not join another within its steps (reported, and
    /// left to be injected on its own, as the paper does with thin regions).
    pub isolated: Vec<usize>,
    /// Components after, of fewer than `min_voxels` voxels (specks).
    pub specks: usize,
    /// Steps of eq. 4 kept.
    pub steps: usize,
    /// Labellings done.
    pub labellings: usize,
}

impl Labels {
    /// The components of at least `min_voxels` voxels (the others are specks).
    pub fn count_over(&self, min_voxels: usize) -> usize {
        self.voxels.iter().filter(|&&n| n >= min_voxels).count()
    }
}

/// Whether component `c` of `old` (1-based) now lies, mostly, in a component of `new` that
/// also holds voxels of another component of `old`: it joined one.
fn joined(old: &Labels, new: &Labels, c: u32) -> bool {
    let mut count = std::collections::HashMap::<u32, usize>::new();
    for (o, n) in old.label.iter().zip(&new.label) {
        if *o == c && *n != 0 {
            *count.entry(*n).or_default() += 1;
        }
    }
    let Some((&into, _)) = count
        .iter()
        .max_by_key(|&(l, n)| (*n, std::cmp::Reverse(*l)))
    else {
        return false;
    };
    old.label
        .iter()
        .zip(&new.label)
        .any(|(o, n)| *n == into && *o != 0 && *o != c)
}

/// Eq. 4 (§4.1.3): while the channel has several components (specks aside), the smallest
/// one not yet given up has its frequency raised around it, P := P(1 − kM) with M the mask (eq. 3) of the
/// design nodes nearest its voxels, a step at a time, until it joins another component;
/// a component that has not joined after `max_steps` gets its design back and is left on
/// its own. `channel` makes the channel field of a design. `cancel` is polled before each
/// labelling (a second or two on a 200³ grid): when it asks, the repair stops where it is,
/// and the caller's next stage says so.
pub fn repair(
    design: &mut Design,
    grid: &LabelGrid,
    channel: &dyn Fn(&Design) -> TpmsField,
    o: &RepairOptions,
    cancel: &geom::process::Cancel,
) -> Repair {
    let mut labels = label(grid, &channel(design));
    let mut out = Repair {
        before: labels.voxels.clone(),
        labellings: 1,
        ..Default::default()
    };
    let mut given_up = vec![false; grid.inside.len()];
    while labels.voxels.len() > 1 && out.labellings < o.max_labellings && !cancel.requested() {
        // Per component, how many of its voxels belong to one given up.
        let mut lost = vec![0usize; labels.voxels.len()];
        for (l, g) in labels.label.iter().zip(&given_up) {
            if *l != 0 && *g {
                lost[*l as usize - 1] += 1;
            }
        }
        // The smallest component not given up, the ones of at least `min_voxels` first, then
        // the specks; the largest is what the others join, never a candidate itself.
        let open = |c: &usize| 2 * lost[*c] < labels.voxels[*c];
        let Some(c) = (1..labels.voxels.len())
            .rev()
            .filter(open)
            .find(|&c| labels.voxels[c] >= o.min_voxels)
            .or_else(|| (1..labels.voxels.len()).rev().find(open))
            .map(|c| c as u32 + 1)
        else {
            break;
        };
        let cells: Vec<usize> = (0..labels.label.len())
            .filter(|&v| labels.label[v] == c)
            .collect();
        let mut controls: Vec<usize> = cells
            .iter()
            .map(|&v| crate::masks::nearest_node(&design.period, grid.centre(v)))
            .collect();
        controls.sort_unstable();
        controls.dedup();
        let m = crate::masks::mask(&design.period, &controls);
        let start = design.clone();
        let old = labels.clone();
        let (mut done, mut taken) = (false, 0);
        for _ in 0..o.max_steps {
            if out.labellings >= o.max_labellings || cancel.requested() {
                break;
            }
            let mut moved = vec![false; m.len()];
            for ((p, &mk), mv) in design.period.data.iter_mut().zip(&m).zip(&mut moved) {
                let q = (*p * (1.0 - o.k * mk)).max(o.min_period_mm.min(*p));
                *mv = q < *p;
                *p = q;
            }
            if !moved.contains(&true) {
                break;
            }
            taken += 1;
            labels = relabel(grid, &channel(design), &labels, &design.period, &moved);
            out.labellings += 1;
            if labels.voxels.len() < old.voxels.len() && joined(&old, &labels, c) {
                done = true;
                break;
            }
        }
        if done {
            out.steps += taken;
            continue;
        }
        *design = start;
        labels = old;
        for v in cells {
            given_up[v] = true;
        }
        out.isolated.push(labels.voxels[c as usize - 1]);
    }
    out.after = labels.voxels.clone();
    out.specks = labels.voxels.len() - labels.count_over(o.min_voxels);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use geom::grid::Grid3;

    /// Along a line through a Schwarz P of period 8 mm, {F > 2.5} is four runs of voxels (at
    /// x = 0, 8, 16 and 24 mm, cos(2πx/P) > 0.5 within P/6): labelled largest first, equal
    /// sizes in the order of their first voxel, dry voxels 0.
    #[test]
    fn components_are_labelled_largest_first() {
        let grid = LabelGrid {
            origin: Vec3::ZERO,
            h: 0.5,
            dims: [49, 1, 1],
            inside: vec![true; 49],
        };
        let d = Design::uniform(Vec3::splat(-1.0), Vec3::splat(25.0), 8.0, 2.0);
        let sdf = Grid3::filled(Vec3::ZERO, 1.0, [2, 2, 2], -1.0f32);
        let f = TpmsField::new(
            crate::Surface::SchwarzP,
            &d,
            crate::Form::Solid { level: 2.5 },
            &sdf,
        );
        let l = label(&grid, &f);
        assert_eq!(l.voxels, vec![5, 5, 3, 3]);
        let at = |x: f32| l.label[(x / 0.5) as usize];
        assert_eq!(
            [at(8.0), at(16.0), at(0.0), at(24.0), at(4.0)],
            [1, 2, 3, 4, 0]
        );
        assert_eq!(l.count_over(4), 2);
    }

    /// Lowering the period under a mask about one node changes the channel there only: the
    /// labels of the voxels evaluated again near it and the others read from the last
    /// labelling are the full labelling's, voxel for voxel (the field is interpolated, so a
    /// voxel away from the moved nodes has the same value). The step changes the labels.
    #[test]
    fn relabelling_near_the_moved_nodes_gives_the_full_labelling() {
        let grid = LabelGrid {
            origin: Vec3::splat(0.25),
            h: 0.5,
            dims: [48, 48, 48],
            inside: (0..48 * 48 * 48).map(|e| e % 7 != 3).collect(),
        };
        let mut d = Design::uniform(Vec3::ZERO, Vec3::splat(24.0), 8.0, 2.0);
        d.period = Grid3::filled(Vec3::ZERO, 2.0, [13, 13, 13], 8.0);
        d.gamma = vec![1.0; d.period.data.len()];
        d.width = vec![2.0; d.period.data.len()];
        let sdf = Grid3::filled(Vec3::ZERO, 24.0, [2, 2, 2], -1.0f32);
        let field = |d: &Design| {
            TpmsField::new(
                crate::Surface::SchwarzP,
                d,
                crate::Form::Solid { level: 1.5 },
                &sdf,
            )
        };
        let before = label(&grid, &field(&d));
        let m = crate::masks::mask(&d.period, &[d.period.index(4, 5, 6)]);
        let moved: Vec<bool> = m.iter().map(|&v| v > 0.0).collect();
        assert!(moved.iter().filter(|&&b| b).count() < moved.len() / 4);
        for (p, &mk) in d.period.data.iter_mut().zip(&m) {
            *p *= 1.0 - 0.3 * mk;
        }
        let full = label(&grid, &field(&d));
        let local = relabel(&grid, &field(&d), &before, &d.period, &moved);
        assert_ne!(full.label, before.label);
        assert_eq!(local.label, full.label);
        assert_eq!(local.voxels, full.voxels);
    }

    /// A component joined another when its voxels now lie mostly in a component that also
    /// holds another's; growing on its own is not joining.
    #[test]
    fn joining_means_sharing_a_component_with_another() {
        let old = Labels {
            label: vec![1, 1, 0, 0, 2, 2],
            voxels: vec![2, 2],
        };
        let merged = Labels {
            label: vec![1, 1, 1, 1, 1, 1],
            voxels: vec![6],
        };
        let grown = Labels {
            label: vec![1, 1, 0, 2, 2, 2],
            voxels: vec![3, 2],
        };
        assert!(joined(&old, &merged, 2));
        assert!(!joined(&old, &grown, 2));
        assert!(!joined(&old, &grown, 1));
    }
}
