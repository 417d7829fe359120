//! The polyhedron elements (§3.1): the tetrahedral–octahedral honeycomb stretched along the
//! build direction z, built by subdividing one octahedron that encloses the model.
//!
//! ## Coordinates
//! The lattice lives in *q-space*, millimetres divided per axis by the box
//! B = (w/2, w/2, h/2) (w the finest octahedron's horizontal axial length, h its vertical
//! one): p = origin + B ∘ q. There the finest honeycomb is the alternated cubic one on unit
//! cubes: octahedra |q − c|₁ ≤ 1 centred at the integer points of odd coordinate sum, and one
//! regular tetrahedron per unit cube (the cube's four corners of even sum). A unit cube, the
//! *box*, holds its tetrahedron (1/3 of it) and four octahedron corners (1/6 each).
//!
//! A cell of level ℓ has scale s = 2^ℓ. Every cell is {u : max over its face normals n of
//! n·u ≤ R s}, u = q − centre, with n the sign vectors (±1, ±1, ±1): all eight for an
//! octahedron (R = 1), the four of sign product +1 ([`Shape::TetEven`]) or −1
//! ([`Shape::TetOdd`]) for a tetrahedron (R = ½). Subdivision (Fig. 2): an octahedron of scale
//! s into six of s/2 at centre ± (s/2)eₐ and eight tetrahedra at centre + (s/4)σ, one per
//! octant σ, of parity σₓσᵧσ_z; a tetrahedron into one octahedron of s/2 at its centroid and
//! four tetrahedra of its parity at centroid + (s/4)d, d its vertex directions. Volumes in
//! q-space: octahedron 4s³/3, tetrahedron s³/3 (so 6·4/3 + 8·1/3 = 8·4/3 and 4/3 + 4·1/3 =
//! 8·1/3: the children fill the parent exactly; `tests` checks it and that the honeycomb has
//! no gaps or overlaps by point sampling).
//!
//! In millimetres a face n·u = c has the normal (nₓ/Bₓ, nᵧ/Bᵧ, n_z/B_z) for every cell and
//! every face, so all faces are tilted alike: atan(√2·h/w) from the horizontal (70.5° at
//! h/w = 2); the paper's eq. 2 bounds the edges' slope h/w by tan α.

use geom::bvh::MeshBvh;
use geom::glam::DVec3;

/// Which polyhedron a cell is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Shape {
    /// An octahedron: all eight faces n·u ≤ s.
    Octa,
    /// A tetrahedron whose face normals have sign product +1: n·u ≤ s/2.
    TetEven,
    /// A tetrahedron whose face normals have sign product −1: n·u ≤ s/2.
    TetOdd,
}

impl Shape {
    /// Code in the kernel's cell table: 0 octahedron, 1 even, 2 odd tetrahedron.
    pub fn code(self) -> u32 {
        match self {
            Shape::Octa => 0,
            Shape::TetEven => 1,
            Shape::TetOdd => 2,
        }
    }

    /// R: the faces are n·u ≤ R·s.
    pub fn reach(self) -> f64 {
        match self {
            Shape::Octa => 1.0,
            _ => 0.5,
        }
    }
}

/// One cell: its shape, level and centre (twice its q coordinates, so integers).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct CellKey {
    /// The polyhedron.
    pub shape: Shape,
    /// Level ℓ: scale 2^ℓ (0 is the finest).
    pub level: u8,
    /// 2 × the centre in q-space.
    pub centre2: [i64; 3],
}

/// The eight sign vectors, in the order the kernel scans them.
const SIGNS: [[f64; 3]; 8] = [
    [1.0, 1.0, 1.0],
    [-1.0, -1.0, 1.0],
    [-1.0, 1.0, -1.0],
    [1.0, -1.0, -1.0],
    [-1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [1.0, -1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

/// The gauge of a shape: max n·u over its face normals (|u|₁ for an octahedron); the cell is
/// gauge ≤ R·s, its cavity gauge ≤ σ·R·s.
pub fn gauge(shape: Shape, u: [f64; 3]) -> f64 {
    let d = |n: &[f64; 3]| n[0] * u[0] + n[1] * u[1] + n[2] * u[2];
    match shape {
        Shape::Octa => u[0].abs() + u[1].abs() + u[2].abs(),
        Shape::TetEven => SIGNS[..4].iter().map(d).fold(f64::NEG_INFINITY, f64::max),
        Shape::TetOdd => SIGNS[4..].iter().map(d).fold(f64::NEG_INFINITY, f64::max),
    }
}

impl CellKey {
    /// The scale 2^ℓ.
    pub fn scale(&self) -> f64 {
        (1u64 << self.level) as f64
    }

    /// The centre in q-space.
    pub fn centre(&self) -> DVec3 {
        DVec3::new(
            self.centre2[0] as f64,
            self.centre2[1] as f64,
            self.centre2[2] as f64,
        ) * 0.5
    }

    /// Volume in q-space: 4s³/3 or s³/3 (times Bₓ·Bᵧ·B_z in mm³).
    pub fn volume_q(&self) -> f64 {
        let s = self.scale();
        match self.shape {
            Shape::Octa => 4.0 / 3.0 * s * s * s,
            _ => s * s * s / 3.0,
        }
    }

    /// Volume in units of s₀³/3 (s₀ the finest scale): 4·8^ℓ or 8^ℓ, an exact integer.
    pub fn volume_thirds(&self) -> u64 {
        let s3 = 1u64 << (3 * self.level as u64);
        match self.shape {
            Shape::Octa => 4 * s3,
            _ => s3,
        }
    }

    /// Whether q lies in the cell (faces included).
    pub fn contains(&self, q: DVec3) -> bool {
        let u = (q - self.centre()).to_array();
        gauge(self.shape, u) <= self.shape.reach() * self.scale()
    }

    /// The vertices in q-space.
    pub fn vertices(&self) -> Vec<DVec3> {
        let (c, s) = (self.centre(), self.scale());
        match self.shape {
            Shape::Octa => (0..6)
                .map(|k| {
                    let mut e = DVec3::ZERO;
                    e[k / 2] = if k % 2 == 0 { s } else { -s };
                    c + e
                })
                .collect(),
            // The vertex directions are the sign vectors of the other parity.
            Shape::TetEven => SIGNS[4..]
                .iter()
                .map(|d| c + DVec3::from_array(*d) * (0.5 * s))
                .collect(),
            Shape::TetOdd => SIGNS[..4]
                .iter()
                .map(|d| c + DVec3::from_array(*d) * (0.5 * s))
                .collect(),
        }
    }

    /// The children of Fig. 2: 6 octahedra + 8 tetrahedra, or 1 octahedron + 4 tetrahedra.
    /// None at level 0.
    pub fn children(&self) -> Option<Vec<CellKey>> {
        if self.level == 0 {
            return None;
        }
        let l = self.level - 1;
        // In doubled coordinates s/2 is 2^ℓ and s/4 is 2^(ℓ−1).
        let half = 1i64 << self.level;
        let quarter = 1i64 << (self.level - 1);
        let c = self.centre2;
        let at = |shape, d: [i64; 3], k: i64| CellKey {
            shape,
            level: l,
            centre2: [c[0] + k * d[0], c[1] + k * d[1], c[2] + k * d[2]],
        };
        let sign = |v: &[f64; 3]| v.map(|x| x as i64);
        let mut out = Vec::with_capacity(14);
        match self.shape {
            Shape::Octa => {
                for a in 0..3 {
                    for sg in [1, -1] {
                        let mut d = [0; 3];
                        d[a] = sg;
                        out.push(at(Shape::Octa, d, half));
                    }
                }
                for v in &SIGNS {
                    let parity = if v[0] * v[1] * v[2] > 0.0 {
                        Shape::TetEven
                    } else {
                        Shape::TetOdd
                    };
                    out.push(at(parity, sign(v), quarter));
                }
            }
            tet => {
                out.push(at(Shape::Octa, [0; 3], 0));
                let dirs = if tet == Shape::TetEven {
                    &SIGNS[4..]
                } else {
                    &SIGNS[..4]
                };
                for v in dirs {
                    out.push(at(tet, sign(v), quarter));
                }
            }
        }
        Some(out)
    }

    /// The level-0 cells it is made of.
    pub fn finest(&self, out: &mut Vec<CellKey>) {
        match self.children() {
            None => out.push(*self),
            Some(ch) => ch.iter().for_each(|c| c.finest(out)),
        }
    }
}

/// Where a cell lies against the part.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Class {
    /// Wholly inside the part.
    Inside,
    /// Possibly crossed by the surface (its circumsphere is).
    Cut,
}

/// A node of the subdivision tree.
#[derive(Clone, Debug)]
pub struct Node {
    /// The cell.
    pub key: CellKey,
    /// Its parent in the tree (None for the root).
    pub parent: Option<u32>,
    /// Its children kept (outside ones dropped); empty for a cell not subdivided.
    pub children: Vec<u32>,
    /// Inside or cut.
    pub class: Class,
}

/// The q-space frame: p (mm) = origin + b ∘ q.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Frame {
    /// The point q = 0, mm.
    pub origin: DVec3,
    /// The box B = (w/2, w/2, h/2), mm.
    pub b: DVec3,
}

impl Frame {
    /// mm to q.
    pub fn to_q(&self, p: DVec3) -> DVec3 {
        (p - self.origin) / self.b
    }
    /// q to mm.
    pub fn to_mm(&self, q: DVec3) -> DVec3 {
        self.origin + self.b * q
    }
    /// A cell's circumradius, mm.
    pub fn circumradius(&self, k: &CellKey) -> f64 {
        let c = k.centre();
        k.vertices()
            .iter()
            .map(|v| (self.b * (*v - c)).length())
            .fold(0.0, f64::max)
    }
    /// A cell's volume, mm³.
    pub fn volume(&self, k: &CellKey) -> f64 {
        k.volume_q() * self.b.x * self.b.y * self.b.z
    }
}

/// The cells of a part: the subdivision tree, its current leaves (the cells), and the lookup
/// table from a point to its cell.
#[derive(Clone, Debug)]
pub struct Lattice {
    /// The q-space frame.
    pub frame: Frame,
    /// The tree, root first.
    pub nodes: Vec<Node>,
    /// The cells: leaves of the tree (node indices), after any merges.
    pub leaves: Vec<u32>,
    /// The lookup table, see [`Lattice::table`].
    table: PieceTable,
}

/// Per unit box of q-space, 9 slots: the leaf holding the corner piece of the octahedron
/// centred at the box's corner δ (slot δₓ + 2δᵧ + 4δ_z, only for corners of odd coordinate
/// sum) and the leaf holding its tetrahedron (slot 8); [`NONE`] where no cell is kept.
#[derive(Clone, Debug, Default)]
pub struct PieceTable {
    /// The first box (integer q).
    pub lo: [i64; 3],
    /// Boxes along x, y, z.
    pub dims: [usize; 3],
    /// 9 leaf numbers per box (index into [`Lattice::leaves`]).
    pub slots: Vec<u32>,
}

/// "No cell" in a [`PieceTable`].
pub const NONE: u32 = u32::MAX;

/// The slot (0..9) of q's piece in its unit box f = q − ⌊q⌋ of corner parity `odd_box`
/// (whether the box's lowest corner has odd coordinate sum): the first corner δ of odd
/// absolute parity with |f − δ|₁ < 1, else the tetrahedron (8).
pub fn piece_slot(f: [f64; 3], odd_box: bool) -> usize {
    for code in 0..8usize {
        let d = [code & 1, (code >> 1) & 1, (code >> 2) & 1];
        let odd_corner = ((d[0] + d[1] + d[2]) % 2 == 1) != odd_box;
        if !odd_corner {
            continue;
        }
        let l1 =
            (f[0] - d[0] as f64).abs() + (f[1] - d[1] as f64).abs() + (f[2] - d[2] as f64).abs();
        if l1 < 1.0 {
            return code;
        }
    }
    8
}

/// How the lattice is laid out and refined.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LatticeOptions {
    /// The finest octahedron's horizontal axial length w, mm. Default value: 2 (§5).
    pub w: f64,
    /// Its vertical axial length h, mm. Default value: 4 (§5, h/w = 2).
    pub h: f64,
}

impl Default for LatticeOptions {
    fn default() -> Self {
        LatticeOptions { w: 2.0, h: 4.0 }
    }
}

impl Lattice {
    /// Subdivides the octahedron that encloses the part of `bvh` (centred on its box) down to
    /// level 0, dropping cells whose circumsphere lies outside the part; a cell whose
    /// circumsphere lies inside is [`Class::Inside`] with all its descendants, else
    /// [`Class::Cut`].
    pub fn new(bvh: &MeshBvh, o: &LatticeOptions) -> Lattice {
        let bounds = bvh.mesh().bounds();
        let b = DVec3::new(0.5 * o.w, 0.5 * o.w, 0.5 * o.h);
        let frame = Frame {
            origin: bounds.center().as_dvec3(),
            b,
        };
        let half = bounds.size().as_dvec3() * 0.5 / b;
        // The root |u|₁ ≤ 2^L holds the box when the half sizes sum below 2^L.
        let need = half.x + half.y + half.z;
        let mut level = 1u8;
        while ((1u64 << level) as f64) < need + 1.0 {
            level += 1;
        }
        let root = CellKey {
            shape: Shape::Octa,
            level,
            centre2: [0; 3],
        };
        let mut nodes = vec![Node {
            key: root,
            parent: None,
            children: vec![],
            class: Class::Cut,
        }];
        let mut frontier = vec![0u32];
        while !frontier.is_empty() {
            // Classify the next level's cells in parallel, then link them in order.
            let jobs: Vec<(u32, CellKey, bool)> = frontier
                .iter()
                .filter_map(|&n| {
                    let nd = &nodes[n as usize];
                    nd.key.children().map(|ch| {
                        ch.into_iter()
                            .map(move |c| (n, c, nd.class == Class::Inside))
                            .collect::<Vec<_>>()
                    })
                })
                .flatten()
                .collect();
            use rayon::prelude::*;
            let classes: Vec<Option<Class>> = jobs
                .par_iter()
                .map(|&(_, c, inside)| {
                    if inside {
                        return Some(Class::Inside);
                    }
                    let r = frame.circumradius(&c);
                    let d = bvh.signed_distance(frame.to_mm(c.centre()).as_vec3()) as f64;
                    if d > r * (1.0 + 1e-9) + 1e-6 {
                        None
                    } else if d < -r * (1.0 + 1e-9) - 1e-6 {
                        Some(Class::Inside)
                    } else {
                        Some(Class::Cut)
                    }
                })
                .collect();
            frontier.clear();
            for ((parent, key, _), class) in jobs.into_iter().zip(classes) {
                let Some(class) = class else { continue };
                let id = nodes.len() as u32;
                nodes.push(Node {
                    key,
                    parent: Some(parent),
                    children: vec![],
                    class,
                });
                nodes[parent as usize].children.push(id);
                frontier.push(id);
            }
        }
        let leaves: Vec<u32> = (0..nodes.len() as u32)
            .filter(|&n| nodes[n as usize].children.is_empty() && nodes[n as usize].key.level == 0)
            .collect();
        let mut l = Lattice {
            frame,
            nodes,
            leaves,
            table: PieceTable::default(),
        };
        l.rebuild_table();
        l
    }

    /// The leaf cells' keys, in leaf order.
    pub fn cells(&self) -> impl Iterator<Item = &CellKey> + '_ {
        self.leaves.iter().map(|&n| &self.nodes[n as usize].key)
    }

    /// The lookup table.
    pub fn table(&self) -> &PieceTable {
        &self.table
    }

    /// Rebuilds the point → leaf table from the current leaves.
    pub fn rebuild_table(&mut self) {
        let mut fine = Vec::new();
        let (mut lo, mut hi) = ([i64::MAX; 3], [i64::MIN; 3]);
        let mut per_leaf = Vec::with_capacity(self.leaves.len());
        for &n in &self.leaves {
            fine.clear();
            self.nodes[n as usize].key.finest(&mut fine);
            for k in &fine {
                for a in 0..3 {
                    // The boxes a level-0 cell touches: centre ± 1 in q.
                    lo[a] = lo[a].min(k.centre2[a].div_euclid(2) - 1);
                    hi[a] = hi[a].max(k.centre2[a].div_euclid(2) + 1);
                }
            }
            per_leaf.push(fine.clone());
        }
        if self.leaves.is_empty() {
            self.table = PieceTable::default();
            return;
        }
        let dims = [0, 1, 2].map(|a| (hi[a] - lo[a] + 1) as usize);
        let mut slots = vec![NONE; 9 * dims[0] * dims[1] * dims[2]];
        let index = |b: [i64; 3]| {
            let r = [0, 1, 2].map(|a| (b[a] - lo[a]) as usize);
            (r[2] * dims[1] + r[1]) * dims[0] + r[0]
        };
        for (li, fine) in per_leaf.iter().enumerate() {
            for k in fine {
                match k.shape {
                    Shape::Octa => {
                        let c = k.centre2.map(|x| x / 2);
                        for code in 0..8 {
                            let d = [code & 1, (code >> 1) & 1, (code >> 2) & 1];
                            let bx = [c[0] - d[0], c[1] - d[1], c[2] - d[2]];
                            slots[9 * index(bx) + code as usize] = li as u32;
                        }
                    }
                    _ => {
                        let bx = k.centre2.map(|x| x.div_euclid(2));
                        slots[9 * index(bx) + 8] = li as u32;
                    }
                }
            }
        }
        self.table = PieceTable { lo, dims, slots };
    }

    /// The leaf (index into [`Self::leaves`]) holding the point q, if any.
    pub fn leaf_at(&self, q: DVec3) -> Option<usize> {
        let t = &self.table;
        let fl = q.floor();
        let bx = [fl.x as i64, fl.y as i64, fl.z as i64];
        let r: Vec<i64> = (0..3).map(|a| bx[a] - t.lo[a]).collect();
        if (0..3).any(|a| r[a] < 0 || r[a] >= t.dims[a] as i64) {
            return None;
        }
        let f = (q - fl).to_array();
        let odd = (bx[0] + bx[1] + bx[2]).rem_euclid(2) == 1;
        let slot = piece_slot(f, odd);
        let i =
            ((r[2] as usize * t.dims[1] + r[1] as usize) * t.dims[0] + r[0] as usize) * 9 + slot;
        let v = t.slots[i];
        (v != NONE).then_some(v as usize)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn all_finest(root: CellKey) -> Vec<CellKey> {
        let mut v = Vec::new();
        root.finest(&mut v);
        v
    }

    #[test]
    fn children_volumes_sum_to_the_parents() {
        for shape in [Shape::Octa, Shape::TetEven, Shape::TetOdd] {
            let k = CellKey {
                shape,
                level: 3,
                centre2: [0, 0, 0],
            };
            let ch = k.children().unwrap();
            assert_eq!(ch.len(), if shape == Shape::Octa { 14 } else { 5 });
            let sum: u64 = ch.iter().map(|c| c.volume_thirds()).sum();
            assert_eq!(sum, k.volume_thirds(), "{shape:?}");
            let sum: f64 = ch.iter().map(|c| c.volume_q()).sum();
            assert!((sum / k.volume_q() - 1.0).abs() < 1e-14, "{shape:?}");
            // Every child's vertices lie in the parent.
            for c in &ch {
                for v in c.vertices() {
                    assert!(k.contains(v), "{shape:?}: {c:?} vertex {v}");
                }
            }
        }
    }

    /// Random points of an octahedron of level 3 lie in exactly one of its level-0 cells
    /// (boundaries have measure zero), and the level-0 cells are the standard honeycomb:
    /// octahedra at odd integer points, tetrahedra one per unit box.
    #[test]
    fn the_subdivision_tiles_without_gaps_or_overlaps() {
        let root = CellKey {
            shape: Shape::Octa,
            level: 3,
            centre2: [0, 0, 0],
        };
        let fine = all_finest(root);
        let vol: u64 = fine.iter().map(|c| c.volume_thirds()).sum();
        assert_eq!(vol, root.volume_thirds());
        for k in &fine {
            match k.shape {
                Shape::Octa => {
                    assert!(k.centre2.iter().all(|x| x % 2 == 0));
                    assert_eq!(
                        k.centre2.iter().map(|x| x / 2).sum::<i64>().rem_euclid(2),
                        1
                    );
                }
                _ => assert!(k.centre2.iter().all(|x| x.rem_euclid(2) == 1)),
            }
        }
        let mut r = geom::rand::Xorshift64::new(0x9E37_79B9_7F4A_7C15);
        let mut rnd = || r.f64();
        let mut tried = 0;
        while tried < 4000 {
            let q = DVec3::new(rnd(), rnd(), rnd()) * 16.0 - 8.0;
            if !root.contains(q) {
                continue;
            }
            tried += 1;
            let n = fine.iter().filter(|c| c.contains(q)).count();
            assert_eq!(n, 1, "{q} lies in {n} cells");
        }
    }
}
