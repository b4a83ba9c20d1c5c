//! The arm and its mounting: the config's `[robot]`.

use serde::{Deserialize, Serialize};

use crate::config::{all_positive, bad};
use crate::error::Result;

/// The arm and how it is mounted (see docs/decisions.md "Robot").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RobotConfig {
    /// URDF; default (none) = the project's iiwa 14 + Robotiq pinch model.
    pub urdf: Option<std::path::PathBuf>,
    /// Base position, m. Default [-0.5, -0.40, 0.32]: beside the workspace on a pedestal.
    pub base: [f64; 3],
    /// Base yaw about +z, degrees. Default -90 (the arm's forward, base −x, faces +y).
    pub base_yaw_deg: f64,
    /// Put a static pedestal under an elevated base. Default true.
    pub pedestal: bool,
    /// Parked posture (out of the camera's view), rad. Default [0, 0.35, 0, -0.3, 0, 0.5, 0].
    pub home: Vec<f64>,
    /// IK start and null-space rest posture, rad: tool pointing down, elbow up, wrist away
    /// from its singularity (joint 6 ≈ −1 rad). Default [0, -0.5, 0, 1.6, 0, -1.04, 0].
    pub rest: Vec<f64>,
    /// Joint acceleration limit of the guard, rad/s² (the datasheet gives none). Default 10;
    /// planned joint moves use `speed_scale` of it.
    pub accel_limit: f64,
    /// Fraction of the speed limits that planned moves use. Default 0.9.
    pub speed_scale: f64,
    /// Motor position gain (Bullet's joint-motor kp). Default 0.3.
    pub kp: f64,
    /// Motor velocity gain (kd). Default 1.0.
    pub kd: f64,
    /// The arm drives' top speed as a fraction of the URDF's velocity limits: the velocity a
    /// joint motor asks for is clamped to it, so a joint held back by an obstacle (its target
    /// run ahead) does not spring free faster than a real drive could turn (docs/decisions.md
    /// "Robot"). 0 = no clamp (Bullet's motor alone, the force limit its only bound). Default 1.
    pub drive_speed_factor: f64,
    /// Finger-pad friction (Bullet multiplies it with the object's: 3.0 × 0.6 = 1.8, rubber pads;
    /// docs/decisions.md "Robot"). Default 3.0.
    pub finger_friction: f64,
    /// Finger-pad contact stiffness, N/m: a pad that gives under load (Bullet's per-body contact
    /// stiffness and damping; the contact then spreads over more points). 0 = rigid, as
    /// every other body. Default 0.
    pub finger_contact_stiffness: f64,
    /// Finger-pad contact damping, N·s/m (used with a stiffness). Default 0.
    pub finger_contact_damping: f64,
    /// Whether the pads' contacts keep friction anchors: Bullet keeps a sticking contact's
    /// point from step to step and corrects the tangential drift between its two sides, so a
    /// held object does not creep out of the pads under a constant load (docs/decisions.md
    /// "Robot": a one-sided pinch held through the rise and the carry 97 % of the time with
    /// them, 87 % without). Default true.
    pub finger_friction_anchor: bool,
    /// Finger-pad spinning friction: Bullet multiplies it with the object's
    /// (`sim.spinning_friction`), and a pad's contact resists turning about its normal up to
    /// the product (m) times its normal force, as a rubber pad's contact patch does; at 0 only
    /// the spread of a contact's points resists a pinched object turning about the closing
    /// axis (docs/decisions.md "Robot").
    /// Default 0.
    pub finger_spinning_friction: f64,
    /// Finger motor position gain. Default 0.5.
    pub finger_kp: f64,
    /// Finger motor velocity gain. Default 0.5.
    pub finger_kd: f64,
    /// Inverse-kinematics tolerances and effort (planned moves; the line and filter checks
    /// derive theirs from it).
    pub ik: crate::robot::IkOptions,
}

impl Default for RobotConfig {
    fn default() -> Self {
        Self {
            urdf: None,
            base: [-0.5, -0.40, 0.32],
            base_yaw_deg: -90.0,
            pedestal: true,
            home: vec![0.0, 0.35, 0.0, -0.3, 0.0, 0.5, 0.0],
            rest: vec![0.0, -0.5, 0.0, 1.6, 0.0, -1.04, 0.0],
            accel_limit: 10.0,
            speed_scale: 0.9,
            kp: 0.3,
            kd: 1.0,
            drive_speed_factor: 1.0,
            finger_friction: 3.0,
            finger_contact_stiffness: 0.0,
            finger_contact_damping: 0.0,
            finger_friction_anchor: true,
            finger_spinning_friction: 0.0,
            finger_kp: 0.5,
            finger_kd: 0.5,
            ik: crate::robot::IkOptions::default(),
        }
    }
}

impl RobotConfig {
    pub(crate) fn validate(&self, o: &str) -> Result<()> {
        let r = self;
        if r.home.len() != r.rest.len() {
            return Err(bad(
                o,
                "robot.home",
                "home and rest need one value per arm joint",
            ));
        }
        if r.base
            .iter()
            .chain(r.home.iter())
            .chain(r.rest.iter())
            .any(|v| !v.is_finite())
            || !r.base_yaw_deg.is_finite()
        {
            return Err(bad(
                o,
                "robot.base",
                "base, base_yaw_deg, home and rest must be finite",
            ));
        }
        all_positive(
            o,
            "robot",
            &[
                ("accel_limit", r.accel_limit),
                ("kp", r.kp),
                ("kd", r.kd),
                ("finger_kp", r.finger_kp),
                ("finger_kd", r.finger_kd),
                ("finger_friction", r.finger_friction),
            ],
        )?;
        for (name, v) in [
            ("robot.finger_contact_stiffness", r.finger_contact_stiffness),
            ("robot.finger_contact_damping", r.finger_contact_damping),
        ] {
            if !crate::config::nonneg(v) {
                return Err(bad(o, name, "must be ≥ 0 (0 = rigid)"));
            }
        }
        if !crate::config::nonneg(r.finger_spinning_friction) {
            return Err(bad(
                o,
                "robot.finger_spinning_friction",
                "must be ≥ 0 (0 = none)",
            ));
        }
        if !(r.speed_scale > 0.0 && r.speed_scale <= 1.0) {
            return Err(bad(o, "robot.speed_scale", "must be in (0, 1]"));
        }
        if !(r.drive_speed_factor == 0.0 || r.drive_speed_factor >= r.speed_scale)
            || !r.drive_speed_factor.is_finite()
        {
            return Err(bad(
                o,
                "robot.drive_speed_factor",
                "must be 0 (no clamp) or at least speed_scale (slower drives would lag every planned move)",
            ));
        }
        r.ik.validate(o)
    }
}
