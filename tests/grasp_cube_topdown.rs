//! A lone 5 cm cube is grasped top-down, held while lifting, and carried to the bin.

use nalgebra::Isometry3;
use pushgrasp::config::Config;
use pushgrasp::control::{primitives, Controller, OutcomeKind};
use pushgrasp::plant::{robot_setup, SimPlant};
use pushgrasp::robot::reach::top_down;
use pushgrasp::sim::objects::ObjectModel;
use pushgrasp::sim::World;
use std::sync::Arc;

#[test]
fn a_lone_cube_is_grasped_top_down_and_held() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    let cube = Arc::new(ObjectModel::cuboid("cube5", 0.05, 0.05, 0.05, 0.075));
    world
        .add(
            cube,
            &Isometry3::translation(-0.5, 0.05, 0.025),
            [0.8, 0.2, 0.2],
        )
        .unwrap();
    world.settle().unwrap();
    let (model, kin) = robot_setup(&cfg).unwrap();
    let plant = SimPlant::new(world, &model, &cfg, &cfg.robot.home).unwrap();
    let mut ctl = Controller::new(plant, kin, &cfg, &cfg.robot.home);
    ctl.hold(100).unwrap();
    let pose = top_down([-0.5, 0.05, 0.025], 0.3);
    let program = primitives::grasp(
        &primitives::prefer_closing(&pose, &ctl.natural_closing()),
        0.05,
        ctl.home(),
        &ctl.bin_pose(),
        &ctl.gripper_model(),
        &cfg.control,
    );
    let out = ctl.run(&program).unwrap();
    eprintln!("{out:?}");
    assert_eq!(out.grasped, Some(true), "{out:?}");
    // Held across two faces (5 cm), or, with rubber-pad friction, turned a little in the
    // fingers (up to the 7.1 cm diagonal): held, not closed on nothing.
    assert!(
        out.gap_m.unwrap() > 0.045 && out.gap_m.unwrap() < 0.072,
        "gap {:?}",
        out.gap_m
    );
    assert_eq!(out.kind, OutcomeKind::Executed, "{out:?}");
    assert_eq!(
        ctl.robot.binned,
        vec!["cube5".to_string()],
        "the cube ends in the bin"
    );
    assert!(ctl.robot.world.is_empty());
}
