//! `eval`, `merge` and `demo`: seeded trials of a policy and the paper's table.

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

use super::{apply_seed, Report, SetArg};
use pushgrasp::config::Config;
use pushgrasp::eval::{self, run::TrialSummary, EvalOptions, EvalReport, Suite};

#[derive(Args)]
pub struct EvalArgs {
    /// Policy: geometric (best antipodal candidate, else a push), random (seeded floor), or
    /// model:FILE.ot (a model saved by `train`, greedy).
    #[arg(long, default_value = "geometric")]
    pub(super) policy: String,
    /// Suite: random, fewer, adversarial, ycb, or cases:DIR.
    #[arg(long, default_value = "random")]
    suite: String,
    /// Objects per scene for random and ycb.
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// Shape set for random: train (5 blocks), test (10 shapes) or ycb (the same as --suite ycb).
    #[arg(long, value_enum, default_value = "test")]
    shapes: SetArg,
    /// Trials (per arrangement for adversarial and cases:DIR, per N for fewer).
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Parallel workers (one world each).
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// Run shard i of n (1-based), e.g. 2/4; merge shards with `pushgrasp merge`.
    #[arg(long, value_name = "I/N", default_value = "1/1")]
    shard: String,
    /// Directory for trials/, results.json, results.md, traces.jsonl, timing.json.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Keep trials already recorded in --out and run only the rest.
    #[arg(long)]
    resume: bool,
    /// Replace another run's records in --out (refused otherwise).
    #[arg(long, conflicts_with = "resume")]
    force: bool,
    /// Directory that mesh names in arrangement files resolve against.
    #[arg(long, value_name = "DIR", default_value = ".")]
    mesh_dir: PathBuf,
    /// Write per-step pictures (heightmap, candidates by score with the chosen one, the push Q
    /// map of a learned policy) under DIR/trial_NNNNN/.
    #[arg(long, value_name = "DIR")]
    save_images: Option<PathBuf>,
    /// Draw each trial as a strip of pictures, one per action: the heightmap the policy saw
    /// with the grasp or push it chose, green where it held or moved something, red where not
    /// (OUT/story/trial_NNNNN.png).
    #[arg(long)]
    story: bool,
    /// Write a viewer log (the bodies over simulated time, camera images, clouds, heightmaps,
    /// candidates by score, Q maps, each action and its outcome) for the rerun viewer 0.36;
    /// needs a build with `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    rerun: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct MergeArgs {
    /// Shard output directories.
    #[arg(required = true)]
    dirs: Vec<PathBuf>,
    /// Output directory.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct DemoArgs {
    /// Output directory of the demo's records.
    #[arg(long, value_name = "DIR", default_value = "target/demo")]
    out: PathBuf,
    /// The policy: geometric, random or model:FILE.ot (default: the shipped trained model,
    /// assets/models/ours.ot).
    #[arg(long)]
    pub(super) policy: Option<String>,
    /// Objects per scene.
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// Shape set: test (the 5 training blocks and 5 novel shapes, as in the paper's Table I),
    /// train (the 5 blocks) or ycb.
    #[arg(long, value_enum, default_value = "test")]
    shapes: SetArg,
    /// Scenes (trials), each seeded from the config's seed.
    #[arg(long, default_value_t = 2)]
    trials: usize,
    /// Write a viewer log (the bodies over simulated time, camera images, clouds, heightmaps,
    /// candidates by score, Q maps, each action and its outcome) for the rerun viewer 0.36;
    /// needs a build with `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    rerun: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct EvalOutput {
    policy: String,
    suite: String,
    seed: u64,
    completion: f64,
    grasp_success: Option<f64>,
    action_efficiency: Option<f64>,
    grasp_to_push: Option<f64>,
    n_trials: usize,
    actions: usize,
    sim_seconds_mean: f64,
    wall_s: f64,
    out: PathBuf,
    /// Where the trials' strips of pictures are (`--story`, the demo).
    #[serde(skip_serializing_if = "Option::is_none")]
    story: Option<PathBuf>,
    trials: Vec<TrialSummary>,
    /// The paper's table for the human-readable output.
    #[serde(skip)]
    table: String,
}

impl EvalOutput {
    fn new(r: EvalReport, started: Instant, out: PathBuf) -> Self {
        let table = eval::run::table(&[&r]);
        let m = r.metrics;
        Self {
            policy: r.policy,
            suite: r.suite,
            seed: r.seed,
            completion: m.completion,
            grasp_success: m.grasp_success,
            action_efficiency: m.action_efficiency,
            grasp_to_push: m.grasp_to_push,
            n_trials: m.n_trials,
            actions: m.actions,
            sim_seconds_mean: m.sim_seconds_mean,
            wall_s: started.elapsed().as_secs_f64(),
            out,
            story: None,
            trials: r.trials,
            table,
        }
    }
}

impl Report for EvalOutput {
    fn print(&self) {
        println!(
            "{:>5}  {:<28} {:>7} {:>7} {:>6} {:>4} {:>11}  {:<24} {:>9}",
            "trial",
            "scene",
            "objects",
            "actions",
            "picked",
            "lost",
            "grasps held",
            "ended",
            "sim, s"
        );
        for t in &self.trials {
            println!(
                "{:>5}  {:<28} {:>7} {:>7} {:>6} {:>4} {:>11}  {:<24} {:>9.1}",
                t.index,
                t.scene,
                t.objects,
                t.actions,
                t.picked,
                t.lost,
                format!("{}/{}", t.grasp_successes, t.grasps),
                if t.completed {
                    "completed".to_string()
                } else {
                    format!("{} (incomplete)", t.ended)
                },
                t.sim_seconds
            );
        }
        println!();
        print!("{}", self.table);
        println!(
            "records in {} ({:.1} s wall, {:.1} s simulated per trial)",
            self.out.display(),
            self.wall_s,
            self.sim_seconds_mean
        );
        if let Some(line) = stage_line(&self.out) {
            println!("{line}");
        }
        if let Some(story) = &self.story {
            println!(
                "each trial action by action: {}/trial_NNNNN.png; per trial: {}",
                story.display(),
                self.out.join("trials.png").display()
            );
        }
    }
}

/// Where an action's wall time went (medians from `timing.json`), when this run timed any.
fn stage_line(out: &std::path::Path) -> Option<String> {
    let text = std::fs::read_to_string(out.join("timing.json")).ok()?;
    let t: serde_json::Value = serde_json::from_str(&text).ok()?;
    if t["actions"].as_u64()? == 0 {
        return None;
    }
    let m = |k: &str| t["stages"][k]["median"].as_f64().unwrap_or(f64::NAN);
    Some(format!(
        "per action (median): observe {:.0} ms, candidates {:.0} ms, policy {:.0} ms (nets {:.0}), \
         reachability {:.0} ms, execute {:.0} ms wall / {:.1} s simulated",
        m("observe_ms"),
        m("candidates_ms"),
        m("policy_ms"),
        m("nets_ms"),
        m("executable_ms"),
        m("execute_ms"),
        m("execute_sim_s")
    ))
}

/// Runs an evaluation with a progress bar (unless `quiet`) and prints its table; `each_action`
/// prints a line per action as it ends (the demo's).
fn run_and_print(cfg: &Config, opts: EvalOptions, json: bool, each_action: bool) -> Result<()> {
    let started = Instant::now();
    let bar = (!json).then(|| {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:30}] {pos}/{len} trials ({elapsed})",
            )
            .expect("a valid progress template")
            .progress_chars("=> "),
        );
        b.set_message(format!("{} on {}", opts.policy, opts.suite.name()));
        b
    });
    // Off a terminal the bar is not drawn: a log line per finished trial instead.
    let terminal = std::io::IsTerminal::is_terminal(&std::io::stderr());
    let progress = |done: usize, total: usize| {
        if let Some(b) = &bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
            if !terminal {
                tracing::info!(
                    done,
                    total,
                    elapsed_s = started.elapsed().as_secs(),
                    "trial finished"
                );
            }
        }
    };
    let step = |p: eval::run::StepProgress| {
        if each_action && !json {
            let (what, _) = eval::story::outcome_words(p.primitive, p.grasped, p.changed);
            let mut line = format!(
                "  trial {} action {:>2}: {what:<24} score {:>6.3}   {} of {} objects left",
                p.trial, p.actions, p.score, p.objects_left, p.objects
            );
            if p.binned > 0 {
                line += &format!(", {} binned", p.binned);
            }
            if p.lost > 0 {
                line += &format!(", {} LOST", p.lost);
            }
            match &bar {
                Some(b) => b.suspend(|| println!("{line}")),
                None => println!("{line}"),
            }
        }
        let msg = format!(
            "{} on {} — trial {}: {} actions, {}/{} objects left",
            opts.policy,
            opts.suite.name(),
            p.trial,
            p.actions,
            p.objects_left,
            p.objects
        );
        match &bar {
            Some(b) if terminal => b.set_message(msg),
            Some(_) if p.actions.is_multiple_of(10) => tracing::info!(
                trial = p.trial,
                actions = p.actions,
                objects_left = p.objects_left,
                objects = p.objects,
                "trial running"
            ),
            _ => {}
        }
    };
    let r = eval::run::run_eval_with(cfg, &opts, &progress, &step)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    let story = opts.story.then(|| opts.out.join("story"));
    EvalOutput {
        story,
        ..EvalOutput::new(r, started, opts.out)
    }
    .emit(json)
}

pub fn eval(mut cfg: Config, a: EvalArgs) -> Result<()> {
    apply_seed(&mut cfg, a.seed);
    let shard = super::parse_shard(&a.shard)?;
    let opts = EvalOptions {
        policy: a.policy,
        suite: Suite::parse(&a.suite, a.objects, a.shapes.into())?,
        trials: a.trials,
        workers: a.workers,
        shard,
        out: a.out,
        resume: a.resume,
        force: a.force,
        mesh_dir: a.mesh_dir,
        save_images: a.save_images,
        viewer: super::viewer(&a.rerun, "eval")?,
        story: a.story,
    };
    run_and_print(&cfg, opts, a.json, false)
}

pub fn merge(a: MergeArgs) -> Result<()> {
    let started = Instant::now();
    let r = eval::merge(&a.dirs, &a.out)?;
    EvalOutput::new(r, started, a.out).emit(a.json)
}

pub fn demo(cfg: Config, a: DemoArgs) -> Result<()> {
    let policy = match a.policy {
        Some(p) => p,
        None => format!(
            "model:{}",
            pushgrasp::assets::path("models/ours.ot")?.display()
        ),
    };
    let opts = EvalOptions {
        policy,
        suite: Suite::Random {
            shapes: a.shapes.into(),
            objects: a.objects,
        },
        trials: a.trials,
        workers: 1,
        shard: (1, 1),
        out: a.out,
        resume: false,
        // The demo's own directory: each demo replaces the last one's records.
        force: true,
        mesh_dir: ".".into(),
        save_images: None,
        viewer: super::viewer(&a.rerun, "demo")?,
        story: true,
    };
    run_and_print(&cfg, opts, a.json, true)
}
