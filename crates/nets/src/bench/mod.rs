//! The measurements that run the nets: their latency (`bench nets`), rotating inputs or
//! features (`bench rotate`) and the whole decision chain (`bench decision`).

pub mod decision;
pub mod nets;
pub mod rotate;

pub use pushgrasp::bench::{median, median_ms, percentile, settled_scene};
