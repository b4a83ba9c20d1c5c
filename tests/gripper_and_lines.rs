//! The controller's grip and lines: coupled fingers centre an off-centre object and release it
//! gently into the bin; Cartesian lines the joints cannot follow at full speed are slowed down,
//! never run past the joint speed limits.

use nalgebra::{Isometry3, Vector3};
use pushgrasp::config::Config;
use pushgrasp::control::primitives::{self, PrimitiveKind, Program, Step};
use pushgrasp::control::trajectory::Trajectory;
use pushgrasp::control::{Controller, GripperCommand};
use pushgrasp::plant::{robot_setup, SimPlant};
use pushgrasp::robot::reach::top_down;
use pushgrasp::robot::RobotModel;
use pushgrasp::sim::objects::ObjectModel;
use pushgrasp::sim::World;
use std::sync::Arc;

/// The controller of the configured robot at home over an empty table, and its model.
fn empty_table(cfg: &Config) -> (Controller<SimPlant>, Arc<RobotModel>) {
    let (model, kin) = robot_setup(cfg).unwrap();
    let plant = SimPlant::new(World::new(&cfg.sim).unwrap(), &model, cfg, &cfg.robot.home).unwrap();
    (Controller::new(plant, kin, cfg, &cfg.robot.home), model)
}

/// A 4 cm cube whose centre is `offset` along the grasp's closing axis from the grasp centre.
fn off_centre_cube(offset: f64) -> (Controller<SimPlant>, Isometry3<f64>, Config) {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    let (probe, model) = empty_table(&cfg);
    let pose =
        primitives::prefer_closing(&top_down([-0.5, 0.0, 0.02], 0.4), &probe.natural_closing());
    let closing = pose.rotation * Vector3::y();
    let c = pose.translation.vector + closing * offset;
    let cube = Arc::new(ObjectModel::cuboid("cube4", 0.04, 0.04, 0.04, 0.06));
    let rot = nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, 0.4);
    world
        .add(
            cube,
            &Isometry3::from_parts(nalgebra::Translation3::new(c.x, c.y, 0.02), rot),
            [0.2, 0.6, 0.2],
        )
        .unwrap();
    world.settle().unwrap();
    let plant = SimPlant::new(world, &model, &cfg, &cfg.robot.home).unwrap();
    let mut ctl = Controller::new(plant, probe.kin.clone(), &cfg, &cfg.robot.home);
    ctl.hold(100).unwrap();
    (ctl, pose, cfg)
}

/// The grasp primitive at `pose` for `width` as the controller `ctl` would run it.
fn grasp_program(
    ctl: &Controller<SimPlant>,
    pose: &Isometry3<f64>,
    width: f64,
    cfg: &Config,
) -> Program {
    primitives::grasp(
        pose,
        width,
        ctl.home(),
        &ctl.bin_pose(),
        &ctl.gripper_model(),
        &cfg.control,
    )
}

/// Open, to the pre-grasp above `pose`, down onto it, close for `close_ticks`.
fn approach_and_close(pose: &Isometry3<f64>, cfg: &Config, close_ticks: u64) -> Vec<Step> {
    let pre = nalgebra::Translation3::new(0.0, 0.0, cfg.control.pregrasp_m) * pose;
    vec![
        Step::Gripper(GripperCommand::OPEN, 300),
        Step::JointToPose(pre),
        Step::LineTo(*pose),
        Step::Gripper(GripperCommand::CLOSE, close_ticks),
    ]
}

#[test]
fn coupled_fingers_centre_an_off_centre_object_and_hold_it() {
    let (mut ctl, pose, cfg) = off_centre_cube(0.012);
    let c = &cfg.control;
    let lift = nalgebra::Translation3::new(0.0, 0.0, c.lift_m) * pose;
    let mut steps = approach_and_close(&pose, &cfg, c.close_ticks);
    steps.extend([
        Step::LineTo(lift),
        Step::Gripper(GripperCommand::CLOSE, 200),
    ]);
    let program = Program {
        kind: PrimitiveKind::Grasp,
        steps,
        on_failure: vec![],
    };
    ctl.run(&program).unwrap();
    let f = ctl.state().fingers.clone();
    assert_eq!(f.len(), 2);
    assert!(
        (f[0] - f[1]).abs() < 1e-3,
        "the fingers stay symmetric: {f:?}"
    );
    assert!(
        ctl.state().gripper_gap > 0.035 && ctl.state().gripper_gap < 0.045,
        "the cube is held across its 4 cm: gap {}",
        ctl.state().gripper_gap
    );
    let w = &ctl.robot.world;
    let (id, _) = w.objects().next().expect("the cube");
    let com = w.centre_of_mass(id).unwrap();
    assert!(com.z > c.lift_m, "the cube was lifted: {com:?}");
    let tcp = pose.translation.vector;
    let across = (com - tcp).dot(&(pose.rotation * Vector3::y())).abs();
    assert!(
        across < 3e-3,
        "the cube ends centred between the fingers: {across} m off"
    );
}

#[test]
fn an_off_centre_grasp_releases_its_object_into_the_bin() {
    let (mut ctl, pose, cfg) = off_centre_cube(0.012);
    let program = grasp_program(&ctl, &pose, 0.04, &cfg);
    let out = ctl.run(&program).unwrap();
    assert_eq!(out.grasped, Some(true), "{out:?}");
    assert_eq!(ctl.robot.binned, vec!["cube4".to_string()], "{out:?}");
    assert!(ctl
        .robot
        .world
        .removals()
        .iter()
        .all(|r| r.reason == pushgrasp::sim::RemovalReason::ReleasedOverTheBin));
}

/// The cube squeezed between the fingers, then taken out from between them (the sharpest slip
/// there is); returns the gap it was squeezed at.
fn squeezed_then_taken_out() -> (Controller<SimPlant>, Config, f64) {
    let (mut ctl, pose, cfg) = off_centre_cube(0.0);
    let program = Program {
        kind: PrimitiveKind::Grasp,
        // Closing long enough for the ramp to reach fully closed.
        steps: approach_and_close(&pose, &cfg, 1000),
        on_failure: vec![],
    };
    ctl.run(&program).unwrap();
    let squeezed = ctl.state().gripper_gap;
    assert!(squeezed > 0.035, "the cube is squeezed: gap {squeezed}");
    let (id, _) = ctl.robot.world.objects().next().expect("the cube");
    ctl.robot
        .world
        .remove(id, pushgrasp::sim::RemovalReason::TakenOut)
        .unwrap();
    (ctl, cfg, squeezed)
}

#[test]
fn fingers_that_lose_their_object_close_at_the_gripper_speed_not_in_a_snap() {
    // A set-point left inside the object used to snap the fingers shut at metres per second,
    // flinging neighbours; they go on at the speed register.
    let (mut ctl, cfg, squeezed) = squeezed_then_taken_out();
    let dt = cfg.sim.dt_s;
    let mut gaps = vec![squeezed];
    for _ in 0..100 {
        ctl.hold(1).unwrap();
        gaps.push(ctl.state().gripper_gap);
    }
    let register = cfg.gripper.max_speed;
    // The force limit accelerates them within the first tick (the state is read one tick
    // later); from the next on they are held to the drive's top speed.
    let fastest = gaps[2..]
        .windows(2)
        .map(|w| (w[0] - w[1]) / dt)
        .fold(0.0, f64::max);
    assert!(
        fastest < 1.3 * register,
        "the gap closed at {fastest:.3} m/s, the speed register allows {register} m/s"
    );
    assert!(
        squeezed - gaps[10] < 0.005,
        "10 ms after the slip the gap closed {:.1} mm",
        (squeezed - gaps[10]) * 1e3
    );
    assert!(
        squeezed - gaps[100] > 0.8 * register * 0.1,
        "the fingers went on closing at the register speed: {squeezed} → {} in 0.1 s",
        gaps[100]
    );
}

#[test]
fn fingers_still_closing_on_nothing_do_not_read_as_a_held_grasp() {
    let (mut ctl, _, squeezed) = squeezed_then_taken_out();
    let check = Program {
        kind: PrimitiveKind::Grasp,
        steps: vec![Step::CheckGrasp],
        on_failure: vec![],
    };
    let out = ctl.run(&check).unwrap();
    assert_eq!(
        out.grasped,
        Some(false),
        "squeezed at {squeezed} m, checked at {:?} m",
        out.gap_m
    );
}

#[test]
fn lines_the_joints_cannot_follow_at_full_speed_are_slowed_down() {
    let cfg = Config::default();
    let (model, kin) = robot_setup(&cfg).unwrap();
    let scale = cfg.robot.speed_scale;
    let limits: Vec<f64> = model.arm_speed_limits().iter().map(|s| s * scale).collect();
    let dt = cfg.sim.dt_s;
    let (speed, accel) = (1.0, 4.0);
    // Lines across the base's side of the workspace: joint 0 turns fast there.
    let mut slowed = 0;
    for (a, b) in [
        ([-0.30, -0.20, 0.05], [-0.70, -0.20, 0.05]),
        ([-0.35, -0.15, 0.10], [-0.65, -0.15, 0.10]),
        ([-0.40, 0.10, 0.05], [-0.60, 0.10, 0.05]),
    ] {
        let from = kin.ik(&top_down(a, 0.0), &Default::default()).unwrap();
        let to = top_down(b, 0.0);
        let line = Trajectory::line(
            &kin,
            &from,
            &to,
            speed,
            accel,
            &limits,
            Default::default(),
            dt,
        )
        .unwrap();
        let dist = (Vector3::from(b) - Vector3::from(a)).norm();
        let nominal = (1.875 * dist / speed).max((5.774 * dist / accel).sqrt()) / dt;
        if line.len() as f64 > nominal * 1.1 {
            slowed += 1;
        }
        let mut prev = from.clone();
        for i in 0..line.len() {
            let q = line.sample(i);
            for j in 0..q.len() {
                let v = (q[j] - prev[j]).abs() / dt;
                assert!(
                    v <= limits[j] * 1.1,
                    "joint {j} at {v:.3} rad/s past its limit {:.3} (tick {i} of {})",
                    limits[j],
                    line.len()
                );
            }
            prev = q.to_vec();
        }
        let end = kin.fk(line.last().unwrap());
        assert!((end.translation.vector - to.translation.vector).norm() < 1e-3);
    }
    assert!(
        slowed > 0,
        "at least one of these lines needed slowing down"
    );
}

#[test]
fn every_profile_keeps_each_joint_within_its_limits_and_the_faster_ones_are_shorter() {
    use pushgrasp::control::trajectory::Profile;
    let dt = 0.001;
    let from = [0.0, 0.3, -0.2, -1.2, 0.0, 0.8, 0.1];
    let to = [1.6, -0.2, 0.4, -0.4, 0.9, -0.3, 2.0];
    let speed = [1.48, 1.48, 1.75, 1.31, 2.27, 2.36, 2.36];
    let accel = [10.0; 7];
    let mut ticks = vec![];
    for profile in [
        Profile::Quintic,
        Profile::Trapezoid,
        Profile::Smooth,
        Profile::Brisk,
    ] {
        for scale in [0.2, 0.6, 1.0] {
            let t = Trajectory::joint_move(&from, &to, (&speed, &accel), scale, profile, dt);
            let n = t.len();
            let end = t.last().unwrap();
            assert!(
                end.iter().zip(&to).all(|(a, b)| (a - b).abs() < 1e-12),
                "{profile:?} ends at the goal"
            );
            let q = |i: usize, j: usize| if i == 0 { from[j] } else { t.sample(i - 1)[j] };
            // The acceleration's onset: the trapezoid's jumps to its full value at the first
            // tick, the smooth and brisk profiles' and the quintic's rise from zero.
            let acc = |i: usize, j: usize| (q(i, j) - 2.0 * q(i - 1, j) + q(i - 2, j)) / (dt * dt);
            let peak = (2..=n).map(|i| acc(i, 0).abs()).fold(0.0, f64::max);
            let onset = acc(2, 0).abs() / peak;
            match profile {
                Profile::Trapezoid => assert!(onset > 0.9, "{profile:?} onset {onset}"),
                _ => assert!(onset < 0.05, "{profile:?} onset {onset}"),
            }
            for j in 0..7 {
                for i in 1..=n {
                    let v = (q(i, j) - q(i - 1, j)) / dt;
                    assert!(
                        v.abs() <= speed[j] * scale * 1.001,
                        "{profile:?} joint {j} speed {v}"
                    );
                    if i >= 2 {
                        let a = (q(i, j) - 2.0 * q(i - 1, j) + q(i - 2, j)) / (dt * dt);
                        assert!(
                            a.abs() <= accel[j] * scale * 1.01,
                            "{profile:?} joint {j} accel {a}"
                        );
                    }
                }
            }
            ticks.push(n);
        }
    }
    // Speed-limited at every scale here: the trapezoid and the brisk profile take 1.25 / 1.875
    // of the quintic's time, the smooth profile 1.5 / 1.875.
    for k in 0..3 {
        let r = ticks[3 + k] as f64 / ticks[k] as f64;
        assert!((r - 1.25 / 1.875).abs() < 0.01, "trapezoid / quintic = {r}");
        let r = ticks[6 + k] as f64 / ticks[k] as f64;
        assert!((r - 1.5 / 1.875).abs() < 0.01, "smooth / quintic = {r}");
        let r = ticks[9 + k] as f64 / ticks[k] as f64;
        assert!((r - 1.25 / 1.875).abs() < 0.01, "brisk / quintic = {r}");
    }
}

#[test]
fn a_tilted_grasp_comes_down_from_above_the_clutter_turned_toward_vertical() {
    // A hand tilted 57° from vertical, approaching away from the base, as the search offers
    // them: with its own orientation the arm reaches neither the transfer height nor half-way
    // over its pre-grasp, so the joint move used to go straight to the pre-grasp 10 cm above
    // the table and sweep the arm through whatever stood on the way. Turned toward pointing
    // down it is reachable higher, and the line down turns it back.
    let cfg = Config::default();
    let (ctl, _) = empty_table(&cfg);
    let kin = &ctl.kin;
    let approach = Vector3::new(0.0, 0.84, -0.54).normalize();
    let closing = approach.cross(&Vector3::z()).normalize();
    let pose = primitives::prefer_closing(
        &pushgrasp::robot::reach::grasp_frame([-0.65, 0.0, 0.046], approach, closing),
        &ctl.natural_closing(),
    );
    let program = grasp_program(&ctl, &pose, 0.05, &cfg);
    let Some(Step::Descend { above, to }) = program
        .steps
        .iter()
        .find(|s| matches!(s, Step::Descend { .. }))
    else {
        panic!("no descent in {program:?}");
    };
    let z = |p: &Isometry3<f64>| p.translation.vector.z;
    let a = |p: &Isometry3<f64>| p.rotation * Vector3::x();
    // Highest first, down to the pre-grasp itself; every waypoint straight above it.
    assert!((z(&above[0]) - cfg.control.transfer_height_m).abs() < 1e-9);
    assert!(above.windows(2).all(|w| z(&w[0]) >= z(&w[1]) - 1e-9));
    assert_eq!(above.last(), Some(to));
    for p in above {
        let d = p.translation.vector - to.translation.vector;
        assert!(d.x.abs() < 1e-9 && d.y.abs() < 1e-9, "{d}");
    }
    let reachable = |p: &Isometry3<f64>| {
        kin.ik(p, &kin.ik)
            .ok()
            .and_then(|q| kin.line_reachable(&q, to))
            .is_some()
    };
    // The premise: the old waypoints (the transfer height and half-way, as the grasp is
    // turned) are out of reach.
    let raise = |h: f64| {
        Isometry3::from_parts(
            nalgebra::Translation3::new(0.0, 0.0, h - z(to)),
            Default::default(),
        ) * to
    };
    let half_way = (cfg.control.transfer_height_m + z(to)) / 2.0;
    assert!(!reachable(&raise(cfg.control.transfer_height_m)) && !reachable(&raise(half_way)));
    let first = above.iter().find(|p| reachable(p)).expect("a way down");
    assert!(
        z(first) >= half_way - 0.01,
        "comes down from {:.3} m",
        z(first)
    );
    assert!(a(first).z < a(to).z, "turned toward vertical: {}", a(first));
}

/// A `tracing` writer into a shared buffer.
#[derive(Clone, Default)]
struct Captured(Arc<std::sync::Mutex<Vec<u8>>>);

impl std::io::Write for Captured {
    fn write(&mut self, b: &[u8]) -> std::io::Result<usize> {
        self.0.lock().unwrap().extend_from_slice(b);
        Ok(b.len())
    }
    fn flush(&mut self) -> std::io::Result<()> {
        Ok(())
    }
}

#[test]
fn the_plant_logs_which_step_moved_an_object_and_where_it_went() {
    // With debug logging the simulated plant names, per step, each object that moved more than
    // 1 cm and where it ended: the carry moves the held cube, the release removes it.
    let (mut ctl, pose, cfg) = off_centre_cube(0.0);
    let program = grasp_program(&ctl, &pose, 0.04, &cfg);
    let log = Captured::default();
    let sink = log.clone();
    let subscriber = tracing_subscriber::fmt()
        .with_max_level(tracing::Level::DEBUG)
        .with_ansi(false)
        .with_writer(move || sink.clone())
        .finish();
    let out = tracing::subscriber::with_default(subscriber, || ctl.run(&program).unwrap());
    assert_eq!(out.grasped, Some(true), "{out:?}");
    let text = String::from_utf8(log.0.lock().unwrap().clone()).unwrap();
    let lines: Vec<&str> = text.lines().filter(|l| l.contains("object")).collect();
    assert!(
        lines.iter().any(|l| l.contains("object moved")
            && l.contains("during=\"carry\"")
            && l.contains("cube4")),
        "{lines:#?}"
    );
    // Removed while the fingers open over the bin: the release (the grasp ending there, the
    // default) or the timed opening before the move home.
    assert!(
        lines.iter().any(|l| l.contains("object removed")
            && (l.contains("during=\"release\"") || l.contains("during=\"gripper\""))
            && l.contains("released over the bin")),
        "{lines:#?}"
    );
    // Nothing moved before the fingers closed on it (the approach touches nothing).
    assert!(
        !lines.iter().any(|l| l.contains("during=\"descend\"")),
        "{lines:#?}"
    );
}

/// The fastest any arm joint turns, as a fraction of its URDF speed limit, while the plant is
/// commanded toward `target` (a posture far from where the arm is) for `ticks`.
fn fastest_toward(cfg: &Config, target: &[f64], ticks: usize) -> f64 {
    use pushgrasp::control::{Command, Robot, RobotState};
    let (model, _) = robot_setup(cfg).unwrap();
    let mut plant =
        SimPlant::new(World::new(&cfg.sim).unwrap(), &model, cfg, &cfg.robot.home).unwrap();
    let limits = model.arm_speed_limits();
    let n = plant.dof();
    let mut state = RobotState {
        q: vec![0.0; n],
        qd: vec![0.0; n],
        fingers: vec![0.0; 2],
        ..RobotState::default()
    };
    let cmd = Command {
        q: target.to_vec(),
        qd: vec![0.0; n],
        finger_target: 0.0,
        finger_force: 10.0,
    };
    let mut fastest: f64 = 0.0;
    for _ in 0..ticks {
        plant.write(&cmd).unwrap();
        plant.tick().unwrap();
        plant.read(&mut state).unwrap();
        for (v, l) in state.qd.iter().zip(&limits) {
            fastest = fastest.max(v.abs() / l);
        }
    }
    fastest
}

#[test]
fn a_joint_far_behind_its_target_turns_no_faster_than_its_drive() {
    // Half a radian at the shoulder and the elbow at once: what a blocked arm's target has
    // run ahead by when the obstacle gives way.
    let mut cfg = Config::default();
    let mut target = cfg.robot.home.clone();
    target[1] += 0.5;
    target[3] -= 0.5;
    let clamped = fastest_toward(&cfg, &target, 400);
    // (Within the constraint solver's 1 %: gravity acts on the joints after the motors.)
    assert!(clamped <= 1.01, "{clamped} of the speed limit");
    assert!(clamped > 0.9, "the drives ran at {clamped} of their limit");
    // Bullet's motor alone springs the joints at several times their limit.
    cfg.robot.drive_speed_factor = 0.0;
    let free = fastest_toward(&cfg, &target, 400);
    assert!(free > 2.0, "{free} of the speed limit without the clamp");
}

#[test]
fn an_arm_held_back_stops_lets_go_and_goes_home() {
    // A line that would take the fingertips 6 cm into the table: the table holds the arm back.
    let mut cfg = Config::default();
    cfg.control.max_following_error_rad = 0.1;
    let (mut ctl, _) = empty_table(&cfg);
    let into =
        primitives::prefer_closing(&top_down([-0.5, 0.0, -0.06], 0.0), &ctl.natural_closing());
    let above = nalgebra::Translation3::new(0.0, 0.0, 0.16) * into;
    let program = Program {
        kind: PrimitiveKind::Grasp,
        steps: vec![Step::JointToPose(above), Step::LineTo(into)],
        on_failure: vec![],
    };
    let out = ctl.run(&program).unwrap();
    assert_eq!(
        out.kind,
        pushgrasp::control::OutcomeKind::Blocked,
        "{out:?}"
    );
    let fault = out.fault.as_ref().unwrap();
    assert!(
        fault.blocked && fault.what.contains("following error"),
        "{fault:?}"
    );
    // Back home, the command where the arm is (no spring left wound).
    let home = ctl.home().to_vec();
    ctl.hold(200).unwrap();
    let q = ctl.state().q.clone();
    for (a, b) in q.iter().zip(&home) {
        assert!((a - b).abs() < 0.01, "{q:?} against home {home:?}");
    }
    // Without the check the same line presses on into the table and runs to its end.
    let mut off = cfg.clone();
    off.control.max_following_error_rad = 0.0;
    let (mut ctl, _) = empty_table(&off);
    let out = ctl.run(&program).unwrap();
    assert_ne!(
        out.kind,
        pushgrasp::control::OutcomeKind::Blocked,
        "{out:?}"
    );
}

#[test]
fn fingers_opened_at_full_speed_stop_at_their_limit_while_the_world_settles() {
    // Traced (YCB, seed 2, trial 6, the grasp ending over the bin): the release ended with the
    // fingers still opening at their top speed, the end-of-action settle stepped the world
    // with that drive, and the fingers ran 2 m past their 77.5 mm stop; every later grasp
    // then read a gap of metres as "held". The model's limits now hold in the simulator.
    let cfg = Config::default();
    let (mut ctl, model) = empty_table(&cfg);
    let program = Program {
        kind: PrimitiveKind::Grasp,
        steps: vec![
            Step::Gripper(GripperCommand::CLOSE, 800),
            Step::Release(1000),
        ],
        on_failure: vec![],
    };
    ctl.run(&program).unwrap();
    ctl.robot.world.settle().unwrap();
    ctl.robot.world.step(3000).unwrap();
    let links = model.body_links();
    let n = links.iter().flatten().count();
    let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
    ctl.robot.world.robot_joints_into(&mut q, &mut qd).unwrap();
    let upper = model.joints[model.fingers[0]].upper;
    let fingers: Vec<f64> = model
        .fingers
        .iter()
        .map(|&j| q[links[j].expect("a finger is a link")])
        .collect();
    assert_eq!(fingers.len(), 2, "the two finger links");
    for f in fingers {
        assert!(
            f <= upper + 1e-3 && f >= upper - 0.01,
            "finger at {f} m, its stop at {upper}"
        );
    }
}
