//! `pushgrasp-nets`: the `pushgrasp` command line with the Q-networks linked (libtorch). The
//! `pushgrasp` binary runs every command that needs them through this one, with the same
//! arguments; run directly, it takes every command.

#[path = "../../../src/cli/mod.rs"]
mod cli;

fn main() {
    // Handed over by a `pushgrasp` binary built from other sources (`cargo run` rebuilds only
    // that one): this binary's code would not be what the user just built.
    if let Some(theirs) = std::env::var_os(pushgrasp_build_info::SOURCES_VAR) {
        if theirs != pushgrasp_build_info::SOURCES {
            eprintln!(
                "error: pushgrasp-nets was built from other sources than the pushgrasp binary \
                 that handed this command over: rebuild both with `cargo build --release`"
            );
            std::process::exit(1);
        }
    }
    pushgrasp_nets::register();
    cli::main();
}
