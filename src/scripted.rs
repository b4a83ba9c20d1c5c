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
            surface: h.max_within(sx, sy, 0.01),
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
use crate::cell::{Cell, Develop, SimCell};
use crate::config::Config;
use crate::control::control_loop::{ControlLoop, DecisionMode, DecisionStats, DecisionTask};
use crate::control::primitives::{self, PrimitiveKind};
use crate::control::Robot;
use crate::control::{Controller, Outcome, OutcomeKind};
use crate::error::Result;
use crate::perception::{self, camera::Camera};
use crate::plant::SimPlant;
use crate::rng::Seeds;
use crate::sim::World;

/// The scripted decider as the loop's decision task: the cell's camera triggered at the request
/// tick, the frame developed and decided on (inline or on the worker).
pub struct ScriptedTask<C> {
    /// Where frames (and scenes) come from.
    pub cell: C,
    camera: Camera,
    workspace: crate::config::Workspace,
    resolution: f64,
    width: f64,
    /// Decisions made so far (the script alternates grasps and pushes).
    pub count: u64,
}

impl<R: Robot, C: Cell<R> + Send> DecisionTask<R> for ScriptedTask<C> {
    type Frame = C::Frame;
    type Decision = Option<Action>;

    fn sense(&mut self, ctl: &Controller<R>) -> Result<Self::Frame> {
        self.cell.capture(&ctl.robot)
    }

    fn decide(&mut self, frame: Self::Frame) -> Result<Self::Decision> {
        let img = frame.develop()?;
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
    /// Primitives stopped with the arm held back (`blocked`).
    pub blocked: usize,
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
                OutcomeKind::Blocked => s.blocked += 1,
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

/// Runs the scripted controller on the simulated plant in this process for exactly
/// `run.ticks` ticks; `progress(tick, total)` is called after each primitive.
pub fn run_control(
    cfg: &Config,
    run: &ControlRun,
    progress: &dyn Fn(u64, u64),
) -> Result<ControlReport> {
    let (model, kin) = crate::plant::robot_setup(cfg)?;
    let mut plant = SimPlant::new(World::new(&cfg.sim)?, &model, cfg, &cfg.robot.home)?;
    if run.viewer.is_some() {
        plant.record_every = Some(crate::viewer::BODY_FRAME_TICKS);
    }
    let cams = perception::cameras(&cfg.perception)?;
    let cell = SimCell::new(cams[0], cfg);
    let ctl = Controller::new(plant, kin, cfg, &cfg.robot.home);
    Ok(run_control_on(cfg, run, ctl, cell, progress)?.0)
}

/// Runs the scripted controller over any plant and its cell (the simulated one here, or a
/// plant process over the link) for exactly `run.ticks` ticks; gives the robot back with the
/// report (a link's counters, its goodbye).
pub fn run_control_on<R: Robot, C: Cell<R> + Send>(
    cfg: &Config,
    run: &ControlRun,
    mut ctl: Controller<R>,
    cell: C,
    progress: &dyn Fn(u64, u64),
) -> Result<(ControlReport, R)> {
    let seeds = Seeds::new(cfg.seed);
    let mut viewer = run.viewer.as_ref().map(|v| v.scoped("control"));
    if viewer.is_some() && cell.world(&ctl.robot).is_none() {
        return Err(crate::error::Error::invalid(
            "viewer",
            "it draws the simulated world: a run over the link has none in this process",
        ));
    }
    ctl.stop_at = Some(run.ticks);
    ctl.enable_timing();
    let mut lp = ControlLoop::new(ctl, cfg.control.latency_ticks, run.mode);
    let cams = perception::cameras(&cfg.perception)?;
    let mut task = ScriptedTask {
        cell,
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
        if task.cell.objects(&mut lp.ctl.robot)? == 0 {
            // A fresh seeded scene, dropped with the arm parked.
            for index in 0..run.objects {
                task.cell
                    .drop_object(&mut lp.ctl.robot, scenes, index, run.objects)?;
                lp.ctl.hold((cfg.scene.drop_interval_s * hz) as u64)?;
                if lp.ctl.out_of_ticks() {
                    break;
                }
            }
            scenes += 1;
            if let Some(v) = &mut viewer {
                let frames = task.cell.take_frames(&mut lp.ctl.robot);
                let w = task.cell.world(&lp.ctl.robot).expect("checked above");
                v.scene(w, cfg, &cams, w.tick())?;
                v.bodies(&frames)?;
            }
            continue;
        }
        if let Some(v) = &mut viewer {
            let w = task.cell.world(&lp.ctl.robot).expect("checked above");
            let view = perception::observe(w, &cams, cfg, &seeds.child("viewer", lp.tick()))?;
            v.cameras(outcomes.len(), lp.tick(), &view)?;
        }
        let Some(decided) = lp.decide(&mut task)? else {
            break;
        };
        let Some(action) = decided.decision else {
            // Nothing left in view (objects outside the workspace): start a new scene.
            task.cell.clear(&mut lp.ctl.robot)?;
            continue;
        };
        let ctl = &lp.ctl;
        let rest = ctl.rest()?;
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
                    length: cfg.control.stroke_length(x, y, theta, &cfg.workspace),
                },
                tip,
                &rest,
                &ctl.natural_closing(),
                &cfg.control,
            ),
            Action::Grasp { pose, width } => primitives::grasp(
                &primitives::prefer_closing(&pose, &ctl.natural_closing()),
                width,
                &rest,
                &ctl.bin_pose(),
                &ctl.gripper_model(),
                &cfg.control,
            ),
        };
        let t = Instant::now();
        if let Some(v) = &mut viewer {
            v.bodies(&task.cell.take_frames(&mut lp.ctl.robot))?;
            v.note(outcomes.len(), lp.tick(), &format!("{action:?}"))?;
        }
        let out = lp.execute(&program)?;
        walls.push(t.elapsed().as_secs_f64() * 1e3);
        if let Some(v) = &mut viewer {
            v.bodies(&task.cell.take_frames(&mut lp.ctl.robot))?;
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
    let binned = task.cell.binned(&mut lp.ctl.robot)?;
    let report = ControlReport {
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
        binned,
        trajectory_hash: format!("{:016x}", lp.ctl.trajectory_hash),
        primitives: PrimitiveStats::of(&outcomes, &walls),
        outcomes,
    };
    Ok((report, lp.ctl.robot))
}
