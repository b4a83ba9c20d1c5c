//! The controller: a fixed-rate servo loop over a [`Robot`] backend (the only way it reaches
//! the arm), a command guard, trajectories, the Robotiq gripper registers, and the push and
//! grasp primitives. No wall-clock reads in control logic; only the optional real-time pacer
//! looks at the clock.

pub mod control_loop;
pub mod controller;
pub mod gripper;
pub mod guard;
pub mod params;
pub mod primitives;
pub mod trajectory;

use crate::error::Result;
pub use control_loop::{ControlLoop, Decided, DecisionMode, DecisionStats, DecisionTask};
pub use controller::{Controller, Outcome, OutcomeKind};
pub use gripper::{GripperCommand, GripperModel};
pub use params::PushClear;

/// What the robot reports each tick.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RobotState {
    /// Arm joint positions, rad.
    pub q: Vec<f64>,
    /// Arm joint velocities, rad/s.
    pub qd: Vec<f64>,
    /// Finger joint positions, m.
    pub fingers: Vec<f64>,
    /// Gap between the finger pads, m.
    pub gripper_gap: f64,
    /// Contact points between the arm and the table.
    pub table_contacts: u32,
}

/// What the controller writes each tick.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Command {
    /// Arm joint position targets, rad.
    pub q: Vec<f64>,
    /// Arm joint velocity feed-forward, rad/s.
    pub qd: Vec<f64>,
    /// Per-finger position target, m.
    pub finger_target: f64,
    /// Finger force limit, N.
    pub finger_force: f64,
}

/// A plant: the simulated robot, a networked arm or a real one. One state and one command
/// are exchanged per tick.
pub trait Robot {
    /// Arm degrees of freedom.
    fn dof(&self) -> usize;
    /// Reads the current state into `state` (its vectors are pre-sized by the caller).
    fn read(&mut self, state: &mut RobotState) -> Result<()>;
    /// Sends a command for the next period.
    fn write(&mut self, command: &Command) -> Result<()>;
    /// Advances one period (the simulated plant steps its physics once).
    fn tick(&mut self) -> Result<()>;
    /// A primitive's step `name` begins (`"end"` after its last). The simulated plant logs, at
    /// debug level, each object that moved more than 1 cm during the step before
    /// (`RUST_LOG=pushgrasp::plant=debug`): where the objects that are lost leave.
    fn step_started(&mut self, _name: &str) {}
}
