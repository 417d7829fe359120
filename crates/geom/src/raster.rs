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
    pub z_min: f64,
    pub layer_height: f64,
    pub count: usize,
}

impl LayerPlan {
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
    pub pixel: f64,
    pub width: usize,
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

    /// Coverage of the section's inside in samples per pixel (0 ..= supersample²), bottom
    /// row first. Samples sit at the centres of an s×s sub-grid of each pixel; along x the
    /// count comes from the exact crossing intervals, so a row costs O(crossings + width).
    pub fn coverage(&self, section: &Section) -> Vec<u16> {
        let s = self.supersample;
        let sub = self.pixel / s as f64;
        let rows = section.row_intervals(self.origin.y + 0.5 * sub, sub, self.height * s);
        let mut out = vec![0u16; self.width * self.height];
        out.par_chunks_mut(self.width)
            .enumerate()
            .for_each(|(r, px)| {
                // Difference array over pixels, in sample columns.
                let mut diff = vec![0i32; self.width + 2];
                let ncols = (self.width * s) as f64;
                for iv in &rows[r * s..(r + 1) * s] {
                    for &(a, b) in iv {
                        let c0 =
                            ((a - self.origin.x) / sub - 0.5).ceil().clamp(0.0, ncols) as usize;
                        let c1 =
                            ((b - self.origin.x) / sub - 0.5).ceil().clamp(0.0, ncols) as usize;
                        if c1 <= c0 {
                            continue;
                        }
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
                }
                let mut acc = 0i32;
                for (o, d) in px.iter_mut().zip(&diff) {
                    acc += d;
                    *o = acc as u16;
                }
            });
        out
    }

    /// As [`Self::coverage`], counting only the samples inside the section for which
    /// `keep(y, xs, out)` sets `out[i]` (the infill's solid test along a sample row).
    pub fn coverage_filtered<F>(&self, section: &Section, keep: &F) -> Vec<u16>
    where
        F: Fn(f64, &[f64], &mut [bool]) + Sync,
    {
        let s = self.supersample;
        let sub = self.pixel / s as f64;
        let rows = section.row_intervals(self.origin.y + 0.5 * sub, sub, self.height * s);
        let mut out = vec![0u16; self.width * self.height];
        let ncols = (self.width * s) as f64;
        out.par_chunks_mut(self.width)
            .enumerate()
            .for_each(|(r, px)| {
                let (mut xs, mut flags) = (Vec::new(), Vec::new());
                for (k, iv) in rows[r * s..(r + 1) * s].iter().enumerate() {
                    let y = self.origin.y + ((r * s + k) as f64 + 0.5) * sub;
                    for &(a, b) in iv {
                        let c0 =
                            ((a - self.origin.x) / sub - 0.5).ceil().clamp(0.0, ncols) as usize;
                        let c1 =
                            ((b - self.origin.x) / sub - 0.5).ceil().clamp(0.0, ncols) as usize;
                        xs.clear();
                        xs.extend((c0..c1).map(|c| self.origin.x + (c as f64 + 0.5) * sub));
                        flags.clear();
                        flags.resize(xs.len(), false);
                        keep(y, &xs, &mut flags);
                        for (c, &f) in (c0..c1).zip(&flags) {
                            px[c / s] += f as u16;
                        }
                    }
                }
            });
        out
    }

    /// 8-bit grey image of the coverage, PNG row order (row 0 = largest y).
    pub fn grey(&self, coverage: &[u16]) -> Vec<u8> {
        let full = (self.supersample * self.supersample) as u32;
        let mut img = vec![0u8; coverage.len()];
        for (r, row) in coverage.chunks(self.width).enumerate() {
            let dst = &mut img[(self.height - 1 - r) * self.width..(self.height - r) * self.width];
            for (d, &c) in dst.iter_mut().zip(row) {
                *d = ((c as u32 * 255 + full / 2) / full) as u8;
            }
        }
        img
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
    let height = coverage.len() / width.max(1);
    let mut seen = vec![false; mask.len()];
    let mut removed = 0u64;
    let (mut stack, mut region) = (Vec::new(), Vec::new());
    for start in 0..mask.len() {
        if !mask[start] || seen[start] {
            continue;
        }
        seen[start] = true;
        stack.push(start);
        region.clear();
        let mut supported = false;
        while let Some(p) = stack.pop() {
            region.push(p);
            supported |= below[p];
            let (x, y) = ((p % width) as i64, (p / width) as i64);
            for dy in -1..=1i64 {
                for dx in -1..=1i64 {
                    let (nx, ny) = (x + dx, y + dy);
                    if (dx, dy) == (0, 0)
                        || nx < 0
                        || ny < 0
                        || nx >= width as i64
                        || ny >= height as i64
                    {
                        continue;
                    }
                    let q = ny as usize * width + nx as usize;
                    if mask[q] && !seen[q] {
                        seen[q] = true;
                        stack.push(q);
                    }
                }
            }
        }
        if !supported {
            for &p in &region {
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
