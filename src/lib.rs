//! pushgrasp: learning to clear dense clutter with planar pushes and 6-DoF grasps
//! (Tang et al., ICRA 2021; VPG, Zeng et al. 2018) on a simulated KUKA LBR iiwa 14 with a
//! Robotiq 3-finger gripper. Data flows one way (see DESIGN.md "Architecture"):
//! scene → `sim` → `perception` → `grasp` / `policy` → action → `control` → `sim`.

pub mod assets;
pub mod bench;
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

/// The source commit of this checkout (`git rev-parse`, "+dirty" with uncommitted changes),
/// recorded with trained models; "unknown" outside a git checkout. Read at run time, so
/// that a commit does not rebuild the native shims.
pub fn commit() -> String {
    let dir = env!("CARGO_MANIFEST_DIR");
    let git = |args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(dir)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
    };
    match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(o) => {
            let mut c = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if git(&["diff", "--quiet", "HEAD"]).is_none() {
                c.push_str("+dirty");
            }
            c
        }
        None => "unknown".into(),
    }
}
