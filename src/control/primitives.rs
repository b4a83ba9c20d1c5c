//! The push and 6-DoF grasp primitives as programs of steps the controller executes.

use nalgebra::{Isometry3, Translation3, Vector3};
use serde::Serialize;

use super::gripper::GripperCommand;
use crate::config::ControlConfig;
use crate::robot::reach::grasp_frame;

/// One step of a primitive.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// Joint move to the IK solution of a tool pose.
    JointToPose(Isometry3<f64>),
    /// As `JointToPose`, at this fraction of the planned speed (carrying an object).
    JointToPoseScaled(Isometry3<f64>, f64),
    /// Joint move to joint values.
    JointTo(Vec<f64>),
    /// Straight line of the tool.
    LineTo(Isometry3<f64>),
    /// Joint move to the first reachable of these poses (high waypoints first).
    JointToFirst(Vec<Isometry3<f64>>),
    /// Straight line to the first reachable of these poses; none reachable = stay.
    LineToFirst(Vec<Isometry3<f64>>),
    /// Set the gripper registers and hold for this many ticks.
    Gripper(GripperCommand, u64),
    /// Record whether the gripper holds something; skip to `on_failure` when it does not.
    CheckGrasp,
}

/// A primitive: its steps, and what to do when a grasp check fails.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    pub kind: PrimitiveKind,
    pub steps: Vec<Step>,
    pub on_failure: Vec<Step>,
}

/// Which primitive.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "lowercase")]
pub enum PrimitiveKind {
    Push,
    Grasp,
}

/// Waypoint heights from `top` down toward `low` (the last is `low` itself): near the base the
/// arm cannot rise as high.
fn heights(top: f64, low: f64) -> impl Iterator<Item = f64> {
    [top, (top + low) / 2.0, low]
        .into_iter()
        .filter(move |h| *h >= low)
}

/// The tool pose for pushing: fingers down, closing axis across the push direction, with the
/// sign nearer `natural` (the arm's closing axis at rest), so the wrist never turns half a turn.
fn push_pose(x: f64, y: f64, z: f64, theta: f64, natural: &Vector3<f64>) -> Isometry3<f64> {
    let mut c = Vector3::new(-theta.sin(), theta.cos(), 0.0);
    if c.dot(natural) < 0.0 {
        c = -c;
    }
    grasp_frame([x, y, z], -Vector3::z(), c)
}

/// The same parallel-jaw grasp turned half a turn about its approach when that brings its
/// closing axis nearer `natural` (a two-finger pinch is symmetric).
pub fn prefer_closing(pose: &Isometry3<f64>, natural: &Vector3<f64>) -> Isometry3<f64> {
    let c = pose.rotation * Vector3::y();
    if c.dot(natural) < -1e-9 {
        let a = pose.rotation * Vector3::x_axis();
        let flip = nalgebra::UnitQuaternion::from_axis_angle(&a, std::f64::consts::PI);
        Isometry3::from_parts(pose.translation, flip * pose.rotation)
    } else {
        *pose
    }
}

/// A push (DESIGN.md "Conventions"): gripper closed, fingertips lowered at (x, y) to
/// `surface` + clearance (never below the table), 0.10 m along θ at constant height, retract.
/// `tip_below_tcp` is how far the fingertips reach past the tool frame along the approach.
pub fn push(
    x: f64,
    y: f64,
    theta: f64,
    surface: f64,
    tip_below_tcp: f64,
    home: &[f64],
    natural: &Vector3<f64>,
    c: &ControlConfig,
) -> Program {
    let z = surface.max(0.0) + c.push_clearance_m + tip_below_tcp;
    let (dx, dy) = (theta.cos() * c.push_length_m, theta.sin() * c.push_length_m);
    Program {
        kind: PrimitiveKind::Push,
        steps: vec![
            Step::Gripper(GripperCommand::CLOSE, 200),
            Step::JointToFirst(
                heights(c.transfer_height_m, z + c.push_approach_m)
                    .map(|h| push_pose(x, y, h, theta, natural))
                    .collect(),
            ),
            Step::LineTo(push_pose(x, y, z + c.push_approach_m, theta, natural)),
            Step::LineTo(push_pose(x, y, z, theta, natural)),
            Step::LineTo(push_pose(x + dx, y + dy, z, theta, natural)),
            Step::LineTo(push_pose(
                x + dx,
                y + dy,
                z + c.push_approach_m,
                theta,
                natural,
            )),
            Step::JointTo(home.to_vec()),
        ],
        on_failure: vec![],
    }
}

/// A 6-DoF grasp: open to `width` + 2 cm, to the pre-grasp (0.10 m back along the approach),
/// in along the approach, close with the force limit, lift 0.15 m, check the gap; if held,
/// carry to the bin and open; then home.
pub fn grasp(
    pose: &Isometry3<f64>,
    width: f64,
    home: &[f64],
    bin_pose: &Isometry3<f64>,
    natural: &Vector3<f64>,
    gripper: &super::GripperModel,
    c: &ControlConfig,
) -> Program {
    let pose = &prefer_closing(pose, natural);
    let approach = pose.rotation * Vector3::x();
    let pre = Translation3::from(-approach * c.pregrasp_m) * pose;
    // Come down onto the pre-grasp from above, so the joint move never sweeps through clutter.
    let raise =
        |p: &Isometry3<f64>, h: f64| Translation3::new(0.0, 0.0, h - p.translation.vector.z) * p;
    let above_pre: Vec<Isometry3<f64>> = heights(c.transfer_height_m, pre.translation.vector.z)
        .map(|h| raise(&pre, h))
        .collect();
    let lift = Translation3::new(0.0, 0.0, c.lift_m) * pose;
    let transfer: Vec<Isometry3<f64>> = heights(c.transfer_height_m, lift.translation.vector.z)
        .map(|h| raise(&lift, h))
        .collect();
    let open = GripperCommand {
        position: gripper.position_for(width + 0.02),
        ..GripperCommand::OPEN
    };
    Program {
        kind: PrimitiveKind::Grasp,
        steps: vec![
            Step::Gripper(open, 150),
            Step::JointToFirst(above_pre),
            Step::LineTo(pre),
            Step::LineTo(*pose),
            Step::Gripper(GripperCommand::CLOSE, c.close_ticks),
            Step::LineTo(lift),
            Step::CheckGrasp,
            Step::LineToFirst(transfer.clone()),
            Step::JointToPoseScaled(*bin_pose, c.carry_speed_scale),
            Step::Gripper(GripperCommand::OPEN, 300),
            Step::JointTo(home.to_vec()),
        ],
        on_failure: vec![
            Step::Gripper(GripperCommand::OPEN, 200),
            Step::LineToFirst(transfer),
            Step::JointTo(home.to_vec()),
        ],
    }
}
