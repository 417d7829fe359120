//! Colour maps of a scalar on a mesh's surface, rendered to an image on the CPU: the
//! deformation and stress pictures the methods write beside their slices (the frame paper's
//! Fig. 3–5), with no window or GPU needed, so they come out the same on every machine.
//!
//! An orthographic view fitted to the mesh, a depth buffer, per-vertex values interpolated
//! across each triangle and shaded by the face's angle to the viewer.

use crate::Mesh;
use glam::Vec3;

/// An RGBA image, rows top to bottom.
#[derive(Clone, Debug, PartialEq)]
pub struct Image {
    /// Pixels across.
    pub width: usize,
    /// Pixels down.
    pub height: usize,
    /// 4 bytes per pixel.
    pub rgba: Vec<u8>,
}

impl Image {
    /// An image filled with one colour.
    pub fn filled(width: usize, height: usize, rgba: [u8; 4]) -> Image {
        Image {
            width,
            height,
            rgba: rgba.repeat(width * height),
        }
    }

    /// The pixel at (x, y).
    pub fn pixel(&self, x: usize, y: usize) -> [u8; 4] {
        let i = 4 * (y * self.width + x);
        [
            self.rgba[i],
            self.rgba[i + 1],
            self.rgba[i + 2],
            self.rgba[i + 3],
        ]
    }

    fn set(&mut self, x: usize, y: usize, c: [u8; 4]) {
        let i = 4 * (y * self.width + x);
        self.rgba[i..i + 4].copy_from_slice(&c);
    }

    /// `parts` side by side, top-aligned, on `background`.
    pub fn beside(parts: &[Image], background: [u8; 4]) -> Image {
        let width = parts.iter().map(|p| p.width).sum();
        let height = parts.iter().map(|p| p.height).max().unwrap_or(0);
        let mut out = Image::filled(width, height, background);
        let mut x0 = 0;
        for p in parts {
            for y in 0..p.height {
                for x in 0..p.width {
                    out.set(x0 + x, y, p.pixel(x, y));
                }
            }
            x0 += p.width;
        }
        out
    }

    /// `part` drawn with its top left corner at (x, y), clipped to this image.
    pub fn draw(&mut self, part: &Image, x: usize, y: usize) {
        for py in 0..part.height.min(self.height.saturating_sub(y)) {
            for px in 0..part.width.min(self.width.saturating_sub(x)) {
                self.set(x + px, y + py, part.pixel(px, py));
            }
        }
    }

    /// This image under a band that says what it shows: `title` centred in black.
    pub fn titled(&self, title: &str) -> Image {
        let t = text(title, 2, [0, 0, 0, 255]);
        let band = t.height + 12;
        let mut out = Image::filled(self.width.max(t.width + 8), self.height + band, [255; 4]);
        out.draw(&t, (out.width - t.width) / 2, 6);
        out.draw(self, (out.width - self.width) / 2, band);
        out
    }

    /// The image as PNG bytes.
    pub fn png(&self) -> Vec<u8> {
        use image::ImageEncoder;
        let mut out = Vec::new();
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(
                &self.rgba,
                self.width as u32,
                self.height as u32,
                image::ExtendedColorType::Rgba8,
            )
            .expect("in-memory PNG encoding of a well-sized image");
        out
    }
}

/// Turbo (Mikhailov, Google 2019), its published polynomial fit: blue for low through green
/// to red for high, the "cool to warm" of the papers' figures, and perceptually ordered.
/// `t` is clamped to [0, 1].
pub fn turbo(t: f32) -> [u8; 3] {
    let t = t.clamp(0.0, 1.0) as f64;
    let poly = |c: [f64; 6]| {
        let v = c[0] + t * (c[1] + t * (c[2] + t * (c[3] + t * (c[4] + t * c[5]))));
        (v.clamp(0.0, 1.0) * 255.0).round() as u8
    };
    [
        poly([
            0.13572138,
            4.61539260,
            -42.66032258,
            132.13108234,
            -152.94239396,
            59.28637943,
        ]),
        poly([
            0.09140261,
            2.19418839,
            4.84296658,
            -14.18503333,
            4.27729857,
            2.82956604,
        ]),
        poly([
            0.10667330,
            12.64194608,
            -60.58204836,
            110.36276771,
            -89.90310912,
            27.34824973,
        ]),
    ]
}

/// How a mesh is looked at.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct View {
    /// The direction the viewer looks along (need not be unit).
    pub look: Vec3,
    /// Which way is up on the image (made orthogonal to `look`).
    pub up: Vec3,
}

impl View {
    /// Looking along +y with z up: the front of a part standing on the plate.
    pub const FRONT: View = View {
        look: Vec3::Y,
        up: Vec3::Z,
    };
}

/// An orthographic camera fitted to a set of points: mm → pixel x (right), y (down) and depth.
struct Camera {
    right: Vec3,
    up: Vec3,
    look: Vec3,
    min: Vec3,
    scale: f32,
    offset: Vec3,
}

impl Camera {
    fn fit(view: View, points: impl Iterator<Item = Vec3> + Clone, size: usize) -> Camera {
        let look = view.look.normalize();
        let right = look.cross(view.up).normalize();
        let up = right.cross(look);
        let mut cam = Camera {
            right,
            up,
            look,
            min: Vec3::ZERO,
            scale: 1.0,
            offset: Vec3::ZERO,
        };
        let q: Vec<Vec3> = points.map(|p| cam.raw(p)).collect();
        let b = crate::mesh::Aabb::from_points(&q);
        let margin = 0.04 * size as f32;
        cam.scale = (size as f32 - 2.0 * margin) / b.size().x.max(b.size().y).max(1e-12);
        cam.min = b.min;
        cam.offset = Vec3::new(
            0.5 * (size as f32 - cam.scale * b.size().x),
            0.5 * (size as f32 - cam.scale * b.size().y),
            0.0,
        );
        cam
    }

    fn raw(&self, p: Vec3) -> Vec3 {
        Vec3::new(p.dot(self.right), -p.dot(self.up), p.dot(self.look))
    }

    /// Pixel coordinates, with the depth (mm along the look) kept as z.
    fn screen(&self, p: Vec3) -> Vec3 {
        let r = self.raw(p);
        let s = (r - self.min) * self.scale + self.offset;
        Vec3::new(s.x, s.y, r.z)
    }
}

/// A pixel of colour `turbo((value − lo) / span)` dimmed by `shade`, if nearer than the depth
/// buffer says.
fn plot(img: &mut Image, depth: &mut [f32], (x, y, z): (usize, usize, f32), t: f32, shade: f32) {
    let d = &mut depth[y * img.width + x];
    if z < *d {
        *d = z;
        let rgb = turbo(t).map(|k| (k as f32 * shade).round() as u8);
        img.set(x, y, [rgb[0], rgb[1], rgb[2], 255]);
    }
}

/// The mesh seen through `view`, fitted into `size` × `size` pixels, each vertex coloured by
/// `turbo((value − lo) / (hi − lo))` and shaded; the background is white. `values` has one
/// entry per vertex.
pub fn colour_map(
    mesh: &Mesh,
    values: &[f32],
    [lo, hi]: [f32; 2],
    view: View,
    size: usize,
) -> Image {
    assert_eq!(values.len(), mesh.positions.len(), "one value per vertex");
    let cam = Camera::fit(view, mesh.positions.iter().copied(), size);
    let screen: Vec<Vec3> = mesh.positions.iter().map(|&p| cam.screen(p)).collect();
    let mut img = Image::filled(size, size, [255; 4]);
    let mut depth = vec![f32::INFINITY; size * size];
    let span = (hi - lo).max(1e-30);
    for (t, tri) in mesh.triangles.iter().enumerate() {
        let [a, bb, c] = tri.map(|i| screen[i as usize]);
        let area = (bb.x - a.x) * (c.y - a.y) - (bb.y - a.y) * (c.x - a.x);
        if area.abs() < 1e-12 {
            continue;
        }
        let shade = 0.35 + 0.65 * mesh.triangle_normal(t).dot(cam.look).abs();
        let v = tri.map(|i| values[i as usize]);
        let x0 = a.x.min(bb.x).min(c.x).floor().max(0.0) as usize;
        let x1 = (a.x.max(bb.x).max(c.x).ceil().max(0.0) as usize).min(size);
        let y0 = a.y.min(bb.y).min(c.y).floor().max(0.0) as usize;
        let y1 = (a.y.max(bb.y).max(c.y).ceil().max(0.0) as usize).min(size);
        for y in y0..y1 {
            for x in x0..x1 {
                let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                let w0 = ((bb.x - px) * (c.y - py) - (bb.y - py) * (c.x - px)) / area;
                let w1 = ((c.x - px) * (a.y - py) - (c.y - py) * (a.x - px)) / area;
                let w2 = 1.0 - w0 - w1;
                if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                    continue;
                }
                let z = w0 * a.z + w1 * bb.z + w2 * c.z;
                let value = w0 * v[0] + w1 * v[1] + w2 * v[2];
                plot(&mut img, &mut depth, (x, y, z), (value - lo) / span, shade);
            }
        }
    }
    img
}

/// Segments (a beam frame) seen through `view`, fitted into `size` × `size` pixels, drawn as
/// shaded tubes of `width` pixels coloured by the value at their ends (interpolated along
/// them) on the scale `[lo, hi]`; the background is white.
pub fn colour_segments(
    segments: &[[Vec3; 2]],
    values: &[[f32; 2]],
    [lo, hi]: [f32; 2],
    view: View,
    size: usize,
    width: f32,
) -> Image {
    assert_eq!(values.len(), segments.len(), "two values per segment");
    let cam = Camera::fit(view, segments.iter().flatten().copied(), size);
    let mut img = Image::filled(size, size, [255; 4]);
    let mut depth = vec![f32::INFINITY; size * size];
    let span = (hi - lo).max(1e-30);
    let r = 0.5 * width.max(1.0);
    for (s, v) in segments.iter().zip(values) {
        let [a, b] = s.map(|p| cam.screen(p));
        let ab = b - a;
        let len2 = (ab.x * ab.x + ab.y * ab.y).max(1e-12);
        let x0 = (a.x.min(b.x) - r).floor().max(0.0) as usize;
        let x1 = ((a.x.max(b.x) + r).ceil().max(0.0) as usize).min(size);
        let y0 = (a.y.min(b.y) - r).floor().max(0.0) as usize;
        let y1 = ((a.y.max(b.y) + r).ceil().max(0.0) as usize).min(size);
        for y in y0..y1 {
            for x in x0..x1 {
                let (px, py) = (x as f32 + 0.5 - a.x, y as f32 + 0.5 - a.y);
                let t = ((px * ab.x + py * ab.y) / len2).clamp(0.0, 1.0);
                let (dx, dy) = (px - t * ab.x, py - t * ab.y);
                let d2 = (dx * dx + dy * dy) / (r * r);
                if d2 > 1.0 {
                    continue;
                }
                // A tube: nearer and brighter along its axis.
                let z = a.z + t * ab.z - (1.0 - d2).sqrt() * r / cam.scale;
                let value = v[0] + t * (v[1] - v[0]);
                plot(
                    &mut img,
                    &mut depth,
                    (x, y, z),
                    (value - lo) / span,
                    0.45 + 0.55 * (1.0 - d2).sqrt(),
                );
            }
        }
    }
    img
}

/// A vertical colour bar `height` pixels tall for values in [lo, hi], high values at the top,
/// with a black tick and its number (`unit` after it, e.g. "mm") every quarter: the legend of
/// [`colour_map`] and [`colour_segments`].
pub fn colour_bar(height: usize, [lo, hi]: [f64; 2], unit: &str) -> Image {
    let labels: Vec<Image> = (0..=4)
        .map(|k| {
            let v = hi - (hi - lo) * k as f64 / 4.0;
            text(
                &format!("{} {unit}", number(v, hi.abs().max(lo.abs()))),
                2,
                [0, 0, 0, 255],
            )
        })
        .collect();
    let label_w = labels.iter().map(|l| l.width).max().unwrap_or(0);
    let (bar_w, gap) = (24, 6);
    let mut img = Image::filled(bar_w + gap + label_w + 4, height, [255; 4]);
    let (x0, x1) = (4, 4 + bar_w - 8);
    let (y0, y1) = (height / 20, height - height / 20);
    let tick_y = |k: usize| y0 + k * (y1 - y0 - 1) / 4;
    for y in y0..y1 {
        let t = 1.0 - (y - y0) as f32 / (y1 - y0 - 1).max(1) as f32;
        let rgb = turbo(t);
        let tick = (0..=4).any(|k| y == tick_y(k));
        for x in x0..x1 + if tick { 4 } else { 0 } {
            let c = if tick && x >= x1 - (x1 - x0) / 3 {
                [0, 0, 0, 255]
            } else {
                [rgb[0], rgb[1], rgb[2], 255]
            };
            img.set(x, y, c);
        }
    }
    for (k, l) in labels.iter().enumerate() {
        let y = tick_y(k)
            .saturating_sub(l.height / 2)
            .min(height.saturating_sub(l.height));
        img.draw(l, bar_w + gap, y);
    }
    img
}

/// `v` with the decimals that a scale whose largest value is `top` needs (three significant
/// digits of `top`): 0.0512, 1.25, 38.5, 1040.
pub fn number(v: f64, top: f64) -> String {
    let digits = if top > 0.0 && top.is_finite() {
        (2 - top.log10().floor() as i32).clamp(0, 6) as usize
    } else {
        2
    };
    format!("{v:.digits$}")
}

/// The rows of a 5 × 7 pixel glyph, top first, bit 4 the leftmost column: digits, capital
/// letters (lower case is drawn as capitals but for the m of "mm") and the punctuation of
/// numbers and titles.
fn glyph(c: char) -> [u8; 7] {
    if c == 'm' {
        return [0, 0, 0x1A, 0x15, 0x15, 0x11, 0x11];
    }
    match c.to_ascii_uppercase() {
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1C, 0x12, 0x11, 0x11, 0x11, 0x12, 0x1C],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x11, 0x0A, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        ' ' => [0; 7],
        '.' => [0, 0, 0, 0, 0, 0x0C, 0x0C],
        ',' => [0, 0, 0, 0, 0x0C, 0x04, 0x08],
        '-' => [0, 0, 0, 0x1F, 0, 0, 0],
        '+' => [0, 0x04, 0x04, 0x1F, 0x04, 0x04, 0],
        ':' => [0, 0x0C, 0x0C, 0, 0x0C, 0x0C, 0],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '/' => [0, 0x01, 0x02, 0x04, 0x08, 0x10, 0],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '=' => [0, 0, 0x1F, 0, 0x1F, 0, 0],
        '_' => [0, 0, 0, 0, 0, 0, 0x1F],
        _ => [0x0E, 0x11, 0x01, 0x02, 0x04, 0, 0x04],
    }
}

/// `s` in the 5 × 7 pixel font of [`glyph`], each font pixel `scale` × `scale`, one column
/// between letters, in `colour` on white.
pub fn text(s: &str, scale: usize, colour: [u8; 4]) -> Image {
    let scale = scale.max(1);
    let n = s.chars().count();
    let mut img = Image::filled(
        (6 * n).saturating_sub(1).max(1) * scale,
        7 * scale,
        [255; 4],
    );
    for (i, c) in s.chars().enumerate() {
        for (row, bits) in glyph(c).iter().enumerate() {
            for col in 0..5 {
                if bits >> (4 - col) & 1 == 1 {
                    for dy in 0..scale {
                        for dx in 0..scale {
                            img.set((6 * i + col) * scale + dx, row * scale + dy, colour);
                        }
                    }
                }
            }
        }
    }
    img
}

/// One curve of a [`chart`]: a value per iteration, drawn at height `value × scale` (0 at the
/// bottom axis, 1 at the top; clamped).
#[derive(Clone, Copy, Debug)]
pub struct Series<'a> {
    /// The values, one per iteration.
    pub values: &'a [f64],
    /// What maps a value onto [0, 1].
    pub scale: f64,
    /// The curve's colour.
    pub rgb: [u8; 3],
}

impl Image {
    /// A two-pixel line from (x0, y0) to (x1, y1) (Bresenham), clipped to the image.
    fn line(&mut self, (x0, y0): (i64, i64), (x1, y1): (i64, i64), rgb: [u8; 3]) {
        let (dx, dy) = ((x1 - x0).abs(), -(y1 - y0).abs());
        let (sx, sy) = (if x0 < x1 { 1 } else { -1 }, if y0 < y1 { 1 } else { -1 });
        let (mut x, mut y, mut err) = (x0, y0, dx + dy);
        loop {
            for (ox, oy) in [(0, 0), (1, 0), (0, 1)] {
                let (px, py) = (x + ox, y + oy);
                if px >= 0 && py >= 0 && (px as usize) < self.width && (py as usize) < self.height {
                    self.set(px as usize, py as usize, [rgb[0], rgb[1], rgb[2], 255]);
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
}

/// An optimisation's `history.png` (the papers' convergence plots): 640 × 400 pixels, a
/// light grid of tenths, axes, horizontal reference `lines` (height in [0, 1], colour) and
/// the `series` over their iterations (a single value as a flat line). No text: the numbers
/// are in `history.csv` beside it.
pub fn chart(series: &[Series], lines: &[(f64, [u8; 3])]) -> Image {
    const M: i64 = 30;
    let mut img = Image::filled(640, 400, [255; 4]);
    let (x0, x1, y0, y1) = (M, img.width as i64 - M, img.height as i64 - M, M);
    for k in 0..=10 {
        let y = y0 + (y1 - y0) * k / 10;
        img.line((x0, y), (x1, y), [228; 3]);
    }
    let n = series
        .iter()
        .map(|s| s.values.len())
        .max()
        .unwrap_or(0)
        .max(2)
        - 1;
    let at = |i: usize, v: f64| {
        (
            x0 + ((x1 - x0) as f64 * i as f64 / n as f64).round() as i64,
            y0 + ((y1 - y0) as f64 * v.clamp(0.0, 1.0)).round() as i64,
        )
    };
    for &(h, rgb) in lines {
        let y = at(0, h).1;
        img.line((x0, y), (x1, y), rgb);
    }
    img.line((x0, y0), (x1, y0), [0; 3]);
    img.line((x0, y0), (x0, y1), [0; 3]);
    for s in series {
        let v = s.values;
        if v.len() == 1 {
            let y = at(0, v[0] * s.scale).1;
            img.line((x0, y), (x1, y), s.rgb);
        }
        for i in 1..v.len() {
            img.line(at(i - 1, v[i - 1] * s.scale), at(i, v[i] * s.scale), s.rgb);
        }
    }
    img
}

/// The scale that maps the largest of `values` (and of `at_least`) to 1; 0 when all are 0.
pub fn fit_scale(values: &[f64], at_least: f64) -> f64 {
    let m = values.iter().copied().fold(at_least, f64::max);
    if m > 0.0 { 1.0 / m } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The font draws a glyph's pixels where its rows say, scaled: "1" at 2× has the foot of
    /// its stem (row 6, columns 1–3) dark and its top left corner white.
    #[test]
    fn text_draws_the_glyphs_rows() {
        let t = text("1-", 2, [0, 0, 0, 255]);
        assert_eq!((t.width, t.height), (22, 14));
        for col in 1..=3 {
            assert_eq!(t.pixel(2 * col, 12), [0, 0, 0, 255], "column {col}");
        }
        assert_eq!(t.pixel(0, 0), [255; 4]);
        // The dash's row 3 runs across the second glyph (6 columns on).
        assert_eq!(t.pixel(2 * 6, 6), [0, 0, 0, 255]);
        assert_eq!(t.pixel(2 * 6, 4), [255; 4]);
        assert_eq!(
            text("a", 1, [0; 4]),
            text("A", 1, [0; 4]),
            "lower case as capitals"
        );
        assert_ne!(
            text("m", 1, [0; 4]),
            text("M", 1, [0; 4]),
            "but millimetres"
        );
    }

    /// The colour bar writes its five numbers in black to the right of the bar: the top's
    /// label is the range's top ("1.25 mm") and differs from the bottom's ("0.00 mm").
    #[test]
    fn the_colour_bar_is_numbered() {
        let bar = colour_bar(400, [0.0, 1.25], "mm");
        let label = |k: usize| {
            let t = text(
                &format!("{} mm", number(1.25 * (1.0 - k as f64 / 4.0), 1.25)),
                2,
                [0; 4],
            );
            t.width
        };
        assert_eq!(number(1.25, 1.25), "1.25");
        assert_eq!(number(0.0512, 0.0512), "0.0512");
        assert_eq!(number(1040.0, 1040.0), "1040");
        assert!(bar.width >= 30 + label(0), "{} px", bar.width);
        let dark = |y0: usize, y1: usize| {
            (y0..y1)
                .flat_map(|y| (30..bar.width).map(move |x| (x, y)))
                .filter(|&(x, y)| bar.pixel(x, y)[0] < 128)
                .count()
        };
        // Labels at the top (y ≈ 20) and the bottom (y ≈ 380), none halfway between ticks.
        assert!(dark(10, 30) > 20 && dark(370, 390) > 20);
        assert_eq!(dark(60, 90), 0);
        // The bar itself runs blue (bottom) to red (top).
        let (top, bottom) = (bar.pixel(10, 25), bar.pixel(10, 375));
        assert!(
            top[0] > top[2] && bottom[2] > bottom[0],
            "{top:?} {bottom:?}"
        );
    }

    /// A title band sits above the picture, the picture below it unchanged.
    #[test]
    fn a_titled_image_keeps_the_picture_under_its_title() {
        let img = Image::filled(200, 100, [10, 20, 30, 255]);
        let t = img.titled("FRAME SOLID");
        assert_eq!((t.width, t.height), (200, 100 + 14 + 12));
        assert_eq!(t.pixel(0, 14 + 12), [10, 20, 30, 255]);
        assert!(
            (0..26).any(|y| (0..200).any(|x| t.pixel(x, y)[0] == 0)),
            "no title drawn"
        );
    }

    /// Turbo runs from blue through green to red.
    #[test]
    fn turbo_runs_cool_to_warm() {
        let [r0, _, b0] = turbo(0.1);
        let [r1, _, b1] = turbo(0.9);
        assert!(
            b0 > 2 * r0 && r1 > 2 * b1,
            "{:?} {:?}",
            turbo(0.1),
            turbo(0.9)
        );
        let [r, g, b] = turbo(0.5);
        assert!(g > r && g > b, "{:?}", turbo(0.5));
    }

    /// A cube seen from the front covers the middle of the image with its front face, coloured
    /// by the value at its vertices; the corners stay background.
    #[test]
    fn a_cube_seen_from_the_front_fills_the_middle_with_its_colour() {
        let m = Mesh::cube(2.0);
        let hot = vec![1.0; m.positions.len()];
        let img = colour_map(&m, &hot, [0.0, 1.0], View::FRONT, 64);
        assert_eq!(img.pixel(0, 0), [255; 4]);
        let [r, g, b, a] = img.pixel(32, 32);
        let want = turbo(1.0);
        // Front face: normal ∥ look, full shade.
        assert_eq!([r, g, b, a], [want[0], want[1], want[2], 255]);
        let cold = vec![0.0; m.positions.len()];
        let img = colour_map(&m, &cold, [0.0, 1.0], View::FRONT, 64);
        let want = turbo(0.0);
        assert_eq!(img.pixel(32, 32), [want[0], want[1], want[2], 255]);
        assert_eq!(img.png()[1..4], *b"PNG");
    }

    /// A horizontal segment coloured cold to hot runs left to right across the middle row,
    /// full colour on its axis, and leaves the rows far from it white.
    #[test]
    fn a_segment_is_drawn_along_its_length_with_its_end_values() {
        let s = [[Vec3::new(0.0, 0.0, 0.0), Vec3::new(10.0, 0.0, 0.0)]];
        let img = colour_segments(&s, &[[0.1, 0.9]], [0.0, 1.0], View::FRONT, 100, 6.0);
        let (left, right) = (img.pixel(5, 50), img.pixel(94, 50));
        // Turbo's blue end on the left, its red end on the right.
        assert!(
            left[2] > 2 * left[0] && right[0] > 2 * right[2],
            "{left:?} {right:?}"
        );
        assert_eq!(img.pixel(50, 10), [255; 4]);
        assert_eq!(img.pixel(50, 90), [255; 4]);
    }

    /// A chart draws each curve and reference line in its colour, a flat line for one value.
    #[test]
    fn a_chart_draws_its_curves_and_lines() {
        let (a, b, red) = ([30, 80, 200], [110, 110, 110], [210, 40, 40]);
        let img = chart(
            &[
                Series {
                    values: &[10.0, 8.0, 7.0],
                    scale: fit_scale(&[10.0, 8.0, 7.0], 0.0),
                    rgb: a,
                },
                Series {
                    values: &[0.5],
                    scale: 1.0,
                    rgb: b,
                },
            ],
            &[(0.25, red)],
        );
        assert_eq!((img.width, img.height), (640, 400));
        let count = |c: [u8; 3]| {
            (0..img.height)
                .flat_map(|y| (0..img.width).map(move |x| (x, y)))
                .filter(|&(x, y)| img.pixel(x, y)[..3] == c)
                .count()
        };
        for c in [a, b, red] {
            assert!(count(c) > 500, "{c:?}: {}", count(c));
        }
    }
}
