// Task-level shim over Bullet 3.24 (double precision), mirrored by src/ffi/bullet.rs.
// Only the calls the simulator needs cross the boundary; Bullet types stay here.
#pragma once
#include <array>
#include <cstdint>
#include <memory>
#include <vector>

#include "rust/cxx.h"
#include "pushgrasp/src/ffi/common.rs.h"

class btDefaultCollisionConfiguration;
class btCollisionDispatcher;
class btBroadphaseInterface;
class btMultiBodyConstraintSolver;
class btMultiBodyDynamicsWorld;
class btRigidBody;
class btCollisionShape;
class btMultiBody;
class btMultiBodyLinkCollider;
class btMultiBodyJointMotor;
class btMultiBodyGearConstraint;
class btMultiBodyJointLimitConstraint;

namespace pushgrasp {

struct BodyState;
struct Material;
struct HullSet;
struct HacdParams;
struct LinkSpec;
struct ShapeSpec;
struct StepResult;

/// One rigid body and the shapes it owns.
struct Body {
  std::unique_ptr<btRigidBody> rigid;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
};

/// A fixed-base btMultiBody robot with its colliders and joint motors.
struct Robot {
  std::unique_ptr<btMultiBody> body;
  std::vector<std::unique_ptr<btMultiBodyLinkCollider>> colliders;
  std::vector<std::unique_ptr<btCollisionShape>> shapes;
  std::vector<std::unique_ptr<btMultiBodyJointMotor>> motors;  // null for fixed links
  std::vector<std::unique_ptr<btMultiBodyGearConstraint>> couplings;
  std::vector<std::unique_ptr<btMultiBodyJointLimitConstraint>> limits;
};

/// A Bullet multibody dynamics world with a fixed step.
class World {
 public:
  World(double gravity_z, int32_t solver_iterations, double dt, double contact_erp);
  ~World();

  uint32_t add_static_box(std::array<double, 3> half_extents, const Pose& pose,
                          const Material& material);
  uint32_t add_box(std::array<double, 3> half_extents, const Pose& pose, const Material& material);
  uint32_t add_sphere(double radius, const Pose& pose, const Material& material);
  uint32_t add_cylinder_z(double radius, double half_height, const Pose& pose,
                          const Material& material);
  uint32_t add_convex_parts(rust::Slice<const double> points, rust::Slice<const uint32_t> part_sizes,
                            const Pose& pose, const Material& material);
  void remove_body(uint32_t id);

  BodyState body_state(uint32_t id) const;
  void set_body_state(uint32_t id, const BodyState& state);
  std::array<double, 6> body_aabb(uint32_t id) const;
  /// max of dir · p over the body's collision surface (margin included), world frame.
  double body_support(uint32_t id, std::array<double, 3> dir) const;

  /// Steps `n` fixed steps; after each, checks every dynamic body for a non-finite
  /// state or a speed above `max_speed`, and stops at the first offender.
  StepResult step(uint32_t n, double max_speed);
  /// Runs collision detection alone (no dynamics) and lists, per pair of rigid bodies in
  /// contact deeper than `min_depth`, six values: id a, id b, the depth (m, > 0) and the
  /// contact normal on b pointing toward a (world frame). Robot links are left out.
  rust::Vec<double> penetrations(double min_depth);
  /// Closest-hit fraction along each ray from[i] -> to[i] (xyz triples), or -1 for a miss.
  rust::Vec<double> ray_cast(rust::Slice<const double> from, rust::Slice<const double> to) const;
  /// Builds the robot (one per world). Shapes are in each link's centre-of-mass frame;
  /// shapes[0..base_shapes] belong to the base.
  void add_robot(const Pose& base, uint32_t base_shapes, rust::Slice<const LinkSpec> links,
                 rust::Slice<const ShapeSpec> shapes, rust::Slice<const double> hull_points,
                 double friction, double margin);
  /// Joint positions then velocities of every link (fixed links report 0).
  void robot_joint_state(rust::Slice<double> q, rust::Slice<double> qd) const;
  void set_robot_joint_state(rust::Slice<const double> q, rust::Slice<const double> qd);
  /// Per link: position target, velocity target, gains and force limit (fixed links ignored).
  void set_robot_motors(rust::Slice<const double> q, rust::Slice<const double> qd,
                        rust::Slice<const double> kp, rust::Slice<const double> kd,
                        rust::Slice<const double> max_force);
  /// Holds link b's joint position equal to link a's (a gear constraint, force-limited).
  void couple_robot_joints(uint32_t a, uint32_t b, double max_force);
  /// World pose (7 values: xyz, quaternion xyzw) of every link's centre-of-mass frame.
  rust::Vec<double> robot_link_poses() const;
  /// Contact points (penetration below `depth`) between the robot and the table.
  uint32_t robot_table_contacts(double depth) const;
  /// Largest linear and angular speed over awake dynamic bodies.
  std::array<double, 2> max_speeds() const;

 private:
  uint32_t add_body(std::unique_ptr<btCollisionShape> shape,
                    std::vector<std::unique_ptr<btCollisionShape>> children, const Pose& pose,
                    const Material& material);
  btRigidBody& body(uint32_t id) const;

  double dt_;
  std::unique_ptr<btDefaultCollisionConfiguration> config_;
  std::unique_ptr<btCollisionDispatcher> dispatcher_;
  std::unique_ptr<btBroadphaseInterface> broadphase_;
  std::unique_ptr<btMultiBodyConstraintSolver> solver_;
  std::unique_ptr<btMultiBodyDynamicsWorld> world_;
  std::vector<std::unique_ptr<Body>> bodies_;
  std::unique_ptr<Robot> robot_;
};

std::unique_ptr<World> new_world(double gravity_z, int32_t solver_iterations, double dt,
                                 double contact_erp);

/// Volume of the convex hull of xyz points (Bullet's btConvexHullComputer), m³.
double convex_hull_volume(rust::Slice<const double> points);

/// Approximate convex decomposition of a closed triangle mesh with Bullet's HACD.
HullSet hacd_decompose(rust::Slice<const double> vertices, rust::Slice<const uint32_t> triangles,
                       const HacdParams& params);

}  // namespace pushgrasp
