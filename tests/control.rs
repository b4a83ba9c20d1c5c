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

// --- The control loop as a library type -------------------------------------------------------

use pushgrasp::config::Config;
use pushgrasp::control::{Controller, DecisionMode};
use pushgrasp::scripted::{run_control, ControlRun};

fn scripted(mode: DecisionMode, seed: u64) -> pushgrasp::scripted::ControlReport {
    let cfg = Config {
        seed,
        ..Config::default()
    };
    let run = ControlRun {
        ticks: 4000,
        objects: 4,
        mode,
        viewer: None,
    };
    run_control(&cfg, &run, &|_, _| {}).expect("scripted run")
}

#[test]
fn decisions_on_the_worker_thread_give_the_inline_trajectory() {
    let inline = scripted(DecisionMode::Inline, 2);
    let worker = scripted(DecisionMode::Worker, 2);
    assert!(inline.decisions >= 1, "{inline:?}");
    assert_eq!(inline.ticks, 4000);
    assert_eq!(inline.trajectory_hash, worker.trajectory_hash);
    assert_eq!(inline.outcomes, worker.outcomes);
    assert_eq!(
        (inline.decisions, worker.late_decisions),
        (worker.decisions, 0)
    );
}

#[test]
fn the_library_loop_is_the_one_the_control_command_runs() {
    // The same seeded run started from the command line and from the library.
    let cli = run_with("3", "4", false);
    let cfg = Config {
        seed: 3,
        ..Config::default()
    };
    let run = ControlRun {
        ticks: 4000,
        objects: 5,
        mode: DecisionMode::Inline,
        viewer: None,
    };
    let lib = run_control(&cfg, &run, &|_, _| {}).unwrap();
    assert_eq!(cli["trajectory_hash"], lib.trajectory_hash.as_str());
}

#[test]
fn an_eval_trial_is_the_same_whether_decisions_run_inline_or_on_the_worker() {
    use pushgrasp::env::SceneSpec;
    use pushgrasp::eval::run::run_trial;
    use pushgrasp::eval::suite::TrialSpec;
    use pushgrasp::sim::ShapeSet;
    let spec = TrialSpec {
        index: 0,
        label: "random:train:2".into(),
        scene: SceneSpec::Random {
            set: ShapeSet::Train,
            n: 2,
        },
    };
    let mut cfg = Config {
        seed: 4,
        ..Config::default()
    };
    let inline = run_trial("geometric", &spec, &cfg).unwrap();
    cfg.control.decision_mode = DecisionMode::Worker;
    let worker = run_trial("geometric", &spec, &cfg).unwrap();
    assert!(!inline.steps.is_empty());
    assert!(inline
        .steps
        .iter()
        .all(|s| s.latency_ticks == cfg.control.latency_ticks));
    assert_eq!(inline, worker);
}

// --- The servo tick allocates nothing -----------------------------------------------------------

mod counting {
    use std::alloc::{GlobalAlloc, Layout, System};
    use std::cell::Cell;

    thread_local! {
        static COUNTING: Cell<bool> = const { Cell::new(false) };
        static COUNT: Cell<u64> = const { Cell::new(0) };
    }

    /// Counts allocations made on a thread while it counts.
    pub struct Counting;

    unsafe impl GlobalAlloc for Counting {
        unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
            if COUNTING.with(Cell::get) {
                COUNT.with(|c| c.set(c.get() + 1));
            }
            System.alloc(layout)
        }
        unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
            System.dealloc(ptr, layout)
        }
    }

    /// Allocations `f` makes on this thread.
    pub fn allocations(f: impl FnOnce()) -> u64 {
        COUNT.with(|c| c.set(0));
        COUNTING.with(|c| c.set(true));
        f();
        COUNTING.with(|c| c.set(false));
        COUNT.with(Cell::get)
    }
}

#[global_allocator]
static ALLOC: counting::Counting = counting::Counting;

#[test]
fn the_servo_tick_allocates_nothing() {
    let cfg = Config::default();
    let (model, kin) = pushgrasp::plant::robot_setup(&cfg).unwrap();
    let mut world = pushgrasp::sim::World::new(&cfg.sim).unwrap();
    pushgrasp::sim::scene::random_clutter(
        &mut world,
        pushgrasp::sim::ShapeSet::Train,
        3,
        &pushgrasp::rng::Seeds::new(1),
        &cfg,
    )
    .unwrap();
    let plant = pushgrasp::plant::SimPlant::new(world, &model, &cfg, &cfg.robot.home).unwrap();
    let mut ctl = Controller::new(plant, kin, &cfg, &cfg.robot.home);
    ctl.stop_at = Some(10_000);
    ctl.enable_timing();
    // The counter sees this thread's allocations.
    let probe = counting::allocations(|| {
        std::hint::black_box(vec![0u8; 16]);
    });
    assert_eq!(probe, 1);
    ctl.hold(50).unwrap(); // first ticks size every buffer
    let target = ctl.commanded().to_vec();
    let n = counting::allocations(|| {
        for _ in 0..500 {
            ctl.servo_tick(&target).unwrap();
        }
        ctl.hold(500).unwrap();
    });
    assert_eq!(n, 0, "the servo tick allocated {n} times in 1000 ticks");
}

#[test]
fn the_arm_over_the_bin_is_out_of_every_camera_view_of_the_workspace() {
    // A grasp may end with the arm waiting over the bin (`control.home_after_grasp = false`):
    // the next decision's observation must be the one it would have with the arm at home.
    use pushgrasp::config::Config;
    use pushgrasp::plant::{robot_setup, SimPlant};
    use pushgrasp::rng::Seeds;
    let cfg = Config::default();
    let (model, kin) = robot_setup(&cfg).unwrap();
    let bin = pushgrasp::robot::reach::top_down(cfg.control.bin, 0.0);
    let q_bin = kin.ik(&bin, &kin.ik).expect("the bin pose is reachable");
    let cams = pushgrasp::perception::cameras(&cfg.perception).unwrap();
    let seen = |q: &[f64]| {
        let world = pushgrasp::bench::settled_scene(&cfg, 10).unwrap();
        let plant = SimPlant::new(world, &model, &cfg, q).unwrap();
        let seeds = Seeds::new(cfg.seed).child("observation", 0);
        pushgrasp::perception::observe(&plant.world, &cams, &cfg, &seeds).unwrap()
    };
    let (home, over_bin) = (seen(&cfg.robot.home), seen(&q_bin));
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<u32>>();
    let differ = |a: &[u32], b: &[u32]| a.iter().zip(b).filter(|(x, y)| x != y).count();
    let (h0, h1) = (
        bits(&home.heightmap.heights),
        bits(&over_bin.heightmap.heights),
    );
    assert_eq!(h0.len(), h1.len());
    let d = differ(&h0, &h1);
    assert_eq!(d, 0, "{d} heightmap cells differ with the arm over the bin");
    let c = (home.heightmap.colors.iter())
        .zip(&over_bin.heightmap.colors)
        .filter(|(a, b)| a != b)
        .count();
    assert_eq!(c, 0, "{c} colour cells differ with the arm over the bin");
    assert_eq!(
        home.cloud.points.len(),
        over_bin.cloud.points.len(),
        "cloud sizes"
    );
}
