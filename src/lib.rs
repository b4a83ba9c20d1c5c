//! pushgrasp: learning to clear dense clutter with planar pushes and 6-DoF grasps
//! (Tang et al., ICRA 2021; VPG, Zeng et al. 2018) on a simulated KUKA LBR iiwa 14 with a
//! Robotiq 3-finger gripper. Data flows one way (see DESIGN.md "Architecture"):
//! scene → `sim` → `perception` → `grasp` / `policy` → action → `control` → `sim`.

pub mod bench;
pub mod config;
pub mod control;
pub mod env;
pub mod error;
pub mod eval;
pub(crate) mod ffi;
pub mod grasp;
pub mod outcome;
pub mod perception;
pub mod plant;
pub mod policy;
pub mod rng;
pub mod robot;
pub mod scripted;
pub mod sim;

pub use config::Config;
pub use error::{Error, Result};
