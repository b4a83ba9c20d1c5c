//! The scripted control run is bitwise deterministic: same seed → same joint trajectory bits.

fn run(seed: &str) -> serde_json::Value {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pushgrasp"))
        .args(["control", "--hz", "1000", "--seconds", "6", "--objects", "5", "--seed", seed, "--json"])
        .output()
        .expect("run pushgrasp");
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let text = String::from_utf8(out.stdout).unwrap();
    serde_json::from_str(text.lines().last().expect("a JSON line")).unwrap()
}

#[test]
fn the_scripted_control_run_is_bitwise_deterministic() {
    let a = run("3");
    let b = run("3");
    assert_eq!(a["ticks"], 6000);
    assert_eq!(a["trajectory_hash"], b["trajectory_hash"], "same seed, different joint trajectories");
    assert_eq!(a["outcomes"], b["outcomes"]);
    assert!(a["decisions"].as_u64().unwrap() >= 1, "{a}");
    let c = run("4");
    assert_ne!(a["trajectory_hash"], c["trajectory_hash"], "different seeds, same trajectory");
    for key in ["deadline_misses", "tick_us_p50", "tick_us_p99", "tick_us_p999", "tick_us_max", "servo_us_p99"] {
        assert!(a.get(key).is_some(), "missing {key}");
    }
}
