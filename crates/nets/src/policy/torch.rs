//! libtorch set-up: thread count and seeded initialisation, from config.

use pushgrasp::error::{Error, Result};

/// Sets libtorch's intra-op thread count (it starts with 1 here) and seeds its generator.
pub fn init(threads: usize, seed: u64) -> Result<()> {
    if threads == 0 {
        return Err(Error::invalid("threads", "must be >= 1"));
    }
    tch::set_num_threads(threads as i32);
    tch::manual_seed(seed as i64);
    Ok(())
}

/// libtorch's current intra-op thread count.
pub fn threads() -> usize {
    tch::get_num_threads().max(1) as usize
}

/// Serialises seeding + initialisation: libtorch's default generator is global, so two
/// threads building nets at once would interleave their draws.
pub(crate) static INIT_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
