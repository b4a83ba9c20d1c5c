//! Marks this package's targets with `cfg(nets)`: the command line (`src/cli/` of the
//! library's package, compiled into both binaries) runs the libtorch commands itself here and
//! hands them to this binary in `pushgrasp`.

fn main() {
    println!("cargo::rustc-check-cfg=cfg(nets)");
    println!("cargo:rustc-cfg=nets");
}
