//! The command guard: every joint-position command passes through it. It keeps the output
//! within position, speed and acceleration limits (a projection that can always stop before
//! a position limit), rejects NaN, and latches a fault — the arm then decelerates to a stop
//! within its acceleration limits and the fault is reported.

use serde::Serialize;

/// Why the guard stopped the arm.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GuardFault {
    /// Tick of the offending command.
    pub tick: u64,
    /// Arm joint index.
    pub joint: usize,
    /// What was wrong.
    pub what: String,
    /// The arm was held back (a following error), not commanded wrong.
    pub blocked: bool,
}

/// Limits per joint.
#[derive(Clone, Debug, PartialEq)]
pub struct JointLimits {
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    /// rad/s.
    pub speed: Vec<f64>,
    /// rad/s².
    pub accel: Vec<f64>,
}

/// The guard's state: the last output position and velocity.
#[derive(Clone, Debug)]
pub struct Guard {
    limits: JointLimits,
    dt: f64,
    q: Vec<f64>,
    v: Vec<f64>,
    /// The previous raw command (its rate is what the speed check looks at).
    prev_raw: Vec<f64>,
    /// Commands may overshoot a limit by this much (trajectory rounding) before it is a fault.
    tolerance: f64,
    fault: Option<GuardFault>,
}

impl Guard {
    /// A guard starting at rest at `q0`.
    pub fn new(limits: JointLimits, dt: f64, q0: &[f64]) -> Self {
        let n = q0.len();
        Self {
            limits,
            dt,
            q: q0.to_vec(),
            v: vec![0.0; n],
            prev_raw: q0.to_vec(),
            tolerance: 0.02,
            fault: None,
        }
    }

    /// The latched fault, if any.
    pub fn fault(&self) -> Option<&GuardFault> {
        self.fault.as_ref()
    }

    /// Clears a fault (after the arm has stopped and the caller has re-planned).
    pub fn reset(&mut self, q: &[f64]) {
        self.q.copy_from_slice(q);
        self.prev_raw.copy_from_slice(q);
        self.v.iter_mut().for_each(|v| *v = 0.0);
        self.fault = None;
    }

    /// Stops the arm where it is, `measured`: the output holds that position from now on (no
    /// spring toward a target it could not reach) and a fault is latched. For an arm held
    /// back by an obstacle, whose following error passed `limit` on `joint`.
    pub fn stop_blocked(
        &mut self,
        tick: u64,
        joint: usize,
        error: f64,
        limit: f64,
        measured: &[f64],
    ) -> GuardFault {
        self.q.copy_from_slice(measured);
        self.prev_raw.copy_from_slice(measured);
        self.v.iter_mut().for_each(|v| *v = 0.0);
        let f = GuardFault {
            tick,
            joint,
            what: format!(
                "following error {error:.3} rad over the limit {limit:.3}: the arm is held back"
            ),
            blocked: true,
        };
        tracing::debug!(tick, joint, what = %f.what, "blocked stop");
        self.fault = Some(f.clone());
        f
    }

    /// Last output velocity, rad/s.
    pub fn velocity(&self) -> &[f64] {
        &self.v
    }

    /// Filters one command into `out` (no allocation). Returns a new fault when this command
    /// caused one.
    pub fn filter(&mut self, tick: u64, raw: &[f64], out: &mut [f64]) -> Option<GuardFault> {
        let mut new_fault = None;
        if self.fault.is_none() {
            for (j, &r) in raw.iter().enumerate() {
                let what = if !r.is_finite() {
                    Some(format!("command {r} is not finite"))
                } else if r < self.limits.lower[j] - self.tolerance
                    || r > self.limits.upper[j] + self.tolerance
                {
                    Some(format!(
                        "command {r:.4} outside [{:.4}, {:.4}]",
                        self.limits.lower[j], self.limits.upper[j]
                    ))
                } else {
                    let want = (r - self.prev_raw[j]) / self.dt;
                    let vmax = self.limits.speed[j];
                    (want.abs() > vmax * 1.5 + 1e-9)
                        .then(|| format!("command speed {want:.3} rad/s over the limit {vmax:.3}"))
                };
                if let Some(what) = what {
                    let f = GuardFault {
                        tick,
                        joint: j,
                        what,
                        blocked: false,
                    };
                    tracing::warn!(tick, joint = j, what = %f.what, "guard stop");
                    self.fault = Some(f.clone());
                    new_fault = Some(f);
                    break;
                }
            }
        }
        for (p, r) in self.prev_raw.iter_mut().zip(raw) {
            if r.is_finite() {
                *p = *r;
            }
        }
        let stopping = self.fault.is_some();
        for j in 0..out.len() {
            let (lo, hi) = (self.limits.lower[j], self.limits.upper[j]);
            let (vmax, amax) = (self.limits.speed[j], self.limits.accel[j]);
            let desired = if stopping {
                0.0
            } else {
                (raw[j].clamp(lo, hi) - self.q[j]) / self.dt
            };
            let dv = amax * self.dt;
            let mut v = desired
                .clamp(self.v[j] - dv, self.v[j] + dv)
                .clamp(-vmax, vmax);
            // Never faster than what can still stop before the limit ahead, braking at amax in
            // steps of dt (room ≥ v·dt·(n+1)/2 with n = v/(amax·dt) steps).
            let room = if v > 0.0 {
                hi - self.q[j]
            } else {
                self.q[j] - lo
            };
            let adt = amax * self.dt;
            let v_stop = adt * (-0.5 + (0.25 + 2.0 * room.max(0.0) / (adt * self.dt)).sqrt());
            if v.abs() > v_stop {
                v = v.signum() * v_stop.max((self.v[j].abs() - dv).max(0.0)).min(v.abs());
            }
            let q = (self.q[j] + v * self.dt).clamp(lo, hi);
            self.v[j] = (q - self.q[j]) / self.dt;
            self.q[j] = q;
            out[j] = q;
        }
        new_fault
    }
}
