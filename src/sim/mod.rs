//! The simulator: Bullet world, objects, scenes. Knows nothing of control, policies or metrics.

pub mod mesh;
pub mod objects;
pub mod params;
pub mod robot;
pub mod scene;
pub mod world;

pub use objects::{ObjectModel, ShapeSet};
pub use world::{ObjectId, Removal, RemovalReason, Settle, Snapshot, World};
