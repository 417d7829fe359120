//! The eframe app: a left panel (model, brush, legend, the method's panel, the job, the
//! close-up, exports), and a central view that is either the 3D viewport or the slice preview.
//! Every action a widget or the mouse triggers is a method here that a script can call too
//! ([`crate::script`]); heavy work (loading, the field, the job, the close-up) runs on
//! background threads ([`Task`], [`crate::job::Job`]) and the UI only polls them.

use crate::camera::OrbitCamera;
use crate::cap::{Axis, Cutter};
use crate::closeup::CloseupBox;
use crate::colormap::ColourMap;
use crate::job::{Finished, Job, Outputs, PaintedInput};
use crate::paint::{Brush, Falloff, Mode, Painting};
use crate::panel::{MethodPanel, PanelContext};
use crate::preview::SliceImage;
use crate::render::{Layer, SceneCallback, Uniforms, cap_vertices, mesh_vertices};
use crate::script::Action;
use geom::bvh::MeshBvh;
use geom::glam::Vec3;
use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;

/// Work on a background thread, polled by the UI.
pub struct Task<T> {
    handle: Option<JoinHandle<Result<T, String>>>,
    /// Set to ask it to stop.
    pub cancel: Arc<AtomicBool>,
    /// Its progress, 0..=1 (in thousandths).
    pub progress: Arc<std::sync::atomic::AtomicU32>,
}

impl<T: Send + 'static> Task<T> {
    /// Runs `f(cancel, progress)` on its own thread.
    pub fn spawn(
        f: impl FnOnce(&AtomicBool, &dyn Fn(f32)) -> Result<T, String> + Send + 'static,
    ) -> Task<T> {
        let cancel = Arc::new(AtomicBool::new(false));
        let progress = Arc::new(std::sync::atomic::AtomicU32::new(0));
        let (c, p) = (cancel.clone(), progress.clone());
        let handle = std::thread::spawn(move || {
            let report = |f: f32| p.store((f.clamp(0.0, 1.0) * 1000.0) as u32, Ordering::Relaxed);
            f(&c, &report)
        });
        Task {
            handle: Some(handle),
            cancel,
            progress,
        }
    }

    /// Its result once finished (then only once).
    pub fn poll(&mut self) -> Option<Result<T, String>> {
        if !self.handle.as_ref()?.is_finished() {
            return None;
        }
        let h = self.handle.take()?;
        Some(
            h.join()
                .unwrap_or_else(|_| Err("a background task panicked (a bug)".into())),
        )
    }

    /// Fraction done.
    pub fn fraction(&self) -> f32 {
        self.progress.load(Ordering::Relaxed) as f32 / 1000.0
    }
}

/// A loaded model and its painting.
pub struct Model {
    /// Its file.
    pub path: PathBuf,
    /// The validated mesh, with its BVH.
    pub bvh: Arc<MeshBvh>,
    /// What validation said.
    pub summary: String,
    /// The painted E/E_s per vertex.
    pub painting: Painting,
    cutter: Option<Cutter>,
}

/// The cap of the last cut: its plane (axis, offset) and vertices.
type CachedCap = ((Axis, f32), Arc<Vec<crate::render::Vertex>>);

/// The active panel's marks as drawn: (panel, its marks' version), layer version, vertices.
type CachedMarks = ((usize, u64), u64, Arc<Vec<crate::render::Vertex>>);

/// Which view the central panel shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// The 3D viewport.
    Scene,
    /// The slice preview.
    Slice,
}

/// Options from the command line.
#[derive(Clone, Debug, Default)]
pub struct StartOptions {
    /// A model to open.
    pub model: Option<PathBuf>,
    /// Actions to run.
    pub script: Vec<Action>,
    /// A screenshot to write once the model (if any) is shown, then quit.
    pub screenshot: Option<PathBuf>,
}

/// What the script runner waits for.
enum Waiting {
    Nothing,
    Frames(usize),
    Screenshot(Arc<Mutex<Option<Result<(), String>>>>),
    Busy,
}

/// The app.
pub struct ViewerApp {
    model: Option<Model>,
    path_box: String,
    errors: Vec<String>,
    notes: Vec<String>,
    camera: OrbitCamera,
    brush: Brush,
    painting_on: bool,
    e_solid_mpa: f64,
    show_mpa: bool,
    colours: ColourMap,
    clip: Option<(Axis, f32)>,
    clip_flip: bool,
    cap: Option<CachedCap>,
    show_model: bool,
    panels: Vec<Box<dyn MethodPanel>>,
    active: usize,
    work: PathBuf,
    outputs: Outputs,
    export: Outputs,
    job: Option<Job>,
    job_is_export: bool,
    job_panel: usize,
    finished: Option<Finished>,
    view: View,
    slice_z: f64,
    slice: Option<(usize, SliceImage, egui::TextureHandle)>,
    slice_zoom: f32,
    slice_pan: egui::Vec2,
    closeup_box: CloseupBox,
    closeup_task: Option<Task<geom::Mesh>>,
    closeup: Option<(u64, Arc<Vec<crate::render::Vertex>>, usize)>,
    load_task: Option<Task<(PathBuf, geom::Mesh, String)>>,
    save_task: Option<Task<PathBuf>>,
    field_path_box: String,
    /// The model's vertices as drawn, for (the painting's version, the active panel and its
    /// colours' version when it colours the model), and their layer's version.
    model_vertices: Option<(ModelKey, u64, Arc<Vec<crate::render::Vertex>>)>,
    /// The active panel's marks as drawn, for (active panel, its marks' version).
    marks: Option<CachedMarks>,
    versions: u64,
    last_viewport: Option<egui::Rect>,
    last_ndc_dab: Option<Vec3>,
    gpu: bool,
    script: VecDeque<Action>,
    waiting: Waiting,
    /// Set by the script's `quit` (or a failure): the process's exit code.
    pub exit_code: Arc<AtomicI32>,
    quit_after_screenshot: bool,
    scripted: bool,
}

/// What the model's colours depend on: the painting's version, and the active panel with its
/// colours' version when it colours the model ([`MethodPanel::model_colours`]).
type ModelKey = (u64, Option<(usize, u64)>);

const CAP_COLOUR: [u8; 3] = [70, 110, 160];
const CLOSEUP_COLOUR: [u8; 3] = [225, 190, 120];

impl ViewerApp {
    /// The app, before any window (`gpu`: whether egui runs on wgpu, so the viewport can
    /// draw).
    pub fn new(opts: StartOptions, gpu: bool) -> ViewerApp {
        // One work directory per app (removed when it is dropped).
        static APPS: std::sync::atomic::AtomicUsize = std::sync::atomic::AtomicUsize::new(0);
        let work = std::env::temp_dir().join(format!(
            "trabecula-viewer-{}-{}",
            std::process::id(),
            APPS.fetch_add(1, Ordering::SeqCst)
        ));
        let scripted = !opts.script.is_empty() || opts.screenshot.is_some();
        let mut script: VecDeque<Action> = opts.script.into_iter().collect();
        let quit_after = opts.screenshot.is_some();
        if let Some(m) = &opts.model {
            script.push_front(Action::Load(m.clone()));
        }
        if let Some(s) = opts.screenshot {
            script.push_back(Action::Wait(5));
            script.push_back(Action::Screenshot(s));
        }
        let panels = crate::panel::panels();
        ViewerApp {
            model: None,
            path_box: opts
                .model
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_default(),
            errors: Vec::new(),
            notes: Vec::new(),
            camera: OrbitCamera::default(),
            brush: Brush::default(),
            painting_on: true,
            e_solid_mpa: 2000.0,
            show_mpa: false,
            colours: ColourMap::foam(),
            clip: None,
            clip_flip: false,
            cap: None,
            show_model: true,
            panels,
            active: 0,
            outputs: Outputs {
                dir: work.join("slices"),
                ..Outputs::default()
            },
            export: Outputs {
                dir: PathBuf::from("viewer-slices"),
                sl1: None,
                mesh: None,
            },
            work,
            job: None,
            job_is_export: false,
            job_panel: 0,
            finished: None,
            view: View::Scene,
            slice_z: 0.0,
            slice: None,
            slice_zoom: 1.0,
            slice_pan: egui::Vec2::ZERO,
            closeup_box: CloseupBox {
                centre: Vec3::ZERO,
                side: 12.0,
                voxel: 0.1,
            },
            closeup_task: None,
            closeup: None,
            load_task: None,
            save_task: None,
            field_path_box: "painted_field.json".into(),
            model_vertices: None,
            marks: None,
            versions: 1,
            last_viewport: None,
            last_ndc_dab: None,
            gpu,
            script,
            waiting: Waiting::Nothing,
            exit_code: Arc::new(AtomicI32::new(0)),
            quit_after_screenshot: quit_after,
            scripted,
        }
    }

    fn next_version(&mut self) -> u64 {
        self.versions += 1;
        self.versions
    }

    fn error(&mut self, e: impl Into<String>) {
        let e = e.into();
        eprintln!("viewer: error: {e}");
        self.errors.push(e);
    }

    fn note(&mut self, n: impl Into<String>) {
        let n = n.into();
        eprintln!("viewer: {n}");
        self.notes.push(n);
        if self.notes.len() > 6 {
            self.notes.remove(0);
        }
    }

    /// Is any background work running?
    pub fn busy(&self) -> bool {
        self.job.is_some()
            || self.closeup_task.is_some()
            || self.load_task.is_some()
            || self.save_task.is_some()
    }

    /// Opens a model on a background thread (errors appear in the window).
    pub fn open(&mut self, path: PathBuf) {
        self.path_box = path.display().to_string();
        self.load_task = Some(Task::spawn(move |_, _| {
            let load = geom::io::LoadOptions::default();
            let opts = geom::validate::ValidateOptions::default();
            let (mesh, report) =
                geom::validate::load_valid(&path, &load, &opts).map_err(|e| e.to_string())?;
            let b = mesh.bounds().size();
            let summary = format!(
                "{} triangles, {:.1} × {:.1} × {:.1} mm, {:.1} mm³",
                mesh.triangles.len(),
                b.x,
                b.y,
                b.z,
                report.signed_volume
            );
            Ok((path, mesh, summary))
        }));
    }

    fn loaded(&mut self, path: PathBuf, mesh: geom::Mesh, summary: String) {
        let (lo, hi) = (self.colours.lo, self.colours.hi);
        let initial = (lo * hi).sqrt().min(0.01_f64.max(lo));
        let painting = Painting::new(&mesh, initial, (lo, hi));
        let b = mesh.bounds();
        self.camera.frame(b);
        self.closeup_box.centre = b.center();
        self.slice_z = b.center().z as f64;
        self.note(format!("opened {}: {summary}", path.display()));
        self.model = Some(Model {
            path,
            bvh: Arc::new(MeshBvh::new(mesh)),
            summary,
            painting,
            cutter: None,
        });
        self.model_vertices = None;
        self.cap = None;
        self.closeup = None;
        self.finished = None;
        self.slice = None;
        self.show_model = true;
        self.errors.clear();
    }

    /// Paints at the viewport point `ndc` (normalised device coordinates); returns whether
    /// the brush met the surface.
    pub fn paint_at(&mut self, ndc: [f32; 2], aspect: f32) -> bool {
        let Some(m) = self.model.as_mut() else {
            return false;
        };
        let (o, d) = self.camera.ray(ndc[0], ndc[1], aspect);
        let Some(hit) = crate::pick::pick(m.bvh.mesh(), o, d) else {
            return false;
        };
        // Dabs spaced by a quarter of the radius along the drag.
        if let Some(last) = self.last_ndc_dab
            && last.distance(hit.point) < 0.25 * self.brush.radius_mm
        {
            return true;
        }
        m.painting.begin_stroke();
        m.painting
            .dab(&m.bvh.mesh().positions, hit.point, &self.brush);
        self.last_ndc_dab = Some(hit.point);
        true
    }

    /// A click at the viewport point `ndc` for the active panel's picking (a load case's
    /// region placed on the surface); returns whether it met the surface.
    pub fn pick_at(&mut self, ndc: [f32; 2], aspect: f32) -> bool {
        let Some(m) = self.model.as_ref() else {
            return false;
        };
        let (o, d) = self.camera.ray(ndc[0], ndc[1], aspect);
        let Some(hit) = crate::pick::pick(m.bvh.mesh(), o, d) else {
            return false;
        };
        self.panels[self.active].pick(hit.point.to_array());
        true
    }

    fn end_stroke(&mut self) {
        if let Some(m) = self.model.as_mut() {
            m.painting.end_stroke();
        }
        self.last_ndc_dab = None;
    }

    fn panel_context(&self) -> PanelContext {
        PanelContext {
            e_solid_mpa: self.e_solid_mpa,
            show_mpa: self.show_mpa,
            printable: (self.colours.lo, self.colours.hi),
        }
    }

    /// The active method's job for model `m`, writing into `out` (its own files in `work`).
    fn method_job(&self, m: &Model, work: &Path, out: &Outputs) -> crate::job::JobSpec {
        let panel = &self.panels[self.active];
        let painted = panel.uses_painting().then(|| PaintedInput {
            bvh: m.bvh.clone(),
            values: m.painting.values.clone(),
        });
        panel.job(&m.path, painted, work, out)
    }

    /// Starts the active method's job (the preview run, or the export with its outputs).
    pub fn run_job(&mut self, export: bool) {
        if self.job.is_some() {
            return;
        }
        let Some(m) = self.model.as_ref() else {
            self.error("open a model first");
            return;
        };
        let out = if export {
            self.export.clone()
        } else {
            self.outputs.clone()
        };
        let spec = self.method_job(m, &self.work, &out);
        self.job = Some(Job::start(spec, || {}));
        self.job_is_export = export;
        self.job_panel = self.active;
    }

    /// Starts the close-up in the current box.
    pub fn run_closeup(&mut self) {
        let b = self.closeup_box;
        if !(b.side.is_finite() && b.side > 0.0 && b.voxel.is_finite() && b.voxel > 0.0) {
            let e = format!(
                "close-up: the box's side ({} mm) and voxel ({} mm) must be positive",
                b.side, b.voxel
            );
            self.error(e);
            return;
        }
        let Some(m) = self.model.as_ref() else {
            self.error("open a model first");
            return;
        };
        let out = Outputs {
            dir: self.work.join("closeup-unused"),
            ..Outputs::default()
        };
        let spec = self.method_job(m, &self.work.join("closeup"), &out);
        self.closeup_task = Some(Task::spawn(move |cancel, progress| {
            spec.write_files()?;
            if let Some(f) = spec.field {
                crate::job::write_field(f, cancel)?;
            }
            let args = crate::job::parse(&spec.argv)?;
            let (mut infill, bvh) = slicer::infill_of(&args).map_err(|e| e.to_string())?;
            crate::closeup::structure(&mut *infill, &bvh, &b, cancel, progress)
                .map_err(|e| e.to_string())
        }));
    }

    /// Saves the painted field's extension to `path` (background).
    pub fn save_field(&mut self, path: PathBuf) {
        let Some(m) = self.model.as_ref() else {
            self.error("open a model first");
            return;
        };
        let field = crate::job::FieldJob {
            input: PaintedInput {
                bvh: m.bvh.clone(),
                values: m.painting.values.clone(),
            },
            options: crate::extend::ExtendOptions::default(),
            header: path,
        };
        self.save_task = Some(Task::spawn(move |cancel, _| {
            crate::job::write_field(field, cancel)
        }));
    }

    fn poll_tasks(&mut self, ctx: &egui::Context) {
        if let Some(t) = self.load_task.as_mut()
            && let Some(r) = t.poll()
        {
            self.load_task = None;
            match r {
                Ok((p, mesh, s)) => self.loaded(p, mesh, s),
                Err(e) => self.error(format!("could not open the model: {e}")),
            }
        }
        if let Some(j) = self.job.as_mut()
            && let Some(r) = j.poll()
        {
            self.job = None;
            match r {
                Ok(f) => {
                    let m = &f.summary.manifest;
                    let printed =
                        m.sliced_volume_mm3 - m.supports.volume_mm3 - m.islands.pillar_volume_mm3;
                    self.note(format!(
                        "{}: {} slices in {:.1} s, volume fraction {:.2} % → {}",
                        if self.job_is_export {
                            "exported"
                        } else {
                            "sliced"
                        },
                        m.slices,
                        f.summary.seconds,
                        100.0 * printed / m.model_volume_mm3.max(1e-9),
                        f.summary.output.display()
                    ));
                    if let Some(p) = self.panels.get_mut(self.job_panel) {
                        p.finished(&f.summary.output, ctx);
                    }
                    self.finished = Some(f);
                    self.slice = None;
                    self.show_slice(ctx, self.slice_z);
                }
                Err(e) => self.error(e),
            }
        }
        if let Some(t) = self.closeup_task.as_mut()
            && let Some(r) = t.poll()
        {
            self.closeup_task = None;
            match r {
                Ok(mesh) => {
                    let n = mesh.triangles.len();
                    let colours = vec![CLOSEUP_COLOUR; mesh.positions.len()];
                    let v = Arc::new(mesh_vertices(&mesh, &colours, false));
                    let version = self.next_version();
                    self.closeup = Some((version, v, n));
                    let (lo, hi) = self.closeup_box.corners();
                    self.camera.frame(geom::mesh::Aabb { min: lo, max: hi });
                    self.show_model = false;
                    self.view = View::Scene;
                    self.note(format!("close-up: {n} triangles"));
                }
                Err(e) => self.error(format!("close-up: {e}")),
            }
        }
        if let Some(t) = self.save_task.as_mut()
            && let Some(r) = t.poll()
        {
            self.save_task = None;
            match r {
                Ok(p) => self.note(format!("saved the field to {}", p.display())),
                Err(e) => self.error(format!("saving the field: {e}")),
            }
        }
    }

    /// Shows the slice nearest `z` of the last run (reads the slicer's own file).
    pub fn show_slice(&mut self, ctx: &egui::Context, z: f64) {
        self.slice_z = z;
        let Some(f) = self.finished.as_ref() else {
            return;
        };
        let m = &f.summary.manifest;
        let i = crate::preview::layer_at(z, m.origin_mm[2], m.layer_height_mm, m.slices);
        if self.slice.as_ref().is_some_and(|s| s.0 == i) {
            return;
        }
        match crate::preview::load(&f.summary.output, i) {
            Ok(img) => {
                let rgba: Vec<u8> = img.grey.iter().flat_map(|&g| [g, g, g, 255]).collect();
                let ci = egui::ColorImage::from_rgba_unmultiplied(img.size, &rgba);
                let tex = ctx.load_texture("slice", ci, egui::TextureOptions::NEAREST);
                self.slice = Some((i, img, tex));
            }
            Err(e) => self.error(e),
        }
    }

    fn update_cap(&mut self) {
        let Some(m) = self.model.as_mut() else {
            return;
        };
        let Some((axis, offset)) = self.clip else {
            self.cap = None;
            return;
        };
        if self.cap.as_ref().is_some_and(|c| c.0 == (axis, offset)) {
            return;
        }
        if m.cutter.as_ref().is_none_or(|c| c.axis() != axis) {
            m.cutter = Some(Cutter::new(m.bvh.mesh(), axis));
        }
        let tris = m
            .cutter
            .as_ref()
            .map(|c| c.cap(offset as f64))
            .unwrap_or_default();
        self.cap = Some(((axis, offset), Arc::new(cap_vertices(&tris, CAP_COLOUR))));
        self.versions += 1;
    }

    fn layers(&mut self) -> Vec<Layer> {
        let mut out = Vec::new();
        if let Some(m) = self.model.as_ref() {
            let panel = &self.panels[self.active];
            let by_panel = panel.model_colours().map(|v| (self.active, v));
            let key = (m.painting.version, by_panel);
            if self
                .model_vertices
                .as_ref()
                .is_none_or(|(k, _, _)| *k != key)
            {
                let colours: Vec<[u8; 3]> = match by_panel {
                    Some(_) => panel.vertex_colours(&m.bvh.mesh().positions),
                    None => m
                        .painting
                        .values
                        .iter()
                        .map(|&e| self.colours.colour(e as f64))
                        .collect(),
                };
                let verts = Arc::new(mesh_vertices(m.bvh.mesh(), &colours, true));
                self.versions += 1;
                self.model_vertices = Some((key, self.versions, verts));
            }
            if self.show_model
                && let Some((_, v, verts)) = &self.model_vertices
            {
                out.push(Layer {
                    slot: 0,
                    version: *v,
                    vertices: verts.clone(),
                });
            }
        }
        self.update_cap();
        if self.show_model
            && let Some((key, c)) = &self.cap
        {
            out.push(Layer {
                slot: 1,
                version: (key.1.to_bits() as u64) << 2 | key.0.index() as u64,
                vertices: c.clone(),
            });
        }
        if let Some((v, c, _)) = &self.closeup {
            out.push(Layer {
                slot: 2,
                version: *v,
                vertices: c.clone(),
            });
        }
        // The active panel's marks (its load case's boxes), solid boxes of their colours.
        let key = (self.active, self.panels[self.active].marks_version());
        if self.marks.as_ref().is_none_or(|(k, _, _)| *k != key) {
            let verts: Vec<crate::render::Vertex> = self.panels[self.active]
                .marks()
                .iter()
                .flat_map(|(lo, hi, colour)| cap_vertices(&box_triangles(*lo, *hi), *colour))
                .collect();
            self.versions += 1;
            self.marks = Some((key, self.versions, Arc::new(verts)));
        }
        if let Some((_, v, verts)) = &self.marks
            && !verts.is_empty()
        {
            out.push(Layer {
                slot: 3,
                version: *v,
                vertices: verts.clone(),
            });
        }
        if let Some((version, vertices)) = self.panels[self.active].shown() {
            out.push(Layer {
                slot: 4,
                version,
                vertices,
            });
        }
        out
    }

    /// The clipping plane as the shader takes it: what lies on the normal's side of it is cut
    /// away (+axis, or −axis when flipped).
    fn clip_plane(&self) -> Option<(Vec3, f32)> {
        self.clip.map(|(a, o)| {
            let s = if self.clip_flip { -1.0 } else { 1.0 };
            let mut n = Vec3::ZERO;
            n[a.index()] = s;
            (n, s * o)
        })
    }

    fn scene(&mut self, ui: &mut egui::Ui) {
        let size = ui.available_size();
        let (rect, resp) = ui.allocate_exact_size(size, egui::Sense::click_and_drag());
        self.last_viewport = Some(rect);
        let aspect = rect.width() / rect.height().max(1.0);
        let shift = ui.input(|i| i.modifiers.shift);
        let ctrl = ui.input(|i| i.modifiers.ctrl || i.modifiers.command);
        let picking = self.panels[self.active].picking();
        let painting = self.painting_on && !picking && !shift && !ctrl && self.model.is_some();
        if picking
            && resp.clicked()
            && let Some(p) = resp.interact_pointer_pos()
        {
            let ndc = [
                2.0 * (p.x - rect.left()) / rect.width() - 1.0,
                1.0 - 2.0 * (p.y - rect.top()) / rect.height(),
            ];
            if !self.pick_at(ndc, aspect) {
                self.note("the click met no surface");
            }
        }
        if resp.dragged_by(egui::PointerButton::Primary) && painting {
            if let Some(p) = resp.interact_pointer_pos() {
                let ndc = [
                    2.0 * (p.x - rect.left()) / rect.width() - 1.0,
                    1.0 - 2.0 * (p.y - rect.top()) / rect.height(),
                ];
                self.paint_at(ndc, aspect);
            }
        } else if resp.dragged_by(egui::PointerButton::Secondary)
            || (resp.dragged_by(egui::PointerButton::Primary) && shift)
        {
            let d = resp.drag_delta();
            self.camera.pan(d.x, d.y, rect.height());
        } else if resp.dragged_by(egui::PointerButton::Middle)
            || (resp.dragged_by(egui::PointerButton::Primary)
                && (ctrl || !self.painting_on || picking))
        {
            let d = resp.drag_delta();
            self.camera.orbit(d.x * 0.01, d.y * 0.01);
        }
        if resp.drag_stopped() {
            self.end_stroke();
        }
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.camera.zoom((scroll * 0.002).exp());
            }
        }
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, egui::Color32::from_rgb(28, 30, 34));
        if self.model.is_none() && self.closeup.is_none() {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "Open a model (OBJ, STL, glTF, 3MF): type its path on the left and press Open,\n\
                 or drop the file on this window.\n\n\
                 Then paint E/E_s with the left button (Ctrl-drag or middle-drag orbits,\n\
                 Shift-drag or right-drag pans, the wheel zooms), run the foam, and look\n\
                 at its slices and at a close-up of the structure.",
                egui::FontId::proportional(15.0),
                egui::Color32::LIGHT_GRAY,
            );
            return;
        }
        if !self.gpu {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "no wgpu renderer: the 3D view needs eframe's wgpu backend",
                egui::FontId::proportional(15.0),
                egui::Color32::LIGHT_RED,
            );
            return;
        }
        let layers = self.layers();
        let uniforms = Uniforms::new(
            self.camera.view_proj(aspect),
            self.camera.eye(),
            self.clip_plane(),
        );
        painter.add(egui_wgpu::Callback::new_paint_callback(
            rect,
            SceneCallback { uniforms, layers },
        ));
        // The brush's outline under the cursor (not in scripted runs: the cursor is not the
        // script's).
        if painting
            && self.show_model
            && !self.scripted
            && let Some(p) = resp.hover_pos()
        {
            let mm_per_px = 2.0 * self.camera.distance * (0.5 * self.camera.fov_y).tan()
                / rect.height().max(1.0);
            painter.circle_stroke(
                p,
                self.brush.radius_mm / mm_per_px,
                egui::Stroke::new(1.0, egui::Color32::WHITE),
            );
        }
    }

    fn slice_view(&mut self, ui: &mut egui::Ui) {
        let (rect, resp) =
            ui.allocate_exact_size(ui.available_size(), egui::Sense::click_and_drag());
        let painter = ui.painter_at(rect);
        painter.rect_filled(rect, 0.0, egui::Color32::from_rgb(20, 20, 20));
        let Some((i, img, tex)) = self.slice.as_ref() else {
            painter.text(
                rect.center(),
                egui::Align2::CENTER_CENTER,
                "no slices yet: run the job (Slice) first",
                egui::FontId::proportional(15.0),
                egui::Color32::LIGHT_GRAY,
            );
            return;
        };
        if resp.hovered() {
            let scroll = ui.input(|i| i.smooth_scroll_delta.y);
            if scroll != 0.0 {
                self.slice_zoom = (self.slice_zoom * (scroll * 0.003).exp()).clamp(0.05, 200.0);
            }
        }
        if resp.dragged() {
            self.slice_pan += resp.drag_delta();
        }
        let [w, h] = img.size;
        let fit = (rect.width() / w as f32).min(rect.height() / h as f32);
        let scale = fit * self.slice_zoom;
        let size = egui::vec2(w as f32, h as f32) * scale;
        let at = egui::Rect::from_center_size(rect.center() + self.slice_pan, size);
        painter.image(
            tex.id(),
            at,
            egui::Rect::from_min_max(egui::pos2(0.0, 0.0), egui::pos2(1.0, 1.0)),
            egui::Color32::WHITE,
        );
        if let (Some(f), Some(m)) = (self.finished.as_ref(), self.model.as_ref()) {
            let man = &f.summary.manifest;
            let z = man.origin_mm[2] + (*i as f64 + 0.5) * man.layer_height_mm;
            let stroke = egui::Stroke::new(1.0, egui::Color32::from_rgb(255, 120, 40));
            // The outline of the model as loaded here, in the slices' frame: the model's own
            // (a support lift extends the stack below it) unless the flags turn the part or
            // place it on a printer's display (then no outline is drawn).
            if !f.argv.iter().any(|a| a == "--rotate" || a == "--sl1") {
                for s in crate::preview::outline(
                    &m.bvh,
                    z,
                    [man.origin_mm[0], man.origin_mm[1]],
                    man.pixel_size_mm,
                    man.height_px,
                ) {
                    let p = s.map(|q| at.min + egui::vec2(q[0], q[1]) * scale);
                    painter.line_segment(p, stroke);
                }
            }
        }
        painter.text(
            rect.left_top() + egui::vec2(8.0, 8.0),
            egui::Align2::LEFT_TOP,
            format!(
                "{} ({w}×{h} px, {} bytes as written; wheel zooms, drag pans)",
                img.path.display(),
                img.png.len()
            ),
            egui::FontId::monospace(12.0),
            egui::Color32::LIGHT_GRAY,
        );
    }

    fn legend(&self, ui: &mut egui::Ui) {
        let stops: Vec<[u8; 3]> = self.colours.legend(96).iter().map(|s| s.1).collect();
        let marks =
            [self.colours.lo, self.colours.hi].map(|e| self.colours.legend_position(e) as f32);
        crate::colormap::legend_bar(ui, &stops, &marks);
        let fmt = |e: f64| {
            if self.show_mpa {
                format!("{:.1} MPa", e * self.e_solid_mpa)
            } else {
                format!("{e:.4}")
            }
        };
        ui.horizontal(|ui| {
            ui.small(format!(
                "printable (white marks): {} – {}; grey: the foam cannot print it",
                fmt(self.colours.lo),
                fmt(self.colours.hi)
            ));
        });
    }

    fn side_panel(&mut self, ui: &mut egui::Ui) {
        let ctx = ui.ctx().clone();
        ui.heading("Trabecula viewer");
        ui.horizontal(|ui| {
            ui.label("model");
            let r = ui.text_edit_singleline(&mut self.path_box);
            let enter = r.lost_focus() && ui.input(|i| i.key_pressed(egui::Key::Enter));
            if (ui.button("Open").clicked() || enter) && !self.path_box.trim().is_empty() {
                let p = PathBuf::from(self.path_box.trim());
                self.open(p);
            }
        });
        if let Some(t) = &self.load_task {
            ui.add(
                egui::ProgressBar::new(t.fraction())
                    .text("loading…")
                    .animate(true),
            );
        }
        if let Some(m) = &self.model {
            ui.small(&m.summary);
        }
        ui.separator();
        egui::CollapsingHeader::new("View")
            .default_open(true)
            .show(ui, |ui| {
                ui.horizontal(|ui| {
                    ui.selectable_value(&mut self.view, View::Scene, "3D");
                    ui.selectable_value(&mut self.view, View::Slice, "slice");
                    if ui.button("frame model").clicked()
                        && let Some(m) = &self.model
                    {
                        self.camera.frame(m.bvh.mesh().bounds());
                        self.show_model = true;
                    }
                    ui.checkbox(&mut self.show_model, "model");
                });
                let mut on = self.clip.is_some();
                let (mut axis, mut offset) = self.clip.unwrap_or((Axis::Z, self.slice_z as f32));
                ui.horizontal(|ui| {
                    ui.checkbox(&mut on, "clip");
                    ui.radio_value(&mut axis, Axis::X, "x");
                    ui.radio_value(&mut axis, Axis::Y, "y");
                    ui.radio_value(&mut axis, Axis::Z, "z");
                    ui.checkbox(&mut self.clip_flip, "flip");
                });
                if let Some(m) = &self.model {
                    let b = m.bvh.mesh().bounds();
                    let (lo, hi) = (b.min[axis.index()], b.max[axis.index()]);
                    ui.add(egui::Slider::new(&mut offset, lo..=hi).text("mm"));
                }
                self.clip = on.then_some((axis, offset));
            });
        egui::CollapsingHeader::new("Brush")
            .default_open(true)
            .show(ui, |ui| {
                let b = &mut self.brush;
                ui.checkbox(&mut self.painting_on, "paint with the left button");
                ui.add(
                    egui::Slider::new(&mut b.radius_mm, 0.5..=50.0)
                        .logarithmic(true)
                        .text("radius mm"),
                );
                let (lo, hi) = (self.colours.lo, self.colours.hi);
                if self.show_mpa {
                    let mut mpa = b.value * self.e_solid_mpa;
                    if ui
                        .add(
                            egui::Slider::new(
                                &mut mpa,
                                lo * self.e_solid_mpa..=hi * self.e_solid_mpa,
                            )
                            .logarithmic(true)
                            .text("E MPa"),
                        )
                        .changed()
                    {
                        b.value = mpa / self.e_solid_mpa;
                    }
                } else {
                    ui.add(
                        egui::Slider::new(&mut b.value, lo..=hi)
                            .logarithmic(true)
                            .text("E/E_s"),
                    );
                }
                ui.add(egui::Slider::new(&mut b.strength, 0.0..=1.0).text("strength"));
                ui.horizontal(|ui| {
                    ui.radio_value(&mut b.mode, Mode::Set, "set");
                    ui.radio_value(&mut b.mode, Mode::Add, "add");
                    ui.radio_value(&mut b.mode, Mode::Smooth, "smooth");
                });
                ui.horizontal(|ui| {
                    ui.label("falloff");
                    ui.radio_value(&mut b.falloff, Falloff::Constant, "none");
                    ui.radio_value(&mut b.falloff, Falloff::Linear, "linear");
                    ui.radio_value(&mut b.falloff, Falloff::Smooth, "smooth");
                });
                ui.horizontal(|ui| {
                    ui.checkbox(&mut self.show_mpa, "MPa");
                    ui.add_enabled(
                        self.show_mpa,
                        egui::DragValue::new(&mut self.e_solid_mpa)
                            .range(1.0..=1e6)
                            .prefix("E_s ")
                            .suffix(" MPa"),
                    )
                    .on_hover_text("Young's modulus of the printed (solid) material");
                });
                let (can_undo, can_redo) = self
                    .model
                    .as_ref()
                    .map_or((false, false), |m| m.painting.can_undo_redo());
                ui.horizontal(|ui| {
                    if ui
                        .add_enabled(can_undo, egui::Button::new("undo"))
                        .clicked()
                        && let Some(m) = self.model.as_mut()
                    {
                        m.painting.undo();
                    }
                    if ui
                        .add_enabled(can_redo, egui::Button::new("redo"))
                        .clicked()
                        && let Some(m) = self.model.as_mut()
                    {
                        m.painting.redo();
                    }
                    if let Some(m) = &self.model {
                        let (a, b) = m.painting.range();
                        ui.small(format!("painted {a:.4}–{b:.4}"));
                    }
                });
                self.legend(ui);
                ui.horizontal(|ui| {
                    ui.text_edit_singleline(&mut self.field_path_box);
                    if ui
                        .add_enabled(self.save_task.is_none(), egui::Button::new("save field"))
                        .on_hover_text(
                            "the extension into the volume, as `slicer --foam-field` reads it",
                        )
                        .clicked()
                    {
                        let p = PathBuf::from(self.field_path_box.trim());
                        self.save_field(p);
                    }
                });
            });
        ui.separator();
        ui.horizontal(|ui| {
            for k in 0..self.panels.len() {
                let name = self.panels[k].name().to_string();
                ui.selectable_value(&mut self.active, k, name);
            }
        });
        let pctx = self.panel_context();
        self.panels[self.active].ui(ui, &pctx);
        ui.horizontal(|ui| {
            let can = self.job.is_none() && self.model.is_some();
            if ui.add_enabled(can, egui::Button::new("Slice")).clicked() {
                self.run_job(false);
            }
            if self.job.is_some()
                && ui.button("Cancel").clicked()
                && let Some(j) = &self.job
            {
                j.cancel();
            }
        });
        if let Some(j) = &self.job {
            let (stage, f) = j.progress();
            ui.add(
                egui::ProgressBar::new(f)
                    .text(format!("{stage} {:.0} %", 100.0 * f))
                    .animate(true),
            );
        }
        if let Some(f) = &self.finished {
            let m = &f.summary.manifest;
            let printed = m.sliced_volume_mm3 - m.supports.volume_mm3 - m.islands.pillar_volume_mm3;
            ui.small(format!(
                "volume fraction {:.2} %, filtered {:.3} %, islands {} ({} pillars, {:.3} % dropped)\n\
                 E/E_s {:.4}–{:.4}{}",
                100.0 * printed / m.model_volume_mm3.max(1e-9),
                m.filtered_percent,
                m.islands.islands,
                m.islands.pillars,
                m.islands.dropped_percent,
                f.e_range.0,
                f.e_range.1,
                if self.show_mpa {
                    format!(
                        " ({:.1}–{:.1} MPa)",
                        f.e_range.0 * self.e_solid_mpa,
                        f.e_range.1 * self.e_solid_mpa
                    )
                } else {
                    String::new()
                }
            ));
            let (z0, n, lh) = (m.origin_mm[2], m.slices, m.layer_height_mm);
            let mut z = self.slice_z;
            if ui
                .add(egui::Slider::new(&mut z, z0..=z0 + n as f64 * lh).text("z mm"))
                .changed()
            {
                self.show_slice(&ctx, z);
                self.view = View::Slice;
            }
        }
        ui.separator();
        ui.collapsing("Close-up", |ui| {
            let b = &mut self.closeup_box;
            ui.horizontal(|ui| {
                ui.label("centre");
                ui.add(egui::DragValue::new(&mut b.centre.x).speed(0.2));
                ui.add(egui::DragValue::new(&mut b.centre.y).speed(0.2));
                ui.add(egui::DragValue::new(&mut b.centre.z).speed(0.2));
            });
            ui.add(egui::Slider::new(&mut b.side, 2.0..=40.0).text("side mm"));
            ui.add(egui::Slider::new(&mut b.voxel, 0.05..=0.5).text("voxel mm"));
            ui.horizontal(|ui| {
                if ui
                    .add_enabled(
                        self.closeup_task.is_none() && self.model.is_some(),
                        egui::Button::new("Show structure"),
                    )
                    .clicked()
                {
                    self.run_closeup();
                }
                if let Some(t) = &self.closeup_task {
                    ui.add(egui::ProgressBar::new(t.fraction()).desired_width(80.0));
                    if ui.button("Cancel").clicked() {
                        t.cancel.store(true, Ordering::SeqCst);
                    }
                }
                if self.closeup.is_some() && ui.button("hide").clicked() {
                    self.closeup = None;
                    self.show_model = true;
                }
            });
        });
        ui.collapsing("Export", |ui| {
            let mut dir = Some(self.export.dir.clone());
            path_row(ui, "slices to", &mut dir);
            self.export.dir = dir.unwrap_or_else(|| PathBuf::from("viewer-slices"));
            path_row(ui, "SL1 archive", &mut self.export.sl1);
            path_row(ui, "mesh (.stl/.3mf/.obj)", &mut self.export.mesh);
            if ui
                .add_enabled(
                    self.job.is_none() && self.model.is_some(),
                    egui::Button::new("Export"),
                )
                .clicked()
            {
                self.run_job(true);
            }
        });
        ui.separator();
        for n in &self.notes {
            ui.small(n);
        }
    }

    fn errors_bar(&mut self, ui: &mut egui::Ui) {
        if self.errors.is_empty() {
            return;
        }
        egui::Panel::top("errors").show(ui, |ui| {
            let mut clear = false;
            for e in &self.errors {
                ui.colored_label(egui::Color32::from_rgb(255, 110, 100), format!("⚠ {e}"));
            }
            if ui.button("dismiss").clicked() {
                clear = true;
            }
            if clear {
                self.errors.clear();
            }
        });
    }

    /// Runs the script's next actions (as far as nothing is awaited).
    fn step_script(&mut self, ctx: &egui::Context) {
        match &self.waiting {
            Waiting::Nothing => {}
            Waiting::Frames(n) => {
                self.waiting = if *n > 1 {
                    Waiting::Frames(n - 1)
                } else {
                    Waiting::Nothing
                };
                return;
            }
            Waiting::Busy => {
                if self.busy() {
                    return;
                }
                self.waiting = Waiting::Frames(3);
                return;
            }
            Waiting::Screenshot(done) => {
                let r = done.lock().ok().and_then(|mut g| g.take());
                match r {
                    None => return,
                    Some(Ok(())) => self.waiting = Waiting::Nothing,
                    Some(Err(e)) => {
                        self.fail(ctx, &e);
                        return;
                    }
                }
            }
        }
        if self.busy() {
            return;
        }
        let Some(a) = self.script.pop_front() else {
            return;
        };
        eprintln!("viewer: script: {a:?}");
        match a {
            Action::Load(p) => {
                self.open(p);
                self.waiting = Waiting::Busy;
            }
            Action::Orbit(dy, dp) => self.camera.orbit(dy.to_radians(), dp.to_radians()),
            Action::Zoom(f) => self.camera.zoom(f),
            Action::Brush(kv) => {
                for (k, v) in kv {
                    if let Err(e) = self.set_brush(&k, &v) {
                        self.fail(ctx, &e);
                        return;
                    }
                }
            }
            Action::Stroke([x0, y0, x1, y1], steps) => {
                let Some(rect) = self.last_viewport else {
                    self.fail(ctx, "stroke: the 3D view is not shown");
                    return;
                };
                let aspect = rect.width() / rect.height().max(1.0);
                let mut hits = 0;
                for k in 0..=steps.max(1) {
                    let t = k as f32 / steps.max(1) as f32;
                    let (x, y) = (x0 + t * (x1 - x0), y0 + t * (y1 - y0));
                    if self.paint_at([2.0 * x - 1.0, 1.0 - 2.0 * y], aspect) {
                        hits += 1;
                    }
                }
                self.end_stroke();
                if hits == 0 {
                    self.fail(ctx, "stroke: the brush never met the surface");
                    return;
                }
            }
            Action::Undo => {
                if let Some(m) = self.model.as_mut() {
                    m.painting.undo();
                }
            }
            Action::Redo => {
                if let Some(m) = self.model.as_mut() {
                    m.painting.redo();
                }
            }
            Action::Grading(g) => {
                if let Err(e) = self.panels[self.active].set("grading", &g) {
                    self.fail(ctx, &e);
                    return;
                }
            }
            Action::Set(k, v) => {
                if let Err(e) = self.panels[self.active].set(&k, &v) {
                    self.fail(ctx, &e);
                    return;
                }
            }
            Action::Foam => {
                self.run_job(false);
                self.waiting = Waiting::Busy;
            }
            Action::Method(name) => match self.panels.iter().position(|p| p.name() == name) {
                Some(k) => self.active = k,
                None => {
                    self.fail(ctx, &format!("method `{name}`: no such panel"));
                    return;
                }
            },
            Action::Pick(x, y) => {
                let Some(rect) = self.last_viewport else {
                    self.fail(ctx, "pick: the 3D view is not shown");
                    return;
                };
                let aspect = rect.width() / rect.height().max(1.0);
                if !self.pick_at([2.0 * x - 1.0, 1.0 - 2.0 * y], aspect) {
                    self.fail(ctx, "pick: the click met no surface");
                    return;
                }
            }
            Action::Slice(z) => {
                self.show_slice(ctx, z);
                self.view = View::Slice;
            }
            Action::View(v) => {
                self.view = if v == "slice" {
                    View::Slice
                } else {
                    View::Scene
                };
            }
            Action::Clip(c) => {
                self.clip_flip = c.is_some_and(|(a, _)| a.is_uppercase());
                self.clip = c.map(|(a, o)| {
                    let axis = match a.to_ascii_lowercase() {
                        'x' => Axis::X,
                        'y' => Axis::Y,
                        _ => Axis::Z,
                    };
                    (axis, o)
                });
            }
            Action::Closeup(c, side) => {
                if let Some(c) = c {
                    self.closeup_box.centre = Vec3::from_array(c);
                }
                self.closeup_box.side = side;
                self.run_closeup();
                self.waiting = Waiting::Busy;
            }
            Action::Screenshot(p) => {
                let done = Arc::new(Mutex::new(None));
                let d = done.clone();
                // Beside the PNG: where the 3D view was, in the image's pixels (for tests).
                let ppp = ctx.pixels_per_point();
                let view = self
                    .last_viewport
                    .map(|r| [r.left(), r.top(), r.right(), r.bottom()].map(|v| v * ppp));
                let sidecar =
                    serde_json::json!({ "viewport_px": view, "view": format!("{:?}", self.view) });
                ctx.request_screenshot(move |img| {
                    let r = write_png(&p, &img).and_then(|()| {
                        let j = p.with_extension("json");
                        std::fs::write(&j, sidecar.to_string())
                            .map_err(|e| format!("{}: {e}", j.display()))
                    });
                    if let Ok(mut g) = d.lock() {
                        *g = Some(r);
                    }
                });
                self.waiting = Waiting::Screenshot(done);
            }
            Action::Wait(n) => self.waiting = Waiting::Frames(n.max(1)),
            Action::ExpectError(text) => {
                if !self.errors.iter().any(|e| e.contains(&text)) {
                    let shown = self.errors.join(" | ");
                    self.fail(
                        ctx,
                        &format!("expected an error with `{text}`, shown: [{shown}]"),
                    );
                    return;
                }
            }
            Action::ExpectModel => {
                if self.model.is_none() {
                    self.fail(ctx, "expected a model to be open");
                    return;
                }
            }
            Action::ExpectNoError => {
                if !self.errors.is_empty() {
                    let shown = self.errors.join(" | ");
                    self.fail(ctx, &format!("expected no error, shown: [{shown}]"));
                    return;
                }
            }
            Action::Dismiss => self.errors.clear(),
            Action::Quit => {
                ctx.send_viewport_cmd(egui::ViewportCommand::Close);
            }
        }
        if self.script.is_empty()
            && self.quit_after_screenshot
            && matches!(self.waiting, Waiting::Nothing)
        {
            ctx.send_viewport_cmd(egui::ViewportCommand::Close);
        }
    }

    fn fail(&mut self, ctx: &egui::Context, why: &str) {
        self.error(format!("script: {why}"));
        self.exit_code.store(2, Ordering::SeqCst);
        self.script.clear();
        self.waiting = Waiting::Nothing;
        ctx.send_viewport_cmd(egui::ViewportCommand::Close);
    }

    /// Sets a brush setting by name (scripts).
    pub fn set_brush(&mut self, key: &str, value: &str) -> Result<(), String> {
        let b = &mut self.brush;
        let num = || {
            value
                .parse::<f64>()
                .map_err(|_| format!("brush {key}: `{value}` is not a number"))
        };
        match key {
            "radius" => b.radius_mm = num()? as f32,
            "value" => b.value = num()?,
            "mpa" => b.value = num()? / self.e_solid_mpa,
            "strength" => b.strength = num()? as f32,
            "mode" => {
                b.mode = match value {
                    "add" => Mode::Add,
                    "set" => Mode::Set,
                    "smooth" => Mode::Smooth,
                    _ => return Err(format!("brush mode `{value}`: add, set or smooth")),
                }
            }
            "falloff" => {
                b.falloff = match value {
                    "constant" => Falloff::Constant,
                    "linear" => Falloff::Linear,
                    "smooth" => Falloff::Smooth,
                    _ => {
                        return Err(format!(
                            "brush falloff `{value}`: constant, linear or smooth"
                        ));
                    }
                }
            }
            _ => return Err(format!("the brush has no setting `{key}`")),
        }
        Ok(())
    }

    /// The errors shown in the window.
    pub fn errors(&self) -> &[String] {
        &self.errors
    }
}

/// A labelled path box; empty is None.
fn path_row(ui: &mut egui::Ui, label: &str, path: &mut Option<PathBuf>) {
    let mut text = path
        .as_ref()
        .map(|p| p.display().to_string())
        .unwrap_or_default();
    ui.horizontal(|ui| {
        ui.label(label);
        if ui.text_edit_singleline(&mut text).changed() {
            *path = (!text.trim().is_empty()).then(|| PathBuf::from(text.trim()));
        }
    });
}

impl Drop for ViewerApp {
    fn drop(&mut self) {
        if let Some(j) = &self.job {
            j.cancel();
        }
        // The preview's slices and the painted field of this session.
        let _ = std::fs::remove_dir_all(&self.work);
    }
}

/// The 12 triangles of the box `lo`–`hi`, wound outwards.
fn box_triangles(lo: Vec3, hi: Vec3) -> Vec<[Vec3; 3]> {
    let c = |i: usize| {
        Vec3::new(
            if i & 1 == 0 { lo.x } else { hi.x },
            if i & 2 == 0 { lo.y } else { hi.y },
            if i & 4 == 0 { lo.z } else { hi.z },
        )
    };
    // Each face as a quad of corner indices, counter-clockwise seen from outside.
    const FACES: [[usize; 4]; 6] = [
        [0, 4, 6, 2],
        [1, 3, 7, 5],
        [0, 1, 5, 4],
        [2, 6, 7, 3],
        [0, 2, 3, 1],
        [4, 5, 7, 6],
    ];
    FACES
        .iter()
        .flat_map(|[a, b, cc, d]| [[c(*a), c(*b), c(*cc)], [c(*a), c(*cc), c(*d)]])
        .collect()
}

/// Writes an egui screenshot as a PNG.
fn write_png(path: &Path, img: &egui::ColorImage) -> Result<(), String> {
    let [w, h] = img.size;
    let rgba: Vec<u8> = img.pixels.iter().flat_map(|c| c.to_array()).collect();
    image::save_buffer(
        path,
        &rgba,
        w as u32,
        h as u32,
        image::ExtendedColorType::Rgba8,
    )
    .map_err(|e| format!("{}: {e}", path.display()))
}

impl eframe::App for ViewerApp {
    fn ui(&mut self, ui: &mut egui::Ui, _frame: &mut eframe::Frame) {
        let ctx = ui.ctx().clone();
        self.poll_tasks(&ctx);
        let dropped: Vec<PathBuf> = ctx.input(|i| {
            i.raw
                .dropped_files
                .iter()
                .map(|f| f.path().to_path_buf())
                .filter(|p| !p.as_os_str().is_empty())
                .collect()
        });
        if let Some(p) = dropped.into_iter().next() {
            self.open(p);
        }
        if ctx.input(|i| i.modifiers.command && i.key_pressed(egui::Key::Z))
            && let Some(m) = self.model.as_mut()
        {
            if ctx.input(|i| i.modifiers.shift) {
                m.painting.redo();
            } else {
                m.painting.undo();
            }
        }
        self.step_script(&ctx);
        self.errors_bar(ui);
        egui::Panel::left("controls")
            .default_size(330.0)
            .show(ui, |ui| {
                egui::ScrollArea::vertical().show(ui, |ui| self.side_panel(ui));
            });
        egui::CentralPanel::no_frame().show(ui, |ui| match self.view {
            View::Scene => self.scene(ui),
            View::Slice => self.slice_view(ui),
        });
        if self.busy() || !self.script.is_empty() || !matches!(self.waiting, Waiting::Nothing) {
            ctx.request_repaint_after(std::time::Duration::from_millis(30));
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spot() -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/spot.obj")
    }

    /// The painting's colour at each vertex of the model: what the view shows when no
    /// method's map colours it.
    fn painted_colours(app: &ViewerApp) -> Vec<[u8; 3]> {
        let m = app.model.as_ref().expect("the model");
        m.painting
            .values
            .iter()
            .map(|&e| app.colours.colour(e as f64))
            .collect()
    }

    /// Polls the app's background work until nothing runs (no window: a bare egui context).
    fn settle(app: &mut ViewerApp, ctx: &egui::Context) {
        let t0 = std::time::Instant::now();
        while app.busy() && t0.elapsed().as_secs() < 60 {
            app.poll_tasks(ctx);
            std::thread::sleep(std::time::Duration::from_millis(10));
        }
    }

    /// The app on cube20 with the panel `name` active, its model loaded.
    fn cube_with_panel(name: &str, ctx: &egui::Context) -> ViewerApp {
        let mut app = ViewerApp::new(StartOptions::default(), false);
        app.open(Path::new(env!("CARGO_MANIFEST_DIR")).join("../../assets/cube20.stl"));
        settle(&mut app, ctx);
        app.active = app
            .panels
            .iter()
            .position(|p| p.name() == name)
            .expect("the panel");
        app
    }

    #[test]
    fn the_app_opens_paints_under_the_cursor_and_undoes_without_a_window() {
        let ctx = egui::Context::default();
        let mut app = ViewerApp::new(StartOptions::default(), false);
        app.open(spot());
        settle(&mut app, &ctx);
        assert!(app.errors().is_empty(), "{:?}", app.errors());
        let before = app.model.as_ref().map(|m| m.painting.values.clone());
        app.set_brush("value", "0.2").expect("a brush value");
        app.set_brush("radius", "6").expect("a brush radius");
        // The camera frames the model: the middle of the view is on its surface.
        assert!(app.paint_at([0.0, 0.0], 1.5));
        app.end_stroke();
        let m = app.model.as_mut().expect("a model");
        let painted = m.painting.values.iter().filter(|&&v| v == 0.2).count();
        assert!(painted > 3, "{painted} vertices painted");
        assert!(m.painting.undo());
        assert_eq!(Some(m.painting.values.clone()), before);
        // Far off the model the brush meets nothing.
        app.camera.target += Vec3::new(1e4, 0.0, 0.0);
        assert!(!app.paint_at([0.0, 0.0], 1.5));
    }

    #[test]
    fn a_broken_model_is_an_error_in_the_window_and_the_last_model_stays() {
        let ctx = egui::Context::default();
        let mut app = ViewerApp::new(StartOptions::default(), false);
        app.open(spot());
        settle(&mut app, &ctx);
        let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
        for (f, why) in [
            ("cube_no_bottom.obj", "the surface is open"),
            ("not_a_mesh.obj", "not a valid OBJ"),
        ] {
            app.open(data.join(f));
            settle(&mut app, &ctx);
            assert!(
                app.errors().iter().any(|e| e.contains(why)),
                "{f}: {:?}",
                app.errors()
            );
            assert!(app.model.as_ref().is_some_and(|m| m.path == spot()));
        }
        assert!(app.set_brush("mode", "spray").is_err());
    }

    #[test]
    fn the_octet_panel_runs_a_load_case_picked_on_the_model_without_a_window() {
        let ctx = egui::Context::default();
        let mut app = cube_with_panel("octet", &ctx);
        // The cube (x, y −10..10, z 0..20) as octet's tests load it: its face x = −10 held
        // (from a file), and a load picked on the top through the camera's ray.
        std::fs::create_dir_all(&app.work).expect("the work directory");
        let wall = app.work.join("wall.json");
        std::fs::write(
            &wall,
            r#"{ "supports": [{ "name": "wall", "region": { "halfspace": { "point": [-9.7, 0, 0], "normal": [-1, 0, 0] } }, "fix": ["x", "y", "z"] }] }"#,
        )
        .expect("writes");
        let panel = &mut app.panels[app.active];
        for (k, v) in [
            ("loads", wall.to_str().unwrap_or_default()),
            ("cell", "4,8"),
            ("pixel_size", "0.5"),
            ("layer_height", "1"),
            ("supports", "none"),
            ("pick", "load"),
            ("pick_side", "10"),
            ("force", "0,0,-40"),
        ] {
            panel.set(k, v).expect("a setting");
        }
        app.camera.orbit(0.0, 1.5);
        assert!(
            app.pick_at([0.0, 0.0], 1.0),
            "the view's centre is on the cube"
        );
        assert!(
            app.layers()
                .iter()
                .any(|l| l.slot == 3 && l.vertices.len() == 36)
        );
        app.run_job(false);
        settle(&mut app, &ctx);
        assert!(app.errors().is_empty(), "{:?}", app.errors());
        let f = app.finished.as_ref().expect("a finished run");
        assert!(f.argv.iter().any(|a| a == "octet"));
        let case = fem::loadcase::LoadCase::load(&app.work.join("loads.json")).expect("parses");
        assert_eq!((case.supports.len(), case.loads.len()), (1, 1));
        let figures = crate::methods::report_figures(
            &f.summary.output.join("report.json"),
            &[("/cells", "cells")],
        )
        .expect("the report");
        assert!(
            figures[0].1.parse::<usize>().is_ok_and(|n| n > 0),
            "{figures:?}"
        );
        // The model coloured by the cells' walls (cells.json): every vertex of the cube lies
        // in a cell, and takes its colour; the cells are not all one colour; unticked, the
        // painting again.
        let output = f.summary.output.clone();
        let cells = octet::cells::CellsFile::read(&output.join("cells.json")).expect("cells");
        assert_eq!(
            figures[0].1.parse::<usize>().ok(),
            Some(cells.cells.len()),
            "one record a cell"
        );
        let m = app.model.as_ref().expect("the model");
        let positions = m.bvh.mesh().positions.clone();
        let map = crate::methods::ThicknessMap::read(&output, 0).expect("the map");
        let expected: Vec<[u8; 3]> = positions
            .iter()
            .map(|&p| {
                let c = cells
                    .locate(p.as_dvec3().to_array())
                    .unwrap_or_else(|| panic!("no cell holds the vertex {p}"));
                map.cell_colour(&cells.cells[c])
            })
            .collect();
        assert_eq!(app.panels[app.active].vertex_colours(&positions), expected);
        let kinds: std::collections::HashSet<[u8; 3]> =
            cells.cells.iter().map(|c| map.cell_colour(c)).collect();
        assert!(kinds.len() > 1, "one colour for every cell");
        let painted = painted_colours(&app);
        let colours = |v: &[crate::render::Vertex]| v.iter().map(|v| v.colour).collect::<Vec<_>>();
        let (by_walls, by_painting) = (
            colours(&mesh_vertices(m.bvh.mesh(), &expected, true)),
            colours(&mesh_vertices(m.bvh.mesh(), &painted, true)),
        );
        let model_colours = |app: &mut ViewerApp| {
            let layers = app.layers();
            colours(
                &layers
                    .iter()
                    .find(|l| l.slot == 0)
                    .expect("the model drawn")
                    .vertices,
            )
        };
        assert_eq!(model_colours(&mut app), by_walls);
        app.panels[app.active]
            .set("colour_by_thickness", "false")
            .expect("a switch");
        assert_eq!(model_colours(&mut app), by_painting);
        // The close-up samples octet's own infill (the design run again, as the slicer's
        // infill_of builds it).
        app.closeup_box = CloseupBox {
            centre: Vec3::new(0.0, 0.0, 10.0),
            side: 6.0,
            voxel: 0.25,
        };
        app.run_closeup();
        settle(&mut app, &ctx);
        assert!(app.errors().is_empty(), "{:?}", app.errors());
        assert!(
            app.closeup.as_ref().is_some_and(|c| c.2 > 0),
            "walls in the box"
        );
    }

    #[test]
    fn the_tpms_panel_runs_picked_regions_and_shows_its_channel_without_a_window() {
        let ctx = egui::Context::default();
        let mut app = cube_with_panel("tpms", &ctx);
        // Both regions picked through the camera's ray, on opposite sides of the cube (the
        // yaw turns the camera about z by half a turn): one held, one loaded down.
        let panel = &mut app.panels[app.active];
        for (k, v) in [
            ("fem_voxels", "12"),
            ("width_rounds", "0"),
            ("pixel_size", "0.5"),
            ("layer_height", "1"),
            ("supports", "none"),
            ("pick_side", "8"),
            ("force", "0,0,-400"),
        ] {
            panel.set(k, v).expect("a setting");
        }
        let mut eyes = Vec::new();
        for (role, yaw) in [("support", 0.0), ("load", std::f32::consts::PI)] {
            app.panels[app.active].set("pick", role).expect("a role");
            app.camera.orbit(yaw, 0.0);
            assert!(
                app.pick_at([0.0, 0.0], 1.0),
                "{role}: the view's centre is on the cube"
            );
            eyes.push(app.camera.eye() - app.camera.target);
        }
        assert!(eyes[0].dot(eyes[1]) < 0.0, "opposite sides: {eyes:?}");
        app.run_job(false);
        settle(&mut app, &ctx);
        assert!(app.errors().is_empty(), "{:?}", app.errors());
        let f = app.finished.as_ref().expect("a finished run");
        let figures = crate::methods::report_figures(
            &f.summary.output.join("report.json"),
            &[("/max_von_mises_MPa", "max")],
        )
        .expect("the report");
        assert!(
            figures[0].1.parse::<f64>().is_ok_and(|s| s > 0.0),
            "{figures:?}"
        );
        assert!(
            app.layers()
                .iter()
                .any(|l| l.slot == 4 && !l.vertices.is_empty()),
            "the channel is drawn"
        );
        // The model coloured by the stress map: each vertex the colour of the stress of
        // `stress.json`'s part voxels sampled there (within the file's range), not the
        // painting's.
        let output = app.finished.as_ref().expect("a run").summary.output.clone();
        let stress =
            foam::field::ModulusGrid::load(&output.join("stress.json")).expect("the stress map");
        let (lo, hi) = stress.range();
        assert!(lo >= 0.0 && hi > lo, "{lo}–{hi} MPa");
        let chi = 20.0; // the report's χ: the default PLA's
        let m = app.model.as_ref().expect("the model");
        let positions = m.bvh.mesh().positions.clone();
        let expected: Vec<[u8; 3]> = positions
            .iter()
            .map(|&p| {
                let s = stress.sample_nonzero(p) as f64;
                assert!((lo..=hi).contains(&s), "{s} MPa at {p}");
                geom::render::turbo((s / hi.max(chi)) as f32)
            })
            .collect();
        // The surface borders void voxels (0 MPa): read with them, it reads lower.
        let mean = |f: &dyn Fn(Vec3) -> f32| {
            positions.iter().map(|&p| f(p) as f64).sum::<f64>() / positions.len() as f64
        };
        let (part, blended) = (
            mean(&|p| stress.sample_nonzero(p)),
            mean(&|p| stress.sample(p)),
        );
        assert!(part > blended, "{part} vs {blended} MPa");
        assert_eq!(app.panels[app.active].vertex_colours(&positions), expected);
        let painted = painted_colours(&app);
        let (by_stress, by_painting) = (
            mesh_vertices(m.bvh.mesh(), &expected, true),
            mesh_vertices(m.bvh.mesh(), &painted, true),
        );
        let layers = app.layers();
        let model = layers
            .iter()
            .find(|l| l.slot == 0)
            .expect("the model drawn");
        let colours = |v: &[crate::render::Vertex]| v.iter().map(|v| v.colour).collect::<Vec<_>>();
        assert_eq!(colours(&model.vertices), colours(&by_stress));
        assert_ne!(colours(&model.vertices), colours(&by_painting));
        // Unticked: the painting again.
        app.panels[app.active]
            .set("colour_by_stress", "false")
            .expect("a switch");
        let layers = app.layers();
        let model = layers
            .iter()
            .find(|l| l.slot == 0)
            .expect("the model drawn");
        assert_eq!(colours(&model.vertices), colours(&by_painting));
        app.closeup_box = CloseupBox {
            centre: Vec3::new(0.0, 0.0, 10.0),
            side: 8.0,
            voxel: 0.25,
        };
        app.run_closeup();
        settle(&mut app, &ctx);
        assert!(app.errors().is_empty(), "{:?}", app.errors());
        assert!(
            app.closeup.as_ref().is_some_and(|c| c.2 > 0),
            "the channel's walls"
        );
    }
}
