//! The `pushgrasp` command line. Human-readable output by default; with `--json` the last
//! line of stdout is one JSON object. Logs go to stderr (`RUST_LOG` or `-v` to tune).

use anyhow::{bail, Context, Result};
use clap::{Args, Parser, Subcommand};
use serde::Serialize;
use std::path::PathBuf;
use std::sync::Arc;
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
    /// Render the scene through the configured cameras and write what the robot sees.
    Render(RenderArgs),
    /// Evaluate a policy on a suite of seeded trials (completion, grasp success, action efficiency).
    Eval(EvalArgs),
    /// Merge the records of eval shards into one result (identical to an unsharded run).
    Merge(MergeArgs),
    /// The main job: the geometric policy on a short seeded suite, printed as the paper's table.
    Demo(DemoArgs),
    /// Generate 6-DoF grasp candidates (GPG-style) from a cloud or a scene.
    Grasps(GraspsArgs),
    /// Describe a robot (default: the project's iiwa 14 + Robotiq pinch) and check its reach.
    Robot(RobotArgs),
    /// Run the fixed-rate controller on the simulated plant: scripted pushes and grasps over
    /// seeded scenes, exactly T·hz ticks, with tick-cost percentiles.
    Control(ControlArgs),
    /// Measure a stage of the system.
    #[command(subcommand)]
    Bench(BenchCommand),
}

#[derive(Args)]
struct SceneArgs {
    #[command(flatten)]
    scene: SceneSource,
    /// Write the settled scene in the project's format.
    #[arg(long, value_name = "FILE")]
    out: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

/// Where a scene comes from: random clutter or an arrangement file.
#[derive(Args)]
struct SceneSource {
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
}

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

#[derive(Args)]
struct EvalArgs {
    /// Policy: geometric (best antipodal candidate, else a push) or random (seeded floor).
    #[arg(long, default_value = "geometric")]
    policy: String,
    /// Suite: random, fewer, adversarial, ycb, or cases:DIR.
    #[arg(long, default_value = "random")]
    suite: String,
    /// Objects per scene for random and ycb.
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// Shape set for random: train or test.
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
    /// Directory that mesh names in arrangement files resolve against.
    #[arg(long, value_name = "DIR", default_value = ".")]
    mesh_dir: PathBuf,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct MergeArgs {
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
struct DemoArgs {
    /// Output directory of the demo's records.
    #[arg(long, value_name = "DIR", default_value = "target/demo")]
    out: PathBuf,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum HandArg {
    /// The project's Robotiq 3-finger in pinch mode.
    Robotiq,
    /// GPG's default hand (for comparisons with GPG).
    Gpg,
}

#[derive(Args)]
struct GraspsArgs {
    /// A world-frame PCD (x y z, optionally normal_x/y/z); needs --viewpoint unless it has normals.
    #[arg(long, value_name = "FILE.pcd", conflicts_with_all = ["set", "case"])]
    cloud: Option<PathBuf>,
    /// Where the cloud was seen from (normals are flipped toward it), X,Y,Z.
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_xyz, allow_hyphen_values = true)]
    viewpoint: Option<[f64; 3]>,
    #[command(flatten)]
    scene: SceneSource,
    /// Sample points.
    #[arg(long, default_value_t = 1000)]
    samples: usize,
    /// Hand orientations about each sample's curvature axis.
    #[arg(long, default_value_t = 8)]
    orientations: usize,
    /// Hand geometry.
    #[arg(long, value_enum, default_value = "robotiq")]
    hand: HandArg,
    /// Threads for normals and the search (default: the config's `threads`).
    #[arg(long)]
    threads: Option<usize>,
    /// Filter by the arm's IK (default: on for scenes, off for --cloud).
    #[arg(long)]
    ik: Option<bool>,
    /// Repetitions; the median of each time is reported.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// Write an overlay PNG of the best candidates on the heightmap.
    #[arg(long, value_name = "FILE.png")]
    out: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct RobotArgs {
    /// URDF of a serial arm (optionally ending in a gripper with finger joints).
    #[arg(long, value_name = "FILE")]
    urdf: Option<PathBuf>,
    /// Base position X,Y,Z in metres (default: the config's `robot.base`).
    #[arg(long, value_name = "X,Y,Z", value_parser = parse_xyz, allow_hyphen_values = true)]
    base: Option<[f64; 3]>,
    /// Grid spacing of the reachability check, m (the check uses 0.01).
    #[arg(long, default_value_t = 0.01)]
    spacing: f64,
    /// Skip the reachability check.
    #[arg(long)]
    no_reach: bool,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct ControlArgs {
    /// Servo rate, Hz (the physics steps at the same rate).
    #[arg(long, default_value_t = 1000.0)]
    hz: f64,
    /// Run exactly seconds·hz ticks.
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    /// Objects per scene (test set).
    #[arg(long, default_value_t = 10)]
    objects: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Pace ticks to real time (sleep/spin to each deadline) and run decisions on a worker thread.
    #[arg(long)]
    realtime: bool,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct RenderArgs {
    #[command(flatten)]
    scene: SceneSource,
    /// Output directory for rgb.png, depth.png, heightmap_color.png, heightmap_depth.png,
    /// cloud.pcd (one set per camera, suffixed _1, _2, ... after the first).
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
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
    /// Physics throughput: drop N objects as the scene generator does (the arm holding its home
    /// pose) and time T simulated seconds.
    Sim(BenchSimArgs),
    /// Perception stages on a settled random scene: median wall time of each.
    Perception(BenchPerceptionArgs),
    /// Q-network latency: push map (all rotations), 200 grasp candidates, one train step.
    Nets(BenchNetsArgs),
}

#[derive(Args)]
struct BenchNetsArgs {
    /// Trunk to measure.
    #[arg(long, value_enum, default_value = "light")]
    trunk: pushgrasp::policy::trunk::TrunkKind,
    /// libtorch threads (default: the config's `threads`).
    #[arg(long)]
    threads: Option<usize>,
    /// Light-trunk base width (default: the config's `policy.light_width`).
    #[arg(long)]
    light_width: Option<i64>,
    /// Rotate inputs (the paper's) or trunk features (faster).
    #[arg(long, value_enum)]
    rotate: Option<pushgrasp::policy::push_net::RotateMode>,
    /// Grasp candidates scored per pass.
    #[arg(long, default_value_t = 200)]
    candidates: i64,
    /// Timed repetitions per measurement (after one warm-up); the median is reported.
    #[arg(long, default_value_t = 5)]
    repeat: usize,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
struct BenchPerceptionArgs {
    /// Objects in the scene (test set).
    #[arg(long, default_value_t = 30)]
    objects: usize,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Repetitions per stage; the median is reported.
    #[arg(long, default_value_t = 11)]
    repeat: usize,
    /// Threads for PCL's normal estimation (default: the config's `threads`).
    #[arg(long)]
    threads: Option<usize>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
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
    let filter = tracing_subscriber::EnvFilter::try_from_default_env()
        .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(default));
    tracing_subscriber::fmt()
        .with_env_filter(filter)
        .with_writer(std::io::stderr)
        .with_target(false)
        .init();
}

fn run(cli: Cli) -> Result<()> {
    let cfg = match &cli.config {
        Some(path) => Config::load(path)?,
        None => Config::default(),
    };
    match cli.command {
        Command::Scene(a) => cmd_scene(cfg, a),
        Command::Render(a) => cmd_render(cfg, a),
        Command::Robot(a) => cmd_robot(cfg, a),
        Command::Grasps(a) => cmd_grasps(cfg, a),
        Command::Eval(a) => cmd_eval(cfg, a),
        Command::Merge(a) => cmd_merge(a),
        Command::Demo(a) => cmd_demo(cfg, a),
        Command::Control(a) => cmd_control(cfg, a),
        Command::Bench(BenchCommand::Perception(a)) => cmd_bench_perception(cfg, a),
        Command::Bench(BenchCommand::Nets(a)) => cmd_bench_nets(cfg, a),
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

/// Builds the scene a command asked for; returns its description and report.
fn build_scene(
    cfg: &mut Config,
    a: &SceneSource,
    world: &mut World,
) -> Result<(String, scene::SceneReport)> {
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    match (&a.case, a.set) {
        (Some(case), _) => {
            let arrangement = scene::load_arrangement(case, &a.mesh_dir, cfg)?;
            tracing::info!(file = %case.display(), objects = arrangement.placements.len(), skipped = arrangement.skipped, "placing arrangement");
            Ok((
                case.display().to_string(),
                scene::place_and_settle(world, &arrangement, cfg)?,
            ))
        }
        (None, Some(set)) => {
            tracing::info!(
                objects = a.objects,
                seed = cfg.seed,
                "dropping random clutter"
            );
            let name = match set {
                SetArg::Train => "train",
                SetArg::Test => "test",
                SetArg::Ycb => "ycb",
            };
            Ok((
                format!("random:{name}"),
                scene::random_clutter(world, set.into(), a.objects, &Seeds::new(cfg.seed), cfg)?,
            ))
        }
        (None, None) => {
            bail!("give --set S (with --objects N --seed S) or --case FILE; see --help")
        }
    }
}

fn cmd_scene(mut cfg: Config, a: SceneArgs) -> Result<()> {
    let start = Instant::now();
    let mut world = World::new(&cfg.sim)?;
    let (source, report) = build_scene(&mut cfg, &a.scene, &mut world)?;
    if let Some(out) = &a.out {
        scene::write_scene(&world, out).with_context(|| format!("writing {}", out.display()))?;
    }
    let out = SceneOutput {
        source,
        seed: cfg.seed,
        report,
        wall_ms: start.elapsed().as_secs_f64() * 1e3,
        out: a.out.clone(),
    };
    if a.json {
        return print_json(&out);
    }
    let r = &out.report;
    println!("scene {} (seed {})", out.source, out.seed);
    println!("  objects              {}", r.objects);
    println!("  in workspace         {}", r.objects_in_workspace);
    println!("  skipped (outside)    {}", r.skipped);
    println!("  fell off the table   {}", r.fallen);
    println!(
        "  settled              {} after {} ticks",
        if r.settled { "yes" } else { "NO (tick cap)" },
        r.settle_ticks
    );
    println!(
        "  simulated            {:.3} s in {:.0} ms wall",
        r.sim_seconds, out.wall_ms
    );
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
    let (model, _) = pushgrasp::plant::robot_setup(&cfg)?;
    for r in 0..a.repeat {
        // The robot holds its home pose, as during a scene reset.
        let mut plant =
            pushgrasp::plant::SimPlant::new(World::new(&cfg.sim)?, &model, &cfg, &cfg.robot.home)?;
        {
            use pushgrasp::control::Robot;
            let n = cfg.robot.home.len();
            let hold = pushgrasp::control::Command {
                q: cfg.robot.home.clone(),
                qd: vec![0.0; n],
                finger_target: 0.0775,
                finger_force: 20.0,
            };
            plant.write(&hold)?;
        }
        let world = &mut plant.world;
        let drops = scene::plan_drops(ShapeSet::Train, a.objects, &Seeds::new(cfg.seed), &cfg)?;
        let interval = scene::drop_interval_ticks(&cfg, cfg.sim.dt_s).max(1);
        let mut stepping = std::time::Duration::ZERO;
        let mut next = drops.iter();
        for tick in 0..steps {
            if tick % interval == 0 {
                if let Some(d) = next.next() {
                    scene::add_drop(world, d, &cfg)?;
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
    let out = BenchSimOutput {
        objects: a.objects,
        hz: a.hz,
        seconds: a.seconds,
        steps,
        repeat: a.repeat,
        steps_per_s: median,
        all_steps_per_s: rates,
        objects_left: left,
    };
    if a.json {
        return print_json(&out);
    }
    println!(
        "bench sim: {} objects at {} Hz for {} s ({} steps)",
        out.objects, out.hz, out.seconds, out.steps
    );
    println!(
        "  steps/s (median of {})  {:.0}",
        out.repeat, out.steps_per_s
    );
    Ok(())
}

#[derive(Serialize)]
struct RenderOutput {
    source: String,
    seed: u64,
    cameras: usize,
    /// Valid points of the workspace cloud (all cameras, table removed).
    points: usize,
    render_ms: f64,
    cloud_ms: f64,
    normals_ms: f64,
    heightmap_ms: f64,
    heightmap_empty_pixels: usize,
    out: PathBuf,
    files: Vec<String>,
}

fn cmd_render(mut cfg: Config, a: RenderArgs) -> Result<()> {
    use pushgrasp::perception::{self, images};
    let mut world = World::new(&cfg.sim)?;
    let (source, _) = build_scene(&mut cfg, &a.scene, &mut world)?;
    // The arm is in the world, parked out of view, as when the robot observes.
    let (model, _) = pushgrasp::plant::robot_setup(&cfg)?;
    let world = pushgrasp::plant::SimPlant::new(world, &model, &cfg, &cfg.robot.home)?.world;
    let cams = perception::cameras(&cfg.perception)?;
    let obs = perception::observe(
        &world,
        &cams,
        &cfg,
        &Seeds::new(cfg.seed).child("observation", 0),
    )?;
    let t = Instant::now();
    let view = cams[0].eye().map(|v| v as f32);
    let grasp_cloud = obs.cloud.voxel_filter(cfg.perception.voxel_m as f32)?;
    let normals = grasp_cloud.normals(cfg.perception.normal_radius_m as f32, view, cfg.threads)?;
    let normals_ms = t.elapsed().as_secs_f64() * 1e3;
    tracing::debug!(
        points = grasp_cloud.len(),
        normals = normals.normals.len(),
        "grasp cloud"
    );
    std::fs::create_dir_all(&a.out).with_context(|| format!("creating {}", a.out.display()))?;
    let mut files = Vec::new();
    for (i, (img, cloud)) in obs.images.iter().zip(&obs.camera_clouds).enumerate() {
        let sfx = if i == 0 {
            String::new()
        } else {
            format!("_{i}")
        };
        for (name, result) in [
            (
                format!("rgb{sfx}.png"),
                images::write_rgb(img, &a.out.join(format!("rgb{sfx}.png"))),
            ),
            (
                format!("depth{sfx}.png"),
                images::write_depth(img, &a.out.join(format!("depth{sfx}.png"))),
            ),
            (
                format!("cloud{sfx}.pcd"),
                cloud
                    .crop(&cfg.workspace)
                    .write_pcd(&a.out.join(format!("cloud{sfx}.pcd"))),
            ),
        ] {
            result?;
            files.push(name);
        }
    }
    images::write_heightmap_color(&obs.heightmap, &a.out.join("heightmap_color.png"))?;
    images::write_heightmap_depth(&obs.heightmap, &a.out.join("heightmap_depth.png"))?;
    files.extend([
        "heightmap_color.png".to_string(),
        "heightmap_depth.png".to_string(),
    ]);
    let out = RenderOutput {
        source,
        seed: cfg.seed,
        cameras: cams.len(),
        points: obs.cloud.len(),
        render_ms: obs.timings.render_ms,
        cloud_ms: obs.timings.cloud_ms,
        normals_ms,
        heightmap_ms: obs.timings.heightmap_ms,
        heightmap_empty_pixels: obs.heightmap.empty_pixels(),
        out: a.out.clone(),
        files,
    };
    if a.json {
        return print_json(&out);
    }
    println!(
        "render {} (seed {}), {} camera(s)",
        out.source, out.seed, out.cameras
    );
    println!("  workspace points   {}", out.points);
    println!("  render             {:.1} ms", out.render_ms);
    println!("  cloud              {:.1} ms", out.cloud_ms);
    println!("  voxel + normals    {:.1} ms", out.normals_ms);
    println!(
        "  heightmap          {:.1} ms ({} empty pixels)",
        out.heightmap_ms, out.heightmap_empty_pixels
    );
    println!(
        "  wrote              {} in {}",
        out.files.join(", "),
        out.out.display()
    );
    Ok(())
}

fn median_ms(repeat: usize, mut f: impl FnMut() -> Result<()>) -> Result<f64> {
    let mut v = Vec::with_capacity(repeat);
    for _ in 0..repeat {
        let t = Instant::now();
        f()?;
        v.push(t.elapsed().as_secs_f64() * 1e3);
    }
    v.sort_by(f64::total_cmp);
    Ok(v[v.len() / 2])
}

#[derive(Serialize)]
struct BenchPerceptionOutput {
    objects: usize,
    repeat: usize,
    threads: usize,
    width: usize,
    height: usize,
    triangles: usize,
    points: usize,
    voxel_points: usize,
    render_ms: f64,
    render_raycast_ms: f64,
    cloud_ms: f64,
    voxel_ms: f64,
    outliers_ms: f64,
    normals_radius_ms: f64,
    normals_integral_ms: f64,
    heightmap_ms: f64,
    difference_ms: f64,
}

fn cmd_bench_perception(mut cfg: Config, a: BenchPerceptionArgs) -> Result<()> {
    use pushgrasp::perception::{
        self, change::ChangeTest, cloud::Cloud, heightmap::Heightmap, raster,
    };
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if a.repeat == 0 {
        bail!("--repeat must be >= 1");
    }
    let threads = a.threads.unwrap_or(cfg.threads);
    let mut world = World::new(&cfg.sim)?;
    scene::random_clutter(
        &mut world,
        ShapeSet::Test,
        a.objects,
        &Seeds::new(cfg.seed),
        &cfg,
    )?;
    let cams = perception::cameras(&cfg.perception)?;
    let cam = cams[0];
    let items = raster::world_items(&world)?;
    let triangles = items.iter().map(|i| i.mesh.triangles.len()).sum();
    let mut img = raster::render(&cam, &items);
    let render_ms = median_ms(a.repeat, || {
        img = raster::render(&cam, &raster::world_items(&world)?);
        Ok(())
    })?;
    let raycast_repeat = a.repeat.min(3);
    let render_raycast_ms = median_ms(raycast_repeat, || {
        perception::raster::raycast_depth(&world, &cam)?;
        Ok(())
    })?;
    let mut organised = Cloud::default();
    let mut cloud = Cloud::default();
    let cloud_ms = median_ms(a.repeat, || {
        organised = Cloud::from_rgbd(&cam, &img);
        cloud = organised
            .crop(&cfg.workspace)
            .remove_table(cfg.perception.table_clearance_m as f32);
        Ok(())
    })?;
    let mut voxel = Cloud::default();
    let voxel_ms = median_ms(a.repeat, || {
        voxel = cloud.voxel_filter(cfg.perception.voxel_m as f32)?;
        Ok(())
    })?;
    let outliers_ms = median_ms(a.repeat, || {
        cloud
            .remove_outliers(20, 1.0)
            .map(|_| ())
            .map_err(Into::into)
    })?;
    let view = cam.eye().map(|v| v as f32);
    let normals_radius_ms = median_ms(a.repeat, || {
        voxel
            .normals(cfg.perception.normal_radius_m as f32, view, threads)
            .map(|_| ())
            .map_err(Into::into)
    })?;
    let normals_integral_ms = median_ms(a.repeat, || {
        organised
            .integral_normals(view, 0.02, 10.0)
            .map(|_| ())
            .map_err(Into::into)
    })?;
    let mut hm = Heightmap::from_clouds(
        &[&organised],
        &cfg.workspace,
        cfg.perception.heightmap_resolution_m,
    )?;
    let heightmap_ms = median_ms(a.repeat, || {
        hm = Heightmap::from_clouds(
            &[&organised],
            &cfg.workspace,
            cfg.perception.heightmap_resolution_m,
        )?;
        Ok(())
    })?;
    let before = hm.filled(0.0);
    let after: Vec<f32> = before.iter().map(|h| h + 0.02).collect();
    let test = ChangeTest::default();
    let difference_ms = median_ms(a.repeat, || {
        test.compare(&before, &after, hm.rows, hm.cols)
            .map(|_| ())
            .map_err(Into::into)
    })?;
    let out = BenchPerceptionOutput {
        objects: a.objects,
        repeat: a.repeat,
        threads,
        width: cam.intrinsics.width,
        height: cam.intrinsics.height,
        triangles,
        points: cloud.len(),
        voxel_points: voxel.len(),
        render_ms,
        render_raycast_ms,
        cloud_ms,
        voxel_ms,
        outliers_ms,
        normals_radius_ms,
        normals_integral_ms,
        heightmap_ms,
        difference_ms,
    };
    if a.json {
        return print_json(&out);
    }
    println!(
        "bench perception: {} objects, {}x{} px, {} triangles, median of {}",
        out.objects, out.width, out.height, out.triangles, out.repeat
    );
    for (name, v) in [
        ("render (rasteriser)", out.render_ms),
        ("render (Bullet rays)", out.render_raycast_ms),
        ("cloud + crop + table", out.cloud_ms),
        ("voxel grid (PCL)", out.voxel_ms),
        ("outliers (PCL, k=20)", out.outliers_ms),
        ("normals radius (PCL)", out.normals_radius_ms),
        ("normals integral (PCL)", out.normals_integral_ms),
        ("heightmap", out.heightmap_ms),
        ("difference (OpenCV)", out.difference_ms),
    ] {
        println!("  {name:<24} {v:>9.2} ms");
    }
    println!("  points {} -> voxel {}", out.points, out.voxel_points);
    Ok(())
}

#[derive(Serialize)]
struct BenchNetsOutput {
    trunk: String,
    light_width: i64,
    rotate: String,
    rotations: i64,
    threads: usize,
    candidates: i64,
    repeat: usize,
    push_forward_ms: f64,
    grasp_forward_ms: f64,
    train_step_ms: f64,
    push_params: i64,
    grasp_params: i64,
    total_params: i64,
}

fn cmd_bench_nets(cfg: Config, a: BenchNetsArgs) -> Result<()> {
    use pushgrasp::policy::{
        self, grasp_net, push_net, store::NetsKind, Architecture, NetSpec, Nets,
    };
    use tch::nn::OptimizerConfig;
    use tch::{Device, Kind, Tensor};
    if a.repeat == 0 || a.candidates < 1 {
        bail!("--repeat and --candidates must be >= 1");
    }
    let threads = a.threads.unwrap_or(cfg.threads);
    policy::torch::init(threads, Seeds::new(cfg.seed).u64_for("bench_nets"))?;
    let spec = NetSpec {
        architecture: Architecture::Paper,
        trunk: a.trunk,
        light_width: a.light_width.unwrap_or(cfg.policy.light_width),
        rotations: cfg.policy.rotations,
        rotate: a.rotate.unwrap_or(cfg.policy.rotate),
    };
    let nets = Nets::new(spec, 0)?;
    let (push, grasp) = match &nets.nets {
        NetsKind::Paper { push, grasp } => (push, grasp),
        NetsKind::Vpg(_) => unreachable!("paper architecture requested"),
    };
    let side = 224;
    let color = Tensor::randn(&[1, 3, side, side], (Kind::Float, Device::Cpu));
    let depth = Tensor::randn(&[1, 3, side, side], (Kind::Float, Device::Cpu));
    let feats = Tensor::randn(
        &[a.candidates, grasp_net::GRASP_FEATURES],
        (Kind::Float, Device::Cpu),
    );
    let pixels = Tensor::randint(side, &[a.candidates, 2], (Kind::Int64, Device::Cpu));
    let timed = |f: &mut dyn FnMut() -> Result<()>| -> Result<f64> {
        f()?; // warm-up
        median_ms(a.repeat, || f())
    };
    tracing::info!(trunk = a.trunk.name(), threads, "timing push forward");
    let push_forward_ms = timed(&mut || {
        tch::no_grad(|| push.forward_t(&color, &depth, false))
            .map(|_| ())
            .map_err(Into::into)
    })?;
    let grasp_forward_ms = timed(&mut || {
        tch::no_grad(|| -> pushgrasp::Result<()> {
            let fmap = grasp.feature_map(&color, false)?;
            let _scores = grasp.scores(&fmap, &feats, &pixels)?;
            Ok(())
        })
        .map_err(Into::into)
    })?;
    let mut opt = tch::nn::Sgd {
        momentum: 0.9,
        wd: 2e-5,
        ..Default::default()
    }
    .build(&nets.vs, 1e-4)?;
    tracing::info!("timing train step");
    let train_step_ms = timed(&mut || {
        let q = push.forward_t(&color, &depth, true)?;
        let pl = push_net::push_loss(&q, 3, 100, 100, 0.5)?;
        let fmap = grasp.feature_map(&color, true)?;
        let logits = grasp.logits(&fmap, &feats, &pixels)?;
        let gl = grasp_net::grasp_loss(&logits, 0, true)?;
        opt.backward_step(&(pl + gl));
        Ok(())
    })?;
    let out = BenchNetsOutput {
        trunk: a.trunk.name().into(),
        light_width: spec.light_width,
        rotate: format!("{:?}", spec.rotate).to_lowercase(),
        rotations: spec.rotations,
        threads,
        candidates: a.candidates,
        repeat: a.repeat,
        push_forward_ms,
        grasp_forward_ms,
        train_step_ms,
        push_params: nets.parameters_under("push."),
        grasp_params: nets.parameters_under("grasp."),
        total_params: nets.parameters(),
    };
    if a.json {
        return print_json(&out);
    }
    println!(
        "bench nets: trunk {} (width {}), rotate {}, {} rotations, {} threads, median of {}",
        out.trunk, out.light_width, out.rotate, out.rotations, out.threads, out.repeat
    );
    println!(
        "  push forward (all rotations)   {:>9.1} ms",
        out.push_forward_ms
    );
    println!(
        "  grasp forward ({} candidates) {:>9.1} ms",
        out.candidates, out.grasp_forward_ms
    );
    println!(
        "  train step (push + grasp)      {:>9.1} ms",
        out.train_step_ms
    );
    println!(
        "  parameters: push {}, grasp {}, total {}",
        out.push_params, out.grasp_params, out.total_params
    );
    Ok(())
}

#[derive(Serialize)]
struct JointOut {
    name: String,
    kind: pushgrasp::robot::model::JointKind,
    lower: f64,
    upper: f64,
    velocity: f64,
    effort: f64,
}

#[derive(Serialize)]
struct RobotOutput {
    name: String,
    urdf: PathBuf,
    dof: usize,
    gripper_dof: usize,
    tool_link: String,
    base: [f64; 3],
    joints: Vec<JointOut>,
    fingers: Vec<JointOut>,
    reach_topdown: Option<f64>,
    reach_side: Option<f64>,
    reach_points: Option<(usize, usize)>,
    reach_spacing_m: f64,
    reach_ms: f64,
}

fn cmd_robot(mut cfg: Config, a: RobotArgs) -> Result<()> {
    use pushgrasp::robot::{reach, IkOptions};
    if let Some(u) = &a.urdf {
        cfg.robot.urdf = Some(u.clone());
    }
    if let Some(b) = a.base {
        cfg.robot.base = b;
    }
    if !(a.spacing.is_finite() && a.spacing >= 0.002) {
        bail!("--spacing must be >= 0.002 m");
    }
    let model = Arc::new(match &cfg.robot.urdf {
        Some(p) => pushgrasp::robot::RobotModel::load(p)?,
        None => pushgrasp::robot::RobotModel::default_robot()?,
    });
    let joint = |j: usize| {
        let jt = &model.joints[j];
        JointOut {
            name: jt.name.clone(),
            kind: jt.kind,
            lower: jt.lower,
            upper: jt.upper,
            velocity: jt.velocity,
            effort: jt.effort,
        }
    };
    let rest = if cfg.robot.rest.len() == model.dof() {
        cfg.robot.rest.clone()
    } else {
        vec![0.0; model.dof()]
    };
    let kin =
        pushgrasp::robot::Kinematics::new(model.clone(), pushgrasp::plant::base_pose(&cfg), rest)?;
    let t = Instant::now();
    let r = (!a.no_reach).then(|| {
        tracing::info!(spacing = a.spacing, "checking reachability");
        reach::reachability(&kin, &cfg.workspace, a.spacing, &IkOptions::default())
    });
    let out = RobotOutput {
        name: model.name.clone(),
        urdf: model.source.clone(),
        dof: model.dof(),
        gripper_dof: model.fingers.len(),
        tool_link: model.links[model.tool_link].name.clone(),
        base: cfg.robot.base,
        joints: model.arm.iter().map(|&j| joint(j)).collect(),
        fingers: model.fingers.iter().map(|&j| joint(j)).collect(),
        reach_topdown: r.as_ref().map(|r| r.topdown),
        reach_side: r.as_ref().map(|r| r.side),
        reach_points: r.as_ref().map(|r| r.points),
        reach_spacing_m: a.spacing,
        reach_ms: t.elapsed().as_secs_f64() * 1e3,
    };
    if a.json {
        return print_json(&out);
    }
    println!(
        "robot {} ({}): {} arm joints, {} gripper joints, tool frame '{}'",
        out.name,
        out.urdf.display(),
        out.dof,
        out.gripper_dof,
        out.tool_link
    );
    for j in out.joints.iter().chain(&out.fingers) {
        println!(
            "  {:<14} {:<9} [{:>8.3}, {:>8.3}]  speed {:.3}  effort {:.0}",
            j.name,
            format!("{:?}", j.kind).to_lowercase(),
            j.lower,
            j.upper,
            j.velocity,
            j.effort
        );
    }
    if let (Some(t), Some(s)) = (out.reach_topdown, out.reach_side) {
        println!("  reach (grid {:.3} m, heights 0.02/0.05): top-down {:.1} % of the workspace, side {:.1} % of its inner 80 %", a.spacing, t * 100.0, s * 100.0);
    }
    Ok(())
}

fn percentile(sorted: &[f64], p: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    let i = ((sorted.len() as f64 - 1.0) * p).round() as usize;
    sorted[i.min(sorted.len() - 1)]
}

#[derive(Serialize, Default)]
struct PrimitiveStats {
    pushes: usize,
    grasps: usize,
    grasp_successes: usize,
    unreachable: usize,
    table_collisions: usize,
    guard_stops: usize,
    interrupted: usize,
    push_ticks_mean: f64,
    grasp_ticks_mean: f64,
    push_wall_ms_mean: f64,
    grasp_wall_ms_mean: f64,
}

#[derive(Serialize)]
struct ControlOutput {
    hz: f64,
    seconds: f64,
    realtime: bool,
    ticks: u64,
    deadline_misses: u64,
    tick_us_p50: f64,
    tick_us_p99: f64,
    tick_us_p999: f64,
    tick_us_max: f64,
    servo_us_p50: f64,
    servo_us_p99: f64,
    servo_us_max: f64,
    jitter_us_p99: Option<f64>,
    decisions: u64,
    late_decisions: u64,
    scenes: u64,
    binned: usize,
    trajectory_hash: String,
    primitives: PrimitiveStats,
    outcomes: Vec<pushgrasp::control::Outcome>,
}

fn cmd_control(mut cfg: Config, a: ControlArgs) -> Result<()> {
    use pushgrasp::control::{primitives, Controller, OutcomeKind};
    use pushgrasp::perception::{self, heightmap::Heightmap, raster};
    use pushgrasp::scripted::{self, Action};
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    if !(a.hz.is_finite() && (10.0..=10_000.0).contains(&a.hz))
        || !(a.seconds.is_finite() && a.seconds > 0.0)
    {
        bail!("--hz must be in [10, 10000] and --seconds > 0");
    }
    cfg.sim.dt_s = 1.0 / a.hz;
    cfg.validate()?;
    let total = (a.seconds * a.hz).round() as u64;
    let seeds = Seeds::new(cfg.seed);
    let (model, kin) = pushgrasp::plant::robot_setup(&cfg)?;
    let world = World::new(&cfg.sim)?;
    let plant = pushgrasp::plant::SimPlant::new(world, &model, &cfg, &cfg.robot.home)?;
    let home = cfg.robot.home.clone();
    let mut ctl = Controller::new(plant, kin, &cfg, &home);
    ctl.stop_at = Some(total);
    ctl.enable_timing();
    if a.realtime {
        ctl.enable_realtime();
    }
    let cams = perception::cameras(&cfg.perception)?;
    let cam = cams[0];
    let tip = 0.015;
    let mut outcomes = Vec::new();
    let mut walls: Vec<(pushgrasp::control::primitives::PrimitiveKind, f64)> = Vec::new();
    let (mut decisions, mut late, mut scenes) = (0u64, 0u64, 0u64);
    let progress = (!a.json && !a.realtime)
        .then(|| total / 10)
        .filter(|s| *s > 0);
    while !ctl.out_of_ticks() {
        if ctl.robot.world.is_empty() {
            // A fresh seeded scene, dropped with the arm parked.
            let scene_seeds = seeds.child("control_scene", scenes);
            let drops = scene::plan_drops(ShapeSet::Test, a.objects, &scene_seeds, &cfg)?;
            for d in &drops {
                scene::add_drop(&mut ctl.robot.world, d, &cfg)?;
                ctl.hold((cfg.scene.drop_interval_s * a.hz) as u64)?;
                if ctl.out_of_ticks() {
                    break;
                }
            }
            scenes += 1;
            continue;
        }
        // Decision task: requested now (T), applied at T + L.
        let requested = ctl.tick;
        let items = raster::world_items(&ctl.robot.world)?;
        let decide = |items: Vec<raster::Item>| -> pushgrasp::Result<Option<Action>> {
            let img = raster::render(&cam, &items);
            let cloud = perception::cloud::Cloud::from_rgbd(&cam, &img);
            let hm = Heightmap::from_clouds(
                &[&cloud],
                &cfg.workspace,
                cfg.perception.heightmap_resolution_m,
            )?;
            Ok(scripted::decide(&hm, decisions))
        };
        let action = if a.realtime {
            std::thread::scope(|s| -> Result<Option<Action>> {
                let worker = s.spawn(move || decide(items));
                while !worker.is_finished() || ctl.tick < requested + cfg.control.latency_ticks {
                    if ctl.out_of_ticks() {
                        break;
                    }
                    if worker.is_finished() && ctl.tick >= requested + cfg.control.latency_ticks {
                        break;
                    }
                    ctl.hold(1)?;
                }
                if ctl.tick > requested + cfg.control.latency_ticks {
                    late += 1;
                }
                worker
                    .join()
                    .map_err(|_| anyhow::anyhow!("decision thread panicked"))?
                    .map_err(Into::into)
            })?
        } else {
            let action = decide(items)?;
            ctl.hold(cfg.control.latency_ticks)?;
            action
        };
        decisions += 1;
        if ctl.out_of_ticks() {
            break;
        }
        let Some(action) = action else {
            // Nothing left in view (objects outside the workspace): start a new scene.
            let ids: Vec<_> = ctl.robot.world.objects().map(|(id, _)| id).collect();
            for id in ids {
                ctl.robot.world.remove(id, "scene reset")?;
            }
            continue;
        };
        let program = match action {
            Action::Push {
                x,
                y,
                theta,
                surface,
            } => primitives::push(
                x,
                y,
                theta,
                surface,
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
        let out = ctl.run(&program)?;
        walls.push((out.primitive, t.elapsed().as_secs_f64() * 1e3));
        outcomes.push(out);
        if let Some(step) = progress {
            if ctl.tick / step != (ctl.tick - outcomes.last().map_or(0, |o| o.ticks)) / step {
                tracing::info!(
                    tick = ctl.tick,
                    total,
                    primitives = outcomes.len(),
                    "control run"
                );
            }
        }
    }
    let times = ctl.times.take().unwrap_or_default();
    let mut tick_us = times.tick_us.clone();
    tick_us.sort_by(f64::total_cmp);
    let mut servo = times.servo_us.clone();
    servo.sort_by(f64::total_cmp);
    let mut jitter = times.jitter_us.clone();
    jitter.sort_by(f64::total_cmp);
    let mut stats = PrimitiveStats::default();
    let (mut pt, mut gt, mut pw, mut gw) = (0u64, 0u64, 0.0, 0.0);
    for (o, (_, w)) in outcomes.iter().zip(&walls) {
        match o.primitive {
            primitives::PrimitiveKind::Push => {
                stats.pushes += 1;
                pt += o.ticks;
                pw += w;
            }
            primitives::PrimitiveKind::Grasp => {
                stats.grasps += 1;
                gt += o.ticks;
                gw += w;
                if o.grasped == Some(true) {
                    stats.grasp_successes += 1;
                }
            }
        }
        match o.kind {
            OutcomeKind::Unreachable => stats.unreachable += 1,
            OutcomeKind::TableCollision => stats.table_collisions += 1,
            OutcomeKind::GuardStop => stats.guard_stops += 1,
            OutcomeKind::Interrupted => stats.interrupted += 1,
            OutcomeKind::Executed => {}
        }
    }
    let mean = |sum: f64, n: usize| if n > 0 { sum / n as f64 } else { 0.0 };
    stats.push_ticks_mean = mean(pt as f64, stats.pushes);
    stats.grasp_ticks_mean = mean(gt as f64, stats.grasps);
    stats.push_wall_ms_mean = mean(pw, stats.pushes);
    stats.grasp_wall_ms_mean = mean(gw, stats.grasps);
    let out = ControlOutput {
        hz: a.hz,
        seconds: a.seconds,
        realtime: a.realtime,
        ticks: ctl.tick,
        deadline_misses: times.deadline_misses,
        tick_us_p50: percentile(&tick_us, 0.5),
        tick_us_p99: percentile(&tick_us, 0.99),
        tick_us_p999: percentile(&tick_us, 0.999),
        tick_us_max: tick_us.last().copied().unwrap_or(0.0),
        servo_us_p50: percentile(&servo, 0.5),
        servo_us_p99: percentile(&servo, 0.99),
        servo_us_max: servo.last().copied().unwrap_or(0.0),
        jitter_us_p99: a.realtime.then(|| percentile(&jitter, 0.99)),
        decisions,
        late_decisions: late,
        scenes,
        binned: ctl.robot.binned.len(),
        trajectory_hash: format!("{:016x}", ctl.trajectory_hash),
        primitives: stats,
        outcomes,
    };
    if a.json {
        return print_json(&out);
    }
    println!(
        "control: {} ticks at {} Hz{} ({} scenes, {} decisions)",
        out.ticks,
        out.hz,
        if out.realtime { ", real time" } else { "" },
        out.scenes,
        out.decisions
    );
    println!(
        "  tick   p50 {:.1} µs  p99 {:.1} µs  p99.9 {:.1} µs  max {:.1} µs",
        out.tick_us_p50, out.tick_us_p99, out.tick_us_p999, out.tick_us_max
    );
    println!(
        "  servo  p50 {:.2} µs  p99 {:.2} µs  max {:.2} µs",
        out.servo_us_p50, out.servo_us_p99, out.servo_us_max
    );
    println!(
        "  deadline misses {}{}",
        out.deadline_misses,
        out.jitter_us_p99
            .map(|j| format!(
                ", jitter p99 {j:.1} µs, late decisions {}",
                out.late_decisions
            ))
            .unwrap_or_default()
    );
    let p = &out.primitives;
    println!("  pushes {} ({:.0} ticks, {:.0} ms wall each), grasps {} ({} held; {:.0} ticks, {:.0} ms wall each), binned {}", p.pushes, p.push_ticks_mean, p.push_wall_ms_mean, p.grasps, p.grasp_successes, p.grasp_ticks_mean, p.grasp_wall_ms_mean, out.binned);
    println!(
        "  unreachable {}, table collisions {}, guard stops {}",
        p.unreachable, p.table_collisions, p.guard_stops
    );
    println!("  trajectory hash {}", out.trajectory_hash);
    Ok(())
}

#[derive(Serialize)]
struct GraspsOutput {
    source: String,
    hand: String,
    samples: usize,
    orientations: usize,
    threads: usize,
    repeat: usize,
    points: usize,
    points_voxel: usize,
    candidates: usize,
    antipodal: usize,
    after_filters: usize,
    removed_workspace: usize,
    removed_approach: usize,
    removed_reach: usize,
    normals_ms: f64,
    search_ms: f64,
    filter_ms: f64,
    total_ms: f64,
    best: Vec<pushgrasp::grasp::GraspCandidate>,
    out: Option<PathBuf>,
}

fn cmd_grasps(mut cfg: Config, a: GraspsArgs) -> Result<()> {
    use pushgrasp::grasp::{self, GraspSearch, HandGeometry};
    use pushgrasp::perception::{self, cloud::Cloud, heightmap::Heightmap};
    if a.repeat == 0 || a.orientations == 0 {
        bail!("--repeat and --orientations must be >= 1");
    }
    let threads = a.threads.unwrap_or(cfg.threads).max(1);
    let search = GraspSearch {
        hand: match a.hand {
            HandArg::Robotiq => HandGeometry::robotiq_pinch(),
            HandArg::Gpg => HandGeometry::gpg(),
        },
        samples: a.samples,
        orientations: a.orientations,
        threads,
        ..GraspSearch::default()
    };
    let (source, views, normals, heightmap, use_ik) = match &a.cloud {
        Some(path) => {
            let (cloud, normals) = Cloud::read_pcd_with_normals(path)?;
            if normals.is_none() && a.viewpoint.is_none() {
                bail!(
                    "{}: the cloud has no normals; give --viewpoint X,Y,Z to estimate them",
                    path.display()
                );
            }
            let vp = a.viewpoint.unwrap_or([0.0; 3]).map(|v| v as f32);
            let hm = Heightmap::from_clouds(
                &[&cloud],
                &cfg.workspace,
                cfg.perception.heightmap_resolution_m,
            )?;
            (
                path.display().to_string(),
                vec![(cloud, vp)],
                normals,
                hm,
                a.ik.unwrap_or(false),
            )
        }
        None => {
            let mut world = World::new(&cfg.sim)?;
            let (source, _) = build_scene(&mut cfg, &a.scene, &mut world)?;
            let (model, _) = pushgrasp::plant::robot_setup(&cfg)?;
            let world =
                pushgrasp::plant::SimPlant::new(world, &model, &cfg, &cfg.robot.home)?.world;
            let cams = perception::cameras(&cfg.perception)?;
            let obs = perception::observe(
                &world,
                &cams,
                &cfg,
                &Seeds::new(cfg.seed).child("observation", 0),
            )?;
            let views = grasp::observation_views(
                &obs,
                &cfg.workspace,
                cfg.perception.table_clearance_m as f32,
            );
            (source, views, None, obs.heightmap, a.ik.unwrap_or(true))
        }
    };
    let (_, kin) = pushgrasp::plant::robot_setup(&cfg)?;
    let kin = use_ik.then_some(&kin);
    let seeds = Seeds::new(cfg.seed);
    let mut runs = Vec::with_capacity(a.repeat);
    for r in 0..a.repeat {
        let vs: Vec<grasp::View> = views
            .iter()
            .map(|(c, vp)| grasp::View {
                cloud: c,
                normals: normals.as_deref(),
                viewpoint: *vp,
            })
            .collect();
        let result = grasp::generate_views(&vs, &cfg.workspace, kin, &search, &seeds)?;
        tracing::info!(
            repeat = r,
            total_ms = result.2.total_ms,
            kept = result.1.len(),
            "grasp search"
        );
        runs.push(result);
    }
    let med = |f: &dyn Fn(&grasp::SearchReport) -> f64| {
        let mut v: Vec<f64> = runs.iter().map(|r| f(&r.2)).collect();
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let (normals_ms, search_ms, filter_ms, total_ms) = (
        med(&|r| r.normals_ms),
        med(&|r| r.search_ms),
        med(&|r| r.filter_ms),
        med(&|r| r.total_ms),
    );
    let (_, kept, rep) = runs.pop().expect("one run");
    let mut best = kept.clone();
    best.sort_by(|x, y| y.quality.total_cmp(&x.quality));
    best.truncate(10);
    if let Some(out) = &a.out {
        pushgrasp::grasp::overlay::write(&heightmap, &kept, out)?;
    }
    let out = GraspsOutput {
        source,
        hand: match a.hand {
            HandArg::Robotiq => "robotiq".into(),
            HandArg::Gpg => "gpg".into(),
        },
        samples: a.samples,
        orientations: a.orientations,
        threads,
        repeat: a.repeat,
        points: rep.points_in,
        points_voxel: rep.points_voxel,
        candidates: rep.candidates,
        antipodal: rep.antipodal,
        after_filters: rep.after_filters,
        removed_workspace: rep.removed_workspace,
        removed_approach: rep.removed_approach,
        removed_reach: rep.removed_reach,
        normals_ms,
        search_ms,
        filter_ms,
        total_ms,
        best,
        out: a.out.clone(),
    };
    if a.json {
        return print_json(&out);
    }
    println!(
        "grasps on {} ({} hand, {} samples × {} orientations, {} threads)",
        out.source, out.hand, out.samples, out.orientations, out.threads
    );
    println!("  points {} → voxel {}", out.points, out.points_voxel);
    println!(
        "  hands {} → antipodal {} → after filters {} (workspace −{}, approach −{}, reach −{})",
        out.candidates,
        out.antipodal,
        out.after_filters,
        out.removed_workspace,
        out.removed_approach,
        out.removed_reach
    );
    println!(
        "  normals {:.1} ms, search {:.1} ms, filters {:.1} ms, total {:.1} ms (median of {})",
        out.normals_ms, out.search_ms, out.filter_ms, out.total_ms, out.repeat
    );
    if let Some(p) = &out.out {
        println!("  overlay {}", p.display());
    }
    Ok(())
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
    trials: Vec<pushgrasp::eval::run::TrialSummary>,
    /// The paper's table for the human-readable output.
    #[serde(skip)]
    table: String,
}

fn eval_output(r: pushgrasp::eval::EvalReport, wall_s: f64, out: PathBuf) -> EvalOutput {
    let table = pushgrasp::eval::run::table(&[&r]);
    let m = r.metrics;
    EvalOutput {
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
        wall_s,
        out,
        trials: r.trials,
        table,
    }
}

fn print_eval(out: &EvalOutput, json: bool) -> Result<()> {
    if json {
        return print_json(out);
    }
    print!("{}", out.table);
    println!(
        "records in {} ({:.1} s wall, {:.1} s simulated per trial)",
        out.out.display(),
        out.wall_s,
        out.sim_seconds_mean
    );
    Ok(())
}

fn run_eval_cli(
    cfg: &Config,
    opts: &pushgrasp::eval::EvalOptions,
    quiet: bool,
) -> Result<pushgrasp::eval::EvalReport> {
    let bar = (!quiet).then(|| {
        let b = indicatif::ProgressBar::new(0);
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{msg} [{bar:30}] {pos}/{len} trials ({elapsed})",
            )
            .expect("style")
            .progress_chars("=> "),
        );
        b.set_message(format!("{} on {}", opts.policy, opts.suite.name()));
        b
    });
    let progress = |done: usize, total: usize| {
        if let Some(b) = &bar {
            b.set_length(total as u64);
            b.set_position(done as u64);
        }
    };
    let r = pushgrasp::eval::run_eval(cfg, opts, &progress)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    Ok(r)
}

fn cmd_eval(mut cfg: Config, a: EvalArgs) -> Result<()> {
    if let Some(s) = a.seed {
        cfg.seed = s;
    }
    let shard = a.shard.split_once('/').and_then(|(i, n)| {
        Some((
            i.trim().parse::<usize>().ok()?,
            n.trim().parse::<usize>().ok()?,
        ))
    });
    let Some(shard) = shard else {
        bail!("--shard must be I/N (e.g. 1/2), got '{}'", a.shard)
    };
    let suite = pushgrasp::eval::Suite::parse(&a.suite, a.objects, a.shapes.into())?;
    let opts = pushgrasp::eval::EvalOptions {
        policy: a.policy.clone(),
        suite,
        trials: a.trials,
        workers: a.workers,
        shard,
        out: a.out.clone(),
        resume: a.resume,
        mesh_dir: a.mesh_dir.clone(),
    };
    let t = Instant::now();
    let r = run_eval_cli(&cfg, &opts, a.json)?;
    print_eval(&eval_output(r, t.elapsed().as_secs_f64(), a.out), a.json)
}

fn cmd_merge(a: MergeArgs) -> Result<()> {
    let t = Instant::now();
    let r = pushgrasp::eval::merge(&a.dirs, &a.out)?;
    print_eval(&eval_output(r, t.elapsed().as_secs_f64(), a.out), a.json)
}

fn cmd_demo(cfg: Config, a: DemoArgs) -> Result<()> {
    let suite = pushgrasp::eval::Suite::Random {
        shapes: ShapeSet::Train,
        objects: 4,
    };
    let opts = pushgrasp::eval::EvalOptions {
        policy: "geometric".into(),
        suite,
        trials: 2,
        workers: 1,
        shard: (1, 1),
        out: a.out.clone(),
        resume: false,
        mesh_dir: ".".into(),
    };
    let t = Instant::now();
    let r = run_eval_cli(&cfg, &opts, a.json)?;
    print_eval(&eval_output(r, t.elapsed().as_secs_f64(), a.out), a.json)
}
