//! Slice images: the layer plan and the exact, supersampled inside coverage of a section.
//!
//! Conventions every Trabecula tool relies on: slice i samples z = z_min + (i + ½)·h for
//! i < ⌈height / h⌉; the image covers the x/y box plus a margin; row 0 is the largest y
//! (seen from above, +x to the right); grey = the pixel's inside coverage.

use crate::mesh::Aabb;
use crate::section::Section;
use glam::DVec2;
use rayon::prelude::*;

/// The z positions of a stack of layers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LayerPlan {
    /// The bottom of the stack, mm.
    pub z_min: f64,
    /// The thickness of a layer, mm.
    pub layer_height: f64,
    /// The number of layers.
    pub count: usize,
}

impl LayerPlan {
    /// The layers of height `layer_height` from `z_min` up to `z_max` (mm):
    /// ⌈(z_max − z_min) / layer_height⌉ of them (forgiving a millionth of a layer, for
    /// bounds rounded to f32), at least one.
    pub fn new(z_min: f64, z_max: f64, layer_height: f64) -> LayerPlan {
        // ⌈height / h⌉, forgiving the f32 rounding of the model's bounds (0.3 mm in f32 is
        // 0.30000001: six 0.05 mm layers, not seven).
        let count = ((z_max - z_min) / layer_height - 1e-6).ceil().max(1.0) as usize;
        LayerPlan {
            z_min,
            layer_height,
            count,
        }
    }
    /// The middle of layer i, where it is sampled.
    pub fn z(&self, i: usize) -> f64 {
        self.z_min + (i as f64 + 0.5) * self.layer_height
    }
}

/// The pixel grid of a slice image.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelGrid {
    /// x and y of the image's lower-left corner, mm.
    pub origin: DVec2,
    /// The side of a (square) pixel, mm.
    pub pixel: f64,
    /// Pixels per row (along x).
    pub width: usize,
    /// Rows of pixels (along y).
    pub height: usize,
    /// Samples per pixel along each axis (4: 4×4 samples).
    pub supersample: usize,
}

impl PixelGrid {
    /// The grid over `b`'s x/y box plus `margin` pixels on every side.
    pub fn covering(b: Aabb, pixel: f64, margin: usize, supersample: usize) -> PixelGrid {
        let size = b.size().as_dvec3();
        let m = margin as f64 * pixel;
        PixelGrid {
            origin: DVec2::new(b.min.x as f64 - m, b.min.y as f64 - m),
            pixel,
            width: (size.x / pixel).ceil() as usize + 2 * margin,
            height: (size.y / pixel).ceil() as usize + 2 * margin,
            supersample: supersample.max(1),
        }
    }

    /// Area of one pixel, mm².
    pub fn pixel_area(&self) -> f64 {
        self.pixel * self.pixel
    }

    /// The section's inside at every sample, as runs of sample columns per sample row.
    /// Samples sit at the centres of an s×s sub-grid of each pixel; the runs come from the
    /// exact crossing intervals, so a row costs O(crossings).
    pub fn samples(&self, section: &Section) -> SampleRows {
        let s = self.supersample;
        let sub = self.pixel / s as f64;
        let ncols = (self.width * s) as f64;
        let runs = section
            .row_intervals(self.origin.y + 0.5 * sub, sub, self.height * s)
            .into_iter()
            .map(|iv| {
                iv.iter()
                    .filter_map(|&(a, b)| {
                        let col = |x: f64| {
                            ((x - self.origin.x) / sub - 0.5).ceil().clamp(0.0, ncols) as u32
                        };
                        let (c0, c1) = (col(a), col(b));
                        (c1 > c0).then_some((c0, c1))
                    })
                    .collect()
            })
            .collect();
        SampleRows {
            width: self.width,
            supersample: s,
            runs,
        }
    }

    /// Coverage of the section's inside in samples per pixel (0 ..= supersample²), bottom
    /// row first.
    pub fn coverage(&self, section: &Section) -> Vec<u16> {
        self.samples(section).coverage()
    }

    /// Where sample (column, row) of the grid lies, mm.
    #[inline]
    pub fn sample_xy(&self, col: usize, row: usize) -> DVec2 {
        let sub = self.pixel / self.supersample as f64;
        self.origin + DVec2::new((col as f64 + 0.5) * sub, (row as f64 + 0.5) * sub)
    }

    /// The centre of pixel (column, row), mm.
    #[inline]
    pub fn pixel_centre(&self, col: usize, row: usize) -> DVec2 {
        self.origin
            + DVec2::new(
                (col as f64 + 0.5) * self.pixel,
                (row as f64 + 0.5) * self.pixel,
            )
    }

    /// 8-bit grey image of the coverage, PNG row order (row 0 = largest y).
    pub fn grey(&self, coverage: &[u16]) -> Vec<u8> {
        let full = (self.supersample * self.supersample) as u32;
        // A table, not a division per pixel (a fifth of a finished slice's time).
        let table: Vec<u8> = (0..=full)
            .map(|c| ((c * 255 + full / 2) / full) as u8)
            .collect();
        let mut img = vec![0u8; coverage.len()];
        for (r, row) in coverage.chunks(self.width).enumerate() {
            let dst = &mut img[(self.height - 1 - r) * self.width..(self.height - r) * self.width];
            for (d, &c) in dst.iter_mut().zip(row) {
                *d = table[(c as usize).min(full as usize)];
            }
        }
        img
    }
}

/// Which samples of a slice's pixel grid are inside the part: sorted runs [c0, c1) of sample
/// columns for each sample row (bottom row first).
#[derive(Clone, Debug, Default)]
pub struct SampleRows {
    /// The pixel grid's width, in pixels (a row has `width·supersample` sample columns).
    pub width: usize,
    /// Samples per pixel along each axis, as [`PixelGrid::supersample`].
    pub supersample: usize,
    /// Per sample row, bottom first: the inside runs [c0, c1) of sample columns, sorted.
    pub runs: Vec<Vec<(u32, u32)>>,
}

impl SampleRows {
    /// Is sample (column, row) inside?
    #[inline]
    pub fn inside(&self, col: usize, row: usize) -> bool {
        let runs = &self.runs[row];
        let i = runs.partition_point(|r| r.1 as usize <= col);
        i < runs.len() && runs[i].0 as usize <= col
    }

    /// Inside samples per pixel (0 ..= s²), bottom row first.
    pub fn coverage(&self) -> Vec<u16> {
        let s = self.supersample;
        let mut out = vec![0u16; self.width * (self.runs.len() / s)];
        out.par_chunks_mut(self.width)
            .enumerate()
            .for_each(|(r, px)| {
                // Difference array over pixels, in sample columns.
                let mut diff = vec![0i32; self.width + 2];
                for &(c0, c1) in self.runs[r * s..(r + 1) * s].iter().flatten() {
                    let (c0, c1) = (c0 as usize, c1 as usize);
                    // Pixels p0..p1 get samples [lo, hi) of `s` each: a run of columns.
                    let mut run = |p0: usize, p1: usize, n: usize| {
                        diff[p0] += n as i32;
                        diff[p1] -= n as i32;
                    };
                    let (p0, p1) = (c0 / s, c1 / s);
                    if p0 == p1 {
                        run(p0, p0 + 1, c1 - c0);
                    } else {
                        run(p0, p0 + 1, s - c0 % s);
                        run(p0 + 1, p1, s);
                        run(p1, p1 + 1, c1 % s);
                    }
                }
                let mut acc = 0i32;
                for (o, d) in px.iter_mut().zip(&diff) {
                    acc += d;
                    *o = acc as u16;
                }
            });
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mesh::tests_support::cube;

    #[test]
    fn cube_coverage_is_exact_with_partial_pixels() {
        let m = cube(2.0);
        let s = Section::new(&m, 0..m.triangles.len(), 1.0);
        // A pixel grid offset by a quarter pixel: the cube's edges cut pixels in half.
        let g = PixelGrid {
            origin: DVec2::new(-0.25, -0.25),
            pixel: 0.5,
            width: 6,
            height: 6,
            supersample: 4,
        };
        let cov = g.coverage(&s);
        let total: u32 = cov.iter().map(|&c| c as u32).sum();
        assert_eq!(total as f64 / 16.0 * g.pixel_area(), 4.0);
        assert_eq!(cov[0], 4); // corner pixel: a quarter inside
        assert_eq!(cov[1], 8); // edge pixel: half inside
        assert_eq!(cov[7], 16);
        let img = g.grey(&cov);
        assert_eq!(img[5 * 6], 64); // bottom-left pixel is the last PNG row
    }
}

/// The 8-connected regions of a slice's covered pixels, as runs of pixels: the unit of island
/// filtering, pillars and supports (a region with nothing under it would print in mid-air).
#[derive(Clone, Debug, Default)]
pub struct Regions {
    /// Runs (row, x0, x1) of covered pixels [x0, x1), row by row.
    pub runs: Vec<(usize, usize, usize)>,
    /// The region of each run, numbered 0.. in order of first appearance.
    pub region: Vec<usize>,
    /// How many regions.
    pub count: usize,
}

impl Regions {
    /// The regions of the pixels where `covered` holds, on a grid `width` pixels wide. Runs of
    /// neighbouring rows that overlap or touch at a corner are joined (union-find), so the work
    /// is per run, not per pixel.
    pub fn of(covered: &[bool], width: usize) -> Regions {
        let width = width.max(1);
        let height = covered.len() / width;
        let mut runs: Vec<(usize, usize, usize)> = Vec::new();
        let mut row_start = Vec::with_capacity(height + 1);
        for r in 0..height {
            row_start.push(runs.len());
            let row = &covered[r * width..(r + 1) * width];
            let mut x = 0;
            while x < width {
                if row[x] {
                    let x0 = x;
                    while x < width && row[x] {
                        x += 1;
                    }
                    runs.push((r, x0, x));
                } else {
                    x += 1;
                }
            }
        }
        row_start.push(runs.len());
        let mut parent: Vec<usize> = (0..runs.len()).collect();
        fn find(parent: &mut [usize], mut i: usize) -> usize {
            while parent[i] != i {
                parent[i] = parent[parent[i]];
                i = parent[i];
            }
            i
        }
        for r in 1..height {
            let (mut i, mut j) = (row_start[r - 1], row_start[r]);
            let (ie, je) = (row_start[r], row_start[r + 1]);
            while i < ie && j < je {
                let ((_, a0, a1), (_, b0, b1)) = (runs[i], runs[j]);
                if a0 <= b1 && b0 <= a1 {
                    let (pi, pj) = (find(&mut parent, i), find(&mut parent, j));
                    parent[pi.max(pj)] = pi.min(pj);
                }
                if a1 < b1 {
                    i += 1;
                } else {
                    j += 1;
                }
            }
        }
        let mut id = vec![usize::MAX; runs.len()];
        let mut count = 0;
        let region = (0..runs.len())
            .map(|k| {
                let root = find(&mut parent, k);
                if id[root] == usize::MAX {
                    id[root] = count;
                    count += 1;
                }
                id[root]
            })
            .collect();
        Regions {
            runs,
            region,
            count,
        }
    }

    /// Which regions stand on a covered pixel of `below` (same grid).
    pub fn supported(&self, width: usize, below: &[bool]) -> Vec<bool> {
        let mut held = vec![false; self.count];
        for (&(r, x0, x1), &g) in self.runs.iter().zip(&self.region) {
            if !held[g] && below[r * width + x0..r * width + x1].iter().any(|&b| b) {
                held[g] = true;
            }
        }
        held
    }

    /// The runs of each region, in row order.
    pub fn runs_by_region(&self) -> Vec<Vec<(usize, usize, usize)>> {
        let mut out = vec![Vec::new(); self.count];
        for (&run, &g) in self.runs.iter().zip(&self.region) {
            out[g].push(run);
        }
        out
    }
}

/// Island filtering between consecutive slices: the 8-connected regions of `coverage` that
/// touch no covered pixel of the slice `below` (a region with nothing under it would print in
/// mid-air) are cleared. Returns the coverage removed (in samples) and this slice's mask of
/// covered pixels, the `below` of the next slice. The first slice (`below` = None) rests on
/// the build plate and keeps everything.
pub fn drop_unsupported(
    coverage: &mut [u16],
    width: usize,
    below: Option<&[bool]>,
) -> (u64, Vec<bool>) {
    let mut mask: Vec<bool> = coverage.iter().map(|&c| c > 0).collect();
    let Some(below) = below else { return (0, mask) };
    let regions = Regions::of(&mask, width);
    let held = regions.supported(width, below);
    let mut removed = 0u64;
    for (&(r, x0, x1), &g) in regions.runs.iter().zip(&regions.region) {
        if !held[g] {
            for p in r * width + x0..r * width + x1 {
                removed += coverage[p] as u64;
                coverage[p] = 0;
                mask[p] = false;
            }
        }
    }
    (removed, mask)
}

#[cfg(test)]
mod island_tests {
    use super::drop_unsupported;

    #[test]
    fn regions_without_support_are_dropped() {
        // 6×3: a supported bar on the left, a floating dot on the right.
        let mut cov = vec![16, 16, 0, 0, 0, 0, 16, 16, 0, 0, 8, 0, 0, 0, 0, 0, 0, 0];
        let below = [
            true, false, false, false, false, false, false, false, false, false, false, false,
            false, false, false, false, false, false,
        ];
        let (removed, mask) = drop_unsupported(&mut cov, 6, Some(&below));
        assert_eq!(removed, 8);
        assert_eq!(cov[10], 0);
        assert_eq!(mask.iter().filter(|&&m| m).count(), 4);
        let (removed, _) = drop_unsupported(&mut cov.clone(), 6, None);
        assert_eq!(removed, 0);
    }
}

/// Contours of a grey image at level `iso` (marching squares between pixel centres, linear
/// interpolation), as closed or open polylines in pixel units: x to the right, y down the
/// image rows (PNG order), pixel centres at half-integers. The image border counts as 0, so
/// every contour closes.
pub fn contours(grey: &[u8], width: usize, height: usize, iso: f32) -> Vec<Vec<DVec2>> {
    use std::collections::HashMap;
    let at = |x: i64, y: i64| -> f32 {
        if x < 0 || y < 0 || x >= width as i64 || y >= height as i64 {
            0.0
        } else {
            grey[y as usize * width + x as usize] as f32
        }
    };
    // An edge point is keyed by its lattice edge: (x, y, horizontal?) from centre (x, y).
    type Key = (i64, i64, bool);
    let point = |k: Key| -> DVec2 {
        let (x, y, horiz) = k;
        let (a, b) = if horiz {
            (at(x, y), at(x + 1, y))
        } else {
            (at(x, y), at(x, y + 1))
        };
        let t = ((iso - a) / (b - a)) as f64;
        let (x, y) = (x as f64 + 0.5, y as f64 + 0.5);
        if horiz {
            DVec2::new(x + t, y)
        } else {
            DVec2::new(x, y + t)
        }
    };
    let mut next: HashMap<Key, Key> = HashMap::new();
    for y in -1..height as i64 {
        for x in -1..width as i64 {
            let v = [at(x, y), at(x + 1, y), at(x + 1, y + 1), at(x, y + 1)];
            let case = v
                .iter()
                .enumerate()
                .fold(0, |c, (i, &g)| c | (((g >= iso) as u8) << i));
            // Edges of the square: top (x,y)-(x+1,y), right, bottom, left.
            let (top, right, bottom, left) = (
                (x, y, true),
                (x + 1, y, false),
                (x, y + 1, true),
                (x, y, false),
            );
            // Segments oriented with the material on their left (image rows grow down).
            let segs: &[(Key, Key)] = match case {
                0 | 15 => &[],
                1 => &[(left, top)],
                2 => &[(top, right)],
                3 => &[(left, right)],
                4 => &[(right, bottom)],
                5 => &[(left, top), (right, bottom)],
                6 => &[(top, bottom)],
                7 => &[(left, bottom)],
                8 => &[(bottom, left)],
                9 => &[(bottom, top)],
                10 => &[(top, right), (bottom, left)],
                11 => &[(bottom, right)],
                12 => &[(right, left)],
                13 => &[(right, top)],
                14 => &[(top, left)],
                _ => unreachable!(),
            };
            for &(a, b) in segs {
                next.insert(a, b);
            }
        }
    }
    // Chain: follow `next` from each unvisited start (in a fixed order: deterministic).
    let mut starts: Vec<Key> = next.keys().copied().collect();
    starts.sort_unstable();
    let mut out = Vec::new();
    for s in starts {
        let Some(mut k) = next.remove(&s) else {
            continue;
        };
        let mut line = vec![point(s)];
        loop {
            line.push(point(k));
            match next.remove(&k) {
                Some(n) => k = n,
                None => break,
            }
        }
        out.push(line);
    }
    out
}

#[cfg(test)]
mod contour_tests {
    #[test]
    fn a_square_gives_one_closed_loop_of_the_right_area() {
        // 6×6 with a 2×2 block of full pixels: the 50 % contour is a diamond-cornered square.
        let mut g = vec![0u8; 36];
        for (x, y) in [(2, 2), (3, 2), (2, 3), (3, 3)] {
            g[y * 6 + x] = 255;
        }
        let c = super::contours(&g, 6, 6, 127.5);
        assert_eq!(c.len(), 1);
        let l = &c[0];
        assert_eq!(l.first(), l.last(), "closed");
        let area: f64 = l
            .windows(2)
            .map(|w| w[0].x * w[1].y - w[1].x * w[0].y)
            .sum::<f64>()
            / 2.0;
        // Sides at 1.5 + 0.5 = 2 and 4 with corners cut: 2×2 square less four half-triangles.
        assert!((area.abs() - 3.5).abs() < 1e-9, "area {area}");
    }
}
