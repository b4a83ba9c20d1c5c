//! Policies and what they see: the observation, the action, the non-learning baselines, and
//! the learned nets' outputs and metadata as plain data. Never imports `sim/` or `ffi/`: a
//! policy sees observations only.
//!
//! The Q-networks themselves run in libtorch, which this library never links, so that the
//! `pushgrasp` binary built on it alone starts in milliseconds: they live in the
//! `pushgrasp-nets` crate, whose binary registers [`register_models`] at start, and the
//! `pushgrasp` binary hands every command that needs them to that binary.

pub mod baselines;
pub mod observation;
pub mod params;
pub mod q;
pub mod spec;

pub use observation::{Action, Decision, Observation, Policy};
pub use q::QValues;
pub use spec::{Architecture, GraspInput, NetSpec, NetsMeta, ObservationSpec, TrainingMeta};

use std::path::Path;
use std::sync::OnceLock;

use crate::config::Config;
use crate::error::{Error, Result};
use crate::rng::Seeds;

/// Builds the greedy policy of a saved model (`model:PATH`) for a trial with `seeds`;
/// `name` is the policy's name in records.
pub type ModelLoader =
    fn(path: &Path, seeds: &Seeds, cfg: &Config, name: &str) -> Result<Box<dyn Policy>>;

static MODELS: OnceLock<ModelLoader> = OnceLock::new();

/// Installs the loader of saved models (once per process; later calls are ignored).
pub fn register_models(load: ModelLoader) {
    let _ = MODELS.set(load);
}

/// The greedy policy of the saved model at `path`: an error in a process whose nets were not
/// registered (one that does not link libtorch).
pub fn load_model(path: &Path, seeds: &Seeds, cfg: &Config, name: &str) -> Result<Box<dyn Policy>> {
    let load = MODELS.get().ok_or_else(|| {
        Error::invalid(
            "policy",
            format!(
                "'{name}' needs the Q-networks (libtorch), which this process does not link: \
                 run it through the `pushgrasp` binary or `pushgrasp-nets`"
            ),
        )
    })?;
    load(path, seeds, cfg, name)
}
