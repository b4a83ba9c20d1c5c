//! Robot descriptions: a URDF (parsed with urdf-rs) turned into a kinematic tree with the arm
//! chain, the gripper's finger joints, the tool (grasp) frame and collision geometry.

use nalgebra::{Isometry3, Matrix3, Translation3, Unit, UnitQuaternion, Vector3};
use std::collections::HashMap;
use std::path::{Path, PathBuf};

use crate::error::{Error, Result};
use crate::sim::mesh::Mesh;

/// Kinds of joint the project supports.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum JointKind {
    Fixed,
    Revolute,
    Prismatic,
}

/// Collision geometry of a link, in the link frame.
#[derive(Clone, Debug, PartialEq)]
pub enum LinkShape {
    /// Half extents, m.
    Box {
        half: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    /// Along the local z axis.
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    /// Along z; `half_length` of the segment between the caps' centres.
    Capsule {
        radius: f64,
        half_length: f64,
    },
    /// Convex hull of mesh vertices (scaled).
    Hull {
        points: Vec<[f64; 3]>,
    },
}

/// One link.
#[derive(Clone, Debug)]
pub struct Link {
    pub name: String,
    /// kg (0 for a frame-only link).
    pub mass: f64,
    /// Centre of mass in the link frame, m.
    pub com: Vector3<f64>,
    /// Inertia about the centre of mass, link axes, kg·m².
    pub inertia: Matrix3<f64>,
    /// Collision shapes with their poses in the link frame.
    pub shapes: Vec<(Isometry3<f64>, LinkShape)>,
}

/// One joint: parent link frame → joint frame (= child link frame at q = 0).
#[derive(Clone, Debug)]
pub struct Joint {
    pub name: String,
    pub kind: JointKind,
    pub parent: usize,
    pub child: usize,
    pub origin: Isometry3<f64>,
    /// Axis in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position limits, rad or m (a continuous joint's: ±2π for the planner, none in the
    /// simulator).
    pub lower: f64,
    pub upper: f64,
    /// A URDF `continuous` joint: it turns without limit.
    pub continuous: bool,
    /// Speed limit, rad/s or m/s.
    pub velocity: f64,
    /// Force/torque limit, N or N·m.
    pub effort: f64,
}

/// A robot: links, joints in tree order (parents first), and its roles.
#[derive(Clone, Debug)]
pub struct RobotModel {
    pub name: String,
    /// The URDF it came from.
    pub source: PathBuf,
    pub links: Vec<Link>,
    pub joints: Vec<Joint>,
    /// Movable joints from the base to the tool, in order (indices into `joints`).
    pub arm: Vec<usize>,
    /// Movable joints off the arm chain: the gripper's fingers.
    pub fingers: Vec<usize>,
    /// The tool frame's link (the URDF's "tcp" link when present).
    pub tool_link: usize,
    /// Index of the root link.
    pub root: usize,
}

fn pose(p: &urdf_rs::Pose) -> Isometry3<f64> {
    let [x, y, z] = p.xyz.0;
    let [r, pi, ya] = p.rpy.0;
    Isometry3::from_parts(
        Translation3::new(x, y, z),
        UnitQuaternion::from_euler_angles(r, pi, ya),
    )
}

/// Resolves a mesh reference (`package://pkg/rest`, absolute or relative) against `dir`.
fn resolve(filename: &str, dir: &Path) -> Option<PathBuf> {
    let mut candidates = Vec::new();
    if let Some(rest) = filename.strip_prefix("package://") {
        let (pkg, tail) = rest.split_once('/').unwrap_or((rest, ""));
        candidates.push(dir.join(tail));
        candidates.push(dir.join(pkg).join(tail));
        if let Some(parent) = dir.parent() {
            candidates.push(parent.join(tail));
            candidates.push(parent.join(pkg).join(tail));
        }
    } else if let Some(p) = filename.strip_prefix("file://") {
        candidates.push(PathBuf::from(p));
    } else {
        candidates.push(dir.join(filename));
    }
    candidates.into_iter().find(|p| p.is_file())
}

fn load_mesh(path: &Path, scale: [f64; 3]) -> Result<Vec<[f64; 3]>> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(|e| e.to_ascii_lowercase());
    let mesh = match ext.as_deref() {
        Some("obj") => Mesh::load_obj(path, 1.0)?,
        Some("stl") => {
            let mut f = std::fs::File::open(path).map_err(|e| Error::io(path, e))?;
            let m = stl_io::read_stl(&mut f).map_err(|e| Error::Mesh {
                path: path.into(),
                reason: e.to_string(),
            })?;
            Mesh {
                vertices: m
                    .vertices
                    .iter()
                    .map(|v| [v[0] as f64, v[1] as f64, v[2] as f64])
                    .collect(),
                triangles: vec![],
            }
        }
        _ => {
            return Err(Error::Mesh {
                path: path.into(),
                reason: "unsupported mesh format (use OBJ or STL)".into(),
            })
        }
    };
    if mesh.vertices.len() < 4 {
        return Err(Error::Mesh {
            path: path.into(),
            reason: "fewer than 4 vertices".into(),
        });
    }
    Ok(mesh
        .vertices
        .iter()
        .map(|v| [v[0] * scale[0], v[1] * scale[1], v[2] * scale[2]])
        .collect())
}

impl RobotModel {
    /// The project's iiwa 14 R820 with the Robotiq 3-finger in pinch mode.
    /// (Found through [`crate::assets`].)
    pub fn default_path() -> Result<PathBuf> {
        crate::assets::path("robots/iiwa14_robotiq_pinch.urdf")
    }

    /// Loads the project's robot.
    pub fn default_robot() -> Result<Self> {
        Self::load(&Self::default_path()?)
    }

    /// Loads a serial-arm URDF (optionally ending in a gripper with finger joints).
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
        let bad = |reason: String| Error::Urdf {
            path: path.into(),
            reason,
        };
        let urdf =
            urdf_rs::read_from_string(&text).map_err(|e| bad(format!("not a valid URDF: {e}")))?;
        let dir = path.parent().unwrap_or(Path::new("."));
        let mut index = HashMap::new();
        let mut links = Vec::new();
        for l in &urdf.links {
            if index.insert(l.name.clone(), links.len()).is_some() {
                return Err(bad(format!("link '{}' is defined twice", l.name)));
            }
            let i = &l.inertial.inertia;
            let inertia = Matrix3::new(
                i.ixx, i.ixy, i.ixz, i.ixy, i.iyy, i.iyz, i.ixz, i.iyz, i.izz,
            );
            let origin = pose(&l.inertial.origin);
            let inertia = origin.rotation.to_rotation_matrix().matrix()
                * inertia
                * origin.rotation.to_rotation_matrix().matrix().transpose();
            let mut shapes = Vec::new();
            for c in &l.collision {
                let at = pose(&c.origin);
                let shape = match &c.geometry {
                    urdf_rs::Geometry::Box { size } => LinkShape::Box {
                        half: size.0.map(|v| v / 2.0),
                    },
                    urdf_rs::Geometry::Sphere { radius } => LinkShape::Sphere { radius: *radius },
                    urdf_rs::Geometry::Cylinder { radius, length } => LinkShape::Cylinder {
                        radius: *radius,
                        half_length: length / 2.0,
                    },
                    urdf_rs::Geometry::Capsule { radius, length } => LinkShape::Capsule {
                        radius: *radius,
                        half_length: length / 2.0,
                    },
                    urdf_rs::Geometry::Mesh { filename, scale } => {
                        let lower = filename.to_ascii_lowercase();
                        if !(lower.ends_with(".obj") || lower.ends_with(".stl")) {
                            return Err(bad(format!("link '{}': mesh '{filename}' is not OBJ or STL (DAE and others are unsupported)", l.name)));
                        }
                        let file = resolve(filename, dir).ok_or_else(|| {
                            bad(format!(
                                "link '{}': mesh '{filename}' not found near {}",
                                l.name,
                                dir.display()
                            ))
                        })?;
                        let s = scale.as_ref().map(|s| s.0).unwrap_or([1.0; 3]);
                        LinkShape::Hull {
                            points: load_mesh(&file, s)?,
                        }
                    }
                };
                shapes.push((at, shape));
            }
            let mass = l.inertial.mass.value;
            if !(mass.is_finite() && mass >= 0.0) {
                return Err(bad(format!("link '{}': mass {mass} is invalid", l.name)));
            }
            links.push(Link {
                name: l.name.clone(),
                mass,
                com: origin.translation.vector,
                inertia,
                shapes,
            });
        }
        let mut parent_of: Vec<Option<usize>> = vec![None; links.len()];
        let mut raw = Vec::new();
        for j in &urdf.joints {
            let kind = match j.joint_type {
                urdf_rs::JointType::Fixed => JointKind::Fixed,
                urdf_rs::JointType::Revolute | urdf_rs::JointType::Continuous => JointKind::Revolute,
                urdf_rs::JointType::Prismatic => JointKind::Prismatic,
                ref other => return Err(bad(format!("joint '{}': type {other:?} is unsupported (fixed, revolute, continuous, prismatic)", j.name))),
            };
            if j.mimic.is_some() {
                return Err(bad(format!(
                    "joint '{}': mimic joints are unsupported",
                    j.name
                )));
            }
            let parent = *index.get(&j.parent.link).ok_or_else(|| {
                bad(format!(
                    "joint '{}': unknown parent link '{}'",
                    j.name, j.parent.link
                ))
            })?;
            let child = *index.get(&j.child.link).ok_or_else(|| {
                bad(format!(
                    "joint '{}': unknown child link '{}'",
                    j.name, j.child.link
                ))
            })?;
            if parent_of[child].is_some() {
                return Err(bad(format!(
                    "link '{}' has two parents: a closed loop is unsupported",
                    j.child.link
                )));
            }
            parent_of[child] = Some(parent);
            let axis = Vector3::from(j.axis.xyz.0);
            let axis = Unit::try_new(axis, 1e-9).unwrap_or(Vector3::x_axis());
            let (lower, upper) = match (kind, &j.joint_type) {
                (JointKind::Revolute, urdf_rs::JointType::Continuous) => {
                    (-std::f64::consts::TAU, std::f64::consts::TAU)
                }
                (JointKind::Fixed, _) => (0.0, 0.0),
                _ => (j.limit.lower, j.limit.upper),
            };
            if kind != JointKind::Fixed
                && !(lower < upper && j.limit.velocity > 0.0 && j.limit.effort > 0.0)
            {
                return Err(bad(format!(
                    "joint '{}': needs <limit> with lower < upper and velocity, effort > 0",
                    j.name
                )));
            }
            raw.push(Joint {
                name: j.name.clone(),
                kind,
                parent,
                child,
                origin: pose(&j.origin),
                axis,
                lower,
                upper,
                continuous: matches!(j.joint_type, urdf_rs::JointType::Continuous),
                velocity: j.limit.velocity,
                effort: j.limit.effort,
            });
        }
        let roots: Vec<usize> = (0..links.len())
            .filter(|&i| parent_of[i].is_none())
            .collect();
        if roots.len() != 1 {
            let names: Vec<&str> = roots.iter().map(|&i| links[i].name.as_str()).collect();
            return Err(bad(format!("expected one root link, found {names:?}")));
        }
        let root = roots[0];
        // Tree order: breadth-first from the root, children in file order.
        let mut joints = Vec::with_capacity(raw.len());
        let mut frontier = vec![root];
        while let Some(link) = frontier.first().copied() {
            frontier.remove(0);
            for j in raw.iter().filter(|j| j.parent == link) {
                joints.push(j.clone());
                frontier.push(j.child);
            }
        }
        if joints.len() != raw.len() {
            return Err(bad(
                "some joints are not connected to the root (a loop?)".into()
            ));
        }
        let joint_to = |link: usize| joints.iter().position(|j| j.child == link);
        let tool_link = match index.get("tcp") {
            Some(&t) => t,
            None => {
                // The link the finger joints hang from, else the deepest link of the chain.
                let finger_parent = joints
                    .iter()
                    .find(|j| {
                        j.kind == JointKind::Prismatic
                            && !joints.iter().any(|k| k.parent == j.child)
                    })
                    .map(|j| j.parent);
                finger_parent.unwrap_or_else(|| joints.last().map(|j| j.child).unwrap_or(root))
            }
        };
        let mut chain = Vec::new();
        let mut at = tool_link;
        while let Some(j) = joint_to(at) {
            chain.push(j);
            at = joints[j].parent;
        }
        chain.reverse();
        let arm: Vec<usize> = chain
            .iter()
            .copied()
            .filter(|&j| joints[j].kind != JointKind::Fixed)
            .collect();
        let fingers: Vec<usize> = (0..joints.len())
            .filter(|j| joints[*j].kind != JointKind::Fixed && !chain.contains(j))
            .collect();
        if arm.is_empty() {
            return Err(bad(
                "no movable joint between the root and the tool link".into()
            ));
        }
        Ok(Self {
            name: urdf.name.clone(),
            source: path.into(),
            links,
            joints,
            arm,
            fingers,
            tool_link,
            root,
        })
    }

    /// Degrees of freedom of the arm chain.
    pub fn dof(&self) -> usize {
        self.arm.len()
    }

    /// Position limits of the arm joints.
    pub fn arm_limits(&self) -> Vec<(f64, f64)> {
        self.arm
            .iter()
            .map(|&j| (self.joints[j].lower, self.joints[j].upper))
            .collect()
    }

    /// Speed limits of the arm joints.
    pub fn arm_speed_limits(&self) -> Vec<f64> {
        self.arm.iter().map(|&j| self.joints[j].velocity).collect()
    }
}

/// How the robot is mounted and built into the simulator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Mount {
    /// Base link frame in the world.
    pub base: Isometry3<f64>,
    /// Add a static pedestal from the table up to the base (when the base is above z = 0).
    pub pedestal: bool,
    /// Friction of finger links (the pads).
    pub finger_friction: f64,
    /// Finger links' contact stiffness (N/m) and damping (N·s/m); stiffness 0 = rigid.
    pub finger_contact: (f64, f64),
    /// Whether the finger links' contacts keep friction anchors.
    pub finger_friction_anchor: bool,
    /// Spinning friction of the finger links.
    pub finger_spinning_friction: f64,
    /// Friction of the other links.
    pub link_friction: f64,
    /// The arm drives' top speed as a fraction of each joint's URDF velocity limit (0: no
    /// limit beyond the force limit).
    pub drive_speed_factor: f64,
}

impl Mount {
    /// The static pedestal under an elevated base, if any: half extents and centre, m.
    pub fn pedestal_box(&self) -> Option<([f64; 3], [f64; 3])> {
        let t = self.base.translation.vector;
        (self.pedestal && t.z > 0.001).then(|| ([0.12, 0.12, t.z / 2.0], [t.x, t.y, t.z / 2.0]))
    }
}

impl RobotModel {
    /// Multibody link per joint (`None` for frame-only leaf links, which physics drops).
    pub fn body_links(&self) -> Vec<Option<usize>> {
        let mut next = 0;
        self.joints
            .iter()
            .map(|j| {
                let link = &self.links[j.child];
                let leaf = !self.joints.iter().any(|k| k.parent == j.child);
                if link.mass == 0.0 && link.shapes.is_empty() && leaf {
                    None
                } else {
                    next += 1;
                    Some(next - 1)
                }
            })
            .collect()
    }

    /// The simulator's description of this robot.
    pub fn body(&self, mount: &Mount) -> crate::sim::robot::RobotBody {
        use crate::sim::robot::{BodyJoint, BodyLink, BodyShape, RobotBody};
        let shape = |s: &LinkShape| match s {
            LinkShape::Box { half } => BodyShape::Box { half: *half },
            LinkShape::Sphere { radius } => BodyShape::Sphere { radius: *radius },
            LinkShape::Cylinder {
                radius,
                half_length,
            } => BodyShape::Cylinder {
                radius: *radius,
                half_length: *half_length,
            },
            LinkShape::Capsule {
                radius,
                half_length,
            } => BodyShape::Capsule {
                radius: *radius,
                half_length: *half_length,
            },
            LinkShape::Hull { points } => BodyShape::Hull {
                points: points.clone(),
            },
        };
        let map = self.body_links();
        let mut links = Vec::new();
        for (ji, j) in self.joints.iter().enumerate() {
            if map[ji].is_none() {
                continue;
            }
            let child = &self.links[j.child];
            let parent_link = &self.links[j.parent];
            let parent = self
                .joints
                .iter()
                .position(|k| k.child == j.parent)
                .and_then(|k| map[k]);
            let parent_com = if j.parent == self.root {
                Vector3::zeros()
            } else {
                parent_link.com
            };
            let (mass, inertia) = if child.mass > 0.0 {
                (
                    child.mass,
                    [
                        child.inertia[(0, 0)],
                        child.inertia[(1, 1)],
                        child.inertia[(2, 2)],
                    ]
                    .map(|v| v.max(1e-6)),
                )
            } else {
                (1e-3, [1e-6; 3])
            };
            let to_com =
                Isometry3::from_parts(Translation3::from(-child.com), UnitQuaternion::identity());
            let finger = self.fingers.contains(&ji);
            links.push(BodyLink {
                name: child.name.clone(),
                parent,
                joint: match j.kind {
                    JointKind::Fixed => BodyJoint::Fixed,
                    JointKind::Revolute => BodyJoint::Revolute,
                    JointKind::Prismatic => BodyJoint::Prismatic,
                },
                axis: j.axis.into_inner(),
                rot_parent_to_this: j.origin.rotation.inverse(),
                parent_com_to_pivot: j.origin.translation.vector - parent_com,
                pivot_to_com: child.com,
                mass,
                inertia,
                shapes: child
                    .shapes
                    .iter()
                    .map(|(at, s)| (to_com * at, shape(s)))
                    .collect(),
                max_force: j.effort,
                limits: (!matches!(j.kind, JointKind::Fixed) && !j.continuous)
                    .then_some((j.lower, j.upper)),
                max_speed: if finger || matches!(j.kind, JointKind::Fixed) {
                    0.0
                } else {
                    mount.drive_speed_factor * j.velocity
                },
                friction: if finger {
                    mount.finger_friction
                } else {
                    mount.link_friction
                },
                contact: if finger {
                    mount.finger_contact
                } else {
                    (0.0, 0.0)
                },
                friction_anchor: finger && mount.finger_friction_anchor,
                spinning_friction: if finger {
                    mount.finger_spinning_friction
                } else {
                    0.0
                },
                com_to_link: to_com,
            });
        }
        let root = &self.links[self.root];
        let pedestal = mount.pedestal_box();
        // The fingers move together, as the gripper's linkage moves them.
        let finger_links: Vec<usize> = self
            .body_links()
            .iter()
            .enumerate()
            .filter(|(j, _)| self.fingers.contains(j))
            .filter_map(|(_, l)| *l)
            .collect();
        let couplings = finger_links
            .iter()
            .skip(1)
            .map(|&b| (finger_links[0], b))
            .collect();
        RobotBody {
            base: mount.base,
            base_shapes: root.shapes.iter().map(|(at, s)| (*at, shape(s))).collect(),
            links,
            pedestal,
            couplings,
        }
    }
}
