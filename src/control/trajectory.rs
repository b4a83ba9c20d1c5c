//! Joint trajectories sampled once per tick: synchronised joint moves (quintic, trapezoid or
//! smooth timing, `control.profile`; lines by `control.line_profile`) and straight
//! Cartesian lines of the tool (IK every 10 ticks, joints interpolated between).

use nalgebra::Isometry3;

use crate::error::{Error, Result};
use crate::robot::{IkOptions, Kinematics};

/// Joint positions for consecutive ticks, flat (`dof` values per tick).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Trajectory {
    pub dof: usize,
    pub samples: Vec<f64>,
}

/// How a move is timed along its path.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Profile {
    /// s(τ) = 10τ³ − 15τ⁴ + 6τ⁵: zero speed and acceleration at both ends; peak speed
    /// 1.875/T, peak acceleration 5.774/T² per unit distance. The lines' default.
    #[default]
    Quintic,
    /// Constant acceleration over the first and last [`BLEND`] of the move, constant speed
    /// between: peak speed 1.25/T, acceleration 6.25/T² per unit distance — a speed-limited move
    /// takes two thirds of the quintic's time, but its sudden accelerations throw tall objects
    /// out of the grasp (docs/decisions.md "Primitive timing").
    Trapezoid,
    /// Constant speed between two ramps of [`SMOOTH_BLEND`] each whose speed follows a half
    /// cosine (acceleration rising from zero, continuous throughout): peak speed 1.5/T,
    /// acceleration 7.07/T² per unit distance — a speed-limited move takes four fifths of the
    /// quintic's time without the trapezoid's sudden onset of acceleration. The joint moves'
    /// default (docs/decisions.md "Primitive timing").
    Smooth,
    /// The smooth profile's half-cosine ramps over [`BRISK_BLEND`] at each end instead: peak
    /// speed 1.25/T (a speed-limited move takes the trapezoid's time), acceleration 9.82/T²
    /// per unit distance, continuous throughout (`control.free_profile`, docs/decisions.md
    /// "Free moves").
    Brisk,
}

/// The trapezoid's acceleration (and deceleration) fraction of the move.
pub const BLEND: f64 = 0.2;
/// The smooth profile's ramp fraction at each end of the move.
pub const SMOOTH_BLEND: f64 = 1.0 / 3.0;
/// The brisk profile's ramp fraction at each end of the move.
pub const BRISK_BLEND: f64 = 0.2;

/// Progress at `t` of a move whose speed rises over the first `b` of it along a half cosine,
/// stays constant, and falls the same way over the last `b`.
fn half_cosine_ramps(t: f64, b: f64) -> f64 {
    let v = 1.0 / (1.0 - b);
    // Distance covered by a ramp after time u ≤ b.
    let ramp = |u: f64| {
        v * (u / 2.0 - b / (2.0 * std::f64::consts::PI) * (std::f64::consts::PI * u / b).sin())
    };
    if t < b {
        ramp(t)
    } else if t <= 1.0 - b {
        v * (t - b / 2.0)
    } else {
        1.0 - ramp(1.0 - t)
    }
}

/// Peak speed and peak acceleration per unit distance (× 1/T, × 1/T²) of
/// [`half_cosine_ramps`] over `b` at each end.
fn half_cosine_peaks(b: f64) -> (f64, f64) {
    (
        1.0 / (1.0 - b),
        std::f64::consts::PI / (2.0 * b * (1.0 - b)),
    )
}

impl Profile {
    /// Progress s ∈ [0, 1] at normalised time τ ∈ [0, 1].
    pub fn s(self, tau: f64) -> f64 {
        let t = tau.clamp(0.0, 1.0);
        match self {
            Profile::Quintic => t * t * t * (10.0 + t * (-15.0 + 6.0 * t)),
            Profile::Trapezoid => {
                let k = 2.0 * BLEND * (1.0 - BLEND);
                if t < BLEND {
                    t * t / k
                } else if t <= 1.0 - BLEND {
                    (t - BLEND / 2.0) / (1.0 - BLEND)
                } else {
                    1.0 - (1.0 - t) * (1.0 - t) / k
                }
            }
            Profile::Smooth => half_cosine_ramps(t, SMOOTH_BLEND),
            Profile::Brisk => half_cosine_ramps(t, BRISK_BLEND),
        }
    }

    /// Duration (s) that keeps a move of `distance` within `speed` and `accel`.
    pub fn time(self, distance: f64, speed: f64, accel: f64) -> f64 {
        let d = distance.abs();
        let (v, a) = match self {
            Profile::Quintic => (1.875, 5.774),
            Profile::Trapezoid => (1.0 / (1.0 - BLEND), 1.0 / (BLEND * (1.0 - BLEND))),
            Profile::Smooth => half_cosine_peaks(SMOOTH_BLEND),
            Profile::Brisk => half_cosine_peaks(BRISK_BLEND),
        };
        (v * d / speed).max((a * d / accel).sqrt())
    }
}

impl Trajectory {
    /// Number of ticks.
    pub fn len(&self) -> usize {
        self.samples.len().checked_div(self.dof).unwrap_or(0)
    }
    /// Whether there are no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
    /// The joint values of tick `i`.
    pub fn sample(&self, i: usize) -> &[f64] {
        &self.samples[i * self.dof..(i + 1) * self.dof]
    }
    /// The last sample.
    pub fn last(&self) -> Option<&[f64]> {
        (!self.is_empty()).then(|| self.sample(self.len() - 1))
    }

    /// A synchronised joint move from `from` to `to` within per-joint speed and acceleration
    /// limits scaled by `scale` ∈ (0, 1], timed by `profile` (every joint on the same s(τ), so
    /// each stays within its own limits).
    pub fn joint_move(
        from: &[f64],
        to: &[f64],
        limits: (&[f64], &[f64]),
        scale: f64,
        profile: Profile,
        dt: f64,
    ) -> Self {
        let (speed, accel) = limits;
        let dof = from.len();
        let t = (0..dof)
            .map(|j| profile.time(to[j] - from[j], speed[j] * scale, accel[j] * scale))
            .fold(0.0, f64::max);
        let ticks = ((t / dt).ceil() as usize).max(1);
        let mut samples = Vec::with_capacity(ticks * dof);
        for i in 1..=ticks {
            let s = profile.s(i as f64 / ticks as f64);
            samples.extend((0..dof).map(|j| from[j] + (to[j] - from[j]) * s));
        }
        Self { dof, samples }
    }

    /// Holds `q` for `ticks`.
    pub fn hold(q: &[f64], ticks: usize) -> Self {
        let mut samples = Vec::with_capacity(ticks * q.len());
        for _ in 0..ticks {
            samples.extend_from_slice(q);
        }
        Self {
            dof: q.len(),
            samples,
        }
    }

    /// A straight line of the tool from `kin.fk(from)` to `to` (rotation slerped) at up to
    /// `speed` m/s and `accel` m/s², solving IK every 10 ticks from the previous solution. Where
    /// the joints cannot follow that speed (a line passing near the base axis turns joint 0 fast)
    /// the line is slowed down, by up to [`MAX_LINE_SLOWDOWN`]; beyond that the IK branch jumped
    /// (a singularity) and the line is an error.
    #[allow(clippy::too_many_arguments)]
    pub fn line(
        kin: &Kinematics,
        from: &[f64],
        to: &Isometry3<f64>,
        speed: f64,
        accel: f64,
        joint_speed: &[f64],
        profile: Profile,
        dt: f64,
    ) -> Result<Self> {
        let start = kin.fk(from);
        let dist = (to.translation.vector - start.translation.vector).norm();
        let angle = start.rotation.angle_to(&to.rotation);
        let t = profile
            .time(dist, speed, accel)
            .max(profile.time(angle, 1.0, 4.0))
            .max(dt);
        let line = LinePlan {
            start,
            to: *to,
            profile,
        };
        let (knots, excess, j) = line_knots(kin, from, &line, t, joint_speed, dt)?;
        let knots = if excess > 1.0 {
            if excess > MAX_LINE_SLOWDOWN {
                return Err(Error::invalid(
                    "Cartesian line",
                    format!(
                        "joint {j} would need {excess:.1}× its speed limit (an IK branch jump near \
                         a singularity?)"
                    ),
                ));
            }
            let (k, e, j) = line_knots(kin, from, &line, t * excess * 1.05, joint_speed, dt)?;
            if e > 1.0 {
                return Err(Error::invalid(
                    "Cartesian line",
                    format!("joint {j} exceeds its speed limit even slowed down"),
                ));
            }
            k
        } else {
            knots
        };
        // Cubic Hermite (Catmull–Rom) between knots: continuous joint velocity, so the guard's
        // acceleration limit does not make the arm lag behind the line.
        let dof = from.len();
        let n = knots.len();
        let ticks = knots[n - 1].0;
        let tangent = |k: usize, j: usize| -> f64 {
            if k == 0 || k + 1 == n {
                0.0
            } else {
                let (ta, a) = &knots[k - 1];
                let (tb, b) = &knots[k + 1];
                (b[j] - a[j]) / (*tb - *ta) as f64
            }
        };
        let mut samples = Vec::with_capacity(ticks * dof);
        for k in 0..n - 1 {
            let ((i0, a), (i1, b)) = (&knots[k], &knots[k + 1]);
            let h = (i1 - i0) as f64;
            for tick in (i0 + 1)..=*i1 {
                let u = (tick - i0) as f64 / h;
                let (u2, u3) = (u * u, u * u * u);
                let (h00, h10, h01, h11) = (
                    2.0 * u3 - 3.0 * u2 + 1.0,
                    u3 - 2.0 * u2 + u,
                    -2.0 * u3 + 3.0 * u2,
                    u3 - u2,
                );
                samples.extend((0..dof).map(|j| {
                    h00 * a[j] + h10 * h * tangent(k, j) + h01 * b[j] + h11 * h * tangent(k + 1, j)
                }));
            }
        }
        Ok(Self { dof, samples })
    }
}

/// How much slower than planned a Cartesian line may run before it counts as infeasible.
pub const MAX_LINE_SLOWDOWN: f64 = 8.0;

/// (tick, joint values) knots of a line.
type Knots = Vec<(usize, Vec<f64>)>;

/// A line's ends and timing.
struct LinePlan {
    start: Isometry3<f64>,
    to: Isometry3<f64>,
    profile: Profile,
}

/// IK knots every 10 ticks along a line of duration `t`, the largest ratio of a joint's speed
/// between knots to its limit, and that joint.
fn line_knots(
    kin: &Kinematics,
    from: &[f64],
    line: &LinePlan,
    t: f64,
    joint_speed: &[f64],
    dt: f64,
) -> Result<(Knots, f64, usize)> {
    let ticks = ((t / dt).ceil() as usize).max(1);
    let every = 10usize;
    let mut knots: Knots = vec![(0, from.to_vec())];
    // No restarts and no posture pull: each knot stays next to the previous one.
    let opts = IkOptions {
        restarts: 0,
        posture_gain: 0.0,
        ..kin.ik
    };
    let mut q = from.to_vec();
    let (mut excess, mut worst) = (0.0f64, 0);
    let mut i = every.min(ticks);
    loop {
        let s = line.profile.s(i as f64 / ticks as f64);
        let pose = line.start.lerp_slerp(&line.to, s);
        q = kin.ik_from(&pose, &q, &opts).map_err(|e| {
            Error::invalid(
                "Cartesian line",
                format!("at {:.0} % of the way: {e}", s * 100.0),
            )
        })?;
        let (i0, prev) = knots.last().expect("knot");
        let span = (i - i0) as f64 * dt;
        for j in 0..q.len() {
            let r = (q[j] - prev[j]).abs() / span / joint_speed[j];
            if r > excess {
                (excess, worst) = (r, j);
            }
        }
        knots.push((i, q.clone()));
        if i == ticks {
            break;
        }
        i = (i + every).min(ticks);
    }
    Ok((knots, excess, worst))
}
