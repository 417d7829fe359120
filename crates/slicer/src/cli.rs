//! Every command-line flag, with its help text, in one place.

use crate::SliceError;
use clap::{Parser, ValueEnum};
use foam::field::{DepthFn, ModulusField, ModulusGrid};
use foam::table::ModulusTable;
use geom::io::Units;
use std::path::PathBuf;

/// Slices a triangle mesh (OBJ, STL, glTF/GLB or 3MF, in millimetres) into an 8-bit PNG stack
/// for mask-based printers (SLA/DLP/LCD), with a JSON manifest. Grey levels are each pixel's
/// inside coverage (supersampled), so edges are anti-aliased and areas exact to sub-pixel level.
#[derive(Parser, Debug, Clone)]
#[command(
    name = "slicer",
    version,
    about,
    long_about = None,
    allow_negative_numbers = true,
    after_help = "Sharded runs (docs/sharding.md): `slicer MODEL [options] --shard K/N -o SHARD` on each machine, then `slicer decide SHARD... -o decisions.json` (serial, small), `slicer finish SHARD -d decisions.json -o FINISHED` on each machine, and `slicer merge FINISHED... -o DIR [--sl1 FILE]` (`slicer decide|finish|merge --help`)."
)]
pub struct Args {
    /// The model file (.obj, .stl, .gltf, .glb or .3mf).
    pub model: PathBuf,

    /// What fills the inside of the part: `foam` (a procedural Voronoi open-cell foam of
    /// controlled stiffness), `solid`, `schwarz-p` (the Schwarz P solid {F < 0} of
    /// --schwarz-period, half of the volume), or `frame` (a shell and struts optimised for
    /// the stiffness under unknown loads, of --material-fraction; report.json and
    /// history.csv beside the slices), `octet` or `tpms` (both designed for --loads).
    #[arg(long, value_enum, default_value_t = Infill::Foam)]
    pub infill: Infill,

    /// Frame: the printed material (shell and struts) as a share of the part's volume, in
    /// (0, 1). It must exceed the frame at its thinnest printable beams (0.4 mm radius, a
    /// 0.8 mm shell over the whole surface: already 19 % of the embedded 60 mm spot, and
    /// 30.5 % with its 200 sites' struts): a small part needs a larger share or fewer
    /// --frame-sites.
    #[arg(long, default_value_t = 0.35, value_name = "FRACTION")]
    pub material_fraction: f64,

    /// Frame: sites (nodes) of the initial frame, on the surface and inside.
    #[arg(long, default_value_t = 200, value_name = "N")]
    pub frame_sites: usize,

    /// Frame: the element budget of the voxel FEM (fem's judge) that compares the printed
    /// solid with a uniformly hollowed part of the same volume (report.json's `voxel_fem`,
    /// the paper's Table 2): elements of the part's box at the finest resolution. The judge
    /// picks its voxel from the thinnest wall (2 elements across the 2 r̲ struts and shell)
    /// and coarsens it to this budget when it must, saying so (`resolved`, `note`); it also
    /// solves at twice the voxel and reports both. At least 1000.
    #[arg(long, default_value_t = 1_500_000, value_name = "N")]
    pub frame_fem_elements: usize,

    /// Frame: how many of the random loads the voxel FEM applies to both solids (the ones
    /// that deform the uniform and the optimised frame most, then the first others); each is
    /// one solve of each solid at each resolution. At least 1.
    #[arg(long, default_value_t = 4, value_name = "N")]
    pub frame_fem_loads: usize,

    /// Octet and TPMS: the load case (supports, loads, materials; the JSON of
    /// `fem::loadcase`) the octet cells' wall thicknesses or the TPMS channel are designed
    /// for. Required with --infill octet and --infill tpms (TPMS: materials[0] the print,
    /// materials[1] the injected resin; PLA and epoxy when absent). Octet: its regions
    /// select the faces of the super-element grid (cubes of w mm anchored on the lattice, not
    /// on the part's surface): give them a margin of w.
    #[arg(long, value_name = "FILE")]
    pub loads: Option<PathBuf>,

    /// Octet: the target volume fraction of the cells (eq. 9), in (0, 1]; the shell comes on
    /// top (report.json's `volume_fraction` is the printed solid's share of the part).
    #[arg(long, default_value_t = 0.45, value_name = "FRACTION")]
    pub volume_fraction: f64,

    /// Octet: the finest octahedron's horizontal and vertical axial lengths w,h in mm; h/w
    /// must be at least tan 45° = 1 (eq. 2) so that no cavity face overhangs.
    #[arg(long, value_name = "W,H", value_parser = parse_pair, default_value = "2,4")]
    pub octet_cell: [f64; 2],

    /// Octet: discrete wall-thickness levels from solid to empty (Fig. 4), at least 2.
    #[arg(long, default_value_t = 6, value_name = "N")]
    pub octet_levels: usize,

    /// Octet: the minimum printable wall T_min in mm between two cavities, measured normal
    /// to their faces (eq. 17–18: each cell keeps T_min/2 along every face normal; cells
    /// thinner merge into their parent or are raised).
    #[arg(long, default_value_t = 0.4, value_name = "MM")]
    pub octet_min_wall: f64,

    /// Octet: the longest bridge ε_max in mm the printer spans (eq. 3–4: cavities under an
    /// overhanging part of the surface stay below it).
    #[arg(long, default_value_t = 5.0, value_name = "MM")]
    pub octet_bridge: f64,

    /// Octet: the shell's thickness under the surface, mm (0: none).
    #[arg(long, default_value_t = 0.8, value_name = "MM")]
    pub octet_shell: f64,

    /// TPMS: the triply periodic surface the injection channel follows.
    #[arg(long, value_enum, default_value_t = TpmsSurface::SchwarzP)]
    pub tpms_surface: TpmsSurface,

    /// TPMS: α, the smallest period in mm (eq. 2: P = α/ρ^(1/3) from the solid part's
    /// normalised von Mises stress ρ under --loads).
    #[arg(long, default_value_t = 8.0, value_name = "MM")]
    pub tpms_alpha: f32,

    /// TPMS: the channel's width W₀ in mm (the paper's smallest width resin flows through).
    #[arg(long, default_value_t = 2.0, value_name = "MM")]
    pub tpms_width: f32,

    /// TPMS: voxels along the part's longest side in the FEM of the solid part (the stress
    /// that sets the initial periods, eq. 2) and of the map the rounds steer by (the paper:
    /// 70). At least 4.
    #[arg(long, default_value_t = 40, value_name = "N")]
    pub tpms_fem_voxels: usize,

    /// TPMS: most rounds of Algorithm 1 after the initial design (each one judge of the
    /// injected part; widths rise by 2 mm where the stress exceeds the yield, up to P/2 − 0.8
    /// mm, and the periods of weak and strong regions lengthen, eq. 10; a round is kept only
    /// when it lowers the stress). 0 keeps the initial design (after the connectivity and
    /// self-support steps).
    #[arg(long, default_value_t = 6, value_name = "N")]
    pub tpms_width_rounds: usize,

    /// TPMS: the judge of each round and of the uniform channel it is compared with
    /// (report.json's `judge`): elements of the part's box at the finest resolution. It
    /// resolves the shell and the channel walls 3 elements across (h = 0.267 mm for 0.8 mm
    /// walls) and reads the print's and the channel's stress on their own; a part too big
    /// for this budget is judged coarser and the report says so (`judge.resolved`,
    /// `judge_note`). A round takes about a minute on 2 cores (spot at 45 mm, the torus at
    /// 150 mm), up to three where the walls fall under one element across (spot at 150 mm).
    /// At least 1000.
    #[arg(long, default_value_t = 1_500_000, value_name = "N")]
    pub tpms_judge_elements: usize,

    /// Schwarz P infill: its period, mm.
    #[arg(long, default_value_t = 5.0, value_name = "MM")]
    pub schwarz_period: f32,

    /// Foam: coarse cell size in mm (2–5); each cell holds at least one seed.
    #[arg(long, default_value_t = 5.0, value_name = "MM")]
    pub foam_cell: f32,

    /// Foam: beam radius τ in mm (default 0.25). Given without --foam-density, the foam has
    /// one seed per coarse cell; a modulus (the default) sets τ = τ_min from the table instead.
    #[arg(long, value_name = "MM", conflicts_with_all = ["foam_modulus", "foam_field", "foam_crust"])]
    pub foam_radius: Option<f32>,

    /// Foam: a constant seed density in seeds per mm³ (at least one per coarse cell,
    /// 1/cell³), with --foam-radius as the beam radius; replaces the modulus.
    #[arg(long, value_name = "SEEDS_PER_MM3", conflicts_with_all = ["foam_modulus", "foam_field", "foam_crust"])]
    pub foam_density: Option<f32>,

    /// Foam: target Young's modulus relative to the printed material's, E/E_s (default
    /// 0.01 when neither --foam-density nor --foam-field is given). The density comes from the
    /// shipped calibration table (assets/foam_modulus_table.json) at the table's beam radius
    /// τ_min, which then replaces --foam-radius. With --foam-crust, the core's modulus.
    #[arg(long, value_name = "REL")]
    pub foam_modulus: Option<f64>,

    /// Foam: graded E/E_s from a grid file: a JSON header (`dims`, `origin_mm`,
    /// `spacing_mm`, `data`) naming a raw little-endian f32 file of cell-centred values, x
    /// fastest; trilinear, clamped at the border. Every value must be printable.
    #[arg(long, value_name = "FILE", conflicts_with = "foam_modulus")]
    pub foam_field: Option<PathBuf>,

    /// Foam: dense crust, light core — E/E_s at the surface, falling (log-linearly) to
    /// --foam-modulus at --foam-crust-mm under it.
    #[arg(long, value_name = "REL", conflicts_with = "foam_field")]
    pub foam_crust: Option<f64>,

    /// Depth in mm over which --foam-crust falls to the core's modulus.
    #[arg(long, default_value_t = 3.0, value_name = "MM")]
    pub foam_crust_mm: f32,

    /// Foam: what holds the outside of the part. `foam`: the Voronoi faces are kept in a
    /// shell of beams under the surface (Martínez et al. §5.3, their "object frame"),
    /// flexible and open; `solid`: a solid skin of --skin-mm with --drain-holes; `none`: the
    /// foam is cut by the surface.
    #[arg(long, value_enum, default_value_t = Skin::Foam)]
    pub skin: Skin,

    /// Skin thickness in mm for --skin solid.
    #[arg(long, default_value_t = 0.8, value_name = "MM")]
    pub skin_mm: f32,

    /// Drain holes through the skin (--skin solid), so SLA resin leaves the foam: 0, 1 (at
    /// the lowest point of the surface) or 2 (also at the highest, for air).
    #[arg(long, default_value_t = 2, value_name = "N")]
    pub drain_holes: usize,

    /// Drain hole diameter, mm.
    #[arg(long, default_value_t = 2.0, value_name = "MM")]
    pub drain_mm: f32,

    /// Printer bed (build volume) in mm, X,Y,Z: a part (with its supports) larger than it is
    /// refused. Checked only against a printer: with this option, or with --sl1 (the
    /// printer's display; this option then sets only the height, 150 mm by default); a
    /// plain PNG stack is printer-agnostic.
    #[arg(long, value_parser = parse_triple, value_name = "X,Y,Z")]
    pub bed_mm: Option<[f64; 3]>,

    /// What holds an island of the infill that starts in mid-air inside the part: `pillar`
    /// (a vertical pillar of the beam's radius down to the nearest structure below, so the
    /// structure is kept) or `drop` (the island is removed, slice by slice from the bottom).
    #[arg(long, value_enum, default_value_t = IslandPolicy::Pillar)]
    pub islands: IslandPolicy,

    /// SLA supports built into the slices: `auto` (default) adds them when the part has
    /// regions that start in mid-air or surfaces that overhang beyond --support-angle — heads
    /// on the downward-facing points and at every island, tapered from a 0.4 mm tip to 1 mm
    /// pillars down to a 2 mm pad, long pillars braced, the part lifted by --support-lift
    /// (PrusaSlicer's SLA defaults); `none`: no supports, and the summary names the regions
    /// that start in mid-air.
    #[arg(long, value_enum, value_name = "auto|none")]
    pub supports: Option<SupportMode>,

    /// Downward-facing surfaces flatter than this (degrees from horizontal) get supports.
    #[arg(long, default_value_t = 45.0, value_name = "DEG")]
    pub support_angle: f64,

    /// How far the supports lift the part above the plate, mm (rounded up to whole layers).
    #[arg(long, default_value_t = 5.0, value_name = "MM")]
    pub support_lift: f64,

    /// Orientation: rotations about x, then y, then z, in degrees, applied to the model
    /// before slicing (the part then rests on the bed at its lowest point).
    #[arg(long, value_parser = parse_triple, default_value = "0,0,0", value_name = "X,Y,Z")]
    pub rotate: [f64; 3],

    /// Also write a Prusa SL1/SL1S archive for --printer: the slices are made on the
    /// printer's display grid (X along its long side, as PrusaSlicer's bed), the part
    /// centred, and stored as the panel shows them (portrait, mirrored), with config.ini,
    /// prusaslicer.ini and thumbnails; readable by the printer, PrusaSlicer and UVtools.
    #[arg(long, value_name = "FILE.sl1", conflicts_with = "pixel_size")]
    pub sl1: Option<PathBuf>,

    /// The printer of --sl1: `sl1` (Original Prusa SL1: 2560 × 1440 pixels of 0.04725 mm,
    /// a 120.96 × 68.04 mm display) or `sl1s` (SL1S SPEED: 2560 × 1620 pixels of 0.05 mm,
    /// 128 × 81 mm; name the file .sl1s, as its firmware lists).
    #[arg(long, value_enum, default_value_t = crate::sl1::Printer::Sl1, requires = "sl1")]
    pub printer: crate::sl1::Printer,

    /// Replace an existing --sl1 archive or --export-mesh file (never the input model).
    #[arg(long)]
    pub force: bool,

    /// Also write each slice's contours as SVG polylines in model millimetres (x and y as
    /// the manifest places them), for SLS and inspection.
    #[arg(long)]
    pub svg: bool,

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

    /// Count the foam's samples on the GPU (wgpu over Vulkan/Metal/DX12; lavapipe in
    /// software), tiles near the skin staying on the CPU. Without an adapter the CPU is
    /// used, saying so.
    #[arg(long, conflicts_with = "cpu")]
    pub gpu: bool,

    /// Compute on the CPU only (the default: on 2 cores it beats a software GPU).
    #[arg(long)]
    pub cpu: bool,

    /// Also write the printed part (the infill and its skin; no SLA supports) as a watertight
    /// mesh, `.stl`, `.3mf` or `.obj`, for slicing in PrusaSlicer, Cura or Orca: sampled on a
    /// voxel grid of --mesh-voxel and meshed layer by layer (memory stays flat).
    #[arg(long, value_name = "FILE")]
    pub export_mesh: Option<PathBuf>,

    /// Voxel size of --export-mesh, mm (default: twice --pixel-size).
    #[arg(long, value_name = "MM")]
    pub mesh_voxel: Option<f64>,

    /// Refuse an --export-mesh estimated above this many triangles (estimated from a few
    /// layers before any work).
    #[arg(long, default_value_t = 30_000_000, value_name = "N")]
    pub max_triangles: usize,

    /// With --export-mesh: write only the mesh, no PNG stack.
    #[arg(long, requires = "export_mesh")]
    pub no_slices: bool,

    /// TPMS: also write the injected volume (the channel and the bores of its entry holes
    /// and air vents, inside the part) as a watertight mesh, `.stl`, `.3mf` or `.obj`,
    /// sampled as --export-mesh is (--mesh-voxel); written once the channel is designed.
    #[arg(long, value_name = "FILE")]
    pub export_injected: Option<PathBuf>,

    /// Write only slices A to B − 1 (0-based, B excluded) as a shard of a run spread over
    /// machines: their raw layers (`raw_%05d.png`: what the infill prints, before anything
    /// holds it), their summaries and `shard.json` (the range, a hash of the model and of
    /// every option that changes the output, every file's SHA-256). Then `slicer decide`,
    /// `slicer finish` and `slicer merge` make the stack a one-process run writes, byte for
    /// byte. See docs/sharding.md.
    #[arg(long, value_parser = parse_range, value_name = "A..B", conflicts_with = "shard")]
    pub slices: Option<(usize, usize)>,

    /// Write shard K of N (K from 0): the K-th of N ranges of slices of about equal work
    /// (estimated from the part's section areas, the same on every machine), as --slices
    /// does. For batch engines: `--shard $SLURM_ARRAY_TASK_ID/$SLURM_ARRAY_TASK_COUNT` or
    /// `--shard $JOB_COMPLETION_INDEX/N` (docs/sharding.md).
    #[arg(long, value_parser = parse_shard, value_name = "K/N")]
    pub shard: Option<(usize, usize)>,

    /// No progress bar or summary.
    #[arg(long, short)]
    pub quiet: bool,
}

/// What becomes of the infill's islands, regions that start in mid-air inside the part
/// (`--islands`).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum IslandPolicy {
    /// A pillar down to the nearest structure below.
    Pillar,
    /// Removed (bottom-up island filtering).
    Drop,
}

/// Whether SLA supports are built into the stack (`--supports`).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SupportMode {
    /// Supports where the part needs them.
    Auto,
    /// No supports.
    None,
}

/// What holds the outside of a foam-filled part (`--skin`).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skin {
    /// Nothing: the foam is cut by the surface.
    None,
    /// A solid skin under the surface, with drain holes.
    Solid,
    /// The foam's own skin (the paper's object frame): Voronoi faces kept under the surface.
    Foam,
}

/// The interior structure (`--infill`): each is a `geom::infill::Infill` (see `infills`).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Infill {
    /// The whole inside is solid material.
    Solid,
    /// A Voronoi open-cell foam of constant density (Martínez et al. 2016).
    Foam,
    /// The Schwarz P solid of `geom::field::SchwarzP` (any `geom::Field` can be an infill).
    SchwarzP,
    /// A global-stiffness frame under unknown loads (Wang et al. 2016): a shell of adaptive
    /// thickness and interior struts, optimised for λ*_min.
    Frame,
    /// Self-supporting octahedra and tetrahedra with cavities whose walls follow the stress
    /// of --loads (Wang et al. 2023), at --volume-fraction: report.json, history.csv and
    /// history.png beside the slices.
    Octet,
    /// A hollow print around a graded TPMS injection channel (Yan et al.): its period follows
    /// the stress of --loads (eq. 2), its widths and periods the rounds on fem's judge;
    /// report.json, history.csv, history.png and stress.json (the output's von Mises stress
    /// off the supports and loads per design voxel) beside the slices.
    Tpms,
}

/// The surface of `--infill tpms` (`--tpms-surface`).
#[derive(ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum TpmsSurface {
    /// Schwarz P (the paper's).
    SchwarzP,
    /// The gyroid.
    Gyroid,
    /// The Schwarz diamond.
    Diamond,
}

fn parse_pair(s: &str) -> Result<[f64; 2], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| x.trim().parse::<f64>().map_err(|e| format!("{x:?}: {e}")))
        .collect::<Result<_, _>>()?;
    match v[..] {
        [w, h] => Ok([w, h]),
        _ => Err(format!("expected W,H (two numbers), got {s:?}")),
    }
}

fn parse_triple(s: &str) -> Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|x| {
            x.trim()
                .parse::<f64>()
                .map_err(|_| format!("{x:?} is not a number"))
        })
        .collect::<Result<_, _>>()?;
    match v[..] {
        [a, b, c] if v.iter().all(|x| x.is_finite()) => Ok([a, b, c]),
        _ => Err(format!("expected three numbers X,Y,Z, got {s:?}")),
    }
}

fn parse_range(s: &str) -> Result<(usize, usize), String> {
    let (a, b) = s
        .split_once("..")
        .ok_or_else(|| format!("expected a range A..B of slices, got {s:?}"))?;
    let num = |x: &str| {
        x.trim()
            .parse::<usize>()
            .map_err(|_| format!("{x:?} is not a slice index in {s:?}"))
    };
    let (a, b) = (num(a)?, num(b)?);
    if b <= a {
        return Err(format!(
            "the range {s:?} is empty or reversed: B must exceed A"
        ));
    }
    Ok((a, b))
}

fn parse_shard(s: &str) -> Result<(usize, usize), String> {
    let (k, n) = s
        .split_once('/')
        .ok_or_else(|| format!("expected K/N (shard K of N, K from 0), got {s:?}"))?;
    let num = |x: &str| {
        x.trim()
            .parse::<usize>()
            .map_err(|_| format!("{x:?} is not a whole number in {s:?}"))
    };
    let (k, n) = (num(k)?, num(n)?);
    if n == 0 || k >= n {
        return Err(format!(
            "shard {s:?}: K must be 0 to N − 1, and N at least 1"
        ));
    }
    Ok((k, n))
}

fn parse_units(s: &str) -> Result<Units, String> {
    Units::parse(s).ok_or_else(|| format!("unknown unit {s:?} (use mm, cm, m, in, ft or um)"))
}

/// `slicer decide`: step 2 of a sharded run, serial, over the shards' summaries only.
#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "slicer decide",
    version,
    about = "Decides what holds every layer of a sharded run — pillars and supports, top down, or the islands dropped, bottom up — from the summaries the shards wrote (kilobytes to megabytes, not their layers), into one decisions file for `slicer finish`. Refuses shards of different runs, gaps, overlaps and any file that differs from what its shard wrote, naming it."
)]
pub struct DecideArgs {
    /// The shards' output directories (`slicer MODEL --shard K/N -o DIR`), in any order.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,

    /// The decisions file to write (replaced only when complete).
    #[arg(long, short, value_name = "FILE")]
    pub output: PathBuf,

    /// No summary line.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `slicer finish`: step 3 of a sharded run, one shard.
#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "slicer finish",
    version,
    about = "Renders one shard's final slices (PNG, and the SL1 archive's layers when the run has a printer) from its raw layers and the decisions of `slicer decide`, in parallel with the other shards; `slicer merge` then only checks and collects them."
)]
pub struct FinishArgs {
    /// The shard's directory (`slicer MODEL --shard K/N -o DIR`).
    #[arg(value_name = "SHARD_DIR")]
    pub shard: PathBuf,

    /// The decisions file of `slicer decide`.
    #[arg(long, short, value_name = "FILE")]
    pub decisions: PathBuf,

    /// Where the finished shard goes (a new directory, not the shard's own).
    #[arg(long, short, value_name = "DIR")]
    pub output: PathBuf,

    /// Also write each slice's contours as SVG.
    #[arg(long)]
    pub svg: bool,

    /// No progress bar or summary.
    #[arg(long, short)]
    pub quiet: bool,
}

/// `slicer merge`: assembles the shards of one run into its stack, manifest and archive.
#[derive(clap::Parser, Debug, Clone)]
#[command(
    name = "slicer merge",
    version,
    about = "Assembles the finished shards of `slicer finish` into the stack, manifest and SL1 archive a one-process run writes (byte for byte), checking every file against the hash its shard recorded; given the raw shards of `slicer MODEL --shard K/N` instead, it decides and finishes them here first (serially). Refuses shards of different runs, gaps, overlaps, a file that differs, and an output that is, holds or lies inside an input shard, naming them."
)]
pub struct MergeArgs {
    /// The finished shards' directories (or the raw shards'), in any order.
    #[arg(required = true, value_name = "SHARD_DIR")]
    pub shards: Vec<PathBuf>,

    /// Where the stack goes (replaced only when complete, and only if it holds nothing but
    /// slices; never an input shard).
    #[arg(long, short, value_name = "DIR")]
    pub output: PathBuf,

    /// Also write the SL1/SL1S archive (the shards must have been made with --sl1).
    #[arg(long, value_name = "FILE.sl1")]
    pub sl1: Option<PathBuf>,

    /// Replace an existing --sl1 archive.
    #[arg(long)]
    pub force: bool,

    /// Also write each slice's contours as SVG (finished shards must have been finished with
    /// --svg).
    #[arg(long)]
    pub svg: bool,

    /// No progress bar or summary.
    #[arg(long, short)]
    pub quiet: bool,
}

impl DecideArgs {
    /// Arguments as the command line would give them after `decide`.
    pub fn from_args<I: IntoIterator<Item = T>, T: Into<std::ffi::OsString> + Clone>(
        args: I,
    ) -> Result<DecideArgs, clap::Error> {
        DecideArgs::try_parse_from(
            std::iter::once("slicer decide".into()).chain(args.into_iter().map(Into::into)),
        )
    }
}

impl FinishArgs {
    /// Arguments as the command line would give them after `finish`.
    pub fn from_args<I: IntoIterator<Item = T>, T: Into<std::ffi::OsString> + Clone>(
        args: I,
    ) -> Result<FinishArgs, clap::Error> {
        FinishArgs::try_parse_from(
            std::iter::once("slicer finish".into()).chain(args.into_iter().map(Into::into)),
        )
    }
}

impl MergeArgs {
    /// Arguments as the command line would give them after `merge`.
    pub fn from_args<I: IntoIterator<Item = T>, T: Into<std::ffi::OsString> + Clone>(
        args: I,
    ) -> Result<MergeArgs, clap::Error> {
        MergeArgs::try_parse_from(
            std::iter::once("slicer merge".into()).chain(args.into_iter().map(Into::into)),
        )
    }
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
        if self.skin == Skin::Solid && !(self.skin_mm > 0.0 && self.skin_mm.is_finite()) {
            return Err(SliceError::Option(format!(
                "--skin-mm must be a positive number of mm, got {}",
                self.skin_mm
            )));
        }
        if let Some(v) = self.mesh_voxel
            && !(v.is_finite() && v >= 1e-3)
        {
            return Err(SliceError::Option(format!(
                "--mesh-voxel must be at least 0.001 mm, got {v}"
            )));
        }
        if let Some(p) = &self.export_mesh {
            let ext = p.extension().map(|e| e.to_string_lossy().to_lowercase());
            if !matches!(ext.as_deref(), Some("stl" | "3mf" | "obj")) {
                return Err(SliceError::Option(format!(
                    "--export-mesh {}: unknown mesh extension; use .stl, .3mf or .obj",
                    p.display()
                )));
            }
        }
        if !(self.material_fraction > 0.0 && self.material_fraction < 1.0) {
            return Err(SliceError::Option(format!(
                "--material-fraction must lie strictly between 0 and 1, got {}",
                self.material_fraction
            )));
        }
        if let Some(p) = &self.export_injected {
            let ext = p.extension().map(|e| e.to_string_lossy().to_lowercase());
            if self.infill != Infill::Tpms {
                return Err(SliceError::Option(
                    "--export-injected needs --infill tpms (it writes the TPMS channel's injected volume)".into(),
                ));
            }
            if self.slices.is_some() || self.shard.is_some() {
                return Err(SliceError::Option(
                    "--export-injected writes the whole part's channel: not with --slices or --shard".into(),
                ));
            }
            if self.export_mesh.as_ref() == Some(p) {
                return Err(SliceError::Option(format!(
                    "--export-injected {} is also --export-mesh: the two meshes need two files",
                    p.display()
                )));
            }
            if !matches!(ext.as_deref(), Some("stl" | "3mf" | "obj")) {
                return Err(SliceError::Option(format!(
                    "--export-injected {}: unknown mesh extension; use .stl, .3mf or .obj",
                    p.display()
                )));
            }
        }
        if self.loads.is_some() && !matches!(self.infill, Infill::Tpms | Infill::Octet) {
            return Err(SliceError::Option(format!(
                "--loads is read by --infill tpms and --infill octet only; --infill {} would ignore it (the frame designs for unknown loads, the foam for --foam-modulus or --foam-field)",
                self.infill
                    .to_possible_value()
                    .map_or(String::new(), |v| v.get_name().to_string())
            )));
        }
        if self.infill == Infill::Tpms && self.loads.is_none() {
            return Err(SliceError::Option(
                "--infill tpms needs --loads FILE (the load case the channel is designed for)"
                    .into(),
            ));
        }
        if self.infill == Infill::Octet {
            if self.loads.is_none() {
                return Err(SliceError::Option(
                    "--infill octet needs --loads FILE (the load case the walls are optimised for)"
                        .into(),
                ));
            }
            if !(self.volume_fraction > 0.0 && self.volume_fraction <= 1.0) {
                return Err(SliceError::Option(format!(
                    "--volume-fraction must lie in (0, 1], got {}",
                    self.volume_fraction
                )));
            }
            if self.octet_levels < 2 {
                return Err(SliceError::Option(format!(
                    "--octet-levels {}: at least 2 (solid and the thinnest)",
                    self.octet_levels
                )));
            }
        }
        if self.tpms_judge_elements < 1000 {
            return Err(SliceError::Option(format!(
                "--tpms-judge-elements {}: the judge needs at least 1000 elements",
                self.tpms_judge_elements
            )));
        }
        if self.frame_fem_elements < 1000 || self.frame_fem_loads < 1 {
            return Err(SliceError::Option(format!(
                "--frame-fem-elements {} / --frame-fem-loads {}: the voxel FEM needs at least 1000 elements and 1 load",
                self.frame_fem_elements, self.frame_fem_loads
            )));
        }
        if self.frame_sites < 5 {
            return Err(SliceError::Option(format!(
                "--frame-sites {}: a frame needs at least 5 sites (4 on the surface, 1 inside)",
                self.frame_sites
            )));
        }
        if !(self.schwarz_period > 0.0 && self.schwarz_period.is_finite()) {
            return Err(SliceError::Option(format!(
                "--schwarz-period must be a positive number of mm, got {}",
                self.schwarz_period
            )));
        }
        if self.infill == Infill::Foam {
            for (name, v) in [
                ("foam-modulus", self.foam_modulus),
                ("foam-crust", self.foam_crust),
            ] {
                if v.is_some_and(|v| !(v.is_finite() && v > 0.0)) {
                    return Err(SliceError::Option(format!(
                        "--{name} must be a positive relative modulus, got {}",
                        v.unwrap()
                    )));
                }
            }
            if self.skin == Skin::Solid && !(self.drain_mm > 0.0 && self.drain_mm.is_finite()) {
                return Err(SliceError::Option(format!(
                    "--drain-mm must be a positive number of mm, got {}",
                    self.drain_mm
                )));
            }
            if self.drain_holes > 2 {
                return Err(SliceError::Option(format!(
                    "--drain-holes must be 0, 1 or 2, got {}",
                    self.drain_holes
                )));
            }
            if self.foam_crust.is_some()
                && !(self.foam_crust_mm > 0.0 && self.foam_crust_mm.is_finite())
            {
                return Err(SliceError::Option(format!(
                    "--foam-crust-mm must be a positive number of mm, got {}",
                    self.foam_crust_mm
                )));
            }
        }
        if !(1..=16).contains(&self.supersample) {
            return Err(SliceError::Option(format!(
                "--supersample must be 1 to 16, got {}",
                self.supersample
            )));
        }
        if self.pixel_size < 1e-3 || self.layer_height < 1e-4 {
            return Err(SliceError::Option(format!(
                "--pixel-size must be at least 0.001 mm and --layer-height at least 0.0001 mm (got {} and {})",
                self.pixel_size, self.layer_height
            )));
        }
        if let Some(bed) = self.bed_mm.filter(|b| b.iter().any(|&b| b <= 0.0)) {
            return Err(SliceError::Option(format!(
                "--bed-mm must be three positive sizes in mm, got {bed:?}"
            )));
        }
        if !(self.support_angle > 0.0 && self.support_angle < 90.0) {
            return Err(SliceError::Option(format!(
                "--support-angle must be between 0 and 90 degrees, got {}",
                self.support_angle
            )));
        }
        if !(self.support_lift >= 0.0 && self.support_lift <= 100.0) {
            return Err(SliceError::Option(format!(
                "--support-lift must be 0 to 100 mm, got {}",
                self.support_lift
            )));
        }
        if self.islands == IslandPolicy::Drop && self.supports == Some(SupportMode::Auto) {
            return Err(SliceError::Option(
                "--islands drop filters the stack from the bottom up, and generated supports are built from the top down: use --islands pillar with --supports auto, or --supports none with --islands drop".into(),
            ));
        }
        Ok(())
    }

    /// The target modulus field, if the foam is set by its stiffness (the default: 0.01).
    pub fn modulus_field(&self) -> Result<Option<ModulusField>, SliceError> {
        if self.foam_density.is_some() || self.foam_radius.is_some() {
            return Ok(None);
        }
        if let Some(path) = &self.foam_field {
            let g = ModulusGrid::load(path)
                .map_err(|e| SliceError::Option(format!("--foam-field {e}")))?;
            return Ok(Some(ModulusField::Grid(g)));
        }
        let core = self.foam_modulus.unwrap_or(0.01);
        Ok(Some(match self.foam_crust {
            Some(crust) => ModulusField::Crust {
                crust,
                core,
                depth: self.foam_crust_mm,
            },
            None => ModulusField::Constant(core),
        }))
    }

    /// The foam's parameters from the flags and their modulus field (read once, by
    /// [`Args::modulus_field`]): a modulus through the calibration table, at its τ_min.
    /// `depth`: distance to the part's surface, for the crust rule.
    pub fn foam_params(
        &self,
        field: Option<ModulusField>,
        depth: DepthFn,
    ) -> Result<foam::FoamParams, SliceError> {
        let table = ModulusTable::shipped();
        let what = if self.foam_field.is_some() {
            "--foam-field"
        } else if self.foam_crust.is_some() {
            "--foam-crust/--foam-modulus"
        } else {
            "--foam-modulus"
        };
        let (radius, density, grading) = match field {
            None => (
                self.foam_radius.unwrap_or(0.25),
                self.foam_density.unwrap_or(1.0 / self.foam_cell.powi(3)),
                None,
            ),
            Some(field) => {
                let opt = |e: String| SliceError::Option(e);
                let (lo, _) = field.range();
                // The lightest foam the field asks for must still have a seed per cell.
                let rho_min = table
                    .density_for(lo)
                    .map_err(|e| opt(format!("{what}: {e}")))?;
                let grading = match field {
                    ModulusField::Constant(_) => None,
                    f => Some(
                        f.grading(what, &table, Some(depth))
                            .map_err(|e| opt(e.to_string()))?,
                    ),
                };
                (table.tau_min, rho_min, grading)
            }
        };
        let p = foam::FoamParams {
            cell: self.foam_cell,
            radius,
            density,
            seed: self.seed,
            period: None,
            grading,
        };
        p.check().map_err(|e| match e {
            foam::FoamError::Density { got, min, cell } if self.foam_density.is_none() => SliceError::Option(format!(
                "{what}: the lightest foam asked for needs {got:.5} seeds/mm³, below one seed per {cell} mm cell ({min:.5}); use a larger --foam-cell or a stiffer foam"
            )),
            // The library says what is wrong with the value; the flag is named here.
            e @ foam::FoamError::Cell(_) => SliceError::Option(format!("--foam-cell: {e}")),
            e @ foam::FoamError::Radius(_) => SliceError::Option(format!("--foam-radius: {e}")),
            e @ (foam::FoamError::Density { .. } | foam::FoamError::DensityAbove { .. }) => {
                SliceError::Option(format!("--foam-density: {e}"))
            }
            e => SliceError::Option(format!("{what}: {e}")),
        })?;
        Ok(p)
    }

    /// `--output`, or `<model stem>_slices` beside the working directory.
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
