//! The scripted control run is bitwise deterministic: same seed → same joint trajectory bits.

fn run(seed: &str) -> serde_json::Value {
    run_with(seed, "6", false)
}

fn run_with(seed: &str, seconds: &str, realtime: bool) -> serde_json::Value {
    let mut args = vec![
        "control",
        "--hz",
        "1000",
        "--seconds",
        seconds,
        "--objects",
        "5",
        "--seed",
        seed,
        "--json",
    ];
    if realtime {
        args.push("--realtime");
    }
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pushgrasp"))
        .args(&args)
        .output()
        .expect("run pushgrasp");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let text = String::from_utf8(out.stdout).unwrap();
    serde_json::from_str(text.lines().last().expect("a JSON line")).unwrap()
}

#[test]
fn the_scripted_control_run_is_bitwise_deterministic() {
    let a = run("3");
    let b = run("3");
    assert_eq!(a["ticks"], 6000);
    assert_eq!(
        a["trajectory_hash"], b["trajectory_hash"],
        "same seed, different joint trajectories"
    );
    assert_eq!(a["outcomes"], b["outcomes"]);
    assert!(a["decisions"].as_u64().unwrap() >= 1, "{a}");
    let c = run("4");
    assert_ne!(
        a["trajectory_hash"], c["trajectory_hash"],
        "different seeds, same trajectory"
    );
    for key in [
        "deadline_misses",
        "tick_us_p50",
        "tick_us_p99",
        "tick_us_p999",
        "tick_us_max",
        "servo_us_p99",
    ] {
        assert!(a.get(key).is_some(), "missing {key}");
    }
}

#[test]
fn real_time_pacing_does_not_change_the_trajectory() {
    // Decisions run on a worker thread while the arm holds; what is commanded is the same.
    let sim = run_with("5", "3", false);
    let rt = run_with("5", "3", true);
    assert_eq!(rt["realtime"], true);
    assert!(rt["jitter_us_p99"].is_number());
    if rt["late_decisions"] == 0 {
        assert_eq!(sim["trajectory_hash"], rt["trajectory_hash"]);
    }
}
