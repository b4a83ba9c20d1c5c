//! The Robotiq 3-finger in pinch mode, commanded like its registers: position, speed and
//! force, each 0–255 (position 0 = open, 255 = closed).

use serde::Serialize;

/// Register values sent to the gripper.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct GripperCommand {
    pub position: u8,
    pub speed: u8,
    pub force: u8,
}

impl GripperCommand {
    /// Fully open at full speed, gentle force.
    pub const OPEN: GripperCommand = GripperCommand {
        position: 0,
        speed: 255,
        force: 100,
    };
    /// Fully closed at full speed and force.
    pub const CLOSE: GripperCommand = GripperCommand {
        position: 255,
        speed: 255,
        force: 255,
    };
}

/// The register → physical mapping (datasheet: aperture up to ≈ 155 mm, force ≈ 15–60 N);
/// the config's `[gripper]` section.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GripperModel {
    /// Gap between the pads at position 0, m. Default 0.155.
    pub max_aperture: f64,
    /// Closing speed at speed register 0, m/s of gap. Default 0.022.
    pub min_speed: f64,
    /// Closing speed at speed register 255, m/s of gap. Default 0.22.
    pub max_speed: f64,
    /// Grip force at force register 0, N. Default 15.
    pub min_force: f64,
    /// Grip force at force register 255, N. Default 60.
    pub max_force: f64,
}

impl Default for GripperModel {
    fn default() -> Self {
        Self {
            max_aperture: 0.155,
            min_speed: 0.022,
            max_speed: 0.22,
            min_force: 15.0,
            max_force: 60.0,
        }
    }
}

impl GripperModel {
    /// Checks the `[gripper]` section.
    pub fn validate(&self, o: &str) -> crate::error::Result<()> {
        crate::config::all_positive(
            o,
            "gripper",
            &[
                ("max_aperture", self.max_aperture),
                ("min_speed", self.min_speed),
                ("max_force", self.max_force),
            ],
        )?;
        if !(self.max_speed >= self.min_speed
            && self.max_force >= self.min_force
            && crate::config::nonneg(self.min_force))
        {
            return Err(crate::config::bad(
                o,
                "gripper.max_speed",
                "need min_speed <= max_speed and 0 <= min_force <= max_force",
            ));
        }
        Ok(())
    }
    /// Target gap for a position register, m.
    pub fn gap(&self, position: u8) -> f64 {
        self.max_aperture * (1.0 - position as f64 / 255.0)
    }
    /// The position register for a gap (rounded toward more open).
    pub fn position_for(&self, gap: f64) -> u8 {
        (255.0 * (1.0 - (gap / self.max_aperture).clamp(0.0, 1.0))).floor() as u8
    }
    /// Gap speed for a speed register, m/s.
    pub fn speed(&self, speed: u8) -> f64 {
        self.min_speed + (self.max_speed - self.min_speed) * speed as f64 / 255.0
    }
    /// Force for a force register, N.
    pub fn force(&self, force: u8) -> f64 {
        self.min_force + (self.max_force - self.min_force) * force as f64 / 255.0
    }
}

/// The gripper's own servo: ramps the gap set-point toward the register target.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GripperServo {
    pub model: GripperModel,
    pub command: GripperCommand,
    /// Current gap set-point, m.
    pub setpoint: f64,
}

impl GripperServo {
    /// Starts open.
    pub fn new(model: GripperModel) -> Self {
        Self {
            model,
            command: GripperCommand::OPEN,
            setpoint: model.max_aperture,
        }
    }

    /// A new register command, the fingers now `gap` apart: the gripper's position controller
    /// moves on from where the fingers are (after squeezing an object the setpoint is far
    /// inside it, and a ramp from there would keep squeezing before it lets go).
    pub fn set(&mut self, command: GripperCommand, gap: f64) {
        self.command = command;
        self.setpoint = gap.clamp(0.0, self.model.max_aperture);
    }

    /// Advances one tick of `dt` s; returns (per-finger position target m, force N).
    pub fn tick(&mut self, dt: f64) -> (f64, f64) {
        let target = self.model.gap(self.command.position);
        let step = self.model.speed(self.command.speed) * dt;
        self.setpoint += (target - self.setpoint).clamp(-step, step);
        (self.setpoint / 2.0, self.model.force(self.command.force))
    }
}
