//! Configuration: plain structs with documented fields (unit, default), `Default`, serde
//! with unknown keys rejected, and `validate()` naming the offending field.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::{Error, Result};

/// Everything a run is parameterised by. Load with [`Config::load`] or use `Config::default()`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    /// Master seed; every random stream derives from it by name. Default 0.
    pub seed: u64,
    /// Threads for libtorch and PCL. Default 2 (the project's reference machine).
    pub threads: usize,
    /// The workspace the robot clears.
    pub workspace: Workspace,
    /// Physics.
    pub sim: SimConfig,
    /// Scene generation.
    pub scene: SceneConfig,
    /// Cameras, clouds and heightmaps.
    pub perception: PerceptionConfig,
    /// The Q-networks.
    pub policy: PolicyConfig,
    /// The arm: mounting, postures, motor gains.
    pub robot: RobotConfig,
    /// The controller and the primitives.
    pub control: ControlConfig,
    /// The Robotiq gripper's register → physical mapping.
    pub gripper: crate::control::GripperModel,
    /// The GPG-style grasp candidate search (its cloud, hand and antipodal test).
    pub grasp: crate::grasp::GraspSearch,
    /// The push-change test between two depth heightmaps.
    pub change: crate::perception::change::ChangeTest,
}

impl Default for Config {
    fn default() -> Self {
        Self {
            seed: 0,
            threads: 2,
            workspace: Workspace::default(),
            sim: SimConfig::default(),
            scene: SceneConfig::default(),
            perception: PerceptionConfig::default(),
            policy: PolicyConfig::default(),
            robot: RobotConfig::default(),
            control: ControlConfig::default(),
            gripper: crate::control::GripperModel::default(),
            grasp: crate::grasp::GraspSearch::default(),
            change: crate::perception::change::ChangeTest::default(),
        }
    }
}

/// Axis-aligned workspace bounds in the world (table) frame, metres (DESIGN.md "Parameters").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Workspace {
    /// x range, m. Default [-0.724, -0.276].
    pub x: [f64; 2],
    /// y range, m. Default [-0.224, 0.224].
    pub y: [f64; 2],
    /// z range, m. Default [-0.0001, 0.4].
    pub z: [f64; 2],
}

impl Default for Workspace {
    fn default() -> Self {
        Self {
            x: [-0.724, -0.276],
            y: [-0.224, 0.224],
            z: [-0.0001, 0.4],
        }
    }
}

impl Workspace {
    /// Centre of the workspace on the table, m.
    pub fn centre(&self) -> [f64; 3] {
        [
            (self.x[0] + self.x[1]) / 2.0,
            (self.y[0] + self.y[1]) / 2.0,
            0.0,
        ]
    }
    /// Whether an arrangement may place an object's origin here: inside the x/y bounds and
    /// the z range (VPG's files park unused objects far below the table).
    pub fn contains_placement(&self, p: [f64; 3]) -> bool {
        self.contains_xy(p) && p[2] >= self.z[0] && p[2] <= self.z[1]
    }
    /// Whether a point's x/y lies inside the bounds (DESIGN.md "Conventions": by centre of mass).
    pub fn contains_xy(&self, p: [f64; 3]) -> bool {
        p[0] >= self.x[0] && p[0] <= self.x[1] && p[1] >= self.y[0] && p[1] <= self.y[1]
    }
}

/// Physics parameters of the Bullet world.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Fixed step, s. Default 0.001 (1 kHz, the KUKA FRI period).
    pub dt_s: f64,
    /// Gravity along z, m/s². Default -9.81.
    pub gravity_z: f64,
    /// Constraint-solver iterations per step. Default 20.
    pub solver_iterations: i32,
    /// Collision margin of object shapes, m. Default 0.0005: Bullet adds it outside convex
    /// hulls, so it inflates them (a 24 mm plate becomes 25 mm); boxes keep it inside.
    pub collision_margin_m: f64,
    /// Friction of objects and table. Default 0.6.
    pub friction: f64,
    /// Rolling friction of objects (stops cans and fruit rolling off the table). Default 0.003.
    pub rolling_friction: f64,
    /// Spinning friction of objects. Default 0.003.
    pub spinning_friction: f64,
    /// Restitution of objects. Default 0.0.
    pub restitution: f64,
    /// A body whose centre falls below this z has fallen off the table, m. Default -0.05.
    pub fall_z_m: f64,
    /// A body faster than this has exploded, m/s. Default 20.
    pub max_speed_m_s: f64,
    /// When a scene counts as settled.
    pub settle: SettleConfig,
    /// HACD parameters for concave meshes.
    pub hacd: HacdConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            dt_s: 0.001,
            gravity_z: -9.81,
            solver_iterations: 20,
            collision_margin_m: 0.0005,
            friction: 0.6,
            rolling_friction: 0.003,
            spinning_friction: 0.003,
            restitution: 0.0,
            fall_z_m: -0.05,
            max_speed_m_s: 20.0,
            settle: SettleConfig::default(),
            hacd: HacdConfig::default(),
        }
    }
}

/// Settle-until-still: all bodies slower than the thresholds for `still_ticks` in a row.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SettleConfig {
    /// Linear speed threshold, m/s. Default 0.005.
    pub linear_m_s: f64,
    /// Angular speed threshold, rad/s. Default 0.05.
    pub angular_rad_s: f64,
    /// Consecutive still ticks required. Default 50.
    pub still_ticks: u64,
    /// Give up after this many ticks (reported, not an error). Default 20000 (20 s at 1 kHz).
    pub max_ticks: u64,
}

impl Default for SettleConfig {
    fn default() -> Self {
        Self {
            linear_m_s: 0.005,
            angular_rad_s: 0.05,
            still_ticks: 50,
            max_ticks: 20_000,
        }
    }
}

/// Bullet HACD parameters (see docs/decisions.md for how they were chosen).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HacdConfig {
    /// Minimum number of clusters. Default 2.
    pub min_clusters: usize,
    /// Maximum vertices per convex hull. Default 64.
    pub max_vertices_per_hull: usize,
    /// Maximum concavity in HACD's normalised units (the mesh is rescaled to about 1000 across
    /// before decomposition). Default 100: bowl 13 hulls, mug 13, plate 6, cup 10.
    pub concavity: f64,
    /// Compacity weight. Default 0.1.
    pub compacity_weight: f64,
    /// Volume weight. Default 0.0.
    pub volume_weight: f64,
}

impl Default for HacdConfig {
    fn default() -> Self {
        Self {
            min_clusters: 2,
            max_vertices_per_hull: 64,
            concavity: 100.0,
            compacity_weight: 0.1,
            volume_weight: 0.0,
        }
    }
}

/// Random-clutter generation.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SceneConfig {
    /// Drop positions keep this far inside the workspace edge, m. Default 0.08.
    pub drop_inset_m: f64,
    /// Gap between a dropped object and the highest body below it, m. Default 0.01.
    pub drop_gap_m: f64,
    /// Time simulated after each drop before the next, s. Default 0.1.
    pub drop_interval_s: f64,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            drop_inset_m: 0.08,
            drop_gap_m: 0.01,
            drop_interval_s: 0.1,
        }
    }
}

/// One camera: a pinhole at `eye` looking at `target` (DESIGN.md "Conventions").
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Camera position, m, world frame. Default [-0.1, 0, 0.6] (the paper's robot-mounted view).
    pub eye: [f64; 3],
    /// Point looked at, m. Default the workspace centre [-0.5, 0, 0].
    pub target: [f64; 3],
    /// World direction that is up in the image. Default [0, 0, 1].
    pub up: [f64; 3],
    /// Image width, px. Default 640.
    pub width: usize,
    /// Image height, px. Default 480.
    pub height: usize,
    /// Perspective angle across the larger side, degrees. Default 54.7 (fx = fy ≈ 618.6 px).
    pub fov_deg: f64,
    /// Near clipping distance, m. Default 0.01.
    pub near_m: f64,
    /// Far clipping distance, m. Default 10.
    pub far_m: f64,
    /// Depth noise σ = sigma0 + sigma2·z² (m); both 0 (default) = exact depth.
    pub noise_sigma0_m: f64,
    /// Quadratic depth-noise coefficient, 1/m. Default 0.
    pub noise_sigma2_per_m: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            eye: [-0.1, 0.0, 0.6],
            target: [-0.5, 0.0, 0.0],
            up: [0.0, 0.0, 1.0],
            width: 640,
            height: 480,
            fov_deg: 54.7,
            near_m: 0.01,
            far_m: 10.0,
            noise_sigma0_m: 0.0,
            noise_sigma2_per_m: 0.0,
        }
    }
}

/// Perception parameters.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PerceptionConfig {
    /// The cameras (`[[perception.cameras]]`). Default two: the paper's view from (−0.1, 0, 0.6)
    /// and an opposite one from (−0.9, 0, 0.6), so that objects show opposing faces to the
    /// antipodal test (the paper's real set-up also fused a second, side-view camera).
    pub cameras: Vec<CameraConfig>,
    /// Heightmap pixel size, m. Default 0.002 (224 × 224 over the workspace).
    pub heightmap_resolution_m: f64,
    /// Points less than this above the table are the table, m. Default 0.002.
    pub table_clearance_m: f64,
    /// Statistical outlier removal neighbours; 0 (default) = off.
    pub outlier_k: usize,
    /// Statistical outlier removal threshold, standard deviations. Default 1.0.
    pub outlier_std: f64,
}

impl Default for PerceptionConfig {
    fn default() -> Self {
        Self {
            cameras: vec![
                CameraConfig::default(),
                CameraConfig {
                    eye: [-0.9, 0.0, 0.6],
                    ..CameraConfig::default()
                },
            ],
            heightmap_resolution_m: 0.002,
            table_clearance_m: 0.002,
            outlier_k: 0,
            outlier_std: 1.0,
        }
    }
}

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
    /// Fraction of the speed limits that planned moves use. Default 0.6.
    pub speed_scale: f64,
    /// Motor position gain (Bullet's joint-motor kp). Default 0.3.
    pub kp: f64,
    /// Motor velocity gain (kd). Default 1.0.
    pub kd: f64,
    /// Finger-pad friction. Default 1.0.
    pub finger_friction: f64,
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
            speed_scale: 0.6,
            kp: 0.3,
            kd: 1.0,
            finger_friction: 1.0,
            finger_kp: 0.5,
            finger_kd: 0.5,
            ik: crate::robot::IkOptions::default(),
        }
    }
}

/// The control loop and the push/grasp primitives (DESIGN.md "The control loop", "Conventions").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Ticks from a decision request to its action. Default 250 (250 ms at 1 kHz).
    pub latency_ticks: u64,
    /// Tool speed on straight lines, m/s. Default 0.25.
    pub line_speed_m_s: f64,
    /// Tool acceleration on straight lines, m/s². Default 1.5.
    pub line_accel_m_s2: f64,
    /// Push length, m. Default 0.10.
    pub push_length_m: f64,
    /// Approach and retreat height above a push start, m. Default 0.10.
    pub push_approach_m: f64,
    /// Fingertip clearance above the local surface when pushing, m. Default 0.005.
    pub push_clearance_m: f64,
    /// Pre-grasp offset along the approach axis, m. Default 0.10.
    pub pregrasp_m: f64,
    /// Lift after closing, m. Default 0.15.
    pub lift_m: f64,
    /// Tool height the arm rises to before moving across the table (to the bin, or onto a
    /// pre-grasp), m. Default 0.30.
    pub transfer_height_m: f64,
    /// Fraction of the planned joint speed used while carrying an object. Default 0.35.
    pub carry_speed_scale: f64,
    /// Ticks to let the fingers close. Default 500.
    pub close_ticks: u64,
    /// A grasp holds when the finger gap after lifting exceeds this, m. Default 0.003 (a plate
    /// rim pinched across its 4 mm wall leaves ≈ 4.5 mm).
    pub grasp_gap_threshold_m: f64,
    /// Where held objects are released: tool position, m. Default [-0.12, -0.25, 0.25] (beside the
    /// workspace, near the base, outside the camera's crop).
    pub bin: [f64; 3],
    /// Bodies whose centre comes within this box (x, y half sizes about `bin`) below 0.3 m are
    /// removed as binned, m. Default [0.14, 0.14]: wide enough that a released can cannot roll
    /// out before it is caught (it stays clear of the workspace and the pedestal).
    pub bin_half: [f64; 2],
    /// Expected width of VPG's top-down grasps and the scripted ones, m. Default 0.06.
    pub topdown_grasp_width_m: f64,
    /// How the decision task runs: "inline" (default), "worker" (overlapped with the servo
    /// task's L ticks of holding; the same trajectory) or "real_time" (ticks paced to the wall
    /// clock).
    pub decision_mode: crate::control::DecisionMode,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            latency_ticks: 250,
            line_speed_m_s: 0.25,
            line_accel_m_s2: 1.5,
            push_length_m: 0.10,
            push_approach_m: 0.10,
            push_clearance_m: 0.005,
            pregrasp_m: 0.10,
            lift_m: 0.15,
            transfer_height_m: 0.30,
            carry_speed_scale: 0.35,
            close_ticks: 500,
            grasp_gap_threshold_m: 0.003,
            bin: [-0.12, -0.25, 0.25],
            bin_half: [0.14, 0.14],
            topdown_grasp_width_m: 0.06,
            decision_mode: crate::control::DecisionMode::Inline,
        }
    }
}

/// The Q-networks' architecture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// Trunk: "light" (default, sized for 2 CPU cores) or "densenet121" (the paper's).
    pub trunk: crate::policy::trunk::TrunkKind,
    /// Base width of the light trunk (its output has 2× this many channels). Default 32.
    pub light_width: i64,
    /// Push rotations. Default 16 (22.5° steps).
    pub rotations: i64,
    /// Rotate the "inputs" (default, the paper's) or the trunk "features" (faster).
    pub rotate: crate::policy::push_net::RotateMode,
    /// Optional torchvision DenseNet-121 ImageNet weights (`.ot` or `.npz`, `features.*` names).
    pub imagenet_weights: Option<std::path::PathBuf>,
    /// SGD learning rate. Default 1e-4 (VPG's).
    pub learning_rate: f64,
    /// SGD momentum. Default 0.9 (VPG's).
    pub momentum: f64,
    /// SGD weight decay. Default 2e-5 (VPG's).
    pub weight_decay: f64,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            trunk: crate::policy::trunk::TrunkKind::Light,
            light_width: 32,
            rotations: 16,
            rotate: crate::policy::push_net::RotateMode::Inputs,
            imagenet_weights: None,
            learning_rate: 1e-4,
            momentum: 0.9,
            weight_decay: 2e-5,
        }
    }
}

impl Config {
    /// The grasp search as the environment runs it: the configured search with the config's
    /// threads and the primitives' pre-grasp and lift.
    pub fn grasp_search(&self) -> crate::grasp::GraspSearch {
        crate::grasp::GraspSearch {
            threads: self.threads,
            pregrasp: self.control.pregrasp_m,
            lift: self.control.lift_m,
            ..self.grasp.clone()
        }
    }

    /// A stable hash of the whole configuration (recorded with saved nets and results).
    pub fn hash(&self) -> String {
        let text = toml::to_string(self).unwrap_or_default();
        format!("{:016x}", crate::rng::fnv1a(text.as_bytes()))
    }
}

/// A configuration error naming the file (or `<memory>`) and the field.
pub(crate) fn bad(path: &str, field: &str, reason: impl Into<String>) -> Error {
    Error::Config {
        path: path.into(),
        field: field.into(),
        reason: reason.into(),
    }
}

impl Config {
    /// Reads and validates a TOML file. Unknown keys are errors.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        Self::from_toml(&text, &path.display().to_string())
    }

    /// Parses and validates TOML text; `origin` names it in errors.
    pub fn from_toml(text: &str, origin: &str) -> Result<Self> {
        let cfg: Config = toml::from_str(text).map_err(|e| {
            let line = e.span().map(|s| text[..s.start].matches('\n').count() + 1);
            let at = line
                .map(|l| format!("line {l}"))
                .unwrap_or_else(|| "?".into());
            bad(origin, &at, e.message().to_string())
        })?;
        cfg.validate_as(origin)?;
        Ok(cfg)
    }

    /// Checks every field; the error names the first bad one.
    pub fn validate(&self) -> Result<()> {
        self.validate_as("<memory>")
    }

    fn validate_as(&self, o: &str) -> Result<()> {
        if self.threads == 0 || self.threads > 256 {
            return Err(bad(o, "threads", "must be in 1..=256"));
        }
        self.workspace.validate(o)?;
        self.sim.validate(o)?;
        self.scene.validate(o, &self.workspace)?;
        self.perception.validate(o)?;
        self.grasp.validate(o)?;
        self.change.validate(o)?;
        self.policy.validate(o)?;
        self.robot.validate(o)?;
        self.gripper.validate(o)?;
        self.control.validate(o)?;
        Ok(())
    }
}

/// Checks helpers shared by the sections' `validate`: a value is positive / non-negative.
pub(crate) fn pos(v: f64) -> bool {
    v.is_finite() && v > 0.0
}
pub(crate) fn nonneg(v: f64) -> bool {
    v.is_finite() && v >= 0.0
}

/// The first `(name, value)` that is not > 0, as a config error.
pub(crate) fn all_positive(o: &str, section: &str, fields: &[(&str, f64)]) -> Result<()> {
    match fields.iter().find(|(_, v)| !pos(*v)) {
        Some((name, _)) => Err(bad(o, &format!("{section}.{name}"), "must be > 0")),
        None => Ok(()),
    }
}

impl Workspace {
    fn validate(&self, o: &str) -> Result<()> {
        for (name, r) in [
            ("workspace.x", self.x),
            ("workspace.y", self.y),
            ("workspace.z", self.z),
        ] {
            if !(r[0].is_finite() && r[1].is_finite() && r[0] < r[1]) {
                return Err(bad(
                    o,
                    name,
                    format!("must be [min, max] with min < max, got {r:?}"),
                ));
            }
        }
        Ok(())
    }
}

impl SimConfig {
    fn validate(&self, o: &str) -> Result<()> {
        let s = self;
        if !pos(s.dt_s) || s.dt_s > 0.1 {
            return Err(bad(o, "sim.dt_s", "must be in (0, 0.1] s"));
        }
        if !s.gravity_z.is_finite() {
            return Err(bad(o, "sim.gravity_z", "must be finite"));
        }
        if s.solver_iterations < 1 || s.solver_iterations > 1000 {
            return Err(bad(o, "sim.solver_iterations", "must be in 1..=1000"));
        }
        if !nonneg(s.collision_margin_m) || s.collision_margin_m > 0.01 {
            return Err(bad(o, "sim.collision_margin_m", "must be in [0, 0.01] m"));
        }
        for (name, v) in [
            ("sim.friction", s.friction),
            ("sim.rolling_friction", s.rolling_friction),
            ("sim.spinning_friction", s.spinning_friction),
            ("sim.restitution", s.restitution),
        ] {
            if !nonneg(v) {
                return Err(bad(o, name, "must be finite and >= 0"));
            }
        }
        if !s.fall_z_m.is_finite() || s.fall_z_m >= 0.0 {
            return Err(bad(o, "sim.fall_z_m", "must be below the table (< 0)"));
        }
        all_positive(
            o,
            "sim",
            &[
                ("max_speed_m_s", s.max_speed_m_s),
                ("settle.linear_m_s", s.settle.linear_m_s),
                ("settle.angular_rad_s", s.settle.angular_rad_s),
                ("hacd.concavity", s.hacd.concavity),
            ],
        )?;
        if s.settle.still_ticks == 0 || s.settle.max_ticks < s.settle.still_ticks {
            return Err(bad(o, "sim.settle", "need 0 < still_ticks <= max_ticks"));
        }
        if s.hacd.max_vertices_per_hull < 4 {
            return Err(bad(o, "sim.hacd.max_vertices_per_hull", "must be >= 4"));
        }
        Ok(())
    }
}

impl SceneConfig {
    fn validate(&self, o: &str, ws: &Workspace) -> Result<()> {
        let half_w = (ws.x[1] - ws.x[0]).min(ws.y[1] - ws.y[0]) / 2.0;
        if !nonneg(self.drop_inset_m) || self.drop_inset_m >= half_w {
            return Err(bad(
                o,
                "scene.drop_inset_m",
                "must be >= 0 and leave room inside the workspace",
            ));
        }
        if !nonneg(self.drop_interval_s) || self.drop_interval_s > 10.0 {
            return Err(bad(o, "scene.drop_interval_s", "must be in [0, 10] s"));
        }
        if !nonneg(self.drop_gap_m) {
            return Err(bad(o, "scene.drop_gap_m", "must be >= 0"));
        }
        Ok(())
    }
}

impl CameraConfig {
    fn validate(&self, o: &str, i: usize) -> Result<()> {
        let c = self;
        let f = |name: &str| format!("perception.cameras[{i}].{name}");
        if c.width == 0 || c.height == 0 || c.width * c.height > 16_000_000 {
            return Err(bad(o, &f("width"), "image must be 1..16M pixels"));
        }
        if !(c.fov_deg > 0.0 && c.fov_deg < 179.0) {
            return Err(bad(o, &f("fov_deg"), "must be in (0, 179) degrees"));
        }
        if !(c.near_m > 0.0 && c.far_m > c.near_m && c.far_m.is_finite()) {
            return Err(bad(o, &f("near_m"), "need 0 < near_m < far_m"));
        }
        if c.eye
            .iter()
            .chain(&c.target)
            .chain(&c.up)
            .any(|v| !v.is_finite())
        {
            return Err(bad(o, &f("eye"), "eye, target and up must be finite"));
        }
        if !nonneg(c.noise_sigma0_m) || !nonneg(c.noise_sigma2_per_m) {
            return Err(bad(
                o,
                &f("noise_sigma0_m"),
                "noise coefficients must be >= 0",
            ));
        }
        Ok(())
    }
}

impl PerceptionConfig {
    fn validate(&self, o: &str) -> Result<()> {
        if self.cameras.is_empty() {
            return Err(bad(o, "perception.cameras", "needs at least one camera"));
        }
        for (i, c) in self.cameras.iter().enumerate() {
            c.validate(o, i)?;
        }
        all_positive(
            o,
            "perception",
            &[
                ("heightmap_resolution_m", self.heightmap_resolution_m),
                ("outlier_std", self.outlier_std),
            ],
        )?;
        if !nonneg(self.table_clearance_m) {
            return Err(bad(o, "perception.table_clearance_m", "must be >= 0"));
        }
        Ok(())
    }
}

impl PolicyConfig {
    fn validate(&self, o: &str) -> Result<()> {
        if !(1..=64).contains(&self.rotations) {
            return Err(bad(o, "policy.rotations", "must be in 1..=64"));
        }
        if !(4..=512).contains(&self.light_width) || self.light_width % 2 != 0 {
            return Err(bad(o, "policy.light_width", "must be even and in 4..=512"));
        }
        all_positive(o, "policy", &[("learning_rate", self.learning_rate)])?;
        if !(nonneg(self.momentum) && self.momentum < 1.0) || !nonneg(self.weight_decay) {
            return Err(bad(
                o,
                "policy.momentum",
                "momentum must be in [0, 1) and weight_decay >= 0",
            ));
        }
        Ok(())
    }
}

impl RobotConfig {
    fn validate(&self, o: &str) -> Result<()> {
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
        if !(r.speed_scale > 0.0 && r.speed_scale <= 1.0) {
            return Err(bad(o, "robot.speed_scale", "must be in (0, 1]"));
        }
        r.ik.validate(o)
    }
}

impl ControlConfig {
    fn validate(&self, o: &str) -> Result<()> {
        let c = self;
        all_positive(
            o,
            "control",
            &[
                ("line_speed_m_s", c.line_speed_m_s),
                ("line_accel_m_s2", c.line_accel_m_s2),
                ("push_length_m", c.push_length_m),
                ("push_approach_m", c.push_approach_m),
                ("pregrasp_m", c.pregrasp_m),
                ("lift_m", c.lift_m),
                ("transfer_height_m", c.transfer_height_m),
                ("grasp_gap_threshold_m", c.grasp_gap_threshold_m),
                ("topdown_grasp_width_m", c.topdown_grasp_width_m),
            ],
        )?;
        if !(c.carry_speed_scale > 0.0 && c.carry_speed_scale <= 1.0) {
            return Err(bad(o, "control.carry_speed_scale", "must be in (0, 1]"));
        }
        if !nonneg(c.push_clearance_m) || c.close_ticks == 0 {
            return Err(bad(
                o,
                "control.close_ticks",
                "close_ticks must be > 0 and push_clearance_m >= 0",
            ));
        }
        if c.latency_ticks > 1_000_000 {
            return Err(bad(o, "control.latency_ticks", "must be <= 1000000"));
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_validate_and_round_trip() {
        let c = Config::default();
        c.validate().unwrap();
        let text = toml::to_string(&c).unwrap();
        assert_eq!(Config::from_toml(&text, "t").unwrap(), c);
    }

    #[test]
    fn unknown_key_is_rejected_with_line() {
        let e = Config::from_toml("seed = 1\n[sim]\ndt = 0.001\n", "cfg.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("cfg.toml") && e.contains("line 3") && e.contains("dt"),
            "{e}"
        );
    }

    #[test]
    fn bad_value_names_field() {
        let e = Config::from_toml("[sim]\ndt_s = -1.0\n", "c")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sim.dt_s"), "{e}");
        let e = Config::from_toml("[sim.settle]\nstill_ticks = 0\n", "c")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sim.settle"), "{e}");
    }
}
