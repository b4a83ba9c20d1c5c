//! Physics throughput: N objects dropped as the scene generator drops them, the arm holding
//! its home pose, T simulated seconds timed step by step.

use serde::Serialize;
use std::time::{Duration, Instant};

use crate::config::Config;
use crate::control::{Command, Robot};
use crate::error::{Error, Result};
use crate::plant::{robot_setup, SimPlant};
use crate::rng::Seeds;
use crate::sim::{scene, ShapeSet, World};

/// What `bench sim` measured.
#[derive(Clone, Debug, Serialize)]
pub struct SimReport {
    pub objects: usize,
    pub hz: f64,
    pub seconds: f64,
    pub steps: u64,
    pub repeat: usize,
    /// Median over repetitions.
    pub steps_per_s: f64,
    pub all_steps_per_s: Vec<f64>,
    pub objects_left: usize,
}

/// Times `seconds` of simulation at `cfg.sim.dt_s` with `objects` training-set objects,
/// `repeat` times.
pub fn steps_per_second(
    cfg: &Config,
    objects: usize,
    seconds: f64,
    repeat: usize,
    export: Option<&std::path::Path>,
) -> Result<SimReport> {
    if !(seconds.is_finite() && seconds > 0.0) || repeat == 0 {
        return Err(Error::invalid(
            "bench sim",
            "seconds must be > 0 and repeat >= 1",
        ));
    }
    let hz = 1.0 / cfg.sim.dt_s;
    let steps = (seconds * hz).round() as u64;
    let mut rates = Vec::with_capacity(repeat);
    let mut left = 0;
    let (model, _) = robot_setup(cfg)?;
    for r in 0..repeat {
        let mut plant = SimPlant::new(World::new(&cfg.sim)?, &model, cfg, &cfg.robot.home)?;
        let n = cfg.robot.home.len();
        plant.write(&Command {
            q: cfg.robot.home.clone(),
            qd: vec![0.0; n],
            finger_target: cfg.gripper.max_aperture / 2.0,
            finger_force: cfg
                .gripper
                .force(crate::control::GripperCommand::OPEN.force),
        })?;
        let world = &mut plant.world;
        let drops = scene::plan_drops(ShapeSet::Train, objects, &Seeds::new(cfg.seed), cfg)?;
        let interval = scene::drop_interval_ticks(cfg, cfg.sim.dt_s).max(1);
        let mut stepping = Duration::ZERO;
        let mut next = drops.iter();
        let mut placed = Vec::new();
        for tick in 0..steps {
            if tick % interval == 0 {
                if let Some(d) = next.next() {
                    let id = scene::add_drop(world, d, cfg)?;
                    if r == 0 && export.is_some() {
                        placed.push(ExportedDrop::new(tick, &d.model, &world.pose(id)?));
                    }
                }
            }
            let t = Instant::now();
            world.step(1)?;
            stepping += t.elapsed();
        }
        world.remove_fallen()?;
        left = world.len();
        if let (0, Some(path)) = (r, export) {
            write_export(path, cfg, steps, placed)?;
        }
        let rate = steps as f64 / stepping.as_secs_f64();
        tracing::info!(repeat = r, steps_per_s = rate.round(), "bench sim");
        rates.push(rate);
    }
    Ok(SimReport {
        objects,
        hz,
        seconds,
        steps,
        repeat,
        steps_per_s: super::median(&rates),
        all_steps_per_s: rates,
        objects_left: left,
    })
}

/// One drop of the benchmark as another simulator can replay it: when, what shape, where.
#[derive(Clone, Debug, Serialize)]
pub struct ExportedDrop {
    /// The tick it was added at (before that tick's step).
    pub tick: u64,
    pub name: String,
    pub mass_kg: f64,
    /// Centre of mass in the object frame, m.
    pub com: [f64; 3],
    /// Principal moments of inertia, kg·m², and the principal frame's rotation in the object
    /// frame (x, y, z, w).
    pub inertia: [f64; 3],
    pub principal: [f64; 4],
    /// The collision shape in the object frame: `{"box": half extents}`, `{"cylinder":
    /// [radius, half height]}` (z axis), `{"sphere": radius}` or `{"convex": [hull, …]}` with
    /// each hull's vertices, m.
    pub collision: serde_json::Value,
    /// The object frame in the world where it was added: position, m; orientation (x, y, z, w).
    pub position: [f64; 3],
    pub orientation: [f64; 4],
}

impl ExportedDrop {
    fn new(
        tick: u64,
        m: &crate::sim::objects::ObjectModel,
        pose: &nalgebra::Isometry3<f64>,
    ) -> Self {
        use crate::sim::objects::Collision;
        let q = |r: &nalgebra::UnitQuaternion<f64>| [r.i, r.j, r.k, r.w];
        let collision = match &m.collision {
            Collision::Box { half } => serde_json::json!({ "box": half }),
            Collision::Cylinder {
                radius,
                half_height,
            } => serde_json::json!({ "cylinder": [radius, half_height] }),
            Collision::Sphere { radius } => serde_json::json!({ "sphere": radius }),
            Collision::Convex(hulls) => serde_json::json!({ "convex": hulls }),
        };
        let t = pose.translation.vector;
        Self {
            tick,
            name: m.name.clone(),
            mass_kg: m.mass,
            com: [m.com.x, m.com.y, m.com.z],
            inertia: m.inertia,
            principal: q(&nalgebra::UnitQuaternion::from_rotation_matrix(
                &m.principal,
            )),
            collision,
            position: [t.x, t.y, t.z],
            orientation: q(&pose.rotation),
        }
    }
}

/// Writes the benchmark's work for another simulator (`scripts/pybullet-bench-sim` replays it
/// in pybullet): the world's parameters, the table, the robot and its held posture, and every
/// drop.
fn write_export(
    path: &std::path::Path,
    cfg: &Config,
    steps: u64,
    drops: Vec<ExportedDrop>,
) -> Result<()> {
    let urdf = match &cfg.robot.urdf {
        Some(p) => p.clone(),
        None => std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("assets/robots/iiwa14_robotiq_pinch.urdf"),
    };
    let doc = serde_json::json!({
        "format": "pushgrasp-bench-sim",
        "version": 1,
        "dt_s": cfg.sim.dt_s,
        "steps": steps,
        "gravity_z": cfg.sim.gravity_z,
        "solver_iterations": cfg.sim.solver_iterations,
        "friction": cfg.sim.friction,
        "rolling_friction": cfg.sim.rolling_friction,
        "spinning_friction": cfg.sim.spinning_friction,
        "restitution": cfg.sim.restitution,
        "collision_margin_m": cfg.sim.collision_margin_m,
        "table": { "half_extents": crate::sim::world::TABLE_HALF_EXTENTS, "centre": crate::sim::world::TABLE_CENTRE },
        "robot": { "urdf": urdf, "base": cfg.robot.base, "base_yaw_deg": cfg.robot.base_yaw_deg, "home": cfg.robot.home, "kp": cfg.robot.kp, "kd": cfg.robot.kd },
        "drops": drops,
    });
    let text = serde_json::to_string_pretty(&doc)
        .map_err(|e| Error::invalid("bench sim --export", e.to_string()))?;
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}
