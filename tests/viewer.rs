//! The viewer log (`--rerun FILE.rrd`): a build without the `rerun` feature refuses it by
//! name; a build with it writes a recording for eval, control and train, and the records of a
//! run are the same with and without it. (`cargo test --release --features rerun --test
//! viewer` runs the second half; CI builds the default features.)

use pushgrasp::viewer::Viewer;
use std::path::Path;

#[cfg(feature = "rerun")]
mod common;

#[cfg(not(feature = "rerun"))]
#[test]
fn without_the_feature_rerun_is_refused_by_name() {
    let e = Viewer::create(Path::new("/tmp/never-written.rrd"), "test").unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("--features rerun"), "{msg}");
    assert!(!Path::new("/tmp/never-written.rrd").exists());
}

#[cfg(feature = "rerun")]
mod with_the_feature {
    use super::*;
    use pushgrasp::config::Config;
    use pushgrasp::eval::{run_eval, EvalOptions};

    fn two_blocks(out: &Path, viewer: Option<Viewer>) -> EvalOptions {
        EvalOptions {
            viewer,
            ..common::geometric(common::two_blocks(), 1, out.into())
        }
    }

    /// A recording that rerun can open: its stream header and more than a few frames' worth.
    fn assert_recording(path: &Path, min_bytes: u64) {
        let bytes = std::fs::read(path).unwrap();
        assert!(
            bytes.starts_with(b"RRF"),
            "{} has no rrd header",
            path.display()
        );
        assert!(
            bytes.len() as u64 >= min_bytes,
            "{}: only {} bytes",
            path.display(),
            bytes.len()
        );
    }

    #[test]
    fn eval_writes_a_recording_and_the_same_records() {
        let tmp = tempfile::tempdir().unwrap();
        let cfg = Config::default();
        let none = |_: usize, _: usize| {};
        let plain = run_eval(&cfg, &two_blocks(&tmp.path().join("a"), None), &none).unwrap();
        let rrd = tmp.path().join("eval.rrd");
        let v = Viewer::create(&rrd, "test").unwrap();
        let seen = run_eval(
            &cfg,
            &two_blocks(&tmp.path().join("b"), Some(v.clone())),
            &none,
        )
        .unwrap();
        v.flush().unwrap();
        drop(v);
        assert_eq!(plain.metrics, seen.metrics);
        assert_eq!(plain.trials, seen.trials);
        let read = |d: &str| {
            std::fs::read_to_string(tmp.path().join(d).join("trials/trial_00000.json")).unwrap()
        };
        assert_eq!(read("a"), read("b"), "the viewer changed the trial");
        // Two cameras' images per decision and the bodies over time: well over 100 kB, with
        // every kind of entity under the trial's scope.
        assert_recording(&rrd, 100_000);
        let bytes = std::fs::read(&rrd).unwrap();
        for entity in [
            "trial_00000/world/robot/link_00",
            "trial_00000/world/objects/",
            "trial_00000/world/camera_0/rgb",
            "trial_00000/world/camera_1/depth",
            "trial_00000/world/cloud",
            "trial_00000/heightmap/color",
            "trial_00000/world/candidates",
            "trial_00000/world/chosen",
            "trial_00000/log",
        ] {
            assert!(
                bytes.windows(entity.len()).any(|w| w == entity.as_bytes()),
                "no {entity} in the recording"
            );
        }
    }

    #[test]
    fn control_writes_a_recording_with_the_same_trajectory() {
        use pushgrasp::control::DecisionMode;
        use pushgrasp::scripted::{run_control, ControlRun};
        let tmp = tempfile::tempdir().unwrap();
        let cfg = Config::default();
        let run = |viewer| ControlRun {
            ticks: 3000,
            objects: 3,
            mode: DecisionMode::Inline,
            viewer,
        };
        let plain = run_control(&cfg, &run(None), &|_, _| {}).unwrap();
        let rrd = tmp.path().join("control.rrd");
        let v = Viewer::create(&rrd, "test").unwrap();
        let seen = run_control(&cfg, &run(Some(v.clone())), &|_, _| {}).unwrap();
        drop(v);
        assert_eq!(plain.trajectory_hash, seen.trajectory_hash);
        assert_recording(&rrd, 10_000);
    }
}
