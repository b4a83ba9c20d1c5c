//! Running an evaluation: trials in parallel workers, deterministic shards, records on disk as
//! each trial ends (so an interrupted run resumes), and merging shards.

use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;
use std::time::Instant;

use super::metrics::{metrics, Metrics, StepRecord, TrialEnd, TrialResult};
use super::suite::{Suite, TrialSpec};
use crate::config::Config;
use crate::env::Env;
use crate::error::{Error, Result};
use crate::outcome::PrimitiveKind;
use crate::policy::baselines::{Geometric, RandomPolicy};
use crate::policy::Policy;
use crate::rng::Seeds;

/// How to run.
#[derive(Clone, Debug)]
pub struct EvalOptions {
    pub policy: String,
    pub suite: Suite,
    /// Trials per scene.
    pub trials: usize,
    pub workers: usize,
    /// (i, n): run trials whose index ≡ i − 1 (mod n).
    pub shard: (usize, usize),
    pub out: PathBuf,
    pub resume: bool,
    /// Replace the records of another run in `out` (without it, that is an error).
    pub force: bool,
    pub mesh_dir: PathBuf,
    /// Per-step PNGs under this directory (`trial_NNNNN/step_MMM_*.png`), as VPG saves them.
    pub save_images: Option<PathBuf>,
    /// The viewer log every trial writes to (under `trial_NNNNN/`).
    pub viewer: Option<crate::viewer::Viewer>,
    /// Each trial as a strip of pictures, one per action (`story/trial_NNNNN.png`).
    pub story: bool,
}

/// What `results.json` holds (no wall-clock fields: identical runs give identical files).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    pub policy: String,
    pub suite: String,
    pub seed: u64,
    pub config_hash: String,
    /// Trials in the whole suite (all shards).
    pub suite_trials: usize,
    pub metrics: Metrics,
    pub trials: Vec<TrialSummary>,
}

/// A trial without its steps.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialSummary {
    pub index: usize,
    pub scene: String,
    pub objects: usize,
    pub actions: usize,
    pub grasps: usize,
    pub grasp_successes: usize,
    pub pushes: usize,
    pub picked: usize,
    pub lost: usize,
    #[serde(default)]
    pub lost_before_first_action: usize,
    pub completed: bool,
    pub ended: TrialEnd,
    pub sim_seconds: f64,
}

impl From<&TrialResult> for TrialSummary {
    fn from(t: &TrialResult) -> Self {
        Self {
            index: t.index,
            scene: t.scene.clone(),
            objects: t.objects,
            actions: t.actions,
            grasps: t.grasps,
            grasp_successes: t.grasp_successes,
            pushes: t.pushes,
            picked: t.picked,
            lost: t.lost,
            lost_before_first_action: t.lost_before_first_action,
            completed: t.completed,
            ended: t.ended,
            sim_seconds: t.sim_seconds,
        }
    }
}

/// Consecutive failed grasps that end a trial (DESIGN.md "Parameters": more than 10).
pub const MAX_CONSECUTIVE_FAILURES: usize = 10;

/// The action cap of a trial with `n` objects (docs/decisions.md).
pub fn action_cap(n: usize) -> usize {
    (5 * n).max(10)
}

/// The policy a name gives: `geometric`, `random`, or `model:PATH` (a saved model, greedy).
pub fn make_policy(name: &str, seeds: &Seeds, cfg: &Config) -> Result<Box<dyn Policy>> {
    if let Some(path) = name.strip_prefix("model:") {
        return crate::policy::load_model(Path::new(path), seeds, cfg, name);
    }
    match name {
        "geometric" => Ok(Box::new(Geometric::default())),
        "random" => Ok(Box::new(RandomPolicy::new(seeds.stream("random_policy")))),
        other => Err(Error::invalid(
            "policy",
            format!("unknown policy '{other}': use geometric, random or model:PATH"),
        )),
    }
}

/// Runs one trial. A diverged simulation is recorded in the trial (`ended: diverged`, where
/// in `diverged`), not an error; a scene with no object in the workspace at the first
/// observation is an error.
pub fn run_trial(policy: &str, spec: &TrialSpec, cfg: &Config) -> Result<TrialResult> {
    run_trial_with(policy, spec, cfg, &|_| {}, &TrialLogs::default())
}

/// What a trial writes besides its record.
#[derive(Clone, Debug, Default)]
pub struct TrialLogs<'a> {
    /// Per-step PNGs under `images/trial_NNNNN/`.
    pub images: Option<&'a Path>,
    /// The viewer log (scoped to `trial_NNNNN`).
    pub viewer: Option<&'a crate::viewer::Viewer>,
    /// The trial's strip of pictures (`trial_NNNNN.png`) under this directory.
    pub story: Option<&'a Path>,
}

/// Where a running trial stands (after each action).
#[derive(Clone, Copy, Debug)]
pub struct StepProgress {
    pub trial: usize,
    pub actions: usize,
    pub objects: usize,
    pub objects_left: usize,
    /// The action just executed: its primitive, the policy's score (Q for a learned policy),
    /// whether a grasp held, whether the scene changed, objects binned and lost by it.
    pub primitive: PrimitiveKind,
    pub score: f64,
    pub grasped: Option<bool>,
    pub changed: bool,
    pub binned: usize,
    pub lost: usize,
}

/// Where one action's wall time went (`timing.json`; never in the trial records).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StepWall {
    #[serde(flatten)]
    pub decision: crate::env::DecisionWall,
    /// The whole decision: the stages above plus the bookkeeping around them.
    pub decide_ms: f64,
    /// Executing the primitive (simulation, control, the change test's render).
    pub execute_ms: f64,
    /// Simulated seconds the primitive took.
    pub execute_sim_s: f64,
}

/// [`run_trial`], telling `step` after every action.
pub fn run_trial_with(
    policy: &str,
    spec: &TrialSpec,
    cfg: &Config,
    step: &(dyn Fn(StepProgress) + Sync),
    logs: &TrialLogs<'_>,
) -> Result<TrialResult> {
    run_trial_timed(policy, spec, cfg, step, logs).map(|(t, _)| t)
}

/// [`run_trial_with`], with every action's wall time.
pub fn run_trial_timed(
    policy: &str,
    spec: &TrialSpec,
    cfg: &Config,
    step: &(dyn Fn(StepProgress) + Sync),
    logs: &TrialLogs<'_>,
) -> Result<(TrialResult, Vec<StepWall>)> {
    let seeds = Seeds::new(cfg.seed).child("trial", spec.index as u64);
    let mut policy = make_policy(policy, &seeds, cfg)?;
    let mut env = Env::new(cfg, seeds)?;
    let scope = format!("trial_{:05}", spec.index);
    env.set_viewer(logs.viewer.map(|v| v.scoped(&scope)));
    let mut r = TrialResult {
        index: spec.index,
        scene: spec.label.clone(),
        objects: 0,
        actions: 0,
        pushes: 0,
        grasps: 0,
        grasp_successes: 0,
        picked: 0,
        lost: 0,
        lost_before_first_action: 0,
        completed: false,
        ended: TrialEnd::ActionCap,
        diverged: None,
        sim_seconds: 0.0,
        steps: Vec::new(),
    };
    let images = logs.images.map(|d| d.join(&scope));
    let mut walls = Vec::new();
    let mut story = logs.story.map(|_| super::story::Story::new(cfg));
    match play(
        &mut env,
        policy.as_mut(),
        spec,
        (&mut r, &mut walls),
        step,
        (images.as_deref(), story.as_mut()),
    ) {
        Ok(end) => r.ended = end,
        Err(Error::SimDiverged { tick, body, what }) => {
            let at = format!(
                "tick {tick} after {} actions: body {body} ({what})",
                r.actions
            );
            tracing::warn!(trial = spec.index, %at, "simulation diverged; trial recorded as such");
            r.ended = TrialEnd::Diverged;
            r.diverged = Some(at);
        }
        Err(e) => return Err(e),
    }
    r.completed = r.ended != TrialEnd::Diverged
        && r.picked == r.objects
        && r.lost == 0
        && env.objects_left() == 0;
    r.sim_seconds = (env.sim_seconds() * 1e6).round() / 1e6;
    if let (Some(dir), Some(story)) = (logs.story, &story) {
        story.write(&r, &dir.join(format!("{scope}.png")))?;
    }
    if let Some(v) = logs.viewer {
        v.flush()?;
    }
    Ok((r, walls))
}

/// The trial's reset and actions, recorded into `r`; returns why it ended.
fn play(
    env: &mut Env,
    policy: &mut dyn Policy,
    spec: &TrialSpec,
    (r, walls): (&mut TrialResult, &mut Vec<StepWall>),
    step: &(dyn Fn(StepProgress) + Sync),
    (images, mut story): (Option<&Path>, Option<&mut super::story::Story>),
) -> Result<TrialEnd> {
    let reset = env.reset(&spec.scene)?;
    r.objects = reset.objects;
    r.lost_before_first_action = reset.lost;
    if r.objects == 0 {
        return Err(Error::invalid(
            format!("trial {} ({})", spec.index, spec.label),
            format!(
                "no object is in the workspace at the first observation ({} lost while the scene settled)",
                reset.lost
            ),
        ));
    }
    let cap = action_cap(r.objects);
    let mut fails = 0;
    loop {
        if env.objects_left() == 0 {
            return Ok(if r.picked > 0 {
                TrialEnd::Cleared
            } else {
                TrialEnd::LostAll
            });
        }
        if fails > MAX_CONSECUTIVE_FAILURES {
            return Ok(TrialEnd::FailedGrasps);
        }
        if r.actions >= cap {
            return Ok(TrialEnd::ActionCap);
        }
        let t0 = Instant::now();
        let decided = env.decide(policy)?;
        let decide_ms = t0.elapsed().as_secs_f64() * 1e3;
        // The controller starts at tick 0 at every reset.
        let (requested_tick, latency_ticks) = (decided.requested_tick, decided.latency_ticks());
        let (obs, d) = decided.decision;
        if let Some(dir) = images {
            super::images::step_images(dir, r.actions, &obs, &d, policy.q_values())?;
        }
        let t1 = Instant::now();
        let out = env.step(&obs, &d.action)?;
        walls.push(StepWall {
            decision: env.last_decision_wall(),
            decide_ms,
            execute_ms: t1.elapsed().as_secs_f64() * 1e3,
            execute_sim_s: out.ticks as f64 * env.dt(),
        });
        policy.outcome(&obs, &d.action, &out);
        r.actions += 1;
        if out.primitive == PrimitiveKind::Grasp {
            r.grasps += 1;
            if out.grasped == Some(true) {
                r.grasp_successes += 1;
                fails = 0;
            } else {
                fails += 1;
            }
        } else {
            r.pushes += 1;
        }
        r.picked += out.binned.len();
        r.lost += out.gone.len();
        if let Some(story) = story.as_deref_mut() {
            story.record(
                &obs,
                &d.action,
                &super::story::Happened {
                    primitive: out.primitive,
                    grasped: out.grasped,
                    changed: out.changed,
                    score: d.score,
                    binned: out.binned.len(),
                    lost: out.gone.len(),
                    objects_left: out.objects_left,
                },
            );
        }
        step(StepProgress {
            trial: spec.index,
            actions: r.actions,
            objects: r.objects,
            objects_left: out.objects_left,
            primitive: out.primitive,
            score: d.score,
            grasped: out.grasped,
            changed: out.changed,
            binned: out.binned.len(),
            lost: out.gone.len(),
        });
        let grasp = match d.action {
            crate::policy::Action::Grasp { candidate } => {
                obs.candidates.get(candidate).map(Into::into)
            }
            _ => None,
        };
        r.steps.push(StepRecord {
            action: d.action,
            score: d.score,
            requested_tick,
            latency_ticks,
            primitive: out.primitive,
            grasp,
            grasped: out.grasped,
            held_at_bin: out.held_at_bin,
            changed: out.changed,
            outcome: out.kind,
            detail: out.detail,
            ticks: out.ticks,
            binned: out.binned,
            gone: out.gone,
            objects_left: out.objects_left,
        });
    }
}

/// Where a run writes trial `index`'s record under its `--out`.
pub fn trial_path(out: &Path, index: usize) -> PathBuf {
    out.join("trials").join(format!("trial_{index:05}.json"))
}

/// A JSON record; a malformed one is named with its line.
fn read_json<T: serde::de::DeserializeOwned>(path: &Path) -> Result<T> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    serde_json::from_str(&text).map_err(|e| Error::SceneFile {
        path: path.into(),
        line: e.line(),
        reason: e.to_string(),
    })
}

/// The trial records of a run directory (`trials/`), in file-name (= index) order.
pub fn read_trials(dir: &Path) -> Result<Vec<TrialResult>> {
    let td = dir.join("trials");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&td)
        .map_err(|e| Error::io(&td, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .collect();
    files.sort();
    files.iter().map(|f| read_json(f)).collect()
}

/// How many trials the whole suite of the run in `dir` has (from its `run.json`).
pub fn suite_trials(dir: &Path) -> Result<usize> {
    Ok(read_json::<RunMeta>(&dir.join("run.json"))?.suite_trials)
}

fn write_json<T: Serialize>(path: &Path, v: &T) -> Result<()> {
    let text =
        serde_json::to_string_pretty(v).map_err(|e| Error::invalid("record", e.to_string()))?;
    std::fs::write(path, text + "\n").map_err(|e| Error::io(path, e))
}

#[derive(Serialize, Deserialize)]
struct RunMeta {
    policy: String,
    suite: String,
    seed: u64,
    config_hash: String,
    suite_trials: usize,
    /// A saved model's fingerprint (FNV-1a of its weights file; absent in older records and
    /// for the baselines): a run resumed after the file changed would mix two models' trials.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    model: Option<String>,
}

impl RunMeta {
    /// The first field in which a run recorded as `self` differs from `now`, if any (a
    /// fingerprint the older record lacks is not compared).
    fn differs(&self, now: &RunMeta) -> Option<String> {
        let named = [
            ("policy", &self.policy, &now.policy),
            ("suite", &self.suite, &now.suite),
        ];
        if let Some((f, a, b)) = named.iter().find(|(_, a, b)| a != b) {
            return Some(format!("{f} {a:?} recorded, {b:?} now"));
        }
        if self.seed != now.seed {
            return Some(format!("seed {} recorded, {} now", self.seed, now.seed));
        }
        if let (Some(a), Some(b)) = (&self.model, &now.model) {
            if a != b {
                return Some(format!(
                    "model fingerprint {a} recorded, {b} now (the weights file changed)"
                ));
            }
        }
        (self.config_hash != now.config_hash).then(|| {
            format!(
                "config_hash {} recorded, {} now (another configuration, or a build with other settings)",
                self.config_hash, now.config_hash
            )
        })
    }
}

fn run_meta(cfg: &Config, opts: &EvalOptions, suite_trials: usize) -> Result<RunMeta> {
    Ok(RunMeta {
        policy: opts.policy.clone(),
        suite: opts.suite.name(),
        seed: cfg.seed,
        config_hash: cfg.hash(),
        suite_trials,
        model: model_fingerprint(&opts.policy)?,
    })
}

/// Refuses to go on with the records in `dir` when its `run.json` is another run's.
fn check_recorded(dir: &Path, meta: &RunMeta) -> Result<()> {
    let path = dir.join("run.json");
    if !path.exists() {
        return Ok(());
    }
    let before: RunMeta = read_json(&path)?;
    match before.differs(meta) {
        Some(d) => Err(Error::invalid(
            "--resume",
            format!(
                "{} is another run's: {d}; --force without --resume replaces it",
                path.display()
            ),
        )),
        None => Ok(()),
    }
}

/// Whether `opts.out`'s records may be kept or continued by this run (same policy and model,
/// suite, seed and configuration); an error naming what differs otherwise.
pub fn check_resume(cfg: &Config, opts: &EvalOptions) -> Result<()> {
    check_recorded(&opts.out, &run_meta(cfg, opts, 0)?)
}

/// A `model:PATH` policy's fingerprint: FNV-1a of the weights file's bytes.
fn model_fingerprint(policy: &str) -> Result<Option<String>> {
    let Some(path) = policy.strip_prefix("model:") else {
        return Ok(None);
    };
    let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
    Ok(Some(format!("{:016x}", crate::rng::fnv1a(&bytes))))
}

/// Runs the evaluation and writes its records under `opts.out`.
pub fn run_eval(
    cfg: &Config,
    opts: &EvalOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<EvalReport> {
    run_eval_with(cfg, opts, progress, &|_| {})
}

/// [`run_eval`], telling `step` after every action of every trial.
pub fn run_eval_with(
    cfg: &Config,
    opts: &EvalOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
    step: &(dyn Fn(StepProgress) + Sync),
) -> Result<EvalReport> {
    let (i, n) = opts.shard;
    if n == 0 || i == 0 || i > n {
        return Err(Error::invalid(
            "--shard",
            format!("{i}/{n}: need 1 <= i <= n"),
        ));
    }
    make_policy(&opts.policy, &Seeds::new(0), cfg)?;
    let specs = opts.suite.trials(opts.trials.max(1), &opts.mesh_dir, cfg)?;
    let mine: Vec<&TrialSpec> = specs.iter().filter(|s| s.index % n == i - 1).collect();
    let trials_dir = opts.out.join("trials");
    let recorded = std::fs::read_dir(&trials_dir).map_or(0, |d| d.count());
    if recorded > 0 && !opts.resume && !opts.force {
        return Err(Error::invalid(
            "--out",
            format!(
                "{} holds {recorded} trial records of an earlier run: --resume to continue it, --force to replace it",
                opts.out.display()
            ),
        ));
    }
    if opts.force && !opts.resume && recorded > 0 {
        std::fs::remove_dir_all(&trials_dir).map_err(|e| Error::io(&trials_dir, e))?;
    }
    let meta = run_meta(cfg, opts, specs.len())?;
    if opts.resume && recorded > 0 {
        check_recorded(&opts.out, &meta)?;
    }
    std::fs::create_dir_all(&trials_dir).map_err(|e| Error::io(&opts.out, e))?;
    write_json(&opts.out.join("run.json"), &meta)?;
    let results: Mutex<Vec<Option<TrialResult>>> = Mutex::new(vec![None; mine.len()]);
    let wall: Mutex<Vec<(usize, f64, Vec<StepWall>)>> = Mutex::new(Vec::new());
    let mut todo = Vec::new();
    for (k, s) in mine.iter().enumerate() {
        let p = trial_path(&opts.out, s.index);
        if opts.resume && p.exists() {
            results.lock().expect("results")[k] = Some(read_json(&p)?);
        } else {
            todo.push(k);
        }
    }
    let story_dir = opts.story.then(|| opts.out.join("story"));
    let next = AtomicUsize::new(0);
    let done = AtomicUsize::new(mine.len() - todo.len());
    let first_error: Mutex<Option<Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..opts.workers.max(1).min(todo.len().max(1)) {
            scope.spawn(|| loop {
                let j = next.fetch_add(1, Ordering::SeqCst);
                if j >= todo.len() || first_error.lock().expect("error").is_some() {
                    break;
                }
                let k = todo[j];
                let spec = mine[k];
                let t0 = Instant::now();
                match run_trial_timed(
                    &opts.policy,
                    spec,
                    cfg,
                    step,
                    &TrialLogs {
                        images: opts.save_images.as_deref(),
                        viewer: opts.viewer.as_ref(),
                        story: story_dir.as_deref(),
                    },
                ) {
                    Ok((t, steps)) => {
                        if let Err(e) = write_json(&trial_path(&opts.out, spec.index), &t) {
                            *first_error.lock().expect("error") = Some(e);
                            break;
                        }
                        wall.lock().expect("wall").push((
                            spec.index,
                            t0.elapsed().as_secs_f64(),
                            steps,
                        ));
                        results.lock().expect("results")[k] = Some(t);
                        progress(done.fetch_add(1, Ordering::SeqCst) + 1, mine.len());
                    }
                    Err(e) => {
                        *first_error.lock().expect("error") = Some(Error::invalid(
                            format!("trial {}", spec.index),
                            e.to_string(),
                        ));
                        break;
                    }
                }
            });
        }
    });
    if let Some(e) = first_error.into_inner().expect("error") {
        return Err(e);
    }
    let trials: Vec<TrialResult> = results
        .into_inner()
        .expect("results")
        .into_iter()
        .flatten()
        .collect();
    let mut wall = wall.into_inner().expect("wall");
    wall.sort_by_key(|w| w.0);
    write_json(&opts.out.join("timing.json"), &timing(&wall))?;
    finish(&opts.out, meta, trials)
}

/// `timing.json`: each trial's wall time and actions, and per stage the total, the median
/// and the p99 over the actions of this invocation (resumed trials were timed before).
fn timing(wall: &[(usize, f64, Vec<StepWall>)]) -> serde_json::Value {
    let steps: Vec<&StepWall> = wall.iter().flat_map(|w| &w.2).collect();
    let stage = |f: &dyn Fn(&StepWall) -> f64, unit: f64| {
        let mut v: Vec<f64> = steps.iter().map(|s| f(s)).collect();
        v.sort_by(f64::total_cmp);
        let q = |p: f64| {
            v.get(((v.len() as f64 - 1.0) * p).round() as usize)
                .copied()
        };
        serde_json::json!({
            "total_s": v.iter().sum::<f64>() * unit,
            "median": q(0.5),
            "p99": q(0.99),
        })
    };
    let ms = 1e-3;
    serde_json::json!({
        "actions": steps.len(),
        "stages": {
            "observe_ms": stage(&|s| s.decision.observe_ms, ms),
            "candidates_ms": stage(&|s| s.decision.candidates_ms, ms),
            "policy_ms": stage(&|s| s.decision.policy_ms, ms),
            "nets_ms": stage(&|s| s.decision.nets_ms, ms),
            "executable_ms": stage(&|s| s.decision.executable_ms, ms),
            "decide_ms": stage(&|s| s.decide_ms, ms),
            "execute_ms": stage(&|s| s.execute_ms, ms),
            "execute_sim_s": stage(&|s| s.execute_sim_s, 1.0),
        },
        "trials": wall.iter().map(|(i, s, steps)| serde_json::json!({
            "index": i,
            "wall_s": s,
            "steps": steps,
        })).collect::<Vec<_>>(),
    })
}

fn finish(out: &Path, meta: RunMeta, mut trials: Vec<TrialResult>) -> Result<EvalReport> {
    trials.sort_by_key(|t| t.index);
    let report = EvalReport {
        policy: meta.policy,
        suite: meta.suite,
        seed: meta.seed,
        config_hash: meta.config_hash,
        suite_trials: meta.suite_trials,
        metrics: metrics(&trials),
        trials: trials.iter().map(TrialSummary::from).collect(),
    };
    write_json(&out.join("results.json"), &report)?;
    let traces = out.join("traces.jsonl");
    let mut lines = String::new();
    for t in &trials {
        for (k, s) in t.steps.iter().enumerate() {
            lines += &serde_json::to_string(
                &serde_json::json!({"trial": t.index, "step": k, "record": s}),
            )
            .map_err(|e| Error::invalid("trace", e.to_string()))?;
            lines.push('\n');
        }
    }
    std::fs::write(&traces, lines).map_err(|e| Error::io(&traces, e))?;
    super::plot::per_trial(&trials, &out.join("trials.png"))?;
    let md = out.join("results.md");
    std::fs::write(&md, table(&[&report])).map_err(|e| Error::io(&md, e))?;
    Ok(report)
}

/// The paper's table layout: Model | Objects | Completion | AE | GS.
pub fn table(reports: &[&EvalReport]) -> String {
    let pct = |v: Option<f64>| {
        v.map(|x| format!("{:.1} %", x * 100.0))
            .unwrap_or_else(|| "–".into())
    };
    let mut s = String::from("| Model | Objects | Completion | AE | GS | Trials | Actions | Picked | Lost | Lost before first action | Diverged |\n|---|---|---|---|---|---|---|---|---|---|---|\n");
    for r in reports {
        let m = &r.metrics;
        let picked: usize = r.trials.iter().map(|t| t.picked).sum();
        let objects: usize = r.trials.iter().map(|t| t.objects).sum();
        s += &format!(
            "| {} | {} | {} | {} | {} | {} | {} | {picked}/{objects} | {} | {} | {} |\n",
            r.policy,
            r.suite,
            pct(Some(m.completion)),
            pct(m.action_efficiency),
            pct(m.grasp_success),
            m.n_trials,
            m.actions,
            m.lost,
            m.lost_before_first_action,
            m.diverged
        );
    }
    s
}

/// Merges the trial records of several shard directories into `out` (identical to one run).
pub fn merge(dirs: &[PathBuf], out: &Path) -> Result<EvalReport> {
    let mut meta: Option<RunMeta> = None;
    let mut trials: Vec<TrialResult> = Vec::new();
    for d in dirs {
        let m: RunMeta = read_json(&d.join("run.json"))?;
        if let Some(first) = &meta {
            if let Some(diff) = first.differs(&m) {
                return Err(Error::invalid(
                    "merge",
                    format!("{} is from another run: {diff}", d.display()),
                ));
            }
        } else {
            meta = Some(m);
        }
        for t in read_trials(d)? {
            if trials.iter().any(|x| x.index == t.index) {
                return Err(Error::invalid(
                    "merge",
                    format!("trial {} appears in more than one directory", t.index),
                ));
            }
            trials.push(t);
        }
    }
    let meta = meta.ok_or_else(|| Error::invalid("merge", "no directories given"))?;
    std::fs::create_dir_all(out.join("trials")).map_err(|e| Error::io(out, e))?;
    for t in &trials {
        write_json(&trial_path(out, t.index), t)?;
    }
    write_json(&out.join("run.json"), &meta)?;
    finish(out, meta, trials)
}
