//! The MDP environment: a world with the robot, cameras and the grasp sampler, driven through
//! the one control loop. `reset` builds a scene; `decide` runs the loop's decision task (the
//! cameras read at tick T, then render → cloud → candidates → the policy, inline or on the
//! worker thread, applied at T + L); `step` executes the action through the same loop and
//! reports what the robot itself can tell (grasp success from the gripper, scene change from
//! the OpenCV difference) plus the objects left. `observe` is the decision's perception alone,
//! for tools and tests.

use std::sync::Arc;

use crate::config::{Config, ControlConfig};
use crate::control::{primitives, ControlLoop, Controller, Decided, DecisionTask, PushClear};
use crate::error::{Error, Result};
use crate::grasp::{self, GraspSearch, HandGeometry};
use crate::perception::{self, camera::Camera, heightmap::Heightmap, raster};
use crate::plant::{robot_setup, SimPlant};
use crate::policy::{Action, Decision, Observation, Policy};
use crate::rng::Seeds;
use crate::robot::reach::top_down;
use crate::robot::{Kinematics, RobotModel};
use crate::sim::scene::{self, Arrangement};
use crate::sim::{RemovalReason, ShapeSet, World};
use crate::viewer::{StepView, Viewer, BODY_FRAME_TICKS};

pub use crate::outcome::{PrimitiveKind, StepOutcome};

/// What a trial's scene is.
#[derive(Clone, Debug)]
pub enum SceneSpec {
    /// Random clutter of `n` objects from a shape set (seeded by the trial).
    Random { set: ShapeSet, n: usize },
    /// A fixed arrangement.
    Arrangement(Arc<Arrangement>),
}

/// What a reset built.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reset {
    /// Objects in the workspace: the trial's N.
    pub objects: usize,
    /// Objects placed or dropped that fell off the table or came to rest outside the workspace
    /// while the scene settled.
    pub lost: usize,
}

/// Removes every object whose centre is outside the workspace's x/y bounds, recording `reason`.
fn remove_outside(
    world: &mut World,
    ws: &crate::config::Workspace,
    reason: RemovalReason,
) -> Result<()> {
    let outside: Vec<_> = world
        .objects()
        .filter(|&(id, _)| {
            world
                .centre_of_mass(id)
                .is_ok_and(|c| !ws.contains_xy(c.into()))
        })
        .map(|(id, o)| (id, o.model.name.clone()))
        .collect();
    for (id, object) in outside {
        let c = world.centre_of_mass(id)?;
        tracing::debug!(
            object,
            id = id.0,
            x = c.x,
            y = c.y,
            z = c.z,
            reason = reason.to_string(),
            "outside the workspace"
        );
        world.remove(id, reason)?;
    }
    Ok(())
}

/// The environment.
pub struct Env {
    cfg: Config,
    model: Arc<RobotModel>,
    cams: Vec<Camera>,
    search: GraspSearch,
    seeds: Seeds,
    /// The decision task's copy of the arm's kinematics (the grasp filters run on the worker).
    kin: Kinematics,
    lp: ControlLoop<SimPlant>,
    observations: u64,
    last_heights: Option<Vec<f32>>,
    reset_tick: u64,
    /// The viewer log, if one is written, and the decisions since the reset.
    viewer: Option<Viewer>,
    steps: usize,
    last_wall: DecisionWall,
}

/// The perception of one decision: render → cloud → heightmaps → reachable candidates.
struct Perceive<'a> {
    cams: &'a [Camera],
    cfg: &'a Config,
    kin: &'a Kinematics,
    search: &'a GraspSearch,
    seeds: &'a Seeds,
}

impl Perceive<'_> {
    /// Observation number `index` of the trial from the world's geometry `items`.
    fn observation(
        &self,
        items: &[raster::Item],
        index: u64,
        with_candidates: bool,
        wall: &mut DecisionWall,
    ) -> Result<Observation> {
        let t0 = std::time::Instant::now();
        let obs = perception::observe_items(
            items,
            self.cams,
            self.cfg,
            &self.seeds.child("observation", index),
        )?;
        let t1 = std::time::Instant::now();
        let (o, _) = policy_observation(
            obs,
            self.cfg,
            with_candidates.then_some(self.search),
            &self.seeds.child("grasp_sampling", index),
        )?;
        wall.observe_ms = ms(t1 - t0);
        wall.candidates_ms = ms(t1.elapsed());
        Ok(o)
    }
}

/// The policy's observation of a perception: the heightmaps and every grasp candidate of the
/// fused cloud that passes the workspace and approach filters (`sampling` seeds the search;
/// reachability is checked when one is chosen, by [`executable_choice`]); with the search's
/// report. Without a `search` (a policy that ranks no candidates, VPG) the observation has
/// none and the report is empty.
pub fn policy_observation(
    obs: perception::Observation,
    cfg: &Config,
    search: Option<&GraspSearch>,
    sampling: &Seeds,
) -> Result<(Observation, grasp::SearchReport)> {
    let (candidates, report) = match search {
        Some(search) => grasp::observation_candidates(&obs, &cfg.workspace, search, sampling)?,
        None => Default::default(),
    };
    Ok((
        Observation {
            heightmap: obs.heightmap,
            candidates,
            rotations: cfg.policy.rotations as usize,
            strokes: cfg.control.strokes(&cfg.workspace),
        },
        report,
    ))
}

/// The environment's decision on camera frames from anywhere (files of a real cell, or a
/// render): perception, the candidates (seeded by `sampling`), the policy's ranking and the
/// first executable choice — what [`Env::decide`] does with the simulator's cameras.
pub fn decide_on_frames(
    cfg: &Config,
    policy: &mut dyn Policy,
    cameras: &[Camera],
    images: Vec<raster::RgbdImage>,
    sampling: &Seeds,
) -> Result<(Observation, Decision)> {
    let (_, kin) = robot_setup(cfg)?;
    let search = cfg.grasp_search();
    let perceived = perception::observe_images(cameras, images, cfg)?;
    let wanted = policy.ranks_candidates().then_some(&search);
    let (mut obs, _) = policy_observation(perceived, cfg, wanted, sampling)?;
    let ranked = policy.ranked(&obs);
    let d = executable_choice(&mut obs, ranked, &kin, &search, cfg);
    Ok((obs, d))
}

/// The environment's decision task: the cameras read at the request tick, then perception and
/// the policy.
struct PolicyTask<'a> {
    perceive: Perceive<'a>,
    policy: &'a mut dyn Policy,
    index: u64,
    wall: DecisionWall,
}

/// Where one decision's wall time went, ms (for timing reports; never in results.json).
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DecisionWall {
    /// Render, clouds and heightmaps.
    pub observe_ms: f64,
    /// The grasp candidates (normals, sampling, hands, filters).
    pub candidates_ms: f64,
    /// The policy's ranking (for a learned policy: its forward passes, `nets_ms`, within).
    pub policy_ms: f64,
    pub nets_ms: f64,
    /// The reachability check of the ranked grasps.
    pub executable_ms: f64,
}

fn ms(d: std::time::Duration) -> f64 {
    d.as_secs_f64() * 1e3
}

impl DecisionTask<SimPlant> for PolicyTask<'_> {
    type Frame = Vec<raster::Item>;
    type Decision = (Observation, Decision);

    fn sense(&mut self, ctl: &Controller<SimPlant>) -> Result<Self::Frame> {
        raster::world_items(&ctl.robot.world)
    }

    fn decide(&mut self, items: Self::Frame) -> Result<Self::Decision> {
        let with_candidates = self.policy.ranks_candidates();
        let mut obs =
            self.perceive
                .observation(&items, self.index, with_candidates, &mut self.wall)?;
        let t0 = std::time::Instant::now();
        let ranked = self.policy.ranked(&obs);
        let t1 = std::time::Instant::now();
        let p = &self.perceive;
        let d = executable_choice(&mut obs, ranked, p.kin, p.search, p.cfg);
        self.wall.policy_ms = ms(t1 - t0);
        self.wall.nets_ms = self.policy.q_values().map_or(0.0, |q| q.nets_ms);
        self.wall.executable_ms = ms(t1.elapsed());
        Ok((obs, d))
    }
}

/// The hand pose of VPG's top-down grasp at `pixel` (inside the heightmap) and `rotation` of
/// `obs`: 2 cm below the surface there (at least 2 cm above the table), the closing axis along
/// the rotation, turned to the one of its two symmetric forms nearer `natural`.
pub fn topdown_pose(
    obs: &Observation,
    pixel: (usize, usize),
    rotation: usize,
    natural: &nalgebra::Vector3<f64>,
) -> nalgebra::Isometry3<f64> {
    let h = &obs.heightmap;
    let [x, y] = h.world_of(pixel.0, pixel.1);
    let top = h.heights[pixel.0 * h.cols + pixel.1].max(0.0) as f64;
    let theta = std::f64::consts::TAU * rotation as f64 / obs.rotations.max(1) as f64;
    let pose = top_down([x, y, (top - 0.02).max(0.02)], theta);
    primitives::prefer_closing(&pose, natural)
}

/// Grasp candidates checked for reachability per decision, at most (each check is a few IK
/// solves; the ranked list can hold thousands).
pub const MAX_REACH_CHECKS: usize = 64;

/// Pushes checked for reachability per decision, at most.
pub const MAX_PUSH_CHECKS: usize = 16;

/// The first of `ranked` the arm can execute: a grasp candidate is checked (pre-grasp, approach
/// line, lift) and replaced in `obs` by its executable form, a top-down grasp (VPG's) checked the
/// same way at the pose the primitive closes at, a push as the controller will run it (its
/// approach, the line down and the stroke, [`primitives::push_executable`]); an unreachable one
/// gives way to the next. When nothing in the list is executable, the best cluster push.
pub fn executable_choice(
    obs: &mut Observation,
    ranked: Vec<Decision>,
    kin: &Kinematics,
    search: &GraspSearch,
    cfg: &Config,
) -> Decision {
    let natural = kin.fk(&kin.rest).rotation * nalgebra::Vector3::y();
    let mut checks = 0;
    // Push starts found unreachable, with their rotation: a push of the same rotation within
    // 2 cm of one is skipped unchecked (its approach would fail alike).
    let mut failed_pushes: Vec<([f64; 2], usize)> = Vec::new();
    // Hands next to one found unreachable (1 cm, 15°) are skipped unchecked: the budget then
    // covers the whole ranked list's variety rather than one cluster of near-copies.
    let mut failed: Vec<nalgebra::Isometry3<f64>> = Vec::new();
    let near = |a: &nalgebra::Isometry3<f64>, b: &nalgebra::Isometry3<f64>| {
        (a.translation.vector - b.translation.vector).norm() < 0.01
            && a.rotation.angle_to(&b.rotation) < 15f64.to_radians()
    };
    for d in ranked {
        if checks >= MAX_REACH_CHECKS && !matches!(d.action, Action::Push { .. }) {
            continue;
        }
        // The hand to check, and its symmetric form (a candidate's executable form may be it).
        let (pose, other) = match d.action {
            Action::Push { pixel, rotation } => {
                if failed_pushes.len() >= MAX_PUSH_CHECKS
                    || pixel.0 >= obs.heightmap.rows
                    || pixel.1 >= obs.heightmap.cols
                {
                    continue;
                }
                let xy = obs.heightmap.world_of(pixel.0, pixel.1);
                let near_failed = |(f, k): &([f64; 2], usize)| {
                    *k == rotation && (f[0] - xy[0]).hypot(f[1] - xy[1]) < 0.02
                };
                if failed_pushes.iter().any(near_failed) {
                    continue;
                }
                if push_executable_at(obs, pixel, rotation, kin, search, cfg) {
                    tracing::debug!(
                        candidates = obs.candidates.len(),
                        checks,
                        pushes_unreachable = failed_pushes.len(),
                        "push chosen"
                    );
                    return d;
                }
                tracing::debug!(?pixel, rotation, "push not executable: the next is taken");
                failed_pushes.push((xy, rotation));
                continue;
            }
            Action::Grasp { candidate } => match obs.candidates.get(candidate) {
                Some(g) => (g.pose, Some(g.flipped().pose)),
                None => continue,
            },
            Action::GraspTopDown { pixel, rotation } => {
                if pixel.0 >= obs.heightmap.rows || pixel.1 >= obs.heightmap.cols {
                    continue;
                }
                (topdown_pose(obs, pixel, rotation, &natural), None)
            }
        };
        if failed
            .iter()
            .any(|f| near(f, &pose) || other.as_ref().is_some_and(|o| near(f, o)))
        {
            continue;
        }
        checks += 1;
        match d.action {
            Action::Grasp { candidate } => {
                let g = &obs.candidates[candidate];
                if let Some(form) = grasp::sampler::executable(kin, g, &natural, search) {
                    tracing::debug!(candidate, checks, antipodal = form.antipodal, quality = form.quality, width = form.width, approach = ?form.approach(), centre = ?form.pose.translation.vector, contacts = ?form.contacts, "grasp chosen");
                    obs.candidates[candidate] = form;
                    return d;
                }
            }
            _ => {
                if grasp::sampler::pose_executable(kin, &pose, search) {
                    tracing::debug!(action = ?d.action, checks, "top-down grasp chosen");
                    return d;
                }
            }
        }
        failed.push(pose);
    }
    tracing::debug!(
        candidates = obs.candidates.len(),
        checks,
        "no executable grasp among the ranked"
    );
    // The first cluster push the arm can make (else the first: something must be done).
    let clusters = crate::policy::baselines::cluster_pushes(obs);
    let (pixel, rotation) = clusters
        .iter()
        .take(MAX_PUSH_CHECKS)
        .find(|(p, k)| push_executable_at(obs, *p, *k, kin, search, cfg))
        .or(clusters.first())
        .copied()
        .unwrap_or(((obs.heightmap.rows / 2, obs.heightmap.cols / 2), 0));
    Decision {
        action: Action::Push { pixel, rotation },
        score: 0.0,
    }
}

/// Whether the push at `pixel` (inside the heightmap) and `rotation` of `obs` is executable as
/// the environment would run it: its stroke ([`push_start`]) at least `push_min_stroke_m` where
/// strokes are kept inside, and [`primitives::push_executable`] with the closing sign
/// [`primitives::push_closing`] takes.
fn push_executable_at(
    obs: &Observation,
    pixel: (usize, usize),
    rotation: usize,
    kin: &Kinematics,
    search: &GraspSearch,
    cfg: &Config,
) -> bool {
    let natural = kin.fk(&kin.rest).rotation * nalgebra::Vector3::y();
    let xy = obs.heightmap.world_of(pixel.0, pixel.1);
    let theta = std::f64::consts::TAU * rotation as f64 / obs.rotations.max(1) as f64;
    let start = push_start(&obs.heightmap, xy, theta, &search.hand, cfg);
    let (tip, c) = (search.hand.centre_from_tip, &cfg.control);
    let long_enough = !c.push_keep_inside || start.length >= c.push_min_stroke_m - 1e-9;
    long_enough && {
        let sign = primitives::push_closing(kin, &start, tip, &natural, c);
        primitives::push_executable(kin, &start, tip, &sign, c)
            && !(c.push_sweep_check && push_sweeps_clutter(obs, &start, kin, &sign, search, cfg))
    }
}

/// Whether the joint move onto a push's approach (the first of its approach poses with an IK
/// solution, from the posture an action starts in) sweeps the arm through the clutter: at 40
/// points of the joint interpolation, away from the approach (the tool more than 5 cm from it
/// horizontally: the line down and the stroke are the push maps' to clear), some link's
/// bounding box (fingers open) comes within 1 cm above the highest heightmap value under it.
fn push_sweeps_clutter(
    obs: &Observation,
    start: &primitives::PushStart,
    kin: &Kinematics,
    closing: &nalgebra::Vector3<f64>,
    search: &GraspSearch,
    cfg: &Config,
) -> bool {
    let c = &cfg.control;
    let poses = primitives::push_poses(start, search.hand.centre_from_tip, closing, c);
    let Some(to) = poses.above.iter().find_map(|p| kin.ik(p, &kin.ik).ok()) else {
        return false;
    };
    let Ok(from) = crate::control::controller::rest_posture(kin, cfg) else {
        return false;
    };
    let end = kin.fk(&to).translation.vector.xy();
    let fingers = kin.open_fingers();
    let mut q = from.clone();
    (1..=40).any(|k| {
        let s = f64::from(k) / 40.0;
        for (j, v) in q.iter_mut().enumerate() {
            *v = from[j] + (to[j] - from[j]) * s;
        }
        if (kin.fk(&q).translation.vector.xy() - end).norm() <= 0.05 {
            return false;
        }
        kin.link_boxes(&q, &fingers).iter().any(|(_, lo, hi)| {
            obs.heightmap
                .max_in_box([lo[0], lo[1]], [hi[0], hi[1]])
                .is_some_and(|h| lo[2] < h + 0.01)
        })
    })
}

impl Env {
    /// An environment with an empty table; `seeds` are the trial's.
    pub fn new(cfg: &Config, seeds: Seeds) -> Result<Self> {
        let (model, kin) = robot_setup(cfg)?;
        let plant = SimPlant::new(World::new(&cfg.sim)?, &model, cfg, &cfg.robot.home)?;
        let lp = Self::control_loop(plant, kin.clone(), cfg);
        Ok(Self {
            cfg: cfg.clone(),
            model,
            cams: perception::cameras(&cfg.perception)?,
            search: cfg.grasp_search(),
            seeds,
            kin,
            lp,
            observations: 0,
            last_heights: None,
            reset_tick: 0,
            viewer: None,
            steps: 0,
            last_wall: DecisionWall::default(),
        })
    }

    /// Logs every scene, decision and step to `viewer` from the next reset on (`None`: stop).
    pub fn set_viewer(&mut self, viewer: Option<Viewer>) {
        self.viewer = viewer;
    }

    /// Where the last decision's wall time went.
    pub fn last_decision_wall(&self) -> DecisionWall {
        self.last_wall
    }

    /// Hands the bodies recorded since the last call to the viewer.
    fn show_bodies(&mut self) -> Result<()> {
        let frames = std::mem::take(&mut self.lp.ctl.robot.frames);
        match &mut self.viewer {
            Some(v) => v.bodies(&frames),
            None => Ok(()),
        }
    }

    fn control_loop(plant: SimPlant, kin: Kinematics, cfg: &Config) -> ControlLoop<SimPlant> {
        let ctl = Controller::new(plant, kin, cfg, &cfg.robot.home);
        ControlLoop::new(ctl, cfg.control.latency_ticks, cfg.control.decision_mode)
    }

    /// The control loop the environment runs (its controller, clock and decision counts).
    pub fn control(&self) -> &ControlLoop<SimPlant> {
        &self.lp
    }

    /// Builds a fresh scene (the arm parked); returns the objects in the workspace and those
    /// lost while it settled.
    pub fn reset(&mut self, spec: &SceneSpec) -> Result<Reset> {
        let mut world = World::new(&self.cfg.sim)?;
        let report = match spec {
            SceneSpec::Random { set, n } => {
                scene::random_clutter(&mut world, *set, *n, &self.seeds, &self.cfg)?
            }
            SceneSpec::Arrangement(a) => scene::place_and_settle(&mut world, a, &self.cfg)?,
        };
        // Objects that landed outside the workspace are not part of the trial.
        remove_outside(
            &mut world,
            &self.cfg.workspace,
            RemovalReason::OutsideTheWorkspaceAtReset,
        )?;
        let mut plant = SimPlant::new(world, &self.model, &self.cfg, &self.cfg.robot.home)?;
        if let Some(v) = &mut self.viewer {
            plant.record_every = Some(BODY_FRAME_TICKS);
            v.scene(&plant.world, &self.cfg, &self.cams, plant.world.tick())?;
        }
        self.lp = Self::control_loop(plant, self.kin.clone(), &self.cfg);
        self.last_heights = None;
        self.reset_tick = self.lp.ctl.robot.world.tick();
        self.steps = 0;
        let objects = self.objects_left();
        Ok(Reset {
            objects,
            lost: report.objects.saturating_sub(objects),
        })
    }

    /// Objects whose centre is inside the workspace.
    pub fn objects_left(&self) -> usize {
        let w = &self.lp.ctl.robot.world;
        w.objects()
            .filter(|(id, _)| {
                w.centre_of_mass(*id)
                    .is_ok_and(|c| self.cfg.workspace.contains_xy(c.into()))
            })
            .count()
    }

    /// The simulator's step, s.
    pub fn dt(&self) -> f64 {
        self.cfg.sim.dt_s
    }

    /// Simulated seconds since the last reset.
    pub fn sim_seconds(&self) -> f64 {
        (self.lp.ctl.robot.world.tick() - self.reset_tick) as f64 * self.cfg.sim.dt_s
    }

    fn render(&mut self) -> Result<perception::Observation> {
        self.observations += 1;
        perception::observe(
            &self.lp.ctl.robot.world,
            &self.cams,
            &self.cfg,
            &self.seeds.child("observation", self.observations),
        )
    }

    fn perceive(&self) -> Perceive<'_> {
        Perceive {
            cams: &self.cams,
            cfg: &self.cfg,
            kin: &self.kin,
            search: &self.search,
            seeds: &self.seeds,
        }
    }

    /// Renders the heightmaps and samples the reachable grasp candidates now (no decision
    /// latency: for tools and tests; a trial decides through [`Env::decide`]).
    pub fn observe(&mut self) -> Result<Observation> {
        self.observations += 1;
        let items = raster::world_items(&self.lp.ctl.robot.world)?;
        let obs = self.perceive().observation(
            &items,
            self.observations,
            true,
            &mut DecisionWall::default(),
        )?;
        self.last_heights = Some(obs.heightmap.filled(0.0));
        Ok(obs)
    }

    /// Runs the control loop's decision task with `policy`: the cameras are read now (tick T),
    /// perception and the policy run inline or on the worker thread while the arm holds, and
    /// the decision returns at T + L with the observation it was made on.
    pub fn decide(&mut self, policy: &mut dyn Policy) -> Result<Decided<(Observation, Decision)>> {
        // The viewer's camera frames: rendered at the request tick from a stream of their own,
        // so that the trial's draws are the same with and without a viewer.
        let view = match self.viewer {
            Some(_) => Some(perception::observe(
                &self.lp.ctl.robot.world,
                &self.cams,
                &self.cfg,
                &self.seeds.child("viewer", self.observations),
            )?),
            None => None,
        };
        self.observations += 1;
        let mut task = PolicyTask {
            perceive: Perceive {
                cams: &self.cams,
                cfg: &self.cfg,
                kin: &self.kin,
                search: &self.search,
                seeds: &self.seeds,
            },
            policy,
            index: self.observations,
            wall: DecisionWall::default(),
        };
        let decided = self
            .lp
            .decide(&mut task)?
            .ok_or_else(|| Error::invalid("decision", "the control loop's tick budget ended"))?;
        self.last_heights = Some(decided.decision.0.heightmap.filled(0.0));
        self.last_wall = task.wall;
        if let Some(view) = view {
            self.show_bodies()?;
            let (obs, decision) = &decided.decision;
            if let Some(v) = &mut self.viewer {
                v.decision(&StepView {
                    step: self.steps,
                    tick: decided.requested_tick,
                    cameras: &view,
                    obs,
                    decision,
                    q: policy.q_values(),
                })?;
            }
        }
        Ok(decided)
    }

    /// Executes `action` (chosen on `obs`).
    pub fn step(&mut self, obs: &Observation, action: &Action) -> Result<StepOutcome> {
        let h = &obs.heightmap;
        let c = &self.cfg.control;
        let natural = self.lp.ctl.natural_closing();
        let rest = self.lp.ctl.rest()?;
        let tip = self.search.hand.centre_from_tip;
        let check_pixel = |p: (usize, usize)| {
            if p.0 >= h.rows || p.1 >= h.cols {
                Err(Error::invalid(
                    "action pixel",
                    format!("{p:?} outside the {} × {} heightmap", h.rows, h.cols),
                ))
            } else {
                Ok(h.world_of(p.0, p.1))
            }
        };
        let theta = |k: usize| std::f64::consts::TAU * k as f64 / obs.rotations.max(1) as f64;
        let program = match action {
            Action::Push { pixel, rotation } => {
                let [x, y] = check_pixel(*pixel)?;
                let theta = theta(*rotation);
                let start = push_start(h, [x, y], theta, &self.search.hand, &self.cfg);
                let sign = primitives::push_closing(&self.lp.ctl.kin, &start, tip, &natural, c);
                primitives::push(&start, tip, &rest, &sign, c)
            }
            Action::Grasp { candidate } => {
                let g = obs.candidates.get(*candidate).ok_or_else(|| {
                    Error::invalid(
                        "grasp candidate",
                        format!("{candidate} of {}", obs.candidates.len()),
                    )
                })?;
                // The sampler's reachability filter already chose the executable form.
                primitives::grasp(
                    &g.pose,
                    g.width,
                    &rest,
                    &self.lp.ctl.bin_pose(),
                    &self.lp.ctl.gripper_model(),
                    c,
                )
            }
            Action::GraspTopDown { pixel, rotation } => {
                check_pixel(*pixel)?;
                primitives::grasp(
                    &topdown_pose(obs, *pixel, *rotation, &natural),
                    c.topdown_grasp_width_m,
                    &rest,
                    &self.lp.ctl.bin_pose(),
                    &self.lp.ctl.gripper_model(),
                    c,
                )
            }
        };
        let binned_before = self.lp.ctl.robot.binned.len();
        let removed_before = self.lp.ctl.robot.world.removals().len();
        let out = self.lp.execute(&program)?;
        if tracing::enabled!(tracing::Level::TRACE) {
            for (id, o) in self.lp.ctl.robot.world.objects() {
                let c = self.lp.ctl.robot.world.centre_of_mass(id)?;
                tracing::trace!(object = %o.model.name, x = c.x, y = c.y, z = c.z, "after the step");
            }
        }
        // Anything now outside the workspace is gone (pushed or dropped out).
        let w = &mut self.lp.ctl.robot.world;
        remove_outside(w, &self.cfg.workspace, RemovalReason::LeftTheWorkspace)?;
        w.settle()?;
        let binned = self.lp.ctl.robot.binned[binned_before..].to_vec();
        let gone = self.lp.ctl.robot.world.removals()[removed_before..]
            .iter()
            .filter(|r| r.reason != RemovalReason::ReleasedOverTheBin)
            .map(|r| format!("{} ({})", r.name, r.reason))
            .collect();
        let after = self.render()?;
        let before = self
            .last_heights
            .clone()
            .unwrap_or_else(|| obs.heightmap.filled(0.0));
        let change =
            self.cfg
                .change
                .compare(&before, &after.heightmap.filled(0.0), h.rows, h.cols)?;
        let out = StepOutcome {
            primitive: program.kind,
            grasped: out.grasped,
            held_at_bin: out.held_at_bin,
            changed: change.changed,
            changed_pixels: change.changed_pixels,
            vanished_pixels: change.vanished_pixels,
            kind: out.kind,
            detail: out.detail.or_else(|| out.fault.map(|f| format!("{f:?}"))),
            ticks: out.ticks,
            binned,
            gone,
            objects_left: self.objects_left(),
        };
        if self.viewer.is_some() {
            self.show_bodies()?;
            let tick = self.lp.ctl.robot.world.tick();
            if let Some(v) = &mut self.viewer {
                v.outcome(self.steps, tick, &out)?;
            }
        }
        self.steps += 1;
        Ok(out)
    }

    /// The empty-table heightmap test: whether anything stands in the workspace.
    pub fn heightmap_empty(h: &Heightmap) -> bool {
        h.heights.iter().all(|v| v.is_nan() || *v < 0.01)
    }
}

/// The push primitive's start for a push action at (x, y) along `theta` (rad): where the
/// fingertips come down (`push_surface`) and the stroke's length. The environment executes it;
/// `decide` prints it.
pub fn push_start(
    h: &Heightmap,
    [x, y]: [f64; 2],
    theta: f64,
    hand: &HandGeometry,
    cfg: &Config,
) -> primitives::PushStart {
    primitives::PushStart {
        x,
        y,
        theta,
        surface: push_surface(h, x, y, theta, hand, &cfg.control),
        length: push_length(h, [x, y], theta, hand, cfg),
    }
}

/// How far inside the workspace's edge what a push moves must end, m
/// (`control.push_keep_pushed_inside`).
const PUSHED_MARGIN_M: f64 = 0.01;
/// Gaps along the stroke's line narrower than this join what lies on either side into one
/// pushed run, m (a push moves a row of touching objects together).
const PUSHED_GAP_M: f64 = 0.015;

/// The stroke of a push from (x, y) along `theta`: [`crate::control::params::Strokes::length`],
/// and with `control.push_keep_pushed_inside` no longer than leaves what it meets inside the
/// workspace: the fingers' corridor (`hand.finger_width` either side of the line) is walked
/// from the start; the first occupied point within the stroke, s₀, starts the pushed run, which
/// goes on along the line while the gaps are under [`PUSHED_GAP_M`] to its far end s₁; pushed
/// by L − s₀ it must end [`PUSHED_MARGIN_M`] inside the edge, so L ≤ s₀ + edge − margin − s₁.
fn push_length(
    h: &Heightmap,
    [x, y]: [f64; 2],
    theta: f64,
    hand: &HandGeometry,
    cfg: &Config,
) -> f64 {
    let c = &cfg.control;
    let length = c.stroke_length(x, y, theta, &cfg.workspace);
    if !(c.push_keep_inside && c.push_keep_pushed_inside) || h.rows == 0 || h.cols == 0 {
        return length;
    }
    let (cos, sin) = (theta.cos(), theta.sin());
    // The distance along the line to the workspace's edge.
    let ws = &cfg.workspace;
    let room = |p: f64, d: f64, lo: f64, hi: f64| {
        if d > 1e-9 {
            (hi - p) / d
        } else if d < -1e-9 {
            (lo - p) / d
        } else {
            f64::INFINITY
        }
    };
    let edge = room(x, cos, ws.x[0], ws.x[1]).min(room(y, sin, ws.y[0], ws.y[1]));
    let step = h.resolution;
    let across = (hand.finger_width / step).ceil() as i64;
    let occupied = |s: f64| {
        (-across..=across).any(|k| {
            let t = k as f64 * step;
            h.pixel_of(x + s * cos - t * sin, y + s * sin + t * cos)
                .is_some_and(|(r, col)| h.heights[r * h.cols + col] > crate::policy::q::OCCUPIED)
        })
    };
    let samples = (edge.max(0.0) / step).floor() as usize;
    let at = |k: usize| k as f64 * step;
    let Some(first) = (0..=samples)
        .take_while(|k| at(*k) <= length)
        .find(|k| occupied(at(*k)))
    else {
        return length;
    };
    let mut last = first;
    for k in first + 1..=samples {
        if occupied(at(k)) {
            last = k;
        } else if at(k) - at(last) >= PUSHED_GAP_M {
            break;
        }
    }
    length.min((at(first) + edge - PUSHED_MARGIN_M - at(last)).max(0.0))
}

/// The surface a push's fingertips come down to at (x, y) when the push runs along `theta`
/// (rad): [`Heightmap::max_within`] 1 cm, and as `control.push_clear` says, `depth` lower, the
/// highest point under the palm above the fingers (`palm[1]` across the stroke, `palm[2]`
/// along it; none with a palm of zero depth), and the highest under the closed fingers
/// (`2 × finger_width` across, `height` along), so that the hand's way straight down lands on
/// nothing but the table or what it then pushes (docs/decisions.md "A push comes down clear
/// of its hand").
fn push_surface(
    h: &Heightmap,
    x: f64,
    y: f64,
    theta: f64,
    hand: &HandGeometry,
    c: &ControlConfig,
) -> f64 {
    let tip = h.max_within(x, y, 0.01);
    // Half extents (along the stroke, across it) of the closed fingers and of the palm, where
    // the rule looks under them.
    let fingers =
        (c.push_clear == PushClear::Hand).then_some((hand.height / 2.0, hand.finger_width));
    let palm = (c.push_clear != PushClear::Tip && hand.palm[0] > 0.0)
        .then_some((hand.palm[2] / 2.0, hand.palm[1] / 2.0));
    let reach = [fingers, palm]
        .iter()
        .flatten()
        .map(|e| e.0.hypot(e.1))
        .fold(0.0, f64::max);
    if reach == 0.0 || h.rows == 0 || h.cols == 0 {
        return tip;
    }
    let (cos, sin) = (theta.cos(), theta.sin());
    let inside =
        |e: Option<(f64, f64)>, a: f64, b: f64| e.is_some_and(|e| a.abs() <= e.0 && b.abs() <= e.1);
    // The pixels of the square around the start that holds both (clamped to the map).
    let index = |t: f64, origin: f64, n: usize| {
        ((t - origin) / h.resolution)
            .floor()
            .clamp(0.0, (n - 1) as f64) as usize
    };
    let (ox, oy) = (h.workspace.x[0], h.workspace.y[0]);
    let (r0, r1) = (index(y - reach, oy, h.rows), index(y + reach, oy, h.rows));
    let (c0, c1) = (index(x - reach, ox, h.cols), index(x + reach, ox, h.cols));
    let mut best = tip;
    for row in r0..=r1 {
        for col in c0..=c1 {
            let v = h.heights[row * h.cols + col] as f64;
            if !v.is_finite() {
                continue;
            }
            let [wx, wy] = h.world_of(row, col);
            let (dx, dy) = (wx - x, wy - y);
            let (a, b) = (dx * cos + dy * sin, -dx * sin + dy * cos);
            if inside(fingers, a, b) {
                best = best.max(v);
            } else if inside(palm, a, b) {
                best = best.max(v - hand.depth);
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Workspace;

    /// A default-workspace heightmap at 2 mm, the table bare, with boxes of `(x, y, half
    /// size, height)` standing on it.
    fn table(boxes: &[(f64, f64, f64, f32)]) -> Heightmap {
        let mut h = Heightmap::bare(&Workspace::default(), 0.002).unwrap();
        for r in 0..h.rows {
            for c in 0..h.cols {
                let [x, y] = h.world_of(r, c);
                for (bx, by, s, z) in boxes {
                    if (x - bx).abs() <= *s && (y - by).abs() <= *s {
                        h.heights[r * h.cols + c] = *z;
                    }
                }
            }
        }
        h
    }

    #[test]
    fn a_push_comes_down_clear_of_what_stands_under_its_palm() {
        let hand = HandGeometry::robotiq_pinch();
        let with = |push_clear| ControlConfig {
            push_clear,
            ..ControlConfig::default()
        };
        let (off, palm, on) = (
            with(PushClear::Tip),
            with(PushClear::Palm),
            with(PushClear::Hand),
        );
        let (x, y) = (-0.5, 0.0);
        // A 20 cm tall box 4–6 cm to the side of a push along +x: under the palm (6 cm either
        // side of the stroke), beside the fingers.
        let h = table(&[(x, y + 0.05, 0.01, 0.20)]);
        assert_eq!(push_surface(&h, x, y, 0.0, &hand, &off), 0.0);
        for c in [&palm, &on] {
            let s = push_surface(&h, x, y, 0.0, &hand, c);
            assert!((s - (0.20 - hand.depth)).abs() < 1e-6, "{s}");
        }
        // Pushing along +y the same box is ahead of the fingers, 4 cm from the start: past
        // the palm's 3.5 cm along the stroke, so it is what the push moves, not under it.
        assert_eq!(
            push_surface(&h, x, y, std::f64::consts::FRAC_PI_2, &hand, &on),
            0.0
        );
        // A low block (2 cm) under the palm does not reach it; under the fingers, 14 mm ahead
        // of the start, it does ("hand"), beyond the 1 cm the tip looks at ("palm", "tip").
        let low = table(&[(x, y + 0.05, 0.01, 0.02)]);
        assert_eq!(push_surface(&low, x, y, 0.0, &hand, &on), 0.0);
        let under = table(&[(x + 0.014, y, 0.0015, 0.02)]);
        assert!((push_surface(&under, x, y, 0.0, &hand, &on) - 0.02).abs() < 1e-6);
        assert_eq!(push_surface(&under, x, y, 0.0, &hand, &off), 0.0);
        assert_eq!(push_surface(&under, x, y, 0.0, &hand, &palm), 0.0);
        // A start at the map's corner looks only at the pixels there are.
        let [cx, cy] = [h.workspace.x[0], h.workspace.y[0]];
        assert_eq!(push_surface(&h, cx, cy, 0.0, &hand, &on), 0.0);
    }

    #[test]
    fn a_push_is_cut_short_so_that_what_it_meets_stays_inside() {
        let hand = HandGeometry::robotiq_pinch();
        let mut cfg = Config::default();
        let ws = cfg.workspace;
        let y = 0.0;
        // Along +x toward the edge, starting 20 cm from it: the fingers alone may go 15 cm
        // (5 cm margin) and the stroke is the full 10 cm.
        let x = ws.x[1] - 0.20;
        let bare = table(&[]);
        assert!((push_length(&bare, [x, y], 0.0, &hand, &cfg) - 0.10).abs() < 1e-9);
        // A 10 cm box whose near side is 2 cm ahead: pushed 10 cm its far side would end 2 cm
        // past the edge; the stroke stops with it 1 cm inside: 2 + 20 - 1 - 12 = 9 cm.
        let near = table(&[(x + 0.07, y, 0.05, 0.05)]);
        let l = push_length(&near, [x, y], 0.0, &hand, &cfg);
        assert!((l - 0.09).abs() < 0.005, "{l}");
        // A row of touching boxes to the edge leaves nothing: the push would shove it off.
        let row = table(&[(x + 0.07, y, 0.05, 0.05), (x + 0.165, y, 0.045, 0.03)]);
        assert!(push_length(&row, [x, y], 0.0, &hand, &cfg) < 0.02);
        // A box beyond a gap of 3 cm is not part of what the push moves first.
        let apart = table(&[(x + 0.03, y, 0.01, 0.05), (x + 0.17, y, 0.02, 0.03)]);
        assert!((push_length(&apart, [x, y], 0.0, &hand, &cfg) - 0.10).abs() < 1e-9);
        // Away from the line (5 cm to the side) a box is not met.
        let beside = table(&[(x + 0.07, y + 0.06, 0.01, 0.05)]);
        assert!((push_length(&beside, [x, y], 0.0, &hand, &cfg) - 0.10).abs() < 1e-9);
        // Off: the fingers' rule alone.
        cfg.control.push_keep_pushed_inside = false;
        assert!((push_length(&near, [x, y], 0.0, &hand, &cfg) - 0.10).abs() < 1e-9);
    }
}
