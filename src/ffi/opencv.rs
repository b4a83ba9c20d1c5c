//! The OpenCV bridge (cpp/opencv_shim.cc). Safe wrapper: `crate::perception::change`.

#[cxx::bridge(namespace = "pushgrasp")]
pub(crate) mod ffi {
    unsafe extern "C++" {
        include!("pushgrasp/cpp/opencv_shim.h");

        fn count_changed(
            a: &[f32],
            b: &[f32],
            rows: i32,
            cols: i32,
            lo: f32,
            hi: f32,
        ) -> Result<u64>;
        fn change_mask(
            a: &[f32],
            b: &[f32],
            rows: i32,
            cols: i32,
            lo: f32,
            hi: f32,
        ) -> Result<Vec<u8>>;
    }
}

pub(crate) use ffi::*;
