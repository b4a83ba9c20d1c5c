//! The commit pushgrasp was built from, and a hash of its sources.

/// `git rev-parse --short=12 HEAD` of the checkout at build time, "+dirty" when it had
/// uncommitted changes, "unknown" outside a git checkout.
pub const COMMIT: &str = env!("PUSHGRASP_BUILD_COMMIT");

/// A hash of the sources of the `pushgrasp` and `pushgrasp-nets` binaries at build time (equal
/// in two binaries built from the same checkout).
pub const SOURCES: &str = env!("PUSHGRASP_BUILD_SOURCES");

/// The variable that carries the handing-over binary's [`SOURCES`] to `pushgrasp-nets`.
pub const SOURCES_VAR: &str = "PUSHGRASP_SOURCES";
