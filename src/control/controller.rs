//! The servo loop and the primitive executor. Each tick: read the robot state, advance the
//! trajectory, pass the command through the guard, command the gripper, write, let the plant
//! advance one period. The servo tick allocates nothing; trajectories are planned when a step
//! starts. An optional real-time pacer sleeps/spins to each tick's deadline and records jitter
//! and deadline misses — the only wall-clock use, and it never changes what is commanded.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use serde::Serialize;
use std::time::{Duration, Instant};

use super::gripper::{GripperCommand, GripperModel, GripperServo};
use super::guard::{Guard, GuardFault, JointLimits};
use super::primitives::{PrimitiveKind, Program, Step};
use super::trajectory::{Profile, Trajectory};
use super::{Command, Robot, RobotState};
use crate::config::Config;
use crate::error::Result;
use crate::robot::Kinematics;

pub use crate::outcome::OutcomeKind;

/// The finger-stop wait before a grasp check: windows of this many ticks …
const FINGERS_STOP_WINDOW: u64 = 10;
/// … in which the gap changed by less than this, m (free fingers move ≈ 2 mm in a window) …
const FINGERS_STOPPED_M: f64 = 0.0005;
/// … for at most this many ticks.
const FINGERS_STOP_MAX_TICKS: u64 = 300;

/// What a primitive did.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Outcome {
    pub primitive: PrimitiveKind,
    pub kind: OutcomeKind,
    /// Ticks it took.
    pub ticks: u64,
    /// For grasps that reached the check: whether the gripper held something.
    pub grasped: Option<bool>,
    /// Finger gap at the check, m.
    pub gap_m: Option<f64>,
    /// For grasps that reached the end of the carry: whether the fingers' gap still said held
    /// there, before the release.
    pub held_at_bin: Option<bool>,
    /// Ticks with arm–table contact.
    pub table_contact_ticks: u64,
    pub fault: Option<GuardFault>,
    pub detail: Option<String>,
}

/// Wall-time figures of ticks (for reports only).
#[derive(Clone, Debug, Default)]
pub struct TickTimes {
    /// Whole tick (plant step included), µs.
    pub tick_us: Vec<f64>,
    /// The controller's own work, µs.
    pub servo_us: Vec<f64>,
    /// Real time: lateness of each tick's end against its deadline, µs (≥ 0).
    pub jitter_us: Vec<f64>,
    /// Ticks whose work exceeded one period (or, in real time, ended after the deadline).
    pub deadline_misses: u64,
}

struct Pacer {
    period: Duration,
    next: Instant,
}

/// The controller over a plant `R`.
pub struct Controller<R: Robot> {
    pub robot: R,
    pub kin: Kinematics,
    guard: Guard,
    gripper: GripperServo,
    cfg: Config,
    dt: f64,
    home: Vec<f64>,
    /// The rest posture over the bin, solved once on first use (`rest`).
    rest_over_bin: std::cell::OnceCell<Vec<f64>>,
    speed: Vec<f64>,
    accel: Vec<f64>,
    state: RobotState,
    cmd: Command,
    q_cmd: Vec<f64>,
    /// The last target given to the guard: plans start here so the command stream is continuous.
    q_target: Vec<f64>,
    /// The target while holding.
    q_hold: Vec<f64>,
    /// Ticks run.
    pub tick: u64,
    /// FNV-1a over the raw bits of every tick's measured joint positions (determinism checks).
    pub trajectory_hash: u64,
    /// Tick timing, when enabled.
    pub times: Option<TickTimes>,
    pacer: Option<Pacer>,
    table_ticks: u64,
    /// Stop every motion at this tick (runs of exactly T·hz ticks).
    pub stop_at: Option<u64>,
}

impl<R: Robot> Controller<R> {
    /// A controller whose arm starts at rest at `q0`.
    pub fn new(robot: R, kin: Kinematics, cfg: &Config, q0: &[f64]) -> Self {
        let m = kin.model.clone();
        let (lower, upper): (Vec<f64>, Vec<f64>) = m.arm_limits().into_iter().unzip();
        let speed = m.arm_speed_limits();
        let accel = vec![cfg.robot.accel_limit; m.dof()];
        let limits = JointLimits {
            lower,
            upper,
            speed: speed.clone(),
            accel: accel.clone(),
        };
        let dt = cfg.sim.dt_s;
        let n = q0.len();
        let nf = m.fingers.len();
        Self {
            robot,
            guard: Guard::new(limits, dt, q0),
            gripper: GripperServo::new(cfg.gripper),
            cfg: cfg.clone(),
            dt,
            home: cfg.robot.home.clone(),
            rest_over_bin: std::cell::OnceCell::new(),
            speed,
            accel,
            state: RobotState {
                q: vec![0.0; n],
                qd: vec![0.0; n],
                fingers: vec![0.0; nf],
                gripper_gap: 0.0,
                table_contacts: 0,
            },
            cmd: Command {
                q: q0.to_vec(),
                qd: vec![0.0; n],
                finger_target: 0.0,
                finger_force: 0.0,
            },
            q_cmd: q0.to_vec(),
            q_target: q0.to_vec(),
            q_hold: q0.to_vec(),
            kin,
            tick: 0,
            trajectory_hash: 0xcbf2_9ce4_8422_2325,
            times: None,
            pacer: None,
            table_ticks: 0,
            stop_at: None,
        }
    }

    /// Records tick timing from now on (buffers reserved for the tick budget when one is set,
    /// so recording allocates nothing per tick).
    pub fn enable_timing(&mut self) {
        let n = self.stop_at.map_or(0, |s| s.saturating_sub(self.tick)) as usize;
        self.times = Some(TickTimes {
            tick_us: Vec::with_capacity(n),
            servo_us: Vec::with_capacity(n),
            jitter_us: Vec::with_capacity(n),
            deadline_misses: 0,
        });
    }

    /// Paces every tick to real time from now on.
    pub fn enable_realtime(&mut self) {
        let period = Duration::from_secs_f64(self.dt);
        self.pacer = Some(Pacer {
            period,
            next: Instant::now() + period,
        });
    }

    /// The last state read.
    pub fn state(&self) -> &RobotState {
        &self.state
    }

    /// The last guarded joint command.
    pub fn commanded(&self) -> &[f64] {
        &self.q_cmd
    }

    /// The gripper's register model.
    pub fn gripper_model(&self) -> GripperModel {
        self.gripper.model
    }

    /// One servo tick toward `target` (arm joint positions).
    pub fn servo_tick(&mut self, target: &[f64]) -> Result<Option<GuardFault>> {
        let t0 = self.times.as_ref().map(|_| Instant::now());
        self.robot.read(&mut self.state)?;
        let t1 = self.times.as_ref().map(|_| Instant::now());
        let blocked = self.following_error_stop();
        let fault = self
            .guard
            .filter(self.tick, target, &mut self.cmd.q)
            .or(blocked);
        self.q_target.copy_from_slice(target);
        self.cmd.qd.copy_from_slice(self.guard.velocity());
        self.q_cmd.copy_from_slice(&self.cmd.q);
        let (finger, force) = self.gripper.tick(self.dt);
        self.cmd.finger_target = finger;
        self.cmd.finger_force = force;
        let t2 = self.times.as_ref().map(|_| Instant::now());
        self.robot.write(&self.cmd)?;
        self.robot.tick()?;
        for v in &self.state.q {
            for b in v.to_bits().to_le_bytes() {
                self.trajectory_hash ^= u64::from(b);
                self.trajectory_hash = self.trajectory_hash.wrapping_mul(0x0000_0100_0000_01b3);
            }
        }
        if self.state.table_contacts > 0 {
            self.table_ticks += 1;
        }
        self.tick += 1;
        if let (Some(times), Some(t0), Some(t1), Some(t2)) = (self.times.as_mut(), t0, t1, t2) {
            let end = Instant::now();
            let tick_us = (end - t0).as_secs_f64() * 1e6;
            times.tick_us.push(tick_us);
            times.servo_us.push((t2 - t1).as_secs_f64() * 1e6);
            match self.pacer.as_mut() {
                Some(p) => {
                    let late = end.saturating_duration_since(p.next);
                    if late > Duration::ZERO {
                        times.deadline_misses += 1;
                    }
                    times.jitter_us.push(late.as_secs_f64() * 1e6);
                    // Sleep most of the way, then spin to the deadline.
                    let now = Instant::now();
                    if p.next > now + Duration::from_micros(200) {
                        std::thread::sleep(p.next - now - Duration::from_micros(150));
                    }
                    while Instant::now() < p.next {
                        std::hint::spin_loop();
                    }
                    p.next += p.period;
                    if late > p.period * 10 {
                        p.next = Instant::now() + p.period; // fell far behind: re-anchor
                    }
                }
                None => {
                    if tick_us > self.dt * 1e6 {
                        times.deadline_misses += 1;
                    }
                }
            }
        }
        Ok(fault)
    }

    /// A joint that lags its last command by more than `control.max_following_error_rad` is
    /// held back by something (the drives track free moves to ≈ 1e-4 rad): the arm stops where
    /// it is, as a real arm's collision detection stops it, instead of pressing on toward a
    /// target that runs ahead and springing at it when the obstacle gives way.
    fn following_error_stop(&mut self) -> Option<GuardFault> {
        let limit = self.cfg.control.max_following_error_rad;
        if limit <= 0.0 || self.guard.fault().is_some() {
            return None;
        }
        let (joint, error) = self
            .state
            .q
            .iter()
            .zip(&self.q_cmd)
            .map(|(q, c)| (q - c).abs())
            .enumerate()
            .fold(
                (0, 0.0),
                |best, (j, e)| if e > best.1 { (j, e) } else { best },
            );
        (error > limit).then(|| {
            self.guard
                .stop_blocked(self.tick, joint, error, limit, &self.state.q)
        })
    }

    /// Holds the current command for `ticks`.
    pub fn hold(&mut self, ticks: u64) -> Result<Option<GuardFault>> {
        // The held target in a buffer of its own (reused: holding allocates nothing).
        let mut q = std::mem::take(&mut self.q_hold);
        q.clone_from(&self.q_target);
        let mut result = Ok(None);
        for _ in 0..ticks {
            if self.out_of_ticks() {
                break;
            }
            match self.servo_tick(&q) {
                Ok(None) => {}
                other => {
                    result = other;
                    break;
                }
            }
        }
        self.q_hold = q;
        result
    }

    /// Holds until the fingers have stopped moving (at most [`FINGERS_STOP_MAX_TICKS`]), as the
    /// gripper's own object-detection status does: it reports an object only once the fingers
    /// stalled on it. Fingers whose object slipped during the lift are still closing (at the
    /// speed register, a few millimetres in 10 ms) and must not read as holding it.
    fn until_fingers_stop(&mut self) -> Result<Option<GuardFault>> {
        let mut gap = self.state.gripper_gap;
        for _ in 0..FINGERS_STOP_MAX_TICKS / FINGERS_STOP_WINDOW {
            if let Some(f) = self.hold(FINGERS_STOP_WINDOW)? {
                return Ok(Some(f));
            }
            let now = self.state.gripper_gap;
            if (gap - now).abs() < FINGERS_STOPPED_M {
                break;
            }
            gap = now;
        }
        Ok(None)
    }

    /// Opens the gripper fully and holds until the fingers are open (their gap within
    /// [`super::primitives::RELEASED_WITHIN_M`] of the full aperture), at most `max` ticks.
    fn release(&mut self, max: u64) -> Result<Option<GuardFault>> {
        self.gripper
            .set(GripperCommand::OPEN, self.state.gripper_gap);
        let open = self.gripper.model.max_aperture - super::primitives::RELEASED_WITHIN_M;
        let mut waited = 0;
        while waited < max && self.state.gripper_gap < open {
            let window = FINGERS_STOP_WINDOW.min(max - waited);
            if let Some(f) = self.hold(window)? {
                return Ok(Some(f));
            }
            waited += window;
        }
        Ok(None)
    }

    /// Whether the tick budget is spent.
    pub fn out_of_ticks(&self) -> bool {
        self.stop_at.is_some_and(|s| self.tick >= s)
    }

    fn follow(&mut self, traj: &Trajectory) -> Result<Option<GuardFault>> {
        for i in 0..traj.len() {
            if self.out_of_ticks() {
                return Ok(None);
            }
            if let Some(f) = self.servo_tick(traj.sample(i))? {
                // Let the guard bring the arm to rest, then re-arm it where the arm stopped.
                let q = self.q_cmd.clone();
                for _ in 0..1000 {
                    self.servo_tick(&q)?;
                    if self.guard.velocity().iter().all(|v| *v == 0.0) {
                        break;
                    }
                }
                let q = self.q_cmd.clone();
                self.guard.reset(&q);
                self.q_target.copy_from_slice(&q);
                return Ok(Some(f));
            }
        }
        Ok(None)
    }

    fn plan(&self, step: &Step) -> Result<Option<Trajectory>> {
        let scale = self.cfg.robot.speed_scale;
        let opts = self.kin.ik;
        Ok(match step {
            Step::JointToPose(p) => {
                // From the rest posture: a well-conditioned configuration for the lines that follow.
                let q = self.kin.ik(p, &opts)?;
                Some(self.joint_move(&q, scale))
            }
            Step::Carry {
                bin,
                scale: f,
                level,
            } => Some(self.carry(bin, scale * f.clamp(0.05, 1.0), *level)?),
            Step::JointTo(q) => Some(self.free_move_from(&self.q_target, q)),
            Step::Home(q) => Some(self.home_move(q)),
            Step::JointToFirst(poses) => Some(first_of(poses, |p| {
                let q = self.kin.ik(p, &opts)?;
                Ok(self.free_move_from(&self.q_target, &q))
            })?),
            Step::Descend { above, to } => Some(first_of(above, |p| {
                let q = self.kin.ik(p, &opts)?;
                let c = &self.cfg.control;
                let line = self.line_timed_from(
                    &q,
                    to,
                    (c.free_line_speed_m_s, c.free_line_accel_m_s2),
                    c.line_profile,
                )?;
                let mut traj = self.free_move_from(&self.q_target, &q);
                traj.samples.extend_from_slice(&line.samples);
                Ok(traj)
            })?),
            Step::LineToFirst(poses) => self.first_line(poses),
            Step::RiseTo { lines, joints } => self.rise(lines, joints),
            Step::LineTo(p) => Some(self.line_to(p, self.cfg.control.line_speed_m_s)?),
            Step::Stroke(p) => Some(self.line_timed(
                p,
                self.cfg.control.line_speed_m_s,
                self.cfg.control.push_profile,
            )?),
            _ => None,
        })
    }

    /// Runs a primitive to its end.
    pub fn run(&mut self, program: &Program) -> Result<Outcome> {
        let start = self.tick;
        self.table_ticks = 0;
        let mut out = Outcome {
            primitive: program.kind,
            kind: OutcomeKind::Executed,
            ticks: 0,
            grasped: None,
            gap_m: None,
            held_at_bin: None,
            table_contact_ticks: 0,
            fault: None,
            detail: None,
        };
        let mut steps: Vec<Step> = program.steps.clone();
        let mut i = 0;
        while i < steps.len() {
            let step = steps[i].clone();
            i += 1;
            tracing::trace!(tick = self.tick, fingers = ?self.state.fingers, q = ?self.q_target, step = ?step, "step");
            self.robot.step_started(step.name());
            match &step {
                Step::Gripper(cmd, ticks) => {
                    self.gripper.set(*cmd, self.state.gripper_gap);
                    if let Some(f) = self.hold(*ticks)? {
                        out.kind = OutcomeKind::GuardStop;
                        out.fault = Some(f);
                        break;
                    }
                }
                Step::Release(max) => {
                    if let Some(f) = self.release(*max)? {
                        out.kind = OutcomeKind::GuardStop;
                        out.fault = Some(f);
                        break;
                    }
                }
                Step::CheckGrasp => {
                    if let Some(f) = self.until_fingers_stop()? {
                        out.kind = OutcomeKind::GuardStop;
                        out.fault = Some(f);
                        break;
                    }
                    let gap = self.state.gripper_gap;
                    let held = self.gap_says_held(gap);
                    out.grasped = Some(held);
                    out.gap_m = Some(gap);
                    if !held {
                        steps = program.on_failure.clone();
                        i = 0;
                    }
                }
                Step::CheckHeld => {
                    let gap = self.state.gripper_gap;
                    tracing::debug!(tick = self.tick, gap_m = gap, fingers = ?self.state.fingers, "held check at the end of the carry");
                    out.held_at_bin = Some(self.gap_says_held(gap));
                }
                _ => match self.plan(&step) {
                    Ok(Some(traj)) => {
                        if let Some(f) = self.follow(&traj)? {
                            out.kind = OutcomeKind::GuardStop;
                            out.fault = Some(f);
                            break;
                        }
                    }
                    Ok(None) => {}
                    Err(e) => {
                        out.kind = OutcomeKind::Unreachable;
                        out.detail = Some(e.to_string());
                        self.retreat_home()?;
                        break;
                    }
                },
            }
        }
        if out.kind == OutcomeKind::GuardStop && out.fault.as_ref().is_some_and(|f| f.blocked) {
            // Held back: let go of whatever the fingers hold, rise clear and go home.
            out.kind = OutcomeKind::Blocked;
            self.robot.step_started("retreat");
            self.retreat_home()?;
        }
        self.robot.step_started("end");
        out.ticks = self.tick - start;
        out.table_contact_ticks = self.table_ticks;
        if self.out_of_ticks() {
            out.kind = OutcomeKind::Interrupted;
        }
        if out.kind == OutcomeKind::Executed && self.table_ticks > 0 {
            out.kind = OutcomeKind::TableCollision;
        }
        tracing::debug!(primitive = ?out.primitive, kind = ?out.kind, ticks = out.ticks, grasped = ?out.grasped, gap_m = ?out.gap_m, fingers = ?self.state.fingers, "primitive done");
        Ok(out)
    }

    /// The gripper's own test of a hold: the fingers stopped wider apart than the threshold.
    fn gap_says_held(&self, gap: f64) -> bool {
        gap > self.cfg.control.grasp_gap_threshold_m
    }

    /// After an unreachable or blocked step: open the gripper where the arm is (whatever it
    /// holds stays in the workspace), rise straight up as far as the arm can (to the transfer
    /// height, or less near the base), so that the joint move home sweeps over the clutter,
    /// then go home.
    fn retreat_home(&mut self) -> Result<()> {
        self.gripper
            .set(super::GripperCommand::OPEN, self.state.gripper_gap);
        self.hold(200)?;
        let home = self.home_move(&self.home.clone());
        self.follow(&home)?;
        Ok(())
    }

    /// Home from wherever the arm is, over the clutter: a line straight up as far as the arm
    /// can ([`Self::rise_clear`]); then, if the joint move home would sweep the tool sideways
    /// low over the table (from a posture near the joint limits the arm unfolds across the
    /// workspace: YCB objects were swept 20–30 cm off it), a joint move first to a posture
    /// straight above at the transfer height from which the move home is clear; then home.
    fn home_move(&self, home: &[f64]) -> Trajectory {
        let traj = self.rise_clear();
        let from = traj
            .as_ref()
            .and_then(Trajectory::last)
            .map_or_else(|| self.q_target.clone(), <[f64]>::to_vec);
        let leg = self.clear_joint_move(&from, home);
        match traj {
            Some(mut t) => {
                t.samples.extend_from_slice(&leg.samples);
                t
            }
            None => leg,
        }
    }

    /// The [`Self::free_move_from`] `from` → `to`, by way of a [`Self::clear_waypoint`] where
    /// the direct move is not [`Self::clear_move`] and one exists (else the direct move).
    fn clear_joint_move(&self, from: &[f64], to: &[f64]) -> Trajectory {
        if !self.clear_move(from, to) {
            if let Some(via) = self.clear_waypoint(from, to) {
                tracing::debug!(
                    tick = self.tick,
                    "a joint move goes by a waypoint over the clutter"
                );
                let mut t = self.free_move_from(from, &via);
                t.samples
                    .extend_from_slice(&self.free_move_from(&via, to).samples);
                return t;
            }
            tracing::debug!(
                tick = self.tick,
                "a joint move sweeps low: no clear waypoint"
            );
        }
        self.free_move_from(from, to)
    }

    /// Whether the joint move `from` → `to` keeps the tool near its ends while it is low: at
    /// 40 points of the joint interpolation, wherever the tool is more than 5 cm below the
    /// transfer height it is within 5 cm (horizontally) of where it starts or ends.
    fn clear_move(&self, from: &[f64], to: &[f64]) -> bool {
        let low = self.cfg.control.transfer_height_m - 0.05;
        let start = self.kin.fk(from).translation.vector.xy();
        let end = self.kin.fk(to).translation.vector.xy();
        self.tool_along(from, to, 40)
            .all(|p| p.z >= low || (p.xy() - start).norm() <= 0.05 || (p.xy() - end).norm() <= 0.05)
    }

    /// A posture with the tool straight above `from`'s, at the transfer height (or halfway
    /// up), reached clear of the table from `from` and from which the move to `to` is clear.
    /// Tried in turn: the tool as it points, pointing down, then leaning 30, 45 and 60° toward
    /// the arm's base (close to the base a tool pointing down cannot be high: its wrist would
    /// be in the shoulder), each solved from `from`, the rest posture and `to`.
    fn clear_waypoint(&self, from: &[f64], to: &[f64]) -> Option<Vec<f64>> {
        let here = self.kin.fk(from);
        let z = here.translation.vector.z;
        let top = self.cfg.control.transfer_height_m;
        let orientations = self.upright(&here);
        let opts = self.kin.ik;
        let seeds = [from, self.kin.rest.as_slice(), to];
        [top, (top + z) / 2.0]
            .into_iter()
            .filter(|h| *h > z)
            .flat_map(|h| {
                orientations.iter().map(move |r| {
                    Isometry3::from_parts(
                        nalgebra::Translation3::new(
                            here.translation.vector.x,
                            here.translation.vector.y,
                            h,
                        ),
                        *r,
                    )
                })
            })
            .flat_map(|p| seeds.map(move |seed| (p, seed)))
            .find_map(|(p, seed)| {
                let q = self.kin.ik_from(&p, seed, &opts).ok()?;
                (self.clear_move(from, &q) && self.clear_move(&q, to)).then_some(q)
            })
    }

    /// The orientations a posture straight above `here` may take, in turn: as `here` points,
    /// pointing down, then leaning 30, 45 and 60° toward the arm's base (close to the base a
    /// tool pointing down cannot be high: its wrist would be in the shoulder).
    fn upright(&self, here: &Isometry3<f64>) -> Vec<UnitQuaternion<f64>> {
        let down = super::primitives::turned_down(here, 1.0);
        let out = here.translation.vector - self.kin.base.translation.vector;
        let lean =
            nalgebra::Unit::try_new(Vector3::z().cross(&Vector3::new(out.x, out.y, 0.0)), 1e-6);
        [here.rotation, down.rotation]
            .into_iter()
            .chain(lean.into_iter().flat_map(|axis| {
                [30.0_f64, 45.0, 60.0].map(|deg| {
                    UnitQuaternion::from_axis_angle(&axis, deg.to_radians()) * down.rotation
                })
            }))
            .collect()
    }

    /// A line straight up from the current target as far as the arm can: to the transfer
    /// height, else 0.15, 0.08 or 0.04 m up (near the base), never above the transfer height;
    /// none when it is already as high or no line reaches.
    fn rise_clear(&self) -> Option<Trajectory> {
        let here = self.kin.fk(&self.q_target);
        let z = here.translation.vector.z;
        let room = self.cfg.control.transfer_height_m - z;
        let ups: Vec<Isometry3<f64>> = [room, 0.15, 0.08, 0.04]
            .into_iter()
            .filter(|dz| *dz > 1e-3 && *dz <= room)
            .map(|dz| nalgebra::Translation3::new(0.0, 0.0, dz) * here)
            .collect();
        self.first_line(&ups)
    }

    /// A joint move from the current target to `to` at `scale` of the speed limits, timed by
    /// `control.profile`.
    fn joint_move(&self, to: &[f64], scale: f64) -> Trajectory {
        self.timed_move(&self.q_target, to, scale, self.cfg.control.profile)
    }

    /// A joint move with nothing in the hand, `from` → `to`: at `robot.speed_scale` of the
    /// limits, timed by `control.free_profile`.
    fn free_move_from(&self, from: &[f64], to: &[f64]) -> Trajectory {
        let c = &self.cfg;
        self.timed_move(from, to, c.robot.speed_scale, c.control.free_profile)
    }

    fn timed_move(&self, from: &[f64], to: &[f64], scale: f64, profile: Profile) -> Trajectory {
        let limits = (&self.speed[..], &self.accel[..]);
        Trajectory::joint_move(from, to, limits, scale, profile, self.dt)
    }

    fn line_to(&self, p: &Isometry3<f64>, speed: f64) -> Result<Trajectory> {
        self.line_timed(p, speed, self.cfg.control.line_profile)
    }

    /// [`Self::line_to`] timed by `profile`.
    fn line_timed(&self, p: &Isometry3<f64>, speed: f64, profile: Profile) -> Result<Trajectory> {
        let accel = self.cfg.control.line_accel_m_s2;
        self.line_timed_from(&self.q_target, p, (speed, accel), profile)
    }

    /// [`Self::line_timed`] from the joints `from` instead of the current target, at the tool
    /// speed and acceleration `(m/s, m/s²)`.
    fn line_timed_from(
        &self,
        from: &[f64],
        p: &Isometry3<f64>,
        (speed, accel): (f64, f64),
        profile: Profile,
    ) -> Result<Trajectory> {
        let speeds: Vec<f64> = self
            .speed
            .iter()
            .map(|s| s * self.cfg.robot.speed_scale)
            .collect();
        Trajectory::line(&self.kin, from, p, speed, accel, &speeds, profile, self.dt)
    }

    /// The line to the first of `poses` the tool can reach by one; `None` when none can.
    fn first_line(&self, poses: &[Isometry3<f64>]) -> Option<Trajectory> {
        poses.iter().find_map(|p| {
            self.line_to(p, self.cfg.control.line_speed_m_s)
                .map_err(|e| tracing::trace!(error = %e, "waypoint skipped"))
                .ok()
        })
    }

    /// Whether a joint move from the current target to `q` keeps the tool at or above its
    /// starting height and, until it is within 5 cm of its end's height, within 5 cm
    /// (horizontally) of where it starts (checked at 20 points of the joint interpolation).
    fn rises(&self, q: &[f64]) -> bool {
        let start = self.kin.fk(&self.q_target).translation.vector;
        let top = self.kin.fk(q).translation.vector.z - 0.05;
        self.tool_along(&self.q_target, q, 20)
            .all(|p| p.z >= start.z - 0.01 && (p.z >= top || (p.xy() - start.xy()).norm() <= 0.05))
    }

    /// [`Step::RiseTo`]: the first height reached, highest first: by the line, else by a joint
    /// move that [`Self::rises`] to one of the step's poses at that height or to a posture
    /// straight above the tool there ([`Self::upright`]: near the arm's base a tool pointing
    /// down cannot rise far, and a held object carried from low drags what it passes), each
    /// solved from the current posture and the rest posture; none when no height is reached.
    fn rise(&self, lines: &[Isometry3<f64>], joints: &[Vec<Isometry3<f64>>]) -> Option<Trajectory> {
        let scale = self.cfg.robot.speed_scale * self.cfg.control.carry_speed_scale;
        let here = self.kin.fk(&self.q_target);
        let upright = self.upright(&here);
        let up = lines.iter().zip(joints).find_map(|(line, at)| {
            self.first_line(std::slice::from_ref(line)).or_else(|| {
                let above = upright.iter().map(|r| {
                    Isometry3::from_parts(
                        nalgebra::Translation3::new(
                            here.translation.vector.x,
                            here.translation.vector.y,
                            line.translation.vector.z,
                        ),
                        *r,
                    )
                });
                at.iter()
                    .copied()
                    .chain(above)
                    .flat_map(|p| {
                        [self.q_target.as_slice(), self.kin.rest.as_slice()].map(|seed| (p, seed))
                    })
                    .find_map(|(p, seed)| {
                        let q = self.kin.ik_from(&p, seed, &self.kin.ik).ok()?;
                        self.rises(&q).then(|| self.joint_move(&q, scale))
                    })
            })
        });
        if up.is_none() {
            tracing::debug!(
                tick = self.tick,
                z = here.translation.vector.z,
                "no rise reaches: the carry starts here"
            );
        }
        up
    }

    /// The carry to the bin: with `level`, a joint move to the tool over the bin at the height
    /// it has now and turned as it is now, when the move keeps it level and turned so while it
    /// is over the workspace (what the hand holds then only translates over the clutter: a box
    /// held at its top, turned on the way, swept its lower corner through the objects below);
    /// else a joint move to `bin` (pointing down), solved from the rest posture.
    fn carry(&self, bin: &Isometry3<f64>, scale: f64, level: bool) -> Result<Trajectory> {
        let opts = self.kin.ik;
        if !level {
            let q = self.kin.ik(bin, &opts)?;
            return Ok(self.joint_move(&q, scale));
        }
        let here = self.kin.fk(&self.q_target);
        let over = Isometry3::from_parts(
            nalgebra::Translation3::new(
                bin.translation.vector.x,
                bin.translation.vector.y,
                here.translation.vector.z,
            ),
            here.rotation,
        );
        if let Ok(q) = self.kin.ik_from(&over, &self.q_target, &opts) {
            if self.level_over_workspace(&self.q_target, &q, &here) {
                return Ok(self.joint_move(&q, scale));
            }
        }
        tracing::debug!(
            tick = self.tick,
            "the carry turns the hand over the workspace"
        );
        let q = self.kin.ik(bin, &opts)?;
        Ok(self.joint_move(&q, scale))
    }

    /// Whether the joint move `from` → `to` keeps the tool, wherever it is over the workspace
    /// (grown by 5 cm), no more than 2 cm below `start` and turned less than 10° from it
    /// (checked at 40 points of the joint interpolation).
    fn level_over_workspace(&self, from: &[f64], to: &[f64], start: &Isometry3<f64>) -> bool {
        let over = self.cfg.workspace.grown(0.05);
        self.tool_poses_along(from, to, 40).all(|pose| {
            let p = pose.translation.vector;
            !over.contains_xy(p.into())
                || (p.z >= start.translation.vector.z - 0.02
                    && pose.rotation.angle_to(&start.rotation) < 10f64.to_radians())
        })
    }

    /// The tool's position at `n` evenly spaced points of the joint interpolation `from` →
    /// `to` (the start itself excluded, the end included).
    fn tool_along<'a>(
        &'a self,
        from: &'a [f64],
        to: &'a [f64],
        n: u32,
    ) -> impl Iterator<Item = Vector3<f64>> + 'a {
        self.tool_poses_along(from, to, n)
            .map(|pose| pose.translation.vector)
    }

    /// [`Self::tool_along`] with the tool's orientation.
    fn tool_poses_along<'a>(
        &'a self,
        from: &'a [f64],
        to: &'a [f64],
        n: u32,
    ) -> impl Iterator<Item = Isometry3<f64>> + 'a {
        let mut q = from.to_vec();
        (1..=n).map(move |k| {
            let s = f64::from(k) / f64::from(n);
            for (j, v) in q.iter_mut().enumerate() {
                *v = from[j] + (to[j] - from[j]) * s;
            }
            self.kin.fk(&q)
        })
    }

    /// The bin pose: tool above the bin pointing down.
    pub fn bin_pose(&self) -> Isometry3<f64> {
        crate::robot::reach::top_down(self.cfg.control.bin, 0.0)
    }

    /// The arm's closing axis at its rest posture (world frame): primitives keep near it.
    pub fn natural_closing(&self) -> nalgebra::Vector3<f64> {
        self.kin.fk(&self.kin.rest).rotation * nalgebra::Vector3::y()
    }

    /// Where a push and a failed grasp end: home, or with `control.rest_over_bin` the posture
    /// over the bin that a held grasp's carry ends in (solved as the carry solves it, once: the
    /// solve starts from the kinematics' fixed rest posture, so each call would give the same).
    pub fn rest(&self) -> Result<Vec<f64>> {
        let c = &self.cfg.control;
        let over_bin = c.rest_over_bin && !c.home_after_grasp;
        if !over_bin {
            return Ok(self.home.clone());
        }
        if let Some(q) = self.rest_over_bin.get() {
            return Ok(q.clone());
        }
        let q = rest_posture(&self.kin, &self.cfg)?;
        Ok(self.rest_over_bin.get_or_init(|| q).clone())
    }

    /// The parked posture.
    pub fn home(&self) -> &[f64] {
        &self.home
    }
}

/// Where a push and a failed grasp end and the next action starts ([`Controller::rest`],
/// solved anew): with `control.rest_over_bin` the posture over the bin a held grasp's carry
/// ends in, else `robot.home`.
pub fn rest_posture(kin: &Kinematics, cfg: &Config) -> Result<Vec<f64>> {
    let c = &cfg.control;
    if c.rest_over_bin && !c.home_after_grasp {
        kin.ik(&crate::robot::reach::top_down(c.bin, 0.0), &kin.ik)
    } else {
        Ok(cfg.robot.home.clone())
    }
}

/// The first of `poses` for which `plan` succeeds (its trajectory), else the last error.
fn first_of(
    poses: &[Isometry3<f64>],
    plan: impl Fn(&Isometry3<f64>) -> Result<Trajectory>,
) -> Result<Trajectory> {
    let mut last = None;
    for (k, p) in poses.iter().enumerate() {
        match plan(p) {
            Ok(t) => {
                tracing::trace!(waypoint = k, "waypoint taken");
                return Ok(t);
            }
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| crate::error::Error::invalid("waypoints", "none given")))
}
