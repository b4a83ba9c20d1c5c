//! The PCL bridge (cpp/pcl_shim.cc). Safe wrapper: `crate::perception::cloud`.

#[cxx::bridge(namespace = "pushgrasp")]
pub(crate) mod ffi {
    unsafe extern "C++" {
        include!("pushgrasp/cpp/pcl_shim.h");

        fn voxel_filter(xyz: &[f32], leaf: f32) -> Result<Vec<f32>>;
        fn estimate_normals(xyz: &[f32], radius: f32, viewpoint: [f32; 3], threads: i32) -> Result<Vec<f32>>;
    }
}

pub(crate) use ffi::*;
