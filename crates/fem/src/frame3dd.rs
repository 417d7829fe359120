//! Frame3DD input files (the reference frame analyser of the field, by H. P. Gavin): reading
//! them and solving their static load cases, so its example library checks our beams.
//!
//! Supported: general sections (Ax, Asy, Asz, Jxx, Iyy, Izz), roll angle, shear deformation,
//! geometric stiffness (axial forces iterated to a fixed point), self-weight, nodal loads,
//! uniform, trapezoidal and internal concentrated member loads, temperature loads and
//! prescribed displacements. Member loads become consistent (Hermite) nodal loads, which are
//! the exact fixed-end forces of Euler–Bernoulli members. Dynamic modes are not analysed (the
//! file's modal section is ignored, and [`Frame3dd::skipped`] says so).
//! Local axes follow Frame3DD's Z-vertical convention: x along the member, y horizontal for a
//! non-vertical member with zero roll. Quantities are in the file's own consistent units (no
//! conversion); node and member indices here are 0-based (1-based in the file).

use crate::sparse::{matvec, solve_held};

/// One member: its nodes and its general section.
#[derive(Clone, Debug, PartialEq)]
pub struct Member {
    /// The first node.
    pub n1: usize,
    /// The second node.
    pub n2: usize,
    /// Cross-section area.
    pub ax: f64,
    /// Shear area along local y.
    pub asy: f64,
    /// Shear area along local z.
    pub asz: f64,
    /// Torsion constant.
    pub jxx: f64,
    /// Second moment of area about local y.
    pub iyy: f64,
    /// Second moment of area about local z.
    pub izz: f64,
    /// Young's modulus.
    pub e: f64,
    /// Shear modulus.
    pub g: f64,
    /// Roll about the member axis, radians (degrees in the file).
    pub roll: f64,
    /// Mass density (for self-weight).
    pub density: f64,
}

/// A member load in local coordinates.
#[derive(Clone, Debug, PartialEq)]
pub enum MemberLoad {
    /// Uniform load per length along local (x, y, z).
    Uniform {
        /// The loaded member.
        member: usize,
        /// Load per length, local (x, y, z).
        w: [f64; 3],
    },
    /// Per local axis: from x1 to x2 (distance from node 1) the load goes linearly w1 → w2.
    Trapezoidal {
        /// The loaded member.
        member: usize,
        /// Per local axis (x, y, z): [x1, x2, w1, w2].
        segs: [[f64; 4]; 3],
    },
    /// A point force (local x, y, z) at distance x from node 1.
    Point {
        /// The loaded member.
        member: usize,
        /// The force, local (x, y, z).
        p: [f64; 3],
        /// Its distance from the first node.
        x: f64,
    },
    /// Expansion coefficient, section depths hy, hz, and the four face temperatures.
    Temperature {
        /// The loaded member.
        member: usize,
        /// Thermal expansion coefficient.
        alpha: f64,
        /// Section depth along local y.
        hy: f64,
        /// Section depth along local z.
        hz: f64,
        /// Temperature changes of the faces +y, −y, +z, −z.
        t: [f64; 4],
    },
}

/// One static load case of a Frame3DD file.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LoadCase {
    /// Gravitational acceleration (x, y, z) for self-weight.
    pub gravity: [f64; 3],
    /// (node, Fx, Fy, Fz, Mxx, Myy, Mzz).
    pub nodal: Vec<(usize, [f64; 6])>,
    /// Member loads.
    pub member: Vec<MemberLoad>,
    /// (node, six displacements) prescribed on the node's restrained DOFs.
    pub prescribed: Vec<(usize, [f64; 6])>,
}

/// A Frame3DD model: nodes, restraints, members, analysis flags and static load cases.
#[derive(Clone, Debug, Default)]
pub struct Frame3dd {
    /// The file's first line.
    pub title: String,
    /// Node positions.
    pub nodes: Vec<[f64; 3]>,
    /// Per node, per DOF: restrained?
    pub restraints: Vec<[bool; 6]>,
    /// The members.
    pub members: Vec<Member>,
    /// Include shear deformation.
    pub shear: bool,
    /// Include geometric stiffness (axial forces iterated to a fixed point).
    pub geometric: bool,
    /// The static load cases.
    pub cases: Vec<LoadCase>,
    /// What the file holds that is not analysed.
    pub skipped: Vec<String>,
    /// Internal concentrated loads as Frame3DD 20140514 turns them into fixed-end forces,
    /// where it departs from statics: the axial part is split P·x/L to the first node (the
    /// mirror image of statics), and with shear deformation each plane's fixed-end forces use
    /// the other plane's shear factor. Off by default (statics and the exact shear-deformable
    /// fixed-end forces); on, our results reproduce Frame3DD's engine.
    pub frame3dd_member_loads: bool,
}

/// Displacements (per node, 6) and reactions (per restrained node, 6) of one load case.
#[derive(Clone, Debug)]
pub struct CaseResult {
    /// Per node: (ux, uy, uz, θx, θy, θz), global.
    pub displacements: Vec<[f64; 6]>,
    /// Per node with a restraint: (node, forces and moments), zero on its free DOFs.
    pub reactions: Vec<(usize, [f64; 6])>,
    /// RMS relative equilibrium error ‖K u − F − R‖ / ‖F‖ over free DOFs.
    pub equilibrium_error: f64,
    /// Linear solves done (geometric-stiffness iterations; 1 without).
    pub iterations: usize,
}

/// Why a Frame3DD file could not be read or solved.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum Frame3ddError {
    /// The file is malformed.
    #[error("line {line}: {why}")]
    Parse {
        /// The line (1-based) where it went wrong.
        line: usize,
        /// What is wrong.
        why: String,
    },
    /// A member has zero length (its nodes coincide); its number, 1-based as in the file.
    #[error("member {0}: zero length")]
    ZeroLength(usize),
    /// The free-DOF stiffness is not positive definite: the restraints do not hold it.
    #[error("the structure is not stable under its restraints (singular stiffness)")]
    Singular,
}

/// Tokens with their line numbers, comments (`#`…) removed, the title line skipped.
struct Tokens {
    toks: Vec<(usize, String)>,
    pos: usize,
}

impl Tokens {
    fn new(text: &str) -> (String, Tokens) {
        let mut lines = text.lines();
        let title = lines.next().unwrap_or("").trim().to_string();
        let toks = lines
            .enumerate()
            .flat_map(|(i, l)| {
                let l = l.split('#').next().unwrap_or("");
                l.split(|c: char| c.is_whitespace() || c == ',')
                    .filter(|t| !t.is_empty())
                    .map(move |t| (i + 2, t.to_string()))
                    .collect::<Vec<_>>()
            })
            .collect();
        (title, Tokens { toks, pos: 0 })
    }
    fn line(&self) -> usize {
        self.toks
            .get(self.pos)
            .or(self.toks.last())
            .map_or(1, |t| t.0)
    }
    fn num(&mut self, what: &str) -> Result<f64, Frame3ddError> {
        let line = self.line();
        let (_, t) = self.toks.get(self.pos).ok_or(Frame3ddError::Parse {
            line,
            why: format!("file ends where {what} was expected"),
        })?;
        let v = t.parse::<f64>().map_err(|_| Frame3ddError::Parse {
            line,
            why: format!("{what}: {t:?} is not a number"),
        })?;
        self.pos += 1;
        Ok(v)
    }
    fn count(&mut self, what: &str) -> Result<usize, Frame3ddError> {
        let line = self.line();
        let v = self.num(what)?;
        if v < 0.0 || v.fract() != 0.0 || v > 1e8 {
            return Err(Frame3ddError::Parse {
                line,
                why: format!("{what}: {v} is not a count"),
            });
        }
        Ok(v as usize)
    }
    fn index(&mut self, what: &str, n: usize) -> Result<usize, Frame3ddError> {
        let line = self.line();
        let i = self.count(what)?;
        if i == 0 || i > n {
            return Err(Frame3ddError::Parse {
                line,
                why: format!("{what} {i} is not in 1..={n}"),
            });
        }
        Ok(i - 1)
    }
    fn nums<const N: usize>(&mut self, what: &str) -> Result<[f64; N], Frame3ddError> {
        let mut a = [0.0; N];
        for x in &mut a {
            *x = self.num(what)?;
        }
        Ok(a)
    }
}

impl Frame3dd {
    /// Parses the text of a `.3dd` file.
    pub fn parse(text: &str) -> Result<Frame3dd, Frame3ddError> {
        let (title, mut t) = Tokens::new(text);
        let mut f = Frame3dd {
            title,
            ..Default::default()
        };
        let nn = t.count("number of nodes")?;
        f.nodes = vec![[0.0; 3]; nn];
        f.restraints = vec![[false; 6]; nn];
        for _ in 0..nn {
            let j = t.index("node number", nn)?;
            let [x, y, z, _r] = t.nums::<4>("node coordinates")?;
            f.nodes[j] = [x, y, z];
        }
        let nr = t.count("number of restrained nodes")?;
        for _ in 0..nr {
            let j = t.index("restrained node", nn)?;
            let r = t.nums::<6>("restraint flags")?;
            f.restraints[j] = r.map(|v| v != 0.0);
        }
        let ne = t.count("number of frame elements")?;
        f.members = vec![
            Member {
                n1: 0,
                n2: 0,
                ax: 0.0,
                asy: 0.0,
                asz: 0.0,
                jxx: 0.0,
                iyy: 0.0,
                izz: 0.0,
                e: 0.0,
                g: 0.0,
                roll: 0.0,
                density: 0.0
            };
            ne
        ];
        for _ in 0..ne {
            let e = t.index("element number", ne)?;
            let (n1, n2) = (t.index("element node", nn)?, t.index("element node", nn)?);
            let [ax, asy, asz, jxx, iyy, izz, em, g, roll, density] =
                t.nums::<10>("element properties")?;
            f.members[e] = Member {
                n1,
                n2,
                ax,
                asy,
                asz,
                jxx,
                iyy,
                izz,
                e: em,
                g,
                roll: roll.to_radians(),
                density,
            };
        }
        f.shear = t.num("shear flag")? != 0.0;
        f.geometric = t.num("geometric stiffness flag")? != 0.0;
        let _ = t.nums::<3>("plot scales and dx")?;
        let nl = t.count("number of load cases")?;
        for _ in 0..nl {
            let mut c = LoadCase {
                gravity: t.nums::<3>("gravity")?,
                ..Default::default()
            };
            for _ in 0..t.count("number of loaded nodes")? {
                let j = t.index("loaded node", nn)?;
                c.nodal.push((j, t.nums::<6>("nodal load")?));
            }
            for _ in 0..t.count("number of uniform loads")? {
                let member = t.index("uniform load element", ne)?;
                c.member.push(MemberLoad::Uniform {
                    member,
                    w: t.nums::<3>("uniform load")?,
                });
            }
            for _ in 0..t.count("number of trapezoidal loads")? {
                let member = t.index("trapezoidal load element", ne)?;
                let v = t.nums::<12>("trapezoidal load")?;
                c.member.push(MemberLoad::Trapezoidal {
                    member,
                    segs: std::array::from_fn(|a| std::array::from_fn(|q| v[4 * a + q])),
                });
            }
            for _ in 0..t.count("number of internal concentrated loads")? {
                let member = t.index("concentrated load element", ne)?;
                let [px, py, pz, x] = t.nums::<4>("concentrated load")?;
                c.member.push(MemberLoad::Point {
                    member,
                    p: [px, py, pz],
                    x,
                });
            }
            for _ in 0..t.count("number of temperature loads")? {
                let member = t.index("temperature load element", ne)?;
                let [alpha, hy, hz, a, b, cc, d] = t.nums::<7>("temperature load")?;
                c.member.push(MemberLoad::Temperature {
                    member,
                    alpha,
                    hy,
                    hz,
                    t: [a, b, cc, d],
                });
            }
            for _ in 0..t.count("number of prescribed displacements")? {
                let j = t.index("prescribed node", nn)?;
                c.prescribed
                    .push((j, t.nums::<6>("prescribed displacement")?));
            }
            f.cases.push(c);
        }
        if t.pos < t.toks.len() && t.toks[t.pos].1 != "0" {
            f.skipped.push(
                "dynamic modes (modal analysis is not implemented; static cases only)".into(),
            );
        }
        Ok(f)
    }

    /// Local axes of member m as rows (x, y, z), Frame3DD's Z-vertical convention.
    fn axes(&self, m: &Member) -> ([[f64; 3]; 3], f64) {
        let (a, b) = (self.nodes[m.n1], self.nodes[m.n2]);
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let [cx, cy, cz] = d.map(|x| x / l);
        let (cp, sp) = (m.roll.cos(), m.roll.sin());
        let r = if cz.abs() == 1.0 {
            [[0.0, 0.0, cz], [-cz * sp, cp, 0.0], [-cz * cp, -sp, 0.0]]
        } else {
            let den = (1.0 - cz * cz).sqrt();
            [
                [cx, cy, cz],
                [
                    (-cx * cz * sp - cy * cp) / den,
                    (-cy * cz * sp + cx * cp) / den,
                    sp * den,
                ],
                [
                    (-cx * cz * cp + cy * sp) / den,
                    (-cy * cz * cp - cx * sp) / den,
                    cp * den,
                ],
            ]
        };
        (r, l)
    }

    /// Shear-deformation parameters φ_y = 12 E I_z / (G A_sy L²) and φ_z = 12 E I_y / (G A_sz L²)
    /// (zero when shear deformation is neglected).
    fn shear_factors(&self, m: &Member, l: f64) -> (f64, f64) {
        if self.shear {
            (
                12.0 * m.e * m.izz / (m.g * m.asy * l * l),
                12.0 * m.e * m.iyy / (m.g * m.asz * l * l),
            )
        } else {
            (0.0, 0.0)
        }
    }

    /// Local 12×12 stiffness (elastic, plus geometric for axial force `t`, tension > 0).
    fn local_k(&self, m: &Member, l: f64, t: f64) -> [[f64; 12]; 12] {
        let mut k = [[0.0; 12]; 12];
        let (ksy, ksz) = self.shear_factors(m, l);
        let mut put = |i: usize, j: usize, v: f64| {
            k[i][j] += v;
            if i != j {
                k[j][i] += v;
            }
        };
        let ea = m.e * m.ax / l;
        let gj = m.g * m.jxx / l;
        put(0, 0, ea);
        put(6, 6, ea);
        put(0, 6, -ea);
        put(3, 3, gj);
        put(9, 9, gj);
        put(3, 9, -gj);
        // Bending in the local x–y plane (v, θz), Timoshenko-corrected.
        let (ez, s) = (m.e * m.izz, 1.0 + ksy);
        let (b12, b6, b4, b2) = (
            12.0 * ez / (l.powi(3) * s),
            6.0 * ez / (l * l * s),
            (4.0 + ksy) * ez / (l * s),
            (2.0 - ksy) * ez / (l * s),
        );
        for (i, j, v) in [
            (1, 1, b12),
            (7, 7, b12),
            (1, 7, -b12),
            (1, 5, b6),
            (1, 11, b6),
            (5, 7, -b6),
            (7, 11, -b6),
            (5, 5, b4),
            (11, 11, b4),
            (5, 11, b2),
        ] {
            put(i, j, v);
        }
        // Bending in the local x–z plane (w, θy).
        let (ey, s) = (m.e * m.iyy, 1.0 + ksz);
        let (b12, b6, b4, b2) = (
            12.0 * ey / (l.powi(3) * s),
            6.0 * ey / (l * l * s),
            (4.0 + ksz) * ey / (l * s),
            (2.0 - ksz) * ey / (l * s),
        );
        for (i, j, v) in [
            (2, 2, b12),
            (8, 8, b12),
            (2, 8, -b12),
            (2, 4, -b6),
            (2, 10, -b6),
            (4, 8, b6),
            (8, 10, b6),
            (4, 4, b4),
            (10, 10, b4),
            (4, 10, b2),
        ] {
            put(i, j, v);
        }
        if self.geometric && t != 0.0 {
            // Consistent geometric stiffness (Przemieniecki).
            let (a, b, c, d) = (
                6.0 * t / (5.0 * l),
                t / 10.0,
                2.0 * t * l / 15.0,
                -t * l / 30.0,
            );
            for (i, j, v) in [
                (1, 1, a),
                (7, 7, a),
                (1, 7, -a),
                (1, 5, b),
                (1, 11, b),
                (5, 7, -b),
                (7, 11, -b),
                (5, 5, c),
                (11, 11, c),
                (5, 11, d),
            ] {
                put(i, j, v);
            }
            for (i, j, v) in [
                (2, 2, a),
                (8, 8, a),
                (2, 8, -a),
                (2, 4, -b),
                (2, 10, -b),
                (4, 8, b),
                (8, 10, b),
                (4, 4, c),
                (10, 10, c),
                (4, 10, d),
            ] {
                put(i, j, v);
            }
            // Torsion under axial force (Wagner term, polar radius of gyration² ≈ J/A).
            let tw = t * m.jxx / (m.ax * l);
            put(3, 3, tw);
            put(9, 9, tw);
            put(3, 9, -tw);
        }
        k
    }

    /// Consistent local nodal loads of a member for one load case (12, local).
    fn local_loads(&self, c: &LoadCase, mi: usize, r: &[[f64; 3]; 3], l: f64) -> [f64; 12] {
        let m = &self.members[mi];
        let mut f = [0.0; 12];
        // Shape functions at ξ = x/L: (axial1, v1, θz1, axial2, v2, θz2) and w uses −θ.
        // Transverse shape functions of the shear-deformable member (interdependent
        // interpolation; Hermite when φ = 0): exact homogeneous solutions, so the consistent
        // loads are the exact fixed-end forces, with or without shear deformation.
        let (phi_y, phi_z) = self.shear_factors(m, l);
        let transverse = |x: f64, phi: f64| {
            let s = x / l;
            let d = 1.0 + phi;
            [
                (1.0 - 3.0 * s * s + 2.0 * s.powi(3) + phi * (1.0 - s)) / d,
                l * (s - 2.0 * s * s + s.powi(3) + 0.5 * phi * (s - s * s)) / d,
                (3.0 * s * s - 2.0 * s.powi(3) + phi * s) / d,
                l * (s.powi(3) - s * s - 0.5 * phi * (s - s * s)) / d,
            ]
        };
        let compat = self.frame3dd_member_loads;
        let point = |f: &mut [f64; 12], x: f64, p: [f64; 3], concentrated: bool| {
            let s = x / l;
            // Statics gives the nearer end the larger axial share; for internal concentrated
            // loads Frame3DD mirrors it, and takes each plane's shear factor from the other
            // plane (see `frame3dd_member_loads`).
            let quirks = concentrated && compat;
            let (a1, a2) = if quirks { (s, 1.0 - s) } else { (1.0 - s, s) };
            let (phi_y, phi_z) = if quirks {
                (phi_z, phi_y)
            } else {
                (phi_y, phi_z)
            };
            f[0] += a1 * p[0];
            f[6] += a2 * p[0];
            let h = transverse(x, phi_y);
            f[1] += h[0] * p[1];
            f[5] += h[1] * p[1];
            f[7] += h[2] * p[1];
            f[11] += h[3] * p[1];
            let h = transverse(x, phi_z);
            f[2] += h[0] * p[2];
            f[4] -= h[1] * p[2];
            f[8] += h[2] * p[2];
            f[10] -= h[3] * p[2];
        };
        // ∫ N q over [x1, x2] for linear q, by 4-point Gauss (exact for these degrees).
        let gauss = [
            (-0.861136311594053, 0.347854845137454),
            (-0.339981043584856, 0.652145154862546),
            (0.339981043584856, 0.652145154862546),
            (0.861136311594053, 0.347854845137454),
        ];
        let distributed = |f: &mut [f64; 12], x1: f64, x2: f64, w1: [f64; 3], w2: [f64; 3]| {
            if x2 <= x1 {
                return;
            }
            for (g, wt) in gauss {
                let x = 0.5 * (x1 + x2) + 0.5 * (x2 - x1) * g;
                let s = (x - x1) / (x2 - x1);
                let q: [f64; 3] =
                    std::array::from_fn(|a| (w1[a] + s * (w2[a] - w1[a])) * 0.5 * (x2 - x1) * wt);
                point(f, x, q, false);
            }
        };
        if c.gravity != [0.0; 3] {
            let wg = c.gravity.map(|g| m.density * m.ax * g);
            let wl: [f64; 3] = std::array::from_fn(|a| (0..3).map(|q| r[a][q] * wg[q]).sum());
            distributed(&mut f, 0.0, l, wl, wl);
        }
        for ml in &c.member {
            match *ml {
                MemberLoad::Uniform { member, w } if member == mi => {
                    distributed(&mut f, 0.0, l, w, w)
                }
                MemberLoad::Trapezoidal { member, segs } if member == mi => {
                    for (a, s) in segs.iter().enumerate() {
                        let (mut w1, mut w2) = ([0.0; 3], [0.0; 3]);
                        w1[a] = s[2];
                        w2[a] = s[3];
                        distributed(&mut f, s[0], s[1], w1, w2);
                    }
                }
                MemberLoad::Point { member, p, x } if member == mi => point(&mut f, x, p, true),
                MemberLoad::Temperature {
                    member,
                    alpha,
                    hy,
                    hz,
                    t,
                } if member == mi => {
                    let nt = m.e * m.ax * alpha * (t[0] + t[1] + t[2] + t[3]) / 4.0;
                    f[0] -= nt;
                    f[6] += nt;
                    let mz = m.e * m.izz * alpha * (t[0] - t[1]) / hy;
                    let my = m.e * m.iyy * alpha * (t[2] - t[3]) / hz;
                    f[5] += mz;
                    f[11] -= mz;
                    f[4] -= my;
                    f[10] += my;
                }
                _ => {}
            }
        }
        f
    }

    /// Solves every static load case.
    pub fn solve(&self) -> Result<Vec<CaseResult>, Frame3ddError> {
        let n = 6 * self.nodes.len();
        let geo: Vec<([[f64; 3]; 3], f64)> = self.members.iter().map(|m| self.axes(m)).collect();
        if let Some(i) = geo.iter().position(|g| g.1.is_nan() || g.1 <= 0.0) {
            return Err(Frame3ddError::ZeroLength(i + 1));
        }
        let held: Vec<bool> = self.restraints.iter().flatten().copied().collect();
        let mut out = Vec::new();
        for c in &self.cases {
            let mut loads = vec![0.0; n];
            for &(j, v) in &c.nodal {
                for a in 0..6 {
                    loads[6 * j + a] += v[a];
                }
            }
            let fe_local: Vec<[f64; 12]> = (0..self.members.len())
                .map(|i| self.local_loads(c, i, &geo[i].0, geo[i].1))
                .collect();
            for (i, m) in self.members.iter().enumerate() {
                let g = global12(&geo[i].0, &fe_local[i]);
                for a in 0..12 {
                    loads[dof(m, a)] += g[a];
                }
            }
            let mut up = vec![0.0; n];
            for &(j, v) in &c.prescribed {
                for a in 0..6 {
                    up[6 * j + a] = v[a];
                }
            }
            let mut axial = vec![0.0; self.members.len()];
            let mut u = vec![0.0; n];
            let mut iterations = 0;
            for it in 0..if self.geometric { 30 } else { 1 } {
                iterations = it + 1;
                let k = self.assemble(&geo, &axial);
                let new =
                    solve_held(&k, &held, &loads, &up).map_err(|_| Frame3ddError::Singular)?;
                let change = new
                    .iter()
                    .zip(&u)
                    .map(|(a, b)| (a - b).abs())
                    .fold(0.0, f64::max);
                let scale = new.iter().fold(0.0f64, |s, x| s.max(x.abs()));
                u = new;
                // Axial forces (tension > 0) from the end forces k·u − loads.
                for (i, m) in self.members.iter().enumerate() {
                    let ul = local12(
                        &geo[i].0,
                        &(0..12).map(|a| u[dof(m, a)]).collect::<Vec<_>>(),
                    );
                    let kl = self.local_k(m, geo[i].1, 0.0);
                    let end =
                        |r: usize| (0..12).map(|b| kl[r][b] * ul[b]).sum::<f64>() - fe_local[i][r];
                    // The tension at the first end (as Frame3DD takes it; the ends differ under
                    // axial member loads such as self-weight of an inclined member).
                    axial[i] = -end(0);
                }
                if it > 0 && change <= 1e-12 * scale {
                    break;
                }
            }
            let k = self.assemble(&geo, &axial);
            let ku = matvec(&k, &u);
            let mut reactions = Vec::new();
            for (j, r) in self.restraints.iter().enumerate() {
                if r.iter().any(|&x| x) {
                    reactions.push((
                        j,
                        std::array::from_fn(|a| {
                            if r[a] {
                                ku[6 * j + a] - loads[6 * j + a]
                            } else {
                                0.0
                            }
                        }),
                    ));
                }
            }
            let free_err: f64 = (0..n)
                .filter(|&d| !held[d])
                .map(|d| (ku[d] - loads[d]).powi(2))
                .sum::<f64>();
            let fnorm: f64 = loads.iter().map(|x| x * x).sum::<f64>().max(1e-300);
            let displacements = (0..self.nodes.len())
                .map(|j| std::array::from_fn(|a| u[6 * j + a]))
                .collect();
            out.push(CaseResult {
                displacements,
                reactions,
                equilibrium_error: (free_err / fnorm).sqrt(),
                iterations,
            });
        }
        Ok(out)
    }

    fn assemble(&self, geo: &[([[f64; 3]; 3], f64)], axial: &[f64]) -> sprs::CsMat<f64> {
        let n = 6 * self.nodes.len();
        let mut tri = sprs::TriMat::new((n, n));
        for (i, m) in self.members.iter().enumerate() {
            let kl = self.local_k(m, geo[i].1, axial[i]);
            let r = &geo[i].0;
            // K = Tᵀ k T with T = diag(R, R, R, R).
            let mut kt = [[0.0; 12]; 12];
            for a in 0..12 {
                for b in 0..12 {
                    kt[a][b] = (0..3).map(|q| kl[a][3 * (b / 3) + q] * r[q][b % 3]).sum();
                }
            }
            for a in 0..12 {
                for b in 0..12 {
                    let v: f64 = (0..3).map(|q| r[q][a % 3] * kt[3 * (a / 3) + q][b]).sum();
                    if v != 0.0 {
                        tri.add_triplet(dof(m, a), dof(m, b), v);
                    }
                }
            }
        }
        tri.to_csr()
    }

    /// Frame3DD's `.out` tables for the displacements and reactions of every case.
    pub fn report(&self, results: &[CaseResult]) -> String {
        use std::fmt::Write;
        let mut s = String::new();
        let _ = writeln!(s, "{}", self.title);
        for note in &self.skipped {
            let _ = writeln!(s, "note: skipped {note}");
        }
        let num = |x: f64| {
            if x.abs() < 5e-7 {
                format!("{:>11}", "0.0")
            } else {
                format!("{x:>11.6}")
            }
        };
        for (ci, r) in results.iter().enumerate() {
            let _ = writeln!(
                s,
                "\nL O A D   C A S E   {}   O F   {}  ... \n",
                ci + 1,
                results.len()
            );
            let _ = writeln!(s, "N O D E   D I S P L A C E M E N T S  \t\t\t\t\t(global)");
            let _ = writeln!(
                s,
                "  Node    X-dsp       Y-dsp       Z-dsp       X-rot       Y-rot       Z-rot"
            );
            for (j, d) in r.displacements.iter().enumerate() {
                let _ = writeln!(
                    s,
                    "{:>6} {}",
                    j + 1,
                    d.iter().map(|&x| num(x)).collect::<Vec<_>>().join(" ")
                );
            }
            let _ = writeln!(s, "R E A C T I O N S\t\t\t\t\t\t\t(global)");
            let _ = writeln!(
                s,
                "  Node        Fx          Fy          Fz         Mxx         Myy         Mzz"
            );
            for (j, f) in &r.reactions {
                let _ = writeln!(
                    s,
                    "{:>6} {}",
                    j + 1,
                    f.iter()
                        .map(|x| format!("{x:>11.3}"))
                        .collect::<Vec<_>>()
                        .join(" ")
                );
            }
            let _ = writeln!(
                s,
                "R M S    R E L A T I V E    E Q U I L I B R I U M    E R R O R: {:.3e}",
                r.equilibrium_error
            );
        }
        s
    }
}

fn dof(m: &Member, a: usize) -> usize {
    if a < 6 {
        6 * m.n1 + a
    } else {
        6 * m.n2 + a - 6
    }
}

/// Local 12-vector → global (Tᵀ v).
fn global12(r: &[[f64; 3]; 3], v: &[f64; 12]) -> [f64; 12] {
    std::array::from_fn(|a| (0..3).map(|q| r[q][a % 3] * v[3 * (a / 3) + q]).sum())
}

/// Global 12-vector → local (T v).
fn local12(r: &[[f64; 3]; 3], v: &[f64]) -> [f64; 12] {
    std::array::from_fn(|a| (0..3).map(|q| r[a % 3][q] * v[3 * (a / 3) + q]).sum())
}
