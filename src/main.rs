//! The `pushgrasp` command line. Human-readable output by default; with `--json` the last
//! line of stdout is one JSON object. Logs go to stderr (`RUST_LOG` or `-v` to tune).

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

use pushgrasp::config::Config;
use pushgrasp::rng::Seeds;
use pushgrasp::sim::{scene, ShapeSet, World};

#[derive(Parser)]
#[command(name = "pushgrasp", version, about = "Learning to clear clutter with pushes and 6-DoF grasps on a simulated iiwa 14", long_about = None)]
struct Cli {
    /// TOML configuration (defaults apply to every field left out; unknown keys are errors).
    #[arg(long, global = true, value_name = "FILE")]
    config: Option<PathBuf>,
    /// More logging on stderr (-v debug, -vv trace). RUST_LOG overrides.
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Build a tabletop scene (seeded random clutter or an arrangement file), settle it, report it.
    Scene(SceneArgs),
    /// Measure a stage of the system.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Args)]
struct SceneArgs {
    /// Shape set for random clutter: train (5 blocks), test (10 shapes) or ycb (12 objects).
    #[arg(long, value_enum, conflicts_with = "case")]
    set: Option<SetArg>,
    /// Number of objects to drop.
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Arrangement file: the project's `.json` or VPG's `.txt` test-case format.
    #[arg(long, value_name = "FILE")]
    case: Option<PathBuf>,
    /// Directory that mesh names in an arrangement resolve against.
    #[arg(long, value_name = "DIR", default_value = ".")]
    mesh_dir: PathBuf,
    /// Write the settled scene in the project's format.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SetArg {
    Train,
    Test,
    Ycb,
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

#[derive(Subcommand)]
enum BenchCommand {
    /// Physics throughput: drop N objects as the scene generator does and time T simulated seconds.
    Sim(BenchSimArgs),
}

#[derive(Args)]
struct BenchSimArgs {
    /// Objects to drop (from the training set).
    #[arg(long, default_value_t = 30)]
    objects: usize,
    /// Physics rate, Hz (the step is 1/H s).
    #[arg(long, default_value_t = 1000.0)]
    hz: f64,
    /// Simulated seconds timed from the first drop.
    #[arg(long, default_value_t = 3.0)]
    seconds: f64,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Repetitions; the median is reported.
    #[arg(long, default_value_t = 3)]
    repeat: usize,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

fn main() {
    let cli = Cli::parse();
    init_logging(cli.verbose);
    if let Err(e) = run(cli) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}

fn init_logging(verbose: u8) {
    let default = match verbose {
        0 => "info",
        1 => "debug",
        _ => "trace",
    };
    let filter = tracing_subscriber::EnvFilter::try_from_default_env().unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt().with_env_filter(filter).with_writer(std::io::stderr).with_target(false).init();
}

fn run(cli: Cli) -> Result<()> {
    let cfg = match &cli.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    match cli.command {
        Command::Scene(a) => cmd_scene(cfg, a),
        Command::Bench(BenchCommand::Sim(a)) => cmd_bench_sim(cfg, a),
    }
}

fn print_json<T: Serialize>(value: &T) -> Result<()> {
    println!("{}", serde_json::to_string(value)?);
    Ok(())
}

#[derive(Serialize)]
struct SceneOutput {
    source: String,
    seed: u64,
    #[serde(flatten)]
    report: scene::SceneReport,
    wall_ms: f64,
    out: Option<PathBuf>,
}

fn cmd_scene(mut cfg: Config, a: SceneArgs) -> Result<()> {
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    let start = Instant::now();
    let mut world = World::new(&cfg.sim)?;
    let (source, report) = match (&a.case, a.set) {
        (Some(case), _) => {
            let arrangement = scene::load_arrangement(case, &a.mesh_dir, &cfg)?;
            tracing::info!(file = %case.display(), objects = arrangement.placements.len(), skipped = arrangement.skipped, "placing arrangement");
            (case.display().to_string(), scene::place_and_settle(&mut world, &arrangement, &cfg)?)
        }
        (None, Some(set)) => {
            tracing::info!(objects = a.objects, seed = cfg.seed, "dropping random clutter");
            let name = match set {
                SetArg::Train => "train",
                SetArg::Test => "test",
                SetArg::Ycb => "ycb",
            };
            (format!("random:{name}"), scene::random_clutter(&mut world, set.into(), a.objects, &Seeds::new(cfg.seed), &cfg)?)
        }
        (None, None) => bail!("give --set S (with --objects N --seed S) or --case FILE; see `pushgrasp scene --help`"),
    };
    if let Some(out) = &a.out {
        scene::write_scene(&world, out).with_context(|| format!("writing {}", out.display()))?;
    }
    let out = SceneOutput { source, seed: cfg.seed, report, wall_ms: start.elapsed().as_secs_f64() * 1e3, out: a.out.clone() };
    if a.json {
        return print_json(&out);
    }
    let r = &out.report;
    println!("scene {} (seed {})", out.source, out.seed);
    println!("  objects              {}", r.objects);
    println!("  in workspace         {}", r.objects_in_workspace);
    println!("  skipped (outside)    {}", r.skipped);
    println!("  fell off the table   {}", r.fallen);
    println!("  settled              {} after {} ticks", if r.settled { "yes" } else { "NO (tick cap)" }, r.settle_ticks);
    println!("  simulated            {:.3} s in {:.0} ms wall", r.sim_seconds, out.wall_ms);
    println!("  state hash           {}", r.state_hash);
    if let Some(p) = &out.out {
        println!("  written              {}", p.display());
    }
    Ok(())
}

#[derive(Serialize)]
struct BenchSimOutput {
    objects: usize,
    hz: f64,
    seconds: f64,
    steps: u64,
    repeat: usize,
    /// Median over repetitions.
    steps_per_s: f64,
    all_steps_per_s: Vec<f64>,
    objects_left: usize,
}

fn cmd_bench_sim(mut cfg: Config, a: BenchSimArgs) -> Result<()> {
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if !(a.hz.is_finite() && a.hz >= 10.0 && a.hz <= 100_000.0) {
        bail!("--hz must be in [10, 100000], got {}", a.hz);
    }
    if !(a.seconds.is_finite() && a.seconds > 0.0) || a.repeat == 0 {
        bail!("--seconds must be > 0 and --repeat >= 1");
    }
    cfg.sim.dt_s = 1.0 / a.hz;
    cfg.validate()?;
    let steps = (a.seconds * a.hz).round() as u64;
    let mut rates = Vec::with_capacity(a.repeat);
    let mut left = 0;
    for r in 0..a.repeat {
        let mut world = World::new(&cfg.sim)?;
        let drops = scene::plan_drops(ShapeSet::Train, a.objects, &Seeds::new(cfg.seed), &cfg)?;
        let interval = scene::drop_interval_ticks(&cfg, cfg.sim.dt_s).max(1);
        let mut stepping = std::time::Duration::ZERO;
        let mut next = drops.iter();
        for tick in 0..steps {
            if tick % interval == 0 {
                if let Some(d) = next.next() {
                    scene::add_drop(&mut world, d, &cfg)?;
                }
            }
            let t = Instant::now();
            world.step(1)?;
            stepping += t.elapsed();
        }
        world.remove_fallen()?;
        left = world.len();
        let rate = steps as f64 / stepping.as_secs_f64();
        tracing::info!(repeat = r, steps_per_s = rate.round(), "bench sim");
        rates.push(rate);
    }
    let mut sorted = rates.clone();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    let out = BenchSimOutput { objects: a.objects, hz: a.hz, seconds: a.seconds, steps, repeat: a.repeat, steps_per_s: median, all_steps_per_s: rates, objects_left: left };
    if a.json {
        return print_json(&out);
    }
    println!("bench sim: {} objects at {} Hz for {} s ({} steps)", out.objects, out.hz, out.seconds, out.steps);
    println!("  steps/s (median of {})  {:.0}", out.repeat, out.steps_per_s);
    Ok(())
}
