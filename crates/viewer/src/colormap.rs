//! E/E_s to colour: a log scale over the foam's printable range (the calibration table's,
//! `foam::table`), coloured by `geom::render::turbo`; values the foam cannot print are grey.
//! The legend spans a wider range than the printable one and marks where it starts and ends.

use geom::render::turbo;

/// The colour of values outside the printable range.
pub const UNPRINTABLE: [u8; 3] = [128, 128, 128];

/// A colour map over the printable range `[lo, hi]` of E/E_s.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ColourMap {
    /// Smallest printable E/E_s.
    pub lo: f64,
    /// Largest printable E/E_s.
    pub hi: f64,
}

impl ColourMap {
    /// The map over the shipped foam table's printable range.
    pub fn foam() -> ColourMap {
        let (lo, hi) = foam::table::ModulusTable::shipped().range();
        ColourMap { lo, hi }
    }

    /// Where `e` lies on the log scale: 0 at `lo`, 1 at `hi` (outside when not in 0..=1).
    pub fn position(&self, e: f64) -> f64 {
        (e.max(1e-12).ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
    }

    /// Is `e` printable?
    pub fn printable(&self, e: f64) -> bool {
        e >= self.lo * (1.0 - 1e-6) && e <= self.hi * (1.0 + 1e-6)
    }

    /// The colour of E/E_s = `e`.
    pub fn colour(&self, e: f64) -> [u8; 3] {
        if !self.printable(e) {
            return UNPRINTABLE;
        }
        turbo(self.position(e).clamp(0.0, 1.0) as f32)
    }

    /// The legend's range: a decade-ish margin on each side of the printable range.
    pub fn legend_range(&self) -> (f64, f64) {
        (self.lo / 4.0, self.hi * 4.0)
    }

    /// `n` (value, colour) stops of the legend from its low to its high end, log-spaced.
    pub fn legend(&self, n: usize) -> Vec<(f64, [u8; 3])> {
        let (a, b) = self.legend_range();
        (0..n.max(2))
            .map(|i| {
                let t = i as f64 / (n.max(2) - 1) as f64;
                let e = (a.ln() + t * (b.ln() - a.ln())).exp();
                (e, self.colour(e))
            })
            .collect()
    }

    /// Where `e` lies on the legend: 0 at its low end, 1 at its high end.
    pub fn legend_position(&self, e: f64) -> f64 {
        let (a, b) = self.legend_range();
        (e.max(1e-12).ln() - a.ln()) / (b.ln() - a.ln())
    }
}

/// A legend's bar across the panel: `stops` colours from left to right, a white mark at each
/// of `marks` (0 at the left end, 1 at the right).
pub fn legend_bar(ui: &mut egui::Ui, stops: &[[u8; 3]], marks: &[f32]) {
    let (rect, _) =
        ui.allocate_exact_size(egui::vec2(ui.available_width(), 18.0), egui::Sense::hover());
    let p = ui.painter();
    let dx = rect.width() / stops.len().max(1) as f32;
    for (k, c) in stops.iter().enumerate() {
        let r = egui::Rect::from_min_size(
            rect.min + egui::vec2(k as f32 * dx, 0.0),
            egui::vec2(dx + 0.5, rect.height()),
        );
        p.rect_filled(r, 0.0, egui::Color32::from_rgb(c[0], c[1], c[2]));
    }
    for &t in marks {
        let x = rect.left() + t * rect.width();
        p.line_segment(
            [
                egui::pos2(x, rect.top() - 3.0),
                egui::pos2(x, rect.bottom() + 3.0),
            ],
            egui::Stroke::new(2.0, egui::Color32::WHITE),
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_printable_range_is_coloured_and_the_rest_grey() {
        let m = ColourMap::foam();
        assert_eq!(m.colour(m.lo / 2.0), UNPRINTABLE);
        assert_eq!(m.colour(m.hi * 2.0), UNPRINTABLE);
        assert_ne!(m.colour(m.lo), UNPRINTABLE);
        assert_ne!(m.colour(m.lo), m.colour(m.hi));
        let l = m.legend(64);
        assert_eq!(l.first().map(|s| s.1), Some(UNPRINTABLE));
        assert!(l.iter().any(|s| s.1 != UNPRINTABLE));
        assert!(m.legend_position(m.lo) > 0.0 && m.legend_position(m.hi) < 1.0);
    }
}
