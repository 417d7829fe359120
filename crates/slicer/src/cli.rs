//! Every command-line flag, with its help text, in one place.

use crate::SliceError;
use clap::{Parser, ValueEnum};
use geom::io::Units;
use std::path::PathBuf;

/// Slices a triangle mesh (OBJ, STL, glTF/GLB or 3MF, in millimetres) into an 8-bit PNG stack
/// for mask-based printers (SLA/DLP/LCD), with a JSON manifest. Grey levels are each pixel's
/// inside coverage (supersampled), so edges are anti-aliased and areas exact to sub-pixel level.
#[derive(Parser, Debug, Clone)]
#[command(name = "slicer", version, about, long_about = None, allow_negative_numbers = true)]
pub struct Args {
    /// The model file (.obj, .stl, .gltf, .glb or .3mf).
    pub model: PathBuf,

    /// What fills the inside of the part: `solid`, or `foam` (a procedural Voronoi open-cell
    /// foam, no skin yet). tpms, octet and frame infills join as their methods land.
    #[arg(long, value_enum, default_value_t = Infill::Solid)]
    pub infill: Infill,

    /// Foam: coarse cell size in mm (2–5); each cell holds at least one seed.
    #[arg(long, default_value_t = 5.0, value_name = "MM")]
    pub foam_cell: f32,

    /// Foam: beam radius τ in mm.
    #[arg(long, default_value_t = 0.25, value_name = "MM")]
    pub foam_radius: f32,

    /// Foam: seeds per mm³ (default and minimum: one per coarse cell, 1/cell³).
    #[arg(long, value_name = "SEEDS_PER_MM3", conflicts_with = "foam_modulus")]
    pub foam_density: Option<f32>,

    /// Foam: target Young's modulus relative to the printed material's, E/E_s; the density
    /// comes from the shipped calibration table (assets/foam_modulus_table.json) at the
    /// table's beam radius τ_min, which then replaces --foam-radius.
    #[arg(long, value_name = "REL")]
    pub foam_modulus: Option<f64>,

    /// Foam: what holds the surface. `none`: the foam is cut by the surface; `skin`: a solid
    /// skin of --skin-mm under it (no drain holes yet: SLA resin stays inside).
    #[arg(long, value_enum, default_value_t = Frame::None)]
    pub frame: Frame,

    /// Skin thickness in mm for --frame skin.
    #[arg(long, default_value_t = 0.8, value_name = "MM")]
    pub skin_mm: f32,

    /// Seed of the foam's random field (same seed, same foam).
    #[arg(long, default_value_t = 1, value_name = "N")]
    pub seed: u32,

    /// Layer height in mm; each slice samples the middle of its layer.
    #[arg(long, default_value_t = 0.05, value_name = "MM")]
    pub layer_height: f64,

    /// Pixel size in mm (x and y).
    #[arg(long, default_value_t = 0.05, value_name = "MM")]
    pub pixel_size: f64,

    /// Samples per pixel along each axis for the grey-level coverage (4 = 4×4).
    #[arg(long, default_value_t = 4, value_name = "N")]
    pub supersample: usize,

    /// Output directory (default: `<model name>-slices` in the current directory). It is
    /// replaced only when the new stack is complete, and only if it holds nothing but slices.
    #[arg(long, short, value_name = "DIR")]
    pub output: Option<PathBuf>,

    /// Units of the file's numbers (mm, cm, m, in, ft, um); default: the format's own rule
    /// (OBJ and STL are taken as mm, glTF as metres, 3MF as it declares).
    #[arg(long, value_parser = parse_units, value_name = "UNIT")]
    pub units: Option<Units>,

    /// Apply the safe repairs: drop zero-area faces, flip an inside-out mesh.
    #[arg(long)]
    pub repair: bool,

    /// Slice a mesh with holes anyway (results near the holes may be wrong).
    #[arg(long)]
    pub allow_open: bool,

    /// No progress bar or summary.
    #[arg(long, short)]
    pub quiet: bool,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Frame {
    /// No frame.
    None,
    /// A solid skin under the surface.
    Skin,
}

#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Infill {
    /// The whole inside is solid material.
    Solid,
    /// A Voronoi open-cell foam of constant density (Martínez et al. 2016).
    Foam,
}

impl Infill {
    pub fn name(self) -> &'static str {
        match self {
            Infill::Solid => "solid",
            Infill::Foam => "foam",
        }
    }
}

fn parse_units(s: &str) -> Result<Units, String> {
    Units::parse(s).ok_or_else(|| format!("unknown unit {s:?} (use mm, cm, m, in, ft or um)"))
}

impl Args {
    /// Arguments as the command line would give them (for scripts and tests).
    pub fn from_args<I: IntoIterator<Item = T>, T: Into<std::ffi::OsString> + Clone>(
        args: I,
    ) -> Result<Args, clap::Error> {
        Args::try_parse_from(
            std::iter::once("slicer".into()).chain(args.into_iter().map(Into::into)),
        )
    }

    /// Rejects values no printer can use, before any work is done.
    pub fn check(&self) -> Result<(), SliceError> {
        let positive = |name: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(SliceError::Option(format!(
                    "--{name} must be a positive number of mm, got {v}"
                )))
            }
        };
        positive("layer-height", self.layer_height)?;
        positive("pixel-size", self.pixel_size)?;
        if self.frame == Frame::Skin && !(self.skin_mm > 0.0 && self.skin_mm.is_finite()) {
            return Err(SliceError::Option(format!(
                "--skin-mm must be a positive number of mm, got {}",
                self.skin_mm
            )));
        }
        if self.infill == Infill::Foam {
            self.foam_params()?
                .check()
                .map_err(|e| SliceError::Option(e.to_string()))?;
        }
        if !(1..=16).contains(&self.supersample) {
            return Err(SliceError::Option(format!(
                "--supersample must be 1 to 16, got {}",
                self.supersample
            )));
        }
        Ok(())
    }

    /// The foam's parameters from the flags (the modulus through the calibration table).
    pub fn foam_params(&self) -> Result<foam::FoamParams, SliceError> {
        let (radius, density) = match self.foam_modulus {
            Some(e) => {
                let t = foam::table::ModulusTable::shipped();
                let rho = t
                    .density_for(e)
                    .map_err(|e| SliceError::Option(format!("--foam-modulus: {e}")))?;
                (t.tau_min, rho)
            }
            None => (
                self.foam_radius,
                self.foam_density.unwrap_or(1.0 / self.foam_cell.powi(3)),
            ),
        };
        Ok(foam::FoamParams {
            cell: self.foam_cell,
            radius,
            density,
            seed: self.seed,
            period: None,
        })
    }

    pub fn output_dir(&self) -> PathBuf {
        self.output.clone().unwrap_or_else(|| {
            let stem = self
                .model
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_else(|| "model".into());
            PathBuf::from(format!("{stem}-slices"))
        })
    }
}
