//! The `pushgrasp` command line: it parses, calls the library and prints. Human-readable
//! output by default; with `--json` the last line of stdout is one JSON object. Logs go to
//! stderr (`RUST_LOG` or `-v` to tune).

mod cli;

fn main() {
    cli::main();
}
