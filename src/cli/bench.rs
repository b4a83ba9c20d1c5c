//! `bench sim | perception | nets | decision | hil`: the library's measurements (`pushgrasp::bench`), printed.

use anyhow::{bail, Result};
use clap::{Args, Subcommand};

use super::{apply_seed, Report};
use pushgrasp::bench::{perception::PerceptionReport, sim::SimReport};
use pushgrasp::config::Config;
use pushgrasp::policy::spec::{RotateMode, TrunkKind};
#[cfg(nets)]
use pushgrasp::policy::{Architecture, NetSpec};
#[cfg(nets)]
use pushgrasp_nets::bench::nets::NetsReport;

#[derive(Subcommand)]
pub enum BenchCommand {
    /// Physics throughput: drop N objects as the scene generator does (the arm holding its home
    /// pose) and time T simulated seconds.
    Sim(BenchSimArgs),
    /// Perception stages on a settled random scene: median wall time of each.
    Perception(BenchPerceptionArgs),
    /// Q-network latency: push map (all rotations), 200 grasp candidates, one train step.
    Nets(BenchNetsArgs),
    /// Hardware in the loop: the plant (a process of its own) and the controller over a
    /// free-running UDP link on loopback (1 kHz), grasps and pushes on a seeded scene, faults
    /// injected.
    Hil(BenchHilArgs),
    /// The whole decision task (render → candidates → Q-networks → reachability) against the
    /// control loop's latency budget.
    Decision(BenchDecisionArgs),
    /// The push map's speed variant (rotated trunk features) against the exact one (rotated
    /// inputs) with a trained model's weights on seeded scenes: agreement and wall time.
    Rotate(BenchRotateArgs),
}

#[derive(Args)]
#[cfg_attr(not(nets), allow(dead_code))]
pub struct BenchRotateArgs {
    /// The trained model (default: the shipped assets/models/ours.ot).
    #[arg(long, value_name = "FILE.ot")]
    model: Option<std::path::PathBuf>,
    /// Seeded scenes compared (seeds S, S + 1, …).
    #[arg(long, default_value_t = 5)]
    scenes: usize,
    /// Objects per scene (test set).
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// libtorch threads (default: the config's `threads`).
    #[arg(long)]
    threads: Option<usize>,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[cfg(nets)]
impl Report for pushgrasp_nets::bench::rotate::RotateReport {
    fn print(&self) {
        println!(
            "bench rotate: {} on {} scenes of {} objects, {} threads",
            self.model,
            self.scenes.len(),
            self.objects,
            self.threads
        );
        println!(
            "  seed   corr   mean |ΔQ|  exact range  best agrees  regret   inputs ms  features ms"
        );
        for s in &self.scenes {
            println!(
                "  {:<5} {:>6.3} {:>10.4} {:>12.4} {:>12} {:>7.4} {:>11.1} {:>12.1}",
                s.seed,
                s.correlation,
                s.mean_abs_diff,
                s.exact_range,
                if s.best_agrees { "yes" } else { "no" },
                s.regret,
                s.inputs_ms,
                s.features_ms
            );
        }
        println!(
            "  medians: correlation {:.3}, mean |ΔQ| {:.4}, regret {:.4}; best push agrees in {:.0} % of scenes; forward {:.1} ms (inputs) vs {:.1} ms (features)",
            self.correlation_median,
            self.mean_abs_diff_median,
            self.regret_median,
            100.0 * self.best_agreement,
            self.inputs_ms_median,
            self.features_ms_median
        );
    }
}

#[derive(Args)]
pub struct BenchHilArgs {
    /// Seconds of controller ticks (a scripted grasp takes 5–20 simulated seconds: the bars
    /// are read over 60).
    #[arg(long, default_value_t = 30.0)]
    seconds: f64,
    /// Objects per scene (test set), set up by the plant's operator one by one.
    #[arg(long, default_value_t = 3)]
    objects: usize,
    /// The plant holds the arm after this many periods without a valid command.
    #[arg(long, default_value_t = 20)]
    timeout_periods: u64,
    /// Master seed (overrides the config's `seed`): the scene and the faults' moments.
    #[arg(long)]
    seed: Option<u64>,
    #[command(flatten)]
    faults: pushgrasp::hil::faults::FaultConfig,
    /// Ask the OS for SCHED_FIFO, locked memory and pinned threads (both cores are then busy
    /// for the run).
    #[arg(long)]
    realtime: bool,
    /// Run the plant on a thread of this process instead of as a process of its own
    /// (`pushgrasp plant`, the default).
    #[arg(long)]
    in_process: bool,
    /// Write the latency-over-time plot here.
    #[arg(long, value_name = "FILE.png")]
    plot: Option<std::path::PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

impl Report for pushgrasp::bench::hil::HilReport {
    fn print(&self) {
        println!(
            "bench hil: {:.0} s over UDP loopback, faults {:?}",
            self.seconds, self.faults
        );
        super::rows(&[
            (
                "round trip p50/p99/p99.9",
                format!(
                    "{:.0} / {:.0} / {:.0} µs",
                    self.rtt_us_p50, self.rtt_us_p99, self.rtt_us_p999
                ),
            ),
            ("jitter p99", format!("{:.0} µs", self.jitter_us_p99)),
            (
                "missed / late periods",
                format!("{} / {}", self.missed_periods, self.late_periods),
            ),
            (
                "dropped (controller)",
                format!("{} {:?}", self.dropped.total(), self.dropped),
            ),
            (
                "dropped (plant)",
                format!(
                    "{} {:?}",
                    self.dropped_at_plant.total(),
                    self.dropped_at_plant
                ),
            ),
            (
                "stalls / plant holds",
                format!(
                    "{} / {} ({} ticks held)",
                    self.controller_stalls, self.plant_holds, self.plant_hold_ticks
                ),
            ),
            (
                "primitives",
                format!(
                    "{} started, {} grasps and {} pushes completed, {} guard stops",
                    self.primitives_started,
                    self.grasps_completed,
                    self.pushes_completed,
                    self.guard_stops
                ),
            ),
            (
                "limit violations",
                format!(
                    "{} (max {:.4} rad beyond)",
                    self.limit_violations, self.max_limit_excursion_rad
                ),
            ),
            (
                "real time (controller)",
                format!("{:?}", self.controller_realtime),
            ),
            ("real time (plant)", format!("{:?}", self.plant_realtime)),
        ]);
    }
}

#[derive(Args)]
#[cfg_attr(not(nets), allow(dead_code))]
pub struct BenchDecisionArgs {
    /// Objects in the scene (test set).
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Decisions timed; the median and 99th percentile are reported.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Who ranks the candidates: learned (the default config's untrained nets: the learned
    /// policy's cost), model:FILE.ot (a saved model) or geometric.
    #[arg(long, default_value = "learned")]
    policy: String,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[cfg(nets)]
impl Report for pushgrasp_nets::bench::decision::DecisionReport {
    fn print(&self) {
        println!(
            "bench decision: {} objects, {} candidates from {} samples, {} ranking, trunk {}, {} threads, median of {}",
            self.objects, self.candidates, self.samples, self.policy, self.trunk, self.threads, self.repeat
        );
        for (name, v) in [
            ("render", self.render_ms),
            ("clouds", self.cloud_ms),
            ("heightmap", self.heightmap_ms),
            ("grasp candidates", self.candidates_ms),
            ("  of which voxel + normals", self.normals_ms),
            ("  of which hand search", self.search_ms),
            ("  of which filters", self.filter_ms),
            ("ranking", self.rank_ms),
            ("  of which Q-networks", self.nets_ms),
            ("reachability (IK)", self.executable_ms),
        ] {
            println!("  {name:<28} {v:>9.1} ms");
        }
        println!(
            "  whole decision p50 {:.1} ms, p99 {:.1} ms (budget L = {:.0} ms)",
            self.total_ms_p50, self.total_ms_p99, self.budget_ms
        );
    }
}

#[derive(Args)]
pub struct BenchSimArgs {
    /// Objects to drop (from the training set).
    #[arg(long, default_value_t = 30)]
    objects: usize,
    /// Physics rate, Hz (the step is 1/H s).
    #[arg(long, default_value_t = 1000.0)]
    hz: f64,
    /// Simulated seconds timed from the first drop.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Repetitions; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Also write the work of the first repetition (world parameters, robot, every drop with
    /// its shape, pose and tick) as JSON, for replaying it in another simulator
    /// (`scripts/pybullet-bench-sim FILE` times the same drops in pybullet).
    #[arg(long, value_name = "FILE.json")]
    export: Option<std::path::PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct BenchPerceptionArgs {
    /// Objects in the scene (test set).
    #[arg(long, default_value_t = 30)]
    objects: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Repetitions per stage; the median is reported.
    #[arg(long, default_value_t = 11)]
    repeat: usize,
    /// Threads for PCL's normal estimation (default: the config's `threads`).
    #[arg(long)]
    threads: Option<usize>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
#[cfg_attr(not(nets), allow(dead_code))]
pub struct BenchNetsArgs {
    /// Trunk to measure.
    #[arg(long, value_enum, default_value = "light")]
    trunk: TrunkKind,
    /// libtorch threads (default: the config's `threads`).
    #[arg(long)]
    threads: Option<usize>,
    /// Light-trunk base width (default: the config's `policy.light_width`).
    #[arg(long)]
    light_width: Option<i64>,
    /// Rotate inputs (the paper's) or trunk features (faster).
    #[arg(long, value_enum)]
    rotate: Option<RotateMode>,
    /// Grasp candidates scored per pass.
    #[arg(long, default_value_t = 200)]
    candidates: i64,
    /// Timed repetitions per measurement (after one warm-up); the median is reported.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

impl Report for SimReport {
    fn print(&self) {
        println!(
            "bench sim: {} objects at {} Hz for {} s ({} steps)",
            self.objects, self.hz, self.seconds, self.steps
        );
        println!(
            "  steps/s (median of {})  {:.0}",
            self.repeat, self.steps_per_s
        );
    }
}

impl Report for PerceptionReport {
    fn print(&self) {
        println!(
            "bench perception: {} objects, {}x{} px, {} triangles, median of {}",
            self.objects, self.width, self.height, self.triangles, self.repeat
        );
        for (name, v) in self.stages() {
            println!("  {name:<24} {v:>9.2} ms");
        }
        println!("  points {} -> voxel {}", self.points, self.voxel_points);
    }
}

#[cfg(nets)]
impl Report for NetsReport {
    fn print(&self) {
        println!(
            "bench nets: trunk {} (width {}), rotate {}, {} rotations, {} threads, median of {}",
            self.trunk, self.light_width, self.rotate, self.rotations, self.threads, self.repeat
        );
        println!(
            "  push forward (all rotations)   {:>9.1} ms",
            self.push_forward_ms
        );
        println!(
            "  grasp forward ({} candidates) {:>9.1} ms",
            self.candidates, self.grasp_forward_ms
        );
        println!(
            "  train step (push + grasp)      {:>9.1} ms",
            self.train_step_ms
        );
        println!(
            "  parameters: push {}, grasp {}, total {}",
            self.push_params, self.grasp_params, self.total_params
        );
    }
}

pub fn bench(mut cfg: Config, c: BenchCommand) -> Result<()> {
    match c {
        BenchCommand::Sim(a) => {
            apply_seed(&mut cfg, a.seed);
            if !(a.hz.is_finite() && (10.0..=100_000.0).contains(&a.hz)) {
                bail!("--hz must be in [10, 100000], got {}", a.hz);
            }
            cfg.sim.dt_s = 1.0 / a.hz;
            cfg.validate()?;
            pushgrasp::bench::sim::steps_per_second(
                &cfg,
                a.objects,
                a.seconds,
                a.repeat,
                a.export.as_deref(),
            )?
            .emit(a.json)
        }
        BenchCommand::Perception(a) => {
            apply_seed(&mut cfg, a.seed);
            let threads = a.threads.unwrap_or(cfg.threads);
            pushgrasp::bench::perception::stages(&cfg, a.objects, a.repeat, threads)?.emit(a.json)
        }
        BenchCommand::Hil(a) => {
            apply_seed(&mut cfg, a.seed);
            let r = pushgrasp::bench::hil::run(
                &cfg,
                &pushgrasp::bench::hil::HilOptions {
                    seconds: a.seconds,
                    objects: a.objects,
                    faults: a.faults,
                    timeout_periods: a.timeout_periods,
                    realtime: a.realtime,
                    plant_exe: if a.in_process {
                        None
                    } else {
                        Some(std::env::current_exe()?)
                    },
                },
            )?;
            if let Some(p) = &a.plot {
                pushgrasp::bench::hil::plot(&r, p)?;
            }
            r.emit(a.json)
        }
        #[cfg(nets)]
        BenchCommand::Rotate(a) => {
            apply_seed(&mut cfg, a.seed);
            if let Some(t) = a.threads {
                cfg.threads = t;
            }
            let model = match a.model {
                Some(m) => m,
                None => pushgrasp::assets::path("models/ours.ot")?,
            };
            pushgrasp_nets::bench::rotate::compare(&cfg, &model, a.scenes, a.objects)?.emit(a.json)
        }
        #[cfg(nets)]
        BenchCommand::Decision(a) => {
            apply_seed(&mut cfg, a.seed);
            pushgrasp_nets::bench::decision::chain(&cfg, a.objects, a.repeat, &a.policy)?
                .emit(a.json)
        }
        #[cfg(nets)]
        BenchCommand::Nets(a) => {
            let spec = NetSpec {
                architecture: Architecture::Paper,
                trunk: a.trunk,
                light_width: a.light_width.unwrap_or(cfg.policy.light_width),
                rotations: cfg.policy.rotations,
                rotate: a.rotate.unwrap_or(cfg.policy.rotate),
                grasp_input: cfg.policy.grasp_input,
                head_kernel: cfg.policy.head_kernel,
            };
            let threads = a.threads.unwrap_or(cfg.threads);
            pushgrasp_nets::bench::nets::latency(&cfg, spec, threads, a.candidates, a.repeat)?
                .emit(a.json)
        }
        #[cfg(not(nets))]
        BenchCommand::Rotate(_) | BenchCommand::Decision(_) | BenchCommand::Nets(_) => {
            Err(super::handoff::exec())
        }
    }
}
