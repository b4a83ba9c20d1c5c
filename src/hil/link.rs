//! The two ends of the link. The plant end serves a [`Robot`] (the simulated iiwa in its
//! world) over UDP; the controller end, [`UdpRobot`], is a `Robot` backend whose state and
//! command travel over the link — the controller runs unchanged over either. In lockstep the
//! plant steps one tick per command received and answers with the state after it, so a
//! lockstep run repeats the in-process run tick for tick. Neither end allocates per message.

use serde::Serialize;
use std::net::{SocketAddr, UdpSocket};
use std::time::{Duration, Instant};

use super::wire::{
    CommandMsg, Dropped, LinkState, SeqFilter, StateMsg, BYE, COMMAND_LEN, HELLO, MAX_DOF,
    MAX_FINGERS, STATE_LEN,
};
use crate::control::{Command, Robot, RobotState};
use crate::error::{Error, Result};

/// Waits until `sock` has a datagram or `timeout` passes (ppoll: a high-resolution timer; a
/// socket read timeout would round up to the kernel's tick, several ms). True when readable.
fn wait_readable(sock: &UdpSocket, timeout: Duration) -> bool {
    use std::os::fd::AsRawFd;
    let mut fds = libc::pollfd {
        fd: sock.as_raw_fd(),
        events: libc::POLLIN,
        revents: 0,
    };
    let ts = libc::timespec {
        tv_sec: timeout.as_secs() as libc::time_t,
        tv_nsec: timeout.subsec_nanos() as libc::c_long,
    };
    // SAFETY: one valid pollfd, a valid timespec, no signal mask.
    unsafe { libc::ppoll(&mut fds, 1, &ts, std::ptr::null()) > 0 }
}

/// Whether a read failed only because nothing arrived within its timeout.
pub(crate) fn nothing_yet(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
    )
}

fn net(what: &str, e: std::io::Error) -> Error {
    Error::invalid(format!("link: {what}"), e.to_string())
}

/// What the plant end saw.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize)]
pub struct PlantReport {
    pub ticks: u64,
    pub commands_applied: u64,
    pub dropped: Dropped,
    /// Whether the controller said goodbye (else the link went idle).
    pub bye: bool,
}

fn state_msg(seq: u64, tick: u64, echo: u64, s: &RobotState, link: LinkState) -> StateMsg {
    let mut m = StateMsg {
        seq,
        tick,
        echo,
        dof: s.q.len() as u8,
        fingers: s.fingers.len().min(MAX_FINGERS) as u8,
        gap: s.gripper_gap,
        table_contacts: s.table_contacts,
        link: link as u8,
        ..Default::default()
    };
    m.q[..s.q.len()].copy_from_slice(&s.q);
    m.qd[..s.qd.len()].copy_from_slice(&s.qd);
    let nf = s.fingers.len().min(MAX_FINGERS);
    m.finger_q[..nf].copy_from_slice(&s.fingers[..nf]);
    m
}

/// A received state into the controller's buffers (the first `dof` joints).
fn state_into(m: &StateMsg, dof: usize, s: &mut RobotState) {
    s.q.copy_from_slice(&m.q[..dof]);
    s.qd.copy_from_slice(&m.qd[..dof]);
    let nf = s.fingers.len().min(m.fingers as usize);
    s.fingers[..nf].copy_from_slice(&m.finger_q[..nf]);
    s.gripper_gap = m.gap;
    s.table_contacts = m.table_contacts;
}

/// A command as the wire carries it (sequence numbers filled in by the sender).
fn command_msg(c: &Command, dof: usize) -> CommandMsg {
    let mut m = CommandMsg {
        dof: dof as u8,
        finger_target: c.finger_target,
        finger_force: c.finger_force,
        ..Default::default()
    };
    m.q[..dof].copy_from_slice(&c.q);
    m.qd[..dof].copy_from_slice(&c.qd);
    m
}

/// Serves `robot` in lockstep on `sock`: a hello gets the current state; each new command is
/// applied, one tick stepped, and the state after it sent back. Stops on a goodbye or after
/// `idle` without a valid message.
pub fn serve_lockstep<R: Robot>(
    robot: &mut R,
    sock: &UdpSocket,
    idle: Duration,
) -> Result<PlantReport> {
    serve_lockstep_with(robot, sock, idle, &mut |_| Ok(()))
}

/// As [`serve_lockstep`], with `between(robot)` run whenever the plant waits for a command
/// (the cell channel's requests are answered there, between two ticks).
pub fn serve_lockstep_with<R: Robot>(
    robot: &mut R,
    sock: &UdpSocket,
    idle: Duration,
    between: &mut dyn FnMut(&mut R) -> Result<()>,
) -> Result<PlantReport> {
    let dof = robot.dof();
    if dof > MAX_DOF {
        return Err(Error::invalid(
            "link",
            format!("{dof} joints; the wire carries {MAX_DOF}"),
        ));
    }
    sock.set_read_timeout(Some(idle))
        .map_err(|e| net("timeout", e))?;
    let mut state = RobotState {
        q: vec![0.0; dof],
        qd: vec![0.0; dof],
        fingers: vec![0.0; MAX_FINGERS],
        ..Default::default()
    };
    // Finger count: read once to size it.
    robot.read(&mut state)?;
    let mut cmd = Command {
        q: vec![0.0; dof],
        qd: vec![0.0; dof],
        finger_target: 0.0,
        finger_force: 0.0,
    };
    let mut rep = PlantReport::default();
    let mut filter = SeqFilter::default();
    let (mut inbuf, mut outbuf) = ([0u8; 2 * COMMAND_LEN], [0u8; STATE_LEN]);
    let mut seq = 0u64;
    let mut link = LinkState::Monitoring;
    let mut waiting_since = Instant::now();
    loop {
        between(robot)?;
        if !wait_readable(sock, Duration::from_millis(1)) {
            if waiting_since.elapsed() > idle {
                return Ok(rep);
            }
            continue;
        }
        let (n, from) = match sock.recv_from(&mut inbuf) {
            Ok(x) => x,
            Err(e) if nothing_yet(&e) => continue,
            Err(e) => return Err(net("receive", e)),
        };
        let m = match CommandMsg::decode(&inbuf[..n]).and_then(|m| filter.accept(m.seq).map(|_| m))
        {
            Ok(m) => m,
            Err(d) => {
                rep.dropped.count(d);
                continue;
            }
        };
        waiting_since = Instant::now();
        if m.flags & BYE != 0 {
            rep.bye = true;
            return Ok(rep);
        }
        if m.flags & HELLO == 0 {
            if m.dof as usize != dof {
                rep.dropped.count(super::wire::Drop::Shape);
                continue;
            }
            cmd.q.copy_from_slice(&m.q[..dof]);
            cmd.qd.copy_from_slice(&m.qd[..dof]);
            cmd.finger_target = m.finger_target;
            cmd.finger_force = m.finger_force;
            robot.write(&cmd)?;
            robot.tick()?;
            rep.ticks += 1;
            rep.commands_applied += 1;
            link = LinkState::Commanding;
        }
        robot.read(&mut state)?;
        seq += 1;
        let len = state_msg(seq, rep.ticks, m.seq, &state, link).encode(&mut outbuf);
        sock.send_to(&outbuf[..len], from)
            .map_err(|e| net("send", e))?;
    }
}

/// The controller's end: a [`Robot`] whose state arrives over the link.
pub struct UdpRobot {
    sock: UdpSocket,
    dof: usize,
    last: StateMsg,
    seq: u64,
    filter: SeqFilter,
    /// Messages dropped on this side, by reason.
    pub dropped: Dropped,
    timeout: Duration,
    sent_at: Instant,
    /// Round-trip times of the replies, µs (reserved up front: pushing does not allocate
    /// until the reservation is used up).
    pub rtt_us: Vec<f64>,
    inbuf: [u8; 2 * STATE_LEN],
    outbuf: [u8; COMMAND_LEN],
}

impl UdpRobot {
    /// Connects to a plant at `plant` and reads its first state (lockstep).
    pub fn connect(plant: SocketAddr, timeout: Duration) -> Result<Self> {
        let sock = UdpSocket::bind(("127.0.0.1", 0)).map_err(|e| net("bind", e))?;
        sock.connect(plant).map_err(|e| net("connect", e))?;
        sock.set_read_timeout(Some(timeout))
            .map_err(|e| net("timeout", e))?;
        let mut r = Self {
            sock,
            dof: 0,
            last: StateMsg::default(),
            seq: 0,
            filter: SeqFilter::default(),
            dropped: Dropped::default(),
            timeout,
            sent_at: Instant::now(),
            rtt_us: Vec::with_capacity(1 << 20),
            inbuf: [0; 2 * STATE_LEN],
            outbuf: [0; COMMAND_LEN],
        };
        r.send(&CommandMsg {
            flags: HELLO,
            dof: 1,
            ..Default::default()
        })?;
        r.await_reply()?;
        r.dof = r.last.dof as usize;
        Ok(r)
    }

    fn send(&mut self, m: &CommandMsg) -> Result<()> {
        self.seq += 1;
        let m = CommandMsg {
            seq: self.seq,
            ..*m
        };
        let n = m.encode(&mut self.outbuf);
        self.sent_at = Instant::now();
        self.sock
            .send(&self.outbuf[..n])
            .map_err(|e| net("send", e))?;
        Ok(())
    }

    /// Waits for the state answering the last command sent.
    fn await_reply(&mut self) -> Result<()> {
        let deadline = Instant::now() + self.timeout;
        loop {
            let n = match self.sock.recv(&mut self.inbuf) {
                Ok(n) => n,
                Err(e) => {
                    return Err(Error::invalid(
                        "link",
                        format!("no state from the plant within {:?} ({e})", self.timeout),
                    ))
                }
            };
            match StateMsg::decode(&self.inbuf[..n])
                .and_then(|m| self.filter.accept(m.seq).map(|_| m))
            {
                Ok(m) if m.echo == self.seq => {
                    if self.rtt_us.len() < self.rtt_us.capacity() {
                        self.rtt_us.push(self.sent_at.elapsed().as_secs_f64() * 1e6);
                    }
                    self.last = m;
                    return Ok(());
                }
                Ok(_) => self.dropped.count(super::wire::Drop::Stale),
                Err(d) => self.dropped.count(d),
            }
            if Instant::now() > deadline {
                return Err(Error::invalid(
                    "link",
                    "the plant answered no command in time",
                ));
            }
        }
    }

    /// Tells the plant the run is over.
    pub fn bye(&mut self) -> Result<()> {
        self.send(&CommandMsg {
            flags: BYE,
            dof: 1,
            ..Default::default()
        })
    }
}

impl Robot for UdpRobot {
    fn dof(&self) -> usize {
        self.dof
    }

    fn read(&mut self, s: &mut RobotState) -> Result<()> {
        state_into(&self.last, self.dof, s);
        Ok(())
    }

    fn write(&mut self, c: &Command) -> Result<()> {
        let m = command_msg(c, self.dof);
        self.send(&m)
    }

    fn tick(&mut self) -> Result<()> {
        self.await_reply()
    }
}

/// How the free-running plant runs.
#[derive(Clone, Debug)]
pub struct PlantOptions {
    /// The period, s (1 ms: FRI's).
    pub period: Duration,
    /// Hold the arm after this many periods without a valid command.
    pub timeout_periods: u64,
    /// Stop after this many ticks (0: on a goodbye).
    pub ticks: u64,
    /// The run's expected length (the injected stall falls in its first half).
    pub run: Duration,
    pub faults: super::faults::FaultConfig,
    pub seed: u64,
    /// Arm joint limits (lower, upper), rad, for the excursion count.
    pub limits: Vec<(f64, f64)>,
}

/// What the free-running plant saw.
#[derive(Clone, Debug, Default, Serialize, serde::Deserialize)]
pub struct RealtimeReport {
    pub ticks: u64,
    pub commands_applied: u64,
    pub dropped: Dropped,
    /// Times the plant held the arm on its own (command timeout), and the ticks it held.
    pub holds: u64,
    pub hold_ticks: u64,
    /// Periods the plant itself finished late.
    pub late_periods: u64,
    /// Ticks with a joint beyond its limits, and the largest excursion, rad.
    pub limit_violations: u64,
    pub max_limit_excursion_rad: f64,
    pub faults: super::faults::FaultCounts,
    /// The plant side's stall window, s from its start, when one was injected.
    pub stall_s: Option<(f64, f64)>,
    pub bye: bool,
    /// Round trips (state sent → the command answering it received), (s from the start, µs);
    /// reserved up front.
    #[serde(skip)]
    pub rtt_us: Vec<(f64, f64)>,
}

/// Serves `robot` free-running: every period it applies the newest valid command (holding the
/// arm where it is once commands stop for `timeout_periods`), steps one tick, and sends the
/// measured state to the controller that said hello, through the injected faults;
/// `between(robot)` runs once a period before the step (the cell channel's requests).
pub fn serve_realtime<R: Robot>(
    robot: &mut R,
    sock: &UdpSocket,
    opts: &PlantOptions,
    between: &mut dyn FnMut(&mut R) -> Result<()>,
) -> Result<RealtimeReport> {
    let dof = robot.dof();
    if dof > MAX_DOF || opts.limits.len() != dof {
        return Err(Error::invalid(
            "link",
            format!("{dof} joints, {} limits", opts.limits.len()),
        ));
    }
    sock.set_nonblocking(true)
        .map_err(|e| net("non-blocking", e))?;
    let mut faults = super::faults::Injector::new(
        opts.faults,
        crate::rng::Seeds::new(opts.seed).stream("plant_faults"),
        opts.run,
    );
    let mut state = RobotState {
        q: vec![0.0; dof],
        qd: vec![0.0; dof],
        fingers: vec![0.0; MAX_FINGERS],
        ..Default::default()
    };
    robot.read(&mut state)?;
    let mut cmd = Command {
        q: state.q.clone(),
        qd: vec![0.0; dof],
        finger_target: 0.0,
        finger_force: 0.0,
    };
    let mut hold = cmd.clone();
    let mut rep = RealtimeReport {
        stall_s: faults
            .stall_window()
            .map(|(a, b)| (a.as_secs_f64(), b.as_secs_f64())),
        rtt_us: Vec::with_capacity(opts.ticks.min(1 << 22) as usize),
        ..Default::default()
    };
    let started = Instant::now();
    let mut sent: Box<[Option<Instant>; RING]> = Box::new([None; RING]);
    let mut filter = SeqFilter::default();
    let (mut inbuf, mut outbuf) = ([0u8; 2 * COMMAND_LEN], [0u8; STATE_LEN]);
    let (mut seq, mut echo, mut last_rx) = (0u64, 0u64, 0u64);
    let mut peer: Option<SocketAddr> = None;
    let mut link = LinkState::Monitoring;
    let mut next = Instant::now() + opts.period;
    while opts.ticks == 0 || rep.ticks < opts.ticks {
        // Until this period's deadline: take every message as it arrives (so a command's round
        // trip is timed when it lands), then step.
        loop {
            let now = Instant::now();
            if now >= next {
                break;
            }
            let until = faults.next_due().map_or(next, |d| d.min(next)).max(now);
            if !wait_readable(sock, until - now) {
                faults.pump(sock, peer)?;
                continue;
            }
            let (n, from) = match sock.recv_from(&mut inbuf) {
                Ok(x) => x,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock
                            | std::io::ErrorKind::TimedOut
                            | std::io::ErrorKind::ConnectionRefused
                    ) =>
                {
                    faults.pump(sock, peer)?;
                    continue;
                }
                Err(e) => return Err(net("receive", e)),
            };
            let m = match CommandMsg::decode(&inbuf[..n])
                .and_then(|m| filter.accept(m.seq).map(|_| m))
            {
                Ok(m) => m,
                Err(d) => {
                    rep.dropped.count(d);
                    continue;
                }
            };
            if m.flags & BYE != 0 {
                rep.bye = true;
                rep.faults = faults.counts;
                return Ok(rep);
            }
            peer = Some(from);
            if m.flags & HELLO != 0 {
                continue;
            }
            if m.dof as usize != dof {
                rep.dropped.count(super::wire::Drop::Shape);
                continue;
            }
            if let Some(t) = sent[(m.echo as usize) % RING].take() {
                if rep.rtt_us.len() < rep.rtt_us.capacity() {
                    let now = Instant::now();
                    rep.rtt_us
                        .push(((now - started).as_secs_f64(), (now - t).as_secs_f64() * 1e6));
                }
            }
            cmd.q.copy_from_slice(&m.q[..dof]);
            cmd.qd.copy_from_slice(&m.qd[..dof]);
            cmd.finger_target = m.finger_target;
            cmd.finger_force = m.finger_force;
            echo = m.seq;
            last_rx = rep.ticks;
            rep.commands_applied += 1;
            link = LinkState::Commanding;
        }
        if link == LinkState::Commanding && rep.ticks - last_rx > opts.timeout_periods {
            // Commands stopped: hold the arm where it is (fingers as last commanded).
            link = LinkState::Holding;
            rep.holds += 1;
            hold.q.copy_from_slice(&state.q);
            hold.qd.iter_mut().for_each(|v| *v = 0.0);
            hold.finger_target = cmd.finger_target;
            hold.finger_force = cmd.finger_force;
            tracing::warn!(
                tick = rep.ticks,
                periods = opts.timeout_periods,
                "no command: the plant holds the arm"
            );
        }
        between(robot)?;
        if link == LinkState::Holding {
            rep.hold_ticks += 1;
            robot.write(&hold)?;
        } else {
            robot.write(&cmd)?;
        }
        robot.tick()?;
        rep.ticks += 1;
        robot.read(&mut state)?;
        let mut worst = 0.0f64;
        for (q, (lo, hi)) in state.q.iter().zip(&opts.limits) {
            worst = worst.max(lo - q).max(q - hi);
        }
        if worst > 0.0 {
            rep.limit_violations += 1;
            rep.max_limit_excursion_rad = rep.max_limit_excursion_rad.max(worst);
        }
        if let Some(to) = peer {
            seq += 1;
            let len = state_msg(seq, rep.ticks, echo, &state, link).encode(&mut outbuf);
            sent[(seq as usize) % RING] = Some(Instant::now());
            faults.send(sock, Some(to), &outbuf[..len])?;
        }
        faults.pump(sock, peer)?;
        let now = Instant::now();
        if now > next + opts.period {
            rep.late_periods += 1;
            next = now;
        }
        next += opts.period;
    }
    rep.faults = faults.counts;
    Ok(rep)
}

const RING: usize = 4096;

/// The controller's end of a free-running link: each `tick` waits for the plant's next state.
pub struct FreeRobot {
    sock: UdpSocket,
    dof: usize,
    last: StateMsg,
    seq: u64,
    filter: SeqFilter,
    faults: super::faults::Injector,
    sent: Box<[Option<Instant>; RING]>,
    period: Duration,
    timeout: Duration,
    last_arrival: Option<Instant>,
    /// Messages dropped on this side, by reason.
    pub dropped: Dropped,
    /// Round-trip times (command sent → a state echoing it), µs, and inter-arrival jitter
    /// |Δt − period|, µs; with the arrival time (s from connect) of each RTT sample.
    pub rtt_us: Vec<(f64, f64)>,
    pub jitter_us: Vec<f64>,
    /// Plant periods whose state never arrived, states that arrived over 1.5 periods apart,
    /// and waits over 20 periods (the link stalled).
    pub missed_periods: u64,
    pub late_periods: u64,
    pub stalls: u64,
    started: Instant,
    inbuf: [u8; 2 * STATE_LEN],
    outbuf: [u8; COMMAND_LEN],
}

impl FreeRobot {
    /// Says hello to the plant at `plant` until its first state arrives.
    pub fn connect(
        plant: SocketAddr,
        period: Duration,
        timeout: Duration,
        faults: super::faults::FaultConfig,
        seed: u64,
        run: Duration,
    ) -> Result<Self> {
        let sock = UdpSocket::bind(("127.0.0.1", 0)).map_err(|e| net("bind", e))?;
        sock.connect(plant).map_err(|e| net("connect", e))?;
        sock.set_nonblocking(true)
            .map_err(|e| net("non-blocking", e))?;
        let mut r = Self {
            sock,
            dof: 0,
            last: StateMsg::default(),
            seq: 0,
            filter: SeqFilter::default(),
            faults: super::faults::Injector::new(
                faults,
                crate::rng::Seeds::new(seed).stream("controller_faults"),
                run,
            ),
            sent: Box::new([None; RING]),
            period,
            timeout,
            last_arrival: None,
            dropped: Dropped::default(),
            rtt_us: Vec::with_capacity(1 << 21),
            jitter_us: Vec::with_capacity(1 << 21),
            missed_periods: 0,
            late_periods: 0,
            stalls: 0,
            started: Instant::now(),
            inbuf: [0; 2 * STATE_LEN],
            outbuf: [0; COMMAND_LEN],
        };
        let deadline = Instant::now() + timeout;
        while r.dof == 0 {
            if Instant::now() > deadline {
                return Err(Error::invalid(
                    "link",
                    format!("no state from {plant} within {timeout:?}"),
                ));
            }
            r.send(
                &CommandMsg {
                    flags: HELLO,
                    dof: 1,
                    ..Default::default()
                },
                false,
            )?;
            wait_readable(&r.sock, period * 5);
            if let Ok(n) = r.sock.recv(&mut r.inbuf) {
                if let Ok(m) = StateMsg::decode(&r.inbuf[..n]) {
                    r.filter.accept(m.seq).ok();
                    r.last = m;
                    r.dof = m.dof as usize;
                }
            }
        }
        r.last_arrival = Some(Instant::now());
        Ok(r)
    }

    fn send(&mut self, m: &CommandMsg, inject: bool) -> Result<()> {
        self.seq += 1;
        let m = CommandMsg {
            seq: self.seq,
            echo: self.last.seq,
            ..*m
        };
        let n = m.encode(&mut self.outbuf);
        self.sent[(self.seq as usize) % RING] = Some(Instant::now());
        if inject {
            self.faults.send(&self.sock, None, &self.outbuf[..n])
        } else {
            match self.sock.send(&self.outbuf[..n]) {
                // The plant not (or no longer) listening: the message is lost, as on a wire.
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(()),
                r => r.map(|_| ()).map_err(|e| net("send", e)),
            }
        }
    }

    /// Tells the plant the run is over (sent a few times: the link may lose one).
    pub fn bye(&mut self) -> Result<()> {
        for _ in 0..3 {
            self.send(
                &CommandMsg {
                    flags: BYE,
                    dof: 1,
                    ..Default::default()
                },
                false,
            )?;
        }
        Ok(())
    }

    /// This side's stall window (from connect), when one was injected.
    pub fn stall_window(&self) -> Option<(Duration, Duration)> {
        self.faults.stall_window()
    }

    /// What the plant last reported of the link.
    pub fn link(&self) -> u8 {
        self.last.link
    }
}

impl Robot for FreeRobot {
    fn dof(&self) -> usize {
        self.dof
    }

    fn read(&mut self, s: &mut RobotState) -> Result<()> {
        state_into(&self.last, self.dof, s);
        Ok(())
    }

    fn write(&mut self, c: &Command) -> Result<()> {
        let m = command_msg(c, self.dof);
        self.send(&m, true)
    }

    /// Waits for the plant's next state.
    fn tick(&mut self) -> Result<()> {
        let start = Instant::now();
        let mut stalled = false;
        loop {
            self.faults.pump(&self.sock, None)?;
            wait_readable(&self.sock, Duration::from_micros(100));
            let n = match self.sock.recv(&mut self.inbuf) {
                Ok(n) => n,
                Err(e)
                    if matches!(
                        e.kind(),
                        std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                    ) =>
                {
                    if !stalled && start.elapsed() > self.period * 20 {
                        stalled = true;
                        self.stalls += 1;
                        tracing::warn!(
                            after_ms = start.elapsed().as_millis() as u64,
                            "the link stalled: waiting for the plant"
                        );
                    }
                    if start.elapsed() > self.timeout {
                        return Err(Error::invalid(
                            "link",
                            format!("no state from the plant for {:?}", self.timeout),
                        ));
                    }
                    continue;
                }
                Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => continue,
                Err(e) => return Err(net("receive", e)),
            };
            let m = match StateMsg::decode(&self.inbuf[..n]) {
                Ok(m) => m,
                Err(d) => {
                    self.dropped.count(d);
                    continue;
                }
            };
            let prev = self.last.seq;
            if let Err(d) = self.filter.accept(m.seq) {
                self.dropped.count(d);
                continue;
            }
            let now = Instant::now();
            if m.seq > prev + 1 {
                self.missed_periods += m.seq - prev - 1;
            }
            if let Some(t) = self.last_arrival {
                let dt = now - t;
                if dt > self.period.mul_f64(1.5) {
                    self.late_periods += 1;
                }
                if self.jitter_us.len() < self.jitter_us.capacity() {
                    self.jitter_us
                        .push((dt.as_secs_f64() - self.period.as_secs_f64()).abs() * 1e6);
                }
            }
            self.last_arrival = Some(now);
            if m.echo > 0 && m.echo != self.last.echo {
                if let Some(t) = self.sent[(m.echo as usize) % RING].take() {
                    if self.rtt_us.len() < self.rtt_us.capacity() {
                        self.rtt_us.push((
                            (now - self.started).as_secs_f64(),
                            (now - t).as_secs_f64() * 1e6,
                        ));
                    }
                }
            }
            self.last = m;
            return Ok(());
        }
    }
}
