//! Faults injected on a link's sending side, seeded: loss, duplication, reordering, delay with
//! jitter, and one stall (nothing sent for a while, at a seeded moment). Delayed messages wait
//! in a queue reserved up front (nothing allocates per message); `pump` sends those due.

use rand::Rng;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;
use std::net::UdpSocket;
use std::time::{Duration, Instant};

use crate::error::{Error, Result};
use crate::rng::Stream;

/// What to inject (all off by default).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize, clap::Args)]
pub struct FaultConfig {
    /// Fraction of messages lost, in [0, 1].
    #[arg(long, default_value_t = 0.0)]
    pub loss: f64,
    /// Fraction of messages sent twice, in [0, 1].
    #[arg(long, default_value_t = 0.0)]
    pub duplicate: f64,
    /// Fraction of messages held back behind the next one, in [0, 1].
    #[arg(long, default_value_t = 0.0)]
    pub reorder: f64,
    /// Added delay of every message, µs.
    #[arg(long, default_value_t = 0)]
    pub delay_us: u64,
    /// Uniform extra delay in [0, J], µs.
    #[arg(long, default_value_t = 0)]
    pub jitter_us: u64,
    /// One stall of S ms (nothing sent) at a seeded moment in the run's first half.
    #[arg(long, default_value_t = 0)]
    pub stall_ms: u64,
}

impl FaultConfig {
    /// Checks the fractions.
    pub fn validate(&self) -> Result<()> {
        for (f, v) in [
            ("--loss", self.loss),
            ("--duplicate", self.duplicate),
            ("--reorder", self.reorder),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(Error::invalid(
                    f,
                    format!("must be a fraction in [0, 1], got {v}"),
                ));
            }
        }
        Ok(())
    }
    /// The command-line flags that give this configuration (for a child process).
    pub fn to_args(&self) -> Vec<String> {
        vec![
            format!("--loss={}", self.loss),
            format!("--duplicate={}", self.duplicate),
            format!("--reorder={}", self.reorder),
            format!("--delay-us={}", self.delay_us),
            format!("--jitter-us={}", self.jitter_us),
            format!("--stall-ms={}", self.stall_ms),
        ]
    }

    /// Whether anything is injected.
    pub fn any(&self) -> bool {
        *self != FaultConfig::default()
    }
}

const SLOT: usize = 512;

/// What the injector did.
#[derive(Clone, Copy, Debug, Default, Serialize, serde::Deserialize)]
pub struct FaultCounts {
    pub lost: u64,
    pub duplicated: u64,
    pub reordered: u64,
    pub delayed: u64,
    pub stalled: u64,
}

/// A sender with faults.
pub struct Injector {
    cfg: FaultConfig,
    rng: Stream,
    queue: VecDeque<(Instant, usize, [u8; SLOT])>,
    held: Option<(usize, [u8; SLOT])>,
    /// The stall window, from the injector's start.
    stall: Option<(Duration, Duration)>,
    start: Instant,
    pub counts: FaultCounts,
}

impl Injector {
    /// An injector; the stall falls in the first half of `run`.
    pub fn new(cfg: FaultConfig, mut rng: Stream, run: Duration) -> Self {
        let stall = (cfg.stall_ms > 0).then(|| {
            let at = run.mul_f64(rng.gen_range(0.2..0.5));
            (at, at + Duration::from_millis(cfg.stall_ms))
        });
        Self {
            cfg,
            rng,
            queue: VecDeque::with_capacity(4096),
            held: None,
            stall,
            start: Instant::now(),
            counts: FaultCounts::default(),
        }
    }

    /// The stall window (from the start), if one is planned.
    pub fn stall_window(&self) -> Option<(Duration, Duration)> {
        self.stall
    }

    fn raw(sock: &UdpSocket, to: Option<std::net::SocketAddr>, b: &[u8]) -> Result<()> {
        let r = match to {
            Some(a) => sock.send_to(b, a),
            None => sock.send(b),
        };
        match r {
            Ok(_) => Ok(()),
            // A peer not (yet, or no longer) listening is a lost message, not an error.
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => Ok(()),
            Err(e) => Err(Error::invalid("link: send", e.to_string())),
        }
    }

    /// Sends `b` to `to` (or the connected peer) through the faults.
    pub fn send(
        &mut self,
        sock: &UdpSocket,
        to: Option<std::net::SocketAddr>,
        b: &[u8],
    ) -> Result<()> {
        if !self.cfg.any() {
            return Self::raw(sock, to, b);
        }
        let now = self.start.elapsed();
        if self.stall.is_some_and(|(a, z)| now >= a && now < z) {
            self.counts.stalled += 1;
            return Ok(());
        }
        if self.rng.gen_bool(self.cfg.loss) {
            self.counts.lost += 1;
            return Ok(());
        }
        let mut slot = [0u8; SLOT];
        slot[..b.len()].copy_from_slice(b);
        if self.held.is_none() && self.rng.gen_bool(self.cfg.reorder) {
            self.counts.reordered += 1;
            self.held = Some((b.len(), slot));
            return Ok(());
        }
        let copies = if self.rng.gen_bool(self.cfg.duplicate) {
            self.counts.duplicated += 1;
            2
        } else {
            1
        };
        let extra = self.cfg.delay_us
            + if self.cfg.jitter_us > 0 {
                self.rng.gen_range(0..=self.cfg.jitter_us)
            } else {
                0
            };
        for _ in 0..copies {
            if extra == 0 {
                Self::raw(sock, to, b)?;
            } else if self.queue.len() < self.queue.capacity() {
                self.counts.delayed += 1;
                self.queue.push_back((
                    Instant::now() + Duration::from_micros(extra),
                    b.len(),
                    slot,
                ));
            }
        }
        // A held-back message goes out after the one that overtook it.
        if let Some((n, s)) = self.held.take() {
            Self::raw(sock, to, &s[..n])?;
        }
        self.pump(sock, to)
    }

    /// When the next delayed message falls due, if any waits.
    pub fn next_due(&self) -> Option<Instant> {
        self.queue.iter().map(|q| q.0).min()
    }

    /// Sends the delayed messages that are due.
    pub fn pump(&mut self, sock: &UdpSocket, to: Option<std::net::SocketAddr>) -> Result<()> {
        let now = Instant::now();
        // Jitter can make a later message due first: send every due one, in queue order.
        let mut i = 0;
        while i < self.queue.len() {
            if self.queue[i].0 <= now {
                let (_, n, s) = self.queue.remove(i).expect("index in range");
                Self::raw(sock, to, &s[..n])?;
            } else {
                i += 1;
            }
        }
        Ok(())
    }
}
