//! The one way an interior structure enters a print: an [`Infill`].
//!
//! An infill is prepared once for the model (a method may run its optimisation there, and
//! report it through [`Infill::files`]), then answers layer after layer: given the pixel
//! grid, the layer's z and the part's inside at every sample, the solid coverage of every
//! pixel. It may keep state that streams along z ([`Infill::prepare`] is called, in stream
//! order, before each window of layers, which are then asked for in parallel). The trait
//! lives here, below the method crates, so that each method implements it in its own crate
//! and the slicer only lists them: arrows run `geom` ← methods ← `slicer`.
//!
//! Two infills live here because they need nothing but geometry: [`Solid`] and
//! [`FieldInfill`], any [`Field`] solid (negative inside), evaluated at the layer's samples
//! through its WGSL kernel when it has one and its CPU twin otherwise, and intersected exactly
//! with the part's inside.

use crate::field::Field;
use crate::gpu::Gpu;
use crate::raster::{PixelGrid, SampleRows};
use glam::Vec3;
use rayon::prelude::*;

/// One layer as an infill sees it.
pub struct LayerQuery<'a> {
    /// The slice's pixel grid (and its supersampling).
    pub grid: &'a PixelGrid,
    /// The layer's index in the stack.
    pub index: usize,
    /// The z the layer samples, mm.
    pub z: f64,
    /// The part's inside at every sample of the grid.
    pub inside: &'a SampleRows,
}

/// An infill's answer for one layer, in samples per pixel (0 ..= s²), bottom row first.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct LayerCoverage {
    /// The interior structure (inside the part).
    pub infill: Vec<u16>,
    /// Solid of the part's own that holds the structure (a skin): it anchors the infill and
    /// is never taken for an island. Empty when there is none.
    pub skin: Vec<u16>,
}

/// What can go wrong when an infill answers a layer.
#[derive(Debug, thiserror::Error)]
pub enum InfillError {
    /// The infill cannot give this layer (a value it does not support, a failed device).
    #[error("{0}")]
    Layer(String),
}

/// An interior structure, answering layer after layer.
pub trait Infill: Send + Sync {
    /// Its name in the manifest (`solid`, `foam`, …).
    fn name(&self) -> &str;

    /// Called in stream order before the layers of the box [lo, hi] are asked for (which
    /// may then come in parallel): streaming state such as a cell cache is built here.
    fn prepare(&mut self, _lo: Vec3, _hi: Vec3) {}

    /// The layer's coverage; `infill` has one count per pixel of the grid.
    fn layer(&self, q: &LayerQuery) -> Result<LayerCoverage, InfillError>;

    /// Radius of a pillar that holds an island of this infill, mm: its beam's radius.
    fn pillar_radius(&self) -> f64 {
        0.25
    }

    /// Its part of the manifest (`infill_params`).
    fn params(&self) -> serde_json::Value {
        serde_json::Value::Null
    }

    /// Files it writes beside the slices (`report.json` and `history.csv` of an optimising
    /// method), by name.
    fn files(&self) -> Vec<(String, Vec<u8>)> {
        Vec::new()
    }
}

/// The whole inside is solid: all of it the part's own solid (its skin, in the terms of
/// [`LayerCoverage`]), nothing an island.
#[derive(Clone, Copy, Debug, Default)]
pub struct Solid;

impl Infill for Solid {
    fn name(&self) -> &str {
        "solid"
    }

    fn layer(&self, q: &LayerQuery) -> Result<LayerCoverage, InfillError> {
        Ok(LayerCoverage {
            infill: vec![0; q.grid.width * q.grid.height],
            skin: q.inside.coverage(),
        })
    }
}

/// A method's designed solid as an infill: the infill that slices its solid (a
/// [`GpuFieldInfill`] of the method's field) with the files its design wrote beside the slices
/// (`report.json`, `history.csv`, pictures). What an optimising method hands the slicer, so
/// none of them writes the delegation again.
pub struct DesignedInfill {
    /// The solid's infill.
    pub solid: Box<dyn Infill>,
    /// Its name in the manifest.
    pub name: String,
    /// The files beside the slices, by name.
    pub files: Vec<(String, Vec<u8>)>,
    /// Radius of the pillars that hold its islands, mm.
    pub pillar_radius: f64,
}

impl Infill for DesignedInfill {
    fn name(&self) -> &str {
        &self.name
    }

    fn prepare(&mut self, lo: Vec3, hi: Vec3) {
        self.solid.prepare(lo, hi);
    }

    fn layer(&self, q: &LayerQuery) -> Result<LayerCoverage, InfillError> {
        self.solid.layer(q)
    }

    fn pillar_radius(&self) -> f64 {
        self.pillar_radius
    }

    fn params(&self) -> serde_json::Value {
        self.solid.params()
    }

    fn files(&self) -> Vec<(String, Vec<u8>)> {
        self.files.clone()
    }
}

/// A field solid of its own WGSL kernel, for [`FieldInfill`]: the field at many points at
/// once on the GPU.
pub trait GpuField: Field + Send {
    /// The field at the points on the device.
    fn eval_points_gpu(&self, gpu: &Gpu, points: &[Vec3])
    -> Result<Vec<f32>, crate::gpu::GpuError>;
}

/// A sample whose f32 value lies this close to zero is decided by [`Field::eval_precise`],
/// so that the GPU and the CPU (whose f32 results differ by a few ulp) decide it alike.
const NEAR_ZERO: f32 = 1e-5;

/// Any [`Field`] solid (negative inside) as an infill, intersected sample by sample with the
/// part's inside. With a GPU and a field that has a kernel, the samples are evaluated there.
pub struct FieldInfill<F> {
    /// The solid, negative inside, in mm.
    pub field: F,
    /// Its name in the manifest ([`Infill::name`]).
    pub name: String,
    /// The device for [`GpuFieldInfill`]; `None`, or a plain `FieldInfill`, evaluates on
    /// the CPU.
    pub gpu: Option<&'static Gpu>,
    /// Its manifest entry.
    pub params: serde_json::Value,
}

impl<F: Field + Send> FieldInfill<F> {
    /// The field on the CPU only.
    pub fn new(field: F, name: &str, params: serde_json::Value) -> Self {
        FieldInfill {
            field,
            name: name.into(),
            gpu: None,
            params,
        }
    }

    /// Inside samples of the layer, row by row: (sample column, sample row) and point.
    fn inside_points(q: &LayerQuery) -> Vec<(u32, u32, Vec3)> {
        let g = q.grid;
        let mut out = Vec::new();
        for (row, runs) in q.inside.runs.iter().enumerate() {
            for &(c0, c1) in runs {
                for c in c0..c1 {
                    let p = g.sample_xy(c as usize, row);
                    out.push((c, row as u32, Vec3::new(p.x as f32, p.y as f32, q.z as f32)));
                }
            }
        }
        out
    }

    /// Counts the solid samples per pixel from their values (exact near zero).
    fn count(&self, q: &LayerQuery, pts: &[(u32, u32, Vec3)], values: &[f32]) -> Vec<u16> {
        let s = q.grid.supersample;
        let mut out = vec![0u16; q.grid.width * q.grid.height];
        for (&(c, r, p), &v) in pts.iter().zip(values) {
            let solid = if v.abs() < NEAR_ZERO {
                self.field.eval_precise(p.as_dvec3()) < 0.0
            } else {
                v < 0.0
            };
            if solid {
                out[(r as usize / s) * q.grid.width + c as usize / s] += 1;
            }
        }
        out
    }

    /// The layer on the CPU: the field along each sample row (its row form, in parallel).
    fn layer_cpu(&self, q: &LayerQuery) -> LayerCoverage {
        let g = q.grid;
        let s = g.supersample;
        let z = q.z as f32;
        let rows: Vec<Vec<u32>> = q
            .inside
            .runs
            .par_iter()
            .enumerate()
            .map(|(row, runs)| {
                let (mut solid, mut xs, mut vals) = (Vec::new(), Vec::new(), Vec::new());
                let y = g.sample_xy(0, row).y as f32;
                for &(c0, c1) in runs {
                    xs.clear();
                    xs.extend((c0..c1).map(|c| g.sample_xy(c as usize, row).x as f32));
                    vals.resize(xs.len(), 0.0);
                    self.field.eval_row(&xs, y, z, &mut vals);
                    for ((c, &x), &v) in (c0..c1).zip(&xs).zip(&vals) {
                        let inside = if v.abs() < NEAR_ZERO {
                            self.field.eval_precise(Vec3::new(x, y, z).as_dvec3()) < 0.0
                        } else {
                            v < 0.0
                        };
                        if inside {
                            solid.push(c);
                        }
                    }
                }
                solid
            })
            .collect();
        let mut infill = vec![0u16; g.width * g.height];
        for (row, cols) in rows.iter().enumerate() {
            for &c in cols {
                infill[(row / s) * g.width + c as usize / s] += 1;
            }
        }
        LayerCoverage {
            infill,
            skin: Vec::new(),
        }
    }
}

impl<F: Field + Send> Infill for FieldInfill<F> {
    fn name(&self) -> &str {
        &self.name
    }

    fn layer(&self, q: &LayerQuery) -> Result<LayerCoverage, InfillError> {
        Ok(self.layer_cpu(q))
    }

    fn params(&self) -> serde_json::Value {
        self.params.clone()
    }
}

/// A [`FieldInfill`] of a field with a kernel: the layer's inside samples go to the GPU when
/// one is given, and to the CPU twin otherwise. A device failure is the layer's error
/// ([`InfillError::Layer`]).
pub struct GpuFieldInfill<F>(pub FieldInfill<F>);

impl<F: GpuField> Infill for GpuFieldInfill<F> {
    fn name(&self) -> &str {
        &self.0.name
    }

    fn layer(&self, q: &LayerQuery) -> Result<LayerCoverage, InfillError> {
        let Some(gpu) = self.0.gpu else {
            return Ok(self.0.layer_cpu(q));
        };
        let pts = FieldInfill::<F>::inside_points(q);
        let points: Vec<Vec3> = pts.iter().map(|p| p.2).collect();
        let values =
            self.0.field.eval_points_gpu(gpu, &points).map_err(|e| {
                InfillError::Layer(format!("the GPU failed on layer {}: {e}", q.index))
            })?;
        Ok(LayerCoverage {
            infill: self.0.count(q, &pts, &values),
            skin: Vec::new(),
        })
    }

    fn params(&self) -> serde_json::Value {
        self.0.params.clone()
    }
}
