//! The robot model and its kinematics: URDF loading (and its errors), FK/IK round trips,
//! unreachable targets, the command guard's limits, and the mounting's reachability.

use nalgebra::Isometry3;
use proptest::prelude::*;
use proptest::test_runner::{Config as PtConfig, RngAlgorithm, TestRng, TestRunner};
use pushgrasp::config::Config;
use pushgrasp::control::guard::{Guard, JointLimits};
use pushgrasp::plant::robot_setup;
use pushgrasp::robot::reach::{self, top_down};
use pushgrasp::robot::{IkOptions, RobotModel};
use std::path::Path;

fn runner(cases: u32) -> TestRunner {
    TestRunner::new_with_rng(
        PtConfig {
            cases,
            ..PtConfig::default()
        },
        TestRng::from_seed(RngAlgorithm::ChaCha, &[7u8; 32]),
    )
}

#[test]
fn the_project_robot_loads_with_its_roles() {
    let m = RobotModel::default_robot().unwrap();
    assert_eq!(m.dof(), 7);
    assert_eq!(m.fingers.len(), 2);
    assert_eq!(m.links[m.tool_link].name, "tcp");
    let limits = m.arm_limits();
    assert!(
        (limits[0].1 - 170f64.to_radians()).abs() < 1e-4
            && (limits[6].1 - 175f64.to_radians()).abs() < 1e-4
    );
    let speeds = m.arm_speed_limits();
    assert!((speeds[4] - 130f64.to_radians()).abs() < 1e-4);
    // At q = 0 the arm points straight up: d1 + d3 + d5 + d7 + tool offset.
    let cfg = Config::default();
    let (_, kin) = robot_setup(&cfg).unwrap();
    let up = kin.fk(&[0.0; 7]).translation.vector - kin.base.translation.vector;
    assert!(
        (up.z - (0.36 + 0.42 + 0.40 + 0.126 + 0.105)).abs() < 1e-9,
        "{up}"
    );
}

fn write_urdf(dir: &Path, name: &str, body: &str) -> std::path::PathBuf {
    let p = dir.join(name);
    std::fs::write(
        &p,
        format!("<?xml version=\"1.0\"?>\n<robot name=\"t\">\n{body}\n</robot>\n"),
    )
    .unwrap();
    p
}

const LINK: &str = r#"<inertial><mass value="1"/><inertia ixx="0.01" ixy="0" ixz="0" iyy="0.01" iyz="0" izz="0.01"/></inertial>"#;

fn joint(name: &str, parent: &str, child: &str, kind: &str) -> String {
    format!(
        r#"<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/><origin xyz="0 0 0.3"/><axis xyz="0 1 0"/><limit lower="-1" upper="1" effort="10" velocity="1"/></joint>"#
    )
}

#[test]
fn any_serial_urdf_loads_and_bad_ones_name_the_problem() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::create_dir_all(dir.path().join("meshes")).unwrap();
    // An OBJ and an STL collision mesh, one through package://.
    let cube = pushgrasp::sim::mesh::cuboid(0.05, 0.05, 0.2);
    cube.write_obj(&dir.path().join("meshes/link.obj")).unwrap();
    let mut stl = Vec::new();
    let tris: Vec<stl_io::Triangle> = cube
        .triangles
        .iter()
        .map(|t| stl_io::Triangle {
            normal: stl_io::Normal::new([0.0, 0.0, 1.0]),
            vertices: t.map(|i| stl_io::Vertex::new(cube.vertices[i as usize].map(|c| c as f32))),
        })
        .collect();
    stl_io::write_stl(&mut stl, tris.iter()).unwrap();
    std::fs::write(dir.path().join("meshes/link.stl"), stl).unwrap();
    let good = format!(
        r#"<link name="base">{LINK}<collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
<link name="a">{LINK}<collision><geometry><mesh filename="package://t/meshes/link.obj"/></geometry></collision></link>
<link name="b">{LINK}<collision><geometry><mesh filename="meshes/link.stl" scale="1 1 0.5"/></geometry></collision></link>
<link name="c">{LINK}<collision><geometry><cylinder radius="0.03" length="0.1"/></geometry></collision><collision><geometry><sphere radius="0.03"/></geometry></collision></link>
{}{}{}"#,
        joint("j1", "base", "a", "revolute"),
        joint("j2", "a", "b", "revolute"),
        joint("j3", "b", "c", "revolute")
    );
    let m = RobotModel::load(&write_urdf(dir.path(), "arm.urdf", &good)).unwrap();
    assert_eq!(m.dof(), 3, "no fingers: the chain runs to the last link");
    assert_eq!(m.links[m.tool_link].name, "c");
    // It builds into Bullet and stands there.
    let cfg = Config::default();
    let world = pushgrasp::sim::World::new(&cfg.sim).unwrap();
    let mut cfg2 = cfg.clone();
    cfg2.robot.urdf = Some(dir.path().join("arm.urdf"));
    cfg2.robot.home = vec![0.0; 3];
    cfg2.robot.rest = vec![0.0; 3];
    let (model, _) = robot_setup(&cfg2).unwrap();
    let mut plant =
        pushgrasp::plant::SimPlant::new(world, &model, &cfg2, &[0.1, 0.2, 0.05]).unwrap();
    plant.world.step(10).unwrap();
    for (name, body, needle) in [
        (
            "dae.urdf",
            good.replace("meshes/link.stl", "meshes/link.dae"),
            "link.dae",
        ),
        (
            "missing.urdf",
            good.replace("link.obj", "nope.obj"),
            "nope.obj",
        ),
        (
            "loop.urdf",
            format!("{good}{}", joint("j4", "a", "c", "fixed")),
            "closed loop",
        ),
        (
            "floating.urdf",
            good.replace(
                r#"name="j3" type="revolute""#,
                r#"name="j3" type="floating""#,
            ),
            "j3",
        ),
        (
            "parent.urdf",
            good.replace(r#"<parent link="b"/>"#, r#"<parent link="zz"/>"#),
            "zz",
        ),
        (
            "broken.urdf",
            "<robot name=\"x\"><link name=\"a\"".to_string(),
            "broken.urdf",
        ),
    ] {
        let e = RobotModel::load(&write_urdf(dir.path(), name, &body))
            .err()
            .unwrap_or_else(|| panic!("{name} loaded"))
            .to_string();
        assert!(e.contains(needle) && e.contains(name), "{name}: {e}");
        assert!(e.starts_with("URDF "), "the error names the file kind: {e}");
    }
}

#[test]
fn fk_ik_round_trips_and_unreachable_targets_are_errors() {
    let cfg = Config::default();
    let (model, kin) = robot_setup(&cfg).unwrap();
    let limits = model.arm_limits();
    let opts = IkOptions::default();
    let mut run = runner(300);
    let strategy = proptest::collection::vec(-1.0f64..1.0, 7);
    let total = std::cell::Cell::new(0usize);
    let solved = std::cell::Cell::new(0usize);
    let result = run.run(&strategy, |u| {
        let q: Vec<f64> = u
            .iter()
            .zip(&limits)
            .map(|(f, (lo, hi))| 0.9 * (lo + (hi - lo) * (f + 1.0) / 2.0))
            .collect();
        let target = kin.fk(&q);
        total.set(total.get() + 1);
        if let Ok(sol) = kin.ik(&target, &opts) {
            let got = kin.fk(&sol);
            let dp = (got.translation.vector - target.translation.vector).norm();
            let dr = got.rotation.angle_to(&target.rotation);
            prop_assert!(kin.within_limits(&sol), "solution outside the limits");
            prop_assert!(dp < 1e-3 && dr < 0.01, "solved with error {dp} m, {dr} rad");
            solved.set(solved.get() + 1);
        }
        Ok(())
    });
    result.unwrap();
    let (solved, total) = (solved.get(), total.get());
    let fraction = solved as f64 / total as f64;
    assert!(fraction >= 0.99, "IK solved {solved} of {total}");
    for far in [[1.5, 0.0, 0.3], [-0.5, -0.4, 2.0]] {
        let e = kin.ik(&top_down(far, 0.0), &opts).unwrap_err().to_string();
        assert!(e.contains("unreachable"), "{e}");
        assert!(matches!(
            kin.ik(&top_down(far, 0.0), &opts),
            Err(pushgrasp::Error::Unreachable { .. })
        ));
    }
    let nan = Isometry3::translation(f64::NAN, 0.0, 0.0);
    assert!(kin.ik(&nan, &opts).is_err());
}

#[test]
fn the_guard_keeps_every_command_within_position_speed_and_acceleration_limits() {
    let limits = JointLimits {
        lower: vec![-1.0, -2.0],
        upper: vec![1.0, 0.5],
        speed: vec![1.5, 0.8],
        accel: vec![10.0, 5.0],
    };
    let dt = 0.001;
    let mut run = runner(200);
    let stream = proptest::collection::vec(
        (
            prop_oneof![-3.0f64..3.0, Just(f64::NAN), Just(1.0), Just(-2.0)],
            -3.0f64..3.0,
        ),
        1..400,
    );
    run.run(&stream, |cmds| {
        let mut g = Guard::new(limits.clone(), dt, &[0.0, 0.0]);
        let (mut q, mut v) = ([0.0f64; 2], [0.0f64; 2]);
        let mut out = [0.0; 2];
        for (i, (a, b)) in cmds.iter().enumerate() {
            // Mostly smooth targets with jumps, NaNs and limit values mixed in.
            g.filter(i as u64, &[*a, *b], &mut out);
            for j in 0..2 {
                let nv = (out[j] - q[j]) / dt;
                prop_assert!(
                    out[j] >= limits.lower[j] - 1e-12 && out[j] <= limits.upper[j] + 1e-12,
                    "position {}",
                    out[j]
                );
                prop_assert!(nv.abs() <= limits.speed[j] + 1e-9, "speed {nv}");
                prop_assert!(
                    ((nv - v[j]) / dt).abs() <= limits.accel[j] * (1.0 + 1e-6) + 1e-6,
                    "accel {}",
                    (nv - v[j]) / dt
                );
                q[j] = out[j];
                v[j] = nv;
            }
        }
        Ok(())
    })
    .unwrap();
    // A NaN latches a fault that names the joint.
    let mut g = Guard::new(limits, dt, &[0.0, 0.0]);
    let mut out = [0.0; 2];
    assert!(g
        .filter(0, &[0.0, f64::NAN], &mut out)
        .is_some_and(|f| f.joint == 1));
    assert!(g.fault().is_some());
}

#[test]
fn the_mounting_reaches_the_workspace() {
    let cfg = Config::default();
    let (_, kin) = robot_setup(&cfg).unwrap();
    let r = reach::reachability(&kin, &cfg.workspace, 0.04, &IkOptions::default());
    // The row along the near edge beside the pedestal is out of top-down reach: the wrist's
    // 6 cm link, straight above the hand, would touch the pedestal's face 5.6 cm away.
    assert!(r.topdown >= 0.95, "top-down reach {r:?}");
    assert!(r.side >= 0.999, "side reach over the inner 80 % {r:?}");
    let mut bare = cfg.clone();
    bare.robot.pedestal = false;
    let (_, kin) = robot_setup(&bare).unwrap();
    let r = reach::reachability(&kin, &bare.workspace, 0.04, &IkOptions::default());
    assert!(
        r.topdown >= 0.999,
        "top-down reach without the pedestal {r:?}"
    );
}

#[test]
fn a_posture_that_presses_the_arm_into_its_pedestal_is_refused() {
    let cfg = Config::default();
    let (_, kin) = robot_setup(&cfg).unwrap();
    assert!(kin.clear_of_obstacles(&cfg.robot.rest));
    assert!(kin.clear_of_obstacles(&cfg.robot.home));
    // Traced (random-10, seed 2, trial 3): a tilted grasp's approach held the sixth link on
    // the pedestal's edge; this is where the line's target had run to.
    let pressed = [0.8669, -2.0740, -0.1645, 1.6930, 1.0469, 0.9177, 0.8368];
    assert!(!kin.clear_of_obstacles(&pressed));
    // Without a pedestal nothing is in the way.
    let mut bare = cfg.clone();
    bare.robot.pedestal = false;
    let (_, kin) = robot_setup(&bare).unwrap();
    assert!(kin.clear_of_obstacles(&pressed));
}
