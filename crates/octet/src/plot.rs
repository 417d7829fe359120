//! `history.png`: the convergence curves of Fig. 1d / 6b, drawn with the `image` crate: the
//! compliance (blue, scaled to its largest value) and the volume fraction (red, 0 to 1) per
//! iteration, on a light grid of tenths. No text: the numbers are in `history.csv`.

use geom::render::{Series, chart, fit_scale};

/// The blue of the compliance curve.
pub const COMPLIANCE: [u8; 3] = [30, 80, 200];
/// The red of the volume-fraction curve.
pub const VOLUME_FRACTION: [u8; 3] = [200, 40, 40];

/// The PNG bytes of the plot of `compliance` and `volume_fraction` per iteration.
pub fn history_png(compliance: &[f64], volume_fraction: &[f64]) -> Vec<u8> {
    chart(
        &[
            Series {
                values: compliance,
                scale: fit_scale(compliance, 0.0),
                rgb: COMPLIANCE,
            },
            Series {
                values: volume_fraction,
                scale: 1.0,
                rgb: VOLUME_FRACTION,
            },
        ],
        &[],
    )
    .png()
}

#[cfg(test)]
mod tests {
    #[test]
    fn the_plot_is_a_png_with_both_curves() {
        let png = super::history_png(&[10.0, 8.0, 7.0, 6.9], &[1.0, 0.8, 0.6, 0.45]);
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), (640, 400));
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count(super::COMPLIANCE) > 500 && count(super::VOLUME_FRACTION) > 500);
    }
}
