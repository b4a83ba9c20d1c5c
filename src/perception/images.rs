//! PNG export of what the robot sees: RGB, depth (16-bit millimetres), heightmaps, masks.

use image::{ImageBuffer, Luma, Rgb};
use std::path::Path;

use super::heightmap::Heightmap;
use super::raster::RgbdImage;
use crate::error::{Error, Result};

fn save<P: image::Pixel + image::PixelWithColorType>(
    img: ImageBuffer<P, Vec<P::Subpixel>>,
    path: &Path,
) -> Result<()>
where
    [P::Subpixel]: image::EncodableLayout,
{
    img.save(path).map_err(|e| Error::Io {
        path: path.into(),
        error: std::io::Error::other(e.to_string()),
    })
}

fn rgb_image(width: usize, height: usize, rgb: &[[u8; 3]]) -> ImageBuffer<Rgb<u8>, Vec<u8>> {
    ImageBuffer::from_raw(
        width as u32,
        height as u32,
        rgb.iter().flatten().copied().collect(),
    )
    .expect("size matches")
}

/// Rounds depth (m) to whole `unit`s in 16 bits, as a depth sensor reports it (0 or
/// non-finite: no return, 0; `unit` 0: unchanged). With 1 mm this is exactly what
/// [`write_depth`] stores and a reader's `value / 1000` gives back.
pub fn quantize_depth(depth: &mut [f32], unit: f64) {
    if unit <= 0.0 {
        return;
    }
    let scale = (1.0 / unit) as f32;
    for d in depth {
        *d = if d.is_finite() && *d > 0.0 {
            (*d * scale).round().min(65535.0) / scale
        } else {
            0.0
        };
    }
}

fn mm16(
    width: usize,
    height: usize,
    metres: impl Iterator<Item = f32>,
) -> ImageBuffer<Luma<u16>, Vec<u16>> {
    let data = metres
        .map(|m| {
            if m.is_finite() && m > 0.0 {
                (m * 1000.0).round().min(65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    ImageBuffer::from_raw(width as u32, height as u32, data).expect("size matches")
}

/// The colour image.
pub fn write_rgb(image: &RgbdImage, path: &Path) -> Result<()> {
    save(rgb_image(image.width, image.height, &image.rgb), path)
}

/// The depth image as 16-bit millimetres (0 = no return).
pub fn write_depth(image: &RgbdImage, path: &Path) -> Result<()> {
    save(
        mm16(image.width, image.height, image.depth.iter().copied()),
        path,
    )
}

/// The colour heightmap.
pub fn write_heightmap_color(h: &Heightmap, path: &Path) -> Result<()> {
    save(rgb_image(h.cols, h.rows, &h.colors), path)
}

/// The depth heightmap as 16-bit millimetres above the workspace floor (0 = empty or floor).
pub fn write_heightmap_depth(h: &Heightmap, path: &Path) -> Result<()> {
    save(mm16(h.cols, h.rows, h.heights.iter().copied()), path)
}

/// A binary mask (0/255) as an 8-bit image.
pub fn write_mask(mask: &[u8], width: usize, height: usize, path: &Path) -> Result<()> {
    if mask.len() != width * height {
        return Err(Error::invalid(
            "mask",
            format!("{} values for {width} × {height}", mask.len()),
        ));
    }
    save(
        ImageBuffer::<Luma<u8>, Vec<u8>>::from_raw(width as u32, height as u32, mask.to_vec())
            .expect("size"),
        path,
    )
}
