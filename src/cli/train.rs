//! `train` (online Q-learning with checkpoints that resume) and `plot` (training curves of
//! one or several runs).

use anyhow::Result;
use clap::Args;
use std::path::PathBuf;

use super::Report;
use pushgrasp::learn::{read_log, Method};
#[cfg(nets)]
use {
    super::{apply_seed, rows},
    indicatif::{ProgressBar, ProgressStyle},
    pushgrasp::config::Config,
    pushgrasp::learn::LogLine,
    pushgrasp_nets::learn::trainer::INTERRUPTED,
    pushgrasp_nets::learn::{TrainOptions, TrainSummary, Trainer},
    std::io::IsTerminal,
    std::sync::atomic::Ordering,
};

#[derive(Args)]
#[cfg_attr(not(nets), allow(dead_code))]
pub struct TrainArgs {
    /// Learning rule: ours (no push reward), ours-push-reward (VPG's 0.5 for a push that changed
    /// the scene), vpg (VPG: dense push and top-down grasp maps, reward 1 / 0.5, no target copy).
    #[arg(long, value_enum, default_value = "ours")]
    method: Method,
    /// Run directory: run.json, log.jsonl, replay/, checkpoints/, curves.png, final.ot.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// The run's total actions (with --resume: continue up to this many).
    #[arg(long, default_value_t = 3000)]
    actions: u64,
    /// Master seed (overrides the config's `seed`; a resumed run must use the same).
    #[arg(long)]
    seed: Option<u64>,
    /// Objects per training scene (overrides `train.objects`).
    #[arg(long)]
    objects: Option<usize>,
    /// Write a checkpoint every K actions (and at the end, and on Ctrl-C).
    #[arg(long, value_name = "K", default_value_t = 25)]
    checkpoint_every: u64,
    /// Continue the run in --out from its last checkpoint.
    #[arg(long)]
    resume: bool,
    /// Write a viewer log (the bodies over simulated time, camera images, clouds, heightmaps,
    /// candidates by score, Q maps, each action and its outcome) of every scene from the next one on for the rerun viewer 0.36;
    /// needs a build with `--features rerun`.
    #[arg(long, value_name = "FILE.rrd")]
    rerun: Option<PathBuf>,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Args)]
pub struct PlotArgs {
    /// Training run directories (each with a log.jsonl).
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// The PNG to write (actions per cleared scene go to <stem>-scenes.png beside it).
    #[arg(long, value_name = "FILE")]
    out: PathBuf,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[cfg(nets)]
impl Report for TrainSummary {
    fn print(&self) {
        let pct = |v: Option<f64>| v.map_or("–".into(), |x| format!("{:.1} %", 100.0 * x));
        if self.already_done {
            println!("{}: the run already has its {} actions; nothing to do (a larger --actions continues it)", self.out.display(), self.actions);
        }
        println!("train {} → {}", self.method, self.out.display());
        rows(&[
            ("actions", self.actions.to_string()),
            (
                "scenes (cleared)",
                format!("{} ({})", self.scenes, self.cleared_scenes),
            ),
            (
                "grasp success",
                format!("{} (last 200 actions)", pct(self.grasp_success)),
            ),
            ("epsilon", format!("{:.3}", self.epsilon)),
            (
                "updates push / grasp",
                format!("{} / {}", self.push_updates, self.grasp_updates),
            ),
            (
                "replay",
                format!(
                    "{:.1} MB ({} per action)",
                    self.replay_bytes as f64 / 1e6,
                    self.replay_bytes_per_action
                        .map_or("–".into(), |b| format!("{:.0} kB", b / 1e3))
                ),
            ),
            ("wall", format!("{:.0} s", self.wall_s)),
        ]);
    }
}

#[cfg(nets)]
pub fn train(cfg: Option<Config>, a: TrainArgs) -> Result<()> {
    // A resumed run uses its own configuration unless one is given (then it must match).
    let mut cfg = match cfg {
        Some(c) => c,
        None if a.resume => pushgrasp_nets::learn::trainer::run_config(&a.out)?,
        None => Config::default(),
    };
    apply_seed(&mut cfg, a.seed);
    if let Some(n) = a.objects {
        cfg.train.objects = n;
    }
    cfg.validate()?;
    let _ = ctrlc::set_handler(|| {
        if INTERRUPTED.swap(true, Ordering::SeqCst) {
            eprintln!("second interrupt: stopping without a checkpoint");
            std::process::exit(130);
        }
        eprintln!("interrupted: writing a checkpoint, then stopping (Ctrl-C again to stop now)");
    });
    let viewer = super::viewer(&a.rerun, "train")?;
    let mut t = Trainer::open(
        &cfg,
        TrainOptions {
            method: a.method,
            out: a.out.clone(),
            actions: a.actions,
            checkpoint_every: a.checkpoint_every,
            resume: a.resume,
        },
    )?;
    t.set_viewer(viewer);
    let start = t.summary().actions;
    let terminal = std::io::stderr().is_terminal();
    let bar = terminal.then(|| {
        let b = ProgressBar::new(a.actions);
        b.set_style(
            ProgressStyle::with_template(
                "{elapsed_precise} [{bar:30}] {pos}/{len} actions  {msg}  (eta {eta})",
            )
            .expect("template")
            .progress_chars("=> "),
        );
        b.set_position(start);
        b
    });
    let mut progress = |l: &LogLine, s: &TrainSummary| {
        let gs = s
            .grasp_success
            .map_or("–".into(), |g| format!("{:.0} %", 100.0 * g));
        let msg = format!(
            "GS {gs}  ε {:.2}  scenes {} ({} cleared)",
            s.epsilon, s.scenes, s.cleared_scenes
        );
        match &bar {
            Some(b) => {
                b.set_position(l.action + 1);
                b.set_message(msg);
            }
            None if (l.action + 1).is_multiple_of(10) || l.action + 1 == a.actions => {
                eprintln!(
                    "train: {}/{} actions  {msg}  wall {:.0} s",
                    l.action + 1,
                    a.actions,
                    s.wall_s
                )
            }
            None => {}
        }
    };
    let s = t.run(&mut progress)?;
    if let Some(b) = bar {
        b.finish_and_clear();
    }
    if INTERRUPTED.load(Ordering::SeqCst) {
        eprintln!("stopped at {} actions; continue with --resume", s.actions);
    }
    s.emit(a.json)
}

#[derive(serde::Serialize)]
struct PlotOutput {
    out: PathBuf,
    runs: Vec<(String, usize)>,
}

impl Report for PlotOutput {
    fn print(&self) {
        for (r, n) in &self.runs {
            println!("  {r}: {n} actions");
        }
        println!("wrote {}", self.out.display());
    }
}

pub fn plot(a: PlotArgs) -> Result<()> {
    let mut runs = Vec::new();
    for r in &a.runs {
        let name = r
            .file_name()
            .map(|n| n.to_string_lossy().to_string())
            .unwrap_or_else(|| r.display().to_string());
        runs.push((name, read_log(r)?));
    }
    pushgrasp::learn::curves::overlay(&runs, &a.out)?;
    PlotOutput {
        out: a.out,
        runs: runs.into_iter().map(|(n, l)| (n, l.len())).collect(),
    }
    .emit(a.json)
}
