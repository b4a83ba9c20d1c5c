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

fn net(what: &str, e: std::io::Error) -> Error {
    Error::invalid(format!("link: {what}"), e.to_string())
}

/// What the plant end saw.
#[derive(Clone, Debug, Default, Serialize)]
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

/// Serves `robot` in lockstep on `sock`: a hello gets the current state; each new command is
/// applied, one tick stepped, and the state after it sent back. Stops on a goodbye or after
/// `idle` without a valid message.
pub fn serve_lockstep<R: Robot>(
    robot: &mut R,
    sock: &UdpSocket,
    idle: Duration,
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
    loop {
        let (n, from) = match sock.recv_from(&mut inbuf) {
            Ok(x) => x,
            Err(e)
                if matches!(
                    e.kind(),
                    std::io::ErrorKind::WouldBlock | std::io::ErrorKind::TimedOut
                ) =>
            {
                return Ok(rep);
            }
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
        let m = &self.last;
        s.q.copy_from_slice(&m.q[..self.dof]);
        s.qd.copy_from_slice(&m.qd[..self.dof]);
        let nf = s.fingers.len().min(m.fingers as usize);
        s.fingers[..nf].copy_from_slice(&m.finger_q[..nf]);
        s.gripper_gap = m.gap;
        s.table_contacts = m.table_contacts;
        Ok(())
    }

    fn write(&mut self, c: &Command) -> Result<()> {
        let mut m = CommandMsg {
            dof: self.dof as u8,
            finger_target: c.finger_target,
            finger_force: c.finger_force,
            ..Default::default()
        };
        m.q[..self.dof].copy_from_slice(&c.q);
        m.qd[..self.dof].copy_from_slice(&c.qd);
        self.send(&m)
    }

    fn tick(&mut self) -> Result<()> {
        self.await_reply()
    }
}
