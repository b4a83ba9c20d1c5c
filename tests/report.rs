//! `report`: models are found by their metadata; a report from two shards equals the
//! unsharded one; the paper's numbers stand beside each row.

use pushgrasp::config::Config;
use pushgrasp::eval::Suite;
use pushgrasp::report::{self, Cell, CellRun, RunOptions, Study};
use std::path::Path;

mod common;
use common::lone_cases;

fn opts(shard: (usize, usize)) -> RunOptions {
    RunOptions {
        trials: 1,
        workers: 1,
        shard,
        resume: false,
        mesh_dir: ".".into(),
    }
}

#[test]
fn shards_merge_into_the_unsharded_report() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = Config::default();
    let cells = vec![Cell {
        study: Study::Table2,
        entry: report::baseline("geometric"),
        suite: Suite::Cases(lone_cases(tmp.path())),
    }];
    let none = |_: usize, _: usize, _: &Cell| {};
    let (a, b) = (tmp.path().join("a"), tmp.path().join("b"));
    let ran = report::run_cells(&cfg, &cells, &a, &opts((1, 1)), &none, &|_| {}).unwrap();
    assert_eq!(ran, [CellRun::Ran]);
    let wa = report::write(&cfg, &cells, &a, 1, &[]).unwrap();
    for i in 1..=2 {
        let r = report::run_cells(&cfg, &cells, &b, &opts((i, 2)), &none, &|_| {}).unwrap();
        assert_eq!(r, [CellRun::Ran]);
    }
    let merged = report::run_cells(&cfg, &cells, &b, &opts((1, 1)), &none, &|_| {}).unwrap();
    assert_eq!(
        merged,
        [CellRun::Merged],
        "complete shards are merged, not rerun"
    );
    let wb = report::write(&cfg, &cells, &b, 1, &[]).unwrap();
    let read = |p: &Path| std::fs::read_to_string(p).unwrap();
    assert_eq!(read(&wa.report), read(&wb.report));
    assert!(wa.incomplete.is_empty());
    assert_eq!(wa.rows.len(), 1);
    assert_eq!(wa.rows[0].metrics.n_trials, 2);
    // Pooled over every trial: objects picked / actions and held / attempted grasps.
    let r = &wa.rows[0];
    assert!(r.metrics.actions > 0);
    assert_eq!(
        r.pooled_ae,
        Some(r.picked as f64 / r.metrics.actions as f64)
    );
    assert!(r.pooled_gs.is_some_and(|g| (0.0..=1.0).contains(&g)));
    assert!(read(&wa.report).contains("AE, GS % over all trials"));
    assert!(
        read(&wa.report).contains("| geometric | cases:"),
        "{}",
        read(&wa.report)
    );
    // --resume keeps a complete cell.
    let mut again = opts((1, 1));
    again.resume = true;
    let kept = report::run_cells(&cfg, &cells, &a, &again, &none, &|_| {}).unwrap();
    assert_eq!(kept, [CellRun::Kept]);
}

#[test]
fn models_are_told_apart_by_their_metadata() {
    let dir = pushgrasp::assets::path("models").unwrap();
    let found = report::find_models(&dir).unwrap();
    let ours = found
        .iter()
        .find(|e| e.label == "ours")
        .expect("the shipped model");
    assert_eq!(ours.method.as_deref(), Some("ours"));
    assert!(ours.policy.starts_with("model:"));
    let cells = report::plan(
        &found,
        &[report::baseline("geometric")],
        &[Study::Table1, Study::Fewer],
    );
    // Table I: two suites × (models + baseline); the fewer study: the models only.
    assert_eq!(cells.len(), 2 * (found.len() + 1) + found.len());
    assert_eq!(
        report::paper("ours", "random:test:10"),
        Some((100.0, 62.7, 88.9))
    );
    let empty = tempfile::tempdir().unwrap();
    let e = report::find_models(empty.path()).unwrap_err().to_string();
    assert!(e.contains("no .ot model files"), "{e}");
}
