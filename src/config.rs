//! Configuration: plain structs with documented fields (unit, default), `Default`, serde
//! with unknown keys rejected, and `validate()` naming the offending field.

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::{Error, Result};

pub use crate::control::params::ControlConfig;
pub use crate::perception::params::{CameraConfig, PerceptionConfig};
pub use crate::policy::params::PolicyConfig;
pub use crate::robot::params::RobotConfig;
pub use crate::sim::params::{HacdConfig, SceneConfig, SettleConfig, SimConfig};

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
    /// Online Q-learning (`train`).
    pub train: crate::learn::TrainConfig,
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
            train: crate::learn::TrainConfig::default(),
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
    /// The bounds grown by `m` on every side of x and y (z unchanged), m.
    pub fn grown(&self, m: f64) -> Workspace {
        Workspace {
            x: [self.x[0] - m, self.x[1] + m],
            y: [self.y[0] - m, self.y[1] + m],
            z: self.z,
        }
    }
    /// Whether a point's x/y lies inside the bounds (DESIGN.md "Conventions": by centre of mass).
    pub fn contains_xy(&self, p: [f64; 3]) -> bool {
        p[0] >= self.x[0] && p[0] <= self.x[1] && p[1] >= self.y[0] && p[1] <= self.y[1]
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

    /// The first setting (dotted path) where `self` and `other` differ, if any.
    pub fn first_difference(&self, other: &Config) -> Option<String> {
        fn walk(a: &toml::Value, b: &toml::Value, at: &str) -> Option<String> {
            match (a, b) {
                (toml::Value::Table(x), toml::Value::Table(y)) => {
                    let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
                    keys.sort();
                    keys.dedup();
                    keys.into_iter().find_map(|k| {
                        let path = if at.is_empty() {
                            k.clone()
                        } else {
                            format!("{at}.{k}")
                        };
                        match (x.get(k), y.get(k)) {
                            (Some(p), Some(q)) => walk(p, q, &path),
                            _ => Some(path),
                        }
                    })
                }
                _ if a == b => None,
                _ => Some(format!("{at} ({a} vs {b})")),
            }
        }
        let a = toml::Value::try_from(self).ok()?;
        let b = toml::Value::try_from(other).ok()?;
        walk(&a, &b, "")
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
        self.train.validate(o)?;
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
    fn syntax_errors_name_the_file_and_line() {
        let e = Config::from_toml("seed = 1\n[sim\ndt_s = 0.001\n", "my.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("my.toml") && e.contains("line 2"), "{e}");
    }

    #[test]
    fn every_section_is_reachable_from_toml() {
        let text = "[grasp]\nvoxel = 0.004\n[grasp.hand]\ndepth = 0.05\n[change]\nmin_pixels = 100\n\
                    [gripper]\nmax_force = 40.0\n[robot.ik]\nrestarts = 2\n[control]\ndecision_mode = \"worker\"\n";
        let c = Config::from_toml(text, "t").unwrap();
        assert_eq!(c.grasp.voxel, 0.004);
        assert_eq!(c.grasp.hand.depth, 0.05);
        assert_eq!(c.grasp_search().voxel, 0.004);
        assert_eq!(c.change.min_pixels, 100);
        assert_eq!(c.gripper.max_force, 40.0);
        assert_eq!(c.robot.ik.restarts, 2);
        assert_eq!(
            c.control.decision_mode,
            crate::control::DecisionMode::Worker
        );
        let e = Config::from_toml("[grasp]\nnormal_radius = -1\n", "t")
            .unwrap_err()
            .to_string();
        assert!(e.contains("grasp.normal_radius"), "{e}");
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
