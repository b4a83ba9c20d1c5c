//! The project's one error type. Every variant names what went wrong and where.

use std::path::PathBuf;

/// Errors of every pushgrasp layer, with the context needed to act on them.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    /// (`error` is not a `#[source]`: the message already carries it, and a chain would repeat it.)
    #[error("{path}: {error}")]
    Io {
        path: PathBuf,
        error: std::io::Error,
    },

    /// A configuration file or value is invalid.
    #[error("config {path}: {field}: {reason}")]
    Config {
        path: String,
        field: String,
        reason: String,
    },

    /// A scene/arrangement file is malformed.
    #[error("{path}:{line}: {reason}")]
    SceneFile {
        path: PathBuf,
        line: usize,
        reason: String,
    },

    /// A mesh file (OBJ, STL) is malformed or unusable.
    #[error("mesh {path}: {reason}")]
    Mesh { path: PathBuf, reason: String },

    /// A robot description (URDF) is malformed or not a serial arm.
    #[error("URDF {path}: {reason}")]
    Urdf { path: PathBuf, reason: String },

    /// A point-cloud file (PCD) is malformed or unusable.
    #[error("PCD {path}: {reason}")]
    Pcd { path: PathBuf, reason: String },

    /// Inverse kinematics found no joint solution for a tool pose.
    #[error("IK: tool position ({x:.3}, {y:.3}, {z:.3}) is unreachable within the joint limits (best position error {error_m:.4} m)")]
    Unreachable {
        x: f64,
        y: f64,
        z: f64,
        error_m: f64,
    },

    /// A native library (Bullet, PCL, OpenCV, libtorch) reported an error.
    #[error("{lib}: {message}")]
    Native { lib: &'static str, message: String },

    /// The simulation produced a non-finite or exploding state.
    #[error("simulation diverged at tick {tick}: body {body} ({what})")]
    SimDiverged {
        tick: u64,
        body: usize,
        what: String,
    },

    /// A caller passed a value outside what the operation accepts.
    #[error("invalid {what}: {reason}")]
    Invalid { what: String, reason: String },
}

/// Shorthand for results with the project's error.
pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    pub(crate) fn bullet(e: cxx::Exception) -> Self {
        Error::Native {
            lib: "bullet",
            message: e.what().to_string(),
        }
    }
    pub(crate) fn pcl(e: cxx::Exception) -> Self {
        Error::Native {
            lib: "pcl",
            message: e.what().to_string(),
        }
    }
    pub(crate) fn opencv(e: cxx::Exception) -> Self {
        Error::Native {
            lib: "opencv",
            message: e.what().to_string(),
        }
    }
    pub fn invalid(what: impl Into<String>, reason: impl Into<String>) -> Self {
        Error::Invalid {
            what: what.into(),
            reason: reason.into(),
        }
    }
    pub fn io(path: impl Into<PathBuf>, error: std::io::Error) -> Self {
        Error::Io {
            path: path.into(),
            error,
        }
    }
}
