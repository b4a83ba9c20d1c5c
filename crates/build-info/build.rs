//! Records the commit of the checkout being built ("+dirty" with uncommitted changes), and
//! reruns when the checkout's sources or its HEAD change.

use std::path::Path;
use std::process::Command;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    for p in [
        "src",
        "cpp",
        "build.rs",
        "Cargo.toml",
        "Cargo.lock",
        "assets",
        "scripts",
        "tests",
        "crates/nets",
        ".git/HEAD",
        ".git/index",
        ".git/refs",
    ] {
        let path = root.join(p);
        // A path that does not exist would rerun the script on every build.
        if path.exists() {
            println!("cargo:rerun-if-changed={}", path.display());
        }
    }
    let git = |args: &[&str]| {
        // No optional locks: `git diff` would otherwise refresh the index, whose new mtime
        // would rerun this script (and rebuild pushgrasp) on every build.
        Command::new("git")
            .arg("--no-optional-locks")
            .arg("-C")
            .arg(&root)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
    };
    let commit = match git(&["rev-parse", "--short=12", "HEAD"]) {
        Some(o) => {
            let mut c = String::from_utf8_lossy(&o.stdout).trim().to_string();
            if git(&["diff", "--quiet", "HEAD"]).is_none() {
                c.push_str("+dirty");
            }
            c
        }
        None => "unknown".into(),
    };
    println!("cargo:rustc-env=PUSHGRASP_BUILD_COMMIT={commit}");
    println!(
        "cargo:rustc-env=PUSHGRASP_BUILD_SOURCES={:016x}",
        sources(&root)
    );
}

/// A hash of the sources both binaries are built from (the `pushgrasp` binary hands its
/// libtorch commands to `pushgrasp-nets` only when theirs agree: one built alone by `cargo
/// run` would otherwise run the other's stale code).
fn sources(root: &Path) -> u64 {
    use std::hash::{Hash, Hasher};
    let mut files = Vec::new();
    for p in [
        "src",
        "cpp",
        "crates/nets/src",
        "build.rs",
        "Cargo.toml",
        "Cargo.lock",
        "crates/nets/Cargo.toml",
    ] {
        collect(&root.join(p), &mut files);
    }
    files.sort();
    let mut h = std::hash::DefaultHasher::new();
    for f in files {
        f.strip_prefix(root).unwrap_or(&f).hash(&mut h);
        std::fs::read(&f).unwrap_or_default().hash(&mut h);
    }
    h.finish()
}

/// Every file under `path` (or `path` itself).
fn collect(path: &Path, out: &mut Vec<std::path::PathBuf>) {
    match std::fs::read_dir(path) {
        Ok(entries) => {
            for e in entries.flatten() {
                collect(&e.path(), out);
            }
        }
        Err(_) if path.is_file() => out.push(path.to_path_buf()),
        Err(_) => {}
    }
}
