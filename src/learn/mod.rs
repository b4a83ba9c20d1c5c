//! Learning, the parts without libtorch: the training configuration, the replay memory, a
//! run's log and its curves. The trainer (online Q-learning of the paper's nets, checkpoints)
//! lives in the `pushgrasp-nets` crate.

pub mod curves;
pub mod log;
pub mod params;
pub mod replay;

pub use log::{read_log, rolling_grasp_success, LogLine, Method, WINDOW};
pub use params::{GraspLabel, PushExplore, TrainConfig, LOST_PUSH_PIXELS};
