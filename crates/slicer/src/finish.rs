//! The stream's second half: raw slices in (the part's inside, the infill and its skin, as
//! the infill gave them), final slices out — held by pillars and supports (top down) or
//! filtered (bottom up), encoded, written into the staged output and the archive — and the
//! manifest at the end. A one-process run feeds it from the infill; `slicer merge` feeds it
//! from the raw slices of shards, so both write the same bytes.

use crate::cli::IslandPolicy;
use crate::islands::Islands;
use crate::output::{self, Manifest, Stage};
use crate::{SliceError, sl1, supports};
use geom::raster::{LayerPlan, PixelGrid};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;

/// A slice as the infill gave it, in samples per pixel (bottom row first).
pub(crate) struct RawSlice {
    pub index: usize,
    pub inside: Vec<u16>,
    pub infill: Vec<u16>,
    pub skin: Vec<u16>,
}

/// A raw slice made ready for the finisher's serial step (done in parallel).
pub(crate) enum Ready {
    Pillar(supports::Layer),
    Drop(RawSlice),
}

/// Everything the second half needs from the first: what a shard records and `merge` reads.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Spec {
    pub model: String,
    pub model_stem: String,
    pub model_volume_mm3: f64,
    pub model_size_mm: [f64; 3],
    pub infill: String,
    pub infill_params: serde_json::Value,
    /// Why a run that prints nothing printed nothing (for its error).
    pub empty_reason: String,
    pub origin_mm: [f64; 2],
    pub pixel_mm: f64,
    pub width_px: usize,
    pub height_px: usize,
    pub supersample: usize,
    pub z_min: f64,
    pub layer_height: f64,
    pub slices: usize,
    /// `pillar` (top down) or `drop` (bottom up).
    pub islands: String,
    pub supports_allowed: bool,
    pub support_opts: supports::SupportOptions,
    pub support_plan: Option<supports::Plan>,
    /// The pad's top z, if there is a pad.
    pub pad_top: Option<f64>,
    pub pillar_radius: f64,
    pub support_report: supports::SupportReport,
    /// The printer whose display the grid is (with --sl1).
    pub printer: Option<sl1::Printer>,
}

impl Spec {
    pub fn grid(&self) -> PixelGrid {
        PixelGrid {
            origin: geom::glam::DVec2::from(self.origin_mm),
            pixel: self.pixel_mm,
            width: self.width_px,
            height: self.height_px,
            supersample: self.supersample,
        }
    }

    pub fn plan(&self) -> LayerPlan {
        LayerPlan {
            z_min: self.z_min,
            layer_height: self.layer_height,
            count: self.slices,
        }
    }

    fn pillars(&self) -> bool {
        self.islands == "pillar"
    }

    /// The order slices are finished in: pillars and supports from the top down, island
    /// dropping from the bottom up.
    pub fn order(&self) -> Vec<usize> {
        if self.pillars() {
            (0..self.slices).rev().collect()
        } else {
            (0..self.slices).collect()
        }
    }

    pub fn policy(p: IslandPolicy) -> String {
        match p {
            IslandPolicy::Pillar => "pillar",
            IslandPolicy::Drop => "drop",
        }
        .into()
    }

    /// Makes a raw slice ready for the serial step (in parallel, before it).
    pub fn ready(&self, r: RawSlice) -> Ready {
        if !self.pillars() {
            return Ready::Drop(r);
        }
        let full = (self.supersample * self.supersample) as u16;
        // What is printed: the infill and its skin (disjoint samples; capped all the same).
        let mut coverage = r.infill;
        for (o, s) in coverage.iter_mut().zip(&r.skin) {
            *o = (*o + s).min(full);
        }
        Ready::Pillar(supports::Layer {
            index: r.index,
            z: self.plan().z(r.index),
            inside: r.inside.iter().map(|&c| c > 0).collect(),
            coverage,
        })
    }
}

/// Where finished slices go, and what holds them.
pub(crate) struct Finisher<'a> {
    spec: &'a Spec,
    grid: PixelGrid,
    builder: Option<supports::Builder>,
    islands: Islands,
    stage: Stage,
    archive: Option<sl1::Writer>,
    svg: bool,
    solid_px: f64,
    pub progress: indicatif::ProgressBar,
}

impl<'a> Finisher<'a> {
    pub fn new(
        spec: &'a Spec,
        out_dir: &Path,
        sl1: Option<(&Path, sl1::Printer)>,
        svg: bool,
        quiet: bool,
    ) -> Result<Finisher<'a>, SliceError> {
        let grid = spec.grid();
        let stage = Stage::new(out_dir)?;
        let archive = match sl1 {
            Some((path, printer)) => Some(sl1::Writer::new(
                path,
                &spec.model_stem,
                &spec.plan(),
                printer,
            )?),
            None => None,
        };
        let builder = spec.pillars().then(|| {
            supports::Builder::new(
                grid,
                spec.layer_height,
                spec.support_plan.clone(),
                spec.supports_allowed,
                spec.support_opts.clone(),
                spec.pillar_radius,
                spec.pad_top.unwrap_or(f64::NEG_INFINITY),
                spec.support_report.clone(),
            )
        });
        Ok(Finisher {
            spec,
            grid,
            builder,
            islands: Islands::default(),
            stage,
            archive,
            svg,
            solid_px: 0.0,
            progress: output::progress(spec.slices as u64, quiet),
        })
    }

    /// Finishes a window of slices (in the spec's order); `last` after the last window.
    pub fn push(&mut self, ready: Vec<Ready>, last: bool) -> Result<(), SliceError> {
        let plan = self.spec.plan();
        let mut done: Vec<(usize, Vec<u16>)> = Vec::with_capacity(ready.len() + 1);
        for r in ready {
            match (r, self.builder.as_mut()) {
                (Ready::Pillar(layer), Some(b)) => {
                    if let Some(l) = b.push(layer) {
                        done.push((l.index, l.coverage));
                    }
                }
                (Ready::Drop(r), _) => done.push((
                    r.index,
                    self.islands
                        .next(plan.z(r.index), &r.inside, &r.infill, &r.skin, &self.grid),
                )),
                (Ready::Pillar(_), None) => unreachable!("pillar layers come with a builder"),
            }
        }
        if last && let Some(l) = self.builder.as_mut().and_then(|b| b.finish()) {
            done.push((l.index, l.coverage));
        }
        let grid = self.grid;
        let images: Vec<(usize, Vec<u8>, f64, Vec<u8>)> = done
            .par_iter()
            .map(|(i, coverage)| {
                let grey = grid.grey(coverage);
                let sum: f64 = grey.iter().map(|&g| g as f64).sum::<f64>() / 255.0;
                (*i, output::png(&grey, grid.width, grid.height), sum, grey)
            })
            .collect();
        for (i, png, sum, grey) in images {
            self.stage.write(&output::slice_name(i), &png)?;
            if self.svg {
                let svg = output::svg(&grey, &grid);
                self.stage.write(
                    &output::slice_name(i).replace(".png", ".svg"),
                    svg.as_bytes(),
                )?;
            }
            if let Some(a) = self.archive.as_mut() {
                a.slice(i, &grey)?;
            }
            self.solid_px += sum;
            self.progress.inc(1);
        }
        Ok(())
    }

    /// Finishes the windows of `order` one after another (each window of `window` slices),
    /// `produce` making the next window's slices while this one is finished: the builder's
    /// top-down pass is serial, so the cores it leaves idle make the next window. The windows
    /// reach the builder in the same order either way: the bytes do not change.
    pub fn feed<F>(
        &mut self,
        order: &[usize],
        window: usize,
        mut produce: F,
    ) -> Result<(), SliceError>
    where
        F: FnMut(&[usize]) -> Result<Vec<Ready>, SliceError> + Send,
    {
        let chunks: Vec<&[usize]> = order.chunks(window.max(1)).collect();
        let Some(first) = chunks.first() else {
            return Ok(());
        };
        let mut next = produce(first)?;
        for k in 0..chunks.len() {
            let (ready, last) = (std::mem::take(&mut next), k + 1 == chunks.len());
            let (pushed, produced) = rayon::join(
                || self.push(ready, last),
                || match chunks.get(k + 1) {
                    Some(c) => produce(c),
                    None => Ok(Vec::new()),
                },
            );
            pushed?;
            next = produced?;
        }
        Ok(())
    }

    /// The manifest of the finished stack; refuses a stack that holds none of the part.
    pub fn manifest(&self) -> Result<Manifest, SliceError> {
        let s = self.spec;
        let (support_report, island_report, mid_air, mid_air_count) = match &self.builder {
            Some(b) => (
                b.report.clone(),
                b.islands.clone(),
                b.mid_air.clone(),
                b.mid_air_count,
            ),
            None => (
                s.support_report.clone(),
                supports::IslandReport {
                    policy: "drop".into(),
                    dropped_percent: self.islands.filtered_percent(),
                    ..Default::default()
                },
                self.islands.mid_air.clone(),
                self.islands.model_islands,
            ),
        };
        let g = &self.grid;
        let m = Manifest {
            model: s.model.clone(),
            infill: s.infill.clone(),
            pixel_size_mm: g.pixel,
            layer_height_mm: s.layer_height,
            origin_mm: [g.origin.x, g.origin.y, s.z_min],
            width_px: g.width,
            height_px: g.height,
            supersample: g.supersample,
            slices: s.slices,
            slice_files: "slice_%05d.png".into(),
            infill_params: s.infill_params.clone(),
            filtered_percent: island_report.dropped_percent,
            model_islands_needing_supports: mid_air_count,
            regions_starting_in_mid_air: mid_air,
            islands: island_report,
            supports: support_report,
            model_volume_mm3: s.model_volume_mm3,
            sliced_volume_mm3: self.solid_px * g.pixel_area() * s.layer_height,
        };
        let part = m.sliced_volume_mm3 - m.supports.volume_mm3 - m.islands.pillar_volume_mm3;
        // NaN (an empty part's 0/0) refuses too.
        if part.partial_cmp(&(0.5 * g.pixel_area() * s.layer_height))
            != Some(std::cmp::Ordering::Greater)
        {
            let [x, y, z] = s.model_size_mm;
            return Err(SliceError::Option(format!(
                "{}: the run would print none of the part ({x:.3} × {y:.3} × {z:.3} mm, {:.4} mm³): {}; nothing was written",
                s.model, m.model_volume_mm3, s.empty_reason
            )));
        }
        Ok(m)
    }

    /// Writes the manifest, the infill's files and `run.json`, then places the archive and
    /// the stack.
    pub fn commit(
        mut self,
        manifest: &Manifest,
        files: Vec<(String, Vec<u8>)>,
        run: &output::RunStats,
    ) -> Result<(), SliceError> {
        self.progress.finish_and_clear();
        self.stage
            .write("manifest.json", manifest.to_json().as_bytes())?;
        for (name, bytes) in files {
            self.stage.write(&name, &bytes)?;
        }
        self.stage.write(
            "run.json",
            serde_json::to_string_pretty(run).unwrap().as_bytes(),
        )?;
        if let Some(a) = self.archive.as_mut() {
            a.finish(&self.grid, manifest)?;
        }
        if crate::cancelled() {
            return Err(SliceError::Interrupted);
        }
        // The archive first: if the slices cannot be placed after it, it is there, complete.
        if let Some(a) = self.archive.take() {
            a.place()?;
        }
        self.stage.commit()
    }
}
