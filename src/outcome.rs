//! What an executed action did, in the terms every layer shares: which primitive ran, how the
//! controller ended it, and what the robot could tell afterwards. It sits below `control/`,
//! `policy/` and the environment, so that a policy hears outcomes without importing the MDP.

use serde::{Deserialize, Serialize};

/// Which primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PrimitiveKind {
    Push,
    Grasp,
}

/// How the controller ended a primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutcomeKind {
    /// Every step ran.
    Executed,
    /// IK or a Cartesian line failed; the arm went home.
    Unreachable,
    /// Ran, but the arm touched the table.
    TableCollision,
    /// The guard stopped the arm.
    GuardStop,
    /// The arm was held back (an obstacle: its following error passed
    /// `control.max_following_error_rad`); it stopped where it was, opened, rose and went home.
    Blocked,
    /// The run's tick budget ended it.
    Interrupted,
}

/// What one environment step did, as the robot itself can tell it (grasp success from the
/// gripper, scene change from the OpenCV difference) plus the objects that left.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct StepOutcome {
    pub primitive: PrimitiveKind,
    /// For grasps: whether the gripper held something after lifting.
    pub grasped: Option<bool>,
    /// For grasps carried to the bin: whether the gripper's gap still said held at the end of
    /// the carry, before the release (the robot's own view of a drop during the carry).
    pub held_at_bin: Option<bool>,
    /// Whether the depth heightmap changed (DESIGN.md push-change test).
    pub changed: bool,
    pub changed_pixels: u64,
    /// How much of the scene's footprint left the heightmap (`Change::vanished_pixels`).
    pub vanished_pixels: u64,
    /// How the controller ended the primitive.
    pub kind: OutcomeKind,
    /// Why the controller cut it short, if it did.
    pub detail: Option<String>,
    /// Ticks the primitive took.
    pub ticks: u64,
    /// Objects carried to the bin during this step.
    pub binned: Vec<String>,
    /// Objects that left the workspace or fell off the table during this step ("name (reason)").
    pub gone: Vec<String>,
    /// Objects left in the workspace.
    pub objects_left: usize,
}
