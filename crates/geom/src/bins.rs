//! Items listed by the cells of a uniform grid that their boxes touch: a point's candidates in
//! one lookup, for the CPU twins and readers that test a point against many small objects
//! (tpms's bores, octet's cells).

/// The grid (cubic cells of edge `size` from `lo`, over the union of the items' boxes) and,
/// per cell, the items whose box touches it, ascending, in one compressed array.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BoxBins {
    /// The grid's lowest corner (the boxes' lowest corner).
    pub lo: [f64; 3],
    /// A cell's edge.
    pub size: f64,
    /// Cells along x, y, z (x fastest).
    pub dims: [usize; 3],
    /// Per cell, its first entry in `items`, and one past the last cell's.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl BoxBins {
    /// The bins of `boxes` (item i's lowest and highest corner) on cells of edge `size` (> 0).
    pub fn new(boxes: &[([f64; 3], [f64; 3])], size: f64) -> BoxBins {
        let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
        for (bl, bh) in boxes {
            for a in 0..3 {
                lo[a] = lo[a].min(bl[a]);
                hi[a] = hi[a].max(bh[a]);
            }
        }
        if boxes.is_empty() {
            (lo, hi) = ([0.0; 3], [0.0; 3]);
        }
        let dims = [0, 1, 2].map(|a| ((hi[a] - lo[a]) / size).floor() as usize + 1);
        let cell =
            |x: f64, a: usize| (((x - lo[a]) / size).floor().max(0.0) as usize).min(dims[a] - 1);
        let ranges: Vec<[(usize, usize); 3]> = boxes
            .iter()
            .map(|(bl, bh)| [0, 1, 2].map(|a| (cell(bl[a], a), cell(bh[a], a))))
            .collect();
        let each = |r: &[(usize, usize); 3], f: &mut dyn FnMut(usize)| {
            for k in r[2].0..=r[2].1 {
                for j in r[1].0..=r[1].1 {
                    for i in r[0].0..=r[0].1 {
                        f((k * dims[1] + j) * dims[0] + i);
                    }
                }
            }
        };
        let cells = dims.iter().product::<usize>();
        let mut starts = vec![0u32; cells + 1];
        for r in &ranges {
            each(r, &mut |c| starts[c + 1] += 1);
        }
        for c in 0..cells {
            starts[c + 1] += starts[c];
        }
        let mut fill = starts.clone();
        let mut items = vec![0u32; starts[cells] as usize];
        for (id, r) in ranges.iter().enumerate() {
            each(r, &mut |c| {
                items[fill[c] as usize] = id as u32;
                fill[c] += 1;
            });
        }
        BoxBins {
            lo,
            size,
            dims,
            starts,
            items,
        }
    }

    /// The cell (i, j, k) holding `p`, None outside the grid (then no box holds `p`).
    pub fn cell_of(&self, p: [f64; 3]) -> Option<[usize; 3]> {
        let mut ijk = [0usize; 3];
        for a in 0..3 {
            let t = ((p[a] - self.lo[a]) / self.size).floor();
            if !(t >= 0.0 && t < self.dims[a] as f64) {
                return None;
            }
            ijk[a] = t as usize;
        }
        Some(ijk)
    }

    /// The items whose box touches the cell `ijk`, ascending.
    pub fn items(&self, [i, j, k]: [usize; 3]) -> &[u32] {
        let c = (k * self.dims[1] + j) * self.dims[0] + i;
        &self.items[self.starts[c] as usize..self.starts[c + 1] as usize]
    }

    /// The items whose box may hold `p`: those of its cell (none outside the grid).
    pub fn at(&self, p: [f64; 3]) -> &[u32] {
        self.cell_of(p).map_or(&[], |c| self.items(c))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random boxes and points: every box holding a point is among the point's items, which
    /// are ascending; outside the grid there are none.
    #[test]
    fn every_box_holding_a_point_is_listed_at_it() {
        let mut r = crate::rand::Xorshift64::new(3);
        let mut u = move || r.f64();
        let boxes: Vec<([f64; 3], [f64; 3])> = (0..300)
            .map(|_| {
                let lo = [u(), u(), u()].map(|x| 50.0 * x - 10.0);
                let size = [u(), u(), u()].map(|x| 6.0 * x);
                (lo, [0, 1, 2].map(|a| lo[a] + size[a]))
            })
            .collect();
        let bins = BoxBins::new(&boxes, 2.5);
        let (mut listed, mut held) = (0, 0);
        for _ in 0..20_000 {
            let p = [u(), u(), u()].map(|x| 60.0 * x - 15.0);
            let at = bins.at(p);
            assert!(at.windows(2).all(|w| w[0] < w[1]));
            for (i, (bl, bh)) in boxes.iter().enumerate() {
                if (0..3).all(|a| bl[a] <= p[a] && p[a] <= bh[a]) {
                    assert!(at.contains(&(i as u32)), "box {i} at {p:?}");
                    held += 1;
                }
            }
            listed += at.len();
        }
        assert!(held > 400, "{held}");
        // The lists are local: far fewer than every box at every point.
        assert!(listed < 20_000 * 300 / 10, "{listed}");
        assert!(bins.at([-11.0, 0.0, 0.0]).is_empty());
        assert!(BoxBins::new(&[], 1.0).at([0.0; 3]).is_empty());
    }
}
