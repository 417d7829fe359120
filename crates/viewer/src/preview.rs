//! The slice preview: the PNG the slicer wrote for a layer, read back as it is on disk
//! (the same bytes), decoded to the grey image the preview draws with nearest filtering (so
//! zooming shows the pixels), and the model's outline at that height in the image's pixels.

use std::path::{Path, PathBuf};

/// One layer as the slicer wrote it.
#[derive(Clone, Debug, PartialEq)]
pub struct SliceImage {
    /// Its file.
    pub path: PathBuf,
    /// The file's bytes, as written.
    pub png: Vec<u8>,
    /// Pixels across and down.
    pub size: [usize; 2],
    /// Grey per pixel, rows top (largest y) to bottom.
    pub grey: Vec<u8>,
}

/// Reads layer `index` of the stack in `dir` (`slice_%05d.png`).
pub fn load(dir: &Path, index: usize) -> Result<SliceImage, String> {
    let path = dir.join(format!("slice_{index:05}.png"));
    let png = std::fs::read(&path).map_err(|e| format!("{}: {e}", path.display()))?;
    let img = image::load_from_memory_with_format(&png, image::ImageFormat::Png)
        .map_err(|e| format!("{}: {e}", path.display()))?
        .into_luma8();
    let size = [img.width() as usize, img.height() as usize];
    Ok(SliceImage {
        path,
        png,
        size,
        grey: img.into_raw(),
    })
}

/// The layer whose height is nearest `z` (mm), for a stack starting at `z_min` (the first
/// layer's centre at z_min + ½·layer) with `count` layers.
pub fn layer_at(z: f64, z_min: f64, layer: f64, count: usize) -> usize {
    if count == 0 || layer.is_nan() || layer <= 0.0 {
        return 0;
    }
    (((z - z_min) / layer - 0.5).round().max(0.0) as usize).min(count - 1)
}

/// The model's section at `z` as segments in image pixels (x right, y down), for a stack of
/// `width`×`height` pixels of `pixel` mm whose lower-left corner is `origin` (mm).
pub fn outline(
    bvh: &geom::bvh::MeshBvh,
    z: f64,
    origin: [f64; 2],
    pixel: f64,
    height: usize,
) -> Vec<[[f32; 2]; 2]> {
    bvh.section(z)
        .segments
        .iter()
        .map(|s| {
            s.map(|p| {
                [
                    ((p.x - origin[0]) / pixel) as f32,
                    (height as f64 - (p.y - origin[1]) / pixel) as f32,
                ]
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn heights_pick_the_nearest_layer() {
        assert_eq!(layer_at(0.25, 0.0, 0.5, 10), 0);
        assert_eq!(layer_at(0.76, 0.0, 0.5, 10), 1);
        assert_eq!(layer_at(-3.0, 0.0, 0.5, 10), 0);
        assert_eq!(layer_at(99.0, 0.0, 0.5, 10), 9);
        assert_eq!(layer_at(1.0, 0.0, 0.0, 10), 0);
    }
}
