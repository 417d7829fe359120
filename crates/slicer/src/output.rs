//! Files out: PNG slices, the manifest, and a staging directory that becomes the output only
//! when everything in it is complete.

use crate::SliceError;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// `manifest.json`: everything needed to place the slices in space. Byte-deterministic
/// (timings go to `run.json`).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct Manifest {
    /// The model file.
    pub model: String,
    /// The infill's name (`--infill`).
    pub infill: String,
    /// A pixel's side, mm.
    pub pixel_size_mm: f64,
    /// A layer's height, mm.
    pub layer_height_mm: f64,
    /// x and y of the image's lower-left corner, and the plate's z (the model's lowest
    /// point less the supports' lift).
    pub origin_mm: [f64; 3],
    /// Image width, pixels.
    pub width_px: usize,
    /// Image height, pixels.
    pub height_px: usize,
    /// Samples per pixel along each axis (a pixel's grey is its covered share).
    pub supersample: usize,
    /// Slices in the stack.
    pub slices: usize,
    /// The slices' file names (a pattern).
    pub slice_files: String,
    /// The infill's parameters (null for solid).
    pub infill_params: serde_json::Value,
    /// Share of the infill's coverage removed as unsupported islands (Table 1 of the foam
    /// paper: "% filtered"; 0 with `--islands pillar`).
    pub filtered_percent: f64,
    /// Regions of the part that start in mid-air with nothing holding them (with
    /// `--supports none`): they need supports.
    pub model_islands_needing_supports: usize,
    /// The first of those regions (at most 20): where each starts.
    pub regions_starting_in_mid_air: Vec<crate::MidAir>,
    /// Islands of the infill inside the part, and the pillars that hold them.
    pub islands: crate::IslandReport,
    /// The SLA supports built into the stack.
    pub supports: crate::SupportReport,
    /// The model's enclosed volume, mm³.
    pub model_volume_mm3: f64,
    /// Σ grey/255 · pixel area · layer height over all slices.
    pub sliced_volume_mm3: f64,
}

/// `run.json`: how a run went (timings and the machine; not byte-deterministic, so apart
/// from the manifest).
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct RunStats {
    /// Reading and checking the model, s.
    pub load_s: f64,
    /// Slicing and writing, s.
    pub slice_s: f64,
    /// The whole run, s.
    pub total_s: f64,
    /// Output pixels per second of slicing.
    pub pixels_per_s: f64,
    /// Slices per second of slicing.
    pub slices_per_s: f64,
    /// Worker threads.
    pub threads: usize,
    /// The GPU's name, when the infill ran on one.
    pub gpu: Option<String>,
    /// Peak resident memory, MB.
    pub peak_rss_mb: f64,
    /// Shards assembled (`slicer merge`), or 0.
    pub shards: usize,
}

impl Manifest {
    /// The manifest as written: pretty JSON with a final newline.
    pub fn to_json(&self) -> String {
        serde_json::to_string_pretty(self).unwrap() + "\n"
    }
}

pub fn slice_name(i: usize) -> String {
    format!("slice_{i:05}.png")
}

/// Slice i's contours (50 % grey) as SVG polylines in model millimetres: x and y as the
/// manifest places them (y up; a flip in the SVG's own transform shows them upright), to the
/// precision of a sample.
pub fn svg(grey: &[u8], grid: &geom::raster::PixelGrid) -> String {
    let (width, height, pixel) = (grid.width, grid.height, grid.pixel);
    let digits = (-(pixel / grid.supersample as f64).log10()).ceil().max(0.0) as usize + 1;
    let num = |v: f64| {
        let s = format!("{v:.digits$}");
        let s = if s.contains('.') {
            s.trim_end_matches('0').trim_end_matches('.')
        } else {
            &s
        };
        if s == "-0" {
            "0".to_string()
        } else {
            s.to_string()
        }
    };
    let (x0, y0) = (grid.origin.x, grid.origin.y);
    let (w, h) = (width as f64 * pixel, height as f64 * pixel);
    let mut s = format!(
        "<svg xmlns=\"http://www.w3.org/2000/svg\" width=\"{}mm\" height=\"{}mm\" viewBox=\"{} {} {} {}\">\n<g transform=\"scale(1,-1)\">\n<path fill-rule=\"nonzero\" fill=\"black\" stroke=\"none\" d=\"",
        num(w),
        num(h),
        num(x0),
        num(-(y0 + h)),
        num(w),
        num(h)
    );
    for line in geom::raster::contours(grey, width, height, 127.5) {
        for (k, p) in line.iter().enumerate() {
            let c = if k == 0 { 'M' } else { 'L' };
            // Contour y runs down the PNG's rows; the model's y runs up.
            let (x, y) = (x0 + p.x * pixel, y0 + (height as f64 - p.y) * pixel);
            s += &format!("{c}{} {} ", num(x), num(y));
        }
        s += "Z ";
    }
    s += "\"/>\n</g>\n</svg>\n";
    s
}

/// Staged outputs not yet in place (`.partial` directories and files): what an interrupted
/// run must remove ([`remove_partials`]).
static PARTIAL: std::sync::Mutex<Vec<PathBuf>> = std::sync::Mutex::new(Vec::new());

/// Registers a staged path until it is committed or dropped.
pub(crate) fn stage_path(p: &Path) {
    if let Ok(mut v) = PARTIAL.lock() {
        v.push(p.to_path_buf());
    }
}

/// The staged path is in place or gone.
pub(crate) fn unstage_path(p: &Path) {
    if let Ok(mut v) = PARTIAL.lock() {
        v.retain(|q| q != p);
    }
}

/// Removes every staged output of the runs in progress (for a SIGINT/SIGTERM handler:
/// `slicer` calls it before exiting; a library user's own handler may too).
pub fn remove_partials() {
    let paths = match PARTIAL.lock() {
        Ok(v) => v.clone(),
        Err(e) => e.into_inner().clone(),
    };
    for p in paths {
        // Slices may still be landing in a directory while it goes: try a few times.
        for _ in 0..20 {
            let gone = if p.is_dir() {
                std::fs::remove_dir_all(&p).is_ok() || !p.exists()
            } else {
                std::fs::remove_file(&p).is_ok() || !p.exists()
            };
            if gone {
                break;
            }
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
    }
}

/// Whether process `pid` runs (None where this system cannot say: no `/proc`).
fn alive(pid: u32) -> Option<bool> {
    let proc = Path::new("/proc");
    proc.join("self")
        .exists()
        .then(|| proc.join(pid.to_string()).exists())
}

/// How long staging must have been left untouched before a run may take it for a killed
/// run's: a live run writes into its staging every window, and a run on another machine
/// sharing the folder (whose process this one cannot see) is live by this test too.
const STALE_AFTER: std::time::Duration = std::time::Duration::from_secs(60);

/// Removes what earlier runs staged beside `target` and could not remove themselves (a
/// SIGKILL, a power cut): the entries named `{prefix}partial-PID` (or `….old`, a commit's
/// backup of the previous output) for a prefix of `prefixes`, whose process no longer runs
/// here and which nothing has touched for [`STALE_AFTER`], saying so on stderr. A backup
/// whose target is gone (the run was killed between a commit's two renames) is put back, not
/// removed. An entry whose process runs, or where that cannot be told, is left alone.
pub(crate) fn remove_stale(target: &Path, prefixes: &[String]) {
    let parent = match target.parent() {
        Some(p) if !p.as_os_str().is_empty() => p,
        _ => Path::new("."),
    };
    let Ok(entries) = std::fs::read_dir(parent) else {
        return;
    };
    let mut stale: Vec<(PathBuf, u32, bool)> = Vec::new();
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        let found = prefixes.iter().find_map(|pre| {
            let rest = name.strip_prefix(pre.as_str())?.strip_prefix("partial-")?;
            let (pid, backup) = match rest.strip_suffix(".old") {
                Some(pid) => (pid, true),
                None => (rest, false),
            };
            Some((pid.parse::<u32>().ok()?, backup))
        });
        let Some((pid, backup)) = found else { continue };
        let untouched = e
            .metadata()
            .and_then(|m| m.modified())
            .is_ok_and(|t| t.elapsed().is_ok_and(|age| age >= STALE_AFTER));
        if pid != std::process::id() && alive(pid) == Some(false) && untouched {
            stale.push((e.path(), pid, backup));
        }
    }
    // Backups first: one whose target is gone goes back in place.
    stale.sort_by_key(|s| !s.2);
    for (p, pid, backup) in stale {
        if backup && !target.exists() && p.is_dir() && std::fs::rename(&p, target).is_ok() {
            eprintln!(
                "restored {} from {}: an earlier run (process {pid}) was killed while replacing it",
                target.display(),
                p.display()
            );
            continue;
        }
        let gone = if p.is_dir() {
            std::fs::remove_dir_all(&p)
        } else {
            std::fs::remove_file(&p)
        };
        if gone.is_ok() {
            eprintln!(
                "removed {}: staged by an earlier run (process {pid}) that was killed before it could finish",
                p.display()
            );
        }
    }
}

/// 8-bit greyscale PNG, fast deflate (deterministic).
pub fn png(grey: &[u8], width: usize, height: usize) -> Vec<u8> {
    use image::ImageEncoder;
    let mut out = Vec::new();
    let enc = image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    );
    enc.write_image(
        grey,
        width as u32,
        height as u32,
        image::ExtendedColorType::L8,
    )
    .expect("in-memory PNG encoding");
    out
}

/// A sibling directory that replaces the output directory on [`Stage::commit`]; dropped
/// uncommitted, it is removed, and the previous output stays as it was.
pub struct Stage {
    dir: PathBuf,
    target: PathBuf,
    committed: std::cell::Cell<bool>,
}

/// What a run writes: slices, their manifest, a shard's files ([`reserved`]), an optimising
/// infill's report and history, octet's cells, tpms's stress map (`stress.json` and its
/// data) and frame's deformation pictures.
pub(crate) fn is_ours(name: &str) -> bool {
    reserved(name) || INFILL_FILES.contains(&name)
}

/// The files the optimising infills write beside the slices (`Infill::files`).
const INFILL_FILES: [&str; 8] = [
    "report.json",
    "history.csv",
    "history.png",
    "cells.json",
    "stress.json",
    "stress.f32",
    "deformation_frame.png",
    "deformation_solid.png",
];

/// The names the slicer's own steps write (slices, manifests, a shard's raw layers,
/// summaries and archive layers): an infill's file may not take one.
pub(crate) fn reserved(name: &str) -> bool {
    [
        "manifest.json",
        "run.json",
        "shard.json",
        "summary.json",
        "masks.bin",
        "finished.json",
        "shadow.png",
    ]
    .contains(&name)
        || (name.starts_with("slice_") && (name.ends_with(".png") || name.ends_with(".svg")))
        || ((name.starts_with("raw_") || name.starts_with("sl1_")) && name.ends_with(".png"))
}

impl Stage {
    pub fn new(target: &Path) -> Result<Stage, SliceError> {
        let err = |path: &Path, reason: String| SliceError::Output {
            path: path.into(),
            reason,
        };
        // A named directory: `.` or `..` would put the staging area inside the target.
        let Some(name) = target.file_name().map(|n| n.to_string_lossy().into_owned()) else {
            return Err(err(
                target,
                "give the output directory a name (e.g. -o slices)".into(),
            ));
        };
        check_only_slices(target)?;
        remove_stale(target, &[format!(".{name}.")]);
        let dir = target.with_file_name(format!(".{name}.partial-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).map_err(|e| err(&dir, e.to_string()))?;
        stage_path(&dir);
        Ok(Stage {
            dir,
            target: target.into(),
            committed: false.into(),
        })
    }

    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<(), SliceError> {
        let p = self.dir.join(name);
        std::fs::write(&p, bytes).map_err(|e| SliceError::Output {
            path: p,
            reason: e.to_string(),
        })
    }

    /// A file written into the stage, read back.
    pub fn read(&self, name: &str) -> Result<Vec<u8>, SliceError> {
        let p = self.dir.join(name);
        std::fs::read(&p).map_err(|e| SliceError::Output {
            path: p,
            reason: e.to_string(),
        })
    }

    /// Moves the complete stack into place: the old output is renamed aside, the new one
    /// renamed in, and only then the old one deleted; on failure the old one is put back.
    pub fn commit(&self) -> Result<(), SliceError> {
        let err = |reason: String| SliceError::Output {
            path: self.target.clone(),
            reason,
        };
        check_only_slices(&self.target)?; // again: files may have appeared while slicing
        let backup = PathBuf::from(format!("{}.old", self.dir.display()));
        let had_old = self.target.exists();
        if had_old {
            std::fs::rename(&self.target, &backup)
                .map_err(|e| err(format!("cannot move the old output aside: {e}")))?;
        }
        if let Err(e) = std::fs::rename(&self.dir, &self.target) {
            if had_old {
                let _ = std::fs::rename(&backup, &self.target);
            }
            return Err(err(e.to_string()));
        }
        self.committed.set(true);
        unstage_path(&self.dir);
        if had_old {
            let _ = std::fs::remove_dir_all(&backup);
        }
        Ok(())
    }
}

/// Refuses a target that holds anything but a previous slice stack.
fn check_only_slices(target: &Path) -> Result<(), SliceError> {
    let err = |reason: String| SliceError::Output {
        path: target.into(),
        reason,
    };
    if !target.exists() {
        return Ok(());
    }
    let entries =
        std::fs::read_dir(target).map_err(|e| err(format!("exists and cannot be read: {e}")))?;
    for e in entries.flatten() {
        let name = e.file_name().to_string_lossy().into_owned();
        if !is_ours(&name) {
            return Err(err(format!(
                "holds {name:?}, which is not a slice: choose a new or empty directory"
            )));
        }
    }
    Ok(())
}

impl Drop for Stage {
    fn drop(&mut self) {
        if !self.committed.get() {
            let _ = std::fs::remove_dir_all(&self.dir);
            unstage_path(&self.dir);
        }
    }
}

/// A progress bar with slices/s and ETA (hidden when quiet or not on a terminal).
pub fn progress(n: u64, quiet: bool) -> indicatif::ProgressBar {
    if quiet {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(n);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{spinner} slicing [{bar:40}] {pos}/{len} slices  {per_sec}  ETA {eta}",
        )
        .unwrap()
        .progress_chars("=> "),
    );
    bar
}

#[cfg(test)]
mod name_tests {
    use super::{INFILL_FILES, reserved};

    #[test]
    fn an_infills_files_pass_through_shards_and_the_steps_own_names_are_reserved() {
        // What frame, octet and tpms write beside the slices: theirs, kept in a shard and
        // copied to the output, never taken for the steps' own files.
        for name in INFILL_FILES {
            assert!(!reserved(name), "{name}");
        }
        for name in [
            "manifest.json",
            "shard.json",
            "finished.json",
            "slice_00003.png",
            "raw_00001.png",
            "sl1_00002.png",
        ] {
            assert!(reserved(name), "{name}");
        }
    }
}
