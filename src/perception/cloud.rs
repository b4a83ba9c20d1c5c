//! Point clouds: back-projection of RGB-D images to world-frame clouds (organised, with
//! colour), table removal and workspace crop in Rust; voxel grid, statistical outlier removal
//! and normals (radius or integral-image) through PCL; fusion; PCD import and export.

use std::path::Path;

use super::camera::Camera;
use super::raster::RgbdImage;
use crate::config::Workspace;
use crate::error::{Error, Result};
use crate::ffi::pcl as ffi;

/// A point cloud, world frame, m. When `organised` is `Some((width, height))` the points are
/// one per image pixel, row-major, with NaN where the camera saw nothing.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cloud {
    /// Points (NaN for missing points of an organised cloud).
    pub points: Vec<[f32; 3]>,
    /// RGB per point; empty when the cloud has no colour.
    pub colors: Vec<[u8; 3]>,
    /// Image size of an organised cloud.
    pub organised: Option<(usize, usize)>,
}

/// Unit normals (oriented toward a viewpoint) and surface curvature per point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Normals {
    /// Unit normals; NaN where a point had too few neighbours.
    pub normals: Vec<[f32; 3]>,
    /// PCL's surface variation λ₀ / (λ₀ + λ₁ + λ₂).
    pub curvature: Vec<f32>,
}

fn is_valid(p: &[f32; 3]) -> bool {
    p[0].is_finite() && p[1].is_finite() && p[2].is_finite()
}

/// Whether `p` lies inside the workspace box (a NaN coordinate does not).
pub(crate) fn in_workspace(ws: &Workspace, p: &[f32; 3]) -> bool {
    let (x, y, z) = (p[0] as f64, p[1] as f64, p[2] as f64);
    x >= ws.x[0] && x <= ws.x[1] && y >= ws.y[0] && y <= ws.y[1] && z >= ws.z[0] && z <= ws.z[1]
}

impl Cloud {
    /// An unorganised cloud of points without colour.
    pub fn from_points(points: Vec<[f32; 3]>) -> Self {
        Self {
            points,
            colors: Vec::new(),
            organised: None,
        }
    }

    /// Back-projects an RGB-D image to an organised world-frame cloud (NaN where depth is 0).
    pub fn from_rgbd(camera: &Camera, image: &RgbdImage) -> Cloud {
        let mut points = Vec::with_capacity(image.depth.len());
        for v in 0..image.height {
            for u in 0..image.width {
                let d = image.depth[v * image.width + u];
                points.push(if d > 0.0 {
                    camera
                        .back_project(u as f64 + 0.5, v as f64 + 0.5, d as f64)
                        .map(|c| c as f32)
                } else {
                    [f32::NAN; 3]
                });
            }
        }
        Cloud {
            points,
            colors: image.rgb.clone(),
            organised: Some((image.width, image.height)),
        }
    }

    /// Number of points (for an organised cloud: valid points).
    pub fn len(&self) -> usize {
        self.points.iter().filter(|p| is_valid(p)).count()
    }

    /// Whether there is no valid point.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The valid points for which `keep` holds, unorganised.
    pub fn filter(&self, keep: impl Fn(&[f32; 3]) -> bool) -> Cloud {
        let mut out = Cloud::default();
        for (i, p) in self.points.iter().enumerate() {
            if is_valid(p) && keep(p) {
                out.points.push(*p);
                if !self.colors.is_empty() {
                    out.colors.push(self.colors[i]);
                }
            }
        }
        out
    }

    /// Drops the table: points less than `clearance` (m) above z = 0.
    pub fn remove_table(&self, clearance: f32) -> Cloud {
        self.filter(|p| p[2] > clearance)
    }

    /// Keeps points inside the workspace box.
    pub fn crop(&self, ws: &Workspace) -> Cloud {
        self.filter(|p| in_workspace(ws, p))
    }

    /// The points inside the workspace box and more than `clearance` (m) above the table:
    /// `crop(ws).remove_table(clearance)` in one pass.
    pub fn workspace_part(&self, ws: &Workspace, clearance: f32) -> Cloud {
        self.filter(|p| p[2] > clearance && in_workspace(ws, p))
    }

    /// Concatenates several world-frame clouds (e.g. from several cameras), unorganised.
    pub fn fuse(clouds: &[&Cloud]) -> Cloud {
        let coloured = clouds.iter().all(|c| !c.colors.is_empty() || c.is_empty());
        let mut out = Cloud::default();
        for c in clouds {
            let part = c.filter(|_| true);
            out.points.extend(part.points);
            if coloured {
                out.colors.extend(part.colors);
            }
        }
        if !coloured {
            out.colors.clear();
        }
        out
    }

    fn dense_flat(&self) -> Vec<f32> {
        self.points
            .iter()
            .filter(|p| is_valid(p))
            .flatten()
            .copied()
            .collect()
    }

    fn from_flat(flat: &[f32]) -> Cloud {
        Cloud::from_points(flat.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect())
    }

    /// PCL voxel-grid downsampling: one centroid per occupied cube of side `leaf` (m).
    /// The result is unorganised and without colour.
    pub fn voxel_filter(&self, leaf: f32) -> Result<Cloud> {
        let flat = self.dense_flat();
        if flat.is_empty() && leaf > 0.0 {
            return Ok(Cloud::default());
        }
        Ok(Self::from_flat(
            &ffi::voxel_filter(&flat, leaf).map_err(Error::pcl)?,
        ))
    }

    /// PCL statistical outlier removal over `k` neighbours and `std_mul` deviations.
    pub fn remove_outliers(&self, k: usize, std_mul: f32) -> Result<Cloud> {
        let flat = self.dense_flat();
        if flat.is_empty() && k > 0 {
            return Ok(Cloud::default());
        }
        Ok(Self::from_flat(
            &ffi::statistical_outlier_removal(&flat, k as i32, std_mul).map_err(Error::pcl)?,
        ))
    }

    /// PCL radius normals (NormalEstimation's computation) of the valid points, flipped
    /// toward `viewpoint`, on `threads` rayon threads over disjoint ranges (the result does not
    /// depend on the split). An empty cloud gives empty normals.
    pub fn normals(&self, radius: f32, viewpoint: [f32; 3], threads: usize) -> Result<Normals> {
        use rayon::prelude::*;
        /// Points per task: a few per thread, so that dense regions even out.
        const CHUNK: usize = 512;
        let flat = self.dense_flat();
        if flat.is_empty() && radius > 0.0 {
            return Ok(Normals::default());
        }
        let est = ffi::normal_estimator(&flat, radius, viewpoint).map_err(Error::pcl)?;
        let est: &ffi::NormalEstimator = &est;
        let n = flat.len() / 3;
        let ranges: Vec<(usize, usize)> = (0..n)
            .step_by(CHUNK)
            .map(|s| (s, (s + CHUNK).min(n)))
            .collect();
        let one =
            |&(s, e): &(usize, usize)| ffi::estimate_normals_range(est, s, e).map_err(Error::pcl);
        let parts: Vec<Vec<f32>> = if threads > 1 {
            rayon::ThreadPoolBuilder::new()
                .num_threads(threads)
                .build()
                .map_err(|e| Error::invalid("threads", e.to_string()))?
                .install(|| ranges.par_iter().map(one).collect::<Result<_>>())?
        } else {
            ranges.iter().map(one).collect::<Result<_>>()?
        };
        Ok(split_normals(&parts.concat()))
    }

    /// PCL integral-image normals of an organised cloud (one per pixel, NaN where undefined),
    /// flipped toward `viewpoint`. `max_depth_change` and `smoothing` as PCL's parameters.
    pub fn integral_normals(
        &self,
        viewpoint: [f32; 3],
        max_depth_change: f32,
        smoothing: f32,
    ) -> Result<Normals> {
        let (w, h) = self.organised.ok_or_else(|| {
            Error::invalid("cloud", "integral-image normals need an organised cloud")
        })?;
        let flat: Vec<f32> = self.points.iter().flatten().copied().collect();
        let out = ffi::integral_image_normals(
            &flat,
            w as i32,
            h as i32,
            viewpoint,
            max_depth_change,
            smoothing,
        )
        .map_err(Error::pcl)?;
        Ok(split_normals(&out))
    }

    /// Writes the valid points (and colours) as a binary PCD file.
    pub fn write_pcd(&self, path: &Path) -> Result<()> {
        self.write_pcd_seen_from(path, None)
    }

    /// As [`Cloud::write_pcd`], with the pose of the camera that saw it as the PCD's VIEWPOINT
    /// (so that `grasps --cloud` can orient normals toward it).
    pub fn write_pcd_seen_from(
        &self,
        path: &Path,
        camera: Option<&nalgebra::Isometry3<f64>>,
    ) -> Result<()> {
        self.write_pcd_full(path, camera, None)
    }

    /// Writes the cloud with a normal and curvature per point (PCL's PointNormal fields
    /// normal_x/y/z and curvature; `read_pcd_point_normals` reads them back). The points must be dense (no NaN), one normal each.
    pub fn write_pcd_with_normals(&self, path: &Path, normals: &Normals) -> Result<()> {
        if normals.normals.len() != self.points.len()
            || normals.curvature.len() != self.points.len()
            || self.points.iter().any(|p| !is_valid(p))
        {
            return Err(Error::Pcd {
                path: path.into(),
                reason: format!(
                    "{} normals for {} points (dense clouds only)",
                    normals.normals.len(),
                    self.points.len()
                ),
            });
        }
        self.write_pcd_full(path, None, Some(normals))
    }

    fn write_pcd_full(
        &self,
        path: &Path,
        camera: Option<&nalgebra::Isometry3<f64>>,
        normals: Option<&Normals>,
    ) -> Result<()> {
        use pcd_rs::{DataKind, DynRecord, DynWriter, Field, Schema, ValueKind, WriterInit};
        let dense = if normals.is_some() {
            self.clone()
        } else {
            self.filter(|_| true)
        };
        let coloured = !dense.colors.is_empty();
        let mut schema = vec![
            ("x", ValueKind::F32, 1),
            ("y", ValueKind::F32, 1),
            ("z", ValueKind::F32, 1),
        ];
        if coloured {
            schema.push(("rgb", ValueKind::U32, 1));
        }
        if normals.is_some() {
            schema.extend([
                ("normal_x", ValueKind::F32, 1),
                ("normal_y", ValueKind::F32, 1),
                ("normal_z", ValueKind::F32, 1),
                ("curvature", ValueKind::F32, 1),
            ]);
        }
        let err = |e: pcd_rs::Error| Error::Pcd {
            path: path.into(),
            reason: format!("writing PCD: {e}"),
        };
        let mut writer: DynWriter<_> = WriterInit {
            width: dense.points.len() as u64,
            height: 1,
            viewpoint: camera.map_or_else(Default::default, |c| {
                let (t, q) = (c.translation.vector, c.rotation.quaternion());
                pcd_rs::ViewPoint {
                    tx: t.x,
                    ty: t.y,
                    tz: t.z,
                    qw: q.w,
                    qx: q.i,
                    qy: q.j,
                    qz: q.k,
                }
            }),
            data_kind: DataKind::Binary,
            schema: Some(Schema::from_iter(schema)),
        }
        .create(path)
        .map_err(err)?;
        for (i, p) in dense.points.iter().enumerate() {
            let mut fields = vec![
                Field::F32(vec![p[0]]),
                Field::F32(vec![p[1]]),
                Field::F32(vec![p[2]]),
            ];
            if coloured {
                let c = dense.colors[i];
                fields.push(Field::U32(vec![
                    (c[0] as u32) << 16 | (c[1] as u32) << 8 | c[2] as u32,
                ]));
            }
            if let Some(n) = normals {
                fields.extend(n.normals[i].iter().map(|v| Field::F32(vec![*v])));
                fields.push(Field::F32(vec![n.curvature[i]]));
            }
            writer.push(&DynRecord(fields)).map_err(err)?;
        }
        writer.finish().map_err(err)
    }

    /// The position of a PCD file's VIEWPOINT, when it is not the default (the origin).
    pub fn pcd_viewpoint(path: &Path) -> Result<Option<[f64; 3]>> {
        let reader = pcd_rs::DynReader::open(path).map_err(|e| Error::Pcd {
            path: path.into(),
            reason: format!("reading PCD: {e}"),
        })?;
        let v = &reader.meta().viewpoint;
        let p = [v.tx, v.ty, v.tz];
        Ok((p.iter().any(|c| *c != 0.0) && p.iter().all(|c| c.is_finite())).then_some(p))
    }

    /// Reads a PCD file with x, y, z (F32 or F64) and optional rgb/rgba fields.
    pub fn read_pcd(path: &Path) -> Result<Cloud> {
        Ok(Self::read_pcd_with_normals(path)?.0)
    }

    /// As [`Cloud::read_pcd`], also returning the normal_x/y/z fields when the file has them.
    pub fn read_pcd_with_normals(path: &Path) -> Result<(Cloud, Option<Vec<[f32; 3]>>)> {
        let (c, n) = Self::read_pcd_point_normals(path)?;
        Ok((c, n.map(|n| n.normals)))
    }

    /// As [`Cloud::read_pcd`], also returning the normals and, when the file has PCL's
    /// `curvature` field, the curvature (empty otherwise).
    pub fn read_pcd_point_normals(path: &Path) -> Result<(Cloud, Option<Normals>)> {
        let err = |reason: String| Error::Pcd {
            path: path.into(),
            reason,
        };
        let reader = pcd_rs::DynReader::open(path).map_err(|e| err(format!("reading PCD: {e}")))?;
        let fields: Vec<String> = reader
            .meta()
            .field_defs
            .iter()
            .map(|f| f.name.clone())
            .collect();
        let (w, h) = (reader.meta().width as usize, reader.meta().height as usize);
        let find = |n: &str| fields.iter().position(|f| f == n);
        let (ix, iy, iz) = match (find("x"), find("y"), find("z")) {
            (Some(x), Some(y), Some(z)) => (x, y, z),
            _ => return Err(err(format!("PCD needs x, y and z fields, has {fields:?}"))),
        };
        let irgb = find("rgb").or_else(|| find("rgba"));
        let inormal = match (find("normal_x"), find("normal_y"), find("normal_z")) {
            (Some(a), Some(b), Some(c)) => Some((a, b, c)),
            _ => None,
        };
        let mut normals = inormal.map(|_| Vec::new());
        let icurv = find("curvature").filter(|_| inormal.is_some());
        let mut curvature = Vec::new();
        let mut cloud = Cloud::default();
        for rec in reader {
            let rec = rec.map_err(|e| err(format!("reading PCD: {e}")))?;
            let get = |i: usize| -> Result<f32> {
                match rec.0.get(i) {
                    Some(pcd_rs::Field::F32(v)) if v.len() == 1 => Ok(v[0]),
                    Some(pcd_rs::Field::F64(v)) if v.len() == 1 => Ok(v[0] as f32),
                    other => Err(err(format!(
                        "coordinate field {} is {other:?}, expected one float",
                        fields[i]
                    ))),
                }
            };
            cloud.points.push([get(ix)?, get(iy)?, get(iz)?]);
            if let (Some((a, b, c)), Some(ns)) = (inormal, normals.as_mut()) {
                ns.push([get(a)?, get(b)?, get(c)?]);
            }
            if let Some(k) = icurv {
                curvature.push(get(k)?);
            }
            if let Some(i) = irgb {
                let packed = match rec.0.get(i) {
                    Some(pcd_rs::Field::U32(v)) if v.len() == 1 => v[0],
                    Some(pcd_rs::Field::F32(v)) if v.len() == 1 => v[0].to_bits(),
                    Some(pcd_rs::Field::I32(v)) if v.len() == 1 => v[0] as u32,
                    _ => return Err(err("rgb field is not one 32-bit value".into())),
                };
                cloud
                    .colors
                    .push([(packed >> 16) as u8, (packed >> 8) as u8, packed as u8]);
            }
        }
        if h > 1 && w * h == cloud.points.len() {
            cloud.organised = Some((w, h));
        }
        Ok((cloud, normals.map(|normals| Normals { normals, curvature })))
    }
}

fn split_normals(out: &[f32]) -> Normals {
    Normals {
        normals: out.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect(),
        curvature: out.chunks_exact(4).map(|p| p[3]).collect(),
    }
}
