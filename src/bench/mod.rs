//! Measurements shared by `pushgrasp bench …` and the criterion benches in `benches/`: each
//! function builds its seeded input, times the stage it names and returns a report (wall-clock
//! figures for reports only; nothing else in the system reads them).

pub mod hil;
pub mod perception;
pub mod sim;

use std::time::Instant;

use crate::error::{Error, Result};

/// A settled random scene of `objects` test-set objects (the config's seed), the benches' input.
pub fn settled_scene(cfg: &crate::config::Config, objects: usize) -> Result<crate::sim::World> {
    let mut world = crate::sim::World::new(&cfg.sim)?;
    crate::sim::scene::random_clutter(
        &mut world,
        crate::sim::ShapeSet::Test,
        objects,
        &crate::rng::Seeds::new(cfg.seed),
        cfg,
    )?;
    Ok(world)
}

/// The median wall time of `repeat` calls of `f`, ms.
pub fn median_ms(repeat: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    if repeat == 0 {
        return Err(Error::invalid("repeat", "must be >= 1"));
    }
    let mut v = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t = Instant::now();
        f()?;
        v.push(t.elapsed().as_secs_f64() * 1e3);
    }
    v.sort_by(f64::total_cmp);
    Ok(v[v.len() / 2])
}

/// The `p`-quantile (nearest rank) of ascending `sorted`; 0 when empty.
pub fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

/// The median of `values` (upper median for even counts); 0 when empty.
pub fn median(values: &[f64]) -> f64 {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    v.get(v.len() / 2).copied().unwrap_or(0.0)
}
