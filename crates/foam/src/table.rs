//! The relative Young's modulus → seed density table (§4.2), made by `foam_calibrate` and
//! shipped in `assets/foam_modulus_table.json`.

use crate::FoamError;

/// ρ(E/E_s) at the table's beam radius τ_min.
#[derive(Clone, Debug, PartialEq)]
pub struct ModulusTable {
    pub tau_min: f32,
    /// (E/E_s, ρ) pairs, E increasing.
    pub pairs: Vec<(f64, f64)>,
}

/// The table shipped with Trabecula.
pub const DEFAULT_TABLE: &str = include_str!("../../../assets/foam_modulus_table.json");

impl ModulusTable {
    pub fn parse(json: &str) -> Result<ModulusTable, String> {
        let v: serde_json::Value = serde_json::from_str(json).map_err(|e| e.to_string())?;
        let tau_min = v["tau_min_mm"].as_f64().ok_or("no tau_min_mm")? as f32;
        let pairs: Vec<(f64, f64)> = v["table_E_rel_to_rho_at_tau_min"]
            .as_array()
            .ok_or("no table")?
            .iter()
            .map(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
            .collect::<Option<_>>()
            .ok_or("malformed table")?;
        if pairs.len() < 2 || pairs.windows(2).any(|w| w[1].0 <= w[0].0) {
            return Err("the table must increase in E".into());
        }
        Ok(ModulusTable { tau_min, pairs })
    }

    pub fn shipped() -> ModulusTable {
        ModulusTable::parse(DEFAULT_TABLE).expect("the shipped table parses")
    }

    /// Printable range of E/E_s.
    pub fn range(&self) -> (f64, f64) {
        (self.pairs[0].0, self.pairs[self.pairs.len() - 1].0)
    }

    /// ρ for a relative modulus, log-log interpolated; outside the printable range an error.
    pub fn density_for(&self, e_rel: f64) -> Result<f32, FoamError> {
        let (lo, hi) = self.range();
        if !(e_rel >= lo && e_rel <= hi) {
            return Err(FoamError::Modulus { got: e_rel, lo, hi });
        }
        let i = self
            .pairs
            .partition_point(|p| p.0 < e_rel)
            .clamp(1, self.pairs.len() - 1);
        let ((e0, r0), (e1, r1)) = (self.pairs[i - 1], self.pairs[i]);
        let t = (e_rel.ln() - e0.ln()) / (e1.ln() - e0.ln());
        Ok((r0.ln() + t * (r1.ln() - r0.ln())).exp() as f32)
    }
}
