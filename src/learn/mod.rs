//! Learning: online Q-learning of the paper's push and grasp nets in the simulated
//! environment (`train`), its replay memory, checkpoints and curves.

pub mod curves;
pub mod params;
pub mod replay;
pub mod sgd;
pub mod trainer;

pub use params::TrainConfig;
pub use trainer::{Method, TrainOptions, TrainSummary, Trainer};
