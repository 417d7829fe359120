//! 3D Delaunay tetrahedralisation: Bowyer–Watson insertion on Shewchuk's exact adaptive
//! predicates (the `robust` crate), points inserted in a biased randomised order sorted along a
//! space-filling curve within each round (BRIO), so locating each point is a short walk and the
//! whole runs in near-linear time.
//!
//! The triangulation is closed with an infinite vertex: every hull face carries an infinite
//! tetrahedron, so points outside the hull are inserted like any other (their conflict zone
//! includes the hull faces they see). A point is in conflict with a finite tetrahedron iff it
//! lies strictly inside its circumsphere, and with an infinite one iff it lies strictly beyond
//! its hull face, or on the face's plane and strictly inside the neighbouring circumsphere (the
//! plane cuts that ball in the face's circumdisk). With exact predicates this strict test makes
//! the conflict zone star-shaped from the point with every boundary face strictly visible, so
//! co-spherical and coplanar inputs (grids) give no flat or inverted tetrahedra. Duplicates are
//! merged into the first point at their position before any insertion.

use robust::{Coord3D, insphere, orient2d, orient3d};

/// The infinite vertex.
const INF: u32 = u32::MAX;
/// No neighbour yet (only while a cavity is being filled).
const NONE: u32 = u32::MAX;
/// The face opposite vertex i of a tetrahedron, ordered so that the tetrahedron's own side
/// is positive: orient3d(face, vertex i) > 0 when the tetrahedron is positive.
const FACES: [[usize; 3]; 4] = [[1, 3, 2], [0, 2, 3], [0, 3, 1], [0, 1, 2]];

/// A Delaunay tetrahedralisation of a point set.
#[derive(Clone, Debug, PartialEq)]
pub struct Delaunay {
    /// The tetrahedra, as indices of input points, each positively oriented
    /// (`robust::orient3d(a, b, c, d) > 0`).
    pub tets: Vec<[u32; 4]>,
    /// The convex hull's faces, oriented so that `robust::orient3d(a, b, c, q) <= 0` for every
    /// input point q (the points lie on their negative side).
    pub hull: Vec<[u32; 3]>,
    /// For each input point, the point it is a vertex as: itself, or the first input point at
    /// the same position.
    pub vertex_of: Vec<u32>,
}

/// Why a point set has no tetrahedralisation.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum DelaunayError {
    /// A coordinate is NaN or infinite.
    #[error("point {0} has a coordinate that is not a finite number")]
    NonFinite(usize),
    /// All points lie in one plane (or on one line, or at one place): no tetrahedron.
    #[error("the {0} points are coplanar: they span no tetrahedron")]
    Flat(usize),
    /// More points than 32-bit indices address.
    #[error("{0} points: at most {max} can be tetrahedralised", max = u32::MAX - 1)]
    TooMany(usize),
}

impl Delaunay {
    /// The tetrahedralisation of `points` (mm, or any unit).
    pub fn new(points: &[[f64; 3]]) -> Result<Delaunay, DelaunayError> {
        if points.len() >= INF as usize {
            return Err(DelaunayError::TooMany(points.len()));
        }
        if let Some(i) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(DelaunayError::NonFinite(i));
        }
        let vertex_of = first_at_each_place(points);
        let unique: Vec<u32> = (0..points.len() as u32)
            .filter(|&i| vertex_of[i as usize] == i)
            .collect();
        let first = initial_simplex(points, &unique).ok_or(DelaunayError::Flat(points.len()))?;
        let mut t = Mesh::new(points, first);
        for i in brio_order(points, &unique, &first) {
            t.insert(i);
        }
        Ok(t.finish(vertex_of))
    }

    /// The unique edges of the tetrahedra, each as (lower index, higher index), sorted.
    pub fn edges(&self) -> Vec<[u32; 2]> {
        let mut e: Vec<[u32; 2]> = self
            .tets
            .iter()
            .flat_map(|t| {
                [(0, 1), (0, 2), (0, 3), (1, 2), (1, 3), (2, 3)]
                    .map(|(a, b)| [t[a].min(t[b]), t[a].max(t[b])])
            })
            .collect();
        e.sort_unstable();
        e.dedup();
        e
    }
}

fn c3(p: &[f64; 3]) -> Coord3D<f64> {
    Coord3D {
        x: p[0],
        y: p[1],
        z: p[2],
    }
}

/// For each point, the first point at its position (itself if none comes before).
fn first_at_each_place(p: &[[f64; 3]]) -> Vec<u32> {
    let mut order: Vec<u32> = (0..p.len() as u32).collect();
    let at = |i: u32| p[i as usize].map(f64::to_bits);
    order.sort_unstable_by_key(|&i| (at(i), i));
    let mut first: Vec<u32> = (0..p.len() as u32).collect();
    for w in order.windows(2) {
        if p[w[0] as usize] == p[w[1] as usize] {
            first[w[1] as usize] = first[w[0] as usize];
        }
    }
    first
}

/// Four of the `unique` points spanning a tetrahedron, positively oriented: the first, the
/// second, the first off their line, the first off their plane.
fn initial_simplex(p: &[[f64; 3]], unique: &[u32]) -> Option<[u32; 4]> {
    let (a, b) = (*unique.first()? as usize, *unique.get(1)? as usize);
    let collinear = |c: usize| {
        let proj = |i: usize, j: usize| {
            let q = |k: usize| robust::Coord {
                x: p[k][i],
                y: p[k][j],
            };
            orient2d(q(a), q(b), q(c)) == 0.0
        };
        proj(0, 1) && proj(1, 2) && proj(0, 2)
    };
    let c = unique[2..]
        .iter()
        .map(|&i| i as usize)
        .find(|&i| !collinear(i))?;
    let (d, o) = unique
        .iter()
        .map(|&i| i as usize)
        .filter(|&i| i > c)
        .map(|i| (i, orient3d(c3(&p[a]), c3(&p[b]), c3(&p[c]), c3(&p[i]))))
        .find(|&(_, o)| o != 0.0)?;
    let s = [a, b, c, d].map(|i| i as u32);
    Some(if o > 0.0 { s } else { [s[1], s[0], s[2], s[3]] })
}

/// The insertion order of the `unique` points but the first simplex's: rounds of doubling
/// size drawn at random (a fixed seed: same input, same output), each sorted along a Morton
/// curve so that consecutive points are close.
fn brio_order(p: &[[f64; 3]], unique: &[u32], first: &[u32; 4]) -> Vec<u32> {
    let mut rest: Vec<u32> = unique
        .iter()
        .copied()
        .filter(|i| !first.contains(i))
        .collect();
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    for i in (1..rest.len()).rev() {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rest.swap(i, (rng % (i as u64 + 1)) as usize);
    }
    let (lo, hi) = p
        .iter()
        .fold(([f64::MAX; 3], [f64::MIN; 3]), |(lo, hi), q| {
            (
                [0, 1, 2].map(|k| lo[k].min(q[k])),
                [0, 1, 2].map(|k| hi[k].max(q[k])),
            )
        });
    let key = |i: u32| {
        let q = &p[i as usize];
        let cell = |k: usize| {
            let s = (hi[k] - lo[k]).max(f64::MIN_POSITIVE);
            (((q[k] - lo[k]) / s * 1023.0) as u64).min(1023)
        };
        morton(cell(0), cell(1), cell(2))
    };
    // Rounds: the last half, the quarter before it, … , the first few.
    let mut end = rest.len();
    while end > 0 {
        let start = if end <= 64 { 0 } else { end / 2 };
        rest[start..end].sort_by_cached_key(|&i| key(i));
        end = start;
    }
    rest
}

/// Interleaves the bits of three 10-bit integers.
fn morton(x: u64, y: u64, z: u64) -> u64 {
    let spread = |mut v: u64| {
        v = (v | (v << 16)) & 0x0300_00FF;
        v = (v | (v << 8)) & 0x0300_F00F;
        v = (v | (v << 4)) & 0x030C_30C3;
        (v | (v << 2)) & 0x0924_9249
    };
    spread(x) | (spread(y) << 1) | (spread(z) << 2)
}

/// The triangulation being built: tetrahedra (some infinite) with their neighbours.
struct Mesh<'p> {
    p: &'p [[f64; 3]],
    verts: Vec<[u32; 4]>,
    /// nbr[t][i]: the tetrahedron across the face opposite vertex i.
    nbr: Vec<[u32; 4]>,
    alive: Vec<bool>,
    free: Vec<u32>,
    /// Per tetrahedron, the insertion that last found it in (`stamp`) or out (`!stamp`) of
    /// conflict.
    seen: Vec<u32>,
    stamp: u32,
    /// Where the next walk starts.
    last: u32,
    rng: u32,
    // Scratch of an insertion.
    stack: Vec<u32>,
    cavity: Vec<u32>,
    boundary: Vec<(u32, usize)>,
    open: Vec<(u64, u32, usize)>,
}

impl<'p> Mesh<'p> {
    /// The first simplex and the four infinite tetrahedra on its faces.
    fn new(p: &'p [[f64; 3]], s: [u32; 4]) -> Mesh<'p> {
        let mut m = Mesh {
            p,
            verts: Vec::new(),
            nbr: Vec::new(),
            alive: Vec::new(),
            free: Vec::new(),
            seen: Vec::new(),
            stamp: 0,
            last: 0,
            rng: 1,
            stack: Vec::new(),
            cavity: Vec::new(),
            boundary: Vec::new(),
            open: Vec::new(),
        };
        let t0 = m.add(s);
        let mut outer = Vec::new();
        for (i, f) in FACES.iter().enumerate() {
            // The hull side of the face is the infinite tetrahedron's own.
            let o = m.add([s[f[0]], s[f[2]], s[f[1]], INF]);
            m.nbr[t0 as usize][i] = o;
            m.nbr[o as usize][3] = t0;
            outer.push(o);
        }
        m.glue(&outer, INF);
        m
    }

    fn add(&mut self, v: [u32; 4]) -> u32 {
        match self.free.pop() {
            Some(t) => {
                let k = t as usize;
                (self.verts[k], self.nbr[k], self.alive[k]) = (v, [NONE; 4], true);
                t
            }
            None => {
                self.verts.push(v);
                self.nbr.push([NONE; 4]);
                self.alive.push(true);
                self.seen.push(0);
                (self.verts.len() - 1) as u32
            }
        }
    }

    fn pt(&self, v: u32) -> Coord3D<f64> {
        c3(&self.p[v as usize])
    }

    /// orient3d of face i of tetrahedron t and point q (positive: q on t's side).
    fn side(&self, t: u32, i: usize, q: Coord3D<f64>) -> f64 {
        let v = &self.verts[t as usize];
        let f = FACES[i].map(|k| self.pt(v[k]));
        orient3d(f[0], f[1], f[2], q)
    }

    /// Is q strictly inside the circumsphere of finite tetrahedron t?
    fn in_sphere(&self, t: u32, q: Coord3D<f64>) -> bool {
        let v = self.verts[t as usize].map(|k| self.pt(k));
        insphere(v[0], v[1], v[2], v[3], q) > 0.0
    }

    /// Is q in conflict with tetrahedron t (see the module's doc)?
    fn conflict(&self, t: u32, q: Coord3D<f64>) -> bool {
        if self.verts[t as usize][3] != INF {
            return self.in_sphere(t, q);
        }
        let o = self.side(t, 3, q);
        // The infinite tetrahedron's side of its hull face is the hull's outside.
        o > 0.0 || (o == 0.0 && self.in_sphere(self.nbr[t as usize][3], q))
    }

    /// Inserts point `i` (at a position no vertex has).
    fn insert(&mut self, i: u32) {
        let q = self.pt(i);
        let t = self.locate(q);
        self.dig(t, q);
        self.fill(i);
    }

    /// A finite tetrahedron whose closed inside holds q, or an infinite one in conflict with
    /// q: a visibility walk, starting each step at a random face (it ends for Delaunay
    /// triangulations; a scan of every tetrahedron backs it up all the same).
    fn locate(&mut self, q: Coord3D<f64>) -> u32 {
        let mut t = self.last;
        let mut steps = 0usize;
        'walk: loop {
            steps += 1;
            if steps > 64 + self.verts.len() {
                return self.scan(q);
            }
            if self.verts[t as usize][3] == INF {
                if self.conflict(t, q) {
                    return t;
                }
                // q is on the hull's side of this face, or on its plane outside its
                // circumdisk: walk on from the finite neighbour.
                t = self.nbr[t as usize][3];
                continue;
            }
            self.rng ^= self.rng << 13;
            self.rng ^= self.rng >> 17;
            self.rng ^= self.rng << 5;
            let start = (self.rng % 4) as usize;
            for k in 0..4 {
                let f = (start + k) % 4;
                if self.side(t, f, q) < 0.0 {
                    t = self.nbr[t as usize][f];
                    continue 'walk;
                }
            }
            return t;
        }
    }

    /// [`Self::locate`] by looking at every tetrahedron for one in conflict with q.
    fn scan(&self, q: Coord3D<f64>) -> u32 {
        (0..self.verts.len() as u32)
            .find(|&t| self.alive[t as usize] && self.conflict(t, q))
            .expect("a point off every vertex conflicts with some tetrahedron")
    }

    /// The conflict zone of q from tetrahedron t (in conflict): its tetrahedra in `cavity`,
    /// its boundary faces (the tetrahedron inside, the face) in `boundary`.
    fn dig(&mut self, t: u32, q: Coord3D<f64>) {
        self.stamp = self.stamp.wrapping_add(2);
        let (yes, no) = (self.stamp, self.stamp | 1);
        self.cavity.clear();
        self.boundary.clear();
        self.stack.clear();
        self.stack.push(t);
        self.seen[t as usize] = yes;
        while let Some(c) = self.stack.pop() {
            self.cavity.push(c);
            for f in 0..4 {
                let n = self.nbr[c as usize][f];
                let s = self.seen[n as usize];
                if s == yes {
                    continue;
                }
                if s != no && self.conflict(n, q) {
                    self.seen[n as usize] = yes;
                    self.stack.push(n);
                } else {
                    self.seen[n as usize] = no;
                    self.boundary.push((c, f));
                }
            }
        }
    }

    /// Replaces the cavity by the tetrahedra joining point i to its boundary faces.
    fn fill(&mut self, i: u32) {
        let mut made = Vec::with_capacity(self.boundary.len());
        for k in 0..self.boundary.len() {
            let (c, f) = self.boundary[k];
            let (cv, outside) = (self.verts[c as usize], self.nbr[c as usize][f]);
            let face = FACES[f].map(|j| cv[j]);
            let t = self.add(normalized([face[0], face[1], face[2], i]));
            // The face opposite i is the boundary face: link it both ways.
            let at = self.verts[t as usize].iter().position(|&v| v == i).unwrap();
            self.nbr[t as usize][at] = outside;
            let back = self.nbr[outside as usize]
                .iter()
                .position(|&n| n == c)
                .expect("a boundary face's outside tetrahedron points back into the cavity");
            self.nbr[outside as usize][back] = t;
            made.push(t);
        }
        // Freed only now: a slot reused above would have lost the boundary's faces.
        for k in 0..self.cavity.len() {
            let c = self.cavity[k];
            self.alive[c as usize] = false;
            self.free.push(c);
        }
        self.glue(&made, i);
        self.last = *made
            .iter()
            .find(|&&t| self.verts[t as usize][3] != INF)
            .unwrap_or(&made[0]);
    }

    /// Links the open faces of the `new` tetrahedra, which all hold vertex `apex`: each open
    /// face is `apex` and an edge of the cavity's boundary, and two tetrahedra share each such
    /// edge. Sorting the faces by their edge pairs them.
    fn glue(&mut self, new: &[u32], apex: u32) {
        self.open.clear();
        for &t in new {
            let v = self.verts[t as usize];
            for f in 0..4 {
                if self.nbr[t as usize][f] != NONE {
                    continue;
                }
                let mut e = FACES[f].map(|j| v[j]).into_iter().filter(|&x| x != apex);
                let (a, b) = (e.next().unwrap(), e.next().unwrap());
                let key = (u64::from(a.min(b)) << 32) | u64::from(a.max(b));
                self.open.push((key, t, f));
            }
        }
        self.open.sort_unstable_by_key(|o| o.0);
        for k in (0..self.open.len()).step_by(2) {
            let ((ka, t, f), (kb, u, g)) = (self.open[k], self.open[k + 1]);
            debug_assert_eq!(ka, kb, "every new face has a partner");
            self.nbr[t as usize][f] = u;
            self.nbr[u as usize][g] = t;
        }
    }

    fn finish(self, vertex_of: Vec<u32>) -> Delaunay {
        let mut tets = Vec::new();
        let mut hull = Vec::new();
        for (t, v) in self.verts.iter().enumerate() {
            if !self.alive[t] {
                continue;
            }
            if v[3] == INF {
                // Its face has the outside on its positive side, the points on the negative.
                hull.push([v[0], v[1], v[2]]);
            } else {
                tets.push(*v);
            }
        }
        Delaunay {
            tets,
            hull,
            vertex_of,
        }
    }
}

/// The same oriented tetrahedron with the infinite vertex, if any, last (an even permutation).
fn normalized(mut v: [u32; 4]) -> [u32; 4] {
    if let Some(j) = v[..3].iter().position(|&x| x == INF) {
        v.swap(j, 3);
        let (a, b) = match j {
            0 => (1, 2),
            1 => (0, 2),
            _ => (0, 1),
        };
        v.swap(a, b);
    }
    v
}
