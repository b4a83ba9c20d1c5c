//! The PCL bridge (cpp/pcl_shim.cc). Safe wrapper: `crate::perception::cloud`.

#[cxx::bridge(namespace = "pushgrasp")]
pub(crate) mod ffi {
    unsafe extern "C++" {
        include!("pushgrasp/cpp/pcl_shim.h");

        fn voxel_filter(xyz: &[f32], leaf: f32) -> Result<Vec<f32>>;
        fn statistical_outlier_removal(xyz: &[f32], k: i32, std_mul: f32) -> Result<Vec<f32>>;
        fn integral_image_normals(
            xyz: &[f32],
            width: i32,
            height: i32,
            viewpoint: [f32; 3],
            max_depth_change: f32,
            smoothing: f32,
        ) -> Result<Vec<f32>>;
        type NormalEstimator;
        fn normal_estimator(
            xyz: &[f32],
            radius: f32,
            viewpoint: [f32; 3],
        ) -> Result<UniquePtr<NormalEstimator>>;
        fn estimate_normals_range(
            e: &NormalEstimator,
            start: usize,
            end: usize,
        ) -> Result<Vec<f32>>;
    }
}

// SAFETY: the estimator is immutable once built; `estimate_normals_range` takes it by const
// reference and only reads the cloud and the kd-tree (FLANN's searches are const, as
// NormalEstimationOMP relies on), each call with its own neighbour buffers.
unsafe impl Sync for ffi::NormalEstimator {}
// SAFETY: it owns its cloud and tree; nothing in it is tied to the thread that built it.
unsafe impl Send for ffi::NormalEstimator {}

pub(crate) use ffi::*;
