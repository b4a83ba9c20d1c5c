//! The simulated tabletop: a Bullet dynamics world with a static table at z = 0, a fixed
//! step, bodies from the object catalogue, settle-until-still, fall-off and divergence
//! detection, and exact snapshot/restore.

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use std::sync::Arc;

use super::objects::{Collision, ObjectModel};
use super::robot::RobotState;
use crate::config::SimConfig;
use crate::error::{Error, Result};
use crate::ffi::{bullet as ffi, common::Pose};

/// Index of an object in a [`World`]; stable across removal and restore.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize)]
pub struct ObjectId(pub usize);

/// Force limit of a joint coupling (a gripper's finger linkage), N: well above the fingers'
/// grip force, so the linkage holds while they squeeze.
pub(super) const COUPLING_FORCE_N: f64 = 500.0;
/// Half extents of the table box, m. Its top (z = 0) extends well beyond the workspace.
pub const TABLE_HALF_EXTENTS: [f64; 3] = [1.0, 1.0, 0.05];
/// Centre of the table box in the world, m: under the workspace, top at z = 0.
pub const TABLE_CENTRE: [f64; 3] = [-0.5, 0.0, -0.05];

/// One object in the world.
#[derive(Clone, Debug)]
pub struct Object {
    /// The shared geometry and inertia.
    pub model: Arc<ObjectModel>,
    /// RGB colour in [0, 1].
    pub color: [f32; 3],
    native: u32,
}

/// Why an object left the world (serialised, and displayed, as the sentence it stands for).
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RemovalReason {
    /// Its centre fell below `sim.fall_z_m`.
    FellOffTheTable,
    /// The gripper released it over the bin (a pick).
    ReleasedOverTheBin,
    /// An action pushed or dropped it out of the workspace.
    LeftTheWorkspace,
    /// It came to rest outside the workspace while the scene was built.
    OutsideTheWorkspaceAtReset,
    /// It left the workspace while the scene was built and was dropped again.
    Redropped,
    /// The scene was cleared to start another.
    SceneReset,
    /// A caller took it out (tests, tools).
    TakenOut,
}

impl std::fmt::Display for RemovalReason {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::FellOffTheTable => "fell off the table",
            Self::ReleasedOverTheBin => "released over the bin",
            Self::LeftTheWorkspace => "left the workspace",
            Self::OutsideTheWorkspaceAtReset => "outside the workspace at reset",
            Self::Redropped => "dropped again",
            Self::SceneReset => "scene reset",
            Self::TakenOut => "taken out",
        })
    }
}

/// An object that left the world.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Removal {
    pub id: ObjectId,
    pub name: String,
    /// Tick at which it was removed.
    pub tick: u64,
    pub reason: RemovalReason,
}

/// Two bodies that overlap (found by collision detection alone, before dynamics).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Penetration {
    /// The first body: an object, or `None` for the table (or another static body).
    pub a: Option<ObjectId>,
    /// The second body.
    pub b: Option<ObjectId>,
    /// Overlap depth, m (> 0).
    pub depth: f64,
    /// Contact normal on `b`, pointing toward `a` (world frame, unit).
    pub normal: Vector3<f64>,
}

/// The outcome of a settle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
pub struct Settle {
    /// Ticks stepped.
    pub ticks: u64,
    /// Whether everything came to rest before the tick cap.
    pub settled: bool,
}

/// The dynamic state of one body (object frame = mesh origin, world frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BodyState {
    raw: ffi::BodyState,
}

/// The full state of a world; restoring it rebuilds the world in the same body order.
#[derive(Clone, Debug)]
pub struct Snapshot {
    tick: u64,
    objects: Vec<Option<(Object, ffi::BodyState)>>,
    removed: Vec<Removal>,
    robot: Option<RobotState>,
}

impl Snapshot {
    /// Simulated tick at which it was taken.
    pub fn tick(&self) -> u64 {
        self.tick
    }
}

/// A Bullet world with the table and the objects on it. See the module docs.
pub struct World {
    pub(super) cfg: SimConfig,
    pub(super) native: cxx::UniquePtr<ffi::World>,
    objects: Vec<Option<Object>>,
    removed: Vec<Removal>,
    tick: u64,
    pub(super) robot: Option<RobotState>,
}

// SAFETY: the native world is owned exclusively by this value and never shared; Bullet
// keeps no thread-local state, so moving the whole world to another thread is sound.
unsafe impl Send for World {}

pub(super) fn to_pose(iso: &Isometry3<f64>) -> Pose {
    let t = iso.translation.vector;
    let q = iso.rotation.quaternion();
    Pose {
        position: [t.x, t.y, t.z],
        rotation: [q.i, q.j, q.k, q.w],
    }
}

pub(super) fn from_pose(p: &Pose) -> Isometry3<f64> {
    let q = UnitQuaternion::from_quaternion(Quaternion::new(
        p.rotation[3],
        p.rotation[0],
        p.rotation[1],
        p.rotation[2],
    ));
    Isometry3::from_parts(
        Translation3::new(p.position[0], p.position[1], p.position[2]),
        q,
    )
}

/// Object-frame → body-frame (centre of mass, principal axes) offset of a model.
fn body_offset(model: &ObjectModel) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::from(model.com),
        UnitQuaternion::from_rotation_matrix(&model.principal),
    )
}

impl World {
    /// An empty world: gravity, the table, the fixed step of `cfg`.
    pub fn new(cfg: &SimConfig) -> Result<Self> {
        let mut w = Self {
            cfg: *cfg,
            native: cxx::UniquePtr::null(),
            objects: Vec::new(),
            removed: Vec::new(),
            tick: 0,
            robot: None,
        };
        w.native = w.fresh_native()?;
        Ok(w)
    }

    fn fresh_native(&self) -> Result<cxx::UniquePtr<ffi::World>> {
        let mut native = ffi::new_world(
            self.cfg.gravity_z,
            self.cfg.solver_iterations,
            self.cfg.dt_s,
            self.cfg.contact_erp,
        )
        .map_err(Error::bullet)?;
        let table = ffi::Material {
            mass: 0.0,
            inertia: [0.0; 3],
            friction: self.cfg.friction,
            rolling_friction: self.cfg.rolling_friction,
            spinning_friction: self.cfg.spinning_friction,
            restitution: self.cfg.restitution,
            margin: self.cfg.collision_margin_m,
            ccd_radius: 0.0,
        };
        let pose = Pose {
            position: TABLE_CENTRE,
            rotation: [0.0, 0.0, 0.0, 1.0],
        };
        native
            .pin_mut()
            .add_static_box(TABLE_HALF_EXTENTS, &pose, &table)
            .map_err(Error::bullet)?;
        Ok(native)
    }

    /// The physics parameters.
    pub fn config(&self) -> &SimConfig {
        &self.cfg
    }

    /// Ticks stepped since creation.
    pub fn tick(&self) -> u64 {
        self.tick
    }

    /// Simulated time, s: tick × dt (never a running sum).
    pub fn time(&self) -> f64 {
        self.tick as f64 * self.cfg.dt_s
    }

    /// Adds an object with its origin at `pose` (world frame), at rest.
    pub fn add(
        &mut self,
        model: Arc<ObjectModel>,
        pose: &Isometry3<f64>,
        color: [f32; 3],
    ) -> Result<ObjectId> {
        let native = self.add_native(&model, pose)?;
        self.objects.push(Some(Object {
            model,
            color,
            native,
        }));
        Ok(ObjectId(self.objects.len() - 1))
    }

    fn add_native(&mut self, model: &ObjectModel, pose: &Isometry3<f64>) -> Result<u32> {
        if pose.translation.vector.iter().any(|v| !v.is_finite())
            || pose.rotation.coords.iter().any(|v| !v.is_finite())
        {
            return Err(Error::invalid(
                format!("pose of {}", model.name),
                "is not finite",
            ));
        }
        let body = to_pose(&(pose * body_offset(model)));
        let m = model.material(&self.cfg);
        let w = self.native.pin_mut();
        let id = match model.body_collision() {
            Collision::Box { half } => w.add_box(half, &body, &m),
            Collision::Cylinder {
                radius,
                half_height,
            } => w.add_cylinder_z(radius, half_height, &body, &m),
            Collision::Sphere { radius } => w.add_sphere(radius, &body, &m),
            Collision::Convex(parts) => {
                let sizes: Vec<u32> = parts.iter().map(|p| p.len() as u32).collect();
                let points: Vec<f64> = parts.iter().flatten().flatten().copied().collect();
                w.add_convex_parts(&points, &sizes, &body, &m)
            }
        };
        id.map_err(|e| Error::Native {
            lib: "bullet",
            message: format!("adding {}: {}", model.name, e.what()),
        })
    }

    fn object(&self, id: ObjectId) -> Result<&Object> {
        self.objects
            .get(id.0)
            .and_then(|o| o.as_ref())
            .ok_or_else(|| Error::invalid("object id", format!("{} is not in the world", id.0)))
    }

    /// Live objects in id order.
    pub fn objects(&self) -> impl Iterator<Item = (ObjectId, &Object)> {
        self.objects
            .iter()
            .enumerate()
            .filter_map(|(i, o)| o.as_ref().map(|o| (ObjectId(i), o)))
    }

    /// Number of live objects.
    pub fn len(&self) -> usize {
        self.objects.iter().filter(|o| o.is_some()).count()
    }

    /// Whether no object is left.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Objects removed so far and why.
    pub fn removals(&self) -> &[Removal] {
        &self.removed
    }

    /// Pose of the object's origin (its mesh frame) in the world.
    pub fn pose(&self, id: ObjectId) -> Result<Isometry3<f64>> {
        let o = self.object(id)?;
        let s = self.native.body_state(o.native).map_err(Error::bullet)?;
        Ok(from_pose(&s.pose) * body_offset(&o.model).inverse())
    }

    /// Centre of mass of the object in the world, m.
    pub fn centre_of_mass(&self, id: ObjectId) -> Result<Vector3<f64>> {
        let o = self.object(id)?;
        let s = self.native.body_state(o.native).map_err(Error::bullet)?;
        Ok(Vector3::from(s.pose.position))
    }

    /// Linear (m/s) and angular (rad/s) velocity of the object's body, world frame.
    pub fn velocity(&self, id: ObjectId) -> Result<(Vector3<f64>, Vector3<f64>)> {
        let o = self.object(id)?;
        let s = self.native.body_state(o.native).map_err(Error::bullet)?;
        Ok((
            Vector3::from(s.linear_velocity),
            Vector3::from(s.angular_velocity),
        ))
    }

    /// Sets an object's body velocity (m/s, rad/s), waking it.
    pub fn set_velocity(
        &mut self,
        id: ObjectId,
        linear: Vector3<f64>,
        angular: Vector3<f64>,
    ) -> Result<()> {
        let native = self.object(id)?.native;
        let mut s = self.native.body_state(native).map_err(Error::bullet)?;
        s.linear_velocity = linear.into();
        s.angular_velocity = angular.into();
        s.activation = 1;
        s.deactivation_time = 0.0;
        self.native
            .pin_mut()
            .set_body_state(native, &s)
            .map_err(Error::bullet)
    }

    /// Every pair of bodies overlapping deeper than `min_depth` (m) now, by collision detection
    /// alone (no dynamics step; the robot's links are left out).
    pub fn penetrations(&mut self, min_depth: f64) -> Result<Vec<Penetration>> {
        let raw = self
            .native
            .pin_mut()
            .penetrations(min_depth)
            .map_err(Error::bullet)?;
        let object_of = |native: f64| {
            self.objects
                .iter()
                .position(|o| o.as_ref().is_some_and(|o| f64::from(o.native) == native))
                .map(ObjectId)
        };
        Ok(raw
            .chunks_exact(6)
            .map(|c| Penetration {
                a: object_of(c[0]),
                b: object_of(c[1]),
                depth: c[2],
                normal: Vector3::new(c[3], c[4], c[5]),
            })
            .collect())
    }

    /// Moves an object by `delta` (m, world frame) and puts it at rest: a position correction
    /// that gives it no velocity.
    pub fn translate(&mut self, id: ObjectId, delta: Vector3<f64>) -> Result<()> {
        let native = self.object(id)?.native;
        let mut s = self.native.body_state(native).map_err(Error::bullet)?;
        for (p, d) in s.pose.position.iter_mut().zip(delta.iter()) {
            *p += d;
        }
        s.linear_velocity = [0.0; 3];
        s.angular_velocity = [0.0; 3];
        self.native
            .pin_mut()
            .set_body_state(native, &s)
            .map_err(Error::bullet)
    }

    /// World-frame bounds of the object's collision shape: (min, max), m.
    pub fn aabb(&self, id: ObjectId) -> Result<([f64; 3], [f64; 3])> {
        let o = self.object(id)?;
        let b = self.native.body_aabb(o.native).map_err(Error::bullet)?;
        Ok(([b[0], b[1], b[2]], [b[3], b[4], b[5]]))
    }

    /// Largest `dir · p` over the object's collision surface (margin included), world frame.
    pub fn support(&self, id: ObjectId, dir: Vector3<f64>) -> Result<f64> {
        let o = self.object(id)?;
        self.native
            .body_support(o.native, dir.into())
            .map_err(Error::bullet)
    }

    /// Full size of the collision surface along the world axes, m (exact, unlike the AABB).
    pub fn extent(&self, id: ObjectId) -> Result<[f64; 3]> {
        let mut e = [0.0; 3];
        for (k, v) in e.iter_mut().enumerate() {
            let axis = Vector3::ith(k, 1.0);
            *v = self.support(id, axis)? + self.support(id, -axis)?;
        }
        Ok(e)
    }

    /// Closest-hit fraction of each ray `from[i] → to[i]` against every body, `None` on a miss.
    pub fn ray_cast(&self, from: &[[f64; 3]], to: &[[f64; 3]]) -> Result<Vec<Option<f64>>> {
        let r = self
            .native
            .ray_cast(from.as_flattened(), to.as_flattened())
            .map_err(Error::bullet)?;
        Ok(r.into_iter().map(|f| (f >= 0.0).then_some(f)).collect())
    }

    /// Removes every object, recording `reason`.
    pub fn clear(&mut self, reason: RemovalReason) -> Result<()> {
        let ids: Vec<ObjectId> = self.objects().map(|(id, _)| id).collect();
        for id in ids {
            self.remove(id, reason)?;
        }
        Ok(())
    }

    /// Removes an object, recording `reason`.
    pub fn remove(&mut self, id: ObjectId, reason: RemovalReason) -> Result<()> {
        let o = self.object(id)?.clone();
        self.native
            .pin_mut()
            .remove_body(o.native)
            .map_err(Error::bullet)?;
        self.objects[id.0] = None;
        self.removed.push(Removal {
            id,
            name: o.model.name.clone(),
            tick: self.tick,
            reason,
        });
        tracing::debug!(id = id.0, name = %o.model.name, %reason, tick = self.tick, "object removed");
        Ok(())
    }

    /// Steps `n` fixed ticks. A non-finite or exploding body is an error naming the tick.
    pub fn step(&mut self, n: u64) -> Result<()> {
        let mut left = n;
        while left > 0 {
            let chunk = left.min(u32::MAX as u64) as u32;
            let r = self
                .native
                .pin_mut()
                .step(chunk, self.cfg.max_speed_m_s)
                .map_err(Error::bullet)?;
            if r.diverged {
                self.tick += u64::from(r.steps);
                let native = r.body;
                if r.robot {
                    tracing::warn!(tick = self.tick, "robot joint state diverged");
                    return Err(Error::SimDiverged {
                        tick: self.tick,
                        body: usize::MAX,
                        what: "robot joint state is not finite".into(),
                    });
                }
                let body = self
                    .objects
                    .iter()
                    .position(|o| o.as_ref().is_some_and(|o| o.native == native))
                    .unwrap_or(usize::MAX);
                let s = self.native.body_state(native).map_err(Error::bullet)?;
                let what = format!(
                    "position {:?}, velocity {:?}, angular velocity {:?}",
                    s.pose.position, s.linear_velocity, s.angular_velocity
                );
                tracing::warn!(tick = self.tick, body, %what, "simulation diverged");
                return Err(Error::SimDiverged {
                    tick: self.tick,
                    body,
                    what,
                });
            }
            self.tick += chunk as u64;
            left -= chunk as u64;
        }
        Ok(())
    }

    /// Removes every object whose centre of mass is below `fall_z_m`; returns their ids.
    pub fn remove_fallen(&mut self) -> Result<Vec<ObjectId>> {
        // Only the fallen are collected (the plant checks every 20 ticks: nothing allocates
        // while everything stays on the table).
        let mut fallen = Vec::new();
        for (id, _) in self.objects() {
            if self.centre_of_mass(id)?.z < self.cfg.fall_z_m {
                fallen.push(id);
            }
        }
        for &id in &fallen {
            self.remove(id, RemovalReason::FellOffTheTable)?;
        }
        Ok(fallen)
    }

    /// Largest linear (m/s) and angular (rad/s) speed of any awake body.
    pub fn max_speeds(&self) -> (f64, f64) {
        let s = self.native.max_speeds();
        (s[0], s[1])
    }

    /// Steps until every body is slower than the settle thresholds for `still_ticks` ticks
    /// in a row, or the tick cap is reached (then `settled` is false). Removes fallen bodies.
    pub fn settle(&mut self) -> Result<Settle> {
        let st = self.cfg.settle;
        let mut still = 0;
        let mut ticks = 0;
        while ticks < st.max_ticks {
            self.step(1)?;
            ticks += 1;
            let (v, w) = self.max_speeds();
            still = if v < st.linear_m_s && w < st.angular_rad_s {
                still + 1
            } else {
                0
            };
            if ticks % 100 == 0 {
                self.remove_fallen()?;
            }
            if still >= st.still_ticks {
                self.remove_fallen()?;
                return Ok(Settle {
                    ticks,
                    settled: true,
                });
            }
        }
        self.remove_fallen()?;
        // Name the body that kept moving (the fastest), so that the warning can be traced.
        let fastest = self
            .objects()
            .filter_map(|(id, o)| {
                let (v, w) = self.velocity(id).ok()?;
                let p = self.centre_of_mass(id).ok()?;
                Some((
                    v.norm().max(w.norm() * 0.05),
                    o.model.name.clone(),
                    v.norm(),
                    w.norm(),
                    p,
                ))
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        match fastest {
            Some((_, name, v, w, p)) => tracing::warn!(
                ticks,
                object = %name,
                speed_m_s = v,
                spin_rad_s = w,
                x = p.x,
                y = p.y,
                z = p.z,
                "scene did not settle within the tick cap"
            ),
            None => tracing::warn!(ticks, "scene did not settle within the tick cap"),
        }
        Ok(Settle {
            ticks,
            settled: false,
        })
    }

    /// Captures the full state.
    pub fn snapshot(&self) -> Result<Snapshot> {
        let mut objects = Vec::with_capacity(self.objects.len());
        for o in &self.objects {
            objects.push(match o {
                Some(o) => Some((
                    o.clone(),
                    self.native.body_state(o.native).map_err(Error::bullet)?,
                )),
                None => None,
            });
        }
        let robot = match &self.robot {
            Some(r) => {
                let (q, qd) = self.robot_joints()?;
                Some(RobotState {
                    body: r.body.clone(),
                    q,
                    qd,
                    command: r.command.clone(),
                })
            }
            None => None,
        };
        Ok(Snapshot {
            tick: self.tick,
            objects,
            removed: self.removed.clone(),
            robot,
        })
    }

    /// Restores a snapshot by rebuilding the native world with the same bodies in the same
    /// order and states (contact caches start empty, so restoring the same snapshot twice
    /// gives bitwise the same future).
    pub fn restore(&mut self, snap: &Snapshot) -> Result<()> {
        self.native = self.fresh_native()?;
        self.objects.clear();
        self.robot = None;
        if let Some(r) = &snap.robot {
            self.add_robot(r.body.clone(), &r.q)?;
            self.native
                .pin_mut()
                .set_robot_joint_state(&r.q, &r.qd)
                .map_err(Error::bullet)?;
            self.set_robot_motors(&r.command)?;
        }
        for entry in &snap.objects {
            match entry {
                None => self.objects.push(None),
                Some((o, state)) => {
                    let native = self.add_native(&o.model, &Isometry3::identity())?;
                    self.native
                        .pin_mut()
                        .set_body_state(native, state)
                        .map_err(Error::bullet)?;
                    self.objects.push(Some(Object {
                        native,
                        ..o.clone()
                    }));
                }
            }
        }
        self.tick = snap.tick;
        self.removed = snap.removed.clone();
        Ok(())
    }

    /// FNV-1a hash of the raw bits of every live object's pose (id order), with the tick.
    pub fn state_hash(&self) -> Result<u64> {
        let mut bytes = Vec::with_capacity(self.objects.len() * 64 + 8);
        bytes.extend_from_slice(&self.tick.to_le_bytes());
        for (id, o) in self.objects() {
            let s = self.native.body_state(o.native).map_err(Error::bullet)?;
            bytes.extend_from_slice(&(id.0 as u64).to_le_bytes());
            for v in s.pose.position.iter().chain(s.pose.rotation.iter()) {
                bytes.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
        if self.robot.is_some() {
            let (q, qd) = self.robot_joints()?;
            for v in q.iter().chain(&qd) {
                bytes.extend_from_slice(&v.to_bits().to_le_bytes());
            }
        }
        Ok(crate::rng::fnv1a(&bytes))
    }

    /// Raw dynamic state of an object's body (for bitwise comparisons).
    pub fn body_state(&self, id: ObjectId) -> Result<BodyState> {
        let o = self.object(id)?;
        Ok(BodyState {
            raw: self.native.body_state(o.native).map_err(Error::bullet)?,
        })
    }
}

impl BodyState {
    /// Raw bits of position, quaternion, linear and angular velocity.
    pub fn bits(&self) -> Vec<u64> {
        let r = &self.raw;
        r.pose
            .position
            .iter()
            .chain(&r.pose.rotation)
            .chain(&r.linear_velocity)
            .chain(&r.angular_velocity)
            .map(|v| v.to_bits())
            .collect()
    }
}
