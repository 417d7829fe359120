//! `history.png`: the curves of Fig. 9 drawn with the `image` crate: the injected volume
//! (blue, scaled to its largest value) and the largest von Mises stress off the supports and
//! loads (grey, what the rounds steer by, scaled to the
//! larger of its largest value and χ) per round, with χ as a red line, on a light grid of
//! tenths. No text: the numbers are in `history.csv`.

use geom::render::{Series, chart, fit_scale};

/// The blue of the volume curve.
pub const VOLUME: [u8; 3] = [30, 80, 200];
/// The grey of the stress curve.
pub const STRESS: [u8; 3] = [110, 110, 110];
/// The red of χ.
pub const YIELD: [u8; 3] = [210, 40, 40];

/// The PNG bytes of the plot of `volume` (mm³) and `stress` (MPa) per round, with `chi`.
pub fn history_png(volume: &[f64], stress: &[f64], chi: f64) -> Vec<u8> {
    let s = fit_scale(stress, chi);
    chart(
        &[
            Series {
                values: volume,
                scale: fit_scale(volume, 0.0),
                rgb: VOLUME,
            },
            Series {
                values: stress,
                scale: s,
                rgb: STRESS,
            },
        ],
        &[(chi * s, YIELD)],
    )
    .png()
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_plot_is_a_png_with_both_curves_and_the_yield_line() {
        let png = super::history_png(&[100.0, 120.0, 150.0], &[40.0, 30.0, 18.0], 20.0);
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), (640, 400));
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        for c in [super::VOLUME, super::STRESS, super::YIELD] {
            assert!(count(c) > 500, "{c:?}");
        }
    }
}
