//! The seeded evaluation harness (DESIGN.md "Parameters", "Suites"): suites of trials, the
//! trial protocol, the paper's metrics, parallel workers, shards that merge exactly, records.

pub mod images;
pub mod metrics;
pub mod plot;
pub mod run;
pub mod story;
pub mod suite;

pub use metrics::{metrics, Metrics, StepRecord, TrialResult};
pub use run::{merge, run_eval, EvalOptions, EvalReport};
pub use suite::{Suite, TrialSpec};
