//! Prusa SL1/SL1S archives: a zip of `config.ini` (what the printer reads), `prusaslicer.ini`
//! (the printer profile UVtools and PrusaSlicer read back), one PNG per layer named
//! `<job>%05d.png` on the display's native grid, and two thumbnails. Entries carry a fixed
//! timestamp, so the archive is byte-deterministic. Slices are streamed into the zip as
//! they come (constant memory); the file appears only when complete.

use crate::{Manifest, SliceError};
use geom::mesh::Aabb;
use geom::raster::{LayerPlan, PixelGrid};
use std::io::Write;
use std::path::{Path, PathBuf};

/// The display: 1440 × 2560 pixels of 0.046875 mm (67.5 × 120 mm), portrait.
pub const PIXELS: [usize; 2] = [1440, 2560];
pub const PITCH: f64 = 0.046875;

/// The printer's build volume, mm (the display, and the given height).
pub fn bed(height: f64) -> [f64; 3] {
    [PIXELS[0] as f64 * PITCH, PIXELS[1] as f64 * PITCH, height]
}

/// The display's pixel grid with the part centred on it.
pub fn grid(b: Aabb, supersample: usize) -> PixelGrid {
    let c = b.center().as_dvec3();
    let half = geom::glam::DVec2::new(PIXELS[0] as f64, PIXELS[1] as f64) * (0.5 * PITCH);
    PixelGrid {
        origin: geom::glam::DVec2::new(c.x, c.y) - half,
        pixel: PITCH,
        width: PIXELS[0],
        height: PIXELS[1],
        supersample: supersample.max(1),
    }
}

pub struct Writer {
    zip: Option<zip::ZipWriter<std::io::BufWriter<std::fs::File>>>,
    tmp: PathBuf,
    path: PathBuf,
    job: String,
    layer_height: f64,
    count: usize,
    /// The part seen from above: the most any slice exposes at each pixel (for thumbnails).
    shadow: Vec<u8>,
    done: bool,
}

fn options() -> zip::write::SimpleFileOptions {
    zip::write::SimpleFileOptions::default()
        .compression_method(zip::CompressionMethod::Deflated)
        .last_modified_time(zip::DateTime::default())
}

impl Writer {
    pub fn new(path: &Path, job: &str, plan: &LayerPlan) -> Result<Writer, SliceError> {
        let tmp = path.with_extension("sl1.partial");
        let err = |e: std::io::Error| SliceError::Output {
            path: tmp.clone(),
            reason: e.to_string(),
        };
        let file = std::fs::File::create(&tmp).map_err(err)?;
        Ok(Writer {
            zip: Some(zip::ZipWriter::new(std::io::BufWriter::new(file))),
            tmp: tmp.clone(),
            path: path.to_path_buf(),
            job: {
                let j: String = job
                    .chars()
                    .filter(|c| c.is_ascii_alphanumeric() || *c == '_' || *c == '-')
                    .collect();
                if j.is_empty() { "model".into() } else { j }
            },
            layer_height: plan.layer_height,
            count: plan.count,
            shadow: vec![0; PIXELS[0] * PIXELS[1]],
            done: false,
        })
    }

    fn err(&self, e: impl std::fmt::Display) -> SliceError {
        SliceError::Output {
            path: self.tmp.clone(),
            reason: e.to_string(),
        }
    }

    fn entry(&mut self, name: &str, bytes: &[u8]) -> Result<(), SliceError> {
        let zip = self.zip.as_mut().expect("an open archive");
        let r = zip.start_file(name, options()).map_err(|e| e.to_string());
        let r = r.and_then(|_| zip.write_all(bytes).map_err(|e| e.to_string()));
        r.map_err(|e| self.err(e))
    }

    /// Layer i's PNG (already encoded on the display grid) and its grey image for the shadow.
    pub fn slice(&mut self, i: usize, png: &[u8], grey: &[u8]) -> Result<(), SliceError> {
        for (s, &g) in self.shadow.iter_mut().zip(grey) {
            *s = (*s).max(g);
        }
        let name = format!("{}{i:05}.png", self.job);
        self.entry(&name, png)
    }

    /// Writes the ini files and thumbnails and closes the zip, still under its temporary
    /// name; [`Writer::place`] then moves it into place.
    pub fn finish(&mut self, grid: &PixelGrid, m: &Manifest) -> Result<(), SliceError> {
        let used_ml = m.sliced_volume_mm3 / 1000.0;
        // Seconds per layer as PrusaSlicer estimates them for the SL1 (tilt ≈ 11 s + exposure).
        let (exp, exp_first, fade) = (6.0, 30.0, 10usize);
        let print_time = self.count as f64 * (11.0 + exp);
        let config = [
            ("action", "print".to_string()),
            ("expTime", format!("{exp:.1}")),
            ("expTimeFirst", format!("{exp_first:.1}")),
            ("fileCreationTimestamp", "1980-01-01 at 00:00:00 UTC".into()),
            ("jobDir", self.job.clone()),
            ("layerHeight", format!("{}", self.layer_height)),
            ("materialName", "Trabecula generic resin".into()),
            ("numFade", fade.min(self.count).to_string()),
            ("numFast", self.count.to_string()),
            ("numSlow", "0".into()),
            ("printProfile", "Trabecula".into()),
            ("printTime", format!("{print_time:.0}")),
            ("printerModel", "SL1".into()),
            ("printerProfile", "Original Prusa SL1".into()),
            ("printerVariant", "default".into()),
            (
                "prusaSlicerVersion",
                format!("Trabecula {}", env!("CARGO_PKG_VERSION")),
            ),
            ("usedMaterial", format!("{used_ml:.6}")),
        ];
        let slicer = [
            ("display_height", format!("{}", PIXELS[0] as f64 * PITCH)),
            ("display_mirror_x", "1".into()),
            ("display_mirror_y", "0".into()),
            ("display_orientation", "portrait".into()),
            ("display_pixels_x", PIXELS[1].to_string()),
            ("display_pixels_y", PIXELS[0].to_string()),
            ("display_width", format!("{}", PIXELS[1] as f64 * PITCH)),
            ("exposure_time", format!("{exp}")),
            ("initial_exposure_time", format!("{exp_first}")),
            ("layer_height", format!("{}", self.layer_height)),
            ("printer_model", "SL1".into()),
            ("printer_technology", "SLA".into()),
            ("printer_variant", "default".into()),
            ("faded_layers", fade.to_string()),
        ];
        let ini = |kv: &[(&str, String)]| {
            kv.iter()
                .map(|(k, v)| format!("{k} = {v}\n"))
                .collect::<String>()
        };
        self.entry("config.ini", ini(&config).as_bytes())?;
        self.entry("prusaslicer.ini", ini(&slicer).as_bytes())?;
        for (w, h) in [(400, 400), (800, 480)] {
            let png = self.thumbnail(grid, w, h);
            self.entry(&format!("thumbnail/thumbnail{w}x{h}.png"), &png)?;
        }
        let zip = self.zip.take().expect("an open archive");
        let mut file = zip.finish().map_err(|e| self.err(e))?;
        file.flush().map_err(|e| self.err(e))
    }

    /// Renames the finished archive to its own name.
    pub fn place(mut self) -> Result<(), SliceError> {
        std::fs::rename(&self.tmp, &self.path).map_err(|e| self.err(e))?;
        self.done = true;
        Ok(())
    }

    /// The part's shadow fitted into w × h, RGBA, orange on dark grey.
    fn thumbnail(&self, grid: &PixelGrid, w: usize, h: usize) -> Vec<u8> {
        let scale = (grid.width as f64 / w as f64).max(grid.height as f64 / h as f64);
        let mut rgba = vec![0u8; w * h * 4];
        for y in 0..h {
            for x in 0..w {
                let (sx, sy) = (
                    ((x as f64 + 0.5) * scale - 0.5 * (w as f64 * scale - grid.width as f64))
                        as isize,
                    ((y as f64 + 0.5) * scale - 0.5 * (h as f64 * scale - grid.height as f64))
                        as isize,
                );
                let g = if sx >= 0
                    && sy >= 0
                    && (sx as usize) < grid.width
                    && (sy as usize) < grid.height
                {
                    self.shadow[sy as usize * grid.width + sx as usize] as u32
                } else {
                    0
                };
                let px = &mut rgba[(y * w + x) * 4..][..4];
                let mix = |a: u32, b: u32| ((a * (255 - g) + b * g) / 255) as u8;
                px.copy_from_slice(&[mix(40, 250), mix(40, 120), mix(40, 30), 255]);
            }
        }
        let mut out = Vec::new();
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new(&mut out)
            .write_image(&rgba, w as u32, h as u32, image::ExtendedColorType::Rgba8)
            .expect("in-memory PNG encoding");
        out
    }
}

impl Drop for Writer {
    fn drop(&mut self) {
        if !self.done {
            // Nothing half-written is left behind (the zip closed first, for Windows).
            drop(self.zip.take());
            let _ = std::fs::remove_file(&self.tmp);
        }
    }
}
