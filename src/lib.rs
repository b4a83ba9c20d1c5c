//! pushgrasp: learning to clear dense clutter with planar pushes and 6-DoF grasps
//! (Tang et al., ICRA 2021; VPG, Zeng et al. 2018) on a simulated KUKA LBR iiwa 14 with a
//! Robotiq 3-finger gripper. Data flows one way (see DESIGN.md "Architecture"):
//! scene → `sim` → `perception` → `grasp` / `policy` → action → `control` → `sim`.

pub mod assets;
pub mod bench;
pub mod blas;
pub mod cell;
pub mod config;
pub mod control;
pub mod env;
pub mod error;
pub mod eval;
pub(crate) mod ffi;
pub mod grasp;
pub mod hil;
pub mod learn;
pub mod outcome;
pub mod perception;
pub mod plant;
pub mod plot;
pub mod policy;
pub mod report;
pub mod rng;
pub mod robot;
pub mod scripted;
pub mod sim;
pub mod viewer;

pub use config::Config;
pub use error::{Error, Result};

/// The commit this binary was built from (`git rev-parse`, "+dirty" when the checkout had
/// uncommitted changes), recorded with trained models, run records and the report; "unknown"
/// when built outside a git checkout. Fixed at build time (crates/build-info), so a binary
/// kept for a long run names its own source, not the checkout's later state.
pub fn commit() -> String {
    pushgrasp_build_info::COMMIT.to_string()
}
