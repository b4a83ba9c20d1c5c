//! The simulator's parameters: the config's `[sim]` (physics, settling, HACD) and `[scene]`.

use serde::{Deserialize, Serialize};

use crate::config::Workspace;
use crate::config::{all_positive, bad, nonneg, pos};
use crate::error::Result;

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
    /// Contact error reduction (Bullet's `erp2`): a penetration of d is undone at
    /// erp · d / dt per second. Default 0.05 (Bullet's 0.2 flung objects the arm pressed
    /// into at up to 4 m/s; docs/decisions.md "Simulation").
    pub contact_erp: f64,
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
            contact_erp: 0.05,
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
    /// Drop positions keep this far inside the workspace edge, m (an object reaching farther
    /// from its origin keeps its reach: `scene::drop_reach`). Default 0.08.
    pub drop_inset_m: f64,
    /// Gap between a dropped object and the highest body below it, m. Default 0.01.
    pub drop_gap_m: f64,
    /// Time simulated after each drop before the next, s. Default 0.1.
    pub drop_interval_s: f64,
    /// Arrangements: an object listed more than `strict_overlap_m` inside the table or another
    /// object is an error (`--strict`) instead of a reported correction. Default false.
    pub strict: bool,
    /// The overlap `strict` refuses, m. Default 0.002.
    pub strict_overlap_m: f64,
    /// Most objects a random scene may hold. Default 120: 5 cm blocks cover the 0.45 × 0.45 m
    /// workspace about once at 80, and drops pile beyond.
    pub max_objects: usize,
    /// Random clutter: rounds of dropping again, at a new random pose, every object that
    /// rolled or bounced out of the workspace (or off the table) while the scene was built
    /// (VPG restarts a scene whose objects left the workspace). Default 3; 0 = never.
    pub redrop_rounds: usize,
}

impl Default for SceneConfig {
    fn default() -> Self {
        Self {
            drop_inset_m: 0.08,
            drop_gap_m: 0.01,
            drop_interval_s: 0.1,
            strict: false,
            strict_overlap_m: 0.002,
            max_objects: 120,
            redrop_rounds: 3,
        }
    }
}

impl SimConfig {
    pub(crate) fn validate(&self, o: &str) -> Result<()> {
        let s = self;
        if !pos(s.dt_s) || s.dt_s > 0.1 {
            return Err(bad(o, "sim.dt_s", "must be in (0, 0.1] s"));
        }
        if !s.gravity_z.is_finite() {
            return Err(bad(o, "sim.gravity_z", "must be finite"));
        }
        if !(s.contact_erp > 0.0 && s.contact_erp <= 1.0) {
            return Err(bad(o, "sim.contact_erp", "must be in (0, 1]"));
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
    pub(crate) fn validate(&self, o: &str, ws: &Workspace) -> Result<()> {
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
        if self.max_objects == 0 || self.max_objects > 10_000 {
            return Err(bad(o, "scene.max_objects", "must be in 1..=10000"));
        }
        if !nonneg(self.strict_overlap_m) {
            return Err(bad(o, "scene.strict_overlap_m", "must be >= 0"));
        }
        Ok(())
    }
}
