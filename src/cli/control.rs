//! `control`: the fixed-rate control loop with the scripted decider, on the simulated plant in
//! this process or on a plant process over the link.

use anyhow::{bail, Context, Result};
use clap::Args;
use serde::Serialize;
use std::net::SocketAddr;
use std::path::PathBuf;
use std::time::Duration;

use super::{apply_seed, Report};
use pushgrasp::bench::percentile;
use pushgrasp::config::Config;
use pushgrasp::control::{Controller, DecisionMode};
use pushgrasp::hil::cell::LinkCell;
use pushgrasp::hil::link::{FreeRobot, UdpRobot};
use pushgrasp::hil::rt::{try_realtime, RealTime};
use pushgrasp::hil::wire::Dropped;
use pushgrasp::scripted::{run_control, run_control_on, ControlReport, ControlRun};

#[derive(Args)]
pub struct ControlArgs {
    /// The plant: `sim` (simulated in this process) or `udp://HOST:PORT`, a `pushgrasp plant`
    /// process (the servo link over UDP; its cameras and scene operator over TCP on the same
    /// address — this process then holds no world of its own).
    #[arg(long, default_value = "sim", value_name = "sim|udp://HOST:PORT")]
    robot: String,
    /// Servo rate, Hz (the physics steps at the same rate).
    #[arg(long, default_value_t = 1000.0)]
    hz: f64,
    /// Run exactly seconds·hz ticks.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Objects per scene (test set; over the link the plant sets them up with its seed).
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Pace ticks to real time (sleep/spin to each deadline) and run decisions on a worker thread.
    /// Over the link the plant paces the ticks: this asks the OS for SCHED_FIFO, locked memory
    /// and a pinned CPU for the servo thread.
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

/// The link as the controller saw it (runs over `udp://`).
#[derive(Serialize)]
struct LinkSide {
    plant: String,
    lockstep: bool,
    /// Free-running: plant periods whose state never arrived, states over 1.5 periods apart,
    /// waits over 20 periods.
    missed_periods: u64,
    late_periods: u64,
    stalls: u64,
    dropped: Dropped,
    rtt_us_p50: f64,
    rtt_us_p99: f64,
    /// What the OS allowed the servo thread (`--realtime`).
    realtime: RealTime,
}

/// A control run, with the link when it ran over one.
#[derive(Serialize)]
struct ControlOutput {
    robot: String,
    #[serde(flatten)]
    run: ControlReport,
    link: Option<LinkSide>,
}

impl Report for ControlOutput {
    fn print(&self) {
        self.run.print();
        if let Some(l) = &self.link {
            println!(
                "  link to {} ({}): round trip p50 {:.0} µs, p99 {:.0} µs; missed periods {}, late {}, stalls {}, dropped {}",
                l.plant,
                if l.lockstep { "lockstep" } else { "free-running" },
                l.rtt_us_p50,
                l.rtt_us_p99,
                l.missed_periods,
                l.late_periods,
                l.stalls,
                l.dropped.total()
            );
        }
    }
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
    if a.robot == "sim" {
        let run = run_control(&cfg, &run, &progress)?;
        return ControlOutput {
            robot: a.robot,
            run,
            link: None,
        }
        .emit(a.json);
    }
    let addr = plant_address(&a.robot)?;
    if run.viewer.is_some() {
        bail!(
            "--rerun draws the simulated world: use it with --robot sim (or on the plant's side)"
        );
    }
    over_link(&cfg, addr, a, run, &progress)
}

/// `udp://HOST:PORT` → the plant's address.
fn plant_address(robot: &str) -> Result<SocketAddr> {
    use std::net::ToSocketAddrs;
    let Some(rest) = robot.strip_prefix("udp://") else {
        bail!("--robot must be sim or udp://HOST:PORT, got '{robot}'");
    };
    rest.to_socket_addrs()
        .with_context(|| format!("--robot {robot}"))?
        .next()
        .with_context(|| format!("--robot {robot}: no address"))
}

/// The scripted run against a plant process: its cell channel first (how it runs, its
/// cameras), then the servo link — lockstep or free-running, as the plant runs.
fn over_link(
    cfg: &Config,
    addr: SocketAddr,
    a: ControlArgs,
    mut run: ControlRun,
    progress: &dyn Fn(u64, u64),
) -> Result<()> {
    let cell = LinkCell::connect(addr, Duration::from_secs(5), 0).with_context(|| {
        format!(
            "the plant's cell channel at {addr} (is `pushgrasp plant --listen {addr}` running?)"
        )
    })?;
    let info = cell.info.clone();
    if (info.dt_s - cfg.sim.dt_s).abs() > 1e-12 {
        bail!(
            "the plant at {addr} steps at {} Hz; --hz asks for {}",
            1.0 / info.dt_s,
            1.0 / cfg.sim.dt_s
        );
    }
    let (_, kin) = pushgrasp::plant::robot_setup(cfg)?;
    let home = cfg.robot.home.clone();
    let period = Duration::from_secs_f64(cfg.sim.dt_s);
    let realtime = if a.realtime {
        try_realtime(70, Some(0))
    } else {
        RealTime::default()
    };
    // The plant paces a free-running link; decisions then run on the worker while the arm
    // holds (inline, the servo would wait for them).
    if !info.lockstep {
        run.mode = DecisionMode::Worker;
    }
    // What the controller saw of the link: (missed, late, stalls) periods, drops, round trips.
    let side = |counts: (u64, u64, u64), dropped: Dropped, mut rtt: Vec<f64>| {
        rtt.sort_by(f64::total_cmp);
        LinkSide {
            plant: addr.to_string(),
            lockstep: info.lockstep,
            missed_periods: counts.0,
            late_periods: counts.1,
            stalls: counts.2,
            dropped,
            rtt_us_p50: percentile(&rtt, 0.5),
            rtt_us_p99: percentile(&rtt, 0.99),
            realtime,
        }
    };
    let (report, link) = if info.lockstep {
        let robot = UdpRobot::connect(addr, Duration::from_secs(5))?;
        let ctl = Controller::new(robot, kin, cfg, &home);
        let (report, mut robot) = run_control_on(cfg, &run, ctl, cell, progress)?;
        robot.bye()?;
        let rtt = std::mem::take(&mut robot.rtt_us);
        (report, side((0, 0, 0), robot.dropped, rtt))
    } else {
        let robot = FreeRobot::connect(
            addr,
            period,
            Duration::from_secs(5),
            Default::default(),
            cfg.seed,
            period * run.ticks as u32,
        )?;
        let ctl = Controller::new(robot, kin, cfg, &home);
        let (report, mut robot) = run_control_on(cfg, &run, ctl, cell, progress)?;
        robot.bye()?;
        let rtt = robot.rtt_us.iter().map(|x| x.1).collect();
        let counts = (robot.missed_periods, robot.late_periods, robot.stalls);
        (report, side(counts, robot.dropped, rtt))
    };
    ControlOutput {
        robot: a.robot,
        run: report,
        link: Some(link),
    }
    .emit(a.json)
}
