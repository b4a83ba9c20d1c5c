//! A scripted decision-maker for controller runs and benches: it looks only at the heightmap
//! (never at the simulator) and alternates a top-down grasp at the highest pixel with a push
//! toward it, cycling the 16 push directions. Learning replaces it.

use nalgebra::Isometry3;

use crate::perception::heightmap::Heightmap;
use crate::robot::reach::top_down;

/// An action for the primitives.
#[derive(Clone, Debug, PartialEq)]
pub enum Action {
    /// Push from (x, y) along θ (rad); `surface` is the local heightmap maximum, m.
    Push {
        x: f64,
        y: f64,
        theta: f64,
        surface: f64,
    },
    /// Grasp at a tool pose with an expected width, m.
    Grasp { pose: Isometry3<f64>, width: f64 },
}

/// The highest heightmap value within `radius` (m) of (x, y), 0 when empty.
pub fn local_max(h: &Heightmap, x: f64, y: f64, radius: f64) -> f64 {
    let r = (radius / h.resolution).ceil() as i64;
    let Some((row, col)) = h.pixel_of(x, y) else {
        return 0.0;
    };
    let mut best = 0.0f32;
    for dr in -r..=r {
        for dc in -r..=r {
            let (rr, cc) = (row as i64 + dr, col as i64 + dc);
            if rr >= 0 && cc >= 0 && (rr as usize) < h.rows && (cc as usize) < h.cols {
                let v = h.heights[rr as usize * h.cols + cc as usize];
                if v > best {
                    best = v;
                }
            }
        }
    }
    best as f64
}

/// The `n`-th scripted action for this heightmap, or `None` when nothing stands on the table.
/// Grasps expect an object `width` m wide.
pub fn decide(h: &Heightmap, n: u64, width: f64) -> Option<Action> {
    let mut best = (0usize, 0.0f32);
    for (i, v) in h.heights.iter().enumerate() {
        if *v > best.1 {
            best = (i, *v);
        }
    }
    if best.1 < 0.01 {
        return None;
    }
    let [x, y] = h.world_of(best.0 / h.cols, best.0 % h.cols);
    let top = best.1 as f64;
    if n.is_multiple_of(2) {
        let z = (top - 0.02).max(0.02);
        Some(Action::Grasp {
            pose: top_down([x, y, z], 0.0),
            width,
        })
    } else {
        let theta = ((n / 2) % 16) as f64 * std::f64::consts::TAU / 16.0;
        let (sx, sy) = (x - 0.08 * theta.cos(), y - 0.08 * theta.sin());
        Some(Action::Push {
            x: sx,
            y: sy,
            theta,
            surface: local_max(h, sx, sy, 0.01),
        })
    }
}

// ---------------------------------------------------------------------------------------------
// The scripted controller run (`pushgrasp control`): seeded scenes dropped with the arm parked,
// then the loop's decision task (this decider over the first camera's heightmap) and its
// primitives, for exactly `ticks` ticks.

use serde::Serialize;
use std::time::Instant;

use crate::bench::percentile;
use crate::config::Config;
use crate::control::control_loop::{ControlLoop, DecisionMode, DecisionStats, DecisionTask};
use crate::control::primitives::{self, PrimitiveKind};
use crate::control::{Controller, Outcome, OutcomeKind};
use crate::error::Result;
use crate::perception::{self, camera::Camera, raster};
use crate::plant::SimPlant;
use crate::rng::Seeds;
use crate::sim::{scene, ShapeSet, World};

/// The scripted decider as the loop's decision task: senses the world's geometry as the first
/// camera sees it, renders and decides (inline or on the worker).
pub struct ScriptedTask {
    camera: Camera,
    workspace: crate::config::Workspace,
    resolution: f64,
    width: f64,
    /// Decisions made so far (the script alternates grasps and pushes).
    pub count: u64,
}

impl DecisionTask<SimPlant> for ScriptedTask {
    type Frame = Vec<raster::Item>;
    type Decision = Option<Action>;

    fn sense(&mut self, ctl: &Controller<SimPlant>) -> Result<Self::Frame> {
        raster::world_items(&ctl.robot.world)
    }

    fn decide(&mut self, items: Self::Frame) -> Result<Self::Decision> {
        let img = raster::render(&self.camera, &items);
        let cloud = perception::cloud::Cloud::from_rgbd(&self.camera, &img);
        let hm = Heightmap::from_clouds(&[&cloud], &self.workspace, self.resolution)?;
        let action = decide(&hm, self.count, self.width);
        self.count += 1;
        Ok(action)
    }
}

/// What a scripted run is asked to do.
#[derive(Clone, Debug)]
pub struct ControlRun {
    /// Ticks to run (seconds · hz).
    pub ticks: u64,
    /// Objects per scene (test set).
    pub objects: usize,
    /// How decisions run (`RealTime` paces ticks to the wall clock).
    pub mode: DecisionMode,
    /// The viewer log (the bodies over simulated time, each decision's camera frames, every
    /// primitive's outcome; the run's trajectory is the same with or without it).
    pub viewer: Option<crate::viewer::Viewer>,
}

/// Counts of the primitives a run executed.
#[derive(Clone, Debug, Default, Serialize)]
pub struct PrimitiveStats {
    pub pushes: usize,
    pub grasps: usize,
    pub grasp_successes: usize,
    pub unreachable: usize,
    pub table_collisions: usize,
    pub guard_stops: usize,
    pub interrupted: usize,
    pub push_ticks_mean: f64,
    pub grasp_ticks_mean: f64,
    pub push_wall_ms_mean: f64,
    pub grasp_wall_ms_mean: f64,
}

impl PrimitiveStats {
    fn of(outcomes: &[Outcome], walls_ms: &[f64]) -> Self {
        let mut s = Self::default();
        let (mut pt, mut gt, mut pw, mut gw) = (0u64, 0u64, 0.0, 0.0);
        for (o, w) in outcomes.iter().zip(walls_ms) {
            match o.primitive {
                PrimitiveKind::Push => {
                    s.pushes += 1;
                    pt += o.ticks;
                    pw += w;
                }
                PrimitiveKind::Grasp => {
                    s.grasps += 1;
                    gt += o.ticks;
                    gw += w;
                    s.grasp_successes += usize::from(o.grasped == Some(true));
                }
            }
            match o.kind {
                OutcomeKind::Unreachable => s.unreachable += 1,
                OutcomeKind::TableCollision => s.table_collisions += 1,
                OutcomeKind::GuardStop => s.guard_stops += 1,
                OutcomeKind::Interrupted => s.interrupted += 1,
                OutcomeKind::Executed => {}
            }
        }
        let mean = |sum: f64, n: usize| if n > 0 { sum / n as f64 } else { 0.0 };
        s.push_ticks_mean = mean(pt as f64, s.pushes);
        s.grasp_ticks_mean = mean(gt as f64, s.grasps);
        s.push_wall_ms_mean = mean(pw, s.pushes);
        s.grasp_wall_ms_mean = mean(gw, s.grasps);
        s
    }
}

/// What a scripted run did: tick-cost percentiles (wall clock, for reports), decisions and
/// every primitive's outcome, and the trajectory hash (raw bits of every measured joint
/// position, for determinism checks).
#[derive(Clone, Debug, Serialize)]
pub struct ControlReport {
    pub hz: f64,
    pub realtime: bool,
    pub mode: DecisionMode,
    pub ticks: u64,
    pub latency_ticks: u64,
    pub deadline_misses: u64,
    pub tick_us_p50: f64,
    pub tick_us_p99: f64,
    pub tick_us_p999: f64,
    pub tick_us_max: f64,
    pub servo_us_p50: f64,
    pub servo_us_p99: f64,
    pub servo_us_max: f64,
    pub jitter_us_p99: Option<f64>,
    pub decisions: u64,
    pub late_decisions: u64,
    pub scenes: u64,
    pub binned: usize,
    pub trajectory_hash: String,
    pub primitives: PrimitiveStats,
    pub outcomes: Vec<Outcome>,
}

/// Runs the scripted controller for exactly `run.ticks` ticks; `progress(tick, total)` is
/// called after each primitive.
pub fn run_control(
    cfg: &Config,
    run: &ControlRun,
    progress: &dyn Fn(u64, u64),
) -> Result<ControlReport> {
    let seeds = Seeds::new(cfg.seed);
    let (model, kin) = crate::plant::robot_setup(cfg)?;
    let mut plant = SimPlant::new(World::new(&cfg.sim)?, &model, cfg, &cfg.robot.home)?;
    let mut viewer = run.viewer.as_ref().map(|v| v.scoped("control"));
    if viewer.is_some() {
        plant.record_every = Some(crate::viewer::BODY_FRAME_TICKS);
    }
    let mut ctl = Controller::new(plant, kin, cfg, &cfg.robot.home);
    ctl.stop_at = Some(run.ticks);
    ctl.enable_timing();
    let mut lp = ControlLoop::new(ctl, cfg.control.latency_ticks, run.mode);
    let cams = perception::cameras(&cfg.perception)?;
    let mut task = ScriptedTask {
        camera: cams[0],
        workspace: cfg.workspace,
        resolution: cfg.perception.heightmap_resolution_m,
        width: cfg.control.topdown_grasp_width_m,
        count: 0,
    };
    let hz = 1.0 / cfg.sim.dt_s;
    let tip = cfg.grasp.hand.centre_from_tip;
    let mut outcomes = Vec::new();
    let mut walls = Vec::new();
    let mut scenes = 0u64;
    while !lp.ctl.out_of_ticks() {
        if lp.ctl.robot.world.is_empty() {
            // A fresh seeded scene, dropped with the arm parked.
            let scene_seeds = seeds.child("control_scene", scenes);
            let drops = scene::plan_drops(ShapeSet::Test, run.objects, &scene_seeds, cfg)?;
            for d in &drops {
                scene::add_drop(&mut lp.ctl.robot.world, d, cfg)?;
                lp.ctl.hold((cfg.scene.drop_interval_s * hz) as u64)?;
                if lp.ctl.out_of_ticks() {
                    break;
                }
            }
            scenes += 1;
            if let Some(v) = &mut viewer {
                let w = &lp.ctl.robot.world;
                v.scene(w, cfg, &cams, w.tick())?;
                v.bodies(&std::mem::take(&mut lp.ctl.robot.frames))?;
            }
            continue;
        }
        if let Some(v) = &mut viewer {
            let w = &lp.ctl.robot.world;
            let view = perception::observe(w, &cams, cfg, &seeds.child("viewer", lp.tick()))?;
            v.cameras(outcomes.len(), lp.tick(), &view)?;
        }
        let Some(decided) = lp.decide(&mut task)? else {
            break;
        };
        let Some(action) = decided.decision else {
            // Nothing left in view (objects outside the workspace): start a new scene.
            lp.ctl
                .robot
                .world
                .clear(crate::sim::RemovalReason::SceneReset)?;
            continue;
        };
        let ctl = &lp.ctl;
        let program = match action {
            Action::Push {
                x,
                y,
                theta,
                surface,
            } => primitives::push(
                &primitives::PushStart {
                    x,
                    y,
                    theta,
                    surface,
                },
                tip,
                ctl.home(),
                &ctl.natural_closing(),
                &cfg.control,
            ),
            Action::Grasp { pose, width } => primitives::grasp(
                &primitives::prefer_closing(&pose, &ctl.natural_closing()),
                width,
                ctl.home(),
                &ctl.bin_pose(),
                &ctl.gripper_model(),
                &cfg.control,
            ),
        };
        let t = Instant::now();
        if let Some(v) = &mut viewer {
            v.bodies(&std::mem::take(&mut lp.ctl.robot.frames))?;
            v.note(outcomes.len(), lp.tick(), &format!("{action:?}"))?;
        }
        let out = lp.execute(&program)?;
        walls.push(t.elapsed().as_secs_f64() * 1e3);
        if let Some(v) = &mut viewer {
            v.bodies(&std::mem::take(&mut lp.ctl.robot.frames))?;
            let held = out.grasped.map_or(String::new(), |g| {
                if g { ", held" } else { ", missed" }.into()
            });
            let text = format!(
                "{:?}: {:?}{held}, {} ticks",
                out.primitive, out.kind, out.ticks
            );
            v.note(outcomes.len(), lp.tick(), &text)?;
        }
        outcomes.push(out);
        progress(lp.tick(), run.ticks);
    }
    if let Some(v) = &viewer {
        v.flush()?;
    }
    let times = lp.ctl.times.take().unwrap_or_default();
    let sorted = |v: &[f64]| {
        let mut v = v.to_vec();
        v.sort_by(f64::total_cmp);
        v
    };
    let (tick_us, servo, jitter) = (
        sorted(&times.tick_us),
        sorted(&times.servo_us),
        sorted(&times.jitter_us),
    );
    let realtime = run.mode == DecisionMode::RealTime;
    let DecisionStats {
        decisions, late, ..
    } = lp.stats;
    Ok(ControlReport {
        hz,
        realtime,
        mode: run.mode,
        ticks: lp.tick(),
        latency_ticks: lp.latency_ticks,
        deadline_misses: times.deadline_misses,
        tick_us_p50: percentile(&tick_us, 0.5),
        tick_us_p99: percentile(&tick_us, 0.99),
        tick_us_p999: percentile(&tick_us, 0.999),
        tick_us_max: tick_us.last().copied().unwrap_or(0.0),
        servo_us_p50: percentile(&servo, 0.5),
        servo_us_p99: percentile(&servo, 0.99),
        servo_us_max: servo.last().copied().unwrap_or(0.0),
        jitter_us_p99: realtime.then(|| percentile(&jitter, 0.99)),
        decisions,
        late_decisions: late,
        scenes,
        binned: lp.ctl.robot.binned.len(),
        trajectory_hash: format!("{:016x}", lp.ctl.trajectory_hash),
        primitives: PrimitiveStats::of(&outcomes, &walls),
        outcomes,
    })
}
