//! Training with the real simulator and nets: a short run writes its log, checkpoints and
//! curves; a run stopped and resumed ends bitwise equal to an uninterrupted one; a run killed
//! with SIGKILL resumes; the grasp scorer learns a ranking (and does not from shuffled
//! labels); the push TD target follows the target copy, not the online net.

use std::path::{Path, PathBuf};
use std::process::Command;

use pushgrasp::config::Config;
use pushgrasp::env::Env;
use pushgrasp::rng::Seeds;
use pushgrasp::sim::ShapeSet;
use pushgrasp_nets::learn::trainer::{
    future_value, grasp_optimiser, grasp_step, read_log, spec_of, target_push_q, LogLine,
};
use pushgrasp_nets::policy::learned::{candidate_tensors, evaluate};
use pushgrasp_nets::policy::{Nets, TargetNet};

const BIN: &str = env!("CARGO_BIN_EXE_pushgrasp-nets");

/// One thread, exploration high enough that pushes are tried too.
fn config_file(dir: &Path) -> PathBuf {
    let p = dir.join("train.toml");
    std::fs::write(&p, "threads = 1\n[train]\nepsilon_start = 0.8\n").unwrap();
    p
}

fn train(cfg: &Path, out: &Path, actions: u64, resume: bool) -> serde_json::Value {
    train_method("ours", cfg, out, actions, resume)
}

fn train_method(
    method: &str,
    cfg: &Path,
    out: &Path,
    actions: u64,
    resume: bool,
) -> serde_json::Value {
    let mut args = vec![
        "train".to_string(),
        "--method".into(),
        method.into(),
        "--config".into(),
        cfg.display().to_string(),
        "--out".into(),
        out.display().to_string(),
        "--actions".into(),
        actions.to_string(),
        "--objects".into(),
        "2".into(),
        "--checkpoint-every".into(),
        "1".into(),
        "--json".into(),
    ];
    if resume {
        args.push("--resume".into());
    }
    let o = Command::new(BIN)
        .args(&args)
        .output()
        .expect("run pushgrasp");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let text = String::from_utf8(o.stdout).unwrap();
    serde_json::from_str(text.lines().last().expect("a JSON line")).unwrap()
}

/// A log without its wall-clock fields.
fn timeless(log: &[LogLine]) -> Vec<serde_json::Value> {
    log.iter()
        .map(|l| {
            let mut v = serde_json::to_value(l).unwrap();
            for k in ["observe_ms", "nets_ms", "execute_ms", "train_ms"] {
                v.as_object_mut().unwrap().remove(k);
            }
            v
        })
        .collect()
}

fn assert_same_weights(a: &Path, b: &Path) {
    let spec = pushgrasp::policy::spec::read_meta(a).unwrap().spec;
    let (na, nb) = (Nets::load(a, spec).unwrap(), Nets::load(b, spec).unwrap());
    let (va, vb) = (na.vs.variables(), nb.vs.variables());
    assert_eq!(va.len(), vb.len());
    for (name, t) in &va {
        assert!(
            t.equal(&vb[name]),
            "{name} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

#[test]
fn a_short_run_writes_its_records_and_a_resumed_run_equals_an_uninterrupted_one() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_file(dir.path());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let sa = train(&cfg, &a, 8, false);
    assert_eq!(sa["actions"], 8);
    for k in ["scenes", "grasp_success", "wall_s", "out"] {
        assert!(sa.get(k).is_some(), "--json lacks {k}: {sa}");
    }
    for f in [
        "log.jsonl",
        "curves.png",
        "final.ot",
        "final.ot.meta.json",
        "run.json",
        "checkpoints/latest",
        "replay/index.jsonl",
    ] {
        assert!(a.join(f).exists(), "{f} missing");
    }
    let meta: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(a.join("final.ot.meta.json")).unwrap())
            .unwrap();
    assert_eq!(meta["training"]["method"], "ours");
    // The config leaves `lost_push_pixels` out: the paper's method takes pushgrasp's rule.
    assert_eq!(
        meta["training"]["lost_push_pixels"],
        pushgrasp::learn::LOST_PUSH_PIXELS
    );
    assert_eq!(meta["observation"]["heightmap_rows"], 224);
    // The curve is a picture with something on it.
    let img = image::open(a.join("curves.png")).unwrap().to_rgb8();
    let non_white = img.pixels().filter(|p| p.0 != [255, 255, 255]).count();
    assert!(
        non_white > 5000,
        "curves.png looks blank ({non_white} non-white pixels)"
    );

    // Stopped at 4, resumed to 8: the same log and bitwise the same weights.
    train(&cfg, &b, 4, false);
    let sb = train(&cfg, &b, 8, true);
    assert_eq!(sb["actions"], 8);
    let (la, lb) = (read_log(&a).unwrap(), read_log(&b).unwrap());
    assert_eq!(timeless(&la), timeless(&lb));
    // What the camera saw leave: a grasp that binned an object took its footprint with it.
    let binned: Vec<&LogLine> = la.iter().filter(|l| l.binned > 0).collect();
    assert!(!binned.is_empty(), "no grasp binned an object in 8 actions");
    for l in binned {
        assert!(l.vanished_pixels > 100, "{l:?}");
    }
    assert_same_weights(&a.join("final.ot"), &b.join("final.ot"));
    // Resuming a finished run with the same total does nothing and says so.
    let again = train(&cfg, &b, 8, true);
    assert_eq!(again["already_done"], true);
    // A resume with another method is refused, naming the field; nothing is overwritten.
    let o = Command::new(BIN)
        .args([
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            b.to_str().unwrap(),
            "--actions",
            "9",
            "--objects",
            "2",
            "--resume",
            "--method",
            "ours-push-reward",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("run.json") && e.contains("method"), "{e}");
    // A new run into a used directory is refused.
    let o = Command::new(BIN)
        .args(["train", "--out", b.to_str().unwrap(), "--actions", "1"])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("--resume"));
    assert_eq!(read_log(&b).unwrap().len(), lb.len());
    // A truncated checkpoint is an error naming the file; the log is left as it was.
    let latest = std::fs::read_to_string(b.join("checkpoints/latest")).unwrap();
    let nets = b.join("checkpoints").join(latest.trim()).join("nets.ot");
    let bytes = std::fs::read(&nets).unwrap();
    std::fs::write(&nets, &bytes[..bytes.len() / 2]).unwrap();
    let o = Command::new(BIN)
        .args([
            "train",
            "--out",
            b.to_str().unwrap(),
            "--actions",
            "9",
            "--resume",
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    assert!(
        String::from_utf8_lossy(&o.stderr).contains("nets.ot"),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(read_log(&b).unwrap().len(), lb.len());
    // A model whose observation differs from the configuration is refused, naming the field.
    let other = dir.path().join("other.toml");
    std::fs::write(&other, "[perception]\nheightmap_resolution_m = 0.004\n").unwrap();
    let o = Command::new(BIN)
        .args([
            "eval",
            "--config",
            other.to_str().unwrap(),
            "--policy",
            &format!("model:{}", a.join("final.ot").display()),
            "--objects",
            "1",
            "--trials",
            "1",
            "--out",
            dir.path().join("e").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("heightmap") && e.contains("final.ot"), "{e}");
}

#[test]
fn a_run_killed_with_sigkill_resumes_from_its_last_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_file(dir.path());
    let out = dir.path().join("k");
    let mut child = Command::new(BIN)
        .args([
            "train",
            "--config",
            cfg.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
            "--actions",
            "40",
            "--objects",
            "2",
            "--checkpoint-every",
            "1",
        ])
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    // Kill once a few actions are logged (mid-action, mid-checkpoint: whatever instant).
    let t0 = std::time::Instant::now();
    while read_log(&out).map_or(0, |l| l.len()) < 3 && t0.elapsed().as_secs() < 240 {
        std::thread::sleep(std::time::Duration::from_millis(150));
    }
    child.kill().unwrap();
    child.wait().unwrap();
    let before = read_log(&out).unwrap().len();
    assert!(
        before >= 3,
        "the run logged {before} actions before the kill"
    );
    let s = train(&cfg, &out, before as u64 + 2, true);
    assert_eq!(s["actions"].as_u64().unwrap(), before as u64 + 2);
    let log = read_log(&out).unwrap();
    // Contiguous action numbers, none repeated: the log was cut back to the checkpoint.
    for (k, l) in log.iter().enumerate() {
        assert_eq!(l.action, k as u64, "log line {k}");
    }
}

/// Candidates of a settled scene with a label the features determine (antipodal hands are
/// "held"), split by index into halves; the scorer, trained with the trainer's optimiser
/// under `policy` on one pass over 150 of one half (one update per candidate, as training
/// makes one per executed grasp), should rank the other half's positives first.
fn scorer_auc(shuffle: bool, policy: pushgrasp::policy::params::PolicyConfig) -> f64 {
    let cfg = Config {
        threads: 1,
        policy,
        ..Default::default()
    };
    let mut env = Env::new(&cfg, Seeds::new(5)).unwrap();
    env.reset(&pushgrasp::env::SceneSpec::Random {
        set: ShapeSet::Train,
        n: 6,
    })
    .unwrap();
    let obs = env.observe().unwrap();
    let n = obs.candidates.len();
    assert!(n > 60, "only {n} candidates");
    let mut labels: Vec<f32> = obs
        .candidates
        .iter()
        .map(|g| g.antipodal as u8 as f32)
        .collect();
    let pos = labels.iter().filter(|l| **l > 0.5).count();
    assert!(pos > 5 && pos < n - 5, "{pos} antipodal of {n}");
    if shuffle {
        use rand::seq::SliceRandom;
        labels.shuffle(&mut Seeds::new(9).stream("shuffle"));
    }
    let centre = cfg.workspace.centre();
    let nets = Nets::new(spec_of(&cfg), 1).unwrap();
    let mut opt = grasp_optimiser(&cfg.policy, "grasp.");
    let h = &obs.heightmap;
    let feats: Vec<[f32; 15]> = obs.candidates.iter().map(|g| g.features(centre)).collect();
    let (_, pixels) = candidate_tensors(&obs, centre);
    let px: Vec<i64> = Vec::from(&pixels.flatten(0, -1));
    let train_idx: Vec<usize> = (0..n).filter(|i| i % 2 == 0).collect();
    for &i in train_idx.iter().take(150) {
        grasp_step(
            &nets,
            &mut opt,
            h,
            &feats[i],
            (px[2 * i] as usize, px[2 * i + 1] as usize),
            labels[i],
        )
        .unwrap();
    }
    let q = evaluate(&nets, &obs, centre).unwrap();
    let test: Vec<usize> = (0..n).filter(|i| i % 2 == 1).collect();
    let (p, ng): (Vec<usize>, Vec<usize>) = test.iter().partition(|&&i| labels[i] > 0.5);
    let mut wins = 0.0;
    for &a in &p {
        for &b in &ng {
            wins += if q.grasp[a] > q.grasp[b] {
                1.0
            } else if q.grasp[a] == q.grasp[b] {
                0.5
            } else {
                0.0
            };
        }
    }
    wins / (p.len() * ng.len()).max(1) as f64
}

#[test]
fn the_grasp_scorer_learns_a_ranking_and_not_from_shuffled_labels() {
    let default = pushgrasp::policy::params::PolicyConfig::default();
    let learned = scorer_auc(false, default.clone());
    let shuffled = scorer_auc(true, default);
    eprintln!("grasp scorer AUC: trained {learned:.3}, shuffled labels {shuffled:.3}");
    assert!(learned > 0.8, "AUC after training {learned:.3}");
    assert!(
        (shuffled - 0.5).abs() < 0.2,
        "AUC with shuffled labels {shuffled:.3}"
    );
}

/// A push net whose head gives a non-constant map (a fresh one's last layer is zero).
fn with_random_push_head(seed: u64) -> Nets {
    let nets = Nets::new(spec_of(&Config::default()), seed).unwrap();
    tch::manual_seed(seed as i64);
    tch::no_grad(|| {
        for (name, mut t) in nets.vs.variables() {
            if name.starts_with("push.head.conv1") {
                let r = tch::Tensor::randn(&t.size(), (tch::Kind::Float, tch::Device::Cpu)) * 0.1;
                t.copy_(&r);
            }
        }
    });
    nets
}

#[test]
fn the_push_target_follows_the_target_copy_not_the_online_net() {
    let cfg = Config {
        threads: 1,
        ..Default::default()
    };
    let mut env = Env::new(&cfg, Seeds::new(3)).unwrap();
    env.reset(&pushgrasp::env::SceneSpec::Random {
        set: ShapeSet::Train,
        n: 3,
    })
    .unwrap();
    let mut obs = env.observe().unwrap();
    obs.candidates.clear(); // pushes only: the value is the target's
    let centre = cfg.workspace.centre();
    let online = with_random_push_head(1);
    let mut target = TargetNet::new(&online).unwrap();
    let q = evaluate(&online, &obs, centre).unwrap();
    let (pixel, k, best) = q.best_push().unwrap();
    let v0 = future_value(&target, &q, &obs.heightmap).unwrap();
    assert!(
        (v0 - best).abs() < 1e-4,
        "target = online copy: {v0} vs {best}"
    );
    // Change the target copy only: the value follows it.
    let other = with_random_push_head(2);
    target.hard_update(&other).unwrap();
    let v1 = future_value(&target, &q, &obs.heightmap).unwrap();
    assert!(
        (v1 - v0).abs() > 1e-6,
        "the target changed, the value did not"
    );
    assert_eq!(
        v1,
        target_push_q(&target, &obs.heightmap, pixel, k).unwrap()
    );
    // Change the online net only: the value is still the target's at the online argmax.
    let online2 = with_random_push_head(3);
    let q2 = evaluate(&online2, &obs, centre).unwrap();
    let (p2, k2, best2) = q2.best_push().unwrap();
    let v2 = future_value(&target, &q2, &obs.heightmap).unwrap();
    assert_eq!(v2, target_push_q(&target, &obs.heightmap, p2, k2).unwrap());
    assert!(
        (v2 - best2).abs() > 1e-6,
        "the value followed the online net"
    );
}

#[test]
fn each_methods_reward_and_target_rule_on_hand_built_transitions() {
    use pushgrasp::learn::Method::{Ours, OursPushReward, Vpg};
    use pushgrasp::outcome::PrimitiveKind::{Grasp, Push};
    use pushgrasp_nets::learn::trainer::label_for;
    let g = 0.5;
    // (method, primitive, held, changed, V(s′)) → (label, reward, success)
    let cases = [
        (Ours, Grasp, true, true, Some(0.8), (1.0, 1.0, true)),
        (Ours, Grasp, false, true, Some(0.8), (0.0, 0.0, false)),
        (Ours, Push, false, true, Some(0.8), (0.4, 0.0, true)),
        (Ours, Push, false, false, Some(0.8), (0.0, 0.0, false)),
        (Ours, Push, false, true, Some(3.0), (0.5, 0.0, true)), // V clamped to 1
        (Ours, Push, false, true, None, (0.0, 0.0, true)),      // the scene ended
        (
            OursPushReward,
            Push,
            false,
            true,
            Some(0.8),
            (0.9, 0.5, true),
        ),
        (
            OursPushReward,
            Push,
            false,
            false,
            Some(0.8),
            (0.0, 0.0, false),
        ),
        (
            OursPushReward,
            Grasp,
            true,
            true,
            Some(0.8),
            (1.0, 1.0, true),
        ),
        (Vpg, Grasp, true, true, Some(0.8), (1.4, 1.0, true)),
        (Vpg, Grasp, false, true, Some(0.8), (0.4, 0.0, false)),
        (Vpg, Push, false, true, Some(0.8), (0.9, 0.5, true)),
        (Vpg, Push, false, false, Some(0.8), (0.0, 0.0, false)),
        (Vpg, Push, false, true, Some(5.0), (1.5, 0.5, true)), // V clamped to 1 / (1 − γ)
    ];
    for (m, p, held, changed, v, want) in cases {
        let got = label_for(m, p, held, changed, g, v);
        assert!(
            (got.0 - want.0).abs() < 1e-6 && got.1 == want.1 && got.2 == want.2,
            "{m:?} {p:?} held {held} changed {changed} V {v:?}: {got:?}, expected {want:?}"
        );
    }
}

#[test]
fn vpg_trains_top_down_grasps_and_resumes_bitwise() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = config_file(dir.path());
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    let s = train_method("vpg", &cfg, &a, 6, false);
    assert_eq!(s["method"], "vpg");
    let log = read_log(&a).unwrap();
    assert!(log
        .iter()
        .any(|l| matches!(l.act, pushgrasp::policy::Action::GraspTopDown { .. })));
    let meta = pushgrasp::policy::spec::read_meta(&a.join("final.ot")).unwrap();
    assert_eq!(meta.spec.architecture, pushgrasp::policy::Architecture::Vpg);
    // ... and VPG its published one (a change is a change).
    assert_eq!(meta.training.as_ref().unwrap().lost_push_pixels, 0);
    train_method("vpg", &cfg, &b, 3, false);
    train_method("vpg", &cfg, &b, 6, true);
    assert_eq!(timeless(&log), timeless(&read_log(&b).unwrap()));
    assert_same_weights(&a.join("final.ot"), &b.join("final.ot"));
}

/// One thread, and the observation of a seeded 3-block scene with its grasp candidates removed
/// (a policy on it can only push).
fn pushes_only() -> (Config, pushgrasp::policy::Observation) {
    let cfg = Config {
        threads: 1,
        ..Default::default()
    };
    let mut env = Env::new(&cfg, Seeds::new(8)).unwrap();
    env.reset(&pushgrasp::env::SceneSpec::Random {
        set: ShapeSet::Train,
        n: 3,
    })
    .unwrap();
    let mut obs = env.observe().unwrap();
    obs.candidates.clear();
    (cfg, obs)
}

#[test]
fn a_trained_policy_in_evaluation_does_not_repeat_a_push_that_changed_nothing() {
    use pushgrasp::outcome::{OutcomeKind, PrimitiveKind, StepOutcome};
    use pushgrasp::policy::{Action, Policy};
    use pushgrasp_nets::policy::learned::QPolicy;
    let (cfg, obs) = pushes_only();
    let nets = with_random_push_head(4);
    let mut p = QPolicy::new(
        nets,
        cfg.workspace.centre(),
        0.0,
        Seeds::new(1).stream("x"),
        "m",
    );
    p.avoid_repeats = true;
    let first = p.decide(&obs).action;
    let Action::Push { pixel, rotation } = first else {
        panic!("expected a push, got {first:?}")
    };
    let futile = StepOutcome {
        primitive: PrimitiveKind::Push,
        grasped: None,
        held_at_bin: None,
        changed: false,
        changed_pixels: 0,
        vanished_pixels: 0,
        kind: OutcomeKind::Executed,
        detail: None,
        ticks: 1,
        binned: vec![],
        gone: vec![],
        objects_left: 3,
    };
    p.outcome(&obs, &first, &futile);
    let second = p.decide(&obs).action;
    let Action::Push {
        pixel: p2,
        rotation: r2,
    } = second
    else {
        panic!("expected a push, got {second:?}")
    };
    assert!(
        r2 != rotation || p2.0.abs_diff(pixel.0) > 10 || p2.1.abs_diff(pixel.1) > 10,
        "the same push again: {first:?} then {second:?}"
    );
    // A change of the scene forgets it: the first push is the best again.
    p.outcome(
        &obs,
        &second,
        &StepOutcome {
            changed: true,
            ..futile
        },
    );
    assert_eq!(p.decide(&obs).action, first);
}

#[test]
fn the_grasp_scorers_layers_step_at_their_own_rate() {
    // The same gradient on a trunk variable and a layer variable of the grasp net: the layer
    // moves by its own rate, the trunk by the common one; the push net is not in the group.
    let vs = tch::nn::VarStore::new(tch::Device::Cpu);
    let root = vs.root();
    let trunk = (&root / "grasp" / "color").zeros("w", &[2]);
    let layer = (&root / "grasp" / "fc1").zeros("w", &[2]);
    let push = (&root / "push").zeros("w", &[2]);
    let p = pushgrasp::policy::params::PolicyConfig {
        momentum: 0.0,
        weight_decay: 0.0,
        ..Default::default()
    };
    let mut opt = grasp_optimiser(&p, "grasp.");
    opt.zero_grad(&vs);
    (trunk.sum(tch::Kind::Float) + layer.sum(tch::Kind::Float) + push.sum(tch::Kind::Float))
        .backward();
    opt.step(&vs);
    let at = |t: &tch::Tensor| t.double_value(&[0]);
    assert!(
        (at(&trunk) + p.learning_rate).abs() < 1e-9,
        "{}",
        at(&trunk)
    );
    assert!(
        (at(&layer) + p.grasp_head_learning_rate).abs() < 1e-9,
        "{}",
        at(&layer)
    );
    assert_eq!(at(&push), 0.0);
    assert!(p.grasp_head_learning_rate > p.learning_rate, "the default");
}

#[test]
fn an_exploring_push_goes_to_the_push_nets_best_when_asked() {
    use pushgrasp::learn::PushExplore;
    use pushgrasp::policy::{Action, Policy};
    use pushgrasp_nets::policy::learned::QPolicy;
    let (cfg, obs) = pushes_only();
    let policy = |nets: Nets, epsilon: f64| {
        let mut p = QPolicy::new(
            nets,
            cfg.workspace.centre(),
            epsilon,
            Seeds::new(1).stream("x"),
            "m",
        );
        p.push_explore = PushExplore::Best;
        p
    };
    let greedy = policy(with_random_push_head(4), 0.0).decide(&obs).action;
    let mut explorer = policy(with_random_push_head(4), 1.0);
    for _ in 0..3 {
        assert_eq!(explorer.decide(&obs).action, greedy);
        assert!(
            explorer.last.as_ref().unwrap().1,
            "the decision did not explore"
        );
    }
    // A fresh push head is zero everywhere: every allowed push ties, and one is drawn.
    let mut fresh = policy(Nets::new(spec_of(&cfg), 5).unwrap(), 1.0);
    let mut picks = Vec::new();
    for _ in 0..4 {
        let action = fresh.decide(&obs).action;
        let Action::Push { pixel, .. } = action else {
            panic!("expected a push, got {action:?}")
        };
        let q = &fresh.last.as_ref().unwrap().0;
        assert!(
            q.push_mask[pixel.0 * q.cols + pixel.1],
            "{action:?} outside the band"
        );
        picks.push(format!("{action:?}"));
    }
    picks.dedup();
    assert!(picks.len() > 1, "the same tied push every time: {picks:?}");
}
