//! Per-trial records and the paper's metrics: completion, grasp success (GS) and action
//! efficiency (AE) over completed trials, plus the grasp-to-push ratio and sim time.

use serde::{Deserialize, Serialize};

use crate::outcome::{OutcomeKind, PrimitiveKind};

/// Why a trial ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum TrialEnd {
    /// The workspace is empty and something was picked.
    Cleared,
    /// More than the allowed consecutive grasps failed.
    FailedGrasps,
    /// The action cap was reached.
    ActionCap,
    /// The workspace is empty and nothing was picked (everything left it).
    LostAll,
    /// The simulation diverged (the record's `diverged` says where); incomplete.
    Diverged,
}

impl std::fmt::Display for TrialEnd {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TrialEnd::Cleared => "cleared",
            TrialEnd::FailedGrasps => "failed grasps",
            TrialEnd::ActionCap => "action cap",
            TrialEnd::LostAll => "lost all",
            TrialEnd::Diverged => "diverged",
        })
    }
}

/// A grasp candidate as executed (world frame).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChosenGrasp {
    /// Grasp centre, m.
    pub position: [f64; 3],
    /// Approach and closing directions (unit).
    pub approach: [f64; 3],
    pub closing: [f64; 3],
    /// Object width between the contacts, m.
    pub width: f64,
    pub antipodal: bool,
    pub quality: f64,
}

impl From<&crate::grasp::GraspCandidate> for ChosenGrasp {
    fn from(g: &crate::grasp::GraspCandidate) -> Self {
        let t = g.pose.translation.vector;
        Self {
            position: [t.x, t.y, t.z],
            approach: g.approach().into(),
            closing: g.closing().into(),
            width: g.width,
            antipodal: g.antipodal,
            quality: g.quality,
        }
    }
}

/// One action of a trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepRecord {
    pub action: crate::policy::Action,
    /// The policy's score for it (Q value or antipodal quality).
    pub score: f64,
    /// Simulated tick at which the cameras were read for this decision (since the reset).
    pub requested_tick: u64,
    /// Ticks from the decision's request to its application (L, more when late in real time).
    pub latency_ticks: u64,
    pub primitive: PrimitiveKind,
    /// The executed grasp candidate (its index alone names nothing once the observation is
    /// gone), so that the action can be drawn or replayed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub grasp: Option<ChosenGrasp>,
    pub grasped: Option<bool>,
    /// For a grasp that was carried to the bin: whether the gripper's gap still said held at
    /// the end of the carry.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub held_at_bin: Option<bool>,
    pub changed: bool,
    pub outcome: OutcomeKind,
    /// Why the controller cut the primitive short (an unreachable step, a guard fault).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub detail: Option<String>,
    pub ticks: u64,
    pub binned: Vec<String>,
    pub gone: Vec<String>,
    pub objects_left: usize,
}

/// One trial.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialResult {
    pub index: usize,
    /// The scene: "random:test:10" or the arrangement file's name.
    pub scene: String,
    /// Objects in the workspace at the start.
    pub objects: usize,
    pub actions: usize,
    pub pushes: usize,
    pub grasps: usize,
    pub grasp_successes: usize,
    /// Objects picked up (carried to the bin).
    pub picked: usize,
    /// Objects pushed or dropped out of the workspace, or off the table, by actions.
    pub lost: usize,
    /// Objects of the scene lost while it settled, before the first action (not in `objects`).
    #[serde(default)]
    pub lost_before_first_action: usize,
    /// Every object was picked up.
    pub completed: bool,
    /// Why it ended.
    pub ended: TrialEnd,
    /// Where the simulation diverged, when it did.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub diverged: Option<String>,
    pub sim_seconds: f64,
    pub steps: Vec<StepRecord>,
}

/// Aggregate metrics of a set of trials.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub n_trials: usize,
    /// Completed trials / trials.
    pub completion: f64,
    /// Mean over completed trials of successful grasps / grasp attempts; None if none completed.
    pub grasp_success: Option<f64>,
    /// Mean over completed trials of objects / actions; None if none completed.
    pub action_efficiency: Option<f64>,
    /// Total actions over all trials.
    pub actions: usize,
    /// Grasps / pushes over all trials (None without pushes).
    pub grasp_to_push: Option<f64>,
    /// Mean simulated seconds per trial.
    pub sim_seconds_mean: f64,
    /// Objects lost by actions, over all trials.
    #[serde(default)]
    pub lost: usize,
    /// Objects lost while the scenes settled, over all trials.
    #[serde(default)]
    pub lost_before_first_action: usize,
    /// Trials whose simulation diverged.
    #[serde(default)]
    pub diverged: usize,
    /// Grasps the gripper reported held after the lift, over all trials.
    #[serde(default)]
    pub grasps_held: usize,
    /// Of those, the grasps whose step carried an object to the bin.
    #[serde(default)]
    pub held_reached_bin: usize,
}

/// The metrics of DESIGN.md "Parameters" over `trials`.
pub fn metrics(trials: &[TrialResult]) -> Metrics {
    let n = trials.len();
    let done: Vec<&TrialResult> = trials.iter().filter(|t| t.completed).collect();
    let mean = |f: &dyn Fn(&TrialResult) -> f64| {
        (!done.is_empty()).then(|| done.iter().map(|t| f(t)).sum::<f64>() / done.len() as f64)
    };
    let pushes: usize = trials.iter().map(|t| t.pushes).sum();
    let grasps: usize = trials.iter().map(|t| t.grasps).sum();
    Metrics {
        n_trials: n,
        completion: if n == 0 {
            0.0
        } else {
            done.len() as f64 / n as f64
        },
        grasp_success: mean(&|t| {
            if t.grasps == 0 {
                0.0
            } else {
                t.grasp_successes as f64 / t.grasps as f64
            }
        }),
        action_efficiency: mean(&|t| {
            if t.actions == 0 {
                0.0
            } else {
                t.objects as f64 / t.actions as f64
            }
        }),
        actions: trials.iter().map(|t| t.actions).sum(),
        grasp_to_push: (pushes > 0).then(|| grasps as f64 / pushes as f64),
        sim_seconds_mean: if n == 0 {
            0.0
        } else {
            (trials.iter().map(|t| t.sim_seconds).sum::<f64>() / n as f64 * 1e3).round() / 1e3
        },
        lost: trials.iter().map(|t| t.lost).sum(),
        lost_before_first_action: trials.iter().map(|t| t.lost_before_first_action).sum(),
        diverged: trials
            .iter()
            .filter(|t| t.ended == TrialEnd::Diverged)
            .count(),
        grasps_held: held(trials, false),
        held_reached_bin: held(trials, true),
    }
}

/// Held grasps over all trials (`binned`: only those whose step binned an object).
fn held(trials: &[TrialResult], binned: bool) -> usize {
    trials
        .iter()
        .flat_map(|t| &t.steps)
        .filter(|s| s.grasped == Some(true) && (!binned || !s.binned.is_empty()))
        .count()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn trial(
        objects: usize,
        pushes: usize,
        grasps: usize,
        ok: usize,
        completed: bool,
    ) -> TrialResult {
        TrialResult {
            index: 0,
            scene: "t".into(),
            objects,
            actions: pushes + grasps,
            pushes,
            grasps,
            grasp_successes: ok,
            picked: ok,
            lost: 0,
            lost_before_first_action: 0,
            completed,
            ended: if completed {
                TrialEnd::Cleared
            } else {
                TrialEnd::FailedGrasps
            },
            diverged: None,
            sim_seconds: 10.0,
            steps: vec![],
        }
    }

    #[test]
    fn metrics_follow_the_paper_definitions() {
        // 10 objects in 12 actions (2 pushes, 10 grasps all good); 10 objects in 20 actions
        // (5 pushes, 15 grasps, 10 good); an incomplete trial counts only for completion.
        let t = [
            trial(10, 2, 10, 10, true),
            trial(10, 5, 15, 10, true),
            trial(10, 0, 11, 0, false),
        ];
        let m = metrics(&t);
        assert_eq!(m.n_trials, 3);
        assert!((m.completion - 2.0 / 3.0).abs() < 1e-12);
        let gs = (1.0 + 10.0 / 15.0) / 2.0;
        assert!((m.grasp_success.unwrap() - gs).abs() < 1e-12);
        let ae = (10.0 / 12.0 + 10.0 / 20.0) / 2.0;
        assert!((m.action_efficiency.unwrap() - ae).abs() < 1e-12);
        assert_eq!(m.actions, 12 + 20 + 11);
        assert!((m.grasp_to_push.unwrap() - 36.0 / 7.0).abs() < 1e-12);
        // No completed trial: GS and AE are undefined, not zero.
        let m = metrics(&[trial(5, 0, 11, 0, false)]);
        assert_eq!(
            (m.completion, m.grasp_success, m.action_efficiency),
            (0.0, None, None)
        );
        assert_eq!(m.grasp_to_push, None);
    }
}
