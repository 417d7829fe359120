//! Runs sharded across machines. Every slice's infill is independent and deterministic, so
//! `--slices A..B` evaluates only those layers, on any machine, and writes them raw
//! (`raw_%05d.png`: 16-bit RGB, bottom row first — infill, skin and inside in samples per
//! pixel) with `shard.json` (the range, the run's spec, and a hash of the model's bytes and
//! of every option that changes the output). What holds each layer — pillars and supports,
//! built from the top down, or island filtering, from the bottom up — needs the layers
//! around it, so `slicer merge` does that part, the serial one, over the raw layers of all
//! shards in order, and writes exactly what a one-process run writes. No scheduler: a batch
//! engine runs the shards (docs/sharding.md, with a Slurm array and a Kubernetes Indexed
//! Job).

use crate::cli::{Args, MergeArgs};
use crate::finish::{Finisher, RawSlice, Spec};
use crate::output::{self, Stage};
use crate::{SliceError, Summary};
use geom::bvh::MeshBvh;
use geom::raster::{LayerPlan, PixelGrid};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;

const FORMAT: &str = "trabecula-shard/1";

/// `shard.json`.
#[derive(Serialize, Deserialize)]
struct ShardManifest {
    format: String,
    /// Hash of the model's bytes and of every option that changes the output (FNV-1a, 64
    /// bits: an identity check between shards, not a security one).
    run: String,
    /// Slices A..B (B excluded) of `spec.slices`.
    range: [usize; 2],
    /// Files of the infill's (report, history) beside the raw layers.
    files: Vec<String>,
    spec: Spec,
}

fn fnv(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x100000001b3))
}

/// The run's identity: the model's bytes and the options, less those that only say where
/// the output goes or how it is shown.
fn run_hash(args: &Args) -> Result<String, SliceError> {
    let bytes = std::fs::read(&args.model).map_err(|e| SliceError::Output {
        path: args.model.clone(),
        reason: e.to_string(),
    })?;
    let mut a = args.clone();
    a.model = PathBuf::new();
    a.output = None;
    a.slices = None;
    a.shard = None;
    a.quiet = false;
    a.force = false;
    a.svg = false;
    a.sl1 = a.sl1.map(|_| PathBuf::from("sl1"));
    let h = fnv(fnv(0xcbf29ce484222325, &bytes), format!("{a:?}").as_bytes());
    Ok(format!("{h:016x}"))
}

fn raw_name(i: usize) -> String {
    format!("raw_{i:05}.png")
}

/// A raw slice as a 16-bit RGB PNG.
fn encode(r: &RawSlice, g: &PixelGrid) -> Vec<u8> {
    use image::ImageEncoder;
    let mut px = Vec::with_capacity(6 * g.width * g.height);
    for k in 0..g.width * g.height {
        let skin = r.skin.get(k).copied().unwrap_or(0);
        for v in [r.infill[k], skin, r.inside[k]] {
            px.extend_from_slice(&v.to_ne_bytes());
        }
    }
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(
        &px,
        g.width as u32,
        g.height as u32,
        image::ExtendedColorType::Rgb16,
    )
    .expect("in-memory PNG encoding");
    out
}

/// Reads raw slice i back from its shard.
fn decode(path: &Path, index: usize, g: &PixelGrid) -> Result<RawSlice, SliceError> {
    let bad = |reason: String| SliceError::Output {
        path: path.into(),
        reason,
    };
    let bytes = std::fs::read(path).map_err(|e| bad(e.to_string()))?;
    let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| bad(format!("not a raw layer: {e}")))?;
    let image::DynamicImage::ImageRgb16(img) = img else {
        return Err(bad("not a 16-bit RGB raw layer".into()));
    };
    if (img.width() as usize, img.height() as usize) != (g.width, g.height) {
        return Err(bad(format!(
            "{}×{} pixels, the run's grid is {}×{}",
            img.width(),
            img.height(),
            g.width,
            g.height
        )));
    }
    let n = g.width * g.height;
    let (mut infill, mut skin, mut inside) = (
        Vec::with_capacity(n),
        Vec::with_capacity(n),
        Vec::with_capacity(n),
    );
    for p in img.pixels() {
        infill.push(p.0[0]);
        skin.push(p.0[1]);
        inside.push(p.0[2]);
    }
    Ok(RawSlice {
        index,
        inside,
        infill,
        skin,
    })
}

/// Writes the shard `range` of the run into `out_dir`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn write(
    args: &Args,
    spec: &Spec,
    infill: &mut dyn geom::infill::Infill,
    bvh: &MeshBvh,
    grid: &PixelGrid,
    plan: &LayerPlan,
    (a, b): (usize, usize),
    out_dir: &Path,
) -> Result<(), SliceError> {
    if b > spec.slices || (a == b && args.slices.is_some()) {
        return Err(SliceError::Option(format!(
            "--slices {a}..{b}: the run has {} slices (0..{})",
            spec.slices, spec.slices
        )));
    }
    let run = run_hash(args)?;
    let stage = Stage::new(out_dir)?;
    let progress = output::progress((b - a) as u64, args.quiet);
    let order: Vec<usize> = (a..b).collect();
    for chunk in order.chunks(crate::window()) {
        let raw = crate::stream(grid, plan, bvh, infill, chunk)?;
        let pngs: Vec<(usize, Vec<u8>)> =
            raw.par_iter().map(|r| (r.index, encode(r, grid))).collect();
        for (i, png) in pngs {
            stage.write(&raw_name(i), &png)?;
            progress.inc(1);
        }
    }
    progress.finish_and_clear();
    let mut files = Vec::new();
    for (name, bytes) in infill.files() {
        stage.write(&name, &bytes)?;
        files.push(name);
    }
    let m = ShardManifest {
        format: FORMAT.into(),
        run,
        range: [a, b],
        files,
        spec: spec.clone(),
    };
    stage.write(
        "shard.json",
        (serde_json::to_string_pretty(&m).unwrap() + "\n").as_bytes(),
    )?;
    stage.commit()?;
    if !args.quiet {
        eprintln!(
            "shard {a}..{b} of {} slices → {} (run {})",
            spec.slices,
            out_dir.display(),
            m.run
        );
    }
    Ok(())
}

/// Assembles the shards into the run's stack, manifest and archive.
pub fn merge(m: &MergeArgs) -> Result<Summary, SliceError> {
    let t0 = Instant::now();
    let mut shards: Vec<(PathBuf, ShardManifest)> = Vec::new();
    for dir in &m.shards {
        let p = dir.join("shard.json");
        let bad = |reason: String| SliceError::Output {
            path: dir.clone(),
            reason,
        };
        let text = std::fs::read_to_string(&p)
            .map_err(|e| bad(format!("is not a shard (no shard.json: {e})")))?;
        let s: ShardManifest = serde_json::from_str(&text)
            .map_err(|e| bad(format!("shard.json is not a shard's: {e}")))?;
        if s.format != FORMAT {
            return Err(bad(format!("shard.json is {:?}, not {FORMAT}", s.format)));
        }
        if let Some((d0, s0)) = shards.first()
            && s0.run != s.run
        {
            return Err(bad(format!(
                "is a shard of another run ({}) than {} ({}): other model or options",
                s.run,
                d0.display(),
                s0.run
            )));
        }
        shards.push((dir.clone(), s));
    }
    let Some((_, first)) = shards.first() else {
        return Err(SliceError::Option(
            "merge: name the shard directories".into(),
        ));
    };
    let spec = first.spec.clone();
    shards.sort_by_key(|s| s.1.range);
    let mut next = 0;
    let mut prev: Option<&Path> = None;
    for (dir, s) in &shards {
        let [a, b] = s.range;
        if a < next {
            return Err(SliceError::Option(format!(
                "merge: {} (slices {a}..{b}) overlaps {} (slices up to {next})",
                dir.display(),
                prev.map(|p| p.display().to_string()).unwrap_or_default()
            )));
        }
        if a > next {
            return Err(SliceError::Option(format!(
                "merge: slices {next}..{a} are in no shard (the next, {}, starts at {a})",
                dir.display()
            )));
        }
        next = b;
        prev = Some(dir);
    }
    if next != spec.slices {
        return Err(SliceError::Option(format!(
            "merge: slices {next}..{} are in no shard (the run has {} slices)",
            spec.slices, spec.slices
        )));
    }
    let sl1 = match (&m.sl1, spec.printer) {
        (Some(p), Some(printer)) => {
            crate::check_archive("--sl1", p, &m.output, None, m.force)?;
            Some((p.as_path(), printer))
        }
        (Some(_), None) => {
            return Err(SliceError::Option(
                "merge --sl1: the shards were not sliced for a printer (run them with --sl1)"
                    .into(),
            ));
        }
        (None, _) => None,
    };
    let grid = spec.grid();
    let holder = |i: usize| {
        shards
            .iter()
            .find(|s| (s.1.range[0]..s.1.range[1]).contains(&i))
            .map(|s| s.0.join(raw_name(i)))
            .expect("every slice is in a shard (checked)")
    };
    let mut fin = Finisher::new(&spec, &m.output, sl1, m.svg, m.quiet)?;
    fin.feed(&spec.order(), crate::window(), |chunk| {
        if crate::cancelled() {
            return Err(SliceError::Interrupted);
        }
        chunk
            .par_iter()
            .map(|&i| decode(&holder(i), i, &grid).map(|r| spec.ready(r)))
            .collect()
    })?;
    let manifest = fin.manifest()?;
    let files = shards[0]
        .1
        .files
        .iter()
        .map(|name| {
            let p = shards[0].0.join(name);
            std::fs::read(&p)
                .map(|b| (name.clone(), b))
                .map_err(|e| SliceError::Output {
                    path: p,
                    reason: e.to_string(),
                })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let total = t0.elapsed().as_secs_f64();
    let px = (spec.slices * spec.width_px * spec.height_px) as f64;
    let run = output::RunStats {
        load_s: 0.0,
        slice_s: total,
        total_s: total,
        pixels_per_s: px / total.max(1e-9),
        slices_per_s: spec.slices as f64 / total.max(1e-9),
        threads: rayon::current_num_threads(),
        gpu: None,
        peak_rss_mb: geom::process::peak_rss_mb(),
        shards: shards.len(),
    };
    fin.commit(&manifest, files, &run)?;
    if !m.quiet {
        eprintln!(
            "merged {} shards: {} slices → {} in {total:.2} s",
            shards.len(),
            spec.slices,
            m.output.display()
        );
    }
    Ok(Summary {
        output: m.output.clone(),
        manifest,
        mesh: None,
        seconds: total,
    })
}
