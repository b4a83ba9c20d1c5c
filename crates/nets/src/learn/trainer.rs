//! Online Q-learning in the simulated environment (paper III-A), run through the same
//! environment and control loop as `eval`.
//!
//! One iteration: (checkpoint when due) → a new scene if needed → decide on sₜ (ε-greedy on
//! the nets' Q) → train the previous transition, now that Q(sₜ) is known → execute aₜ. A
//! transition that ends its scene (cleared, stalled, or at the scene's action cap) is trained
//! at once with no future value. A checkpoint holds everything the loop carries: the nets, the
//! target copy, both optimisers' momentum, ε's counters, every random stream, the replay
//! index, and the current scene as its seed and the actions executed in it — on resume the
//! scene is rebuilt by re-executing those actions in the deterministic simulator, so a resumed
//! run continues exactly where the checkpoint was taken.

pub use crate::learn::log::{read_log, rolling_grasp_success, LogLine, Method, WINDOW};
use serde::{Deserialize, Serialize};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use tch::Tensor;

use super::sgd::Sgd;
use crate::learn::params::TrainConfig;
use crate::learn::replay::{cut_file, Entry, Executed, Replay};
use crate::policy::grasp_net::{grasp_loss, GRASP_FEATURES};
use crate::policy::learned::{clamp_pixel, QPolicy, QValues};
use crate::policy::push_net::push_loss;
use crate::policy::store::{NetsKind, TrainingMeta};
use crate::policy::{input, Action, Decision, NetSpec, Nets, Observation, Policy, TargetNet};
use pushgrasp::config::Config;
use pushgrasp::env::{Env, SceneSpec};
use pushgrasp::error::{Error, Result};
use pushgrasp::outcome::PrimitiveKind;
use pushgrasp::perception::heightmap::Heightmap;
use pushgrasp::rng::{Seeds, Stream};
use pushgrasp::sim::ShapeSet;

/// How to run.
#[derive(Clone, Debug)]
pub struct TrainOptions {
    pub method: Method,
    pub out: PathBuf,
    /// The run's total actions.
    pub actions: u64,
    pub checkpoint_every: u64,
    pub resume: bool,
}

/// What a run directory was made for (`run.json`): a resume must match it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct RunInfo {
    format: String,
    method: Method,
    seed: u64,
    config_hash: String,
    spec: NetSpec,
    /// The source commit of the build that started the run (recorded, not compared).
    #[serde(default)]
    commit: String,
}

/// The transition waiting for the next observation's Q values.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct Pending {
    line: LogLine,
    executed: Executed,
}

/// The current scene: rebuilt on resume from its seed and the actions executed in it.
#[derive(Clone, Debug, Serialize, Deserialize)]
struct SceneState {
    index: u64,
    actions: Vec<Action>,
    stall: usize,
    last_was_push: bool,
}

/// Everything a checkpoint carries besides the tensors (`state.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct State {
    actions: u64,
    push_updates: u64,
    grasp_updates: u64,
    scenes: u64,
    cleared: u64,
    scene: Option<SceneState>,
    pending: Option<Pending>,
    explore_rng: Stream,
    replay_rng: Stream,
    surprise: Vec<f32>,
    replay_entries: usize,
    log_lines: usize,
    wall_s: f64,
}

/// What a run reports as it goes and at its end.
#[derive(Clone, Debug, Serialize)]
pub struct TrainSummary {
    pub method: String,
    pub actions: u64,
    pub scenes: u64,
    pub cleared_scenes: u64,
    /// Grasp success over the last 200 actions' grasps.
    pub grasp_success: Option<f64>,
    pub epsilon: f64,
    pub push_updates: u64,
    pub grasp_updates: u64,
    pub replay_bytes: u64,
    pub replay_bytes_per_action: Option<f64>,
    pub wall_s: f64,
    /// Whether the run had already reached its total (nothing to do).
    pub already_done: bool,
    pub out: PathBuf,
}

/// The bound of the future value V(s′) in a push's TD target (a grasp's Q is a success
/// probability; a push's is γ times a later value).
pub const VALUE_BOUND: f32 = 1.0;

/// Re-executes recorded actions (a resumed scene).
struct Fixed(Action);

impl Policy for Fixed {
    fn name(&self) -> &str {
        "replayed"
    }
    fn decide(&mut self, _obs: &Observation) -> Decision {
        Decision {
            action: self.0.clone(),
            score: 0.0,
        }
    }
    /// Only a candidate grasp needs the candidates.
    fn ranks_candidates(&self) -> bool {
        matches!(self.0, Action::Grasp { .. })
    }
}

fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let tmp = path.with_extension("tmp");
    let mut f = std::fs::File::create(&tmp).map_err(|e| Error::io(&tmp, e))?;
    f.write_all(bytes).map_err(|e| Error::io(&tmp, e))?;
    f.sync_all().map_err(|e| Error::io(&tmp, e))?;
    std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
}

fn sync(path: &Path) -> Result<()> {
    std::fs::File::open(path)
        .and_then(|f| f.sync_all())
        .map_err(|e| Error::io(path, e))
}

fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::SceneFile {
        path: path.into(),
        line: e.line(),
        reason: e.to_string(),
    })
}

/// The configuration a run was made with (`RUN/config.toml`; settings added to the project
/// since take their defaults).
pub fn run_config(out: &Path) -> Result<Config> {
    Config::load(&out.join("config.toml"))
}

/// The nets a method trains under a config (VPG's two FCNs, or the paper's push FCN and
/// grasp scorer).
pub fn spec_for(cfg: &Config, method: Method) -> NetSpec {
    NetSpec {
        architecture: if method == Method::Vpg {
            crate::policy::Architecture::Vpg
        } else {
            crate::policy::Architecture::Paper
        },
        ..spec_of(cfg)
    }
}

/// The grasp net's optimiser over the variables under `prefix`: the config's SGD, the paper's
/// grasp scorer's layers at their own rate (VPG's grasp FCN has none).
pub fn grasp_optimiser(p: &pushgrasp::policy::params::PolicyConfig, prefix: &str) -> Sgd {
    Sgd::new(prefix, p.learning_rate, p.momentum, p.weight_decay)
        .with_head("grasp.fc", p.grasp_head_learning_rate)
}

/// The paper's nets' spec of a config.
pub fn spec_of(cfg: &Config) -> NetSpec {
    NetSpec {
        architecture: crate::policy::Architecture::Paper,
        trunk: cfg.policy.trunk,
        light_width: cfg.policy.light_width,
        rotations: cfg.policy.rotations,
        rotate: cfg.policy.rotate,
        grasp_input: cfg.policy.grasp_input,
        head_kernel: cfg.policy.head_kernel,
    }
}

/// A training run.
pub struct Trainer {
    cfg: Config,
    tc: TrainConfig,
    opts: TrainOptions,
    policy: QPolicy,
    /// The push net's target copy θ⁻ (VPG keeps none: its targets come from the online nets).
    target: Option<TargetNet>,
    opt_push: Sgd,
    opt_grasp: Sgd,
    replay: Replay,
    state: State,
    env: Option<Env>,
    /// The current scene's last decision (the observation and Q the pending transition waits on).
    log: Vec<LogLine>,
    started: Instant,
    wall_before: f64,
    /// The viewer log each scene writes to (under `scene_NNNNN/`).
    viewer: Option<pushgrasp::viewer::Viewer>,
}

/// Set by Ctrl-C: the run checkpoints and stops at the next iteration.
pub static INTERRUPTED: AtomicBool = AtomicBool::new(false);

fn checkpoints(out: &Path) -> PathBuf {
    out.join("checkpoints")
}

impl Trainer {
    /// A new run in `opts.out`, or the last checkpoint of the run there with `opts.resume`.
    pub fn open(cfg: &Config, opts: TrainOptions) -> Result<Self> {
        if opts.checkpoint_every == 0 {
            return Err(Error::invalid("--checkpoint-every", "must be >= 1"));
        }
        crate::policy::torch::init(cfg.threads, Seeds::new(cfg.seed).u64_for("torch"))?;
        let info = RunInfo {
            format: "pushgrasp-train".into(),
            method: opts.method,
            seed: cfg.seed,
            config_hash: cfg.hash(),
            spec: spec_for(cfg, opts.method),
            commit: pushgrasp::commit(),
        };
        let run_json = opts.out.join("run.json");
        let latest = checkpoints(&opts.out).join("latest");
        if opts.resume {
            let found: RunInfo = read_json(&run_json)?;
            let saved = run_config(&opts.out)?;
            if let Some(d) = saved.first_difference(cfg) {
                return Err(Error::invalid(
                    format!("{}", opts.out.join("config.toml").display()),
                    format!("the run was made with another configuration: `{d}` differs (resume without --config to use the run's own)"),
                ));
            }
            for (field, same) in [
                ("method", found.method == info.method),
                ("seed", found.seed == info.seed),
                ("spec", found.spec == info.spec),
            ] {
                if !same {
                    return Err(Error::invalid(
                        format!("{} field `{field}`", run_json.display()),
                        format!(
                            "the run was made with {}, this command asks for {} (same --method, --seed and --config as the run, or a new --out)",
                            serde_json::to_string(&found).unwrap_or_default(),
                            serde_json::to_string(&info).unwrap_or_default()
                        ),
                    ));
                }
            }
            let name = std::fs::read_to_string(&latest).map_err(|e| Error::io(&latest, e))?;
            let dir = checkpoints(&opts.out).join(name.trim());
            return Self::resume(cfg, opts, &dir);
        }
        if run_json.exists() || opts.out.join("log.jsonl").exists() {
            return Err(Error::invalid(
                "--out",
                format!(
                    "{} holds another training run: --resume to continue it, or choose a new directory",
                    opts.out.display()
                ),
            ));
        }
        std::fs::create_dir_all(checkpoints(&opts.out)).map_err(|e| Error::io(&opts.out, e))?;
        write_atomic(
            &opts.out.join("config.toml"),
            toml::to_string(cfg)
                .map_err(|e| Error::invalid("config", e.to_string()))?
                .as_bytes(),
        )?;
        write_atomic(
            &run_json,
            (serde_json::to_string_pretty(&info).expect("run info") + "\n").as_bytes(),
        )?;
        let seeds = Seeds::new(cfg.seed);
        let nets = Nets::new(info.spec, seeds.u64_for("nets"))?;
        let tc = cfg.train.clone();
        let state = State {
            actions: 0,
            push_updates: 0,
            grasp_updates: 0,
            scenes: 0,
            cleared: 0,
            scene: None,
            pending: None,
            explore_rng: seeds.stream("explore"),
            replay_rng: seeds.stream("replay"),
            surprise: Vec::new(),
            replay_entries: 0,
            log_lines: 0,
            wall_s: 0.0,
        };
        let replay = Replay::create(
            &opts.out.join("replay"),
            (tc.replay_cap_mb * 1e6) as u64,
            cfg.workspace,
            cfg.perception.heightmap_resolution_m,
        )?;
        Self::assemble(cfg, opts, nets, state, replay, Vec::new())
    }

    fn assemble(
        cfg: &Config,
        opts: TrainOptions,
        nets: Nets,
        state: State,
        replay: Replay,
        log: Vec<LogLine>,
    ) -> Result<Self> {
        let p = &cfg.policy;
        let target = match nets.spec.architecture {
            crate::policy::Architecture::Paper => Some(TargetNet::new(&nets)?),
            crate::policy::Architecture::Vpg => None,
        };
        let (push_prefix, grasp_prefix) = match nets.spec.architecture {
            crate::policy::Architecture::Paper => ("push.", "grasp."),
            crate::policy::Architecture::Vpg => ("vpg.push.", "vpg.grasp."),
        };
        let mut policy = QPolicy::new(
            nets,
            cfg.workspace.centre(),
            cfg.train.epsilon(state.actions),
            state.explore_rng.clone(),
            opts.method.name(),
        );
        policy.push_explore = cfg.train.push_explore;
        Ok(Self {
            cfg: cfg.clone(),
            tc: cfg.train.clone(),
            opt_push: Sgd::new(push_prefix, p.learning_rate, p.momentum, p.weight_decay),
            opt_grasp: grasp_optimiser(p, grasp_prefix),
            opts,
            policy,
            target,
            replay,
            wall_before: state.wall_s,
            viewer: None,
            state,
            env: None,
            log,
            started: Instant::now(),
        })
    }

    fn resume(cfg: &Config, opts: TrainOptions, dir: &Path) -> Result<Self> {
        let state: State = read_json(&dir.join("state.json"))?;
        let spec = spec_for(cfg, opts.method);
        let nets = Nets::load(&dir.join("nets.ot"), spec)?;
        let log_path = opts.out.join("log.jsonl");
        let text = std::fs::read_to_string(&log_path).unwrap_or_default();
        let mut log = Vec::new();
        let mut kept = 0usize;
        for (k, line) in text.split_inclusive('\n').enumerate() {
            if log.len() == state.log_lines || !line.ends_with('\n') {
                break;
            }
            log.push(
                serde_json::from_str::<LogLine>(line).map_err(|e| Error::SceneFile {
                    path: log_path.clone(),
                    line: k + 1,
                    reason: e.to_string(),
                })?,
            );
            kept += line.len();
        }
        if log.len() != state.log_lines {
            return Err(Error::invalid(
                format!("training log {}", log_path.display()),
                format!(
                    "the checkpoint {} expects {} lines, the log holds {}",
                    dir.display(),
                    state.log_lines,
                    log.len()
                ),
            ));
        }
        cut_file(&log_path, kept as u64)?;
        let replay = Replay::open(
            &opts.out.join("replay"),
            state.replay_entries,
            state.actions,
            state.surprise.clone(),
            (cfg.train.replay_cap_mb * 1e6) as u64,
            cfg.workspace,
            cfg.perception.heightmap_resolution_m,
        )?;
        let mut t = Self::assemble(cfg, opts, nets, state, replay, log)?;
        if let Some(target) = t.target.as_mut() {
            target.load(&dir.join("target.ot"))?;
        }
        t.opt_push
            .load(&dir.join("opt_push.ot"), &t.policy.nets.vs)?;
        t.opt_grasp
            .load(&dir.join("opt_grasp.ot"), &t.policy.nets.vs)?;
        t.opt_push.steps = t.state.push_updates;
        t.opt_grasp.steps = t.state.grasp_updates;
        t.rebuild_scene()?;
        tracing::info!(
            checkpoint = %dir.display(),
            actions = t.state.actions,
            scenes = t.state.scenes,
            "resumed"
        );
        Ok(t)
    }

    fn scene_env(&self, index: u64) -> Result<Env> {
        let mut env = Env::new(
            &self.cfg,
            Seeds::new(self.cfg.seed).child("train_scene", index),
        )?;
        env.set_viewer(
            self.viewer
                .as_ref()
                .map(|v| v.scoped(&format!("scene_{index:05}"))),
        );
        Ok(env)
    }

    /// Logs every scene from the next one on to `viewer` (what the run records is unchanged).
    pub fn set_viewer(&mut self, viewer: Option<pushgrasp::viewer::Viewer>) {
        self.viewer = viewer;
    }

    fn scene_spec(&self) -> SceneSpec {
        SceneSpec::Random {
            set: ShapeSet::Train,
            n: self.tc.objects,
        }
    }

    /// Rebuilds the current scene by re-executing its recorded actions.
    fn rebuild_scene(&mut self) -> Result<()> {
        let Some(scene) = self.state.scene.clone() else {
            return Ok(());
        };
        let mut env = self.scene_env(scene.index)?;
        let replay = |env: &mut Env| -> Result<()> {
            env.reset(&self.scene_spec())?;
            for a in &scene.actions {
                let d = env.decide(&mut Fixed(a.clone()))?;
                let (obs, dec) = d.decision;
                env.step(&obs, &dec.action)?;
            }
            Ok(())
        };
        replay(&mut env).map_err(|e| {
            let made_by = read_json::<RunInfo>(&self.opts.out.join("run.json"))
                .ok()
                .map(|r| r.commit)
                .filter(|c| !c.is_empty())
                .unwrap_or_else(|| "the build that started it".into());
            Error::invalid(
                format!("resuming {}", self.opts.out.display()),
                format!(
                    "scene {} could not be rebuilt from its {} recorded actions ({e}); a build whose simulator or perception differs from the run's ({made_by}) cannot continue it",
                    scene.index,
                    scene.actions.len()
                ),
            )
        })?;
        self.env = Some(env);
        Ok(())
    }

    /// Starts the next scene with at least one object in the workspace.
    fn new_scene(&mut self) -> Result<()> {
        for _ in 0..100 {
            let index = self.state.scenes;
            self.state.scenes += 1;
            let mut env = self.scene_env(index)?;
            let reset = env.reset(&self.scene_spec())?;
            if reset.objects == 0 {
                continue;
            }
            self.state.scene = Some(SceneState {
                index,
                actions: Vec::new(),
                stall: 0,
                last_was_push: false,
            });
            self.env = Some(env);
            return Ok(());
        }
        Err(Error::invalid(
            "training scenes",
            "100 scenes in a row had no object in the workspace",
        ))
    }

    /// Runs until the total actions (or Ctrl-C), checkpointing; `progress` sees each action.
    pub fn run(
        &mut self,
        progress: &mut dyn FnMut(&LogLine, &TrainSummary),
    ) -> Result<TrainSummary> {
        if self.state.actions >= self.opts.actions {
            let mut s = self.summary();
            s.already_done = true;
            return Ok(s);
        }
        let mut last_checkpoint = self.state.actions;
        loop {
            let due = self
                .state
                .actions
                .is_multiple_of(self.opts.checkpoint_every)
                && self.state.actions != last_checkpoint;
            if due || INTERRUPTED.load(Ordering::SeqCst) || self.state.actions >= self.opts.actions
            {
                self.checkpoint()?;
                last_checkpoint = self.state.actions;
            }
            if INTERRUPTED.load(Ordering::SeqCst) || self.state.actions >= self.opts.actions {
                break;
            }
            self.iteration(progress)?;
        }
        self.save_final()?;
        Ok(self.summary())
    }

    fn iteration(&mut self, progress: &mut dyn FnMut(&LogLine, &TrainSummary)) -> Result<()> {
        if self.env.is_none() {
            self.new_scene()?;
        }
        self.policy.epsilon = self.tc.epsilon(self.state.actions);
        self.policy.explore = self.state.explore_rng.clone();
        let t0 = Instant::now();
        let decided = self.env.as_mut().expect("scene").decide(&mut self.policy)?;
        self.state.explore_rng = self.policy.explore.clone();
        if let Some(e) = self.policy.error.take() {
            return Err(e);
        }
        let decide_ms = t0.elapsed().as_secs_f64() * 1e3;
        let (obs, d) = decided.decision;
        let (q, explored) = self
            .policy
            .last
            .take()
            .ok_or_else(|| Error::invalid("learned policy", "no Q values recorded"))?;
        // The previous transition's target needs Q(sₜ): train it now.
        if let Some(p) = self.state.pending.take() {
            self.train_transition(p, Some((&q, &obs.heightmap)), progress)?;
        }
        let t1 = Instant::now();
        let out = self.env.as_mut().expect("scene").step(&obs, &d.action)?;
        let execute_ms = t1.elapsed().as_secs_f64() * 1e3;
        let h = &obs.heightmap;
        let executed = match &d.action {
            Action::Push { pixel, rotation } => Executed::Push {
                pixel: *pixel,
                rotation: *rotation,
            },
            Action::Grasp { candidate } => {
                let g = &obs.candidates[*candidate];
                let t = g.pose.translation.vector;
                Executed::Grasp {
                    features: g.features(self.cfg.workspace.centre()).to_vec(),
                    pixel: h
                        .pixel_of(t.x, t.y)
                        .unwrap_or_else(|| clamp_pixel(h, t.x, t.y)),
                }
            }
            Action::GraspTopDown { pixel, rotation } => Executed::GraspTopDown {
                pixel: *pixel,
                rotation: *rotation,
            },
        };
        let scene = self.state.scene.as_mut().expect("scene");
        scene.actions.push(d.action.clone());
        let held = out.grasped == Some(true);
        if held || out.changed {
            scene.stall = 0;
        } else {
            scene.stall += 1;
        }
        let after_push = scene.last_was_push;
        scene.last_was_push = out.primitive == PrimitiveKind::Push;
        let scene_end = if out.objects_left == 0 {
            self.state.cleared += 1;
            Some("cleared")
        } else if scene.stall >= self.tc.stall_actions {
            Some("stalled")
        } else if scene.actions.len() >= self.tc.scene_actions {
            Some("cap")
        } else {
            None
        };
        let line = LogLine {
            action: self.state.actions,
            scene: scene.index,
            primitive: out.primitive,
            act: d.action.clone(),
            explored,
            q: q.of(&d.action).unwrap_or(d.score as f32),
            label: 0.0,
            reward: 0.0,
            loss: 0.0,
            replay_of: None,
            replay_loss: None,
            epsilon: self.policy.epsilon,
            grasped: out.grasped,
            held_at_bin: out.held_at_bin,
            binned: out.binned.len(),
            changed: out.changed,
            vanished_pixels: out.vanished_pixels,
            after_push,
            objects_left: out.objects_left,
            scene_end: scene_end.map(Into::into),
            ticks: out.ticks,
            observe_ms: (decide_ms - q.nets_ms).max(0.0),
            nets_ms: q.nets_ms,
            execute_ms,
            train_ms: 0.0,
        };
        // Stored now (the heightmap is this observation's); labelled when trained.
        self.write_heightmap(self.state.actions, h)?;
        self.state.actions += 1;
        let pending = Pending { line, executed };
        if scene_end.is_some() {
            if let Some(v) = &self.viewer {
                v.flush()?;
            }
            self.env = None;
            self.state.scene = None;
            self.train_transition(pending, None, progress)?;
        } else {
            self.state.pending = Some(pending);
        }
        Ok(())
    }

    fn write_heightmap(&mut self, action: u64, h: &Heightmap) -> Result<()> {
        self.replay.stage(action, h)
    }

    fn future_value(&self, next: &QValues, next_h: &Heightmap) -> Result<f32> {
        match &self.target {
            Some(t) => future_value(t, next, next_h),
            // VPG: the best next action's Q from the online nets, over both maps.
            None => Ok(next
                .best_push()
                .map(|p| p.2)
                .into_iter()
                .chain(next.best_topdown().map(|g| g.2))
                .fold(0.0f32, f32::max)),
        }
    }

    fn train_transition(
        &mut self,
        p: Pending,
        next: Option<(&QValues, &Heightmap)>,
        progress: &mut dyn FnMut(&LogLine, &TrainSummary),
    ) -> Result<()> {
        let t0 = Instant::now();
        let mut line = p.line;
        let h = self.replay.staged(line.action)?;
        // A push that lost what it moved counts as one that changed nothing (the method's rule,
        // or the config's).
        let changed = match line.primitive {
            PrimitiveKind::Push => {
                self.tc
                    .push_counts(self.opts.method, line.changed, line.vanished_pixels)
            }
            PrimitiveKind::Grasp => line.changed,
        };
        // The future value is needed only where the rule bootstraps.
        let needs_future = changed || self.opts.method == Method::Vpg;
        let v = match next {
            Some((q, nh)) if needs_future => Some(self.future_value(q, nh)?),
            _ => None,
        };
        let (label, reward, success) = label_for(
            self.opts.method,
            line.primitive,
            self.tc.grasp_label.held(line.grasped, line.held_at_bin),
            changed,
            self.tc.gamma as f32,
            v,
        );
        let (loss, _) = self.update(&h, &p.executed, label)?;
        line.label = label;
        line.reward = reward;
        line.loss = loss;
        self.replay.push(Entry {
            action: line.action,
            primitive: line.primitive,
            executed: p.executed,
            label,
            reward,
            success,
            predicted: line.q,
        })?;
        if self.tc.replay {
            if let Some(k) = self
                .replay
                .sample(line.primitive, success, &mut self.state.replay_rng)
            {
                let e = self.replay.entries[k].clone();
                let rh = self.replay.heightmap(k)?;
                let (rl, pred) = self.update(&rh, &e.executed, e.label)?;
                self.replay.surprise[k] = (pred - e.label).abs();
                line.replay_of = Some(e.action);
                line.replay_loss = Some(rl);
            }
        }
        line.train_ms = t0.elapsed().as_secs_f64() * 1e3;
        self.append_log(&line)?;
        progress(&line, &self.summary());
        Ok(())
    }

    /// One SGD step on one executed action against `label`; returns the loss and the net's
    /// prediction before the step.
    fn update(&mut self, h: &Heightmap, executed: &Executed, label: f32) -> Result<(f32, f32)> {
        let nets = &self.policy.nets;
        let r = match executed {
            Executed::Grasp { features, pixel } => {
                grasp_step(nets, &mut self.opt_grasp, h, features, *pixel, label)?
            }
            Executed::GraspTopDown { pixel, rotation } => {
                map_step(nets, &mut self.opt_grasp, h, *pixel, *rotation, label, true)?
            }
            Executed::Push { pixel, rotation } => {
                let r = push_step(nets, &mut self.opt_push, h, *pixel, *rotation, label)?;
                self.state.push_updates += 1;
                if self
                    .state
                    .push_updates
                    .is_multiple_of(self.tc.target_update_every)
                {
                    if let Some(target) = self.target.as_mut() {
                        target.hard_update(&self.policy.nets)?;
                    }
                }
                return Ok(r);
            }
        };
        self.state.grasp_updates += 1;
        Ok(r)
    }

    fn append_log(&mut self, line: &LogLine) -> Result<()> {
        let path = self.opts.out.join("log.jsonl");
        let mut text =
            serde_json::to_string(line).map_err(|e| Error::invalid("log", e.to_string()))?;
        text.push('\n');
        std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&path)
            .and_then(|mut f| f.write_all(text.as_bytes()))
            .map_err(|e| Error::io(&path, e))?;
        self.log.push(line.clone());
        self.state.log_lines = self.log.len();
        Ok(())
    }

    /// The run so far.
    pub fn summary(&self) -> TrainSummary {
        let bytes = self.replay.bytes;
        TrainSummary {
            method: self.opts.method.name().into(),
            actions: self.state.actions,
            scenes: self.state.scenes,
            cleared_scenes: self.state.cleared,
            grasp_success: rolling_grasp_success(&self.log, WINDOW),
            epsilon: self.tc.epsilon(self.state.actions),
            push_updates: self.state.push_updates,
            grasp_updates: self.state.grasp_updates,
            replay_bytes: bytes,
            replay_bytes_per_action: (!self.replay.entries.is_empty())
                .then(|| bytes as f64 / self.replay.entries.len() as f64),
            wall_s: self.wall_before + self.started.elapsed().as_secs_f64(),
            already_done: false,
            out: self.opts.out.clone(),
        }
    }

    fn training_meta(&self) -> TrainingMeta {
        TrainingMeta {
            method: self.opts.method.name().into(),
            push_reward: self.opts.method.push_reward() as f64,
            grasp_label: self.tc.grasp_label,
            push_explore: self.tc.push_explore,
            lost_push_pixels: self.tc.lost_push_pixels(self.opts.method),
            gamma: self.tc.gamma,
            actions: self.state.actions,
            seed: self.cfg.seed,
            // The checkout's commit when the run started (the binary's source; the checkout
            // may have moved on since), or now for a run that did not record it.
            commit: read_json::<RunInfo>(&self.opts.out.join("run.json"))
                .ok()
                .map(|r| r.commit)
                .filter(|c| !c.is_empty())
                .unwrap_or_else(pushgrasp::commit),
        }
    }

    /// Writes a checkpoint directory, then points `checkpoints/latest` at it (rename: a crash
    /// at any moment leaves the previous checkpoint in force), and redraws the curves.
    fn checkpoint(&mut self) -> Result<()> {
        self.state.surprise = self.replay.surprise.clone();
        self.state.replay_entries = self.replay.entries.len();
        self.state.wall_s = self.wall_before + self.started.elapsed().as_secs_f64();
        let root = checkpoints(&self.opts.out);
        let name = format!("ckpt-{:06}", self.state.actions);
        let dir = root.join(&name);
        let tmp = root.join(format!("{name}.tmp"));
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        }
        std::fs::create_dir_all(&tmp).map_err(|e| Error::io(&tmp, e))?;
        let hash = self.cfg.hash();
        let meta = self.training_meta();
        self.policy
            .nets
            .save_with(&tmp.join("nets.ot"), &hash, &self.cfg, Some(&meta))?;
        if let Some(target) = &self.target {
            target.save(&tmp.join("target.ot"))?;
        }
        self.opt_push.save(&tmp.join("opt_push.ot"))?;
        self.opt_grasp.save(&tmp.join("opt_grasp.ot"))?;
        let state = serde_json::to_string(&self.state)
            .map_err(|e| Error::invalid("state", e.to_string()))?;
        std::fs::write(tmp.join("state.json"), state + "\n").map_err(|e| Error::io(&tmp, e))?;
        for f in std::fs::read_dir(&tmp).map_err(|e| Error::io(&tmp, e))? {
            sync(&f.map_err(|e| Error::io(&tmp, e))?.path())?;
        }
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        }
        std::fs::rename(&tmp, &dir).map_err(|e| Error::io(&dir, e))?;
        sync(&root)?;
        write_atomic(&root.join("latest"), format!("{name}\n").as_bytes())?;
        // Keep the newest two.
        let mut old: Vec<PathBuf> = std::fs::read_dir(&root)
            .map_err(|e| Error::io(&root, e))?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .filter(|p| {
                p.is_dir()
                    && p.file_name()
                        .and_then(|n| n.to_str())
                        .is_some_and(|n| n.starts_with("ckpt-") && !n.ends_with(".tmp"))
            })
            .collect();
        old.sort();
        for p in old.iter().rev().skip(2) {
            std::fs::remove_dir_all(p).map_err(|e| Error::io(p, e))?;
        }
        // Snapshots of the nets every `train.snapshot_every` actions stay (for validation).
        if self.state.actions > 0 && self.state.actions.is_multiple_of(self.tc.snapshot_every) {
            let snaps = self.opts.out.join("snapshots");
            std::fs::create_dir_all(&snaps).map_err(|e| Error::io(&snaps, e))?;
            let name = format!("nets-{:06}.ot", self.state.actions);
            for (from, to) in [
                (dir.join("nets.ot"), snaps.join(&name)),
                (
                    crate::policy::spec::meta_path(&dir.join("nets.ot")),
                    crate::policy::spec::meta_path(&snaps.join(&name)),
                ),
            ] {
                std::fs::copy(&from, &to).map_err(|e| Error::io(&to, e))?;
            }
        }
        crate::learn::curves::draw(
            &self.log,
            &self.opts.out.join("curves.png"),
            self.opts.method.name(),
        )?;
        tracing::debug!(checkpoint = %dir.display(), "checkpoint written");
        Ok(())
    }

    fn save_final(&self) -> Result<()> {
        let meta = self.training_meta();
        self.policy.nets.save_with(
            &self.opts.out.join("final.ot"),
            &self.cfg.hash(),
            &self.cfg,
            Some(&meta),
        )
    }

    /// The nets being trained.
    pub fn nets(&self) -> &Nets {
        &self.policy.nets
    }
}

/// The training label of a transition, its reward, and its outcome class (held / changed),
/// by the method's rule (paper III-A; VPG's code), given V(s′) (`None`: the scene ended).
///
/// - ours: grasp → 1 if held, else 0 (binary cross-entropy, no bootstrap); push → 0 when
///   nothing changed, else γ·V(s′), V clamped to [0, 1] (a grasp's Q is a probability).
/// - ours-push-reward: as ours, a push that changed the scene earning 0.5 + γ·V(s′).
/// - vpg: grasp → (1 if held) + γ·V(s′); push → 0 when nothing changed, else 0.5 + γ·V(s′);
///   V clamped to [0, 1 / (1 − γ)] (a discounted sum of rewards of at most 1).
pub fn label_for(
    method: Method,
    primitive: PrimitiveKind,
    held: bool,
    changed: bool,
    gamma: f32,
    future: Option<f32>,
) -> (f32, f32, bool) {
    let bound = if method == Method::Vpg {
        1.0 / (1.0 - gamma)
    } else {
        VALUE_BOUND
    };
    let v = future.map_or(0.0, |v| v.clamp(0.0, bound));
    match primitive {
        PrimitiveKind::Grasp => {
            let r = held as u8 as f32;
            if method == Method::Vpg {
                (r + gamma * v, r, held)
            } else {
                (r, r, held)
            }
        }
        PrimitiveKind::Push if !changed => (0.0, 0.0, false),
        PrimitiveKind::Push => {
            let r = method.push_reward();
            (r + gamma * v, r, true)
        }
    }
}

/// The push TD target's future value V(s′): the best next action by the online nets' Q
/// (`next`: every allowed push pixel and every grasp candidate), valued by the target copy
/// θ⁻ for a push and by the grasp scorer for a grasp (the paper keeps no target copy of it).
pub fn future_value(target: &TargetNet, next: &QValues, next_h: &Heightmap) -> Result<f32> {
    match (next.best_push(), next.best_grasp()) {
        (Some((pixel, k, qp)), g) if g.is_none_or(|g| qp >= g.1) => {
            target_push_q(target, next_h, pixel, k)
        }
        (_, Some((_, qg))) => Ok(qg),
        _ => Ok(0.0),
    }
}

/// One SGD step of the grasp scorer on one executed candidate (features at `pixel` of the
/// colour heightmap) against its label (held > 0.5); the loss and the prediction before it.
pub fn grasp_step(
    nets: &Nets,
    opt: &mut Sgd,
    h: &Heightmap,
    features: &[f32],
    pixel: (usize, usize),
    label: f32,
) -> Result<(f32, f32)> {
    let NetsKind::Paper { grasp, .. } = &nets.nets else {
        return Err(Error::invalid("training", "needs the paper's nets"));
    };
    if features.len() != GRASP_FEATURES as usize {
        return Err(Error::invalid(
            "grasp features",
            format!("{} values, the net takes {GRASP_FEATURES}", features.len()),
        ));
    }
    opt.zero_grad(&nets.vs);
    let color = input::color_tensor(h);
    let fmap = grasp.feature_map(&color, true)?;
    let f = Tensor::of_slice(features).view([1, GRASP_FEATURES]);
    let px = Tensor::of_slice(&[pixel.0 as i64, pixel.1 as i64]).view([1, 2]);
    let logits = grasp.logits(&fmap, &f, &px)?;
    let loss = grasp_loss(&logits, 0, label > 0.5)?;
    let pred = logits.sigmoid().double_value(&[0]) as f32;
    loss.backward();
    opt.step(&nets.vs);
    Ok((loss.double_value(&[]) as f32, pred))
}

/// One SGD step of the push net on one executed push (its rotation alone, as VPG trains)
/// against the TD label; the Huber loss and the prediction before it.
pub fn push_step(
    nets: &Nets,
    opt: &mut Sgd,
    h: &Heightmap,
    pixel: (usize, usize),
    rotation: usize,
    label: f32,
) -> Result<(f32, f32)> {
    map_step(nets, opt, h, pixel, rotation, label, false)
}

/// One SGD step of a dense rotated map — the push net, or (with `grasp_map`) VPG's grasp
/// FCN — on one executed pixel and rotation against its label (Huber).
pub fn map_step(
    nets: &Nets,
    opt: &mut Sgd,
    h: &Heightmap,
    pixel: (usize, usize),
    rotation: usize,
    label: f32,
    grasp_map: bool,
) -> Result<(f32, f32)> {
    let push = match (&nets.nets, grasp_map) {
        (NetsKind::Paper { push, .. }, false) => push,
        (NetsKind::Vpg(v), false) => &v.push,
        (NetsKind::Vpg(v), true) => &v.grasp,
        (NetsKind::Paper { .. }, true) => {
            return Err(Error::invalid(
                "training",
                "the paper's nets have no dense grasp map",
            ))
        }
    };
    opt.zero_grad(&nets.vs);
    let (color, depth) = (input::color_tensor(h), input::depth_tensor(h));
    let q = push.forward_rotations(&color, &depth, &[rotation as i64], true)?;
    let loss = push_loss(&q, 0, pixel.0 as i64, pixel.1 as i64, label as f64)?;
    let pred = q.double_value(&[0, pixel.0 as i64, pixel.1 as i64]) as f32;
    loss.backward();
    opt.step(&nets.vs);
    Ok((loss.double_value(&[]) as f32, pred))
}

/// The target copy's Q at one push (its rotation alone, eval mode).
pub fn target_push_q(
    target: &TargetNet,
    h: &Heightmap,
    pixel: (usize, usize),
    rotation: usize,
) -> Result<f32> {
    let (c, d) = (input::color_tensor(h), input::depth_tensor(h));
    tch::no_grad(|| {
        let q = target
            .push
            .forward_rotations(&c, &d, &[rotation as i64], false)?;
        Ok(q.double_value(&[0, pixel.0 as i64, pixel.1 as i64]) as f32)
    })
}
