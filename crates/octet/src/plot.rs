//! `history.png`: the convergence curves of Fig. 1d / 6b, drawn with the `image` crate: the
//! compliance (blue, scaled to its largest value) and the volume fraction (red, 0 to 1) per
//! iteration, on a light grid of tenths. No text: the numbers are in `history.csv`.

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

/// The PNG bytes of the plot of `compliance` and `volume_fraction` per iteration.
pub fn history_png(compliance: &[f64], volume_fraction: &[f64]) -> Vec<u8> {
    let mut img = RgbImage::from_pixel(W, H, Rgb([255, 255, 255]));
    let (x0, x1, y0, y1) = (M, W as i64 - M, H as i64 - M, M);
    let grey = Rgb([225, 225, 225]);
    for k in 0..=10 {
        let y = y0 + (y1 - y0) * k / 10;
        line(&mut img, (x0, y), (x1, y), grey);
    }
    let black = Rgb([0, 0, 0]);
    line(&mut img, (x0, y0), (x1, y0), black);
    line(&mut img, (x0, y0), (x0, y1), black);
    let n = compliance.len().max(2) - 1;
    let at = |i: usize, v: f64| {
        (
            x0 + ((x1 - x0) as f64 * i as f64 / n as f64).round() as i64,
            y0 + ((y1 - y0) as f64 * v.clamp(0.0, 1.0)).round() as i64,
        )
    };
    let cmax = compliance.iter().copied().fold(0.0, f64::max);
    for (series, scale, colour) in [
        (
            compliance,
            if cmax > 0.0 { 1.0 / cmax } else { 0.0 },
            Rgb([30, 80, 200]),
        ),
        (volume_fraction, 1.0, Rgb([200, 40, 40])),
    ] {
        for i in 1..series.len() {
            line(
                &mut img,
                at(i - 1, series[i - 1] * scale),
                at(i, series[i] * scale),
                colour,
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
    fn the_plot_is_a_png_with_both_curves() {
        let png = super::history_png(&[10.0, 8.0, 7.0, 6.9], &[1.0, 0.8, 0.6, 0.45]);
        let img = image::load_from_memory(&png).unwrap().to_rgb8();
        assert_eq!((img.width(), img.height()), (640, 400));
        let count = |c: [u8; 3]| img.pixels().filter(|p| p.0 == c).count();
        assert!(count([30, 80, 200]) > 500 && count([200, 40, 40]) > 500);
    }
}
