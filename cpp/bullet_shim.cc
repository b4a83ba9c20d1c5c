#include "pushgrasp/cpp/bullet_shim.h"

#include <btBulletDynamicsCommon.h>
#include <BulletDynamics/Featherstone/btMultiBody.h>
#include <BulletDynamics/Featherstone/btMultiBodyConstraintSolver.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointLimitConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyJointMotor.h>
#include <BulletDynamics/Featherstone/btMultiBodyGearConstraint.h>
#include <BulletDynamics/Featherstone/btMultiBodyLinkCollider.h>
#include <BulletDynamics/Featherstone/btMultiBodyDynamicsWorld.h>
#include <HACD/hacdHACD.h>
#include <LinearMath/btConvexHullComputer.h>

#include <cmath>
#include <stdexcept>
#include <string>

#include "pushgrasp/src/ffi/bullet.rs.h"

namespace pushgrasp {
namespace {

btTransform to_bt(const Pose& p) {
  btQuaternion q(p.rotation[0], p.rotation[1], p.rotation[2], p.rotation[3]);
  if (!std::isfinite(q.length2()) || q.length2() < 1e-12) {
    throw std::invalid_argument("pose rotation is not a unit quaternion");
  }
  q.normalize();
  return btTransform(q, btVector3(p.position[0], p.position[1], p.position[2]));
}

Pose from_bt(const btTransform& t) {
  const btVector3& o = t.getOrigin();
  btQuaternion q = t.getRotation();
  return Pose{{o.x(), o.y(), o.z()}, {q.x(), q.y(), q.z(), q.w()}};
}

std::array<double, 3> arr(const btVector3& v) { return {v.x(), v.y(), v.z()}; }

bool finite(const btVector3& v) {
  return std::isfinite(v.x()) && std::isfinite(v.y()) && std::isfinite(v.z());
}

}  // namespace

World::World(double gravity_z, int32_t solver_iterations, double dt, double contact_erp) : dt_(dt) {
  if (!(dt > 0.0) || !std::isfinite(dt)) throw std::invalid_argument("dt must be positive");
  config_ = std::make_unique<btDefaultCollisionConfiguration>();
  dispatcher_ = std::make_unique<btCollisionDispatcher>(config_.get());
  broadphase_ = std::make_unique<btDbvtBroadphase>();
  solver_ = std::make_unique<btMultiBodyConstraintSolver>();
  world_ = std::make_unique<btMultiBodyDynamicsWorld>(dispatcher_.get(), broadphase_.get(),
                                                      solver_.get(), config_.get());
  world_->setGravity(btVector3(0, 0, gravity_z));
  world_->getSolverInfo().m_numIterations = solver_iterations;
  // Contact error reduction: the multibody solver turns penetration into velocity
  // (erp · depth / dt); the arm's stiff motors press into objects, so this bounds how fast
  // they are pushed back out.
  if (!(contact_erp > 0.0 && contact_erp <= 1.0)) throw std::invalid_argument("contact erp must be in (0, 1]");
  world_->getSolverInfo().m_erp2 = contact_erp;
  // Deterministic, fixed-order solving: no randomised constraint order.
  world_->getSolverInfo().m_solverMode &= ~SOLVER_RANDMIZE_ORDER;
}

World::~World() {
  if (robot_) {
    for (auto& m : robot_->motors) {
      if (m) world_->removeMultiBodyConstraint(m.get());
    }
    for (auto& c : robot_->couplings) world_->removeMultiBodyConstraint(c.get());
    for (auto& c : robot_->limits) world_->removeMultiBodyConstraint(c.get());
    for (auto& c : robot_->colliders) world_->removeCollisionObject(c.get());
    world_->removeMultiBody(robot_->body.get());
  }
  for (auto& b : bodies_) {
    if (b) world_->removeRigidBody(b->rigid.get());
  }
  bodies_.clear();
}

btRigidBody& World::body(uint32_t id) const {
  if (id >= bodies_.size() || !bodies_[id]) {
    throw std::out_of_range("no body with id " + std::to_string(id));
  }
  return *bodies_[id]->rigid;
}

uint32_t World::add_body(std::unique_ptr<btCollisionShape> shape,
                         std::vector<std::unique_ptr<btCollisionShape>> children,
                         const Pose& pose, const Material& m) {
  if (!(m.mass >= 0.0) || !std::isfinite(m.mass)) throw std::invalid_argument("mass must be >= 0");
  btVector3 inertia(m.inertia[0], m.inertia[1], m.inertia[2]);
  if (m.mass > 0.0 && !(inertia.x() > 0 && inertia.y() > 0 && inertia.z() > 0)) {
    shape->calculateLocalInertia(m.mass, inertia);
  }
  btRigidBody::btRigidBodyConstructionInfo info(m.mass, nullptr, shape.get(), inertia);
  info.m_startWorldTransform = to_bt(pose);
  info.m_friction = m.friction;
  info.m_rollingFriction = m.rolling_friction;
  info.m_spinningFriction = m.spinning_friction;
  info.m_restitution = m.restitution;
  auto body = std::make_unique<Body>();
  body->rigid = std::make_unique<btRigidBody>(info);
  if (m.ccd_radius > 0.0) {
    body->rigid->setCcdMotionThreshold(m.ccd_radius);
    body->rigid->setCcdSweptSphereRadius(m.ccd_radius);
  }
  body->shapes = std::move(children);
  body->shapes.push_back(std::move(shape));
  // The id, for contact queries (robot link colliders keep Bullet's -1).
  body->rigid->setUserIndex(static_cast<int>(bodies_.size()));
  world_->addRigidBody(body->rigid.get());
  bodies_.push_back(std::move(body));
  return static_cast<uint32_t>(bodies_.size() - 1);
}

uint32_t World::add_static_box(std::array<double, 3> h, const Pose& pose, const Material& m) {
  Material s = m;
  s.mass = 0.0;
  auto shape = std::make_unique<btBoxShape>(btVector3(h[0], h[1], h[2]));
  shape->setMargin(m.margin);
  return add_body(std::move(shape), {}, pose, s);
}

uint32_t World::add_box(std::array<double, 3> h, const Pose& pose, const Material& m) {
  if (!(h[0] > 0 && h[1] > 0 && h[2] > 0)) throw std::invalid_argument("box half extents must be > 0");
  auto shape = std::make_unique<btBoxShape>(btVector3(h[0], h[1], h[2]));
  shape->setMargin(m.margin);
  return add_body(std::move(shape), {}, pose, m);
}

uint32_t World::add_sphere(double radius, const Pose& pose, const Material& m) {
  if (!(radius > 0)) throw std::invalid_argument("sphere radius must be > 0");
  auto shape = std::make_unique<btSphereShape>(radius);
  return add_body(std::move(shape), {}, pose, m);
}

uint32_t World::add_cylinder_z(double radius, double half_height, const Pose& pose,
                               const Material& m) {
  if (!(radius > 0 && half_height > 0)) throw std::invalid_argument("cylinder dimensions must be > 0");
  auto shape = std::make_unique<btCylinderShapeZ>(btVector3(radius, radius, half_height));
  shape->setMargin(m.margin);
  return add_body(std::move(shape), {}, pose, m);
}

uint32_t World::add_convex_parts(rust::Slice<const double> points,
                                 rust::Slice<const uint32_t> part_sizes, const Pose& pose,
                                 const Material& m) {
  size_t total = 0;
  for (uint32_t s : part_sizes) {
    if (s < 4) throw std::invalid_argument("a convex part needs at least 4 points");
    total += s;
  }
  if (part_sizes.empty()) throw std::invalid_argument("a convex body needs at least one part");
  if (total * 3 != points.size()) throw std::invalid_argument("part sizes do not match point count");
  for (double v : points) {
    if (!std::isfinite(v)) throw std::invalid_argument("convex part has a non-finite point");
  }
  auto make_hull = [&](size_t start, size_t count) {
    // Bullet collides a hull inflated by its margin: shrink the hull by the margin first, so
    // that hull + margin is the given surface (a touching pair of blocks then touches).
    btConvexHullComputer shrunk;
    const double got = shrunk.compute(&points[start * 3], 3 * sizeof(double), static_cast<int>(count),
                                      m.margin, 0.25);
    auto hull = std::make_unique<btConvexHullShape>();
    if (got >= 0.0 && shrunk.vertices.size() >= 4) {
      for (int i = 0; i < shrunk.vertices.size(); ++i) hull->addPoint(shrunk.vertices[i], false);
    } else {
      for (size_t i = 0; i < count; ++i) {
        const double* p = &points[(start + i) * 3];
        hull->addPoint(btVector3(p[0], p[1], p[2]), false);
      }
    }
    // The margin first: the cached local AABB is computed with the current margin
    // (Bullet's default is 4 cm).
    hull->setMargin(m.margin);
    hull->recalcLocalAabb();
    return hull;
  };
  if (part_sizes.size() == 1) {
    return add_body(make_hull(0, part_sizes[0]), {}, pose, m);
  }
  auto compound = std::make_unique<btCompoundShape>(true, static_cast<int>(part_sizes.size()));
  std::vector<std::unique_ptr<btCollisionShape>> children;
  size_t start = 0;
  btTransform identity;
  identity.setIdentity();
  for (uint32_t s : part_sizes) {
    auto hull = make_hull(start, s);
    compound->addChildShape(identity, hull.get());
    children.push_back(std::move(hull));
    start += s;
  }
  return add_body(std::move(compound), std::move(children), pose, m);
}

void World::remove_body(uint32_t id) {
  btRigidBody& b = body(id);
  world_->removeRigidBody(&b);
  bodies_[id].reset();
}

BodyState World::body_state(uint32_t id) const {
  const btRigidBody& b = body(id);
  BodyState s;
  s.pose = from_bt(b.getWorldTransform());
  s.linear_velocity = arr(b.getLinearVelocity());
  s.angular_velocity = arr(b.getAngularVelocity());
  s.activation = b.getActivationState();
  s.deactivation_time = b.getDeactivationTime();
  return s;
}

void World::set_body_state(uint32_t id, const BodyState& s) {
  btRigidBody& b = body(id);
  btTransform t = to_bt(s.pose);
  b.setWorldTransform(t);
  b.setInterpolationWorldTransform(t);
  btVector3 v(s.linear_velocity[0], s.linear_velocity[1], s.linear_velocity[2]);
  btVector3 w(s.angular_velocity[0], s.angular_velocity[1], s.angular_velocity[2]);
  b.setLinearVelocity(v);
  b.setAngularVelocity(w);
  b.setInterpolationLinearVelocity(v);
  b.setInterpolationAngularVelocity(w);
  b.forceActivationState(s.activation);
  b.setDeactivationTime(s.deactivation_time);
  world_->updateSingleAabb(&b);
}

std::array<double, 6> World::body_aabb(uint32_t id) const {
  const btRigidBody& b = body(id);
  btVector3 lo, hi;
  b.getCollisionShape()->getAabb(b.getWorldTransform(), lo, hi);
  return {lo.x(), lo.y(), lo.z(), hi.x(), hi.y(), hi.z()};
}

double World::body_support(uint32_t id, std::array<double, 3> d) const {
  const btRigidBody& b = body(id);
  const btTransform& t = b.getWorldTransform();
  btVector3 dir(d[0], d[1], d[2]);
  if (!finite(dir) || dir.length2() == 0.0) throw std::invalid_argument("support direction must be finite and non-zero");
  auto support = [&](const btCollisionShape* shape, const btTransform& tr) {
    if (!shape->isConvex()) throw std::logic_error("support of a non-convex child shape");
    auto convex = static_cast<const btConvexShape*>(shape);
    btVector3 local = convex->localGetSupportingVertex(dir * tr.getBasis());
    return (tr * local).dot(dir);
  };
  const btCollisionShape* shape = b.getCollisionShape();
  if (shape->isCompound()) {
    auto compound = static_cast<const btCompoundShape*>(shape);
    double best = -BT_LARGE_FLOAT;
    for (int i = 0; i < compound->getNumChildShapes(); ++i) {
      best = std::max(best, support(compound->getChildShape(i), t * compound->getChildTransform(i)));
    }
    return best;
  }
  return support(shape, t);
}

StepResult World::step(uint32_t n, double max_speed) {
  for (uint32_t i = 0; i < n; ++i) {
    // maxSubSteps = 0: one internal step of exactly dt, no interpolation.
    world_->stepSimulation(dt_, 0, dt_);
    for (size_t id = 0; id < bodies_.size(); ++id) {
      const auto& slot = bodies_[id];
      if (!slot || slot->rigid->isStaticObject()) continue;
      const btRigidBody& b = *slot->rigid;
      const btVector3& v = b.getLinearVelocity();
      if (!finite(b.getWorldTransform().getOrigin()) || !finite(v) ||
          !finite(b.getAngularVelocity()) || v.length() > max_speed) {
        return StepResult{i + 1, true, static_cast<uint32_t>(id), false};
      }
    }
    if (robot_) {
      const btMultiBody* mb = robot_->body.get();
      for (int l = 0; l < mb->getNumLinks(); ++l) {
        if (mb->getLink(l).m_jointType == btMultibodyLink::eFixed) continue;
        if (!std::isfinite(mb->getJointPos(l)) || !std::isfinite(mb->getJointVel(l))) {
          return StepResult{i + 1, true, 0, true};
        }
      }
    }
  }
  return StepResult{n, false, 0, false};
}

rust::Vec<double> World::ray_cast(rust::Slice<const double> from, rust::Slice<const double> to) const {
  if (from.size() != to.size() || from.size() % 3 != 0) throw std::invalid_argument("ray endpoints must be matching xyz triples");
  rust::Vec<double> out;
  out.reserve(from.size() / 3);
  for (size_t i = 0; i < from.size(); i += 3) {
    btVector3 a(from[i], from[i + 1], from[i + 2]);
    btVector3 b(to[i], to[i + 1], to[i + 2]);
    btCollisionWorld::ClosestRayResultCallback cb(a, b);
    world_->rayTest(a, b, cb);
    out.push_back(cb.hasHit() ? cb.m_closestHitFraction : -1.0);
  }
  return out;
}

std::array<double, 2> World::max_speeds() const {
  double lin = 0.0, ang = 0.0;
  for (const auto& slot : bodies_) {
    if (!slot || slot->rigid->isStaticObject() || !slot->rigid->isActive()) continue;
    lin = std::max(lin, slot->rigid->getLinearVelocity().length());
    ang = std::max(ang, slot->rigid->getAngularVelocity().length());
  }
  return {lin, ang};
}

namespace {

std::unique_ptr<btCollisionShape> make_shape(const ShapeSpec& s, rust::Slice<const double> hull_points,
                                             double margin) {
  std::unique_ptr<btCollisionShape> shape;
  switch (s.kind) {
    case ShapeKind::Box:
      shape = std::make_unique<btBoxShape>(btVector3(s.dims[0], s.dims[1], s.dims[2]));
      break;
    case ShapeKind::Sphere:
      shape = std::make_unique<btSphereShape>(s.dims[0]);
      break;
    case ShapeKind::CylinderZ:
      shape = std::make_unique<btCylinderShapeZ>(btVector3(s.dims[0], s.dims[0], s.dims[1]));
      break;
    case ShapeKind::CapsuleZ:
      shape = std::make_unique<btCapsuleShapeZ>(s.dims[0], 2.0 * s.dims[1]);
      break;
    case ShapeKind::ConvexHull: {
      if (static_cast<size_t>(s.hull_start + s.hull_count) * 3 > hull_points.size() || s.hull_count < 4) {
        throw std::invalid_argument("robot hull shape points out of range");
      }
      auto hull = std::make_unique<btConvexHullShape>();
      for (uint32_t i = 0; i < s.hull_count; ++i) {
        const double* p = &hull_points[(s.hull_start + i) * 3];
        hull->addPoint(btVector3(p[0], p[1], p[2]), false);
      }
      hull->setMargin(margin);
      hull->recalcLocalAabb();
      shape = std::move(hull);
      break;
    }
    default:
      throw std::invalid_argument("unknown robot shape kind");
  }
  if (s.kind != ShapeKind::ConvexHull) shape->setMargin(margin);
  return shape;
}

}  // namespace

void World::add_robot(const Pose& base, uint32_t base_shapes, rust::Slice<const LinkSpec> links,
                      rust::Slice<const ShapeSpec> shapes, rust::Slice<const double> hull_points,
                      double friction, double margin) {
  if (robot_) throw std::logic_error("the world already has a robot");
  if (base_shapes > shapes.size()) throw std::invalid_argument("base shape count out of range");
  auto robot = std::make_unique<Robot>();
  const int n = static_cast<int>(links.size());
  robot->body = std::make_unique<btMultiBody>(n, 1.0, btVector3(0.1, 0.1, 0.1), true, false);
  btMultiBody* mb = robot->body.get();
  for (int i = 0; i < n; ++i) {
    const LinkSpec& l = links[i];
    if (l.parent < -1 || l.parent >= i) throw std::invalid_argument("link parent must precede the link");
    if (!(l.mass > 0.0)) throw std::invalid_argument("link mass must be > 0");
    btVector3 inertia(l.inertia[0], l.inertia[1], l.inertia[2]);
    btQuaternion rot(l.rot_parent_to_this[0], l.rot_parent_to_this[1], l.rot_parent_to_this[2],
                     l.rot_parent_to_this[3]);
    btVector3 axis(l.axis[0], l.axis[1], l.axis[2]);
    btVector3 to_pivot(l.parent_com_to_pivot[0], l.parent_com_to_pivot[1], l.parent_com_to_pivot[2]);
    btVector3 to_com(l.pivot_to_com[0], l.pivot_to_com[1], l.pivot_to_com[2]);
    switch (l.joint) {
      case JointType::Fixed:
        mb->setupFixed(i, l.mass, inertia, l.parent, rot, to_pivot, to_com);
        break;
      case JointType::Revolute:
        mb->setupRevolute(i, l.mass, inertia, l.parent, rot, axis, to_pivot, to_com, true);
        break;
      case JointType::Prismatic:
        mb->setupPrismatic(i, l.mass, inertia, l.parent, rot, axis, to_pivot, to_com, true);
        break;
      default:
        throw std::invalid_argument("unknown joint type");
    }
  }
  mb->finalizeMultiDof();
  mb->setBaseWorldTransform(to_bt(base));
  mb->setHasSelfCollision(false);
  mb->setLinearDamping(0.0);
  mb->setAngularDamping(0.0);
  mb->setUseGyroTerm(true);
  world_->addMultiBody(mb);

  auto collider_for = [&](int link, uint32_t start, uint32_t count) {
    if (count == 0) return;
    if (static_cast<size_t>(start + count) > shapes.size()) throw std::invalid_argument("link shapes out of range");
    auto compound = std::make_unique<btCompoundShape>(true, static_cast<int>(count));
    for (uint32_t k = 0; k < count; ++k) {
      const ShapeSpec& sp = shapes[start + k];
      auto child = make_shape(sp, hull_points, margin);
      compound->addChildShape(to_bt(sp.pose), child.get());
      robot->shapes.push_back(std::move(child));
    }
    auto col = std::make_unique<btMultiBodyLinkCollider>(mb, link);
    col->setCollisionShape(compound.get());
    col->setFriction(link >= 0 ? links[link].friction : friction);
    if (link >= 0 && links[link].contact_stiffness > 0.0)
      col->setContactStiffnessAndDamping(links[link].contact_stiffness, links[link].contact_damping);
    col->setRollingFriction(0.0);
    col->setSpinningFriction(link >= 0 ? links[link].spinning_friction : 0.0);
    col->setRestitution(0.0);
    if (link >= 0 && links[link].friction_anchor)
      col->setCollisionFlags(col->getCollisionFlags() | btCollisionObject::CF_HAS_FRICTION_ANCHOR);
    robot->shapes.push_back(std::move(compound));
    if (link < 0) {
      col->setWorldTransform(mb->getBaseWorldTransform());
      world_->addCollisionObject(col.get(), btBroadphaseProxy::StaticFilter,
                                 btBroadphaseProxy::AllFilter ^ btBroadphaseProxy::StaticFilter);
      mb->setBaseCollider(col.get());
    } else {
      world_->addCollisionObject(col.get(), btBroadphaseProxy::DefaultFilter, btBroadphaseProxy::AllFilter);
      mb->getLink(link).m_collider = col.get();
    }
    robot->colliders.push_back(std::move(col));
  };
  collider_for(-1, 0, base_shapes);
  for (int i = 0; i < n; ++i) collider_for(i, links[i].shape_start, links[i].shape_count);

  robot->motors.resize(n);
  for (int i = 0; i < n; ++i) {
    if (links[i].joint == JointType::Fixed) continue;
    auto motor = std::make_unique<btMultiBodyJointMotor>(mb, i, 0.0, links[i].max_force * dt_);
    // The velocity the motor asks of the joint (its position and velocity terms together) is
    // clamped to the drive's top speed: a joint held back by an obstacle does not spring
    // free faster than its drive can turn.
    if (links[i].max_speed > 0.0) motor->setRhsClamp(links[i].max_speed);
    world_->addMultiBodyConstraint(motor.get());
    robot->motors[i] = std::move(motor);
    // The model's position limits hold against the motors and contacts alike (without them
    // a finger driven open kept going past its stop).
    if (links[i].lower < links[i].upper) {
      auto limit = std::make_unique<btMultiBodyJointLimitConstraint>(mb, i, links[i].lower, links[i].upper);
      world_->addMultiBodyConstraint(limit.get());
      robot->limits.push_back(std::move(limit));
    }
  }
  btAlignedObjectArray<btQuaternion> q;
  btAlignedObjectArray<btVector3> m;
  mb->forwardKinematics(q, m);
  mb->updateCollisionObjectWorldTransforms(q, m);
  robot_ = std::move(robot);
}

void World::couple_robot_joints(uint32_t a, uint32_t b, double max_force) {
  if (!robot_) throw std::logic_error("no robot");
  btMultiBody* mb = robot_->body.get();
  const int n = mb->getNumLinks();
  if (a >= static_cast<uint32_t>(n) || b >= static_cast<uint32_t>(n) || a == b) {
    throw std::invalid_argument("coupled links out of range");
  }
  if (mb->getLink(a).m_jointType == btMultibodyLink::eFixed ||
      mb->getLink(b).m_jointType == btMultibodyLink::eFixed) {
    throw std::invalid_argument("coupled links must have moving joints");
  }
  if (!(max_force > 0.0) || !std::isfinite(max_force)) throw std::invalid_argument("coupling force must be positive");
  const btMatrix3x3 identity = btMatrix3x3::getIdentity();
  auto gear = std::make_unique<btMultiBodyGearConstraint>(mb, a, mb, b, btVector3(0, 0, 0), btVector3(0, 0, 0),
                                                          identity, identity);
  // qd_a + ratio * qd_b = 0 with ratio -1: the joints move together; the position error
  // is corrected at this rate so they do not drift apart.
  gear->setGearRatio(-1.0);
  gear->setErp(0.2);
  gear->setMaxAppliedImpulse(max_force * dt_);
  world_->addMultiBodyConstraint(gear.get());
  robot_->couplings.push_back(std::move(gear));
}

void World::robot_joint_state(rust::Slice<double> q, rust::Slice<double> qd) const {
  if (!robot_) throw std::logic_error("no robot");
  const btMultiBody* mb = robot_->body.get();
  const int n = mb->getNumLinks();
  if (q.size() != static_cast<size_t>(n) || qd.size() != static_cast<size_t>(n)) {
    throw std::invalid_argument("joint state buffers must hold one value per link");
  }
  for (int i = 0; i < n; ++i) {
    const bool fixed = mb->getLink(i).m_jointType == btMultibodyLink::eFixed;
    q[i] = fixed ? 0.0 : mb->getJointPos(i);
    qd[i] = fixed ? 0.0 : mb->getJointVel(i);
  }
}

void World::set_robot_joint_state(rust::Slice<const double> q, rust::Slice<const double> qd) {
  if (!robot_) throw std::logic_error("no robot");
  btMultiBody* mb = robot_->body.get();
  const int n = mb->getNumLinks();
  if (q.size() != static_cast<size_t>(n) || qd.size() != static_cast<size_t>(n)) {
    throw std::invalid_argument("joint state length does not match the robot's links");
  }
  for (int i = 0; i < n; ++i) {
    if (!std::isfinite(q[i]) || !std::isfinite(qd[i])) throw std::invalid_argument("joint state is not finite");
    if (mb->getLink(i).m_jointType == btMultibodyLink::eFixed) continue;
    mb->setJointPos(i, q[i]);
    mb->setJointVel(i, qd[i]);
  }
  btAlignedObjectArray<btQuaternion> wq;
  btAlignedObjectArray<btVector3> wm;
  mb->forwardKinematics(wq, wm);
  mb->updateCollisionObjectWorldTransforms(wq, wm);
}

void World::set_robot_motors(rust::Slice<const double> q, rust::Slice<const double> qd,
                             rust::Slice<const double> kp, rust::Slice<const double> kd,
                             rust::Slice<const double> max_force) {
  if (!robot_) throw std::logic_error("no robot");
  const size_t n = robot_->motors.size();
  if (q.size() != n || qd.size() != n || kp.size() != n || kd.size() != n || max_force.size() != n) {
    throw std::invalid_argument("motor command length does not match the robot's links");
  }
  for (size_t i = 0; i < n; ++i) {
    auto& m = robot_->motors[i];
    if (!m) continue;
    if (!std::isfinite(q[i]) || !std::isfinite(qd[i]) || !std::isfinite(kp[i]) || !std::isfinite(kd[i]) ||
        !(max_force[i] >= 0.0)) {
      throw std::invalid_argument("motor command is not finite");
    }
    m->setPositionTarget(q[i], kp[i]);
    m->setVelocityTarget(qd[i], kd[i]);
    m->setMaxAppliedImpulse(max_force[i] * dt_);
  }
}

rust::Vec<double> World::robot_link_poses() const {
  if (!robot_) throw std::logic_error("no robot");
  const btMultiBody* mb = robot_->body.get();
  rust::Vec<double> out;
  for (int i = 0; i < mb->getNumLinks(); ++i) {
    btTransform t;
    t.setIdentity();
    t.setOrigin(mb->localPosToWorld(i, btVector3(0, 0, 0)));
    btMatrix3x3 basis = mb->localFrameToWorld(i, btMatrix3x3::getIdentity());
    t.setBasis(basis);
    Pose p = from_bt(t);
    for (double v : p.position) out.push_back(v);
    for (double v : p.rotation) out.push_back(v);
  }
  return out;
}

uint32_t World::robot_table_contacts(double depth) const {
  if (!robot_ || bodies_.empty() || !bodies_[0]) return 0;
  const btCollisionObject* table = bodies_[0]->rigid.get();
  uint32_t count = 0;
  const int nm = dispatcher_->getNumManifolds();
  for (int i = 0; i < nm; ++i) {
    const btPersistentManifold* m = dispatcher_->getManifoldByIndexInternal(i);
    const btCollisionObject* a = m->getBody0();
    const btCollisionObject* b = m->getBody1();
    const btCollisionObject* other = a == table ? b : (b == table ? a : nullptr);
    if (!other || !btMultiBodyLinkCollider::upcast(other)) continue;
    for (int k = 0; k < m->getNumContacts(); ++k) {
      if (m->getContactPoint(k).getDistance() < -depth) ++count;
    }
  }
  return count;
}

rust::Vec<double> World::penetrations(double min_depth) {
  world_->performDiscreteCollisionDetection();
  rust::Vec<double> out;
  const int nm = dispatcher_->getNumManifolds();
  for (int i = 0; i < nm; ++i) {
    const btPersistentManifold* m = dispatcher_->getManifoldByIndexInternal(i);
    const int a = m->getBody0()->getUserIndex();
    const int b = m->getBody1()->getUserIndex();
    if (a < 0 || b < 0 || m->getNumContacts() == 0) continue;
    int deepest = 0;
    for (int k = 1; k < m->getNumContacts(); ++k) {
      if (m->getContactPoint(k).getDistance() < m->getContactPoint(deepest).getDistance()) deepest = k;
    }
    const btManifoldPoint& p = m->getContactPoint(deepest);
    if (-p.getDistance() <= min_depth) continue;
    const btVector3& n = p.m_normalWorldOnB;
    for (double v : {static_cast<double>(a), static_cast<double>(b), -p.getDistance(), n.x(), n.y(), n.z()}) {
      out.push_back(v);
    }
  }
  return out;
}

double convex_hull_volume(rust::Slice<const double> points) {
  if (points.size() % 3 != 0 || points.size() < 12) throw std::invalid_argument("a hull needs at least 4 xyz points");
  btConvexHullComputer hull;
  hull.compute(points.data(), 3 * sizeof(double), static_cast<int>(points.size() / 3), 0.0, 0.0);
  double volume = 0.0;
  for (int f = 0; f < hull.faces.size(); ++f) {
    const btConvexHullComputer::Edge* first = &hull.edges[hull.faces[f]];
    const btVector3& p0 = hull.vertices[first->getSourceVertex()];
    const btConvexHullComputer::Edge* e = first->getNextEdgeOfFace();
    while (e->getTargetVertex() != first->getSourceVertex()) {
      const btVector3& p1 = hull.vertices[e->getSourceVertex()];
      const btVector3& p2 = hull.vertices[e->getTargetVertex()];
      volume += p0.dot(p1.cross(p2)) / 6.0;
      e = e->getNextEdgeOfFace();
    }
  }
  return std::abs(volume);
}

std::unique_ptr<World> new_world(double gravity_z, int32_t solver_iterations, double dt,
                                 double contact_erp) {
  return std::make_unique<World>(gravity_z, solver_iterations, dt, contact_erp);
}

HullSet hacd_decompose(rust::Slice<const double> vertices, rust::Slice<const uint32_t> triangles,
                       const HacdParams& params) {
  if (vertices.size() % 3 != 0 || triangles.size() % 3 != 0 || triangles.empty()) {
    throw std::invalid_argument("HACD input must be whole vertices and triangles");
  }
  const size_t nv = vertices.size() / 3;
  std::vector<HACD::Vec3<HACD::Real>> pts(nv);
  for (size_t i = 0; i < nv; ++i) {
    pts[i] = HACD::Vec3<HACD::Real>(vertices[3 * i], vertices[3 * i + 1], vertices[3 * i + 2]);
  }
  std::vector<HACD::Vec3<long>> tris(triangles.size() / 3);
  for (size_t i = 0; i < tris.size(); ++i) {
    for (int k = 0; k < 3; ++k) {
      if (triangles[3 * i + k] >= nv) throw std::invalid_argument("triangle index out of range");
    }
    tris[i] = HACD::Vec3<long>(triangles[3 * i], triangles[3 * i + 1], triangles[3 * i + 2]);
  }
  HACD::HACD hacd;
  hacd.SetPoints(pts.data());
  hacd.SetNPoints(nv);
  hacd.SetTriangles(tris.data());
  hacd.SetNTriangles(tris.size());
  hacd.SetCompacityWeight(params.compacity_weight);
  hacd.SetVolumeWeight(params.volume_weight);
  hacd.SetNClusters(params.min_clusters);
  hacd.SetNVerticesPerCH(params.max_vertices_per_hull);
  hacd.SetConcavity(params.concavity);
  hacd.SetAddExtraDistPoints(params.add_extra_dist_points);
  hacd.SetAddFacesPoints(params.add_faces_points);
  hacd.SetAddNeighboursDistPoints(false);
  if (!hacd.Compute()) throw std::runtime_error("HACD failed to decompose the mesh");
  HullSet out;
  for (size_t c = 0; c < hacd.GetNClusters(); ++c) {
    size_t np = hacd.GetNPointsCH(c);
    size_t nt = hacd.GetNTrianglesCH(c);
    std::vector<HACD::Vec3<HACD::Real>> hp(np);
    std::vector<HACD::Vec3<long>> ht(nt);
    hacd.GetCH(c, hp.data(), ht.data());
    if (np < 4) continue;
    for (const auto& p : hp) {
      out.points.push_back(p.X());
      out.points.push_back(p.Y());
      out.points.push_back(p.Z());
    }
    out.sizes.push_back(static_cast<uint32_t>(np));
  }
  if (out.sizes.empty()) throw std::runtime_error("HACD produced no hull with volume");
  return out;
}

}  // namespace pushgrasp
