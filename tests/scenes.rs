//! Arrangement files: the project's JSON format and VPG's text format, errors that name the
//! file and line, user OBJ meshes.

use nalgebra::{Rotation3, Vector3};
use pushgrasp::config::Config;
use pushgrasp::rng::Seeds;
use pushgrasp::sim::objects::{catalogue, Decomposition, Source};
use pushgrasp::sim::scene::{self, SceneFile};
use pushgrasp::sim::{ShapeSet, World};
use std::path::Path;

fn write(dir: &Path, name: &str, text: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn own_format_round_trips() {
    let cfg = Config::default();
    let dir = tempfile::tempdir().unwrap();
    let mut world = World::new(&cfg.sim).unwrap();
    scene::random_clutter(&mut world, ShapeSet::Test, 10, &Seeds::new(11), &cfg).unwrap();
    let path = dir.path().join("scene.json");
    scene::write_scene(&world, &path).unwrap();
    let written = scene::scene_file(&world).unwrap();
    // The file parses back to exactly the same values (shortest round-trip floats).
    let parsed: SceneFile = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    assert_eq!(parsed, written);
    // Loading places every object where it was written.
    let arrangement = scene::load_arrangement(&path, dir.path(), &cfg).unwrap();
    assert_eq!(
        arrangement.skipped,
        written
            .objects
            .iter()
            .filter(|o| !cfg.workspace.contains_placement(o.position))
            .count()
    );
    let mut again = World::new(&cfg.sim).unwrap();
    let kept: Vec<_> = written
        .objects
        .iter()
        .filter(|o| cfg.workspace.contains_placement(o.position))
        .collect();
    for (p, spec) in arrangement.placements.iter().zip(&kept) {
        assert_eq!(Some(&p.model.name), spec.kind.as_ref());
        let id = again.add(p.model.clone(), &p.pose, p.color).unwrap();
        let pose = again.pose(id).unwrap();
        let t = pose.translation.vector;
        for k in 0..3 {
            assert!((t[k] - spec.position[k]).abs() < 1e-12);
        }
        let q = pose.rotation.quaternion();
        let dot = q.i * spec.orientation[0]
            + q.j * spec.orientation[1]
            + q.k * spec.orientation[2]
            + q.w * spec.orientation[3];
        assert!(dot.abs() > 1.0 - 1e-12);
    }
    // Written again, the re-placed scene matches the first file.
    let rewritten = scene::scene_file(&again).unwrap();
    assert_eq!(rewritten.objects.len(), kept.len());
    for (a, b) in rewritten.objects.iter().zip(&kept) {
        assert_eq!(a.kind, b.kind);
        assert_eq!(a.color, b.color);
    }
}

#[test]
fn a_vpg_case_loads_with_poses_as_written_and_skips_parked_objects() {
    let cfg = Config::default();
    let dir = tempfile::tempdir().unwrap();
    // A real OBJ in the mesh directory, and catalogue names as a fallback.
    let cube = catalogue("cube", &cfg.sim.hacd).unwrap().unwrap();
    cube.mesh.write_obj(&dir.path().join("0.obj")).unwrap();
    let text = "\
0.obj 0.3 0.4 0.5 -0.5 0.1 0.03 0.1 0.2 1.5
cylinder.obj 0.9 0.1 0.1 -0.45 -0.1 0.025 0 0 0

cuboid.obj 0.1 0.9 0.1 -0.5 0 -1.5 0 0 0
";
    let path = write(dir.path(), "case.txt", text);
    let a = scene::load_arrangement(&path, dir.path(), &cfg).unwrap();
    assert_eq!(a.placements.len(), 2);
    assert_eq!(
        a.skipped, 1,
        "the object parked outside the workspace is skipped and counted"
    );
    let p = &a.placements[0];
    assert!(matches!(&p.model.source, Source::Mesh { .. }));
    assert_eq!(
        p.model.decomposition,
        Decomposition::None,
        "a cube mesh is convex"
    );
    assert_eq!(p.color, [0.3, 0.4, 0.5]);
    assert_eq!(p.pose.translation.vector, Vector3::new(-0.5, 0.1, 0.03));
    let r = Rotation3::from_axis_angle(&Vector3::x_axis(), 0.1)
        * Rotation3::from_axis_angle(&Vector3::y_axis(), 0.2)
        * Rotation3::from_axis_angle(&Vector3::z_axis(), 1.5);
    assert!(
        (p.pose.rotation.to_rotation_matrix().matrix() - r.matrix())
            .abs()
            .max()
            < 1e-12
    );
    assert_eq!(a.placements[1].model.name, "cylinder");
    // In the world, as written.
    let mut world = World::new(&cfg.sim).unwrap();
    let id = world.add(p.model.clone(), &p.pose, p.color).unwrap();
    let got = world.pose(id).unwrap();
    assert!((got.translation.vector - p.pose.translation.vector).norm() < 1e-12);
    assert!(got.rotation.angle_to(&p.pose.rotation) < 1e-9);
    let report = scene::place_and_settle(&mut World::new(&cfg.sim).unwrap(), &a, &cfg).unwrap();
    assert_eq!((report.objects, report.skipped), (2, 1));
}

#[test]
fn malformed_lines_are_errors_naming_file_and_line() {
    let cfg = Config::default();
    let dir = tempfile::tempdir().unwrap();
    let good = "cube.obj 0.1 0.2 0.3 -0.5 0 0.02 0 0 0\n";
    for (name, bad, needle) in [
        (
            "missing.txt",
            "cube.obj 0.1 0.2 0.3 -0.5 0 0.02 0 0\n",
            "expected 10 fields",
        ),
        (
            "number.txt",
            "cube.obj 0.1 0.2 0.3 -0.5 zero 0.02 0 0 0\n",
            "'zero'",
        ),
        (
            "nan.txt",
            "cube.obj 0.1 0.2 0.3 -0.5 NaN 0.02 0 0 0\n",
            "not a finite number",
        ),
        (
            "mesh.txt",
            "teapot.obj 0.1 0.2 0.3 -0.5 0 0.02 0 0 0\n",
            "unknown mesh 'teapot.obj'",
        ),
    ] {
        let path = write(dir.path(), name, &format!("{good}{bad}"));
        let e = scene::load_arrangement(&path, dir.path(), &cfg)
            .unwrap_err()
            .to_string();
        assert!(e.contains(&format!("{}:2:", path.display())), "{e}");
        assert!(e.contains(needle), "{e}");
    }
    for name in ["empty.txt", "empty.json"] {
        let path = write(dir.path(), name, "  \n");
        let e = scene::load_arrangement(&path, dir.path(), &cfg)
            .unwrap_err()
            .to_string();
        assert!(e.contains("empty") && e.contains(name), "{e}");
    }
    let path = write(dir.path(), "syntax.json", "{\n \"format\": \"pushgrasp-scene\",\n \"version\": 1,\n \"objects\": [ {\"kind\": \"cube\",, } ]\n}\n");
    let e = scene::load_arrangement(&path, dir.path(), &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("syntax.json:4:"), "{e}");
    let path = write(
        dir.path(),
        "unknown.json",
        r#"{"format":"pushgrasp-scene","version":1,"objects":[{"kind":"cube","colour":[1,1,1],"position":[-0.5,0,0.1],"orientation":[0,0,0,1]}]}"#,
    );
    let e = scene::load_arrangement(&path, dir.path(), &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("unknown field") && e.contains("colour"), "{e}");
    let path = write(
        dir.path(),
        "kind.json",
        r#"{"format":"pushgrasp-scene","version":1,"objects":[{"kind":"teapot","color":[1,1,1],"position":[-0.5,0,0.1],"orientation":[0,0,0,1]}]}"#,
    );
    let e = scene::load_arrangement(&path, dir.path(), &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("objects[0]") && e.contains("teapot"), "{e}");
    let path = write(dir.path(), "case.yaml", "x");
    assert!(scene::load_arrangement(&path, dir.path(), &cfg)
        .unwrap_err()
        .to_string()
        .contains("extension"));
}

#[test]
fn user_meshes_load_scaled_and_concave_ones_are_decomposed() {
    let cfg = Config::default();
    let dir = tempfile::tempdir().unwrap();
    let bowl = catalogue("024_bowl", &cfg.sim.hacd).unwrap().unwrap();
    bowl.mesh.write_obj(&dir.path().join("bowl.obj")).unwrap();
    let text = r#"{"format":"pushgrasp-scene","version":1,"objects":[
        {"mesh":"bowl.obj","scale":0.5,"mass_kg":0.1,"color":[1,1,1],"position":[-0.5,0,0.05],"orientation":[0,0,0,1]}]}"#;
    let path = write(dir.path(), "bowl.json", text);
    let a = scene::load_arrangement(&path, dir.path(), &cfg).unwrap();
    let m = &a.placements[0].model;
    assert_eq!(m.decomposition, Decomposition::Hacd);
    assert!((m.extent()[0] - 0.159 * 0.5).abs() < 1e-6);
    assert_eq!(m.mass, 0.1);
    // A broken OBJ names the file.
    write(dir.path(), "broken.obj", "v 0 0 0\nf 1 2 3\n");
    let text = r#"{"format":"pushgrasp-scene","version":1,"objects":[{"mesh":"broken.obj","color":[1,1,1],"position":[-0.5,0,0.05],"orientation":[0,0,0,1]}]}"#;
    let path = write(dir.path(), "broken.json", text);
    let e = scene::load_arrangement(&path, dir.path(), &cfg)
        .unwrap_err()
        .to_string();
    assert!(e.contains("broken.obj"), "{e}");
}

// --- Placement that keeps an arrangement ------------------------------------------------------

fn data(path: &str) -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(path)
}

/// Loads a VPG-format file against VPG's meshes and settles it; (arrangement, report, world).
fn settle_vpg(
    file: &Path,
    cfg: &Config,
) -> pushgrasp::Result<(scene::Arrangement, scene::SceneReport, World)> {
    let a = scene::load_arrangement(file, &data("vpg-blocks"), cfg)?;
    let mut world = World::new(&cfg.sim)?;
    let r = scene::place_and_settle(&mut world, &a, cfg)?;
    Ok((a, r, world))
}

#[test]
fn touching_vpg_blocks_settle_where_they_are_listed() {
    let cfg = Config::default();
    let mut files: Vec<_> = std::fs::read_dir(data("vpg-arrangements"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "txt"))
        .collect();
    files.sort();
    assert!(files.len() >= 8, "{files:?}");
    for f in &files {
        let (a, r, world) = settle_vpg(f, &cfg).unwrap();
        let name = f.file_name().unwrap().to_string_lossy();
        assert!(r.settled, "{name}: {r:?}");
        assert_eq!(r.objects_in_workspace, a.placements.len(), "{name}: {r:?}");
        assert_eq!(
            world.len(),
            a.placements.len(),
            "{name}: an object was lost"
        );
        assert!(
            r.max_displacement_mm <= 3.0 && r.max_rotation_deg <= 3.0,
            "{name}: moved {:.2} mm / {:.2}°",
            r.max_displacement_mm,
            r.max_rotation_deg
        );
        assert!(
            r.corrections.iter().all(|c| c.depth_mm < 1.0),
            "{name}: {:?}",
            r.corrections
        );
    }
}

#[test]
fn objects_listed_inside_the_table_or_each_other_come_out_without_flying() {
    let cfg = Config::default();
    let dir = tempfile::tempdir().unwrap();
    // A cube 20 mm inside the table, two cubes at the same place, a tall block 20 mm deep.
    let path = write(
        dir.path(),
        "deep.txt",
        "4.obj 0.3 0.5 0.7 -0.5 0.0 0.005 0 0 0\n\
         4.obj 0.3 0.5 0.7 -0.4 0.1 0.026 0 0 0\n\
         4.obj 0.9 0.5 0.1 -0.4 0.1 0.026 0 0 0\n\
         6.obj 0.9 0.5 0.1 -0.6 -0.1 0.03 0 0 0\n",
    );
    let (a, r, world) = settle_vpg(&path, &cfg).unwrap();
    assert_eq!(world.len(), 4, "{r:?}");
    assert_eq!(r.objects_in_workspace, 4);
    assert!(r.max_displacement_mm < 3.0, "{r:?}");
    let origins: Vec<&str> = r.corrections.iter().map(|c| c.origin.as_str()).collect();
    for line in ["line 1", "line 4"] {
        assert!(origins.contains(&line), "{line} not reported: {origins:?}");
    }
    let first = r.corrections.iter().find(|c| c.origin == "line 1").unwrap();
    assert!(
        (first.depth_mm - 20.0).abs() < 1.0 && first.against == "table",
        "{first:?}"
    );
    // The cube that was inside the table rests on it, where it was listed.
    let (id, _) = world.objects().next().unwrap();
    let p = world.pose(id).unwrap();
    assert!((p.translation.z - 0.025).abs() < 0.002, "{p:?}");
    assert!(
        (p.translation.vector - a.placements[0].pose.translation.vector)
            .xy()
            .norm()
            < 0.003
    );
    // Strict: an error naming the objects.
    let strict = Config {
        scene: pushgrasp::config::SceneConfig {
            strict: true,
            ..Default::default()
        },
        ..Config::default()
    };
    let e = match settle_vpg(&path, &strict) {
        Ok(_) => panic!("--strict accepted overlapping objects"),
        Err(e) => e.to_string(),
    };
    assert!(
        e.contains("line 1") && e.contains("line 4") && e.contains("table"),
        "{e}"
    );
}

#[test]
fn convex_meshes_get_one_hull_and_concave_ones_hacd() {
    let cfg = Config::default();
    let dir = data("vpg-blocks");
    for (name, convex) in [
        ("0.obj", true),
        ("1.obj", false),
        ("4.obj", true),
        ("8.obj", true),
    ] {
        let m =
            pushgrasp::sim::ObjectModel::from_obj(&dir.join(name), 1.0, None, 600.0, &cfg.sim.hacd)
                .unwrap();
        let want = if convex {
            Decomposition::None
        } else {
            Decomposition::Hacd
        };
        assert_eq!(m.decomposition, want, "{name}");
    }
}

#[test]
fn every_drop_starts_with_its_whole_footprint_inside_the_workspace() {
    let cfg = Config::default();
    let ws = cfg.workspace;
    // The blocks of the random suites reach less than the configured inset, so their scenes
    // are the ones the inset alone makes; the YCB plate (26 cm across) reaches farther.
    for set in [ShapeSet::Train, ShapeSet::Test] {
        for name in set.names() {
            let m = scene::model(name, &cfg).unwrap();
            assert_eq!(
                scene::drop_reach(&m, &cfg),
                cfg.scene.drop_inset_m,
                "{name}"
            );
        }
    }
    let plate = scene::model("029_plate", &cfg).unwrap();
    assert!(scene::drop_reach(&plate, &cfg) > 0.12);
    for seed in 0..20 {
        for d in scene::plan_drops(ShapeSet::Ycb, 10, &Seeds::new(seed), &cfg).unwrap() {
            let r = Rotation3::from(d.rotation);
            for v in &d.model.mesh.vertices {
                let p = r * Vector3::from(*v);
                let (x, y) = (d.xy[0] + p.x, d.xy[1] + p.y);
                assert!(
                    ws.contains_xy([x, y, 0.0]),
                    "seed {seed}: {} reaches ({x:.3}, {y:.3}), outside the workspace",
                    d.model.name
                );
            }
        }
    }
}
