//! A plate lying on top of another object is grasped from the side by its rim (the paper's
//! Fig. 1(b)): the approach is horizontal, the fingers close vertically across the rim.

use nalgebra::{Isometry3, Vector3};
use pushgrasp::config::Config;
use pushgrasp::control::{primitives, Controller};
use pushgrasp::plant::{robot_setup, SimPlant};
use pushgrasp::robot::reach::grasp_frame;
use pushgrasp::robot::IkOptions;
use pushgrasp::sim::objects::{catalogue, ObjectModel};
use pushgrasp::sim::World;
use std::sync::Arc;

#[test]
fn a_plate_on_top_of_another_object_is_grasped_from_the_side() {
    let cfg = Config::default();
    let mut world = World::new(&cfg.sim).unwrap();
    let (cx, cy) = (-0.45, -0.15);
    let block = Arc::new(ObjectModel::cuboid("block", 0.08, 0.08, 0.05, 0.3));
    world
        .add(
            block,
            &Isometry3::translation(cx, cy, 0.025),
            [0.3, 0.3, 0.8],
        )
        .unwrap();
    let plate = catalogue("029_plate", &cfg.sim.hacd).unwrap().unwrap();
    let plate_id = world
        .add(
            plate,
            &Isometry3::translation(cx, cy, 0.052),
            [0.9, 0.9, 0.9],
        )
        .unwrap();
    world.settle().unwrap();
    let rest = world.pose(plate_id).unwrap().translation.vector;
    assert!(rest.z > 0.045, "the plate lies on the block: {rest}");
    let (model, kin) = robot_setup(&cfg).unwrap();
    // The rim from the +x side: approach toward the plate's centre, 15° below horizontal,
    // closing across the rim (perpendicular to the approach, in the vertical plane).
    let rim_r = 0.125;
    let z = rest.z + 0.018;
    let tilt = 15f64.to_radians();
    let approach = Vector3::new(-tilt.cos(), 0.0, -tilt.sin());
    let pose = grasp_frame([rest.x + rim_r, rest.y, z], approach, Vector3::z());
    let opts = IkOptions::default();
    assert!(kin.ik(&pose, &opts).is_ok(), "side grasp pose unreachable");
    let plant = SimPlant::new(world, &model, &cfg, &cfg.robot.home).unwrap();
    let mut ctl = Controller::new(plant, kin, &cfg, &cfg.robot.home);
    let program = primitives::grasp(
        &primitives::prefer_closing(&pose, &ctl.natural_closing()),
        0.012,
        ctl.home(),
        &ctl.bin_pose(),
        &ctl.gripper_model(),
        &cfg.control,
    );
    let out = ctl.run(&program).unwrap();
    eprintln!("{out:?}");
    assert_eq!(out.grasped, Some(true), "{out:?}");
    assert_eq!(
        ctl.robot.binned,
        vec!["029_plate".to_string()],
        "the plate ends in the bin: {out:?}"
    );
    assert_eq!(ctl.robot.world.len(), 1, "the block stays");
}
