//! Physics throughput: N objects dropped as the scene generator drops them, the arm holding
//! its home pose, T simulated seconds timed step by step.

use serde::Serialize;
use std::time::{Duration, Instant};

use crate::config::Config;
use crate::control::{Command, Robot};
use crate::error::{Error, Result};
use crate::plant::{robot_setup, SimPlant};
use crate::rng::Seeds;
use crate::sim::{scene, ShapeSet, World};

/// What `bench sim` measured.
#[derive(Clone, Debug, Serialize)]
pub struct SimReport {
    pub objects: usize,
    pub hz: f64,
    pub seconds: f64,
    pub steps: u64,
    pub repeat: usize,
    /// Median over repetitions.
    pub steps_per_s: f64,
    pub all_steps_per_s: Vec<f64>,
    pub objects_left: usize,
}

/// Times `seconds` of simulation at `cfg.sim.dt_s` with `objects` training-set objects,
/// `repeat` times.
pub fn steps_per_second(
    cfg: &Config,
    objects: usize,
    seconds: f64,
    repeat: usize,
) -> Result<SimReport> {
    if !(seconds.is_finite() && seconds > 0.0) || repeat == 0 {
        return Err(Error::invalid(
            "bench sim",
            "seconds must be > 0 and repeat >= 1",
        ));
    }
    let hz = 1.0 / cfg.sim.dt_s;
    let steps = (seconds * hz).round() as u64;
    let mut rates = Vec::with_capacity(repeat);
    let mut left = 0;
    let (model, _) = robot_setup(cfg)?;
    for r in 0..repeat {
        let mut plant = SimPlant::new(World::new(&cfg.sim)?, &model, cfg, &cfg.robot.home)?;
        let n = cfg.robot.home.len();
        plant.write(&Command {
            q: cfg.robot.home.clone(),
            qd: vec![0.0; n],
            finger_target: cfg.gripper.max_aperture / 2.0,
            finger_force: cfg
                .gripper
                .force(crate::control::GripperCommand::OPEN.force),
        })?;
        let world = &mut plant.world;
        let drops = scene::plan_drops(ShapeSet::Train, objects, &Seeds::new(cfg.seed), cfg)?;
        let interval = scene::drop_interval_ticks(cfg, cfg.sim.dt_s).max(1);
        let mut stepping = Duration::ZERO;
        let mut next = drops.iter();
        for tick in 0..steps {
            if tick % interval == 0 {
                if let Some(d) = next.next() {
                    scene::add_drop(world, d, cfg)?;
                }
            }
            let t = Instant::now();
            world.step(1)?;
            stepping += t.elapsed();
        }
        world.remove_fallen()?;
        left = world.len();
        let rate = steps as f64 / stepping.as_secs_f64();
        tracing::info!(repeat = r, steps_per_s = rate.round(), "bench sim");
        rates.push(rate);
    }
    Ok(SimReport {
        objects,
        hz,
        seconds,
        steps,
        repeat,
        steps_per_s: super::median(&rates),
        all_steps_per_s: rates,
        objects_left: left,
    })
}
