//! The evaluation harness: the geometric policy clears lone objects, results are byte-identical
//! across runs, worker counts and merged shards, interrupted runs resume, bad input is named.

use pushgrasp::config::Config;
use pushgrasp::eval::{merge, run_eval, EvalOptions, Suite};
use std::path::{Path, PathBuf};

mod common;
use common::lone_cases;

fn opts(cases: &Path, out: PathBuf, workers: usize, shard: (usize, usize)) -> EvalOptions {
    EvalOptions {
        workers,
        shard,
        ..common::geometric(Suite::Cases(cases.to_path_buf()), 2, out)
    }
}

fn results(dir: &Path) -> String {
    std::fs::read_to_string(dir.join("results.json")).unwrap()
}

#[test]
fn geometric_clears_lone_objects_and_results_are_reproducible() {
    let cfg = Config::default();
    let tmp = tempfile::tempdir().unwrap();
    let cases = lone_cases(tmp.path());
    let none = |_: usize, _: usize| {};
    let a = run_eval(&cfg, &opts(&cases, tmp.path().join("a"), 1, (1, 1)), &none).unwrap();
    assert_eq!(a.metrics.n_trials, 4);
    for t in &a.trials {
        assert!(
            t.completed,
            "trial {} ({}) not cleared: {t:?}",
            t.index, t.scene
        );
    }
    assert_eq!(a.metrics.completion, 1.0);
    // Non-antipodal hands are offered too now: a first grasp may fail before one holds.
    assert!(a.metrics.grasp_success.unwrap() >= 0.5, "{:?}", a.metrics);
    // Same run again, with two workers and each trial drawn: byte-identical results, and a
    // story per trial with a panel per action.
    let drawn = EvalOptions {
        story: true,
        ..opts(&cases, tmp.path().join("b"), 2, (1, 1))
    };
    run_eval(&cfg, &drawn, &none).unwrap();
    assert_eq!(
        results(&tmp.path().join("a")),
        results(&tmp.path().join("b"))
    );
    let hm = &cfg.perception;
    let (rows, cols) = pushgrasp::perception::heightmap::Heightmap::shape(
        &cfg.workspace,
        hm.heightmap_resolution_m,
    )
    .unwrap();
    for t in &a.trials {
        let png = tmp.path().join(format!("b/story/trial_{:05}.png", t.index));
        let size = image::image_dimensions(&png).unwrap();
        assert_eq!(
            size,
            pushgrasp::eval::story::picture_size(t.actions, rows, cols),
            "{}: {} actions",
            png.display(),
            t.actions
        );
    }
    // Two shards merged equal the unsharded run.
    run_eval(&cfg, &opts(&cases, tmp.path().join("s1"), 1, (1, 2)), &none).unwrap();
    run_eval(&cfg, &opts(&cases, tmp.path().join("s2"), 1, (2, 2)), &none).unwrap();
    merge(
        &[tmp.path().join("s1"), tmp.path().join("s2")],
        &tmp.path().join("m"),
    )
    .unwrap();
    assert_eq!(
        results(&tmp.path().join("a")),
        results(&tmp.path().join("m"))
    );
    // An interrupted run keeps its finished trials; --resume runs only the rest.
    let b = tmp.path().join("b");
    std::fs::remove_file(b.join("trials/trial_00003.json")).unwrap();
    std::fs::remove_file(b.join("results.json")).unwrap();
    let mut resume = opts(&cases, b.clone(), 1, (1, 1));
    resume.resume = true;
    let ran = std::sync::atomic::AtomicUsize::new(0);
    let count = |done: usize, _: usize| {
        ran.store(done, std::sync::atomic::Ordering::SeqCst);
    };
    run_eval(&cfg, &resume, &count).unwrap();
    assert_eq!(
        ran.load(std::sync::atomic::Ordering::SeqCst),
        4,
        "progress counts the kept trials too"
    );
    assert_eq!(results(&tmp.path().join("a")), results(&b));
    // Another run into the same directory without --resume is refused, with --force replaces.
    let again = opts(&cases, b.clone(), 1, (1, 1));
    let e = run_eval(&cfg, &again, &none).unwrap_err().to_string();
    assert!(e.contains("--resume") && e.contains("--force"), "{e}");
    run_eval(
        &cfg,
        &EvalOptions {
            force: true,
            ..again
        },
        &none,
    )
    .unwrap();
    assert_eq!(results(&tmp.path().join("a")), results(&b));
    for f in [
        "results.md",
        "traces.jsonl",
        "timing.json",
        "run.json",
        "trials.png",
    ] {
        assert!(b.join(f).exists(), "{f} missing");
    }
    // Resuming another run's records is refused naming what differs: the seed here...
    let other = Config {
        seed: cfg.seed + 1,
        ..cfg.clone()
    };
    let e = run_eval(&other, &resume, &none).unwrap_err().to_string();
    assert!(e.contains("--resume") && e.contains("seed"), "{e}");
    // ...or a saved model whose weights file changed under the same path.
    let weights = tmp.path().join("m.ot");
    let policy = format!("model:{}", weights.display());
    let meta_path = b.join("run.json");
    let mut meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&meta_path).unwrap()).unwrap();
    meta["policy"] = policy.clone().into();
    meta["model"] = format!("{:016x}", pushgrasp::rng::fnv1a(b"first weights")).into();
    std::fs::write(&meta_path, meta.to_string()).unwrap();
    let as_model = EvalOptions {
        policy,
        ..resume.clone()
    };
    std::fs::write(&weights, b"first weights").unwrap();
    pushgrasp::eval::run::check_resume(&cfg, &as_model).unwrap();
    std::fs::write(&weights, b"retrained weights").unwrap();
    let e = pushgrasp::eval::run::check_resume(&cfg, &as_model)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("model fingerprint") && e.contains("run.json"),
        "{e}"
    );
}

#[test]
fn bad_suites_and_case_directories_are_named() {
    let cfg = Config::default();
    let e = Suite::parse("nonsense", 10, pushgrasp::sim::ShapeSet::Test)
        .unwrap_err()
        .to_string();
    assert!(e.contains("nonsense"), "{e}");
    let tmp = tempfile::tempdir().unwrap();
    let empty = tmp.path().join("empty");
    std::fs::create_dir_all(&empty).unwrap();
    let none = |_: usize, _: usize| {};
    let e = run_eval(&cfg, &opts(&empty, tmp.path().join("o1"), 1, (1, 1)), &none)
        .unwrap_err()
        .to_string();
    assert!(e.contains("empty") && e.contains("no .json or .txt"), "{e}");
    let bad = tmp.path().join("bad");
    std::fs::create_dir_all(&bad).unwrap();
    std::fs::write(bad.join("broken.txt"), "cube.obj 0.1 0.2\n").unwrap();
    let e = run_eval(&cfg, &opts(&bad, tmp.path().join("o2"), 1, (1, 1)), &none)
        .unwrap_err()
        .to_string();
    assert!(e.contains("broken.txt:1"), "{e}");
    let mut o = opts(&bad, tmp.path().join("o3"), 1, (3, 2));
    o.suite = Suite::Adversarial;
    assert!(run_eval(&cfg, &o, &none)
        .unwrap_err()
        .to_string()
        .contains("--shard"));
    let mut o = opts(&bad, tmp.path().join("o4"), 1, (1, 1));
    o.policy = "oracle".into();
    assert!(run_eval(&cfg, &o, &none)
        .unwrap_err()
        .to_string()
        .contains("oracle"));
    // The shipped adversarial arrangements all load: 3–6 packed blocks plus one isolated object.
    let specs = Suite::Adversarial.trials(1, Path::new("."), &cfg).unwrap();
    assert!(specs.len() >= 8);
}

#[test]
fn the_protocol_refuses_empty_scenes_and_impossible_counts() {
    let cfg = Config::default();
    let tmp = tempfile::tempdir().unwrap();
    // Every object listed outside the workspace: nothing to clear is an error, not a completion.
    let cases = tmp.path().join("empty");
    std::fs::create_dir_all(&cases).unwrap();
    std::fs::write(
        cases.join("parked.json"),
        r#"{"format":"pushgrasp-scene","version":1,"objects":[{"kind":"cube","color":[0.8,0.3,0.2],"position":[-0.1,-0.5,0.02],"orientation":[0,0,0,1]}]}"#,
    )
    .unwrap();
    let none = |_: usize, _: usize| {};
    let e = run_eval(
        &cfg,
        &opts(&cases, tmp.path().join("out"), 1, (1, 1)),
        &none,
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("no object is in the workspace"), "{e}");
    for objects in [0, 100_000] {
        let o = EvalOptions {
            suite: Suite::Random {
                shapes: pushgrasp::sim::ShapeSet::Test,
                objects,
            },
            ..opts(&cases, tmp.path().join("count"), 1, (1, 1))
        };
        let e = run_eval(&cfg, &o, &none).unwrap_err().to_string();
        assert!(
            e.contains("--objects") && e.contains("scene.max_objects"),
            "{e}"
        );
    }
}

#[test]
fn a_diverged_trial_is_recorded_and_the_run_goes_on() {
    // A speed limit every falling object exceeds: each trial's simulation "diverges" while its
    // scene is dropped.
    let mut cfg = Config::default();
    cfg.sim.max_speed_m_s = 0.05;
    let tmp = tempfile::tempdir().unwrap();
    let o = EvalOptions {
        suite: Suite::Random {
            shapes: pushgrasp::sim::ShapeSet::Train,
            objects: 2,
        },
        ..opts(tmp.path(), tmp.path().join("out"), 1, (1, 1))
    };
    let r = run_eval(&cfg, &o, &|_, _| {}).unwrap();
    assert_eq!(r.metrics.n_trials, 2);
    assert_eq!(r.metrics.diverged, 2);
    assert_eq!(r.metrics.completion, 0.0);
    let t: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("out/trials/trial_00000.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(t["ended"], "diverged");
    assert!(t["diverged"].as_str().unwrap().contains("tick"), "{t}");
}

#[test]
fn a_grasp_ending_over_the_bin_lets_go_before_the_next_action() {
    // Without the move home the arm waits over the bin: the next action must not start while
    // the fingers still hold what they carried (a 4 cm cube needs about half a second to be
    // let go at the gripper's full speed), or the object leaves with the arm and is lost.
    let mut cfg = Config::default();
    cfg.control.home_after_grasp = false;
    cfg.control.release_ticks = 1000;
    let tmp = tempfile::tempdir().unwrap();
    let cases = lone_cases(tmp.path());
    let r = run_eval(
        &cfg,
        &opts(&cases, tmp.path().join("out"), 1, (1, 1)),
        &|_, _| {},
    )
    .unwrap();
    for t in &r.trials {
        assert!(
            t.completed && t.lost == 0,
            "trial {} ({}): {t:?}",
            t.index,
            t.scene
        );
    }
}

#[test]
fn a_lone_object_of_every_catalogue_shape_reaches_the_bin() {
    // Each catalogue object alone at the workspace centre (listed at the table's height: the
    // placement moves it out of the table without velocity), one trial each.
    let cfg = Config::default();
    let tmp = tempfile::tempdir().unwrap();
    let cases = tmp.path().join("lone");
    std::fs::create_dir_all(&cases).unwrap();
    for kind in pushgrasp::sim::objects::catalogue_names() {
        let text = format!(
            r#"{{"format":"pushgrasp-scene","version":1,"objects":[{{"kind":"{kind}","color":[0.8,0.3,0.2],"position":[-0.5,0.05,0.0],"orientation":[0,0,0,1]}}]}}"#
        );
        std::fs::write(cases.join(format!("{kind}.json")), text).unwrap();
    }
    let o = EvalOptions {
        trials: 1,
        ..opts(&cases, tmp.path().join("out"), 2, (1, 1))
    };
    let r = run_eval(&cfg, &o, &|_, _| {}).unwrap();
    // Known to resist (docs/results.md): a flat cross (2 cm) and a flat half-cylinder offer
    // only hands whose fingers reach into the table (the deepening search does not see the
    // table), and the two cameras see no opposing faces on the half-cylinder.
    const KNOWN: [&str; 2] = ["cross.json", "half_cylinder.json"];
    let failed: Vec<String> = r
        .trials
        .iter()
        .filter(|t| !t.completed && !KNOWN.contains(&t.scene.as_str()))
        .map(|t| {
            format!(
                "{} ({:?}, {} grasps, {} lost)",
                t.scene, t.ended, t.grasps, t.lost
            )
        })
        .collect();
    assert!(failed.is_empty(), "not binned: {failed:?}");
    // The gripper's own reading at the end of the carry agrees: still held wherever the grasp
    // binned its object.
    for t in &r.trials {
        let path = pushgrasp::eval::run::trial_path(&tmp.path().join("out"), t.index);
        let record: pushgrasp::eval::metrics::TrialResult =
            serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
        for s in record.steps.iter().filter(|s| !s.binned.is_empty()) {
            assert_eq!(s.held_at_bin, Some(true), "{}: {s:?}", t.scene);
        }
    }
}

#[test]
fn save_images_writes_each_steps_pictures() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = Config::default();
    let images = tmp.path().join("images");
    let o = EvalOptions {
        save_images: Some(images.clone()),
        ..common::geometric(common::two_blocks(), 1, tmp.path().join("out"))
    };
    let r = run_eval(&cfg, &o, &|_, _| {}).unwrap();
    let actions = r.trials[0].actions;
    let dir = images.join("trial_00000");
    for k in 0..actions {
        for what in ["heightmap", "candidates"] {
            let p = dir.join(format!("step_{k:03}_{what}.png"));
            let img = image::open(&p).unwrap().to_rgb8();
            let distinct: std::collections::HashSet<[u8; 3]> = img.pixels().map(|p| p.0).collect();
            assert!(distinct.len() > 10, "{} looks blank", p.display());
        }
    }
    // The trial chart is drawn with its text.
    assert!(tmp.path().join("out/trials.png").exists());
    // timing.json: every action's stages, and per-stage totals over them.
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(tmp.path().join("out/timing.json")).unwrap())
            .unwrap();
    assert_eq!(t["actions"], actions);
    assert_eq!(t["trials"][0]["steps"].as_array().unwrap().len(), actions);
    for stage in [
        "observe_ms",
        "candidates_ms",
        "decide_ms",
        "execute_ms",
        "execute_sim_s",
    ] {
        let total = t["stages"][stage]["total_s"].as_f64().unwrap();
        assert!(total > 0.0, "{stage}: {total}");
    }
    let step = &t["trials"][0]["steps"][0];
    assert!(step["decide_ms"].as_f64().unwrap() >= step["observe_ms"].as_f64().unwrap());
}
