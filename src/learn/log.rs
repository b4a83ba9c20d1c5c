//! A training run's records as plain data: the learning rule, `log.jsonl`'s lines and the
//! rolling grasp success (the curves and the report read them; the trainer that writes them
//! lives in the `pushgrasp-nets` crate, with libtorch).

use serde::{Deserialize, Serialize};
use std::path::Path;

use crate::error::{Error, Result};
use crate::outcome::PrimitiveKind;
use crate::policy::Action;

/// Which learning rule.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// Tang et al.: no reward for a push; its value is what later grasps gain.
    Ours,
    /// The ablation: VPG's push reward (0.5 for a push that changed the scene).
    OursPushReward,
    /// VPG (Zeng et al. 2018): dense push and top-down grasp maps, reward 1 / 0.5.
    Vpg,
}

impl Method {
    /// Its name in records.
    pub fn name(self) -> &'static str {
        match self {
            Method::Ours => "ours",
            Method::OursPushReward => "ours-push-reward",
            Method::Vpg => "vpg",
        }
    }
    /// The reward of a push that changed the scene.
    pub fn push_reward(self) -> f32 {
        match self {
            Method::Ours => 0.0,
            Method::OursPushReward | Method::Vpg => 0.5,
        }
    }
}

/// One action's line in `log.jsonl`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct LogLine {
    pub action: u64,
    pub scene: u64,
    pub primitive: PrimitiveKind,
    pub act: Action,
    pub explored: bool,
    /// Q of the chosen action when it was chosen.
    pub q: f32,
    pub label: f32,
    pub reward: f32,
    pub loss: f32,
    /// The replay sample re-trained after this update (its action number) and its loss.
    pub replay_of: Option<u64>,
    pub replay_loss: Option<f32>,
    pub epsilon: f64,
    pub grasped: Option<bool>,
    /// For a grasp carried to the bin: whether the gripper still held at the end of the carry
    /// (lines written before it: none).
    #[serde(default)]
    pub held_at_bin: Option<bool>,
    /// Objects that reached the bin during the action (the simulator's count, for analysis;
    /// lines written before it: 0).
    #[serde(default)]
    pub binned: usize,
    pub changed: bool,
    /// Pixels of the scene's footprint the action took out of view (lines written before it:
    /// 0).
    #[serde(default)]
    pub vanished_pixels: u64,
    /// The previous action was a push (for the push-then-grasp rate).
    pub after_push: bool,
    pub objects_left: usize,
    /// The scene ended after this action ("cleared", "stalled", "cap"), if it did.
    pub scene_end: Option<String>,
    pub ticks: u64,
    pub observe_ms: f64,
    pub nets_ms: f64,
    pub execute_ms: f64,
    pub train_ms: f64,
}

/// The window of the rolling grasp success, actions.
pub const WINDOW: usize = 200;

/// Grasp success over the grasps among the last `window` actions.
pub fn rolling_grasp_success(log: &[LogLine], window: usize) -> Option<f64> {
    let tail = &log[log.len().saturating_sub(window)..];
    let grasps: Vec<bool> = tail
        .iter()
        .filter(|l| l.primitive == PrimitiveKind::Grasp)
        .map(|l| l.grasped == Some(true))
        .collect();
    (!grasps.is_empty()).then(|| grasps.iter().filter(|g| **g).count() as f64 / grasps.len() as f64)
}

/// Reads a run's `log.jsonl` (complete lines only).
pub fn read_log(run: &Path) -> Result<Vec<LogLine>> {
    let path = run.join("log.jsonl");
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let mut out = Vec::new();
    for (k, line) in text.split_inclusive('\n').enumerate() {
        if !line.ends_with('\n') {
            break;
        }
        out.push(serde_json::from_str(line).map_err(|e| Error::SceneFile {
            path: path.clone(),
            line: k + 1,
            reason: e.to_string(),
        })?);
    }
    Ok(out)
}
