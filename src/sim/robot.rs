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
    /// The joint's position limits (rad or m), held by a limit constraint; `None`: free.
    pub limits: Option<(f64, f64)>,
    /// The drive's top speed (rad/s or m/s); 0 = unlimited.
    pub max_speed: f64,
    pub friction: f64,
    /// Contact stiffness (N/m) and damping (N·s/m) of its colliders; stiffness 0 = rigid.
    pub contact: (f64, f64),
    /// Whether its contacts keep friction anchors (no tangential creep while they stick).
    pub friction_anchor: bool,
    /// Spinning friction of its colliders (Bullet multiplies it with the other body's), m.
    pub spinning_friction: f64,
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

// ---------------------------------------------------------------------------------------------
// The robot's part of the world (its fields are the world's; Bullet types stay in the shim).

use super::world::{from_pose, to_pose, World, COUPLING_FORCE_N};
use crate::error::{Error, Result};
use crate::ffi::{bullet as ffi, common::Pose};

impl World {
    /// Adds the robot (one per world) with multibody joint values `q` (one per link).
    pub fn add_robot(&mut self, body: Arc<RobotBody>, q: &[f64]) -> Result<()> {
        if self.robot.is_some() {
            return Err(Error::invalid("robot", "the world already has one"));
        }
        if q.len() != body.links.len() {
            return Err(Error::invalid(
                "robot joint values",
                format!("{} for {} links", q.len(), body.links.len()),
            ));
        }
        if let Some((half, centre)) = body.pedestal {
            let m = ffi::Material {
                mass: 0.0,
                inertia: [0.0; 3],
                friction: self.cfg.friction,
                rolling_friction: 0.0,
                spinning_friction: 0.0,
                restitution: 0.0,
                margin: self.cfg.collision_margin_m,
                ccd_radius: 0.0,
            };
            let pose = Pose {
                position: centre,
                rotation: [0.0, 0.0, 0.0, 1.0],
            };
            self.native
                .pin_mut()
                .add_static_box(half, &pose, &m)
                .map_err(Error::bullet)?;
        }
        let mut shapes = Vec::new();
        let mut hull = Vec::new();
        let push_shapes = |list: &[(Isometry3<f64>, BodyShape)],
                           shapes: &mut Vec<ffi::ShapeSpec>,
                           hull: &mut Vec<f64>| {
            for (at, s) in list {
                let (kind, dims, start, count) = match s {
                    BodyShape::Box { half } => (ffi::ShapeKind::Box, *half, 0, 0),
                    BodyShape::Sphere { radius } => {
                        (ffi::ShapeKind::Sphere, [*radius, 0.0, 0.0], 0, 0)
                    }
                    BodyShape::Cylinder {
                        radius,
                        half_length,
                    } => (
                        ffi::ShapeKind::CylinderZ,
                        [*radius, *half_length, 0.0],
                        0,
                        0,
                    ),
                    BodyShape::Capsule {
                        radius,
                        half_length,
                    } => (ffi::ShapeKind::CapsuleZ, [*radius, *half_length, 0.0], 0, 0),
                    BodyShape::Hull { points } => {
                        let start = (hull.len() / 3) as u32;
                        hull.extend(points.iter().flatten());
                        (
                            ffi::ShapeKind::ConvexHull,
                            [0.0; 3],
                            start,
                            points.len() as u32,
                        )
                    }
                };
                shapes.push(ffi::ShapeSpec {
                    kind,
                    dims,
                    pose: to_pose(at),
                    hull_start: start,
                    hull_count: count,
                });
            }
        };
        push_shapes(&body.base_shapes, &mut shapes, &mut hull);
        let base_shapes = shapes.len() as u32;
        let mut links = Vec::with_capacity(body.links.len());
        for l in &body.links {
            let start = shapes.len() as u32;
            push_shapes(&l.shapes, &mut shapes, &mut hull);
            let q = l.rot_parent_to_this.quaternion();
            links.push(ffi::LinkSpec {
                parent: l.parent.map_or(-1, |p| p as i32),
                joint: match l.joint {
                    BodyJoint::Fixed => ffi::JointType::Fixed,
                    BodyJoint::Revolute => ffi::JointType::Revolute,
                    BodyJoint::Prismatic => ffi::JointType::Prismatic,
                },
                axis: l.axis.into(),
                rot_parent_to_this: [q.i, q.j, q.k, q.w],
                parent_com_to_pivot: l.parent_com_to_pivot.into(),
                pivot_to_com: l.pivot_to_com.into(),
                mass: l.mass,
                inertia: l.inertia,
                shape_start: start,
                shape_count: shapes.len() as u32 - start,
                max_force: l.max_force,
                // An empty range (lower ≥ upper) is no limit.
                lower: l.limits.map_or(0.0, |r| r.0),
                upper: l.limits.map_or(0.0, |r| r.1),
                max_speed: l.max_speed,
                friction: l.friction,
                contact_stiffness: l.contact.0,
                contact_damping: l.contact.1,
                friction_anchor: l.friction_anchor,
                spinning_friction: l.spinning_friction,
            });
        }
        self.native
            .pin_mut()
            .add_robot(
                &to_pose(&body.base),
                base_shapes,
                &links,
                &shapes,
                &hull,
                self.cfg.friction,
                self.cfg.collision_margin_m,
            )
            .map_err(Error::bullet)?;
        for &(a, b) in &body.couplings {
            self.native
                .pin_mut()
                .couple_robot_joints(a as u32, b as u32, COUPLING_FORCE_N)
                .map_err(Error::bullet)?;
        }
        self.native
            .pin_mut()
            .set_robot_joint_state(q, &vec![0.0; q.len()])
            .map_err(Error::bullet)?;
        let n = q.len();
        let command = MotorCommand {
            position: q.to_vec(),
            velocity: vec![0.0; n],
            kp: vec![0.0; n],
            kd: vec![0.0; n],
            max_force: vec![0.0; n],
        };
        self.robot = Some(RobotState {
            body,
            q: q.to_vec(),
            qd: vec![0.0; n],
            command,
        });
        Ok(())
    }

    /// Whether a robot is in the world.
    pub fn has_robot(&self) -> bool {
        self.robot.is_some()
    }

    /// The robot's description, if any.
    pub fn robot_body(&self) -> Option<&Arc<RobotBody>> {
        self.robot.as_ref().map(|r| &r.body)
    }

    /// Joint positions and velocities of every multibody link (fixed links 0).
    pub fn robot_joints(&self) -> Result<(Vec<f64>, Vec<f64>)> {
        let n = self.robot.as_ref().map_or(0, |r| r.command.position.len());
        let (mut q, mut qd) = (vec![0.0; n], vec![0.0; n]);
        self.robot_joints_into(&mut q, &mut qd)?;
        Ok((q, qd))
    }

    /// Joint positions and velocities into caller buffers (no allocation on the Rust side).
    pub fn robot_joints_into(&self, q: &mut [f64], qd: &mut [f64]) -> Result<()> {
        self.native.robot_joint_state(q, qd).map_err(Error::bullet)
    }

    /// Sets the motor targets of every link (applied from the next step).
    pub fn set_robot_motors(&mut self, c: &MotorCommand) -> Result<()> {
        self.native
            .pin_mut()
            .set_robot_motors(&c.position, &c.velocity, &c.kp, &c.kd, &c.max_force)
            .map_err(Error::bullet)?;
        if let Some(r) = &mut self.robot {
            r.command.copy_from(c);
        }
        Ok(())
    }

    /// Teleports the robot's joints (for resets), zero velocity.
    pub fn set_robot_joints(&mut self, q: &[f64]) -> Result<()> {
        self.native
            .pin_mut()
            .set_robot_joint_state(q, &vec![0.0; q.len()])
            .map_err(Error::bullet)
    }

    /// World poses of every link's centre-of-mass frame (the frame its shapes are given in).
    pub fn robot_com_poses(&self) -> Result<Vec<Isometry3<f64>>> {
        let v = self.native.robot_link_poses().map_err(Error::bullet)?;
        Ok(v.chunks_exact(7)
            .map(|p| {
                from_pose(&Pose {
                    position: [p[0], p[1], p[2]],
                    rotation: [p[3], p[4], p[5], p[6]],
                })
            })
            .collect())
    }

    /// World poses of every link's URDF frame.
    pub fn robot_link_poses(&self) -> Result<Vec<Isometry3<f64>>> {
        let body = self
            .robot
            .as_ref()
            .ok_or_else(|| Error::invalid("robot", "none in the world"))?
            .body
            .clone();
        let v = self.native.robot_link_poses().map_err(Error::bullet)?;
        Ok(v.chunks_exact(7)
            .zip(&body.links)
            .map(|(p, l)| {
                from_pose(&Pose {
                    position: [p[0], p[1], p[2]],
                    rotation: [p[3], p[4], p[5], p[6]],
                }) * l.com_to_link
            })
            .collect())
    }

    /// Robot–table contact points deeper than `depth` (m).
    pub fn robot_table_contacts(&self, depth: f64) -> u32 {
        self.native.robot_table_contacts(depth)
    }
}
