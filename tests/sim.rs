//! The simulated tabletop: resting heights, settling, determinism, snapshots, divergence,
//! fall-off, the YCB objects' sizes and decomposed concave objects.

use nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use pushgrasp::config::Config;
use pushgrasp::rng::Seeds;
use pushgrasp::sim::objects::{catalogue, Collision, Decomposition, ObjectModel, YCB_OBJECTS};
use pushgrasp::sim::{scene, ShapeSet, World};
use pushgrasp::Error;
use std::sync::Arc;

fn at(x: f64, y: f64, z: f64) -> Isometry3<f64> {
    Isometry3::translation(x, y, z)
}

const WHITE: [f32; 3] = [1.0, 1.0, 1.0];

#[test]
fn a_5cm_cube_rests_at_half_its_height() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    let cube = Arc::new(ObjectModel::cuboid("cube5", 0.05, 0.05, 0.05, 0.075));
    let id = world.add(cube, &at(-0.5, 0.0, 0.1), WHITE).unwrap();
    let s = world.settle().unwrap();
    assert!(s.settled, "{s:?}");
    let z = world.pose(id).unwrap().translation.vector.z;
    assert!((z - 0.025).abs() < 0.001, "cube rests at z = {z}");
    assert!((world.time() - world.tick() as f64 * 0.001).abs() == 0.0);
}

#[test]
fn a_settled_30_object_scene_is_at_rest_above_the_table() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    let r = scene::random_clutter(&mut world, ShapeSet::Test, 30, &Seeds::new(3), &cfg).unwrap();
    assert!(r.settled, "{r:?}");
    assert_eq!(world.len() + r.fallen, 30);
    for (id, o) in world.objects() {
        let (v, w) = world.velocity(id).unwrap();
        assert!(
            v.norm() < cfg.sim.settle.linear_m_s * 2.0
                && w.norm() < cfg.sim.settle.angular_rad_s * 2.0,
            "{} moving: {v} {w}",
            o.model.name
        );
        // The lowest mesh vertex (a compound's AABB is conservative when rotated).
        let pose = world.pose(id).unwrap();
        let low = o
            .model
            .mesh
            .vertices
            .iter()
            .map(|v| (pose * nalgebra::Point3::from(*v)).z)
            .fold(f64::INFINITY, f64::min);
        assert!(low > -0.003, "{} below the table: {low}", o.model.name);
    }
}

fn scene_hash(seed: u64) -> String {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    scene::random_clutter(&mut world, ShapeSet::Train, 10, &Seeds::new(seed), &cfg)
        .unwrap()
        .state_hash
}

#[test]
fn same_seed_same_state_hash_in_process_and_across_processes() {
    let a = scene_hash(0);
    assert_eq!(a, scene_hash(0), "two runs in one process differ");
    assert_ne!(a, scene_hash(1), "different seeds gave the same scene");
    let run = || {
        let out = std::process::Command::new(env!("CARGO_BIN_EXE_pushgrasp"))
            .args([
                "scene",
                "--set",
                "train",
                "--objects",
                "10",
                "--seed",
                "0",
                "--json",
            ])
            .output()
            .expect("run pushgrasp");
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let last = text.lines().last().expect("a JSON line").to_string();
        let v: serde_json::Value = serde_json::from_str(&last).unwrap();
        for key in [
            "objects_in_workspace",
            "skipped",
            "settle_ticks",
            "sim_seconds",
            "state_hash",
        ] {
            assert!(v.get(key).is_some(), "missing {key} in {last}");
        }
        v["state_hash"].as_str().unwrap().to_string()
    };
    let p1 = run();
    assert_eq!(p1, run(), "two processes differ");
    assert_eq!(p1, a, "the CLI and the library differ");
}

#[test]
fn restoring_a_snapshot_twice_gives_bitwise_the_same_future() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    for d in scene::plan_drops(ShapeSet::Test, 8, &Seeds::new(5), &cfg).unwrap() {
        scene::add_drop(&mut world, &d, &cfg).unwrap();
        world.step(30).unwrap();
    }
    // Mid-fall, with contacts: the hard case.
    let snap = world.snapshot().unwrap();
    let run = |world: &mut World| {
        world.restore(&snap).unwrap();
        assert_eq!(world.tick(), snap.tick());
        world.step(400).unwrap();
        let bits: Vec<Vec<u64>> = world
            .objects()
            .map(|(id, _)| world.body_state(id).unwrap().bits())
            .collect();
        (bits, world.state_hash().unwrap(), world.tick())
    };
    let first = run(&mut world);
    let second = run(&mut world);
    assert_eq!(first, second);
    // A restored world starts exactly where the snapshot was taken.
    world.restore(&snap).unwrap();
    let again = world.snapshot().unwrap();
    world.restore(&again).unwrap();
    assert_eq!(run(&mut world), first);
}

#[test]
fn a_non_finite_or_exploding_body_is_reported_not_ignored() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    let cube = catalogue("cube", &cfg.sim.hacd).unwrap().unwrap();
    let _a = world
        .add(cube.clone(), &at(-0.5, 0.0, 0.02), WHITE)
        .unwrap();
    let b = world
        .add(cube.clone(), &at(-0.4, 0.0, 0.02), WHITE)
        .unwrap();
    world.step(10).unwrap();
    world
        .set_velocity(b, Vector3::new(f64::NAN, 0.0, 0.0), Vector3::zeros())
        .unwrap();
    match world.step(5) {
        Err(Error::SimDiverged { tick, body, .. }) => {
            assert_eq!(body, b.0);
            assert_eq!(tick, 11);
        }
        other => panic!("expected SimDiverged, got {other:?}"),
    }
    let mut world = World::new(&cfg.sim).unwrap();
    let c = world.add(cube, &at(-0.5, 0.0, 0.02), WHITE).unwrap();
    world
        .set_velocity(c, Vector3::new(0.0, 0.0, 500.0), Vector3::zeros())
        .unwrap();
    assert!(matches!(world.step(1), Err(Error::SimDiverged { body, .. }) if body == c.0));
    // A non-finite pose is refused up front.
    let bad = Isometry3::from_parts(
        Translation3::new(f64::NAN, 0.0, 0.0),
        UnitQuaternion::identity(),
    );
    assert!(world
        .add(
            catalogue("cube", &cfg.sim.hacd).unwrap().unwrap(),
            &bad,
            WHITE
        )
        .is_err());
}

#[test]
fn bodies_that_fall_off_the_table_are_removed_and_recorded() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    let cube = catalogue("cube", &cfg.sim.hacd).unwrap().unwrap();
    let keep = world
        .add(cube.clone(), &at(-0.5, 0.0, 0.05), WHITE)
        .unwrap();
    let off = world.add(cube.clone(), &at(0.7, 0.0, 0.05), WHITE).unwrap();
    let s = world.settle().unwrap();
    assert!(s.settled);
    assert_eq!(world.len(), 1);
    assert!(world.pose(keep).is_ok());
    assert!(world.pose(off).is_err());
    assert_eq!(world.removals().len(), 1);
    assert_eq!(world.removals()[0].id, off);
    world
        .remove(keep, pushgrasp::sim::world::RemovalReason::TakenOut)
        .unwrap();
    assert!(world.is_empty());
    assert_eq!(
        world.removals()[1].reason,
        pushgrasp::sim::world::RemovalReason::TakenOut
    );
}

#[test]
fn ycb_objects_match_their_listed_dimensions_and_concave_ones_are_decomposed() {
    let cfg = Config::default();
    // Listed full sizes (x, y, z) in m; the mug's x includes its handle, so only y and z count.
    let listed: [(&str, [f64; 3]); 12] = [
        ("001_chips_can", [0.075, 0.075, 0.250]),
        ("003_cracker_box", [0.060, 0.158, 0.210]),
        ("004_sugar_box", [0.038, 0.089, 0.175]),
        ("005_tomato_soup_can", [0.066, 0.066, 0.101]),
        ("008_pudding_box", [0.035, 0.110, 0.089]),
        ("009_gelatin_box", [0.028, 0.085, 0.073]),
        ("015_peach", [0.059, 0.059, 0.059]),
        ("016_pear", [0.066, 0.066, 0.100]),
        ("024_bowl", [0.159, 0.159, 0.053]),
        ("025_mug", [f64::NAN, 0.080, 0.082]),
        ("029_plate", [0.258, 0.258, 0.024]),
        ("065_a_cups", [0.055, 0.055, 0.060]),
    ];
    let masses = [
        0.205, 0.411, 0.514, 0.349, 0.187, 0.097, 0.033, 0.049, 0.147, 0.118, 0.279, 0.013,
    ];
    for (((name, dims), mass), expected) in listed.iter().zip(masses).zip(YCB_OBJECTS) {
        assert_eq!(*name, expected);
        let m = catalogue(name, &cfg.sim.hacd).unwrap().unwrap();
        assert_eq!(m.mass, mass, "{name}");
        // Both the visual mesh and the physics shape, placed at the origin in Bullet.
        let mut world = World::new(&cfg.sim).unwrap();
        let id = world.add(m.clone(), &at(-0.5, 0.0, 0.5), WHITE).unwrap();
        let shape = world.extent(id).unwrap();
        let mesh = m.extent();
        for k in 0..3 {
            if dims[k].is_nan() {
                assert!(mesh[k] > 0.080, "{name} handle");
                continue;
            }
            assert!(
                (mesh[k] - dims[k]).abs() < 0.05 * dims[k],
                "{name} mesh axis {k}: {} vs {}",
                mesh[k],
                dims[k]
            );
            assert!(
                (shape[k] - dims[k]).abs() < 0.05 * dims[k],
                "{name} shape axis {k}: {} vs {}",
                shape[k],
                dims[k]
            );
        }
        let concave = matches!(*name, "024_bowl" | "025_mug" | "029_plate" | "065_a_cups");
        assert_eq!(m.decomposition == Decomposition::Hacd, concave, "{name}");
        if concave {
            assert!(
                matches!(&m.collision, Collision::Convex(parts) if parts.len() > 1),
                "{name} not decomposed"
            );
        }
    }
}

#[test]
fn concave_vessels_hold_a_small_sphere_dropped_into_them() {
    let cfg = Config::default();
    let ball = Arc::new(ObjectModel::sphere("ball", 0.01, 0.01));
    for (name, rim) in [
        ("024_bowl", 0.053),
        ("025_mug", 0.082),
        ("029_plate", 0.024),
        ("065_a_cups", 0.060),
    ] {
        let m = catalogue(name, &cfg.sim.hacd).unwrap().unwrap();
        let mut world = World::new(&cfg.sim).unwrap();
        let (lo, _) = m.mesh.aabb();
        let vessel = world.add(m, &at(-0.5, 0.0, -lo[2] + 0.001), WHITE).unwrap();
        world.settle().unwrap();
        let b = world.add(ball.clone(), &at(-0.5, 0.0, 0.3), WHITE).unwrap();
        assert!(world.settle().unwrap().settled, "{name}");
        let p = world.pose(b).unwrap().translation.vector;
        let v = world.pose(vessel).unwrap().translation.vector;
        assert!(
            (p.xy() - v.xy()).norm() < 0.05,
            "{name}: ball rolled away to {p}"
        );
        assert!(
            p.z < rim,
            "{name}: ball rests at z = {} above the rim {rim}: the inside is filled",
            p.z
        );
    }
}

#[test]
fn bench_sim_exports_every_drop_it_timed_for_another_simulator() {
    let cfg = Config::default();
    let tmp = tempfile::tempdir().unwrap();
    let path = tmp.path().join("work.json");
    let r = pushgrasp::bench::sim::steps_per_second(&cfg, 4, 0.5, 1, Some(&path)).unwrap();
    let d: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(d["format"], "pushgrasp-bench-sim");
    assert_eq!(d["steps"].as_u64(), Some(r.steps));
    let drops = d["drops"].as_array().unwrap();
    let interval = scene::drop_interval_ticks(&cfg, cfg.sim.dt_s);
    assert_eq!(drops.len() as u64, 4.min(r.steps.div_ceil(interval)));
    for (k, o) in drops.iter().enumerate() {
        assert_eq!(o["tick"].as_u64(), Some(k as u64 * interval), "{o}");
        assert!(o["mass_kg"].as_f64().unwrap() > 0.0);
        let c = o["collision"].as_object().unwrap();
        assert!(
            ["box", "cylinder", "sphere", "convex"]
                .iter()
                .any(|k| c.contains_key(*k)),
            "{c:?}"
        );
        let q: Vec<f64> = serde_json::from_value(o["orientation"].clone()).unwrap();
        let norm = q.iter().map(|v| v * v).sum::<f64>().sqrt();
        assert!((norm - 1.0).abs() < 1e-9);
    }
    let urdf = d["robot"]["urdf"].as_str().unwrap();
    assert!(std::path::Path::new(urdf).exists(), "{urdf}");
}

#[test]
fn objects_that_roll_out_while_a_scene_is_built_are_dropped_again() {
    // YCB seed 1 (the `scene --set ycb --objects 10 --seed 1` scene): 4 of the 10 roll or
    // bounce out of the workspace without the re-drops.
    let build = |rounds: usize| {
        let mut cfg = Config {
            seed: 1,
            ..Config::default()
        };
        cfg.scene.redrop_rounds = rounds;
        let mut world = World::new(&cfg.sim).unwrap();
        scene::random_clutter(&mut world, ShapeSet::Ycb, 10, &Seeds::new(cfg.seed), &cfg).unwrap()
    };
    let without = build(0);
    let with = build(3);
    assert_eq!(without.redropped, 0);
    assert!(without.objects_in_workspace < 10, "{without:?}");
    assert!(with.redropped > 0, "{with:?}");
    assert_eq!(with.objects_in_workspace, 10, "{with:?}");
    assert!(with.settled);
}
