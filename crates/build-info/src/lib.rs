//! The commit pushgrasp was built from.

/// `git rev-parse --short=12 HEAD` of the checkout at build time, "+dirty" when it had
/// uncommitted changes, "unknown" outside a git checkout.
pub const COMMIT: &str = env!("PUSHGRASP_BUILD_COMMIT");
