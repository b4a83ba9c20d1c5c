//! The link's messages: a fixed-size, versioned, little-endian pair — the plant's measured
//! state and the controller's command — each with a sequence number and a CRC-32 over every
//! byte before it. A message of the wrong size, magic, version or checksum, with a
//! non-finite value, or with a stale or repeated sequence number is dropped and counted
//! (never applied). Encoding and decoding work in caller buffers: nothing allocates.

use serde::Serialize;

/// Arm joints a message carries at most.
pub const MAX_DOF: usize = 7;
/// Finger joints a message carries at most.
pub const MAX_FINGERS: usize = 4;
/// The wire version.
pub const VERSION: u16 = 1;

const STATE_MAGIC: u32 = u32::from_le_bytes(*b"PGST");
const COMMAND_MAGIC: u32 = u32::from_le_bytes(*b"PGCM");

/// Bytes of a state message: header (magic 4, version 2, dof 1, fingers 1, seq 8, tick 8,
/// echo 8) + q, qd (7 × 8 each) + fingers (4 × 8) + gap 8 + table contacts 4 + link 1 +
/// status 1 + 2 reserved + CRC 4.
pub const STATE_LEN: usize = 32 + 2 * MAX_DOF * 8 + MAX_FINGERS * 8 + 8 + 4 + 4 + 4;
/// Bytes of a command message: header (magic 4, version 2, dof 1, reserved 1, seq 8, echo 8)
/// + q, qd (7 × 8 each) + finger target 8 + finger force 8 + CRC 4.
pub const COMMAND_LEN: usize = 24 + 2 * MAX_DOF * 8 + 16 + 4;

/// The link as FRI names its states.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum LinkState {
    /// State is sent; commands are not yet applied.
    Monitoring = 0,
    /// Commands arrive in time and are applied.
    Commanding = 1,
    /// Commands stopped for longer than the timeout: the plant holds the arm.
    Holding = 2,
}

/// The plant's measured state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StateMsg {
    pub seq: u64,
    /// The plant's tick.
    pub tick: u64,
    /// The sequence number of the last command applied (for round-trip times).
    pub echo: u64,
    pub dof: u8,
    pub fingers: u8,
    pub q: [f64; MAX_DOF],
    pub qd: [f64; MAX_DOF],
    pub finger_q: [f64; MAX_FINGERS],
    pub gap: f64,
    pub table_contacts: u32,
    /// A [`LinkState`] as u8.
    pub link: u8,
    /// Bit 0: the plant is holding the arm on its own.
    pub status: u8,
}

/// Command flag: a request for the current state, nothing applied (the first message).
pub const HELLO: u8 = 1;
/// Command flag: the controller is done; the plant stops serving.
pub const BYE: u8 = 2;

/// The controller's command.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CommandMsg {
    pub seq: u64,
    /// [`HELLO`], [`BYE`] or 0.
    pub flags: u8,
    /// The sequence number of the state it answers.
    pub echo: u64,
    pub dof: u8,
    pub q: [f64; MAX_DOF],
    pub qd: [f64; MAX_DOF],
    pub finger_target: f64,
    pub finger_force: f64,
}

/// Why a message was dropped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Drop {
    Size,
    Magic,
    Version,
    Checksum,
    NonFinite,
    /// Joint counts outside 1..=MAX.
    Shape,
    Stale,
    Duplicate,
}

/// Dropped messages by reason.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, serde::Deserialize)]
pub struct Dropped {
    pub size: u64,
    pub magic: u64,
    pub version: u64,
    pub checksum: u64,
    pub non_finite: u64,
    pub shape: u64,
    pub stale: u64,
    pub duplicate: u64,
}

impl Dropped {
    /// Counts one.
    pub fn count(&mut self, d: Drop) {
        *match d {
            Drop::Size => &mut self.size,
            Drop::Magic => &mut self.magic,
            Drop::Version => &mut self.version,
            Drop::Checksum => &mut self.checksum,
            Drop::NonFinite => &mut self.non_finite,
            Drop::Shape => &mut self.shape,
            Drop::Stale => &mut self.stale,
            Drop::Duplicate => &mut self.duplicate,
        } += 1;
    }
    /// All of them.
    pub fn total(&self) -> u64 {
        self.size
            + self.magic
            + self.version
            + self.checksum
            + self.non_finite
            + self.shape
            + self.stale
            + self.duplicate
    }
}

struct Writer<'a> {
    buf: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, b: &[u8]) {
        self.buf[self.at..self.at + b.len()].copy_from_slice(b);
        self.at += b.len();
    }
    fn f64s(&mut self, v: &[f64]) {
        for x in v {
            self.put(&x.to_le_bytes());
        }
    }
    fn seal(&mut self) {
        let crc = crc32fast::hash(&self.buf[..self.at]);
        self.put(&crc.to_le_bytes());
    }
}

struct Reader<'a> {
    buf: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut a = [0u8; N];
        a.copy_from_slice(&self.buf[self.at..self.at + N]);
        self.at += N;
        a
    }
    fn u8(&mut self) -> u8 {
        self.take::<1>()[0]
    }
    fn u16(&mut self) -> u16 {
        u16::from_le_bytes(self.take())
    }
    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }
    fn f64s<const N: usize>(&mut self) -> [f64; N] {
        let mut a = [0.0; N];
        for x in a.iter_mut() {
            *x = f64::from_le_bytes(self.take());
        }
        a
    }
}

/// Size, checksum, magic and version of a received buffer.
fn frame(buf: &[u8], len: usize, magic: u32) -> Result<(), Drop> {
    if buf.len() != len {
        return Err(Drop::Size);
    }
    let body = &buf[..len - 4];
    let crc = u32::from_le_bytes(buf[len - 4..].try_into().expect("4 bytes"));
    if crc32fast::hash(body) != crc {
        return Err(Drop::Checksum);
    }
    if u32::from_le_bytes(buf[..4].try_into().expect("4 bytes")) != magic {
        return Err(Drop::Magic);
    }
    if u16::from_le_bytes(buf[4..6].try_into().expect("2 bytes")) != VERSION {
        return Err(Drop::Version);
    }
    Ok(())
}

fn finite(v: &[f64]) -> bool {
    v.iter().all(|x| x.is_finite())
}

impl StateMsg {
    /// Writes the message into `buf` (at least [`STATE_LEN`] bytes); returns its length.
    pub fn encode(&self, buf: &mut [u8]) -> usize {
        let mut w = Writer { buf, at: 0 };
        w.put(&STATE_MAGIC.to_le_bytes());
        w.put(&VERSION.to_le_bytes());
        w.put(&[self.dof, self.fingers]);
        w.put(&self.seq.to_le_bytes());
        w.put(&self.tick.to_le_bytes());
        w.put(&self.echo.to_le_bytes());
        w.f64s(&self.q);
        w.f64s(&self.qd);
        w.f64s(&self.finger_q);
        w.f64s(&[self.gap]);
        w.put(&self.table_contacts.to_le_bytes());
        w.put(&[self.link, self.status, 0, 0]);
        w.seal();
        w.at
    }

    /// Reads a received buffer, or why it must be dropped.
    pub fn decode(buf: &[u8]) -> Result<Self, Drop> {
        frame(buf, STATE_LEN, STATE_MAGIC)?;
        let mut r = Reader { buf, at: 6 };
        let (dof, fingers) = (r.u8(), r.u8());
        let m = StateMsg {
            dof,
            fingers,
            seq: r.u64(),
            tick: r.u64(),
            echo: r.u64(),
            q: r.f64s(),
            qd: r.f64s(),
            finger_q: r.f64s(),
            gap: r.f64s::<1>()[0],
            table_contacts: r.u32(),
            link: r.u8(),
            status: r.u8(),
        };
        let _ = r.u16();
        if !(1..=MAX_DOF as u8).contains(&m.dof) || m.fingers as usize > MAX_FINGERS || m.link > 2 {
            return Err(Drop::Shape);
        }
        if !(finite(&m.q) && finite(&m.qd) && finite(&m.finger_q) && m.gap.is_finite()) {
            return Err(Drop::NonFinite);
        }
        Ok(m)
    }
}

impl CommandMsg {
    /// Writes the message into `buf` (at least [`COMMAND_LEN`] bytes); returns its length.
    pub fn encode(&self, buf: &mut [u8]) -> usize {
        let mut w = Writer { buf, at: 0 };
        w.put(&COMMAND_MAGIC.to_le_bytes());
        w.put(&VERSION.to_le_bytes());
        w.put(&[self.dof, self.flags]);
        w.put(&self.seq.to_le_bytes());
        w.put(&self.echo.to_le_bytes());
        w.f64s(&self.q);
        w.f64s(&self.qd);
        w.f64s(&[self.finger_target, self.finger_force]);
        w.seal();
        w.at
    }

    /// Reads a received buffer, or why it must be dropped.
    pub fn decode(buf: &[u8]) -> Result<Self, Drop> {
        frame(buf, COMMAND_LEN, COMMAND_MAGIC)?;
        let mut r = Reader { buf, at: 6 };
        let dof = r.u8();
        let flags = r.u8();
        let seq = r.u64();
        let echo = r.u64();
        let q = r.f64s();
        let qd = r.f64s();
        let [finger_target, finger_force] = r.f64s::<2>();
        let m = CommandMsg {
            seq,
            flags,
            echo,
            dof,
            q,
            qd,
            finger_target,
            finger_force,
        };
        if !(1..=MAX_DOF as u8).contains(&m.dof) || m.flags > (HELLO | BYE) {
            return Err(Drop::Shape);
        }
        if !(finite(&m.q)
            && finite(&m.qd)
            && m.finger_target.is_finite()
            && m.finger_force.is_finite())
        {
            return Err(Drop::NonFinite);
        }
        Ok(m)
    }
}

/// Accepts only sequence numbers above the last accepted one.
#[derive(Clone, Copy, Debug, Default)]
pub struct SeqFilter {
    last: Option<u64>,
}

impl SeqFilter {
    /// Whether `seq` is new; `Err` says why not.
    pub fn accept(&mut self, seq: u64) -> Result<(), Drop> {
        match self.last {
            Some(l) if seq == l => Err(Drop::Duplicate),
            Some(l) if seq < l => Err(Drop::Stale),
            _ => {
                self.last = Some(seq);
                Ok(())
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn state() -> StateMsg {
        StateMsg {
            seq: 7,
            tick: 1234,
            echo: 6,
            dof: 7,
            fingers: 2,
            q: [0.1, -0.2, 0.3, -1.4, 0.5, 0.6, -0.7],
            qd: [0.01; MAX_DOF],
            finger_q: [0.03, 0.031, 0.0, 0.0],
            gap: 0.061,
            table_contacts: 0,
            link: LinkState::Commanding as u8,
            status: 0,
        }
    }

    #[test]
    fn messages_round_trip_bit_for_bit() {
        let mut buf = [0u8; STATE_LEN];
        let s = state();
        assert_eq!(s.encode(&mut buf), STATE_LEN);
        assert_eq!(StateMsg::decode(&buf), Ok(s));
        let c = CommandMsg {
            seq: 9,
            flags: 0,
            echo: 7,
            dof: 7,
            q: s.q,
            qd: s.qd,
            finger_target: 0.02,
            finger_force: 40.0,
        };
        let mut cb = [0u8; COMMAND_LEN];
        assert_eq!(c.encode(&mut cb), COMMAND_LEN);
        assert_eq!(CommandMsg::decode(&cb), Ok(c));
    }

    #[test]
    fn every_kind_of_malformed_message_is_dropped_and_counted() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut good = [0u8; STATE_LEN];
        state().encode(&mut good);
        let mut dropped = Dropped::default();
        let n = 100_000;
        for k in 0..n {
            let mut b = good.to_vec();
            let expect = match k % 6 {
                0 => {
                    // Wrong size.
                    let len = rng.gen_range(0..2 * STATE_LEN);
                    b.resize(if len == STATE_LEN { len + 1 } else { len }, 0);
                    Drop::Size
                }
                1 => {
                    // A flipped bit anywhere: the checksum catches it.
                    let i = rng.gen_range(0..STATE_LEN);
                    b[i] ^= 1 << rng.gen_range(0..8);
                    Drop::Checksum
                }
                2..=4 => {
                    // Valid checksum over a bad body: magic, version, non-finite.
                    let mut s = state();
                    let reason = match k % 6 {
                        2 => Drop::NonFinite,
                        3 => Drop::Shape,
                        _ => Drop::Magic,
                    };
                    match reason {
                        Drop::NonFinite => {
                            s.q[rng.gen_range(0..MAX_DOF)] =
                                [f64::NAN, f64::INFINITY, f64::NEG_INFINITY][k % 3]
                        }
                        Drop::Shape => s.dof = 8 + rng.gen_range(0..200),
                        _ => {}
                    }
                    s.encode(&mut b);
                    if reason == Drop::Magic {
                        b[0] ^= 0xff;
                        let crc = crc32fast::hash(&b[..STATE_LEN - 4]);
                        b[STATE_LEN - 4..].copy_from_slice(&crc.to_le_bytes());
                    }
                    reason
                }
                _ => {
                    b[4] = 2; // version 2
                    let crc = crc32fast::hash(&b[..STATE_LEN - 4]);
                    b[STATE_LEN - 4..].copy_from_slice(&crc.to_le_bytes());
                    Drop::Version
                }
            };
            match StateMsg::decode(&b) {
                Ok(_) => panic!("message {k} applied"),
                Err(d) => {
                    assert_eq!(d, expect, "message {k}");
                    dropped.count(d);
                }
            }
        }
        assert_eq!(dropped.total(), n as u64);
        // Commands: random bytes of the right size never decode.
        for _ in 0..n {
            let mut b = [0u8; COMMAND_LEN];
            rng.fill(&mut b[..]);
            assert!(CommandMsg::decode(&b).is_err());
        }
        // Sequence numbers: repeats and older ones are refused.
        let mut f = SeqFilter::default();
        assert!(f.accept(5).is_ok());
        assert_eq!(f.accept(5), Err(Drop::Duplicate));
        assert_eq!(f.accept(4), Err(Drop::Stale));
        assert!(f.accept(6).is_ok());
    }
}
