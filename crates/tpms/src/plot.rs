//! `history.png`: the curves of Fig. 9 drawn with the `image` crate: the injected volume
//! (blue, scaled to its largest value) and the largest von Mises stress (grey, scaled to the
//! larger of its largest value and χ) per round, with χ as a red line, on a light grid of
//! tenths. No text: the numbers are in `history.csv`.

use image::{Rgb, RgbImage};

const W: u32 = 640;
const H: u32 = 400;
const M: i64 = 30;

fn line(img: &mut RgbImage, (x0, y0): (i64, i64), (x1, y1): (i64, i64), c: Rgb<u8>) {
    // Bresenham, two pixels wide.
    let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
    let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
    let (mut x, mut y, mut err) = (x0, y0, dx + dy);
    loop {
        for (ox, oy) in [(0, 0), (1, 0), (0, 1)] {
            let (px, py) = (x + ox, y + oy);
            if px >= 0 && py >= 0 && (px as u32) < W && (py as u32) < H {
                img.put_pixel(px as u32, py as u32, c);
            }
        }
        if x == x1 && y == y1 {
            break;
        }
        let e2 = 2 * err;
        if e2 >= dy {
            err += dy;
            x += sx;
        }
        if e2 <= dx {
            err += dx;
            y += sy;
        }
    }
}

/// The blue of the volume curve.
pub const VOLUME: [u8; 3] = [30, 80, 200];
/// The grey of the stress curve.
pub const STRESS: [u8; 3] = [110, 110, 110];
/// The red of χ.
pub const YIELD: [u8; 3] = [210, 40, 40];

/// The PNG bytes of the plot of `volume` (mm³) and `stress` (MPa) per round, with `chi`.
pub fn history_png(volume: &[f64], stress: &[f64], chi: f64) -> Vec<u8> {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let (x0, x1, y0, y1) = (M, W as i64 - M, H as i64 - M, M);
    let grey = Rgb([228, 228, 228]);
    for k in 0..=10 {
        let y = y0 + (y1 - y0) * k / 10;
        line(&mut img, (x0, y), (x1, y), grey);
    }
    let n = volume.len().max(2) - 1;
    let at = |i: usize, v: f64| {
        (
            x0 + ((x1 - x0) as f64 * i as f64 / n as f64).round() as i64,
            y0 + ((y1 - y0) as f64 * v.clamp(0.0, 1.0)).round() as i64,
        )
    };
    let vmax = volume.iter().copied().fold(0.0, f64::max);
    let smax = stress.iter().copied().fold(chi, f64::max);
    let inv = |m: f64| if m > 0.0 { 1.0 / m } else { 0.0 };
    let c = at(0, chi * inv(smax)).1;
    line(&mut img, (x0, c), (x1, c), Rgb(YIELD));
    let black = Rgb([0, 0, 0]);
    line(&mut img, (x0, y0), (x1, y0), black);
    line(&mut img, (x0, y0), (x0, y1), black);
    for (series, scale, colour) in [(volume, inv(vmax), VOLUME), (stress, inv(smax), STRESS)] {
        if series.len() == 1 {
            line(
                &mut img,
                at(0, series[0] * scale),
                (x1, at(0, series[0] * scale).1),
                Rgb(colour),
            );
        }
        for i in 1..series.len() {
            line(
                &mut img,
                at(i - 1, series[i - 1] * scale),
                at(i, series[i] * scale),
                Rgb(colour),
            );
        }
    }
    let mut out = Vec::new();
    image::DynamicImage::ImageRgb8(img)
        .write_to(&mut std::io::Cursor::new(&mut out), image::ImageFormat::Png)
        .expect("PNG encoding of an in-memory image");
    out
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
