//! One file per command: its arguments, its output and how it prints. Everything else lives
//! in the library. Compiled into two binaries: `pushgrasp` (no libtorch; it hands the
//! commands that run the Q-networks to the other, `handoff`) and `pushgrasp-nets`
//! (`crates/nets`, built with `cfg(nets)`: it runs them).

mod bench;
mod control;
mod decide;
mod eval;
mod grasps;
#[cfg(not(nets))]
mod handoff;
mod plant;
mod report;
mod robot;
mod scene;
mod train;

use anyhow::Result;
use clap::{Parser, Subcommand};
use serde::Serialize;
use std::io::IsTerminal;
use std::path::PathBuf;

use pushgrasp::config::Config;
use pushgrasp::sim::ShapeSet;

#[derive(Parser)]
#[command(name = "pushgrasp", version, about = "Learning to clear clutter with pushes and 6-DoF grasps on a simulated iiwa 14", long_about = None)]
pub struct Cli {
    /// TOML configuration (defaults apply to every field left out; unknown keys are errors).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    /// More logging on stderr (-v debug, -vv trace). RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build a tabletop scene (seeded random clutter or an arrangement file), settle it, report it.
    Scene(scene::SceneArgs),
    /// Render the scene through the configured cameras and write what the robot sees.
    Render(scene::RenderArgs),
    /// Evaluate a policy on a suite of seeded trials (completion, grasp success, action efficiency).
    Eval(eval::EvalArgs),
    /// Merge the records of eval shards into one result (identical to an unsharded run).
    Merge(eval::MergeArgs),
    /// The main job: the shipped trained model (or --policy) clears seeded 10-object scenes
    /// (two, of the test shapes, by default), a line per action, a picture of each trial
    /// action by action, then the paper's table.
    Demo(eval::DemoArgs),
    /// Generate 6-DoF grasp candidates (GPG-style) from a cloud or a scene.
    Grasps(grasps::GraspsArgs),
    /// Describe a robot (default: the project's iiwa 14 + Robotiq pinch) and check its reach.
    Robot(robot::RobotArgs),
    /// Run the fixed-rate control loop on the simulated plant: scripted pushes and grasps over
    /// seeded scenes, exactly T·hz ticks, with tick-cost percentiles.
    Control(control::ControlArgs),
    /// Train the paper's nets by online Q-learning in the simulator (checkpoints; --resume).
    Train(train::TrainArgs),
    /// The simulated cell as a process of its own: the iiwa in a seeded scene served over the
    /// FRI-like UDP link (free-running at real time, or --lockstep), until the controller's
    /// goodbye.
    Plant(plant::PlantArgs),
    /// Draw the training curves of one or several runs into one PNG.
    Plot(train::PlotArgs),
    /// The paper's tables and figures for every model in a directory and the baselines
    /// (Table I, Table II, Fig. 4, training curves), beside the paper's numbers.
    Report(report::ReportArgs),
    /// A policy's decision on RGB-D frames with their calibration from outside the simulator
    /// (cameras.json as `render` writes it): the chosen grasp or push in world coordinates.
    Decide(decide::DecideArgs),
    /// Measure a stage of the system.
    #[command(subcommand)]
    Bench(bench::BenchCommand),
}

/// Logs to stderr, coloured only on a terminal.
pub fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .init();
}

/// A binary's whole life: parse the arguments, log to stderr, run, and exit 1 with the error.
pub fn main() {
    // Before anything else runs on the other core.
    pushgrasp::blas::single_threaded();
    let args = Cli::parse();
    init_logging(args.verbose);
    if let Err(e) = run(args) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

/// Loads the configuration and runs the command.
pub fn run(cli: Cli) -> Result<()> {
    #[cfg(not(nets))]
    if cli.command.needs_nets() {
        return Err(handoff::exec());
    }
    let cfg = match &cli.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    match cli.command {
        Command::Scene(a) => scene::scene(cfg, a),
        Command::Render(a) => scene::render(cfg, a),
        Command::Robot(a) => robot::robot(cfg, a),
        Command::Grasps(a) => grasps::grasps(cfg, a),
        Command::Eval(a) => eval::eval(cfg, a),
        Command::Merge(a) => eval::merge(a),
        Command::Demo(a) => eval::demo(cfg, a),
        Command::Control(a) => control::control(cfg, a),
        #[cfg(nets)]
        Command::Train(a) => train::train(cli.config.is_some().then_some(cfg), a),
        #[cfg(not(nets))]
        Command::Train(_) => Err(handoff::exec()),
        Command::Plot(a) => train::plot(a),
        Command::Plant(a) => plant::plant(cfg, a),
        Command::Decide(a) => decide::decide(cfg, a),
        Command::Report(a) => report::report(cfg, a),
        Command::Bench(c) => bench::bench(cfg, c),
    }
}

/// A command's output: one JSON object with `--json`, lines for a person otherwise.
pub trait Report: Serialize {
    /// The human-readable form.
    fn print(&self);

    /// Prints as asked.
    fn emit(&self, json: bool) -> Result<()> {
        if json {
            println!("{}", serde_json::to_string(self)?);
        } else {
            self.print();
        }
        Ok(())
    }
}

/// The viewer log `--rerun FILE` asks for (an error naming the feature in a build without it).
fn viewer(
    path: &Option<std::path::PathBuf>,
    app: &str,
) -> Result<Option<pushgrasp::viewer::Viewer>> {
    Ok(match path {
        Some(p) => Some(pushgrasp::viewer::Viewer::create(p, app)?),
        None => None,
    })
}

/// Parses `--shard I/N` (1 <= I <= N).
fn parse_shard(s: &str) -> Result<(usize, usize)> {
    let shard = s.split_once('/').and_then(|(i, n)| {
        Some((
            i.trim().parse::<usize>().ok()?,
            n.trim().parse::<usize>().ok()?,
        ))
    });
    match shard {
        Some((i, n)) if n >= 1 && (1..=n).contains(&i) => Ok((i, n)),
        _ => anyhow::bail!("--shard must be I/N with 1 <= I <= N (e.g. 1/2), got '{s}'"),
    }
}

/// `--seed` overrides the config's master seed.
fn apply_seed(cfg: &mut Config, seed: Option<u64>) {
    if let Some(s) = seed {
        cfg.seed = s;
    }
}

/// Parses "X,Y,Z" (three finite numbers).
fn parse_xyz(s: &str) -> std::result::Result<[f64; 3], String> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>().map_err(|e| format!("'{p}': {e}")))
        .collect::<std::result::Result<_, _>>()?;
    match v.as_slice() {
        [x, y, z] if v.iter().all(|c| c.is_finite()) => Ok([*x, *y, *z]),
        _ => Err(format!("expected X,Y,Z (three finite numbers), got '{s}'")),
    }
}

/// A shape set on the command line.
#[derive(Clone, Copy, clap::ValueEnum)]
enum SetArg {
    /// The 5 training blocks.
    Train,
    /// The training blocks and 5 novel shapes.
    Test,
    /// 12 YCB objects.
    Ycb,
}

impl SetArg {
    fn name(self) -> &'static str {
        match self {
            SetArg::Train => "train",
            SetArg::Test => "test",
            SetArg::Ycb => "ycb",
        }
    }
}

impl From<SetArg> for ShapeSet {
    fn from(s: SetArg) -> Self {
        match s {
            SetArg::Train => ShapeSet::Train,
            SetArg::Test => ShapeSet::Test,
            SetArg::Ycb => ShapeSet::Ycb,
        }
    }
}

/// Aligned "label  value" lines.
fn rows(rows: &[(&str, String)]) {
    for (k, v) in rows {
        println!("  {k:<22} {v}");
    }
}

/// Progress of long work: an indicatif bar on a terminal; off one, a plain log line at each
/// tenth of the way once it has taken more than two seconds (no ANSI codes).
pub struct Work {
    bar: Option<indicatif::ProgressBar>,
    what: &'static str,
    tenth: std::cell::Cell<usize>,
    started: std::time::Instant,
}

impl Work {
    /// Work counted in `unit`s (e.g. "objects dropped").
    pub fn new(what: &'static str, unit: &str) -> Self {
        let bar = std::io::stderr().is_terminal().then(|| {
            let b = indicatif::ProgressBar::new(0);
            b.set_style(
                indicatif::ProgressStyle::with_template(&format!(
                    "{what} [{{bar:30}}] {{pos}}/{{len}} {unit} ({{elapsed}}, eta {{eta}})"
                ))
                .expect("a valid progress template")
                .progress_chars("=> "),
            );
            b
        });
        Self {
            bar,
            what,
            tenth: std::cell::Cell::new(0),
            started: std::time::Instant::now(),
        }
    }

    /// `done` of `total`.
    pub fn set(&self, done: usize, total: usize) {
        match &self.bar {
            Some(b) => {
                b.set_length(total as u64);
                b.set_position(done as u64);
            }
            None => {
                let t = (10 * done) / total.max(1);
                if t > self.tenth.get() && self.started.elapsed().as_secs_f64() > 2.0 {
                    self.tenth.set(t);
                    tracing::info!(done, total, "{}", self.what);
                }
            }
        }
    }
}

impl Drop for Work {
    fn drop(&mut self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
