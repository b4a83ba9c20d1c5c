//! `control`: the fixed-rate control loop on the simulated plant with the scripted decider.

use anyhow::{bail, Result};
use clap::Args;
use std::path::PathBuf;

use super::{apply_seed, Report};
use pushgrasp::config::Config;
use pushgrasp::control::DecisionMode;
use pushgrasp::scripted::{run_control, ControlReport, ControlRun};

#[derive(Args)]
pub struct ControlArgs {
    /// Servo rate, Hz (the physics steps at the same rate).
    #[arg(long, default_value_t = 1000.0)]
    hz: f64,
    /// Run exactly seconds·hz ticks.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Objects per scene (test set).
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Pace ticks to real time (sleep/spin to each deadline) and run decisions on a worker thread.
    #[arg(long)]
    realtime: bool,
    /// Run decisions on a worker thread while the arm holds (simulated time; same trajectory).
    #[arg(long, conflicts_with = "realtime")]
    worker: bool,
    /// Write a viewer log (the bodies over simulated time, camera images, clouds, heightmaps,
    /// candidates by score, Q maps, each action and its outcome) for the rerun viewer 0.36;
    /// needs a build with `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    rerun: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

impl Report for ControlReport {
    fn print(&self) {
        println!(
            "control: {} ticks at {} Hz{} ({} scenes, {} decisions, latency {} ticks, {:?} decisions)",
            self.ticks,
            self.hz,
            if self.realtime { ", real time" } else { "" },
            self.scenes,
            self.decisions,
            self.latency_ticks,
            self.mode,
        );
        println!(
            "  tick   p50 {:.1} µs  p99 {:.1} µs  p99.9 {:.1} µs  max {:.1} µs",
            self.tick_us_p50, self.tick_us_p99, self.tick_us_p999, self.tick_us_max
        );
        println!(
            "  servo  p50 {:.2} µs  p99 {:.2} µs  max {:.2} µs",
            self.servo_us_p50, self.servo_us_p99, self.servo_us_max
        );
        let rt = self
            .jitter_us_p99
            .map(|j| {
                format!(
                    ", jitter p99 {j:.1} µs, late decisions {}",
                    self.late_decisions
                )
            })
            .unwrap_or_default();
        println!("  deadline misses {}{rt}", self.deadline_misses);
        let p = &self.primitives;
        println!(
            "  pushes {} ({:.0} ticks, {:.0} ms wall each), grasps {} ({} held; {:.0} ticks, {:.0} ms wall each), binned {}",
            p.pushes, p.push_ticks_mean, p.push_wall_ms_mean, p.grasps, p.grasp_successes,
            p.grasp_ticks_mean, p.grasp_wall_ms_mean, self.binned
        );
        println!(
            "  unreachable {}, table collisions {}, guard stops {}",
            p.unreachable, p.table_collisions, p.guard_stops
        );
        println!("  trajectory hash {}", self.trajectory_hash);
    }
}

pub fn control(mut cfg: Config, a: ControlArgs) -> Result<()> {
    apply_seed(&mut cfg, a.seed);
    let hz_ok = a.hz.is_finite() && (10.0..=10_000.0).contains(&a.hz);
    if !(hz_ok && a.seconds.is_finite() && a.seconds > 0.0) {
        bail!("--hz must be in [10, 10000] and --seconds > 0");
    }
    cfg.sim.dt_s = 1.0 / a.hz;
    cfg.validate()?;
    let mode = if a.realtime {
        DecisionMode::RealTime
    } else if a.worker {
        DecisionMode::Worker
    } else {
        cfg.control.decision_mode
    };
    let run = ControlRun {
        ticks: (a.seconds * a.hz).round() as u64,
        objects: a.objects,
        mode,
        viewer: super::viewer(&a.rerun, "control")?,
    };
    let step = (run.ticks / 10).max(1);
    let quiet = a.json || mode == DecisionMode::RealTime;
    let last = std::cell::Cell::new(0u64);
    let progress = |tick: u64, total: u64| {
        if !quiet && tick / step != last.get() / step {
            tracing::info!(tick, total, "control run");
        }
        last.set(tick);
    };
    run_control(&cfg, &run, &progress)?.emit(a.json)
}
