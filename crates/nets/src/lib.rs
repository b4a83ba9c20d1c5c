//! pushgrasp's Q-networks in libtorch (tch): the paper's push FCN and grasp scorer, VPG's
//! nets, the trainer that learns them online in the simulator, and the benches that time
//! them. Kept out of the `pushgrasp` library so that the binary built on it alone does not
//! load libtorch (half a second of dynamic linking at every start); the `pushgrasp-nets`
//! binary runs every command that needs them (the `pushgrasp` binary hands those over).

pub mod bench;
pub mod learn;
pub mod policy;

use std::path::Path;

use crate::policy::Policy;
use pushgrasp::config::Config;
use pushgrasp::error::{Error, Result};
use pushgrasp::rng::Seeds;

/// A libtorch error as the library's error.
pub fn torch_error(e: tch::TchError) -> Error {
    Error::Native {
        lib: "libtorch",
        message: e.to_string(),
    }
}

/// The greedy policy of a saved model (what `--policy model:PATH` runs): libtorch seeded for
/// the trial, the nets checked against the configuration's observation, repeats of a failed
/// action on an unchanged scene avoided (docs/decisions.md "Learning").
pub fn load_model(path: &Path, seeds: &Seeds, cfg: &Config, name: &str) -> Result<Box<dyn Policy>> {
    policy::torch::init(cfg.threads, seeds.u64_for("torch"))?;
    let (nets, _meta) = policy::Nets::load_model(path, cfg)?;
    let mut p = policy::learned::QPolicy::new(
        nets,
        cfg.workspace.centre(),
        0.0,
        seeds.stream("model_policy"),
        name,
    );
    p.avoid_repeats = true;
    Ok(Box::new(p))
}

/// Makes `model:PATH` policies loadable in this process (idempotent).
pub fn register() {
    pushgrasp::policy::register_models(load_model);
}
