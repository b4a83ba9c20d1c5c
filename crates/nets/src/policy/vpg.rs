//! The VPG baseline's nets (Zeng et al. 2018): dense push and grasp FCNs over 16 rotations.
//! A grasp at pixel (u, v) and rotation k is top-down with the gripper's closing axis at θ_k.

use tch::nn;

use super::push_net::{RotateMode, RotatedFcn};
use super::trunk::TrunkKind;

/// VPG's two FCNs, each with its own colour and depth trunks.
#[derive(Debug)]
pub struct VpgNets {
    pub push: RotatedFcn,
    pub grasp: RotatedFcn,
}

impl VpgNets {
    /// Builds both under `p` ("push", "grasp").
    pub fn new(
        p: &nn::Path,
        trunk: TrunkKind,
        light_width: i64,
        rotations: i64,
        rotate: RotateMode,
    ) -> Self {
        Self {
            push: RotatedFcn::new(&(p / "push"), trunk, light_width, rotations, rotate),
            grasp: RotatedFcn::new(&(p / "grasp"), trunk, light_width, rotations, rotate),
        }
    }
}
