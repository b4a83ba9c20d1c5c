//! The plant as a process of its own (`pushgrasp plant --listen ADDR`): the simulated iiwa in a
//! seeded scene behind the UDP link, free-running at real time or in lockstep, ending on the
//! controller's goodbye (or its tick bound, or an idle link), with its cameras and operator on
//! the cell channel (TCP, the same address: `hil::cell`). It announces its address as the
//! first line of stdout (`{"listening": "127.0.0.1:PORT"}`) and ends with one JSON line of what
//! it saw ([`PlantRun`]); [`spawn`] and [`PlantProcess::finish`] are the controller's side.

use serde::{Deserialize, Serialize};
use std::io::{BufRead, BufReader};
use std::net::{SocketAddr, UdpSocket};
use std::path::Path;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::Duration;

use super::faults::FaultConfig;
use super::link::{serve_lockstep_with, serve_realtime, PlantOptions, PlantReport, RealtimeReport};
use super::rt::{try_realtime, RealTime};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::plant::{robot_setup, SimPlant};

/// How the plant process runs.
#[derive(Clone, Debug)]
pub struct PlantSpec {
    /// Objects of the seeded test-set scene (the config's master seed); 0: an empty table
    /// (the controller sets scenes up over the cell channel).
    pub objects: usize,
    /// One tick per command received (reproducible), instead of free-running at real time.
    pub lockstep: bool,
    /// Free-running: hold the arm after this many periods without a valid command.
    pub timeout_periods: u64,
    /// Free-running: stop after this many seconds even without a goodbye.
    pub seconds: f64,
    pub faults: FaultConfig,
    /// Ask for SCHED_FIFO, locked memory and a pinned CPU.
    pub realtime: bool,
}

/// What the plant process saw (its last line of stdout).
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct PlantRun {
    pub listen: String,
    pub lockstep: bool,
    /// Lockstep: the link's counts.
    pub lockstep_report: Option<PlantReport>,
    /// Free-running: periods, holds, limits, faults.
    pub realtime_report: Option<RealtimeReport>,
    pub realtime: RealTime,
    /// Round trip (state sent → the command answering it received), µs, free-running only.
    pub rtt_us_p50: f64,
    pub rtt_us_p99: f64,
    pub rtt_us_p999: f64,
    /// (s, µs) round trips, at most 4000 evenly taken (for the plot).
    pub rtt_series: Vec<(f64, f64)>,
}

/// Serves the plant on `sock`; `announce` is told the address before the first period.
pub fn serve(
    cfg: &Config,
    spec: &PlantSpec,
    sock: &UdpSocket,
    announce: &mut dyn FnMut(SocketAddr),
) -> Result<PlantRun> {
    spec.faults.validate()?;
    let (model, _) = robot_setup(cfg)?;
    let world = if spec.objects == 0 {
        crate::sim::World::new(&cfg.sim)?
    } else {
        crate::bench::settled_scene(cfg, spec.objects)?
    };
    let mut plant = SimPlant::new(world, &model, cfg, &cfg.robot.home)?;
    let addr = sock
        .local_addr()
        .map_err(|e| Error::invalid("plant", e.to_string()))?;
    // The cell channel (cameras, operator) on the same address, over TCP.
    let (_cell, mut jobs) = super::cell::open(addr, cfg, spec.lockstep)?;
    let mut between = |p: &mut SimPlant| jobs.serve(p);
    announce(addr);
    let mut run = PlantRun {
        listen: addr.to_string(),
        lockstep: spec.lockstep,
        ..Default::default()
    };
    if spec.lockstep {
        run.lockstep_report = Some(serve_lockstep_with(
            &mut plant,
            sock,
            Duration::from_secs(20),
            &mut between,
        )?);
        return Ok(run);
    }
    run.realtime = if spec.realtime {
        try_realtime(80, Some(1))
    } else {
        RealTime::default()
    };
    let period = Duration::from_secs_f64(cfg.sim.dt_s);
    let ticks = (spec.seconds / cfg.sim.dt_s).round() as u64;
    let opts = PlantOptions {
        period,
        timeout_periods: spec.timeout_periods,
        ticks: ticks + (30.0 / cfg.sim.dt_s) as u64,
        run: period * ticks as u32,
        faults: spec.faults,
        seed: cfg.seed,
        limits: model.arm_limits(),
    };
    let rep = serve_realtime(&mut plant, sock, &opts, &mut between)?;
    let mut rtt: Vec<f64> = rep.rtt_us.iter().map(|x| x.1).collect();
    rtt.sort_by(f64::total_cmp);
    run.rtt_us_p50 = crate::bench::percentile(&rtt, 0.5);
    run.rtt_us_p99 = crate::bench::percentile(&rtt, 0.99);
    run.rtt_us_p999 = crate::bench::percentile(&rtt, 0.999);
    let step = (rep.rtt_us.len() / 4000).max(1);
    run.rtt_series = rep.rtt_us.iter().step_by(step).copied().collect();
    run.realtime_report = Some(rep);
    Ok(run)
}

/// A plant process started by [`spawn`].
pub struct PlantProcess {
    child: Child,
    stdout: BufReader<ChildStdout>,
    /// Where it listens.
    pub addr: SocketAddr,
}

/// Starts `exe plant --listen 127.0.0.1:0` with `cfg` (written beside `scratch`) and the
/// spec's flags, and waits for its address.
pub fn spawn(exe: &Path, cfg: &Config, spec: &PlantSpec, scratch: &Path) -> Result<PlantProcess> {
    let cfg_path = scratch.join("plant-config.toml");
    let text = toml::to_string(cfg).map_err(|e| Error::invalid("plant config", e.to_string()))?;
    std::fs::write(&cfg_path, text).map_err(|e| Error::io(&cfg_path, e))?;
    let mut cmd = Command::new(exe);
    cmd.arg("--config")
        .arg(&cfg_path)
        .args(["plant", "--listen", "127.0.0.1:0", "--json"])
        .args(["--objects", &spec.objects.to_string()])
        .args(["--seconds", &spec.seconds.to_string()])
        .args(["--timeout-periods", &spec.timeout_periods.to_string()]);
    if spec.lockstep {
        cmd.arg("--lockstep");
    }
    if spec.realtime {
        cmd.arg("--realtime");
    }
    cmd.args(spec.faults.to_args());
    let mut child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .map_err(|e| Error::io(exe, e))?;
    let mut stdout = BufReader::new(child.stdout.take().expect("piped"));
    let mut line = String::new();
    let read = stdout.read_line(&mut line);
    let addr = read
        .ok()
        .and_then(|_| serde_json::from_str::<serde_json::Value>(&line).ok())
        .and_then(|v| v["listening"].as_str().and_then(|a| a.parse().ok()));
    match addr {
        Some(addr) => Ok(PlantProcess {
            child,
            stdout,
            addr,
        }),
        None => {
            let _ = child.kill();
            let status = child.wait().ok();
            Err(Error::invalid(
                "plant process",
                format!("did not announce its address (first line {line:?}, exit {status:?})"),
            ))
        }
    }
}

impl PlantProcess {
    /// Waits for the process to end and reads what it saw.
    pub fn finish(mut self) -> Result<PlantRun> {
        let mut last = String::new();
        let mut line = String::new();
        while self.stdout.read_line(&mut line).unwrap_or(0) > 0 {
            if !line.trim().is_empty() {
                last = std::mem::take(&mut line);
            }
            line.clear();
        }
        let status = self
            .child
            .wait()
            .map_err(|e| Error::invalid("plant process", e.to_string()))?;
        if !status.success() {
            return Err(Error::invalid(
                "plant process",
                format!("exited with {status}"),
            ));
        }
        serde_json::from_str(last.trim()).map_err(|e| {
            Error::invalid(
                "plant process",
                format!("its report is not readable ({e}): {last:?}"),
            )
        })
    }
}
