//! The control loop and the primitives: the config's `[control]`.

use serde::{Deserialize, Serialize};

use crate::config::{all_positive, bad, nonneg};
use crate::error::Result;

/// The control loop and the push/grasp primitives (DESIGN.md "The control loop", "Conventions").
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControlConfig {
    /// Ticks from a decision request to its action. Default 250 (250 ms at 1 kHz).
    pub latency_ticks: u64,
    /// Tool speed on straight lines, m/s. Default 0.25.
    pub line_speed_m_s: f64,
    /// Tool speed on the lines in free space above the clutter (the descent onto a pre-grasp),
    /// m/s. Default 0.5.
    pub free_line_speed_m_s: f64,
    /// Tool acceleration on straight lines, m/s². Default 1.5.
    pub line_accel_m_s2: f64,
    /// Tool acceleration on the lines in free space (the descent onto a pre-grasp), m/s².
    /// Default 1.5 (3.0 with the brisk free moves saves ≈ 0.25 s a grasp; docs/decisions.md
    /// "Free moves").
    pub free_line_accel_m_s2: f64,
    /// Push length, m. Default 0.10.
    pub push_length_m: f64,
    /// Whether a push's stroke is shortened so that it ends `push_end_margin_m` inside the
    /// workspace (VPG's push clips its end point to the workspace; this keeps the direction
    /// and shortens the stroke, to nothing for a start at the edge pushing outward), so that
    /// a push does not carry what it meets out of the workspace. Default true (false: every
    /// stroke `push_length_m`, as before; docs/decisions.md "Pushes that end inside").
    pub push_keep_inside: bool,
    /// How far inside the workspace's edge a shortened stroke ends, m (`push_keep_inside`).
    /// Default 0.05.
    pub push_end_margin_m: f64,
    /// With `push_keep_inside`, the pushes whose stroke would be shorter than this are not
    /// offered to the learned policies (their push maps mask them), m. Default 0.05.
    pub push_min_stroke_m: f64,
    /// With `push_keep_inside`, whether the stroke is also shortened so that what it meets —
    /// the occupied heightmap pixels in the fingers' way ahead of the start, with whatever
    /// touches them along that line (gaps under 1.5 cm) — still ends 1 cm inside the
    /// workspace's edge once pushed; a push it cuts below `push_min_stroke_m` is not executed
    /// (the next action in the policy's order is). The end margin assumes an object of the
    /// test shapes' size ahead of the fingers; this measures it (a YCB box is 20 cm long).
    /// Default true (docs/decisions.md "A push keeps what it pushes inside").
    pub push_keep_pushed_inside: bool,
    /// Whether a chosen push is also refused (the next action in the policy's order taken)
    /// when the joint move onto its approach sweeps the arm's links through the clutter the
    /// heightmap shows (`env::executable_choice`). Default false (docs/decisions.md "The joint
    /// move onto a push's approach, checked against the clutter").
    pub push_sweep_check: bool,
    /// What a push's way straight down onto its start must clear
    /// ([`crate::env::push_start`]): "tip" (the highest point within 1 cm of the
    /// start, as before), "palm" (also, 6 cm lower, what stands under the palm above the
    /// fingers) or "hand" (also what stands under the closed fingers' whole 30 × 24 mm).
    /// Default "palm" (docs/decisions.md "A push comes down clear of its hand").
    pub push_clear: PushClear,
    /// Approach and retreat height above a push start, m. Default 0.10.
    pub push_approach_m: f64,
    /// Fingertip clearance above the local surface when pushing, m. Default 0.005.
    pub push_clearance_m: f64,
    /// Pre-grasp offset along the approach axis, m. Default 0.10.
    pub pregrasp_m: f64,
    /// Lift after closing, m. Default 0.15.
    pub lift_m: f64,
    /// Tool height the arm rises to before moving across the table (to the bin, or onto a
    /// pre-grasp), m. Default 0.30.
    pub transfer_height_m: f64,
    /// A grasp rises at least this far above its own height before the carry (to the transfer
    /// height, or higher): what hangs below the pads of an object grasped high — a standing
    /// box held at its top — then clears the clutter it is carried over; such a grasp (its
    /// height plus this above the transfer height) is also carried level. Default 0.20.
    pub carry_clearance_m: f64,
    /// Whether the gripper's check of a grasp (the finger gap) comes after the rise to the
    /// transfer height instead of right after the lift: an object slipping out of the pads
    /// has then fallen out, and the grasp counts as failed. Default false.
    pub check_after_rise: bool,
    /// Fraction of the planned joint speed used while carrying an object. Default 1.0 (a held
    /// object slips with time more than with speed: docs/decisions.md "Primitive timing").
    pub carry_speed_scale: f64,
    /// How the joint moves with an object in the hand (the rise, the carry) and to a pose
    /// (`Step::JointToPose`) are timed (those with nothing in it: `free_profile`): "smooth"
    /// (default: half-cosine speed ramps over a third of the move at each end, the
    /// acceleration continuous), "quintic" (zero acceleration at both ends: a speed-limited
    /// move takes 1.25 × the smooth one's time), "trapezoid" (constant acceleration for a
    /// fifth at each end: 0.83 × the smooth one's time; a lone chips can or cone is thrown out
    /// of the grasp) or "brisk".
    pub profile: super::trajectory::Profile,
    /// How the tool's straight lines are timed (the descent and approach of a grasp, its lift,
    /// a push's approach and retreat). Default "smooth".
    pub line_profile: super::trajectory::Profile,
    /// How a push's stroke is timed. Default "quintic": a pushed cube slides on past the end of
    /// a smooth stroke's quicker stop (`tests/push_moves_cube.rs`).
    pub push_profile: super::trajectory::Profile,
    /// How the joint moves with nothing in the hand are timed: onto a grasp's pre-grasp, onto a
    /// push's start, home after a push or a failed grasp. Default "smooth". "brisk" (the
    /// smooth profile's ramps over a fifth of the move: a speed-limited move in the
    /// trapezoid's time) takes the geometric rule's grasps from 8.2 to 7.4 s but cost the
    /// learned policy objects (docs/decisions.md "Free moves").
    pub free_profile: super::trajectory::Profile,
    /// Whether a grasp ends with the arm back home (else it waits over the bin, outside the
    /// cameras' view of the workspace, and the next primitive starts from there). Default
    /// false (docs/decisions.md "The grasp ending over the bin, with the pads' friction
    /// anchors": 7.3–8.4 s per grasp against 11, the hold kept).
    pub home_after_grasp: bool,
    /// Whether a push and a failed grasp end with the arm over the bin (the posture a held
    /// grasp releases in: outside the cameras' view, and where the next primitive starts from
    /// after a held grasp) instead of home. Default true (false: home, as before; the
    /// geometric rule's grasps 8.0–8.4 → 7.2–7.3 s, docs/decisions.md "Resting over the
    /// bin"). Ignored with `home_after_grasp`.
    pub rest_over_bin: bool,
    /// Ticks to let the fingers close. Default 500.
    pub close_ticks: u64,
    /// The speed register (0–255) the fingers close at in a grasp: the gap closes at
    /// `gripper.min_speed` … `max_speed` (0.022–0.22 m/s). Default 255.
    pub close_speed: u8,
    /// Ticks the arm stays over the bin with the fingers opening, so the released object falls
    /// clear before the arm moves on. Default 1000. With `home_after_grasp = false` (the
    /// default) the most it waits there: it moves on as soon as the fingers are open.
    pub release_ticks: u64,
    /// A grasp holds when the finger gap after lifting exceeds this, m. Default 0.003 (a plate
    /// rim pinched across its 4 mm wall leaves ≈ 4.5 mm).
    pub grasp_gap_threshold_m: f64,
    /// Where held objects are released: tool position, m. Default [-0.12, -0.25, 0.25] (beside the
    /// workspace, near the base, outside the camera's crop).
    pub bin: [f64; 3],
    /// Bodies whose centre comes within this box (x, y half sizes about `bin`) below 0.3 m are
    /// removed as binned, m. Default [0.14, 0.14]: wide enough that a released can cannot roll
    /// out before it is caught (it stays clear of the workspace and the pedestal).
    pub bin_half: [f64; 2],
    /// Expected width of VPG's top-down grasps and the scripted ones, m. Default 0.06.
    pub topdown_grasp_width_m: f64,
    /// The largest lag of a joint behind its command, rad, before the controller takes the arm
    /// for held back by an obstacle and stops it there (then opens, rises and goes home: the
    /// outcome `blocked`). Free moves track within ≈ 1e-4 rad, a hand pressing into clutter
    /// or closing on an object lags up to ≈ 0.06, and more with the drives' speed clamp
    /// (`robot.drive_speed_factor`), which leaves a lagging joint little speed to catch up:
    /// at 0.1 it stopped a quarter of all actions (docs/decisions.md "Robot"). 0 = no check
    /// (the default).
    pub max_following_error_rad: f64,
    /// How the decision task runs: "inline" (default), "worker" (overlapped with the servo
    /// task's L ticks of holding; the same trajectory) or "real_time" (ticks paced to the wall
    /// clock).
    pub decision_mode: crate::control::DecisionMode,
}

impl Default for ControlConfig {
    fn default() -> Self {
        Self {
            latency_ticks: 250,
            line_speed_m_s: 0.25,
            free_line_speed_m_s: 0.5,
            line_accel_m_s2: 1.5,
            free_line_accel_m_s2: 1.5,
            push_length_m: 0.10,
            push_keep_inside: true,
            push_end_margin_m: 0.05,
            push_min_stroke_m: 0.05,
            push_keep_pushed_inside: true,
            push_sweep_check: false,
            push_approach_m: 0.10,
            push_clearance_m: 0.005,
            push_clear: PushClear::Palm,
            pregrasp_m: 0.10,
            lift_m: 0.15,
            transfer_height_m: 0.30,
            carry_clearance_m: 0.20,
            check_after_rise: false,
            carry_speed_scale: 1.0,
            profile: super::trajectory::Profile::Smooth,
            line_profile: super::trajectory::Profile::Smooth,
            push_profile: super::trajectory::Profile::Quintic,
            free_profile: super::trajectory::Profile::Smooth,
            home_after_grasp: false,
            rest_over_bin: true,
            close_ticks: 500,
            close_speed: 255,
            release_ticks: 1000,
            grasp_gap_threshold_m: 0.003,
            bin: [-0.12, -0.25, 0.25],
            bin_half: [0.14, 0.14],
            topdown_grasp_width_m: 0.06,
            max_following_error_rad: 0.0,
            decision_mode: crate::control::DecisionMode::Inline,
        }
    }
}

/// What a push's descent onto its start clears (`control.push_clear`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PushClear {
    /// The highest point within 1 cm of the start.
    Tip,
    /// And, the fingers' length lower, the highest under the palm above them.
    Palm,
    /// And the highest under the closed fingers.
    Hand,
}

impl ControlConfig {
    /// How long a push's stroke is in workspace `ws`, wherever it starts.
    pub fn strokes(&self, ws: &crate::config::Workspace) -> Strokes {
        Strokes {
            length_m: self.push_length_m,
            inside: self
                .push_keep_inside
                .then_some((*ws, self.push_end_margin_m)),
            min_m: self.push_min_stroke_m,
        }
    }

    /// The stroke length of a push from (x, y) along `theta` in workspace `ws`
    /// ([`Strokes::length`]).
    pub fn stroke_length(&self, x: f64, y: f64, theta: f64, ws: &crate::config::Workspace) -> f64 {
        self.strokes(ws).length(x, y, theta)
    }

    pub(crate) fn validate(&self, o: &str) -> Result<()> {
        let c = self;
        all_positive(
            o,
            "control",
            &[
                ("line_speed_m_s", c.line_speed_m_s),
                ("free_line_speed_m_s", c.free_line_speed_m_s),
                ("line_accel_m_s2", c.line_accel_m_s2),
                ("free_line_accel_m_s2", c.free_line_accel_m_s2),
                ("push_length_m", c.push_length_m),
                ("push_approach_m", c.push_approach_m),
                ("pregrasp_m", c.pregrasp_m),
                ("lift_m", c.lift_m),
                ("transfer_height_m", c.transfer_height_m),
                ("carry_clearance_m", c.carry_clearance_m),
                ("grasp_gap_threshold_m", c.grasp_gap_threshold_m),
                ("topdown_grasp_width_m", c.topdown_grasp_width_m),
            ],
        )?;
        if !(c.carry_speed_scale > 0.0 && c.carry_speed_scale <= 1.0) {
            return Err(bad(o, "control.carry_speed_scale", "must be in (0, 1]"));
        }
        if !nonneg(c.push_end_margin_m) {
            return Err(bad(o, "control.push_end_margin_m", "must be >= 0"));
        }
        if !nonneg(c.push_min_stroke_m) || c.push_min_stroke_m > c.push_length_m {
            return Err(bad(
                o,
                "control.push_min_stroke_m",
                "must be in [0, push_length_m]",
            ));
        }
        if !nonneg(c.push_clearance_m) || c.close_ticks == 0 {
            return Err(bad(
                o,
                "control.close_ticks",
                "close_ticks must be > 0 and push_clearance_m >= 0",
            ));
        }
        if !nonneg(c.max_following_error_rad) {
            return Err(bad(
                o,
                "control.max_following_error_rad",
                "must be >= 0 (0 = no check)",
            ));
        }
        if c.release_ticks == 0 {
            return Err(bad(o, "control.release_ticks", "must be > 0"));
        }
        if c.latency_ticks > 1_000_000 {
            return Err(bad(o, "control.latency_ticks", "must be <= 1000000"));
        }
        Ok(())
    }
}

/// How long a push's stroke is, wherever it starts (`ControlConfig::strokes`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Strokes {
    /// The full stroke, m (`push_length_m`).
    pub length_m: f64,
    /// The workspace a stroke must end inside and by how much, m (`push_keep_inside`,
    /// `push_end_margin_m`); None: every stroke is `length_m` long.
    pub inside: Option<(crate::config::Workspace, f64)>,
    /// Strokes shorter than this are not offered to a learned policy, m (`push_min_stroke_m`;
    /// only with `inside`).
    pub min_m: f64,
}

impl Default for Strokes {
    fn default() -> Self {
        ControlConfig::default().strokes(&crate::config::Workspace::default())
    }
}

impl Strokes {
    /// The stroke of a push from (x, y) along `theta` (rad, counter-clockwise about +z from
    /// +x): `length_m`, or within `inside` as far as it can go along `theta` and still end
    /// the margin inside the workspace (never negative; VPG's push clips its end point to the
    /// workspace, this keeps the direction).
    pub fn length(&self, x: f64, y: f64, theta: f64) -> f64 {
        self.length_along(x, y, theta.cos(), theta.sin())
    }

    /// [`Self::length`] along the direction (cos θ, sin θ) given (a caller looping over
    /// pixels at one θ computes them once).
    pub fn length_along(&self, x: f64, y: f64, cos: f64, sin: f64) -> f64 {
        let Some((ws, m)) = self.inside else {
            return self.length_m;
        };
        // How far the stroke may go along one axis before it crosses [lo + m, hi - m].
        let room = |p: f64, d: f64, lo: f64, hi: f64| {
            if d > 1e-9 {
                (hi - m - p) / d
            } else if d < -1e-9 {
                (lo + m - p) / d
            } else {
                f64::INFINITY
            }
        };
        room(x, cos, ws.x[0], ws.x[1])
            .min(room(y, sin, ws.y[0], ws.y[1]))
            .clamp(0.0, self.length_m)
    }

    /// Whether a learned policy is offered the push from (x, y) along `theta`: its stroke is
    /// at least `min_m` (always, without `inside`).
    pub fn offered(&self, x: f64, y: f64, theta: f64) -> bool {
        self.offered_along(x, y, theta.cos(), theta.sin())
    }

    /// [`Self::offered`] along the direction (cos θ, sin θ) given.
    pub fn offered_along(&self, x: f64, y: f64, cos: f64, sin: f64) -> bool {
        self.inside.is_none() || self.length_along(x, y, cos, sin) >= self.min_m - 1e-9
    }
}
