//! The `pushgrasp` binary does not link libtorch (it would spend half a second loading it at
//! every start): the commands that run the Q-networks are handed to `pushgrasp-nets`, the same
//! command line with the nets linked, installed beside it (`cargo build --release` builds
//! both; under `cargo run`, which builds only this one, it is built first). The process is
//! replaced (same pid, signals and exit status), with the same arguments.

use std::os::unix::process::CommandExt;
use std::path::Path;

use super::bench::BenchCommand;
use super::Command;

impl Command {
    /// Whether the command runs the Q-networks (a learned policy, training, their benches).
    pub fn needs_nets(&self) -> bool {
        let model = |policy: &str| policy.starts_with("model:");
        match self {
            Command::Train(_) | Command::Report(_) => true,
            Command::Eval(a) => model(&a.policy),
            Command::Demo(a) => a.policy.as_deref().is_none_or(model),
            Command::Decide(a) => !matches!(a.model.as_str(), "geometric" | "random"),
            Command::Bench(b) => match b {
                BenchCommand::Nets(_) | BenchCommand::Rotate(_) | BenchCommand::Decision(_) => true,
                BenchCommand::Sim(_) | BenchCommand::Perception(_) | BenchCommand::Hil(_) => false,
            },
            _ => false,
        }
    }
}

/// Replaces this process with `pushgrasp-nets` and the same arguments; returns only the
/// reason it could not.
pub fn exec() -> anyhow::Error {
    let nets = match std::env::current_exe() {
        Ok(me) => nets_beside(&me),
        Err(e) => return anyhow::anyhow!("finding this binary's directory: {e}"),
    };
    if let Err(e) = build_under_cargo_run(&nets) {
        return e;
    }
    if !nets.is_file() {
        return missing(&nets);
    }
    let e = std::process::Command::new(&nets)
        .args(std::env::args_os().skip(1))
        .env(
            pushgrasp_build_info::SOURCES_VAR,
            pushgrasp_build_info::SOURCES,
        )
        .exec();
    anyhow::anyhow!("running {}: {e}", nets.display())
}

/// The nets binary that goes with this one: `pushgrasp-nets` beside `pushgrasp`, and for a
/// copy kept under another name, e.g. `pushgrasp-f9952b2`, `pushgrasp-nets-f9952b2`.
fn nets_beside(me: &Path) -> std::path::PathBuf {
    let name = me
        .file_name()
        .and_then(|n| n.to_str())
        .unwrap_or("pushgrasp");
    let suffix = name.strip_prefix("pushgrasp").unwrap_or("");
    me.with_file_name(format!("pushgrasp-nets{suffix}"))
}

/// Under `cargo run` of this checkout (cargo's own variables name this package), builds
/// `pushgrasp-nets` in the same profile first: `cargo run` builds only the binary it runs.
fn build_under_cargo_run(nets: &Path) -> Result<(), anyhow::Error> {
    let (Some(cargo), Some(dir)) = (
        std::env::var_os("CARGO"),
        std::env::var_os("CARGO_MANIFEST_DIR"),
    ) else {
        return Ok(());
    };
    if Path::new(&dir) != Path::new(env!("CARGO_MANIFEST_DIR")) {
        return Ok(());
    }
    let profile = nets
        .parent()
        .and_then(|d| d.file_name())
        .and_then(|n| n.to_str())
        .unwrap_or("debug");
    let mut build = std::process::Command::new(cargo);
    build.args([
        "build",
        "--quiet",
        "--package",
        "pushgrasp-nets",
        "--bin",
        "pushgrasp-nets",
    ]);
    match profile {
        "debug" => {}
        "release" => {
            build.arg("--release");
        }
        other => {
            build.args(["--profile", other]);
        }
    }
    let status = build
        .current_dir(&dir)
        .status()
        .map_err(|e| anyhow::anyhow!("running cargo to build pushgrasp-nets: {e}"))?;
    if !status.success() {
        anyhow::bail!("building pushgrasp-nets failed ({status})");
    }
    Ok(())
}

fn missing(nets: &Path) -> anyhow::Error {
    anyhow::anyhow!(
        "this command runs the Q-networks, which live in {} (not built): build both binaries \
         with `cargo build --release` (`cargo run` builds only this one)",
        nets.display()
    )
}
