//! The matrix-free stiffness operator of a voxel grid, and its multigrid hierarchy.
//!
//! y = K x is computed node by node (the node's 27-point stencil, assembled once per distinct
//! arrangement of element matrices around a node, or else gathering the 8 elements around it),
//! so rows are independent and run in parallel without atomics. Elements carry an index into a
//! small table of 24×24 matrices (one per distinct material); fixed DOFs have identity rows.
//!
//! An optional per-element stiffness scale s ≥ 0 multiplies an element's matrix (K_e = s·K₀,
//! as a density-scaled super element needs) without a matrix per distinct value: a node whose
//! solid elements share one scale keeps its assembled stencil (times that scale), so uniform
//! regions stay on the fast path; a node between different scales sums element by element.

use crate::hex8::{Element, Mat24, element_stiffness, lame};
use rayon::prelude::*;
use std::collections::HashMap;

/// The index meaning "none": a void element in `id`, a node without a stencil in `node_stencil`.
const VOID: u32 = u32::MAX;

/// At most this many distinct node stencils a level (2 KiB each); nodes of further
/// arrangements are summed element by element.
const MAX_STENCILS: usize = 4096;

/// The free DOFs' stiffness of a level ([`Level::free_block`]).
pub(crate) struct FreeBlock {
    /// Per DOF: its index among the free DOFs, or `u32::MAX` when held.
    pub(crate) index: Vec<u32>,
    /// The lower triangle in compressed columns: column pointers, row indices, values.
    pub(crate) col_ptr: Vec<usize>,
    pub(crate) row_idx: Vec<usize>,
    pub(crate) values: Vec<f64>,
}

/// One grid level: element dims, element size, per-element matrix index, fixed DOFs.
#[derive(Clone)]
pub(crate) struct Level {
    /// Elements per axis.
    dims: [usize; 3],
    /// Element edge, mm.
    h: f64,
    /// Per element: index into `mats`, or [`VOID`].
    id: Vec<u32>,
    /// The element matrices, one per distinct (λ, μ).
    pub(crate) mats: Vec<Mat24>,
    /// The assembled 27-point stencils (27 blocks of 3×3, see [`stencil`]) of the distinct
    /// arrangements of matrices around a node: 243 products a node, against 576 element by
    /// element, and contiguous loads. A periodic foam cell of two materials has at most 256.
    stencils: Vec<[f64; 243]>,
    /// Per node: its stencil in `stencils`, or [`VOID`] (summed element by element: the
    /// boundary nodes of a non-periodic grid, nodes without elements, and arrangements past
    /// [`MAX_STENCILS`]).
    node_stencil: Vec<u32>,
    /// Per element (λ, μ), kept to build coarser levels.
    lam_mu: Vec<(f64, f64)>,
    /// Per element: the stiffness scale of its matrix; empty when every scale is 1.
    scale: Vec<f64>,
    /// Per node with a stencil: the scale its solid elements share (empty without `scale`).
    node_scale: Vec<f64>,
    /// Per DOF: 1.0 free, 0.0 fixed.
    pub(crate) free: Vec<f64>,
    /// Per DOF: the diagonal of K (1.0 on fixed DOFs), for Jacobi and Chebyshev.
    pub(crate) diag: Vec<f64>,
    /// Periodic cell: node indices wrap, there are `dims` nodes per axis.
    periodic: bool,
    /// The hexahedron of every element matrix (coarser levels keep it).
    element: Element,
}

impl Level {
    /// Nodes per axis.
    fn nodes(&self) -> [usize; 3] {
        if self.periodic {
            self.dims
        } else {
            self.dims.map(|d| d + 1)
        }
    }

    fn n_nodes(&self) -> usize {
        self.nodes().iter().product()
    }
    /// Degrees of freedom: 3 per node.
    pub(crate) fn n_dofs(&self) -> usize {
        3 * self.n_nodes()
    }

    /// A level from per-element Lamé pairs (μ = 0: void); `fixed` per DOF.
    pub(crate) fn new(
        dims: [usize; 3],
        h: f64,
        lam_mu: Vec<(f64, f64)>,
        fixed: Vec<bool>,
        element: Element,
    ) -> Level {
        Level::build(dims, h, lam_mu, Vec::new(), fixed, false, element)
    }

    /// As [`Self::new`], each element's matrix times `scale[e]` (one per element, ≥ 0).
    pub(crate) fn new_scaled(
        dims: [usize; 3],
        h: f64,
        lam_mu: Vec<(f64, f64)>,
        scale: Vec<f64>,
        fixed: Vec<bool>,
        element: Element,
    ) -> Level {
        Level::build(dims, h, lam_mu, scale, fixed, false, element)
    }

    /// A periodic cell (`dims` nodes per axis, wrapping).
    pub(crate) fn new_periodic(
        dims: [usize; 3],
        h: f64,
        lam_mu: Vec<(f64, f64)>,
        fixed: Vec<bool>,
    ) -> Level {
        Level::build(dims, h, lam_mu, Vec::new(), fixed, true, Element::Trilinear)
    }

    fn build(
        dims: [usize; 3],
        h: f64,
        lam_mu: Vec<(f64, f64)>,
        scale: Vec<f64>,
        mut fixed: Vec<bool>,
        periodic: bool,
        element: Element,
    ) -> Level {
        let mut table: HashMap<(u64, u64), u32> = HashMap::new();
        let mut mats = Vec::new();
        let id = lam_mu
            .iter()
            .enumerate()
            .map(|(e, &(l, m))| {
                if m <= 0.0 || scale.get(e).is_some_and(|&s| s <= 0.0) {
                    return VOID;
                }
                *table.entry((l.to_bits(), m.to_bits())).or_insert_with(|| {
                    mats.push(element_stiffness(element, h, l, m));
                    (mats.len() - 1) as u32
                })
            })
            .collect();
        let mut lv = Level {
            dims,
            h,
            id,
            mats,
            stencils: vec![],
            node_stencil: vec![],
            lam_mu,
            scale,
            node_scale: vec![],
            free: vec![],
            diag: vec![],
            periodic,
            element,
        };
        lv.assign_stencils();
        let diag = lv.diagonal();
        // DOFs that no element touches would make K singular: hold them.
        for (f, d) in fixed.iter_mut().zip(&diag) {
            if *d == 0.0 {
                *f = true;
            }
        }
        lv.free = fixed.iter().map(|&f| if f { 0.0 } else { 1.0 }).collect();
        lv.diag = diag
            .iter()
            .zip(&lv.free)
            .map(|(&d, &f)| if f == 0.0 { 1.0 } else { d })
            .collect();
        lv
    }

    /// Finds each node's arrangement of element matrices (in corner order, [`VOID`] where no
    /// element) and assembles one stencil per distinct arrangement; past [`MAX_STENCILS`]
    /// arrangements (a coarse level of averaged materials, where nearly every node differs),
    /// only for the nodes whose eight elements share one matrix. With per-element scales, only
    /// nodes whose solid elements share one scale get a stencil (times that scale).
    fn assign_stencils(&mut self) {
        let [nx, ny, nz] = self.nodes();
        let scaled = !self.scale.is_empty();
        let keys: Vec<Option<([u32; 8], f64)>> = (0..self.n_nodes())
            .into_par_iter()
            .with_min_len(1024)
            .map(|n| {
                let (i, j, k) = (n % nx, n / nx % ny, n / (nx * ny));
                let edge = i == 0 || j == 0 || k == 0 || i + 1 == nx || j + 1 == ny || k + 1 == nz;
                if !self.periodic && edge {
                    return None;
                }
                let mut key = [VOID; 8];
                let (mut s, mut same) = (None::<f64>, true);
                self.for_each_element(i, j, k, |e, c| {
                    key[c] = self.id[e];
                    if scaled {
                        let se = self.scale[e];
                        same &= s.is_none_or(|s| s.to_bits() == se.to_bits());
                        s = Some(se);
                    }
                });
                (key != [VOID; 8] && same).then_some((key, s.unwrap_or(1.0)))
            })
            .collect();
        if scaled {
            self.node_scale = keys.iter().map(|k| k.map_or(1.0, |k| k.1)).collect();
        }
        let keys: Vec<Option<[u32; 8]>> = keys.into_iter().map(|k| k.map(|k| k.0)).collect();
        let mut index: HashMap<[u32; 8], u32> = HashMap::new();
        let mut order = Vec::new();
        for key in keys.iter().flatten() {
            index.entry(*key).or_insert_with(|| {
                order.push(*key);
                (order.len() - 1) as u32
            });
        }
        if order.len() > MAX_STENCILS {
            order.retain(|k| k.iter().all(|&m| m == k[0]));
            index = order
                .iter()
                .enumerate()
                .map(|(s, k)| (*k, s as u32))
                .collect();
        }
        self.stencils = order
            .iter()
            .map(|key| stencil(key.map(|m| (m != VOID).then(|| &self.mats[m as usize]))))
            .collect();
        self.node_stencil = keys
            .iter()
            .map(|k| k.and_then(|k| index.get(&k).copied()).unwrap_or(VOID))
            .collect();
    }

    #[inline]
    fn elem(&self, i: usize, j: usize, k: usize) -> usize {
        (k * self.dims[1] + j) * self.dims[0] + i
    }

    fn diagonal(&self) -> Vec<f64> {
        let [nx, ny, _] = self.nodes();
        let mut d = vec![0.0; self.n_dofs()];
        d.par_chunks_mut(3 * nx).enumerate().for_each(|(row, out)| {
            let (j, k) = (row % ny, row / ny);
            for i in 0..nx {
                self.for_each_element(i, j, k, |e, c| {
                    let m = &self.mats[self.id[e] as usize];
                    let s = self.scale.get(e).copied().unwrap_or(1.0);
                    for r in 0..3 {
                        out[3 * i + r] += s * m[(3 * c + r) * 25];
                    }
                });
            }
        });
        d
    }

    /// Calls `f(element, corner of the node in it)` for the solid elements around node (i, j, k).
    #[inline]
    fn for_each_element(&self, i: usize, j: usize, k: usize, mut f: impl FnMut(usize, usize)) {
        let [ex, ey, ez] = self.dims;
        for c in 0..8 {
            let (di, dj, dk) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
            let e = if self.periodic {
                self.elem((i + ex - di) % ex, (j + ey - dj) % ey, (k + ez - dk) % ez)
            } else {
                if i < di || j < dj || k < dk || i - di >= ex || j - dj >= ey || k - dk >= ez {
                    continue;
                }
                self.elem(i - di, j - dj, k - dk)
            };
            if self.id[e] != VOID {
                f(e, c);
            }
        }
    }

    /// y = K x. With `masked`, fixed DOFs get identity rows (the operator PCG sees); `x` must
    /// then be zero on them, which every vector of the Krylov and multigrid iterations is, so
    /// no column masking is needed. Without, the full stiffness (to move prescribed
    /// displacements to the right-hand side).
    pub(crate) fn apply(&self, x: &[f64], y: &mut [f64], masked: bool) {
        let [nx, ny, nz] = self.nodes();
        let [ex, ey, ez] = self.dims;
        // Node coordinates at offsets −1, 0, +1 of a: wrapped on a periodic cell; off the grid
        // (never used: no element there) otherwise.
        let periodic = self.periodic;
        let near = move |a: usize, n: usize| -> [usize; 3] {
            if periodic {
                [(a + n - 1) % n, a, (a + 1) % n]
            } else {
                [a.wrapping_sub(1), a, a + 1]
            }
        };
        y.par_chunks_mut(3 * nx).enumerate().for_each(|(row, out)| {
            let (j, k) = (row % ny, row / ny);
            let (nj, nk) = (near(j, ny), near(k, nz));
            let interior_row = j > 0 && k > 0 && j + 1 < ny && k + 1 < nz;
            for i in 0..nx {
                let n = row * nx + i;
                let xv = |n2: usize| [x[3 * n2], x[3 * n2 + 1], x[3 * n2 + 2]];
                let mut acc = [0.0f64; 3];
                let sid = self.node_stencil[n];
                if sid != VOID && interior_row && i > 0 && i + 1 < nx {
                    // Per (dk, dj) a 3×9 block against the 9 contiguous values of the three
                    // neighbours along x.
                    let st = &self.stencils[sid as usize];
                    for (p, blk) in st.chunks_exact(27).enumerate() {
                        let base = 3 * (n + (p / 3) * nx * ny + (p % 3) * nx - nx * ny - nx - 1);
                        let xs: &[f64; 9] = x[base..base + 9].try_into().unwrap();
                        for (r, a) in acc.iter_mut().enumerate() {
                            let row: &[f64; 9] = blk[9 * r..9 * r + 9].try_into().unwrap();
                            *a += row.iter().zip(xs).map(|(s, x)| s * x).sum::<f64>();
                        }
                    }
                } else if sid != VOID {
                    // A periodic cell's boundary node: the same, the neighbours gathered with
                    // wrapped indices.
                    let ni = near(i, nx);
                    let st = &self.stencils[sid as usize];
                    for (p, blk) in st.chunks_exact(27).enumerate() {
                        let row0 = (nk[p / 3] * ny + nj[p % 3]) * nx;
                        let mut xs = [0.0; 9];
                        for (d, &ii) in ni.iter().enumerate() {
                            xs[3 * d..3 * d + 3].copy_from_slice(&xv(row0 + ii));
                        }
                        for (r, a) in acc.iter_mut().enumerate() {
                            let row: &[f64; 9] = blk[9 * r..9 * r + 9].try_into().unwrap();
                            *a += row.iter().zip(&xs).map(|(s, x)| s * x).sum::<f64>();
                        }
                    }
                } else {
                    // The elements around the node and their corners' nodes, from the node
                    // coordinates at offsets −1, 0, +1 (wrapped on a periodic cell): no
                    // divisions in the loop. Same products, same order as element by element.
                    let ni = near(i, nx);
                    for c in 0..8 {
                        let (di, dj, dk) = (c & 1, (c >> 1) & 1, (c >> 2) & 1);
                        if !self.periodic
                            && (i < di
                                || j < dj
                                || k < dk
                                || i - di >= ex
                                || j - dj >= ey
                                || k - dk >= ez)
                        {
                            continue;
                        }
                        let e = (nk[1 - dk] * ey + nj[1 - dj]) * ex + ni[1 - di];
                        if self.id[e] == VOID {
                            continue;
                        }
                        let m = &self.mats[self.id[e] as usize];
                        // ×1 is exact: unscaled levels give the same bits as without.
                        let s = self.scale.get(e).copied().unwrap_or(1.0);
                        for c2 in 0..8 {
                            let (oi, oj, ok) = (
                                (c2 & 1) + 1 - di,
                                ((c2 >> 1) & 1) + 1 - dj,
                                ((c2 >> 2) & 1) + 1 - dk,
                            );
                            let v = xv((nk[ok] * ny + nj[oj]) * nx + ni[oi]);
                            for (r, a) in acc.iter_mut().enumerate() {
                                let kr =
                                    &m[(3 * c + r) * 24 + 3 * c2..(3 * c + r) * 24 + 3 * c2 + 3];
                                *a += s * (kr[0] * v[0] + kr[1] * v[1] + kr[2] * v[2]);
                            }
                        }
                    }
                }
                if sid != VOID && !self.node_scale.is_empty() {
                    let s = self.node_scale[n];
                    acc.iter_mut().for_each(|a| *a *= s);
                }
                for r in 0..3 {
                    out[3 * i + r] = if masked && self.free[3 * n + r] == 0.0 {
                        x[3 * n + r]
                    } else {
                        acc[r]
                    };
                }
            }
        });
    }

    /// The stiffness of the free DOFs, for a direct solve: per DOF its index among the free
    /// ones (`u32::MAX` if held), and the lower triangle of the free block in compressed
    /// columns (column pointers, sorted row indices, values), as the upper triangle of each
    /// free DOF's row. A non-periodic grid only (`None` for a periodic cell).
    pub(crate) fn free_block(&self) -> Option<FreeBlock> {
        if self.periodic {
            return None;
        }
        let [nx, ny, _] = self.nodes();
        let mut index = vec![u32::MAX; self.n_dofs()];
        let mut count = 0u32;
        for (d, &f) in self.free.iter().enumerate() {
            if f != 0.0 {
                index[d] = count;
                count += 1;
            }
        }
        // Per node: its free rows' upper-triangle entries (their counts), summed element by
        // element in corner order (deterministic), neighbours in node order.
        type Rows = (Vec<usize>, Vec<f64>, Vec<usize>);
        let rows: Vec<Rows> = (0..self.n_nodes())
            .into_par_iter()
            .map(|n| {
                let (i, j, k) = (n % nx, n / nx % ny, n / (nx * ny));
                let mut blocks: Vec<(usize, [f64; 9])> = Vec::with_capacity(27);
                self.for_each_element(i, j, k, |e, c| {
                    let m = &self.mats[self.id[e] as usize];
                    let s = self.scale.get(e).copied().unwrap_or(1.0);
                    let (ei, ej, ek) = (i - (c & 1), j - ((c >> 1) & 1), k - ((c >> 2) & 1));
                    for c2 in 0..8 {
                        let other = ((ek + ((c2 >> 2) & 1)) * ny + ej + ((c2 >> 1) & 1)) * nx
                            + ei
                            + (c2 & 1);
                        let at = match blocks.iter().position(|b| b.0 == other) {
                            Some(p) => p,
                            None => {
                                blocks.push((other, [0.0; 9]));
                                blocks.len() - 1
                            }
                        };
                        for r in 0..3 {
                            for q in 0..3 {
                                blocks[at].1[3 * r + q] += s * m[(3 * c + r) * 24 + 3 * c2 + q];
                            }
                        }
                    }
                });
                blocks.sort_unstable_by_key(|b| b.0);
                let (mut cols, mut vals, mut lens) = (Vec::new(), Vec::new(), Vec::new());
                for r in 0..3 {
                    let row = index[3 * n + r];
                    if row == u32::MAX {
                        continue;
                    }
                    let before = cols.len();
                    for &(other, b) in &blocks {
                        for q in 0..3 {
                            let col = index[3 * other + q];
                            if col != u32::MAX && col >= row {
                                cols.push(col as usize);
                                vals.push(b[3 * r + q]);
                            }
                        }
                    }
                    lens.push(cols.len() - before);
                }
                (cols, vals, lens)
            })
            .collect();
        let total: usize = rows.iter().map(|r| r.0.len()).sum();
        let mut ptr = Vec::with_capacity(count as usize + 1);
        ptr.push(0);
        let (mut idx, mut val) = (Vec::with_capacity(total), Vec::with_capacity(total));
        for (cols, vals, lens) in rows {
            for len in lens {
                ptr.push(ptr[ptr.len() - 1] + len);
            }
            idx.extend(cols);
            val.extend(vals);
        }
        Some(FreeBlock {
            index,
            col_ptr: ptr,
            row_idx: idx,
            values: val,
        })
    }

    /// Whether [`Self::coarsen`] applies (a periodic cell needs even sizes).
    pub(crate) fn can_coarsen(&self) -> bool {
        self.dims
            .iter()
            .all(|&d| d >= 2 && (!self.periodic || d % 2 == 0))
    }

    /// The next coarser level: 2×2×2 elements merged with averaged (λ, μ) (rediscretisation),
    /// a coarse DOF fixed when any fine DOF it interpolates to is fixed.
    pub(crate) fn coarsen(&self) -> Level {
        let cd = self.dims.map(|d| d.div_ceil(2));
        let mut lm = vec![(0.0, 0.0); cd.iter().product()];
        let scaled = !self.scale.is_empty();
        let mut cscale = vec![1.0; if scaled { lm.len() } else { 0 }];
        let children = |ce: usize| {
            let (ci, cj, ck) = (ce % cd[0], ce / cd[0] % cd[1], ce / (cd[0] * cd[1]));
            (0..8).filter_map(move |c| {
                let (i, j, k) = (
                    2 * ci + (c & 1),
                    2 * cj + ((c >> 1) & 1),
                    2 * ck + ((c >> 2) & 1),
                );
                (i < self.dims[0] && j < self.dims[1] && k < self.dims[2])
                    .then(|| self.elem(i, j, k))
                    .filter(|&e| self.id[e] != VOID)
            })
        };
        if !scaled {
            lm.par_iter_mut().enumerate().for_each(|(ce, out)| {
                let mut s = (0.0, 0.0);
                for e in children(ce) {
                    s.0 += self.lam_mu[e].0;
                    s.1 += self.lam_mu[e].1;
                }
                *out = (s.0 / 8.0, s.1 / 8.0);
            });
        } else {
            // Children of one material: that material, scaled by the mean scale (one matrix
            // per material on every level); of several: the scaled (λ, μ) averaged.
            lm.par_iter_mut()
                .zip(cscale.par_iter_mut())
                .enumerate()
                .for_each(|(ce, (out, sc))| {
                    let first = children(ce).next();
                    let one = first.is_some_and(|f| {
                        children(ce).all(|e| {
                            self.lam_mu[e].0.to_bits() == self.lam_mu[f].0.to_bits()
                                && self.lam_mu[e].1.to_bits() == self.lam_mu[f].1.to_bits()
                        })
                    });
                    if let (true, Some(f)) = (one, first) {
                        *out = self.lam_mu[f];
                        *sc = children(ce).map(|e| self.scale[e]).sum::<f64>() / 8.0;
                    } else {
                        let mut s = (0.0, 0.0);
                        for e in children(ce) {
                            s.0 += self.scale[e] * self.lam_mu[e].0;
                            s.1 += self.scale[e] * self.lam_mu[e].1;
                        }
                        *out = (s.0 / 8.0, s.1 / 8.0);
                    }
                });
        }
        let [fx, fy, fz] = self.nodes();
        let cn = if self.periodic { cd } else { cd.map(|d| d + 1) };
        let mut fixed = vec![false; 3 * cn.iter().product::<usize>()];
        fixed
            .par_chunks_mut(3)
            .enumerate()
            .for_each(|(cnode, out)| {
                let (ci, cj, ck) = (
                    cnode % cn[0],
                    cnode / cn[0] % cn[1],
                    cnode / (cn[0] * cn[1]),
                );
                for dk in -1i64..=1 {
                    for dj in -1i64..=1 {
                        for di in -1i64..=1 {
                            let (mut i, mut j, mut k) =
                                (2 * ci as i64 + di, 2 * cj as i64 + dj, 2 * ck as i64 + dk);
                            if self.periodic {
                                (i, j, k) = (
                                    i.rem_euclid(fx as i64),
                                    j.rem_euclid(fy as i64),
                                    k.rem_euclid(fz as i64),
                                );
                            } else if i < 0
                                || j < 0
                                || k < 0
                                || i >= fx as i64
                                || j >= fy as i64
                                || k >= fz as i64
                            {
                                continue;
                            }
                            let n = ((k as usize * fy + j as usize) * fx + i as usize) * 3;
                            for r in 0..3 {
                                out[r] |= self.is_support(n + r);
                            }
                        }
                    }
                }
            });
        Level::build(
            cd,
            2.0 * self.h,
            lm,
            cscale,
            fixed,
            self.periodic,
            self.element,
        )
    }

    /// A held DOF of a node that some solid element touches: a real support, not a node held
    /// only because nothing is attached to it (those must not constrain coarser grids).
    fn is_support(&self, dof: usize) -> bool {
        if self.free[dof] != 0.0 {
            return false;
        }
        let n = dof / 3;
        let [nx, ny, _] = self.nodes();
        let (i, j, k) = (n % nx, n / nx % ny, n / (nx * ny));
        let mut any = false;
        self.for_each_element(i, j, k, |_, _| any = true);
        any
    }
}

/// The 27-point stencil of a node that is corner c of element `ms[c]` (None: no element), as
/// nine 3×9 blocks: block p = 3·(dk+1) + (dj+1), row r (output component), column
/// 3·(di+1) + q (component q of the neighbour at offset (di, dj, dk)).
fn stencil(ms: [Option<&Mat24>; 8]) -> [f64; 243] {
    let mut s = [0.0; 243];
    for (c, m) in ms.iter().enumerate() {
        let Some(m) = m else { continue };
        for c2 in 0..8 {
            let off = |a: usize| (((c2 >> a) & 1) as i64 - ((c >> a) & 1) as i64 + 1) as usize;
            let p = 3 * off(2) + off(1);
            for r in 0..3 {
                for q in 0..3 {
                    s[27 * p + 9 * r + 3 * off(0) + q] += m[(3 * c + r) * 24 + 3 * c2 + q];
                }
            }
        }
    }
    s
}

/// Per-element Lamé pairs from materials (E, ν) by index; index 0 = void.
pub(crate) fn lam_mu_of(material: &[u8], table: &[(f64, f64)]) -> Vec<(f64, f64)> {
    let lm: Vec<(f64, f64)> = table.iter().map(|&(e, nu)| lame(e, nu)).collect();
    material
        .iter()
        .map(|&m| {
            if m == 0 {
                (0.0, 0.0)
            } else {
                lm[m as usize - 1]
            }
        })
        .collect()
}

/// Trilinear prolongation from `coarse` nodes to `fine` nodes (fine node 2i ↔ coarse i).
pub(crate) fn prolong(fine: &Level, coarse: &Level, xc: &[f64], xf: &mut [f64]) {
    let [fx, fy, _] = fine.nodes();
    let [cx, cy, cz] = coarse.nodes();
    let split = |i: usize, n: usize| split(i, n, coarse.periodic);
    xf.par_chunks_mut(3 * fx)
        .enumerate()
        .for_each(|(row, out)| {
            let (j, k) = (row % fy, row / fy);
            let (js, ks) = (split(j, cy), split(k, cz));
            for i in 0..fx {
                let is = split(i, cx);
                let mut v = [0.0; 3];
                for &(ck, wk) in &ks {
                    for &(cj, wj) in &js {
                        for &(ci, wi) in &is {
                            let n = ((ck * cy + cj) * cx + ci) * 3;
                            let w = wi * wj * wk;
                            for r in 0..3 {
                                v[r] += w * xc[n + r];
                            }
                        }
                    }
                }
                let n = (row * fx + i) * 3;
                for r in 0..3 {
                    out[3 * i + r] = v[r] * fine.free[n + r];
                }
            }
        });
}

/// Restriction, the transpose of [`prolong`].
pub(crate) fn restrict(fine: &Level, coarse: &Level, rf: &[f64], rc: &mut [f64]) {
    let [fx, fy, fz] = fine.nodes();
    let [cx, cy, _] = coarse.nodes();
    rc.par_chunks_mut(3 * cx)
        .enumerate()
        .for_each(|(row, out)| {
            let (cj, ck) = (row % cy, row / cy);
            for ci in 0..cx {
                let mut v = [0.0; 3];
                let p = coarse.periodic;
                for (k, wk) in spread(ck, fz, p) {
                    for (j, wj) in spread(cj, fy, p) {
                        for (i, wi) in spread(ci, fx, p) {
                            let n = ((k * fy + j) * fx + i) * 3;
                            let w = wi * wj * wk;
                            for r in 0..3 {
                                v[r] += w * rf[n + r] * fine.free[n + r];
                            }
                        }
                    }
                }
                let n = (row * cx + ci) * 3;
                for r in 0..3 {
                    out[3 * ci + r] = v[r] * coarse.free[n + r];
                }
            }
        });
}

/// Coarse nodes (and weights) that fine node i interpolates from, within `n` coarse nodes
/// (wrapping on a periodic cell); an even node has one (the second weight is zero).
#[inline]
fn split(i: usize, n: usize, periodic: bool) -> [(usize, f64); 2] {
    let wrap = |c: usize| if periodic { c % n } else { c };
    if i.is_multiple_of(2) {
        [(wrap(i / 2), 1.0), (wrap(i / 2), 0.0)]
    } else {
        [(wrap(i / 2), 0.5), (wrap(i / 2 + 1), 0.5)]
    }
}

/// Fine nodes (and weights) that coarse node c spreads to, within `n` fine nodes (wrapping
/// on a periodic cell).
#[inline]
fn spread(c: usize, n: usize, periodic: bool) -> impl Iterator<Item = (usize, f64)> {
    let f = 2 * c as i64;
    [(f - 1, 0.5), (f, 1.0), (f + 1, 0.5)]
        .into_iter()
        .filter_map(move |(i, w)| {
            if periodic {
                Some((i.rem_euclid(n as i64) as usize, w))
            } else {
                (i >= 0 && (i as usize) < n).then_some((i as usize, w))
            }
        })
}
