//! Painting E/E_s on the surface: a brush of a radius in mm around a point of the surface
//! changes the vertices within that radius (Euclidean distance), by one of three modes and a
//! falloff; a stroke (many dabs while the button is held) is one step of undo and redo.
//!
//! Values are relative Young's moduli E/E_s, clamped to the foam's printable range; the panel
//! shows them as E/E_s or as MPa of the printed material (E = E/E_s · E_s).

use geom::glam::Vec3;
use std::collections::BTreeMap;

/// What a dab does to a vertex of weight w (falloff × strength, 0..=1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Mode {
    /// v ← v + w·value.
    Add,
    /// v ← v + w·(value − v): with full strength and no falloff, exactly `value`.
    Set,
    /// v ← v + w·(mean of its neighbours − v).
    Smooth,
}

/// How the weight falls off from the brush's centre (d = distance / radius).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Falloff {
    /// 1 everywhere in the radius.
    Constant,
    /// 1 − d.
    Linear,
    /// 1 − 3d² + 2d³ (smoothstep).
    Smooth,
}

impl Falloff {
    /// The weight at relative distance `d` (0 at the centre, 1 at the rim).
    pub fn weight(self, d: f32) -> f32 {
        let d = d.clamp(0.0, 1.0);
        match self {
            Falloff::Constant => 1.0,
            Falloff::Linear => 1.0 - d,
            Falloff::Smooth => 1.0 - d * d * (3.0 - 2.0 * d),
        }
    }
}

/// The brush.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Brush {
    /// Radius, mm. Default value: 5.
    pub radius_mm: f32,
    /// The value it paints, E/E_s. Default value: 0.05.
    pub value: f64,
    /// Strength, 0..=1. Default value: 1.
    pub strength: f32,
    /// Default value: [`Mode::Set`].
    pub mode: Mode,
    /// Default value: [`Falloff::Constant`].
    pub falloff: Falloff,
}

impl Default for Brush {
    fn default() -> Self {
        Brush {
            radius_mm: 5.0,
            value: 0.05,
            strength: 1.0,
            mode: Mode::Set,
            falloff: Falloff::Constant,
        }
    }
}

/// One undoable step: (vertex, value before, value after).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Edit {
    /// The vertices it changed, by index, with their old and new values.
    pub changes: Vec<(u32, f32, f32)>,
}

/// The painted field on a mesh's vertices, with its history.
#[derive(Clone, Debug)]
pub struct Painting {
    /// E/E_s per vertex.
    pub values: Vec<f32>,
    neighbours: Vec<Vec<u32>>,
    range: (f32, f32),
    undo: Vec<Edit>,
    redo: Vec<Edit>,
    stroke: Option<BTreeMap<u32, f32>>,
    /// Bumped on every change (the renderer re-uploads colours when it moves).
    pub version: u64,
}

impl Painting {
    /// Every vertex at `initial`; values are kept in `range` (the printable E/E_s).
    pub fn new(mesh: &geom::Mesh, initial: f64, range: (f64, f64)) -> Painting {
        let mut neighbours = vec![Vec::new(); mesh.positions.len()];
        for t in &mesh.triangles {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                neighbours[a as usize].push(b);
                neighbours[b as usize].push(a);
            }
        }
        for n in &mut neighbours {
            n.sort_unstable();
            n.dedup();
        }
        let range = (range.0 as f32, range.1 as f32);
        Painting {
            values: vec![(initial as f32).clamp(range.0, range.1); mesh.positions.len()],
            neighbours,
            range,
            undo: Vec::new(),
            redo: Vec::new(),
            stroke: None,
            version: 0,
        }
    }

    /// Starts a stroke: the dabs until [`Self::end_stroke`] are one step of undo.
    pub fn begin_stroke(&mut self) {
        if self.stroke.is_none() {
            self.stroke = Some(BTreeMap::new());
        }
    }

    /// Ends the stroke, recording it (if it changed anything) and clearing the redo list.
    pub fn end_stroke(&mut self) {
        let Some(before) = self.stroke.take() else {
            return;
        };
        let changes: Vec<(u32, f32, f32)> = before
            .into_iter()
            .map(|(i, old)| (i, old, self.values[i as usize]))
            .filter(|&(_, old, new)| old != new)
            .collect();
        if !changes.is_empty() {
            self.undo.push(Edit { changes });
            self.redo.clear();
        }
    }

    /// One dab of `brush` centred at `centre` (a point of the surface, mm): changes the
    /// vertices of `positions` within `brush.radius_mm` of it and returns their indices,
    /// ascending. Outside a stroke it is a stroke of its own.
    pub fn dab(&mut self, positions: &[Vec3], centre: Vec3, brush: &Brush) -> Vec<u32> {
        let own = self.stroke.is_none();
        self.begin_stroke();
        let r = brush.radius_mm.max(1e-6);
        let hit: Vec<(u32, f32)> = positions
            .iter()
            .enumerate()
            .filter_map(|(i, p)| {
                let d = p.distance(centre);
                (d <= r).then(|| {
                    let w = brush.falloff.weight(d / r) * brush.strength.clamp(0.0, 1.0);
                    (i as u32, w)
                })
            })
            .collect();
        let old = self.values.clone();
        let (lo, hi) = self.range;
        let value = brush.value as f32;
        let stroke = self.stroke.get_or_insert_with(BTreeMap::new);
        for &(i, w) in &hit {
            let v = old[i as usize];
            let new = match brush.mode {
                Mode::Add => v + w * value,
                Mode::Set => v + w * (value - v),
                Mode::Smooth => {
                    let n = &self.neighbours[i as usize];
                    if n.is_empty() {
                        v
                    } else {
                        let mean = n.iter().map(|&j| old[j as usize]).sum::<f32>() / n.len() as f32;
                        v + w * (mean - v)
                    }
                }
            };
            stroke.entry(i).or_insert(v);
            self.values[i as usize] = new.clamp(lo, hi);
        }
        self.version += 1;
        if own {
            self.end_stroke();
        }
        hit.into_iter().map(|(i, _)| i).collect()
    }

    /// Undoes the last stroke; false when there is none.
    pub fn undo(&mut self) -> bool {
        self.end_stroke();
        let Some(e) = self.undo.pop() else {
            return false;
        };
        for &(i, old, _) in &e.changes {
            self.values[i as usize] = old;
        }
        self.redo.push(e);
        self.version += 1;
        true
    }

    /// Redoes the last undone stroke; false when there is none.
    pub fn redo(&mut self) -> bool {
        let Some(e) = self.redo.pop() else {
            return false;
        };
        for &(i, _, new) in &e.changes {
            self.values[i as usize] = new;
        }
        self.undo.push(e);
        self.version += 1;
        true
    }

    /// Can [`Self::undo`] / [`Self::redo`] do anything?
    pub fn can_undo_redo(&self) -> (bool, bool) {
        (!self.undo.is_empty(), !self.redo.is_empty())
    }

    /// Smallest and largest painted value.
    pub fn range(&self) -> (f32, f32) {
        self.values
            .iter()
            .fold((f32::INFINITY, f32::NEG_INFINITY), |(a, b), &v| {
                (a.min(v), b.max(v))
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn grid_mesh(n: usize) -> geom::Mesh {
        // An n×n grid of vertices 1 mm apart in the plane z = 0.
        let mut pos = Vec::new();
        for j in 0..n {
            for i in 0..n {
                pos.push(Vec3::new(i as f32, j as f32, 0.0));
            }
        }
        let mut tris = Vec::new();
        for j in 0..n - 1 {
            for i in 0..n - 1 {
                let a = (j * n + i) as u32;
                let (b, c, d) = (a + 1, a + n as u32, a + n as u32 + 1);
                tris.push([a, b, d]);
                tris.push([a, d, c]);
            }
        }
        geom::Mesh::new(pos, tris)
    }

    #[test]
    fn a_stroke_changes_exactly_the_vertices_within_the_radius() {
        let mesh = grid_mesh(21);
        let mut p = Painting::new(&mesh, 0.01, (0.001, 0.5));
        let brush = Brush {
            radius_mm: 3.5,
            value: 0.2,
            ..Brush::default()
        };
        let centre = Vec3::new(10.2, 9.7, 0.0);
        p.begin_stroke();
        let hit = p.dab(&mesh.positions, centre, &brush);
        p.end_stroke();
        for (i, pos) in mesh.positions.iter().enumerate() {
            let within = pos.distance(centre) <= 3.5;
            assert_eq!(hit.contains(&(i as u32)), within, "vertex {i}");
            let want = if within { 0.2 } else { 0.01 };
            assert_eq!(p.values[i], want, "vertex {i} at {pos}");
        }
        assert!(hit.len() > 30);
    }

    #[test]
    fn undo_and_redo_restore_each_stroke() {
        let mesh = grid_mesh(11);
        let mut p = Painting::new(&mesh, 0.01, (0.001, 0.5));
        let start = p.values.clone();
        let b = Brush::default();
        p.begin_stroke();
        p.dab(&mesh.positions, Vec3::new(2.0, 2.0, 0.0), &b);
        p.dab(&mesh.positions, Vec3::new(3.0, 2.0, 0.0), &b);
        p.end_stroke();
        let after = p.values.clone();
        assert_ne!(after, start);
        assert!(p.undo());
        assert_eq!(p.values, start);
        assert!(!p.undo());
        assert!(p.redo());
        assert_eq!(p.values, after);
        assert!(!p.redo());
    }

    #[test]
    fn add_smooth_and_falloff_do_what_they_say() {
        let mesh = grid_mesh(11);
        let mut p = Painting::new(&mesh, 0.01, (0.001, 0.5));
        let c = Vec3::new(5.0, 5.0, 0.0);
        let add = Brush {
            radius_mm: 2.0,
            value: 0.01,
            mode: Mode::Add,
            falloff: Falloff::Linear,
            ..Brush::default()
        };
        p.dab(&mesh.positions, c, &add);
        let centre = 5 * 11 + 5;
        assert!((p.values[centre] - 0.02).abs() < 1e-7);
        assert!((p.values[centre + 1] - 0.015).abs() < 1e-7);
        // Smoothing pulls the peak down toward its neighbours and never outside their span.
        let smooth = Brush {
            mode: Mode::Smooth,
            ..add
        };
        p.dab(&mesh.positions, c, &smooth);
        assert!(p.values[centre] < 0.02 && p.values[centre] > 0.01);
        // Values stay in the printable range.
        let big = Brush {
            value: 10.0,
            ..Brush::default()
        };
        p.dab(&mesh.positions, c, &big);
        assert_eq!(p.range().1, 0.5);
    }
}
