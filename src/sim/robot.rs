//! A robot in the Bullet world: a fixed-base multibody built from a [`RobotBody`] (made by
//! `robot::` from a URDF), joint motors, joint state, link poses and table contacts.
//! The simulator knows nothing of controllers; it applies motor targets and steps.

use nalgebra::{Isometry3, UnitQuaternion, Vector3};
use std::sync::Arc;

use super::mesh::Mesh;

/// Joint type of a multibody link.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum BodyJoint {
    Fixed,
    Revolute,
    Prismatic,
}

/// Collision primitive of a link, in the link's centre-of-mass frame.
#[derive(Clone, Debug, PartialEq)]
pub enum BodyShape {
    Box { half: [f64; 3] },
    Sphere { radius: f64 },
    Cylinder { radius: f64, half_length: f64 },
    Capsule { radius: f64, half_length: f64 },
    Hull { points: Vec<[f64; 3]> },
}

/// One multibody link: its joint to the parent and its inertia, in Bullet's convention.
#[derive(Clone, Debug, PartialEq)]
pub struct BodyLink {
    pub name: String,
    /// Parent multibody link, `None` for the base.
    pub parent: Option<usize>,
    pub joint: BodyJoint,
    /// Joint axis in this link's frame.
    pub axis: Vector3<f64>,
    /// Rotates parent-frame vectors into this frame at q = 0.
    pub rot_parent_to_this: UnitQuaternion<f64>,
    /// Parent centre of mass → joint, parent frame, m.
    pub parent_com_to_pivot: Vector3<f64>,
    /// Joint → this centre of mass, this frame, m.
    pub pivot_to_com: Vector3<f64>,
    pub mass: f64,
    pub inertia: [f64; 3],
    /// Collision shapes with their poses in this link's centre-of-mass frame.
    pub shapes: Vec<(Isometry3<f64>, BodyShape)>,
    /// Motor limit, N or N·m.
    pub max_force: f64,
    pub friction: f64,
    /// Offset from this link's centre-of-mass frame to its URDF link frame.
    pub com_to_link: Isometry3<f64>,
}

/// A whole robot ready for the world.
#[derive(Clone, Debug, PartialEq)]
pub struct RobotBody {
    /// Pose of the base link frame in the world.
    pub base: Isometry3<f64>,
    /// Base collision shapes, base frame.
    pub base_shapes: Vec<(Isometry3<f64>, BodyShape)>,
    pub links: Vec<BodyLink>,
    /// Optional static pedestal under the base: half extents and centre, m.
    pub pedestal: Option<([f64; 3], [f64; 3])>,
    /// Joints moved together by a linkage (a gripper's fingers): (link a, link b), with
    /// q_b = q_a held by a gear constraint.
    pub couplings: Vec<(usize, usize)>,
}

/// Per-link motor command (fixed links ignored).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MotorCommand {
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub kp: Vec<f64>,
    pub kd: Vec<f64>,
    pub max_force: Vec<f64>,
}

impl MotorCommand {
    /// Copies `other` into this command's buffers (reusing them: the servo tick allocates
    /// nothing once the buffers have the robot's size).
    pub fn copy_from(&mut self, other: &MotorCommand) {
        self.position.clone_from(&other.position);
        self.velocity.clone_from(&other.velocity);
        self.kp.clone_from(&other.kp);
        self.kd.clone_from(&other.kd);
        self.max_force.clone_from(&other.max_force);
    }
}

/// Render mesh of a robot body's shapes (boxes and cylinders tessellated), per link.
pub fn shape_mesh(shape: &BodyShape) -> Mesh {
    use super::mesh::{cuboid, extrude, regular_polygon};
    match shape {
        BodyShape::Box { half } => cuboid(2.0 * half[0], 2.0 * half[1], 2.0 * half[2]),
        BodyShape::Cylinder {
            radius,
            half_length,
        }
        | BodyShape::Capsule {
            radius,
            half_length,
        } => extrude(
            &regular_polygon(24, *radius, 0.0),
            -half_length,
            *half_length,
        ),
        BodyShape::Sphere { radius } => cuboid(2.0 * radius, 2.0 * radius, 2.0 * radius),
        BodyShape::Hull { points } => Mesh {
            vertices: points.clone(),
            triangles: vec![],
        },
    }
}

/// The robot's state kept by a world (for snapshots).
#[derive(Clone, Debug)]
pub(crate) struct RobotState {
    pub body: Arc<RobotBody>,
    pub q: Vec<f64>,
    pub qd: Vec<f64>,
    pub command: MotorCommand,
}
