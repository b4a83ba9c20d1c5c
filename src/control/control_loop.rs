//! The one control loop (DESIGN.md "The control loop"): the servo task every tick, the
//! decision task sensed at tick T and applied at T + L, and the primitives it chooses. Every
//! user runs through it — the `control` command's scripted runs, the environment behind `eval`
//! and `demo`, and the trainer — so the robot that is evaluated is the one the controller
//! binary drives.
//!
//! The decision task is split in two: [`DecisionTask::sense`] reads what the robot's sensors
//! see at tick T on the loop's thread (a camera frame, never the simulator's state later), and
//! [`DecisionTask::decide`] turns that frame into a decision anywhere — inline, or on a worker
//! thread while the servo task holds the arm. Because the frame is taken at T and the result is
//! applied at T + L whatever the wall clock did, the trajectory is the same bit for bit in
//! every mode, as long as a real-time decision is not late.

use serde::{Deserialize, Serialize};

use super::controller::{Controller, Outcome};
use super::primitives::Program;
use super::Robot;
use crate::error::{Error, Result};

/// How the decision task runs beside the servo task.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DecisionMode {
    /// On the loop's thread, then the arm holds until T + L (simulation).
    #[default]
    Inline,
    /// On a worker thread while the servo task holds the arm until T + L; the loop then waits
    /// for the result (simulation: the same trajectory as `inline`, the work overlapped).
    Worker,
    /// Ticks paced to the wall clock, the decision on a worker thread; a result not ready at
    /// T + L is late: the arm keeps holding, the lateness is counted, the action starts when
    /// it is ready.
    RealTime,
}

/// The decision task: what is sensed at the request tick, and what is decided from it.
pub trait DecisionTask<R: Robot> {
    /// What the sensors deliver at tick T (sent to the worker thread).
    type Frame: Send;
    /// What is decided (sent back).
    type Decision: Send;
    /// Reads the sensors at the request tick, on the loop's thread.
    fn sense(&mut self, ctl: &Controller<R>) -> Result<Self::Frame>;
    /// Decides from the frame; runs inline or on the worker thread.
    fn decide(&mut self, frame: Self::Frame) -> Result<Self::Decision>;
}

/// A decision and when it was asked for and applied.
#[derive(Clone, Debug)]
pub struct Decided<T> {
    pub decision: T,
    /// Tick T at which the sensors were read.
    pub requested_tick: u64,
    /// Tick at which the decision was applied (T + L, later when a real-time decision was late).
    pub applied_tick: u64,
}

impl<T> Decided<T> {
    /// Ticks from request to application.
    pub fn latency_ticks(&self) -> u64 {
        self.applied_tick - self.requested_tick
    }
}

/// Counts of the decision task.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct DecisionStats {
    /// Decisions applied.
    pub decisions: u64,
    /// Real-time decisions not ready at T + L.
    pub late: u64,
    /// Ticks the late decisions held the arm beyond T + L, summed.
    pub late_ticks: u64,
}

/// Holds the arm until tick `due` or the end of the tick budget (a guard stop while holding
/// still re-arms and keeps holding).
fn hold_until<R: Robot>(ctl: &mut Controller<R>, due: u64) -> Result<()> {
    while ctl.tick < due && !ctl.out_of_ticks() {
        ctl.hold(due - ctl.tick)?;
    }
    Ok(())
}

/// The loop: a controller over a plant, the decision latency and how decisions run.
pub struct ControlLoop<R: Robot> {
    /// The servo task and the primitive executor.
    pub ctl: Controller<R>,
    /// L: ticks from a decision's request to its application.
    pub latency_ticks: u64,
    mode: DecisionMode,
    /// What the decision task did so far.
    pub stats: DecisionStats,
}

impl<R: Robot> ControlLoop<R> {
    /// A loop over `ctl`; `RealTime` starts pacing the ticks to the wall clock.
    pub fn new(mut ctl: Controller<R>, latency_ticks: u64, mode: DecisionMode) -> Self {
        if mode == DecisionMode::RealTime {
            ctl.enable_realtime();
        }
        Self {
            ctl,
            latency_ticks,
            mode,
            stats: DecisionStats::default(),
        }
    }

    /// How decisions run.
    pub fn mode(&self) -> DecisionMode {
        self.mode
    }

    /// The current tick (the loop's one clock).
    pub fn tick(&self) -> u64 {
        self.ctl.tick
    }

    /// Runs the decision task: senses now (tick T), decides (inline or on the worker) while
    /// the arm holds, and returns at T + L (or, late in real time, when the result is ready).
    /// `None` when the run's tick budget ended before T + L.
    pub fn decide<D>(&mut self, task: &mut D) -> Result<Option<Decided<D::Decision>>>
    where
        D: DecisionTask<R> + Send,
    {
        let requested = self.ctl.tick;
        let due = requested + self.latency_ticks;
        let frame = task.sense(&self.ctl)?;
        let decision = match self.mode {
            DecisionMode::Inline => {
                let d = task.decide(frame)?;
                hold_until(&mut self.ctl, due)?;
                d
            }
            DecisionMode::Worker | DecisionMode::RealTime => {
                let ctl = &mut self.ctl;
                let realtime = self.mode == DecisionMode::RealTime;
                std::thread::scope(|s| -> Result<D::Decision> {
                    let worker = s.spawn(move || task.decide(frame));
                    if realtime {
                        // Hold tick by tick until both the latency passed and the result is in.
                        while !(ctl.out_of_ticks() || worker.is_finished() && ctl.tick >= due) {
                            ctl.hold(1)?;
                        }
                    } else {
                        hold_until(ctl, due)?;
                    }
                    worker.join().map_err(|_| Error::Native {
                        lib: "pushgrasp",
                        message: "the decision thread panicked".into(),
                    })?
                })?
            }
        };
        if self.ctl.out_of_ticks() {
            return Ok(None); // the tick budget ended before the decision could be applied
        }
        if self.ctl.tick > due {
            self.stats.late += 1;
            self.stats.late_ticks += self.ctl.tick - due;
        }
        self.stats.decisions += 1;
        Ok(Some(Decided {
            decision,
            requested_tick: requested,
            applied_tick: self.ctl.tick,
        }))
    }

    /// Executes a primitive to its end.
    pub fn execute(&mut self, program: &Program) -> Result<Outcome> {
        self.ctl.run(program)
    }
}
