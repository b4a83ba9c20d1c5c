//! `report`: the paper's studies for every model found and the baselines, from one command.
//! Table I (random 10 and 30 objects, test shapes), Table II (the adversarial arrangements,
//! YCB), Fig. 4 (the fewer-objects study, N = 1…9) and the training curves. Every cell is an
//! ordinary evaluation run under `OUT/runs/<model>/<suite>/` (so `eval`'s records, resume and
//! shards apply); a sharded invocation runs its share of every cell under `shard-I-of-N/`, and
//! an unsharded one merges complete shards instead of running. The tables, computed from the
//! trial records alone, sit beside the paper's own numbers in `OUT/report.md`: the same trials
//! give the same report however they were sharded.

use serde::Serialize;
use std::path::{Path, PathBuf};

use crate::config::Config;
use crate::error::{Error, Result};
use crate::eval::{self, metrics, EvalOptions, Metrics, Suite, TrialResult};
use crate::plot::{self, Labels, Series};
use crate::policy::spec::read_meta;
use crate::sim::ShapeSet;

/// The studies a report can run.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum Study {
    /// Table I: random 10 and 30 objects of the test shapes.
    Table1,
    /// Table II: the adversarial arrangements and YCB.
    Table2,
    /// Fig. 4: N = 1…9 objects of the training shapes (models only).
    Fewer,
}

/// A policy the report evaluates.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Entry {
    /// Its row label and directory name ("ours", "vpg", "geometric", a file stem).
    pub label: String,
    /// The `eval --policy` string.
    pub policy: String,
    /// The training method from the model's metadata (None for the baselines).
    pub method: Option<String>,
}

/// One evaluation of the report.
#[derive(Clone, Debug)]
pub struct Cell {
    pub study: Study,
    pub entry: Entry,
    pub suite: Suite,
}

impl Cell {
    /// Its run directory under the report's output.
    pub fn dir(&self, out: &Path) -> PathBuf {
        out.join("runs")
            .join(&self.entry.label)
            .join(self.suite.name().replace([':', '/'], "-"))
    }
}

/// Every `*.ot` in `dir` with its metadata, labelled by training method (by file stem where
/// two share one), in file-name order.
pub fn find_models(dir: &Path) -> Result<Vec<Entry>> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map_err(|e| Error::io(dir, e))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| p.extension().is_some_and(|e| e == "ot"))
        .collect();
    files.sort();
    let mut found = Vec::new();
    for f in files {
        let method = read_meta(&f)?.training.map(|t| t.method);
        found.push((f, method));
    }
    let stem = |f: &Path| {
        f.file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default()
    };
    let methods: Vec<Option<String>> = found.iter().map(|(_, m)| m.clone()).collect();
    let found: Vec<Entry> = found
        .into_iter()
        .map(|(f, method)| {
            // Two models of one method are told apart by their file names.
            let shared = methods.iter().filter(|m| **m == method).count() > 1;
            Entry {
                label: match &method {
                    Some(m) if !shared => m.clone(),
                    _ => stem(&f),
                },
                policy: format!("model:{}", f.display()),
                method,
            }
        })
        .collect();
    if found.is_empty() {
        return Err(Error::invalid(
            format!("--models {}", dir.display()),
            "no .ot model files there",
        ));
    }
    Ok(found)
}

/// A baseline's entry (`geometric`, `random`).
pub fn baseline(name: &str) -> Entry {
    Entry {
        label: name.into(),
        policy: name.into(),
        method: None,
    }
}

/// The cells of `studies` for `models` and `baselines` (the fewer-objects study runs the
/// models only).
pub fn plan(models: &[Entry], baselines: &[Entry], studies: &[Study]) -> Vec<Cell> {
    let mut cells = Vec::new();
    let all: Vec<&Entry> = models.iter().chain(baselines).collect();
    for &study in studies {
        let (suites, who): (Vec<Suite>, Vec<&Entry>) = match study {
            Study::Table1 => (
                vec![
                    Suite::Random {
                        shapes: ShapeSet::Test,
                        objects: 10,
                    },
                    Suite::Random {
                        shapes: ShapeSet::Test,
                        objects: 30,
                    },
                ],
                all.clone(),
            ),
            Study::Table2 => (
                vec![Suite::Adversarial, Suite::Ycb { objects: 10 }],
                all.clone(),
            ),
            Study::Fewer => (vec![Suite::Fewer], models.iter().collect()),
        };
        for suite in suites {
            for e in &who {
                cells.push(Cell {
                    study,
                    entry: (*e).clone(),
                    suite: suite.clone(),
                });
            }
        }
    }
    cells
}

/// How to run the cells.
#[derive(Clone, Debug)]
pub struct RunOptions {
    /// Trials per scene (per arrangement, per N).
    pub trials: usize,
    pub workers: usize,
    /// (i, n): this invocation's share.
    pub shard: (usize, usize),
    pub resume: bool,
    pub mesh_dir: PathBuf,
}

/// A run directory's trials, none when it has no records yet.
fn read_trials(dir: &Path) -> Result<Vec<TrialResult>> {
    if dir.join("trials").is_dir() {
        eval::run::read_trials(dir)
    } else {
        Ok(Vec::new())
    }
}

/// The run's trials when it holds every one of its suite (None without a run there yet; a
/// malformed record is an error naming it).
fn complete_trials(dir: &Path) -> Result<Option<Vec<TrialResult>>> {
    let Ok(n) = eval::run::suite_trials(dir) else {
        return Ok(None);
    };
    let t = read_trials(dir)?;
    Ok((t.len() == n).then_some(t))
}

/// Whether `dir` holds every trial of its run.
fn complete(dir: &Path) -> Result<bool> {
    Ok(complete_trials(dir)?.is_some())
}

/// The shard directories of a cell that together hold every trial (`shard-I-of-N`, one N).
fn complete_shards(dir: &Path) -> Option<Vec<PathBuf>> {
    let names: Vec<String> = std::fs::read_dir(dir)
        .ok()?
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with("shard-"))
        .collect();
    let mut counts: Vec<usize> = names
        .iter()
        .filter_map(|n| n.rsplit_once("-of-").and_then(|(_, k)| k.parse().ok()))
        .collect();
    counts.sort();
    counts.dedup();
    counts.into_iter().find_map(|n| {
        let dirs: Vec<PathBuf> = (1..=n)
            .map(|i| dir.join(format!("shard-{i}-of-{n}")))
            .collect();
        let total = eval::run::suite_trials(&dirs[0]).ok()?;
        let have: usize = dirs
            .iter()
            .map(|d| read_trials(d).map_or(0, |t| t.len()))
            .sum();
        (have == total).then_some(dirs)
    })
}

/// What happened to a cell in this invocation.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum CellRun {
    /// Its trials were recorded before (`--resume`).
    Kept,
    /// Merged from complete shards.
    Merged,
    /// Run now (all of it, or this shard's share).
    Ran,
}

/// Runs (or merges, or keeps) every cell; `progress(k, n, cell)` before each.
pub fn run_cells(
    cfg: &Config,
    cells: &[Cell],
    out: &Path,
    o: &RunOptions,
    progress: &dyn Fn(usize, usize, &Cell),
    step: &(dyn Fn(eval::run::StepProgress) + Sync),
) -> Result<Vec<CellRun>> {
    let (i, n) = o.shard;
    let mut done = Vec::new();
    for (k, c) in cells.iter().enumerate() {
        progress(k, cells.len(), c);
        let dir = c.dir(out);
        let eval_opts = |dir: PathBuf| EvalOptions {
            policy: c.entry.policy.clone(),
            suite: c.suite.clone(),
            trials: o.trials,
            workers: o.workers,
            shard: o.shard,
            out: dir,
            resume: o.resume,
            force: false,
            mesh_dir: o.mesh_dir.clone(),
            save_images: None,
            viewer: None,
            story: false,
        };
        let run = if n > 1 {
            let d = dir.join(format!("shard-{i}-of-{n}"));
            if o.resume && complete(&d)? {
                eval::run::check_resume(cfg, &eval_opts(d))?;
                CellRun::Kept
            } else {
                eval::run::run_eval_with(cfg, &eval_opts(d), &|_, _| {}, step)?;
                CellRun::Ran
            }
        } else {
            let whole = complete(&dir)?;
            match complete_shards(&dir).filter(|_| !whole) {
                _ if o.resume && whole => {
                    eval::run::check_resume(cfg, &eval_opts(dir.clone()))?;
                    CellRun::Kept
                }
                Some(shards) => {
                    eval::merge(&shards, &dir)?;
                    CellRun::Merged
                }
                None => {
                    eval::run::run_eval_with(cfg, &eval_opts(dir.clone()), &|_, _| {}, step)?;
                    CellRun::Ran
                }
            }
        };
        done.push(run);
    }
    Ok(done)
}

/// The paper's (completion, AE, GS) in %, by method and suite (Tables I and II).
pub fn paper(method: &str, suite: &str) -> Option<(f64, f64, f64)> {
    Some(match (method, suite) {
        ("vpg", "random:test:10") => (100.0, 51.9, 68.3),
        ("vpg", "random:test:30") => (100.0, 67.7, 60.9),
        ("vpg", "adversarial") => (82.7, 77.2, 60.1),
        ("ours-push-reward", "random:test:10") => (100.0, 50.2, 87.7),
        ("ours-push-reward", "random:test:30") => (100.0, 62.2, 89.3),
        ("ours", "random:test:10") => (100.0, 62.7, 88.9),
        ("ours", "random:test:30") => (100.0, 87.9, 95.6),
        ("ours", "adversarial") => (100.0, 65.2, 87.0),
        ("ours", "ycb:10") => (77.8, 49.8, 58.4),
        _ => return None,
    })
}

/// One row of a table: a cell's metrics and what its trials say beyond them.
#[derive(Clone, Debug, Serialize)]
pub struct Row {
    pub label: String,
    /// The training method from the model's metadata (None for the baselines).
    pub method: Option<String>,
    pub suite: String,
    pub metrics: Metrics,
    pub picked: usize,
    pub objects: usize,
    /// Grasps that carried more than one object to the bin.
    pub multi_object_grasps: usize,
    /// Over every trial, completed or not: held / attempted grasps, and objects picked /
    /// actions (None without grasps, actions).
    pub pooled_gs: Option<f64>,
    pub pooled_ae: Option<f64>,
    pub paper: Option<(f64, f64, f64)>,
}

fn row(c: &Cell, trials: &[TrialResult]) -> Row {
    let sum = |f: fn(&TrialResult) -> usize| trials.iter().map(f).sum::<usize>();
    let ratio = |a: usize, b: usize| (b > 0).then(|| a as f64 / b as f64);
    Row {
        pooled_gs: ratio(sum(|t| t.grasp_successes), sum(|t| t.grasps)),
        pooled_ae: ratio(sum(|t| t.picked), sum(|t| t.actions)),
        label: c.entry.label.clone(),
        method: c.entry.method.clone(),
        suite: c.suite.name(),
        metrics: metrics(trials),
        picked: trials.iter().map(|t| t.picked).sum(),
        objects: trials.iter().map(|t| t.objects).sum(),
        multi_object_grasps: trials
            .iter()
            .flat_map(|t| &t.steps)
            .filter(|s| s.binned.len() > 1)
            .count(),
        paper: c
            .entry
            .method
            .as_deref()
            .and_then(|m| paper(m, &c.suite.name())),
    }
}

fn pct(v: Option<f64>) -> String {
    v.map_or("–".into(), |x| format!("{:.1}", 100.0 * x))
}

fn table(rows: &[&Row]) -> String {
    let mut s = String::from(
        "| Policy | Suite | Completion % | AE % | GS % | Paper C / AE / GS % | AE, GS % over all trials | Trials | Actions | Picked | Lost | Multi-object grasps |\n|---|---|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for r in rows {
        let m = &r.metrics;
        let paper = r.paper.map_or("–".into(), |(c, ae, gs)| {
            format!("{c:.1} / {ae:.1} / {gs:.1}")
        });
        s += &format!(
            "| {} | {} | {} | {} | {} | {paper} | {} / {} | {} | {} | {}/{} | {} | {} |\n",
            r.label,
            r.suite,
            pct(Some(m.completion)),
            pct(m.action_efficiency),
            pct(m.grasp_success),
            pct(r.pooled_ae),
            pct(r.pooled_gs),
            m.n_trials,
            m.actions,
            r.picked,
            r.objects,
            m.lost,
            r.multi_object_grasps,
        );
    }
    s
}

/// The paper's ordering, each claim with the figures it compares over every trial (pooled AE
/// and GS; completion in the adversarial arrangements), where both rows are there; the models
/// are found by their training method.
fn ordering(rows: &[&Row]) -> String {
    let find = |method: &str, suite: &str| {
        rows.iter()
            .find(|r| r.method.as_deref() == Some(method) && r.suite == suite)
    };
    let mut lines = Vec::new();
    // "Ours above `other` in `suite` on `value`", where both rows and both values are there.
    let mut claim = |text: String, other: &str, suite: &str, value: fn(&Row) -> Option<f64>| {
        let (Some(o), Some(x)) = (find("ours", suite), find(other, suite)) else {
            return;
        };
        if let (Some(a), Some(b)) = (value(o), value(x)) {
            let verdict = if a > b { "holds" } else { "does not hold" };
            lines.push(format!(
                "- {text}: **{verdict}** ({} against {} %)",
                pct(Some(a)),
                pct(Some(b))
            ));
        }
    };
    let random = ["random:test:10", "random:test:30"];
    for suite in random {
        let gs = format!("Ours above VPG on GS, {suite}");
        claim(gs, "vpg", suite, |r| r.pooled_gs);
        let ae = format!("Ours above VPG on AE, {suite}");
        claim(ae, "vpg", suite, |r| r.pooled_ae);
    }
    let completion = "Ours above VPG on completion, adversarial".to_string();
    claim(completion, "vpg", "adversarial", |r| {
        Some(r.metrics.completion)
    });
    for suite in random {
        let text = format!("the push reward lowering AE (Ours above Ours w. push reward), {suite}");
        claim(text, "ours-push-reward", suite, |r| r.pooled_ae);
    }
    if lines.is_empty() {
        return String::new();
    }
    format!(
        "## The paper's ordering\n\nEach claim over every trial of its cells (pooled AE and GS, completion); \
         docs/results.md discusses why where one does not hold.\n\n{}\n\n",
        lines.join("\n")
    )
}

/// What the report wrote.
#[derive(Clone, Debug, Serialize)]
pub struct Written {
    pub report: PathBuf,
    pub figures: Vec<PathBuf>,
    pub rows: Vec<Row>,
    /// Cells without every trial yet (shards still running): left out of the tables.
    pub incomplete: Vec<String>,
}

/// Writes `out/report.md` and the figures from the cells' complete records; `runs` are
/// training run directories whose curves are overlaid (`out/curves.png`).
pub fn write(
    cfg: &Config,
    cells: &[Cell],
    out: &Path,
    trials: usize,
    runs: &[PathBuf],
) -> Result<Written> {
    let mut rows = Vec::new();
    let mut fewer: Vec<(String, Vec<TrialResult>)> = Vec::new();
    let mut incomplete = Vec::new();
    for c in cells {
        let Some(t) = complete_trials(&c.dir(out))? else {
            incomplete.push(format!("{} {}", c.entry.label, c.suite.name()));
            continue;
        };
        if c.study == Study::Fewer {
            fewer.push((c.entry.label.clone(), t));
        } else {
            rows.push((c.study, row(c, &t)));
        }
    }
    let mut md = String::from("# pushgrasp report\n\n");
    md += &format!(
        "Master seed {}, configuration {}, commit {}, {trials} trial(s) per scene (per arrangement, per N). \
         Completion, AE (objects / actions) and GS (held / attempted grasps) in %, AE and GS averaged over \
         completed trials (docs/results.md defines them); the paper's numbers beside ours; the same pooled over \
         every trial, completed or not (objects picked / actions, held / attempted grasps), since a trial that \
         lost an object does not complete. Multi-object grasps \
         carried more than one object to the bin (they let AE exceed GS). Regenerate: `pushgrasp report` with \
         the options of docs/results.md.\n\n",
        cfg.seed,
        cfg.hash(),
        crate::commit(),
    );
    let section = |md: &mut String, title: &str, study: Study| {
        let rs: Vec<&Row> = rows
            .iter()
            .filter(|(s, _)| *s == study)
            .map(|(_, r)| r)
            .collect();
        if !rs.is_empty() {
            *md += &format!("## {title}\n\n{}\n", table(&rs));
        }
    };
    section(
        &mut md,
        "Table I: random clutter (test shapes, 10 and 30 objects)",
        Study::Table1,
    );
    section(
        &mut md,
        "Table II: adversarial arrangements and YCB (10 objects)",
        Study::Table2,
    );
    md += &ordering(&rows.iter().map(|(_, r)| r).collect::<Vec<_>>());
    let mut figures = Vec::new();
    if !fewer.is_empty() {
        let (ae, gs, text) = fewer_series(&fewer);
        let ae_png = out.join("fewer-ae.png");
        let gs_png = out.join("fewer-gs.png");
        let y = Some((0.0, 100.0));
        plot::lines(
            &ae_png,
            &Labels {
                title: "Fewer objects: action efficiency (completed trials)",
                x: "objects N (training shapes)",
                y: "AE, %",
            },
            &ae,
            y,
            (800, 480),
        )?;
        plot::lines(
            &gs_png,
            &Labels {
                title: "Fewer objects: grasp success (completed trials)",
                x: "objects N (training shapes)",
                y: "GS, %",
            },
            &gs,
            y,
            (800, 480),
        )?;
        md += &format!(
            "## Fig. 4: fewer objects (N = 1…9, training shapes)\n\n![AE against N](fewer-ae.png)\n![GS against N](fewer-gs.png)\n\n{text}\n"
        );
        figures.extend([ae_png, gs_png]);
    }
    if !runs.is_empty() {
        let mut logs = Vec::new();
        for r in runs {
            let name = std::fs::read_to_string(r.join("run.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
                .and_then(|v| v["method"].as_str().map(String::from))
                .unwrap_or_else(|| r.display().to_string());
            logs.push((name, r, crate::learn::read_log(r)?));
        }
        let methods: Vec<&str> = cells
            .iter()
            .filter_map(|c| c.entry.method.as_deref())
            .collect();
        in_methods_order(&mut logs, &methods, |(name, _, _)| name);
        let (runs, logs): (Vec<&PathBuf>, Vec<(String, Vec<crate::learn::LogLine>)>) =
            logs.into_iter().map(|(n, r, l)| (r, (n, l))).unzip();
        let png = out.join("curves.png");
        crate::learn::curves::overlay(&logs, &png)?;
        md += "## Training curves\n\n![grasp success over a 200-action window](curves.png)\n\n";
        for ((name, log), r) in logs.iter().zip(runs) {
            md += &format!("- {name}: {} actions ({})\n", log.len(), r.display());
        }
        md += "\n";
        figures.push(png);
    }
    if !incomplete.is_empty() {
        md += &format!(
            "## Not yet complete\n\n{}\n",
            incomplete
                .iter()
                .map(|c| format!("- {c}\n"))
                .collect::<String>()
        );
    }
    std::fs::create_dir_all(out).map_err(|e| Error::io(out, e))?;
    let report = out.join("report.md");
    std::fs::write(&report, &md).map_err(|e| Error::io(&report, e))?;
    Ok(Written {
        report,
        figures,
        rows: rows.into_iter().map(|(_, r)| r).collect(),
        incomplete,
    })
}

/// Sorts `items` by where their method first appears in `methods` (the models' order, which
/// Fig. 4 draws its lines in), unknown ones last, so a method keeps its colour in every figure.
fn in_methods_order<T>(items: &mut [T], methods: &[&str], method: impl Fn(&T) -> &str) {
    let rank = |name: &str| {
        methods
            .iter()
            .position(|m| *m == name)
            .unwrap_or(usize::MAX)
    };
    items.sort_by_key(|t| rank(method(t)));
}

/// AE and GS against N per policy, and the table of the same numbers.
fn fewer_series(fewer: &[(String, Vec<TrialResult>)]) -> (Vec<Series>, Vec<Series>, String) {
    let (mut ae, mut gs) = (Vec::new(), Vec::new());
    let mut text = String::from(
        "| Policy | N | Completion % | AE % | GS % | Trials |\n|---|---|---|---|---|---|\n",
    );
    for (label, trials) in fewer {
        let (mut a, mut g) = (Vec::new(), Vec::new());
        for n in 1..=9 {
            let at: Vec<TrialResult> = trials
                .iter()
                .filter(|t| t.scene == format!("fewer:{n}"))
                .cloned()
                .collect();
            if at.is_empty() {
                continue;
            }
            let m = metrics(&at);
            if let Some(v) = m.action_efficiency {
                a.push((n as f64, 100.0 * v));
            }
            if let Some(v) = m.grasp_success {
                g.push((n as f64, 100.0 * v));
            }
            text += &format!(
                "| {label} | {n} | {} | {} | {} | {} |\n",
                pct(Some(m.completion)),
                pct(m.action_efficiency),
                pct(m.grasp_success),
                m.n_trials
            );
        }
        ae.push(Series {
            name: label.clone(),
            points: a,
        });
        gs.push(Series {
            name: label.clone(),
            points: g,
        });
    }
    (ae, gs, text)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(method: &str, suite: &str, completion: f64, ae: f64, gs: f64) -> Row {
        let mut metrics = metrics(&[]);
        metrics.completion = completion;
        Row {
            label: method.into(),
            method: Some(method.into()),
            suite: suite.into(),
            metrics,
            picked: 0,
            objects: 0,
            multi_object_grasps: 0,
            pooled_gs: Some(gs),
            pooled_ae: Some(ae),
            paper: None,
        }
    }

    #[test]
    fn training_curves_follow_the_models_order() {
        let methods = ["ours-push-reward", "ours", "ours", "vpg"];
        let mut runs = vec!["vpg", "mine", "ours", "ours-push-reward"];
        in_methods_order(&mut runs, &methods, |r| r);
        assert_eq!(runs, ["ours-push-reward", "ours", "vpg", "mine"]);
    }

    #[test]
    fn the_ordering_names_each_claim_and_whether_it_holds() {
        let rows = [
            row("ours", "random:test:10", 1.0, 0.877, 0.886),
            row("vpg", "random:test:10", 0.9, 0.756, 0.904),
            row("ours-push-reward", "random:test:10", 0.3, 0.518, 0.86),
            row("ours", "adversarial", 0.962, 1.0, 0.9),
            row("vpg", "adversarial", 0.625, 1.0, 0.9),
        ];
        let md = ordering(&rows.iter().collect::<Vec<_>>());
        let line = |start: &str| md.lines().find(|l| l.starts_with(start)).unwrap_or("");
        assert!(
            line("- Ours above VPG on GS, random:test:10")
                .contains("**does not hold** (88.6 against 90.4 %)"),
            "{md}"
        );
        assert!(
            line("- Ours above VPG on AE, random:test:10").contains("**holds**"),
            "{md}"
        );
        assert!(
            line("- Ours above VPG on completion, adversarial").contains("(96.2 against 62.5 %)"),
            "{md}"
        );
        assert!(
            line("- the push reward lowering AE").contains("**holds** (87.7 against 51.8 %)"),
            "{md}"
        );
        // No random-30 rows: no random-30 claims; no rows at all: no section.
        assert!(!md.contains("random:test:30"), "{md}");
        assert_eq!(ordering(&[]), "");
    }
}
