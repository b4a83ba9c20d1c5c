//! Records the commit of the checkout being built ("+dirty" with uncommitted changes), and
//! reruns when the checkout's sources or its HEAD change.

use std::path::Path;
use std::process::Command;

fn main() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
    for p in [
        "src", "cpp", "build.rs", "Cargo.toml", "Cargo.lock", "assets", "scripts", "tests",
        ".git/HEAD", ".git/index", ".git/refs",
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
}
