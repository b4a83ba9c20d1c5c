//! The controller over the UDP link in lockstep repeats the in-process run tick for tick
//! (same trajectory hash), on loopback, with the plant on its own thread.

use std::net::UdpSocket;
use std::time::Duration;

use pushgrasp::config::Config;
use pushgrasp::control::{primitives, Controller};
use pushgrasp::hil::link::{serve_lockstep, UdpRobot};
use pushgrasp::plant::{robot_setup, SimPlant};
use pushgrasp::robot::reach::top_down;

fn program(
    ctl_home: &[f64],
    bin: &nalgebra::Isometry3<f64>,
    cfg: &Config,
    g: pushgrasp::control::GripperModel,
) -> pushgrasp::control::primitives::Program {
    // A top-down grasp at the workspace centre, 3 cm up: whatever is there or not.
    let c = cfg.workspace.centre();
    primitives::grasp(
        &top_down([c[0], c[1], 0.03], 0.3),
        0.05,
        ctl_home,
        bin,
        &g,
        &cfg.control,
    )
}

#[test]
fn lockstep_over_udp_repeats_the_in_process_run() {
    let cfg = Config {
        threads: 1,
        seed: 4,
        ..Default::default()
    };
    let (model, kin) = robot_setup(&cfg).unwrap();
    // In process.
    let world = pushgrasp::bench::settled_scene(&cfg, 3).unwrap();
    let plant = SimPlant::new(world, &model, &cfg, &cfg.robot.home).unwrap();
    let mut local = Controller::new(plant, kin.clone(), &cfg, &cfg.robot.home);
    let p = program(
        &cfg.robot.home,
        &local.bin_pose(),
        &cfg,
        local.gripper_model(),
    );
    let out_local = local.run(&p).unwrap();
    assert!(local.tick > 1000, "{} ticks", local.tick);

    // Over the link: the plant on its own thread, the same scene.
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = sock.local_addr().unwrap();
    let (cfg2, model2) = (cfg.clone(), model.clone());
    let server = std::thread::spawn(move || {
        let world = pushgrasp::bench::settled_scene(&cfg2, 3).unwrap();
        let mut plant = SimPlant::new(world, &model2, &cfg2, &cfg2.robot.home).unwrap();
        serve_lockstep(&mut plant, &sock, Duration::from_secs(20)).unwrap()
    });
    let robot = UdpRobot::connect(addr, Duration::from_secs(10)).unwrap();
    let mut remote = Controller::new(robot, kin, &cfg, &cfg.robot.home);
    let out_remote = remote.run(&p).unwrap();
    remote.robot.bye().unwrap();
    let rep = server.join().unwrap();
    assert!(rep.bye);
    assert_eq!(rep.dropped.total(), 0);
    assert_eq!(remote.robot.dropped.total(), 0);
    assert_eq!(rep.ticks, remote.tick);
    assert_eq!(local.tick, remote.tick);
    assert_eq!(
        local.trajectory_hash, remote.trajectory_hash,
        "the trajectories differ"
    );
    assert_eq!(out_local.kind, out_remote.kind);
    let mut rtt = remote.robot.rtt_us.clone();
    rtt.sort_by(f64::total_cmp);
    eprintln!(
        "lockstep: {} ticks, round trip p50 {:.0} µs, p99 {:.0} µs",
        remote.tick,
        rtt[rtt.len() / 2],
        rtt[rtt.len() * 99 / 100]
    );
}
