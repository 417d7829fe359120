//! The panels of the designed methods: octet (the optimised octet lattice, `--infill
//! octet`) and tpms (the injection channel, `--infill tpms`), for a load case, and frame
//! (`--infill frame`, for unknown loads). Each builds the
//! slicer's flags from its widgets and its load case ([`crate::loads`]) and runs through the
//! same job as the foam ([`crate::job`]: the CLI's parser, `slicer::run_with` with progress
//! and cancel). After a run it shows the figures of the `report.json` the method wrote
//! beside the slices and its `history.png`; tpms also its injected channel
//! (`--export-injected`), drawn in the view.
//!
//! tpms's panel colours the model by the output's von Mises stress (`stress.json`, foam's grid
//! format, sampled trilinearly at each vertex; [`StressMap`]); octet's by the wall thickness
//! of the cell holding each vertex (`cells.json`, [`octet::cells`]; [`ThicknessMap`]). Both
//! on [`geom::render::turbo`] with a legend drawn by [`crate::colormap::legend_bar`].

use crate::job::{JobSpec, Outputs, PaintedInput, PrintFlags};
use crate::loads::LoadCaseEditor;
use crate::panel::{MethodPanel, PanelContext, choice_row, mm_row, value_row};
use crate::render::{Vertex, mesh_vertices};
use geom::glam::Vec3;
use std::ffi::OsString;
use std::path::Path;
use std::sync::Arc;

/// The print settings every method's flags end with (see [`PrintFlags`]).
#[derive(Clone, Debug, PartialEq)]
pub struct PrintSettings {
    /// `--pixel-size`, mm. Default value: 0.25.
    pub pixel_size: f64,
    /// `--layer-height`, mm. Default value: 0.5.
    pub layer_height: f64,
    /// `--supersample`. Default value: 2.
    pub supersample: usize,
    /// `--supports`: auto or none. Default value: "auto".
    pub supports: String,
    /// Further flags, as typed.
    pub extra: String,
}

impl Default for PrintSettings {
    fn default() -> Self {
        PrintSettings {
            pixel_size: 0.25,
            layer_height: 0.5,
            supersample: 2,
            supports: "auto".into(),
            extra: String::new(),
        }
    }
}

impl PrintSettings {
    /// As the shared flags take them.
    pub fn flags(&self) -> PrintFlags<'_> {
        PrintFlags {
            pixel_size: self.pixel_size,
            layer_height: self.layer_height,
            supersample: self.supersample,
            supports: &self.supports,
            extra: &self.extra,
        }
    }

    fn grid_rows(&mut self, ui: &mut egui::Ui) {
        mm_row(ui, "pixel", &mut self.pixel_size, 0.01..=5.0, 0.005);
        mm_row(ui, "layer", &mut self.layer_height, 0.01..=5.0, 0.005);
        ui.label("supersample");
        ui.add(egui::DragValue::new(&mut self.supersample).range(1..=8));
        ui.end_row();
        choice_row(ui, "supports", &mut self.supports, &["auto", "none"]);
        ui.label("more flags");
        ui.text_edit_singleline(&mut self.extra);
        ui.end_row();
    }

    /// Sets `key` if it is one of these; Ok(false) if not.
    fn set(&mut self, key: &str, value: &str) -> Result<bool, String> {
        let bad = |what: &str| format!("setting {key}: `{value}` is not {what}");
        match key {
            "pixel_size" => self.pixel_size = value.parse().map_err(|_| bad("a number"))?,
            "layer_height" => self.layer_height = value.parse().map_err(|_| bad("a number"))?,
            "supersample" => self.supersample = value.parse().map_err(|_| bad("a whole number"))?,
            "supports" => self.supports = value.into(),
            "extra" => self.extra = value.into(),
            _ => return Ok(false),
        }
        Ok(true)
    }
}

/// The figures of a finished run, read from the files the method wrote beside the slices.
#[derive(Default)]
pub struct RunReport {
    /// (label, value) from `report.json`.
    pub figures: Vec<(String, String)>,
    /// The method's pictures (`history.png`; frame's deformation maps), as textures.
    pub pictures: Vec<egui::TextureHandle>,
    /// What could not be read.
    pub error: Option<String>,
}

impl RunReport {
    /// Reads `dir/report.json` (the figures at the JSON pointers of `keys`, labelled) and the
    /// `pictures` (PNG files) in `dir`.
    pub fn read(
        dir: &Path,
        keys: &[(&str, &str)],
        pictures: &[&str],
        ctx: &egui::Context,
    ) -> RunReport {
        let mut r = RunReport::default();
        match report_figures(&dir.join("report.json"), keys) {
            Ok(f) => r.figures = f,
            Err(e) => r.error = Some(e),
        }
        for name in pictures {
            let png = dir.join(name);
            match std::fs::read(&png)
                .map_err(|e| e.to_string())
                .and_then(|b| image::load_from_memory(&b).map_err(|e| e.to_string()))
            {
                Ok(img) => {
                    let rgba = img.to_rgba8();
                    let size = [rgba.width() as usize, rgba.height() as usize];
                    let ci = egui::ColorImage::from_rgba_unmultiplied(size, rgba.as_raw());
                    r.pictures
                        .push(ctx.load_texture(*name, ci, egui::TextureOptions::LINEAR));
                }
                Err(e) => r.add_error(format!("{}: {e}", png.display())),
            }
        }
        r
    }

    /// Adds `e` to what could not be read (after what is already there).
    pub fn add_error(&mut self, e: String) {
        self.error = Some(self.error.take().map_or(e.clone(), |a| format!("{a}; {e}")));
    }

    fn ui(&self, ui: &mut egui::Ui, missing: &str) {
        if let Some(e) = &self.error {
            ui.colored_label(egui::Color32::from_rgb(255, 110, 100), format!("⚠ {e}"));
        }
        if self.figures.is_empty() && self.pictures.is_empty() {
            return;
        }
        egui::Grid::new("report figures").show(ui, |ui| {
            for (k, v) in &self.figures {
                ui.small(k);
                ui.small(v);
                ui.end_row();
            }
        });
        for t in &self.pictures {
            ui.add(
                egui::Image::from_texture(egui::load::SizedTexture::from_handle(t))
                    .max_width(ui.available_width()),
            );
        }
        ui.small(missing);
    }
}

/// The values at the JSON pointers of `keys` in the report at `path`, labelled; a missing
/// one is "—" (a report of an older or newer method), an unreadable file an error.
pub fn report_figures(path: &Path, keys: &[(&str, &str)]) -> Result<Vec<(String, String)>, String> {
    let text = std::fs::read_to_string(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let v: serde_json::Value =
        serde_json::from_str(&text).map_err(|e| format!("{}: {e}", path.display()))?;
    Ok(keys
        .iter()
        .map(|(ptr, label)| {
            let s = match v.pointer(ptr) {
                Some(serde_json::Value::Number(n)) => match n.as_u64() {
                    Some(i) => i.to_string(),
                    None => format!("{:.4}", n.as_f64().unwrap_or(f64::NAN)),
                },
                Some(serde_json::Value::String(s)) => s.clone(),
                Some(serde_json::Value::Null) | None => "—".into(),
                Some(other) => other.to_string(),
            };
            (label.to_string(), s)
        })
        .collect())
}

/// Flags: `--infill NAME`, the method's own, the load case, the print's; the load case's file
/// to write first.
fn method_job(
    model: &Path,
    infill: &str,
    own: Vec<(&str, String)>,
    loads: Option<&LoadCaseEditor>,
    print: &PrintSettings,
    work: &Path,
    out: &Outputs,
) -> JobSpec {
    let mut a: Vec<OsString> = vec![
        model.into(),
        "--quiet".into(),
        "--infill".into(),
        infill.into(),
    ];
    let (flags, files) = loads.map_or_else(Default::default, |l| l.flags(work));
    a.extend(flags);
    // A flag with an empty value is a switch.
    for (k, v) in own {
        a.push(k.into());
        if !v.is_empty() {
            a.push(v.into());
        }
    }
    print.flags().push_flags(&mut a, out);
    JobSpec {
        argv: a,
        field: None,
        files,
    }
}

const OCTET_KEYS: &[(&str, &str)] = &[
    ("/volume_fraction", "volume fraction (printed / part)"),
    ("/lattice_volume_fraction", "cells' volume fraction"),
    ("/target_volume_fraction", "target"),
    ("/cells", "cells"),
    ("/compliance_uniform", "compliance, uniform (N·mm)"),
    ("/compliance_optimised", "compliance, optimised (N·mm)"),
    ("/converged", "converged"),
    ("/iterations", "iterations"),
    ("/merge_frozen_at", "merge frozen at iteration"),
    ("/overhang_violation_percent", "overhang violation %"),
    ("/thinnest_normal_half_wall_mm", "thinnest half-wall mm"),
    ("/preprocess_s", "preprocess s"),
    ("/optimisation_s", "optimisation s"),
    ("/postprocess_s", "postprocess s"),
];

/// The wall thickness of an octet run's cells, read from `cells.json` beside its slices
/// ([`octet::cells`]): a model vertex takes the colour of the cell holding it,
/// [`geom::render::turbo`] linearly from 0 to the thickest wall of a hollow cell (solid cells
/// at the red end), grey where no cell holds it.
pub struct ThicknessMap {
    /// The cells, their point lookup built.
    pub cells: octet::cells::CellsFile,
    /// The colour scale's top: the thickest `wall_mm` of a hollow cell, mm.
    pub top: f64,
    /// Changes with each map read.
    pub version: u64,
}

impl ThicknessMap {
    /// Reads `dir/cells.json`; an error names the file.
    pub fn read(dir: &Path, version: u64) -> Result<ThicknessMap, String> {
        let cells = octet::cells::CellsFile::read(&dir.join("cells.json"))
            .map_err(|e| format!("the cells: {e}"))?;
        let top = cells.thickest_hollow_wall_mm();
        Ok(ThicknessMap {
            cells,
            top,
            version,
        })
    }

    /// The colour of a cell: its wall over [`Self::top`], solid cells at 1.
    pub fn cell_colour(&self, c: &octet::cells::CellRecord) -> [u8; 3] {
        let t = if c.x >= 1.0 || self.top <= 0.0 {
            1.0
        } else {
            (c.wall_mm / self.top).min(1.0)
        };
        geom::render::turbo(t as f32)
    }

    /// The colour at `p` (mm): its cell's, grey outside every cell.
    pub fn colour(&self, p: Vec3) -> [u8; 3] {
        self.cells
            .locate(p.as_dvec3().to_array())
            .map_or(crate::colormap::UNPRINTABLE, |c| {
                self.cell_colour(&self.cells.cells[c])
            })
    }

    /// The legend: 0 to [`Self::top`] mm, solid at the red end.
    fn legend(&self, ui: &mut egui::Ui) {
        let n = 96;
        let stops: Vec<[u8; 3]> = (0..n)
            .map(|k| geom::render::turbo(k as f32 / (n - 1) as f32))
            .collect();
        crate::colormap::legend_bar(ui, &stops, &[]);
        let solid = self.cells.cells.iter().filter(|c| c.x >= 1.0).count();
        ui.small(format!(
            "cell wall t 0 – {:.2} mm along the cell's axis (cells.json's wall_mm); red: the thickest hollow cells and the {solid} solid of {} cells; grey: no cell",
            self.top,
            self.cells.cells.len()
        ));
    }
}

/// The octet lattice's panel (`--infill octet`, Wang et al. 2023).
pub struct OctetPanel {
    /// `--volume-fraction`: the cells' target. Default value: 0.45.
    pub volume_fraction: f64,
    /// `--octet-cell W,H`, mm. Default value: 2, 4.
    pub cell: [f64; 2],
    /// `--octet-min-wall`, mm. Default value: 0.4.
    pub min_wall: f64,
    /// `--octet-shell`, mm. Default value: 0.8.
    pub shell: f64,
    /// The load case.
    pub loads: LoadCaseEditor,
    /// The print's flags.
    pub print: PrintSettings,
    /// The last run's report.
    pub report: RunReport,
    /// The last run's cells and their walls.
    pub thickness: Option<ThicknessMap>,
    /// Colour the model by [`Self::thickness`] (in place of the painting, which octet does
    /// not read). Default value: true.
    pub colour_by_thickness: bool,
}

impl Default for OctetPanel {
    fn default() -> Self {
        OctetPanel {
            volume_fraction: 0.45,
            cell: [2.0, 4.0],
            min_wall: 0.4,
            shell: 0.8,
            loads: LoadCaseEditor::default(),
            print: PrintSettings::default(),
            report: RunReport::default(),
            thickness: None,
            colour_by_thickness: true,
        }
    }
}

impl OctetPanel {
    /// The job's spec.
    pub fn spec(&self, model: &Path, work: &Path, out: &Outputs) -> JobSpec {
        let own = vec![
            ("--volume-fraction", self.volume_fraction.to_string()),
            ("--octet-cell", format!("{},{}", self.cell[0], self.cell[1])),
            ("--octet-min-wall", self.min_wall.to_string()),
            ("--octet-shell", self.shell.to_string()),
        ];
        method_job(
            model,
            "octet",
            own,
            Some(&self.loads),
            &self.print,
            work,
            out,
        )
    }
}

impl MethodPanel for OctetPanel {
    fn name(&self) -> &str {
        "octet"
    }

    fn ui(&mut self, ui: &mut egui::Ui, _ctx: &PanelContext) {
        self.loads.ui(ui);
        egui::Grid::new("octet settings").show(ui, |ui| {
            ui.label("target fraction");
            ui.add(
                egui::DragValue::new(&mut self.volume_fraction)
                    .range(0.01..=1.0)
                    .speed(0.005),
            );
            ui.end_row();
            mm_row(ui, "cell w", &mut self.cell[0], 0.2..=50.0, 0.05);
            mm_row(ui, "cell h", &mut self.cell[1], 0.2..=100.0, 0.05);
            mm_row(ui, "min wall", &mut self.min_wall, 0.0..=10.0, 0.01);
            mm_row(ui, "shell", &mut self.shell, 0.0..=10.0, 0.01);
            self.print.grid_rows(ui);
        });
        if let Some(t) = &self.thickness {
            ui.checkbox(&mut self.colour_by_thickness, "colour by wall thickness");
            if self.colour_by_thickness {
                t.legend(ui);
            }
        }
        self.report.ui(
            ui,
            "the model's surface takes the colour of the cell under it; the close-up shows \
             the walls themselves",
        );
    }

    fn uses_painting(&self) -> bool {
        false
    }

    fn job(&self, model: &Path, _: Option<PaintedInput>, work: &Path, out: &Outputs) -> JobSpec {
        self.spec(model, work, out)
    }

    fn set(&mut self, key: &str, value: &str) -> Result<(), String> {
        if self.loads.set(key, value)? || self.print.set(key, value)? {
            return Ok(());
        }
        let bad = |what: &str| format!("octet setting {key}: `{value}` is not {what}");
        let f = || value.parse::<f64>().map_err(|_| bad("a number"));
        match key {
            "volume_fraction" => self.volume_fraction = f()?,
            "cell" => {
                let v: Vec<f64> = value
                    .split(',')
                    .filter_map(|x| x.trim().parse().ok())
                    .collect();
                self.cell = <[f64; 2]>::try_from(v).map_err(|_| bad("W,H in mm"))?;
            }
            "min_wall" => self.min_wall = f()?,
            "shell" => self.shell = f()?,
            "colour_by_thickness" => {
                self.colour_by_thickness = value.parse().map_err(|_| bad("true or false"))?
            }
            _ => return Err(format!("the octet panel has no setting `{key}`")),
        }
        Ok(())
    }

    fn picking(&self) -> bool {
        self.loads.picking
    }

    fn pick(&mut self, point: [f32; 3]) {
        self.loads.pick(point);
    }

    fn marks(&self) -> Vec<(Vec3, Vec3, [u8; 3])> {
        self.loads.marks()
    }

    fn marks_version(&self) -> u64 {
        self.loads.version
    }

    fn finished(&mut self, dir: &Path, ctx: &egui::Context) {
        self.report = RunReport::read(dir, OCTET_KEYS, &["history.png"], ctx);
        let version = self.thickness.as_ref().map_or(1, |t| t.version + 1);
        match ThicknessMap::read(dir, version) {
            Ok(t) => self.thickness = Some(t),
            Err(e) => {
                self.thickness = None;
                self.report.add_error(e);
            }
        }
    }

    fn model_colours(&self) -> Option<u64> {
        self.thickness
            .as_ref()
            .filter(|_| self.colour_by_thickness)
            .map(|t| t.version)
    }

    fn vertex_colours(&self, positions: &[Vec3]) -> Vec<[u8; 3]> {
        self.thickness.as_ref().map_or_else(Vec::new, |t| {
            positions.iter().map(|&p| t.colour(p)).collect()
        })
    }
}

/// The frame's panel (`--infill frame`, Wang et al. 2016): no load case (the frame is
/// designed for the worst load of unit norm); after a run, Table 1 and 2's figures from
/// `report.json` and its two pictures (the uniform and optimised frames, the hollowing and
/// the frame's solid, coloured by displacement with a colour bar in mm).
pub struct FramePanel {
    /// `--frame-sites`. Default value: 200.
    pub sites: usize,
    /// `--material-fraction`. Default value: 0.35.
    pub material_fraction: f64,
    /// `--frame-fem-elements`: the judge's element budget. Default value: 1 500 000.
    pub fem_elements: usize,
    /// `--frame-fem-loads`. Default value: 4.
    pub fem_loads: usize,
    /// The print's flags.
    pub print: PrintSettings,
    /// The last run's report.
    pub report: RunReport,
}

impl Default for FramePanel {
    fn default() -> Self {
        FramePanel {
            sites: 200,
            material_fraction: 0.35,
            fem_elements: 1_500_000,
            fem_loads: 4,
            print: PrintSettings::default(),
            report: RunReport::default(),
        }
    }
}

const FRAME_KEYS: &[(&str, &str)] = &[
    ("/nodes", "nodes"),
    ("/beams", "beams"),
    ("/initial/worst_valence", "initial: fewest beams at a node"),
    ("/initial/worst_tet_quality", "initial: worst tetrahedron"),
    ("/lambda_min_initial", "λ*min initial N/mm"),
    ("/lambda_min_final", "λ*min optimised N/mm"),
    ("/volume_fraction", "frame volume fraction"),
    (
        "/uniform/max_deformation_mm",
        "Table 1: uniform frame max mm",
    ),
    (
        "/optimised/max_deformation_mm",
        "Table 1: optimised frame max mm",
    ),
    ("/voxel_fem/voxel_mm", "Table 2: voxel mm"),
    ("/voxel_fem/resolved", "Table 2: walls resolved"),
    (
        "/voxel_fem/uniform_hollowing/max_deformation_mm",
        "Table 2: hollowing max mm",
    ),
    (
        "/voxel_fem/optimised/max_deformation_mm",
        "Table 2: frame solid max mm",
    ),
    ("/voxel_fem/note", "Table 2: note"),
    ("/initial_s", "initial s"),
    ("/optimisation_s", "optimisation s"),
    ("/evaluation_s", "evaluation s"),
    ("/voxel_fem_s", "voxel FEM s"),
];

impl FramePanel {
    /// The job's spec.
    pub fn spec(&self, model: &Path, work: &Path, out: &Outputs) -> JobSpec {
        let mut own = vec![
            ("--frame-sites", self.sites.to_string()),
            ("--material-fraction", self.material_fraction.to_string()),
            ("--frame-fem-elements", self.fem_elements.to_string()),
            ("--frame-fem-loads", self.fem_loads.to_string()),
        ];
        // Rewritten on every run (an SL1 archive's flags already force).
        if out.sl1.is_none() {
            own.push(("--force", String::new()));
        }
        method_job(model, "frame", own, None, &self.print, work, out)
    }
}

impl MethodPanel for FramePanel {
    fn name(&self) -> &str {
        "frame"
    }

    fn ui(&mut self, ui: &mut egui::Ui, _ctx: &PanelContext) {
        egui::Grid::new("frame settings").show(ui, |ui| {
            value_row(ui, "sites (nodes)", &mut self.sites, 5..=20_000, 1.0, "");
            let f = &mut self.material_fraction;
            value_row(ui, "material fraction", f, 0.01..=0.99, 0.005, "");
            let e = &mut self.fem_elements;
            value_row(ui, "judge's elements", e, 1000..=50_000_000, 10_000.0, "");
            value_row(ui, "judge's loads", &mut self.fem_loads, 1..=64, 1.0, "");
            self.print.grid_rows(ui);
        });
        self.report.ui(
            ui,
            "Table 1: the frames under 4000 random 10 N loads; Table 2: the printed solid and \
             a uniform hollowing of its volume in fem's judge",
        );
    }

    fn uses_painting(&self) -> bool {
        false
    }

    fn job(&self, model: &Path, _: Option<PaintedInput>, work: &Path, out: &Outputs) -> JobSpec {
        self.spec(model, work, out)
    }

    fn set(&mut self, key: &str, value: &str) -> Result<(), String> {
        if self.print.set(key, value)? {
            return Ok(());
        }
        let bad = |what: &str| format!("frame setting {key}: `{value}` is not {what}");
        let n = || value.parse::<usize>().map_err(|_| bad("a whole number"));
        match key {
            "sites" => self.sites = n()?,
            "material_fraction" => {
                self.material_fraction = value.parse().map_err(|_| bad("a number"))?
            }
            "fem_elements" => self.fem_elements = n()?,
            "fem_loads" => self.fem_loads = n()?,
            _ => return Err(format!("the frame panel has no setting `{key}`")),
        }
        Ok(())
    }

    fn finished(&mut self, dir: &Path, ctx: &egui::Context) {
        self.report = RunReport::read(
            dir,
            FRAME_KEYS,
            &["deformation_frame.png", "deformation_solid.png"],
            ctx,
        );
    }
}

const TPMS_KEYS: &[(&str, &str)] = &[
    ("/max_von_mises_MPa", "max von Mises MPa"),
    ("/max_von_mises_uniform_MPa", "… uniform channel MPa"),
    ("/yield_MPa", "yield χ MPa"),
    ("/below_yield", "below yield"),
    ("/saved_percent", "saved %"),
    ("/fluid_volume_mm3", "injected mm³"),
    ("/channel_components", "channel components"),
    ("/entry_mm", "entries ⌀ mm"),
    ("/vents_mm", "vents ⌀ mm"),
    ("/stopped", "stopped"),
    ("/iterations", "rounds"),
    ("/stress_s", "stress s"),
    ("/design_s", "design s"),
    ("/evaluate_s", "evaluate s"),
    ("/uniform_s", "uniform s"),
    ("/connectivity_s", "connectivity s"),
    ("/injection_s", "injection s"),
];

/// Where a tpms run into the slice directory `dir` writes the injected channel's mesh
/// (`--export-injected`): beside the directory, not in it (the slicer keeps its output
/// directory to its own files).
pub fn injected_path(dir: &Path) -> std::path::PathBuf {
    let mut name = dir.file_name().unwrap_or_default().to_os_string();
    name.push(".injected.stl");
    dir.with_file_name(name)
}

/// The channel's colour in the view.
const CHANNEL_COLOUR: [u8; 3] = [240, 200, 60];

/// The von Mises stress of a tpms run's output, MPa, read from `stress.json` beside its
/// slices (foam's grid format, [`foam::field::ModulusGrid`]), coloured by
/// [`geom::render::turbo`] linearly from 0 to the larger of its maximum and χ (so a map all
/// below yield never reaches red).
pub struct StressMap {
    /// The stress per FEM voxel, MPa (0 on void).
    pub grid: foam::field::ModulusGrid,
    /// Its smallest and largest value, MPa.
    pub range: (f64, f64),
    /// χ, the printed material's yield stress, MPa: the report's `yield_MPa`, else 20 (tpms's
    /// default PLA).
    pub yield_mpa: f64,
    /// Changes with each map read.
    pub version: u64,
}

impl StressMap {
    /// Reads `dir/stress.json` and χ from `dir/report.json`; an error names the file.
    pub fn read(dir: &Path, version: u64) -> Result<StressMap, String> {
        let path = dir.join("stress.json");
        let grid =
            foam::field::ModulusGrid::load(&path).map_err(|e| format!("the stress map: {e}"))?;
        // χ is a figure of the report; an unreadable report is said by the figures already.
        let yield_mpa = std::fs::read(dir.join("report.json"))
            .ok()
            .and_then(|b| serde_json::from_slice::<serde_json::Value>(&b).ok())
            .and_then(|v| v["yield_MPa"].as_f64())
            .filter(|y| *y > 0.0 && y.is_finite())
            .unwrap_or(20.0);
        Ok(StressMap {
            range: grid.range(),
            grid,
            yield_mpa,
            version,
        })
    }

    /// The stress at `p` (mm), trilinear between the centres of the part's voxels (void ones
    /// left out, so a surface vertex is not read low), clamped at the border.
    pub fn at(&self, p: Vec3) -> f64 {
        self.grid.sample_nonzero(p) as f64
    }

    /// The colour scale's top, MPa.
    pub fn top(&self) -> f64 {
        self.range.1.max(self.yield_mpa)
    }

    /// The colour of `mpa`.
    pub fn colour(&self, mpa: f64) -> [u8; 3] {
        geom::render::turbo((mpa / self.top()) as f32)
    }

    /// The legend: 0 to [`Self::top`] MPa, χ marked white.
    fn legend(&self, ui: &mut egui::Ui) {
        let n = 96;
        let stops: Vec<[u8; 3]> = (0..n)
            .map(|k| self.colour(self.top() * k as f64 / (n - 1) as f64))
            .collect();
        crate::colormap::legend_bar(ui, &stops, &[(self.yield_mpa / self.top()) as f32]);
        ui.small(format!(
            "von Mises 0 – {:.2} MPa (max {:.2}); white mark: yield χ = {:.1} MPa",
            self.top(),
            self.range.1,
            self.yield_mpa
        ));
    }
}

/// The TPMS injection channel's panel (`--infill tpms`).
pub struct TpmsPanel {
    /// `--tpms-surface`: schwarz-p, gyroid or diamond. Default value: "schwarz-p".
    pub surface: String,
    /// `--tpms-alpha`, mm. Default value: 8.
    pub alpha: f32,
    /// `--tpms-width`, mm. Default value: 2.
    pub width: f32,
    /// `--tpms-fem-voxels`. Default value: 40.
    pub fem_voxels: usize,
    /// `--tpms-width-rounds`. Default value: 6.
    pub width_rounds: usize,
    /// The load case.
    pub loads: LoadCaseEditor,
    /// The print's flags.
    pub print: PrintSettings,
    /// The last run's report.
    pub report: RunReport,
    /// The last run's injected channel, as the view draws it (and a version for it).
    pub channel: Option<(u64, Arc<Vec<Vertex>>)>,
    /// The last run's stress map.
    pub stress: Option<StressMap>,
    /// Colour the model by [`Self::stress`] (in place of the painting, which tpms does not
    /// read). Default value: true.
    pub colour_by_stress: bool,
}

impl Default for TpmsPanel {
    fn default() -> Self {
        TpmsPanel {
            surface: "schwarz-p".into(),
            alpha: 8.0,
            width: 2.0,
            fem_voxels: 40,
            width_rounds: 6,
            loads: LoadCaseEditor::default(),
            print: PrintSettings::default(),
            report: RunReport::default(),
            channel: None,
            stress: None,
            colour_by_stress: true,
        }
    }
}

impl TpmsPanel {
    /// The job's spec.
    pub fn spec(&self, model: &Path, work: &Path, out: &Outputs) -> JobSpec {
        let mut own = vec![
            ("--tpms-surface", self.surface.clone()),
            ("--tpms-alpha", self.alpha.to_string()),
            ("--tpms-width", self.width.to_string()),
            ("--tpms-fem-voxels", self.fem_voxels.to_string()),
            ("--tpms-width-rounds", self.width_rounds.to_string()),
            // The channel to show after the run.
            (
                "--export-injected",
                injected_path(&out.dir).display().to_string(),
            ),
        ];
        // Rewritten on every run (an SL1 archive's flags already force).
        if out.sl1.is_none() {
            own.push(("--force", String::new()));
        }
        method_job(
            model,
            "tpms",
            own,
            Some(&self.loads),
            &self.print,
            work,
            out,
        )
    }
}

impl MethodPanel for TpmsPanel {
    fn name(&self) -> &str {
        "tpms"
    }

    fn ui(&mut self, ui: &mut egui::Ui, _ctx: &PanelContext) {
        self.loads.ui(ui);
        egui::Grid::new("tpms settings").show(ui, |ui| {
            choice_row(
                ui,
                "surface",
                &mut self.surface,
                &["schwarz-p", "gyroid", "diamond"],
            );
            mm_row(ui, "α (least period)", &mut self.alpha, 1.0..=100.0, 0.1);
            mm_row(ui, "width W₀", &mut self.width, 0.2..=20.0, 0.05);
            ui.label("FEM voxels");
            ui.add(egui::DragValue::new(&mut self.fem_voxels).range(4..=200));
            ui.end_row();
            ui.label("width rounds");
            ui.add(egui::DragValue::new(&mut self.width_rounds).range(0..=50));
            ui.end_row();
            self.print.grid_rows(ui);
        });
        if let Some(s) = &self.stress {
            ui.checkbox(&mut self.colour_by_stress, "colour by stress");
            if self.colour_by_stress {
                s.legend(ui);
            }
        }
        self.report.ui(
            ui,
            "the injected channel is drawn yellow in the view (untick 'model' to see it; \
             the clipping plane then cuts it)",
        );
    }

    fn uses_painting(&self) -> bool {
        false
    }

    fn job(&self, model: &Path, _: Option<PaintedInput>, work: &Path, out: &Outputs) -> JobSpec {
        self.spec(model, work, out)
    }

    fn set(&mut self, key: &str, value: &str) -> Result<(), String> {
        if self.loads.set(key, value)? || self.print.set(key, value)? {
            return Ok(());
        }
        let bad = |what: &str| format!("tpms setting {key}: `{value}` is not {what}");
        let f = || value.parse::<f32>().map_err(|_| bad("a number"));
        let n = || value.parse::<usize>().map_err(|_| bad("a whole number"));
        match key {
            "surface" => self.surface = value.into(),
            "alpha" => self.alpha = f()?,
            "width" => self.width = f()?,
            "fem_voxels" => self.fem_voxels = n()?,
            "width_rounds" => self.width_rounds = n()?,
            "colour_by_stress" => {
                self.colour_by_stress = value.parse().map_err(|_| bad("true or false"))?
            }
            _ => return Err(format!("the tpms panel has no setting `{key}`")),
        }
        Ok(())
    }

    fn picking(&self) -> bool {
        self.loads.picking
    }

    fn pick(&mut self, point: [f32; 3]) {
        self.loads.pick(point);
    }

    fn marks(&self) -> Vec<(Vec3, Vec3, [u8; 3])> {
        self.loads.marks()
    }

    fn marks_version(&self) -> u64 {
        self.loads.version
    }

    fn finished(&mut self, dir: &Path, ctx: &egui::Context) {
        self.report = RunReport::read(dir, TPMS_KEYS, &["history.png"], ctx);
        let path = injected_path(dir);
        match geom::io::load(&path, &geom::io::LoadOptions::default()) {
            Ok(mesh) => {
                let colours = vec![CHANNEL_COLOUR; mesh.positions.len()];
                let version = self.channel.as_ref().map_or(1, |c| c.0 + 1);
                self.channel = Some((version, Arc::new(mesh_vertices(&mesh, &colours, true))));
            }
            Err(e) => {
                self.channel = None;
                self.report
                    .add_error(format!("the channel {}: {e}", path.display()));
            }
        }
        let version = self.stress.as_ref().map_or(1, |s| s.version + 1);
        match StressMap::read(dir, version) {
            Ok(s) => self.stress = Some(s),
            Err(e) => {
                self.stress = None;
                self.report.add_error(e);
            }
        }
    }

    fn model_colours(&self) -> Option<u64> {
        self.stress
            .as_ref()
            .filter(|_| self.colour_by_stress)
            .map(|s| s.version)
    }

    fn vertex_colours(&self, positions: &[Vec3]) -> Vec<[u8; 3]> {
        self.stress.as_ref().map_or_else(Vec::new, |s| {
            positions.iter().map(|&p| s.colour(s.at(p))).collect()
        })
    }

    fn shown(&self) -> Option<(u64, Arc<Vec<Vertex>>)> {
        self.channel.clone()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Where the panels' tests keep their files.
    fn scratch(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("viewer-methods-{name}-{}", std::process::id()))
    }

    #[test]
    fn the_octet_and_tpms_panels_build_the_command_lines_flags() {
        let work = scratch("flags");
        let out = Outputs {
            dir: work.join("slices"),
            ..Outputs::default()
        };
        let model = Path::new("cube.stl");
        let mut o = OctetPanel::default();
        o.set("volume_fraction", "0.3").expect("a fraction");
        o.set("cell", "4,8").expect("a cell");
        o.set("pixel_size", "0.5").expect("a pixel");
        assert!(o.set("cell", "4").is_err() && o.set("colour", "red").is_err());
        // No load case: the slicer's own check says octet needs one.
        let e = crate::job::parse(&o.job(model, None, &work, &out).argv);
        assert!(e.is_err_and(|e| e.contains("--loads")));
        o.pick([0.0, 0.0, 0.0]);
        let spec = o.job(model, None, &work, &out);
        let a = crate::job::parse(&spec.argv).expect("parses");
        assert_eq!(a.volume_fraction, 0.3);
        assert_eq!(a.octet_cell, [4.0, 8.0]);
        assert_eq!(a.pixel_size, 0.5);
        assert_eq!(a.loads.as_deref(), Some(work.join("loads.json").as_path()));
        assert_eq!(spec.files[0].0, work.join("loads.json"));
        let mut t = TpmsPanel::default();
        t.set("surface", "gyroid").expect("a surface");
        t.set("width_rounds", "0").expect("rounds");
        t.pick([1.0, 2.0, 3.0]);
        let a = crate::job::parse(&t.job(model, None, &work, &out).argv).expect("parses");
        assert_eq!(a.tpms_width_rounds, 0);
        assert_eq!(a.output.as_deref(), Some(out.dir.as_path()));
        t.set("surface", "torus").expect("a word");
        assert!(crate::job::parse(&t.job(model, None, &work, &out).argv).is_err());
    }

    /// The frame's panel: its settings become the slicer's frame flags (no load case asked),
    /// a bad one is refused by name, and a run's two pictures are read (a missing one said).
    #[test]
    fn the_frame_panel_builds_its_flags_and_reads_its_pictures() {
        let work = scratch("frame-panel");
        let out = Outputs {
            dir: work.join("slices"),
            ..Outputs::default()
        };
        let mut f = FramePanel::default();
        f.set("sites", "150").expect("a count");
        f.set("material_fraction", "0.3").expect("a fraction");
        f.set("fem_elements", "200000").expect("a budget");
        f.set("fem_loads", "2").expect("loads");
        assert!(f.set("sites", "many").is_err_and(|e| e.contains("sites")));
        assert!(f.set("colour", "red").is_err());
        let a = crate::job::parse(&f.job(Path::new("cube.stl"), None, &work, &out).argv)
            .expect("parses");
        assert_eq!(a.infill, slicer::Infill::Frame);
        assert_eq!(
            (
                a.frame_sites,
                a.material_fraction,
                a.frame_fem_elements,
                a.frame_fem_loads
            ),
            (150, 0.3, 200_000, 2)
        );
        assert!(a.loads.is_none());
        std::fs::create_dir_all(&out.dir).expect("a temp dir");
        std::fs::write(out.dir.join("report.json"), r#"{ "nodes": 150 }"#).expect("writes");
        let png = geom::render::Image::filled(8, 4, [255, 0, 0, 255]).png();
        std::fs::write(out.dir.join("deformation_frame.png"), png).expect("writes");
        let ctx = egui::Context::default();
        f.finished(&out.dir, &ctx);
        assert_eq!(f.report.pictures.len(), 1);
        assert_eq!(f.report.figures[0], ("nodes".into(), "150".into()));
        let e = f.report.error.clone().unwrap_or_default();
        assert!(e.contains("deformation_solid.png"), "{e}");
        let _ = std::fs::remove_dir_all(&work);
    }

    #[test]
    fn a_report_shows_its_figures_and_a_broken_one_says_why() {
        let dir = scratch("report");
        std::fs::create_dir_all(&dir).expect("a temp dir");
        std::fs::write(
            dir.join("report.json"),
            r#"{ "cells": 12, "volume_fraction": 0.41234, "entry_mm": null, "stopped": "round limit" }"#,
        )
        .expect("writes");
        let ctx = egui::Context::default();
        let keys = [
            ("/cells", "cells"),
            ("/volume_fraction", "vf"),
            ("/entry_mm", "entry"),
            ("/stopped", "stopped"),
            ("/absent", "absent"),
        ];
        let r = RunReport::read(&dir, &keys, &["history.png"], &ctx);
        let v: Vec<&str> = r.figures.iter().map(|f| f.1.as_str()).collect();
        assert_eq!(v, ["12", "0.4123", "—", "round limit", "—"]);
        // No history.png: said, not a panic.
        assert!(r.error.is_some_and(|e| e.contains("history.png")));
        // No stress map, then a broken one: said, naming the file.
        assert!(StressMap::read(&dir, 1).is_err_and(|e| e.contains("stress.json")));
        std::fs::write(dir.join("stress.json"), "{ \"dims\": [2] }").expect("writes");
        assert!(StressMap::read(&dir, 1).is_err_and(|e| e.contains("stress.json")));
        std::fs::write(dir.join("report.json"), "not json").expect("writes");
        assert!(report_figures(&dir.join("report.json"), &keys).is_err());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
