//! The Q-networks in tch. Never imports `sim/` or `ffi/`: a policy sees observations only.

pub mod grasp_net;
pub mod input;
pub mod learned;
pub mod push_net;
pub mod store;
pub mod torch;
pub mod trunk;
pub mod vpg;

pub use pushgrasp::policy::{
    baselines, observation, params, q, spec, Action, Architecture, Decision, NetSpec, NetsMeta,
    Observation, ObservationSpec, Policy, QValues, TrainingMeta,
};
pub use store::{Nets, TargetNet};
