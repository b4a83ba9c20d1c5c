//! What several integration tests share: small arrangement files and evaluation options.
#![allow(dead_code)] // each test crate uses its own part

use pushgrasp::eval::{EvalOptions, Suite};
use std::path::{Path, PathBuf};

/// Two arrangement files under `dir/cases`, each one object alone at the workspace centre (a
/// cube, a cylinder).
pub fn lone_cases(dir: &Path) -> PathBuf {
    let cases = dir.join("cases");
    std::fs::create_dir_all(&cases).unwrap();
    for (name, kind, z) in [
        ("cube.json", "cube", 0.021),
        ("cylinder.json", "cylinder", 0.026),
    ] {
        let text = format!(
            r#"{{"format":"pushgrasp-scene","version":1,"objects":[{{"kind":"{kind}","color":[0.8,0.3,0.2],"position":[-0.5,0.0,{z}],"orientation":[0,0,0,1]}}]}}"#
        );
        std::fs::write(cases.join(name), text).unwrap();
    }
    cases
}

/// Random clutter of two training blocks.
pub fn two_blocks() -> Suite {
    Suite::Random {
        shapes: pushgrasp::sim::ShapeSet::Train,
        objects: 2,
    }
}

/// The geometric policy on `suite`, `trials` per scene, one worker, no shards, nothing but
/// the records written to `out`.
pub fn geometric(suite: Suite, trials: usize, out: PathBuf) -> EvalOptions {
    EvalOptions {
        policy: "geometric".into(),
        suite,
        trials,
        workers: 1,
        shard: (1, 1),
        out,
        resume: false,
        force: false,
        mesh_dir: ".".into(),
        save_images: None,
        viewer: None,
        story: false,
    }
}
