//! The slicer's job, built from the widgets as the command line builds it: the panel's
//! settings become the flags of `slicer` ([`FoamSettings::argv`]), parsed by
//! `slicer::Args::from_args` (the CLI's own parser and checks) and run by
//! `slicer::run_with` (the CLI's `run`, with a progress counter and a cancel flag of its
//! own). The slices the preview shows are the files that run wrote: the same code path and
//! the same bytes as `slicer` with those flags.
//!
//! The whole stack is sliced even to look at one layer: the stack is finished from the top
//! down (pillars under islands, supports), so a layer depends on the layers above it.
//!
//! A painted field is first extended into the volume ([`crate::extend`]) and saved in the
//! `foam::field` format beside the job's outputs, then passed as `--foam-field`.

use crate::extend::{ExtendOptions, extend};
use geom::bvh::MeshBvh;
use std::ffi::OsString;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Where the foam's E/E_s comes from (the three gradings the CLI offers).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Grading {
    /// The painted surface field, extended into the volume (`--foam-field`).
    Painted,
    /// One E/E_s everywhere (`--foam-modulus`).
    Constant,
    /// Dense crust, light core (`--foam-crust`, `--foam-modulus`, `--foam-crust-mm`).
    Crust,
}

/// The foam panel's settings: each is one of the slicer's flags.
#[derive(Clone, Debug, PartialEq)]
pub struct FoamSettings {
    /// Default value: [`Grading::Painted`].
    pub grading: Grading,
    /// `--foam-modulus`: E/E_s of the constant, or of the crust rule's core. Default: 0.01.
    pub modulus: f64,
    /// `--foam-crust`: E/E_s at the surface. Default value: 0.1.
    pub crust: f64,
    /// `--foam-crust-mm`. Default value: 3.
    pub crust_mm: f32,
    /// `--foam-cell`, mm. Default value: 5.
    pub cell_mm: f32,
    /// `--seed`. Default value: 1.
    pub seed: u32,
    /// `--skin`: foam, solid or none. Default value: "foam".
    pub skin: String,
    /// `--pixel-size`, mm (not passed with an SL1 archive: the printer's display sets it).
    /// Default value: 0.25.
    pub pixel_size: f64,
    /// `--layer-height`, mm. Default value: 0.5.
    pub layer_height: f64,
    /// `--supersample`. Default value: 2.
    pub supersample: usize,
    /// `--supports`: auto or none. Default value: "auto".
    pub supports: String,
    /// The extension grid's cell, mm (not a slicer flag: the painted field's grid).
    /// Default value: 1.5.
    pub field_spacing_mm: f32,
    /// Further flags, as typed (split at whitespace), for what the panel has no widget for.
    pub extra: String,
}

impl Default for FoamSettings {
    fn default() -> Self {
        FoamSettings {
            grading: Grading::Painted,
            modulus: 0.01,
            crust: 0.1,
            crust_mm: 3.0,
            cell_mm: 5.0,
            seed: 1,
            skin: "foam".into(),
            pixel_size: 0.25,
            layer_height: 0.5,
            supersample: 2,
            supports: "auto".into(),
            field_spacing_mm: 1.5,
            extra: String::new(),
        }
    }
}

/// Where a run writes.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Outputs {
    /// The slice directory (`-o`).
    pub dir: PathBuf,
    /// `--sl1 FILE --force`.
    pub sl1: Option<PathBuf>,
    /// `--export-mesh FILE`.
    pub mesh: Option<PathBuf>,
}

impl FoamSettings {
    /// The slicer's flags for `model` (the painted field's header `field`, when painted).
    pub fn argv(&self, model: &Path, field: Option<&Path>, out: &Outputs) -> Vec<OsString> {
        let mut a: Vec<OsString> = vec![
            model.into(),
            "--quiet".into(),
            "--infill".into(),
            "foam".into(),
        ];
        let flag = |a: &mut Vec<OsString>, k: &str, v: String| {
            a.push(k.into());
            a.push(v.into());
        };
        match (self.grading, field) {
            (Grading::Painted, Some(f)) => flag(&mut a, "--foam-field", f.display().to_string()),
            (Grading::Crust, _) => {
                flag(&mut a, "--foam-crust", self.crust.to_string());
                flag(&mut a, "--foam-modulus", self.modulus.to_string());
                flag(&mut a, "--foam-crust-mm", self.crust_mm.to_string());
            }
            _ => flag(&mut a, "--foam-modulus", self.modulus.to_string()),
        }
        flag(&mut a, "--foam-cell", self.cell_mm.to_string());
        flag(&mut a, "--seed", self.seed.to_string());
        flag(&mut a, "--skin", self.skin.clone());
        self.print().push_flags(&mut a, out);
        a
    }

    /// Its print settings (the flags every method shares).
    pub fn print(&self) -> PrintFlags<'_> {
        PrintFlags {
            pixel_size: self.pixel_size,
            layer_height: self.layer_height,
            supersample: self.supersample,
            supports: &self.supports,
            extra: &self.extra,
        }
    }

    /// The parsed, checked job: the command line's own parser and checks.
    pub fn args(
        &self,
        model: &Path,
        field: Option<&Path>,
        out: &Outputs,
    ) -> Result<slicer::Args, String> {
        parse(&self.argv(model, field, out))
    }
}

/// The flags every method's job ends with: the print (pixel, layer, supersampling,
/// supports), where it writes, and the further flags typed in, so that each panel builds
/// them the one way the foam's does.
pub struct PrintFlags<'a> {
    /// `--pixel-size`, mm (not passed with an SL1 archive: the printer's display sets it).
    pub pixel_size: f64,
    /// `--layer-height`, mm.
    pub layer_height: f64,
    /// `--supersample`.
    pub supersample: usize,
    /// `--supports`: auto or none.
    pub supports: &'a str,
    /// Further flags, as typed (split at whitespace).
    pub extra: &'a str,
}

impl PrintFlags<'_> {
    /// Appends the flags to `a`, writing into `out`.
    pub fn push_flags(&self, a: &mut Vec<OsString>, out: &Outputs) {
        let flag = |a: &mut Vec<OsString>, k: &str, v: String| {
            a.push(k.into());
            a.push(v.into());
        };
        // With --sl1 the printer's display sets the pixel.
        if out.sl1.is_none() {
            flag(a, "--pixel-size", self.pixel_size.to_string());
        }
        flag(a, "--layer-height", self.layer_height.to_string());
        flag(a, "--supersample", self.supersample.to_string());
        flag(a, "--supports", self.supports.to_string());
        flag(a, "-o", out.dir.display().to_string());
        if let Some(s) = &out.sl1 {
            flag(a, "--sl1", s.display().to_string());
            a.push("--force".into());
        }
        if let Some(m) = &out.mesh {
            flag(a, "--export-mesh", m.display().to_string());
            // The slicer's default voxel (twice the pixel), from the panel's pixel also when
            // the printer's display sets the slices' pixel.
            flag(a, "--mesh-voxel", (2.0 * self.pixel_size).to_string());
        }
        a.extend(self.extra.split_whitespace().map(OsString::from));
    }
}

/// What a finished run reports.
#[derive(Debug)]
pub struct Finished {
    /// The slicer's summary (manifest, mesh report).
    pub summary: slicer::Summary,
    /// The painted field's grid file, when the field was painted.
    pub field: Option<PathBuf>,
    /// E/E_s the foam was graded over (min, max).
    pub e_range: (f64, f64),
    /// The flags it ran with (what `slicer` would be given for the same run).
    pub argv: Vec<OsString>,
}

/// What the job needs of the painting.
pub struct PaintedInput {
    /// The validated model the painting lives on.
    pub bvh: Arc<MeshBvh>,
    /// E/E_s per vertex.
    pub values: Vec<f32>,
}

/// The painted field's part of a job: extend it, save it to `header`.
pub struct FieldJob {
    /// The painting.
    pub input: PaintedInput,
    /// How to extend it.
    pub options: ExtendOptions,
    /// Where the grid goes (`foam::field` header; its data beside it).
    pub header: PathBuf,
}

/// A whole job: the slicer's flags and, when painted, the field to write first (the flags
/// then name its header).
pub struct JobSpec {
    /// The slicer's flags, model first.
    pub argv: Vec<OsString>,
    /// The painted field, when the flags read one.
    pub field: Option<FieldJob>,
    /// Small input files the flags read, written first: (path, text), e.g. the load case a
    /// panel built from picked regions (`--loads`).
    pub files: Vec<(PathBuf, String)>,
}

impl JobSpec {
    /// Writes [`Self::files`] (creating their directories); an error names the file.
    pub fn write_files(&self) -> Result<(), String> {
        for (p, text) in &self.files {
            if let Some(dir) = p.parent() {
                std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
            }
            std::fs::write(p, text).map_err(|e| format!("{}: {e}", p.display()))?;
        }
        Ok(())
    }
}

/// A job on its background thread.
pub struct Job {
    /// The slicer's progress and cancel flag.
    pub control: slicer::Control,
    stage: Arc<Mutex<String>>,
    handle: Option<JoinHandle<Result<Finished, String>>>,
}

impl Job {
    /// Starts the job on its own thread; `on_change` is called when its stage changes
    /// (to wake the UI).
    pub fn start(spec: JobSpec, on_change: impl Fn() + Send + 'static) -> Job {
        let control = slicer::Control::default();
        let stage = Arc::new(Mutex::new(String::from("starting")));
        let (c, st) = (control.clone(), stage.clone());
        let handle = std::thread::spawn(move || {
            let say = |s: &str| {
                if let Ok(mut g) = st.lock() {
                    *g = s.to_string();
                }
                on_change();
            };
            let result = run_job(spec, &c, &say);
            say(if result.is_ok() { "done" } else { "stopped" });
            result
        });
        Job {
            control,
            stage,
            handle: Some(handle),
        }
    }

    /// The stage it is in and its fraction done (0..=1).
    pub fn progress(&self) -> (String, f32) {
        let stage = self.stage.lock().map(|s| s.clone()).unwrap_or_default();
        let total = self.control.total.load(Ordering::SeqCst);
        let done = self.control.done.load(Ordering::SeqCst);
        let f = if total == 0 {
            0.0
        } else {
            done as f32 / total as f32
        };
        (stage, f.clamp(0.0, 1.0))
    }

    /// Asks it to stop.
    pub fn cancel(&self) {
        self.control.cancel.store(true, Ordering::SeqCst);
    }

    /// Its result once it has finished (then only once); None while it runs.
    pub fn poll(&mut self) -> Option<Result<Finished, String>> {
        if !self.handle.as_ref()?.is_finished() {
            return None;
        }
        let h = self.handle.take()?;
        Some(
            h.join().unwrap_or_else(|_| {
                Err("the job's thread panicked (a bug: please report it)".into())
            }),
        )
    }
}

/// The job's stages, in order, on the calling thread ([`Job::start`] runs it on its own):
/// the field extended and saved (when painted), the flags parsed and checked by the slicer's
/// own parser, the slicer's `run_with`.
pub fn run_job(
    spec: JobSpec,
    control: &slicer::Control,
    say: &dyn Fn(&str),
) -> Result<Finished, String> {
    spec.write_files()?;
    let field = match spec.field {
        Some(f) => {
            say("extending the painted field into the volume");
            Some(write_field(f, &control.cancel)?)
        }
        None => None,
    };
    let args = parse(&spec.argv)?;
    let e_range = match args.modulus_field().map_err(|e| e.to_string())? {
        Some(f) => f.range(),
        None => (f64::NAN, f64::NAN),
    };
    say("slicing");
    let summary = slicer::run_with(&args, control).map_err(|e| e.to_string())?;
    Ok(Finished {
        summary,
        field,
        e_range,
        argv: spec.argv,
    })
}

/// Extends the painted field into the volume and saves it where the job's flags read it;
/// returns the header's path.
pub fn write_field(f: FieldJob, cancel: &std::sync::atomic::AtomicBool) -> Result<PathBuf, String> {
    let grid =
        extend(&f.input.bvh, &f.input.values, &f.options, cancel).map_err(|e| e.to_string())?;
    if let Some(dir) = f.header.parent() {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    grid.save(&f.header)
        .map_err(|e| format!("{}: {e}", f.header.display()))?;
    Ok(f.header)
}

/// The slicer's parser and checks on a flag list.
pub fn parse(argv: &[OsString]) -> Result<slicer::Args, String> {
    let args = slicer::Args::from_args(argv.iter().cloned())
        .map_err(|e| e.render().to_string().trim().to_string())?;
    args.check().map_err(|e| e.to_string())?;
    Ok(args)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_settings_are_the_command_lines_flags() {
        let s = FoamSettings {
            grading: Grading::Crust,
            ..FoamSettings::default()
        };
        let out = Outputs {
            dir: "out".into(),
            ..Outputs::default()
        };
        let args = s.args(Path::new("m.stl"), None, &out).expect("parses");
        assert_eq!(args.foam_crust, Some(0.1));
        assert_eq!(args.foam_modulus, Some(0.01));
        assert_eq!(args.output.as_deref(), Some(Path::new("out")));
        // A value the slicer's checks refuse is refused here, with its message.
        let bad = FoamSettings {
            pixel_size: 0.0,
            ..FoamSettings::default()
        };
        let e = bad.args(Path::new("m.stl"), None, &out);
        assert!(
            e.as_ref().is_err_and(|e| e.contains("--pixel-size")),
            "{e:?}"
        );
        let junk = FoamSettings {
            extra: "--no-such-flag".into(),
            ..FoamSettings::default()
        };
        assert!(junk.args(Path::new("m.stl"), None, &out).is_err());
    }
}
