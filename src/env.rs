//! The MDP environment: a world with the robot, cameras and the grasp sampler.
//! `reset` builds a scene, `observe` renders heightmaps and candidates, `step` executes an
//! action through the controller and reports what the robot itself can tell (grasp success from
//! the gripper, scene change from the OpenCV difference) plus the objects left.

use std::sync::Arc;

use crate::config::Config;
use crate::control::{primitives, Controller, OutcomeKind};
use crate::error::{Error, Result};
use crate::grasp::{self, GraspSearch};
use crate::perception::{self, camera::Camera, change::ChangeTest, heightmap::Heightmap};
use crate::plant::{robot_setup, SimPlant};
use crate::policy::{Action, Observation};
use crate::rng::Seeds;
use crate::robot::reach::top_down;
use crate::robot::RobotModel;
use crate::scripted::local_max;
use crate::sim::scene::{self, Arrangement};
use crate::sim::{ShapeSet, World};

/// What a trial's scene is.
#[derive(Clone, Debug)]
pub enum SceneSpec {
    /// Random clutter of `n` objects from a shape set (seeded by the trial).
    Random { set: ShapeSet, n: usize },
    /// A fixed arrangement.
    Arrangement(Arc<Arrangement>),
}

/// What one step did.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct StepOutcome {
    /// "push" or "grasp".
    pub primitive: &'static str,
    /// For grasps: whether the gripper held something after lifting.
    pub grasped: Option<bool>,
    /// Whether the depth heightmap changed (DESIGN.md push-change test).
    pub changed: bool,
    pub changed_pixels: u64,
    /// How the controller ended the primitive.
    pub kind: OutcomeKind,
    /// Why the controller cut it short, if it did.
    pub detail: Option<String>,
    /// Ticks the primitive took.
    pub ticks: u64,
    /// Objects carried to the bin during this step.
    pub binned: Vec<String>,
    /// Objects that left the workspace or fell off the table during this step.
    pub gone: Vec<String>,
    /// Objects left in the workspace.
    pub objects_left: usize,
}

/// Removes every object whose centre is outside the workspace's x/y bounds, recording `reason`.
fn remove_outside(
    world: &mut World,
    ws: &crate::config::Workspace,
    reason: &'static str,
) -> Result<()> {
    let outside: Vec<_> = world
        .objects()
        .map(|(id, _)| id)
        .filter(|&id| {
            world
                .centre_of_mass(id)
                .is_ok_and(|c| !ws.contains_xy(c.into()))
        })
        .collect();
    for id in outside {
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
    ctl: Controller<SimPlant>,
    observations: u64,
    last_heights: Option<Vec<f32>>,
    reset_tick: u64,
}

impl Env {
    /// An environment with an empty table; `seeds` are the trial's.
    pub fn new(cfg: &Config, seeds: Seeds) -> Result<Self> {
        let (model, kin) = robot_setup(cfg)?;
        let plant = SimPlant::new(World::new(&cfg.sim)?, &model, cfg, &cfg.robot.home)?;
        let ctl = Controller::new(plant, kin, cfg, &cfg.robot.home);
        let search = GraspSearch {
            threads: cfg.threads,
            pregrasp: cfg.control.pregrasp_m,
            lift: cfg.control.lift_m,
            ..GraspSearch::default()
        };
        Ok(Self {
            cfg: cfg.clone(),
            model,
            cams: perception::cameras(&cfg.perception)?,
            search,
            seeds,
            ctl,
            observations: 0,
            last_heights: None,
            reset_tick: 0,
        })
    }

    /// Builds a fresh scene (the arm parked); returns the objects in the workspace.
    pub fn reset(&mut self, spec: &SceneSpec) -> Result<usize> {
        let mut world = World::new(&self.cfg.sim)?;
        match spec {
            SceneSpec::Random { set, n } => {
                scene::random_clutter(&mut world, *set, *n, &self.seeds, &self.cfg)?;
            }
            SceneSpec::Arrangement(a) => {
                scene::place_and_settle(&mut world, a, &self.cfg)?;
            }
        }
        // Objects that landed outside the workspace are not part of the trial.
        remove_outside(
            &mut world,
            &self.cfg.workspace,
            "outside the workspace at reset",
        )?;
        let plant = SimPlant::new(world, &self.model, &self.cfg, &self.cfg.robot.home)?;
        let kin = self.ctl.kin.clone();
        self.ctl = Controller::new(plant, kin, &self.cfg, &self.cfg.robot.home);
        self.last_heights = None;
        self.reset_tick = self.ctl.robot.world.tick();
        Ok(self.objects_left())
    }

    /// Objects whose centre is inside the workspace.
    pub fn objects_left(&self) -> usize {
        let w = &self.ctl.robot.world;
        w.objects()
            .filter(|(id, _)| {
                w.centre_of_mass(*id)
                    .is_ok_and(|c| self.cfg.workspace.contains_xy(c.into()))
            })
            .count()
    }

    /// Simulated seconds since the last reset.
    pub fn sim_seconds(&self) -> f64 {
        (self.ctl.robot.world.tick() - self.reset_tick) as f64 * self.cfg.sim.dt_s
    }

    fn render(&mut self) -> Result<perception::Observation> {
        self.observations += 1;
        perception::observe(
            &self.ctl.robot.world,
            &self.cams,
            &self.cfg,
            &self.seeds.child("observation", self.observations),
        )
    }

    /// Renders the heightmaps and samples the reachable antipodal grasp candidates.
    pub fn observe(&mut self) -> Result<Observation> {
        let obs = self.render()?;
        let views = grasp::observation_views(
            &obs,
            &self.cfg.workspace,
            self.cfg.perception.table_clearance_m as f32,
        );
        let vs: Vec<grasp::View> = views
            .iter()
            .map(|(c, vp)| grasp::View {
                cloud: c,
                normals: None,
                viewpoint: *vp,
            })
            .collect();
        let seeds = self.seeds.child("grasp_sampling", self.observations);
        let (_, candidates, _) = grasp::generate_views(
            &vs,
            &self.cfg.workspace,
            Some(&self.ctl.kin),
            &self.search,
            &seeds,
        )?;
        self.last_heights = Some(obs.heightmap.filled(0.0));
        Ok(Observation {
            heightmap: obs.heightmap,
            candidates,
            rotations: self.cfg.policy.rotations as usize,
        })
    }

    /// Executes `action` (chosen on `obs`).
    pub fn step(&mut self, obs: &Observation, action: &Action) -> Result<StepOutcome> {
        let h = &obs.heightmap;
        let c = &self.cfg.control;
        let natural = self.ctl.natural_closing();
        let home = self.ctl.home().to_vec();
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
        let (program, primitive) = match action {
            Action::Push { pixel, rotation } => {
                let [x, y] = check_pixel(*pixel)?;
                let surface = local_max(h, x, y, 0.01);
                let th = theta(*rotation);
                // A closed gripper pushes the same either way round: take the other closing
                // sign when only that one is reachable.
                let kin = &self.ctl.kin;
                let sign = if !primitives::push_reachable(kin, x, y, th, surface, tip, &natural, c)
                    && primitives::push_reachable(kin, x, y, th, surface, tip, &-natural, c)
                {
                    -natural
                } else {
                    natural
                };
                (
                    primitives::push(x, y, th, surface, tip, &home, &sign, c),
                    "push",
                )
            }
            Action::Grasp { candidate } => {
                let g = obs.candidates.get(*candidate).ok_or_else(|| {
                    Error::invalid(
                        "grasp candidate",
                        format!("{candidate} of {}", obs.candidates.len()),
                    )
                })?;
                (
                    // The sampler's reachability filter already chose the executable form.
                    primitives::grasp(
                        &g.pose,
                        g.width,
                        &home,
                        &self.ctl.bin_pose(),
                        &self.ctl.gripper_model(),
                        c,
                    ),
                    "grasp",
                )
            }
            Action::GraspTopDown { pixel, rotation } => {
                let [x, y] = check_pixel(*pixel)?;
                let top = h.heights[pixel.0 * h.cols + pixel.1].max(0.0) as f64;
                let pose = top_down([x, y, (top - 0.02).max(0.02)], theta(*rotation));
                (
                    primitives::grasp(
                        &primitives::prefer_closing(&pose, &natural),
                        0.06,
                        &home,
                        &self.ctl.bin_pose(),
                        &self.ctl.gripper_model(),
                        c,
                    ),
                    "grasp",
                )
            }
        };
        let binned_before = self.ctl.robot.binned.len();
        let removed_before = self.ctl.robot.world.removals().len();
        let out = self.ctl.run(&program)?;
        // Anything now outside the workspace is gone (pushed or dropped out).
        let w = &mut self.ctl.robot.world;
        remove_outside(w, &self.cfg.workspace, "left the workspace")?;
        w.settle()?;
        let binned = self.ctl.robot.binned[binned_before..].to_vec();
        let gone = self.ctl.robot.world.removals()[removed_before..]
            .iter()
            .filter(|r| r.reason != "released over the bin")
            .map(|r| format!("{} ({})", r.name, r.reason))
            .collect();
        let after = self.render()?;
        let before = self
            .last_heights
            .clone()
            .unwrap_or_else(|| obs.heightmap.filled(0.0));
        let change =
            ChangeTest::default().compare(&before, &after.heightmap.filled(0.0), h.rows, h.cols)?;
        Ok(StepOutcome {
            primitive,
            grasped: out.grasped,
            changed: change.changed,
            changed_pixels: change.changed_pixels,
            kind: out.kind,
            detail: out.detail.or_else(|| out.fault.map(|f| format!("{f:?}"))),
            ticks: out.ticks,
            binned,
            gone,
            objects_left: self.objects_left(),
        })
    }

    /// The empty-table heightmap test: whether anything stands in the workspace.
    pub fn heightmap_empty(h: &Heightmap) -> bool {
        h.heights.iter().all(|v| v.is_nan() || *v < 0.01)
    }
}
