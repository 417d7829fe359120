//! # viewer — paint a stiffness field on a model, see the foam, preview the exact slices
//!
//! The desktop app of Trabecula (Fig. 1 of the foam paper, Martínez, Dumas, Lefebvre 2016:
//! the user paints a stiffness on the surface, the foam follows it inside, the part prints).
//! The window is eframe/egui 0.37 on the workspace's wgpu 30; the 3D viewport is drawn by
//! [`render`] through egui-wgpu's paint callback with `shaders/viewer.wgsl`.
//!
//! The app holds no algorithm. Everything but the widgets is a small module testable without
//! a window:
//! - [`camera`]: the orbit camera and the picking ray; [`pick`]: ray–mesh picking.
//! - [`paint`]: the brush (add, set, smooth; falloff), strokes on the surface's vertices,
//!   undo and redo.
//! - [`colormap`]: E/E_s to colour, the legend, the foam's printable range.
//! - [`extend`]: the painted surface field extended into the volume (harmonic
//!   interpolation), as the `foam::field` grid that `slicer --foam-field` reads.
//! - [`cap`]: the clipping plane's cut, capped by a constrained Delaunay triangulation
//!   (`spade`) of the section polygons.
//! - [`job`]: the slicer's job built from the widgets as the command line builds it
//!   (`slicer::Args`), run on a background thread with progress and cancel.
//! - [`preview`]: the slicer's own PNG of a layer, as the preview shows it.
//! - [`closeup`]: the structure inside a small box, sampled from the job's own infill and
//!   meshed by `geom`'s isosurface, to see the foam in 3D.
//! - [`panel`]: a method's panel ([`panel::MethodPanel`]); the foam's is the first.
//! - [`methods`]: octet's and tpms's panels (designed for a load case; their report and
//!   history after a run); [`loads`]: their load case, opened from a file or picked on the
//!   model.
//! - [`script`]: the `--script FILE` actions the end-to-end test drives the real app with.
//! - [`app`]: the eframe app tying them together.

pub mod app;
pub mod camera;
pub mod cap;
pub mod closeup;
pub mod colormap;
pub mod extend;
pub mod job;
pub mod loads;
pub mod methods;
pub mod paint;
pub mod panel;
pub mod pick;
pub mod preview;
pub mod render;
pub mod script;
