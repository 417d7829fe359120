//! The foam as a [`geom::infill::Infill`]: a [`SliceFoam`] whose cell cache streams along z,
//! its skin ([`Skin`], the paper's object frame) held by the part's surface, and the GPU fast path when one
//! is given (a layer the device fails on is counted on the CPU, said once).

use crate::cells::SliceFoam;
use crate::slice::{Skin, Surface};
use geom::bvh::MeshBvh;
use geom::glam::Vec3;
use geom::infill::{Infill, InfillError, LayerCoverage, LayerQuery};
use std::sync::{Arc, Once};

/// The part's surface, for the skin: the BVH's signed depth and normal.
impl Surface for MeshBvh {
    fn near(&self, q: Vec3, r: f32) -> Option<(f32, Vec3)> {
        self.surface_near(q, r)
    }
}

/// The foam infill of a part.
pub struct FoamInfill {
    foam: SliceFoam,
    skin: Skin,
    surface: Arc<MeshBvh>,
    gpu: Option<&'static geom::gpu::Gpu>,
    /// What the manifest says of it beyond the foam's own parameters (the modulus field).
    extra: serde_json::Value,
    gpu_failed: Once,
}

impl FoamInfill {
    /// The foam of `params` in the part of `surface`, held by `skin`; `extra` is merged into
    /// its manifest entry.
    pub fn new(
        params: crate::FoamParams,
        skin: Skin,
        surface: Arc<MeshBvh>,
        gpu: Option<&'static geom::gpu::Gpu>,
        extra: serde_json::Value,
    ) -> FoamInfill {
        FoamInfill {
            foam: SliceFoam::new(params),
            skin,
            surface,
            gpu,
            extra,
            gpu_failed: Once::new(),
        }
    }
}

impl Infill for FoamInfill {
    fn name(&self) -> &str {
        "foam"
    }

    fn prepare(&mut self, lo: Vec3, hi: Vec3) {
        self.foam.prepare(lo, hi);
    }

    fn layer(&self, q: &LayerQuery) -> Result<LayerCoverage, InfillError> {
        // No inside, no foam: the layers under a lifted part.
        if q.inside.runs.iter().all(|r| r.is_empty()) {
            return Ok(LayerCoverage {
                infill: vec![0; q.grid.width * q.grid.height],
                skin: Vec::new(),
            });
        }
        let surface: &dyn Surface = &*self.surface;
        let c =
            match self
                .foam
                .coverage_on(self.gpu, q.grid, q.z, q.inside, &self.skin, Some(surface))
            {
                Ok(c) => c,
                Err(crate::EvalError::Gpu(e)) => {
                    self.gpu_failed
                        .call_once(|| eprintln!("note: {e}; those slices are computed on the CPU"));
                    self.foam
                        .coverage(q.grid, q.z, q.inside, &self.skin, Some(surface))
                        .map_err(|e| InfillError::Layer(e.to_string()))?
                }
                Err(e) => return Err(InfillError::Layer(e.to_string())),
            };
        Ok(LayerCoverage {
            infill: c.infill,
            skin: c.skin,
        })
    }

    fn pillar_radius(&self) -> f64 {
        self.foam.params.radius as f64
    }

    fn params(&self) -> serde_json::Value {
        let p = &self.foam.params;
        let (skin, skin_mm, holes) = match &self.skin {
            Skin::None => ("none", None, vec![]),
            Skin::Foam { .. } => ("foam", None, vec![]),
            Skin::Solid { thickness, holes } => (
                "solid",
                Some(*thickness),
                holes
                    .iter()
                    .map(|h| serde_json::json!({ "at_mm": h.at.to_array(), "axis": h.axis.to_array(), "diameter_mm": 2.0 * h.radius }))
                    .collect(),
            ),
        };
        let mut v = serde_json::json!({
            "cell_mm": p.cell,
            "radius_mm": p.radius,
            "density_per_mm3": p.density,
            "graded": p.grading.is_some(),
            "seed": p.seed,
            "skin": skin,
            "skin_mm": skin_mm,
            "drain_holes": holes,
        });
        if let (Some(o), Some(e)) = (v.as_object_mut(), self.extra.as_object()) {
            for (k, x) in e {
                o.insert(k.clone(), x.clone());
            }
        }
        v
    }
}
