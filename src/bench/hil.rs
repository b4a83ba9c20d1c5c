//! `bench hil`: the plant (the simulated iiwa and its cell) as a process of its own (or a
//! thread) and the controller, talking only over a free-running UDP link on loopback, with
//! faults injected on both sides, and the cell channel beside it. The controller runs the
//! scripted `control` run — seeded scenes set up by the plant's operator, decisions on the
//! plant's camera frames: it holds no world — until the run's ticks are spent, and reports the
//! link's latency, jitter, missed and late periods, drops, guard stops, the primitives
//! completed and any joint beyond its limits.

use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::time::Duration;

use super::percentile;
use crate::config::Config;
use crate::control::control_loop::DecisionMode;
use crate::control::{primitives, Controller, OutcomeKind};
use crate::error::{Error, Result};
use crate::hil::cell::LinkCell;
use crate::hil::faults::FaultConfig;
use crate::hil::link::{FreeRobot, RealtimeReport};
use crate::hil::process::{serve, spawn, PlantRun, PlantSpec};
use crate::hil::rt::{try_realtime, RealTime};
use crate::hil::wire::Dropped;
use crate::plant::robot_setup;
use crate::scripted::{run_control_on, ControlRun};

/// How to run.
#[derive(Clone, Debug)]
pub struct HilOptions {
    pub seconds: f64,
    pub objects: usize,
    pub faults: FaultConfig,
    pub timeout_periods: u64,
    /// Ask for SCHED_FIFO, locked memory and pinned threads (two spinning real-time threads
    /// take both cores of a 2-core machine for the run).
    pub realtime: bool,
    /// Run the plant as a process of its own (this executable's `plant` subcommand); `None`:
    /// on a thread of this process.
    pub plant_exe: Option<std::path::PathBuf>,
}

/// What `bench hil` measured.
#[derive(Clone, Debug, Serialize)]
pub struct HilReport {
    pub seconds: f64,
    pub faults: FaultConfig,
    pub rtt_us_p50: f64,
    pub rtt_us_p99: f64,
    pub rtt_us_p999: f64,
    pub jitter_us_p99: f64,
    pub missed_periods: u64,
    pub late_periods: u64,
    /// Dropped on the controller's side and on the plant's, by reason.
    pub dropped: Dropped,
    pub dropped_at_plant: Dropped,
    pub guard_stops: u64,
    pub grasps_completed: u64,
    pub pushes_completed: u64,
    pub primitives_started: u64,
    pub controller_stalls: u64,
    pub plant_holds: u64,
    pub plant_hold_ticks: u64,
    pub limit_violations: u64,
    pub max_limit_excursion_rad: f64,
    pub plant: RealtimeReport,
    pub controller_realtime: RealTime,
    pub plant_realtime: RealTime,
    /// Whether the plant ran as a process of its own (else a thread of this one).
    pub plant_process: bool,
    /// The stall window, s from the start, when one was injected.
    pub stall_s: Option<(f64, f64)>,
    /// (s, µs) round-trip samples (at most 4000), for the plot (not in the JSON).
    #[serde(skip)]
    pub rtt_series: Vec<(f64, f64)>,
}

/// The plant's end of the bench: a thread of this process or a process of its own.
enum PlantEnd {
    Thread(std::thread::JoinHandle<Result<PlantRun>>),
    Process(crate::hil::process::PlantProcess),
}

/// A fresh scratch directory for the plant process's configuration.
fn tempfile_dir() -> Result<std::path::PathBuf> {
    let d = std::env::temp_dir().join(format!("pushgrasp-hil-{}", std::process::id()));
    std::fs::create_dir_all(&d).map_err(|e| Error::io(&d, e))?;
    Ok(d)
}

/// Runs the bench.
pub fn run(cfg: &Config, o: &HilOptions) -> Result<HilReport> {
    o.faults.validate()?;
    let period = Duration::from_secs_f64(cfg.sim.dt_s);
    let ticks = (o.seconds / cfg.sim.dt_s).round() as u64;
    let (_, kin) = robot_setup(cfg)?;
    // An empty table: the controller's run sets its scenes up through the cell channel.
    let spec = PlantSpec {
        objects: 0,
        lockstep: false,
        timeout_periods: o.timeout_periods,
        seconds: o.seconds,
        faults: o.faults,
        realtime: o.realtime,
    };
    let scratch = tempfile_dir()?;
    let (addr, plant): (SocketAddr, PlantEnd) = if let Some(exe) = &o.plant_exe {
        let child = spawn(exe, cfg, &spec, &scratch)?;
        (child.addr, PlantEnd::Process(child))
    } else {
        let sock = UdpSocket::bind("127.0.0.1:0")
            .map_err(|e| Error::invalid("bench hil: bind", e.to_string()))?;
        let addr = sock
            .local_addr()
            .map_err(|e| Error::invalid("bench hil", e.to_string()))?;
        let (ready_tx, ready_rx) = std::sync::mpsc::channel();
        let (cfg2, spec2) = (cfg.clone(), spec.clone());
        let t = std::thread::spawn(move || {
            serve(&cfg2, &spec2, &sock, &mut |_| {
                let _ = ready_tx.send(());
            })
        });
        // The cell channel opens before the announcement.
        let _ = ready_rx.recv_timeout(Duration::from_secs(30));
        (addr, PlantEnd::Thread(t))
    };
    let controller_rt = if o.realtime {
        try_realtime(70, Some(0))
    } else {
        RealTime::default()
    };
    let cell = LinkCell::connect(addr, Duration::from_secs(5), 0)?;
    let robot = FreeRobot::connect(
        addr,
        period,
        Duration::from_secs(5),
        o.faults,
        cfg.seed,
        period * ticks as u32,
    )?;
    let ctl = Controller::new(robot, kin, cfg, &cfg.robot.home);
    let control = ControlRun {
        ticks,
        objects: o.objects,
        mode: DecisionMode::Worker,
        viewer: None,
    };
    let result = run_control_on(cfg, &control, ctl, cell, &|_, _| {});
    let (report, mut robot) = match result {
        Ok(x) => x,
        Err(e) => {
            // The plant ends on its own (its tick bound); say why the controller stopped.
            let _ = std::fs::remove_dir_all(&scratch);
            return Err(e);
        }
    };
    let (mut grasps, mut pushes, mut guard_stops) = (0u64, 0u64, 0u64);
    for out in &report.outcomes {
        match out.kind {
            OutcomeKind::GuardStop => guard_stops += 1,
            OutcomeKind::Executed | OutcomeKind::TableCollision
                if out.primitive == primitives::PrimitiveKind::Grasp =>
            {
                grasps += 1
            }
            OutcomeKind::Executed | OutcomeKind::TableCollision => pushes += 1,
            _ => {}
        }
    }
    let started = report.outcomes.len() as u64;
    robot.bye()?;
    let run = match plant {
        PlantEnd::Process(child) => child.finish()?,
        PlantEnd::Thread(t) => t
            .join()
            .map_err(|_| Error::invalid("bench hil", "the plant thread panicked"))??,
    };
    let _ = std::fs::remove_dir_all(&scratch);
    let plant_rep = run
        .realtime_report
        .ok_or_else(|| Error::invalid("bench hil", "the plant ran in lockstep"))?;
    let r = &robot;
    let mut jit = r.jitter_us.clone();
    jit.sort_by(f64::total_cmp);
    let stall_s = r
        .stall_window()
        .map(|(a, b)| (a.as_secs_f64(), b.as_secs_f64()));
    Ok(HilReport {
        seconds: o.seconds,
        faults: o.faults,
        rtt_us_p50: run.rtt_us_p50,
        rtt_us_p99: run.rtt_us_p99,
        rtt_us_p999: run.rtt_us_p999,
        jitter_us_p99: percentile(&jit, 0.99),
        missed_periods: r.missed_periods,
        late_periods: r.late_periods,
        dropped: r.dropped,
        dropped_at_plant: plant_rep.dropped,
        guard_stops,
        grasps_completed: grasps,
        pushes_completed: pushes,
        primitives_started: started,
        controller_stalls: r.stalls,
        plant_holds: plant_rep.holds,
        plant_hold_ticks: plant_rep.hold_ticks,
        limit_violations: plant_rep.limit_violations,
        max_limit_excursion_rad: plant_rep.max_limit_excursion_rad,
        controller_realtime: controller_rt,
        plant_realtime: run.realtime,
        plant_process: o.plant_exe.is_some(),
        stall_s: stall_s.or(plant_rep.stall_s),
        rtt_series: run.rtt_series,
        plant: plant_rep,
    })
}

/// Round-trip latency over time (the plot helper), with the stall window when there was one.
pub fn plot(rep: &HilReport, path: &std::path::Path) -> Result<()> {
    let step = (rep.rtt_series.len() / 4000).max(1);
    let mut series = vec![crate::plot::Series {
        name: "round trip, µs".into(),
        points: rep.rtt_series.iter().step_by(step).copied().collect(),
    }];
    if let Some((a, b)) = rep.stall_s {
        let top = rep.rtt_us_p999.max(1.0);
        series.push(crate::plot::Series {
            name: "stall injected".into(),
            points: vec![(a, 0.0), (a, top), (b, top), (b, 0.0)],
        });
    }
    crate::plot::lines(
        path,
        &crate::plot::Labels {
            title: "HIL link: command → state round trip",
            x: "time, s",
            y: "round trip, µs",
        },
        &series,
        None,
        (900, 420),
    )
}
