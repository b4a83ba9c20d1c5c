//! Tilted hands: a plate lying on top of another object is grasped from the side by its rim
//! (the paper's Fig. 1(b)): the approach is horizontal, the fingers close vertically across
//! the rim; a standing box held at its top by a tilted hand is carried over the workspace
//! without coming down onto what stands there.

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
    let out = grasp(&mut ctl, &pose, 0.012, &cfg);
    eprintln!("{out:?}");
    assert_eq!(out.grasped, Some(true), "{out:?}");
    assert_eq!(
        ctl.robot.binned,
        vec!["029_plate".to_string()],
        "the plate ends in the bin: {out:?}"
    );
    assert_eq!(ctl.robot.world.len(), 1, "the block stays");
}

/// The lowest point of `model`'s mesh at `pose`, m.
fn lowest(model: &ObjectModel, pose: &Isometry3<f64>) -> f64 {
    model
        .mesh
        .vertices
        .iter()
        .map(|v| (pose * nalgebra::Point3::from(Vector3::from(*v))).z)
        .fold(f64::INFINITY, f64::min)
}

#[test]
fn a_box_held_at_its_top_by_a_tilted_hand_is_carried_level_over_the_workspace() {
    let cfg = Config::default();
    // Lifted clear before the carry (`control.carry_clearance_m` above the grasp: its bottom
    // 20 cm up), the box does not come down over the workspace until it is beyond its edge:
    // whatever stands there (YCB's cans and boxes) is not swept. Turned toward pointing down
    // on the way, it came down 5 cm from 15 cm.
    let (peak, low) = carried_box(&cfg);
    assert!(peak > 0.18, "the box's bottom rose to {peak:.3} m only");
    assert!(
        low > peak - 0.02,
        "the box came down to {low:.3} m from {peak:.3} m"
    );
    // Level with barely any extra rise too (0.31 m against the transfer height's 0.30): the
    // carry itself keeps the hand turned as it is.
    let mut low_rise = cfg.clone();
    low_rise.control.carry_clearance_m = 0.13;
    let (peak, low) = carried_box(&low_rise);
    assert!(
        low > peak - 0.02,
        "the box came down to {low:.3} m from {peak:.3} m"
    );
}

/// A standing cracker box grasped at its top by a tilted hand and carried to the bin: the
/// highest its bottom rose over the workspace, and the lowest it came afterwards while still
/// over the workspace, m.
fn carried_box(cfg: &Config) -> (f64, f64) {
    let mut world = World::new(&cfg.sim).unwrap();
    let boxm = catalogue("003_cracker_box", &cfg.sim.hacd)
        .unwrap()
        .unwrap();
    let (bx, by) = (-0.40, 0.02);
    let id = world
        .add(
            boxm.clone(),
            &Isometry3::new(
                Vector3::new(bx, by, 0.105),
                Vector3::z() * std::f64::consts::FRAC_PI_2,
            ),
            [0.8, 0.3, 0.2],
        )
        .unwrap();
    world.settle().unwrap();
    let (model, kin) = robot_setup(cfg).unwrap();
    // Turned so its 6 cm run along y; from the base's side (+x), 50° from pointing down,
    // across the 6 cm, 3 cm below its top: the box hangs 18 cm below the pads, and the hand
    // is far from the bin's pointing down.
    let tilt = 50f64.to_radians();
    let approach = Vector3::new(-tilt.sin(), 0.0, -tilt.cos());
    let pose = grasp_frame([bx + 0.04, by, 0.18], approach, Vector3::y());
    let plant = SimPlant::new(world, &model, cfg, &cfg.robot.home).unwrap();
    let mut ctl = Controller::new(plant, kin, cfg, &cfg.robot.home);
    ctl.robot.record_every = Some(10);
    let out = grasp(&mut ctl, &pose, 0.06, cfg);
    assert_eq!(out.grasped, Some(true), "{out:?}");
    assert_eq!(
        ctl.robot.binned,
        vec!["003_cracker_box".to_string()],
        "{out:?}"
    );
    let ws = cfg.workspace;
    let over: Vec<f64> = ctl
        .robot
        .frames
        .iter()
        .filter_map(|f| f.objects.iter().find(|(o, _)| *o == id))
        .take_while(|(_, p)| {
            let c = p.translation.vector;
            ws.contains_xy([c.x, c.y, c.z])
        })
        .map(|(_, p)| lowest(&boxm, p))
        .collect();
    let peak = over.iter().copied().fold(0.0, f64::max);
    let at = over.iter().position(|l| *l == peak).unwrap();
    let low = over[at..].iter().copied().fold(f64::INFINITY, f64::min);
    (peak, low)
}

/// Runs the grasp primitive at `pose` (its preferred closing sign) for an object `width` wide.
fn grasp(
    ctl: &mut Controller<SimPlant>,
    pose: &Isometry3<f64>,
    width: f64,
    cfg: &Config,
) -> pushgrasp::control::Outcome {
    let program = primitives::grasp(
        &primitives::prefer_closing(pose, &ctl.natural_closing()),
        width,
        ctl.home(),
        &ctl.bin_pose(),
        &ctl.gripper_model(),
        &cfg.control,
    );
    ctl.run(&program).unwrap()
}
