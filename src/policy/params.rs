//! The Q-networks' architecture and optimiser: the config's `[policy]`.

use serde::{Deserialize, Serialize};

use crate::config::{all_positive, bad, nonneg};
use crate::error::Result;

/// The Q-networks' architecture.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PolicyConfig {
    /// Trunk: "light" (default, sized for 2 CPU cores) or "densenet121" (the paper's).
    pub trunk: crate::policy::spec::TrunkKind,
    /// Base width of the light trunk (its output has 2× this many channels). Default 32.
    pub light_width: i64,
    /// Push rotations. Default 16 (22.5° steps).
    pub rotations: i64,
    /// Rotate the trunk "features" (default: one trunk pass, 3–5× faster, trained as such at
    /// least as well; docs/decisions.md) or the "inputs" (the paper's, exact equivariance).
    pub rotate: crate::policy::spec::RotateMode,
    /// Kernel of the rotated maps' readout conv (push, and VPG's grasp). Default 3: with
    /// rotated features a 1×1 head scores every push direction alike (docs/decisions.md
    /// "Q-networks"); models saved before the setting load with their 1×1 head.
    pub head_kernel: i64,
    /// Optional torchvision DenseNet-121 ImageNet weights (`.ot` or `.npz`, `features.*` names).
    pub imagenet_weights: Option<std::path::PathBuf>,
    /// How the paper's grasp scorer reads a candidate's features: "standardised" (default;
    /// centred and scaled, docs/decisions.md "Learning") or "raw".
    pub grasp_input: crate::policy::spec::GraspInput,
    /// SGD learning rate. Default 1e-4 (VPG's).
    pub learning_rate: f64,
    /// SGD learning rate of the paper's grasp scorer's fully connected layers (the colour
    /// trunk under them keeps `learning_rate`). Default 1e-3: at VPG's 1e-4, with one
    /// executed candidate per update, the layers had learned almost nothing after 3000
    /// actions (docs/decisions.md "Learning").
    pub grasp_head_learning_rate: f64,
    /// SGD momentum. Default 0.9 (VPG's).
    pub momentum: f64,
    /// SGD weight decay. Default 2e-5 (VPG's).
    pub weight_decay: f64,
}

impl Default for PolicyConfig {
    fn default() -> Self {
        Self {
            trunk: crate::policy::spec::TrunkKind::Light,
            light_width: 32,
            rotations: 16,
            rotate: crate::policy::spec::RotateMode::Features,
            head_kernel: 3,
            imagenet_weights: None,
            grasp_input: crate::policy::spec::GraspInput::Standardised,
            learning_rate: 1e-4,
            grasp_head_learning_rate: 1e-3,
            momentum: 0.9,
            weight_decay: 2e-5,
        }
    }
}

impl PolicyConfig {
    pub(crate) fn validate(&self, o: &str) -> Result<()> {
        if !(1..=64).contains(&self.rotations) {
            return Err(bad(o, "policy.rotations", "must be in 1..=64"));
        }
        if !crate::policy::spec::head_kernel_ok(self.head_kernel) {
            return Err(bad(o, "policy.head_kernel", "must be odd and in 1..=7"));
        }
        if !(4..=512).contains(&self.light_width) || self.light_width % 2 != 0 {
            return Err(bad(o, "policy.light_width", "must be even and in 4..=512"));
        }
        all_positive(
            o,
            "policy",
            &[
                ("learning_rate", self.learning_rate),
                ("grasp_head_learning_rate", self.grasp_head_learning_rate),
            ],
        )?;
        if !(nonneg(self.momentum) && self.momentum < 1.0 && nonneg(self.weight_decay)) {
            return Err(bad(
                o,
                "policy.momentum",
                "momentum must be in [0, 1) and weight_decay >= 0",
            ));
        }
        Ok(())
    }
}
