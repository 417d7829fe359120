//! The relative Young's modulus → seed density table (§4.2), made by `foam_calibrate` and
//! shipped in `assets/foam_modulus_table.json`.

use crate::FoamError;

/// ρ(E/E_s) at the table's beam radius τ_min.
#[derive(Clone, Debug, PartialEq)]
pub struct ModulusTable {
    /// The beam radius the table holds for, mm.
    pub tau_min: f32,
    /// (E/E_s, ρ) pairs, E increasing.
    pub pairs: Vec<(f64, f64)>,
    /// (ρ, solid volume fraction) of the calibration's foams at τ_min, averaged over
    /// realizations, ρ increasing (empty for a table without samples).
    pub volume_fractions: Vec<(f64, f64)>,
}

/// The table shipped with Trabecula.
pub const DEFAULT_TABLE: &str = include_str!("../../../assets/foam_modulus_table.json");

impl ModulusTable {
    /// Reads a table as `foam_calibrate` writes it.
    pub fn parse(json: &str) -> Result<ModulusTable, FoamError> {
        let bad = |why: &str| FoamError::Table(why.into());
        let v: serde_json::Value =
            serde_json::from_str(json).map_err(|e| FoamError::Table(e.to_string()))?;
        let tau_min = v["tau_min_mm"]
            .as_f64()
            .ok_or_else(|| bad("no tau_min_mm"))? as f32;
        let pairs: Vec<(f64, f64)> = v["table_E_rel_to_rho_at_tau_min"]
            .as_array()
            .ok_or_else(|| bad("no table_E_rel_to_rho_at_tau_min"))?
            .iter()
            .map(|p| Some((p[0].as_f64()?, p[1].as_f64()?)))
            .collect::<Option<_>>()
            .ok_or_else(|| bad("a pair of the table is not two numbers"))?;
        if pairs.len() < 2 || pairs.windows(2).any(|w| w[1].0 <= w[0].0) {
            return Err(bad(
                "the table must have two pairs or more, increasing in E",
            ));
        }
        let mut by_rho: std::collections::BTreeMap<u64, (f64, f64, f64)> = Default::default();
        for s in v["samples"].as_array().into_iter().flatten() {
            let (Some(rho), Some(tau), Some(vf)) = (
                s["rho"].as_f64(),
                s["tau"].as_f64(),
                s["volume_fraction"].as_f64(),
            ) else {
                return Err(bad("a sample lacks rho, tau or volume_fraction"));
            };
            if (tau - tau_min as f64).abs() < 1e-6 {
                let e = by_rho.entry(rho.to_bits()).or_insert((rho, 0.0, 0.0));
                e.1 += vf;
                e.2 += 1.0;
            }
        }
        let mut volume_fractions: Vec<(f64, f64)> =
            by_rho.into_values().map(|(r, v, n)| (r, v / n)).collect();
        volume_fractions.sort_by(|a, b| a.0.total_cmp(&b.0));
        Ok(ModulusTable {
            tau_min,
            pairs,
            volume_fractions,
        })
    }

    /// The table's densest foam, seeds per mm³ (`rho_max`).
    pub fn rho_max(json: &str) -> Option<f64> {
        serde_json::from_str::<serde_json::Value>(json).ok()?["rho_max"].as_f64()
    }

    /// The table shipped in `assets/` (checked by the tests: it parses).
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
        Ok(log_log(&self.pairs, i, e_rel) as f32)
    }

    /// The solid volume fraction of the foam the table gives for a relative modulus: the
    /// calibration's own foams at τ_min, log-log interpolated in ρ (None without samples).
    pub fn volume_fraction_for(&self, e_rel: f64) -> Result<Option<f64>, FoamError> {
        let rho = self.density_for(e_rel)? as f64;
        let v = &self.volume_fractions;
        if v.len() < 2 {
            return Ok(None);
        }
        let i = v.partition_point(|p| p.0 < rho).clamp(1, v.len() - 1);
        Ok(Some(log_log(v, i, rho)))
    }
}

/// y at x between points i − 1 and i, interpolated linearly in log x and log y.
fn log_log(p: &[(f64, f64)], i: usize, x: f64) -> f64 {
    let ((x0, y0), (x1, y1)) = (p[i - 1], p[i]);
    let t = (x.ln() - x0.ln()) / (x1.ln() - x0.ln());
    (y0.ln() + t * (y1.ln() - y0.ln())).exp()
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_density_bound_is_the_tables_rho_max() {
        let rho_max = super::ModulusTable::rho_max(super::DEFAULT_TABLE).unwrap();
        assert_eq!(rho_max as f32, crate::MAX_DENSITY);
    }
}
