//! Forward kinematics, the geometric Jacobian and damped-least-squares IK (joint limits,
//! null-space posture term, seeded restarts) over a [`RobotModel`]'s arm chain.

use nalgebra::{
    DMatrix, DVector, Isometry3, Matrix6xX, Translation3, UnitQuaternion, Vector3, Vector6,
};
use rand::Rng;
use std::sync::Arc;

use super::model::{JointKind, LinkShape, RobotModel};
use crate::error::{Error, Result};
use crate::rng::Seeds;

/// Spacing of the IK solves of [`Kinematics::line_reachable`], m.
pub const COARSE_LINE_SPACING_M: f64 = 0.025;
/// The largest joint step between two solves of [`Kinematics::line_reachable`], rad.
pub const COARSE_LINE_MAX_STEP: f64 = 0.5;

/// IK tolerances and effort; the config's `[robot.ik]`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IkOptions {
    /// Position tolerance, m. Default 5e-4.
    pub position_tol: f64,
    /// Orientation tolerance, rad. Default 5e-3.
    pub orientation_tol: f64,
    /// Iterations per start. Default 200.
    pub iterations: usize,
    /// Random restarts after the fixed start. Default 6.
    pub restarts: usize,
    /// Damping λ of the least-squares step. Default 0.05.
    pub damping: f64,
    /// Gain of the null-space pull toward the rest posture. Default 0.1.
    pub posture_gain: f64,
}

impl IkOptions {
    /// Checks the `[robot.ik]` section.
    pub fn validate(&self, o: &str) -> Result<()> {
        crate::config::all_positive(
            o,
            "robot.ik",
            &[
                ("position_tol", self.position_tol),
                ("orientation_tol", self.orientation_tol),
                ("damping", self.damping),
            ],
        )?;
        if self.iterations == 0
            || self.iterations > 100_000
            || self.restarts > 1000
            || !crate::config::nonneg(self.posture_gain)
        {
            return Err(crate::config::bad(
                o,
                "robot.ik.iterations",
                "need 1..=100000 iterations, <= 1000 restarts, posture_gain >= 0",
            ));
        }
        Ok(())
    }
}

impl Default for IkOptions {
    fn default() -> Self {
        Self {
            position_tol: 5e-4,
            orientation_tol: 5e-3,
            iterations: 200,
            restarts: 6,
            damping: 0.05,
            posture_gain: 0.1,
        }
    }
}

/// One arm joint in the world: axis, position, kind.
type JointAxis = (Vector3<f64>, Vector3<f64>, JointKind);

/// Kinematics of a robot mounted at `base`.
#[derive(Clone, Debug)]
pub struct Kinematics {
    pub model: Arc<RobotModel>,
    /// Root link frame in the world.
    pub base: Isometry3<f64>,
    /// The fixed IK start and null-space rest posture.
    pub rest: Vec<f64>,
    /// IK tolerances and effort of planned moves (`robot.ik`); the line checks derive theirs.
    pub ik: IkOptions,
    /// Fixed boxes the arm's links must stay out of (the pedestal): world-frame (min, max).
    obstacles: Vec<([f64; 3], [f64; 3])>,
    /// Per link: whether it is mounted on an obstacle (touches one at the rest posture, as the
    /// first links touch the pedestal they stand on) and so left out of the check.
    mounted: Vec<bool>,
}

/// The extent of a link shape posed at `t` along world axis `i`: (min, max).
fn shape_extent(shape: &LinkShape, t: &Isometry3<f64>, i: usize) -> (f64, f64) {
    let m = t.rotation.to_rotation_matrix();
    let m = m.matrix();
    let c = t.translation.vector[i];
    let half = match shape {
        LinkShape::Box { half } => {
            m[(i, 0)].abs() * half[0] + m[(i, 1)].abs() * half[1] + m[(i, 2)].abs() * half[2]
        }
        LinkShape::Sphere { radius } => *radius,
        LinkShape::Cylinder {
            radius,
            half_length,
        } => {
            let a = m[(i, 2)].abs();
            a * half_length + radius * (1.0 - a * a).max(0.0).sqrt()
        }
        LinkShape::Capsule {
            radius,
            half_length,
        } => m[(i, 2)].abs() * half_length + radius,
        LinkShape::Hull { points } => {
            return points
                .iter()
                .map(|p| (t * nalgebra::Point3::from(*p))[i])
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                })
        }
    };
    (c - half, c + half)
}

/// Whether a link shape posed at `t` comes within `margin` of the box (`lo`, `hi`): exact for
/// spheres, for cylinders and capsules by the distance of their axis (sampled every 5 mm) to the
/// box against the radius (a cylinder's rim corners count as a capsule's caps), by the shape's
/// bounding box otherwise.
fn shape_near_box(
    shape: &LinkShape,
    t: &Isometry3<f64>,
    (lo, hi): (&[f64; 3], &[f64; 3]),
    margin: f64,
) -> bool {
    let dist = |p: &Vector3<f64>| {
        (0..3)
            .map(|i| (lo[i] - p[i]).max(p[i] - hi[i]).max(0.0).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    match shape {
        LinkShape::Sphere { radius } => dist(&t.translation.vector) < radius + margin,
        LinkShape::Cylinder {
            radius,
            half_length,
        }
        | LinkShape::Capsule {
            radius,
            half_length,
        } => {
            let axis = t.rotation * Vector3::z();
            let n = ((2.0 * half_length / 0.005).ceil() as usize).max(1);
            (0..=n).any(|k| {
                let along = -half_length + 2.0 * half_length * k as f64 / n as f64;
                dist(&(t.translation.vector + axis * along)) < radius + margin
            })
        }
        _ => (0..3).all(|i| {
            let (a, b) = shape_extent(shape, t, i);
            b > lo[i] - margin && a < hi[i] + margin
        }),
    }
}

fn motion(kind: JointKind, axis: &nalgebra::Unit<Vector3<f64>>, q: f64) -> Isometry3<f64> {
    match kind {
        JointKind::Revolute => Isometry3::from_parts(
            Translation3::identity(),
            UnitQuaternion::from_axis_angle(axis, q),
        ),
        JointKind::Prismatic => Isometry3::from_parts(
            Translation3::from(axis.into_inner() * q),
            UnitQuaternion::identity(),
        ),
        JointKind::Fixed => Isometry3::identity(),
    }
}

/// Orientation error as a rotation vector taking `from` to `to`, world frame.
fn rot_error(to: &UnitQuaternion<f64>, from: &UnitQuaternion<f64>) -> Vector3<f64> {
    (to * from.inverse()).scaled_axis()
}

impl Kinematics {
    /// Kinematics with the given rest posture (one value per arm joint).
    pub fn new(model: Arc<RobotModel>, base: Isometry3<f64>, rest: Vec<f64>) -> Result<Self> {
        if rest.len() != model.dof() {
            return Err(Error::invalid(
                "rest posture",
                format!("{} values for {} joints", rest.len(), model.dof()),
            ));
        }
        let links = model.links.len();
        Ok(Self {
            model,
            base,
            rest,
            ik: IkOptions::default(),
            obstacles: Vec::new(),
            mounted: vec![false; links],
        })
    }

    /// Sets the fixed boxes (world (min, max), m) the arm's links are checked against; links
    /// touching one at the rest posture stand on it and are left out.
    pub fn set_obstacles(&mut self, boxes: &[([f64; 3], [f64; 3])]) {
        self.obstacles = boxes.to_vec();
        // Measured with no link left out yet.
        self.mounted = vec![false; self.model.links.len()];
        let frames = self.link_frames(&self.rest, &self.open_fingers());
        self.mounted = (0..self.model.links.len())
            .map(|li| self.link_in_obstacles(&frames, li, 0.01))
            .collect();
    }

    /// Whether link `li`'s collision geometry, the links posed at `frames`, comes within
    /// `margin` of an obstacle (the root and mounted links never do).
    fn link_in_obstacles(&self, frames: &[Isometry3<f64>], li: usize, margin: f64) -> bool {
        li != self.model.root
            && !self.mounted[li]
            && self.obstacles.iter().any(|(lo, hi)| {
                self.model.links[li]
                    .shapes
                    .iter()
                    .any(|(at, shape)| shape_near_box(shape, &(frames[li] * at), (lo, hi), margin))
            })
    }

    /// Whether the arm at `q` (fingers open) keeps every link that does not stand on an
    /// obstacle (the pedestal) out of it (cylinders and capsules tested as capsules, boxes and
    /// hulls by their bounding boxes, so such a link near an edge may be refused that would
    /// pass by it).
    pub fn clear_of_obstacles(&self, q: &[f64]) -> bool {
        if self.obstacles.is_empty() {
            return true;
        }
        let frames = self.link_frames(q, &self.open_fingers());
        !(0..self.model.links.len()).any(|li| self.link_in_obstacles(&frames, li, 0.0))
    }

    /// The finger joint values of the open hand.
    pub fn open_fingers(&self) -> Vec<f64> {
        self.model
            .fingers
            .iter()
            .map(|&f| self.model.joints[f].upper)
            .collect()
    }

    /// World frame of every link for arm joint values `q` and finger values `fingers`.
    pub fn link_frames(&self, q: &[f64], fingers: &[f64]) -> Vec<Isometry3<f64>> {
        let m = &self.model;
        let mut frames = vec![Isometry3::identity(); m.links.len()];
        frames[m.root] = self.base;
        for (ji, j) in m.joints.iter().enumerate() {
            let v = if let Some(k) = m.arm.iter().position(|&a| a == ji) {
                q[k]
            } else if let Some(k) = m.fingers.iter().position(|&f| f == ji) {
                fingers.get(k).copied().unwrap_or(0.0)
            } else {
                0.0
            };
            frames[j.child] = frames[j.parent] * j.origin * motion(j.kind, &j.axis, v);
        }
        frames
    }

    /// Tool (grasp) frame in the world.
    pub fn fk(&self, q: &[f64]) -> Isometry3<f64> {
        self.chain(q).0
    }

    /// Tool frame and, per arm joint, its world axis and position.
    fn chain(&self, q: &[f64]) -> (Isometry3<f64>, Vec<JointAxis>) {
        let m = &self.model;
        let mut path = Vec::new();
        let mut at = m.tool_link;
        while let Some(j) = m.joints.iter().position(|j| j.child == at) {
            path.push(j);
            at = m.joints[j].parent;
        }
        path.reverse();
        let mut t = self.base;
        let mut axes = Vec::with_capacity(q.len());
        let mut k = 0;
        for &ji in &path {
            let j = &m.joints[ji];
            t *= j.origin;
            if j.kind != JointKind::Fixed {
                axes.push((
                    t.rotation * j.axis.into_inner(),
                    t.translation.vector,
                    j.kind,
                ));
                t *= motion(j.kind, &j.axis, q[k]);
                k += 1;
            }
        }
        (t, axes)
    }

    /// Geometric Jacobian [linear; angular] of the tool frame, world frame, 6 × dof.
    pub fn jacobian(&self, q: &[f64]) -> Matrix6xX<f64> {
        let (tool, axes) = self.chain(q);
        let p = tool.translation.vector;
        let mut jac = Matrix6xX::zeros(q.len());
        for (i, (z, o, kind)) in axes.iter().enumerate() {
            let col = match kind {
                JointKind::Revolute => {
                    let v = z.cross(&(p - o));
                    Vector6::new(v.x, v.y, v.z, z.x, z.y, z.z)
                }
                _ => Vector6::new(z.x, z.y, z.z, 0.0, 0.0, 0.0),
            };
            jac.set_column(i, &col);
        }
        jac
    }

    /// Whether joint values are within limits.
    pub fn within_limits(&self, q: &[f64]) -> bool {
        self.model
            .arm_limits()
            .iter()
            .zip(q)
            .all(|((lo, hi), v)| *v >= *lo - 1e-9 && *v <= *hi + 1e-9)
    }

    /// Whether the tool can follow a straight line from `fk(from)` to `to`: IK every
    /// [`COARSE_LINE_SPACING_M`] along it, each started from the last solution, with no joint
    /// moving more than [`COARSE_LINE_MAX_STEP`] between two of them (a larger step is an IK
    /// branch jump). Returns the joints at `to`. A coarse, cheap version of the controller's
    /// Cartesian line, for filtering candidate actions.
    pub fn line_reachable(&self, from: &[f64], to: &Isometry3<f64>) -> Option<Vec<f64>> {
        let start = self.fk(from);
        let dist = (to.translation.vector - start.translation.vector).norm();
        // `from` meets its pose within the IK tolerance: a whole number of spacings stays whole.
        let pieces = ((dist / COARSE_LINE_SPACING_M - 0.05).ceil() as usize).max(1);
        let opts = IkOptions {
            restarts: 0,
            posture_gain: 0.0,
            ..self.ik
        };
        let mut q = from.to_vec();
        for k in 1..=pieces {
            let pose = start.lerp_slerp(to, k as f64 / pieces as f64);
            let next = self.ik_from(&pose, &q, &opts).ok()?;
            if next
                .iter()
                .zip(&q)
                .any(|(a, b)| (a - b).abs() > COARSE_LINE_MAX_STEP)
            {
                return None;
            }
            q = next;
        }
        Some(q)
    }

    /// Solves for arm joints reaching `target` (tool frame, world). Starts from the rest
    /// posture, then from seeded random postures; an unreachable target is an error.
    pub fn ik(&self, target: &Isometry3<f64>, opts: &IkOptions) -> Result<Vec<f64>> {
        self.ik_from(target, &self.rest, opts)
    }

    /// As [`Kinematics::ik`], starting from `start` first (e.g. the current posture).
    pub fn ik_from(
        &self,
        target: &Isometry3<f64>,
        start: &[f64],
        opts: &IkOptions,
    ) -> Result<Vec<f64>> {
        if target
            .translation
            .vector
            .iter()
            .chain(target.rotation.coords.iter())
            .any(|v| !v.is_finite())
        {
            return Err(Error::invalid("IK target", "is not finite"));
        }
        let limits = self.model.arm_limits();
        let mut rng = Seeds::new(0).stream("ik_restarts");
        let mut best = f64::INFINITY;
        for attempt in 0..=opts.restarts {
            let q0: Vec<f64> = if attempt == 0 {
                start.to_vec()
            } else {
                limits
                    .iter()
                    .map(|(lo, hi)| rng.gen_range(lo * 0.8..hi * 0.8))
                    .collect()
            };
            match self.solve(target, q0, opts) {
                Ok(q) => return Ok(q),
                Err(e) => best = best.min(e),
            }
        }
        let t = target.translation.vector;
        Err(Error::Unreachable {
            x: t.x,
            y: t.y,
            z: t.z,
            error_m: best,
        })
    }

    fn solve(
        &self,
        target: &Isometry3<f64>,
        mut q: Vec<f64>,
        opts: &IkOptions,
    ) -> std::result::Result<Vec<f64>, f64> {
        let limits = self.model.arm_limits();
        let n = q.len();
        let mut err_p = f64::INFINITY;
        for _ in 0..opts.iterations {
            let tool = self.fk(&q);
            let dp = target.translation.vector - tool.translation.vector;
            let dr = rot_error(&target.rotation, &tool.rotation);
            err_p = dp.norm();
            if err_p < opts.position_tol && dr.norm() < opts.orientation_tol {
                return Ok(q);
            }
            let e = DVector::from_vec(vec![dp.x, dp.y, dp.z, dr.x, dr.y, dr.z]);
            let j = DMatrix::from_column_slice(6, n, self.jacobian(&q).as_slice());
            // Damping shrinks near the target so the last millimetres converge quickly.
            let lambda = opts.damping * (5.0 * e.norm()).min(1.0);
            let jjt = &j * j.transpose() + DMatrix::identity(6, 6) * (lambda * lambda + 1e-9);
            let Some(inv) = jjt.try_inverse() else {
                return Err(err_p);
            };
            let pinv = j.transpose() * inv;
            let posture = DVector::from_iterator(
                n,
                q.iter()
                    .zip(&self.rest)
                    .map(|(a, r)| opts.posture_gain * (r - a)),
            );
            let null = DMatrix::identity(n, n) - &pinv * &j;
            let mut dq = &pinv * e + null * posture;
            let max = dq.amax();
            if max > 0.3 {
                dq *= 0.3 / max;
            }
            for i in 0..n {
                q[i] = (q[i] + dq[i]).clamp(limits[i].0, limits[i].1);
            }
        }
        Err(err_p)
    }

    /// Lowest world z of every link's collision geometry except the root's, for arm joints `q`
    /// and finger values `fingers`: (link index, z).
    pub fn lowest_points(&self, q: &[f64], fingers: &[f64]) -> Vec<(usize, f64)> {
        let frames = self.link_frames(q, fingers);
        let mut out = Vec::new();
        for (li, link) in self.model.links.iter().enumerate() {
            if li == self.model.root || link.shapes.is_empty() {
                continue;
            }
            let mut low = f64::INFINITY;
            for (at, shape) in &link.shapes {
                low = low.min(shape_extent(shape, &(frames[li] * at), 2).0);
            }
            out.push((li, low));
        }
        out
    }

    /// World-frame bounding box (min, max) of every link's collision geometry except the
    /// root's, for arm joints `q` and finger values `fingers`: (link index, min, max).
    pub fn link_boxes(&self, q: &[f64], fingers: &[f64]) -> Vec<(usize, [f64; 3], [f64; 3])> {
        let frames = self.link_frames(q, fingers);
        let mut out = Vec::new();
        for (li, link) in self.model.links.iter().enumerate() {
            if li == self.model.root || link.shapes.is_empty() {
                continue;
            }
            let (mut lo, mut hi) = ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]);
            for (at, shape) in &link.shapes {
                for i in 0..3 {
                    let (a, b) = shape_extent(shape, &(frames[li] * at), i);
                    lo[i] = lo[i].min(a);
                    hi[i] = hi[i].max(b);
                }
            }
            out.push((li, lo, hi));
        }
        out
    }

    /// Whether the arm at `q` (fingers open) is clear of the table (z = 0) by `margin`.
    pub fn clear_of_table(&self, q: &[f64], margin: f64) -> bool {
        self.lowest_points(q, &self.open_fingers())
            .iter()
            .all(|(_, z)| *z >= margin)
    }
}
