//! The `pushgrasp` command line: it parses, calls the library and prints. Human-readable
//! output by default; with `--json` the last line of stdout is one JSON object. Logs go to
//! stderr (`RUST_LOG` or `-v` to tune).

mod cli;

use clap::Parser;

fn main() {
    let args = cli::Cli::parse();
    cli::init_logging(args.verbose);
    if let Err(e) = cli::run(args) {
        eprintln!("error: {e:#}");
        std::process::exit(1);
    }
}
