//! Camera frames on disk: `cameras.json` (each camera's intrinsics, optical-frame pose and the
//! names of its images) and the RGB / 16-bit-millimetre depth PNGs that `render` writes and
//! `decide` reads — the format a real cell's cameras are brought in by.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};

use super::camera::{Camera, Intrinsics};
use super::raster::RgbdImage;
use crate::error::{Error, Result};

/// The image files of one camera, relative to `cameras.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FrameFiles {
    pub rgb: String,
    pub depth: String,
}

/// A camera's optical frame (x right, y down, z forward) → world.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PoseFile {
    #[serde(default)]
    pub frame: String,
    pub position: [f64; 3],
    pub rotation_xyzw: [f64; 4],
}

/// One camera of `cameras.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraFile {
    pub files: FrameFiles,
    pub width: usize,
    pub height: usize,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub near_m: f64,
    pub far_m: f64,
    /// What the depth image holds (always 16-bit millimetres of camera-frame z, 0 = none).
    #[serde(default)]
    pub depth: String,
    pub pose: PoseFile,
}

/// The files camera `i` of a `render` is written to.
pub fn frame_files(i: usize) -> FrameFiles {
    let sfx = if i == 0 {
        String::new()
    } else {
        format!("_{i}")
    };
    FrameFiles {
        rgb: format!("rgb{sfx}.png"),
        depth: format!("depth{sfx}.png"),
    }
}

/// `cams` as `cameras.json` entries.
pub fn describe(cams: &[Camera]) -> Vec<CameraFile> {
    cams.iter()
        .enumerate()
        .map(|(i, c)| {
            let (t, q) = (c.pose.translation.vector, c.pose.rotation.quaternion());
            let k = &c.intrinsics;
            CameraFile {
                files: frame_files(i),
                width: k.width,
                height: k.height,
                fx: k.fx,
                fy: k.fy,
                cx: k.cx,
                cy: k.cy,
                near_m: k.near,
                far_m: k.far,
                depth: "camera-frame z, 16-bit millimetres, 0 = no return".into(),
                pose: PoseFile {
                    frame: "optical (x right, y down, z forward) to world".into(),
                    position: [t.x, t.y, t.z],
                    rotation_xyzw: [q.i, q.j, q.k, q.w],
                },
            }
        })
        .collect()
}

/// Writes `cameras.json`.
pub fn write_cameras(path: &Path, cams: &[Camera]) -> Result<()> {
    let text = serde_json::to_string_pretty(&describe(cams))
        .map_err(|e| Error::invalid("cameras.json", e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
}

/// Reads `cameras.json`: the cameras and each one's image files (resolved against the file's
/// directory). A malformed file is named with its line; a bad pose or intrinsics with the
/// camera's index.
pub fn read_cameras(path: &Path) -> Result<Vec<(Camera, PathBuf, PathBuf)>> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    let entries: Vec<CameraFile> = serde_json::from_str(&text).map_err(|e| Error::SceneFile {
        path: path.into(),
        line: e.line(),
        reason: e.to_string(),
    })?;
    if entries.is_empty() {
        return Err(Error::invalid(
            path.display().to_string(),
            "no cameras listed",
        ));
    }
    let dir = path.parent().unwrap_or(Path::new("."));
    entries
        .into_iter()
        .enumerate()
        .map(|(i, e)| {
            let at = |what: &str| format!("{} camera {i}: {what}", path.display());
            let k = Intrinsics {
                width: e.width,
                height: e.height,
                fx: e.fx,
                fy: e.fy,
                cx: e.cx,
                cy: e.cy,
                near: e.near_m,
                far: e.far_m,
            };
            k.validate()
                .map_err(|err| Error::invalid(at("intrinsics"), err.to_string()))?;
            let [x, y, z, w] = e.pose.rotation_xyzw;
            let norm = (x * x + y * y + z * z + w * w).sqrt();
            if !(norm.is_finite() && (norm - 1.0).abs() < 1e-3)
                || e.pose.position.iter().any(|v| !v.is_finite())
            {
                return Err(Error::invalid(
                    at("pose"),
                    "position must be finite and rotation_xyzw a unit quaternion",
                ));
            }
            let pose = Isometry3::from_parts(
                Translation3::from(e.pose.position),
                UnitQuaternion::from_quaternion(Quaternion::new(w, x, y, z)),
            );
            Ok((
                Camera {
                    intrinsics: k,
                    pose,
                    noise: None,
                },
                dir.join(&e.files.rgb),
                dir.join(&e.files.depth),
            ))
        })
        .collect()
}

fn open(path: &Path) -> Result<image::DynamicImage> {
    image::open(path).map_err(|e| Error::Io {
        path: path.into(),
        error: std::io::Error::other(e.to_string()),
    })
}

/// Reads one camera's frame: an 8-bit RGB PNG and a 16-bit depth PNG in millimetres, both of
/// the camera's size.
pub fn read_frame(cam: &Camera, rgb: &Path, depth: &Path) -> Result<RgbdImage> {
    let (w, h) = (cam.intrinsics.width, cam.intrinsics.height);
    let size_err = |p: &Path, iw: u32, ih: u32| {
        Error::invalid(
            p.display().to_string(),
            format!("{iw} × {ih} image for a {w} × {h} camera"),
        )
    };
    let c = open(rgb)?.to_rgb8();
    if (c.width() as usize, c.height() as usize) != (w, h) {
        return Err(size_err(rgb, c.width(), c.height()));
    }
    let d = match open(depth)? {
        image::DynamicImage::ImageLuma16(d) => d,
        other => {
            return Err(Error::invalid(
                depth.display().to_string(),
                format!(
                    "depth must be a 16-bit grayscale PNG (millimetres), got {:?}",
                    other.color()
                ),
            ))
        }
    };
    if (d.width() as usize, d.height() as usize) != (w, h) {
        return Err(size_err(depth, d.width(), d.height()));
    }
    Ok(RgbdImage {
        width: w,
        height: h,
        rgb: c.pixels().map(|p| p.0).collect(),
        depth: d.pixels().map(|p| p.0[0] as f32 / 1000.0).collect(),
    })
}
