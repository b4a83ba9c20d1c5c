//! The C++ boundary: one cxx bridge per native library, the only place cxx types appear.
//! Everything here is `pub(crate)`; the safe wrappers live in `sim/` and `perception/`.

pub(crate) mod bullet;
pub(crate) mod common;
pub(crate) mod opencv;
pub(crate) mod pcl;
