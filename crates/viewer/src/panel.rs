//! A method's panel: its widgets and the slicer job they describe. The foam's is the first;
//! octet's and tpms's follow ([`crate::methods`]); frame adds its own (a struct implementing [`MethodPanel`], listed in
//! [`panels`]) when their issues land, and the app needs no other change.

use crate::extend::ExtendOptions;
use crate::job::{FieldJob, FoamSettings, Grading, JobSpec, Outputs, PaintedInput};
use geom::glam::Vec3;
use std::path::Path;

/// What a panel needs to know of the app.
pub struct PanelContext {
    /// The printed material's Young's modulus, MPa (E = E/E_s · E_s).
    pub e_solid_mpa: f64,
    /// Show moduli in MPa rather than E/E_s.
    pub show_mpa: bool,
    /// The foam's printable range of E/E_s.
    pub printable: (f64, f64),
}

/// A method's panel.
pub trait MethodPanel {
    /// Its name on the tab.
    fn name(&self) -> &str;
    /// Its widgets.
    fn ui(&mut self, ui: &mut egui::Ui, ctx: &PanelContext);
    /// Does its job read the painted field?
    fn uses_painting(&self) -> bool;
    /// The job for `model`, writing into `out`; `work` is a directory for its own files
    /// (the painted field); `painted` the painting, when [`Self::uses_painting`].
    fn job(
        &self,
        model: &Path,
        painted: Option<PaintedInput>,
        work: &Path,
        out: &Outputs,
    ) -> JobSpec;
    /// Sets one of its settings by name (for scripts); an error names what is wrong.
    fn set(&mut self, key: &str, value: &str) -> Result<(), String>;
    /// Does a click on the model go to [`Self::pick`] (rather than paint)?
    fn picking(&self) -> bool {
        false
    }
    /// A click on the model met its surface at `point` (mm).
    fn pick(&mut self, _point: [f32; 3]) {}
    /// Boxes it marks on the model (its load case's regions): low and high corners, mm, and
    /// colour.
    fn marks(&self) -> Vec<(Vec3, Vec3, [u8; 3])> {
        Vec::new()
    }
    /// Changes whenever [`Self::marks`] would change (to rebuild them only then).
    fn marks_version(&self) -> u64 {
        0
    }
    /// What the last run made to show in the view (tpms: the injected channel), with a
    /// version that changes with it.
    fn shown(&self) -> Option<(u64, std::sync::Arc<Vec<crate::render::Vertex>>)> {
        None
    }
    /// Whether it colours the model's vertices in place of the painting (tpms: by the last
    /// run's stress), with a version that changes whenever [`Self::vertex_colours`] would.
    fn model_colours(&self) -> Option<u64> {
        None
    }
    /// The colours of the model's vertices at `positions` (mm) while [`Self::model_colours`]
    /// is `Some`.
    fn vertex_colours(&self, _positions: &[Vec3]) -> Vec<[u8; 3]> {
        Vec::new()
    }
    /// A run of its job finished, writing into `dir` (to read the method's report and
    /// pictures there).
    fn finished(&mut self, _dir: &Path, _ctx: &egui::Context) {}
}

/// Every method's panel, in tab order.
pub fn panels() -> Vec<Box<dyn MethodPanel>> {
    vec![
        Box::new(FoamPanel::default()),
        Box::new(crate::methods::OctetPanel::default()),
        Box::new(crate::methods::TpmsPanel::default()),
        Box::new(crate::methods::FramePanel::default()),
    ]
}

/// The foam's panel (procedural Voronoi foam graded by E/E_s).
#[derive(Clone, Debug, Default)]
pub struct FoamPanel {
    /// Its settings (each a slicer flag).
    pub settings: FoamSettings,
}

fn modulus_widget(ui: &mut egui::Ui, label: &str, v: &mut f64, ctx: &PanelContext) {
    ui.horizontal(|ui| {
        ui.label(label);
        if ctx.show_mpa {
            let mut mpa = *v * ctx.e_solid_mpa;
            let (lo, hi) = ctx.printable;
            let r = ui.add(
                egui::DragValue::new(&mut mpa)
                    .range(lo * ctx.e_solid_mpa..=hi * ctx.e_solid_mpa)
                    .speed(0.01 * ctx.e_solid_mpa * *v)
                    .suffix(" MPa"),
            );
            if r.changed() {
                *v = mpa / ctx.e_solid_mpa;
            }
        } else {
            let speed = 0.01 * *v;
            ui.add(
                egui::DragValue::new(v)
                    .range(ctx.printable.0..=ctx.printable.1)
                    .speed(speed)
                    .max_decimals(5)
                    .prefix("E/E_s "),
            );
        }
    });
}

/// A grid row: a length in mm.
pub(crate) fn mm_row<T: egui::emath::Numeric>(
    ui: &mut egui::Ui,
    label: &str,
    v: &mut T,
    range: std::ops::RangeInclusive<T>,
    speed: f64,
) {
    value_row(ui, label, v, range, speed, " mm");
}

/// A grid row: a number in `range`, dragged by `speed` a pixel, shown with `suffix`.
pub(crate) fn value_row<T: egui::emath::Numeric>(
    ui: &mut egui::Ui,
    label: &str,
    v: &mut T,
    range: std::ops::RangeInclusive<T>,
    speed: f64,
    suffix: &str,
) {
    ui.label(label);
    ui.add(
        egui::DragValue::new(v)
            .range(range)
            .speed(speed)
            .suffix(suffix),
    );
    ui.end_row();
}

/// A grid row: one of a few words (a flag's values).
pub(crate) fn choice_row(ui: &mut egui::Ui, label: &str, v: &mut String, options: &[&str]) {
    ui.label(label);
    egui::ComboBox::from_id_salt(label)
        .selected_text(v.clone())
        .show_ui(ui, |ui| {
            for k in options {
                ui.selectable_value(v, k.to_string(), *k);
            }
        });
    ui.end_row();
}

impl MethodPanel for FoamPanel {
    fn name(&self) -> &str {
        "foam"
    }

    fn ui(&mut self, ui: &mut egui::Ui, ctx: &PanelContext) {
        let s = &mut self.settings;
        ui.horizontal(|ui| {
            ui.label("E from");
            ui.radio_value(&mut s.grading, Grading::Painted, "painting");
            ui.radio_value(&mut s.grading, Grading::Constant, "constant");
            ui.radio_value(&mut s.grading, Grading::Crust, "crust rule");
        });
        match s.grading {
            Grading::Painted => {
                ui.horizontal(|ui| {
                    ui.label("field grid");
                    ui.add(
                        egui::DragValue::new(&mut s.field_spacing_mm)
                            .range(0.2..=10.0)
                            .speed(0.05)
                            .suffix(" mm"),
                    );
                });
            }
            Grading::Constant => modulus_widget(ui, "E", &mut s.modulus, ctx),
            Grading::Crust => {
                modulus_widget(ui, "crust E", &mut s.crust, ctx);
                modulus_widget(ui, "core E", &mut s.modulus, ctx);
                ui.horizontal(|ui| {
                    ui.label("crust depth");
                    ui.add(
                        egui::DragValue::new(&mut s.crust_mm)
                            .range(0.1..=100.0)
                            .suffix(" mm"),
                    );
                });
            }
        }
        egui::Grid::new("foam settings").show(ui, |ui| {
            mm_row(ui, "cell", &mut s.cell_mm, 2.0..=5.0, 0.05);
            ui.label("seed");
            ui.add(egui::DragValue::new(&mut s.seed));
            ui.end_row();
            choice_row(ui, "skin", &mut s.skin, &["foam", "solid", "none"]);
            mm_row(ui, "pixel", &mut s.pixel_size, 0.01..=5.0, 0.005);
            mm_row(ui, "layer", &mut s.layer_height, 0.01..=5.0, 0.005);
            ui.label("supersample");
            ui.add(egui::DragValue::new(&mut s.supersample).range(1..=8));
            ui.end_row();
            choice_row(ui, "supports", &mut s.supports, &["auto", "none"]);
            ui.label("more flags");
            ui.text_edit_singleline(&mut s.extra)
                .on_hover_text("further slicer flags, e.g. --islands drop");
            ui.end_row();
        });
    }

    fn uses_painting(&self) -> bool {
        self.settings.grading == Grading::Painted
    }

    fn job(
        &self,
        model: &Path,
        painted: Option<PaintedInput>,
        work: &Path,
        out: &Outputs,
    ) -> JobSpec {
        let header = work.join("painted_field.json");
        let field = match (self.uses_painting(), painted) {
            (true, Some(input)) => Some(FieldJob {
                input,
                options: ExtendOptions {
                    spacing_mm: self.settings.field_spacing_mm,
                    ..ExtendOptions::default()
                },
                header: header.clone(),
            }),
            _ => None,
        };
        let argv = self
            .settings
            .argv(model, field.as_ref().map(|_| header.as_path()), out);
        JobSpec {
            argv,
            field,
            files: Vec::new(),
        }
    }

    fn set(&mut self, key: &str, value: &str) -> Result<(), String> {
        let s = &mut self.settings;
        let bad = |what: &str| format!("foam setting {key}: `{value}` is not {what}");
        let f = || value.parse::<f64>().map_err(|_| bad("a number"));
        match key {
            "modulus" => s.modulus = f()?,
            "crust" => s.crust = f()?,
            "crust_mm" => s.crust_mm = f()? as f32,
            "cell" => s.cell_mm = f()? as f32,
            "seed" => s.seed = value.parse().map_err(|_| bad("a whole number"))?,
            "skin" => s.skin = value.into(),
            "pixel_size" => s.pixel_size = f()?,
            "layer_height" => s.layer_height = f()?,
            "supersample" => s.supersample = value.parse().map_err(|_| bad("a whole number"))?,
            "supports" => s.supports = value.into(),
            "field_spacing" => s.field_spacing_mm = f()? as f32,
            "extra" => s.extra = value.into(),
            "grading" => {
                s.grading = match value {
                    "painted" => Grading::Painted,
                    "constant" => Grading::Constant,
                    "crust" => Grading::Crust,
                    _ => return Err(bad("painted, constant or crust")),
                }
            }
            _ => return Err(format!("the foam panel has no setting `{key}`")),
        }
        Ok(())
    }
}
