//! `--islands drop`: islands filtered from one slice to the next, bottom up. Infill regions
//! with nothing printed under them are dropped (Table 1 of the foam paper, "% filtered"),
//! except where the part's own downward-facing surface is (where supports attach, so the
//! infill and its frame there are anchored); the model's own solid (and the skin) is never
//! dropped, and a model region that starts in mid-air is reported as needing supports.
//!
//! A region's fate depends on the regions under it all the way down, so the work is split
//! as sharding needs it: each layer's regions and how they stand on the layer below
//! ([`LayerRegions::of`], per layer, in parallel), then which regions are kept, bottom up
//! ([`Islands::push`], serial, over those region graphs alone), then the slice without its
//! dropped regions ([`render`], per layer).

use crate::MidAir;
use crate::finish::RawSlice;
use geom::raster::{PixelGrid, Regions};
use serde::{Deserialize, Serialize};

/// What the serial pass needs of one layer: its printed regions (infill and skin, 8-connected,
/// numbered as [`Regions::of`] numbers them), each one's anchoring and infill, the regions
/// of the layer below each stands on, and the part's own regions that start here in mid-air.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LayerRegions {
    pub count: usize,
    /// Touches the skin or the part's downward-facing surface (held whatever is below).
    pub anchored: Vec<bool>,
    /// The infill each region holds, in samples (what dropping it removes).
    pub infill: Vec<u64>,
    /// (region, region of the layer below) pairs that share a pixel, sorted.
    pub edges: Vec<(u32, u32)>,
    /// The layer's infill, in samples.
    pub infill_total: u64,
    /// Regions of the part's inside with none of the part under them.
    pub model_islands: usize,
    /// The first 20 of those.
    pub mid_air: Vec<MidAir>,
}

fn mask(c: &[u16]) -> Vec<bool> {
    c.iter().map(|&c| c > 0).collect()
}

impl LayerRegions {
    /// Are its lists those of `count` regions (as a shard's summary must be)?
    pub fn consistent(&self) -> bool {
        self.anchored.len() == self.count
            && self.infill.len() == self.count
            && self.edges.iter().all(|&(g, _)| (g as usize) < self.count)
    }

    /// Layer `r` at height z over the raw layer below it (none for the bottom layer, which
    /// rests on the plate).
    pub fn of(r: &RawSlice, below: Option<&RawSlice>, z: f64, grid: &PixelGrid) -> LayerRegions {
        let w = grid.width;
        let full = (grid.supersample * grid.supersample) as u16;
        let out = r.printed(full);
        let regions = Regions::of(&mask(&out), w);
        let mut l = LayerRegions {
            count: regions.count,
            anchored: vec![below.is_none(); regions.count],
            infill: vec![0; regions.count],
            infill_total: r.infill.iter().map(|&c| c as u64).sum(),
            ..Default::default()
        };
        for (&(row, x0, x1), &g) in regions.runs.iter().zip(&regions.region) {
            for p in row * w + x0..row * w + x1 {
                l.infill[g] += out[p] as u64;
            }
        }
        let Some(below) = below else { return l };
        let inside = |s: &RawSlice, k: usize| s.inside[k] > 0;
        // The part's own regions with nothing of the part under them.
        let model = Regions::of(&mask(&r.inside), w);
        let held = model.supported(w, &mask(&below.inside));
        for (g, runs) in model.runs_by_region().iter().enumerate() {
            if held[g] {
                continue;
            }
            l.model_islands += 1;
            if l.mid_air.len() < 20 {
                let (row, x0, _) = runs[0];
                let area: usize = runs.iter().map(|r| r.2 - r.1).sum();
                l.mid_air.push(MidAir {
                    z_mm: z,
                    at_mm: [
                        grid.origin.x + (x0 as f64 + 0.5) * grid.pixel,
                        grid.origin.y + (row as f64 + 0.5) * grid.pixel,
                    ],
                    area_mm2: area as f64 * grid.pixel_area(),
                });
            }
        }
        // Anchors: the skin (the part's own solid) and where the part starts or faces down,
        // where supports attach. Edges: the printed regions below each region touches.
        let below_out = below.printed(full);
        let below_regions = Regions::of(&mask(&below_out), w);
        let mut label = vec![u32::MAX; below_out.len()];
        for (&(row, x0, x1), &g) in below_regions.runs.iter().zip(&below_regions.region) {
            label[row * w + x0..row * w + x1].fill(g as u32);
        }
        for (&(row, x0, x1), &g) in regions.runs.iter().zip(&regions.region) {
            for p in row * w + x0..row * w + x1 {
                if r.skin.get(p).is_some_and(|&s| s > 0) || (inside(r, p) && !inside(below, p)) {
                    l.anchored[g] = true;
                }
                if label[p] != u32::MAX {
                    l.edges.push((g as u32, label[p]));
                }
            }
        }
        l.edges.sort_unstable();
        l.edges.dedup();
        l
    }
}

/// The serial pass (bottom up): each layer's region graph in, its dropped regions out.
#[derive(Default)]
pub struct Islands {
    /// Which regions of the previous layer were kept.
    kept_below: Vec<bool>,
    /// Infill coverage seen and removed, in samples.
    pub infill_total: u64,
    pub filtered: u64,
    /// Model regions with no model under them: how many, and the first 20.
    pub model_islands: usize,
    pub mid_air: Vec<MidAir>,
}

impl Islands {
    /// The next layer up; returns the regions it drops, in increasing order.
    pub fn push(&mut self, l: &LayerRegions) -> Vec<u32> {
        self.model_islands += l.model_islands;
        for m in &l.mid_air {
            if self.mid_air.len() < 20 {
                self.mid_air.push(*m);
            }
        }
        self.infill_total += l.infill_total;
        let mut kept = l.anchored.clone();
        for &(g, b) in &l.edges {
            if self.kept_below.get(b as usize).copied().unwrap_or(false) {
                kept[g as usize] = true;
            }
        }
        let dropped: Vec<u32> = (0..l.count as u32).filter(|&g| !kept[g as usize]).collect();
        self.filtered += dropped.iter().map(|&g| l.infill[g as usize]).sum::<u64>();
        self.kept_below = kept;
        dropped
    }
}

/// The slice's final coverage: its printed coverage ([`RawSlice::printed`]) without the
/// regions the serial pass dropped (numbered as [`LayerRegions::of`] numbered them).
pub fn render(mut out: Vec<u16>, dropped: &[u32], grid: &PixelGrid) -> Vec<u16> {
    if dropped.is_empty() {
        return out;
    }
    let w = grid.width;
    let regions = Regions::of(&mask(&out), w);
    for (&(row, x0, x1), &g) in regions.runs.iter().zip(&regions.region) {
        if dropped.binary_search(&(g as u32)).is_ok() {
            out[row * w + x0..row * w + x1].fill(0);
        }
    }
    out
}
