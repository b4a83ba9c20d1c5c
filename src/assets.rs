//! Where the project's run-time assets (the robot model, the adversarial arrangements) are
//! found, wherever the binary is: `$PUSHGRASP_ASSETS` when set; else an `assets/` beside the
//! executable (or `../share/pushgrasp/assets` from it); else the source checkout it was built
//! from; else the copies embedded in the binary, written once to the user's cache directory
//! (`$XDG_CACHE_HOME` or `~/.cache`, `pushgrasp/assets-<version>`). So `cargo install --path .`,
//! a binary copied elsewhere, and a run from any working directory all find them. (The plot
//! font is embedded and read from memory.)

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

use crate::error::{Error, Result};

/// The environment variable that overrides where assets are read from.
pub const ENV: &str = "PUSHGRASP_ASSETS";

/// A file every assets directory has (how a candidate directory is recognised).
const MARKER: &str = "robots/iiwa14_robotiq_pinch.urdf";

/// The assets compiled into the binary (relative path, bytes).
pub const EMBEDDED: &[(&str, &[u8])] = &[
    (
        "cases/adversarial/01_row_of_cubes.json",
        include_bytes!("../assets/cases/adversarial/01_row_of_cubes.json"),
    ),
    (
        "cases/adversarial/02_square_of_four.json",
        include_bytes!("../assets/cases/adversarial/02_square_of_four.json"),
    ),
    (
        "cases/adversarial/03_cuboid_wall.json",
        include_bytes!("../assets/cases/adversarial/03_cuboid_wall.json"),
    ),
    (
        "cases/adversarial/04_cuboid_frame.json",
        include_bytes!("../assets/cases/adversarial/04_cuboid_frame.json"),
    ),
    (
        "cases/adversarial/05_mixed_pack.json",
        include_bytes!("../assets/cases/adversarial/05_mixed_pack.json"),
    ),
    (
        "cases/adversarial/06_tight_six.json",
        include_bytes!("../assets/cases/adversarial/06_tight_six.json"),
    ),
    (
        "cases/adversarial/07_cylinders_packed.json",
        include_bytes!("../assets/cases/adversarial/07_cylinders_packed.json"),
    ),
    (
        "cases/adversarial/08_corner_pack.json",
        include_bytes!("../assets/cases/adversarial/08_corner_pack.json"),
    ),
    (
        "robots/iiwa14_robotiq_pinch.urdf",
        include_bytes!("../assets/robots/iiwa14_robotiq_pinch.urdf"),
    ),
];

static DIR: OnceLock<std::result::Result<PathBuf, String>> = OnceLock::new();

/// The assets directory (resolved once per process).
pub fn dir() -> Result<PathBuf> {
    DIR.get_or_init(resolve)
        .clone()
        .map_err(|reason| Error::invalid("assets", reason))
}

/// A file under the assets directory, e.g. `path("robots/iiwa14_robotiq_pinch.urdf")`.
pub fn path(relative: &str) -> Result<PathBuf> {
    Ok(dir()?.join(relative))
}

fn has_marker(d: &Path) -> bool {
    d.join(MARKER).is_file()
}

fn resolve() -> std::result::Result<PathBuf, String> {
    if let Some(v) = std::env::var_os(ENV) {
        let d = PathBuf::from(v);
        return if has_marker(&d) {
            Ok(d)
        } else {
            Err(format!("${ENV} = {} has no {MARKER}", d.display()))
        };
    }
    if let Some(exe_dir) = std::env::current_exe()
        .ok()
        .and_then(|e| e.parent().map(Path::to_path_buf))
    {
        for d in [
            exe_dir.join("assets"),
            exe_dir.join("../share/pushgrasp/assets"),
        ] {
            if has_marker(&d) {
                return Ok(d);
            }
        }
    }
    let source = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
    if has_marker(&source) {
        return Ok(source);
    }
    extract_embedded()
}

/// Writes the embedded assets under the cache directory (once per version) and returns it.
pub fn extract_embedded() -> std::result::Result<PathBuf, String> {
    let cache = std::env::var_os("XDG_CACHE_HOME")
        .map(PathBuf::from)
        .or_else(|| std::env::var_os("HOME").map(|h| PathBuf::from(h).join(".cache")))
        .unwrap_or_else(std::env::temp_dir);
    let root = cache
        .join("pushgrasp")
        .join(format!("assets-{}", env!("CARGO_PKG_VERSION")));
    for (rel, bytes) in EMBEDDED {
        let p = root.join(rel);
        if std::fs::read(&p).is_ok_and(|b| b == *bytes) {
            continue;
        }
        let parent = p.parent().unwrap_or(&root);
        std::fs::create_dir_all(parent)
            .and_then(|_| {
                let tmp = p.with_extension("tmp");
                std::fs::write(&tmp, bytes)?;
                std::fs::rename(&tmp, &p)
            })
            .map_err(|e| {
                format!(
                    "writing the embedded assets to {}: {e} (set ${ENV})",
                    p.display()
                )
            })?;
    }
    Ok(root)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_run_time_asset_is_embedded() {
        let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("assets");
        let mut on_disk = Vec::new();
        for sub in ["robots", "cases"] {
            let mut stack = vec![src.join(sub)];
            while let Some(d) = stack.pop() {
                for e in std::fs::read_dir(&d).unwrap() {
                    let p = e.unwrap().path();
                    if p.is_dir() {
                        stack.push(p);
                    } else {
                        on_disk.push(p.strip_prefix(&src).unwrap().to_string_lossy().to_string());
                    }
                }
            }
        }
        on_disk.sort();
        let embedded: Vec<String> = EMBEDDED.iter().map(|(p, _)| p.to_string()).collect();
        assert_eq!(
            on_disk, embedded,
            "assets/robots and assets/cases must match EMBEDDED"
        );
        for (rel, bytes) in EMBEDDED {
            assert_eq!(std::fs::read(src.join(rel)).unwrap(), *bytes, "{rel}");
        }
    }
}
