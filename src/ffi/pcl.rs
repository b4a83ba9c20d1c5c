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
        fn estimate_normals(
            xyz: &[f32],
            radius: f32,
            viewpoint: [f32; 3],
            threads: i32,
        ) -> Result<Vec<f32>>;
    }
}

pub(crate) use ffi::*;
