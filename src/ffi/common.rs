//! Plain data shared by every bridge (cxx shared structs).

#[cxx::bridge(namespace = "pushgrasp")]
pub(crate) mod ffi {
    /// A rigid transform: position (m, world frame) and unit quaternion [x, y, z, w].
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct Pose {
        pub position: [f64; 3],
        pub rotation: [f64; 4],
    }
}

pub(crate) use ffi::Pose;
