//! The Bullet bridge (cpp/bullet_shim.cc). Safe wrapper: `crate::sim::World`.

// `add_robot` mirrors the C++ signature: the robot's parts cross as slices side by side.
#[allow(clippy::too_many_arguments)]
#[cxx::bridge(namespace = "pushgrasp")]
pub(crate) mod ffi {
    /// Dynamic state of one rigid body.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct BodyState {
        /// Pose of the body frame (centre of mass, principal axes).
        pub pose: Pose,
        /// m/s, world frame.
        pub linear_velocity: [f64; 3],
        /// rad/s, world frame.
        pub angular_velocity: [f64; 3],
        /// Bullet activation state (1 active, 2 island sleeping, ...).
        pub activation: i32,
        /// Seconds the body has been below the sleeping thresholds.
        pub deactivation_time: f64,
    }

    /// Mass and contact properties of one body.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct Material {
        /// kg; 0 = static.
        pub mass: f64,
        /// Principal moments of inertia, kg·m²; zeros = let Bullet compute them from the shape.
        pub inertia: [f64; 3],
        pub friction: f64,
        pub rolling_friction: f64,
        pub spinning_friction: f64,
        pub restitution: f64,
        /// Collision margin, m.
        pub margin: f64,
        /// Swept-sphere radius for continuous collision, m; 0 = off.
        pub ccd_radius: f64,
    }

    /// Convex hulls: `sizes[i]` consecutive xyz points per hull.
    #[derive(Clone, Debug, PartialEq)]
    pub struct HullSet {
        pub points: Vec<f64>,
        pub sizes: Vec<u32>,
    }

    /// Parameters of Bullet's HACD.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct HacdParams {
        pub min_clusters: usize,
        pub max_vertices_per_hull: usize,
        pub concavity: f64,
        pub compacity_weight: f64,
        pub volume_weight: f64,
        pub add_extra_dist_points: bool,
        pub add_faces_points: bool,
    }

    /// The joint of a robot link to its parent.
    #[derive(Debug)]
    #[repr(u8)]
    pub enum JointType {
        Fixed,
        Revolute,
        Prismatic,
    }

    /// The kind of a robot link's collision shape.
    #[derive(Debug)]
    #[repr(u8)]
    pub enum ShapeKind {
        /// dims = half extents.
        Box,
        /// dims[0] = radius.
        Sphere,
        /// dims = (radius, half length) about z.
        CylinderZ,
        /// dims = (radius, half length of the segment) about z.
        CapsuleZ,
        /// Points in `hull_points`.
        ConvexHull,
    }

    /// What `World::step` did: all `n` steps, or where it stopped on a diverged body.
    #[derive(Clone, Copy, Debug, PartialEq, Eq)]
    pub struct StepResult {
        /// Steps taken, the diverging one included.
        pub steps: u32,
        /// Whether a body's state became non-finite or exceeded the speed limit.
        pub diverged: bool,
        /// The diverged rigid body's id (when `robot` is false).
        pub body: u32,
        /// The robot's joint state diverged.
        pub robot: bool,
    }

    /// One link of a fixed-base multibody robot (Bullet's frames: each link at its centre of mass).
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct LinkSpec {
        /// Index of the parent link, −1 for the base; parents precede children.
        pub parent: i32,
        pub joint: JointType,
        /// Joint axis in this link's frame.
        pub axis: [f64; 3],
        /// Quaternion [x, y, z, w] rotating parent-frame vectors into this frame at q = 0.
        pub rot_parent_to_this: [f64; 4],
        /// From the parent's centre of mass to the joint, parent frame, m.
        pub parent_com_to_pivot: [f64; 3],
        /// From the joint to this link's centre of mass, this frame, m.
        pub pivot_to_com: [f64; 3],
        /// kg.
        pub mass: f64,
        /// Principal moments, kg·m².
        pub inertia: [f64; 3],
        /// This link's shapes: `shapes[shape_start .. shape_start + shape_count]`.
        pub shape_start: u32,
        pub shape_count: u32,
        /// Motor force/torque limit, N or N·m.
        pub max_force: f64,
        /// Joint position limits, rad or m, held by a limit constraint when lower < upper.
        pub lower: f64,
        pub upper: f64,
        /// The drive's top speed, rad/s or m/s (the motor never asks for more); 0 = none.
        pub max_speed: f64,
        /// Contact friction of this link's colliders.
        pub friction: f64,
        /// Contact stiffness (N/m) and damping (N·s/m) of this link's colliders; a stiffness
        /// of 0 leaves them rigid.
        pub contact_stiffness: f64,
        pub contact_damping: f64,
        /// Whether this link's contacts keep their friction anchors (Bullet's
        /// `CF_HAS_FRICTION_ANCHOR`: a contact point persists while its friction stays inside
        /// the friction cone, and the solver corrects the tangential drift between its two
        /// points, so a held object does not creep out of the pads).
        pub friction_anchor: bool,
        /// Spinning (torsional) friction of this link's colliders, m: Bullet multiplies it with
        /// the other body's, and a contact resists turning about its normal up to the product
        /// times its normal force.
        pub spinning_friction: f64,
    }

    /// One collision shape of a robot link, in the link's centre-of-mass frame.
    #[derive(Clone, Copy, Debug, PartialEq)]
    pub struct ShapeSpec {
        pub kind: ShapeKind,
        pub dims: [f64; 3],
        pub pose: Pose,
        pub hull_start: u32,
        pub hull_count: u32,
    }

    unsafe extern "C++" {
        include!("pushgrasp/cpp/bullet_shim.h");

        type Pose = crate::ffi::common::Pose;
        type World;

        fn new_world(
            gravity_z: f64,
            solver_iterations: i32,
            dt: f64,
            contact_erp: f64,
        ) -> Result<UniquePtr<World>>;
        fn add_static_box(
            self: Pin<&mut World>,
            half_extents: [f64; 3],
            pose: &Pose,
            material: &Material,
        ) -> Result<u32>;
        fn add_box(
            self: Pin<&mut World>,
            half_extents: [f64; 3],
            pose: &Pose,
            material: &Material,
        ) -> Result<u32>;
        fn add_sphere(
            self: Pin<&mut World>,
            radius: f64,
            pose: &Pose,
            material: &Material,
        ) -> Result<u32>;
        fn add_cylinder_z(
            self: Pin<&mut World>,
            radius: f64,
            half_height: f64,
            pose: &Pose,
            material: &Material,
        ) -> Result<u32>;
        fn add_convex_parts(
            self: Pin<&mut World>,
            points: &[f64],
            part_sizes: &[u32],
            pose: &Pose,
            material: &Material,
        ) -> Result<u32>;
        fn remove_body(self: Pin<&mut World>, id: u32) -> Result<()>;
        fn body_state(self: &World, id: u32) -> Result<BodyState>;
        fn set_body_state(self: Pin<&mut World>, id: u32, state: &BodyState) -> Result<()>;
        fn body_aabb(self: &World, id: u32) -> Result<[f64; 6]>;
        fn body_support(self: &World, id: u32, dir: [f64; 3]) -> Result<f64>;
        fn step(self: Pin<&mut World>, n: u32, max_speed: f64) -> Result<StepResult>;
        fn max_speeds(self: &World) -> [f64; 2];
        fn add_robot(
            self: Pin<&mut World>,
            base: &Pose,
            base_shapes: u32,
            links: &[LinkSpec],
            shapes: &[ShapeSpec],
            hull_points: &[f64],
            friction: f64,
            margin: f64,
        ) -> Result<()>;
        /// Joint positions and velocities of every link (0 for fixed joints) into the
        /// caller's buffers, one value per link each.
        fn robot_joint_state(self: &World, q: &mut [f64], qd: &mut [f64]) -> Result<()>;
        fn set_robot_joint_state(self: Pin<&mut World>, q: &[f64], qd: &[f64]) -> Result<()>;
        fn set_robot_motors(
            self: Pin<&mut World>,
            q: &[f64],
            qd: &[f64],
            kp: &[f64],
            kd: &[f64],
            max_force: &[f64],
        ) -> Result<()>;
        fn couple_robot_joints(self: Pin<&mut World>, a: u32, b: u32, max_force: f64)
            -> Result<()>;
        fn robot_link_poses(self: &World) -> Result<Vec<f64>>;
        fn robot_table_contacts(self: &World, depth: f64) -> u32;
        /// Collision detection alone; per pair of rigid bodies deeper than `min_depth`:
        /// id a, id b, depth (m), normal on b toward a (xyz).
        fn penetrations(self: Pin<&mut World>, min_depth: f64) -> Result<Vec<f64>>;
        /// Volume of the convex hull of xyz points, m³.
        fn convex_hull_volume(points: &[f64]) -> Result<f64>;
        fn ray_cast(self: &World, from: &[f64], to: &[f64]) -> Result<Vec<f64>>;

        fn hacd_decompose(
            vertices: &[f64],
            triangles: &[u32],
            params: &HacdParams,
        ) -> Result<HullSet>;
    }
}

pub(crate) use ffi::*;
