//! Point clouds: PCL voxel filtering and normal estimation over flat xyz buffers.

use crate::error::{Error, Result};
use crate::ffi::pcl as ffi;

/// A point cloud, world frame, m.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Cloud {
    /// Points.
    pub points: Vec<[f32; 3]>,
}

/// Unit normals (oriented toward a viewpoint) and surface curvature per point.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Normals {
    /// Unit normals; NaN where a point had too few neighbours.
    pub normals: Vec<[f32; 3]>,
    /// PCL's surface variation λ₀ / (λ₀ + λ₁ + λ₂).
    pub curvature: Vec<f32>,
}

impl Cloud {
    fn flat(&self) -> &[f32] {
        // [f32; 3] is laid out as three contiguous f32.
        self.points.as_flattened()
    }

    /// PCL voxel-grid downsampling: one centroid per occupied cube of side `leaf` (m).
    pub fn voxel_filter(&self, leaf: f32) -> Result<Cloud> {
        let out = ffi::voxel_filter(self.flat(), leaf).map_err(Error::pcl)?;
        Ok(Cloud { points: out.chunks_exact(3).map(|p| [p[0], p[1], p[2]]).collect() })
    }

    /// PCL radius normals (`NormalEstimationOMP`), flipped toward `viewpoint`.
    pub fn normals(&self, radius: f32, viewpoint: [f32; 3], threads: usize) -> Result<Normals> {
        let out = ffi::estimate_normals(self.flat(), radius, viewpoint, threads as i32).map_err(Error::pcl)?;
        Ok(Normals {
            normals: out.chunks_exact(4).map(|p| [p[0], p[1], p[2]]).collect(),
            curvature: out.chunks_exact(4).map(|p| p[3]).collect(),
        })
    }
}
