//! The robot: URDF models, kinematics (FK, Jacobian, IK), mounting and reachability.

pub mod kinematics;
pub mod model;
pub mod params;
pub mod reach;

pub use kinematics::{IkOptions, Kinematics};
pub use model::RobotModel;
