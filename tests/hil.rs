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

/// The reference: seed 4, three objects, the program run in process. Returns the config, the
/// arm's kinematics, the controller after the run, the program and its outcome.
fn in_process() -> (
    Config,
    pushgrasp::robot::Kinematics,
    Controller<SimPlant>,
    primitives::Program,
    pushgrasp::control::Outcome,
) {
    let cfg = Config {
        threads: 1,
        seed: 4,
        ..Default::default()
    };
    let (model, kin) = robot_setup(&cfg).unwrap();
    let world = pushgrasp::bench::settled_scene(&cfg, 3).unwrap();
    let plant = SimPlant::new(world, &model, &cfg, &cfg.robot.home).unwrap();
    let mut local = Controller::new(plant, kin.clone(), &cfg, &cfg.robot.home);
    let p = program(
        &cfg.robot.home,
        &local.bin_pose(),
        &cfg,
        local.gripper_model(),
    );
    let out = local.run(&p).unwrap();
    (cfg, kin, local, p, out)
}

#[test]
fn lockstep_over_udp_repeats_the_in_process_run() {
    let (cfg, kin, local, p, out_local) = in_process();
    let model = robot_setup(&cfg).unwrap().0;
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

#[test]
fn a_plant_process_in_lockstep_repeats_the_in_process_run() {
    use pushgrasp::hil::process::{spawn, PlantSpec};
    let (cfg, kin, local, p, _) = in_process();
    // The plant in its own process (the binary), the controller here: only the link between.
    let tmp = tempfile::tempdir().unwrap();
    let spec = PlantSpec {
        objects: 3,
        lockstep: true,
        timeout_periods: 20,
        seconds: 10.0,
        faults: Default::default(),
        realtime: false,
    };
    let exe = std::path::Path::new(env!("CARGO_BIN_EXE_pushgrasp"));
    let child = spawn(exe, &cfg, &spec, tmp.path()).unwrap();
    let robot = UdpRobot::connect(child.addr, Duration::from_secs(10)).unwrap();
    let mut remote = Controller::new(robot, kin, &cfg, &cfg.robot.home);
    remote.run(&p).unwrap();
    remote.robot.bye().unwrap();
    let run = child.finish().unwrap();
    let rep = run.lockstep_report.expect("lockstep report");
    assert!(rep.bye);
    assert_eq!(rep.dropped.total(), 0);
    assert_eq!(rep.ticks, remote.tick);
    assert_eq!(local.tick, remote.tick);
    assert_eq!(
        local.trajectory_hash, remote.trajectory_hash,
        "the process's trajectory differs from the in-process one"
    );
}

#[test]
fn a_plant_counts_and_ignores_malformed_messages() {
    use pushgrasp::hil::wire::{CommandMsg, COMMAND_LEN};
    use rand::{Rng, SeedableRng};
    let cfg = Config {
        threads: 1,
        ..Default::default()
    };
    let (model, _) = robot_setup(&cfg).unwrap();
    let sock = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = sock.local_addr().unwrap();
    let server = std::thread::spawn(move || {
        let world = pushgrasp::sim::World::new(&cfg.sim).unwrap();
        let mut plant = SimPlant::new(world, &model, &cfg, &cfg.robot.home).unwrap();
        serve_lockstep(&mut plant, &sock, Duration::from_secs(5)).unwrap()
    });
    let tx = UdpSocket::bind("127.0.0.1:0").unwrap();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
    let n = 100_000u64;
    let good = CommandMsg {
        seq: 1,
        dof: 7,
        ..Default::default()
    };
    for k in 0..n {
        let mut b = vec![0u8; COMMAND_LEN];
        good.encode(&mut b);
        match k % 4 {
            0 => b.truncate(rng.gen_range(0..COMMAND_LEN)),
            1 => b[rng.gen_range(0..COMMAND_LEN)] ^= 0x10,
            2 => rng.fill(&mut b[..]),
            _ => b.push(0),
        }
        tx.send_to(&b, addr).unwrap();
        if k % 250 == 0 {
            // Let the plant drain its socket buffer (on a loaded machine it may not be running).
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    // Then a goodbye, so the plant stops and reports.
    let mut b = vec![0u8; COMMAND_LEN];
    CommandMsg {
        seq: 2,
        dof: 1,
        flags: pushgrasp::hil::wire::BYE,
        ..Default::default()
    }
    .encode(&mut b);
    std::thread::sleep(Duration::from_millis(200));
    tx.send_to(&b, addr).unwrap();
    let rep = server.join().unwrap();
    assert!(rep.bye);
    assert_eq!(rep.commands_applied, 0, "a malformed command was applied");
    assert_eq!(rep.ticks, 0);
    // UDP on loopback may drop under a burst: every datagram that arrived was counted.
    assert!(rep.dropped.total() > n / 2, "{:?}", rep.dropped);
    assert!(rep.dropped.total() <= n);
}

#[test]
fn a_stalled_link_holds_the_arm_and_the_run_goes_on() {
    let cfg = Config {
        threads: 1,
        seed: 2,
        ..Default::default()
    };
    let o = pushgrasp::bench::hil::HilOptions {
        seconds: 3.0,
        objects: 2,
        faults: pushgrasp::hil::faults::FaultConfig {
            stall_ms: 60,
            ..Default::default()
        },
        timeout_periods: 20,
        realtime: false,
        plant_exe: None,
    };
    let r = pushgrasp::bench::hil::run(&cfg, &o).unwrap();
    assert!(
        r.plant_holds >= 1,
        "the plant never held the arm: {:?}",
        r.plant
    );
    assert!(r.controller_stalls >= 1, "the controller saw no stall");
    assert_eq!(r.limit_violations, 0);
    assert!(r.plant.bye, "the run did not end cleanly");
}

/// A plant process with an empty table, in lockstep, for the cell-channel tests.
fn empty_plant(cfg: &Config, tmp: &std::path::Path) -> pushgrasp::hil::process::PlantProcess {
    use pushgrasp::hil::process::{spawn, PlantSpec};
    let spec = PlantSpec {
        objects: 0,
        lockstep: true,
        timeout_periods: 20,
        seconds: 10.0,
        faults: Default::default(),
        realtime: false,
    };
    spawn(
        std::path::Path::new(env!("CARGO_BIN_EXE_pushgrasp")),
        cfg,
        &spec,
        tmp,
    )
    .unwrap()
}

#[test]
fn the_scripted_run_over_the_link_is_the_in_process_run() {
    // `control --robot udp://` holds no world: scenes are set up by the plant's operator and
    // every frame comes from its cameras over the cell channel. In lockstep it repeats the
    // in-process run bit for bit.
    let cfg = Config {
        seed: 5,
        ..Default::default()
    };
    let tmp = tempfile::tempdir().unwrap();
    let child = empty_plant(&cfg, tmp.path());
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_pushgrasp"))
        .args([
            "control",
            "--seconds",
            "8",
            "--objects",
            "3",
            "--seed",
            "5",
            "--json",
        ])
        .arg("--robot")
        .arg(format!("udp://{}", child.addr))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let remote: serde_json::Value =
        serde_json::from_str(String::from_utf8_lossy(&out.stdout).lines().last().unwrap()).unwrap();
    let plant = child.finish().unwrap();
    assert!(plant.lockstep_report.expect("lockstep").bye);
    let run = pushgrasp::scripted::ControlRun {
        ticks: 8000,
        objects: 3,
        mode: Default::default(),
        viewer: None,
    };
    let local = pushgrasp::scripted::run_control(&cfg, &run, &|_, _| {}).unwrap();
    assert!(local.decisions >= 1 && local.scenes >= 1);
    assert_eq!(remote["link"]["lockstep"], true);
    assert_eq!(remote["decisions"], local.decisions);
    assert_eq!(remote["binned"], local.binned);
    assert_eq!(
        remote["trajectory_hash"],
        local.trajectory_hash.as_str(),
        "the run over the link differs from the in-process one"
    );
}

#[test]
fn the_cell_channel_refuses_what_it_cannot_do_and_goes_on() {
    use std::io::{BufRead, BufReader, Write};
    let cfg = Config::default();
    let tmp = tempfile::tempdir().unwrap();
    let child = empty_plant(&cfg, tmp.path());
    let stream = std::net::TcpStream::connect(child.addr).unwrap();
    let mut out = stream.try_clone().unwrap();
    let mut input = BufReader::new(stream);
    let mut ask = |line: &str| -> serde_json::Value {
        out.write_all(line.as_bytes()).unwrap();
        out.write_all(b"\n").unwrap();
        let mut reply = String::new();
        input.read_line(&mut reply).unwrap();
        serde_json::from_str(&reply).unwrap()
    };
    let bad = ask("{\"op\": \"teleport\"}");
    assert!(
        bad["error"].as_str().unwrap().contains("malformed request"),
        "{bad}"
    );
    let bad = ask("not json");
    assert!(
        bad["error"].as_str().unwrap().contains("malformed request"),
        "{bad}"
    );
    let bad = ask("{\"op\": \"capture\", \"cameras\": [9]}");
    assert!(bad["error"].as_str().unwrap().contains("camera 9"), "{bad}");
    let bad = ask("{\"op\": \"drop\", \"scene\": 0, \"index\": 5, \"objects\": 2}");
    assert!(bad["error"].as_str().unwrap().contains("object 5"), "{bad}");
    let info = ask("{\"op\": \"info\"}");
    assert_eq!(info["lockstep"], true);
    assert_eq!(
        info["cameras"].as_array().unwrap().len(),
        cfg.perception.cameras.len()
    );
    let status = ask("{\"op\": \"drop\", \"scene\": 0, \"index\": 0, \"objects\": 2}");
    assert_eq!(status["objects"], 1, "{status}");
    let status = ask("{\"op\": \"clear\"}");
    assert_eq!(status["objects"], 0, "{status}");
    // The operator sets out an arrangement (VPG's format, its meshes), and names a bad file.
    let data = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let arrange = |case: &std::path::Path| {
        serde_json::json!({
            "op": "arrange",
            "path": case,
            "mesh_dir": data.join("vpg-blocks"),
        })
        .to_string()
    };
    let status = ask(&arrange(&data.join("vpg-arrangements/touching-3.txt")));
    assert_eq!(status["objects"], 3, "{status}");
    let bad = tmp.path().join("bad.txt");
    std::fs::write(&bad, "not an arrangement\n").unwrap();
    let reply = ask(&arrange(&bad));
    assert!(
        reply["error"].as_str().unwrap().contains("bad.txt"),
        "{reply}"
    );
    let mut robot = UdpRobot::connect(child.addr, Duration::from_secs(10)).unwrap();
    robot.bye().unwrap();
    assert!(child.finish().unwrap().lockstep_report.unwrap().bye);
}

#[test]
fn a_controller_counts_and_ignores_malformed_states() {
    // The controller's end of the link under 10⁵ malformed states (truncated, a flipped bit,
    // noise, one byte too many, and a well-formed state carrying a NaN), each burst followed by
    // the one valid answer: it reads only the valid states and counts what it dropped.
    use pushgrasp::control::{Command, Robot, RobotState};
    use pushgrasp::hil::wire::{CommandMsg, StateMsg, COMMAND_LEN, STATE_LEN};
    use rand::{Rng, SeedableRng};
    let plant = UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = plant.local_addr().unwrap();
    let (rounds, burst) = (400u64, 250u64);
    let fake = std::thread::spawn(move || {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4);
        let (mut inbuf, mut out) = ([0u8; 2 * COMMAND_LEN], vec![0u8; STATE_LEN]);
        let mut seq = 0u64;
        // The hello, then `rounds` commands.
        for r in 0..=rounds {
            let (n, from) = plant.recv_from(&mut inbuf).unwrap();
            let cmd = CommandMsg::decode(&inbuf[..n]).unwrap();
            let valid = |seq: u64| StateMsg {
                seq,
                tick: r,
                echo: cmd.seq,
                dof: 7,
                fingers: 2,
                q: [r as f64 * 1e-3; 7],
                ..Default::default()
            };
            if r > 0 {
                for k in 0..burst {
                    let mut b = vec![0u8; STATE_LEN];
                    valid(seq + 1).encode(&mut b);
                    match k % 5 {
                        0 => b.truncate(rng.gen_range(0..STATE_LEN)),
                        1 => b[rng.gen_range(0..STATE_LEN)] ^= 0x04,
                        2 => rng.fill(&mut b[..]),
                        3 => b.push(0),
                        _ => {
                            let mut m = valid(seq + 1);
                            m.q[3] = f64::NAN;
                            m.encode(&mut b);
                        }
                    }
                    plant.send_to(&b, from).unwrap();
                    if k % 50 == 0 {
                        std::thread::sleep(Duration::from_micros(200));
                    }
                }
            }
            seq += 1;
            let len = valid(seq).encode(&mut out);
            plant.send_to(&out[..len], from).unwrap();
        }
    });
    let mut robot = UdpRobot::connect(addr, Duration::from_secs(10)).unwrap();
    let mut state = RobotState {
        q: vec![0.0; 7],
        qd: vec![0.0; 7],
        fingers: vec![0.0; 2],
        ..Default::default()
    };
    let cmd = Command {
        q: vec![0.0; 7],
        qd: vec![0.0; 7],
        finger_target: 0.0,
        finger_force: 0.0,
    };
    for r in 1..=rounds {
        robot.write(&cmd).unwrap();
        robot.tick().unwrap();
        robot.read(&mut state).unwrap();
        assert!(
            state.q.iter().all(|q| q.is_finite()),
            "a malformed state was read"
        );
        assert_eq!(state.q[0], r as f64 * 1e-3, "round {r} read another state");
    }
    fake.join().unwrap();
    let n = rounds * burst;
    // UDP on loopback may drop under a burst: every datagram that arrived was counted.
    let dropped = robot.dropped;
    assert!(dropped.total() > n / 2, "{dropped:?}");
    assert!(dropped.total() <= n, "{dropped:?}");
    assert!(
        dropped.non_finite > 0 && dropped.size > 0 && dropped.checksum > 0,
        "{dropped:?}"
    );
}
