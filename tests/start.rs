//! The `pushgrasp` binary starts without libtorch: it links none of it, and hands the commands
//! that run the Q-networks to `pushgrasp-nets` beside it — or, with none there, says which
//! binary is missing and how to build it (crates/nets/tests/handoff.rs runs the handover).

use std::process::{Command, Output};

const BIN: &str = env!("CARGO_BIN_EXE_pushgrasp");

/// Runs a freshly copied binary. A process another test forks at that moment can inherit the
/// copy's still-open write handle, and the kernel then refuses to run the copy (ETXTBSY) until
/// that process has exec'd: retried.
fn output_of(cmd: &mut Command) -> Output {
    for _ in 0..100 {
        match cmd.output() {
            Err(e) if e.kind() == std::io::ErrorKind::ExecutableFileBusy => {
                std::thread::sleep(std::time::Duration::from_millis(20))
            }
            r => return r.unwrap(),
        }
    }
    panic!("the copied binary stayed busy for 2 s");
}

#[test]
fn the_binary_links_no_libtorch() {
    let o = Command::new("ldd")
        .arg(BIN)
        .output()
        .expect("ldd (Debian's libc-bin)");
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let libs = String::from_utf8(o.stdout).unwrap();
    assert!(libs.contains("libBulletDynamics"), "{libs}");
    for lib in ["libtorch", "libc10"] {
        assert!(!libs.contains(lib), "pushgrasp links {lib}:\n{libs}");
    }
}

#[test]
fn a_nets_command_without_pushgrasp_nets_names_it() {
    let tmp = tempfile::tempdir().unwrap();
    let alone = tmp.path().join("pushgrasp");
    std::fs::copy(BIN, &alone).unwrap();
    // The commands that run nets: their own, and a learned policy's evaluation.
    for args in [
        &["bench", "nets", "--repeat", "1"][..],
        &["eval", "--policy", "model:x.ot", "--out", "unused"][..],
    ] {
        let o = output_of(Command::new(&alone).args(args).env_remove("CARGO"));
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(1), "{args:?}: {err}");
        assert!(
            err.contains("pushgrasp-nets") && err.contains("cargo build --release"),
            "{err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    // The rest runs here.
    let o = output_of(Command::new(&alone).args(["robot", "--no-reach", "--json"]));
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}
