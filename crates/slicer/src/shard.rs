//! Runs sharded across machines, in the three steps of [`crate::finish`]:
//!
//! 1. **Shards** (`--slices A..B` or `--shard K/N`, in parallel): evaluate their layers and
//!    write them raw (`raw_%05d.png`: grey, bottom row first — what the infill prints, in
//!    samples per pixel, before what holds it is added) with their summaries (`summary.json`, and for pillars
//!    `masks.bin`: two deflated bit masks a layer), and `shard.json`: the range, the run's
//!    spec, a hash of the model's bytes and of every option that changes the output, and
//!    every file with its size and SHA-256.
//! 2. **`slicer decide`** (serial, over the summaries only): what holds each layer — the
//!    columns' spans, or the regions dropped — into one decisions file.
//! 3. **`slicer finish`** (each shard, in parallel): renders the shard's final slices from
//!    its raw layers and the decisions, PNG-encoded (and the archive's layers), with
//!    `finished.json` (sums for the manifest, files and hashes).
//!
//! **`slicer merge`** then only checks and collects: every file against its hash, the
//! manifest, and the archive from the finished layers, stored as they are. Given raw shards
//! it runs steps 2 and 3 itself first. Every step writes into a staging directory renamed
//! into place when complete, so a half-written shard is never taken for one; every reader
//! checks what it reads against the hash its writer recorded, and names the file that
//! differs. No scheduler: a batch engine runs the steps (docs/sharding.md, with a Slurm
//! array and a Kubernetes Indexed Job).

use crate::cli::{Args, DecideArgs, FinishArgs, MergeArgs};
use crate::finish::{self, Decider, Finisher, Held, RawSlice, Renderer, Spec, Summary, Sums};
use crate::islands::LayerRegions;
use crate::output::{self, Stage};
use crate::supports::{Bits, Island, LayerMasks};
use crate::{SliceError, Summary as RunSummary};
use geom::bvh::MeshBvh;
use geom::raster::{LayerPlan, PixelGrid};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use sha2::Digest;
use std::path::{Path, PathBuf};
use std::time::Instant;

const SHARD: &str = "trabecula-shard/2";
const DECISIONS: &str = "trabecula-decisions/1";
const FINISHED: &str = "trabecula-finished/1";

/// A file a step wrote: its name, size and SHA-256 (hex).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct FileHash {
    name: String,
    bytes: u64,
    sha256: String,
}

fn sha256(bytes: &[u8]) -> String {
    let d = sha2::Sha256::digest(bytes);
    d.iter().map(|b| format!("{b:02x}")).collect()
}

impl FileHash {
    fn of(name: &str, bytes: &[u8]) -> FileHash {
        FileHash {
            name: name.into(),
            bytes: bytes.len() as u64,
            sha256: sha256(bytes),
        }
    }
}

/// `shard.json`: step 1's manifest.
#[derive(Serialize, Deserialize)]
struct ShardManifest {
    format: String,
    /// Hash of the model's bytes and of every option that changes the output (FNV-1a, 64
    /// bits: an identity check between shards; the files' own hashes are SHA-256).
    run: String,
    /// Slices A..B (B excluded) of `spec.slices`.
    range: [usize; 2],
    /// Every file of the shard but this one.
    files: Vec<FileHash>,
    /// Those of the infill's (report, history), copied to the output.
    infill_files: Vec<String>,
    spec: Spec,
}

/// A layer's summary as a shard stores it: the islands and the offset and length of its
/// deflated masks in `masks.bin` (pillars), or its region graph (dropping).
#[derive(Serialize, Deserialize)]
struct StoredSummary {
    index: usize,
    #[serde(skip_serializing_if = "Option::is_none")]
    islands: Option<Vec<Island>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    masks: Option<[usize; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    regions: Option<LayerRegions>,
}

/// The decisions file: step 2's output, for every shard's step 3.
#[derive(Serialize, Deserialize)]
struct Decisions {
    format: String,
    run: String,
    slices: usize,
    /// The SHA-256 of each shard's `shard.json`, by range: the shards decided for.
    shards: Vec<([usize; 2], String)>,
    held: Held,
    /// The regions each layer drops, for the layers that drop any (`--islands drop`).
    dropped: Vec<(usize, Vec<u32>)>,
}

/// `finished.json`: step 3's manifest.
#[derive(Serialize, Deserialize)]
struct FinishedManifest {
    format: String,
    run: String,
    range: [usize; 2],
    /// Every file of the finished shard but this one.
    files: Vec<FileHash>,
    infill_files: Vec<String>,
    /// The SHA-256 of the decisions file it was finished with (all shards share one).
    decisions: String,
    /// Σ grey of each slice of the range, in order.
    grey: Vec<u64>,
    sums: Sums,
    svg: bool,
    held: Held,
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
    let bytes = geom::io::read_file(&args.model, u64::MAX).map_err(|e| SliceError::Output {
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

/// A raw layer's printed coverage ([`RawSlice::printed`]) as a grey PNG, 8-bit (16-bit
/// above 15 × 15 samples a pixel).
fn encode(printed: &[u16], g: &PixelGrid, full: u16) -> Vec<u8> {
    use image::ImageEncoder;
    let (px, kind): (Vec<u8>, _) = if full <= 255 {
        (
            printed.iter().map(|&v| v as u8).collect(),
            image::ExtendedColorType::L8,
        )
    } else {
        (
            printed.iter().flat_map(|v| v.to_ne_bytes()).collect(),
            image::ExtendedColorType::L16,
        )
    };
    let mut out = Vec::new();
    image::codecs::png::PngEncoder::new_with_quality(
        &mut out,
        image::codecs::png::CompressionType::Fast,
        image::codecs::png::FilterType::Sub,
    )
    .write_image(&px, g.width as u32, g.height as u32, kind)
    .expect("in-memory PNG encoding");
    out
}

/// Reads a raw layer's printed coverage back from its bytes.
fn decode(path: &Path, bytes: &[u8], g: &PixelGrid, full: u16) -> Result<Vec<u16>, SliceError> {
    let bad = |reason: String| SliceError::Output {
        path: path.into(),
        reason,
    };
    let img = image::load_from_memory_with_format(bytes, image::ImageFormat::Png)
        .map_err(|e| bad(format!("not a raw layer: {e}")))?;
    if (img.width() as usize, img.height() as usize) != (g.width, g.height) {
        return Err(bad(format!(
            "{}×{} pixels, the run's grid is {}×{}",
            img.width(),
            img.height(),
            g.width,
            g.height
        )));
    }
    let v: Vec<u16> = match (img, full <= 255) {
        (image::DynamicImage::ImageLuma8(i), true) => {
            i.into_raw().into_iter().map(u16::from).collect()
        }
        (image::DynamicImage::ImageLuma16(i), false) => i.into_raw(),
        _ => return Err(bad("not a raw layer of this run's supersampling".into())),
    };
    if v.iter().any(|&c| c > full) {
        return Err(bad(format!(
            "a pixel holds more than the {full} samples a pixel has"
        )));
    }
    Ok(v)
}

fn deflate(bytes: &[u8]) -> Vec<u8> {
    use std::io::Write;
    let mut e = flate2::write::DeflateEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).expect("in-memory deflate");
    e.finish().expect("in-memory deflate")
}

fn inflate(bytes: &[u8], limit: usize) -> Option<Vec<u8>> {
    use std::io::Read;
    let mut out = Vec::new();
    flate2::read::DeflateDecoder::new(bytes)
        .take(limit as u64 + 1)
        .read_to_end(&mut out)
        .ok()?;
    (out.len() <= limit).then_some(out)
}

/// Reads a file a manifest lists, refusing it (by name) when its size or hash differ.
fn read_checked(dir: &Path, f: &FileHash) -> Result<Vec<u8>, SliceError> {
    let p = dir.join(&f.name);
    let bad = |reason: String| SliceError::Output {
        path: p.clone(),
        reason,
    };
    if !plain(&f.name) {
        return Err(bad("is not a file name of the shard's own: refused".into()));
    }
    let bytes = geom::io::read_file(&p, f.bytes.saturating_add(1))
        .map_err(|e| bad(format!("cannot be read ({e}): the shard is incomplete")))?;
    if bytes.len() as u64 != f.bytes {
        return Err(bad(format!(
            "is {} bytes, its shard recorded {}: truncated or replaced",
            bytes.len(),
            f.bytes
        )));
    }
    if sha256(&bytes) != f.sha256 {
        return Err(bad(
            "differs from what its shard wrote (SHA-256): edited or replaced".into(),
        ));
    }
    Ok(bytes)
}

/// A bare file name (no directory, `..` or root): what a shard's manifest may name.
fn plain(name: &str) -> bool {
    let mut c = Path::new(name).components();
    matches!(
        (c.next(), c.next()),
        (Some(std::path::Component::Normal(_)), None)
    )
}

fn listed<'a>(files: &'a [FileHash], dir: &Path, name: &str) -> Result<&'a FileHash, SliceError> {
    files
        .iter()
        .find(|f| f.name == name)
        .ok_or_else(|| SliceError::Output {
            path: dir.join(name),
            reason: "is not in its shard's list of files: not a complete shard".into(),
        })
}

/// Writes files into a stage, recording their hashes.
struct Hashed {
    stage: Stage,
    files: Vec<FileHash>,
}

impl Hashed {
    fn write(&mut self, name: &str, bytes: &[u8]) -> Result<(), SliceError> {
        self.stage.write(name, bytes)?;
        self.files.push(FileHash::of(name, bytes));
        Ok(())
    }
}

fn json<T: Serialize>(v: &T) -> Vec<u8> {
    (serde_json::to_string_pretty(v).unwrap() + "\n").into_bytes()
}

/// A layer's summary as stored: its masks deflated onto `masks`.
fn stored(index: usize, s: Summary, masks: &mut Vec<u8>) -> StoredSummary {
    match s {
        Summary::Pillar(m) => {
            let mut bits = m.covered.to_bytes();
            bits.extend(m.inside.to_bytes());
            let z = deflate(&bits);
            let at = [masks.len(), z.len()];
            masks.extend(z);
            StoredSummary {
                index,
                islands: Some(m.islands),
                masks: Some(at),
                regions: None,
            }
        }
        Summary::Drop(l) => StoredSummary {
            index,
            islands: None,
            masks: None,
            regions: Some(l),
        },
    }
}

/// Step 1: writes the shard `range` of the run into `out_dir`.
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
    let mut out = Hashed {
        stage: Stage::new(out_dir)?,
        files: Vec::new(),
    };
    let progress = output::progress((b - a) as u64, args.quiet);
    let order: Vec<usize> = spec
        .order()
        .into_iter()
        .filter(|i| (a..b).contains(i))
        .collect();
    // The layer before the range in the finishing order, which its first summary is over.
    let mut before: Option<RawSlice> = match order.first().and_then(|&i| spec.before(i)) {
        Some(j) => crate::stream(grid, plan, bvh, infill, &[j])?.pop(),
        None => None,
    };
    let mut summaries = Vec::new();
    let mut masks = Vec::new();
    // Each window encoded and summarised while the next one is evaluated.
    let produce = |c: &[usize]| crate::stream(grid, plan, bvh, infill, c);
    finish::pipelined(&order, crate::window(), produce, |raw: Vec<RawSlice>| {
        let done: Vec<(Vec<u8>, Summary)> = (0..raw.len())
            .into_par_iter()
            .map(|j| {
                let bf = if j == 0 {
                    before.as_ref()
                } else {
                    Some(&raw[j - 1])
                };
                let png = encode(&raw[j].printed(spec.full()), grid, spec.full());
                (png, Summary::of(spec, &raw[j], bf))
            })
            .collect();
        for ((png, s), r) in done.into_iter().zip(&raw) {
            out.write(&raw_name(r.index), &png)?;
            summaries.push(stored(r.index, s, &mut masks));
            progress.inc(1);
        }
        before = raw.into_iter().last();
        Ok(())
    })?;
    progress.finish_and_clear();
    out.write("summary.json", &json(&summaries))?;
    if spec.islands == "pillar" {
        out.write("masks.bin", &masks)?;
    }
    let mut infill_files = Vec::new();
    for (name, bytes) in infill.files() {
        out.write(&name, &bytes)?;
        infill_files.push(name);
    }
    let m = ShardManifest {
        format: SHARD.into(),
        run,
        range: [a, b],
        files: out.files,
        infill_files,
        spec: spec.clone(),
    };
    out.stage.write("shard.json", &json(&m))?;
    out.stage.commit()?;
    if !args.quiet {
        eprintln!(
            "shard {a}..{b} of {} slices → {} (run {}); next: slicer decide",
            spec.slices,
            out_dir.display(),
            m.run
        );
    }
    Ok(())
}

/// Reads `NAME.json` of each directory, checking its format and that all are of one run and
/// cover the run's slices once, without gaps; sorted by range.
fn read_all<T: serde::de::DeserializeOwned>(
    dirs: &[PathBuf],
    name: &str,
    format: &str,
    head: impl Fn(&T) -> (&str, &str, [usize; 2], usize),
    spec_of: impl Fn(&T) -> (&Spec, &str),
) -> Result<Vec<(PathBuf, T)>, SliceError> {
    // What all shards must share: the spec, and for finished ones their decisions.
    let identity = |t: &T| {
        let (spec, extra) = spec_of(t);
        format!(
            "{} {extra}",
            serde_json::to_string(spec).unwrap_or_default()
        )
    };
    let mut all: Vec<(PathBuf, T)> = Vec::new();
    for dir in dirs {
        let bad = |reason: String| SliceError::Output {
            path: dir.clone(),
            reason,
        };
        let text = std::fs::read_to_string(dir.join(name))
            .map_err(|e| bad(format!("is not a shard (no {name}: {e})")))?;
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| bad(format!("{name} is not JSON: {e}")))?;
        let found = value.get("format").and_then(|f| f.as_str()).unwrap_or("");
        if found != format {
            return Err(bad(format!("{name} is {found:?}, not {format}")));
        }
        let s: T = serde_json::from_value(value)
            .map_err(|e| bad(format!("{name} is not a {}'s: {e}", kind(format))))?;
        if let Some((d0, s0)) = all.first() {
            let (r0, r) = (head(s0).1.to_string(), head(&s).1);
            if r0 != r {
                return Err(bad(format!(
                    "is a shard of another run ({r}) than {} ({r0}): other model or options",
                    d0.display()
                )));
            }
            if head(s0).3 != head(&s).3 || identity(s0) != identity(&s) {
                return Err(bad(format!(
                    "{name} describes the run otherwise than {}'s: edited",
                    d0.display()
                )));
            }
        }
        spec_of(&s)
            .0
            .check()
            .map_err(|e| bad(format!("{name} {e}")))?;
        let [a, b] = head(&s).2;
        if a > b || b > head(&s).3 {
            return Err(bad(format!(
                "{name}: slices {a}..{b} of a run of {} slices",
                head(&s).3
            )));
        }
        all.push((dir.clone(), s));
    }
    if all.is_empty() {
        return Err(SliceError::Option("name the shard directories".into()));
    }
    all.sort_by_key(|s| head(&s.1).2);
    let slices = head(&all[0].1).3;
    let mut next = 0;
    let mut prev: Option<&Path> = None;
    for (dir, s) in &all {
        let [a, b] = head(s).2;
        if a < next {
            return Err(SliceError::Option(format!(
                "{} (slices {a}..{b}) overlaps {} (slices up to {next})",
                dir.display(),
                prev.map(|p| p.display().to_string()).unwrap_or_default()
            )));
        }
        if a > next {
            return Err(SliceError::Option(format!(
                "slices {next}..{a} are in no shard (the next, {}, starts at {a})",
                dir.display()
            )));
        }
        next = b;
        prev = Some(dir);
    }
    if next != slices {
        return Err(SliceError::Option(format!(
            "slices {next}..{slices} are in no shard (the run has {slices} slices)"
        )));
    }
    Ok(all)
}

fn shard_spec(s: &ShardManifest) -> (&Spec, &str) {
    (&s.spec, "")
}

fn finished_spec(s: &FinishedManifest) -> (&Spec, &str) {
    (&s.spec, &s.decisions)
}

fn kind(format: &str) -> &'static str {
    if format == FINISHED {
        "finished shard"
    } else {
        "shard"
    }
}

fn shard_head(s: &ShardManifest) -> (&str, &str, [usize; 2], usize) {
    (&s.format, &s.run, s.range, s.spec.slices)
}

fn finished_head(s: &FinishedManifest) -> (&str, &str, [usize; 2], usize) {
    (&s.format, &s.run, s.range, s.spec.slices)
}

/// A path made absolute with its symbolic links resolved as the kernel would: the longest
/// part of it that exists is canonicalised (links followed before any `..` after them), and
/// the rest, which does not exist, applied by name (`..` pops, `.` is skipped).
fn resolved(p: &Path) -> PathBuf {
    let abs = std::path::absolute(p).unwrap_or_else(|_| p.to_path_buf());
    let parts: Vec<std::path::Component> = abs.components().collect();
    // The longest existing prefix, as written.
    let mut n = parts.len();
    let base = loop {
        let prefix: PathBuf = parts[..n].iter().collect();
        if let Ok(c) = prefix.canonicalize() {
            break c;
        }
        if n <= 1 {
            break prefix;
        }
        n -= 1;
    };
    let mut out = base;
    for c in &parts[n..] {
        match c {
            std::path::Component::ParentDir => {
                out.pop();
            }
            std::path::Component::CurDir => {}
            c => out.push(c),
        }
    }
    out.canonicalize().unwrap_or(out)
}

/// Refuses an output that is, holds or lies inside one of the inputs.
fn check_apart(out: &Path, inputs: &[PathBuf], what: &str) -> Result<(), SliceError> {
    let o = resolved(out);
    for i in inputs {
        let c = resolved(i);
        let how = if o == c {
            "is"
        } else if o.starts_with(&c) {
            "lies inside"
        } else if c.starts_with(&o) {
            "holds"
        } else {
            continue;
        };
        return Err(SliceError::Output {
            path: out.into(),
            reason: format!(
                "{how} the input shard {}: {what} would destroy it; write elsewhere",
                i.display()
            ),
        });
    }
    Ok(())
}

/// A shard's summaries as read (checked against their hashes), each layer's masks still
/// deflated: [`ShardSummaries::layer`] inflates one.
struct ShardSummaries {
    path: PathBuf,
    first: usize,
    /// By layer, from `first`.
    stored: Vec<StoredSummary>,
    masks: Vec<u8>,
    pixels: usize,
    pillars: bool,
}

impl ShardSummaries {
    fn read(dir: &Path, s: &ShardManifest) -> Result<ShardSummaries, SliceError> {
        let spec = &s.spec;
        let path = dir.join("summary.json");
        let bytes = read_checked(dir, listed(&s.files, dir, "summary.json")?)?;
        let mut stored: Vec<StoredSummary> =
            serde_json::from_slice(&bytes).map_err(|e| SliceError::Output {
                path: path.clone(),
                reason: format!("not a shard's summaries: {e}"),
            })?;
        let pillars = spec.islands == "pillar";
        let masks = if pillars {
            read_checked(dir, listed(&s.files, dir, "masks.bin")?)?
        } else {
            Vec::new()
        };
        let [a, b] = s.range;
        stored.sort_by_key(|t| t.index);
        if !stored.iter().map(|t| t.index).eq(a..b) {
            return Err(SliceError::Output {
                path,
                reason: format!("its summaries are not of layers {a}..{b}, once each"),
            });
        }
        Ok(ShardSummaries {
            path,
            first: a,
            stored,
            masks,
            pixels: spec.width_px * spec.height_px,
            pillars,
        })
    }

    /// Layer i's summary (i in the shard's range).
    fn layer(&self, i: usize) -> Result<Summary, SliceError> {
        let bad = |what: &str| SliceError::Output {
            path: self.path.clone(),
            reason: format!("layer {i}: {what}"),
        };
        let t = &self.stored[i - self.first];
        let n = self.pixels;
        match (&t.islands, t.masks, &t.regions) {
            (Some(islands), Some([at, len]), None) if self.pillars => {
                let z = at
                    .checked_add(len)
                    .and_then(|end| self.masks.get(at..end))
                    .ok_or_else(|| bad("masks out of masks.bin"))?;
                let bytes = 8 * n.div_ceil(64);
                let bits = inflate(z, 2 * bytes).filter(|v| v.len() == 2 * bytes);
                let bits = bits.ok_or_else(|| bad("masks do not inflate to the grid's"))?;
                Ok(Summary::Pillar(LayerMasks {
                    covered: Bits::from_bytes(n, &bits[..bytes]).expect("sized"),
                    inside: Bits::from_bytes(n, &bits[bytes..]).expect("sized"),
                    islands: islands.clone(),
                }))
            }
            (None, None, Some(r)) if !self.pillars && r.consistent() => {
                Ok(Summary::Drop(r.clone()))
            }
            _ => Err(bad("a summary of the other island policy")),
        }
    }
}

/// Step 2 over raw shards read already: the decisions. The next window of layers is
/// inflated (in parallel) while this one is decided.
fn decide_shards(shards: &[(PathBuf, ShardManifest)]) -> Result<Decisions, SliceError> {
    let spec = &shards[0].1.spec;
    let read: Vec<ShardSummaries> = shards
        .iter()
        .map(|(dir, s)| ShardSummaries::read(dir, s))
        .collect::<Result<_, _>>()?;
    let layer = |i: usize| -> Result<(usize, Summary), SliceError> {
        let s = read
            .iter()
            .find(|s| (s.first..s.first + s.stored.len()).contains(&i))
            .expect("every layer is in a shard (checked)");
        Ok((i, s.layer(i)?))
    };
    let inflate = |c: &[usize]| {
        c.par_iter()
            .map(|&i| layer(i))
            .collect::<Result<Vec<_>, _>>()
    };
    let mut decider = Decider::new(spec);
    let mut dropped = Vec::new();
    finish::pipelined(&spec.order(), 4 * crate::window(), inflate, |window| {
        for (i, s) in &window {
            let d = decider.push(*i, s)?;
            if !d.dropped.is_empty() {
                dropped.push((*i, d.dropped));
            }
        }
        Ok(())
    })?;
    dropped.sort_by_key(|d| d.0);
    Ok(Decisions {
        format: DECISIONS.into(),
        run: shards[0].1.run.clone(),
        slices: spec.slices,
        shards: shards
            .iter()
            .map(|(dir, s)| {
                let bytes = std::fs::read(dir.join("shard.json")).unwrap_or_default();
                (s.range, sha256(&bytes))
            })
            .collect(),
        held: decider.held(),
        dropped,
    })
}

/// `slicer decide`: step 2, serial, over the shards' summaries; writes the decisions file.
pub fn decide(d: &DecideArgs) -> Result<PathBuf, SliceError> {
    let t0 = Instant::now();
    let shards = read_all(&d.shards, "shard.json", SHARD, shard_head, shard_spec)?;
    check_apart(&d.output, &d.shards, "slicer decide -o")?;
    if d.output.is_dir() {
        return Err(SliceError::Output {
            path: d.output.clone(),
            reason: "is a directory: -o names the decisions file to write".into(),
        });
    }
    let decisions = decide_shards(&shards)?;
    write_atomic(&d.output, &json(&decisions))?;
    if !d.quiet {
        eprintln!(
            "decided {} slices of {} shards in {:.2} s → {}; next: slicer finish",
            decisions.slices,
            shards.len(),
            t0.elapsed().as_secs_f64(),
            d.output.display()
        );
    }
    Ok(d.output.clone())
}

/// Writes a file under a temporary name, then renames it into place.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), SliceError> {
    if let Some(name) = path.file_name() {
        output::remove_stale(path, &[format!("{}.", name.to_string_lossy())]);
    }
    let tmp = PathBuf::from(format!("{}.partial-{}", path.display(), std::process::id()));
    let err = |e: std::io::Error| SliceError::Output {
        path: path.into(),
        reason: e.to_string(),
    };
    output::stage_path(&tmp);
    let r = std::fs::write(&tmp, bytes).and_then(|_| std::fs::rename(&tmp, path));
    output::unstage_path(&tmp);
    if r.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    r.map_err(err)
}

/// Reads a decisions file for `run`, with its SHA-256.
fn read_decisions(path: &Path, run: &str) -> Result<(Decisions, String), SliceError> {
    let bad = |reason: String| SliceError::Output {
        path: path.into(),
        reason,
    };
    let bytes = geom::io::read_file(path, 1 << 32).map_err(|e| bad(e.to_string()))?;
    let d: Decisions = serde_json::from_slice(&bytes)
        .map_err(|e| bad(format!("not a decisions file of `slicer decide`: {e}")))?;
    if d.format != DECISIONS {
        return Err(bad(format!("is {:?}, not {DECISIONS}", d.format)));
    }
    if d.run != run {
        return Err(bad(format!(
            "decides run {}, the shard is of run {run}: other model or options",
            d.run
        )));
    }
    Ok((d, sha256(&bytes)))
}

/// Step 3 of one shard: renders its final slices into `out`.
fn finish_shard(
    dir: &Path,
    s: &ShardManifest,
    (d, d_hash): (&Decisions, &str),
    out: &Path,
    svg: bool,
    quiet: bool,
) -> Result<(), SliceError> {
    let spec = &s.spec;
    let shard_json = std::fs::read(dir.join("shard.json")).unwrap_or_default();
    if !d.shards.contains(&(s.range, sha256(&shard_json))) {
        return Err(SliceError::Output {
            path: dir.into(),
            reason:
                "is not one of the shards the decisions file was made from (its shard.json differs)"
                    .into(),
        });
    }
    let grid = spec.grid();
    let [a, b] = s.range;
    // The spans that paint each layer of the range.
    let mut painted: Vec<Vec<usize>> = vec![Vec::new(); b - a];
    for (k, span) in d.held.spans.iter().enumerate().filter(|_| b > a) {
        for i in span.bottom.max(a)..=span.top.min(b - 1) {
            painted[i - a].push(k);
        }
    }
    let mut renderer = Renderer::new(spec);
    renderer.set_pad(d.held.pad.as_deref());
    let mut fin = Finisher::new(spec, out, None, true, svg, quiet)?;
    let order: Vec<usize> = spec
        .order()
        .into_iter()
        .filter(|i| (a..b).contains(i))
        .collect();
    for chunk in order.chunks(crate::window()) {
        if crate::cancelled() {
            return Err(SliceError::Interrupted);
        }
        let rendered = chunk
            .par_iter()
            .map(|&i| {
                let f = listed(&s.files, dir, &raw_name(i))?;
                let bytes = read_checked(dir, f)?;
                let printed = decode(&dir.join(&f.name), &bytes, &grid, spec.full())?;
                let dropped = d
                    .dropped
                    .binary_search_by_key(&i, |x| x.0)
                    .map(|k| d.dropped[k].1.clone())
                    .unwrap_or_default();
                let decision = finish::Decision {
                    spans: painted[i - a].clone(),
                    dropped,
                };
                Ok(renderer.render(i, printed, &decision, &d.held.spans))
            })
            .collect::<Result<Vec<_>, SliceError>>()?;
        fin.write(rendered)?;
    }
    fin.progress.finish_and_clear();
    let mut files: Vec<FileHash> = Vec::new();
    let mut add = |fin: &Finisher, name: String, bytes: Vec<u8>| -> Result<(), SliceError> {
        fin.stage.write(&name, &bytes)?;
        files.push(FileHash::of(&name, &bytes));
        Ok(())
    };
    for name in &s.infill_files {
        let bytes = read_checked(dir, listed(&s.files, dir, name)?)?;
        if output::reserved(name) {
            return Err(SliceError::Output {
                path: dir.join(name),
                reason: "an infill file may not be named as a slice or manifest".into(),
            });
        }
        add(&fin, name.clone(), bytes)?;
    }
    if spec.printer.is_some() {
        add(
            &fin,
            "shadow.png".into(),
            output::png(&fin.shadow, grid.width, grid.height),
        )?;
    }
    // The slices and layers the finisher wrote, hashed as they lie in the stage.
    let mut names: Vec<String> = Vec::new();
    for i in a..b {
        names.push(output::slice_name(i));
        if svg {
            names.push(output::slice_name(i).replace(".png", ".svg"));
        }
        if spec.printer.is_some() {
            names.push(crate::sl1::layer_file(i));
        }
    }
    for name in names {
        let bytes = fin.stage.read(&name)?;
        files.push(FileHash::of(&name, &bytes));
    }
    let m = FinishedManifest {
        format: FINISHED.into(),
        run: s.run.clone(),
        range: s.range,
        files,
        infill_files: s.infill_files.clone(),
        decisions: d_hash.into(),
        grey: fin.grey[a..b].to_vec(),
        sums: fin.sums,
        svg,
        held: d.held.clone(),
        spec: spec.clone(),
    };
    fin.stage.write("finished.json", &json(&m))?;
    fin.stage.commit()
}

/// `slicer finish`: step 3 of one shard.
pub fn finish(f: &FinishArgs) -> Result<PathBuf, SliceError> {
    let t0 = Instant::now();
    let shards = read_one(&f.shard)?;
    check_apart(
        &f.output,
        std::slice::from_ref(&f.shard),
        "slicer finish -o",
    )?;
    let (d, hash) = read_decisions(&f.decisions, &shards.run)?;
    finish_shard(&f.shard, &shards, (&d, &hash), &f.output, f.svg, f.quiet)?;
    if !f.quiet {
        eprintln!(
            "finished slices {}..{} in {:.2} s → {}; next: slicer merge",
            shards.range[0],
            shards.range[1],
            t0.elapsed().as_secs_f64(),
            f.output.display()
        );
    }
    Ok(f.output.clone())
}

fn read_one(dir: &Path) -> Result<ShardManifest, SliceError> {
    let bad = |reason: String| SliceError::Output {
        path: dir.into(),
        reason,
    };
    let text = std::fs::read_to_string(dir.join("shard.json"))
        .map_err(|e| bad(format!("is not a shard (no shard.json: {e})")))?;
    let s: ShardManifest = serde_json::from_str(&text)
        .map_err(|e| bad(format!("shard.json is not a shard's: {e}")))?;
    if s.format != SHARD {
        return Err(bad(format!("shard.json is {:?}, not {SHARD}", s.format)));
    }
    s.spec.check().map_err(|e| bad(format!("shard.json {e}")))?;
    let [a, b] = s.range;
    if a > b || b > s.spec.slices {
        return Err(bad(format!(
            "shard.json: slices {a}..{b} of a run of {} slices",
            s.spec.slices
        )));
    }
    Ok(s)
}

/// Assembles finished shards (or raw ones, deciding and finishing them first, here) into the
/// run's stack, manifest and archive.
pub fn merge(m: &MergeArgs) -> Result<RunSummary, SliceError> {
    let t0 = Instant::now();
    check_apart(&m.output, &m.shards, "slicer merge -o")?;
    if let Some(p) = &m.sl1 {
        check_apart(p, &m.shards, "slicer merge --sl1")?;
    }
    let raw = m
        .shards
        .first()
        .is_some_and(|d| d.join("shard.json").exists());
    // Raw shards: steps 2 and 3 here, into a staging directory beside the output.
    let tmp = raw.then(|| {
        let name = m
            .output
            .file_name()
            .map(|n| n.to_string_lossy().into_owned());
        let prefix = format!(".{}.finishing.", name.unwrap_or_default());
        output::remove_stale(&m.output, std::slice::from_ref(&prefix));
        m.output
            .with_file_name(format!("{prefix}partial-{}", std::process::id()))
    });
    // Removed however the merge ends (an error, a cancel, a panic).
    let _tmp = tmp.clone().map(TmpDir);
    let finished_dirs = match &tmp {
        Some(tmp) => {
            let shards = read_all(&m.shards, "shard.json", SHARD, shard_head, shard_spec)?;
            let d = decide_shards(&shards)?;
            let hash = sha256(&json(&d));
            output::stage_path(tmp);
            let _ = std::fs::remove_dir_all(tmp);
            std::fs::create_dir_all(tmp).map_err(|e| SliceError::Output {
                path: tmp.clone(),
                reason: e.to_string(),
            })?;
            let mut dirs = Vec::new();
            for (k, (dir, s)) in shards.iter().enumerate() {
                let out = tmp.join(format!("{k}"));
                finish_shard(dir, s, (&d, &hash), &out, m.svg, true)?;
                dirs.push(out);
            }
            dirs
        }
        None => m.shards.clone(),
    };
    collect(m, &finished_dirs, t0)
}

/// A staging directory removed when dropped.
struct TmpDir(PathBuf);

impl Drop for TmpDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
        output::unstage_path(&self.0);
    }
}

/// The merge proper: checks the finished shards' files and collects them.
fn collect(m: &MergeArgs, dirs: &[PathBuf], t0: Instant) -> Result<RunSummary, SliceError> {
    let shards = read_all(
        dirs,
        "finished.json",
        FINISHED,
        finished_head,
        finished_spec,
    )?;
    let first = &shards[0].1;
    let spec = first.spec.clone();
    let sl1 = match (&m.sl1, spec.printer) {
        (Some(p), Some(_)) => {
            crate::check_archive("--sl1", p, &m.output, None, m.force)?;
            Some(p.as_path())
        }
        (Some(_), None) => {
            return Err(SliceError::Option(
                "merge --sl1: the shards were not sliced for a printer (run them with --sl1)"
                    .into(),
            ));
        }
        (None, _) => None,
    };
    for (dir, s) in &shards {
        if s.grey.len() != s.range[1] - s.range[0]
            || s.grey.iter().try_fold(0u64, |a, &g| a.checked_add(g)) != Some(s.sums.grey)
        {
            return Err(SliceError::Output {
                path: dir.join("finished.json"),
                reason: "its sums do not cover its range: not a finished shard's".into(),
            });
        }
        if m.svg && !s.svg {
            return Err(SliceError::Output {
                path: dir.clone(),
                reason:
                    "was finished without --svg: `slicer finish --svg` it, or merge without --svg"
                        .into(),
            });
        }
    }
    let grid = spec.grid();
    let mut fin = Finisher::new(&spec, &m.output, sl1, false, m.svg, m.quiet)?;
    let mut sums = Sums::default();
    let mut shadow = vec![
        0u8;
        if sl1.is_some() {
            grid.width * grid.height
        } else {
            0
        }
    ];
    for (dir, s) in &shards {
        sums.add(&s.sums);
        if sl1.is_some() {
            let bytes = read_checked(dir, listed(&s.files, dir, "shadow.png")?)?;
            let img = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
                .map(|i| i.into_luma8())
                .map_err(|e| SliceError::Output {
                    path: dir.join("shadow.png"),
                    reason: e.to_string(),
                })?;
            if (img.width() as usize, img.height() as usize) != (grid.width, grid.height) {
                return Err(SliceError::Output {
                    path: dir.join("shadow.png"),
                    reason: "is not of the run's grid".into(),
                });
            }
            for (o, &v) in shadow.iter_mut().zip(img.as_raw()) {
                *o = (*o).max(v);
            }
        }
        let [a, b] = s.range;
        // Each window's files read and checked in parallel, then stored in order.
        let read = |i: usize| -> Result<[Option<Vec<u8>>; 3], SliceError> {
            let get = |name: String| read_checked(dir, listed(&s.files, dir, &name)?);
            Ok([
                Some(get(output::slice_name(i))?),
                m.svg
                    .then(|| get(output::slice_name(i).replace(".png", ".svg")))
                    .transpose()?,
                sl1.map(|_| get(crate::sl1::layer_file(i))).transpose()?,
            ])
        };
        for start in (a..b).step_by(4 * crate::window()) {
            if crate::cancelled() {
                return Err(SliceError::Interrupted);
            }
            let end = (start + 4 * crate::window()).min(b);
            let window: Vec<_> = (start..end)
                .into_par_iter()
                .map(read)
                .collect::<Result<_, _>>()?;
            for (i, [png, svg, layer]) in (start..end).zip(window) {
                let png = png.expect("read");
                fin.copy(i, &png, svg.as_deref(), layer.as_deref(), s.grey[i - a])?;
            }
        }
    }
    fin.shadow = shadow;
    fin.sums = sums;
    let manifest = fin.manifest(&first.held)?;
    if let Some(name) = first.infill_files.iter().find(|n| output::reserved(n)) {
        return Err(SliceError::Output {
            path: shards[0].0.join(name),
            reason: "an infill file may not be named as a slice or manifest".into(),
        });
    }
    let files = first
        .infill_files
        .iter()
        .map(|name| {
            read_checked(&shards[0].0, listed(&first.files, &shards[0].0, name)?)
                .map(|b| (name.clone(), b))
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
    Ok(RunSummary {
        output: m.output.clone(),
        manifest,
        mesh: None,
        seconds: total,
    })
}
