//! The push and 6-DoF grasp primitives as programs of steps the controller executes.

use nalgebra::{Isometry3, Translation3, Vector3};

use super::gripper::GripperCommand;
use crate::config::ControlConfig;
use crate::robot::reach::grasp_frame;

/// One step of a primitive.
#[derive(Clone, Debug, PartialEq)]
pub enum Step {
    /// Joint move to the IK solution of a tool pose.
    JointToPose(Isometry3<f64>),
    /// Carry what the hand holds to the bin pose at this fraction of the planned speed, by a
    /// joint move to it; with `level`, first tried level and turned as the hand is (see
    /// `Controller`'s carry).
    Carry {
        bin: Isometry3<f64>,
        scale: f64,
        level: bool,
    },
    /// Joint move to joint values, with nothing in the hand (`control.free_profile`).
    JointTo(Vec<f64>),
    /// Home from over the clutter: a line straight up as far as the arm can (to the transfer
    /// height, or less near the base), then the joint move to these joint values — by a
    /// posture straight above at the transfer height where the direct move would sweep the
    /// tool low across the table — so the arm passes over what is on the table, not through
    /// it.
    Home(Vec<f64>),
    /// Straight line of the tool.
    LineTo(Isometry3<f64>),
    /// A push's stroke: a straight line in contact with what it pushes, timed by
    /// `control.push_profile`.
    Stroke(Isometry3<f64>),
    /// Joint move to the first reachable of these poses (high waypoints first), with nothing in
    /// the hand (`control.free_profile`).
    JointToFirst(Vec<Isometry3<f64>>),
    /// Onto a pre-grasp from above: a joint move (`control.free_profile`) to the first of
    /// `above` from which a free line (at `control.free_line_speed_m_s` and
    /// `free_line_accel_m_s2`) reaches `to`, then that line; none = unreachable.
    Descend {
        above: Vec<Isometry3<f64>>,
        to: Isometry3<f64>,
    },
    /// Straight line to the first reachable of these poses; none reachable = stay.
    LineToFirst(Vec<Isometry3<f64>>),
    /// Up to the first height the arm reaches, highest first: at height `k`, a line to
    /// `lines[k]`, else a joint move to the first of `joints[k]` whose IK solution the arm
    /// reaches rising and without swinging sideways while low (from a posture near its joint
    /// limits, where lines fail); none at any height = stay. A joint move to the top is
    /// preferred to a line halfway: a held object carried low sweeps the clutter.
    RiseTo {
        lines: Vec<Isometry3<f64>>,
        joints: Vec<Vec<Isometry3<f64>>>,
    },
    /// Set the gripper registers and hold for this many ticks.
    Gripper(GripperCommand, u64),
    /// Record whether the gripper holds something; skip to `on_failure` when it does not.
    CheckGrasp,
    /// Record whether the fingers' gap still says held (at the end of the carry, before the
    /// release): read at once, no ticks spent and no skip.
    CheckHeld,
    /// Open fully and hold until the fingers are open (their gap within
    /// [`RELEASED_WITHIN_M`] of the full aperture), at most this many ticks: a grasp that ends
    /// over the bin moves on only once it has let go.
    Release(u64),
}

/// How near the full aperture the fingers' gap must be for [`Step::Release`] to end, m.
pub const RELEASED_WITHIN_M: f64 = 0.005;

impl Step {
    /// The step's kind, for logs.
    pub fn name(&self) -> &'static str {
        match self {
            Step::JointToPose(_) => "joint_to_pose",
            Step::Carry { .. } => "carry",
            Step::JointTo(_) => "joint_to",
            Step::Home(_) => "home",
            Step::LineTo(_) => "line_to",
            Step::Stroke(_) => "stroke",
            Step::JointToFirst(_) => "joint_to_first",
            Step::Descend { .. } => "descend",
            Step::LineToFirst(_) => "line_to_first",
            Step::RiseTo { .. } => "rise",
            Step::Gripper(..) => "gripper",
            Step::CheckGrasp => "check_grasp",
            Step::CheckHeld => "check_held",
            Step::Release(_) => "release",
        }
    }
}

/// A primitive: its steps, and what to do when a grasp check fails.
#[derive(Clone, Debug, PartialEq)]
pub struct Program {
    pub kind: PrimitiveKind,
    pub steps: Vec<Step>,
    pub on_failure: Vec<Step>,
}

pub use crate::outcome::PrimitiveKind;

/// Waypoint heights from `top` down toward `low` (the last is `low` itself): near the base the
/// arm cannot rise as high.
fn heights(top: f64, low: f64) -> impl Iterator<Item = f64> {
    [top, (top + low) / 2.0, low]
        .into_iter()
        .filter(move |h| *h >= low)
}

/// Heights from `top` down to `low` every [`DESCENT_STEP_M`] (the last is `low` itself): the
/// highest the arm reaches above a pre-grasp, which near its base is well below `top`.
fn descent_heights(top: f64, low: f64) -> impl Iterator<Item = f64> {
    let n = ((top - low) / DESCENT_STEP_M).ceil().max(0.0) as usize;
    (0..n)
        .map(move |k| top - k as f64 * DESCENT_STEP_M)
        .chain(std::iter::once(low))
}

/// Spacing of the heights a grasp's descent tries, m.
const DESCENT_STEP_M: f64 = 0.025;

/// `pose` turned by `fraction` of the least rotation that points its approach (x) straight
/// down, about its own position.
pub(crate) fn turned_down(pose: &Isometry3<f64>, fraction: f64) -> Isometry3<f64> {
    // Untouched, not turned by a rounding error's worth through the slerp.
    if fraction == 0.0 {
        return *pose;
    }
    let approach = pose.rotation * Vector3::x();
    let full = nalgebra::UnitQuaternion::rotation_between(&approach, &-Vector3::z())
        .unwrap_or_else(nalgebra::UnitQuaternion::identity);
    let turn = nalgebra::UnitQuaternion::identity().slerp(&full, fraction);
    Isometry3::from_parts(pose.translation, turn * pose.rotation)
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

/// Where and which way a push starts (world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PushStart {
    /// Start position on the table, m.
    pub x: f64,
    pub y: f64,
    /// Direction, rad counter-clockwise about +z from +x.
    pub theta: f64,
    /// The surface the fingertips come down to, m (`env::push_start`).
    pub surface: f64,
    /// The stroke's length, m (`ControlConfig::stroke_length`).
    pub length: f64,
}

/// A push (DESIGN.md "Conventions"): gripper closed, fingertips lowered at (x, y) to
/// `surface` + clearance (never below the table), `length` along θ at constant height, retract.
/// `tip_below_tcp` is how far the fingertips reach past the tool frame along the approach;
/// `rest` is the posture it ends in ([`super::Controller::rest`]).
pub fn push(
    start: &PushStart,
    tip_below_tcp: f64,
    rest: &[f64],
    natural: &Vector3<f64>,
    c: &ControlConfig,
) -> Program {
    let PushPoses {
        above,
        down,
        end,
        retreat,
    } = push_poses(start, tip_below_tcp, natural, c);
    Program {
        kind: PrimitiveKind::Push,
        steps: vec![
            Step::Gripper(GripperCommand::CLOSE, 200),
            Step::JointToFirst(above),
            Step::LineTo(down),
            Step::Stroke(end),
            Step::LineToFirst(retreat),
            Step::Home(rest.to_vec()),
        ],
        on_failure: vec![],
    }
}

/// The poses [`push`] moves through: the approach poses it tries in turn (the transfer height
/// first, lower near the base), the start at the stroke's height, the stroke's end, and the
/// retreat heights above the end it tries in turn.
pub struct PushPoses {
    pub above: Vec<Isometry3<f64>>,
    pub down: Isometry3<f64>,
    pub end: Isometry3<f64>,
    pub retreat: Vec<Isometry3<f64>>,
}

/// The heights above a push's stroke height `z` its approach tries after the transfer
/// height, and its retreat tries (highest first).
fn push_approach_heights(z: f64, c: &ControlConfig) -> impl Iterator<Item = f64> {
    std::iter::once(z + c.push_approach_m).chain(push_approach_low(z, c))
}

/// [`PushPoses`] of a push from `start` (arguments as [`push`]).
pub fn push_poses(
    start: &PushStart,
    tip_below_tcp: f64,
    natural: &Vector3<f64>,
    c: &ControlConfig,
) -> PushPoses {
    let PushStart {
        x,
        y,
        theta,
        surface,
        length,
    } = *start;
    let z = surface.max(0.0) + c.push_clearance_m + tip_below_tcp;
    let (dx, dy) = (theta.cos() * length, theta.sin() * length);
    PushPoses {
        above: heights(c.transfer_height_m, z + c.push_approach_m)
            .chain(push_approach_low(z, c))
            .map(|h| push_pose(x, y, h, theta, natural))
            .collect(),
        down: push_pose(x, y, z, theta, natural),
        end: push_pose(x + dx, y + dy, z, theta, natural),
        retreat: push_approach_heights(z, c)
            .map(|h| push_pose(x + dx, y + dy, h, theta, natural))
            .collect(),
    }
}

/// The closing direction a push runs with: `natural`, or its opposite when only that one is
/// [`push_reachable`] (a closed gripper pushes the same either way round).
pub fn push_closing(
    kin: &crate::robot::Kinematics,
    start: &PushStart,
    tip_below_tcp: f64,
    natural: &Vector3<f64>,
    c: &ControlConfig,
) -> Vector3<f64> {
    if !push_reachable(kin, start, tip_below_tcp, natural, c)
        && push_reachable(kin, start, tip_below_tcp, &-natural, c)
    {
        -natural
    } else {
        *natural
    }
}

/// Whether the controller can run [`push`] (closing along `natural`) to the stroke's end: the
/// first approach pose it tries that has an IK solution (solved as the controller solves it),
/// and from there coarse lines down to the start and along the stroke. A policy's choice is
/// checked with it before it is executed (`env::executable_choice`).
pub fn push_executable(
    kin: &crate::robot::Kinematics,
    start: &PushStart,
    tip_below_tcp: f64,
    natural: &Vector3<f64>,
    c: &ControlConfig,
) -> bool {
    let poses = push_poses(start, tip_below_tcp, natural, c);
    push_lines_reach(kin, &poses.above, &kin.ik, &poses)
}

/// Whether from the first of `approaches` with an IK solution (`opts`) coarse lines reach
/// down to the push's start and along its stroke.
fn push_lines_reach(
    kin: &crate::robot::Kinematics,
    approaches: &[Isometry3<f64>],
    opts: &crate::robot::IkOptions,
    poses: &PushPoses,
) -> bool {
    let Some(q) = approaches.iter().find_map(|p| kin.ik(p, opts).ok()) else {
        return false;
    };
    kin.line_reachable(&q, &poses.down)
        .and_then(|q| kin.line_reachable(&q, &poses.end))
        .is_some()
}

/// Approach heights below the usual one, for pushes near the base (where the wrist cannot be
/// as high above the tool).
fn push_approach_low(z: f64, c: &ControlConfig) -> [f64; 2] {
    [z + c.push_approach_m / 2.0, z + c.push_approach_m / 4.0]
}

/// The lift heights a grasp tries, highest first (near the base the arm cannot lift as far).
pub fn lift_heights(lift: f64) -> [f64; 3] {
    [lift, lift * 2.0 / 3.0, lift * 0.4]
}

/// Whether the arm can execute [`push`] with these arguments: the pose above the start has an
/// IK solution, and lines reach down to the start and along the push without an IK branch
/// jump (a coarse version of the controller's lines, for choosing between the two closing
/// signs and for policies that avoid pushes the arm cannot make).
pub fn push_reachable(
    kin: &crate::robot::Kinematics,
    start: &PushStart,
    tip_below_tcp: f64,
    natural: &Vector3<f64>,
    c: &ControlConfig,
) -> bool {
    let poses = push_poses(start, tip_below_tcp, natural, c);
    let opts = crate::robot::IkOptions {
        restarts: 2,
        ..kin.ik
    };
    // The approach heights below the transfer height's (the last three of `above`).
    let low = &poses.above[poses.above.len().saturating_sub(3)..];
    push_lines_reach(kin, low, &opts, &poses)
}

/// A 6-DoF grasp at `pose` as given (callers choose between its two symmetric forms, e.g.
/// with [`prefer_closing`]): open to `width` + 2 cm, to the pre-grasp (0.10 m back along the
/// approach), in along the approach, close with the force limit, lift 0.15 m (or less where
/// the arm cannot), check the gap; if held, carry to the bin and open (then home with
/// `home_after_grasp`, where `rest` is home); if not, open and go to `rest`
/// ([`super::Controller::rest`]).
pub fn grasp(
    pose: &Isometry3<f64>,
    width: f64,
    rest: &[f64],
    bin_pose: &Isometry3<f64>,
    gripper: &super::GripperModel,
    c: &ControlConfig,
) -> Program {
    let approach = pose.rotation * Vector3::x();
    let pre = Translation3::from(-approach * c.pregrasp_m) * pose;
    let raise =
        |p: &Isometry3<f64>, h: f64| Translation3::new(0.0, 0.0, h - p.translation.vector.z) * p;
    // Come down onto the pre-grasp from above, so the joint move never sweeps through clutter:
    // at the transfer height with the grasp's orientation, else turned halfway or all the way
    // to pointing down (a tilted hand often cannot be that high; the line down turns it back),
    // and only then lower; the pre-grasp itself, as it is, is the last resort.
    let (turns, low) = ([0.0, 0.5, 1.0], pre.translation.vector.z);
    let above_pre: Vec<Isometry3<f64>> = descent_heights(c.transfer_height_m, low)
        .flat_map(|h| turns.iter().map(move |f| (h, *f)))
        .filter(|(h, f)| *h > low || *f == 0.0)
        .map(|(h, f)| raise(&turned_down(&pre, f), h))
        .collect();
    let lifts: Vec<Isometry3<f64>> = lift_heights(c.lift_m)
        .iter()
        .map(|h| Translation3::new(0.0, 0.0, *h) * pose)
        .collect();
    let lift = lifts[0];
    // Rise to the transfer height (or `carry_clearance_m` above the grasp, if higher) before
    // carrying: straight up holding the grasp's orientation, else turning toward the bin
    // pose's on the way up (a tilted grasp often cannot rise far as it is), else by a joint
    // move, else stay. A grasp that held nothing rises to the transfer height only. A grasp
    // so high that the clearance takes it above the transfer height may hold an object
    // hanging as far below the pads: it is also carried level (a lower one keeps the joint
    // move to the bin pose: carried level, small slippery blocks fell out more often —
    // docs/decisions.md "A held object is carried level").
    let clear = pose.translation.vector.z + c.carry_clearance_m;
    let tall = clear > c.transfer_height_m;
    let z = lift.translation.vector.z;
    let rise_to = |top: f64| -> Vec<f64> { heights(top, z).filter(|h| *h > z + 1e-6).collect() };
    let raised =
        |hs: &[f64]| -> Vec<Isometry3<f64>> { hs.iter().map(|h| raise(&lift, *h)).collect() };
    let up = rise_to(c.transfer_height_m.max(clear));
    let transfer = raised(&up);
    // Checked after the rise (`check_after_rise`), a failed grasp is already up there.
    let empty_rise = if c.check_after_rise {
        transfer.clone()
    } else {
        raised(&rise_to(c.transfer_height_m))
    };
    let turned = Isometry3::from_parts(lift.translation, bin_pose.rotation);
    let rise = Step::RiseTo {
        lines: transfer.clone(),
        joints: transfer
            .iter()
            .zip(&up)
            .map(|(t, h)| vec![*t, raise(&turned, *h)])
            .collect(),
    };
    let open = GripperCommand {
        position: gripper.position_for(width + 2.0 * crate::grasp::sampler::OPEN_MARGIN),
        ..GripperCommand::OPEN
    };
    Program {
        kind: PrimitiveKind::Grasp,
        steps: vec![
            Step::Gripper(open, 150),
            Step::Descend {
                above: above_pre,
                to: pre,
            },
            Step::LineTo(*pose),
            Step::Gripper(
                GripperCommand {
                    speed: c.close_speed,
                    ..GripperCommand::CLOSE
                },
                c.close_ticks,
            ),
            Step::LineToFirst(lifts),
        ]
        .into_iter()
        .chain(if c.check_after_rise {
            vec![rise, Step::CheckGrasp]
        } else {
            vec![Step::CheckGrasp, rise]
        })
        .chain([
            Step::Carry {
                bin: *bin_pose,
                scale: c.carry_speed_scale,
                level: tall,
            },
            Step::CheckHeld,
            if c.home_after_grasp {
                Step::Gripper(GripperCommand::OPEN, c.release_ticks)
            } else {
                Step::Release(c.release_ticks)
            },
        ])
        .chain(c.home_after_grasp.then(|| Step::JointTo(rest.to_vec())))
        .collect(),
        on_failure: vec![
            Step::Gripper(GripperCommand::OPEN, 200),
            Step::LineToFirst(empty_rise),
            Step::Home(rest.to_vec()),
        ],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The steps of a 5 cm top-down grasp at the workspace centre, home at all-zero joints.
    fn grasp_steps(c: &ControlConfig) -> Vec<Step> {
        let pose = crate::robot::reach::top_down([-0.5, 0.0, 0.03], 0.0);
        let bin = crate::robot::reach::top_down([-0.12, -0.25, 0.25], 0.0);
        let gripper = super::super::GripperModel::default();
        grasp(&pose, 0.05, &[0.0; 7], &bin, &gripper, c).steps
    }

    #[test]
    fn the_grasp_check_comes_after_the_lift_or_after_the_rise_the_held_check_after_the_carry() {
        let order = |check_after_rise: bool| {
            let c = ControlConfig {
                check_after_rise,
                ..ControlConfig::default()
            };
            let names: Vec<&str> = grasp_steps(&c).iter().map(Step::name).collect();
            let at = |n: &str| names.iter().position(|s| *s == n).unwrap();
            assert_eq!(at("check_held"), at("carry") + 1);
            (
                at("line_to_first"),
                at("check_grasp"),
                at("rise"),
                at("carry"),
            )
        };
        let (lift, check, rise, carry) = order(false);
        assert!(lift < check && check < rise && rise < carry);
        let (lift, check, rise, carry) = order(true);
        assert!(lift < rise && rise < check && check < carry);
    }

    #[test]
    fn a_grasp_ends_home_after_a_fixed_release_or_over_the_bin_once_let_go() {
        let steps = |home_after_grasp: bool| {
            grasp_steps(&ControlConfig {
                home_after_grasp,
                release_ticks: 700,
                ..ControlConfig::default()
            })
        };
        let home = steps(true);
        assert_eq!(
            home[home.len() - 2..],
            [
                Step::Gripper(GripperCommand::OPEN, 700),
                Step::JointTo(vec![0.0; 7])
            ]
        );
        let bin = steps(false);
        let last = &bin[bin.len() - 3..];
        assert_eq!(last[0].name(), "carry");
        assert_eq!(last[1], Step::CheckHeld);
        assert_eq!(last[2], Step::Release(700));
    }
}
