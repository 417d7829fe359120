//! `--islands drop`: islands filtered from one slice to the next, bottom up. Infill regions
//! with nothing printed under them are dropped (Table 1 of the foam paper, "% filtered"),
//! except where the part's own downward-facing surface is (where supports attach, so the
//! infill and its frame there are anchored); the model's own solid (and the skin) is never
//! dropped, and a model region that starts in mid-air is reported as needing supports.

use geom::raster::drop_unsupported;

#[derive(Default)]
pub struct Islands {
    /// What the previous slice printed, and where the model was.
    below: Option<Vec<bool>>,
    below_model: Option<Vec<bool>>,
    /// Infill coverage seen and removed, in samples.
    pub infill_total: u64,
    pub filtered: u64,
    /// Model regions with no model under them: how many, and the lowest z where one starts.
    pub model_islands: usize,
    pub mid_air: Vec<crate::MidAir>,
}

impl Islands {
    /// The slice's final coverage from the part's inside, its infill and skin coverages (the
    /// infill of a solid part is the inside itself).
    pub fn next(
        &mut self,
        z: f64,
        inside: &[u16],
        infill: &[u16],
        skin: &[u16],
        grid: &geom::raster::PixelGrid,
    ) -> Vec<u16> {
        let width = grid.width;
        if let Some(below) = &self.below_model {
            let mask: Vec<bool> = inside.iter().map(|&c| c > 0).collect();
            let regions = geom::raster::Regions::of(&mask, width);
            let held = regions.supported(width, below);
            for (r, runs) in regions.runs_by_region().iter().enumerate() {
                if held[r] {
                    continue;
                }
                self.model_islands += 1;
                if self.mid_air.len() < 20 {
                    let (row, x0, _) = runs[0];
                    let area: usize = runs.iter().map(|r| r.2 - r.1).sum();
                    self.mid_air.push(crate::MidAir {
                        z_mm: z,
                        at_mm: [
                            grid.origin.x + (x0 as f64 + 0.5) * grid.pixel,
                            grid.origin.y + (row as f64 + 0.5) * grid.pixel,
                        ],
                        area_mm2: area as f64 * grid.pixel_area(),
                    });
                }
            }
        }
        // Where the part starts or faces down, supports attach: what is printed there is held.
        let downward: Option<Vec<bool>> = self
            .below_model
            .as_ref()
            .map(|b| inside.iter().zip(b).map(|(&c, &b)| c > 0 && !b).collect());
        // The whole model supports the next slice, its islands included (they are kept).
        self.below_model = Some(inside.iter().map(|&c| c > 0).collect());
        self.infill_total += infill.iter().map(|&c| c as u64).sum::<u64>();
        // Infill and skin together: a region is held if it touches what was printed below,
        // or this slice's skin (the part's own solid, anchored by definition); what is
        // removed is then infill only.
        let mut out = infill.to_vec();
        let full = (grid.supersample * grid.supersample) as u16;
        for (o, s) in out.iter_mut().zip(skin) {
            *o = (*o + s).min(full);
        }
        let anchors: Option<Vec<bool>> = self.below.as_ref().map(|b| {
            b.iter()
                .enumerate()
                .map(|(k, &b)| {
                    b || skin.get(k).is_some_and(|&s| s > 0)
                        || downward.as_ref().is_some_and(|d| d[k])
                })
                .collect()
        });
        let (removed, _) = drop_unsupported(&mut out, width, anchors.as_deref());
        self.filtered += removed;
        self.below = Some(out.iter().map(|&c| c > 0).collect());
        out
    }

    /// Share of the infill removed, %.
    pub fn filtered_percent(&self) -> f64 {
        if self.infill_total > 0 {
            100.0 * self.filtered as f64 / self.infill_total as f64
        } else {
            0.0
        }
    }
}
