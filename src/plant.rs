//! The simulated plant: the `control::Robot` backend over the Bullet world. It applies each
//! command to the robot's joint motors, steps the physics once per tick, removes bodies that
//! fell off the table or were released over the bin, and reports the finger gap as the
//! gripper would (never which object is held).

use nalgebra::Isometry3;
use std::sync::Arc;

use crate::config::Config;
use crate::control::{Command, Robot, RobotState};
use crate::error::{Error, Result};
use crate::robot::{Kinematics, RobotModel};
use crate::sim::robot::MotorCommand;
use crate::sim::{ObjectId, World};

/// Where the bodies were at one tick (recorded for the viewer).
#[derive(Clone, Debug)]
pub struct BodyFrame {
    pub tick: u64,
    /// Every live object's pose (mesh frame → world).
    pub objects: Vec<(ObjectId, Isometry3<f64>)>,
    /// Every robot link's centre-of-mass frame (the frame its shapes are given in).
    pub links: Vec<Isometry3<f64>>,
}

/// An object, its name and where it was, for the step log.
type Placed = (ObjectId, String, nalgebra::Vector3<f64>);

/// The simulated iiwa (or any URDF arm) in a world.
pub struct SimPlant {
    pub world: World,
    arm: Vec<usize>,
    fingers: Vec<usize>,
    motors: MotorCommand,
    q: Vec<f64>,
    qd: Vec<f64>,
    kp: f64,
    kd: f64,
    finger_kp: f64,
    finger_kd: f64,
    /// A finger's top speed, m/s (half the gripper's top gap speed).
    finger_speed: f64,
    /// Per finger: driven at top speed (it passed it), not toward its target.
    finger_governed: Vec<bool>,
    bin: ([f64; 2], [f64; 2]),
    /// Bodies removed over the bin, by name.
    pub binned: Vec<String>,
    /// Record the bodies every this many ticks (`None`: not recorded).
    pub record_every: Option<u64>,
    /// The recorded frames, oldest first (taken by whoever shows them).
    pub frames: Vec<BodyFrame>,
    /// With debug logging: the step running and where each object was when it began.
    step_log: Option<(String, Vec<Placed>)>,
}

/// Loads the configured robot model, its mount and kinematics.
pub fn robot_setup(cfg: &Config) -> Result<(Arc<RobotModel>, Kinematics)> {
    let model = Arc::new(match &cfg.robot.urdf {
        Some(p) => RobotModel::load(p)?,
        None => RobotModel::default_robot()?,
    });
    if cfg.robot.rest.len() != model.dof() {
        return Err(Error::Config {
            path: "<config>".into(),
            field: "robot.rest".into(),
            reason: format!(
                "{} values for a {}-joint arm",
                cfg.robot.rest.len(),
                model.dof()
            ),
        });
    }
    let kin = kinematics(model.clone(), cfg, cfg.robot.rest.clone())?;
    Ok((model, kin))
}

/// The kinematics of `model` as the config mounts it, with rest posture `rest`: its IK options,
/// and the pedestal, if any, as the obstacle its links are kept out of.
pub fn kinematics(model: Arc<RobotModel>, cfg: &Config, rest: Vec<f64>) -> Result<Kinematics> {
    let mut kin = Kinematics::new(model, base_pose(cfg), rest)?;
    kin.ik = cfg.robot.ik;
    if let Some((half, c)) = mount(cfg).pedestal_box() {
        kin.set_obstacles(&[(
            [c[0] - half[0], c[1] - half[1], c[2] - half[2]],
            [c[0] + half[0], c[1] + half[1], c[2] + half[2]],
        )]);
    }
    Ok(kin)
}

/// How the configured robot is mounted and built into the simulator.
pub fn mount(cfg: &Config) -> crate::robot::model::Mount {
    crate::robot::model::Mount {
        base: base_pose(cfg),
        pedestal: cfg.robot.pedestal,
        finger_friction: cfg.robot.finger_friction,
        finger_contact: (
            cfg.robot.finger_contact_stiffness,
            cfg.robot.finger_contact_damping,
        ),
        finger_friction_anchor: cfg.robot.finger_friction_anchor,
        finger_spinning_friction: cfg.robot.finger_spinning_friction,
        link_friction: cfg.sim.friction,
        drive_speed_factor: cfg.robot.drive_speed_factor,
    }
}

/// The configured base pose.
pub fn base_pose(cfg: &Config) -> Isometry3<f64> {
    let [x, y, z] = cfg.robot.base;
    Isometry3::from_parts(
        nalgebra::Translation3::new(x, y, z),
        nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, cfg.robot.base_yaw_deg.to_radians()),
    )
}

impl SimPlant {
    /// Adds the robot to `world` at the arm posture `q_arm`, fingers open.
    pub fn new(mut world: World, model: &RobotModel, cfg: &Config, q_arm: &[f64]) -> Result<Self> {
        let mount = mount(cfg);
        let body = Arc::new(model.body(&mount));
        let map = model.body_links();
        let arm: Vec<usize> = model
            .arm
            .iter()
            .map(|&j| map[j].expect("arm joints are physical"))
            .collect();
        let fingers: Vec<usize> = model
            .fingers
            .iter()
            .map(|&j| map[j].expect("finger joints are physical"))
            .collect();
        let n = body.links.len();
        let n_fingers = fingers.len();
        let mut q0 = vec![0.0; n];
        for (k, &l) in arm.iter().enumerate() {
            q0[l] = q_arm[k];
        }
        for (k, &l) in fingers.iter().enumerate() {
            q0[l] = model.joints[model.fingers[k]].upper;
        }
        world.add_robot(body.clone(), &q0)?;
        let mut motors = MotorCommand {
            position: q0.clone(),
            velocity: vec![0.0; n],
            kp: vec![0.0; n],
            kd: vec![0.0; n],
            max_force: vec![0.0; n],
        };
        for (i, l) in body.links.iter().enumerate() {
            motors.max_force[i] = l.max_force;
            motors.kp[i] = cfg.robot.kp;
            motors.kd[i] = cfg.robot.kd;
        }
        let c = &cfg.control;
        let bin = (
            [c.bin[0] - c.bin_half[0], c.bin[0] + c.bin_half[0]],
            [c.bin[1] - c.bin_half[1], c.bin[1] + c.bin_half[1]],
        );
        Ok(Self {
            world,
            arm,
            fingers,
            motors,
            q: vec![0.0; n],
            qd: vec![0.0; n],
            kp: cfg.robot.kp,
            kd: cfg.robot.kd,
            finger_kp: cfg.robot.finger_kp,
            finger_kd: cfg.robot.finger_kd,
            finger_speed: cfg.gripper.max_speed / 2.0,
            finger_governed: vec![false; n_fingers],
            bin,
            binned: Vec::new(),
            record_every: None,
            step_log: None,
            frames: Vec::new(),
        })
    }

    /// The bodies now.
    pub fn body_frame(&self) -> Result<BodyFrame> {
        let objects = self
            .world
            .objects()
            .map(|(id, _)| Ok((id, self.world.pose(id)?)))
            .collect::<Result<_>>()?;
        Ok(BodyFrame {
            tick: self.world.tick(),
            objects,
            links: self.world.robot_com_poses()?,
        })
    }

    /// Whether the fingers are near fully open (so a body over the bin has been released).
    fn fingers_open(&self) -> bool {
        self.fingers.iter().all(|&l| self.q[l] > 0.05)
    }

    fn remove_binned(&mut self) -> Result<()> {
        let mut gone = Vec::new();
        for (id, o) in self.world.objects() {
            let c = self.world.centre_of_mass(id)?;
            if c.x >= self.bin.0[0]
                && c.x <= self.bin.0[1]
                && c.y >= self.bin.1[0]
                && c.y <= self.bin.1[1]
                && c.z < 0.3
                && self.fingers_open()
            {
                gone.push((id, o.model.name.clone()));
            }
        }
        for (id, name) in gone {
            self.world
                .remove(id, crate::sim::world::RemovalReason::ReleasedOverTheBin)?;
            self.binned.push(name);
        }
        Ok(())
    }
}

impl Robot for SimPlant {
    fn step_started(&mut self, name: &str) {
        if !tracing::enabled!(tracing::Level::DEBUG) {
            return;
        }
        let now: Vec<Placed> = self
            .world
            .objects()
            .filter_map(|(id, o)| {
                let p = self.world.pose(id).ok()?.translation.vector;
                Some((id, o.model.name.clone(), p))
            })
            .collect();
        let tick = self.world.tick();
        tracing::debug!(tick, step = name, "step started");
        if let Some((during, before)) = &self.step_log {
            for (id, object, was) in before {
                match now.iter().find(|(i, ..)| i == id) {
                    Some((.., p)) if (p - was).norm() > 0.01 => tracing::debug!(
                        tick,
                        during = during.as_str(),
                        object = object.as_str(),
                        id = id.0,
                        moved_mm = (p - was).norm() * 1e3,
                        x = p.x,
                        y = p.y,
                        z = p.z,
                        "object moved"
                    ),
                    None => tracing::debug!(
                        tick,
                        during = during.as_str(),
                        object = object.as_str(),
                        id = id.0,
                        reason = self
                            .world
                            .removals()
                            .iter()
                            .rev()
                            .find(|r| r.id == *id)
                            .map_or_else(|| "unknown".to_string(), |r| r.reason.to_string()),
                        "object removed"
                    ),
                    _ => {}
                }
            }
        }
        self.step_log = Some((name.to_string(), now));
    }

    fn dof(&self) -> usize {
        self.arm.len()
    }

    fn read(&mut self, s: &mut RobotState) -> Result<()> {
        self.world.robot_joints_into(&mut self.q, &mut self.qd)?;
        for (k, &l) in self.arm.iter().enumerate() {
            s.q[k] = self.q[l];
            s.qd[k] = self.qd[l];
        }
        let mut gap = 0.0;
        for (k, &l) in self.fingers.iter().enumerate() {
            s.fingers[k] = self.q[l];
            gap += self.q[l];
        }
        s.gripper_gap = gap;
        s.table_contacts = self.world.robot_table_contacts(0.002);
        Ok(())
    }

    fn write(&mut self, c: &Command) -> Result<()> {
        for (k, &l) in self.arm.iter().enumerate() {
            self.motors.position[l] = c.q[k];
            self.motors.velocity[l] = c.qd[k];
            self.motors.kp[l] = self.kp;
            self.motors.kd[l] = self.kd;
        }
        for (k, &l) in self.fingers.iter().enumerate() {
            // A finger that passed its drive's top speed (the object it squeezed slipped) is
            // driven at that speed until it stalls again or arrives; otherwise it follows the
            // commanded target, and a stalled one presses with the full force limit.
            let (q, qd) = (self.q[l], self.qd[l]);
            let to_go = c.finger_target - q;
            let v = self.finger_speed;
            let dt = self.world.config().dt_s;
            let g = &mut self.finger_governed[k];
            *g = if *g {
                qd.abs() > v / 2.0 && to_go.abs() > v * dt
            } else {
                qd.abs() > v && qd * to_go > 0.0
            };
            if *g {
                self.motors.position[l] = q;
                self.motors.velocity[l] = v.copysign(to_go);
                self.motors.kp[l] = 0.0;
                self.motors.kd[l] = 1.0;
            } else {
                self.motors.position[l] = c.finger_target;
                self.motors.velocity[l] = 0.0;
                self.motors.kp[l] = self.finger_kp;
                self.motors.kd[l] = self.finger_kd;
            }
            self.motors.max_force[l] = c.finger_force;
        }
        self.world.set_robot_motors(&self.motors)
    }

    fn tick(&mut self) -> Result<()> {
        self.world.step(1)?;
        if self.world.tick().is_multiple_of(5) {
            self.remove_binned()?;
        }
        if self.world.tick().is_multiple_of(20) {
            self.world.remove_fallen()?;
        }
        if let Some(n) = self.record_every {
            if self.world.tick().is_multiple_of(n) {
                let f = self.body_frame()?;
                self.frames.push(f);
            }
        }
        Ok(())
    }
}
