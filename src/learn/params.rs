//! The trainer's settings: the config's `[train]`.

use serde::{Deserialize, Serialize};

use crate::config::{all_positive, bad};
use crate::error::Result;
use crate::learn::Method;

/// Online Q-learning (paper III-A; VPG's schedule where the paper is silent).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Objects per training scene (training shapes). Default 10 (the paper's).
    pub objects: usize,
    /// Discount γ. Default 0.5 (the paper's).
    pub gamma: f64,
    /// ε at the first action. Default 0.5 (VPG's).
    pub epsilon_start: f64,
    /// ε is multiplied by this after every action. Default 0.999 (reaches the floor after
    /// about 1600 actions, within the 3000-action budget; VPG's 0.9998 takes about 8000).
    pub epsilon_decay: f64,
    /// ε never goes below this. Default 0.1 (VPG's).
    pub epsilon_floor: f64,
    /// Copy the push net into its target θ⁻ every this many push updates. Default 50.
    pub target_update_every: u64,
    /// A scene is replaced after this many actions in a row with neither a scene change nor
    /// a held grasp. Default 10.
    pub stall_actions: usize,
    /// A scene is replaced after this many actions. Default 50 (5 per object of 10).
    pub scene_actions: usize,
    /// VPG's prioritised re-training on one past sample after each online update. Default true.
    pub replay: bool,
    /// The replay memory's size cap, MB. Default 4096.
    pub replay_cap_mb: f64,
    /// Keep a copy of the nets every this many actions (`RUN/snapshots/`, for validation).
    /// Default 250.
    pub snapshot_every: u64,
    /// What a grasp's label is: "lift" (the paper's: the gripper's gap held after the lift)
    /// or "bin" (held after the lift and still held at the end of the carry, by the same gap
    /// test). Default "lift" (not written when default, so the hash of a configuration
    /// without it is unchanged).
    #[serde(skip_serializing_if = "GraspLabel::is_lift")]
    pub grasp_label: GraspLabel,
    /// Where an exploring push goes: "uniform" (an allowed pixel and a rotation drawn
    /// uniformly) or "best" (VPG's: the push net's own best push, ties drawn at random).
    /// Default "uniform" (not written when default, so existing configuration hashes and
    /// resumed runs are unchanged).
    #[serde(skip_serializing_if = "PushExplore::is_uniform")]
    pub push_explore: PushExplore,
    /// A push after which the heightmap's footprint (pixels higher than `change.min_delta_m`)
    /// shrank by more than this many pixels is labelled as one that changed nothing (0, no
    /// future value): it pushed an object out of the workspace or over its edge, which the
    /// camera sees. 0: off (the paper's rule, a change is a change). Left out: the method's
    /// own rule ([`TrainConfig::lost_push_pixels`]: [`LOST_PUSH_PIXELS`] for "ours" and
    /// "ours-push-reward", 0 for "vpg", VPG's published rule), and not written, so a default
    /// configuration's hash is the one it had before. A run's `config.toml` from before, which
    /// left 0 out, resumes an "ours" run with 200 unless `lost_push_pixels = 0` is added.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lost_push_pixels: Option<u64>,
}

/// `train.lost_push_pixels` for the paper's method and its ablation when the config leaves it
/// out: what the shipped models were trained with (docs/decisions.md "A push that loses what
/// it moved").
pub const LOST_PUSH_PIXELS: u64 = 200;

/// Where an exploring push goes (`train.push_explore`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PushExplore {
    /// An allowed start pixel and a rotation, uniformly.
    #[default]
    Uniform,
    /// The push net's best allowed push; equal maxima drawn uniformly.
    Best,
}

impl PushExplore {
    fn is_uniform(&self) -> bool {
        *self == PushExplore::Uniform
    }
}

/// The gripper signal a grasp is labelled by (`train.grasp_label`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GraspLabel {
    /// Held after the lift (the paper's).
    #[default]
    Lift,
    /// Held after the lift and still held at the end of the carry.
    Bin,
}

impl GraspLabel {
    /// Whether a grasp with these gripper readings counts as held.
    pub fn held(self, grasped: Option<bool>, held_at_bin: Option<bool>) -> bool {
        grasped == Some(true)
            && match self {
                GraspLabel::Lift => true,
                GraspLabel::Bin => held_at_bin == Some(true),
            }
    }

    fn is_lift(&self) -> bool {
        *self == GraspLabel::Lift
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            objects: 10,
            gamma: 0.5,
            epsilon_start: 0.5,
            epsilon_decay: 0.999,
            epsilon_floor: 0.1,
            target_update_every: 50,
            stall_actions: 10,
            scene_actions: 50,
            replay: true,
            replay_cap_mb: 4096.0,
            snapshot_every: 250,
            grasp_label: GraspLabel::Lift,
            push_explore: PushExplore::Uniform,
            lost_push_pixels: None,
        }
    }
}

impl TrainConfig {
    /// ε after `actions` actions.
    pub fn epsilon(&self, actions: u64) -> f64 {
        (self.epsilon_start * self.epsilon_decay.powf(actions as f64)).max(self.epsilon_floor)
    }

    /// Whether a push that `changed` the scene and took `vanished_pixels` of its footprint
    /// out of view earns a changed push's label under `method` (`lost_push_pixels`).
    pub fn push_counts(&self, method: Method, changed: bool, vanished_pixels: u64) -> bool {
        let most = self.lost_push_pixels(method);
        changed && (most == 0 || vanished_pixels <= most)
    }

    /// `lost_push_pixels` as `method` trains with it: the config's, else the method's own.
    pub fn lost_push_pixels(&self, method: Method) -> u64 {
        self.lost_push_pixels.unwrap_or(match method {
            Method::Ours | Method::OursPushReward => LOST_PUSH_PIXELS,
            Method::Vpg => 0,
        })
    }

    pub(crate) fn validate(&self, o: &str) -> Result<()> {
        all_positive(o, "train", &[("replay_cap_mb", self.replay_cap_mb)])?;
        if self.objects == 0 || self.objects > 120 {
            return Err(bad(o, "train.objects", "must be in 1..=120"));
        }
        if !(0.0..1.0).contains(&self.gamma) {
            return Err(bad(o, "train.gamma", "must be in [0, 1)"));
        }
        for (f, v) in [
            ("epsilon_start", self.epsilon_start),
            ("epsilon_floor", self.epsilon_floor),
            ("epsilon_decay", self.epsilon_decay),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(bad(o, &format!("train.{f}"), "must be in [0, 1]"));
            }
        }
        for (f, v) in [
            ("target_update_every", self.target_update_every),
            ("stall_actions", self.stall_actions as u64),
            ("scene_actions", self.scene_actions as u64),
            ("snapshot_every", self.snapshot_every),
        ] {
            if v == 0 {
                return Err(bad(o, &format!("train.{f}"), "must be >= 1"));
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bin_label_needs_the_grip_held_after_the_lift_and_at_the_end_of_the_carry() {
        let cases = [
            (Some(true), Some(true), true, true),
            (Some(true), Some(false), true, false),
            (Some(true), None, true, false),
            (Some(false), None, false, false),
            (None, None, false, false),
        ];
        for (grasped, at_bin, lift, bin) in cases {
            assert_eq!(
                GraspLabel::Lift.held(grasped, at_bin),
                lift,
                "{grasped:?} {at_bin:?}"
            );
            assert_eq!(
                GraspLabel::Bin.held(grasped, at_bin),
                bin,
                "{grasped:?} {at_bin:?}"
            );
        }
    }

    /// `key = "set"` parses (returned), is written back, is left out of a default config's
    /// text, and `key = "bad"` is an error naming the key.
    fn optional_setting(key: &str, set: &str, bad: &str) -> TrainConfig {
        let t: TrainConfig = toml::from_str(&format!("{key} = \"{set}\"")).unwrap();
        assert!(toml::to_string(&t)
            .unwrap()
            .contains(&format!("{key} = \"{set}\"")));
        let d = toml::to_string(&TrainConfig::default()).unwrap();
        assert!(!d.contains(key), "{d}");
        let e = toml::from_str::<TrainConfig>(&format!("{key} = \"{bad}\"")).unwrap_err();
        assert!(e.to_string().contains(key), "{e}");
        t
    }

    #[test]
    fn the_grasp_label_is_read_from_the_config_and_left_out_when_default() {
        let t = optional_setting("grasp_label", "bin", "carry");
        assert_eq!(t.grasp_label, GraspLabel::Bin);
    }

    #[test]
    fn a_push_that_took_footprint_out_of_view_counts_as_no_change_by_the_methods_rule() {
        let d = TrainConfig::default();
        assert!(!toml::to_string(&d).unwrap().contains("lost_push_pixels"));
        for m in [Method::Ours, Method::OursPushReward] {
            assert_eq!(d.lost_push_pixels(m), LOST_PUSH_PIXELS);
            assert!(d.push_counts(m, true, LOST_PUSH_PIXELS));
            assert!(!d.push_counts(m, true, LOST_PUSH_PIXELS + 1));
            assert!(!d.push_counts(m, false, 0));
        }
        // VPG keeps its published rule: a change is a change.
        assert_eq!(d.lost_push_pixels(Method::Vpg), 0);
        assert!(d.push_counts(Method::Vpg, true, 10_000));
        // A value set is written, read back as written, and holds for every method.
        for (v, counts_all) in [(150, false), (0, true), (LOST_PUSH_PIXELS, false)] {
            let t: TrainConfig = toml::from_str(&format!("lost_push_pixels = {v}")).unwrap();
            let text = toml::to_string(&t).unwrap();
            assert!(text.contains(&format!("lost_push_pixels = {v}")), "{text}");
            assert_eq!(toml::from_str::<TrainConfig>(&text).unwrap(), t);
            for m in [Method::Ours, Method::OursPushReward, Method::Vpg] {
                assert_eq!(t.lost_push_pixels(m), v);
                assert_eq!(t.push_counts(m, true, 10_000), counts_all);
                assert!(t.push_counts(m, true, 150) && !t.push_counts(m, false, 0));
            }
        }
        let e = toml::from_str::<TrainConfig>("lost_push_pixels = -1").unwrap_err();
        assert!(e.to_string().contains("lost_push_pixels"), "{e}");
    }

    #[test]
    fn the_push_exploration_is_read_from_the_config_and_left_out_when_default() {
        let t = optional_setting("push_explore", "best", "greedy");
        assert_eq!(t.push_explore, PushExplore::Best);
    }
}
