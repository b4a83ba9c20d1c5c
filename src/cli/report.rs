//! `report`: the paper's tables and figures for every model in a directory and the baselines.

use anyhow::Result;
use clap::Args;
use serde::Serialize;
use std::path::PathBuf;

use super::{apply_seed, parse_shard, Report};
use pushgrasp::config::Config;
use pushgrasp::report::{self, CellRun, RunOptions, Study, Written};

#[derive(Args)]
pub struct ReportArgs {
    /// Directory of trained models (`*.ot` with their `.meta.json`; the method is read from the
    /// metadata), e.g. assets/models.
    #[arg(long, value_name = "DIR")]
    models: PathBuf,
    /// Baseline policies evaluated beside the models in Tables I and II (comma-separated; ""
    /// for none).
    #[arg(long, value_delimiter = ',', default_value = "geometric,random")]
    baselines: Vec<String>,
    /// Studies: table1 (random 10 and 30, test shapes), table2 (adversarial, YCB), fewer
    /// (N = 1…9, training shapes, the models only).
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "table1,table2,fewer"
    )]
    studies: Vec<Study>,
    /// Training run directories whose grasp-success curves are overlaid (curves.png).
    #[arg(long, value_name = "RUN", num_args = 1..)]
    runs: Vec<PathBuf>,
    /// Trials per scene (per arrangement for adversarial, per N for fewer).
    #[arg(long, default_value_t = 10)]
    trials: usize,
    /// Output directory: report.md, the figures, and every cell's eval run under runs/.
    #[arg(long, value_name = "DIR")]
    out: PathBuf,
    /// Parallel workers per cell.
    #[arg(long, default_value_t = 1)]
    workers: usize,
    /// Run shard i of n of every cell (under shard-I-of-N/); an unsharded report afterwards
    /// merges complete shards.
    #[arg(long, value_name = "I/N", default_value = "1/1")]
    shard: String,
    /// Keep cells (and trials) already recorded.
    #[arg(long)]
    resume: bool,
    /// Master seed (overrides the config's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Directory that mesh names in arrangement files resolve against.
    #[arg(long, value_name = "DIR", default_value = ".")]
    mesh_dir: PathBuf,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Serialize)]
struct ReportOutput {
    cells: Vec<(String, String, CellRun)>,
    shard: (usize, usize),
    #[serde(flatten)]
    written: Option<Written>,
}

impl Report for ReportOutput {
    fn print(&self) {
        for (label, suite, run) in &self.cells {
            println!("  {label:<18} {suite:<16} {run:?}");
        }
        match &self.written {
            Some(w) => {
                println!("wrote {}", w.report.display());
                for f in &w.figures {
                    println!("      {}", f.display());
                }
                if !w.incomplete.is_empty() {
                    println!("not yet complete: {}", w.incomplete.join(", "));
                }
            }
            None => println!(
                "shard {}/{} done; an unsharded `report` with the same options merges the shards and writes the report",
                self.shard.0, self.shard.1
            ),
        }
    }
}

pub fn report(mut cfg: Config, a: ReportArgs) -> Result<()> {
    apply_seed(&mut cfg, a.seed);
    let shard = parse_shard(&a.shard)?;
    let models = report::find_models(&a.models)?;
    let baselines: Vec<_> = a
        .baselines
        .iter()
        .filter(|b| !b.trim().is_empty())
        .map(|b| report::baseline(b.trim()))
        .collect();
    let cells = report::plan(&models, &baselines, &a.studies);
    let opts = RunOptions {
        trials: a.trials,
        workers: a.workers,
        shard,
        resume: a.resume,
        mesh_dir: a.mesh_dir,
    };
    let quiet = a.json;
    let progress = |k: usize, n: usize, c: &report::Cell| {
        if !quiet {
            eprintln!(
                "report: cell {}/{n}: {} on {}",
                k + 1,
                c.entry.label,
                c.suite.name()
            );
        }
    };
    let runs = report::run_cells(&cfg, &cells, &a.out, &opts, &progress, &|_| {})?;
    let written = if shard.1 == 1 {
        Some(report::write(&cfg, &cells, &a.out, a.trials, &a.runs)?)
    } else {
        None
    };
    ReportOutput {
        cells: cells
            .iter()
            .zip(runs)
            .map(|(c, r)| (c.entry.label.clone(), c.suite.name(), r))
            .collect(),
        shard,
        written,
    }
    .emit(a.json)
}
