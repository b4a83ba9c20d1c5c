//! `pushgrasp` hands the commands that run the Q-networks to `pushgrasp-nets` with the same
//! arguments and output, and `pushgrasp-nets` refuses a handover from a binary built from
//! other sources. (Needs both binaries: `cargo test --release` in the workspace builds them.)

use std::path::PathBuf;
use std::process::Command;

const NETS: &str = env!("CARGO_BIN_EXE_pushgrasp-nets");

fn face() -> PathBuf {
    let p = PathBuf::from(NETS).with_file_name("pushgrasp");
    assert!(
        p.is_file(),
        "{} is not built: run the workspace's tests (`cargo test --release` at its root)",
        p.display()
    );
    p
}

fn last_json(stdout: &[u8]) -> serde_json::Value {
    let text = String::from_utf8_lossy(stdout);
    serde_json::from_str(text.lines().last().expect("a JSON line")).unwrap()
}

#[test]
fn pushgrasp_hands_a_nets_command_over_with_its_arguments() {
    let args = [
        "bench",
        "nets",
        "--repeat",
        "1",
        "--candidates",
        "7",
        "--json",
    ];
    let o = Command::new(face()).args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = last_json(&o.stdout);
    assert_eq!(v["candidates"], 7, "{v}");
    assert!(v["push_forward_ms"].as_f64().unwrap() > 0.0, "{v}");
}

#[test]
fn a_handover_from_other_sources_is_refused() {
    let o = Command::new(NETS)
        .args(["bench", "nets", "--repeat", "1"])
        .env(pushgrasp_build_info::SOURCES_VAR, "0000000000000000")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(1), "{err}");
    assert!(
        err.contains("other sources") && err.contains("cargo build --release"),
        "{err}"
    );
}

#[test]
fn the_demo_runs_the_shipped_model_and_draws_each_trial() {
    let out = tempfile::tempdir().unwrap();
    let o = Command::new(face())
        .args(["demo", "--objects", "3", "--trials", "1", "--json", "--out"])
        .arg(out.path())
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let v = last_json(&o.stdout);
    let policy = v["policy"].as_str().unwrap();
    assert!(
        policy.starts_with("model:") && policy.ends_with("assets/models/ours.ot"),
        "{v}"
    );
    assert_eq!(v["n_trials"], 1, "{v}");
    assert_eq!(v["suite"], "random:test:3", "{v}");
    assert!(v["actions"].as_u64().unwrap() >= 1, "{v}");
    assert!(out.path().join("story/trial_00000.png").is_file());
}
