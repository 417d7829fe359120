//! Prusa SL1/SL1S archives: a zip of `config.ini` (what the printer's firmware reads),
//! `prusaslicer.ini` (the profile PrusaSlicer's importer and UVtools read back), one PNG per
//! layer named `<job>%05d.png` in the printer's own orientation, and two thumbnails. Entries
//! carry a fixed timestamp, so the archive is byte-deterministic. Slices are streamed into the
//! zip as they come (constant memory); the file appears only when complete.
//!
//! # Where the part goes (PrusaSlicer's raster transform)
//!
//! The slicer works in the printer's bed frame as PrusaSlicer has it: X along the display's
//! long side (`display_width` mm over `display_pixels_x` pixels), Y along its short side
//! (`display_height` over `display_pixels_y`), seen from above, the part centred. The layer
//! PNGs are what the firmware shows on the panel: the panel's own size, portrait. PrusaSlicer
//! (src/libslic3r/Format/SL1.cpp `SL1Archive::create_raster`, src/libslic3r/SLA/RasterBase.hpp
//! `RasterBase::Trafo`, src/libslic3r/SLA/AGGRaster.hpp `to_path`) builds them so:
//! - portrait swaps the display's width and height and its pixel counts: the PNG is
//!   `display_pixels_y` wide and `display_pixels_x` tall (1440 × 2560 for the SL1, 1620 × 2560
//!   for the SL1S — the firmware's `ExposureScreenParameters.apparent_size_px`,
//!   slafw/hardware/sl1/exposure_screen.py, refuses any other size);
//! - the trafo has `flipXY = portrait`, `mirror_x = portrait ? !display_mirror_x :
//!   display_mirror_x`, `mirror_y = !display_mirror_y` ("makes raster origin to be top left");
//! - a point (x, y) mm goes to (y, x) / pixel when flipped, then `x → W − x` if mirror_x and
//!   `y → H − y` if mirror_y (W × H: the PNG's pixels), giving (column, row) from the top left.
//!
//! For the SL1 and SL1S (portrait, `display_mirror_x = 1`, `display_mirror_y = 0`) that is
//! column = y / pixel, row = display_pixels_x − x / pixel: +y to the right, +x up, i.e. the
//! part seen from above, mirrored (the panel is seen from below). [`display_image`] applies
//! that transform to pixels; PrusaSlicer's importer (`invert_raster_trafo`, same file) undoes it.

use crate::SliceError;
use geom::mesh::Aabb;
use geom::raster::{LayerPlan, PixelGrid};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The printer an archive is for.
#[derive(
    clap::ValueEnum,
    Clone,
    Copy,
    Debug,
    Default,
    PartialEq,
    Eq,
    serde::Serialize,
    serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Printer {
    /// Original Prusa SL1: 2560 × 1440 pixels of 0.04725 mm (120.96 × 68.04 mm).
    #[default]
    Sl1,
    /// Original Prusa SL1S SPEED: 2560 × 1620 pixels of 0.05 mm (128 × 81 mm); name the
    /// archive `.sl1s`, the extension its firmware lists.
    Sl1s,
}

/// One side (below or above `area_fill`) of a material's tilt and tower settings, as
/// PrusaSlicer's `ExposureProfile` holds them (src/libslic3r/SLAPrintSteps.cpp), speeds turned
/// into the steprates of its `tower_speeds` / `tilt_speeds` tables (µsteps/s).
#[derive(Clone, Copy, Debug)]
pub struct Peel {
    pub delay_before_exposure_ms: i32,
    pub delay_after_exposure_ms: i32,
    pub tower_hop_height_nm: i32,
    pub tower_steprate: i32,
    pub use_tilt: bool,
    pub tilt_down_initial_steprate: i32,
    pub tilt_down_offset_steps: i32,
    pub tilt_down_offset_delay_ms: i32,
    pub tilt_down_finish_steprate: i32,
    pub tilt_down_cycles: i32,
    pub tilt_down_delay_ms: i32,
    pub tilt_up_initial_steprate: i32,
    pub tilt_up_offset_steps: i32,
    pub tilt_up_offset_delay_ms: i32,
    pub tilt_up_finish_steprate: i32,
    pub tilt_up_cycles: i32,
    pub tilt_up_delay_ms: i32,
}

/// A printer's profile values, each from where it is named in [`PROFILES`].
#[derive(Clone, Copy, Debug)]
pub struct Profile {
    /// `printer_model` (prusaslicer.ini) = `printerModel` (config.ini): the firmware refuses a
    /// project whose printerModel is not its own model's name (slafw/project/project.py
    /// `ProjectErrorWrongPrinterModel`; names in slafw/hardware/sl1/printer_model.py).
    pub model: &'static str,
    /// `printer_settings_id` / `printerProfile`.
    pub printer_settings_id: &'static str,
    /// `sla_print_settings_id` / `printProfile`, and `sla_material_settings_id` /
    /// `materialName`: the printer's default print and material profiles, whose values
    /// (exposure, tilt) these are.
    pub print_settings_id: &'static str,
    pub material_settings_id: &'static str,
    /// `display_width`, `display_height`, mm: along the bed's X and Y.
    pub display_mm: [f64; 2],
    /// `display_pixels_x`, `display_pixels_y`.
    pub pixels: [usize; 2],
    /// `display_mirror_x`, `display_mirror_y`.
    pub mirror: [bool; 2],
    /// `display_orientation = portrait`.
    pub portrait: bool,
    /// The firmware's pixel size, nm (`pixel_size_nm`), and the PNG size it shows
    /// (`apparent_size_px`: `size_px` × 3 subpixels for the SL1S's monochrome panel).
    pub firmware_pixel_nm: u32,
    pub firmware_png: [usize; 2],
    pub bed_shape: &'static str,
    pub max_print_height: f64,
    pub fast_tilt_time: f64,
    pub slow_tilt_time: f64,
    pub high_viscosity_tilt_time: f64,
    /// Percent of the display's area above which a layer gets the slow (above) tilt.
    pub area_fill: f64,
    pub exposure_time: f64,
    pub initial_exposure_time: f64,
    /// `faded_layers` / `numFade` (PrusaSlicer's range 3–20, the firmware's 2–200).
    pub faded_layers: usize,
    /// `tilt_*`, `tower_*`, `delay_*` below and above `area_fill` (index 0 and 1).
    pub below: Peel,
    pub above: Peel,
}

/// The printers' profile values. Sources (PrusaSlicer at 69c8e56, 2025-11; the SLA firmware
/// as published in Jajasek/sla-fw at e8ac8dc, 2024-05):
/// - printer: resources/profiles/PrusaResearchSLA.ini `[printer:Original Prusa SL1]` and
///   `[printer:Original Prusa SL1S SPEED]`; keys a section leaves out take PrusaSlicer's
///   defaults (src/libslic3r/PrintConfig.cpp: `display_mirror_x` true, `display_mirror_y`
///   false, `fast_tilt_time` 5, `slow_tilt_time` 8, `high_viscosity_tilt_time` 10,
///   `faded_layers` 10);
/// - print: `[sla_print:0.05 Normal]`, `[sla_print:0.05 Normal @SL1S]` (names only);
/// - material: `[sla_material:Prusament Resin Tough Prusa Orange @0.05]` (inherits `*common
///   0.05*; *sl1_fast*`) and `[... @0.05 SL1S]` (inherits `*0.05_sl1s*; *sl1s_fast*`): the
///   printers' `default_sla_material_profile`s — exposure, `area_fill`, tilt and tower;
/// - firmware: slafw/hardware/sl1/exposure_screen.py `SL1ExposureScreen`,
///   `SL1SExposureScreen` (`size_px`, `pixel_size_nm`, `monochromatic`).
pub const PROFILES: [Profile; 2] = [
    Profile {
        model: "SL1",
        printer_settings_id: "Original Prusa SL1",
        print_settings_id: "0.05 Normal",
        material_settings_id: "Prusament Resin Tough Prusa Orange @0.05",
        display_mm: [120.96, 68.04],
        pixels: [2560, 1440],
        mirror: [true, false],
        portrait: true,
        firmware_pixel_nm: 47250,
        firmware_png: [1440, 2560],
        bed_shape: "1.48x1.02,119.48x1.02,119.48x67.02,1.48x67.02",
        max_print_height: 150.0,
        fast_tilt_time: 5.0,
        slow_tilt_time: 8.0,
        high_viscosity_tilt_time: 10.0,
        area_fill: 35.0,
        exposure_time: 6.0,
        initial_exposure_time: 35.0,
        faded_layers: 10,
        // *sl1_fast*: tower_speed layer22 (17600), tilt_down_initial_speed layer400,
        // tilt_down_finish_speed layer1750,layer1500, tilt_up_initial_speed move5120,
        // tilt_up_offset_steps 400, tilt_up_finish_speed layer400, cycles 1, delays 0 but
        // delay_before_exposure = 0,1 s.
        below: Peel {
            delay_before_exposure_ms: 0,
            delay_after_exposure_ms: 0,
            tower_hop_height_nm: 0,
            tower_steprate: 17600,
            use_tilt: true,
            tilt_down_initial_steprate: 400,
            tilt_down_offset_steps: 0,
            tilt_down_offset_delay_ms: 0,
            tilt_down_finish_steprate: 1750,
            tilt_down_cycles: 1,
            tilt_down_delay_ms: 0,
            tilt_up_initial_steprate: 5120,
            tilt_up_offset_steps: 400,
            tilt_up_offset_delay_ms: 0,
            tilt_up_finish_steprate: 400,
            tilt_up_cycles: 1,
            tilt_up_delay_ms: 0,
        },
        above: Peel {
            delay_before_exposure_ms: 1000,
            delay_after_exposure_ms: 0,
            tower_hop_height_nm: 0,
            tower_steprate: 17600,
            use_tilt: true,
            tilt_down_initial_steprate: 400,
            tilt_down_offset_steps: 0,
            tilt_down_offset_delay_ms: 0,
            tilt_down_finish_steprate: 1500,
            tilt_down_cycles: 1,
            tilt_down_delay_ms: 0,
            tilt_up_initial_steprate: 5120,
            tilt_up_offset_steps: 400,
            tilt_up_offset_delay_ms: 0,
            tilt_up_finish_steprate: 400,
            tilt_up_cycles: 1,
            tilt_up_delay_ms: 0,
        },
    },
    Profile {
        model: "SL1S",
        printer_settings_id: "Original Prusa SL1S SPEED",
        print_settings_id: "0.05 Normal @SL1S",
        material_settings_id: "Prusament Resin Tough Prusa Orange @0.05 SL1S",
        display_mm: [128.0, 81.0],
        pixels: [2560, 1620],
        mirror: [true, false],
        portrait: true,
        firmware_pixel_nm: 50000,
        firmware_png: [1620, 2560],
        bed_shape: "0.5x0.5,127.5x0.5,127.5x80.5,0.5x80.5",
        max_print_height: 150.0,
        fast_tilt_time: 2.5,
        slow_tilt_time: 5.0,
        high_viscosity_tilt_time: 10.0,
        area_fill: 35.0,
        exposure_time: 2.0,
        initial_exposure_time: 25.0,
        faded_layers: 10,
        // *sl1s_fast*: tower_speed layer22, tilt_down_initial_speed layer1750,
        // tilt_down_finish_speed move8000,layer1750, tilt_up_initial_speed move8000,
        // tilt_up_offset_steps 600, tilt_up_finish_speed layer1750, cycles 1,
        // delay_before_exposure = 0,1 s.
        below: Peel {
            delay_before_exposure_ms: 0,
            delay_after_exposure_ms: 0,
            tower_hop_height_nm: 0,
            tower_steprate: 17600,
            use_tilt: true,
            tilt_down_initial_steprate: 1750,
            tilt_down_offset_steps: 0,
            tilt_down_offset_delay_ms: 0,
            tilt_down_finish_steprate: 8000,
            tilt_down_cycles: 1,
            tilt_down_delay_ms: 0,
            tilt_up_initial_steprate: 8000,
            tilt_up_offset_steps: 600,
            tilt_up_offset_delay_ms: 0,
            tilt_up_finish_steprate: 1750,
            tilt_up_cycles: 1,
            tilt_up_delay_ms: 0,
        },
        above: Peel {
            delay_before_exposure_ms: 1000,
            delay_after_exposure_ms: 0,
            tower_hop_height_nm: 0,
            tower_steprate: 17600,
            use_tilt: true,
            tilt_down_initial_steprate: 1750,
            tilt_down_offset_steps: 0,
            tilt_down_offset_delay_ms: 0,
            tilt_down_finish_steprate: 1750,
            tilt_down_cycles: 1,
            tilt_down_delay_ms: 0,
            tilt_up_initial_steprate: 8000,
            tilt_up_offset_steps: 600,
            tilt_up_offset_delay_ms: 0,
            tilt_up_finish_steprate: 1750,
            tilt_up_cycles: 1,
            tilt_up_delay_ms: 0,
        },
    },
];

impl Printer {
    /// The printer's profile: its screen, its plate and the archive's settings.
    pub fn profile(self) -> &'static Profile {
        match self {
            Printer::Sl1 => &PROFILES[0],
            Printer::Sl1s => &PROFILES[1],
        }
    }
}

impl Profile {
    /// The pixel, mm (square on both printers: display_width / display_pixels_x).
    pub fn pixel(&self) -> f64 {
        self.display_mm[0] / self.pixels[0] as f64
    }

    /// The PNG's size (width, height) in pixels: portrait swaps the display's.
    pub fn png_size(&self) -> [usize; 2] {
        if self.portrait {
            [self.pixels[1], self.pixels[0]]
        } else {
            self.pixels
        }
    }

    /// The archive's exposure time of layer i, s: PrusaSlicer's estimate
    /// (`merge_slices_and_eval_stats`, SLAPrintSteps.cpp) fades from the initial exposure by
    /// (initial − exposure) / (faded_layers + 1) a layer. (The firmware's own schedule,
    /// slafw/project/project.py `_fill_layers_times`, reaches `expTime` at layer numFade − 1.)
    pub fn exposure_s(&self, i: usize) -> f64 {
        let delta =
            (self.initial_exposure_time - self.exposure_time) / (self.faded_layers as f64 + 1.0);
        self.exposure_time
            .max(self.initial_exposure_time - i as f64 * delta)
    }
}

/// The printer's build volume, mm: the display along X and Y (X its long side, as
/// PrusaSlicer's bed), and the given height.
pub fn bed(printer: Printer, height: f64) -> [f64; 3] {
    let p = printer.profile();
    [p.display_mm[0], p.display_mm[1], height]
}

/// The display's pixel grid in the bed frame (X along the long side) with the part centred.
pub fn grid(printer: Printer, b: Aabb, supersample: usize) -> PixelGrid {
    let p = printer.profile();
    let c = b.center().as_dvec3();
    let half = geom::glam::DVec2::new(p.pixels[0] as f64, p.pixels[1] as f64) * (0.5 * p.pixel());
    PixelGrid {
        origin: geom::glam::DVec2::new(c.x, c.y) - half,
        pixel: p.pixel(),
        width: p.pixels[0],
        height: p.pixels[1],
        supersample: supersample.max(1),
    }
}

/// The layer image as the display shows it: the slicer's grey image (`pixels[0]` wide,
/// `pixels[1]` tall, row 0 = largest y) put through PrusaSlicer's raster trafo (see the
/// module's notes), `png_size()` wide and tall.
pub fn display_image(p: &Profile, grey: &[u8]) -> Vec<u8> {
    let [ws, hs] = p.pixels;
    let [w, h] = p.png_size();
    // RasterBase::Trafo: portrait flips x and y, which "implicitly does an X mirror".
    let flip = p.portrait;
    let mirror_x = if p.portrait {
        !p.mirror[0]
    } else {
        p.mirror[0]
    };
    let mirror_y = !p.mirror[1];
    let mut out = vec![0u8; w * h];
    // The source of display pixel (col, row): undo the mirrors, then the flip, to get the
    // bed pixel (i along x, j along y); the slicer's row is hs − 1 − j.
    let src = |col: usize, row: usize| {
        let a = if mirror_x { w - 1 - col } else { col };
        let b = if mirror_y { h - 1 - row } else { row };
        let (i, j) = if flip { (b, a) } else { (a, b) };
        (hs - 1 - j) * ws + i
    };
    // In tiles, so that the transposition reads memory it has near at hand.
    const T: usize = 64;
    for r0 in (0..h).step_by(T) {
        for c0 in (0..w).step_by(T) {
            for row in r0..(r0 + T).min(h) {
                let line = &mut out[row * w..(row + 1) * w];
                for col in c0..(c0 + T).min(w) {
                    line[col] = grey[src(col, row)];
                }
            }
        }
    }
    out
}

/// PrusaSlicer's `count_move_time` (SLAPrintSteps.cpp, a port of the firmware's
/// `_count_move_time`, slafw/hardware/hardware.py), ms; its int/double arithmetic kept.
fn count_move_time(tower: bool, length: i32, steprate: i32) -> i32 {
    if length < 0 || steprate < 0 {
        return 0;
    }
    let delay = 0.121;
    let l = length;
    let steps = if tower {
        (l as f64 / (steprate as f64 * delay) + ((steprate + l) / 20000) as f64) as i32
    } else {
        (l as f64 / (steprate as f64 * delay) + 0.1) as i32
    };
    ((steps + 1) as f64 * (delay * 1000.0)) as i32
}

/// PrusaSlicer's `layer_peel_move_time` (SLAPrintSteps.cpp), ms: tilt down and up, tower
/// move, with its firmware constants (tiltHeight 4959 µsteps, 250000 nm a tower µstep).
fn layer_peel_move_time(layer_height_nm: i32, p: &Peel) -> i32 {
    const TILT_HEIGHT: i32 = 4959;
    let to_usteps = |nm: i32| nm / 250_000;
    let (change, sleep) = (20, 2);
    let mut tilt = 0;
    if p.use_tilt {
        tilt += change;
        tilt += count_move_time(
            false,
            p.tilt_down_offset_steps,
            p.tilt_down_initial_steprate,
        );
        tilt += p.tilt_down_offset_delay_ms + sleep;
        tilt += change;
        tilt += p.tilt_down_cycles
            * count_move_time(
                false,
                (TILT_HEIGHT - p.tilt_down_offset_steps) / p.tilt_down_cycles,
                p.tilt_down_finish_steprate,
            );
        tilt += p.tilt_down_cycles * (p.tilt_down_delay_ms + sleep);
        tilt += change;
        tilt += count_move_time(
            false,
            TILT_HEIGHT - p.tilt_up_offset_steps,
            p.tilt_up_initial_steprate,
        );
        tilt += p.tilt_up_offset_delay_ms + sleep;
        tilt += change;
        tilt += p.tilt_up_cycles
            * count_move_time(
                false,
                p.tilt_up_offset_steps / p.tilt_up_cycles,
                p.tilt_up_finish_steprate,
            );
        tilt += p.tilt_up_cycles * (p.tilt_up_delay_ms + sleep);
    }
    let mut tower = 0;
    if p.tower_hop_height_nm > 0 {
        tower += count_move_time(
            true,
            to_usteps(p.tower_hop_height_nm + layer_height_nm),
            p.tower_steprate,
        );
        tower += count_move_time(true, to_usteps(p.tower_hop_height_nm), p.tower_steprate);
    } else {
        tower += count_move_time(true, to_usteps(layer_height_nm), p.tower_steprate);
    }
    tower += change;
    tilt + tower
}

/// What the archive says of the print, computed from each layer's exposed area.
#[derive(Clone, Debug, PartialEq)]
pub struct Stats {
    /// Layers whose area exceeds `area_fill` % of the display's (slow tilt).
    pub slow: usize,
    pub fast: usize,
    /// Σ area × layer height, ml.
    pub used_ml: f64,
    /// PrusaSlicer's print time estimate, s.
    pub print_time_s: f64,
}

impl Profile {
    /// The statistics of layers with these exposed areas (mm²).
    ///
    /// - numSlow / numFast: a layer is slow when its area exceeds `area_fill` % of the
    ///   display's (display_width × display_height), the rule of PrusaSlicer's generic branch
    ///   (`layer_area <= display_area * area_fill` is fast) and of the firmware
    ///   (`Project.analyze`, and per layer in slafw/exposure/exposure.py: white pixels /
    ///   pixels_per_percent > area_fill). PrusaSlicer's branch for Prusa printers also counts
    ///   the first faded_layers + 3 layers fast, which the firmware instead forces slow
    ///   (`first_slow_layers`); it is left out of the counts.
    /// - printTime: PrusaSlicer's estimate for Prusa printers (SLAPrintSteps.cpp
    ///   `merge_slices_and_eval_stats`): for each layer, the peel move of the below or above
    ///   profile (below for the first faded_layers + 3 layers and small layers), its delays,
    ///   124 ms, all in whole ms, plus [`Profile::exposure_s`].
    /// - usedMaterial: Σ area × layer height / 1000, ml (PrusaSlicer's objects_used_material).
    pub fn stats(&self, areas: &[f64], layer_height: f64) -> Stats {
        let display_area = self.display_mm[0] * self.display_mm[1];
        let limit = display_area * self.area_fill / 100.0;
        let slow = areas.iter().filter(|&&a| a > limit).count();
        let first_slow_layers = self.faded_layers + 3;
        let l_height_nm = (1_000_000.0 * layer_height) as i32;
        let print_time_s = areas
            .iter()
            .enumerate()
            .map(|(i, &a)| {
                let p = if i < first_slow_layers || a <= limit {
                    &self.below
                } else {
                    &self.above
                };
                let ms = layer_peel_move_time(l_height_nm, p)
                    + p.delay_before_exposure_ms
                    + p.delay_after_exposure_ms
                    + 124;
                ms as f64 * 0.001 + self.exposure_s(i)
            })
            .sum();
        Stats {
            slow,
            fast: areas.len() - slow,
            used_ml: areas.iter().sum::<f64>() * layer_height / 1000.0,
            print_time_s,
        }
    }
}

pub struct Writer {
    /// The layers as they come (top down when supports are built): copied into the archive
    /// in layer order by [`Writer::finish`], without recompressing.
    zip: Option<zip::ZipWriter<std::io::BufWriter<std::fs::File>>>,
    layers_tmp: PathBuf,
    tmp: PathBuf,
    path: PathBuf,
    job: String,
    profile: &'static Profile,
    layer_height: f64,
    /// Each layer's exposed area, mm² (Σ grey / 255 × pixel area).
    areas: Vec<f64>,
    done: bool,
}

fn options() -> zip::write::SimpleFileOptions {
    zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default())
}

/// Layers are PNGs, compressed already: stored as they are (the firmware's and UVtools' zip
/// readers take either method), so a merge copies shards' layers without recompressing.
fn stored() -> zip::write::SimpleFileOptions {
    options().compression_method(zip::CompressionMethod::Stored)
}

/// Layer i's PNG in the display's orientation, from its grey image on the slicer's grid
/// ([`grid`]).
pub fn layer_png(p: &Profile, grey: &[u8]) -> Vec<u8> {
    let [w, h] = p.png_size();
    crate::output::png(&display_image(p, grey), w, h)
}

/// The file a finishing shard keeps layer i's archive PNG in.
pub fn layer_file(i: usize) -> String {
    format!("sl1_{i:05}.png")
}

impl Writer {
    pub fn new(
        path: &Path,
        job: &str,
        plan: &LayerPlan,
        printer: Printer,
    ) -> Result<Writer, SliceError> {
        // Beside the archive, named by process: two runs never share them.
        let pid = std::process::id();
        let ext = path
            .extension()
            .map_or("sl1".into(), |e| e.to_string_lossy().into_owned());
        if let Some(stem) = path.file_stem() {
            let stem = stem.to_string_lossy();
            crate::output::remove_stale(
                path,
                &[format!("{stem}.{ext}."), format!("{stem}.{ext}.layers.")],
            );
        }
        let tmp = path.with_extension(format!("{ext}.partial-{pid}"));
        let layers_tmp = path.with_extension(format!("{ext}.layers.partial-{pid}"));
        let err = |e: std::io::Error| SliceError::Output {
            path: layers_tmp.clone(),
            reason: e.to_string(),
        };
        let file = std::fs::File::create(&layers_tmp).map_err(err)?;
        crate::output::stage_path(&layers_tmp);
        crate::output::stage_path(&tmp);
        let profile = printer.profile();
        Ok(Writer {
            zip: Some(zip::ZipWriter::new(std::io::BufWriter::new(file))),
            layers_tmp: layers_tmp.clone(),
            tmp: tmp.clone(),
            path: path.to_path_buf(),
            job: {
                let j: String = job
                    .chars()
                    .filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
                    .collect();
                if j.is_empty() { "model".into() } else { j }
            },
            profile,
            layer_height: plan.layer_height,
            areas: vec![0.0; plan.count],
            done: false,
        })
    }

    fn err(&self, e: impl std::fmt::Display) -> SliceError {
        SliceError::Output {
            path: self.tmp.clone(),
            reason: e.to_string(),
        }
    }

    pub fn profile(&self) -> &'static Profile {
        self.profile
    }

    /// The archive, from the ini files, the layers in order and the thumbnails.
    fn assemble(&self, head: &[(&str, String)], tail: &[(String, Vec<u8>)]) -> Result<(), String> {
        let layers = std::fs::File::open(&self.layers_tmp).map_err(|e| e.to_string())?;
        let mut layers =
            zip::ZipArchive::new(std::io::BufReader::new(layers)).map_err(|e| e.to_string())?;
        let file = std::fs::File::create(&self.tmp).map_err(|e| e.to_string())?;
        let mut out = zip::ZipWriter::new(std::io::BufWriter::new(file));
        for (name, text) in head {
            out.start_file(*name, options())
                .map_err(|e| e.to_string())?;
            out.write_all(text.as_bytes()).map_err(|e| e.to_string())?;
        }
        for i in 0..self.areas.len() {
            let name = format!("{}{i:05}.png", self.job);
            let f = layers
                .by_name(&name)
                .map_err(|e| format!("layer {name}: {e}"))?;
            out.raw_copy_file(f).map_err(|e| e.to_string())?;
        }
        for (name, bytes) in tail {
            out.start_file(name.as_str(), options())
                .map_err(|e| e.to_string())?;
            out.write_all(bytes).map_err(|e| e.to_string())?;
        }
        let mut f = out.finish().map_err(|e| e.to_string())?;
        f.flush().map_err(|e| e.to_string())
    }

    /// Layer i (in any order): its PNG ([`layer_png`]) and its Σ grey, for its area.
    pub fn layer(&mut self, i: usize, png: &[u8], grey_sum: u64) -> Result<(), SliceError> {
        let p = self.profile;
        if i >= self.areas.len() {
            return Err(self.err(format!("layer {i}: the stack has {}", self.areas.len())));
        }
        self.areas[i] = grey_sum as f64 / 255.0 * p.pixel() * p.pixel();
        let name = format!("{}{i:05}.png", self.job);
        let zip = self.zip.as_mut().expect("an open archive");
        let r = zip.start_file(name, stored()).map_err(|e| e.to_string());
        let r = r.and_then(|_| zip.write_all(png).map_err(|e| e.to_string()));
        r.map_err(|e| self.err(e))
    }

    /// Writes the ini files and thumbnails and closes the zip, still under its temporary
    /// name; [`Writer::place`] then moves it into place.
    /// `shadow`: the most any slice exposes at each pixel of the grid (for the thumbnails).
    pub fn finish(&mut self, grid: &PixelGrid, shadow: &[u8]) -> Result<(), SliceError> {
        let p = self.profile;
        let s = p.stats(&self.areas, self.layer_height);
        let lh = format!("{}", self.layer_height);
        // config.ini: the keys PrusaSlicer writes (Format/SL1.cpp `fill_iniconf`, and
        // jobDir), which the firmware reads (slafw/configs/project.py `ProjectConfig`), and
        // the firmware's layerHeightFirst (default 0.05 mm there): the first layer is as
        // thick as the others here. Sorted, as PrusaSlicer's std::map writes them.
        let config = [
            ("action", "print".to_string()),
            ("expTime", format!("{}", p.exposure_time)),
            ("expTimeFirst", format!("{}", p.initial_exposure_time)),
            ("expUserProfile", "0".into()),
            ("fileCreationTimestamp", "1980-01-01 at 00:00:00 UTC".into()),
            ("hollow", "0".into()),
            ("jobDir", self.job.clone()),
            ("layerHeight", lh.clone()),
            ("layerHeightFirst", lh.clone()),
            ("materialName", p.material_settings_id.into()),
            ("numFade", p.faded_layers.to_string()),
            ("numFast", s.fast.to_string()),
            ("numSlow", s.slow.to_string()),
            ("printProfile", p.print_settings_id.into()),
            ("printTime", format!("{:.6}", s.print_time_s)),
            ("printerModel", p.model.into()),
            ("printerProfile", p.printer_settings_id.into()),
            ("printerVariant", "default".into()),
            (
                "prusaSlicerVersion",
                format!("Trabecula {}", env!("CARGO_PKG_VERSION")),
            ),
            ("usedMaterial", format!("{:.6}", s.used_ml)),
        ];
        let b = |v: bool| if v { "1" } else { "0" }.to_string();
        // prusaslicer.ini: the profile (Format/SL1.cpp `fill_slicerconf` writes the whole
        // config; these are the keys its importer needs — SL1.cpp `get_raster_params`,
        // SLAArchiveReader.cpp `get_slice_params` (layer_height, initial_layer_height) — and
        // those UVtools reads, UVtools.Core/FileFormats/SL1File.cs), no correction applied.
        let slicer = [
            ("absolute_correction", "0".to_string()),
            ("area_fill", format!("{}", p.area_fill)),
            ("bed_shape", p.bed_shape.into()),
            ("display_height", format!("{}", p.display_mm[1])),
            ("display_mirror_x", b(p.mirror[0])),
            ("display_mirror_y", b(p.mirror[1])),
            (
                "display_orientation",
                if p.portrait { "portrait" } else { "landscape" }.into(),
            ),
            ("display_pixels_x", p.pixels[0].to_string()),
            ("display_pixels_y", p.pixels[1].to_string()),
            ("display_width", format!("{}", p.display_mm[0])),
            ("elefant_foot_compensation", "0".into()),
            ("exposure_time", format!("{}", p.exposure_time)),
            ("faded_layers", p.faded_layers.to_string()),
            ("fast_tilt_time", format!("{}", p.fast_tilt_time)),
            ("gamma_correction", "1".into()),
            (
                "high_viscosity_tilt_time",
                format!("{}", p.high_viscosity_tilt_time),
            ),
            ("hollowing_enable", "0".into()),
            (
                "initial_exposure_time",
                format!("{}", p.initial_exposure_time),
            ),
            ("initial_layer_height", lh.clone()),
            ("layer_height", lh),
            ("material_correction", "1,1,1".into()),
            ("material_print_speed", "fast".into()),
            ("max_print_height", format!("{}", p.max_print_height)),
            ("pad_enable", "0".into()),
            ("printer_correction", "1,1,1".into()),
            ("printer_model", p.model.into()),
            ("printer_settings_id", p.printer_settings_id.into()),
            ("printer_technology", "SLA".into()),
            ("printer_variant", "default".into()),
            ("relative_correction", "1,1".into()),
            ("sla_material_settings_id", p.material_settings_id.into()),
            ("sla_print_settings_id", p.print_settings_id.into()),
            ("slow_tilt_time", format!("{}", p.slow_tilt_time)),
            ("supports_enable", "0".into()),
            ("thumbnails", "400x400,800x480".into()),
        ];
        let ini = |kv: &[(&str, String)]| {
            kv.iter()
                .map(|(k, v)| format!("{k} = {v}\n"))
                .collect::<String>()
        };
        let thumbnails: Vec<(String, Vec<u8>)> = [(400, 400), (800, 480)]
            .iter()
            .map(|&(w, h)| {
                (
                    format!("thumbnail/thumbnail{w}x{h}.png"),
                    thumbnail(grid, shadow, w, h),
                )
            })
            .collect();
        let zip = self.zip.take().expect("an open archive");
        let mut file = zip.finish().map_err(|e| self.err(e))?;
        file.flush().map_err(|e| self.err(e))?;
        drop(file);
        let head = [
            ("config.ini", ini(&config)),
            ("prusaslicer.ini", ini(&slicer)),
        ];
        self.assemble(&head, &thumbnails).map_err(|e| self.err(e))?;
        let _ = std::fs::remove_file(&self.layers_tmp);
        Ok(())
    }

    /// Renames the finished archive to its own name.
    pub fn place(mut self) -> Result<(), SliceError> {
        std::fs::rename(&self.tmp, &self.path).map_err(|e| self.err(e))?;
        self.done = true;
        crate::output::unstage_path(&self.tmp);
        crate::output::unstage_path(&self.layers_tmp);
        Ok(())
    }
}

/// The part's shadow seen from above fitted into w × h, RGBA, orange on dark grey.
fn thumbnail(grid: &PixelGrid, shadow: &[u8], w: usize, h: usize) -> Vec<u8> {
    let scale = (grid.width as f64 / w as f64).max(grid.height as f64 / h as f64);
    let mut rgba = vec![0u8; w * h * 4];
    for y in 0..h {
        for x in 0..w {
            let (sx, sy) = (
                ((x as f64 + 0.5) * scale - 0.5 * (w as f64 * scale - grid.width as f64)) as isize,
                ((y as f64 + 0.5) * scale - 0.5 * (h as f64 * scale - grid.height as f64)) as isize,
            );
            let g = if sx >= 0
                && sy >= 0
                && (sx as usize) < grid.width
                && (sy as usize) < grid.height
            {
                shadow[sy as usize * grid.width + sx as usize] as u32
            } else {
                0
            };
            let px = &mut rgba[(y * w + x) * 4..][..4];
            let mix = |a: u32, b: u32| ((a * (255 - g) + b * g) / 255) as u8;
            px.copy_from_slice(&[mix(40, 250), mix(40, 120), mix(40, 30), 255]);
        }
    }
    let mut out = Vec::new();
    use image::ImageEncoder;
    image::codecs::png::PngEncoder::new(&mut out)
        .write_image(&rgba, w as u32, h as u32, image::ExtendedColorType::Rgba8)
        .expect("in-memory PNG encoding");
    out
}

impl Drop for Writer {
    fn drop(&mut self) {
        if !self.done {
            // Nothing half-written is left behind (the zip closed first, for Windows).
            drop(self.zip.take());
            let _ = std::fs::remove_file(&self.tmp);
            let _ = std::fs::remove_file(&self.layers_tmp);
            crate::output::unstage_path(&self.tmp);
            crate::output::unstage_path(&self.layers_tmp);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The firmware's pixel and panel, and PrusaSlicer's display, agree.
    #[test]
    fn the_table_agrees_with_the_firmware() {
        for p in &PROFILES {
            assert!((p.pixel() * 1e6 - p.firmware_pixel_nm as f64).abs() < 1e-6);
            assert!((p.display_mm[1] / p.pixels[1] as f64 - p.pixel()).abs() < 1e-12);
            assert_eq!(p.png_size(), p.firmware_png);
            assert!((3..=20).contains(&p.faded_layers));
        }
    }

    /// Peel times worked by hand from PrusaSlicer's formulas (see tests/sl1.rs).
    #[test]
    fn peel_times_are_prusaslicers() {
        let t = |p: &Peel| layer_peel_move_time(50_000, p) + p.delay_before_exposure_ms + 124;
        assert_eq!(t(&PROFILES[0].below), 5435);
        assert_eq!(t(&PROFILES[0].above), 6919);
        assert_eq!(t(&PROFILES[1].below), 2168);
        assert_eq!(t(&PROFILES[1].above), 5346);
    }

    /// A model point goes where PrusaSlicer's trafo puts it: SL1 column = y / pixel,
    /// row = 2560 − x / pixel.
    #[test]
    fn the_display_image_is_prusaslicers_raster() {
        let p = &PROFILES[0];
        let [ws, hs] = p.pixels;
        let mut grey = vec![0u8; ws * hs];
        // Bed pixel i = 10 (x), j = 3 (y): slicer row hs − 1 − 3.
        grey[(hs - 1 - 3) * ws + 10] = 255;
        let img = display_image(p, &grey);
        let [w, _] = p.png_size();
        let at = img.iter().position(|&g| g == 255).unwrap();
        assert_eq!((at % w, at / w), (3, 2559 - 10));
    }
}
