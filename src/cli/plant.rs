//! `plant`: the simulated cell as a process of its own behind the UDP link.

use anyhow::Result;
use clap::Args;
use std::net::UdpSocket;

use super::{apply_seed, rows, Report};
use pushgrasp::config::Config;
use pushgrasp::hil::faults::FaultConfig;
use pushgrasp::hil::process::{serve, PlantRun, PlantSpec};

#[derive(Args)]
pub struct PlantArgs {
    /// Address to serve the link on (port 0: any free one; the first line of stdout names it).
    #[arg(long, value_name = "ADDR", default_value = "127.0.0.1:30200")]
    listen: String,
    /// Objects of the seeded test-set scene it starts with (0: an empty table; a controller
    /// sets scenes up over the cell channel, as `control --robot udp://` does).
    #[arg(long, default_value_t = 5)]
    objects: usize,
    /// Master seed (overrides the config's `seed`): the scene and the faults' moments.
    #[arg(long)]
    seed: Option<u64>,
    /// Step one tick per command received (reproducible) instead of free-running at real time.
    #[arg(long)]
    lockstep: bool,
    /// Free-running: hold the arm after this many periods without a valid command.
    #[arg(long, default_value_t = 20)]
    timeout_periods: u64,
    /// Free-running: the run's expected length, s (the plant stops 30 s after it without a
    /// goodbye; an injected stall falls in its first half).
    #[arg(long, default_value_t = 10.0)]
    seconds: f64,
    #[command(flatten)]
    faults: FaultConfig,
    /// Ask the OS for SCHED_FIFO, locked memory and a pinned CPU.
    #[arg(long)]
    realtime: bool,
    /// Print one JSON object as the last line of stdout.
    #[arg(long)]
    json: bool,
}

impl Report for PlantRun {
    fn print(&self) {
        println!(
            "plant on {} ({})",
            self.listen,
            if self.lockstep {
                "lockstep"
            } else {
                "free-running"
            }
        );
        if let Some(r) = &self.lockstep_report {
            rows(&[
                ("ticks", r.ticks.to_string()),
                ("commands applied", r.commands_applied.to_string()),
                ("dropped", r.dropped.total().to_string()),
                ("goodbye", r.bye.to_string()),
            ]);
        }
        if let Some(r) = &self.realtime_report {
            rows(&[
                ("ticks", r.ticks.to_string()),
                ("commands applied", r.commands_applied.to_string()),
                ("dropped", r.dropped.total().to_string()),
                ("holds (ticks)", format!("{} ({})", r.holds, r.hold_ticks)),
                ("late periods", r.late_periods.to_string()),
                ("limit violations", r.limit_violations.to_string()),
                (
                    "round trip p50 / p99 / p99.9",
                    format!(
                        "{:.0} / {:.0} / {:.0} µs",
                        self.rtt_us_p50, self.rtt_us_p99, self.rtt_us_p999
                    ),
                ),
                ("goodbye", r.bye.to_string()),
            ]);
        }
    }
}

pub fn plant(mut cfg: Config, a: PlantArgs) -> Result<()> {
    apply_seed(&mut cfg, a.seed);
    let sock =
        UdpSocket::bind(&a.listen).map_err(|e| anyhow::anyhow!("--listen {}: {e}", a.listen))?;
    let spec = PlantSpec {
        objects: a.objects,
        lockstep: a.lockstep,
        timeout_periods: a.timeout_periods,
        seconds: a.seconds,
        faults: a.faults,
        realtime: a.realtime,
    };
    let mut announce = |addr: std::net::SocketAddr| {
        use std::io::Write;
        println!("{}", serde_json::json!({ "listening": addr.to_string() }));
        let _ = std::io::stdout().flush();
    };
    serve(&cfg, &spec, &sock, &mut announce)?.emit(a.json)
}
