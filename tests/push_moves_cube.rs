//! A push moves a cube 6–10 cm along the push direction without tipping it over; where a push
//! and a failed grasp leave the arm.

use nalgebra::{Isometry3, Vector3};
use pushgrasp::config::Config;
use pushgrasp::control::{primitives, Controller, OutcomeKind};
use pushgrasp::plant::{robot_setup, SimPlant};
use pushgrasp::sim::objects::ObjectModel;
use pushgrasp::sim::{ObjectId, World};
use std::sync::Arc;

/// A settled world with a 5 cm cube resting at (x, y), and the cube.
fn cube_world(cfg: &Config, x: f64, y: f64) -> (World, ObjectId) {
    let mut world = World::new(&cfg.sim).unwrap();
    let cube = Arc::new(ObjectModel::cuboid("cube5", 0.05, 0.05, 0.05, 0.075));
    let id = world
        .add(cube, &Isometry3::translation(x, y, 0.025), [0.2, 0.6, 0.2])
        .unwrap();
    world.settle().unwrap();
    (world, id)
}

/// The arm at home beside `world`.
fn controller(cfg: &Config, world: World) -> Controller<SimPlant> {
    let (model, kin) = robot_setup(cfg).unwrap();
    let plant = SimPlant::new(world, &model, cfg, &cfg.robot.home).unwrap();
    Controller::new(plant, kin, cfg, &cfg.robot.home)
}

/// Runs the push `start` with `cfg`'s primitives; how it ended.
fn run_push(
    cfg: &Config,
    ctl: &mut Controller<SimPlant>,
    start: &primitives::PushStart,
) -> OutcomeKind {
    let tip = cfg.grasp.hand.centre_from_tip; // fingertips below the tool frame
    let rest = ctl.rest().unwrap();
    let program = primitives::push(start, tip, &rest, &ctl.natural_closing(), &cfg.control);
    let out = ctl.run(&program).unwrap();
    ctl.robot.world.settle().unwrap();
    out.kind
}

#[test]
fn a_push_moves_a_cube_along_the_push_direction_without_tipping_it() {
    let cfg = Config::default();
    for (k, theta) in [
        (0, 0.0f64),
        (4, std::f64::consts::FRAC_PI_2),
        (10, 10.0 * 22.5f64.to_radians()),
    ] {
        let (world, id) = cube_world(&cfg, -0.5, 0.0);
        let before = world.pose(id).unwrap();
        let mut ctl = controller(&cfg, world);
        let dir = Vector3::new(theta.cos(), theta.sin(), 0.0);
        // Far enough back that the closed fingers clear the cube's corners when they come down.
        let start = before.translation.vector - dir * 0.055;
        let push = primitives::PushStart {
            x: start.x,
            y: start.y,
            theta,
            surface: 0.0,
            length: cfg.control.push_length_m,
        };
        let kind = run_push(&cfg, &mut ctl, &push);
        assert_eq!(kind, OutcomeKind::Executed, "rotation {k}");
        let after = ctl.robot.world.pose(id).unwrap();
        let moved = after.translation.vector - before.translation.vector;
        let along = moved.dot(&dir);
        let across = (moved - dir * along).xy().norm();
        assert!(
            (0.06..=0.10).contains(&along),
            "rotation {k}: moved {along:.4} m along the push"
        );
        assert!(
            across < 0.02,
            "rotation {k}: drifted {across:.4} m sideways"
        );
        let up = after.rotation * Vector3::z();
        let tilt = up.x.abs().max(up.y.abs()).max(up.z.abs());
        assert!(
            tilt > 15f64.to_radians().cos(),
            "rotation {k}: the cube tipped ({up:?})"
        );
        assert!(
            (after.translation.vector.z - 0.025).abs() < 0.002,
            "rotation {k}: cube not resting on a face"
        );
    }
}

/// A push that ends beside the arm's base, where a tool pointing down cannot rise, goes home
/// over the clutter: the joint move home from that posture swept the tool 35 cm across the
/// workspace at 7–18 cm height and carried four YCB objects off the table
/// (docs/decisions.md "Robot", "Home over the clutter"). Two tall blocks stand on that path;
/// the move to the rest over the bin (`control.rest_over_bin`, the default) passes them too.
#[test]
fn a_push_beside_the_base_goes_home_over_the_clutter() {
    for rest_over_bin in [false, true] {
        push_beside_the_base(rest_over_bin);
    }
}

/// The push of [`a_push_beside_the_base_goes_home_over_the_clutter`], ending home or over the
/// bin (`control.rest_over_bin`).
fn push_beside_the_base(rest_over_bin: bool) {
    let mut cfg = Config::default();
    cfg.control.rest_over_bin = rest_over_bin;
    let mut world = World::new(&cfg.sim).unwrap();
    let block = Arc::new(ObjectModel::cuboid("block", 0.04, 0.04, 0.12, 0.1));
    let ids: Vec<_> = [[-0.56, -0.06], [-0.61, 0.06]]
        .iter()
        .map(|[x, y]| {
            world
                .add(
                    block.clone(),
                    &Isometry3::translation(*x, *y, 0.06),
                    [0.2, 0.6, 0.2],
                )
                .unwrap()
        })
        .collect();
    world.settle().unwrap();
    let before: Vec<_> = ids.iter().map(|id| world.pose(*id).unwrap()).collect();
    let mut ctl = controller(&cfg, world);
    let push = primitives::PushStart {
        x: -0.613,
        y: -0.177,
        theta: 0.0,
        surface: 0.0,
        length: cfg.control.push_length_m,
    };
    assert_eq!(run_push(&cfg, &mut ctl, &push), OutcomeKind::Executed);
    for (id, was) in ids.iter().zip(&before) {
        let moved =
            (ctl.robot.world.pose(*id).unwrap().translation.vector - was.translation.vector).norm();
        assert!(
            moved < 0.005,
            "rest over the bin {rest_over_bin}: a block moved {moved:.3} m"
        );
    }
}

/// With `control.push_keep_inside` a stroke that would end beyond the workspace's edge is
/// shortened to end `push_end_margin_m` inside it (one pointing outward at the edge to
/// nothing), and the cube it pushes towards the edge stays in the workspace; the full stroke
/// carries it out.
#[test]
fn a_push_kept_inside_leaves_the_cube_in_the_workspace() {
    let mut cfg = Config::default();
    let ws = cfg.workspace;
    let c = &mut cfg.control;
    assert_eq!(c.stroke_length(-0.6, 0.0, 0.3, &ws), c.push_length_m);
    c.push_keep_inside = true;
    c.push_end_margin_m = 0.05;
    // Inside, the full stroke; towards an edge, one ending at the margin; outward at it, none.
    assert_eq!(c.stroke_length(-0.6, 0.0, 0.3, &ws), c.push_length_m);
    let l = c.stroke_length(-0.4, 0.1, 0.0, &ws);
    assert!((l - (ws.x[1] - 0.05 + 0.4)).abs() < 1e-12, "{l}");
    let th = std::f64::consts::FRAC_PI_4;
    let l = c.stroke_length(-0.5, 0.12, th, &ws);
    assert!(
        (0.12 + l * th.sin() - (ws.y[1] - 0.05)).abs() < 1e-12,
        "{l}"
    );
    assert_eq!(
        c.stroke_length(ws.x[0] + 0.01, 0.0, std::f64::consts::PI, &ws),
        0.0
    );
    // A learned policy is offered the pushes of 5 cm or more (`push_min_stroke_m`).
    let strokes = c.strokes(&ws);
    assert!(strokes.offered(-0.6, 0.0, 0.3) && strokes.offered(-0.38, 0.1, 0.0));
    assert!(!strokes.offered(-0.37, 0.1, 0.0) && !strokes.offered(ws.x[0] + 0.01, 0.0, 3.2));
    for keep in [false, true] {
        cfg.control.push_keep_inside = keep;
        let (world, id) = cube_world(&cfg, -0.34, 0.0);
        let mut ctl = controller(&cfg, world);
        let (x, y) = (-0.395, 0.0);
        let push = primitives::PushStart {
            x,
            y,
            theta: 0.0,
            surface: 0.0,
            length: cfg.control.stroke_length(x, y, 0.0, &ws),
        };
        let kind = run_push(&cfg, &mut ctl, &push);
        assert_eq!(kind, OutcomeKind::Executed, "keep {keep}");
        let cx = ctl.robot.world.pose(id).unwrap().translation.vector.x;
        assert!(cx > -0.33, "keep {keep}: the cube did not move ({cx:.3})");
        assert_eq!(
            cx < ws.x[1],
            keep,
            "keep {keep}: the cube ended at x = {cx:.3}"
        );
    }
    // A stroke of nothing (outward at the edge) still comes down, rises and goes home.
    let mut ctl = controller(&cfg, World::new(&cfg.sim).unwrap());
    let (x, y) = (ws.x[1] - 0.03, 0.05);
    let push = primitives::PushStart {
        x,
        y,
        theta: 0.0,
        surface: 0.0,
        length: cfg.control.stroke_length(x, y, 0.0, &ws),
    };
    assert_eq!(push.length, 0.0);
    let kind = run_push(&cfg, &mut ctl, &push);
    assert_eq!(kind, OutcomeKind::Executed, "a stroke of nothing");
}

#[test]
fn with_rest_over_bin_a_push_and_a_failed_grasp_end_over_the_bin() {
    let mut cfg = Config::default();
    cfg.control.rest_over_bin = false;
    let (world, _) = cube_world(&cfg, -0.5, 0.0);
    assert_eq!(controller(&cfg, world).rest().unwrap(), cfg.robot.home);
    cfg.control.rest_over_bin = true;
    let (world, _) = cube_world(&cfg, -0.5, 0.0);
    let mut ctl = controller(&cfg, world);
    let rest = ctl.rest().unwrap();
    assert_eq!(
        ctl.rest().unwrap(),
        rest,
        "solved once, the same posture again"
    );
    let at = ctl.kin.fk(&rest).translation.vector;
    let bin = Vector3::from(cfg.control.bin);
    assert!(
        (at - bin).norm() < 1e-3,
        "the rest posture puts the tool at {at:?}"
    );
    let ended_at_rest = |ctl: &Controller<SimPlant>, what: &str| {
        let d = (ctl.commanded().iter().zip(&rest)).fold(0f64, |m, (a, b)| m.max((a - b).abs()));
        assert!(d < 1e-9, "{what} ended {d:.3} rad from the rest posture");
    };
    let push = primitives::PushStart {
        x: -0.56,
        y: 0.0,
        theta: 0.0,
        surface: 0.0,
        length: cfg.control.stroke_length(-0.56, 0.0, 0.0, &cfg.workspace),
    };
    assert_eq!(run_push(&cfg, &mut ctl, &push), OutcomeKind::Executed);
    ended_at_rest(&ctl, "the push");
    // A grasp where nothing is: it holds nothing and ends at the same posture.
    let pose = pushgrasp::robot::reach::top_down([-0.45, 0.15, 0.02], 0.0);
    let program = primitives::grasp(
        &pose,
        0.05,
        &rest,
        &ctl.bin_pose(),
        &ctl.gripper_model(),
        &cfg.control,
    );
    let out = ctl.run(&program).unwrap();
    assert_eq!(out.grasped, Some(false), "{out:?}");
    ended_at_rest(&ctl, "the failed grasp");
    // Ignored with `home_after_grasp`: home.
    cfg.control.home_after_grasp = true;
    let (world, _) = cube_world(&cfg, -0.5, 0.0);
    assert_eq!(controller(&cfg, world).rest().unwrap(), cfg.robot.home);
}
