//! The load case of the methods designed for loads (octet, tpms): a `fem::loadcase` JSON file
//! opened from a path, and box regions picked on the model (a click on the surface places a
//! box of a given side there, as a support or as a load with a force in N). The case the job
//! reads is written with `fem::loadcase`'s own types and serialisation, so the file the
//! slicer parses is the one the panel shows, and a file opened here is checked by the same
//! parser the slicer uses.

use fem::loadcase::{Load, LoadCase, Region, Support};
use geom::glam::Vec3;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

/// What a picked region is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// Holds x, y and z of the solid's nodes in it.
    Support,
    /// Pushes its force on the solid's boundary faces in it.
    Load,
}

/// A box region picked on the model.
#[derive(Clone, Debug, PartialEq)]
pub struct Picked {
    /// Support or load.
    pub role: Role,
    /// The surface point clicked, mm.
    pub centre: [f64; 3],
    /// The box's side, mm.
    pub side_mm: f64,
    /// The total force of a load, N.
    pub force_n: [f64; 3],
}

impl Picked {
    /// The box, in `fem::loadcase`'s terms.
    pub fn region(&self) -> Region {
        let h = 0.5 * self.side_mm;
        Region::Box {
            min: self.centre.map(|c| c - h),
            max: self.centre.map(|c| c + h),
        }
    }
}

/// Colours of the regions on the model.
pub const SUPPORT_COLOUR: [u8; 3] = [60, 120, 255];
/// A load's colour.
pub const LOAD_COLOUR: [u8; 3] = [255, 60, 40];

/// The load case's widgets and state.
#[derive(Clone, Debug)]
pub struct LoadCaseEditor {
    /// The file path as typed.
    pub path_box: String,
    /// The file opened (checked by `fem::loadcase`'s parser), if any.
    pub file: Option<(PathBuf, LoadCase)>,
    /// The regions picked on the model, in order.
    pub picked: Vec<Picked>,
    /// Does a click on the model place a region?
    pub picking: bool,
    /// What the next click places.
    pub role: Role,
    /// The next box's side, mm. Default value: 6.
    pub side_mm: f64,
    /// The next load's force, N. Default value: 100 N down.
    pub force_n: [f64; 3],
    /// Bumped on every change of the regions (to repaint the model's colours).
    pub version: u64,
    /// The last error (a file that does not parse), shown in the panel.
    pub error: Option<String>,
}

impl Default for LoadCaseEditor {
    fn default() -> Self {
        LoadCaseEditor {
            path_box: String::new(),
            file: None,
            picked: Vec::new(),
            picking: false,
            role: Role::Support,
            side_mm: 6.0,
            force_n: [0.0, 0.0, -100.0],
            version: 0,
            error: None,
        }
    }
}

impl LoadCaseEditor {
    /// Opens a load case file (its regions join the picked ones); errors name the file and
    /// what the parser says, and keep the last file.
    pub fn open(&mut self, path: &Path) -> Result<(), String> {
        match LoadCase::load(path) {
            Ok(c) => {
                self.path_box = path.display().to_string();
                self.file = Some((path.to_path_buf(), c));
                self.error = None;
                self.version += 1;
                Ok(())
            }
            Err(e) => {
                let e = e.to_string();
                self.error = Some(e.clone());
                Err(e)
            }
        }
    }

    /// Places a region of the current role, side and force at `point` (the surface point
    /// under a click).
    pub fn pick(&mut self, point: [f32; 3]) {
        self.picked.push(Picked {
            role: self.role,
            centre: point.map(f64::from),
            side_mm: self.side_mm,
            force_n: self.force_n,
        });
        self.version += 1;
    }

    /// The load case: the opened file's, with the picked regions added (supports holding
    /// x, y, z; loads with their force); None when there is neither.
    pub fn case(&self) -> Option<LoadCase> {
        if self.file.is_none() && self.picked.is_empty() {
            return None;
        }
        // No materials: the methods' own defaults (octet: PLA; tpms: PLA and epoxy).
        let mut c = self.file.as_ref().map(|f| f.1.clone()).unwrap_or(LoadCase {
            materials: Vec::new(),
            gravity_m_s2: None,
            supports: Vec::new(),
            loads: Vec::new(),
        });
        let (mut ns, mut nl) = (0, 0);
        for p in &self.picked {
            match p.role {
                Role::Support => {
                    ns += 1;
                    c.supports.push(Support {
                        name: format!("picked support {ns}"),
                        region: p.region(),
                        fix: vec!["x".into(), "y".into(), "z".into()],
                    });
                }
                Role::Load => {
                    nl += 1;
                    c.loads.push(Load {
                        name: format!("picked load {nl}"),
                        region: p.region(),
                        facing: None,
                        force_n: Some(p.force_n),
                        pressure_mpa: None,
                    });
                }
            }
        }
        Some(c)
    }

    /// The `--loads` flag and the file to write first: the opened file itself when nothing
    /// was picked, else the whole case as `work/loads.json`. No flag without a case (the
    /// slicer's own check then says that the method needs one).
    pub fn flags(&self, work: &Path) -> (Vec<OsString>, Vec<(PathBuf, String)>) {
        match (&self.file, self.case()) {
            (_, None) => (Vec::new(), Vec::new()),
            (Some((p, _)), Some(_)) if self.picked.is_empty() => {
                (vec!["--loads".into(), p.into()], Vec::new())
            }
            (_, Some(c)) => {
                // Plain structs with string keys: serde_json cannot fail on them; were it to,
                // its message in the file makes the slicer's parser name the file and why.
                let json = serde_json::to_string_pretty(&c).unwrap_or_else(|e| e.to_string());
                let p = work.join("loads.json");
                (vec!["--loads".into(), p.clone().into()], vec![(p, json)])
            }
        }
    }

    /// The picked boxes as the viewport draws them: corners and colour (supports blue,
    /// loads red). A region of the opened file is not drawn (it may be a half-space or
    /// "all"); the panel lists its supports and loads.
    pub fn marks(&self) -> Vec<(Vec3, Vec3, [u8; 3])> {
        self.picked
            .iter()
            .map(|r| {
                let h = 0.5 * r.side_mm;
                let c = Vec3::from_array(r.centre.map(|x| x as f32));
                let colour = match r.role {
                    Role::Support => SUPPORT_COLOUR,
                    Role::Load => LOAD_COLOUR,
                };
                (c - h as f32, c + h as f32, colour)
            })
            .collect()
    }

    /// Sets one of its settings by name (scripts): `loads` PATH, `pick` support|load|off,
    /// `pick_side` MM, `force` X,Y,Z (N), `clear_picks`. Ok(false): not one of its keys.
    pub fn set(&mut self, key: &str, value: &str) -> Result<bool, String> {
        let bad = |what: &str| format!("load case setting {key}: `{value}` is not {what}");
        match key {
            "loads" => self.open(Path::new(value.trim()))?,
            "pick" => match value {
                "support" | "load" => {
                    self.picking = true;
                    self.role = if value == "load" {
                        Role::Load
                    } else {
                        Role::Support
                    };
                }
                "off" => self.picking = false,
                _ => return Err(bad("support, load or off")),
            },
            "pick_side" => {
                self.side_mm = value
                    .parse::<f64>()
                    .ok()
                    .filter(|s| s.is_finite() && *s > 0.0)
                    .ok_or_else(|| bad("a positive length"))?
            }
            "force" => {
                let v: Vec<f64> = value
                    .split(',')
                    .filter_map(|x| x.trim().parse::<f64>().ok())
                    .filter(|x| x.is_finite())
                    .collect();
                self.force_n = <[f64; 3]>::try_from(v).map_err(|_| bad("X,Y,Z in N"))?;
            }
            "clear_picks" => {
                self.picked.clear();
                self.version += 1;
            }
            _ => return Ok(false),
        }
        Ok(true)
    }

    /// Its widgets.
    pub fn ui(&mut self, ui: &mut egui::Ui) {
        ui.label("load case (fem::loadcase JSON; regions in mm, forces in N)");
        ui.horizontal(|ui| {
            ui.text_edit_singleline(&mut self.path_box);
            if ui.button("Open").clicked() && !self.path_box.trim().is_empty() {
                let p = PathBuf::from(self.path_box.trim());
                // The error is kept in self.error and shown below.
                let _ = self.open(&p);
            }
        });
        if let Some((p, c)) = &self.file {
            ui.small(format!(
                "{}: {} supports, {} loads",
                p.display(),
                c.supports.len(),
                c.loads.len()
            ));
        }
        if let Some(e) = &self.error {
            ui.colored_label(egui::Color32::from_rgb(255, 110, 100), format!("⚠ {e}"));
        }
        ui.checkbox(&mut self.picking, "a click on the model places a box")
            .on_hover_text("the box is centred on the surface point clicked");
        ui.horizontal(|ui| {
            ui.radio_value(&mut self.role, Role::Support, "support (fix x y z)");
            ui.radio_value(&mut self.role, Role::Load, "load");
        });
        ui.horizontal(|ui| {
            ui.label("side");
            ui.add(
                egui::DragValue::new(&mut self.side_mm)
                    .range(0.1..=1000.0)
                    .speed(0.1)
                    .suffix(" mm"),
            );
            if self.role == Role::Load {
                ui.label("F");
                for f in &mut self.force_n {
                    ui.add(egui::DragValue::new(f).speed(1.0).suffix(" N"));
                }
            }
        });
        let mut remove = None;
        for (k, p) in self.picked.iter().enumerate() {
            ui.horizontal(|ui| {
                let [x, y, z] = p.centre;
                let what = match p.role {
                    Role::Support => "support".to_string(),
                    Role::Load => format!("load {:?} N", p.force_n),
                };
                ui.small(format!(
                    "{what} at ({x:.1}, {y:.1}, {z:.1}), {:.1} mm",
                    p.side_mm
                ));
                if ui.small_button("remove").clicked() {
                    remove = Some(k);
                }
            });
        }
        if let Some(k) = remove {
            self.picked.remove(k);
            self.version += 1;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn picked_regions_are_written_as_a_load_case_that_parses_back_and_selects_them() {
        let mut e = LoadCaseEditor::default();
        let work = std::env::temp_dir().join(format!("viewer-loads-{}", std::process::id()));
        assert!(e.flags(&work).0.is_empty());
        // The 20 mm cube (x, y −10..10, z 0..20): its face x = −10 held, its top loaded.
        e.pick([-10.0, 0.0, 10.0]);
        e.role = Role::Load;
        e.force_n = [0.0, 0.0, -40.0];
        e.pick([8.0, 0.0, 20.0]);
        let (argv, files) = e.flags(&work);
        assert_eq!(argv[0], "--loads");
        assert_eq!(files.len(), 1);
        let back = LoadCase::from_json(&files[0].1, "loads.json").expect("parses back");
        assert_eq!(Some(back.clone()), e.case());
        // On the cube voxelised at 1 mm: the support holds nodes, the load loads faces.
        let mut model =
            fem::voxel::VoxelModel::solid([20, 20, 20], 1.0, fem::voxel::Material::pla());
        model.origin = [-10.0, -10.0, 0.0];
        let applied = back.apply(&mut model).expect("selects the picked regions");
        assert!(applied.supported_nodes[0].1 > 0, "{applied:?}");
        let (_, faces, f) = &applied.loaded_faces[0];
        assert!(*faces > 0 && (f[2] + 40.0).abs() < 1e-6, "{applied:?}");
        // Shown on the model: a blue box round the support's point, a red one round the load's.
        let m = e.marks();
        assert_eq!(
            m[0],
            (
                Vec3::new(-13.0, -3.0, 7.0),
                Vec3::new(-7.0, 3.0, 13.0),
                SUPPORT_COLOUR
            )
        );
        assert_eq!(m[1].2, LOAD_COLOUR);
        // A file that is not a load case is an error naming it; the picks stay.
        let bad = work.join("bad.json");
        std::fs::create_dir_all(&work).expect("a temp dir");
        std::fs::write(&bad, "{ \"supports\": 3 }").expect("writes");
        let err = e.set("loads", bad.to_str().unwrap_or_default());
        assert!(
            err.as_ref().is_err_and(|m| m.contains("bad.json")),
            "{err:?}"
        );
        assert!(e.set("force", "1,2").is_err());
        assert_eq!(e.picked.len(), 2);
        let _ = std::fs::remove_dir_all(&work);
    }
}
