//! Learning: online Q-learning of the paper's push and grasp nets in the simulated
//! environment (`train`), with checkpoints. The replay memory, the log and the curves are
//! plain data in the library (`pushgrasp::learn`).

pub mod sgd;
pub mod trainer;

pub use pushgrasp::learn::{
    curves, log, params, read_log, replay, rolling_grasp_success, LogLine, Method, TrainConfig,
    WINDOW,
};
pub use trainer::{TrainOptions, TrainSummary, Trainer};
