//! Q-networks in tch. Never imports `sim/` or `ffi/`: a policy sees observations only.

pub mod grasp_net;
pub mod input;
pub mod learned;
pub mod params;
pub mod push_net;
pub mod store;
pub mod torch;
pub mod trunk;
pub mod vpg;

pub use store::{Architecture, NetSpec, Nets, TargetNet};
pub mod baselines;
pub mod observation;

pub use observation::{Action, Decision, Observation, Policy};
