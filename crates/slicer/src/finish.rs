//! The stream's second half: raw slices in (the part's inside, the infill and its skin, as
//! the infill gave them), final slices out, in three steps that a one-process run streams
//! window by window and a sharded run spreads over machines (docs/sharding.md):
//!
//! 1. [`Summary::of`], per layer, in parallel: what the serial step needs of a raw layer and
//!    the one before it in the finishing order — for pillars and supports the layer's masks
//!    (one bit per pixel) and the islands of the layer above; for island dropping its region
//!    graph over the layer below.
//! 2. [`Decider::push`], serial, in the finishing order (pillars top down, dropping bottom
//!    up), over the summaries alone: the columns' spans, or the regions dropped.
//! 3. [`Renderer::render`], per layer, in parallel: the raw layer and the decisions → the
//!    final slice, which [`Finisher`] encodes and writes (slices, SVG, archive layers).
//!
//! The manifest comes at the end from the serial step's report and the rendered layers'
//! integer sums, so it is the same whatever the shards.

use crate::cli::IslandPolicy;
use crate::islands::{Islands, LayerRegions};
use crate::output::{self, Manifest, Stage};
use crate::supports::{Columns, LayerMasks, Painter, Span};
use crate::{MidAir, SliceError, sl1, supports};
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
}

impl RawSlice {
    /// What the infill prints: infill and skin (disjoint samples; capped all the same), the
    /// one channel the render needs.
    pub fn printed(&self, full: u16) -> Vec<u16> {
        let mut out = self.infill.clone();
        for (o, s) in out.iter_mut().zip(&self.skin) {
            *o = (*o + s).min(full);
        }
        out
    }
}

impl Spec {
    /// Refuses a spec read from a shard whose grid no run could have made (a shard's manifest
    /// is checked by its run hash, not its content's).
    pub fn check(&self) -> Result<(), String> {
        let px = self
            .width_px
            .checked_mul(self.height_px)
            .filter(|&n| n > 0 && (n as f64) <= 4e8);
        let ok = px.is_some()
            && (1..=16).contains(&self.supersample)
            && self.pixel_mm.is_finite()
            && self.pixel_mm > 0.0
            && self.layer_height.is_finite()
            && self.layer_height > 0.0
            && self.z_min.is_finite()
            && self.slices <= 10_000_000
            && self.origin_mm.iter().all(|v| v.is_finite());
        if ok {
            Ok(())
        } else {
            Err(format!(
                "describes a grid no run makes ({} × {} px of {} mm, {} samples, {} slices of {} mm)",
                self.width_px,
                self.height_px,
                self.pixel_mm,
                self.supersample,
                self.slices,
                self.layer_height
            ))
        }
    }

    /// The layer before `i` in the finishing order (the one its summary is taken over): the
    /// layer above for pillars, below for dropping; none at the start.
    pub fn before(&self, i: usize) -> Option<usize> {
        if self.pillars() {
            (i + 1 < self.slices).then_some(i + 1)
        } else {
            i.checked_sub(1)
        }
    }

    pub fn full(&self) -> u16 {
        (self.supersample * self.supersample) as u16
    }

    /// A sample's volume, mm³.
    fn sample_mm3(&self) -> f64 {
        self.pixel_mm * self.pixel_mm * self.layer_height / self.full() as f64
    }

    fn pad_top_or_none(&self) -> f64 {
        self.pad_top.unwrap_or(f64::NEG_INFINITY)
    }
}

/// Step 1's result for one layer.
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum Summary {
    Pillar(LayerMasks),
    Drop(LayerRegions),
}

impl Summary {
    /// Layer `r` over `before`, the layer before it in the finishing order.
    pub fn of(spec: &Spec, r: &RawSlice, before: Option<&RawSlice>) -> Summary {
        let grid = spec.grid();
        if spec.pillars() {
            let covered = |s: &RawSlice| -> Vec<bool> {
                (0..s.infill.len())
                    .map(|k| s.infill[k] > 0 || s.skin.get(k).is_some_and(|&c| c > 0))
                    .collect()
            };
            let inside = r.inside.iter().map(|&c| c > 0).collect();
            let above = before.map(covered);
            Summary::Pillar(LayerMasks::of(&grid, covered(r), inside, above.as_deref()))
        } else {
            Summary::Drop(LayerRegions::of(r, before, spec.plan().z(r.index), &grid))
        }
    }
}

/// Step 2's result for one layer: the spans of the columns that paint it, or the regions it
/// drops.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct Decision {
    pub spans: Vec<usize>,
    pub dropped: Vec<u32>,
}

/// What the serial step found, for the manifest (and, in a sharded run, the decisions file).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Held {
    /// Supports started (planned, and under regions the plan missed).
    pub supports: usize,
    /// Islands of the infill held by pillars.
    pub islands: usize,
    /// The part's own regions that start in mid-air with nothing to hold them: how many,
    /// and the first 20.
    pub mid_air_count: usize,
    pub mid_air: Vec<MidAir>,
    /// Infill seen and dropped, in samples (`--islands drop`).
    pub infill_total: u64,
    pub filtered: u64,
    /// The columns' spans, and the axes of those that reached the pad.
    pub spans: Vec<Span>,
    pub pad: Option<Vec<[f64; 2]>>,
}

/// Step 2.
pub(crate) enum Decider {
    Pillar(Box<Columns>),
    Drop(Islands),
}

impl Decider {
    pub fn new(spec: &Spec) -> Decider {
        if spec.pillars() {
            Decider::Pillar(Box::new(Columns::new(
                spec.grid(),
                spec.plan(),
                spec.support_plan.as_ref(),
                spec.supports_allowed,
                spec.support_opts.clone(),
                spec.pillar_radius,
                spec.pad_top_or_none(),
            )))
        } else {
            Decider::Drop(Islands::default())
        }
    }

    /// The next layer in the finishing order.
    pub fn push(&mut self, i: usize, s: &Summary) -> Result<Decision, SliceError> {
        match (self, s) {
            (Decider::Pillar(c), Summary::Pillar(m)) => Ok(Decision {
                spans: c.push(i, m),
                ..Default::default()
            }),
            (Decider::Drop(d), Summary::Drop(r)) => Ok(Decision {
                dropped: d.push(r),
                ..Default::default()
            }),
            _ => Err(SliceError::Option(format!(
                "layer {i}: its summary is of the other island policy"
            ))),
        }
    }

    pub fn spans(&self) -> &[Span] {
        match self {
            Decider::Pillar(c) => &c.spans,
            Decider::Drop(_) => &[],
        }
    }

    pub fn pad(&self) -> Option<&[[f64; 2]]> {
        match self {
            Decider::Pillar(c) => c.pad.as_deref(),
            Decider::Drop(_) => None,
        }
    }

    pub fn held(self) -> Held {
        match self {
            Decider::Pillar(c) => {
                let c = *c;
                Held {
                    supports: c.supports_started,
                    islands: c.islands,
                    mid_air_count: c.mid_air_count,
                    mid_air: c.mid_air,
                    spans: c.spans,
                    pad: c.pad,
                    ..Default::default()
                }
            }
            Decider::Drop(d) => Held {
                mid_air_count: d.model_islands,
                mid_air: d.mid_air,
                infill_total: d.infill_total,
                filtered: d.filtered,
                ..Default::default()
            },
        }
    }
}

/// A final slice's coverage, and the samples supports and pillars added to it.
pub(crate) struct Rendered {
    pub index: usize,
    pub coverage: Vec<u16>,
    pub support: u64,
    pub pillar: u64,
}

/// Step 3.
pub(crate) struct Renderer<'a> {
    spec: &'a Spec,
    painter: Option<Painter>,
}

impl<'a> Renderer<'a> {
    pub fn new(spec: &'a Spec) -> Renderer<'a> {
        let painter = spec.pillars().then(|| {
            Painter::new(
                spec.grid(),
                spec.layer_height,
                spec.support_opts.clone(),
                spec.pillar_radius,
                spec.support_plan.as_ref(),
                spec.pad_top_or_none(),
            )
        });
        Renderer { spec, painter }
    }

    /// The pad, once the serial step has reached it.
    pub fn set_pad(&mut self, axes: Option<&[[f64; 2]]>) {
        if let (Some(p), Some(a)) = (self.painter.as_mut(), axes)
            && !p.has_pad()
        {
            p.set_pad(a);
        }
    }

    /// Layer `index` from its printed coverage ([`RawSlice::printed`]) and its decision.
    pub fn render(
        &self,
        index: usize,
        mut coverage: Vec<u16>,
        d: &Decision,
        spans: &[Span],
    ) -> Rendered {
        let (support, pillar) = match &self.painter {
            Some(p) => p.paint(self.spec.plan().z(index), &mut coverage, spans, &d.spans),
            None => {
                coverage = crate::islands::render(coverage, &d.dropped, &self.spec.grid());
                (0, 0)
            }
        };
        Rendered {
            index,
            coverage,
            support,
            pillar,
        }
    }
}

/// The rendered layers' integer sums, from which the manifest's volumes come (the same
/// whatever order or shards they were summed in).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub(crate) struct Sums {
    /// Σ grey over the slices.
    pub grey: u64,
    /// Samples added by supports and by pillars.
    pub support: u64,
    pub pillar: u64,
}

impl Sums {
    pub fn add(&mut self, o: &Sums) {
        self.grey += o.grey;
        self.support += o.support;
        self.pillar += o.pillar;
    }
}

/// Where an SL1 archive's layers go: into the archive, or (a finishing shard) beside the
/// slices, for `merge` to store as they are.
enum Layers {
    None,
    Archive(Box<sl1::Writer>),
    Files(sl1::Printer),
}

/// Writes rendered slices: PNG (and SVG), the archive's layers, and the sums.
pub(crate) struct Finisher<'a> {
    spec: &'a Spec,
    grid: PixelGrid,
    pub stage: Stage,
    layers: Layers,
    svg: bool,
    /// Each slice's Σ grey (the archive's exposed areas), by index.
    pub grey: Vec<u64>,
    /// The most any slice exposes at each pixel (the archive's thumbnails).
    pub shadow: Vec<u8>,
    pub sums: Sums,
    pub progress: indicatif::ProgressBar,
}

impl<'a> Finisher<'a> {
    /// `sl1`: the archive to write, or, with `layer_files`, the printer whose layers a
    /// finishing shard writes as files.
    pub fn new(
        spec: &'a Spec,
        out_dir: &Path,
        sl1: Option<&Path>,
        layer_files: bool,
        svg: bool,
        quiet: bool,
    ) -> Result<Finisher<'a>, SliceError> {
        let grid = spec.grid();
        let stage = Stage::new(out_dir)?;
        let layers = match (sl1, spec.printer, layer_files) {
            (_, Some(p), true) => Layers::Files(p),
            (Some(path), Some(p), false) => Layers::Archive(Box::new(sl1::Writer::new(
                path,
                &spec.model_stem,
                &spec.plan(),
                p,
            )?)),
            _ => Layers::None,
        };
        let shadow = match layers {
            Layers::None => Vec::new(),
            _ => vec![0; grid.width * grid.height],
        };
        Ok(Finisher {
            spec,
            grid,
            stage,
            layers,
            svg,
            grey: vec![0; spec.slices],
            shadow,
            sums: Sums::default(),
            progress: output::progress(spec.slices as u64, quiet),
        })
    }

    /// Encodes (in parallel) and writes rendered slices.
    pub fn write(&mut self, done: Vec<Rendered>) -> Result<(), SliceError> {
        let (grid, svg) = (self.grid, self.svg);
        let display = match &self.layers {
            Layers::None => None,
            Layers::Archive(w) => Some(w.profile()),
            Layers::Files(p) => Some(p.profile()),
        };
        type Encoded = (
            Rendered,
            Vec<u8>,
            u64,
            Vec<u8>,
            Option<String>,
            Option<Vec<u8>>,
        );
        let encoded: Vec<Encoded> = done
            .into_par_iter()
            .map(|r| {
                let grey = grid.grey(&r.coverage);
                let sum = grey.iter().map(|&g| g as u64).sum();
                let png = output::png(&grey, grid.width, grid.height);
                let svg = svg.then(|| output::svg(&grey, &grid));
                let layer = display.map(|p| sl1::layer_png(p, &grey));
                (r, grey, sum, png, svg, layer)
            })
            .collect();
        for (r, grey, g, png, svg, layer) in encoded {
            let i = r.index;
            self.stage.write(&output::slice_name(i), &png)?;
            if let Some(svg) = svg {
                self.stage.write(
                    &output::slice_name(i).replace(".png", ".svg"),
                    svg.as_bytes(),
                )?;
            }
            self.grey[i] = g;
            self.sums.add(&Sums {
                grey: g,
                support: r.support,
                pillar: r.pillar,
            });
            if let Some(layer) = layer {
                for (s, &g) in self.shadow.iter_mut().zip(&grey) {
                    *s = (*s).max(g);
                }
                match &mut self.layers {
                    Layers::Archive(w) => w.layer(i, &layer, g)?,
                    Layers::Files(_) => self.stage.write(&sl1::layer_file(i), &layer)?,
                    Layers::None => {}
                }
            }
            self.progress.inc(1);
        }
        Ok(())
    }

    /// Stores a layer already encoded (merge): the slice's PNG (and SVG), its Σ grey, and
    /// its archive layer.
    pub fn copy(
        &mut self,
        i: usize,
        png: &[u8],
        svg: Option<&[u8]>,
        layer: Option<&[u8]>,
        grey: u64,
    ) -> Result<(), SliceError> {
        self.stage.write(&output::slice_name(i), png)?;
        if let Some(svg) = svg {
            self.stage
                .write(&output::slice_name(i).replace(".png", ".svg"), svg)?;
        }
        self.grey[i] = grey;
        if let (Some(layer), Layers::Archive(w)) = (layer, &mut self.layers) {
            w.layer(i, layer, grey)?;
        }
        self.progress.inc(1);
        Ok(())
    }

    /// The manifest of the finished stack, from the serial step's report and the sums;
    /// refuses a stack that holds none of the part.
    pub fn manifest(&self, held: &Held) -> Result<Manifest, SliceError> {
        manifest(self.spec, held, &self.sums)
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
        let mut archive = match std::mem::replace(&mut self.layers, Layers::None) {
            Layers::Archive(w) => Some(*w),
            _ => None,
        };
        if let Some(a) = archive.as_mut() {
            a.finish(&self.grid, &self.shadow)?;
        }
        if crate::cancelled() {
            return Err(SliceError::Interrupted);
        }
        // The archive first: if the slices cannot be placed after it, it is there, complete.
        if let Some(a) = archive {
            a.place()?;
        }
        self.stage.commit()
    }
}

/// The manifest from the spec, the serial step's report and the rendered layers' sums;
/// refuses a stack that holds none of the part.
pub(crate) fn manifest(s: &Spec, held: &Held, sums: &Sums) -> Result<Manifest, SliceError> {
    let g = s.grid();
    let v = s.sample_mm3();
    let (support_report, island_report) = if s.pillars() {
        (
            supports::SupportReport {
                supports: held.supports,
                braces: s.support_plan.as_ref().map_or(0, |p| p.brace_count()),
                volume_mm3: sums.support as f64 * v,
                ..s.support_report.clone()
            },
            supports::IslandReport {
                policy: "pillar".into(),
                islands: held.islands,
                pillars: held.islands,
                pillar_volume_mm3: sums.pillar as f64 * v,
                dropped_percent: 0.0,
            },
        )
    } else {
        let dropped = if held.infill_total > 0 {
            100.0 * held.filtered as f64 / held.infill_total as f64
        } else {
            0.0
        };
        (
            s.support_report.clone(),
            supports::IslandReport {
                policy: "drop".into(),
                dropped_percent: dropped,
                ..Default::default()
            },
        )
    };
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
        model_islands_needing_supports: held.mid_air_count,
        regions_starting_in_mid_air: held.mid_air.clone(),
        islands: island_report,
        supports: support_report,
        model_volume_mm3: s.model_volume_mm3,
        sliced_volume_mm3: sums.grey as f64 / 255.0 * g.pixel_area() * s.layer_height,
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

/// Finishes the windows of the spec's order one after another, as one process does: each
/// window's raw slices from `produce`, summarised over the slice before each (the last of the
/// previous window for the first), decided, rendered and written, while `produce` makes the
/// next window (the decisions are serial; the cores they leave idle make slices). Returns
/// the serial step's report.
pub(crate) fn stream<F>(
    spec: &Spec,
    fin: &mut Finisher,
    window: usize,
    produce: F,
) -> Result<Held, SliceError>
where
    F: FnMut(&[usize]) -> Result<Vec<RawSlice>, SliceError> + Send,
{
    let mut decider = Decider::new(spec);
    let mut renderer = Renderer::new(spec);
    let mut before: Option<RawSlice> = None;
    pipelined(&spec.order(), window, produce, |raw| {
        before = finish_window(spec, &mut decider, &mut renderer, fin, before.take(), raw)?;
        Ok(())
    })?;
    Ok(decider.held())
}

/// Runs `consume` on each window of `order` (of `window` items) in turn, while `produce`
/// makes the next one: the serial work of a window overlaps the parallel making of the
/// next, and the windows are consumed in order, so the bytes do not depend on it.
pub(crate) fn pipelined<T: Send>(
    order: &[usize],
    window: usize,
    mut produce: impl FnMut(&[usize]) -> Result<T, SliceError> + Send,
    mut consume: impl FnMut(T) -> Result<(), SliceError> + Send,
) -> Result<(), SliceError> {
    let chunks: Vec<&[usize]> = order.chunks(window.max(1)).collect();
    let mut next = match chunks.first() {
        Some(c) => Some(produce(c)?),
        None => None,
    };
    for k in 0..chunks.len() {
        if crate::cancelled() {
            return Err(SliceError::Interrupted);
        }
        let this = next.take().expect("made");
        let (done, made) = rayon::join(
            || consume(this),
            || chunks.get(k + 1).map(|c| produce(c)).transpose(),
        );
        done?;
        next = made?;
    }
    Ok(())
}

/// One window of [`stream`]; returns its last raw slice (the next window's `before`).
fn finish_window(
    spec: &Spec,
    decider: &mut Decider,
    renderer: &mut Renderer,
    fin: &mut Finisher,
    before: Option<RawSlice>,
    raw: Vec<RawSlice>,
) -> Result<Option<RawSlice>, SliceError> {
    let summaries: Vec<Summary> = (0..raw.len())
        .into_par_iter()
        .map(|j| {
            let b = if j == 0 {
                before.as_ref()
            } else {
                Some(&raw[j - 1])
            };
            Summary::of(spec, &raw[j], b)
        })
        .collect();
    let decisions = raw
        .iter()
        .zip(&summaries)
        .map(|(r, s)| decider.push(r.index, s))
        .collect::<Result<Vec<_>, _>>()?;
    renderer.set_pad(decider.pad());
    let spans = decider.spans();
    let rendered: Vec<Rendered> = raw
        .par_iter()
        .zip(&decisions)
        .map(|(r, d)| renderer.render(r.index, r.printed(spec.full()), d, spans))
        .collect();
    fin.write(rendered)?;
    Ok(raw.into_iter().last())
}
